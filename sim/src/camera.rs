//! Headless camera rendering (MuJoCo's OpenGL renderer over EGL; on a machine without a
//! GPU Mesa's software device draws, about 45 ms for a 256×192 frame).

use std::path::Path;

use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;

use crate::error::{Result, SimError};
use crate::twin::{Twin, object_id};

/// An 8-bit RGB image, rows top to bottom.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    /// `width * height * 3` bytes.
    pub rgb: Vec<u8>,
}

impl Image {
    /// Writes a PNG file atomically (a temporary file renamed into place).
    pub fn save_png(&self, path: &Path) -> Result<()> {
        let tmp = path.with_extension("png.partial");
        let write = || -> std::io::Result<()> {
            let file = std::fs::File::create(&tmp)?;
            let mut enc = png::Encoder::new(std::io::BufWriter::new(file), self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().map_err(std::io::Error::other)?;
            w.write_image_data(&self.rgb)
                .map_err(std::io::Error::other)?;
            w.finish().map_err(std::io::Error::other)?;
            std::fs::rename(&tmp, path)
        };
        write().map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            SimError::io(path, e)
        })
    }

    /// Standard deviation of all channel values: near 0 for a blank image.
    pub fn contrast(&self) -> f64 {
        let n = self.rgb.len().max(1) as f64;
        let mean = self.rgb.iter().map(|v| *v as f64).sum::<f64>() / n;
        (self
            .rgb
            .iter()
            .map(|v| (*v as f64 - mean).powi(2))
            .sum::<f64>()
            / n)
            .sqrt()
    }

    /// Per-pixel mask of where two same-sized images differ by more than `threshold`
    /// in any channel.
    pub fn diff_mask(&self, other: &Image, threshold: u8) -> Option<Vec<bool>> {
        if (self.width, self.height) != (other.width, other.height) {
            return None;
        }
        Some(
            self.rgb
                .chunks_exact(3)
                .zip(other.rgb.chunks_exact(3))
                .map(|(a, b)| a.iter().zip(b).any(|(x, y)| x.abs_diff(*y) > threshold))
                .collect(),
        )
    }
}

/// An offscreen renderer of a fixed image size, reused across frames and cameras.
pub struct CameraRig {
    renderer: MjRenderer,
    width: u32,
    height: u32,
}

impl CameraRig {
    /// Starts a renderer for `twin`'s model. The size must fit the scene's offscreen
    /// buffer (`SceneSpec::max_image`).
    pub fn new(twin: &Twin, width: u32, height: u32) -> Result<Self> {
        let g = &twin.model().vis().global;
        let (ow, oh) = (g.offwidth as u32, g.offheight as u32);
        if width == 0 || height == 0 || width > ow || height > oh {
            return Err(SimError::Render(format!(
                "image size {width}x{height} must be non-zero and fit the scene's offscreen buffer {ow}x{oh} (raise SceneSpec::max_image)"
            )));
        }
        let renderer = MjRenderer::builder()
            .width(width)
            .height(height)
            .rgb(true)
            .depth(false)
            .build(twin.model())
            .map_err(|e| {
                SimError::Render(format!(
                    "{e} (headless rendering needs EGL: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri)"
                ))
            })?;
        Ok(CameraRig {
            renderer,
            width,
            height,
        })
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Renders the named camera at the twin's current state.
    pub fn render(&mut self, twin: &mut Twin, camera: &str) -> Result<Image> {
        let id = object_id(twin.model(), MjtObjBase::mjOBJ_CAMERA, camera)?;
        self.renderer.set_camera(MjvCamera::new_fixed(id));
        self.renderer
            .sync_data(twin.data_mut())
            .map_err(|e| SimError::Render(e.to_string()))?;
        self.renderer
            .render()
            .map_err(|e| SimError::Render(e.to_string()))?;
        let rgb = self
            .renderer
            .rgb_flat()
            .ok_or_else(|| SimError::Render("no RGB buffer".into()))?
            .to_vec();
        Ok(Image {
            width: self.width,
            height: self.height,
            rgb,
        })
    }
}

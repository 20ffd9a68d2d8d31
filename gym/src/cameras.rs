//! [`Cameras`], the twin's three cameras rendered headless (EGL) into numpy images
//! for the environment's `pixels` observation. A renderer's GL context belongs to the
//! thread that made it, so this class is `unsendable` (pyo3 refuses its use from
//! another thread) and stays apart from [`crate::core::Core`], which moves freely.
//! Touches the twin only to draw it.

use numpy::{PyArray1, PyArray3, PyArrayMethods};
use pyo3::prelude::*;

use haptic_dataset::record::CAMERAS;
use haptic_sim::camera::CameraRig;

use crate::core::Core;
use crate::{runtime_error, value_error};

/// A renderer of `width`×`height` RGB images of a [`Core`]'s twin.
#[pyclass(module = "gym_haptic_twin._internal", unsendable)]
pub struct Cameras {
    width: u32,
    height: u32,
    /// The renderer and the episode (`Core::generation`) whose model it was made for;
    /// each new episode compiles a new model, so it gets a new rig.
    rig: Option<(u64, CameraRig)>,
}

#[pymethods]
impl Cameras {
    /// A renderer of `width`×`height` images (px, each 16..4096).
    #[new]
    fn new(width: u32, height: u32) -> PyResult<Self> {
        for (what, v) in [("width", width), ("height", height)] {
            if !(16..=4096).contains(&v) {
                return Err(value_error(format!(
                    "camera {what} = {v} px is out of range (allowed: 16..4096)"
                )));
            }
        }
        Ok(Cameras {
            width,
            height,
            rig: None,
        })
    }

    /// `camera`'s view of `core`'s twin now: an `(height, width, 3)` uint8 array.
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        core: &mut Core,
        camera: &str,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        if !CAMERAS.contains(&camera) {
            return Err(value_error(format!(
                "unknown camera {camera:?} (allowed: {})",
                CAMERAS.join(", ")
            )));
        }
        let generation = core.generation();
        let twin = core.twin_mut()?;
        if self.rig.as_ref().is_none_or(|(g, _)| *g != generation) {
            // the old rig goes first: it hands its GL context back for the new one
            self.rig = None;
            let rig = CameraRig::new(twin, self.width, self.height).map_err(runtime_error)?;
            self.rig = Some((generation, rig));
        }
        let Some((_, rig)) = self.rig.as_mut() else {
            return Err(runtime_error("the camera rig could not be made"));
        };
        let img = rig.render(twin, camera).map_err(runtime_error)?;
        PyArray1::from_vec(py, img.rgb)
            .reshape([img.height as usize, img.width as usize, 3])
            .map_err(runtime_error)
    }
}

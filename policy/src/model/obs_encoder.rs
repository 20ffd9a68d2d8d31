//! Observation encoder, the stand-in for SmolVLA's vision-language backbone.

use candle_core::{Module, Result, Tensor};
use candle_nn::{Conv2d, Conv2dConfig, Linear, VarBuilder};

use super::layers::Mlp2;
use crate::config::{ModelConfig, ObsMode};

/// CNN channel widths of the image encoder.
const CNN_CHANNELS: [usize; 3] = [16, 32, 32];

/// Encodes what the model "sees" into `obs_dim` features.
#[derive(Debug, Clone)]
pub enum ObsEncoder {
    /// `state` mode: MLP over `[normalised joint state; normalised object pose]`
    /// (`state_dim + object_dim → obs_dim → obs_dim`). Names `obs_encoder.fc{1,2}`.
    State(Mlp2),
    /// `images` mode: see [`ImageEncoder`].
    Images(ImageEncoder),
}

impl ObsEncoder {
    /// Builds the encoder of `cfg.obs_mode` under `vb` (`obs_encoder.*`).
    pub fn new(cfg: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        Ok(match cfg.obs_mode {
            ObsMode::State => Self::State(Mlp2::new(
                cfg.state_dim() + cfg.object_dim,
                cfg.obs_dim,
                cfg.obs_dim,
                vb,
            )?),
            ObsMode::Images => Self::Images(ImageEncoder::new(cfg, vb)?),
        })
    }
}

/// A small CNN shared by all cameras: per frame `3 × H × W` (values in `[0, 1]`,
/// centred to ±0.5) → conv 5×5/2 (16) → conv 3×3/2 (32) → conv 3×3/2 (32), SiLU
/// after each → spatial mean (32 per camera); the cameras' features are
/// concatenated in config order and projected to `obs_dim` (`fc`), then SiLU.
#[derive(Debug, Clone)]
pub struct ImageEncoder {
    convs: Vec<Conv2d>,
    fc: Linear,
}

impl ImageEncoder {
    /// Weights `conv{1,2,3}.{weight,bias}`, `fc.{weight,bias}`.
    pub fn new(cfg: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        let mut convs = Vec::new();
        let mut cin = 3;
        for (i, &cout) in CNN_CHANNELS.iter().enumerate() {
            let k = if i == 0 { 5 } else { 3 };
            let conv_cfg = Conv2dConfig {
                padding: k / 2,
                stride: 2,
                ..Default::default()
            };
            convs.push(candle_nn::conv2d(
                cin,
                cout,
                k,
                conv_cfg,
                vb.pp(format!("conv{}", i + 1)),
            )?);
            cin = cout;
        }
        let fc = candle_nn::linear(cin * cfg.cameras.len(), cfg.obs_dim, vb.pp("fc"))?;
        Ok(Self { convs, fc })
    }

    /// `[B, cameras, 3, H, W]` → `[B, obs_dim]`.
    pub fn forward(&self, images: &Tensor) -> Result<Tensor> {
        let (b, nc, c, h, w) = images.dims5()?;
        let mut x = (images.reshape((b * nc, c, h, w))? - 0.5)?;
        for conv in &self.convs {
            x = conv.forward(&x)?.silu()?;
        }
        let feat = x.mean((2, 3))?; // [B·cameras, C]
        let feat = feat.reshape((b, ()))?;
        self.fc.forward(&feat)?.silu()
    }
}

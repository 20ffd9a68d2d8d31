//! The paper's dual tactile encoder: the right gripper's two 10×10 pads → `f ∈ R^128`.

use candle_core::{Module, Result, Tensor};
use candle_nn::{Conv2d, Conv2dConfig, Linear, VarBuilder};

use super::kernels;
use crate::observation::{TACTILE_PADS, TAXEL_COLS, TAXEL_ROWS};

/// `c`'s convolution of `x` as one fused op ([`kernels::conv2d`]; candle's backward
/// pass of a convolution is a scalar transposed convolution).
fn conv(c: &Conv2d, x: &Tensor) -> Result<Tensor> {
    let cfg = c.config();
    match c.bias() {
        Some(b) => kernels::conv2d(x, c.weight(), b, cfg.padding, cfg.stride),
        None => c.forward(x),
    }
}

/// One pad's branch: `1 × 10 × 10` → conv 3×3 (8) → conv 3×3/2 (16, 5 × 5) →
/// flatten (400) → linear (`tactile_dim / 2`), SiLU after each.
#[derive(Debug, Clone)]
struct PadBranch {
    conv1: Conv2d,
    conv2: Conv2d,
    fc: Linear,
}

impl PadBranch {
    fn new(out: usize, vb: VarBuilder) -> Result<Self> {
        let c1 = Conv2dConfig {
            padding: 1,
            ..Default::default()
        };
        let c2 = Conv2dConfig {
            padding: 1,
            stride: 2,
            ..Default::default()
        };
        let (h2, w2) = (TAXEL_ROWS.div_ceil(2), TAXEL_COLS.div_ceil(2));
        Ok(Self {
            conv1: candle_nn::conv2d(1, 8, 3, c1, vb.pp("conv1"))?,
            conv2: candle_nn::conv2d(8, 16, 3, c2, vb.pp("conv2"))?,
            fc: candle_nn::linear(16 * h2 * w2, out, vb.pp("fc"))?,
        })
    }

    /// `[B, 1, 10, 10]` → `[B, out]`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let x = kernels::silu(&conv(&self.conv1, x)?)?;
        let x = kernels::silu(&conv(&self.conv2, &x)?)?;
        let b = x.dim(0)?;
        self.fc.forward(&x.reshape((b, ()))?)?.silu()
    }
}

/// Two pad branches with their own weights (`pad0.*` for `right_finger_a`, `pad1.*`
/// for `right_finger_b`), concatenated and fused by a linear layer (`fuse`) into the
/// tactile embedding `f`. Input maps are in newtons divided by the tactile scale
/// (so `[0, 1]` for the 9 N sensor), as the paper's normalised maps `M ∈ [0,1]^{H×W}`.
#[derive(Debug, Clone)]
pub struct DualTactileEncoder {
    pads: Vec<PadBranch>,
    fuse: Linear,
}

impl DualTactileEncoder {
    /// Builds the encoder under `vb` (`tactile_encoder.*`) for a `tactile_dim`
    /// (even) embedding.
    pub fn new(tactile_dim: usize, vb: VarBuilder) -> Result<Self> {
        let half = tactile_dim / 2;
        let pads = (0..TACTILE_PADS)
            .map(|p| PadBranch::new(half, vb.pp(format!("pad{p}"))))
            .collect::<Result<Vec<_>>>()?;
        let fuse = candle_nn::linear(half * TACTILE_PADS, tactile_dim, vb.pp("fuse"))?;
        Ok(Self { pads, fuse })
    }
}

impl Module for DualTactileEncoder {
    /// `[B, 2, 10, 10]` normalised maps → `[B, tactile_dim]`.
    fn forward(&self, maps: &Tensor) -> Result<Tensor> {
        let feats = self
            .pads
            .iter()
            .enumerate()
            .map(|(p, branch)| branch.forward(&maps.narrow(1, p, 1)?.contiguous()?))
            .collect::<Result<Vec<_>>>()?;
        self.fuse.forward(&Tensor::cat(&feats, 1)?)
    }
}

//! Small building blocks shared by the encoders and the velocity network.

use candle_core::{Module, Result, Tensor};
use candle_nn::{Init, Linear, VarBuilder};

/// A linear layer whose weight and bias start at zero (adaLN-Zero style: a residual
/// branch that starts as the identity).
pub fn linear_zero(in_dim: usize, out_dim: usize, vb: VarBuilder) -> Result<Linear> {
    let w = vb.get_with_hints((out_dim, in_dim), "weight", Init::Const(0.0))?;
    let b = vb.get_with_hints(out_dim, "bias", Init::Const(0.0))?;
    Ok(Linear::new(w, Some(b)))
}

/// Two linear layers with a SiLU between: `in → hidden → out`.
#[derive(Debug, Clone)]
pub struct Mlp2 {
    fc1: Linear,
    fc2: Linear,
}

impl Mlp2 {
    /// Weights `fc1.{weight,bias}` `[hidden, in]`, `fc2.{weight,bias}` `[out, hidden]`.
    pub fn new(in_dim: usize, hidden: usize, out_dim: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            fc1: candle_nn::linear(in_dim, hidden, vb.pp("fc1"))?,
            fc2: candle_nn::linear(hidden, out_dim, vb.pp("fc2"))?,
        })
    }
}

impl Module for Mlp2 {
    fn forward(&self, xs: &Tensor) -> Result<Tensor> {
        self.fc2.forward(&self.fc1.forward(xs)?.silu()?)
    }
}

/// Sinusoidal embedding of flow times `t ∈ [0, 1]`, `[B, dim]`: `sin` then `cos` of
/// `2π t / p` for periods `p` spaced geometrically from 4e-3 to 4 (SmolVLA's).
pub fn time_embedding(t: &[f32], dim: usize, device: &candle_core::Device) -> Result<Tensor> {
    let half = dim / 2;
    let (min_p, max_p) = (4e-3f64, 4.0f64);
    let mut data = Vec::with_capacity(t.len() * dim);
    for &ti in t {
        let mut cos = Vec::with_capacity(half);
        for j in 0..half {
            let frac = if half > 1 {
                j as f64 / (half - 1) as f64
            } else {
                0.0
            };
            let period = min_p * (max_p / min_p).powf(frac);
            let arg = std::f64::consts::TAU * f64::from(ti) / period;
            data.push(arg.sin() as f32);
            cos.push(arg.cos() as f32);
        }
        data.extend(cos);
    }
    Tensor::from_vec(data, (t.len(), dim), device)
}

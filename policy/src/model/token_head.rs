//! The student's tactile-token head: what the student sees → the token the teacher's
//! touch adds to its tactile arm's state token.

use candle_core::{Module, Result, Tensor};
use candle_nn::{Linear, VarBuilder};

use super::layers::linear_zero;

/// `in → hidden → out` with a SiLU between (`fc1`, `fc2`); `fc2` starts at zero, so
/// a fresh head predicts no touch and the student starts as Stage 2 leaves it.
#[derive(Debug, Clone)]
pub struct TokenHead {
    fc1: Linear,
    fc2: Linear,
}

impl TokenHead {
    /// Weights `fc1.{weight,bias}` `[hidden, in]`, `fc2.{weight,bias}` `[out, hidden]`.
    pub fn new(in_dim: usize, hidden: usize, out_dim: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            fc1: candle_nn::linear(in_dim, hidden, vb.pp("fc1"))?,
            fc2: linear_zero(hidden, out_dim, vb.pp("fc2"))?,
        })
    }
}

impl Module for TokenHead {
    fn forward(&self, xs: &Tensor) -> Result<Tensor> {
        self.fc2.forward(&self.fc1.forward(xs)?.silu()?)
    }
}

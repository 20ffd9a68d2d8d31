//! The state projection `W ∈ R^{32 × (6 [+ 128])}`: SmolVLA's `state_proj`, in the
//! paper's teacher form over `s_T = [q; f]`.
//!
//! # How the 12-D bimanual state maps onto the paper's `W_T ∈ R^{32×134}`
//! The paper's `q ∈ R^6` is one arm's joint state (`d_a = 6`, "the per-arm joint
//! dimension") and `f ∈ R^128` the dual tactile encoder's embedding of the right
//! gripper's two pads. Our state is 12-D (left 6, right 6), so the projection is
//! applied **per arm with shared weights**, giving one 32-d state token per arm:
//!
//! * left arm (no pads): `token_L = W_T [q_L; 0_128] + b_T`
//! * right arm (tactile): `token_R = W_T [q_R; f] + b_T`
//!
//! The tokens are concatenated (left then right) into the context, so position tells
//! the arms apart. `W_T` keeps the paper's exact shape (32 × 134), and Stage 2's
//! `W_S = W_T[:, :6]`, `b_S = b_T` gives the student `token = W_S q + b_S` per arm —
//! exactly the teacher's left-arm token, and the right-arm token minus its tactile
//! term. Single-arm tasks (jar, waffles) still feed both tokens; the DoF mask keeps
//! the idle left arm out of the loss. The bimanual egg task trains all 12 values.

use candle_core::{Module, Result, Tensor};
use candle_nn::{Linear, VarBuilder};

/// Per-arm state projection. Weight `state_proj.weight` `[proj_dim, arm_dof (+
/// tactile_dim)]`, bias `state_proj.bias` `[proj_dim]`.
#[derive(Debug, Clone)]
pub struct StateProjection {
    linear: Linear,
    arms: usize,
    arm_dof: usize,
    tactile_arm: usize,
    tactile_dim: Option<usize>,
}

impl StateProjection {
    /// `tactile_dim = Some(128)` for the teacher, `None` for baseline and student.
    pub fn new(
        arms: usize,
        arm_dof: usize,
        proj_dim: usize,
        tactile_arm: usize,
        tactile_dim: Option<usize>,
        vb: VarBuilder,
    ) -> Result<Self> {
        let in_dim = arm_dof + tactile_dim.unwrap_or(0);
        Ok(Self {
            linear: candle_nn::linear(in_dim, proj_dim, vb)?,
            arms,
            arm_dof,
            tactile_arm,
            tactile_dim,
        })
    }

    /// Normalised joint state `[B, arms · arm_dof]` and, for the teacher, tactile
    /// embedding `[B, tactile_dim]` → state tokens `[B, arms · proj_dim]`.
    pub fn forward(&self, q: &Tensor, f: Option<&Tensor>) -> Result<Tensor> {
        let b = q.dim(0)?;
        let q3 = q.reshape((b, self.arms, self.arm_dof))?;
        let s = match (self.tactile_dim, f) {
            (Some(td), Some(f)) => {
                // [q_arm; f] on the tactile arm, [q_arm; 0] on the others
                let zeros = Tensor::zeros((b, td), f.dtype(), f.device())?;
                let per_arm: Vec<Tensor> = (0..self.arms)
                    .map(|a| {
                        if a == self.tactile_arm {
                            f.clone()
                        } else {
                            zeros.clone()
                        }
                    })
                    .collect();
                let f3 = Tensor::stack(&per_arm, 1)?;
                Tensor::cat(&[&q3, &f3], 2)?
            }
            (Some(_), None) => {
                candle_core::bail!("the teacher's state projection needs the tactile embedding")
            }
            (None, _) => q3,
        };
        let tokens = self.linear.forward(&s)?; // [B, arms, proj_dim]
        tokens.reshape((b, ()))
    }

    /// What the tactile embedding `f` `[B, tactile_dim]` adds to the tactile arm's
    /// token, `W_T[:, arm_dof:] f` `[B, proj_dim]` (the teacher's "tactile token";
    /// `None` for a projection without tactile columns).
    pub fn tactile_term(&self, f: &Tensor) -> Result<Option<Tensor>> {
        let Some(td) = self.tactile_dim else {
            return Ok(None);
        };
        let w = self.linear.weight().narrow(1, self.arm_dof, td)?;
        Ok(Some(f.matmul(&w.t()?)?))
    }

    /// `token` `[B, proj_dim]` in the tactile arm's slot of `[B, arms · proj_dim]`,
    /// zeros in the others': what adds a tactile token to [`Self::forward`]'s tokens.
    pub fn on_tactile_arm(&self, token: &Tensor) -> Result<Tensor> {
        let zeros = token.zeros_like()?;
        let per_arm: Vec<&Tensor> = (0..self.arms)
            .map(|a| if a == self.tactile_arm { token } else { &zeros })
            .collect();
        Tensor::cat(&per_arm, 1)
    }
}

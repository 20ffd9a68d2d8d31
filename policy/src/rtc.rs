//! Real-time chunking (Black, Galliker & Levine 2025, "Real-Time Execution of Action
//! Chunking Flow Policies"): a chunk sampled so that it continues the actions still
//! queued from the previous one.
//!
//! While a chunk is being computed the robot keeps executing its queue. The new
//! chunk's step `i` is meant for the same tick as the queue's step `i`: the first
//! `d` steps (the inference delay) will have been executed from the queue by the time
//! the chunk arrives, so they are frozen; the rest of the overlap is followed with a
//! weight that decays to 0 at the queue's end. Sampling stays a flow-matching
//! integration; each velocity gets a guidance term (ΠGDM's, the paper's Eq. 2–5):
//!
//! `v' = v + min(β, (1 − τ) / (τ r_τ²)) · ((Y − Â¹)ᵀ diag(W)) ∂Â¹/∂A^τ`,
//! `Â¹ = A^τ + (1 − τ) v`, `r_τ² = (1 − τ)² / (τ² + (1 − τ)²)`,
//!
//! with `Y` the queued actions in the model's space and `W` the weights of
//! [`prefix_weights`]; the vector–Jacobian product comes from autograd. Conventions are
//! this crate's (and the paper's): `τ = 0` is noise, `τ = 1` data.

use candle_core::Tensor;

use crate::error::{PolicyError, Result};

/// The paper's clip on the guidance weight, `β = 5` (its experiments' value).
pub const MAX_GUIDANCE: f32 = 5.0;

/// What a new chunk must continue: the actions queued when its observation was taken.
#[derive(Debug, Clone, PartialEq)]
pub struct ChunkPrefix {
    /// Row-major `steps × action_dim` (degrees, gripper 0..100); step `i` is meant for
    /// the same tick as the new chunk's step `i`. May be shorter than the chunk.
    pub actions: Vec<f32>,
    /// Values per step.
    pub action_dim: usize,
    /// Steps executed from the queue before the new chunk arrives (`d`): frozen.
    pub delay: usize,
    /// Clip on the guidance weight (`β`; [`MAX_GUIDANCE`] as in the paper).
    pub max_guidance: f32,
}

impl ChunkPrefix {
    /// Steps the prefix covers.
    pub fn steps(&self) -> usize {
        self.actions.len() / self.action_dim.max(1)
    }

    /// Checks the shape against a policy's `action_dim` and the numbers; errors name
    /// the field.
    pub fn validate(&self, action_dim: usize) -> Result<()> {
        if self.action_dim != action_dim || !self.actions.len().is_multiple_of(action_dim.max(1)) {
            return Err(PolicyError::bad_input(
                "prefix.actions",
                format!(
                    "{} values of {} per step, expected whole steps of {action_dim}",
                    self.actions.len(),
                    self.action_dim
                ),
            ));
        }
        if let Some(i) = self.actions.iter().position(|v| !v.is_finite()) {
            return Err(PolicyError::bad_input(
                "prefix.actions",
                format!("value {i} is {}", self.actions[i]),
            ));
        }
        if !is_valid_guidance(self.max_guidance) {
            return Err(PolicyError::bad_input(
                "prefix.max_guidance",
                format!("{}: must be a finite number >= 0", self.max_guidance),
            ));
        }
        Ok(())
    }
}

/// Whether `b` can clip the guidance weight: a finite number >= 0 (0 is unguided).
pub fn is_valid_guidance(b: f32) -> bool {
    b.is_finite() && b >= 0.0
}

/// A prefix in the model's space, ready for [`crate::FlowModel::sample_guided`]
/// (made by [`crate::FlowModel::guide`]).
#[derive(Debug, Clone)]
pub struct Guide {
    /// `Y`, `[B, K·A]` (normalised, step-major).
    pub target: Tensor,
    /// `W` per value, `[B, K·A]` (0 past the prefix and on values the task ignores).
    pub weights: Tensor,
    /// `β`.
    pub max_guidance: f32,
}

/// The soft mask `W` over a chunk of `chunk_len` steps (the paper's Eq. 5): 1 for the
/// `delay` frozen steps, then `c_i (e^{c_i} − 1) / (e − 1)` with
/// `c_i = (overlap − i) / (overlap − delay + 1)` up to the end of the `overlap` queued
/// steps, 0 after. `delay` is capped at `overlap`.
pub fn prefix_weights(delay: usize, overlap: usize, chunk_len: usize) -> Vec<f32> {
    let overlap = overlap.min(chunk_len);
    let delay = delay.min(overlap);
    let e = std::f64::consts::E;
    (0..chunk_len)
        .map(|i| {
            if i < delay {
                1.0
            } else if i < overlap {
                let c = (overlap - i) as f64 / (overlap - delay + 1) as f64;
                (c * (c.exp() - 1.0) / (e - 1.0)) as f32
            } else {
                0.0
            }
        })
        .collect()
}

/// The guidance weight at flow time `tau`: `min(β, (1 − τ) / (τ r_τ²))`, which is
/// `(τ² + (1 − τ)²) / (τ (1 − τ))`; `β` at `τ = 0` and `τ = 1`.
pub fn guidance_weight(tau: f32, max_guidance: f32) -> f32 {
    let (t, s) = (f64::from(tau), 1.0 - f64::from(tau));
    if t <= 0.0 || s <= 0.0 {
        return max_guidance;
    }
    ((t * t + s * s) / (t * s)).min(f64::from(max_guidance)) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_freeze_the_delay_and_fade_over_the_overlap() {
        let w = prefix_weights(3, 10, 50);
        assert_eq!(w.len(), 50);
        assert!(w[..3].iter().all(|&x| x == 1.0));
        // c = 7/8 at i = 3: 0.875 (e^0.875 − 1) / (e − 1) by hand
        let by_hand = 0.875 * (0.875f64.exp() - 1.0) / (std::f64::consts::E - 1.0);
        assert!((f64::from(w[3]) - by_hand).abs() < 1e-6, "{}", w[3]);
        assert!(w[3..10].windows(2).all(|p| p[1] < p[0]), "{w:?}");
        assert!(w[9] > 0.0 && w[10..].iter().all(|&x| x == 0.0));
        // a queue longer than the chunk, or a delay past the queue
        assert_eq!(prefix_weights(0, 80, 4).len(), 4);
        assert_eq!(prefix_weights(9, 5, 8), [1., 1., 1., 1., 1., 0., 0., 0.]);
        assert!(prefix_weights(0, 0, 6).iter().all(|&x| x == 0.0));
    }

    #[test]
    fn guidance_is_clipped_where_the_noise_dominates() {
        assert_eq!(guidance_weight(0.0, 5.0), 5.0);
        // τ = 0.5: (0.25 + 0.25) / 0.25 = 2
        assert!((guidance_weight(0.5, 5.0) - 2.0).abs() < 1e-6);
        // τ = 0.1: (0.01 + 0.81) / 0.09 = 9.1, clipped
        assert_eq!(guidance_weight(0.1, 5.0), 5.0);
        assert!((guidance_weight(0.1, 20.0) - 0.82 / 0.09).abs() < 1e-4);
    }

    #[test]
    fn a_misshapen_prefix_is_refused_by_name() {
        let p = ChunkPrefix {
            actions: vec![0.0; 7],
            action_dim: 12,
            delay: 0,
            max_guidance: MAX_GUIDANCE,
        };
        let e = p.validate(12).unwrap_err().to_string();
        assert!(e.contains("prefix.actions"), "{e}");
        let p = ChunkPrefix {
            actions: vec![f32::NAN; 12],
            ..p
        };
        assert!(p.validate(12).unwrap_err().to_string().contains("NaN"));
    }
}

//! The [`Policy`] trait, and a dummy policy for tests.

use crate::error::{PolicyError, Result};
use crate::observation::{ActionChunk, InputSpec, Observation};
use crate::rtc::ChunkPrefix;

/// A policy: observations in, action chunks out. It may run on the twin or on the
/// real robot; nothing here knows which.
pub trait Policy {
    /// Which optional observation inputs the policy reads.
    fn inputs(&self) -> InputSpec;

    /// Steps per returned chunk and values per step.
    fn chunk_shape(&self) -> (usize, usize);

    /// The next action chunk (`chunk_len × action_dim`, degrees, gripper 0..100)
    /// for an observation. Errors name a missing or misshapen input.
    fn act(&mut self, obs: &Observation) -> Result<ActionChunk>;

    /// Whether [`Policy::act_continuing`] continues its prefix (default: no, and a
    /// closed loop then merges this policy's chunks as it would without real-time
    /// chunking).
    fn continues_prefix(&self) -> bool {
        false
    }

    /// The next chunk when the robot is still executing `prefix` (real-time chunking,
    /// [`crate::rtc`]): the chunk should continue it. Policies that cannot inpaint
    /// answer as [`Policy::act`] does (the default).
    fn act_continuing(&mut self, obs: &Observation, prefix: &ChunkPrefix) -> Result<ActionChunk> {
        let _ = prefix;
        self.act(obs)
    }

    /// Forgets per-episode state; call before each episode.
    fn reset(&mut self);
}

/// Checks that `obs` carries every input `spec` asks for.
pub fn check_inputs(spec: InputSpec, obs: &Observation) -> Result<()> {
    if spec.tactile && obs.tactile.is_none() {
        return Err(PolicyError::bad_input(
            "observation.tactile",
            "missing (the policy reads tactile maps)",
        ));
    }
    if spec.images && obs.images.is_none() {
        return Err(PolicyError::bad_input(
            "observation.images",
            "missing (the policy reads camera frames)",
        ));
    }
    if spec.object_pose && obs.object_pose.is_none() {
        return Err(PolicyError::bad_input(
            "observation.object_pose",
            "missing (the policy reads object poses)",
        ));
    }
    Ok(())
}

/// Holds the current joint state for a whole chunk: the arms stay where they are.
/// Reads joint state only; ships for tests and as the "do nothing" reference.
#[derive(Debug, Clone, PartialEq)]
pub struct HoldPolicy {
    /// Steps per chunk.
    pub chunk_len: usize,
    /// Values per step (the joint state's length).
    pub action_dim: usize,
}

impl Policy for HoldPolicy {
    fn inputs(&self) -> InputSpec {
        InputSpec::default()
    }

    fn chunk_shape(&self) -> (usize, usize) {
        (self.chunk_len, self.action_dim)
    }

    fn act(&mut self, obs: &Observation) -> Result<ActionChunk> {
        if obs.joint_state.len() != self.action_dim {
            return Err(PolicyError::bad_input(
                "observation.joint_state",
                format!(
                    "{} values, expected {}",
                    obs.joint_state.len(),
                    self.action_dim
                ),
            ));
        }
        Ok(ActionChunk {
            chunk_len: self.chunk_len,
            action_dim: self.action_dim,
            actions: obs.joint_state.repeat(self.chunk_len),
        })
    }

    fn reset(&mut self) {}
}

//! [`ModelConfig`]: the flow-matching policy's architecture and input conventions, with
//! its kinds ([`PolicyKind`], [`ObsMode`]), its tasks ([`TaskConfig`]) and the sampling
//! noise scale ([`NOISE_SCALE`]).
//!
//! It holds a [`Normalization`] and an optional [`RewardCondition`] (sibling modules)
//! and reads the observation layout.

use serde::{Deserialize, Serialize};

use super::normalization::Normalization;
use super::reward_condition::RewardCondition;
use crate::error::{PolicyError, Result};
use crate::observation::{ARM_DOF, ARMS, CHUNK_LEN, ENV_STATE_DIM, TACTILE_ARM, arm_dof_mask};

/// Which of the paper's three models a network is. Baseline and student share one
/// architecture (no tactile input); the teacher adds the dual tactile encoder and
/// the tactile columns of the state projection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PolicyKind {
    /// Plain flow matching on demonstrations, no tactile input (θ0 of SA-RWFM).
    Baseline,
    /// SA-RWFM teacher: tactile-conditioned, reward-weighted.
    Teacher,
    /// Tactile-distilled student: the baseline's architecture, teacher-initialised.
    Student,
}

impl PolicyKind {
    /// Whether this kind reads tactile maps.
    pub fn uses_tactile(self) -> bool {
        self == Self::Teacher
    }
}

/// How the observation encoder sees the scene (the VLM's place in SmolVLA).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObsMode {
    /// Joint state and object pose through an MLP: a fast stand-in for vision.
    State,
    /// A small CNN over low-resolution camera frames.
    Images,
}

/// One task the policy knows: its name and which action values it trains on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    /// Scenario name (`egg`, `jar`, `waffles`).
    pub name: String,
    /// Degree-of-freedom mask, `action_dim` values of 0 or 1 (the paper's
    /// `m_{i,j}`). Masked values do not enter the loss, and at inference the policy
    /// holds them at the current joint state.
    pub dof_mask: Vec<f32>,
}

fn unit_noise_scale() -> f32 {
    1.0
}

/// A sampling noise scale must be a finite number ≥ 0; the error names `key`.
pub fn check_noise_scale(s: f32, key: &str) -> Result<()> {
    if s.is_finite() && s >= 0.0 {
        Ok(())
    } else {
        Err(PolicyError::bad_config(
            key,
            format!("{s}: must be a finite number >= 0"),
        ))
    }
}

/// Largest value of any size in a [`ModelConfig`] (widths, counts, steps, image
/// sides): 2^16, thousands of times the sizes trained here.
pub const MAX_SIZE: usize = 1 << 16;

/// The sampling noise scale of new models, see [`ModelConfig::noise_scale`].
///
/// Chosen on validation seeds, never the reported ones (docs/decisions.md#d20):
/// `reproduce --scale paper`'s baseline, teacher and student (seeds 2000-2019, 60
/// trials each): at 0 / 0.1 / 0.25 successes 35 + 41 + 38 = 114, 35 + 42 + 38 = 115 and
/// 37 + 37 + 36 = 110 (0.5: baseline 26, teacher 25), so 0.1; on the test seeds
/// 1000-1019 and the reproduce seeds it gave 121 and 116 against 0.25's 118 and 113.
/// Before (docs/experiments/07-noise-scale-and-ema.md, briefer models) 0 and 0.25 tied and 0.25 was kept for its worst
/// case. Why low: the tasks tolerate about one gripper unit (≈4 N of grip), while
/// chunks sampled at scale 1 spread over several units, so samples nearer the mode
/// fail less; 0.1 keeps sampling stochastic.
pub const NOISE_SCALE: f32 = 0.1;

/// The flow-matching policy's architecture and input conventions.
///
/// Sizes: the state projection is `W ∈ R^{proj_dim × (arm_dof [+ tactile_dim])}`
/// (32 × 134 for the teacher, 32 × 6 for baseline and student, as in the paper),
/// applied per arm; the velocity network is a transformer over the chunk's
/// `chunk_len` per-step action tokens, conditioned on the context by adaLN-Zero.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Baseline, teacher or student.
    pub kind: PolicyKind,
    /// Observation encoder mode.
    pub obs_mode: ObsMode,
    /// Arms (2); the state is `arms · arm_dof` values.
    pub arms: usize,
    /// Joints per arm (6): the paper's `d_a`, the proprio columns of `W_T`.
    pub arm_dof: usize,
    /// Which arm carries the tactile pads (1 = right); its state token gets the
    /// tactile embedding, the other arms' get zeros.
    pub tactile_arm: usize,
    /// Action values per step (12).
    pub action_dim: usize,
    /// Steps per chunk, the paper's `K` (50).
    pub chunk_len: usize,
    /// Environment-state values in `state` mode (15: object pose, carton lid pose and
    /// angle; see [`crate::observation::ENV_STATE_NAMES`]).
    pub object_dim: usize,
    /// Camera names in `images` mode, in input order.
    pub cameras: Vec<String>,
    /// Image height fed to the CNN (px, a multiple of 8).
    pub image_height: usize,
    /// Image width fed to the CNN (px, a multiple of 8).
    pub image_width: usize,
    /// Tasks, by index.
    pub tasks: Vec<TaskConfig>,
    /// Task embedding width.
    pub task_dim: usize,
    /// Observation feature width.
    pub obs_dim: usize,
    /// State projection output width (32, SmolVLA's `max_state_dim`).
    pub proj_dim: usize,
    /// Tactile embedding width `f` (128).
    pub tactile_dim: usize,
    /// Context width (the conditioning vector of the velocity network).
    pub ctx_dim: usize,
    /// Width of each action token in the velocity network.
    pub hidden_dim: usize,
    /// Transformer blocks in the velocity network.
    pub blocks: usize,
    /// Attention heads per block (`hidden_dim` must be a multiple).
    pub heads: usize,
    /// Hidden-layer expansion of each block's MLP.
    pub mlp_ratio: usize,
    /// Sinusoidal flow-time embedding width (even).
    pub time_dim: usize,
    /// Euler steps per sampled chunk (10).
    pub euler_steps: usize,
    /// Standard deviation of the starting noise when sampling a chunk, `x_0 ~
    /// N(0, s²I)`: 1 draws from the distribution the model was trained on; below 1
    /// samples nearer its mode (the "temperature" of diffusion and flow policies).
    /// Checkpoints without the key sample at 1. Training always uses 1.
    #[serde(default = "unit_noise_scale")]
    pub noise_scale: f32,
    /// Input and output normalisation.
    pub norm: Normalization,
    /// The reward as a condition of the action expert (SA-RWFM teacher and its
    /// student; `None` for the baseline and for checkpoints without the key).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward_condition: Option<RewardCondition>,
    /// Student only: a head that predicts the teacher's tactile token from the
    /// student's own inputs (the abstract's "distill a compact tactile token ... and
    /// train a student VLA to predict that token from vision and state"), added to
    /// the tactile arm's state token where the teacher adds `W_T[:, d_a:] f`.
    /// Checkpoints without the key have none.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub tactile_token: bool,
}

impl ModelConfig {
    /// The default bimanual SO-101 model of a kind and observation mode: K = 50,
    /// 12-D actions, three tasks (`egg` bimanual; `jar`, `waffles` right arm only;
    /// sorted as the scenarios folder lists them).
    pub fn so101(kind: PolicyKind, obs_mode: ObsMode) -> Self {
        let right = arm_dof_mask(false, true).to_vec();
        let both = arm_dof_mask(true, true).to_vec();
        let task = |name: &str, m: &Vec<f32>| TaskConfig {
            name: name.to_string(),
            dof_mask: m.clone(),
        };
        let object_dim = ENV_STATE_DIM;
        Self {
            kind,
            obs_mode,
            arms: ARMS,
            arm_dof: ARM_DOF,
            tactile_arm: TACTILE_ARM,
            action_dim: ARMS * ARM_DOF,
            chunk_len: CHUNK_LEN,
            object_dim,
            cameras: vec!["top".into(), "wrist_left".into(), "wrist_right".into()],
            image_height: 48,
            image_width: 64,
            tasks: vec![
                task("egg", &both),
                task("jar", &right),
                task("waffles", &right),
            ],
            task_dim: 32,
            obs_dim: 128,
            proj_dim: 32,
            tactile_dim: 128,
            ctx_dim: 256,
            hidden_dim: 64,
            blocks: 3,
            heads: 4,
            mlp_ratio: 2,
            time_dim: 64,
            euler_steps: 10,
            noise_scale: NOISE_SCALE,
            reward_condition: None,
            tactile_token: false,
            norm: Normalization::so101(ARMS * ARM_DOF, ARMS * ARM_DOF, object_dim),
        }
    }

    /// `n` starting-noise values for sampling: standard normal draws from `rng`
    /// scaled by [`ModelConfig::noise_scale`].
    pub fn sampling_noise(&self, rng: &mut haptic_common::SeededRng, n: usize) -> Vec<f32> {
        self.scaled_noise(rng, n, self.noise_scale)
    }

    /// [`ModelConfig::sampling_noise`] at another scale.
    pub fn scaled_noise(&self, rng: &mut haptic_common::SeededRng, n: usize, s: f32) -> Vec<f32> {
        let mut x0 = rng.normal_vec(n);
        if s != 1.0 {
            x0.iter_mut().for_each(|v| *v *= s);
        }
        x0
    }

    /// Joint state values (`arms · arm_dof`).
    pub fn state_dim(&self) -> usize {
        self.arms * self.arm_dof
    }

    /// Values in one flattened chunk (`chunk_len · action_dim`).
    pub fn chunk_values(&self) -> usize {
        self.chunk_len * self.action_dim
    }

    /// Input width of the state projection: `arm_dof`, plus `tactile_dim` for the
    /// teacher (the paper's 6 + 128 = 134).
    pub fn state_proj_in(&self) -> usize {
        self.arm_dof
            + if self.kind.uses_tactile() {
                self.tactile_dim
            } else {
                0
            }
    }

    /// The task index of a scenario name.
    pub fn task_index(&self, name: &str) -> Option<usize> {
        self.tasks.iter().position(|t| t.name == name)
    }

    /// Checks sizes and normalisation lengths; errors name the key.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("model.arms", self.arms),
            ("model.arm_dof", self.arm_dof),
            ("model.action_dim", self.action_dim),
            ("model.chunk_len", self.chunk_len),
            ("model.task_dim", self.task_dim),
            ("model.obs_dim", self.obs_dim),
            ("model.proj_dim", self.proj_dim),
            ("model.tactile_dim", self.tactile_dim),
            ("model.ctx_dim", self.ctx_dim),
            ("model.hidden_dim", self.hidden_dim),
            ("model.heads", self.heads),
            ("model.mlp_ratio", self.mlp_ratio),
            ("model.time_dim", self.time_dim),
            ("model.euler_steps", self.euler_steps),
        ];
        for (key, v) in positive {
            if v == 0 {
                return Err(PolicyError::bad_config(key, "must be at least 1"));
            }
        }
        // a checkpoint's config is outside input: sizes far above any model trained
        // here are refused, so that the sums and products of sizes cannot overflow
        // (`obs_dim + task_dim + arms · proj_dim` did, for a task_dim of 2^63 - 1)
        let bounded = [
            ("model.object_dim", self.object_dim),
            ("model.tactile_arm", self.tactile_arm),
            ("model.blocks", self.blocks),
            ("model.image_height", self.image_height),
            ("model.image_width", self.image_width),
            ("model.cameras", self.cameras.len()),
            ("model.tasks", self.tasks.len()),
        ];
        for (key, v) in positive.into_iter().chain(bounded) {
            if v > MAX_SIZE {
                return Err(PolicyError::bad_config(
                    key,
                    format!("{v}: at most {MAX_SIZE}"),
                ));
            }
        }
        if !self.time_dim.is_multiple_of(2) {
            return Err(PolicyError::bad_config("model.time_dim", "must be even"));
        }
        if !self.hidden_dim.is_multiple_of(self.heads) {
            return Err(PolicyError::bad_config(
                "model.hidden_dim",
                format!(
                    "{} is not a multiple of model.heads = {}",
                    self.hidden_dim, self.heads
                ),
            ));
        }
        if self.tactile_arm >= self.arms {
            return Err(PolicyError::bad_config(
                "model.tactile_arm",
                format!("{} but there are {} arms", self.tactile_arm, self.arms),
            ));
        }
        if self.tasks.is_empty() {
            return Err(PolicyError::bad_config(
                "model.tasks",
                "needs at least one task",
            ));
        }
        for (i, t) in self.tasks.iter().enumerate() {
            if t.dof_mask.len() != self.action_dim {
                return Err(PolicyError::bad_config(
                    format!("model.tasks[{i}].dof_mask"),
                    format!(
                        "{} values, expected action_dim = {}",
                        t.dof_mask.len(),
                        self.action_dim
                    ),
                ));
            }
            if t.dof_mask.iter().any(|&m| m != 0.0 && m != 1.0)
                || t.dof_mask.iter().all(|&m| m == 0.0)
            {
                return Err(PolicyError::bad_config(
                    format!("model.tasks[{i}].dof_mask"),
                    "values must be 0 or 1, at least one 1",
                ));
            }
        }
        if self.obs_mode == ObsMode::Images {
            if self.cameras.is_empty() {
                return Err(PolicyError::bad_config(
                    "model.cameras",
                    "images mode needs a camera",
                ));
            }
            // three stride-2 convolutions; candle's conv2d backward pads rows and
            // columns alike, so both sides must stay even through them
            for (key, v) in [
                ("model.image_height", self.image_height),
                ("model.image_width", self.image_width),
            ] {
                if v == 0 || !v.is_multiple_of(8) {
                    return Err(PolicyError::bad_config(
                        key,
                        format!("{v} px: must be a positive multiple of 8"),
                    ));
                }
            }
        }
        check_noise_scale(self.noise_scale, "model.noise_scale")?;
        if self.tactile_token && self.kind != PolicyKind::Student {
            return Err(PolicyError::bad_config(
                "model.tactile_token",
                format!(
                    "a {:?} model: only a student predicts the teacher's tactile token",
                    self.kind
                ),
            ));
        }
        if let Some(rc) = &self.reward_condition {
            rc.validate(self.tasks.len())?;
        }
        self.norm
            .validate(self.state_dim(), self.action_dim, self.object_dim)
    }
}

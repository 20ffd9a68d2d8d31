//! `haptic-policy`: policies for the haptic twin, observations in, action chunks out.
//!
//! This crate never depends on the simulator: a [`Policy`] maps an [`Observation`]
//! (joint state, optional camera frames, optional tactile maps, task) to an
//! [`ActionChunk`] and could drive the real robot. It holds the paper's models:
//!
//! * [`FlowModel`] — a flow-matching action expert in candle (SmolVLA's idea at
//!   laptop scale): observation encoder (`state` or `images` mode), task embedding,
//!   the dual tactile encoder, the per-arm state projection `W_T ∈ R^{32×134}` over
//!   `[q; f]`, and a velocity network over chunks of `K = 50` steps;
//! * training primitives — [`Trainer`] for the baseline (plain flow matching), the
//!   SA-RWFM teacher (Algorithm 1, [`sarwfm`]) and the distilled student
//!   ([`distill`]); checkpoints ([`checkpoint`]); a loss CSV ([`LossCsv`]);
//! * [`FlowPolicy`] — a model behind the [`Policy`] trait; [`HoldPolicy`] — a dummy;
//! * [`rtc`] — real-time chunking: a chunk sampled to continue the actions still
//!   queued ([`Policy::act_continuing`]);
//! * [`mod@bench`] — inference timing.
//!
//! Data path: `Sample`s → [`Batch::from_samples`] → `Trainer::*_step` →
//! [`Trainer::save`] → [`FlowPolicy::from_checkpoint`] → [`Policy::act`].
//!
//! Determinism: every random number (weights, noise, flow times) comes from
//! [`SeededRng`]; the same seeds give the same weights and samples bit for bit.

#![warn(missing_docs)]

pub mod batch;
pub mod bench;
pub mod checkpoint;
pub mod companding;
pub mod config;
pub mod distill;
pub mod error;
pub mod flow_matching;
pub mod flow_policy;
pub mod loss_log;
pub mod model;
pub mod observation;
pub mod optim;
pub mod params;
pub mod policy;

pub mod rtc;
pub mod sarwfm;
pub mod train;
pub mod train_config;

pub use batch::{Batch, ObsTensors, Sample};
pub use bench::matmul_kernel;
pub use checkpoint::{CheckpointMeta, TrainState, load_model, save_model};
pub use config::{ModelConfig, Normalization, ObsMode, PolicyKind, RewardCondition, TaskConfig};
pub use error::{PolicyError, Result};
pub use flow_policy::FlowPolicy;
pub use haptic_common::SeededRng;
pub use loss_log::LossCsv;
pub use model::FlowModel;
pub use observation::{
    ARM_DOF, ARMS, ActionChunk, BIMANUAL_DOF, CHUNK_LEN, CameraFrame, ENV_STATE_DIM,
    ENV_STATE_NAMES, InputSpec, JOINT_NAMES, Observation, TACTILE_ARM, TACTILE_PADS, TAXEL_COLS,
    TAXEL_ROWS, TactileMaps, arm_dof_mask,
};
pub use optim::{AdamW, AdamWConfig};
pub use params::ParamStore;
pub use policy::{HoldPolicy, Policy};
pub use rtc::ChunkPrefix;
pub use sarwfm::{RewardScores, RwfmConfig, SampleWeights};
pub use train::{StepStats, Trainer, prefer_unpooled_elementwise};
pub use train_config::TrainConfig;

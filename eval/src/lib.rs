//! `haptic-eval`, the evaluation stage. Closed-loop evaluation: policies in the twin
//! on the paper's tasks, scored by the paper's success criteria, with honest error
//! bars.
//!
//! [`run`] takes an [`EvalConfig`] (policies, scenarios, trials, seed, loop mode) and
//! returns an [`EvalReport`]; [`report`] writes it as Markdown, JSON, CSV, JUnit and
//! a bar chart PNG (`haptic_viz::chart`). The `eval` and `reproduce` commands both call them.
//!
//! Protocol:
//! - **Paired trials**: trial `i` of every task runs with seed `seed + i` for every
//!   policy, so all policies meet the same randomised objects.
//! - Each (policy, task, trial) runs in its own episode with its own policy instance
//!   ([`runner`]), on `jobs` threads; results are kept in plan order (policy, task,
//!   trial), so the report is the same bit for bit for any number of jobs.
//! - Per policy and task: successes / trials, a Wilson 95 % interval, the failure
//!   breakdown ([`FailureKind`]), mean peak pad force, mean episode reward; an exact
//!   McNemar test between each pair of policies, per task and pooled ([`stats`]).
//! - **Mean episode reward**: the paper's tactile safety reward `R_episode` (§III-A),
//!   calibrated once over every trial of the run, all policies together, so the
//!   policies' rewards share one scale and are comparable within a report (not
//!   across reports).
//! - The `Mean %` column is the unweighted mean of the task success rates.
//! - **Journal**: with a [`Journal`] ([`run_journaled`]; `eval --out DIR`), each
//!   finished trial is committed to `DIR/trials/` at once, and an interrupted
//!   evaluation resumed from there runs only the missing trials, its report the same
//!   bit for bit ([`journal`]). [`run_shard`] runs one shard's share of the plan into
//!   its journal (`eval --shard I/N`); the shards' journals gathered in one folder
//!   and resumed there give the unsharded report (`eval merge`).
//! - **Sensor**: tactile policies read the shipped sensor unless
//!   [`LoopConfig::sensor`] names another ([`sensor`]); nothing else depends on it.
//! - **Perturbations**: with [`LoopConfig::perturb`] each trial draws physical
//!   parameters (object friction, mass and strength, gripper torque, servo gains,
//!   latency) from its seed, the same for every policy ([`perturb`]); the values go
//!   into each trial's result.
//! - **Sweeps**: [`sweep`] repeats an evaluation at each point of a grid or a Latin
//!   hypercube of parameter values, the same trials at every point, and ranks the
//!   parameters by how far they move each policy (`haptic-twin sweep`).
//!
//! The crate root holds only the modules and the re-exports of the names callers use:
//! the report types (`summary`), what to evaluate (`config`), running an evaluation
//! (`evaluate`), its journal ([`journal`]) and the gates (`gate`).

mod config;
pub mod error;
mod evaluate;
mod gate;
pub mod journal;
pub mod perturb;
pub mod report;
pub mod runner;
pub mod sensor;
pub mod spec;
pub mod stats;
mod summary;
pub mod sweep;

pub use config::EvalConfig;
pub use evaluate::{run, run_journaled, run_shard, run_with_progress};
pub use gate::{Gate, check_gates};
pub use journal::Journal;
pub use perturb::Perturbation;
pub use runner::{FailureKind, LoopConfig, Mode, RoundTrip, TrialResult, TrialRun, TrialTiming};
pub use sensor::Sensor;
pub use spec::{Driver, PolicyMaker, PolicySpec};
pub use stats::{
    PairedTest, RankSpread, Z_95, kendall_tau_b, mcnemar_exact, mmrv, pearson, tau_b_spread, wilson,
};
pub use summary::{Cell, EvalReport, PairedRow, PolicyMean, Settings, Timing};

pub use crate::error::{EvalError, Result};

//! `haptic-eval`: episodes, scripted experts, datasets, rewards, scoring and reports.
//!
//! Pipeline stages: **scenario** → twin → **episode → dataset → reward** → training →
//! **evaluation**. This crate joins `haptic-sim` (the twin) and `haptic-policy`.

pub mod dataset;
pub mod episode;
pub mod error;
pub mod evaluate;
pub mod expert;
pub mod grasp;
pub mod open_loop;
#[cfg(feature = "rerun")]
pub mod rerun_log;
pub mod reward;
pub mod scenario;
pub mod tactile_view;
pub mod training;
pub mod units;

pub use error::{EvalError, Result};

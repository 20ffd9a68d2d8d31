//! `haptic-viz`: pictures of every stage. Bar charts of reports ([`chart`]), learning
//! curves ([`curve`]), force–deflection curves of squeezes ([`force_curve`]), success against a swept parameter ([`sweep_chart`]), tactile maps as pictures ([`tactile_view`]) and Rerun
//! recordings of episodes and dataset replays (`rerun_log`, cargo feature `rerun`).
//!
//! The pictures are drawn with `plotters` into an RGB buffer ([`canvas`]) and saved
//! with [`haptic_common::Image::save_png`]; their labels are set in DejaVu Sans, read
//! at run time from Debian's `fonts-dejavu-core` ([`text`]).
//!
//! It reads what the other stages produce (episode records, datasets, rewards) and
//! changes none of it.

pub mod canvas;
pub mod chart;
pub mod curve;
pub mod error;
pub mod force_curve;
#[cfg(feature = "rerun")]
pub mod rerun_log;
pub mod sweep_chart;
pub mod tactile_view;
pub mod text;

pub use error::{Result, VizError};

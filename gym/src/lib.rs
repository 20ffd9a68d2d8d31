//! `gym_haptic_twin._internal`, the Rust half of the Python package: the twin's
//! episode as eval's closed loop steps it, for a thin `gymnasium.Env` in
//! `python/gym_haptic_twin/env.py`.
//!
//! Its parts: one episode stepped tick by tick (`core`: [`core::Core`], the GIL
//! released while the twin steps; [`core::step_many`] ticks several at once), what
//! Python sees of it (`views`: observations and infos, one env's or stacked), the cameras (`cameras`: [`cameras::Cameras`],
//! bound to the thread that made them), the tactile safety reward computed online
//! (`reward`), a trained checkpoint answering the env's observations
//! (`policy`: [`policy::FlowPolicy`]), and what the tests and benchmarks need beside (`extra`: the scripted
//! expert's servo targets, the Rust loop's own speed). Errors
//! become `ValueError` (bad input) or `RuntimeError` (the twin failed); no panic
//! crosses into Python.

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

mod cameras;
mod core;
mod extra;
mod policy;
mod reward;
mod views;

/// A `ValueError` naming what was wrong with the caller's input.
pub(crate) fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// A `RuntimeError` from a failure of the twin or the episode.
pub(crate) fn runtime_error(e: impl std::fmt::Display) -> PyErr {
    PyRuntimeError::new_err(e.to_string())
}

/// The Rust half of `gym_haptic_twin` (see the crate documentation).
#[pymodule]
fn _internal(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<core::Core>()?;
    m.add_class::<cameras::Cameras>()?;
    m.add_class::<policy::FlowPolicy>()?;
    m.add_function(wrap_pyfunction!(core::step_many, m)?)?;
    m.add_function(wrap_pyfunction!(extra::expert_targets, m)?)?;
    m.add_function(wrap_pyfunction!(extra::bench_rust_loop, m)?)?;
    m.add("CAMERAS", haptic_dataset::record::CAMERAS.to_vec())?;
    m.add(
        "JOINT_NAMES",
        haptic_policy::observation::JOINT_NAMES.to_vec(),
    )?;
    m.add(
        "ENV_STATE_NAMES",
        haptic_policy::observation::ENV_STATE_NAMES.to_vec(),
    )?;
    Ok(())
}

//! What the tests and benchmarks need beside the environment: the scripted expert's
//! episode as servo targets (to replay it through the environment and compare with
//! `haptic-twin rollout --expert`), and the speed of the Rust loop alone (the
//! benchmark's reference). Touches the twin through the expert and the episode.

use std::time::Instant;

use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use haptic_dataset::record::{FrameRecord, TACTILE_PER_TICK};
use haptic_eval::runner::{ClosedLoop, Tick};
use haptic_policy::observation::{
    BIMANUAL_DOF, ENV_STATE_DIM, TACTILE_PADS, TAXEL_COLS, TAXEL_ROWS, TactileMaps,
};
use haptic_sim::Side;
use haptic_tasks::episode::{Episode, RecordOptions};
use haptic_tasks::expert::{Fault, run_expert_targets};
use haptic_tasks::scenario::Scenario;
use haptic_tasks::units::to_lerobot;

use crate::{runtime_error, value_error};

fn scenario(name: &str) -> PyResult<Scenario> {
    Scenario::resolve(name).map_err(|e| value_error(e.to_string()))
}

/// The scripted expert's clean episode of `scenario` and `seed` (as `haptic-twin
/// rollout --expert` runs it): the servo targets each tick ran with, `(T, 12)`
/// float64 servo radians, and its outcome (`success`, `reason`, `steps`,
/// `qpos_digest`, `peak_force_n`). With `frames`, the outcome also holds the
/// episode's frames as `haptic-twin generate` records them (`frames`: a dict of
/// `(T, ...)` float32 arrays named as the dataset's features less `observation.`:
/// `state`, `environment_state`, `tactile`, `tactile_load`, `tactile_force`,
/// `tactile_120hz`), frame `t` the observation tick `t` started from.
#[pyfunction]
#[pyo3(signature = (scenario, seed, frames = false))]
pub fn expert_targets<'py>(
    py: Python<'py>,
    scenario: &str,
    seed: u64,
    frames: bool,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyDict>)> {
    let s = self::scenario(scenario)?;
    let record = frames.then(RecordOptions::default);
    let (o, rec, targets) = py
        .detach(|| run_expert_targets(&s, seed, Fault::None, record))
        .map_err(runtime_error)?;
    let rows = targets.len();
    let flat: Vec<f64> = targets.into_iter().flatten().collect();
    let arr = PyArray1::from_vec(py, flat)
        .reshape([rows, BIMANUAL_DOF])
        .map_err(runtime_error)?;
    let d = PyDict::new(py);
    d.set_item("success", o.success)?;
    d.set_item("reason", o.reason)?;
    d.set_item("steps", o.steps)?;
    d.set_item("qpos_digest", format!("{:016x}", o.qpos_hash))?;
    d.set_item("peak_force_n", o.peak_force_n)?;
    d.set_item("slip", o.slip)?;
    d.set_item("drop", o.drop)?;
    d.set_item("damage", o.damage)?;
    if frames {
        d.set_item("frames", frame_arrays(py, &rec.frames)?)?;
    }
    Ok((arr, d))
}

/// `frames`' values per feature, `(T, ...)` float32 arrays.
fn frame_arrays<'py>(py: Python<'py>, frames: &[FrameRecord]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let t = frames.len();
    let maps = |m: &TactileMaps| m.iter().flatten().flatten().copied().collect::<Vec<f32>>();
    let pads = [TACTILE_PADS, TAXEL_ROWS, TAXEL_COLS];
    let put = |name: &str, values: Vec<f32>, shape: &[usize]| -> PyResult<()> {
        let dims: Vec<usize> = std::iter::once(t).chain(shape.iter().copied()).collect();
        let a = PyArray1::from_vec(py, values)
            .reshape(dims)
            .map_err(runtime_error)?;
        d.set_item(name, a)
    };
    put(
        "state",
        frames.iter().flat_map(|f| f.state).collect(),
        &[BIMANUAL_DOF],
    )?;
    put(
        "environment_state",
        frames.iter().flat_map(|f| f.environment_state).collect(),
        &[ENV_STATE_DIM],
    )?;
    put(
        "tactile",
        frames.iter().flat_map(|f| maps(&f.tactile)).collect(),
        &pads,
    )?;
    put(
        "tactile_load",
        frames.iter().flat_map(|f| maps(&f.tactile_load)).collect(),
        &pads,
    )?;
    put(
        "tactile_force",
        frames.iter().flat_map(|f| f.pad_force).collect(),
        &[2],
    )?;
    put(
        "tactile_120hz",
        frames
            .iter()
            .flat_map(|f| f.tactile_120hz.iter().flat_map(maps))
            .collect(),
        &[TACTILE_PER_TICK, pads[0], pads[1], pads[2]],
    )?;
    Ok(d)
}

/// Control ticks per second of the Rust closed loop alone (`ClosedLoop::step`, no
/// Python), over `steps` ticks that hold the arms' starting targets, a new episode
/// (seeds `seed`, `seed + 1`, …) whenever one ends: the reference of
/// `scripts/bench-gym`, which times the same actions through the environment.
#[pyfunction]
pub fn bench_rust_loop(py: Python<'_>, scenario: &str, seed: u64, steps: usize) -> PyResult<f64> {
    let s = self::scenario(scenario)?;
    py.detach(|| -> haptic_eval::Result<f64> {
        let fresh = |seed: u64| -> haptic_eval::Result<(ClosedLoop, [f32; BIMANUAL_DOF])> {
            let ep = Episode::new(&s, seed)?;
            let hold = to_lerobot(
                &ep.ranges,
                ep.twin.targets(Side::Left)?,
                ep.twin.targets(Side::Right)?,
            );
            Ok((ClosedLoop::new(ep), hold))
        };
        let mut next = seed;
        let (mut cl, mut hold) = fresh(next)?;
        let t0 = Instant::now();
        for _ in 0..steps {
            let ended = !matches!(cl.step(&hold)?, Tick::Running) || cl.ep.timed_out();
            if ended {
                next += 1;
                (cl, hold) = fresh(next)?;
            }
        }
        Ok(steps as f64 / t0.elapsed().as_secs_f64())
    })
    .map_err(runtime_error)
}

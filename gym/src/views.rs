//! What Python sees of an env's episode (`core::Core`'s): its observation (the dataset's features
//! less `observation.`: `agent_pos`, `environment_state`, `tactile`, `tactile_load`,
//! `tactile_force`, `tactile_120hz`) and its info dict, for one env, or stacked for a
//! vector env: one `(N, ...)` array per observation key, and the infos merged the way
//! gymnasium's vector envs merge them (an array per key beside its `_key` mask).
//! Reads the episode; changes nothing.

use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use haptic_dataset::record::TACTILE_PER_TICK;
use haptic_policy::observation::{
    BIMANUAL_DOF, ENV_STATE_DIM, TACTILE_PADS, TAXEL_COLS, TAXEL_ROWS, TactileMaps,
};

use haptic_eval::runner::{ClosedLoop, FailureKind};
use haptic_tasks::episode::Episode;

use crate::runtime_error;

const PADS: [usize; 3] = [TACTILE_PADS, TAXEL_ROWS, TAXEL_COLS];

/// One observation's values.
pub(crate) struct ObsValues {
    agent_pos: [f32; BIMANUAL_DOF],
    environment_state: [f32; ENV_STATE_DIM],
    tactile: TactileMaps,
    tactile_load: TactileMaps,
    tactile_force: [f32; 2],
    tactile_120hz: [TactileMaps; TACTILE_PER_TICK],
}

/// One info dict's values.
pub(crate) struct InfoValues {
    is_success: bool,
    failure: Option<&'static str>,
    reason: String,
    peak_force_n: f64,
    pad_force_n: [f64; 2],
    damage: f64,
    integrity: String,
    slip: bool,
    drop: bool,
    steps: usize,
    clamped: usize,
    seed: u64,
    qpos_digest: String,
    /// Only in the info `reset` returns.
    start_qpos_digest: Option<String>,
}

impl ObsValues {
    /// `ep`'s observation now.
    pub(crate) fn of(ep: &Episode) -> PyResult<Self> {
        let (tactile, tactile_load) = ep.tactile_maps();
        Ok(ObsValues {
            agent_pos: ep.joint_state().map_err(runtime_error)?,
            environment_state: ep.environment_state().map_err(runtime_error)?,
            tactile,
            tactile_load,
            tactile_force: ep.pad_forces().map(|f| f as f32),
            tactile_120hz: ep.tactile_120hz(),
        })
    }
}

impl InfoValues {
    /// The info of `cl`'s episode now, which stands at `success` / `failure` /
    /// `reason` (with the start's qpos digest when `at_reset`).
    pub(crate) fn of(
        cl: &ClosedLoop,
        success: bool,
        failure: Option<FailureKind>,
        reason: &str,
        at_reset: bool,
    ) -> Self {
        let ep = &cl.ep;
        let name = &ep.scenario.task.object;
        let state = ep
            .damage
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, t)| t.state().clone());
        InfoValues {
            is_success: success,
            failure: failure.map(|f| f.name()),
            reason: reason.to_string(),
            peak_force_n: ep.peak_force_n,
            pad_force_n: ep.pad_forces(),
            damage: state.as_ref().map_or(0.0, |s| s.damage),
            integrity: state.as_ref().map_or("intact".to_string(), |s| {
                format!("{:?}", s.integrity).to_lowercase()
            }),
            slip: cl.watch.slip,
            drop: cl.watch.drop,
            steps: cl.ticks,
            clamped: cl.clamped,
            seed: ep.seed,
            qpos_digest: format!("{:016x}", ep.qpos_digest()),
            start_qpos_digest: at_reset.then(|| format!("{:016x}", ep.qpos_now_digest())),
        }
    }
}

/// Row-major values of tactile maps (maps, pads, rows, columns).
fn flat(maps: &[TactileMaps]) -> impl Iterator<Item = f32> + '_ {
    maps.iter().flatten().flatten().flatten().copied()
}

/// An array of `values` shaped `lead ++ shape` (`lead` empty for one env).
fn array<'py>(
    py: Python<'py>,
    values: Vec<f32>,
    lead: &[usize],
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let dims: Vec<usize> = lead.iter().chain(shape).copied().collect();
    Ok(PyArray1::from_vec(py, values)
        .reshape(dims)
        .map_err(runtime_error)?
        .into_any())
}

/// The observations as one dict: each key's values stacked in a leading dimension
/// of `obs.len()` when `stacked`, else the one observation's arrays.
pub(crate) fn observation_dict<'py>(
    py: Python<'py>,
    obs: &[ObsValues],
    stacked: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let lead: &[usize] = if stacked { &[obs.len()] } else { &[] };
    let d = PyDict::new(py);
    let put = |key: &str, values: Vec<f32>, shape: &[usize]| -> PyResult<()> {
        d.set_item(key, array(py, values, lead, shape)?)
    };
    put(
        "agent_pos",
        obs.iter().flat_map(|o| o.agent_pos).collect(),
        &[BIMANUAL_DOF],
    )?;
    put(
        "environment_state",
        obs.iter().flat_map(|o| o.environment_state).collect(),
        &[ENV_STATE_DIM],
    )?;
    put(
        "tactile",
        obs.iter()
            .flat_map(|o| flat(std::slice::from_ref(&o.tactile)))
            .collect(),
        &PADS,
    )?;
    put(
        "tactile_load",
        obs.iter()
            .flat_map(|o| flat(std::slice::from_ref(&o.tactile_load)))
            .collect(),
        &PADS,
    )?;
    put(
        "tactile_force",
        obs.iter().flat_map(|o| o.tactile_force).collect(),
        &[2],
    )?;
    put(
        "tactile_120hz",
        obs.iter().flat_map(|o| flat(&o.tactile_120hz)).collect(),
        &[TACTILE_PER_TICK, PADS[0], PADS[1], PADS[2]],
    )?;
    Ok(d)
}

/// One env's info dict.
pub(crate) fn info_dict<'py>(py: Python<'py>, i: &InfoValues) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("is_success", i.is_success)?;
    d.set_item("failure", i.failure)?;
    d.set_item("reason", i.reason.as_str())?;
    d.set_item("peak_force_n", i.peak_force_n)?;
    d.set_item("pad_force_n", i.pad_force_n.to_vec())?;
    d.set_item("damage", i.damage)?;
    d.set_item("integrity", i.integrity.as_str())?;
    d.set_item("slip", i.slip)?;
    d.set_item("drop", i.drop)?;
    d.set_item("steps", i.steps)?;
    d.set_item("clamped", i.clamped)?;
    d.set_item("seed", i.seed)?;
    d.set_item("qpos_digest", i.qpos_digest.as_str())?;
    if let Some(s) = &i.start_qpos_digest {
        d.set_item("start_qpos_digest", s.as_str())?;
    }
    Ok(d)
}

/// The infos of a vector env's step, merged as gymnasium's `VectorEnv._add_info`
/// merges them when every env has the same keys: per key an array over the envs
/// (bool, int64 and float64 for those types, object arrays otherwise: `failure`
/// (None or a name), the strings, `pad_force_n`'s lists) and a `_key` mask of all
/// `True`. Infos from `reset` (which carry `start_qpos_digest`) are not merged here.
pub(crate) fn merged_info_dict<'py>(
    py: Python<'py>,
    infos: &[InfoValues],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let n = infos.len();
    let put = |key: &str, a: Bound<'py, PyAny>| -> PyResult<()> {
        d.set_item(key, a)?;
        d.set_item(format!("_{key}"), PyArray1::from_vec(py, vec![true; n]))
    };
    let objects = |f: &dyn Fn(&InfoValues) -> PyResult<Py<PyAny>>| -> PyResult<Bound<'py, PyAny>> {
        let v = infos.iter().map(f).collect::<PyResult<Vec<Py<PyAny>>>>()?;
        Ok(PyArray1::from_vec(py, v).into_any())
    };
    let bools = |f: fn(&InfoValues) -> bool| {
        PyArray1::from_vec(py, infos.iter().map(f).collect::<Vec<bool>>()).into_any()
    };
    let floats = |f: fn(&InfoValues) -> f64| {
        PyArray1::from_vec(py, infos.iter().map(f).collect::<Vec<f64>>()).into_any()
    };
    let ints = |f: fn(&InfoValues) -> i64| {
        PyArray1::from_vec(py, infos.iter().map(f).collect::<Vec<i64>>()).into_any()
    };
    let text = |s: &str| -> PyResult<Py<PyAny>> { Ok(s.into_pyobject(py)?.into_any().unbind()) };
    put("is_success", bools(|i| i.is_success))?;
    put(
        "failure",
        objects(&|i| Ok(i.failure.into_pyobject(py)?.into_any().unbind()))?,
    )?;
    put("reason", objects(&|i| text(&i.reason))?)?;
    put("peak_force_n", floats(|i| i.peak_force_n))?;
    put(
        "pad_force_n",
        objects(&|i| {
            Ok(i.pad_force_n
                .to_vec()
                .into_pyobject(py)?
                .into_any()
                .unbind())
        })?,
    )?;
    put("damage", floats(|i| i.damage))?;
    put("integrity", objects(&|i| text(&i.integrity))?)?;
    put("slip", bools(|i| i.slip))?;
    put("drop", bools(|i| i.drop))?;
    put("steps", ints(|i| i.steps as i64))?;
    put("clamped", ints(|i| i.clamped as i64))?;
    put("seed", ints(|i| i.seed as i64))?;
    put("qpos_digest", objects(&|i| text(&i.qpos_digest))?)?;
    Ok(d)
}

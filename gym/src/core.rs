//! [`Core`], one scenario's episode for Python: `reset(seed)` builds the episode
//! exactly as `eval`'s trial with that seed does (`Episode::new`), `step(action)` runs
//! one control tick through `haptic_eval::runner::ClosedLoop` (eval's clamping,
//! invalid-action rule, grasp watching and ending rules) with the GIL released, and
//! both return numpy observations and an info dict. Touches the twin through the
//! episode.

use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use haptic_eval::runner::{ClosedLoop, FailureKind, MOVED_M, Tick, classify};
use haptic_policy::observation::{ARM_DOF, BIMANUAL_DOF};
use haptic_tasks::episode::Episode;
use haptic_tasks::scenario::Scenario;
use haptic_tasks::units::{ArmRanges, servo_to_lerobot};

use crate::reward::{OnlineReward, calibration_from_file, expert_calibration};
use crate::views::{self, InfoValues, ObsValues};
use crate::{runtime_error, value_error};

/// The loop of one episode, movable to another thread while the GIL is released.
///
/// `Episode` is not `Send` only through the two things it may carry that are bound to
/// a thread: a recorder's camera rig (an EGL context) and a tick hook (any closure).
/// [`Running::new`] is the only way to make one and starts from a fresh
/// `Episode::new`, and nothing here calls `Episode::record` or `set_tick_hook`, so
/// neither is ever present; everything else in it (MuJoCo's model and data, the pads,
/// the damage trackers) is plain owned data.
struct Running(ClosedLoop);

// SAFETY: see the type's documentation: the episode never holds a camera rig or a tick
// hook, the only members bound to a thread, and pyo3 hands out `&mut Core` to one
// thread at a time.
unsafe impl Send for Running {}
// SAFETY: shared access only reads MuJoCo's data (no interior mutability is reachable
// through `&ClosedLoop`).
unsafe impl Sync for Running {}

impl Running {
    fn new(scenario: &Scenario, seed: u64) -> haptic_tasks::Result<Self> {
        Ok(Running(ClosedLoop::new(Episode::new(scenario, seed)?)))
    }

    /// One tick (a method, so that a closure calling it captures the `Send` wrapper
    /// and not the loop inside).
    fn step(&mut self, command: &Command) -> haptic_eval::Result<Tick> {
        match command {
            Command::Dataset(a) => self.0.step(a),
            Command::Servo(t) => self.0.step_servo(t),
        }
    }
}

/// What a step returns to Python: `(observation, reward, terminated, truncated, info)`.
type Stepped<'py> = (Bound<'py, PyDict>, f64, bool, bool, Bound<'py, PyDict>);

/// How an episode stands after a step.
#[derive(Clone, Default)]
struct Status {
    terminated: bool,
    truncated: bool,
    success: bool,
    failure: Option<FailureKind>,
    reason: String,
}

/// One scenario's episodes, stepped as eval's closed loop steps them.
#[pyclass(module = "gym_haptic_twin._internal")]
pub struct Core {
    scenario: Scenario,
    ranges: ArmRanges,
    /// Actions are servo radians (float64) instead of LeRobot units (float32).
    servo: bool,
    terminate_on_success: bool,
    /// `reward` is 1 at a success and 0 otherwise, instead of `r_t`.
    sparse: bool,
    reward: Option<OnlineReward>,
    calibration: Option<std::path::PathBuf>,
    run: Option<Running>,
    /// Where the task object was placed (m), for telling a misplacement from a timeout.
    start: [f64; 3],
    status: Status,
    max_steps: usize,
    /// Episodes started so far (the cameras remake their renderer for each).
    generation: u64,
}

/// Control ticks until the time limit, counted as the twin's clock counts them (one
/// `timestep` added per physics step), so that it is the tick at which the episode's
/// own `timed_out` turns true.
fn ticks_to_limit(ep: &Episode) -> usize {
    let dt = ep.twin.timestep();
    let (mut t, mut n) = (0.0f64, 0usize);
    while t < ep.scenario.time_limit_s {
        for _ in 0..ep.substeps {
            t += dt;
        }
        n += 1;
    }
    n
}

#[pymethods]
impl Core {
    /// A scenario by name (`jar`, `waffles`, `egg`) or path (`my/task.toml`).
    /// `action_units`: `"dataset"` (LeRobot's degrees and 0..100, float32) or
    /// `"servo"` (servo radians, float64). `reward`: `"tactile"` (`r_t`) or
    /// `"sparse"`. `calibration`: a `calibration.json` for `r_t`.
    #[new]
    #[pyo3(signature = (scenario, action_units = "dataset", terminate_on_success = true, reward = "tactile", calibration = None))]
    fn new(
        py: Python<'_>,
        scenario: &str,
        action_units: &str,
        terminate_on_success: bool,
        reward: &str,
        calibration: Option<std::path::PathBuf>,
    ) -> PyResult<Self> {
        let servo = match action_units {
            "dataset" => false,
            "servo" => true,
            other => {
                return Err(value_error(format!(
                    "action_units = {other:?}: allowed are \"dataset\" (LeRobot units) and \"servo\" (servo radians)"
                )));
            }
        };
        let sparse = match reward {
            "tactile" => false,
            "sparse" => true,
            other => {
                return Err(value_error(format!(
                    "reward = {other:?}: allowed are \"tactile\" (the tactile safety reward r_t) and \"sparse\" (1 at success)"
                )));
            }
        };
        let scenario = Scenario::resolve(scenario).map_err(|e| value_error(e.to_string()))?;
        let (ranges, max_steps) = py
            .detach(|| Running::new(&scenario, 0).map(|r| (r.0.ep.ranges, ticks_to_limit(&r.0.ep))))
            .map_err(runtime_error)?;
        Ok(Core {
            scenario,
            ranges,
            servo,
            terminate_on_success,
            sparse,
            reward: None,
            calibration,
            run: None,
            start: [0.0; 3],
            status: Status::default(),
            max_steps,
            generation: 0,
        })
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> String {
        self.scenario.name.clone()
    }

    /// The task's instruction (the dataset's task string).
    #[getter]
    fn instruction(&self) -> String {
        self.scenario.instruction.clone()
    }

    /// Control rate (Hz).
    #[getter]
    fn control_hz(&self) -> f64 {
        self.scenario.control_hz
    }

    /// Control ticks until the scenario's time limit.
    #[getter]
    fn max_steps(&self) -> usize {
        self.max_steps
    }

    /// Lower and upper bound of each action value (the servo ranges, in the action
    /// units): inside them nothing is clamped.
    fn action_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let bound = |end: usize| -> Vec<f64> {
            (0..BIMANUAL_DOF)
                .map(|k| {
                    let (arm, j) = (k / ARM_DOF, k % ARM_DOF);
                    let r = self.ranges[arm][j];
                    if self.servo {
                        r[end]
                    } else {
                        f64::from(servo_to_lerobot(j, r, r[end]))
                    }
                })
                .collect()
        };
        (
            PyArray1::from_vec(py, bound(0)),
            PyArray1::from_vec(py, bound(1)),
        )
    }

    /// Starts the episode of `seed`, where eval's trial with that seed starts; returns
    /// the observation and the info.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
        if self.reward.is_none() && !self.sparse {
            let (scenario, file) = (&self.scenario, self.calibration.as_deref());
            let cal = py
                .detach(|| match file {
                    Some(f) => calibration_from_file(f),
                    None => expert_calibration(scenario),
                })
                .map_err(runtime_error)?;
            self.reward = Some(OnlineReward::new(cal));
        }
        let scenario = &self.scenario;
        let run = py
            .detach(|| Running::new(scenario, seed))
            .map_err(runtime_error)?;
        self.start = run.0.ep.task_object().pos;
        self.run = Some(run);
        self.generation += 1;
        self.status = Status::default();
        if let Some(r) = &mut self.reward {
            r.reset();
        }
        let obs = self.observation(py)?;
        let info = self.info(py, true)?;
        Ok((obs, info))
    }

    /// One control tick; returns `(observation, reward, terminated, truncated, info)`.
    /// `action`: 12 values, float32 LeRobot units (float64 servo radians with
    /// `action_units="servo"`).
    fn step<'py>(&mut self, py: Python<'py>, action: &Bound<'py, PyAny>) -> PyResult<Stepped<'py>> {
        let command = self.prepare(action)?;
        let reward = py.detach(|| self.advance(&command))?;
        self.finish(py, reward)
    }

    /// The episode's running qpos digest (eval's `qpos_hash`, 16 hex digits).
    fn qpos_digest(&self) -> PyResult<String> {
        Ok(format!("{:016x}", self.running()?.0.ep.qpos_digest()))
    }

    /// The current observation (as `reset` and `step` return it).
    fn observe<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.observation(py)
    }

    /// The current info (as `step` returns it).
    #[pyo3(name = "info")]
    fn info_now<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.info(py, false)
    }
}

/// Eval's failure kind and reason for an outcome of `cl`, whose task object was
/// placed at `start`.
fn classified(
    cl: &ClosedLoop,
    start: [f64; 3],
    o: &haptic_dataset::record::Outcome,
    timed_out: bool,
) -> PyResult<(Option<FailureKind>, String)> {
    let end = cl
        .ep
        .object_pos(&cl.ep.scenario.task.object)
        .map_err(runtime_error)?;
    let moved = (end[0] - start[0]).hypot(end[1] - start[1]) > MOVED_M;
    Ok(classify(o, moved, timed_out))
}

/// A checked action.
enum Command {
    Dataset([f32; BIMANUAL_DOF]),
    Servo([f64; BIMANUAL_DOF]),
}

impl Core {
    /// Checks `action` and that the episode can take a step: the command to run.
    fn prepare(&self, action: &Bound<'_, PyAny>) -> PyResult<Command> {
        let command = self.command(action)?;
        if self.status.terminated || self.status.truncated {
            return Err(runtime_error(
                "the episode has ended (terminated or truncated): call reset() first",
            ));
        }
        if self.run.is_none() {
            return Err(runtime_error("call reset() before step()"));
        }
        Ok(command)
    }

    fn run_mut(&mut self) -> PyResult<&mut Running> {
        self.run
            .as_mut()
            .ok_or_else(|| runtime_error("call reset() before step()"))
    }

    /// Runs one tick of `command` and settles it ([`Core::settle`]); no Python
    /// object is touched, so it runs with the GIL released.
    fn advance(&mut self, command: &Command) -> PyResult<f64> {
        let tick = self.run_mut()?.step(command).map_err(runtime_error)?;
        self.settle(tick)
    }

    /// What a tick came to: the episode's status (kept) and the step's reward.
    fn settle(&mut self, tick: Tick) -> PyResult<f64> {
        let start = self.start;
        let terminate_on_success = self.terminate_on_success;
        let run = self
            .run
            .as_mut()
            .ok_or_else(|| runtime_error("call reset() before step()"))?;
        let cl = &mut run.0;
        let ran = !matches!(tick, Tick::Invalid(_));
        let mut reward = 0.0;
        if ran && let Some(r) = &mut self.reward {
            let frame = cl.tactile.last().copied().unwrap_or_default();
            let closed = cl.closing.last().copied().unwrap_or(false);
            reward = r.step(&frame, closed);
        }
        let status = match tick {
            Tick::Running => {
                let timed_out = cl.ep.timed_out();
                let o = cl.judge().map_err(runtime_error)?;
                let (failure, reason) = classified(cl, start, &o, timed_out)?;
                Status {
                    truncated: timed_out,
                    failure: failure.filter(|_| timed_out),
                    reason,
                    ..Status::default()
                }
            }
            Tick::Ended(o) => {
                let (failure, reason) = classified(cl, start, &o, false)?;
                Status {
                    terminated: !o.success || terminate_on_success,
                    success: o.success,
                    failure,
                    reason,
                    ..Status::default()
                }
            }
            Tick::Invalid(msg) => Status {
                terminated: true,
                failure: Some(FailureKind::InvalidAction),
                reason: msg,
                ..Status::default()
            },
            Tick::Unstable(msg) => Status {
                terminated: true,
                failure: Some(FailureKind::Unstable),
                reason: msg,
                ..Status::default()
            },
        };
        if self.sparse {
            reward = if status.success { 1.0 } else { 0.0 };
        }
        self.status = status;
        Ok(reward)
    }

    /// The step's return to Python once [`Core::settle`] has run.
    fn finish<'py>(&self, py: Python<'py>, reward: f64) -> PyResult<Stepped<'py>> {
        let obs = self.observation(py)?;
        let info = self.info(py, false)?;
        Ok((
            obs,
            reward,
            self.status.terminated,
            self.status.truncated,
            info,
        ))
    }

    fn running(&self) -> PyResult<&Running> {
        self.run
            .as_ref()
            .ok_or_else(|| runtime_error("call reset() first"))
    }

    /// Episodes started so far.
    pub(crate) fn generation(&self) -> u64 {
        self.generation
    }

    /// The twin, for the cameras.
    pub(crate) fn twin_mut(&mut self) -> PyResult<&mut haptic_sim::Twin> {
        match self.run.as_mut() {
            Some(r) => Ok(&mut r.0.ep.twin),
            None => Err(runtime_error("call reset() before rendering")),
        }
    }

    /// The action as 12 finite values of the right type, or a `ValueError` naming
    /// what is wrong.
    fn command(&self, action: &Bound<'_, PyAny>) -> PyResult<Command> {
        let (kind, units) = if self.servo {
            ("float64", "servo radians")
        } else {
            ("float32", "LeRobot units")
        };
        let wrong = |what: String| {
            value_error(format!(
                "action: {what}; expected a 1-D {kind} array of {BIMANUAL_DOF} values ({units}: left arm 6, then right arm 6)"
            ))
        };
        let describe = || match (action.getattr("dtype"), action.getattr("shape")) {
            (Ok(d), Ok(s)) => format!("got dtype {d}, shape {s}"),
            _ => format!(
                "got {}",
                action
                    .get_type()
                    .name()
                    .map_or("?".into(), |n| n.to_string())
            ),
        };
        let values: Vec<f64> = if self.servo {
            let a: PyReadonlyArray1<f64> = action.extract().map_err(|_| wrong(describe()))?;
            a.as_slice().map_err(|_| wrong(describe()))?.to_vec()
        } else {
            let a: PyReadonlyArray1<f32> = action.extract().map_err(|_| wrong(describe()))?;
            let s = a.as_slice().map_err(|_| wrong(describe()))?;
            s.iter().map(|&v| f64::from(v)).collect()
        };
        if values.len() != BIMANUAL_DOF {
            return Err(wrong(format!("got {} values", values.len())));
        }
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return Err(wrong(format!(
                "{} (index {k}) is {}",
                haptic_policy::observation::JOINT_NAMES[k],
                values[k]
            )));
        }
        Ok(if self.servo {
            Command::Servo(std::array::from_fn(|k| values[k]))
        } else {
            Command::Dataset(std::array::from_fn(|k| values[k] as f32))
        })
    }

    fn observation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        views::observation_dict(py, &[self.observation_values()?], false)
    }

    fn info<'py>(&self, py: Python<'py>, at_reset: bool) -> PyResult<Bound<'py, PyDict>> {
        views::info_dict(py, &self.info_values(at_reset)?)
    }

    /// How the episode stands after the last step.
    fn status(&self) -> &Status {
        &self.status
    }

    /// The episode's observation now.
    fn observation_values(&self) -> PyResult<ObsValues> {
        ObsValues::of(&self.running()?.0.ep)
    }

    /// The episode's info now (with the start's qpos digest when `at_reset`).
    fn info_values(&self, at_reset: bool) -> PyResult<InfoValues> {
        let s = &self.status;
        Ok(InfoValues::of(
            &self.running()?.0,
            s.success,
            s.failure,
            &s.reason,
            at_reset,
        ))
    }
}

/// One control tick of each of `cores` (distinct envs), `actions[i]` for
/// `cores[i]`, the ticks run in parallel on the CPU's cores with the GIL released
/// (rayon) together with each step's reward and ending. Each episode's tick is the
/// one `Core::step` would run, so the results do not depend on how many run at once.
///
/// Returns each core's `step` result, in order; with `stacked`, one result for all:
/// `(observations, rewards, terminated, truncated, infos)` with each observation
/// key's arrays stacked (`(N, ...)`), `(N,)` arrays of the rest, and the infos merged
/// as gymnasium's vector envs merge them (see `views::merged_info_dict`).
#[pyfunction]
#[pyo3(signature = (cores, actions, stacked = false))]
pub fn step_many<'py>(
    py: Python<'py>,
    cores: Vec<Bound<'py, Core>>,
    actions: Vec<Bound<'py, PyAny>>,
    stacked: bool,
) -> PyResult<Bound<'py, PyAny>> {
    use rayon::prelude::*;
    if cores.len() != actions.len() {
        return Err(value_error(format!(
            "step_many: {} envs but {} actions",
            cores.len(),
            actions.len()
        )));
    }
    let mut refs = cores
        .iter()
        .map(|c| {
            c.try_borrow_mut()
                .map_err(|_| value_error("step_many: the same env twice, or an env in use"))
        })
        .collect::<PyResult<Vec<PyRefMut<'py, Core>>>>()?;
    let commands = refs
        .iter()
        .zip(&actions)
        .map(|(c, a)| c.prepare(a))
        .collect::<PyResult<Vec<Command>>>()?;
    // the ticks and their settling (reward, status) in parallel, the GIL released;
    // then the observations and infos, which are Python objects
    let mut cores: Vec<&mut Core> = refs.iter_mut().map(|c| &mut **c).collect();
    let rewards: Vec<PyResult<f64>> = py.detach(|| {
        cores
            .par_iter_mut()
            .zip(commands.par_iter())
            .map(|(core, command)| core.advance(command))
            .collect()
    });
    drop(cores);
    let rewards = rewards.into_iter().collect::<PyResult<Vec<f64>>>()?;
    if !stacked {
        let results = refs
            .iter()
            .zip(rewards)
            .map(|(core, reward)| core.finish(py, reward))
            .collect::<PyResult<Vec<Stepped<'py>>>>()?;
        return Ok(results.into_pyobject(py)?.into_any());
    }
    let obs = refs
        .iter()
        .map(|c| c.observation_values())
        .collect::<PyResult<Vec<_>>>()?;
    let infos = refs
        .iter()
        .map(|c| c.info_values(false))
        .collect::<PyResult<Vec<_>>>()?;
    let flags = |f: fn(&Status) -> bool| {
        PyArray1::from_vec(
            py,
            refs.iter().map(|c| f(c.status())).collect::<Vec<bool>>(),
        )
    };
    Ok((
        views::observation_dict(py, &obs, true)?,
        PyArray1::from_vec(py, rewards),
        flags(|s| s.terminated),
        flags(|s| s.truncated),
        views::merged_info_dict(py, &infos)?,
    )
        .into_pyobject(py)?
        .into_any())
}

//! [`FlowPolicy`] for Python: a checkpoint of `haptic-twin train` (or `reproduce`)
//! answering the env's observations with action chunks, as `eval` asks it for them.
//! The observation dict is the env's (`agent_pos`, `environment_state`, `tactile`,
//! `pixels`), turned into the policy's `Observation` with the same values `eval`
//! builds from the episode, so a Python loop that executes each chunk whole and asks
//! again when it is used up (eval's sync mode, no latency) runs eval's trials. Touches
//! no twin: the policy crate only.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use haptic_policy::observation::{
    BIMANUAL_DOF, CameraFrame, ENV_STATE_DIM, Observation, TACTILE_PADS, TAXEL_COLS, TAXEL_ROWS,
    TactileMaps,
};
use haptic_policy::{FlowPolicy as Flow, Policy};

use crate::{runtime_error, value_error};

/// A flow-matching checkpoint as a Python object (`gym_haptic_twin.FlowPolicy`).
#[pyclass(module = "gym_haptic_twin._internal", name = "FlowPolicy")]
pub struct FlowPolicy {
    policy: Flow,
    tasks: Vec<String>,
    path: String,
}

/// The float32 values of `obs[key]`, checked for their count.
fn values(obs: &Bound<'_, PyDict>, key: &str, n: usize) -> PyResult<Vec<f32>> {
    let item = obs
        .get_item(key)?
        .ok_or_else(|| value_error(format!("observation has no `{key}`")))?;
    let arr: PyReadonlyArrayDyn<'_, f32> = item
        .extract()
        .map_err(|_| value_error(format!("observation `{key}` is not a float32 array")))?;
    let v: Vec<f32> = arr.as_array().iter().copied().collect();
    if v.len() != n {
        return Err(value_error(format!(
            "observation `{key}` has {} values, expected {n}",
            v.len()
        )));
    }
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        return Err(value_error(format!(
            "observation `{key}` value {k} is {}",
            v[k]
        )));
    }
    Ok(v)
}

#[pymethods]
impl FlowPolicy {
    /// Loads the checkpoint folder `path` (`model.safetensors` + `model.json`).
    /// `seed` seeds the sampler's starting noise (eval gives trial `i` its seed);
    /// `noise_scale` overrides the checkpoint's (0 samples deterministically, as
    /// `eval --noise-scale 0`).
    #[new]
    #[pyo3(signature = (path, seed = 0, noise_scale = None))]
    fn new(path: std::path::PathBuf, seed: u64, noise_scale: Option<f32>) -> PyResult<Self> {
        let shown = path.display().to_string();
        let mut policy = Flow::from_checkpoint(&path, seed)
            .map_err(|e| value_error(format!("policy checkpoint {shown}: {e}")))?;
        if let Some(s) = noise_scale {
            policy
                .set_noise_scale(s)
                .map_err(|e| value_error(e.to_string()))?;
        }
        let tasks = policy
            .model()
            .config()
            .tasks
            .iter()
            .map(|t| t.name.clone())
            .collect();
        Ok(FlowPolicy {
            policy,
            tasks,
            path: shown,
        })
    }

    /// The tasks the model knows, in its order (`act`'s `task` is one of them).
    #[getter]
    fn tasks(&self) -> Vec<String> {
        self.tasks.clone()
    }

    /// Steps per chunk (`K`).
    #[getter]
    fn chunk_len(&self) -> usize {
        self.policy.chunk_shape().0
    }

    /// What the policy reads: a dict of `tactile`, `images`, `environment_state`.
    #[getter]
    fn inputs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let i = self.policy.inputs();
        let d = PyDict::new(py);
        d.set_item("tactile", i.tactile)?;
        d.set_item("images", i.images)?;
        d.set_item("environment_state", i.object_pose)?;
        Ok(d)
    }

    /// Forgets the episode (the held joints of the arms a task does not use): call it
    /// at every `env.reset`.
    fn reset(&mut self) {
        self.policy.reset();
    }

    /// One action chunk, `(K, 12)` float32 in dataset units, for the env's
    /// observation `obs` of task `task` (a scenario name the model knows). The GIL is
    /// released while the model samples.
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyDict>,
        task: &str,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let task_index = self.tasks.iter().position(|t| t == task).ok_or_else(|| {
            value_error(format!(
                "policy {} does not know task `{task}` (it knows {})",
                self.path,
                self.tasks.join(", ")
            ))
        })?;
        let observation = self.observation(obs, task_index)?;
        let policy = &mut self.policy;
        let chunk = py
            .detach(|| policy.act(&observation).map_err(|e| e.to_string()))
            .map_err(runtime_error)?;
        if chunk.action_dim != BIMANUAL_DOF {
            return Err(runtime_error(format!(
                "policy {} returned {} values a step, expected {BIMANUAL_DOF}",
                self.path, chunk.action_dim
            )));
        }
        PyArray1::from_vec(py, chunk.actions)
            .reshape([chunk.chunk_len, BIMANUAL_DOF])
            .map_err(runtime_error)
    }
}

impl FlowPolicy {
    /// The policy's observation from the env's dict (what it reads, nothing more).
    fn observation(&self, obs: &Bound<'_, PyDict>, task_index: usize) -> PyResult<Observation> {
        let inputs = self.policy.inputs();
        let joint_state = values(obs, "agent_pos", BIMANUAL_DOF)?;
        let object_pose = inputs
            .object_pose
            .then(|| values(obs, "environment_state", ENV_STATE_DIM))
            .transpose()?;
        let tactile = if inputs.tactile {
            let v = values(obs, "tactile", TACTILE_PADS * TAXEL_ROWS * TAXEL_COLS)?;
            let mut maps: TactileMaps = Default::default();
            for (i, x) in v.into_iter().enumerate() {
                let (p, rest) = (i / (TAXEL_ROWS * TAXEL_COLS), i % (TAXEL_ROWS * TAXEL_COLS));
                maps[p][rest / TAXEL_COLS][rest % TAXEL_COLS] = x;
            }
            Some(maps)
        } else {
            None
        };
        let images = if inputs.images {
            Some(camera_frames(obs)?)
        } else {
            None
        };
        Ok(Observation {
            joint_state,
            object_pose,
            images,
            tactile,
            task_index,
            instruction: String::new(),
        })
    }
}

/// `obs["pixels"]`'s images as camera frames, (H, W, 3) uint8 each.
fn camera_frames(obs: &Bound<'_, PyDict>) -> PyResult<Vec<CameraFrame>> {
    let pixels = obs.get_item("pixels")?.ok_or_else(|| {
        value_error(
            "the policy reads camera images: make the env with obs_type=\"pixels_agent_pos\"",
        )
    })?;
    let pixels = pixels
        .cast::<PyDict>()
        .map_err(|_| value_error("observation `pixels` is not a dict of camera images"))?;
    let mut frames = vec![];
    for (name, img) in pixels.iter() {
        let camera: String = name.extract()?;
        let arr: PyReadonlyArrayDyn<'_, u8> = img.extract().map_err(|_| {
            value_error(format!(
                "observation `pixels/{camera}` is not a uint8 array"
            ))
        })?;
        let shape = arr.shape().to_vec();
        if shape.len() != 3 || shape[2] != 3 {
            return Err(value_error(format!(
                "observation `pixels/{camera}` has shape {shape:?}, expected (H, W, 3)"
            )));
        }
        frames.push(CameraFrame {
            camera,
            width: shape[1],
            height: shape[0],
            rgb: arr.as_array().iter().copied().collect(),
        });
    }
    Ok(frames)
}

//! The frames of the protocol: the metadata the server sends on connect, the
//! observation request, the action reply. Keys are LeRobot feature names.
//!
//! * metadata (server → client, first frame): `chunk_len`, `action_dim`,
//!   `state_dim`, `joint_names`, `observation_keys` (the keys the model needs),
//!   `cameras` (name → `[height, width]`), `tasks` (the instructions, in the
//!   model's task order), `task_names`, `model` (`kind`, `obs_mode`, …),
//!   `environment_dim`, `real_time_chunking`.
//! * request (client → server): `observation.state` (12,) float32,
//!   `observation.environment_state` (`environment_dim` values: object pose, the
//!   carton lid's) when the model reads it,
//!   `observation.tactile` (2, 10, 10) when it reads touch,
//!   `observation.images.<camera>` (H, W, 3) uint8 when it reads images, and `task`
//!   (the instruction or the task name).
//!   With real-time chunking (Black, Galliker & Levine 2025), a request may also
//!   carry the actions the robot still has queued, under the names LeRobot's RTC
//!   gives them: `prev_chunk_left_over` (n, 12) float32, `inference_delay` (the steps
//!   of them executed before the reply arrives) and optionally
//!   `max_guidance_weight` (the clip β, 5 when absent). A server whose metadata says
//!   `real_time_chunking: true` samples the chunk to continue them; others refuse
//!   the keys by name. openpi's own servers send no such key, and clients then
//!   send none.
//! * reply: `actions` (K, 12) float32 and `server_timing` `{infer_ms}`; an error is a
//!   text frame instead.

use haptic_policy::{
    ActionChunk, CameraFrame, ChunkPrefix, InputSpec, Observation, TACTILE_PADS, TAXEL_COLS,
    TAXEL_ROWS, TactileMaps, rtc,
};
use rmpv::Value;

use crate::codec::{self, DType, NdArray, ProtocolError, get};

/// Key of the joint state.
pub const STATE: &str = "observation.state";
/// Key of the object pose (the `state` observation mode's stand-in for vision).
pub const ENV_STATE: &str = "observation.environment_state";
/// Key of the tactile maps.
pub const TACTILE: &str = "observation.tactile";
/// Prefix of camera keys.
pub const IMAGES: &str = "observation.images.";
/// Key of the instruction.
pub const TASK: &str = "task";
/// Key of the reply's actions.
pub const ACTIONS: &str = "actions";
/// Request key of real-time chunking's prefix: the actions still queued.
pub const PREFIX: &str = "prev_chunk_left_over";
/// Request key: steps of the prefix executed before the reply arrives (`d`).
pub const DELAY: &str = "inference_delay";
/// Request key: the clip on real-time chunking's guidance weight (`β`).
pub const MAX_GUIDANCE: &str = "max_guidance_weight";
/// Metadata key: the server's model continues a prefix.
pub const RTC: &str = "real_time_chunking";

/// What a server tells a client on connect.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Metadata {
    /// Steps per action chunk (`K`).
    pub chunk_len: usize,
    /// Values per action step (12).
    pub action_dim: usize,
    /// Values of `observation.state` (12).
    pub state_dim: usize,
    /// Joint names in state/action order.
    pub joint_names: Vec<String>,
    /// Observation keys the model needs.
    pub observation_keys: Vec<String>,
    /// Cameras the model reads: name, height, width.
    pub cameras: Vec<(String, usize, usize)>,
    /// Length of `observation.environment_state` when the model reads it.
    pub environment_dim: Option<usize>,
    /// Instructions, in the model's task order.
    pub tasks: Vec<String>,
    /// Task names (`jar`, …), same order.
    pub task_names: Vec<String>,
    /// About the model: `kind`, `obs_mode`, … (free text values).
    pub model: Vec<(String, String)>,
    /// The model continues a prefix (real-time chunking's request keys are read).
    pub real_time_chunking: bool,
}

impl Metadata {
    /// Which optional inputs the model reads, from its observation keys.
    pub fn inputs(&self) -> InputSpec {
        InputSpec {
            tactile: self.observation_keys.iter().any(|k| k == TACTILE),
            images: self.observation_keys.iter().any(|k| k.starts_with(IMAGES)),
            object_pose: self.observation_keys.iter().any(|k| k == ENV_STATE),
        }
    }

    /// The metadata frame's value.
    pub fn to_value(&self) -> Value {
        let strs = |v: &[String]| Value::Array(v.iter().map(|s| Value::from(s.as_str())).collect());
        let mut e = vec![
            ("chunk_len", Value::from(self.chunk_len as u64)),
            ("action_dim", Value::from(self.action_dim as u64)),
            ("state_dim", Value::from(self.state_dim as u64)),
            ("joint_names", strs(&self.joint_names)),
            ("observation_keys", strs(&self.observation_keys)),
            (
                "cameras",
                Value::Map(
                    self.cameras
                        .iter()
                        .map(|(n, h, w)| {
                            (
                                Value::from(n.as_str()),
                                Value::Array(vec![Value::from(*h as u64), Value::from(*w as u64)]),
                            )
                        })
                        .collect(),
                ),
            ),
            ("tasks", strs(&self.tasks)),
            ("task_names", strs(&self.task_names)),
            (
                "model",
                Value::Map(
                    self.model
                        .iter()
                        .map(|(k, v)| (Value::from(k.as_str()), Value::from(v.as_str())))
                        .collect(),
                ),
            ),
        ];
        if let Some(d) = self.environment_dim {
            e.push(("environment_dim", Value::from(d as u64)));
        }
        e.push((RTC, Value::Boolean(self.real_time_chunking)));
        codec::map(e)
    }

    /// Reads a metadata frame; only `chunk_len` and `action_dim` are required.
    pub fn from_value(v: &Value) -> Result<Self, ProtocolError> {
        let m = codec::as_map(v, "metadata")?;
        let int = |k: &str| -> Result<Option<usize>, ProtocolError> {
            match get(m, k) {
                None => Ok(None),
                Some(v) => v.as_u64().map(|n| Some(n as usize)).ok_or_else(|| {
                    ProtocolError::new(k, format!("{}, expected an integer", codec::kind(v)))
                }),
            }
        };
        let strs = |k: &str| -> Vec<String> {
            match get(m, k) {
                Some(Value::Array(a)) => a
                    .iter()
                    .filter_map(|s| s.as_str().map(str::to_string))
                    .collect(),
                _ => vec![],
            }
        };
        let chunk_len = int("chunk_len")?
            .ok_or_else(|| ProtocolError::new("chunk_len", "missing from the metadata"))?;
        let action_dim = int("action_dim")?
            .ok_or_else(|| ProtocolError::new("action_dim", "missing from the metadata"))?;
        let cameras = match get(m, "cameras") {
            Some(Value::Map(c)) => c
                .iter()
                .filter_map(|(k, v)| {
                    let n = codec::key_name(k)?;
                    let hw = v.as_array()?;
                    Some((
                        n,
                        hw.first()?.as_u64()? as usize,
                        hw.get(1)?.as_u64()? as usize,
                    ))
                })
                .collect(),
            _ => vec![],
        };
        let model = match get(m, "model") {
            Some(Value::Map(c)) => c
                .iter()
                .filter_map(|(k, v)| {
                    let val = match v {
                        Value::String(s) => s.as_str()?.to_string(),
                        o => o.to_string(),
                    };
                    Some((codec::key_name(k)?, val))
                })
                .collect(),
            _ => vec![],
        };
        let real_time_chunking = match get(m, RTC) {
            None => false,
            Some(Value::Boolean(b)) => *b,
            Some(o) => {
                return Err(ProtocolError::new(
                    RTC,
                    format!("{}, expected a boolean", codec::kind(o)),
                ));
            }
        };
        Ok(Self {
            chunk_len,
            action_dim,
            state_dim: int("state_dim")?.unwrap_or(action_dim),
            joint_names: strs("joint_names"),
            observation_keys: strs("observation_keys"),
            cameras,
            environment_dim: int("environment_dim")?,
            tasks: strs("tasks"),
            task_names: strs("task_names"),
            model,
            real_time_chunking,
        })
    }
}

/// The request frame for an observation: the keys `inputs` asks for, plus state
/// and task (the instruction).
pub fn observation_value(obs: &Observation, inputs: InputSpec) -> Value {
    let n = obs.joint_state.len();
    let mut e = vec![(STATE.to_string(), codec::f32_array(&[n], &obs.joint_state))];
    if inputs.object_pose
        && let Some(p) = &obs.object_pose
    {
        e.push((ENV_STATE.to_string(), codec::f32_array(&[p.len()], p)));
    }
    if inputs.tactile
        && let Some(t) = &obs.tactile
    {
        let flat: Vec<f32> = t.iter().flatten().flatten().copied().collect();
        e.push((
            TACTILE.to_string(),
            codec::f32_array(&[TACTILE_PADS, TAXEL_ROWS, TAXEL_COLS], &flat),
        ));
    }
    if inputs.images
        && let Some(frames) = &obs.images
    {
        for f in frames {
            e.push((
                format!("{IMAGES}{}", f.camera),
                codec::ndarray(DType::U8, &[f.height, f.width, 3], f.rgb.clone()),
            ));
        }
    }
    let mut m: Vec<(Value, Value)> = e.into_iter().map(|(k, v)| (Value::from(k), v)).collect();
    m.push((Value::from(TASK), Value::from(obs.instruction.as_str())));
    Value::Map(m)
}

/// The request frame for an observation while the robot still executes `prefix`
/// (real-time chunking): [`observation_value`]'s keys and the prefix's.
pub fn continuing_value(obs: &Observation, inputs: InputSpec, prefix: &ChunkPrefix) -> Value {
    let mut v = observation_value(obs, inputs);
    if let Value::Map(m) = &mut v {
        let shape = [prefix.steps(), prefix.action_dim];
        m.push((
            Value::from(PREFIX),
            codec::f32_array(&shape, &prefix.actions),
        ));
        m.push((Value::from(DELAY), Value::from(prefix.delay as u64)));
        m.push((
            Value::from(MAX_GUIDANCE),
            Value::F64(f64::from(prefix.max_guidance)),
        ));
    }
    v
}

/// What the server checks a request against.
#[derive(Debug, Clone)]
pub struct RequestSpec {
    /// The model's metadata (state size, keys, cameras, tasks).
    pub meta: Metadata,
}

impl RequestSpec {
    /// Reads a request into an observation; every error names its key.
    pub fn observation(&self, v: &Value) -> Result<Observation, ProtocolError> {
        let m = codec::as_map(v, "request")?;
        for (k, _) in m {
            if codec::key_name(k).is_none() {
                return Err(ProtocolError::new(
                    "request",
                    format!("a key is {}, expected a string", codec::kind(k)),
                ));
            }
        }
        let array = |key: &str| -> Result<NdArray, ProtocolError> {
            let v = get(m, key).ok_or_else(|| {
                ProtocolError::new(
                    key,
                    "missing (the model needs it; see the metadata's observation_keys)",
                )
            })?;
            NdArray::from_value(v, key)
        };
        let meta = &self.meta;
        let state = array(STATE)?;
        state.expect_shape(STATE, &[meta.state_dim])?;
        let joint_state = state.to_f32(STATE)?;
        let inputs = meta.inputs();
        let object_pose = if inputs.object_pose {
            let a = array(ENV_STATE)?;
            if let Some(d) = meta.environment_dim {
                a.expect_shape(ENV_STATE, &[d])?;
            }
            Some(a.to_f32(ENV_STATE)?)
        } else {
            None
        };
        let tactile = if inputs.tactile {
            let a = array(TACTILE)?;
            a.expect_shape(TACTILE, &[TACTILE_PADS, TAXEL_ROWS, TAXEL_COLS])?;
            let v = a.to_f32(TACTILE)?;
            let mut t: TactileMaps = Default::default();
            for (i, x) in v.into_iter().enumerate() {
                t[i / (TAXEL_ROWS * TAXEL_COLS)][(i / TAXEL_COLS) % TAXEL_ROWS][i % TAXEL_COLS] = x;
            }
            Some(t)
        } else {
            None
        };
        let images = if inputs.images {
            let mut frames = vec![];
            for (cam, _, _) in &meta.cameras {
                let key = format!("{IMAGES}{cam}");
                let a = array(&key)?;
                if a.dtype != DType::U8 {
                    return Err(ProtocolError::new(
                        &key,
                        format!("dtype `{}`, expected uint8 (`|u1`)", a.dtype.numpy()),
                    ));
                }
                let [h, w, 3] = a.shape[..] else {
                    return Err(ProtocolError::new(
                        &key,
                        format!("shape {:?}, expected (height, width, 3)", a.shape),
                    ));
                };
                if h == 0 || w == 0 {
                    return Err(ProtocolError::new(&key, "an empty image"));
                }
                frames.push(CameraFrame {
                    camera: cam.clone(),
                    width: w,
                    height: h,
                    rgb: a.data,
                });
            }
            Some(frames)
        } else {
            None
        };
        let task = match get(m, TASK) {
            Some(Value::String(s)) => s
                .as_str()
                .ok_or_else(|| ProtocolError::new(TASK, "not valid UTF-8"))?
                .to_string(),
            Some(o) => {
                return Err(ProtocolError::new(
                    TASK,
                    format!("{}, expected a string (the instruction)", codec::kind(o)),
                ));
            }
            None => return Err(ProtocolError::new(TASK, "missing (the instruction)")),
        };
        let task_index = self.task_index(&task)?;
        Ok(Observation {
            joint_state,
            object_pose,
            images,
            tactile,
            task_index,
            instruction: task,
        })
    }

    /// Reads real-time chunking's keys: `None` when the request carries no prefix.
    /// Every error names its key; a server whose model cannot continue a prefix
    /// refuses one.
    pub fn prefix(&self, v: &Value) -> Result<Option<ChunkPrefix>, ProtocolError> {
        let m = codec::as_map(v, "request")?;
        let Some(p) = get(m, PREFIX) else {
            for k in [DELAY, MAX_GUIDANCE] {
                if get(m, k).is_some() {
                    return Err(ProtocolError::new(k, format!("given without `{PREFIX}`")));
                }
            }
            return Ok(None);
        };
        let meta = &self.meta;
        if !meta.real_time_chunking {
            return Err(ProtocolError::new(
                PREFIX,
                format!(
                    "this server's model does not continue a prefix (its metadata says `{RTC}: false`)"
                ),
            ));
        }
        let a = NdArray::from_value(p, PREFIX)?;
        let steps = match a.shape[..] {
            [n, d] if d == meta.action_dim && n <= meta.chunk_len => n,
            _ => {
                return Err(ProtocolError::new(
                    PREFIX,
                    format!(
                        "shape {:?}, expected (steps, {}) with at most {} steps",
                        a.shape, meta.action_dim, meta.chunk_len
                    ),
                ));
            }
        };
        let actions = a.to_f32(PREFIX)?;
        let delay = match get(m, DELAY) {
            Some(d) => d.as_u64().filter(|&d| d as usize <= steps).ok_or_else(|| {
                ProtocolError::new(
                    DELAY,
                    format!("{d}, expected an integer from 0 to the prefix's {steps} steps"),
                )
            })? as usize,
            None => {
                return Err(ProtocolError::new(
                    DELAY,
                    format!("missing (steps of `{PREFIX}` executed before the reply)"),
                ));
            }
        };
        let max_guidance = match get(m, MAX_GUIDANCE) {
            None => rtc::MAX_GUIDANCE,
            Some(g) => g
                .as_f64()
                .or_else(|| g.as_i64().map(|i| i as f64))
                .map(|g| g as f32)
                .filter(|&g| rtc::is_valid_guidance(g))
                .ok_or_else(|| {
                    ProtocolError::new(MAX_GUIDANCE, format!("{g}, expected a finite number >= 0"))
                })?,
        };
        Ok(Some(ChunkPrefix {
            actions,
            action_dim: meta.action_dim,
            delay,
            max_guidance,
        }))
    }

    /// The model's task index of an instruction (or task name).
    pub fn task_index(&self, task: &str) -> Result<usize, ProtocolError> {
        let m = &self.meta;
        let norm = |s: &str| s.trim().to_lowercase();
        m.tasks
            .iter()
            .position(|t| norm(t) == norm(task))
            .or_else(|| m.task_names.iter().position(|t| norm(t) == norm(task)))
            .ok_or_else(|| {
                ProtocolError::new(
                    TASK,
                    format!(
                        "`{task}` is none of the model's tasks ({})",
                        m.task_names.join(", ")
                    ),
                )
            })
    }
}

/// The reply frame for a chunk.
pub fn reply_value(chunk: &ActionChunk, infer_ms: f64) -> Value {
    codec::map(vec![
        (
            ACTIONS,
            codec::f32_array(&[chunk.chunk_len, chunk.action_dim], &chunk.actions),
        ),
        (
            "server_timing",
            codec::map(vec![("infer_ms", Value::F64(infer_ms))]),
        ),
    ])
}

/// Reads a reply: `actions` must be `(chunk_len, action_dim)` floats. Non-finite
/// values are kept (the evaluation names them as invalid actions).
pub fn reply_chunk(
    v: &Value,
    chunk_len: usize,
    action_dim: usize,
) -> Result<ActionChunk, ProtocolError> {
    let m = codec::as_map(v, "reply")?;
    let a = get(m, ACTIONS).ok_or_else(|| ProtocolError::new(ACTIONS, "missing from the reply"))?;
    let a = NdArray::from_value(a, ACTIONS)?;
    a.expect_shape(ACTIONS, &[chunk_len, action_dim])?;
    let actions = a.floats(ACTIONS)?;
    Ok(ActionChunk {
        chunk_len,
        action_dim,
        actions,
    })
}

/// The reply's `server_timing.infer_ms`, when present.
pub fn reply_infer_ms(v: &Value) -> Option<f64> {
    let m = v.as_map()?;
    let t = get(m, "server_timing")?.as_map()?;
    get(t, "infer_ms")?.as_f64()
}

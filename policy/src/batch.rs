//! Tensor batches: observations (and, for training, targets) stacked over samples.
//!
//! Tensors hold raw units (degrees, gripper 0..100, metres, newtons); the model
//! normalises them itself with its [`crate::Normalization`].

use candle_core::{DType, Device, Tensor};

use crate::config::{ModelConfig, ObsMode};
use crate::error::{PolicyError, Result};
use crate::observation::{CameraFrame, Observation, TACTILE_PADS, TAXEL_COLS, TAXEL_ROWS};

/// The conditioning inputs of `B` samples.
#[derive(Debug, Clone)]
pub struct ObsTensors {
    /// Joint state `[B, state_dim]` (degrees, gripper 0..100).
    pub state: Tensor,
    /// Object pose `[B, object_dim]` (state mode).
    pub object_pose: Option<Tensor>,
    /// Camera frames `[B, cameras, 3, H, W]`, values in `[0, 1]` (images mode).
    pub images: Option<Tensor>,
    /// Tactile maps `[B, 2, 10, 10]` (N) (teacher).
    pub tactile: Option<Tensor>,
    /// Task indices `[B]` (u32).
    pub task: Tensor,
    /// Reward scores `[B, 1]` (the episodes' `z^epi`) for a reward-conditioned
    /// model while it trains (see [`crate::RewardCondition`]); `None` asks for the
    /// model's targets.
    pub reward_score: Option<Tensor>,
}

/// A training batch: observations, target chunks and masks.
#[derive(Debug, Clone)]
pub struct Batch {
    /// The conditioning inputs.
    pub obs: ObsTensors,
    /// Target action chunks `[B, K, action_dim]` (degrees, gripper 0..100).
    pub actions: Tensor,
    /// Degree-of-freedom mask `[B, action_dim]`, 0/1 (the paper's `m_{i,j}`).
    pub dof_mask: Tensor,
    /// Step mask `[B, K]`, 1 for real steps and 0 for steps padded past the end of
    /// the episode (LeRobot's `action_is_pad`, inverted); `None` = all real.
    pub step_mask: Option<Tensor>,
}

impl Batch {
    /// Samples in the batch.
    pub fn len(&self) -> usize {
        self.obs.task.dims().first().copied().unwrap_or(0)
    }

    /// Whether the batch holds no sample.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Samples `start..start + len` (views of the same storage; errors: a range past
    /// the end). The training step splits a batch into such shards.
    pub fn narrow(&self, start: usize, len: usize) -> Result<Self> {
        let n = |t: &Tensor| t.narrow(0, start, len);
        Ok(Self {
            obs: self.obs.narrow(start, len)?,
            actions: n(&self.actions)?,
            dof_mask: n(&self.dof_mask)?,
            step_mask: self.step_mask.as_ref().map(n).transpose()?,
        })
    }

    /// The same batch with other target chunks `[B, K, action_dim]` (e.g. blended
    /// distillation targets).
    pub fn with_actions(&self, actions: Tensor) -> Result<Self> {
        if actions.dims() != self.actions.dims() {
            return Err(PolicyError::bad_input(
                "actions",
                format!(
                    "shape {:?}, batch has {:?}",
                    actions.dims(),
                    self.actions.dims()
                ),
            ));
        }
        Ok(Self {
            actions,
            ..self.clone()
        })
    }

    /// The batch with each sample's reward score (one value per sample) as the
    /// reward condition (see [`crate::RewardCondition`]).
    pub fn with_reward_scores(mut self, scores: &[f32]) -> Result<Self> {
        let b = self.len();
        if scores.len() != b {
            return Err(PolicyError::bad_input(
                "reward_scores",
                format!("{} values for {b} samples", scores.len()),
            ));
        }
        if let Some(i) = scores.iter().position(|a| !a.is_finite()) {
            return Err(PolicyError::bad_input(
                format!("reward_scores[{i}]"),
                "not a finite number",
            ));
        }
        let device = self.actions.device().clone();
        self.obs.reward_score = Some(Tensor::from_slice(scores, (b, 1), &device)?);
        Ok(self)
    }
}

/// One training sample in plain Rust, for [`Batch::from_samples`].
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The observation at the chunk's first step.
    pub obs: Observation,
    /// Target chunk, row-major `K × action_dim` (degrees, gripper 0..100).
    pub actions: Vec<f32>,
    /// Per-step validity, `K` values (false past the episode's end); `None` = all.
    pub step_valid: Option<Vec<bool>>,
    /// DoF mask, `action_dim` values; `None` = the task's mask from the config.
    pub dof_mask: Option<Vec<f32>>,
}

impl ObsTensors {
    /// Stacks observations for `cfg`, reading only the inputs the model needs
    /// (errors name the sample and the missing or misshapen input).
    pub fn from_observations(
        obs: &[&Observation],
        cfg: &ModelConfig,
        device: &Device,
    ) -> Result<Self> {
        let b = obs.len();
        let sd = cfg.state_dim();
        let mut state = Vec::with_capacity(b * sd);
        let mut task = Vec::with_capacity(b);
        for (i, o) in obs.iter().enumerate() {
            if o.joint_state.len() != sd {
                return Err(PolicyError::bad_input(
                    format!("observation[{i}].joint_state"),
                    format!("{} values, the model expects {sd}", o.joint_state.len()),
                ));
            }
            if o.task_index >= cfg.tasks.len() {
                return Err(PolicyError::bad_input(
                    format!("observation[{i}].task_index"),
                    format!(
                        "{} but the model knows {} tasks",
                        o.task_index,
                        cfg.tasks.len()
                    ),
                ));
            }
            state.extend_from_slice(&o.joint_state);
            task.push(o.task_index as u32);
        }
        let object_pose = match cfg.obs_mode {
            ObsMode::State => {
                let od = cfg.object_dim;
                let mut v = Vec::with_capacity(b * od);
                for (i, o) in obs.iter().enumerate() {
                    let p = o.object_pose.as_ref().ok_or_else(|| {
                        PolicyError::bad_input(
                            format!("observation[{i}].object_pose"),
                            "missing (state mode needs it)",
                        )
                    })?;
                    if p.len() != od {
                        return Err(PolicyError::bad_input(
                            format!("observation[{i}].object_pose"),
                            format!("{} values, the model expects {od}", p.len()),
                        ));
                    }
                    v.extend_from_slice(p);
                }
                Some(Tensor::from_vec(v, (b, od), device)?)
            }
            ObsMode::Images => None,
        };
        let images = match cfg.obs_mode {
            ObsMode::Images => {
                let (h, w, nc) = (cfg.image_height, cfg.image_width, cfg.cameras.len());
                let mut v = Vec::with_capacity(b * nc * 3 * h * w);
                for (i, o) in obs.iter().enumerate() {
                    let frames = o.images.as_ref().ok_or_else(|| {
                        PolicyError::bad_input(
                            format!("observation[{i}].images"),
                            "missing (images mode needs them)",
                        )
                    })?;
                    for cam in &cfg.cameras {
                        let f = frames.iter().find(|f| &f.camera == cam).ok_or_else(|| {
                            PolicyError::bad_input(
                                format!("observation[{i}].images"),
                                format!("no frame from camera `{cam}`"),
                            )
                        })?;
                        v.extend(frame_chw(f, h, w, i)?);
                    }
                }
                Some(Tensor::from_vec(v, (b, nc, 3, h, w), device)?)
            }
            ObsMode::State => None,
        };
        let tactile = if cfg.kind.uses_tactile() {
            let mut v = Vec::with_capacity(b * TACTILE_PADS * TAXEL_ROWS * TAXEL_COLS);
            for (i, o) in obs.iter().enumerate() {
                let t = o.tactile.as_ref().ok_or_else(|| {
                    PolicyError::bad_input(
                        format!("observation[{i}].tactile"),
                        "missing (the teacher reads tactile maps)",
                    )
                })?;
                for pad in t {
                    for row in pad {
                        v.extend_from_slice(row);
                    }
                }
            }
            Some(Tensor::from_vec(
                v,
                (b, TACTILE_PADS, TAXEL_ROWS, TAXEL_COLS),
                device,
            )?)
        } else {
            None
        };
        Ok(Self {
            state: Tensor::from_vec(state, (b, sd), device)?,
            object_pose,
            images,
            tactile,
            task: Tensor::from_vec(task, b, device)?,
            reward_score: None,
        })
    }
}

impl Batch {
    /// Stacks training samples for `cfg` (see [`ObsTensors::from_observations`]).
    pub fn from_samples(samples: &[Sample], cfg: &ModelConfig, device: &Device) -> Result<Self> {
        let obs: Vec<&Observation> = samples.iter().map(|s| &s.obs).collect();
        let obs_t = ObsTensors::from_observations(&obs, cfg, device)?;
        let (b, k, a) = (samples.len(), cfg.chunk_len, cfg.action_dim);
        let mut actions = Vec::with_capacity(b * k * a);
        let mut dof = Vec::with_capacity(b * a);
        let mut steps = Vec::with_capacity(b * k);
        let mut any_pad = false;
        for (i, s) in samples.iter().enumerate() {
            if s.actions.len() != k * a {
                return Err(PolicyError::bad_input(
                    format!("sample[{i}].actions"),
                    format!(
                        "{} values, expected chunk_len × action_dim = {k} × {a}",
                        s.actions.len()
                    ),
                ));
            }
            actions.extend_from_slice(&s.actions);
            match &s.dof_mask {
                Some(m) if m.len() != a => {
                    return Err(PolicyError::bad_input(
                        format!("sample[{i}].dof_mask"),
                        format!("{} values, expected {a}", m.len()),
                    ));
                }
                Some(m) => dof.extend_from_slice(m),
                None => dof.extend_from_slice(&cfg.tasks[s.obs.task_index].dof_mask),
            }
            match &s.step_valid {
                Some(v) if v.len() != k => {
                    return Err(PolicyError::bad_input(
                        format!("sample[{i}].step_valid"),
                        format!("{} values, expected {k}", v.len()),
                    ));
                }
                Some(v) => {
                    any_pad |= v.iter().any(|&x| !x);
                    steps.extend(v.iter().map(|&x| if x { 1.0f32 } else { 0.0 }));
                }
                None => steps.extend(std::iter::repeat_n(1.0f32, k)),
            }
        }
        Ok(Self {
            obs: obs_t,
            actions: Tensor::from_vec(actions, (b, k, a), device)?,
            dof_mask: Tensor::from_vec(dof, (b, a), device)?,
            step_mask: if any_pad {
                Some(Tensor::from_vec(steps, (b, k), device)?)
            } else {
                None
            },
        })
    }

    /// Checks every tensor's shape against `cfg` (errors name the tensor).
    pub fn validate(&self, cfg: &ModelConfig) -> Result<()> {
        let b = self.len();
        let check = |what: &str, t: &Tensor, want: &[usize]| -> Result<()> {
            if t.dims() != want {
                return Err(PolicyError::bad_input(
                    what,
                    format!("shape {:?}, expected {want:?}", t.dims()),
                ));
            }
            Ok(())
        };
        self.obs.validate(cfg)?;
        check(
            "batch.actions",
            &self.actions,
            &[b, cfg.chunk_len, cfg.action_dim],
        )?;
        check("batch.dof_mask", &self.dof_mask, &[b, cfg.action_dim])?;
        if let Some(m) = &self.step_mask {
            check("batch.step_mask", m, &[b, cfg.chunk_len])?;
        }
        Ok(())
    }
}

impl ObsTensors {
    /// Samples `start..start + len` (views of the same storage).
    pub fn narrow(&self, start: usize, len: usize) -> Result<Self> {
        let n = |t: &Tensor| t.narrow(0, start, len);
        Ok(Self {
            state: n(&self.state)?,
            object_pose: self.object_pose.as_ref().map(n).transpose()?,
            images: self.images.as_ref().map(n).transpose()?,
            tactile: self.tactile.as_ref().map(n).transpose()?,
            task: n(&self.task)?,
            reward_score: self.reward_score.as_ref().map(n).transpose()?,
        })
    }

    /// Samples in the batch.
    pub fn len(&self) -> usize {
        self.task.dims().first().copied().unwrap_or(0)
    }

    /// Whether the batch holds no sample.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Checks shapes against `cfg`, and that the inputs the model needs are there.
    pub fn validate(&self, cfg: &ModelConfig) -> Result<()> {
        let b = self.len();
        let check = |what: &str, t: Option<&Tensor>, want: &[usize]| -> Result<()> {
            let t = t.ok_or_else(|| PolicyError::bad_input(what, "missing"))?;
            if t.dims() != want {
                return Err(PolicyError::bad_input(
                    what,
                    format!("shape {:?}, expected {want:?}", t.dims()),
                ));
            }
            Ok(())
        };
        if self.task.dims() != [b] || self.task.dtype() != DType::U32 {
            return Err(PolicyError::bad_input(
                "obs.task",
                "must be a [B] u32 tensor",
            ));
        }
        check("obs.state", Some(&self.state), &[b, cfg.state_dim()])?;
        match cfg.obs_mode {
            ObsMode::State => check(
                "obs.object_pose",
                self.object_pose.as_ref(),
                &[b, cfg.object_dim],
            )?,
            ObsMode::Images => check(
                "obs.images",
                self.images.as_ref(),
                &[b, cfg.cameras.len(), 3, cfg.image_height, cfg.image_width],
            )?,
        }
        if cfg.kind.uses_tactile() {
            check(
                "obs.tactile",
                self.tactile.as_ref(),
                &[b, TACTILE_PADS, TAXEL_ROWS, TAXEL_COLS],
            )?;
        }
        if self.reward_score.is_some() {
            check("obs.reward_score", self.reward_score.as_ref(), &[b, 1])?;
        }
        Ok(())
    }
}

/// A frame as `3 × h × w` floats in `[0, 1]`, box-filtered (area average) from its
/// own resolution.
fn frame_chw(f: &CameraFrame, h: usize, w: usize, sample: usize) -> Result<Vec<f32>> {
    if f.width == 0 || f.height == 0 || f.rgb.len() != f.width * f.height * 3 {
        return Err(PolicyError::bad_input(
            format!("observation[{sample}].images[{}]", f.camera),
            format!(
                "{} bytes for {} × {} px RGB (expected {})",
                f.rgb.len(),
                f.width,
                f.height,
                f.width * f.height * 3
            ),
        ));
    }
    let mut out = vec![0.0f32; 3 * h * w];
    for oy in 0..h {
        let y0 = oy * f.height / h;
        let y1 = ((oy + 1) * f.height / h).max(y0 + 1);
        for ox in 0..w {
            let x0 = ox * f.width / w;
            let x1 = ((ox + 1) * f.width / w).max(x0 + 1);
            let mut acc = [0u32; 3];
            for y in y0..y1 {
                for x in x0..x1 {
                    let p = (y * f.width + x) * 3;
                    for (c, a) in acc.iter_mut().enumerate() {
                        *a += u32::from(f.rgb[p + c]);
                    }
                }
            }
            let n = ((y1 - y0) * (x1 - x0)) as f32 * 255.0;
            for (c, a) in acc.iter().enumerate() {
                out[(c * h + oy) * w + ox] = *a as f32 / n;
            }
        }
    }
    Ok(out)
}

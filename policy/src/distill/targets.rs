//! Stage 1: the teacher's action chunks for training samples ([`teacher_targets`]) and
//! their on-disk cache ([`TeacherTargets`], written through the checkpoint module's
//! atomic safetensors writer).

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor};

use crate::batch::ObsTensors;
use crate::config::PolicyKind;
use crate::error::{PolicyError, Result};
use crate::model::FlowModel;
use haptic_common::SeededRng;

/// Stage 1: teacher chunks `[B, K, A]` (raw units) for a batch of observations,
/// `euler_steps` Euler steps from noise drawn with `rng` and scaled by the teacher's
/// `noise_scale`, as it samples when it acts (Eq. `teacher_pred`).
pub fn teacher_targets(
    teacher: &FlowModel,
    obs: &ObsTensors,
    rng: &mut SeededRng,
) -> Result<Tensor> {
    if teacher.config().kind != PolicyKind::Teacher {
        return Err(PolicyError::bad_input(
            "teacher",
            "Stage 1 needs a teacher model",
        ));
    }
    let cfg = teacher.config();
    let b = obs.len();
    let x0 = cfg.sampling_noise(rng, b * cfg.chunk_values());
    let noise = Tensor::from_vec(x0, (b, cfg.chunk_values()), teacher.device())?;
    // constants for the student: without `detach` every Stage 3 step would
    // back-propagate through the teacher's whole sampling graph
    Ok(teacher.sample(obs, &noise, cfg.euler_steps)?.detach())
}

/// Cached Stage 1 targets: a safetensors file with `teacher_actions` `[N, K, A]`
/// (f32, raw units) and `sample_index` `[N]` (u32, the data set sample of each row).
#[derive(Debug, Clone)]
pub struct TeacherTargets {
    /// Data set sample index of each row.
    sample_index: Vec<u32>,
    /// Teacher chunks `[N, K, A]`.
    actions: Tensor,
    /// Row of each sample index (built once: Stage 3 selects a batch every step).
    rows: HashMap<u32, u32>,
}

/// Tensor names in a teacher-target cache.
pub const TARGETS_ACTIONS: &str = "teacher_actions";
/// See [`TARGETS_ACTIONS`].
pub const TARGETS_INDEX: &str = "sample_index";

impl TeacherTargets {
    fn new(sample_index: Vec<u32>, actions: Tensor) -> Self {
        let rows = (0u32..).zip(&sample_index).map(|(r, &s)| (s, r)).collect();
        Self {
            sample_index,
            actions,
            rows,
        }
    }

    /// Data set sample index of each row.
    pub fn sample_index(&self) -> &[u32] {
        &self.sample_index
    }

    /// Teacher chunks `[N, K, A]` (raw units).
    pub fn actions(&self) -> &Tensor {
        &self.actions
    }

    /// Stacks per-batch targets (in order) with their sample indices.
    pub fn from_batches(parts: &[(Vec<u32>, Tensor)]) -> Result<Self> {
        let mut sample_index = Vec::new();
        let mut acts = Vec::new();
        for (idx, t) in parts {
            if t.dim(0)? != idx.len() {
                return Err(PolicyError::bad_input(
                    "teacher_targets",
                    format!("{} indices for {} chunks", idx.len(), t.dim(0)?),
                ));
            }
            sample_index.extend_from_slice(idx);
            acts.push(t.clone());
        }
        if acts.is_empty() {
            return Err(PolicyError::bad_input("teacher_targets", "no batch"));
        }
        Ok(Self::new(sample_index, Tensor::cat(&acts, 0)?.detach()))
    }

    /// Rows held.
    pub fn len(&self) -> usize {
        self.sample_index.len()
    }

    /// Whether no row is held.
    pub fn is_empty(&self) -> bool {
        self.sample_index.is_empty()
    }

    /// The rows of data set samples `indices`, `[len, K, A]` (errors name a sample
    /// the cache lacks).
    pub fn select(&self, indices: &[u32]) -> Result<Tensor> {
        let rows = indices
            .iter()
            .map(|s| {
                self.rows.get(s).copied().ok_or_else(|| {
                    PolicyError::bad_input(
                        format!("sample_index {s}"),
                        "not in the teacher-target cache",
                    )
                })
            })
            .collect::<Result<Vec<u32>>>()?;
        let idx = Tensor::from_vec(rows, indices.len(), self.actions.device())?;
        Ok(self.actions.index_select(&idx, 0)?)
    }

    /// Writes the cache.
    pub fn save(&self, path: &Path) -> Result<()> {
        let n = self.sample_index.len();
        let mut map = HashMap::new();
        map.insert(TARGETS_ACTIONS.to_string(), self.actions.clone());
        map.insert(
            TARGETS_INDEX.to_string(),
            Tensor::from_vec(self.sample_index.clone(), n, self.actions.device())?,
        );
        crate::checkpoint::save_tensors_atomic(&map, path).map(|_| ())
    }

    /// Reads a cache for chunks of `chunk_len × action_dim`; errors name the missing
    /// or misshapen tensor.
    pub fn load(path: &Path, chunk_len: usize, action_dim: usize) -> Result<Self> {
        let map = candle_core::safetensors::load(path, &Device::Cpu).map_err(|source| {
            PolicyError::Safetensors {
                path: path.to_path_buf(),
                source,
            }
        })?;
        let get = |name: &str| {
            map.get(name).ok_or_else(|| PolicyError::MissingTensor {
                file: path.to_path_buf(),
                name: name.to_string(),
                expected: vec![],
            })
        };
        let actions = get(TARGETS_ACTIONS)?;
        let index = get(TARGETS_INDEX)?;
        let n = index.dims().first().copied().unwrap_or(0);
        if index.rank() != 1 || index.dtype() != DType::U32 {
            return Err(PolicyError::ShapeMismatch {
                file: path.to_path_buf(),
                name: TARGETS_INDEX.into(),
                expected: vec![n],
                found: index.dims().to_vec(),
            });
        }
        if actions.dims() != [n, chunk_len, action_dim] || actions.dtype() != DType::F32 {
            return Err(PolicyError::ShapeMismatch {
                file: path.to_path_buf(),
                name: TARGETS_ACTIONS.into(),
                expected: vec![n, chunk_len, action_dim],
                found: actions.dims().to_vec(),
            });
        }
        Ok(Self::new(index.to_vec1::<u32>()?, actions.clone()))
    }
}

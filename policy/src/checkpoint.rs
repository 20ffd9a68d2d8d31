//! Checkpoints: a folder with `model.safetensors` (weights) and `model.json`
//! (config, init seed, training state), plus `optimizer.safetensors` (AdamW moments)
//! and `anchor.safetensors` (SA-RWFM's θ0) when a trainer saved it.

use std::path::{Path, PathBuf};

use candle_core::Device;
use serde::{Deserialize, Serialize};

use crate::config::ModelConfig;
use crate::error::{PolicyError, Result};
use crate::model::FlowModel;
use crate::params::ParamStore;
use crate::train::TrainConfig;

/// Weights file in a checkpoint folder.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// Config file beside the weights.
pub const CONFIG_FILE: &str = "model.json";
/// Optimizer moments (trainer checkpoints only).
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";
/// Anchor reference θ0 (SA-RWFM trainer checkpoints only).
pub const ANCHOR_FILE: &str = "anchor.safetensors";
/// The `format` value this crate writes and reads.
pub const FORMAT: &str = "haptic-policy/1";

/// Where a trainer stood when it saved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainState {
    /// Optimizer steps done.
    pub step: u64,
    /// State of the trainer's noise/time generator.
    pub rng_state: u64,
    /// The training settings.
    pub config: TrainConfig,
    /// Whether `optimizer.safetensors` was written.
    pub optimizer_state: bool,
    /// Whether `anchor.safetensors` was written.
    pub anchor: bool,
}

/// The contents of `model.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointMeta {
    /// Always [`FORMAT`].
    pub format: String,
    /// The architecture.
    pub model: ModelConfig,
    /// Seed the parameters were first drawn with.
    pub init_seed: u64,
    /// Scalar parameters.
    pub num_params: usize,
    /// Training state, for resuming.
    pub train: Option<TrainState>,
}

/// Writes `bytes` to `path` through a temporary file, so a crash never leaves a
/// half-written file under the final name.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = tmp_path(path);
    std::fs::write(&tmp, bytes).map_err(|e| PolicyError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| PolicyError::io(path, e))
}

fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Saves a safetensors file through a temporary name.
pub(crate) fn save_tensors_atomic(
    map: &std::collections::HashMap<String, candle_core::Tensor>,
    path: &Path,
) -> Result<()> {
    let tmp = tmp_path(path);
    candle_core::safetensors::save(map, &tmp).map_err(|source| PolicyError::Safetensors {
        path: path.to_path_buf(),
        source,
    })?;
    std::fs::rename(&tmp, path).map_err(|e| PolicyError::io(path, e))
}

/// Saves a model's weights and config into folder `dir` (created if needed).
pub fn save_model(
    dir: &Path,
    model: &FlowModel,
    params: &ParamStore,
    train: Option<TrainState>,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| PolicyError::io(dir, e))?;
    let map = params
        .vars()
        .into_iter()
        .map(|(k, v)| (k, v.as_tensor().clone()))
        .collect();
    save_tensors_atomic(&map, &dir.join(WEIGHTS_FILE))?;
    let meta = CheckpointMeta {
        format: FORMAT.to_string(),
        model: model.config().clone(),
        init_seed: params.seed(),
        num_params: params.num_params(),
        train,
    };
    let path = dir.join(CONFIG_FILE);
    let json = serde_json::to_vec_pretty(&meta).map_err(|source| PolicyError::Json {
        path: path.clone(),
        source,
    })?;
    write_atomic(&path, &json)
}

/// Reads `model.json` of checkpoint folder `dir`.
pub fn read_meta(dir: &Path) -> Result<CheckpointMeta> {
    let path = dir.join(CONFIG_FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| PolicyError::io(&path, e))?;
    let meta: CheckpointMeta = serde_json::from_str(&text).map_err(|source| PolicyError::Json {
        path: path.clone(),
        source,
    })?;
    if meta.format != FORMAT {
        return Err(PolicyError::bad_config(
            format!("{}: format", path.display()),
            format!("`{}`, this build reads `{FORMAT}`", meta.format),
        ));
    }
    Ok(meta)
}

/// Loads the model of checkpoint folder `dir` (CPU). A weights file with a missing,
/// misshapen or unknown tensor is an error naming the tensor.
pub fn load_model(dir: &Path) -> Result<(FlowModel, ParamStore, CheckpointMeta)> {
    let meta = read_meta(dir)?;
    let params = ParamStore::new(meta.init_seed);
    let model = FlowModel::new(&meta.model, params.var_builder(&Device::Cpu))?;
    params.load(&dir.join(WEIGHTS_FILE))?;
    Ok((model, params, meta))
}

//! Checkpoints: a folder with `model.safetensors` (weights) and `model.json`
//! (config, init seed, training state), plus `optimizer.safetensors` (AdamW moments)
//! and `anchor.safetensors` (SA-RWFM's θ0) when a trainer saved it. A checkpoint can
//! also be named by its weights file, `NAME.safetensors`: then the others sit beside
//! it as `NAME.json`, `NAME.optimizer.safetensors` and `NAME.anchor.safetensors`.

use std::path::{Path, PathBuf};

use candle_core::Device;
use serde::{Deserialize, Serialize};

use crate::config::ModelConfig;
use crate::error::{PolicyError, Result};
use crate::model::FlowModel;
use crate::params::ParamStore;
use crate::train_config::TrainConfig;

/// Weights file in a checkpoint folder.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// Config file beside the weights.
pub const CONFIG_FILE: &str = "model.json";
/// Optimizer moments (trainer checkpoints only).
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";
/// Anchor reference θ0 (SA-RWFM trainer checkpoints only).
pub const ANCHOR_FILE: &str = "anchor.safetensors";
/// The optimizer's weights, when the model file holds their moving average.
pub const LIVE_FILE: &str = "live.safetensors";
/// The `format` value this crate writes and reads. Version 2: the velocity network
/// is a transformer over per-step action tokens and actions are min-max normalised
/// (`haptic-policy/1` checkpoints, the flattened-chunk MLP, cannot be loaded).
pub const FORMAT: &str = "haptic-policy/2";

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
    /// Whether `live.safetensors` was written: the optimizer's weights, when the
    /// model file holds their moving average.
    #[serde(default)]
    pub live_weights: bool,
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
    /// SHA-256 of the weights file as written (64 hex digits); loading refuses a
    /// weights file that does not match. Checkpoints saved before it was recorded
    /// have none and load unchecked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights_sha256: Option<String>,
}

/// The files of a checkpoint named by a folder or by its `.safetensors` weights file.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckpointPaths {
    /// Weights (safetensors).
    pub weights: PathBuf,
    /// Config and training state (JSON).
    pub config: PathBuf,
    /// AdamW moments (safetensors).
    pub optimizer: PathBuf,
    /// SA-RWFM anchor θ0 (safetensors).
    pub anchor: PathBuf,
    /// The optimizer's weights beside an averaged model (safetensors).
    pub live: PathBuf,
}

impl CheckpointPaths {
    /// The files of checkpoint `path` (a folder, or `NAME.safetensors`).
    pub fn of(path: &Path) -> Self {
        if path.extension().is_some_and(|e| e == "safetensors") {
            let beside = |suffix: &str| {
                let mut n = path.file_stem().unwrap_or_default().to_os_string();
                n.push(suffix);
                path.with_file_name(n)
            };
            CheckpointPaths {
                weights: path.to_path_buf(),
                config: beside(".json"),
                optimizer: beside(".optimizer.safetensors"),
                anchor: beside(".anchor.safetensors"),
                live: beside(".live.safetensors"),
            }
        } else {
            CheckpointPaths {
                weights: path.join(WEIGHTS_FILE),
                config: path.join(CONFIG_FILE),
                optimizer: path.join(OPTIMIZER_FILE),
                anchor: path.join(ANCHOR_FILE),
                live: path.join(LIVE_FILE),
            }
        }
    }

    /// Creates the folder the files go into.
    pub fn create_dir(&self) -> Result<()> {
        if let Some(dir) = self.weights.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| PolicyError::io(dir, e))?;
        }
        Ok(())
    }
}

/// Writes `bytes` to `path` through a temporary file, so a crash never leaves a
/// half-written file under the final name.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    haptic_common::write_atomic(path, bytes).map_err(|e| PolicyError::io(&e.path, e.source))
}

/// Saves a safetensors file through a temporary name; returns the SHA-256 of what
/// was written.
pub(crate) fn save_tensors_atomic(
    map: &std::collections::HashMap<String, candle_core::Tensor>,
    path: &Path,
) -> Result<String> {
    let tmp = haptic_common::fs::temp_path_beside(path)
        .map_err(|e| PolicyError::io(&e.path, e.source))?;
    candle_core::safetensors::save(map, &tmp).map_err(|source| PolicyError::Safetensors {
        path: path.to_path_buf(),
        source,
    })?;
    let (sha, _) =
        haptic_common::digest::sha256_file(tmp.as_ref()).map_err(|e| PolicyError::io(path, e))?;
    tmp.persist(path)
        .map_err(|e| PolicyError::io(path, e.error))?;
    Ok(sha)
}

/// Checks a checkpoint's weights file against the digest its config recorded.
pub fn verify_weights(dir: &Path, meta: &CheckpointMeta) -> Result<()> {
    let Some(want) = &meta.weights_sha256 else {
        return Ok(());
    };
    let paths = CheckpointPaths::of(dir);
    let (got, len) = haptic_common::digest::sha256_file(&paths.weights)
        .map_err(|e| PolicyError::io(&paths.weights, e))?;
    if &got != want {
        return Err(PolicyError::bad_input(
            paths.weights.display().to_string(),
            format!(
                "the weights file ({len} bytes) has SHA-256 {got}, {} recorded {want} when it \
                 was saved: the file was truncated or changed since (re-copy or retrain it)",
                paths.config.display()
            ),
        ));
    }
    Ok(())
}

/// Saves a model's weights and config as checkpoint `dir` (a folder, created if
/// needed, or a `NAME.safetensors` path; see [`CheckpointPaths`]).
pub fn save_model(
    dir: &Path,
    model: &FlowModel,
    params: &ParamStore,
    train: Option<TrainState>,
) -> Result<()> {
    save_model_weights(dir, model, params, &params.snapshot()?, train)
}

/// [`save_model`] with other weights than the store's (same names and shapes), e.g.
/// their moving average.
pub fn save_model_weights(
    dir: &Path,
    model: &FlowModel,
    params: &ParamStore,
    weights: &std::collections::BTreeMap<String, candle_core::Tensor>,
    train: Option<TrainState>,
) -> Result<()> {
    let paths = CheckpointPaths::of(dir);
    paths.create_dir()?;
    let map = weights
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    let sha = save_tensors_atomic(&map, &paths.weights)?;
    let meta = CheckpointMeta {
        format: FORMAT.to_string(),
        model: model.config().clone(),
        init_seed: params.seed(),
        num_params: params.num_params(),
        train,
        weights_sha256: Some(sha),
    };
    let path = paths.config;
    let json = serde_json::to_vec_pretty(&meta).map_err(|source| PolicyError::Json {
        path: path.clone(),
        source,
    })?;
    write_atomic(&path, &json)
}

/// Reads the config (`model.json`) of checkpoint `dir`.
pub fn read_meta(dir: &Path) -> Result<CheckpointMeta> {
    let path = CheckpointPaths::of(dir).config;
    let text = std::fs::read_to_string(&path).map_err(|e| PolicyError::io(&path, e))?;
    // the format first: an older checkpoint's keys would otherwise fail as "unknown
    // field" without saying why
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|source| PolicyError::Json {
            path: path.clone(),
            source,
        })?;
    let format = value.get("format").and_then(|f| f.as_str()).unwrap_or("");
    if format != FORMAT {
        return Err(PolicyError::bad_config(
            format!("{}: format", path.display()),
            format!(
                "`{format}`, this build reads `{FORMAT}`{}",
                if format == "haptic-policy/1" {
                    " (version 1 is the flattened-chunk MLP, replaced by the per-step \
                     transformer; retrain the checkpoint with `haptic-twin train`)"
                } else {
                    ""
                }
            ),
        ));
    }
    let meta: CheckpointMeta = serde_json::from_str(&text).map_err(|source| PolicyError::Json {
        path: path.clone(),
        source,
    })?;
    Ok(meta)
}

/// Loads the model of checkpoint `dir` (CPU; a folder or `NAME.safetensors`). A
/// weights file that does not match its recorded digest is refused by name; one with
/// a missing, misshapen or unknown tensor is an error naming the tensor.
pub fn load_model(dir: &Path) -> Result<(FlowModel, ParamStore, CheckpointMeta)> {
    let meta = read_meta(dir)?;
    verify_weights(dir, &meta)?;
    // the weights are f32, so the file holds at most len / 4 of them: the config (outside
    // input) may not build a model of gigabytes before the file is read. Twice that
    // plus 4 M values, so that a file short of some tensors still gets them named.
    let weights = CheckpointPaths::of(dir).weights;
    let len = std::fs::metadata(&weights)
        .map_err(|e| PolicyError::io(&weights, e))?
        .len();
    let budget = usize::try_from(len / 4)
        .unwrap_or(usize::MAX)
        .saturating_mul(2)
        .saturating_add(1 << 22);
    let params = ParamStore::new(meta.init_seed).with_budget(budget);
    let model = FlowModel::new(&meta.model, params.var_builder(&Device::Cpu))?;
    params.load(&weights)?;
    Ok((model, params, meta))
}

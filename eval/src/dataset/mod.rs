//! LeRobot v3 datasets: our writer (one episode at a time, atomically, resumable),
//! a reader for ours and other people's, dataset generation and merging.
//!
//! Layout (relative to the root, LeRobot `codebase_version` "v3.0"):
//!
//! ```text
//! meta/info.json                                   features, totals, paths (written last: the commit record)
//! meta/stats.json                                  per-feature min/max/mean/std/count
//! meta/tasks.parquet                               task string (pandas index) -> task_index
//! meta/episodes/chunk-000/file-000.parquet         one row per episode, with outcome columns
//! meta/haptic_twin.json                            how `generate` made it (plan, arguments)
//! meta/rewards/{calibration.json,steps.parquet,episodes.parquet}   after `haptic-twin reward`
//! data/chunk-{c:03}/file-{f:03}.parquet            one episode per file (file = episode % 1000)
//! ```
//!
//! Per frame (30 Hz): `observation.state` and `action` (12 values, LeRobot's bimanual
//! SO-101 names, degrees, gripper 0..100), `observation.environment_state` (15
//! values: task object pose, the task carton's lid hinge frame and lid angle), `observation.tactile` ([2, 10, 10] float32, N: the pads' readings),
//! `observation.tactile_load` (the same taxels' raw loads, N), `observation.tactile_force`
//! ([2], N per pad), `observation.tactile_120hz` ([4, 2, 10, 10]: the full 120 Hz stream,
//! the four readings sampled during the preceding control tick, oldest first), camera
//! frames as `observation.images.{top,wrist_left,wrist_right}` (dtype `image`: PNG bytes
//! embedded in the parquet file, as Hugging Face `datasets` stores images), and
//! LeRobot's `timestamp`, `frame_index`, `episode_index`, `index`, `task_index`.

pub mod columns;
pub mod encode;
pub mod generate;
pub mod info;
pub mod merge;
pub mod reader;
pub mod rewards;
pub mod stats;
pub mod touch;
pub mod writer;

use std::path::{Path, PathBuf};

pub use encode::{EncodedEpisode, encode_episode};
pub use generate::{GenerateSpec, PlannedEpisode, generate};
pub use info::{Feature, Info};
pub use reader::{Dataset, EpisodeFrames, EpisodeMeta};
pub use writer::DatasetWriter;

/// Errors reading or writing a dataset; each names the file (and column) at fault.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
    #[error(
        "dataset {root} has no `{feature}` feature, which {needed_for} needs (features: {present})"
    )]
    MissingFeature {
        root: PathBuf,
        feature: String,
        needed_for: String,
        present: String,
    },
    #[error("arrow: {0}")]
    Arrow(String),
    #[error("{0}")]
    Invalid(String),
}

impl DatasetError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        DatasetError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn format(path: &Path, message: impl std::fmt::Display) -> Self {
        DatasetError::Format {
            path: path.to_path_buf(),
            message: message.to_string(),
        }
    }
}

/// Writes `bytes` to `path` atomically: a temporary file beside it, then a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| DatasetError::io(dir, e))?;
    }
    let tmp = tmp_path(path);
    std::fs::write(&tmp, bytes).map_err(|e| DatasetError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| DatasetError::io(path, e))
}

/// The temporary name [`write_atomic`] uses for `path`.
pub fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".tmp-{}", std::process::id()));
    path.with_file_name(name)
}

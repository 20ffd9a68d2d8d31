//! `meta/info.json`: the dataset's features, totals and file layout.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::DatasetError;

/// LeRobot's `codebase_version` we write.
pub const CODEBASE_VERSION: &str = "v3.0";
/// Files per chunk folder.
pub const CHUNKS_SIZE: usize = 1000;
/// Data file path template.
pub const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
/// Video path template (we write no videos; the key is part of the v3 layout).
pub const VIDEO_PATH: &str = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";

/// One feature: dtype (`float32`, `int64`, `image`, `video`, `string`, `bool`…),
/// shape and names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Feature {
    /// Value type: `float32`, `int64`, `image`, `video`, `string`, `bool`…
    pub dtype: String,
    /// Shape of one frame's value (`[1]` for a scalar; `[height, width, 3]` for cameras).
    pub shape: Vec<usize>,
    /// Names of the values: a list, an object of lists by axis, or null.
    #[serde(default)]
    pub names: serde_json::Value,
    /// Extra description (video codec and the like), kept as written.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub info: Option<serde_json::Value>,
}

impl Feature {
    /// A float32 feature.
    pub fn f32(shape: &[usize], names: serde_json::Value) -> Self {
        Feature {
            dtype: "float32".into(),
            shape: shape.to_vec(),
            names,
            info: None,
        }
    }

    /// Values per frame; `usize::MAX` for a shape whose product overflows (`shape` is
    /// read from `info.json`: `[18446744073709551615, 10, 10]` must not panic).
    pub fn numel(&self) -> usize {
        self.shape
            .iter()
            .fold(1, |n: usize, &d| n.saturating_mul(d))
    }

    /// Is this a camera feature (`image` or `video`)?
    pub fn is_visual(&self) -> bool {
        self.dtype == "image" || self.dtype == "video"
    }
}

/// `meta/info.json`. Keys we do not know are kept as they are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Info {
    /// LeRobot's format version (`v3.0` when we write; any `v3*` is read).
    pub codebase_version: String,
    /// The robot (ours: [`crate::encode::ROBOT_TYPE`]).
    #[serde(default)]
    pub robot_type: Option<String>,
    /// Committed episodes (the commit record: episodes-table rows past it are ignored).
    pub total_episodes: usize,
    /// Frames of all committed episodes.
    pub total_frames: usize,
    /// Distinct task strings (rows of `meta/tasks.parquet`).
    pub total_tasks: usize,
    /// Files per chunk folder ([`CHUNKS_SIZE`] unless given).
    #[serde(default = "default_chunks")]
    pub chunks_size: usize,
    /// LeRobot's target data file size (MB), kept as written.
    #[serde(default)]
    pub data_files_size_in_mb: serde_json::Value,
    /// LeRobot's target video file size (MB), kept as written.
    #[serde(default)]
    pub video_files_size_in_mb: serde_json::Value,
    /// Frames per second (30 for ours), as written (integer or not).
    pub fps: serde_json::Number,
    /// Named episode ranges, e.g. `train` → `0:310`.
    #[serde(default)]
    pub splits: BTreeMap<String, String>,
    /// Data file path template ([`DATA_PATH`]).
    pub data_path: String,
    /// Video path template ([`VIDEO_PATH`]), if any.
    #[serde(default)]
    pub video_path: Option<String>,
    /// The features by key.
    pub features: BTreeMap<String, Feature>,
    /// Keys we do not know (and ours, like `tactile_sensor`), kept as they are.
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}

fn default_chunks() -> usize {
    CHUNKS_SIZE
}

impl Info {
    /// A new, empty dataset's info.
    pub fn new(fps: u32, robot_type: &str, features: BTreeMap<String, Feature>) -> Self {
        Info {
            codebase_version: CODEBASE_VERSION.into(),
            robot_type: Some(robot_type.into()),
            total_episodes: 0,
            total_frames: 0,
            total_tasks: 0,
            chunks_size: CHUNKS_SIZE,
            data_files_size_in_mb: 100.into(),
            video_files_size_in_mb: 200.into(),
            fps: fps.into(),
            splits: BTreeMap::new(),
            data_path: DATA_PATH.into(),
            video_path: Some(VIDEO_PATH.into()),
            features,
            extra: BTreeMap::new(),
        }
    }

    /// Frames per second (30 for ours).
    pub fn fps(&self) -> f64 {
        self.fps.as_f64().unwrap_or(0.0)
    }

    /// Reads and checks `meta/info.json` of the dataset at `root`.
    pub fn read(root: &Path) -> Result<Self, DatasetError> {
        let path = root.join("meta/info.json");
        let text = std::fs::read_to_string(&path).map_err(|e| DatasetError::io(&path, e))?;
        let info: Info = serde_json::from_str(&text).map_err(|e| DatasetError::json(&path, e))?;
        if !info.codebase_version.starts_with("v3") {
            return Err(DatasetError::format(
                &path,
                format!(
                    "codebase_version `{}`: only LeRobot v3 datasets are read (convert older ones with LeRobot's v2.1 → v3.0 converter)",
                    info.codebase_version
                ),
            ));
        }
        if info.fps() <= 0.0 {
            return Err(DatasetError::format(&path, "fps must be positive"));
        }
        // the data files must lie inside the dataset: a template reaching out of it
        // would have `resume` write, and the reader read, files elsewhere
        let template = std::path::Path::new(&info.data_path);
        if template.is_absolute()
            || template
                .components()
                .any(|c| !matches!(c, std::path::Component::Normal(_)))
        {
            return Err(DatasetError::format(
                &path,
                format!(
                    "data_path `{}` leads out of the dataset (it must be a relative path without `..`, like `{DATA_PATH}`)",
                    info.data_path
                ),
            ));
        }
        Ok(info)
    }

    /// The data file of a chunk and file index.
    pub fn data_file(&self, chunk: i64, file: i64) -> String {
        self.data_path
            .replace("{chunk_index:03d}", &format!("{chunk:03}"))
            .replace("{file_index:03d}", &format!("{file:03}"))
    }
}

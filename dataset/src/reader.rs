//! Reads LeRobot v3 datasets: ours and anybody's (features we do not know are
//! carried as plain numbers; commands that need a feature say so by name). The
//! `meta/` tables are parsed by `tables`; this file opens a dataset and reads an
//! episode's frames.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::DatasetError;
use super::columns::{flatten, image_bytes, ints};
use super::info::Info;
pub use super::tables::{EpisodeMeta, OutcomeMeta};
use super::tables::{collect_parquet, column, read_episode_rows, read_parquet, read_tasks, typed};

/// A column of one episode's frames.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    /// Numbers, row-major `frames × numel(shape)`.
    Numbers(Vec<f64>),
    /// Encoded images (PNG or JPEG bytes), one per frame.
    Images(Vec<Vec<u8>>),
}

/// Frames of one episode, column by column.
#[derive(Debug, Clone)]
pub struct EpisodeFrames {
    /// The episode's row of the episodes table.
    pub meta: EpisodeMeta,
    /// The columns read, by feature key.
    pub columns: BTreeMap<String, Column>,
}

impl EpisodeFrames {
    /// Frames.
    pub fn len(&self) -> usize {
        self.meta.length
    }

    /// No frame?
    pub fn is_empty(&self) -> bool {
        self.meta.length == 0
    }

    /// A numeric column's values (`frames × numel`).
    pub fn numbers(&self, key: &str) -> Result<&[f64], DatasetError> {
        match self.columns.get(key) {
            Some(Column::Numbers(v)) => Ok(v),
            Some(Column::Images(_)) => Err(DatasetError::Invalid(format!(
                "`{key}` holds images, not numbers"
            ))),
            None => Err(DatasetError::Invalid(format!(
                "episode {} has no `{key}` column (was it read?)",
                self.meta.episode_index
            ))),
        }
    }

    /// A numeric column as f32 rows of `width` values.
    pub fn rows_f32(&self, key: &str, width: usize) -> Result<Vec<Vec<f32>>, DatasetError> {
        let v = self.numbers(key)?;
        // `width` may come from info.json: `len × width` must not overflow
        if width == 0 || self.len().checked_mul(width) != Some(v.len()) {
            return Err(DatasetError::Invalid(format!(
                "`{key}`: {} values for {} frames, expected {width} per frame",
                v.len(),
                self.len()
            )));
        }
        Ok(v.chunks(width)
            .map(|r| r.iter().map(|&x| x as f32).collect())
            .collect())
    }

    /// An image column's encoded frames.
    pub fn images(&self, key: &str) -> Result<&[Vec<u8>], DatasetError> {
        match self.columns.get(key) {
            Some(Column::Images(v)) => Ok(v),
            _ => Err(DatasetError::Invalid(format!(
                "episode {} has no image column `{key}`",
                self.meta.episode_index
            ))),
        }
    }
}

/// An open dataset: info, tasks and the episodes table; frames are read on demand.
#[derive(Debug, Clone)]
pub struct Dataset {
    root: PathBuf,
    info: Info,
    tasks: Vec<String>,
    episodes: Vec<EpisodeMeta>,
    /// Task string → scenario name, for episodes without our `scenario` column
    /// (other people's datasets); see [`Dataset::name_tasks`].
    scenario_of_task: std::collections::BTreeMap<String, String>,
}

impl Dataset {
    /// Opens the dataset at `root` (reads `meta/`; frames are read on demand).
    pub fn open(root: &Path) -> Result<Self, DatasetError> {
        if !root.is_dir() {
            return Err(DatasetError::Invalid(format!(
                "{}: no such dataset folder",
                root.display()
            )));
        }
        let info = Info::read(root)?;
        let tasks = read_tasks(&root.join("meta/tasks.parquet"))?;
        let mut files = vec![];
        collect_parquet(&root.join("meta/episodes"), &mut files)?;
        files.sort();
        let mut episodes = vec![];
        for f in &files {
            episodes.extend(read_episode_rows(f)?);
        }
        episodes.sort_by_key(|e| e.episode_index);
        // statistics come back flat: give them their features' shapes
        for e in &mut episodes {
            for (key, st) in &mut e.stats {
                if let Some(f) = info.features.get(key) {
                    if f.is_visual() && st.mean.len() == 3 {
                        st.shape = vec![3, 1, 1];
                    } else if f.numel() == st.mean.len() {
                        st.shape = f.shape.clone();
                    }
                }
            }
        }
        if episodes.len() < info.total_episodes {
            return Err(DatasetError::format(
                &root.join("meta/info.json"),
                format!(
                    "total_episodes is {} but the episodes table has {} rows",
                    info.total_episodes,
                    episodes.len()
                ),
            ));
        }
        // info.json is the commit record: rows past it belong to an interrupted commit
        episodes.truncate(info.total_episodes);
        for (i, e) in episodes.iter().enumerate() {
            if e.episode_index != i as i64 {
                return Err(DatasetError::format(
                    &root.join("meta/episodes"),
                    format!(
                        "episode indices are not 0..{}: found {} at row {i}",
                        episodes.len(),
                        e.episode_index
                    ),
                ));
            }
        }
        Ok(Dataset {
            scenario_of_task: Default::default(),
            root: root.to_path_buf(),
            info,
            tasks,
            episodes,
        })
    }

    /// The dataset's root folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Its `meta/info.json`.
    pub fn info(&self) -> &Info {
        &self.info
    }

    /// Task strings by `task_index`.
    pub fn tasks(&self) -> &[String] {
        &self.tasks
    }

    /// Names the scenario of each task string (`(scenario, instruction)` pairs, e.g. the
    /// shipped scenarios' instructions), so that the episodes of a dataset without our
    /// `scenario` column can be placed by their task string.
    pub fn name_tasks(mut self, pairs: impl IntoIterator<Item = (String, String)>) -> Self {
        for (scenario, instruction) in pairs {
            self.scenario_of_task.insert(instruction, scenario);
        }
        self
    }

    /// The scenario named for `task` by [`Dataset::name_tasks`].
    pub fn scenario_of_task(&self, task: &str) -> Option<&str> {
        self.scenario_of_task.get(task).map(String::as_str)
    }

    /// The episodes table's committed rows, by `episode_index`.
    pub fn episodes(&self) -> &[EpisodeMeta] {
        &self.episodes
    }

    /// Does the dataset have this feature?
    pub fn has(&self, feature: &str) -> bool {
        self.info.features.contains_key(feature)
    }

    /// Refuses a dataset without `features`, naming what needs them.
    pub fn require(&self, features: &[&str], needed_for: &str) -> Result<(), DatasetError> {
        for f in features {
            if !self.has(f) {
                return Err(DatasetError::MissingFeature {
                    root: self.root.clone(),
                    feature: f.to_string(),
                    needed_for: needed_for.into(),
                    present: self
                        .info
                        .features
                        .keys()
                        .cloned()
                        .collect::<Vec<_>>()
                        .join(", "),
                });
            }
        }
        Ok(())
    }

    /// Path of an episode's data file.
    pub fn data_path(&self, meta: &EpisodeMeta) -> PathBuf {
        self.root
            .join(self.info.data_file(meta.data_chunk, meta.data_file))
    }

    /// Reads one episode's frames: the given columns, or all of them.
    pub fn episode(
        &self,
        index: usize,
        columns: Option<&[&str]>,
    ) -> Result<EpisodeFrames, DatasetError> {
        let meta = self.episodes.get(index).ok_or_else(|| {
            DatasetError::Invalid(format!(
                "{}: no episode {index} (the dataset has {})",
                self.root.display(),
                self.episodes.len()
            ))
        })?;
        let path = self.data_path(meta);
        let mut want: Vec<&str> = columns.map(|c| c.to_vec()).unwrap_or_default();
        if columns.is_some() {
            want.push("episode_index");
        }
        let batches = read_parquet(&path, columns.map(|_| want.as_slice()))?;
        let mut out: BTreeMap<String, Column> = BTreeMap::new();
        let mut rows = 0;
        for b in &batches {
            let epi = typed(
                &path,
                "episode_index",
                ints(column(b, "episode_index", &path)?.as_ref()),
            )?;
            let keep: Vec<u32> = epi
                .iter()
                .enumerate()
                .filter(|(_, e)| **e == meta.episode_index)
                .map(|(i, _)| i as u32)
                .collect();
            if keep.is_empty() {
                continue;
            }
            rows += keep.len();
            let take = arrow::array::UInt32Array::from(keep);
            for (f, col) in b.schema().fields().iter().zip(b.columns()) {
                if let Some(c) = columns
                    && !c.contains(&f.name().as_str())
                {
                    continue;
                }
                let col = arrow::compute::take(col.as_ref(), &take, None).map_err(|source| {
                    DatasetError::ArrowData {
                        path: path.clone(),
                        what: format!(
                            "column `{}`: taking episode {}'s rows",
                            f.name(),
                            meta.episode_index
                        ),
                        source,
                    }
                })?;
                let visual = self
                    .info
                    .features
                    .get(f.name())
                    .is_some_and(|x| x.is_visual());
                let entry = out.entry(f.name().clone()).or_insert_with(|| {
                    if visual {
                        Column::Images(vec![])
                    } else {
                        Column::Numbers(vec![])
                    }
                });
                let res = match entry {
                    Column::Images(v) => image_bytes(&col).map(|b| v.extend(b)),
                    Column::Numbers(v) => flatten(col.as_ref()).map(|b| v.extend(b)),
                };
                // columns that are neither (strings) are skipped
                if let Err(e) = res {
                    if self
                        .info
                        .features
                        .get(f.name())
                        .is_some_and(|x| !matches!(x.dtype.as_str(), "string" | "bool"))
                    {
                        return Err(DatasetError::Column {
                            path: path.clone(),
                            column: f.name().clone(),
                            source: e,
                        });
                    }
                    out.remove(f.name());
                }
            }
        }
        if rows != meta.length {
            return Err(DatasetError::format(
                &path,
                format!(
                    "episode {} has {rows} frames in its data file, the episodes table says {}",
                    meta.episode_index, meta.length
                ),
            ));
        }
        if let Some(c) = columns {
            for k in c {
                if !out.contains_key(*k) {
                    return Err(DatasetError::format(&path, format!("no `{k}` column")));
                }
            }
        }
        Ok(EpisodeFrames {
            meta: meta.clone(),
            columns: out,
        })
    }
}

//! Writes a LeRobot v3 dataset one episode at a time. Each commit writes the
//! episode's data file, then rewrites the episodes table, tasks, stats and, last,
//! `info.json`, each atomically: a run killed at any point leaves a dataset of the
//! episodes committed before, and `info.json`'s `total_episodes` is the commit record
//! (rows of the episodes table past it are ignored and overwritten on resume).
//! Every file it writes is recorded with its SHA-256 in `meta/haptic_twin_files.json`
//! ([`crate::digests`]), rewritten just before `info.json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{ArrayRef, BooleanArray, Float64Array, Int64Array, ListArray, StringArray};
use arrow::datatypes::{DataType, Field, Schema};
use arrow::record_batch::RecordBatch;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::errors::ParquetError;
use parquet::file::properties::WriterProperties;

use super::columns::{f64_column, i64_list_column};
use super::digests::{Digests, FileDigest};
use super::encode::{EncodedEpisode, ROBOT_TYPE};
use super::info::{CHUNKS_SIZE, Feature, Info};
use super::reader::{Dataset, EpisodeMeta};
use super::stats::{FeatureStats, STAT_NAMES};
use super::{DatasetError, write_atomic};

/// The episodes table's path.
pub const EPISODES_FILE: &str = "meta/episodes/chunk-000/file-000.parquet";
/// The tasks table's path.
const TASKS_FILE: &str = "meta/tasks.parquet";
/// The statistics' path.
const STATS_FILE: &str = "meta/stats.json";
/// The info's path: written last, the commit record.
const INFO_FILE: &str = "meta/info.json";

/// An episode as kept by the writer: its table row and statistics.
#[derive(Debug, Clone)]
pub struct CommittedEpisode {
    /// Its row of the episodes table.
    pub meta: EpisodeMeta,
    /// Its per-feature statistics, index columns included.
    pub stats: BTreeMap<String, FeatureStats>,
}

/// A dataset being written.
#[derive(Debug)]
pub struct DatasetWriter {
    root: PathBuf,
    info: Info,
    tasks: Vec<String>,
    episodes: Vec<CommittedEpisode>,
    digests: Digests,
}

/// Serialises a record batch to parquet bytes (snappy, deterministic).
fn parquet_bytes(batch: &RecordBatch) -> Result<Vec<u8>, ParquetError> {
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        // measured values rarely repeat: dictionary pages only cost hashing
        .set_dictionary_enabled(false)
        .build();
    let mut out = Vec::new();
    let mut w = ArrowWriter::try_new(&mut out, batch.schema(), Some(props))?;
    w.write(batch)?;
    w.close()?;
    Ok(out)
}

/// Writes a record batch as the parquet file `path` (snappy, deterministic), atomically.
pub fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<(), DatasetError> {
    write_parquet_digest(path, batch).map(|_| ())
}

/// [`write_parquet`], returning the digest of the bytes written.
fn write_parquet_digest(path: &Path, batch: &RecordBatch) -> Result<FileDigest, DatasetError> {
    let bytes = parquet_bytes(batch).map_err(|source| DatasetError::Parquet {
        path: path.to_path_buf(),
        what: "cannot encode parquet",
        source,
    })?;
    write_atomic(path, &bytes)?;
    Ok(FileDigest::of(&bytes))
}

/// A record batch from named columns, every field nullable (as pyarrow writes them).
pub fn batch(columns: Vec<(String, ArrayRef)>) -> Result<RecordBatch, DatasetError> {
    let fields: Vec<Field> = columns
        .iter()
        .map(|(n, a)| Field::new(n, a.data_type().clone(), true))
        .collect();
    RecordBatch::try_new(
        Arc::new(Schema::new(fields)),
        columns.into_iter().map(|(_, a)| a).collect(),
    )
    .map_err(|source| DatasetError::Arrow {
        what: "a record batch".into(),
        source,
    })
}

/// `meta/info.json` key recording the tactile sensor's parameters.
pub const TACTILE_SENSOR_KEY: &str = "tactile_sensor";

impl DatasetWriter {
    /// Starts a new dataset at `root` with these features (the folder may exist but
    /// must not hold a dataset). `sensor` describes the tactile sensor model the
    /// tactile columns were made with, kept in `info.json` under [`TACTILE_SENSOR_KEY`].
    pub fn create(
        root: &Path,
        fps: u32,
        features: BTreeMap<String, Feature>,
        sensor: Option<serde_json::Value>,
    ) -> Result<Self, DatasetError> {
        if root.join("meta/info.json").exists() {
            return Err(DatasetError::Invalid(format!(
                "{} already holds a dataset",
                root.display()
            )));
        }
        std::fs::create_dir_all(root).map_err(|e| DatasetError::io(root, e))?;
        let mut info = Info::new(fps, ROBOT_TYPE, features);
        // the sensor model the tactile columns were made with
        if let Some(sensor) = sensor {
            info.extra.insert(TACTILE_SENSOR_KEY.into(), sensor);
        }
        let mut w = DatasetWriter {
            root: root.to_path_buf(),
            info,
            tasks: vec![],
            episodes: vec![],
            digests: Digests::new(),
        };
        // an empty dataset is a valid one
        w.write_meta()?;
        Ok(w)
    }

    /// Continues writing the dataset at `root`: its committed episodes stay, and new
    /// ones are appended.
    pub fn resume(root: &Path) -> Result<Self, DatasetError> {
        let ds = Dataset::open(root)?;
        let episodes = ds
            .episodes()
            .iter()
            .map(|m| CommittedEpisode {
                meta: m.clone(),
                stats: m.stats.clone(),
            })
            .collect::<Vec<CommittedEpisode>>();
        // the record of the committed files; a dataset written before records were
        // kept gets one from its committed files as they are now
        let mut digests = Digests::read(root)?.unwrap_or_else(Digests::new);
        for m in &episodes {
            let rel = ds.info().data_file(m.meta.data_chunk, m.meta.data_file);
            if let std::collections::btree_map::Entry::Vacant(e) = digests.files.entry(rel) {
                let d = FileDigest::of_file(&root.join(e.key()))?;
                e.insert(d);
            }
        }
        Ok(DatasetWriter {
            root: root.to_path_buf(),
            info: ds.info().clone(),
            tasks: ds.tasks().to_vec(),
            episodes,
            digests,
        })
    }

    /// Episodes committed so far.
    pub fn len(&self) -> usize {
        self.episodes.len()
    }

    /// No episode committed yet?
    pub fn is_empty(&self) -> bool {
        self.episodes.is_empty()
    }

    /// The dataset's root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The info as of the last commit.
    pub fn info(&self) -> &Info {
        &self.info
    }

    /// Appends one episode and commits it.
    pub fn commit(&mut self, ep: EncodedEpisode) -> Result<(), DatasetError> {
        let index = self.episodes.len() as i64;
        let from = self.info.total_frames as i64;
        let n = ep.length;
        let task_index = match self.tasks.iter().position(|t| *t == ep.task) {
            Some(i) => i,
            None => {
                self.tasks.push(ep.task.clone());
                self.tasks.len() - 1
            }
        } as i64;
        let (chunk, file) = (index / CHUNKS_SIZE as i64, index % CHUNKS_SIZE as i64);
        // the data file
        let mut stats = ep.stats;
        let frame_index: Vec<i64> = (0..n as i64).collect();
        let global: Vec<i64> = (from..from + n as i64).collect();
        let mut cols: Vec<(String, ArrayRef)> = vec![];
        for (key, values) in [
            ("frame_index", frame_index),
            ("episode_index", vec![index; n]),
            ("index", global),
            ("task_index", vec![task_index; n]),
        ] {
            let v64: Vec<f64> = values.iter().map(|&v| v as f64).collect();
            stats.insert(key.into(), FeatureStats::of(&v64, &[1]));
            cols.push((key.into(), Arc::new(Int64Array::from(values)) as ArrayRef));
        }
        for key in self.info.features.keys() {
            if let Some(c) = ep.columns.get(key) {
                cols.push((key.clone(), c.clone()));
            } else if !cols.iter().any(|(k, _)| k == key) {
                return Err(DatasetError::Invalid(format!(
                    "episode {index} has no `{key}` column"
                )));
            }
        }
        let data = batch(cols)?;
        let rel = self.info.data_file(chunk, file);
        let digest = write_parquet_digest(&self.root.join(&rel), &data)?;
        self.digests.files.insert(rel, digest);
        let meta = EpisodeMeta {
            episode_index: index,
            tasks: vec![ep.task.clone()],
            length: n,
            dataset_from_index: from,
            dataset_to_index: from + n as i64,
            data_chunk: chunk,
            data_file: file,
            outcome: Some(super::reader::OutcomeMeta {
                scenario: ep.origin.scenario.clone(),
                seed: ep.origin.seed,
                fault: ep.origin.fault.clone(),
                success: ep.outcome.success,
                drop: ep.outcome.drop,
                slip: ep.outcome.slip,
                damage: ep.outcome.damage,
                reason: ep.outcome.reason.clone(),
                peak_force_n: ep.outcome.peak_force_n,
                qpos_hash: format!("{:016x}", ep.outcome.qpos_hash),
            }),
            stats: stats.clone(),
        };
        self.episodes.push(CommittedEpisode { meta, stats });
        self.info.total_episodes = self.episodes.len();
        self.info.total_frames += n;
        self.info.total_tasks = self.tasks.len();
        self.info
            .splits
            .insert("train".into(), format!("0:{}", self.episodes.len()));
        self.write_meta()
    }

    /// Rewrites the episodes table, tasks, stats, the files' record and (last) info.
    fn write_meta(&mut self) -> Result<(), DatasetError> {
        let d = write_parquet_digest(&self.root.join(EPISODES_FILE), &self.episodes_batch()?)?;
        self.digests.files.insert(EPISODES_FILE.into(), d);
        let d = write_parquet_digest(&self.root.join(TASKS_FILE), &tasks_batch(&self.tasks)?)?;
        self.digests.files.insert(TASKS_FILE.into(), d);
        let mut stats = serde_json::Map::new();
        for key in self.info.features.keys() {
            let parts: Vec<&FeatureStats> = self
                .episodes
                .iter()
                .filter_map(|e| e.stats.get(key))
                .collect();
            if let Some(agg) = FeatureStats::aggregate(&parts) {
                let mut m = serde_json::Map::new();
                for s in STAT_NAMES {
                    m.insert(s.into(), agg.json(s));
                }
                stats.insert(key.clone(), m.into());
            }
        }
        let path = self.root.join(STATS_FILE);
        let bytes = serde_json::to_vec_pretty(&serde_json::Value::from(stats))
            .map_err(|e| DatasetError::json(&path, e))?;
        write_atomic(&path, &bytes)?;
        self.digests
            .files
            .insert(STATS_FILE.into(), FileDigest::of(&bytes));
        // the plan that `generate` and `merge` write before the first commit
        let plan = self.root.join(crate::plan::PLAN_FILE);
        if plan.exists() {
            let d = FileDigest::of_file(&plan)?;
            self.digests.files.insert(crate::plan::PLAN_FILE.into(), d);
        }
        let path = self.root.join(INFO_FILE);
        let bytes = serde_json::to_value(&self.info)
            .and_then(|info| serde_json::to_vec_pretty(&info))
            .map_err(|e| DatasetError::json(&path, e))?;
        self.digests
            .files
            .insert(INFO_FILE.into(), FileDigest::of(&bytes));
        self.digests.write(&self.root)?;
        Ok(write_atomic(&path, &bytes)?)
    }

    /// The episodes table: one row per committed episode, with our outcome columns and
    /// the flattened per-episode statistics.
    fn episodes_batch(&self) -> Result<RecordBatch, DatasetError> {
        let eps = &self.episodes;
        let ints = |f: &dyn Fn(&EpisodeMeta) -> i64| -> ArrayRef {
            Arc::new(Int64Array::from(
                eps.iter().map(|e| f(&e.meta)).collect::<Vec<_>>(),
            ))
        };
        let mut cols: Vec<(String, ArrayRef)> = vec![
            ("episode_index".into(), ints(&|m| m.episode_index)),
            (
                "tasks".into(),
                string_lists(eps.iter().map(|e| e.meta.tasks.clone()).collect()),
            ),
            ("length".into(), ints(&|m| m.length as i64)),
            ("dataset_from_index".into(), ints(&|m| m.dataset_from_index)),
            ("dataset_to_index".into(), ints(&|m| m.dataset_to_index)),
            ("data/chunk_index".into(), ints(&|m| m.data_chunk)),
            ("data/file_index".into(), ints(&|m| m.data_file)),
            ("meta/episodes/chunk_index".into(), ints(&|_| 0)),
            ("meta/episodes/file_index".into(), ints(&|_| 0)),
        ];
        // outcome columns (ours)
        let oc = |e: &CommittedEpisode| e.meta.outcome.clone().unwrap_or_default();
        let strs = |f: &dyn Fn(&super::reader::OutcomeMeta) -> String| -> ArrayRef {
            Arc::new(StringArray::from(
                eps.iter().map(|e| f(&oc(e))).collect::<Vec<_>>(),
            ))
        };
        let bools = |f: &dyn Fn(&super::reader::OutcomeMeta) -> bool| -> ArrayRef {
            Arc::new(BooleanArray::from(
                eps.iter().map(|e| f(&oc(e))).collect::<Vec<_>>(),
            ))
        };
        cols.push(("scenario".into(), strs(&|o| o.scenario.clone())));
        cols.push((
            "seed".into(),
            ints(&|m| m.outcome.as_ref().map_or(0, |o| o.seed as i64)),
        ));
        cols.push(("fault".into(), strs(&|o| o.fault.clone())));
        cols.push(("success".into(), bools(&|o| o.success)));
        cols.push(("drop".into(), bools(&|o| o.drop)));
        cols.push(("slip".into(), bools(&|o| o.slip)));
        cols.push(("damage".into(), bools(&|o| o.damage)));
        cols.push(("reason".into(), strs(&|o| o.reason.clone())));
        cols.push((
            "peak_force_n".into(),
            Arc::new(Float64Array::from(
                eps.iter().map(|e| oc(e).peak_force_n).collect::<Vec<_>>(),
            )),
        ));
        cols.push(("qpos_hash".into(), strs(&|o| o.qpos_hash.clone())));
        // flattened per-episode statistics, shaped like their features
        for key in self.info.features.keys() {
            if eps.is_empty() || !eps.iter().all(|e| e.stats.contains_key(key)) {
                continue;
            }
            for s in STAT_NAMES {
                let shape = if s == "count" {
                    vec![1]
                } else {
                    eps[0].stats[key].shape.clone()
                };
                let col = if s == "count" {
                    i64_list_column(
                        eps.iter().map(|e| e.stats[key].count as i64).collect(),
                        &shape,
                    )?
                } else {
                    let v: Vec<f64> = eps.iter().flat_map(|e| e.stats[key].values(s)).collect();
                    f64_column(v, &shape)?
                };
                cols.push((format!("stats/{key}/{s}"), col));
            }
        }
        batch(cols)
    }
}

/// A `list<string>` column.
fn string_lists(rows: Vec<Vec<String>>) -> ArrayRef {
    let mut offsets = vec![0i32];
    let mut values = vec![];
    for r in rows {
        values.extend(r);
        offsets.push(values.len() as i32);
    }
    let field = Arc::new(Field::new("item", DataType::Utf8, true));
    Arc::new(ListArray::new(
        field,
        arrow::buffer::OffsetBuffer::new(offsets.into()),
        Arc::new(StringArray::from(values)),
        None,
    ))
}

/// `meta/tasks.parquet`'s table: `task_index` and the `task` string, which pandas
/// reads back as the frame's index (as LeRobot writes it).
pub fn tasks_batch(tasks: &[String]) -> Result<RecordBatch, DatasetError> {
    let idx: ArrayRef = Arc::new(Int64Array::from(
        (0..tasks.len() as i64).collect::<Vec<_>>(),
    ));
    let names: ArrayRef = Arc::new(StringArray::from(tasks.to_vec()));
    let b = batch(vec![("task_index".into(), idx), ("task".into(), names)])?;
    let pandas = serde_json::json!({
        "index_columns": ["task"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode",
            "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": null}
        ],
        "creator": {"library": "haptic-twin", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.0"
    });
    let mut md = std::collections::HashMap::new();
    md.insert("pandas".to_string(), pandas.to_string());
    let schema = Arc::new(b.schema().as_ref().clone().with_metadata(md));
    b.with_schema(schema).map_err(|source| DatasetError::Arrow {
        what: "the tasks table with its pandas metadata".into(),
        source,
    })
}

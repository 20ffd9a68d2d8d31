//! `meta/`'s parquet tables as read back: the episodes table's rows ([`EpisodeMeta`],
//! with our outcome columns and per-episode statistics) and the task strings, and the
//! parquet reading that the other readers ([`crate::reader`], [`crate::merge`],
//! [`crate::rewards`]) share. Reads files only.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use arrow::array::{Array, ArrayRef, BooleanArray, Float64Array, ListArray, StringArray};
use arrow::record_batch::RecordBatch;
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use super::DatasetError;
use super::columns::{ColumnTypeError, flatten, ints};
use super::stats::{FeatureStats, STAT_NAMES};

/// How one of our episodes was made and how it ended (absent in other datasets).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OutcomeMeta {
    /// The scenario's name (`scenario` column).
    pub scenario: String,
    /// The episode's seed.
    pub seed: u64,
    /// The scripted expert's fault: `none`, `over-squeeze` or `under-grip`.
    pub fault: String,
    /// Success by the paper's criteria (see [`crate::record::Outcome::success`]).
    pub success: bool,
    /// The object left the gripper before release.
    pub drop: bool,
    /// The object slid in the grasp by more than 1 cm.
    pub slip: bool,
    /// The object broke or kept a deformation over its tolerance.
    pub damage: bool,
    /// Why the episode ended so, in words.
    pub reason: String,
    /// Largest pad normal force during the episode (N).
    pub peak_force_n: f64,
    /// FNV-1a digest of `qpos` at every control tick, 16 hex digits.
    pub qpos_hash: String,
}

/// One row of the episodes table.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeMeta {
    /// The episode's index, 0.. in table order.
    pub episode_index: i64,
    /// Its task strings (ours: one, the scenario's instruction).
    pub tasks: Vec<String>,
    /// Frames.
    pub length: usize,
    /// Global `index` of the first frame.
    pub dataset_from_index: i64,
    /// Global `index` one past the last frame.
    pub dataset_to_index: i64,
    /// Chunk of its data file (`data/chunk_index`).
    pub data_chunk: i64,
    /// Its data file within the chunk (`data/file_index`).
    pub data_file: i64,
    /// How it was made and ended: our outcome columns, `None` in other datasets.
    pub outcome: Option<OutcomeMeta>,
    /// Per-feature statistics (`stats/{feature}/{stat}` columns).
    pub stats: BTreeMap<String, FeatureStats>,
}

/// The record batches of a parquet file: the given root columns (those present), or
/// all of them.
pub(crate) fn read_parquet(
    path: &Path,
    columns: Option<&[&str]>,
) -> Result<Vec<RecordBatch>, DatasetError> {
    // the parquet and arrow readers panic on some corrupt files (arrow-ipc 58.4 on an
    // embedded arrow schema whose integer type has bit width 0, one flipped footer
    // bit): a corrupt file is an error naming it, not a crash
    std::panic::catch_unwind(|| read_parquet_unguarded(path, columns)).unwrap_or_else(|p| {
        let why = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        Err(DatasetError::format(
            path,
            format!("corrupt parquet file: the parquet reader failed on it ({why})"),
        ))
    })
}

fn read_parquet_unguarded(
    path: &Path,
    columns: Option<&[&str]>,
) -> Result<Vec<RecordBatch>, DatasetError> {
    let mut file = File::open(path).map_err(|e| DatasetError::io(path, e))?;
    super::footer::check(&mut file).map_err(|m| DatasetError::format(path, m))?;
    let parquet = |what, source| DatasetError::Parquet {
        path: path.to_path_buf(),
        what,
        source,
    };
    let b = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| parquet("not a readable parquet file", e))?;
    let b = match columns {
        Some(cols) => {
            let schema = b.schema().clone();
            let roots: Vec<usize> = cols
                .iter()
                .filter_map(|c| schema.index_of(c).ok())
                .collect();
            let mask = ProjectionMask::roots(b.parquet_schema(), roots);
            b.with_projection(mask)
        }
        None => b,
    };
    let reader = b
        .build()
        .map_err(|e| parquet("cannot read its row groups", e))?;
    reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(|source| DatasetError::ArrowData {
            path: path.to_path_buf(),
            what: "corrupt parquet data".into(),
            source,
        })
}

/// Column `name` of a batch of the file `path`, or an error naming both.
pub(crate) fn column<'a>(
    b: &'a RecordBatch,
    name: &str,
    path: &Path,
) -> Result<&'a ArrayRef, DatasetError> {
    b.column_by_name(name)
        .ok_or_else(|| DatasetError::format(path, format!("no `{name}` column")))
}

/// A column's values through one of [`crate::columns`]' readers, a wrong type named
/// by file and column.
pub(crate) fn typed<T>(
    path: &Path,
    name: &str,
    read: Result<T, ColumnTypeError>,
) -> Result<T, DatasetError> {
    read.map_err(|source| DatasetError::Column {
        path: path.to_path_buf(),
        column: name.to_string(),
        source,
    })
}

/// A column's values as strings (cast when not already strings; empty strings when
/// it cannot be cast).
fn strings(col: &ArrayRef) -> Vec<String> {
    match col.as_any().downcast_ref::<StringArray>() {
        Some(s) => (0..s.len()).map(|i| s.value(i).to_string()).collect(),
        None => {
            let s = arrow::compute::cast(col, &arrow::datatypes::DataType::Utf8).ok();
            let s = s
                .as_ref()
                .and_then(|c| c.as_any().downcast_ref::<StringArray>().cloned());
            s.map(|s| (0..s.len()).map(|i| s.value(i).to_string()).collect())
                .unwrap_or_else(|| vec![String::new(); col.len()])
        }
    }
}

/// The `.parquet` files under `dir`, recursively, appended to `out`.
pub(crate) fn collect_parquet(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), DatasetError> {
    let rd = std::fs::read_dir(dir).map_err(|e| DatasetError::io(dir, e))?;
    for e in rd {
        let e = e.map_err(|e| DatasetError::io(dir, e))?;
        let p = e.path();
        if p.is_dir() {
            collect_parquet(&p, out)?;
        } else if p.extension().is_some_and(|x| x == "parquet") {
            out.push(p);
        }
    }
    Ok(())
}

/// The task strings of `meta/tasks.parquet`, by `task_index` (which must be 0..N).
pub(crate) fn read_tasks(path: &Path) -> Result<Vec<String>, DatasetError> {
    let batches = read_parquet(path, None)?;
    let mut tasks: Vec<(i64, String)> = vec![];
    for b in &batches {
        let idx = typed(
            path,
            "task_index",
            ints(column(b, "task_index", path)?.as_ref()),
        )?;
        let name = b
            .column_by_name("task")
            .or_else(|| b.column_by_name("__index_level_0__"))
            .ok_or_else(|| DatasetError::format(path, "no `task` column"))?;
        tasks.extend(idx.into_iter().zip(strings(name)));
    }
    tasks.sort();
    for (i, (k, _)) in tasks.iter().enumerate() {
        if *k != i as i64 {
            return Err(DatasetError::format(
                path,
                format!("task indices are not 0..{}", tasks.len()),
            ));
        }
    }
    Ok(tasks.into_iter().map(|(_, t)| t).collect())
}

/// The rows of one episodes-table file, with our outcome columns where present and
/// the `stats/{feature}/{stat}` columns as flat per-episode statistics.
pub(crate) fn read_episode_rows(path: &Path) -> Result<Vec<EpisodeMeta>, DatasetError> {
    let mut out = vec![];
    for b in read_parquet(path, None)? {
        let int = |name: &str| -> Result<Vec<i64>, DatasetError> {
            typed(path, name, ints(column(&b, name, path)?.as_ref()))
        };
        let epi = int("episode_index")?;
        let length = int("length")?;
        let from = int("dataset_from_index")?;
        let to = int("dataset_to_index")?;
        let chunk = int("data/chunk_index")?;
        let file = int("data/file_index")?;
        let tasks: Vec<Vec<String>> = match b
            .column_by_name("tasks")
            .and_then(|c| c.as_any().downcast_ref::<ListArray>())
        {
            Some(l) => (0..l.len()).map(|i| strings(&l.value(i))).collect(),
            None => vec![vec![]; b.num_rows()],
        };
        let has_outcome = b.column_by_name("success").is_some();
        let bools = |name: &str| -> Vec<bool> {
            b.column_by_name(name)
                .and_then(|c| c.as_any().downcast_ref::<BooleanArray>())
                .map(|a| (0..a.len()).map(|i| a.value(i)).collect())
                .unwrap_or_else(|| vec![false; b.num_rows()])
        };
        let strs = |name: &str| -> Vec<String> {
            b.column_by_name(name)
                .map(strings)
                .unwrap_or_else(|| vec![String::new(); b.num_rows()])
        };
        let (success, drop, slip, damage) = (
            bools("success"),
            bools("drop"),
            bools("slip"),
            bools("damage"),
        );
        let (scenario, fault, reason, hash) = (
            strs("scenario"),
            strs("fault"),
            strs("reason"),
            strs("qpos_hash"),
        );
        let seed = b
            .column_by_name("seed")
            .and_then(|c| ints(c.as_ref()).ok())
            .unwrap_or_else(|| vec![0; b.num_rows()]);
        let peak: Vec<f64> = b
            .column_by_name("peak_force_n")
            .and_then(|c| c.as_any().downcast_ref::<Float64Array>())
            .map(|a| a.values().to_vec())
            .unwrap_or_else(|| vec![0.0; b.num_rows()]);
        // per-episode stats: stats/{feature}/{stat}
        let mut stat_cols: BTreeMap<String, BTreeMap<String, Vec<f64>>> = BTreeMap::new();
        let schema = b.schema();
        for (f, col) in schema.fields().iter().zip(b.columns()) {
            let Some(rest) = f.name().strip_prefix("stats/") else {
                continue;
            };
            let Some((feat, stat)) = rest.rsplit_once('/') else {
                continue;
            };
            if !STAT_NAMES.contains(&stat) {
                continue;
            }
            if let Ok(v) = flatten(col.as_ref()) {
                stat_cols
                    .entry(feat.to_string())
                    .or_default()
                    .insert(stat.to_string(), v);
            }
        }
        // a feature's min, max and std must hold as many values as its mean
        for (feat, m) in &stat_cols {
            let Some(mean) = m.get("mean") else {
                continue;
            };
            for s in ["min", "max", "std"] {
                if let Some(v) = m.get(s)
                    && v.len() != mean.len()
                {
                    return Err(DatasetError::format(
                        path,
                        format!(
                            "`stats/{feat}/{s}` holds {} values, `stats/{feat}/mean` {}",
                            v.len(),
                            mean.len()
                        ),
                    ));
                }
            }
        }
        for r in 0..b.num_rows() {
            let mut stats = BTreeMap::new();
            for (feat, m) in &stat_cols {
                let (Some(min), Some(max), Some(mean), Some(std), Some(count)) = (
                    m.get("min"),
                    m.get("max"),
                    m.get("mean"),
                    m.get("std"),
                    m.get("count"),
                ) else {
                    continue;
                };
                let rows = b.num_rows().max(1);
                let n = mean.len() / rows;
                let c = count.len() / rows;
                // in range: all four hold `mean.len() >= rows * n` values (checked above)
                let sl = |v: &Vec<f64>| v[r * n..(r + 1) * n].to_vec();
                stats.insert(
                    feat.clone(),
                    FeatureStats {
                        shape: vec![n],
                        min: sl(min),
                        max: sl(max),
                        mean: sl(mean),
                        std: sl(std),
                        count: count.get(r * c).copied().unwrap_or(0.0) as u64,
                    },
                );
            }
            out.push(EpisodeMeta {
                episode_index: epi[r],
                tasks: tasks.get(r).cloned().unwrap_or_default(),
                length: length[r].max(0) as usize,
                dataset_from_index: from[r],
                dataset_to_index: to[r],
                data_chunk: chunk[r],
                data_file: file[r],
                outcome: has_outcome.then(|| OutcomeMeta {
                    scenario: scenario[r].clone(),
                    seed: seed[r] as u64,
                    fault: fault[r].clone(),
                    success: success[r],
                    drop: drop[r],
                    slip: slip[r],
                    damage: damage[r],
                    reason: reason[r].clone(),
                    peak_force_n: peak[r],
                    qpos_hash: hash[r].clone(),
                }),
                stats,
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use arrow::array::Int64Array;

    use super::*;
    use crate::columns::f64_column;
    use crate::writer::{batch, write_parquet};

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!(
            "haptic-dataset-tables-{}-{name}",
            std::process::id()
        ));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn an_unreadable_parquet_file_is_named_and_keeps_its_parquet_error() {
        let dir = scratch("garbage");
        let path = dir.join("tasks.parquet");
        std::fs::write(&path, b"not parquet").unwrap();
        let e = read_tasks(&path).unwrap_err();
        assert!(
            matches!(&e, DatasetError::Parquet { path: p, .. } if *p == path),
            "{e:?}"
        );
        let text = e.to_string();
        assert!(
            text.contains("tasks.parquet") && text.contains("not a readable parquet file"),
            "{text}"
        );
        assert!(std::error::Error::source(&e).is_some());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn episode_rows_name_a_mistyped_column_and_unequal_statistics() {
        let dir = scratch("rows");
        let path = dir.join("file-000.parquet");
        let int = |v: i64| Arc::new(Int64Array::from(vec![v])) as ArrayRef;
        let mut cols: Vec<(String, ArrayRef)> = [
            "episode_index",
            "length",
            "dataset_from_index",
            "dataset_to_index",
            "data/chunk_index",
            "data/file_index",
        ]
        .iter()
        .map(|n| (n.to_string(), int(0)))
        .collect();
        let stat = |n: usize| f64_column(vec![0.0; n], &[n]).unwrap();
        for (s, n) in [("min", 2), ("max", 2), ("mean", 2), ("std", 1)] {
            cols.push((format!("stats/x/{s}"), stat(n)));
        }
        cols.push(("stats/x/count".into(), int(1)));
        write_parquet(&path, &batch(cols.clone()).unwrap()).unwrap();
        let e = read_episode_rows(&path).unwrap_err().to_string();
        assert!(
            e.contains("file-000.parquet")
                && e.contains("`stats/x/std` holds 1 values, `stats/x/mean` 2"),
            "{e}"
        );
        // a string where an integer belongs
        cols.truncate(6);
        cols[1] = (
            "length".into(),
            Arc::new(StringArray::from(vec!["three"])) as ArrayRef,
        );
        write_parquet(&path, &batch(cols).unwrap()).unwrap();
        let e = read_episode_rows(&path).unwrap_err();
        assert!(
            matches!(&e, DatasetError::Column { column, .. } if column == "length"),
            "{e:?}"
        );
        assert!(
            e.to_string()
                .ends_with("column `length`: expected an integer column, found Utf8"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}

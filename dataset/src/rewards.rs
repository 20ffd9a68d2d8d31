//! The reward stage on a dataset: its tactile frames and gripper commands in, the
//! tables of `meta/rewards/` out (`calibration.json`, `steps.parquet`,
//! `episodes.parquet`), and back in for training.

use std::path::Path;
use std::sync::Arc;

use arrow::array::{ArrayRef, BooleanArray, Float64Array, Int64Array};

use super::columns::flatten;
use super::encode::{ACTION, STATE, TACTILE};
use super::reader::Dataset;
use super::tables::{read_parquet, typed};
use super::writer::{batch, write_parquet};
use super::{DatasetError, write_atomic};
use haptic_reward::{
    EpisodeInput, EpisodeRow, RewardConfig, RewardOutput, StepRow, TactileFrame, compute_rewards,
    gripper_closing,
};

/// Where `haptic-twin reward` writes.
pub const REWARDS_DIR: &str = "meta/rewards";

/// Index of the tactile gripper's value in state/action rows: the feature name
/// `right_gripper.pos` if present, else any `*gripper*` name, else the last value.
fn gripper_index(ds: &Dataset, key: &str) -> usize {
    let f = &ds.info().features[key];
    let names: Vec<String> = match &f.names {
        serde_json::Value::Array(a) => a
            .iter()
            .filter_map(|v| v.as_str().map(String::from))
            .collect(),
        serde_json::Value::Object(o) => o
            .values()
            .filter_map(|v| v.as_array())
            .flatten()
            .filter_map(|v| v.as_str().map(String::from))
            .collect(),
        _ => vec![],
    };
    names
        .iter()
        .position(|n| n == "right_gripper.pos")
        .or_else(|| names.iter().position(|n| n.contains("gripper")))
        .unwrap_or(f.numel().saturating_sub(1))
}

/// The reward stage's input, read from a dataset with our tactile columns. Episodes
/// without outcome columns (other people's recordings) count as neither successes
/// nor failures.
pub fn reward_inputs(ds: &Dataset, lead: f32) -> Result<Vec<EpisodeInput>, DatasetError> {
    ds.require(&[TACTILE, STATE, ACTION], "the tactile safety reward")?;
    let tf = &ds.info().features[TACTILE];
    if tf.shape != [2, 10, 10] {
        return Err(DatasetError::Invalid(format!(
            "{}: `{TACTILE}` has shape {:?}, the reward reads [2, 10, 10]",
            ds.root().display(),
            tf.shape
        )));
    }
    let (gs, ga) = (gripper_index(ds, STATE), gripper_index(ds, ACTION));
    let (ws, wa) = (
        ds.info().features[STATE].numel(),
        ds.info().features[ACTION].numel(),
    );
    for (key, g, w) in [(STATE, gs, ws), (ACTION, ga, wa)] {
        if g >= w {
            return Err(DatasetError::format(
                &ds.root().join("meta/info.json"),
                format!("`{key}` names its gripper value at position {g}, but has {w} values"),
            ));
        }
    }
    let mut out = Vec::with_capacity(ds.episodes().len());
    for i in 0..ds.episodes().len() {
        let ep = ds.episode(i, Some(&[TACTILE, STATE, ACTION, "task_index"]))?;
        let t = ep.numbers(TACTILE)?;
        let state = ep.numbers(STATE)?;
        let action = ep.numbers(ACTION)?;
        let task = ep.numbers("task_index")?;
        let n = ep.len();
        // the data file's rows must be as wide as info.json says
        for (key, values, width) in [(TACTILE, t, 200), (STATE, state, ws), (ACTION, action, wa)] {
            // widths come from info.json: the product must not overflow
            if n.checked_mul(width) != Some(values.len()) {
                return Err(DatasetError::format(
                    &ds.data_path(&ep.meta),
                    format!(
                        "`{key}`: {} values for {n} frames, info.json says {width} per frame",
                        values.len()
                    ),
                ));
            }
        }
        let tactile: Vec<TactileFrame> = t
            .chunks_exact(200)
            .map(|f| {
                std::array::from_fn(|p| {
                    std::array::from_fn(|r| std::array::from_fn(|c| f[p * 100 + r * 10 + c] as f32))
                })
            })
            .collect();
        let gripper_closed = (0..n)
            .map(|k| gripper_closing(state[k * ws + gs] as f32, action[k * wa + ga] as f32, lead))
            .collect();
        let o = ep.meta.outcome.clone().unwrap_or_default();
        out.push(EpisodeInput {
            episode_index: ep.meta.episode_index,
            task_index: task.first().copied().unwrap_or(0.0) as i64,
            tactile,
            gripper_closed,
            success: o.success,
            drop: o.drop,
            damage: o.damage,
            injected_fault: !o.fault.is_empty() && o.fault != "none",
        });
    }
    Ok(out)
}

/// Computes the reward for a dataset and writes `meta/rewards/`.
pub fn reward_dataset(ds: &Dataset, cfg: &RewardConfig) -> Result<RewardOutput, DatasetError> {
    let inputs = reward_inputs(ds, cfg.gripper_lead as f32)?;
    let out = compute_rewards(&inputs, cfg)?;
    write_reward_tables(ds.root(), &out)?;
    Ok(out)
}

/// Writes `calibration.json`, `steps.parquet` and `episodes.parquet`.
pub fn write_reward_tables(root: &Path, out: &RewardOutput) -> Result<(), DatasetError> {
    let dir = root.join(REWARDS_DIR);
    let path = dir.join("calibration.json");
    let cal =
        serde_json::to_vec_pretty(&out.calibration).map_err(|e| DatasetError::json(&path, e))?;
    write_atomic(&path, &cal)?;
    let s = &out.steps;
    let i64s = |f: fn(&StepRow) -> i64| -> ArrayRef {
        Arc::new(Int64Array::from(s.iter().map(f).collect::<Vec<_>>()))
    };
    let f64s = |f: fn(&StepRow) -> f64| -> ArrayRef {
        Arc::new(Float64Array::from(s.iter().map(f).collect::<Vec<_>>()))
    };
    let bools = |f: fn(&StepRow) -> bool| -> ArrayRef {
        Arc::new(BooleanArray::from(s.iter().map(f).collect::<Vec<_>>()))
    };
    let steps = batch(vec![
        ("index".into(), i64s(|r| r.index)),
        ("episode_index".into(), i64s(|r| r.episode_index)),
        ("frame_index".into(), i64s(|r| r.frame_index)),
        ("f_l".into(), f64s(|r| r.f_l)),
        ("f_r".into(), f64s(|r| r.f_r)),
        ("p_l".into(), f64s(|r| r.p_l)),
        ("p_r".into(), f64s(|r| r.p_r)),
        ("c_l".into(), f64s(|r| r.c_l)),
        ("c_r".into(), f64s(|r| r.c_r)),
        ("cop_l_x".into(), f64s(|r| r.cop_l_x)),
        ("cop_l_y".into(), f64s(|r| r.cop_l_y)),
        ("cop_r_x".into(), f64s(|r| r.cop_r_x)),
        ("cop_r_y".into(), f64s(|r| r.cop_r_y)),
        ("active_l".into(), bools(|r| r.active_l)),
        ("active_r".into(), bools(|r| r.active_r)),
        ("holding".into(), bools(|r| r.holding)),
        ("slip".into(), bools(|r| r.slip)),
        ("e".into(), f64s(|r| r.e)),
        ("r".into(), f64s(|r| r.r)),
        ("chunk_return".into(), f64s(|r| r.chunk_return)),
        ("z_chunk".into(), f64s(|r| r.z_chunk)),
        ("advantage".into(), f64s(|r| r.advantage)),
        ("weight".into(), f64s(|r| r.weight)),
    ])?;
    write_parquet(&dir.join("steps.parquet"), &steps)?;
    let e = &out.episodes;
    let ei64 = |f: fn(&EpisodeRow) -> i64| -> ArrayRef {
        Arc::new(Int64Array::from(e.iter().map(f).collect::<Vec<_>>()))
    };
    let ef64 = |f: fn(&EpisodeRow) -> f64| -> ArrayRef {
        Arc::new(Float64Array::from(e.iter().map(f).collect::<Vec<_>>()))
    };
    let ebool = |f: fn(&EpisodeRow) -> bool| -> ArrayRef {
        Arc::new(BooleanArray::from(e.iter().map(f).collect::<Vec<_>>()))
    };
    let eps = batch(vec![
        ("episode_index".into(), ei64(|r| r.episode_index)),
        ("task_index".into(), ei64(|r| r.task_index)),
        ("risk".into(), ef64(|r| r.risk)),
        ("r_step".into(), ef64(|r| r.r_step)),
        ("r_episode".into(), ef64(|r| r.r_episode)),
        ("success".into(), ebool(|r| r.success)),
        ("drop".into(), ebool(|r| r.drop)),
        ("damage".into(), ebool(|r| r.damage)),
        ("z_epi".into(), ef64(|r| r.z_epi)),
    ])?;
    write_parquet(&dir.join("episodes.parquet"), &eps)?;
    // the dataset's record of its files (when it keeps one) vouches for these too
    let rel = |f: &str| format!("{REWARDS_DIR}/{f}");
    let files = [
        rel("calibration.json"),
        rel("steps.parquet"),
        rel("episodes.parquet"),
    ];
    crate::digests::record_written(root, &files.iter().map(String::as_str).collect::<Vec<_>>())
}

/// Per-frame SA-RWFM weights and chunk z-scores, and per-episode z-scores, read back
/// from `meta/rewards/` (for the teacher's training).
#[derive(Debug, Clone, PartialEq)]
pub struct RewardTables {
    /// By global frame `index`: (episode_index, frame_index, chunk_return, advantage,
    /// weight).
    pub steps: Vec<(i64, i64, f64, f64, f64)>,
    /// By episode: (episode_index, z_epi, r_episode).
    pub episodes: Vec<(i64, f64, f64)>,
}

/// Reads `meta/rewards/` of a dataset (run `haptic-twin reward` first).
pub fn read_reward_tables(ds: &Dataset) -> Result<RewardTables, DatasetError> {
    let dir = ds.root().join(REWARDS_DIR);
    let steps_path = dir.join("steps.parquet");
    if !steps_path.exists() {
        return Err(DatasetError::Invalid(format!(
            "{}: no reward tables ({} is missing): run `haptic-twin reward --dataset {}` first",
            ds.root().display(),
            steps_path.display(),
            ds.root().display()
        )));
    }
    let read = |p: &Path, cols: &[&str]| -> Result<Vec<Vec<f64>>, DatasetError> {
        let mut out = vec![vec![]; cols.len()];
        for b in read_parquet(p, None)? {
            for (k, c) in cols.iter().enumerate() {
                let col = b
                    .column_by_name(c)
                    .ok_or_else(|| DatasetError::format(p, format!("no `{c}` column")))?;
                out[k].extend(typed(p, c, flatten(col.as_ref()))?);
            }
        }
        // one value per row in every column
        for (c, v) in cols.iter().zip(&out) {
            if v.len() != out[0].len() {
                return Err(DatasetError::format(
                    p,
                    format!(
                        "`{c}` holds {} values, `{}` {}: one per row expected",
                        v.len(),
                        cols[0],
                        out[0].len()
                    ),
                ));
            }
        }
        Ok(out)
    };
    let s = read(
        &steps_path,
        &[
            "episode_index",
            "frame_index",
            "z_chunk",
            "advantage",
            "weight",
        ],
    )?;
    let e = read(
        &dir.join("episodes.parquet"),
        &["episode_index", "z_epi", "r_episode"],
    )?;
    let total = ds.info().total_frames;
    if s[0].len() != total {
        return Err(DatasetError::Invalid(format!(
            "{}: {} reward rows for {total} frames: the dataset changed since `reward` ran; run it again",
            steps_path.display(),
            s[0].len()
        )));
    }
    Ok(RewardTables {
        steps: (0..s[0].len())
            .map(|i| (s[0][i] as i64, s[1][i] as i64, s[2][i], s[3][i], s[4][i]))
            .collect(),
        episodes: (0..e[0].len())
            .map(|i| (e[0][i] as i64, e[1][i], e[2][i]))
            .collect(),
    })
}

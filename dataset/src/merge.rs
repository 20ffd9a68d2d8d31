//! `haptic-twin dataset merge`: shards made by `generate --shard I/N` into one
//! dataset, in plan order, identical to what one unsharded run writes.

use std::path::Path;

use super::encode::EncodedEpisode;
use super::reader::Dataset;
use super::tables::read_parquet;
use super::writer::DatasetWriter;
use super::{DatasetError, write_atomic};
use crate::plan::{PLAN_FILE, PlanFile};
use crate::record::Outcome;
use crate::writer::TACTILE_SENSOR_KEY;

/// Index columns the writer sets itself.
const INDEX_COLUMNS: [&str; 4] = ["frame_index", "episode_index", "index", "task_index"];

/// The plan file of the shard at `root`.
fn plan_of(root: &Path) -> Result<PlanFile, DatasetError> {
    let path = root.join(PLAN_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        Err(source) => {
            return Err(DatasetError::NotAShard {
                root: root.to_path_buf(),
                path,
                source,
            });
        }
    };
    serde_json::from_str(&text).map_err(|e| DatasetError::json(&path, e))
}

/// Merges complete shards into a new dataset at `out`. Returns the episodes written.
pub fn merge(shards: &[&Path], out: &Path) -> Result<usize, DatasetError> {
    if shards.is_empty() {
        return Err(DatasetError::Invalid("no shard to merge".into()));
    }
    let mut parts = vec![];
    for s in shards {
        let plan = plan_of(s)?;
        let ds = Dataset::open(s)?;
        if ds.episodes().len() != plan.episodes.len() {
            return Err(DatasetError::Invalid(format!(
                "{}: shard incomplete ({} of {} episodes); finish it by re-running its generate command",
                s.display(),
                ds.episodes().len(),
                plan.episodes.len()
            )));
        }
        parts.push((plan, ds));
    }
    parts.sort_by_key(|(p, _)| p.episodes.first().map_or(usize::MAX, |e| e.plan_index));
    let mut spec = parts[0].0.spec.clone();
    spec.shard = None;
    let mut have = vec![];
    for (p, ds) in &parts {
        let mut other = p.spec.clone();
        other.shard = None;
        if other != spec {
            return Err(DatasetError::Invalid(format!(
                "{}: made with other generate arguments than {}",
                ds.root().display(),
                parts[0].1.root().display()
            )));
        }
        have.extend(p.episodes.iter().cloned());
    }
    // the plan's counts are the shard's word: check them against the episodes there
    // are before building the plan (a count of 2^53 would run for days)
    let planned = spec.episode_count();
    if planned != Some(have.len()) {
        return Err(DatasetError::Invalid(format!(
            "the shards hold {} of the plan's {} episodes: give every shard 0..N once",
            have.len(),
            planned.map_or_else(|| "(overflowing)".to_string(), |n| n.to_string())
        )));
    }
    let full = spec.full_plan();
    if have != full {
        return Err(DatasetError::Invalid(format!(
            "the shards hold {} of the plan's {} episodes, or overlap: give every shard 0..N once",
            have.len(),
            full.len()
        )));
    }
    let features = parts[0].1.info().features.clone();
    let fps = parts[0].1.info().fps().round() as u32;
    let plan = PlanFile {
        generator: parts[0].0.generator.clone(),
        spec,
        episodes: full,
    };
    if out.join("meta/info.json").exists() {
        return Err(DatasetError::Invalid(format!(
            "{} already holds a dataset; merge into a new folder",
            out.display()
        )));
    }
    let path = out.join(PLAN_FILE);
    let json = serde_json::to_vec_pretty(&plan).map_err(|e| DatasetError::json(&path, e))?;
    write_atomic(&path, &json)?;
    // the shards were made with one sensor model (the plans match): keep its note
    let sensor = parts[0].1.info().extra.get(TACTILE_SENSOR_KEY).cloned();
    let mut w = DatasetWriter::create(out, fps, features, sensor)?;
    for (_, ds) in &parts {
        for i in 0..ds.episodes().len() {
            w.commit(reencode(ds, i)?)?;
        }
    }
    Ok(w.len())
}

/// An episode of a dataset as the writer takes it (columns, stats, outcome).
fn reencode(ds: &Dataset, i: usize) -> Result<EncodedEpisode, DatasetError> {
    let meta = &ds.episodes()[i];
    let path = ds.data_path(meta);
    let batches = read_parquet(&path, None)?;
    let schema = batches
        .first()
        .map(|b| b.schema())
        .ok_or_else(|| DatasetError::format(&path, "empty data file"))?;
    let all = arrow::compute::concat_batches(&schema, &batches).map_err(|source| {
        DatasetError::ArrowData {
            path: path.clone(),
            what: "joining its record batches".into(),
            source,
        }
    })?;
    if all.num_rows() != meta.length {
        return Err(DatasetError::format(
            &path,
            "our shards keep one episode per data file; this one does not",
        ));
    }
    let mut columns = std::collections::BTreeMap::new();
    for (f, c) in schema.fields().iter().zip(all.columns()) {
        if !INDEX_COLUMNS.contains(&f.name().as_str()) {
            columns.insert(f.name().clone(), c.clone());
        }
    }
    let mut stats = meta.stats.clone();
    for k in INDEX_COLUMNS {
        stats.remove(k);
    }
    let o = meta.outcome.clone().unwrap_or_default();
    Ok(EncodedEpisode {
        length: meta.length,
        task: meta.tasks.first().cloned().unwrap_or_default(),
        columns,
        stats,
        outcome: Outcome {
            scenario: o.scenario.clone(),
            seed: o.seed,
            success: o.success,
            drop: o.drop,
            slip: o.slip,
            damage: o.damage,
            reason: o.reason.clone(),
            peak_force_n: o.peak_force_n,
            steps: meta.length,
            damage_trace: vec![],
            qpos_hash: u64::from_str_radix(&o.qpos_hash, 16).unwrap_or(0),
        },
        origin: super::encode::EpisodeOrigin {
            scenario: o.scenario,
            seed: o.seed,
            fault: o.fault,
        },
    })
}

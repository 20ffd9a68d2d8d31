//! `dataset info` and `dataset verify`: reading a LeRobot v3 dataset back, its totals
//! and outcomes, and its files against the digests recorded when they were written.
//! Reads datasets; writes nothing.

use std::path::Path;

use anyhow::{Result, bail};
use haptic_dataset::Dataset;

/// `haptic-twin dataset verify`: every recorded file against its digest. A mismatch
/// is an error (exit 1) after the report is printed.
pub fn run_verify(root: &Path, json: bool) -> Result<()> {
    let r = haptic_dataset::digests::verify(root)?;
    if json {
        say!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        for m in &r.mismatches {
            say!("  {}: {} ({})", m.file, m.problem, m.detail);
        }
        for f in &r.unrecorded {
            say!("  {f}: not in the record (added after the dataset was written)");
        }
        say!(
            "{}: {} of {} recorded files ({:.1} MB) match their SHA-256{}",
            root.display(),
            r.checked - r.mismatches.len(),
            r.checked,
            r.bytes as f64 / 1e6,
            if r.unrecorded.is_empty() {
                String::new()
            } else {
                format!("; {} files not recorded", r.unrecorded.len())
            }
        );
    }
    if !r.ok() {
        bail!(
            "{}: {} files do not match the record: {}",
            root.display(),
            r.mismatches.len(),
            r.mismatches
                .iter()
                .map(|m| format!("{} {}", m.file, m.problem))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(())
}

/// `haptic-twin dataset info`: totals, features and episodes of any LeRobot v3 dataset.
pub fn run_info(root: &Path, json: bool) -> Result<()> {
    let ds = Dataset::open(root)?;
    let info = ds.info();
    if json {
        let eps: Vec<_> = ds
            .episodes()
            .iter()
            .map(|m| {
                serde_json::json!({
                    "episode_index": m.episode_index,
                    "length": m.length,
                    "tasks": m.tasks,
                    "outcome": m.outcome.as_ref().map(|o| serde_json::json!({
                        "scenario": o.scenario, "seed": o.seed, "fault": o.fault,
                        "success": o.success, "drop": o.drop, "slip": o.slip,
                        "damage": o.damage, "reason": o.reason,
                    })),
                })
            })
            .collect();
        say!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "info": info, "tasks": ds.tasks(), "episodes": eps
            }))?
        );
        return Ok(());
    }
    say!(
        "{}: LeRobot {} dataset, {} episodes, {} frames at {} fps, robot {}",
        root.display(),
        info.codebase_version,
        info.total_episodes,
        info.total_frames,
        info.fps,
        info.robot_type.as_deref().unwrap_or("?")
    );
    for (k, f) in &info.features {
        say!("  {k:<36} {:<8} {:?}", f.dtype, f.shape);
    }
    for (i, t) in ds.tasks().iter().enumerate() {
        say!("  task {i}: {t}");
    }
    let with_outcome = ds.episodes().iter().filter(|m| m.outcome.is_some()).count();
    if with_outcome > 0 {
        let ok = ds
            .episodes()
            .iter()
            .filter(|m| m.outcome.as_ref().is_some_and(|o| o.success))
            .count();
        say!("  outcomes: {ok} of {with_outcome} episodes succeeded");
    }
    Ok(())
}

//! `haptic-twin generate`: the scripted expert's success and faulty episodes,
//! recorded into a LeRobot v3 dataset, in parallel, resumable, shardable.
//!
//! The plan is fixed by the arguments: for each scenario in order, `success` clean
//! and `faulty` faulty episodes (the faulty ones spread evenly among the clean ones,
//! each an over-squeeze or an under-grip by its seed's parity), episode `k` of the
//! plan with seed `seed + k`. A shard `I/N` takes the plan's `I`-th of `N` contiguous
//! slices; `dataset merge` puts the shards back in plan order. Episodes run on
//! `jobs` threads, taken in plan order, and are committed in plan order, so the
//! result is the same for any number of jobs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;

use serde::{Deserialize, Serialize};

use super::encode::{EncodedEpisode, EpisodeOrigin, encode_episode, features};
use super::writer::DatasetWriter;
use super::{DatasetError, write_atomic};
use crate::episode::{EpisodeRecord, RecordOptions};
use crate::expert::{ExecNoiseSpec, Fault, run_expert_perturbed};
use crate::scenario::Scenario;

/// The plan file in `meta/`.
pub const PLAN_FILE: &str = "meta/haptic_twin.json";

/// What to generate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GenerateSpec {
    /// Per scenario (name or path as given): clean and faulty episode counts.
    pub scenarios: Vec<ScenarioCounts>,
    pub seed: u64,
    /// Cameras to record (empty: none).
    pub cameras: Vec<String>,
    pub width: u32,
    pub height: u32,
    /// `(I, N)`: this run makes shard `I` of `N`.
    pub shard: Option<(usize, usize)>,
    /// The expert's execution noise: standard deviation of each right-arm joint's
    /// offset (degrees), 0 for none (see [`crate::episode::ExecNoise`]). Plans
    /// written before it read 0.
    #[serde(default)]
    pub exec_noise_deg: f64,
    /// One grip excursion during the carry of each clean episode (see
    /// [`crate::expert::ExecNoiseSpec::grip_excursions`]). Plans written before it
    /// read false.
    #[serde(default)]
    pub grip_excursions: bool,
}

/// Episode counts of one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioCounts {
    pub scenario: String,
    pub success: usize,
    pub faulty: usize,
}

/// One planned episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannedEpisode {
    /// Position in the whole (unsharded) plan.
    pub plan_index: usize,
    pub scenario: String,
    pub seed: u64,
    /// `none`, `over-squeeze` or `under-grip`.
    pub fault: String,
}

/// The plan file's content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanFile {
    pub generator: String,
    pub spec: GenerateSpec,
    /// This dataset's episodes, in order (a shard's slice of the plan).
    pub episodes: Vec<PlannedEpisode>,
}

impl GenerateSpec {
    /// The paper's dataset: jar 70 + 20, waffles 70 + 20, egg 100 + 30 (310 episodes).
    pub fn paper(seed: u64) -> Self {
        let c = |s: &str, success, faulty| ScenarioCounts {
            scenario: s.into(),
            success,
            faulty,
        };
        GenerateSpec {
            scenarios: vec![c("jar", 70, 20), c("waffles", 70, 20), c("egg", 100, 30)],
            seed,
            cameras: vec![],
            width: 128,
            height: 128,
            shard: None,
            exec_noise_deg: 0.0,
            grip_excursions: false,
        }
    }

    /// The whole plan, before sharding.
    pub fn full_plan(&self) -> Vec<PlannedEpisode> {
        let mut plan = vec![];
        for c in &self.scenarios {
            let n = c.success + c.faulty;
            let mut faults = 0;
            for k in 0..n {
                // Bresenham-like spread: the faulty episodes are evenly interleaved
                let faulty = (k + 1) * c.faulty / n.max(1) > k * c.faulty / n.max(1);
                let plan_index = plan.len();
                let seed = self.seed.wrapping_add(plan_index as u64);
                // the task's faulty episodes take turns, over-squeeze first (by seed
                // parity, every second episode of a half-faulty plan had the same fault)
                let fault = if faulty {
                    faults += 1;
                    if faults % 2 == 1 {
                        Fault::OverSqueeze
                    } else {
                        Fault::UnderGrip
                    }
                } else {
                    Fault::None
                };
                plan.push(PlannedEpisode {
                    plan_index,
                    scenario: c.scenario.clone(),
                    seed,
                    fault: fault_name(fault).into(),
                });
            }
        }
        plan
    }

    /// This run's episodes (the shard's slice of the plan).
    pub fn plan(&self) -> Result<Vec<PlannedEpisode>, DatasetError> {
        let full = self.full_plan();
        match self.shard {
            None => Ok(full),
            Some((i, n)) => {
                if n == 0 || i >= n {
                    return Err(DatasetError::Invalid(format!(
                        "--shard {i}/{n}: I must be in 0..N (shards are numbered from 0)"
                    )));
                }
                let t = full.len();
                Ok(full[i * t / n..(i + 1) * t / n].to_vec())
            }
        }
    }
}

/// A fault's name in the plan and the episodes table.
pub fn fault_name(f: Fault) -> &'static str {
    match f {
        Fault::None => "none",
        Fault::OverSqueeze => "over-squeeze",
        Fault::UnderGrip => "under-grip",
        Fault::Mix => "mix",
    }
}

/// What generation reports after each committed episode.
#[derive(Debug, Clone)]
pub struct Progress {
    /// Episodes in the dataset now, and planned in all.
    pub done: usize,
    pub total: usize,
    /// Episodes this run found already committed.
    pub resumed: usize,
    /// The episode just committed.
    pub episode: PlannedEpisode,
    pub success: bool,
    pub reason: String,
}

/// Time spent per stage, summed over workers (s).
#[derive(Debug, Clone, Default, Serialize)]
pub struct StageTimes {
    /// Running episodes (physics, tactile, damage, rendering, the expert's control).
    pub simulate_s: f64,
    /// Of which: MuJoCo stepping, tactile sensing, damage, rendering.
    pub stages: crate::episode::StageTiming,
    /// Encoding frames (PNG, arrow).
    pub encode_s: f64,
    /// Committing (parquet, metadata).
    pub write_s: f64,
}

impl StageTimes {
    /// Adds another run's times to these.
    pub fn add(&mut self, o: &StageTimes) {
        self.simulate_s += o.simulate_s;
        self.stages.physics_s += o.stages.physics_s;
        self.stages.tactile_s += o.stages.tactile_s;
        self.stages.damage_s += o.stages.damage_s;
        self.stages.render_s += o.stages.render_s;
        self.encode_s += o.encode_s;
        self.write_s += o.write_s;
    }
}

/// Generates (or resumes) the dataset at `out`. `on_commit` is called after each
/// committed episode, with the episode's full recording (every body's pose at every
/// tick, for 3D replays) for the first `keep_records` episodes of the plan; setting `stop` ends the run cleanly: nothing more is committed,
/// and the episodes in flight are dropped (a re-run makes them again).
pub fn generate(
    spec: &GenerateSpec,
    out: &Path,
    jobs: usize,
    stop: &AtomicBool,
    keep_records: usize,
    on_commit: &mut dyn FnMut(&Progress, &EncodedEpisode, Option<&EpisodeRecord>),
) -> Result<StageTimes, DatasetError> {
    let plan = spec.plan()?;
    let scenarios: BTreeMap<String, Scenario> = spec
        .scenarios
        .iter()
        .map(|c| {
            Scenario::resolve(&c.scenario)
                .map(|s| (c.scenario.clone(), s))
                .map_err(|e| DatasetError::Invalid(e.to_string()))
        })
        .collect::<Result<_, _>>()?;
    let fps = scenarios
        .values()
        .map(|s| s.control_hz)
        .next()
        .unwrap_or(30.0);
    if scenarios.values().any(|s| s.control_hz != fps) {
        return Err(DatasetError::Invalid(
            "all scenarios of one dataset must share a control rate (LeRobot datasets have one fps)".into(),
        ));
    }
    let plan_file = PlanFile {
        generator: format!("haptic-twin {}", env!("CARGO_PKG_VERSION")),
        spec: spec.clone(),
        episodes: plan.clone(),
    };
    let mut writer = open_writer(out, &plan_file, fps)?;
    let resumed = writer.len();
    let total = plan.len();
    let mut times = StageTimes::default();
    if resumed >= total {
        return Ok(times);
    }
    let todo = &plan[resumed..];
    let next = AtomicUsize::new(0);
    let (tx, rx) = mpsc::channel::<(usize, Result<Ran, DatasetError>)>();
    let opts = RecordOptions {
        cameras: spec.cameras.clone(),
        width: spec.width,
        height: spec.height,
        body_poses: false,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| DatasetError::Invalid(format!("thread pool: {e}")))?;
    let mut result = Ok(());
    let noise = ExecNoiseSpec {
        sigma_deg: spec.exec_noise_deg,
        grip_excursions: spec.grip_excursions,
        ..ExecNoiseSpec::OFF
    };
    std::thread::scope(|ts| {
        let (next, opts, scenarios, pool) = (&next, &opts, &scenarios, &pool);
        ts.spawn(move || {
            pool.scope(|s| {
                for _ in 0..jobs.max(1) {
                    let tx = tx.clone();
                    s.spawn(move |_| {
                        loop {
                            if stop.load(Ordering::Relaxed) {
                                break;
                            }
                            let k = next.fetch_add(1, Ordering::SeqCst);
                            let Some(item) = todo.get(k) else { break };
                            let keep = resumed + k < keep_records;
                            let r = run_one(item, &scenarios[&item.scenario], opts, keep, noise);
                            let failed = r.is_err();
                            if tx.send((k, r)).is_err() || failed {
                                break;
                            }
                        }
                    });
                }
                drop(tx);
            });
            // free the workers' GL contexts on their threads before the pool goes
            pool.broadcast(|_| haptic_sim::camera::release_thread_gl());
        });
        // commit in plan order
        let mut pending: BTreeMap<usize, Ran> = BTreeMap::new();
        let mut want = 0;
        for (k, r) in rx.iter() {
            match r {
                Ok(v) => {
                    pending.insert(k, v);
                }
                Err(e) => {
                    stop.store(true, Ordering::Relaxed);
                    result = Err(DatasetError::Invalid(format!(
                        "episode {} ({} seed {}): {e}",
                        resumed + k,
                        todo[k].scenario,
                        todo[k].seed
                    )));
                    break;
                }
            }
            while !stop.load(Ordering::Relaxed)
                && let Some((enc, sim, encode, stages, record)) = pending.remove(&want)
            {
                let t0 = std::time::Instant::now();
                let progress = Progress {
                    done: resumed + want + 1,
                    total,
                    resumed,
                    episode: todo[want].clone(),
                    success: enc.outcome.success,
                    reason: enc.outcome.reason.clone(),
                };
                if let Err(e) = writer.commit(enc.clone()) {
                    stop.store(true, Ordering::Relaxed);
                    result = Err(e);
                    break;
                }
                times.simulate_s += sim;
                times.stages.physics_s += stages.physics_s;
                times.stages.tactile_s += stages.tactile_s;
                times.stages.damage_s += stages.damage_s;
                times.stages.render_s += stages.render_s;
                times.encode_s += encode;
                times.write_s += t0.elapsed().as_secs_f64();
                on_commit(&progress, &enc, record.as_ref());
                want += 1;
            }
            if result.is_err() || stop.load(Ordering::Relaxed) {
                break;
            }
        }
        // drain: workers stop after their current episode
        stop.store(true, Ordering::Relaxed);
        for _ in rx.iter() {}
    });
    result.map(|_| times)
}

/// A finished episode: encoded, with its simulate and encode times and stage split.
type Ran = (
    EncodedEpisode,
    f64,
    f64,
    crate::episode::StageTiming,
    Option<EpisodeRecord>,
);

fn run_one(
    item: &PlannedEpisode,
    scenario: &Scenario,
    opts: &RecordOptions,
    keep: bool,
    noise: ExecNoiseSpec,
) -> Result<Ran, DatasetError> {
    let opts = &RecordOptions {
        body_poses: keep,
        ..opts.clone()
    };
    let fault: Fault = item
        .fault
        .parse()
        .map_err(|e: crate::EvalError| DatasetError::Invalid(e.to_string()))?;
    let t0 = std::time::Instant::now();
    let (outcome, record) =
        run_expert_perturbed(scenario, item.seed, fault, Some(opts.clone()), None, noise)
            .map_err(|e| DatasetError::Invalid(e.to_string()))?;
    let t1 = std::time::Instant::now();
    let origin = EpisodeOrigin {
        scenario: scenario.name.clone(),
        seed: item.seed,
        fault: item.fault.clone(),
    };
    let enc = encode_episode(&record, &outcome, &scenario.instruction, origin)?;
    Ok((
        enc,
        (t1 - t0).as_secs_f64(),
        t1.elapsed().as_secs_f64(),
        record.timing,
        keep.then_some(record),
    ))
}

/// A writer for `out`: a new dataset, or the one a previous run of the same plan
/// left (resumed); anything else there is refused.
fn open_writer(out: &Path, plan: &PlanFile, fps: f64) -> Result<DatasetWriter, DatasetError> {
    let plan_path = out.join(PLAN_FILE);
    if out.join("meta/info.json").exists() {
        let text = std::fs::read_to_string(&plan_path).map_err(|e| {
            DatasetError::Invalid(format!(
                "{} holds a dataset that `generate` did not make ({}: {e}); choose another --out",
                out.display(),
                plan_path.display()
            ))
        })?;
        let old: PlanFile =
            serde_json::from_str(&text).map_err(|e| DatasetError::format(&plan_path, e))?;
        if old.spec != plan.spec || old.episodes != plan.episodes {
            return Err(DatasetError::Invalid(format!(
                "{} holds a dataset generated with other arguments ({}); re-run with the same arguments to resume it, or choose another --out",
                out.display(),
                plan_path.display()
            )));
        }
        return DatasetWriter::resume(out);
    }
    if out.exists() {
        let stray: Vec<PathBuf> = std::fs::read_dir(out)
            .map_err(|e| DatasetError::io(out, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| !(p.ends_with("meta") || p.ends_with("data")))
            .collect();
        if !stray.is_empty() {
            return Err(DatasetError::Invalid(format!(
                "{} is not empty and holds no dataset (found {}); choose an empty or new folder",
                out.display(),
                stray[0].display()
            )));
        }
    }
    let json = serde_json::to_vec_pretty(plan).map_err(|e| DatasetError::Invalid(e.to_string()))?;
    write_atomic(&plan_path, &json)?;
    DatasetWriter::create(
        out,
        fps.round() as u32,
        features(&plan.spec.cameras, plan.spec.width, plan.spec.height),
    )
}

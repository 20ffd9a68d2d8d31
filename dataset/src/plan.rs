//! The generation plan of a dataset (`meta/haptic_twin.json`): which scenario, seed
//! and scripted fault each episode is made with, and the arguments of the run, so
//! that an interrupted generation resumes and shards merge in plan order. Pure data
//! and arithmetic: `haptic-tasks::generate` writes and follows the plan,
//! [`crate::merge`] checks shards against it.

use serde::{Deserialize, Serialize};

use crate::DatasetError;

/// The plan's name for an episode of the clean expert (`haptic_tasks::expert::Fault::None`).
pub const NO_FAULT: &str = "none";
/// The plan's name for an over-squeezing expert (`Fault::OverSqueeze`).
pub const OVER_SQUEEZE: &str = "over-squeeze";
/// The plan's name for an under-gripping expert (`Fault::UnderGrip`).
pub const UNDER_GRIP: &str = "under-grip";

/// The plan file in `meta/`.
pub const PLAN_FILE: &str = "meta/haptic_twin.json";

/// What to generate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GenerateSpec {
    /// Per scenario (name or path as given): clean and faulty episode counts.
    pub scenarios: Vec<ScenarioCounts>,
    /// The run's seed: episode `k` of the whole plan gets seed `seed + k` (wrapping).
    pub seed: u64,
    /// Cameras to record (empty: none).
    pub cameras: Vec<String>,
    /// Camera frame width (px).
    pub width: u32,
    /// Camera frame height (px).
    pub height: u32,
    /// `(I, N)`: this run makes shard `I` of `N`.
    pub shard: Option<(usize, usize)>,
    /// The expert's execution noise: standard deviation of each right-arm joint's
    /// offset (degrees), 0 for none (see `haptic_tasks::episode::ExecNoise`). Plans
    /// written before it read 0.
    #[serde(default)]
    pub exec_noise_deg: f64,
    /// One grip excursion during the carry of each clean episode (see
    /// `haptic_tasks::expert::ExecNoiseSpec::grip_excursions`). Plans written before it
    /// read false.
    #[serde(default)]
    pub grip_excursions: bool,
}

/// Episode counts of one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioCounts {
    /// Scenario name or file path, as given.
    pub scenario: String,
    /// Episodes of the clean expert (fault [`NO_FAULT`]).
    pub success: usize,
    /// Episodes of a faulty expert, [`OVER_SQUEEZE`] and [`UNDER_GRIP`] by turns, spread
    /// evenly among the clean ones.
    pub faulty: usize,
}

/// One planned episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannedEpisode {
    /// Position in the whole (unsharded) plan.
    pub plan_index: usize,
    /// Scenario name or file path, as given.
    pub scenario: String,
    /// The episode's seed (the spec's seed plus `plan_index`).
    pub seed: u64,
    /// `none`, `over-squeeze` or `under-grip`.
    pub fault: String,
}

/// The plan file's content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanFile {
    /// The program that wrote it, e.g. `haptic-twin 0.1.0`.
    pub generator: String,
    /// The arguments of the run.
    pub spec: GenerateSpec,
    /// This dataset's episodes, in order (a shard's slice of the plan).
    pub episodes: Vec<PlannedEpisode>,
}

/// Reads `--shard I/N`: shard `I` of `N`, numbered from 0. Errors quote the text.
pub fn parse_shard(text: &str) -> Result<(usize, usize), DatasetError> {
    let bad = |m: String| DatasetError::Invalid(format!("--shard `{text}`: {m}"));
    let (i, n) = text
        .split_once('/')
        .ok_or_else(|| bad("expected I/N, e.g. 0/4".into()))?;
    let i: usize = i.parse().map_err(|e| bad(format!("I: {e}")))?;
    let n: usize = n.parse().map_err(|e| bad(format!("N: {e}")))?;
    if n == 0 || i >= n {
        return Err(DatasetError::Invalid(format!(
            "--shard {i}/{n}: I must be in 0..N (shards are numbered from 0)"
        )));
    }
    Ok((i, n))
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
                        OVER_SQUEEZE
                    } else {
                        UNDER_GRIP
                    }
                } else {
                    NO_FAULT
                };
                plan.push(PlannedEpisode {
                    plan_index,
                    scenario: c.scenario.clone(),
                    seed,
                    fault: fault.into(),
                });
            }
        }
        plan
    }

    /// Episodes of the whole plan, `None` when the count overflows (a plan file's
    /// counts are outside input: [`crate::merge`] checks them before building the plan).
    pub fn episode_count(&self) -> Option<usize> {
        self.scenarios.iter().try_fold(0usize, |n, c| {
            n.checked_add(c.success)?.checked_add(c.faulty)
        })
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
                // the cut points in u128: `i * t` overflows usize for a shard number
                // near usize::MAX (`--shard 18446744073709551614/18446744073709551615`)
                let t = full.len() as u128;
                let cut = |k: usize| (k as u128 * t / n as u128) as usize;
                Ok(full[cut(i)..cut(i + 1)].to_vec())
            }
        }
    }
}

//! What a trial gives back: the report's row ([`TrialResult`]) with its failure kind
//! ([`FailureKind`]) and measured round trips, the wall-clock split, the reward
//! stage's input and the optional recording ([`TrialRun`]), and how an episode's
//! outcome is classified. Pure data; touches nothing.

use haptic_dataset::record::{EpisodeRecord, Outcome};
use haptic_reward::EpisodeInput;
use serde::{Deserialize, Serialize};

/// Why a trial failed (the report's failure breakdown).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    /// Broken, crushed or dented past tolerance.
    Damage,
    /// Left the gripper before release.
    Drop,
    /// Slid in the grasp by more than 1 cm.
    Slip,
    /// Moved, but did not end at rest inside the target.
    Misplaced,
    /// The time limit passed with the task undone (object never moved, carton
    /// not opened, not at rest).
    Timeout,
    /// The policy returned a non-finite or far out-of-range action.
    InvalidAction,
    /// The physics diverged under the policy's commands.
    Unstable,
    /// A remote policy did not answer usably (timeout, closed, server error,
    /// garbage or misshapen actions).
    PolicyError,
}

impl FailureKind {
    /// Every kind, in report order.
    pub const ALL: [FailureKind; 8] = [
        FailureKind::Damage,
        FailureKind::Drop,
        FailureKind::Slip,
        FailureKind::Misplaced,
        FailureKind::Timeout,
        FailureKind::InvalidAction,
        FailureKind::Unstable,
        FailureKind::PolicyError,
    ];

    /// The snake_case name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            FailureKind::Damage => "damage",
            FailureKind::Drop => "drop",
            FailureKind::Slip => "slip",
            FailureKind::Misplaced => "misplaced",
            FailureKind::Timeout => "timeout",
            FailureKind::InvalidAction => "invalid_action",
            FailureKind::Unstable => "unstable",
            FailureKind::PolicyError => "policy_error",
        }
    }
}

/// One trial's result, as the report keeps it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialResult {
    /// Row label of the policy.
    pub policy: String,
    /// Task (scenario) name.
    pub task: String,
    /// Trial number within the task (0-based).
    pub trial: usize,
    /// The episode's seed (object randomisation, tactile noise).
    pub seed: u64,
    /// Whether the task was judged done by the paper's success criteria.
    pub success: bool,
    /// `None` on success.
    pub failure: Option<FailureKind>,
    /// The outcome's reason, as the episode judged it.
    pub reason: String,
    /// Largest pad normal force (N).
    pub peak_force_n: f64,
    /// Control ticks run.
    pub steps: usize,
    /// Chunks requested from the policy (0 for the expert).
    pub chunks: usize,
    /// Action values clamped into their servo range.
    pub clamped: usize,
    /// `R_episode` of the tactile safety reward (filled in after all trials).
    pub reward: Option<f64>,
    /// FNV-1a digest of `qpos` at every control tick.
    #[serde(serialize_with = "hex")]
    pub qpos_hash: u64,
    /// Remote policies: the measured wall-clock round trip per request (ms), mean
    /// and largest, beside the simulated latency the loop applied. Measured, so not
    /// the same from run to run (`None` for local policies and the expert).
    pub round_trip_ms: Option<RoundTrip>,
    /// The physical parameters this trial drew (`eval --perturb`), in
    /// [`crate::perturb::Param::ALL`]'s order; empty without perturbations.
    #[serde(skip_serializing_if = "Vec::is_empty", serialize_with = "as_map")]
    pub perturbation: Vec<(String, f64)>,
}

fn as_map<S: serde::Serializer>(v: &[(String, f64)], s: S) -> std::result::Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    let mut m = s.serialize_map(Some(v.len()))?;
    for (k, x) in v {
        m.serialize_entry(k, x)?;
    }
    m.end()
}

/// Measured round trips of a trial's requests to a remote policy (ms).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RoundTrip {
    /// Requests answered or failed.
    pub requests: usize,
    /// Mean round trip (ms).
    pub mean_ms: f64,
    /// Largest round trip (ms).
    pub max_ms: f64,
    /// The simulated latency the loop applied (`--latency-ms`).
    pub simulated_ms: f64,
}

fn hex<S: serde::Serializer>(v: &u64, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(&format!("{v:016x}"))
}

/// Wall-clock split of a trial (s): not part of the report, which must be the same
/// on every run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TrialTiming {
    /// Stepping the twin, tactile, damage, judging (and the expert's IK).
    pub physics_s: f64,
    /// Inside `Policy::act` (and building observations).
    pub inference_s: f64,
}

/// Everything one trial produced.
#[derive(Debug, Clone)]
pub struct TrialRun {
    /// The report's row.
    pub result: TrialResult,
    /// The reward stage's input (30 Hz tactile, gripper closing).
    pub reward_input: EpisodeInput,
    /// Wall-clock split (not part of the report).
    pub timing: TrialTiming,
    /// The episode's per-tick recording, when asked for (the `--rerun` hook).
    pub record: Option<EpisodeRecord>,
    /// Real-time chunking was asked for and the policy could not continue a prefix,
    /// so its chunks were merged instead.
    pub rtc_unsupported: bool,
}

/// The failure kind and the reason to report for an outcome: `moved` when the task
/// object ended more than [`super::MOVED_M`] from where it was placed, `timed_out`
/// when the trial ran to the time limit.
pub fn classify(o: &Outcome, moved: bool, timed_out: bool) -> (Option<FailureKind>, String) {
    if o.success {
        return (None, o.reason.clone());
    }
    let kind = if o.reason.starts_with("invalid action") {
        FailureKind::InvalidAction
    } else if o.damage {
        FailureKind::Damage
    } else if o.drop {
        FailureKind::Drop
    } else if o.slip {
        FailureKind::Slip
    } else if o.reason.starts_with("misplaced") && moved {
        FailureKind::Misplaced
    } else {
        FailureKind::Timeout
    };
    let reason = if kind == FailureKind::Timeout && timed_out && o.reason != "timeout" {
        format!("timeout: {}", o.reason)
    } else {
        o.reason.clone()
    };
    (Some(kind), reason)
}

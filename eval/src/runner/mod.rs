//! One trial: a policy (or the expert) on one scenario and seed, in the closed loop
//! observation → policy → action chunk → executed at the scenario's 30 Hz.
//!
//! **sync**: when the action queue is empty the robot sends an observation; the
//! inference latency passes in simulated time (`⌈L · 30 / 1000⌉` control ticks) with
//! the robot holding its last targets; then it executes the first `action_steps`
//! steps of the chunk (all `K` by default) and asks again. With temporal ensembling
//! (`ensemble = Some(m)`, ACT's: Zhao et al. 2023) every chunk received is kept while
//! it covers coming ticks, and each executed action is the weighted mean of all the
//! kept chunks' steps for that tick, weight `exp(−m·i)` with `i = 0` the oldest
//! chunk (m = 0: a plain mean; m > 0 favours older chunks). Steps past the chunk's
//! end are never executed, as without ensembling.
//!
//! **async** (LeRobot's asynchronous inference, the paper's "async" rows): when the
//! queue has no more than `threshold · K` actions left (½ by default) and no
//! request is in flight, the robot sends the current observation and keeps
//! executing its queue while the latency passes. The chunk's step `i` is meant for
//! tick `t_obs + i`: steps for ticks that already went by are skipped, steps that
//! overlap queued actions are merged `old_weight · old + (1 − old_weight) · new`
//! (0.3 / 0.7 as LeRobot's weighted average), the rest are appended. An empty queue
//! holds the last targets. With real-time chunking (`rtc`, Black et al. 2025; LeRobot
//! has it for SmolVLA) the request carries the queue as the chunk's prefix, the
//! policy samples a chunk that continues it (`haptic_policy::rtc`), and the arrived
//! chunk replaces the queue from the tick it arrives at instead of being averaged
//! into it. Policies that cannot continue a prefix (servers whose metadata does not
//! say `real_time_chunking`) keep LeRobot's merge.
//!
//! Both modes: actions are LeRobot units. A non-finite value, or one more than
//! [`RANGE_TOLERANCE`] of the joint's span outside its servo range, ends the trial
//! as a failure, `invalid action: …`; values out of range by less are clamped to the
//! range (as the servo's own limits do) and counted. A policy's trial ends at
//! success (the task judged done with the gripper let go for [`SETTLE_TICKS`]
//! ticks), at the first unrecoverable failure (damage, drop or slip: the outcome
//! can no longer change to success), or at the scenario's time limit.
//!
//! This module holds the loop's limits and a trial's plan; its parts are the loop's
//! settings (`config`: [`Mode`], [`LoopConfig`]), what a trial gives back (`result`:
//! [`TrialResult`], [`FailureKind`], …), the chunk queue of the sync and async loops
//! with real-time chunking and the observations sent to the policy (`queue`), one
//! tick of a policy's loop (`step`: [`ClosedLoop`], shared with the Python
//! environment), and the trial loops of the expert and of a policy (`trial`). They
//! drive an episode of `haptic-tasks` and touch the twin through it.

mod config;
mod queue;
mod result;
mod step;
mod trial;

use crate::error::Result;
use crate::spec::Driver;
use haptic_tasks::scenario::Scenario;

pub use config::{LoopConfig, Mode};
pub use result::{FailureKind, RoundTrip, TrialResult, TrialRun, TrialTiming, classify};
pub use step::{ClosedLoop, Tick, action_targets, servo_targets, task_damaged};
use trial::{run_expert_trial, run_policy_trial};

/// Share of a joint's span an action may fall outside its range and still be
/// clamped; further out it is an invalid action.
pub const RANGE_TOLERANCE: f64 = 0.25;
/// Control ticks the task must stay done, with both pads free, before a policy's
/// trial ends as a success.
pub const SETTLE_TICKS: usize = 10;
/// Camera frame size for policies that read images (px).
pub const CAMERA_SIZE: (u32, u32) = (128, 96);
/// Distance the task object must end from where it was placed to count as moved
/// (m): a failure that never moved it is a timeout, not a misplacement.
pub const MOVED_M: f64 = 0.02;

/// What a trial needs to know.
pub struct TrialPlan<'a> {
    /// Row label of the policy.
    pub label: &'a str,
    /// The expert or the policy that drives the episode.
    pub driver: &'a Driver,
    /// The task.
    pub scenario: &'a Scenario,
    /// Task index of the scenario for the policy.
    pub task_index: usize,
    /// Position of the scenario in the evaluation (the reward's z-score group).
    pub task_position: usize,
    /// Trial number within the task (0-based).
    pub trial: usize,
    /// The episode's seed (object randomisation, tactile noise).
    pub seed: u64,
    /// The closed loop's settings.
    pub loop_cfg: &'a LoopConfig,
    /// Keep the per-tick recording.
    pub keep_record: bool,
}

/// Runs one trial; with perturbations, in the scenario and loop its seed draws
/// (the values go into its result).
pub fn run_trial(plan: &TrialPlan<'_>) -> Result<TrialRun> {
    if plan.loop_cfg.perturb.is_empty() {
        return run_plain(plan);
    }
    let drawn = plan.loop_cfg.perturb.draw(plan.seed);
    let (scenario, extra_ms) =
        crate::perturb::Perturbation::apply(&drawn, plan.scenario, plan.seed)?;
    let mut loop_cfg = plan.loop_cfg.clone();
    loop_cfg.latency_ms += extra_ms;
    let mut run = run_plain(&TrialPlan {
        scenario: &scenario,
        loop_cfg: &loop_cfg,
        ..*plan
    })?;
    run.result.perturbation = drawn;
    Ok(run)
}

fn run_plain(plan: &TrialPlan<'_>) -> Result<TrialRun> {
    match plan.driver {
        Driver::Expert => run_expert_trial(plan),
        Driver::Policy(maker) => run_policy_trial(plan, maker),
    }
}

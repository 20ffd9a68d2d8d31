//! The trial loops: the scripted expert's episode, and a policy's closed loop (chunks
//! requested and executed one tick at a time through [`ClosedLoop`], the trial ended
//! at success, at an unrecoverable failure or at the time limit), each scored
//! and given the reward stage's input. Touches the twin through the episode.

use std::collections::VecDeque;
use std::time::Instant;

use haptic_policy::observation::BIMANUAL_DOF;
use haptic_reward::EpisodeInput;
use haptic_sim::Side;
use haptic_sim::camera::CameraRig;
use haptic_tasks::episode::{Episode, RecordOptions};
use haptic_tasks::expert::{Fault, run_expert_recorded};

use super::queue::Loop;
use super::result::{FailureKind, RoundTrip, TrialResult, TrialRun, TrialTiming, classify};
use super::step::{ClosedLoop, Tick};
use super::{CAMERA_SIZE, MOVED_M, TrialPlan};
use crate::error::{EvalError, Result};
use crate::spec::PolicyMaker;

pub(super) fn run_expert_trial(plan: &TrialPlan<'_>) -> Result<TrialRun> {
    let t0 = Instant::now();
    let (outcome, record) = run_expert_recorded(
        plan.scenario,
        plan.seed,
        Fault::None,
        Some(RecordOptions {
            body_poses: plan.keep_record,
            ..RecordOptions::default()
        }),
    )?;
    let physics_s = t0.elapsed().as_secs_f64();
    let reward_input = record.reward_input(0, plan.task_position as i64, &outcome);
    // where the object began and ended (the first and last recorded frames)
    let moved = match (record.frames.first(), record.frames.last()) {
        (Some(a), Some(b)) => {
            let (p, q) = (a.object_pose, b.object_pose);
            (f64::from(q[0] - p[0]).powi(2) + f64::from(q[1] - p[1]).powi(2)).sqrt() > MOVED_M
        }
        _ => false,
    };
    let (failure, reason) = classify(&outcome, moved, false);
    Ok(TrialRun {
        result: TrialResult {
            policy: plan.label.into(),
            task: plan.scenario.name.clone(),
            trial: plan.trial,
            seed: plan.seed,
            success: outcome.success,
            failure,
            reason,
            peak_force_n: outcome.peak_force_n,
            steps: outcome.steps,
            chunks: 0,
            clamped: 0,
            reward: None,
            qpos_hash: outcome.qpos_hash,
            round_trip_ms: None,
            perturbation: vec![],
        },
        reward_input,
        timing: TrialTiming {
            physics_s,
            inference_s: 0.0,
        },
        record: plan.keep_record.then_some(record),
        rtc_unsupported: false,
    })
}

pub(super) fn run_policy_trial(plan: &TrialPlan<'_>, maker: &PolicyMaker) -> Result<TrialRun> {
    let t0 = Instant::now();
    let mut policy = maker.make(plan.seed)?;
    policy.reset();
    let (chunk_len, dim) = policy.chunk_shape();
    if dim != BIMANUAL_DOF || chunk_len == 0 {
        return Err(EvalError::Invalid(format!(
            "policy `{}` has chunk shape {chunk_len}x{dim}; the bimanual SO-101 needs K >= 1 steps of {BIMANUAL_DOF} values",
            plan.label
        )));
    }
    let inputs = policy.inputs();
    let mut ep = match &plan.loop_cfg.sensor {
        Some(s) => Episode::with_sensor(plan.scenario, plan.seed, &s.config)?,
        None => Episode::new(plan.scenario, plan.seed)?,
    };
    if plan.keep_record {
        ep.record(RecordOptions {
            body_poses: true,
            ..RecordOptions::default()
        })?;
    }
    let rig = if inputs.images {
        Some(CameraRig::new(&ep.twin, CAMERA_SIZE.0, CAMERA_SIZE.1)?)
    } else {
        None
    };
    let last = haptic_tasks::units::to_lerobot(
        &ep.ranges,
        ep.twin.targets(Side::Left)?,
        ep.twin.targets(Side::Right)?,
    );
    let start = ep.task_object().pos;
    let setup_s = t0.elapsed().as_secs_f64();
    let rtc = plan.loop_cfg.rtc && policy.continues_prefix();
    let mut lp = Loop {
        cl: ClosedLoop::new(ep),
        policy,
        inputs,
        rig,
        plan,
        chunk_len,
        queue: VecDeque::new(),
        pending: None,
        kept: VecDeque::new(),
        rtc,
        last,
        chunks: 0,
        timing: TrialTiming {
            physics_s: setup_s,
            inference_s: 0.0,
        },
        round_trips: vec![],
    };
    let latency = plan.loop_cfg.latency_ticks(plan.scenario.control_hz);
    let mut invalid: Option<String> = None;
    let mut unstable: Option<String> = None;
    let mut policy_error: Option<String> = None;
    let mut tick = 0;
    let mut outcome = None;
    while !lp.cl.ep.timed_out() {
        if lp.wants_chunk()
            && let Some(msg) = lp.request(tick, latency, maker.remote)?
        {
            policy_error = Some(msg);
            break;
        }
        if lp.pending.as_ref().is_some_and(|p| p.arrive <= tick) {
            lp.merge(tick);
        }
        let t1 = Instant::now();
        let action = lp.queue.pop_front().unwrap_or(lp.last);
        let step = lp.cl.step(&action)?;
        if let Some(applied) = lp.cl.applied {
            lp.last = applied;
        }
        match step {
            Tick::Running => tick += 1,
            Tick::Ended(o) => {
                outcome = Some(o);
                lp.timing.physics_s += t1.elapsed().as_secs_f64();
                break;
            }
            Tick::Invalid(msg) => {
                invalid = Some(msg);
                break;
            }
            Tick::Unstable(msg) => {
                unstable = Some(msg);
                break;
            }
        }
        lp.timing.physics_s += t1.elapsed().as_secs_f64();
    }
    let t2 = Instant::now();
    let timed_out = lp.cl.ep.timed_out();
    let mut outcome = match outcome {
        Some(o) => o,
        None => lp.cl.judge()?,
    };
    if let Some(msg) = invalid.or(unstable.clone()).or(policy_error.clone()) {
        outcome.success = false;
        outcome.reason = msg;
    }
    let end = lp.cl.ep.object_pos(&plan.scenario.task.object)?;
    let moved = ((end[0] - start[0]).powi(2) + (end[1] - start[1]).powi(2)).sqrt() > MOVED_M;
    let (mut failure, reason) = classify(&outcome, moved, timed_out);
    if unstable.is_some() {
        failure = Some(FailureKind::Unstable);
    }
    if policy_error.is_some() {
        failure = Some(FailureKind::PolicyError);
    }
    let round_trip_ms = (maker.remote && !lp.round_trips.is_empty()).then(|| RoundTrip {
        requests: lp.round_trips.len(),
        mean_ms: lp.round_trips.iter().sum::<f64>() / lp.round_trips.len() as f64,
        max_ms: lp.round_trips.iter().copied().fold(0.0, f64::max),
        simulated_ms: plan.loop_cfg.latency_ms,
    });
    let mut tactile = std::mem::take(&mut lp.cl.tactile);
    let mut closing = std::mem::take(&mut lp.cl.closing);
    if tactile.is_empty() {
        // a trial that ended before its first tick still gives the reward a frame
        tactile.push(lp.cl.ep.tactile_maps().0);
        closing.push(false);
    }
    let reward_input = EpisodeInput {
        episode_index: 0,
        task_index: plan.task_position as i64,
        tactile,
        gripper_closed: closing,
        success: outcome.success,
        drop: outcome.drop,
        damage: outcome.damage,
        injected_fault: false,
    };
    let record = plan.keep_record.then(|| lp.cl.ep.take_record());
    lp.timing.physics_s += t2.elapsed().as_secs_f64();
    Ok(TrialRun {
        result: TrialResult {
            policy: plan.label.into(),
            task: plan.scenario.name.clone(),
            trial: plan.trial,
            seed: plan.seed,
            success: outcome.success,
            failure,
            reason,
            peak_force_n: outcome.peak_force_n,
            steps: outcome.steps,
            chunks: lp.chunks,
            clamped: lp.cl.clamped,
            reward: None,
            qpos_hash: outcome.qpos_hash,
            round_trip_ms,
            perturbation: vec![],
        },
        reward_input,
        rtc_unsupported: plan.loop_cfg.rtc && !lp.rtc,
        timing: lp.timing,
        record,
    })
}

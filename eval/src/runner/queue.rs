//! The chunk queue of a policy's trial: the observation sent to the policy and its
//! answer (with the queue as the prefix under real-time chunking), a chunk in flight
//! while the latency passes, and how an arrived chunk enters the queue (sync, with
//! temporal ensembling, async merge, real-time chunking's replacement). Touches the
//! twin only to read and render observations.

use std::collections::VecDeque;
use std::time::Instant;

use haptic_policy::observation::BIMANUAL_DOF;
use haptic_sim::camera::CameraRig;

use super::TrialPlan;
use super::config::Mode;
use super::result::TrialTiming;
use super::step::ClosedLoop;
use crate::error::{EvalError, Result};

/// A chunk in flight (async) or being waited for (sync).
pub(super) struct Pending {
    /// Tick at which it arrives.
    pub(super) arrive: usize,
    /// Tick of the observation it answers.
    pub(super) obs_tick: usize,
    pub(super) actions: Vec<[f32; BIMANUAL_DOF]>,
}

/// Per-trial state of the closed loop.
pub(super) struct Loop<'a> {
    /// The episode, stepped one tick at a time.
    pub(super) cl: ClosedLoop,
    pub(super) policy: Box<dyn haptic_policy::Policy>,
    pub(super) inputs: haptic_policy::InputSpec,
    pub(super) rig: Option<CameraRig>,
    pub(super) plan: &'a TrialPlan<'a>,
    pub(super) chunk_len: usize,
    pub(super) queue: VecDeque<[f32; BIMANUAL_DOF]>,
    pub(super) pending: Option<Pending>,
    /// Temporal ensembling: the chunks that still cover coming ticks, oldest first,
    /// each with the tick its first step was executed at.
    pub(super) kept: VecDeque<(usize, Vec<[f32; BIMANUAL_DOF]>)>,
    /// Real-time chunking: asked for and the policy can continue a prefix.
    pub(super) rtc: bool,
    /// Targets held when the queue is empty (LeRobot units).
    pub(super) last: [f32; BIMANUAL_DOF],
    pub(super) chunks: usize,
    pub(super) timing: TrialTiming,
    /// Wall-clock time of each `Policy::act` (ms).
    pub(super) round_trips: Vec<f64>,
}

impl Loop<'_> {
    /// Asks the policy for a chunk from the current observation. `Ok(Some(reason))`:
    /// a remote policy failed to answer, which ends the trial.
    pub(super) fn request(
        &mut self,
        tick: usize,
        latency: usize,
        remote: bool,
    ) -> Result<Option<String>> {
        let t0 = Instant::now();
        let obs = self
            .cl
            .ep
            .observation(self.inputs, self.plan.task_index, self.rig.as_mut())?;
        let t_act = Instant::now();
        // a non-finite queued action ends the trial when it is executed (`invalid
        // action`); it is not handed to the policy as something to continue
        let queued = (self.rtc && !self.queue.is_empty())
            .then(|| self.queue.iter().flatten().copied().collect::<Vec<f32>>())
            .filter(|a| a.iter().all(|v| v.is_finite()));
        let answer = match queued {
            Some(actions) => {
                let prefix = haptic_policy::ChunkPrefix {
                    actions,
                    action_dim: BIMANUAL_DOF,
                    delay: latency,
                    max_guidance: self.plan.loop_cfg.rtc_guidance,
                };
                self.policy.act_continuing(&obs, &prefix)
            }
            None => self.policy.act(&obs),
        };
        self.round_trips.push(t_act.elapsed().as_secs_f64() * 1e3);
        let chunk = match answer {
            Ok(c) => c,
            Err(e @ haptic_policy::PolicyError::Remote { .. }) if remote => {
                return Ok(Some(format!("policy_error: {e}")));
            }
            Err(e) => {
                return Err(EvalError::Invalid(format!(
                    "policy `{}` on {} seed {}: {e}",
                    self.plan.label, self.plan.scenario.name, self.plan.seed
                )));
            }
        };
        self.timing.inference_s += t0.elapsed().as_secs_f64();
        if chunk.action_dim != BIMANUAL_DOF || chunk.actions.len() != chunk.chunk_len * BIMANUAL_DOF
        {
            return Err(EvalError::Invalid(format!(
                "policy `{}` returned a {}x{} chunk with {} values (expected K x {BIMANUAL_DOF})",
                self.plan.label,
                chunk.chunk_len,
                chunk.action_dim,
                chunk.actions.len()
            )));
        }
        let actions = chunk
            .steps()
            .map(|s| std::array::from_fn(|j| s[j]))
            .collect();
        self.chunks += 1;
        self.pending = Some(Pending {
            arrive: tick + latency,
            obs_tick: tick,
            actions,
        });
        Ok(None)
    }

    /// Moves an arrived chunk into the queue (see the module documentation).
    pub(super) fn merge(&mut self, tick: usize) {
        let Some(p) = self.pending.take() else {
            return;
        };
        let cfg = self.plan.loop_cfg;
        match cfg.mode {
            Mode::Sync => {
                // no more steps than the chunk holds: past its end no kept chunk covers
                // a tick, and the ensemble's mean would be 0 / 0
                let n = cfg.action_steps.unwrap_or(usize::MAX).min(p.actions.len());
                match cfg.ensemble {
                    None => self.queue = p.actions.into_iter().take(n).collect(),
                    Some(m) => {
                        self.kept.push_back((tick, p.actions));
                        self.kept.retain(|(t0, a)| t0 + a.len() > tick);
                        self.queue = (tick..tick + n)
                            .map(|due| ensembled(&self.kept, due, m))
                            .collect();
                    }
                }
            }
            Mode::Async if self.rtc => {
                let skip = tick.saturating_sub(p.obs_tick);
                self.queue = p.actions.into_iter().skip(skip).collect();
            }
            Mode::Async => {
                let w = cfg.old_weight;
                for (i, a) in p.actions.into_iter().enumerate() {
                    let due = p.obs_tick + i;
                    if due < tick {
                        continue;
                    }
                    let k = due - tick;
                    if let Some(old) = self.queue.get_mut(k) {
                        *old = std::array::from_fn(|j| w * old[j] + (1.0 - w) * a[j]);
                    } else {
                        self.queue.push_back(a);
                    }
                }
            }
        }
    }

    /// Whether to send an observation now.
    pub(super) fn wants_chunk(&self) -> bool {
        if self.pending.is_some() {
            return false;
        }
        match self.plan.loop_cfg.mode {
            Mode::Sync => self.queue.is_empty(),
            Mode::Async => {
                self.queue.len() as f64 <= self.plan.loop_cfg.threshold * self.chunk_len as f64
            }
        }
    }
}

/// Temporal ensembling's action for tick `due`: the mean of the kept chunks' steps
/// for it, weight `exp(−m·i)` for the `i`-th oldest chunk that covers it. The newest
/// chunk starts at or before `due`, so at least one does.
fn ensembled(
    kept: &VecDeque<(usize, Vec<[f32; BIMANUAL_DOF]>)>,
    due: usize,
    m: f32,
) -> [f32; BIMANUAL_DOF] {
    let mut sum = [0f32; BIMANUAL_DOF];
    let mut total = 0f32;
    let covering = kept
        .iter()
        .filter_map(|(t0, a)| due.checked_sub(*t0).and_then(|i| a.get(i)));
    for (i, a) in covering.enumerate() {
        let w = (-m * i as f32).exp();
        total += w;
        for (s, v) in sum.iter_mut().zip(a) {
            *s += w * v;
        }
    }
    sum.map(|s| s / total)
}

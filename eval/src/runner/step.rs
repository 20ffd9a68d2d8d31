//! One control tick of a policy's closed loop, the part every driver of the twin
//! shares: the action checked and clamped into servo targets (LeRobot units or servo
//! radians), the tick run, the grasp watched, and whether the trial ends here
//! (damage, drop or slip at once; success once the task has been judged done with
//! both pads free for [`SETTLE_TICKS`] ticks). `eval`'s trials and the Python
//! environment (`haptic-twin-py`) both step through [`ClosedLoop`], so the same
//! seed and actions give the same episode, bit for bit. Touches the twin through the
//! episode.

use haptic_dataset::record::Outcome;
use haptic_policy::observation::{ARM_DOF, BIMANUAL_DOF, JOINT_NAMES, TactileMaps};
use haptic_reward::{GRIPPER_LEAD, gripper_closing};
use haptic_sim::damage::Integrity;
use haptic_tasks::episode::Episode;
use haptic_tasks::grasp::{CONTACT_N, GraspWatch};
use haptic_tasks::units::{ArmRanges, servo_to_lerobot, to_lerobot};

use super::{RANGE_TOLERANCE, SETTLE_TICKS};
use crate::error::Result;

/// What one [`ClosedLoop::step`] came to.
#[derive(Debug, Clone)]
pub enum Tick {
    /// The tick ran and the trial goes on.
    Running,
    /// The tick ran and ended the trial: damage, drop or slip (`success` false), or
    /// the task done and settled (`success` true).
    Ended(Outcome),
    /// The action was refused (`invalid action: …`); the twin did not move.
    Invalid(String),
    /// The physics diverged during the tick (`unstable: …`).
    Unstable(String),
}

/// A policy's closed loop over one episode, one control tick at a time.
pub struct ClosedLoop {
    /// The episode being run.
    pub ep: Episode,
    /// Slips and drops of the held object, grasps inferred from the pads.
    pub watch: GraspWatch,
    /// Action values clamped into their servo range so far.
    pub clamped: usize,
    /// Ticks run.
    pub ticks: usize,
    /// The tactile maps each tick started from (the reward stage's 30 Hz input).
    pub tactile: Vec<TactileMaps>,
    /// Whether the gripper was closing at each tick (the reward stage's input).
    pub closing: Vec<bool>,
    /// The targets of the last tick that ran (LeRobot units).
    pub applied: Option<[f32; BIMANUAL_DOF]>,
    /// Consecutive ticks judged done with both pads free.
    settled: usize,
}

impl ClosedLoop {
    /// The loop over `ep`, which has not ticked yet.
    pub fn new(ep: Episode) -> Self {
        ClosedLoop {
            ep,
            watch: GraspWatch::default(),
            clamped: 0,
            ticks: 0,
            tactile: vec![],
            closing: vec![],
            applied: None,
            settled: 0,
        }
    }

    /// One tick commanded in LeRobot units (degrees, gripper 0..100; left 6 then
    /// right 6), checked and clamped as [`action_targets`] does.
    pub fn step(&mut self, action: &[f32; BIMANUAL_DOF]) -> Result<Tick> {
        match action_targets(&self.ep.ranges, action, &mut self.clamped) {
            Ok((left, right)) => self.run(left, right),
            Err(msg) => Ok(Tick::Invalid(msg)),
        }
    }

    /// One tick commanded in servo radians (left 6 then right 6), checked and
    /// clamped as [`servo_targets`] does: for replaying servo targets exactly.
    pub fn step_servo(&mut self, targets: &[f64; BIMANUAL_DOF]) -> Result<Tick> {
        match servo_targets(&self.ep.ranges, targets, &mut self.clamped) {
            Ok((left, right)) => self.run(left, right),
            Err(msg) => Ok(Tick::Invalid(msg)),
        }
    }

    fn run(&mut self, left: [f64; ARM_DOF], right: [f64; ARM_DOF]) -> Result<Tick> {
        let applied = to_lerobot(&self.ep.ranges, left, right);
        self.applied = Some(applied);
        let state = self.ep.joint_state()?;
        self.tactile.push(self.ep.tactile_maps().0);
        let g = BIMANUAL_DOF - 1;
        self.closing
            .push(gripper_closing(state[g], applied[g], GRIPPER_LEAD));
        if let Err(e) = self.ep.tick(Some(left), right) {
            return Ok(Tick::Unstable(format!("unstable: {e}")));
        }
        self.ticks += 1;
        self.watch.follow(&mut self.ep, applied[g])?;
        if task_damaged(&self.ep) || self.watch.slip || self.watch.drop {
            return Ok(Tick::Ended(self.judge()?));
        }
        let [fa, fb] = self.ep.pad_forces();
        if fa.max(fb) < CONTACT_N && !self.ep.timed_out() {
            let o = self.judge()?;
            self.settled = if o.success { self.settled + 1 } else { 0 };
            if self.settled >= SETTLE_TICKS {
                return Ok(Tick::Ended(o));
            }
        } else {
            self.settled = 0;
        }
        Ok(Tick::Running)
    }

    /// The episode judged now, with the slips and drops seen so far.
    pub fn judge(&self) -> Result<Outcome> {
        Ok(self.ep.judge(self.watch.drop, self.watch.slip)?)
    }
}

/// The task object broke or kept a deformation over its tolerance.
pub fn task_damaged(ep: &Episode) -> bool {
    let name = &ep.scenario.task.object;
    ep.damage
        .iter()
        .any(|(n, d)| n == name && d.state().integrity != Integrity::Intact)
}

/// Checks and clamps one action (LeRobot units) into servo targets; counts clamps.
/// A non-finite value or one far out of range is an `invalid action: …` message.
pub fn action_targets(
    ranges: &ArmRanges,
    action: &[f32; BIMANUAL_DOF],
    clamped: &mut usize,
) -> std::result::Result<([f64; 6], [f64; 6]), String> {
    let (l, r) = haptic_tasks::units::from_lerobot(ranges, action).map_err(|e| e.to_string())?;
    clamp_targets(ranges, [l, r], clamped, |k| action[k].to_string())
}

/// [`action_targets`] for servo radians: the same ranges, tolerance and messages
/// (the value shown in LeRobot units).
pub fn servo_targets(
    ranges: &ArmRanges,
    targets: &[f64; BIMANUAL_DOF],
    clamped: &mut usize,
) -> std::result::Result<([f64; 6], [f64; 6]), String> {
    for (k, v) in targets.iter().enumerate() {
        if !v.is_finite() {
            return Err(format!("invalid action: {} is {v}", JOINT_NAMES[k]));
        }
    }
    let split = |arm: usize| std::array::from_fn(|j| targets[arm * ARM_DOF + j]);
    clamp_targets(ranges, [split(0), split(1)], clamped, |k| {
        let (arm, j) = (k / ARM_DOF, k % ARM_DOF);
        servo_to_lerobot(j, ranges[arm][j], targets[k]).to_string()
    })
}

fn clamp_targets(
    ranges: &ArmRanges,
    mut out: [[f64; ARM_DOF]; 2],
    clamped: &mut usize,
    shown: impl Fn(usize) -> String,
) -> std::result::Result<([f64; 6], [f64; 6]), String> {
    for arm in 0..2 {
        for j in 0..ARM_DOF {
            let [lo, hi] = ranges[arm][j];
            let v = out[arm][j];
            let slack = RANGE_TOLERANCE * (hi - lo);
            if v < lo - slack || v > hi + slack {
                let k = arm * ARM_DOF + j;
                let unit = |x: f64| servo_to_lerobot(j, [lo, hi], x);
                return Err(format!(
                    "invalid action: {} = {} is outside its range [{:.1}, {:.1}] by more than {}% of its span",
                    JOINT_NAMES[k],
                    shown(k),
                    unit(lo),
                    unit(hi),
                    RANGE_TOLERANCE * 100.0
                ));
            }
            if v < lo || v > hi {
                *clamped += 1;
                out[arm][j] = v.clamp(lo, hi);
            }
        }
    }
    Ok((out[0], out[1]))
}

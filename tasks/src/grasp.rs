//! Slip and drop detection: one watcher for the scripted expert and for policies.
//!
//! While the right gripper holds the task object, the object's position relative to
//! the right tool site should not change. The watcher remembers that offset when the
//! grasp closes and flags a **slip** when the object has moved more than
//! [`SLIP_M`] (1 cm) from it, a **drop** past [`DROP_M`] (4 cm). Both flags stay set
//! for the rest of the episode.
//!
//! The expert knows when it grasps and releases ([`GraspWatch::hold`],
//! [`GraspWatch::release`]). A policy says nothing, so [`GraspWatch::follow`] infers
//! it from the pads and the gripper command:
//! - a grasp starts when both pads carry at least [`CONTACT_N`] for [`CONTACT_TICKS`]
//!   control ticks in a row;
//! - slips and drops count only once the held object has been lifted [`LIFT_M`]
//!   above its initial height (fumbling an object on the table is not a drop);
//! - the grasp ends when the gripper is commanded [`RELEASE_OPEN`] gripper units
//!   (LeRobot's 0..100) wider than when it closed, or when both pads have let go
//!   and the object is at rest (set down).

use crate::episode::Episode;
use crate::error::Result;
use haptic_sim::Side;

/// Object shift in the grasp that counts as a slip (m).
pub const SLIP_M: f64 = 0.01;
/// Object shift from the grasp that counts as a drop (m).
pub const DROP_M: f64 = 0.04;
/// Normal force on a pad that counts as touching (N).
pub const CONTACT_N: f64 = 0.2;
/// Control ticks with both pads touching before a policy's grasp counts.
pub const CONTACT_TICKS: usize = 3;
/// Height above its initial position a policy must lift the object before slips and
/// drops count (m).
pub const LIFT_M: f64 = 0.01;
/// Opening of the gripper command since the grasp that counts as a release (LeRobot
/// gripper units, 0..100).
pub const RELEASE_OPEN: f32 = 5.0;
/// Object speed under which a let-go object counts as set down (m/s).
const REST_SPEED: f64 = 0.05;

/// Watches the task object in the right gripper (see the module documentation).
#[derive(Debug, Clone, Default)]
pub struct GraspWatch {
    /// Object position minus tool position when the grasp closed (m, world frame).
    offset: Option<[f64; 3]>,
    /// The object has been lifted during this grasp (slips and drops count).
    lifted: bool,
    /// Gripper command when a policy's grasp closed (0..100).
    grip_at_hold: f32,
    /// Consecutive ticks with both pads touching (policy grasps).
    contact_ticks: usize,
    /// Initial height of the object (m), read on the first [`GraspWatch::follow`].
    start_z: Option<f64>,
    /// The object slid in the grasp by more than [`SLIP_M`].
    pub slip: bool,
    /// The object left the grasp by more than [`DROP_M`] before release.
    pub drop: bool,
}

impl GraspWatch {
    /// The grasp closes now: remember the object's offset from the tool. Slips and
    /// drops count from here on (the expert's grasp, which it lifts at once).
    pub fn hold(&mut self, ep: &Episode) -> Result<()> {
        self.offset = Some(offset(ep)?);
        self.lifted = true;
        Ok(())
    }

    /// The gripper lets go on purpose: stop watching.
    pub fn release(&mut self) {
        self.offset = None;
        self.lifted = false;
        self.contact_ticks = 0;
    }

    /// Whether a grasp is being watched.
    pub fn holding(&self) -> bool {
        self.offset.is_some()
    }

    /// After a control tick: has the held object slid or left the grasp? Notes a
    /// `slip` or `drop` event in the episode's recording the first time.
    pub fn check(&mut self, ep: &mut Episode) -> Result<()> {
        let Some(off) = self.offset else {
            return Ok(());
        };
        if !self.lifted {
            return Ok(());
        }
        let now = offset(ep)?;
        let d = ((now[0] - off[0]).powi(2) + (now[1] - off[1]).powi(2) + (now[2] - off[2]).powi(2))
            .sqrt();
        if d > SLIP_M && !self.slip {
            self.slip = true;
            ep.note_loss();
            ep.note_event(
                "slip",
                format!("object moved {:.1} mm in the grasp", d * 1e3),
            );
        }
        if d > DROP_M && !self.drop {
            self.drop = true;
            ep.note_loss();
            ep.note_event("drop", format!("object {:.1} mm from the grasp", d * 1e3));
        }
        Ok(())
    }

    /// After a control tick of a policy whose right gripper is commanded to `grip`
    /// (LeRobot units, 0..100): infers grasp and release, then [`GraspWatch::check`]s.
    pub fn follow(&mut self, ep: &mut Episode, grip: f32) -> Result<()> {
        let name = ep.scenario.task.object.clone();
        let pos = ep.object_pos(&name)?;
        let start_z = *self.start_z.get_or_insert(pos[2]);
        let [fa, fb] = ep.pad_forces();
        let touching = fa.min(fb) >= CONTACT_N;
        if !self.holding() {
            self.contact_ticks = if touching { self.contact_ticks + 1 } else { 0 };
            if self.contact_ticks >= CONTACT_TICKS {
                self.offset = Some(offset(ep)?);
                self.lifted = false;
                self.grip_at_hold = grip;
            }
            return Ok(());
        }
        if pos[2] > start_z + LIFT_M {
            self.lifted = true;
        }
        self.check(ep)?;
        let opened = grip > self.grip_at_hold + RELEASE_OPEN;
        let set_down = fa.max(fb) < CONTACT_N && ep.object_speed(&name)? < REST_SPEED;
        if opened || set_down {
            self.release();
        }
        Ok(())
    }
}

/// Task object position minus the right tool site's (m).
fn offset(ep: &Episode) -> Result<[f64; 3]> {
    let tool = ep.twin.tool_pose(Side::Right)?.0;
    let obj = ep.object_pos(&ep.scenario.task.object)?;
    Ok([obj[0] - tool[0], obj[1] - tool[1], obj[2] - tool[2]])
}

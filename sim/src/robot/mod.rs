//! The SO-101 arms: URDF in, MJCF bodies, joints, actuators and equalities out.
//!
//! A URDF describes one arm in its own base frame. [`ArmSpec`] says where the arm
//! stands, which servos drive it and how the gripper servo reaches the fingers; the
//! scene prefixes every name with the arm's side (`left_`, `right_`).
//!
//! URDF → MJCF rules (documented in the URDF files too):
//! - each link with mass becomes a body; revolute → hinge, prismatic → slide;
//! - a massless link without geometry on a fixed joint becomes a site, or a camera
//!   when its name ends in `_camera` (`wrist_camera` on the left arm → `wrist_left`);
//! - collision shapes become geoms (visual shapes are left to other URDF tools:
//!   collision primitives are what MuJoCo's viewer draws); a collision named `pad`
//!   is a fingertip pad and gets the pad contact class;
//! - `<mimic>` becomes a joint equality;
//! - every other moving joint gets a position actuator named like it.

use std::path::{Path, PathBuf};

use crate::servo::Sts3215;

mod mjcf;
mod urdf;

pub use mjcf::{ArmMjcf, WRIST_CAMERA_FOVY_DEG, arm_to_mjcf};
pub use urdf::load_urdf;

/// How the gripper servo drives the fingers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GripperDrive {
    /// The servo turns the jaw's hinge directly (the standard SO-101 gripper).
    Direct,
    /// The servo turns a pinion of this pitch radius (m) that drives the fingers'
    /// racks (the parallel gripper). Actuator units stay servo radians.
    RackPinion {
        /// Pinion pitch radius (m).
        pitch_radius: f64,
    },
}

/// One arm of the bimanual setup.
#[derive(Debug, Clone)]
pub struct ArmSpec {
    /// `left` or `right`: prefixes every name (`left_shoulder_pan`).
    pub side: String,
    /// The arm's URDF.
    pub urdf: PathBuf,
    /// The servo model of all six joints (its supply voltage sets torque and speed).
    pub servo: Sts3215,
    /// How the gripper servo drives the fingers.
    pub gripper: GripperDrive,
    /// Base frame position in the world (m); the table top is z = 0.
    pub base_pos: [f64; 3],
    /// Base frame rotation about world z (rad).
    pub base_yaw: f64,
    /// Share of the servo's stall torque the gripper may use, in (0, 1]. LeRobot's
    /// SO-101 set-up writes 50 % to the gripper servo's torque limit
    /// (`shared/facts/so101.md`), so the parallel gripper squeezes with at most
    /// 0.5 x 58.8 = 29.4 N a finger.
    pub gripper_torque_limit: f64,
    /// Multipliers of the servos' position gain kp and damping kv (1, 1: the
    /// STS3215's own, see [`crate::servo`]): servos tuned differently, for robustness
    /// sweeps.
    pub servo_gain_scale: [f64; 2],
}

/// LeRobot's torque limit on SO-101 gripper servos (share of stall torque).
pub const LEROBOT_GRIPPER_TORQUE_LIMIT: f64 = 0.5;

/// Distance between the two arms' base frames (m). No spacing is published for a
/// bimanual SO-101 pair: 0.36 m leaves a shared workspace in front of both arms
/// (each reaches 0.437 m from its pan axis) while their shoulders stay 0.25 m apart.
pub const ARM_SPACING: f64 = 0.36;

/// Pitch radius of the parallel gripper's pinion (m), see `so101_parallel.urdf`.
pub const PINION_RADIUS: f64 = 0.025;

/// The base-frame origin sits this far above the base's underside (m).
pub const BASE_HEIGHT_OFFSET: f64 = 0.0024;

impl ArmSpec {
    /// The paper's left arm: standard gripper, 7.4 V servos.
    pub fn paper_left(assets: &Path) -> Self {
        ArmSpec {
            side: "left".into(),
            urdf: assets.join("so101/so101_standard.urdf"),
            servo: Sts3215::V7_4,
            gripper: GripperDrive::Direct,
            base_pos: [0.0, ARM_SPACING / 2.0, BASE_HEIGHT_OFFSET],
            base_yaw: 0.0,
            gripper_torque_limit: LEROBOT_GRIPPER_TORQUE_LIMIT,
            servo_gain_scale: [1.0, 1.0],
        }
    }

    /// The paper's right arm: parallel tactile gripper, 12 V servos.
    pub fn paper_right(assets: &Path) -> Self {
        ArmSpec {
            side: "right".into(),
            urdf: assets.join("so101/so101_parallel.urdf"),
            servo: Sts3215::V12,
            gripper: GripperDrive::RackPinion {
                pitch_radius: PINION_RADIUS,
            },
            base_pos: [0.0, -ARM_SPACING / 2.0, BASE_HEIGHT_OFFSET],
            base_yaw: 0.0,
            gripper_torque_limit: LEROBOT_GRIPPER_TORQUE_LIMIT,
            servo_gain_scale: [1.0, 1.0],
        }
    }

    /// The name prefix of this arm's MJCF elements: the side and `_` (`left_`).
    pub fn prefix(&self) -> String {
        format!("{}_", self.side)
    }
}

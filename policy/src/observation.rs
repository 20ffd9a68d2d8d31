//! What a policy sees and what it returns, in LeRobot's bimanual SO-101 conventions.
//!
//! Joint values (state and actions) are 12 numbers: the left arm's 6 then the right
//! arm's 6, each arm `shoulder_pan, shoulder_lift, elbow_flex, wrist_flex, wrist_roll`
//! in degrees and `gripper` in LeRobot's 0..100 range (0 closed, 100 open). An action
//! is the joint position target for the next control step, in the same units as the
//! state. Tactile maps are the right gripper's two 10×10 fingertip pads in newtons.
//! Everything is plain Rust (`f32`, `Vec`, arrays): no tensor types cross this line.

/// Joints per SO-101 arm (5 revolute joints and the gripper).
pub const ARM_DOF: usize = 6;

/// Whether joint value `j` (of the 12, arm by arm) is a gripper's: the last of each
/// arm's [`ARM_DOF`].
pub const fn is_gripper(j: usize) -> bool {
    j % ARM_DOF == ARM_DOF - 1
}
/// Arms in the bimanual set-up (left then right).
pub const ARMS: usize = 2;
/// Joint values of the bimanual set-up: state and action dimension.
pub const BIMANUAL_DOF: usize = ARMS * ARM_DOF;
/// The paper's action horizon `K` (steps per chunk).
pub const CHUNK_LEN: usize = 50;
/// Fingertip pads with taxels (both on the right gripper).
pub const TACTILE_PADS: usize = 2;
/// Taxel rows per pad.
pub const TAXEL_ROWS: usize = 10;
/// Taxel columns per pad.
pub const TAXEL_COLS: usize = 10;
/// Values of the environment state (LeRobot's `observation.environment_state`), what
/// a camera would show of the task: the task object's pose (position m, quaternion
/// `w, x, y, z`: 7), the lid hinge frame of the task's carton (7, zeros when the task
/// has no lid) and the lid's opening angle (rad, 0 closed).
pub const ENV_STATE_DIM: usize = 15;
/// Names of the [`ENV_STATE_DIM`] values, in order (info.json's `names`).
pub const ENV_STATE_NAMES: [&str; ENV_STATE_DIM] = [
    "object.x",
    "object.y",
    "object.z",
    "object.qw",
    "object.qx",
    "object.qy",
    "object.qz",
    "lid.x",
    "lid.y",
    "lid.z",
    "lid.qw",
    "lid.qx",
    "lid.qy",
    "lid.qz",
    "lid.angle_rad",
];
/// The arm that carries the tactile pads: 1 = right.
pub const TACTILE_ARM: usize = 1;

/// Joint names in state/action order, as the twin names them (LeRobot's
/// `shoulder_pan.pos` … `gripper.pos`, prefixed with the arm).
pub const JOINT_NAMES: [&str; BIMANUAL_DOF] = [
    "left_shoulder_pan",
    "left_shoulder_lift",
    "left_elbow_flex",
    "left_wrist_flex",
    "left_wrist_roll",
    "left_gripper",
    "right_shoulder_pan",
    "right_shoulder_lift",
    "right_elbow_flex",
    "right_wrist_flex",
    "right_wrist_roll",
    "right_gripper",
];

/// The two pads' readings, `[pad][row][column]`, newtons per taxel (the sensor reads
/// 1..9 N, 0 below its floor). Pad 0 is `right_finger_a`, pad 1 `right_finger_b`;
/// row 0 is the proximal edge, as `haptic-sim`'s tactile module lays them out.
pub type TactileMaps = [[[f32; TAXEL_COLS]; TAXEL_ROWS]; TACTILE_PADS];

/// One RGB camera frame, row-major `height × width × 3`, 8 bits per channel.
///
/// Any resolution is accepted: image policies box-filter it down to the model's
/// input size.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraFrame {
    /// Camera name (`top`, `wrist_left`, `wrist_right`).
    pub camera: String,
    /// Width (px).
    pub width: usize,
    /// Height (px).
    pub height: usize,
    /// `height * width * 3` bytes, RGB, row 0 at the top.
    pub rgb: Vec<u8>,
}

/// What a policy is given at one control step.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Joint state, `state_dim` values (12 for the bimanual SO-101: left 6 then right
    /// 6; degrees, gripper 0..100).
    pub joint_state: Vec<f32>,
    /// The environment state, the `state` observation mode's stand-in for vision:
    /// the model's `object_dim` values (by default the [`ENV_STATE_DIM`] values of
    /// [`ENV_STATE_NAMES`], world frame).
    pub object_pose: Option<Vec<f32>>,
    /// Camera frames, for the `images` observation mode (matched by camera name).
    pub images: Option<Vec<CameraFrame>>,
    /// Tactile maps (N), for tactile policies (the SA-RWFM teacher).
    pub tactile: Option<TactileMaps>,
    /// Task index: position in the model's task list (`ModelConfig::tasks`).
    pub task_index: usize,
    /// The language instruction, verbatim (carried for policies that read language;
    /// the flow policy conditions on `task_index`).
    pub instruction: String,
}

impl Observation {
    /// An observation with only joint state and task, for state-free tests and
    /// dummy policies.
    pub fn from_joint_state(joint_state: Vec<f32>, task_index: usize) -> Self {
        Self {
            joint_state,
            object_pose: None,
            images: None,
            tactile: None,
            task_index,
            instruction: String::new(),
        }
    }
}

/// An action chunk: `chunk_len` consecutive joint targets of `action_dim` values.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionChunk {
    /// Steps in the chunk (`K`, 50 by default).
    pub chunk_len: usize,
    /// Values per step (12 for the bimanual SO-101).
    pub action_dim: usize,
    /// Row-major `chunk_len × action_dim` (degrees, gripper 0..100).
    pub actions: Vec<f32>,
}

impl ActionChunk {
    /// The joint targets of step `k`, or `None` past the chunk's end.
    pub fn step(&self, k: usize) -> Option<&[f32]> {
        if k >= self.chunk_len {
            return None;
        }
        self.actions
            .get(k * self.action_dim..(k + 1) * self.action_dim)
    }

    /// Iterator over the steps, in order.
    pub fn steps(&self) -> impl Iterator<Item = &[f32]> {
        self.actions.chunks(self.action_dim.max(1))
    }
}

/// Which optional inputs a policy reads. An observation without a needed input is
/// an error ([`crate::PolicyError::BadInput`]); inputs a policy does not need are
/// ignored, so the same observation can drive any policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct InputSpec {
    /// Needs [`Observation::tactile`].
    pub tactile: bool,
    /// Needs [`Observation::images`].
    pub images: bool,
    /// Needs [`Observation::object_pose`].
    pub object_pose: bool,
}

/// The degree-of-freedom mask of a task (the paper's `m_{i,j}`, one per action
/// value): 1 for the joints of the arms the task uses, 0 for the others. Single-arm
/// tasks (jar, waffles) use the right, tactile arm; the bimanual egg task uses both.
pub fn arm_dof_mask(left: bool, right: bool) -> [f32; BIMANUAL_DOF] {
    let mut m = [0.0; BIMANUAL_DOF];
    for (j, v) in m.iter_mut().enumerate() {
        let used = if j < ARM_DOF { left } else { right };
        *v = if used { 1.0 } else { 0.0 };
    }
    m
}

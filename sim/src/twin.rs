//! The running twin: a compiled MuJoCo model, its data, and named handles into both.

use std::sync::Arc;

use mujoco_rs::prelude::*;

use crate::error::{Result, SimError};
use crate::scene::SceneSpec;

/// LeRobot's motor order and names for one SO-101 arm.
pub const JOINT_NAMES: [&str; 6] = [
    "shoulder_pan",
    "shoulder_lift",
    "elbow_flex",
    "wrist_flex",
    "wrist_roll",
    "gripper",
];

/// Which arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Left,
    Right,
}

impl Side {
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    pub fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }
}

/// Indices of one arm's joints and actuators in the compiled model.
#[derive(Debug, Clone)]
struct ArmHandle {
    side: Side,
    /// `qpos` address of each joint (LeRobot order).
    qpos_adr: [usize; 6],
    /// `qvel` address of each joint.
    dof_adr: [usize; 6],
    /// Actuator id of each joint.
    actuator: [usize; 6],
    /// Actuator `ctrlrange` (servo radians).
    ctrl_range: [[f64; 2]; 6],
    /// Actuator gear: servo radians per joint unit.
    gear: [f64; 6],
    /// `gripperframe` site id.
    tool_site: usize,
    /// Base body id.
    base_body: usize,
}

/// A compiled scene with its state. Stepping, commands and kinematics go through here.
pub struct Twin {
    data: MjData<Arc<MjModel>>,
    arms: Vec<ArmHandle>,
    mjcf: String,
}

impl std::fmt::Debug for Twin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Twin")
            .field("time", &self.data.time())
            .field(
                "arms",
                &self.arms.iter().map(|a| a.side).collect::<Vec<_>>(),
            )
            .finish()
    }
}

/// Looks a name up in the model; the error lists what exists.
pub fn object_id(model: &MjModel, kind: MjtObjBase, name: &str) -> Result<usize> {
    model.name_to_id(kind, name).ok_or_else(|| {
        let count = match kind {
            MjtObjBase::mjOBJ_BODY => model.ffi().nbody,
            MjtObjBase::mjOBJ_JOINT => model.ffi().njnt,
            MjtObjBase::mjOBJ_GEOM => model.ffi().ngeom,
            MjtObjBase::mjOBJ_SITE => model.ffi().nsite,
            MjtObjBase::mjOBJ_CAMERA => model.ffi().ncam,
            MjtObjBase::mjOBJ_ACTUATOR => model.ffi().nu,
            _ => 0,
        } as usize;
        let mut known: Vec<&str> = (0..count)
            .filter_map(|i| model.id_to_name(kind, i))
            .filter(|n| !n.is_empty())
            .collect();
        known.sort_unstable();
        SimError::UnknownName {
            kind: kind_name(kind),
            name: name.to_string(),
            known: known.join(", "),
        }
    })
}

fn kind_name(kind: MjtObjBase) -> &'static str {
    match kind {
        MjtObjBase::mjOBJ_BODY => "body",
        MjtObjBase::mjOBJ_JOINT => "joint",
        MjtObjBase::mjOBJ_GEOM => "geom",
        MjtObjBase::mjOBJ_SITE => "site",
        MjtObjBase::mjOBJ_CAMERA => "camera",
        MjtObjBase::mjOBJ_ACTUATOR => "actuator",
        MjtObjBase::mjOBJ_SENSOR => "sensor",
        _ => "object",
    }
}

impl Twin {
    /// Assembles and compiles a scene.
    pub fn new(spec: &SceneSpec) -> Result<Self> {
        Self::from_mjcf(&spec.to_mjcf()?)
    }

    /// Compiles an MJCF document (arms are found by their joint names).
    pub fn from_mjcf(mjcf: &str) -> Result<Self> {
        let model = MjModel::from_xml_string(mjcf).map_err(|e| SimError::Compile(e.to_string()))?;
        let model = Arc::new(model);
        let mut arms = vec![];
        for side in Side::BOTH {
            let probe = format!("{}_{}", side.name(), JOINT_NAMES[0]);
            if model.name_to_id(MjtObjBase::mjOBJ_JOINT, &probe).is_none() {
                continue;
            }
            arms.push(arm_handle(&model, side)?);
        }
        let data = MjData::new(model);
        let mut twin = Twin {
            data,
            arms,
            mjcf: mjcf.to_string(),
        };
        twin.data.forward();
        Ok(twin)
    }

    /// The MJCF this twin was compiled from.
    pub fn mjcf(&self) -> &str {
        &self.mjcf
    }

    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.data
    }

    pub fn data_mut(&mut self) -> &mut MjData<Arc<MjModel>> {
        &mut self.data
    }

    /// Simulation time (s).
    pub fn time(&self) -> f64 {
        self.data.time()
    }

    /// Physics timestep (s).
    pub fn timestep(&self) -> f64 {
        self.model().opt().timestep
    }

    /// The arms present in the scene.
    pub fn sides(&self) -> Vec<Side> {
        self.arms.iter().map(|a| a.side).collect()
    }

    fn arm(&self, side: Side) -> Result<&ArmHandle> {
        self.arms
            .iter()
            .find(|a| a.side == side)
            .ok_or_else(|| SimError::UnknownName {
                kind: "arm",
                name: side.name().into(),
                known: self
                    .arms
                    .iter()
                    .map(|a| a.side.name())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Advances the physics by one timestep.
    pub fn step(&mut self) {
        self.data.step();
    }

    /// Advances the physics by `n` timesteps.
    pub fn step_n(&mut self, n: usize) {
        for _ in 0..n {
            self.step();
        }
    }

    /// Sets one arm's six servo targets (servo radians, LeRobot order). Values beyond
    /// an actuator's range are clamped to it; the clamped targets are returned.
    /// A non-finite value is refused and nothing is changed.
    pub fn set_targets(&mut self, side: Side, targets: [f64; 6]) -> Result<[f64; 6]> {
        let arm = self.arm(side)?.clone();
        for (i, v) in targets.iter().enumerate() {
            if !v.is_finite() {
                return Err(SimError::InvalidCommand {
                    joint: format!("{}_{}", side.name(), JOINT_NAMES[i]),
                    value: *v,
                    reason: "not a finite number",
                });
            }
        }
        let mut clamped = [0.0; 6];
        let ctrl = self.data.ctrl_mut();
        for i in 0..6 {
            let [lo, hi] = arm.ctrl_range[i];
            clamped[i] = targets[i].clamp(lo, hi);
            ctrl[arm.actuator[i]] = clamped[i];
        }
        Ok(clamped)
    }

    /// One arm's current servo targets.
    pub fn targets(&self, side: Side) -> Result<[f64; 6]> {
        let arm = self.arm(side)?;
        let ctrl = self.data.ctrl();
        Ok(std::array::from_fn(|i| ctrl[arm.actuator[i]]))
    }

    /// Servo ranges (servo radians) of one arm's six actuators.
    pub fn target_ranges(&self, side: Side) -> Result<[[f64; 2]; 6]> {
        Ok(self.arm(side)?.ctrl_range)
    }

    /// One arm's joint positions in servo radians (the gripper of the parallel arm is
    /// its pinion angle: finger slide / pitch radius).
    pub fn servo_positions(&self, side: Side) -> Result<[f64; 6]> {
        let arm = self.arm(side)?;
        let q = self.data.qpos();
        Ok(std::array::from_fn(|i| q[arm.qpos_adr[i]] * arm.gear[i]))
    }

    /// One arm's joint positions in joint units (rad for hinges, m for slides).
    pub fn joint_positions(&self, side: Side) -> Result<[f64; 6]> {
        let arm = self.arm(side)?;
        let q = self.data.qpos();
        Ok(std::array::from_fn(|i| q[arm.qpos_adr[i]]))
    }

    /// One arm's joint velocities in joint units.
    pub fn joint_velocities(&self, side: Side) -> Result<[f64; 6]> {
        let arm = self.arm(side)?;
        let v = self.data.qvel();
        Ok(std::array::from_fn(|i| v[arm.dof_adr[i]]))
    }

    /// Places one arm at joint positions (joint units) at rest, sets its targets to
    /// match, and recomputes kinematics. Mimicking joints follow on the next step.
    pub fn set_joint_positions(&mut self, side: Side, q: [f64; 6]) -> Result<()> {
        let arm = self.arm(side)?.clone();
        {
            let qpos = self.data.qpos_mut();
            for i in 0..6 {
                qpos[arm.qpos_adr[i]] = q[i];
            }
        }
        {
            let qvel = self.data.qvel_mut();
            for i in 0..6 {
                qvel[arm.dof_adr[i]] = 0.0;
            }
        }
        self.set_targets(side, std::array::from_fn(|i| q[i] * arm.gear[i]))?;
        self.data.forward();
        Ok(())
    }

    /// World pose of one arm's tool point `<side>_gripperframe`: position (m) and
    /// row-major rotation matrix.
    pub fn tool_pose(&self, side: Side) -> Result<([f64; 3], [f64; 9])> {
        let arm = self.arm(side)?;
        Ok((
            self.data.site_xpos()[arm.tool_site],
            self.data.site_xmat()[arm.tool_site],
        ))
    }

    /// World pose of one arm's base frame.
    pub fn base_pose(&self, side: Side) -> Result<([f64; 3], [f64; 9])> {
        let arm = self.arm(side)?;
        Ok((
            self.data.xpos()[arm.base_body],
            self.data.xmat()[arm.base_body],
        ))
    }

    /// Id of a named model element, with an error that lists the known names.
    pub fn id(&self, kind: MjtObjBase, name: &str) -> Result<usize> {
        object_id(self.model(), kind, name)
    }

    /// Recomputes positions, velocities and forces without advancing time.
    pub fn forward(&mut self) {
        self.data.forward();
    }

    /// Resets to the model's initial state (time 0, `qpos0`, zero controls).
    pub fn reset(&mut self) {
        self.data.reset();
        self.data.forward();
    }
}

fn arm_handle(model: &MjModel, side: Side) -> Result<ArmHandle> {
    let mut h = ArmHandle {
        side,
        qpos_adr: [0; 6],
        dof_adr: [0; 6],
        actuator: [0; 6],
        ctrl_range: [[0.0; 2]; 6],
        gear: [1.0; 6],
        tool_site: object_id(
            model,
            MjtObjBase::mjOBJ_SITE,
            &format!("{}_gripperframe", side.name()),
        )?,
        base_body: object_id(
            model,
            MjtObjBase::mjOBJ_BODY,
            &format!("{}_base", side.name()),
        )?,
    };
    for (i, j) in JOINT_NAMES.iter().enumerate() {
        let name = format!("{}_{j}", side.name());
        let jid = object_id(model, MjtObjBase::mjOBJ_JOINT, &name)?;
        let aid = object_id(model, MjtObjBase::mjOBJ_ACTUATOR, &name)?;
        h.qpos_adr[i] = model.jnt_qposadr()[jid] as usize;
        h.dof_adr[i] = model.jnt_dofadr()[jid] as usize;
        h.actuator[i] = aid;
        h.ctrl_range[i] = model.actuator_ctrlrange()[aid];
        h.gear[i] = model.actuator_gear()[aid][0];
    }
    Ok(h)
}

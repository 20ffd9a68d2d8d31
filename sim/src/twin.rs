//! The running twin: a compiled MuJoCo model, its data, and named handles into both.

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

/// MuJoCo data owning its model (the twin may switch model options, such as sensor
/// evaluation, between steps).
pub type TwinData = MjData<Box<MjModel>>;

/// Which arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// The left arm (`left_` names; base at +y in the paper's setup).
    Left,
    /// The right arm (`right_` names; base at -y in the paper's setup).
    Right,
}

impl Side {
    /// Both sides, left first.
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    /// The side's name and MJCF name prefix: `left` or `right`.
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
    data: TwinData,
    arms: Vec<ArmHandle>,
    /// Joint couplings `qpos[follower] = c0 + c1 * qpos[leader]` (the mimicking finger).
    couplings: Vec<(usize, usize, f64, f64)>,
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
        let mut model =
            MjModel::from_xml_string(mjcf).map_err(|e| SimError::Compile(e.to_string()))?;
        // sensors are evaluated only when a sampler asks (`forward_sensing`)
        model.opt_mut().disableflags |= MjtDisableBit::mjDSBL_SENSOR as i32;
        let model = Box::new(model);
        let mut arms = vec![];
        for side in Side::BOTH {
            let probe = format!("{}_{}", side.name(), JOINT_NAMES[0]);
            if model.name_to_id(MjtObjBase::mjOBJ_JOINT, &probe).is_none() {
                continue;
            }
            arms.push(arm_handle(&model, side)?);
        }
        let mut couplings = vec![];
        for e in 0..model.ffi().neq as usize {
            if model.eq_type()[e] == MjtEq::mjEQ_JOINT {
                let (j1, j2) = (model.eq_obj1id()[e] as usize, model.eq_obj2id()[e] as usize);
                let c = model.eq_data()[e];
                couplings.push((
                    model.jnt_qposadr()[j1] as usize,
                    model.jnt_qposadr()[j2] as usize,
                    c[0],
                    c[1],
                ));
            }
        }
        let data = MjData::new(model);
        let mut twin = Twin {
            data,
            arms,
            couplings,
            mjcf: mjcf.to_string(),
        };
        twin.data.forward();
        Ok(twin)
    }

    /// The MJCF this twin was compiled from.
    pub fn mjcf(&self) -> &str {
        &self.mjcf
    }

    /// The compiled MuJoCo model.
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The MuJoCo data: the simulation state.
    pub fn data(&self) -> &TwinData {
        &self.data
    }

    /// The MuJoCo data, mutable, for raw access (state, controls, applied forces).
    pub fn data_mut(&mut self) -> &mut TwinData {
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

    /// Fails if MuJoCo has met a diverging state (it then resets the data and counts a
    /// `mjWARN_BADQACC` warning): the physics is unstable for these settings.
    pub fn check_stable(&self) -> Result<()> {
        let w = &self.data.warning()[MjtWarning::mjWARN_BADQACC as usize];
        if w.number > 0 {
            return Err(SimError::Invalid {
                what: "physics".into(),
                message: format!(
                    "the simulation diverged {} time(s) (last at DOF {}): reduce the timestep or the forces",
                    w.number, w.lastinfo
                ),
            });
        }
        Ok(())
    }

    /// Advances the physics by one timestep. MuJoCo's sensors (the tactile skins) are
    /// not evaluated: see [`Twin::forward_sensing`].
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
    /// match, and recomputes kinematics. Mimicking joints are placed with their leader.
    pub fn set_joint_positions(&mut self, side: Side, q: [f64; 6]) -> Result<()> {
        let arm = self.arm(side)?.clone();
        {
            let qpos = self.data.qpos_mut();
            for i in 0..6 {
                qpos[arm.qpos_adr[i]] = q[i];
            }
            for &(follower, leader, c0, c1) in &self.couplings {
                qpos[follower] = c0 + c1 * qpos[leader];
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

    /// Places one arm at servo positions (servo radians, as [`Twin::servo_positions`]
    /// reads them) at rest; see [`Twin::set_joint_positions`].
    pub fn set_servo_positions(&mut self, side: Side, servo: [f64; 6]) -> Result<()> {
        let gear = self.arm(side)?.gear;
        self.set_joint_positions(side, std::array::from_fn(|i| servo[i] / gear[i]))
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

    /// Changes a geom's size (MuJoCo's size parameters) for the following steps: how a
    /// dented object's shape changes.
    pub fn set_geom_size(&mut self, geom: usize, size: [f64; 3]) {
        // SAFETY: the twin owns its model, and no other reference to it is alive
        let model = unsafe { self.data.model_mut() };
        model.geom_size_mut()[geom] = size;
    }

    /// A joint's spring reference (MuJoCo's `qpos_spring`) at `qpos` address `adr`.
    pub fn spring_reference(&self, adr: usize) -> f64 {
        self.model().qpos_spring()[adr]
    }

    /// Moves a joint's spring reference (at `qpos` address `adr`) for the following
    /// steps: how a dented wall plate keeps its dent.
    pub fn set_spring_reference(&mut self, adr: usize, value: f64) {
        // SAFETY: the twin owns its model, and no other reference to it is alive
        let model = unsafe { self.data.model_mut() };
        model.qpos_spring_mut()[adr] = value;
    }

    /// The collision geoms (`contype` or `conaffinity` set) of `body` and of the bodies
    /// below it: a compliant object's core and plates.
    pub fn object_geoms(&self, body: usize) -> Vec<usize> {
        let m = self.model();
        let within = |mut b: usize| loop {
            if b == body {
                return true;
            }
            if b == 0 {
                return false;
            }
            b = m.body_parentid()[b] as usize;
        };
        (0..m.ffi().ngeom as usize)
            .filter(|&g| {
                (m.geom_contype()[g] != 0 || m.geom_conaffinity()[g] != 0)
                    && within(m.geom_bodyid()[g] as usize)
            })
            .collect()
    }

    /// Recomputes everything at the current state, sensors included, without
    /// advancing time.
    pub fn forward_sensing(&mut self) {
        self.data.model_opt_mut().disableflags &= !(MjtDisableBit::mjDSBL_SENSOR as i32);
        self.data.forward();
        self.data.model_opt_mut().disableflags |= MjtDisableBit::mjDSBL_SENSOR as i32;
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

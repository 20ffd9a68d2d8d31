//! What an episode reads off the twin: joint state in LeRobot units, object and lid
//! poses, tactile maps, the observation a policy may see, pad forces, the qpos
//! digests and the time limit. Touches the twin only to read it and to render a
//! policy's cameras.

use haptic_dataset::record::{CAMERAS, TACTILE_PER_TICK};
use haptic_policy::observation::{
    BIMANUAL_DOF, CameraFrame, ENV_STATE_DIM, InputSpec, Observation, TactileMaps,
};
use haptic_sim::camera::CameraRig;
use haptic_sim::mujoco_rs::prelude::MjtObjBase;
use haptic_sim::{ObjectSpec, Side};

use super::{Episode, maps_f32};
use crate::error::Result;
use crate::units::to_lerobot;

impl Episode {
    /// Both arms' joint state in LeRobot units (left 6, right 6).
    pub fn joint_state(&self) -> Result<[f32; BIMANUAL_DOF]> {
        Ok(to_lerobot(
            &self.ranges,
            self.twin.servo_positions(Side::Left)?,
            self.twin.servo_positions(Side::Right)?,
        ))
    }

    /// Task object pose: position (m) and quaternion `w, x, y, z`.
    pub fn object_pose(&self) -> Result<[f32; 7]> {
        let id = self
            .twin
            .id(MjtObjBase::mjOBJ_BODY, &self.scenario.task.object)?;
        let p = self.twin.data().xpos()[id];
        let q = self.twin.data().xquat()[id];
        Ok([p[0], p[1], p[2], q[0], q[1], q[2], q[3]].map(|v| v as f32))
    }

    /// The environment state a camera would show: the task object's pose, then the
    /// task carton's lid hinge frame (position, quaternion) and its opening angle
    /// (rad), zeros for a task without a lid ([`haptic_policy::ENV_STATE_NAMES`]).
    pub fn environment_state(&self) -> Result<[f32; ENV_STATE_DIM]> {
        let mut out = [0.0f32; ENV_STATE_DIM];
        out[..7].copy_from_slice(&self.object_pose()?);
        if let Some(carton) = &self.scenario.task.lid {
            let id = self
                .twin
                .id(MjtObjBase::mjOBJ_BODY, &format!("{carton}_lid"))?;
            let p = self.twin.data().xpos()[id];
            let q = self.twin.data().xquat()[id];
            for (o, v) in out[7..14]
                .iter_mut()
                .zip([p[0], p[1], p[2], q[0], q[1], q[2], q[3]])
            {
                *o = v as f32;
            }
            out[14] = self.lid_angle(carton)? as f32;
        }
        Ok(out)
    }

    /// Latest tactile readings and raw loads (zeros before the first sample).
    pub fn tactile_maps(&self) -> (TactileMaps, TactileMaps) {
        match &self.last_frame {
            Some(f) => (maps_f32(&f.pads), maps_f32(&f.load)),
            None => Default::default(),
        }
    }

    /// What a policy that reads `inputs` may see now: joint state, task, and only
    /// the optional inputs it declares (a policy without tactile input never gets
    /// tactile maps). Camera frames come from `rig` when the policy reads images.
    pub fn observation(
        &mut self,
        inputs: InputSpec,
        task_index: usize,
        rig: Option<&mut CameraRig>,
    ) -> Result<Observation> {
        let images = match (inputs.images, rig) {
            (true, Some(rig)) => {
                let mut v = vec![];
                for c in CAMERAS {
                    let img = rig.render(&mut self.twin, c)?;
                    v.push(CameraFrame {
                        camera: c.into(),
                        width: img.width as usize,
                        height: img.height as usize,
                        rgb: img.rgb,
                    });
                }
                Some(v)
            }
            (true, None) => {
                return Err(crate::TaskError::Invalid(
                    "the policy reads camera frames but no camera rig was given".into(),
                ));
            }
            _ => None,
        };
        Ok(Observation {
            joint_state: self.joint_state()?.to_vec(),
            object_pose: inputs
                .object_pose
                .then(|| self.environment_state().map(|p| p.to_vec()))
                .transpose()?,
            images,
            tactile: inputs.tactile.then(|| self.tactile_maps().0),
            task_index,
            instruction: self.scenario.instruction.clone(),
        })
    }

    /// The task object as placed.
    pub fn task_object(&self) -> &ObjectSpec {
        let name = &self.scenario.task.object;
        self.objects
            .iter()
            .find(|o| &o.name == name)
            .unwrap_or(&self.objects[0])
    }

    /// World position of an object's body (m).
    pub fn object_pos(&self, name: &str) -> Result<[f64; 3]> {
        let id = self.twin.id(MjtObjBase::mjOBJ_BODY, name)?;
        Ok(self.twin.data().xpos()[id])
    }

    /// World linear speed of an object's body (m/s).
    pub fn object_speed(&self, name: &str) -> Result<f64> {
        let id = self.twin.id(MjtObjBase::mjOBJ_BODY, name)?;
        let v = self
            .twin
            .data()
            .object_velocity(MjtObjBase::mjOBJ_BODY, id, false);
        Ok((v[3] * v[3] + v[4] * v[4] + v[5] * v[5]).sqrt())
    }

    /// Opening angle of an egg carton's lid (rad; 0 closed).
    pub fn lid_angle(&self, carton: &str) -> Result<f64> {
        let j = self
            .twin
            .id(MjtObjBase::mjOBJ_JOINT, &format!("{carton}_lid_hinge"))?;
        Ok(self.twin.data().qpos()[self.twin.model().jnt_qposadr()[j] as usize])
    }

    /// The pads' readings sampled during the last control tick, oldest first, as a
    /// frame's `observation.tactile_120hz` holds them in a dataset: the latest
    /// [`TACTILE_PER_TICK`], zeros in front where the tick took fewer (before the
    /// first tick, all zeros).
    pub fn tactile_120hz(&self) -> [TactileMaps; TACTILE_PER_TICK] {
        let mut out: [TactileMaps; TACTILE_PER_TICK] = Default::default();
        let r = &self.tick_readings;
        let n = r.len().min(TACTILE_PER_TICK);
        out[TACTILE_PER_TICK - n..].copy_from_slice(&r[r.len() - n..]);
        out
    }

    /// Normal force on each pad in the latest frame (N).
    pub fn pad_forces(&self) -> [f64; 2] {
        self.last_frame
            .as_ref()
            .map_or([0.0; 2], |f| f.normal_force)
    }

    /// Mean normal force of the two pads in the latest frame (N).
    pub fn grip_force(&self) -> f64 {
        self.last_frame
            .as_ref()
            .map_or(0.0, |f| 0.5 * (f.normal_force[0] + f.normal_force[1]))
    }

    /// FNV-1a digest of `qpos` at the end of every tick so far (the outcome's
    /// `qpos_hash`; FNV's offset basis before the first tick).
    pub fn qpos_digest(&self) -> u64 {
        self.hash
    }

    /// FNV-1a digest of the current `qpos` alone: where the world is now (at the
    /// start, where the seed put it).
    pub fn qpos_now_digest(&self) -> u64 {
        fnv_qpos(FNV_OFFSET, self.twin.data().qpos())
    }

    /// Time limit reached?
    pub fn timed_out(&self) -> bool {
        self.twin.time() >= self.scenario.time_limit_s
    }
}

/// FNV-1a's 64-bit offset basis, the digest of nothing.
pub(super) const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// `hash` continued over the little-endian bytes of `qpos` (FNV-1a, 64 bits).
pub(super) fn fnv_qpos(mut hash: u64, qpos: &[f64]) -> u64 {
    for q in qpos {
        for b in q.to_le_bytes() {
            hash = (hash ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    }
    hash
}

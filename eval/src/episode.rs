//! Episodes: a scenario drawn for a seed, run in the twin at the scenario's control
//! rate, and judged by the paper's success criteria.
//!
//! Each control tick (30 Hz) sets both arms' servo targets, then advances the physics
//! (20 steps at 600 Hz) while the tactile pads sample at 120 Hz and every object's
//! damage is updated at every step. An episode ends with an [`Outcome`].

use haptic_sim::damage::{DamageTracker, Integrity};
use haptic_sim::mujoco_rs::prelude::MjtObjBase;
use haptic_sim::tactile::{Rng, TactileArray, TactileConfig, TactileFrame};
use haptic_sim::{ObjectSpec, Side, Twin};
use serde::Serialize;

use crate::error::Result;
use crate::scenario::Scenario;

/// A carton counts as open past this lid angle (rad, 60°).
pub const LID_OPEN: f64 = std::f64::consts::FRAC_PI_3;

/// Per-step record of the task object's damage value (0..1).
pub type DamageTrace = Vec<f32>;

/// How an episode ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Outcome {
    pub scenario: String,
    pub seed: u64,
    pub success: bool,
    /// The object left the gripper before release.
    pub drop: bool,
    /// The object slid in the grasp by more than 1 cm.
    pub slip: bool,
    /// The object broke or kept a deformation over its tolerance.
    pub damage: bool,
    pub reason: String,
    /// Largest pad normal force during the episode (N).
    pub peak_force_n: f64,
    /// Control ticks run.
    pub steps: usize,
    /// Damage value of the task object at each control tick.
    #[serde(skip)]
    pub damage_trace: DamageTrace,
    /// FNV-1a digest of `qpos` at every control tick (determinism checks).
    pub qpos_hash: u64,
}

/// A scenario made concrete for one seed: randomised objects in a compiled twin.
pub struct Episode {
    pub scenario: Scenario,
    pub seed: u64,
    pub twin: Twin,
    pub tactile: TactileArray,
    /// One damage tracker per object with a damage model, by object name.
    pub damage: Vec<(String, DamageTracker)>,
    /// The randomised objects as placed.
    pub objects: Vec<ObjectSpec>,
    /// Physics steps per control tick.
    pub substeps: usize,
    /// Latest tactile frame.
    pub last_frame: Option<TactileFrame>,
    pub peak_force_n: f64,
    hash: u64,
    ticks: usize,
    trace: DamageTrace,
}

/// Draws a uniform number in `[lo, hi]`.
fn uniform(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * (rng.uniform() - f64::EPSILON).max(0.0)
}

impl Episode {
    /// Randomises the scenario's objects for `seed` and compiles the twin.
    pub fn new(scenario: &Scenario, seed: u64) -> Result<Self> {
        let mut rng = Rng::new(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0x5EED);
        let r = &scenario.randomize;
        let mut objects = scenario.objects.clone();
        for o in &mut objects {
            o.pos[0] += uniform(&mut rng, -r.position_m, r.position_m);
            o.pos[1] += uniform(&mut rng, -r.position_m, r.position_m);
            o.yaw += uniform(&mut rng, -r.yaw_rad, r.yaw_rad);
            o.mass *= uniform(&mut rng, r.mass_scale[0], r.mass_scale[1]);
            let k = uniform(&mut rng, r.strength_scale[0], r.strength_scale[1]);
            if let Some(d) = &mut o.damage {
                scale_strength(d, k);
            }
        }
        let mut spec = scenario.scene_spec();
        spec.objects = objects.clone();
        let twin = Twin::new(&spec)?;
        let tactile = TactileArray::new(
            &twin,
            TactileConfig {
                seed,
                ..TactileConfig::default()
            },
        )?;
        let mut damage = vec![];
        for o in &objects {
            if let Some(d) = &o.damage {
                damage.push((
                    o.name.clone(),
                    DamageTracker::new(&twin, &o.name, d.clone())?,
                ));
            }
        }
        let substeps = (1.0 / (scenario.control_hz * twin.timestep()))
            .round()
            .max(1.0) as usize;
        Ok(Episode {
            scenario: scenario.clone(),
            seed,
            twin,
            tactile,
            damage,
            objects,
            substeps,
            last_frame: None,
            peak_force_n: 0.0,
            hash: 0xcbf2_9ce4_8422_2325,
            ticks: 0,
            trace: vec![],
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

    /// Time limit reached?
    pub fn timed_out(&self) -> bool {
        self.twin.time() >= self.scenario.time_limit_s
    }

    /// One control tick: apply targets (servo radians) and advance the physics.
    pub fn tick(&mut self, left: Option<[f64; 6]>, right: [f64; 6]) -> Result<()> {
        if let Some(l) = left {
            self.twin.set_targets(Side::Left, l)?;
        }
        self.twin.set_targets(Side::Right, right)?;
        for _ in 0..self.substeps {
            for f in self.tactile.step(&mut self.twin) {
                self.peak_force_n = self
                    .peak_force_n
                    .max(f.normal_force[0].max(f.normal_force[1]));
                self.last_frame = Some(f);
            }
            for (_, d) in &mut self.damage {
                d.update(&mut self.twin);
            }
        }
        self.twin.check_stable()?;
        for q in self.twin.data().qpos() {
            for b in q.to_le_bytes() {
                self.hash = (self.hash ^ b as u64).wrapping_mul(0x0100_0000_01b3);
            }
        }
        let name = self.scenario.task.object.clone();
        let dmg = self
            .damage
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(0.0, |(_, d)| d.state().damage);
        self.trace.push(dmg as f32);
        self.ticks += 1;
        Ok(())
    }

    /// Judges the episode: the object intact, at rest inside the target region.
    pub fn judge(&self, drop: bool, slip: bool) -> Result<Outcome> {
        let obj = self.task_object();
        let name = obj.name.clone();
        let pos = self.object_pos(&name)?;
        let speed = self.object_speed(&name)?;
        let t = &self.scenario.task;
        let inside = (pos[0] - t.target_centre[0]).abs() <= t.target_half[0]
            && (pos[1] - t.target_centre[1]).abs() <= t.target_half[1];
        let state = self
            .damage
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, d)| d.state().clone());
        let damaged = state
            .as_ref()
            .is_some_and(|s| s.integrity != Integrity::Intact);
        let resting = speed < 0.05 && pos[2] < obj.pos[2] + 0.02;
        let lid_open = match &t.lid {
            Some(c) => self.lid_angle(c)? > LID_OPEN,
            None => true,
        };
        let reason = if damaged {
            state
                .and_then(|s| s.reason)
                .unwrap_or_else(|| "damaged".into())
        } else if drop {
            "dropped before release".into()
        } else if slip {
            "slipped in the grasp".into()
        } else if !lid_open {
            "the carton was not opened".into()
        } else if !inside {
            format!(
                "misplaced: ended at ({:.3}, {:.3}), target ({:.3}, {:.3}) +- ({:.3}, {:.3})",
                pos[0],
                pos[1],
                t.target_centre[0],
                t.target_centre[1],
                t.target_half[0],
                t.target_half[1]
            )
        } else if !resting {
            format!(
                "not at rest in the target (z {:.3} m, {:.3} m/s)",
                pos[2], speed
            )
        } else if self.timed_out() {
            "timeout".into()
        } else {
            "placed intact".into()
        };
        Ok(Outcome {
            scenario: self.scenario.name.clone(),
            seed: self.seed,
            success: !damaged
                && !drop
                && !slip
                && lid_open
                && inside
                && resting
                && !self.timed_out(),
            drop,
            slip,
            damage: damaged,
            reason,
            peak_force_n: self.peak_force_n,
            steps: self.ticks,
            damage_trace: self.trace.clone(),
            qpos_hash: self.hash,
        })
    }
}

fn scale_strength(d: &mut haptic_sim::damage::DamageModel, k: f64) {
    use haptic_sim::damage::DamageModel::*;
    match d {
        Brittle { strength_n, .. } => *strength_n *= k,
        Crushable { crack_n, .. } => *crack_n *= k,
        ElasticPlastic { yield_n, .. } => *yield_n *= k,
    }
}

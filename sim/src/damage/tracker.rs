//! [`DamageTracker`]: one object's damage on a running twin, updated after every
//! physics step from the contact forces (the load and the failure rules: see the module
//! documentation of [`crate::damage`]) and, for a compliant object, from its plates'
//! joint state (the wall's dent, the pack's force law and crack).

use mujoco_rs::prelude::*;
use nalgebra::Vector3;

use super::model::{DamageModel, DamageState, Integrity};
use crate::error::{Result, SimError};
use crate::twin::Twin;

/// One spring-loaded plate of a compliant object: where its joint lives.
#[derive(Debug, Clone)]
struct Plate {
    /// `qpos` address (the plate's inward deflection, m).
    qpos: usize,
    /// `qvel` / `qfrc_applied` address.
    dof: usize,
    /// A pack plate's crack: the deflection at which it cracked (m).
    cracked_at: Option<f64>,
    /// A cracked pack plate's deepest deflection so far (m).
    deepest: f64,
}

/// Tracks one object's damage; call [`DamageTracker::update`] after every step.
#[derive(Debug, Clone)]
pub struct DamageTracker {
    /// The object's own geom (its core, for a compliant object).
    geom: usize,
    /// Every collision geom of the object (core and plates).
    geoms: Vec<usize>,
    body: usize,
    plates: Vec<Plate>,
    model: DamageModel,
    state: DamageState,
    /// The geom's size as compiled.
    base_size: [f64; 3],
    /// Whether the object touched anything on the previous step.
    touching: bool,
    /// The object's velocity on the previous step (m/s).
    prev_vel: Vector3<f64>,
}

/// A crushable pack's plate force (N, compressive positive) at deflection `q` (m), and
/// whether it cracks there: the take-up, then the wafers' stiffness up to the crack;
/// after it the crumbling plateau `plateau_share × crack_n` with its hardening, unloading
/// at the wafers' stiffness to a permanent set. `cracked_at` and `deepest` are the
/// plate's history; the function updates them.
pub fn pack_force(
    model: &DamageModel,
    q: f64,
    cracked_at: &mut Option<f64>,
    deepest: &mut f64,
) -> (f64, bool) {
    let DamageModel::CrushablePack {
        takeup_m,
        takeup_n_per_m,
        n_per_m,
        crack_n,
        plateau_share,
        crumble_n_per_m,
        ..
    } = *model
    else {
        return (0.0, false);
    };
    let intact = |q: f64| {
        if q <= takeup_m {
            takeup_n_per_m * q
        } else {
            takeup_n_per_m * takeup_m + n_per_m * (q - takeup_m)
        }
    };
    let mut cracks = false;
    if cracked_at.is_none() {
        let f = intact(q);
        if f < crack_n {
            return (f, false);
        }
        *cracked_at = Some(q);
        *deepest = q;
        cracks = true;
    }
    let qc = cracked_at.unwrap_or(q);
    let envelope = |q: f64| plateau_share * crack_n + crumble_n_per_m * (q - qc);
    *deepest = deepest.max(q);
    let f = (envelope(*deepest) - n_per_m * (*deepest - q)).max(0.0);
    (f, cracks)
}

/// A cracked pack plate's permanent set (m): where unloading from its deepest
/// deflection `deepest` along the wafers' stiffness reaches zero force (`cracked_at`:
/// where it cracked).
pub fn pack_set(model: &DamageModel, cracked_at: f64, deepest: f64) -> f64 {
    let DamageModel::CrushablePack {
        n_per_m,
        crack_n,
        plateau_share,
        crumble_n_per_m,
        ..
    } = *model
    else {
        return 0.0;
    };
    let envelope = plateau_share * crack_n + crumble_n_per_m * (deepest - cracked_at);
    (deepest - envelope / n_per_m).max(0.0)
}

impl DamageTracker {
    /// Tracks the object `name` (its body and its geom of that name, and a compliant
    /// object's plates `{name}_plate{i}`) with `model`.
    pub fn new(twin: &Twin, name: &str, model: DamageModel) -> Result<Self> {
        model.validate()?;
        let geom = twin.id(MjtObjBase::mjOBJ_GEOM, name)?;
        let body = twin.model().geom_bodyid()[geom] as usize;
        let geoms = twin.object_geoms(body);
        let mut plates = vec![];
        if model.is_compliant() {
            for i in 0.. {
                let Ok(j) = twin.id(MjtObjBase::mjOBJ_JOINT, &format!("{name}_plate{i}")) else {
                    break;
                };
                plates.push(Plate {
                    qpos: twin.model().jnt_qposadr()[j] as usize,
                    dof: twin.model().jnt_dofadr()[j] as usize,
                    cracked_at: None,
                    deepest: 0.0,
                });
            }
            if plates.is_empty() {
                return Err(SimError::Invalid {
                    what: format!("object `{name}`"),
                    message: format!(
                        "its damage model is compliant but the scene has no joints `{name}_plate0`, …"
                    ),
                });
            }
        }
        Ok(DamageTracker {
            geom,
            geoms,
            body,
            plates,
            base_size: twin.model().geom_size()[geom],
            model,
            state: DamageState::intact(),
            touching: false,
            prev_vel: Vector3::zeros(),
        })
    }

    /// The object's damage state after the last [`DamageTracker::update`].
    pub fn state(&self) -> &DamageState {
        &self.state
    }

    /// The damage model with this episode's drawn parameters.
    pub fn model(&self) -> &DamageModel {
        &self.model
    }

    /// Each plate's inward deflection now (m): the jar wall's or the pack's plates, in
    /// joint order (empty for a rigid object).
    pub fn plate_deflections(&self, twin: &Twin) -> Vec<f64> {
        let q = twin.data().qpos();
        self.plates.iter().map(|p| q[p.qpos]).collect()
    }

    /// Updates the damage from the twin's current contacts and plates (call after each
    /// step). A crushable pack's plate forces for the next step are written here.
    pub fn update(&mut self, twin: &mut Twin) {
        let (load, concentrated, normals) = compression(twin, &self.geoms);
        let s = &mut self.state;
        s.load_n = load;
        s.peak_load_n = s.peak_load_n.max(load);
        let now = twin.time();
        let touching = !normals.is_empty();
        let landing_speed = if touching && !self.touching {
            normals
                .iter()
                .map(|n| self.prev_vel.dot(n).abs())
                .fold(0.0, f64::max)
        } else {
            0.0
        };
        self.touching = touching;
        let v = twin
            .data()
            .object_velocity(MjtObjBase::mjOBJ_BODY, self.body, false);
        self.prev_vel = Vector3::new(v[3], v[4], v[5]);
        s.deflection_m = {
            let q = twin.data().qpos();
            self.plates.iter().map(|p| q[p.qpos]).fold(0.0, f64::max)
        };
        if let DamageModel::CrushablePack { .. } = self.model {
            // the pack's own force law runs whether or not it is broken
            self.pack_step(twin, now);
        }
        let s = &mut self.state;
        if s.integrity == Integrity::Broken {
            return;
        }
        let fail = |s: &mut DamageState, reason: String| {
            s.integrity = Integrity::Broken;
            s.damage = 1.0;
            s.failed_at = Some(now);
            s.failure_load_n = Some(s.load_n);
            s.reason = Some(reason);
        };
        match self.model {
            DamageModel::Brittle {
                strength_n,
                concentrated_factor,
                impact_speed_m_s,
            } => {
                let strength = if concentrated {
                    strength_n * concentrated_factor
                } else {
                    strength_n
                };
                s.damage = s.damage.max((load / strength).min(1.0));
                if load >= strength {
                    fail(
                        s,
                        format!("crushed: {load:.1} N over its {strength:.1} N strength"),
                    );
                } else if landing_speed >= impact_speed_m_s {
                    fail(s, format!("cracked on impact at {landing_speed:.2} m/s"));
                }
            }
            DamageModel::Crushable {
                crack_n,
                concentrated_factor,
            } => {
                let crack = if concentrated {
                    crack_n * concentrated_factor
                } else {
                    crack_n
                };
                s.damage = s.damage.max((load / crack).min(1.0));
                if load >= crack {
                    fail(s, format!("cracked: {load:.1} N over {crack:.1} N"));
                }
            }
            DamageModel::CrushablePack {
                crack_n,
                concentrated_factor,
                ..
            } => {
                // the core carries a load only where no plate stands between: the
                // pack's top and ends (a fingertip, a jaw), or a plate at its stop
                let (core, concentrated, _) = compression(twin, &[self.geom]);
                let crack = if concentrated {
                    crack_n * concentrated_factor
                } else {
                    crack_n
                };
                s.damage = s.damage.max((core / crack).min(1.0));
                if core >= crack {
                    fail(
                        s,
                        format!("cracked: {core:.1} N on the pack's core over {crack:.1} N"),
                    );
                }
            }
            DamageModel::WallPlates {
                onset_m,
                plastic_share,
                tolerance_m,
                ..
            } => {
                // past the crease onset a share of the excess stays: the plate's spring
                // reference moves in, so the dent stays in the geometry, locally
                let mut deepest_dent: f64 = 0.0;
                for p in &self.plates {
                    let dent = plastic_share * (twin.data().qpos()[p.qpos] - onset_m);
                    let mut reference = twin.spring_reference(p.qpos);
                    if dent > reference {
                        twin.set_spring_reference(p.qpos, dent);
                        reference = dent;
                    }
                    deepest_dent = deepest_dent.max(reference);
                }
                s.residual_m = s.residual_m.max(deepest_dent);
                judge_dent(s, tolerance_m, now, load);
            }
            DamageModel::ElasticPlastic {
                yield_n,
                plastic_m_per_n,
                tolerance_m,
            } => {
                let dent = (s.peak_load_n - yield_n).max(0.0) * plastic_m_per_n;
                if dent > s.residual_m {
                    s.residual_m = dent;
                    // the dent narrows the object across the squeeze
                    let mut size = self.base_size;
                    size[0] = (size[0] - dent / 2.0).max(0.2 * size[0]);
                    twin.set_geom_size(self.geom, size);
                }
                judge_dent(s, tolerance_m, now, load);
            }
        }
    }

    /// A crushable pack's plates: each plate's force from its law, written to
    /// `qfrc_applied` for the next step (as a pre-step hook would: the state after this
    /// step is the state before the next), the crack when a plate's law reaches it, the
    /// permanent set after it.
    fn pack_step(&mut self, twin: &mut Twin, now: f64) {
        let DamageModel::CrushablePack { crack_n, .. } = self.model else {
            return;
        };
        let q: Vec<f64> = self
            .plates
            .iter()
            .map(|p| twin.data().qpos()[p.qpos])
            .collect();
        let mut cracked = None;
        let mut share: f64 = 0.0;
        let mut set: f64 = 0.0;
        for (p, q) in self.plates.iter_mut().zip(q) {
            let (f, cracks) = pack_force(&self.model, q, &mut p.cracked_at, &mut p.deepest);
            if cracks {
                cracked = Some(f.max(crack_n));
            }
            match p.cracked_at {
                None => share = share.max(f / crack_n),
                Some(qc) => set = set.max(pack_set(&self.model, qc, p.deepest)),
            }
            // the law pushes the plate back out (its slide axis points inwards)
            twin.data_mut().qfrc_applied_mut()[p.dof] = -f;
        }
        let s = &mut self.state;
        s.residual_m = s.residual_m.max(set);
        if s.integrity == Integrity::Broken {
            return;
        }
        s.damage = s.damage.max(share.min(1.0));
        if let Some(f) = cracked {
            s.integrity = Integrity::Broken;
            s.damage = 1.0;
            s.failed_at = Some(now);
            s.failure_load_n = Some(f);
            s.reason = Some(format!(
                "cracked: the wafers broke at {f:.1} N on a side plate (crack load {crack_n:.1} N)"
            ));
        }
    }
}

/// A dented object's damage (its dent over `tolerance_m`) and, the first time the dent
/// exceeds the tolerance, its failure as deformed.
fn judge_dent(s: &mut DamageState, tolerance_m: f64, now: f64, load: f64) {
    if tolerance_m > 0.0 {
        s.damage = (s.residual_m / tolerance_m).min(1.0);
    }
    if s.residual_m > tolerance_m && s.integrity == Integrity::Intact {
        s.integrity = Integrity::Deformed;
        s.failed_at = Some(now);
        s.failure_load_n = Some(load);
        s.reason = Some(format!(
            "deformed: {:.2} mm permanent dent over the {:.2} mm tolerance",
            s.residual_m * 1e3,
            tolerance_m * 1e3
        ));
    }
}

/// Compressive load (N) on the geoms `geoms` from everything else, whether a
/// concentrated contact (anything but a fingertip pad or a static surface) takes part,
/// and the contact normals.
fn compression(twin: &Twin, geoms: &[usize]) -> (f64, bool, Vec<Vector3<f64>>) {
    let data = twin.data();
    let m = twin.model();
    let mut sum_mag = 0.0;
    let mut net = Vector3::zeros();
    let mut concentrated = false;
    let mut normals = vec![];
    for (k, c) in data.contact().iter().enumerate() {
        let (g1, g2) = (c.geom1 as usize, c.geom2 as usize);
        let (in1, in2) = (geoms.contains(&g1), geoms.contains(&g2));
        if in1 == in2 {
            continue;
        }
        let other = if in1 { g2 } else { g1 };
        let f = data.contact_force(k)[0];
        if !(f > 0.0) {
            continue;
        }
        // the normal points from geom1 to geom2; the force on geom2 is along it
        let n = Vector3::new(c.frame[0], c.frame[1], c.frame[2]);
        let on_object = if in2 { n * f } else { -n * f };
        sum_mag += f;
        net += on_object;
        normals.push(n);
        let is_pad = m
            .id_to_name(MjtObjBase::mjOBJ_GEOM, other)
            .is_some_and(|name| name.ends_with("_pad"));
        let is_static = m.body_weldid()[m.geom_bodyid()[other] as usize] == 0;
        if !is_pad && !is_static {
            concentrated = true;
        }
    }
    (
        ((sum_mag - net.norm()) / 2.0).max(0.0),
        concentrated,
        normals,
    )
}

//! Damage of fragile objects, updated from contact forces every physics step.
//!
//! The load that breaks or dents an object is the *compression* it carries, not the
//! force that moves it. With `F_i` the contact forces acting on the object,
//!
//! ```text
//! load = ( sum |F_i| - |sum F_i| ) / 2
//! ```
//!
//! which is `F` for two fingers squeezing with `F` each, `F` for a finger pressing the
//! object onto the table, and 0 for an object resting on its support or pushed by a
//! single contact. It is the quasi-static term of the damage model of OopsieVerse's
//! DamageSim (MuJoCo backend): the contact forces less their component along the
//! object's acceleration. Impacts (a drop) are judged by the speed at which the object
//! meets a surface.
//!
//! Three material behaviours cover the paper's objects; their parameters live in the
//! scenario files, with sources:
//! - [`DamageModel::Brittle`] (the egg): elastic up to rupture, breaks when the load
//!   exceeds its strength (lower, by `concentrated_factor`, when something other than a
//!   flat pad or the table presses on it) or when it lands faster than `impact_speed`;
//! - [`DamageModel::Crushable`] (the waffles): cracks when the load exceeds `crack_n`
//!   (less, by `concentrated_factor`, under an edge or a jaw);
//! - [`DamageModel::ElasticPlastic`] (the jar): springs back below `yield_n`; above it
//!   the wall takes a permanent dent of `plastic_m_per_n` per newton beyond yield (the
//!   largest load so far sets it), and the jar's geometry shrinks accordingly.

use mujoco_rs::prelude::*;
use nalgebra::Vector3;

use crate::error::{Result, SimError};
use crate::twin::Twin;

/// How an object fails.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DamageModel {
    /// A shell that ruptures (egg).
    Brittle {
        /// Compressive strength under a distributed load (N).
        strength_n: f64,
        /// Strength multiplier for concentrated loads (edges, jaws), in (0, 1].
        concentrated_factor: f64,
        /// Landing speed that cracks it (m/s).
        impact_speed_m_s: f64,
    },
    /// A brittle product that cracks or crumbles (packaged waffles).
    Crushable {
        /// Compressive load that cracks it under a distributed load (N).
        crack_n: f64,
        /// Multiplier for concentrated loads (edges, jaws), in (0, 1]: peak pressure,
        /// not total force, breaks a wafer.
        #[serde(default = "one")]
        concentrated_factor: f64,
    },
    /// A wall that yields and keeps a dent (plastic jar).
    ElasticPlastic {
        /// Load at which permanent deformation starts (N).
        yield_n: f64,
        /// Permanent deformation per newton beyond yield (m/N).
        plastic_m_per_n: f64,
        /// Residual deformation counted as damage (m).
        tolerance_m: f64,
    },
}

impl DamageModel {
    /// The steady squeeze between flat pads at which the object counts as damaged
    /// (N): the shell's strength, the crack load, or the load whose permanent dent
    /// reaches the tolerance (yield + tolerance / plastic rate).
    pub fn damaging_load_n(&self) -> f64 {
        match self {
            DamageModel::Brittle { strength_n, .. } => *strength_n,
            DamageModel::Crushable { crack_n, .. } => *crack_n,
            DamageModel::ElasticPlastic {
                yield_n,
                plastic_m_per_n,
                tolerance_m,
            } => yield_n + tolerance_m / plastic_m_per_n.max(1e-12),
        }
    }

    /// Checks the parameters; the error names the field and the allowed range.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, v: f64, allowed: &str| SimError::Invalid {
            what: format!("damage.{field}"),
            message: format!("{v} is out of range (allowed: {allowed})"),
        };
        match *self {
            DamageModel::Brittle {
                strength_n,
                concentrated_factor,
                impact_speed_m_s,
            } => {
                if !(strength_n > 0.0 && strength_n.is_finite()) {
                    return Err(bad("strength_n", strength_n, "> 0"));
                }
                if !(concentrated_factor > 0.0 && concentrated_factor <= 1.0) {
                    return Err(bad(
                        "concentrated_factor",
                        concentrated_factor,
                        "0 < x <= 1",
                    ));
                }
                if !(impact_speed_m_s > 0.0) {
                    return Err(bad("impact_speed_m_s", impact_speed_m_s, "> 0"));
                }
            }
            DamageModel::Crushable {
                crack_n,
                concentrated_factor,
            } => {
                if !(crack_n > 0.0 && crack_n.is_finite()) {
                    return Err(bad("crack_n", crack_n, "> 0"));
                }
                if !(concentrated_factor > 0.0 && concentrated_factor <= 1.0) {
                    return Err(bad(
                        "concentrated_factor",
                        concentrated_factor,
                        "0 < x <= 1",
                    ));
                }
            }
            DamageModel::ElasticPlastic {
                yield_n,
                plastic_m_per_n,
                tolerance_m,
            } => {
                if !(yield_n > 0.0 && yield_n.is_finite()) {
                    return Err(bad("yield_n", yield_n, "> 0"));
                }
                if !(plastic_m_per_n > 0.0 && plastic_m_per_n < 0.01) {
                    return Err(bad("plastic_m_per_n", plastic_m_per_n, "0 < x < 0.01"));
                }
                if !(tolerance_m >= 0.0) {
                    return Err(bad("tolerance_m", tolerance_m, ">= 0"));
                }
            }
        }
        Ok(())
    }
}

fn one() -> f64 {
    1.0
}

/// The object's condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrity {
    Intact,
    /// Permanently deformed beyond tolerance.
    Deformed,
    Broken,
}

/// Damage state of one object.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DamageState {
    pub integrity: Integrity,
    /// 0 (pristine) .. 1 (at or past failure): the largest load so far over the failure
    /// load, or the dent over its tolerance.
    pub damage: f64,
    /// Compressive load now (N).
    pub load_n: f64,
    /// Largest compressive load so far (N).
    pub peak_load_n: f64,
    /// Permanent deformation (m), elastic-plastic objects only.
    pub residual_m: f64,
    /// When it failed (s).
    pub failed_at: Option<f64>,
    /// The compressive load when it failed (N).
    pub failure_load_n: Option<f64>,
    /// Why it failed.
    pub reason: Option<String>,
}

/// Tracks one object's damage; call [`DamageTracker::update`] after every step.
#[derive(Debug, Clone)]
pub struct DamageTracker {
    geom: usize,
    body: usize,
    model: DamageModel,
    state: DamageState,
    /// The geom's size as compiled.
    base_size: [f64; 3],
    /// Whether the object touched anything on the previous step.
    touching: bool,
    /// The object's velocity on the previous step (m/s).
    prev_vel: Vector3<f64>,
}

impl DamageTracker {
    /// Tracks the object geom `geom_name` with `model`.
    pub fn new(twin: &Twin, geom_name: &str, model: DamageModel) -> Result<Self> {
        model.validate()?;
        let geom = twin.id(MjtObjBase::mjOBJ_GEOM, geom_name)?;
        let body = twin.model().geom_bodyid()[geom] as usize;
        Ok(DamageTracker {
            geom,
            body,
            base_size: twin.model().geom_size()[geom],
            model,
            state: DamageState {
                integrity: Integrity::Intact,
                damage: 0.0,
                load_n: 0.0,
                peak_load_n: 0.0,
                residual_m: 0.0,
                failed_at: None,
                failure_load_n: None,
                reason: None,
            },
            touching: false,
            prev_vel: Vector3::zeros(),
        })
    }

    pub fn state(&self) -> &DamageState {
        &self.state
    }

    /// The damage model with this episode's drawn parameters.
    pub fn model(&self) -> &DamageModel {
        &self.model
    }

    /// Updates the damage from the twin's current contacts (call after each step).
    pub fn update(&mut self, twin: &mut Twin) {
        let (load, concentrated, normals) = self.compression(twin);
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
        }
    }

    /// Compressive load (N) on the object, whether a concentrated contact (anything
    /// but a fingertip pad or a static surface) takes part, and the contact normals.
    fn compression(&self, twin: &Twin) -> (f64, bool, Vec<Vector3<f64>>) {
        let data = twin.data();
        let m = twin.model();
        let mut sum_mag = 0.0;
        let mut net = Vector3::zeros();
        let mut concentrated = false;
        let mut normals = vec![];
        for (k, c) in data.contact().iter().enumerate() {
            let (g1, g2) = (c.geom1 as usize, c.geom2 as usize);
            if g1 != self.geom && g2 != self.geom {
                continue;
            }
            let other = if g1 == self.geom { g2 } else { g1 };
            let f = data.contact_force(k)[0];
            if !(f > 0.0) {
                continue;
            }
            // the normal points from geom1 to geom2; the force on geom2 is along it
            let n = Vector3::new(c.frame[0], c.frame[1], c.frame[2]);
            let on_object = if g2 == self.geom { n * f } else { -n * f };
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
}

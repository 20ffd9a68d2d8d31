//! The damage parameters ([`DamageModel`], a scenario object's `damage`), an object's
//! condition ([`Integrity`]) and its recorded state ([`DamageState`]). Spec side:
//! plain data, no twin.

use crate::error::{Result, SimError};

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
    /// A thin wall that gives under a pinch and keeps a dent (plastic jar), built as
    /// wall plates on spring-loaded radial slides round a rigid core: the wall's
    /// deflection is the plates' joint positions, its dent their spring reference. Needs a
    /// cylinder. See `docs/guide/twin.md#compliant-objects`.
    WallPlates {
        /// Plates round the wall (one every 360° / plates).
        #[serde(default = "wall_plates")]
        plates: usize,
        /// Each plate's spring (N/m) along the wall's inward normal.
        plate_n_per_m: f64,
        /// Each plate's damping (N·s/m).
        #[serde(default = "wall_damping")]
        damping_n_s_per_m: f64,
        /// Plate deflection (m) past which the wall creases and keeps a dent.
        onset_m: f64,
        /// Share of the deflection past `onset_m` that stays as a dent, in (0, 1].
        plastic_share: f64,
        /// Permanent dent (m) counted as damage.
        tolerance_m: f64,
    },
    /// A film-wrapped stack of wafers (packaged waffles) with two side plates on slides
    /// across its narrower width: the film's take-up, the wafers' stiffness, a crack that
    /// drops the force to a crumbling plateau, and a permanent set. Needs a box. See
    /// `docs/guide/twin.md#compliant-objects`.
    CrushablePack {
        /// Per-side travel (m) of the film and loose-fit take-up.
        takeup_m: f64,
        /// Per-side stiffness (N/m) during the take-up.
        takeup_n_per_m: f64,
        /// Per-side stiffness (N/m) of the wafers, elastic until the crack.
        n_per_m: f64,
        /// Plate force (N) at which the wafers crack (also the distributed contact load
        /// that cracks the pack if it is squeezed elsewhere).
        crack_n: f64,
        /// After the crack the plate force falls to this share of `crack_n`, in (0, 1].
        plateau_share: f64,
        /// Hardening (N/m) of the crumbling plateau.
        crumble_n_per_m: f64,
        /// Multiplier for concentrated loads (edges, jaws) on the core, in (0, 1].
        #[serde(default = "one")]
        concentrated_factor: f64,
        /// Each plate's damping (N·s/m).
        #[serde(default = "pack_damping")]
        damping_n_s_per_m: f64,
    },
    /// A wall that yields and keeps a dent (plastic jar), rigid in the hand: the dent
    /// follows the peak contact load.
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
            DamageModel::Crushable { crack_n, .. } | DamageModel::CrushablePack { crack_n, .. } => {
                *crack_n
            }
            DamageModel::WallPlates {
                plates,
                plate_n_per_m,
                onset_m,
                plastic_share,
                tolerance_m,
                ..
            } => {
                // an upper estimate: a pad's face bears on plates / 8 plates (3 of 24),
                // 19 N for the jar, what the probe measures on a jar turned by half a
                // plate; face-on the neighbours lag and a 1 mm dent comes at ≈ 14 N
                let bearing = (*plates as f64 / 8.0).max(1.0);
                bearing * plate_n_per_m * (onset_m + tolerance_m / plastic_share.max(1e-12))
            }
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
        let positive = |field: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(bad(field, v, "> 0"))
            }
        };
        let share = |field: &str, v: f64| {
            if v > 0.0 && v <= 1.0 {
                Ok(())
            } else {
                Err(bad(field, v, "0 < x <= 1"))
            }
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
            DamageModel::WallPlates {
                plates,
                plate_n_per_m,
                damping_n_s_per_m,
                onset_m,
                plastic_share,
                tolerance_m,
            } => {
                if !(8..=96).contains(&plates) {
                    return Err(bad("plates", plates as f64, "8 ..= 96"));
                }
                positive("plate_n_per_m", plate_n_per_m)?;
                positive("damping_n_s_per_m", damping_n_s_per_m)?;
                if !(onset_m > 0.0 && onset_m < PLATE_TRAVEL_M) {
                    return Err(bad("onset_m", onset_m, "0 < x < 0.006"));
                }
                share("plastic_share", plastic_share)?;
                if !(0.0..PLATE_TRAVEL_M).contains(&tolerance_m) {
                    return Err(bad("tolerance_m", tolerance_m, "0 <= x < 0.006"));
                }
            }
            DamageModel::CrushablePack {
                takeup_m,
                takeup_n_per_m,
                n_per_m,
                crack_n,
                plateau_share,
                crumble_n_per_m,
                concentrated_factor,
                damping_n_s_per_m,
            } => {
                if !(0.0..PACK_TRAVEL_M).contains(&takeup_m) {
                    return Err(bad("takeup_m", takeup_m, "0 <= x < 0.004"));
                }
                positive("takeup_n_per_m", takeup_n_per_m)?;
                positive("n_per_m", n_per_m)?;
                positive("crack_n", crack_n)?;
                share("plateau_share", plateau_share)?;
                if !(crumble_n_per_m >= 0.0 && crumble_n_per_m.is_finite()) {
                    return Err(bad("crumble_n_per_m", crumble_n_per_m, ">= 0"));
                }
                share("concentrated_factor", concentrated_factor)?;
                positive("damping_n_s_per_m", damping_n_s_per_m)?;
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
fn wall_plates() -> usize {
    24
}
fn wall_damping() -> f64 {
    10.0
}
fn pack_damping() -> f64 {
    30.0
}

/// Inward travel (m) of a jar's wall plate before it meets the core.
pub const PLATE_TRAVEL_M: f64 = 0.006;
/// Inward travel (m) of a waffle pack's side plate before it meets the core.
pub const PACK_TRAVEL_M: f64 = 0.004;

impl DamageModel {
    /// Whether the object is built of a core and spring-loaded plates (its deflection
    /// and damage are then joint state, see [`DamageState::deflection_m`]).
    pub fn is_compliant(&self) -> bool {
        matches!(
            self,
            DamageModel::WallPlates { .. } | DamageModel::CrushablePack { .. }
        )
    }
}

/// The object's condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrity {
    /// Undamaged, or damaged less than its failure threshold.
    Intact,
    /// Permanently deformed beyond tolerance.
    Deformed,
    /// Ruptured, cracked or crushed (a brittle or crushable object's failure).
    Broken,
}

/// Damage state of one object.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DamageState {
    /// The object's condition now.
    pub integrity: Integrity,
    /// 0 (pristine) .. 1 (at or past failure): the largest load so far over the failure
    /// load, or the dent over its tolerance.
    pub damage: f64,
    /// Compressive load now (N).
    pub load_n: f64,
    /// Largest compressive load so far (N).
    pub peak_load_n: f64,
    /// Permanent deformation (m): an elastic-plastic object's dent, a wall's deepest
    /// dent, a pack's largest permanent set.
    pub residual_m: f64,
    /// Largest plate deflection now (m), compliant objects only (0 for rigid ones).
    pub deflection_m: f64,
    /// When it failed (s).
    pub failed_at: Option<f64>,
    /// The compressive load when it failed (N).
    pub failure_load_n: Option<f64>,
    /// Why it failed.
    pub reason: Option<String>,
}

impl DamageState {
    /// A pristine object's state: intact, unloaded, undeformed.
    pub fn intact() -> Self {
        DamageState {
            integrity: Integrity::Intact,
            damage: 0.0,
            load_n: 0.0,
            peak_load_n: 0.0,
            residual_m: 0.0,
            deflection_m: 0.0,
            failed_at: None,
            failure_load_n: None,
            reason: None,
        }
    }
}

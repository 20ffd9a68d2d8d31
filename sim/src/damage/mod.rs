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
//!   largest load so far sets it), and the jar's geometry shrinks accordingly; rigid in
//!   the hand;
//! - [`DamageModel::WallPlates`] (the jar as scenarios/jar.toml builds it): a rigid core
//!   carries wall plates on spring-loaded radial slides, so the wall gives under a
//!   pinch; past a plate deflection `onset_m` the wall creases and `plastic_share` of the
//!   excess stays, moving that plate's spring reference in (the dent stays in the
//!   geometry, locally); deformed when the deepest dent exceeds `tolerance_m`;
//! - [`DamageModel::CrushablePack`] (the waffles as scenarios/waffles.toml builds them):
//!   two side plates on slides carry the film's take-up and the wafers' stiffness
//!   ([`pack_force`], applied before each step); a plate force of `crack_n` cracks the
//!   wafers, the force then drops to a crumbling plateau and unloading leaves a
//!   permanent set ([`pack_set`]); loads on the core itself (a fingertip on the top, a
//!   jaw) crack it as `Crushable` does.
//!
//! Files: `model` (the parameters and states, spec side: the scene imports it, it
//! never touches a twin), `tracker` ([`DamageTracker`] on a running twin).

pub mod model;
mod tracker;

pub use model::{DamageModel, DamageState, Integrity};
pub use tracker::{DamageTracker, pack_force, pack_set};

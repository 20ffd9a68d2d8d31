//! `bench`'s "compliant objects": what a deformable object costs per physics step. One
//! clean expert episode of the jar and of the waffle task with the scenario's
//! compliant object (wall plates, side plates) against the same episode with its rigid
//! counterpart (one primitive, the damage model it had before: the jar's
//! elastic-plastic dent at 25 N, the pack's 15 N crack), alternated over the rounds;
//! each variant's median and the median per-round ratio are reported.

use std::time::Instant;

use anyhow::Result;
use haptic_sim::damage::DamageModel;
use haptic_tasks::expert::{Fault, run_expert};
use haptic_tasks::scenario::Scenario;
use serde_json::json;

/// The rigid counterpart of a compliant damage model (the twin's models before the
/// compliant ones); other models are their own.
fn rigid(d: &DamageModel) -> DamageModel {
    match *d {
        DamageModel::WallPlates { tolerance_m, .. } => DamageModel::ElasticPlastic {
            yield_n: 25.0,
            plastic_m_per_n: 5e-5,
            tolerance_m,
        },
        DamageModel::CrushablePack {
            crack_n,
            concentrated_factor,
            ..
        } => DamageModel::Crushable {
            crack_n,
            concentrated_factor,
        },
        ref other => other.clone(),
    }
}

/// Times the jar and waffle experts with compliant and rigid objects over `rounds`.
pub fn compliant_cost(rounds: usize) -> Result<serde_json::Value> {
    let mut out = serde_json::Map::new();
    for task in ["jar", "waffles"] {
        let compliant = Scenario::resolve(task)?;
        let mut solid = compliant.clone();
        for o in &mut solid.objects {
            o.damage = o.damage.as_ref().map(rigid);
        }
        let seed = 1_000_000;
        let time = |s: &Scenario| -> Result<(f64, usize)> {
            let t0 = Instant::now();
            let o = run_expert(s, seed, Fault::None)?;
            Ok((t0.elapsed().as_secs_f64(), o.steps))
        };
        // one untimed run of each, then alternate
        time(&compliant)?;
        time(&solid)?;
        let (mut tc, mut tr, mut ratio, mut ticks) = (vec![], vec![], vec![], 0);
        for _ in 0..rounds.max(1) {
            let (c, n) = time(&compliant)?;
            let (r, _) = time(&solid)?;
            ticks = n;
            tc.push(c);
            tr.push(r);
            ratio.push(c / r);
        }
        let m = |v: Vec<f64>| haptic_common::stats::median(&v).unwrap_or(f64::NAN);
        let physics_steps = ticks as f64 * 20.0;
        let (c, r) = (m(tc), m(tr));
        out.insert(
            task.into(),
            json!({
                "compliant_episode_s": c,
                "rigid_episode_s": r,
                "compliant_us_per_physics_step": 1e6 * c / physics_steps,
                "rigid_us_per_physics_step": 1e6 * r / physics_steps,
                "compliant_over_rigid_time_ratio": m(ratio),
                "control_ticks": ticks,
            }),
        );
    }
    Ok(serde_json::Value::Object(out))
}

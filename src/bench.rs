//! `haptic-twin bench`: throughput of the assembled scene, measured in one run so the
//! figures are ratios on the same machine.

use std::time::Instant;

use anyhow::Result;
use haptic_sim::mujoco_rs::prelude::MjData;
use haptic_sim::{SceneSpec, Twin};
use serde_json::json;

/// A pose both arms hold during the measurement (servo radians).
const HOLD: [f64; 6] = [0.2, -0.6, 0.9, 0.6, 0.0, 0.5];

pub fn run(as_json: bool, seconds: f64) -> Result<()> {
    let spec = SceneSpec::paper();
    let mut twin = Twin::new(&spec)?;
    for side in twin.sides() {
        twin.set_targets(side, HOLD)?;
    }
    let steps = (seconds / twin.timestep()).round().max(1.0) as usize;

    // bare mj_step loop on the same compiled model, same controls
    let mut bare = MjData::new(twin.data().model_clone());
    bare.ctrl_mut().copy_from_slice(twin.data().ctrl());
    let t0 = Instant::now();
    for _ in 0..steps {
        bare.step();
    }
    let bare_s = t0.elapsed().as_secs_f64();

    let t0 = Instant::now();
    for _ in 0..steps {
        twin.step();
    }
    let twin_s = t0.elapsed().as_secs_f64();

    let bare_rate = steps as f64 / bare_s;
    let twin_rate = steps as f64 / twin_s;
    let report = json!({
        "steps": steps,
        "timestep_s": twin.timestep(),
        "bare_mj_step_steps_per_s": bare_rate,
        "twin_step_steps_per_s": twin_rate,
        "twin_over_bare_time_ratio": twin_s / bare_s,
        "realtime_factor_twin": twin_rate * twin.timestep(),
    });
    if as_json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("physics, {steps} steps of {:.4} s:", twin.timestep());
        println!("  bare mj_step     {bare_rate:>10.0} steps/s");
        println!("  twin step        {twin_rate:>10.0} steps/s");
        println!("  time ratio twin/bare {:.3}", twin_s / bare_s);
        println!("  real-time factor {:.1}x", twin_rate * twin.timestep());
    }
    Ok(())
}

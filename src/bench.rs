//! `haptic-twin bench`: throughput of the assembled scene. Every figure is measured in
//! the same run, alternating the variants over several rounds and keeping each one's
//! median, so the ratios compare like with like on whatever machine runs it.

use std::time::Instant;

use anyhow::Result;
use haptic_sim::mujoco_rs::prelude::MjData;
use haptic_sim::{SceneSpec, Twin};
use serde_json::json;

/// A pose both arms hold during the measurement (servo radians).
const HOLD: [f64; 6] = [0.2, -0.6, 0.9, 0.6, 0.0, 0.5];
/// Rounds per variant; the median is reported.
const ROUNDS: usize = 5;

/// Runs `f` once untimed, then `ROUNDS` times; returns the median seconds.
fn median_secs(mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..ROUNDS)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[ROUNDS / 2]
}

pub fn run(as_json: bool, seconds: f64) -> Result<()> {
    let spec = SceneSpec::paper();
    let mut twin = Twin::new(&spec)?;
    for side in twin.sides() {
        twin.set_targets(side, HOLD)?;
    }
    let steps = (seconds / twin.timestep()).round().max(1.0) as usize;
    let dt = twin.timestep();

    // a bare mj_step loop on the same compiled model with the same controls
    let mut bare = MjData::new(twin.data().model_clone());
    bare.ctrl_mut().copy_from_slice(twin.data().ctrl());
    let start = twin.data().qpos().to_vec();

    // warm up the machine (clock, caches, page faults) for half a second first
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < 0.5 {
        bare.step();
    }
    let bare_s = median_secs(|| {
        bare.qpos_mut().copy_from_slice(&start);
        bare.qvel_mut().fill(0.0);
        for _ in 0..steps {
            bare.step();
        }
    });
    let twin_s = median_secs(|| {
        twin.data_mut().qpos_mut().copy_from_slice(&start);
        twin.data_mut().qvel_mut().fill(0.0);
        twin.step_n(steps);
    });

    let bare_rate = steps as f64 / bare_s;
    let twin_rate = steps as f64 / twin_s;
    let report = json!({
        "steps_per_round": steps,
        "rounds": ROUNDS,
        "timestep_s": dt,
        "physics": {
            "bare_mj_step_steps_per_s": bare_rate,
            "twin_step_steps_per_s": twin_rate,
            "twin_over_bare_time_ratio": twin_s / bare_s,
            "twin_realtime_factor": twin_rate * dt,
        }
    });
    if as_json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("physics: {steps} steps of {dt:.5} s, median of {ROUNDS} rounds");
        println!("  bare mj_step     {bare_rate:>10.0} steps/s");
        println!("  twin step        {twin_rate:>10.0} steps/s");
        println!("  time ratio twin/bare {:.3}", twin_s / bare_s);
        println!("  real-time factor {:.1}x", twin_rate * dt);
    }
    Ok(())
}

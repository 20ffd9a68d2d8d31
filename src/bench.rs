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
const ROUNDS: usize = 9;

/// Times `a` and `b` alternately over `ROUNDS` rounds (after one untimed run of each):
/// returns their median seconds and the median of the per-round ratios b / a, which
/// cancels most of the machine's drift between rounds.
fn paired_secs(mut a: impl FnMut(), mut b: impl FnMut()) -> (f64, f64, f64) {
    a();
    b();
    let (mut ta, mut tb, mut ratio) = (vec![], vec![], vec![]);
    for _ in 0..ROUNDS {
        let t0 = Instant::now();
        a();
        let sa = t0.elapsed().as_secs_f64();
        let t0 = Instant::now();
        b();
        let sb = t0.elapsed().as_secs_f64();
        ta.push(sa);
        tb.push(sb);
        ratio.push(sb / sa);
    }
    (median(ta), median(tb), median(ratio))
}

/// The median of timings (NaN for none).
pub fn median(v: Vec<f64>) -> f64 {
    haptic_common::stats::median(&v).unwrap_or(f64::NAN)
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
    let (bare_s, twin_s, twin_ratio) = paired_secs(
        || {
            bare.qpos_mut().copy_from_slice(&start);
            bare.qvel_mut().fill(0.0);
            for _ in 0..steps {
                bare.step();
            }
        },
        || {
            twin.data_mut().qpos_mut().copy_from_slice(&start);
            twin.data_mut().qvel_mut().fill(0.0);
            twin.step_n(steps);
        },
    );

    let bare_rate = steps as f64 / bare_s;
    let twin_rate = steps as f64 / twin_s;
    let pads = pads_on_off(seconds)?;
    let rerun = crate::bench_rerun::rerun_overhead(crate::bench_rerun::rounds_for(seconds))?;
    let objects = crate::bench_objects::compliant_cost(crate::bench_rerun::rounds_for(seconds))?;
    let report = json!({
        "steps_per_round": steps,
        "rounds": ROUNDS,
        "timestep_s": dt,
        "physics": {
            "bare_mj_step_steps_per_s": bare_rate,
            "twin_step_steps_per_s": twin_rate,
            "twin_over_bare_time_ratio": twin_ratio,
            "twin_realtime_factor": twin_rate * dt,
        },
        "tactile": pads,
        "rerun_logging": rerun,
        "compliant_objects": objects,
    });
    if as_json {
        say!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        say!("physics: {steps} steps of {dt:.5} s, median of {ROUNDS} rounds");
        say!("  bare mj_step     {bare_rate:>10.0} steps/s");
        say!("  twin step        {twin_rate:>10.0} steps/s");
        say!("  time ratio twin/bare {twin_ratio:.3}");
        say!("  real-time factor {:.1}x", twin_rate * dt);
        say!("tactile pads, right gripper squeezing a box (120 Hz sampling):");
        say!(
            "  pads off         {:>10.0} steps/s",
            pads["pads_off_steps_per_s"].as_f64().unwrap_or(0.0)
        );
        say!(
            "  pads on          {:>10.0} steps/s",
            pads["pads_on_steps_per_s"].as_f64().unwrap_or(0.0)
        );
        say!(
            "  time ratio on/off {:.3} (gripper open, no contact: {:.3})",
            pads["on_over_off_time_ratio"].as_f64().unwrap_or(0.0),
            pads["open_gripper_on_over_off_time_ratio"]
                .as_f64()
                .unwrap_or(0.0)
        );
        match report["rerun_logging"]["with_over_without_time_ratio"].as_f64() {
            Some(r) => say!(
                "rerun logging overhead, jar expert rollout to an .rrd file (no cameras): time ratio with/without {r:.3} ({:.2} s vs {:.2} s, {} bytes)",
                report["rerun_logging"]["rollout_with_rerun_file_s"]
                    .as_f64()
                    .unwrap_or(0.0),
                report["rerun_logging"]["rollout_s"].as_f64().unwrap_or(0.0),
                report["rerun_logging"]["rrd_bytes"]
            ),
            None => say!("rerun logging overhead: skipped (built without the `rerun` feature)"),
        }
        say!(
            "compliant objects, one clean expert episode (20 physics steps a tick) against its rigid counterpart:"
        );
        for task in ["jar", "waffles"] {
            let o = &report["compliant_objects"][task];
            let f = |k: &str| o[k].as_f64().unwrap_or(f64::NAN);
            say!(
                "  {task:<8} compliant {:>6.1} us/step, rigid {:>6.1} us/step: time ratio {:.3}",
                f("compliant_us_per_physics_step"),
                f("rigid_us_per_physics_step"),
                f("compliant_over_rigid_time_ratio")
            );
        }
    }
    Ok(())
}

/// Twin stepping with the pads' sensors and 120 Hz sampling on vs a scene without
/// them: with the right gripper squeezing a box, so that both skins are loaded at
/// every sample (the worst case), and with the gripper open (free motion).
fn pads_on_off(seconds: f64) -> Result<serde_json::Value> {
    let mut squeeze = pads_on_off_case(seconds, 0.6)?;
    let open = pads_on_off_case(seconds, 1.8)?;
    squeeze["open_gripper_on_over_off_time_ratio"] = open["on_over_off_time_ratio"].clone();
    Ok(squeeze)
}

/// One on/off comparison with the gripper commanded to `grip` (servo rad; contact
/// with the box at 0.8).
fn pads_on_off_case(seconds: f64, grip: f64) -> Result<serde_json::Value> {
    use haptic_sim::tactile::{TactileArray, TactileConfig};
    use haptic_sim::{ObjectSpec, Shape, Side};
    let build = |tactile: bool| -> Result<Twin> {
        let mut spec = SceneSpec::paper();
        spec.gravity = [0.0; 3];
        spec.tactile = tactile;
        let probe = Twin::new(&spec)?;
        let (tool, _) = probe.tool_pose(Side::Right)?;
        let spec = spec.with_objects(vec![ObjectSpec {
            name: "box".into(),
            shape: Shape::Box {
                size: [0.03, 0.04, 0.03],
            },
            mass: 0.05,
            pos: tool,
            yaw: 0.0,
            friction: 0.8,
            rolling_friction: 1e-4,
            rgba: [0.2, 0.5, 0.9, 1.0],
            fixed: false,
            damage: None,
            surface: None,
            look: Default::default(),
            reference: None,
        }]);
        let mut twin = Twin::new(&spec)?;
        let mut q = twin.joint_positions(Side::Right)?;
        q[5] = 0.045;
        twin.set_joint_positions(Side::Right, q)?;
        let mut t = twin.targets(Side::Right)?;
        t[5] = grip;
        twin.set_targets(Side::Right, t)?;
        twin.step_n(600);
        twin.check_stable()?;
        Ok(twin)
    };
    let mut off = build(false)?;
    let mut on = build(true)?;
    let mut tactile = TactileArray::new(&on, TactileConfig::default())?;
    let steps = (seconds / off.timestep()).round().max(1.0) as usize;
    let (s_off, s_on) = (off.data().qpos().to_vec(), on.data().qpos().to_vec());
    let mut frames = 0usize;
    let (off_s, on_s, ratio) = paired_secs(
        || {
            off.data_mut().qpos_mut().copy_from_slice(&s_off);
            for _ in 0..steps {
                off.step();
            }
        },
        || {
            on.data_mut().qpos_mut().copy_from_slice(&s_on);
            for _ in 0..steps {
                frames += tactile.step(&mut on).len();
            }
        },
    );
    Ok(json!({
        "pads_off_steps_per_s": steps as f64 / off_s,
        "pads_on_steps_per_s": steps as f64 / on_s,
        "on_over_off_time_ratio": ratio,
        "frames_sampled": frames,
    }))
}

//! The scripted expert: reach, grasp with a regulated force, lift, carry, place,
//! release, on the twin's own kinematics (inverse kinematics on MuJoCo's Jacobians)
//! and the pads' solved normal forces.
//!
//! Fault settings make the paper's faulty episodes:
//! - `over-squeeze`: after contact the gripper keeps closing to its limit (the servo's
//!   58.8 N), well past the object's strength;
//! - `under-grip`: the grip is regulated to a twentieth of the expert's force, too
//!   little to hold the object against gravity, so it slips or drops on the lift.
//!
//! This module holds the plan (the phases of [`run_expert_perturbed`]) and the
//! motion's tuning; its parts are the faults and execution noise (`fault`), the
//! per-tick motion helpers (`motion`) and the left arm's lid opening (`lid`). It
//! drives an [`Episode`] and touches the twin through it.

mod fault;
mod lid;
mod motion;

use haptic_sim::mujoco_rs::prelude::MjtObjBase;
use haptic_sim::{Shape, Side};

use haptic_dataset::record::{EpisodeRecord, Outcome};

use crate::episode::{Episode, ExecNoise, RecordOptions, TickHook};
use crate::error::Result;
use crate::grasp::GraspWatch;
use crate::scenario::{Approach, Scenario};

use fault::{Excursion, ExcursionStage};
pub use fault::{ExecNoiseSpec, Fault};
use lid::open_lid;
use motion::{Run, closing_axis, side_approach};

pub use crate::episode::LEFT_HOME;

/// Downward tilt of the side approach (rad).
const SIDE_TILT: f64 = 0.7;

/// Cartesian speed of the tool (m/s).
const SPEED: f64 = 0.12;
/// Speed of the last centimetres of a set-down (m/s). Placing is a fast transport then
/// a slow homing-in (Woodworth's two-component account of aimed movements). At the
/// transport speed the servo-tracked arm lags its targets by a few millimetres and
/// overshoots at the stop: the held jar touched the box floor tilted and bounced
/// between the pads (a one-frame swing from 11 / 11 N to 23 / 7 N), which the tactile
/// slip rule rightly read as slip. A quarter of the transport speed sets it down
/// without that jolt. (A slow lift-off too was tried and left out: it made the
/// under-grip slips so gentle that the slip rule missed most of them.)
const CONTACT_SPEED: f64 = 0.03;
/// Height of the slow set-down (m).
const CONTACT_M: f64 = 0.015;
/// The approach ends when the palm (the gripper body's rail behind the fingers) comes
/// this close to the object (m), as a hand stops before its palm meets what it grasps.
/// At full depth the 40-degree side approach drove the rail's upper edge 2.4 mm into
/// the jar (its radius, 32.5 mm, reaches past the rail's 40 mm set-back once tilted):
/// 28 N pressing the jar into the table before the pads closed, one pad then loaded
/// to 38 N against the other's 4 N. The arm's lag behind its targets adds a millimetre
/// or two after the stop.
const PALM_CLEARANCE_M: f64 = 0.004;
/// Servo closing step per control tick while seeking the grip force (rad).
const CLOSE_STEP: f64 = 0.004;

/// Runs the scripted expert on `scenario` for `seed`, with an optional fault.
pub fn run_expert(scenario: &Scenario, seed: u64, fault: Fault) -> Result<Outcome> {
    Ok(run_expert_recorded(scenario, seed, fault, None)?.0)
}

/// [`run_expert`], recording every control tick when `record` is given (the record
/// is empty otherwise).
pub fn run_expert_recorded(
    scenario: &Scenario,
    seed: u64,
    fault: Fault,
    record: Option<RecordOptions>,
) -> Result<(Outcome, EpisodeRecord)> {
    run_expert_hooked(scenario, seed, fault, record, None)
}

/// [`run_expert_recorded`] with a look at the twin at every tick (see [`TickHook`]).
pub fn run_expert_hooked(
    scenario: &Scenario,
    seed: u64,
    fault: Fault,
    record: Option<RecordOptions>,
    hook: Option<TickHook>,
) -> Result<(Outcome, EpisodeRecord)> {
    run_expert_perturbed(scenario, seed, fault, record, hook, ExecNoiseSpec::OFF)
}

/// [`run_expert_hooked`] with the servos sent the expert's targets plus execution
/// noise while the record keeps the expert's targets (DART; see
/// [`crate::episode::ExecNoise`]). The noise is drawn from the episode's seed.
pub fn run_expert_perturbed(
    scenario: &Scenario,
    seed: u64,
    fault: Fault,
    record: Option<RecordOptions>,
    hook: Option<TickHook>,
    noise: ExecNoiseSpec,
) -> Result<(Outcome, EpisodeRecord)> {
    let (outcome, record, _) = run_plan(scenario, seed, fault, record, hook, noise, false)?;
    Ok((outcome, record))
}

/// [`run_expert`] with the servo targets each tick ran with (left 6 then right 6,
/// servo radians, one row per tick): replayed through a policy's loop they drive the
/// same episode (`haptic_eval::runner::ClosedLoop::step_servo`). With `record`,
/// also the episode's frames as a dataset would hold them.
pub fn run_expert_targets(
    scenario: &Scenario,
    seed: u64,
    fault: Fault,
    record: Option<RecordOptions>,
) -> Result<(Outcome, EpisodeRecord, Vec<[f64; 12]>)> {
    run_plan(
        scenario,
        seed,
        fault,
        record,
        None,
        ExecNoiseSpec::OFF,
        true,
    )
}

/// The expert's plan (see the module documentation), logging the targets sent when
/// `log` is set.
fn run_plan(
    scenario: &Scenario,
    seed: u64,
    fault: Fault,
    record: Option<RecordOptions>,
    hook: Option<TickHook>,
    noise: ExecNoiseSpec,
    log: bool,
) -> Result<(Outcome, EpisodeRecord, Vec<[f64; 12]>)> {
    let fault = fault.for_seed(seed);
    let mut ep = Episode::new(scenario, seed)?;
    if log {
        ep.log_targets();
    }
    let noisy = noise.sigma_deg > 0.0;
    if noisy {
        ep.set_exec_noise(ExecNoise::new(
            noise.sigma_deg.to_radians(),
            noise.tau_s,
            seed,
        ));
    }
    if let Some(opts) = record {
        ep.record(opts)?;
    }
    if let Some(h) = hook {
        ep.set_tick_hook(h);
    }
    let obj = ep.task_object().clone();
    let exp = scenario.expert.clone();
    let (base, _) = ep.twin.base_pose(Side::Right)?;
    let open = ep.twin.target_ranges(Side::Right)?[5][1];
    let approach = match exp.approach {
        Approach::Side => side_approach(base, obj.pos),
        Approach::Top => [0.0, 0.0, -1.0],
    };
    let closing = closing_axis(&obj.shape, obj.yaw, approach);
    let force_goal = match fault {
        Fault::UnderGrip => exp.grip_force_n / 20.0,
        _ => exp.grip_force_n,
    };
    let q0 = ep.twin.joint_positions(Side::Right)?;
    let mut run = Run {
        ep,
        q: [q0[0], q0[1], q0[2], q0[3], q0[4]],
        grip: open,
        open,
        approach,
        closing,
        force_goal,
        fault,
        watch: GraspWatch::default(),
        side_base: (exp.approach == Approach::Side).then_some(base),
        aimed: None,
        noisy,
        excursion: None,
    };
    let grasp = [obj.pos[0], obj.pos[1], exp.grasp_height_m];
    // open to the object's width plus the scenario's margin a side
    let half_width = match &obj.shape {
        Shape::Box { size } => 0.5 * size[0].min(size[1]),
        Shape::Cylinder { radius, .. } | Shape::Capsule { radius, .. } => *radius,
        Shape::Sphere { radius } => *radius,
        Shape::Ellipsoid { radii } => radii[0].max(radii[1]),
    };
    run.grip = ((half_width + exp.open_margin_m) / haptic_sim::robot::PINION_RADIUS).min(open);
    let standoff = match exp.approach {
        Approach::Side => 0.07,
        Approach::Top => 0.04,
    };
    let pre = [0, 1, 2].map(|i| grasp[i] - standoff * approach[i]);

    // the bimanual egg task: the left arm opens the carton first
    if let Some(carton) = scenario.task.lid.clone() {
        open_lid(&mut run, scenario, &carton)?;
    }
    // reach: first to the pre-grasp, then straight in
    run.phase("reach");
    run.move_joints_to(pre)?;
    run.phase("approach");
    let rail = run
        .ep
        .twin
        .id(MjtObjBase::mjOBJ_GEOM, "right_gripper_rail")?;
    let object = run.ep.twin.id(MjtObjBase::mjOBJ_GEOM, &obj.name)?;
    let object = run
        .ep
        .twin
        .object_geoms(run.ep.twin.model().geom_bodyid()[object] as usize);
    run.move_at(grasp, false, SPEED, Some((rail, &object)))?;
    // grasp: close until the pads carry the force goal (or the fault's squeeze)
    run.phase("grasp");
    let mut settled = 0;
    for _ in 0..(3.0 * scenario.control_hz) as usize {
        run.regulate();
        run.tick()?;
        let f = run.ep.grip_force();
        if f >= 0.9 * run.force_goal && f <= 1.3 * run.force_goal {
            settled += 1;
        }
        if settled >= 8 || (fault == Fault::OverSqueeze && run.grip <= 0.0) {
            break;
        }
    }
    let tool = run.tool()?;
    let o = run.ep.object_pos(&obj.name)?;
    let debug = std::env::var_os("HAPTIC_TWIN_DEBUG_EXPERT").is_some();
    if debug {
        eprintln!(
            "grasp: tool {tool:?} object {o:?} grip cmd {:.3} force {:.2} N",
            run.grip,
            run.ep.grip_force()
        );
    }
    run.watch.hold(&run.ep)?;
    // lift, carry, lower, from where the approach stopped (short of the grasp point
    // where the palm would meet the object); the object, not the tool, goes to the
    // target's centre
    let grasp = [tool[0], tool[1], grasp[2]];
    let held = [tool[0] - o[0], tool[1] - o[1]];
    let lifted = [grasp[0], grasp[1], grasp[2] + exp.lift_m];
    run.phase("lift");
    run.move_to(lifted, true)?;
    let centre = scenario.task.target_centre;
    let t = [centre[0] + held[0], centre[1] + held[1]];
    run.phase("carry");
    if noise.grip_excursions && fault == Fault::None {
        let mut rng = haptic_common::SeededRng::new_mixed(seed ^ 0x6E1F_EC05_0000_0013);
        let limit = run
            .ep
            .damage
            .iter()
            .find(|(n, _)| *n == obj.name)
            .map_or(f64::INFINITY, |(_, d)| d.model().damaging_load_n());
        let k = 1.5 + 1.5 * rng.uniform_nonzero();
        run.excursion = Some(Excursion {
            delay: (rng.uniform_nonzero() * 10.0) as usize,
            peak_n: (k * run.force_goal).min(0.7 * limit),
            offset: 0.0,
            stage: ExcursionStage::Rising,
        });
    }
    run.move_to([t[0], t[1], lifted[2]], true)?;
    run.phase("place");
    let release_z = grasp[2] + 0.004;
    run.move_to([t[0], t[1], release_z + CONTACT_M], true)?;
    run.move_at([t[0], t[1], release_z], true, CONTACT_SPEED, None)?;
    if debug {
        eprintln!(
            "placed: tool {:?} object {:?} force {:.2} N slip {} drop {}",
            run.tool()?,
            run.ep.object_pos(&obj.name)?,
            run.ep.grip_force(),
            run.watch.slip,
            run.watch.drop
        );
    }
    // release and retreat
    run.phase("release");
    run.watch.release();
    run.excursion = None;
    run.ep.set_grip_offset(0.0);
    run.grip = run.open;
    for _ in 0..12 {
        run.tick()?;
    }
    let here = run.tool()?;
    let away = match exp.approach {
        Approach::Side => [0, 1, 2].map(|i| here[i] - standoff * run.approach[i]),
        Approach::Top => [here[0], here[1], here[2] + 0.04],
    };
    run.move_to(away, false)?;
    for _ in 0..15 {
        run.tick()?;
    }
    let outcome = run.ep.judge(run.watch.drop, run.watch.slip)?;
    let targets = run.ep.take_target_log();
    Ok((outcome, run.ep.take_record(), targets))
}

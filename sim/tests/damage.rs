//! Damage physics on the real gripper: a quasi-static squeeze between the fingertip
//! pads breaks an egg at its strength, dents a jar more the harder it is squeezed past
//! yield, and cracks waffles only above their threshold; a drop cracks an egg.

use haptic_sim::damage::{DamageModel, DamageState, DamageTracker, Integrity};
use haptic_sim::kinematics::ToolTarget;
use haptic_sim::{ObjectSpec, SceneSpec, Shape, Side, Twin};

/// The egg of `scenarios/egg.toml`: 36 N, the middle of the cited 27-45 N.
const EGG: DamageModel = DamageModel::Brittle {
    strength_n: 36.0,
    concentrated_factor: 0.5,
    impact_speed_m_s: 1.0,
};

fn object(name: &str, shape: Shape, mass: f64, pos: [f64; 3]) -> ObjectSpec {
    ObjectSpec {
        name: name.into(),
        shape,
        mass,
        pos,
        yaw: 0.0,
        friction: 0.8,
        rolling_friction: 1e-4,
        rgba: [0.9, 0.9, 0.8, 1.0],
        fixed: false,
        damage: None,
        surface: None,
        look: Default::default(),
        reference: None,
    }
}

/// Floats `shape` (upright) between the open fingers of a top-down grasp that closes
/// along world y (no gravity) and closes the gripper slowly to the servo angle `until`,
/// updating the damage every step. Returns the final state and the compressive load at
/// each step.
fn squeeze(
    shape: Shape,
    model: DamageModel,
    until: f64,
) -> haptic_sim::Result<(DamageState, Vec<f64>)> {
    let mut spec = SceneSpec::paper();
    // the damage models are checked over the servo's whole force range, past
    // LeRobot's 50 % torque limit
    for arm in &mut spec.arms {
        arm.gripper_torque_limit = 1.0;
    }
    spec.gravity = [0.0; 3];
    let probe = Twin::new(&spec)?;
    let tool = [0.25, -0.15, 0.06];
    let target = ToolTarget {
        pos: tool,
        approach: Some([0.0, 0.0, -1.0]),
        closing: Some([0.0, 1.0, 0.0]),
    };
    let ik = probe.solve_ik(Side::Right, &target, None)?;
    let mut twin = Twin::new(&spec.with_objects(vec![object("thing", shape, 0.06, tool)]))?;
    let q = [ik.q[0], ik.q[1], ik.q[2], ik.q[3], ik.q[4], 0.045];
    twin.set_joint_positions(Side::Right, q)?;
    let mut tracker = DamageTracker::new(&twin, "thing", model)?;
    let mut t = twin.targets(Side::Right)?;
    let start = t[5];
    let n = 3000; // 5 s: quasi-static
    let mut loads = vec![];
    for k in 1..=n {
        t[5] = start + (until - start) * k as f64 / n as f64;
        twin.set_targets(Side::Right, t)?;
        twin.step();
        tracker.update(&mut twin);
        loads.push(tracker.state().load_n);
    }
    twin.step_n(300);
    tracker.update(&mut twin);
    twin.check_stable()?;
    Ok((tracker.state().clone(), loads))
}

fn egg_shape() -> Shape {
    Shape::Ellipsoid {
        radii: [0.022, 0.022, 0.029],
    }
}

#[test]
fn egg_breaks_at_its_strength_under_a_quasi_static_squeeze() {
    let (s, loads) = squeeze(egg_shape(), EGG, 0.0).unwrap();
    assert_eq!(s.integrity, Integrity::Broken, "{s:?}");
    // the load when it broke is the strength, inside the cited 27-45 N range
    let at_break = s.failure_load_n.unwrap();
    assert!(
        (27.0..=45.0).contains(&at_break),
        "broke at {at_break:.1} N"
    );
    assert!(
        (at_break - 36.0).abs() < 3.0,
        "broke at {at_break:.1} N, strength 36 N"
    );
    assert!(s.reason.as_deref().unwrap_or("").contains("crushed"));
    // the load grew smoothly through the squeeze (no impact spike)
    let first = loads.iter().position(|l| *l > 1.0).unwrap();
    assert!(
        loads[first] < 5.0,
        "contact began with a {:.1} N spike",
        loads[first]
    );
}

#[test]
fn a_gentle_squeeze_leaves_the_egg_intact() {
    // 0.06 rad past contact: well under the egg's strength
    let contact = 0.022 / haptic_sim::robot::PINION_RADIUS;
    let (s, _) = squeeze(egg_shape(), EGG, contact - 0.06).unwrap();
    assert_eq!(s.integrity, Integrity::Intact, "{s:?}");
    assert!(
        s.peak_load_n > 8.0 && s.peak_load_n < 36.0,
        "peak {:.1} N",
        s.peak_load_n
    );
    assert!(s.damage > 0.2 && s.damage < 1.0);
}

#[test]
fn jar_dent_grows_with_squeeze_force_beyond_yield() {
    let jar = DamageModel::ElasticPlastic {
        yield_n: 20.0,
        plastic_m_per_n: 5e-5,
        tolerance_m: 0.0005,
    };
    let shape = Shape::Cylinder {
        radius: 0.02,
        height: 0.05,
    };
    let contact = 0.02 / haptic_sim::robot::PINION_RADIUS;
    let mut dents = vec![];
    for past in [0.01, 0.05, 0.1, 0.2] {
        let (s, _) = squeeze(shape.clone(), jar.clone(), contact - past).unwrap();
        dents.push((s.peak_load_n, s.residual_m, s.integrity));
    }
    eprintln!("(peak N, residual m, state): {dents:?}");
    assert!(
        dents[0].0 < 20.0 && dents[0].1 == 0.0,
        "below yield must spring back: {:?}",
        dents[0]
    );
    for w in dents.windows(2) {
        assert!(w[1].0 > w[0].0, "loads must grow: {dents:?}");
        assert!(w[1].1 >= w[0].1, "dent must grow with load: {dents:?}");
    }
    let last = dents.last().unwrap();
    assert!(last.1 > 0.0 && last.2 == Integrity::Deformed, "{last:?}");
    // residual = (peak - yield) * compliance
    assert!((last.1 - (last.0 - 20.0) * 5e-5).abs() < 1e-9);
}

#[test]
fn waffles_survive_a_gentle_grasp_and_crack_above_threshold() {
    let waffle = DamageModel::Crushable {
        crack_n: 15.0,
        concentrated_factor: 0.5,
    };
    let shape = Shape::Box {
        size: [0.02, 0.04, 0.03],
    };
    let contact = 0.02 / haptic_sim::robot::PINION_RADIUS;
    let (gentle, _) = squeeze(shape.clone(), waffle.clone(), contact - 0.01).unwrap();
    assert_eq!(gentle.integrity, Integrity::Intact, "{gentle:?}");
    assert!(gentle.peak_load_n > 1.0 && gentle.peak_load_n < 15.0);
    let (hard, _) = squeeze(shape, waffle, contact - 0.06).unwrap();
    assert_eq!(hard.integrity, Integrity::Broken, "{hard:?}");
    assert!(hard.peak_load_n >= 15.0);
}

#[test]
fn a_drop_cracks_the_egg_and_a_gentle_set_down_does_not() {
    for (height, breaks) in [(0.15, true), (0.002, false)] {
        let spec = SceneSpec::paper().with_objects(vec![object(
            "egg",
            egg_shape(),
            0.058,
            [0.3, 0.0, 0.029 + height],
        )]);
        let mut twin = Twin::new(&spec).unwrap();
        let mut tracker = DamageTracker::new(&twin, "egg", EGG).unwrap();
        for _ in 0..600 {
            twin.step();
            tracker.update(&mut twin);
        }
        let s = tracker.state();
        assert_eq!(
            s.integrity == Integrity::Broken,
            breaks,
            "drop from {height} m: {s:?}"
        );
        if breaks {
            assert!(s.reason.as_deref().unwrap().contains("impact"));
        }
        // resting on the table is not compression
        assert!(s.load_n < 0.1, "resting load {}", s.load_n);
    }
}

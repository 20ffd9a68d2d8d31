//! The compliant objects on the squeeze rig (`haptic_sim::squeeze`): the jar's wall
//! gives at the sourced 2-5 N/mm across, springs back below its crease onset and keeps
//! a dent past it, denting past tolerance inside LeRobot's gripper limit; the waffle
//! pack cracks at its crack load after a sourced deflection, its force drops and it
//! keeps a set; the egg stays rigid and breaks at its strength. The pack's force law
//! is checked on its own.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use haptic_sim::damage::{DamageModel, Integrity, pack_force, pack_set};
use haptic_sim::squeeze::{SqueezeOptions, squeeze};
use haptic_sim::{ObjectSpec, Shape};

/// 0.45 mm a finger: one unit of LeRobot's 0..100 gripper scale on the twin's gripper.
const UNIT_M: f64 = 0.00045;

fn object(name: &str, shape: Shape, mass: f64, damage: DamageModel) -> ObjectSpec {
    ObjectSpec {
        name: name.into(),
        shape,
        mass,
        pos: [0.0; 3],
        yaw: 0.0,
        friction: 0.8,
        rolling_friction: 1e-4,
        rgba: [0.9, 0.5, 0.1, 1.0],
        fixed: false,
        damage: Some(damage),
        surface: None,
        look: Default::default(),
        reference: None,
    }
}

/// The jar of scenarios/jar.toml.
fn jar() -> ObjectSpec {
    object(
        "jar",
        Shape::Cylinder {
            radius: 0.0325,
            height: 0.08,
        },
        0.35,
        DamageModel::WallPlates {
            plates: 24,
            plate_n_per_m: 2000.0,
            damping_n_s_per_m: 10.0,
            onset_m: 0.0015,
            plastic_share: 0.6,
            tolerance_m: 0.001,
        },
    )
}

const PACK: DamageModel = DamageModel::CrushablePack {
    takeup_m: 0.0005,
    takeup_n_per_m: 2000.0,
    n_per_m: 20000.0,
    crack_n: 15.0,
    plateau_share: 0.55,
    crumble_n_per_m: 3000.0,
    concentrated_factor: 0.5,
    damping_n_s_per_m: 30.0,
};

fn waffles() -> ObjectSpec {
    object(
        "waffles",
        Shape::Box {
            size: [0.11, 0.055, 0.025],
        },
        0.1,
        PACK,
    )
}

/// The loading force at the first sample past `mm` of deflection across.
fn force_at(sq: &haptic_sim::squeeze::Squeeze, mm: f64) -> f64 {
    sq.samples
        .iter()
        .find(|s| !s.unloading && s.deflection_m * 1e3 >= mm)
        .unwrap()
        .force_n
}

#[test]
fn the_jar_wall_gives_at_the_sourced_stiffness_and_dents_inside_the_gripper_limit() {
    let sq = squeeze(&jar(), &SqueezeOptions::default(), UNIT_M).unwrap();
    // the sourced estimate: 3 N/mm across in the first millimetres, range 2-5
    let k = (force_at(&sq, 2.0) - force_at(&sq, 0.5)) / 1.5;
    assert!((2.0..=5.0).contains(&k), "{k:.2} N/mm across");
    let f = sq.failure.expect("a 40 N squeeze must dent the jar");
    let at = &sq.samples[f];
    assert_eq!(at.integrity, Integrity::Deformed);
    // past tolerance between 10 N and LeRobot's 29.4 N limit (the estimate: 14-20 N)
    assert!(
        at.force_n > 10.0 && at.force_n < 29.4,
        "dented at {:.1} N",
        at.force_n
    );
    // the dent stays after the fingers open
    assert!(sq.state.residual_m > 0.001, "{:?}", sq.state);
    let w = sq.window(0.35, 1.2).unwrap();
    let units = w.width_m().unwrap() / UNIT_M;
    assert!(units > 4.0, "grip window {units:.1} units");
}

#[test]
fn the_jar_springs_back_below_its_crease_onset() {
    let opts = SqueezeOptions {
        max_force_n: 7.0,
        ..SqueezeOptions::default()
    };
    let sq = squeeze(&jar(), &opts, UNIT_M).unwrap();
    assert!(sq.failure.is_none());
    assert_eq!(sq.state.residual_m, 0.0, "{:?}", sq.state);
    // it did give: millimetres, not the rigid cylinder's hundredths
    let deepest = sq
        .samples
        .iter()
        .map(|s| s.deflection_m)
        .fold(0.0, f64::max);
    assert!(deepest > 0.0015, "{:.2} mm", deepest * 1e3);
}

#[test]
fn a_jar_turned_by_half_a_plate_dents_later_but_still_inside_the_limit() {
    let face_on = squeeze(&jar(), &SqueezeOptions::default(), UNIT_M).unwrap();
    let turned = SqueezeOptions {
        yaw: 7.5f64.to_radians(),
        ..SqueezeOptions::default()
    };
    let turned = squeeze(&jar(), &turned, UNIT_M).unwrap();
    let f = |s: &haptic_sim::squeeze::Squeeze| s.samples[s.failure.unwrap()].force_n;
    assert!(
        f(&turned) >= f(&face_on) - 0.5,
        "{} vs {}",
        f(&turned),
        f(&face_on)
    );
    assert!(f(&turned) < 29.4);
}

#[test]
fn the_waffle_pack_cracks_at_its_load_then_drops_and_keeps_a_set() {
    let sq = squeeze(&waffles(), &SqueezeOptions::default(), UNIT_M).unwrap();
    let f = sq.failure.expect("a 40 N squeeze must crack the pack");
    let at = &sq.samples[f];
    assert_eq!(at.integrity, Integrity::Broken);
    assert!(
        (at.force_n - 15.0).abs() < 1.0,
        "cracked at {:.1} N",
        at.force_n
    );
    // the sourced deflection at the crack: about 2.4 mm across, range 1.5-3.5
    let mm = at.deflection_m * 1e3;
    assert!((1.5..=3.5).contains(&mm), "cracked at {mm:.2} mm");
    // the force drops to the crumbling plateau (0.55 x 15 N) right after
    let after = sq.samples[f..]
        .iter()
        .take(40)
        .map(|s| s.force_n)
        .fold(f64::INFINITY, f64::min);
    assert!(after < 0.7 * 15.0, "after the crack {after:.1} N");
    assert!(sq.state.residual_m > 0.0005, "{:?}", sq.state);
    // today's rigid pack left about one unit; the film and wafers give three or more
    let units = sq.window(0.1, 1.2).unwrap().width_m().unwrap() / UNIT_M;
    assert!(units > 2.5, "grip window {units:.1} units");
}

#[test]
fn the_egg_stays_rigid_and_breaks_at_its_strength() {
    let egg = object(
        "egg",
        Shape::Ellipsoid {
            radii: [0.029, 0.022, 0.022],
        },
        0.058,
        DamageModel::Brittle {
            strength_n: 36.0,
            concentrated_factor: 0.5,
            impact_speed_m_s: 1.0,
        },
    );
    let sq = squeeze(&egg, &SqueezeOptions::default(), UNIT_M).unwrap();
    let at = &sq.samples[sq.failure.unwrap()];
    assert!((at.force_n - 36.0).abs() < 2.0, "{:.1} N", at.force_n);
    assert!(at.deflection_m < 0.0003, "{:.2} mm", at.deflection_m * 1e3);
}

#[test]
fn the_pack_law_takes_up_bears_cracks_crumbles_and_sets() {
    let (mut c, mut d) = (None, 0.0);
    // take-up: 2 N/mm a side for 0.5 mm
    assert!((pack_force(&PACK, 0.00025, &mut c, &mut d).0 - 0.5).abs() < 1e-9);
    // then the wafers: 1 N + 20 N/mm past the take-up
    assert!((pack_force(&PACK, 0.001, &mut c, &mut d).0 - 11.0).abs() < 1e-9);
    assert!(c.is_none());
    // the crack: at 1 + 20 (q - 0.5 mm) = 15 N, q = 1.2 mm (just past it here)
    assert!(!pack_force(&PACK, 0.00119, &mut c, &mut d).1);
    let (f, cracks) = pack_force(&PACK, 0.00121, &mut c, &mut d);
    assert!(cracks, "no crack at 15 N");
    assert!((f - 0.55 * 15.0).abs() < 1e-9, "plateau {f}");
    // crumbling: 3 N/mm of hardening along the plateau
    let (f, cracks) = pack_force(&PACK, 0.0022, &mut c, &mut d);
    assert!(!cracks);
    let envelope = 8.25 + 3000.0 * (0.0022 - 0.00121);
    assert!((f - envelope).abs() < 1e-9, "{f}");
    // unloading at the wafers' stiffness to the permanent set
    let set = pack_set(&PACK, c.unwrap(), d);
    assert!((set - (0.0022 - envelope / 20000.0)).abs() < 1e-12);
    let (f, _) = pack_force(&PACK, set + 0.0001, &mut c, &mut d);
    assert!((f - 2.0).abs() < 1e-9, "{f}");
    assert_eq!(pack_force(&PACK, set - 0.0001, &mut c, &mut d).0, 0.0);
}

#[test]
fn a_compliant_damage_model_needs_its_shape() {
    let mut bad = jar();
    bad.shape = Shape::Box {
        size: [0.05, 0.05, 0.05],
    };
    let err = squeeze(&bad, &SqueezeOptions::default(), UNIT_M)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("wall_plates") && err.contains("cylinder"),
        "{err}"
    );
}

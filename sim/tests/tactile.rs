//! The fingertip pads: force balance, localisation, shape response, turn-on
//! threshold and saturation, slip, a balanced grasp and the 120 Hz sampling.

use haptic_sim::kinematics::ToolTarget;
use haptic_sim::probe::{Probe, ProbeShape};
use haptic_sim::tactile::{COLS, PITCH, PadMap, ROWS, TactileArray, TactileConfig, TactileFrame};
use haptic_sim::{ObjectSpec, SceneSpec, Shape, Side, Twin};

fn quiet() -> TactileConfig {
    TactileConfig {
        noise_rel: 0.0,
        noise_abs_n: 0.0,
        ..TactileConfig::default()
    }
}

/// Taxels carrying more than a quarter of the map's peak.
fn footprint(m: &PadMap) -> usize {
    let peak = m.iter().flatten().fold(0.0f32, |a, v| a.max(*v));
    m.iter().flatten().filter(|v| **v > 0.25 * peak).count()
}

/// Load-weighted spatial variances along columns (x) and rows (y), in taxels²; `None`
/// for an unloaded map.
fn spread(m: &PadMap) -> Option<(f64, f64)> {
    let [cx, cy] = TactileFrame::cop(m)?;
    let (mut vx, mut vy, mut tot) = (0.0, 0.0, 0.0);
    for (i, row) in m.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            let v = *v as f64;
            let (x, y) = (
                (j as f64 + 0.5) / COLS as f64,
                (i as f64 + 0.5) / ROWS as f64,
            );
            vx += v * ((x - cx) * COLS as f64).powi(2);
            vy += v * ((y - cy) * ROWS as f64).powi(2);
            tot += v;
        }
    }
    Some((vx / tot, vy / tot))
}

#[test]
fn sphere_force_balance_at_2_4_8_newtons() {
    for f in [2.0, 4.0, 8.0] {
        let fr = Probe::press(ProbeShape::Sphere, f, [0.0, 0.0], quiet()).unwrap();
        let sum = fr.load_sum(0);
        assert!(
            (sum - f).abs() < 0.05 * f,
            "pressed {f} N, taxels sum to {sum:.3} N"
        );
        assert!(
            (fr.normal_force[0] - f).abs() < 0.05 * f,
            "solver force {:?}",
            fr.normal_force
        );
        assert_eq!(fr.load_sum(1), 0.0, "the other pad is untouched");
    }
}

#[test]
fn centre_of_pressure_follows_the_contact() {
    let half_pitch = 0.5 / COLS as f64; // half a taxel, in [0, 1] grid units
    for (ox, oy) in [
        (-0.006, 0.0),
        (-0.003, 0.002),
        (0.0, 0.0),
        (0.004, -0.004),
        (0.006, 0.005),
    ] {
        let fr = Probe::press(ProbeShape::Sphere, 6.0, [ox, oy], quiet()).unwrap();
        let cop = TactileFrame::cop(&fr.load[0]).unwrap();
        // x grows with the column index, y (towards row 0) shrinks the row coordinate
        let expect = [
            0.5 + ox / (COLS as f64 * PITCH),
            0.5 - oy / (ROWS as f64 * PITCH),
        ];
        let err = ((cop[0] - expect[0]).powi(2) + (cop[1] - expect[1]).powi(2)).sqrt();
        assert!(
            err < half_pitch,
            "offset ({ox}, {oy}): CoP {cop:?}, expected {expect:?}"
        );
    }
}

#[test]
fn shapes_flat_face_spreads_sphere_is_compact_edge_is_a_line() {
    let flat = Probe::press(ProbeShape::Box, 8.0, [0.0, 0.0], quiet()).unwrap();
    let ball = Probe::press(ProbeShape::Sphere, 8.0, [0.0, 0.0], quiet()).unwrap();
    let edge = Probe::press(ProbeShape::Edge, 8.0, [0.0, 0.0], quiet()).unwrap();
    let disc = Probe::press(ProbeShape::Cylinder, 8.0, [0.0, 0.0], quiet()).unwrap();
    let (nf, nb) = (footprint(&flat.load[0]), footprint(&ball.load[0]));
    assert!(nf >= 36, "flat face covers only {nf} taxels");
    assert!(
        nb <= nf / 2,
        "sphere blob ({nb} taxels) is not compact next to the flat face ({nf})"
    );
    let (bx, by) = spread(&ball.load[0]).unwrap();
    let (fx, fy) = spread(&flat.load[0]).unwrap();
    assert!(
        bx < 0.5 * fx && by < 0.5 * fy,
        "sphere spread ({bx:.2}, {by:.2}) vs flat ({fx:.2}, {fy:.2})"
    );
    let (ex, ey) = spread(&edge.load[0]).unwrap();
    let (long, short) = (ex.max(ey), ex.min(ey));
    assert!(
        long > 8.0 * short,
        "edge is not a line: variances {ex:.2} x {ey:.2}"
    );
    assert!(
        footprint(&disc.load[0]) > nb,
        "disc should cover more than the sphere"
    );
    for fr in [&flat, &ball, &edge, &disc] {
        assert!((fr.load_sum(0) - 8.0).abs() < 0.4);
    }
}

#[test]
fn threshold_and_saturation() {
    let cfg = TactileConfig::default();
    // a touch lighter than one taxel's turn-on threshold: load, but no reading
    let light = Probe::press(ProbeShape::Sphere, 0.03, [0.0, 0.0], cfg.clone()).unwrap();
    assert!(light.load_sum(0) > 0.025, "load {}", light.load_sum(0));
    assert!(
        light.pads[0].iter().flatten().all(|v| *v == 0.0),
        "under the threshold must read 0"
    );
    // an ordinary 8 N press registers on several taxels, none over 9 N
    let ordinary = Probe::press(ProbeShape::Sphere, 8.0, [0.0, 0.0], cfg.clone()).unwrap();
    let on = ordinary.pads[0]
        .iter()
        .flatten()
        .filter(|v| **v > 0.0)
        .count();
    assert!(on >= 4, "an 8 N sphere registers on {on} taxels");
    // the skin spreads even a 100 N sphere press below 9 N a taxel
    let hard = Probe::press(ProbeShape::Sphere, 100.0, [0.0, 0.0], cfg.clone()).unwrap();
    let peak_load = hard.load[0].iter().flatten().fold(0.0f32, |a, v| a.max(*v));
    assert!(peak_load < 9.0, "peak load {peak_load}");
    // with a 2 N saturation the same press clamps, exactly at saturation
    let low = TactileConfig {
        saturation_n: 2.0,
        ..cfg.clone()
    };
    let hard = Probe::press(ProbeShape::Sphere, 100.0, [0.0, 0.0], low).unwrap();
    let peak_read = hard.pads[0].iter().flatten().fold(0.0f32, |a, v| a.max(*v));
    assert!(
        peak_load > 3.0,
        "test needs overload, peak load {peak_load}"
    );
    assert_eq!(
        peak_read, 2.0,
        "saturated taxels read exactly the saturation"
    );
    let on = cfg.activation_n as f32;
    assert!(
        hard.pads
            .iter()
            .flatten()
            .flatten()
            .all(|v| *v <= 2.0 && (*v == 0.0 || *v >= on))
    );
    // dead taxels read 0 even under load
    let cfg = TactileConfig {
        dead_taxels: vec![[0, 4, 4], [0, 4, 5]],
        ..TactileConfig::default()
    };
    let dead = Probe::press(ProbeShape::Edge, 100.0, [0.0, 0.0], cfg).unwrap();
    assert_eq!((dead.pads[0][4][4], dead.pads[0][4][5]), (0.0, 0.0));
    assert!(dead.load[0][4][4] + dead.load[0][4][5] > 1.0);
}

#[test]
fn the_gain_scales_readings_but_not_the_turn_on_or_the_loads() {
    // an 8 N edge press read by the shipped sensor and by one whose calibration reads
    // 0.77 of the load (an FSR 30 % more resistive, the table's example), without noise
    let press = |gain, force| {
        Probe::press(
            ProbeShape::Edge,
            force,
            [0.0, 0.0],
            TactileConfig { gain, ..quiet() },
        )
        .unwrap()
    };
    let (shipped, aged) = (press(1.0, 8.0), press(0.77, 8.0));
    assert_eq!(shipped.load, aged.load, "the skin carries the same loads");
    let cfg = quiet();
    let mut lit = 0;
    for (a, b) in shipped.pads[0]
        .iter()
        .flatten()
        .zip(aged.pads[0].iter().flatten())
    {
        // a taxel reads when its load passes the element's turn-on, whatever the gain
        assert_eq!(*a > 0.0, *b > 0.0);
        if *a > 0.0 {
            lit += 1;
            assert!((*b as f64 - 0.77 * *a as f64).abs() < 1e-6, "{a} -> {b}");
        }
    }
    assert!(lit >= 4, "{lit} taxels lit");
    let sum = |m: &PadMap| m.iter().flatten().map(|v| *v as f64).sum::<f64>();
    assert!((sum(&aged.pads[0]) / sum(&shipped.pads[0]) - 0.77).abs() < 1e-6);
    // a high gain is capped at the read-out's top, taxel by taxel (a 40 N edge puts
    // more than 0.9 N on its most loaded taxels)
    let (firm, hot) = (press(1.0, 40.0), press(10.0, 40.0));
    let mut capped = 0;
    for (a, b) in firm.pads[0]
        .iter()
        .flatten()
        .zip(hot.pads[0].iter().flatten())
    {
        let want = (10.0 * *a as f64).min(cfg.saturation_n);
        assert!((*b as f64 - want).abs() < 1e-5, "{a} -> {b}");
        capped += (want == cfg.saturation_n) as usize;
    }
    assert!(capped > 0, "a 40 N edge at gain 10 saturates some taxel");
}

#[test]
fn probe_refuses_forces_it_cannot_apply() {
    for f in [-1.0, f64::NAN, f64::INFINITY, 1e9, 101.0] {
        let e = Probe::press(ProbeShape::Sphere, f, [0.0, 0.0], quiet())
            .err()
            .unwrap_or_else(|| panic!("{f} N accepted"))
            .to_string();
        assert!(e.contains("probe force") && e.contains("100"), "{f}: {e}");
        // the message names the force asked for
        assert!(e.contains(&format!("{f} N")), "{f}: {e}");
    }
}

#[test]
fn noise_is_seeded() {
    let cfg = |seed| TactileConfig {
        seed,
        ..TactileConfig::default()
    };
    let a = Probe::press(ProbeShape::Edge, 40.0, [0.0, 0.0], cfg(7)).unwrap();
    let b = Probe::press(ProbeShape::Edge, 40.0, [0.0, 0.0], cfg(7)).unwrap();
    let c = Probe::press(ProbeShape::Edge, 40.0, [0.0, 0.0], cfg(8)).unwrap();
    assert_eq!(a.pads, b.pads);
    assert_ne!(a.pads, c.pads);
}

#[test]
fn sliding_moves_the_cop_and_lights_the_slip_channel() {
    let mut p = Probe::new(ProbeShape::Sphere, quiet()).unwrap();
    p.place([-0.005, 0.0]);
    p.set(6.0, [-0.005, 0.0]).unwrap();
    p.run(0.5);
    let rest = p.tactile.measure(&mut p.twin);
    assert!(
        rest.max_slip(0) < 1e-3,
        "slip at rest: {}",
        rest.max_slip(0)
    );
    let x0 = TactileFrame::cop(&rest.load[0]).unwrap()[0];
    // slide +x (along the columns) at 20 mm/s for 0.4 s
    let mut frames = vec![];
    for k in 1..=240 {
        let x = -0.005 + 0.02 * k as f64 / 600.0;
        p.set(6.0, [x, 0.0]).unwrap();
        frames.extend(p.run(1.0 / 600.0));
    }
    let moving = &frames[frames.len() / 2];
    assert!(
        moving.max_slip(0) > 5e-3,
        "slip channel stays at {}",
        moving.max_slip(0)
    );
    let x1 = TactileFrame::cop(&frames.last().unwrap().load[0]).unwrap()[0];
    assert!(
        x1 > x0 + 0.2,
        "CoP x went from {x0:.3} to {x1:.3} while sliding +x by 8 mm"
    );
    let xs: Vec<f64> = frames
        .iter()
        .filter_map(|f| TactileFrame::cop(&f.load[0]))
        .map(|c| c[0])
        .collect();
    assert!(
        xs.windows(2).all(|w| w[1] >= w[0] - 0.01),
        "CoP does not move steadily with the motion"
    );
}

#[test]
fn one_second_gives_120_frames_per_pad_at_any_timestep() {
    // (the clock alone is checked down to 33 Hz physics in the unit tests)
    for timestep in [1.0 / 600.0, 0.002, 0.004] {
        let mut spec = SceneSpec::paper();
        spec.timestep = timestep;
        let mut twin = Twin::new(&spec).unwrap();
        let mut tac = TactileArray::new(&twin, TactileConfig::default()).unwrap();
        let mut frames = vec![];
        for _ in 0..(1.0 / timestep).round() as usize {
            frames.extend(tac.step(&mut twin));
        }
        twin.check_stable().unwrap();
        assert_eq!(frames.len(), 120, "timestep {timestep}");
        for (k, f) in frames.iter().enumerate() {
            assert!((f.t - (k + 1) as f64 / 120.0).abs() < 1e-9);
        }
    }
}

/// Moves `side`'s arm smoothly to `q` (joint space) over `secs`, stepping the twin.
fn move_to(
    twin: &mut Twin,
    side: Side,
    q: [f64; 5],
    grip: f64,
    secs: f64,
) -> haptic_sim::Result<()> {
    let start = twin.servo_positions(side)?;
    let n = (secs / twin.timestep()) as usize;
    for k in 1..=n {
        let a = k as f64 / n as f64;
        let s = a * a * (3.0 - 2.0 * a);
        let mut t = [0.0; 6];
        for i in 0..5 {
            t[i] = start[i] + s * (q[i] - start[i]);
        }
        t[5] = grip;
        twin.set_targets(side, t)?;
        twin.step();
    }
    Ok(())
}

#[test]
fn a_held_50_g_box_loads_both_pads_alike() {
    let pos = [0.25, -0.15, 0.02];
    let spec = SceneSpec::paper().with_objects(vec![ObjectSpec {
        name: "box".into(),
        shape: Shape::Box {
            size: [0.004, 0.04, 0.04],
        },
        mass: 0.05,
        pos,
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
    let mut twin = Twin::new(&spec).unwrap();
    let mut tac = TactileArray::new(&twin, TactileConfig::default()).unwrap();
    let down = [0.0, 0.0, -1.0];
    let target = |z: f64| ToolTarget {
        pos: [pos[0], pos[1], z],
        approach: Some(down),
        closing: Some([0.0, 1.0, 0.0]),
    };
    let above = twin.solve_ik(Side::Right, &target(0.07), None).unwrap();
    let at = twin
        .solve_ik(Side::Right, &target(pos[2]), Some(above.q))
        .unwrap();
    let open = twin.target_ranges(Side::Right).unwrap()[5][1];
    move_to(&mut twin, Side::Right, above.q, open, 1.5).unwrap();
    move_to(&mut twin, Side::Right, at.q, open, 1.0).unwrap();
    move_to(&mut twin, Side::Right, at.q, 0.0, 0.8).unwrap();
    move_to(&mut twin, Side::Right, above.q, 0.0, 1.0).unwrap();
    move_to(&mut twin, Side::Right, above.q, 0.0, 0.5).unwrap();
    let boxz = twin.data().xpos()[twin
        .id(
            haptic_sim::mujoco_rs::prelude::MjtObjBase::mjOBJ_BODY,
            "box",
        )
        .unwrap()][2];
    assert!(boxz > 0.055, "the box was not lifted (z = {boxz:.3})");
    let fr = tac.measure(&mut twin);
    eprintln!(
        "normal forces {:?}, load sums {:.2} {:.2}",
        fr.normal_force,
        fr.load_sum(0),
        fr.load_sum(1)
    );
    let mean =
        |m: &PadMap| m.iter().flatten().map(|v| *v as f64).sum::<f64>() / (ROWS * COLS) as f64;
    for (name, maps) in [("readings", &fr.pads), ("loads", &fr.load)] {
        let (a, b) = (mean(&maps[0]), mean(&maps[1]));
        assert!(a > 0.0 && b > 0.0, "{name}: a pad reads nothing ({a}, {b})");
        assert!(
            (a - b).abs() < 0.1 * a.max(b),
            "{name}: pad means differ: {a:.3} vs {b:.3} N"
        );
    }
}

#[test]
fn our_depth_maps_agree_with_mujocos_native_sensor() {
    // Both take minus the signed distance of each taxel to the body, but MuJoCo's box
    // distance inside the box differs from the exact one near its faces, so compare
    // what the force model uses: the normalised shape, the CoP and the loaded taxels.
    let norm = |m: &[[f64; COLS]; ROWS]| -> PadMap {
        let s: f64 = m.iter().flatten().sum();
        m.map(|r| r.map(|v| (v / s) as f32))
    };
    for (shape, force) in [
        (ProbeShape::Sphere, 8.0),
        (ProbeShape::Box, 8.0),
        (ProbeShape::Cylinder, 8.0),
        (ProbeShape::Edge, 40.0),
    ] {
        let mut p = Probe::new(shape, quiet()).unwrap();
        p.place([0.0013, -0.0021]);
        p.set(force, [0.0013, -0.0021]).unwrap();
        p.run(0.5);
        let (ours, native) = p.tactile.compare_depths(&mut p.twin, 0).unwrap();
        let (a, b) = (norm(&ours), norm(&native));
        let l1: f64 = a
            .iter()
            .flatten()
            .zip(b.iter().flatten())
            .map(|(x, y)| (x - y).abs() as f64)
            .sum();
        assert!(
            l1 < 0.25,
            "{shape:?}: maps differ by {l1:.3} (L1 of the normalised maps)"
        );
        let (ca, cb) = (
            TactileFrame::cop(&a).unwrap(),
            TactileFrame::cop(&b).unwrap(),
        );
        let d = ((ca[0] - cb[0]).powi(2) + (ca[1] - cb[1]).powi(2)).sqrt();
        assert!(d < 0.02, "{shape:?}: CoP {ca:?} vs native {cb:?}");
        let on = |m: &[[f64; COLS]; ROWS]| m.iter().flatten().filter(|v| **v > 0.0).count();
        let (na, nb) = (on(&ours), on(&native));
        assert!(
            na.abs_diff(nb) <= nb / 5 + 2,
            "{shape:?}: {na} taxels loaded vs native {nb}"
        );
        assert_eq!(
            p.tactile.native_reads(),
            0,
            "primitives never need the native path"
        );
    }
}

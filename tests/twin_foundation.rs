//! The twin foundation: kinematics against the published figures and an independent
//! forward kinematics, servo holding, clamping, the parallel gripper's force limit,
//! cameras, and errors for bad input.

// tests: a failed unwrap is a failed test (the helpers below are not #[test] fns)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use haptic_sim::camera::CameraRig;
use haptic_sim::mujoco_rs::prelude::*;
use haptic_sim::robot::PINION_RADIUS;
use haptic_sim::scene::assets_dir;
use haptic_sim::servo::Sts3215;
use haptic_sim::{ObjectSpec, SceneSpec, Shape, Side, Twin};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

fn tool_in_base(twin: &Twin, side: Side) -> Vector3<f64> {
    let (p, _) = twin.tool_pose(side).unwrap();
    let (b, r) = twin.base_pose(side).unwrap();
    let rot = nalgebra::Matrix3::from_row_slice(&r);
    rot.transpose() * (Vector3::from(p) - Vector3::from(b))
}

/// Forward kinematics straight from the URDF: chain the joint origins and rotations
/// from the base link to `gripperframe`.
fn urdf_fk(urdf: &std::path::Path, q: &[f64; 6]) -> Vector3<f64> {
    let robot = urdf_rs::read_file(urdf).unwrap();
    let names = [
        "shoulder_pan",
        "shoulder_lift",
        "elbow_flex",
        "wrist_flex",
        "wrist_roll",
    ];
    let mut t = Isometry3::identity();
    let mut link = "base".to_string();
    while let Some(j) = robot.joints.iter().find(|j| {
        j.parent.link == link && (names.contains(&j.name.as_str()) || j.name == "gripperframe")
    }) {
        let o = &j.origin;
        let origin = Isometry3::from_parts(
            Translation3::new(o.xyz.0[0], o.xyz.0[1], o.xyz.0[2]),
            UnitQuaternion::from_euler_angles(o.rpy.0[0], o.rpy.0[1], o.rpy.0[2]),
        );
        let angle = names
            .iter()
            .position(|n| *n == j.name)
            .map_or(0.0, |i| q[i]);
        let axis = Unit::new_normalize(Vector3::from(j.axis.xyz.0));
        t = t * origin * UnitQuaternion::from_axis_angle(&axis, angle);
        link = j.child.link.clone();
    }
    assert_eq!(link, "gripperframe", "chain did not reach the tool point");
    (t * Point3::origin()).coords
}

#[test]
fn gripperframe_at_zero_matches_published_position() {
    let twin = Twin::new(&SceneSpec::paper()).unwrap();
    for side in Side::BOTH {
        let p = tool_in_base(&twin, side);
        let expected = Vector3::new(0.3914, 0.0, 0.2265);
        assert!(
            (p - expected).norm() < 1e-3,
            "{side:?}: gripperframe at {p:?} in base, expected {expected:?}"
        );
    }
}

#[test]
fn forward_kinematics_matches_independent_urdf_chain() {
    let mut twin = Twin::new(&SceneSpec::paper()).unwrap();
    let poses = [
        [0.5, -0.8, 1.1, 0.4, 0.3],
        [-1.2, 0.6, -0.9, -1.0, -2.0],
        [0.9, 1.3, 0.5, 1.5, 2.5],
    ];
    let assets = assets_dir();
    for pose in poses {
        for side in Side::BOTH {
            let urdf = match side {
                Side::Left => assets.join("so101/so101_standard.urdf"),
                Side::Right => assets.join("so101/so101_parallel.urdf"),
            };
            let mut q = [0.0; 6];
            q[..5].copy_from_slice(&pose);
            twin.set_joint_positions(side, q).unwrap();
            let mj = tool_in_base(&twin, side);
            let fk = urdf_fk(&urdf, &q);
            assert!(
                (mj - fk).norm() < 1e-3,
                "{side:?} at {pose:?}: MuJoCo {mj:?} vs URDF {fk:?} ({} mm)",
                (mj - fk).norm() * 1e3
            );
        }
    }
}

#[test]
fn arms_hold_a_mid_pose_under_gravity() {
    let mut twin = Twin::new(&SceneSpec::paper()).unwrap();
    // mid pose: arm raised and bent, wrist turned; gripper half open
    let mut targets = std::collections::HashMap::new();
    for side in Side::BOTH {
        let ranges = twin.target_ranges(side).unwrap();
        let grip_mid = 0.5 * (ranges[5][0] + ranges[5][1]);
        let t = [0.3, -0.5, 0.8, 0.6, 0.4, grip_mid];
        twin.set_targets(side, t).unwrap();
        targets.insert(side, t);
    }
    twin.step_n((3.0 / twin.timestep()) as usize);
    for side in Side::BOTH {
        let q = twin.servo_positions(side).unwrap();
        let t = targets[&side];
        for i in 0..6 {
            let err_deg = (q[i] - t[i]).abs().to_degrees();
            assert!(
                err_deg < 1.0,
                "{side:?} joint {i}: error {err_deg:.3} deg (q {} vs {})",
                q[i],
                t[i]
            );
        }
        let v = twin.joint_velocities(side).unwrap();
        assert!(
            v.iter().all(|v| v.abs() < 1e-2),
            "{side:?} still moving: {v:?}"
        );
    }
}

#[test]
fn commands_beyond_range_are_clamped() {
    let mut twin = Twin::new(&SceneSpec::paper()).unwrap();
    let asked = [3.0, -3.0, 0.0, 0.0, 0.0, 10.0];
    let got = twin.set_targets(Side::Left, asked).unwrap();
    let ranges = twin.target_ranges(Side::Left).unwrap();
    assert_eq!(got[0], ranges[0][1]);
    assert_eq!(got[1], ranges[1][0]);
    assert_eq!(got[5], ranges[5][1]);
    assert!((ranges[0][1] - 1.91986).abs() < 1e-9);
    twin.step_n((2.0 / twin.timestep()) as usize);
    let q = twin.joint_positions(Side::Left).unwrap();
    let jr = |i: usize| ranges[i];
    assert!(
        (q[0] - jr(0)[1]).abs() < 0.02,
        "pan settled at {} not at its limit",
        q[0]
    );
    assert!((q[1] - jr(1)[0]).abs() < 0.02, "lift settled at {}", q[1]);
    // a NaN command is refused and leaves the previous targets in place
    let before = twin.targets(Side::Left).unwrap();
    let err = twin
        .set_targets(Side::Left, [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0])
        .unwrap_err();
    assert!(err.to_string().contains("left_shoulder_pan"), "{err}");
    assert_eq!(twin.targets(Side::Left).unwrap(), before);
}

/// Normal force (N) on each of the right gripper's pads from contacts with `geom`.
fn pad_forces(twin: &Twin, geom: usize) -> [f64; 2] {
    let pads = [
        twin.id(MjtObjBase::mjOBJ_GEOM, "right_finger_a_pad")
            .unwrap(),
        twin.id(MjtObjBase::mjOBJ_GEOM, "right_finger_b_pad")
            .unwrap(),
    ];
    let mut f = [0.0; 2];
    for (i, c) in twin.data().contact().iter().enumerate() {
        for (k, pad) in pads.iter().enumerate() {
            let g = [c.geom1 as usize, c.geom2 as usize];
            if g.contains(pad) && g.contains(&geom) {
                f[k] += twin.data().contact_force(i)[0];
            }
        }
    }
    f
}

#[test]
fn parallel_gripper_squeezes_a_box_up_to_the_servo_limit() {
    // Jaw force at stall: the 12 V servo's 2.94 N*m turns a 25 mm pinion that drives
    // both racks, tau = 2 F r, so each pad presses with F = 2.94 / (2 * 0.025) = 58.8 N.
    let full = Sts3215::V12.stall_torque() / (2.0 * PINION_RADIUS);
    assert!((full - 58.8).abs() < 1e-9);
    // the servo's full torque, and LeRobot's 50 % limit (the scenarios' default)
    for limit in [1.0, haptic_sim::robot::LEROBOT_GRIPPER_TORQUE_LIMIT] {
        squeeze_box_to_saturation(limit, full * limit);
    }
}

fn squeeze_box_to_saturation(limit: f64, expected_stall: f64) {
    // find the tool point with the arm at rest, then float a 40 mm box there (no
    // gravity, so the box is held only by the fingers)
    let mut spec = SceneSpec::paper();
    spec.gravity = [0.0; 3];
    for arm in &mut spec.arms {
        arm.gripper_torque_limit = limit;
    }
    let probe = Twin::new(&spec).unwrap();
    let (tool, _) = probe.tool_pose(Side::Right).unwrap();
    let spec = spec.with_objects(vec![ObjectSpec {
        name: "box".into(),
        shape: Shape::Box { size: [0.04; 3] },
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
    let mut twin = Twin::new(&spec).unwrap();
    let mut q = twin.joint_positions(Side::Right).unwrap();
    q[5] = 0.045; // fingers open around the box from the start
    twin.set_joint_positions(Side::Right, q).unwrap();
    let boxg = twin.id(MjtObjBase::mjOBJ_GEOM, "box").unwrap();
    let contact_angle = 0.02 / PINION_RADIUS; // each pad face 20 mm from the centre
    let mut t = twin.targets(Side::Right).unwrap();
    t[5] = twin.target_ranges(Side::Right).unwrap()[5][1];
    twin.set_targets(Side::Right, t).unwrap();
    twin.step_n(600);
    let mut last = 0.0;
    let mut forces = vec![];
    for cmd in [
        contact_angle - 0.002,
        contact_angle - 0.01,
        contact_angle - 0.03,
        contact_angle - 0.1,
        0.3,
        0.0,
    ] {
        t[5] = cmd;
        twin.set_targets(Side::Right, t).unwrap();
        twin.step_n(600);
        let f = pad_forces(&twin, boxg);
        assert!(
            f[0] > 0.05 && f[1] > 0.05,
            "command {cmd:.3}: both pads must touch, forces {f:?}"
        );
        let mean = 0.5 * (f[0] + f[1]);
        // (1 N of slack: at a light touch the floating box settles between the pads
        // with some friction hysteresis, more so under the weaker torque limit)
        assert!(
            mean >= last - 1.0,
            "limit {limit}: force fell from {last:.2} to {mean:.2} N at command {cmd:.3}"
        );
        forces.push((cmd, mean));
        last = mean;
    }
    eprintln!("command (servo rad) -> mean pad force (N): {forces:?}");
    assert!(
        forces[0].1 < 0.8 * expected_stall,
        "no growth region: {forces:?}"
    );
    let sat = forces.last().unwrap().1;
    assert!(
        (sat - expected_stall).abs() < 0.1 * expected_stall,
        "saturated at {sat:.2} N, expected {expected_stall:.1} N within 10%"
    );
    assert!(
        (forces[forces.len() - 2].1 - sat).abs() < 0.05 * sat,
        "not saturated: {forces:?}"
    );
}

#[test]
fn top_camera_sees_the_arms() {
    let mut arms = Twin::new(&SceneSpec::paper()).unwrap();
    let mut bare = Twin::new(&SceneSpec::empty_table()).unwrap();
    let (w, h) = (160u32, 120u32);
    let a = CameraRig::new(&arms, w, h)
        .unwrap()
        .render(&mut arms, "top")
        .unwrap();
    let b = CameraRig::new(&bare, w, h)
        .unwrap()
        .render(&mut bare, "top")
        .unwrap();
    assert!(
        a.contrast() > 10.0,
        "render is blank (contrast {})",
        a.contrast()
    );
    let mask = a.diff_mask(&b, 30).unwrap();
    let changed = mask.iter().filter(|m| **m).count() as f64 / mask.len() as f64;
    assert!(
        changed > 0.02,
        "only {:.1}% of pixels changed",
        changed * 100.0
    );
    // project body origins of each arm into the image (pinhole, fovy 42 deg, looking
    // straight down, image up = +x, image right = -y) and check the change is there
    let f = (h as f64 / 2.0) / (21.0f64).to_radians().tan();
    let cam = [0.25, 0.0, 0.85];
    for name in [
        "left_upper_arm",
        "right_upper_arm",
        "left_base",
        "right_base",
    ] {
        let id = arms.id(MjtObjBase::mjOBJ_BODY, name).unwrap();
        let p = arms.data().xipos()[id];
        let depth = cam[2] - p[2];
        let u = w as f64 / 2.0 + f * (-(p[1] - cam[1])) / depth;
        let v = h as f64 / 2.0 - f * (p[0] - cam[0]) / depth;
        let (u, v) = (u.round() as i64, v.round() as i64);
        let mut hit = 0;
        for dv in -3..=3 {
            for du in -3..=3 {
                let (x, y) = (u + du, v + dv);
                if x >= 0
                    && y >= 0
                    && (x as u32) < w
                    && (y as u32) < h
                    && mask[(y as u32 * w + x as u32) as usize]
                {
                    hit += 1;
                }
            }
        }
        assert!(
            hit > 10,
            "{name} projects to ({u}, {v}) but the image barely changed there ({hit}/49)"
        );
    }
    // any size on request, and every camera exists
    let mut big_spec = SceneSpec::paper();
    big_spec.max_image = (800, 600);
    let mut big = Twin::new(&big_spec).unwrap();
    let mut rig = CameraRig::new(&big, 800, 600).unwrap();
    for camera in ["top", "wrist_left", "wrist_right"] {
        let img = rig.render(&mut big, camera).unwrap();
        assert_eq!(
            (img.width, img.height, img.rgb.len()),
            (800, 600, 800 * 600 * 3)
        );
        assert!(img.contrast() > 2.0, "{camera} render is blank");
    }
    let err = rig.render(&mut big, "ceiling").unwrap_err().to_string();
    assert!(
        err.contains("ceiling") && err.contains("wrist_left"),
        "{err}"
    );
}

fn spec_with_urdf(text: &str) -> (tempdir::Dir, SceneSpec) {
    let dir = tempdir::Dir::new();
    let path = dir.path().join("arm.urdf");
    std::fs::write(&path, text).unwrap();
    let mut spec = SceneSpec::paper();
    spec.arms.truncate(1);
    spec.arms[0].urdf = path;
    (dir, spec)
}

mod tempdir {
    /// A scratch folder removed on drop.
    pub struct Dir(std::path::PathBuf);
    impl Dir {
        pub fn new() -> Self {
            use std::sync::atomic::{AtomicU32, Ordering};
            static N: AtomicU32 = AtomicU32::new(0);
            let p = std::env::temp_dir().join(format!(
                "haptic-twin-test-{}-{}",
                std::process::id(),
                N.fetch_add(1, Ordering::SeqCst)
            ));
            std::fs::create_dir_all(&p).unwrap();
            Dir(p)
        }
        pub fn path(&self) -> &std::path::Path {
            &self.0
        }
    }
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

#[test]
fn malformed_urdf_names_the_file() {
    let (_d, spec) = spec_with_urdf("<robot name=\"x\"><link name=\"base\"></robot>");
    let err = Twin::new(&spec).unwrap_err().to_string();
    assert!(
        err.contains("arm.urdf") && err.contains("malformed URDF"),
        "{err}"
    );
}

#[test]
fn bad_urdf_element_names_the_file_and_element() {
    let (_d, spec) = spec_with_urdf(
        r#"<robot name="x"><link name="base"/>
        <joint name="shoulder_pan" type="revolute"><parent link="base"/><child link="shoulder"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#,
    );
    let err = Twin::new(&spec).unwrap_err().to_string();
    assert!(err.contains("arm.urdf"), "{err}");
    assert!(
        err.contains("joint `shoulder_pan`") && err.contains("`shoulder`"),
        "{err}"
    );
}

#[test]
fn missing_asset_names_the_file() {
    let mut spec = SceneSpec::paper();
    spec.arms[1].urdf = "/nonexistent/so101_parallel.urdf".into();
    let err = Twin::new(&spec).unwrap_err().to_string();
    assert!(err.contains("/nonexistent/so101_parallel.urdf"), "{err}");

    let (_d, spec) = spec_with_urdf(
        r#"<robot name="x"><link name="base"><collision><geometry>
        <mesh filename="meshes/base.stl"/></geometry></collision></link></robot>"#,
    );
    let err = Twin::new(&spec).unwrap_err().to_string();
    assert!(
        err.contains("base.stl") && err.contains("link `base`"),
        "{err}"
    );
}

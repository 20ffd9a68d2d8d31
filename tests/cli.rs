//! The command line end to end: scene export (read back by MuJoCo, and by the Python
//! `mujoco` package when it is installed), render, bench, and errors for bad input.

// tests: a failed unwrap is a failed test (the helpers below are not #[test] fns)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use haptic_sim::mujoco_rs::prelude::MjModel;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_haptic-twin"))
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("haptic-twin-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The Python that has `mujoco` installed: `HAPTIC_TWIN_PYTHON`, else the checkout's
/// `.venv` (made by scripts/test).
fn python() -> Option<PathBuf> {
    let p = std::env::var_os("HAPTIC_TWIN_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"));
    p.is_file().then_some(p)
}

#[test]
fn scene_export_loads_in_mujoco_unchanged() {
    let dir = scratch("export");
    let out = dir.join("scene.xml");
    let st = bin()
        .args(["scene", "export", "--scenario", "jar", "-o"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let model = MjModel::from_xml(&out).expect("exported scene compiles");
    let f = model.ffi();
    // 6 left joints; 6 right joints, the mimicking finger and the two pads' elastomer
    // slides; the jar's free joint and its 24 wall plates' slides. 12 servos; 1 finger
    // coupling
    assert_eq!((f.njnt, f.nu, f.neq), (40, 12, 1));
    for name in ["top", "wrist_left", "wrist_right"] {
        assert!(
            model
                .name_to_id(
                    haptic_sim::mujoco_rs::prelude::MjtObjBase::mjOBJ_CAMERA,
                    name
                )
                .is_some()
        );
    }

    match python() {
        None => eprintln!(
            "SKIP (Python check): no Python with `mujoco` found (.venv/bin/python or HAPTIC_TWIN_PYTHON); scripts/test makes one"
        ),
        Some(py) => {
            let script = "import sys, mujoco\n\
                m = mujoco.MjModel.from_xml_path(sys.argv[1])\n\
                d = mujoco.MjData(m)\n\
                mujoco.mj_step(m, d)\n\
                print(mujoco.__version__, m.njnt, m.nu, m.ncam, m.nbody)\n";
            let o = Command::new(py)
                .arg("-c")
                .arg(script)
                .arg(&out)
                .output()
                .unwrap();
            assert!(
                o.status.success(),
                "python mujoco failed: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            let text = String::from_utf8_lossy(&o.stdout);
            let expect = format!("3.17.0 {} {} {} {}", f.njnt, f.nu, f.ncam, f.nbody);
            assert_eq!(text.trim(), expect);
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn render_writes_a_png_of_the_requested_size() {
    let dir = scratch("render");
    let out = dir.join("top.png");
    let st = bin()
        .args([
            "render", "--camera", "top", "--width", "320", "--height", "200", "-o",
        ])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&out).unwrap()));
    let reader = decoder.read_info().unwrap();
    assert_eq!((reader.info().width, reader.info().height), (320, 200));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bench_prints_json_with_a_ratio() {
    let o = bin()
        .args(["bench", "--json", "--seconds", "0.2"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let p = &v["physics"];
    let bare = p["bare_mj_step_steps_per_s"].as_f64().unwrap();
    let twin = p["twin_step_steps_per_s"].as_f64().unwrap();
    assert!(bare > 0.0 && twin > 0.0);
    let ratio = p["twin_over_bare_time_ratio"].as_f64().unwrap();
    assert!(ratio.is_finite() && ratio > 0.0);
    let t = &v["tactile"];
    assert!(t["on_over_off_time_ratio"].as_f64().unwrap() > 0.0);
    // 0.2 s per run, one untimed and `rounds` timed runs, 120 frames per second
    let runs = v["rounds"].as_u64().unwrap() + 1;
    assert_eq!(t["frames_sampled"].as_u64().unwrap(), runs * 24);
}

#[test]
fn bad_input_gives_a_clear_error_and_no_panic() {
    let o = bin()
        .args(["scene", "export", "--scenario", "jam", "-o", "/tmp/x.xml"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("unknown scenario `jam`") && err.contains("jar"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");

    let o = bin()
        .args(["render", "--camera", "ceiling", "-o", "/tmp/x.png"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("unknown camera `ceiling`"),
        "{err}"
    );

    let dir = scratch("badscenario");
    let f = dir.join("mine.toml");
    std::fs::write(&f, "name = \"mine\"\ninstruction = \"x\"\ntime_limit_s = 5\n[[objects]]\nname = \"b\"\nshape = { type = \"cube\", size = 1 }\nmass = 1\npos = [0, 0, 0]\n").unwrap();
    let o = bin()
        .args(["scene", "export", "--scenario"])
        .arg(&f)
        .args(["-o", "/tmp/x.xml"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("mine.toml") && err.contains("cube"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn rollout_prints_the_outcome_as_json() {
    let o = bin()
        .args([
            "rollout",
            "--scenario",
            "waffles",
            "--expert",
            "--seed",
            "3",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in [
        "scenario",
        "seed",
        "success",
        "drop",
        "damage",
        "reason",
        "peak_force_n",
        "steps",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert_eq!(v["scenario"], "waffles");
    assert_eq!(v["seed"], 3);
    assert_eq!(v["success"], true, "{v}");
    assert!(v["peak_force_n"].as_f64().unwrap() > 1.0);

    let o = bin()
        .args([
            "rollout",
            "--scenario",
            // under LeRobot's 50 % gripper torque an over-squeeze (29.4 N a pad) cracks
            // the waffles (10-20 N) but seldom an egg (27-45 N)
            "waffles",
            "--expert",
            "--fault",
            "over-squeeze",
            "--json",
        ])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (v["success"].as_bool(), v["damage"].as_bool()),
        (Some(false), Some(true)),
        "{v}"
    );

    let o = bin()
        .args([
            "rollout",
            "--scenario",
            "egg",
            "--expert",
            "--fault",
            "squash",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("squash") && err.contains("over-squeeze"),
        "{err}"
    );
}

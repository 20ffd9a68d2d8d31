//! `generate` and `reward` from the command line: killed mid-run, the dataset holds
//! exactly the finished episodes and a re-run completes it; pyarrow and pandas read
//! what we wrote against its own info.json.

// tests: a failed unwrap is a failed test (the helpers below are not #[test] fns)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_haptic-twin"))
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("haptic-twin-dscli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn python() -> Option<PathBuf> {
    let p = std::env::var_os("HAPTIC_TWIN_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"));
    p.is_file().then_some(p)
}

fn committed(out: &Path) -> usize {
    std::fs::read(out.join("meta/info.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .and_then(|v| v["total_episodes"].as_u64())
        .unwrap_or(0) as usize
}

#[test]
fn killed_generation_leaves_its_finished_episodes_and_resumes() {
    let out = scratch("kill");
    let args = |o: &Path| {
        let mut c = bin();
        c.args([
            "generate",
            "--scenario",
            "jar",
            "--success",
            "5",
            "--faulty",
            "1",
            "--seed",
            "7",
            "--jobs",
            "1",
            "--out",
        ])
        .arg(o);
        c
    };
    let mut child = args(&out).spawn().unwrap();
    let t0 = Instant::now();
    while committed(&out) < 2 {
        assert!(
            t0.elapsed() < Duration::from_secs(300),
            "generation made no progress"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "finished before it could be killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL: no clean-up runs
    child.wait().unwrap();
    let ds = haptic_dataset::Dataset::open(&out).expect("the killed run left a readable dataset");
    let n = ds.episodes().len();
    assert!((2..6).contains(&n), "{n} episodes");
    for i in 0..n {
        let ep = ds
            .episode(i, None)
            .expect("every committed episode reads back");
        assert_eq!(ep.len(), ds.episodes()[i].length);
    }
    let st = args(&out).output().unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    assert!(
        String::from_utf8_lossy(&st.stderr).contains(&format!("{n} of 6 episodes already there"))
    );
    assert_eq!(committed(&out), 6);
    // the resumed dataset equals an uninterrupted one, byte for byte
    let fresh = scratch("fresh");
    assert!(args(&fresh).output().unwrap().status.success());
    for i in 0..6 {
        let f = format!("data/chunk-000/file-{i:03}.parquet");
        assert_eq!(
            std::fs::read(out.join(&f)).unwrap(),
            std::fs::read(fresh.join(&f)).unwrap(),
            "{f}"
        );
    }
    // the reward command writes its tables and a summary
    let r = bin()
        .args(["reward", "--dataset"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = String::from_utf8_lossy(&r.stdout);
    assert!(
        text.contains("success") && text.contains("calibration"),
        "{text}"
    );
    for f in ["calibration.json", "steps.parquet", "episodes.parquet"] {
        assert!(out.join("meta/rewards").join(f).is_file(), "{f}");
    }
    // info.json records the tactile sensor the maps were made with
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("meta/info.json")).unwrap()).unwrap();
    let sensor = &info["tactile_sensor"]["parameters"];
    assert_eq!(
        sensor["activation_n"].as_f64(),
        Some(haptic_sim::tactile::TactileConfig::default().activation_n),
        "{info}"
    );
    // a mid-grasp tactile picture, and a named refusal past the last frame
    let png = out.join("grasp.png");
    let o = bin()
        .args(["tactile", "show", "--dataset"])
        .arg(&out)
        .args(["--episode", "0", "--at", "grasp", "-o"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    let o = bin()
        .args(["tactile", "show", "--dataset"])
        .arg(&out)
        .args(["--episode", "0", "--frame", "99999", "-o"])
        .arg(&png)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("no frame 99999"), "{e}");
    // the commented default reward.toml needs no dataset
    let o = bin().args(["reward", "--print-config"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("calibrate_per_task = true"));
    // read by pyarrow + pandas against info.json
    match python() {
        None if std::env::var_os("CI").is_some() => {
            panic!("CI needs .venv/bin/python (scripts/setup-python.sh)")
        }
        None => eprintln!(
            "SKIP (pyarrow check): no Python with pyarrow (.venv/bin/python or HAPTIC_TWIN_PYTHON); scripts/test makes one"
        ),
        Some(py) => {
            let script =
                Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_lerobot.py");
            let o = Command::new(py).arg(script).arg(&out).output().unwrap();
            assert!(
                o.status.success(),
                "pyarrow check failed: {}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
            eprintln!("{}", String::from_utf8_lossy(&o.stdout));
        }
    }
    verify_finds_what_changed(&out, &fresh);
    std::fs::remove_dir_all(&out).ok();
    std::fs::remove_dir_all(&fresh).ok();
}

fn verify(dir: &Path) -> (bool, String) {
    let o = bin().args(["dataset", "verify"]).arg(dir).output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.success(), text)
}

/// `dataset verify` on the killed-and-resumed dataset (rewards added since) and on
/// an uninterrupted one, then on copies with one file truncated, edited or removed.
fn verify_finds_what_changed(resumed: &Path, fresh: &Path) {
    // 6 data files, the episodes and tasks tables, stats, info, the plan (+ 3 reward files)
    let (ok, text) = verify(resumed);
    assert!(ok && text.contains("14 of 14 recorded files"), "{text}");
    let (ok, text) = verify(fresh);
    assert!(ok && text.contains("11 of 11 recorded files"), "{text}");
    // the record is our own file: LeRobot's meta files are as they were
    let rec: serde_json::Value =
        serde_json::from_slice(&std::fs::read(fresh.join("meta/haptic_twin_files.json")).unwrap())
            .unwrap();
    let data0 = fresh.join("data/chunk-000/file-000.parquet");
    let bytes = std::fs::read(&data0).unwrap();
    assert_eq!(
        rec["files"]["data/chunk-000/file-000.parquet"]["sha256"],
        haptic_common::digest::sha256(&bytes).as_str()
    );
    // truncated
    std::fs::write(&data0, &bytes[..bytes.len() - 100]).unwrap();
    let (ok, text) = verify(fresh);
    assert!(
        !ok && text.contains("data/chunk-000/file-000.parquet: truncated"),
        "{text}"
    );
    std::fs::write(&data0, &bytes).unwrap();
    // one byte edited, same length
    let stats = fresh.join("meta/stats.json");
    let good = std::fs::read(&stats).unwrap();
    let mut edited = good.clone();
    let i = edited.iter().position(|b| b.is_ascii_digit()).unwrap();
    edited[i] = if edited[i] == b'9' {
        b'8'
    } else {
        edited[i] + 1
    };
    std::fs::write(&stats, &edited).unwrap();
    let (ok, text) = verify(fresh);
    assert!(!ok && text.contains("meta/stats.json: changed"), "{text}");
    std::fs::write(&stats, &good).unwrap();
    // removed, and a file nobody recorded
    let tasks = fresh.join("meta/tasks.parquet");
    let t = std::fs::read(&tasks).unwrap();
    std::fs::remove_file(&tasks).unwrap();
    std::fs::write(fresh.join("data/chunk-000/extra.parquet"), b"x").unwrap();
    let (ok, text) = verify(fresh);
    assert!(
        !ok && text.contains("meta/tasks.parquet: missing"),
        "{text}"
    );
    assert!(
        text.contains("data/chunk-000/extra.parquet: not in the record"),
        "{text}"
    );
    std::fs::write(&tasks, &t).unwrap();
    std::fs::remove_file(fresh.join("data/chunk-000/extra.parquet")).unwrap();
    assert!(verify(fresh).0);
    // a dataset without a record is named as such
    std::fs::remove_file(fresh.join("meta/haptic_twin_files.json")).unwrap();
    let (ok, text) = verify(fresh);
    assert!(!ok && text.contains("no digests recorded"), "{text}");
}

#[test]
fn bad_generate_and_reward_arguments_name_what_is_wrong() {
    let cases: [(&[&str], &str); 7] = [
        (
            &[
                "generate",
                "--scenario",
                "jar",
                "--success",
                "1",
                "--out",
                "/tmp/x",
                "--shard",
                "2/2",
            ],
            "0..N",
        ),
        (
            &[
                "generate",
                "--scenario",
                "jar",
                "--success",
                "1",
                "--out",
                "/tmp/x",
                "--cameras",
                "front",
            ],
            "unknown camera `front`",
        ),
        (
            &[
                "generate",
                "--scenario",
                "jar",
                "--success",
                "1",
                "--out",
                "/tmp/x",
                "--size",
                "12",
            ],
            "WxH",
        ),
        (
            &[
                "generate",
                "--scenario",
                "nope",
                "--success",
                "1",
                "--out",
                "/tmp/haptic-nope",
            ],
            "unknown scenario",
        ),
        (
            &["reward", "--dataset", "/nonexistent/ds"],
            "no such dataset folder",
        ),
        (
            &[
                "generate",
                "--paper",
                "--out",
                "/tmp/x",
                "--exec-noise",
                "-1",
            ],
            "--exec-noise -1: must be a number of degrees in 0..10",
        ),
        (
            &[
                "generate",
                "--paper",
                "--out",
                "/tmp/x",
                "--exec-noise",
                "NaN",
            ],
            "--exec-noise NaN",
        ),
    ];
    for (args, want) in cases {
        let o = bin().args(args).output().unwrap();
        assert!(!o.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn other_peoples_lerobot_datasets_read_and_get_named_errors() {
    let Some(py) = python() else {
        if std::env::var_os("CI").is_some() {
            panic!("CI needs .venv/bin/python (scripts/setup-python.sh)");
        }
        eprintln!("SKIP (foreign dataset): no Python with pyarrow and pandas");
        return;
    };
    let out = scratch("foreign");
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/write_foreign_lerobot.py");
    let o = Command::new(py).arg(script).arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ds = haptic_dataset::Dataset::open(&out).unwrap();
    assert_eq!(ds.tasks(), ["Pick up the cube.".to_string()]);
    assert_eq!(ds.episodes().len(), 2);
    assert!(ds.episodes()[0].outcome.is_none());
    // episode 1 shares the data file with episode 0: only its own rows come back
    let ep = ds.episode(1, None).unwrap();
    assert_eq!(ep.len(), 4);
    let state = ep.rows_f32("observation.state", 6).unwrap();
    assert_eq!(state[0], [3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
    assert_eq!(ep.numbers("index").unwrap(), &[3.0, 4.0, 5.0, 6.0]);
    // commands that need tactile columns say which one, and where
    let r = bin()
        .args(["reward", "--dataset"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("observation.tactile") && err.contains(&out.display().to_string()),
        "{err}"
    );
    let info = bin().args(["dataset", "info"]).arg(&out).output().unwrap();
    assert!(
        info.status.success(),
        "{}",
        String::from_utf8_lossy(&info.stderr)
    );
    assert!(String::from_utf8_lossy(&info.stdout).contains("2 episodes, 7 frames"));
    std::fs::remove_dir_all(&out).ok();
}

/// `dataset bench --json`: rates for the no-camera and camera runs, and the software
/// rasterizer's thread setting in effect (haptic-twin's `0` unless the user set one).
#[test]
fn dataset_bench_reports_the_camera_share_and_rasterizer_threads() {
    let run = |lp: Option<&str>| -> serde_json::Value {
        let mut c = bin();
        c.args([
            "dataset",
            "bench",
            "--episodes",
            "1",
            "--rounds",
            "1",
            "--camera-episodes",
            "1",
            "--json",
        ]);
        match lp {
            Some(v) => c.env("LP_NUM_THREADS", v),
            None => c.env_remove("LP_NUM_THREADS"),
        };
        let out = c.output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let v = run(None);
    assert_eq!(v["llvmpipe_threads"], "0", "{v}");
    let share = v["cameras_over_no_cameras"].as_f64().unwrap();
    assert!(share > 0.0 && share < 1.0, "cameras cost nothing? {v}");
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 3, "{v}");
    assert!(
        runs[2]["times"]["stages"]["render_s"].as_f64().unwrap() > 0.0,
        "{v}"
    );
    // a user's own setting is kept
    assert_eq!(run(Some("2"))["llvmpipe_threads"], "2");
}

//! `haptic-twin object probe` end to end: the three task objects squeezed to failure,
//! the table and the grip windows printed, the chart, the samples and the tactile maps
//! written; a compliant jar's window is several gripper units where a rigid one (the
//! jar as it was, `elastic_plastic`) has none; bad arguments are refused by name.

// tests: a failed unwrap is a failed test (the helpers below are not #[test] fns)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::{Command, Output};

fn probe(args: &[&str], out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_haptic-twin"))
        .args(["object", "probe", "--out"])
        .arg(out)
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn probes_the_three_objects_and_writes_chart_samples_and_maps() {
    let dir = tempfile::tempdir().unwrap();
    let o = probe(&["--json"], dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let objects = v.as_array().unwrap();
    assert_eq!(objects.len(), 3);
    let by = |name: &str| objects.iter().find(|p| p["object"] == name).unwrap();
    // the jar dents inside LeRobot's 29.4 N and leaves a window of several units
    let jar = by("jar");
    let dent = jar["damage_n"].as_f64().unwrap();
    assert!(dent > 10.0 && dent < 29.4, "jar dented at {dent} N");
    assert!(jar["window_units"].as_f64().unwrap() > 4.0, "{jar}");
    assert!(jar["residual_mm"].as_f64().unwrap() > 1.0);
    // the pack cracks at its 15 N and its window is over two units
    let waffles = by("waffles");
    assert!((waffles["damage_n"].as_f64().unwrap() - 15.0).abs() < 1.0);
    assert!(waffles["window_units"].as_f64().unwrap() > 2.5, "{waffles}");
    // the egg breaks at its strength
    assert!((by("egg")["damage_n"].as_f64().unwrap() - 36.0).abs() < 2.0);
    for name in ["squeeze.png", "jar-squeeze.csv", "waffles-tactile.png"] {
        assert!(dir.path().join(name).is_file(), "{name} not written");
    }
    let csv = std::fs::read_to_string(dir.path().join("jar-squeeze.csv")).unwrap();
    assert!(csv.starts_with("t_s,command_mm,deflection_mm,force_n"));
    assert!(csv.lines().count() > 100);
    assert!(
        csv.contains(",deformed,"),
        "the jar's samples never show the dent"
    );
}

#[test]
fn a_rigid_jar_has_no_window_and_a_table_is_printed() {
    let dir = tempfile::tempdir().unwrap();
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/jar.toml"))
            .unwrap();
    let line = text.lines().find(|l| l.starts_with("damage = {")).unwrap();
    let rigid = text.replace(
        line,
        r#"damage = { kind = "elastic_plastic", yield_n = 25.0, plastic_m_per_n = 5e-5, tolerance_m = 0.001 }"#,
    );
    let path = dir.path().join("rigid-jar.toml");
    std::fs::write(&path, rigid).unwrap();
    let o = probe(
        &["--scenario", path.to_str().unwrap()],
        &dir.path().join("out"),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("deflection (mm)   twin (N)   reference (N)"),
        "{out}"
    );
    assert!(out.contains("no damage up to the probe's force"), "{out}");
    assert!(out.contains("grip window: unbounded above"), "{out}");
}

#[test]
fn bad_arguments_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let o = probe(&["--scenario", "teapot"], dir.path());
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("teapot"));
    let o = probe(&["--max-force", "90"], dir.path());
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("max_force_n") && err.contains("58.8"), "{err}");
}

//! `haptic-twin sweep` end to end: a grid over two parameters of the expert on the
//! jar writes its table, JSON, Markdown and a chart per parameter; the grids' shared
//! nominal point runs once; the rates move as the physics says (a jar at a tenth of
//! its strength dents); a resumed sweep runs nothing and writes the same report; bad
//! ranges are refused by name before anything is written.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::{Command, Output, Stdio};

fn sweep(out: &Path, params: &str, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_haptic-twin"))
        .args([
            "sweep",
            "--policy",
            "expert",
            "--scenario",
            "jar",
            "--trials",
            "2",
            "--seed",
            "3",
            "--jobs",
            "2",
            "--param",
            params,
        ])
        .arg("--out")
        .arg(out)
        .args(extra)
        .stdout(Stdio::null())
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn a_grid_sweep_writes_its_report_resumes_and_refuses_bad_ranges() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sweep");
    let o = sweep(&out, "strength=0.1..1:2,kp=1..2:2", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "sweep.md",
        "sweep.csv",
        "sweep.json",
        "sweep_strength.png",
        "sweep_kp.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let png = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(out.join("sweep_strength.png")).unwrap(),
    ))
    .read_info()
    .unwrap();
    assert!(png.info().width > 400, "{}", png.info().width);
    // four grid points, the nominal one (strength 1, kp 1) run once
    let points = std::fs::read_dir(out.join("points")).unwrap().count();
    assert_eq!(points, 3);
    assert!(
        stderr(&o).contains("6 trials (6 run now)"),
        "{}",
        stderr(&o)
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("sweep.json")).unwrap()).unwrap();
    let strength = &json["axes"][0];
    assert_eq!(strength["param"], "strength");
    let levels = strength["policies"][0][1].as_array().unwrap();
    let all: Vec<(f64, u64)> = levels
        .iter()
        .filter(|l| l["task"] == "all")
        .map(|l| {
            (
                l["value"].as_f64().unwrap(),
                l["successes"].as_u64().unwrap(),
            )
        })
        .collect();
    // a tenth of the jar's strength dents under the expert's grip; the jar's own holds
    assert_eq!(all, vec![(0.1, 0), (1.0, 2)]);
    let first = &json["sensitivity"][0];
    assert_eq!(
        (first["param"].as_str(), first["swing"].as_f64()),
        (Some("strength"), Some(1.0))
    );
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert!(
        csv.starts_with("parameter,value,policy,task,successes,trials,rate,wilson_lo,wilson_hi\n")
    );
    assert!(csv.contains("strength,0.1,expert,jar,0,2,0,"), "{csv}");

    // resumed: every trial read back, nothing run, the same report
    let before = std::fs::read(out.join("sweep.json")).unwrap();
    let o = sweep(&out, "strength=0.1..1:2,kp=1..2:2", &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("6 trials (0 run now)"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read(out.join("sweep.json")).unwrap(), before);
    // without --resume, the finished points are not overwritten
    let o = sweep(&out, "strength=0.1..1:2,kp=1..2:2", &[]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--resume"), "{}", stderr(&o));

    // bad ranges: refused by name, nothing written
    for (param, want) in [
        ("strength=2..1", "min 2 > max 1"),
        ("gravity=1..2", "no parameter `gravity`"),
        ("mass=nan..1", "not a finite range"),
        ("camera_mm=0..500", "outside what the physics accepts"),
        ("strength=0.5..1.5:1", "2..1000 points"),
    ] {
        let fresh = tmp.path().join("bad");
        let o = sweep(&fresh, param, &[]);
        assert!(!o.status.success(), "{param}");
        assert!(stderr(&o).contains(want), "{param}: {}", stderr(&o));
        assert!(!fresh.exists(), "{param}: wrote {}", fresh.display());
    }
}

#[test]
fn a_latin_hypercube_sweeps_every_parameter_at_once() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("latin");
    let o = sweep(&out, "strength=0.1..1,kp=0.9..1.1", &["--latin", "4"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(json["design"], "latin");
    let points = json["points"].as_array().unwrap();
    assert_eq!(points.len(), 4);
    // each point sets both parameters; each parameter's four values fall in its four strata
    for (k, (lo, hi)) in [(0, (0.1, 1.0)), (1, (0.9, 1.1))] {
        let mut strata: Vec<usize> = points
            .iter()
            .map(|p| {
                let v = p[k][1].as_f64().unwrap();
                ((v - lo) / (hi - lo) * 4.0).floor() as usize
            })
            .collect();
        strata.sort();
        assert_eq!(strata, vec![0, 1, 2, 3], "{}", points[0][k][0]);
    }
    let ranked: Vec<&str> = json["sensitivity"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["param"].as_str().unwrap())
        .collect();
    assert_eq!(ranked.len(), 2);
    assert!(
        std::fs::read_to_string(out.join("sweep.md"))
            .unwrap()
            .contains("latin design, 4 points")
    );
}

//! `eval --shard I/N` and `eval merge` end to end: the shards' trials merged give the
//! report one unsharded run writes, byte for byte, whatever `--jobs` each shard ran
//! with; an incomplete set of shards, or shards of different command lines, are
//! refused by name before anything is written.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::{Command, Output, Stdio};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_haptic-twin"))
}

/// `eval` of the expert on jar and egg, 3 trials each from seed 5, into `out`.
fn eval(out: &Path, trials: &str, extra: &[&str]) -> Output {
    bin()
        .args([
            "eval",
            "--policy",
            "expert",
            "--scenario",
            "jar,egg",
            "--seed",
            "5",
            "--trials",
            trials,
        ])
        .arg("--out")
        .arg(out)
        .args(extra)
        .stdout(Stdio::null())
        .output()
        .unwrap()
}

fn merge(shards: &[&Path], out: &Path) -> Output {
    bin()
        .args(["eval", "merge"])
        .args(shards)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn merged_shards_write_the_unsharded_report() {
    let root = std::env::temp_dir().join(format!("haptic-twin-eval-shard-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let (s0, s1, s2) = (root.join("s0"), root.join("s1"), root.join("s2"));
    for (dir, shard, jobs) in [(&s0, "0/3", "1"), (&s1, "1/3", "2"), (&s2, "2/3", "1")] {
        let o = eval(dir, "3", &["--shard", shard, "--jobs", jobs]);
        let e = stderr(&o);
        assert!(o.status.success(), "{e}");
        assert!(e.contains("2 of the evaluation's 6 trials"), "{e}");
        assert!(
            !dir.join("report.json").exists(),
            "a shard writes no report"
        );
    }
    // two of three shards: refused, nothing written
    let partial = root.join("partial");
    let o = merge(&[&s0, &s2], &partial);
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("hold 4 of the evaluation's 6 trials"),
        "{e}"
    );
    assert!(!partial.exists(), "a refused merge writes nothing");
    // a shard of another command line: refused by its arguments
    let other = root.join("other");
    assert!(eval(&other, "2", &["--shard", "0/1"]).status.success());
    let o = merge(&[&s0, &other], &root.join("mixed"));
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("--trials 2") && e.contains("share their arguments"),
        "{e}"
    );
    // all three, in any order, against one unsharded run
    let merged = root.join("merged");
    let o = merge(&[&s2, &s0, &s1], &merged);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        !merged.join("trials").exists(),
        "the gathered journal is removed"
    );
    let whole = root.join("whole");
    assert!(eval(&whole, "3", &["--jobs", "2"]).status.success());
    for f in [
        "report.json",
        "trials.csv",
        "table.csv",
        "report.md",
        "junit.xml",
        "success_rate.png",
    ] {
        assert!(
            std::fs::read(merged.join(f)).unwrap() == std::fs::read(whole.join(f)).unwrap(),
            "{f} differs"
        );
    }
    // a merge into a folder holding a report is refused
    let o = merge(&[&s0, &s1, &s2], &merged);
    assert!(!o.status.success() && stderr(&o).contains("already holds an evaluation"));
    let _ = std::fs::remove_dir_all(&root);
}

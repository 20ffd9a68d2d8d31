//! The rules of ARCHITECTURE.md, checked: each crate depends only on the crates of
//! lower layers (from `cargo metadata`), `reward` builds without MuJoCo, no crate's
//! modules import each other in a circle (`scripts/check-module-cycles.py`), and no
//! source file outside tests is over 600 lines.

// tests: a failed unwrap is a failed test (the helpers below are not #[test] fns)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The workspace crates each crate may depend on (normal dependencies), as
/// ARCHITECTURE.md's table says.
fn allowed() -> BTreeMap<&'static str, &'static [&'static str]> {
    BTreeMap::from([
        ("haptic-common", &[][..]),
        ("haptic-sim", &["haptic-common"][..]),
        ("haptic-reward", &["haptic-common"][..]),
        ("haptic-policy", &["haptic-common"][..]),
        (
            "haptic-dataset",
            &["haptic-common", "haptic-reward", "haptic-policy"][..],
        ),
        ("haptic-remote", &["haptic-policy"][..]),
        (
            "haptic-tasks",
            &[
                "haptic-common",
                "haptic-sim",
                "haptic-dataset",
                "haptic-reward",
                "haptic-policy",
            ][..],
        ),
        (
            "haptic-training",
            &[
                "haptic-common",
                "haptic-dataset",
                "haptic-reward",
                "haptic-policy",
            ][..],
        ),
        (
            "haptic-viz",
            &[
                "haptic-common",
                "haptic-sim",
                "haptic-tasks",
                "haptic-dataset",
                "haptic-reward",
                "haptic-policy",
            ][..],
        ),
        (
            "haptic-eval",
            &[
                "haptic-common",
                "haptic-sim",
                "haptic-tasks",
                "haptic-dataset",
                "haptic-reward",
                "haptic-policy",
                "haptic-viz",
            ][..],
        ),
        (
            "haptic-twin-py",
            &[
                "haptic-common",
                "haptic-sim",
                "haptic-tasks",
                "haptic-dataset",
                "haptic-reward",
                "haptic-policy",
                "haptic-eval",
            ][..],
        ),
    ])
}

fn metadata() -> serde_json::Value {
    let o = Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Normal (not dev or build) dependencies of each workspace package.
fn workspace_deps(meta: &serde_json::Value) -> BTreeMap<String, BTreeSet<String>> {
    meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let deps = p["dependencies"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|d| d["kind"].is_null())
                .map(|d| d["name"].as_str().unwrap().to_string())
                .collect();
            (p["name"].as_str().unwrap().to_string(), deps)
        })
        .collect()
}

#[test]
fn each_crate_depends_only_on_lower_layers() {
    let deps = workspace_deps(&metadata());
    let allowed = allowed();
    for (name, ok) in &allowed {
        let d = deps
            .get(*name)
            .unwrap_or_else(|| panic!("{name} is not in the workspace"));
        let ours: BTreeSet<&str> = d
            .iter()
            .map(String::as_str)
            .filter(|n| n.starts_with("haptic-"))
            .collect();
        let extra: Vec<_> = ours.iter().filter(|n| !ok.contains(n)).collect();
        assert!(
            extra.is_empty(),
            "{name} depends on {extra:?}, which ARCHITECTURE.md does not allow"
        );
    }
    // every workspace crate but the root is listed
    for name in deps.keys().filter(|n| *n != "haptic-twin") {
        assert!(
            allowed.contains_key(name.as_str()),
            "{name} is missing from ARCHITECTURE.md's table"
        );
    }
    // the stages that must never see the twin
    for name in [
        "haptic-reward",
        "haptic-training",
        "haptic-policy",
        "haptic-remote",
    ] {
        for twin in ["haptic-sim", "haptic-tasks", "mujoco-rs"] {
            assert!(!deps[name].contains(twin), "{name} depends on {twin}");
        }
    }
}

#[test]
fn reward_builds_without_mujoco() {
    // the whole dependency tree of haptic-reward, dev-dependencies included
    let o = Command::new(env!("CARGO"))
        .args([
            "tree",
            "--offline",
            "-p",
            "haptic-reward",
            "--edges",
            "normal,dev,build",
            "--prefix",
            "none",
        ])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let tree = String::from_utf8_lossy(&o.stdout);
    for heavy in ["mujoco-rs", "glutin", "haptic-sim", "arrow", "candle-core"] {
        assert!(
            !tree.lines().any(|l| l.starts_with(&format!("{heavy} "))),
            "haptic-reward pulls in {heavy}:\n{tree}"
        );
    }
}

#[test]
fn no_module_imports_its_importer() {
    let o = Command::new("python3")
        .arg(root().join("scripts/check-module-cycles.py"))
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if p.is_dir() {
            if !["target", "tests", ".git", ".venv", ".mujoco"].contains(&name.as_str()) {
                sources(&p, out);
            }
        } else if name.ends_with(".rs") && name != "tests.rs" {
            out.push(p);
        }
    }
}

#[test]
fn no_source_file_is_over_600_lines() {
    let mut files = vec![];
    sources(&root(), &mut files);
    assert!(files.len() > 50, "found only {} files", files.len());
    let long: Vec<String> = files
        .iter()
        .filter_map(|p| {
            let n = std::fs::read_to_string(p).unwrap().lines().count();
            (n > 600).then(|| format!("{} ({n} lines)", p.display()))
        })
        .collect();
    assert!(long.is_empty(), "over 600 lines: {long:?}");
}

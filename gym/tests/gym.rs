//! The Python package's tests (`gym/tests/python/`, pytest), run from `cargo test`:
//! the extension built by `cargo build -p haptic-twin-py` (`target/<profile>/lib_internal.so`,
//! which scripts/test builds first: `cargo test` does not build a cdylib) and the
//! package's Python sources are staged into `target/gym-python/`, which goes first on
//! `PYTHONPATH`, so the tests always load this checkout's code and nothing is built
//! twice. The Python is `HAPTIC_TWIN_PYTHON`, else the checkout's `.venv/bin/python`
//! (with gymnasium and pytest: `scripts/setup-python.sh`); without one the tests say
//! SKIP, and fail under CI. The expert test also runs `haptic-twin rollout` from the
//! same target folder when it is built there (`cargo test --workspace` builds it), and
//! the trained-policy test needs it (generate, train, eval).

// tests: a failed unwrap is a failed test
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `target/<profile>/`: the test binary lives in its `deps/`.
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().unwrap().parent().unwrap().to_path_buf()
}

/// The Python to run the tests with, when it has gymnasium and pytest.
fn python() -> Option<PathBuf> {
    let py = std::env::var_os("HAPTIC_TWIN_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join(".venv/bin/python"));
    let ok = Command::new(&py)
        .args(["-c", "import gymnasium, pytest, numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    ok.then_some(py)
}

/// The staged package folder (made once per test process).
fn staged() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let lib = profile_dir().join("lib_internal.so");
        let build = "`cargo build -p haptic-twin-py` builds it (scripts/test does, before `cargo test`: cargo test does not build a cdylib)";
        assert!(lib.is_file(), "{} is missing: {build}", lib.display());
        // an extension older than the crate's sources would test other code
        let built = std::fs::metadata(&lib).unwrap().modified().unwrap();
        for dir in ["gym/src", "eval/src/runner"] {
            for e in std::fs::read_dir(root().join(dir)).unwrap().flatten() {
                let changed = e.metadata().unwrap().modified().unwrap();
                assert!(
                    changed <= built,
                    "{} is older than {}: {build}",
                    lib.display(),
                    e.path().display()
                );
            }
        }
        // one folder per test process; earlier runs' folders go
        let parent = profile_dir().join("gym-python");
        for e in std::fs::read_dir(&parent).into_iter().flatten().flatten() {
            let _ = std::fs::remove_dir_all(e.path());
        }
        let dir = parent.join(std::process::id().to_string());
        let pkg = dir.join("gym_haptic_twin");
        std::fs::create_dir_all(&pkg).unwrap();
        let src = root().join("gym/python/gym_haptic_twin");
        for e in std::fs::read_dir(&src).unwrap().flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "py") {
                std::fs::copy(&p, pkg.join(p.file_name().unwrap())).unwrap();
            }
        }
        // a link, not a 28 MB copy (a copy where the folder is on another disk)
        let so = pkg.join("_internal.abi3.so");
        if std::fs::hard_link(&lib, &so).is_err() {
            std::fs::copy(&lib, &so).unwrap();
        }
        dir
    })
}

/// Runs one file of `gym/tests/python/` with pytest; asserts that every test passed.
fn pytest(file: &str) {
    let Some(py) = python() else {
        let msg = format!(
            "SKIP ({file}): no Python with gymnasium and pytest (.venv/bin/python or HAPTIC_TWIN_PYTHON); scripts/setup-python.sh makes one"
        );
        assert!(std::env::var_os("CI").is_none(), "CI needs it: {msg}");
        eprintln!("{msg}");
        return;
    };
    let tests = root().join("gym/tests/python");
    let mut cmd = Command::new(py);
    cmd.args(["-m", "pytest", "-q", "-p", "no:cacheprovider", "-rA"])
        .arg(tests.join(file))
        .env("PYTHONPATH", staged())
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .current_dir(&tests);
    let bin = profile_dir().join("haptic-twin");
    if bin.is_file() {
        cmd.env("HAPTIC_TWIN_BIN", bin);
    }
    let o = cmd.output().unwrap();
    let out = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "pytest {file} failed:\n{out}");
    assert!(
        out.contains(" passed") && !out.contains(" skipped"),
        "pytest {file}:\n{out}"
    );
    eprintln!("{out}");
}

#[test]
fn check_env_passes_for_every_task() {
    pytest("test_check_env.py");
}

#[test]
fn vector_envs_run_jar_episodes_to_their_end() {
    pytest("test_vector.py");
}

#[test]
fn expert_replay_reproduces_the_rust_rollout() {
    pytest("test_expert.py");
}

#[test]
fn actions_are_checked_and_seeds_set_the_world() {
    pytest("test_actions.py");
}

#[test]
fn a_trained_policy_from_python_runs_evals_trials() {
    if !profile_dir().join("haptic-twin").is_file() {
        let msg = "SKIP (test_policy.py): the haptic-twin binary is not built in this target folder (cargo test --workspace builds it)";
        assert!(std::env::var_os("CI").is_none(), "CI needs it: {msg}");
        eprintln!("{msg}");
        return;
    }
    pytest("test_policy.py");
}

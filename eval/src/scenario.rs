//! Scenarios: one commented TOML file per task (`scenarios/*.toml`).
//!
//! `--scenario` takes a name (a file in the scenarios folder) or a path, so users can
//! write their own. Unknown keys are errors; every error names the file and the key.

use std::path::{Path, PathBuf};

use haptic_sim::{ObjectSpec, SceneSpec};
use serde::Deserialize;

use crate::error::{EvalError, Result};

/// A task scenario as written in its TOML file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (`jar`, `waffles`, `egg`).
    pub name: String,
    /// The language instruction given to the policy, verbatim from the paper.
    pub instruction: String,
    /// Policy control rate (Hz).
    #[serde(default = "default_control_hz")]
    pub control_hz: f64,
    /// Episode time limit (s).
    pub time_limit_s: f64,
    /// Objects on the table.
    #[serde(default)]
    pub objects: Vec<ObjectSpec>,
    /// Where the file was read from.
    #[serde(skip)]
    pub path: PathBuf,
}

fn default_control_hz() -> f64 {
    30.0
}

/// The folder of built-in scenarios: `HAPTIC_TWIN_SCENARIOS`, else the checkout's
/// `scenarios/`.
pub fn scenarios_dir() -> PathBuf {
    if let Some(p) = std::env::var_os("HAPTIC_TWIN_SCENARIOS") {
        return PathBuf::from(p);
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

/// Names of the scenarios in the built-in folder, sorted.
pub fn known_scenarios() -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(scenarios_dir())
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let p = e.path();
            (p.extension()? == "toml").then(|| p.file_stem()?.to_str().map(str::to_string))?
        })
        .collect();
    names.sort();
    names
}

impl Scenario {
    /// A scenario by name (`jar`) or by path (`my/task.toml`).
    pub fn resolve(name_or_path: &str) -> Result<Self> {
        let as_path = Path::new(name_or_path);
        if name_or_path.ends_with(".toml") || as_path.components().count() > 1 {
            return Self::load(as_path);
        }
        let path = scenarios_dir().join(format!("{name_or_path}.toml"));
        if !path.is_file() {
            return Err(EvalError::UnknownScenario {
                name: name_or_path.to_string(),
                known: known_scenarios().join(", "),
            });
        }
        Self::load(&path)
    }

    /// Reads and checks a scenario file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| EvalError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses scenario text; `path` is only used in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let bad = |message: String| EvalError::Scenario {
            path: path.to_path_buf(),
            message,
        };
        let mut s: Scenario = toml::from_str(text).map_err(|e| bad(toml_message(&e)))?;
        s.path = path.to_path_buf();
        if !(s.control_hz > 0.0 && s.control_hz <= 600.0) {
            return Err(bad(format!(
                "key `control_hz`: {} is out of range (allowed: 0 < control_hz <= 600)",
                s.control_hz
            )));
        }
        if !(s.time_limit_s > 0.0 && s.time_limit_s <= 600.0) {
            return Err(bad(format!(
                "key `time_limit_s`: {} is out of range (allowed: 0 < time_limit_s <= 600)",
                s.time_limit_s
            )));
        }
        // object checks live with the scene: compile the spec once to surface them here
        s.scene_spec()
            .to_element()
            .map_err(|e| bad(e.to_string()))?;
        Ok(s)
    }

    /// The scene: the paper's platform with this scenario's objects.
    pub fn scene_spec(&self) -> SceneSpec {
        SceneSpec::paper().with_objects(self.objects.clone())
    }
}

/// toml's message, flattened to one line with its key path and position.
fn toml_message(e: &toml::de::Error) -> String {
    let msg = e.message().trim().to_string();
    match e.span() {
        Some(span) => format!("{msg} (at byte {}..{})", span.start, span.end),
        None => msg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_key_names_the_key_and_file() {
        let err = Scenario::parse(
            "name = \"x\"\ninstruction = \"y\"\ntime_limit_s = 10\ncolour = 3\n",
            Path::new("my.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("my.toml"), "{err}");
        assert!(err.contains("colour"), "{err}");
    }

    #[test]
    fn out_of_range_value_is_refused() {
        let err = Scenario::parse(
            "name = \"x\"\ninstruction = \"y\"\ntime_limit_s = -1\n",
            Path::new("t.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("time_limit_s") && err.contains("allowed"),
            "{err}"
        );
    }

    #[test]
    fn unknown_name_lists_known_scenarios() {
        let err = Scenario::resolve("no_such_task").unwrap_err().to_string();
        assert!(err.contains("no_such_task"), "{err}");
        assert!(err.contains("jar"), "{err}");
    }
}

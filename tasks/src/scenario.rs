//! Scenarios: one commented TOML file per task (`scenarios/*.toml`).
//!
//! `--scenario` takes a name (a file in the scenarios folder) or a path, so users can
//! write their own. Unknown keys are errors; every error names the file and the key.

use std::path::{Path, PathBuf};

use haptic_sim::{FixtureSpec, ObjectSpec, SceneSpec};
use serde::Deserialize;

use crate::error::{Result, TaskError};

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
    /// Static furniture (the box, the tray).
    #[serde(default)]
    pub fixtures: Vec<FixtureSpec>,
    /// What the task asks for and how success is judged.
    pub task: TaskSpec,
    /// Per-episode randomisation.
    #[serde(default)]
    pub randomize: Randomize,
    /// The scripted expert's settings.
    pub expert: ExpertSpec,
    /// Robot settings of the rig (servo configuration).
    #[serde(default)]
    pub robot: RobotSettings,
    /// Camera rendering quality (`[render]`; all costs off by default).
    #[serde(default)]
    pub render: haptic_sim::camera::RenderSpec,
    /// Changes to the cameras and lights (`eval --perturb`'s camera and light
    /// parameters; not read from the file): none for the rig's view.
    #[serde(skip)]
    pub view: haptic_sim::scene::ViewJitter,
    /// Where the file was read from.
    #[serde(skip)]
    pub path: PathBuf,
}

fn default_control_hz() -> f64 {
    30.0
}

/// The object to move and where it must end.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Name of the object to pick (one of `objects`).
    pub object: String,
    /// Centre of the target region on the table (m).
    pub target_centre: [f64; 2],
    /// Half extents of the target region (m): the object's centre must end inside.
    pub target_half: [f64; 2],
    /// An egg carton (fixture name) whose lid must end open: the left arm opens it
    /// first.
    #[serde(default)]
    pub lid: Option<String>,
}

/// Per-episode randomisation, drawn from the episode's seed.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Randomize {
    /// Largest shift of each object's initial x and y (m), uniform.
    pub position_m: f64,
    /// Largest turn of each object about z (rad), uniform.
    pub yaw_rad: f64,
    /// Range of the factor on each object's failure threshold (strength, crack
    /// load or yield).
    pub strength_scale: [f64; 2],
    /// Range of the factor on each object's mass.
    pub mass_scale: [f64; 2],
}

impl Default for Randomize {
    fn default() -> Self {
        Randomize {
            position_m: 0.0,
            yaw_rad: 0.0,
            strength_scale: [1.0, 1.0],
            mass_scale: [1.0, 1.0],
        }
    }
}

/// How the scripted expert grasps (top-down is out of reach above 8 cm, so it
/// grasps from the side, closing horizontally).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpertSpec {
    /// Height of the tool point above the table when grasping (m).
    pub grasp_height_m: f64,
    /// Normal force each pad is regulated to while holding (N).
    pub grip_force_n: f64,
    /// Height the object is lifted by before carrying (m).
    pub lift_m: f64,
    /// `side` (approach horizontally, for tall objects) or `top` (from above, for
    /// flat ones).
    #[serde(default)]
    pub approach: Approach,
    /// How far past the object each finger opens before the approach (m; the
    /// gripper's full opening caps it). Default 8 mm.
    #[serde(default = "default_open_margin")]
    pub open_margin_m: f64,
}

fn default_open_margin() -> f64 {
    0.008
}

/// Settings of the rig's servos that LeRobot's set-up writes (not the hardware).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSettings {
    /// Share of the gripper servo's stall torque in use, (0, 1]: LeRobot's SO-101
    /// set-up writes 50 % (29.4 N a finger on the parallel gripper; 1.0 is the servo's
    /// full 58.8 N).
    pub gripper_torque_limit: f64,
    /// Multipliers of every servo's position gain kp and damping kv, each in
    /// [0.1, 10] (1, 1: the STS3215's own): servos tuned differently.
    pub servo_gain_scale: [f64; 2],
    /// Multiplier of the fingertip pads' sliding friction (1.2), in [0.05, 5]: worn or
    /// dusty pads. The compliant objects' wall plates meet the pads with it too.
    pub pad_friction_scale: f64,
}

impl Default for RobotSettings {
    fn default() -> Self {
        RobotSettings {
            gripper_torque_limit: haptic_sim::robot::LEROBOT_GRIPPER_TORQUE_LIMIT,
            servo_gain_scale: [1.0, 1.0],
            pad_friction_scale: 1.0,
        }
    }
}

/// The expert's approach direction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Approach {
    /// Horizontally, at the grasp height (tall objects: the jar, the egg).
    #[default]
    Side,
    /// From above (flat objects: the waffle pack).
    Top,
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

/// `(name, instruction)` of every shipped scenario that reads, for naming the tasks
/// of datasets without our `scenario` column (`Dataset::name_tasks`).
pub fn instructions() -> Vec<(String, String)> {
    known_scenarios()
        .into_iter()
        .filter_map(|name| Some((name.clone(), Scenario::resolve(&name).ok()?.instruction)))
        .collect()
}

impl Scenario {
    /// A scenario by name (`jar`) or by path (`my/task.toml`).
    pub fn resolve(name_or_path: &str) -> Result<Self> {
        Self::load(&Self::source(name_or_path)?)
    }

    /// The file [`Scenario::resolve`] reads for `name_or_path`: a path as given (one
    /// ending `.toml` or naming a folder), else `NAME.toml` in [`scenarios_dir`]; an
    /// unknown name is refused.
    pub fn source(name_or_path: &str) -> Result<PathBuf> {
        let as_path = Path::new(name_or_path);
        if name_or_path.ends_with(".toml") || as_path.components().count() > 1 {
            return Ok(as_path.to_path_buf());
        }
        let path = scenarios_dir().join(format!("{name_or_path}.toml"));
        if !path.is_file() {
            return Err(TaskError::UnknownScenario {
                name: name_or_path.to_string(),
                known: known_scenarios().join(", "),
            });
        }
        Ok(path)
    }

    /// Reads and checks a scenario file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| TaskError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses scenario text; `path` is only used in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let bad = |message: String| TaskError::Scenario {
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
        s.check_task_settings().map_err(bad)?;
        // object checks live with the scene: compile the spec once to surface them here
        s.scene_spec()
            .to_element()
            .map_err(|e| bad(e.to_string()))?;
        Ok(s)
    }

    /// Range checks of the task, randomisation and expert keys.
    fn check_task_settings(&self) -> std::result::Result<(), String> {
        let r = &self.randomize;
        if !(r.position_m >= 0.0 && r.position_m <= 0.1) {
            return Err(format!(
                "key `randomize.position_m`: {} is out of range (allowed: 0..=0.1)",
                r.position_m
            ));
        }
        if !(r.yaw_rad >= 0.0 && r.yaw_rad <= std::f64::consts::PI) {
            return Err(format!(
                "key `randomize.yaw_rad`: {} is out of range (allowed: 0..=pi)",
                r.yaw_rad
            ));
        }
        for (key, [lo, hi]) in [
            ("strength_scale", r.strength_scale),
            ("mass_scale", r.mass_scale),
        ] {
            if !(lo > 0.0 && lo <= hi && hi <= 10.0) {
                return Err(format!(
                    "key `randomize.{key}`: [{lo}, {hi}] is out of range (allowed: 0 < lo <= hi <= 10)"
                ));
            }
        }
        let l = self.robot.gripper_torque_limit;
        if !(l > 0.0 && l <= 1.0) {
            return Err(format!(
                "key `robot.gripper_torque_limit`: {l} is out of range (allowed: 0 < limit <= 1)"
            ));
        }
        if let Some(g) = self
            .robot
            .servo_gain_scale
            .iter()
            .find(|g| !(**g >= 0.1 && **g <= 10.0))
        {
            return Err(format!(
                "key `robot.servo_gain_scale`: {g} is out of range (allowed: 0.1..10 for kp and kv)"
            ));
        }
        let f = self.robot.pad_friction_scale;
        if !(0.05..=5.0).contains(&f) {
            return Err(format!(
                "key `robot.pad_friction_scale`: {f} is out of range (allowed: 0.05..5)"
            ));
        }
        let e = &self.expert;
        if !(e.grasp_height_m > 0.005 && e.grasp_height_m < 0.2) {
            return Err(format!(
                "key `expert.grasp_height_m`: {} is out of range (allowed: 0.005..0.2)",
                e.grasp_height_m
            ));
        }
        if !(e.grip_force_n > 0.0 && e.grip_force_n <= 58.8) {
            return Err(format!(
                "key `expert.grip_force_n`: {} is out of range (allowed: 0 < f <= 58.8, the servo's limit)",
                e.grip_force_n
            ));
        }
        if !(e.lift_m > 0.0 && e.lift_m < 0.2) {
            return Err(format!(
                "key `expert.lift_m`: {} is out of range (allowed: 0..0.2)",
                e.lift_m
            ));
        }
        if !(e.open_margin_m >= 0.0 && e.open_margin_m <= 0.05) {
            return Err(format!(
                "key `expert.open_margin_m`: {} is out of range (allowed: 0..0.05)",
                e.open_margin_m
            ));
        }
        if let Some(lid) = &self.task.lid {
            let cartons: Vec<&str> = self
                .fixtures
                .iter()
                .filter_map(|f| match f {
                    FixtureSpec::EggCarton { name, .. } => Some(name.as_str()),
                    _ => None,
                })
                .collect();
            if !cartons.contains(&lid.as_str()) {
                return Err(format!(
                    "key `task.lid`: `{lid}` is not an egg_carton fixture (allowed: {})",
                    cartons.join(", ")
                ));
            }
        }
        if !self.objects.iter().any(|o| o.name == self.task.object) {
            let names: Vec<&str> = self.objects.iter().map(|o| o.name.as_str()).collect();
            return Err(format!(
                "key `task.object`: `{}` is not an object (allowed: {})",
                self.task.object,
                names.join(", ")
            ));
        }
        Ok(())
    }

    /// The scene: the paper's platform with this scenario's objects and fixtures.
    pub fn scene_spec(&self) -> SceneSpec {
        let mut spec = SceneSpec::paper().with_objects(self.objects.clone());
        spec.fixtures = self.fixtures.clone();
        for arm in &mut spec.arms {
            arm.gripper_torque_limit = self.robot.gripper_torque_limit;
            arm.servo_gain_scale = self.robot.servo_gain_scale;
        }
        spec.render = self.render;
        spec.pad_friction_scale = self.robot.pad_friction_scale;
        spec.view = self.view;
        spec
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

    const MINIMAL: &str = "name = \"x\"\ninstruction = \"y\"\ntime_limit_s = 10\n\
        [task]\nobject = \"b\"\ntarget_centre = [0.2, 0.0]\ntarget_half = [0.05, 0.05]\n\
        [expert]\ngrasp_height_m = 0.03\ngrip_force_n = 5\nlift_m = 0.05\n\
        [[objects]]\nname = \"b\"\nshape = { type = \"sphere\", radius = 0.02 }\nmass = 0.1\npos = [0.2, 0, 0.02]\n";

    #[test]
    fn minimal_scenario_parses() {
        let s = Scenario::parse(MINIMAL, Path::new("m.toml")).unwrap();
        assert_eq!(s.task.object, "b");
    }

    #[test]
    fn out_of_range_expert_force_names_key_and_range() {
        let err = Scenario::parse(
            &MINIMAL.replace("grip_force_n = 5", "grip_force_n = 80"),
            Path::new("t.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("expert.grip_force_n") && err.contains("58.8"),
            "{err}"
        );
    }

    #[test]
    fn open_margin_defaults_to_8_mm_and_a_negative_one_is_named() {
        let s = Scenario::parse(MINIMAL, Path::new("m.toml")).unwrap();
        assert_eq!(s.expert.open_margin_m, 0.008);
        let err = Scenario::parse(
            &MINIMAL.replace("lift_m = 0.05", "lift_m = 0.05\nopen_margin_m = -0.01"),
            Path::new("t.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("expert.open_margin_m"), "{err}");
    }

    #[test]
    fn task_object_must_exist() {
        let err = Scenario::parse(
            &MINIMAL.replace("object = \"b\"", "object = \"q\""),
            Path::new("t.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("task.object") && err.contains("allowed: b"),
            "{err}"
        );
    }

    #[test]
    fn unknown_key_names_the_key_and_file() {
        let err = Scenario::parse(&format!("{MINIMAL}colour = 3\n"), Path::new("my.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("my.toml"), "{err}");
        assert!(err.contains("colour"), "{err}");
    }

    #[test]
    fn out_of_range_value_is_refused() {
        let err = Scenario::parse(
            &MINIMAL.replace("time_limit_s = 10", "time_limit_s = -1"),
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

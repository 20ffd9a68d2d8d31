//! Physical perturbations of the twin (`eval --perturb`): ranges of physical
//! parameters, one value of each drawn per trial from the trial's seed, so trial `i`
//! draws the same values for every policy (paired trials stay paired), and the
//! scenario and loop each trial runs with. Pure data and arithmetic: the trial runner
//! applies the drawn values (`Perturbation::apply`).
//!
//! Ranges come from a commented TOML file (`NAME = [MIN, MAX]` per parameter) or the
//! command-line shorthand `NAME=MIN..MAX,NAME=MIN..MAX`. Each range is checked before
//! any trial runs: a name that does not exist, a non-finite bound, `MIN > MAX` or a
//! value outside what the physics accepts is refused by name.

use haptic_common::SeededRng;
use haptic_tasks::scenario::Scenario;

use crate::error::{EvalError, Result};

/// A parameter the twin can be perturbed in: its name, what it does, and the values
/// the physics accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Param {
    /// Multiplier of the grasp's friction: every task object's sliding friction and
    /// the pads' (MuJoCo takes a contact's friction from the geom of higher priority,
    /// the pads or a compliant object's plates, or else the larger: scaling both
    /// scales the pad-object coefficient itself).
    Friction,
    /// Multiplier of every task object's mass.
    Mass,
    /// Multiplier of every task object's strength (the load or deformation at which
    /// it breaks or dents).
    Strength,
    /// Multiplier of the gripper servo's torque limit (the limit stays within the
    /// servo's stall torque).
    Torque,
    /// Multiplier of every servo's position gain kp.
    Kp,
    /// Multiplier of every servo's damping kv.
    Kv,
    /// Inference latency added to the loop's (ms).
    LatencyMs,
    /// Every camera moved this far (mm), each in a direction drawn from the trial's
    /// seed and its name (a camera knocked on its mount).
    CameraMm,
    /// Every camera turned this far (deg) about an axis drawn the same way.
    CameraDeg,
    /// Added to every camera's vertical field of view (deg; another lens or zoom).
    FovDeg,
    /// Multiplier of every light's intensity (a brighter or dimmer room).
    Light,
}

impl Param {
    /// Every parameter, in the order reports list them.
    pub const ALL: [Param; 11] = [
        Param::Friction,
        Param::Mass,
        Param::Strength,
        Param::Torque,
        Param::Kp,
        Param::Kv,
        Param::LatencyMs,
        Param::CameraMm,
        Param::CameraDeg,
        Param::FovDeg,
        Param::Light,
    ];

    /// The name ranges give it.
    pub fn name(self) -> &'static str {
        match self {
            Param::Friction => "friction",
            Param::Mass => "mass",
            Param::Strength => "strength",
            Param::Torque => "torque",
            Param::Kp => "kp",
            Param::Kv => "kv",
            Param::LatencyMs => "latency_ms",
            Param::CameraMm => "camera_mm",
            Param::CameraDeg => "camera_deg",
            Param::FovDeg => "fov_deg",
            Param::Light => "light",
        }
    }

    /// The scenario's own value: 1 for a multiplier, 0 for an amount added.
    pub fn nominal(self) -> f64 {
        match self {
            Param::LatencyMs | Param::CameraMm | Param::CameraDeg | Param::FovDeg => 0.0,
            _ => 1.0,
        }
    }

    /// The parameter called `name`.
    pub fn from_name(name: &str) -> Result<Param> {
        Self::parse(name)
    }

    fn parse(name: &str) -> Result<Param> {
        Param::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .ok_or_else(|| {
                EvalError::Invalid(format!(
                    "--perturb: no parameter `{name}` (known: {})",
                    Param::ALL.map(Param::name).join(", ")
                ))
            })
    }

    /// The values the physics accepts, and why.
    fn bounds(self) -> (f64, f64, &'static str) {
        match self {
            // a scale of the scenario's coefficient (0.3 to 1.0 for the objects):
            // MuJoCo takes any positive friction; beyond 5x no real pair grips so
            Param::Friction => (0.05, 5.0, "a positive multiplier, at most 5"),
            Param::Mass => (0.05, 20.0, "a positive multiplier, at most 20"),
            Param::Strength => (0.05, 20.0, "a positive multiplier, at most 20"),
            // the scenario's limit is checked again after scaling: at most the stall torque
            Param::Torque => (
                0.05,
                2.0,
                "a positive multiplier, at most 2 (the limit stays <= 1)",
            ),
            Param::Kp | Param::Kv => (0.1, 10.0, "a multiplier in 0.1..10"),
            Param::LatencyMs => (0.0, 2000.0, "0..2000 ms"),
            // haptic_sim::scene::view's limits, in the units ranges are given in
            Param::CameraMm => (0.0, 100.0, "0..100 mm"),
            Param::CameraDeg => (0.0, 30.0, "0..30 deg"),
            Param::FovDeg => (-30.0, 30.0, "-30..30 deg added"),
            Param::Light => (0.05, 5.0, "a positive multiplier, 0.05..5"),
        }
    }

    /// The seed stream of this parameter: independent of the others, so adding a
    /// parameter to a set leaves the others' draws as they were.
    fn stream(self) -> u64 {
        0x9e37_79b9_7f4a_7c15_u64.wrapping_mul(self as u64 + 1) ^ 0x5045_5254_5552_4221
    }
}

/// The ranges to draw from, one per parameter, in [`Param::ALL`]'s order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Perturbation {
    ranges: Vec<(Param, f64, f64)>,
}

/// The values drawn for one trial, in [`Param::ALL`]'s order.
pub type Drawn = Vec<(String, f64)>;

impl Perturbation {
    /// No perturbation.
    pub fn none() -> Self {
        Self::default()
    }

    /// Nothing to perturb?
    pub fn is_empty(&self) -> bool {
        self.ranges.is_empty()
    }

    /// The ranges, in [`Param::ALL`]'s order.
    pub fn ranges(&self) -> &[(Param, f64, f64)] {
        &self.ranges
    }

    /// Reads `--perturb`: a TOML file's path, or `NAME=MIN..MAX,…` (a single value
    /// `NAME=V` fixes it).
    pub fn parse(spec: &str) -> Result<Self> {
        let spec = spec.trim();
        let path = std::path::Path::new(spec);
        if spec.ends_with(".toml") || (path.is_file() && !spec.contains('=')) {
            let text = std::fs::read_to_string(path).map_err(|source| EvalError::Io {
                path: path.to_path_buf(),
                source,
            })?;
            return Self::from_toml(&text)
                .map_err(|e| EvalError::Invalid(format!("{}: {e}", path.display())));
        }
        let mut out = vec![];
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (name, range) = item.split_once('=').ok_or_else(|| {
                EvalError::Invalid(format!(
                    "--perturb `{item}`: expected NAME=MIN..MAX (e.g. friction=0.8..1.2)"
                ))
            })?;
            let num = |t: &str| -> Result<f64> {
                t.trim().parse::<f64>().map_err(|_| {
                    EvalError::Invalid(format!("--perturb `{item}`: `{t}` is not a number"))
                })
            };
            let (lo, hi) = match range.split_once("..") {
                Some((a, b)) => (num(a)?, num(b)?),
                None => {
                    let v = num(range)?;
                    (v, v)
                }
            };
            out.push((Param::parse(name.trim())?, lo, hi));
        }
        Self::new(out)
    }

    /// Reads a ranges file: `NAME = [MIN, MAX]` (or `NAME = V`) per parameter.
    pub fn from_toml(text: &str) -> Result<Self> {
        let table: toml::Table = text
            .parse()
            // toml's message alone is empty for some errors (`strength = `): the whole
            // error then, which quotes the line
            .map_err(|e: toml::de::Error| {
                let m = e.message().trim();
                EvalError::Invalid(if m.is_empty() {
                    e.to_string().trim().replace('\n', " ")
                } else {
                    m.to_string()
                })
            })?;
        let mut out = vec![];
        for (name, v) in &table {
            let p = Param::parse(name)?;
            let num = |v: &toml::Value| -> Result<f64> {
                v.as_float()
                    .or_else(|| v.as_integer().map(|i| i as f64))
                    .ok_or_else(|| {
                        EvalError::Invalid(format!("key `{name}`: `{v}` is not a number"))
                    })
            };
            let (lo, hi) = match v {
                toml::Value::Array(a) if a.len() == 2 => (num(&a[0])?, num(&a[1])?),
                toml::Value::Array(_) => {
                    return Err(EvalError::Invalid(format!(
                        "key `{name}`: expected [MIN, MAX], got {v}"
                    )));
                }
                v => {
                    let x = num(v)?;
                    (x, x)
                }
            };
            out.push((p, lo, hi));
        }
        Self::new(out)
    }

    /// Ranges, checked: each parameter once, finite, `MIN <= MAX`, within what the
    /// physics accepts.
    pub fn new(mut ranges: Vec<(Param, f64, f64)>) -> Result<Self> {
        ranges.sort_by_key(|r| r.0);
        if let Some(w) = ranges.windows(2).find(|w| w[0].0 == w[1].0) {
            return Err(EvalError::Invalid(format!(
                "--perturb: `{}` is given twice",
                w[0].0.name()
            )));
        }
        for &(p, lo, hi) in &ranges {
            let name = p.name();
            if !(lo.is_finite() && hi.is_finite()) {
                return Err(EvalError::Invalid(format!(
                    "--perturb `{name}`: {lo}..{hi} is not a finite range"
                )));
            }
            if lo > hi {
                return Err(EvalError::Invalid(format!(
                    "--perturb `{name}`: min {lo} > max {hi}"
                )));
            }
            let (min, max, what) = p.bounds();
            if lo < min || hi > max {
                return Err(EvalError::Invalid(format!(
                    "--perturb `{name}`: {lo}..{hi} is outside what the physics accepts ({what})"
                )));
            }
        }
        Ok(Perturbation { ranges })
    }

    /// The values trial seed `seed` draws: uniform in each range, from the seed and
    /// the parameter alone.
    pub fn draw(&self, seed: u64) -> Drawn {
        self.ranges
            .iter()
            .map(|&(p, lo, hi)| {
                let mut rng = SeededRng::new_mixed(seed ^ p.stream());
                let u = rng.uniform();
                (p.name().to_string(), lo + (hi - lo) * u)
            })
            .collect()
    }

    /// The scenario trial seed `seed` runs with the `drawn` values, and the latency to
    /// add (ms); the seed also draws the cameras' directions. A scaled torque limit
    /// past the servo's stall torque is refused by name.
    pub fn apply(drawn: &Drawn, scenario: &Scenario, seed: u64) -> Result<(Scenario, f64)> {
        let mut s = scenario.clone();
        let mut latency = 0.0;
        for (name, v) in drawn {
            let v = *v;
            match Param::parse(name)? {
                Param::Friction => {
                    s.objects.iter_mut().for_each(|o| o.friction *= v);
                    s.robot.pad_friction_scale *= v;
                }
                Param::Mass => s.objects.iter_mut().for_each(|o| o.mass *= v),
                Param::Strength => s
                    .objects
                    .iter_mut()
                    .filter_map(|o| o.damage.as_mut())
                    .for_each(|d| haptic_tasks::episode::scale_strength(d, v)),
                Param::Torque => {
                    let l = s.robot.gripper_torque_limit * v;
                    if !(l > 0.0 && l <= 1.0) {
                        return Err(EvalError::Invalid(format!(
                            "--perturb `torque`: {v} times {}'s gripper torque limit {} is {l}, past the servo's stall torque (at most 1)",
                            s.name, s.robot.gripper_torque_limit
                        )));
                    }
                    s.robot.gripper_torque_limit = l;
                }
                Param::Kp => s.robot.servo_gain_scale[0] *= v,
                Param::Kv => s.robot.servo_gain_scale[1] *= v,
                Param::LatencyMs => latency += v,
                Param::CameraMm => s.view.shift_m += v / 1000.0,
                Param::CameraDeg => s.view.tilt_rad += v.to_radians(),
                Param::FovDeg => s.view.fovy_deg += v,
                Param::Light => s.view.light_scale *= v,
            }
        }
        // the cameras' directions from the trial's seed: the same for every policy
        s.view.seed = seed ^ 0x4341_4d45_5241_5321;
        Ok((s, latency))
    }

    /// Checks the ranges' ends against each scenario (a torque limit scaled past the
    /// stall torque, a scaled servo gain out of its range), so that a bad range is
    /// refused before any trial runs.
    pub fn check(&self, scenarios: &[Scenario]) -> Result<()> {
        for s in scenarios {
            for end in [0, 1] {
                let drawn: Drawn = self
                    .ranges
                    .iter()
                    .map(|&(p, lo, hi)| (p.name().to_string(), if end == 0 { lo } else { hi }))
                    .collect();
                let (p, _) = Self::apply(&drawn, s, 0)?;
                // the scene's own checks (a dent onset scaled past what the wall
                // model takes, say), on the MJCF text alone: nothing is compiled
                p.scene_spec().to_element().map_err(|e| {
                    EvalError::Invalid(format!(
                        "--perturb {}: {} at the range's {} end: {e}",
                        self.describe(),
                        s.name,
                        if end == 0 { "lower" } else { "upper" }
                    ))
                })?;
                if let Some(g) = p
                    .robot
                    .servo_gain_scale
                    .iter()
                    .find(|g| !(**g >= 0.1 && **g <= 10.0))
                {
                    return Err(EvalError::Invalid(format!(
                        "--perturb: {}'s servo gains scaled to {g}, outside 0.1..10",
                        s.name
                    )));
                }
            }
        }
        Ok(())
    }

    /// The ranges as the report and the journal's plan write them:
    /// `NAME=MIN..MAX,…` (`none` without any).
    pub fn describe(&self) -> String {
        if self.ranges.is_empty() {
            return "none".into();
        }
        self.ranges
            .iter()
            .map(|(p, lo, hi)| format!("{}={lo}..{hi}", p.name()))
            .collect::<Vec<_>>()
            .join(",")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shorthand_and_toml_agree_and_bad_ranges_are_named() {
        let a = Perturbation::parse("mass=0.9..1.1, friction=0.8..1.2").unwrap();
        let b = Perturbation::from_toml(
            "# object friction\nfriction = [0.8, 1.2]\nmass = [0.9, 1.1]\n",
        )
        .unwrap();
        assert_eq!(a, b);
        assert_eq!(a.describe(), "friction=0.8..1.2,mass=0.9..1.1");
        for (spec, want) in [
            ("friction=1.2..0.8", "min 1.2 > max 0.8"),
            ("gravity=1..2", "no parameter `gravity`"),
            ("mass=nan..1", "not a finite range"),
            ("mass=inf..inf", "not a finite range"),
            ("mass=0..1", "outside what the physics accepts"),
            ("kp=0.01..1", "outside what the physics accepts"),
            ("latency_ms=-5..0", "outside what the physics accepts"),
            ("mass=0.9..1.1,mass=1..1", "given twice"),
            ("mass", "expected NAME=MIN..MAX"),
            ("mass=a..b", "`a` is not a number"),
        ] {
            let e = Perturbation::parse(spec).unwrap_err().to_string();
            assert!(e.contains(want), "{spec}: {e}");
        }
        let e = Perturbation::from_toml("mass = [1, 2, 3]")
            .unwrap_err()
            .to_string();
        assert!(e.contains("expected [MIN, MAX]"), "{e}");
    }

    #[test]
    fn draws_depend_on_the_seed_and_parameter_only() {
        let p = Perturbation::parse("friction=0.5..1.5,mass=0.5..1.5").unwrap();
        let only_mass = Perturbation::parse("mass=0.5..1.5").unwrap();
        let mut seen = vec![];
        for seed in 0..200 {
            let d = p.draw(seed);
            assert_eq!(d, p.draw(seed), "the same seed draws the same values");
            // adding friction leaves mass's draws as they were
            assert_eq!(d[1], only_mass.draw(seed)[0]);
            for (_, v) in &d {
                assert!((0.5..=1.5).contains(v), "{v}");
            }
            seen.push(d[0].1);
        }
        // uniform: the mean of 200 draws within 4 standard errors of 1.0
        let mean = seen.iter().sum::<f64>() / seen.len() as f64;
        assert!(
            (mean - 1.0).abs() < 4.0 * (1.0 / 12f64).sqrt() / 200f64.sqrt(),
            "{mean}"
        );
        assert_ne!(p.draw(1), p.draw(2));
    }
}

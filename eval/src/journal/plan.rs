//! The journal's plan (`trials/plan.json`): the settings an evaluation's trials depend
//! on (policies with their checkpoints' digests, scenario files' digests, trials, seed,
//! the closed loop's settings, the sensor), and how a resumed run's plan is compared
//! with it, each difference named by its command-line flag. `--jobs` and `--rerun`
//! change no trial, so they are not in it. Reads the checkpoints and scenario files
//! it digests.

use std::io::Read;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::config::EvalConfig;
use crate::error::{EvalError, Result};
use crate::spec::Driver;
use haptic_tasks::scenario::Scenario;

/// The plan file's format; another one is refused.
pub(super) const FORMAT: u32 = 1;

/// A policy as the plan names it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct PlannedPolicy {
    /// The row label.
    label: String,
    /// `expert`, `checkpoint`, `remote` or `code` (a policy built in code).
    kind: String,
    /// The checkpoint's path or the server's URL, as given (a checkpoint's path is not
    /// compared: a moved checkpoint is the same policy).
    #[serde(skip_serializing_if = "Option::is_none")]
    source: Option<String>,
    /// FNV-1a of the checkpoint's weights and config files, 16 hex digits.
    #[serde(skip_serializing_if = "Option::is_none")]
    digest: Option<String>,
    /// `--noise-scale`, when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    noise_scale: Option<f32>,
}

impl PlannedPolicy {
    fn describe(&self) -> String {
        let mut s = match (self.kind.as_str(), &self.source) {
            ("expert", _) => "expert".to_string(),
            ("checkpoint", Some(p)) => format!("checkpoint {p}"),
            ("code", None) => "a policy built in code".to_string(),
            (k, Some(src)) => format!("{k} {src}"),
            (k, None) => format!("a {k} policy"),
        };
        if let Some(d) = &self.digest {
            s += &format!(" (digest {d})");
        }
        if let Some(n) = self.noise_scale {
            s += &format!(" with --noise-scale {n}");
        }
        s
    }

    /// The same policy, for resuming: the checkpoint's path aside.
    fn same(&self, o: &PlannedPolicy) -> bool {
        let source = |p: &PlannedPolicy| (p.kind != "checkpoint").then(|| p.source.clone());
        self.label == o.label
            && self.kind == o.kind
            && self.digest == o.digest
            && self.noise_scale.map(f32::to_bits) == o.noise_scale.map(f32::to_bits)
            && source(self) == source(o)
    }
}

/// A scenario as the plan names it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct PlannedScenario {
    /// The name or path, as given.
    scenario: String,
    /// FNV-1a of its file, 16 hex digits.
    digest: String,
}

/// The content of `trials/plan.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct PlanFile {
    /// [`FORMAT`].
    format: u32,
    /// The program that wrote it (not compared).
    generator: String,
    /// The policies, in row order.
    policies: Vec<PlannedPolicy>,
    /// The scenarios, in column order.
    scenarios: Vec<PlannedScenario>,
    /// Trials per task and policy.
    trials: usize,
    /// Seed of trial 0.
    seed: u64,
    /// The closed loop's settings and the sensor, as the report writes them.
    #[serde(rename = "loop")]
    loop_cfg: Value,
    /// Trials in all (policies × scenarios × trials).
    pub(super) total: usize,
}

impl PlanFile {
    /// The plan of `cfg`, digesting its checkpoints and scenario files.
    pub(super) fn of(cfg: &EvalConfig) -> Result<PlanFile> {
        let mut policies = vec![];
        for p in &cfg.policies {
            let planned = match &p.driver {
                Driver::Expert => PlannedPolicy {
                    label: p.label.clone(),
                    kind: "expert".into(),
                    source: None,
                    digest: None,
                    noise_scale: None,
                },
                Driver::Policy(m) => match m.checkpoint_source() {
                    Some((dir, noise_scale)) => {
                        let files = haptic_policy::checkpoint::CheckpointPaths::of(dir);
                        PlannedPolicy {
                            label: p.label.clone(),
                            kind: "checkpoint".into(),
                            source: Some(dir.display().to_string()),
                            digest: Some(digest(&[&files.weights, &files.config])?),
                            noise_scale,
                        }
                    }
                    None => PlannedPolicy {
                        label: p.label.clone(),
                        kind: if m.remote { "remote" } else { "code" }.into(),
                        source: m.source().map(str::to_string),
                        digest: None,
                        noise_scale: None,
                    },
                },
            };
            policies.push(planned);
        }
        let mut scenarios = vec![];
        for s in &cfg.scenarios {
            scenarios.push(PlannedScenario {
                scenario: s.clone(),
                digest: digest(&[&Scenario::source(s)?])?,
            });
        }
        let loop_cfg = serde_json::to_value(&cfg.loop_cfg)
            .map_err(|e| EvalError::Invalid(format!("encoding the loop settings: {e}")))?;
        Ok(PlanFile {
            format: FORMAT,
            generator: format!("haptic-eval {}", env!("CARGO_PKG_VERSION")),
            policies,
            scenarios,
            trials: cfg.trials,
            seed: cfg.seed,
            loop_cfg,
            total: cfg.policies.len() * cfg.scenarios.len() * cfg.trials,
        })
    }

    /// The plan as its file holds it.
    pub(super) fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self)
            .map(|s| s + "\n")
            .map_err(|e| EvalError::Invalid(format!("encoding the journal's plan: {e}")))
    }

    /// Where this run's plan (`self`) differs from the one the journal was started with
    /// (`old`), each as `--FLAG OLD, this run asks for NEW`; empty when they agree.
    pub(super) fn differences(&self, old: &PlanFile) -> Result<Vec<String>> {
        // compare what the file would hold: the same text parses to the same numbers
        let this: PlanFile = serde_json::from_str(&self.to_json()?)
            .map_err(|e| EvalError::Invalid(format!("reading back the journal's plan: {e}")))?;
        let mut out = vec![];
        let mut differ = |flag: &str, old: String, new: String| {
            out.push(format!("with {flag} {old}, this run asks for {new}"));
        };
        if this.format != old.format {
            differ(
                "journal format",
                old.format.to_string(),
                this.format.to_string(),
            );
        }
        let labels =
            |p: &PlanFile| -> Vec<String> { p.policies.iter().map(|p| p.label.clone()).collect() };
        if labels(&this) != labels(old) {
            differ("--policy", labels(old).join(","), labels(&this).join(","));
        } else {
            for (a, b) in this.policies.iter().zip(&old.policies) {
                if !a.same(b) {
                    differ(
                        &format!("policy `{}` =", a.label),
                        b.describe(),
                        a.describe(),
                    );
                }
            }
        }
        let names = |p: &PlanFile| -> Vec<String> {
            p.scenarios.iter().map(|s| s.scenario.clone()).collect()
        };
        if names(&this) != names(old) {
            differ("--scenario", names(old).join(","), names(&this).join(","));
        } else {
            for (a, b) in this.scenarios.iter().zip(&old.scenarios) {
                if a.digest != b.digest {
                    differ(
                        &format!("scenario `{}`", a.scenario),
                        format!("of digest {}", b.digest),
                        format!("{} (its file changed)", a.digest),
                    );
                }
            }
        }
        if this.trials != old.trials {
            differ("--trials", old.trials.to_string(), this.trials.to_string());
        }
        if this.seed != old.seed {
            differ("--seed", old.seed.to_string(), this.seed.to_string());
        }
        let fields = |v: &Value| v.as_object().cloned().unwrap_or_default();
        let (new_loop, old_loop) = (fields(&this.loop_cfg), fields(&old.loop_cfg));
        let mut keys: Vec<&String> = new_loop.keys().chain(old_loop.keys()).collect();
        keys.sort();
        keys.dedup();
        for k in keys {
            let (a, b) = (new_loop.get(k), old_loop.get(k));
            if a != b {
                let (was, now) = (loop_value(k, b), loop_value(k, a));
                let now = if was == now {
                    now + " (its content changed)"
                } else {
                    now
                };
                differ(loop_flag(k), was, now);
            }
        }
        Ok(out)
    }
}

/// The command-line flag of a [`crate::LoopConfig`] field.
fn loop_flag(key: &str) -> &str {
    match key {
        "mode" => "--mode",
        "latency_ms" => "--latency-ms",
        "action_steps" => "--action-steps",
        "threshold" => "--chunk-threshold",
        "old_weight" => "the async merge weight",
        "sensor" => "--sensor",
        "ensemble" => "--ensemble",
        "rtc" => "--rtc",
        "rtc_guidance" => "--rtc-guidance",
        "perturb" => "--perturb",
        other => other,
    }
}

/// A loop setting's value as a reader would write it (`None`: left out).
fn loop_value(key: &str, v: Option<&Value>) -> String {
    match (key, v) {
        ("sensor", None) => "the shipped sensor".into(),
        ("sensor", Some(s)) => s
            .get("origin")
            .and_then(Value::as_str)
            .map_or_else(|| s.to_string(), str::to_string),
        ("rtc", None) => "off".into(),
        ("rtc_guidance", None) => haptic_policy::rtc::MAX_GUIDANCE.to_string(),
        (_, None | Some(Value::Null)) => "none".into(),
        (_, Some(Value::String(s))) => s.clone(),
        (_, Some(v)) => v.to_string(),
    }
}

/// FNV-1a (64-bit) over the files' bytes, in order, as 16 hex digits.
fn digest(files: &[&Path]) -> Result<String> {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut buf = vec![0_u8; 1 << 20];
    for path in files {
        let io = |source| EvalError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut f = std::fs::File::open(path).map_err(io)?;
        loop {
            let n = f.read(&mut buf).map_err(io)?;
            if n == 0 {
                break;
            }
            for &b in &buf[..n] {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
    }
    Ok(format!("{h:016x}"))
}

//! `haptic-twin sweep`: policies evaluated at each point of a grid (one physical
//! parameter at a time) or a Latin hypercube (several at once), the same trials at
//! every point, with a chart per parameter and a sensitivity ranking (see
//! `haptic_eval::sweep`). Writes only into `--out`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use haptic_eval::sweep::{self, Axis, Design, SweepConfig};
use haptic_eval::{EvalConfig, LoopConfig, Mode, Perturbation, Sensor};

/// `haptic-twin sweep`.
#[derive(Args)]
pub struct SweepArgs {
    /// Policies, comma-separated, as `eval --policy` takes them.
    #[arg(long, required = true, value_delimiter = ',')]
    pub policy: Vec<String>,
    /// Scenarios (names or TOML paths), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "jar,waffles,egg")]
    pub scenario: Vec<String>,
    /// A parameter and its range, NAME=MIN..MAX or NAME=MIN..MAX:POINTS (repeat, or
    /// comma-separate, for more): friction, mass, strength, torque, kp, kv,
    /// latency_ms, camera_mm, camera_deg, fov_deg, light, as `eval --perturb` names them.
    #[arg(long = "param", required = true, value_delimiter = ',')]
    pub params: Vec<String>,
    /// Grid points per parameter without their own `:POINTS`, both ends included.
    #[arg(long, default_value_t = 7)]
    pub points: usize,
    /// Instead of a grid per parameter (one at a time), N points of a Latin
    /// hypercube over every --param together (their values pooled into 5 bins).
    #[arg(long, value_name = "N")]
    pub latin: Option<usize>,
    /// Trials per point, task and policy (the same seeds at every point).
    #[arg(long, default_value_t = 20)]
    pub trials: usize,
    /// Seed of trial 0 (trial i uses seed + i at every point; also the hypercube's).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// A base perturbation every point adds to (`eval --perturb`'s ranges; a swept
    /// parameter takes the point's value).
    #[arg(long)]
    pub perturb: Option<String>,
    /// sync or async, as `eval --mode`.
    #[arg(long, default_value = "sync")]
    pub mode: String,
    /// Inference latency, passed in simulated time (ms).
    #[arg(long, default_value_t = 0.0)]
    pub latency_ms: f64,
    /// The tactile sensor's changes, as `eval --sensor`.
    #[arg(long)]
    pub sensor: Option<PathBuf>,
    /// Checkpoint policies: the sampler's starting noise scale, as `eval --noise-scale`.
    #[arg(long, allow_negative_numbers = true)]
    pub noise_scale: Option<f32>,
    /// Worker threads (default: the machine's cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// The folder of the report (sweep.md, sweep.csv, sweep.json, sweep_NAME.png) and
    /// of each point's journal (points/NNN/trials/).
    #[arg(long)]
    pub out: PathBuf,
    /// Finish a sweep that was interrupted: the trials its points committed are kept,
    /// only the missing ones run (give the same arguments).
    #[arg(long)]
    pub resume: bool,
    /// API key for `ws://` policies (a file; its first line is sent).
    #[arg(long)]
    pub api_key_file: Option<PathBuf>,
    /// `ws://` policies: a request without a reply by then fails the trial (ms).
    #[arg(long, default_value_t = 5000)]
    pub policy_timeout_ms: u64,
}

/// Runs `sweep`.
pub fn run(a: &SweepArgs) -> Result<()> {
    let axes = a
        .params
        .iter()
        .map(|p| Axis::parse(p, a.points))
        .collect::<haptic_eval::Result<Vec<_>>>()?;
    let design = match a.latin {
        Some(samples) => Design::Latin {
            axes,
            samples,
            seed: a.seed,
        },
        None => Design::Grid(axes),
    };
    design.validate()?;
    let policies = crate::cmd_eval::policy_specs(
        &a.policy,
        a.noise_scale,
        a.api_key_file.as_deref(),
        a.policy_timeout_ms,
    )?;
    let mode: Mode = a.mode.parse()?;
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let cfg = SweepConfig {
        eval: EvalConfig {
            policies,
            scenarios: a.scenario.clone(),
            trials: a.trials,
            seed: a.seed,
            loop_cfg: LoopConfig {
                mode,
                latency_ms: a.latency_ms,
                sensor: a.sensor.as_deref().map(Sensor::from_file).transpose()?,
                perturb: a
                    .perturb
                    .as_deref()
                    .map(Perturbation::parse)
                    .transpose()?
                    .unwrap_or_default(),
                ..LoopConfig::default()
            },
            jobs,
            keep_records: false,
        },
        design,
    };
    let points = cfg.design.points();
    let distinct = sweep::distinct_points(&cfg)?;
    let total = distinct * cfg.eval.policies.len() * cfg.eval.scenarios.len() * cfg.eval.trials;
    eprintln!(
        "sweep: {} points ({distinct} distinct: the grids share their nominal point) x {} policies x {} tasks x {} trials = {total} trials on {jobs} job(s)",
        points.len(),
        cfg.eval.policies.len(),
        cfg.eval.scenarios.len(),
        cfg.eval.trials
    );
    let pb = crate::cmd_eval::trials_bar(total)?;
    let progress = |point: usize, t: &haptic_eval::TrialResult| {
        pb.inc(1);
        pb.set_message(format!(
            "point {point} ({}): {} {} #{}",
            sweep::describe(&points[point]),
            t.policy,
            t.task,
            t.trial
        ));
    };
    let rep = sweep::run(&cfg, &a.out, a.resume, &progress)?;
    pb.finish_and_clear();
    say!("{}", sweep::report::markdown(&rep));
    for p in sweep::report::write_all(&rep, &a.out)? {
        eprintln!("wrote {}", p.display());
    }
    eprintln!(
        "{} trials ({} run now) in {:.0} s",
        rep.total_trials,
        pb.position(),
        rep.wall_s
    );
    Ok(())
}

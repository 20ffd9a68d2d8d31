//! Robustness sweeps (`haptic-twin sweep`): an evaluation repeated at each point of a
//! [`Design`] — one physical parameter at a time over a grid, or several at once over
//! a Latin hypercube — with the same paired trials (seeds) at every point, so that
//! the points differ by the parameters alone. Each point is an ordinary evaluation
//! with the point's values fixed as its perturbation (on top of a base perturbation,
//! if given), journaled in `DIR/points/NNN/trials/`, so that a killed sweep resumed
//! runs only the trials it lacks. The result ([`SweepReport`]) holds the success rate
//! at each level of each parameter per policy and task, with Wilson intervals, and
//! each policy's parameters ranked by how far they move it ([`analysis`]); [`report`]
//! writes it as Markdown, CSV, JSON and a chart per parameter.
//!
//! Touches the twin through the evaluations it runs, and `DIR` alone on disk.

pub mod analysis;
pub mod design;
pub mod report;

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use crate::config::EvalConfig;
use crate::error::{EvalError, Result};
use crate::journal::Journal;
use crate::runner::TrialResult;
use crate::summary::EvalReport;
use analysis::{Level, PointOutcomes, Sensitivity};
pub use design::{Axis, Design, Point};

/// The folder of a sweep's points, each point's journal in `points/NNN/`.
pub const POINTS_DIR: &str = "points";

/// What to sweep.
#[derive(Debug, Clone)]
pub struct SweepConfig {
    /// The evaluation run at every point: policies, scenarios, trials per point and
    /// task, seed, loop (its perturbation is the base the points add to), jobs.
    pub eval: EvalConfig,
    /// The points.
    pub design: Design,
}

/// One parameter's results: each policy's levels.
#[derive(Debug, Clone, Serialize)]
pub struct AxisResult {
    /// The parameter.
    pub param: String,
    /// What its values mean (a multiplier of the scenario's, or ms added).
    pub unit: String,
    /// The range swept.
    pub lo: f64,
    /// The range's upper end.
    pub hi: f64,
    /// Per policy (in the evaluation's order): its levels, per task and pooled.
    pub policies: Vec<(String, Vec<Level>)>,
}

/// A sweep's result.
#[derive(Debug, Clone, Serialize)]
pub struct SweepReport {
    /// `grid` or `latin`.
    pub design: String,
    /// The policies, in row order.
    pub policies: Vec<String>,
    /// The tasks.
    pub tasks: Vec<String>,
    /// Trials per point, task and policy.
    pub trials: usize,
    /// Seed of trial 0 at every point.
    pub seed: u64,
    /// The base perturbation every point adds to (`none` without one).
    pub base: String,
    /// The points: index and the values they set.
    pub points: Vec<Vec<(String, f64)>>,
    /// Per parameter swept.
    pub axes: Vec<AxisResult>,
    /// Each policy's parameters, most moving first.
    pub sensitivity: Vec<Sensitivity>,
    /// Trials in all (a point shared by several grids counted once).
    pub total_trials: usize,
    /// Wall time of this run (s; a resumed sweep's counts only what it ran).
    #[serde(skip)]
    pub wall_s: f64,
}

/// The journal folder of point `index`.
pub fn point_dir(out: &Path, index: usize) -> std::path::PathBuf {
    out.join(POINTS_DIR).join(format!("{index:03}"))
}

/// The evaluation run at `point`.
pub fn point_config(cfg: &SweepConfig, point: &Point) -> Result<EvalConfig> {
    let mut e = cfg.eval.clone();
    e.loop_cfg.perturb = point.perturbation(&cfg.eval.loop_cfg.perturb)?;
    e.keep_records = false;
    Ok(e)
}

/// Runs the sweep into `out` (every point's journal; see the module documentation),
/// calling `progress` with each trial run and its point. Every point's perturbation is
/// checked before any trial runs; points that perturb alike run once. With `resume`, the trials an interrupted sweep of
/// the same command committed are read back, not run.
pub fn run(
    cfg: &SweepConfig,
    out: &Path,
    resume: bool,
    progress: &(dyn Fn(usize, &TrialResult) + Sync),
) -> Result<SweepReport> {
    let t0 = Instant::now();
    cfg.design.validate()?;
    let points = cfg.design.points();
    let configs = points
        .iter()
        .map(|p| point_config(cfg, p))
        .collect::<Result<Vec<_>>>()?;
    // every point's ranges against the scenarios, before the first trial
    let scenarios = cfg
        .eval
        .scenarios
        .iter()
        .map(|s| haptic_tasks::scenario::Scenario::resolve(s))
        .collect::<haptic_tasks::Result<Vec<_>>>()?;
    for (p, c) in points.iter().zip(&configs) {
        c.loop_cfg.perturb.check(&scenarios).map_err(|e| {
            EvalError::Invalid(format!("sweep point {} ({}): {e}", p.index, describe(p)))
        })?;
    }
    // points that perturb alike (every grid's nominal point) are run once, at the
    // first of them
    let keys: Vec<String> = configs
        .iter()
        .map(|c| c.loop_cfg.perturb.describe())
        .collect();
    let first: Vec<usize> = keys
        .iter()
        .map(|k| keys.iter().position(|o| o == k).unwrap_or(0))
        .collect();
    // the journals opened up front: a point of another sweep is refused before
    // anything runs
    let mut journals = vec![];
    for (i, (p, c)) in points.iter().zip(&configs).enumerate() {
        journals.push(if first[i] == i {
            Some(Journal::open(&point_dir(out, p.index), c, resume)?)
        } else {
            None
        });
    }
    let mut reports: Vec<EvalReport> = vec![];
    for (i, ((p, c), j)) in points
        .iter()
        .zip(&configs)
        .zip(journals.iter_mut())
        .enumerate()
    {
        let index = p.index;
        let rep = match j {
            Some(j) => crate::run_journaled(c, j, &|t| progress(index, t))?,
            None => reports[first[i]].clone(),
        };
        reports.push(rep);
    }
    let mut rep = summarise(cfg, &points, &reports);
    rep.total_trials = (0..reports.len())
        .filter(|&i| first[i] == i)
        .map(|i| reports[i].trials.len())
        .sum();
    rep.wall_s = t0.elapsed().as_secs_f64();
    Ok(rep)
}

/// The points that run: those that perturb alike (every grid's nominal point) count
/// once.
pub fn distinct_points(cfg: &SweepConfig) -> Result<usize> {
    let mut keys = vec![];
    for p in cfg.design.points() {
        let k = point_config(cfg, &p)?.loop_cfg.perturb.describe();
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    Ok(keys.len())
}

/// `NAME=V,…` of a point.
pub fn describe(p: &Point) -> String {
    p.values
        .iter()
        .map(|(k, v)| format!("{}={v}", k.name()))
        .collect::<Vec<_>>()
        .join(",")
}

/// The sweep's result from each point's report.
pub fn summarise(cfg: &SweepConfig, points: &[Point], reports: &[EvalReport]) -> SweepReport {
    let policies: Vec<String> = cfg.eval.policies.iter().map(|p| p.label.clone()).collect();
    let tasks = reports.first().map(|r| r.tasks.clone()).unwrap_or_default();
    let mut axes = vec![];
    let mut sens = vec![];
    for axis in cfg.design.axes() {
        let mut per_policy = vec![];
        for pol in &policies {
            let runs: Vec<PointOutcomes> = points
                .iter()
                .zip(reports)
                .filter(|(p, _)| p.axis.is_none_or(|a| a == axis.param))
                .map(|(p, r)| PointOutcomes {
                    point: p,
                    outcomes: r
                        .trials
                        .iter()
                        .filter(|t| t.policy == *pol)
                        .map(|t| (t.task.as_str(), t.success))
                        .collect(),
                })
                .collect();
            let lv = analysis::levels(&cfg.design, axis, &runs);
            sens.push(analysis::sensitivity(pol, axis, &lv, &runs));
            per_policy.push((pol.clone(), lv));
        }
        axes.push(AxisResult {
            param: axis.param.name().to_string(),
            unit: analysis::unit(axis.param).to_string(),
            lo: axis.lo,
            hi: axis.hi,
            policies: per_policy,
        });
    }
    // the ranking in the evaluation's policy order
    let mut ranked = vec![];
    for pol in &policies {
        let mine: Vec<Sensitivity> = sens.iter().filter(|s| s.policy == *pol).cloned().collect();
        ranked.extend(analysis::rank(mine));
    }
    SweepReport {
        design: match cfg.design {
            Design::Grid(_) => "grid".into(),
            Design::Latin { .. } => "latin".into(),
        },
        policies,
        tasks,
        trials: cfg.eval.trials,
        seed: cfg.eval.seed,
        base: cfg.eval.loop_cfg.perturb.describe(),
        points: points
            .iter()
            .map(|p| {
                p.values
                    .iter()
                    .map(|(k, v)| (k.name().to_string(), *v))
                    .collect()
            })
            .collect(),
        axes,
        sensitivity: ranked,
        total_trials: reports.iter().map(|r| r.trials.len()).sum(),
        wall_s: 0.0,
    }
}

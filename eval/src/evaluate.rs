//! Running an evaluation ([`EvalConfig`]): the plan of paired trials run on `jobs`
//! threads ([`run`], [`run_with_progress`]; [`run_journaled`] commits each to a
//! [`Journal`] and runs only those it lacks; [`run_shard`] runs one shard's share of
//! them into its journal, for `eval merge`), and the summary of the trials into the
//! report's cells, means and paired tests, with the reward calibrated once over all
//! of them. Touches the twin through the trials.

use std::time::Instant;

use rayon::prelude::*;

use crate::config::{EvalConfig, validate};
use crate::error::{EvalError, Result};
use crate::journal::{Journal, plan_keys};
use crate::runner::{self, FailureKind, TrialResult, TrialRun};
use crate::spec::Driver;
use crate::stats::{Z_95, mcnemar_exact, wilson};
use crate::summary::{Cell, EvalReport, PairedRow, PolicyMean, Settings, Timing};
use haptic_reward::{RewardConfig, compute_rewards};
use haptic_tasks::scenario::Scenario;

/// Runs the evaluation (see the crate documentation).
pub fn run(cfg: &EvalConfig) -> Result<EvalReport> {
    run_with_progress(cfg, &|_| {})
}

/// [`run`], calling `progress` after each trial (from the worker threads, in no
/// particular order).
pub fn run_with_progress(
    cfg: &EvalConfig,
    progress: &(dyn Fn(&TrialResult) + Sync),
) -> Result<EvalReport> {
    run_planned(cfg, None, progress)
}

/// [`run_with_progress`] with a [`Journal`] (opened for `cfg`): the trials it read
/// back are not run again, and each trial run is committed to it the moment it
/// finishes (`progress` is called for those only). The report is the one an
/// uninterrupted run gives, bit for bit.
pub fn run_journaled(
    cfg: &EvalConfig,
    journal: &mut Journal,
    progress: &(dyn Fn(&TrialResult) + Sync),
) -> Result<EvalReport> {
    run_planned(cfg, Some(journal), progress)
}

/// Runs shard `index` of `count` of the plan into `journal`: the trials at plan
/// positions `p` with `p % count == index` that it lacks. A trial is the same at its
/// plan position whichever shard runs it, so the shards' journals merged give the
/// unsharded run's trials; no report is made. Returns how many trials it ran.
pub fn run_shard(
    cfg: &EvalConfig,
    journal: &mut Journal,
    (index, count): (usize, usize),
    progress: &(dyn Fn(&TrialResult) + Sync),
) -> Result<usize> {
    if count == 0 || index >= count {
        return Err(EvalError::Invalid(format!(
            "--shard {index}/{count}: I must be in 0..N (shards are numbered from 0)"
        )));
    }
    let (done, _, _) = run_trials(cfg, Some(journal), Some((index, count)), progress)?;
    Ok(done.ran)
}

/// Trials of a plan after a run: each position's run, if it was run or read back.
struct Done {
    runs: Vec<Option<TrialRun>>,
    ran: usize,
}

fn run_planned(
    cfg: &EvalConfig,
    journal: Option<&mut Journal>,
    progress: &(dyn Fn(&TrialResult) + Sync),
) -> Result<EvalReport> {
    let t0 = Instant::now();
    let (done, tasks, hz) = run_trials(cfg, journal, None, progress)?;
    let runs = done
        .runs
        .into_iter()
        .collect::<Option<Vec<TrialRun>>>()
        .ok_or_else(|| EvalError::Invalid("a planned trial was not run".into()))?;
    let mut report = summarise(cfg, tasks, &hz, runs);
    report.timing.wall_s = t0.elapsed().as_secs_f64();
    Ok(report)
}

/// Runs the plan's trials that `journal` lacks (those of shard `only`, if given).
fn run_trials(
    cfg: &EvalConfig,
    journal: Option<&mut Journal>,
    only: Option<(usize, usize)>,
    progress: &(dyn Fn(&TrialResult) + Sync),
) -> Result<(Done, Vec<String>, Vec<f64>)> {
    validate(cfg)?;
    cfg.loop_cfg.validate()?;
    let scenarios = cfg
        .scenarios
        .iter()
        .map(|s| Scenario::resolve(s))
        .collect::<haptic_tasks::Result<Vec<_>>>()?;
    cfg.loop_cfg.perturb.check(&scenarios)?;
    // task indices up front: a policy that does not know a task fails before any trial
    let mut task_index = vec![];
    for p in &cfg.policies {
        let mut row = vec![];
        for (k, s) in scenarios.iter().enumerate() {
            row.push(match &p.driver {
                Driver::Expert => k,
                Driver::Policy(m) => m
                    .task_index(&s.name, k)
                    .map_err(|e| EvalError::Invalid(format!("policy `{}`: {e}", p.label)))?,
            });
        }
        task_index.push(row);
    }
    let mut plans = vec![];
    for (pi, p) in cfg.policies.iter().enumerate() {
        for (k, s) in scenarios.iter().enumerate() {
            for trial in 0..cfg.trials {
                plans.push(runner::TrialPlan {
                    label: &p.label,
                    driver: &p.driver,
                    scenario: s,
                    task_index: task_index[pi][k],
                    task_position: k,
                    trial,
                    seed: cfg.seed.wrapping_add(trial as u64),
                    loop_cfg: &cfg.loop_cfg,
                    keep_record: cfg.keep_records,
                });
            }
        }
    }
    let tasks: Vec<String> = scenarios.iter().map(|s| s.name.clone()).collect();
    // the trials an interrupted run finished, by plan position
    let (mut done, journal): (Vec<Option<TrialRun>>, Option<&Journal>) = match journal {
        Some(j) => (j.take_finished(&plan_keys(cfg, &tasks))?, Some(j)),
        None => ((0..plans.len()).map(|_| None).collect(), None),
    };
    let todo: Vec<usize> = (0..plans.len())
        .filter(|&i| done[i].is_none() && only.is_none_or(|(k, n)| i % n == k))
        .collect();
    let ran = todo.len();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(cfg.jobs)
        .build()
        .map_err(|e| EvalError::Invalid(format!("--jobs {}: {e}", cfg.jobs)))?;
    let runs: Vec<(usize, Result<TrialRun>)> = pool.install(|| {
        todo.par_iter()
            .map(|&i| {
                let plan = &plans[i];
                let r = runner::run_trial(plan).map_err(|e| {
                    EvalError::Invalid(format!(
                        "policy `{}`, {} trial {} (seed {}): {e}",
                        plan.label, plan.scenario.name, plan.trial, plan.seed
                    ))
                });
                let r = match (r, journal) {
                    (Ok(run), Some(j)) => j.commit(i, &run).map(|()| run),
                    (r, _) => r,
                };
                if let Ok(r) = &r {
                    progress(&r.result);
                }
                (i, r)
            })
            .collect()
    });
    // free the workers' GL contexts (image policies render) before the pool goes
    pool.broadcast(|_| haptic_sim::camera::release_thread_gl());
    // the first error in plan order, as without a journal
    for (i, r) in runs {
        done[i] = Some(r?);
    }
    let hz: Vec<f64> = scenarios.iter().map(|s| s.control_hz).collect();
    Ok((Done { runs: done, ran }, tasks, hz))
}

/// Rewards, cells, means and paired tests from the trials (in plan order).
fn summarise(cfg: &EvalConfig, tasks: Vec<String>, hz: &[f64], runs: Vec<TrialRun>) -> EvalReport {
    let mut notes = vec![];
    let mut inputs: Vec<_> = runs.iter().map(|r| r.reward_input.clone()).collect();
    for (i, e) in inputs.iter_mut().enumerate() {
        e.episode_index = i as i64;
    }
    let rewards: Option<Vec<f64>> = match compute_rewards(&inputs, &RewardConfig::default()) {
        Ok(out) => Some(out.episodes.iter().map(|e| e.r_episode).collect()),
        Err(e) => {
            notes.push(format!("mean episode reward not computed: {e}"));
            None
        }
    };
    drop(inputs);
    for p in cfg.policies.iter().map(|p| &p.label) {
        if !runs
            .iter()
            .any(|r| r.rtc_unsupported && r.result.policy == *p)
        {
            continue;
        }
        notes.push(format!(
            "`{p}` cannot continue a prefix (a server whose metadata lacks `real_time_chunking: true`): its async chunks were merged as without --rtc"
        ));
    }
    let mut timing = Timing::default();
    let mut trials = vec![];
    let mut records = vec![];
    for (i, run) in runs.into_iter().enumerate() {
        let mut r = run.result;
        r.reward = rewards.as_ref().map(|v| v[i]);
        timing.physics_s += run.timing.physics_s;
        timing.inference_s += run.timing.inference_s;
        timing.chunks += r.chunks;
        timing.trials += 1;
        trials.push(r);
        records.push(run.record);
    }
    let policies: Vec<String> = cfg.policies.iter().map(|p| p.label.clone()).collect();
    let mut cells = vec![];
    let mut means = vec![];
    for p in &policies {
        let mut sum = 0.0;
        for t in &tasks {
            let c = cell(p, t, &trials);
            sum += c.rate;
            cells.push(c);
        }
        means.push(PolicyMean {
            policy: p.clone(),
            rate: sum / tasks.len() as f64,
        });
    }
    let outcomes = |p: &str, t: Option<&str>| -> Vec<bool> {
        trials
            .iter()
            .filter(|r| r.policy == p && t.is_none_or(|t| r.task == t))
            .map(|r| r.success)
            .collect()
    };
    let mut paired = vec![];
    for a in 0..policies.len() {
        for b in a + 1..policies.len() {
            let tasks_and_all = tasks.iter().map(|t| Some(t.as_str())).chain([None]);
            for t in tasks_and_all {
                paired.push(PairedRow {
                    task: t.unwrap_or("all").into(),
                    first: policies[a].clone(),
                    second: policies[b].clone(),
                    test: mcnemar_exact(&outcomes(&policies[a], t), &outcomes(&policies[b], t)),
                });
            }
        }
    }
    // simulated seconds from the control ticks at each scenario's rate
    timing.simulated_s = trials
        .iter()
        .map(|r| {
            let k = tasks.iter().position(|t| *t == r.task).unwrap_or(0);
            r.steps as f64 / hz.get(k).copied().unwrap_or(30.0)
        })
        .sum();
    EvalReport {
        settings: Settings {
            trials: cfg.trials,
            seed: cfg.seed,
            loop_cfg: cfg.loop_cfg.clone(),
            reward_calibration:
                "R_episode calibrated once over all trials of this run, all policies together"
                    .into(),
        },
        tasks,
        policies,
        cells,
        means,
        paired,
        trials,
        notes,
        timing,
        records,
    }
}

fn cell(policy: &str, task: &str, trials: &[TrialResult]) -> Cell {
    let rows: Vec<&TrialResult> = trials
        .iter()
        .filter(|r| r.policy == policy && r.task == task)
        .collect();
    let n = rows.len();
    let successes = rows.iter().filter(|r| r.success).count();
    let (wilson_lo, wilson_hi) = wilson(successes, n, Z_95);
    let failures = FailureKind::ALL
        .iter()
        .map(|k| {
            (
                k.name().to_string(),
                rows.iter().filter(|r| r.failure == Some(*k)).count(),
            )
        })
        .collect();
    let mean = |v: &mut dyn Iterator<Item = f64>| -> f64 {
        let (s, c) = v.fold((0.0, 0usize), |(s, c), x| (s + x, c + 1));
        if c == 0 { 0.0 } else { s / c as f64 }
    };
    let mean_reward = rows
        .iter()
        .map(|r| r.reward)
        .collect::<Option<Vec<f64>>>()
        .map(|v| mean(&mut v.into_iter()));
    Cell {
        policy: policy.into(),
        task: task.into(),
        successes,
        trials: n,
        rate: if n == 0 {
            0.0
        } else {
            successes as f64 / n as f64
        },
        wilson_lo,
        wilson_hi,
        failures,
        mean_peak_force_n: mean(&mut rows.iter().map(|r| r.peak_force_n)),
        mean_reward,
    }
}

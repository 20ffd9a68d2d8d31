//! A sweep's report files in its folder: `sweep.md` (a table per parameter and the
//! sensitivity ranking), `sweep.csv` (one row per parameter, level, policy and
//! task), `sweep.json` (everything) and `sweep_NAME.png` per parameter (success
//! against the parameter with Wilson bands, one line per policy). Every file is
//! written atomically; touches nothing else.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use haptic_viz::sweep_chart::{SweepChart, SweepLine};

use crate::error::{EvalError, Result};

use super::SweepReport;

/// The Markdown report.
pub const MARKDOWN_FILE: &str = "sweep.md";
/// The table, one row per parameter, level, policy and task.
pub const CSV_FILE: &str = "sweep.csv";
/// Everything, as JSON.
pub const JSON_FILE: &str = "sweep.json";

/// The chart of parameter `name`.
pub fn chart_file(name: &str) -> String {
    format!("sweep_{name}.png")
}

fn pct(x: f64) -> String {
    format!("{:.0}", 100.0 * x)
}

/// The Markdown report.
pub fn markdown(r: &SweepReport) -> String {
    let mut s = String::new();
    let per_point = r.trials * r.tasks.len();
    let _ = writeln!(s, "# Robustness sweep\n");
    let _ = writeln!(
        s,
        "{} design, {} points; {} trials a point and policy ({} per task: {}), seed {}, the same trials at every point; base perturbation: {}.\n",
        r.design,
        r.points.len(),
        per_point,
        r.trials,
        r.tasks.join(", "),
        r.seed,
        r.base
    );
    let _ = writeln!(
        s,
        "Each cell: successes / trials over every task, the rate and its Wilson 95 % interval.{}\n",
        if r.design == "latin" {
            " A hypercube's values are pooled into bins of equal width, named by their centres."
        } else {
            ""
        }
    );
    for a in &r.axes {
        let _ = writeln!(s, "## {} ({}; {}..{})\n", a.param, a.unit, a.lo, a.hi);
        let mut head = format!("| {} |", a.param);
        let mut rule = "|---|".to_string();
        for (p, _) in &a.policies {
            head += &format!(" {p} |");
            rule += "---|";
        }
        let _ = writeln!(s, "{head}\n{rule}");
        let values: Vec<f64> = a
            .policies
            .first()
            .map(|(_, lv)| {
                lv.iter()
                    .filter(|l| l.task == "all")
                    .map(|l| l.value)
                    .collect()
            })
            .unwrap_or_default();
        for v in values {
            let mut row = format!("| {} |", fmt_value(v));
            for (_, lv) in &a.policies {
                match lv.iter().find(|l| l.task == "all" && l.value == v) {
                    Some(l) => {
                        row += &format!(
                            " {}/{} ({}%, {}–{}) |",
                            l.successes,
                            l.trials,
                            pct(l.rate),
                            pct(l.wilson_lo),
                            pct(l.wilson_hi)
                        )
                    }
                    None => row += " – |",
                }
            }
            let _ = writeln!(s, "{row}");
        }
        let _ = writeln!(s, "\n![{}]({})\n", a.param, chart_file(&a.param));
    }
    let _ = writeln!(s, "## Sensitivity\n");
    let _ = writeln!(
        s,
        "Per policy, the parameters by how far they move its success: the swing is the best level's rate minus the worst's; r and p are the trend of success with the value (Pearson's r over the trials, Cochran–Armitage's two-sided p; the points share their trials' seeds, so the test, which takes them as independent, is conservative).\n"
    );
    let _ = writeln!(
        s,
        "| policy | rank | parameter | swing (points) | worst at | best at | trend r | trend p |\n|---|---|---|---|---|---|---|---|"
    );
    let mut rank = 0;
    let mut last = "";
    for x in &r.sensitivity {
        if x.policy != last {
            rank = 0;
            last = &x.policy;
        }
        rank += 1;
        // a flat line has no worst or best value
        let (worst, best) = if x.swing > 0.0 {
            (fmt_value(x.worst_value), fmt_value(x.best_value))
        } else {
            ("–".to_string(), "–".to_string())
        };
        let _ = writeln!(
            s,
            "| {} | {rank} | {} | {} | {worst} | {best} | {:+.2} | {} |",
            x.policy,
            x.param,
            pct(x.swing),
            x.trend_r,
            fmt_p(x.trend_p)
        );
    }
    s
}

fn fmt_value(v: f64) -> String {
    let t = format!("{v:.3}");
    let t = t.trim_end_matches('0').trim_end_matches('.');
    t.to_string()
}

fn fmt_p(p: f64) -> String {
    if p < 1e-4 {
        format!("{p:.1e}")
    } else {
        format!("{p:.4}")
    }
}

/// The CSV table.
pub fn csv(r: &SweepReport) -> Result<String> {
    let mut w = ::csv::Writer::from_writer(vec![]);
    let err = |e: ::csv::Error| EvalError::Invalid(format!("{CSV_FILE}: {e}"));
    w.write_record([
        "parameter",
        "value",
        "policy",
        "task",
        "successes",
        "trials",
        "rate",
        "wilson_lo",
        "wilson_hi",
    ])
    .map_err(err)?;
    for a in &r.axes {
        for (p, lv) in &a.policies {
            for l in lv {
                w.write_record([
                    a.param.clone(),
                    l.value.to_string(),
                    p.clone(),
                    l.task.clone(),
                    l.successes.to_string(),
                    l.trials.to_string(),
                    l.rate.to_string(),
                    l.wilson_lo.to_string(),
                    l.wilson_hi.to_string(),
                ])
                .map_err(err)?;
            }
        }
    }
    let bytes = w
        .into_inner()
        .map_err(|e| EvalError::Invalid(format!("{CSV_FILE}: {e}")))?;
    String::from_utf8(bytes).map_err(|e| EvalError::Invalid(format!("{CSV_FILE}: {e}")))
}

/// The chart of each parameter.
pub fn charts(r: &SweepReport) -> Vec<(String, SweepChart)> {
    r.axes
        .iter()
        .map(|a| {
            let per_point = r.trials * r.tasks.len();
            let chart = SweepChart {
                title: format!("Success against {}", a.param),
                subtitle: format!(
                    "{per_point} trials a point and policy ({}), Wilson 95 % bands{}",
                    r.tasks.join(", "),
                    if r.design == "latin" {
                        "; hypercube bins"
                    } else {
                        ""
                    }
                ),
                x_desc: format!("{} ({})", a.param, a.unit),
                nominal: crate::perturb::Param::from_name(&a.param)
                    .ok()
                    .map(crate::perturb::Param::nominal),
                lines: a
                    .policies
                    .iter()
                    .map(|(p, lv)| SweepLine {
                        label: p.clone(),
                        points: lv
                            .iter()
                            .filter(|l| l.task == "all")
                            .map(|l| (l.value, l.rate, l.wilson_lo, l.wilson_hi))
                            .collect(),
                    })
                    .collect(),
            };
            (chart_file(&a.param), chart)
        })
        .collect()
}

/// Writes every file of the report into `dir`; returns their paths.
pub fn write_all(r: &SweepReport, dir: &Path) -> Result<Vec<PathBuf>> {
    let json = serde_json::to_string_pretty(r)
        .map_err(|e| EvalError::Invalid(format!("{JSON_FILE}: {e}")))?;
    let mut out = vec![];
    for (name, text) in [
        (MARKDOWN_FILE, markdown(r)),
        (CSV_FILE, csv(r)?),
        (JSON_FILE, json + "\n"),
    ] {
        let p = dir.join(name);
        haptic_common::write_atomic(&p, text.as_bytes())?;
        out.push(p);
    }
    for (name, c) in charts(r) {
        let p = dir.join(name);
        haptic_viz::sweep_chart::write_png(&c, &p)?;
        out.push(p);
    }
    Ok(out)
}

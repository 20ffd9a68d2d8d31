//! Report writers: the paper's table (rows = models; columns the tasks and Mean %)
//! as Markdown, JSON and CSV, every trial as CSV, JUnit XML for CI, and the bar
//! chart (`haptic_viz::chart`); the CSV through the `csv` crate. Every file is
//! written atomically (a temporary file renamed into place); every number comes from
//! the [`EvalReport`], so the same report gives the same bytes.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use haptic_common::write_atomic;
use haptic_viz::chart::{Bar, Bars};
use serde::Serialize;

use super::{EvalReport, FailureKind, Gate, LoopConfig, Mode};
use crate::error::{EvalError, Result};

// The file names `write_all` uses inside its folder.
/// The Markdown report ([`markdown`]).
pub const MARKDOWN_FILE: &str = "report.md";
/// The whole report as JSON ([`json`]).
pub const JSON_FILE: &str = "report.json";
/// The paper's table as CSV ([`table_csv`]).
pub const TABLE_CSV_FILE: &str = "table.csv";
/// Every trial as CSV ([`trials_csv`]).
pub const TRIALS_CSV_FILE: &str = "trials.csv";
/// The JUnit XML for CI ([`junit`]).
pub const JUNIT_FILE: &str = "junit.xml";
/// The bar chart of success rates ([`chart_bars`]).
pub const CHART_FILE: &str = "success_rate.png";

/// A task's column title: `jar` → `Jar`.
pub fn column_title(task: &str) -> String {
    let mut c = task.chars();
    match c.next() {
        Some(f) => f.to_uppercase().chain(c).collect(),
        None => String::new(),
    }
}

fn pct(rate: f64) -> String {
    format!("{:.1}", 100.0 * rate)
}

/// The report as Markdown: the paper's table, the per-task details, the paired tests.
pub fn markdown(r: &EvalReport) -> String {
    let mut s = String::new();
    let l = &r.settings.loop_cfg;
    let _ = writeln!(
        s,
        "## Success rate (%), {} trials per task\n",
        r.settings.trials
    );
    let cols: Vec<String> = r.tasks.iter().map(|t| column_title(t)).collect();
    let _ = writeln!(s, "| Model | {} | Mean % |", cols.join(" | "));
    let _ = writeln!(s, "|---|{}---:|", "---:|".repeat(cols.len()));
    for (p, mean) in r.policies.iter().zip(&r.means) {
        let cells: Vec<String> = r
            .tasks
            .iter()
            .map(|t| r.cell(p, t).map_or("-".into(), |c| pct(c.rate)))
            .collect();
        let _ = writeln!(s, "| {p} | {} | {} |", cells.join(" | "), pct(mean.rate));
    }
    let _ = writeln!(
        s,
        "\nSeeds {}..{} (paired: every model meets the same seeds); {:?} loop, inference latency {} ms{}.\n",
        r.settings.seed,
        r.settings.seed + r.settings.trials as u64 - 1,
        l.mode,
        l.latency_ms,
        match (l.action_steps, l.ensemble) {
            (Some(n), Some(m)) =>
                format!(", a chunk every {n} steps, overlapping chunks ensembled (decay {m})"),
            (Some(n), None) => format!(", {n} steps executed per chunk"),
            _ => String::new(),
        } + &match l.mode {
            Mode::Async if l.threshold != LoopConfig::default().threshold => {
                format!(", next chunk asked with {} of a chunk queued", l.threshold)
            }
            _ => String::new(),
        } + &match (l.rtc, l.rtc_guidance) {
            (false, _) => String::new(),
            (true, b) if b == haptic_policy::rtc::MAX_GUIDANCE => ", real-time chunking".into(),
            (true, b) => format!(", real-time chunking (guidance clipped at {b})"),
        } + &l
            .sensor
            .as_ref()
            .map_or(String::new(), |s| format!(", {}", s.describe()))
            + &if l.perturb.is_empty() {
                String::new()
            } else {
                format!(
                    ", physics perturbed per trial (the same draw for every model): {}",
                    l.perturb.describe()
                )
            }
    );
    let _ = writeln!(s, "## Per task\n");
    let kinds: Vec<&str> = FailureKind::ALL.iter().map(|k| k.name()).collect();
    let _ = writeln!(
        s,
        "| Model | Task | Success | Wilson 95% | {} | Mean peak force (N) | Mean reward |",
        kinds.join(" | ")
    );
    let _ = writeln!(
        s,
        "|---|---|---:|---|{}---:|---:|",
        "---:|".repeat(kinds.len())
    );
    for c in &r.cells {
        let fails: Vec<String> = c.failures.iter().map(|(_, n)| n.to_string()).collect();
        let _ = writeln!(
            s,
            "| {} | {} | {}/{} | [{}, {}] | {} | {:.2} | {} |",
            c.policy,
            c.task,
            c.successes,
            c.trials,
            pct(c.wilson_lo),
            pct(c.wilson_hi),
            fails.join(" | "),
            c.mean_peak_force_n,
            c.mean_reward.map_or("-".into(), |v| format!("{v:.3}"))
        );
    }
    let _ = writeln!(s, "\n{}.\n", r.settings.reward_calibration);
    if !r.paired.is_empty() {
        let _ = writeln!(s, "## Paired tests (exact McNemar, two-sided)\n");
        let _ = writeln!(s, "| Task | A | B | A only | B only | same | p |");
        let _ = writeln!(s, "|---|---|---|---:|---:|---:|---:|");
        for p in &r.paired {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {:.4} |",
                p.task,
                p.first,
                p.second,
                p.test.only_first,
                p.test.only_second,
                p.test.concordant,
                p.test.p_value
            );
        }
        s.push('\n');
    }
    if !r.notes.is_empty() {
        let _ = writeln!(s, "## Notes\n");
        for n in &r.notes {
            let _ = writeln!(s, "- {n}");
        }
    }
    s
}

/// The report as pretty JSON (settings, cells, means, paired tests, every trial).
pub fn json(r: &EvalReport) -> Result<String> {
    serde_json::to_string_pretty(r)
        .map(|mut s| {
            s.push('\n');
            s
        })
        .map_err(|e| EvalError::Invalid(format!("encoding the report as JSON: {e}")))
}

/// The paper's table as CSV: `model,<task>…,mean`, success rates in %, an empty
/// field for a task without a cell. Its columns are the report's tasks, so each row is
/// written as a record rather than a fixed serde struct. (A task name that CSV must
/// quote is quoted in the header; the hand-written writer this replaced never quoted
/// the header, so only such names change its bytes.)
pub fn table_csv(r: &EvalReport) -> Result<String> {
    let bad = |source| EvalError::Csv {
        file: TABLE_CSV_FILE,
        source,
    };
    let mut w = csv_writer();
    let tasks = r.tasks.iter().map(String::as_str);
    w.write_record(std::iter::once("model").chain(tasks).chain(["mean"]))
        .map_err(bad)?;
    for (p, mean) in r.policies.iter().zip(&r.means) {
        let cells = r.tasks.iter().map(|t| {
            r.cell(p, t)
                .map_or(String::new(), |c| format!("{:.2}", 100.0 * c.rate))
        });
        let row = std::iter::once(p.clone())
            .chain(cells)
            .chain([format!("{:.2}", 100.0 * mean.rate)]);
        w.write_record(row).map_err(bad)?;
    }
    csv_text(w, TABLE_CSV_FILE)
}

/// The columns of `trials.csv`, the fields of [`TrialRow`] in order (written even
/// when there is no trial, which serde's own header would not be).
const TRIALS_COLUMNS: [&str; 16] = [
    "policy",
    "task",
    "trial",
    "seed",
    "success",
    "failure",
    "reason",
    "peak_force_n",
    "steps",
    "chunks",
    "clamped",
    "reward",
    "qpos_hash",
    "latency_ms",
    "round_trip_mean_ms",
    "round_trip_max_ms",
];

/// One row of `trials.csv`. The floats are formatted here, to the digits the file
/// has always had: the csv crate writes an `f64` in its shortest form (`0.0` where
/// the latency was `0`, every digit of the peak force).
#[derive(Serialize)]
struct TrialRow<'a> {
    policy: &'a str,
    task: &'a str,
    trial: usize,
    seed: u64,
    success: bool,
    /// Empty on success.
    failure: &'static str,
    reason: &'a str,
    /// N, 4 decimals.
    peak_force_n: String,
    steps: usize,
    chunks: usize,
    clamped: usize,
    /// 6 decimals; empty when not computed.
    reward: Option<String>,
    /// 16 hex digits.
    qpos_hash: String,
    /// The simulated latency, as `f64`'s `Display` writes it (`0`, `33.3`).
    latency_ms: &'a str,
    /// ms, 3 decimals; empty for local policies and the expert.
    round_trip_mean_ms: Option<String>,
    round_trip_max_ms: Option<String>,
}

/// Every trial as CSV.
pub fn trials_csv(r: &EvalReport) -> Result<String> {
    let bad = |source| EvalError::Csv {
        file: TRIALS_CSV_FILE,
        source,
    };
    let mut w = csv_writer();
    // with --perturb, one more column per parameter: `perturb.NAME`, its drawn value
    let perturbed: Vec<String> = r
        .settings
        .loop_cfg
        .perturb
        .ranges()
        .iter()
        .map(|(p, _, _)| format!("perturb.{}", p.name()))
        .collect();
    let mut header: Vec<&str> = TRIALS_COLUMNS.to_vec();
    header.extend(perturbed.iter().map(String::as_str));
    w.write_record(&header).map_err(bad)?;
    let latency_ms = r.settings.loop_cfg.latency_ms.to_string();
    for t in &r.trials {
        let drawn: Vec<String> = t.perturbation.iter().map(|(_, v)| v.to_string()).collect();
        if drawn.len() != perturbed.len() {
            return Err(EvalError::Invalid(format!(
                "trial {} of `{}` on {} drew {} perturbed values, the report's settings name {}",
                t.trial,
                t.policy,
                t.task,
                drawn.len(),
                perturbed.len()
            )));
        }
        let row = TrialRow {
            policy: &t.policy,
            task: &t.task,
            trial: t.trial,
            seed: t.seed,
            success: t.success,
            failure: t.failure.map_or("", |k| k.name()),
            reason: &t.reason,
            peak_force_n: format!("{:.4}", t.peak_force_n),
            steps: t.steps,
            chunks: t.chunks,
            clamped: t.clamped,
            reward: t.reward.map(|v| format!("{v:.6}")),
            qpos_hash: format!("{:016x}", t.qpos_hash),
            latency_ms: &latency_ms,
            round_trip_mean_ms: t.round_trip_ms.map(|rt| format!("{:.3}", rt.mean_ms)),
            round_trip_max_ms: t.round_trip_ms.map(|rt| format!("{:.3}", rt.max_ms)),
        };
        w.serialize((row, drawn)).map_err(bad)?;
    }
    csv_text(w, TRIALS_CSV_FILE)
}

/// A CSV writer into memory, as the report's files have always been written: `,`
/// between fields, `\n` after each record, a field quoted only when it holds a comma,
/// a quote or a line break, its quotes doubled. (The hand-written writer this
/// replaced left a lone carriage return unquoted, which CSV readers take for the end
/// of a record; the csv crate quotes it.)
fn csv_writer() -> csv::Writer<Vec<u8>> {
    csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(vec![])
}

/// The text a [`csv_writer`] holds (its fields were all `str`, so it is UTF-8).
fn csv_text(w: csv::Writer<Vec<u8>>, file: &'static str) -> Result<String> {
    let bytes = w.into_inner().map_err(|e| EvalError::Csv {
        file,
        source: e.into_error().into(),
    })?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

fn xml_escape(v: &str) -> String {
    v.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// JUnit XML: one test suite per model, one test case per task, failed when the
/// task's `--min-success` gate is not met (cases without a gate always pass; their
/// output carries the rate).
pub fn junit(r: &EvalReport, gates: &[Gate]) -> String {
    let mut suites = String::new();
    let (mut total, mut failed_total) = (0, 0);
    for p in &r.policies {
        let mut cases = String::new();
        let mut failed = 0;
        for t in &r.tasks {
            let Some(c) = r.cell(p, t) else { continue };
            total += 1;
            let summary = format!(
                "{}/{} succeeded ({}%, Wilson 95% [{}, {}])",
                c.successes,
                c.trials,
                pct(c.rate),
                pct(c.wilson_lo),
                pct(c.wilson_hi)
            );
            let _ = writeln!(
                cases,
                "    <testcase classname=\"eval.{}\" name=\"{}\">",
                xml_escape(p),
                xml_escape(t)
            );
            for g in gates.iter().filter(|g| &g.task == t) {
                if c.rate < g.rate {
                    failed += 1;
                    let _ = writeln!(
                        cases,
                        "      <failure message=\"success rate {}% is below the gate {}%\">{}</failure>",
                        pct(c.rate),
                        pct(g.rate),
                        xml_escape(&summary)
                    );
                }
            }
            let _ = writeln!(
                cases,
                "      <system-out>{}</system-out>",
                xml_escape(&summary)
            );
            let _ = writeln!(cases, "    </testcase>");
        }
        failed_total += failed;
        let _ = write!(
            suites,
            "  <testsuite name=\"{}\" tests=\"{}\" failures=\"{failed}\">\n{cases}  </testsuite>\n",
            xml_escape(p),
            r.tasks.len()
        );
    }
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites name=\"haptic-twin eval\" tests=\"{total}\" failures=\"{failed_total}\">\n{suites}</testsuites>\n"
    )
}

fn write(path: &Path, text: &str) -> Result<()> {
    write_atomic(path, text.as_bytes())
        .map_err(|e| EvalError::Invalid(format!("writing {}: {e}", path.display())))
}

/// Writes the JSON report to `path`.
pub fn write_json(r: &EvalReport, path: &Path) -> Result<()> {
    write(path, &json(r)?)
}

/// Writes the JUnit XML to `path`.
pub fn write_junit(r: &EvalReport, gates: &[Gate], path: &Path) -> Result<()> {
    write(path, &junit(r, gates))
}

/// Writes every report file into folder `dir` (created if needed); returns their
/// paths.
pub fn write_all(r: &EvalReport, gates: &[Gate], dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|source| EvalError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let files = [
        (MARKDOWN_FILE, markdown(r)),
        (JSON_FILE, json(r)?),
        (TABLE_CSV_FILE, table_csv(r)?),
        (TRIALS_CSV_FILE, trials_csv(r)?),
        (JUNIT_FILE, junit(r, gates)),
    ];
    let mut out = vec![];
    for (name, text) in files {
        let p = dir.join(name);
        write(&p, &text)?;
        out.push(p);
    }
    let p = dir.join(CHART_FILE);
    haptic_viz::chart::write_bars_png(&chart_bars(r), &p)?;
    out.push(p);
    Ok(out)
}

/// The success rates of `report`: a group per task and the mean, a bar per policy
/// with its Wilson 95 % interval (the mean without one).
pub fn chart_bars(report: &EvalReport) -> Bars {
    let mut groups = report.tasks.clone();
    groups.push("mean".to_string());
    let values = groups
        .iter()
        .enumerate()
        .map(|(g, _)| {
            report
                .policies
                .iter()
                .enumerate()
                .map(|(m, policy)| match report.tasks.get(g) {
                    Some(t) => report.cell(policy, t).map(|cell| Bar {
                        rate: cell.rate,
                        ci: Some((cell.wilson_lo, cell.wilson_hi)),
                    }),
                    None => Some(Bar {
                        rate: report.means[m].rate,
                        ci: None,
                    }),
                })
                .collect()
        })
        .collect();
    Bars {
        title: format!(
            "Success rate (%), {} trials per task, Wilson 95% CI",
            report.settings.trials
        ),
        groups,
        series: report.policies.clone(),
        values,
    }
}

#[cfg(test)]
mod tests;

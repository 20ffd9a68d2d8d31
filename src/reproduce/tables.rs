//! The tables and the chart of a reproduce run: cells as text, means, Kendall τ-b's
//! spread under chance, and the ablation beside the paper's.

use haptic_eval::{EvalReport, LoopConfig, RankSpread, Z_95, mmrv, pearson, tau_b_spread, wilson};
use haptic_viz::chart::{Bar, Bars};

use super::ReproduceOptions;

/// The paper's ablation table (Table: Ablation Study of Tactile Distillation): row,
/// successes out of 20 for jar, waffles, egg, and the mean (%).
pub const PAPER_ABLATION: [(&str, [u32; 3], f64); 4] = [
    ("w/o TD, async", [16, 18, 15], 81.7),
    ("w/o TD", [11, 17, 17], 75.0),
    ("w/ TD, async", [14, 19, 15], 80.0),
    ("w/ TD", [15, 18, 19], 86.7),
];

/// Tables drawn for τ-b's spread (a share's standard error ≤ 0.5 points).
const TAU_DRAWS: usize = 10_000;
/// The bar for rank agreement with the paper's ablation.
const TAU_GOAL: f64 = 0.6;

/// τ-b's spread under chance for our four ablation rows against the paper's means,
/// and the paper's own table redrawn at its rates against itself: how often a rerun
/// of the paper's rig would reach [`TAU_GOAL`].
pub(super) fn tau_spreads(
    rows: &[(&str, &EvalReport, &str); 4],
    paper_means: &[f64],
) -> (RankSpread, RankSpread) {
    let ours: Vec<Vec<(usize, usize)>> = rows
        .iter()
        .map(|(_, r, k)| r.counts(k).into_iter().flatten().collect())
        .collect();
    let paper: Vec<Vec<(usize, usize)>> = PAPER_ABLATION
        .iter()
        .map(|(_, p, _)| p.iter().map(|&k| (k as usize, 20)).collect())
        .collect();
    (
        tau_b_spread(&ours, paper_means, TAU_GOAL, TAU_DRAWS, 0),
        tau_b_spread(&paper, paper_means, TAU_GOAL, TAU_DRAWS, 0),
    )
}

pub(super) fn spread_text(ours: &RankSpread, paper: &RankSpread) -> String {
    format!(
        "Chance alone moves it: with every cell's trials rerun at the rate they showed ({} tables drawn), ours spans {:.2} to {:.2} (95 %) and reaches τ-b ≥ {} in {:.1} % of the draws; the paper's own table rerun the same way reaches τ-b ≥ {} against itself in {:.1} % (95 %: {:.2} to {:.2}).",
        ours.draws,
        ours.lo,
        ours.hi,
        ours.threshold,
        100.0 * ours.share_at_least,
        paper.threshold,
        100.0 * paper.share_at_least,
        paper.lo,
        paper.hi
    )
}

pub(super) fn cell_text(r: &EvalReport, policy: &str, task: &str) -> String {
    r.cell(policy, task)
        .map_or("-".into(), |c| format!("{}/{}", c.successes, c.trials))
}

pub(super) fn mean_pct(r: &EvalReport, policy: &str) -> f64 {
    r.means
        .iter()
        .find(|m| m.policy == policy)
        .map_or(f64::NAN, |m| 100.0 * m.rate)
}

/// The ablation's picture, beside `reproduce.md`.
pub const ABLATION_CHART: &str = "ablation.png";

/// The four ablation rows' means, ours beside the paper's, each over its row's trials
/// (the paper's 60) with Wilson's 95 % interval; τ-b in the title.
pub(super) fn ablation_bars(rows: &[(&str, &EvalReport, &str); 4], tau: f64) -> Bars {
    let wilson_bar = |successes: usize, trials: usize| {
        let rate = successes as f64 / trials.max(1) as f64;
        Some(Bar {
            rate,
            ci: Some(wilson(successes, trials, Z_95)),
        })
    };
    let values = rows
        .iter()
        .zip(PAPER_ABLATION)
        .map(|((_, r, key), (_, p, _))| {
            let (s, n) = r
                .counts(key)
                .into_iter()
                .flatten()
                .fold((0, 0), |(s, n), (cs, cn)| (s + cs, n + cn));
            let paper: u32 = p.iter().sum();
            vec![wilson_bar(s, n), wilson_bar(paper as usize, 60)]
        })
        .collect();
    Bars {
        // no wider than the plot
        title: format!("Tactile distillation ablation: mean %, 3 tasks, 95% CI; τ-b {tau:.2}"),
        groups: rows.iter().map(|(label, _, _)| label.to_string()).collect(),
        series: vec!["twin (ours)".to_string(), "paper (real robot)".to_string()],
        values,
    }
}

/// How the async rows ran, when not as the paper ran them (LeRobot's defaults).
pub(super) fn async_setting(a: &ReproduceOptions) -> String {
    let mut parts = vec![];
    if a.chunk_threshold != LoopConfig::default().threshold {
        parts.push(format!(
            "the next chunk asked with {} of a chunk queued",
            a.chunk_threshold
        ));
    }
    if a.rtc {
        parts.push("real-time chunking".to_string());
    }
    if parts.is_empty() {
        return String::new();
    }
    format!("; async rows: {}", parts.join(", "))
}

/// Sim-to-real agreement as SimplerEnv reports it, over the paper's ablation cells:
/// per task, MMRV and Pearson's r between the four rows' success rates in the twin and
/// on the paper's robot, their means over the tasks, and both over all twelve cells.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SimToReal {
    /// Per task (jar, waffles, egg): (MMRV, Pearson r; `None` when a side is constant).
    pub per_task: Vec<(f64, Option<f64>)>,
    /// MMRV averaged over the tasks.
    pub mean_mmrv: f64,
    /// Pearson r averaged over the tasks that have one.
    pub mean_pearson: Option<f64>,
    /// Pearson r over the twelve cells pooled.
    pub pooled_pearson: Option<f64>,
}

/// [`SimToReal`] of `ours[row][task]`, success rates in 0..1, against the paper's.
pub fn sim_to_real(ours: &[[f64; 3]; 4]) -> SimToReal {
    let real: Vec<[f64; 3]> = PAPER_ABLATION
        .iter()
        .map(|(_, p, _)| p.map(|k| f64::from(k) / 20.0))
        .collect();
    let per_task: Vec<(f64, Option<f64>)> = (0..3)
        .map(|t| {
            let s: Vec<f64> = ours.iter().map(|r| r[t]).collect();
            let r: Vec<f64> = real.iter().map(|r| r[t]).collect();
            (mmrv(&s, &r), pearson(&s, &r))
        })
        .collect();
    let rs: Vec<f64> = per_task.iter().filter_map(|p| p.1).collect();
    let flat_s: Vec<f64> = ours.iter().flatten().copied().collect();
    let flat_r: Vec<f64> = real.iter().flatten().copied().collect();
    SimToReal {
        mean_mmrv: per_task.iter().map(|p| p.0).sum::<f64>() / 3.0,
        mean_pearson: (!rs.is_empty()).then(|| rs.iter().sum::<f64>() / rs.len() as f64),
        pooled_pearson: pearson(&flat_s, &flat_r),
        per_task,
    }
}

/// [`SimToReal`] as a paragraph of `reproduce.md`.
pub(super) fn sim_to_real_text(s: &SimToReal) -> String {
    let r = |v: Option<f64>| {
        v.map_or("undefined (a side is constant)".into(), |v| {
            format!("{v:.2}")
        })
    };
    let tasks: Vec<String> = ["jar", "waffles", "egg"]
        .iter()
        .zip(&s.per_task)
        .map(|(t, (m, p))| format!("{t} MMRV {m:.3}, r {}", r(*p)))
        .collect();
    format!(
        "Sim-to-real agreement over the ablation's cells, as SimplerEnv reports it (MMRV: 0 when every pair of rows is ordered as on the real robot, in success-rate units; Pearson r): {}; mean MMRV {:.3}, mean r {}; r over the twelve cells {}. Reported, not fitted: no parameter of the twin was chosen by its effect on them.",
        tasks.join("; "),
        s.mean_mmrv,
        r(s.mean_pearson),
        r(s.pooled_pearson)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_against_itself_agrees_perfectly() {
        let own: Vec<[f64; 3]> = PAPER_ABLATION
            .iter()
            .map(|(_, p, _)| p.map(|k| f64::from(k) / 20.0))
            .collect();
        let s = sim_to_real(&[own[0], own[1], own[2], own[3]]);
        assert_eq!(s.mean_mmrv, 0.0);
        assert!((s.pooled_pearson.unwrap() - 1.0).abs() < 1e-12);
        // a twin at the ceiling on one task has no correlation there
        let mut ceiling = [own[0], own[1], own[2], own[3]];
        for row in &mut ceiling {
            row[0] = 1.0;
        }
        assert_eq!(sim_to_real(&ceiling).per_task[0].1, None);
    }
}

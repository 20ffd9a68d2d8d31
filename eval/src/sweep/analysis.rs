//! What a sweep's trials say: per policy and parameter, the success rate at each
//! level of the parameter (a grid's points, or a hypercube's strata pooled into
//! bins) with its Wilson 95 % interval, the swing (best level's rate minus the
//! worst's) and a trend test, and the parameters ranked by swing. Pure arithmetic
//! on trial outcomes.

use serde::Serialize;

use crate::perturb::Param;
use crate::stats::{Z_95, wilson};

use super::design::{Axis, Design, Point};

/// Levels a hypercube's values are pooled into, per parameter (fewer when it has
/// fewer points): five bins keep 20 % of the points each, enough trials per bin for
/// an interval a few tens of percent wide at the sizes sweeps run.
pub const LATIN_BINS: usize = 5;

/// The outcomes of one policy at one point: (task, success) per trial.
#[derive(Debug, Clone)]
pub struct PointOutcomes<'a> {
    /// The point.
    pub point: &'a Point,
    /// One entry per trial, every task's.
    pub outcomes: Vec<(&'a str, bool)>,
}

/// A policy's success at one level of a parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Level {
    /// The parameter's value (a grid point's; a bin's centre in a hypercube).
    pub value: f64,
    /// The task (`all`: every task's trials pooled).
    pub task: String,
    /// Successful trials.
    pub successes: usize,
    /// Trials.
    pub trials: usize,
    /// successes / trials.
    pub rate: f64,
    /// Wilson 95 % interval, lower end.
    pub wilson_lo: f64,
    /// Wilson 95 % interval, upper end.
    pub wilson_hi: f64,
}

/// How much a parameter moves a policy's success (every task pooled).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sensitivity {
    /// The policy.
    pub policy: String,
    /// The parameter.
    pub param: String,
    /// The highest level's rate minus the lowest's (0..1).
    pub swing: f64,
    /// The value with the lowest rate.
    pub worst_value: f64,
    /// The value with the highest rate.
    pub best_value: f64,
    /// Pearson's r between the parameter's value and success over the trials
    /// (positive: success rises with the value).
    pub trend_r: f64,
    /// Two-sided p of the Cochran–Armitage trend test (n r² against χ²₁). Trials
    /// at different points share seeds, so their outcomes are positively correlated
    /// and the test, which takes them as independent, is conservative.
    pub trend_p: f64,
    /// Trials behind it.
    pub trials: usize,
}

/// The levels of `axis` for one policy: per task and pooled (`all`), in value order.
pub fn levels(design: &Design, axis: &Axis, runs: &[PointOutcomes]) -> Vec<Level> {
    let mut tasks: Vec<&str> = vec![];
    for r in runs {
        for (t, _) in &r.outcomes {
            if !tasks.contains(t) {
                tasks.push(t);
            }
        }
    }
    let values = level_values(design, axis);
    let mut out = vec![];
    for task in std::iter::once("all").chain(tasks.iter().copied()) {
        for (k, &value) in values.iter().enumerate() {
            let (mut s, mut n) = (0, 0);
            for r in runs {
                let Some(x) = r.point.value(axis.param) else {
                    continue;
                };
                if level_of(design, axis, x, &values) != Some(k) {
                    continue;
                }
                for (t, ok) in &r.outcomes {
                    if task == "all" || *t == task {
                        n += 1;
                        s += usize::from(*ok);
                    }
                }
            }
            if n == 0 {
                continue;
            }
            let (lo, hi) = wilson(s, n, Z_95);
            out.push(Level {
                value,
                task: task.to_string(),
                successes: s,
                trials: n,
                rate: s as f64 / n as f64,
                wilson_lo: lo,
                wilson_hi: hi,
            });
        }
    }
    out
}

/// The values a parameter's levels stand for: the grid, or the bins' centres.
fn level_values(design: &Design, axis: &Axis) -> Vec<f64> {
    match design {
        Design::Grid(_) => axis.grid(),
        Design::Latin { samples, .. } => {
            let b = LATIN_BINS.min(*samples).max(1);
            let w = (axis.hi - axis.lo) / b as f64;
            (0..b).map(|k| axis.lo + w * (k as f64 + 0.5)).collect()
        }
    }
}

/// The level a value belongs to.
fn level_of(design: &Design, axis: &Axis, x: f64, values: &[f64]) -> Option<usize> {
    match design {
        Design::Grid(_) => values.iter().position(|v| *v == x),
        Design::Latin { .. } => {
            let b = values.len();
            if axis.hi == axis.lo {
                return Some(0);
            }
            let k = ((x - axis.lo) / (axis.hi - axis.lo) * b as f64).floor();
            Some((k.max(0.0) as usize).min(b - 1))
        }
    }
}

/// The sensitivity of `policy` to `axis` from its pooled levels and trials.
pub fn sensitivity(
    policy: &str,
    axis: &Axis,
    levels: &[Level],
    runs: &[PointOutcomes],
) -> Sensitivity {
    let pooled: Vec<&Level> = levels.iter().filter(|l| l.task == "all").collect();
    let worst = pooled
        .iter()
        .min_by(|a, b| a.rate.total_cmp(&b.rate))
        .map_or((f64::NAN, 0.0), |l| (l.value, l.rate));
    let best = pooled
        .iter()
        .max_by(|a, b| a.rate.total_cmp(&b.rate))
        .map_or((f64::NAN, 0.0), |l| (l.value, l.rate));
    let pairs: Vec<(f64, f64)> = runs
        .iter()
        .filter_map(|r| r.point.value(axis.param).map(|x| (x, r)))
        .flat_map(|(x, r)| {
            r.outcomes
                .iter()
                .map(move |(_, ok)| (x, f64::from(u8::from(*ok))))
        })
        .collect();
    let (r, p) = trend(&pairs);
    Sensitivity {
        policy: policy.to_string(),
        param: axis.param.name().to_string(),
        swing: best.1 - worst.1,
        worst_value: worst.0,
        best_value: best.0,
        trend_r: r,
        trend_p: p,
        trials: pairs.len(),
    }
}

/// Pearson's r of `(x, y)` and the two-sided p of n r² against χ²₁ (r = 0 and
/// p = 1 when either does not vary).
pub fn trend(pairs: &[(f64, f64)]) -> (f64, f64) {
    let n = pairs.len() as f64;
    if pairs.len() < 2 {
        return (0.0, 1.0);
    }
    let mx = pairs.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pairs.iter().map(|p| p.1).sum::<f64>() / n;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for &(x, y) in pairs {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx) * (x - mx);
        syy += (y - my) * (y - my);
    }
    if !(sxx > 0.0 && syy > 0.0) {
        return (0.0, 1.0);
    }
    let r = (sxy / (sxx * syy).sqrt()).clamp(-1.0, 1.0);
    let z = r.abs() * n.sqrt();
    (r, erfc(z / std::f64::consts::SQRT_2).min(1.0))
}

/// The complementary error function, to 1.2e-7 relative (Numerical Recipes' Chebyshev
/// fit, `erfcc`).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// Each policy's parameters, most moving first (by swing; ties by the trend's p).
pub fn rank(mut s: Vec<Sensitivity>) -> Vec<Sensitivity> {
    s.sort_by(|a, b| {
        a.policy
            .cmp(&b.policy)
            .then(b.swing.total_cmp(&a.swing))
            .then(a.trend_p.total_cmp(&b.trend_p))
    });
    s
}

/// The name of a parameter's unit, for tables and axes.
pub fn unit(p: Param) -> &'static str {
    match p {
        Param::LatencyMs => "ms added",
        Param::CameraMm => "mm, each camera",
        Param::CameraDeg => "deg, each camera",
        Param::FovDeg => "deg added",
        Param::Light => "x the rig's",
        _ => "x the scenario's",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erfc_matches_known_values() {
        for (x, want) in [
            (0.0, 1.0),
            (0.5, 0.479_500_122_186_953_5),
            (1.0, 0.157_299_207_050_285_1),
            (1.959_963_984_540_054 / std::f64::consts::SQRT_2, 0.05),
            (3.0, 2.209_049_699_858_544e-5),
            (-1.0, 1.842_700_792_949_715),
        ] {
            let got = erfc(x);
            assert!(
                (got - want).abs() <= 1.2e-7 * want,
                "erfc({x}) = {got}, want {want}"
            );
        }
    }

    #[test]
    fn a_rising_rate_has_a_positive_trend_and_its_swing() {
        let axis = Axis::parse("strength=0.5..1.5:3", 3).unwrap();
        let design = Design::Grid(vec![axis]);
        let points = design.points();
        // 2 of 20, 10 of 20, 18 of 20 at 0.5, 1.0, 1.5 (half of them on each task)
        let runs: Vec<PointOutcomes> = points
            .iter()
            .zip([2, 10, 18])
            .map(|(p, s)| PointOutcomes {
                point: p,
                outcomes: (0..20)
                    .map(|i| (if i % 2 == 0 { "jar" } else { "egg" }, i < s))
                    .collect(),
            })
            .collect();
        let lv = levels(&design, &axis, &runs);
        let all: Vec<&Level> = lv.iter().filter(|l| l.task == "all").collect();
        assert_eq!(all.len(), 3);
        assert_eq!((all[0].successes, all[0].trials), (2, 20));
        assert!(all[2].wilson_lo < 0.9 && all[2].wilson_hi > 0.9);
        let jar: Vec<&Level> = lv.iter().filter(|l| l.task == "jar").collect();
        assert_eq!((jar[1].successes, jar[1].trials), (5, 10));
        let s = sensitivity("b", &axis, &lv, &runs);
        assert!((s.swing - 0.8).abs() < 1e-12, "{s:?}");
        assert_eq!((s.worst_value, s.best_value), (0.5, 1.5));
        assert!(s.trend_r > 0.6 && s.trend_p < 1e-6, "{s:?}");
        // flat: no trend
        let flat: Vec<PointOutcomes> = points
            .iter()
            .map(|p| PointOutcomes {
                point: p,
                outcomes: (0..20).map(|i| ("jar", i < 10)).collect(),
            })
            .collect();
        let s = sensitivity("b", &axis, &levels(&design, &axis, &flat), &flat);
        assert_eq!(s.swing, 0.0);
        assert!(s.trend_p > 0.99, "{s:?}");
    }
}

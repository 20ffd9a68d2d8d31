//! Honest error bars for 20-trial success rates: the Wilson score interval, and an
//! exact paired test (exact McNemar, i.e. a two-sided sign test on the discordant
//! pairs) between two policies that met the same seeds.

use serde::Serialize;

/// The standard normal quantile of 97.5 % (two-sided 95 %).
pub const Z_95: f64 = 1.959_963_984_540_054;

/// The Wilson score interval of `successes` out of `trials` at normal quantile `z`:
/// `(lo, hi)` as fractions in `[0, 1]`. With no trials it is the whole `[0, 1]`.
pub fn wilson(successes: usize, trials: usize, z: f64) -> (f64, f64) {
    if trials == 0 {
        return (0.0, 1.0);
    }
    let n = trials as f64;
    let p = successes as f64 / n;
    let z2 = z * z;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denom;
    let half = z / denom * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// An exact McNemar test of two policies on paired trials.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairedTest {
    /// Pairs where the first policy succeeded and the second failed.
    pub only_first: usize,
    /// Pairs where the second policy succeeded and the first failed.
    pub only_second: usize,
    /// Pairs with the same result.
    pub concordant: usize,
    /// Two-sided exact p-value: `min(1, 2 · P[X ≤ min(b, c)])`, `X ~ Bin(b + c, ½)`
    /// (1 when no pair is discordant).
    pub p_value: f64,
}

/// The exact McNemar test of paired outcomes `a[i]`, `b[i]` (same seeds, same
/// order; extra entries of the longer slice are ignored).
pub fn mcnemar_exact(a: &[bool], b: &[bool]) -> PairedTest {
    let mut only_first = 0;
    let mut only_second = 0;
    let mut concordant = 0;
    for (&x, &y) in a.iter().zip(b) {
        match (x, y) {
            (true, false) => only_first += 1,
            (false, true) => only_second += 1,
            _ => concordant += 1,
        }
    }
    PairedTest {
        only_first,
        only_second,
        concordant,
        p_value: sign_test_two_sided(only_first, only_second),
    }
}

/// Two-sided exact sign test of `b` against `c` discordant pairs.
pub fn sign_test_two_sided(b: usize, c: usize) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    let k = b.min(c);
    // P[X <= k] for X ~ Bin(n, 1/2), summed in log space to stay exact enough for
    // any n (terms are C(n, i) / 2^n)
    let ln_half_n = n as f64 * 0.5f64.ln();
    let mut ln_c = 0.0; // ln C(n, 0)
    let mut tail = 0.0;
    for i in 0..=k {
        if i > 0 {
            ln_c += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        tail += (ln_c + ln_half_n).exp();
    }
    (2.0 * tail).min(1.0)
}

/// Kendall's τ-b between two score lists (ties allowed).
pub fn kendall_tau_b(a: &[f64], b: &[f64]) -> f64 {
    let (mut c, mut d, mut ta, mut tb) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for i in 0..a.len() {
        for j in i + 1..a.len() {
            let x = (a[i] - a[j]).signum() * ((a[i] - a[j]).abs() > 1e-12) as i32 as f64;
            let y = (b[i] - b[j]).signum() * ((b[i] - b[j]).abs() > 1e-12) as i32 as f64;
            if x == 0.0 && y == 0.0 {
            } else if x == 0.0 {
                ta += 1.0;
            } else if y == 0.0 {
                tb += 1.0;
            } else if x == y {
                c += 1.0;
            } else {
                d += 1.0;
            }
        }
    }
    let denom = ((c + d + ta) * (c + d + tb)).sqrt();
    if denom == 0.0 { 0.0 } else { (c - d) / denom }
}

/// SimplerEnv's Mean Maximum Rank Violation (Li et al., "Evaluating Real-World Robot
/// Manipulation Policies in Simulation", 2024) between simulated and real success
/// rates of the same policies: for each policy the largest real-rate gap to another
/// policy that the simulation orders the other way, averaged over the policies. 0 when
/// the simulation orders every pair as the real robot does; in rate units (0..1).
pub fn mmrv(sim: &[f64], real: &[f64]) -> f64 {
    let n = sim.len().min(real.len());
    if n == 0 {
        return 0.0;
    }
    let worst = |i: usize| {
        (0..n)
            .filter(|&j| (sim[i] < sim[j]) != (real[i] < real[j]))
            .map(|j| (real[i] - real[j]).abs())
            .fold(0.0, f64::max)
    };
    (0..n).map(worst).sum::<f64>() / n as f64
}

/// Pearson's correlation of two lists; `None` when either is constant (a task every
/// policy passes or fails has no correlation to give).
pub fn pearson(a: &[f64], b: &[f64]) -> Option<f64> {
    let n = a.len().min(b.len());
    if n < 2 {
        return None;
    }
    let (ma, mb) = (
        a[..n].iter().sum::<f64>() / n as f64,
        b[..n].iter().sum::<f64>() / n as f64,
    );
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a[..n].iter().zip(&b[..n]) {
        let (x, y) = (x - ma, y - mb);
        sab += x * y;
        saa += x * x;
        sbb += y * y;
    }
    if saa < 1e-15 || sbb < 1e-15 {
        return None;
    }
    Some(sab / (saa * sbb).sqrt())
}

/// How far chance alone moves a ranking: τ-b of rows' mean success rates against a
/// reference ranking, over tables redrawn from the measured one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RankSpread {
    /// Tables drawn.
    pub draws: usize,
    /// τ-b of the table as measured.
    pub measured: f64,
    /// 2.5 % quantile of τ-b over the drawn tables.
    pub lo: f64,
    /// 97.5 % quantile of τ-b over the drawn tables.
    pub hi: f64,
    /// The τ-b a draw must reach to count in `share_at_least`.
    pub threshold: f64,
    /// Share of drawn tables whose τ-b reaches `threshold`.
    pub share_at_least: f64,
}

/// A parametric bootstrap of a ranking by success. `rows[r]` lists row `r`'s cells as
/// `(successes, trials)` (a row's score is its mean rate over its cells, as the
/// paper's Mean column); each draw replaces every cell by `Binomial(trials,
/// successes / trials)`, i.e. reruns its trials at the rate they showed, and takes
/// τ-b of the rows' means against `reference`. Same `seed`, same spread.
pub fn tau_b_spread(
    rows: &[Vec<(usize, usize)>],
    reference: &[f64],
    threshold: f64,
    draws: usize,
    seed: u64,
) -> RankSpread {
    let rate = |k: usize, n: usize| if n == 0 { 0.0 } else { k as f64 / n as f64 };
    // a row's score: the mean of its cells' rates, each cell mapped by `f`
    let mean = |cells: &[(usize, usize)], f: &mut dyn FnMut(usize, usize) -> f64| {
        cells.iter().map(|&(k, n)| f(k, n)).sum::<f64>() / cells.len().max(1) as f64
    };
    let measured_means: Vec<f64> = rows
        .iter()
        .map(|r| mean(r, &mut |k, n| rate(k, n)))
        .collect();
    let mut rng = haptic_common::SeededRng::new_mixed(seed ^ 0x7A0B_5EED_0000_0001);
    // uniform is in (0, 1]: P[u <= p] = p, exactly 0 and 1 at the ends
    let mut redraw = |k: usize, n: usize| {
        let p = rate(k, n);
        rate((0..n).filter(|_| rng.uniform_nonzero() <= p).count(), n)
    };
    let mut taus: Vec<f64> = (0..draws)
        .map(|_| {
            let means: Vec<f64> = rows.iter().map(|cells| mean(cells, &mut redraw)).collect();
            kendall_tau_b(&means, reference)
        })
        .collect();
    taus.sort_by(f64::total_cmp);
    let quantile = |q: f64| {
        if taus.is_empty() {
            f64::NAN
        } else {
            taus[((q * (taus.len() - 1) as f64).round() as usize).min(taus.len() - 1)]
        }
    };
    RankSpread {
        draws,
        measured: kendall_tau_b(&measured_means, reference),
        lo: quantile(0.025),
        hi: quantile(0.975),
        threshold,
        share_at_least: taus.iter().filter(|&&t| t >= threshold - 1e-12).count() as f64
            / draws.max(1) as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_hand_values() {
        // 19/20: p = .95, z² = 3.8415; centre = (.95 + .096037) / 1.192073 = .877495;
        // half = 1.644141 · sqrt(.002375 + .002401) = .113594 → [.7639, .9911]
        let (lo, hi) = wilson(19, 20, Z_95);
        assert!((lo - 0.7639).abs() < 1e-4, "{lo}");
        assert!((hi - 0.9911).abs() < 1e-4, "{hi}");
        // 10/20 is symmetric about .5: half = 1.644141 · sqrt(.0125 + .002401) = .2007
        let (lo, hi) = wilson(10, 20, Z_95);
        assert!((lo - 0.2993).abs() < 1e-4 && (hi - 0.7007).abs() < 1e-4);
        assert!((lo + hi - 1.0).abs() < 1e-12);
        // 0/20: lo = 0, hi = z²/n / (1 + z²/n) = .192073 / 1.192073 = .16113
        let (lo, hi) = wilson(0, 20, Z_95);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.16113).abs() < 1e-4, "{hi}");
        let (lo, hi) = wilson(20, 20, Z_95);
        assert!((lo - 0.83887).abs() < 1e-4 && hi == 1.0);
        assert_eq!(wilson(0, 0, Z_95), (0.0, 1.0));
    }

    #[test]
    fn exact_test_matches_hand_values() {
        // b = 0, c = 5: 2 · (1/32) = .0625
        assert!((sign_test_two_sided(0, 5) - 0.0625).abs() < 1e-12);
        // b = 1, c = 9: P[X ≤ 1] = (1 + 10) / 1024; two-sided 22/1024 = .021484375
        assert!((sign_test_two_sided(1, 9) - 22.0 / 1024.0).abs() < 1e-12);
        assert!((sign_test_two_sided(9, 1) - 22.0 / 1024.0).abs() < 1e-12);
        // b = 2, c = 8: (1 + 10 + 45) / 1024 · 2 = 112/1024
        assert!((sign_test_two_sided(2, 8) - 112.0 / 1024.0).abs() < 1e-12);
        // balanced discordance is no evidence at all
        assert_eq!(sign_test_two_sided(3, 3), 1.0);
        assert_eq!(sign_test_two_sided(0, 0), 1.0);
        // b = 0, c = 20: 2 / 2^20
        assert!((sign_test_two_sided(0, 20) - 2.0 / 1_048_576.0).abs() < 1e-15);
    }

    #[test]
    fn mcnemar_counts_discordant_pairs() {
        let a = [true, true, false, false, true, true];
        let b = [true, false, false, true, false, false];
        let t = mcnemar_exact(&a, &b);
        assert_eq!((t.only_first, t.only_second, t.concordant), (3, 1, 2));
        // n = 4, k = 1: (1 + 4) / 16 · 2 = .625
        assert!((t.p_value - 0.625).abs() < 1e-12);
    }

    #[test]
    fn kendall_tau_by_hand() {
        assert_eq!(kendall_tau_b(&[1.0, 2.0, 3.0], &[10.0, 20.0, 30.0]), 1.0);
        assert_eq!(kendall_tau_b(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]), -1.0);
        // one adjacent swap among (4 choose 2) = 6 pairs: C = 5, D = 1
        let p = [75.0, 80.0, 81.7, 86.7];
        let q = [80.0, 75.0, 81.7, 86.7];
        assert!((kendall_tau_b(&p, &q) - (4.0 / 6.0)).abs() < 1e-12);
        // a swap across a third value: (0,1), (0,2), (1,2) discordant, C = D = 3
        let p = [81.7, 75.0, 80.0, 86.7];
        let q = [75.0, 81.7, 80.0, 86.7];
        assert_eq!(kendall_tau_b(&p, &q), 0.0);
        // ties: τ-b = (C - D) / sqrt((C+D+Tx)(C+D+Ty)); here C=2, D=0, Tx=1, Ty=0
        let t = kendall_tau_b(&[1.0, 1.0, 2.0], &[1.0, 2.0, 3.0]);
        assert!((t - 2.0 / (3.0f64 * 2.0).sqrt()).abs() < 1e-12, "{t}");
    }

    #[test]
    fn rank_spread_follows_chance_and_only_chance() {
        // cells at 0 or 1 cannot move: every draw is the measured table
        let fixed = vec![
            vec![(0, 20), (20, 20)],
            vec![(20, 20), (20, 20)],
            vec![(0, 20), (0, 20)],
        ];
        let s = tau_b_spread(&fixed, &[2.0, 3.0, 1.0], 0.6, 500, 7);
        assert_eq!(
            (s.measured, s.lo, s.hi, s.share_at_least),
            (1.0, 1.0, 1.0, 1.0)
        );
        let s = tau_b_spread(&fixed, &[3.0, 2.0, 1.0], 0.6, 500, 7);
        assert!((s.measured - 1.0 / 3.0).abs() < 1e-12 && s.lo == s.hi);
        assert_eq!(s.share_at_least, 0.0);
        // the paper's ablation table (16/18/15, 11/17/17, 14/19/15, 15/18/19 of 20)
        // rerun at its own rates agrees with itself at τ-b >= 0.6 in 60.5 % of 20,000
        // draws of an independent simulation (Python, another generator); 10,000 draws
        // here have a standard error of 0.5 points
        let paper: Vec<Vec<(usize, usize)>> =
            [[16, 18, 15], [11, 17, 17], [14, 19, 15], [15, 18, 19]]
                .iter()
                .map(|r| r.iter().map(|&k| (k, 20)).collect())
                .collect();
        let means = [81.7, 75.0, 80.0, 86.7];
        let s = tau_b_spread(&paper, &means, 0.6, 10_000, 1);
        assert_eq!(s.measured, 1.0);
        assert!((0.57..0.64).contains(&s.share_at_least), "{s:?}");
        assert!(s.lo < 0.0 && s.hi == 1.0, "{s:?}");
        assert_eq!(
            s,
            tau_b_spread(&paper, &means, 0.6, 10_000, 1),
            "same seed, same spread"
        );
        assert_ne!(s, tau_b_spread(&paper, &means, 0.6, 10_000, 2));
        // well separated rates keep their order nearly always
        let apart: Vec<Vec<(usize, usize)>> =
            [2, 8, 14, 20].iter().map(|&k| vec![(k, 20); 3]).collect();
        let s = tau_b_spread(&apart, &[1.0, 2.0, 3.0, 4.0], 0.6, 2000, 3);
        assert!(s.share_at_least > 0.99, "{s:?}");
    }

    #[test]
    fn mmrv_counts_the_largest_real_gap_the_simulation_orders_the_other_way() {
        // same order: no violation
        assert_eq!(mmrv(&[0.1, 0.5, 0.9], &[0.2, 0.4, 0.8]), 0.0);
        // the order reversed: every pair is a violation, each policy's largest real gap
        // counts: 0.6 (policy 0 to 2), 0.4 (1 to 2), 0.6 (2 to 0)
        let m = mmrv(&[0.9, 0.5, 0.1], &[0.2, 0.4, 0.8]);
        assert!((m - (0.6 + 0.4 + 0.6) / 3.0).abs() < 1e-12, "{m}");
    }

    #[test]
    fn pearson_is_one_for_a_line_and_undefined_for_a_constant() {
        let r = pearson(&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.5]).unwrap();
        assert!(r > 0.99 && r <= 1.0);
        assert!((pearson(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]).unwrap() + 1.0).abs() < 1e-12);
        assert_eq!(pearson(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]), None);
    }
}

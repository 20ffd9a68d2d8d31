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
}

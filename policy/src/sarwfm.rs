//! SA-RWFM (Safety-Aware Reward-Weighted Flow Matching): Algorithm 1 of the paper,
//! line by line, plus the anchor regulariser and the warm-up schedule.
//!
//! | Alg. 1 line | here |
//! |---|---|
//! | 4 per-element FM loss `ℓ_{i,h,j}` | [`crate::FlowModel::fm_loss_elements`] |
//! | 5 masked per-sample loss `L_i` (Eq. 11) | [`crate::flow_matching::masked_per_sample_loss`] |
//! | 6 chunk return `Σ_k γ^k r_{t+k}` | [`chunk_return`] |
//! | 7 episode reward | [`RewardScores::episode`] (given) |
//! | 8 group-robust normalisation (Eq. 13) | [`robust_z`] |
//! | 9 advantage `A_i` (Eq. 15) | [`sample_weights`] |
//! | 10–11 `exp(α A)`, clip, renormalise | [`sample_weights`] |
//! | 12 `L_rwfm = Σ w L / Σ w` | [`weighted_loss`] |
//! | 13 `L_anchor` | [`Anchor::loss`] |
//! | 14–15 `L_total`, update | [`crate::Trainer::rwfm_step`] |

use std::collections::BTreeMap;

use candle_core::{Tensor, Var};
use serde::{Deserialize, Serialize};

use crate::error::{PolicyError, Result};
use crate::params::ParamStore;
use haptic_common::stats::median_midpoint;

/// SA-RWFM hyper-parameters. Defaults are the paper's where it gives them
/// (`α = 0.25, β = 0.7, γ = 0.99, c_A = 6, w ∈ [0.25, 4]`); the anchor strength and
/// the warm-up are ours (the paper gives none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RwfmConfig {
    /// Weight temperature `α` after warm-up (0.25).
    pub alpha: f64,
    /// Episode share `β` of the advantage (0.7).
    pub beta: f64,
    /// Chunk-return discount `γ` (0.99).
    pub gamma: f64,
    /// Advantage clip `c_A` (6).
    pub c_a: f64,
    /// Lower weight clip `w_min` (0.25).
    pub w_min: f64,
    /// Upper weight clip `w_max` (4.0).
    pub w_max: f64,
    /// `ε` of Eq. 11's denominator, and the MAD below which the robust scale falls
    /// back to the standard deviation (1e-6).
    pub eps: f64,
    /// The least robust scale of Eq. 13, `scale_g = max(1.4826 · MAD_g, floor)`, in
    /// reward units (0.1; the paper's `ε`, which it leaves open). Chunk returns and
    /// episode rewards that differ by less than a tenth of one severe violation step
    /// (the reward's λ make one cost about 1) are alike. Measured on `generate
    /// --paper`: a clean demonstration's chunks mostly return exactly 0 or a few
    /// thousandths (under-force flickers below `f_min`, the 5% quantile of clean
    /// grips), so the tasks' MADs were 1e-5 to 2e-3 and a chunk that paid 0.004 scored
    /// z = -20, the clipped advantage of an over-squeeze: 30% of the clean waffle
    /// samples and 16% of the jar's got the faults' weight. With the floor at 0.1, none
    /// (at 0.01: 2% and 7%; at 1 the faults' weights rise to 0.4-0.85, losing them).
    /// Checkpoints from before it read 0 (the old rule: the MAD's scale down to `eps`).
    #[serde(default)]
    pub scale_floor: f64,
    /// Anchor strength `λ_anchor` after warm-up (0.1).
    pub lambda_anchor: f64,
    /// Anchor strength at step 0 (1.0).
    pub lambda_anchor_start: f64,
    /// Warm-up length in optimizer steps (500): `α` ramps linearly from 0 to `alpha`
    /// and `λ_anchor` linearly from `lambda_anchor_start` to `lambda_anchor`.
    pub warmup_steps: u64,
}

impl Default for RwfmConfig {
    fn default() -> Self {
        Self {
            alpha: 0.25,
            beta: 0.7,
            gamma: 0.99,
            c_a: 6.0,
            w_min: 0.25,
            w_max: 4.0,
            eps: 1e-6,
            scale_floor: 0.1,
            lambda_anchor: 0.1,
            lambda_anchor_start: 1.0,
            warmup_steps: 500,
        }
    }
}

impl RwfmConfig {
    /// Warm-up progress at optimizer step `step`, in `[0, 1]`.
    fn progress(&self, step: u64) -> f64 {
        if self.warmup_steps == 0 {
            1.0
        } else {
            (step as f64 / self.warmup_steps as f64).min(1.0)
        }
    }

    /// `α` at `step`: `alpha · min(1, step / warmup_steps)`. At step 0 every weight is
    /// `exp(0) = 1`: training starts as plain flow matching.
    pub fn alpha_at(&self, step: u64) -> f64 {
        self.alpha * self.progress(step)
    }

    /// `λ_anchor` at `step`: linear from `lambda_anchor_start` (strong pull to the
    /// baseline while the weights sharpen) to `lambda_anchor`, then constant.
    pub fn lambda_at(&self, step: u64) -> f64 {
        let p = self.progress(step);
        self.lambda_anchor_start * (1.0 - p) + self.lambda_anchor * p
    }

    /// Checks ranges; errors name the key.
    pub fn validate(&self) -> Result<()> {
        let bad = |k: &str, m: &str| Err(PolicyError::bad_config(format!("rwfm.{k}"), m));
        if !(self.alpha >= 0.0) {
            return bad("alpha", "must be ≥ 0");
        }
        if !(0.0..=1.0).contains(&self.beta) {
            return bad("beta", "must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", "must be in [0, 1]");
        }
        if !(self.c_a > 0.0) {
            return bad("c_a", "must be > 0");
        }
        if !(self.w_min > 0.0 && self.w_min <= self.w_max) {
            return bad("w_min", "need 0 < w_min ≤ w_max");
        }
        if !(self.eps > 0.0) {
            return bad("eps", "must be > 0");
        }
        if !(self.scale_floor >= 0.0 && self.scale_floor.is_finite()) {
            return bad("scale_floor", "must be a finite number ≥ 0");
        }
        if !(self.lambda_anchor >= 0.0 && self.lambda_anchor_start >= 0.0) {
            return bad("lambda_anchor", "must be ≥ 0");
        }
        Ok(())
    }
}

/// Discounted chunk return `R^chunk_t = Σ_{k=0}^{H-1} γ^k r_{t+k}` of the per-step
/// rewards `rewards = [r_t, …, r_{t+H-1}]` (Alg. 1 line 6).
pub fn chunk_return(rewards: &[f32], gamma: f64) -> f32 {
    let mut acc = 0.0f64;
    let mut g = 1.0f64;
    for &r in rewards {
        acc += g * f64::from(r);
        g *= gamma;
    }
    acc as f32
}

/// Location and scale of one group.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustStats {
    /// `median_g(x)`.
    pub median: f64,
    /// `MAD_g(x) = median_g(|x − median_g(x)|)`: the *median* absolute deviation,
    /// whose normal-consistency constant is the paper's 1.4826 (the paper's text
    /// spells MAD "Mean Absolute Deviation"; 1.4826 belongs to the median one).
    pub mad: f64,
    /// The scale used: `max(1.4826 · MAD, floor)`, or `max(std, ε, floor)` (population
    /// std) when the MAD is degenerate (`1.4826 · MAD ≤ ε`, e.g. more than half the
    /// values equal).
    pub scale: f64,
}

/// Robust statistics of `xs` (non-empty), the scale at least `floor`.
pub fn robust_stats(xs: &[f64], eps: f64, floor: f64) -> RobustStats {
    let mut v = xs.to_vec();
    let med = median_midpoint(&mut v);
    let mut dev: Vec<f64> = xs.iter().map(|x| (x - med).abs()).collect();
    let mad = median_midpoint(&mut dev);
    let scale = if 1.4826 * mad > eps {
        1.4826 * mad
    } else {
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let std = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        std.max(eps)
    }
    .max(floor);
    RobustStats {
        median: med,
        mad,
        scale,
    }
}

/// Group-wise robust z-scores `z = (x − median_g) / scale_g` (Eq. 13, Alg. 1 line
/// 8): each value is normalised among the values of its own group label (see
/// [`robust_stats`] for `eps` and `floor`).
pub fn robust_z(values: &[f32], groups: &[u32], eps: f64, floor: f64) -> Result<Vec<f64>> {
    if values.len() != groups.len() {
        return Err(PolicyError::bad_input(
            "groups",
            format!("{} labels for {} values", groups.len(), values.len()),
        ));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(PolicyError::bad_input(format!("scores[{i}]"), "not finite"));
    }
    let mut by_group: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
    for (i, g) in groups.iter().enumerate() {
        by_group.entry(*g).or_default().push(i);
    }
    let mut z = vec![0.0; values.len()];
    for idx in by_group.values() {
        let xs: Vec<f64> = idx.iter().map(|&i| f64::from(values[i])).collect();
        let st = robust_stats(&xs, eps, floor);
        for (&i, x) in idx.iter().zip(&xs) {
            z[i] = (x - st.median) / st.scale;
        }
    }
    Ok(z)
}

/// The reward inputs of one batch, one value per sample.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RewardScores {
    /// Chunk returns `R^chunk_i` (see [`chunk_return`]).
    pub chunk: Vec<f32>,
    /// Episode rewards `R^epi_i`.
    pub episode: Vec<f32>,
    /// Group labels `g_i` (e.g. the task): scores are normalised within a group.
    pub group: Vec<u32>,
}

/// Every intermediate of Alg. 1 lines 8–11, per sample.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleWeights {
    /// `z^chunk_i`.
    pub z_chunk: Vec<f64>,
    /// `z^epi_i`.
    pub z_epi: Vec<f64>,
    /// `A_i = clip(β z^epi + (1 − β) z^chunk, −c_A, c_A)`.
    pub advantage: Vec<f64>,
    /// `w^raw_i = exp(α A_i)`.
    pub raw: Vec<f64>,
    /// `w^clip_i = clip(w^raw_i, w_min, w_max)`.
    pub clipped: Vec<f64>,
    /// `w_i = w^clip_i / mean_b(w^clip_b)` (mean 1 over the batch).
    pub weights: Vec<f32>,
}

/// Alg. 1 lines 8–11 with temperature `alpha` (the warm-up's current `α`).
pub fn sample_weights(
    scores: &RewardScores,
    alpha: f64,
    cfg: &RwfmConfig,
) -> Result<SampleWeights> {
    let b = scores.chunk.len();
    if b == 0 || scores.episode.len() != b || scores.group.len() != b {
        return Err(PolicyError::bad_input(
            "scores",
            format!(
                "{} chunk, {} episode and {} group values: need the same non-zero count",
                b,
                scores.episode.len(),
                scores.group.len()
            ),
        ));
    }
    let z_chunk = robust_z(&scores.chunk, &scores.group, cfg.eps, cfg.scale_floor)?;
    let z_epi = robust_z(&scores.episode, &scores.group, cfg.eps, cfg.scale_floor)?;
    let advantage: Vec<f64> = z_epi
        .iter()
        .zip(&z_chunk)
        .map(|(e, c)| (cfg.beta * e + (1.0 - cfg.beta) * c).clamp(-cfg.c_a, cfg.c_a))
        .collect();
    let raw: Vec<f64> = advantage.iter().map(|a| (alpha * a).exp()).collect();
    let clipped: Vec<f64> = raw.iter().map(|w| w.clamp(cfg.w_min, cfg.w_max)).collect();
    let mean = clipped.iter().sum::<f64>() / b as f64;
    let weights = clipped.iter().map(|w| (w / mean) as f32).collect();
    Ok(SampleWeights {
        z_chunk,
        z_epi,
        advantage,
        raw,
        clipped,
        weights,
    })
}

/// `L_rwfm = Σ_i w_i L_i / Σ_i w_i` (Alg. 1 line 12), a scalar tensor, for
/// per-sample losses `[B]` and weights (`B` values, > 0).
pub fn weighted_loss(per_sample: &Tensor, weights: &[f32]) -> Result<Tensor> {
    check_weights(weights, per_sample.dim(0)?)?;
    weighted_loss_part(per_sample, weights, weight_sum(weights))
}

/// Errors unless there are `b` weights, each finite and > 0.
pub(crate) fn check_weights(weights: &[f32], b: usize) -> Result<()> {
    if weights.len() != b {
        return Err(PolicyError::bad_input(
            "weights",
            format!("{} weights for {b} samples", weights.len()),
        ));
    }
    if let Some(i) = weights.iter().position(|w| !(*w > 0.0) || !w.is_finite()) {
        return Err(PolicyError::bad_input(
            format!("weights[{i}]"),
            "must be finite and > 0",
        ));
    }
    Ok(())
}

/// `Σ_i w_i` in f64, the denominator of [`weighted_loss`].
pub(crate) fn weight_sum(weights: &[f32]) -> f64 {
    weights.iter().map(|&x| f64::from(x)).sum()
}

/// `Σ_{i ∈ part} w_i L_i / sum_w`: one shard's share of [`weighted_loss`], whose
/// shares over a split of the batch add up to it (`sum_w` of the whole batch).
pub(crate) fn weighted_loss_part(
    per_sample: &Tensor,
    weights: &[f32],
    sum_w: f64,
) -> Result<Tensor> {
    let w = Tensor::from_slice(weights, per_sample.dim(0)?, per_sample.device())?;
    Ok(((per_sample * w)?.sum_all()? / sum_w)?)
}

/// One anchored tensor: the current variable and its reference block.
#[derive(Debug, Clone)]
struct AnchorEntry {
    name: String,
    var: Var,
    theta0: Tensor,
}

/// The anchor regulariser `L_anchor = (1/|Θ|) Σ_{p∈Θ} ‖θ_p − θ⁰_p‖²` (Alg. 1 line
/// 13): `p` runs over parameter **tensors**, `‖·‖²` is the squared Frobenius norm and
/// `|Θ|` the number of anchored tensors.
///
/// `Θ` is every parameter the model shares with the reference θ0 (the baseline's
/// weights). A reference tensor smaller than the model's is compared with the
/// model's leading block: for the state projection, the teacher's `W_T[:, :6]` is
/// anchored to the baseline's `W`, while the tactile columns `W_T[:, 6:]` and the
/// tactile encoder, which θ0 does not have, are free.
#[derive(Debug, Clone)]
pub struct Anchor {
    entries: Vec<AnchorEntry>,
}

impl Anchor {
    /// Anchors `params` to `reference` (name → θ0 tensor). Every reference name must be
    /// a parameter whose shape contains the reference's (errors name the tensor).
    pub fn new(params: &ParamStore, reference: &BTreeMap<String, Tensor>) -> Result<Self> {
        let mut entries = Vec::new();
        for (name, theta0) in reference {
            let var = params.var(name).ok_or_else(|| {
                PolicyError::bad_input(
                    format!("anchor.{name}"),
                    "the model has no parameter of that name",
                )
            })?;
            let (cur, refd) = (var.dims(), theta0.dims());
            if cur.len() != refd.len() || cur.iter().zip(refd).any(|(c, r)| r > c) {
                return Err(PolicyError::bad_input(
                    format!("anchor.{name}"),
                    format!("reference shape {refd:?} does not fit in parameter shape {cur:?}"),
                ));
            }
            entries.push(AnchorEntry {
                name: name.clone(),
                var,
                theta0: theta0.detach(),
            });
        }
        if entries.is_empty() {
            return Err(PolicyError::bad_input("anchor", "no reference tensor"));
        }
        Ok(Self { entries })
    }

    /// Names of the anchored tensors, sorted.
    pub fn names(&self) -> Vec<&str> {
        self.entries.iter().map(|e| e.name.as_str()).collect()
    }

    /// Each anchored tensor's name, its shape and the shape of its leading block that
    /// θ0 covers (the same, except for `W_T`, whose tactile columns θ0 lacks).
    pub fn blocks(&self) -> impl Iterator<Item = (&str, &[usize], &[usize])> {
        self.entries
            .iter()
            .map(|e| (e.name.as_str(), e.var.dims(), e.theta0.dims()))
    }

    /// `L_anchor` as a scalar tensor (differentiable in the parameters).
    pub fn loss(&self) -> Result<Tensor> {
        let mut total: Option<Tensor> = None;
        for e in &self.entries {
            let mut cur = e.var.as_tensor().clone();
            for (d, &n) in e.theta0.dims().iter().enumerate() {
                if cur.dim(d)? != n {
                    cur = cur.narrow(d, 0, n)?;
                }
            }
            let sq = (cur - &e.theta0)?.sqr()?.sum_all()?;
            total = Some(match total {
                Some(t) => (t + sq)?,
                None => sq,
            });
        }
        let total = total.ok_or_else(|| PolicyError::bad_input("anchor", "no reference tensor"))?;
        Ok((total / self.entries.len() as f64)?)
    }
}

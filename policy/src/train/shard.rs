//! Data parallelism over the batch for [`super::Trainer`]'s step: the batch, its
//! flow draw and its weights split into a fixed number of contiguous shards, each
//! shard's forward and backward pass a rayon task, their gradients added in shard
//! order. It touches the model's forward pass and candle's backward pass only; the
//! optimizer, the generator and the weights stay with the trainer.
//!
//! The split does not depend on the thread count: a batch of `b ≥ 2` samples is
//! always cut into `min(shards, b)` shards ([`DEFAULT_SHARDS`] = 2), the first
//! `b mod n` of them one sample longer; a batch of one is one shard. Each shard's
//! computation is the same whichever thread runs it, and the sum of the shards'
//! gradients is taken in shard order, so the bits are those of any number of
//! threads. They are not those of one unsplit pass: a weight's gradient is a sum over
//! all the batch's rows, which the split computes as two partial sums added.
//!
//! Threads: with at least as many rayon threads as shards, each shard runs on a pool
//! of its own (`threads / shards` threads, made once and kept), so the kernels' and
//! gemm's splits stay inside their shard; with fewer, the shards run one after the
//! other on a pool as large as the caller's (a rayon worker starts a kernel's split
//! at once; a thread outside the pool hands each one over and waits, per op). Candle's own pool for element-wise ops, one for the
//! whole process, would make the shards queue for it:
//! [`prefer_unpooled_elementwise`] turns it off.
//!
//! The shards' losses add up to the step's loss: shard `s` minimises
//! `Σ_{i∈s} w_i L_i / Σ_{all} w_i`, plus the token loss of its samples (a mean)
//! scaled by its share of the batch, and shard 0 alone carries the anchor term
//! `λ · L_anchor`, which depends on the weights only. Nothing in the model mixes
//! samples: every layer norm, softmax and convolution is per sample or per token.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex, PoisonError};

use candle_core::Tensor;
use candle_core::backprop::GradStore;
use rayon::prelude::*;
use rayon::{ThreadPool, ThreadPoolBuilder};

use crate::batch::Batch;
use crate::distill::token_loss;
use crate::error::{PolicyError, Result};
use crate::flow_matching::{FlowDraw, masked_per_sample_loss};
use crate::model::FlowModel;
use crate::sarwfm::{weight_sum, weighted_loss_part};
use crate::train_config::TrainConfig;

/// The environment variable that sizes candle's pool for element-wise ops.
const CANDLE_THREADS_VAR: &str = "CANDLE_NUM_THREADS";

/// Makes candle run its element-wise ops (and the backward pass's gradient sums) in
/// the calling thread (`CANDLE_NUM_THREADS=1`) unless the user set the variable.
/// By default candle hands every op on 64 Ki elements or more to a pool of one
/// spinning worker per further core, one op at a time for the whole process: the
/// two shards of a step then queue for it while its worker spins on a core they
/// need. On the 2-core machine, two threads, batch 64, the Baseline's step took 58
/// ms with the pool and 25 ms without (40 and 30 ms unsharded); one thread has no
/// pool either way.
///
/// # Safety
///
/// Writes the process environment, which C code (libc) reads unsynchronised, and
/// candle reads it once, at its first large op: call it before any other thread
/// starts, e.g. as the first statement of `main`.
pub unsafe fn prefer_unpooled_elementwise() {
    if std::env::var_os(CANDLE_THREADS_VAR).is_none() {
        // SAFETY: the caller guarantees that no other thread runs yet.
        unsafe { std::env::set_var(CANDLE_THREADS_VAR, "1") };
    }
}

/// Shards of a training batch (two: one per core of the machines this runs on).
pub(crate) const DEFAULT_SHARDS: usize = 2;

/// The shards `(start, len)` of a batch of `b` samples split `shards` ways (see the
/// module's rule).
pub(crate) fn shard_ranges(b: usize, shards: usize) -> Vec<(usize, usize)> {
    let n = shards.clamp(1, b.max(1));
    let (q, r) = (b / n, b % n);
    let mut start = 0;
    (0..n)
        .map(|i| {
            let len = q + usize::from(i < r);
            let range = (start, len);
            start += len;
            range
        })
        .collect()
}

/// What a step's loss needs: the model, the settings, the batch with its draw and
/// weights, and the anchor term `λ · L_anchor` when there is one.
pub(crate) struct StepInputs<'a> {
    pub model: &'a FlowModel,
    pub cfg: &'a TrainConfig,
    pub batch: &'a Batch,
    pub draw: &'a FlowDraw,
    pub weights: &'a [f32],
    pub anchor_term: Option<&'a Tensor>,
    pub teacher_tokens: Option<&'a Tensor>,
}

/// The gradients of one step and the losses they came from.
pub(crate) struct StepGradients {
    /// The shards' gradients added, shard 0 first.
    pub grads: GradStore,
    /// Per-sample losses `L_i` `[B]` (detached).
    pub per: Tensor,
    /// The token loss over the batch, the shards' pieces added (detached).
    pub token: Option<Tensor>,
}

/// Masked per-sample losses `L_i` `[B]` of `batch` at noise `[B, K·A]` and times
/// `t` (the gripper's values weighted by `cfg.gripper_loss_weight`).
pub(crate) fn per_sample_loss(
    model: &FlowModel,
    cfg: &TrainConfig,
    batch: &Batch,
    noise: &Tensor,
    t: &[f32],
) -> Result<Tensor> {
    let mc = model.config();
    let mut ell = model.fm_loss_elements(batch, noise, t)?;
    if cfg.gripper_loss_weight != 1.0 {
        let w: Vec<f32> = (0..mc.action_dim)
            .map(|j| {
                if j % mc.arm_dof == mc.arm_dof - 1 {
                    cfg.gripper_loss_weight as f32
                } else {
                    1.0
                }
            })
            .collect();
        let w = Tensor::from_slice(&w, (1, 1, mc.action_dim), model.device())?;
        ell = ell.broadcast_mul(&w)?;
    }
    masked_per_sample_loss(
        &ell,
        &batch.dof_mask,
        batch.step_mask.as_ref(),
        cfg.rwfm.eps,
    )
}

/// Thread pools for `shards` shards of `threads` threads each, made once per pair
/// and kept.
fn shard_pools(shards: usize, threads: usize) -> Result<Arc<Vec<ThreadPool>>> {
    /// Pools by (shards, threads per shard).
    type Pools = BTreeMap<(usize, usize), Arc<Vec<ThreadPool>>>;
    static POOLS: Mutex<Pools> = Mutex::new(BTreeMap::new());
    let mut pools = POOLS.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some(p) = pools.get(&(shards, threads)) {
        return Ok(p.clone());
    }
    let made = (0..shards)
        .map(|i| {
            ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(move |t| format!("shard{i}-{t}"))
                .build()
                .map_err(|e| PolicyError::bad_input("shard thread pool", e.to_string()))
        })
        .collect::<Result<Vec<_>>>()?;
    let made = Arc::new(made);
    pools.insert((shards, threads), made.clone());
    Ok(made)
}

/// One shard's backward pass: its gradients, its per-sample losses and its piece
/// of the token loss.
type ShardOut = (GradStore, Tensor, Option<Tensor>);

/// The step's gradients over `shards` shards (see the module's rule), computed in
/// parallel. `weights` must have been checked (one per sample, > 0).
pub(crate) fn gradients(inp: &StepInputs<'_>, shards: usize) -> Result<StepGradients> {
    let b = inp.batch.len();
    let sum_w = weight_sum(inp.weights);
    let ranges = shard_ranges(b, shards);
    let run = |(i, &(start, len)): (usize, &(usize, usize))| -> Result<ShardOut> {
        let whole = len == b;
        let part = if whole {
            inp.batch.clone()
        } else {
            inp.batch.narrow(start, len)?
        };
        let noise = inp.draw.noise.narrow(0, start, len)?;
        let t = &inp.draw.t[start..start + len];
        let per = per_sample_loss(inp.model, inp.cfg, &part, &noise, t)?;
        let mut loss = weighted_loss_part(&per, &inp.weights[start..start + len], sum_w)?;
        if i == 0
            && let Some(a) = inp.anchor_term
        {
            loss = (loss + a)?;
        }
        let token = match inp.teacher_tokens {
            Some(tt) => {
                let l = token_loss(inp.model, &part.obs, &tt.narrow(0, start, len)?)?;
                Some(if whole {
                    l
                } else {
                    (l * (len as f64 / b as f64))?
                })
            }
            None => None,
        };
        if let Some(l) = &token {
            loss = (loss + l)?;
        }
        Ok((loss.backward()?, per.detach(), token.map(|l| l.detach())))
    };
    let threads = rayon::current_num_threads();
    let parts: Vec<ShardOut> = if ranges.len() == 1 || threads < ranges.len() {
        // one after the other on a pool of the caller's size: inside it the kernels'
        // splits start on its own workers, not handed over from outside per op
        let pool = shard_pools(1, threads)?;
        pool[0].install(|| ranges.iter().enumerate().map(run).collect::<Result<_>>())?
    } else {
        // each shard on its own pool: the kernels' and gemm's splits over the
        // threads stay inside their shard instead of stealing the other's
        let pools = shard_pools(ranges.len(), threads / ranges.len())?;
        ranges
            .par_iter()
            .enumerate()
            .map(|(i, r)| pools[i].install(|| run((i, r))))
            .collect::<Result<_>>()?
    };
    let mut parts = parts.into_iter();
    let (mut grads, per0, mut token) = parts
        .next()
        .ok_or_else(|| PolicyError::bad_input("batch", "no sample"))?;
    let mut pers = vec![per0];
    for (g, per, tok) in parts {
        // shard order: ((g0 + g1) + g2) + …, the same on any thread count
        grads.extend(g)?;
        pers.push(per);
        token = match (token, tok) {
            (Some(a), Some(b)) => Some((a + b)?),
            (a, b) => a.or(b),
        };
    }
    let per = if pers.len() == 1 {
        pers.remove(0)
    } else {
        Tensor::cat(&pers, 0)?
    };
    Ok(StepGradients { grads, per, token })
}

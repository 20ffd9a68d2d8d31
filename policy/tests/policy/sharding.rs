//! The training step's data parallelism over the batch (`train/shard.rs`): the
//! sharded gradients are the whole batch's, and the bits do not depend on the
//! number of threads.

use std::collections::BTreeMap;

use candle_core::{Device, Tensor};
use haptic_policy::distill::with_tactile_token;
use haptic_policy::*;

use crate::common::{on_threads, random_batch, tiny_cfg};

/// Moves every parameter by `scale × N(0, 1)` (drawn from `seed`), so that no
/// zero-initialised map (the output layer, the adaLN modulations and gates) stops
/// the gradients of the layers before it.
fn perturb(params: &ParamStore, seed: u64, scale: f64) {
    let mut rng = SeededRng::new(seed);
    for (_, v) in params.vars() {
        let n = Tensor::from_vec(rng.normal_vec(v.elem_count()), v.shape(), v.device()).unwrap();
        v.set(&(v.as_tensor() + (n * scale).unwrap()).unwrap())
            .unwrap();
    }
}

/// Every sample's step mask, some steps padded.
fn with_step_mask(mut batch: Batch, k: usize, seed: u64) -> Batch {
    let b = batch.len();
    let mut rng = SeededRng::new(seed);
    let m: Vec<f32> = (0..b * k)
        .map(|i| {
            if i % k == 0 || rng.uniform() < 0.7 {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    batch.step_mask = Some(Tensor::from_vec(m, (b, k), &Device::Cpu).unwrap());
    batch
}

fn max_abs(t: &Tensor) -> f32 {
    t.abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// Compares two gradient maps tensor by tensor: the same names, and each element
/// within `tol × max |whole|` of the whole batch's; returns the largest relative
/// difference seen.
fn compare(whole: &BTreeMap<String, Tensor>, split: &BTreeMap<String, Tensor>, what: &str) -> f32 {
    assert_eq!(
        whole.keys().collect::<Vec<_>>(),
        split.keys().collect::<Vec<_>>(),
        "{what}: the same parameters get gradients"
    );
    let mut worst = 0.0f32;
    let mut nonzero = 0;
    for (name, g) in whole {
        let size = max_abs(g);
        let diff = max_abs(&(g - &split[name]).unwrap());
        if size > 0.0 {
            nonzero += 1;
            worst = worst.max(diff / size);
        }
        assert!(
            diff <= 1e-5 * size,
            "{what}: {name}: |Δ| {diff:e} against max |g| {size:e}"
        );
    }
    assert!(
        nonzero * 10 >= whole.len() * 9,
        "{what}: only {nonzero} of {} gradients are non-zero",
        whole.len()
    );
    worst
}

/// The gradients of a step over 2, 3 and 9 shards of a 9-sample batch (shards of
/// 5 + 4, 3 + 3 + 3, one sample each) against one pass over the whole batch, for a
/// plain step with padded steps, a weighted step with an anchor (the anchor term
/// counted once, not per shard), and a student's step with a token head (its mean
/// scaled by each shard's share).
///
/// Tolerance: both compute in f32 and differ only in how a sum over the batch is
/// grouped: a weight's gradient sums B·K = 36 token rows, which the split adds as
/// partial sums (and candle's gemm blocks differently for fewer rows). Regrouping a
/// sum of n terms moves it by up to about n·ε·Σ|terms|, 36 · 6e-8 ≈ 2e-6 of the
/// terms' sizes; 1e-5 of the tensor's largest gradient leaves room for some
/// cancellation. A shard loss weighted by its own `Σ w` instead of the batch's, the
/// anchor added per shard or the token mean unscaled would be off by tens of percent.
#[test]
fn sharded_gradients_are_the_whole_batch_gradients() {
    let mut worst = 0.0f32;
    // plain flow matching, some steps padded
    let cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let (m, p) = FlowModel::init(&cfg, 3).unwrap();
    perturb(&p, 4, 0.05);
    let trainer = Trainer::new(m, p, TrainConfig::default()).unwrap();
    let batch = with_step_mask(random_batch(&cfg, 9, 5), cfg.chunk_len, 6);
    let whole = trainer.step_gradients(&batch, None, None, 1).unwrap();
    for shards in [2, 3, 9] {
        let split = trainer.step_gradients(&batch, None, None, shards).unwrap();
        worst = worst.max(compare(
            &whole,
            &split,
            &format!("baseline, {shards} shards"),
        ));
    }

    // weighted, anchored teacher (tactile encoder's convolutions included)
    let cfg = tiny_cfg(PolicyKind::Teacher, ObsMode::State);
    let (m, p) = FlowModel::init(&cfg, 7).unwrap();
    let theta0 = p.snapshot().unwrap();
    perturb(&p, 8, 0.05);
    let mut trainer = Trainer::new(m, p, TrainConfig::default()).unwrap();
    trainer.set_anchor(Some(theta0)).unwrap();
    let batch = random_batch(&cfg, 9, 9);
    let w: Vec<f32> = (0..9).map(|i| 0.2 + 0.3 * i as f32).collect();
    let whole = trainer.step_gradients(&batch, Some(&w), None, 1).unwrap();
    for shards in [2, 3, 9] {
        let split = trainer
            .step_gradients(&batch, Some(&w), None, shards)
            .unwrap();
        worst = worst.max(compare(
            &whole,
            &split,
            &format!("teacher, {shards} shards"),
        ));
    }

    // a student with a tactile-token head fitted to given tokens
    let cfg = tiny_cfg(PolicyKind::Student, ObsMode::State);
    let (m, p) = FlowModel::init(&cfg, 10).unwrap();
    let (m, p) = with_tactile_token(&m, &p, 11).unwrap();
    perturb(&p, 12, 0.05);
    let trainer = Trainer::new(m, p, TrainConfig::default()).unwrap();
    let cfg = trainer.model().config().clone();
    let batch = random_batch(&cfg, 9, 13);
    let tokens = Tensor::from_vec(
        SeededRng::new(14).normal_vec(9 * cfg.proj_dim),
        (9, cfg.proj_dim),
        &Device::Cpu,
    )
    .unwrap();
    let whole = trainer
        .step_gradients(&batch, None, Some(&tokens), 1)
        .unwrap();
    for shards in [2, 3, 9] {
        let split = trainer
            .step_gradients(&batch, None, Some(&tokens), shards)
            .unwrap();
        worst = worst.max(compare(
            &whole,
            &split,
            &format!("student, {shards} shards"),
        ));
    }
    eprintln!("largest difference: {worst:e} of a tensor's largest gradient");
}

/// Bits of every parameter, by name.
fn bits(params: &ParamStore) -> Vec<(String, Vec<u32>)> {
    params
        .vars()
        .into_iter()
        .map(|(n, v)| {
            let vals = v
                .as_tensor()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap();
            (n, vals.iter().map(|x| x.to_bits()).collect())
        })
        .collect()
}

/// A few steps of each kind trained in rayon pools of 1, 2 and 3 threads end in the
/// same weights, bit for bit (the batch is split the same way on any pool, and the
/// shards' gradients are added in shard order, not in the order they finish).
#[test]
fn sharded_training_gives_the_same_bits_on_any_number_of_threads() {
    let run = || -> Vec<(String, Vec<u32>)> {
        let mut out = Vec::new();
        let cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
        let (m, p) = FlowModel::init(&cfg, 20).unwrap();
        let mut t = Trainer::new(m, p, TrainConfig::default()).unwrap();
        for s in 0..4 {
            t.train_step(&random_batch(&cfg, 8, 21 + s), None).unwrap();
        }
        out.extend(bits(t.params()));

        let cfg = tiny_cfg(PolicyKind::Teacher, ObsMode::State);
        let (m, p) = FlowModel::init(&cfg, 30).unwrap();
        let theta0 = p.snapshot().unwrap();
        let mut t = Trainer::new(m, p, TrainConfig::default()).unwrap();
        t.set_anchor(Some(theta0)).unwrap();
        let w: Vec<f32> = (0..7).map(|i| 0.5 + 0.25 * i as f32).collect();
        for s in 0..4 {
            t.train_step(&random_batch(&cfg, 7, 31 + s), Some(&w))
                .unwrap();
        }
        out.extend(bits(t.params()));
        out
    };
    let on = |threads: usize| on_threads(threads, run);
    let one = on(1);
    for threads in [2, 3] {
        let many = on(threads);
        for ((name, a), (_, b)) in one.iter().zip(&many) {
            assert!(a == b, "{name}: 1 and {threads} threads differ");
        }
    }
}

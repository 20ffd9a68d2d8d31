//! Optimizer steps per second of the default state models at batch 64 (synthetic
//! observations and chunks: the cost does not depend on the values): `Trainer`'s
//! plain flow-matching step (loss, backward and AdamW), as `train` runs it, the batch
//! split into its shards (data parallelism over the batch, `train/shard.rs`).
//!
//! `cargo run --release -p haptic-policy --example bench_train [-- STEPS [BATCH]]`
//!
//! Like the `haptic-twin` binary it sets `CANDLE_NUM_THREADS=1` unless set
//! ([`haptic_policy::prefer_unpooled_elementwise`]).
//!
//! `BENCH_SHARDS=1` times the step unsplit (the step before the sharding), any other
//! count that many shards; unset, the trainer's default (2).
//!
//! Runs on mimalloc, as the `haptic-twin` binary does: candle allocates a buffer for
//! every tensor op, and glibc's malloc handed the large ones back to the kernel and
//! page-faulted them in again each step (0.55 against 0.21 s a step at batch 64).

use std::time::Instant;

use candle_core::Device;
use haptic_policy::bench::synthetic_observation;
use haptic_policy::{
    Batch, FlowModel, ModelConfig, ObsMode, ParamStore, PolicyKind, Result, Sample, TrainConfig,
    Trainer,
};

#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> Result<()> {
    // SAFETY: the first statement of `main`: no other thread exists yet.
    unsafe { haptic_policy::prefer_unpooled_elementwise() };
    let arg = |i: usize, default: usize| {
        std::env::args()
            .nth(i)
            .and_then(|s| s.parse().ok())
            .unwrap_or(default)
    };
    let (steps, b) = (arg(1, 20), arg(2, 64));
    let shards: Option<usize> = std::env::var("BENCH_SHARDS")
        .ok()
        .and_then(|s| s.parse().ok());
    // the student has the baseline's architecture: its step (Stage 3) costs the same
    for kind in [
        PolicyKind::Baseline,
        PolicyKind::Teacher,
        PolicyKind::Student,
    ] {
        let cfg = ModelConfig::so101(kind, ObsMode::State);
        let (model, params) = FlowModel::init(&cfg, 0)?;
        let obs = synthetic_observation(&cfg);
        let samples: Vec<Sample> = (0..b)
            .map(|_| Sample {
                obs: obs.clone(),
                actions: vec![10.0; cfg.chunk_values()],
                step_valid: None,
                dof_mask: None,
            })
            .collect();
        let batch = Batch::from_samples(&samples, &cfg, &Device::Cpu)?;
        let n_params = params.num_params();
        let mut trainer = Trainer::new(model, params, TrainConfig::default())?;
        if let Some(s) = shards {
            trainer.set_batch_shards(s);
        }
        let mut total = 0.0;
        for i in 0..steps + 2 {
            let t0 = Instant::now();
            trainer.train_step(&batch, None)?;
            if i >= 2 {
                total += t0.elapsed().as_secs_f64();
            }
        }
        let step = total / steps as f64;
        let split = shards.map_or("default".into(), |s| s.to_string());
        println!(
            "{kind:?}/State, batch {b}: {n_params} parameters, {:.1} steps/s ({:.1} ms a step: loss, backward and AdamW; batch shards {split}; {} kernel; weights {:016x})",
            1.0 / step,
            1e3 * step,
            haptic_policy::matmul_kernel(),
            digest(trainer.params())?,
        );
    }
    Ok(())
}

/// FNV-1a over every weight's bits, by name: the same digest on any thread count
/// means the same training.
fn digest(params: &ParamStore) -> Result<u64> {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for (name, var) in params.vars() {
        let bytes = name.bytes().map(u64::from);
        let bits = var.as_tensor().flatten_all()?.to_vec1::<f32>()?;
        for x in bytes.chain(bits.iter().map(|x| u64::from(x.to_bits()))) {
            h = (h ^ x).wrapping_mul(0x0100_0000_01b3);
        }
    }
    Ok(h)
}

//! Optimizer steps per second of the default state models at batch 64 (synthetic
//! observations and chunks: the cost does not depend on the values), with the time of
//! one step split into forward (loss), backward and the AdamW update.
//!
//! `cargo run --release -p haptic-policy --example bench_train [-- STEPS [BATCH]]`
//!
//! Runs on mimalloc, as the `haptic-twin` binary does: candle allocates a buffer for
//! every tensor op, and glibc's malloc handed the large ones back to the kernel and
//! page-faulted them in again each step (0.55 against 0.21 s a step at batch 64).

use std::time::Instant;

use candle_core::Device;
use haptic_policy::bench::synthetic_observation;
use haptic_policy::flow_matching::{TimeSampling, draw_flow, masked_per_sample_loss};
use haptic_policy::{
    AdamW, AdamWConfig, Batch, FlowModel, ModelConfig, ObsMode, PolicyKind, Result, Sample,
    SeededRng,
};

#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> Result<()> {
    let arg = |i: usize, default: usize| {
        std::env::args()
            .nth(i)
            .and_then(|s| s.parse().ok())
            .unwrap_or(default)
    };
    let (steps, b) = (arg(1, 20), arg(2, 64));
    // the student has the baseline's architecture: its step (Stage 3) costs the same
    for kind in [
        PolicyKind::Baseline,
        PolicyKind::Teacher,
        PolicyKind::Student,
    ] {
        let cfg = ModelConfig::so101(kind, ObsMode::State);
        let (model, params) = FlowModel::init(&cfg, 0)?;
        let mut opt = AdamW::new(&params, AdamWConfig::default())?;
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
        let mut rng = SeededRng::new(0);
        let (mut fwd, mut bwd, mut upd) = (0.0, 0.0, 0.0);
        for i in 0..steps + 2 {
            let t0 = Instant::now();
            let d = draw_flow(
                &mut rng,
                b,
                cfg.chunk_values(),
                TimeSampling::default(),
                &Device::Cpu,
            )?;
            let ell = model.fm_loss_elements(&batch, &d.noise, &d.t)?;
            let loss = masked_per_sample_loss(&ell, &batch.dof_mask, None, 1e-8)?.mean_all()?;
            let t1 = Instant::now();
            let grads = loss.backward()?;
            let t2 = Instant::now();
            opt.step(&grads)?;
            let t3 = Instant::now();
            if i >= 2 {
                fwd += (t1 - t0).as_secs_f64();
                bwd += (t2 - t1).as_secs_f64();
                upd += (t3 - t2).as_secs_f64();
            }
        }
        let n = steps as f64;
        let step = (fwd + bwd + upd) / n;
        println!(
            "{kind:?}/State, batch {b}: {} parameters, {:.1} steps/s ({:.1} ms a step: forward {:.1}, backward {:.1}, AdamW {:.1})",
            params.num_params(),
            1.0 / step,
            1e3 * step,
            1e3 * fwd / n,
            1e3 * bwd / n,
            1e3 * upd / n
        );
    }
    Ok(())
}

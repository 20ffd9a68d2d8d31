//! One part of a Baseline/State optimizer step at batch 64, repeated, for a sampling
//! profiler (`perf record`): `forward` builds the loss N times, `backward` runs the
//! backward pass N times over one loss's graph (candle keeps the graph, so the same
//! pass repeats), `step` does whole unsharded steps (the loss, backward and AdamW by
//! hand, as `bench_train` did before the batch was sharded). Prints the minimum
//! and median ms (the minimum is the steadier figure on a shared machine).
//!
//! `RAYON_NUM_THREADS=1 perf record -o backward.data cargo run --release -p
//! haptic-policy --example profile_step -- backward 50`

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
    // SAFETY: the first statement of `main`: no other thread exists yet.
    unsafe { haptic_policy::prefer_unpooled_elementwise() };
    let part = std::env::args().nth(1).unwrap_or_else(|| "step".into());
    let n: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(30);
    let kind = match std::env::args().nth(3).as_deref() {
        Some("teacher") => PolicyKind::Teacher,
        _ => PolicyKind::Baseline,
    };
    let b = 64;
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
    let mut loss = || -> Result<candle_core::Tensor> {
        let d = draw_flow(
            &mut rng,
            b,
            cfg.chunk_values(),
            TimeSampling::default(),
            &Device::Cpu,
        )?;
        let ell = model.fm_loss_elements(&batch, &d.noise, &d.t)?;
        Ok(masked_per_sample_loss(&ell, &batch.dof_mask, None, 1e-8)?.mean_all()?)
    };
    let fixed = loss()?;
    // warm the allocator's pages
    fixed.backward()?;
    let mut ms = Vec::with_capacity(n);
    for _ in 0..n {
        let t0 = Instant::now();
        match part.as_str() {
            "forward" => {
                loss()?;
            }
            "backward" => {
                fixed.backward()?;
            }
            _ => {
                let grads = loss()?.backward()?;
                opt.step(&grads)?;
            }
        }
        ms.push(1e3 * t0.elapsed().as_secs_f64());
    }
    ms.sort_by(f64::total_cmp);
    println!(
        "{kind:?}/State {part}: {:.1} ms min, {:.1} median ({n} times)",
        ms.first().copied().unwrap_or(0.0),
        ms.get(n / 2).copied().unwrap_or(0.0)
    );
    Ok(())
}

//! The same training with the fused kernels on and off (`kernels::set_enabled`):
//! the default Baseline/State and Teacher/State models from seed 0, the default
//! training settings, `STEPS` optimizer steps on random batches of 64 (the same
//! batches for both), the loss every `STEPS / 10` steps side by side, then how far
//! apart the two runs' weights ended and each run's time; then one-chunk inference
//! at batch 1 (10 Euler steps) with the kernels on and off, alternated five times.
//!
//! `RAYON_NUM_THREADS=1 cargo run --release -p haptic-policy --example
//! compare_kernels [-- STEPS]`

use std::time::Instant;

use candle_core::Device;
use haptic_policy::model::kernels;
use haptic_policy::{
    Batch, FlowModel, ModelConfig, ObsMode, PolicyKind, Result, Sample, SeededRng, TrainConfig,
    Trainer,
};

#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Batch `step`: random joint states, object poses, touch, tasks and chunks.
fn batch(cfg: &ModelConfig, step: usize) -> Result<Batch> {
    let mut rng = SeededRng::new(1000 + step as u64);
    let mut obs = haptic_policy::bench::synthetic_observation(cfg);
    let samples: Vec<Sample> = (0..64)
        .map(|_| {
            obs.joint_state = rng
                .normal_vec(cfg.state_dim())
                .iter()
                .map(|x| x * 30.0)
                .collect();
            obs.object_pose = Some(rng.normal_vec(cfg.object_dim));
            obs.task_index = (rng.next_u64() % cfg.tasks.len() as u64) as usize;
            if let Some(t) = obs.tactile.as_mut() {
                for v in t.iter_mut().flatten().flatten() {
                    *v = (rng.uniform() * 9.0) as f32;
                }
            }
            let actions = rng
                .normal_vec(cfg.chunk_values())
                .iter()
                .map(|x| x * 20.0)
                .collect();
            Sample {
                obs: obs.clone(),
                actions,
                step_valid: None,
                dof_mask: None,
            }
        })
        .collect();
    Batch::from_samples(&samples, cfg, &Device::Cpu)
}

/// The loss after each step, the final weights (flattened, by name) and seconds.
fn train(cfg: &ModelConfig, steps: usize, fused: bool) -> Result<(Vec<f32>, Vec<Vec<f32>>, f64)> {
    kernels::set_enabled(fused);
    let (model, params) = FlowModel::init(cfg, 0)?;
    let mut trainer = Trainer::new(model, params, TrainConfig::default())?;
    let batches = (0..steps)
        .map(|s| batch(cfg, s))
        .collect::<Result<Vec<_>>>()?;
    let t0 = Instant::now();
    let losses = batches
        .iter()
        .map(|b| Ok(trainer.train_step(b, None)?.loss_total))
        .collect::<Result<Vec<_>>>()?;
    let secs = t0.elapsed().as_secs_f64();
    let weights = trainer
        .model_weights()?
        .values()
        .map(|t| Ok(t.flatten_all()?.to_vec1::<f32>()?))
        .collect::<Result<Vec<_>>>()?;
    Ok((losses, weights, secs))
}

fn main() -> Result<()> {
    let steps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(300);
    for kind in [PolicyKind::Baseline, PolicyKind::Teacher] {
        let cfg = ModelConfig::so101(kind, ObsMode::State);
        let (lf, wf, tf) = train(&cfg, steps, true)?;
        let (lc, wc, tc) = train(&cfg, steps, false)?;
        println!("{kind:?}/State, {steps} steps at batch 64: loss fused / composed");
        for s in (0..steps).step_by((steps / 10).max(1)).chain([steps - 1]) {
            println!(
                "  step {:>5}: {:.6} / {:.6} ({:+.2e} relative)",
                s + 1,
                lf[s],
                lc[s],
                (lf[s] - lc[s]) / lc[s]
            );
        }
        // per tensor: max |fused − composed| over max |composed|; the worst tensor
        let worst = wf
            .iter()
            .zip(&wc)
            .map(|(a, b)| {
                let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-30);
                let diff = a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs()));
                diff / scale
            })
            .fold(0f32, f32::max);
        let bits = wf
            .iter()
            .zip(&wc)
            .all(|(a, b)| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()));
        println!(
            "  final weights: worst tensor differs by {worst:.2e} of its largest value (identical bits: {bits})"
        );
        println!(
            "  time: fused {:.1} ms a step, composed {:.1} ms a step ({:.2}x)",
            1e3 * tf / steps as f64,
            1e3 * tc / steps as f64,
            tc / tf
        );
    }
    for kind in [
        PolicyKind::Baseline,
        PolicyKind::Teacher,
        PolicyKind::Student,
    ] {
        let cfg = ModelConfig::so101(kind, ObsMode::State);
        let (mut on, mut off) = (vec![], vec![]);
        for _ in 0..5 {
            kernels::set_enabled(true);
            on.push(haptic_policy::bench::inference_ms(&cfg, 40)?);
            kernels::set_enabled(false);
            off.push(haptic_policy::bench::inference_ms(&cfg, 40)?);
        }
        on.sort_by(f64::total_cmp);
        off.sort_by(f64::total_cmp);
        println!(
            "{kind:?}/State one chunk at batch 1: fused {:.2} ms, composed {:.2} ms (medians of 5 medians)",
            on[2], off[2]
        );
    }
    kernels::set_enabled(true);
    Ok(())
}

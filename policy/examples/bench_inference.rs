//! One-chunk inference time (10 Euler steps, batch 1) of the default models.
//!
//! `RAYON_NUM_THREADS=1 cargo run --release -p haptic-policy --example bench_inference`
//! gives the one-core figure.

use haptic_policy::bench::{synthetic_observation, time_policy};
use haptic_policy::{FlowModel, FlowPolicy, ModelConfig, ObsMode, PolicyKind, Result};

fn main() -> Result<()> {
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into());
    println!("threads: {threads}");
    for kind in [
        PolicyKind::Baseline,
        PolicyKind::Teacher,
        PolicyKind::Student,
    ] {
        for mode in [ObsMode::State, ObsMode::Images] {
            let cfg = ModelConfig::so101(kind, mode);
            let (model, params) = FlowModel::init(&cfg, 0)?;
            let n = params.num_params();
            let mut policy = FlowPolicy::new(model, params, 0);
            let t = time_policy(&mut policy, &synthetic_observation(&cfg), 100)?;
            println!(
                "{kind:?}/{mode:?}: {n} parameters, {:.2} ms median ({:.2} min, {:.2} mean) per chunk",
                t.median_ms, t.min_ms, t.mean_ms
            );
        }
    }
    Ok(())
}

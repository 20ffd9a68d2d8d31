//! One-chunk inference time (10 Euler steps, batch 1) of the default models.
//!
//! `RAYON_NUM_THREADS=1 cargo run --release -p haptic-policy --example bench_inference`
//! gives the one-core figure; `BENCH_MODES=state` (or `images`) times one observation
//! mode alone (for a profiler).
//!
//! Like the `haptic-twin` binary (whose `eval` runs these chunks) it runs on mimalloc
//! and sets `CANDLE_NUM_THREADS=1` unless set
//! ([`haptic_policy::prefer_unpooled_elementwise`]).

use haptic_policy::bench::{synthetic_observation, time_policy};
use haptic_policy::{FlowModel, FlowPolicy, ModelConfig, ObsMode, PolicyKind, Result};

#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> Result<()> {
    // SAFETY: the first statement of `main`: no other thread exists yet.
    unsafe { haptic_policy::prefer_unpooled_elementwise() };
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into());
    println!(
        "threads: {threads}; matrix kernel: {}",
        haptic_policy::matmul_kernel()
    );
    let modes = std::env::var("BENCH_MODES")
        .unwrap_or_default()
        .to_lowercase();
    let wanted =
        |mode: ObsMode| modes.is_empty() || modes.contains(&format!("{mode:?}").to_lowercase());
    for kind in [
        PolicyKind::Baseline,
        PolicyKind::Teacher,
        PolicyKind::Student,
    ] {
        for mode in [ObsMode::State, ObsMode::Images]
            .into_iter()
            .filter(|&m| wanted(m))
        {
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

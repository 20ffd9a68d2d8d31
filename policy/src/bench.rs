//! Inference timing for the CLI's `bench`: one chunk (default 10 Euler steps,
//! batch 1), observation encoding included. A measurement, never an assertion.

use std::time::Instant;

use crate::config::{ModelConfig, ObsMode};
use crate::error::{PolicyError, Result};
use crate::flow_policy::FlowPolicy;
use crate::model::FlowModel;
use crate::observation::{CameraFrame, Observation, TACTILE_PADS, TAXEL_COLS, TAXEL_ROWS};
use crate::policy::Policy;

/// The micro-kernel candle's matrix products run on in this build on this CPU:
/// `"AVX-512"` (feature `avx512` and a CPU with AVX-512F), `"AVX2/FMA"`, `"NEON"` or
/// `"scalar"` (gemm's own choice, made the same way). Trained weights differ in their
/// last bits between kernels (docs/decisions.md#d55), so reports name it.
pub fn matmul_kernel() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if cfg!(feature = "avx512") && std::arch::is_x86_feature_detected!("avx512f") {
            return "AVX-512";
        }
        if std::arch::is_x86_feature_detected!("fma") {
            return "AVX2/FMA";
        }
    }
    #[cfg(target_arch = "aarch64")]
    {
        if std::arch::is_aarch64_feature_detected!("neon") {
            return "NEON";
        }
    }
    "scalar"
}

/// Milliseconds per chunk over the timed calls.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InferenceTiming {
    /// Median (ms).
    pub median_ms: f64,
    /// Fastest call (ms).
    pub min_ms: f64,
    /// Mean (ms).
    pub mean_ms: f64,
    /// Timed calls (after `iters` warm-up calls, clamped to 3..=20).
    pub iters: usize,
}

/// A plausible observation for `cfg`: arms at zero, grippers half open, an object
/// pose, mid-grey camera frames at the model's resolution and a light touch.
pub fn synthetic_observation(cfg: &ModelConfig) -> Observation {
    let mut joint_state = vec![0.0; cfg.state_dim()];
    for (j, q) in joint_state.iter_mut().enumerate() {
        if j % cfg.arm_dof == cfg.arm_dof - 1 {
            *q = 50.0;
        }
    }
    let mut pose = vec![0.0; cfg.object_dim];
    if let Some(w) = pose.get_mut(3) {
        *w = 1.0;
    }
    let images = (cfg.obs_mode == ObsMode::Images).then(|| {
        cfg.cameras
            .iter()
            .map(|c| CameraFrame {
                camera: c.clone(),
                width: cfg.image_width,
                height: cfg.image_height,
                rgb: vec![128; cfg.image_width * cfg.image_height * 3],
            })
            .collect()
    });
    Observation {
        joint_state,
        object_pose: Some(pose),
        images,
        tactile: Some([[[1.5; TAXEL_COLS]; TAXEL_ROWS]; TACTILE_PADS]),
        task_index: 0,
        instruction: String::new(),
    }
}

/// Times `iters` calls of `policy.act(obs)` after `iters` (3..=20) warm-up calls.
pub fn time_policy(
    policy: &mut dyn Policy,
    obs: &Observation,
    iters: usize,
) -> Result<InferenceTiming> {
    if iters == 0 {
        return Err(PolicyError::bad_input("iters", "at least one timed call"));
    }
    for _ in 0..iters.clamp(3, 20) {
        policy.act(obs)?;
    }
    let mut ms = Vec::with_capacity(iters);
    for _ in 0..iters {
        let t0 = Instant::now();
        policy.act(obs)?;
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    ms.sort_by(f64::total_cmp);
    let n = ms.len();
    let median_ms = if n % 2 == 1 {
        ms[n / 2]
    } else {
        0.5 * (ms[n / 2 - 1] + ms[n / 2])
    };
    Ok(InferenceTiming {
        median_ms,
        min_ms: ms[0],
        mean_ms: ms.iter().sum::<f64>() / n as f64,
        iters: n,
    })
}

/// Median milliseconds for one chunk of a freshly initialised model of `cfg`
/// (weights do not change the cost) on a [`synthetic_observation`]. For a
/// one-core figure run under `RAYON_NUM_THREADS=1`.
pub fn inference_ms(cfg: &ModelConfig, iters: usize) -> Result<f64> {
    let (model, params) = FlowModel::init(cfg, 0)?;
    let mut policy = FlowPolicy::new(model, params, 0);
    let obs = synthetic_observation(cfg);
    Ok(time_policy(&mut policy, &obs, iters)?.median_ms)
}

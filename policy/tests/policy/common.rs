//! Small models and synthetic batches shared by the tests.

use candle_core::Device;
use haptic_policy::*;

/// The default SO-101 layout (12-D, 3 tasks, `W_T` 32 × 134) with small widths and
/// K = 4, so a training step takes milliseconds.
pub fn tiny_cfg(kind: PolicyKind, mode: ObsMode) -> ModelConfig {
    let mut c = ModelConfig::so101(kind, mode);
    c.chunk_len = 4;
    c.hidden_dim = 32;
    c.blocks = 2;
    c.ctx_dim = 32;
    c.obs_dim = 16;
    c.task_dim = 8;
    c.time_dim = 16;
    c.image_height = 16;
    c.image_width = 24;
    c
}

/// A random observation for `cfg` (every optional input filled).
pub fn random_obs(cfg: &ModelConfig, rng: &mut SeededRng, task: usize) -> Observation {
    let state: Vec<f32> = rng
        .normal_vec(cfg.state_dim())
        .iter()
        .map(|x| x * 30.0)
        .collect();
    let pose = rng.normal_vec(cfg.object_dim);
    let mut taxels = [[[0.0f32; TAXEL_COLS]; TAXEL_ROWS]; TACTILE_PADS];
    for pad in taxels.iter_mut() {
        for row in pad.iter_mut() {
            for v in row.iter_mut() {
                *v = (rng.uniform() * 9.0) as f32;
            }
        }
    }
    let images = cfg
        .cameras
        .iter()
        .map(|c| CameraFrame {
            camera: c.clone(),
            width: 2 * cfg.image_width,
            height: 2 * cfg.image_height,
            rgb: (0..4 * cfg.image_width * cfg.image_height * 3)
                .map(|_| (rng.next_u64() % 256) as u8)
                .collect(),
        })
        .collect();
    Observation {
        joint_state: state,
        object_pose: Some(pose),
        images: Some(images),
        tactile: Some(taxels),
        task_index: task,
        instruction: cfg.tasks[task].name.clone(),
    }
}

/// A random training batch of `b` samples for `cfg`.
pub fn random_batch(cfg: &ModelConfig, b: usize, seed: u64) -> Batch {
    let mut rng = SeededRng::new(seed);
    let samples: Vec<Sample> = (0..b)
        .map(|i| {
            let obs = random_obs(cfg, &mut rng, i % cfg.tasks.len());
            let actions = rng
                .normal_vec(cfg.chunk_values())
                .iter()
                .map(|x| x * 20.0)
                .collect();
            Sample {
                obs,
                actions,
                step_valid: None,
                dof_mask: None,
            }
        })
        .collect();
    Batch::from_samples(&samples, cfg, &Device::Cpu).expect("batch")
}

/// Starting noise `[b, values]`, `N(0, 1)` drawn from `seed`.
pub fn unit_noise(seed: u64, b: usize, values: usize) -> candle_core::Tensor {
    candle_core::Tensor::from_vec(
        SeededRng::new(seed).normal_vec(b * values),
        (b, values),
        &Device::Cpu,
    )
    .expect("noise")
}

/// Every tensor of a store as flat `f32`s, sorted by name.
pub fn flat(params: &ParamStore) -> Vec<(String, Vec<f32>)> {
    params
        .vars()
        .into_iter()
        .map(|(n, v)| {
            (
                n,
                v.as_tensor()
                    .flatten_all()
                    .and_then(|t| t.to_vec1::<f32>())
                    .expect("flat"),
            )
        })
        .collect()
}

/// `max |a − b|` over every element (the tensors' shapes must match).
pub fn max_abs_diff(a: &candle_core::Tensor, b: &candle_core::Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// Sets the velocity network's output layer, which starts at zero, to `scale ×
/// N(0, 1)` values drawn from `seed`, so that sampled actions depend on the weights.
pub fn randomize_output_layer(params: &ParamStore, seed: u64, scale: f64) {
    let v = params.var("velocity.output.weight").unwrap();
    let t = candle_core::Tensor::from_vec(
        SeededRng::new(seed).normal_vec(v.elem_count()),
        v.shape(),
        v.device(),
    )
    .unwrap();
    v.set(&(t * scale).unwrap()).unwrap();
}

/// The bits of parameter `name`'s values, flattened (for bit-for-bit comparisons).
pub fn param_bits(params: &ParamStore, name: &str) -> Vec<u32> {
    params
        .var(name)
        .unwrap()
        .as_tensor()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap()
        .iter()
        .map(|x| x.to_bits())
        .collect()
}

/// `f`'s result on a rayon pool of `threads` threads of its own (how the tests show
/// that a value does not depend on the thread count).
pub fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

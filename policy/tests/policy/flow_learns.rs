//! Flow matching learns a two-mode action distribution.

use candle_core::{Device, Tensor};
use haptic_policy::*;

/// A 1-joint, 1-arm model whose 2-step chunks are `[m, m] + noise`, `m = −1` with
/// probability 0.3 and `+1` with probability 0.7 (identity normalisation).
fn two_mode_cfg() -> ModelConfig {
    let mut c = ModelConfig::so101(PolicyKind::Baseline, ObsMode::State);
    c.arms = 1;
    c.arm_dof = 1;
    c.tactile_arm = 0;
    c.action_dim = 1;
    c.chunk_len = 2;
    c.object_dim = 1;
    c.tasks = vec![TaskConfig {
        name: "modes".into(),
        dof_mask: vec![1.0],
    }];
    c.hidden_dim = 32;
    c.blocks = 2;
    c.ctx_dim = 16;
    c.obs_dim = 16;
    c.task_dim = 4;
    c.proj_dim = 4;
    c.time_dim = 16;
    c.norm = Normalization::identity(1, 1, 1);
    c
}

fn batch(cfg: &ModelConfig, rng: &mut SeededRng, b: usize) -> Batch {
    batch_and_modes(cfg, rng, b).0
}

/// A batch and each sample's mode (−1 or +1).
fn batch_and_modes(cfg: &ModelConfig, rng: &mut SeededRng, b: usize) -> (Batch, Vec<f32>) {
    let mut actions = Vec::with_capacity(b * 2);
    let mut modes = Vec::with_capacity(b);
    for _ in 0..b {
        let m = if rng.uniform() < 0.3 { -1.0 } else { 1.0 };
        modes.push(m);
        let n = rng.normal_vec(2);
        actions.extend([m + 0.05 * n[0], m + 0.05 * n[1]]);
    }
    let dev = Device::Cpu;
    let batch = Batch {
        obs: ObsTensors {
            state: Tensor::zeros((b, 1), candle_core::DType::F32, &dev).unwrap(),
            object_pose: Some(Tensor::zeros((b, 1), candle_core::DType::F32, &dev).unwrap()),
            images: None,
            tactile: None,
            task: Tensor::zeros(b, candle_core::DType::U32, &dev).unwrap(),
            reward_score: None,
        },
        actions: Tensor::from_vec(actions, (b, cfg.chunk_len, 1), &dev).unwrap(),
        dof_mask: Tensor::ones((b, 1), candle_core::DType::F32, &dev).unwrap(),
        step_mask: None,
    };
    (batch, modes)
}

fn train_config() -> TrainConfig {
    TrainConfig {
        optimizer: AdamWConfig {
            lr: 3e-3,
            decay_steps: 1000,
            min_lr: 1e-4,
            ..AdamWConfig::default()
        },
        ..TrainConfig::default()
    }
}

/// Share of sampled chunks (8000) whose mean is above 0, for the batch's
/// observations (its advantages, if any, condition the model).
fn upper_share(model: &FlowModel, probe: &Batch) -> f64 {
    let n = probe.len();
    let mut rng = SeededRng::new(7);
    let noise = Tensor::from_vec(rng.normal_vec(n * 2), (n, 2), &Device::Cpu).unwrap();
    let a = model.sample(&probe.obs, &noise, 10).unwrap();
    let a = a.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    a.chunks(2).filter(|c| c[0] + c[1] > 0.0).count() as f64 / n as f64
}

/// The reward as a condition (the paper's Fig. 1): the −1 mode plays the faulty
/// demonstrations (advantage −6, the clip), the +1 mode the clean ones (advantages
/// spread over [0, 1]). Asked for the target 0.7, the model keeps to the clean
/// mode, where plain flow matching draws the faulty one 30% of the time; given
/// −6 it draws the faulty one: the condition, not the weights, separates them.
#[test]
fn the_reward_condition_selects_the_clean_mode() {
    let mut cfg = two_mode_cfg();
    cfg.reward_condition = Some(RewardCondition {
        c_a: 6.0,
        target: vec![0.7],
    });
    let (model, params) = FlowModel::init(&cfg, 0).unwrap();
    let mut trainer = Trainer::new(model, params, train_config()).unwrap();
    let mut data_rng = SeededRng::new(42);
    let advantages = |modes: &[f32], rng: &mut SeededRng| -> Vec<f32> {
        modes
            .iter()
            .map(|&m| if m < 0.0 { -6.0 } else { rng.uniform() as f32 })
            .collect()
    };
    for _ in 0..1000 {
        let (b, modes) = batch_and_modes(&cfg, &mut data_rng, 128);
        let a = advantages(&modes, &mut data_rng);
        trainer
            .train_step(&b.with_reward_scores(&a).unwrap(), None)
            .unwrap();
    }
    let n = 8000;
    let probe = batch(&cfg, &mut data_rng, n);
    let asked = upper_share(trainer.model(), &probe);
    let faulty = upper_share(
        trainer.model(),
        &probe.clone().with_reward_scores(&vec![-6.0; n]).unwrap(),
    );
    eprintln!("clean mode: {asked:.4} at the target, {faulty:.4} given A = -6");
    assert!(
        asked > 0.95,
        "at the target only {asked:.3} of the chunks are in the clean mode (0.7 unconditioned)"
    );
    assert!(
        faulty < 0.2,
        "given A = -6, {faulty:.3} of the chunks are in the clean mode"
    );
    // a NaN advantage is refused by name
    let err = probe.with_reward_scores(&vec![f32::NAN; n]).unwrap_err();
    assert!(err.to_string().contains("reward_scores[0]"), "{err}");
}

#[test]
fn two_modes_with_weights_0_3_and_0_7_are_reproduced() {
    let cfg = two_mode_cfg();
    let (model, params) = FlowModel::init(&cfg, 0).unwrap();
    let mut trainer = Trainer::new(model, params, train_config()).unwrap();
    let mut data_rng = SeededRng::new(42);
    let mut losses = Vec::new();
    for _ in 0..1000 {
        let b = batch(&cfg, &mut data_rng, 128);
        losses.push(trainer.train_step(&b, None).unwrap().loss_fm);
    }
    let first: f32 = losses[..20].iter().sum::<f32>() / 20.0;
    let last: f32 = losses[losses.len() - 50..].iter().sum::<f32>() / 50.0;
    assert!(last < 0.6 * first, "loss fell from {first} to only {last}");

    // sample 8000 chunks (the sampling error of a proportion is then 0.005)
    let n = 8000;
    let probe = batch(&cfg, &mut data_rng, n);
    let mut rng = SeededRng::new(7);
    let noise = Tensor::from_vec(rng.normal_vec(n * 2), (n, 2), &Device::Cpu).unwrap();
    let a = trainer.model().sample(&probe.obs, &noise, 10).unwrap();
    let a = a.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let means: Vec<f32> = a.chunks(2).map(|c| 0.5 * (c[0] + c[1])).collect();
    let upper = means.iter().filter(|&&m| m > 0.0).count() as f64 / n as f64;
    let near = means
        .iter()
        .filter(|&&m| (m.abs() - 1.0).abs() < 0.3)
        .count() as f64
        / n as f64;
    eprintln!(
        "loss {first:.3} → {last:.3}; mode +1 holds {upper:.4}, {near:.4} lie within 0.3 of a mode"
    );
    assert!(
        (upper - 0.7).abs() < 0.05,
        "mode +1 holds {upper:.3} of the samples, want 0.7 ± 0.05"
    );
    assert!(
        near > 0.9,
        "only {near:.3} of the samples lie within 0.3 of a mode"
    );
}

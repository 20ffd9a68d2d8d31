//! The action expert can memorise one episode: trained on one smooth 12-joint
//! trajectory, its chunks, sampled open loop from that episode's own frames, match the
//! demonstration's to under 2° (grippers under 2 units) RMS. The flattened-chunk MLP
//! this replaced (`K · A` values through a narrower hidden layer) kept part of its
//! sampling noise and failed this on real episodes (issue #13).

use candle_core::Device;
use haptic_policy::config::{fit_mean_std, fit_min_max};
use haptic_policy::*;

const T: usize = 60;
const K: usize = 8;

/// The demonstration: joint `j` follows `30° · sin(2π f_j s + φ_j)` (grippers
/// `50 + 40 sin(…)`), and the state lags the command by one frame, like a servo.
fn episode() -> (Vec<[f32; 12]>, Vec<[f32; 12]>) {
    let cmd = |t: f64| -> [f32; 12] {
        std::array::from_fn(|j| {
            let s = t / T as f64;
            let x = (std::f64::consts::TAU * (0.5 + 0.15 * j as f64) * s + 0.7 * j as f64).sin();
            if j % 6 == 5 {
                (50.0 + 40.0 * x) as f32
            } else {
                (30.0 * x) as f32
            }
        })
    };
    let action: Vec<[f32; 12]> = (0..T).map(|t| cmd(t as f64)).collect();
    let state = (0..T).map(|t| cmd(t as f64 - 1.0)).collect();
    (state, action)
}

fn refs(v: &[Vec<f32>]) -> Vec<&[f32]> {
    v.iter().map(|r| r.as_slice()).collect()
}

fn sample(state: &[[f32; 12]], action: &[[f32; 12]], t: usize) -> Sample {
    let mut actions = Vec::with_capacity(K * 12);
    let mut valid = Vec::with_capacity(K);
    for h in 0..K {
        actions.extend_from_slice(&action[(t + h).min(T - 1)]);
        valid.push(t + h < T);
    }
    Sample {
        obs: Observation {
            joint_state: state[t].to_vec(),
            object_pose: Some(vec![0.0; ENV_STATE_DIM]),
            images: None,
            tactile: None,
            task_index: 0,
            instruction: "egg".into(),
        },
        actions,
        step_valid: valid.iter().any(|v| !v).then_some(valid),
        dof_mask: None,
    }
}

#[test]
fn one_episode_is_reproduced_open_loop_within_2_degrees() {
    let (state, action) = episode();
    let mut cfg = ModelConfig::so101(PolicyKind::Baseline, ObsMode::State);
    cfg.chunk_len = K;
    cfg.hidden_dim = 32;
    cfg.blocks = 2;
    cfg.ctx_dim = 64;
    cfg.obs_dim = 32;
    cfg.task_dim = 8;
    cfg.time_dim = 16;
    let rows = |v: &[[f32; 12]]| -> Vec<Vec<f32>> { v.iter().map(|r| r.to_vec()).collect() };
    let (sr, ar) = (rows(&state), rows(&action));
    (cfg.norm.state_mean, cfg.norm.state_std) = fit_mean_std(&refs(&sr), 12, 1.0).unwrap();
    (cfg.norm.action_min, cfg.norm.action_max) = fit_min_max(&refs(&ar), 12, 2.0).unwrap();

    let samples: Vec<Sample> = (0..T).map(|t| sample(&state, &action, t)).collect();
    let batch = Batch::from_samples(&samples, &cfg, &Device::Cpu).unwrap();
    let (model, params) = FlowModel::init(&cfg, 1).unwrap();
    let steps = 700;
    let tc = TrainConfig {
        optimizer: AdamWConfig {
            lr: 3e-3,
            lr_warmup_steps: 20,
            decay_steps: steps - 20,
            min_lr: 3e-4,
            ..AdamWConfig::default()
        },
        ..TrainConfig::default()
    };
    let mut trainer = Trainer::new(model, params, tc).unwrap();
    for _ in 0..steps {
        trainer.train_step(&batch, None).unwrap();
    }

    let mut policy = FlowPolicy::new(trainer.model().clone(), trainer.params().clone(), 5);
    let mut sq = [0.0f64; 12];
    let mut n = 0usize;
    for t in (0..T - K).step_by(3) {
        let s = &samples[t];
        let chunk = policy.act(&s.obs).unwrap();
        for h in 0..K {
            for (j, e) in sq.iter_mut().enumerate() {
                let d = f64::from(chunk.actions[h * 12 + j] - s.actions[h * 12 + j]);
                *e += d * d;
            }
        }
        n += K;
    }
    let rms: Vec<f64> = sq.iter().map(|e| (e / n as f64).sqrt()).collect();
    for (j, r) in rms.iter().enumerate() {
        assert!(
            *r < 2.0,
            "{}: open-loop RMS {r:.2} (all joints: {rms:.2?})",
            JOINT_NAMES[j]
        );
    }
}

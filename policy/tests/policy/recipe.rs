//! Training and sampling recipe: relative (delta) actions, companded grippers, the weights' moving average, the sampler's noise scale.

use candle_core::{Device, Tensor};
use haptic_policy::checkpoint::{LIVE_FILE, WEIGHTS_FILE, read_meta};
use haptic_policy::*;

use crate::common::{flat, max_abs_diff, random_batch, random_obs, tiny_cfg};
use crate::distill::tempdir;

/// `tiny_cfg` with the grippers (values 5 and 11) relative to the state, their
/// deltas in −30..10 and every action in −60..60.
fn relative_cfg() -> ModelConfig {
    let mut cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let n = &mut cfg.norm;
    n.action_min = vec![-60.0; 12];
    n.action_max = vec![60.0; 12];
    n.relative = (0..12).map(|j| j % 6 == 5).collect();
    n.delta_min = vec![-30.0; 12];
    n.delta_max = vec![10.0; 12];
    cfg
}

#[test]
fn relative_values_are_deltas_to_the_state_and_come_back_exactly() {
    let cfg = relative_cfg();
    let (model, _params) = FlowModel::init(&cfg, 1).unwrap();
    let dev = Device::Cpu;
    let state: Vec<f32> = (0..12).map(|j| j as f32 * 3.0 - 10.0).collect();
    let q = Tensor::from_slice(&state, (1, 12), &dev).unwrap();
    // one chunk of K = 4 steps, every value 5 (raw units)
    let a = Tensor::full(5.0f32, (1, 4, 12), &dev).unwrap();
    let x = model.normalize_actions(&a, &q).unwrap();
    let xs = x.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    for (i, v) in xs.iter().enumerate() {
        let j = i % 12;
        let want = if j % 6 == 5 {
            // (5 − q − mid) / half with the delta range −30..10
            (5.0 - state[j] + 10.0) / 20.0
        } else {
            5.0 / 60.0
        };
        assert!((v - want).abs() < 1e-6, "value {j}: {v} against {want}");
    }
    let back = model.denormalize_actions(&x, &q).unwrap();
    let diff = max_abs_diff(&back, &a);
    assert!(diff < 1e-5, "round trip off by {diff}");
}

#[test]
fn sampled_relative_commands_stay_in_the_action_range() {
    let cfg = relative_cfg();
    let (model, params) = FlowModel::init(&cfg, 2).unwrap();
    let mut policy = FlowPolicy::new(model, params, 0);
    // sampled as trained (scale 1), the untrained model's chunks spread widest; at the
    // default scale they may stay clear of the clamp this test is about
    policy.set_noise_scale(1.0).unwrap();
    let mut rng = SeededRng::new(4);
    let mut obs = random_obs(&cfg, &mut rng, 0);
    // the right gripper's state near the top of the range: state + delta (up to
    // +10) would pass 60 without the clamp
    obs.joint_state[11] = 58.0;
    let mut seen_top = false;
    for seed in 0..8 {
        policy.set_seed(seed);
        let chunk = policy.act(&obs).unwrap();
        for step in chunk.actions.chunks(12) {
            assert!(step.iter().all(|v| (-60.0..=60.0).contains(v)), "{step:?}");
            seen_top |= step[11] == 60.0;
        }
    }
    assert!(
        seen_top,
        "no sample reached the clamp: the test does not test it"
    );
}

#[test]
fn a_relative_mask_of_the_wrong_length_names_the_key() {
    let mut cfg = relative_cfg();
    cfg.norm.relative.pop();
    let msg = FlowModel::init(&cfg, 0).unwrap_err().to_string();
    assert!(msg.contains("model.norm.relative"), "{msg}");
    let mut cfg = relative_cfg();
    cfg.norm.delta_max[11] = -40.0;
    let msg = FlowModel::init(&cfg, 0).unwrap_err().to_string();
    assert!(msg.contains("model.norm.delta_max"), "{msg}");
}

fn ema_trainer(decay: f64) -> Trainer {
    let cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let (m, p) = FlowModel::init(&cfg, 3).unwrap();
    let tc = TrainConfig {
        seed: 2,
        ema_decay: decay,
        ..TrainConfig::default()
    };
    Trainer::new(m, p, tc).unwrap()
}

#[test]
fn the_checkpoint_holds_the_average_and_a_resume_continues_exactly() {
    let cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let batches: Vec<Batch> = (0..6).map(|i| random_batch(&cfg, 4, 40 + i)).collect();
    let mut straight = ema_trainer(0.5);
    for b in &batches {
        straight.train_step(b, None).unwrap();
    }
    let tmp = tempdir("ema");
    let dir = tmp.path();
    let mut first = ema_trainer(0.5);
    // the average by hand: θ̄0 = θ0, θ̄k = d_k θ̄(k−1) + (1 − d_k) θk
    let mut want: Vec<(String, Vec<f32>)> = flat(first.params());
    for (k, b) in batches[..3].iter().enumerate() {
        first.train_step(b, None).unwrap();
        let d = 0.5f64.min((2.0 + k as f64) / (11.0 + k as f64)) as f32;
        for ((_, w), (_, p)) in want.iter_mut().zip(flat(first.params())) {
            for (w, p) in w.iter_mut().zip(p) {
                *w = d * *w + (1.0 - d) * p;
            }
        }
    }
    first.save(dir).unwrap();
    assert!(dir.join(LIVE_FILE).exists() && dir.join(WEIGHTS_FILE).exists());
    assert!(read_meta(dir).unwrap().train.unwrap().live_weights);
    let (_, saved, _) = checkpoint::load_model(dir).unwrap();
    let live = flat(first.params());
    let mut moved = 0;
    for (((name, a), (_, w)), (_, l)) in flat(&saved).iter().zip(&want).zip(&live) {
        for ((a, w), l) in a.iter().zip(w).zip(l) {
            assert!(
                (a - w).abs() <= 1e-6 * (1.0 + w.abs()),
                "{name}: saved {a}, average {w}"
            );
            moved += usize::from((a - l).abs() > 1e-6);
        }
    }
    assert!(moved > 0, "the saved model equals the live weights");
    let mut resumed = Trainer::resume(dir).unwrap();
    assert_eq!(
        flat(resumed.params()),
        live,
        "the optimizer resumes its own weights"
    );
    for b in &batches[3..] {
        resumed.train_step(b, None).unwrap();
    }
    assert_eq!(flat(resumed.params()), flat(straight.params()));
    let (ra, sa) = (
        resumed.model_weights().unwrap(),
        straight.model_weights().unwrap(),
    );
    for (k, v) in &ra {
        let (x, y) = (
            v.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            sa[k].flatten_all().unwrap().to_vec1::<f32>().unwrap(),
        );
        assert_eq!(x, y, "{k}: the resumed average differs");
    }
}

#[test]
fn an_ema_decay_outside_0_1_is_refused() {
    let cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let (m, p) = FlowModel::init(&cfg, 3).unwrap();
    let tc = TrainConfig {
        ema_decay: 1.0,
        ..TrainConfig::default()
    };
    let msg = Trainer::new(m, p, tc).unwrap_err().to_string();
    assert!(msg.contains("ema_decay"), "{msg}");
}

#[test]
fn noise_scale_0_samples_one_chunk_for_every_seed_and_1_does_not() {
    let mut cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    cfg.noise_scale = 0.0;
    let (model, params) = FlowModel::init(&cfg, 5).unwrap();
    let obs = random_obs(&cfg, &mut SeededRng::new(1), 1);
    let chunk = |scale: Option<f32>, seed: u64| {
        let mut p = FlowPolicy::new(model.clone(), params.clone(), seed);
        if let Some(s) = scale {
            p.set_noise_scale(s).unwrap();
        }
        p.act(&obs).unwrap().actions
    };
    // the config's scale is the policy's default
    assert_eq!(chunk(None, 1), chunk(None, 2));
    assert_ne!(chunk(Some(1.0), 1), chunk(Some(1.0), 2));
    // a smaller scale keeps samples nearer the deterministic one
    let spread = |s: f32| -> f32 {
        let base = chunk(Some(0.0), 0);
        (1..6)
            .map(|seed| {
                let c = chunk(Some(s), seed);
                c.iter().zip(&base).map(|(a, b)| (a - b).abs()).sum::<f32>()
            })
            .sum()
    };
    assert!(
        spread(0.25) < spread(1.0),
        "{} vs {}",
        spread(0.25),
        spread(1.0)
    );
    let mut p = FlowPolicy::new(model.clone(), params.clone(), 0);
    let msg = p.set_noise_scale(-0.5).unwrap_err().to_string();
    assert!(msg.contains("noise scale"), "{msg}");
    cfg.noise_scale = f32::NAN;
    let msg = FlowModel::init(&cfg, 0).unwrap_err().to_string();
    assert!(msg.contains("model.noise_scale"), "{msg}");
}

#[test]
fn the_gripper_weight_scales_only_the_grippers_terms() {
    let cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let batch = random_batch(&cfg, 6, 9);
    let loss = |w: f64| {
        let (m, p) = FlowModel::init(&cfg, 3).unwrap();
        let tc = TrainConfig {
            gripper_loss_weight: w,
            ..TrainConfig::default()
        };
        f64::from(
            Trainer::new(m, p, tc)
                .unwrap()
                .eval_loss(&batch, 7)
                .unwrap(),
        )
    };
    let (l1, l2, l3) = (loss(1.0), loss(2.0), loss(3.0));
    // L(w) = (Σ_arm ℓ + w Σ_grip ℓ) / Σ m: linear in w, rising with it
    assert!(l2 > l1 && l3 > l2, "{l1} {l2} {l3}");
    assert!(
        ((l3 - l1) - 2.0 * (l2 - l1)).abs() < 1e-4 * l3,
        "{l1} {l2} {l3}"
    );
    let (m, p) = FlowModel::init(&cfg, 3).unwrap();
    let tc = TrainConfig {
        gripper_loss_weight: 0.0,
        ..TrainConfig::default()
    };
    let msg = Trainer::new(m, p, tc).unwrap_err().to_string();
    assert!(msg.contains("gripper_loss_weight"), "{msg}");
}

fn values(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1().unwrap()
}

/// `tiny_cfg` with the right gripper (value 11, 0..100) companded around a hold at 60.
fn companded_cfg() -> ModelConfig {
    let mut cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let n = &mut cfg.norm;
    n.action_min = vec![0.0; 12];
    n.action_max = vec![100.0; 12];
    // a ramp over the whole range and, as often, the hold: u = 0.2 is 60 units
    let mut u: Vec<f32> = (0..1000).map(|i| -1.0 + 2.0 * i as f32 / 999.0).collect();
    u.extend(std::iter::repeat_n(0.2, 1000));
    n.compand = vec![haptic_policy::companding::Compander::fit(11, &u, 0.005).unwrap()];
    cfg
}

#[test]
fn a_companded_gripper_widens_its_hold_and_comes_back_exactly() {
    let cfg = companded_cfg();
    let (model, _params) = FlowModel::init(&cfg, 1).unwrap();
    let dev = Device::Cpu;
    let q = Tensor::zeros((1, 12), candle_core::DType::F32, &dev).unwrap();
    let norm = |g: f32| -> Vec<f32> {
        let a = Tensor::from_vec(vec![g; 12], (1, 1, 12), &dev).unwrap();
        values(&model.normalize_actions(&a, &q).unwrap())
    };
    // one unit either side of the hold: min-max for value 0 (0.02 of [-1, 1]), many
    // times that for the companded gripper
    let (below, above) = (norm(59.0), norm(61.0));
    assert!((above[0] - below[0] - 0.04).abs() < 1e-5);
    assert!(
        above[11] - below[11] > 0.2,
        "the hold's two units span {}",
        above[11] - below[11]
    );
    // far from the hold the map is no more than twice as coarse as min-max
    let (lo, hi) = (norm(10.0), norm(20.0));
    assert!(hi[11] - lo[11] >= 0.2 * 0.5 * 0.99, "{}", hi[11] - lo[11]);
    for g in [0.0f32, 12.5, 59.7, 60.0, 60.3, 88.0, 100.0] {
        let a = Tensor::from_vec(vec![g; 12], (1, 1, 12), &dev).unwrap();
        let back = values(
            &model
                .denormalize_actions(&model.normalize_actions(&a, &q).unwrap(), &q)
                .unwrap(),
        );
        assert!((back[11] - g).abs() < 2e-3, "{g} came back {}", back[11]);
    }
}

#[test]
fn companding_a_relative_value_or_one_twice_is_refused() {
    let mut cfg = companded_cfg();
    cfg.norm.relative = (0..12).map(|j| j == 11).collect();
    cfg.norm.delta_min = vec![-30.0; 12];
    cfg.norm.delta_max = vec![10.0; 12];
    let msg = FlowModel::init(&cfg, 0).unwrap_err().to_string();
    assert!(msg.contains("model.norm.compand"), "{msg}");
    let mut cfg = companded_cfg();
    let again = cfg.norm.compand[0].clone();
    cfg.norm.compand.push(again);
    let msg = FlowModel::init(&cfg, 0).unwrap_err().to_string();
    assert!(msg.contains("model.norm.compand"), "{msg}");
}

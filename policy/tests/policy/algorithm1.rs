//! Algorithm 1 (SA-RWFM) step by step against values worked out by hand.

use candle_core::{Device, Tensor};
use haptic_policy::flow_matching::masked_per_sample_loss;
use haptic_policy::sarwfm::{
    Anchor, chunk_return, robust_stats, robust_z, sample_weights, weighted_loss,
};
use haptic_policy::*;

use crate::common::{flat, random_batch, tiny_cfg};

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

fn assert_all_close(got: &[f64], want: &[f64], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(close(*g, *w, tol), "{what}[{i}]: got {g}, want {w}");
    }
}

#[test]
fn line5_masked_per_sample_loss_matches_eq11() {
    // ℓ [B=2, H=2, A=3]; sample 0 trains DoFs 0 and 2, sample 1 only DoF 2
    let ell = Tensor::from_vec(
        vec![
            1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0,
        ],
        (2, 2, 3),
        &Device::Cpu,
    )
    .unwrap();
    let m = Tensor::from_vec(vec![1.0f32, 0.0, 1.0, 0.0, 0.0, 1.0], (2, 3), &Device::Cpu).unwrap();
    let l = masked_per_sample_loss(&ell, &m, None, 0.0)
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    // L_0 = (1 + 3 + 4 + 6) / (H·Σm = 2·2) = 3.5; L_1 = (30 + 60) / (2·1) = 45
    assert_eq!(l, vec![3.5, 45.0]);
    // with ε in the denominator: 14 / (4 + 0.5)
    let l = masked_per_sample_loss(&ell, &m, None, 0.5)
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    assert!(close(f64::from(l[0]), 14.0 / 4.5, 1e-6));
    // a step mask drops sample 1's second step: L_1 = 30 / 1
    let s = Tensor::from_vec(vec![1.0f32, 1.0, 1.0, 0.0], (2, 2), &Device::Cpu).unwrap();
    let l = masked_per_sample_loss(&ell, &m, Some(&s), 0.0)
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    assert_eq!(l, vec![3.5, 30.0]);
}

#[test]
fn line6_chunk_return_is_discounted_sum() {
    // -1 - 0.99·2 + 0.99²·0.5 = -2.49995
    let r = chunk_return(&[-1.0, -2.0, 0.5], 0.99);
    assert!(
        close(f64::from(r), -1.0 - 0.99 * 2.0 + 0.9801 * 0.5, 1e-6),
        "{r}"
    );
    assert_eq!(chunk_return(&[], 0.99), 0.0);
}

#[test]
fn line8_robust_normalisation_median_mad_and_std_fallback() {
    // x = [1, 2, 4, 10]: median 3, |x - 3| = [2, 1, 1, 7], MAD = 1.5, scale = 2.2239
    let st = robust_stats(&[1.0, 2.0, 4.0, 10.0], 1e-6, 0.0);
    assert_eq!((st.median, st.mad), (3.0, 1.5));
    assert!(close(st.scale, 1.4826 * 1.5, 1e-12));
    // x = [-3, 0, 0, 0]: MAD = 0 is degenerate, fall back to the population std:
    // mean -0.75, var = (2.25² + 3·0.75²)/4 = 1.6875
    let st = robust_stats(&[-3.0, 0.0, 0.0, 0.0], 1e-6, 0.0);
    assert_eq!(st.mad, 0.0);
    assert!(close(st.scale, 1.6875f64.sqrt(), 1e-12));
    // all equal: every z is 0
    assert_eq!(
        robust_z(&[5.0; 4], &[0; 4], 1e-6, 0.0).unwrap(),
        vec![0.0; 4]
    );
    // normalised within each group: a group 100× larger gets the same z-scores
    let z = robust_z(
        &[1.0, 2.0, 3.0, 100.0, 200.0, 300.0],
        &[0, 0, 0, 1, 1, 1],
        1e-6,
        0.0,
    )
    .unwrap();
    let u = 1.0 / 1.4826;
    assert_all_close(&z, &[-u, 0.0, u, -u, 0.0, u], 1e-9, "z");
    // the floor: chunk returns a few thousandths apart (MAD 0.001) are not scored as
    // if they were thousands of times apart
    let st = robust_stats(&[0.0, -0.001, 0.0, -0.004, -0.002], 1e-6, 0.1);
    assert!(close(st.mad, 0.001, 1e-12), "{st:?}");
    assert_eq!(st.scale, 0.1);
    let st = robust_stats(&[1.0, 2.0, 4.0, 10.0], 1e-6, 0.1);
    assert!(
        close(st.scale, 1.4826 * 1.5, 1e-12),
        "a wide group keeps its MAD"
    );
}

/// A clean demonstration's chunk that paid a few thousandths of penalty keeps a clean
/// weight beside chunks that paid nothing, while a crushing grasp's chunk (a return
/// of -30) takes the lowest weight: the floor of the robust scale, not the tiny MAD
/// of mostly-zero returns, sets what "worse" means.
#[test]
fn line8_scale_floor_keeps_tiny_penalties_apart_from_faults() {
    let cfg = RwfmConfig::default();
    // as a noiseless twin's clean chunks: five pay nothing, five a few 1e-5 (under-force
    // flickers), one 0.004; one crushing chunk pays 30. MAD = 1.5e-5
    let chunk = vec![
        0.0, 0.0, 0.0, 0.0, 0.0, -1e-5, -2e-5, -3e-5, -4e-5, -5e-5, -0.004, -30.0,
    ];
    let scores = RewardScores {
        chunk,
        episode: vec![0.9; 12],
        group: vec![0; 12],
    };
    let w = sample_weights(&scores, cfg.alpha, &cfg).unwrap();
    assert!(w.advantage[10] > -0.02, "{:?}", w.advantage);
    assert_eq!(w.advantage[11], -cfg.c_a);
    assert!(w.weights[10] > 3.0 * w.weights[11], "{:?}", w.weights);
    // without the floor the same tiny penalty scores like the crushing grasp
    let old = RwfmConfig {
        scale_floor: 0.0,
        ..cfg.clone()
    };
    let w = sample_weights(&scores, old.alpha, &old).unwrap();
    assert_eq!(w.advantage[10], -old.c_a, "{:?}", w.advantage);
}

#[test]
fn lines8_to_12_hand_computed_batch() {
    let cfg = RwfmConfig::default();
    // one group; episode rewards [1, 2, 4, 10] (median 3, scale 1.4826·1.5),
    // chunk returns [-3, 0, 0, 0] (MAD 0 → std sqrt(1.6875))
    let scores = RewardScores {
        chunk: vec![-3.0, 0.0, 0.0, 0.0],
        episode: vec![1.0, 2.0, 4.0, 10.0],
        group: vec![0; 4],
    };
    let sw = sample_weights(&scores, 0.25, &cfg).unwrap();
    let s_epi = 1.4826 * 1.5;
    let z_epi = [-2.0 / s_epi, -1.0 / s_epi, 1.0 / s_epi, 7.0 / s_epi];
    let z_chunk = [-3.0 / 1.6875f64.sqrt(), 0.0, 0.0, 0.0];
    assert_all_close(&sw.z_epi, &z_epi, 1e-12, "z_epi");
    assert_all_close(&sw.z_chunk, &z_chunk, 1e-12, "z_chunk");
    // A = 0.7 z_epi + 0.3 z_chunk ≈ [-1.32234, -0.31476, 0.31476, 2.20333]
    let a: Vec<f64> = (0..4).map(|i| 0.7 * z_epi[i] + 0.3 * z_chunk[i]).collect();
    assert_all_close(&sw.advantage, &a, 1e-12, "A");
    assert_all_close(
        &sw.advantage,
        &[-1.32234, -0.31476, 0.31476, 2.20333],
        1e-5,
        "A (decimal)",
    );
    // w_raw = exp(0.25 A) ≈ [0.718502, 0.924326, 1.081870, 1.734699], none clipped
    assert_all_close(
        &sw.raw,
        &[0.718502, 0.924326, 1.081870, 1.734699],
        1e-6,
        "w_raw",
    );
    assert_eq!(sw.raw, sw.clipped);
    // renormalised to mean 1: divide by their mean, 1.114849
    let w: Vec<f64> = sw.weights.iter().map(|&x| f64::from(x)).collect();
    assert_all_close(&w, &[0.644484, 0.829104, 0.970418, 1.555995], 2e-6, "w");
    assert!(close(w.iter().sum::<f64>() / 4.0, 1.0, 1e-6));
    // line 12 with per-sample losses [1, 2, 3, 4]: Σ w L / Σ w
    let l = Tensor::from_vec(vec![1.0f32, 2.0, 3.0, 4.0], 4, &Device::Cpu).unwrap();
    let lw = weighted_loss(&l, &sw.weights)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    let want = (0.644484 + 2.0 * 0.829104 + 3.0 * 0.970418 + 4.0 * 1.555995) / 4.0; // 2.859481
    assert!(close(f64::from(lw), want, 1e-4), "L_rwfm {lw}, want {want}");
}

#[test]
fn lines9_to_11_clip_the_advantage_and_the_weights() {
    let cfg = RwfmConfig::default();
    // episode [0, 1, 2, 100]: median 1.5, |dev| = [1.5, 0.5, 0.5, 98.5], MAD = 1,
    // z_3 = 98.5/1.4826 = 66.4 → A_3 = clip(0.7·66.4, ±6) = 6; chunks equal → z 0
    let scores = RewardScores {
        chunk: vec![5.0; 4],
        episode: vec![0.0, 1.0, 2.0, 100.0],
        group: vec![3; 4],
    };
    let sw = sample_weights(&scores, 0.25, &cfg).unwrap();
    assert_eq!(sw.z_chunk, vec![0.0; 4]);
    assert_eq!(sw.advantage[3], 6.0);
    let a: Vec<f64> = [-1.5, -0.5, 0.5].iter().map(|x| 0.7 * x / 1.4826).collect();
    assert_all_close(&sw.advantage[..3], &a, 1e-12, "A");
    // exp(0.25·6) = 4.4817 → clipped to w_max = 4
    assert!(close(sw.raw[3], 1.5f64.exp(), 1e-12));
    assert_eq!(sw.clipped[3], 4.0);
    // exp(0.25·A) = [0.837735, 0.942690, 1.060794, 4 (clipped)], mean 1.710305
    let w: Vec<f64> = sw.weights.iter().map(|&x| f64::from(x)).collect();
    assert_all_close(&w, &[0.489816, 0.551182, 0.620237, 2.338765], 2e-6, "w");
    // and a very negative advantage is clipped at w_min = 0.25
    let sw = sample_weights(&scores, 1.0, &cfg).unwrap();
    assert_eq!(sw.clipped[3], 4.0);
    let low = sample_weights(
        &RewardScores {
            chunk: vec![0.0; 4],
            episode: vec![-100.0, 1.0, 2.0, 3.0],
            group: vec![0; 4],
        },
        1.0,
        &cfg,
    )
    .unwrap();
    assert_eq!(low.advantage[0], -6.0);
    assert_eq!(low.clipped[0], 0.25);
}

#[test]
fn warm_up_ramps_alpha_up_and_lambda_down() {
    let c = RwfmConfig::default();
    assert_eq!((c.alpha_at(0), c.lambda_at(0)), (0.0, 1.0));
    assert!(close(c.alpha_at(250), 0.125, 1e-12) && close(c.lambda_at(250), 0.55, 1e-12));
    assert_eq!((c.alpha_at(500), c.lambda_at(500)), (0.25, 0.1));
    assert_eq!((c.alpha_at(10_000), c.lambda_at(10_000)), (0.25, 0.1));
    // α = 0 (step 0) gives every sample weight 1 whatever the rewards
    let sw = sample_weights(
        &RewardScores {
            chunk: vec![-9.0, 0.0, 3.0],
            episode: vec![-50.0, 1.0, 7.0],
            group: vec![0; 3],
        },
        c.alpha_at(0),
        &c,
    )
    .unwrap();
    assert_eq!(sw.weights, vec![1.0; 3]);
}

#[test]
fn line13_anchor_is_mean_squared_norm_over_tensors() {
    let cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let (_m, params) = FlowModel::init(&cfg, 1).unwrap();
    let reference = params.snapshot().unwrap();
    let anchor = Anchor::new(&params, &reference).unwrap();
    assert_eq!(anchor.loss().unwrap().to_scalar::<f32>().unwrap(), 0.0);
    // move one tensor by δ = 0.1 everywhere: L = n·δ² / |Θ|
    let name = "context.fc1.bias";
    let v = params.var(name).unwrap();
    let n = v.elem_count() as f64;
    v.set(&(v.as_tensor() + 0.1).unwrap()).unwrap();
    let got = f64::from(anchor.loss().unwrap().to_scalar::<f32>().unwrap());
    let want = n * 0.01 / reference.len() as f64;
    assert!(close(got, want, 1e-6 * want.max(1.0)), "{got} vs {want}");
}

#[test]
fn equal_rewards_give_weight_one_and_plain_flow_matching() {
    // the same baseline twice: one trained by plain FM, one by SA-RWFM with equal
    // rewards and an anchor to itself; with every w_i = 1 and θ = θ0 the two steps
    // are the same step
    let cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let batch = random_batch(&cfg, 6, 11);
    let tc = TrainConfig {
        rwfm: RwfmConfig {
            warmup_steps: 0,
            ..RwfmConfig::default()
        },
        ..TrainConfig::default()
    };
    let (m1, p1) = FlowModel::init(&cfg, 5).unwrap();
    let (m2, p2) = FlowModel::init(&cfg, 5).unwrap();
    let mut plain = Trainer::new(m1, p1, tc.clone()).unwrap();
    let mut rw = Trainer::new(m2, p2.clone(), tc).unwrap();
    rw.set_anchor(Some(p2.snapshot().unwrap())).unwrap();
    let scores = RewardScores {
        chunk: vec![-2.5; 6],
        episode: vec![3.0; 6],
        group: vec![0, 0, 0, 1, 1, 1],
    };
    let a = plain.train_step(&batch, None).unwrap();
    let (b, sw) = rw.rwfm_step(&batch, &scores).unwrap();
    assert_eq!(sw.weights, vec![1.0; 6]);
    assert_eq!(b.alpha, 0.25);
    assert_eq!(b.loss_anchor, Some(0.0));
    assert_eq!(a.loss_fm, b.loss_fm);
    assert_eq!(
        b.loss_weighted, b.loss_fm,
        "Σ w L / Σ w with w = 1 is the mean"
    );
    assert_eq!(a.loss_total, b.loss_total);
    assert_eq!(flat(plain.params()), flat(rw.params()), "same update");
    // and the plain loss is the mean masked per-sample loss, recomputed here
    let tc2 = TrainConfig::default();
    let (m3, p3) = FlowModel::init(&cfg, 5).unwrap();
    let fresh = Trainer::new(m3, p3, tc2).unwrap();
    let mut rng = SeededRng::new(0);
    let draw = haptic_policy::flow_matching::draw_flow(
        &mut rng,
        6,
        cfg.chunk_values(),
        haptic_policy::flow_matching::TimeSampling::default(),
        &Device::Cpu,
    )
    .unwrap();
    let ell = fresh
        .model()
        .fm_loss_elements(&batch, &draw.noise, &draw.t)
        .unwrap();
    let l = masked_per_sample_loss(&ell, &batch.dof_mask, None, 1e-6).unwrap();
    assert_eq!(l.mean_all().unwrap().to_scalar::<f32>().unwrap(), a.loss_fm);
}

#[test]
fn reward_weights_shift_the_update_and_the_anchor_limits_drift() {
    let cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let batch = random_batch(&cfg, 8, 3);
    let scores = RewardScores {
        chunk: vec![0.0, -1.0, -4.0, -0.5, 0.0, -2.0, -8.0, 0.0],
        episode: vec![5.0, 1.0, -10.0, 4.0, 5.0, 0.0, -12.0, 6.0],
        group: vec![0; 8],
    };
    let drift = |lambda: f64| -> f64 {
        let tc = TrainConfig {
            rwfm: RwfmConfig {
                warmup_steps: 0,
                lambda_anchor: lambda,
                lambda_anchor_start: lambda,
                ..RwfmConfig::default()
            },
            ..TrainConfig::default()
        };
        let (m, p) = FlowModel::init(&cfg, 2).unwrap();
        let theta0 = p.snapshot().unwrap();
        let mut t = Trainer::new(m, p, tc).unwrap();
        t.set_anchor(Some(theta0)).unwrap();
        for _ in 0..15 {
            let (_s, sw) = t.rwfm_step(&batch, &scores).unwrap();
            assert!(sw.weights[6] < sw.weights[0], "unsafe sample weighs less");
        }
        f64::from(
            t.anchor()
                .unwrap()
                .loss()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap(),
        )
    };
    let free = drift(0.0);
    let anchored = drift(50.0);
    assert!(free > 0.0);
    assert!(
        anchored < 0.5 * free,
        "anchored drift {anchored} vs free {free}"
    );
}

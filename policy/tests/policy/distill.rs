//! Tactile distillation: teacher init from the baseline, Stage 1 cache, Stage 2
//! copy, Stage 3 blend.

use candle_core::{Device, IndexOp, Tensor};
use haptic_policy::distill::*;
use haptic_policy::model::{
    REWARD_PREFIX, STATE_PROJ_BIAS, STATE_PROJ_WEIGHT, TACTILE_PREFIX, TOKEN_PREFIX,
};
use haptic_policy::*;

use crate::common::{
    flat, max_abs_diff, param_bits, random_batch, randomize_output_layer, tiny_cfg, unit_noise,
};

/// A teacher made from a baseline and trained a few SA-RWFM steps, so that every
/// tensor (tactile columns included) holds non-trivial values.
fn trained_teacher() -> (FlowModel, ParamStore) {
    let bcfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let (baseline, bparams) = FlowModel::init(&bcfg, 1).unwrap();
    let (teacher, tparams, theta0) =
        teacher_from_baseline(&baseline, &bparams, 2, None, None).unwrap();
    let mut trainer = Trainer::new(teacher, tparams, TrainConfig::default()).unwrap();
    trainer.set_anchor(Some(theta0)).unwrap();
    let batch = random_batch(trainer.model().config(), 6, 4);
    let scores = RewardScores {
        chunk: vec![0.0, -1.0, -3.0, 0.0, -0.5, -2.0],
        episode: vec![2.0, 1.0, -4.0, 3.0, 2.0, -1.0],
        group: vec![0, 1, 2, 0, 1, 2],
    };
    for _ in 0..3 {
        trainer.rwfm_step(&batch, &scores).unwrap();
    }
    (trainer.model().clone(), trainer.params().clone())
}

#[test]
fn teacher_from_baseline_extends_w_with_zero_tactile_columns_and_acts_alike() {
    let bcfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let (baseline, bparams) = FlowModel::init(&bcfg, 1).unwrap();
    randomize_output_layer(&bparams, 5, 0.05);
    let (teacher, tparams, theta0) =
        teacher_from_baseline(&baseline, &bparams, 2, None, None).unwrap();
    let w_t = tparams.var(STATE_PROJ_WEIGHT).unwrap();
    assert_eq!(w_t.dims(), &[32, 134], "W_T ∈ R^{{32×134}}");
    let w_b = bparams.var(STATE_PROJ_WEIGHT).unwrap();
    assert_eq!(w_b.dims(), &[32, 6]);
    let head = w_t.as_tensor().i((.., ..6)).unwrap().contiguous().unwrap();
    assert_eq!(
        head.to_vec2::<f32>().unwrap(),
        w_b.as_tensor().to_vec2::<f32>().unwrap()
    );
    let tail = w_t
        .as_tensor()
        .i((.., 6..))
        .unwrap()
        .abs()
        .unwrap()
        .sum_all()
        .unwrap();
    assert_eq!(tail.to_scalar::<f32>().unwrap(), 0.0);
    assert_eq!(theta0.len(), bparams.names().len());
    // the fresh teacher acts as the baseline, whatever it touches
    let batch = random_batch(&teacher.config().clone(), 4, 8);
    let noise = unit_noise(1, 4, bcfg.chunk_values());
    let at = teacher.sample(&batch.obs, &noise, 10).unwrap();
    let ab = baseline.sample(&batch.obs, &noise, 10).unwrap();
    let diff = max_abs_diff(&at, &ab);
    assert!(
        diff < 1e-3,
        "teacher and baseline differ by {diff} (degrees)"
    );
    // the anchor compares W_T[:, :6] with the baseline's W: zero at the start
    let anchor = haptic_policy::sarwfm::Anchor::new(&tparams, &theta0).unwrap();
    assert_eq!(anchor.loss().unwrap().to_scalar::<f32>().unwrap(), 0.0);
    assert!(!anchor.names().iter().any(|n| n.starts_with(TACTILE_PREFIX)));
}

#[test]
fn stage2_copies_everything_but_the_tactile_encoder_and_slices_w() {
    let (teacher, tparams) = trained_teacher();
    let (student, sparams, report) = student_from_teacher(&teacher, &tparams).unwrap();
    assert_eq!(student.config().kind, PolicyKind::Student);
    assert!(!student.inputs().tactile);
    let w_t = tparams
        .var(STATE_PROJ_WEIGHT)
        .unwrap()
        .as_tensor()
        .to_vec2::<f32>()
        .unwrap();
    let w_s = sparams
        .var(STATE_PROJ_WEIGHT)
        .unwrap()
        .as_tensor()
        .to_vec2::<f32>()
        .unwrap();
    assert_eq!(w_s.len(), 32);
    for (rs, rt) in w_s.iter().zip(&w_t) {
        assert_eq!(rs.len(), 6);
        let bits_s: Vec<u32> = rs.iter().map(|x| x.to_bits()).collect();
        let bits_t: Vec<u32> = rt[..6].iter().map(|x| x.to_bits()).collect();
        assert_eq!(bits_s, bits_t, "W_S = W_T[:, :6] bit for bit");
    }
    assert!(
        w_t.iter().any(|r| r[6..].iter().any(|&x| x != 0.0)),
        "teacher learned tactile columns"
    );
    assert_eq!(
        param_bits(&sparams, STATE_PROJ_BIAS),
        param_bits(&tparams, STATE_PROJ_BIAS),
        "b_S = b_T bit for bit"
    );
    // every other tensor identical; the tactile encoder is the only thing left out
    let t_all = flat(&tparams);
    let s_all = flat(&sparams);
    for (name, vals) in &s_all {
        if name == STATE_PROJ_WEIGHT {
            continue;
        }
        let (_, tv) = t_all
            .iter()
            .find(|(n, _)| n == name)
            .expect("teacher tensor");
        let a: Vec<u32> = vals.iter().map(|x| x.to_bits()).collect();
        let b: Vec<u32> = tv.iter().map(|x| x.to_bits()).collect();
        assert_eq!(a, b, "{name} copied bit for bit");
    }
    let left_out: Vec<&String> = t_all
        .iter()
        .map(|(n, _)| n)
        .filter(|n| !s_all.iter().any(|(s, _)| s == *n))
        .collect();
    assert!(!left_out.is_empty());
    assert!(
        left_out.iter().all(|n| n.starts_with(TACTILE_PREFIX)),
        "{left_out:?}"
    );
    assert_eq!(report.skipped.len(), left_out.len());
    assert_eq!(report.sliced, vec![STATE_PROJ_WEIGHT.to_string()]);
    assert_eq!(report.copied.len() + 1, s_all.len());
}

#[test]
fn stage1_targets_cache_round_trip_and_errors_name_the_tensor() {
    let (teacher, _tparams) = trained_teacher();
    let cfg = teacher.config().clone();
    let batch = random_batch(&cfg, 5, 21);
    let targets = teacher_targets(&teacher, &batch.obs, &mut SeededRng::new(3)).unwrap();
    assert_eq!(targets.dims(), &[5, cfg.chunk_len, cfg.action_dim]);
    // constants for Stage 3: no graph back into the teacher's weights (a tracked
    // target made every student step back-propagate through the teacher's sampling)
    assert!(
        !targets.track_op(),
        "Stage 1 targets carry no gradient graph"
    );
    // the same seed reproduces them
    let again = teacher_targets(&teacher, &batch.obs, &mut SeededRng::new(3)).unwrap();
    assert_eq!(
        targets.to_vec3::<f32>().unwrap(),
        again.to_vec3::<f32>().unwrap()
    );
    let cache =
        TeacherTargets::from_batches(&[(vec![10, 11, 12, 13, 14], targets.clone())]).unwrap();
    let dir = tempdir("stage1");
    let path = dir.path().join("teacher_targets.safetensors");
    cache.save(&path).unwrap();
    let loaded = TeacherTargets::load(&path, cfg.chunk_len, cfg.action_dim).unwrap();
    assert_eq!(loaded.sample_index(), [10, 11, 12, 13, 14]);
    let picked = loaded.select(&[13, 10]).unwrap().to_vec3::<f32>().unwrap();
    let all = targets.to_vec3::<f32>().unwrap();
    assert_eq!(picked, vec![all[3].clone(), all[0].clone()]);
    let err = loaded.select(&[99]).unwrap_err().to_string();
    assert!(err.contains("99"), "{err}");
    // a cache for another chunk length is refused, naming the tensor
    let err = TeacherTargets::load(&path, cfg.chunk_len + 1, cfg.action_dim)
        .unwrap_err()
        .to_string();
    assert!(err.contains(TARGETS_ACTIONS), "{err}");
    // and one without the index
    let mut m = std::collections::HashMap::new();
    m.insert(TARGETS_ACTIONS.to_string(), targets);
    candle_core::safetensors::save(&m, &path).unwrap();
    let err = TeacherTargets::load(&path, cfg.chunk_len, cfg.action_dim)
        .unwrap_err()
        .to_string();
    assert!(err.contains(TARGETS_INDEX), "{err}");
    // a student cannot produce Stage 1 targets
    let (student, _sp, _r) = student_from_teacher(&teacher, &_tparams).unwrap();
    assert!(
        teacher_targets(
            &student,
            &random_batch(student.config(), 2, 1).obs,
            &mut SeededRng::new(1)
        )
        .is_err()
    );
}

#[test]
fn stage3_blends_half_and_half_and_validates_on_demonstrations() {
    let d = Tensor::from_vec(vec![0.0f32, 10.0, -4.0, 100.0], (1, 2, 2), &Device::Cpu).unwrap();
    let t = Tensor::from_vec(vec![2.0f32, 20.0, 4.0, 0.0], (1, 2, 2), &Device::Cpu).unwrap();
    let b = blend_targets(&d, &t, ALPHA_D)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    assert_eq!(b, vec![1.0, 15.0, 0.0, 50.0]);
    let v = blend_targets(&d, &t, ALPHA_D_VALIDATION).unwrap();
    assert_eq!(v.to_vec3::<f32>().unwrap(), d.to_vec3::<f32>().unwrap());
    assert!(blend_targets(&d, &t, 1.5).is_err());

    // a distillation step trains on the blend, and validation (α_d = 0) is the
    // plain loss on the demonstrations
    let (teacher, tparams) = trained_teacher();
    let (student, sparams, _) = student_from_teacher(&teacher, &tparams).unwrap();
    let cfg = student.config().clone();
    let batch = random_batch(&cfg, 4, 2);
    let teacher_batch = random_batch(teacher.config(), 4, 2);
    let targets = teacher_targets(&teacher, &teacher_batch.obs, &mut SeededRng::new(0)).unwrap();
    let mut trainer = Trainer::new(student, sparams, TrainConfig::default()).unwrap();
    let val_before = trainer.eval_loss(&batch, 1).unwrap();
    let val_again = trainer.eval_loss(&batch, 1).unwrap();
    assert_eq!(
        val_before, val_again,
        "validation noise is fixed by its seed"
    );
    let s = trainer.distill_step(&batch, &targets, ALPHA_D).unwrap();
    assert_eq!(s.step, 1);
    assert!(s.loss_fm.is_finite());
}

#[test]
fn a_grippers_only_blend_keeps_the_demonstrated_arm_and_halves_the_grip() {
    // one step of a bimanual chunk: arm joints 0..4 and 6..10, grippers 5 and 11
    let demo: Vec<f32> = (0..12).map(|j| j as f32).collect();
    let teacher: Vec<f32> = (0..12).map(|j| 100.0 + j as f32).collect();
    let d = Tensor::from_vec(demo.clone(), (1, 1, 12), &Device::Cpu).unwrap();
    let t = Tensor::from_vec(teacher.clone(), (1, 1, 12), &Device::Cpu).unwrap();
    let alpha = AlphaD {
        arm: 0.0,
        gripper: 0.5,
    };
    let b = blend_targets(&d, &t, alpha)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    for j in 0..12 {
        let want = if j == 5 || j == 11 {
            0.5 * (demo[j] + teacher[j])
        } else {
            demo[j]
        };
        assert_eq!(b[j], want, "value {j}");
    }
    // the paper's single coefficient (an f64 converts to it) is Eq.
    // `blended_target` bit for bit
    let u = blend_targets(&d, &t, ALPHA_D).unwrap();
    let f = ((&d * (1.0 - ALPHA_D)).unwrap() + (&t * ALPHA_D).unwrap()).unwrap();
    assert_eq!(u.to_vec3::<f32>().unwrap(), f.to_vec3::<f32>().unwrap());
    let bad = AlphaD {
        arm: 0.5,
        gripper: -0.1,
    };
    let e = blend_targets(&d, &t, bad).unwrap_err().to_string();
    assert!(e.contains("grippers") && e.contains("-0.1"), "{e}");
}

/// A fresh folder in the system's temporary directory, removed on drop.
pub struct TempDir(std::path::PathBuf);

impl TempDir {
    pub fn path(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

pub fn tempdir(name: &str) -> TempDir {
    let d = std::env::temp_dir().join(format!("haptic-policy-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    TempDir(d)
}

/// A teacher with the reward as a condition starts as its baseline (the map is zero,
/// so any advantage gives the baseline's chunks), is not anchored there, keeps the
/// condition through SA-RWFM steps, and its student inherits the map bit for bit.
#[test]
fn a_reward_conditioned_teacher_starts_as_the_baseline_and_passes_the_map_on() {
    let bcfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let (baseline, bparams) = FlowModel::init(&bcfg, 1).unwrap();
    randomize_output_layer(&bparams, 5, 0.05);
    let tasks = bcfg.tasks.len();
    let rc = RewardCondition {
        c_a: 6.0,
        target: vec![0.5; tasks],
    };
    let (teacher, tparams, theta0) =
        teacher_from_baseline(&baseline, &bparams, 2, Some(rc.clone()), None).unwrap();
    assert_eq!(teacher.config().reward_condition.as_ref(), Some(&rc));
    let map: Vec<String> = tparams
        .names()
        .into_iter()
        .filter(|n| n.starts_with(REWARD_PREFIX))
        .collect();
    assert_eq!(map.len(), 2, "weight and bias of the reward map: {map:?}");
    assert!(!theta0.keys().any(|n| n.starts_with(REWARD_PREFIX)));
    let noise = Tensor::from_vec(
        SeededRng::new(1).normal_vec(4 * bcfg.chunk_values()),
        (4, bcfg.chunk_values()),
        &Device::Cpu,
    )
    .unwrap();
    let batch = random_batch(&teacher.config().clone(), 4, 8);
    let ab = baseline.sample(&batch.obs, &noise, 10).unwrap();
    for adv in [None, Some(-6.0f32), Some(3.0)] {
        let b = match adv {
            Some(a) => batch.clone().with_reward_scores(&[a; 4]).unwrap(),
            None => batch.clone(),
        };
        let at = teacher.sample(&b.obs, &noise, 10).unwrap();
        let d = max_abs_diff(&at, &ab);
        assert!(
            d < 1e-3,
            "advantage {adv:?}: teacher and baseline differ by {d}"
        );
    }
    // after SA-RWFM steps on conditioned samples the condition matters
    let mut trainer = Trainer::new(teacher, tparams, TrainConfig::default()).unwrap();
    trainer.set_anchor(Some(theta0)).unwrap();
    let scores = RewardScores {
        chunk: vec![0.0, -1.0, -3.0, 0.0],
        episode: vec![2.0, 1.0, -4.0, 3.0],
        group: vec![0, 1, 2, 0],
    };
    let b = batch
        .clone()
        .with_reward_scores(&[1.0, 0.5, -6.0, 2.0])
        .unwrap();
    for _ in 0..3 {
        trainer.rwfm_step(&b, &scores).unwrap();
    }
    let model = trainer.model();
    let low = batch.clone().with_reward_scores(&[-6.0; 4]).unwrap();
    let d = max_abs_diff(
        &model.sample(&low.obs, &noise, 10).unwrap(),
        &model.sample(&batch.obs, &noise, 10).unwrap(),
    );
    assert!(d > 0.0, "the trained teacher ignores its reward condition");
    let (student, sparams, report) = student_from_teacher(model, trainer.params()).unwrap();
    assert_eq!(student.config().reward_condition.as_ref(), Some(&rc));
    for name in &map {
        assert!(report.copied.contains(name), "{name} not copied");
        assert_eq!(
            param_bits(&sparams, name),
            param_bits(trainer.params(), name),
            "{name}"
        );
    }
    // a target outside [-c_A, c_A] is refused by name
    let mut bad = student.config().clone();
    bad.reward_condition = Some(RewardCondition {
        c_a: 6.0,
        target: vec![7.0; tasks],
    });
    let err = bad.validate().unwrap_err().to_string();
    assert!(err.contains("reward_condition.target[0]"), "{err}");
}

#[test]
fn a_student_from_the_baseline_acts_as_the_baseline_and_a_foreign_baseline_is_refused() {
    let bcfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let (baseline, bparams) = FlowModel::init(&bcfg, 1).unwrap();
    randomize_output_layer(&bparams, 5, 0.05);
    let (teacher, _, _) = teacher_from_baseline(&baseline, &bparams, 2, None, None).unwrap();
    let (student, sparams, report) = student_from_baseline(&baseline, &bparams, &teacher).unwrap();
    assert_eq!(student.config().kind, PolicyKind::Student);
    assert!(!student.inputs().tactile);
    assert_eq!(report.copied.len(), bparams.names().len());
    for name in bparams.names() {
        assert_eq!(
            param_bits(&sparams, &name),
            param_bits(&bparams, &name),
            "{name}"
        );
    }
    let batch = random_batch(student.config(), 4, 8);
    let noise = unit_noise(3, 4, bcfg.chunk_values());
    let a_s = student.sample(&batch.obs, &noise, 10).unwrap();
    let a_b = baseline.sample(&batch.obs, &noise, 10).unwrap();
    assert_eq!(max_abs_diff(&a_s, &a_b), 0.0, "the student is the baseline");

    // a baseline with another normalisation is not the teacher's: refused, by name
    let mut other = bcfg.clone();
    other.norm.action_max[0] += 10.0;
    let (ob, op) = FlowModel::init(&other, 1).unwrap();
    let err = student_from_baseline(&ob, &op, &teacher)
        .unwrap_err()
        .to_string();
    assert!(err.contains("normalisation"), "{err}");
    // nor is a teacher passed where the baseline goes
    let (t2, tp2, _) = teacher_from_baseline(&baseline, &bparams, 3, None, None).unwrap();
    let err = student_from_baseline(&t2, &tp2, &teacher)
        .unwrap_err()
        .to_string();
    assert!(err.contains("baseline"), "{err}");
}

/// `anchored_lr_scale`: what a teacher takes from its baseline steps at that fraction
/// of the rate, what is new to it (`W_T`'s tactile columns) at the full rate; the
/// fraction holds across a resume, and a fraction of 0 is refused by name.
#[test]
fn anchored_parameters_step_at_their_fraction_of_the_rate_and_the_tactile_columns_at_the_full_one()
{
    let bcfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let (baseline, bparams) = FlowModel::init(&bcfg, 1).unwrap();
    randomize_output_layer(&bparams, 5, 0.05);
    let scores = RewardScores {
        chunk: vec![0.0, -1.0, -3.0, 0.0, -0.5, -2.0],
        episode: vec![2.0, 1.0, -4.0, 3.0, 2.0, -1.0],
        group: vec![0, 1, 2, 0, 1, 2],
    };
    let trainer = |scale: f64| {
        let (t, tp, theta0) = teacher_from_baseline(&baseline, &bparams, 2, None, None).unwrap();
        let cfg = TrainConfig {
            anchored_lr_scale: scale,
            ..TrainConfig::default()
        };
        let mut tr = Trainer::new(t, tp, cfg).unwrap();
        tr.set_anchor(Some(theta0)).unwrap();
        tr
    };
    let fresh = trainer(1.0);
    let batch = random_batch(fresh.model().config(), 6, 4);
    let anchored: Vec<String> = fresh
        .anchor()
        .unwrap()
        .names()
        .iter()
        .map(|n| n.to_string())
        .collect();
    let before = flat(fresh.params());
    let moved = |t: &Trainer| -> Vec<(String, Vec<f32>)> {
        flat(t.params())
            .into_iter()
            .zip(&before)
            .map(|((n, a), (_, b))| (n, a.iter().zip(b).map(|(x, y)| x - y).collect()))
            .collect()
    };
    let mut t1 = trainer(1.0);
    t1.rwfm_step(&batch, &scores).unwrap();
    let mut tq = trainer(0.25);
    tq.rwfm_step(&batch, &scores).unwrap();
    let cols = fresh.params().var(STATE_PROJ_WEIGHT).unwrap().dims()[1];
    let (mut anchored_moved, mut tactile_moved) = (0.0f32, 0.0f32);
    for ((name, d1), (_, dq)) in moved(&t1).iter().zip(&moved(&tq)) {
        // whether value i lies in the block θ0 covers (of W_T, its first arm_dof columns)
        let in_block = |i: usize| name != STATE_PROJ_WEIGHT || i % cols < bcfg.arm_dof;
        if !anchored.contains(name) {
            assert_eq!(d1, dq, "{name} is new to the teacher: the full rate");
            continue;
        }
        for (i, (a, q)) in d1.iter().zip(dq).enumerate() {
            if in_block(i) {
                assert!(
                    (q - 0.25 * a).abs() <= 1e-6,
                    "{name}[{i}]: step {q} at a quarter of the rate, {a} at the full"
                );
                anchored_moved += a.abs();
            } else {
                assert_eq!(a, q, "{name}[{i}]: a tactile column steps at the full rate");
                tactile_moved += a.abs();
            }
        }
    }
    assert!(anchored_moved > 0.0 && tactile_moved > 0.0);
    // resumed, the fraction still holds: one step, save, resume, one step = two steps
    let batch2 = random_batch(fresh.model().config(), 6, 5);
    tq.rwfm_step(&batch2, &scores).unwrap();
    let tmp = tempdir("anchored-lr");
    let mut first = trainer(0.25);
    first.rwfm_step(&batch, &scores).unwrap();
    first.save(tmp.path()).unwrap();
    let mut resumed = Trainer::resume(tmp.path()).unwrap();
    assert_eq!(resumed.config().anchored_lr_scale, 0.25);
    resumed.rwfm_step(&batch2, &scores).unwrap();
    assert_eq!(flat(resumed.params()), flat(tq.params()));
    // refused by name
    let (t, tp, _) = teacher_from_baseline(&baseline, &bparams, 2, None, None).unwrap();
    let cfg = TrainConfig {
        anchored_lr_scale: 0.0,
        ..TrainConfig::default()
    };
    let err = Trainer::new(t, tp, cfg).unwrap_err().to_string();
    assert!(err.contains("anchored_lr_scale"), "{err}");
}

/// The distilled tactile token (`with_tactile_token`, `distill_token_step`): the
/// teacher's token is what its maps add to the right arm's state token; a fresh head
/// leaves the student exactly as Stage 2 made it; a token step moves the rest of the
/// student exactly as a plain Stage 3 step does (the head's loss reaches only the
/// head), and repeated steps fit the head to the teacher's tokens; a checkpoint keeps
/// the head; only a student without one gets one, and only a student may have one.
#[test]
fn a_tactile_token_head_starts_silent_learns_the_teachers_token_and_trains_only_itself() {
    let (teacher, tparams) = trained_teacher();
    let make = || {
        let (s, sp, _) = student_from_teacher(&teacher, &tparams).unwrap();
        let (t, tp) = with_tactile_token(&s, &sp, 7).unwrap();
        (s, sp, t, tp)
    };
    let (student, sparams, tok, tokp) = make();
    assert!(tok.config().tactile_token && !tok.inputs().tactile);
    let cfg = tok.config().clone();
    // the same seed draws the same observations; the teacher's batch also has maps
    let batch = random_batch(&cfg, 6, 3);
    let tbatch = random_batch(teacher.config(), 6, 3);
    assert_eq!(
        batch.obs.state.to_vec2::<f32>().unwrap(),
        tbatch.obs.state.to_vec2::<f32>().unwrap()
    );

    // the teacher's token: f through W_T's tactile columns, and not zero
    let tt = teacher.tactile_token(&tbatch.obs).unwrap().unwrap();
    let f = teacher
        .tactile_embedding(tbatch.obs.tactile.as_ref().unwrap())
        .unwrap()
        .unwrap();
    let w_tac = tparams
        .var(STATE_PROJ_WEIGHT)
        .unwrap()
        .as_tensor()
        .i((.., 6..))
        .unwrap();
    let by_hand = f.matmul(&w_tac.t().unwrap()).unwrap();
    assert_eq!(tt.dims(), &[6, cfg.proj_dim]);
    assert!(max_abs_diff(&tt, &by_hand) < 1e-6);
    let size = tt
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert!(size > 1e-4, "the trained teacher's token is {size}");
    assert!(
        student.tactile_token(&batch.obs).unwrap().is_none(),
        "a plain student has none"
    );

    // a fresh head predicts nothing and the student acts as before, bit for bit
    let pred0 = tok.tactile_token(&batch.obs).unwrap().unwrap();
    assert_eq!(
        pred0
            .abs()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap(),
        0.0
    );
    let noise = unit_noise(4, 6, cfg.chunk_values());
    assert_eq!(
        max_abs_diff(
            &tok.sample(&batch.obs, &noise, 10).unwrap(),
            &student.sample(&batch.obs, &noise, 10).unwrap()
        ),
        0.0
    );

    // one step each (clipping off: a global norm would couple the two losses)
    let tc = TrainConfig {
        optimizer: AdamWConfig {
            grad_clip_norm: None,
            ..AdamWConfig::default()
        },
        ..TrainConfig::default()
    };
    let targets = teacher_targets(&teacher, &tbatch.obs, &mut SeededRng::new(0)).unwrap();
    let mut plain = Trainer::new(student, sparams, tc.clone()).unwrap();
    let mut fitted = Trainer::new(tok, tokp, tc).unwrap();
    let sp = plain
        .distill_step(&batch, &targets, AlphaD::DEFAULT)
        .unwrap();
    let sf = fitted
        .distill_token_step(&batch, &targets, AlphaD::DEFAULT, &tt)
        .unwrap();
    assert_eq!(sp.loss_fm.to_bits(), sf.loss_fm.to_bits());
    assert!(sp.loss_token.is_none());
    let first = sf.loss_token.unwrap();
    for name in plain.params().names() {
        assert_eq!(
            param_bits(plain.params(), &name),
            param_bits(fitted.params(), &name),
            "{name}"
        );
    }
    let head: Vec<String> = fitted
        .params()
        .names()
        .into_iter()
        .filter(|n| n.starts_with(TOKEN_PREFIX))
        .collect();
    assert_eq!(head.len(), 4, "{head:?}");
    let moved = param_bits(fitted.params(), "tactile_token.fc2.weight");
    assert!(
        moved.iter().any(|&b| b != 0),
        "the head's output layer moved"
    );
    let mut last = first;
    for _ in 0..60 {
        last = fitted
            .distill_token_step(&batch, &targets, AlphaD::DEFAULT, &tt)
            .unwrap()
            .loss_token
            .unwrap();
    }
    assert!(last < 0.5 * first, "token error {first} → {last}");
    // a wrong-shaped target is refused by name
    let err = fitted
        .distill_token_step(
            &batch,
            &targets,
            AlphaD::DEFAULT,
            &tt.narrow(1, 0, 4).unwrap(),
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("teacher_tokens"), "{err}");

    // the head's own fit, before Stage 3, moves the head and nothing else
    let (_, _, lone, lonep) = make();
    let before = flat(&lonep);
    let mut fit = TokenFit::new(&lonep, 60, 1e-3).unwrap();
    let l0 = fit.step(&lone, &batch.obs, &tt).unwrap();
    let mut l = l0;
    for _ in 1..60 {
        l = fit.step(&lone, &batch.obs, &tt).unwrap();
    }
    assert!(l < 0.5 * l0, "the head's own fit: {l0} → {l}");
    for ((name, was), (_, now)) in before.iter().zip(flat(&lonep)) {
        assert_eq!(
            *was != now,
            name.starts_with(TOKEN_PREFIX),
            "{name} moved: {}",
            *was != now
        );
    }
    assert!(
        fit.step(&teacher, &tbatch.obs, &tt).is_err(),
        "a teacher has no head to fit"
    );

    // the checkpoint keeps the head
    let tmp = tempdir("token-head");
    save_model(tmp.path(), fitted.model(), fitted.params(), None).unwrap();
    let (m, _, meta) = load_model(tmp.path()).unwrap();
    assert!(meta.model.tactile_token);
    assert_eq!(
        max_abs_diff(
            &m.tactile_token(&batch.obs).unwrap().unwrap(),
            &fitted.model().tactile_token(&batch.obs).unwrap().unwrap()
        ),
        0.0
    );

    // who may have a head
    let err = with_tactile_token(&teacher, &tparams, 7)
        .unwrap_err()
        .to_string();
    assert!(err.contains("Teacher"), "{err}");
    let err = with_tactile_token(fitted.model(), fitted.params(), 7)
        .unwrap_err()
        .to_string();
    assert!(err.contains("with a head"), "{err}");
    let mut bad = teacher.config().clone();
    bad.tactile_token = true;
    let err = bad.validate().unwrap_err().to_string();
    assert!(err.contains("model.tactile_token"), "{err}");
}

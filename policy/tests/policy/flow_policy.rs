//! `FlowPolicy` and `HoldPolicy` behind the `Policy` trait.

use haptic_policy::*;

use crate::common::{random_obs, randomize_output_layer, tiny_cfg};

#[test]
fn chunks_have_the_right_shape_and_idle_arms_hold_still() {
    let cfg = tiny_cfg(PolicyKind::Student, ObsMode::Images);
    let (model, params) = FlowModel::init(&cfg, 3).unwrap();
    let mut policy = FlowPolicy::new(model, params, 0);
    assert_eq!(
        policy.inputs(),
        InputSpec {
            tactile: false,
            images: true,
            object_pose: false
        }
    );
    assert_eq!(policy.chunk_shape(), (4, 12));
    // jar (index 1) trains the right arm only: the left arm holds its joint state
    let mut obs = random_obs(&cfg, &mut SeededRng::new(1), cfg.task_index("jar").unwrap());
    obs.object_pose = None;
    obs.tactile = None;
    let chunk = policy.act(&obs).unwrap();
    assert_eq!(
        (chunk.chunk_len, chunk.action_dim, chunk.actions.len()),
        (4, 12, 48)
    );
    for step in chunk.steps() {
        assert_eq!(&step[..6], &obs.joint_state[..6]);
        assert!(step.iter().all(|v| v.is_finite()));
    }
    assert_eq!(chunk.step(3).unwrap().len(), 12);
    assert!(chunk.step(4).is_none());
    // a missing camera is an error naming it
    let mut no_top = obs.clone();
    no_top
        .images
        .as_mut()
        .unwrap()
        .retain(|f| f.camera != "top");
    let err = policy.act(&no_top).unwrap_err().to_string();
    assert!(err.contains("`top`"), "{err}");
}

#[test]
fn the_teacher_needs_touch_and_baseline_and_student_do_not() {
    let tcfg = tiny_cfg(PolicyKind::Teacher, ObsMode::State);
    let (model, params) = FlowModel::init(&tcfg, 3).unwrap();
    let mut teacher = FlowPolicy::new(model, params, 0);
    assert!(teacher.inputs().tactile && teacher.inputs().object_pose && !teacher.inputs().images);
    let mut obs = random_obs(&tcfg, &mut SeededRng::new(1), 0);
    assert!(teacher.act(&obs).is_ok());
    obs.tactile = None;
    let err = teacher.act(&obs).unwrap_err().to_string();
    assert!(err.contains("tactile"), "{err}");
    let bcfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let (model, params) = FlowModel::init(&bcfg, 3).unwrap();
    let mut baseline = FlowPolicy::new(model, params, 0);
    assert!(!baseline.inputs().tactile);
    assert!(baseline.act(&obs).is_ok());
    // a wrong-length joint state is named
    obs.joint_state.pop();
    let err = baseline.act(&obs).unwrap_err().to_string();
    assert!(err.contains("joint_state"), "{err}");
}

#[test]
fn hold_policy_repeats_the_joint_state() {
    let mut p = HoldPolicy {
        chunk_len: CHUNK_LEN,
        action_dim: BIMANUAL_DOF,
    };
    let q: Vec<f32> = (0..12).map(|i| i as f32).collect();
    let c = p.act(&Observation::from_joint_state(q.clone(), 0)).unwrap();
    assert_eq!(c.steps().count(), 50);
    assert!(c.steps().all(|s| s == q.as_slice()));
    assert!(
        p.act(&Observation::from_joint_state(vec![0.0; 6], 0))
            .is_err()
    );
    assert_eq!(p.inputs(), InputSpec::default());
}

#[test]
fn default_model_sizes_follow_the_paper_shapes() {
    let t = ModelConfig::so101(PolicyKind::Teacher, ObsMode::State);
    let (_m, p) = FlowModel::init(&t, 0).unwrap();
    assert_eq!(p.var("state_proj.weight").unwrap().dims(), &[32, 134]);
    // per-step tokens: each of the K = 50 steps' 12 values becomes one 64-wide token
    assert_eq!(p.var("velocity.input.weight").unwrap().dims(), &[64, 12]);
    assert_eq!(p.var("velocity.pos").unwrap().dims(), &[50, 64], "K = 50");
    // the paper-scale model keeps the 600-value chunk's width per token
    assert_eq!(p.var("velocity.output.weight").unwrap().dims(), &[12, 64]);
    let s = ModelConfig::so101(PolicyKind::Student, ObsMode::State);
    let (_m, ps) = FlowModel::init(&s, 0).unwrap();
    assert_eq!(ps.var("state_proj.weight").unwrap().dims(), &[32, 6]);
    assert!(p.num_params() > ps.num_params());
    assert_eq!(t.euler_steps, 10);
}

/// Real-time chunking: a chunk sampled to continue queued actions lands on them where
/// they are frozen, follows them less where their weight fades, and with no guidance
/// is `act`'s chunk bit for bit.
#[test]
fn a_guided_chunk_continues_the_queued_actions() {
    let mut cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    cfg.chunk_len = 8;
    let (model, params) = FlowModel::init(&cfg, 3).unwrap();
    // the output layer starts at zero; random weights make the velocity depend on x_t,
    // so the guidance's vector–Jacobian product goes through the network
    randomize_output_layer(&params, 9, 0.05);
    let mut policy = FlowPolicy::new(model, params, 5);
    let mut obs = random_obs(&cfg, &mut SeededRng::new(1), cfg.task_index("jar").unwrap());
    obs.tactile = None;
    obs.images = None;
    let free = policy.act(&obs).unwrap();
    // the queue: 6 steps of the right arm 10° (gripper 10 units) off the free chunk
    let queued: Vec<f32> = free.actions[..6 * 12]
        .iter()
        .enumerate()
        .map(|(i, v)| if i % 12 >= 6 { v + 10.0 } else { *v })
        .collect();
    let prefix = ChunkPrefix {
        actions: queued.clone(),
        action_dim: 12,
        delay: 2,
        max_guidance: rtc::MAX_GUIDANCE,
    };
    let off = |c: &ActionChunk, step: usize| -> f32 {
        (6..12)
            .map(|j| (c.actions[step * 12 + j] - queued[step * 12 + j]).abs())
            .fold(0.0, f32::max)
    };
    policy.reset();
    let guided = policy.act_continuing(&obs, &prefix).unwrap();
    for step in 0..2 {
        assert!((off(&free, step) - 10.0).abs() < 1e-3);
        assert!(
            off(&guided, step) < 1.0,
            "frozen step {step}: {}",
            off(&guided, step)
        );
    }
    // the weight fades over steps 2..6: the last queued step is followed least
    assert!(
        off(&guided, 5) > off(&guided, 2),
        "{} {}",
        off(&guided, 5),
        off(&guided, 2)
    );
    // the idle left arm is held as without guidance
    for step in guided.steps() {
        assert_eq!(&step[..6], &obs.joint_state[..6]);
    }
    // no guidance: act's chunk, bit for bit (same noise after the reset)
    policy.reset();
    let unguided = policy
        .act_continuing(
            &obs,
            &ChunkPrefix {
                max_guidance: 0.0,
                ..prefix.clone()
            },
        )
        .unwrap();
    assert_eq!(unguided, free);
    // a prefix of the wrong width is named
    policy.reset();
    let err = policy
        .act_continuing(
            &obs,
            &ChunkPrefix {
                action_dim: 6,
                ..prefix
            },
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("prefix.actions"), "{err}");
}

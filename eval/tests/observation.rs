//! The observation a policy gets in `eval` is the one it was trained on: an expert
//! egg episode is written as a dataset, then its recorded commands are replayed
//! through the closed loop by a policy that keeps what it is shown; at every chunk
//! start the observation must match the training sample of the same frame, key by
//! key and unit by unit (joint state in degrees and gripper units, environment state
//! with the object pose and the carton's lid, tactile maps in newtons, task index and
//! instruction).

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use haptic_eval::dataset::Dataset;
use haptic_eval::dataset::generate::{self, GenerateSpec, ScenarioCounts};
use haptic_eval::evaluate::{self, EvalConfig, LoopConfig, PolicyMaker, PolicySpec};
use haptic_eval::training::{ReadOptions, read_train_set};
use haptic_policy::{
    ActionChunk, BIMANUAL_DOF, ENV_STATE_DIM, InputSpec, ModelConfig, ObsMode, Observation, Policy,
    PolicyKind,
};

const K: usize = 50;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("haptic-obs-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Plays back a dataset's commands chunk by chunk and keeps every observation.
struct Replay {
    actions: Vec<[f32; BIMANUAL_DOF]>,
    next: usize,
    seen: Arc<Mutex<Vec<Observation>>>,
}

impl Policy for Replay {
    fn inputs(&self) -> InputSpec {
        InputSpec {
            tactile: true,
            images: false,
            object_pose: true,
        }
    }
    fn chunk_shape(&self) -> (usize, usize) {
        (K, BIMANUAL_DOF)
    }
    fn act(&mut self, obs: &Observation) -> haptic_policy::Result<ActionChunk> {
        self.seen.lock().unwrap().push(obs.clone());
        let n = self.actions.len();
        let actions = (0..K)
            .flat_map(|h| self.actions[(self.next + h).min(n - 1)])
            .collect();
        self.next += K;
        Ok(ActionChunk {
            chunk_len: K,
            action_dim: BIMANUAL_DOF,
            actions,
        })
    }
    fn reset(&mut self) {
        self.next = 0;
    }
}

#[test]
fn eval_observations_match_the_training_samples_of_the_same_frames() {
    let dir = tmp("egg");
    let data = dir.join("data");
    let seed = 11;
    let spec = GenerateSpec {
        scenarios: vec![ScenarioCounts {
            scenario: "egg".into(),
            success: 1,
            faulty: 0,
        }],
        seed,
        cameras: vec![],
        width: 64,
        height: 64,
        shard: None,
        exec_noise_deg: 0.0,
        grip_excursions: false,
    };
    generate::generate(
        &spec,
        &data,
        1,
        &AtomicBool::new(false),
        0,
        &mut |_, _, _| {},
    )
    .unwrap();
    let ds = Dataset::open(&data).unwrap();
    let meta = &ds.episodes()[0];
    let ep_seed = meta
        .outcome
        .as_ref()
        .expect("our dataset records outcomes")
        .seed;
    let names = &ds.info().features["observation.environment_state"].names;
    assert_eq!(
        names,
        &serde_json::json!(haptic_policy::ENV_STATE_NAMES),
        "info.json names the environment state's layout"
    );

    let cfg = ModelConfig::so101(PolicyKind::Teacher, ObsMode::State);
    let set = read_train_set(
        &[ds],
        &cfg,
        ReadOptions {
            tactile: true,
            rewards: false,
            stride: 1,
        },
    )
    .unwrap();
    let ep = &set.episodes[0];
    let seen = Arc::new(Mutex::new(vec![]));
    let (actions, seen2) = (ep.action.clone(), seen.clone());
    let maker = PolicyMaker::new(
        Some(cfg.tasks.iter().map(|t| t.name.clone()).collect()),
        Arc::new(move |_| {
            Ok(Box::new(Replay {
                actions: actions.clone(),
                next: 0,
                seen: seen2.clone(),
            }) as Box<dyn Policy>)
        }),
    );
    let rep = evaluate::run(&EvalConfig {
        policies: vec![PolicySpec::custom("replay", maker)],
        scenarios: vec!["egg".into()],
        trials: 1,
        seed: ep_seed,
        loop_cfg: LoopConfig::default(),
        jobs: 1,
        keep_records: false,
    })
    .unwrap();
    let seen = seen.lock().unwrap();
    assert!(
        seen.len() >= 3,
        "the replay asked for {} chunks ({:?})",
        seen.len(),
        rep.trials[0].reason
    );

    // The replayed commands pass LeRobot units → servo radians, the inverse of how
    // they were recorded, so the physics may differ from the recording by float
    // rounding (1e-7 relative); the first frame must match exactly, later ones to
    // well under anything a policy could tell apart (0.05°, 0.5 mm, 0.01 rad, 0.5 N).
    let mut lid_moved = false;
    for (i, obs) in seen.iter().enumerate() {
        let t = i * K;
        if t >= ep.state.len() {
            break;
        }
        let want = set.sample(&cfg, (0, t)).obs;
        assert_eq!(obs.task_index, want.task_index, "task index at frame {t}");
        assert_eq!(
            obs.instruction, want.instruction,
            "instruction at frame {t}"
        );
        let (q, wq) = (&obs.joint_state, &want.joint_state);
        let (e, we) = (
            obs.object_pose.as_ref().unwrap(),
            want.object_pose.as_ref().unwrap(),
        );
        assert_eq!((q.len(), e.len()), (12, ENV_STATE_DIM));
        assert_eq!((wq.len(), we.len()), (12, ENV_STATE_DIM));
        let (tac, wtac) = (obs.tactile.unwrap(), want.tactile.unwrap());
        if i == 0 {
            assert_eq!(q, wq, "joint state at frame 0");
            assert_eq!(e, we, "environment state at frame 0");
            assert_eq!(tac, wtac, "tactile maps at frame 0");
            continue;
        }
        for j in 0..12 {
            assert!(
                (q[j] - wq[j]).abs() < 0.05,
                "frame {t} joint {j}: {q:?} vs {wq:?}"
            );
        }
        for j in 0..ENV_STATE_DIM {
            let tol = if j == 14 { 0.01 } else { 5e-4 };
            assert!(
                (e[j] - we[j]).abs() < tol,
                "frame {t} env {j}: {e:?} vs {we:?}"
            );
        }
        let dmax = tac
            .iter()
            .flatten()
            .flatten()
            .zip(wtac.iter().flatten().flatten())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(dmax < 0.5, "frame {t}: tactile maps differ by {dmax} N");
        lid_moved |= we[14] > 0.5;
    }
    assert!(
        lid_moved,
        "the compared frames include the carton open (lid angle > 0.5 rad)"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

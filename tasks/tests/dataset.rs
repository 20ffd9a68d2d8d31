//! LeRobot v3 datasets from the expert: written, read back, resumed, sharded and
//! merged, byte for byte; and the tactile reward on them.

// tests: a failed unwrap is a failed test (the helpers below are not #[test] fns)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use haptic_dataset::plan::{GenerateSpec, ScenarioCounts};
use haptic_dataset::{Dataset, merge, rewards};
use haptic_reward::RewardConfig;
use haptic_tasks::generate;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("haptic-dataset-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn spec(scenario: &str, success: usize, faulty: usize, seed: u64) -> GenerateSpec {
    GenerateSpec {
        scenarios: vec![ScenarioCounts {
            scenario: scenario.into(),
            success,
            faulty,
        }],
        seed,
        cameras: vec![],
        width: 64,
        height: 64,
        shard: None,
        exec_noise_deg: 0.0,
        grip_excursions: false,
    }
}

fn run(spec: &GenerateSpec, out: &Path, jobs: usize) {
    let stop = AtomicBool::new(false);
    generate::generate(spec, out, jobs, &stop, 0, &mut |_, _, _| {}).unwrap();
}

/// Every data file of a dataset, by relative path, with its bytes.
fn data_files(root: &Path) -> Vec<(String, Vec<u8>)> {
    let ds = Dataset::open(root).unwrap();
    ds.episodes()
        .iter()
        .map(|m| {
            let p = ds.data_path(m);
            (
                p.strip_prefix(root).unwrap().display().to_string(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect()
}

#[test]
fn written_dataset_reads_back_with_declared_features_and_totals() {
    let out = tmp("readback");
    let mut s = spec("jar", 1, 1, 3);
    s.cameras = vec!["top".into(), "wrist_right".into()];
    run(&s, &out, 2);
    let ds = Dataset::open(&out).unwrap();
    let info = ds.info();
    assert_eq!(info.codebase_version, "v3.0");
    assert_eq!(info.total_episodes, 2);
    assert_eq!(info.total_tasks, 1);
    assert_eq!(info.features["observation.tactile"].shape, vec![2, 10, 10]);
    assert_eq!(info.features["observation.images.top"].dtype, "image");
    let mut frames = 0;
    for (i, m) in ds.episodes().iter().enumerate() {
        let ep = ds.episode(i, None).unwrap();
        assert_eq!(ep.len(), m.length);
        assert!(m.length > 100, "an expert episode lasts seconds at 30 Hz");
        assert_eq!(m.dataset_from_index, frames as i64);
        frames += m.length;
        let t = ep.numbers("observation.tactile").unwrap();
        assert_eq!(t.len(), m.length * 200);
        assert!(
            t.iter().all(|v| (0.0..=9.0).contains(v)),
            "readings stay in 0..9 N"
        );
        // the taxel loads sum to the solver's normal force on each pad, at every frame
        let load = ep.numbers("observation.tactile_load").unwrap();
        let force = ep.numbers("observation.tactile_force").unwrap();
        assert!(
            force.iter().cloned().fold(0.0, f64::max) > 5.0,
            "the grasp loads the pads"
        );
        for k in 0..m.length {
            for p in 0..2 {
                let sum: f64 = load[k * 200 + p * 100..k * 200 + p * 100 + 100]
                    .iter()
                    .sum();
                let f = force[k * 2 + p];
                assert!(
                    (sum - f).abs() <= 1e-3 * f.max(1.0),
                    "frame {k} pad {p}: {sum} vs {f}"
                );
            }
        }
        let idx = ep.numbers("index").unwrap();
        assert_eq!(idx[0] as i64, m.dataset_from_index);
        let state = ep.rows_f32("observation.state", 12).unwrap();
        assert!(
            state.iter().all(|r| (-1.0..=102.0).contains(&r[11])),
            "gripper in 0..100 (the fingers overshoot the open stop by ~1%)"
        );
        let top = ep.images("observation.images.top").unwrap();
        assert_eq!(top.len(), m.length);
        let (w, h, _) = haptic_dataset::encode::decode_png(&top[0]).unwrap();
        assert_eq!((w, h), (64, 64));
        let o = m.outcome.as_ref().unwrap();
        assert_eq!(o.scenario, "jar");
    }
    assert_eq!(info.total_frames, frames);
    assert_eq!(ds.tasks().len(), 1);
    let faulty: Vec<_> = ds
        .episodes()
        .iter()
        .map(|m| m.outcome.as_ref().unwrap().fault.clone())
        .collect();
    assert_eq!(faulty.iter().filter(|f| *f != "none").count(), 1);
    // stats.json covers every feature, shaped like it
    let stats: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("meta/stats.json")).unwrap()).unwrap();
    for (k, f) in &info.features {
        let st = &stats[k];
        assert!(st.is_object(), "stats for {k}");
        assert_eq!(st["count"][0].as_u64().unwrap() as usize, frames, "{k}");
        if f.shape == [2, 10, 10] {
            assert_eq!(st["max"].as_array().unwrap().len(), 2);
            assert_eq!(st["max"][0].as_array().unwrap().len(), 10);
        }
    }
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn same_seed_same_bytes_any_jobs_and_interrupted_runs_resume() {
    let s = spec("waffles", 2, 2, 11);
    let a = tmp("det-a");
    let b = tmp("det-b");
    run(&s, &a, 1);
    // b: stopped after two committed episodes, then resumed on two jobs
    let stop = AtomicBool::new(false);
    let mut n = 0;
    generate::generate(&s, &b, 1, &stop, 0, &mut |_, _, _| {
        n += 1;
        if n == 2 {
            stop.store(true, Ordering::Relaxed);
        }
    })
    .unwrap();
    let partial = Dataset::open(&b).unwrap();
    assert_eq!(
        partial.episodes().len(),
        2,
        "holds exactly the finished episodes"
    );
    assert_eq!(partial.info().total_episodes, 2);
    run(&s, &b, 2);
    assert_eq!(Dataset::open(&b).unwrap().episodes().len(), 4);
    assert_eq!(data_files(&a), data_files(&b), "byte-identical data files");
    assert_eq!(
        std::fs::read(a.join("meta/stats.json")).unwrap(),
        std::fs::read(b.join("meta/stats.json")).unwrap()
    );
    // a different plan in the same folder is refused, and nothing is lost
    let e = generate::generate(
        &spec("waffles", 3, 2, 11),
        &b,
        1,
        &stop,
        0,
        &mut |_, _, _| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("other arguments"), "{e}");
    assert_eq!(Dataset::open(&b).unwrap().episodes().len(), 4);
    std::fs::remove_dir_all(&a).ok();
    std::fs::remove_dir_all(&b).ok();
}

#[test]
fn shards_merge_into_the_unsharded_dataset() {
    let s = spec("jar", 3, 2, 5);
    let whole = tmp("whole");
    run(&s, &whole, 2);
    let mut parts = vec![];
    for i in 0..2 {
        let mut si = s.clone();
        si.shard = Some((i, 2));
        let p = tmp(&format!("shard{i}"));
        run(&si, &p, 1);
        parts.push(p);
    }
    let merged = tmp("merged");
    // shards in any order
    let n = merge::merge(&[&parts[1], &parts[0]], &merged).unwrap();
    assert_eq!(n, 5);
    assert_eq!(data_files(&whole), data_files(&merged));
    assert_eq!(
        std::fs::read(whole.join("meta/info.json")).unwrap(),
        std::fs::read(merged.join("meta/info.json")).unwrap()
    );
    // an incomplete set is refused
    let e = merge::merge(&[&parts[0]], &tmp("merged2"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("of the plan's"), "{e}");
    for p in parts.iter().chain([&whole, &merged]) {
        std::fs::remove_dir_all(p).ok();
    }
}

#[test]
fn pads_register_and_reward_separates_faults_in_each_task() {
    let out = tmp("reward");
    let s = GenerateSpec {
        scenarios: ["jar", "waffles", "egg"]
            .iter()
            .map(|t| ScenarioCounts {
                scenario: t.to_string(),
                success: 4,
                faulty: 4,
            })
            .collect(),
        ..spec("jar", 0, 0, 21)
    };
    run(&s, &out, 2);
    let ds = Dataset::open(&out).unwrap();
    // the pads see ordinary grasps: loaded pads register, on several taxels
    let touch = haptic_dataset::touch::measure(&ds, &RewardConfig::default()).unwrap();
    // (statistics write nothing into the dataset)
    assert!(!out.join("meta/rewards").exists());
    let r = rewards::reward_dataset(&ds, &RewardConfig::default()).unwrap();
    for (task, t) in &touch.tasks {
        let clean = &t.kinds["none"];
        assert!(clean.loaded_pad_frames > 100, "{task}: {clean:?}");
        assert!(clean.registered_share >= 0.9, "{task}: {clean:?}");
        assert!(clean.median_taxels >= 4.0, "{task}: {clean:?}");
        // the tactile-only reward ranks over-squeezes below clean grasps
        let a = t.auroc_r_step_clean_vs_over_squeeze.unwrap();
        assert!(a >= 0.9, "{task}: AUROC of R_step {a}");
        // the slip flag rarely fires on a clean grasp: on 2 of the paper dataset's 70
        // clean episodes a task (jar seeds 37 and 65), whose slip thresholds come from
        // those 70. Here they come from these four demonstrations alone, and on the
        // compliant jar two of the four are flagged: the CoP of its light 6 N grip
        // steps between wall plates. So this checks only that at most half are
        // flagged; the rate itself is measured on the paper dataset (`tactile stats`,
        // experiment 26)
        assert!(clean.slip_flag_share <= 0.5, "{task}: {clean:?}");
    }
    // ... and fires on the under-grip objects that slide out, the eggs included: they
    // sag out below the force-drop threshold, and leave the closed grip
    // (`slip_on_contact_loss`)
    for task in ["jar", "waffles", "egg"] {
        let under = &touch.tasks[task].kinds["under-grip"];
        assert!(under.slip_flag_share >= 0.5, "{task}: {under:?}");
    }
    for task in 0..3 {
        let rows: Vec<_> = r.episodes.iter().filter(|e| e.task_index == task).collect();
        let pos: Vec<f64> = rows
            .iter()
            .filter(|e| e.success)
            .map(|e| e.r_episode)
            .collect();
        let neg: Vec<f64> = rows
            .iter()
            .filter(|e| !e.success)
            .map(|e| e.r_episode)
            .collect();
        // (with LeRobot's 50 % gripper torque an over-squeezed jar may survive)
        if let Some(a) = haptic_dataset::touch::auroc(&pos, &neg) {
            assert!(a >= 0.95, "task {task}: AUROC {a}");
        }
    }
    // SA-RWFM tells a clean demonstration from a faulty one in every phase, the grasp
    // included: under 1% of the clean samples weigh as little as the faults' median (a
    // pad's first touch and a few thousandths of under-force no longer score like an
    // over-squeeze: `concentration_needs_load`, `scale_floor`; without them 35% of the
    // paper dataset's clean waffle samples did)
    // each episode's task, fault and outcome, looked up once
    let kind: std::collections::BTreeMap<i64, (i64, String, bool)> = r
        .episodes
        .iter()
        .zip(ds.episodes())
        .map(|(e, m)| {
            assert_eq!(e.episode_index, m.episode_index);
            let fault = m.outcome.as_ref().unwrap().fault.clone();
            (e.episode_index, (e.task_index, fault, e.success))
        })
        .collect();
    // A clean episode the reward itself flags as slipping (the slip flag above, on at
    // most half of them) has its chunks weighed as a slip's: the weighting follows the
    // reward. The separation is asserted for the clean episodes it does not flag.
    let flagged: std::collections::BTreeSet<i64> = r
        .steps
        .iter()
        .filter(|st| st.slip)
        .map(|st| st.episode_index)
        .collect();
    for task in 0..3 {
        let (mut clean, mut faulty): (Vec<f64>, Vec<f64>) = (vec![], vec![]);
        for st in &r.steps {
            let (t, fault, success) = &kind[&st.episode_index];
            if *t != task {
                continue;
            }
            match fault.as_str() {
                "none" if *success && flagged.contains(&st.episode_index) => {}
                "none" if *success => clean.push(st.weight),
                "none" => {}
                _ => faulty.push(st.weight),
            }
        }
        faulty.sort_by(f64::total_cmp);
        let median = faulty[faulty.len() / 2];
        let low = clean.iter().filter(|w| **w <= 1.1 * median).count() as f64;
        let share = low / clean.len() as f64;
        assert!(
            share < 0.01,
            "task {task}: {:.1}% of the clean samples weigh no more than the faults' median {median:.3}",
            100.0 * share
        );
    }
    // the tables read back with their row counts
    let t = rewards::read_reward_tables(&ds).unwrap();
    assert_eq!(t.steps.len(), ds.info().total_frames);
    assert_eq!(t.episodes.len(), 24);
    let mean_w: f64 = t.steps.iter().map(|s| s.4).sum::<f64>() / t.steps.len() as f64;
    assert!(
        (mean_w - 1.0).abs() < 1e-9,
        "weights renormalised to mean 1: {mean_w}"
    );
    let cal: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("meta/rewards/calibration.json")).unwrap())
            .unwrap();
    for k in [
        "scale",
        "f_min",
        "f_max",
        "p_max",
        "c_max",
        "delta",
        "c_op",
        "d_f",
        "lambda_high",
        "lambda_low",
        "lambda_peak",
        "lambda_conc",
        "lambda_asym",
        "lambda_slip",
        "r_step_scale",
        "r_succ",
        "r_drop",
        "r_damage",
        "r_risk",
        "gamma",
        "beta",
        "c_a",
        "alpha",
        "w_min",
        "w_max",
    ] {
        assert!(cal[k].is_number(), "calibration.json lacks {k}");
    }
    // a teacher's dataset-level tactile scale is the reward calibration's
    let set = haptic_training::read_train_set(
        std::slice::from_ref(&ds),
        &haptic_policy::ModelConfig::so101(
            haptic_policy::PolicyKind::Teacher,
            haptic_policy::ObsMode::State,
        ),
        haptic_training::ReadOptions {
            tactile: true,
            rewards: false,
            stride: 1,
        },
    )
    .unwrap();
    let p99 = f64::from(set.tactile_p99().unwrap());
    let scale = cal["scale"].as_f64().unwrap();
    assert!(
        (p99 - scale).abs() <= 1e-6 * scale,
        "p99 {p99} N against the calibration's {scale} N"
    );
    assert!(p99 < 9.0, "{p99}");
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn a_dataset_without_tactile_columns_is_refused_by_name() {
    use haptic_dataset::DatasetWriter;
    use haptic_dataset::encode::features;
    let out = tmp("notactile");
    let mut f = features(&[], 8, 8);
    f.remove("observation.tactile");
    DatasetWriter::create(&out, 30, f, None).unwrap();
    let ds = Dataset::open(&out).unwrap();
    let e = rewards::reward_dataset(&ds, &RewardConfig::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("observation.tactile") && e.contains("reward"),
        "{e}"
    );
    // a corrupt data file is named
    std::fs::write(out.join("meta/tasks.parquet"), b"not parquet").unwrap();
    let e = Dataset::open(&out).unwrap_err().to_string();
    assert!(e.contains("tasks.parquet"), "{e}");
    std::fs::remove_dir_all(&out).ok();
}

//! `--perturb` through `haptic_eval::run`: each trial's draw is the same for every
//! policy and for any number of jobs, goes into the trial's result and the reports,
//! and reaches the physics (a weak enough jar dents under the expert's grip; slick
//! enough pads let it slip out).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use haptic_eval::{EvalConfig, FailureKind, LoopConfig, Perturbation, PolicySpec, report};

fn config(perturb: &str, trials: usize, jobs: usize) -> EvalConfig {
    EvalConfig {
        policies: vec![
            PolicySpec::parse("a=expert").unwrap(),
            PolicySpec::parse("b=expert").unwrap(),
        ],
        scenarios: vec!["jar".into()],
        trials,
        seed: 11,
        loop_cfg: LoopConfig {
            perturb: Perturbation::parse(perturb).unwrap(),
            ..LoopConfig::default()
        },
        jobs,
        keep_records: false,
    }
}

#[test]
fn draws_are_paired_recorded_and_the_same_for_any_jobs() {
    let spec = "friction=0.9..1.1,mass=0.8..1.2,kp=0.9..1.1,latency_ms=0..20";
    let one = haptic_eval::run(&config(spec, 3, 1)).unwrap();
    let two = haptic_eval::run(&config(spec, 3, 2)).unwrap();
    assert_eq!(report::json(&one).unwrap(), report::json(&two).unwrap());
    let p = Perturbation::parse(spec).unwrap();
    for t in &one.trials {
        assert_eq!(
            t.perturbation,
            p.draw(t.seed),
            "{} trial {}",
            t.policy,
            t.trial
        );
        let names: Vec<&str> = t.perturbation.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["friction", "mass", "kp", "latency_ms"]);
    }
    // paired: policy b's trial i drew what policy a's did, and the seeds differ
    let (a, b): (Vec<_>, Vec<_>) = one.trials.iter().partition(|t| t.policy == "a");
    for (x, y) in a.iter().zip(&b) {
        assert_eq!((x.trial, &x.perturbation), (y.trial, &y.perturbation));
        // the expert is deterministic: the same draw, the same episode
        assert_eq!(x.qpos_hash, y.qpos_hash);
    }
    assert_ne!(a[0].perturbation, a[1].perturbation);
    let csv = report::trials_csv(&one).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.ends_with("perturb.friction,perturb.mass,perturb.kp,perturb.latency_ms"),
        "{header}"
    );
    assert!(report::markdown(&one).contains("physics perturbed per trial"));
    // and a perturbed trial is not the unperturbed one
    let plain = haptic_eval::run(&config("", 3, 1)).unwrap();
    assert!(plain.trials[0].perturbation.is_empty());
    assert_ne!(plain.trials[0].qpos_hash, one.trials[0].qpos_hash);
}

#[test]
fn perturbations_reach_the_physics() {
    // a jar at a tenth of its strength dents under the expert's 6 N grip
    let weak = haptic_eval::run(&config("strength=0.1", 2, 2)).unwrap();
    assert!(
        weak.trials
            .iter()
            .all(|t| t.failure == Some(FailureKind::Damage)),
        "{:?}",
        weak.trials.iter().map(|t| &t.reason).collect::<Vec<_>>()
    );
    // pads at a fifth of their friction (0.24) cannot hold it up
    let slick = haptic_eval::run(&config("friction=0.2", 2, 2)).unwrap();
    assert!(
        slick.trials.iter().all(|t| !t.success),
        "{:?}",
        slick.trials
    );
    let plain = haptic_eval::run(&config("", 2, 2)).unwrap();
    assert!(plain.trials.iter().all(|t| t.success));
}

#[test]
fn a_range_the_scenario_cannot_take_is_refused_before_any_trial() {
    // a jar whose gripper may use 80 % of the stall torque: 1.5x would pass it
    let dir = std::env::temp_dir().join(format!("haptic-perturb-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = haptic_tasks::scenario::scenarios_dir().join("jar.toml");
    let text = std::fs::read_to_string(src).unwrap();
    assert!(text.contains("gripper_torque_limit = 0.5"));
    let path = dir.join("strong-grip.toml");
    std::fs::write(
        &path,
        text.replace("gripper_torque_limit = 0.5", "gripper_torque_limit = 0.8"),
    )
    .unwrap();
    let mut cfg = config("torque=1.0..1.5", 1, 1);
    cfg.scenarios = vec!["jar".into(), path.to_string_lossy().into_owned()];
    let t0 = std::time::Instant::now();
    let e = haptic_eval::run(&cfg).unwrap_err().to_string();
    assert!(
        e.contains("--perturb `torque`") && e.contains("past the servo's stall torque"),
        "{e}"
    );
    // refused up front: no trial ran (one takes seconds)
    assert!(
        t0.elapsed() < std::time::Duration::from_secs(2),
        "{:?}",
        t0.elapsed()
    );
    // a strength the jar's wall model cannot take (its dent onset past 6 mm)
    cfg.scenarios = vec!["jar".into()];
    cfg.loop_cfg.perturb = Perturbation::parse("strength=1..20").unwrap();
    let e = haptic_eval::run(&cfg).unwrap_err().to_string();
    assert!(e.contains("upper end") && e.contains("onset_m"), "{e}");
    // the shipped jar takes the torque range (0.5 x 1.5 = 0.75)
    cfg.loop_cfg.perturb = Perturbation::parse("torque=1.0..1.5").unwrap();
    assert!(haptic_eval::run(&cfg).is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn camera_and_light_changes_move_the_pictures_not_the_physics() {
    use haptic_eval::perturb::Perturbation as P;
    use haptic_sim::Twin;
    use haptic_sim::camera::CameraRig;
    let spec = "camera_mm=5..15,camera_deg=1..3,fov_deg=-5..5,light=0.5..1.5";
    let seen = haptic_eval::run(&config(spec, 2, 2)).unwrap();
    let plain = haptic_eval::run(&config("", 2, 2)).unwrap();
    for (a, b) in seen.trials.iter().zip(&plain.trials) {
        // cameras and lights take no part in the physics: the same episode
        assert_eq!((a.qpos_hash, a.success), (b.qpos_hash, b.success));
        assert_eq!(a.perturbation.len(), 4);
    }
    // what a camera policy sees: another picture from every camera
    let jar = haptic_tasks::scenario::Scenario::resolve("jar").unwrap();
    let p = P::parse(spec).unwrap();
    let render = |s: &haptic_tasks::scenario::Scenario, camera: &str| {
        let mut twin = Twin::new(&s.scene_spec()).unwrap();
        let mut rig = CameraRig::new(&twin, 64, 48).unwrap();
        rig.render(&mut twin, camera).unwrap()
    };
    let (moved, _) = P::apply(&p.draw(11), &jar, 11).unwrap();
    let (again, _) = P::apply(&p.draw(11), &jar, 11).unwrap();
    for camera in ["top", "wrist_right"] {
        let before = render(&jar, camera);
        let after = render(&moved, camera);
        let mask = before.diff_mask(&after, 20).unwrap();
        let changed = mask.iter().filter(|m| **m).count() as f64 / mask.len() as f64;
        assert!(
            changed > 0.05,
            "{camera}: {:.1}% of pixels changed",
            100.0 * changed
        );
        assert_eq!(
            after.rgb,
            render(&again, camera).rgb,
            "{camera}: the same seed, the same picture"
        );
    }
    for (bad, want) in [
        ("camera_mm=0..200", "outside what the physics accepts"),
        ("fov_deg=-40..0", "outside what the physics accepts"),
        ("light=0..1", "outside what the physics accepts"),
    ] {
        let e = P::parse(bad).unwrap_err().to_string();
        assert!(e.contains(want), "{bad}: {e}");
    }
}

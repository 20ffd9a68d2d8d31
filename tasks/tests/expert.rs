//! The scripted expert on the three tasks, seeds 0-19: clean episodes succeed, faulty
//! ones fail the way their fault says, and an episode is the same bit for bit however
//! it is scheduled.

// tests: a failed unwrap is a failed test (the helpers below are not #[test] fns)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use haptic_dataset::record::{EpisodeRecord, Outcome};

use haptic_tasks::episode::RecordOptions;
use haptic_tasks::expert::{ExecNoiseSpec, Fault, run_expert, run_expert_perturbed};
use haptic_tasks::scenario::Scenario;

const TASKS: [&str; 3] = ["jar", "waffles", "egg"];

fn outcomes(task: &str, fault: Fault) -> Vec<Outcome> {
    let s = Scenario::resolve(task).unwrap();
    (0..20)
        .map(|seed| run_expert(&s, seed, fault).unwrap())
        .collect()
}

#[test]
fn expert_succeeds_on_at_least_19_of_20_seeds_per_task() {
    for task in TASKS {
        let o = outcomes(task, Fault::None);
        let ok = o.iter().filter(|o| o.success).count();
        let fails: Vec<_> = o
            .iter()
            .filter(|o| !o.success)
            .map(|o| (o.seed, o.reason.clone()))
            .collect();
        assert!(ok >= 19, "{task}: {ok}/20 succeed; failures {fails:?}");
        for o in &o {
            assert_eq!(
                o.damage_trace.len(),
                o.steps,
                "one damage value per control step"
            );
            assert!(o.damage_trace.iter().all(|d| (0.0..=1.0).contains(d)));
        }
    }
}

#[test]
fn over_squeeze_presses_to_the_torque_limit_and_damages_the_jar_and_the_waffles() {
    // LeRobot's 50 % gripper torque: at most 29.4 N a pad. That cracks the waffles
    // (10-20 N) and dents the jar's wall past 1 mm (14-20 N) every time, but breaks only
    // the weakest eggs (27-45 N)
    for task in TASKS {
        let o = outcomes(task, Fault::OverSqueeze);
        assert!(
            o.iter().all(|o| o.peak_force_n > 25.0),
            "{task}: an over-squeeze stayed gentle: {:?}",
            o.iter().map(|o| o.peak_force_n).collect::<Vec<_>>()
        );
        assert!(
            o.iter().all(|o| !(o.damage && o.success)),
            "{task}: a damaged episode was labelled success"
        );
        // the damage trace rises to 1 for the broken ones
        assert!(
            o.iter()
                .filter(|o| o.damage)
                .all(|o| o.damage_trace.iter().any(|d| *d >= 1.0))
        );
        if task != "egg" {
            let damaged = o.iter().filter(|o| o.damage).count();
            assert!(damaged >= 18, "{task}: only {damaged}/20 damaged");
            assert!(
                o.iter().all(|o| !o.success),
                "{task}: a crushed or dented object succeeded"
            );
        }
    }
}

#[test]
fn under_grip_slips_or_drops_and_is_never_a_success() {
    for task in TASKS {
        let o = outcomes(task, Fault::UnderGrip);
        let lost = o.iter().filter(|o| o.slip || o.drop).count();
        assert!(lost >= 18, "{task}: only {lost}/20 slipped or dropped");
        // the earlier failure names the episode: a jar dented as the fingers drag it
        // after it slipped out failed by the slip
        let named = o
            .iter()
            .filter(|o| o.reason.starts_with("dropped") || o.reason.starts_with("slipped"))
            .count();
        assert!(
            named >= 18,
            "{task}: {named}/20 named by their slip or drop: {:?}",
            o.iter().map(|o| &o.reason).collect::<Vec<_>>()
        );
        assert!(
            o.iter().all(|o| !o.success),
            "{task}: a faulty episode was labelled success"
        );
    }
}

#[test]
fn mixed_faults_alternate_by_seed() {
    let s = Scenario::resolve("waffles").unwrap();
    let even = run_expert(&s, 4, Fault::Mix).unwrap();
    let odd = run_expert(&s, 5, Fault::Mix).unwrap();
    assert!(even.damage && !even.success, "{even:?}");
    assert!((odd.slip || odd.drop) && !odd.success, "{odd:?}");
}

#[test]
fn same_seed_same_trajectory_sequentially_and_across_threads() {
    let s = Scenario::resolve("jar").unwrap();
    let a = run_expert(&s, 7, Fault::None).unwrap();
    let b = run_expert(&s, 7, Fault::None).unwrap();
    assert_eq!(a.qpos_hash, b.qpos_hash);
    assert_eq!(a, b);
    // two episodes at once on two threads give the same digests as one at a time
    let (s1, s2) = (s.clone(), s.clone());
    let t1 = std::thread::spawn(move || run_expert(&s1, 7, Fault::None).unwrap());
    let t2 = std::thread::spawn(move || run_expert(&s2, 8, Fault::None).unwrap());
    let (c, d) = (t1.join().unwrap(), t2.join().unwrap());
    assert_eq!(c.qpos_hash, a.qpos_hash);
    assert_eq!(
        d.qpos_hash,
        run_expert(&s, 8, Fault::None).unwrap().qpos_hash
    );
    assert_ne!(a.qpos_hash, d.qpos_hash, "different seeds must differ");
}

/// A clean, recorded expert episode of `task` for `seed` with `noise`.
fn recorded(task: &str, seed: u64, noise: ExecNoiseSpec) -> (Outcome, EpisodeRecord) {
    let s = Scenario::resolve(task).unwrap();
    run_expert_perturbed(
        &s,
        seed,
        Fault::None,
        Some(RecordOptions::default()),
        None,
        noise,
    )
    .unwrap()
}

/// Execution noise (DART): during the reach the servos are sent the expert's targets
/// plus the noise, the record keeps the expert's targets. So the recorded actions of
/// the reach are the noiseless run's bit for bit while the arm's joint states stray
/// from them by about the noise; from the approach on the noise is off, and the
/// episode still succeeds; and a noisy episode is the same on every run.
#[test]
fn execution_noise_moves_the_arm_but_not_the_recorded_commands() {
    let run = |sigma_deg: f64| {
        recorded(
            "jar",
            3,
            ExecNoiseSpec {
                sigma_deg,
                ..ExecNoiseSpec::OFF
            },
        )
    };
    let (plain_outcome, plain) = run(0.0);
    let (noisy_outcome, noisy) = run(2.0);
    assert!(
        plain_outcome.success && noisy_outcome.success,
        "{noisy_outcome:?}"
    );
    let approach = noisy
        .events
        .iter()
        .find(|e| e.kind == "phase" && e.detail == "approach")
        .expect("an approach phase")
        .frame;
    assert!(approach > 30, "the reach lasts over a second: {approach}");
    // right arm joints 0..5 are columns 6..11 (degrees)
    let mut dev_sq = 0.0;
    let mut n = 0.0;
    for t in 0..approach {
        let (p, q) = (&plain.frames[t], &noisy.frames[t]);
        assert_eq!(
            p.action, q.action,
            "frame {t}: the recorded command changed"
        );
        for j in 6..11 {
            dev_sq += f64::from(q.state[j] - p.state[j]).powi(2);
            n += 1.0;
        }
    }
    let rms = (dev_sq / n).sqrt();
    // the offsets are 2 degrees RMS while on; the reach's first frames start from
    // the same pose and the noise fades out at its end, so somewhat less
    assert!(
        (0.5..2.5).contains(&rms),
        "joint states strayed {rms:.2} deg RMS from the noiseless run's in the reach"
    );
    let (again_outcome, again) = run(2.0);
    assert_eq!(again_outcome.qpos_hash, noisy_outcome.qpos_hash);
    assert_eq!(again.frames.len(), noisy.frames.len());
}

/// Grip excursions: while carrying, the servo is sent a tighter grip than the expert
/// commands, up to 1.5-3 times its grip force (at most 70% of the damaging load), and
/// eased back. The record keeps the expert's steady command (looser than the measured
/// gripper while the excursion lasts), the pads carry clearly more than in the plain
/// run, and nothing breaks: the waffles' rigid pack is the tight case.
#[test]
fn grip_excursions_load_the_pads_but_not_the_recorded_commands() {
    for task in ["jar", "waffles"] {
        let run = |grip_excursions: bool| {
            recorded(
                task,
                4,
                ExecNoiseSpec {
                    grip_excursions,
                    ..ExecNoiseSpec::OFF
                },
            )
        };
        // frames from the carry's start to the release's
        let carry = |r: &EpisodeRecord| {
            let at = |name: &str| {
                r.events
                    .iter()
                    .find(|e| e.kind == "phase" && e.detail == name)
                    .unwrap_or_else(|| panic!("{task}: no {name} phase"))
                    .frame
            };
            at("carry")..at("release")
        };
        let (plain_outcome, plain) = run(false);
        let (outcome, rec) = run(true);
        assert!(plain_outcome.success, "{task}: {plain_outcome:?}");
        assert!(outcome.success && !outcome.damage, "{task}: {outcome:?}");
        let peak = |r: &EpisodeRecord| {
            r.frames[carry(r)]
                .iter()
                .map(|f| 0.5 * (f.pad_force[0] + f.pad_force[1]))
                .fold(0.0f32, f32::max)
        };
        let (p0, p1) = (peak(&plain), peak(&rec));
        assert!(
            p1 > 1.3 * p0,
            "{task}: carry peak {p1:.1} N against {p0:.1} N without"
        );
        // right gripper: column 11 (0..100); in a regulated hold the command leads
        // the measured gripper by a tenth of a unit; while the excursion squeezes the
        // servo is a good part of a unit tighter (the waffles' rigid pack: 0.9)
        let lead = |r: &EpisodeRecord| {
            r.frames[carry(r)]
                .iter()
                .map(|f| f.action[11] - f.state[11])
                .fold(f32::MIN, f32::max)
        };
        let (l0, l1) = (lead(&plain), lead(&rec));
        assert!(
            l0 < 0.3 && l1 > l0 + 0.5,
            "{task}: command lead {l0:.2} / {l1:.2} units"
        );
    }
}

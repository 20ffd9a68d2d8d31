//! The scripted expert on the three tasks, seeds 0-19: clean episodes succeed, faulty
//! ones fail the way their fault says, and an episode is the same bit for bit however
//! it is scheduled.

use haptic_eval::expert::{Fault, run_expert};
use haptic_eval::scenario::Scenario;

const TASKS: [&str; 3] = ["jar", "waffles", "egg"];

fn outcomes(task: &str, fault: Fault) -> Vec<haptic_eval::episode::Outcome> {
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
fn over_squeeze_presses_to_the_torque_limit_and_breaks_the_waffles() {
    // LeRobot's 50 % gripper torque: at most 29.4 N a pad. That cracks the waffles
    // (10-20 N) every time, but only the weakest eggs (27-45 N) and no jar (a dent of
    // 0.2-0.5 mm past its 20-30 N yield, under the 1 mm tolerance)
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
        if task == "waffles" {
            let damaged = o.iter().filter(|o| o.damage).count();
            assert!(damaged >= 18, "{task}: only {damaged}/20 damaged");
            assert!(
                o.iter().all(|o| !o.success),
                "{task}: a crushed pack succeeded"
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

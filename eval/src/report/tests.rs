//! The CSV files' bytes, pinned: the expected strings were rendered by the
//! hand-written writers these replaced, for a report with several policies and
//! tasks (a missing cell), every failure kind, labels and reasons with commas,
//! quotes and line breaks, rates that round, and rewards and round trips present
//! and absent.

use super::*;
use crate::{Cell, PolicyMean, RoundTrip, Settings, Timing, TrialResult};

fn cell(policy: &str, task: &str, rate: f64) -> Cell {
    Cell {
        policy: policy.into(),
        task: task.into(),
        successes: 0,
        trials: 0,
        rate,
        wilson_lo: 0.0,
        wilson_hi: 0.0,
        failures: vec![],
        mean_peak_force_n: 0.0,
        mean_reward: None,
    }
}

#[allow(clippy::too_many_arguments)]
fn trial(
    policy: &str,
    task: &str,
    trial: usize,
    failure: Option<FailureKind>,
    reason: &str,
    peak_force_n: f64,
    reward: Option<f64>,
    qpos_hash: u64,
    round_trip_ms: Option<RoundTrip>,
) -> TrialResult {
    TrialResult {
        policy: policy.into(),
        task: task.into(),
        trial,
        seed: 1000 + trial as u64,
        success: failure.is_none(),
        failure,
        reason: reason.into(),
        peak_force_n,
        steps: 150 + 7 * trial,
        chunks: trial,
        clamped: 2 * trial,
        reward,
        qpos_hash,
        round_trip_ms,
        perturbation: vec![],
    }
}

const EXPERT: &str = "expert";
const COMMA: &str = "tactile, v2";
const QUOTE: &str = "say \"hi\"";

fn report(latency_ms: f64) -> EvalReport {
    let rt = |mean_ms, max_ms| {
        Some(RoundTrip {
            requests: 4,
            mean_ms,
            max_ms,
            simulated_ms: latency_ms,
        })
    };
    EvalReport {
        settings: Settings {
            trials: 3,
            seed: 1000,
            loop_cfg: LoopConfig {
                latency_ms,
                ..LoopConfig::default()
            },
            reward_calibration: "calibrated".into(),
        },
        tasks: vec!["jar".into(), "waffles".into(), "egg".into()],
        policies: vec![EXPERT.into(), COMMA.into(), QUOTE.into()],
        cells: vec![
            cell(EXPERT, "jar", 1.0),
            cell(EXPERT, "waffles", 0.95),
            cell(EXPERT, "egg", 0.85),
            cell(COMMA, "jar", 2.0 / 3.0),
            cell(COMMA, "waffles", 0.125),
            cell(QUOTE, "jar", 0.0),
            cell(QUOTE, "waffles", 0.005),
            cell(QUOTE, "egg", 1.0 / 3.0),
        ],
        means: vec![
            PolicyMean {
                policy: EXPERT.into(),
                rate: 2.8 / 3.0,
            },
            PolicyMean {
                policy: COMMA.into(),
                rate: 0.3958333333333333,
            },
            PolicyMean {
                policy: QUOTE.into(),
                rate: 0.11277777777777778,
            },
        ],
        paired: vec![],
        trials: vec![
            trial(
                EXPERT,
                "jar",
                0,
                None,
                "placed intact",
                12.34567,
                Some(0.1234567),
                0xabc,
                None,
            ),
            trial(
                EXPERT,
                "waffles",
                1,
                Some(FailureKind::Damage),
                "crushed: 41.2 N > 40 N, \"cracked\"",
                41.23456789,
                Some(-1.5),
                u64::MAX,
                None,
            ),
            trial(
                COMMA,
                "jar",
                0,
                Some(FailureKind::Drop),
                "dropped before release",
                0.00005,
                Some(0.0000004),
                1,
                rt(12.3456, 20.0),
            ),
            trial(
                COMMA,
                "waffles",
                1,
                Some(FailureKind::Slip),
                "slipped in the grasp",
                7.0,
                None,
                0x0123_4567_89ab_cdef,
                rt(0.0005, 0.0015),
            ),
            trial(
                QUOTE,
                "jar",
                0,
                Some(FailureKind::Misplaced),
                "misplaced: ended at (0.123, -0.456), target (0.300, 0.000) +- (0.050, 0.050)",
                3.25,
                Some(2.0),
                0,
                None,
            ),
            trial(
                QUOTE,
                "waffles",
                1,
                Some(FailureKind::Timeout),
                "timeout: the carton was not opened",
                f64::NAN,
                None,
                42,
                None,
            ),
            trial(
                QUOTE,
                "egg",
                2,
                Some(FailureKind::InvalidAction),
                "invalid action: left_gripper = NaN is outside its range [0.0, 100.0] by more than 25% of its span",
                0.0,
                None,
                7,
                None,
            ),
            trial(
                QUOTE,
                "egg",
                3,
                Some(FailureKind::Unstable),
                "unstable: simulation unstable at t = 1.2 s",
                99.99995,
                Some(1e-7),
                8,
                None,
            ),
            trial(
                QUOTE,
                "egg",
                4,
                Some(FailureKind::PolicyError),
                "policy_error: server_error: Traceback:\nline \"two\"\r\nthree",
                1.0,
                None,
                9,
                rt(5001.25, 5002.0),
            ),
        ],
        notes: vec!["a note, with a comma and a \"quote\"".into()],
        timing: Timing::default(),
        records: vec![],
    }
}

#[test]
fn table_csv_bytes() {
    let want = concat!(
        "model,jar,waffles,egg,mean\n",
        "expert,100.00,95.00,85.00,93.33\n",
        "\"tactile, v2\",66.67,12.50,,39.58\n",
        "\"say \"\"hi\"\"\",0.00,0.50,33.33,11.28\n",
    );
    assert_eq!(table_csv(&report(33.3)).unwrap(), want);
}

#[test]
fn trials_csv_bytes() {
    let want = concat!(
        "policy,task,trial,seed,success,failure,reason,peak_force_n,steps,chunks,clamped,reward,qpos_hash,latency_ms,round_trip_mean_ms,round_trip_max_ms\n",
        "expert,jar,0,1000,true,,placed intact,12.3457,150,0,0,0.123457,0000000000000abc,33.3,,\n",
        "expert,waffles,1,1001,false,damage,\"crushed: 41.2 N > 40 N, \"\"cracked\"\"\",41.2346,157,1,2,-1.500000,ffffffffffffffff,33.3,,\n",
        "\"tactile, v2\",jar,0,1000,false,drop,dropped before release,0.0001,150,0,0,0.000000,0000000000000001,33.3,12.346,20.000\n",
        "\"tactile, v2\",waffles,1,1001,false,slip,slipped in the grasp,7.0000,157,1,2,,0123456789abcdef,33.3,0.001,0.002\n",
        "\"say \"\"hi\"\"\",jar,0,1000,false,misplaced,\"misplaced: ended at (0.123, -0.456), target (0.300, 0.000) +- (0.050, 0.050)\",3.2500,150,0,0,2.000000,0000000000000000,33.3,,\n",
        "\"say \"\"hi\"\"\",waffles,1,1001,false,timeout,timeout: the carton was not opened,NaN,157,1,2,,000000000000002a,33.3,,\n",
        "\"say \"\"hi\"\"\",egg,2,1002,false,invalid_action,\"invalid action: left_gripper = NaN is outside its range [0.0, 100.0] by more than 25% of its span\",0.0000,164,2,4,,0000000000000007,33.3,,\n",
        "\"say \"\"hi\"\"\",egg,3,1003,false,unstable,unstable: simulation unstable at t = 1.2 s,99.9999,171,3,6,0.000000,0000000000000008,33.3,,\n",
        "\"say \"\"hi\"\"\",egg,4,1004,false,policy_error,\"policy_error: server_error: Traceback:\nline \"\"two\"\"\r\nthree\",1.0000,178,4,8,,0000000000000009,33.3,5001.250,5002.000\n",
    );
    assert_eq!(trials_csv(&report(33.3)).unwrap(), want);
}

#[test]
fn trials_csv_bytes_without_trials_or_latency() {
    let header = "policy,task,trial,seed,success,failure,reason,peak_force_n,steps,chunks,clamped,reward,qpos_hash,latency_ms,round_trip_mean_ms,round_trip_max_ms\n";
    let mut r = report(0.0);
    let last = r.trials.pop();
    r.trials = last.into_iter().collect();
    let row = "\"say \"\"hi\"\"\",egg,4,1004,false,policy_error,\"policy_error: server_error: Traceback:\nline \"\"two\"\"\r\nthree\",1.0000,178,4,8,,0000000000000009,0,5001.250,5002.000\n";
    assert_eq!(trials_csv(&r).unwrap(), format!("{header}{row}"));
    r.trials.clear();
    assert_eq!(trials_csv(&r).unwrap(), header);
}

/// Where the hand-written writer's file was not CSV, the csv crate's is: a lone
/// carriage return is quoted (it was left bare, and readers end the record there)
/// and so is a task name that needs it in the table's header (it was never
/// quoted). Every field reads back as written.
#[test]
fn csv_quotes_what_readers_would_split() {
    let mut r = report(0.0);
    r.trials.truncate(1);
    r.trials[0].reason = "one\rtwo".into();
    r.tasks[0] = "jar, big".into();
    let trials = trials_csv(&r).unwrap();
    assert!(trials.contains(",\"one\rtwo\","), "{trials:?}");
    let table = table_csv(&r).unwrap();
    assert!(
        table.starts_with("model,\"jar, big\",waffles,egg,mean\n"),
        "{table:?}"
    );
    let mut rows = csv::Reader::from_reader(trials.as_bytes());
    let row = rows.records().next().unwrap().unwrap();
    assert_eq!(row.len(), TRIALS_COLUMNS.len());
    assert_eq!(&row[0], "expert");
    assert_eq!(&row[6], "one\rtwo");
    let mut rows = csv::Reader::from_reader(table.as_bytes());
    assert_eq!(&rows.headers().unwrap()[1], "jar, big");
    let policies: Vec<String> = rows.records().map(|x| x.unwrap()[0].to_string()).collect();
    assert_eq!(policies, [EXPERT, COMMA, QUOTE]);
}

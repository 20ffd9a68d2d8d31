//! `reproduce --scale tiny`: the paper's whole pipeline end to end (dataset, rewards,
//! baseline, teacher, student, sync and async evaluation), writing every report file:
//! run in process through the library (`haptic_twin::reproduce`), then its models and
//! dataset serve the command line's tests of `train`, `distill` and `eval`.

// tests: a failed unwrap is a failed test (the helpers below are not #[test] fns)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;
use std::sync::Mutex;

use haptic_twin::reproduce::{self, Progress, ReproduceOptions};

/// Records what a run reports: its stages, and the work units of each.
#[derive(Default)]
struct Recorder {
    stages: Mutex<Vec<String>>,
    units: Mutex<Vec<String>>,
}

impl Progress for Recorder {
    fn stage(&self, text: &str) {
        self.stages.lock().unwrap().push(text.to_string());
    }

    fn advance(&self, done: u64, total: u64, unit: &str, _: &str) {
        assert!(done <= total, "{done} of {total} {unit}");
        let mut units = self.units.lock().unwrap();
        if units.last().is_none_or(|u| u != unit) {
            units.push(unit.to_string());
        }
    }
}

/// The pipeline as a library call (the command line's tests follow below).
#[test]
fn reproduce_tiny_writes_every_report() {
    let out = std::env::temp_dir().join(format!("haptic-twin-reproduce-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let progress = Recorder::default();
    let done = reproduce::run(
        &ReproduceOptions {
            out: out.clone(),
            scale: "tiny".into(),
            seed: 0,
            jobs: None,
            latency_ms: 100.0,
            rtc: false,
            chunk_threshold: 0.5,
        },
        &progress,
    )
    .unwrap();
    // every stage reported, in the data path's order
    let stages = progress.stages.lock().unwrap().join("\n");
    let order = [
        "generating",
        "reward",
        "baseline",
        "teacher",
        "distilling",
        "evaluating baseline, teacher, student (sync",
        "evaluating baseline, teacher, student (async",
        "done: ",
    ];
    let at: Vec<usize> = order
        .iter()
        .map(|s| {
            stages
                .find(s)
                .unwrap_or_else(|| panic!("no stage `{s}`:\n{stages}"))
        })
        .collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "{stages}");
    let units = progress.units.lock().unwrap().clone();
    for u in ["episodes", "steps", "trials"] {
        assert!(units.iter().any(|x| x == u), "{units:?}");
    }
    assert_eq!(
        done.markdown,
        std::fs::read_to_string(out.join("reproduce.md")).unwrap()
    );
    assert!(done.wall_s > 0.0);
    for f in [
        "reproduce.md",
        "reproduce.json",
        "dataset/meta/info.json",
        "dataset/meta/rewards/steps.parquet",
        "models/baseline.safetensors",
        "models/teacher.safetensors",
        "models/student.safetensors",
        "models/student.targets.safetensors",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    for mode in ["sync", "async"] {
        for f in [
            "report.md",
            "report.json",
            "table.csv",
            "trials.csv",
            "junit.xml",
            "success_rate.png",
        ] {
            let p = out.join(format!("eval-{mode}")).join(f);
            assert!(
                p.is_file() && std::fs::metadata(&p).unwrap().len() > 0,
                "missing {}",
                p.display()
            );
        }
    }
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("reproduce.json")).unwrap()).unwrap();
    // the models' last bits depend on gemm's kernel: the report names this build's
    assert_eq!(j["matmul_kernel"], haptic_policy::matmul_kernel(), "{j}");
    assert_eq!(j["ablation"].as_array().unwrap().len(), 4);
    assert_eq!(j["ablation"][3]["paper_mean_pct"], 86.7);
    let tau = j["kendall_tau_b"].as_f64().unwrap();
    assert!((-1.0..=1.0).contains(&tau));
    // τ-b's spread under chance: ours is drawn around the measured value, and the
    // paper's own table (its cells fixed, whatever ours scored) agrees with itself at
    // the 0.6 in well under every rerun
    let spread = &j["kendall_tau_b_spread"];
    assert_eq!(spread["measured"].as_f64(), Some(tau), "{spread}");
    let (lo, hi) = (
        spread["lo"].as_f64().unwrap(),
        spread["hi"].as_f64().unwrap(),
    );
    assert!(-1.0 <= lo && lo <= hi && hi <= 1.0, "{spread}");
    let paper = &j["paper_self_agreement"];
    assert_eq!(paper["measured"], 1.0, "{paper}");
    let share = paper["share_at_least"].as_f64().unwrap();
    assert!((0.55..0.66).contains(&share), "{paper}");
    // every policy met 2 trials on each of the three tasks, in both modes
    for row in j["ablation"].as_array().unwrap() {
        assert_eq!(row["ours"].as_array().unwrap().len(), 3, "{row}");
        for cell in row["ours"].as_array().unwrap() {
            assert_eq!(cell[1], 2, "{row}");
        }
    }
    let md = std::fs::read_to_string(out.join("reproduce.md")).unwrap();
    assert!(
        md.contains("Kendall") && md.contains("w/ TD, async") && md.contains("Chance alone"),
        "{md}"
    );
    // the ablation as a picture beside the table (four groups of two bars, each
    // group as wide as its label, the title no wider than the plot)
    assert!(md.contains("](ablation.png)"), "{md}");
    let png = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(out.join("ablation.png")).unwrap(),
    ))
    .read_info()
    .unwrap();
    let (w, h) = (png.info().width, png.info().height);
    assert!(w > 4 * 150 && w < 900 && h > 320, "{w} x {h}");
    // reproduce's student predicts the teacher's tactile token, fitted on its own
    // (no Stage 3), and the report says how well
    let student: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("models/student.json")).unwrap()).unwrap();
    assert_eq!(student["model"]["tactile_token"], true, "{student}");
    // with no Stage 3 steps the teacher's chunks are sampled only for the held-out
    // samples its chunk error is measured on
    let d = &j["distill"];
    let (rows, samples) = (
        d["targets"].as_u64().unwrap(),
        d["samples"].as_u64().unwrap(),
    );
    assert!(0 < rows && rows < samples, "{d}");
    assert!(
        d["val_mse_vs_teacher_after"]
            .as_f64()
            .is_some_and(f64::is_finite),
        "{d}"
    );
    let r2 = j["distill"]["val_token_after"]["r2"].as_f64();
    assert!(
        r2.is_some_and(|r| r.is_finite() && r <= 1.0),
        "{}",
        j["distill"]
    );
    // the default teacher weights its samples by the reward without taking it as a
    // condition
    let teacher: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("models/teacher.json")).unwrap()).unwrap();
    assert!(
        teacher["model"].get("reward_condition").is_none(),
        "{teacher}"
    );
    // the teacher's learning rate decays over the scale's teacher_decay_steps
    assert!(
        teacher["train"]["config"]["optimizer"]["decay_steps"]
            .as_u64()
            .is_some_and(|d| d > 0),
        "{teacher}"
    );
    // by default the teacher divides its maps by the sensor's 9 N saturation
    assert_eq!(
        teacher["model"]["norm"]["tactile_scale_n"].as_f64(),
        Some(9.0),
        "{teacher}"
    );
    train_snapshots_noise_and_curves(&out);
    reward_condition(&out);
    tactile_scale_and_weight_floor(&out);
    tactile_gain(&out);
    anchored_lr_scale(&out);
    compand_grippers(&out);
    student_from_the_baseline(&out);
    tactile_token(&out);
    another_sensor(&out);
    real_time_chunking(&out);
    reproduce_async_settings(&out);
    std::fs::remove_dir_all(&out).ok();
}

/// A 2-step teacher from the tiny run's baseline and dataset, written to
/// `out/dir/t.safetensors`, with `args` added (batch 4 unless they set one).
fn train_teacher(out: &std::path::Path, dir: &str, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_haptic-twin"))
        .args(["train", "--kind", "teacher", "--steps", "2"])
        .args(
            (!args.contains(&"--batch"))
                .then_some(["--batch", "4"])
                .into_iter()
                .flatten(),
        )
        .args(args)
        .arg("--baseline")
        .arg(out.join("models/baseline.safetensors"))
        .arg("--dataset")
        .arg(out.join("dataset"))
        .arg("--out")
        .arg(out.join(dir).join("t.safetensors"))
        .output()
        .unwrap()
}

/// `train --kind teacher --reward-condition on` writes one target per task (each a
/// 90th percentile of clipped episode scores, so within ±c_A); `distill` reads the
/// reward tables for it and the student keeps the condition; a bad value is named.
fn reward_condition(out: &std::path::Path) {
    let bin = || Command::new(env!("CARGO_BIN_EXE_haptic-twin"));
    let teacher = |flag: &str| train_teacher(out, "rc", &["--reward-condition", flag]);
    let o = teacher("maybe");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("--reward-condition `maybe`"),
        "{err}"
    );
    let o = teacher("on");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |f: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(out.join("rc").join(f)).unwrap()).unwrap()
    };
    let rc = read("t.json")["model"]["reward_condition"].clone();
    let targets = rc["target"].as_array().unwrap();
    assert_eq!(targets.len(), 3, "{rc}");
    assert!(
        targets
            .iter()
            .all(|t| t.as_f64().unwrap().abs() <= rc["c_a"].as_f64().unwrap()),
        "{rc}"
    );
    let o = bin()
        .args(["distill", "--steps", "2", "--batch", "4", "--stride", "8"])
        .arg("--teacher")
        .arg(out.join("rc/t.safetensors"))
        .arg("--dataset")
        .arg(out.join("dataset"))
        .arg("--out")
        .arg(out.join("rc/s.safetensors"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    // without a terminal the progress bar hides, but the stages are still said
    assert!(err.contains("stage 1") && err.contains("stage 3"), "{err}");
    assert_eq!(read("s.json")["model"]["reward_condition"], rc);
}

/// `train --kind teacher --tactile-scale dataset` divides the maps by the reward
/// calibration's scale (the p99 of the in-contact readings); a bad scale name and a
/// weight floor SA-RWFM cannot use are refused by name.
fn tactile_scale_and_weight_floor(out: &std::path::Path) {
    let teacher = |args: &[&str]| train_teacher(out, "ts", args);
    let o = teacher(&["--tactile-scale", "maybe"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("--tactile-scale `maybe`"),
        "{err}"
    );
    let o = teacher(&["--rwfm-w-min", "0"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("rwfm.w_min") && !err.contains("panicked"),
        "{err}"
    );
    // a baseline refuses the teacher's options instead of ignoring them
    baseline_refuses(out, "ts", &["--tactile-scale", "dataset"]);
    let o = teacher(&["--tactile-scale", "dataset", "--rwfm-w-min", "0.05"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |p: std::path::PathBuf| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    };
    let t = read(out.join("ts/t.json"));
    let cal = read(out.join("dataset/meta/rewards/calibration.json"));
    let (n, scale) = (
        t["model"]["norm"]["tactile_scale_n"].as_f64().unwrap(),
        cal["scale"].as_f64().unwrap(),
    );
    assert!((n - scale).abs() <= 1e-6 * scale, "{n} against {scale}");
    assert_eq!(
        t["train"]["config"]["rwfm"]["w_min"].as_f64(),
        Some(0.05),
        "{t}"
    );
}

/// `train --kind teacher --tactile-gain R` rescales the maps the teacher trains on
/// (the second step's loss moves with them: the teacher starts as its baseline, its
/// touch weights at zero, so the first step's cannot; a run without the option
/// repeats itself to the bit); a range that is no range is refused by name.
fn tactile_gain(out: &std::path::Path) {
    let second_loss = |dir: &str, args: &[&str]| -> String {
        let mut a = vec!["--batch", "32"];
        a.extend_from_slice(args);
        let o = train_teacher(out, dir, &a);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        second_step_loss(out, dir)
    };
    let plain = second_loss("tg-plain", &[]);
    assert_eq!(plain, second_loss("tg-again", &[]), "same seed, same step");
    let jittered = second_loss("tg-3", &["--tactile-gain", "3"]);
    assert_ne!(plain, jittered, "the gains reach the batch");
    let o = train_teacher(out, "tg-bad", &["--tactile-gain", "0.5"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("tactile gain 0.5") && !err.contains("panicked"),
        "{err}"
    );
}

/// `loss_total` of the second step in `out/dir/t.loss.csv`, as written.
fn second_step_loss(out: &std::path::Path, dir: &str) -> String {
    let csv = std::fs::read_to_string(out.join(dir).join("t.loss.csv")).unwrap();
    let row = csv.lines().nth(2).unwrap();
    row.split(',').nth(1).unwrap().to_string()
}

/// `train --kind teacher --anchored-lr-scale S` keeps the fraction in the checkpoint
/// and moves the second step's loss (the first step's gradient is the same, its step
/// on the baseline's weights a tenth); 0 is refused by name, and a baseline refuses
/// the option.
fn anchored_lr_scale(out: &std::path::Path) {
    let o = train_teacher(out, "al", &["--batch", "32", "--anchored-lr-scale", "0.1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("al/t.json")).unwrap()).unwrap();
    assert_eq!(
        t["train"]["config"]["anchored_lr_scale"].as_f64(),
        Some(0.1),
        "{t}"
    );
    assert_ne!(
        second_step_loss(out, "al"),
        second_step_loss(out, "tg-plain"),
        "the fraction reaches the step"
    );
    let o = train_teacher(out, "al-bad", &["--anchored-lr-scale", "0"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("anchored learning-rate scale 0"),
        "{err}"
    );
    baseline_refuses(out, "al", &["--anchored-lr-scale", "0.5"]);
}

/// A 2-step baseline on the tiny run's dataset, written to `out/dir/b.safetensors`,
/// with `args` added.
fn train_baseline(out: &std::path::Path, dir: &str, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_haptic-twin"))
        .args([
            "train", "--kind", "baseline", "--steps", "2", "--batch", "4",
        ])
        .args(args)
        .arg("--dataset")
        .arg(out.join("dataset"))
        .arg("--out")
        .arg(out.join(dir).join("b.safetensors"))
        .output()
        .unwrap()
}

/// `train --kind baseline` with a teacher's option `args[0]` fails and names it.
fn baseline_refuses(out: &std::path::Path, dir: &str, args: &[&str]) {
    let o = train_baseline(out, dir, args);
    let err = String::from_utf8_lossy(&o.stderr);
    let named = format!("{} is a teacher's option", args[0]);
    assert!(!o.status.success() && err.contains(&named), "{err}");
}

/// A new baseline compands its grippers by default: one map per gripper (values 5
/// and 11) in the checkpoint's normalisation, and the model drives a trial;
/// `--compand-grippers false` writes plain min-max.
fn compand_grippers(out: &std::path::Path) {
    let bin = || Command::new(env!("CARGO_BIN_EXE_haptic-twin"));
    let train = |dir: &str, extra: &[&str]| -> serde_json::Value {
        let o = train_baseline(out, dir, extra);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_str(&std::fs::read_to_string(out.join(dir).join("b.json")).unwrap())
            .unwrap()
    };
    let meta = train("compand", &[]);
    let maps = meta["model"]["norm"]["compand"].as_array().unwrap();
    let index: Vec<u64> = maps.iter().map(|m| m["index"].as_u64().unwrap()).collect();
    assert_eq!(index, [5, 11], "{meta}");
    let knots = maps[1]["knots"].as_array().unwrap();
    assert_eq!(knots.len(), haptic_policy::companding::KNOTS);
    let plain = train("compand-off", &["--compand-grippers", "false"]);
    assert!(plain["model"]["norm"].get("compand").is_none(), "{plain}");
    let o = bin()
        .args(["eval", "--scenario", "jar", "--trials", "1"])
        .arg("--policy")
        .arg(out.join("compand/b.safetensors"))
        .arg("--out")
        .arg(out.join("compand/eval"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("compand/eval/trials.csv").is_file());
}

/// On the tiny dataset: `train --snapshot-every` keeps the checkpoints along the way,
/// a state noise that is no standard deviation is refused by name, and `policy
/// curve` draws the loss and success curves (and names a bad success row).
fn train_snapshots_noise_and_curves(out: &std::path::Path) {
    let bin = || Command::new(env!("CARGO_BIN_EXE_haptic-twin"));
    let ckpt = out.join("snap/b.safetensors");
    let train = |extra: &[&str]| {
        bin()
            .args([
                "train", "--kind", "baseline", "--steps", "4", "--batch", "4",
            ])
            .arg("--dataset")
            .arg(out.join("dataset"))
            .arg("--out")
            .arg(&ckpt)
            .args(extra)
            .output()
            .unwrap()
    };
    let o = train(&["--snapshot-every", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "b.step2.safetensors",
        "b.step2.json",
        "b.step4.safetensors",
        "b.loss.csv",
    ] {
        assert!(
            out.join("snap").join(f).is_file(),
            "missing snapshot file {f}"
        );
    }
    // the default recipe: the weights' average is the model, the optimizer's own
    // weights sit beside it, and new models sample at noise scale 0.1
    assert!(out.join("snap/b.live.safetensors").is_file());
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("snap/b.json")).unwrap()).unwrap();
    assert_eq!(meta["model"]["noise_scale"].as_f64(), Some(0.1));
    assert_eq!(meta["train"]["config"]["ema_decay"].as_f64(), Some(0.999));
    let eval = |scale: &str| {
        bin()
            .args([
                "eval",
                "--scenario",
                "jar",
                "--trials",
                "1",
                "--noise-scale",
                scale,
            ])
            .arg("--policy")
            .arg(&ckpt)
            .arg("--out")
            .arg(out.join("snap/eval"))
            .output()
            .unwrap()
    };
    let o = eval("-1");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success()
            && err.contains("noise scale")
            && err.contains("-1")
            && !err.contains("panicked"),
        "{err}"
    );
    let o = eval("0");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for bad in [["--state-noise", "-1"], ["--gripper-noise", "NaN"]] {
        let o = train(&bad);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains("state noise"),
            "{bad:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    // a schedule shorter than the run: the learning rate reaches its floor (a tenth)
    // after --decay-steps and stays there; 0 steps is refused by name
    let o = train(&["--decay-steps", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("snap/b.loss.csv")).unwrap();
    let lr: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(7).unwrap().parse().unwrap())
        .collect();
    assert_eq!(lr.len(), 4, "{csv}");
    assert!(lr[0] > 5e-4, "{csv}");
    assert!(lr[2..].iter().all(|v| (v - 1e-4).abs() < 1e-9), "{csv}");
    let o = train(&["--decay-steps", "0"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("decay steps") && !err.contains("panicked"),
        "{err}"
    );
    let success = out.join("snap/success.csv");
    std::fs::write(&success, "step,successes,trials\n2,0,2\n4,1,2\n").unwrap();
    let png = out.join("snap/curve.png");
    let o = bin()
        .args(["policy", "curve", "--loss"])
        .arg(format!("b={}", out.join("snap/b.loss.csv").display()))
        .arg("--success")
        .arg(format!("b={}", success.display()))
        .arg("-o")
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    std::fs::write(&success, "step,successes,trials\n2,3,2\n").unwrap();
    let o = bin()
        .args(["policy", "curve", "--loss"])
        .arg(out.join("snap/b.loss.csv"))
        .arg("--success")
        .arg(&success)
        .arg("-o")
        .arg(&png)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("line 2"), "{err}");
}

/// `distill` trains at the teacher's floor learning rate unless `--lr` says
/// otherwise; `--init-baseline` starts the student from the baseline, and a model
/// that is not the teacher's baseline is refused by name before Stage 1 runs.
fn student_from_the_baseline(out: &std::path::Path) {
    let distill = |init: &str, extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_haptic-twin"))
            .args(["distill", "--steps", "2", "--batch", "4", "--stride", "8"])
            .args(extra)
            .arg("--teacher")
            .arg(out.join("models/teacher.safetensors"))
            .arg("--init-baseline")
            .arg(out.join(init))
            .arg("--dataset")
            .arg(out.join("dataset"))
            .arg("--out")
            .arg(out.join("fb/s.safetensors"))
            .output()
            .unwrap()
    };
    let o = distill("models/teacher.safetensors", &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("teacher.safetensors") && err.contains("baseline"),
        "{err}"
    );
    assert!(!err.contains("stage 1"), "refused before Stage 1: {err}");
    let o = distill("models/baseline.safetensors", &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("initialised from the baseline"), "{err}");
    let lr = |f: &str| -> f64 {
        let j: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join(f)).unwrap()).unwrap();
        j["train"]["config"]["optimizer"]["lr"].as_f64().unwrap()
    };
    assert_eq!(lr("fb/s.json"), haptic_training::DISTILL_LR);
    assert_eq!(lr("models/student.json"), haptic_training::DISTILL_LR);
    assert_eq!(lr("models/baseline.json"), 1e-3);
    let o = distill("models/baseline.safetensors", &["--lr", "0"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("learning rate 0"),
        "{err}"
    );
    let o = distill("models/baseline.safetensors", &["--lr", "3e-4"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(lr("fb/s.json"), 3e-4);
}

/// `distill --tactile-token`: the student gets the token head (its checkpoint says
/// so and holds the head's tensors), the run reports how much of the teacher's token
/// the head explains, and the student is evaluated closed loop without tactile maps.
fn tactile_token(out: &std::path::Path) {
    let bin = || Command::new(env!("CARGO_BIN_EXE_haptic-twin"));
    let o = bin()
        .args([
            "distill",
            "--steps",
            "2",
            "--batch",
            "4",
            "--stride",
            "8",
            "--tactile-token",
        ])
        .arg("--teacher")
        .arg(out.join("models/teacher.safetensors"))
        .arg("--dataset")
        .arg(out.join("dataset"))
        .arg("--out")
        .arg(out.join("tok/s.safetensors"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("tactile-token head"), "{err}");
    assert!(
        said.contains("tactile token (held-out episodes") && said.contains("the head explains"),
        "{said}"
    );
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("tok/s.json")).unwrap()).unwrap();
    assert_eq!(meta["model"]["tactile_token"], true, "{meta}");
    // the students of `distill` without the flag have no head
    let plain: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("fb/s.json")).unwrap()).unwrap();
    assert!(plain["model"].get("tactile_token").is_none(), "{plain}");
    // the head's own fit needs the head
    let o = bin()
        .args(["distill", "--steps", "2", "--token-steps", "5"])
        .arg("--teacher")
        .arg(out.join("models/teacher.safetensors"))
        .arg("--dataset")
        .arg(out.join("dataset"))
        .arg("--out")
        .arg(out.join("tok/t.safetensors"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("add --tactile-token"),
        "{err}"
    );
    let o = bin()
        .args(["eval", "--scenario", "jar", "--trials", "1"])
        .arg("--policy")
        .arg(out.join("tok/s.safetensors"))
        .arg("--out")
        .arg(out.join("tok/eval"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("tok/eval/trials.csv").is_file());
}

/// `eval --sensor`: the teacher's trial read through a table of changes to the shipped
/// sensor, named in the reports; bad tables refused by file and key.
fn another_sensor(out: &std::path::Path) {
    let eval = |sensor: &std::path::Path, dir: &str| {
        Command::new(env!("CARGO_BIN_EXE_haptic-twin"))
            .args(["eval", "--scenario", "jar", "--trials", "1", "--policy"])
            .arg(out.join("models/teacher.safetensors"))
            .arg("--sensor")
            .arg(sensor)
            .arg("--out")
            .arg(out.join(dir))
            .output()
            .unwrap()
    };
    let aged = out.join("aged.toml");
    std::fs::write(
        &aged,
        "# an FSR 30 % more resistive than at calibration\ngain = 0.77\n",
    )
    .unwrap();
    let o = eval(&aged, "sensor-aged");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("sensor-aged/report.md")).unwrap();
    assert!(
        md.contains("tactile sensor `") && md.contains("(gain = 0.77)"),
        "{md}"
    );
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("sensor-aged/report.json")).unwrap())
            .unwrap();
    let sensor = &j["settings"]["loop"]["sensor"];
    assert_eq!(sensor["config"]["gain"], 0.77, "{sensor}");
    assert!(
        sensor["origin"].as_str().unwrap().ends_with("aged.toml"),
        "{sensor}"
    );
    let bad = out.join("typo.toml");
    std::fs::write(&bad, "gian = 0.77\n").unwrap();
    let negative = out.join("negative.toml");
    std::fs::write(&negative, "gain = -1\n").unwrap();
    for (file, words) in [
        (bad.clone(), vec!["typo.toml", "gian"]),
        (negative, vec!["negative.toml", "gain", "-1"]),
        (out.join("missing.toml"), vec!["--sensor", "missing.toml"]),
    ] {
        let o = eval(&file, "sensor-bad");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && !err.contains("panicked"), "{err}");
        for w in words {
            assert!(err.contains(w), "{w}: {err}");
        }
    }
    assert!(
        !out.join("sensor-bad").exists(),
        "nothing written for a refused table"
    );
}

/// `eval --mode async --rtc --chunk-threshold` from the command line: the report says
/// so and `report.json` has `rtc` and `threshold` (the loop itself:
/// eval/tests/evaluate.rs), and `rtc_guidance` where `--rtc-guidance` changed it; the
/// sync loop refuses the flag by name.
fn real_time_chunking(out: &std::path::Path) {
    let eval_with = |mode: &str, dir: &str, extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_haptic-twin"))
            .args(["eval", "--scenario", "jar", "--trials", "1", "--policy"])
            .arg(out.join("models/student.safetensors"))
            .args(["--mode", mode, "--latency-ms", "100", "--rtc"])
            .args(["--chunk-threshold", "0.3"])
            .args(extra)
            .arg("--out")
            .arg(out.join(dir))
            .output()
            .unwrap()
    };
    let eval = |mode: &str, dir: &str| eval_with(mode, dir, &[]);
    let o = eval_with("async", "rtc-b0", &["--rtc-guidance", "0"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("rtc-b0/report.md")).unwrap();
    assert!(
        md.contains("real-time chunking (guidance clipped at 0)"),
        "{md}"
    );
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("rtc-b0/report.json")).unwrap()).unwrap();
    assert_eq!(j["settings"]["loop"]["rtc_guidance"], 0.0);
    let o = eval("async", "rtc");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("rtc/report.md")).unwrap();
    assert!(
        md.contains(
            "Async loop, inference latency 100 ms, next chunk asked with 0.3 of a chunk queued, real-time chunking"
        ),
        "{md}"
    );
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("rtc/report.json")).unwrap()).unwrap();
    assert_eq!(j["settings"]["loop"]["rtc"], true);
    assert_eq!(j["settings"]["loop"]["threshold"], 0.3);
    assert!(j["settings"]["loop"].get("rtc_guidance").is_none(), "{j}");
    let o = eval("sync", "rtc-sync");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("--rtc") && !err.contains("panicked"),
        "{err}"
    );
    assert!(
        !out.join("rtc-sync").exists(),
        "nothing written for a refused loop"
    );
}

/// `reproduce --rtc --chunk-threshold`: the async rows run so (the sync ones as
/// before) and the tables say so; a bad value is refused before any stage runs.
fn reproduce_async_settings(out: &std::path::Path) {
    let reproduce = |dir: &str, extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_haptic-twin"))
            .args(["reproduce", "--scale", "tiny", "--out"])
            .arg(out.join(dir))
            .args(extra)
            .output()
            .unwrap()
    };
    let o = reproduce("repro-bad", &["--chunk-threshold", "2"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("--chunk-threshold 2") && !err.contains("panicked"),
        "{err}"
    );
    assert!(!out.join("repro-bad").exists(), "nothing written");
    let o = reproduce("repro-rtc", &["--rtc", "--chunk-threshold", "0.3"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("repro-rtc/reproduce.md")).unwrap();
    assert!(
        md.contains(
            "latency 100 ms; async rows: the next chunk asked with 0.3 of a chunk queued, real-time chunking."
        ),
        "{md}"
    );
    let json = |f: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(out.join("repro-rtc").join(f)).unwrap()).unwrap()
    };
    assert_eq!(json("reproduce.json")["async"]["rtc"], true);
    let a = json("eval-async/report.json");
    assert_eq!(a["settings"]["loop"]["rtc"], true);
    assert_eq!(a["settings"]["loop"]["threshold"], 0.3);
    let s = json("eval-sync/report.json");
    assert!(
        s["settings"]["loop"].get("rtc").is_none(),
        "{}",
        s["settings"]
    );
}

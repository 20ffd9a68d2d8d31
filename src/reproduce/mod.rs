//! The paper's pipeline in one call: a dataset from the scripted expert, the tactile
//! safety reward, a baseline, an SA-RWFM teacher and a distilled student, all three
//! evaluated sync and async, and the tables beside the paper's (`reproduce.md`,
//! `reproduce.json`, `ablation.png`). `haptic-twin reproduce` is its command line; the
//! library call ([`run`]) lets tests and other programs run it in process.
//!
//! It touches every stage through its crate's public API and adds nothing to any:
//! generation (`haptic-tasks`), reward tables (`haptic-dataset`), training and
//! distillation (`haptic-training`), evaluation (`haptic-eval`), the chart
//! (`haptic-viz`).

mod tables;

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use haptic_dataset::plan::{GenerateSpec, ScenarioCounts};
use haptic_dataset::{Dataset, rewards};
use haptic_eval::{EvalConfig, EvalReport, LoopConfig, Mode, PolicySpec, kendall_tau_b};
use haptic_policy::distill::AlphaD;
use haptic_policy::{ObsMode, PolicyKind, StepStats};
use haptic_reward::RewardConfig;
use haptic_tasks::generate;
use haptic_training::TrainOptions;

pub use tables::{ABLATION_CHART, PAPER_ABLATION};
use tables::{
    ablation_bars, async_setting, cell_text, mean_pct, sim_to_real, sim_to_real_text, spread_text,
    tau_spreads,
};

/// What to run: the command line's `reproduce` arguments.
#[derive(Debug, Clone, PartialEq)]
pub struct ReproduceOptions {
    /// Output folder: dataset/, models/, eval-sync/, eval-async/, reproduce.md,
    /// reproduce.json, ablation.png.
    pub out: PathBuf,
    /// `tiny` (minutes, for CI: 3 episodes a task, a few training steps, 2 trials) or
    /// `paper` (310 episodes; baseline and teacher 4000 optimizer steps; 20 trials).
    pub scale: String,
    /// The dataset's seed (the models' too; trials use `seed + 1,000,000 + i`).
    pub seed: u64,
    /// Parallel episodes and trials (`None`: the cores available).
    pub jobs: Option<usize>,
    /// Simulated inference latency of the policies (ms).
    pub latency_ms: f64,
    /// The async rows with real-time chunking (`eval --rtc`).
    pub rtc: bool,
    /// The async rows ask for the next chunk with at most this share of a chunk queued.
    pub chunk_threshold: f64,
}

/// What a run wrote besides its files.
#[derive(Debug, Clone)]
pub struct Reproduced {
    /// `reproduce.md`'s text: the main table, the ablation beside the paper's, τ-b.
    pub markdown: String,
    /// `reproduce.json`'s content.
    pub json: serde_json::Value,
    /// Wall time of the whole run (s).
    pub wall_s: f64,
}

/// Where a run reports how far it is. `Sync`: the evaluation's trials report from
/// its worker threads.
pub trait Progress: Sync {
    /// A stage begins (`text` says which).
    fn stage(&self, text: &str);
    /// The current stage has done `done` of `total` `unit`s; `message` is a short
    /// note (the loss, what is being computed), possibly empty.
    fn advance(&self, done: u64, total: u64, unit: &str, message: &str);
    /// The current stage's work is finished.
    fn finish(&self) {}
}

/// A [`Progress`] that reports nothing.
pub struct Quiet;

impl Progress for Quiet {
    fn stage(&self, _: &str) {}
    fn advance(&self, _: u64, _: u64, _: &str, _: &str) {}
}

/// The training callback: the step and the losses as the stage's progress.
fn on_step(progress: &dyn Progress, total: u64) -> impl FnMut(&StepStats, Option<f32>) + '_ {
    let mut last_val = None;
    move |s, v| {
        if v.is_some() {
            last_val = v;
        }
        let msg = format!(
            "loss {:.4}{}",
            s.loss_total,
            last_val.map_or(String::new(), |v| format!("  val {v:.4}"))
        );
        progress.advance(s.step, total, "steps", &msg);
    }
}

/// The closed loop of the `mode` rows, checked (before any stage runs).
fn loop_of(a: &ReproduceOptions, mode: &str) -> Result<LoopConfig> {
    let mode: Mode = mode.parse()?;
    let cfg = LoopConfig {
        mode,
        latency_ms: a.latency_ms,
        rtc: a.rtc && mode == Mode::Async,
        threshold: a.chunk_threshold,
        ..LoopConfig::default()
    };
    cfg.validate()?;
    Ok(cfg)
}

/// The sizes of one scale of the pipeline.
struct Scale {
    spec: GenerateSpec,
    /// Optimizer steps of the baseline, of the teacher (with the steps its learning
    /// rate decays over; the rest run at the floor), of the student's tactile-token
    /// head (fitted alone on the teacher's tokens) and of the student's Stage 3.
    baseline_steps: u64,
    teacher_steps: u64,
    teacher_decay_steps: u64,
    token_steps: u64,
    steps: u64,
    batch: usize,
    stride: usize,
    /// Frame stride of the distillation's samples (Stage 1 targets and Stage 3).
    distill_stride: usize,
    trials: usize,
}

/// `tiny` (CI's minutes) or `paper` (the paper's dataset, steps and trials).
fn scale(name: &str, seed: u64) -> Result<Scale> {
    match name {
        "tiny" => Ok(Scale {
            spec: GenerateSpec {
                scenarios: ["jar", "waffles", "egg"]
                    .iter()
                    .map(|s| ScenarioCounts {
                        scenario: s.to_string(),
                        success: 2,
                        faulty: 1,
                    })
                    .collect(),
                ..GenerateSpec::paper(seed)
            },
            baseline_steps: 20,
            teacher_steps: 20,
            teacher_decay_steps: 20,
            token_steps: 20,
            steps: 0,
            batch: 16,
            stride: 8,
            distill_stride: 8,
            trials: 2,
        }),
        "paper" => Ok(Scale {
            spec: GenerateSpec::paper(seed),
            // the baseline at 2000 steps scored 0 of 60 validation trials, at 4000
            // 25 of 60 (seeds 2000-2019, docs/decisions.md#d14); the teacher and the
            // student start from trained weights. The teacher's learning rate
            // decays over 2000 steps and 2000 more run at its floor: 48.3% on the
            // test seeds 1000-1019 against 35.0% stopped at 2000 (validation 26
            // against 22 of 60). The student is the teacher's weights with a
            // tactile-token head fitted 20,000 steps and no Stage 3: of 180 trials
            // (three seed sets) 124 against 115 for a student without a head (Stage 3,
            // 2000 steps, no head), 111 with the head and 2000 Stage 3 steps after
            // it, 120 with the head fitted 5000 steps (docs/decisions.md#d34, #d35, #d36)
            baseline_steps: 4000,
            teacher_steps: 4000,
            teacher_decay_steps: 2000,
            token_steps: 20_000,
            steps: 0,
            batch: 64,
            stride: 1,
            // every other frame (15 Hz starts of 50-step chunks, which overlap by
            // 48 steps): Stage 1's teacher sampling halves (about 5 of 10 min)
            distill_stride: 2,
            trials: 20,
        }),
        other => bail!("--scale `{other}`: allowed tiny, paper"),
    }
}

/// Runs the whole pipeline into `a.out` and returns what it wrote, its tables as
/// Markdown among them. Each stage reports to `progress`; an interrupted run resumes
/// (the dataset and the models are kept).
pub fn run(a: &ReproduceOptions, progress: &dyn Progress) -> Result<Reproduced> {
    let sc = scale(&a.scale, a.seed)?;
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    // a bad loop setting is refused before the dataset's and the models' minutes
    let loops = [loop_of(a, "sync")?, loop_of(a, "async")?];
    let t0 = Instant::now();
    let out = &a.out;
    let data = out.join("dataset");
    let models = out.join("models");
    std::fs::create_dir_all(&models).with_context(|| format!("creating {}", models.display()))?;
    // 1. the dataset (resumed if a previous run was interrupted)
    progress.stage(&format!(
        "generating {} episodes into {}",
        sc.spec.plan()?.len(),
        data.display()
    ));
    let episodes = sc.spec.plan()?.len() as u64;
    generate::generate(
        &sc.spec,
        &data,
        jobs,
        &AtomicBool::new(false),
        0,
        &mut |p, _, _| progress.advance(p.done as u64, episodes, "episodes", ""),
    )?;
    progress.finish();
    let ds = Dataset::open(&data)?;
    // 2. rewards
    progress.stage("computing the tactile safety reward");
    let rw = rewards::reward_dataset(&ds, &RewardConfig::default())?;
    let datasets = vec![Dataset::open(&data)?];
    // 3-5. baseline, teacher, student
    let opts = TrainOptions {
        steps: sc.steps,
        batch: sc.batch,
        seed: a.seed,
        stride: sc.stride,
        save_every: sc.steps,
        resume: true,
        ..TrainOptions::default()
    };
    let path = |n: &str| models.join(format!("{n}.safetensors"));
    progress.stage(&format!(
        "training the baseline ({} steps)",
        sc.baseline_steps
    ));
    haptic_training::train(
        PolicyKind::Baseline,
        ObsMode::State,
        &datasets,
        None,
        &path("baseline"),
        &TrainOptions {
            steps: sc.baseline_steps,
            save_every: sc.baseline_steps,
            ..opts.clone()
        },
        &mut on_step(progress, sc.baseline_steps),
    )?;
    progress.finish();
    progress.stage(&format!(
        "training the SA-RWFM teacher ({} steps, the learning rate decaying over {})",
        sc.teacher_steps, sc.teacher_decay_steps
    ));
    haptic_training::train(
        PolicyKind::Teacher,
        ObsMode::State,
        &datasets,
        Some(&path("baseline")),
        &path("teacher"),
        &TrainOptions {
            steps: sc.teacher_steps,
            save_every: sc.teacher_steps,
            decay_steps: Some(sc.teacher_decay_steps),
            ..opts.clone()
        },
        &mut on_step(progress, sc.teacher_steps),
    )?;
    progress.finish();
    progress.stage(&format!(
        "distilling the student (tactile-token head {} steps, Stage 3 {} steps)",
        sc.token_steps, sc.steps
    ));
    // one bar for Stage 1 (teacher chunks), the token head and then Stage 3
    let (_, distill) = haptic_training::distill(
        &path("teacher"),
        &datasets,
        &path("student"),
        AlphaD::DEFAULT,
        haptic_training::StudentOptions {
            init_baseline: None,
            tactile_token: true,
            token_steps: sc.token_steps,
        },
        &TrainOptions {
            resume: false,
            stride: sc.distill_stride,
            lr: haptic_training::DISTILL_LR,
            ..opts.clone()
        },
        haptic_training::DistillProgress {
            on_stage: &mut |s| progress.stage(&format!("  {s}")),
            on_targets: &mut |done, total| {
                progress.advance(done as u64, total as u64, "chunks", "teacher chunks")
            },
            on_step: &mut on_step(progress, sc.steps),
            on_token: &mut |done, total, _| progress.advance(done, total, "steps", "token head"),
        },
    )?;
    progress.finish();
    // 6. evaluation, sync and async
    let specs = |()| -> Result<Vec<PolicySpec>> {
        ["baseline", "teacher", "student"]
            .iter()
            .map(|n| {
                PolicySpec::parse(&format!("{n}={}", path(n).display()))
                    .map_err(anyhow::Error::from)
            })
            .collect()
    };
    let tasks = ["jar", "waffles", "egg"];
    let mut reports = vec![];
    for (mode, loop_cfg) in ["sync", "async"].into_iter().zip(loops) {
        progress.stage(&format!(
            "evaluating baseline, teacher, student ({mode}, {} trials a task)",
            sc.trials
        ));
        let mut cfg = EvalConfig::paper(specs(())?, a.seed + 1_000_000);
        cfg.trials = sc.trials;
        cfg.jobs = jobs;
        cfg.loop_cfg = loop_cfg;
        let total = (3 * tasks.len() * sc.trials) as u64;
        let done = std::sync::atomic::AtomicU64::new(0);
        let r = haptic_eval::run_with_progress(&cfg, &|_| {
            let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress.advance(d, total, "trials", "");
        })?;
        progress.finish();
        haptic_eval::report::write_all(&r, &[], &out.join(format!("eval-{mode}")))?;
        reports.push(r);
    }
    let (sync, asyn) = (&reports[0], &reports[1]);
    // 7. our tables beside the paper's
    let mut md = String::new();
    md.push_str(&format!(
        "# haptic-twin reproduce ({} scale, seed {})\n\nDataset: {} episodes, {} frames. Models (state observations): baseline {} optimizer steps, teacher {} (its learning rate decaying over {}), student: the teacher's weights without its tactile encoder, a tactile-token head fitted {} steps on the teacher's tokens and {} Stage 3 steps; distillation samples every {} frames. Trials: {} per task and policy, simulated inference latency {} ms{}. Matrix products on gemm's {} kernel (the trained weights' last bits depend on it).\n\n",
        a.scale,
        a.seed,
        ds.info().total_episodes,
        ds.info().total_frames,
        sc.baseline_steps,
        sc.teacher_steps,
        sc.teacher_decay_steps,
        sc.token_steps,
        sc.steps,
        sc.distill_stride,
        sc.trials,
        a.latency_ms,
        async_setting(a),
        haptic_policy::matmul_kernel()
    ));
    md.push_str("## Main results (sync)\n\nThe paper reports these as a bar chart without numbers (its Fig. of success rates), so only ours are listed.\n\n| Model | Jar | Waffles | Egg | Mean (%) |\n|---|---|---|---|---|\n");
    for (label, key) in [
        ("SmolVLA analogue (baseline)", "baseline"),
        ("SA-RWFM teacher (tactile input)", "teacher"),
        ("HapticVLA student (SA-RWFM + TD)", "student"),
    ] {
        md.push_str(&format!(
            "| {label} | {} | {} | {} | {:.1} |\n",
            cell_text(sync, key, tasks[0]),
            cell_text(sync, key, tasks[1]),
            cell_text(sync, key, tasks[2]),
            mean_pct(sync, key)
        ));
    }
    md.push_str("\n## Ablation of tactile distillation\n\nOurs: `w/o TD` is the SA-RWFM teacher (it reads the twin's tactile maps), `w/ TD` the distilled student (no tactile input).\n\n| Model | ours Jar | ours Waffles | ours Egg | ours Mean (%) | paper Jar | paper Waffles | paper Egg | paper Mean (%) |\n|---|---|---|---|---|---|---|---|---|\n");
    let rows: [(&str, &EvalReport, &str); 4] = [
        ("w/o TD, async", asyn, "teacher"),
        ("w/o TD", sync, "teacher"),
        ("w/ TD, async", asyn, "student"),
        ("w/ TD", sync, "student"),
    ];
    let mut ours = vec![];
    let mut theirs = vec![];
    for ((label, r, key), (plabel, p, pmean)) in rows.iter().zip(PAPER_ABLATION) {
        debug_assert_eq!(*label, plabel);
        let m = mean_pct(r, key);
        ours.push(m);
        theirs.push(pmean);
        md.push_str(&format!(
            "| {label} | {} | {} | {} | {m:.1} | {}/20 | {}/20 | {}/20 | {pmean} |\n",
            cell_text(r, key, tasks[0]),
            cell_text(r, key, tasks[1]),
            cell_text(r, key, tasks[2]),
            p[0],
            p[1],
            p[2]
        ));
    }
    let tau = kendall_tau_b(&ours, &theirs);
    let (spread, paper_self) = tau_spreads(&rows, &theirs);
    let rates: [[f64; 3]; 4] = rows.map(|(_, r, k)| {
        let c = r.counts(k);
        std::array::from_fn(|t| {
            c.get(t)
                .copied()
                .flatten()
                .map_or(f64::NAN, |(s, n)| s as f64 / n.max(1) as f64)
        })
    });
    let agreement = sim_to_real(&rates);
    haptic_viz::chart::write_bars_png(&ablation_bars(&rows, tau), &out.join(ABLATION_CHART))
        .with_context(|| format!("writing {}", out.join(ABLATION_CHART).display()))?;
    md.push_str(&format!("\n![ours beside the paper]({ABLATION_CHART})\n"));
    md.push_str(&format!(
        "\nRank agreement of the four rows' means with the paper's: Kendall τ-b = {tau:.3}. {}\n\n{}\n\nDistillation: {} samples (teacher chunks sampled for {}); student vs teacher chunk MSE on held-out episodes {:.3} before Stage 3, {:.3} after; validation flow-matching loss {:.4}.\n\nReward: {} episodes, {} holding steps, {} slip steps.\n\nFull reports: `eval-sync/`, `eval-async/`. Wall time {:.0} s.\n",
        spread_text(&spread, &paper_self),
        sim_to_real_text(&agreement),
        distill.samples,
        distill.targets,
        distill.val_mse_vs_teacher_before,
        distill.val_mse_vs_teacher_after,
        distill.val_fm_loss,
        rw.summary.episodes,
        rw.summary.holding_steps,
        rw.summary.slip_steps,
        t0.elapsed().as_secs_f64()
    ));
    let main_rows: Vec<serde_json::Value> = ["baseline", "teacher", "student"]
        .iter()
        .map(|k| serde_json::json!({"policy": k, "mean_pct": mean_pct(sync, k), "tasks": sync.counts(k)}))
        .collect();
    let ablation: Vec<serde_json::Value> = rows
        .iter()
        .zip(PAPER_ABLATION)
        .map(|((l, r, k), (_, p, pm))| {
            serde_json::json!({
                "row": l, "ours_mean_pct": mean_pct(r, k), "ours": r.counts(k),
                "paper_mean_pct": pm, "paper": p,
            })
        })
        .collect();
    let json = serde_json::json!({
        "scale": a.scale,
        "seed": a.seed,
        "matmul_kernel": haptic_policy::matmul_kernel(),
        "async": {"rtc": a.rtc, "chunk_threshold": a.chunk_threshold},
        "main": main_rows,
        "ablation": ablation,
        "kendall_tau_b": tau,
        "kendall_tau_b_spread": spread,
        "paper_self_agreement": paper_self,
        "sim_to_real": agreement,
        "distill": distill,
    });
    write(out, "reproduce.md", md.as_bytes())?;
    write(
        out,
        "reproduce.json",
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    progress.stage(&format!("done: {}", out.join("reproduce.md").display()));
    Ok(Reproduced {
        markdown: md,
        json,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> Result<()> {
    let p = dir.join(name);
    haptic_common::write_atomic(&p, bytes).with_context(|| format!("writing {}", p.display()))
}

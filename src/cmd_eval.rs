//! `haptic-twin eval`: policies in the closed loop on the paper's tasks, scored and
//! reported (see `haptic_eval`).

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use haptic_eval::{self, EvalConfig, Gate, LoopConfig, Mode, PolicySpec, Sensor, report};
use indicatif::{ProgressBar, ProgressStyle};

/// `haptic-twin eval`.
#[derive(Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct EvalArgs {
    #[command(subcommand)]
    pub action: Option<EvalAction>,
    /// Policies, comma-separated: `expert`, a checkpoint folder, a policy server
    /// `ws://HOST:PORT` (the openpi WebSocket protocol), or LABEL=SPEC.
    #[arg(long, required = true, value_delimiter = ',')]
    pub policy: Vec<String>,
    /// Scenarios (names or TOML paths), comma-separated; the table's columns.
    #[arg(long, value_delimiter = ',', default_value = "jar,waffles,egg")]
    pub scenario: Vec<String>,
    /// Trials per task and policy (the paper: 20).
    #[arg(long, default_value_t = 20)]
    pub trials: usize,
    /// Seed of trial 0 (trial i uses seed + i, for every policy).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// sync (wait for each chunk) or async (LeRobot's asynchronous inference).
    #[arg(long, default_value = "sync")]
    pub mode: String,
    /// Inference latency, passed in simulated time (ms).
    #[arg(long, default_value_t = 0.0)]
    pub latency_ms: f64,
    /// sync: steps of each chunk executed before the next request (default: all K).
    #[arg(long)]
    pub action_steps: Option<usize>,
    /// sync: temporal ensembling (ACT's) of overlapping chunks with decay M: each
    /// executed action is the mean of every kept chunk's step for that tick, weight
    /// exp(-M i), i = 0 the oldest (0: a plain mean). Needs --action-steps k < K.
    #[arg(long)]
    pub ensemble: Option<f32>,
    /// async: ask for the next chunk when at most this share of a chunk is still
    /// queued (LeRobot's `chunk_size_threshold`; 0 waits for an empty queue).
    #[arg(long, default_value_t = 0.5)]
    pub chunk_threshold: f64,
    /// async: real-time chunking (Black et al. 2025): each request carries the queued
    /// actions, checkpoint policies (and `serve`d ones) sample a chunk guided to
    /// continue them, and the chunk replaces the queue instead of being averaged into it.
    #[arg(long)]
    pub rtc: bool,
    /// async with --rtc: the clip on the guidance weight, β (the paper's 5; LeRobot's
    /// RTCConfig calls it max_guidance_weight; 0 samples unguided, leaving only the
    /// queue's replacement).
    #[arg(long, default_value_t = haptic_policy::rtc::MAX_GUIDANCE)]
    pub rtc_guidance: f32,
    /// The tactile sensor the policies read: a TOML table of changes to the shipped
    /// one (assets/sensors/tactile_pad.toml), e.g. `gain = 0.77` for an aged FSR or
    /// `dead_taxels = [[0, 4, 4]]` (default: the shipped sensor, the datasets' own).
    #[arg(long)]
    pub sensor: Option<PathBuf>,
    /// Physical parameters drawn per trial from its seed, the same for every policy:
    /// a TOML file of ranges (`friction = [0.8, 1.2]`) or NAME=MIN..MAX,… with NAME
    /// one of friction, mass, strength (the task objects'), torque (the gripper's
    /// limit), kp, kv (the servos' gains; multipliers), latency_ms (added), camera_mm,
    /// camera_deg (every camera moved and turned this far, in directions drawn per
    /// trial), fov_deg (added to the cameras' field of view) and light (a multiplier).
    #[arg(long)]
    pub perturb: Option<String>,
    /// Checkpoint policies: scale of the sampler's starting noise, x_0 ~ N(0, s²)
    /// (default: each checkpoint's `noise_scale`; 1 samples as trained, 0 is
    /// deterministic).
    #[arg(long, allow_negative_numbers = true)]
    pub noise_scale: Option<f32>,
    /// Worker threads (default: the machine's cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Write the JSON report here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write JUnit XML here (one case per policy and task; gates fail cases).
    #[arg(long)]
    pub junit: Option<PathBuf>,
    /// Write every report file (Markdown, JSON, CSV, JUnit, chart PNG) into this folder.
    /// Each trial is committed to its trials/ as it finishes (removed once the report
    /// is written), so that an interrupted evaluation can be resumed (--resume).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Finish the evaluation an interrupted run (killed, crashed) left in --out DIR:
    /// the trials it finished (DIR/trials/) are kept, only the missing ones run, and
    /// the report is the one an uninterrupted run writes. Give the interrupted run's
    /// arguments (--jobs may differ): a difference is refused by name. Without
    /// --resume, a DIR holding an interrupted evaluation is refused.
    #[arg(long, requires = "out")]
    pub resume: bool,
    /// Run shard I of N (numbered from 0): the trials at plan positions p with
    /// p % N == I, committed to --out DIR/trials/ and kept there for `eval merge`
    /// (no report is written). With --resume a killed shard finishes its share.
    #[arg(long, requires = "out", value_name = "I/N")]
    pub shard: Option<String>,
    /// Gates, TASK=RATE (0..1 or N%); the exit code is non-zero when a policy misses one.
    #[arg(long, value_delimiter = ',')]
    pub min_success: Vec<String>,
    /// API key for `ws://` policies (a file; its first line is sent as
    /// `Authorization: Api-Key KEY`).
    #[arg(long)]
    pub api_key_file: Option<PathBuf>,
    /// `ws://` policies: a request without a reply by then ends the trial as
    /// `policy_error: timeout` (ms).
    #[arg(long, default_value_t = 5000)]
    pub policy_timeout_ms: u64,
    /// Where to log every trial for Rerun (a file, or a running viewer).
    #[command(flatten)]
    pub rerun: crate::cmd_rerun::RerunTarget,
}

/// `haptic-twin eval merge`.
#[derive(clap::Subcommand)]
pub enum EvalAction {
    /// Merge the shards of `eval --shard I/N --out DIR` runs into the report one
    /// unsharded run writes (byte for byte): the shards must come from one command
    /// line and together hold every trial.
    Merge {
        /// The shards' --out folders, in any order.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        /// Where the report goes.
        #[arg(long)]
        out: PathBuf,
    },
}

/// The file in a shard's journal that keeps the command line it was run with (its
/// `--shard`, `--out`, `--resume` and `--jobs` aside), for `eval merge`.
const COMMAND_FILE: &str = "command.json";

/// `eval`'s own arguments from the process's command line, less those that differ
/// between the shards of one evaluation and change no trial.
fn shard_command() -> Vec<String> {
    let mut out = vec![];
    let mut args = std::env::args().skip_while(|a| a != "eval").skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--shard" | "--out" | "--jobs" => {
                args.next();
            }
            "--resume" => {}
            _ if ["--shard=", "--out=", "--jobs="]
                .iter()
                .any(|p| a.starts_with(p)) => {}
            _ => out.push(a),
        }
    }
    out
}

/// Parses `I/N` (the parser `generate --shard` uses, fuzzed in haptic-dataset).
fn parse_shard(text: &str) -> Result<(usize, usize)> {
    Ok(haptic_dataset::plan::parse_shard(text)?)
}

/// Runs `eval merge`: the shards' trials gathered into `out/trials`, then the
/// evaluation of their common command line resumed there, which runs nothing and
/// writes the report.
fn merge(shards: &[PathBuf], out: &std::path::Path) -> Result<ExitCode> {
    use anyhow::{Context, bail};
    let journal = out.join(haptic_eval::journal::JOURNAL_DIR);
    if out.join("report.json").exists() || journal.exists() {
        bail!(
            "{} already holds an evaluation (report.json or trials/): merge into a new folder",
            out.display()
        );
    }
    let mut command: Option<(Vec<String>, PathBuf)> = None;
    let mut plan: Option<(Vec<u8>, PathBuf)> = None;
    let mut files: std::collections::BTreeMap<String, (Vec<u8>, PathBuf)> = Default::default();
    for s in shards {
        let dir = s.join(haptic_eval::journal::JOURNAL_DIR);
        let cmd_path = dir.join(COMMAND_FILE);
        let text = std::fs::read_to_string(&cmd_path).with_context(|| {
            format!(
                "{}: not an `eval --shard` folder ({} unreadable)",
                s.display(),
                cmd_path.display()
            )
        })?;
        let args: Vec<String> = serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .and_then(|v| serde_json::from_value(v["args"].clone()).ok())
            .with_context(|| format!("{}: no `args` list", cmd_path.display()))?;
        match &command {
            Some((first, from)) if *first != args => bail!(
                "{} was run as `eval {}`, {} as `eval {}`: shards of one evaluation share their arguments",
                s.display(),
                args.join(" "),
                from.display(),
                first.join(" ")
            ),
            Some(_) => {}
            None => command = Some((args, s.clone())),
        }
        let plan_path = dir.join(haptic_eval::journal::PLAN_FILE);
        let p = std::fs::read(&plan_path).with_context(|| plan_path.display().to_string())?;
        match &plan {
            Some((first, from)) if *first != p => bail!(
                "{} and {} hold different plans (their checkpoints or scenario files changed between the runs)",
                plan_path.display(),
                from.display()
            ),
            Some(_) => {}
            None => plan = Some((p, plan_path.clone())),
        }
        for e in std::fs::read_dir(&dir).with_context(|| dir.display().to_string())? {
            let path = e?.path();
            let Some(name) = path
                .file_name()
                .and_then(|n| n.to_str())
                .map(str::to_string)
            else {
                continue;
            };
            // the trial files: NNNNNN.json, NNNNNN its plan position
            let trial = name
                .strip_suffix(".json")
                .is_some_and(|s| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()));
            if !trial {
                continue;
            }
            let bytes = std::fs::read(&path).with_context(|| path.display().to_string())?;
            if let Some((other, from)) = files.get(&name) {
                if *other != bytes {
                    bail!(
                        "trial {name} differs between {} and {}",
                        from.display(),
                        path.display()
                    );
                }
                continue;
            }
            files.insert(name, (bytes, path));
        }
    }
    let (Some((args, _)), Some((plan, plan_path))) = (command, plan) else {
        bail!("no shard given");
    };
    let total = serde_json::from_slice::<serde_json::Value>(&plan)
        .ok()
        .and_then(|v| v["total"].as_u64())
        .with_context(|| format!("{}: no `total`", plan_path.display()))?;
    if files.len() as u64 != total {
        bail!(
            "the shards hold {} of the evaluation's {total} trials: merge every shard of it (`eval --shard I/N` for each I, finished; a killed one resumes with --resume)",
            files.len()
        );
    }
    std::fs::create_dir_all(&journal).with_context(|| journal.display().to_string())?;
    haptic_common::write_atomic(&journal.join(haptic_eval::journal::PLAN_FILE), &plan)?;
    for (name, (bytes, _)) in &files {
        haptic_common::write_atomic(&journal.join(name), bytes)?;
    }
    let mut argv = vec!["eval".to_string()];
    argv.extend(args.iter().cloned());
    argv.extend(["--out".into(), out.display().to_string(), "--resume".into()]);
    let a = <EvalCli as clap::Parser>::try_parse_from(&argv)
        .with_context(|| format!("the shards' command line `{}`", argv.join(" ")))?
        .eval;
    eprintln!(
        "merging {} shards: {} trials, `eval {}`",
        shards.len(),
        files.len(),
        args.join(" ")
    );
    run_with(&a, Some(files.len()))
}

/// `eval`'s arguments on their own (to parse a shard's stored command line).
#[derive(clap::Parser)]
struct EvalCli {
    #[command(flatten)]
    eval: EvalArgs,
}

/// The policies of `--policy` (checkpoints at `noise_scale` if given; `ws://`
/// servers with the key in `api_key_file`, a request timing out after `timeout_ms`).
pub fn policy_specs(
    specs: &[String],
    noise_scale: Option<f32>,
    api_key_file: Option<&std::path::Path>,
    timeout_ms: u64,
) -> Result<Vec<PolicySpec>> {
    let api_key = api_key_file.map(crate::cmd_serve::read_key).transpose()?;
    specs
        .iter()
        .map(|s| {
            if s.contains("ws://") || s.contains("wss://") {
                crate::cmd_serve::remote_spec(s, api_key.as_deref(), timeout_ms)
            } else {
                let spec = PolicySpec::parse(s)?;
                Ok(match noise_scale {
                    Some(ns) => spec.with_noise_scale(ns)?,
                    None => spec,
                })
            }
        })
        .collect()
}

/// Runs `eval`; `Ok(FAILURE)` when a gate fails.
pub fn run(a: &EvalArgs) -> Result<ExitCode> {
    if let Some(EvalAction::Merge { shards, out }) = &a.action {
        return merge(shards, out);
    }
    run_with(a, None)
}

/// Runs `eval`; `merged`: the trials `eval merge` gathered, all of which must be
/// there (nothing is run).
fn run_with(a: &EvalArgs, merged: Option<usize>) -> Result<ExitCode> {
    let shard = a.shard.as_deref().map(parse_shard).transpose()?;
    if shard.is_some() && a.rerun.wanted() {
        anyhow::bail!(
            "--shard with --rerun: record the trials of one unsharded run instead (a shard's are not all of them)"
        );
    }
    let gates = a
        .min_success
        .iter()
        .map(|g| g.parse::<Gate>())
        .collect::<Result<Vec<_>, _>>()?;
    crate::cmd_rerun::check_target(&a.rerun)?;
    let mut logger = crate::cmd_rerun::open_logger(&a.rerun)?;
    let policies = policy_specs(
        &a.policy,
        a.noise_scale,
        a.api_key_file.as_deref(),
        a.policy_timeout_ms,
    )?;
    let mode: Mode = a.mode.parse()?;
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let cfg = EvalConfig {
        policies,
        scenarios: a.scenario.clone(),
        trials: a.trials,
        seed: a.seed,
        loop_cfg: LoopConfig {
            mode,
            latency_ms: a.latency_ms,
            action_steps: a.action_steps,
            ensemble: a.ensemble,
            rtc: a.rtc,
            rtc_guidance: a.rtc_guidance,
            threshold: a.chunk_threshold,
            sensor: a.sensor.as_deref().map(Sensor::from_file).transpose()?,
            perturb: a
                .perturb
                .as_deref()
                .map(haptic_eval::Perturbation::parse)
                .transpose()?
                .unwrap_or_default(),
            ..LoopConfig::default()
        },
        jobs,
        keep_records: logger.is_some(),
    };
    let mut journal = match &a.out {
        Some(dir) => Some(haptic_eval::Journal::open(dir, &cfg, a.resume)?),
        None => None,
    };
    let resumed = journal.as_ref().map_or(0, haptic_eval::Journal::resumed);
    if let (Some(j), true) = (&journal, a.resume && merged.is_none()) {
        if resumed == 0 {
            eprintln!(
                "--resume: no finished trial in {}: running all {}",
                j.dir().display(),
                j.total()
            );
        } else {
            eprintln!(
                "resuming {}: {} of {} trials finished, {} to run",
                j.dir().display(),
                resumed,
                j.total(),
                j.total() - resumed
            );
        }
        if resumed > 0 && logger.is_some() {
            eprintln!(
                "--rerun: the {resumed} resumed trials were run by the interrupted evaluation and are not logged"
            );
        }
    }
    let total = cfg.policies.len() * cfg.scenarios.len() * cfg.trials;
    let pb = trials_bar(total)?;
    pb.set_position(resumed as u64);
    pb.reset_eta();
    let progress = |t: &haptic_eval::TrialResult| {
        pb.inc(1);
        pb.set_message(format!(
            "{} {} #{}: {}",
            t.policy,
            t.task,
            t.trial,
            if t.success { "success" } else { "failure" }
        ));
    };
    if let (Some(total), Some(j)) = (merged, &journal)
        && resumed != j.total()
    {
        anyhow::bail!(
            "the shards hold {total} of the evaluation's {} trials ({resumed} of them readable)",
            j.total(),
        );
    }
    if let (Some((i, n)), Some(j)) = (shard, journal.as_mut()) {
        let ran = haptic_eval::run_shard(&cfg, j, (i, n), &progress)?;
        pb.finish_and_clear();
        let json = serde_json::to_vec_pretty(&serde_json::json!({ "args": shard_command() }))?;
        haptic_common::write_atomic(&j.dir().join(COMMAND_FILE), &json)?;
        let share = (0..j.total()).filter(|p| p % n == i).count();
        eprintln!(
            "shard {i}/{n}: {share} of the evaluation's {} trials are in {} ({ran} run now); `haptic-twin eval merge` the shards' folders for the report",
            j.total(),
            j.dir().display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let rep = match journal.as_mut() {
        Some(j) => haptic_eval::run_journaled(&cfg, j, &progress)?,
        None => haptic_eval::run_with_progress(&cfg, &progress)?,
    };
    pb.finish_and_clear();
    if let Some(mut l) = logger.take() {
        for (t, r) in rep.trials.iter().zip(&rep.records) {
            let Some(r) = r else { continue };
            let s = haptic_tasks::scenario::Scenario::resolve(&t.task)?;
            let prefix = format!("{}_{}_{:03}", t.policy, t.task, t.trial)
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '-' {
                        c
                    } else {
                        '_'
                    }
                })
                .collect::<String>();
            let o = haptic_dataset::record::Outcome {
                scenario: t.task.clone(),
                seed: t.seed,
                success: t.success,
                drop: matches!(t.failure, Some(haptic_eval::FailureKind::Drop)),
                slip: matches!(t.failure, Some(haptic_eval::FailureKind::Slip)),
                damage: matches!(t.failure, Some(haptic_eval::FailureKind::Damage)),
                reason: t.reason.clone(),
                peak_force_n: t.peak_force_n,
                steps: t.steps,
                damage_trace: vec![],
                qpos_hash: t.qpos_hash,
            };
            l.log(&prefix, &s, t.seed, "none", &o, r)?;
        }
        l.finish()?;
    }
    let failed = haptic_eval::check_gates(&rep, &gates)?;
    say!("{}", report::markdown(&rep));
    if let Some(p) = &a.json {
        report::write_json(&rep, p)?;
        eprintln!("wrote {}", p.display());
    }
    if let Some(p) = &a.junit {
        report::write_junit(&rep, &gates, p)?;
        eprintln!("wrote {}", p.display());
    }
    if let Some(dir) = &a.out {
        for p in report::write_all(&rep, &gates, dir)? {
            eprintln!("wrote {}", p.display());
        }
        // the report holds every trial now: the journal has served
        if let Some(j) = journal.take() {
            j.remove()?;
        }
    }
    let t = rep.timing;
    let busy = (t.physics_s + t.inference_s).max(1e-9);
    eprintln!(
        "{} trials{}, {:.0} s simulated in {:.1} s wall on {} job(s) ({:.1}x real time); physics {:.1} s ({:.0}%), inference {:.1} s ({:.0}%, {} chunks, {:.2} ms each)",
        t.trials,
        if resumed > 0 {
            format!(" ({resumed} resumed, with the physics and inference times they took)")
        } else {
            String::new()
        },
        t.simulated_s,
        t.wall_s,
        cfg.jobs,
        t.simulated_s / t.wall_s.max(1e-9),
        t.physics_s,
        100.0 * t.physics_s / busy,
        t.inference_s,
        100.0 * t.inference_s / busy,
        t.chunks,
        1e3 * t.inference_s / (t.chunks.max(1) as f64)
    );
    if failed.is_empty() {
        Ok(ExitCode::SUCCESS)
    } else {
        for f in &failed {
            eprintln!("gate failed: {f}");
        }
        Ok(ExitCode::FAILURE)
    }
}

/// The bar over an evaluation's `total` trials on stderr (hidden when stderr is not a
/// terminal, so logs get the summary lines only); `eval` and `sweep` share it.
pub(crate) fn trials_bar(total: usize) -> Result<ProgressBar> {
    if !std::io::stderr().is_terminal() {
        return Ok(ProgressBar::hidden());
    }
    let pb = ProgressBar::new(total as u64);
    pb.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} trials  ETA {eta}  {msg}",
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?
        .progress_chars("=> "),
    );
    Ok(pb)
}

//! `generate`, `dataset merge` and `reward`: LeRobot v3 datasets and their rewards.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use haptic_dataset::plan::{GenerateSpec, ScenarioCounts};
use haptic_dataset::{Dataset, merge, rewards};
use haptic_reward::{RewardConfig, RewardOutput};
use haptic_tasks::generate;
use indicatif::{ProgressBar, ProgressStyle};

/// `haptic-twin generate`.
#[derive(Args)]
pub struct GenerateArgs {
    /// Scenario name (see scenarios/) or path to a scenario TOML.
    #[arg(long, required_unless_present = "paper", conflicts_with = "paper")]
    pub scenario: Option<String>,
    /// Clean expert episodes.
    #[arg(long, default_value_t = 0)]
    pub success: usize,
    /// Faulty episodes (over-squeeze and under-grip taking turns, per task).
    #[arg(long, default_value_t = 0)]
    pub faulty: usize,
    /// The paper's dataset: jar 70 + 20, waffles 70 + 20, egg 100 + 30 (310 episodes).
    #[arg(long)]
    pub paper: bool,
    /// Seed of the first episode (episode k gets seed + k).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (created; an interrupted run there is resumed).
    #[arg(long)]
    pub out: PathBuf,
    /// Cameras to record: a comma-separated list of top, wrist_left, wrist_right, or none.
    #[arg(long, default_value = "none")]
    pub cameras: String,
    /// Camera frame size, WxH.
    #[arg(long, default_value = "128x128")]
    pub size: String,
    /// Episodes run in parallel (default: the cores available).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Make shard I of N (I from 0); merge shards with `haptic-twin dataset merge`.
    #[arg(long)]
    pub shard: Option<String>,
    /// Execution noise (DART): the right arm's servos get the expert's joint targets
    /// plus a smooth random offset of this standard deviation per joint (degrees),
    /// while the dataset records the expert's targets, so demonstrations show how to
    /// get back to the path. 0 or absent: none (`--paper` too).
    #[arg(long, allow_hyphen_values = true)]
    pub exec_noise: Option<f64>,
    /// Grip excursions: in each clean episode the servo squeezes the carried object
    /// to 1.5-3 times the expert's grip force (at most 70% of the load that damages it) and
    /// eases back while the dataset records the expert's steady command, so
    /// demonstrations show how to get back from an overloaded grasp.
    #[arg(long)]
    pub grip_excursions: bool,
    /// With --rerun/--rerun-connect: how many of this run's first episodes to record.
    #[arg(long, default_value_t = 3)]
    pub rerun_episodes: usize,
    #[command(flatten)]
    pub rerun: crate::cmd_rerun::RerunTarget,
}

/// `haptic-twin reward`.
#[derive(Args)]
pub struct RewardArgs {
    /// The dataset (LeRobot v3 with `observation.tactile`).
    #[arg(long, required_unless_present = "print_config")]
    pub dataset: Option<PathBuf>,
    /// Reward configuration (see `haptic-twin reward --print-config`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Print the default, commented reward.toml and exit.
    #[arg(long)]
    pub print_config: bool,
}

fn parse_size(s: &str) -> Result<(u32, u32)> {
    let (w, h) = s
        .split_once('x')
        .with_context(|| format!("--size `{s}`: expected WxH, e.g. 128x128"))?;
    let (w, h): (u32, u32) = (
        w.parse().with_context(|| format!("--size `{s}`: width"))?,
        h.parse().with_context(|| format!("--size `{s}`: height"))?,
    );
    if !(8..=2048).contains(&w) || !(8..=2048).contains(&h) {
        bail!("--size {w}x{h}: each side must be 8..2048 px");
    }
    Ok((w, h))
}

fn parse_cameras(s: &str) -> Result<Vec<String>> {
    if s == "none" || s.is_empty() {
        return Ok(vec![]);
    }
    let cams: Vec<String> = s.split(',').map(|c| c.trim().to_string()).collect();
    for c in &cams {
        if !haptic_dataset::record::CAMERAS.contains(&c.as_str()) {
            bail!(
                "--cameras: unknown camera `{c}` (allowed: {}, or none)",
                haptic_dataset::record::CAMERAS.join(", ")
            );
        }
    }
    Ok(cams)
}

/// The spec of a `generate` command line.
pub fn generate_spec(a: &GenerateArgs) -> Result<GenerateSpec> {
    let mut spec = if a.paper {
        GenerateSpec::paper(a.seed)
    } else {
        let scenario = a.scenario.clone().unwrap_or_default();
        if a.success + a.faulty == 0 {
            bail!("generate: ask for episodes with --success N and/or --faulty M (or --paper)");
        }
        GenerateSpec {
            scenarios: vec![ScenarioCounts {
                scenario,
                success: a.success,
                faulty: a.faulty,
            }],
            seed: a.seed,
            cameras: vec![],
            width: 128,
            height: 128,
            shard: None,
            exec_noise_deg: 0.0,
            grip_excursions: false,
        }
    };
    if let Some(d) = a.exec_noise {
        if !(d.is_finite() && (0.0..=10.0).contains(&d)) {
            bail!("--exec-noise {d}: must be a number of degrees in 0..10");
        }
        spec.exec_noise_deg = d;
    }
    spec.grip_excursions |= a.grip_excursions;
    spec.cameras = parse_cameras(&a.cameras)?;
    (spec.width, spec.height) = parse_size(&a.size)?;
    spec.shard = a
        .shard
        .as_deref()
        .map(haptic_dataset::plan::parse_shard)
        .transpose()?;
    Ok(spec)
}

pub fn run_generate(a: &GenerateArgs) -> Result<()> {
    let spec = generate_spec(a)?;
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let total = spec.plan()?.len();
    let pb = ProgressBar::new(total as u64);
    pb.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} episodes  {per_sec}  ETA {eta}  {msg}",
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?
        .progress_chars("=> "),
    );
    let tty = std::io::stderr().is_terminal();
    let t0 = Instant::now();
    let stop = AtomicBool::new(false);
    let mut first = true;
    let mut successes = 0usize;
    let mut made = 0usize;
    crate::cmd_rerun::check_target(&a.rerun)?;
    let mut logger = crate::cmd_rerun::open_logger(&a.rerun)?;
    let scenarios: std::collections::BTreeMap<String, haptic_tasks::scenario::Scenario> = spec
        .scenarios
        .iter()
        .map(|c| {
            Ok((
                c.scenario.clone(),
                haptic_tasks::scenario::Scenario::resolve(&c.scenario)?,
            ))
        })
        .collect::<Result<_>>()?;
    let keep = if logger.is_some() {
        a.rerun_episodes
    } else {
        0
    };
    let mut log_err: Option<anyhow::Error> = None;
    let times = generate::generate(&spec, &a.out, jobs, &stop, keep, &mut |p, enc, record| {
        if let (Some(l), Some(r)) = (logger.as_mut(), record)
            && log_err.is_none()
        {
            let prefix = format!("episode_{:06}", p.done - 1);
            if let Err(e) = l.log(
                &prefix,
                &scenarios[&p.episode.scenario],
                p.episode.seed,
                &p.episode.fault,
                &enc.outcome,
                r,
            ) {
                log_err = Some(e);
            }
        }
        if first {
            first = false;
            if p.resumed > 0 {
                eprintln!(
                    "resuming {}: {} of {} episodes already there",
                    a.out.display(),
                    p.resumed,
                    p.total
                );
                pb.set_position(p.resumed as u64);
                pb.reset_eta();
            }
        }
        made += 1;
        successes += p.success as usize;
        pb.set_position(p.done as u64);
        pb.set_message(format!(
            "{} seed {} {}: {}",
            p.episode.scenario, p.episode.seed, p.episode.fault, p.reason
        ));
        if !tty && (p.done % 10 == 0 || p.done == p.total) {
            let rate = made as f64 / t0.elapsed().as_secs_f64().max(1e-9);
            eprintln!(
                "{}/{} episodes, {rate:.2} episodes/s, ETA {:.0} s",
                p.done,
                p.total,
                (p.total - p.done) as f64 / rate.max(1e-9)
            );
        }
    });
    pb.finish_and_clear();
    let times = times.with_context(|| format!("generating into {}", a.out.display()))?;
    if let Some(e) = log_err {
        return Err(e.context("recording for Rerun (the dataset itself is complete)"));
    }
    if let Some(l) = logger {
        l.finish()?;
    }
    let ds = Dataset::open(&a.out)?;
    let secs = t0.elapsed().as_secs_f64();
    say!(
        "{}: {} episodes, {} frames ({} new episodes, {} successes among them, in {:.1} s, {:.2} episodes/s on {jobs} jobs)",
        a.out.display(),
        ds.info().total_episodes,
        ds.info().total_frames,
        made,
        successes,
        secs,
        made as f64 / secs.max(1e-9)
    );
    if made > 0 {
        let st = &times.stages;
        let total = times.simulate_s + times.encode_s + times.write_s;
        let pct = |v: f64| 100.0 * v / total.max(1e-9);
        say!(
            "time by stage, summed over jobs: physics {:.1} s ({:.0}%), tactile {:.1} s ({:.0}%), damage {:.1} s ({:.0}%), rendering {:.1} s ({:.0}%), expert control {:.1} s ({:.0}%), encoding {:.1} s ({:.0}%), writing {:.1} s ({:.0}%)",
            st.physics_s,
            pct(st.physics_s),
            st.tactile_s,
            pct(st.tactile_s),
            st.damage_s,
            pct(st.damage_s),
            st.render_s,
            pct(st.render_s),
            (times.simulate_s - st.physics_s - st.tactile_s - st.damage_s - st.render_s).max(0.0),
            pct(
                (times.simulate_s - st.physics_s - st.tactile_s - st.damage_s - st.render_s)
                    .max(0.0)
            ),
            times.encode_s,
            pct(times.encode_s),
            times.write_s,
            pct(times.write_s)
        );
    }
    Ok(())
}

pub fn run_merge(shards: &[PathBuf], out: &Path) -> Result<()> {
    let refs: Vec<&Path> = shards.iter().map(|p| p.as_path()).collect();
    let n = merge::merge(&refs, out).with_context(|| format!("merging into {}", out.display()))?;
    say!(
        "{}: {n} episodes from {} shards",
        out.display(),
        shards.len()
    );
    Ok(())
}

pub fn run_reward(a: &RewardArgs) -> Result<()> {
    if a.print_config {
        say!("{}", RewardConfig::default_toml());
        return Ok(());
    }
    let cfg = match &a.config {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            RewardConfig::from_toml_str(&text).with_context(|| format!("{}", p.display()))?
        }
        None => RewardConfig::default(),
    };
    let Some(dataset) = &a.dataset else {
        bail!("reward needs --dataset DIR (or --print-config)");
    };
    let ds = Dataset::open(dataset)?;
    let out = rewards::reward_dataset(&ds, &cfg)?;
    if a.json {
        say!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "dataset": dataset,
                "calibration": out.calibration,
                "summary": out.summary,
            }))?
        );
    } else {
        print_summary(&ds, &out);
    }
    Ok(())
}

fn print_summary(ds: &Dataset, out: &RewardOutput) {
    let s = &out.summary;
    say!(
        "{}: {} episodes, {} steps ({} holding, {} slip); wrote {}/",
        ds.root().display(),
        s.episodes,
        s.steps,
        s.holding_steps,
        s.slip_steps,
        ds.root().join(rewards::REWARDS_DIR).display()
    );
    say!(
        "calibration: scale {:.3} N, f in [{:.3}, {:.3}], p_max {:.3}, c_max {:.3}, delta {:.3}, c_op {:.3}, d_f {:.3}",
        out.calibration.scale,
        out.calibration.f_min,
        out.calibration.f_max,
        out.calibration.p_max,
        out.calibration.c_max,
        out.calibration.delta,
        out.calibration.c_op,
        out.calibration.d_f
    );
    say!(
        "{:<10} {:>8} {:>12} {:>10} {:>12}",
        "outcome",
        "episodes",
        "R_episode",
        "risk",
        "mean weight"
    );
    for o in &s.by_outcome {
        let f = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
        say!(
            "{:<10} {:>8} {:>12} {:>10} {:>12}",
            format!("{:?}", o.outcome).to_lowercase(),
            o.episodes,
            f(o.mean_r_episode),
            f(o.mean_risk),
            f(o.mean_weight)
        );
    }
    say!(
        "{:<40} {:>8} {:>9} {:>12} {:>10} {:>12}",
        "task",
        "episodes",
        "successes",
        "R_episode",
        "risk",
        "mean weight"
    );
    for t in &s.by_task {
        let name = ds
            .tasks()
            .get(t.task_index as usize)
            .cloned()
            .unwrap_or_default();
        let name: String = name.chars().take(38).collect();
        say!(
            "{:<40} {:>8} {:>9} {:>12.3} {:>10.3} {:>12.3}",
            name,
            t.episodes,
            t.successes,
            t.mean_r_episode,
            t.mean_risk,
            t.mean_weight
        );
    }
}

/// `haptic-twin dataset bench`: jar episodes per second without cameras at 1 and 2
/// jobs (their ratio), and with the three cameras at 128x128, with each run's split
/// of time by stage. Measured in one run, into temporary folders: the 1-job and 2-job
/// runs alternate for `rounds` rounds (the machine's noise hits both alike) and the
/// medians are reported, with the median of the per-round ratios.
pub fn run_bench(episodes: usize, rounds: usize, camera_episodes: usize, json: bool) -> Result<()> {
    if episodes == 0 || rounds == 0 {
        bail!("dataset bench: --episodes and --rounds must be at least 1");
    }
    let base = std::env::temp_dir().join(format!("haptic-twin-dsbench-{}", std::process::id()));
    let run =
        |label: &str, jobs: usize, cams: &str, n: usize| -> Result<(f64, generate::StageTimes)> {
            let out = base.join(label.replace([' ', ','], "_"));
            let _ = std::fs::remove_dir_all(&out);
            let spec = GenerateSpec {
                scenarios: vec![ScenarioCounts {
                    scenario: "jar".into(),
                    success: n,
                    faulty: 0,
                }],
                seed: 0,
                cameras: parse_cameras(cams)?,
                width: 128,
                height: 128,
                shard: None,
                exec_noise_deg: 0.0,
                grip_excursions: false,
            };
            let t0 = Instant::now();
            let times = generate::generate(
                &spec,
                &out,
                jobs,
                &AtomicBool::new(false),
                0,
                &mut |_, _, _| {},
            )?;
            let secs = t0.elapsed().as_secs_f64();
            let _ = std::fs::remove_dir_all(&out);
            Ok((n as f64 / secs, times))
        };
    let median = |v: Vec<f64>| haptic_common::stats::median(&v).unwrap_or(f64::NAN);
    let (mut one, mut two, mut ratios) = (vec![], vec![], vec![]);
    let (mut t_one, mut t_two) = (
        generate::StageTimes::default(),
        generate::StageTimes::default(),
    );
    for r in 0..rounds {
        let (a, ta) = run("no cameras, 1 job", 1, "none", episodes)?;
        let (b, tb) = run("no cameras, 2 jobs", 2, "none", episodes)?;
        eprintln!(
            "round {}/{rounds}: {a:.2} and {b:.2} episodes/s, {:.2}x",
            r + 1,
            b / a
        );
        one.push(a);
        two.push(b);
        ratios.push(b / a);
        t_one.add(&ta);
        t_two.add(&tb);
    }
    let mut rows = vec![
        ("no cameras, 1 job".to_string(), median(one), t_one),
        ("no cameras, 2 jobs".to_string(), median(two), t_two),
    ];
    if camera_episodes > 0 {
        let (c, tc) = run(
            "3 cameras 128x128, 2 jobs",
            2,
            "top,wrist_left,wrist_right",
            camera_episodes,
        )?;
        rows.push(("3 cameras 128x128, 2 jobs".to_string(), c, tc));
    }
    let _ = std::fs::remove_dir_all(&base);
    let ratio = median(ratios.clone());
    // the cameras' cost: their rate as a share of the same run's no-camera rate
    let camera_share = (rows.len() > 2).then(|| rows[2].1 / rows[1].1);
    // the software rasterizer's thread setting the camera run drew with
    let lp_threads = std::env::var(haptic_sim::camera::LLVMPIPE_THREADS_VAR).ok();
    if json {
        let v: Vec<_> = rows
            .iter()
            .map(|(l, eps, t)| serde_json::json!({"run": l, "episodes_per_s": eps, "times": t}))
            .collect();
        say!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "runs": v,
                "jobs2_over_jobs1": ratio,
                "round_ratios": ratios,
                "cameras_over_no_cameras": camera_share,
                "llvmpipe_threads": lp_threads,
            }))?
        );
        return Ok(());
    }
    say!(
        "jar episodes: {episodes} per run without cameras (median of {rounds} alternated rounds), {camera_episodes} with cameras"
    );
    for (label, eps, t) in &rows {
        let total = t.simulate_s + t.encode_s + t.write_s;
        let pct = |v: f64| 100.0 * v / total.max(1e-9);
        let st = &t.stages;
        say!(
            "{label:<28} {eps:6.2} episodes/s   physics {:.0}%  tactile {:.0}%  damage {:.0}%  rendering {:.0}%  expert {:.0}%  encoding {:.0}%  writing {:.0}%",
            pct(st.physics_s),
            pct(st.tactile_s),
            pct(st.damage_s),
            pct(st.render_s),
            pct((t.simulate_s - st.physics_s - st.tactile_s - st.damage_s - st.render_s).max(0.0)),
            pct(t.encode_s),
            pct(t.write_s)
        );
    }
    say!("2 jobs / 1 job: {ratio:.2}x (median of the rounds' ratios)");
    if let Some(c) = camera_share {
        say!(
            "3 cameras 128x128 / no cameras (2 jobs): {:.1}% of the episode rate",
            100.0 * c
        );
        say!(
            "software rasterizer threads: {}={} (0: draw in the worker's own thread)",
            haptic_sim::camera::LLVMPIPE_THREADS_VAR,
            lp_threads.as_deref().unwrap_or("unset")
        );
    }
    Ok(())
}

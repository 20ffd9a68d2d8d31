//! `haptic-twin`: the command line of the tactile manipulation twin.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

/// `println!` that never panics: a closed pipe (`haptic-twin … | head`) just ends
/// the output.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

mod bench;
mod bench_objects;
mod bench_rerun;
mod cmd_dataset;
mod cmd_dataset_check;
mod cmd_eval;
mod cmd_gallery;
mod cmd_object;
mod cmd_reproduce;
mod cmd_rerun;
mod cmd_serve;
mod cmd_sweep;
mod cmd_train;
mod scenario_arg;

/// candle allocates a fresh buffer for every tensor op. glibc's malloc gave the large
/// ones back to the kernel and page-faulted them in again on the next step: 30% of a
/// training step went to page faults (perf, batch 64). mimalloc keeps them.
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "haptic-twin",
    version,
    about = "Simulation-first digital twin for tactile-aware manipulation (HapticVLA)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The assembled MuJoCo scene.
    Scene {
        #[command(subcommand)]
        action: SceneAction,
    },
    /// Render one camera of a scenario's initial state to a PNG file.
    Render {
        /// Scenario name (see scenarios/) or path to a scenario TOML.
        #[arg(long)]
        scenario: Option<String>,
        /// Camera: top, wrist_left or wrist_right.
        #[arg(long, default_value = "top")]
        camera: String,
        #[arg(short, long)]
        output: PathBuf,
        #[arg(long, default_value_t = 640)]
        width: u32,
        #[arg(long, default_value_t = 480)]
        height: u32,
        /// Multisampling and shadows (pictures for people) instead of the scenario's
        /// `[render]` settings.
        #[arg(long)]
        presentation: bool,
    },
    /// The README gallery: the three cameras at reach, grasp, carry and place of one
    /// expert episode per task, one contact sheet per task.
    Gallery(cmd_gallery::GalleryArgs),
    /// Run one episode and print its outcome.
    Rollout {
        /// Scenario name (see scenarios/) or path to a scenario TOML.
        #[arg(long)]
        scenario: String,
        /// Drive the robot with the scripted expert.
        #[arg(long)]
        expert: bool,
        /// Inject a fault into the expert: over-squeeze, under-grip or mix.
        #[arg(long)]
        fault: Option<String>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        rerun: cmd_rerun::RerunTarget,
    },
    /// The task objects' mechanics: squeeze one between two pads to failure.
    Object {
        #[command(subcommand)]
        action: ObjectAction,
    },
    /// The fingertip tactile pads.
    Tactile {
        #[command(subcommand)]
        action: TactileAction,
    },
    /// Generate expert success and faulty episodes as a LeRobot v3 dataset.
    Generate(cmd_dataset::GenerateArgs),
    /// Dataset tools.
    Dataset {
        #[command(subcommand)]
        action: DatasetAction,
    },
    /// Compute the paper's offline tactile safety reward (§III-A) for a dataset and
    /// write meta/rewards/.
    Reward(cmd_dataset::RewardArgs),
    /// Train a policy on datasets: a flow-matching baseline or an SA-RWFM teacher.
    Train(cmd_train::TrainArgs),
    /// Distil an SA-RWFM teacher into a student that needs no tactile input.
    Distill(cmd_train::DistillArgs),
    /// Policy diagnostics.
    Policy {
        #[command(subcommand)]
        action: PolicyAction,
    },
    /// Score policies in the closed loop on the paper's tasks (tables, chart, gates).
    Eval(cmd_eval::EvalArgs),
    /// Robustness sweeps: policies scored at each point of a grid (one physical
    /// parameter at a time) or a Latin hypercube, a chart per parameter and which
    /// parameter moves each policy most.
    Sweep(cmd_sweep::SweepArgs),
    /// The paper's whole pipeline: dataset, rewards, baseline, teacher, student,
    /// evaluation in sync and async modes, and our tables beside the paper's.
    Reproduce(cmd_reproduce::ReproduceArgs),
    /// Serve a checkpoint over the openpi WebSocket protocol (msgpack + numpy arrays)
    /// for openpi-client, `eval --policy ws://…` or any client of the protocol.
    Serve(cmd_serve::ServeArgs),
    /// Time `serve` on loopback: one request's round trip against the model's own
    /// inference time, as a ratio.
    ServeBench(cmd_serve::ServeBenchArgs),
    /// Replay a dataset episode for the Rerun viewer (3D, tactile maps, plots, rewards).
    View(cmd_rerun::ViewArgs),
    /// Measure physics throughput (prints a table, or JSON).
    Bench {
        #[arg(long)]
        json: bool,
        /// Simulated seconds per measurement.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
    },
}

#[derive(Subcommand)]
enum ObjectAction {
    /// Squeeze each scenario's task object between two of the gripper's pads at
    /// 2 mm/s to failure and back: force against deflection beside the scenario's
    /// reference curve, and the grip window from the loosest slip-free hold to the
    /// first damage (in gripper units and newtons).
    Probe(cmd_object::ProbeArgs),
}

#[derive(Subcommand)]
enum TactileAction {
    /// Press a shape into one pad with a set force and print the taxel map.
    Probe {
        /// sphere (20 mm), box (12 mm flat face), cylinder (12 mm disc) or edge.
        #[arg(long, default_value = "sphere")]
        shape: String,
        /// Pressing force (N).
        #[arg(long)]
        force: f64,
        /// Contact point on the pad, metres from its centre: X along the columns,
        /// Y towards row 0.
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
        offset: Option<Vec<f64>>,
        /// Noise seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        json: bool,
    },
    /// Draw a dataset frame's two tactile maps as a PNG (colour bar in newtons, CoP).
    Show {
        /// A LeRobot v3 dataset with `observation.tactile`.
        #[arg(long)]
        dataset: PathBuf,
        /// Episode index.
        #[arg(long)]
        episode: usize,
        /// Frame index within the episode.
        #[arg(long, conflicts_with = "at")]
        frame: Option<usize>,
        /// `grasp` (mid-grasp: the middle of the longest stretch in which both pads
        /// register) or `peak` (the largest summed reading). Default: grasp.
        #[arg(long)]
        at: Option<String>,
        /// Top of the colour scale (N); the Rerun view's is the sensor's 9 N.
        #[arg(long, default_value_t = 9.0)]
        full_scale: f32,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// How often loaded pads register, per task and episode kind, and how the tactile
    /// reward separates over-squeeze and flags slip.
    Stats {
        /// One of haptic-twin's datasets (outcome metadata and pad forces).
        #[arg(long)]
        dataset: PathBuf,
        /// Reward configuration (default: the built-in one).
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum DatasetAction {
    /// Merge the shards of `generate --shard I/N` runs into one dataset.
    Merge {
        /// Shard datasets, in any order.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Totals, features, tasks and outcomes of a LeRobot v3 dataset (ours or not).
    Info {
        dataset: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Check a dataset's files against the SHA-256 digests recorded when they were
    /// written (`meta/haptic_twin_files.json`); exits 1 naming each file that is
    /// missing, truncated or changed.
    Verify {
        dataset: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Generation throughput: jar episodes/s at 1 and 2 jobs, and with cameras.
    Bench {
        /// Episodes per run without cameras.
        #[arg(long, default_value_t = 16)]
        episodes: usize,
        /// Rounds of (1 job, 2 jobs) runs, alternated; medians are reported.
        #[arg(long, default_value_t = 5)]
        rounds: usize,
        /// Episodes of the run with three cameras (0 skips it).
        #[arg(long, default_value_t = 2)]
        camera_episodes: usize,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum PolicyAction {
    /// Feed a dataset's frames to a policy open loop and report, per task and joint,
    /// the RMS error of its chunks against the demonstrations' (degrees; grippers in
    /// 0..100 units).
    Check(cmd_train::CheckArgs),
    /// Draw learning curves: training and validation loss against steps (from
    /// `NAME.loss.csv`), and closed-loop success against steps when given.
    Curve(cmd_train::CurveArgs),
}

#[derive(Subcommand)]
enum SceneAction {
    /// Write the assembled scene as one standalone MJCF file.
    Export {
        #[arg(long)]
        scenario: Option<String>,
        #[arg(short, long)]
        output: PathBuf,
    },
}

fn main() -> ExitCode {
    // SAFETY: the first statement of `main`: no other thread exists yet.
    unsafe { haptic_sim::camera::prefer_unthreaded_rasterizer() };
    // SAFETY: as above, still before any other thread.
    unsafe { haptic_policy::prefer_unpooled_elementwise() };
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Scene {
            action: SceneAction::Export { scenario, output },
        } => {
            let spec = scenario_arg::scene_for(scenario.as_deref())?;
            haptic_sim::export::export_scene(&spec, &output)
                .with_context(|| format!("exporting the scene to {}", output.display()))?;
            eprintln!("wrote {}", output.display());
        }
        Command::Render {
            scenario,
            camera,
            output,
            width,
            height,
            presentation,
        } => {
            let mut spec = scenario_arg::scene_for(scenario.as_deref())?;
            spec.max_image = (width, height);
            if presentation {
                spec.render = haptic_sim::camera::RenderSpec::presentation();
            }
            let mut twin = haptic_sim::Twin::new(&spec)?;
            let mut rig = haptic_sim::camera::CameraRig::new(&twin, width, height)?;
            let image = rig.render(&mut twin, &camera)?;
            image.save_png(&output)?;
            eprintln!(
                "wrote {} ({width}x{height}, camera `{camera}`)",
                output.display()
            );
        }
        Command::Object {
            action: ObjectAction::Probe(args),
        } => cmd_object::probe(&args)?,
        Command::Tactile {
            action:
                TactileAction::Probe {
                    shape,
                    force,
                    offset,
                    seed,
                    json,
                },
        } => tactile_probe(&shape, force, offset, seed, json)?,
        Command::Tactile {
            action:
                TactileAction::Show {
                    dataset,
                    episode,
                    frame,
                    at,
                    full_scale,
                    output,
                },
        } => tactile_show(&dataset, episode, frame, at.as_deref(), full_scale, &output)?,
        Command::Tactile {
            action:
                TactileAction::Stats {
                    dataset,
                    config,
                    json,
                },
        } => {
            let cfg = match &config {
                Some(p) => {
                    let text = std::fs::read_to_string(p)
                        .with_context(|| format!("reading {}", p.display()))?;
                    haptic_reward::RewardConfig::from_toml_str(&text)
                        .with_context(|| format!("{}", p.display()))?
                }
                None => haptic_reward::RewardConfig::default(),
            };
            let ds = haptic_dataset::Dataset::open(&dataset)?;
            let r = haptic_dataset::touch::measure(&ds, &cfg)?;
            if json {
                say!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                say!("{}", haptic_dataset::touch::table(&r));
            }
        }
        Command::Rollout {
            scenario,
            expert,
            fault,
            seed,
            json,
            rerun,
        } => {
            cmd_rerun::check_target(&rerun)?;
            if !expert {
                anyhow::bail!("rollout needs a driver: pass --expert (policies come with `eval`)");
            }
            let s = haptic_tasks::scenario::Scenario::resolve(&scenario)?;
            let fault: haptic_tasks::expert::Fault = fault.as_deref().unwrap_or("none").parse()?;
            let o = cmd_rerun::run_rollout(&s, seed, fault, &rerun)?;
            if json {
                say!(
                    "{}",
                    serde_json::to_string_pretty(&serde_json::json!({
                        "scenario": o.scenario,
                        "seed": o.seed,
                        "success": o.success,
                        "drop": o.drop,
                        "slip": o.slip,
                        "damage": o.damage,
                        "reason": o.reason,
                        "peak_force_n": o.peak_force_n,
                        "steps": o.steps,
                        "qpos_hash": format!("{:016x}", o.qpos_hash),
                    }))?
                );
            } else {
                say!(
                    "{} seed {}: {} ({}); peak pad force {:.1} N; {} control steps",
                    o.scenario,
                    o.seed,
                    if o.success { "SUCCESS" } else { "FAILURE" },
                    o.reason,
                    o.peak_force_n,
                    o.steps
                );
            }
        }
        Command::Bench { json, seconds } => bench::run(json, seconds)?,
        Command::Gallery(args) => cmd_gallery::run(&args)?,
        Command::Generate(a) => cmd_dataset::run_generate(&a)?,
        Command::Dataset {
            action: DatasetAction::Merge { shards, out },
        } => cmd_dataset::run_merge(&shards, &out)?,
        Command::Dataset {
            action: DatasetAction::Info { dataset, json },
        } => cmd_dataset_check::run_info(&dataset, json)?,
        Command::Dataset {
            action: DatasetAction::Verify { dataset, json },
        } => cmd_dataset_check::run_verify(&dataset, json)?,
        Command::Dataset {
            action:
                DatasetAction::Bench {
                    episodes,
                    rounds,
                    camera_episodes,
                    json,
                },
        } => cmd_dataset::run_bench(episodes, rounds, camera_episodes, json)?,
        Command::Reward(a) => cmd_dataset::run_reward(&a)?,
        Command::Train(a) => cmd_train::run_train(&a)?,
        Command::Distill(a) => cmd_train::run_distill(&a)?,
        Command::Policy {
            action: PolicyAction::Check(a),
        } => cmd_train::run_check(&a)?,
        Command::Policy {
            action: PolicyAction::Curve(a),
        } => cmd_train::run_curve(&a)?,
        Command::Eval(a) => return cmd_eval::run(&a),
        Command::Sweep(a) => cmd_sweep::run(&a)?,
        Command::Reproduce(a) => cmd_reproduce::run_reproduce(&a)?,
        Command::View(a) => cmd_rerun::view(&a)?,
        Command::Serve(a) => cmd_serve::run(&a)?,
        Command::ServeBench(a) => cmd_serve::bench(&a)?,
    }
    Ok(ExitCode::SUCCESS)
}

fn tactile_show(
    dataset: &std::path::Path,
    episode: usize,
    frame: Option<usize>,
    at: Option<&str>,
    full_scale: f32,
    output: &std::path::Path,
) -> Result<()> {
    use haptic_viz::tactile_view::{self, FramePick};
    if !(full_scale > 0.0 && full_scale.is_finite()) {
        anyhow::bail!("--full-scale {full_scale} must be a positive number of newtons");
    }
    let pick = match (frame, at) {
        (Some(f), _) => FramePick::Index(f),
        (None, Some(a)) => a.parse().map_err(anyhow::Error::msg)?,
        (None, None) => FramePick::Grasp,
    };
    let ds = haptic_dataset::Dataset::open(dataset)?;
    let maps = tactile_view::episode_maps(&ds, episode)?;
    let f = tactile_view::pick_frame(&maps, pick).ok_or_else(|| match pick {
        FramePick::Index(i) => {
            anyhow::anyhow!("episode {episode} has {} frames: no frame {i}", maps.len())
        }
        _ => anyhow::anyhow!(
            "episode {episode}: no frame in which both pads register, so no --at {}",
            at.unwrap_or("grasp")
        ),
    })?;
    let fps = ds.info().fps().max(1.0);
    let title = format!(
        "{} episode {episode}, frame {f} (t = {:.2} s)",
        dataset
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        f as f64 / fps
    );
    tactile_view::write_png(&maps[f], &title, full_scale, output)?;
    eprintln!("wrote {} (episode {episode}, frame {f})", output.display());
    Ok(())
}

fn tactile_probe(
    shape: &str,
    force: f64,
    offset: Option<Vec<f64>>,
    seed: u64,
    json: bool,
) -> Result<()> {
    use haptic_sim::probe::{Probe, ProbeShape};
    use haptic_sim::tactile::{TactileConfig, TactileFrame};
    let shape: ProbeShape = shape.parse()?;
    let offset = match offset.as_deref() {
        None => [0.0, 0.0],
        Some([x, y]) => [*x, *y],
        Some(other) => anyhow::bail!("--offset takes two numbers X,Y (m), got {other:?}"),
    };
    if offset.iter().any(|v| v.abs() > 0.011) {
        anyhow::bail!("--offset {offset:?} is off the 22 mm pad (|X|, |Y| <= 0.011 m)");
    }
    let cfg = TactileConfig {
        seed,
        ..TactileConfig::default()
    };
    let frame = Probe::press(shape, force, offset, cfg.clone())?;
    let cop = TactileFrame::cop(&frame.load[0]);
    if json {
        let v = serde_json::json!({
            "shape": format!("{shape:?}").to_lowercase(),
            "map_n": frame.pads[0],
            "load_n": frame.load[0],
            "sum_n": frame.reading_sum(0),
            "load_sum_n": frame.load_sum(0),
            "applied_n": force,
            "solver_normal_n": frame.normal_force[0],
            "cop": cop,
            "activation_n": cfg.activation_n,
            "saturation_n": cfg.saturation_n,
        });
        say!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        say!(
            "{shape:?} pressed with {force} N at ({:.4}, {:.4}) m; pad 0 readings (N), row 0 = proximal edge:",
            offset[0],
            offset[1]
        );
        for row in &frame.pads[0] {
            let cells: Vec<String> = row
                .iter()
                .map(|v| {
                    if *v == 0.0 {
                        "    .".to_string()
                    } else {
                        format!("{v:5.2}")
                    }
                })
                .collect();
            say!("  {}", cells.join(" "));
        }
        say!(
            "sum of readings {:.3} N (taxels under the {} N turn-on threshold read 0); skin load {:.3} N; solver normal force {:.3} N",
            frame.reading_sum(0),
            cfg.activation_n,
            frame.load_sum(0),
            frame.normal_force[0]
        );
        match cop {
            Some([x, y]) => say!("centre of pressure (0..1 grid): ({x:.3}, {y:.3})"),
            None => say!("no contact"),
        }
    }
    Ok(())
}

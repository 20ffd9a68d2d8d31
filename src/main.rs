//! `haptic-twin`: the command line of the tactile manipulation twin.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

mod bench;
mod scenario_arg;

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
    },
    /// Measure physics throughput (prints a table, or JSON).
    Bench {
        #[arg(long)]
        json: bool,
        /// Simulated seconds per measurement.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
    },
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
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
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
        } => {
            let mut spec = scenario_arg::scene_for(scenario.as_deref())?;
            spec.max_image = (width, height);
            let mut twin = haptic_sim::Twin::new(&spec)?;
            let mut rig = haptic_sim::camera::CameraRig::new(&twin, width, height)?;
            let image = rig.render(&mut twin, &camera)?;
            image.save_png(&output)?;
            eprintln!(
                "wrote {} ({width}x{height}, camera `{camera}`)",
                output.display()
            );
        }
        Command::Bench { json, seconds } => bench::run(json, seconds)?,
    }
    Ok(())
}

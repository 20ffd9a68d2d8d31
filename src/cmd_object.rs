//! `haptic-twin object probe`: a scenario's task object squeezed between two of the
//! gripper's pads to failure and back (the `haptic_sim::squeeze` rig), printed as a
//! force–deflection table beside the scenario's reference curve, with the grip window
//! from the loosest slip-free hold to the first damage; written as a chart, the samples
//! (CSV) and the pads' tactile maps at 5 N. Reads scenarios, writes only into `--out`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use haptic_sim::damage::Integrity;
use haptic_sim::squeeze::{self, Squeeze, SqueezeOptions};
use haptic_sim::{ObjectSpec, Side, Twin};
use haptic_tasks::scenario::Scenario;
use haptic_viz::force_curve::{self, ForcePanel};

/// The pads' sliding friction (the pad contact class's; a compliant jar's plates take
/// it over): it sets the loosest hold, m g / 2 μ.
const PAD_MU: f64 = 1.2;

/// LeRobot's SO-101 set-up writes 50 % to the gripper servo's torque limit: 29.4 N a
/// finger at most on the real rig.
const LEROBOT_LIMIT_N: f64 = 0.5 * squeeze::STALL_FORCE_N;

/// Top of the tactile maps' colour scale (N per taxel): 5 N spread over a patch puts
/// 0.1-0.5 N on a taxel, which the sensor's 9 N scale would show all blue.
const TACTILE_SCALE_N: f32 = 0.5;

/// Arguments of `object probe`.
#[derive(clap::Args)]
pub struct ProbeArgs {
    /// Scenario names (see scenarios/) or paths; their task objects are squeezed
    /// (default: jar, waffles, egg).
    #[arg(long)]
    scenario: Vec<String>,
    /// Output folder: squeeze.png (all objects), NAME-squeeze.csv, NAME-tactile.png.
    #[arg(long, default_value = "object-probe")]
    out: PathBuf,
    /// The object's turn about the squeeze (degrees): a jar turned by half a plate
    /// (7.5°) bears on other plates.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    yaw_deg: f64,
    /// Stop loading at this pad force (N) if nothing failed before (at most 58.8 N).
    #[arg(long, default_value_t = 40.0)]
    max_force: f64,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
}

/// One probed object, as printed and written.
#[derive(serde::Serialize)]
struct Probed {
    scenario: String,
    object: String,
    model: Option<haptic_sim::damage::DamageModel>,
    /// Pad force (N) at 1, 2, 3 … mm of deflection across (loading).
    force_at_mm: Vec<(f64, f64)>,
    /// Stiffness across over the first 1 N to 5 N (N/mm).
    stiffness_n_per_mm: Option<f64>,
    hold_n: Option<f64>,
    hold_units: Option<f64>,
    damage_n: Option<f64>,
    damage_mm: Option<f64>,
    damage_units: Option<f64>,
    /// The window between hold and damage in gripper units and newtons.
    window_units: Option<f64>,
    window_n: Option<f64>,
    reason: Option<String>,
    residual_mm: f64,
    unit_mm: f64,
}

/// Runs `object probe`.
pub fn probe(args: &ProbeArgs) -> Result<()> {
    let names = if args.scenario.is_empty() {
        vec!["jar".into(), "waffles".into(), "egg".into()]
    } else {
        args.scenario.clone()
    };
    if !args.yaw_deg.is_finite() {
        bail!("--yaw-deg {} is not a number", args.yaw_deg);
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let opts = SqueezeOptions {
        max_force_n: args.max_force,
        yaw: args.yaw_deg.to_radians(),
        ..SqueezeOptions::default()
    };
    let mut panels = vec![];
    let mut all = vec![];
    for name in &names {
        let scenario = Scenario::resolve(name)?;
        let object = scenario
            .objects
            .iter()
            .find(|o| o.name == scenario.task.object)
            .cloned()
            .with_context(|| format!("{name}: no task object `{}`", scenario.task.object))?;
        // one gripper unit (of LeRobot's 0..100) as each finger's travel
        let twin = Twin::new(&scenario.scene_spec())?;
        let [lo, hi] = twin.target_ranges(Side::Right)?[5];
        let unit_m = (hi - lo) / 100.0 * haptic_sim::robot::PINION_RADIUS;
        let sq = squeeze::squeeze(&object, &opts, unit_m)
            .with_context(|| format!("squeezing `{}` of {name}", object.name))?;
        let probed = summarise(&scenario, &object, &sq);
        write_csv(
            &args.out.join(format!("{}-squeeze.csv", scenario.name)),
            &sq,
        )?;
        if let Some(maps) = &sq.tactile {
            let title = format!(
                "{}: both pads at {:.0} N (N per taxel, scale to {TACTILE_SCALE_N} N)",
                object.name, opts.tactile_at_n
            );
            let path = args.out.join(format!("{}-tactile.png", scenario.name));
            haptic_viz::tactile_view::write_png(maps, &title, TACTILE_SCALE_N, &path)?;
        }
        panels.push(panel(&object, &sq, &probed));
        if !args.json {
            print(&probed, &object);
        }
        all.push(probed);
    }
    let chart = args.out.join("squeeze.png");
    force_curve::write_png(&panels, &chart)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&all)?);
    } else {
        eprintln!("wrote {} and the samples beside it", chart.display());
    }
    Ok(())
}

fn summarise(scenario: &Scenario, object: &ObjectSpec, sq: &Squeeze) -> Probed {
    let loading: Vec<_> = sq.samples.iter().filter(|s| !s.unloading).collect();
    let force_at = |mm: f64| {
        loading
            .iter()
            .find(|s| s.deflection_m * 1e3 >= mm)
            .map(|s| s.force_n)
    };
    let force_at_mm = (1..=12)
        .filter_map(|k| force_at(k as f64).map(|f| (k as f64, f)))
        .collect();
    let at_force = |f: f64| loading.iter().find(|s| s.force_n >= f);
    let stiffness = match (at_force(1.0), at_force(5.0)) {
        (Some(a), Some(b)) if b.deflection_m > a.deflection_m => {
            Some((b.force_n - a.force_n) / ((b.deflection_m - a.deflection_m) * 1e3))
        }
        _ => None,
    };
    let window = sq.window(object.mass, PAD_MU);
    let units = |m: f64| m / sq.unit_m;
    Probed {
        scenario: scenario.name.clone(),
        object: object.name.clone(),
        model: object.damage.clone(),
        force_at_mm,
        stiffness_n_per_mm: stiffness,
        hold_n: window.as_ref().map(|w| w.hold_n),
        hold_units: window.as_ref().map(|w| units(w.hold_m)),
        damage_n: window.as_ref().and_then(|w| w.damage_n),
        damage_mm: sq.failure.map(|i| sq.samples[i].deflection_m * 1e3),
        damage_units: window.as_ref().and_then(|w| w.damage_m.map(units)),
        window_units: window.as_ref().and_then(|w| w.width_m().map(units)),
        window_n: window
            .as_ref()
            .and_then(|w| w.damage_n.map(|d| d - w.hold_n)),
        reason: sq.state.reason.clone(),
        residual_mm: sq.state.residual_m * 1e3,
        unit_mm: sq.unit_m * 1e3,
    }
}

fn print(p: &Probed, object: &ObjectSpec) {
    println!(
        "== {} ({}): squeezed across between two pads",
        p.object, p.scenario
    );
    let reference = object.reference.as_ref();
    let ref_at = |mm: f64| -> Option<f64> {
        let r = reference?;
        let xs = &r.deflection_mm;
        let k = xs.windows(2).position(|w| mm >= w[0] && mm <= w[1])?;
        let (x0, x1) = (xs[k], xs[k + 1]);
        let (f0, f1) = (r.force_n[k], r.force_n[k + 1]);
        Some(if x1 > x0 {
            f0 + (f1 - f0) * (mm - x0) / (x1 - x0)
        } else {
            f1
        })
    };
    println!("  deflection (mm)   twin (N)   reference (N)");
    for (mm, f) in &p.force_at_mm {
        let r = ref_at(*mm).map_or("-".into(), |r| format!("{r:.1}"));
        println!("  {mm:>15.1}   {f:>8.1}   {r:>13}");
    }
    if let Some(k) = p.stiffness_n_per_mm {
        println!("  stiffness across, 1-5 N: {k:.1} N/mm");
    }
    match (&p.reason, p.damage_n, p.damage_mm) {
        (Some(reason), Some(f), Some(mm)) => {
            println!("  first damage at {f:.1} N, {mm:.2} mm across: {reason}")
        }
        _ => println!("  no damage up to the probe's force"),
    }
    println!(
        "  after unloading: {:.2} mm permanent deformation",
        p.residual_mm
    );
    if let (Some(h), Some(hu)) = (p.hold_n, p.hold_units) {
        println!(
            "  loosest hold (m g / 2 mu, mu = {PAD_MU}): {h:.2} N, {hu:.1} units past contact"
        );
    }
    match (p.window_units, p.window_n, p.damage_n) {
        (Some(u), Some(n), Some(d)) => {
            println!(
                "  grip window: {u:.1} gripper units ({:.2} mm a finger), {n:.1} N{}",
                u * p.unit_mm,
                if d > LEROBOT_LIMIT_N {
                    format!("; damage lies above LeRobot's {LEROBOT_LIMIT_N:.1} N limit")
                } else {
                    String::new()
                }
            )
        }
        _ => println!("  grip window: unbounded above (no damage reached)"),
    }
    if let Some(r) = reference {
        println!("  reference: {}", r.source);
    }
}

fn panel(object: &ObjectSpec, sq: &Squeeze, p: &Probed) -> ForcePanel {
    let pts = |unloading: bool| -> Vec<(f64, f64)> {
        sq.samples
            .iter()
            .filter(|s| s.unloading == unloading && s.deflection_m > -0.0005)
            .map(|s| (s.deflection_m * 1e3, s.force_n))
            .collect()
    };
    let failure = sq.failure.map(|i| {
        let s = &sq.samples[i];
        let what = match s.integrity {
            Integrity::Deformed => "dented past tolerance",
            _ => "broke",
        };
        (
            format!("{what}: {:.1} N", s.force_n),
            s.deflection_m * 1e3,
            s.force_n,
        )
    });
    let rigid = if object.damage.as_ref().is_some_and(|d| d.is_compliant()) {
        ""
    } else {
        "; rigid in the twin"
    };
    let subtitle = match (p.window_units, p.window_n) {
        (Some(u), Some(n)) => {
            format!("grip window {u:.1} units, {n:.1} N (hold to damage){rigid}")
        }
        _ => format!("no damage reached: window unbounded{rigid}"),
    };
    let mut levels = vec![(
        format!("LeRobot limit {LEROBOT_LIMIT_N:.1} N"),
        LEROBOT_LIMIT_N,
    )];
    if let Some(h) = p.hold_n {
        levels.push((format!("loosest hold {h:.1} N"), h));
    }
    ForcePanel {
        title: format!("{} ({} kg)", object.name, object.mass),
        subtitle,
        loading: pts(false),
        unloading: pts(true),
        reference: object.reference.as_ref().map(|r| {
            (
                "reference (scenario file)".to_string(),
                r.deflection_mm
                    .iter()
                    .copied()
                    .zip(r.force_n.iter().copied())
                    .collect(),
            )
        }),
        levels,
        failure,
    }
}

fn write_csv(path: &Path, sq: &Squeeze) -> Result<()> {
    haptic_common::fs::write_atomic_with(path, |f| {
        let mut w = csv::Writer::from_writer(f);
        let io = std::io::Error::other;
        w.write_record([
            "t_s",
            "command_mm",
            "deflection_mm",
            "force_n",
            "penetration_mm",
            "plate_mm",
            "residual_mm",
            "integrity",
            "unloading",
        ])
        .map_err(io)?;
        for s in &sq.samples {
            w.write_record([
                format!("{:.4}", s.t),
                format!("{:.4}", s.command_m * 1e3),
                format!("{:.4}", s.deflection_m * 1e3),
                format!("{:.4}", s.force_n),
                format!("{:.4}", s.penetration_m * 1e3),
                format!("{:.4}", s.plate_m * 1e3),
                format!("{:.4}", s.residual_m * 1e3),
                format!("{:?}", s.integrity).to_lowercase(),
                s.unloading.to_string(),
            ])
            .map_err(io)?;
        }
        w.flush()?;
        Ok(())
    })
    .with_context(|| format!("writing {}", path.display()))
}

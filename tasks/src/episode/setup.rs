//! An episode's setup: the scenario's objects randomised for the seed, the twin
//! compiled with its tactile pads and damage trackers, and the settings that change
//! what the servos are sent (tick hook, execution noise, grip offset). Touches the
//! twin only to build it.

use haptic_common::SeededRng;
use haptic_dataset::record::{StageTiming, TACTILE_PER_TICK};
use haptic_sim::damage::{DamageTracker, Integrity};
use haptic_sim::tactile::{TactileArray, TactileConfig};
use haptic_sim::{Side, Twin};

use super::{Episode, ExecNoise, LEFT_HOME, TickHook};
use crate::error::Result;
use crate::scenario::Scenario;
use crate::units::arm_ranges;

/// Draws a uniform number in `[lo, hi]`.
fn uniform(rng: &mut SeededRng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * (rng.uniform_nonzero() - f64::EPSILON).max(0.0)
}

impl Episode {
    /// Randomises the scenario's objects for `seed` and compiles the twin, with the
    /// shipped tactile sensor.
    pub fn new(scenario: &Scenario, seed: u64) -> Result<Self> {
        Self::with_sensor(scenario, seed, &TactileConfig::default())
    }

    /// [`Episode::new`] with the pads read by `sensor` (its `seed` is replaced by the
    /// episode's, so that the noise is the episode's own).
    pub fn with_sensor(scenario: &Scenario, seed: u64, sensor: &TactileConfig) -> Result<Self> {
        let mut rng = SeededRng::new_mixed(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0x5EED);
        let r = &scenario.randomize;
        let mut objects = scenario.objects.clone();
        for o in &mut objects {
            o.pos[0] += uniform(&mut rng, -r.position_m, r.position_m);
            o.pos[1] += uniform(&mut rng, -r.position_m, r.position_m);
            o.yaw += uniform(&mut rng, -r.yaw_rad, r.yaw_rad);
            o.mass *= uniform(&mut rng, r.mass_scale[0], r.mass_scale[1]);
            let k = uniform(&mut rng, r.strength_scale[0], r.strength_scale[1]);
            if let Some(d) = &mut o.damage {
                scale_strength(d, k);
            }
        }
        let mut spec = scenario.scene_spec();
        spec.objects = objects.clone();
        let mut twin = Twin::new(&spec)?;
        if scenario.task.lid.is_none() && twin.sides().contains(&Side::Left) {
            // the single-arm tasks' idle left arm starts where it rests
            twin.set_servo_positions(Side::Left, LEFT_HOME)?;
        }
        let tactile = TactileArray::new(
            &twin,
            TactileConfig {
                seed,
                ..sensor.clone()
            },
        )?
        .with_surfaces(
            &twin,
            &objects
                .iter()
                .filter_map(|o| o.surface.map(|s| (o.name.clone(), s)))
                .collect::<Vec<_>>(),
        )?;
        let mut damage = vec![];
        for o in &objects {
            if let Some(d) = &o.damage {
                damage.push((
                    o.name.clone(),
                    DamageTracker::new(&twin, &o.name, d.clone())?,
                ));
            }
        }
        let substeps = (1.0 / (scenario.control_hz * twin.timestep()))
            .round()
            .max(1.0) as usize;
        let ranges = arm_ranges(&twin)?;
        Ok(Episode {
            scenario: scenario.clone(),
            seed,
            twin,
            tactile,
            damage,
            objects,
            substeps,
            last_frame: None,
            tick_readings: Vec::with_capacity(TACTILE_PER_TICK),
            peak_force_n: 0.0,
            ranges,
            hash: super::state::FNV_OFFSET,
            ticks: 0,
            trace: vec![],
            recorder: None,
            timing: StageTiming::default(),
            step_s: 0.0,
            last_integrity: Integrity::Intact,
            hook: None,
            exec_noise: None,
            grip_offset: 0.0,
            lost_at: None,
            target_log: None,
        })
    }

    /// Calls `hook` at the start of every following tick (see [`TickHook`]).
    pub fn set_tick_hook(&mut self, hook: TickHook) {
        self.hook = Some(hook);
    }

    /// Perturbs the right arm's executed targets from now on (see [`ExecNoise`]);
    /// the recorded actions stay the commanded targets.
    pub fn set_exec_noise(&mut self, noise: ExecNoise) {
        self.exec_noise = Some(noise);
    }

    /// Scales the execution noise (0: off, 1: full) from now on, reached within
    /// [`ExecNoise::RAMP_S`]. No effect without [`Self::set_exec_noise`].
    pub fn set_exec_noise_gain(&mut self, gain: f64) {
        if let Some(n) = &mut self.exec_noise {
            n.goal = gain.clamp(0.0, 1.0);
        }
    }

    /// Keeps the servo targets every following tick runs with (after clamping, noise
    /// and grip offset: what the servos were sent), for [`Self::take_target_log`].
    pub fn log_targets(&mut self) {
        self.target_log = Some(vec![]);
    }

    /// The targets kept since [`Self::log_targets`] (left 6 then right 6, servo
    /// radians, one row per tick; empty when not asked for).
    pub fn take_target_log(&mut self) -> Vec<[f64; 12]> {
        self.target_log.take().unwrap_or_default()
    }

    /// Sends the right gripper this much tighter (servo rad) than commanded from the
    /// next tick on, while the record keeps the command (0: as commanded).
    pub fn set_grip_offset(&mut self, rad: f64) {
        self.grip_offset = rad;
    }
}

/// Scales a damage model's strength by `k`: the load (or deformation onset) at which
/// it fails.
pub fn scale_strength(d: &mut haptic_sim::damage::DamageModel, k: f64) {
    use haptic_sim::damage::DamageModel::*;
    match d {
        Brittle { strength_n, .. } => *strength_n *= k,
        Crushable { crack_n, .. } | CrushablePack { crack_n, .. } => *crack_n *= k,
        // the wall creases later or sooner: the onset sets both its elastic limit and,
        // with the plastic share, the squeeze that dents it past tolerance
        WallPlates { onset_m, .. } => *onset_m *= k,
        ElasticPlastic { yield_n, .. } => *yield_n *= k,
    }
}

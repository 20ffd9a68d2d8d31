//! Episodes: a scenario drawn for a seed, run in the twin at the scenario's control
//! rate, and judged by the paper's success criteria.
//!
//! Each control tick (30 Hz) sets both arms' servo targets, then advances the physics
//! (20 steps at 600 Hz) while the tactile pads sample at 120 Hz and every object's
//! damage is updated at every step. An episode ends with an
//! [`Outcome`](haptic_dataset::record::Outcome).
//!
//! This module holds the [`Episode`] itself and the constants of the tasks; its parts
//! are the setup and randomisation (`setup`), the execution noise (`noise`), the
//! per-tick recorder (`record`), what the episode reads off the twin (`state`),
//! the tick loop (`tick`) and the judging of the outcome (`judge`). They may touch
//! the twin, the tactile array, the damage trackers and the dataset records.

mod judge;
mod noise;
mod record;
mod setup;
mod state;
mod tick;

use haptic_dataset::record::DamageTrace;
use haptic_dataset::record::StageTiming;
use haptic_policy::observation::TactileMaps;
use haptic_sim::damage::{DamageTracker, Integrity};
use haptic_sim::tactile::{PadMap, TactileArray, TactileFrame};
use haptic_sim::{ObjectSpec, Twin};

use crate::error::Result;
use crate::scenario::Scenario;
use crate::units::ArmRanges;

pub use noise::ExecNoise;
pub use record::RecordOptions;
use record::Recorder;
pub use setup::scale_strength;

fn maps_f32(m: &[PadMap; 2]) -> TactileMaps {
    *m
}

/// A carton counts as open past this lid angle (rad, 60°).
pub const LID_OPEN: f64 = std::f64::consts::FRAC_PI_3;

/// A scenario made concrete for one seed: randomised objects in a compiled twin.
pub struct Episode {
    /// The scenario as read, before randomisation.
    pub scenario: Scenario,
    /// The episode's seed (object randomisation, tactile noise).
    pub seed: u64,
    /// The compiled MuJoCo twin holding the randomised objects.
    pub twin: Twin,
    /// The tactile pads on the right gripper's fingers, sampled at 120 Hz.
    pub tactile: TactileArray,
    /// One damage tracker per object with a damage model, by object name.
    pub damage: Vec<(String, DamageTracker)>,
    /// The randomised objects as placed.
    pub objects: Vec<ObjectSpec>,
    /// Physics steps per control tick.
    pub substeps: usize,
    /// Latest tactile frame.
    pub last_frame: Option<TactileFrame>,
    /// The pads' readings sampled during the last control tick, oldest first
    /// (four at 120 Hz and 30 Hz control; see [`Episode::tactile_120hz`]).
    tick_readings: Vec<TactileMaps>,
    /// Largest pad normal force during the episode (N).
    pub peak_force_n: f64,
    /// Servo ranges of both arms, for LeRobot units.
    pub ranges: ArmRanges,
    hash: u64,
    ticks: usize,
    trace: DamageTrace,
    recorder: Option<Recorder>,
    /// Stage wall times (damage and rendering; physics and tactile at take).
    timing: StageTiming,
    /// Wall time inside the physics + sensing loop.
    step_s: f64,
    /// Integrity of the task object at the last tick (to log changes as events).
    last_integrity: Integrity,
    /// Called at the start of every tick with the twin and the tick's index.
    hook: Option<TickHook>,
    /// Perturbation of the right arm's executed targets (see [`ExecNoise`]).
    exec_noise: Option<ExecNoise>,
    /// Closing offset of the right gripper's executed target (servo rad, > 0 is
    /// tighter); the record keeps the commanded target.
    grip_offset: f64,
    /// When the held object first slipped or left the grasp (s of twin time).
    lost_at: Option<f64>,
    /// The servo targets each tick ran with (left 6 then right 6, servo radians),
    /// when asked for ([`Episode::log_targets`]).
    target_log: Option<Vec<[f64; 12]>>,
}

/// A look at the twin at the start of every control tick (tick index from 0), before
/// the tick's targets are set: what the observation of that tick sees.
pub type TickHook = Box<dyn FnMut(&mut Twin, usize) -> Result<()>>;

/// The left arm's resting pose (servo radians): folded back, out of the way. In the
/// single-arm tasks it starts there and the expert holds it there, so a policy that
/// holds its masked (idle) joints at the first observed state commands what the
/// demonstrations did (it used to start at zero and fold on the first ticks, and
/// policies held it at zero, 52-86 degrees from the demonstrations, an arm pose and
/// joint-state input the training data never showed after its first second).
pub const LEFT_HOME: [f64; 6] = [0.0, -1.5, 1.4, 0.9, 0.0, 0.0];

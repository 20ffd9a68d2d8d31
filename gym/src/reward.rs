//! The tactile safety reward `r_t` (paper §III-A) computed online, one step at a
//! time, with `haptic-reward`'s own step functions: the same contact statistics,
//! holding dwell, slip test and six penalty terms that `haptic-twin reward` and
//! `eval`'s report compute offline over a whole episode. Offline, a step whose
//! successor loses both pads with the gripper still closed is re-scored as a slip
//! (`slip_on_contact_loss`); online that correction is added to the step that reveals
//! it, so that an episode's rewards sum to the offline `Σ r_t` (the test below compares
//! the two on clean and faulty expert episodes). The calibration comes from
//! a `calibration.json` (`haptic-twin reward`'s) or, by default, from the scripted
//! expert's clean episodes of the scenario (seeds 0, 1, 2), made once per scenario
//! and process. Touches the twin only to run those expert episodes.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Mutex, OnceLock};

use haptic_reward::calibration::Calibration;
use haptic_reward::config::RewardConfig;
use haptic_reward::contact::{StepContact, TactileFrame, side_deltas};
use haptic_reward::step::{is_slip, step_terms};
use haptic_tasks::expert::{Fault, run_expert_recorded};
use haptic_tasks::scenario::Scenario;

/// Seeds of the expert episodes the default calibration is made from.
pub const CALIBRATION_SEEDS: [u64; 3] = [0, 1, 2];

/// Online `r_t` over one episode.
pub struct OnlineReward {
    cfg: RewardConfig,
    cal: Calibration,
    /// Consecutive frames "closed and touching" (the holding dwell).
    run: u32,
    prev: Option<StepContact>,
    /// The previous step's `r_t` and slip flag, for the contact-loss correction.
    prev_r: f64,
    prev_slip: bool,
}

impl OnlineReward {
    /// A scorer with calibration `cal` and the shipped reward configuration.
    pub fn new(cal: Calibration) -> Self {
        OnlineReward {
            cfg: RewardConfig::default(),
            cal,
            run: 0,
            prev: None,
            prev_r: 0.0,
            prev_slip: false,
        }
    }

    /// Starts a new episode.
    pub fn reset(&mut self) {
        self.run = 0;
        self.prev = None;
        self.prev_r = 0.0;
        self.prev_slip = false;
    }

    /// `r_t` of the frame a step started from (tactile raw N, gripper closing), plus
    /// the previous step's correction when this frame reveals that it slipped.
    pub fn step(&mut self, frame: &TactileFrame, closed: bool) -> f64 {
        let (cfg, cal) = (&self.cfg, &self.cal);
        let mut c = StepContact::new(frame, closed, cal.scale, cfg);
        if c.holding {
            self.run = self.run.saturating_add(1);
            c.holding = self.run >= cfg.holding_dwell;
        } else {
            self.run = 0;
        }
        let mut correction = 0.0;
        if cfg.slip_on_contact_loss
            && closed
            && !c.active.iter().any(|&a| a)
            && let Some(last) = &self.prev
            && last.holding
            && !self.prev_slip
        {
            correction = step_terms(last, true, cal).reward() - self.prev_r;
        }
        let slip = is_slip(&side_deltas(self.prev.as_ref(), &c), cal);
        let r = step_terms(&c, slip, cal).reward();
        self.prev = Some(c);
        self.prev_r = r;
        self.prev_slip = slip;
        r + correction
    }
}

/// The calibration in a `calibration.json` written by `haptic-twin reward`.
pub fn calibration_from_file(path: &Path) -> Result<Calibration, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("reward calibration {}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| {
        format!(
            "reward calibration {}: not a calibration: {e}",
            path.display()
        )
    })
}

/// The default calibration of `scenario`: its expert's clean episodes of
/// [`CALIBRATION_SEEDS`], made the first time and kept for the process.
pub fn expert_calibration(scenario: &Scenario) -> Result<Calibration, String> {
    static CACHE: OnceLock<Mutex<BTreeMap<String, Calibration>>> = OnceLock::new();
    let key = format!("{}\n{:?}", scenario.name, scenario.objects);
    let cache = CACHE.get_or_init(Default::default);
    if let Some(c) = cache.lock().map_err(|e| e.to_string())?.get(&key) {
        return Ok(c.clone());
    }
    let mut inputs = vec![];
    for (i, seed) in CALIBRATION_SEEDS.into_iter().enumerate() {
        let (outcome, record) = run_expert_recorded(
            scenario,
            seed,
            Fault::None,
            Some(haptic_tasks::episode::RecordOptions::default()),
        )
        .map_err(|e| format!("the expert's calibration episode (seed {seed}): {e}"))?;
        inputs.push(record.reward_input(i as i64, 0, &outcome));
    }
    let cal = Calibration::from_dataset(&inputs, &RewardConfig::default())
        .map_err(|e| format!("calibrating the reward on the expert's episodes: {e}"))?;
    cache
        .lock()
        .map_err(|e| e.to_string())?
        .insert(key, cal.clone());
    Ok(cal)
}

#[cfg(test)]
mod tests {
    // tests: a failed unwrap is a failed test
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;
    use haptic_reward::episode::score_episode;

    /// The env's rewards (one `OnlineReward::step` per tick, on the frames eval's
    /// reward input holds, as `Core::step` feeds them) sum to the offline scorer's
    /// `Σ r_t` of the same episode: clean, squeezed too hard, and gripped too lightly
    /// (whose slips and contact losses take the correction path).
    #[test]
    fn online_rewards_sum_to_the_offline_episode() {
        let scenario = Scenario::resolve("jar").unwrap();
        let cal = expert_calibration(&scenario).unwrap();
        let cfg = RewardConfig::default();
        let mut slips = 0;
        for (seed, fault) in [
            (5, Fault::None),
            (6, Fault::OverSqueeze),
            (7, Fault::UnderGrip),
        ] {
            let (outcome, record) = run_expert_recorded(
                &scenario,
                seed,
                fault,
                Some(haptic_tasks::episode::RecordOptions::default()),
            )
            .unwrap();
            let input = record.reward_input(0, 0, &outcome);
            let offline = score_episode(&input, &cfg, &cal);
            let mut online = OnlineReward::new(cal.clone());
            let r: Vec<f64> = input
                .tactile
                .iter()
                .zip(&input.gripper_closed)
                .map(|(f, &c)| online.step(f, c))
                .collect();
            assert_eq!(r.len(), offline.steps.len());
            let sum_on: f64 = r.iter().sum();
            let sum_off: f64 = offline.steps.iter().map(|s| s.r).sum();
            assert!(
                (sum_on - sum_off).abs() <= 1e-9 * sum_off.abs().max(1.0),
                "{fault:?}: online {sum_on} vs offline {sum_off}"
            );
            assert!(sum_off < 0.0, "{fault:?}: a grasp scores some penalty");
            slips += offline.steps.iter().filter(|s| s.slip).count();
        }
        assert!(slips > 0, "the under-grip's slips exercise the slip terms");
    }
}

//! The closed loop's settings: sync or async ([`Mode`]), latency, chunk steps,
//! async threshold and merge weight, temporal ensembling, real-time chunking and the
//! sensor and the physical perturbations ([`LoopConfig`]), with their checks. Pure
//! settings; touches nothing.

use serde::Serialize;

use crate::error::{EvalError, Result};
use crate::perturb::Perturbation;
use crate::sensor::Sensor;

/// How chunks are requested and executed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The robot waits for each chunk, holding its last targets while the latency
    /// passes.
    Sync,
    /// LeRobot's asynchronous inference: the next chunk is requested while the queue
    /// still runs.
    Async,
}

impl std::str::FromStr for Mode {
    type Err = EvalError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "sync" => Ok(Mode::Sync),
            "async" => Ok(Mode::Async),
            o => Err(EvalError::Invalid(format!(
                "unknown --mode `{o}` (allowed: sync, async)"
            ))),
        }
    }
}

/// The closed loop's settings.
#[derive(Debug, Clone, Serialize)]
pub struct LoopConfig {
    /// Sync or async chunk requests (see the module documentation).
    pub mode: Mode,
    /// Inference latency in simulated time (ms).
    pub latency_ms: f64,
    /// sync: steps of each chunk executed before the next request (`None`: all K).
    pub action_steps: Option<usize>,
    /// async: request the next chunk when the queue holds at most this share of K.
    pub threshold: f64,
    /// async: weight of the queued action where chunks overlap (LeRobot: 0.3).
    pub old_weight: f32,
    /// The tactile sensor the policies' trials read (`None`: the shipped table, the
    /// one the datasets were recorded with). The scripted expert reads no taxel: its
    /// trials keep the shipped sensor.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sensor: Option<Sensor>,
    /// sync: temporal ensembling's decay `m` (see the module documentation); needs
    /// `action_steps` shorter than the chunk, so that chunks overlap. Off by default:
    /// for the paper-scale baseline and teacher, chunks every 5-25 ticks ensembled
    /// with m = 0 or 0.5 scored 20-26 and 18-24 of 60 against whole chunks' 25 and 30
    /// (docs/decisions.md#d39).
    pub ensemble: Option<f32>,
    /// async: real-time chunking (see the module documentation).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub rtc: bool,
    /// Real-time chunking's clip on the guidance weight, `β`
    /// (`haptic_policy::rtc::MAX_GUIDANCE`, the paper's 5, by default; 0 samples
    /// unguided, so that only the replacement of the queue is left).
    #[serde(skip_serializing_if = "is_paper_guidance")]
    pub rtc_guidance: f32,
    /// Physical parameters drawn per trial from the trial's seed (`eval --perturb`;
    /// none by default), written as `NAME=MIN..MAX,…`.
    #[serde(
        skip_serializing_if = "Perturbation::is_empty",
        serialize_with = "perturb_text"
    )]
    pub perturb: Perturbation,
}

fn perturb_text<S: serde::Serializer>(p: &Perturbation, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&p.describe())
}

fn is_paper_guidance(b: &f32) -> bool {
    *b == haptic_policy::rtc::MAX_GUIDANCE
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            mode: Mode::Sync,
            latency_ms: 0.0,
            action_steps: None,
            threshold: 0.5,
            old_weight: 0.3,
            sensor: None,
            ensemble: None,
            rtc: false,
            rtc_guidance: haptic_policy::rtc::MAX_GUIDANCE,
            perturb: Perturbation::none(),
        }
    }
}

impl LoopConfig {
    /// Checks the numbers; errors name the setting.
    pub fn validate(&self) -> Result<()> {
        if !(self.latency_ms >= 0.0) || !self.latency_ms.is_finite() {
            return Err(EvalError::Invalid(format!(
                "--latency-ms {}: must be a finite number >= 0",
                self.latency_ms
            )));
        }
        if self.action_steps == Some(0) {
            return Err(EvalError::Invalid("action steps must be at least 1".into()));
        }
        if !(0.0..=1.0).contains(&self.threshold) {
            return Err(EvalError::Invalid(format!(
                "--chunk-threshold {}: must be in 0..1 (a share of the chunk)",
                self.threshold
            )));
        }
        if let Some(m) = self.ensemble {
            if !(m >= 0.0) || !m.is_finite() {
                return Err(EvalError::Invalid(format!(
                    "--ensemble {m}: the decay must be a finite number >= 0"
                )));
            }
            if self.mode != Mode::Sync {
                return Err(EvalError::Invalid(
                    "--ensemble is for the sync loop (async merges its chunks its own way)".into(),
                ));
            }
            if self.action_steps.is_none() {
                return Err(EvalError::Invalid(
                    "--ensemble needs --action-steps k shorter than the chunk, so that chunks overlap"
                        .into(),
                ));
            }
        }
        if self.rtc && self.mode != Mode::Async {
            return Err(EvalError::Invalid(
                "--rtc is for the async loop (sync waits for each chunk: nothing to continue)"
                    .into(),
            ));
        }
        if !haptic_policy::rtc::is_valid_guidance(self.rtc_guidance) {
            return Err(EvalError::Invalid(format!(
                "--rtc-guidance {}: must be a finite number >= 0",
                self.rtc_guidance
            )));
        }
        if !self.rtc && !is_paper_guidance(&self.rtc_guidance) {
            return Err(EvalError::Invalid(
                "--rtc-guidance sets real-time chunking's guidance: it needs --rtc".into(),
            ));
        }
        if !(0.0..=1.0).contains(&self.old_weight) {
            return Err(EvalError::Invalid(format!(
                "async merge weight {}: must be in 0..1",
                self.old_weight
            )));
        }
        Ok(())
    }

    /// Latency in control ticks at `hz`.
    pub fn latency_ticks(&self, hz: f64) -> usize {
        (self.latency_ms * hz / 1000.0 - 1e-9).ceil().max(0.0) as usize
    }
}

//! One finished trial as the journal keeps it (`trials/NNNNNN.json`): everything a
//! [`TrialRun`] holds but the recording, so that a resumed evaluation summarises it
//! exactly as the run that made it would have. Every float is read back bit for bit:
//! an `f64` is written as the text Rust's `{:?}` gives (the shortest that parses back
//! to the same value; `NaN`, `inf`), a NaN of another sign or payload as its bits; the
//! tactile frames as the 32-bit patterns of their non-zero taxels. Pure encoding;
//! touches nothing.

use std::fmt::Write as _;

use haptic_reward::EpisodeInput;
use haptic_reward::contact::{SIDES, TAXEL_COLS, TAXEL_ROWS, TactileFrame};
use serde::{Deserialize, Serialize};

use crate::runner::{FailureKind, RoundTrip, TrialResult, TrialRun, TrialTiming};

/// An `f64` written as text that parses back to the same bits.
#[derive(Debug, Clone, Copy)]
struct Exact(f64);

impl Serialize for Exact {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&f64_text(self.0))
    }
}

impl<'de> Deserialize<'de> for Exact {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        f64_parse(&text)
            .map(Exact)
            .ok_or_else(|| serde::de::Error::custom(format!("`{text}` is not a number")))
    }
}

/// `{:?}` (shortest round trip), or `NaN:BITS` for a NaN other than the canonical one.
fn f64_text(v: f64) -> String {
    if v.is_nan() && v.to_bits() != f64::NAN.to_bits() {
        format!("NaN:{:016x}", v.to_bits())
    } else {
        format!("{v:?}")
    }
}

fn f64_parse(text: &str) -> Option<f64> {
    match text.strip_prefix("NaN:") {
        Some(bits) => u64::from_str_radix(bits, 16).ok().map(f64::from_bits),
        None => text.parse().ok(),
    }
}

/// Taxels of one frame, both pads.
const FRAME_TAXELS: usize = SIDES * TAXEL_ROWS * TAXEL_COLS;

/// A frame as `K:BITS` pairs, space-separated, for each taxel whose `f32` bits are not
/// all zero (`K` = pad · 100 + row · 10 + column; `-0.0` and NaN are kept).
fn frame_text(frame: &TactileFrame) -> String {
    let mut s = String::new();
    for (k, v) in frame.iter().flatten().flatten().enumerate() {
        let bits = v.to_bits();
        if bits != 0 {
            if !s.is_empty() {
                s.push(' ');
            }
            let _ = write!(s, "{k}:{bits:08x}");
        }
    }
    s
}

fn frame_parse(text: &str) -> Result<TactileFrame, String> {
    let mut frame = [[[0.0_f32; TAXEL_COLS]; TAXEL_ROWS]; SIDES];
    for pair in text.split_whitespace() {
        let bad = || format!("tactile taxel `{pair}` is not K:BITS with K < {FRAME_TAXELS}");
        let (k, bits) = pair.split_once(':').ok_or_else(bad)?;
        let k: usize = k.parse().map_err(|_| bad())?;
        let bits = u32::from_str_radix(bits, 16).map_err(|_| bad())?;
        if k >= FRAME_TAXELS {
            return Err(bad());
        }
        let per_side = TAXEL_ROWS * TAXEL_COLS;
        let (side, rest) = (k / per_side, k % per_side);
        frame[side][rest / TAXEL_COLS][rest % TAXEL_COLS] = f32::from_bits(bits);
    }
    Ok(frame)
}

/// The reward stage's input of a trial.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct InputEntry {
    episode_index: i64,
    task_index: i64,
    success: bool,
    drop: bool,
    damage: bool,
    injected_fault: bool,
    /// One `0` or `1` per frame.
    gripper_closed: String,
    /// One [`frame_text`] per frame.
    tactile: Vec<String>,
}

/// Measured round trips of a remote policy's trial.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RoundTripEntry {
    requests: usize,
    mean_ms: Exact,
    max_ms: Exact,
    simulated_ms: Exact,
}

/// One trial's file in the journal.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Entry {
    /// Position in the evaluation's plan (policy, task, trial).
    pub(super) index: usize,
    pub(super) policy: String,
    pub(super) task: String,
    pub(super) trial: usize,
    pub(super) seed: u64,
    success: bool,
    failure: Option<FailureKind>,
    reason: String,
    peak_force_n: Exact,
    steps: usize,
    chunks: usize,
    clamped: usize,
    reward: Option<Exact>,
    /// 16 hex digits.
    qpos_hash: String,
    round_trip_ms: Option<RoundTripEntry>,
    /// The physical parameters the trial drew (`--perturb`), in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    perturbation: Vec<(String, Exact)>,
    /// The trial's measured wall-clock split (s), kept so that a resumed run's timing
    /// adds up the trials it did not run again.
    physics_s: Exact,
    inference_s: Exact,
    rtc_unsupported: bool,
    reward_input: InputEntry,
}

impl Entry {
    /// The entry of trial `index` of the plan.
    pub(super) fn of(index: usize, run: &TrialRun) -> Entry {
        // destructured whole, so that a field added to them cannot be forgotten here
        let TrialRun {
            result,
            reward_input,
            timing,
            record: _,
            rtc_unsupported,
        } = run;
        let TrialResult {
            policy,
            task,
            trial,
            seed,
            success,
            failure,
            reason,
            peak_force_n,
            steps,
            chunks,
            clamped,
            reward,
            qpos_hash,
            round_trip_ms,
            perturbation,
        } = result;
        let EpisodeInput {
            episode_index,
            task_index,
            tactile,
            gripper_closed,
            success: input_success,
            drop,
            damage,
            injected_fault,
        } = reward_input;
        let TrialTiming {
            physics_s,
            inference_s,
        } = timing;
        Entry {
            index,
            policy: policy.clone(),
            task: task.clone(),
            trial: *trial,
            seed: *seed,
            success: *success,
            failure: *failure,
            reason: reason.clone(),
            peak_force_n: Exact(*peak_force_n),
            steps: *steps,
            chunks: *chunks,
            clamped: *clamped,
            reward: reward.map(Exact),
            qpos_hash: format!("{qpos_hash:016x}"),
            round_trip_ms: round_trip_ms.map(|rt| RoundTripEntry {
                requests: rt.requests,
                mean_ms: Exact(rt.mean_ms),
                max_ms: Exact(rt.max_ms),
                simulated_ms: Exact(rt.simulated_ms),
            }),
            perturbation: perturbation
                .iter()
                .map(|(k, v)| (k.clone(), Exact(*v)))
                .collect(),
            physics_s: Exact(*physics_s),
            inference_s: Exact(*inference_s),
            rtc_unsupported: *rtc_unsupported,
            reward_input: InputEntry {
                episode_index: *episode_index,
                task_index: *task_index,
                success: *input_success,
                drop: *drop,
                damage: *damage,
                injected_fault: *injected_fault,
                gripper_closed: gripper_closed
                    .iter()
                    .map(|&c| if c { '1' } else { '0' })
                    .collect(),
                tactile: tactile.iter().map(frame_text).collect(),
            },
        }
    }

    /// The trial back (without its recording); the error says which field is bad.
    pub(super) fn into_run(self) -> Result<TrialRun, String> {
        let qpos_hash = u64::from_str_radix(&self.qpos_hash, 16)
            .map_err(|_| format!("qpos_hash `{}` is not 16 hex digits", self.qpos_hash))?;
        let input = self.reward_input;
        let gripper_closed = input
            .gripper_closed
            .chars()
            .map(|c| match c {
                '0' => Ok(false),
                '1' => Ok(true),
                o => Err(format!("gripper_closed holds `{o}` (allowed: 0, 1)")),
            })
            .collect::<Result<Vec<bool>, String>>()?;
        let tactile = input
            .tactile
            .iter()
            .map(|f| frame_parse(f))
            .collect::<Result<Vec<_>, String>>()?;
        Ok(TrialRun {
            result: TrialResult {
                policy: self.policy,
                task: self.task,
                trial: self.trial,
                seed: self.seed,
                success: self.success,
                failure: self.failure,
                reason: self.reason,
                peak_force_n: self.peak_force_n.0,
                steps: self.steps,
                chunks: self.chunks,
                clamped: self.clamped,
                reward: self.reward.map(|r| r.0),
                qpos_hash,
                round_trip_ms: self.round_trip_ms.map(|rt| RoundTrip {
                    requests: rt.requests,
                    mean_ms: rt.mean_ms.0,
                    max_ms: rt.max_ms.0,
                    simulated_ms: rt.simulated_ms.0,
                }),
                perturbation: self
                    .perturbation
                    .into_iter()
                    .map(|(k, v)| (k, v.0))
                    .collect(),
            },
            reward_input: EpisodeInput {
                episode_index: input.episode_index,
                task_index: input.task_index,
                tactile,
                gripper_closed,
                success: input.success,
                drop: input.drop,
                damage: input.damage,
                injected_fault: input.injected_fault,
            },
            timing: TrialTiming {
                physics_s: self.physics_s.0,
                inference_s: self.inference_s.0,
            },
            record: None,
            rtc_unsupported: self.rtc_unsupported,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;

    fn odd_floats() -> Vec<f64> {
        vec![
            0.0,
            -0.0,
            0.1,
            1.0 / 3.0,
            2.0_f64.sqrt(),
            1e300,
            -1e-300,
            f64::MIN_POSITIVE / 3.0,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff0_0000_0000_0001),
            0.300_000_000_000_000_04,
        ]
    }

    #[test]
    fn every_f64_comes_back_bit_for_bit() {
        for v in odd_floats() {
            let back = f64_parse(&f64_text(v)).unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{v:?} as {}", f64_text(v));
            // and through serde_json, as the journal reads it
            let json = serde_json::to_string(&Exact(v)).unwrap();
            let e: Exact = serde_json::from_str(&json).unwrap();
            assert_eq!(e.0.to_bits(), v.to_bits(), "{json}");
        }
        assert!(f64_parse("1.5x").is_none());
    }

    fn run() -> TrialRun {
        let mut frame = [[[0.0_f32; TAXEL_COLS]; TAXEL_ROWS]; SIDES];
        frame[0][0][0] = 0.1;
        frame[0][3][7] = -0.0;
        frame[1][9][9] = f32::NAN;
        frame[1][2][5] = 8.999_999;
        frame[1][0][1] = f32::MIN_POSITIVE / 7.0;
        frame[0][5][5] = f32::INFINITY;
        TrialRun {
            result: TrialResult {
                policy: "p, \"q\"".into(),
                task: "jar".into(),
                trial: 3,
                seed: u64::MAX,
                success: false,
                failure: Some(FailureKind::PolicyError),
                reason: "policy_error: timeout\nnext line".into(),
                peak_force_n: 1.0 / 3.0,
                steps: 241,
                chunks: 5,
                clamped: 2,
                reward: Some(-0.0),
                qpos_hash: 0xdead_beef_0123_4567,
                round_trip_ms: Some(RoundTrip {
                    requests: 5,
                    mean_ms: 0.1 + 0.2,
                    max_ms: f64::NAN,
                    simulated_ms: 33.3,
                }),
                perturbation: vec![("friction".into(), 0.1 + 0.7), ("latency_ms".into(), -0.0)],
            },
            reward_input: EpisodeInput {
                episode_index: -4,
                task_index: 2,
                tactile: vec![frame, [[[0.0; TAXEL_COLS]; TAXEL_ROWS]; SIDES], frame],
                gripper_closed: vec![false, true, true],
                success: false,
                drop: true,
                damage: false,
                injected_fault: true,
            },
            timing: TrialTiming {
                physics_s: 0.123_456_789_012_345_67,
                inference_s: 1e-9,
            },
            record: None,
            rtc_unsupported: true,
        }
    }

    #[test]
    fn a_trial_comes_back_whole() {
        let r = run();
        let json = serde_json::to_vec_pretty(&Entry::of(17, &r)).unwrap();
        let e: Entry = serde_json::from_slice(&json).unwrap();
        assert_eq!(e.index, 17);
        let b = e.into_run().unwrap();
        // NaN is not equal to itself: NaN fields compare by their bits
        let rt = |x: &TrialRun| x.result.round_trip_ms.map(|rt| rt.max_ms.to_bits());
        assert_eq!(rt(&b), rt(&r));
        let mut rr = r.result.clone();
        let mut br = b.result.clone();
        rr.round_trip_ms = None;
        br.round_trip_ms = None;
        assert_eq!(br, rr);
        assert_eq!(
            b.result
                .round_trip_ms
                .map(|t| (t.requests, t.mean_ms, t.simulated_ms)),
            r.result
                .round_trip_ms
                .map(|t| (t.requests, t.mean_ms, t.simulated_ms))
        );
        let bits = |x: &EpisodeInput| -> Vec<u32> {
            x.tactile
                .iter()
                .flatten()
                .flatten()
                .flatten()
                .map(|v| v.to_bits())
                .collect()
        };
        assert_eq!(bits(&b.reward_input), bits(&r.reward_input));
        let mut bi = b.reward_input.clone();
        let mut ri = r.reward_input.clone();
        bi.tactile.clear();
        ri.tactile.clear();
        assert_eq!(bi, ri);
        assert_eq!(b.timing, r.timing);
        assert_eq!(b.rtc_unsupported, r.rtc_unsupported);
        assert!(b.record.is_none());
    }

    #[test]
    fn a_bad_field_is_named() {
        let mut e = Entry::of(0, &run());
        e.reward_input.tactile[0] = "200:3f800000".into();
        assert!(e.into_run().unwrap_err().contains("taxel `200:3f800000`"));
        let mut e = Entry::of(0, &run());
        e.reward_input.gripper_closed = "01x".into();
        assert!(e.into_run().unwrap_err().contains("gripper_closed"));
        let mut e = Entry::of(0, &run());
        e.qpos_hash = "zz".into();
        assert!(e.into_run().unwrap_err().contains("qpos_hash"));
    }
}

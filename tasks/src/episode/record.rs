//! The per-tick recorder: what an episode records ([`RecordOptions`]), the frame
//! records it fills (the observation half before each tick's targets are set), its
//! events (phases, integrity changes) and the stage timings. Touches the twin only to
//! read it and to render the recorded cameras.

use haptic_dataset::record::{CAMERAS, EpisodeEvent, EpisodeRecord, FrameRecord};
use haptic_policy::observation::BIMANUAL_DOF;
use haptic_sim::camera::CameraRig;

use super::Episode;
use crate::error::Result;

/// What an episode records at each control tick (see [`Episode::record`]).
#[derive(Debug, Clone, Default)]
pub struct RecordOptions {
    /// Cameras to render at each tick (names from [`CAMERAS`]); empty for none.
    pub cameras: Vec<String>,
    /// Camera frame width (px).
    pub width: u32,
    /// Camera frame height (px).
    pub height: u32,
    /// Also keep every body's world pose at each tick (for 3D replays).
    pub body_poses: bool,
}

pub(super) struct Recorder {
    pub(super) opts: RecordOptions,
    pub(super) rig: Option<CameraRig>,
    pub(super) record: EpisodeRecord,
}

impl Episode {
    /// Starts recording a [`FrameRecord`] at every control tick (call before the
    /// first tick). Camera names are checked here.
    pub fn record(&mut self, opts: RecordOptions) -> Result<()> {
        let rig = if opts.cameras.is_empty() {
            None
        } else {
            for c in &opts.cameras {
                if !CAMERAS.contains(&c.as_str()) {
                    return Err(crate::TaskError::Invalid(format!(
                        "unknown camera `{c}` (allowed: {})",
                        CAMERAS.join(", ")
                    )));
                }
            }
            Some(CameraRig::new(&self.twin, opts.width, opts.height)?)
        };
        self.recorder = Some(Recorder {
            rig,
            record: EpisodeRecord {
                fps: self.scenario.control_hz,
                cameras: opts.cameras.clone(),
                ..EpisodeRecord::default()
            },
            opts,
        });
        Ok(())
    }

    /// The recording so far (empty when [`Episode::record`] was not called).
    pub fn take_record(&mut self) -> EpisodeRecord {
        let mut rec = self.recorder.take().map(|r| r.record).unwrap_or_default();
        rec.timing = self.timing;
        rec.timing.tactile_s = self.tactile.sensing_seconds();
        rec.timing.physics_s = (self.step_s - rec.timing.tactile_s).max(0.0);
        rec
    }

    /// Notes that the held object slipped or left the grasp now (the first time
    /// counts): the judge names the earlier of this and the object's damage.
    pub fn note_loss(&mut self) {
        if self.lost_at.is_none() {
            self.lost_at = Some(self.twin.time());
        }
    }

    /// Notes an event at the current tick in the recording (no-op when not recording).
    pub fn note_event(&mut self, kind: &str, detail: impl Into<String>) {
        let frame = self.ticks.saturating_sub(1);
        if let Some(r) = &mut self.recorder {
            r.record.events.push(EpisodeEvent {
                frame,
                kind: kind.into(),
                detail: detail.into(),
            });
        }
    }

    /// Notes that the scripted expert starts phase `name` with the next tick (an event
    /// of kind `phase` at the next frame; no-op when not recording).
    pub fn note_phase(&mut self, name: &str) {
        let frame = self.ticks;
        if let Some(r) = &mut self.recorder {
            r.record.events.push(EpisodeEvent {
                frame,
                kind: "phase".into(),
                detail: name.into(),
            });
        }
    }

    /// The observation half of a frame record, before the tick's targets are set.
    pub(super) fn capture(&mut self) -> Result<()> {
        let Some(mut rec) = self.recorder.take() else {
            return Ok(());
        };
        let result = self.capture_into(&mut rec);
        self.recorder = Some(rec);
        result
    }

    fn capture_into(&mut self, rec: &mut Recorder) -> Result<()> {
        let (tactile, tactile_load) = self.tactile_maps();
        let t120 = self.tactile_120hz();
        let mut images = vec![];
        if let Some(rig) = &mut rec.rig {
            let t0 = std::time::Instant::now();
            for c in &rec.opts.cameras {
                images.push(rig.render(&mut self.twin, c)?);
            }
            self.timing.render_s += t0.elapsed().as_secs_f64();
        }
        let body_poses = if rec.opts.body_poses {
            let d = self.twin.data();
            d.xpos()
                .iter()
                .zip(d.xquat())
                .map(|(p, q)| [p[0], p[1], p[2], q[0], q[1], q[2], q[3]].map(|v| v as f32))
                .collect()
        } else {
            vec![]
        };
        let f = self.last_frame.as_ref();
        rec.record.frames.push(FrameRecord {
            timestamp: self.twin.time(),
            state: self.joint_state()?,
            action: [0.0; BIMANUAL_DOF],
            tactile,
            tactile_load,
            tactile_120hz: t120,
            pad_force: f.map_or([0.0; 2], |f| f.normal_force.map(|v| v as f32)),
            slip_speed: f.map_or([0.0; 2], |f| [f.max_slip(0) as f32, f.max_slip(1) as f32]),
            object_pose: self.object_pose()?,
            environment_state: self.environment_state()?,
            damage: self.trace.last().copied().unwrap_or(0.0),
            images,
            body_poses,
        });
        Ok(())
    }
}

//! The tick loop: one control tick sets both arms' targets (with the execution noise
//! and grip offset on the right arm's executed ones), advances the physics with the
//! tactile pads and damage trackers, and keeps the qpos digest, the damage trace,
//! the integrity events and (when asked) the targets sent. Touches the twin.

use haptic_sim::Side;

use super::state::fnv_qpos;
use super::{Episode, maps_f32};
use crate::error::Result;
use crate::units::to_lerobot;

impl Episode {
    /// One control tick: apply targets (servo radians) and advance the physics.
    pub fn tick(&mut self, left: Option<[f64; 6]>, right: [f64; 6]) -> Result<()> {
        if let Some(hook) = &mut self.hook {
            hook(&mut self.twin, self.ticks)?;
        }
        self.capture()?;
        if let Some(l) = left {
            self.twin.set_targets(Side::Left, l)?;
        }
        let commanded = self.twin.set_targets(Side::Right, right)?;
        if self.exec_noise.is_some() || self.grip_offset != 0.0 {
            let mut executed = commanded;
            if let Some(noise) = &mut self.exec_noise {
                let offset = noise.advance(1.0 / self.scenario.control_hz);
                for (q, d) in executed.iter_mut().zip(offset) {
                    *q += d;
                }
            }
            executed[5] -= self.grip_offset;
            self.twin.set_targets(Side::Right, executed)?;
        }
        if let Some(log) = &mut self.target_log {
            let (l, r) = (
                self.twin.targets(Side::Left)?,
                self.twin.targets(Side::Right)?,
            );
            log.push(std::array::from_fn(|k| if k < 6 { l[k] } else { r[k - 6] }));
        }
        if self.recorder.is_some() {
            let action = to_lerobot(&self.ranges, self.twin.targets(Side::Left)?, commanded);
            if let Some(fr) = self
                .recorder
                .as_mut()
                .and_then(|r| r.record.frames.last_mut())
            {
                fr.action = action;
            }
        }
        self.tick_readings.clear();
        for _ in 0..self.substeps {
            let t0 = std::time::Instant::now();
            let frames = self.tactile.step(&mut self.twin);
            let t1 = std::time::Instant::now();
            self.step_s += (t1 - t0).as_secs_f64();
            for f in frames {
                self.peak_force_n = self
                    .peak_force_n
                    .max(f.normal_force[0].max(f.normal_force[1]));
                self.tick_readings.push(maps_f32(&f.pads));
                self.last_frame = Some(f);
            }
            for (_, d) in &mut self.damage {
                d.update(&mut self.twin);
            }
            self.timing.damage_s += t1.elapsed().as_secs_f64();
        }
        self.twin.check_stable()?;
        self.hash = fnv_qpos(self.hash, self.twin.data().qpos());
        let name = self.scenario.task.object.clone();
        let state = self
            .damage
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, d)| d.state().clone());
        self.trace
            .push(state.as_ref().map_or(0.0, |s| s.damage) as f32);
        self.ticks += 1;
        if let Some(s) = state
            && s.integrity != self.last_integrity
        {
            self.last_integrity = s.integrity;
            let kind = format!("{:?}", s.integrity).to_lowercase();
            self.note_event(&kind, s.reason.unwrap_or_default());
        }
        Ok(())
    }
}

//! Judging an episode by the paper's success criteria: the task object intact, at
//! rest inside the target region, the carton open (the egg task), without drop or
//! slip, within the time limit. Reads the twin only.

use haptic_dataset::record::Outcome;
use haptic_sim::damage::Integrity;

use super::{Episode, LID_OPEN};
use crate::error::Result;

impl Episode {
    /// Judges the episode: the object intact, at rest inside the target region.
    pub fn judge(&self, drop: bool, slip: bool) -> Result<Outcome> {
        let obj = self.task_object();
        let name = obj.name.clone();
        let pos = self.object_pos(&name)?;
        let speed = self.object_speed(&name)?;
        let t = &self.scenario.task;
        let inside = (pos[0] - t.target_centre[0]).abs() <= t.target_half[0]
            && (pos[1] - t.target_centre[1]).abs() <= t.target_half[1];
        let state = self
            .damage
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, d)| d.state().clone());
        let damaged = state
            .as_ref()
            .is_some_and(|s| s.integrity != Integrity::Intact);
        let resting = speed < 0.05 && pos[2] < obj.pos[2] + 0.02;
        let lid_open = match &t.lid {
            Some(c) => self.lid_angle(c)? > LID_OPEN,
            None => true,
        };
        // the earlier failure names the episode: a jar that slipped out of a weak grip
        // and was dented as the fingers dragged it failed by the slip
        let damaged_first = state.as_ref().is_some_and(|s| {
            s.failed_at
                .is_none_or(|t| self.lost_at.is_none_or(|lost| t <= lost))
        });
        let damage_reason = || {
            state
                .as_ref()
                .and_then(|s| s.reason.clone())
                .unwrap_or_else(|| "damaged".into())
        };
        let reason = if damaged && damaged_first {
            damage_reason()
        } else if drop {
            "dropped before release".into()
        } else if slip {
            "slipped in the grasp".into()
        } else if damaged {
            damage_reason()
        } else if !lid_open {
            "the carton was not opened".into()
        } else if !inside {
            format!(
                "misplaced: ended at ({:.3}, {:.3}), target ({:.3}, {:.3}) +- ({:.3}, {:.3})",
                pos[0],
                pos[1],
                t.target_centre[0],
                t.target_centre[1],
                t.target_half[0],
                t.target_half[1]
            )
        } else if !resting {
            format!(
                "not at rest in the target (z {:.3} m, {:.3} m/s)",
                pos[2], speed
            )
        } else if self.timed_out() {
            "timeout".into()
        } else {
            "placed intact".into()
        };
        Ok(Outcome {
            scenario: self.scenario.name.clone(),
            seed: self.seed,
            success: !damaged
                && !drop
                && !slip
                && lid_open
                && inside
                && resting
                && !self.timed_out(),
            drop,
            slip,
            damage: damaged,
            reason,
            peak_force_n: self.peak_force_n,
            steps: self.ticks,
            damage_trace: self.trace.clone(),
            qpos_hash: self.hash,
        })
    }
}

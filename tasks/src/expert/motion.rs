//! The expert's per-tick motion: the state of a run ([`Run`]), straight-line and
//! joint-space moves on inverse kinematics, the grip force regulation and the grip
//! excursion while holding, and the grasp's approach and closing axes. Touches the
//! twin through the episode.

use haptic_sim::kinematics::ToolTarget;
use haptic_sim::{Shape, Side};

use super::fault::{Excursion, Fault};
use super::{CLOSE_STEP, PALM_CLEARANCE_M, SIDE_TILT, SPEED};
use crate::episode::{Episode, ExecNoise, LEFT_HOME};
use crate::error::{Result, TaskError};
use crate::grasp::GraspWatch;

pub(super) struct Run {
    pub(super) ep: Episode,
    /// Right arm joint seed and current targets (servo radians).
    pub(super) q: [f64; 5],
    pub(super) grip: f64,
    pub(super) open: f64,
    pub(super) approach: [f64; 3],
    pub(super) closing: [f64; 3],
    pub(super) force_goal: f64,
    pub(super) fault: Fault,
    /// Slips and drops of the held object.
    pub(super) watch: GraspWatch,
    /// The arm's base position, for side grasps (approach recomputed radially).
    pub(super) side_base: Option<[f64; 3]>,
    /// The last tool position aimed at. With execution noise the moves start from
    /// it, the expert's own path, rather than from the displaced measured tool.
    pub(super) aimed: Option<[f64; 3]>,
    pub(super) noisy: bool,
    /// A planned squeeze-and-relax of the executed grip while carrying.
    pub(super) excursion: Option<Excursion>,
}

/// Side approach at `p`: outwards from the arm's base, tilted down so the wrist stays
/// above the table near the base.
pub(super) fn side_approach(base: [f64; 3], p: [f64; 3]) -> [f64; 3] {
    let (dx, dy) = (p[0] - base[0], p[1] - base[1]);
    let n = (dx * dx + dy * dy).sqrt().max(1e-9);
    let (c, s) = (SIDE_TILT.cos(), SIDE_TILT.sin());
    [c * dx / n, c * dy / n, -s]
}

impl Run {
    pub(super) fn tool(&self) -> Result<[f64; 3]> {
        Ok(self.ep.twin.tool_pose(Side::Right)?.0)
    }

    pub(super) fn targets(&self) -> [f64; 6] {
        [
            self.q[0], self.q[1], self.q[2], self.q[3], self.q[4], self.grip,
        ]
    }

    /// Notes the start of a phase (an event at the next frame) and sets the phase's
    /// share of the execution noise, if any: on while reaching (fading out at the
    /// reach's end, see [`Self::move_joints_to`]), none from the approach on, so the
    /// fingers close where the expert meant them to. (Measured with 1.5 degrees, of
    /// the 240 clean demonstrations: noise also on while holding, 28 failed — jars and
    /// eggs dropped or slipped, waffles cracked; at half on the approach, 19 failed —
    /// off-centre grasps; fading over the approach's start, 8 waffle packs cracked —
    /// the displaced palm stopped the approach early, 7 mm high. The noiseless expert
    /// fails none.)
    pub(super) fn phase(&mut self, name: &str) {
        self.ep.note_phase(name);
        let gain = match name {
            "reach" => 1.0,
            _ => 0.0,
        };
        self.ep.set_exec_noise_gain(gain);
    }

    pub(super) fn tick(&mut self) -> Result<()> {
        let t = self.targets();
        self.ep.tick(Some(LEFT_HOME), t)?;
        self.watch_grasp()
    }

    /// While holding: has the object slid or left the grasp?
    fn watch_grasp(&mut self) -> Result<()> {
        self.watch.check(&mut self.ep)
    }

    /// Regulates the grip towards the force goal (or squeezes, for the fault).
    pub(super) fn regulate(&mut self) {
        let f = self.ep.grip_force();
        let [fa, fb] = self.ep.pad_forces();
        if fa.min(fb) < (0.5 * self.force_goal).min(0.2) {
            // not held between both pads yet: close quickly
            self.grip = (self.grip - 4.0 * CLOSE_STEP).max(0.0);
        } else if self.fault == Fault::OverSqueeze {
            self.grip = (self.grip - 3.0 * CLOSE_STEP).max(0.0);
        } else if f < self.force_goal {
            self.grip = (self.grip - CLOSE_STEP).max(0.0);
        } else if f > 1.3 * self.force_goal {
            self.grip += 0.5 * CLOSE_STEP;
        }
    }

    /// Moves the tool in a straight line to `goal` (joint targets from IK each tick).
    pub(super) fn move_to(&mut self, goal: [f64; 3], holding: bool) -> Result<()> {
        self.move_at(goal, holding, SPEED, None)
    }

    /// [`Self::move_to`] at `speed` (m/s); with `palm = (palm geom, the object's
    /// geoms)` the move ends early once the palm comes within [`PALM_CLEARANCE_M`] of
    /// the object (the nearest of its geoms: a compliant object's plates).
    pub(super) fn move_at(
        &mut self,
        goal: [f64; 3],
        holding: bool,
        speed: f64,
        palm: Option<(usize, &[usize])>,
    ) -> Result<()> {
        let start = match self.aimed {
            Some(p) if self.noisy => p,
            _ => self.tool()?,
        };
        let dist = ((goal[0] - start[0]).powi(2)
            + (goal[1] - start[1]).powi(2)
            + (goal[2] - start[2]).powi(2))
        .sqrt();
        let ticks = ((dist / speed) * self.ep.scenario.control_hz)
            .ceil()
            .max(8.0) as usize;
        for k in 1..=ticks {
            let a = k as f64 / ticks as f64;
            let s = a * a * (3.0 - 2.0 * a);
            let p = [0, 1, 2].map(|i| start[i] + s * (goal[i] - start[i]));
            self.aim(p)?;
            if holding {
                self.hold();
            }
            self.tick()?;
            if self.ep.timed_out() {
                break;
            }
            if let Some((a, object)) = palm {
                let gap = object
                    .iter()
                    .map(|&b| self.ep.twin.data_mut().geom_distance(a, b, 0.05, None))
                    .fold(f64::INFINITY, f64::min);
                if gap < PALM_CLEARANCE_M {
                    if std::env::var_os("HAPTIC_TWIN_DEBUG_EXPERT").is_some() {
                        eprintln!("approach: palm {gap:.4} m from the object at {k}/{ticks}");
                    }
                    break;
                }
            }
        }
        // settle on the goal
        for _ in 0..6 {
            if holding {
                self.hold();
            }
            self.tick()?;
        }
        Ok(())
    }

    /// One tick of holding: the grip excursion's, if one is under way, otherwise the
    /// force regulation's.
    fn hold(&mut self) {
        let force = self.ep.grip_force();
        if let Some(x) = &mut self.excursion {
            let active = x.step(force);
            self.ep.set_grip_offset(x.offset);
            if active {
                return;
            }
        }
        self.regulate();
    }

    /// Moves in joint space to the IK solution at `goal` (for the first reach, when
    /// the tool must also turn to the grasp orientation).
    pub(super) fn move_joints_to(&mut self, goal: [f64; 3]) -> Result<()> {
        let target = ToolTarget {
            pos: goal,
            approach: Some(self.approach),
            closing: Some(self.closing),
        };
        let seeds = [
            self.q,
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.3, 0.0, 1.2, 1.5],
            [0.0, 0.3, 0.0, 1.2, -1.5],
            [0.0, -0.3, 0.8, 0.5, 1.5],
        ];
        let mut best: Option<haptic_sim::kinematics::IkSolution> = None;
        for seed in seeds {
            let sol = self
                .ep
                .twin
                .solve_ik_best_effort(Side::Right, &target, Some(seed))?;
            if best.is_none_or(|b| sol.pos_err + 0.05 * sol.rot_err < b.pos_err + 0.05 * b.rot_err)
            {
                best = Some(sol);
            }
        }
        let sol = best.ok_or_else(|| TaskError::Invalid("expert: no IK seed".into()))?;
        if sol.pos_err > 0.003 || sol.rot_err > 0.05 {
            return Err(TaskError::Invalid(format!(
                "expert: pre-grasp {goal:?} out of reach ({:.1} mm, {:.1} deg off)",
                sol.pos_err * 1e3,
                sol.rot_err.to_degrees()
            )));
        }
        let start = self.q;
        let hz = self.ep.scenario.control_hz;
        let ticks = (1.5 * hz) as usize;
        // execution noise fades out over the move's last ticks (and the settling),
        // so the next move starts on the expert's path: the approach's palm check
        // measures the real palm, and a displaced one stopped the approach early
        let fade_from = (ticks + 6).saturating_sub((ExecNoise::RAMP_S * hz).ceil() as usize);
        for k in 1..=ticks + 6 {
            if k == fade_from {
                self.ep.set_exec_noise_gain(0.0);
            }
            if k <= ticks {
                let a = k as f64 / ticks as f64;
                let s = a * a * (3.0 - 2.0 * a);
                self.q = std::array::from_fn(|i| start[i] + s * (sol.q[i] - start[i]));
            }
            self.tick()?;
        }
        self.aimed = Some(goal);
        Ok(())
    }

    fn aim(&mut self, p: [f64; 3]) -> Result<()> {
        if let Some(base) = self.side_base {
            // a side grasp stays radial: the arm's vertical plane turns with the pan
            self.approach = side_approach(base, p);
            self.closing = closing_axis(&Shape::Sphere { radius: 0.0 }, 0.0, self.approach);
        }
        let target = ToolTarget {
            pos: p,
            approach: Some(self.approach),
            closing: Some(self.closing),
        };
        let sol = self
            .ep
            .twin
            .solve_ik_best_effort(Side::Right, &target, Some(self.q))?;
        if sol.pos_err > 0.01 {
            return Err(TaskError::Invalid(format!(
                "expert: tool target {p:?} out of reach ({:.1} mm off)",
                sol.pos_err * 1e3
            )));
        }
        self.q = sol.q;
        self.aimed = Some(p);
        Ok(())
    }
}

/// Horizontal unit vector of the object's axis with the smaller extent, or the
/// direction across the approach for round objects.
pub(super) fn closing_axis(shape: &Shape, yaw: f64, approach: [f64; 3]) -> [f64; 3] {
    match shape {
        Shape::Box { size } => {
            // local x or y, whichever is shorter, turned by yaw
            let (c, s) = (yaw.cos(), yaw.sin());
            if size[0] <= size[1] {
                [c, s, 0.0]
            } else {
                [-s, c, 0.0]
            }
        }
        _ => {
            let (ax, ay) = (approach[0], approach[1]);
            let n = (ax * ax + ay * ay).sqrt();
            if n < 1e-9 {
                [0.0, 1.0, 0.0]
            } else {
                [-ay / n, ax / n, 0.0]
            }
        }
    }
}

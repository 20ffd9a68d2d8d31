//! Inverse kinematics of one arm's tool point, on MuJoCo's own kinematics and
//! Jacobians (damped least squares).
//!
//! The tool site `<side>_gripperframe` has its x axis along the approach direction (out
//! of the gripper, between the fingers) and its z axis along the fingers' closing
//! direction. A 5-joint SO-101 reaches a position with a given approach direction in the
//! arm's vertical plane, and wrist roll then sets the closing direction about it.

use mujoco_rs::prelude::*;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::error::{Result, SimError};
use crate::twin::{Side, Twin};

/// What the tool should do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolTarget {
    /// Tool point position in the world (m).
    pub pos: [f64; 3],
    /// Approach direction (the site's x axis), unit vector in the world; `None`
    /// leaves the orientation free (position only).
    pub approach: Option<[f64; 3]>,
    /// Closing direction (the site's z axis, either sign), unit vector in the world;
    /// `None` leaves it free.
    pub closing: Option<[f64; 3]>,
}

/// Result of an IK solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// Joint angles of shoulder_pan … wrist_roll (rad).
    pub q: [f64; 5],
    /// Remaining position error (m).
    pub pos_err: f64,
    /// Remaining orientation error (rad, largest over the constrained axes).
    pub rot_err: f64,
}

impl Twin {
    /// Solves for the five arm joints that put `side`'s tool at `target`, starting from
    /// `seed` (the arm's current joints if `None`). The twin's own state is untouched.
    /// Fails when the remaining error exceeds 2 mm or 2°.
    pub fn solve_ik(
        &self,
        side: Side,
        target: &ToolTarget,
        seed: Option<[f64; 5]>,
    ) -> Result<IkSolution> {
        let sol = self.solve_ik_best_effort(side, target, seed)?;
        if sol.pos_err > 2e-3 || sol.rot_err > 2f64.to_radians() {
            return Err(SimError::Invalid {
                what: format!("{} arm inverse kinematics", side.name()),
                message: format!(
                    "target {:?} is out of reach (left {:.1} mm, {:.1} deg off)",
                    target.pos,
                    sol.pos_err * 1e3,
                    sol.rot_err.to_degrees()
                ),
            });
        }
        Ok(sol)
    }

    /// As [`Twin::solve_ik`], but returns the closest solution found whatever its error.
    pub fn solve_ik_best_effort(
        &self,
        side: Side,
        target: &ToolTarget,
        seed: Option<[f64; 5]>,
    ) -> Result<IkSolution> {
        let mut data = MjData::new(self.data().model_clone());
        data.qpos_mut().copy_from_slice(self.data().qpos());
        let names = &crate::twin::JOINT_NAMES[..5];
        let mut qadr = [0usize; 5];
        let mut dadr = [0usize; 5];
        let mut range = [[0.0; 2]; 5];
        for (i, n) in names.iter().enumerate() {
            let j = self.id(MjtObjBase::mjOBJ_JOINT, &format!("{}_{n}", side.name()))?;
            qadr[i] = data.model().jnt_qposadr()[j] as usize;
            dadr[i] = data.model().jnt_dofadr()[j] as usize;
            range[i] = data.model().jnt_range()[j];
        }
        let site = self.id(
            MjtObjBase::mjOBJ_SITE,
            &format!("{}_gripperframe", side.name()),
        )?;
        let mut q: [f64; 5] = match seed {
            Some(s) => s,
            None => std::array::from_fn(|i| data.qpos()[qadr[i]]),
        };
        let approach = target.approach.map(|a| Vector3::from(a).normalize());
        let closing = target.closing.map(|c| Vector3::from(c).normalize());
        let goal = Vector3::from(target.pos);
        let nv = data.model().ffi().nv as usize;
        let mut best = IkSolution {
            q,
            pos_err: f64::INFINITY,
            rot_err: f64::INFINITY,
        };
        let mut lambda = 1e-3;
        for _ in 0..200 {
            for i in 0..5 {
                data.qpos_mut()[qadr[i]] = q[i];
            }
            data.kinematics();
            data.com_pos();
            let p = Vector3::from(data.site_xpos()[site]);
            let r = Matrix3::from_row_slice(&data.site_xmat()[site]);
            let (x_axis, z_axis) = (r.column(0).into_owned(), r.column(2).into_owned());
            // errors: position, then rotation vectors that turn the axes onto the goals
            let e_pos = goal - p;
            let (mut e_rot, mut rot_err) = match approach {
                Some(a) => (x_axis.cross(&a), x_axis.angle(&a)),
                None => (Vector3::zeros(), 0.0),
            };
            if let Some(c) = closing {
                // the fingers are symmetric: the closing axis may point either way
                let c = if z_axis.dot(&c) < 0.0 { -c } else { c };
                e_rot += z_axis.cross(&c);
                rot_err = rot_err.max(z_axis.angle(&c));
            }
            let pos_err = e_pos.norm();
            if pos_err + 0.05 * rot_err < best.pos_err + 0.05 * best.rot_err {
                best = IkSolution {
                    q,
                    pos_err,
                    rot_err,
                };
            }
            if pos_err < 1e-5 && rot_err < 1e-4 {
                break;
            }
            let (jp, jr) = data.jac_site(true, true, site);
            // 6 x 5 Jacobian over this arm's joints; rotation rows weighted (m per rad)
            let w = 0.1;
            let mut jac = DMatrix::zeros(6, 5);
            for k in 0..5 {
                for a in 0..3 {
                    jac[(a, k)] = jp[a * nv + dadr[k]];
                    jac[(3 + a, k)] = w * jr[a * nv + dadr[k]];
                }
            }
            let err =
                DVector::from_iterator(6, e_pos.iter().copied().chain(e_rot.iter().map(|v| w * v)));
            let jt = jac.transpose();
            let a = &jt * &jac + DMatrix::identity(5, 5) * lambda;
            let Some(dq) = a.lu().solve(&(&jt * &err)) else {
                lambda *= 10.0;
                continue;
            };
            let step = dq.amax();
            let scale = if step > 0.2 { 0.2 / step } else { 1.0 };
            for i in 0..5 {
                q[i] = (q[i] + scale * dq[i]).clamp(range[i][0], range[i][1]);
            }
        }
        Ok(best)
    }
}

//! A bench-top squeeze rig: two of the gripper's fingertip pads close on one object
//! at a steady 2 mm/s a finger, to failure and back, as a texture analyser's
//! compression test does. Used by `haptic-twin object probe` and by the tests that
//! pin the compliant objects' force–deflection curves and grip windows.
//!
//! The pads are the right gripper's exactly: same box, elastomer slide, contact class,
//! skin and sensor (named like the gripper's, so [`TactileArray`] reads them). Each
//! rides on a finger: a slide along world y driven by a position servo with the
//! STS3215 gripper servo's stiffness reflected to one finger of its rack and pinion
//! (kp / 2 r² = 8.0e5 N/m, r = 25 mm), its damping, its rotor's inertia and its full
//! stall force (58.8 N a finger; LeRobot's 50 % torque limit caps the real rig at
//! half of it). Gravity is off: the object floats between the pads, which squeeze it
//! across world y. Damage is tracked by the twin's own [`DamageTracker`].

use mujoco_rs::prelude::*;

use crate::damage::{DamageState, DamageTracker, Integrity};
use crate::error::{Result, SimError};
use crate::probe::PAD_SIZE;
use crate::robot::PINION_RADIUS;
use crate::scene::{self, ObjectSpec, Shape, TIMESTEP};
use crate::servo::Sts3215;
use crate::tactile::{self, PadMap, TactileArray, TactileConfig};
use crate::twin::Twin;
use crate::xml::{Element, num, nums};

/// Closing speed of each finger (m/s): quasi-static (a plate deflection's spring and
/// damping settle within 1 ms; 2 mm/s moves 3 µm in that time).
pub const SPEED_M_S: f64 = 0.002;

/// Gap (m) between each pad face and the object at the start.
const START_GAP_M: f64 = 0.002;

/// Each finger's stall force (N): the servo's 58.8 N.
pub const STALL_FORCE_N: f64 = 58.8;

/// How far past the first damage the squeeze goes before it unloads (m a finger): far
/// enough to show what the force does after a crack.
const PAST_FAILURE_M: f64 = 0.001;

/// One sample of a squeeze, every 5 physics steps (120 Hz).
#[derive(Debug, Clone, PartialEq)]
pub struct SqueezeSample {
    /// Time since the start (s).
    pub t: f64,
    /// Each finger's commanded closing since the start (m): the gripper command.
    pub command_m: f64,
    /// The object's deflection across the squeeze (m): its width less the gap between
    /// the pad faces, less the two pad contacts' penetration (MuJoCo's soft contacts
    /// let the pads sink into a rigid body by about 0.017 mm/N a side); negative before
    /// contact.
    pub deflection_m: f64,
    /// The two pad contacts' penetration (m), included in neither the pads' elastomer
    /// travel nor [`SqueezeSample::deflection_m`].
    pub penetration_m: f64,
    /// The normal force on pad a from the object (N).
    pub force_n: f64,
    /// The object's largest plate deflection (m; 0 for a rigid object).
    pub plate_m: f64,
    /// The object's permanent deformation so far (m).
    pub residual_m: f64,
    /// The object's condition.
    pub integrity: Integrity,
    /// Whether the fingers are opening again.
    pub unloading: bool,
}

/// A whole squeeze: the samples, the first contact, the damage and a tactile frame.
#[derive(Debug, Clone)]
pub struct Squeeze {
    /// Samples in time order.
    pub samples: Vec<SqueezeSample>,
    /// Index of the first sample with the pads loaded (≥ 0.05 N).
    pub contact: Option<usize>,
    /// Index of the first damaged sample.
    pub failure: Option<usize>,
    /// The damage state at the end.
    pub state: DamageState,
    /// Both pads' readings (N) the first time the force reached
    /// [`SqueezeOptions::tactile_at_n`].
    pub tactile: Option<[PadMap; 2]>,
    /// One gripper unit of LeRobot's 0..100 scale as each finger's travel (m).
    pub unit_m: f64,
}

/// How to squeeze.
#[derive(Debug, Clone, PartialEq)]
pub struct SqueezeOptions {
    /// Stop loading at this pad force (N) if nothing failed before.
    pub max_force_n: f64,
    /// Keep the pads' tactile frame at this force (N).
    pub tactile_at_n: f64,
    /// The object's turn about z (rad) in the rig (a jar turned by half a plate bears
    /// on other plates).
    pub yaw: f64,
}

impl Default for SqueezeOptions {
    fn default() -> Self {
        SqueezeOptions {
            max_force_n: 40.0,
            tactile_at_n: 5.0,
            yaw: 0.0,
        }
    }
}

/// The object's half width across the squeeze (world y) when turned by `yaw`.
fn half_width(shape: &Shape, yaw: f64) -> f64 {
    match shape {
        Shape::Box { size } => 0.5 * (size[0] * yaw.sin().abs() + size[1] * yaw.cos().abs()),
        Shape::Sphere { radius } => *radius,
        Shape::Cylinder { radius, .. } | Shape::Capsule { radius, .. } => *radius,
        Shape::Ellipsoid { radii } => {
            (radii[0].powi(2) * yaw.sin().powi(2) + radii[1].powi(2) * yaw.cos().powi(2)).sqrt()
        }
    }
}

/// The rig as MJCF: `object` at the origin (turned by `yaw`), finger a at −y closing
/// towards +y, finger b at +y.
pub fn squeeze_mjcf(object: &ObjectSpec, yaw: f64) -> Result<String> {
    object.validate()?;
    let mut o = object.clone();
    o.pos = [0.0; 3];
    o.yaw = yaw;
    o.fixed = false;
    let w = half_width(&o.shape, yaw);
    let mut root = Element::new("mujoco").attr("model", "squeeze-rig");
    root.children
        .extend(scene::physics_elements(TIMESTEP, [0.0; 3]));
    root.push(scene::defaults());
    root.push(Element::new("asset").child(tactile::skin_mesh_element()));
    let mut world = Element::new("worldbody");
    world.push(o.element(crate::scene::PAD_CONTACT[0]));
    let mut sensors = Element::new("sensor");
    let mut actuators = Element::new("actuator");
    let servo = Sts3215::V12;
    let r2 = PINION_RADIUS * PINION_RADIUS;
    for (k, link) in tactile::PAD_LINKS.iter().enumerate() {
        // finger a (k = 0) at -y, its pad face towards +y; b mirrored
        let s = if k == 0 { -1.0 } else { 1.0 };
        let name = format!("right_{link}");
        // the pad box's local -x is its sensing face's normal: turned to -s y
        let rpy = [0.0, 0.0, s * std::f64::consts::FRAC_PI_2];
        let xyz = [0.0, s * PAD_SIZE[0] / 2.0, 0.0];
        let (spos, squat) = tactile::skin_pose(xyz, rpy, PAD_SIZE);
        let (skin, sensor) = tactile::skin_elements(&name, spos, squat);
        sensors.push(sensor);
        let q = nalgebra::UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        let pad = Element::new("body")
            .attr("name", &name)
            .attr("childclass", "robot")
            .child(
                Element::new("joint")
                    .attr("name", &name)
                    .attr("type", "slide")
                    .attr("axis", nums(&[0.0, s, 0.0]))
                    .attr("range", "-0.0005 0.0025")
                    .attr("stiffness", num(tactile::PAD_STIFFNESS))
                    .attr("damping", num(tactile::PAD_DAMPING))
                    .attr("armature", num(tactile::pad_armature(TIMESTEP))),
            )
            .child(
                Element::new("inertial")
                    .attr("pos", nums(&xyz))
                    .attr("mass", "0.005")
                    .attr("diaginertia", "4e-7 2e-7 2e-7"),
            )
            .child(
                Element::new("geom")
                    .attr("name", &name)
                    .attr("class", "pad")
                    .attr("type", "box")
                    .attr("pos", nums(&xyz))
                    .attr("quat", nums(&[q.w, q.i, q.j, q.k]))
                    .attr("size", nums(&PAD_SIZE.map(|v| v / 2.0))),
            )
            .child(skin);
        let finger = format!("right_finger_{}", if k == 0 { "a" } else { "b" });
        world.push(
            Element::new("body")
                .attr("name", &finger)
                .attr("pos", nums(&[0.0, s * (w + START_GAP_M), 0.0]))
                .child(
                    Element::new("joint")
                        .attr("name", &finger)
                        .attr("type", "slide")
                        .attr("axis", nums(&[0.0, -s, 0.0]))
                        // the rotor's inertia, reflected to one finger
                        .attr("armature", num(crate::servo::ARMATURE / r2 / 2.0)),
                )
                .child(
                    Element::new("inertial")
                        .attr("pos", "0 0 0")
                        .attr("mass", "0.02")
                        .attr("diaginertia", "1e-6 1e-6 1e-6"),
                )
                .child(pad),
        );
        actuators.push(
            Element::new("position")
                .attr("name", &finger)
                .attr("joint", &finger)
                .attr("kp", num(servo.kp() / r2 / 2.0))
                .attr("kv", num(servo.kv() / r2 / 2.0))
                .attr("forcelimited", "true")
                .attr("forcerange", nums(&[-STALL_FORCE_N, STALL_FORCE_N])),
        );
    }
    root.push(world);
    root.push(actuators);
    root.push(sensors);
    Ok(root.to_xml())
}

/// Squeezes `object` to failure (or `opts.max_force_n`) and back. `unit_m` is one
/// gripper unit as each finger's travel (m), for [`Squeeze::unit_m`].
pub fn squeeze(object: &ObjectSpec, opts: &SqueezeOptions, unit_m: f64) -> Result<Squeeze> {
    if !(opts.max_force_n > 0.0 && opts.max_force_n <= STALL_FORCE_N) {
        return Err(SimError::Invalid {
            what: "squeeze max_force_n".into(),
            message: format!(
                "{} N must be in (0, {STALL_FORCE_N}] N, the servo's stall force",
                opts.max_force_n
            ),
        });
    }
    let mut twin = Twin::from_mjcf(&squeeze_mjcf(object, opts.yaw)?)?;
    let mut tactile = TactileArray::new(&twin, TactileConfig::default())?;
    if let Some(relief) = object.surface {
        tactile = tactile.with_surfaces(&twin, &[(object.name.clone(), relief)])?;
    }
    let mut tracker = match &object.damage {
        Some(d) => Some(DamageTracker::new(&twin, &object.name, d.clone())?),
        None => None,
    };
    let m = twin.model();
    let qadr = |name: &str| -> Result<usize> {
        Ok(m.jnt_qposadr()[twin.id(MjtObjBase::mjOBJ_JOINT, name)?] as usize)
    };
    let fingers = [qadr("right_finger_a")?, qadr("right_finger_b")?];
    let pads = [qadr("right_finger_a_pad")?, qadr("right_finger_b_pad")?];
    let pad_a = twin.id(MjtObjBase::mjOBJ_GEOM, "right_finger_a_pad")?;
    let pads_geoms = [
        pad_a,
        twin.id(MjtObjBase::mjOBJ_GEOM, "right_finger_b_pad")?,
    ];
    let body = twin.model().geom_bodyid()[twin.id(MjtObjBase::mjOBJ_GEOM, &object.name)?];
    let object_geoms = twin.object_geoms(body as usize);
    let width = 2.0 * half_width(&object.shape, opts.yaw);
    let dx = SPEED_M_S * twin.timestep();
    // each finger can close until the faces would meet
    let travel = width / 2.0 + START_GAP_M;
    let (mut command, mut unloading, mut past) = (0.0f64, false, 0.0);
    let mut out = Squeeze {
        samples: vec![],
        contact: None,
        failure: None,
        state: tracker
            .as_ref()
            .map(|t| t.state().clone())
            .unwrap_or_else(DamageState::intact),
        tactile: None,
        unit_m,
    };
    let mut step = 0usize;
    loop {
        command = if unloading {
            command - dx
        } else {
            command + dx
        };
        if unloading && command <= 0.0 {
            break;
        }
        twin.data_mut().ctrl_mut()[0] = command;
        twin.data_mut().ctrl_mut()[1] = command;
        let frames = tactile.step(&mut twin);
        if let Some(t) = &mut tracker {
            t.update(&mut twin);
        }
        twin.check_stable()?;
        let force = pad_force(&twin, pad_a, &object_geoms);
        if let (None, Some(f)) = (&out.tactile, frames.last())
            && f.normal_force[0] >= opts.tactile_at_n
        {
            out.tactile = Some(f.pads);
        }
        step += 1;
        let state = tracker
            .as_ref()
            .map(|t| t.state().clone())
            .unwrap_or_else(DamageState::intact);
        // every 5th step, and the step the object fails on
        let failing = out.failure.is_none() && state.integrity != Integrity::Intact;
        if !step.is_multiple_of(5) && !failing {
            continue;
        }
        let penetration = pad_penetration(&twin, pads_geoms, &object_geoms);
        let q = twin.data().qpos();
        // the faces close by the fingers' travel less the pads' compression
        let gap = 2.0 * START_GAP_M - (q[fingers[0]] + q[fingers[1]]) + (q[pads[0]] + q[pads[1]]);
        let force = if failing {
            // the load it failed under (a pack's plate force drops as it cracks)
            state.failure_load_n.unwrap_or(force).max(force)
        } else {
            force
        };
        out.samples.push(SqueezeSample {
            t: twin.time(),
            command_m: command,
            deflection_m: -gap - penetration,
            penetration_m: penetration,
            force_n: force,
            plate_m: state.deflection_m,
            residual_m: state.residual_m,
            integrity: state.integrity,
            unloading,
        });
        let i = out.samples.len() - 1;
        if out.contact.is_none() && force >= 0.05 {
            out.contact = Some(i);
        }
        if out.failure.is_none() && state.integrity != Integrity::Intact {
            out.failure = Some(i);
        }
        if !unloading {
            if out.failure.is_some() {
                past += 5.0 * dx;
            }
            if past >= PAST_FAILURE_M || force >= opts.max_force_n || command >= travel {
                unloading = true;
            }
        }
        out.state = state;
    }
    Ok(out)
}

/// The normal force (N) on the pad geom `pad` from the geoms `object`.
fn pad_force(twin: &Twin, pad: usize, object: &[usize]) -> f64 {
    let d = twin.data();
    d.contact()
        .iter()
        .enumerate()
        .filter(|(_, c)| {
            let (a, b) = (c.geom1 as usize, c.geom2 as usize);
            (a == pad && object.contains(&b)) || (b == pad && object.contains(&a))
        })
        .map(|(k, _)| d.contact_force(k)[0].max(0.0))
        .sum()
}

/// The deepest penetration (m) of each pad in `pads` into the geoms `object`, summed.
fn pad_penetration(twin: &Twin, pads: [usize; 2], object: &[usize]) -> f64 {
    let d = twin.data();
    pads.iter()
        .map(|&pad| {
            d.contact()
                .iter()
                .filter(|c| {
                    let (a, b) = (c.geom1 as usize, c.geom2 as usize);
                    (a == pad && object.contains(&b)) || (b == pad && object.contains(&a))
                })
                .map(|c| (-c.dist).max(0.0))
                .fold(0.0, f64::max)
        })
        .sum()
}

/// The grip window of a squeeze: from the loosest slip-free hold to the first damage.
#[derive(Debug, Clone, PartialEq)]
pub struct GripWindow {
    /// The loosest hold that carries the object's weight: m g / (2 μ) a pad (N).
    pub hold_n: f64,
    /// Each finger's command past first contact at that hold (m).
    pub hold_m: f64,
    /// The pad force at the first damage (N), if the squeeze damaged the object.
    pub damage_n: Option<f64>,
    /// Each finger's command past first contact at the first damage (m).
    pub damage_m: Option<f64>,
}

impl GripWindow {
    /// The window's width in each finger's travel (m), if the object was damaged.
    pub fn width_m(&self) -> Option<f64> {
        self.damage_m.map(|d| d - self.hold_m)
    }
}

impl Squeeze {
    /// The grip window for an object of `mass_kg` held by pads of friction `mu`.
    pub fn window(&self, mass_kg: f64, mu: f64) -> Option<GripWindow> {
        let c = self.contact?;
        let at = |i: usize| self.samples[i].command_m - self.samples[c].command_m;
        let hold_n = mass_kg * 9.81 / (2.0 * mu);
        let hold = (c..self.samples.len())
            .find(|&i| !self.samples[i].unloading && self.samples[i].force_n >= hold_n)?;
        Some(GripWindow {
            hold_n,
            hold_m: at(hold),
            damage_n: self.failure.map(|i| self.samples[i].force_n),
            damage_m: self.failure.map(at),
        })
    }
}

//! The SO-101 arms: URDF in, MJCF bodies, joints, actuators and equalities out.
//!
//! A URDF describes one arm in its own base frame. [`ArmSpec`] says where the arm
//! stands, which servos drive it and how the gripper servo reaches the fingers; the
//! scene prefixes every name with the arm's side (`left_`, `right_`).
//!
//! URDF → MJCF rules (documented in the URDF files too):
//! - each link with mass becomes a body; revolute → hinge, prismatic → slide;
//! - a massless link without geometry on a fixed joint becomes a site, or a camera
//!   when its name ends in `_camera` (`wrist_camera` on the left arm → `wrist_left`);
//! - collision shapes become geoms (visual shapes are left to other URDF tools:
//!   collision primitives are what MuJoCo's viewer draws); a collision named `pad`
//!   is a fingertip pad and gets the pad contact class;
//! - `<mimic>` becomes a joint equality;
//! - every other moving joint gets a position actuator named like it.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3};
use urdf_rs::{Geometry, JointType};

use crate::error::{Result, SimError};
use crate::servo::{self, Sts3215};
use crate::tactile;
use crate::xml::{Element, num, nums};

/// How the gripper servo drives the fingers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GripperDrive {
    /// The servo turns the jaw's hinge directly (the standard SO-101 gripper).
    Direct,
    /// The servo turns a pinion of this pitch radius (m) that drives the fingers'
    /// racks (the parallel gripper). Actuator units stay servo radians.
    RackPinion { pitch_radius: f64 },
}

/// One arm of the bimanual setup.
#[derive(Debug, Clone)]
pub struct ArmSpec {
    /// `left` or `right`: prefixes every name (`left_shoulder_pan`).
    pub side: String,
    /// The arm's URDF.
    pub urdf: PathBuf,
    pub servo: Sts3215,
    pub gripper: GripperDrive,
    /// Base frame position in the world (m); the table top is z = 0.
    pub base_pos: [f64; 3],
    /// Base frame rotation about world z (rad).
    pub base_yaw: f64,
    /// Share of the servo's stall torque the gripper may use, in (0, 1]. LeRobot's
    /// SO-101 set-up writes 50 % to the gripper servo's torque limit
    /// (`shared/facts/so101.md`), so the parallel gripper squeezes with at most
    /// 0.5 x 58.8 = 29.4 N a finger.
    pub gripper_torque_limit: f64,
}

/// LeRobot's torque limit on SO-101 gripper servos (share of stall torque).
pub const LEROBOT_GRIPPER_TORQUE_LIMIT: f64 = 0.5;

/// Distance between the two arms' base frames (m). No spacing is published for a
/// bimanual SO-101 pair: 0.36 m leaves a shared workspace in front of both arms
/// (each reaches 0.437 m from its pan axis) while their shoulders stay 0.25 m apart.
pub const ARM_SPACING: f64 = 0.36;

/// Pitch radius of the parallel gripper's pinion (m), see `so101_parallel.urdf`.
pub const PINION_RADIUS: f64 = 0.025;

/// The base-frame origin sits this far above the base's underside (m).
pub const BASE_HEIGHT_OFFSET: f64 = 0.0024;

impl ArmSpec {
    /// The paper's left arm: standard gripper, 7.4 V servos.
    pub fn paper_left(assets: &Path) -> Self {
        ArmSpec {
            side: "left".into(),
            urdf: assets.join("so101/so101_standard.urdf"),
            servo: Sts3215::V7_4,
            gripper: GripperDrive::Direct,
            base_pos: [0.0, ARM_SPACING / 2.0, BASE_HEIGHT_OFFSET],
            base_yaw: 0.0,
            gripper_torque_limit: LEROBOT_GRIPPER_TORQUE_LIMIT,
        }
    }

    /// The paper's right arm: parallel tactile gripper, 12 V servos.
    pub fn paper_right(assets: &Path) -> Self {
        ArmSpec {
            side: "right".into(),
            urdf: assets.join("so101/so101_parallel.urdf"),
            servo: Sts3215::V12,
            gripper: GripperDrive::RackPinion {
                pitch_radius: PINION_RADIUS,
            },
            base_pos: [0.0, -ARM_SPACING / 2.0, BASE_HEIGHT_OFFSET],
            base_yaw: 0.0,
            gripper_torque_limit: LEROBOT_GRIPPER_TORQUE_LIMIT,
        }
    }

    pub fn prefix(&self) -> String {
        format!("{}_", self.side)
    }
}

/// Reads a URDF file with errors that name the file (and the element when the XML is
/// fine but the robot is not).
pub fn load_urdf(path: &Path) -> Result<urdf_rs::Robot> {
    let text = std::fs::read_to_string(path).map_err(|e| SimError::io(path, e))?;
    let robot = urdf_rs::read_from_string(&text).map_err(|e| SimError::MalformedUrdf {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    validate(path, &robot)?;
    Ok(robot)
}

fn validate(path: &Path, robot: &urdf_rs::Robot) -> Result<()> {
    let bad = |element: String, message: String| SimError::BadUrdfElement {
        path: path.to_path_buf(),
        element,
        message,
    };
    if robot.links.is_empty() {
        return Err(bad(
            format!("robot `{}`", robot.name),
            "has no <link>".into(),
        ));
    }
    let links: HashMap<&str, &urdf_rs::Link> =
        robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
    let mut children = HashMap::new();
    for j in &robot.joints {
        for (role, name) in [("parent", &j.parent.link), ("child", &j.child.link)] {
            if !links.contains_key(name.as_str()) {
                return Err(bad(
                    format!("joint `{}`", j.name),
                    format!("{role} link `{name}` is not defined"),
                ));
            }
        }
        if children
            .insert(j.child.link.as_str(), j.name.as_str())
            .is_some()
        {
            return Err(bad(
                format!("joint `{}`", j.name),
                format!("link `{}` has two parent joints", j.child.link),
            ));
        }
        match j.joint_type {
            JointType::Revolute | JointType::Prismatic => {
                if !(j.limit.lower < j.limit.upper) {
                    return Err(bad(
                        format!("joint `{}` <limit>", j.name),
                        format!(
                            "lower {} must be below upper {}",
                            j.limit.lower, j.limit.upper
                        ),
                    ));
                }
                if !(j.limit.effort > 0.0) {
                    return Err(bad(
                        format!("joint `{}` <limit>", j.name),
                        "effort (the servo's stall torque) must be positive".into(),
                    ));
                }
            }
            JointType::Fixed | JointType::Continuous => {}
            ref other => {
                return Err(bad(
                    format!("joint `{}`", j.name),
                    format!(
                        "type {other:?} is not supported (revolute, continuous, prismatic, fixed)"
                    ),
                ));
            }
        }
        let axis = Vector3::from(j.axis.xyz.0);
        if j.joint_type != JointType::Fixed && !(axis.norm() > 1e-9) {
            return Err(bad(
                format!("joint `{}` <axis>", j.name),
                "axis is zero".into(),
            ));
        }
        if let Some(m) = &j.mimic
            && !robot.joints.iter().any(|k| k.name == m.joint)
        {
            return Err(bad(
                format!("joint `{}` <mimic>", j.name),
                format!("mimicked joint `{}` is not defined", m.joint),
            ));
        }
    }
    let roots: Vec<&str> = robot
        .links
        .iter()
        .map(|l| l.name.as_str())
        .filter(|n| !children.contains_key(n))
        .collect();
    if roots.len() != 1 {
        return Err(bad(
            format!("robot `{}`", robot.name),
            format!("needs exactly one root link, found {roots:?}"),
        ));
    }
    for link in &robot.links {
        for (i, c) in link.collision.iter().enumerate() {
            let element = format!("link `{}` <collision> #{i}", link.name);
            match &c.geometry {
                Geometry::Box { size } if size.0.iter().any(|s| !(*s > 0.0)) => {
                    return Err(bad(
                        element,
                        format!("box size {:?} must be positive", size.0),
                    ));
                }
                Geometry::Mesh { filename, .. } => {
                    let file = resolve_asset(path, filename);
                    if !file.is_file() {
                        return Err(bad(
                            element,
                            format!("mesh file {} does not exist", file.display()),
                        ));
                    }
                    return Err(bad(
                        element,
                        "mesh collision geometry is not supported yet: use box, cylinder, capsule or sphere".into(),
                    ));
                }
                _ => {}
            }
        }
        let moving = children
            .get(link.name.as_str())
            .and_then(|jn| robot.joints.iter().find(|j| j.name == *jn))
            .is_some_and(|j| j.joint_type != JointType::Fixed);
        if moving && !(link.inertial.mass.value > 0.0) {
            return Err(bad(
                format!("link `{}` <inertial>", link.name),
                "a link on a moving joint needs a positive mass".into(),
            ));
        }
    }
    Ok(())
}

fn resolve_asset(urdf: &Path, filename: &str) -> PathBuf {
    let f = filename.strip_prefix("file://").unwrap_or(filename);
    let p = Path::new(f);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        urdf.parent().unwrap_or(Path::new(".")).join(p)
    }
}

/// MJCF pieces of one arm, to be placed in the scene.
pub struct ArmMjcf {
    /// The base body with the whole chain inside.
    pub body: Element,
    pub actuators: Vec<Element>,
    pub equalities: Vec<Element>,
    /// Tactile sensors of the arm's pads (when asked for).
    pub sensors: Vec<Element>,
}

/// What the conversion adds beyond the URDF.
struct Extras<'a> {
    /// Give pads a taxel skin and a `<tactile>` sensor.
    tactile: bool,
    /// Physics timestep (s), for the pads' stabilising armature.
    timestep: f64,
    actuators: &'a mut Vec<Element>,
    equalities: &'a mut Vec<Element>,
    sensors: &'a mut Vec<Element>,
}

fn pose_attrs(e: Element, xyz: [f64; 3], rpy: [f64; 3]) -> Element {
    let q = UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
    let e = e.attr("pos", nums(&xyz));
    if q.angle() == 0.0 {
        e
    } else {
        e.attr("quat", nums(&[q.w, q.i, q.j, q.k]))
    }
}

/// Converts one URDF arm into MJCF; with `tactile`, every pad gets a taxel skin and a
/// native tactile sensor (see [`crate::tactile`]).
pub fn arm_to_mjcf(
    spec: &ArmSpec,
    robot: &urdf_rs::Robot,
    tactile: bool,
    timestep: f64,
) -> Result<ArmMjcf> {
    let prefix = spec.prefix();
    let root = robot
        .links
        .iter()
        .find(|l| !robot.joints.iter().any(|j| j.child.link == l.name))
        .ok_or_else(|| SimError::BadUrdfElement {
            path: spec.urdf.clone(),
            element: format!("robot `{}`", robot.name),
            message: "no root link".into(),
        })?;
    let (mut actuators, mut equalities, mut sensors) = (vec![], vec![], vec![]);
    let base = Element::new("body")
        .attr("name", format!("{prefix}{}", root.name))
        .attr("pos", nums(&spec.base_pos))
        .attr("euler", format!("0 0 {}", num(spec.base_yaw)))
        .attr("childclass", "robot");
    let mut extras = Extras {
        tactile,
        timestep,
        actuators: &mut actuators,
        equalities: &mut equalities,
        sensors: &mut sensors,
    };
    let mut body = link_contents(spec, robot, root, base, &mut extras)?;
    body.push(base_visual(&prefix));
    Ok(ArmMjcf {
        body,
        actuators,
        equalities,
        sensors,
    })
}

fn link_contents(
    spec: &ArmSpec,
    robot: &urdf_rs::Robot,
    link: &urdf_rs::Link,
    mut body: Element,
    extras: &mut Extras,
) -> Result<Element> {
    let prefix = spec.prefix();
    let inertial = &link.inertial;
    if inertial.mass.value > 0.0 {
        let i = &inertial.inertia;
        body.push(
            pose_attrs(
                Element::new("inertial"),
                inertial.origin.xyz.0,
                inertial.origin.rpy.0,
            )
            .attr("mass", num(inertial.mass.value))
            .attr(
                "fullinertia",
                nums(&[i.ixx, i.iyy, i.izz, i.ixy, i.ixz, i.iyz]),
            ),
        );
    }
    for (idx, c) in link.collision.iter().enumerate() {
        let suffix = c.name.clone().unwrap_or_else(|| idx.to_string());
        // a link named after its only shape (`finger_a_pad` holding `pad`) names the geom
        let name = if link.name.ends_with(&format!("_{suffix}")) {
            format!("{prefix}{}", link.name)
        } else {
            format!("{prefix}{}_{suffix}", link.name)
        };
        let mut g =
            pose_attrs(Element::new("geom"), c.origin.xyz.0, c.origin.rpy.0).attr("name", &name);
        g = match &c.geometry {
            Geometry::Box { size } => g.attr("type", "box").attr(
                "size",
                nums(&[size.0[0] / 2.0, size.0[1] / 2.0, size.0[2] / 2.0]),
            ),
            Geometry::Cylinder { radius, length } => g
                .attr("type", "cylinder")
                .attr("size", nums(&[*radius, length / 2.0])),
            Geometry::Capsule { radius, length } => g
                .attr("type", "capsule")
                .attr("size", nums(&[*radius, length / 2.0])),
            Geometry::Sphere { radius } => g.attr("type", "sphere").attr("size", num(*radius)),
            Geometry::Mesh { .. } => unreachable!("rejected by validate()"),
        };
        let is_pad = c.name.as_deref() == Some("pad");
        if is_pad {
            g = g.attr("class", "pad");
        }
        body.push(g);
        if is_pad && extras.tactile {
            let Geometry::Box { size } = &c.geometry else {
                return Err(SimError::BadUrdfElement {
                    path: spec.urdf.clone(),
                    element: format!("link `{}` <collision name=\"pad\">", link.name),
                    message: "a tactile pad must be a box".into(),
                });
            };
            let (pos, quat) = tactile::skin_pose(c.origin.xyz.0, c.origin.rpy.0, size.0);
            let (skin, sensor) = tactile::skin_elements(&name, pos, quat);
            body.push(skin);
            extras.sensors.push(sensor);
        }
    }
    for joint in robot.joints.iter().filter(|j| j.parent.link == link.name) {
        let child = robot
            .links
            .iter()
            .find(|l| l.name == joint.child.link)
            .ok_or_else(|| SimError::BadUrdfElement {
                path: spec.urdf.clone(),
                element: format!("joint `{}`", joint.name),
                message: format!("child link `{}` is not defined", joint.child.link),
            })?;
        let (xyz, rpy) = (joint.origin.xyz.0, joint.origin.rpy.0);
        let is_frame = joint.joint_type == JointType::Fixed
            && !(child.inertial.mass.value > 0.0)
            && child.collision.is_empty();
        if is_frame {
            if let Some(stem) = child.name.strip_suffix("_camera") {
                body.push(
                    pose_attrs(Element::new("camera"), xyz, rpy)
                        .attr("name", format!("{stem}_{}", spec.side))
                        .attr("fovy", num(WRIST_CAMERA_FOVY_DEG)),
                );
            } else {
                body.push(
                    pose_attrs(Element::new("site"), xyz, rpy)
                        .attr("name", format!("{prefix}{}", child.name))
                        .attr("size", "0.004")
                        .attr("rgba", "1 0.2 0.2 0.6")
                        .attr("group", "3"),
                );
            }
            continue;
        }
        let mut cb = pose_attrs(Element::new("body"), xyz, rpy)
            .attr("name", format!("{prefix}{}", child.name));
        if joint.joint_type != JointType::Fixed {
            cb.push(joint_element(spec, joint, extras.timestep));
            if joint.joint_type != JointType::Prismatic && !is_finger(&child.name) {
                cb.children
                    .extend(servo_visuals(&format!("{prefix}{}", joint.name)));
            }
            let jname = format!("{prefix}{}", joint.name);
            match &joint.mimic {
                _ if is_elastomer(joint) => {}
                Some(m) => extras.equalities.push(
                    Element::new("joint")
                        .attr("name", format!("{jname}_mimic"))
                        .attr("joint1", &jname)
                        .attr("joint2", format!("{prefix}{}", m.joint))
                        .attr(
                            "polycoef",
                            nums(&[
                                m.offset.unwrap_or(0.0),
                                m.multiplier.unwrap_or(1.0),
                                0.0,
                                0.0,
                                0.0,
                            ]),
                        )
                        .attr("solref", "0.005 1"),
                ),
                None => extras.actuators.push(actuator_element(spec, joint)),
            }
        }
        body.push(link_contents(spec, robot, child, cb, extras)?);
    }
    Ok(body)
}

/// A finger, jaw or pad link: their geometry is the grasp's and stays as the URDF has it.
fn is_finger(link: &str) -> bool {
    link.contains("finger") || link.contains("jaw") || link.ends_with("_pad")
}

/// Visual-only geoms of an STS3215 at a revolute joint (the child frame's origin, the
/// joint axis along z): the black servo hub and its light output horn, so the arm
/// reads as servos joined by white printed links. Class `visual`: no contacts, no mass.
fn servo_visuals(joint: &str) -> [Element; 2] {
    [
        Element::new("geom")
            .attr("name", format!("{joint}_servo_visual"))
            .attr("class", "visual")
            .attr("type", "cylinder")
            .attr("size", "0.0165 0.0125")
            .attr("rgba", "0.08 0.08 0.09 1"),
        Element::new("geom")
            .attr("name", format!("{joint}_horn_visual"))
            .attr("class", "visual")
            .attr("type", "cylinder")
            .attr("pos", "0 0 0.0135")
            .attr("size", "0.0105 0.0012")
            .attr("rgba", "0.7 0.7 0.72 1"),
    ]
}

/// The SO-101's base: a dark round mount under the printed base block (visual only).
fn base_visual(prefix: &str) -> Element {
    Element::new("geom")
        .attr("name", format!("{prefix}base_mount_visual"))
        .attr("class", "visual")
        .attr("type", "cylinder")
        .attr("pos", "0.0137 0 0.0035")
        .attr("size", "0.058 0.0035")
        .attr("rgba", "0.12 0.12 0.13 1")
}

/// Vertical field of view of the wrist cameras (IMX335 module with a wide lens).
pub const WRIST_CAMERA_FOVY_DEG: f64 = 70.0;

/// A pad's elastomer joint: a passive slide (`finger_*_pad`) with the skin's stiffness.
fn is_elastomer(joint: &urdf_rs::Joint) -> bool {
    joint.joint_type == JointType::Prismatic && joint.child.link.ends_with("_pad")
}

fn is_rack_driven(spec: &ArmSpec, joint: &urdf_rs::Joint) -> Option<f64> {
    match spec.gripper {
        GripperDrive::RackPinion { pitch_radius }
            if joint.joint_type == JointType::Prismatic && !is_elastomer(joint) =>
        {
            Some(pitch_radius)
        }
        _ => None,
    }
}

fn joint_element(spec: &ArmSpec, joint: &urdf_rs::Joint, timestep: f64) -> Element {
    let prefix = spec.prefix();
    let kind = if joint.joint_type == JointType::Prismatic {
        "slide"
    } else {
        "hinge"
    };
    let axis = Vector3::from(joint.axis.xyz.0).normalize();
    let mut e = Element::new("joint")
        .attr("name", format!("{prefix}{}", joint.name))
        .attr("type", kind)
        .attr("axis", nums(&[axis.x, axis.y, axis.z]));
    if joint.joint_type != JointType::Continuous {
        e = e.attr("range", nums(&[joint.limit.lower, joint.limit.upper]));
    }
    if let Some(d) = &joint.dynamics {
        e = e
            .attr("damping", num(d.damping))
            .attr("frictionloss", num(d.friction));
    }
    if is_elastomer(joint) {
        return e
            .attr("stiffness", num(tactile::PAD_STIFFNESS))
            .attr("springref", "0")
            .attr("damping", num(tactile::PAD_DAMPING))
            .attr("armature", num(tactile::pad_armature(timestep)));
    }
    // the rotor's inertia, reflected through the drive; a mimicking finger moves with
    // the driven one, whose armature already holds the whole rotor
    let armature = match (is_rack_driven(spec, joint), &joint.mimic) {
        (_, Some(_)) => 0.0,
        (Some(r), None) => servo::ARMATURE / (r * r),
        (None, None) => servo::ARMATURE,
    };
    e.attr("armature", num(armature))
}

fn actuator_element(spec: &ArmSpec, joint: &urdf_rs::Joint) -> Element {
    let prefix = spec.prefix();
    let name = format!("{prefix}{}", joint.name);
    let (gear, torque) = match is_rack_driven(spec, joint) {
        // length = q / r is the servo angle; the URDF effort is the rack force
        Some(r) => (1.0 / r, joint.limit.effort * r),
        None => (1.0, joint.limit.effort),
    };
    let mut torque = torque.min(spec.servo.stall_torque());
    if joint.name == "gripper" {
        // the servo's software torque limit (LeRobot's set-up), see ArmSpec
        torque *= spec.gripper_torque_limit;
    }
    Element::new("position")
        .attr("name", &name)
        .attr("joint", &name)
        .attr("gear", num(gear))
        .attr("kp", num(spec.servo.kp()))
        .attr("kv", num(spec.servo.kv()))
        .attr(
            "ctrlrange",
            nums(&[joint.limit.lower * gear, joint.limit.upper * gear]),
        )
        .attr("forcerange", nums(&[-torque, torque]))
}

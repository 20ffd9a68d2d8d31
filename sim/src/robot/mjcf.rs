//! One arm's URDF to MJCF: bodies, joints, geoms (pads with their taxel skins and
//! sensors), cameras, sites, actuators and mimic equalities (the rules: see
//! [`crate::robot`]).

use nalgebra::{UnitQuaternion, Vector3};
use urdf_rs::{Geometry, JointType};

use super::{ArmSpec, GripperDrive};
use crate::error::{Result, SimError};
use crate::servo;
use crate::tactile::layout;
use crate::xml::{Element, num, nums};

/// MJCF pieces of one arm, to be placed in the scene.
pub struct ArmMjcf {
    /// The base body with the whole chain inside.
    pub body: Element,
    /// `<position>` servos, one per driven joint (for `<actuator>`).
    pub actuators: Vec<Element>,
    /// `<joint>` equalities of the mimic joints (for `<equality>`).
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
            let (pos, quat) = layout::skin_pose(c.origin.xyz.0, c.origin.rpy.0, size.0);
            let (skin, sensor) = layout::skin_elements(&name, pos, quat);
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
            .attr("stiffness", num(layout::PAD_STIFFNESS))
            .attr("springref", "0")
            .attr("damping", num(layout::PAD_DAMPING))
            .attr("armature", num(layout::pad_armature(timestep)));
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
        .attr("kp", num(spec.servo.kp() * spec.servo_gain_scale[0]))
        .attr("kv", num(spec.servo.kv() * spec.servo_gain_scale[1]))
        .attr(
            "ctrlrange",
            nums(&[joint.limit.lower * gear, joint.limit.upper * gear]),
        )
        .attr("forcerange", nums(&[-torque, torque]))
}

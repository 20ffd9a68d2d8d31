//! Scene assembly: table, two SO-101 arms, cameras, objects → one MJCF document.
//!
//! World frame: the table top is the plane z = 0, +x points away from the arms' bases
//! (the arms face +x), +y is the left arm's side. The left arm's base frame is at
//! (0, +0.18, 0.0024), the right arm's at (0, -0.18, 0.0024): 0.36 m apart
//! ([`crate::robot::ARM_SPACING`]).
//!
//! Physics settings: 600 Hz (`timestep` 1/600 s, so the 30 Hz control rate and the
//! 120 Hz tactile rate are whole numbers of steps: 20 and 5), `implicitfast`
//! integrator, elliptic friction cones with `impratio` 10, as MuJoCo Menagerie uses for
//! this arm; fingertip pads use `condim` 6 contacts so a grasp resists twisting.
//!
//! Collision groups (contype / conaffinity bits): 1 = table and floor, 2 = objects,
//! 4 = robot. Robot geoms collide with objects and the table, not with each other
//! (links of the same arm overlap at their joints, and the two arms never meet in
//! the tasks).
//!
//! Spec side, as MuJoCo's `mjSpec` before `mjModel` and `mjData`: this module and
//! `robot` import only spec modules (`camera::spec`, `damage::model`,
//! `tactile::layout`, `tactile::relief`; besides `servo`, `xml`, `error`), never `twin`
//! or what imports it. Files: `object` ([`ObjectSpec`]), `fixture` ([`FixtureSpec`]),
//! `view` ([`ViewJitter`]), the rest of the scene here.

use std::path::{Path, PathBuf};

use crate::camera::spec::RenderSpec;
use crate::error::{Result, SimError};
use crate::robot::{self, ArmSpec};
use crate::tactile::layout;
use crate::xml::{Element, num, nums};

mod fixture;
mod object;
mod view;

pub use fixture::{CARTON_TAB_INSET, FixtureSpec, LID_STOP};
pub use object::{Look, ObjectSpec, ReferenceCurve, Shape};
pub use view::ViewJitter;

/// Physics timestep (s): 600 Hz.
pub const TIMESTEP: f64 = 1.0 / 600.0;

/// The fingertip pads' contact: friction (sliding, torsional, rolling), `solref`,
/// `solimp`. A compliant object's jar plates take these over (at a higher priority) so
/// the pads feel as they do on a rigid object.
pub const PAD_CONTACT: [&str; 3] = ["1.2 0.005 0.0005", "0.006 1", "0.95 0.99 0.001"];

/// The top camera: a RealSense D435 colour stream at 640×480. Intel's figure for the
/// sensor is 69°×42° at 16:9; the 4:3 640×480 stream keeps the 42° vertical field
/// (its intrinsics give fx ≈ 615 px, i.e. about 55° horizontally).
pub const TOP_CAMERA_FOVY_DEG: f64 = 42.0;
/// Height of the top camera's optical centre above the table (m).
pub const TOP_CAMERA_HEIGHT: f64 = 0.85;
/// The top camera looks straight down at this point of the table (m).
pub const TOP_CAMERA_TARGET: [f64; 2] = [0.25, 0.0];

/// Default camera image size (the paper's cameras: 640×480).
pub const DEFAULT_IMAGE: (u32, u32) = (640, 480);

/// Everything that decides the assembled scene.
#[derive(Debug, Clone)]
pub struct SceneSpec {
    /// The arms; empty for a bare table (used to compare renders).
    pub arms: Vec<ArmSpec>,
    /// The free objects on the table (the task's items).
    pub objects: Vec<ObjectSpec>,
    /// The static furniture (boxes, cartons).
    pub fixtures: Vec<FixtureSpec>,
    /// The offscreen buffer size written to the MJCF (`offwidth`, `offheight`) for
    /// viewers of an exported scene; [`crate::camera::CameraRig`] sizes its own buffer
    /// to the image it is asked for.
    pub max_image: (u32, u32),
    /// Rendering quality (multisampling, shadows, round-shape detail).
    pub render: RenderSpec,
    /// Physics timestep (s).
    pub timestep: f64,
    /// Gravity (m/s^2).
    pub gravity: [f64; 3],
    /// Give the fingertip pads their taxel skins and tactile sensors.
    pub tactile: bool,
    /// Multiplier of the pads' sliding friction (and of the compliant objects' plates,
    /// which share it): 1 for the elastomer's own; a robustness sweep's slicker or
    /// grippier grasp.
    pub pad_friction_scale: f64,
    /// Changes to the cameras and lights (a robustness sweep's knocked camera or
    /// dimmer room); none for the rig's view. No part of the physics.
    pub view: ViewJitter,
}

/// The pads' `friction` attribute at `scale` times the elastomer's sliding friction.
pub fn pad_friction(scale: f64) -> String {
    if scale == 1.0 {
        return PAD_CONTACT[0].to_string();
    }
    let mut parts: Vec<String> = PAD_CONTACT[0].split(' ').map(str::to_string).collect();
    if let Some(mu) = parts.first().and_then(|p| p.parse::<f64>().ok()) {
        parts[0] = crate::xml::num(mu * scale);
    }
    parts.join(" ")
}

/// Where the repository's `assets/` folder is: `HAPTIC_TWIN_ASSETS` if set, else the
/// folder next to the crate sources (what a checkout has).
pub fn assets_dir() -> PathBuf {
    if let Some(p) = std::env::var_os("HAPTIC_TWIN_ASSETS") {
        return PathBuf::from(p);
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets")
}

impl SceneSpec {
    /// The paper's bimanual platform on an empty table.
    pub fn paper() -> Self {
        let assets = assets_dir();
        SceneSpec {
            arms: vec![ArmSpec::paper_left(&assets), ArmSpec::paper_right(&assets)],
            objects: vec![],
            fixtures: vec![],
            max_image: DEFAULT_IMAGE,
            render: RenderSpec::default(),
            timestep: TIMESTEP,
            gravity: [0.0, 0.0, -9.81],
            tactile: true,
            pad_friction_scale: 1.0,
            view: ViewJitter::none(),
        }
    }

    /// The same table and cameras with no robot.
    pub fn empty_table() -> Self {
        SceneSpec {
            arms: vec![],
            ..Self::paper()
        }
    }

    /// The same scene with these objects on the table (replacing any).
    pub fn with_objects(mut self, objects: Vec<ObjectSpec>) -> Self {
        self.objects = objects;
        self
    }

    /// Assembles the MJCF document.
    pub fn to_mjcf(&self) -> Result<String> {
        Ok(self.to_element()?.to_xml())
    }

    /// Assembles the MJCF tree (the `<mujoco>` root), after checking the timestep,
    /// the objects (valid, names unique) and the render settings.
    pub fn to_element(&self) -> Result<Element> {
        if !(self.timestep > 0.0 && self.timestep <= 0.01) {
            return Err(SimError::Invalid {
                what: "timestep".into(),
                message: format!("{} s is outside (0, 0.01]", self.timestep),
            });
        }
        let mut names = std::collections::HashSet::new();
        for o in &self.objects {
            o.validate()?;
            if !names.insert(o.name.clone()) {
                return Err(SimError::Invalid {
                    what: format!("object `{}`", o.name),
                    message: "the name is used twice".into(),
                });
            }
        }
        self.render.validate()?;
        let (w, h) = self.max_image;
        let mut root = Element::new("mujoco").attr("model", "haptic-twin");
        root.children
            .extend(physics_elements(self.timestep, self.gravity));
        root.push(
            Element::new("visual")
                .child(
                    Element::new("global")
                        .attr("offwidth", w.max(DEFAULT_IMAGE.0))
                        .attr("offheight", h.max(DEFAULT_IMAGE.1)),
                )
                .child(
                    Element::new("quality")
                        .attr("offsamples", self.render.samples)
                        .attr("shadowsize", self.render.shadow_size)
                        .attr("numslices", self.render.slices)
                        .attr("numstacks", (self.render.slices / 2).max(4))
                        .attr("numquads", self.render.quads),
                )
                .child(
                    Element::new("headlight")
                        .attr("ambient", "0.25 0.25 0.25")
                        .attr("diffuse", "0.3 0.3 0.3")
                        .attr("specular", "0 0 0"),
                ),
        );
        root.push(defaults_with(self.pad_friction_scale));
        root.push(
            Element::new("asset")
                .child(
                    Element::new("texture")
                        .attr("name", "floor_grid")
                        .attr("type", "2d")
                        .attr("builtin", "checker")
                        .attr("rgb1", "0.25 0.27 0.3")
                        .attr("rgb2", "0.2 0.22 0.25")
                        .attr("width", "256")
                        .attr("height", "256"),
                )
                .child(
                    Element::new("material")
                        .attr("name", "floor")
                        .attr("texture", "floor_grid")
                        .attr("texrepeat", "8 8"),
                )
                .child(
                    Element::new("texture")
                        .comment("a light wood-grey table top with faint random marks")
                        .attr("name", "table_top")
                        .attr("type", "2d")
                        .attr("builtin", "flat")
                        .attr("mark", "random")
                        .attr("random", "0.08")
                        .attr("rgb1", "0.62 0.56 0.48")
                        .attr("markrgb", "0.5 0.44 0.37")
                        .attr("width", "256")
                        .attr("height", "256"),
                )
                .child(
                    Element::new("material")
                        .attr("name", "table")
                        .attr("texture", "table_top")
                        .attr("texrepeat", "4 4")
                        .attr("texuniform", "true"),
                ),
        );
        let mut world = Element::new("worldbody");
        world.push(
            Element::new("light")
                .attr("name", "key")
                .attr("pos", "0.3 0.4 1.6")
                .attr("dir", "-0.1 -0.25 -1")
                .attr("diffuse", "0.45 0.45 0.45")
                .attr("castshadow", self.render.shadows.to_string()),
        );
        world.push(
            Element::new("geom")
                .attr("name", "floor")
                .attr("type", "plane")
                .attr("pos", "0 0 -0.75")
                .attr("size", "3 3 0.1")
                .attr("material", "floor")
                .attr("class", "static"),
        );
        world.push(
            Element::new("geom")
                .comment("table: 1.2 m x 0.9 m, top surface at z = 0")
                .attr("name", "table")
                .attr("type", "box")
                .attr("pos", "0.25 0 -0.02")
                .attr("size", "0.6 0.45 0.02")
                .attr("material", "table")
                .attr("class", "static"),
        );
        // top camera: looks straight down, image up = +x (away from the arms), so the
        // left arm appears on the image's left
        world.push(
            Element::new("camera")
                .comment("top: RealSense D435 stand-in, looking down at the workspace")
                .attr("name", "top")
                .attr(
                    "pos",
                    nums(&[
                        TOP_CAMERA_TARGET[0],
                        TOP_CAMERA_TARGET[1],
                        TOP_CAMERA_HEIGHT,
                    ]),
                )
                .attr("xyaxes", "0 -1 0 1 0 0")
                .attr("fovy", num(TOP_CAMERA_FOVY_DEG)),
        );
        let mut actuators = Element::new("actuator");
        let mut equality = Element::new("equality");
        let mut sensors = Element::new("sensor");
        for arm in &self.arms {
            let urdf = robot::load_urdf(&arm.urdf)?;
            let m = robot::arm_to_mjcf(arm, &urdf, self.tactile, self.timestep)?;
            world.push(m.body);
            actuators.children.extend(m.actuators);
            equality.children.extend(m.equalities);
            sensors.children.extend(m.sensors);
        }
        if !sensors.children.is_empty() {
            // the skins' shared taxel grid
            if let Some(asset) = root.children.iter_mut().find(|e| e.tag == "asset") {
                asset.push(layout::skin_mesh_element());
            }
        }
        for f in &self.fixtures {
            f.validate()?;
            world.children.extend(f.elements());
        }
        for o in &self.objects {
            world.push(o.element(&pad_friction(self.pad_friction_scale)));
        }
        root.push(world);
        if !equality.children.is_empty() {
            root.push(equality);
        }
        if !actuators.children.is_empty() {
            root.push(actuators);
        }
        if !sensors.children.is_empty() {
            root.push(sensors);
        }
        self.view.apply(&mut root)?;
        Ok(root)
    }
}

/// The `<compiler>` and `<option>` elements every scene of ours shares: radians,
/// implicitfast, elliptic cones with impratio 10.
pub fn physics_elements(timestep: f64, gravity: [f64; 3]) -> [Element; 2] {
    [
        Element::new("compiler")
            .attr("angle", "radian")
            .attr("autolimits", "true"),
        Element::new("option")
            .attr("timestep", num(timestep))
            .attr("gravity", nums(&gravity))
            .attr("integrator", "implicitfast")
            .attr("cone", "elliptic")
            .attr("impratio", "10"),
    ]
}

/// The contact classes: `static`, `object`, `robot` and its `pad`.
pub fn defaults() -> Element {
    defaults_with(1.0)
}

/// [`defaults`] with the pads' friction at `pad_friction_scale` times their own.
pub fn defaults_with(pad_friction_scale: f64) -> Element {
    Element::new("default")
        .child(
            Element::new("default").attr("class", "static").child(
                Element::new("geom")
                    .attr("contype", "1")
                    .attr("conaffinity", "6")
                    .attr("friction", "0.8 0.005 0.0001"),
            ),
        )
        .child(
            Element::new("default").attr("class", "visual").child(
                Element::new("geom")
                    .comment("visual-only shapes: drawn by cameras, no contacts, no mass")
                    .attr("contype", "0")
                    .attr("conaffinity", "0")
                    .attr("group", "2")
                    .attr("mass", "0"),
            ),
        )
        .child(
            Element::new("default").attr("class", "object").child(
                Element::new("geom")
                    .attr("contype", "2")
                    .attr("conaffinity", "7")
                    .attr("condim", "6"),
            ),
        )
        .child(
            Element::new("default")
                .attr("class", "robot")
                .child(
                    Element::new("geom")
                        .attr("contype", "4")
                        .attr("conaffinity", "3")
                        .attr("friction", "0.8 0.005 0.0001")
                        .attr("rgba", "0.93 0.93 0.9 1"),
                )
                .child(
                    Element::new("default").attr("class", "pad").child(
                        Element::new("geom")
                            .comment("elastomer fingertip pads: grippy, twist-resistant, stiff enough that a 58 g egg squeezed at the servo's 58.8 N limit sinks in by about 0.2 mm")
                            .attr("condim", "6")
                            .attr("friction", pad_friction(pad_friction_scale))
                            .attr("solref", PAD_CONTACT[1])
                            .attr("solimp", PAD_CONTACT[2])
                            .attr("priority", "1")
                            .attr("rgba", "0.15 0.15 0.18 1"),
                    ),
                ),
        )
}

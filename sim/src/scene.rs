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

use std::path::{Path, PathBuf};

use crate::error::{Result, SimError};
use crate::robot::{self, ArmSpec};
use crate::tactile;
use crate::xml::{Element, num, nums};

/// Physics timestep (s): 600 Hz.
pub const TIMESTEP: f64 = 1.0 / 600.0;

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

/// A rigid primitive object placed in the scene (tasks add their own objects).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    pub name: String,
    pub shape: Shape,
    /// Mass (kg).
    pub mass: f64,
    /// Initial position (m) of the object's centre in the world frame.
    pub pos: [f64; 3],
    /// Initial rotation about world z (rad).
    #[serde(default)]
    pub yaw: f64,
    /// Sliding friction coefficient.
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// Rolling friction (m): how strongly a round object resists rolling.
    #[serde(default = "default_rolling")]
    pub rolling_friction: f64,
    /// RGBA colour.
    #[serde(default = "default_rgba")]
    pub rgba: [f64; 4],
    /// A static (welded) object instead of a free one.
    #[serde(default)]
    pub fixed: bool,
    /// How it breaks or deforms (none: it is rigid and unbreakable).
    #[serde(default)]
    pub damage: Option<crate::damage::DamageModel>,
    /// Surface texture the tactile skin feels (none: smooth). Sensing only: MuJoCo's
    /// contacts see the smooth shape.
    #[serde(default)]
    pub surface: Option<crate::tactile::SurfaceRelief>,
    /// Visual-only decoration drawn on it (no contacts, no mass).
    #[serde(default)]
    pub look: Look,
}

/// What an object looks like beyond its colour: visual-only geoms on its body.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Look {
    /// Just the shape in its colour.
    #[default]
    Plain,
    /// A jar (a cylinder): a screw lid on top and a paper label round the middle.
    Jar,
    /// A waffle (a box): a raised grid on its top and bottom faces.
    Waffle,
}

fn default_friction() -> f64 {
    0.8
}
fn default_rolling() -> f64 {
    1e-4
}
fn default_rgba() -> [f64; 4] {
    [0.85, 0.55, 0.2, 1.0]
}

/// Static furniture of a task: where objects go.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum FixtureSpec {
    /// An open-top box standing on the table: four walls around an inner footprint.
    OpenBox {
        name: String,
        /// Centre of the footprint on the table (m).
        centre: [f64; 2],
        /// Inner length along x and y (m).
        inner: [f64; 2],
        /// Wall height (m).
        wall_height: f64,
        /// Wall thickness (m).
        #[serde(default = "default_wall")]
        wall_thickness: f64,
    },
    /// An egg carton: a base block the egg rests on, four corner posts and a lid
    /// hinged along the back (+x) edge, with a tab on its +y side to lift it by.
    /// Closed, the lid rests on the posts above the egg; pushed past upright it falls
    /// open onto its stop (115°).
    EggCarton {
        name: String,
        /// Centre of the footprint (m).
        centre: [f64; 2],
        /// Footprint along x and y (m).
        size: [f64; 2],
        /// Height of the base the egg rests on (m).
        base_height: f64,
        /// Height of the closed lid above the base (m).
        lid_clearance: f64,
    },
}

/// How far the carton's tab sits behind the lid's front edge (m): the tab sticks out
/// of the lid's +y side (towards the left arm), 3 cm in from the front.
pub const CARTON_TAB_INSET: f64 = 0.03;

/// Opening angle at which an egg carton's lid stops (rad, 115°).
pub const LID_STOP: f64 = 2.0;

fn default_wall() -> f64 {
    0.004
}

impl FixtureSpec {
    fn validate(&self) -> Result<()> {
        match self {
            FixtureSpec::EggCarton {
                name,
                centre,
                size,
                base_height,
                lid_clearance,
            } => {
                let ok = centre.iter().all(|v| v.is_finite())
                    && size.iter().all(|v| *v > 0.03 && *v < 0.5)
                    && *base_height > 0.005
                    && *base_height < 0.2
                    && *lid_clearance > 0.01
                    && *lid_clearance < 0.2;
                if !ok {
                    return Err(SimError::Invalid {
                        what: format!("fixture `{name}`"),
                        message: "egg_carton needs 0.03 < size < 0.5 m, 0.005 < base_height < 0.2 m, 0.01 < lid_clearance < 0.2 m".into(),
                    });
                }
            }
            FixtureSpec::OpenBox {
                name,
                centre,
                inner,
                wall_height,
                wall_thickness,
            } => {
                let ok = centre.iter().all(|v| v.is_finite())
                    && inner.iter().all(|v| *v > 0.0 && *v < 1.0)
                    && *wall_height > 0.0
                    && *wall_height < 0.5
                    && *wall_thickness > 0.0
                    && *wall_thickness < 0.05;
                if !ok {
                    return Err(SimError::Invalid {
                        what: format!("fixture `{name}`"),
                        message: "open_box needs finite centre, 0 < inner < 1 m, 0 < wall_height < 0.5 m, 0 < wall_thickness < 0.05 m".into(),
                    });
                }
            }
        }
        Ok(())
    }

    fn elements(&self) -> Vec<Element> {
        match self {
            FixtureSpec::EggCarton {
                name,
                centre,
                size,
                base_height,
                lid_clearance,
            } => {
                let (hx, hy) = (size[0] / 2.0, size[1] / 2.0);
                let top = base_height + lid_clearance;
                let mut out = vec![
                    Element::new("geom")
                        .attr("name", format!("{name}_base"))
                        .attr("type", "box")
                        .attr("class", "static")
                        .attr("pos", nums(&[centre[0], centre[1], base_height / 2.0]))
                        .attr("size", nums(&[hx, hy, base_height / 2.0]))
                        .attr("rgba", "0.55 0.55 0.56 1"),
                ];
                for (k, (sx, sy)) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)]
                    .iter()
                    .enumerate()
                {
                    out.push(
                        Element::new("geom")
                            .attr("name", format!("{name}_post_{k}"))
                            .attr("type", "box")
                            .attr("class", "static")
                            .attr(
                                "pos",
                                nums(&[
                                    centre[0] + sx * (hx - 0.004),
                                    centre[1] + sy * (hy - 0.004),
                                    base_height + lid_clearance / 2.0,
                                ]),
                            )
                            .attr("size", nums(&[0.004, 0.004, lid_clearance / 2.0]))
                            .attr("rgba", "0.55 0.55 0.56 1"),
                    );
                }
                // the lid hinges on the back edge; its plate and tab reach towards -x
                out.push(
                    Element::new("body")
                        .attr("name", format!("{name}_lid"))
                        .attr("pos", nums(&[centre[0] + hx, centre[1], top + 0.002]))
                        .child(
                            Element::new("joint")
                                .attr("name", format!("{name}_lid_hinge"))
                                .attr("type", "hinge")
                                .attr("axis", "0 1 0")
                                .attr("range", nums(&[0.0, LID_STOP]))
                                .attr("damping", "0.002"),
                        )
                        .child(
                            Element::new("geom")
                                .attr("name", format!("{name}_lid"))
                                .attr("type", "box")
                                .attr("class", "object")
                                .attr("pos", nums(&[-hx, 0.0, 0.0]))
                                .attr("size", nums(&[hx, hy, 0.002]))
                                .attr("mass", "0.02")
                                .attr("rgba", "0.66 0.66 0.67 1"),
                        )
                        .child(
                            Element::new("geom")
                                .attr("name", format!("{name}_tab"))
                                .attr("type", "box")
                                .attr("class", "object")
                                .attr(
                                    "pos",
                                    nums(&[-(size[0] - CARTON_TAB_INSET), hy + 0.015, 0.0]),
                                )
                                .attr("size", nums(&[0.012, 0.015, 0.002]))
                                .attr("mass", "0.002")
                                .attr("rgba", "0.66 0.66 0.67 1"),
                        ),
                );
                out
            }
            FixtureSpec::OpenBox {
                name,
                centre,
                inner,
                wall_height,
                wall_thickness,
            } => {
                let (hx, hy, hz, t) = (
                    inner[0] / 2.0,
                    inner[1] / 2.0,
                    wall_height / 2.0,
                    *wall_thickness,
                );
                let walls = [
                    ([centre[0] + hx + t / 2.0, centre[1]], [t / 2.0, hy + t]),
                    ([centre[0] - hx - t / 2.0, centre[1]], [t / 2.0, hy + t]),
                    ([centre[0], centre[1] + hy + t / 2.0], [hx, t / 2.0]),
                    ([centre[0], centre[1] - hy - t / 2.0], [hx, t / 2.0]),
                ];
                walls
                    .iter()
                    .enumerate()
                    .map(|(k, (p, h))| {
                        Element::new("geom")
                            .attr("name", format!("{name}_wall_{k}"))
                            .attr("type", "box")
                            .attr("class", "static")
                            .attr("pos", nums(&[p[0], p[1], hz]))
                            .attr("size", nums(&[h[0], h[1], hz]))
                            .attr("rgba", "0.55 0.4 0.25 1")
                    })
                    .collect()
            }
        }
    }
}

/// Primitive shapes, sizes in metres.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum Shape {
    Box { size: [f64; 3] },
    Sphere { radius: f64 },
    Cylinder { radius: f64, height: f64 },
    Capsule { radius: f64, height: f64 },
    Ellipsoid { radii: [f64; 3] },
}

impl Shape {
    fn geom(&self, g: Element) -> Element {
        match self {
            Shape::Box { size } => g
                .attr("type", "box")
                .attr("size", nums(&size.map(|s| s / 2.0))),
            Shape::Sphere { radius } => g.attr("type", "sphere").attr("size", num(*radius)),
            Shape::Cylinder { radius, height } => g
                .attr("type", "cylinder")
                .attr("size", nums(&[*radius, height / 2.0])),
            Shape::Capsule { radius, height } => g
                .attr("type", "capsule")
                .attr("size", nums(&[*radius, height / 2.0])),
            Shape::Ellipsoid { radii } => g.attr("type", "ellipsoid").attr("size", nums(radii)),
        }
    }

    fn dims(&self) -> Vec<f64> {
        match self {
            Shape::Box { size } => size.to_vec(),
            Shape::Sphere { radius } => vec![*radius],
            Shape::Cylinder { radius, height } | Shape::Capsule { radius, height } => {
                vec![*radius, *height]
            }
            Shape::Ellipsoid { radii } => radii.to_vec(),
        }
    }
}

impl ObjectSpec {
    fn validate(&self) -> Result<()> {
        let what = format!("object `{}`", self.name);
        let bad = |message: String| SimError::Invalid {
            what: what.clone(),
            message,
        };
        if self
            .shape
            .dims()
            .iter()
            .any(|d| !(*d > 0.0 && d.is_finite()))
        {
            return Err(bad(format!(
                "sizes {:?} must be positive",
                self.shape.dims()
            )));
        }
        if !(self.mass > 0.0 && self.mass.is_finite()) {
            return Err(bad(format!("mass {} must be positive", self.mass)));
        }
        if self
            .pos
            .iter()
            .chain(std::iter::once(&self.yaw))
            .any(|v| !v.is_finite())
        {
            return Err(bad("pose has a non-finite value".into()));
        }
        if !(self.friction >= 0.0) {
            return Err(bad(format!("friction {} must be >= 0", self.friction)));
        }
        if !(self.rolling_friction >= 0.0 && self.rolling_friction < 0.1) {
            return Err(bad(format!(
                "rolling_friction {} must be in [0, 0.1)",
                self.rolling_friction
            )));
        }
        if let Some(d) = &self.damage {
            d.validate().map_err(|e| bad(e.to_string()))?;
        }
        if let Some(r) = &self.surface {
            r.validate().map_err(bad)?;
            if !matches!(self.shape, Shape::Box { .. }) {
                return Err(bad("a surface grid is defined on box faces only".into()));
            }
        }
        match (self.look, &self.shape) {
            (Look::Plain, _)
            | (Look::Jar, Shape::Cylinder { .. })
            | (Look::Waffle, Shape::Box { .. }) => {}
            (look, _) => {
                return Err(bad(format!(
                    "look `{look:?}` needs a {} shape",
                    if look == Look::Jar { "cylinder" } else { "box" }
                )));
            }
        }
        Ok(())
    }

    fn element(&self) -> Element {
        let geom = self
            .shape
            .geom(Element::new("geom"))
            .attr("name", &self.name)
            .attr("mass", num(self.mass))
            .attr("class", "object")
            .attr(
                "friction",
                nums(&[self.friction, 0.005, self.rolling_friction]),
            )
            .attr("rgba", nums(&self.rgba));
        let mut body = Element::new("body")
            .attr("name", &self.name)
            .attr("pos", nums(&self.pos))
            .attr("euler", format!("0 0 {}", num(self.yaw)));
        if !self.fixed {
            body.push(Element::new("freejoint").attr("name", format!("{}_free", self.name)));
        }
        body.push(geom);
        body.children.extend(self.look_elements());
        body
    }

    /// The visual-only geoms of [`ObjectSpec::look`] (class `visual`).
    fn look_elements(&self) -> Vec<Element> {
        let g = |suffix: &str, kind: &str, pos: [f64; 3], size: &[f64], rgba: &str| {
            Element::new("geom")
                .attr("name", format!("{}_{suffix}_visual", self.name))
                .attr("class", "visual")
                .attr("type", kind)
                .attr("pos", nums(&pos))
                .attr("size", nums(size))
                .attr("rgba", rgba)
        };
        match (self.look, &self.shape) {
            (Look::Jar, Shape::Cylinder { radius, height }) => {
                let (r, hz) = (*radius, height / 2.0);
                vec![
                    // a gold screw lid standing 5 mm proud of the glass
                    g(
                        "lid",
                        "cylinder",
                        [0.0, 0.0, hz - 0.004],
                        &[r * 1.04, 0.009],
                        "0.78 0.62 0.25 1",
                    ),
                    g(
                        "lid_top",
                        "cylinder",
                        [0.0, 0.0, hz + 0.005],
                        &[r * 0.9, 0.0008],
                        "0.86 0.72 0.34 1",
                    ),
                    // a cream paper label round the middle
                    g(
                        "label",
                        "cylinder",
                        [0.0, 0.0, -0.1 * hz],
                        &[r * 1.006, 0.35 * hz],
                        "0.93 0.9 0.8 1",
                    ),
                ]
            }
            (Look::Waffle, Shape::Box { size }) => {
                let (hx, hy, hz) = (size[0] / 2.0, size[1] / 2.0, size[2] / 2.0);
                let mut out = vec![];
                let rgba = "0.78 0.55 0.22 1";
                for side in [1.0, -1.0] {
                    let z = side * (hz + 0.0006);
                    // ridges 11 mm apart both ways, as on a Belgian waffle
                    let (nx, ny) = (
                        (size[0] / 0.011).round() as i32,
                        (size[1] / 0.011).round() as i32,
                    );
                    for i in 1..nx {
                        let x = -hx + i as f64 * size[0] / nx as f64;
                        let tag =
                            format!("ridge_x{i}_{}", if side > 0.0 { "top" } else { "bottom" });
                        out.push(g(
                            &tag,
                            "box",
                            [x, 0.0, z],
                            &[0.0012, hy * 0.97, 0.0008],
                            rgba,
                        ));
                    }
                    for j in 1..ny {
                        let y = -hy + j as f64 * size[1] / ny as f64;
                        let tag =
                            format!("ridge_y{j}_{}", if side > 0.0 { "top" } else { "bottom" });
                        out.push(g(
                            &tag,
                            "box",
                            [0.0, y, z],
                            &[hx * 0.97, 0.0012, 0.0008],
                            rgba,
                        ));
                    }
                }
                out
            }
            _ => vec![],
        }
    }
}

/// Everything that decides the assembled scene.
#[derive(Debug, Clone)]
pub struct SceneSpec {
    /// The arms; empty for a bare table (used to compare renders).
    pub arms: Vec<ArmSpec>,
    pub objects: Vec<ObjectSpec>,
    pub fixtures: Vec<FixtureSpec>,
    /// The offscreen buffer size written to the MJCF (`offwidth`, `offheight`) for
    /// viewers of an exported scene; [`crate::camera::CameraRig`] sizes its own buffer
    /// to the image it is asked for.
    pub max_image: (u32, u32),
    /// Rendering quality (multisampling, shadows, round-shape detail).
    pub render: crate::camera::RenderSpec,
    pub timestep: f64,
    /// Gravity (m/s^2).
    pub gravity: [f64; 3],
    /// Give the fingertip pads their taxel skins and tactile sensors.
    pub tactile: bool,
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
            render: crate::camera::RenderSpec::default(),
            timestep: TIMESTEP,
            gravity: [0.0, 0.0, -9.81],
            tactile: true,
        }
    }

    /// The same table and cameras with no robot.
    pub fn empty_table() -> Self {
        SceneSpec {
            arms: vec![],
            ..Self::paper()
        }
    }

    pub fn with_objects(mut self, objects: Vec<ObjectSpec>) -> Self {
        self.objects = objects;
        self
    }

    /// Assembles the MJCF document.
    pub fn to_mjcf(&self) -> Result<String> {
        Ok(self.to_element()?.to_xml())
    }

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
        root.push(defaults());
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
                asset.push(tactile::skin_mesh_element());
            }
        }
        for f in &self.fixtures {
            f.validate()?;
            world.children.extend(f.elements());
        }
        for o in &self.objects {
            world.push(o.element());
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
                            .attr("friction", "1.2 0.005 0.0005")
                            .attr("solref", "0.006 1")
                            .attr("solimp", "0.95 0.99 0.001")
                            .attr("priority", "1")
                            .attr("rgba", "0.15 0.15 0.18 1"),
                    ),
                ),
        )
}

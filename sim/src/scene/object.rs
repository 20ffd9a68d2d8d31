//! The scene's objects: [`ObjectSpec`] (shape, mass, pose, friction, damage, surface,
//! look), its checks, and its MJCF body (the shape's geom, a free joint unless fixed,
//! the look's visual-only geoms; a compliant object's core and plates).

use crate::damage::model::{DamageModel, PACK_TRAVEL_M, PLATE_TRAVEL_M};
use crate::error::{Result, SimError};
use crate::tactile::relief::SurfaceRelief;
use crate::xml::{Element, num, nums};

/// Largest size of an object along any axis (m): twice the table's length.
const MAX_SIZE_M: f64 = 2.4;

/// A rigid primitive object placed in the scene (tasks add their own objects).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Name of its body and geom (unique in the scene); its free joint is `{name}_free`.
    pub name: String,
    /// The collision shape and its size.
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
    pub damage: Option<DamageModel>,
    /// Surface texture the tactile skin feels (none: smooth). Sensing only: MuJoCo's
    /// contacts see the smooth shape.
    #[serde(default)]
    pub surface: Option<SurfaceRelief>,
    /// Visual-only decoration drawn on it (no contacts, no mass).
    #[serde(default)]
    pub look: Look,
    /// The published or estimated force–deflection curve the object should follow
    /// under a two-pad squeeze, with its source (`haptic-twin object probe` draws it
    /// beside the twin's). Documentation only: the physics never reads it.
    #[serde(default)]
    pub reference: Option<ReferenceCurve>,
}

/// A force–deflection curve to compare the twin's squeeze with.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceCurve {
    /// Deflection across the object (mm), rising.
    pub deflection_mm: Vec<f64>,
    /// One pad's force at each deflection (N).
    pub force_n: Vec<f64>,
    /// Where the figures come from (a citation, or "estimate: ..." with its reasoning).
    pub source: String,
}

impl ReferenceCurve {
    fn validate(&self) -> std::result::Result<(), String> {
        if self.deflection_mm.len() != self.force_n.len() || self.force_n.len() < 2 {
            return Err(format!(
                "reference: {} deflections and {} forces (at least 2 of each, as many of each)",
                self.deflection_mm.len(),
                self.force_n.len()
            ));
        }
        if self
            .deflection_mm
            .iter()
            .chain(&self.force_n)
            .any(|v| !v.is_finite())
        {
            return Err("reference: a value is not finite".into());
        }
        if self.deflection_mm.windows(2).any(|w| w[1] < w[0]) {
            return Err("reference: deflection_mm must not decrease".into());
        }
        if self.source.trim().is_empty() {
            return Err("reference: the source must be named".into());
        }
        Ok(())
    }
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

/// Primitive shapes, sizes in metres.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum Shape {
    /// A box, axis-aligned before the object's yaw.
    Box {
        /// Full edge lengths along x, y, z (m).
        size: [f64; 3],
    },
    /// A sphere.
    Sphere {
        /// Radius (m).
        radius: f64,
    },
    /// An upright cylinder (axis along z).
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Full height (m).
        height: f64,
    },
    /// An upright capsule (axis along z).
    Capsule {
        /// Radius of the cylinder and its hemispherical caps (m).
        radius: f64,
        /// Length of the cylindrical part between the cap centres (m), caps excluded.
        height: f64,
    },
    /// An ellipsoid, axis-aligned before the object's yaw.
    Ellipsoid {
        /// Semi-axes along x, y, z (m).
        radii: [f64; 3],
    },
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
    pub(crate) fn validate(&self) -> Result<()> {
        let what = format!("object `{}`", self.name);
        let bad = |message: String| SimError::Invalid {
            what: what.clone(),
            message,
        };
        // bounded above as well: the look's decoration scales with the size (a waffle's
        // ridges every 11 mm), so a 4e9 m box built 2^31 geoms and never finished
        if self
            .shape
            .dims()
            .iter()
            .any(|d| !(*d > 0.0 && *d <= MAX_SIZE_M))
        {
            return Err(bad(format!(
                "sizes {:?} must be positive and at most {MAX_SIZE_M} m (the table is 1.2 m long)",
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
            match (d, &self.shape) {
                (DamageModel::WallPlates { .. }, Shape::Cylinder { radius, height })
                    if *radius < 0.015 || *height < 0.03 =>
                {
                    return Err(bad(format!(
                        "wall plates need a cylinder at least 15 mm in radius and 30 mm tall, not {:.1} x {:.1} mm",
                        radius * 1e3,
                        height * 1e3
                    )));
                }
                (DamageModel::CrushablePack { .. }, Shape::Box { size })
                    if size[0].min(size[1]) < 0.02 || size[2] < 0.01 =>
                {
                    return Err(bad(format!(
                        "a crushable pack needs a box at least 20 mm wide and 10 mm tall, not {size:?} m"
                    )));
                }
                (DamageModel::WallPlates { .. }, Shape::Cylinder { .. })
                | (DamageModel::CrushablePack { .. }, Shape::Box { .. }) => {}
                (DamageModel::WallPlates { .. }, _) => {
                    return Err(bad("damage `wall_plates` needs a cylinder shape".into()));
                }
                (DamageModel::CrushablePack { .. }, _) => {
                    return Err(bad("damage `crushable_pack` needs a box shape".into()));
                }
                _ => {}
            }
        }
        if let Some(r) = &self.reference {
            r.validate().map_err(&bad)?;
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

    /// The object's body; `pad_friction` is the pads' `friction` attribute, which a
    /// compliant object's plates share (see [`crate::scene::pad_friction`]).
    pub(crate) fn element(&self, pad_friction: &str) -> Element {
        let plates = self.plates();
        let shape = match (&self.damage, &self.shape) {
            (Some(DamageModel::WallPlates { .. }), Shape::Cylinder { radius, height }) => {
                Shape::Cylinder {
                    radius: radius - PLATE_T_M - PLATE_TRAVEL_M,
                    height: *height,
                }
            }
            (Some(DamageModel::CrushablePack { .. }), Shape::Box { size }) => {
                let mut core = *size;
                core[pack_axis(size)] -= 2.0 * (PLATE_T_M + PACK_TRAVEL_M);
                Shape::Box { size: core }
            }
            _ => self.shape.clone(),
        };
        let plate_mass: f64 = plates.iter().map(|p| p.mass).sum();
        let geom = shape
            .geom(Element::new("geom"))
            .attr("name", &self.name)
            .attr("mass", num(self.mass - plate_mass))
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
        body.children.extend(
            plates
                .iter()
                .enumerate()
                .map(|(i, p)| p.element(self, i, pad_friction)),
        );
        body.children.extend(self.look_elements());
        body
    }

    /// A compliant object's plates (none for a rigid one).
    fn plates(&self) -> Vec<PlateSpec> {
        match (&self.damage, &self.shape) {
            (
                Some(DamageModel::WallPlates {
                    plates,
                    plate_n_per_m,
                    damping_n_s_per_m,
                    ..
                }),
                Shape::Cylinder { radius, height },
            ) => {
                let n = *plates;
                // 85 % of the n-gon's side: the plates never touch their neighbours
                let width = 0.85 * 2.0 * radius * (std::f64::consts::PI / n as f64).tan();
                (0..n)
                    .map(|i| {
                        let a = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
                        let rc = radius - PLATE_T_M / 2.0;
                        PlateSpec {
                            pos: [rc * a.cos(), rc * a.sin(), 0.0],
                            yaw: a,
                            half: [PLATE_T_M / 2.0, width / 2.0, height / 2.0 - 0.008],
                            mass: 0.0005,
                            stiffness: *plate_n_per_m,
                            damping: *damping_n_s_per_m,
                            // ω·dt = √(k / 0.0205 kg) / 600 Hz = 0.52 for 2 N/mm: a stable
                            // explicit-spring step; the plate's own 0.5 g would give 3.3
                            armature: 0.02,
                            travel: PLATE_TRAVEL_M,
                            pad_feel: true,
                        }
                    })
                    .collect()
            }
            (
                Some(DamageModel::CrushablePack {
                    damping_n_s_per_m, ..
                }),
                Shape::Box { size },
            ) => {
                let a = pack_axis(size);
                [1.0, -1.0]
                    .iter()
                    .map(|side| {
                        let mut pos = [0.0; 3];
                        pos[a] = side * (size[a] / 2.0 - PLATE_T_M / 2.0);
                        // a plate spans the face, 1 mm short of the top and bottom so
                        // that it never bears on the table
                        let mut half = [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0 - 0.001];
                        half[a] = PLATE_T_M / 2.0;
                        PlateSpec {
                            pos,
                            // the slide runs along the plate's local -x, inwards
                            yaw: if a == 0 {
                                if *side > 0.0 {
                                    0.0
                                } else {
                                    std::f64::consts::PI
                                }
                            } else if *side > 0.0 {
                                std::f64::consts::FRAC_PI_2
                            } else {
                                -std::f64::consts::FRAC_PI_2
                            },
                            half: [half[a], half[1 - a], half[2]],
                            mass: 0.002,
                            // the force law is applied by the damage tracker
                            stiffness: 0.0,
                            damping: *damping_n_s_per_m,
                            // ω·dt = √(20 N/mm / 0.052 kg) / 600 Hz = 1.03 at the wafers'
                            // stiffness, like the pads' own 1.15
                            armature: 0.05,
                            travel: PACK_TRAVEL_M,
                            pad_feel: false,
                        }
                    })
                    .collect()
            }
            _ => vec![],
        }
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
                let mut out = vec![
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
                ];
                if self.plates().is_empty() {
                    // a cream paper label round the middle (a compliant jar goes
                    // without: it would hide the wall's dents)
                    out.push(g(
                        "label",
                        "cylinder",
                        [0.0, 0.0, -0.1 * hz],
                        &[r * 1.006, 0.35 * hz],
                        "0.93 0.9 0.8 1",
                    ));
                }
                out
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

/// Thickness (m) of a compliant object's plates.
const PLATE_T_M: f64 = 0.002;

/// The axis (0: x, 1: y) across a pack's narrower horizontal width: its plates' normal.
fn pack_axis(size: &[f64; 3]) -> usize {
    if size[1] <= size[0] { 1 } else { 0 }
}

/// One plate of a compliant object, in the object's frame.
struct PlateSpec {
    /// Centre (m).
    pos: [f64; 3],
    /// Rotation about z (rad) that turns the plate's local +x outwards.
    yaw: f64,
    /// Half sizes (m): thickness, width, height.
    half: [f64; 3],
    mass: f64,
    /// Joint spring (N/m).
    stiffness: f64,
    /// Joint damping (N·s/m).
    damping: f64,
    /// Joint armature (kg), for a stable step.
    armature: f64,
    /// Inward travel (m) before the core.
    travel: f64,
    /// Takes the pad's contact feel at a higher priority with `condim` 3 (half the
    /// rows of the pads' `condim` 6), else the pad's priority decides.
    pad_feel: bool,
}

impl PlateSpec {
    /// The plate's body `{object}_plate{i}` with its slide joint and geom of that name.
    fn element(&self, o: &ObjectSpec, i: usize, pad_friction: &str) -> Element {
        let name = format!("{}_plate{i}", o.name);
        let mut geom = Element::new("geom")
            .attr("name", &name)
            .attr("class", "object")
            .attr("type", "box")
            .attr("size", nums(&self.half))
            .attr("mass", num(self.mass))
            // contype 2 / conaffinity 5: no contacts between plates (their core, their
            // parent, is excluded by MuJoCo's parent filter)
            .attr("contype", "2")
            .attr("conaffinity", "5")
            .attr("rgba", nums(&o.rgba));
        if self.pad_feel {
            geom = geom
                .attr("condim", "3")
                .attr("priority", "2")
                .attr("friction", pad_friction)
                .attr("solref", crate::scene::PAD_CONTACT[1])
                .attr("solimp", crate::scene::PAD_CONTACT[2]);
        } else {
            geom = geom.attr("friction", nums(&[o.friction, 0.005, o.rolling_friction]));
        }
        Element::new("body")
            .attr("name", &name)
            .attr("pos", nums(&self.pos))
            .attr("euler", format!("0 0 {}", num(self.yaw)))
            .child(
                Element::new("joint")
                    .attr("name", &name)
                    .attr("type", "slide")
                    .attr("axis", "-1 0 0")
                    .attr("stiffness", num(self.stiffness))
                    .attr("springref", "0")
                    .attr("damping", num(self.damping))
                    .attr("armature", num(self.armature))
                    .attr("limited", "true")
                    .attr("range", nums(&[-0.0005, self.travel])),
            )
            .child(geom)
    }
}

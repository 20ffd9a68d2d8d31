//! How the cameras and lights of a scene differ from the rig's ([`ViewJitter`]): a
//! camera knocked a few millimetres or degrees, another lens's field of view, a
//! brighter or dimmer room. Applied to the assembled MJCF element tree (every
//! `<camera>`, `<light>` and the `<headlight>`), so an exported scene shows it too.
//! Cameras and lights take no part in the physics: a jittered scene steps exactly as
//! the rig's. Spec side: touches only the element tree.

use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};

use haptic_common::SeededRng;

use crate::error::{Result, SimError};
use crate::xml::{Element, nums};

/// The largest camera shift (m), tilt (rad) and field-of-view change (deg) a scene
/// takes, and the range of the light's multiplier: past them the view no longer shows
/// the workspace the rig's does.
pub const MAX_SHIFT_M: f64 = 0.1;
/// See [`MAX_SHIFT_M`].
pub const MAX_TILT_RAD: f64 = std::f64::consts::FRAC_PI_6;
/// See [`MAX_SHIFT_M`].
pub const MAX_FOVY_CHANGE_DEG: f64 = 30.0;
/// See [`MAX_SHIFT_M`].
pub const LIGHT_SCALE: (f64, f64) = (0.05, 5.0);

/// Changes to the scene's cameras and lights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewJitter {
    /// Every camera moved this far (m), each in its own direction drawn from `seed`
    /// and the camera's name.
    pub shift_m: f64,
    /// Every camera turned this far (rad) about its optical centre, about an axis
    /// drawn from `seed` and its name.
    pub tilt_rad: f64,
    /// Added to every camera's vertical field of view (deg).
    pub fovy_deg: f64,
    /// Multiplier of every light's diffuse and ambient intensity (and the headlight's).
    pub light_scale: f64,
    /// Seed of the directions.
    pub seed: u64,
}

impl Default for ViewJitter {
    fn default() -> Self {
        Self::none()
    }
}

impl ViewJitter {
    /// The rig's own view.
    pub const fn none() -> Self {
        ViewJitter {
            shift_m: 0.0,
            tilt_rad: 0.0,
            fovy_deg: 0.0,
            light_scale: 1.0,
            seed: 0,
        }
    }

    /// No change?
    pub fn is_none(&self) -> bool {
        self.shift_m == 0.0
            && self.tilt_rad == 0.0
            && self.fovy_deg == 0.0
            && self.light_scale == 1.0
    }

    /// Checks the amounts against [`MAX_SHIFT_M`] and the others.
    pub fn validate(&self) -> Result<()> {
        let out = |what: &str, v: f64, allowed: String| {
            Err(bad(format!("`{what}` = {v}: allowed {allowed}")))
        };
        if !(self.shift_m >= 0.0 && self.shift_m <= MAX_SHIFT_M) {
            return out("shift_m", self.shift_m, format!("0..{MAX_SHIFT_M} m"));
        }
        if !(self.tilt_rad >= 0.0 && self.tilt_rad <= MAX_TILT_RAD) {
            return out("tilt_rad", self.tilt_rad, format!("0..{MAX_TILT_RAD} rad"));
        }
        if !(self.fovy_deg.abs() <= MAX_FOVY_CHANGE_DEG) {
            return out(
                "fovy_deg",
                self.fovy_deg,
                format!("-{MAX_FOVY_CHANGE_DEG}..{MAX_FOVY_CHANGE_DEG} deg"),
            );
        }
        let (lo, hi) = LIGHT_SCALE;
        if !(self.light_scale >= lo && self.light_scale <= hi) {
            return out("light_scale", self.light_scale, format!("{lo}..{hi}"));
        }
        Ok(())
    }

    /// Applies the changes to every camera and light under `root`.
    pub fn apply(&self, root: &mut Element) -> Result<()> {
        if self.is_none() {
            return Ok(());
        }
        self.validate()?;
        self.visit(root)
    }

    fn visit(&self, e: &mut Element) -> Result<()> {
        match e.tag.as_str() {
            "camera" => self.camera(e)?,
            "light" | "headlight" => {
                for key in ["diffuse", "ambient"] {
                    if let Some(v) = get(e, key) {
                        let rgb = parse(e, key, &v, 3)?;
                        let scaled: Vec<f64> = rgb
                            .iter()
                            .map(|c| (c * self.light_scale).min(1.0))
                            .collect();
                        set(e, key, nums(&scaled));
                    }
                }
            }
            _ => {}
        }
        for c in &mut e.children {
            self.visit(c)?;
        }
        Ok(())
    }

    fn camera(&self, e: &mut Element) -> Result<()> {
        let name = get(e, "name").unwrap_or_default();
        let mut rng = SeededRng::for_stream(self.seed, &format!("camera {name}"));
        let mut unit = || {
            let v = Vector3::new(rng.normal(), rng.normal(), rng.normal());
            // a zero draw (probability 0) would have no direction: take +z
            Unit::try_new(v, 1e-12).unwrap_or(Vector3::z_axis())
        };
        let (dir, axis) = (unit(), unit());
        if self.shift_m != 0.0 {
            let pos = match get(e, "pos") {
                Some(p) => parse(e, "pos", &p, 3)?,
                None => vec![0.0; 3],
            };
            let p = Vector3::new(pos[0], pos[1], pos[2]) + dir.into_inner() * self.shift_m;
            set(e, "pos", nums(&[p.x, p.y, p.z]));
        }
        if self.tilt_rad != 0.0 {
            let q = orientation(e)?;
            let turned = UnitQuaternion::from_axis_angle(&axis, self.tilt_rad) * q;
            e.attrs.retain(|(k, _)| {
                !matches!(
                    k.as_str(),
                    "quat" | "xyaxes" | "zaxis" | "euler" | "axisangle"
                )
            });
            e.attrs.push((
                "quat".into(),
                nums(&[turned.w, turned.i, turned.j, turned.k]),
            ));
        }
        if self.fovy_deg != 0.0 {
            let fovy = match get(e, "fovy") {
                Some(f) => parse(e, "fovy", &f, 1)?[0],
                // MuJoCo's default
                None => 45.0,
            };
            let f = fovy + self.fovy_deg;
            if !(f > 1.0 && f < 179.0) {
                return Err(bad(format!(
                    "camera `{name}`: field of view {fovy} + {} deg = {f} deg is outside 1..179",
                    self.fovy_deg
                )));
            }
            set(e, "fovy", crate::xml::num(f));
        }
        Ok(())
    }
}

/// A camera's orientation in its parent's frame, from `quat` or `xyaxes` (what our
/// scenes write); identity without either.
fn orientation(e: &Element) -> Result<UnitQuaternion<f64>> {
    if let Some(q) = get(e, "quat") {
        let q = parse(e, "quat", &q, 4)?;
        return Ok(UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            q[0], q[1], q[2], q[3],
        )));
    }
    if let Some(a) = get(e, "xyaxes") {
        let a = parse(e, "xyaxes", &a, 6)?;
        let x = Vector3::new(a[0], a[1], a[2]).normalize();
        // MuJoCo makes y orthogonal to x, then z = x × y
        let y = Vector3::new(a[3], a[4], a[5]);
        let y = (y - x * x.dot(&y)).normalize();
        let z = x.cross(&y);
        let m = Matrix3::from_columns(&[x, y, z]);
        return Ok(UnitQuaternion::from_rotation_matrix(
            &Rotation3::from_matrix_unchecked(m),
        ));
    }
    for other in ["zaxis", "euler", "axisangle"] {
        if get(e, other).is_some() {
            return Err(bad(format!(
                "camera `{}`: its orientation is given as `{other}`, which the view jitter does not read (give `quat` or `xyaxes`)",
                get(e, "name").unwrap_or_default()
            )));
        }
    }
    Ok(UnitQuaternion::identity())
}

fn bad(message: String) -> SimError {
    SimError::Invalid {
        what: "the view jitter (cameras and lights)".into(),
        message,
    }
}

fn get(e: &Element, key: &str) -> Option<String> {
    e.attrs
        .iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.clone())
}

fn set(e: &mut Element, key: &str, value: String) {
    match e.attrs.iter_mut().find(|(k, _)| k == key) {
        Some(slot) => slot.1 = value,
        None => e.attrs.push((key.to_string(), value)),
    }
}

fn parse(e: &Element, key: &str, text: &str, n: usize) -> Result<Vec<f64>> {
    let v: Vec<f64> = text
        .split_whitespace()
        .filter_map(|t| t.parse().ok())
        .collect();
    if v.len() != n || text.split_whitespace().count() != n {
        return Err(bad(format!(
            "<{} name=\"{}\"> `{key}` = \"{text}\": expected {n} numbers",
            e.tag,
            get(e, "name").unwrap_or_default()
        )));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Element {
        Element::new("worldbody")
            .child(
                Element::new("camera")
                    .attr("name", "top")
                    .attr("pos", "0.25 0 0.85")
                    .attr("xyaxes", "0 -1 0 1 0 0")
                    .attr("fovy", "42"),
            )
            .child(
                Element::new("light")
                    .attr("name", "key")
                    .attr("diffuse", "0.4 0.4 0.4"),
            )
    }

    #[test]
    fn a_camera_moves_as_far_as_asked_and_turns_as_far_as_asked() {
        let j = ViewJitter {
            shift_m: 0.01,
            tilt_rad: 0.05,
            fovy_deg: -4.0,
            light_scale: 0.5,
            seed: 3,
        };
        let before = cam();
        let mut after = cam();
        j.apply(&mut after).unwrap();
        let c = &after.children[0];
        let p = parse(c, "pos", &get(c, "pos").unwrap(), 3).unwrap();
        let moved = (Vector3::new(p[0], p[1], p[2]) - Vector3::new(0.25, 0.0, 0.85)).norm();
        assert!((moved - 0.01).abs() < 1e-6, "{moved}");
        let q0 = orientation(&before.children[0]).unwrap();
        let q1 = orientation(c).unwrap();
        assert!(
            (q0.angle_to(&q1) - 0.05).abs() < 1e-6,
            "{}",
            q0.angle_to(&q1)
        );
        assert_eq!(get(c, "fovy").as_deref(), Some("38"));
        assert_eq!(
            get(&after.children[1], "diffuse").as_deref(),
            Some("0.2 0.2 0.2")
        );
        // the same seed, the same view; another seed, another direction
        let mut again = cam();
        j.apply(&mut again).unwrap();
        assert_eq!(again.to_xml(), after.to_xml());
        let mut other = cam();
        ViewJitter { seed: 4, ..j }.apply(&mut other).unwrap();
        assert_ne!(other.to_xml(), after.to_xml());
        // none leaves the tree as it was
        let mut same = cam();
        ViewJitter::none().apply(&mut same).unwrap();
        assert_eq!(same.to_xml(), before.to_xml());
    }

    #[test]
    fn amounts_out_of_range_are_refused_by_name() {
        for (j, want) in [
            (
                ViewJitter {
                    shift_m: 0.5,
                    ..ViewJitter::none()
                },
                "shift_m",
            ),
            (
                ViewJitter {
                    tilt_rad: f64::NAN,
                    ..ViewJitter::none()
                },
                "tilt_rad",
            ),
            (
                ViewJitter {
                    fovy_deg: 40.0,
                    ..ViewJitter::none()
                },
                "fovy_deg",
            ),
            (
                ViewJitter {
                    light_scale: 0.0,
                    ..ViewJitter::none()
                },
                "light_scale",
            ),
        ] {
            let e = j.apply(&mut cam()).unwrap_err().to_string();
            assert!(e.contains(want), "{e}");
        }
    }
}

//! The two pads' sensor on a running twin ([`TactileArray`]): finds the pads in the
//! compiled model, samples them at the sensor's rate, and turns MuJoCo's contacts into
//! a frame (gaps, the skin's loads, slip, then the transducer).

use haptic_common::SeededRng;
use mujoco_rs::prelude::*;
use nalgebra::Vector3;

use super::config::TactileConfig;
use super::depth::{
    PadHandle, counterparts, face_normal, primitive_depths, primitive_gaps, taxels_in_world,
};
use super::frame::{SampleClock, TactileFrame};
use super::gap::GeomQuery;
use super::layout::{COLS, DepthMap, PAD_LINKS, PITCH, PadMap, REACH, ROWS, SKIN_VERTICES};
use super::relief::SurfaceRelief;
use super::skin::{self, separable_blur};
use super::transducer;
use crate::error::{Result, SimError};
use crate::twin::{Twin, object_id};

/// The two pads' sensor: reads MuJoCo's tactile output, applies the elastomer and the
/// transducer, and samples at the configured rate.
#[derive(Debug, Clone)]
pub struct TactileArray {
    pads: [PadHandle; 2],
    cfg: TactileConfig,
    rng: SeededRng,
    /// 1-D Gaussian weights for offsets -2..=2 taxels.
    kernel: [f64; 5],
    clock: SampleClock,
    /// Frames whose depths came from MuJoCo's native sensor (a non-primitive body
    /// touched a pad).
    native_reads: u64,
    /// Wall time spent sensing (not stepping), s.
    sensing_s: f64,
    /// Surface relief of object geoms, by geom id.
    surfaces: Vec<(usize, SurfaceRelief)>,
}

impl TactileArray {
    /// Finds the right gripper's pads and sensors in `twin`'s model.
    pub fn new(twin: &Twin, cfg: TactileConfig) -> Result<Self> {
        cfg.validate()?;
        let m = twin.model();
        let pad = |link: &str| -> Result<PadHandle> {
            let sensor = object_id(
                m,
                MjtObjBase::mjOBJ_SENSOR,
                &format!("right_{link}_tactile"),
            )?;
            let dim = m.sensor_dim()[sensor] as usize;
            if dim != 3 * SKIN_VERTICES {
                return Err(SimError::Invalid {
                    what: format!("sensor right_{link}_tactile"),
                    message: format!(
                        "has {dim} values, expected {} (3 x {SKIN_VERTICES} vertices)",
                        3 * SKIN_VERTICES
                    ),
                });
            }
            let skin = object_id(m, MjtObjBase::mjOBJ_GEOM, &format!("right_{link}_skin"))?;
            let mesh = m.geom_dataid()[skin] as usize;
            let first = m.mesh_vertadr()[mesh] as usize;
            let verts = &m.mesh_vert()[first..first + SKIN_VERTICES];
            Ok(PadHandle {
                geom: object_id(m, MjtObjBase::mjOBJ_GEOM, &format!("right_{link}"))?,
                skin,
                adr: m.sensor_adr()[sensor] as usize,
                taxels: std::array::from_fn(|v| verts[v].map(|c| c as f64)),
            })
        };
        let pads = [pad(PAD_LINKS[0])?, pad(PAD_LINKS[1])?];
        let s = cfg.spread_sigma_taxels;
        let kernel: [f64; 5] = std::array::from_fn(|k| {
            let d = k as f64 - 2.0;
            (-(d * d) / (2.0 * s * s)).exp()
        });
        Ok(TactileArray {
            pads,
            rng: SeededRng::new_mixed(cfg.seed),
            clock: SampleClock::new(cfg.rate_hz, twin.time()),
            cfg,
            kernel,
            native_reads: 0,
            sensing_s: 0.0,
            surfaces: vec![],
        })
    }

    /// Gives the skin the surface relief of these objects (by name: the geom of that
    /// name and the box geoms of its body and the bodies below, a compliant object's
    /// plates), which the scenario's objects declare (`surface`).
    pub fn with_surfaces(
        mut self,
        twin: &Twin,
        surfaces: &[(String, SurfaceRelief)],
    ) -> Result<Self> {
        for (name, relief) in surfaces {
            relief.validate().map_err(|message| SimError::Invalid {
                what: format!("object `{name}`"),
                message,
            })?;
            let g = object_id(twin.model(), MjtObjBase::mjOBJ_GEOM, name)?;
            let m = twin.model();
            for g in twin.object_geoms(m.geom_bodyid()[g] as usize) {
                if m.geom_type()[g] == MjtGeomBase::mjGEOM_BOX {
                    self.surfaces.push((g, *relief));
                }
            }
        }
        Ok(self)
    }

    /// The sensor's settings.
    pub fn config(&self) -> &TactileConfig {
        &self.cfg
    }

    /// Advances `twin` one physics step and returns the frames whose sample times the
    /// step reached (usually zero or one; several when the timestep exceeds the sample
    /// period, all holding the same state). MuJoCo evaluates the skins only on the
    /// steps that sample them.
    pub fn step(&mut self, twin: &mut Twin) -> Vec<TactileFrame> {
        twin.step();
        let due = self.clock.due(twin.time());
        if due.is_empty() {
            return vec![];
        }
        let t0 = std::time::Instant::now();
        if self.needs_native(twin) {
            twin.forward_sensing();
        }
        // one measurement of the state, held for every sample time reached
        let frame = self.measure_at(twin, due[0]);
        let frames = due
            .iter()
            .map(|t| TactileFrame {
                t: *t,
                ..frame.clone()
            })
            .collect();
        self.sensing_s += t0.elapsed().as_secs_f64();
        frames
    }

    /// Wall time spent sensing inside [`TactileArray::step`] so far (s): the physics
    /// steps are not counted.
    pub fn sensing_seconds(&self) -> f64 {
        self.sensing_s
    }

    /// Taxel depths (m) of pad `pad` against every geom touching it, from our own
    /// distance queries and from MuJoCo's native sensor (evaluated here), for
    /// checking one against the other. `None` if a non-primitive touches the pad.
    pub fn compare_depths(&self, twin: &mut Twin, pad: usize) -> Option<(DepthMap, DepthMap)> {
        twin.forward_sensing();
        let p = &self.pads[pad];
        let ours = primitive_depths(twin, p, &counterparts(twin, p.geom))?;
        let sd = twin.data().sensordata();
        let native =
            std::array::from_fn(|i| std::array::from_fn(|j| sd[p.adr + i * COLS + j].max(0.0)));
        Some((ours, native))
    }

    /// How many frames so far took their depths from MuJoCo's native sensor.
    pub fn native_reads(&self) -> u64 {
        self.native_reads
    }

    /// Whether a pad touches a body our own distance queries do not cover (a mesh).
    fn needs_native(&self, twin: &Twin) -> bool {
        self.pads.iter().any(|p| {
            counterparts(twin, p.geom)
                .iter()
                .any(|g| !GeomQuery::covers(twin, *g))
        })
    }

    /// A frame of the current state, stamped with the current time (recomputes the
    /// state's contacts and sensors; time does not advance).
    pub fn measure(&mut self, twin: &mut Twin) -> TactileFrame {
        twin.forward_sensing();
        self.measure_at(twin, twin.time())
    }

    fn measure_at(&mut self, twin: &Twin, t: f64) -> TactileFrame {
        let mut frame = TactileFrame {
            t,
            pads: [[[0.0; COLS]; ROWS]; 2],
            load: [[[0.0; COLS]; ROWS]; 2],
            slip: [[[0.0; COLS]; ROWS]; 2],
            normal_force: [0.0; 2],
        };
        let data = twin.data();
        let native = data.sensordata();
        for (p, pad) in self.pads.iter().enumerate() {
            // solved normal force on the pad geom, and its contact points
            let mut force = 0.0;
            let mut points = vec![];
            let mut others: Vec<usize> = vec![];
            // the body pressing hardest on the pad
            let mut strongest: Option<(usize, f64)> = None;
            for (k, c) in data.contact().iter().enumerate() {
                let (g1, g2) = (c.geom1 as usize, c.geom2 as usize);
                if g1 == pad.geom || g2 == pad.geom {
                    let f = data.contact_force(k)[0];
                    if f > 0.0 {
                        force += f;
                        points.push((c.pos, f));
                        let other = if g1 == pad.geom { g2 } else { g1 };
                        if !others.contains(&other) {
                            others.push(other);
                        }
                        if strongest.is_none_or(|(_, s)| f > s) {
                            strongest = Some((other, f));
                        }
                    }
                }
            }
            frame.normal_force[p] = force;
            // gap at each taxel: our point queries for primitive counterparts,
            // MuJoCo's native sensor for anything else (it sees gaps within REACH)
            let gaps = match primitive_gaps(twin, pad, &others, &self.surfaces) {
                Some(g) => g,
                None => {
                    self.native_reads += 1;
                    std::array::from_fn(|i| {
                        std::array::from_fn(|j| {
                            let d = native[pad.adr + i * COLS + j];
                            if d > 0.0 { REACH - d } else { f64::INFINITY }
                        })
                    })
                }
            };
            if !(force > 0.0) {
                continue;
            }
            // the skin: Winkler pressures carrying the solved force, then crosstalk,
            // then scaled back to the solved force; a touch that reaches no taxel
            // (between or beside them) is splatted at its contact points
            let kt = self.cfg.taxel_stiffness();
            let mut spread = match skin::winkler_loads(&gaps, force, kt, REACH) {
                Some(l) => separable_blur(&l, &self.kernel),
                None => [[0.0; COLS]; ROWS],
            };
            let mut total: f64 = spread.iter().flatten().sum();
            if !(total > 0.0) {
                spread = self.splat(twin, pad, &points);
                total = spread.iter().flatten().sum();
            }
            if total > 0.0 {
                for i in 0..ROWS {
                    for j in 0..COLS {
                        frame.load[p][i][j] = (force * spread[i][j] / total) as f32;
                    }
                }
            }
            frame.slip[p] = self.slip_map(twin, pad, &frame.load[p], strongest);
        }
        transducer::read_out(&self.cfg, &mut self.rng, &mut frame);
        frame
    }

    /// Slip speed (m/s) at each loaded taxel: the speed, along the face, of the body
    /// pressing hardest on the pad relative to the pad, at the taxel's position.
    /// (MuJoCo 3.17's native tactile slip planes read 0 for this layout, so the
    /// speed is taken from the two bodies' velocities instead.)
    fn slip_map(
        &self,
        twin: &Twin,
        pad: &PadHandle,
        load: &PadMap,
        strongest: Option<(usize, f64)>,
    ) -> PadMap {
        let mut out = [[0.0f32; COLS]; ROWS];
        let Some((other_geom, _)) = strongest else {
            return out;
        };
        let m = twin.model();
        let data = twin.data();
        let pad_body = m.geom_bodyid()[pad.geom] as usize;
        let other_body = m.geom_bodyid()[other_geom] as usize;
        let vel = |body: usize| -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
            let v = data.object_velocity(MjtObjBase::mjOBJ_BODY, body, false);
            (
                Vector3::new(v[0], v[1], v[2]),
                Vector3::new(v[3], v[4], v[5]),
                Vector3::from(data.xpos()[body]),
            )
        };
        let (wa, va, pa) = vel(pad_body);
        let (wb, vb, pb) = vel(other_body);
        let world = taxels_in_world(twin, pad);
        let normal = face_normal(&world);
        for (i, row) in load.iter().enumerate() {
            for (j, l) in row.iter().enumerate() {
                if *l > 0.0 {
                    let x = Vector3::from(world[i * COLS + j]);
                    let rel = (vb + wb.cross(&(x - pb))) - (va + wa.cross(&(x - pa)));
                    let tangential = rel - normal * rel.dot(&normal);
                    out[i][j] = tangential.norm() as f32;
                }
            }
        }
        out
    }

    /// Splats contact forces onto the taxels within a pitch of each contact point
    /// (tent weights), for touches that fall between taxels.
    fn splat(
        &self,
        twin: &Twin,
        pad: &PadHandle,
        points: &[([f64; 3], f64)],
    ) -> [[f64; COLS]; ROWS] {
        let world = taxels_in_world(twin, pad);
        let mut out = [[0.0; COLS]; ROWS];
        for (p, f) in points {
            let p = Vector3::from(*p);
            let w: Vec<f64> = world
                .iter()
                .map(|x| (1.0 - (Vector3::from(*x) - p).norm() / PITCH).max(0.0))
                .collect();
            let total: f64 = w.iter().sum();
            if total > 0.0 {
                for (v, wv) in w.iter().enumerate() {
                    out[v / COLS][v % COLS] += f * wv / total;
                }
            }
        }
        out
    }
}

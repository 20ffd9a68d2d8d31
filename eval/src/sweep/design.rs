//! A sweep's design: which values of which physical parameters its points take.
//! A grid moves one parameter at a time over evenly spaced values, the others left as
//! the scenario has them; a Latin hypercube spreads `samples` points over several
//! parameters at once, each parameter's range cut into `samples` equal strata with one
//! point in each. Pure arithmetic on [`Param`]s; touches nothing.

use haptic_common::SeededRng;

use crate::error::{EvalError, Result};
use crate::perturb::{Param, Perturbation};

/// One parameter's range in a sweep: `points` values from `lo` to `hi` (a grid's), or
/// the range a Latin hypercube fills.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    /// The parameter.
    pub param: Param,
    /// The range's lower end (the parameter's unit: a multiplier, or ms).
    pub lo: f64,
    /// The range's upper end.
    pub hi: f64,
    /// Grid points along the range, both ends included (a grid's; at least 2 unless
    /// `lo == hi`).
    pub points: usize,
}

impl Axis {
    /// Reads `NAME=MIN..MAX` or `NAME=MIN..MAX:POINTS` (`points` when no `:POINTS`).
    /// The range is checked as `--perturb` checks it (a parameter that does not
    /// exist, non-finite, MIN > MAX, outside what the physics accepts).
    pub fn parse(text: &str, points: usize) -> Result<Axis> {
        let bad = |why: String| EvalError::Invalid(format!("--param `{text}`: {why}"));
        let (range, n) = match text.rsplit_once(':') {
            Some((r, n)) => (
                r,
                n.trim()
                    .parse::<usize>()
                    .map_err(|_| bad(format!("`{n}` is not a number of points")))?,
            ),
            None => (text, points),
        };
        if !range.contains("..") {
            return Err(bad(
                "expected NAME=MIN..MAX[:POINTS] (e.g. strength=0.6..1.4:9)".into(),
            ));
        }
        let p = Perturbation::parse(range)?;
        let [(param, lo, hi)] = p.ranges() else {
            return Err(bad("give one parameter per --param".into()));
        };
        let axis = Axis {
            param: *param,
            lo: *lo,
            hi: *hi,
            points: n,
        };
        if n == 0 || (n == 1 && lo != hi) || n > 1000 {
            return Err(bad(format!(
                "{n} points: a grid takes 2..1000 points over a range (1 for a single value)"
            )));
        }
        Ok(axis)
    }

    /// The grid's values, both ends included.
    pub fn grid(&self) -> Vec<f64> {
        if self.points <= 1 {
            return vec![self.lo];
        }
        let n = (self.points - 1) as f64;
        // rounded to 1e-9, so that 0.6..1.4 in 5 gives 0.8, not 0.7999999999999999,
        // in tables and folder names; the ends exactly
        (0..self.points)
            .map(|i| match i {
                0 => self.lo,
                i if i + 1 == self.points => self.hi,
                i => ((self.lo + (self.hi - self.lo) * i as f64 / n) * 1e9).round() / 1e9,
            })
            .collect()
    }
}

/// How a sweep places its points.
#[derive(Debug, Clone, PartialEq)]
pub enum Design {
    /// Each axis's grid in turn, one parameter at a time.
    Grid(Vec<Axis>),
    /// `samples` points of a Latin hypercube over every axis, drawn from `seed`.
    Latin {
        /// The parameters and their ranges (`points` unused).
        axes: Vec<Axis>,
        /// Points in the hypercube (each axis's range is cut into this many strata).
        samples: usize,
        /// Seed of the strata's order and of the points within them.
        seed: u64,
    },
}

/// One point of a sweep: the parameters' values there.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// Position in the design (0-based): the point's folder name.
    pub index: usize,
    /// A grid point's axis (the one parameter it moves); `None` in a hypercube.
    pub axis: Option<Param>,
    /// The values, in [`Param::ALL`]'s order.
    pub values: Vec<(Param, f64)>,
}

impl Point {
    /// The point's value of `param`, if it sets one.
    pub fn value(&self, param: Param) -> Option<f64> {
        self.values.iter().find(|v| v.0 == param).map(|v| v.1)
    }

    /// The point as a perturbation of fixed values, on top of `base` (a parameter
    /// set by both takes the point's value). A value at the parameter's nominal
    /// ([`Param::nominal`]: a multiplier of 1, nothing added) that `base` does not
    /// range over is left out: it changes nothing, so the grids' nominal points are
    /// one evaluation, run once.
    pub fn perturbation(&self, base: &Perturbation) -> Result<Perturbation> {
        let mut ranges: Vec<(Param, f64, f64)> = base
            .ranges()
            .iter()
            .filter(|r| self.value(r.0).is_none())
            .copied()
            .collect();
        let in_base = |p: Param| base.ranges().iter().any(|r| r.0 == p);
        ranges.extend(
            self.values
                .iter()
                .filter(|&&(p, v)| v != p.nominal() || in_base(p))
                .map(|&(p, v)| (p, v, v)),
        );
        Perturbation::new(ranges)
    }
}

impl Design {
    /// The axes, in the order given.
    pub fn axes(&self) -> &[Axis] {
        match self {
            Design::Grid(a) | Design::Latin { axes: a, .. } => a,
        }
    }

    /// Checks the design: at least one axis, each parameter once, a hypercube of at
    /// least 2 points.
    pub fn validate(&self) -> Result<()> {
        let axes = self.axes();
        if axes.is_empty() {
            return Err(EvalError::Invalid(
                "a sweep needs a parameter (--param NAME=MIN..MAX)".into(),
            ));
        }
        for (i, a) in axes.iter().enumerate() {
            if axes[..i].iter().any(|b| b.param == a.param) {
                return Err(EvalError::Invalid(format!(
                    "--param `{}` is given twice",
                    a.param.name()
                )));
            }
        }
        if let Design::Latin { samples, .. } = self
            && !(2..=100_000).contains(samples)
        {
            return Err(EvalError::Invalid(format!(
                "--latin {samples}: a hypercube takes 2..100000 points"
            )));
        }
        Ok(())
    }

    /// The points, in order.
    pub fn points(&self) -> Vec<Point> {
        match self {
            Design::Grid(axes) => axes
                .iter()
                .flat_map(|a| a.grid().into_iter().map(move |v| (a.param, v)))
                .enumerate()
                .map(|(index, (p, v))| Point {
                    index,
                    axis: Some(p),
                    values: vec![(p, v)],
                })
                .collect(),
            Design::Latin {
                axes,
                samples,
                seed,
            } => {
                let n = *samples;
                let mut order: Vec<Param> = axes.iter().map(|a| a.param).collect();
                order.sort();
                // each axis: a random order of its n strata, and a uniform point in
                // each; its own stream, so adding an axis leaves the others' values
                let columns: Vec<Vec<f64>> = axes
                    .iter()
                    .map(|a| {
                        let mut rng = SeededRng::for_stream(*seed, a.param.name());
                        let mut strata: Vec<usize> = (0..n).collect();
                        // Fisher–Yates
                        for i in (1..n).rev() {
                            let j = (rng.next_u64() % (i as u64 + 1)) as usize;
                            strata.swap(i, j);
                        }
                        strata
                            .into_iter()
                            .map(|s| {
                                let u = (s as f64 + rng.uniform()) / n as f64;
                                a.lo + (a.hi - a.lo) * u
                            })
                            .collect()
                    })
                    .collect();
                (0..n)
                    .map(|index| {
                        let mut values: Vec<(Param, f64)> = axes
                            .iter()
                            .zip(&columns)
                            .map(|(a, c)| (a.param, c[index]))
                            .collect();
                        values.sort_by_key(|v| v.0);
                        Point {
                            index,
                            axis: None,
                            values,
                        }
                    })
                    .collect()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_spans_its_range_ends_included_one_parameter_at_a_time() {
        let a = Axis::parse("strength=0.6..1.4:5", 9).unwrap();
        assert_eq!(a.grid(), vec![0.6, 0.8, 1.0, 1.2, 1.4]);
        let b = Axis::parse("kp=0.5..2", 3).unwrap();
        let pts = Design::Grid(vec![a, b]).points();
        assert_eq!(pts.len(), 8);
        assert_eq!(pts[5].axis, Some(Param::Kp));
        assert_eq!(pts[5].values, vec![(Param::Kp, 0.5)]);
        assert_eq!(pts[7].value(Param::Kp), Some(2.0));
        assert_eq!(pts[7].value(Param::Strength), None);
        for (text, want) in [
            ("strength=0.6..1.4:0", "2..1000 points"),
            ("strength=0.6..1.4:1", "2..1000 points"),
            ("strength=0.6..1.4:x", "not a number of points"),
            ("strength=1.4..0.6", "min 1.4 > max 0.6"),
            ("gravity=1..2", "no parameter `gravity`"),
            ("strength=1", "expected NAME=MIN..MAX"),
            ("mass=0..2", "outside what the physics accepts"),
        ] {
            let e = Axis::parse(text, 5).unwrap_err().to_string();
            assert!(e.contains(want), "{text}: {e}");
        }
        let twice = Design::Grid(vec![b, b]).validate().unwrap_err().to_string();
        assert!(twice.contains("given twice"), "{twice}");
    }

    #[test]
    fn a_latin_hypercube_puts_one_point_in_each_stratum_of_every_axis() {
        let axes = vec![
            Axis::parse("strength=0.5..1.5", 2).unwrap(),
            Axis::parse("friction=0.8..1.2", 2).unwrap(),
        ];
        let d = Design::Latin {
            axes: axes.clone(),
            samples: 10,
            seed: 7,
        };
        let pts = d.points();
        assert_eq!(pts, d.points(), "the same seed, the same points");
        assert_eq!(pts.len(), 10);
        for a in &axes {
            let mut strata: Vec<usize> = pts
                .iter()
                .map(|p| {
                    let v = p.value(a.param).unwrap();
                    ((v - a.lo) / (a.hi - a.lo) * 10.0).floor() as usize
                })
                .collect();
            strata.sort();
            assert_eq!(strata, (0..10).collect::<Vec<_>>(), "{:?}", a.param);
        }
        // adding an axis leaves the others' values as they were
        let more = Design::Latin {
            axes: vec![axes[0], axes[1], Axis::parse("kp=0.5..2", 2).unwrap()],
            samples: 10,
            seed: 7,
        }
        .points();
        for (p, q) in pts.iter().zip(&more) {
            assert_eq!(p.value(Param::Strength), q.value(Param::Strength));
        }
        // a point on top of a base perturbation overrides the parameter it sets
        let base = Perturbation::parse("strength=0.9..1.1,latency_ms=0..30").unwrap();
        let p = pts[0].perturbation(&base).unwrap();
        let s = pts[0].value(Param::Strength).unwrap();
        assert!(p.ranges().contains(&(Param::Strength, s, s)));
        assert!(p.ranges().contains(&(Param::LatencyMs, 0.0, 30.0)));
    }
}

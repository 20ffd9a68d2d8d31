//! Feature statistics, as LeRobot keeps them: per element `min`, `max`, `mean`, `std`
//! (population) and the frame `count`; per episode in the episodes table and
//! aggregated over the dataset in `meta/stats.json`. Images get per-channel statistics
//! of values scaled to [0, 1], shape `[3, 1, 1]`.

use serde_json::Value;

/// Statistics of one feature over some frames.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureStats {
    /// Shape of `min`, `max`, `mean`, `std`.
    pub shape: Vec<usize>,
    /// Per-element minimum, in the feature's unit (images: per channel, 0..1).
    pub min: Vec<f64>,
    /// Per-element maximum.
    pub max: Vec<f64>,
    /// Per-element mean.
    pub mean: Vec<f64>,
    /// Per-element population standard deviation.
    pub std: Vec<f64>,
    /// Frames.
    pub count: u64,
}

/// The statistic names, in the order they are written.
pub const STAT_NAMES: [&str; 5] = ["min", "max", "mean", "std", "count"];

impl FeatureStats {
    /// Statistics of `values` = frames × `numel(shape)`, row-major.
    pub fn of(values: &[f64], shape: &[usize]) -> Self {
        let n: usize = shape.iter().product::<usize>().max(1);
        let frames = values.len() / n;
        let mut s = FeatureStats {
            shape: shape.to_vec(),
            min: vec![f64::INFINITY; n],
            max: vec![f64::NEG_INFINITY; n],
            mean: vec![0.0; n],
            std: vec![0.0; n],
            count: frames as u64,
        };
        for row in values.chunks_exact(n) {
            for (k, &v) in row.iter().enumerate() {
                s.min[k] = s.min[k].min(v);
                s.max[k] = s.max[k].max(v);
                s.mean[k] += v;
            }
        }
        let f = frames.max(1) as f64;
        s.mean.iter_mut().for_each(|m| *m /= f);
        for row in values.chunks_exact(n) {
            for (k, &v) in row.iter().enumerate() {
                s.std[k] += (v - s.mean[k]).powi(2);
            }
        }
        s.std.iter_mut().for_each(|v| *v = (*v / f).sqrt());
        if frames == 0 {
            s.min.iter_mut().for_each(|v| *v = 0.0);
            s.max.iter_mut().for_each(|v| *v = 0.0);
        }
        s
    }

    /// Per-channel statistics of RGB frames (`height × width × 3` bytes each).
    pub fn of_images(frames: &[&[u8]]) -> Self {
        let mut min = [f64::INFINITY; 3];
        let mut max = [f64::NEG_INFINITY; 3];
        let mut sum = [0.0f64; 3];
        let mut sq = [0.0f64; 3];
        let mut px = 0u64;
        for f in frames {
            for p in f.chunks_exact(3) {
                for c in 0..3 {
                    let v = p[c] as f64 / 255.0;
                    min[c] = min[c].min(v);
                    max[c] = max[c].max(v);
                    sum[c] += v;
                    sq[c] += v * v;
                }
                px += 1;
            }
        }
        let n = px.max(1) as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
        let std = (0..3)
            .map(|c| (sq[c] / n - mean[c] * mean[c]).max(0.0).sqrt())
            .collect();
        let fix = |v: f64| if v.is_finite() { v } else { 0.0 };
        FeatureStats {
            shape: vec![3, 1, 1],
            min: min.iter().map(|&v| fix(v)).collect(),
            max: max.iter().map(|&v| fix(v)).collect(),
            mean,
            std,
            count: frames.len() as u64,
        }
    }

    /// Combines per-episode statistics into dataset statistics (exact for min, max,
    /// mean and the population std).
    pub fn aggregate(parts: &[&FeatureStats]) -> Option<Self> {
        let first = parts.first()?;
        let n = first.mean.len();
        let total: u64 = parts.iter().map(|p| p.count).sum();
        let t = total.max(1) as f64;
        let mut out = FeatureStats {
            shape: first.shape.clone(),
            min: vec![f64::INFINITY; n],
            max: vec![f64::NEG_INFINITY; n],
            mean: vec![0.0; n],
            std: vec![0.0; n],
            count: total,
        };
        for p in parts {
            let w = p.count as f64 / t;
            for k in 0..n {
                out.min[k] = out.min[k].min(p.min[k]);
                out.max[k] = out.max[k].max(p.max[k]);
                out.mean[k] += w * p.mean[k];
            }
        }
        for p in parts {
            let w = p.count as f64 / t;
            for k in 0..n {
                out.std[k] += w * (p.std[k].powi(2) + (p.mean[k] - out.mean[k]).powi(2));
            }
        }
        out.std.iter_mut().for_each(|v| *v = v.sqrt());
        Some(out)
    }

    /// One statistic as nested JSON lists of the feature's shape.
    pub fn json(&self, stat: &str) -> Value {
        match stat {
            "min" => nest(&self.min, &self.shape),
            "max" => nest(&self.max, &self.shape),
            "mean" => nest(&self.mean, &self.shape),
            "std" => nest(&self.std, &self.shape),
            _ => Value::from(vec![self.count]),
        }
    }

    /// The values of one statistic, flattened (`count` as one value).
    pub fn values(&self, stat: &str) -> Vec<f64> {
        match stat {
            "min" => self.min.clone(),
            "max" => self.max.clone(),
            "mean" => self.mean.clone(),
            "std" => self.std.clone(),
            _ => vec![self.count as f64],
        }
    }
}

fn nest(values: &[f64], shape: &[usize]) -> Value {
    match shape {
        [] | [_] => Value::from(values.to_vec()),
        [_, rest @ ..] => {
            // the shape may come from a file: its product must not overflow
            let inner = rest
                .iter()
                .fold(1, |n: usize, &d| n.saturating_mul(d))
                .max(1);
            Value::from(
                values
                    .chunks(inner)
                    .map(|c| nest(c, rest))
                    .collect::<Vec<_>>(),
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aggregate_equals_stats_of_the_concatenation() {
        let a: Vec<f64> = (0..10).map(|i| (i * i) as f64).collect();
        let b: Vec<f64> = (0..6).map(|i| 3.0 - i as f64).collect();
        let all: Vec<f64> = a.iter().chain(&b).copied().collect();
        let (sa, sb) = (FeatureStats::of(&a, &[2]), FeatureStats::of(&b, &[2]));
        let agg = FeatureStats::aggregate(&[&sa, &sb]).unwrap();
        let direct = FeatureStats::of(&all, &[2]);
        assert_eq!(agg.count, 8);
        for k in 0..2 {
            assert!((agg.mean[k] - direct.mean[k]).abs() < 1e-12);
            assert!((agg.std[k] - direct.std[k]).abs() < 1e-9);
            assert_eq!(agg.min[k], direct.min[k]);
            assert_eq!(agg.max[k], direct.max[k]);
        }
        assert_eq!(
            FeatureStats::of(&[1.0; 8], &[2, 2]).json("mean"),
            serde_json::json!([[1.0, 1.0], [1.0, 1.0]])
        );
    }
}

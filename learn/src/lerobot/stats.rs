//! Per-feature statistics as lerobot's `compute_stats.py` keeps them: `min`, `max`, `mean`, `std`
//! (population), `count` and the quantiles `q01` ... `q99`, per element of a vector feature and
//! per channel of a camera (over its pixels scaled to [0, 1], shaped (3, 1, 1)).
//!
//! lerobot estimates its quantiles from a histogram; these are exact (numpy's linear
//! interpolation), which is what they estimate. Policies normalise with them, nothing checks
//! them against each other.

use serde_json::{Map, Value};

/// The quantiles lerobot keeps, as (name, fraction).
pub const QUANTILES: [(&str, f64); 5] = [
    ("q01", 0.01),
    ("q10", 0.10),
    ("q50", 0.50),
    ("q90", 0.90),
    ("q99", 0.99),
];

/// What the statistics are of: the shape they are written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A float vector (or a float scalar, one element).
    Float,
    /// An integer column: `min` and `max` are written as integers.
    Int,
    /// A camera: one value per channel, written (C, 1, 1).
    Image,
}

/// The statistics of one feature over some frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    pub kind: Kind,
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    /// Frames counted.
    pub count: u64,
    /// Per [`QUANTILES`] entry, one value per element.
    pub quantiles: Vec<Vec<f64>>,
}

/// The `q`-quantile of sorted `v`, numpy's default (linear) interpolation.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

impl Stats {
    /// Statistics of `columns` (one vector of values per element) over `count` frames.
    pub fn of_columns(kind: Kind, columns: Vec<Vec<f64>>, count: u64) -> Self {
        let mut s = Stats {
            kind,
            min: Vec::new(),
            max: Vec::new(),
            mean: Vec::new(),
            std: Vec::new(),
            count,
            quantiles: vec![Vec::new(); QUANTILES.len()],
        };
        for mut v in columns {
            v.sort_by(f64::total_cmp);
            let n = v.len().max(1) as f64;
            let mean = v.iter().sum::<f64>() / n;
            let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
            s.min.push(v.first().copied().unwrap_or(f64::NAN));
            s.max.push(v.last().copied().unwrap_or(f64::NAN));
            s.mean.push(mean);
            s.std.push(var.sqrt());
            for (i, (_, q)) in QUANTILES.iter().enumerate() {
                s.quantiles[i].push(quantile(&v, *q));
            }
        }
        s
    }

    /// Statistics of `rows` (one vector per frame, all of one length).
    pub fn of_rows(kind: Kind, rows: &[Vec<f64>]) -> Self {
        let dims = rows.first().map_or(0, Vec::len);
        let columns = (0..dims)
            .map(|d| rows.iter().map(|r| r[d]).collect())
            .collect();
        Self::of_columns(kind, columns, rows.len() as u64)
    }

    /// `(name, values)` in lerobot's order: min, max, mean, std, count, q01 ... q99.
    pub fn entries(&self) -> Vec<(&'static str, Vec<f64>)> {
        let mut out = vec![
            ("min", self.min.clone()),
            ("max", self.max.clone()),
            ("mean", self.mean.clone()),
            ("std", self.std.clone()),
            ("count", vec![self.count as f64]),
        ];
        for (i, (name, _)) in QUANTILES.iter().enumerate() {
            out.push((name, self.quantiles[i].clone()));
        }
        out
    }

    /// Whether `name`'s values are written as integers (`count`; `min`/`max` of an int column).
    pub fn is_int(&self, name: &str) -> bool {
        name == "count" || (self.kind == Kind::Int && matches!(name, "min" | "max"))
    }

    /// The stats.json object of this feature.
    pub fn to_json(&self) -> Value {
        let mut m = Map::new();
        for (name, values) in self.entries() {
            let int = self.is_int(name);
            let leaf = |v: f64| {
                if int {
                    Value::from(v as i64)
                } else {
                    Value::from(v)
                }
            };
            let value = if self.kind == Kind::Image && name != "count" {
                Value::Array(
                    values
                        .iter()
                        .map(|v| Value::Array(vec![Value::Array(vec![leaf(*v)])]))
                        .collect(),
                )
            } else {
                Value::Array(values.iter().map(|v| leaf(*v)).collect())
            };
            m.insert(name.to_owned(), value);
        }
        Value::Object(m)
    }
}

/// The statistics of several episodes together, as lerobot's `aggregate_stats`: extremes of
/// the extremes, count-weighted means (and quantiles), the pooled population std. None for none.
pub fn aggregate(parts: &[&Stats]) -> Option<Stats> {
    let first = *parts.first()?;
    let total: f64 = parts.iter().map(|s| s.count as f64).sum::<f64>().max(1.0);
    let dims = first.mean.len();
    let weighted = |f: &dyn Fn(&Stats, usize) -> f64, d: usize| {
        parts.iter().map(|s| f(s, d) * s.count as f64).sum::<f64>() / total
    };
    let mean: Vec<f64> = (0..dims).map(|d| weighted(&|s, d| s.mean[d], d)).collect();
    let std = (0..dims)
        .map(|d| {
            let m = mean[d];
            weighted(
                &|s, d| s.std[d] * s.std[d] + (s.mean[d] - m) * (s.mean[d] - m),
                d,
            )
            .sqrt()
        })
        .collect();
    let quantiles = (0..QUANTILES.len())
        .map(|q| {
            (0..dims)
                .map(|d| weighted(&|s, d| s.quantiles[q][d], d))
                .collect()
        })
        .collect();
    let fold = |f: fn(f64, f64) -> f64, pick: fn(&Stats) -> &Vec<f64>| -> Vec<f64> {
        (0..dims)
            .map(|d| parts.iter().map(|s| pick(s)[d]).fold(pick(first)[d], f))
            .collect()
    };
    Some(Stats {
        kind: first.kind,
        min: fold(f64::min, |s| &s.min),
        max: fold(f64::max, |s| &s.max),
        mean,
        std,
        count: parts.iter().map(|s| s.count).sum(),
        quantiles,
    })
}

/// Per-channel columns of RGB8 frames scaled to [0, 1], every `stride`-th pixel in each
/// direction (lerobot samples frames and downsizes them too).
pub fn image_columns<'a>(
    frames: impl IntoIterator<Item = (&'a [u8], usize, usize)>,
    stride: usize,
) -> (Vec<Vec<f64>>, u64) {
    let mut cols = vec![Vec::new(), Vec::new(), Vec::new()];
    let mut count = 0;
    let stride = stride.max(1);
    for (rgb, w, h) in frames {
        count += 1;
        for y in (0..h).step_by(stride) {
            for x in (0..w).step_by(stride) {
                let p = (y * w + x) * 3;
                for (c, col) in cols.iter_mut().enumerate() {
                    col.push(f64::from(rgb[p + c]) / 255.0);
                }
            }
        }
    }
    (cols, count)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_are_numpys_with_population_std_and_linear_quantiles() {
        let rows: Vec<Vec<f64>> = (0..5).map(|k| vec![k as f64, -(k as f64)]).collect();
        let s = Stats::of_rows(Kind::Float, &rows);
        assert_eq!(
            (s.min.clone(), s.max.clone()),
            (vec![0.0, -4.0], vec![4.0, 0.0])
        );
        assert_eq!(s.mean, vec![2.0, -2.0]);
        // numpy: np.std([0,1,2,3,4]) = sqrt(2), as lerobot's stats of the same rows say.
        assert!((s.std[0] - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(s.count, 5);
        assert_eq!(s.quantiles[2], vec![2.0, -2.0]);
        assert!((s.quantiles[4][0] - 3.96).abs() < 1e-12);
        let j = s.to_json();
        assert_eq!(j["count"], serde_json::json!([5]));
        let keys: Vec<&String> = j.as_object().unwrap().keys().collect();
        assert_eq!(keys.len(), 10);
    }

    #[test]
    fn aggregated_stats_are_those_of_the_frames_together() {
        let a: Vec<Vec<f64>> = (0..4).map(|k| vec![k as f64]).collect();
        let b: Vec<Vec<f64>> = (10..16).map(|k| vec![k as f64]).collect();
        let all: Vec<Vec<f64>> = a.iter().chain(&b).cloned().collect();
        let (sa, sb) = (
            Stats::of_rows(Kind::Float, &a),
            Stats::of_rows(Kind::Float, &b),
        );
        let agg = aggregate(&[&sa, &sb]).unwrap();
        let direct = Stats::of_rows(Kind::Float, &all);
        assert_eq!((agg.min[0], agg.max[0], agg.count), (0.0, 15.0, 10));
        assert!((agg.mean[0] - direct.mean[0]).abs() < 1e-12);
        assert!((agg.std[0] - direct.std[0]).abs() < 1e-12);
        assert!(aggregate(&[]).is_none());
    }

    #[test]
    fn int_columns_keep_integer_extremes_and_images_are_per_channel_c11() {
        let s = Stats::of_rows(Kind::Int, &[vec![3.0], vec![7.0]]);
        assert_eq!(s.to_json()["min"], serde_json::json!([3]));
        assert_eq!(s.to_json()["mean"], serde_json::json!([5.0]));
        let frame = [0u8, 255, 51, 0, 255, 51];
        let (cols, n) = image_columns([(&frame[..], 2, 1)], 1);
        let s = Stats::of_columns(Kind::Image, cols, n);
        let j = s.to_json();
        assert_eq!(j["max"], serde_json::json!([[[0.0]], [[1.0]], [[0.2]]]));
        assert_eq!(j["count"], serde_json::json!([1]));
    }
}

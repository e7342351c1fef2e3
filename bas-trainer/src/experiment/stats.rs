//! Means and 95% confidence intervals over repetitions.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::Record;
use crate::error::Result;

/// Mean and 95% confidence half-width of one metric at one point, over repetitions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stat {
    /// Repetitions that have the metric.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (0 for one value).
    pub sd: f64,
    /// Half-width of the 95% confidence interval of the mean (Student's t).
    pub ci95: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

/// Two-sided 97.5% quantile of Student's t with `df` degrees of freedom.
pub fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::INFINITY,
        1..=30 => T[df - 1],
        31..=60 => 2.042 - (df - 30) as f64 * (2.042 - 2.000) / 30.0,
        61..=120 => 2.000 - (df - 60) as f64 * (2.000 - 1.980) / 60.0,
        _ => 1.96,
    }
}

impl Stat {
    /// Statistics of `xs` (at least one value).
    pub fn of(xs: &[f64]) -> Option<Stat> {
        if xs.is_empty() {
            return None;
        }
        let n = xs.len();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let sd = if n > 1 {
            (xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        let ci95 = if n > 1 {
            t975(n - 1) * sd / (n as f64).sqrt()
        } else {
            0.0
        };
        Some(Stat {
            n,
            mean,
            sd,
            ci95,
            min: xs.iter().copied().fold(f64::INFINITY, f64::min),
            max: xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

/// Median of `xs`: the middle value, or the mean of the two middle ones for an even count.
pub fn median(xs: &[f64]) -> Option<f64> {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some((v[n / 2 - 1] + v[n / 2]) / 2.0),
    }
}

/// One aggregated point: statistics of every metric at `(group, series, x)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// Sweep.
    pub group: String,
    /// Controller.
    pub series: String,
    /// Swept value.
    pub x: f64,
    /// Repetitions at this point.
    pub reps: usize,
    /// Per metric.
    pub metrics: BTreeMap<String, Stat>,
}

/// Aggregated records, in first-appearance order of `(group, series)` and increasing `x`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Aggregate {
    /// The points.
    pub points: Vec<Point>,
}

impl Aggregate {
    /// The point at `(group, series, x)`.
    pub fn get(&self, group: &str, series: &str, x: f64) -> Option<&Point> {
        self.points
            .iter()
            .find(|p| p.group == group && p.series == series && p.x == x)
    }

    /// A metric's statistics at `(group, series, x)`.
    pub fn stat(&self, group: &str, series: &str, x: f64, metric: &str) -> Option<&Stat> {
        self.get(group, series, x)
            .and_then(|p| p.metrics.get(metric))
    }

    /// The series of `group`, in order.
    pub fn series(&self, group: &str) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for p in self.points.iter().filter(|p| p.group == group) {
            if !out.contains(&p.series) {
                out.push(p.series.clone());
            }
        }
        out
    }

    /// One plot series per series of `group`: `metric`'s mean and 95% band, times `scale`.
    /// The band is clipped to the values the metric can take ([`metric_bounds`]): with
    /// few repetitions a t-interval can reach past them, which a reader would take for data.
    pub fn ci_series(&self, group: &str, metric: &str, scale: f64) -> Vec<crate::plot::Series> {
        let (lo, hi) = metric_bounds(metric);
        self.series(group)
            .iter()
            .map(|s| crate::plot::Series {
                name: s.clone(),
                points: self
                    .curve(group, s, metric)
                    .into_iter()
                    .map(|(x, st)| {
                        (
                            x,
                            scale * st.mean,
                            scale * (st.mean - st.ci95).max(lo),
                            scale * (st.mean + st.ci95).min(hi),
                        )
                    })
                    .collect(),
            })
            .collect()
    }

    /// `(x, stat)` of `metric` along `(group, series)`.
    pub fn curve(&self, group: &str, series: &str, metric: &str) -> Vec<(f64, Stat)> {
        self.points
            .iter()
            .filter(|p| p.group == group && p.series == series)
            .filter_map(|p| p.metrics.get(metric).map(|s| (p.x, s.clone())))
            .collect()
    }
}

/// Per `(series index, x bits)`: the x value, each metric's values, the record count.
type Groups = BTreeMap<(usize, u64), (f64, BTreeMap<String, Vec<f64>>, usize)>;

/// Groups records by `(group, series, x)` and computes statistics over repetitions.
pub fn aggregate(records: &[Record]) -> Aggregate {
    let mut order: Vec<(String, String)> = Vec::new();
    let mut by: Groups = BTreeMap::new();
    for r in records {
        let key = (r.group.clone(), r.series.clone());
        let gi = match order.iter().position(|k| *k == key) {
            Some(i) => i,
            None => {
                order.push(key);
                order.len() - 1
            }
        };
        // Order x numerically: the bits of a non-negative f64 sort like the value.
        let xk = if r.x >= 0.0 { r.x.to_bits() } else { 0 };
        let e = by
            .entry((gi, xk))
            .or_insert_with(|| (r.x, BTreeMap::new(), 0));
        e.2 += 1;
        for (m, v) in &r.metrics {
            e.1.entry(m.clone()).or_default().push(*v);
        }
    }
    Aggregate {
        points: by
            .into_iter()
            .map(|((gi, _), (x, ms, reps))| Point {
                group: order[gi].0.clone(),
                series: order[gi].1.clone(),
                x,
                reps,
                metrics: ms
                    .into_iter()
                    .filter_map(|(m, v)| Stat::of(&v).map(|s| (m, s)))
                    .collect(),
            })
            .collect(),
    }
}

/// The range of values a recorded metric can take: rates in `[0, 1]`, magnitudes and
/// step counts at least 0, anything else (returns) unbounded.
pub fn metric_bounds(metric: &str) -> (f64, f64) {
    match metric {
        "success" => (0.0, 1.0),
        "abs_action" | "steps" | "steps_to_goal" | "bits" => (0.0, f64::INFINITY),
        _ => (f64::NEG_INFINITY, f64::INFINITY),
    }
}

/// Writes `group,series,x,metric,n,mean,sd,ci95,min,max`.
pub fn write_curves_csv(agg: &Aggregate, path: &Path) -> Result<()> {
    crate::atomic::write_with(path, |w| {
        let mut out = csv::Writer::from_writer(w);
        out.write_record([
            "group", "series", "x", "metric", "n", "mean", "sd", "ci95", "min", "max",
        ])?;
        for p in &agg.points {
            for (m, s) in &p.metrics {
                out.write_record([
                    p.group.as_str(),
                    p.series.as_str(),
                    &p.x.to_string(),
                    m,
                    &s.n.to_string(),
                    &s.mean.to_string(),
                    &s.sd.to_string(),
                    &s.ci95.to_string(),
                    &s.min.to_string(),
                    &s.max.to_string(),
                ])?;
            }
        }
        out.flush()
    })
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn stat_of_known_values() {
        let s = Stat::of(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(s.mean, 2.5);
        assert!((s.sd - 1.2909944).abs() < 1e-6);
        assert!((s.ci95 - 3.182 * 1.2909944 / 2.0).abs() < 1e-6);
        assert!(Stat::of(&[]).is_none());
        assert_eq!(Stat::of(&[5.0]).unwrap().ci95, 0.0);
    }

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[5.0, 1.0, 3.0]), Some(3.0));
        // Even: the mean of the two middle values, not the upper one.
        assert_eq!(median(&[49.0, 4.0, 22.0, 21.0]), Some(21.5));
        assert_eq!(median(&[]), None);
    }

    #[test]
    fn bands_stay_inside_what_a_metric_can_take() {
        // Two repetitions: a t-interval of 12.7 sd, far past 0 and 1.
        let point = |metric: &str, values: &[f64]| Point {
            group: "g".into(),
            series: "s".into(),
            x: 1.0,
            reps: values.len(),
            metrics: [(metric.to_string(), Stat::of(values).unwrap())].into(),
        };
        let agg = Aggregate {
            points: vec![point("success", &[0.0, 1.0])],
        };
        let (_, mean, l, h) = agg.ci_series("g", "success", 1.0)[0].points[0];
        assert_eq!((mean, l, h), (0.5, 0.0, 1.0));
        let agg = Aggregate {
            points: vec![point("steps_to_goal", &[5.0, 105.0])],
        };
        let (_, mean, l, h) = agg.ci_series("g", "steps_to_goal", 1.0)[0].points[0];
        assert_eq!((mean, l), (55.0, 0.0));
        assert!(h > 105.0, "the upper end is not clipped: {h}");
        // Returns are not bounded: the band is the plain interval.
        let agg = Aggregate {
            points: vec![point("return", &[-10.0, 10.0])],
        };
        let (_, _, l, h) = agg.ci_series("g", "return", 1.0)[0].points[0];
        assert!(l < -100.0 && h > 100.0);
    }
}

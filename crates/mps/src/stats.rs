//! Sample statistics for error bars: the mean, spread and Student-t interval of a few values
//! (replicate runs of one sweep point, or the waves measured in one run).
//!
//! The interval assumes independent values. Replicates are independent by construction; the
//! overtopping of successive waves in one run is not quite (a wave's run-down meets the next), so
//! a per-wave interval is a lower bound on the uncertainty of the mean.

use serde::{Deserialize, Serialize};

/// The spread of a sample: replicates of a sweep point, or the waves of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Spread {
    /// Values in the sample.
    pub n: usize,
    /// Their mean.
    pub mean: f64,
    /// Sample standard deviation (n − 1); `None` for one value.
    pub std: Option<f64>,
    /// Standard error of the mean, std / √n.
    pub standard_error: Option<f64>,
    /// 95 % confidence interval of the mean (Student's t with n − 1 degrees of freedom).
    pub ci95: Option<[f64; 2]>,
}

impl Spread {
    /// The spread of `values`; `None` when there are none.
    pub fn of(values: &[f64]) -> Option<Self> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let std = (n > 1).then(|| {
            let ss: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
            (ss / (n - 1) as f64).sqrt()
        });
        let standard_error = std.map(|s| s / (n as f64).sqrt());
        let ci95 = standard_error.map(|e| {
            let half = student_t_975(n - 1) * e;
            [mean - half, mean + half]
        });
        Some(Self {
            n,
            mean,
            std,
            standard_error,
            ci95,
        })
    }
}

/// The 97.5 % quantile of Student's t with `df` ≥ 1 degrees of freedom (tabulated to 30, then
/// 1.96 + 2.37 / df, within 0.002 of the exact value).
pub fn student_t_975(df: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::INFINITY,
        1..=30 => TABLE[df - 1],
        _ => 1.96 + 2.37 / df as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_of_a_small_sample() {
        let s = Spread::of(&[10.0, 12.0, 14.0]).unwrap();
        assert_eq!((s.n, s.mean, s.std), (3, 12.0, Some(2.0)));
        let e = 2.0 / 3f64.sqrt();
        assert!((s.standard_error.unwrap() - e).abs() < 1e-12);
        let [lo, hi] = s.ci95.unwrap();
        assert!((hi - 12.0 - 4.303 * e).abs() < 1e-9 && (12.0 - lo - 4.303 * e).abs() < 1e-9);
        let one = Spread::of(&[3.0]).unwrap();
        assert_eq!((one.n, one.mean, one.std, one.ci95), (1, 3.0, None, None));
        assert!(Spread::of(&[]).is_none());
        assert!((student_t_975(40) - 2.021).abs() < 0.002);
        assert!((student_t_975(120) - 1.980).abs() < 0.002);
        assert_eq!(student_t_975(0), f64::INFINITY);
    }
}

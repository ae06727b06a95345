//! Error statistics exactly as evo reports them (`evo.core.metrics.*.get_all_statistics`):
//! `rmse = √(mean e²)`, `mean`, `median` (mean of the two middle values for an even count),
//! population `std`, `min`, `max`, `sse = Σe²` and `count`.
//!
//! Sums use numpy's pairwise summation (blocks of 8 partial sums, halving above 128 elements), the
//! algorithm behind `np.sum`/`np.mean`, so that results agree with evo to the last few ulps, and
//! [`RunningStats`] gives the same quantities in O(1) memory for a stream (Welford's update).

use serde::Serialize;

/// Statistics of an error array.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct ErrorStats {
    /// Root mean square.
    pub rmse: f64,
    /// Arithmetic mean.
    pub mean: f64,
    /// Median (`None` when it is not known: a bounded stream).
    pub median: Option<f64>,
    /// Population standard deviation.
    pub std: f64,
    /// Smallest error.
    pub min: f64,
    /// Largest error.
    pub max: f64,
    /// Sum of squared errors.
    pub sse: f64,
    /// Number of errors.
    pub count: u64,
}

/// numpy's pairwise summation (`pairwise_sum_DOUBLE`).
pub fn pairwise_sum(a: &[f64]) -> f64 {
    pairwise_sum_of(a, |x| x)
}

/// [`pairwise_sum`] of `f(x)` for each `x` of `a`, in numpy's order: the sum numpy gives over the
/// array of `f(a)`, without that array.
fn pairwise_sum_of(a: &[f64], f: impl Fn(f64) -> f64 + Copy) -> f64 {
    const BLOCK: usize = 128;
    let n = a.len();
    if n < 8 {
        let mut res = 0.0;
        for &x in a {
            res += f(x);
        }
        res
    } else if n <= BLOCK {
        let mut r = [0.0f64; 8];
        for (r, &x) in r.iter_mut().zip(&a[..8]) {
            *r = f(x);
        }
        let mut i = 8;
        while i < n - n % 8 {
            for j in 0..8 {
                r[j] += f(a[i + j]);
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        while i < n {
            res += f(a[i]);
            i += 1;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        pairwise_sum_of(&a[..n2], f) + pairwise_sum_of(&a[n2..], f)
    }
}

impl ErrorStats {
    /// Statistics of `errors` (which is reordered: the median is found by selection).
    /// Returns `None` for an empty array.
    pub fn from_errors(errors: &mut [f64]) -> Option<ErrorStats> {
        let n = errors.len();
        if n == 0 {
            return None;
        }
        let sse = pairwise_sum_of(errors, |e| e * e);
        let mean = pairwise_sum(errors) / n as f64;
        let std = (pairwise_sum_of(errors, |e| (e - mean) * (e - mean)) / n as f64).sqrt();
        let (mut min, mut max) = (f64::INFINITY, f64::NEG_INFINITY);
        for &e in errors.iter() {
            min = min.min(e);
            max = max.max(e);
        }
        Some(ErrorStats {
            rmse: (sse / n as f64).sqrt(),
            mean,
            median: median(errors),
            std,
            min,
            max,
            sse,
            count: n as u64,
        })
    }
}

/// The median of `v` as evo's (numpy's) statistics give it, the mean of the two middle values for
/// an even count; `None` when empty. Selection, not a sort: O(n), and `v` is reordered.
pub fn median(v: &mut [f64]) -> Option<f64> {
    let n = v.len();
    if n == 0 {
        return None;
    }
    // For an even count the lower middle is the largest value left of the upper middle.
    let (left, &mut upper, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
    Some(if n % 2 == 1 { upper } else { (left.iter().copied().fold(f64::NEG_INFINITY, f64::max) + upper) / 2.0 })
}

/// The statistics of [`ErrorStats`] but the median, in O(1) memory (Welford's running variance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunningStats {
    count: u64,
    mean: f64,
    m2: f64,
    sse: f64,
    min: f64,
    max: f64,
}

impl Default for RunningStats {
    fn default() -> Self {
        Self { count: 0, mean: 0.0, m2: 0.0, sse: 0.0, min: f64::INFINITY, max: f64::NEG_INFINITY }
    }
}

impl RunningStats {
    /// Adds one error.
    #[inline]
    pub fn push(&mut self, e: f64) {
        self.count += 1;
        let delta = e - self.mean;
        self.mean += delta / self.count as f64;
        self.m2 += delta * (e - self.mean);
        self.sse += e * e;
        self.min = self.min.min(e);
        self.max = self.max.max(e);
    }

    /// Number of errors pushed.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Current statistics (median `None`), or `None` before the first error.
    pub fn stats(&self) -> Option<ErrorStats> {
        (self.count > 0).then(|| ErrorStats {
            rmse: (self.sse / self.count as f64).sqrt(),
            mean: self.mean,
            median: None,
            std: (self.m2 / self.count as f64).max(0.0).sqrt(),
            min: self.min,
            max: self.max,
            sse: self.sse,
            count: self.count,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_match_hand_computed_values() {
        let mut e = vec![3.0, 1.0, 4.0, 1.0, 5.0, 9.0];
        let s = ErrorStats::from_errors(&mut e).unwrap();
        assert_eq!(s.count, 6);
        assert_eq!(s.sse, 9.0 + 1.0 + 16.0 + 1.0 + 25.0 + 81.0);
        assert_eq!(s.mean, 23.0 / 6.0);
        assert_eq!(s.median, Some(3.5));
        assert_eq!(s.min, 1.0);
        assert_eq!(s.max, 9.0);
        assert!((s.rmse - (133.0f64 / 6.0).sqrt()).abs() < 1e-15);
        let var: f64 = [3.0, 1.0, 4.0, 1.0, 5.0, 9.0f64].iter().map(|x| (x - 23.0 / 6.0).powi(2)).sum::<f64>() / 6.0;
        assert!((s.std - var.sqrt()).abs() < 1e-15);
        assert!(ErrorStats::from_errors(&mut []).is_none());
    }

    #[test]
    fn pairwise_sum_is_exact_on_integers_across_block_boundaries() {
        for n in [0usize, 1, 7, 8, 9, 127, 128, 129, 1000, 4097] {
            let v: Vec<f64> = (0..n).map(|i| i as f64).collect();
            assert_eq!(pairwise_sum(&v), (n * n.saturating_sub(1) / 2) as f64, "n = {n}");
        }
    }

    #[test]
    fn running_statistics_agree_with_batch_statistics() {
        let mut e: Vec<f64> = (0..1000).map(|i| ((i * 7919) % 1000) as f64 * 1e-3 + 0.5).collect();
        let mut r = RunningStats::default();
        e.iter().for_each(|&x| r.push(x));
        let s = r.stats().unwrap();
        let b = ErrorStats::from_errors(&mut e).unwrap();
        for (a, b) in [(s.rmse, b.rmse), (s.mean, b.mean), (s.std, b.std), (s.sse, b.sse)] {
            assert!((a - b).abs() <= 1e-12 * b.abs(), "{a} vs {b}");
        }
        assert_eq!((s.min, s.max, s.count), (b.min, b.max, b.count));
        assert_eq!(s.median, None);
    }
}

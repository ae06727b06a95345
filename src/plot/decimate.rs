//! Polylines short enough to draw fast, without losing what a reader looks for: spikes and the
//! path's extent.
//!
//! [`decimate`] cuts `n` points into buckets of consecutive points and keeps, of each bucket, its
//! first and last point and the points where each key (a coordinate, an error) is smallest and
//! largest (the "M4" rule of Jugel et al., VLDB 2014, for any number of keys). A spike therefore
//! always survives, whatever its width. [`split_at_gaps`] then cuts the kept points into separate
//! polylines where the original samples had a gap, so no line is drawn across missing data.

/// Indices (increasing) of at most about `max_points` of `n` points: all of them when `n` is
/// small enough, otherwise per bucket its first, last, and the arg-min and arg-max of each key.
pub(crate) fn decimate(n: usize, keys: &[&dyn Fn(usize) -> f64], max_points: usize) -> Vec<usize> {
    let per_bucket = 2 + 2 * keys.len();
    if n <= max_points.max(per_bucket) {
        return (0..n).collect();
    }
    let buckets = (max_points / per_bucket).max(1);
    let size = n.div_ceil(buckets);
    let mut out = Vec::with_capacity(buckets * per_bucket);
    let mut picked = Vec::with_capacity(per_bucket);
    for start in (0..n).step_by(size) {
        let end = (start + size).min(n);
        picked.clear();
        picked.push(start);
        picked.push(end - 1);
        for key in keys {
            let (mut lo, mut hi) = (start, start);
            let (mut lo_v, mut hi_v) = (f64::INFINITY, f64::NEG_INFINITY);
            for i in start..end {
                let v = key(i);
                if v < lo_v {
                    (lo, lo_v) = (i, v);
                }
                if v > hi_v {
                    (hi, hi_v) = (i, v);
                }
            }
            picked.push(lo);
            picked.push(hi);
        }
        picked.sort_unstable();
        picked.dedup();
        out.extend_from_slice(&picked);
    }
    out
}

/// The largest step of `at` (stamps or indices) that is not a gap: ten times the median step
/// (at least 1), so a sensor's jitter never breaks a line but a dropout does.
pub(crate) fn gap_limit(at: &[i64]) -> i64 {
    let mut steps: Vec<i64> = at.windows(2).map(|w| w[1].saturating_sub(w[0])).filter(|&d| d > 0).collect();
    if steps.is_empty() {
        return i64::MAX;
    }
    let mid = steps.len() / 2;
    let (_, median, _) = steps.select_nth_unstable(mid);
    median.saturating_mul(10).max(1)
}

/// Splits the kept indices `kept` (increasing, from [`decimate`]) into runs that cross no gap of
/// `at`: a step between consecutive original samples larger than `max_step`.
pub(crate) fn split_at_gaps(at: &[i64], kept: &[usize], max_step: i64) -> Vec<Vec<usize>> {
    // gaps_before[i]: how many gaps lie between sample 0 and sample i.
    let mut gaps_before = Vec::with_capacity(at.len());
    let mut count = 0u32;
    for (i, &t) in at.iter().enumerate() {
        if i > 0 && t.saturating_sub(at[i - 1]) > max_step {
            count += 1;
        }
        gaps_before.push(count);
    }
    let mut runs: Vec<Vec<usize>> = Vec::new();
    for &i in kept {
        match runs.last_mut() {
            Some(run) if run.last().is_some_and(|&j| gaps_before[j] == gaps_before[i]) => run.push(i),
            _ => runs.push(vec![i]),
        }
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_a_one_sample_spike_and_the_ends() {
        let n = 100_000;
        let y = |i: usize| if i == 54_321 { 50.0 } else { (i as f64 * 0.01).sin() };
        let kept = decimate(n, &[&y], 2000);
        assert!(kept.len() <= 2000, "{}", kept.len());
        assert!(kept.contains(&54_321), "the spike was dropped");
        assert_eq!((kept[0], *kept.last().expect("points")), (0, n - 1));
        assert!(kept.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn decimation_keeps_the_extremes_of_every_key() {
        let n = 50_000;
        let x = |i: usize| (i as f64 * 0.001).cos() * 10.0;
        let z = |i: usize| if i == 777 { -3.0 } else { 0.0 };
        let kept = decimate(n, &[&x, &z], 1000);
        let xmax = (0..n).map(x).fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(kept.iter().map(|&i| x(i)).fold(f64::NEG_INFINITY, f64::max), xmax);
        assert!(kept.contains(&777));
        assert_eq!(decimate(10, &[&x], 1000), (0..10).collect::<Vec<_>>());
    }

    #[test]
    fn lines_break_at_gaps_and_not_at_jitter() {
        let at: Vec<i64> = vec![0, 10, 21, 30, 40, 500, 510, 520];
        assert_eq!(gap_limit(&at), 100);
        let runs = split_at_gaps(&at, &[0, 1, 2, 3, 4, 5, 6, 7], gap_limit(&at));
        assert_eq!(runs, vec![vec![0, 1, 2, 3, 4], vec![5, 6, 7]]);
        // Kept points on both sides of a gap that decimation skipped over still split.
        assert_eq!(split_at_gaps(&at, &[0, 4, 7], 100), vec![vec![0, 4], vec![7]]);
    }
}

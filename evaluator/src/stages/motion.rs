//! Motion statistics of one trajectory (the report's `motion`): duration and path length from
//! its samples, speed, angular rate and acceleration from its knot states. One rule for both
//! drivers: max and mean from a running accumulator in knot order (exact, O(1)), the 95th
//! percentile (numpy's linear interpolation) from a [`ValueStore`]: every value for the batch
//! (exact), a binned histogram for a stream.

use crate::report::Motion;
use crate::robustness::KnotState;
use crate::stats::RunningStats;
use nalgebra::Vector3;
use posegauge_shared::Pose;
use posegauge_shared::time::ns_to_s;

/// Where the values behind a percentile are kept.
pub(crate) trait ValueStore {
    fn push(&mut self, v: f64);
    /// numpy's linear-interpolation quantile, `q` in [0, 1].
    fn quantile(&self, q: f64) -> Option<f64>;
}

/// Every value (the batch).
impl ValueStore for Vec<f64> {
    fn push(&mut self, v: f64) {
        Vec::push(self, v);
    }

    /// The two order statistics around `q` by selection (O(n), not a sort): the `lo`-th, then
    /// the least of the values above it, which is the `lo + 1`-th.
    fn quantile(&self, q: f64) -> Option<f64> {
        let n = self.len();
        if n == 0 {
            return None;
        }
        let h = q * (n - 1) as f64;
        let lo = (h.floor() as usize).min(n - 1);
        let mut values = self.clone();
        let (_, &mut at_lo, above) = values.select_nth_unstable_by(lo, f64::total_cmp);
        let at_hi = above.iter().copied().min_by(f64::total_cmp).unwrap_or(at_lo);
        Some(at_lo + (h - lo as f64) * (at_hi - at_lo))
    }
}

/// One motion quantity: running max and mean, and the store for its percentile.
#[derive(Debug, Clone)]
struct Quantity<S> {
    run: RunningStats,
    store: S,
}

impl<S: ValueStore> Quantity<S> {
    fn push(&mut self, v: f64) {
        self.run.push(v);
        self.store.push(v);
    }
}

/// Motion statistics of one stream, from its samples and knot states, in arrival order.
#[derive(Debug, Clone)]
pub(crate) struct MotionAccumulator<S> {
    knots: u64,
    speed: Quantity<S>,
    rate_deg: Quantity<S>,
    acceleration: Quantity<S>,
    segment: Option<(i64, i64)>,
    duration_ns: i64,
    length_m: f64,
    prev_position: Option<Vector3<f64>>,
}

impl<S: ValueStore> MotionAccumulator<S> {
    pub(crate) fn new(mut store: impl FnMut() -> S) -> Self {
        let mut quantity = || Quantity { run: RunningStats::default(), store: store() };
        Self {
            knots: 0,
            speed: quantity(),
            rate_deg: quantity(),
            acceleration: quantity(),
            segment: None,
            duration_ns: 0,
            length_m: 0.0,
            prev_position: None,
        }
    }

    pub(crate) fn sample(&mut self, ns: i64, pose: &Pose) {
        self.segment = Some(self.segment.map_or((ns, ns), |(first, _)| (first, ns)));
        if let Some(prev) = self.prev_position {
            self.length_m += (pose.translation - prev).norm();
        }
        self.prev_position = Some(pose.translation);
    }

    pub(crate) fn knot(&mut self, k: &KnotState) {
        self.knots += 1;
        self.speed.push(k.linear_velocity.norm());
        self.rate_deg.push(k.angular_velocity.norm().to_degrees());
        self.acceleration.push(k.linear_acceleration.norm());
    }

    /// A reset: the path and the duration do not span it.
    pub(crate) fn end_segment(&mut self) {
        if let Some((first, last)) = self.segment.take() {
            self.duration_ns = self.duration_ns.saturating_add(last.saturating_sub(first));
        }
        self.prev_position = None;
    }

    pub(crate) fn motion(&self) -> Motion {
        let duration =
            self.duration_ns.saturating_add(self.segment.map_or(0, |(first, last)| last.saturating_sub(first)));
        let max = |q: &Quantity<S>| q.run.stats().map(|s| s.max);
        let p95 = |q: &Quantity<S>| q.store.quantile(0.95);
        Motion {
            duration_s: ns_to_s(duration),
            length_m: self.length_m,
            knots: self.knots,
            max_speed_m_per_s: max(&self.speed),
            p95_speed_m_per_s: p95(&self.speed),
            mean_speed_m_per_s: self.speed.run.stats().map(|s| s.mean),
            max_angular_rate_deg_per_s: max(&self.rate_deg),
            p95_angular_rate_deg_per_s: p95(&self.rate_deg),
            max_acceleration_m_per_s2: max(&self.acceleration),
            p95_acceleration_m_per_s2: p95(&self.acceleration),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::ValueStore;
    use posegauge_shared::rng::SplitMix64;

    /// numpy's linear-interpolation quantile, from a full sort.
    fn sorted_quantile(v: &[f64], q: f64) -> f64 {
        let mut s = v.to_vec();
        s.sort_unstable_by(f64::total_cmp);
        let h = q * (s.len() - 1) as f64;
        let lo = (h.floor() as usize).min(s.len() - 1);
        let hi = (lo + 1).min(s.len() - 1);
        s[lo] + (h - lo as f64) * (s[hi] - s[lo])
    }

    #[test]
    fn the_quantile_by_selection_is_the_sorted_one_bit_for_bit() {
        let mut rng = SplitMix64::new(5);
        assert_eq!(Vec::<f64>::new().quantile(0.95), None);
        for n in [1, 2, 3, 20, 21, 1000, 1001] {
            // Few distinct values, so that ties lie on the order statistics too.
            let v: Vec<f64> = (0..n).map(|_| (rng.next_u64() % 17) as f64 * 0.37 - 2.0).collect();
            for q in [0.0, 0.05, 0.5, 0.95, 1.0] {
                let got = v.quantile(q).map(f64::to_bits);
                assert_eq!(got, Some(sorted_quantile(&v, q).to_bits()), "n {n}, q {q}");
            }
        }
    }
}

//! Bounded statistics of a stream: log-binned histograms (medians, percentiles) and exact
//! counters on a grid (the F-score curve and the threshold sum).

use super::*;

/// Counts of non-negative values in bins of relative width `2^-HISTOGRAM_BITS_PER_OCTAVE`,
/// indexed straight from the `f64` bits (exponent and leading mantissa bits).
#[derive(Debug, Clone)]
pub(super) struct LogHistogram {
    /// `HIST_BINS` counters, on the heap.
    pub(super) counts: Box<[u64]>,
    pub(super) total: u64,
}

impl LogHistogram {
    pub(super) fn new() -> Self {
        Self { counts: vec![0; HIST_BINS].into_boxed_slice(), total: 0 }
    }

    #[inline]
    pub(super) fn bin(v: f64) -> usize {
        // Zero, tiny, negative and NaN values all go to bin 0.
        if v.partial_cmp(&HIST_MIN_VALUE).is_none_or(|o| o.is_lt()) {
            return 0;
        }
        let bits = v.to_bits();
        let exponent = ((bits >> 52) & 0x7ff) as i32 - 1023;
        if exponent >= HIST_MAX_EXP {
            return HIST_BINS - 1;
        }
        let sub = ((bits >> (52 - HISTOGRAM_BITS_PER_OCTAVE)) & ((1 << HISTOGRAM_BITS_PER_OCTAVE) - 1)) as usize;
        1 + (((exponent - HIST_MIN_EXP) as usize) << HISTOGRAM_BITS_PER_OCTAVE) + sub
    }

    /// The value a bin stands for: the middle of its range (the ends for the outer bins, which
    /// the caller clamps to the observed minimum and maximum).
    pub(super) fn representative(bin: usize) -> f64 {
        if bin == 0 {
            return 0.0;
        }
        if bin >= HIST_BINS - 1 {
            return f64::INFINITY;
        }
        let i = bin - 1;
        let exponent = HIST_MIN_EXP + (i >> HISTOGRAM_BITS_PER_OCTAVE) as i32;
        let sub = (i & ((1 << HISTOGRAM_BITS_PER_OCTAVE) - 1)) as f64;
        let width = f64::powi(2.0, -(HISTOGRAM_BITS_PER_OCTAVE as i32));
        f64::powi(2.0, exponent) * (1.0 + (sub + 0.5) * width)
    }

    #[inline]
    pub(super) fn push(&mut self, v: f64) {
        self.counts[Self::bin(v)] += 1;
        self.total += 1;
    }

    pub(super) fn value_at_rank(&self, rank: u64, min: f64, max: f64) -> f64 {
        let mut seen = 0;
        for (bin, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen > rank {
                return Self::representative(bin).clamp(min, max);
            }
        }
        max
    }

    /// numpy's linear-interpolation quantile (`q` in [0, 1]) on the binned values.
    pub(super) fn quantile(&self, q: f64, min: f64, max: f64) -> Option<f64> {
        if self.total == 0 {
            return None;
        }
        let h = q * (self.total - 1) as f64;
        let lo = h.floor();
        let frac = h - lo;
        let a = self.value_at_rank(lo as u64, min, max);
        let b = if frac > 0.0 { self.value_at_rank(lo as u64 + 1, min, max) } else { a };
        Some(a + frac * (b - a))
    }
}

/// [`RunningStats`] plus a [`LogHistogram`] for the median and percentiles.
#[derive(Debug, Clone)]
pub(super) struct BinnedStats {
    pub(super) run: RunningStats,
    pub(super) hist: LogHistogram,
}

impl BinnedStats {
    pub(super) fn new() -> Self {
        Self { run: RunningStats::default(), hist: LogHistogram::new() }
    }

    #[inline]
    pub(super) fn push(&mut self, v: f64) {
        self.run.push(v);
        self.hist.push(v);
    }

    /// Statistics with the binned median.
    pub(super) fn stats(&self) -> Option<ErrorStats> {
        let mut s = self.run.stats()?;
        s.median = self.hist.quantile(0.5, s.min, s.max);
        Some(s)
    }

    pub(super) fn quantile(&self, q: f64) -> Option<f64> {
        let s = self.run.stats()?;
        self.hist.quantile(q, s.min, s.max)
    }
}

/// Counts `#{d ≤ τ_k}` exactly at the points `τ_k = start + k·step` of a grid: each value is
/// counted at the first grid point it does not exceed (decided with the same `f64` expression
/// as the batch's grid), so the cumulative count at `τ_k` equals the batch's count.
#[derive(Debug, Clone)]
pub(super) struct GridCounter {
    pub(super) start: f64,
    pub(super) step: f64,
    pub(super) counts: Box<[u64]>,
}

impl GridCounter {
    /// Sized once, at construction (`len ≤ THRESHOLD_CAPACITY`).
    pub(super) fn new(start: f64, step: f64, len: usize) -> Self {
        Self { start, step, counts: vec![0; len].into_boxed_slice() }
    }

    #[inline]
    pub(super) fn tau(&self, k: usize) -> f64 {
        self.start + k as f64 * self.step
    }

    #[inline]
    pub(super) fn push(&mut self, d: f64) {
        let len = self.counts.len();
        if len == 0 || d.partial_cmp(&self.tau(len - 1)).is_none_or(|o| o.is_gt()) {
            return; // above every grid point: counted nowhere, as `d ≤ τ` is false for all τ
        }
        let guess = ((d - self.start) / self.step).ceil();
        let mut k = if guess.is_finite() && guess > 0.0 { (guess as usize).min(len - 1) } else { 0 };
        while k > 0 && d <= self.tau(k - 1) {
            k -= 1;
        }
        while k + 1 < len && d > self.tau(k) {
            k += 1;
        }
        self.counts[k] += 1;
    }

    /// `F(τ_k)` for every `k`, in order.
    pub(super) fn f_scores(&self, matched: u64, reference: u64) -> impl Iterator<Item = f64> + '_ {
        self.counts.iter().scan(0u64, move |m, &c| {
            *m += c;
            Some(f_score_of_count(*m, matched, reference))
        })
    }
}

impl ValueStore for BinnedStats {
    fn push(&mut self, v: f64) {
        BinnedStats::push(self, v);
    }

    fn quantile(&self, q: f64) -> Option<f64> {
        BinnedStats::quantile(self, q)
    }
}

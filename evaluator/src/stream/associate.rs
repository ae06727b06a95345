//! The stream's association: evo's nearest rule walking the estimate over a bounded reference
//! window, and evo 1.38's interpolation of the reference at the matched stamps.

use super::*;

/// A stamp as integer nanoseconds and as the `f64` seconds evo compares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Stamp {
    pub(super) ns: i64,
    pub(super) s: f64,
}

/// A reference sample in the window; `s` is `ns_to_s(ns) − offset`, evo's shifted seconds.
#[derive(Debug, Clone, Copy)]
pub(super) struct RefSample {
    pub(super) ns: i64,
    pub(super) s: f64,
    /// `ns_to_s(ns)`: the reference's own clock, where `--associate interpolate` resamples it.
    pub(super) own_s: f64,
    pub(super) pose: Pose,
}

/// A pending estimate sample; `s` is `ns_to_s(ns)` (the offset goes on the reference).
#[derive(Debug, Clone, Copy)]
pub(super) struct EstSample {
    pub(super) ns: i64,
    pub(super) s: f64,
    pub(super) pose: Pose,
}

/// A matched pair as the metrics see it.
#[derive(Debug, Clone, Copy)]
pub struct Matched {
    /// Estimate stamp plus offset, ns (the batch's pair stamp).
    pub stamp_ns: i64,
    /// The estimate pose.
    pub est: Pose,
    /// The reference pose at that stamp.
    pub reference: Pose,
}

pub(super) enum Decision {
    Matched(Matched),
    Unmatched,
}

/// The estimate-walking association over a bounded reference window.
pub(super) struct Associator {
    pub(super) method: AssociationMethod,
    pub(super) max_dt_ns: i64,
    pub(super) max_gap_ns: i64,
    pub(super) offset_ns: i64,
    pub(super) max_diff_s: f64,
    pub(super) offset_s: f64,
    pub(super) refs: Ring<RefSample, REFERENCE_WINDOW>,
    pub(super) pending: Ring<EstSample, ESTIMATE_PENDING>,
    /// First reference sample of the segment.
    pub(super) first: Option<Stamp>,
    /// Latest reference sample of the segment.
    pub(super) latest: Option<Stamp>,
    /// The reference sample just before the window's front (pruned or dropped).
    pub(super) popped: Option<RefSample>,
    pub(super) ended: bool,
    /// Last decided estimate: (stamp plus offset, ns; seconds as compared).
    pub(super) last_decided: Option<Stamp>,
    pub(super) matched: u64,
    pub(super) unmatched: Unmatched,
    pub(super) lost_to_window: u64,
    pub(super) dropped_pending: u64,
    pub(super) reference_overflow: u64,
    pub(super) max_pending: u64,
    pub(super) max_window: u64,
}

impl Associator {
    pub(super) fn new(opts: &EvalOptions) -> Self {
        let a = &opts.association;
        Self {
            method: a.method,
            max_dt_ns: a.max_dt_ns,
            max_gap_ns: a.max_gap_ns,
            offset_ns: a.t_offset_ns,
            max_diff_s: ns_to_s(a.max_dt_ns),
            offset_s: ns_to_s(a.t_offset_ns),
            refs: Ring::new(RefSample { ns: 0, s: 0.0, own_s: 0.0, pose: Pose::IDENTITY }),
            pending: Ring::new(EstSample { ns: 0, s: 0.0, pose: Pose::IDENTITY }),
            first: None,
            latest: None,
            popped: None,
            ended: false,
            last_decided: None,
            matched: 0,
            unmatched: Unmatched::default(),
            lost_to_window: 0,
            dropped_pending: 0,
            reference_overflow: 0,
            max_pending: 0,
            max_window: 0,
        }
    }

    pub(super) fn push_reference(&mut self, ns: i64, pose: &Pose) {
        // evo adds −offset to the reference seconds: `x + (−o)` is `x − o` in IEEE arithmetic.
        let s = ns_to_s(ns) - self.offset_s;
        if let Some(old) = self.refs.push_evicting(RefSample { ns, s, own_s: ns_to_s(ns), pose: *pose }) {
            self.popped = Some(old);
            self.reference_overflow += 1;
        }
        let stamp = Stamp { ns, s };
        self.first.get_or_insert(stamp);
        self.latest = Some(stamp);
        self.max_window = self.max_window.max(self.refs.len() as u64);
    }

    pub(super) fn push_estimate(&mut self, ns: i64, pose: &Pose) {
        if self.pending.push_evicting(EstSample { ns, s: ns_to_s(ns), pose: *pose }).is_some() {
            self.dropped_pending += 1;
        }
        self.max_pending = self.max_pending.max(self.pending.len() as u64);
    }

    pub(super) fn reset_reference(&mut self) {
        self.refs.clear();
        self.first = None;
        self.latest = None;
        self.popped = None;
        self.ended = false;
    }

    pub(super) fn unmatched_total(&self) -> u64 {
        self.unmatched.total() + self.lost_to_window + self.dropped_pending
    }

    /// Decides the oldest pending estimate when the reference allows it (or `force`: as if the
    /// reference had ended with what it delivered so far).
    pub(super) fn decide_next(&mut self, force: bool) -> Option<Decision> {
        let e = *self.pending.front()?;
        let ended = self.ended || force;
        let shifted = e.ns.saturating_add(self.offset_ns);
        if !ended && self.latest.is_none_or(|l| l.s <= e.s) {
            return None;
        }
        let mut decision = self.nearest(&e, shifted, ended);
        if self.method == AssociationMethod::Interpolate && decision.is_some() {
            // evo's query: the estimate's seconds plus the offset, on the reference's own clock.
            decision = self.interpolated(e.s + self.offset_s);
        }
        self.pending.pop_front();
        self.last_decided = Some(Stamp { ns: shifted, s: e.s });
        self.prune();
        Some(match decision {
            Some(reference) => {
                self.matched += 1;
                Decision::Matched(Matched { stamp_ns: shifted, est: e.pose, reference })
            }
            None => Decision::Unmatched,
        })
    }

    pub(super) fn classify(&mut self, shifted: i64, bracket: Option<(i64, i64)>) -> Option<Pose> {
        let span = (self.first.map(|f| f.ns), self.latest.map(|l| l.ns));
        classify_unmatched_stamp(&mut self.unmatched, span, shifted, self.max_dt_ns, bracket, self.max_gap_ns);
        None
    }

    pub(super) fn lost(&mut self) -> Option<Pose> {
        self.lost_to_window += 1;
        None
    }

    /// [`crate::associate::nearest_index`] on the window: same candidates, same `f64` decisions.
    pub(super) fn nearest(&mut self, e: &EstSample, shifted: i64, ended: bool) -> Option<Pose> {
        let t = e.s;
        let max_diff = self.max_diff_s;
        let (Some(first), Some(latest)) = (self.first, self.latest) else { return self.classify(shifted, None) };
        if self.refs.is_empty() || t < first.s - max_diff || (ended && t > latest.s + max_diff) {
            return self.classify(shifted, None);
        }
        let n = self.refs.len();
        let upper = self.refs.iter().position(|r| r.s > t).unwrap_or(n - 1);
        let Some(&up) = self.refs.get(upper) else { return self.lost() };
        let diff_upper = up.s - t;
        let (diff_lower, lower_pose) = match (upper.checked_sub(1).and_then(|i| self.refs.get(i)), self.popped) {
            (Some(l), _) => (t - l.s, Some(l.pose)),
            // The lower candidate left the window: its stamp is known when it is the sample just
            // before the window; an older one is not.
            (None, Some(p)) if p.s <= t => (t - p.s, None),
            (None, Some(_)) => return self.lost(),
            (None, None) => (f64::INFINITY, None),
        };
        match nearest_side(diff_lower, diff_upper, max_diff) {
            Some(NearestSide::Upper) => Some(up.pose),
            Some(NearestSide::Lower) => match lower_pose {
                Some(p) => Some(p),
                None => self.lost(),
            },
            None => {
                let lower_ns = upper
                    .checked_sub(1)
                    .and_then(|i| self.refs.get(i))
                    .map(|l| l.ns)
                    .or(self.popped.filter(|p| p.s <= t).map(|p| p.ns));
                self.classify(shifted, lower_ns.map(|lo| (lo, up.ns)))
            }
        }
    }

    /// evo 1.38's `PoseTrajectory3D.interpolate` of the reference at `q` (seconds, the
    /// reference's own clock) on the window: `searchsorted` left, the index clamped to
    /// `[1, n−1]`, then [`interpolate_evo_s`] between the two samples (the same rule as the batch).
    pub(super) fn interpolated(&mut self, q: f64) -> Option<Pose> {
        let n = self.refs.len();
        let k = self.refs.iter().position(|r| r.own_s >= q).unwrap_or(n);
        let lowest = if self.popped.is_some() { 0 } else { 1 };
        let (lo, hi) = match (k.clamp(lowest.min(n.saturating_sub(1)), n.saturating_sub(1)), self.popped) {
            (_, _) if n == 0 => return self.lost(),
            (0, Some(p)) if lowest == 0 => (p, self.refs.get(0).copied()?),
            (0, _) => {
                let only = *self.refs.get(0)?;
                (only, only)
            }
            (i, _) => (*self.refs.get(i - 1)?, *self.refs.get(i)?),
        };
        Some(interpolate_evo_s(lo.own_s, &lo.pose, hi.own_s, &hi.pose, q))
    }

    /// Drops reference samples no later estimate can need (estimates are decided in stamp order).
    pub(super) fn prune(&mut self) {
        let Some(done) = self.last_decided else { return };
        // Keep the sample before the last one `≤ done` (evo's past-the-end candidate, and the
        // lower sample of an interpolation).
        while self.refs.get(2).is_some_and(|r| r.s <= done.s) {
            if let Some(old) = self.refs.pop_front() {
                self.popped = Some(old);
            }
        }
    }
}

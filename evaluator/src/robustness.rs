//! The SubT-MRS robustness metric (METRICS.md section 5; seed section C): velocities from a
//! cumulative cubic B-spline fitted to each trajectory, and the area under the F-score curve of
//! velocity errors, `R_p` (linear) and `R_r` (angular).
//!
//! The pipeline is built from streaming pieces, so that `posegauge eval` and the live evaluator
//! run the same code:
//!
//! 1. [`KnotSampler`] turns samples (in stamp order) into control poses on the knot grid
//!    `τⱼ = j·Δt` (integer nanoseconds on the stamps' own clock): the sample itself when its stamp
//!    is a knot, otherwise lerp/slerp between the bracketing samples when they are at most
//!    `knot_max_gap` apart (inclusive); knots in a wider gap get no control pose.
//! 2. [`SplineWindow`] keeps the last four control poses (a `heapless` buffer) and, when they are
//!    four consecutive knots `i−1…i+2`, evaluates segment `i` at `u = 0`: the velocity at knot `τᵢ`.
//! 3. [`RobustnessAccumulator`] pairs reference and estimate knot velocities and keeps `|G|`, `|E|`
//!    and `Σ exp(−κ d)`: `R = 2/(|E|+|G|) · Σ_{k∈E} exp(−κ d_k)` exactly, in O(1) memory.

use heapless::Deque;
use nalgebra::{Isometry3, Vector3};
use posegauge_shared::Pose;
use posegauge_shared::se3::{interpolate, isometry_from_pose};
use posegauge_shared::spline::{SplineKind, SplineSegment};
use serde::Serialize;

/// Frame of the angular velocity compared (`--angular-frame`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AngularFrame {
    /// World frame `ω_w` (`Ṙ Rᵀ = [ω_w]×`), the seed's Eq. 4.
    World,
    /// Body frame `ω_b = Rᵀ ω_w`, with the spline's own rotation at the knot (the authors' code).
    Body,
}

/// Options of the robustness metric.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustnessOptions {
    /// Knot spacing Δt, nanoseconds (default 0.1 s).
    pub knot_spacing_ns: i64,
    /// Largest sample gap bridged by a control pose, nanoseconds, inclusive (default 0.3 s).
    pub knot_max_gap_ns: i64,
    /// Spline on SE(3) or split R³ × SO(3).
    pub spline: SplineKind,
    /// Frame of the angular velocity.
    pub angular_frame: AngularFrame,
    /// κ of the `exp(−κτ)` axis, per m/s and per rad/s (default 10).
    pub kappa: f64,
}

impl Default for RobustnessOptions {
    fn default() -> Self {
        Self {
            knot_spacing_ns: 100_000_000,
            knot_max_gap_ns: 300_000_000,
            spline: SplineKind::Se3,
            angular_frame: AngularFrame::World,
            kappa: 10.0,
        }
    }
}

/// The state of a spline at one knot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnotState {
    /// Knot index `j` (`τⱼ = j·Δt`).
    pub knot: i64,
    /// World linear velocity `dp/dt`, m/s.
    pub linear_velocity: Vector3<f64>,
    /// Angular velocity in the chosen frame, rad/s.
    pub angular_velocity: Vector3<f64>,
    /// World linear acceleration, m/s².
    pub linear_acceleration: Vector3<f64>,
}

/// A sample's pose as [`KnotSampler`] takes it: an isometry, or a [`Pose`] (rotation matrix),
/// which the sampler converts only when a knot needs it. A trajectory sampled faster than its
/// knots has most samples between knots, and those are never converted.
pub trait ControlPose: Copy {
    /// The pose as an isometry (its rotation as a unit quaternion).
    fn isometry(&self) -> Isometry3<f64>;
}

impl ControlPose for Isometry3<f64> {
    #[inline]
    fn isometry(&self) -> Isometry3<f64> {
        *self
    }
}

impl ControlPose for Pose {
    #[inline]
    fn isometry(&self) -> Isometry3<f64> {
        isometry_from_pose(self)
    }
}

impl<P: ControlPose> ControlPose for &P {
    #[inline]
    fn isometry(&self) -> Isometry3<f64> {
        (**self).isometry()
    }
}

/// A sample kept by [`KnotSampler`], with its isometry once a knot needed it.
#[derive(Debug, Clone, Copy)]
struct Kept<P> {
    stamp_ns: i64,
    pose: P,
    isometry: Option<Isometry3<f64>>,
}

impl<P: ControlPose> Kept<P> {
    fn isometry(&mut self) -> Isometry3<f64> {
        *self.isometry.get_or_insert_with(|| self.pose.isometry())
    }
}

/// Turns samples in stamp order into control poses on the knot grid (step 1 of the module doc).
#[derive(Debug, Clone)]
pub struct KnotSampler<P = Isometry3<f64>> {
    spacing_ns: i64,
    max_gap_ns: i64,
    last: Option<Kept<P>>,
}

impl<P: ControlPose> KnotSampler<P> {
    /// A sampler for knots every `spacing_ns`, bridging sample gaps up to `max_gap_ns`.
    pub fn new(spacing_ns: i64, max_gap_ns: i64) -> Self {
        Self { spacing_ns: spacing_ns.max(1), max_gap_ns, last: None }
    }

    /// Forgets the previous sample (a new segment starts: reset, or a stamp went backwards).
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// Adds a sample and calls `emit(j, control_pose)` for every knot it decides.
    /// Samples must come in non-decreasing stamp order; a repeated stamp is ignored (the first
    /// sample of a stamp is used), a decreasing stamp restarts the sampler.
    pub fn push(&mut self, stamp_ns: i64, pose: &P, mut emit: impl FnMut(i64, Isometry3<f64>)) {
        let dt = self.spacing_ns;
        let mut current = Kept { stamp_ns, pose: *pose, isometry: None };
        match &mut self.last {
            Some(previous) if stamp_ns == previous.stamp_ns => return,
            Some(previous) if stamp_ns > previous.stamp_ns => {
                let t0 = previous.stamp_ns;
                // Knots in (t0, stamp].
                let first = t0.div_euclid(dt) + 1;
                let last = stamp_ns.div_euclid(dt);
                // Stamp differences saturate, as everywhere in the evaluator (`stages::pairs`).
                let span = stamp_ns.saturating_sub(t0);
                let bridged = span <= self.max_gap_ns;
                if bridged {
                    for j in first..=last {
                        // In (t0, stamp]: fits.
                        let tau = j * dt;
                        if tau == stamp_ns {
                            emit(j, current.isometry());
                        } else {
                            let s = tau.saturating_sub(t0) as f64 / span as f64;
                            emit(j, interpolate(&previous.isometry(), &current.isometry(), s));
                        }
                    }
                } else if last.saturating_mul(dt) == stamp_ns && last >= first {
                    emit(last, current.isometry());
                }
            }
            _ => {
                if stamp_ns.rem_euclid(dt) == 0 {
                    emit(stamp_ns / dt, current.isometry());
                }
            }
        }
        self.last = Some(current);
    }
}

/// The last four control poses and the spline segment they define (step 2 of the module doc).
#[derive(Debug, Clone)]
pub struct SplineWindow {
    controls: Deque<(i64, Isometry3<f64>), 4>,
    kind: SplineKind,
    dt_s: f64,
    frame: AngularFrame,
}

impl SplineWindow {
    /// A window for `kind` splines with knot spacing `dt_ns`.
    pub fn new(kind: SplineKind, dt_ns: i64, frame: AngularFrame) -> Self {
        Self { controls: Deque::new(), kind, dt_s: dt_ns as f64 * 1e-9, frame }
    }

    /// Forgets every control pose.
    pub fn reset(&mut self) {
        self.controls.clear();
    }

    /// Adds the control pose of knot `j`; returns the state at knot `j − 2` when knots
    /// `j−3 … j` are all present (segment `j − 2` is valid).
    pub fn push(&mut self, j: i64, pose: Isometry3<f64>) -> Option<KnotState> {
        if self.controls.back().is_some_and(|&(k, _)| k + 1 != j) {
            self.controls.clear();
        }
        if self.controls.is_full() {
            self.controls.pop_front();
        }
        // Cannot fail: a slot was freed above.
        let _ = self.controls.push_back((j, pose));
        if !self.controls.is_full() {
            return None;
        }
        let mut it = self.controls.iter().map(|(_, p)| *p);
        let (Some(a), Some(b), Some(c), Some(d)) = (it.next(), it.next(), it.next(), it.next()) else {
            return None;
        };
        let segment = SplineSegment::new(self.kind, &[a, b, c, d], self.dt_s);
        let state = segment.evaluate(0.0);
        let angular_velocity = match self.frame {
            AngularFrame::World => state.angular_velocity_world,
            AngularFrame::Body => state.angular_velocity_body,
        };
        Some(KnotState {
            knot: j - 2,
            linear_velocity: state.linear_velocity_world,
            angular_velocity,
            linear_acceleration: state.linear_acceleration_world,
        })
    }
}

/// Knot states of a whole trajectory (batch helper over [`KnotSampler`] and [`SplineWindow`]):
/// `poses` yields one pose per stamp (a slice of isometries or a converting iterator).
pub fn knot_states<I>(stamps_ns: &[i64], poses: I, opts: &RobustnessOptions) -> Vec<KnotState>
where
    I: IntoIterator,
    I::Item: ControlPose,
{
    knot_states_shifted(stamps_ns, 0, poses, opts)
}

/// [`knot_states`] with `offset_ns` added (saturating) to every stamp.
pub(crate) fn knot_states_shifted<I>(
    stamps_ns: &[i64],
    offset_ns: i64,
    poses: I,
    opts: &RobustnessOptions,
) -> Vec<KnotState>
where
    I: IntoIterator,
    I::Item: ControlPose,
{
    let mut sampler = KnotSampler::new(opts.knot_spacing_ns, opts.knot_max_gap_ns);
    let mut window = SplineWindow::new(opts.spline, opts.knot_spacing_ns, opts.angular_frame);
    let shifted = |t: i64| t.saturating_add(offset_ns);
    let span = match (stamps_ns.first(), stamps_ns.last()) {
        (Some(&a), Some(&b)) => {
            (shifted(b).saturating_sub(shifted(a)) / opts.knot_spacing_ns.max(1)).clamp(0, 1 << 24) as usize + 1
        }
        _ => 0,
    };
    let mut out = Vec::with_capacity(span);
    for (&t, p) in stamps_ns.iter().zip(poses) {
        sampler.push(shifted(t), &p, |j, c| out.extend(window.push(j, c)));
    }
    out
}

/// `|G|`, `|E|` and `Σ exp(−κd)` for both velocities (step 3 of the module doc).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RobustnessAccumulator {
    /// `|G|`: knots with a valid reference velocity.
    pub reference_samples: u64,
    /// `|E|`: knots where both velocities are valid.
    pub matched_samples: u64,
    /// Estimate knots the reference cannot verify.
    pub unverifiable_estimate_samples: u64,
    /// `Σ_{k∈E} exp(−κ d_v,k)`.
    pub sum_exp_linear: f64,
    /// `Σ_{k∈E} exp(−κ d_ω,k)`.
    pub sum_exp_angular: f64,
}

impl RobustnessAccumulator {
    /// A reference knot without an estimate counterpart.
    #[inline]
    pub fn push_reference_only(&mut self) {
        self.reference_samples += 1;
    }

    /// An estimate knot without a reference counterpart.
    #[inline]
    pub fn push_estimate_only(&mut self) {
        self.unverifiable_estimate_samples += 1;
    }

    /// A knot with both velocities; returns `(d_v, d_ω)`.
    #[inline]
    pub fn push_both(&mut self, reference: &KnotState, est: &KnotState, kappa: f64) -> (f64, f64) {
        let dv = (est.linear_velocity - reference.linear_velocity).norm();
        let dw = (est.angular_velocity - reference.angular_velocity).norm();
        self.reference_samples += 1;
        self.matched_samples += 1;
        self.sum_exp_linear += (-kappa * dv).exp();
        self.sum_exp_angular += (-kappa * dw).exp();
        (dv, dw)
    }

    /// `(R_p, R_r)`, or `None` while `|G| = 0`.
    pub fn value(&self) -> Option<(f64, f64)> {
        let denom = (self.matched_samples + self.reference_samples) as f64;
        (self.reference_samples > 0).then(|| (2.0 * self.sum_exp_linear / denom, 2.0 * self.sum_exp_angular / denom))
    }
}

/// The authors' discrete threshold sweep (`--thresholds START:END:STEP`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Thresholds {
    /// First threshold.
    pub start: f64,
    /// Last threshold (inclusive).
    pub end: f64,
    /// Step.
    pub step: f64,
}

impl Thresholds {
    /// The thresholds `start, start+step, … ≤ end`.
    pub fn values(&self) -> impl Iterator<Item = f64> + '_ {
        (0..self.count()).map(move |k| self.at(k))
    }

    /// How many thresholds [`Thresholds::values`] yields.
    pub fn count(&self) -> usize {
        let n = ((self.end - self.start) / self.step + 1e-9).floor().max(-1.0) as i64 + 1;
        n.max(0) as usize
    }

    /// The `k`-th threshold, `start + k·step` (the same expression as [`Thresholds::values`]).
    #[inline]
    pub fn at(&self, k: usize) -> f64 {
        self.start + k as f64 * self.step
    }
}

/// `F = 2m/(|E|+|G|)` from the count `m = #{k ∈ E : d_k ≤ τ}`, `|E|` and `|G|` (0 when both are 0).
#[inline]
pub fn f_score_of_count(m: u64, matched_samples: u64, reference_samples: u64) -> f64 {
    let denom = (matched_samples + reference_samples) as f64;
    if denom == 0.0 { 0.0 } else { 2.0 * m as f64 / denom }
}

/// `F(τ) = 2·#{d ≤ τ}/(|E|+|G|)` for sorted errors `d`.
pub fn f_score(sorted: &[f64], reference_samples: u64, tau: f64) -> f64 {
    f_score_of_count(sorted.partition_point(|&d| d <= tau) as u64, sorted.len() as u64, reference_samples)
}

/// `Σ_τ F(τ)·(e^{−κ·max(0, τ−step/2)} − e^{−κ(τ+step/2)})`, the authors' discrete AUC.
pub fn discrete_auc(sorted: &[f64], reference_samples: u64, kappa: f64, th: &Thresholds) -> f64 {
    discrete_auc_with(kappa, th, |_, tau| f_score(sorted, reference_samples, tau))
}

/// The discrete AUC of [`discrete_auc`] with `F` given by `f_at(k, τ_k)` for the `k`-th threshold
/// (the stream's threshold counters), summed in the same order.
pub fn discrete_auc_with(kappa: f64, th: &Thresholds, mut f_at: impl FnMut(usize, f64) -> f64) -> f64 {
    th.values()
        .enumerate()
        .map(|(k, tau)| {
            let band = (-kappa * (tau - th.step / 2.0).max(0.0)).exp() - (-kappa * (tau + th.step / 2.0)).exp();
            f_at(k, tau) * band
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn moving(t_ns: i64, speed: f64) -> Isometry3<f64> {
        let t = t_ns as f64 * 1e-9;
        Isometry3::from_parts(Translation3::new(speed * t, 0.0, 0.0), UnitQuaternion::identity())
    }

    #[test]
    fn knot_sampler_interpolates_bridged_gaps_and_skips_wide_ones() {
        let mut s = KnotSampler::new(100, 300);
        let mut got = Vec::new();
        for t in [50, 120, 200, 260, 700, 800] {
            s.push(t, &moving(t, 1.0), |j, p| got.push((j, p.translation.vector.x)));
        }
        let knots: Vec<i64> = got.iter().map(|g| g.0).collect();
        assert_eq!(knots, vec![1, 2, 7, 8]);
        assert!((got[0].1 - 100e-9).abs() < 1e-18);
    }

    #[test]
    fn a_perfect_estimate_scores_exactly_one() {
        let opts = RobustnessOptions::default();
        let stamps: Vec<i64> = (0..200).map(|i| i * 33_000_000).collect();
        let poses: Vec<_> = stamps.iter().map(|&t| moving(t, 1.5)).collect();
        let r = knot_states(&stamps, &poses, &opts);
        assert!(!r.is_empty());
        let mut acc = RobustnessAccumulator::default();
        for k in &r {
            acc.push_both(k, k, opts.kappa);
        }
        assert_eq!(acc.value(), Some((1.0, 1.0)));
        assert!((r[3].linear_velocity.x - 1.5).abs() < 1e-9);
    }

    #[test]
    fn the_discrete_sum_approaches_the_closed_form() {
        let d: Vec<f64> = (0..1000).map(|i| i as f64 * 1e-3).collect();
        let closed: f64 = 2.0 * d.iter().map(|x| (-10.0 * x).exp()).sum::<f64>() / 2000.0;
        let th = Thresholds { start: 0.0, end: 5.0, step: 1e-4 };
        let disc = discrete_auc(&d, 1000, 10.0, &th);
        assert!((disc - closed).abs() < 2e-3, "{disc} vs {closed}");
        assert_eq!(th.values().count(), 50001);
    }
}

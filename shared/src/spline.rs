//! The cumulative cubic B-spline on SE(3) of the SubT-MRS seed, with analytic derivatives.
//!
//! Pure math: no I/O, no allocation, no panics. One [`SplineSegment`] covers the knot interval
//! `[τ_i, τ_{i+1})` and is built once from its four control poses `T_{i−1}, T_i, T_{i+1}, T_{i+2}`
//! (METRICS.md section 5.3: all four must be valid), then evaluated at any `u`.
//!
//! **Pose** (seed, supplementary section C, Eq. 1–3; Lovegrove, Patron-Perez, Sibley, "Spline
//! Fusion", BMVC 2013):
//!
//! ```text
//! T(u) = T_{i−1} · Π_{j=1..3} exp(B̄_j(u) · ξ_{i+j−1}),   ξ_k = log(T_{k−1}⁻¹ · T_k),
//! u = (t − τ_i) / Δt ∈ [0, 1),
//! B̄(u) = (1/6) · C · [1, u, u², u³]ᵀ,   C = [[6, 0, 0, 0], [5, 3, −3, 1], [1, 3, 3, −2], [0, 0, 0, 1]].
//! ```
//!
//! The factor 1/6 is essential: the seed's Eq. 2 prints `C` without it, which would make
//! `B̄_0 = 6` (METRICS.md 5.3). `B̄_0 = 1` always, `B̄(0) = (1, 5/6, 1/6, 0)`,
//! `B̄(1) = (1, 1, 5/6, 1/6)`, and `B̄_1 + B̄_2 + B̄_3 = 1 + u`, so control poses on one geodesic
//! `T_k = T_0·exp(k·ξ)` give exactly `T(u) = T_i·exp(u·ξ)`. `exp`/`log` are [`crate::se3`]'s, with
//! twists `[ρ; φ]` and the logarithm on the shortest arc.
//!
//! **Derivatives** (seed Eq. 4 asks for them; computed by the recursion of Sommer, Usenko,
//! Schubert, Demmel, Cremers, "Efficient Derivative Computation for Cumulative B-Splines on Lie
//! Groups", CVPR 2020). With `A_j = exp(B̄_j·ξ_j)` and dots for `d/du`, the body twist
//! `T⁻¹·Ṫ = (ω^(3))^` and its derivative follow from `ω^(0) = ω̇^(0) = 0` and
//!
//! ```text
//! ω^(j) = Ad_{A_j⁻¹} · ω^(j−1) + dB̄_j · ξ_j,
//! ω̇^(j) = Ad_{A_j⁻¹} · ω̇^(j−1) + d²B̄_j · ξ_j + dB̄_j · ad(ω^(j)) · ξ_j.
//! ```
//!
//! Writing the body twist per second `[v_b; ω_b] = ω^(3)/Δt` and `R` for the rotation of `T(u)`:
//! world linear velocity `dp/dt = R·v_b` (the derivative of the translation, which is *not* the
//! translational part `dp/dt − ω_w × p` of the spatial twist), world angular velocity
//! `ω_w = R·ω_b` (`Ṙ Rᵀ = [ω_w]×`), body angular velocity `ω_b`, and world linear acceleration
//! `d²p/dt² = R·(ω_b × v_b + dv_b/dt)` with `dv_b/dt = ρ(ω̇^(3))/Δt²`.
//!
//! **Split** ([`SplineKind::Split`], what the SubT-MRS authors' code does): independent cumulative
//! cubic splines on R³ and SO(3) with the same basis,
//! `p(u) = p_0 + Σ_j B̄_j(u)·(p_j − p_{j−1})` and `R(u) = R_0 · Π_j exp(B̄_j(u)·φ_j)`,
//! `φ_j = log(R_{j−1}ᵀ R_j)` (control indices 0..3 local to the segment). Then `dp/dt` and
//! `d²p/dt²` are the polynomial derivatives and `ω_b` follows the SO(3) form of the recursion,
//! `ω^(j) = A_jᵀ·ω^(j−1) + dB̄_j·φ_j`.

use nalgebra::{Isometry3, Matrix4, Translation3, Vector3, Vector4, Vector6};

use crate::se3::{se3_adjoint_inverse_apply, se3_bracket, se3_exp, se3_log, so3_exp, so3_log, twist};

/// The seed's basis matrix `C` of Eq. 2 (without the factor 1/6, which [`cumulative_basis`] applies).
pub const CUMULATIVE_BASIS_MATRIX: Matrix4<f64> = Matrix4::new(
    6.0, 0.0, 0.0, 0.0, //
    5.0, 3.0, -3.0, 1.0, //
    1.0, 3.0, 3.0, -2.0, //
    0.0, 0.0, 0.0, 1.0,
);

/// The cumulative cubic basis `B̄(u) = (1/6)·C·[1, u, u², u³]ᵀ`, entries `B̄_0..B̄_3`.
#[inline]
pub fn cumulative_basis(u: f64) -> Vector4<f64> {
    CUMULATIVE_BASIS_MATRIX * Vector4::new(1.0, u, u * u, u * u * u) / 6.0
}

/// The first derivative `dB̄/du = (1/6)·C·[0, 1, 2u, 3u²]ᵀ`.
#[inline]
pub fn cumulative_basis_du(u: f64) -> Vector4<f64> {
    CUMULATIVE_BASIS_MATRIX * Vector4::new(0.0, 1.0, 2.0 * u, 3.0 * u * u) / 6.0
}

/// The second derivative `d²B̄/du² = (1/6)·C·[0, 0, 2, 6u]ᵀ`.
#[inline]
pub fn cumulative_basis_du2(u: f64) -> Vector4<f64> {
    CUMULATIVE_BASIS_MATRIX * Vector4::new(0.0, 0.0, 2.0, 6.0 * u) / 6.0
}

/// Which spline a [`SplineSegment`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum SplineKind {
    /// The seed's cumulative cubic B-spline on SE(3) (Eq. 1–3), the default.
    #[default]
    Se3,
    /// Separate cumulative cubic B-splines on R³ (position) and SO(3) (rotation), as the SubT-MRS
    /// authors' code does (`--spline split`).
    Split,
}

/// The spline's pose and derivatives at one parameter `u` (all derivatives per second, not per `u`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplineState {
    /// `T(u)`, `world_from_body`.
    pub pose: Isometry3<f64>,
    /// `dp/dt`, the time derivative of the translation of `T(u)` in the world frame, m/s
    /// (not the translational part of the spatial twist).
    pub linear_velocity_world: Vector3<f64>,
    /// `ω_w` with `Ṙ Rᵀ = [ω_w]×`, rad/s.
    pub angular_velocity_world: Vector3<f64>,
    /// `ω_b = Rᵀ ω_w` (`Rᵀ Ṙ = [ω_b]×`), rad/s.
    pub angular_velocity_body: Vector3<f64>,
    /// `d²p/dt²`, the second time derivative of the translation in the world frame, m/s².
    pub linear_acceleration_world: Vector3<f64>,
}

/// One segment `[τ_i, τ_{i+1})` of a cumulative cubic spline, precomputed from its four control
/// poses; [`SplineSegment::evaluate`] then costs three exponentials and allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplineSegment {
    kind: SplineKind,
    dt_s: f64,
    /// `T_{i−1}`, the first control pose.
    origin: Isometry3<f64>,
    /// [`SplineKind::Se3`]: the twists `ξ_j = log(T_{j−1}⁻¹ T_j)`;
    /// [`SplineKind::Split`]: `[p_j − p_{j−1}; log(R_{j−1}ᵀ R_j)]`; for `j = 1..3`.
    increments: [Vector6<f64>; 3],
}

impl SplineSegment {
    /// Builds the segment from its control poses `[T_{i−1}, T_i, T_{i+1}, T_{i+2}]` and the knot
    /// spacing `Δt` in seconds.
    ///
    /// The caller guarantees `dt_s > 0` and finite (checked by `debug_assert!` only); consecutive
    /// control poses should be less than a half turn apart, since each increment is taken on the
    /// shortest arc.
    pub fn new(kind: SplineKind, controls: &[Isometry3<f64>; 4], dt_s: f64) -> Self {
        debug_assert!(dt_s.is_finite() && dt_s > 0.0, "knot spacing must be positive, got {dt_s}");
        let increment = |j: usize| -> Vector6<f64> {
            let (from, to) = (&controls[j - 1], &controls[j]);
            match kind {
                SplineKind::Se3 => se3_log(&(from.inverse() * to)),
                SplineKind::Split => twist(
                    &(to.translation.vector - from.translation.vector),
                    &so3_log(&(from.rotation.inverse() * to.rotation)),
                ),
            }
        };
        Self { kind, dt_s, origin: controls[0], increments: [increment(1), increment(2), increment(3)] }
    }

    /// The kind of spline.
    pub fn kind(&self) -> SplineKind {
        self.kind
    }

    /// The knot spacing `Δt`, seconds.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// The pose and its derivatives at `u = (t − τ_i)/Δt`.
    ///
    /// The segment is meant for `u ∈ [0, 1)` (the velocity at knot `τ_i` is `evaluate(0.0)`,
    /// METRICS.md 5.4); other values extrapolate the same polynomials.
    pub fn evaluate(&self, u: f64) -> SplineState {
        let b = cumulative_basis(u);
        let db = cumulative_basis_du(u);
        let ddb = cumulative_basis_du2(u);
        let inv_dt = 1.0 / self.dt_s;
        match self.kind {
            SplineKind::Se3 => {
                let mut pose = self.origin;
                // Body twist T⁻¹ dT/du and its u-derivative, [ρ; φ].
                let mut twist_du = Vector6::zeros();
                let mut twist_du2 = Vector6::zeros();
                for (j, xi) in self.increments.iter().enumerate() {
                    let a = se3_exp(&(xi * b[j + 1]));
                    pose *= a;
                    twist_du = se3_adjoint_inverse_apply(&a, &twist_du) + xi * db[j + 1];
                    twist_du2 = se3_adjoint_inverse_apply(&a, &twist_du2)
                        + xi * ddb[j + 1]
                        + se3_bracket(&twist_du, xi) * db[j + 1];
                }
                let v_b = Vector3::new(twist_du[0], twist_du[1], twist_du[2]) * inv_dt;
                let omega_b = Vector3::new(twist_du[3], twist_du[4], twist_du[5]) * inv_dt;
                let v_b_dot = Vector3::new(twist_du2[0], twist_du2[1], twist_du2[2]) * (inv_dt * inv_dt);
                let r = &pose.rotation;
                SplineState {
                    pose,
                    linear_velocity_world: r * v_b,
                    angular_velocity_world: r * omega_b,
                    angular_velocity_body: omega_b,
                    linear_acceleration_world: r * (omega_b.cross(&v_b) + v_b_dot),
                }
            }
            SplineKind::Split => {
                let mut p = self.origin.translation.vector;
                let mut dp_du = Vector3::zeros();
                let mut d2p_du2 = Vector3::zeros();
                let mut q = self.origin.rotation;
                let mut omega_b_du = Vector3::zeros();
                for (j, inc) in self.increments.iter().enumerate() {
                    let dp = Vector3::new(inc[0], inc[1], inc[2]);
                    let phi = Vector3::new(inc[3], inc[4], inc[5]);
                    p += dp * b[j + 1];
                    dp_du += dp * db[j + 1];
                    d2p_du2 += dp * ddb[j + 1];
                    let a = so3_exp(&(phi * b[j + 1]));
                    q *= a;
                    omega_b_du = a.inverse_transform_vector(&omega_b_du) + phi * db[j + 1];
                }
                let omega_b = omega_b_du * inv_dt;
                SplineState {
                    pose: Isometry3::from_parts(Translation3::from(p), q),
                    linear_velocity_world: dp_du * inv_dt,
                    angular_velocity_world: q * omega_b,
                    angular_velocity_body: omega_b,
                    linear_acceleration_world: d2p_du2 * (inv_dt * inv_dt),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use proptest::prelude::*;

    const KINDS: [SplineKind; 2] = [SplineKind::Se3, SplineKind::Split];

    fn rotation_distance_rad(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
        so3_log(&(a.inverse() * b)).norm()
    }

    fn pose_distance(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
        let dt = (a.translation.vector - b.translation.vector).norm() / (1.0 + a.translation.vector.norm());
        rotation_distance_rad(&a.rotation, &b.rotation).max(dt)
    }

    fn iso(t: [f64; 3], phi: [f64; 3]) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(Vector3::from(t)), so3_exp(&Vector3::from(phi)))
    }

    /// Five control poses: a random start, then four random steps of at most ~1.7 m and ~0.9 rad.
    fn control_poses() -> impl Strategy<Value = [Isometry3<f64>; 5]> {
        let start = (prop::array::uniform3(-10.0..10.0f64), prop::array::uniform3(-1.8..1.8f64));
        let step = (prop::array::uniform3(-1.0..1.0f64), prop::array::uniform3(-0.5..0.5f64));
        (start, prop::array::uniform4(step)).prop_map(|((t0, r0), steps)| {
            let mut poses = [iso(t0, r0); 5];
            for (k, (dt, dr)) in steps.iter().enumerate() {
                poses[k + 1] = poses[k] * iso(*dt, *dr);
            }
            poses
        })
    }

    fn first_four(c: &[Isometry3<f64>; 5]) -> [Isometry3<f64>; 4] {
        [c[0], c[1], c[2], c[3]]
    }

    fn last_four(c: &[Isometry3<f64>; 5]) -> [Isometry3<f64>; 4] {
        [c[1], c[2], c[3], c[4]]
    }

    /// Central 5-point first derivative of the position w.r.t. `u`.
    fn position_du(seg: &SplineSegment, u: f64, h: f64) -> Vector3<f64> {
        let p = |x: f64| seg.evaluate(x).pose.translation.vector;
        (p(u - 2.0 * h) - p(u - h) * 8.0 + p(u + h) * 8.0 - p(u + 2.0 * h)) / (12.0 * h)
    }

    /// Central 5-point second derivative of the position w.r.t. `u`.
    fn position_du2(seg: &SplineSegment, u: f64, h: f64) -> Vector3<f64> {
        let p = |x: f64| seg.evaluate(x).pose.translation.vector;
        (-p(u - 2.0 * h) + p(u - h) * 16.0 - p(u) * 30.0 + p(u + h) * 16.0 - p(u + 2.0 * h)) / (12.0 * h * h)
    }

    /// `vee(log(R(u+h) R(u−h)ᵀ)) / (2h)`, the world angular velocity per unit `u`.
    fn angular_velocity_world_du(seg: &SplineSegment, u: f64, h: f64) -> Vector3<f64> {
        let r = |x: f64| seg.evaluate(x).pose.rotation;
        // so3_log of the quaternion product is vee(log(R(u+h)·R(u−h)ᵀ)).
        so3_log(&(r(u + h) * r(u - h).inverse())) / (2.0 * h)
    }

    fn check_against_finite_differences(seg: &SplineSegment, u: f64) -> Result<(), TestCaseError> {
        let dt = seg.dt_s();
        let s = seg.evaluate(u);
        let v_fd = position_du(seg, u, 1e-3) / dt;
        let a_fd = position_du2(seg, u, 4e-3) / (dt * dt);
        let w_fd = angular_velocity_world_du(seg, u, 1e-5) / dt;
        // Compare in per-u units so the tolerances do not depend on Δt.
        let ev = (s.linear_velocity_world - v_fd).norm() * dt;
        let ea = (s.linear_acceleration_world - a_fd).norm() * dt * dt;
        let ew = (s.angular_velocity_world - w_fd).norm() * dt;
        prop_assert!(
            ev < 1e-9,
            "{:?} u={u}: dp/dt {:?} vs {:?} (err {ev:e})",
            seg.kind(),
            s.linear_velocity_world,
            v_fd
        );
        prop_assert!(
            ea < 1e-8,
            "{:?} u={u}: d²p/dt² {:?} vs {:?} (err {ea:e})",
            seg.kind(),
            s.linear_acceleration_world,
            a_fd
        );
        prop_assert!(
            ew < 1e-9,
            "{:?} u={u}: ω_w {:?} vs {:?} (err {ew:e})",
            seg.kind(),
            s.angular_velocity_world,
            w_fd
        );
        let wb = s.pose.rotation.inverse_transform_vector(&s.angular_velocity_world);
        prop_assert!((wb - s.angular_velocity_body).norm() * dt < 1e-13);
        Ok(())
    }

    #[test]
    fn cumulative_basis_is_one_sixth_of_c_times_the_monomials() {
        for u in [0.0, 0.25, 0.5, 0.9] {
            let b = cumulative_basis(u);
            let expected = Vector4::new(
                1.0,
                (5.0 + 3.0 * u - 3.0 * u * u + u * u * u) / 6.0,
                (1.0 + 3.0 * u + 3.0 * u * u - 2.0 * u * u * u) / 6.0,
                u * u * u / 6.0,
            );
            assert!((b - expected).norm() < 1e-15, "u={u}: {b:?}");
        }
    }

    #[test]
    fn cumulative_basis_zero_is_one_everywhere() {
        for u in [-0.5, 0.0, 0.3, 0.999, 1.0, 2.0] {
            assert_eq!(cumulative_basis(u)[0], 1.0);
            assert_eq!(cumulative_basis_du(u)[0], 0.0);
            assert_eq!(cumulative_basis_du2(u)[0], 0.0);
        }
    }

    #[test]
    fn cumulative_basis_at_the_knots_has_the_textbook_values() {
        let at0 = cumulative_basis(0.0);
        let at1 = cumulative_basis(1.0);
        assert!((at0 - Vector4::new(1.0, 5.0 / 6.0, 1.0 / 6.0, 0.0)).norm() < 1e-16);
        assert!((at1 - Vector4::new(1.0, 1.0, 5.0 / 6.0, 1.0 / 6.0)).norm() < 1e-16);
    }

    #[test]
    fn cumulative_basis_derivatives_match_finite_differences() {
        let h = 1e-6;
        for u in [0.0, 0.2, 0.5, 0.77, 1.0] {
            let fd1 = (cumulative_basis(u + h) - cumulative_basis(u - h)) / (2.0 * h);
            let fd2 = (cumulative_basis_du(u + h) - cumulative_basis_du(u - h)) / (2.0 * h);
            assert!((fd1 - cumulative_basis_du(u)).norm() < 1e-9, "u={u}");
            assert!((fd2 - cumulative_basis_du2(u)).norm() < 1e-9, "u={u}");
        }
    }

    proptest! {
        #[test]
        fn cumulative_basis_sums_to_one_plus_u_and_its_differences_partition_unity(u in 0.0..1.0f64) {
            let b = cumulative_basis(u);
            prop_assert!((b[1] + b[2] + b[3] - (1.0 + u)).abs() < 1e-15);
            // The ordinary uniform cubic B-spline basis b_j = B̄_j − B̄_{j+1} (B̄_4 = 0).
            let ordinary = [b[0] - b[1], b[1] - b[2], b[2] - b[3], b[3]];
            prop_assert!(ordinary.iter().all(|&x| x >= -1e-16));
            prop_assert!((ordinary.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        }

        #[test]
        fn segments_join_continuously_in_pose_velocity_and_acceleration(c in control_poses(), dt in 0.05..0.5f64) {
            for kind in KINDS {
                let left = SplineSegment::new(kind, &first_four(&c), dt).evaluate(1.0);
                let right = SplineSegment::new(kind, &last_four(&c), dt).evaluate(0.0);
                prop_assert!(pose_distance(&left.pose, &right.pose) < 1e-13, "{kind:?} pose {:?} vs {:?}", left.pose, right.pose);
                let (ev, ew, ea) = (
                    (left.linear_velocity_world - right.linear_velocity_world).norm() * dt,
                    (left.angular_velocity_world - right.angular_velocity_world).norm() * dt,
                    (left.linear_acceleration_world - right.linear_acceleration_world).norm() * dt * dt,
                );
                prop_assert!(ev < 1e-12 && ew < 1e-12 && ea < 1e-12, "{kind:?}: jumps v {ev:e}, ω {ew:e}, a {ea:e}");
            }
        }

        #[test]
        fn analytic_derivatives_match_central_finite_differences(c in control_poses(), dt in 0.05..0.5f64, u in 0.0..1.0f64) {
            for kind in KINDS {
                check_against_finite_differences(&SplineSegment::new(kind, &first_four(&c), dt), u)?;
            }
        }

        #[test]
        fn se3_spline_reproduces_a_constant_twist_exactly(
            t0 in prop::array::uniform3(-5.0..5.0f64),
            r0 in prop::array::uniform3(-1.5..1.5f64),
            rho in prop::array::uniform3(-1.0..1.0f64),
            phi in prop::array::uniform3(-0.8..0.8f64),
            dt in 0.05..0.5f64,
            u in 0.0..1.0f64,
        ) {
            let start = iso(t0, r0);
            let xi = twist(&Vector3::from(rho), &Vector3::from(phi));
            let controls = [start, start * se3_exp(&xi), start * se3_exp(&(xi * 2.0)), start * se3_exp(&(xi * 3.0))];
            let s = SplineSegment::new(SplineKind::Se3, &controls, dt).evaluate(u);
            // T(u) = T_0·exp((1 + u)·ξ): the body twist is ξ/Δt everywhere.
            let expected = start * se3_exp(&(xi * (1.0 + u)));
            prop_assert!(pose_distance(&s.pose, &expected) < 1e-13);
            prop_assert!((s.angular_velocity_body - Vector3::from(phi) / dt).norm() * dt < 1e-13);
            let v_b = s.pose.rotation.inverse_transform_vector(&s.linear_velocity_world);
            prop_assert!((v_b - Vector3::from(rho) / dt).norm() * dt < 1e-13);
        }

        #[test]
        fn se3_spline_drives_a_circle_at_the_commanded_speed_and_yaw_rate(
            speed_m_per_s in 0.1..5.0f64,
            yaw_rate_rad_per_s in prop_oneof![-2.0..-0.05f64, 0.05..2.0f64],
            dt in 0.05..0.5f64,
            i in 1..20i32,
            u in 0.0..1.0f64,
        ) {
            // Forward speed v along body x, yaw rate w about z: p(t) = (r sin wt, r (1 − cos wt), 0).
            let (v, w) = (speed_m_per_s, yaw_rate_rad_per_s);
            let r = v / w;
            let xi = twist(&Vector3::new(v * dt, 0.0, 0.0), &Vector3::new(0.0, 0.0, w * dt));
            let knot = |k: i32| se3_exp(&(xi * f64::from(k)));
            let controls = [knot(i - 1), knot(i), knot(i + 1), knot(i + 2)];
            let s = SplineSegment::new(SplineKind::Se3, &controls, dt).evaluate(u);
            let t = (f64::from(i) + u) * dt;
            let (sin, cos) = (w * t).sin_cos();
            let scale = 1.0 + r.abs();
            prop_assert!((s.pose.translation.vector - Vector3::new(r * sin, r * (1.0 - cos), 0.0)).norm() < 1e-12 * scale);
            prop_assert!((s.linear_velocity_world - Vector3::new(v * cos, v * sin, 0.0)).norm() < 1e-12 * scale);
            prop_assert!((s.linear_velocity_world.norm() - r.abs() * w.abs()).abs() < 1e-12 * scale);
            prop_assert!((s.angular_velocity_world - Vector3::new(0.0, 0.0, w)).norm() < 1e-12);
            prop_assert!((s.angular_velocity_body - Vector3::new(0.0, 0.0, w)).norm() < 1e-12);
            let centripetal = Vector3::new(-v * w * sin, v * w * cos, 0.0);
            prop_assert!((s.linear_acceleration_world - centripetal).norm() < 1e-12 * scale * (1.0 + w.abs()));
        }

        #[test]
        fn both_kinds_reproduce_a_constant_velocity_straight_line(
            p0 in prop::array::uniform3(-10.0..10.0f64),
            attitude in prop::array::uniform3(-1.5..1.5f64),
            velocity in prop::array::uniform3(-5.0..5.0f64),
            dt in 0.05..0.5f64,
            u in 0.0..1.0f64,
        ) {
            let (p0, vel) = (Vector3::from(p0), Vector3::from(velocity));
            let q = so3_exp(&Vector3::from(attitude));
            let knot = |k: f64| Isometry3::from_parts(Translation3::from(p0 + vel * (k * dt)), q);
            let controls = [knot(0.0), knot(1.0), knot(2.0), knot(3.0)];
            for kind in KINDS {
                let s = SplineSegment::new(kind, &controls, dt).evaluate(u);
                let scale = 1.0 + p0.norm() + vel.norm();
                prop_assert!((s.pose.translation.vector - (p0 + vel * ((1.0 + u) * dt))).norm() < 1e-13 * scale);
                prop_assert!(rotation_distance_rad(&s.pose.rotation, &q) < 4e-15);
                prop_assert!((s.linear_velocity_world - vel).norm() < 1e-13 * scale);
                prop_assert!((s.angular_velocity_world.norm() + s.angular_velocity_body.norm()) * dt < 4e-15);
                prop_assert!(s.linear_acceleration_world.norm() * dt < 1e-12 * scale);
            }
        }

        #[test]
        fn split_spline_keeps_a_straight_line_while_the_attitude_turns(
            velocity in prop::array::uniform3(-5.0..5.0f64),
            yaw_step_rad in -0.8..0.8f64,
            dt in 0.05..0.5f64,
            u in 0.0..1.0f64,
        ) {
            let vel = Vector3::from(velocity);
            let knot = |k: f64| iso((vel * (k * dt)).into(), [0.0, 0.0, k * yaw_step_rad]);
            let controls = [knot(0.0), knot(1.0), knot(2.0), knot(3.0)];
            let s = SplineSegment::new(SplineKind::Split, &controls, dt).evaluate(u);
            prop_assert!((s.linear_velocity_world - vel).norm() < 1e-13 * (1.0 + vel.norm()));
            prop_assert!(s.linear_acceleration_world.norm() * dt < 1e-12);
            prop_assert!((s.angular_velocity_world - Vector3::new(0.0, 0.0, yaw_step_rad / dt)).norm() * dt < 1e-14);
        }

        #[test]
        fn split_spline_position_at_a_knot_is_the_b_spline_average_of_the_controls(c in control_poses(), dt in 0.05..0.5f64) {
            let s = SplineSegment::new(SplineKind::Split, &first_four(&c), dt).evaluate(0.0);
            let p = |k: usize| c[k].translation.vector;
            let expected = (p(0) + p(1) * 4.0 + p(2)) / 6.0;
            prop_assert!((s.pose.translation.vector - expected).norm() < 1e-13 * (1.0 + expected.norm()));
        }
    }

    #[test]
    fn evaluate_on_a_resting_trajectory_gives_zero_velocities() {
        let rest = iso([1.0, 2.0, 3.0], [0.3, -0.2, 2.9]);
        for kind in KINDS {
            let s = SplineSegment::new(kind, &[rest; 4], 0.1).evaluate(0.4);
            assert!(pose_distance(&s.pose, &rest) < 1e-15);
            assert_eq!(s.linear_velocity_world, Vector3::zeros());
            assert_eq!(s.angular_velocity_world, Vector3::zeros());
            assert_eq!(s.linear_acceleration_world, Vector3::zeros());
        }
    }
}

//! SO(3) and SE(3): hat/vee, exponential and logarithm, Jacobians, adjoints and interpolation.
//!
//! Pure math: no I/O, no allocation, no panics on any input (non-finite input gives non-finite
//! output). Conventions follow Sola, Deray, Atchuthan, "A micro Lie theory for state estimation in
//! robotics" (arXiv:1812.01537, 2018), cited below as *µLie*:
//!
//! * **so(3).** `hat(φ) = [φ]×`, the skew matrix with `[φ]× a = φ × a`; `vee` is its inverse.
//! * **SO(3) exp** (µLie Eq. 101, as a quaternion): with `θ = ‖φ‖`,
//!   `exp(φ) = (cos(θ/2), sin(θ/2)/θ · φ)`; for `θ < 1e-4` the factor is the Taylor series
//!   `sin(θ/2)/θ = 1/2 − θ²/48 + θ⁴/3840`.
//! * **SO(3) log** (µLie Eq. 105, shortest arc): for `q = (w, v)` the sign is first made `w ≥ 0`
//!   (`q` and `−q` are the same rotation), then `θ = 2·atan2(‖v‖, w) ∈ [0, π]` and
//!   `log(q) = θ/‖v‖ · v`; for `‖v‖ < 1e-4` the factor is `2/w · (1 − x²/3 + x⁴/5)`, `x = ‖v‖/w`.
//!   `atan2` keeps the angle accurate near `π`, where `acos(w)` would not be.
//! * **Left Jacobian of SO(3)** (µLie Eq. 145–146): `J_l(φ) = I + a·[φ]× + b·[φ]×²`, with
//!   `a = (1 − cos θ)/θ²`, `b = (θ − sin θ)/θ³`, and
//!   `J_l⁻¹(φ) = I − ½·[φ]× + c·[φ]×²`, `c = (1 − (θ/2)·cot(θ/2))/θ²`
//!   (the usual `1/θ² − (1 + cos θ)/(2θ sin θ)` rewritten so that it stays finite at `θ = π`,
//!   where it equals `1/π²`). For `θ < 0.1` all three coefficients are Taylor series to `θ⁸`.
//! * **SE(3).** Poses are [`nalgebra::Isometry3`] `g = (R, t)`. A twist is a [`Vector6`]
//!   `ξ = [ρ; φ]`, translation part first, rotation part last, with
//!   `ξ^ = [[ [φ]×, ρ ], [0, 0]]` (µLie Eq. 169).
//!   `exp(ξ) = (exp φ, J_l(φ)·ρ)` (µLie Eq. 172) and `log(g) = [J_l⁻¹(φ)·t; φ]` with
//!   `φ = log R` (µLie Eq. 173), so `log` returns rotation angles in `[0, π]`.
//! * **Adjoints** (µLie Eq. 175, reordered for `[ρ; φ]`):
//!   `Ad_g = [[R, [t]×·R], [0, R]]`, which satisfies `g·exp(ξ)·g⁻¹ = exp(Ad_g·ξ)`, and the small
//!   adjoint `ad_ξ = [[ [φ]×, [ρ]× ], [0, [φ]×]]`, the Lie bracket `[ξ₁, ξ₂] = ad_ξ₁·ξ₂`.
//! * **Interpolation** ([`interpolate`]): position linear, rotation slerp on the shortest arc,
//!   `p(s) = (1 − s)·p_a + s·p_b`, `R(s) = R_a·exp(s·log(R_aᵀ R_b))`. This is the interpolation
//!   METRICS.md (sections 1 and 5.2) prescribes for association and for the spline's control
//!   poses; it is *not* the SE(3) geodesic `g_a·exp(s·log(g_a⁻¹ g_b))`, whose position path is a
//!   helix when the rotation changes.

use nalgebra::{Isometry3, Matrix3, Matrix6, Quaternion, Translation3, UnitQuaternion, Vector3, Vector6};

use crate::pose::Pose;

/// Below this angle (rad) [`so3_exp`] and [`so3_log`] use their Taylor series.
const EXP_LOG_TAYLOR_BELOW_RAD: f64 = 1e-4;
/// Below this angle (rad) the Jacobian coefficients use their Taylor series to `θ⁸`.
const JACOBIAN_TAYLOR_BELOW_RAD: f64 = 0.1;

/// The skew-symmetric matrix `[φ]×` of `φ`, with `[φ]× a = φ × a` (the so(3) hat operator).
#[inline]
pub fn hat(phi: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -phi.z, phi.y, phi.z, 0.0, -phi.x, -phi.y, phi.x, 0.0)
}

/// The vector `φ` of a skew-symmetric matrix `[φ]×` (the so(3) vee operator, inverse of [`hat`]).
///
/// Reads the antisymmetric part `(m − mᵀ)/2`, so a matrix that is skew only up to rounding gives
/// the nearest `φ`.
#[inline]
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(0.5 * (m[(2, 1)] - m[(1, 2)]), 0.5 * (m[(0, 2)] - m[(2, 0)]), 0.5 * (m[(1, 0)] - m[(0, 1)]))
}

/// The SO(3) exponential `exp(φ)` of a rotation vector `φ` (axis · angle, rad) as a unit quaternion.
///
/// `(cos(θ/2), sin(θ/2)/θ · φ)` with `θ = ‖φ‖`; Taylor series below `θ = 1e-4` (module doc).
pub fn so3_exp(phi: &Vector3<f64>) -> UnitQuaternion<f64> {
    let theta_sq = phi.norm_squared();
    let theta = theta_sq.sqrt();
    let (w, k) = if theta < EXP_LOG_TAYLOR_BELOW_RAD {
        let w = 1.0 - theta_sq / 8.0 + theta_sq * theta_sq / 384.0;
        (w, 0.5 - theta_sq / 48.0 + theta_sq * theta_sq / 3840.0)
    } else {
        let half = 0.5 * theta;
        (half.cos(), half.sin() / theta)
    };
    UnitQuaternion::new_unchecked(Quaternion::new(w, k * phi.x, k * phi.y, k * phi.z))
}

/// The SO(3) logarithm: the rotation vector of `q` on the shortest arc, its norm in `[0, π]`.
///
/// `θ = 2·atan2(‖v‖, |w|)`, the sign of `v` flipped when `w < 0`; Taylor series for
/// `‖v‖ < 1e-4` (module doc).
pub fn so3_log(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (mut w, mut v) = (q.w, q.imag());
    if w < 0.0 {
        w = -w;
        v = -v;
    }
    let n = v.norm();
    let k = if n < EXP_LOG_TAYLOR_BELOW_RAD {
        // atan(x)/x = 1 − x²/3 + x⁴/5 with x = n/w (w ≈ 1 here for a unit quaternion).
        let x_sq = (n / w) * (n / w);
        2.0 / w * (1.0 - x_sq / 3.0 + x_sq * x_sq / 5.0)
    } else {
        2.0 * n.atan2(w) / n
    };
    v * k
}

/// The coefficients `(a, b)` of `J_l(φ) = I + a·[φ]× + b·[φ]×²` for `θ² = ‖φ‖²`.
#[inline]
fn left_jacobian_coefficients(theta_sq: f64) -> (f64, f64) {
    let theta = theta_sq.sqrt();
    if theta < JACOBIAN_TAYLOR_BELOW_RAD {
        let t2 = theta_sq;
        let a = 0.5 - t2 / 24.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0 * (1.0 - t2 / 90.0)));
        let b = 1.0 / 6.0 - t2 / 120.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0 * (1.0 - t2 / 110.0)));
        (a, b)
    } else {
        let half_sin = (0.5 * theta).sin();
        // 1 − cos θ = 2 sin²(θ/2) without cancellation.
        let a = 2.0 * half_sin * half_sin / theta_sq;
        let b = (theta - theta.sin()) / (theta_sq * theta);
        (a, b)
    }
}

/// The coefficient `c` of `J_l⁻¹(φ) = I − ½·[φ]× + c·[φ]×²` for `θ² = ‖φ‖²`.
#[inline]
fn left_jacobian_inverse_coefficient(theta_sq: f64) -> f64 {
    let theta = theta_sq.sqrt();
    if theta < JACOBIAN_TAYLOR_BELOW_RAD {
        let t2 = theta_sq;
        1.0 / 12.0 + t2 * (1.0 / 720.0 + t2 * (1.0 / 30240.0 + t2 * (1.0 / 1_209_600.0 + t2 / 47_900_160.0)))
    } else {
        let half = 0.5 * theta;
        (1.0 - half * half.cos() / half.sin()) / theta_sq
    }
}

/// `J_l(φ)·x` without forming the matrix.
#[inline]
fn left_jacobian_apply(phi: &Vector3<f64>, x: &Vector3<f64>) -> Vector3<f64> {
    let (a, b) = left_jacobian_coefficients(phi.norm_squared());
    let phi_x = phi.cross(x);
    x + phi_x * a + phi.cross(&phi_x) * b
}

/// `J_l⁻¹(φ)·x` without forming the matrix.
#[inline]
fn left_jacobian_inverse_apply(phi: &Vector3<f64>, x: &Vector3<f64>) -> Vector3<f64> {
    let c = left_jacobian_inverse_coefficient(phi.norm_squared());
    let phi_x = phi.cross(x);
    x - phi_x * 0.5 + phi.cross(&phi_x) * c
}

/// The left Jacobian of SO(3), `J_l(φ) = I + (1 − cos θ)/θ²·[φ]× + (θ − sin θ)/θ³·[φ]×²`.
///
/// It maps a rotation-vector increment to the left-trivialised increment of the rotation:
/// `exp(φ + δ) ≈ exp(J_l(φ)·δ)·exp(φ)` (µLie Eq. 145). Taylor series below `θ = 0.1`.
pub fn so3_left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let (a, b) = left_jacobian_coefficients(phi.norm_squared());
    let k = hat(phi);
    Matrix3::identity() + k * a + k * k * b
}

/// The inverse of [`so3_left_jacobian`], `J_l⁻¹(φ) = I − ½·[φ]× + (1 − (θ/2)·cot(θ/2))/θ²·[φ]×²`.
///
/// Finite for `θ ∈ [0, 2π)`, in particular at `θ = π`; Taylor series below `θ = 0.1`.
pub fn so3_left_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
    let c = left_jacobian_inverse_coefficient(phi.norm_squared());
    let k = hat(phi);
    Matrix3::identity() - k * 0.5 + k * k * c
}

/// The translation part `ρ` (first three entries) of a twist `[ρ; φ]`.
#[inline]
fn twist_rho(xi: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(xi[0], xi[1], xi[2])
}

/// The rotation part `φ` (last three entries) of a twist `[ρ; φ]`.
#[inline]
fn twist_phi(xi: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(xi[3], xi[4], xi[5])
}

/// Builds the twist `[ρ; φ]`.
#[inline]
pub(crate) fn twist(rho: &Vector3<f64>, phi: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
}

/// The SE(3) exponential of a twist `ξ = [ρ; φ]`: `(exp φ, J_l(φ)·ρ)`.
pub fn se3_exp(xi: &Vector6<f64>) -> Isometry3<f64> {
    let phi = twist_phi(xi);
    let t = left_jacobian_apply(&phi, &twist_rho(xi));
    Isometry3::from_parts(Translation3::from(t), so3_exp(&phi))
}

/// The SE(3) logarithm `[J_l⁻¹(φ)·t; φ]` with `φ = so3_log(R)` on the shortest arc (`‖φ‖ ≤ π`).
pub fn se3_log(g: &Isometry3<f64>) -> Vector6<f64> {
    let phi = so3_log(&g.rotation);
    let rho = left_jacobian_inverse_apply(&phi, &g.translation.vector);
    twist(&rho, &phi)
}

/// The adjoint matrix `Ad_g = [[R, [t]×·R], [0, R]]` for twists `[ρ; φ]`.
///
/// `g·exp(ξ)·g⁻¹ = exp(Ad_g·ξ)`; it maps a body-frame twist to the world frame.
pub fn se3_adjoint(g: &Isometry3<f64>) -> Matrix6<f64> {
    let r = *g.rotation.to_rotation_matrix().matrix();
    let tr = hat(&g.translation.vector) * r;
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&tr);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    m
}

/// The small adjoint `ad_ξ = [[ [φ]×, [ρ]× ], [0, [φ]×]]` for `ξ = [ρ; φ]`.
///
/// `ad_ξ₁·ξ₂` is the Lie bracket `[ξ₁, ξ₂]` (the vee of `ξ₁^ξ₂^ − ξ₂^ξ₁^`), and
/// `d/ds Ad_{exp(sξ)} = ad_ξ·Ad_{exp(sξ)}`.
pub fn se3_ad(xi: &Vector6<f64>) -> Matrix6<f64> {
    let phi_hat = hat(&twist_phi(xi));
    let rho_hat = hat(&twist_rho(xi));
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&phi_hat);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&rho_hat);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&phi_hat);
    m
}

/// The Lie bracket `[a, b] = ad_a·b = [φ_a × ρ_b + ρ_a × φ_b; φ_a × φ_b]` without forming `ad_a`.
#[inline]
pub(crate) fn se3_bracket(a: &Vector6<f64>, b: &Vector6<f64>) -> Vector6<f64> {
    let (rho_a, phi_a) = (twist_rho(a), twist_phi(a));
    let (rho_b, phi_b) = (twist_rho(b), twist_phi(b));
    twist(&(phi_a.cross(&rho_b) + rho_a.cross(&phi_b)), &phi_a.cross(&phi_b))
}

/// `Ad_{g⁻¹}·ξ = [Rᵀ(ρ − t × φ); Rᵀφ]` without forming a matrix or inverting `g`.
#[inline]
pub(crate) fn se3_adjoint_inverse_apply(g: &Isometry3<f64>, xi: &Vector6<f64>) -> Vector6<f64> {
    let (rho, phi) = (twist_rho(xi), twist_phi(xi));
    let t = &g.translation.vector;
    let rho_out = g.rotation.inverse_transform_vector(&(rho - t.cross(&phi)));
    let phi_out = g.rotation.inverse_transform_vector(&phi);
    twist(&rho_out, &phi_out)
}

/// Interpolates between `a` (at `s = 0`) and `b` (at `s = 1`): position linear, rotation slerp on
/// the shortest arc, `p = (1 − s)·p_a + s·p_b`, `R = R_a·exp(s·log(R_aᵀ R_b))`.
///
/// This is METRICS.md's interpolation for association and spline control poses, not the SE(3)
/// geodesic. `s = 0` returns `a` exactly; `s = 1` returns `b`'s position exactly and its rotation
/// up to rounding. `s` outside `[0, 1]` extrapolates.
pub fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    let p = a.translation.vector * (1.0 - s) + b.translation.vector * s;
    let delta = so3_log(&(a.rotation.inverse() * b.rotation));
    let q = a.rotation * so3_exp(&(delta * s));
    Isometry3::from_parts(Translation3::from(p), q)
}

/// Converts a [`Pose`] (rotation matrix) to an isometry, through [`Pose::unit_quaternion`]
/// (Shepperd's method, normalized, so a slightly non-orthonormal block is projected).
pub fn isometry_from_pose(pose: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(pose.translation), pose.unit_quaternion())
}

/// Converts an isometry to a [`Pose`] through [`Pose::from_unit_quaternion`].
pub fn pose_from_isometry(g: &Isometry3<f64>) -> Pose {
    Pose::from_unit_quaternion(g.translation.vector, &g.rotation)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    /// The angle (rad) between two rotations, sign-agnostic.
    fn rotation_distance_rad(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
        so3_log(&(a.inverse() * b)).norm()
    }

    /// `max(rotation distance, translation distance / (1 + |t|))` between two isometries.
    fn isometry_distance(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
        let scale = 1.0 + a.translation.vector.norm();
        let dt = (a.translation.vector - b.translation.vector).norm() / scale;
        rotation_distance_rad(&a.rotation, &b.rotation).max(dt)
    }

    /// The 4×4 matrix `ξ^` of a twist.
    fn twist_hat(xi: &Vector6<f64>) -> nalgebra::Matrix4<f64> {
        let mut m = nalgebra::Matrix4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&hat(&twist_phi(xi)));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&twist_rho(xi));
        m
    }

    /// The twist of a 4×4 `ξ^`.
    fn twist_vee(m: &nalgebra::Matrix4<f64>) -> Vector6<f64> {
        let phi = vee(&m.fixed_view::<3, 3>(0, 0).into_owned());
        twist(&Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), &phi)
    }

    fn unit(v: Vector3<f64>) -> Vector3<f64> {
        v / v.norm()
    }

    /// Example rotation vectors: zero, tiny, ordinary, and within 1e-6 of π (all with angle < π).
    fn example_rotation_vectors() -> Vec<Vector3<f64>> {
        let axes = [
            Vector3::x(),
            Vector3::y(),
            Vector3::z(),
            unit(Vector3::new(1.0, -2.0, 0.5)),
            unit(Vector3::new(-0.3, 0.1, 0.9)),
        ];
        let angles = [0.0, 1e-12, 1e-9, 1e-6, 1e-4, 0.0999, 0.1, 0.5, 1.0, 2.0, 3.0, PI - 1e-6, PI - 1e-9];
        let mut out = Vec::new();
        for axis in &axes {
            for &angle in &angles {
                out.push(axis * angle);
            }
        }
        out
    }

    fn example_translations() -> Vec<Vector3<f64>> {
        vec![
            Vector3::zeros(),
            Vector3::new(1e-9, 0.0, 0.0),
            Vector3::new(0.3, -1.2, 2.0),
            Vector3::new(-40.0, 12.0, -3.0),
        ]
    }

    fn example_twists() -> Vec<Vector6<f64>> {
        let mut out = Vec::new();
        for phi in example_rotation_vectors() {
            for rho in example_translations() {
                out.push(twist(&rho, &phi));
            }
        }
        out
    }

    fn axis() -> impl Strategy<Value = Vector3<f64>> {
        prop::array::uniform3(-1.0..1.0f64)
            .prop_map(Vector3::from)
            .prop_filter("axis too short", |v| v.norm() > 0.1)
            .prop_map(unit)
    }

    /// A rotation vector whose angle is ordinary, tiny (1e-9..1e-6) or within 1e-6 below π.
    fn rotation_vector() -> impl Strategy<Value = Vector3<f64>> {
        let angle = prop_oneof![0.0..PI, 1e-9..1e-6f64, (PI - 1e-6)..PI];
        (axis(), angle).prop_map(|(a, theta)| a * theta)
    }

    fn translation() -> impl Strategy<Value = Vector3<f64>> {
        prop::array::uniform3(-20.0..20.0f64).prop_map(Vector3::from)
    }

    fn twist_strategy() -> impl Strategy<Value = Vector6<f64>> {
        (translation(), rotation_vector()).prop_map(|(rho, phi)| twist(&rho, &phi))
    }

    fn isometry() -> impl Strategy<Value = Isometry3<f64>> {
        (translation(), rotation_vector())
            .prop_map(|(t, phi)| Isometry3::from_parts(Translation3::from(t), so3_exp(&phi)))
    }

    fn check_so3_exp_log(phi: &Vector3<f64>) {
        let q = so3_exp(phi);
        assert!((q.norm() - 1.0).abs() < 1e-15, "exp({phi:?}) not unit: {}", q.norm());
        let back = so3_log(&q);
        assert!((back - phi).norm() < 1e-14 * (1.0 + phi.norm()), "log(exp({phi:?})) = {back:?}");
        let again = so3_exp(&back);
        assert!(rotation_distance_rad(&q, &again) < 4e-15, "exp(log) moved {phi:?}");
        let inv = so3_log(&q.inverse());
        assert!((inv + back).norm() < 1e-15 * (1.0 + phi.norm()), "log(q⁻¹) ≠ −log(q) for {phi:?}");
    }

    fn check_se3_exp_log(xi: &Vector6<f64>) {
        let g = se3_exp(xi);
        let back = se3_log(&g);
        let tol = 1e-13 * (1.0 + xi.norm());
        assert!((back - xi).norm() < tol, "log(exp({xi:?})) = {back:?}");
        assert!(isometry_distance(&g, &se3_exp(&back)) < 1e-14, "exp(log g) ≠ g for {xi:?}");
        let inv = se3_log(&g.inverse());
        assert!((inv + back).norm() < tol, "log(g⁻¹) ≠ −log(g) for {xi:?}: {inv:?}");
    }

    fn check_adjoint(g: &Isometry3<f64>, xi: &Vector6<f64>) {
        let conjugated = se3_log(&(g * se3_exp(xi) * g.inverse()));
        let by_adjoint = se3_adjoint(g) * xi;
        let tol = 1e-13 * (1.0 + g.translation.vector.norm()) * (1.0 + xi.norm());
        assert!((conjugated - by_adjoint).norm() < tol, "Ad(g)ξ = {by_adjoint:?}, log(g exp ξ g⁻¹) = {conjugated:?}");
        let direct = se3_adjoint_inverse_apply(g, xi);
        let via_matrix = se3_adjoint(&g.inverse()) * xi;
        assert!((direct - via_matrix).norm() < tol, "Ad(g⁻¹)ξ direct {direct:?} vs matrix {via_matrix:?}");
    }

    #[test]
    fn example_sets_are_not_empty() {
        assert!(!example_rotation_vectors().is_empty());
        assert!(!example_translations().is_empty());
        assert!(!example_twists().is_empty());
    }

    #[test]
    fn hat_and_vee_are_inverse_and_hat_is_the_cross_product() {
        let a = Vector3::new(0.3, -1.2, 2.5);
        let b = Vector3::new(-0.7, 0.4, 1.1);
        assert_eq!(vee(&hat(&a)), a);
        assert!((hat(&a) * b - a.cross(&b)).norm() < 1e-15);
        assert_eq!(hat(&a).transpose(), -hat(&a));
    }

    #[test]
    fn so3_exp_and_log_are_inverse_on_the_example_rotations() {
        let examples = example_rotation_vectors();
        assert!(!examples.is_empty());
        for phi in &examples {
            check_so3_exp_log(phi);
        }
    }

    #[test]
    fn so3_exp_agrees_with_nalgebra_on_the_example_rotations() {
        let examples = example_rotation_vectors();
        assert!(!examples.is_empty());
        for phi in &examples {
            let reference = UnitQuaternion::from_scaled_axis(*phi);
            assert!(rotation_distance_rad(&so3_exp(phi), &reference) < 1e-15, "{phi:?}");
        }
    }

    #[test]
    fn so3_log_of_the_identity_is_zero_and_of_a_half_turn_has_angle_pi() {
        assert_eq!(so3_log(&UnitQuaternion::identity()), Vector3::zeros());
        let half_turn = UnitQuaternion::new_unchecked(Quaternion::new(0.0, 0.0, 0.0, 1.0));
        assert!((so3_log(&half_turn) - Vector3::new(0.0, 0.0, PI)).norm() < 1e-15);
        let negated = UnitQuaternion::new_unchecked(Quaternion::new(-0.0, 0.0, 0.0, -1.0));
        assert!((so3_log(&negated).norm() - PI).abs() < 1e-15);
    }

    #[test]
    fn so3_log_takes_the_shortest_arc_past_pi() {
        let a = unit(Vector3::new(0.2, -0.5, 0.8));
        for theta in [PI + 1e-9, PI + 1e-6, 4.0, 2.0 * PI - 0.1] {
            let back = so3_log(&so3_exp(&(a * theta)));
            let expected = a * (theta - 2.0 * PI);
            assert!((back - expected).norm() < 1e-14, "θ = {theta}: {back:?} vs {expected:?}");
        }
    }

    #[test]
    fn so3_log_flips_the_sign_of_a_negative_scalar_part() {
        let q = so3_exp(&Vector3::new(0.4, 0.1, -0.2));
        let minus_q = UnitQuaternion::new_unchecked(-q.into_inner());
        assert!((so3_log(&q) - so3_log(&minus_q)).norm() < 1e-16);
    }

    #[test]
    fn left_jacobian_times_its_inverse_is_the_identity_on_the_example_rotations() {
        let examples = example_rotation_vectors();
        assert!(!examples.is_empty());
        for phi in &examples {
            let product = so3_left_jacobian(phi) * so3_left_jacobian_inverse(phi);
            assert!((product - Matrix3::identity()).norm() < 1e-14, "{phi:?}: {product}");
        }
    }

    #[test]
    fn left_jacobian_coefficients_are_continuous_across_the_taylor_threshold() {
        let below = JACOBIAN_TAYLOR_BELOW_RAD * (1.0 - 1e-12);
        let at = JACOBIAN_TAYLOR_BELOW_RAD;
        let (a0, b0) = left_jacobian_coefficients(below * below);
        let (a1, b1) = left_jacobian_coefficients(at * at);
        assert!((a0 - a1).abs() < 1e-15 && (b0 - b1).abs() < 1e-14, "{a0} {a1} {b0} {b1}");
        let (c0, c1) = (left_jacobian_inverse_coefficient(below * below), left_jacobian_inverse_coefficient(at * at));
        // The closed form of c cancels to ~1e-13 relative at θ = 0.1 (1 − x·cot x ≈ 8e-4); c is
        // multiplied by θ² = 1e-2 in J_l⁻¹, so the effect on the matrix stays ~1e-16.
        assert!((c0 - c1).abs() < 2e-13, "{c0} {c1}");
        let e0 = so3_exp(&Vector3::new(EXP_LOG_TAYLOR_BELOW_RAD * (1.0 - 1e-12), 0.0, 0.0));
        let e1 = so3_exp(&Vector3::new(EXP_LOG_TAYLOR_BELOW_RAD, 0.0, 0.0));
        assert!((e0.coords - e1.coords).norm() < 1e-15);
    }

    #[test]
    fn left_jacobian_inverse_at_pi_is_finite_with_coefficient_one_over_pi_squared() {
        let c = left_jacobian_inverse_coefficient(PI * PI);
        assert!((c - 1.0 / (PI * PI)).abs() < 1e-15, "{c}");
    }

    #[test]
    fn left_jacobian_maps_rotation_vector_increments_to_left_increments() {
        let examples = example_rotation_vectors();
        assert!(!examples.is_empty());
        let h = 1e-6;
        for phi in examples.iter().filter(|p| p.norm() < 3.0) {
            let jl = so3_left_jacobian(phi);
            for k in 0..3 {
                let mut e = Vector3::zeros();
                e[k] = h;
                // exp(φ + δ)·exp(φ)⁻¹ ≈ exp(J_l δ), by central differences.
                let plus = so3_log(&(so3_exp(&(phi + e)) * so3_exp(phi).inverse()));
                let minus = so3_log(&(so3_exp(&(phi - e)) * so3_exp(phi).inverse()));
                let numeric = (plus - minus) / (2.0 * h);
                assert!((numeric - jl.column(k)).norm() < 1e-8, "{phi:?} column {k}: {numeric:?}");
            }
        }
    }

    #[test]
    fn se3_exp_and_log_are_inverse_on_the_example_twists() {
        let examples = example_twists();
        assert!(!examples.is_empty());
        for xi in &examples {
            check_se3_exp_log(xi);
        }
    }

    #[test]
    fn se3_exp_is_the_matrix_exponential_of_the_hat() {
        // Truncated power series of the 4×4 matrix, reference for moderate twists.
        for xi in [
            twist(&Vector3::new(0.3, -0.2, 1.0), &Vector3::new(0.5, 0.4, -0.8)),
            twist(&Vector3::new(2.0, 0.0, 0.0), &Vector3::new(0.0, 0.0, 1e-7)),
        ] {
            let x = twist_hat(&xi);
            let (mut term, mut sum) = (nalgebra::Matrix4::identity(), nalgebra::Matrix4::identity());
            for n in 1..40 {
                term = term * x / f64::from(n);
                sum += term;
            }
            let g = se3_exp(&xi).to_homogeneous();
            assert!((g - sum).norm() < 1e-14, "{xi:?}: {g} vs {sum}");
        }
    }

    #[test]
    fn adjoint_conjugates_twists_on_the_example_sets() {
        let twists = example_twists();
        let poses: Vec<Isometry3<f64>> = example_rotation_vectors()
            .iter()
            .zip(example_translations().iter().cycle())
            .map(|(phi, t)| Isometry3::from_parts(Translation3::from(*t), so3_exp(phi)))
            .collect();
        assert!(!twists.is_empty() && !poses.is_empty());
        for g in &poses {
            for xi in twists.iter().filter(|x| x.norm() < 1.0) {
                check_adjoint(g, xi);
            }
        }
    }

    #[test]
    fn small_adjoint_is_the_lie_bracket_of_the_hats() {
        let a = twist(&Vector3::new(0.3, -1.0, 0.2), &Vector3::new(0.7, 0.1, -0.4));
        let b = twist(&Vector3::new(-0.5, 0.6, 1.5), &Vector3::new(-0.2, 0.9, 0.3));
        let (ha, hb) = (twist_hat(&a), twist_hat(&b));
        let bracket = twist_vee(&(ha * hb - hb * ha));
        assert!((se3_ad(&a) * b - bracket).norm() < 1e-15);
        assert!((se3_bracket(&a, &b) - bracket).norm() < 1e-15);
    }

    #[test]
    fn adjoint_of_the_identity_is_the_identity_matrix() {
        assert_eq!(se3_adjoint(&Isometry3::identity()), Matrix6::identity());
    }

    #[test]
    fn interpolation_lerps_position_and_slerps_rotation_about_a_fixed_axis() {
        let a = Isometry3::from_parts(Translation3::new(1.0, 2.0, 3.0), so3_exp(&Vector3::new(0.0, 0.0, 0.2)));
        let b = Isometry3::from_parts(Translation3::new(3.0, 2.0, -1.0), so3_exp(&Vector3::new(0.0, 0.0, 1.0)));
        let m = interpolate(&a, &b, 0.25);
        assert!((m.translation.vector - Vector3::new(1.5, 2.0, 2.0)).norm() < 1e-15);
        assert!((so3_log(&m.rotation) - Vector3::new(0.0, 0.0, 0.4)).norm() < 1e-15);
    }

    #[test]
    fn interpolation_goes_the_short_way_across_the_antipodal_quaternion_sign() {
        // b's quaternion is stored with w < 0; the midpoint must still lie on the short arc.
        let a = Isometry3::identity();
        let qb = so3_exp(&Vector3::new(0.0, 0.0, 0.6));
        let b = Isometry3::from_parts(Translation3::identity(), UnitQuaternion::new_unchecked(-qb.into_inner()));
        let m = interpolate(&a, &b, 0.5);
        assert!((so3_log(&m.rotation) - Vector3::new(0.0, 0.0, 0.3)).norm() < 1e-15);
    }

    #[test]
    fn pose_and_isometry_conversions_round_trip() {
        for phi in example_rotation_vectors() {
            let g = Isometry3::from_parts(Translation3::new(0.5, -2.0, 7.0), so3_exp(&phi));
            let pose = pose_from_isometry(&g);
            assert!((pose.rotation - *g.rotation.to_rotation_matrix().matrix()).norm() < 1e-15);
            let back = isometry_from_pose(&pose);
            assert!(isometry_distance(&g, &back) < 1e-15, "{phi:?}");
            assert_eq!(back.translation.vector, g.translation.vector);
        }
    }

    proptest! {
        #[test]
        fn so3_log_inverts_exp_for_random_rotation_vectors(phi in rotation_vector()) {
            check_so3_exp_log(&phi);
        }

        #[test]
        fn se3_log_inverts_exp_for_random_twists(xi in twist_strategy()) {
            check_se3_exp_log(&xi);
        }

        #[test]
        fn se3_exp_inverts_log_for_random_poses(g in isometry()) {
            let back = se3_exp(&se3_log(&g));
            prop_assert!(isometry_distance(&g, &back) < 1e-14);
        }

        #[test]
        fn se3_log_of_the_inverse_is_minus_the_log_for_random_poses(g in isometry()) {
            let (lg, linv) = (se3_log(&g), se3_log(&g.inverse()));
            prop_assert!((lg + linv).norm() < 1e-13 * (1.0 + lg.norm()), "{lg:?} vs {linv:?}");
        }

        #[test]
        fn adjoint_conjugates_small_random_twists(g in isometry(), rho in prop::array::uniform3(-1.0..1.0f64), phi in prop::array::uniform3(-1.0..1.0f64)) {
            check_adjoint(&g, &twist(&Vector3::from(rho), &Vector3::from(phi)));
        }

        #[test]
        fn interpolation_returns_its_endpoints_for_random_poses(a in isometry(), b in isometry()) {
            let at0 = interpolate(&a, &b, 0.0);
            prop_assert_eq!(at0.translation.vector, a.translation.vector);
            prop_assert!(rotation_distance_rad(&at0.rotation, &a.rotation) < 4e-15);
            let at1 = interpolate(&a, &b, 1.0);
            prop_assert_eq!(at1.translation.vector, b.translation.vector);
            prop_assert!(rotation_distance_rad(&at1.rotation, &b.rotation) < 1e-14);
        }

        #[test]
        fn interpolated_rotation_moves_at_a_constant_rate_along_the_shortest_arc(a in isometry(), b in isometry(), s in 0.0..1.0f64) {
            let total = rotation_distance_rad(&a.rotation, &b.rotation);
            prop_assert!(total <= PI + 1e-15);
            let m = interpolate(&a, &b, s);
            let from_a = rotation_distance_rad(&a.rotation, &m.rotation);
            let to_b = rotation_distance_rad(&m.rotation, &b.rotation);
            prop_assert!((from_a - s * total).abs() < 1e-12 && (to_b - (1.0 - s) * total).abs() < 1e-12);
        }
    }
}

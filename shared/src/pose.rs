//! Rigid poses `world_from_body = (R, p)` as a rotation matrix and a translation.
//!
//! Poses are kept as matrices, not quaternions, on purpose: evo (the reference every SLAM paper
//! quotes) builds a 4×4 matrix from each file row and does all its arithmetic on those matrices,
//! including KITTI rows whose 3×3 block is orthonormal only to about 1e-7. Reproducing its numbers
//! to 1e-9 relative needs the same representation and the same conversions:
//!
//! * quaternion → matrix: `q ← q·√(2/|q|²)`, then the outer-product formula of
//!   `transformations.quaternion_matrix` (Gohlke), which also normalizes;
//! * matrix → rotation angle: the polar factor when the matrix is not orthogonal to 1e-12, then
//!   Shepperd's largest-pivot quaternion, normalized, then
//!   `θ = 2·atan2(‖q_xyz‖, |q_w|)` (what `scipy.spatial.transform.Rotation.from_matrix(...).magnitude()` computes).

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

/// A rigid transform `world_from_body`: `point_in_world = rotation · point_in_body + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rotation block `R` (orthonormal up to the precision of the source).
    pub rotation: Matrix3<f64>,
    /// Translation `p`, metres.
    pub translation: Vector3<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Pose = Pose {
        rotation: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        translation: Vector3::new(0.0, 0.0, 0.0),
    };

    /// Builds a pose from a rotation block and a translation.
    pub fn new(rotation: Matrix3<f64>, translation: Vector3<f64>) -> Self {
        Self { rotation, translation }
    }

    /// Builds a pose from a translation and a quaternion `(x, y, z, w)` of any non-zero norm.
    ///
    /// The quaternion is normalized exactly as evo does (see the module doc); the caller checks the
    /// norm beforehand (METRICS.md section 0: below 1e-6 is an error).
    pub fn from_translation_quaternion(translation: Vector3<f64>, q_xyzw: [f64; 4]) -> Self {
        let [x, y, z, w] = q_xyzw;
        let n = w * w + x * x + y * y + z * z;
        let s = (2.0 / n).sqrt();
        let (w, x, y, z) = (w * s, x * s, y * s, z * s);
        // Outer product entries q_a·q_b of the rescaled quaternion (w first, as transformations.py).
        let rotation = Matrix3::new(
            1.0 - y * y - z * z,
            x * y - z * w,
            x * z + y * w,
            x * y + z * w,
            1.0 - x * x - z * z,
            y * z - x * w,
            x * z - y * w,
            y * z + x * w,
            1.0 - x * x - y * y,
        );
        Self { rotation, translation }
    }

    /// Builds a pose from a unit quaternion (exact, for synthetic and interpolated poses).
    pub fn from_unit_quaternion(translation: Vector3<f64>, q: &UnitQuaternion<f64>) -> Self {
        Self { rotation: *q.to_rotation_matrix().matrix(), translation }
    }

    /// The inverse, with `Rᵀ` as the inverse rotation (evo's `se3_inverse`).
    #[inline]
    pub fn inverse(&self) -> Pose {
        let rt = self.rotation.transpose();
        Pose { rotation: rt, translation: -(rt * self.translation) }
    }

    /// Composition `self · other`.
    #[inline]
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// The relative transform `self⁻¹ · other` (evo's `relative_se3`).
    #[inline]
    pub fn between(&self, other: &Pose) -> Pose {
        self.inverse().compose(other)
    }

    /// The rotation as a unit quaternion (Shepperd's method, normalized; see [`matrix_to_quaternion`]).
    pub fn unit_quaternion(&self) -> UnitQuaternion<f64> {
        matrix_to_quaternion(&self.rotation)
    }

    /// Rotation angle of the rotation block in radians, in `[0, π]`.
    #[inline]
    pub fn rotation_angle_rad(&self) -> f64 {
        rotation_angle_rad(&self.rotation)
    }
}

/// Whether `M Mᵀ` is the identity within scipy's test (`isclose(MMᵀ, I, atol=1e-12)`, whose
/// default `rtol = 1e-5` applies to the diagonal).
fn is_orthogonal(m: &Matrix3<f64>) -> bool {
    let g = m * m.transpose();
    (0..3).all(|i| {
        (0..3).all(|j| {
            let target = if i == j { 1.0 } else { 0.0 };
            (g[(i, j)] - target).abs() <= 1e-12 + 1e-5 * target
        })
    })
}

/// Converts a (nearly) orthonormal matrix to a unit quaternion exactly as
/// `scipy.spatial.transform.Rotation.from_matrix` (scipy 1.17, used by evo) does: a matrix that
/// fails the orthogonality test is first replaced by its polar factor `U Vᵀ` (SVD); then
/// Shepperd's largest-pivot rule, normalized.
pub fn matrix_to_quaternion(m: &Matrix3<f64>) -> UnitQuaternion<f64> {
    if !is_orthogonal(m) {
        let svd = m.svd(true, true);
        if let (Some(u), Some(v_t)) = (svd.u, svd.v_t) {
            return shepperd(&(u * v_t));
        }
    }
    shepperd(m)
}

fn shepperd(m: &Matrix3<f64>) -> UnitQuaternion<f64> {
    let trace = m[(0, 0)] + m[(1, 1)] + m[(2, 2)];
    // argmax over [m00, m11, m22, trace]; the first maximum wins, as numpy's argmax.
    let decision = [m[(0, 0)], m[(1, 1)], m[(2, 2)], trace];
    let mut choice = 0;
    for (i, &v) in decision.iter().enumerate().skip(1) {
        if v > decision[choice] {
            choice = i;
        }
    }
    let mut q = [0.0f64; 4]; // x, y, z, w
    if choice != 3 {
        let i = choice;
        let j = (i + 1) % 3;
        let k = (j + 1) % 3;
        q[i] = 1.0 - trace + 2.0 * m[(i, i)];
        q[j] = m[(j, i)] + m[(i, j)];
        q[k] = m[(k, i)] + m[(i, k)];
        q[3] = m[(k, j)] - m[(j, k)];
    } else {
        q[0] = m[(2, 1)] - m[(1, 2)];
        q[1] = m[(0, 2)] - m[(2, 0)];
        q[2] = m[(1, 0)] - m[(0, 1)];
        q[3] = 1.0 + trace;
    }
    UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]))
}

/// Rotation angle of a (nearly) orthonormal matrix in radians, in `[0, π]`, computed stably from
/// the Shepperd quaternion: `θ = 2·atan2(‖q_xyz‖, |q_w|)`.
pub fn rotation_angle_rad(m: &Matrix3<f64>) -> f64 {
    let q = matrix_to_quaternion(m);
    let v = q.imag().norm();
    2.0 * v.atan2(q.w.abs())
}

//! Trajectory alignment (METRICS.md section 2) from sufficient statistics.
//!
//! Umeyama (1991) on matched positions, `x` = estimate, `y` = reference:
//! `Σxy = (1/n)Σ(yᵢ−μy)(xᵢ−μx)ᵀ = U D Vᵀ`, `S = diag(1,1,−1)` if `det U · det V < 0` else `I`,
//! `R = U S Vᵀ`, `c = tr(DS)/σx²`, `t = μy − c R μx` (evo's `geometry.umeyama_alignment`).
//!
//! Every input is a sum over pairs, kept in [`UmeyamaSums`] in O(1) memory: the batch evaluator
//! and the stream push the same pairs into the same sums. The sums are taken about the first pair
//! (shifted data), so that large offsets such as UTM coordinates do not cancel catastrophically.
//! The aligned sum of squared translation errors follows from the same sums:
//! SE(3): `n(σy² + σx² − 2 tr(DS))`, Sim(3): `n(σy² − tr(DS)²/σx²)`.

use nalgebra::{Matrix3, Rotation3, Vector3};
use posegauge_shared::Pose;
use serde::Serialize;

/// Alignment of the estimate to the reference (`--align`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlignMethod {
    /// Identity.
    None,
    /// `G = Q₀ P₀⁻¹` from the first matched pair (evo `--align_origin`).
    Origin,
    /// Umeyama, rotation and translation (evo `-a`).
    Se3,
    /// Umeyama with scale (evo `-as`).
    Sim3,
    /// Scale only (evo `-s`).
    Scale,
    /// Translation and yaw about world z (rpg_trajectory_evaluation `posyaw`).
    Posyaw,
}

impl AlignMethod {
    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            AlignMethod::None => "none",
            AlignMethod::Origin => "origin",
            AlignMethod::Se3 => "se3",
            AlignMethod::Sim3 => "sim3",
            AlignMethod::Scale => "scale",
            AlignMethod::Posyaw => "posyaw",
        }
    }
}

/// A similarity transform `y = scale · R x + t` applied to estimate poses (`G · P`, the scale
/// applied to the estimate's translation first, as evo's `scale()` then `transform()`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Alignment {
    /// Method that produced it.
    pub method: AlignMethod,
    /// Scale factor (1 unless sim3 or scale).
    pub scale: f64,
    /// Rotation, row-major.
    #[serde(serialize_with = "serialize_matrix", deserialize_with = "deserialize_matrix")]
    pub rotation: Matrix3<f64>,
    /// Translation.
    #[serde(serialize_with = "serialize_vector", deserialize_with = "deserialize_vector")]
    pub translation: Vector3<f64>,
    /// Pairs the alignment was fitted on.
    pub fitted_pairs: u64,
}

fn serialize_matrix<S: serde::Serializer>(m: &Matrix3<f64>, s: S) -> Result<S::Ok, S::Error> {
    let rows: [[f64; 3]; 3] =
        [[m[(0, 0)], m[(0, 1)], m[(0, 2)]], [m[(1, 0)], m[(1, 1)], m[(1, 2)]], [m[(2, 0)], m[(2, 1)], m[(2, 2)]]];
    rows.serialize(s)
}

fn serialize_vector<S: serde::Serializer>(v: &Vector3<f64>, s: S) -> Result<S::Ok, S::Error> {
    [v.x, v.y, v.z].serialize(s)
}

/// The inverse of [`serialize_matrix`]: three rows of three.
fn deserialize_matrix<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Matrix3<f64>, D::Error> {
    let rows = <[[f64; 3]; 3] as serde::Deserialize>::deserialize(d)?;
    Ok(Matrix3::from_fn(|i, j| rows[i][j]))
}

/// The inverse of [`serialize_vector`].
fn deserialize_vector<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vector3<f64>, D::Error> {
    let [x, y, z] = <[f64; 3] as serde::Deserialize>::deserialize(d)?;
    Ok(Vector3::new(x, y, z))
}

impl Alignment {
    /// The identity alignment.
    pub fn identity(method: AlignMethod) -> Self {
        Self { method, scale: 1.0, rotation: Matrix3::identity(), translation: Vector3::zeros(), fitted_pairs: 0 }
    }

    /// Applies the alignment to an estimate pose.
    #[inline]
    pub fn apply(&self, p: &Pose) -> Pose {
        let scaled = p.translation * self.scale;
        Pose { rotation: self.rotation * p.rotation, translation: self.rotation * scaled + self.translation }
    }
}

/// Why an alignment cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AlignError {
    /// Too few pairs.
    #[error("{method} alignment needs at least {needed} matched pairs, got {got}")]
    TooFewPairs {
        /// Method name.
        method: &'static str,
        /// Pairs needed.
        needed: u64,
        /// Pairs available.
        got: u64,
    },
    /// Positions collinear or coincident.
    #[error(
        "{method} alignment is degenerate: the matched estimate positions are collinear or coincident (covariance rank < 2); use --align origin or none"
    )]
    Degenerate {
        /// Method name.
        method: &'static str,
    },
    /// The estimate does not move, so no scale can be fitted.
    #[error("{method} alignment needs an estimate that moves (all matched estimate positions are equal)")]
    NoSpread {
        /// Method name.
        method: &'static str,
    },
}

/// Sufficient statistics of matched positions for Umeyama alignment, updated in O(1) per pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UmeyamaSums {
    n: u64,
    origin_x: Vector3<f64>,
    origin_y: Vector3<f64>,
    sum_x: Vector3<f64>,
    sum_y: Vector3<f64>,
    sum_xx: f64,
    sum_yy: f64,
    sum_yx: Matrix3<f64>,
}

impl Default for UmeyamaSums {
    fn default() -> Self {
        Self {
            n: 0,
            origin_x: Vector3::zeros(),
            origin_y: Vector3::zeros(),
            sum_x: Vector3::zeros(),
            sum_y: Vector3::zeros(),
            sum_xx: 0.0,
            sum_yy: 0.0,
            sum_yx: Matrix3::zeros(),
        }
    }
}

/// Moments of the matched positions derived from [`UmeyamaSums`].
#[derive(Debug, Clone, Copy)]
struct Moments {
    n: f64,
    mean_x: Vector3<f64>,
    mean_y: Vector3<f64>,
    sigma_x2: f64,
    sigma_y2: f64,
    cov_yx: Matrix3<f64>,
}

/// The Umeyama solution together with the closed-form residual.
#[derive(Debug, Clone, Copy)]
pub struct UmeyamaSolution {
    /// The alignment.
    pub alignment: Alignment,
    /// Sum of squared translation errors after the alignment, from the sums alone.
    pub sse: f64,
}

impl UmeyamaSums {
    /// Adds a pair (estimate position `x`, reference position `y`).
    #[inline]
    pub fn push(&mut self, x: &Vector3<f64>, y: &Vector3<f64>) {
        if self.n == 0 {
            self.origin_x = *x;
            self.origin_y = *y;
        }
        let dx = x - self.origin_x;
        let dy = y - self.origin_y;
        self.n += 1;
        self.sum_x += dx;
        self.sum_y += dy;
        self.sum_xx += dx.norm_squared();
        self.sum_yy += dy.norm_squared();
        self.sum_yx += dy * dx.transpose();
    }

    /// Number of pairs pushed.
    pub fn count(&self) -> u64 {
        self.n
    }

    fn moments(&self) -> Moments {
        let n = self.n as f64;
        let mx = self.sum_x / n;
        let my = self.sum_y / n;
        Moments {
            n,
            mean_x: mx + self.origin_x,
            mean_y: my + self.origin_y,
            sigma_x2: (self.sum_xx / n - mx.norm_squared()).max(0.0),
            sigma_y2: (self.sum_yy / n - my.norm_squared()).max(0.0),
            cov_yx: self.sum_yx / n - my * mx.transpose(),
        }
    }

    /// Solves for the alignment `method` (`Se3`, `Sim3`, `Scale` or `Posyaw`).
    pub fn solve(&self, method: AlignMethod) -> Result<UmeyamaSolution, AlignError> {
        let name = method.name();
        let needed = match method {
            AlignMethod::None | AlignMethod::Origin => 1,
            _ => 3,
        };
        if self.n < needed {
            return Err(AlignError::TooFewPairs { method: name, needed, got: self.n });
        }
        let m = self.moments();
        if method == AlignMethod::Posyaw {
            return Ok(self.solve_posyaw(&m));
        }
        let svd = m.cov_yx.svd(true, true);
        let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
            return Err(AlignError::Degenerate { method: name });
        };
        let d = svd.singular_values;
        if d.iter().filter(|&&s| s > f64::EPSILON).count() < 2 {
            return Err(AlignError::Degenerate { method: name });
        }
        // S flips the direction of the smallest singular value.
        let smallest = (0..3).min_by(|&a, &b| d[a].total_cmp(&d[b])).unwrap_or(2);
        let mut s = Vector3::new(1.0, 1.0, 1.0);
        if u.determinant() * v_t.determinant() < 0.0 {
            s[smallest] = -1.0;
        }
        let rotation = u * Matrix3::from_diagonal(&s) * v_t;
        let tr_ds = d.dot(&s);
        let with_scale = matches!(method, AlignMethod::Sim3 | AlignMethod::Scale);
        if with_scale && m.sigma_x2 <= 0.0 {
            return Err(AlignError::NoSpread { method: name });
        }
        let scale = if with_scale { tr_ds / m.sigma_x2 } else { 1.0 };
        let (rotation, translation) = if method == AlignMethod::Scale {
            (Matrix3::identity(), Vector3::zeros())
        } else {
            (rotation, m.mean_y - scale * (rotation * m.mean_x))
        };
        let alignment = Alignment { method, scale, rotation, translation, fitted_pairs: self.n };
        let sse = match method {
            AlignMethod::Sim3 => m.n * (m.sigma_y2 - tr_ds * tr_ds / m.sigma_x2),
            AlignMethod::Se3 => m.n * (m.sigma_y2 + m.sigma_x2 - 2.0 * tr_ds),
            _ => self.sse_under(&alignment, &m),
        };
        Ok(UmeyamaSolution { alignment, sse: sse.max(0.0) })
    }

    fn solve_posyaw(&self, m: &Moments) -> UmeyamaSolution {
        // C = Σ (yᵢ−μy)(xᵢ−μx)ᵀ up to the factor n, which atan2 ignores.
        let c = &m.cov_yx;
        let theta = (c[(1, 0)] - c[(0, 1)]).atan2(c[(0, 0)] + c[(1, 1)]);
        let rotation = *Rotation3::from_axis_angle(&Vector3::z_axis(), theta).matrix();
        let alignment = Alignment {
            method: AlignMethod::Posyaw,
            scale: 1.0,
            rotation,
            translation: m.mean_y - rotation * m.mean_x,
            fitted_pairs: self.n,
        };
        let sse = self.sse_under(&alignment, m);
        UmeyamaSolution { alignment, sse: sse.max(0.0) }
    }

    /// `Σ‖yᵢ − (c R xᵢ + t)‖²` for any similarity, from the moments:
    /// `n(σy² + c²σx² − 2c tr(R Σxyᵀ)) + n‖μy − c R μx − t‖²`.
    fn sse_under(&self, a: &Alignment, m: &Moments) -> f64 {
        let c = a.scale;
        let cross = (a.rotation.transpose() * m.cov_yx).trace();
        let bias = m.mean_y - c * (a.rotation * m.mean_x) - a.translation;
        m.n * (m.sigma_y2 + c * c * m.sigma_x2 - 2.0 * c * cross) + m.n * bias.norm_squared()
    }

    /// The aligned SSE for an alignment that was not fitted by Umeyama (none, origin).
    pub fn sse_for(&self, a: &Alignment) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        self.sse_under(a, &self.moments()).max(0.0)
    }
}

/// The origin alignment `G = Q₀ P₀⁻¹` from the first matched pair.
pub fn origin_alignment(first_est: &Pose, first_ref: &Pose) -> Alignment {
    let g = first_ref.compose(&first_est.inverse());
    Alignment {
        method: AlignMethod::Origin,
        scale: 1.0,
        rotation: g.rotation,
        translation: g.translation,
        fitted_pairs: 1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn points() -> Vec<Vector3<f64>> {
        (0..50)
            .map(|i| {
                let t = i as f64 * 0.1;
                Vector3::new(t.cos() * 3.0, (1.3 * t).sin() * 2.0, 0.2 * t)
            })
            .collect()
    }

    #[test]
    fn umeyama_recovers_a_known_similarity_with_zero_residual() {
        let r = *UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1).to_rotation_matrix().matrix();
        let t = Vector3::new(4.6e5, 5.4e6, 12.0);
        let c = 2.5;
        let mut sums = UmeyamaSums::default();
        for x in points() {
            sums.push(&x, &(c * (r * x) + t));
        }
        let sol = sums.solve(AlignMethod::Sim3).unwrap();
        assert!((sol.alignment.scale - c).abs() < 1e-9);
        assert!((sol.alignment.rotation - r).norm() < 1e-9);
        assert!((sol.alignment.translation - t).norm() < 1e-6);
        assert!(sol.sse < 1e-9, "sse {}", sol.sse);
    }

    #[test]
    fn closed_form_residual_equals_the_residual_of_the_applied_alignment() {
        let r = *UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3).to_rotation_matrix().matrix();
        let mut sums = UmeyamaSums::default();
        let pts = points();
        let noisy: Vec<_> = pts
            .iter()
            .enumerate()
            .map(|(i, x)| {
                r * x + Vector3::new(1.0, 2.0, 3.0) + Vector3::new((i as f64).sin(), (i as f64 * 0.7).cos(), 0.3) * 0.05
            })
            .collect();
        for (x, y) in pts.iter().zip(&noisy) {
            sums.push(x, y);
        }
        for method in [AlignMethod::Se3, AlignMethod::Sim3, AlignMethod::Posyaw, AlignMethod::Scale] {
            let sol = sums.solve(method).unwrap();
            let a = sol.alignment;
            let direct: f64 = pts
                .iter()
                .zip(&noisy)
                .map(|(x, y)| (y - a.apply(&Pose::new(Matrix3::identity(), *x)).translation).norm_squared())
                .sum();
            assert!((sol.sse - direct).abs() <= 1e-9 * direct, "{method:?}: {} vs {direct}", sol.sse);
        }
    }

    #[test]
    fn collinear_positions_are_a_clear_error_not_nan() {
        let mut sums = UmeyamaSums::default();
        for i in 0..10 {
            let x = Vector3::new(i as f64, 0.0, 0.0);
            sums.push(&x, &x);
        }
        assert_eq!(sums.solve(AlignMethod::Se3).unwrap_err(), AlignError::Degenerate { method: "se3" });
        let mut two = UmeyamaSums::default();
        two.push(&Vector3::zeros(), &Vector3::zeros());
        assert!(matches!(two.solve(AlignMethod::Sim3), Err(AlignError::TooFewPairs { got: 1, .. })));
    }
}

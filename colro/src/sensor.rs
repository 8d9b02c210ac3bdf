//! The on-board position sensor, paper eq. (1) and Fig. 2:
//! `z = H_pos χ + w`, `w ~ N(0, R(s, χ))`.
//!
//! The error ellipse is aligned with the line of sight from the sensor `s`
//! to the target position `p`. With `r = max(r0, |p − s|)` and bearing
//! `θ = atan2(p_y − s_y, p_x − s_x)`,
//! `R = Rot(θ)·diag(σr², σc²)·Rot(θ)ᵀ`, `σr = ηr·r` along the range and
//! `σc = σθ·r` across it. The paper assumes the angular uncertainty is the
//! better one (`σθ < ηr`, so the ellipse is long along the line of sight);
//! the floor `r0` stops `R` collapsing to zero when a UAV flies over the
//! target, which would make a single measurement infinitely informative.

use crate::linalg::{Mat2, Vec2};
use crate::rng::{Stream, standard_normal};

/// Below this separation (m) the bearing is undefined and taken as 0.
const COINCIDENT: f64 = 1e-9;

/// Parameters of the range/bearing-shaped position-measurement noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorModel {
    /// Range standard deviation per metre of range, `σr = ηr·r` (1).
    pub eta_r: f64,
    /// Bearing standard deviation (rad); cross-range `σc = σθ·r` (m).
    pub sigma_theta: f64,
    /// Range floor `r0` (m) used in both standard deviations.
    pub r0: f64,
    /// Optional sensing range (m); `None` means unlimited.
    pub max_range: Option<f64>,
}

impl Default for SensorModel {
    /// DESIGN.md defaults: `ηr = 0.10`, `σθ = 0.01π rad`, `r0 = 10 m`.
    fn default() -> Self {
        SensorModel {
            eta_r: 0.10,
            sigma_theta: 0.01 * std::f64::consts::PI,
            r0: 10.0,
            max_range: None,
        }
    }
}

impl SensorModel {
    /// Line-of-sight unit vector `(cos θ, sin θ)` and the floored range
    /// `r`. The cosine and sine come from `d/|d|` directly: the same values
    /// as `atan2` followed by `cos`/`sin`, without the trigonometry (this is
    /// evaluated inside the planner's horizon loop).
    fn geometry(&self, sensor: Vec2, target: Vec2) -> (Vec2, f64) {
        let d = target - sensor;
        let dist = d.norm();
        let u = if dist <= COINCIDENT {
            Vec2::new(1.0, 0.0)
        } else {
            d / dist
        };
        (u, self.r0.max(dist))
    }

    /// Measurement covariance `R(sensor, target)` of eq. (1), exactly
    /// symmetric. Positive definite whenever `eta_r`, `sigma_theta` and
    /// `max(r0, distance)` are positive.
    pub fn covariance(&self, sensor: Vec2, target: Vec2) -> Mat2 {
        let (u, r) = self.geometry(sensor, target);
        let (c, s) = (u.x, u.y);
        let vr = (self.eta_r * r).powi(2);
        let vc = (self.sigma_theta * r).powi(2);
        // Rot(θ) diag(vr, vc) Rot(θ)ᵀ written out; the off-diagonal is
        // computed once and mirrored so R is symmetric bit for bit.
        let off = c * s * (vr - vc);
        Mat2::new(c * c * vr + s * s * vc, off, off, s * s * vr + c * c * vc)
    }

    /// Whether the target is inside the sensing range (always with `None`).
    pub fn in_range(&self, sensor: Vec2, target: Vec2) -> bool {
        match self.max_range {
            None => true,
            Some(m) => (target - sensor).norm() <= m,
        }
    }

    /// A noisy position measurement `target + w`, `w ~ N(0, R)`. Exactly two
    /// standard normals are drawn, along the range axis and then across it,
    /// so every measurement advances the stream by the same amount.
    pub fn sample(&self, sensor: Vec2, target: Vec2, rng: &mut Stream) -> Vec2 {
        let (u, r) = self.geometry(sensor, target);
        let along = self.eta_r * r * standard_normal(rng);
        let across = self.sigma_theta * r * standard_normal(rng);
        let perp = Vec2::new(-u.y, u.x);
        target + u * along + perp * across
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    fn positions() -> Vec<(Vec2, Vec2)> {
        let mut out = vec![
            (Vec2::new(3.0, -2.0), Vec2::new(3.0, -2.0)),
            (Vec2::zeros(), Vec2::new(1e-12, 0.0)),
            (Vec2::zeros(), Vec2::new(5.0, 0.0)),
        ];
        for k in 0..24 {
            let ang = k as f64 * 0.37;
            let dist = [0.5, 12.0, 100.0, 750.0][k % 4];
            let s = Vec2::new(-40.0 + k as f64, 17.0);
            out.push((s, s + dist * Vec2::new(ang.cos(), ang.sin())));
        }
        out
    }

    #[test]
    fn covariance_is_spd_with_line_of_sight_axes() {
        let m = SensorModel::default();
        for (s, t) in positions() {
            let r = m.covariance(s, t);
            assert_eq!(r[(0, 1)], r[(1, 0)]);
            assert!(r.cholesky().is_some() && r.determinant() > 0.0, "{s} {t}");
            let d = t - s;
            let dist = d.norm();
            let rr = m.r0.max(dist);
            let (vr, vc) = ((m.eta_r * rr).powi(2), (m.sigma_theta * rr).powi(2));
            let u = if dist <= COINCIDENT {
                Vec2::new(1.0, 0.0)
            } else {
                d / dist
            };
            let perp = Vec2::new(-u.y, u.x);
            // R u = σr² u and R u⊥ = σc² u⊥: the eigenpairs of Fig. 2.
            assert!((r * u - vr * u).norm() <= 1e-12 * vr);
            assert!((r * perp - vc * perp).norm() <= 1e-12 * vr);
            // Cross-range is the better axis: 0.0314 < 0.1.
            assert!(vc < vr);
        }
    }

    #[test]
    fn covariance_grows_with_distance_beyond_r0() {
        let m = SensorModel::default();
        let s = Vec2::new(2.0, 1.0);
        let dir = Vec2::new(0.6, 0.8);
        let eig = |dist: f64| {
            let r = m.covariance(s, s + dist * dir);
            let e = r.symmetric_eigen().eigenvalues;
            (r.trace(), e.min(), e.max())
        };
        // Constant inside the floor r0 = 10 m.
        let inside = eig(3.0);
        for dist in [0.0, 1.0, 5.0, 9.99, 10.0] {
            let e = eig(dist);
            assert!((e.0 - inside.0).abs() <= 1e-12 * inside.0, "{dist}");
            assert!((e.1 - inside.1).abs() <= 1e-12 * inside.0);
            assert!((e.2 - inside.2).abs() <= 1e-12 * inside.0);
        }
        // Strictly increasing beyond it.
        let mut prev = eig(10.0);
        for k in 1..50 {
            let e = eig(10.0 + 10.0 * k as f64);
            assert!(e.0 > prev.0 && e.1 > prev.1 && e.2 > prev.2, "{k}");
            prev = e;
        }
    }

    #[test]
    fn sample_covariance_matches_r() {
        let m = SensorModel::default();
        let s = Vec2::new(-30.0, 20.0);
        let t = Vec2::new(120.0, 140.0);
        let r = m.covariance(s, t);
        let n = 20_000;
        let mut rng = stream(11, "sensor-test", 0);
        let mut mean = Vec2::zeros();
        let mut acc = Mat2::zeros();
        for _ in 0..n {
            let w = m.sample(s, t, &mut rng) - t;
            mean += w;
            acc += w * w.transpose();
        }
        let nf = n as f64;
        mean /= nf;
        acc /= nf;
        // For Gaussian w the moment estimate of R_ij has standard error
        // sqrt((R_ii R_jj + R_ij²)/n) (Isserlis); the sample mean component
        // i has standard error sqrt(R_ii/n). Allow 5 standard errors each,
        // about a 1-in-1.7-million two-sided false alarm per entry.
        for i in 0..2 {
            let se_m = (r[(i, i)] / nf).sqrt();
            assert!(mean[i].abs() < 5.0 * se_m, "mean {i}: {}", mean[i]);
            for j in 0..2 {
                let se = ((r[(i, i)] * r[(j, j)] + r[(i, j)].powi(2)) / nf).sqrt();
                let err = (acc[(i, j)] - r[(i, j)]).abs();
                assert!(
                    err < 5.0 * se,
                    "R({i},{j}) {} vs {}",
                    acc[(i, j)],
                    r[(i, j)]
                );
            }
        }
    }

    #[test]
    fn sample_draws_two_normals_and_respects_range() {
        let m = SensorModel {
            max_range: Some(50.0),
            ..SensorModel::default()
        };
        let s = Vec2::zeros();
        assert!(m.in_range(s, Vec2::new(30.0, 40.0)));
        assert!(!m.in_range(s, Vec2::new(30.0, 40.1)));
        assert!(SensorModel::default().in_range(s, Vec2::new(1e9, 0.0)));
        let mut a = stream(2, "sensor-test", 1);
        let mut b = stream(2, "sensor-test", 1);
        m.sample(s, Vec2::new(10.0, 0.0), &mut a);
        standard_normal(&mut b);
        standard_normal(&mut b);
        assert_eq!(standard_normal(&mut a), standard_normal(&mut b));
    }
}

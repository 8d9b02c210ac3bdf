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
//!
//! The noise covariance depends on the true target position, which no UAV
//! knows. What a filter fuses a fix with ([`SensorModel::fusion_covariance`],
//! chosen by `sensor.fusion-r`) is either `R` at the predicted mean, or its
//! expectation over the predicted position `p ~ N(p̂, P_pos)`. The second is
//! what the linear minimum-mean-square-error update needs: with
//! `E[w | p] = 0` and `Cov(w | p) = R(s, p)`, the noise is uncorrelated with
//! the state and `Cov(w) = E[R(s, p)]`. The two agree far from the target;
//! within a few metres of it the bearing of the mean is not the true
//! bearing, and `R` at the mean — long along a wrong line of sight — makes
//! the filter overconfident (filter.rs's close-sensor NEES test).

use crate::linalg::{Mat2, Vec2};
use crate::rng::{Stream, standard_normal};

/// Below this separation (m) the bearing is undefined and taken as 0.
const COINCIDENT: f64 = 1e-9;

/// Which `R` a fix is fused with (`sensor.fusion-r`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FusionR {
    /// `E[R(s, p)]` over the predicted position distribution (default).
    #[default]
    Expected,
    /// `R(s, p̂)` at the predicted mean.
    Mean,
}

/// A prior's position spread prepared for [`SensorModel::fused_r`]: the
/// four cubature offsets (each used with both signs), or `None` for R at
/// the predicted mean.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Spread {
    offsets: Option<[Vec2; 4]>,
}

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
    /// The `R` a fix is fused with.
    pub fusion_r: FusionR,
    /// Detection probability at range 0.
    pub detection_probability: f64,
    /// Range (m) at which the detection probability is half of
    /// `detection_probability`; `None`: the same at every range.
    pub detection_half_range: Option<f64>,
}

impl Default for SensorModel {
    /// The design's defaults (docs/model.md, "Sensor"): `ηr = 0.10`, `σθ = 0.01π rad`, `r0 = 10 m`;
    /// fixes fused with the expected `R`.
    fn default() -> Self {
        SensorModel {
            eta_r: 0.10,
            sigma_theta: 0.01 * std::f64::consts::PI,
            r0: 10.0,
            max_range: None,
            fusion_r: FusionR::Expected,
            detection_probability: 1.0,
            detection_half_range: None,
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

    /// The covariance a fix from `sensor` is fused with, given the
    /// predicted target position `mean` and its covariance `spread` (the
    /// position block of the prior). [`FusionR::Mean`]: `R(sensor, mean)`.
    /// [`FusionR::Expected`]: `E[R(sensor, p)]`, `p ~ N(mean, spread)`, by
    /// an eight-point cubature rule, weights ⅛: `mean ± √2·√S e_i` and
    /// `mean ± √S (e_1 ± e_2)`, `√S` the symmetric square root of `spread`
    /// (two four-point spherical rules, 45° apart in the whitened frame).
    /// Beyond the floor `R` is a quadratic in `p − sensor` —
    /// `σθ²|d|² I + (ηr² − σθ²) d dᵀ` — and the rule, exact to degree 3,
    /// gives its expectation exactly: `R(mean)` plus
    /// `σθ² tr(spread) I + (ηr² − σθ²) spread`. Inside the floor only the
    /// bearing varies, and the rule averages eight bearings. A weighted sum
    /// of symmetric positive definite matrices with positive weights:
    /// positive definite, and symmetric by construction (one off-diagonal
    /// value). A `spread` that is not positive definite (no usable prior)
    /// falls back to `R` at the mean.
    ///
    /// The same as [`SensorModel::spread`] then [`SensorModel::fused_r`];
    /// the planner prepares the spread once for all the fixes of a stage.
    pub fn fusion_covariance(&self, sensor: Vec2, mean: Vec2, spread: &Mat2) -> Mat2 {
        self.fused_r(sensor, mean, &self.spread(spread))
    }

    /// The part of [`SensorModel::fusion_covariance`] that depends on the
    /// prior alone: the cubature offsets of `spread`, or none — R at the
    /// mean — under [`FusionR::Mean`] or when `spread` is not positive
    /// definite.
    pub fn spread(&self, spread: &Mat2) -> Spread {
        if self.fusion_r == FusionR::Mean {
            return Spread::default();
        }
        // The symmetric square root of a 2×2 SPD S in closed form:
        // √S = (S + √det·I) / √(tr S + 2√det). Its columns keep the rule's
        // points symmetric about the ellipse's axes (a Cholesky factor's
        // skew them, and biases the off-diagonal of E[R] near the target).
        let det = spread.determinant();
        let (a, d, b) = (spread[(0, 0)], spread[(1, 1)], spread[(1, 0)]);
        if !(det > 0.0 && a > 0.0 && det.is_finite() && a.is_finite() && d.is_finite()) {
            return Spread::default();
        }
        let sd = det.sqrt();
        let k = 1.0 / (a + d + 2.0 * sd).sqrt();
        // Columns of √S, and their sum and difference over √2: eight
        // points on the √2-σ ellipse, 45° apart in the whitened frame.
        let (c1, c2) = (
            Vec2::new(k * (a + sd), k * b),
            Vec2::new(k * b, k * (d + sd)),
        );
        let r2 = std::f64::consts::SQRT_2;
        Spread {
            offsets: Some([c1 * r2, c2 * r2, c1 + c2, c1 - c2]),
        }
    }

    /// [`SensorModel::fusion_covariance`] with the spread prepared.
    pub fn fused_r(&self, sensor: Vec2, mean: Vec2, spread: &Spread) -> Mat2 {
        let Some(pts) = spread.offsets else {
            return self.covariance(sensor, mean);
        };
        // Per point, R = σθ²ρ I + (ηr² − σθ²)(ρ/|d|²) d dᵀ with
        // ρ = max(r0², |d|²): `covariance` without its square root (this
        // runs inside the planner's horizon loop, eight times per fix).
        let (vr, vc) = (self.eta_r * self.eta_r, self.sigma_theta * self.sigma_theta);
        let r02 = self.r0 * self.r0;
        let base = mean - sensor;
        let (mut iso, mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0, 0.0);
        for e in pts {
            for d in [base + e, base - e] {
                let d2 = d.norm_squared();
                let rho = r02.max(d2);
                iso += rho;
                if d2 <= COINCIDENT * COINCIDENT {
                    xx += rho; // bearing undefined: taken as +x, as `geometry`
                } else {
                    let w = rho / d2;
                    xx += w * d.x * d.x;
                    xy += w * d.x * d.y;
                    yy += w * d.y * d.y;
                }
            }
        }
        let (iso, g) = (vc * iso * 0.125, (vr - vc) * 0.125);
        Mat2::new(iso + g * xx, g * xy, g * xy, iso + g * yy)
    }

    /// The chance that a sensor at `sensor` detects a target at `target` at a
    /// step: 0 outside the sensing range, else `P_D · 2^−(r/r½)²` with `r`
    /// the range (`P_D` itself without a half range).
    pub fn detection_probability(&self, sensor: Vec2, target: Vec2) -> f64 {
        if !self.in_range(sensor, target) {
            return 0.0;
        }
        match self.detection_half_range {
            None => self.detection_probability,
            Some(h) => {
                let x = (target - sensor).norm() / h;
                self.detection_probability * (-x * x * std::f64::consts::LN_2).exp()
            }
        }
    }

    /// Whether every target in range is detected at every step.
    pub fn always_detects(&self) -> bool {
        self.detection_probability == 1.0 && self.detection_half_range.is_none()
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
    fn expected_r_is_exact_beyond_the_floor() {
        // Beyond r0, R(p) = σθ²|d|² I + (ηr² − σθ²) d dᵀ, d = p − s, so
        // E[R] = R(mean) + σθ² tr(S) I + (ηr² − σθ²) S for p ~ N(mean, S):
        // the cubature rule (exact to degree 3) must give it to round-off.
        let m = SensorModel::default();
        let (vr, vc) = (m.eta_r.powi(2), m.sigma_theta.powi(2));
        let spread = Mat2::new(9.0, 2.5, 2.5, 4.0);
        for (s, t) in positions() {
            if (t - s).norm() < m.r0 + 10.0 {
                continue; // every cubature point (≤ √(2·λmax) ≈ 4.5 m away) beyond r0
            }
            let e = m.fusion_covariance(s, t, &spread);
            let want =
                m.covariance(s, t) + Mat2::identity() * (vc * spread.trace()) + spread * (vr - vc);
            assert!(
                (e - want).norm() <= 1e-9 * want.norm(),
                "{s} {t}: {e} vs {want}"
            );
            assert_eq!(e[(0, 1)], e[(1, 0)]);
        }
    }

    #[test]
    fn expected_r_over_the_target_averages_the_bearing() {
        // Sensor right above the predicted mean, isotropic spread σ² I,
        // inside the floor: the eight cubature points lie along ±x, ±y and the diagonals,
        // so E[u uᵀ] = I/2 and E[R] = r0²·(ηr² + σθ²)/2 · I — isotropic,
        // where R at the mean (bearing undefined, taken as +x) is not.
        let m = SensorModel::default();
        let s = Vec2::new(4.0, -1.0);
        let e = m.fusion_covariance(s, s, &(Mat2::identity() * 2.0));
        let want = m.r0.powi(2) * (m.eta_r.powi(2) + m.sigma_theta.powi(2)) / 2.0;
        assert!((e - Mat2::identity() * want).norm() <= 1e-12 * want, "{e}");
        // "mean" is R at the mean whatever the spread.
        let mean = SensorModel {
            fusion_r: FusionR::Mean,
            ..m
        };
        for (s, t) in positions() {
            let spread = Mat2::new(9.0, 2.5, 2.5, 4.0);
            assert_eq!(mean.fusion_covariance(s, t, &spread), m.covariance(s, t));
        }
        // No usable spread (zero, or not positive definite): R at the mean.
        let t = Vec2::new(30.0, 5.0);
        for bad in [
            Mat2::zeros(),
            Mat2::new(1.0, 2.0, 2.0, 1.0),
            Mat2::new(f64::NAN, 0.0, 0.0, 1.0),
        ] {
            assert_eq!(m.fusion_covariance(s, t, &bad), m.covariance(s, t));
        }
    }

    #[test]
    fn expected_r_near_the_target_is_closer_to_the_expectation_than_r_at_the_mean() {
        // 3 m from the mean with a 1.5 m spread (inside the floor): compare
        // with a 200 000-sample estimate of E[R(s, p)] (its standard error is
        // far below the differences; printed).
        let m = SensorModel {
            r0: 50.0,
            ..SensorModel::default()
        };
        let (s, mean) = (Vec2::zeros(), Vec2::new(3.0, 0.0));
        let spread = Mat2::new(2.25, 0.5, 0.5, 1.5);
        let l = spread.cholesky().unwrap().l();
        let mut rng = stream(5, "sensor-test", 2);
        let n = 200_000;
        let mut acc = Mat2::zeros();
        for _ in 0..n {
            let e = Vec2::new(standard_normal(&mut rng), standard_normal(&mut rng));
            acc += m.covariance(s, mean + l * e);
        }
        let mc = acc / n as f64;
        let cub = m.fusion_covariance(s, mean, &spread);
        let at_mean = m.covariance(s, mean);
        println!("E[R] ≈ {mc}; cubature {cub}; at the mean {at_mean}");
        assert!((cub - mc).norm() < 0.5 * (at_mean - mc).norm());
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

    #[test]
    fn a_singular_spread_falls_back_to_r_at_the_mean() {
        // [[1, 1], [1, 1]]: a = 1 > 0 but det = 1·1 − 1·1 = 0 exactly, so
        // no square root to spread the points with.
        let m = SensorModel::default();
        let singular = Mat2::new(1.0, 1.0, 1.0, 1.0);
        assert_eq!(m.spread(&singular), Spread::default());
        let (s, t) = (Vec2::new(4.0, -1.0), Vec2::new(30.0, 5.0));
        assert_eq!(m.fusion_covariance(s, t, &singular), m.covariance(s, t));
    }

    #[test]
    fn points_near_the_sensor_keep_their_own_bearing() {
        // The sensor 0.5 m below the mean (well inside r0 = 10 m) and a tiny
        // spread 1e-8·I (cubature points within √2·1e-4 m of the mean): all
        // eight points see the target along +y, at |d|² ≈ 0.25 < r0², so
        // ρ = r0² = 100 for each. Per point R = σθ²ρ I + (ηr² − σθ²)ρ u uᵀ
        // with u ≈ (0, 1), hence E[R] ≈ diag(100 σθ², 100 ηr²); |u_x| ≤
        // 1.5e-4/0.5 makes the error ≤ 100·(ηr² − σθ²)·1e-7, relative
        // below 1e-6 of 100 σθ² ≈ 0.0987.
        let m = SensorModel::default();
        let (vr, vc) = (m.eta_r.powi(2), m.sigma_theta.powi(2));
        let mean = Vec2::new(20.0, 30.0);
        let sensor = mean - Vec2::new(0.0, 0.5);
        let e = m.fusion_covariance(sensor, mean, &(Mat2::identity() * 1e-8));
        let want = Mat2::new(100.0 * vc, 0.0, 0.0, 100.0 * vr);
        assert!((e - want).abs().max() <= 1e-6 * 100.0 * vc, "{e} vs {want}");
    }

    #[test]
    fn a_cubature_point_exactly_on_the_sensor_takes_the_bearing_x() {
        // Spread I: √I = I (sd = 1, k = 1/√4 = ½, columns (1, 0), (0, 1)),
        // offsets (√2, 0), (0, √2), (1, 1), (1, −1), each with both signs.
        // Mean 0 and sensor (√2, 0): d = mean − sensor ± offset gives
        //   (0, 0) [exactly on the sensor], (−2√2, 0),
        //   (−√2, ±√2), (1 − √2, ±1), (−1 − √2, ±1) (the last four: offsets
        //   ±(1, 1), ±(1, −1)).
        // Every |d| ≤ 2√2 < r0 = 10, so ρ = r0² = 100 for all eight and
        // E[R] = 100 σθ² I + 100 (ηr² − σθ²) · ⅛ Σ u uᵀ. The point on the
        // sensor counts as bearing +x (u uᵀ = diag(1, 0)); (−2√2, 0) as −x,
        // the same. The pairs (−√2, ±√2) give u_y² = ½ each and cross
        // terms ∓½; (1 − √2, ±1): |d|² = 4 − 2√2, u_y² = 1/(4 − 2√2);
        // (−1 − √2, ±1): |d|² = 4 + 2√2, u_y² = 1/(4 + 2√2); cross terms
        // cancel in each ± pair. Σ u_y² = 1 + 2/(4 − 2√2) + 2/(4 + 2√2) =
        // 1 + 2·8/(16 − 8) = 3, Σ u_x² = 8 − 3 = 5, Σ u_x u_y = 0. So
        // E[R] = diag(100 σθ² + 62.5 (ηr² − σθ²), 100 σθ² + 37.5 (ηr² − σθ²)).
        let m = SensorModel::default();
        let (vr, vc) = (m.eta_r.powi(2), m.sigma_theta.powi(2));
        let sensor = Vec2::new(std::f64::consts::SQRT_2, 0.0);
        let e = m.fusion_covariance(sensor, Vec2::zeros(), &Mat2::identity());
        let want = Mat2::new(
            100.0 * vc + 62.5 * (vr - vc),
            0.0,
            0.0,
            100.0 * vc + 37.5 * (vr - vc),
        );
        assert!((e - want).abs().max() <= 1e-12, "{e} vs {want}");
    }

    #[test]
    fn range_is_measured_from_the_sensor() {
        // Sensor at (100, 0), range 10 m: (105, 0) is 5 m away, inside;
        // (115, 0) is 15 m away, outside; (100, 10) is exactly 10 m, inside.
        let m = SensorModel {
            max_range: Some(10.0),
            ..SensorModel::default()
        };
        let s = Vec2::new(100.0, 0.0);
        assert!(m.in_range(s, Vec2::new(105.0, 0.0)));
        assert!(m.in_range(s, Vec2::new(100.0, 10.0)));
        assert!(!m.in_range(s, Vec2::new(115.0, 0.0)));
    }

    #[test]
    fn the_detection_probability_halves_at_the_half_range_and_is_0_out_of_range() {
        let s = Vec2::zeros();
        let m = SensorModel {
            detection_probability: 0.8,
            max_range: Some(300.0),
            ..SensorModel::default()
        };
        // No half range: P_D wherever in range, 0 beyond it.
        assert_eq!(m.detection_probability(s, Vec2::new(299.0, 0.0)), 0.8);
        assert_eq!(m.detection_probability(s, Vec2::new(301.0, 0.0)), 0.0);
        assert!(!m.always_detects());
        // r½ = 100 m: 0.8 at 0; 0.8 · 2^−1 = 0.4 at 100 m; 0.8 · 2^−4 = 0.05
        // at 200 m (by hand).
        let h = SensorModel {
            detection_half_range: Some(100.0),
            ..m
        };
        assert_eq!(h.detection_probability(s, s), 0.8);
        assert!((h.detection_probability(s, Vec2::new(0.0, 100.0)) - 0.4).abs() < 1e-15);
        assert!((h.detection_probability(s, Vec2::new(120.0, 160.0)) - 0.05).abs() < 1e-15);
        assert!(SensorModel::default().always_detects());
    }
}

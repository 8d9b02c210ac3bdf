//! Kalman filter on the 6-state `[px, py, vx, vy, ax, ay]`, paper Sec. II:
//! prediction through `χ_{k+1} = F χ_k + v_k` and updates with the position
//! measurements of eq. (1), `z = H_pos χ + w`, `w ~ N(0, R)`.
//!
//! The covariance update is the Joseph form
//! `P⁺ = (I − KH) P (I − KH)ᵀ + K R Kᵀ`, a sum of two PSD terms, so round-off
//! cannot push `P` indefinite the way `(I − KH) P` can. `H = [I₂ 0]` picks
//! states 0 and 1, so every product with `H` is a column or row slice and
//! the update costs a few 6×2 products rather than 6×6 ones. All matrices
//! are static-size; `predict_cov` and `update_cov` (the NBO planner's hot
//! loop, eq. 4) never allocate.
//!
//! A Cv covariance is singular on the acceleration block (rows and columns
//! exactly zero). Nothing here inverts `P`: only the 2×2 innovation
//! covariance `S = P_pos + R` is inverted, which is SPD whenever `R` is, and
//! the zero rows of `P` give zero rows of `K`, so they stay exactly zero.

use crate::linalg::{Cov, Mat2, NX, State, Vec2};
use nalgebra::SMatrix;

/// 6×2 matrices: `P Hᵀ` and the gain `K`.
type Gain = SMatrix<f64, 6, 2>;

/// A Gaussian belief over the target state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gaussian {
    /// Mean `ξ`.
    pub mean: State,
    /// Error covariance `P`.
    pub cov: Cov,
}

/// Why a measurement was rejected.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FilterError {
    /// `z` or `R` contains a NaN or an infinity.
    #[error("measurement or its covariance is not finite")]
    NonFinite,
    /// `R` is not symmetric (within 1e-9 relative) or not positive definite.
    #[error("measurement covariance is not symmetric positive definite")]
    NotSpd,
}

/// Checks a measurement before it can touch a filter: `z` and `R` finite,
/// `R` symmetric within 1e-9 of its largest entry, and positive definite
/// (both leading minors positive). Also the gate for measurements received
/// from other UAVs, which must not be able to corrupt a filter.
pub fn validate_measurement(z: &Vec2, r: &Mat2) -> Result<(), FilterError> {
    if !z.iter().chain(r.iter()).all(|v| v.is_finite()) {
        return Err(FilterError::NonFinite);
    }
    let scale = r.abs().max();
    if (r[(0, 1)] - r[(1, 0)]).abs() > 1e-9 * scale {
        return Err(FilterError::NotSpd);
    }
    let off = 0.5 * (r[(0, 1)] + r[(1, 0)]);
    if !(r[(0, 0)] > 0.0 && r[(0, 0)] * r[(1, 1)] - off * off > 0.0) {
        return Err(FilterError::NotSpd);
    }
    Ok(())
}

/// `(P + Pᵀ)/2`. Floating-point addition commutes, so the result is
/// symmetric bit for bit.
fn symmetrize(p: &Cov) -> Cov {
    (p + p.transpose()) * 0.5
}

/// Exact symmetry; NaN entries count as matching so that a NaN input shows
/// up as NaN output (and a failed [`is_spd`]) rather than a debug panic.
fn is_symmetric(p: &Cov) -> bool {
    (0..NX).all(|i| {
        (0..i).all(|j| {
            let (a, b) = (p[(i, j)], p[(j, i)]);
            a == b || (a.is_nan() && b.is_nan())
        })
    })
}

/// Prediction covariance `F P Fᵀ + Q`, symmetrized.
pub fn predict_cov(p: &Cov, f: &Cov, q: &Cov) -> Cov {
    let out = symmetrize(&(f * p * f.transpose() + q));
    debug_assert!(is_symmetric(&out));
    out
}

/// Prediction step: `ξ = F ξ`, `P = F P Fᵀ + Q`.
pub fn predict(g: &Gaussian, f: &Cov, q: &Cov) -> Gaussian {
    Gaussian {
        mean: f * g.mean,
        cov: predict_cov(&g.cov, f, q),
    }
}

/// The shared core of [`update`] and [`update_cov`]: the gain and the
/// Joseph-form covariance for a position measurement with covariance `r`.
fn joseph(p: &Cov, r: &Mat2) -> (Gain, Cov) {
    let r = (r + r.transpose()) * 0.5;
    // P Hᵀ is the first two columns of P; H P Hᵀ its top 2×2 block.
    let c: Gain = p.fixed_columns::<2>(0).into_owned();
    let mut s: Mat2 = c.fixed_rows::<2>(0).into_owned() + r;
    let off = 0.5 * (s[(0, 1)] + s[(1, 0)]);
    s[(0, 1)] = off;
    s[(1, 0)] = off;
    // Closed-form 2×2 inverse; det > 0 because S = P_pos + R with R SPD.
    let det = s[(0, 0)] * s[(1, 1)] - off * off;
    let s_inv = Mat2::new(s[(1, 1)], -off, -off, s[(0, 0)]) / det;
    let k: Gain = c * s_inv;
    // (I − KH) P = P − K (H P), with H P the first two rows of P; then
    // ((I − KH) P)(I − KH)ᵀ = A − (A Hᵀ) Kᵀ with A Hᵀ the first two columns.
    let a: Cov = p - k * p.fixed_rows::<2>(0);
    let apa: Cov = a - a.fixed_columns::<2>(0) * k.transpose();
    let out = symmetrize(&(apa + k * r * k.transpose()));
    debug_assert!(is_symmetric(&out));
    (k, out)
}

/// Measurement update with a position measurement `z`, covariance `r`.
/// The measurement is validated first ([`validate_measurement`]); a
/// rejected one leaves the caller's belief untouched.
pub fn update(g: &Gaussian, z: &Vec2, r: &Mat2) -> Result<Gaussian, FilterError> {
    validate_measurement(z, r)?;
    let (k, cov) = joseph(&g.cov, r);
    let innovation = z - g.mean.fixed_rows::<2>(0);
    Ok(Gaussian {
        mean: g.mean + k * innovation,
        cov,
    })
}

/// The covariance of [`update`] without a mean, for the NBO planner's
/// nominal belief. No validation: the caller guarantees `r` is SPD (it comes
/// from [`crate::sensor::SensorModel::covariance`]). Identical, bit for
/// bit, to the covariance [`update`] returns.
pub fn update_cov(p: &Cov, r: &Mat2) -> Cov {
    joseph(p, r).1
}

/// `position_trace(&update_cov(p, r))`, bit for bit, computing only the
/// entries of `joseph` that the position block needs: rows 0–1 of the
/// gain, the top-left 2×2 of A = P − K H P and of A − (A Hᵀ) Kᵀ + K R Kᵀ,
/// each with the operations nalgebra's products do, in the same order (a
/// product's entry is Σ_k x_k·y_k summed from k = 0, the first term alone).
/// `dp`'s greedy link order ranks every peer's fix by this trace; the full
/// 6×6 update is ~5× the work (tested equal on random beliefs).
pub fn updated_position_trace(p: &Cov, r: &Mat2) -> f64 {
    let rs = [
        [(r[(0, 0)] + r[(0, 0)]) * 0.5, (r[(0, 1)] + r[(1, 0)]) * 0.5],
        [(r[(1, 0)] + r[(0, 1)]) * 0.5, (r[(1, 1)] + r[(1, 1)]) * 0.5],
    ];
    let (s00, s11) = (p[(0, 0)] + rs[0][0], p[(1, 1)] + rs[1][1]);
    let off = 0.5 * ((p[(0, 1)] + rs[0][1]) + (p[(1, 0)] + rs[1][0]));
    let det = s00 * s11 - off * off;
    let si = [[s11 / det, -off / det], [-off / det, s00 / det]];
    // K rows 0 and 1: K = C S⁻¹ with C = P Hᵀ (P's first two columns).
    let k = |i: usize, j: usize| p[(i, 0)] * si[0][j] + p[(i, 1)] * si[1][j];
    let k = [[k(0, 0), k(0, 1)], [k(1, 0), k(1, 1)]];
    // A = P − K (H P), top-left block.
    let a = |i: usize, j: usize| p[(i, j)] - (k[i][0] * p[(0, j)] + k[i][1] * p[(1, j)]);
    let a = [[a(0, 0), a(0, 1)], [a(1, 0), a(1, 1)]];
    // K R, rows 0 and 1, then the diagonal of A − (A Hᵀ) Kᵀ + (K R) Kᵀ.
    let kr = |i: usize, j: usize| k[i][0] * rs[0][j] + k[i][1] * rs[1][j];
    let kr = [[kr(0, 0), kr(0, 1)], [kr(1, 0), kr(1, 1)]];
    let diag = |i: usize| {
        let apa = a[i][i] - (a[i][0] * k[i][0] + a[i][1] * k[i][1]);
        let x = apa + (kr[i][0] * k[i][0] + kr[i][1] * k[i][1]);
        // `symmetrize`'s diagonal: (x + x)·0.5.
        (x + x) * 0.5
    };
    diag(0) + diag(1)
}

/// The position block of `p`: the spread the fused R is evaluated with
/// (`SensorModel::fusion_covariance`).
pub fn position_cov(p: &Cov) -> Mat2 {
    p.fixed_view::<2, 2>(0, 0).into_owned()
}

/// `P[0,0] + P[1,1]`: the position part of the tracking cost (eq. 4).
pub fn position_trace(p: &Cov) -> f64 {
    p[(0, 0)] + p[(1, 1)]
}

/// Lower Cholesky factor of the leading `dims×dims` block of `p`, or `None`
/// unless every pivot is strictly positive and finite. Written here rather
/// than taken from nalgebra because nalgebra accepts a zero pivot (and then
/// divides by it), while here a zero pivot must mean "not positive definite".
fn cholesky_leading(p: &Cov, dims: usize) -> Option<Cov> {
    let mut l = Cov::zeros();
    for j in 0..dims {
        let mut d = p[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        // `!(d > 0)` also catches NaN.
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let ljj = d.sqrt();
        l[(j, j)] = ljj;
        for i in (j + 1)..dims {
            let mut s = p[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / ljj;
        }
    }
    Some(l)
}

/// Whether `p` is symmetric positive definite (strict Cholesky succeeds;
/// symmetry is exact equality, which [`predict`] and [`update`] maintain).
pub fn is_spd(p: &Cov) -> bool {
    is_symmetric(p) && cholesky_leading(p, NX).is_some()
}

/// Detects and repairs a covariance that lost positive definiteness through
/// round-off; returns `true` when it changed `p` beyond symmetrization, so
/// the caller can count repairs (a non-zero count is a numerical warning).
///
/// Policy:
/// 1. `p` is symmetrized (not counted as a repair).
/// 2. States whose row and column are exactly zero are *degenerate*: the Cv
///    model's accelerations. Such a singular `P` is a correct PSD covariance,
///    not damage, so these states are excluded from the check and kept
///    exactly zero. A Cv covariance that is fine otherwise returns `false`.
/// 3. The remaining states must be SPD (strict Cholesky). If not, they are
///    replaced by the eigen-reconstruction `V max(Λ, ε) Vᵀ` with
///    `ε = 1e-9·max(1, trace/6)`: negative or zero eigenvalues are lifted to
///    a floor that is negligible next to the covariance's own scale, and the
///    result passes Cholesky again.
/// 4. A non-finite `p` cannot be repaired meaningfully: it is left as is
///    (symmetrized) and `true` is returned so the count still flags it.
pub fn repair_spd(p: &mut Cov) -> bool {
    *p = symmetrize(p);
    if !p.iter().all(|v| v.is_finite()) {
        return true;
    }
    // Degenerate states get a unit placeholder variance: their zero rows
    // decouple them, so the check and the eigenproblem see only the rest.
    let mut degenerate = [false; NX];
    let mut m = *p;
    for (i, deg) in degenerate.iter_mut().enumerate() {
        *deg = p.row(i).iter().all(|&v| v == 0.0);
        if *deg {
            m[(i, i)] = 1.0;
        }
    }
    if cholesky_leading(&m, NX).is_some() {
        return false;
    }
    let floor = 1e-9 * f64::max(1.0, p.trace() / NX as f64);
    let eig = m.symmetric_eigen();
    let lambda = eig.eigenvalues.map(|l| l.max(floor));
    let v = eig.eigenvectors;
    let mut out = symmetrize(&(v * Cov::from_diagonal(&lambda) * v.transpose()));
    for (i, &deg) in degenerate.iter().enumerate() {
        if deg {
            out.row_mut(i).fill(0.0);
            out.column_mut(i).fill(0.0);
        }
    }
    *p = out;
    true
}

/// Normalized estimation error squared `(ξ − x)ᵀ P⁻¹ (ξ − x)` over the
/// leading `dims` states (`Motion::state_dim_used`: 6 for Ca, 4 for Cv,
/// whose non-degenerate states are indices 0..4). For a consistent filter it
/// is χ²-distributed with `dims` degrees of freedom. Returns NaN when that
/// block of `P` is not positive definite. Panics unless `1 ≤ dims ≤ 6`.
pub fn nees(g: &Gaussian, truth: &State, dims: usize) -> f64 {
    assert!((1..=NX).contains(&dims), "nees: dims {dims} not in 1..=6");
    let Some(l) = cholesky_leading(&g.cov, dims) else {
        return f64::NAN;
    };
    let e = g.mean - truth;
    // eᵀ P⁻¹ e = |L⁻¹ e|², by forward substitution.
    let mut y = State::zeros();
    let mut sum = 0.0;
    for i in 0..dims {
        let mut s = e[i];
        for k in 0..i {
            s -= l[(i, k)] * y[k];
        }
        y[i] = s / l[(i, i)];
        sum += y[i] * y[i];
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{
        ConstantAcceleration, ConstantVelocity, Motion, TransitionModel, sample_process_noise,
    };
    use crate::rng::{standard_normal, stream};
    use crate::sensor::{FusionR, SensorModel};
    use nalgebra::SMatrix;

    fn max_abs(m: &Cov) -> f64 {
        m.abs().max()
    }

    #[test]
    fn the_position_trace_of_an_update_is_the_full_updates_bit_for_bit() {
        // Random SPD beliefs (L Lᵀ plus a floor, so some strongly
        // correlated) and measurement covariances (a rotated diagonal, with
        // the slight asymmetry of a fused R): the shortcut must give the
        // position trace of the full Joseph update exactly, or `dp`'s greedy
        // link order would change.
        let mut rng = stream(11, "trace-test", 0);
        let mut g = || standard_normal(&mut rng);
        for trial in 0..2000 {
            let l = SMatrix::<f64, 6, 6>::from_fn(|_, _| g() * 10.0);
            let p = symmetrize(&(l * l.transpose() + Cov::identity() * 1e-3));
            let (a, b) = (g().abs() * 50.0 + 0.1, g().abs() * 5.0 + 0.01);
            let th = g();
            let rot = Mat2::new(th.cos(), -th.sin(), th.sin(), th.cos());
            let mut r = rot * Mat2::new(a, 0.0, 0.0, b) * rot.transpose();
            r[(0, 1)] *= 1.0 + 1e-15 * (trial % 3) as f64;
            let want = position_trace(&update_cov(&p, &r));
            let got = updated_position_trace(&p, &r);
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "trial {trial}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn hand_derived_update() {
        // P = diag(4,4,1,1,0.1,0.1) with cov(px,vx) = 1; R = diag(1,2).
        let mut p = Cov::from_diagonal(&State::new(4.0, 4.0, 1.0, 1.0, 0.1, 0.1));
        p[(0, 2)] = 1.0;
        p[(2, 0)] = 1.0;
        let g = Gaussian {
            mean: State::new(1.0, -1.0, 2.0, 0.5, 0.0, 0.0),
            cov: p,
        };
        let r = Mat2::new(1.0, 0.0, 0.0, 2.0);
        let z = Vec2::new(3.5, 2.0);
        // S = P_pos + R = diag(5, 6). P Hᵀ columns: [4,0,1,0,0,0], [0,4,0,0,0,0],
        // so K = [[0.8,0],[0,2/3],[0.2,0],[0,0],[0,0],[0,0]].
        // Innovation z − Hx = (2.5, 3): px = 1 + 0.8·2.5 = 3, py = −1 + 2/3·3 = 1,
        // vx = 2 + 0.2·2.5 = 2.5, the rest unchanged.
        // With the optimal gain Joseph equals P − K (HP): K (HP) has
        // (0,0) = 0.8·4 = 3.2, (0,2) = (2,0) = 0.8·1 = 0.8, (2,2) = 0.2·1 = 0.2,
        // (1,1) = 2/3·4 = 8/3, so P⁺(0,0) = 0.8, P⁺(0,2) = 0.2, P⁺(2,2) = 0.8,
        // P⁺(1,1) = 4/3, and the rest of P is unchanged.
        let out = update(&g, &z, &r).unwrap();
        let mean = State::new(3.0, 1.0, 2.5, 0.5, 0.0, 0.0);
        let mut cov = Cov::from_diagonal(&State::new(0.8, 4.0 / 3.0, 0.8, 1.0, 0.1, 0.1));
        cov[(0, 2)] = 0.2;
        cov[(2, 0)] = 0.2;
        assert!((out.mean - mean).abs().max() < 1e-12, "{}", out.mean);
        assert!(max_abs(&(out.cov - cov)) < 1e-12, "{}", out.cov);
        // NEES of the error (2, 0, 3, 0, 0, 0) against the prior diagonal
        // 4, 4, 1 without the cross term: 4/4 + 9/1 = 10; 1 state: 4/4 = 1.
        let g = Gaussian {
            mean: State::new(2.0, 0.0, 3.0, 0.0, 0.0, 0.0),
            cov: Cov::from_diagonal(&State::new(4.0, 4.0, 1.0, 1.0, 0.1, 0.1)),
        };
        assert!((nees(&g, &State::zeros(), 6) - 10.0).abs() < 1e-12);
        assert!((nees(&g, &State::zeros(), 1) - 1.0).abs() < 1e-15);
    }

    /// A random, well-conditioned SPD covariance `A Aᵀ + I`.
    fn random_spd(seed: u64) -> Cov {
        let mut rng = stream(seed, "filter-test", 0);
        let a = Cov::from_fn(|_, _| standard_normal(&mut rng));
        a * a.transpose() + Cov::identity()
    }

    #[test]
    fn joseph_matches_standard_form_and_update_cov() {
        let sensor = SensorModel::default();
        for seed in 0..20 {
            let p = random_spd(seed);
            let r =
                sensor.covariance(Vec2::new(1.0, 2.0), Vec2::new(9.0 + seed as f64, -3.0)) * 0.05;
            // Independent, unstructured implementation with the full H.
            let mut h = SMatrix::<f64, 2, 6>::zeros();
            h[(0, 0)] = 1.0;
            h[(1, 1)] = 1.0;
            let s = h * p * h.transpose() + r;
            let k = p * h.transpose() * s.try_inverse().unwrap();
            let a = Cov::identity() - k * h;
            let standard = a * p;
            let joseph_full = a * p * a.transpose() + k * r * k.transpose();
            let g = Gaussian {
                mean: State::zeros(),
                cov: p,
            };
            let out = update(&g, &Vec2::new(0.3, -0.2), &r).unwrap();
            let tol = 1e-12 * max_abs(&p);
            assert!(max_abs(&(out.cov - standard)) < tol, "seed {seed}");
            assert!(max_abs(&(out.cov - joseph_full)) < tol, "seed {seed}");
            assert!(is_spd(&out.cov));
            // Same code path: bit for bit.
            assert_eq!(update_cov(&p, &r), out.cov);
        }
    }

    #[test]
    fn cv_singular_covariance_updates_cleanly() {
        let m = Motion::Cv(ConstantVelocity { q: 0.1 });
        let (f, q) = (m.transition(1.0), m.process_noise(1.0));
        let prior = Gaussian {
            mean: State::new(0.0, 0.0, 1.0, 1.0, 0.5, 0.5),
            cov: Cov::from_diagonal(&State::new(25.0, 25.0, 4.0, 4.0, 1.0, 1.0)),
        };
        let mut g = predict(&prior, &f, &q);
        let r = SensorModel::default().covariance(Vec2::new(100.0, 0.0), Vec2::zeros());
        for _ in 0..5 {
            g = update(&g, &Vec2::new(0.5, -0.5), &r).unwrap();
            g = predict(&g, &f, &q);
        }
        g = update(&g, &Vec2::new(0.5, -0.5), &r).unwrap();
        for i in 4..NX {
            assert_eq!(g.mean[i], 0.0);
            assert!(g.cov.row(i).iter().all(|&v| v == 0.0));
            assert!(g.cov.column(i).iter().all(|&v| v == 0.0));
        }
        let mut p = g.cov;
        assert!(!repair_spd(&mut p), "a Cv covariance is not damage");
        assert_eq!(p, g.cov);
        let truth = State::zeros();
        assert!(nees(&g, &truth, m.state_dim_used()).is_finite());
        assert!(nees(&g, &truth, 6).is_nan());
    }

    /// Two-sided 95 % band for the mean of `n` NEES values of `d` degrees of
    /// freedom: the sum is χ²(k), k = n·d. Wilson–Hilferty:
    /// χ²_α(k) ≈ k·(1 − 2/(9k) ± z·√(2/(9k)))³ with z = 1.959964.
    fn chi2_band(n: usize, d: usize) -> (f64, f64) {
        let k = (n * d) as f64;
        let (c, z) = (2.0 / (9.0 * k), 1.959964);
        let q = |sign: f64| k * (1.0 - c + sign * z * c.sqrt()).powi(3) / n as f64;
        (q(-1.0), q(1.0))
    }

    #[derive(Clone, Copy, Debug)]
    enum RAt {
        Measurement,
        Truth,
        Predicted,
    }

    /// A NEES study: `runs` seeded runs (stream `label`) of 30 steps of a
    /// target under `motion`, the filter started from `p0` around it. Each
    /// step every sensor of `sensors(true position)` measures the target,
    /// and the fix is fused with `r_of(sensor, fix, true position, prior)`,
    /// `prior` the step's prediction. Returns the average NEES at the last
    /// step and over the last 10 steps; asserts no step needed an SPD repair.
    fn nees_study(
        label: &str,
        motion: Motion,
        p0: Cov,
        sensor: &SensorModel,
        runs: usize,
        sensors: impl Fn(Vec2) -> [Vec2; 3],
        r_of: impl Fn(Vec2, Vec2, Vec2, &Gaussian) -> Mat2,
    ) -> (f64, f64) {
        let steps = 30;
        let dims = motion.state_dim_used();
        let (f, q) = (motion.transition(1.0), motion.process_noise(1.0));
        let (mut last, mut tail) = (0.0, 0.0);
        for run in 0..runs {
            let mut rng = stream(2024, label, run as u64);
            let mut x = State::new(0.0, 0.0, 3.0, -2.0, 0.0, 0.0);
            let mut g = Gaussian {
                mean: x + sample_process_noise(&p0, &mut rng),
                cov: p0,
            };
            for k in 0..steps {
                x = f * x + sample_process_noise(&q, &mut rng);
                g = predict(&g, &f, &q);
                let prior = g;
                let truth_pos = Vec2::new(x[0], x[1]);
                for s in sensors(truth_pos) {
                    let z = sensor.sample(s, truth_pos, &mut rng);
                    g = update(&g, &z, &r_of(s, z, truth_pos, &prior)).unwrap();
                }
                let mut p = g.cov;
                assert!(!repair_spd(&mut p), "run {run} step {k}");
                let e = nees(&g, &x, dims);
                if k == steps - 1 {
                    last += e;
                }
                if k >= steps - 10 {
                    tail += e;
                }
            }
        }
        (last / runs as f64, tail / (10 * runs) as f64)
    }

    fn mean_pos(g: &Gaussian) -> Vec2 {
        Vec2::new(g.mean[0], g.mean[1])
    }

    /// [`nees_study`] with three fixed sensors 200–250 m from the target's
    /// path, R evaluated at the point `r_at` names.
    fn monte_carlo(motion: Motion, runs: usize, r_at: RAt) -> (f64, f64) {
        let sensor = SensorModel::default();
        let sensors = [
            Vec2::new(200.0, 0.0),
            Vec2::new(-150.0, 150.0),
            Vec2::new(0.0, -250.0),
        ];
        let mut p0 = Cov::from_diagonal(&State::new(100.0, 100.0, 4.0, 4.0, 0.04, 0.04));
        if motion.state_dim_used() == 4 {
            p0.fixed_view_mut::<2, 2>(4, 4).fill(0.0);
        }
        nees_study(
            "nees-test",
            motion,
            p0,
            &sensor,
            runs,
            |_| sensors,
            |s, z, truth, prior| {
                let at = match r_at {
                    RAt::Measurement => z,
                    RAt::Truth => truth,
                    RAt::Predicted => mean_pos(prior),
                };
                sensor.covariance(s, at)
            },
        )
    }

    #[test]
    fn nees_is_consistent() {
        // 200 runs, d = 6: k = 1200, band ≈ [5.53, 6.49] (d = 4: [3.61, 4.41]).
        // The 10-step average is a mean of 10 equally distributed, positively
        // correlated step averages, so its spread is at most a single step's:
        // same band.
        //
        // R is evaluated at the *predicted* position. R at the measured
        // position (what a naive agent would do) is biased: a measurement
        // that falls short of the target gets a smaller R and too much
        // weight, so errors towards the sensor are under-covered. With 2000
        // runs (seed 2024) the last-step NEES was, at z / predicted / truth:
        // Ca 6.72 / 6.02 / 5.99 (band [5.85, 6.15]); Cv 4.34 / 3.91 / 3.90
        // (band [3.88, 4.13]). The R(z) figure is printed but not asserted.
        let runs = 200;
        for motion in [
            Motion::Ca(ConstantAcceleration { q: 0.01 }),
            Motion::Cv(ConstantVelocity { q: 0.01 }),
        ] {
            let (lo, hi) = chi2_band(runs, motion.state_dim_used());
            for r_at in [RAt::Predicted, RAt::Truth, RAt::Measurement] {
                let (last, tail) = monte_carlo(motion, runs, r_at);
                println!(
                    "{motion:?} R at {r_at:?}: NEES last {last:.3}, last-10 {tail:.3}, \
                     band [{lo:.3}, {hi:.3}]"
                );
                if let RAt::Measurement = r_at {
                    continue;
                }
                assert!(
                    lo < last && last < hi,
                    "{r_at:?}: {last} not in [{lo}, {hi}]"
                );
                assert!(
                    lo < tail && tail < hi,
                    "{r_at:?}: {tail} not in [{lo}, {hi}]"
                );
            }
        }
    }

    /// [`nees_study`] with three sensors hovering 2–6 m from the true
    /// target (a swarm over it, inside the floor r0 = 50 m), fixes fused
    /// with `sensor.fusion_covariance` from the prior.
    fn close_sensors(runs: usize, fusion_r: FusionR) -> (f64, f64) {
        let sensor = SensorModel {
            r0: 50.0,
            fusion_r,
            ..SensorModel::default()
        };
        let offsets = [
            Vec2::new(2.0, 0.0),
            Vec2::new(-3.0, 3.0),
            Vec2::new(0.0, -6.0),
        ];
        let p0 = Cov::from_diagonal(&State::new(4.0, 4.0, 1.0, 1.0, 0.04, 0.04));
        let motion = Motion::Ca(ConstantAcceleration { q: 0.01 });
        let around = |t: Vec2| offsets.map(|o| t + o);
        nees_study(
            "nees-close-test",
            motion,
            p0,
            &sensor,
            runs,
            around,
            |s, _, _, prior| {
                sensor.fusion_covariance(s, mean_pos(prior), &position_cov(&prior.cov))
            },
        )
    }

    #[test]
    fn nees_is_consistent_with_sensors_over_the_target() {
        // Three sensors 2–6 m from the target with the scenarios' r0 = 50 m:
        // the bearing of the predicted mean is off by tens of degrees, and R
        // there is long along a wrong line of sight. Measured (seed 2024,
        // 200 runs, d = 6), last step / mean of the last 10:
        //   R at the mean            13.02 / 13.56  (2.2× d: overconfident)
        //   E[R], 8-point cubature    6.59 /  6.38  (the default)
        //   E[R], 4-point cubature    6.68 /  6.49
        //   E[R], 1000 samples        6.66 /  6.43
        // so the cubature rule is as good as the expectation it stands for.
        // A consistent filter's 200-run mean lies within ±8 % of d (the
        // band of nees_is_consistent, [5.53, 6.49]); E[R] leaves 6–10 %,
        // because the filter's P now depends on the data through R and the
        // LMMSE argument (sensor.rs) holds only on average over the prior.
        // Asserted: E[R] within 15 % of d, R at the mean above 1.5 d.
        let runs = 200;
        let d = 6.0;
        let (last, tail) = close_sensors(runs, FusionR::Expected);
        println!("expected R: NEES last {last:.3}, last-10 {tail:.3}");
        for v in [last, tail] {
            assert!((v / d - 1.0).abs() < 0.15, "expected R: NEES {v}");
        }
        let (last, tail) = close_sensors(runs, FusionR::Mean);
        println!("R at the mean: NEES last {last:.3}, last-10 {tail:.3}");
        for v in [last, tail] {
            assert!(v > 1.5 * d, "R at the mean: NEES {v}");
        }
    }

    #[test]
    fn repair_spd_policy() {
        // SPD (and asymmetric by round-off): symmetrized only, false.
        let spd = random_spd(99);
        let mut p = spd;
        p[(0, 1)] += 1e-15;
        assert!(!repair_spd(&mut p));
        assert!(max_abs(&(p - spd)) <= 1e-15 && is_spd(&p));
        // Top block [[1, 1+δ],[1+δ, 1]] has eigenvalue −δ: slightly indefinite.
        let delta = 1e-7;
        let mut bad = Cov::identity();
        bad[(0, 1)] = 1.0 + delta;
        bad[(1, 0)] = 1.0 + delta;
        assert!(!is_spd(&bad));
        let mut p = bad;
        assert!(repair_spd(&mut p));
        assert!(is_spd(&p));
        // The repair moves P by about δ (the eigenvalue lifted to the floor).
        assert!(max_abs(&(p - bad)) < 2.0 * delta);
        // Cv-like: degenerate zero rows are kept, the rest repaired.
        let mut cv = bad;
        for i in 4..NX {
            cv[(i, i)] = 0.0;
        }
        let mut p = cv;
        assert!(repair_spd(&mut p));
        assert!((4..NX).all(|i| p.row(i).iter().all(|&v| v == 0.0)));
        assert!(cholesky_leading(&p, 4).is_some());
        // Non-finite: flagged, not hidden.
        let mut p = spd;
        p[(2, 2)] = f64::NAN;
        assert!(repair_spd(&mut p));
        assert!(!is_spd(&p));
    }

    #[test]
    fn update_rejects_bad_measurements() {
        let g = Gaussian {
            mean: State::zeros(),
            cov: Cov::identity(),
        };
        let z = Vec2::new(1.0, 2.0);
        let r = Mat2::new(2.0, 0.5, 0.5, 1.0);
        assert!(update(&g, &z, &r).is_ok());
        let nan_z = Vec2::new(f64::NAN, 0.0);
        assert_eq!(update(&g, &nan_z, &r), Err(FilterError::NonFinite));
        let inf_r = Mat2::new(f64::INFINITY, 0.0, 0.0, 1.0);
        assert_eq!(update(&g, &z, &inf_r), Err(FilterError::NonFinite));
        let asym = Mat2::new(2.0, 0.5, 0.5 + 1e-6, 1.0);
        assert_eq!(update(&g, &z, &asym), Err(FilterError::NotSpd));
        // Within 1e-9 relative is accepted as round-off.
        let nearly = Mat2::new(2.0, 0.5, 0.5 + 1e-12, 1.0);
        assert!(update(&g, &z, &nearly).is_ok());
        // Eigenvalues 3 and −1; then a negative and a zero variance.
        let indefinite = Mat2::new(1.0, 2.0, 2.0, 1.0);
        assert_eq!(update(&g, &z, &indefinite), Err(FilterError::NotSpd));
        let negative = Mat2::new(-1.0, 0.0, 0.0, 1.0);
        assert_eq!(
            validate_measurement(&z, &negative),
            Err(FilterError::NotSpd)
        );
        assert_eq!(
            validate_measurement(&z, &Mat2::zeros()),
            Err(FilterError::NotSpd)
        );
    }

    #[test]
    fn the_symmetry_tolerance_scales_with_r() {
        // Entries ~100: the tolerance is 1e-9 · 100 = 1e-7. An asymmetry of
        // 1e-8 is round-off and accepted; one of 1e-6 is not. R is positive
        // definite either way (100·100 − 10² > 0).
        let z = Vec2::new(1.0, 2.0);
        let inside = Mat2::new(100.0, 10.0, 10.0 + 1e-8, 100.0);
        assert_eq!(validate_measurement(&z, &inside), Ok(()));
        let outside = Mat2::new(100.0, 10.0, 10.0 + 1e-6, 100.0);
        assert_eq!(validate_measurement(&z, &outside), Err(FilterError::NotSpd));
    }

    #[test]
    fn a_singular_r_is_rejected() {
        // r00 > 0 but det = 0: positive semi-definite, not definite.
        // diag(1, 0): det = 1·0 − 0 = 0; [[1, 1], [1, 1]]: det = 1 − 1 = 0.
        let z = Vec2::new(1.0, 2.0);
        for r in [Mat2::new(1.0, 0.0, 0.0, 0.0), Mat2::new(1.0, 1.0, 1.0, 1.0)] {
            assert_eq!(
                validate_measurement(&z, &r),
                Err(FilterError::NotSpd),
                "{r}"
            );
        }
    }

    #[test]
    fn is_spd_reads_both_triangles() {
        // The identity with P[0,1] = 0.5 only: the lower triangle is the
        // identity's (SPD), but P is not symmetric, so not SPD.
        let mut p = Cov::identity();
        p[(0, 1)] = 0.5;
        assert!(!is_spd(&p));
        // A NaN above the diagonal only: Cholesky never reads it, the
        // symmetry check must (NaN matches only NaN).
        let mut p = Cov::identity();
        p[(0, 1)] = f64::NAN;
        assert!(!is_spd(&p));
        // NaN on both sides passes the symmetry check but not Cholesky's
        // pivot test (pivot 1 is 1 − NaN² = NaN).
        p[(1, 0)] = f64::NAN;
        assert!(!is_spd(&p));
    }

    #[test]
    fn a_bad_last_pivot_is_not_positive_definite() {
        // Diagonal matrices: the pivots are the diagonal entries. With the
        // last one −1 (indefinite) or 0 (singular) every earlier pivot is 1,
        // so only the last one's test can reject.
        let mut indefinite = Cov::identity();
        indefinite[(5, 5)] = -1.0;
        assert!(!is_spd(&indefinite));
        assert!(cholesky_leading(&indefinite, NX).is_none());
        // The first five states alone are fine.
        assert!(cholesky_leading(&indefinite, 5).is_some());
        // The repair must see it (row 5 is not zero, so not degenerate) and
        // lift the −1 to the floor 1e-9 · max(1, 4/6) = 1e-9.
        let mut p = indefinite;
        assert!(repair_spd(&mut p));
        assert!(is_spd(&p));
        assert!((p[(5, 5)] - 1e-9).abs() < 1e-15, "{}", p[(5, 5)]);
        let mut singular = Cov::identity();
        singular[(5, 5)] = 0.0;
        assert!(!is_spd(&singular));
        // NEES over the 6 states is undefined (NaN), over the first 5 it is
        // |e|² = 1 for e = (1, 0, 0, 0, 0, 1).
        let g = Gaussian {
            mean: State::from([1.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
            cov: singular,
        };
        assert!(nees(&g, &State::zeros(), NX).is_nan());
        assert_eq!(nees(&g, &State::zeros(), 5), 1.0);
    }

    #[test]
    fn the_repair_floor_scales_with_the_trace() {
        // Every variance 1e4 (trace 6e4, trace/6 = 1e4), and the top block
        // [[1e4, 1e4 + 0.01], [1e4 + 0.01, 1e4]]: eigenvalues 2e4 + 0.01 and
        // −0.01 (eigenvector (1, −1)/√2), the other four 1e4. The repair
        // lifts −0.01 to 1e-9 · max(1, 1e4) = 1e-5 and keeps the rest, so
        // the smallest eigenvalue afterwards is 1e-5. Round-off in entries
        // of 2e4 is ~1e-12, far below the 1e-5 · 1e-3 allowed here.
        let mut p = Cov::identity() * 1e4;
        p[(0, 1)] = 1e4 + 0.01;
        p[(1, 0)] = 1e4 + 0.01;
        assert!(!is_spd(&p));
        assert!(repair_spd(&mut p));
        assert!(is_spd(&p));
        let eig = p.symmetric_eigen().eigenvalues;
        let min = eig.min();
        assert!((min - 1e-5).abs() < 1e-8, "smallest eigenvalue {min}");
        // The largest is untouched: 2e4 + 0.01.
        assert!((eig.max() - (2e4 + 0.01)).abs() < 1e-8, "{}", eig.max());
    }
}

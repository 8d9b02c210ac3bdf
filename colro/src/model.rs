//! Target motion models: the linear Gaussian transition of paper Sec. II,
//! `χ_{k+1} = F χ_k + v_k`, `v_k ~ N(0, Q)`.
//!
//! The state is `x = [px, py, vx, vy, ax, ay]`, interleaved by axis: indices
//! 0, 2, 4 are the x-axis position, velocity and acceleration, 1, 3, 5 the
//! y-axis ones. Both axes evolve independently with the same per-axis model,
//! so each model is written once as a 3×3 per-axis block over `(p, v, a)` and
//! then embedded into the 6-state.
//!
//! * [`ConstantAcceleration`]: white jerk (Wiener-process acceleration),
//!   DESIGN.md "Model", the default.
//! * [`ConstantVelocity`]: white acceleration on `(p, v)`; the acceleration
//!   states are structurally zero (their rows and columns of `F` and `Q` are
//!   zero), so one 6-state type serves both models and the filter never
//!   needs to know which one produced a covariance.

use crate::linalg::{Cov, NX, State};
use crate::rng::{Stream, standard_normal};
use nalgebra::Matrix3;

/// A discrete-time linear transition over one step of length `dt` seconds.
pub trait TransitionModel {
    /// The state-transition matrix `F` of `x_{k+1} = F x_k + v_k`.
    fn transition(&self, dt: f64) -> Cov;
    /// The process-noise covariance `Q` of `v_k ~ N(0, Q)`.
    fn process_noise(&self, dt: f64) -> Cov;
}

/// Places one per-axis `(p, v, a)` block on both axes of the interleaved
/// state: per-axis index `i` of axis `a` is state index `2·i + a`.
fn embed(block: &Matrix3<f64>) -> Cov {
    let mut out = Cov::zeros();
    for axis in 0..2 {
        for i in 0..3 {
            for j in 0..3 {
                out[(2 * i + axis, 2 * j + axis)] = block[(i, j)];
            }
        }
    }
    out
}

/// Constant acceleration driven by white jerk of intensity `q` (m²/s⁵),
/// the Wiener-process acceleration model. Per axis, with `T = dt`,
/// `F = [[1,T,T²/2],[0,1,T],[0,0,1]]` and
/// `Q = q·[[T⁵/20,T⁴/8,T³/6],[T⁴/8,T³/3,T²/2],[T³/6,T²/2,T]]`
/// (the exact discretization of continuous white jerk, so `Q` is PSD for
/// any `T`, and positive definite for `q > 0`, `T > 0`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ConstantAcceleration {
    /// Jerk power spectral density, m²/s⁵ (expected `q ≥ 0`).
    pub q: f64,
}

impl TransitionModel for ConstantAcceleration {
    fn transition(&self, dt: f64) -> Cov {
        let t = dt;
        #[rustfmt::skip]
        let f = Matrix3::new(
            1.0, t,   t * t / 2.0,
            0.0, 1.0, t,
            0.0, 0.0, 1.0,
        );
        embed(&f)
    }

    fn process_noise(&self, dt: f64) -> Cov {
        let t = dt;
        let (t2, t3) = (t * t, t * t * t);
        let (t4, t5) = (t3 * t, t3 * t2);
        #[rustfmt::skip]
        let block = Matrix3::new(
            t5 / 20.0, t4 / 8.0, t3 / 6.0,
            t4 / 8.0,  t3 / 3.0, t2 / 2.0,
            t3 / 6.0,  t2 / 2.0, t,
        );
        embed(&(block * self.q))
    }
}

/// Constant velocity driven by white acceleration of intensity `q` (m²/s³).
/// Per axis on `(p, v)`: `F = [[1,T],[0,1]]`, `Q = q·[[T³/3,T²/2],[T²/2,T]]`.
/// The acceleration rows and columns of both `F` and `Q` are zero, so an
/// acceleration state is mapped to zero by the first prediction and stays
/// there; its covariance block becomes exactly zero (a singular but valid
/// PSD covariance, which the filter is written to accept).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ConstantVelocity {
    /// Acceleration power spectral density, m²/s³ (expected `q ≥ 0`).
    pub q: f64,
}

impl TransitionModel for ConstantVelocity {
    fn transition(&self, dt: f64) -> Cov {
        let t = dt;
        #[rustfmt::skip]
        let f = Matrix3::new(
            1.0, t,   0.0,
            0.0, 1.0, 0.0,
            0.0, 0.0, 0.0,
        );
        embed(&f)
    }

    fn process_noise(&self, dt: f64) -> Cov {
        let t = dt;
        let (t2, t3) = (t * t, t * t * t);
        #[rustfmt::skip]
        let block = Matrix3::new(
            t3 / 3.0, t2 / 2.0, 0.0,
            t2 / 2.0, t,        0.0,
            0.0,      0.0,      0.0,
        );
        embed(&(block * self.q))
    }
}

/// The motion model selected in the launch file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Motion {
    /// Constant acceleration, white jerk (the default).
    Ca(ConstantAcceleration),
    /// Constant velocity, white acceleration; acceleration states held at 0.
    Cv(ConstantVelocity),
}

impl Motion {
    /// Number of non-degenerate states, `[px, py, vx, vy, ax, ay][..n]`:
    /// the degrees of freedom of the NEES (a Cv covariance is singular on
    /// the acceleration block, so only the leading 4 states count).
    pub fn state_dim_used(&self) -> usize {
        match self {
            Motion::Ca(_) => 6,
            Motion::Cv(_) => 4,
        }
    }
}

impl TransitionModel for Motion {
    fn transition(&self, dt: f64) -> Cov {
        match self {
            Motion::Ca(m) => m.transition(dt),
            Motion::Cv(m) => m.transition(dt),
        }
    }

    fn process_noise(&self, dt: f64) -> Cov {
        match self {
            Motion::Ca(m) => m.process_noise(dt),
            Motion::Cv(m) => m.process_noise(dt),
        }
    }
}

/// A lower-triangular `L` with `L Lᵀ ≈ Q` for a symmetric PSD `Q`, possibly
/// singular. This is Cholesky that skips non-positive pivots: a pivot at or
/// below `tol` marks a direction with no variance left (for Cv, the
/// acceleration states), its column of `L` is set to zero and the remaining
/// columns never read it. Exactly zero rows of `Q` therefore give exactly
/// zero rows of `L`, which keeps Cv accelerations at exactly zero in a
/// sampled truth (an eigendecomposition would smear round-off into them).
fn psd_factor(q: &Cov) -> Cov {
    let scale = (0..NX).map(|i| q[(i, i)].abs()).fold(0.0, f64::max);
    // Round-off in the pivots is of order eps·scale; anything at that level
    // is zero variance, not a direction to be divided by.
    let tol = 1e-12 * scale;
    let mut l = Cov::zeros();
    for j in 0..NX {
        let mut d = q[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if d <= tol {
            continue;
        }
        let ljj = d.sqrt();
        l[(j, j)] = ljj;
        for i in (j + 1)..NX {
            let mut s = q[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / ljj;
        }
    }
    l
}

/// Draws `v ~ N(0, Q)` as `L ξ` with `ξ` six standard normals and `L` the
/// pivot-skipping Cholesky factor of `Q` (valid for the singular `Q` of Cv).
/// Always consumes exactly six normals, whatever `Q` is, so the stream stays
/// aligned across models; deterministic for a given stream state.
pub fn sample_process_noise(q: &Cov, rng: &mut Stream) -> State {
    let l = psd_factor(q);
    let mut xi = State::zeros();
    for v in xi.iter_mut() {
        *v = standard_normal(rng);
    }
    l * xi
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * (1.0 + b.abs())
    }

    #[test]
    fn ca_matrices_match_formulas() {
        let m = ConstantAcceleration { q: 2.0 };
        // T = 1: F(px,vx) = 1, F(px,ax) = 1/2; Q(px,px) = 2/20 = 0.1,
        // Q(px,vx) = 2/8 = 0.25, Q(vx,ax) = 2/2 = 1, Q(ax,ax) = 2.
        let f = m.transition(1.0);
        let q = m.process_noise(1.0);
        assert!(close(f[(0, 2)], 1.0) && close(f[(0, 4)], 0.5) && close(f[(2, 4)], 1.0));
        assert!(close(f[(1, 3)], 1.0) && close(f[(1, 5)], 0.5));
        assert!(close(q[(0, 0)], 0.1) && close(q[(0, 2)], 0.25) && close(q[(2, 4)], 1.0));
        assert!(close(q[(4, 4)], 2.0) && close(q[(1, 1)], 0.1) && close(q[(3, 5)], 1.0));
        // T = 0.5: F(px,vx) = 0.5, F(px,ax) = 0.125; Q(px,px) = 2·0.03125/20
        // = 0.003125, Q(px,ax) = 2·0.125/6 = 1/24, Q(vx,vx) = 2·0.125/3 = 1/12,
        // Q(vy,ay) = 2·0.25/2 = 0.25, Q(ay,ay) = 1.
        let f = m.transition(0.5);
        let q = m.process_noise(0.5);
        assert!(close(f[(0, 2)], 0.5) && close(f[(0, 4)], 0.125) && close(f[(3, 5)], 0.5));
        assert!(close(q[(0, 0)], 0.003125) && close(q[(0, 4)], 1.0 / 24.0));
        assert!(close(q[(2, 2)], 1.0 / 12.0) && close(q[(3, 5)], 0.25));
        assert!(close(q[(5, 5)], 1.0));
        // The two axes never couple.
        for i in (0..NX).step_by(2) {
            for j in (1..NX).step_by(2) {
                assert_eq!(f[(i, j)], 0.0);
                assert_eq!(q[(i, j)], 0.0);
            }
        }
    }

    #[test]
    fn cv_matrices_match_formulas() {
        let m = ConstantVelocity { q: 3.0 };
        // T = 0.5: F(px,vx) = 0.5; Q(px,px) = 3·0.125/3 = 0.125,
        // Q(px,vx) = 3·0.25/2 = 0.375, Q(vx,vx) = 1.5.
        let f = m.transition(0.5);
        let q = m.process_noise(0.5);
        assert!(close(f[(0, 2)], 0.5) && close(f[(1, 3)], 0.5) && close(f[(0, 0)], 1.0));
        assert!(close(q[(0, 0)], 0.125) && close(q[(0, 2)], 0.375) && close(q[(2, 2)], 1.5));
        assert!(close(q[(1, 3)], 0.375) && close(q[(3, 3)], 1.5));
        for k in 4..NX {
            for j in 0..NX {
                assert_eq!(f[(k, j)], 0.0);
                assert_eq!(f[(j, k)], 0.0);
                assert_eq!(q[(k, j)], 0.0);
                assert_eq!(q[(j, k)], 0.0);
            }
        }
    }

    #[test]
    fn q_is_symmetric_psd() {
        let models = [
            Motion::Ca(ConstantAcceleration { q: 0.7 }),
            Motion::Cv(ConstantVelocity { q: 0.7 }),
        ];
        for m in models {
            for dt in [0.1, 0.5, 1.0, 2.0] {
                let q = m.process_noise(dt);
                assert_eq!(q, q.transpose());
                let eig = q.symmetric_eigen();
                let max = eig.eigenvalues.max();
                assert!(eig.eigenvalues.min() >= -1e-12 * max, "{m:?} dt {dt}");
                // The pivot-skipping factor reproduces Q.
                let l = psd_factor(&q);
                assert!((l * l.transpose() - q).abs().max() <= 1e-12 * max);
            }
        }
    }

    #[test]
    fn cv_keeps_acceleration_at_zero() {
        let m = Motion::Cv(ConstantVelocity { q: 0.5 });
        let (f, q) = (m.transition(1.0), m.process_noise(1.0));
        let mut rng = stream(3, "model-test", 0);
        let mut x = State::new(0.0, 0.0, 1.0, 2.0, 0.3, -0.4);
        for _ in 0..20 {
            x = f * x + sample_process_noise(&q, &mut rng);
            assert_eq!((x[4], x[5]), (0.0, 0.0));
        }
        assert_eq!(m.state_dim_used(), 4);
        assert_eq!(
            Motion::Ca(ConstantAcceleration { q: 0.5 }).state_dim_used(),
            6
        );
    }

    #[test]
    fn process_noise_sampling_is_deterministic_and_has_covariance_q() {
        let q = ConstantAcceleration { q: 0.2 }.process_noise(1.0);
        let a = sample_process_noise(&q, &mut stream(5, "model-test", 1));
        let b = sample_process_noise(&q, &mut stream(5, "model-test", 1));
        assert_eq!(a, b);
        // 20 000 draws: the sample covariance entry (i,j) has standard error
        // sqrt((Q_ii Q_jj + Q_ij²)/n); allow 5 of them.
        let n = 20_000;
        let mut rng = stream(5, "model-test", 2);
        let mut s = Cov::zeros();
        for _ in 0..n {
            let v = sample_process_noise(&q, &mut rng);
            s += v * v.transpose();
        }
        s /= n as f64;
        for i in 0..NX {
            for j in 0..NX {
                let se = ((q[(i, i)] * q[(j, j)] + q[(i, j)].powi(2)) / n as f64).sqrt();
                assert!((s[(i, j)] - q[(i, j)]).abs() < 5.0 * se, "({i},{j})");
            }
        }
    }
}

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
//!   docs/model.md "Target", the default.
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

    /// Every entry of `got` against a matrix written out by hand, rows in
    /// the interleaved order `[px, py, vx, vy, ax, ay]`.
    fn assert_entrywise(got: &Cov, want: [[f64; NX]; NX], what: &str) {
        for (i, row) in want.iter().enumerate() {
            for (j, &w) in row.iter().enumerate() {
                assert!(
                    close(got[(i, j)], w),
                    "{what} ({i},{j}): {} != {w}",
                    got[(i, j)]
                );
            }
        }
    }

    // Derivation of the hand-written matrices below. Per axis the CA state
    // (p, v, a) obeys ẋ = A x + b j with A the shift (ṗ = v, v̇ = a), b =
    // (0, 0, 1) and j white jerk of intensity q. A³ = 0, so
    // F = e^{AT} = I + AT + A²T²/2 = [[1, T, T²/2], [0, 1, T], [0, 0, 1]],
    // and Q = q ∫₀ᵀ e^{Aτ} b bᵀ e^{Aᵀτ} dτ with e^{Aτ} b = (τ²/2, τ, 1):
    // ∫ τ⁴/4 = T⁵/20, ∫ τ³/2 = T⁴/8, ∫ τ²/2 = T³/6, ∫ τ² = T³/3, ∫ τ = T²/2,
    // ∫ 1 = T. With q = 2:
    //   T = 1:   F = [[1, 1, 1/2], [0, 1, 1], [0, 0, 1]],
    //            Q = [[1/10, 1/4, 1/3], [1/4, 2/3, 1], [1/3, 1, 2]];
    //   T = 1/2: F = [[1, 1/2, 1/8], [0, 1, 1/2], [0, 0, 1]],
    //            Q = [[1/320, 1/64, 1/24], [1/64, 1/12, 1/4], [1/24, 1/4, 1]].
    // The CV axis (p, v) is the same with A = [[0, 1], [0, 0]], b = (0, 1):
    // F = [[1, T], [0, 1]], Q = q [[T³/3, T²/2], [T²/2, T]]; with q = 3,
    //   T = 1:   Q = [[1, 3/2], [3/2, 3]];   T = 1/2: Q = [[1/8, 3/8], [3/8, 3/2]];
    // its acceleration rows and columns are zero. Each per-axis matrix sits
    // on both axes of the interleaved state; the axes never couple.
    #[rustfmt::skip]
    #[test]
    fn ca_matrices_match_hand_derivation() {
        let m = ConstantAcceleration { q: 2.0 };
        let (h, e, t3) = (0.5, 0.125, 1.0 / 3.0);
        assert_entrywise(&m.transition(1.0), [
            [1.0, 0.0, 1.0, 0.0, h,   0.0],
            [0.0, 1.0, 0.0, 1.0, 0.0, h  ],
            [0.0, 0.0, 1.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0, 0.0, 1.0],
            [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        ], "F(T=1)");
        assert_entrywise(&m.process_noise(1.0), [
            [0.1,  0.0,  0.25,     0.0,      t3,  0.0],
            [0.0,  0.1,  0.0,      0.25,     0.0, t3 ],
            [0.25, 0.0,  2.0 * t3, 0.0,      1.0, 0.0],
            [0.0,  0.25, 0.0,      2.0 * t3, 0.0, 1.0],
            [t3,   0.0,  1.0,      0.0,      2.0, 0.0],
            [0.0,  t3,   0.0,      1.0,      0.0, 2.0],
        ], "Q(T=1)");
        assert_entrywise(&m.transition(0.5), [
            [1.0, 0.0, h,   0.0, e,   0.0],
            [0.0, 1.0, 0.0, h,   0.0, e  ],
            [0.0, 0.0, 1.0, 0.0, h,   0.0],
            [0.0, 0.0, 0.0, 1.0, 0.0, h  ],
            [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        ], "F(T=1/2)");
        let (a, b, c, d) = (1.0 / 320.0, 1.0 / 64.0, 1.0 / 24.0, 1.0 / 12.0);
        assert_entrywise(&m.process_noise(0.5), [
            [a,   0.0, b,    0.0,  c,    0.0 ],
            [0.0, a,   0.0,  b,    0.0,  c   ],
            [b,   0.0, d,    0.0,  0.25, 0.0 ],
            [0.0, b,   0.0,  d,    0.0,  0.25],
            [c,   0.0, 0.25, 0.0,  1.0,  0.0 ],
            [0.0, c,   0.0,  0.25, 0.0,  1.0 ],
        ], "Q(T=1/2)");
    }

    #[rustfmt::skip]
    #[test]
    fn cv_matrices_match_hand_derivation() {
        let m = ConstantVelocity { q: 3.0 };
        for (t, q) in [(1.0, [1.0, 1.5, 3.0]), (0.5, [0.125, 0.375, 1.5])] {
            assert_entrywise(&m.transition(t), [
                [1.0, 0.0, t,   0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, t,   0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
                [0.0; 6],
                [0.0; 6],
            ], "Cv F");
            assert_entrywise(&m.process_noise(t), [
                [q[0], 0.0,  q[1], 0.0,  0.0, 0.0],
                [0.0,  q[0], 0.0,  q[1], 0.0, 0.0],
                [q[1], 0.0,  q[2], 0.0,  0.0, 0.0],
                [0.0,  q[1], 0.0,  q[2], 0.0, 0.0],
                [0.0; 6],
                [0.0; 6],
            ], "Cv Q");
        }
    }

    // The launch file's model reaches the filter through `Motion`: its Q must
    // be the wrapped model's. Same hand matrices as above: Ca with q = 2 at
    // T = 1 has per-axis Q = [[1/10, 1/4, 1/3], [1/4, 2/3, 1], [1/3, 1, 2]];
    // Cv with q = 3 at T = 1/2 has per-axis Q = [[1/8, 3/8], [3/8, 3/2]] and
    // zero acceleration rows and columns.
    #[rustfmt::skip]
    #[test]
    fn motion_dispatches_process_noise_to_its_model() {
        let t3 = 1.0 / 3.0;
        let ca = Motion::Ca(ConstantAcceleration { q: 2.0 });
        assert_entrywise(&ca.process_noise(1.0), [
            [0.1,  0.0,  0.25,     0.0,      t3,  0.0],
            [0.0,  0.1,  0.0,      0.25,     0.0, t3 ],
            [0.25, 0.0,  2.0 * t3, 0.0,      1.0, 0.0],
            [0.0,  0.25, 0.0,      2.0 * t3, 0.0, 1.0],
            [t3,   0.0,  1.0,      0.0,      2.0, 0.0],
            [0.0,  t3,   0.0,      1.0,      0.0, 2.0],
        ], "Motion::Ca Q(T=1)");
        let cv = Motion::Cv(ConstantVelocity { q: 3.0 });
        assert_entrywise(&cv.process_noise(0.5), [
            [0.125, 0.0,   0.375, 0.0,   0.0, 0.0],
            [0.0,   0.125, 0.0,   0.375, 0.0, 0.0],
            [0.375, 0.0,   1.5,   0.0,   0.0, 0.0],
            [0.0,   0.375, 0.0,   1.5,   0.0, 0.0],
            [0.0; 6],
            [0.0; 6],
        ], "Motion::Cv Q(T=1/2)");
        // And F through the enum likewise: Cv at T = 1/2 per axis
        // [[1, 1/2, 0], [0, 1, 0], [0, 0, 0]].
        assert_entrywise(&cv.transition(0.5), [
            [1.0, 0.0, 0.5, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.5, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
            [0.0; 6],
            [0.0; 6],
        ], "Motion::Cv F(T=1/2)");
    }

    // A small Q is still a real one: Ca with q = 1e-7 at T = 1 has per-axis
    // diagonal q·(1/20, 1/3, 1) = (5e-9, 3.3e-8, 1e-7), so the largest
    // diagonal entry is 1e-7 and the round-off tolerance 1e-12·1e-7 = 1e-19.
    // The first pivot is 5e-9, far above it: no direction may be dropped, and
    // Q is positive definite (q > 0, T > 0), so L Lᵀ must give Q back to
    // round-off and every pivot L[j,j] must be positive.
    #[test]
    fn psd_factor_keeps_every_direction_of_a_small_q() {
        let q = ConstantAcceleration { q: 1e-7 }.process_noise(1.0);
        let l = psd_factor(&q);
        for j in 0..NX {
            assert!(l[(j, j)] > 0.0, "pivot {j} dropped");
        }
        // L[0,0] = √(5e-9) exactly the position variance's root.
        assert!(close(l[(0, 0)], 5e-9f64.sqrt()));
        assert!((l * l.transpose() - q).abs().max() <= 1e-12 * 1e-7);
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

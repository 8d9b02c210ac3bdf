//! Track-level fusion beside the paper's measurement exchange
//! (docs/model.md, "Track fusion"): `[fusion] mode = "tracks"` lets a UAV
//! send its own track of a target (mean, covariance and the step it is of)
//! over an active link, and a receiver fuses it with covariance
//! intersection (Julier and Uhlmann, "A non-divergent estimation algorithm
//! in the presence of unknown correlations", ACC 1997):
//!
//! ```text
//! P⁻¹ = ω P_a⁻¹ + (1 − ω) P_b⁻¹,   x = P (ω P_a⁻¹ a + (1 − ω) P_b⁻¹ b),
//! ```
//!
//! with ω ∈ [0, 1] minimising the position trace of P ([`intersect`]).
//! Whatever the correlation between the
//! two estimates, the result is consistent (its P is no smaller than the
//! true error covariance when each input's is not): a track that went
//! round a loop of UAVs and came back, or two UAVs' tracks built from the
//! same shared fixes, are never counted twice in the way a Kalman update
//! of one with the other would count them.
//!
//! Nothing here allocates or reads a clock; the agent's step
//! (`crate::step::Agent`) decides what to send and when to fuse.

use crate::config::error::ConfigError;
use crate::filter::{self, Gaussian};
use crate::linalg::{Cov, Mat2, NX, State};
use crate::model::{Motion, TransitionModel};
use crate::sensor::SensorModel;

pub use crate::config::{FusionCfg, FusionMode, TRACK_COST};

/// The oldest track a receiver takes, in steps (it predicts the track
/// over its age, a step at a time).
pub const MAX_TRACK_AGE: u64 = 1000;

/// Validated `[fusion]`, with what the receivers check tracks against.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fusion {
    pub mode: FusionMode,
    pub track_cost: f64,
    pub send_threshold: f64,
    pub track_period: u64,
    pub picture_weight: f64,
    /// The least eigenvalue of a track's position covariance that any
    /// fusion of real fixes can reach ([`track_floor`]), m²; 0 in
    /// measurements mode.
    pub floor: f64,
}

impl Fusion {
    /// Check `[fusion]`; the floor needs the run's models and size.
    pub fn from_cfg(
        file: &str,
        c: &FusionCfg,
        floor: impl FnOnce() -> f64,
    ) -> Result<Fusion, ConfigError> {
        let bad = |key: &str, reason: String| ConfigError::Invalid {
            file: file.into(),
            key: format!("fusion.{key}"),
            reason,
            at: None,
        };
        if !(c.track_cost.is_finite() && c.track_cost >= 0.0) {
            return Err(bad(
                "track-cost",
                format!("must be a finite number >= 0, got {}", c.track_cost),
            ));
        }
        if !(0.0..1.0).contains(&c.send_threshold) {
            return Err(bad(
                "send-threshold",
                format!("must be in [0, 1), got {}", c.send_threshold),
            ));
        }
        if !(c.picture_weight.is_finite() && c.picture_weight >= 0.0) {
            return Err(bad(
                "picture-weight",
                format!("must be a finite number >= 0, got {}", c.picture_weight),
            ));
        }
        if c.track_period == 0 || c.track_period > MAX_TRACK_AGE {
            return Err(bad(
                "track-period",
                format!(
                    "must be from 1 to {MAX_TRACK_AGE} steps, got {}",
                    c.track_period
                ),
            ));
        }
        Ok(Fusion {
            mode: c.mode,
            track_cost: c.track_cost,
            send_threshold: c.send_threshold,
            track_period: c.track_period,
            picture_weight: c.picture_weight,
            floor: match c.mode {
                FusionMode::Measurements => 0.0,
                FusionMode::Tracks => floor(),
            },
        })
    }
}

/// The least eigenvalue of a 2×2 symmetric matrix.
pub fn least_eigenvalue(m: &Mat2) -> f64 {
    let (a, d, b) = (m[(0, 0)], m[(1, 1)], 0.5 * (m[(0, 1)] + m[(1, 0)]));
    0.5 * (a + d) - ((0.5 * (a - d)).powi(2) + b * b).sqrt()
}

/// The iterations [`track_floor`] runs at most: beyond them (a run longer,
/// with a process noise so small that the bound still falls) no floor is
/// checked.
pub const FLOOR_ITERATIONS: u64 = 200_000;

/// A lower bound on the position covariance any UAV's track can have in a
/// run of `steps` steps of `n` UAVs: every UAV's fix at every step, each at
/// the sensor's best (R = (σθ·r0)² I, the least any fix has: σc = σθ·r ≤
/// σr and r ≥ r0), fused by one Kalman filter started from one such fix,
/// gives at each step the least covariance of all (the Riccati recursion is
/// monotone in the information it is given, and a real UAV's filter, or a
/// covariance intersection of such filters, has no more). Returned: half
/// the least eigenvalue of its position block over the run — half for the
/// filters' round-off and for starts the bound's start does not dominate —
/// or 0 when the bound has not settled within [`FLOOR_ITERATIONS`] steps
/// of a longer run.
pub fn track_floor(
    motion: &Motion,
    sensor: &SensorModel,
    filter: &crate::config::FilterCfg,
    n: usize,
    steps: u64,
    dt: f64,
) -> f64 {
    let (f, q) = (motion.transition(dt), motion.process_noise(dt));
    let best = (sensor.sigma_theta * sensor.r0).powi(2);
    let r_all = Mat2::identity() * (best / n.max(1) as f64);
    let mut p = Cov::zeros();
    p[(0, 0)] = best;
    p[(1, 1)] = best;
    let (sv, sa) = (
        filter.init_velocity_sd.powi(2),
        filter.init_acceleration_sd.powi(2),
    );
    let acc = if motion.state_dim_used() == 6 {
        sa
    } else {
        0.0
    };
    for (i, v) in [(2, sv), (3, sv), (4, acc), (5, acc)] {
        p[(i, i)] = v;
    }
    p = filter::update_cov(&p, &r_all);
    let mut prev = least_eigenvalue(&filter::position_cov(&p));
    let mut least = prev;
    for _ in 1..steps.min(FLOOR_ITERATIONS) {
        p = filter::update_cov(&filter::predict_cov(&p, &f, &q), &r_all);
        let now = least_eigenvalue(&filter::position_cov(&p));
        least = least.min(now);
        // Settled at the recursion's fixed point: every later step's
        // bound is this one.
        if (now - prev).abs() <= 1e-13 * now {
            return 0.5 * least;
        }
        prev = now;
    }
    if steps > FLOOR_ITERATIONS {
        0.0
    } else {
        0.5 * least
    }
}

/// Whether `p` is a covariance a track may carry in a run whose states
/// `dims..6` are unused (the cv model's accelerations): symmetric within
/// 1e-9 of its largest entry, exactly zero on the unused rows and columns,
/// and positive definite on the used block.
pub fn valid_covariance(p: &Cov, dims: usize) -> bool {
    let scale = p.abs().max();
    for i in 0..NX {
        for j in 0..i {
            if (p[(i, j)] - p[(j, i)]).abs() > 1e-9 * scale {
                return false;
            }
        }
        if i >= dims && (0..NX).any(|j| p[(i, j)] != 0.0 || p[(j, i)] != 0.0) {
            return false;
        }
    }
    padded(p, dims).cholesky().is_some() && (0..dims).all(|i| p[(i, i)] > 0.0)
}

/// `p` with its unused states' variances set to 1, so that the whole 6×6
/// matrix is positive definite and the used block's inverse is the inverse's
/// used block (the unused states are decoupled).
fn padded(p: &Cov, dims: usize) -> Cov {
    let mut m = (p + p.transpose()) * 0.5;
    for i in dims..NX {
        m[(i, i)] = 1.0;
    }
    m
}

/// The information matrix of `p` (padded), or None unless it is positive
/// definite.
fn information(p: &Cov, dims: usize) -> Option<Cov> {
    padded(p, dims).cholesky().map(|c| c.inverse())
}

/// Bisection steps over ω: the bracket halves each, to 2⁻⁶⁰ of [0, 1].
const BISECTIONS: usize = 60;

/// The covariance intersection of `a` and `b` over the used states
/// `0..dims` (6 for ca, 4 for cv): the fused estimate and ω, the weight of
/// `a`. Any ω ∈ [0, 1] is consistent; ω minimises the position trace of P
/// (what the planner's f̃track and the scores weigh): P(ω) = Y(ω)⁻¹ with
/// Y(ω) = ω Y_a + (1 − ω) Y_b, tr(P_pos) convex in ω, its derivative
/// −tr(H P D P Hᵀ), D = Y_a − Y_b, rising with ω. ω = 0 or 1 when the
/// derivative has one sign over [0, 1] (then one estimate adds nothing and
/// is left out exactly), else its root, by bisection. The determinant, the
/// textbook criterion, would trade position for velocity: a peer's track
/// with a better velocity and a worse position could make a follower's
/// position worse (measured: docs/model.md, "Track fusion"). None if
/// either covariance is not positive definite.
pub fn intersect(a: &Gaussian, b: &Gaussian, dims: usize) -> Option<(Gaussian, f64)> {
    let (ya, yb) = (information(&a.cov, dims)?, information(&b.cov, dims)?);
    let info = |w: f64| ya * w + yb * (1.0 - w);
    let diff = ya - yb;
    // −d/dω tr(P_pos): positive while more of a still helps.
    let gain = |w: f64| {
        info(w).cholesky().map_or(0.0, |c| {
            let p = c.inverse();
            let pdp = p * diff * p;
            pdp[(0, 0)] + pdp[(1, 1)]
        })
    };
    let w = if gain(0.0) <= 0.0 {
        0.0
    } else if gain(1.0) >= 0.0 {
        1.0
    } else {
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for _ in 0..BISECTIONS {
            let mid = 0.5 * (lo + hi);
            if gain(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    };
    let y = info(w);
    let p = y.cholesky()?.inverse();
    let mut cov = (p + p.transpose()) * 0.5;
    let mean: State = cov * (ya * a.mean * w + yb * b.mean * (1.0 - w));
    for i in dims..NX {
        cov.row_mut(i).fill(0.0);
        cov.column_mut(i).fill(0.0);
    }
    let mut mean = mean;
    for i in dims..NX {
        // The unused states stay what both inputs say they are (zero
        // variance: no information either way; the mean of a).
        mean[i] = a.mean[i];
    }
    Some((Gaussian { mean, cov }, w))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ConstantAcceleration, ConstantVelocity};

    fn diag(d: [f64; 6]) -> Cov {
        Cov::from_diagonal(&State::from(d))
    }

    fn gauss(mean: [f64; 6], cov: Cov) -> Gaussian {
        Gaussian {
            mean: State::from(mean),
            cov,
        }
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1.0)
    }

    #[test]
    fn intersection_of_scalar_like_estimates_by_hand() {
        // Every state independent, a: variance 1 on each, b: 4 on each,
        // means 0 and 3 in px. det P(ω) = Π 1/(ω + (1−ω)/4) is least at
        // ω = 1 (b adds nothing CI can prove is independent): P = a's, x =
        // a's. CI never does better than the better input when one
        // dominates the other.
        let a = gauss([0.0; 6], diag([1.0; 6]));
        let b = gauss([3.0, 0.0, 0.0, 0.0, 0.0, 0.0], diag([4.0; 6]));
        let (g, w) = intersect(&a, &b, 6).unwrap();
        assert_eq!(w, 1.0);
        assert_eq!(g.cov, a.cov);
        assert_eq!(g.mean, a.mean);
        // And symmetric: b first gives ω = 0.
        let (h, w) = intersect(&b, &a, 6).unwrap();
        assert_eq!((w, h.cov), (0.0, a.cov));
    }

    #[test]
    fn intersection_of_crossed_ellipses_by_hand() {
        // Position only matters: a is sharp in x (1) and loose in y (100),
        // b the other way round; the other states equal (1) in both.
        // det of the information: (ω + (1−ω)/100)·(ω/100 + (1−ω)) · 1,
        // symmetric about ω = 1/2, where it is its largest: each position
        // variance 1/(0.5 + 0.005) = 1/0.505 ≈ 1.980. Means: a at x = 0,
        // y = 0; b at x = 10, y = 10: x = P_xx (0.5·1·0 + 0.5·0.01·10) =
        // 0.05/0.505 ≈ 0.099; y likewise 0.5·1·10/0.505 ≈ 9.901.
        let a = gauss([0.0; 6], diag([1.0, 100.0, 1.0, 1.0, 1.0, 1.0]));
        let b = gauss(
            [10.0, 10.0, 0.0, 0.0, 0.0, 0.0],
            diag([100.0, 1.0, 1.0, 1.0, 1.0, 1.0]),
        );
        let (g, w) = intersect(&a, &b, 6).unwrap();
        assert!(close(w, 0.5, 1e-9), "{w}");
        assert!(close(g.cov[(0, 0)], 1.0 / 0.505, 1e-9), "{}", g.cov);
        assert!(close(g.cov[(1, 1)], 1.0 / 0.505, 1e-9));
        assert!(close(g.cov[(2, 2)], 1.0, 1e-9));
        assert!(close(g.mean[0], 0.05 / 0.505, 1e-9), "{}", g.mean);
        assert!(close(g.mean[1], 5.0 / 0.505, 1e-9));
    }

    #[test]
    fn the_sharper_position_is_kept_whatever_the_velocity() {
        // a: position variance 1, velocity 100; b: position 2, velocity 1;
        // accelerations 1 in both. tr P_pos(ω) = 2/(ω + (1−ω)/2) is least
        // at ω = 1: a's position (1 each) is kept. (ln det would be
        // largest at ω = 0.005/0.99 ≈ 0.00505: 2 ln(0.5 + 0.5ω) +
        // 2 ln(1 − 0.99ω), its derivative 0 there — position variance
        // 1/(0.5 + 0.5ω) ≈ 1.99, nearly b's.)
        let a = gauss([0.0; 6], diag([1.0, 1.0, 100.0, 100.0, 1.0, 1.0]));
        let b = gauss([1.0; 6], diag([2.0, 2.0, 1.0, 1.0, 1.0, 1.0]));
        let (g, w) = intersect(&a, &b, 6).unwrap();
        assert_eq!(w, 1.0);
        assert_eq!((g.cov[(0, 0)], g.cov[(1, 1)]), (1.0, 1.0));
    }

    #[test]
    fn an_estimate_fused_with_itself_is_itself() {
        // The loop case: a track that comes back unchanged adds nothing.
        let mut cov = diag([4.0, 9.0, 1.0, 2.0, 0.1, 0.2]);
        cov[(0, 2)] = 1.0;
        cov[(2, 0)] = 1.0;
        let a = gauss([1.0, 2.0, 3.0, 4.0, 0.1, 0.2], cov);
        let (g, _) = intersect(&a, &a, 6).unwrap();
        for (x, y) in g.cov.iter().zip(a.cov.iter()) {
            assert!(close(*x, *y, 1e-12), "{} vs {}", g.cov, a.cov);
        }
        for (x, y) in g.mean.iter().zip(a.mean.iter()) {
            assert!(close(*x, *y, 1e-12));
        }
    }

    #[test]
    fn cv_tracks_keep_their_zero_acceleration_states() {
        // States 4, 5 unused (exactly zero rows): the crossed case of the
        // test above on the used block, the unused ones left zero.
        let mut ca = diag([1.0, 100.0, 1.0, 1.0, 0.0, 0.0]);
        let mut cb = diag([100.0, 1.0, 1.0, 1.0, 0.0, 0.0]);
        ca[(4, 4)] = 0.0;
        cb[(5, 5)] = 0.0;
        let a = gauss([0.0; 6], ca);
        let b = gauss([10.0, 10.0, 0.0, 0.0, 0.0, 0.0], cb);
        assert!(valid_covariance(&a.cov, 4));
        assert!(!valid_covariance(&a.cov, 6), "singular in 6 dims");
        let (g, w) = intersect(&a, &b, 4).unwrap();
        assert!(close(w, 0.5, 1e-9));
        assert!(close(g.cov[(0, 0)], 1.0 / 0.505, 1e-9));
        assert!((4..6).all(|i| g.cov.row(i).iter().all(|&v| v == 0.0)));
        assert!(g.mean.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn covariances_a_track_may_not_carry() {
        let good = diag([4.0, 4.0, 1.0, 1.0, 0.1, 0.1]);
        assert!(valid_covariance(&good, 6));
        let mut asym = good;
        asym[(0, 1)] = 0.5;
        assert!(!valid_covariance(&asym, 6));
        let mut indefinite = good;
        indefinite[(0, 1)] = 5.0;
        indefinite[(1, 0)] = 5.0;
        assert!(!valid_covariance(&indefinite, 6));
        // A cv track with something on an unused state.
        let mut leak = diag([4.0, 4.0, 1.0, 1.0, 0.0, 0.0]);
        leak[(4, 4)] = 1e-3;
        assert!(!valid_covariance(&leak, 4));
    }

    #[test]
    fn least_eigenvalue_by_hand() {
        // [[2, 1], [1, 2]]: eigenvalues 1 and 3.
        assert!(close(
            least_eigenvalue(&Mat2::new(2.0, 1.0, 1.0, 2.0)),
            1.0,
            1e-15
        ));
        assert_eq!(least_eigenvalue(&Mat2::new(5.0, 0.0, 0.0, 3.0)), 3.0);
    }

    #[test]
    fn the_floor_is_below_a_centralized_filter_of_real_fixes() {
        // A filter that fuses n UAVs' fixes at the sensor's best geometry
        // (r0, cross-range only) reaches the floor's recursion exactly;
        // any real fix is worse (σr > σc), so a real centralized filter,
        // run as long, stays above twice the floor. Three UAVs at 30 m and
        // 50 m (< r0 = 50: r = r0) from a static target, 150 steps.
        let sensor = SensorModel {
            r0: 50.0,
            ..SensorModel::default()
        };
        let cfg = crate::config::FilterCfg::default();
        for motion in [
            Motion::Ca(ConstantAcceleration { q: 1e-4 }),
            Motion::Cv(ConstantVelocity { q: 1e-2 }),
        ] {
            let floor = track_floor(&motion, &sensor, &cfg, 3, 150, 1.0);
            assert!(floor > 0.0);
            let (f, q) = (motion.transition(1.0), motion.process_noise(1.0));
            let at = [
                crate::linalg::Vec2::new(30.0, 0.0),
                crate::linalg::Vec2::new(0.0, 50.0),
                crate::linalg::Vec2::new(-50.0, 0.0),
            ];
            let target = crate::linalg::Vec2::zeros();
            let mut p = Cov::zeros();
            let r0 = sensor.covariance(at[0], target);
            p.fixed_view_mut::<2, 2>(0, 0).copy_from(&r0);
            let acc = if motion.state_dim_used() == 6 {
                1.0
            } else {
                0.0
            };
            for (i, v) in [(2, 900.0), (3, 900.0), (4, acc), (5, acc)] {
                p[(i, i)] = v;
            }
            let mut least = f64::INFINITY;
            for k in 0..150 {
                if k > 0 {
                    p = filter::predict_cov(&p, &f, &q);
                }
                for s in &at[usize::from(k == 0)..] {
                    p = filter::update_cov(&p, &sensor.covariance(*s, target));
                }
                least = least.min(least_eigenvalue(&filter::position_cov(&p)));
            }
            assert!(least >= 2.0 * floor, "{least} vs floor {floor}");
        }
    }
}

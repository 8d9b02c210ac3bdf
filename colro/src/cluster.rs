//! Target clustering, paper II-B: the Bhattacharyya distance of eq. (9)
//! between two target estimates, and single-linkage clusters of the targets
//! under a threshold R (the paper's matrix `C^i_k`, here one bitmask of
//! target ids per cluster).
//!
//! Decisions:
//!
//! * **Eq. (9) is taken on the position marginal** `(p̂, P_pos)` of each
//!   estimate, not on the full 6-state Gaussian. (1) Clusters decide where
//!   sub-swarms fly, which is a matter of where the targets are, not of how
//!   alike their velocities are. (2) With the `cv` motion model the 6-state
//!   covariance is exactly zero on the acceleration block (`filter.rs`), so
//!   the determinants of eq. (9) on the full state are 0 and its logarithm
//!   undefined; the 2×2 position block of a running filter is always
//!   positive definite.
//! * **Scale.** For equal isotropic covariances `σ²I` the log term vanishes
//!   and `b = d²/(8σ²)`, `d` the distance of the means: R = 2 links two
//!   targets 4σ apart. The log term grows when the two covariances differ in
//!   size or shape, so two estimates with the same mean but very different
//!   confidence are "far" too.
//! * **Invalid input.** [`bhattacharyya`] returns `f64::INFINITY` (never NaN)
//!   when a mean or covariance entry is not finite, when either covariance
//!   is not positive definite (its symmetric part is used), or when the
//!   arithmetic overflows: such a pair is never linked under a finite R.
//! * **Linkage** (the paper: "a target is added to an existing cluster if it
//!   is within the R distance of any target of the cluster"): targets `l`
//!   and `h` are linked when `b_lh ≤ R`, and a cluster is a connected
//!   component of that graph (chain linkage). A NaN R links nothing.
//!   `R = ∞` links every pair with an estimate, invalid ones included.

use crate::filter::{Gaussian, position_cov};
use crate::linalg::{Mat2, Vec2};

/// Determinant of the symmetric part of `p` if that part is positive
/// definite (both leading minors > 0), else `None`.
fn pd_det(p: &Mat2) -> Option<f64> {
    let off = 0.5 * (p[(0, 1)] + p[(1, 0)]);
    let det = p[(0, 0)] * p[(1, 1)] - off * off;
    // `!(x > 0)` also rejects NaN.
    (p[(0, 0)] > 0.0 && det > 0.0 && det.is_finite()).then_some(det)
}

/// Eq. (9) on two position marginals:
/// `b = 1/8 dᵀ P̄⁻¹ d + 1/2 ln(det P̄ / √(det Pa · det Pb))`, `d = a − b`,
/// `P̄ = (Pa + Pb)/2`. Symmetric in its two arguments bit for bit, and ≥ 0.
/// Returns `f64::INFINITY` for non-finite input, a covariance that is not
/// positive definite, or overflow (module doc).
pub fn bhattacharyya(a_mean: Vec2, a_cov: &Mat2, b_mean: Vec2, b_cov: &Mat2) -> f64 {
    let finite = a_mean
        .iter()
        .chain(b_mean.iter())
        .chain(a_cov.iter())
        .chain(b_cov.iter())
        .all(|v| v.is_finite());
    if !finite {
        return f64::INFINITY;
    }
    let (Some(det_a), Some(det_b)) = (pd_det(a_cov), pd_det(b_cov)) else {
        return f64::INFINITY;
    };
    let bar = (a_cov + b_cov) * 0.5;
    // The mean of two PD matrices is PD, so only overflow can fail here.
    let Some(det_bar) = pd_det(&bar) else {
        return f64::INFINITY;
    };
    let off = 0.5 * (bar[(0, 1)] + bar[(1, 0)]);
    let d = a_mean - b_mean;
    // dᵀ P̄⁻¹ d with the closed-form 2×2 inverse [p11, −p01; −p01, p00]/det.
    let maha =
        (d[0] * d[0] * bar[(1, 1)] - 2.0 * d[0] * d[1] * off + d[1] * d[1] * bar[(0, 0)]) / det_bar;
    // The log of the ratio as a difference of logs: no overflow of the
    // product det Pa · det Pb.
    let log_term = 0.5 * (det_bar.ln() - 0.5 * (det_a.ln() + det_b.ln()));
    let b = maha / 8.0 + log_term;
    if b.is_nan() {
        return f64::INFINITY;
    }
    // Both terms are ≥ 0 in exact arithmetic (det P̄ ≥ √(det Pa det Pb));
    // clamp the round-off below zero.
    b.max(0.0)
}

/// Eq. (9) as if both estimates were as sharp as the sharper one (the
/// smaller position trace): `1/8 dᵀ P_s⁻¹ d`, the log term then 0
/// (`clustering.distance = "sharper"`). A target known only loosely is
/// then as far from a well-known one as its mean says, seen with the
/// well-known one's precision: it cannot join a cluster across kilometres
/// because its own covariance is kilometre-wide. `f64::INFINITY` as
/// [`bhattacharyya`] for invalid input.
pub fn sharper(a_mean: Vec2, a_cov: &Mat2, b_mean: Vec2, b_cov: &Mat2) -> f64 {
    let p = if a_cov.trace() <= b_cov.trace() {
        a_cov
    } else {
        b_cov
    };
    bhattacharyya(a_mean, p, b_mean, p)
}

/// The distance the clusters link targets by (`clustering.distance`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Distance {
    /// Eq. (9) as the paper writes it.
    #[default]
    Bhattacharyya,
    /// [`sharper`].
    Sharper,
}

/// The position marginal `(p̂, P_pos)` of a target estimate: what eq. (9)
/// is evaluated on here.
pub fn position_marginal(g: &Gaussian) -> (Vec2, Mat2) {
    (g.mean.fixed_rows::<2>(0).into_owned(), position_cov(&g.cov))
}

/// Single-linkage clusters of the targets that have an estimate
/// (`estimates[l]` is target `l`'s, `None` if this UAV has none): `l` and
/// `h` are linked when `bhattacharyya(l, h) ≤ threshold`, and a cluster is
/// a connected component. Each cluster is a bitmask of target ids (bit
/// `l`); clusters are ordered by their lowest target id. A target without
/// an estimate belongs to no cluster; every target with one belongs to
/// exactly one. Deterministic. Panics with more than 64 targets (the width
/// of the mask; `config::MAX_TARGETS` is 16).
pub fn clusters(estimates: &[Option<Gaussian>], threshold: f64, distance: Distance) -> Vec<u64> {
    let dist = match distance {
        Distance::Bhattacharyya => bhattacharyya,
        Distance::Sharper => sharper,
    };
    let m = estimates.len();
    assert!(m <= 64, "clusters: {m} targets, a u64 mask holds 64");
    let marginals: Vec<Option<(Vec2, Mat2)>> = estimates
        .iter()
        .map(|e| e.as_ref().map(position_marginal))
        .collect();
    // adj[l]: bit h set when l and h are linked (each pair computed once, so
    // the graph is symmetric by construction).
    let mut adj = [0u64; 64];
    for l in 0..m {
        let Some((ml, pl)) = marginals[l] else {
            continue;
        };
        for h in (l + 1)..m {
            let Some((mh, ph)) = marginals[h] else {
                continue;
            };
            if dist(ml, &pl, mh, &ph) <= threshold {
                adj[l] |= 1 << h;
                adj[h] |= 1 << l;
            }
        }
    }
    let mut out = Vec::new();
    let mut assigned = 0u64;
    // Seeds in increasing id order: the lowest id of each cluster seeds it,
    // which gives the ordering.
    for (l, marginal) in marginals.iter().enumerate() {
        if marginal.is_none() || assigned & (1 << l) != 0 {
            continue;
        }
        let mut comp = 1u64 << l;
        let mut frontier = comp;
        while frontier != 0 {
            let mut next = 0u64;
            let mut f = frontier;
            while f != 0 {
                let h = f.trailing_zeros() as usize;
                f &= f - 1;
                next |= adj[h];
            }
            frontier = next & !comp;
            comp |= next;
        }
        assigned |= comp;
        out.push(comp);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::{Cov, State};
    use crate::rng::{standard_normal, stream};

    fn diag(a: f64, b: f64) -> Mat2 {
        Mat2::new(a, 0.0, 0.0, b)
    }

    /// An estimate at `(x, y)` with position covariance `p` and some
    /// velocity/acceleration content that must not matter.
    fn est(x: f64, y: f64, p: Mat2) -> Option<Gaussian> {
        let mut cov = Cov::from_diagonal(&State::new(1.0, 1.0, 4.0, 4.0, 0.0, 0.0));
        cov.fixed_view_mut::<2, 2>(0, 0).copy_from(&p);
        Some(Gaussian {
            mean: State::new(x, y, 3.0, -1.0, 0.0, 0.0),
            cov,
        })
    }

    #[test]
    fn sharper_sees_both_with_the_better_covariance() {
        // a known to 1 m² per axis, b to 6400 m² (σ = 80 m), 2 km apart on
        // x. Eq. 9: P̄ = diag(3200.5, 3200.5), term1 = 2000²/(8·3200.5) ≈
        // 156.2, term2 = ½ ln(3200.5² / √(1·6400²)) = ½ ln(1600.5) ≈ 3.69:
        // b ≈ 159.9 — under R = 500, so the two cluster though 2 km apart.
        // Sharper: 2000²/(8·1) = 500 000, far beyond it.
        let (pa, pb) = (diag(1.0, 1.0), diag(6400.0, 6400.0));
        let (a, b) = (Vec2::new(0.0, 0.0), Vec2::new(2000.0, 0.0));
        let eq9 = 2000f64.powi(2) / (8.0 * 3200.5) + 0.5 * (3200.5f64.powi(2) / 6400.0).ln();
        assert!((bhattacharyya(a, &pa, b, &pb) - eq9).abs() < 1e-9 * eq9);
        assert!(eq9 < 500.0);
        assert_eq!(sharper(a, &pa, b, &pb), 500_000.0);
        assert_eq!(sharper(b, &pb, a, &pa), 500_000.0, "symmetric");
        // Equal covariances: the same as eq. 9.
        assert_eq!(sharper(a, &pa, b, &pa), bhattacharyya(a, &pa, b, &pa));
        let e = [est(0.0, 0.0, pa), est(2000.0, 0.0, pb)];
        assert_eq!(clusters(&e, 500.0, Distance::Bhattacharyya), vec![0b11]);
        assert_eq!(clusters(&e, 500.0, Distance::Sharper), vec![0b01, 0b10]);
    }

    #[test]
    fn identical_distributions_give_zero() {
        let p = Mat2::new(3.0, 0.7, 0.7, 2.0);
        let m = Vec2::new(12.5, -3.0);
        assert_eq!(bhattacharyya(m, &p, m, &p), 0.0);
    }

    #[test]
    fn equal_covariances_give_an_eighth_of_mahalanobis() {
        // P = [[2,1],[1,2]]: det = 4 − 1 = 3, P⁻¹ = 1/3·[[2,−1],[−1,2]].
        // Means (1,1) and (2,3): d = (−1,−2),
        // d_M² = 1/3·(2·1 − 2·(−1)(−2)·1 + 2·4) = 1/3·(2 − 4 + 8) = 2,
        // so b = 2/8 = 0.25 (P̄ = P, the log term is ln 1 = 0).
        let p = Mat2::new(2.0, 1.0, 1.0, 2.0);
        let b = bhattacharyya(Vec2::new(1.0, 1.0), &p, Vec2::new(2.0, 3.0), &p);
        assert!((b - 0.25).abs() < 1e-15, "{b}");
        // Isotropic σ² = 4, d = (3,4), |d| = 5: b = 25/(8·4) = 0.78125.
        let p = diag(4.0, 4.0);
        let b = bhattacharyya(Vec2::new(0.0, 0.0), &p, Vec2::new(3.0, 4.0), &p);
        assert!((b - 0.78125).abs() < 1e-15, "{b}");
    }

    #[test]
    fn hand_computed_unequal_case() {
        // Pa = diag(1,4), Pb = diag(9,4), means 4 m apart on x.
        // P̄ = diag(5,4), det P̄ = 20, P̄⁻¹ = diag(1/5, 1/4);
        // term1 = 1/8 · 16/5 = 0.4.
        // det Pa = 4, det Pb = 36, √(4·36) = 12;
        // term2 = 0.5·ln(20/12) = 0.5·ln(5/3) = 0.5·0.5108256237659907 = 0.2554128118829954.
        // b = 0.6554128118829954.
        let (pa, pb) = (diag(1.0, 4.0), diag(9.0, 4.0));
        let b = bhattacharyya(Vec2::new(0.0, 7.0), &pa, Vec2::new(4.0, 7.0), &pb);
        assert!((b - 0.6554128118829954).abs() < 1e-14, "{b}");
        assert!((b - (0.4 + 0.5 * (20.0f64 / 12.0).ln())).abs() < 1e-15);
    }

    #[test]
    fn symmetric_and_matches_a_general_formula() {
        // Random SPD pairs against eq. 9 written with nalgebra's inverse and
        // determinant: a different code path for the same formula.
        let mut rng = stream(3, "cluster-test", 0);
        for _ in 0..100 {
            let mut g = || standard_normal(&mut rng);
            let a = Mat2::new(g(), g(), g(), g());
            let c = Mat2::new(g(), g(), g(), g());
            let pa = a * a.transpose() + Mat2::identity() * 0.1;
            let pb = c * c.transpose() + Mat2::identity() * 0.1;
            let (ma, mb) = (Vec2::new(g(), g()) * 5.0, Vec2::new(g(), g()) * 5.0);
            let bar = (pa + pb) / 2.0;
            let d = ma - mb;
            let reference = (d.transpose() * bar.try_inverse().unwrap() * d)[0] / 8.0
                + 0.5 * (bar.determinant() / (pa.determinant() * pb.determinant()).sqrt()).ln();
            let b = bhattacharyya(ma, &pa, mb, &pb);
            assert!(
                (b - reference).abs() < 1e-9 * (1.0 + reference),
                "{b} {reference}"
            );
            assert_eq!(b, bhattacharyya(mb, &pb, ma, &pa), "bit-for-bit symmetric");
        }
    }

    #[test]
    fn invalid_input_is_infinite_not_nan() {
        let p = diag(1.0, 1.0);
        let z = Vec2::zeros();
        let inf = f64::INFINITY;
        assert_eq!(bhattacharyya(Vec2::new(f64::NAN, 0.0), &p, z, &p), inf);
        assert_eq!(bhattacharyya(z, &p, Vec2::new(inf, 0.0), &p), inf);
        assert_eq!(bhattacharyya(z, &diag(1.0, -1.0), z, &p), inf);
        assert_eq!(bhattacharyya(z, &p, z, &Mat2::zeros()), inf);
        // Singular (rank 1) is not PD either.
        assert_eq!(bhattacharyya(z, &Mat2::new(1.0, 1.0, 1.0, 1.0), z, &p), inf);
        assert_eq!(bhattacharyya(z, &p, z, &diag(f64::NAN, 1.0)), inf);
    }

    #[test]
    fn cv_estimate_uses_its_position_block() {
        // A Cv covariance is zero on the acceleration block: the full-state
        // determinant is 0, the position marginal is fine.
        let g = est(5.0, 6.0, Mat2::new(2.0, 0.5, 0.5, 3.0)).unwrap();
        assert_eq!(g.cov.determinant(), 0.0);
        let (m, p) = position_marginal(&g);
        assert_eq!(m, Vec2::new(5.0, 6.0));
        assert_eq!(p, Mat2::new(2.0, 0.5, 0.5, 3.0));
        assert_eq!(bhattacharyya(m, &p, m, &p), 0.0);
    }

    #[test]
    fn chain_linkage() {
        // Unit covariances on a line at x = 0, 4, 8: b(A,B) = b(B,C) = 16/8 = 2,
        // b(A,C) = 64/8 = 8 > R = 2. A and C are one cluster through B.
        let p = diag(1.0, 1.0);
        let e = [est(0.0, 0.0, p), est(4.0, 0.0, p), est(8.0, 0.0, p)];
        assert_eq!(clusters(&e, 2.0, Distance::Bhattacharyya), vec![0b111]);
        // Without B, A and C are apart.
        let e2 = [e[0], None, e[2]];
        assert_eq!(
            clusters(&e2, 2.0, Distance::Bhattacharyya),
            vec![0b001, 0b100]
        );
    }

    #[test]
    fn threshold_edges() {
        // b = 16/8 = 2 exactly in floating point (term1 = 16·1/(8·1), log 0).
        let p = diag(1.0, 1.0);
        let e = [est(0.0, 0.0, p), est(4.0, 0.0, p)];
        let (a, b) = (
            position_marginal(&e[0].unwrap()),
            position_marginal(&e[1].unwrap()),
        );
        assert_eq!(bhattacharyya(a.0, &a.1, b.0, &b.1), 2.0);
        assert_eq!(
            clusters(&e, 2.0, Distance::Bhattacharyya),
            vec![0b11],
            "b = R joins"
        );
        assert_eq!(
            clusters(&e, 2.0f64.next_down(), Distance::Bhattacharyya),
            vec![0b01, 0b10],
            "b > R does not"
        );
        assert_eq!(
            clusters(&e, f64::NAN, Distance::Bhattacharyya),
            vec![0b01, 0b10]
        );
    }

    #[test]
    fn missing_estimates_singletons_and_order() {
        let p = diag(1.0, 1.0);
        // Target 1 has no estimate; 0 and 2 are close (b = 0.5).
        let e = [est(0.0, 0.0, p), None, est(2.0, 0.0, p)];
        assert_eq!(clusters(&e, 1.0, Distance::Bhattacharyya), vec![0b101]);
        // All far apart (b ≥ 100²/8 = 1250): singletons in id order.
        let e = [est(0.0, 0.0, p), est(100.0, 0.0, p), est(0.0, 100.0, p)];
        assert_eq!(
            clusters(&e, 10.0, Distance::Bhattacharyya),
            vec![0b001, 0b010, 0b100]
        );
        // {0,3}, {1}, {2,4}: ordered by lowest id.
        let e = [
            est(0.0, 0.0, p),
            est(500.0, 0.0, p),
            est(0.0, 500.0, p),
            est(1.0, 0.0, p),
            est(0.0, 501.0, p),
        ];
        assert_eq!(
            clusters(&e, 1.0, Distance::Bhattacharyya),
            vec![0b01001, 0b00010, 0b10100]
        );
        assert_eq!(
            clusters(&[None, None], 1.0, Distance::Bhattacharyya),
            Vec::<u64>::new()
        );
        assert_eq!(
            clusters(&[], 1.0, Distance::Bhattacharyya),
            Vec::<u64>::new()
        );
    }

    #[test]
    fn invalid_estimate_is_a_singleton() {
        let p = diag(1.0, 1.0);
        let e = [
            est(0.0, 0.0, p),
            est(0.0, 0.0, Mat2::zeros()),
            est(1.0, 0.0, p),
        ];
        assert_eq!(
            clusters(&e, 1.0, Distance::Bhattacharyya),
            vec![0b101, 0b010]
        );
    }
}

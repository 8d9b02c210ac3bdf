//! GOSPA, the generalized optimal sub-pattern assignment metric
//! (Rahmathullah, García-Fernández and Svensson, "Generalized optimal
//! sub-pattern assignment metric", FUSION 2017), with α = 2: between the
//! true target positions X and the estimated ones Y,
//!
//! ```text
//! d(X, Y) = ( min_γ Σ_{(i,j)∈γ} |x_i − y_j|^p + c^p/2 · (|X| + |Y| − 2|γ|) )^(1/p)
//! ```
//!
//! over the assignments γ of pairs closer than the cut-off c. With α = 2 the
//! metric splits into a localisation part (the assigned pairs' Σ d^p), a
//! missed part (c^p/2 per true target left unassigned) and a false part
//! (c^p/2 per estimate left unassigned), as Stone Soup's `GOSPAMetric`
//! reports them. Labels play no part: the assignment is the optimal one
//! (the Hungarian algorithm of [`crate::assign`]), so a UAV whose estimate
//! of target a sits on target b is scored as if it were b's.
//!
//! colro scores with p = 2 and c = 100 m ([`P`], [`C`]): p = 2 weighs large
//! errors as the RMSE does; c = 100 m is far beyond a tracked target's error
//! (a few metres) and below the distance between two targets a scenario
//! keeps apart, so an estimate 100 m off counts as a missed target and a
//! false one.

use crate::linalg::Vec2;

/// The order p of the metric.
pub const P: f64 = 2.0;
/// The cut-off c, m.
pub const C: f64 = 100.0;

/// The metric and its parts for one set of truths and estimates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gospa {
    /// d(X, Y), m.
    pub distance: f64,
    /// Σ d^p over the assigned pairs (m^p).
    pub localisation: f64,
    /// c^p/2 per true target no estimate is assigned to (m^p).
    pub missed: f64,
    /// c^p/2 per estimate assigned to no true target (m^p).
    pub false_: f64,
    /// Pairs assigned (closer than c).
    pub assigned: usize,
}

/// GOSPA (α = 2) between `truth` and `estimates` with order `p` and
/// cut-off `c`.
pub fn gospa(truth: &[Vec2], estimates: &[Vec2], c: f64, p: f64) -> Gospa {
    let (nx, ny) = (truth.len(), estimates.len());
    let half = c.powf(p) / 2.0;
    let mut g = Gospa {
        distance: 0.0,
        localisation: 0.0,
        missed: half * nx as f64,
        false_: half * ny as f64,
        assigned: 0,
    };
    for (i, j) in assignment(truth, estimates, c, p) {
        g.localisation += (truth[i] - estimates[j]).norm().powf(p);
        g.assigned += 1;
    }
    g.missed = half * (nx - g.assigned) as f64;
    g.false_ = half * (ny - g.assigned) as f64;
    g.distance = (g.localisation + g.missed + g.false_).powf(1.0 / p);
    g
}

/// GOSPA's optimal assignment: the (truth, estimate) index pairs closer
/// than `c`, in the order of the smaller set (truth's on a tie).
pub fn assignment(truth: &[Vec2], estimates: &[Vec2], c: f64, p: f64) -> Vec<(usize, usize)> {
    let (nx, ny) = (truth.len(), estimates.len());
    if nx == 0 || ny == 0 {
        return Vec::new();
    }
    // The smaller set as rows; a pair at or beyond c costs c^p, as much
    // as leaving both unassigned, so the optimum over complete
    // assignments of the cut distances is GOSPA's optimum.
    let flip = nx > ny;
    let (rows, cols) = if flip {
        (estimates, truth)
    } else {
        (truth, estimates)
    };
    let cost: Vec<f64> = rows
        .iter()
        .flat_map(|r| cols.iter().map(move |c_| (r - c_).norm()))
        .map(|d| d.min(c).powf(p))
        .collect();
    crate::assign::hungarian(&cost, rows.len(), cols.len())
        .into_iter()
        .enumerate()
        .filter(|&(i, j)| (rows[i] - cols[j]).norm() < c)
        .map(|(i, j)| if flip { (j, i) } else { (i, j) })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> Vec2 {
        Vec2::new(x, y)
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9 * b.abs().max(1.0)
    }

    #[test]
    fn empty_sets_are_zero_apart() {
        let g = gospa(&[], &[], C, P);
        assert_eq!((g.distance, g.assigned), (0.0, 0));
    }

    #[test]
    fn one_pair_is_its_distance() {
        // 3-4-5: d = 5 m, nothing missed or false.
        let g = gospa(&[v(0.0, 0.0)], &[v(3.0, 4.0)], C, P);
        assert!(close(g.distance, 5.0), "{g:?}");
        assert!(close(g.localisation, 25.0) && g.missed == 0.0 && g.false_ == 0.0);
    }

    #[test]
    fn a_missed_target_costs_c_squared_over_two() {
        // Truth at (0, 0) and (10, 0), one estimate at (3, 4): it is 5 m
        // from the first and √(49 + 16) ≈ 8.06 m from the second, so it is
        // the first's; the second is missed: 25 + 100²/2 = 5025, d =
        // √5025 ≈ 70.887 m.
        let g = gospa(&[v(0.0, 0.0), v(10.0, 0.0)], &[v(3.0, 4.0)], C, P);
        assert!(close(g.localisation, 25.0), "{g:?}");
        assert!(close(g.missed, 5000.0) && g.false_ == 0.0, "{g:?}");
        assert!(close(g.distance, 5025f64.sqrt()), "{g:?}");
    }

    #[test]
    fn an_estimate_beyond_the_cut_off_is_missed_and_false() {
        // 150 m off with c = 100: one missed and one false target, 5000
        // each: d = √10000 = 100 m, whatever the distance beyond c.
        for x in [100.0, 150.0, 1e6] {
            let g = gospa(&[v(0.0, 0.0)], &[v(x, 0.0)], C, P);
            assert_eq!(g.assigned, 0);
            assert!(close(g.missed, 5000.0) && close(g.false_, 5000.0), "{g:?}");
            assert!(close(g.distance, 100.0), "{g:?}");
        }
    }

    #[test]
    fn a_false_estimate_costs_c_squared_over_two() {
        // One truth, two estimates: (1, 0) is assigned (d = 1), (0, 60)
        // is false: 1 + 5000, d = √5001.
        let g = gospa(&[v(0.0, 0.0)], &[v(1.0, 0.0), v(0.0, 60.0)], C, P);
        assert!(
            close(g.localisation, 1.0) && close(g.false_, 5000.0),
            "{g:?}"
        );
        assert!(close(g.distance, 5001f64.sqrt()), "{g:?}");
    }

    #[test]
    fn the_assignment_is_the_optimal_one_not_the_greedy_one() {
        // Truth (0, 0) and (10, 0); estimates (4, 0) and (−10, 0). Greedy
        // in estimate order takes (4, 0)→(0, 0) (4 m), leaving (−10, 0)→
        // (10, 0) (20 m): 16 + 400 = 416. The optimum pairs (4, 0)→(10, 0)
        // (6 m) and (−10, 0)→(0, 0) (10 m): 36 + 100 = 136, d = √136.
        let g = gospa(
            &[v(0.0, 0.0), v(10.0, 0.0)],
            &[v(4.0, 0.0), v(-10.0, 0.0)],
            C,
            P,
        );
        assert!(close(g.localisation, 136.0), "{g:?}");
        assert!(close(g.distance, 136f64.sqrt()), "{g:?}");
        // The same with the sets' roles swapped (more estimates than truth
        // and the other way round give one distance: the metric is
        // symmetric).
        let h = gospa(
            &[v(4.0, 0.0), v(-10.0, 0.0)],
            &[v(0.0, 0.0), v(10.0, 0.0)],
            C,
            P,
        );
        assert!(close(h.distance, g.distance));
    }

    #[test]
    fn more_truths_than_estimates_use_the_smaller_set_as_rows() {
        // Three truths, two estimates each 1 m and 2 m from one of them:
        // 1 + 4 + one missed (5000).
        let truth = [v(0.0, 0.0), v(500.0, 0.0), v(0.0, 500.0)];
        let est = [v(0.0, 501.0), v(502.0, 0.0)];
        let g = gospa(&truth, &est, C, P);
        assert!(
            close(g.localisation, 5.0) && close(g.missed, 5000.0),
            "{g:?}"
        );
        assert_eq!(g.false_, 0.0);
    }
}

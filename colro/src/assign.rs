//! Sensor-to-cluster assignment, paper II-B, eqs. (10)–(12), and a coverage
//! rule the paper does not have.
//!
//! The paper: UAV i chooses `A_i` (a set of its clusters, at least one)
//! minimising `Σ_{t<H} f̃(A_t)`, `f(A) = Σ_c A(c) Σ_l C(l,c) D(l) W_c / s_c`,
//! `W_c = m / s_c`, `s_c` the size of cluster c, `m` the number of targets,
//! `D(l)` the distance from UAV i to target l.
//!
//! Decisions:
//!
//! * **D** is the Euclidean distance from the UAV's nominal predicted
//!   position to the nominal predicted target mean at each horizon step:
//!   NBO (eq. 12) replaces the expectation of eq. (11) by the value on the
//!   nominal trajectory, as the rest of the planner does. The caller flies
//!   the tracks (its controller toward the cluster's centroid); this module
//!   does not know the motion model.
//! * **Weights read literally**: a cluster's cost at one step is
//!   `(m / s_c²) · Σ_{l∈c} D(l)`, i.e. `m · (mean distance) / s_c`. `m` is a
//!   constant, so it does not change the argmin; larger clusters are
//!   preferred at equal mean distance.
//! * **The paper's rule is one cluster.** With the literal eq. (10) every
//!   chosen cluster adds a positive term, so the argmin over "at least one
//!   cluster" is exactly one cluster: [`paper_choice`] is the argmin over
//!   clusters of the horizon cost (ties to the lower cluster index).
//! * **Coverage.** Each UAV minimising its own cost can leave a cluster with
//!   no UAV (every UAV nearest to the same big cluster). When there are at
//!   least as many alive UAVs as clusters, [`coverage_anchors`] picks one
//!   distinct "anchor" UAV per cluster minimising the total regret
//!   `Σ_anchors (cost[j][c] − min_c' cost[j][c'])`; the non-anchors take
//!   their own argmin. That is the assignment of minimal swarm cost
//!   `Σ_j cost` subject to every cluster having at least one UAV (a
//!   non-anchor's best is its argmin; the anchors' extra cost is the
//!   regret). Solved by a hand-written Hungarian algorithm (Kuhn–Munkres,
//!   rectangular clusters × UAVs): the instances are at most 16 × 64, it
//!   must be deterministic so that UAVs with equal inputs agree, and no
//!   dependency of the workspace solves assignment on f64 costs.
//! * **Repair and keep** ([`decide`]) from shared information only: what
//!   the UAVs announced in their beacons (the targets each follows, and
//!   which of them only to keep them covered). Targets nobody alive
//!   announced are taken by one volunteer; every announced target has one
//!   keeper, who keeps it at the next step whatever its own base becomes.
//!   Both are chosen by rules every UAV evaluates on the same beacons.
//!
//! What this guarantees:
//!
//! * With every beacon heard, a target announced at one step is announced
//!   at the next (its keeper keeps it), and a target nobody announced is
//!   announced at the next (the volunteer takes it): from the step after
//!   the first announcements on, every target is followed at every step,
//!   whether or not the UAVs' clusters and costs agree.
//! * The price: a keeper may follow a target outside its base cluster
//!   until another UAV takes that target into its base (then the keeper
//!   role passes to that UAV, and the holder lets it go at the next step).
//! * With lost beacons the views differ and a target can go unfollowed for
//!   a step (its keeper's beacon lost, or two volunteers); it is taken again
//!   once the beacons agree.

use crate::config::MAX_TARGETS;
use crate::linalg::Vec2;
use crate::set::AgentSet;

/// Eq. (10) summed over the horizon (eq. 12) for one cluster (bitmask of
/// target ids, bit `l` < `MAX_TARGETS`):
/// `Σ_t (m / s_c²) · Σ_{l∈c} |uav_track[t] − target_track[t][l]|`.
/// An empty cluster costs `f64::INFINITY` (never chosen). Panics if the
/// tracks differ in length or the cluster has a bit ≥ `MAX_TARGETS`.
pub fn cluster_cost(
    m: usize,
    cluster: u64,
    uav_track: &[Vec2],
    target_track: &[[Vec2; MAX_TARGETS]],
) -> f64 {
    assert_eq!(
        uav_track.len(),
        target_track.len(),
        "cluster_cost: tracks of different lengths"
    );
    assert!(
        MAX_TARGETS >= 64 || cluster >> MAX_TARGETS == 0,
        "cluster_cost: target id beyond MAX_TARGETS in {cluster:#x}"
    );
    let s = cluster.count_ones();
    if s == 0 {
        return f64::INFINITY;
    }
    let mut sum = 0.0;
    for (s_t, targets) in uav_track.iter().zip(target_track) {
        let mut bits = cluster;
        while bits != 0 {
            let l = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            sum += (s_t - targets[l]).norm();
        }
    }
    // W_c / s_c = m / s_c², the same at every step.
    m as f64 / f64::from(s * s) * sum
}

/// The paper's choice: the cluster of least horizon cost, ties to the lower
/// index; a NaN cost counts as `+∞`. Panics on an empty slice (eq. 10
/// requires at least one cluster).
pub fn paper_choice(costs: &[f64]) -> usize {
    assert!(!costs.is_empty(), "paper_choice: no clusters");
    let key = |c: f64| if c.is_nan() { f64::INFINITY } else { c };
    let mut best = 0;
    for (c, &v) in costs.iter().enumerate().skip(1) {
        if key(v) < key(costs[best]) {
            best = c;
        }
    }
    best
}

/// Min-cost assignment of every row to a distinct column of the
/// `rows × cols` matrix `a` (row-major, `rows ≤ cols`, finite entries):
/// returns the column of each row. The O(rows²·cols) shortest augmenting
/// path form with potentials. Deterministic: rows are inserted in order,
/// and among columns of equal reduced cost the lowest index is taken.
pub(crate) fn hungarian(a: &[f64], rows: usize, cols: usize) -> Vec<usize> {
    debug_assert!(rows <= cols && a.len() == rows * cols);
    // 1-based with a virtual column 0, as in the textbook formulation.
    let mut u = vec![0.0; rows + 1];
    let mut v = vec![0.0; cols + 1];
    let mut owner = vec![0usize; cols + 1]; // row matched to column j (0: none)
    let mut way = vec![0usize; cols + 1];
    for i in 1..=rows {
        owner[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; cols + 1];
        let mut used = vec![false; cols + 1];
        loop {
            used[j0] = true;
            let i0 = owner[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0;
            for j in 1..=cols {
                if used[j] {
                    continue;
                }
                let cur = a[(i0 - 1) * cols + (j - 1)] - u[i0] - v[j];
                if cur < minv[j] {
                    minv[j] = cur;
                    way[j] = j0;
                }
                // Strict `<`: the lowest column wins a tie.
                if minv[j] < delta {
                    delta = minv[j];
                    j1 = j;
                }
            }
            // rows ≤ cols and finite entries: an unused column always exists.
            debug_assert!(j1 != 0);
            for j in 0..=cols {
                if used[j] {
                    u[owner[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if owner[j0] == 0 {
                break;
            }
        }
        // Flip the augmenting path back to the virtual column.
        while j0 != 0 {
            let j1 = way[j0];
            owner[j0] = owner[j1];
            j0 = j1;
        }
    }
    let mut out = vec![0; rows];
    for j in 1..=cols {
        if owner[j] != 0 {
            out[owner[j] - 1] = j - 1;
        }
    }
    out
}

/// One anchor UAV per cluster (module doc): `costs[j][c]` for every UAV j
/// (a row is ignored unless bit j of `alive` is set) and every cluster c.
/// If the alive UAVs are at least as many as the clusters, returns for each
/// UAV its anchor cluster (`None` for non-anchors and dead UAVs), the
/// anchors being distinct and of least total regret; otherwise all `None`.
///
/// A non-finite cost (or a regret that is not finite) is treated as worse
/// than any assignment that avoids it: its regret becomes
/// `1 + k · (largest finite regret)`, `k` the number of clusters.
/// Panics if the alive rows differ in length.
pub fn coverage_anchors(costs: &[Vec<f64>], alive: AgentSet) -> Vec<Option<usize>> {
    let n = costs.len();
    assert!(n <= 64, "coverage_anchors: {n} UAVs, a u64 mask holds 64");
    let mut out = vec![None; n];
    let live: Vec<usize> = (0..n).filter(|&j| alive.contains(j)).collect();
    let Some(&first) = live.first() else {
        return out;
    };
    let k = costs[first].len();
    assert!(
        live.iter().all(|&j| costs[j].len() == k),
        "coverage_anchors: alive rows of different lengths"
    );
    if k == 0 || live.len() < k {
        return out;
    }
    // regret[c][col], col the position of the UAV in `live`; NaN marks a
    // non-finite entry until the penalty is known.
    let cols = live.len();
    let mut regret = vec![f64::NAN; k * cols];
    let mut worst: f64 = 0.0;
    for (col, &j) in live.iter().enumerate() {
        let row = &costs[j];
        let best = row
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::INFINITY, f64::min);
        for (c, &v) in row.iter().enumerate() {
            let r = v - best;
            if r.is_finite() {
                regret[c * cols + col] = r;
                worst = worst.max(r);
            }
        }
    }
    // Any assignment using fewer penalised entries costs less: k finite
    // regrets sum to at most k · worst < penalty.
    let penalty = 1.0 + k as f64 * worst;
    for r in &mut regret {
        if r.is_nan() {
            *r = penalty;
        }
    }
    for (c, col) in hungarian(&regret, k, cols).into_iter().enumerate() {
        out[live[col]] = Some(c);
    }
    out
}

/// What a UAV announced in its beacon: the targets it follows, and which
/// of them it follows only to keep them covered (not in its base cluster).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Announced {
    pub targets: u64,
    pub held: u64,
}

/// A UAV's assignment for one step ([`decide`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// Bit c: cluster c of this UAV's view is followed.
    pub clusters: u64,
    /// The union of those clusters' target ids, plus the held ones: what
    /// the UAV announces.
    pub targets: u64,
    /// The announced targets outside the base cluster: followed to keep
    /// them covered (announced as such, [`Announced::held`]).
    pub held: u64,
    /// Σ of the chosen clusters' costs.
    pub cost: f64,
    /// This UAV is its cluster's anchor ([`coverage_anchors`]).
    pub anchor: bool,
    /// Targets taken this step by the repair (this UAV was the volunteer).
    pub repaired: u64,
    /// Targets this UAV keeps because it is their keeper.
    pub kept: u64,
}

/// UAV `me`'s assignment (module doc for the guarantees).
///
/// * `m`: the number of targets of the run (ids `0..m`, ≤ 64).
/// * `clusters`: this UAV's clusters (bitmasks, [`crate::cluster::clusters`]).
/// * `costs[j][c]`: the horizon cost of cluster c for UAV j as this UAV
///   computes it ([`cluster_cost`]); `costs[me]` must have one entry per
///   cluster.
/// * `alive`: bit j set for each UAV alive this step.
/// * `announced[j]`: what UAV j announced in its beacon for the current
///   step, `None` if not heard or nothing chosen yet (`announced[me]` is
///   this UAV's own).
///
/// Rule:
/// 1. Base cluster: this UAV's anchor cluster if there are at least as many
///    alive UAVs as clusters and it is an anchor, else [`paper_choice`].
///    No clusters: no base.
/// 2. Repair: `U` = the targets `0..m` that no alive UAV announced. If `U`
///    is not empty, the volunteer is the lowest-id heard alive UAV whose
///    announced set is covered by the other alive UAVs' announcements
///    (redundant), or, if none is redundant, the lowest-id heard alive UAV.
///    A silent UAV may be lost: it never volunteers, and a dead UAV's
///    announcement covers nothing. The volunteer takes `U`.
/// 3. Keep: every announced target has one *keeper*, the first of its
///    alive heard announcers ranked by (announced it as held, id) — a UAV
///    that has it in its base cluster before one that only holds it, then
///    the lower id. The keeper keeps the target whatever its new base is;
///    every other announcer may let it go. Everybody computes the same
///    keeper from the same beacons, so a target announced at one step is
///    announced at the next.
/// 4. `held` = (repair ∪ kept) − the base cluster's targets; `targets` =
///    the base cluster's ∪ every cluster (of this view) holding a held
///    target ∪ `held`, and `held` is re-read as `targets` − base.
///
/// Panics if `me`, `announced` or `costs[me]` do not fit the other inputs,
/// or with more than 64 UAVs, targets or clusters (the width of the masks).
pub fn decide(
    me: usize,
    m: usize,
    clusters: &[u64],
    costs: &[Vec<f64>],
    alive: AgentSet,
    announced: &[Option<Announced>],
) -> Decision {
    let n = costs.len();
    assert!(me < n, "decide: UAV {me} of {n}");
    assert_eq!(announced.len(), n, "decide: one announcement per UAV");
    assert_eq!(
        costs[me].len(),
        clusters.len(),
        "decide: one cost per cluster"
    );
    assert!(m <= 64, "decide: {m} targets, a u64 mask holds 64");
    assert!(clusters.len() <= 64, "decide: more than 64 clusters");
    let alive = alive & AgentSet::first(n);

    // 1. Base.
    let mut anchor = false;
    let base = if clusters.is_empty() {
        None
    } else {
        let anchors = coverage_anchors(costs, alive);
        anchor = anchors[me].is_some();
        Some(anchors[me].unwrap_or_else(|| paper_choice(&costs[me])))
    };
    let base_targets = base.map_or(0, |c| clusters[c]);

    // 2. Repair. Heard alive announcements only; `None` covers nothing.
    let heard = |j: usize| -> Option<Announced> {
        if alive.contains(j) {
            announced[j]
        } else {
            None
        }
    };
    let covered_by_others = |j: usize| -> u64 {
        (0..n)
            .filter(|&k| k != j)
            .filter_map(heard)
            .fold(0, |acc, a| acc | a.targets)
    };
    let all_announced = (0..n).filter_map(heard).fold(0, |acc, a| acc | a.targets);
    let uncovered = crate::low_bits(m) & !all_announced;
    let mut repair = 0;
    if uncovered != 0 {
        let candidates: Vec<usize> = (0..n).filter(|&j| heard(j).is_some()).collect();
        let redundant = candidates
            .iter()
            .copied()
            .find(|&j| heard(j).map_or(0, |a| a.targets) & !covered_by_others(j) == 0);
        if redundant.or(candidates.first().copied()) == Some(me) {
            repair = uncovered;
        }
    }

    // 3. Keep what I am the keeper of.
    let mut kept = 0u64;
    if let Some(mine) = heard(me) {
        let mut bits = mine.targets;
        while bits != 0 {
            let l = bits.trailing_zeros();
            bits &= bits - 1;
            let keeper = (0..n)
                .filter_map(|j| heard(j).map(|a| (j, a)))
                .filter(|(_, a)| a.targets >> l & 1 == 1)
                .min_by_key(|&(j, a)| (a.held >> l & 1, j))
                .map(|(j, _)| j);
            if keeper == Some(me) {
                kept |= 1 << l;
            }
        }
    }

    // 4. What to follow.
    let held = (repair | kept) & !base_targets;
    let mut chosen = 0u64;
    let mut targets = held | base_targets;
    let mut cost = 0.0;
    for (c, &set) in clusters.iter().enumerate() {
        if Some(c) == base || set & held != 0 {
            chosen |= 1 << c;
            targets |= set;
            cost += costs[me][c];
        }
    }
    Decision {
        clusters: chosen,
        targets,
        held: targets & !base_targets,
        cost,
        anchor,
        repaired: repair,
        kept,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Stream, stream, uniform01};

    fn row(points: &[(f64, f64)]) -> [Vec2; MAX_TARGETS] {
        let mut r = [Vec2::zeros(); MAX_TARGETS];
        for (l, &(x, y)) in points.iter().enumerate() {
            r[l] = Vec2::new(x, y);
        }
        r
    }

    #[test]
    fn cluster_cost_by_hand() {
        // m = 3, H = 2; cluster A = {0}, cluster B = {1, 2}.
        // t = 0: UAV (0,0); targets (3,4), (6,8), (0,−7): D = 5, 10, 7.
        // t = 1: UAV (10,0); targets (10,12), (13,4), (10,−3): D = 12, 5, 3.
        // A: m/s² = 3/1; Σ D = 5 + 12 = 17; cost 51.
        // B: m/s² = 3/4; Σ D = 10 + 7 + 5 + 3 = 25; cost 18.75.
        let uav = [Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0)];
        let targets = [
            row(&[(3.0, 4.0), (6.0, 8.0), (0.0, -7.0)]),
            row(&[(10.0, 12.0), (13.0, 4.0), (10.0, -3.0)]),
        ];
        assert_eq!(cluster_cost(3, 0b001, &uav, &targets), 51.0);
        assert_eq!(cluster_cost(3, 0b110, &uav, &targets), 18.75);
        assert_eq!(cluster_cost(3, 0, &uav, &targets), f64::INFINITY);
        assert_eq!(paper_choice(&[51.0, 18.75]), 1);
        // m only scales: with m = 6 both double.
        assert_eq!(cluster_cost(6, 0b110, &uav, &targets), 37.5);
    }

    #[test]
    fn paper_choice_ties_and_nan() {
        assert_eq!(paper_choice(&[2.0, 1.0, 1.0]), 1);
        assert_eq!(paper_choice(&[f64::NAN, 3.0]), 1);
        assert_eq!(paper_choice(&[f64::NAN, f64::NAN]), 0);
        assert_eq!(paper_choice(&[0.5]), 0);
    }

    /// Least total regret over every injective map of clusters to alive
    /// UAVs, by enumeration: the independent reference.
    fn brute_force(regret: &[Vec<f64>], live: &[usize]) -> f64 {
        fn go(c: usize, regret: &[Vec<f64>], live: &[usize], used: u64, acc: f64) -> f64 {
            if c == regret[live[0]].len() {
                return acc;
            }
            let mut best = f64::INFINITY;
            for &j in live {
                if used & (1 << j) == 0 {
                    best = best.min(go(c + 1, regret, live, used | 1 << j, acc + regret[j][c]));
                }
            }
            best
        }
        go(0, regret, live, 0, 0.0)
    }

    fn regrets(costs: &[Vec<f64>]) -> Vec<Vec<f64>> {
        costs
            .iter()
            .map(|r| {
                let best = r.iter().copied().fold(f64::INFINITY, f64::min);
                r.iter().map(|v| v - best).collect()
            })
            .collect()
    }

    #[test]
    fn hungarian_matches_brute_force() {
        let mut rng: Stream = stream(11, "assign-test", 0);
        let mut draw = |hi: usize| (uniform01(&mut rng) * hi as f64) as usize;
        let mut checked = 0;
        for instance in 0..200 {
            let n = 1 + draw(6); // 1..=6 UAVs
            let k = 1 + draw(4); // 1..=4 clusters
            let alive = AgentSet::from_bits((draw(1 << n) as u64) | (1 << draw(n))); // ≥ 1 alive
            // Half the instances on small integers, which makes ties.
            let integer = instance % 2 == 0;
            let costs: Vec<Vec<f64>> = (0..n)
                .map(|_| {
                    (0..k)
                        .map(|_| {
                            if integer {
                                draw(4) as f64
                            } else {
                                draw(1_000_000) as f64 / 1000.0
                            }
                        })
                        .collect()
                })
                .collect();
            let live: Vec<usize> = (0..n).filter(|&j| alive.contains(j)).collect();
            let got = coverage_anchors(&costs, alive);
            assert_eq!(got.len(), n);
            if live.len() < k {
                assert!(got.iter().all(Option::is_none), "instance {instance}");
                continue;
            }
            // A valid map: every cluster exactly one anchor, anchors alive.
            let mut per_cluster = vec![0; k];
            for (j, a) in got.iter().enumerate() {
                if let Some(c) = *a {
                    assert!(alive.contains(j), "dead anchor, instance {instance}");
                    per_cluster[c] += 1;
                }
            }
            assert!(per_cluster.iter().all(|&x| x == 1), "instance {instance}");
            let r = regrets(&costs);
            let total: f64 = got
                .iter()
                .enumerate()
                .filter_map(|(j, a)| a.map(|c| r[j][c]))
                .sum();
            let best = brute_force(&r, &live);
            assert!(
                (total - best).abs() <= 1e-9 * (1.0 + best),
                "instance {instance}: {total} vs {best}"
            );
            // Deterministic.
            assert_eq!(coverage_anchors(&costs, alive), got);
            checked += 1;
        }
        assert!(checked > 100, "only {checked} instances had enough UAVs");
    }

    #[test]
    fn non_finite_costs_are_avoided() {
        // UAV 0 can only serve cluster 0 (cluster 1 is ∞ for it); UAV 1 would
        // rather have cluster 0 but must take 1.
        let costs = vec![vec![5.0, f64::INFINITY], vec![1.0, 2.0]];
        assert_eq!(
            coverage_anchors(&costs, AgentSet::from_bits(0b11)),
            vec![Some(0), Some(1)]
        );
        let costs = vec![vec![f64::NAN, f64::NAN], vec![1.0, 2.0]];
        let got = coverage_anchors(&costs, AgentSet::from_bits(0b11));
        assert!(got.iter().all(Option::is_some));
    }

    /// The coverage geometry: targets on the x-axis at 0, 6 (cluster 0) and
    /// 100 (cluster 1); m = 3, H = 1; UAVs at x = −4, 3, 40.
    fn coverage_costs() -> (Vec<u64>, Vec<Vec<f64>>) {
        let clusters = vec![0b011, 0b100];
        let targets = [row(&[(0.0, 0.0), (6.0, 0.0), (100.0, 0.0)])];
        let costs = [-4.0, 3.0, 40.0]
            .iter()
            .map(|&x| {
                let uav = [Vec2::new(x, 0.0)];
                clusters
                    .iter()
                    .map(|&c| cluster_cost(3, c, &uav, &targets))
                    .collect()
            })
            .collect();
        (clusters, costs)
    }

    #[test]
    fn coverage_gives_every_cluster_a_uav() {
        let (clusters, costs) = coverage_costs();
        // By hand (big = 3/4·(D0 + D1), small = 3·D2):
        // UAV 0 at −4: D = 4, 10, 104: big 10.5, small 312, regret 301.5.
        // UAV 1 at 3:  D = 3, 3, 97:   big 4.5,  small 291, regret 286.5.
        // UAV 2 at 40: D = 40, 34, 60: big 55.5, small 180, regret 124.5.
        assert_eq!(costs[0], vec![10.5, 312.0]);
        assert_eq!(costs[1], vec![4.5, 291.0]);
        assert_eq!(costs[2], vec![55.5, 180.0]);
        // The paper's rule: everyone picks the big cluster; target 2 is
        // followed by nobody.
        let paper: u64 = costs
            .iter()
            .map(|r| clusters[paper_choice(r)])
            .fold(0, |a, s| a | s);
        assert_eq!(paper, 0b011);
        // Anchors: the small cluster's is UAV 2 (least regret, 124.5); the
        // big cluster's is UAV 0 or 1 (regret 0 each).
        let anchors = coverage_anchors(&costs, AgentSet::from_bits(0b111));
        assert_eq!(anchors[2], Some(1));
        assert_eq!(anchors.iter().filter(|a| **a == Some(0)).count(), 1);
        assert!(anchors[0] == Some(0) || anchors[1] == Some(0));
        let mut followed = 0;
        for me in 0..3 {
            let d = decide(
                me,
                3,
                &clusters,
                &costs,
                AgentSet::from_bits(0b111),
                &[None; 3],
            );
            assert_eq!(d.anchor, anchors[me].is_some());
            assert_eq!(d.repaired, 0, "no beacon heard, nobody volunteers");
            followed |= d.targets;
            let want = if me == 2 { 0b10 } else { 0b01 };
            assert_eq!(d.clusters, want, "UAV {me}");
            assert_eq!(d.cost, costs[me][want.trailing_zeros() as usize]);
        }
        assert_eq!(followed, 0b111);
    }

    /// Every UAV announces only its base: what the tests below start from.
    fn base(v: &[Option<u64>]) -> Vec<Option<Announced>> {
        v.iter()
            .map(|t| t.map(|targets| Announced { targets, held: 0 }))
            .collect()
    }

    fn said(d: &Decision) -> Option<Announced> {
        Some(Announced {
            targets: d.targets,
            held: d.held,
        })
    }

    #[test]
    fn disagreement_is_repaired_by_one_volunteer_and_held() {
        // UAV 0 sees {0,1}, {2}; UAV 1 sees {0}, {1,2}. In each view the
        // costs anchor UAV 0 to cluster 1 and UAV 1 to cluster 0 (regret 0
        // against 4 + 4 for the other way round).
        let views = [vec![0b011, 0b100], vec![0b001, 0b110]];
        let costs = vec![vec![5.0, 1.0], vec![1.0, 5.0]];
        let alive = AgentSet::from_bits(0b11);
        let step = |announced: &[Option<Announced>; 2]| -> [Decision; 2] {
            [0, 1].map(|me| decide(me, 3, &views[me], &costs, alive, announced))
        };
        // Step 1: nothing announced yet. UAV 0 follows {2}, UAV 1 follows
        // {0}: target 1 is followed by nobody.
        let d1 = step(&[None, None]);
        assert_eq!((d1[0].targets, d1[1].targets), (0b100, 0b001));
        assert!(d1[0].anchor && d1[1].anchor);
        // Step 2: the beacons carry those sets. U = {1}; neither is
        // redundant ({2} ⊄ {0}, {0} ⊄ {2}), so the volunteer is the lowest
        // id, UAV 0. It holds 1 and so follows its cluster {0,1} too: it
        // announces {0,1,2}, of which {0,1} outside its base {2}.
        let d2 = step(&[said(&d1[0]), said(&d1[1])]);
        assert_eq!(d2[0].repaired, 0b010);
        assert_eq!(d2[1].repaired, 0, "exactly one volunteer");
        assert_eq!((d2[0].targets, d2[0].held), (0b111, 0b011));
        assert_eq!(d2[0].clusters, 0b11);
        assert_eq!(d2[0].cost, 6.0);
        assert_eq!(d2[1].targets, 0b001);
        // Step 3: UAV 0 is the only announcer of 1, so its keeper: it keeps
        // it; target 0's keeper is UAV 1 (in its base, before UAV 0's hold).
        let d3 = step(&[said(&d2[0]), said(&d2[1])]);
        assert_eq!(d3[0].kept, 0b110);
        assert_eq!(d3[1].kept, 0b001);
        assert_eq!(d3[0].repaired | d3[1].repaired, 0);
        assert_eq!(d3[0].targets | d3[1].targets, 0b111);
        // Step 4: once UAV 1 announces target 1 in its base, it is 1's
        // keeper, and UAV 0 lets 1 go.
        let a4 = [
            said(&d3[0]),
            Some(Announced {
                targets: 0b011,
                held: 0,
            }),
        ];
        let d4 = decide(0, 3, &views[0], &costs, alive, &a4);
        assert_eq!(d4.held, 0);
        assert_eq!(d4.targets, 0b100);
    }

    #[test]
    fn a_hand_over_race_keeps_the_target() {
        // Singleton clusters {0}, {1}. UAVs 0 and 1 both follow {0} (in
        // their base), UAV 2 follows {1}. Their views of the costs differ:
        // UAV 0 computes UAV 1 as the anchor of {0} (regret 1 against UAV
        // 0's 3), UAV 1 computes UAV 0 (regret 1 against its own 3). Each
        // moves its base to {1}: without a keeper target 0 would be
        // followed by nobody. Its keeper, the lowest-id base announcer, is
        // UAV 0: it keeps 0 (and follows both), UAV 1 lets it go.
        let clusters = vec![0b01, 0b10];
        let view0 = vec![vec![4.0, 1.0], vec![2.0, 1.0], vec![9.0, 1.0]];
        let view1 = vec![vec![2.0, 1.0], vec![4.0, 1.0], vec![9.0, 1.0]];
        let announced = base(&[Some(0b01), Some(0b01), Some(0b10)]);
        let d0 = decide(
            0,
            2,
            &clusters,
            &view0,
            AgentSet::from_bits(0b111),
            &announced,
        );
        let d1 = decide(
            1,
            2,
            &clusters,
            &view1,
            AgentSet::from_bits(0b111),
            &announced,
        );
        // Bases: both {1} (neither is the anchor of {0} in its own view).
        assert_eq!((d0.targets & !d0.held, d1.targets & !d1.held), (0b10, 0b10));
        assert_eq!((d0.kept, d0.held, d0.targets), (0b01, 0b01, 0b11));
        assert_eq!((d1.kept, d1.targets), (0, 0b10));
    }

    #[test]
    fn volunteer_prefers_a_redundant_uav() {
        // m = 3. UAV 0 follows {0}, UAV 1 {0} as well (redundant), UAV 2
        // {1}; target 2 is uncovered. UAV 0 is redundant too (UAV 1 covers
        // 0), and lowest: it volunteers.
        let clusters = vec![0b001, 0b010, 0b100];
        let costs = vec![vec![1.0, 2.0, 3.0]; 3];
        let announced = [Some(0b001), Some(0b001), Some(0b010)];
        let ds: Vec<Decision> = (0..3)
            .map(|me| {
                decide(
                    me,
                    3,
                    &clusters,
                    &costs,
                    AgentSet::from_bits(0b111),
                    &base(&announced),
                )
            })
            .collect();
        assert_eq!(
            ds.iter().map(|d| d.repaired).collect::<Vec<_>>(),
            vec![0b100, 0, 0]
        );
        // UAV 0 follows {0}, which nobody else covers; UAV 1's {1} is
        // covered by UAV 2: the lowest redundant UAV is 1, and it volunteers.
        let announced = [Some(0b001), Some(0b010), Some(0b010)];
        let ds: Vec<Decision> = (0..3)
            .map(|me| {
                decide(
                    me,
                    3,
                    &clusters,
                    &costs,
                    AgentSet::from_bits(0b111),
                    &base(&announced),
                )
            })
            .collect();
        assert_eq!(
            ds.iter().map(|d| d.repaired).collect::<Vec<_>>(),
            vec![0, 0b100, 0]
        );
        // UAVs 0 and 1 follow {0} and {1}, neither covered by another; UAV 2
        // announced nothing, an empty set is trivially covered: UAV 2
        // volunteers for target 2.
        let announced = [Some(0b001), Some(0b010), Some(0)];
        let ds: Vec<Decision> = (0..3)
            .map(|me| {
                decide(
                    me,
                    3,
                    &clusters,
                    &costs,
                    AgentSet::from_bits(0b111),
                    &base(&announced),
                )
            })
            .collect();
        assert_eq!(
            ds.iter().map(|d| d.repaired).collect::<Vec<_>>(),
            vec![0, 0, 0b100]
        );
    }

    #[test]
    fn dead_uav_is_never_anchor_or_volunteer() {
        // UAV 1 is dead though it has the least regret for cluster 1
        // (regrets: UAV 0 [0, 8], UAV 1 [0, 0.5], UAV 2 [0, 6]).
        let costs = vec![vec![1.0, 9.0], vec![1.0, 1.5], vec![1.0, 7.0]];
        assert_eq!(
            coverage_anchors(&costs, AgentSet::from_bits(0b111))[1],
            Some(1),
            "alive, it would be"
        );
        let anchors = coverage_anchors(&costs, AgentSet::from_bits(0b101));
        // UAV 2 → 1, UAV 0 → 0: total 6, against 8 the other way round.
        assert_eq!(anchors, vec![Some(0), None, Some(1)]);
        // Repair with UAV 0 dead. Alive, its empty announcement would make it
        // the lowest redundant UAV, the volunteer. Dead: UAV 1 ({0}) and
        // UAV 2 ({1}) are not redundant, U = {2}, and the lowest alive UAV,
        // 1, volunteers.
        let clusters = vec![0b001, 0b010, 0b100];
        let costs = vec![vec![1.0, 2.0, 3.0]; 3];
        let announced = [Some(0), Some(0b001), Some(0b010)];
        let alive = AgentSet::from_bits(0b110);
        let d1 = decide(1, 3, &clusters, &costs, alive, &base(&announced));
        let d2 = decide(2, 3, &clusters, &costs, alive, &base(&announced));
        assert_eq!((d1.repaired, d2.repaired), (0b100, 0));
        assert_eq!(
            decide(
                1,
                3,
                &clusters,
                &costs,
                AgentSet::from_bits(0b111),
                &base(&announced)
            )
            .repaired,
            0
        );
        // A dead UAV's announcement covers nothing: UAV 0 (dead) announcing
        // {2} neither removes 2 from U nor makes UAV 1 drop its hold.
        let announced = [Some(0b100), Some(0b001), Some(0b010)];
        let d1 = decide(1, 3, &clusters, &costs, alive, &base(&announced));
        assert_eq!(d1.repaired, 0b100);
        assert_eq!(d1.held, 0b100);
        assert_eq!(d1.targets, 0b101);
        // An alive UAV that was not heard cannot volunteer: UAV 0 is silent,
        // U = {1, 2}, and UAV 1 (heard, empty set, redundant) takes them.
        let announced = [None, Some(0), Some(0b001)];
        let ds: Vec<u64> = (1..3)
            .map(|me| {
                decide(
                    me,
                    3,
                    &clusters,
                    &costs,
                    AgentSet::from_bits(0b111),
                    &base(&announced),
                )
                .repaired
            })
            .collect();
        assert_eq!(ds, vec![0b110, 0]);
    }

    #[test]
    fn fewer_uavs_than_clusters_paper_choice_and_repair() {
        // Three singleton clusters, two alive UAVs, both nearest to
        // cluster 0: no anchors, both follow {0}.
        let clusters = vec![0b001, 0b010, 0b100];
        let costs = vec![vec![1.0, 5.0, 6.0], vec![2.0, 4.0, 3.0]];
        assert_eq!(
            coverage_anchors(&costs, AgentSet::from_bits(0b11)),
            vec![None, None]
        );
        let d = [0, 1].map(|me| {
            decide(
                me,
                3,
                &clusters,
                &costs,
                AgentSet::from_bits(0b11),
                &[None, None],
            )
        });
        assert_eq!((d[0].targets, d[1].targets), (0b001, 0b001));
        assert!(!d[0].anchor && !d[1].anchor);
        // Next step: U = {1, 2}; both are redundant, UAV 0 volunteers and
        // follows all three clusters.
        let a = [Some(0b001), Some(0b001)];
        let d = [0, 1].map(|me| {
            decide(
                me,
                3,
                &clusters,
                &costs,
                AgentSet::from_bits(0b11),
                &base(&a),
            )
        });
        assert_eq!(d[0].repaired, 0b110);
        assert_eq!(d[0].targets, 0b111);
        assert_eq!(d[0].clusters, 0b111);
        assert_eq!(d[0].cost, 12.0);
        assert_eq!(d[1].repaired, 0);
        assert_eq!(d[1].targets, 0b001);
    }

    #[test]
    fn no_clusters_no_base() {
        let d = decide(
            0,
            2,
            &[],
            &[vec![], vec![]],
            AgentSet::from_bits(0b11),
            &[None, None],
        );
        assert_eq!(
            d,
            Decision {
                clusters: 0,
                targets: 0,
                held: 0,
                cost: 0.0,
                anchor: false,
                repaired: 0,
                kept: 0
            }
        );
    }
}

//! `dp`, the main solver, after the paper's "dynamic programming
//! principles": the stage cost depends on the past only through the
//! covariance, so links are chosen by a forward dynamic program whose states
//! are covariances — a state reached more expensively with no less
//! uncertainty is dominated and dropped (Bellman), and the surviving states
//! are capped at a beam spread along the (cost, trace P) front. The UAV
//! positions the stages use come from a roll-out of the current plan; links
//! and centroids are then alternated: re-roll-out, then a pattern search over
//! the centroid offsets with the links fixed, then a last link pass.

use crate::config::{MAX_HORIZON, MAX_TARGETS};
use crate::linalg::{Cov, Vec2};
use crate::nbo::{Eval, Plan, Problem, Rollout};
use crate::rng::Stream;

use super::{LinkPolicy, Planner, Solution};

/// The dynamic-programming solver (see module docs).
#[derive(Clone, Debug)]
pub struct Dp {
    pub beam_width: usize,
    pub centroid_rounds: usize,
    pub centroid_step: f64,
    /// Largest centroid offset from the predicted target, m. Without a bound
    /// the search exploits the controller's saturation: a far centroid is
    /// "full throttle" over a short horizon, and warm starts let the offsets
    /// run away (seen at thousands of metres before this bound).
    pub max_offset: f64,
}

/// Link subsets the DP expands at a stage: every subset of the available
/// peers when there are few, otherwise the nested "k nearest" sets (nearest
/// peers measure best: R grows with range), so the stage stays O(n).
fn candidate_sets(prob: &Problem, r: &Rollout, t: usize, out: &mut Vec<u64>) {
    out.clear();
    let avail = prob.available;
    let count = avail.count_ones();
    if count <= 6 {
        // Enumerate subsets of `avail` (Gosper-free: iterate sub-masks).
        let mut s = avail;
        loop {
            out.push(s);
            if s == 0 {
                break;
            }
            s = (s - 1) & avail;
        }
        return;
    }
    let me = r.positions[t][prob.me];
    let mut peers: Vec<(f64, usize)> = (0..prob.n())
        .filter(|j| avail >> j & 1 == 1)
        .map(|j| ((r.positions[t][j] - me).norm(), j))
        .collect();
    peers.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut s = 0u64;
    out.push(s);
    for (_, j) in peers {
        s |= 1 << j;
        out.push(s);
    }
}

#[derive(Clone, Copy)]
struct Node {
    cost: f64,
    trace: f64,
    covs: [Cov; MAX_TARGETS],
    links: [u64; MAX_HORIZON],
}

impl Dp {
    pub fn new(
        beam_width: usize,
        centroid_rounds: usize,
        centroid_step: f64,
        max_offset: f64,
    ) -> Self {
        Dp {
            beam_width: beam_width.max(1),
            centroid_rounds,
            centroid_step,
            max_offset,
        }
    }

    /// Forward DP over the links with positions from `r`; returns the best
    /// link sequence and the number of stage expansions.
    fn link_pass(&self, prob: &Problem, r: &Rollout, plan: &Plan) -> (Plan, u64) {
        let h = prob.horizon;
        let mut beam = vec![Node {
            cost: 0.0,
            trace: 0.0,
            covs: prob.initial_covs(),
            links: [0; MAX_HORIZON],
        }];
        let mut sets = Vec::new();
        let mut next: Vec<Node> = Vec::new();
        let mut expansions = 0u64;
        for t in 0..h {
            candidate_sets(prob, r, t, &mut sets);
            next.clear();
            for node in &beam {
                for &s in &sets {
                    let eff = prob.effective_links(r, t, s);
                    if eff != s {
                        // Out of range: the same as the subset it reduces
                        // to, which is also a candidate when enumerating.
                        continue;
                    }
                    let mut covs = node.covs;
                    let track = prob.stage(r, t, eff, &mut covs);
                    expansions += 1;
                    let mut links = node.links;
                    links[t] = s;
                    next.push(Node {
                        cost: node.cost + prob.weigh(track, prob.stage_energy(eff)),
                        trace: track,
                        covs,
                        links,
                    });
                }
            }
            beam = prune(&mut next, self.beam_width);
        }
        let best = beam
            .iter()
            .min_by(|a, b| a.cost.total_cmp(&b.cost))
            .expect("beam is never empty");
        let mut out = *plan;
        out.links[..h].copy_from_slice(&best.links[..h]);
        (out, expansions)
    }

    /// The centroid refinement with this solver's settings.
    fn centroid_pass(
        &self,
        prob: &Problem,
        best: Plan,
        best_e: Eval,
        evals: &mut u64,
    ) -> (Plan, Eval) {
        pattern_search(
            prob,
            best,
            best_e,
            self.centroid_step,
            self.centroid_rounds,
            self.max_offset,
            evals,
        )
    }
}

/// Pattern search over the centroid offsets with the links fixed: per round
/// a common shift of all steps (±step per axis), then each step alone; the
/// step halves when a round finds nothing better. Offsets stay inside the
/// disk of radius `max_offset`. Shared with `exhaustive`, which runs it per
/// link sequence.
pub(crate) fn pattern_search(
    prob: &Problem,
    mut best: Plan,
    mut best_e: Eval,
    first_step: f64,
    rounds: usize,
    max_offset: f64,
    evals: &mut u64,
) -> (Plan, Eval) {
    let h = prob.horizon;
    let mut step = first_step;
    let dirs = [
        Vec2::new(1.0, 0.0),
        Vec2::new(-1.0, 0.0),
        Vec2::new(0.0, 1.0),
        Vec2::new(0.0, -1.0),
    ];
    for _ in 0..rounds {
        let mut improved = false;
        for d in dirs {
            let mut cand = best;
            for t in 0..h {
                cand.offsets[t] = clamp_offset(cand.offsets[t] + d * step, max_offset);
            }
            if cand == best {
                continue;
            }
            let e = prob.evaluate(&cand);
            *evals += 1;
            if e.objective < best_e.objective {
                (best, best_e, improved) = (cand, e, true);
            }
        }
        for t in 0..h {
            for d in dirs {
                let mut cand = best;
                cand.offsets[t] = clamp_offset(cand.offsets[t] + d * step, max_offset);
                if cand == best {
                    continue;
                }
                let e = prob.evaluate(&cand);
                *evals += 1;
                if e.objective < best_e.objective {
                    (best, best_e, improved) = (cand, e, true);
                }
            }
        }
        if !improved {
            step *= 0.5;
        }
    }
    (best, best_e)
}

/// Project an offset onto the disk of radius `max` (the feasible set of
/// every solver's centroid offsets).
pub(crate) fn clamp_offset(v: Vec2, max: f64) -> Vec2 {
    let n = v.norm();
    if n > max { v * (max / n) } else { v }
}

/// Keep the non-dominated nodes on (cost so far, covariance), at most `width`
/// of them spread evenly along the front ordered by cost.
fn prune(nodes: &mut Vec<Node>, width: usize) -> Vec<Node> {
    nodes.sort_by(|a, b| a.cost.total_cmp(&b.cost).then(a.trace.total_cmp(&b.trace)));
    let mut front: Vec<Node> = Vec::new();
    let mut best_trace = f64::INFINITY;
    for n in nodes.iter() {
        // Cheaper nodes came first: this one survives only if it is less
        // uncertain than every cheaper one.
        if n.trace < best_trace - 1e-12 {
            best_trace = n.trace;
            front.push(*n);
        }
    }
    if front.len() <= width {
        return front;
    }
    let last = front.len() - 1;
    (0..width)
        .map(|k| {
            front[if width == 1 {
                0
            } else {
                k * last / (width - 1)
            }]
        })
        .collect()
}

impl Planner for Dp {
    fn name(&self) -> &'static str {
        "dp"
    }

    fn plan(
        &mut self,
        prob: &Problem,
        policy: LinkPolicy,
        _rng: &mut Stream,
        warm: Option<&Plan>,
    ) -> Solution {
        let h = prob.horizon;
        let mut evals = 0u64;
        let mut expansions = 0u64;
        let fixed = match policy {
            LinkPolicy::Free => None,
            LinkPolicy::AllOn => Some(prob.available),
            LinkPolicy::AllOff => Some(0),
        };
        let start = warm.copied().unwrap_or_else(Plan::empty);
        let mut plan = match fixed {
            Some(mask) => start.with_links(h, mask),
            None => start,
        };
        if fixed.is_none() {
            let r = prob.rollout(&plan);
            (plan, expansions) = self.link_pass(prob, &r, &plan);
        }
        let mut e = prob.evaluate(&plan);
        evals += 1;
        (plan, e) = self.centroid_pass(prob, plan, e, &mut evals);
        if fixed.is_none() {
            let r = prob.rollout(&plan);
            let (cand, x) = self.link_pass(prob, &r, &plan);
            expansions += x;
            let ce = prob.evaluate(&cand);
            evals += 1;
            if ce.objective < e.objective {
                (plan, e) = (cand, ce);
            }
            // The two constant link policies with the same centroids are
            // always candidates: a planner must never do worse than them.
            for mask in [0, prob.available] {
                let cand = plan.with_links(h, mask);
                let ce = prob.evaluate(&cand);
                evals += 1;
                if ce.objective < e.objective {
                    (plan, e) = (cand, ce);
                }
            }
        }
        Solution {
            plan,
            eval: e,
            evaluations: evals + expansions.div_ceil(h as u64),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nbo::tests::three_uav_problem;
    use crate::rng::stream;

    fn dp() -> Dp {
        Dp::new(8, 6, 40.0, 150.0)
    }

    #[test]
    fn dp_is_no_worse_than_constant_link_policies() {
        for p in [0.01, 0.05, 0.2, 0.5, 0.9] {
            let prob = three_uav_problem(p);
            let mut rng = stream(1, "planner", 0);
            let sol = dp().plan(&prob, LinkPolicy::Free, &mut rng, None);
            let h = prob.horizon;
            for mask in [0, prob.available] {
                // Against the constant policy with the DP's own centroids and
                // with the nominal (zero-offset) ones.
                for base in [sol.plan, Plan::empty()] {
                    let e = prob.evaluate(&base.with_links(h, mask));
                    assert!(
                        sol.eval.objective <= e.objective + 1e-9,
                        "p {p} mask {mask:b}: {} > {}",
                        sol.eval.objective,
                        e.objective
                    );
                }
            }
            assert_eq!(
                sol.eval,
                prob.evaluate(&sol.plan),
                "reported objective is the plan's"
            );
        }
    }

    #[test]
    fn dp_link_pass_matches_exhaustive_on_a_fixed_rollout() {
        // With positions fixed, the DP over covariances with exact dominance
        // and a wide beam finds the optimum of all 4^6 link sequences.
        let prob = three_uav_problem(0.2);
        let plan = Plan::empty();
        let r = prob.rollout(&plan);
        let (best, _) = Dp::new(64, 0, 1.0, 150.0).link_pass(&prob, &r, &plan);
        let got = prob.evaluate_on(&r, &best).objective;
        let mut opt = f64::INFINITY;
        for code in 0..(1u32 << 12) {
            let mut p = plan;
            for t in 0..6 {
                p.links[t] = (((code >> (2 * t)) & 3) as u64) << 1;
            }
            opt = opt.min(prob.evaluate_on(&r, &p).objective);
        }
        assert!(
            (got - opt).abs() <= 1e-9 * opt.abs().max(1.0),
            "dp {got} vs optimum {opt}"
        );
    }

    #[test]
    fn p_trades_links_for_energy() {
        // At p near 1 tracking dominates and the DP links; at p near 0 it
        // cannot afford any link.
        let mut rng = stream(1, "planner", 0);
        let hi = dp().plan(&three_uav_problem(0.99), LinkPolicy::Free, &mut rng, None);
        let lo = dp().plan(&three_uav_problem(0.001), LinkPolicy::Free, &mut rng, None);
        assert!(hi.eval.energy > 0.0);
        assert_eq!(lo.eval.energy, 0.0);
    }

    #[test]
    fn same_inputs_same_plan() {
        let prob = three_uav_problem(0.2);
        let a = dp().plan(&prob, LinkPolicy::Free, &mut stream(3, "planner", 0), None);
        let b = dp().plan(&prob, LinkPolicy::Free, &mut stream(3, "planner", 0), None);
        assert_eq!(a, b);
    }
}

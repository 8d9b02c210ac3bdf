//! `dp`, the main solver, after the paper's "dynamic programming
//! principles": the stage cost depends on the past only through the
//! covariance, so links are chosen by a forward dynamic program whose states
//! are covariances — a state reached more expensively with no less
//! uncertainty is dominated and dropped (Bellman), and the surviving states
//! are capped at a beam of the cheapest ones on the (cost, trace P) front
//! (or a spread along it, [`BeamRule`]). The UAV
//! positions the stages use come from a roll-out of the current plan; links
//! and centroids are then alternated: re-roll-out, then a pattern search over
//! the centroid offsets with the links fixed, then a last link pass, and the
//! constant link policies (all on, all off) at the final centroids.
//!
//! Two things keep it fast without changing what it finds: beyond a few
//! peers a stage expands nested link sets in greedy information order
//! (O(n) sets, see `candidate_sets`), and a pattern-search move of step t
//! re-simulates and re-evaluates steps t.. only (`Trail`), bit for bit
//! what `Problem::evaluate` (eq. 4) would give.

use crate::config::{DpCfg, MAX_HORIZON, MAX_TARGETS};
use crate::control::{self, UavState};
use crate::filter;
use crate::linalg::{Cov, Vec2};
use crate::nbo::{Eval, Motion, Plan, Problem, Rollout, StagePrior};
use crate::rng::Stream;

use super::{LinkPolicy, Planner, Solution};

/// Most available peers for which a stage enumerates every link subset.
const ENUMERATE_MAX: u32 = 6;

pub use crate::config::BeamRule;

/// Link subsets the DP expands at stage t: every subset of the available
/// peers when there are few (≤ [`ENUMERATE_MAX`]), otherwise nested sets
/// S_0 = ∅ ⊂ S_1 ⊂ … ⊂ S_k of the peers in communication range, in greedy
/// information order, so that the stage stays O(n): starting from `covs`
/// (the best beam node's covariances before stage t) predicted and updated
/// with UAV i's own fix, each next peer is the one whose fix lowers
/// Σ_l w_l·trace(P_l,pos) most. Links all cost the same, so for each size
/// the greedy set approximates the most informative one; ordering by
/// distance alone (an earlier version) ignores that a fix from a new bearing
/// is worth more than a nearer one along the same line of sight — R is long
/// along the line of sight (ηr > σθ) — and lost ~3 % of the objective at
/// n = 9 in `colro bench planner`.
/// Returns whether it enumerated every subset (the list then decreases and
/// holds every sub-mask of a set it holds) rather than a nested chain.
fn candidate_sets(prob: &Problem, r: &Rollout, t: usize, covs: &[Cov], out: &mut Vec<u64>) -> bool {
    out.clear();
    let avail = prob.available;
    if avail.count_ones() <= ENUMERATE_MAX {
        // Every sub-mask of `avail`, from `avail` down to 0.
        let mut s = avail;
        loop {
            out.push(s);
            if s == 0 {
                break;
            }
            s = (s - 1) & avail;
        }
        return true;
    }
    let m = prob.beliefs.len();
    let mut prior = [StagePrior::default(); MAX_TARGETS];
    let mut cur = [Cov::zeros(); MAX_TARGETS];
    for l in 0..m {
        prior[l] = prob.stage_prior(&covs[l]);
        cur[l] = prob.stage_own(r, t, l, &prior[l]);
    }
    // Out-of-range peers bring nothing: leave them out of the chain (a set
    // containing one would be skipped, and with it every larger set).
    let mut left = prob.effective_links(r, t, avail);
    // Each peer's fix (its R, or none out of sensing range) is the same in
    // every round: computed once. Peers are ranked by the position trace
    // alone ([`filter::updated_position_trace`]); both give what
    // `Problem::fuse_fix` would, bit for bit.
    let fixes = prob.stage_fixes(r, t, left, &prior[..m]);
    let mut s = 0u64;
    out.push(s);
    while left != 0 {
        let (mut best_j, mut best_v) = (usize::MAX, f64::INFINITY);
        let mut bits = left;
        while bits != 0 {
            let j = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            let v: f64 = (0..m)
                .map(|l| {
                    let trace = match &fixes[l][j] {
                        Some(r) => filter::updated_position_trace(&cur[l], r),
                        None => filter::position_trace(&cur[l]),
                    };
                    // With track fusion the peer's track may be better.
                    let theirs = prob.peer_track(j, l, &prior[l]);
                    let trace = if theirs > 0.0 {
                        trace.min(theirs)
                    } else {
                        trace
                    };
                    prob.beliefs[l].weight * trace
                })
                .sum();
            if v < best_v {
                (best_j, best_v) = (j, v);
            }
        }
        for l in 0..m {
            if let Some(r) = &fixes[l][best_j] {
                cur[l] = filter::update_cov(&cur[l], r);
            }
            cur[l] = prob.track_rule(best_j, l, &prior[l], &cur[l]);
        }
        left &= !(1 << best_j);
        s |= 1 << best_j;
        out.push(s);
    }
    false
}

/// A DP state: the cost so far, the last stage's f̃track and the link
/// sequence; its covariances (one per target) sit in the beam's arena at the
/// node's index, so that copying a node copies ~0.3 KB rather than
/// `MAX_TARGETS` covariances.
#[derive(Clone, Copy, Debug)]
struct Node {
    cost: f64,
    trace: f64,
    links: [u64; MAX_HORIZON],
}

/// The link pass's buffers, kept between decisions (a decision allocates
/// nothing once they have grown).
#[derive(Clone, Debug, Default)]
struct LinkScratch {
    beam: Vec<Node>,
    /// `beam.len() × m` covariances, node k's at `k·m..(k+1)·m`.
    beam_covs: Vec<Cov>,
    next: Vec<Node>,
    next_covs: Vec<Cov>,
    /// Stage t's candidate link sets, their effective sets, and for each
    /// the index of its parent — a candidate with one peer fewer: without
    /// its highest peer when enumerating, the previous set of a nested
    /// chain — or `usize::MAX` for the empty set.
    sets: Vec<u64>,
    eff: Vec<u64>,
    parent: Vec<usize>,
    /// The peer whose fix a set adds to its parent's.
    added: Vec<usize>,
    /// One node's covariances predicted to the stage (m): the prior its
    /// fixes' R is evaluated with.
    prior: Vec<StagePrior>,
    /// The same updated with the own fix (m).
    own: Vec<Cov>,
    /// Per candidate set, one node's stage-t covariances (`sets.len() × m`).
    memo: Vec<Cov>,
    order: Vec<usize>,
    keep: Vec<usize>,
}

/// The dynamic-programming solver (see module docs).
#[derive(Clone, Debug)]
pub struct Dp {
    pub beam_width: usize,
    /// Which front nodes the beam keeps (`beam-rule` of [`Dp::from_cfg`];
    /// another with [`Dp::with_beam_rule`]).
    pub beam_rule: BeamRule,
    pub centroid_rounds: usize,
    pub centroid_step: f64,
    /// Largest centroid offset from the predicted target, m. Without a bound
    /// the search exploits the controller's saturation: a far centroid is
    /// "full throttle" over a short horizon, and warm starts let the offsets
    /// run away (seen at thousands of metres before this bound).
    pub max_offset: f64,
    scratch: LinkScratch,
}

impl Dp {
    /// The solver of `[planner.dp]`, its centroids inside `max_offset`
    /// (`planner.max-offset`, which every solver shares).
    pub fn from_cfg(cfg: &DpCfg, max_offset: f64) -> Self {
        Dp {
            beam_width: cfg.beam_width.max(1),
            beam_rule: cfg.beam_rule,
            centroid_rounds: cfg.centroid_rounds,
            centroid_step: cfg.centroid_step,
            max_offset,
            scratch: LinkScratch::default(),
        }
    }

    /// The same solver with the beam keeping `rule`'s nodes.
    pub fn with_beam_rule(mut self, rule: BeamRule) -> Self {
        self.beam_rule = rule;
        self
    }

    /// Forward DP over the links with positions from `r`; returns the best
    /// link sequence and the number of stage expansions.
    ///
    /// A stage from one node to each candidate set shares its first steps:
    /// the prediction and UAV i's own fix are done once per node, and each
    /// set's covariance is its parent's updated with one more fix — one
    /// update per set instead of |S| + 1 and a prediction. When every
    /// subset is a candidate the parent is S without its highest peer, so
    /// fixes are fused in the order [`Problem::stage`] fuses them (own, then
    /// peers by increasing index) and every node's cost is bit for bit what
    /// `stage` would give. A nested chain adds peers in greedy order
    /// instead, the same posterior up to rounding (the Kalman update's
    /// result does not depend on the order of independent fixes); the plan
    /// dp returns is evaluated by `Problem::evaluate` either way.
    fn link_pass(&mut self, prob: &Problem, r: &Rollout, plan: &Plan) -> (Plan, u64) {
        let h = prob.horizon;
        let m = prob.beliefs.len();
        let sc = &mut self.scratch;
        sc.beam.clear();
        sc.beam.push(Node {
            cost: 0.0,
            trace: 0.0,
            links: [0; MAX_HORIZON],
        });
        sc.beam_covs.clear();
        sc.beam_covs.extend_from_slice(&prob.initial_covs()[..m]);
        let mut expansions = 0u64;
        for t in 0..h {
            // The beam is ordered by cost: beam[0] is its cheapest node.
            let enumerated = candidate_sets(prob, r, t, &sc.beam_covs[..m], &mut sc.sets);
            sc.eff.clear();
            sc.parent.clear();
            sc.added.clear();
            for (c, &s) in sc.sets.iter().enumerate() {
                sc.eff.push(prob.effective_links(r, t, s));
                let parent = if s == 0 {
                    usize::MAX
                } else if enumerated {
                    // Every sub-mask, in decreasing order: the parent drops
                    // the highest peer, so fusing it last keeps `stage`'s
                    // increasing order.
                    let up = s & !(1u64 << (63 - s.leading_zeros()));
                    sc.sets
                        .binary_search_by(|x| up.cmp(x))
                        .expect("a sub-mask's sub-mask is a candidate")
                } else {
                    // A nested chain: the parent is the previous set.
                    c - 1
                };
                let added = if parent == usize::MAX {
                    0
                } else {
                    (s & !sc.sets[parent]).trailing_zeros() as usize
                };
                sc.parent.push(parent);
                sc.added.push(added);
            }
            sc.memo.clear();
            sc.memo.resize(sc.sets.len() * m, Cov::zeros());
            sc.own.clear();
            sc.own.resize(m, Cov::zeros());
            sc.prior.clear();
            sc.prior.resize(m, StagePrior::default());
            sc.next.clear();
            sc.next_covs.clear();
            for (k, node) in sc.beam.iter().enumerate() {
                for l in 0..m {
                    sc.prior[l] = prob.stage_prior(&sc.beam_covs[k * m + l]);
                    sc.own[l] = prob.stage_own(r, t, l, &sc.prior[l]);
                }
                // Parents before children: the enumerated list decreases,
                // the nested chain grows.
                let n_sets = sc.sets.len();
                for i in 0..n_sets {
                    let c = if enumerated { n_sets - 1 - i } else { i };
                    if sc.eff[c] != sc.sets[c] {
                        // Out of range: the same as the subset it reduces
                        // to, which is also a candidate when enumerating.
                        continue;
                    }
                    let pc = sc.parent[c];
                    for l in 0..m {
                        sc.memo[c * m + l] = if pc == usize::MAX {
                            sc.own[l]
                        } else {
                            // The parent is in range too (a subset of s).
                            prob.fuse_fix(r, t, sc.added[c], l, &sc.prior[l], &sc.memo[pc * m + l])
                        };
                    }
                }
                // Nodes in the candidates' order (prune breaks ties by it).
                for (c, &s) in sc.sets.iter().enumerate() {
                    if sc.eff[c] != s {
                        continue;
                    }
                    let post = &sc.memo[c * m..(c + 1) * m];
                    let track = prob.stage_track(post);
                    expansions += 1;
                    let mut links = node.links;
                    links[t] = s;
                    sc.next.push(Node {
                        cost: node.cost + prob.weigh(track, prob.stage_energy(r, t, s)),
                        trace: track,
                        links,
                    });
                    sc.next_covs.extend_from_slice(post);
                }
            }
            prune(
                &sc.next,
                self.beam_width,
                self.beam_rule,
                &mut sc.order,
                &mut sc.keep,
            );
            sc.beam.clear();
            sc.beam_covs.clear();
            for &k in &sc.keep {
                sc.beam.push(sc.next[k]);
                sc.beam_covs
                    .extend_from_slice(&sc.next_covs[k * m..(k + 1) * m]);
            }
        }
        let best = sc
            .beam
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
        stop: &dyn Fn() -> bool,
    ) -> (Plan, Eval) {
        pattern_search(
            prob,
            best,
            best_e,
            self.centroid_step,
            self.centroid_rounds,
            self.max_offset,
            evals,
            stop,
        )
    }
}

/// The per-stage state of one plan's evaluation: the swarm's states and
/// positions, the covariances before each stage and the running sums of
/// f̃track and f̃energy. A candidate that changes the plan from step t0 on
/// has the same motion and stages before t0 (nothing before t0 depends on
/// later centroids or links), so only steps t0..H are simulated and
/// recomputed — with the same operations in the same order, so the
/// objective is bit for bit [`Problem::evaluate`]'s (tested).
struct Trail {
    /// Targets and UAVs.
    m: usize,
    n: usize,
    /// `(H + 1) × m`: entry t holds the covariances before stage t.
    covs: Vec<Cov>,
    /// Running sums before stage t, `H + 1` entries.
    track: Vec<f64>,
    energy: Vec<f64>,
    /// `(H + 1) × n`: the swarm before step t (entry 0: the decision time).
    states: Vec<UavState>,
    /// `H × n`: positions at step t (the roll-out's `positions[t]`).
    pos: Vec<Vec2>,
    /// Step t's pair terms and safety pairs (`H` entries), which depend on
    /// the states before step t and the links only: a candidate changing
    /// the plan from t0 on has step t0's states and links, so it reuses
    /// them. `valid` bit t: entry t belongs to this trail's states, with
    /// UAV i's links `pair_links[t]`.
    pairs: Vec<control::StepPairs>,
    pair_links: [u64; MAX_HORIZON],
    valid: u64,
}

impl Trail {
    fn new(prob: &Problem) -> Self {
        let (h, m, n) = (prob.horizon, prob.beliefs.len(), prob.n());
        let init = prob.initial_covs();
        let mut covs = vec![Cov::zeros(); (h + 1) * m];
        covs[..m].copy_from_slice(&init[..m]);
        let mut states = vec![prob.swarm[0]; (h + 1) * n];
        states[..n].copy_from_slice(&prob.swarm);
        Trail {
            m,
            n,
            covs,
            track: vec![0.0; h + 1],
            energy: vec![0.0; h + 1],
            states,
            pos: vec![Vec2::zeros(); h * n],
            pairs: vec![control::StepPairs::default(); h],
            pair_links: [0; MAX_HORIZON],
            valid: 0,
        }
    }

    /// Adopt `other`'s steps from `t0` on (after accepting its plan); the
    /// pair terms it prepared are swapped in, not copied.
    fn take_from(&mut self, other: &mut Trail, t0: usize) {
        let (m, n) = (self.m, self.n);
        for t in crate::near::bits(other.valid & !crate::low_bits(t0)) {
            std::mem::swap(&mut self.pairs[t], &mut other.pairs[t]);
            self.pair_links[t] = other.pair_links[t];
            self.valid |= 1 << t;
        }
        self.covs[(t0 + 1) * m..].copy_from_slice(&other.covs[(t0 + 1) * m..]);
        self.track[t0 + 1..].copy_from_slice(&other.track[t0 + 1..]);
        self.energy[t0 + 1..].copy_from_slice(&other.energy[t0 + 1..]);
        self.states[(t0 + 1) * n..].copy_from_slice(&other.states[(t0 + 1) * n..]);
        self.pos[t0 * n..].copy_from_slice(&other.pos[t0 * n..]);
    }
}

/// Scratch of [`pattern_search`]: the roll-out (one per thread, reused:
/// `exhaustive` runs a search per link sequence) holding the target means
/// and centroid velocities, which no plan changes; the reference centroids
/// (predicted target, zero offset); the swarm buffers; one stage's
/// covariances; the candidate's trail.
struct Suffix<'a> {
    rollout: &'a mut Rollout,
    reference: [Vec2; MAX_HORIZON],
    cur: Vec<UavState>,
    next: Vec<UavState>,
    work: [Cov; MAX_TARGETS],
    cand: Trail,
    motion: Motion,
}

thread_local! {
    static ROLLOUT: std::cell::RefCell<Box<Rollout>> =
        std::cell::RefCell::new(Box::new(Rollout::zeroed()));
}

impl<'a> Suffix<'a> {
    fn new(prob: &Problem, rollout: &'a mut Rollout) -> Self {
        // Zero offsets: `centroid[t]` is the reference itself (c + 0).
        prob.rollout_into(&Plan::empty(), rollout);
        let mut reference = [Vec2::zeros(); MAX_HORIZON];
        reference[..prob.horizon].copy_from_slice(&rollout.centroid[..prob.horizon]);
        Suffix {
            rollout,
            reference,
            cur: prob.swarm.clone(),
            next: prob.swarm.clone(),
            work: [Cov::zeros(); MAX_TARGETS],
            cand: Trail::new(prob),
            motion: prob.motion(),
        }
    }

    /// Evaluate `plan`, whose steps before `t0` are those of `base`,
    /// writing its steps t0.. into `self.cand`. The motion is
    /// `Problem::rollout_into`'s: the same law (`control::StepPairs`), the
    /// same centroids (i's: reference + offset; each peer with an announced
    /// plan its own, [`Problem::centroid_of`]) and the same graph (i's
    /// links to available peers, and the peers' announced links,
    /// [`crate::nbo::Motion`]).
    fn eval_from(&mut self, prob: &Problem, plan: &Plan, t0: usize, base: &Trail) -> Eval {
        let (m, n, me) = (base.m, base.n, prob.me);
        for t in 0..t0 {
            self.rollout.positions[t][..n].copy_from_slice(&base.pos[t * n..(t + 1) * n]);
        }
        self.cur.copy_from_slice(&base.states[t0 * n..(t0 + 1) * n]);
        self.work[..m].copy_from_slice(&base.covs[t0 * m..(t0 + 1) * m]);
        let (mut track, mut energy) = (base.track[t0], base.energy[t0]);
        self.cand.valid = 0;
        let motion = &self.motion;
        for t in t0..prob.horizon {
            let links = plan.links[t] & prob.available;
            let row = |a: usize| motion.row(me, links, a);
            // Step t0's states are the base's: so are its pairs if the
            // links are too (a pattern-search move changes centroids only).
            let pairs = if t == t0 && base.valid >> t & 1 == 1 && base.pair_links[t] == links {
                &base.pairs[t]
            } else {
                let p = &mut self.cand.pairs[t];
                p.prepare(&prob.field, &self.cur, row, prob.dt);
                self.cand.pair_links[t] = links;
                self.cand.valid |= 1 << t;
                &*p
            };
            let (c, v) = (
                self.reference[t] + plan.offsets[t],
                self.rollout.centroid_velocity[t],
            );
            pairs.step(
                &prob.field,
                &self.cur,
                |u| prob.centroid_of(u, t, c, v),
                prob.dt,
                &mut self.next,
            );
            std::mem::swap(&mut self.cur, &mut self.next);
            for (j, u) in self.cur.iter().enumerate() {
                self.rollout.positions[t][j] = u.position;
                self.cand.pos[t * n + j] = u.position;
            }
            self.cand.states[(t + 1) * n..(t + 2) * n].copy_from_slice(&self.cur);
            let eff = prob.effective_links(self.rollout, t, plan.links[t]);
            track += prob.stage(self.rollout, t, eff, &mut self.work);
            energy += prob.stage_energy(self.rollout, t, eff);
            self.cand.covs[(t + 1) * m..(t + 2) * m].copy_from_slice(&self.work[..m]);
            self.cand.track[t + 1] = track;
            self.cand.energy[t + 1] = energy;
        }
        Eval {
            objective: prob.weigh(track, energy),
            track,
            energy,
        }
    }
}

/// Pattern search over the centroid offsets with the links fixed: per round
/// a common shift of all steps (±step per axis), then each step alone; the
/// step halves when a round finds nothing better. Offsets stay inside the
/// disk of radius `max_offset`. After a move along +axis succeeds the −axis
/// move is skipped: it would only return to the point just left. A move of
/// step t alone re-evaluates stages t.. only ([`Trail`]). Shared with
/// `exhaustive`, which runs it per link sequence. `best_e` must be
/// `prob.evaluate(&best)`.
/// Pattern search over the centroid offsets from `best`; stops early, with
/// the best so far, once `stop()` says so (checked before each candidate).
#[allow(clippy::too_many_arguments)]
pub(crate) fn pattern_search(
    prob: &Problem,
    best: Plan,
    best_e: Eval,
    first_step: f64,
    rounds: usize,
    max_offset: f64,
    evals: &mut u64,
    stop: &dyn Fn() -> bool,
) -> (Plan, Eval) {
    if rounds == 0 || prob.horizon == 0 {
        return (best, best_e);
    }
    ROLLOUT.with_borrow_mut(|rollout| {
        search_with(
            prob, best, best_e, first_step, rounds, max_offset, evals, rollout, stop,
        )
    })
}

#[allow(clippy::too_many_arguments)]
fn search_with(
    prob: &Problem,
    mut best: Plan,
    mut best_e: Eval,
    first_step: f64,
    rounds: usize,
    max_offset: f64,
    evals: &mut u64,
    rollout: &mut Rollout,
    stop: &dyn Fn() -> bool,
) -> (Plan, Eval) {
    let h = prob.horizon;
    let mut step = first_step;
    let dirs = [
        Vec2::new(1.0, 0.0),
        Vec2::new(-1.0, 0.0),
        Vec2::new(0.0, 1.0),
        Vec2::new(0.0, -1.0),
    ];
    let mut sx = Suffix::new(prob, rollout);
    let mut trail = Trail::new(prob);
    // The incumbent's stages (its objective is `best_e`; the stages cost an
    // evaluation, counted).
    let _ = sx.eval_from(prob, &best, 0, &trail);
    *evals += 1;
    trail.take_from(&mut sx.cand, 0);
    // One candidate: `t0` is the first step it changes.
    let mut try_move = |best: &mut Plan,
                        best_e: &mut Eval,
                        trail: &mut Trail,
                        cand: Plan,
                        t0: usize,
                        evals: &mut u64|
     -> bool {
        if cand == *best || stop() {
            return false;
        }
        let e = sx.eval_from(prob, &cand, t0, trail);
        *evals += 1;
        if e.objective < best_e.objective {
            (*best, *best_e) = (cand, e);
            trail.take_from(&mut sx.cand, t0);
            true
        } else {
            false
        }
    };
    for _ in 0..rounds {
        if stop() {
            break;
        }
        let mut improved = false;
        let mut skip = false;
        for (k, d) in dirs.into_iter().enumerate() {
            if k % 2 == 1 && std::mem::take(&mut skip) {
                continue;
            }
            let mut cand = best;
            for t in 0..h {
                cand.offsets[t] = clamp_offset(cand.offsets[t] + d * step, max_offset);
            }
            let ok = try_move(&mut best, &mut best_e, &mut trail, cand, 0, evals);
            improved |= ok;
            skip = ok && k % 2 == 0;
        }
        for t in 0..h {
            let mut skip = false;
            for (k, d) in dirs.into_iter().enumerate() {
                if k % 2 == 1 && std::mem::take(&mut skip) {
                    continue;
                }
                let mut cand = best;
                cand.offsets[t] = clamp_offset(cand.offsets[t] + d * step, max_offset);
                let ok = try_move(&mut best, &mut best_e, &mut trail, cand, t, evals);
                improved |= ok;
                skip = ok && k % 2 == 0;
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

/// Keep the non-dominated nodes on (cost so far, f̃track), at most `width`
/// of them chosen by `rule`: their indices in `nodes`, in `keep`, in the
/// front's order (increasing cost, decreasing trace).
///
/// Dominance: the nodes are taken by increasing cost (equal costs by
/// increasing trace, exact ties in `nodes`' order), and a node survives only
/// if its trace is below that of every node before it by more than 1e-12;
/// so a node costlier than another and no less uncertain (within 1e-12) is
/// dropped, and of two nodes with equal cost and trace the first in `nodes`
/// stays. When the front is longer than `width` (F > width nodes, positions
/// 0 … F − 1 by cost): [`BeamRule::Spread`] keeps positions
/// ⌊k·(F − 1)/(width − 1)⌋ for k = 0 … width − 1 (both ends included; a
/// front of 7 at width 3: 0, 3, 6), [`BeamRule::Cheapest`] positions
/// 0 … width − 1. At width 1 both keep position 0, the cheapest node.
fn prune(
    nodes: &[Node],
    width: usize,
    rule: BeamRule,
    order: &mut Vec<usize>,
    keep: &mut Vec<usize>,
) {
    order.clear();
    order.extend(0..nodes.len());
    // A stable sort: ties keep the nodes' order.
    order.sort_by(|&a, &b| {
        let (a, b) = (&nodes[a], &nodes[b]);
        a.cost.total_cmp(&b.cost).then(a.trace.total_cmp(&b.trace))
    });
    // `keep` first holds the whole front.
    keep.clear();
    let mut best_trace = f64::INFINITY;
    for &i in order.iter() {
        // Cheaper nodes came first: this one survives only if it is less
        // uncertain than every cheaper one.
        if nodes[i].trace < best_trace - 1e-12 {
            best_trace = nodes[i].trace;
            keep.push(i);
        }
    }
    if keep.len() <= width {
        return;
    }
    if rule == BeamRule::Spread {
        let last = keep.len() - 1;
        // Spread picks k·last/(width − 1) are increasing, so picking in
        // place from the front reads each entry before it is overwritten.
        for k in 0..width {
            keep[k] = keep[if width == 1 {
                0
            } else {
                k * last / (width - 1)
            }];
        }
    }
    keep.truncate(width);
}

impl Planner for Dp {
    fn name(&self) -> &'static str {
        "dp"
    }

    fn plan(
        &mut self,
        prob: &Problem,
        policy: LinkPolicy,
        rng: &mut Stream,
        warm: Option<&Plan>,
    ) -> Solution {
        self.plan_within(prob, policy, rng, warm, &super::never)
    }

    /// Anytime: a complete plan exists after the first link pass; the
    /// centroid search and the second link pass only improve it, so a stop
    /// skips what is left of them. The constant link policies are always
    /// tried (two evaluations), so a cut plan is still never worse than
    /// them.
    fn plan_within(
        &mut self,
        prob: &Problem,
        policy: LinkPolicy,
        _rng: &mut Stream,
        warm: Option<&Plan>,
        stop: &dyn Fn() -> bool,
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
        (plan, e) = self.centroid_pass(prob, plan, e, &mut evals, stop);
        let cut = stop();
        if fixed.is_none() {
            if !cut {
                let r = prob.rollout(&plan);
                let (cand, x) = self.link_pass(prob, &r, &plan);
                expansions += x;
                let ce = prob.evaluate(&cand);
                evals += 1;
                if ce.objective < e.objective {
                    (plan, e) = (cand, ce);
                }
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
            cut,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nbo::PeerPlan;
    use crate::nbo::tests::three_uav_problem;
    use crate::rng::stream;

    /// dp at its launch-file defaults: beam 8, 6 rounds from 40 m, offsets
    /// within 150 m.
    fn dp() -> Dp {
        Dp::from_cfg(&DpCfg::default(), 150.0)
    }

    #[test]
    fn a_stop_cuts_the_search_and_keeps_the_contract() {
        let prob = three_uav_problem(0.2);
        let mut rng = stream(1, "planner", 0);
        let full = dp().plan(&prob, LinkPolicy::Free, &mut rng, None);
        assert!(!full.cut, "no stop, no cut");
        // A stop that fires at once: the first link pass and its plan (one
        // evaluation), the pattern search's incumbent (one), then only the
        // two constant link policies (two); no centroid move is tried.
        let cut = dp().plan_within(&prob, LinkPolicy::Free, &mut rng, None, &|| true);
        assert!(cut.cut);
        crate::planner::contract::assert_no_worse_than_constant_links(&prob, &cut, "cut");
        assert_eq!(
            cut.eval,
            prob.evaluate(&cut.plan),
            "reported objective is the plan's"
        );
        assert!(
            cut.evaluations < full.evaluations,
            "{} vs {}",
            cut.evaluations,
            full.evaluations
        );
        assert!(full.eval.objective <= cut.eval.objective);
        // A stop that never fires is the plain call, bit for bit.
        let never = dp().plan_within(
            &prob,
            LinkPolicy::Free,
            &mut rng,
            None,
            &super::super::never,
        );
        assert_eq!(never, full);
    }

    #[test]
    fn dp_is_no_worse_than_constant_link_policies() {
        for p in [0.01, 0.05, 0.2, 0.5, 0.9] {
            let prob = three_uav_problem(p);
            let mut rng = stream(1, "planner", 0);
            let sol = dp().plan(&prob, LinkPolicy::Free, &mut rng, None);
            crate::planner::contract::assert_no_worse_than_constant_links(
                &prob,
                &sol,
                &format!("p {p}"),
            );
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
        let wide = DpCfg {
            beam_width: 64,
            centroid_rounds: 0,
            centroid_step: 1.0,
            ..DpCfg::default()
        };
        let (best, _) = Dp::from_cfg(&wide, 150.0).link_pass(&prob, &r, &plan);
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
    fn suffix_evaluation_is_bit_for_bit_evaluate() {
        // A plan changed from step t0 on, evaluated from the incumbent's
        // stages before t0, gives exactly Problem::evaluate's Eval.
        // Variants 3.. squeeze the swarm to a tenth (10–50 m apart): the
        // field's spread and collision terms and the safety layer's pairs
        // then act, and a move that keeps step t0's links reuses them.
        // Variants 6.. are a multi-target problem whose peers announced
        // plans (their own centroids and links, under either link rule):
        // the roll-out flies them so, and so must the search.
        for variant in 0..12 {
            let mut prob = crate::planner::exhaustive::instance(4, 6, variant % 3);
            if variant % 6 >= 3 {
                for u in &mut prob.swarm {
                    u.position *= 0.1;
                }
            }
            if variant >= 6 {
                with_peer_plans(&mut prob, variant % 2 == 1);
            }
            let mut base = Plan::empty().with_links(6, 0b0110);
            base.offsets[2] = Vec2::new(30.0, -20.0);
            let mut rollout = Rollout::zeroed();
            let mut sx = Suffix::new(&prob, &mut rollout);
            let mut trail = Trail::new(&prob);
            assert_eq!(sx.eval_from(&prob, &base, 0, &trail), prob.evaluate(&base));
            trail.take_from(&mut sx.cand, 0);
            // A chain of moves, each accepted: the trail follows the
            // incumbent, and stale scratch from an earlier candidate never
            // leaks into a later one.
            let mut r = crate::rng::stream(variant, "test", 0);
            for k in 0..30 {
                let t0 = (crate::rng::uniform01(&mut r) * 6.0) as usize;
                let mut cand = base;
                for t in t0..6 {
                    if t == t0 || crate::rng::uniform01(&mut r) < 0.3 {
                        cand.offsets[t] += Vec2::new(
                            40.0 * crate::rng::uniform01(&mut r) - 20.0,
                            40.0 * crate::rng::uniform01(&mut r) - 20.0,
                        );
                        cand.links[t] ^= 0b1010 & (k as u64 * 2);
                    }
                }
                let e = sx.eval_from(&prob, &cand, t0, &trail);
                assert_eq!(
                    e,
                    prob.evaluate(&cand),
                    "variant {variant} move {k} t0 {t0}"
                );
                if k % 3 != 2 {
                    base = cand;
                    trail.take_from(&mut sx.cand, t0);
                }
            }
        }
    }

    /// A second target 800 m off the first (equal weights) and announced
    /// plans: 1 flies toward (600, 200) at 5 m/s along x and requests links
    /// with 0, 2 and 3; 2 flies toward (−300, 400) and requests 1; 3 flies
    /// toward (200, −500) and requests nothing. Under "both" 1–2 is a
    /// link, under "either" 1–2 and 1–3 (0's announcement is i's own, not
    /// flown).
    fn with_peer_plans(prob: &mut Problem, either: bool) {
        let mut far = prob.beliefs[0];
        far.mean[0] += 800.0;
        far.weight = 0.5;
        prob.beliefs[0].weight = 0.5;
        prob.beliefs.push(far);
        let plan = |x: f64, y: f64, vx: f64, requests: u64| {
            Some(PeerPlan {
                centroid: Vec2::new(x, y),
                velocity: Vec2::new(vx, 0.0),
                requests,
            })
        };
        prob.peer_plans = vec![
            plan(0.0, 0.0, 0.0, 0b0110),
            plan(600.0, 200.0, 5.0, 0b1101),
            plan(-300.0, 400.0, 0.0, 0b0010),
            plan(200.0, -500.0, 0.0, 0),
        ];
        prob.peer_link_either = either;
        let m = prob.motion();
        let (both, any) = (0b0100, 0b1100);
        assert_eq!(m.row(0, 0, 1), if either { any } else { both });
    }

    /// A hand-made DP node: only cost and trace matter to `prune`.
    fn node(cost: f64, trace: f64) -> Node {
        Node {
            cost,
            trace,
            links: [0; MAX_HORIZON],
        }
    }

    fn kept(nodes: &[Node], width: usize, rule: BeamRule) -> Vec<usize> {
        let (mut order, mut keep) = (Vec::new(), Vec::new());
        prune(nodes, width, rule, &mut order, &mut keep);
        keep
    }

    /// A front of 7 (F0 … F6 by cost, trace falling) with two dominated
    /// nodes between F0 and F1, in shuffled order. Index in `nodes`:
    ///   0: F3 (4, 40)   1: d  (1.5, 70)   2: F6 (7, 10)   3: F0 (1, 70)
    ///   4: F5 (6, 20)   5: F1 (2, 60)     6: d  (1.8, 75) 7: F2 (3, 50)
    ///   8: F4 (5, 30)
    /// So the front by position is indices [3, 5, 7, 0, 8, 4, 2].
    fn front_of_seven() -> Vec<Node> {
        vec![
            node(4.0, 40.0),
            node(1.5, 70.0),
            node(7.0, 10.0),
            node(1.0, 70.0),
            node(6.0, 20.0),
            node(2.0, 60.0),
            node(1.8, 75.0),
            node(3.0, 50.0),
            node(5.0, 30.0),
        ]
    }

    #[test]
    fn prune_drops_dominated_nodes() {
        // Catches the dominance rule disabled (every node kept).
        // 0 (1, 5) is cheapest; 1 (2, 5) costs more at the same trace and
        // 2 (3, 6) costs more at a higher trace: both dominated by 0;
        // 3 (4, 1) costs most but is the least uncertain: on the front.
        let nodes = [
            node(1.0, 5.0),
            node(2.0, 5.0),
            node(3.0, 6.0),
            node(4.0, 1.0),
        ];
        for rule in [BeamRule::Spread, BeamRule::Cheapest] {
            // A front within the width is kept whole, by cost.
            assert_eq!(kept(&nodes, 8, rule), [0, 3], "{rule:?}");
            assert_eq!(kept(&nodes, 2, rule), [0, 3], "{rule:?}");
        }
    }

    #[test]
    fn prune_ties_within_1e12_are_dominated() {
        // Catches the dominance rule disabled, and a test
        // without the 1e-12 tolerance or without the trace tie-break of
        // equal costs.
        //   0 (1, 3): equal cost to 1 and more uncertain: dropped;
        //   1 (1, 2): the cheapest, least uncertain of cost 1: kept;
        //   2 (2, 2 − 5e-13): less uncertain than 1 by < 1e-12: dropped;
        //   3 (3, 2 − 2e-12): less uncertain by > 1e-12: kept;
        //   4 the same as 3, later in `nodes`: dropped (3 stays).
        let t = 2.0;
        let nodes = [
            node(1.0, 3.0),
            node(1.0, t),
            node(2.0, t - 5e-13),
            node(3.0, t - 2e-12),
            node(3.0, t - 2e-12),
        ];
        for rule in [BeamRule::Spread, BeamRule::Cheapest] {
            assert_eq!(kept(&nodes, 8, rule), [1, 3], "{rule:?}");
        }
    }

    #[test]
    fn spread_beam_keeps_evenly_spaced_front_positions() {
        // Catches the spread rule keeping the `width`
        // cheapest (positions 0, 1, 2 = [3, 5, 7]), and the dominance rule disabled (with the
        // two dominated nodes on the "front", 9 long: positions 0, 4, 8 =
        // [3, 7, 2]).
        let nodes = front_of_seven();
        // F = 7, width 3: positions ⌊k·6/2⌋ = 0, 3, 6 → indices 3, 0, 2.
        assert_eq!(kept(&nodes, 3, BeamRule::Spread), [3, 0, 2]);
        // Width 2: the two ends, positions 0 and 6.
        assert_eq!(kept(&nodes, 2, BeamRule::Spread), [3, 2]);
        // Width 4: ⌊k·6/3⌋ = 0, 2, 4, 6 → indices 3, 7, 8, 2.
        assert_eq!(kept(&nodes, 4, BeamRule::Spread), [3, 7, 8, 2]);
        // Width 5: ⌊k·6/4⌋ = 0, 1, 3, 4, 6 → indices 3, 5, 0, 8, 2.
        assert_eq!(kept(&nodes, 5, BeamRule::Spread), [3, 5, 0, 8, 2]);
    }

    #[test]
    fn cheapest_beam_keeps_the_cheapest_front_positions() {
        // Catches the cheapest rule spreading ([3, 0, 2]) and the dominance
        // rule disabled (the dominated nodes among the cheapest: [3, 1, 6]).
        let nodes = front_of_seven();
        // F = 7, width 3: positions 0, 1, 2 → indices 3, 5, 7.
        assert_eq!(kept(&nodes, 3, BeamRule::Cheapest), [3, 5, 7]);
        // Width 6: positions 0 … 5 → all but F6 (index 2).
        assert_eq!(kept(&nodes, 6, BeamRule::Cheapest), [3, 5, 7, 0, 8, 4]);
    }

    #[test]
    fn width_one_keeps_the_cheapest() {
        // Catches a width-1 spread that takes another end of the front
        // (`if width == 1 { last }`: index 2, F6), which neither the
        // dominance rule disabled nor the spread rule keeping the cheapest
        // changes.
        let nodes = front_of_seven();
        for rule in [BeamRule::Spread, BeamRule::Cheapest] {
            assert_eq!(kept(&nodes, 1, rule), [3], "{rule:?}");
        }
    }

    #[test]
    fn beam_rule_is_a_planner_key() {
        let launch = r#"
            [[targets]]
            id = 0
            position = [0.0, 0.0]
            velocity = [10.0, 0.0]
            [[uavs]]
            id = 0
            position = [-100.0, 0.0]
        "#;
        let s = crate::settings::parse("t.toml", launch, &[]).unwrap();
        assert_eq!(s.launch.planner.dp.beam_rule, BeamRule::default());
        for rule in [BeamRule::Spread, BeamRule::Cheapest] {
            let set = format!("planner.dp.beam-rule=\"{}\"", rule.as_str());
            let s = crate::settings::parse("t.toml", launch, &[set]).unwrap();
            assert_eq!(s.launch.planner.dp.beam_rule, rule);
            // from_config hands it to the solver: dp's plan with the rule
            // is the plan of a Dp built with it.
            let prob = three_uav_problem(0.2);
            let mut a = crate::planner::from_config(&s.launch.planner);
            let b = dp().with_beam_rule(rule).plan(
                &prob,
                LinkPolicy::Free,
                &mut stream(1, "planner", 0),
                None,
            );
            assert_eq!(
                a.plan(&prob, LinkPolicy::Free, &mut stream(1, "planner", 0), None),
                b
            );
        }
        let e = crate::settings::parse(
            "t.toml",
            launch,
            &["planner.dp.beam-rule=\"widest\"".into()],
        )
        .unwrap_err();
        assert!(e.to_string().contains("planner.dp.beam-rule"), "{e}");
    }

    #[test]
    fn same_inputs_same_plan() {
        let prob = three_uav_problem(0.2);
        let a = dp().plan(&prob, LinkPolicy::Free, &mut stream(3, "planner", 0), None);
        let b = dp().plan(&prob, LinkPolicy::Free, &mut stream(3, "planner", 0), None);
        assert_eq!(a, b);
    }
}

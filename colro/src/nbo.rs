//! The NBO objective of eq. 4, from one UAV's perspective.
//!
//! Nominal belief-state optimization (paper II-A1) replaces the future noise
//! by its mean (zero): the target mean is propagated by F alone, and the
//! covariance by the Kalman recursion — predict, then one Joseph update per
//! measurement that the planned graph G_t would bring to UAV i, taken from
//! where the potential field (the same law the UAVs fly, `control.rs`) would
//! put the UAVs. Nothing here allocates: the planners call [`Problem::evaluate`]
//! thousands of times per decision.
//!
//! Horizon step t = 0..H−1 stands for time k+t+1 after a decision at k:
//! the swarm moves toward C_t, then measures, with links G_t.
//!
//! * f̃track(t) = Σ_l w_l · trace(P_l,pos) — the position block (m²); the
//!   velocity and acceleration blocks are in other units and would swamp it.
//! * f̃energy(t) = Σ_j G_t(i,j) · 2 · linkcost(i,j) — eq. 2 sums over ordered
//!   pairs, so an active link costs the two messages it carries.
//! * objective = Σ_t p·f̃track(t) + (1−p)·f̃energy(t).
//!
//! A link counts (for measurements and for energy) only if the peer is
//! available (alive, battery left, allowed by the mode) and inside r_comm at
//! the predicted positions; i assumes the peer will grant what i requests.

use crate::config::{MAX_HORIZON, MAX_TARGETS, MAX_VIEW};
use crate::control::{self, Field, UavState};
use crate::filter;
use crate::linalg::{Cov, Mat2, State, Vec2};
use crate::sensor::{SensorModel, Spread};

/// The covariance before a stage, predicted to it ([`Problem::stage_prior`]),
/// its position spread prepared once for the fused R of every fix of the
/// stage, and how much the prediction grew the position trace (what a
/// peer's track ages by in the step it travels: [`Problem::peer_track`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StagePrior {
    pub cov: Cov,
    pub spread: Spread,
    pub growth: f64,
}

/// One target's belief at the decision time, its weight in f̃track (1 for
/// a single target; eq. 13's 1/s_c for clusters; with track fusion the
/// picture's weight for a target outside them), and its weight in the
/// reference centroid (eq. 13's: 0 outside the chosen clusters).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetBelief {
    pub mean: State,
    pub cov: Cov,
    pub weight: f64,
    pub steer: f64,
    /// Whether the plan counts fixes of this target (those it follows);
    /// with track fusion a target outside the chosen clusters counts only
    /// by the tracks links bring ([`Problem::track_rule`]): its own and its
    /// peers' fixes of it from afar are not worth flying for.
    pub fixes: bool,
}

/// What a planner decides: for each horizon step the set of peers UAV i
/// requests links with (bit j), and the centroid's offset from the predicted
/// (weighted) target position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plan {
    pub links: [u64; MAX_HORIZON],
    pub offsets: [Vec2; MAX_HORIZON],
}

impl Plan {
    pub fn empty() -> Self {
        Plan {
            links: [0; MAX_HORIZON],
            offsets: [Vec2::zeros(); MAX_HORIZON],
        }
    }
    /// The same centroid offsets with every step's links set to `mask`.
    pub fn with_links(mut self, horizon: usize, mask: u64) -> Self {
        self.links[..horizon].fill(mask);
        self
    }
    /// The plan for the next decision: drop step 0, repeat the last step.
    pub fn shifted(&self, horizon: usize) -> Self {
        let mut p = *self;
        if horizon > 1 {
            p.links.copy_within(1..horizon, 0);
            p.offsets.copy_within(1..horizon, 0);
        }
        p
    }
}

/// Objective and its two terms (already weighted by p and 1−p in `objective`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eval {
    pub objective: f64,
    /// Σ_t f̃track(t), m².
    pub track: f64,
    /// Σ_t f̃energy(t), link-cost units.
    pub energy: f64,
}

/// The planning problem of UAV `me` at one decision (eq. 4, one target group).
#[derive(Clone, Debug)]
pub struct Problem {
    pub me: usize,
    /// Every UAV's state at the decision time (from the beacons).
    pub swarm: Vec<UavState>,
    pub beliefs: Vec<TargetBelief>,
    /// Transition F and process noise Q for one step.
    pub f: Cov,
    pub q: Cov,
    pub sensor: SensorModel,
    pub field: Field,
    pub dt: f64,
    pub horizon: usize,
    /// Weight p of eq. 4.
    pub p: f64,
    pub link_cost: f64,
    /// φ of eq. 14: with it a link costs φ·distance per message at the
    /// predicted positions, and `link_cost` is unused.
    pub link_cost_per_m: Option<f64>,
    pub r_comm: f64,
    /// Peers that may be linked (bit j); never includes `me`.
    pub available: u64,
    /// Several targets: per UAV, the plan it announced ([`PeerPlan`]), or
    /// `None` to roll it out toward UAV i's own centroid with no links to
    /// other peers. Empty with one target: every UAV toward i's centroid.
    pub peer_plans: Vec<Option<PeerPlan>>,
    /// With peer plans: whether a link between two peers needs the request
    /// of either (`link-rule = "either"`) or of both.
    pub peer_link_either: bool,
    /// Track fusion: per UAV, the picture its beacon announced (position
    /// trace of each belief's target, 0: none), with which a link brings
    /// the peer's track ([`Problem::track_rule`]). Empty without track
    /// fusion: a link brings the peer's fix alone.
    pub peer_pictures: Vec<[f64; MAX_TARGETS]>,
    /// The peers (bit j) whose link with i counts as one in the field (the
    /// link and spreading terms of `control.rs`): every peer, but with track
    /// fusion only those that follow a cluster of i's — a link to another
    /// cluster's UAV carries tracks, not a formation, and such a UAV is
    /// spread from as if unlinked (`step::agent`'s `pull`).
    pub pull: u64,
}

/// What a peer announced in its beacon: the centroid it flies toward after
/// the decision time, that centroid's velocity, and the links it requested
/// (bit j), taken to hold over the horizon.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeerPlan {
    pub centroid: Vec2,
    pub velocity: Vec2,
    pub requests: u64,
}

/// The graph the roll-out flies besides i's planned links: each peer that
/// announced a plan is linked to the announced peers its requests make a
/// link with under the run's link rule, the same all along the horizon;
/// the other peers' links are unknown and taken as off.
#[derive(Clone, Copy, Debug)]
pub struct Motion {
    peer_links: [u64; MAX_VIEW],
    /// [`Problem::pull`].
    pull: u64,
}

impl Motion {
    /// UAV a's links (bit b) that the field flies by, at a step where i
    /// (`me`) has the effective requests `links`: of i's, those that pull
    /// ([`Problem::pull`]).
    pub fn row(&self, me: usize, links: u64, a: usize) -> u64 {
        let links = links & self.pull;
        self.peer_links[a]
            | if a == me {
                links
            } else {
                (links >> a & 1) << me
            }
    }
}

/// Scratch of one nominal roll-out: predicted target means and centroids, and
/// UAV positions after each step. Fixed size, on the stack.
#[derive(Clone, Copy)]
pub struct Rollout {
    pub centroid: [Vec2; MAX_HORIZON],
    pub centroid_velocity: [Vec2; MAX_HORIZON],
    /// Predicted target means at k+t+1.
    pub means: [[State; MAX_TARGETS]; MAX_HORIZON],
    /// Positions at k+t+1 of every UAV.
    pub positions: [[Vec2; MAX_VIEW]; MAX_HORIZON],
    /// The swarm before and after one step of the roll-out, alternating:
    /// kept here so that an evaluation neither initializes nor copies two
    /// MAX_VIEW arrays (~4 KB) when n is small.
    swarm: [[UavState; MAX_VIEW]; 2],
}

thread_local! {
    /// The roll-out scratch of [`Problem::evaluate`], one per thread:
    /// initializing a fresh ~57 KB Rollout (element by element, nalgebra's
    /// zeros are not const) took most of an evaluation's time.
    static SCRATCH: std::cell::RefCell<Box<Rollout>> =
        std::cell::RefCell::new(Box::new(Rollout::zeroed()));
}

impl Rollout {
    pub fn zeroed() -> Self {
        Rollout {
            centroid: [Vec2::zeros(); MAX_HORIZON],
            centroid_velocity: [Vec2::zeros(); MAX_HORIZON],
            means: [[State::zeros(); MAX_TARGETS]; MAX_HORIZON],
            positions: [[Vec2::zeros(); MAX_VIEW]; MAX_HORIZON],
            swarm: [[UavState {
                position: Vec2::zeros(),
                velocity: Vec2::zeros(),
            }; MAX_VIEW]; 2],
        }
    }
}

impl Problem {
    pub fn n(&self) -> usize {
        self.swarm.len()
    }

    /// The target means along the horizon and the reference centroid (the
    /// weighted predicted position) and its velocity, before any offset.
    fn predicted_means(&self, out: &mut Rollout) {
        let mut means = [State::zeros(); MAX_TARGETS];
        for (l, b) in self.beliefs.iter().enumerate() {
            means[l] = b.mean;
        }
        let wsum: f64 = self.beliefs.iter().map(|b| b.steer).sum::<f64>().max(1e-12);
        for t in 0..self.horizon {
            let mut c = Vec2::zeros();
            let mut v = Vec2::zeros();
            for (l, b) in self.beliefs.iter().enumerate() {
                means[l] = self.f * means[l];
                c += b.steer * Vec2::new(means[l][0], means[l][1]);
                v += b.steer * Vec2::new(means[l][2], means[l][3]);
            }
            out.means[t] = means;
            out.centroid[t] = c / wsum;
            out.centroid_velocity[t] = v / wsum;
        }
    }

    /// Simulate the swarm under `plan`: positions at every horizon step.
    pub fn rollout(&self, plan: &Plan) -> Rollout {
        let mut r = Rollout::zeroed();
        self.rollout_into(plan, &mut r);
        r
    }

    /// [`Problem::rollout`] into `r`, overwriting every entry the horizon
    /// and the swarm use, whatever `r` held before.
    pub fn rollout_into(&self, plan: &Plan, r: &mut Rollout) {
        let n = self.n();
        self.predicted_means(r);
        let [a, b] = &mut r.swarm;
        let (mut cur, mut next) = (&mut a[..n], &mut b[..n]);
        cur.copy_from_slice(&self.swarm);
        let motion = self.motion();
        for t in 0..self.horizon {
            r.centroid[t] += plan.offsets[t];
            let links = plan.links[t];
            let (c, v) = (r.centroid[t], r.centroid_velocity[t]);
            control::step_swarm_each(
                &self.field,
                cur,
                |u| self.centroid_of(u, t, c, v),
                |a| motion.row(self.me, links & self.available, a),
                self.dt,
                next,
            );
            std::mem::swap(&mut cur, &mut next);
            for (p, u) in r.positions[t].iter_mut().zip(cur.iter()) {
                *p = u.position;
            }
        }
    }

    /// The links between peers that the roll-out flies, from their
    /// announced plans ([`Motion`]): the same for every plan of i's.
    pub fn motion(&self) -> Motion {
        let me = self.me;
        let mut peer_links = [0u64; MAX_VIEW];
        let plan_of = |u: usize| self.plan_of(u);
        let planned = (0..self.n())
            .filter(|&u| plan_of(u).is_some())
            .fold(0u64, |m, u| m | 1 << u);
        // asked_by[a] bit b: peer b requested a.
        let mut asked_by = [0u64; MAX_VIEW];
        for b in crate::near::bits(planned) {
            let req = plan_of(b).map_or(0, |p| p.requests) & planned;
            for a in crate::near::bits(req) {
                asked_by[a] |= 1 << b;
            }
        }
        for a in crate::near::bits(planned) {
            let req = plan_of(a).map_or(0, |p| p.requests) & planned;
            peer_links[a] = if self.peer_link_either {
                req | asked_by[a]
            } else {
                req & asked_by[a]
            };
        }
        debug_assert!(peer_links[me] == 0, "i's own links are its plan's");
        Motion {
            peer_links,
            pull: self.pull,
        }
    }

    /// The plan peer `u` announced, if the roll-out flies it by one (never
    /// UAV i itself, whose plan is the one evaluated).
    fn plan_of(&self, u: usize) -> Option<PeerPlan> {
        self.peer_plans
            .get(u)
            .copied()
            .flatten()
            .filter(|_| u != self.me)
    }

    /// The centroid (and its velocity) UAV `u` flies toward at horizon step
    /// t, when i's is `(c, v)`: a peer's announced centroid moved on with
    /// its velocity, else i's own.
    pub fn centroid_of(&self, u: usize, t: usize, c: Vec2, v: Vec2) -> (Vec2, Vec2) {
        match self.plan_of(u) {
            Some(p) => (
                p.centroid + p.velocity * ((t + 1) as f64 * self.dt),
                p.velocity,
            ),
            None => (c, v),
        }
    }

    /// Peers whose links at horizon step t would be active (requested,
    /// available, inside r_comm).
    pub fn effective_links(&self, r: &Rollout, t: usize, links: u64) -> u64 {
        let mut eff = 0u64;
        let mut bits = links & self.available;
        let me = r.positions[t][self.me];
        while bits != 0 {
            let j = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            if (r.positions[t][j] - me).norm() <= self.r_comm {
                eff |= 1 << j;
            }
        }
        eff
    }

    /// One stage of the covariance recursion: predict, then fuse own and
    /// linked measurements at step t. Returns the stage's f̃track.
    pub fn stage(
        &self,
        r: &Rollout,
        t: usize,
        eff_links: u64,
        covs: &mut [Cov; MAX_TARGETS],
    ) -> f64 {
        let mut track = 0.0;
        for (l, b) in self.beliefs.iter().enumerate() {
            let prior = self.stage_prior(&covs[l]);
            let own = self.stage_own(r, t, l, &prior);
            let p = self.fuse_links(r, t, l, &prior, &own, eff_links);
            covs[l] = p;
            track += b.weight * filter::position_trace(&p);
        }
        track
    }

    /// `p` updated with the fix of target l from each peer in `eff_links`,
    /// in increasing index order; `prior` is the stage's (what the fixes'
    /// R is evaluated with).
    pub fn fuse_links(
        &self,
        r: &Rollout,
        t: usize,
        l: usize,
        prior: &StagePrior,
        p: &Cov,
        eff_links: u64,
    ) -> Cov {
        let mut p = *p;
        let mut bits = eff_links;
        while bits != 0 {
            let j = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            p = self.fuse_fix(r, t, j, l, prior, &p);
        }
        p
    }

    /// The covariance before stage t, predicted to it: the prior every fix
    /// of the stage is fused into, and whose position block the fixes' R is
    /// evaluated with, as a running filter does (`sensor.fusion-r`). UAV i
    /// plans its peers' fixes with its own prior; each peer will evaluate
    /// its R with its own.
    pub fn stage_prior(&self, cov: &Cov) -> StagePrior {
        let before = filter::position_trace(cov);
        let cov = filter::predict_cov(cov, &self.f, &self.q);
        StagePrior {
            cov,
            spread: self.sensor.spread(&filter::position_cov(&cov)),
            // A covariance with no position uncertainty (none in practice)
            // ages a track by nothing.
            growth: if before > 0.0 {
                filter::position_trace(&cov) / before
            } else {
                1.0
            },
        }
    }

    /// The part of [`Problem::stage`] that every link set shares, for
    /// target l: the stage's `prior` ([`Problem::stage_prior`]) updated
    /// with UAV i's own fix. A stage is this, then [`Problem::fuse_fix`]
    /// for each linked peer in increasing index order, then
    /// [`Problem::stage_track`]; `dp`'s link pass composes the same calls
    /// (in the same order when it enumerates every subset, so its costs are
    /// then bit for bit these).
    pub fn stage_own(&self, r: &Rollout, t: usize, l: usize, prior: &StagePrior) -> Cov {
        self.fuse_fix(r, t, self.me, l, prior, &prior.cov)
    }

    /// `p` updated with UAV j's fix of target l at step t, its R evaluated
    /// with the stage's `prior`; or `p` itself if the target is outside j's
    /// sensing range.
    pub fn fuse_fix(
        &self,
        r: &Rollout,
        t: usize,
        j: usize,
        l: usize,
        prior: &StagePrior,
        p: &Cov,
    ) -> Cov {
        let p = match self.fix_r(r, t, j, l, prior) {
            Some(rj) => filter::update_cov(p, &rj),
            None => *p,
        };
        if j == self.me {
            p
        } else {
            self.track_rule(j, l, prior, &p)
        }
    }

    /// The position trace of the track a link with peer j brings of target
    /// l at a stage, nominally, with track fusion (0: none): the trace j
    /// announced, aged by the step it travels. A share carries its sender's
    /// estimate of the step before, predicted by the receiver to now: none
    /// of the fixes of the stage are in it, so it is the announced trace
    /// grown as this stage's prediction grows ours (`prior.growth`). Early
    /// in a run, when the prediction doubles a trace, a peer's track brings
    /// little a fix of the stage would not, and a plan that counted it at
    /// its announced trace gave up the links whose fixes the picture needed.
    pub fn peer_track(&self, j: usize, l: usize, prior: &StagePrior) -> f64 {
        self.peer_pictures
            .get(j)
            .map_or(0.0, |p| p[l] * prior.growth)
    }

    /// What a link with peer j brings of target l besides its fix, with
    /// track fusion: its track ([`Problem::peer_track`]), which the
    /// receiver's covariance intersection takes when it is the better one.
    /// Nominally, `p` scaled down so that its position trace is the track's,
    /// when that is smaller (CI's ends, ω ∈ {0, 1}: the optimum between
    /// them is no worse, so the plan never counts on more than fusion
    /// gives). Without track fusion, or a peer that announced nothing
    /// better, `p`.
    pub fn track_rule(&self, j: usize, l: usize, prior: &StagePrior, p: &Cov) -> Cov {
        let (theirs, mine) = (self.peer_track(j, l, prior), filter::position_trace(p));
        if theirs > 0.0 && theirs < mine {
            p * (theirs / mine)
        } else {
            *p
        }
    }

    /// The R of UAV j's fix of target l at step t (evaluated with the
    /// stage's `prior`), or `None` if the target is outside j's range.
    /// A sensor that misses a target with probability 1 − P_D is planned
    /// with the fix's expected information, P_D·R⁻¹: the fix counted at
    /// R / P_D (the information reduction factor of a sensor without
    /// clutter; docs/model.md, "Missed detections").
    fn fix_r(&self, r: &Rollout, t: usize, j: usize, l: usize, prior: &StagePrior) -> Option<Mat2> {
        if !self.beliefs[l].fixes {
            return None;
        }
        let m = &r.means[t][l];
        let target = Vec2::new(m[0], m[1]);
        let s = r.positions[t][j];
        if !self.sensor.in_range(s, target) {
            return None;
        }
        let rm = self.sensor.fused_r(s, target, &prior.spread);
        if self.sensor.always_detects() {
            return Some(rm);
        }
        let pd = self.sensor.detection_probability(s, target);
        (pd > 0.0).then(|| rm / pd)
    }

    /// The R of every fix of stage t that [`Problem::fuse_fix`] would fuse,
    /// per target l and peer j in `peers` (`None`: the target is outside
    /// j's sensing range, or j is not in `peers`): what a caller fusing
    /// many sets of the same fixes computes once.
    pub fn stage_fixes(
        &self,
        r: &Rollout,
        t: usize,
        peers: u64,
        prior: &[StagePrior],
    ) -> [[Option<Mat2>; MAX_VIEW]; MAX_TARGETS] {
        let mut out = [[None; MAX_VIEW]; MAX_TARGETS];
        for (l, prior) in prior.iter().enumerate().take(self.beliefs.len()) {
            for j in crate::near::bits(peers) {
                out[l][j] = self.fix_r(r, t, j, l, prior);
            }
        }
        out
    }

    /// f̃track of one stage from its posterior covariances (one per target).
    pub fn stage_track(&self, covs: &[Cov]) -> f64 {
        let mut track = 0.0;
        for (b, p) in self.beliefs.iter().zip(covs) {
            track += b.weight * filter::position_trace(p);
        }
        track
    }

    pub fn initial_covs(&self) -> [Cov; MAX_TARGETS] {
        let mut covs = [Cov::zeros(); MAX_TARGETS];
        for (l, b) in self.beliefs.iter().enumerate() {
            covs[l] = b.cov;
        }
        covs
    }

    /// Energy of stage t's effective links (two messages each): the
    /// constant cost, or φ times each link's length at the stage's
    /// predicted positions (eq. 14).
    pub fn stage_energy(&self, r: &Rollout, t: usize, eff_links: u64) -> f64 {
        match self.link_cost_per_m {
            None => 2.0 * self.link_cost * eff_links.count_ones() as f64,
            Some(phi) => {
                let me = r.positions[t][self.me];
                let mut bits = eff_links;
                let mut length = 0.0;
                while bits != 0 {
                    let j = bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    length += (r.positions[t][j] - me).norm();
                }
                2.0 * phi * length
            }
        }
    }

    /// Combine the terms as eq. 4 does.
    pub fn weigh(&self, track: f64, energy: f64) -> f64 {
        self.p * track + (1.0 - self.p) * energy
    }

    /// The objective of eq. 4 for `plan`.
    pub fn evaluate(&self, plan: &Plan) -> Eval {
        SCRATCH.with_borrow_mut(|r| {
            self.rollout_into(plan, r);
            self.evaluate_on(r, plan)
        })
    }

    /// The objective for `plan`'s links along an already simulated roll-out.
    pub fn evaluate_on(&self, r: &Rollout, plan: &Plan) -> Eval {
        let mut covs = self.initial_covs();
        let (mut track, mut energy) = (0.0, 0.0);
        for t in 0..self.horizon {
            let eff = self.effective_links(r, t, plan.links[t]);
            track += self.stage(r, t, eff, &mut covs);
            energy += self.stage_energy(r, t, eff);
        }
        Eval {
            objective: self.weigh(track, energy),
            track,
            energy,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::config::{ControllerCfg, UavCfg};
    use crate::model::{ConstantAcceleration, TransitionModel};

    /// Three UAVs 150–400 m from a target moving at 20 m/s along x.
    pub(crate) fn three_uav_problem(p: f64) -> Problem {
        let model = ConstantAcceleration { q: 1e-3 };
        let mut mean = State::zeros();
        mean[2] = 20.0;
        let cov = Cov::from_diagonal(&State::from([25.0, 25.0, 4.0, 4.0, 0.1, 0.1]));
        let at = |x: f64, y: f64| UavState {
            position: Vec2::new(x, y),
            velocity: Vec2::new(15.0, 0.0),
        };
        Problem {
            me: 0,
            swarm: vec![at(-150.0, -50.0), at(-200.0, 120.0), at(-400.0, 0.0)],
            beliefs: vec![TargetBelief {
                mean,
                cov,
                weight: 1.0,
                steer: 1.0,
                fixes: true,
            }],
            f: model.transition(1.0),
            q: model.process_noise(1.0),
            sensor: SensorModel::default(),
            field: Field::new(&ControllerCfg::default(), &UavCfg::default()),
            dt: 1.0,
            horizon: 6,
            p,
            link_cost: 0.5,
            link_cost_per_m: None,
            r_comm: 2000.0,
            available: 0b110,
            peer_plans: Vec::new(),
            peer_link_either: false,
            peer_pictures: Vec::new(),
            pull: u64::MAX,
        }
    }

    #[test]
    fn a_peers_track_is_its_announced_trace_aged_by_the_stage_s_prediction() {
        // Constant acceleration, dt = 1, q = 1e-3, P = diag(25, 25, 4, 4,
        // 0.1, 0.1): per axis the predicted position variance is
        // 25 + 4·T² + 0.1·T⁴/4 + q·T⁵/20 = 29.02505, so the stage's
        // prediction grows the position trace from 50 to 58.0501, by
        // 1.161002; peer 1 announced 40 m² of the target, peer 2 nothing.
        let mut prob = three_uav_problem(0.2);
        let mut announced = [0.0; MAX_TARGETS];
        announced[0] = 40.0;
        prob.peer_pictures = vec![[0.0; MAX_TARGETS], announced, [0.0; MAX_TARGETS]];
        let prior = prob.stage_prior(&prob.beliefs[0].cov);
        assert!((prior.growth - 1.161002).abs() < 1e-9, "{}", prior.growth);
        let aged = 40.0 * 1.161002;
        assert!((prob.peer_track(1, 0, &prior) - aged).abs() < 1e-6);
        assert_eq!(prob.peer_track(2, 0, &prior), 0.0);
        let diag = |v: f64| Cov::from_diagonal(&State::from([v, v, 1.0, 1.0, 0.1, 0.1]));
        // Trace 45: below the aged track (46.44), above the announced 40:
        // the track brings nothing (counted at its announced trace, it
        // would have scaled p down to 40).
        assert_eq!(prob.track_rule(1, 0, &prior, &diag(22.5)), diag(22.5));
        // Trace 60: scaled down to the aged track's trace, 46.44.
        let p = prob.track_rule(1, 0, &prior, &diag(30.0));
        assert!((p - diag(30.0) * (aged / 60.0)).abs().max() < 1e-6, "{p}");
        assert!((filter::position_trace(&p) - aged).abs() < 1e-6);
        // A peer that announced nothing brings no track.
        assert_eq!(prob.track_rule(2, 0, &prior, &diag(30.0)), diag(30.0));
    }

    #[test]
    fn adding_a_link_never_increases_track() {
        // Fusing one more measurement can only shrink P in the PSD order, and
        // the trace is monotone in that order. Check every single-step link
        // addition over every link pattern of a 3-UAV horizon, with the
        // positions held at one roll-out so that only the information changes.
        let prob = three_uav_problem(0.2);
        let base = Plan::empty();
        let r = prob.rollout(&base);
        let patterns = 1u32 << (2 * prob.horizon);
        for code in 0..patterns {
            let mut plan = base;
            for t in 0..prob.horizon {
                plan.links[t] = (((code >> (2 * t)) & 0b11) as u64) << 1;
            }
            let e = prob.evaluate_on(&r, &plan);
            for t in 0..prob.horizon {
                for j in [1u64, 2] {
                    if plan.links[t] >> j & 1 == 0 {
                        let mut more = plan;
                        more.links[t] |= 1 << j;
                        let e2 = prob.evaluate_on(&r, &more);
                        assert!(
                            e2.track <= e.track + 1e-9,
                            "code {code} t {t} j {j}: {} > {}",
                            e2.track,
                            e.track
                        );
                        assert!(e2.energy > e.energy);
                    }
                }
            }
        }
    }

    #[test]
    fn objective_is_the_weighted_sum_of_its_terms() {
        let prob = three_uav_problem(0.3);
        let plan = Plan::empty().with_links(prob.horizon, 0b110);
        let e = prob.evaluate(&plan);
        assert!((e.objective - (0.3 * e.track + 0.7 * e.energy)).abs() < 1e-9);
        // All links in range: 2 links × 2 messages × 0.5 × 6 steps = 12.
        assert!((e.energy - 12.0).abs() < 1e-12, "{}", e.energy);
    }

    #[test]
    fn unavailable_peers_bring_nothing_and_cost_nothing() {
        let mut prob = three_uav_problem(0.2);
        let off = prob.evaluate(&Plan::empty());
        prob.available = 0;
        let on = prob.evaluate(&Plan::empty().with_links(prob.horizon, 0b110));
        assert_eq!(on, off);
    }

    #[test]
    fn peers_fly_toward_the_plans_they_announced() {
        let mut prob = three_uav_problem(0.2);
        let base = prob.rollout(&Plan::empty());
        // The target starts at the origin at 20 m/s along x, so i's own
        // reference centroid at horizon step t is (20 (t+1), 0) moving at
        // (20, 0): a peer announcing C = (0, 0), v = (20, 0) is predicted on
        // exactly that path, bit for bit the roll-out without plans.
        let same = PeerPlan {
            centroid: Vec2::zeros(),
            velocity: Vec2::new(20.0, 0.0),
            requests: 0,
        };
        prob.peer_plans = vec![None, Some(same), Some(same)];
        let r = prob.rollout(&Plan::empty());
        assert_eq!(r.positions, base.positions);
        // UAV 1 announces a centroid 1 km north: it alone heads north, and
        // i's first step (from the common start) does not change.
        let north = PeerPlan {
            centroid: Vec2::new(0.0, 1000.0),
            velocity: Vec2::zeros(),
            requests: 0,
        };
        prob.peer_plans = vec![None, Some(north), None];
        let r = prob.rollout(&Plan::empty());
        assert_eq!(r.positions[0][0], base.positions[0][0]);
        for t in 0..prob.horizon {
            assert!(r.positions[t][1].y > base.positions[t][1].y, "t = {t}");
        }
        // Our own entry is never used: i flies its own plan.
        prob.peer_plans = vec![Some(north), None, None];
        assert_eq!(prob.rollout(&Plan::empty()).positions, base.positions);
        // Peers 1 and 2 both request their link (announced): they attract
        // each other from beyond the link distance, so they end closer than
        // when unlinked (one-sided under "both": no link, the same as none).
        let own = |requests| PeerPlan { requests, ..same };
        let gap = |r: &Rollout| (r.positions[5][1] - r.positions[5][2]).norm();
        prob.peer_plans = vec![None, Some(own(0b100)), Some(own(0b010))];
        let linked = prob.rollout(&Plan::empty());
        assert!(
            gap(&linked) < gap(&base),
            "{} vs {}",
            gap(&linked),
            gap(&base)
        );
        prob.peer_plans = vec![None, Some(own(0b100)), Some(own(0))];
        assert_eq!(prob.rollout(&Plan::empty()).positions, base.positions);
        prob.peer_link_either = true;
        assert_eq!(prob.rollout(&Plan::empty()).positions, linked.positions);
    }

    #[test]
    fn link_energy_is_constant_or_phi_times_length() {
        // Hand positions at stage 0: i at (0, 0), peers at (3, 4) and (6, 8),
        // 5 m and 10 m away. Two messages per link.
        let mut prob = three_uav_problem(0.2);
        let mut r = Rollout::zeroed();
        r.positions[0][1] = Vec2::new(3.0, 4.0);
        r.positions[0][2] = Vec2::new(6.0, 8.0);
        // Constant 0.5 per message: 2 · 0.5 · 2 links = 2.
        assert_eq!(prob.stage_energy(&r, 0, 0b110), 2.0);
        assert_eq!(prob.stage_energy(&r, 0, 0b010), 1.0);
        // φ = 0.01 per metre (eq. 14): 2 · 0.01 · (5 + 10) = 0.3; link 0–2 alone 0.2.
        prob.link_cost_per_m = Some(0.01);
        assert!((prob.stage_energy(&r, 0, 0b110) - 0.3).abs() < 1e-15);
        assert!((prob.stage_energy(&r, 0, 0b100) - 0.2).abs() < 1e-15);
        assert_eq!(prob.stage_energy(&r, 0, 0), 0.0);
    }

    #[test]
    fn shifted_drops_step_zero_and_repeats_the_last() {
        // Horizon 4, step t with links t + 1 and offset (t, −t). The next
        // decision's plan is the old steps 1, 2, 3, then step 3 again; steps
        // at and beyond the horizon are left as they were.
        let mut plan = Plan::empty();
        for t in 0..MAX_HORIZON {
            plan.links[t] = t as u64 + 1;
            plan.offsets[t] = Vec2::new(t as f64, -(t as f64));
        }
        let s = plan.shifted(4);
        assert_eq!(s.links[..4], [2, 3, 4, 4]);
        let want = [(1.0, -1.0), (2.0, -2.0), (3.0, -3.0), (3.0, -3.0)];
        for (t, &(x, y)) in want.iter().enumerate() {
            assert_eq!(s.offsets[t], Vec2::new(x, y), "t = {t}");
        }
        assert_eq!(s.links[4..], plan.links[4..]);
        assert_eq!(s.offsets[4..], plan.offsets[4..]);
        // Horizon 2: step 1 moves to step 0 and stays at step 1.
        let s = plan.shifted(2);
        assert_eq!(s.links[..2], [2, 2]);
        assert_eq!(s.offsets[0], Vec2::new(1.0, -1.0));
        // Horizon 1: nothing to drop.
        assert_eq!(plan.shifted(1), plan);
    }

    #[test]
    fn the_reference_centroid_is_the_weighted_mean_of_the_targets() {
        // Two targets, no acceleration, under F of T = 1 (p' = p + v):
        // A at (0, 0) moving (10, 0), B at (100, 50) moving (0, −10).
        // Step 0 (k+1): A at (10, 0), B at (100, 40); midpoint (55, 20),
        // mean velocity (5, −5). Step 1 (k+2): A at (20, 0), B at (100, 30);
        // midpoint (60, 15). Weights 1 and 1 (sum 2) or ½ and ½ (sum 1) give
        // the same weighted mean.
        let mut prob = three_uav_problem(0.2);
        prob.horizon = 2;
        let a = State::from([0.0, 0.0, 10.0, 0.0, 0.0, 0.0]);
        let b = State::from([100.0, 50.0, 0.0, -10.0, 0.0, 0.0]);
        for w in [1.0, 0.5] {
            let cov = prob.beliefs[0].cov;
            prob.beliefs = vec![
                TargetBelief {
                    mean: a,
                    cov,
                    weight: w,
                    steer: w,
                    fixes: true,
                },
                TargetBelief {
                    mean: b,
                    cov,
                    weight: w,
                    steer: w,
                    fixes: true,
                },
            ];
            let r = prob.rollout(&Plan::empty());
            assert_eq!(r.centroid[0], Vec2::new(55.0, 20.0), "w = {w}");
            assert_eq!(r.centroid_velocity[0], Vec2::new(5.0, -5.0), "w = {w}");
            assert_eq!(r.centroid[1], Vec2::new(60.0, 15.0), "w = {w}");
            assert_eq!(r.centroid_velocity[1], Vec2::new(5.0, -5.0), "w = {w}");
        }
    }

    #[test]
    fn r_comm_is_the_distance_between_the_two_uavs() {
        // i far from the origin at (1000, 0); peer 1 at (1010, 0), 10 m
        // away; peer 2 at (1000, 150), 150 m away; r_comm 100 m. Only the
        // link to 1 is effective (|p_1 + p_i| = 2010 m would reject both).
        let mut prob = three_uav_problem(0.2);
        prob.r_comm = 100.0;
        let mut r = Rollout::zeroed();
        r.positions[0][0] = Vec2::new(1000.0, 0.0);
        r.positions[0][1] = Vec2::new(1010.0, 0.0);
        r.positions[0][2] = Vec2::new(1000.0, 150.0);
        assert_eq!(prob.effective_links(&r, 0, 0b110), 0b010);
        // Seen from peer 1 (at 1010, 0): i is 10 m away, peer 2 is
        // √(10² + 150²) ≈ 150.3 m away.
        prob.me = 1;
        prob.available = 0b101;
        assert_eq!(prob.effective_links(&r, 0, 0b101), 0b001);
        // r_comm 200 m: both links from i.
        prob.me = 0;
        prob.available = 0b110;
        prob.r_comm = 200.0;
        assert_eq!(prob.effective_links(&r, 0, 0b110), 0b110);
    }

    #[test]
    fn a_sensor_that_misses_half_the_time_is_planned_with_twice_the_r() {
        // Expected information P_D·R⁻¹ = (R / P_D)⁻¹: at P_D = ½ every
        // predicted fix counts at 2R, exactly (a halving is exact); a UAV
        // out of range still has none.
        let mut prob = three_uav_problem(0.2);
        prob.sensor.max_range = Some(1500.0);
        let mut r = Rollout::zeroed();
        r.positions[0][0] = Vec2::new(300.0, 0.0);
        r.positions[0][1] = Vec2::new(0.0, 800.0);
        r.positions[0][2] = Vec2::new(-2000.0, 0.0);
        let prior = [prob.stage_prior(&prob.beliefs[0].cov)];
        let full = prob.stage_fixes(&r, 0, 0b111, &prior);
        prob.sensor.detection_probability = 0.5;
        let half = prob.stage_fixes(&r, 0, 0b111, &prior);
        for j in 0..2 {
            assert_eq!(half[0][j], Some(full[0][j].unwrap() * 2.0), "UAV {j}");
        }
        assert_eq!((full[0][2], half[0][2]), (None, None));
    }

    #[test]
    fn f_track_is_the_weight_times_the_position_trace() {
        // F = I and Q = 0: the prediction leaves P as it is; a sensing range
        // of 1 m with every UAV ≥ 1000 m from the target: no fix. So the
        // stage's posterior is the prior P = diag(4, 9, 1, 1, 1, 1), its
        // position trace 4 + 9 = 13, and with weight ½ f̃track = 6.5.
        let mut prob = three_uav_problem(0.2);
        prob.f = Cov::identity();
        prob.q = Cov::zeros();
        prob.sensor.max_range = Some(1.0);
        prob.horizon = 1;
        let cov = Cov::from_diagonal(&State::from([4.0, 9.0, 1.0, 1.0, 1.0, 1.0]));
        prob.beliefs = vec![TargetBelief {
            mean: State::zeros(),
            cov,
            weight: 0.5,
            steer: 0.5,
            fixes: true,
        }];
        let mut r = Rollout::zeroed();
        r.positions[0][0] = Vec2::new(1000.0, 0.0);
        r.positions[0][1] = Vec2::new(0.0, 1000.0);
        r.positions[0][2] = Vec2::new(-1000.0, 0.0);
        let mut covs = prob.initial_covs();
        assert_eq!(prob.stage(&r, 0, 0, &mut covs), 6.5);
        assert_eq!(covs[0], cov);
        assert_eq!(prob.stage_track(&[cov]), 6.5);
        // The objective over the one stage: p · 6.5 = 0.2 · 6.5 = 1.3, no
        // energy (no link).
        let e = prob.evaluate_on(&r, &Plan::empty());
        assert_eq!((e.track, e.energy), (6.5, 0.0));
        assert!((e.objective - 1.3).abs() < 1e-15);
        // Two targets, weights ½ and ¼, traces 13 and 2 + 2 = 4:
        // 6.5 + 1 = 7.5.
        let small = Cov::from_diagonal(&State::from([2.0, 2.0, 1.0, 1.0, 1.0, 1.0]));
        prob.beliefs.push(TargetBelief {
            mean: State::zeros(),
            cov: small,
            weight: 0.25,
            steer: 0.25,
            fixes: true,
        });
        assert_eq!(prob.stage_track(&[cov, small]), 7.5);
        let mut covs = prob.initial_covs();
        assert_eq!(prob.stage(&r, 0, 0, &mut covs), 7.5);
    }
}

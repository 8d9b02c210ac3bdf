//! UAV motion: the potential field of paper II-A2 over a planar point mass.
//!
//! One motion model serves planning and flying: the NBO planner calls
//! [`step_swarm`] to predict where the UAVs will be, and the agent calls
//! [`step_one`] (the same per-UAV law) to fly.
//!
//! Acceleration command of UAV i toward centroid C (velocity v_C):
//!
//! ```text
//! a_i = k_c (C − s_i) + k_v (v_C − v_i)                        attraction to C*
//!     + Σ_{j: G(i,j)=1} k_l (|d| − d_l)⁺ d̂                     linked: pull together
//!     − Σ_{j: G(i,j)=0} k_u (1 − |d|/d_s)⁺ d̂                   unlinked: push apart
//!     − Σ_j k_col ((2 d_safe/|d|)² − 1)⁺ d̂                     collisions (all pairs)
//! ```
//! with d = s_j − s_i and d̂ = d/|d|; |a| ≤ a_max, |v| ≤ v_max, then
//! semi-implicit Euler (v first, then s). Pairs closer than 1 mm are separated
//! along a direction fixed by their ids, so the law stays deterministic.
//!
//! The field's next velocity then passes the safety layer (`safety.rs`,
//! `controller.safety`), which keeps every pair at d_safe or more; the UAV
//! flies the filtered velocity, in a straight line over the step.

use crate::config::{ControllerCfg, MAX_VIEW, Safety, UavCfg};
use crate::linalg::Vec2;
use crate::safety;

/// Kinematic state of one UAV.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UavState {
    pub position: Vec2,
    pub velocity: Vec2,
}

/// Gains and limits, copied out of the settings once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Field {
    pub k_centroid: f64,
    pub k_velocity: f64,
    pub k_link: f64,
    pub link_distance: f64,
    pub k_unlink: f64,
    pub spread_distance: f64,
    pub k_collision: f64,
    pub d_safe: f64,
    pub v_max: f64,
    pub a_max: f64,
    pub safety: Safety,
}

impl Field {
    pub fn new(c: &ControllerCfg, u: &UavCfg) -> Self {
        Field {
            k_centroid: c.k_centroid,
            k_velocity: c.k_velocity,
            k_link: c.k_link,
            link_distance: c.link_distance,
            k_unlink: c.k_unlink,
            spread_distance: c.spread_distance,
            k_collision: c.k_collision,
            d_safe: u.d_safe,
            v_max: u.v_max,
            a_max: u.a_max,
            safety: c.safety,
        }
    }

    pub fn limits(&self, dt: f64) -> safety::Limits {
        safety::Limits {
            d_safe: self.d_safe,
            v_max: self.v_max,
            a_max: self.a_max,
            dt,
        }
    }
}

fn clamp_norm(v: Vec2, max: f64) -> Vec2 {
    let n = v.norm();
    if n > max { v * (max / n) } else { v }
}

/// The command for UAV `i` given everyone's state; `linked(j)` says whether
/// G(i, j) = 1.
pub fn acceleration(
    f: &Field,
    swarm: &[UavState],
    i: usize,
    centroid: Vec2,
    centroid_velocity: Vec2,
    linked: impl Fn(usize) -> bool,
) -> Vec2 {
    let mut a = attraction(f, swarm[i], centroid, centroid_velocity);
    for j in 0..swarm.len() {
        if j != i {
            add_pair_term(&mut a, f, swarm, i, j, linked(j));
        }
    }
    clamp_norm(a, f.a_max)
}

/// [`acceleration`] visiting only the peers in `near` (a superset of those
/// within [`Field::reach`], from [`crate::near::within`]) and in `links`
/// (bit j: G(i, j) = 1), in increasing order: every other peer's term is
/// exactly zero, so the sum is bit for bit [`acceleration`]'s.
fn acceleration_near(
    f: &Field,
    swarm: &[UavState],
    i: usize,
    centroid: Vec2,
    centroid_velocity: Vec2,
    links: u64,
    near: u64,
) -> Vec2 {
    let mut a = attraction(f, swarm[i], centroid, centroid_velocity);
    for j in crate::near::bits((near | links) & !(1 << i)) {
        add_pair_term(&mut a, f, swarm, i, j, links >> j & 1 == 1);
    }
    clamp_norm(a, f.a_max)
}

fn attraction(f: &Field, me: UavState, centroid: Vec2, centroid_velocity: Vec2) -> Vec2 {
    f.k_centroid * (centroid - me.position) + f.k_velocity * (centroid_velocity - me.velocity)
}

impl Field {
    /// The range beyond which an unlinked peer exerts no force: both the
    /// spread and the collision terms are exactly zero there. The margin
    /// keeps it strictly inside the zero region despite rounding.
    fn reach(&self) -> f64 {
        self.spread_distance.max(2.0 * self.d_safe) * (1.0 + 1e-9)
    }
}

/// Add peer j's term to UAV i's command `a` (nothing for an unlinked peer
/// beyond [`Field::reach`], skipped before the square root: in a large
/// swarm most pairs are that far apart): the link or spread term, then the
/// collision term (`PairTerm`). The law as the agent flies it;
/// `StepPairs` sums the same terms for the whole swarm at once.
fn add_pair_term(a: &mut Vec2, f: &Field, swarm: &[UavState], i: usize, j: usize, is_linked: bool) {
    let d = swarm[j].position - swarm[i].position;
    let reach = f.reach();
    if !is_linked && d.norm_squared() > reach * reach {
        return;
    }
    pair_term(f, d, i, j, is_linked).add_to::<false>(a);
}

/// d̂ = d/|d|, or for coincident UAVs a fixed direction by id order,
/// opposite for the two ends of the pair.
#[inline(always)]
fn direction(d: Vec2, dist: f64, i: usize, j: usize) -> Vec2 {
    if dist > 1e-3 {
        d / dist
    } else {
        let ang = (i.min(j) * 7 + i.max(j) * 13) as f64;
        let u = Vec2::new(ang.cos(), ang.sin());
        if i < j { u } else { -u }
    }
}

/// The sign bit of an f64.
const SIGN: u64 = 1 << 63;

/// Peer j's part of UAV i's command (the module's law for one pair: the
/// link or spread term added or subtracted, then the collision term
/// subtracted), as two vectors to *add*: `a − x` is `a + (−x)` exactly (IEEE 754 defines
/// subtraction so), and a part the law leaves out is −0, which leaves
/// every `a` as it is (`a + (−0) = a`, also for a = −0). So the sum needs
/// no branch on which parts a pair has: in a packed swarm they mispredict
/// (the collision part holds within 2·d_safe only).
///
/// i's term of the pair is exactly the negation of j's: the offsets are
/// negations (s_i − s_j = −(s_j − s_i) in floating point), their norms
/// equal, the coincident direction flips with the id order; so one
/// computation serves both ends ([`StepPairs`]), seen from j with
/// the sign bits of the parts present flipped (`flip`: [`SIGN`] for a part
/// the law adds, 0 for the −0 that stands for a missing one).
#[derive(Clone, Copy, Debug)]
struct PairTerm {
    first: Vec2,
    second: Vec2,
    flip: [u64; 2],
}

impl PairTerm {
    /// Add the term to `a` as seen from i (`FROM_J` false) or from j.
    #[inline(always)]
    fn add_to<const FROM_J: bool>(&self, a: &mut Vec2) {
        let side = |v: Vec2, m: u64| {
            if FROM_J {
                Vec2::new(
                    f64::from_bits(v.x.to_bits() ^ m),
                    f64::from_bits(v.y.to_bits() ^ m),
                )
            } else {
                v
            }
        };
        *a += side(self.first, self.flip[0]);
        *a += side(self.second, self.flip[1]);
    }
}

/// `v` if `keep`, else (−0, −0), without a branch.
#[inline(always)]
fn or_neg_zero(v: Vec2, keep: bool) -> Vec2 {
    let m = (keep as u64).wrapping_neg();
    let pick = |x: f64| f64::from_bits((x.to_bits() & m) | (SIGN & !m));
    Vec2::new(pick(v.x), pick(v.y))
}

/// The term of a pair within reach (or linked), as a [`PairTerm`].
#[inline(always)]
fn pair_term(f: &Field, d: Vec2, i: usize, j: usize, is_linked: bool) -> PairTerm {
    let dist = d.norm();
    let dir = direction(d, dist, i, j);
    let neg_zero = Vec2::new(-0.0, -0.0);
    let (first, has_first) = if is_linked {
        (f.k_link * (dist - f.link_distance).max(0.0) * dir, true)
    } else if f.spread_distance > 0.0 {
        (
            -(f.k_unlink * (1.0 - dist / f.spread_distance).max(0.0) * dir),
            true,
        )
    } else {
        (neg_zero, false)
    };
    let (second, has_second) = if f.d_safe > 0.0 {
        let r = (2.0 * f.d_safe / dist.max(1e-3)).powi(2) - 1.0;
        let present = r > 0.0;
        (
            or_neg_zero(-(f.k_collision * r.min(1e3) * dir), present),
            present,
        )
    } else {
        (neg_zero, false)
    };
    let bit = |present: bool| SIGN & (present as u64).wrapping_neg();
    PairTerm {
        first,
        second,
        flip: [bit(has_first), bit(has_second)],
    }
}

/// What one step of the swarm computes from the UAVs' states and the
/// links alone, before any centroid enters: the field's pair terms
/// (`PairTerm`, each pair's once for both ends) and the safety layer's
/// shared part. A roll-out that changes only the centroids from step t on
/// reuses the step t of the roll-out it varies (`planner/dp.rs`, `Trail`):
/// same states, same links, so the same terms.
#[derive(Clone, Debug)]
pub struct StepPairs {
    n: usize,
    /// i's pairs with later peers that the law does not skip, in
    /// increasing order, from `start[i]`.
    terms: Vec<PairTerm>,
    start: [usize; MAX_VIEW],
    /// Both ends of each pair in `terms`.
    kept: [u64; MAX_VIEW],
    /// The rows and candidates, for the per-UAV sum when a row is one-way.
    row: [u64; MAX_VIEW],
    near: [u64; MAX_VIEW],
    symmetric: bool,
    /// Prepared under `Safety::Barrier` only.
    shared: safety::Shared,
}

impl Default for StepPairs {
    fn default() -> Self {
        StepPairs {
            n: 0,
            terms: Vec::new(),
            start: [0; MAX_VIEW],
            kept: [0; MAX_VIEW],
            row: [0; MAX_VIEW],
            near: [0; MAX_VIEW],
            symmetric: true,
            shared: safety::Shared::default(),
        }
    }
}

impl StepPairs {
    /// Prepare the step of `swarm` with link rows `links(i)` (bit j:
    /// G(i, j) = 1).
    pub fn prepare(
        &mut self,
        f: &Field,
        swarm: &[UavState],
        links: impl Fn(usize) -> u64,
        dt: f64,
    ) {
        let n = swarm.len();
        self.n = n;
        crate::near::within(|j| swarm[j].position, n, f.reach(), &mut self.near);
        let (row, near) = (&mut self.row, &self.near);
        for (i, r) in row.iter_mut().enumerate().take(n) {
            *r = links(i);
        }
        // `near` is symmetric (grid adjacency is), so the pairs are once the
        // rows are; checked over the links alone, which are few.
        debug_assert!((0..n).all(|i| crate::near::bits(near[i]).all(|j| near[j] >> i & 1 == 1)));
        self.symmetric =
            (0..n).all(|i| crate::near::bits(row[i] & !(1 << i)).all(|j| row[j] >> i & 1 == 1));
        if self.symmetric {
            self.prepare_terms(f, swarm);
        }
        if f.safety == Safety::Barrier {
            prepare(f, &mut self.shared, swarm, 0, dt);
        }
    }

    fn prepare_terms(&mut self, f: &Field, swarm: &[UavState]) {
        let reach = f.reach();
        let reach2 = reach * reach;
        let (terms, row) = (&mut self.terms, &self.row);
        terms.clear();
        self.kept = [0; MAX_VIEW];
        for i in 0..self.n {
            self.start[i] = terms.len();
            let pi = swarm[i].position;
            // Which pairs the law skips, decided for all of them first:
            // the test is cheap and would mispredict as a branch. A
            // linked peer is never skipped.
            let later = (self.near[i] | row[i]) & !crate::low_bits(i + 1);
            let mut keep = row[i] & later;
            for j in crate::near::bits(later) {
                let skip = (swarm[j].position - pi).norm_squared() > reach2;
                keep |= (!skip as u64) << j;
            }
            self.kept[i] |= keep;
            for j in crate::near::bits(keep) {
                self.kept[j] |= 1 << i;
                let d = swarm[j].position - pi;
                terms.push(pair_term(f, d, i, j, row[i] >> j & 1 == 1));
            }
        }
    }

    /// Every UAV's [`acceleration_near`] toward `centroid(i)`, bit for bit:
    /// the pair terms summed in increasing peer order as it sums them.
    fn accelerations(
        &self,
        f: &Field,
        swarm: &[UavState],
        centroid: &impl Fn(usize) -> (Vec2, Vec2),
        out: &mut [Vec2],
    ) {
        let n = self.n;
        if !self.symmetric {
            for (i, o) in out.iter_mut().enumerate().take(n) {
                let (c, v) = centroid(i);
                *o = acceleration_near(f, swarm, i, c, v, self.row[i], self.near[i]);
            }
            return;
        }
        // A pair (j, i) with j < i is the next unread of j's pairs, since
        // the UAVs after j read them in order.
        let (terms, kept) = (&self.terms, &self.kept);
        let mut next = self.start;
        for (i, o) in out.iter_mut().enumerate().take(n) {
            let (c, v) = centroid(i);
            let mut a = attraction(f, swarm[i], c, v);
            for j in crate::near::bits(kept[i] & crate::low_bits(i)) {
                terms[next[j]].add_to::<true>(&mut a);
                next[j] += 1;
            }
            let own = (kept[i] & !crate::low_bits(i + 1)).count_ones() as usize;
            for t in &terms[self.start[i]..self.start[i] + own] {
                t.add_to::<false>(&mut a);
            }
            *o = clamp_norm(a, f.a_max);
        }
    }

    /// The step of the prepared `swarm` toward `centroid(i)`: the field's
    /// next velocity, through the safety layer, integrated; into `out`.
    pub fn step(
        &self,
        f: &Field,
        swarm: &[UavState],
        centroid: impl Fn(usize) -> (Vec2, Vec2),
        dt: f64,
        out: &mut [UavState],
    ) {
        let mut acc = [Vec2::zeros(); MAX_VIEW];
        self.accelerations(f, swarm, &centroid, &mut acc);
        for (i, o) in out.iter_mut().enumerate().take(self.n) {
            let want = clamp_norm(swarm[i].velocity + acc[i] * dt, f.v_max);
            let velocity = match f.safety {
                Safety::Off => want,
                Safety::Barrier => {
                    self.shared
                        .filter(&f.limits(dt), i, swarm[i].velocity, want)
                        .0
                }
            };
            *o = advance(swarm[i], velocity, dt);
        }
    }
}

/// Integrate one UAV over `dt` under command `a` (no safety layer).
pub fn integrate(f: &Field, s: UavState, a: Vec2, dt: f64) -> UavState {
    let velocity = clamp_norm(s.velocity + a * dt, f.v_max);
    UavState {
        position: s.position + velocity * dt,
        velocity,
    }
}

/// One step of a UAV whose agent has fallen silent (docs/model.md,
/// "Collision freedom"): its autopilot's failsafe holds it, braking along
/// its velocity by `a_max` until it is at rest, integrated as [`integrate`]
/// moves a flown UAV. target-sim flies a lost agent's UAV so, and its peers
/// predict it so from its last beacon, which carries the same state: the
/// two agree to the bit.
pub fn halt(a_max: f64, s: UavState, dt: f64) -> UavState {
    let velocity = safety::brake(s.velocity, a_max * dt);
    UavState {
        position: s.position + velocity * dt,
        velocity,
    }
}

thread_local! {
    /// The safety layer's per-step scratch (its pair lists), reused so that
    /// the planner's roll-outs do not allocate.
    static SHARED: std::cell::RefCell<safety::Shared> = Default::default();
}

/// The field's next velocity for UAV `i` (before the safety layer).
fn desired(
    f: &Field,
    swarm: &[UavState],
    i: usize,
    centroid: Vec2,
    centroid_velocity: Vec2,
    linked: impl Fn(usize) -> bool,
    dt: f64,
) -> Vec2 {
    let a = acceleration(f, swarm, i, centroid, centroid_velocity, linked);
    clamp_norm(swarm[i].velocity + a * dt, f.v_max)
}

fn prepare(f: &Field, shared: &mut safety::Shared, swarm: &[UavState], silent: u64, dt: f64) {
    shared.prepare(
        &f.limits(dt),
        |j| swarm[j].position,
        |j| swarm[j].velocity,
        swarm.len(),
        silent,
    );
}

fn advance(s: UavState, velocity: Vec2, dt: f64) -> UavState {
    UavState {
        position: s.position + velocity * dt,
        velocity,
    }
}

/// One step of UAV `i` alone (what the agent flies): the field's command,
/// filtered by the safety layer, integrated. `silent`: peers whose beacon
/// was missing, their states in `swarm` as [`halt`] predicts them; they take
/// no share, and they move over the step as their failsafe flies them.
#[allow(clippy::too_many_arguments)]
pub fn fly(
    f: &Field,
    swarm: &[UavState],
    i: usize,
    centroid: Vec2,
    centroid_velocity: Vec2,
    linked: impl Fn(usize) -> bool,
    silent: u64,
    dt: f64,
) -> (UavState, safety::Report) {
    // The field and the layer take a peer's velocity as its motion over
    // the step: a silent one's is its failsafe's next, braked once more,
    // not the one it reached k with (6 m a step off at the default a-max).
    let silent = silent & !(1 << i);
    let braked: Vec<UavState>;
    let swarm = if silent == 0 {
        swarm
    } else {
        braked = (0..swarm.len())
            .map(|j| match silent >> j & 1 {
                1 => UavState {
                    velocity: halt(f.a_max, swarm[j], dt).velocity,
                    ..swarm[j]
                },
                _ => swarm[j],
            })
            .collect();
        &braked
    };
    let want = desired(f, swarm, i, centroid, centroid_velocity, linked, dt);
    let (velocity, report) = match f.safety {
        Safety::Off => (want, safety::Report::default()),
        Safety::Barrier => SHARED.with_borrow_mut(|shared| {
            prepare(f, shared, swarm, silent, dt);
            shared.filter(&f.limits(dt), i, swarm[i].velocity, want)
        }),
    };
    (advance(swarm[i], velocity, dt), report)
}

/// [`fly`] with every peer heard.
pub fn step_one(
    f: &Field,
    swarm: &[UavState],
    i: usize,
    centroid: Vec2,
    centroid_velocity: Vec2,
    linked: impl Fn(usize) -> bool,
    dt: f64,
) -> UavState {
    fly(f, swarm, i, centroid, centroid_velocity, linked, 0, dt).0
}

/// One synchronous step of the whole swarm, every UAV flying the same law
/// toward the same centroid (the planner's prediction). `links(i)` is UAV
/// i's row of the planned graph (bit j: G(i, j) = 1; symmetric). Writes
/// into `out` (no allocation).
pub fn step_swarm(
    f: &Field,
    swarm: &[UavState],
    centroid: Vec2,
    centroid_velocity: Vec2,
    links: impl Fn(usize) -> u64,
    dt: f64,
    out: &mut [UavState],
) {
    step_swarm_each(f, swarm, |_| (centroid, centroid_velocity), links, dt, out);
}

/// [`step_swarm`] with a centroid and centroid velocity per UAV
/// (`centroid(i)`): several targets, where each peer flies toward the
/// centroid of its own cluster. The safety layer's shared part is computed
/// once for the step, as every UAV would compute it. Each UAV's field sums
/// over its candidates from [`crate::near::within`] only: the same sum as
/// [`acceleration`]'s over every peer.
pub fn step_swarm_each(
    f: &Field,
    swarm: &[UavState],
    centroid: impl Fn(usize) -> (Vec2, Vec2),
    links: impl Fn(usize) -> u64,
    dt: f64,
    out: &mut [UavState],
) {
    STEP.with_borrow_mut(|pairs| {
        pairs.prepare(f, swarm, links, dt);
        pairs.step(f, swarm, centroid, dt, out);
    });
}

thread_local! {
    /// The scratch of [`step_swarm_each`], reused so that the planner's
    /// roll-outs do not allocate.
    static STEP: std::cell::RefCell<StepPairs> = Default::default();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_silent_uav_halts_braking_by_a_max() {
        // v = (24, −18): 30 m/s along (0.8, −0.6). a_max 6 m/s², dt 0.5 s:
        // 3 m/s less each step, and the position moves by the new velocity
        // · dt. Step 1: 27 m/s → v (21.6, −16.2), p (10.8, −8.1); step 2:
        // 24 m/s → (19.2, −14.4), p (20.4, −15.3). From 2 m/s it stops
        // dead (2 < 3) and stays.
        let close = |a: Vec2, b: Vec2| (a - b).norm() < 1e-12;
        let s0 = UavState {
            position: Vec2::zeros(),
            velocity: Vec2::new(24.0, -18.0),
        };
        let s1 = halt(6.0, s0, 0.5);
        assert!(close(s1.velocity, Vec2::new(21.6, -16.2)), "{s1:?}");
        assert!(close(s1.position, Vec2::new(10.8, -8.1)), "{s1:?}");
        let s2 = halt(6.0, s1, 0.5);
        assert!(close(s2.velocity, Vec2::new(19.2, -14.4)), "{s2:?}");
        assert!(close(s2.position, Vec2::new(20.4, -15.3)), "{s2:?}");
        let slow = UavState {
            position: Vec2::new(1.0, 2.0),
            velocity: Vec2::new(0.0, 2.0),
        };
        for s in [halt(6.0, slow, 0.5), halt(6.0, halt(6.0, slow, 0.5), 0.5)] {
            assert_eq!(s.velocity, Vec2::zeros());
            assert_eq!(s.position, Vec2::new(1.0, 2.0));
        }
    }

    fn field() -> Field {
        Field::new(&ControllerCfg::default(), &UavCfg::default())
    }

    fn at(x: f64, y: f64) -> UavState {
        UavState {
            position: Vec2::new(x, y),
            velocity: Vec2::zeros(),
        }
    }

    #[test]
    fn limits_hold() {
        let f = field();
        let swarm = [at(0.0, 0.0)];
        let far = Vec2::new(1e6, 0.0);
        let a = acceleration(&f, &swarm, 0, far, Vec2::zeros(), |_| false);
        assert!((a.norm() - f.a_max).abs() < 1e-9);
        let mut s = swarm[0];
        for _ in 0..100 {
            s = step_one(&f, &[s], 0, far, Vec2::zeros(), |_| false, 1.0);
            assert!(s.velocity.norm() <= f.v_max + 1e-9);
        }
    }

    #[test]
    fn converges_to_a_moving_centroid() {
        // A lone UAV following a centroid moving at 20 m/s ends up on it: the
        // PD law with velocity feed-forward has no steady-state lag.
        let f = field();
        let v = Vec2::new(20.0, 0.0);
        let mut s = at(-300.0, 100.0);
        for k in 0..200 {
            let c = v * k as f64;
            s = step_one(&f, &[s], 0, c, v, |_| false, 1.0);
        }
        let c = v * 200.0;
        assert!((s.position - c).norm() < 25.0, "{:?}", s.position - c);
    }

    /// The law of the module docs for UAV i, written out plainly (each
    /// part added or subtracted where the law has it, nothing for a part
    /// it leaves out), as the reference of the fast sums.
    fn reference_acceleration(
        f: &Field,
        swarm: &[UavState],
        i: usize,
        c: Vec2,
        v: Vec2,
        linked: impl Fn(usize) -> bool,
    ) -> Vec2 {
        let mut a = f.k_centroid * (c - swarm[i].position) + f.k_velocity * (v - swarm[i].velocity);
        let reach = f.reach();
        for j in (0..swarm.len()).filter(|&j| j != i) {
            let d = swarm[j].position - swarm[i].position;
            if !linked(j) && d.norm_squared() > reach * reach {
                continue;
            }
            let dist = d.norm();
            let dir = direction(d, dist, i, j);
            if linked(j) {
                a += f.k_link * (dist - f.link_distance).max(0.0) * dir;
            } else if f.spread_distance > 0.0 {
                a -= f.k_unlink * (1.0 - dist / f.spread_distance).max(0.0) * dir;
            }
            if f.d_safe > 0.0 {
                let r = (2.0 * f.d_safe / dist.max(1e-3)).powi(2) - 1.0;
                if r > 0.0 {
                    a -= f.k_collision * r.min(1e3) * dir;
                }
            }
        }
        clamp_norm(a, f.a_max)
    }

    #[test]
    fn the_swarm_step_over_candidates_is_bit_for_bit_the_sum_over_every_peer() {
        // The reference: each UAV's command summed over every peer
        // (`acceleration`), then integrated as `integrate` does. Random
        // swarms from 2 to 64 UAVs, dense to sparse, random symmetric links:
        // a pair the grid of `near::within` missed, or a pair term read for
        // the wrong pair or with the wrong sign, would change a sum.
        use crate::rng::{stream, uniform01};
        let f = Field {
            safety: Safety::Off,
            ..field()
        };
        let mut rng = stream(3, "control-test", 0);
        for trial in 0..100 {
            let n = 2 + trial % 63;
            let side = 30.0 + 3000.0 * uniform01(&mut rng).powi(2);
            let mut swarm: Vec<UavState> = (0..n)
                .map(|_| UavState {
                    position: Vec2::new(side * uniform01(&mut rng), side * uniform01(&mut rng)),
                    velocity: Vec2::new(uniform01(&mut rng) - 0.5, uniform01(&mut rng) - 0.5)
                        * 30.0,
                })
                .collect();
            let mut rows = vec![0u64; n];
            for a in 0..n {
                for b in a + 1..n {
                    if uniform01(&mut rng) < 0.1 {
                        rows[a] |= 1 << b;
                        rows[b] |= 1 << a;
                    }
                }
            }
            // Coincident UAVs (the fixed direction by ids), and now and
            // then a one-way link (rows not symmetric: summed per UAV).
            if trial % 5 == 0 {
                swarm[n - 1].position = swarm[0].position;
            }
            if trial % 7 == 0 {
                rows[0] |= 1 << (n - 1);
            }
            let c = Vec2::new(side / 2.0, side / 3.0);
            let v = Vec2::new(5.0, -2.0);
            let mut got = swarm.clone();
            step_swarm(&f, &swarm, c, v, |i| rows[i], 1.0, &mut got);
            for i in 0..n {
                let linked = |j: usize| rows[i] >> j & 1 == 1;
                let a = reference_acceleration(&f, &swarm, i, c, v, linked);
                // The law the agent flies, and the swarm step, are it.
                let flown = acceleration(&f, &swarm, i, c, v, linked);
                assert_eq!(flown, a, "trial {trial}, UAV {i} of {n}: the flown law");
                let want = integrate(&f, swarm[i], a, 1.0);
                assert_eq!(got[i], want, "trial {trial}, UAV {i} of {n}");
            }
        }
    }

    #[test]
    fn collision_field_keeps_uavs_apart() {
        // Three UAVs sent to one point settle no closer than d_safe.
        let f = field();
        let mut swarm = vec![at(0.0, 0.0), at(5.0, 0.0), at(0.0, 5.0)];
        let mut next = swarm.clone();
        for _ in 0..300 {
            step_swarm(
                &f,
                &swarm,
                Vec2::new(100.0, 100.0),
                Vec2::zeros(),
                |_| 0,
                1.0,
                &mut next,
            );
            std::mem::swap(&mut swarm, &mut next);
        }
        for i in 0..3 {
            for j in i + 1..3 {
                let d = (swarm[i].position - swarm[j].position).norm();
                assert!(d >= f.d_safe, "pair {i},{j} at {d} m");
            }
        }
    }
}

//! The safety layer between the potential field (`control.rs`) and the
//! vehicle: a decentralized, discrete-time barrier filter after Wang, Ames
//! and Egerstedt ("Safety barrier certificates for collisions-free
//! multirobot systems", IEEE T-RO 2017), adapted to the motion model the
//! UAVs fly. docs/model.md, "Collision freedom", gives the derivation; in
//! short:
//!
//! * Over a step each UAV flies a straight line at its new velocity u,
//!   with |u − v| ≤ A = a_max·dt and |u| ≤ v_max (`control::integrate`).
//! * For a pair at range r along the unit line of sight n̂ (from i to j),
//!   with gap g = r − d_safe, the closing speed of the new velocities,
//!   c' = n̂·(u_i − u_j), bounds the range inside the step from below:
//!   |d(t)| ≥ r − t·c'. The pair constraint is c' ≤ c_max(g), where
//!   c_max = S⁻¹ inverts the discrete braking distance
//!   S(c) = dt·Σ_{m≥0} max(c − m·A, 0): closing at c_max now, the pair can
//!   still shed A of closing speed per step and stop before d_safe.
//! * That constraint is affine in u_i − u_j, so it splits between the two
//!   UAVs: each keeps its own speed toward the other below its part, and
//!   the parts add up to the pair's constraint. Every UAV computes the
//!   parts of every pair alike from the same beacons ([`Shared`]), around
//!   a joint reference velocity that meets all pairs at once.
//! * By induction (docs/model.md) δ ≤ A at every step after a safe start,
//!   and the two UAVs can always lower the closing speed by min(A, c)
//!   between them ([`capacity`]), so each pair's constraints stay feasible
//!   and the pair never comes within d_safe, at the steps or between them.
//!
//! Each UAV then solves a small QP: the velocity closest to the field's
//! command inside its acceleration disk, its speed disk, and one half-plane
//! per neighbour (`project`, exact, by enumerating active sets: the
//! problem is 2-D with a handful of constraints, and hand-written code
//! keeps it deterministic and allocation-free in the planner's roll-out).
//! With several neighbours the half-planes can have no common point (a UAV
//! squeezed between two others), and a peer that fell silent does not take
//! its share. Then the layer degrades predictably: it relaxes all of the
//! UAV's half-planes by the least common slack that makes them meet and
//! flies the point closest to the command there ([`Report::relaxed`]); if
//! even its own limits cannot be met (a start above v_max + A), it brakes.
//! Either way the step's record says so.

use crate::linalg::Vec2;

/// The limits the layer works within, from the launch file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    pub d_safe: f64,
    pub v_max: f64,
    pub a_max: f64,
    pub dt: f64,
}

/// What the layer did to one UAV's command in one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Report {
    /// Peers whose constraint is active at the chosen velocity (bit j).
    pub bound: u64,
    /// Peers within d_safe at the start of the step (bit j).
    pub inside: u64,
    /// A pair needed more than the two UAVs could give (a silent peer, a
    /// start inside the braking distance), or the half-planes had no
    /// common point.
    pub unmet: bool,
    /// The common slack, m/s of closing speed, by which the half-planes
    /// were relaxed to meet (0 when they met).
    pub relaxed: f64,
    /// Not even the UAV's own limits could be met: it braked.
    pub braked: bool,
}

/// Absolute margin kept inside d_safe so that rounding in the QP and in
/// the split (~1e-12 m) never shows as a separation below it.
const MARGIN: f64 = 1e-6;

/// Feasibility tolerance of the QP's candidates, m/s.
const TOL: f64 = 1e-9;

/// The discrete braking distance S(c) = dt·Σ_{m≥0} max(c − m·A, 0): how far
/// the gap shrinks while a pair closing at `c` sheds `a_step` of closing
/// speed per step.
pub fn braking_distance(c: f64, a_step: f64, dt: f64) -> f64 {
    if c <= 0.0 {
        return 0.0;
    }
    // Steps with positive closing speed: c, c − A, …, c − n·A > 0.
    let n = ((c / a_step).ceil() - 1.0).max(0.0);
    dt * ((n + 1.0) * c - a_step * n * (n + 1.0) / 2.0)
}

/// c_max(g) = S⁻¹(g): the largest closing speed from which the gap `g` is
/// enough to stop ([`braking_distance`]); 0 at or below g = 0 (a pair
/// already inside d_safe may not close further).
pub fn allowed_closing(gap: f64, a_step: f64, dt: f64) -> f64 {
    if gap <= 0.0 {
        return 0.0;
    }
    // S(n·A) = dt·A·n(n+1)/2; on [n·A, (n+1)·A] S is linear with slope
    // dt·(n+1).
    let x = gap / (dt * a_step);
    let mut n = floor_nonneg((-1.0 + (1.0 + 8.0 * x).sqrt()) / 2.0).max(0.0);
    // Rounding of the square root can land one off either way.
    if n * (n + 1.0) / 2.0 > x {
        n -= 1.0;
    } else if (n + 1.0) * (n + 2.0) / 2.0 <= x {
        n += 1.0;
    }
    (gap / dt + a_step * n * (n + 1.0) / 2.0) / (n + 1.0)
}

/// `v.floor()` for the planner's hot loop: on x86-64 without SSE4.1 `floor`
/// is a call into libm (a tenth of a 64-UAV roll-out's time), while for
/// 0 < v < 2⁵² flooring is truncation, which is one instruction. The same
/// bits as `floor` for every input (tested).
fn floor_nonneg(v: f64) -> f64 {
    if v > 0.0 && v < 4.5e15 {
        (v as u64) as f64
    } else {
        v.floor()
    }
}

/// Whether a pair closing at `closing` along its line of sight with gap
/// `gap` > 0 cannot bind this step, decided without [`allowed_closing`]:
/// it cannot when c_max(g) ≥ closing + 2A, and c_max = S⁻¹ ≥ U⁻¹ because
/// S ≤ U(x) = dt·(x²/2A + x). True only when the exact test
/// `closing − allowed_closing(gap) ≤ −2A` holds too: U is compared against
/// the gap less a margin (10⁻⁶ of it, and 10⁻⁶ m) far above the rounding
/// of either side. Most pairs of a dense swarm end here.
fn surely_loose(gap: f64, closing: f64, a_step: f64, dt: f64) -> bool {
    let x = closing + 2.0 * a_step;
    x <= 0.0 || dt * (x * x * (0.5 / a_step) + x) <= gap - 1e-6 * (1.0 + gap)
}

/// How much a UAV at velocity `v` can lower its speed along `n` (unit) in
/// one step by moving straight back along −n: the largest t ≤ A with
/// |v − t·n| ≤ v_max. A lower bound of what its whole reachable set allows,
/// and enough for the pair's argument: it is A when n·v ≥ A/2 and at least
/// max(n·v, 0) always, so two UAVs can lower their closing speed c by
/// min(A, c) between them.
pub fn capacity(v: Vec2, n: Vec2, a_step: f64, v_max: f64) -> f64 {
    let a = n.dot(&v);
    let room = (a * a + v_max * v_max - v.norm_squared()).max(0.0);
    (a + room.sqrt()).clamp(0.0, a_step)
}

/// The range beyond which a pair's constraint cannot bind in this step:
/// the closing speed is at most 2·v_max, and i's half-plane only matters
/// when its share exceeds −A, i.e. c_max(g) < 2·v_max + 2A.
fn reach(l: &Limits) -> f64 {
    let a = l.a_max * l.dt;
    l.d_safe + MARGIN + braking_distance(2.0 * l.v_max + 2.0 * a, a, l.dt) + 1e-6
}

/// A half-plane n·u ≤ b of velocities.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Line {
    n: Vec2,
    b: f64,
    peer: usize,
}

/// A pair near enough for its constraint to bind this step: UAVs `a` < `b`,
/// the unit line of sight `n` from a to b, and the allowed closing speed
/// c_max of its gap.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Pair {
    a: usize,
    b: usize,
    n: Vec2,
    allowed: f64,
}

/// At most this many neighbour constraints per UAV and step; beyond it the
/// tightest are kept (least slack at the UAV's velocity). 16 is more than a
/// braking-distance neighbourhood holds at d_safe spacing in the scenarios.
const MAX_LINES: usize = 16;

/// Rounds of the joint reference's projections ([`Shared::prepare`]).
const ROUNDS: usize = 200;

/// The part of the layer every UAV computes alike from the same beacons:
/// the constraining pairs and a joint reference velocity w per UAV that
/// meets every pair's constraint inside every UAV's reachable set (found by
/// cyclic projections, Bregman's POCS: a pair's half-space moves both ends
/// by half its excess along n, a UAV's set clips its own w). Each pair's
/// slack at w, σ = c_max − n·(w_a − w_b), is then split in half, and UAV i
/// keeps n·u_i ≤ n·w_i + σ/2: the two halves add up to the pair's
/// constraint, and w_i itself meets all of i's half-planes, so i's QP has a
/// solution whenever the reference converged. With one pair it takes the
/// excess half from each end, or from the end that can when the other is at
/// its limit ([`capacity`] says that together they always can); with
/// several it lets a UAV squeezed between two others stay put while they
/// give way.
#[derive(Clone, Debug, Default)]
pub struct Shared {
    pairs: Vec<Pair>,
    /// Pair indices per UAV (CSR: `start[i]..start[i + 1]` into `of`).
    start: Vec<usize>,
    of: Vec<usize>,
    w: Vec<Vec2>,
    /// Each UAV's deviation from the swarm's mean velocity (scratch).
    dev: Vec<f64>,
    /// The CSR fill cursor (scratch).
    fill: Vec<usize>,
    /// Whose reference moved since it was last projected (scratch).
    unprojected: Vec<bool>,
    /// Each UAV's candidate neighbours, `near::within` (scratch).
    near: Vec<u64>,
    inside: Vec<u64>,
    silent: u64,
    /// The pairs' largest excess at w when the rounds ran out (m/s).
    pub residual: f64,
}

impl Shared {
    /// Find the pairs and the joint reference for the swarm at the start of
    /// a step. `silent`: UAVs that take no share (dead-reckoned peers).
    pub fn prepare(
        &mut self,
        l: &Limits,
        positions: impl Fn(usize) -> Vec2,
        velocities: impl Fn(usize) -> Vec2,
        n: usize,
        silent: u64,
    ) {
        let a_step = l.a_max * l.dt;
        let reach2 = reach(l).powi(2);
        self.pairs.clear();
        self.inside.clear();
        self.inside.resize(n, 0);
        self.silent = silent;
        // A pair cannot bind when c_max(g) ≥ |Δv| + 2A (its excess is then
        // ≤ −2A), which holds when g ≥ U(|Δv| + 2A) with U(x) = dt·(x²/2A + x)
        // ≥ S(x). |Δv| is bounded by the two UAVs' deviations from the
        // swarm's mean velocity, so the test costs no square root per pair:
        // it skips most pairs of a large swarm flying together, and the
        // exact test below decides the rest.
        let bound = |x: f64| l.dt * (x * x * (0.5 / a_step) + x);
        let mean = (0..n).map(&velocities).sum::<Vec2>() / n.max(1) as f64;
        self.dev.clear();
        self.dev
            .extend((0..n).map(|i| (velocities(i) - mean).norm()));
        // Both tests below skip a pair beyond min(reach, the largest
        // `near`): only the pairs `near::within` finds inside that range
        // are visited, in the same order, so the pairs found are the same.
        let dev_max = self.dev.iter().copied().fold(0.0, f64::max);
        let near_max = l.d_safe + MARGIN + bound(2.0 * dev_max + 2.0 * a_step);
        self.near.clear();
        self.near.resize(n, 0);
        crate::near::within(&positions, n, reach2.sqrt().min(near_max), &mut self.near);
        for a in 0..n {
            let (pa, va) = (positions(a), velocities(a));
            let later = self.near[a] & !crate::low_bits(a + 1);
            for b in crate::near::bits(later) {
                let d = positions(b) - pa;
                let r2 = d.norm_squared();
                if r2 > reach2 {
                    continue;
                }
                let near = l.d_safe + MARGIN + bound(self.dev[a] + self.dev[b] + 2.0 * a_step);
                if r2 > near * near {
                    continue;
                }
                let vb = velocities(b);
                let r = r2.sqrt();
                let gap = r - l.d_safe - MARGIN;
                if gap < 0.0 {
                    self.inside[a] |= 1 << b;
                    self.inside[b] |= 1 << a;
                }
                let unit = if r > 1e-9 {
                    d / r
                } else {
                    // Coincident: a fixed direction by id order, as the
                    // field's.
                    let ang = (a * 7 + b * 13) as f64;
                    Vec2::new(ang.cos(), ang.sin())
                };
                // Each end can change its speed along n by at most A, so a
                // pair whose excess is ≤ −2A at the current velocities
                // cannot bind.
                let closing = unit.dot(&(va - vb));
                if gap > 0.0 && surely_loose(gap, closing, a_step, l.dt) {
                    continue;
                }
                let allowed = allowed_closing(gap, a_step, l.dt);
                if closing - allowed <= -2.0 * a_step {
                    continue;
                }
                self.pairs.push(Pair {
                    a,
                    b,
                    n: unit,
                    allowed,
                });
            }
        }
        self.start.clear();
        self.start.resize(n + 1, 0);
        for p in &self.pairs {
            self.start[p.a + 1] += 1;
            self.start[p.b + 1] += 1;
        }
        for i in 0..n {
            self.start[i + 1] += self.start[i];
        }
        self.of.clear();
        self.of.resize(self.start[n], 0);
        // Each UAV's next free slot, reusing `fill` (the roll-outs call this
        // thousands of times per decision: no allocation after the first).
        self.fill.clear();
        self.fill.extend_from_slice(&self.start);
        for (k, p) in self.pairs.iter().enumerate() {
            self.of[self.fill[p.a]] = k;
            self.fill[p.a] += 1;
            self.of[self.fill[p.b]] = k;
            self.fill[p.b] += 1;
        }
        self.w.clear();
        self.w.extend((0..n).map(&velocities));
        // Whose reference a pair moved since its last projection: a
        // projection's result is inside the sets (`project` returns a
        // feasible point as it is), so projecting an unmoved one again would
        // return it unchanged. Every reference starts moved (a start above
        // v_max is outside them).
        self.unprojected.clear();
        self.unprojected.resize(n, true);
        self.residual = 0.0;
        let excess = |w: &[Vec2], p: &Pair| p.n.dot(&(w[p.a] - w[p.b])) - p.allowed;
        let quiet = |i: usize| silent >> i & 1 == 1;
        for _ in 0..ROUNDS {
            let mut moved = false;
            for p in &self.pairs {
                let e = excess(&self.w, p);
                // An excess this small is rounding, far inside the margin
                // (1e-9 m/s over a step against MARGIN): stopping at exactly
                // zero would spin the rounds on it.
                if e <= TOL {
                    continue;
                }
                moved = true;
                match (quiet(p.a), quiet(p.b)) {
                    (false, false) => {
                        self.w[p.a] -= p.n * (e / 2.0);
                        self.w[p.b] += p.n * (e / 2.0);
                        self.unprojected[p.a] = true;
                        self.unprojected[p.b] = true;
                    }
                    (false, true) => {
                        self.w[p.a] -= p.n * e;
                        self.unprojected[p.a] = true;
                    }
                    (true, false) => {
                        self.w[p.b] += p.n * e;
                        self.unprojected[p.b] = true;
                    }
                    (true, true) => {}
                }
            }
            if !moved {
                break;
            }
            for i in 0..n {
                if quiet(i) || self.start[i] == self.start[i + 1] || !self.unprojected[i] {
                    continue;
                }
                self.unprojected[i] = false;
                let v = velocities(i);
                let disks = [(v, a_step), (Vec2::zeros(), l.v_max)];
                if let Some(u) = project(self.w[i], &disks, &[]) {
                    self.w[i] = u;
                }
            }
        }
        self.residual = self
            .pairs
            .iter()
            .map(|p| excess(&self.w, p))
            .fold(0.0, f64::max);
    }

    /// Filter UAV `i`'s command (after [`Shared::prepare`] for the step):
    /// `v` its velocity at the start of the step, `desired` the field's next
    /// velocity (within A of v and v_max). Returns the velocity to fly.
    pub fn filter(&self, l: &Limits, i: usize, v: Vec2, desired: Vec2) -> (Vec2, Report) {
        let a_step = l.a_max * l.dt;
        let mut report = Report {
            inside: self.inside.get(i).copied().unwrap_or(0),
            ..Report::default()
        };
        let mut lines = [Line {
            n: Vec2::zeros(),
            b: 0.0,
            peer: 0,
        }; MAX_LINES];
        let mut slack_of = [0.0f64; MAX_LINES];
        let mut count = 0usize;
        let quiet = |j: usize| self.silent >> j & 1 == 1;
        for &k in self.of.get(self.start[i]..self.start[i + 1]).unwrap_or(&[]) {
            let p = &self.pairs[k];
            let (peer, n) = if p.a == i { (p.b, p.n) } else { (p.a, -p.n) };
            // The pair's slack at the reference, and i's part of it.
            let sigma = p.allowed - p.n.dot(&(self.w[p.a] - self.w[p.b]));
            let part = if quiet(peer) { sigma } else { sigma / 2.0 };
            let line = Line {
                n,
                b: n.dot(&self.w[i]) + part,
                peer,
            };
            if line.b >= n.dot(&v) + a_step {
                continue; // cannot bind inside the acceleration disk
            }
            if count < MAX_LINES {
                lines[count] = line;
                slack_of[count] = line.b - n.dot(&v);
                count += 1;
            } else {
                // Keep the tightest.
                let (loose, _) = slack_of
                    .iter()
                    .enumerate()
                    .fold((0, f64::MIN), |b, (k, &x)| if x > b.1 { (k, x) } else { b });
                if line.b - n.dot(&v) < slack_of[loose] {
                    lines[loose] = line;
                    slack_of[loose] = line.b - n.dot(&v);
                }
            }
        }
        let lines = &mut lines[..count];
        let disks = [(v, a_step), (Vec2::zeros(), l.v_max)];
        let u = match project(desired, &disks, lines) {
            Some(u) => u,
            None => match relax(desired, &disks, lines) {
                Some((u, slack)) => {
                    report.relaxed = slack;
                    // Below the margin kept inside d_safe a slack is rounding
                    // of the reference, not a shortfall.
                    report.unmet = slack * l.dt > MARGIN / 10.0;
                    u
                }
                None => {
                    report.unmet = true;
                    report.braked = true;
                    return (brake(v, a_step), report);
                }
            },
        };
        for line in lines.iter() {
            if line.n.dot(&u) >= line.b + report.relaxed - 1e3 * TOL {
                report.bound |= 1 << line.peer;
            }
        }
        // Bound only if the command changed.
        if (u - desired).norm() <= TOL {
            report.bound = 0;
        }
        (u, report)
    }
}

/// The least common slack s ≥ 0 with which the half-planes n·u ≤ b + s meet
/// inside the disks (bisection to 1e-9 m/s), and the point closest to `x`
/// there; None when the disks themselves do not meet.
fn relax(x: Vec2, disks: &[(Vec2, f64); 2], lines: &mut [Line]) -> Option<(Vec2, f64)> {
    let shift = |lines: &mut [Line], by: f64| lines.iter_mut().for_each(|l| l.b += by);
    // At this slack every half-plane holds the whole first disk.
    let (c, r) = disks[0];
    let hi0 = lines
        .iter()
        .map(|l| l.n.dot(&c) + r - l.b)
        .fold(0.0f64, f64::max)
        + 1e-6;
    let (mut lo, mut hi) = (0.0, hi0);
    shift(lines, hi);
    let mut found = project(x, disks, lines)?;
    shift(lines, -hi);
    while hi - lo > 1e-9 {
        let mid = 0.5 * (lo + hi);
        shift(lines, mid);
        let at = project(x, disks, lines);
        shift(lines, -mid);
        match at {
            Some(u) => {
                hi = mid;
                found = u;
            }
            None => lo = mid,
        }
    }
    Some((found, hi))
}

/// The predictable fallback: lower the speed by A along the velocity.
pub(crate) fn brake(v: Vec2, a_step: f64) -> Vec2 {
    let s = v.norm();
    if s <= a_step {
        Vec2::zeros()
    } else {
        v * ((s - a_step) / s)
    }
}

fn feasible(u: Vec2, disks: &[(Vec2, f64); 2], lines: &[Line]) -> bool {
    disks.iter().all(|&(c, r)| (u - c).norm() <= r + TOL)
        && lines.iter().all(|l| l.n.dot(&u) <= l.b + TOL)
}

/// The point of {|u − c_k| ≤ r_k} ∩ {n_j·u ≤ b_j} closest to `x`, or None
/// when the set is empty. The projection onto a convex set in the plane
/// has at most two active constraints, so it is among: x itself, x
/// projected onto one boundary, or a point where two boundaries cross;
/// the closest feasible candidate is it.
fn project(x: Vec2, disks: &[(Vec2, f64); 2], lines: &[Line]) -> Option<Vec2> {
    if feasible(x, disks, lines) {
        return Some(x);
    }
    let mut best: Option<(f64, Vec2)> = None;
    let mut consider = |u: Vec2| {
        if u.iter().all(|c| c.is_finite()) && feasible(u, disks, lines) {
            let d = (u - x).norm_squared();
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, u));
            }
        }
    };
    for &(c, r) in disks {
        let off = x - c;
        let len = off.norm();
        if len > 0.0 {
            consider(c + off * (r / len));
        }
    }
    for l in lines {
        consider(x - l.n * (l.n.dot(&x) - l.b));
    }
    // Disk–disk, disk–line and line–line crossings.
    let (c0, r0) = disks[0];
    let (c1, r1) = disks[1];
    for u in circle_circle(c0, r0, c1, r1).into_iter().flatten() {
        consider(u);
    }
    for l in lines {
        for &(c, r) in disks {
            for u in circle_line(c, r, l).into_iter().flatten() {
                consider(u);
            }
        }
    }
    for (a, la) in lines.iter().enumerate() {
        for lb in &lines[a + 1..] {
            let det = la.n.x * lb.n.y - la.n.y * lb.n.x;
            if det.abs() > 1e-12 {
                consider(Vec2::new(
                    (la.b * lb.n.y - lb.b * la.n.y) / det,
                    (la.n.x * lb.b - lb.n.x * la.b) / det,
                ));
            }
        }
    }
    best.map(|(_, u)| u)
}

fn circle_circle(c0: Vec2, r0: f64, c1: Vec2, r1: f64) -> [Option<Vec2>; 2] {
    let d = c1 - c0;
    let dist = d.norm();
    if dist < 1e-12 || dist > r0 + r1 || dist < (r0 - r1).abs() {
        return [None, None];
    }
    let a = (r0 * r0 - r1 * r1 + dist * dist) / (2.0 * dist);
    let h = (r0 * r0 - a * a).max(0.0).sqrt();
    let mid = c0 + d * (a / dist);
    let perp = Vec2::new(-d.y, d.x) / dist;
    [Some(mid + perp * h), Some(mid - perp * h)]
}

fn circle_line(c: Vec2, r: f64, l: &Line) -> [Option<Vec2>; 2] {
    // Points c + s·n + t·n⊥ with n·(c + s·n) = b, i.e. s = b − n·c.
    let s = l.b - l.n.dot(&c);
    if s.abs() > r {
        return [None, None];
    }
    let t = (r * r - s * s).max(0.0).sqrt();
    let foot = c + l.n * s;
    let perp = Vec2::new(-l.n.y, l.n.x);
    [Some(foot + perp * t), Some(foot - perp * t)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::closest_approach;

    const A: f64 = 6.0; // a_max 6 m/s² · dt 1 s
    const V: f64 = 35.0;

    #[test]
    fn prepare_finds_exactly_the_pairs_that_can_bind_in_lexicographic_order() {
        // The reference, from the definition and no shortcut: a pair a < b
        // within `reach` is kept when its excess at the current velocities,
        // n·(v_a − v_b) − c_max(gap), exceeds −2A (each end can change its
        // speed along n by at most A). Random swarms, dense to sparse, with
        // velocities from a common one plus a spread: the grid's candidates
        // and the deviation bound must lose none and add none.
        use crate::rng::{stream, uniform01};
        let l = limits();
        let mut rng = stream(5, "safety-test", 0);
        let mut shared = Shared::default();
        for trial in 0..120 {
            let n = 2 + trial % 63;
            let side = 100.0 + 3000.0 * uniform01(&mut rng).powi(2);
            let spread = 20.0 * uniform01(&mut rng);
            let common = Vec2::new(10.0, 4.0);
            let p: Vec<Vec2> = (0..n)
                .map(|_| Vec2::new(side * uniform01(&mut rng), side * uniform01(&mut rng)))
                .collect();
            let v: Vec<Vec2> = (0..n)
                .map(|_| {
                    common
                        + Vec2::new(uniform01(&mut rng) - 0.5, uniform01(&mut rng) - 0.5) * spread
                })
                .collect();
            shared.prepare(&l, |j| p[j], |j| v[j], n, 0);
            let got: Vec<(usize, usize)> = shared.pairs.iter().map(|q| (q.a, q.b)).collect();
            let mut want = Vec::new();
            for a in 0..n {
                for b in a + 1..n {
                    let d = p[b] - p[a];
                    let r = d.norm();
                    if r > reach(&l) {
                        continue;
                    }
                    let gap = r - l.d_safe - MARGIN;
                    let excess = (d / r).dot(&(v[a] - v[b])) - allowed_closing(gap, A, 1.0);
                    if excess > -2.0 * A {
                        want.push((a, b));
                    }
                }
            }
            assert_eq!(got, want, "trial {trial}: {n} UAVs over {side:.0} m");
        }
    }

    #[test]
    fn braking_distance_by_hand() {
        // S(c) = dt·Σ max(c − 6m, 0): S(6) = 6; S(12) = 12 + 6 = 18;
        // S(18) = 18 + 12 + 6 = 36; S(9) = 9 + 3 = 12; S(35) = 35 + 29 +
        // 23 + 17 + 11 + 5 = 120.
        for (c, s) in [(0.0, 0.0), (-3.0, 0.0), (3.0, 3.0), (6.0, 6.0), (9.0, 12.0)] {
            assert!((braking_distance(c, A, 1.0) - s).abs() < 1e-12, "S({c})");
        }
        for (c, s) in [(12.0, 18.0), (18.0, 36.0), (35.0, 120.0)] {
            assert!((braking_distance(c, A, 1.0) - s).abs() < 1e-12, "S({c})");
        }
        // dt = 0.5 with A = 3 (a_max 6): S(6) = 0.5·(6 + 3) = 4.5.
        assert!((braking_distance(6.0, 3.0, 0.5) - 4.5).abs() < 1e-12);
    }

    #[test]
    fn allowed_closing_inverts_braking_distance() {
        // The same hand values read backwards, and 0 at or inside d_safe.
        for (g, c) in [(0.0, 0.0), (-5.0, 0.0), (3.0, 3.0), (6.0, 6.0), (12.0, 9.0)] {
            assert!((allowed_closing(g, A, 1.0) - c).abs() < 1e-12, "c_max({g})");
        }
        for (g, c) in [(18.0, 12.0), (36.0, 18.0), (120.0, 35.0)] {
            assert!((allowed_closing(g, A, 1.0) - c).abs() < 1e-9, "c_max({g})");
        }
        for k in 0..2000 {
            let g = k as f64 * 0.37;
            let c = allowed_closing(g, A, 1.0);
            assert!(
                (braking_distance(c, A, 1.0) - g).abs() < 1e-9 * (1.0 + g),
                "g = {g}"
            );
            // Never more than one step's worth of gap (the in-step bound).
            assert!(c * 1.0 <= g + 1e-12);
        }
    }

    #[test]
    fn floor_nonneg_is_floor_bit_for_bit() {
        use crate::rng::{stream, uniform01};
        let mut rng = stream(7, "floor-test", 0);
        let edges = [
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            0.5,
            1.0 - f64::EPSILON / 2.0,
            1.0,
            2.5,
            4.5e15 - 1.0,
            4.5e15,
            2f64.powi(53) + 2.0,
            1e300,
            -0.5,
            -3.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        let random = (0..20_000).map(|_| 10f64.powf(40.0 * uniform01(&mut rng) - 20.0));
        for v in edges.into_iter().chain(random) {
            assert_eq!(floor_nonneg(v).to_bits(), v.floor().to_bits(), "{v:e}");
        }
    }

    #[test]
    fn surely_loose_skips_only_pairs_the_exact_test_skips() {
        // By hand, dt = 1, A = 2: c_max(100) lies between S(18) = 18 + 16 +
        // … + 2 = 90 and S(20) = 110, where S has slope 10, so
        // c = 18 + (100 − 90)/10 = 19 m/s. Closing at 0:
        // U(0 + 4) = 16/4 + 4 = 8 ≤ 100, loose; the exact test agrees
        // (0 − 19 ≤ −4). Closing at 16: x = 20, U = 100 + 20 = 120 > 100,
        // not decided here (exact: 16 − 19 = −3 > −4, it can bind).
        assert!((allowed_closing(100.0, 2.0, 1.0) - 19.0).abs() < 1e-12);
        assert!(surely_loose(100.0, 0.0, 2.0, 1.0));
        assert!(!surely_loose(100.0, 16.0, 2.0, 1.0));
        // Opening faster than 2A: loose at any gap.
        assert!(surely_loose(1e-9, -4.5, 2.0, 1.0));
        // Random gaps, closings and limits over wide ranges: whenever it
        // says loose, the exact test says so too; and it decides most.
        use crate::rng::{stream, uniform01};
        let mut rng = stream(8, "loose-test", 0);
        let (mut loose, mut skipped) = (0, 0);
        for _ in 0..200_000 {
            let gap = 10f64.powf(13.0 * uniform01(&mut rng) - 9.0);
            let dt = 10f64.powf(4.0 * uniform01(&mut rng) - 3.0);
            let a_step = 10f64.powf(4.0 * uniform01(&mut rng) - 2.0) * dt;
            let closing = 200.0 * (uniform01(&mut rng) - 0.5) * uniform01(&mut rng).powi(3);
            let allowed = allowed_closing(gap, a_step, dt);
            let exact = closing - allowed <= -2.0 * a_step;
            skipped += exact as usize;
            if surely_loose(gap, closing, a_step, dt) {
                loose += 1;
                assert!(
                    exact,
                    "gap {gap:e} closing {closing} A {a_step:e} dt {dt:e}: c_max {allowed}"
                );
            }
        }
        // On [nA, (n+1)A], U − S = dt·((c − nA)²/2A + nA/2): U⁻¹ falls
        // short of c_max by about A/2 at most, so only pairs that near to
        // binding are left to the exact test (97,902 of the 98,497 skips
        // here).
        assert!(loose * 10 > skipped * 9, "{loose} of {skipped}");
    }

    #[test]
    fn the_joint_reference_is_that_of_projecting_every_uav_every_round() {
        // The rounds project only the references a pair moved; the
        // definition projects every UAV with a pair after every round.
        // Dense swarms with velocities set against each other (many pairs
        // bind, several rounds): the same references, bit for bit.
        use crate::rng::{stream, uniform01};
        let l = limits();
        let mut rng = stream(9, "rounds-test", 0);
        let mut shared = Shared::default();
        let mut rounds_seen = 0;
        for trial in 0..60 {
            let n = 3 + trial % 40;
            let side = 60.0 + 400.0 * uniform01(&mut rng);
            let p: Vec<Vec2> = (0..n)
                .map(|_| Vec2::new(side * uniform01(&mut rng), side * uniform01(&mut rng)))
                .collect();
            // Toward the middle, fast: closing pairs everywhere.
            let mid = Vec2::new(side / 2.0, side / 2.0);
            let v: Vec<Vec2> = p
                .iter()
                .map(|&q| {
                    let d = mid - q;
                    d / d.norm().max(1.0) * (V * uniform01(&mut rng))
                })
                .collect();
            let silent = if trial % 3 == 0 { 1 << (trial % n) } else { 0 };
            shared.prepare(&l, |j| p[j], |j| v[j], n, silent);
            // The definition, over the pairs prepare found.
            let quiet = |i: usize| silent >> i & 1 == 1;
            let mut w = v.clone();
            let mut has_pair = vec![false; n];
            for q in &shared.pairs {
                has_pair[q.a] = true;
                has_pair[q.b] = true;
            }
            for round in 0..ROUNDS {
                let mut moved = false;
                for q in &shared.pairs {
                    let e = q.n.dot(&(w[q.a] - w[q.b])) - q.allowed;
                    if e <= TOL {
                        continue;
                    }
                    moved = true;
                    match (quiet(q.a), quiet(q.b)) {
                        (false, false) => {
                            w[q.a] -= q.n * (e / 2.0);
                            w[q.b] += q.n * (e / 2.0);
                        }
                        (false, true) => w[q.a] -= q.n * e,
                        (true, false) => w[q.b] += q.n * e,
                        (true, true) => {}
                    }
                }
                if !moved {
                    break;
                }
                rounds_seen = rounds_seen.max(round + 1);
                for i in (0..n).filter(|&i| has_pair[i] && !quiet(i)) {
                    let disks = [(v[i], A), (Vec2::zeros(), V)];
                    if let Some(u) = project(w[i], &disks, &[]) {
                        w[i] = u;
                    }
                }
            }
            assert_eq!(shared.w, w, "trial {trial}: {n} UAVs over {side:.0} m");
        }
        assert!(
            rounds_seen >= 3,
            "only {rounds_seen} rounds: the test binds too little"
        );
    }

    #[test]
    fn capacity_by_hand() {
        let n = Vec2::new(1.0, 0.0);
        // At rest: the full A. Flying at v_max straight at the peer: A
        // (slowing down). Flying away at v_max, or across at v_max: none
        // along −n.
        assert_eq!(capacity(Vec2::zeros(), n, A, V), A);
        assert_eq!(capacity(Vec2::new(V, 0.0), n, A, V), A);
        assert_eq!(capacity(Vec2::new(-V, 0.0), n, A, V), 0.0);
        assert!(capacity(Vec2::new(0.0, V), n, A, V).abs() < 1e-12);
        // Away at 30 m/s: room to 35, 5 m/s.
        assert!((capacity(Vec2::new(-30.0, 0.0), n, A, V) - 5.0).abs() < 1e-12);
        // Toward at 2 with 34 across: 2 + sqrt(4 + 1225 − 1160) = 2 + √69.
        let want = 2.0 + 69f64.sqrt();
        assert!((capacity(Vec2::new(2.0, 34.0), n, A, V) - want.min(A)).abs() < 1e-12);
        let v = Vec2::new(1.0, 34.9);
        let k = capacity(v, n, A, V);
        assert!((v - n * k).norm() <= V + 1e-9 && k >= 1.0);
    }

    #[test]
    fn capacities_cover_the_needed_reduction() {
        // The lemma the split rests on: for any two velocities within
        // v_max, the capacities sum to at least min(A, c).
        let mut s = 12345u64;
        let mut unif = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let n = Vec2::new(0.6, 0.8);
        for _ in 0..100_000 {
            let mut pick = || {
                let (r, t) = (V * unif().sqrt(), std::f64::consts::TAU * unif());
                Vec2::new(r * t.cos(), r * t.sin())
            };
            let (vi, vj) = (pick(), pick());
            let c = n.dot(&vi) - n.dot(&vj);
            let sum = capacity(vi, n, A, V) + capacity(vj, -n, A, V);
            assert!(sum >= c.min(A) - 1e-12, "vi {vi:?} vj {vj:?}");
        }
    }

    /// [`Shared::prepare`] and [`Shared::filter`] for one UAV (its own scratch).
    fn filter(
        l: &Limits,
        positions: impl Fn(usize) -> Vec2,
        velocities: impl Fn(usize) -> Vec2,
        n: usize,
        i: usize,
        desired: Vec2,
        silent: u64,
    ) -> (Vec2, Report) {
        let mut s = Shared::default();
        s.prepare(l, &positions, &velocities, n, silent & !(1 << i));
        s.filter(l, i, velocities(i), desired)
    }

    fn limits() -> Limits {
        Limits {
            d_safe: 20.0,
            v_max: V,
            a_max: A,
            dt: 1.0,
        }
    }

    /// Fly `swarm` for `steps` steps, every UAV wanting `want(i, state)`
    /// (clipped to its reachable set like the field's command); returns
    /// the least closest approach (analytic, per step) and the brakes.
    fn fly(
        mut s: Vec<(Vec2, Vec2)>,
        steps: usize,
        silent: u64,
        want: impl Fn(usize, Vec2, Vec2) -> Vec2,
    ) -> (f64, usize, Vec<Vec<(Vec2, Vec2)>>) {
        let l = limits();
        let n = s.len();
        let (mut least, mut brakes, mut path) = (f64::INFINITY, 0, vec![s.clone()]);
        for _ in 0..steps {
            let next: Vec<(Vec2, Vec2)> = (0..n)
                .map(|i| {
                    let (p, v) = s[i];
                    let v_next = if silent >> i & 1 == 1 {
                        v // a silent UAV keeps its velocity
                    } else {
                        let raw = want(i, p, v);
                        let mut cmd = v + clip(raw - v, A);
                        cmd = clip(cmd, V);
                        let silent_to_me = silent & !(1 << i);
                        let (u, rep) = filter(&l, |j| s[j].0, |j| s[j].1, n, i, cmd, silent_to_me);
                        brakes += rep.unmet as usize;
                        assert!((u - v).norm() <= A + 1e-6, "a_max");
                        assert!(u.norm() <= V + 1e-6, "v_max");
                        u
                    };
                    (p + v_next * l.dt, v_next)
                })
                .collect();
            for a in 0..n {
                for b in a + 1..n {
                    let d = closest_approach(s[a].0, next[a].0, s[b].0, next[b].0);
                    assert!(d.is_finite());
                    least = least.min(d);
                }
            }
            s = next;
            path.push(s.clone());
        }
        (least, brakes, path)
    }

    fn clip(v: Vec2, m: f64) -> Vec2 {
        let n = v.norm();
        if n > m { v * (m / n) } else { v }
    }

    fn p(x: f64, y: f64) -> Vec2 {
        Vec2::new(x, y)
    }

    #[test]
    fn head_on_at_full_speed_stops_short() {
        // Two UAVs 400 m apart, closing at 70 m/s, each wanting to fly
        // through the other's start. Without the layer they pass through
        // each other (closest approach 0 at t = 400/70 s).
        let s = vec![(p(-200.0, 0.0), p(V, 0.0)), (p(200.0, 0.0), p(-V, 0.0))];
        let goal = [p(400.0, 0.0), p(-400.0, 0.0)];
        let want = |i: usize, pos: Vec2, _v: Vec2| clip(goal[i] - pos, V);
        let (least, brakes, _) = fly(s, 40, 0, want);
        assert!(least >= 20.0, "closest approach {least}");
        assert_eq!(brakes, 0);
    }

    #[test]
    fn crossing_paths_keep_apart() {
        // Perpendicular tracks through the origin, both at v_max, arriving
        // at the same instant.
        let s = vec![(p(-175.0, 0.0), p(V, 0.0)), (p(0.0, -175.0), p(0.0, V))];
        let want = |i: usize, _p: Vec2, _v: Vec2| if i == 0 { p(V, 0.0) } else { p(0.0, V) };
        let (least, brakes, _) = fly(s, 30, 0, want);
        assert!(least >= 20.0, "closest approach {least}");
        assert_eq!(brakes, 0);
    }

    #[test]
    fn three_way_squeeze_onto_one_point() {
        // Three UAVs 120° apart, 300 m out, all wanting the centre at full
        // speed: every pair is squeezed at once.
        let s: Vec<(Vec2, Vec2)> = (0..3)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / 3.0;
                let u = p(t.cos(), t.sin());
                (u * 300.0, -u * V)
            })
            .collect();
        let want = |_: usize, pos: Vec2, _v: Vec2| clip(-pos, V);
        let (least, brakes, path) = fly(s, 60, 0, want);
        assert!(least >= 20.0, "closest approach {least}");
        assert_eq!(brakes, 0);
        // They end up waiting around the centre, not far away.
        let last = path.last().unwrap();
        assert!(last.iter().all(|(q, _)| q.norm() < 60.0), "{last:?}");
    }

    #[test]
    fn started_inside_never_closes_and_reports_it() {
        // 5 m apart at rest, both wanting the midpoint: the range may not
        // shrink (c_max = 0 inside d_safe), so it stays at 5 m at least.
        let l = limits();
        let s = [(p(0.0, 0.0), p(0.0, 0.0)), (p(5.0, 0.0), p(0.0, 0.0))];
        let (u, rep) = filter(&l, |j| s[j].0, |j| s[j].1, 2, 0, p(A, 0.0), 0);
        assert_eq!(rep.inside, 0b10);
        assert!(!rep.braked);
        assert!(u.x <= 1e-9, "may not close: {u:?}");
        let want = |_: usize, _p: Vec2, _v: Vec2| p(0.0, 0.0) - _p + p(2.5, 0.0);
        let (least, brakes, _) = fly(s.to_vec(), 20, 0, want);
        assert!(least >= 5.0 - 1e-9, "{least}");
        assert_eq!(brakes, 0);
    }

    #[test]
    fn a_silent_peer_is_avoided_alone() {
        // UAV 1 is silent and flies straight at UAV 0 at v_max; UAV 0 wants
        // to stay where it is. It must take the whole reduction itself.
        let s = vec![(p(0.0, 0.0), p(0.0, 0.0)), (p(300.0, 3.0), p(-V, 0.0))];
        let want = |_: usize, _p: Vec2, _v: Vec2| p(0.0, 0.0);
        let (least, brakes, _) = fly(s, 30, 0b10, want);
        assert!(least >= 20.0, "closest approach {least}");
        assert_eq!(brakes, 0);
    }

    #[test]
    fn an_impossible_encounter_does_its_most_without_nan() {
        // A silent peer 30 m away closing at 70 m/s: no velocity of UAV 0
        // can open the gap fast enough. It sheds all it can (A along the
        // line of sight) and says so.
        let l = limits();
        let s = [(p(0.0, 0.0), p(V, 0.0)), (p(30.0, 0.0), p(-V, 0.0))];
        let (u, rep) = filter(&l, |j| s[j].0, |j| s[j].1, 2, 0, p(V, 0.0), 0b10);
        assert!(rep.unmet && !rep.braked);
        assert!((u - p(V - A, 0.0)).norm() < 1e-8, "{u:?}"); // bisection to 1e-9
        assert!(u.iter().all(|c| c.is_finite()));
    }

    #[test]
    fn random_pairs_never_meet() {
        // The pairwise guarantee over random starts (outside d_safe, with
        // the induction's start condition δ ≤ A met by starting at rest)
        // and random goals that pull them through each other.
        let mut seed = 99u64;
        let mut unif = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..300 {
            let a = p(unif() * 400.0 - 200.0, unif() * 400.0 - 200.0);
            let mut b = p(unif() * 400.0 - 200.0, unif() * 400.0 - 200.0);
            if (b - a).norm() < 21.0 {
                b = a + p(25.0, 0.0);
            }
            let goals = [b * 2.0 - a, a * 2.0 - b];
            let want = |i: usize, pos: Vec2, _v: Vec2| clip(goals[i] - pos, V);
            let s = vec![(a, p(0.0, 0.0)), (b, p(0.0, 0.0))];
            let (least, brakes, _) = fly(s, 40, 0, want);
            assert!(least >= 20.0, "{a:?} {b:?}: {least}");
            assert_eq!(brakes, 0);
        }
    }

    #[test]
    fn projection_is_the_closest_feasible_point() {
        // Against a brute-force grid search over the feasible set.
        let disks = [(p(3.0, 1.0), 6.0), (p(0.0, 0.0), 7.0)];
        let lines = [
            Line {
                n: p(1.0, 0.0),
                b: 4.0,
                peer: 1,
            },
            Line {
                n: p(0.0, 1.0),
                b: 3.0,
                peer: 2,
            },
            Line {
                n: p(-0.6, 0.8),
                b: 1.0,
                peer: 3,
            },
        ];
        for x in [p(10.0, 10.0), p(-5.0, 8.0), p(6.0, -6.0), p(2.0, 0.0)] {
            let u = project(x, &disks, &lines).unwrap();
            let mut best = f64::INFINITY;
            for a in -800..=800 {
                for b in -800..=800 {
                    let q = p(a as f64 * 0.01, b as f64 * 0.01);
                    if feasible(q, &disks, &lines) {
                        best = best.min((q - x).norm());
                    }
                }
            }
            assert!(feasible(u, &disks, &lines));
            assert!(
                (u - x).norm() <= best + 1e-9 && (u - x).norm() >= best - 0.02,
                "{x:?}"
            );
        }
        // Empty: two opposite half-planes.
        let bad = [
            Line {
                n: p(1.0, 0.0),
                b: -1.0,
                peer: 1,
            },
            Line {
                n: p(-1.0, 0.0),
                b: -1.0,
                peer: 2,
            },
        ];
        assert_eq!(project(p(0.0, 0.0), &disks, &bad), None);
    }
}

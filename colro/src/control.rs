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

use crate::config::{ControllerCfg, Safety, UavCfg};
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
    let me = swarm[i];
    let mut a =
        f.k_centroid * (centroid - me.position) + f.k_velocity * (centroid_velocity - me.velocity);
    // Beyond both the spread and the collision distance an unlinked peer
    // exerts no force (both terms are exactly zero there), so it is skipped
    // before the square root: in a large swarm most pairs are that far
    // apart, and this loop is most of a planner's roll-out at n = 64. The
    // margin keeps the skip strictly inside the zero region despite
    // rounding, so the result is the same as the full sum.
    let reach = f.spread_distance.max(2.0 * f.d_safe) * (1.0 + 1e-9);
    let reach2 = reach * reach;
    for (j, other) in swarm.iter().enumerate() {
        if j == i {
            continue;
        }
        let d = other.position - me.position;
        let is_linked = linked(j);
        if !is_linked && d.norm_squared() > reach2 {
            continue;
        }
        let dist = d.norm();
        let dir = if dist > 1e-3 {
            d / dist
        } else {
            // Coincident: a fixed direction by id order, opposite for the pair.
            let ang = (i.min(j) * 7 + i.max(j) * 13) as f64;
            let u = Vec2::new(ang.cos(), ang.sin());
            if i < j { u } else { -u }
        };
        if is_linked {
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

/// Integrate one UAV over `dt` under command `a` (no safety layer).
pub fn integrate(f: &Field, s: UavState, a: Vec2, dt: f64) -> UavState {
    let velocity = clamp_norm(s.velocity + a * dt, f.v_max);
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
/// was missing (their states are dead-reckoned; they take no share).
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
    let want = desired(f, swarm, i, centroid, centroid_velocity, linked, dt);
    let (velocity, report) = match f.safety {
        Safety::Off => (want, safety::Report::default()),
        Safety::Barrier => SHARED.with_borrow_mut(|shared| {
            prepare(f, shared, swarm, silent & !(1 << i), dt);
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
/// toward the same centroid (the planner's prediction). `linked(i, j)` is the
/// planned graph. Writes into `out` (no allocation).
pub fn step_swarm(
    f: &Field,
    swarm: &[UavState],
    centroid: Vec2,
    centroid_velocity: Vec2,
    linked: impl Fn(usize, usize) -> bool,
    dt: f64,
    out: &mut [UavState],
) {
    step_swarm_each(f, swarm, |_| (centroid, centroid_velocity), linked, dt, out);
}

/// [`step_swarm`] with a centroid and centroid velocity per UAV
/// (`centroid(i)`): several targets, where each peer flies toward the
/// centroid of its own cluster. The safety layer's shared part is computed
/// once for the step, as every UAV would compute it.
pub fn step_swarm_each(
    f: &Field,
    swarm: &[UavState],
    centroid: impl Fn(usize) -> (Vec2, Vec2),
    linked: impl Fn(usize, usize) -> bool,
    dt: f64,
    out: &mut [UavState],
) {
    let mut each = |shared: Option<&safety::Shared>| {
        for (i, o) in out.iter_mut().enumerate().take(swarm.len()) {
            let (c, v) = centroid(i);
            let want = desired(f, swarm, i, c, v, |j| linked(i, j), dt);
            let velocity = match shared {
                None => want,
                Some(s) => s.filter(&f.limits(dt), i, swarm[i].velocity, want).0,
            };
            *o = advance(swarm[i], velocity, dt);
        }
    };
    match f.safety {
        Safety::Off => each(None),
        Safety::Barrier => SHARED.with_borrow_mut(|shared| {
            prepare(f, shared, swarm, 0, dt);
            each(Some(shared));
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
                |_, _| false,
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

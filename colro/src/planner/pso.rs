//! `pso`, the paper's hybrid particle swarm (section II-C, eqs. 16–19): a
//! continuous PSO for the centroids and a binary PSO for the links, one
//! swarm, one objective (eq. 4).
//!
//! Dimensions of a particle (horizon H, k available peers):
//! * continuous, 2H: the centroid offsets C_t − (predicted target), x and y
//!   per step, inside the disk of radius `max_offset` that `dp` also uses;
//! * binary, k·H: bit (t, j) requests the link with available peer j at
//!   step t. Peers outside `problem.available` are no dimension at all, and
//!   under a fixed [`LinkPolicy`] there are no binary dimensions.
//!
//! Per iteration and dimension e of particle i (eq. 16):
//! `v ← w·v + c1·r1·(p_i − x) + c2·r2·(g − x)`, r1, r2 ~ U[0, 1) per
//! dimension, clamped to ±vmax; continuous positions move by eq. 17,
//! `x ← x + v` (then projected onto the disk; the velocity of a projected
//! step is zeroed, an absorbing wall, so a particle does not keep pushing
//! against the bound); binary positions are redrawn by the sigmoid rule
//! (eqs. 18–19): `x ← 1 if R < 1/(1 + e^(−v)) else 0`, R ~ U[0, 1).
//! The personal bests p_i and the global best g follow step 2 of the paper:
//! a particle's best changes only on a strict improvement; g is the best of
//! the p_i, updated once per iteration after all particles moved
//! (synchronous, gbest topology).
//!
//! Budget: `iterations` generations of `particles` evaluations, the first
//! being the initial swarm — `particles · iterations` evaluations, plus two
//! at the end: the global best's centroids with every link on and with
//! every link off, so that PSO, like `dp`, is never worse than a constant
//! link policy at its own centroids. Every draw comes from the planner
//! stream passed to `plan`, in a fixed order, so a seed fixes the plan.
//!
//! Initialization (the paper only says "positions and velocities"): offsets
//! uniform in the disk, bits fair coins, velocities uniform in ±vmax. Particle
//! 0 starts at the warm start (the previous plan, shifted), as `dp` does: the
//! comparison is then about the search, not about who remembers the last
//! decision.

use crate::config::{MAX_HORIZON, PsoCfg};
use crate::linalg::Vec2;
use crate::nbo::{Eval, Plan, Problem};
use crate::rng::{Stream, uniform01};

use super::dp::clamp_offset;
use super::exhaustive::peer_list;
use super::{LinkPolicy, Planner, Solution};

/// Eq. 16 for one dimension: the new velocity from the old one `v`, the
/// position `x`, the particle's best `p`, the swarm's best `g` and the
/// uniform draws `r1`, `r2`.
#[allow(clippy::too_many_arguments)]
pub fn velocity(w: f64, c1: f64, c2: f64, v: f64, x: f64, p: f64, g: f64, r1: f64, r2: f64) -> f64 {
    w * v + c1 * r1 * (p - x) + c2 * r2 * (g - x)
}

/// The velocity clamp to `[−vmax, vmax]`.
pub fn clamp_velocity(v: f64, vmax: f64) -> f64 {
    v.clamp(-vmax, vmax)
}

/// Eq. 17: a continuous position moves by its velocity.
pub fn position(x: f64, v: f64) -> f64 {
    x + v
}

/// Eq. 18: the probability that a binary dimension is 1.
pub fn sigmoid(v: f64) -> f64 {
    1.0 / (1.0 + (-v).exp())
}

/// Eq. 19: the new bit, given the uniform draw `r`.
pub fn bit(v: f64, r: f64) -> bool {
    r < sigmoid(v)
}

/// The hybrid PSO (see module docs). The scratch vectors are kept between
/// decisions so that a decision allocates nothing once warmed up.
#[derive(Clone, Debug)]
pub struct Pso {
    pub inertia: f64,
    pub c1: f64,
    pub c2: f64,
    pub particles: usize,
    pub iterations: usize,
    /// Clamp of the continuous velocities, m per iteration.
    pub vmax: f64,
    /// Clamp of the binary velocities.
    pub vmax_binary: f64,
    pub max_offset: f64,
    /// Particle 0 starts at the warm start (module docs); if false every
    /// particle starts at random.
    pub warm_start: bool,
    swarm: Vec<Particle>,
    /// Binary velocities, `particles × (k·H)`, row per particle.
    bin_v: Vec<f64>,
}

#[derive(Clone, Copy, Debug)]
struct Particle {
    x: Plan,
    v: [Vec2; MAX_HORIZON],
    best: Plan,
    best_e: Eval,
}

impl Pso {
    /// The solver of `[planner.pso]`, its centroids inside `max_offset`
    /// (`planner.max-offset`, which every solver shares).
    pub fn from_cfg(cfg: &PsoCfg, max_offset: f64) -> Self {
        Pso {
            inertia: cfg.inertia,
            c1: cfg.c1,
            c2: cfg.c2,
            particles: cfg.particles.max(1),
            iterations: cfg.iterations.max(1),
            vmax: cfg.vmax,
            vmax_binary: cfg.vmax_binary,
            max_offset,
            warm_start: cfg.warm_start,
            swarm: Vec::new(),
            bin_v: Vec::new(),
        }
    }

    fn uniform(rng: &mut Stream, half_width: f64) -> f64 {
        (2.0 * uniform01(rng) - 1.0) * half_width
    }
}

impl Planner for Pso {
    fn name(&self) -> &'static str {
        "pso"
    }

    fn plan(
        &mut self,
        prob: &Problem,
        policy: LinkPolicy,
        rng: &mut Stream,
        warm: Option<&Plan>,
    ) -> Solution {
        let h = prob.horizon;
        let fixed = policy.fixed_mask(prob.available);
        let (peer_buf, k_all) = peer_list(prob.available);
        // Under a fixed policy the links are no search dimension.
        let k = if fixed.is_some() { 0 } else { k_all };
        let peers = &peer_buf[..k];
        let db = k * h;
        let (w, c1, c2) = (self.inertia, self.c1, self.c2);
        let mut evals = 0u64;

        // Step 1: the initial swarm.
        let start = {
            let mut s = warm.copied().unwrap_or_else(Plan::empty);
            for t in 0..MAX_HORIZON {
                s.links[t] &= prob.available;
                s.offsets[t] = if t < h {
                    clamp_offset(s.offsets[t], self.max_offset)
                } else {
                    Vec2::zeros()
                };
            }
            match fixed {
                Some(mask) => s.with_links(h, mask),
                None => s,
            }
        };
        self.swarm.clear();
        self.bin_v.clear();
        self.bin_v.resize(self.particles * db, 0.0);
        for i in 0..self.particles {
            let mut x = start;
            if i > 0 || !self.warm_start {
                for t in 0..h {
                    // Uniform in the disk: radius ∝ √u.
                    let rad = self.max_offset * uniform01(rng).sqrt();
                    let ang = std::f64::consts::TAU * uniform01(rng);
                    x.offsets[t] = Vec2::new(ang.cos(), ang.sin()) * rad;
                }
                if fixed.is_none() {
                    for t in 0..h {
                        let mut mask = 0u64;
                        for &j in peers {
                            if uniform01(rng) < 0.5 {
                                mask |= 1 << j;
                            }
                        }
                        x.links[t] = mask;
                    }
                }
            }
            let mut v = [Vec2::zeros(); MAX_HORIZON];
            for vt in v.iter_mut().take(h) {
                *vt = Vec2::new(Self::uniform(rng, self.vmax), Self::uniform(rng, self.vmax));
            }
            for vb in &mut self.bin_v[i * db..(i + 1) * db] {
                *vb = Self::uniform(rng, self.vmax_binary);
            }
            let e = prob.evaluate(&x);
            evals += 1;
            self.swarm.push(Particle {
                x,
                v,
                best: x,
                best_e: e,
            });
        }
        let best_of = |swarm: &[Particle]| {
            let mut g = 0;
            for (i, p) in swarm.iter().enumerate() {
                if p.best_e.objective < swarm[g].best_e.objective {
                    g = i;
                }
            }
            (swarm[g].best, swarm[g].best_e)
        };
        let (mut g, mut g_e) = best_of(&self.swarm);

        // Steps 2–4: move, evaluate, update the bests, until the budget ends.
        for _ in 1..self.iterations {
            for i in 0..self.particles {
                let pt = &mut self.swarm[i];
                for t in 0..h {
                    for a in 0..2 {
                        let (r1, r2) = (uniform01(rng), uniform01(rng));
                        let x = pt.x.offsets[t][a];
                        let v = velocity(
                            w,
                            c1,
                            c2,
                            pt.v[t][a],
                            x,
                            pt.best.offsets[t][a],
                            g.offsets[t][a],
                            r1,
                            r2,
                        );
                        let v = clamp_velocity(v, self.vmax);
                        pt.v[t][a] = v;
                        pt.x.offsets[t][a] = position(x, v);
                    }
                    let inside = clamp_offset(pt.x.offsets[t], self.max_offset);
                    if inside != pt.x.offsets[t] {
                        pt.x.offsets[t] = inside;
                        pt.v[t] = Vec2::zeros();
                    }
                }
                let vb = &mut self.bin_v[i * db..(i + 1) * db];
                for t in 0..h {
                    let mut mask = 0u64;
                    for (b, &j) in peers.iter().enumerate() {
                        let bit_of = |links: &[u64; MAX_HORIZON]| (links[t] >> j & 1) as f64;
                        let (r1, r2, rr) = (uniform01(rng), uniform01(rng), uniform01(rng));
                        let d = t * k + b;
                        let v = velocity(
                            w,
                            c1,
                            c2,
                            vb[d],
                            bit_of(&pt.x.links),
                            bit_of(&pt.best.links),
                            bit_of(&g.links),
                            r1,
                            r2,
                        );
                        let v = clamp_velocity(v, self.vmax_binary);
                        vb[d] = v;
                        if bit(v, rr) {
                            mask |= 1 << j;
                        }
                    }
                    if fixed.is_none() {
                        pt.x.links[t] = mask;
                    }
                }
                let e = prob.evaluate(&pt.x);
                evals += 1;
                if e.objective < pt.best_e.objective {
                    pt.best = pt.x;
                    pt.best_e = e;
                }
            }
            (g, g_e) = best_of(&self.swarm);
        }

        // The constant link policies at the best centroids (module docs).
        if fixed.is_none() {
            for mask in [0, prob.available] {
                let cand = g.with_links(h, mask);
                let e = prob.evaluate(&cand);
                evals += 1;
                if e.objective < g_e.objective {
                    (g, g_e) = (cand, e);
                }
            }
        }
        Solution {
            plan: g,
            eval: g_e,
            evaluations: evals,
            cut: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nbo::tests::three_uav_problem;
    use crate::planner::exhaustive::instance;
    use crate::rng::stream;

    /// A swarm of 12 at the launch file's other defaults.
    fn pso(iterations: usize) -> Pso {
        let cfg = PsoCfg {
            particles: 12,
            iterations,
            ..PsoCfg::default()
        };
        Pso::from_cfg(&cfg, 150.0)
    }

    #[test]
    fn eq16_velocity_by_hand() {
        // w = 0.5, c1 = 2, c2 = 1, v = 3, x = 1, p = 4, g = −2, r1 = 0.25,
        // r2 = 0.5: 0.5·3 + 2·0.25·(4 − 1) + 1·0.5·(−2 − 1)
        //         = 1.5 + 1.5 − 1.5 = 1.5.
        let v = velocity(0.5, 2.0, 1.0, 3.0, 1.0, 4.0, -2.0, 0.25, 0.5);
        assert!((v - 1.5).abs() < 1e-15, "{v}");
        // At the bests (x = p = g) only the inertia term is left.
        assert_eq!(velocity(0.7, 1.5, 1.5, -2.0, 5.0, 5.0, 5.0, 0.9, 0.1), -1.4);
        assert_eq!(clamp_velocity(80.0, 75.0), 75.0);
        assert_eq!(clamp_velocity(-80.0, 75.0), -75.0);
        assert_eq!(clamp_velocity(10.0, 75.0), 10.0);
    }

    #[test]
    fn eq17_position_by_hand() {
        assert_eq!(position(10.0, -2.5), 7.5);
    }

    #[test]
    fn eq18_19_sigmoid_rule_by_hand() {
        // Sig(0) = 1/2; Sig(ln 3) = 1/(1 + 1/3) = 3/4; Sig(−ln 3) = 1/4.
        assert_eq!(sigmoid(0.0), 0.5);
        assert!((sigmoid(3f64.ln()) - 0.75).abs() < 1e-15);
        assert!((sigmoid(-(3f64.ln())) - 0.25).abs() < 1e-15);
        // x = 1 iff R < Sig(v).
        assert!(bit(3f64.ln(), 0.7));
        assert!(!bit(3f64.ln(), 0.8));
        assert!(!bit(0.0, 0.5), "R = Sig(v) gives 0: the rule is strict");
        assert!(bit(0.0, 0.49));
        // vmax = 4 keeps a bit's flip probability at least Sig(−4) ≈ 1.8 %.
        assert!((sigmoid(-4.0) - 0.017_986_209_962_091_56).abs() < 1e-15);
    }

    #[test]
    fn binary_update_of_one_dimension_by_hand() {
        // A bit at 0 whose personal and global bests are 1, v = 0, with
        // w = 0.7298, c1 = c2 = 1.49618, r1 = 0.2, r2 = 0.6:
        // v = 0 + 1.49618·0.2·1 + 1.49618·0.6·1 = 1.196944;
        // Sig(1.196944) = 0.76798…, so R = 0.7 gives 1 and R = 0.8 gives 0.
        let v = velocity(0.7298, 1.49618, 1.49618, 0.0, 0.0, 1.0, 1.0, 0.2, 0.6);
        assert!((v - 1.196944).abs() < 1e-12, "{v}");
        let s = sigmoid(v);
        assert!((s - 0.767_98).abs() < 1e-4, "{s}");
        assert!(bit(v, 0.7) && !bit(v, 0.8));
    }

    #[test]
    fn pso_is_no_worse_than_constant_link_policies() {
        for p in [0.01, 0.2, 0.9] {
            let prob = three_uav_problem(p);
            let sol = pso(6).plan(&prob, LinkPolicy::Free, &mut stream(1, "planner", 0), None);
            assert_eq!(
                sol.eval,
                prob.evaluate(&sol.plan),
                "reported objective is the plan's"
            );
            assert_eq!(sol.evaluations, 12 * 6 + 2);
            crate::planner::contract::assert_no_worse_than_constant_links(
                &prob,
                &sol,
                &format!("p {p}"),
            );
        }
    }

    #[test]
    fn same_seed_same_plan_other_seed_may_differ() {
        let prob = instance(5, 6, 2);
        let run = |seed| {
            pso(5).plan(
                &prob,
                LinkPolicy::Free,
                &mut stream(seed, "planner", 0),
                None,
            )
        };
        assert_eq!(run(3), run(3));
        let differs = (4..10).any(|s| run(s).plan != run(3).plan);
        assert!(differs, "the stream drives the search");
    }

    #[test]
    fn links_only_to_available_peers_and_offsets_bounded() {
        let mut prob = instance(5, 4, 1);
        prob.available = 0b10100;
        let sol = pso(5).plan(&prob, LinkPolicy::Free, &mut stream(2, "planner", 0), None);
        for t in 0..prob.horizon {
            assert_eq!(sol.plan.links[t] & !prob.available, 0);
            assert!(sol.plan.offsets[t].norm() <= 150.0 + 1e-9);
        }
    }

    #[test]
    fn fixed_policies_search_only_the_centroids() {
        let prob = instance(3, 6, 0);
        for (policy, mask) in [(LinkPolicy::AllOn, prob.available), (LinkPolicy::AllOff, 0)] {
            let sol = pso(4).plan(&prob, policy, &mut stream(1, "planner", 0), None);
            assert!(sol.plan.links[..6].iter().all(|&l| l == mask), "{policy:?}");
            assert_eq!(sol.evaluations, 12 * 4, "no constant-policy checks needed");
        }
    }

    #[test]
    fn without_warm_start_the_previous_plan_is_ignored() {
        // Two very different warm plans: particle 0 starts at each (so the
        // result depends on it) unless `warm_start` is off, when the
        // initial swarm is all random and the plan is the same.
        let prob = instance(3, 6, 1);
        let a = Plan::empty();
        let mut b = Plan::empty().with_links(6, prob.available);
        for t in 0..6 {
            b.offsets[t] = Vec2::new(140.0, -30.0);
        }
        let run = |warm_start: bool, warm: &Plan| {
            let mut p = pso(2);
            p.warm_start = warm_start;
            p.plan(
                &prob,
                LinkPolicy::Free,
                &mut stream(5, "planner", 0),
                Some(warm),
            )
        };
        assert_eq!(run(false, &a), run(false, &b));
        assert_ne!(run(true, &a).plan, run(true, &b).plan);
    }
}

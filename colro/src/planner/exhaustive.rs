//! `exhaustive`, the reference optimum of eq. 4 for small instances: every
//! link sequence G_0..G_{H−1} over the available peers — 2^(|available|·H)
//! of them — and, per sequence, the centroid offsets C_t refined by the same
//! pattern search `dp` uses, started from the nominal (zero) offsets and from
//! `dp`'s own plan. The binary part is therefore exact and the continuous part
//! a local optimum from two starts; because `dp`'s plan is one of the starts,
//! the result is never worse than `dp`'s, so the gap `dp − exhaustive` is ≥ 0
//! and measures what `dp`'s beam and link/centroid alternation miss.
//!
//! It refuses instances beyond [`MAX_BITS`] link bits (config validation
//! names `planner.solver`): the cost doubles with every bit, and in a running
//! agent it only makes sense for a few UAVs over a short horizon.
//!
//! [`instance`] builds the seeded planning problems on which the gaps and
//! the decision times are measured (`colro bench planner`, the benches, the
//! solver tests), so that every measurement speaks about the same problems.

use crate::config::{ControllerCfg, MAX_VIEW, UavCfg};
use crate::control::{Field, UavState};
use crate::filter;
use crate::linalg::{Cov, State, Vec2};
use crate::model::{ConstantAcceleration, TransitionModel};
use crate::nbo::{Plan, Problem, TargetBelief};
use crate::rng::{self, Stream, uniform01};
use crate::sensor::SensorModel;

use super::dp::{Dp, clamp_offset, pattern_search};
use super::{LinkPolicy, Planner, Solution};

/// Most link bits (|available| · H) the exhaustive solver accepts: 2^24
/// sequences is already hours of evaluation per decision.
pub const MAX_BITS: usize = 24;

/// Whether an instance with `peers` available peers and horizon `horizon`
/// is small enough to enumerate.
pub fn feasible(peers: usize, horizon: usize) -> bool {
    peers.saturating_mul(horizon) <= MAX_BITS
}

/// The exhaustive solver (see module docs).
#[derive(Clone, Debug)]
pub struct Exhaustive {
    /// The main solver; its plan seeds every sequence's centroid search.
    pub dp: Dp,
    /// First pattern-search step, m.
    pub centroid_step: f64,
    /// Pattern-search rounds per sequence and start.
    pub rounds: usize,
    pub max_offset: f64,
}

impl Exhaustive {
    /// Around `dp`: its plan seeds the search, and each sequence's centroid
    /// search starts at dp's first step, inside dp's offset bound, with
    /// three times dp's rounds, so that it runs down to centimetre steps
    /// and the reference's own centroid error is negligible.
    pub fn around(dp: Dp) -> Self {
        Exhaustive {
            centroid_step: dp.centroid_step,
            rounds: 3 * dp.centroid_rounds,
            max_offset: dp.max_offset,
            dp,
        }
    }
}

/// The available peers in increasing id order, and how many there are.
pub(crate) fn peer_list(available: u64) -> ([usize; MAX_VIEW], usize) {
    let mut out = [0usize; MAX_VIEW];
    let mut k = 0;
    let mut bits = available;
    while bits != 0 {
        out[k] = bits.trailing_zeros() as usize;
        bits &= bits - 1;
        k += 1;
    }
    (out, k)
}

/// The link sequence of enumeration index `code`: bit `t·k + b` of `code`
/// is the link with the b-th available peer at horizon step t.
fn links_of(code: u64, peers: &[usize], horizon: usize, plan: &mut Plan) {
    let k = peers.len();
    for t in 0..horizon {
        let mut mask = 0u64;
        for (b, &j) in peers.iter().enumerate() {
            if code >> (t * k + b) & 1 == 1 {
                mask |= 1 << j;
            }
        }
        plan.links[t] = mask;
    }
}

impl Planner for Exhaustive {
    fn name(&self) -> &'static str {
        "exhaustive"
    }

    fn plan(
        &mut self,
        prob: &Problem,
        policy: LinkPolicy,
        rng: &mut Stream,
        warm: Option<&Plan>,
    ) -> Solution {
        let h = prob.horizon;
        let (peers, k) = peer_list(prob.available);
        let peers = &peers[..k];
        let fixed = policy.fixed_mask(prob.available);
        assert!(
            fixed.is_some() || feasible(k, h),
            "exhaustive: {k} peers × horizon {h} = {} link bits exceeds {MAX_BITS} \
             (planner.solver = \"exhaustive\" is for small instances)",
            k * h
        );
        let seed = self.dp.plan(prob, policy, rng, warm);
        let mut evals = seed.evaluations;
        let mut best = seed;
        let zero = Plan::empty();
        let mut dp_offsets = seed.plan;
        for t in 0..h {
            dp_offsets.offsets[t] = clamp_offset(dp_offsets.offsets[t], self.max_offset);
        }
        let codes: u64 = if fixed.is_some() { 1 } else { 1 << (k * h) };
        for code in 0..codes {
            for (si, start) in [zero, dp_offsets].into_iter().enumerate() {
                if si == 1 && start.offsets[..h] == zero.offsets[..h] {
                    continue;
                }
                let mut cand = Plan {
                    links: [0; crate::config::MAX_HORIZON],
                    offsets: start.offsets,
                };
                match fixed {
                    Some(mask) => cand = cand.with_links(h, mask),
                    None => links_of(code, peers, h, &mut cand),
                }
                let e = prob.evaluate(&cand);
                evals += 1;
                let (p, e) = pattern_search(
                    prob,
                    cand,
                    e,
                    self.centroid_step,
                    self.rounds,
                    self.max_offset,
                    &mut evals,
                    &super::never,
                );
                if e.objective < best.eval.objective {
                    best = Solution {
                        plan: p,
                        eval: e,
                        evaluations: 0,
                        cut: false,
                    };
                }
            }
        }
        best.evaluations = evals;
        best
    }
}

/// Seeded planning instance `variant` with `n` UAVs and horizon `horizon`:
/// the paper's single-target setting (CA model, q = 1e-3, r0 = 50 m, link
/// cost 0.25 as in launch/single-3uav.toml), a target at the origin moving at
/// 15–25 m/s in a random direction, UAV 0 deciding, every UAV 100–500 m from
/// the target around it, flying after it, and every peer available. The
/// prior covariance is what a filter holds after 6–11 steps of fusing its
/// own fix and, at random, a peer's — a realistic mid-run belief rather than
/// a diffuse start. p cycles through 0.2, 0.1, 0.3, 0.5 with the variant, so
/// that the gap is measured at several trade-offs. The geometry depends on
/// (n, variant) only, not on the horizon.
pub fn instance(n: usize, horizon: usize, variant: u64) -> Problem {
    assert!((1..=MAX_VIEW).contains(&n), "instance: n = {n}");
    let mut r = rng::stream(variant, "instance", n as u64);
    let model = ConstantAcceleration { q: 1e-3 };
    let sensor = SensorModel {
        r0: 50.0,
        ..SensorModel::default()
    };
    let speed = 15.0 + 10.0 * uniform01(&mut r);
    let heading = std::f64::consts::TAU * uniform01(&mut r);
    let tv = Vec2::new(heading.cos(), heading.sin()) * speed;
    let swarm: Vec<UavState> = (0..n)
        .map(|i| {
            let ang = std::f64::consts::TAU * (i as f64 + 0.6 * uniform01(&mut r)) / n as f64;
            let rad = 100.0 + 400.0 * uniform01(&mut r);
            UavState {
                position: Vec2::new(ang.cos(), ang.sin()) * rad,
                velocity: tv * (0.6 + 0.4 * uniform01(&mut r)),
            }
        })
        .collect();
    let f = model.transition(1.0);
    let q = model.process_noise(1.0);
    let mut cov = Cov::from_diagonal(&State::from([2500.0, 2500.0, 900.0, 900.0, 1.0, 1.0]));
    let warmup = 6 + variant % 6;
    for _ in 0..warmup {
        cov = filter::predict_cov(&cov, &f, &q);
        for (j, s) in swarm.iter().enumerate() {
            if j == 0 || uniform01(&mut r) < 0.3 {
                cov = filter::update_cov(&cov, &sensor.covariance(s.position, Vec2::zeros()));
            }
        }
    }
    let mut mean = State::zeros();
    mean[2] = tv.x;
    mean[3] = tv.y;
    let all = crate::low_bits(n);
    Problem {
        me: 0,
        swarm,
        beliefs: vec![TargetBelief {
            mean,
            cov,
            weight: 1.0,
            steer: 1.0,
            fixes: true,
        }],
        f,
        q,
        sensor,
        field: Field::new(&ControllerCfg::default(), &UavCfg::default()),
        dt: 1.0,
        horizon,
        p: [0.2, 0.1, 0.3, 0.5][(variant % 4) as usize],
        link_cost: 0.25,
        link_cost_per_m: None,
        r_comm: 2000.0,
        available: all & !1,
        peer_plans: Vec::new(),
        peer_link_either: false,
        peer_pictures: Vec::new(),
        pull: u64::MAX,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    /// dp at its defaults (beam 8, 6 rounds from 40 m, offsets within
    /// 150 m), and 18 rounds per sequence.
    fn dp() -> Dp {
        Dp::from_cfg(&crate::config::DpCfg::default(), 150.0)
    }

    fn solver() -> Exhaustive {
        let x = Exhaustive::around(dp());
        assert_eq!((x.centroid_step, x.rounds, x.max_offset), (40.0, 18, 150.0));
        x
    }

    #[test]
    fn exhaustive_is_the_minimum_of_a_brute_force_listing() {
        // Every link sequence, evaluated at the nominal centroids and at the
        // exhaustive plan's own centroids, is no better than its result.
        for variant in 0..3 {
            let prob = instance(3, 2, variant);
            let sol = solver().plan(&prob, LinkPolicy::Free, &mut stream(1, "planner", 0), None);
            assert_eq!(
                sol.eval,
                prob.evaluate(&sol.plan),
                "reported objective is the plan's"
            );
            let (peers, k) = peer_list(prob.available);
            for code in 0..1u64 << (k * prob.horizon) {
                for base in [Plan::empty(), sol.plan] {
                    let mut p = base;
                    links_of(code, &peers[..k], prob.horizon, &mut p);
                    let e = prob.evaluate(&p);
                    assert!(
                        sol.eval.objective <= e.objective + 1e-9,
                        "variant {variant} code {code:b}: {} > {}",
                        sol.eval.objective,
                        e.objective
                    );
                }
            }
        }
    }

    #[test]
    fn exhaustive_is_never_worse_than_dp() {
        for variant in 0..3 {
            let prob = instance(3, 3, variant);
            let d = dp().plan(&prob, LinkPolicy::Free, &mut stream(1, "planner", 0), None);
            let x = solver().plan(&prob, LinkPolicy::Free, &mut stream(1, "planner", 0), None);
            assert!(x.eval.objective <= d.eval.objective + 1e-12);
            assert!(x.evaluations > d.evaluations);
        }
    }

    #[test]
    fn fixed_policies_search_only_the_centroids() {
        let prob = instance(3, 3, 1);
        for (policy, mask) in [(LinkPolicy::AllOn, prob.available), (LinkPolicy::AllOff, 0)] {
            let sol = solver().plan(&prob, policy, &mut stream(1, "planner", 0), None);
            assert!(sol.plan.links[..3].iter().all(|&l| l == mask));
        }
    }

    fn launch(uavs: usize) -> String {
        let mut t =
            String::from("[[targets]]\nid = 0\nposition = [0.0, 0.0]\nvelocity = [10.0, 0.0]\n");
        for i in 0..uavs {
            t += &format!("[[uavs]]\nid = {i}\nposition = [{}.0, -100.0]\n", 50 * i);
        }
        t
    }

    #[test]
    fn config_selects_the_solvers_and_refuses_large_exhaustive_instances() {
        use crate::settings::parse;
        for (name, want) in [("dp", "dp"), ("pso", "pso"), ("exhaustive", "exhaustive")] {
            let set = format!("planner.solver=\"{name}\"");
            let s = parse("t.toml", &launch(3), &[set]).unwrap();
            assert_eq!(super::super::from_config(&s.launch.planner).name(), want);
        }
        // 3 peers × H = 6 = 18 bits: allowed; 4 × 7 = 28: refused, naming the key.
        let ok = ["planner.solver=\"exhaustive\"".to_string()];
        assert!(parse("t.toml", &launch(4), &ok).is_ok());
        let big = [ok[0].clone(), "planner.horizon=7".into()];
        let e = parse("t.toml", &launch(5), &big).unwrap_err().to_string();
        assert!(e.contains("planner.solver") && e.contains("28 bits"), "{e}");
        // dp and pso have no such limit.
        assert!(parse("t.toml", &launch(5), &["planner.horizon=7".into()]).is_ok());
        let e = parse("t.toml", &launch(3), &["planner.solver=\"simplex\"".into()]).unwrap_err();
        assert!(e.to_string().contains("simplex"), "{e}");
        for (set, key) in [
            ("planner.pso.particles=0", "planner.pso.particles"),
            ("planner.pso.iterations=0", "planner.pso.iterations"),
            ("planner.pso.inertia=-1.0", "planner.pso.inertia"),
            ("planner.pso.vmax=0.0", "planner.pso.vmax"),
            ("planner.pso.vmax-binary=nan", "planner.pso.vmax-binary"),
        ] {
            let e = parse("t.toml", &launch(3), &[set.into()]).unwrap_err();
            assert!(e.to_string().contains(key), "{set}: {e}");
        }
    }

    #[test]
    fn instances_are_seeded_and_valid() {
        let a = instance(5, 6, 3);
        let b = instance(5, 6, 3);
        assert_eq!(a.swarm, b.swarm);
        assert_eq!(a.beliefs, b.beliefs);
        assert_ne!(instance(5, 6, 4).swarm, a.swarm);
        assert!(filter::is_spd(&a.beliefs[0].cov));
        assert_eq!(a.available, 0b11110);
        // The same geometry whatever the horizon.
        assert_eq!(instance(5, 3, 3).swarm, a.swarm);
        assert!(feasible(2, 12) && !feasible(2, 13));
    }
}

//! `fixed`: a plan that costs one evaluation to find — every centroid
//! offset zero (fly at the predicted targets' centroid, eq. 3's C with no
//! offset) and every available link on at every step of the horizon (or
//! the mode's fixed links). Not a solver of eq. 4: it is there to measure
//! everything but the planner (`colro bench step`), and as a floor for the
//! solvers to beat.

use super::{LinkPolicy, Planner, Solution};
use crate::nbo::{Plan, Problem};
use crate::rng::Stream;

pub struct Fixed;

impl Planner for Fixed {
    fn name(&self) -> &'static str {
        "fixed"
    }

    fn plan(
        &mut self,
        prob: &Problem,
        policy: LinkPolicy,
        _rng: &mut Stream,
        _warm: Option<&Plan>,
    ) -> Solution {
        let links = policy.fixed_mask(prob.available).unwrap_or(prob.available);
        let plan = Plan::empty().with_links(prob.horizon, links);
        Solution {
            plan,
            eval: prob.evaluate(&plan),
            evaluations: 1,
            cut: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::Vec2;
    use crate::planner::exhaustive::instance;

    #[test]
    fn the_fixed_plan_is_every_available_link_and_no_offset() {
        // 4 UAVs, horizon 3: the instance's own availability, whatever it
        // is, on at steps 0..3 and nothing after; all offsets zero.
        let mut prob = instance(4, 3, 7);
        prob.available = 0b1010;
        let mut rng = crate::rng::stream(1, "test", 0);
        let s = Fixed.plan(&prob, LinkPolicy::Free, &mut rng, None);
        assert_eq!(&s.plan.links[..4], &[0b1010, 0b1010, 0b1010, 0]);
        assert!(s.plan.offsets.iter().all(|o| *o == Vec2::zeros()));
        assert_eq!((s.evaluations, s.cut), (1, false));
        // A fixed policy's links win: no-comm has none.
        let off = Fixed.plan(&prob, LinkPolicy::AllOff, &mut rng, None);
        assert_eq!(off.plan.links[..3], [0, 0, 0]);
    }
}

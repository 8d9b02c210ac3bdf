//! The view: the UAVs one agent plans and flies among at a step, numbered
//! 0..m for the planner (`nbo::Problem`) and the safety layer, and the
//! translation of link sets and plans between that numbering and the ids.

use crate::config::{MAX_HORIZON, MAX_VIEW};
use crate::linalg::Vec2;
use crate::nbo::Plan;
use crate::set::AgentSet;

/// A plan by id, kept from one step to the next (the view may change):
/// each stage's links as a set of UAVs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct GlobalPlan {
    pub(crate) links: [AgentSet; MAX_HORIZON],
    pub(crate) offsets: [Vec2; MAX_HORIZON],
}

/// The UAVs an agent plans and flies among at a step: itself and every
/// peer it hears (lost ones as their failsafe flies them), in increasing id order. The
/// planner and the safety layer see this swarm, numbered 0..m, not the
/// whole one: peers beyond beacon range cost nothing, and no stale
/// picture of them can stand in a roll-out. With every peer
/// heard (the default) it is the whole swarm and the numbering is the
/// identity.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct View {
    /// The members' ids.
    pub(crate) ids: Vec<usize>,
}

impl View {
    pub(crate) fn without(n: usize, unheard: AgentSet) -> Self {
        View {
            ids: (0..n).filter(|&j| !unheard.contains(j)).collect(),
        }
    }

    /// [`Self::without`], but of at most [`MAX_VIEW`] members: agent `me`
    /// and the peers nearest it by `at` (their positions as it knows them;
    /// a tie to the lower id), in id order.
    pub(crate) fn nearest(
        n: usize,
        me: usize,
        unheard: AgentSet,
        at: impl Fn(usize) -> Vec2,
    ) -> Self {
        let mut v = Self::without(n, unheard);
        if v.ids.len() <= MAX_VIEW {
            return v;
        }
        let here = at(me);
        let mut peers: Vec<(f64, usize)> = v
            .ids
            .iter()
            .filter(|&&j| j != me)
            .map(|&j| ((at(j) - here).norm_squared(), j))
            .collect();
        peers.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        v.ids = peers[..MAX_VIEW - 1].iter().map(|&(_, j)| j).collect();
        v.ids.push(me);
        v.ids.sort_unstable();
        v
    }

    /// Where UAV `id` (a member) stands in the view.
    pub(crate) fn index(&self, id: usize) -> usize {
        self.ids.binary_search(&id).expect("a member")
    }

    /// A set of UAVs as a set of members (bit i: `ids[i]`); non-members
    /// drop out.
    pub(crate) fn local(&self, set: AgentSet) -> u64 {
        self.ids
            .iter()
            .enumerate()
            .fold(0, |m, (i, &j)| m | (set.contains(j) as u64) << i)
    }

    /// The inverse of [`Self::local`].
    pub(crate) fn global(&self, mask: u64) -> AgentSet {
        self.ids
            .iter()
            .enumerate()
            .filter(|&(i, _)| mask >> i & 1 == 1)
            .map(|(_, &j)| j)
            .collect()
    }

    /// A plan by id as a plan of the members (links with non-members
    /// drop out).
    pub(crate) fn plan_local(&self, plan: &GlobalPlan) -> Plan {
        Plan {
            links: plan.links.map(|l| self.local(l)),
            offsets: plan.offsets,
        }
    }

    pub(crate) fn plan_global(&self, plan: &Plan) -> GlobalPlan {
        GlobalPlan {
            links: plan.links.map(|l| self.global(l)),
            offsets: plan.offsets,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_view_numbers_its_members_in_id_order() {
        // Five UAVs, 1 and 3 unheard: members 0, 2, 4 are 0, 1, 2.
        let set = AgentSet::from_bits;
        let v = View::without(5, set(0b01010));
        assert_eq!(v.ids, vec![0, 2, 4]);
        assert_eq!(v.index(4), 2);
        assert_eq!(v.local(set(0b11111)), 0b111);
        assert_eq!(v.local(set(0b01010)), 0);
        assert_eq!(v.local(set(0b10001)), 0b101);
        assert_eq!(v.global(0b110), set(0b10100));
        assert_eq!(v.global(v.local(set(0b10100))), set(0b10100));
        // Nobody unheard: the identity.
        let all = View::without(3, AgentSet::EMPTY);
        assert_eq!(all.local(set(0b101)), 0b101);
        assert_eq!(all.global(0b011), set(0b011));
    }

    #[test]
    fn a_view_of_a_larger_swarm_holds_the_nearest_peers() {
        // 70 UAVs on a line, UAV j at x = 10 j m: UAV 0's nearest 63 are
        // 1..=63; UAV 69's are 6..=68; UAV 35's are the 31 on each side
        // (up to 310 m) and one of 3 and 67 (320 m each): the tie goes to
        // the lower id, so 3..=66. With 64 members or fewer, all are in.
        let at = |j: usize| Vec2::new(10.0 * j as f64, 0.0);
        let ids = |v: View| v.ids;
        assert_eq!(
            ids(View::nearest(70, 0, AgentSet::EMPTY, at)),
            (0..64).collect::<Vec<_>>()
        );
        assert_eq!(
            ids(View::nearest(70, 69, AgentSet::EMPTY, at)),
            (6..70).collect::<Vec<_>>()
        );
        assert_eq!(
            ids(View::nearest(70, 35, AgentSet::EMPTY, at)),
            (3..67).collect::<Vec<_>>()
        );
        // Six unheard: 64 members left, the whole view.
        let unheard: AgentSet = (64..70).collect();
        assert_eq!(
            ids(View::nearest(70, 69, unheard.without(69).with(63), at)).len(),
            64
        );
        assert_eq!(
            View::nearest(64, 5, AgentSet::EMPTY, at),
            View::without(64, AgentSet::EMPTY)
        );
    }
}

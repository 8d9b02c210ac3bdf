//! The view: the UAVs one agent plans and flies among at a step, numbered
//! 0..m for the planner (`nbo::Problem`) and the safety layer, and the
//! translation of link sets and plans between that numbering and the ids.

use crate::nbo::Plan;
use crate::set::AgentSet;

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

    /// A plan by id (its links' bit j for UAV j, as [`AgentSet::bits`])
    /// as a plan of the members.
    pub(crate) fn plan_local(&self, plan: &Plan) -> Plan {
        let mut p = *plan;
        for l in &mut p.links {
            *l = self.local(AgentSet::from_bits(*l));
        }
        p
    }

    pub(crate) fn plan_global(&self, plan: &Plan) -> Plan {
        let mut p = *plan;
        for l in &mut p.links {
            *l = self.global(*l).bits();
        }
        p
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
}

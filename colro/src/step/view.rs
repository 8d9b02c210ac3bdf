//! The view: the UAVs one agent plans and flies among at a step, numbered
//! 0..m for the planner (`nbo::Problem`) and the safety layer, and the
//! translation of link sets and plans between that numbering and the ids.

use crate::nbo::Plan;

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
    pub(crate) fn without(n: usize, unheard: u64) -> Self {
        View {
            ids: (0..n).filter(|&j| unheard >> j & 1 == 0).collect(),
        }
    }

    /// Where UAV `id` (a member) stands in the view.
    pub(crate) fn index(&self, id: usize) -> usize {
        self.ids.binary_search(&id).expect("a member")
    }

    /// A set of UAVs by id (bit j) as a set of members (bit i: `ids[i]`);
    /// non-members drop out.
    pub(crate) fn local(&self, mask: u64) -> u64 {
        self.ids
            .iter()
            .enumerate()
            .fold(0, |m, (i, &j)| m | (mask >> j & 1) << i)
    }

    /// The inverse of [`Self::local`].
    pub(crate) fn global(&self, mask: u64) -> u64 {
        self.ids
            .iter()
            .enumerate()
            .fold(0, |m, (i, &j)| m | (mask >> i & 1) << j)
    }

    pub(crate) fn plan_local(&self, plan: &Plan) -> Plan {
        let mut p = *plan;
        for l in &mut p.links {
            *l = self.local(*l);
        }
        p
    }

    pub(crate) fn plan_global(&self, plan: &Plan) -> Plan {
        let mut p = *plan;
        for l in &mut p.links {
            *l = self.global(*l);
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
        let v = View::without(5, 0b01010);
        assert_eq!(v.ids, vec![0, 2, 4]);
        assert_eq!(v.index(4), 2);
        assert_eq!(v.local(0b11111), 0b111);
        assert_eq!(v.local(0b01010), 0);
        assert_eq!(v.local(0b10001), 0b101);
        assert_eq!(v.global(0b110), 0b10100);
        assert_eq!(v.global(v.local(0b10100)), 0b10100);
        // Nobody unheard: the identity.
        let all = View::without(3, 0);
        assert_eq!((all.local(0b101), all.global(0b011)), (0b101, 0b011));
    }
}

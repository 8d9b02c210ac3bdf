//! [`AgentSet`]: a set of UAV ids, the type every set of agents that
//! crosses a module or process boundary has (links requested, beacons
//! heard, agents alive, peers a track is owed to).
//!
//! Inside the planner, the safety layer and the field (`nbo`, `planner`,
//! `safety`, `control`, `near`), sets of the *view's* members (numbered
//! 0..m at a step, `step::view`) stay plain `u64` masks: their loops are
//! the hot ones, and a view never holds more than
//! [`crate::config::MAX_AGENTS`] members. Sets of targets and clusters
//! are `u64` masks too (bit l for target l).

use std::fmt;
use std::ops::{BitAnd, BitAndAssign, BitOr, BitOrAssign, Sub, SubAssign};

use crate::config::MAX_AGENTS;

/// A set of UAV ids, each below [`MAX_AGENTS`]. Ids outside that range
/// are never members: [`AgentSet::contains`] says no, and inserting one
/// is a bug the debug build catches.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct AgentSet(u64);

impl AgentSet {
    /// No UAV.
    pub const EMPTY: AgentSet = AgentSet(0);

    /// The ids `0..n`: a swarm of n.
    pub fn first(n: usize) -> Self {
        debug_assert!(n <= MAX_AGENTS);
        AgentSet(if n >= 64 { u64::MAX } else { (1u64 << n) - 1 })
    }

    /// The set of one id.
    pub fn one(i: usize) -> Self {
        debug_assert!(i < MAX_AGENTS);
        AgentSet(1 << i)
    }

    /// The set a wire message carries: bit j for UAV j.
    pub const fn from_bits(bits: u64) -> Self {
        AgentSet(bits)
    }

    /// The wire's form of the set: bit j for UAV j.
    pub const fn bits(self) -> u64 {
        self.0
    }

    pub fn contains(self, i: usize) -> bool {
        i < 64 && self.0 >> i & 1 == 1
    }

    pub fn insert(&mut self, i: usize) {
        *self = self.with(i);
    }

    pub fn remove(&mut self, i: usize) {
        *self = self.without(i);
    }

    /// This set and `i`.
    pub fn with(self, i: usize) -> Self {
        self | AgentSet::one(i)
    }

    /// This set but `i`.
    pub fn without(self, i: usize) -> Self {
        if i < 64 {
            AgentSet(self.0 & !(1 << i))
        } else {
            self
        }
    }

    /// The members below `i`.
    pub fn below(self, i: usize) -> Self {
        self & AgentSet::first(i.min(64))
    }

    /// The members above `i`.
    pub fn above(self, i: usize) -> Self {
        self - AgentSet::first((i + 1).min(64))
    }

    pub fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Whether every member of this set is one of `other`.
    pub fn is_subset(self, other: AgentSet) -> bool {
        self.0 & !other.0 == 0
    }

    /// The members in increasing order.
    pub fn iter(self) -> Iter {
        Iter(self.0)
    }
}

/// The members of an [`AgentSet`] in increasing order.
#[derive(Clone, Debug)]
pub struct Iter(u64);

impl Iterator for Iter {
    type Item = usize;
    fn next(&mut self) -> Option<usize> {
        (self.0 != 0).then(|| {
            let j = self.0.trailing_zeros() as usize;
            self.0 &= self.0 - 1;
            j
        })
    }
    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = self.0.count_ones() as usize;
        (n, Some(n))
    }
}

impl ExactSizeIterator for Iter {}

impl IntoIterator for AgentSet {
    type Item = usize;
    type IntoIter = Iter;
    fn into_iter(self) -> Iter {
        self.iter()
    }
}

impl FromIterator<usize> for AgentSet {
    fn from_iter<I: IntoIterator<Item = usize>>(ids: I) -> Self {
        ids.into_iter().fold(AgentSet::EMPTY, AgentSet::with)
    }
}

impl BitOr for AgentSet {
    type Output = AgentSet;
    /// The union.
    fn bitor(self, o: AgentSet) -> AgentSet {
        AgentSet(self.0 | o.0)
    }
}

impl BitAnd for AgentSet {
    type Output = AgentSet;
    /// The intersection.
    fn bitand(self, o: AgentSet) -> AgentSet {
        AgentSet(self.0 & o.0)
    }
}

impl Sub for AgentSet {
    type Output = AgentSet;
    /// The difference: the members of `self` not in `o`.
    fn sub(self, o: AgentSet) -> AgentSet {
        AgentSet(self.0 & !o.0)
    }
}

impl BitOrAssign for AgentSet {
    fn bitor_assign(&mut self, o: AgentSet) {
        *self = *self | o;
    }
}

impl BitAndAssign for AgentSet {
    fn bitand_assign(&mut self, o: AgentSet) {
        *self = *self & o;
    }
}

impl SubAssign for AgentSet {
    fn sub_assign(&mut self, o: AgentSet) {
        *self = *self - o;
    }
}

/// As a set literal: `{0, 2, 5}`.
impl fmt::Debug for AgentSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_set().entries(self.iter()).finish()
    }
}

/// As the ids, comma-separated (`0,2,5`; `-` for none), as the logs and
/// `--only` write them.
impl fmt::Display for AgentSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_empty() {
            return f.write_str("-");
        }
        for (n, i) in self.iter().enumerate() {
            if n > 0 {
                f.write_str(",")?;
            }
            write!(f, "{i}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream, uniform01};
    use std::collections::BTreeSet;

    #[test]
    fn sets_by_hand() {
        assert_eq!(AgentSet::first(3).bits(), 0b111);
        assert_eq!(AgentSet::first(0), AgentSet::EMPTY);
        assert_eq!(AgentSet::first(64).bits(), u64::MAX);
        assert_eq!(AgentSet::first(63).bits(), u64::MAX >> 1);
        let s: AgentSet = [5, 0, 2].into_iter().collect();
        assert_eq!(s.bits(), 0b100101);
        assert_eq!(format!("{s:?}"), "{0, 2, 5}");
        assert_eq!(s.to_string(), "0,2,5");
        assert_eq!(AgentSet::EMPTY.to_string(), "-");
        assert_eq!(s.below(2).bits(), 0b1);
        assert_eq!(s.above(2).bits(), 0b100000);
        assert_eq!(s.above(63), AgentSet::EMPTY);
        assert!(!s.contains(64) && !s.contains(1000));
    }

    /// The reference: `BTreeSet` under the same random operations.
    #[test]
    fn agrees_with_a_btreeset_on_random_operations() {
        let mut rng = stream(11, "agent-set-test", 0);
        let mut draw = |n: usize| (uniform01(&mut rng) * n as f64) as usize;
        for round in 0..200 {
            let (mut s, mut r) = (AgentSet::EMPTY, BTreeSet::new());
            let (mut t, mut u) = (AgentSet::EMPTY, BTreeSet::new());
            for _ in 0..40 {
                let i = draw(MAX_AGENTS);
                match draw(6) {
                    0 | 1 => {
                        s.insert(i);
                        r.insert(i);
                    }
                    2 => {
                        s.remove(i);
                        r.remove(&i);
                    }
                    3 => {
                        t.insert(i);
                        u.insert(i);
                    }
                    4 => {
                        s = s.below(i);
                        r.retain(|&j| j < i);
                    }
                    _ => {
                        s = s.above(i);
                        r.retain(|&j| j > i);
                    }
                }
                let ids = |x: AgentSet| x.iter().collect::<Vec<_>>();
                let list = |x: &BTreeSet<usize>| x.iter().copied().collect::<Vec<_>>();
                assert_eq!(ids(s), list(&r), "round {round}");
                assert_eq!(s.len(), r.len());
                assert_eq!(s.is_empty(), r.is_empty());
                assert_eq!(s.contains(i), r.contains(&i));
                assert_eq!(ids(s | t), list(&r.union(&u).copied().collect()));
                assert_eq!(ids(s & t), list(&r.intersection(&u).copied().collect()));
                assert_eq!(ids(s - t), list(&r.difference(&u).copied().collect()));
                assert_eq!(s.is_subset(t), r.is_subset(&u));
            }
        }
    }
}

//! [`AgentSet`]: a set of UAV ids, the type every set of agents that
//! crosses a module or process boundary has (links requested, beacons
//! heard, agents alive, peers a track is owed to): an [`IdSet`], a
//! fixed-capacity bitset of as many words as [`MAX_AGENTS`] needs, so the
//! limit is one constant.
//!
//! Inside the planner, the safety layer and the field (`nbo`, `planner`,
//! `safety`, `control`, `near`), sets of the *view's* members (numbered
//! 0..m at a step, `step::view`) stay plain `u64` masks: their loops are
//! the hot ones, and a view never holds more than
//! [`crate::config::MAX_VIEW`] members. Sets of targets and clusters
//! are `u64` masks too (bit l for target l).

use std::fmt;
use std::ops::{BitAnd, BitAndAssign, BitOr, BitOrAssign, Sub, SubAssign};

use crate::config::MAX_AGENTS;

/// The 64-bit words an [`AgentSet`] holds: enough for [`MAX_AGENTS`].
pub const AGENT_WORDS: usize = MAX_AGENTS.div_ceil(64);

/// A set of UAV ids, each below [`MAX_AGENTS`]: a fixed-capacity bitset,
/// `Copy`, with no allocation (it crosses every step many times).
pub type AgentSet = IdSet<AGENT_WORDS>;

/// A set of ids below `64 · W`, bit j of word j / 64 for id j. Ids
/// outside that range are never members: [`IdSet::contains`] says no, and
/// inserting one is a bug the debug build catches.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct IdSet<const W: usize>([u64; W]);

impl<const W: usize> Default for IdSet<W> {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl<const W: usize> IdSet<W> {
    /// No id.
    pub const EMPTY: Self = IdSet([0; W]);

    /// The most ids it can hold.
    pub const CAPACITY: usize = 64 * W;

    /// The ids `0..n`: a swarm of n.
    pub fn first(n: usize) -> Self {
        debug_assert!(n <= Self::CAPACITY);
        let mut s = Self::EMPTY;
        for (w, word) in s.0.iter_mut().enumerate() {
            let below = n.saturating_sub(64 * w).min(64);
            *word = if below == 64 {
                u64::MAX
            } else {
                (1u64 << below) - 1
            };
        }
        s
    }

    /// The set of one id.
    pub fn one(i: usize) -> Self {
        debug_assert!(i < Self::CAPACITY);
        let mut s = Self::EMPTY;
        if i < Self::CAPACITY {
            s.0[i / 64] = 1 << (i % 64);
        }
        s
    }

    /// The set as a wire message carries it: bit j % 64 of word j / 64
    /// for id j.
    pub const fn from_words(words: [u64; W]) -> Self {
        IdSet(words)
    }

    /// The inverse of [`IdSet::from_words`].
    pub const fn words(self) -> [u64; W] {
        self.0
    }

    /// The set of the ids below 64 whose bits are set: bit j for UAV j.
    pub const fn from_bits(bits: u64) -> Self {
        let mut s = Self::EMPTY;
        if W > 0 {
            s.0[0] = bits;
        }
        s
    }

    /// Its members below 64 as bits: bit j for UAV j (a plan's links, the
    /// tests' literals); the debug build catches a member above.
    pub fn bits(self) -> u64 {
        debug_assert!(self.0.iter().skip(1).all(|&w| w == 0));
        if W > 0 { self.0[0] } else { 0 }
    }

    pub fn contains(self, i: usize) -> bool {
        i < Self::CAPACITY && self.0[i / 64] >> (i % 64) & 1 == 1
    }

    pub fn insert(&mut self, i: usize) {
        *self = self.with(i);
    }

    pub fn remove(&mut self, i: usize) {
        *self = self.without(i);
    }

    /// This set and `i`.
    pub fn with(self, i: usize) -> Self {
        self | Self::one(i)
    }

    /// This set but `i`.
    pub fn without(mut self, i: usize) -> Self {
        if i < Self::CAPACITY {
            self.0[i / 64] &= !(1 << (i % 64));
        }
        self
    }

    /// The members below `i`.
    pub fn below(self, i: usize) -> Self {
        self & Self::first(i.min(Self::CAPACITY))
    }

    /// The members above `i`.
    pub fn above(self, i: usize) -> Self {
        self - Self::first((i + 1).min(Self::CAPACITY))
    }

    pub fn len(self) -> usize {
        self.0.iter().map(|w| w.count_ones() as usize).sum()
    }

    pub fn is_empty(self) -> bool {
        self.0.iter().all(|&w| w == 0)
    }

    /// Whether every member of this set is one of `other`.
    pub fn is_subset(self, other: Self) -> bool {
        self.0.iter().zip(&other.0).all(|(a, b)| a & !b == 0)
    }

    /// The members in increasing order.
    pub fn iter(self) -> Iter<W> {
        Iter {
            words: self.0,
            at: 0,
        }
    }

    fn zip(mut self, o: Self, f: impl Fn(u64, u64) -> u64) -> Self {
        for (a, b) in self.0.iter_mut().zip(o.0) {
            *a = f(*a, b);
        }
        self
    }
}

/// The members of an [`IdSet`] in increasing order.
#[derive(Clone, Debug)]
pub struct Iter<const W: usize> {
    words: [u64; W],
    /// The word the next member is looked for from.
    at: usize,
}

impl<const W: usize> Iterator for Iter<W> {
    type Item = usize;
    fn next(&mut self) -> Option<usize> {
        while self.at < W {
            let w = &mut self.words[self.at];
            if *w != 0 {
                let j = w.trailing_zeros() as usize;
                *w &= *w - 1;
                return Some(64 * self.at + j);
            }
            self.at += 1;
        }
        None
    }
    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = self.words[self.at.min(W)..]
            .iter()
            .map(|w| w.count_ones() as usize)
            .sum();
        (n, Some(n))
    }
}

impl<const W: usize> ExactSizeIterator for Iter<W> {}

impl<const W: usize> IntoIterator for IdSet<W> {
    type Item = usize;
    type IntoIter = Iter<W>;
    fn into_iter(self) -> Iter<W> {
        self.iter()
    }
}

impl<const W: usize> FromIterator<usize> for IdSet<W> {
    fn from_iter<I: IntoIterator<Item = usize>>(ids: I) -> Self {
        ids.into_iter().fold(Self::EMPTY, Self::with)
    }
}

impl<const W: usize> BitOr for IdSet<W> {
    type Output = Self;
    /// The union.
    fn bitor(self, o: Self) -> Self {
        self.zip(o, |a, b| a | b)
    }
}

impl<const W: usize> BitAnd for IdSet<W> {
    type Output = Self;
    /// The intersection.
    fn bitand(self, o: Self) -> Self {
        self.zip(o, |a, b| a & b)
    }
}

impl<const W: usize> Sub for IdSet<W> {
    type Output = Self;
    /// The difference: the members of `self` not in `o`.
    fn sub(self, o: Self) -> Self {
        self.zip(o, |a, b| a & !b)
    }
}

impl<const W: usize> BitOrAssign for IdSet<W> {
    fn bitor_assign(&mut self, o: Self) {
        *self = *self | o;
    }
}

impl<const W: usize> BitAndAssign for IdSet<W> {
    fn bitand_assign(&mut self, o: Self) {
        *self = *self & o;
    }
}

impl<const W: usize> SubAssign for IdSet<W> {
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}

/// As a set literal: `{0, 2, 5}`.
impl<const W: usize> fmt::Debug for IdSet<W> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_set().entries(self.iter()).finish()
    }
}

/// As the ids, comma-separated (`0,2,5`; `-` for none), as the logs and
/// `--only` write them.
impl<const W: usize> fmt::Display for IdSet<W> {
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

    #[test]
    fn sets_across_words_by_hand() {
        type S = IdSet<3>;
        assert_eq!(S::CAPACITY, 192);
        let s: S = [130, 5, 64, 63].into_iter().collect();
        assert_eq!(s.iter().collect::<Vec<_>>(), [5, 63, 64, 130]);
        assert_eq!(s.len(), 4);
        assert_eq!(s.iter().len(), 4);
        assert_eq!(s.to_string(), "5,63,64,130");
        assert!(s.contains(64) && !s.contains(65) && !s.contains(192));
        assert_eq!(s.below(64).to_string(), "5,63");
        assert_eq!(s.above(63).to_string(), "64,130");
        assert_eq!(s.above(191), S::EMPTY);
        assert_eq!(S::first(65).len(), 65);
        assert_eq!(S::first(65).above(63).to_string(), "64");
        assert_eq!(S::first(192).len(), 192);
        assert_eq!(S::first(128) - S::first(127), S::one(127));
        assert_eq!(s.without(64).without(1000).to_string(), "5,63,130");
        assert!(S::one(130).is_subset(s) && !S::one(131).is_subset(s));
    }

    /// The reference: `BTreeSet` under the same random operations, for the
    /// agents' set and for a set of 1024 ids.
    #[test]
    fn agrees_with_a_btreeset_on_random_operations() {
        random_against_btreeset::<AGENT_WORDS>(11);
        random_against_btreeset::<16>(12);
    }

    fn random_against_btreeset<const W: usize>(seed: u64) {
        let mut rng = stream(seed, "agent-set-test", 0);
        let mut draw = |n: usize| (uniform01(&mut rng) * n as f64) as usize;
        for round in 0..200 {
            let (mut s, mut r) = (IdSet::<W>::EMPTY, BTreeSet::new());
            let (mut t, mut u) = (IdSet::<W>::EMPTY, BTreeSet::new());
            for _ in 0..40 {
                let i = draw(IdSet::<W>::CAPACITY);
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
                let ids = |x: IdSet<W>| x.iter().collect::<Vec<_>>();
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

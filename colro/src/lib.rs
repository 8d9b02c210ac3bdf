//! colro — the pure core of the decentralized UAV-swarm tracker.
//!
//! Everything here is math and step logic: no IPC, no files, no clocks. The
//! `agent` and `target-sim` binaries and the orchestrator's in-process mode all
//! drive the same functions in [`step`], so both modes give identical traces.
//!
//! Paper: the COLRO preprint cited in docs/paper.md.
//! Equation numbers in module docs refer to it.

pub mod assign;
pub mod cluster;
pub mod config;
pub mod control;
pub mod filter;
pub mod fusion;
pub mod gospa;
pub mod inproc;
pub mod linalg;
pub mod metrics;
pub mod model;
pub mod nbo;
pub mod near;
pub mod network;
pub mod planner;
pub mod rng;
pub mod safety;
pub mod sensor;
pub mod set;
pub mod settings;
pub mod step;
pub mod trace;
pub mod tracker;

pub use set::AgentSet;

/// Bits `0..n` of a u64: the first n members of a view's mask (or
/// targets, clusters); sets of UAV ids are [`AgentSet`]s.
pub fn low_bits(n: usize) -> u64 {
    if n >= 64 { u64::MAX } else { (1u64 << n) - 1 }
}

#[cfg(test)]
mod tests {
    #[test]
    fn low_bits_by_hand() {
        assert_eq!(super::low_bits(0), 0);
        assert_eq!(super::low_bits(3), 0b111);
        assert_eq!(super::low_bits(63), u64::MAX >> 1);
        assert_eq!(super::low_bits(64), u64::MAX);
    }
}

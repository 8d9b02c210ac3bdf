//! The step logic of target-sim and of one agent (docs/protocol.md),
//! free of any transport. The `target-sim` and `agent` binaries move these
//! messages over iceoryx2; [`crate::inproc`] moves them in memory. Both call
//! exactly these functions in the same order, so one seed gives one trace.
//!
//! Step k of agent i, each stage a value the next consumes (`stages`):
//! 1. [`Agent::beacon`]: position at k, energy, links requested for k.
//! 2. [`Agent::begin`]: from every beacon of k, the active links at k
//!    ([`Linked`]).
//! 3. [`Linked::outgoing`]: the measurement share for each active link
//!    ([`Sent`]).
//! 4. [`Sent::fuse`]: predict to k, validate and fuse own + received
//!    ([`Fused`]).
//! 5. [`Fused::plan`]: solve eq. 4 for k+1..k+H (the caller times this;
//!    [`Planned`]).
//! 6. [`Planned::conclude`]: fly toward C*, write the record, report done.

//!
//! The messages are here; the two processes' logic is in `sim`
//! (target-sim) and `agent` (one UAV).

pub(crate) mod agent;
pub mod cells;
mod sim;
mod stages;
mod tracks;
mod view;

pub use agent::{Agent, ContentRules, LinkState, check_content};
pub use sim::{TargetSim, plausible_done};
pub use stages::{Fused, Linked, Planned, Sent};

use crate::config::Mode;
use crate::linalg::{Cov, Mat2, State, Vec2};
use crate::set::AgentSet;
use crate::settings::Settings;

/// The peers an agent may link with at the next step, from where it and
/// they are now (docs/protocol.md, "Neighbourhoods"): every peer in
/// centralized mode, whose links range does not limit; otherwise those
/// within `r_comm + 2·v_max·dt`. Two UAVs close in by at most `2·v_max·dt`
/// in one step, so a peer beyond that cannot be in range at the next step.
/// The agent binary opens its inbox publishers for these a step ahead.
pub fn neighbours(settings: &Settings, me: Vec2, peers: &[(usize, Vec2)]) -> AgentSet {
    let l = &settings.launch;
    let reach = (l.mode != Mode::Centralized).then_some(l.uav.r_comm + 2.0 * l.uav.v_max * l.dt);
    within(me, peers.iter().copied(), reach)
}

/// The `peers` within `range` of `me` (all of them with no range).
fn within(me: Vec2, peers: impl Iterator<Item = (usize, Vec2)>, range: Option<f64>) -> AgentSet {
    peers
        .filter(|(_, p)| range.is_none_or(|r| (p - me).norm() <= r))
        .map(|(j, _)| j)
        .collect()
}

/// The peers whose beacons UAV `i` hears at a step, every UAV being at
/// `positions` (docs/protocol.md, "Neighbourhoods"): every peer in
/// centralized mode (an ideal channel) or without `uav.r-beacon` (the
/// paper's assumption: every UAV knows every UAV's state); otherwise those
/// within `r-beacon` of UAV i. target-sim, which knows every position,
/// tells each agent this set in its measurement message, as a radio
/// channel would decide it: the agent waits for these beacons and no
/// other.
pub fn heard(settings: &Settings, i: usize, positions: &[Vec2]) -> AgentSet {
    let l = &settings.launch;
    let range = l.uav.r_beacon.filter(|_| l.mode != Mode::Centralized);
    let peers = positions
        .iter()
        .copied()
        .enumerate()
        .filter(|&(j, _)| j != i);
    within(positions[i], peers, range)
}

/// One detection: a position fix of a target, or with clutter a false one.
/// `target` is the id of the target it is of with `sensor.association =
/// "known"`, `None` with "unknown" (and for every false detection).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fix {
    pub target: Option<u32>,
    pub z: Vec2,
}

/// What target-sim sends UAV i at step k.
#[derive(Clone, Debug, PartialEq)]
pub struct Sense {
    pub k: u64,
    pub fixes: Vec<Fix>,
    /// The peers whose beacons UAV i hears at k ([`heard`]).
    pub heard: AgentSet,
}

/// What every UAV broadcasts at step k.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Beacon {
    pub sender: u32,
    pub k: u64,
    pub position: Vec2,
    pub velocity: Vec2,
    pub energy_left: f64,
    /// The peers it requests a link with for step k.
    pub requests: AgentSet,
    /// Several targets: bit l, target l is among those the sender follows
    /// from k on (its assignment A_i; 0 before its first, and with one
    /// target).
    pub targets: u64,
    /// The part of `targets` outside the sender's base cluster: followed
    /// only to keep those targets covered (docs/model.md, coverage).
    pub held: u64,
    /// Several targets: the centroid the sender flies toward after step
    /// k−1 (its C*_k) and that centroid's velocity — its announced plan,
    /// with which peers predict it (zero with one target).
    pub centroid: Vec2,
    pub centroid_velocity: Vec2,
    /// The sender's picture: per target id, the position trace of its
    /// estimate after its last step (m²; 0: none). With track fusion its
    /// peers plan and send tracks by it (docs/model.md, "Track fusion").
    pub picture: [f64; crate::config::MAX_TARGETS],
    /// The position of each of those estimates predicted to k (0 for
    /// none): with unknown
    /// association, peers match the targets it announces to their own
    /// tracks by them (docs/model.md, "Association").
    pub picture_at: [Vec2; crate::config::MAX_TARGETS],
}

/// One measurement inside a share: the sender's fix and the R it computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SharedFix {
    /// As [`Fix::target`].
    pub target: Option<u32>,
    pub z: Vec2,
    pub r: Mat2,
}

/// One target's track inside a share (`[fusion] mode = "tracks"`): the
/// sender's posterior of it after step `k` (the track's age at the
/// receiver is the share's step minus `k`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SharedTrack {
    pub target: u32,
    pub k: u64,
    pub mean: State,
    pub cov: Cov,
}

/// A measurement message over one active link: the sender's fixes of its
/// step, and with track fusion its tracks the receiver's picture lacks.
#[derive(Clone, Debug, PartialEq)]
pub struct Share {
    pub sender: u32,
    pub k: u64,
    pub fixes: Vec<SharedFix>,
    pub tracks: Vec<SharedTrack>,
}

/// The wire sizes the byte counters count: a measurement message, and
/// each track one carries.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WireSizes {
    pub share: u64,
    pub track: u64,
}

/// What an agent reports when step k is over: where it will be at k+1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Done {
    pub sender: u32,
    pub k: u64,
    pub position: Vec2,
    pub velocity: Vec2,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(sets: &[&str]) -> Settings {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        crate::settings::parse(
            "test.toml",
            include_str!("../../../launch/single-3uav.toml"),
            &sets,
        )
        .expect("valid")
    }

    #[test]
    fn neighbours_reach_r_comm_plus_two_steps_of_top_speed() {
        // r_comm 100 m, v_max 10 m/s, dt 1 s: reach 100 + 2·10·1 = 120 m.
        let s = settings(&["uav.r-comm=100", "uav.v-max=10", "dt=1"]);
        let me = Vec2::new(0.0, 0.0);
        let peers = [
            (1, Vec2::new(119.9, 0.0)),  // inside
            (2, Vec2::new(0.0, -120.1)), // just beyond
            (3, Vec2::new(72.0, 96.0)),  // 3-4-5: exactly 120 m, inside
            (5, Vec2::new(500.0, 0.0)),  // far
        ];
        assert_eq!(neighbours(&s, me, &peers).bits(), 0b1010);
    }

    #[test]
    fn beacons_are_heard_within_r_beacon() {
        // r-beacon 1000 m; UAV 0 at the origin.
        let s = settings(&["uav.r-beacon=1000", "uav.r-comm=500"]);
        let positions = [
            Vec2::new(0.0, 0.0),
            Vec2::new(999.9, 0.0),   // inside
            Vec2::new(600.0, 800.0), // 3-4-5: exactly 1000 m, inside
            Vec2::new(0.0, -1000.1), // just beyond
        ];
        assert_eq!(heard(&s, 0, &positions).bits(), 0b0110);
        // UAV 3 at (0, −1000.1) is 1000.1 m from UAV 0, √(999.9² +
        // 1000.1²) ≈ 1414.2 m from 1, √(600² + 1800.1²) ≈ 1897.5 m from 2.
        assert_eq!(heard(&s, 3, &positions).bits(), 0b0000);
        assert_eq!(heard(&s, 1, &positions).bits(), 0b0101); // 1 → 2: √(399.9² + 800²) ≈ 894.4 m
        // Without the key every peer is heard, however far; and in
        // centralized mode too.
        let far = [Vec2::zeros(), Vec2::new(1e7, 0.0), Vec2::new(0.0, 1e7)];
        assert_eq!(heard(&settings(&[]), 0, &far).bits(), 0b110);
        let central = settings(&[
            "uav.r-beacon=1000",
            "uav.r-comm=500",
            "mode=\"centralized\"",
        ]);
        assert_eq!(heard(&central, 2, &far).bits(), 0b011);
    }

    #[test]
    fn in_centralized_mode_every_peer_is_a_neighbour() {
        let s = settings(&["uav.r-comm=100", "mode=\"centralized\""]);
        let peers = [(1, Vec2::new(1e6, 0.0)), (2, Vec2::new(0.0, 5.0))];
        assert_eq!(neighbours(&s, Vec2::zeros(), &peers).bits(), 0b110);
    }
}

//! One step of an [`Agent`] as a value that must be begun and concluded:
//! [`Agent::begin`] takes the step's measurements and beacons and gives a
//! [`Linked`] step; each stage's method consumes it and gives the next,
//! down to [`Planned::conclude`], which gives the step's record and done.
//! The order of docs/protocol.md (links → outgoing → fuse → plan →
//! conclude) is the only one that compiles, and no other agent method can
//! run while a step is in flight (each stage holds the agent mutably).
//! The process drivers (`agent`, [`crate::inproc`]) drive only these.
//!
//! One step of a lone UAV, in the one order there is:
//!
//! ```
//! use colro_core::step::{Agent, TargetSim, WireSizes};
//! let launch = "[[targets]]\nid = 0\nposition = [0.0, 0.0]\nvelocity = [10.0, 0.0]\n\
//!               [[uavs]]\nid = 0\nposition = [-100.0, 0.0]\n";
//! let settings = colro_core::settings::parse("one.toml", launch, &[]).unwrap();
//! let sim = TargetSim::new(&settings, 1);
//! let mut agent = Agent::new(&settings, 0, 1);
//! let sense = sim.sense(0, &[agent.state().position]);
//! let step = agent.begin(0, sense, &[Some(agent.beacon(0))]);
//! let (step, shares) = step.outgoing();
//! assert!(shares.is_empty());
//! let (record, done) = step.fuse(&[]).plan().conclude(WireSizes::default());
//! assert_eq!((record.k, done.k), (0, 0));
//! ```
//!
//! Fusing before the shares went out does not compile:
//!
//! ```compile_fail
//! # use colro_core::step::{Agent, TargetSim};
//! # let launch = "[[targets]]\nid = 0\nposition = [0.0, 0.0]\nvelocity = [10.0, 0.0]\n\
//! #               [[uavs]]\nid = 0\nposition = [-100.0, 0.0]\n";
//! # let settings = colro_core::settings::parse("one.toml", launch, &[]).unwrap();
//! # let sim = TargetSim::new(&settings, 1);
//! # let mut agent = Agent::new(&settings, 0, 1);
//! # let sense = sim.sense(0, &[agent.state().position]);
//! let step = agent.begin(0, sense, &[None]);
//! let step = step.fuse(&[]);
//! ```
//!
//! nor does using the agent while its step is in flight:
//!
//! ```compile_fail
//! # use colro_core::step::{Agent, TargetSim};
//! # let launch = "[[targets]]\nid = 0\nposition = [0.0, 0.0]\nvelocity = [10.0, 0.0]\n\
//! #               [[uavs]]\nid = 0\nposition = [-100.0, 0.0]\n";
//! # let settings = colro_core::settings::parse("one.toml", launch, &[]).unwrap();
//! # let sim = TargetSim::new(&settings, 1);
//! # let mut agent = Agent::new(&settings, 0, 1);
//! # let sense = sim.sense(0, &[agent.state().position]);
//! let step = agent.begin(0, sense, &[None]);
//! let again = agent.begin(1, sim.sense(0, &[agent.state().position]), &[None]);
//! let (step, _) = step.outgoing();
//! ```

use super::agent::{Agent, LinkState};
use super::{Beacon, Done, Sense, Share, WireSizes};
use crate::set::AgentSet;
use crate::trace::{AgentRecord, Reason};

/// A step whose links are decided: its shares are next.
#[must_use = "a begun step goes on with `outgoing`"]
pub struct Linked<'a> {
    agent: &'a mut Agent,
    links: LinkState,
}

/// A step whose shares went out: the ones owed to it are fused next.
#[must_use = "a step goes on with `fuse`"]
pub struct Sent<'a> {
    agent: &'a mut Agent,
}

/// A step whose estimates are fused: its plan is next.
#[must_use = "a step goes on with `plan`"]
pub struct Fused<'a> {
    agent: &'a mut Agent,
}

/// A planned step: `conclude` flies it and writes its record.
#[must_use = "a step ends with `conclude`"]
pub struct Planned<'a> {
    agent: &'a mut Agent,
}

impl Agent {
    /// Steps 1–2 of step k: from our measurement message (`own`) and every
    /// beacon received for k (`beacons[j]` is j's, `None` if it did not
    /// arrive), the active links; the filter predicted to k.
    pub fn begin(&mut self, k: u64, own: Sense, beacons: &[Option<Beacon>]) -> Linked<'_> {
        let links = self.links(k, own, beacons);
        Linked { agent: self, links }
    }
}

impl<'a> Linked<'a> {
    /// What the step's beacons decided.
    pub fn links(&self) -> LinkState {
        self.links
    }

    /// Step 3: the share for each active link the link model lets through
    /// in time, paid for; then the step waits for its peers' shares.
    pub fn outgoing(self) -> (Sent<'a>, Vec<(usize, Share)>) {
        let shares = self.agent.outgoing();
        (Sent { agent: self.agent }, shares)
    }
}

impl<'a> Sent<'a> {
    /// The peers that owe us a share at this step.
    pub fn expected(&self) -> AgentSet {
        self.agent.expected()
    }

    /// Count a message the transport itself rejected (e.g. malformed).
    pub fn reject(&mut self, reason: Reason) {
        self.agent.reject(reason);
    }

    /// Step 4: fuse our own fixes and every valid share (each checked
    /// again; an invalid one is counted, never fused).
    pub fn fuse(self, shares: &[Share]) -> Fused<'a> {
        self.agent.fuse(shares);
        Fused { agent: self.agent }
    }
}

impl<'a> Fused<'a> {
    /// Step 5: solve eq. 4 within the solver's evaluation budget (the
    /// caller times this).
    pub fn plan(self) -> Planned<'a> {
        self.agent.plan();
        Planned { agent: self.agent }
    }

    /// [`Self::plan`], cut short once `stop` says so (a wall-clock
    /// deadline: the best plan found by then).
    pub fn plan_within(self, stop: &dyn Fn() -> bool) -> Planned<'a> {
        self.agent.plan_within(stop);
        Planned { agent: self.agent }
    }
}

impl Planned<'_> {
    /// Step 6: fly toward the planned centroid under the safety layer,
    /// write the step's record and report where the UAV will be at k+1.
    pub fn conclude(self, wire: WireSizes) -> (AgentRecord, Done) {
        self.agent.conclude(wire)
    }
}

//! What an agent has received but not yet used, and the transport-level
//! checks that keep hostile traffic out of it.
//!
//! Every subscriber is drained into the mailbox after each wake-up. A message
//! is dropped and counted (and so never fused) when:
//! * its payload does not decode (`malformed`);
//! * its publisher is not the agent it claims to be (`spoofed`): the
//!   iceoryx2 node that published it must be `agent-<sender>`;
//! * a share is not for the step being processed (`wrong_step`), or is a
//!   second one from its sender (`duplicate`), or its content cannot be
//!   fused (`non_finite`, `bad_covariance`, `unknown_target`) — so the inbox
//!   never holds more than one share per peer, whatever a flood sends;
//! * a beacon is older than the step being processed (dropped silently).
//!
//! Whether the sender has an active link is judged by
//! `colro::step::Agent::fuse`, which checks everything again.

use anyhow::Result;
use colro::linalg::Vec2;
use colro::step::{Beacon, Sense, Share, check_content};
use colro::trace::Reason;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use msgs::{BeaconMsg, Identities, SenseMsg, ShareMsg};

pub struct Ports {
    pub sense: Subscriber<ipc::Service, SenseMsg, ()>,
    pub beacon: Subscriber<ipc::Service, BeaconMsg, ()>,
    pub inbox: Subscriber<ipc::Service, ShareMsg, ()>,
}

pub struct Mailbox {
    id: u32,
    n: usize,
    targets: usize,
    ids: Identities,
    /// target-sim's messages: the fixes, and the position and velocity it
    /// knows for us.
    pub senses: Vec<(Sense, Vec2, Vec2)>,
    pub beacons: Vec<Beacon>,
    pub shares: Vec<Share>,
    /// Rejections not yet written to a step's record.
    pub rejected: Vec<Reason>,
    /// Messages older than this step are stale.
    window_lo: u64,
}

impl Mailbox {
    pub fn new(id: usize, n: usize, targets: usize, node: &Node<ipc::Service>) -> Self {
        Mailbox {
            id: id as u32,
            n,
            targets,
            ids: Identities::new(node),
            senses: Vec::new(),
            beacons: Vec::new(),
            shares: Vec::new(),
            rejected: Vec::new(),
            window_lo: 0,
        }
    }

    /// Legitimate messages are for the step being processed or the next —
    /// or, for an agent catching up after a freeze or a restart, for a later
    /// step it is about to jump to; older ones are stale.
    fn in_window(&self, k: u64) -> bool {
        k >= self.window_lo
    }

    pub fn drain(&mut self, ports: &Ports) -> Result<()> {
        while let Some(s) = ports.sense.receive()? {
            if !self.ids.is_target_sim(msgs::publisher_node(&s)) {
                self.rejected.push(Reason::Spoofed);
                continue;
            }
            match s.to_sense() {
                Ok(x) if x.k >= self.window_lo => {
                    self.senses
                        .push((x, Vec2::from(s.position), Vec2::from(s.velocity)))
                }
                Ok(_) => {}
                Err(_) => self.rejected.push(Reason::Malformed),
            }
        }
        while let Some(b) = ports.beacon.receive()? {
            let node = msgs::publisher_node(&b);
            let beacon = b.to_beacon();
            if beacon.sender == self.id {
                continue;
            }
            if self.ids.agent_of(node) != Some(beacon.sender) {
                self.rejected.push(Reason::Spoofed);
            } else if self.in_window(beacon.k) {
                // Bounded: when full, the oldest step's beacon makes room
                // (after a freeze the buffers hold many stale steps).
                if self.beacons.len() >= 2 * self.n {
                    let oldest = (0..self.beacons.len())
                        .min_by_key(|&i| self.beacons[i].k)
                        .expect("non-empty");
                    self.beacons.swap_remove(oldest);
                }
                self.beacons.push(beacon);
            }
        }
        while let Some(s) = ports.inbox.receive()? {
            let node = msgs::publisher_node(&s);
            let share = match s.to_share() {
                Ok(x) => x,
                Err(_) => {
                    self.rejected.push(Reason::Malformed);
                    continue;
                }
            };
            // A peer sends its share for step k only after it has our
            // beacon of k, so a legitimate share is always for the step we
            // are processing, and one per peer.
            let reason = if self.ids.agent_of(node) != Some(share.sender) {
                Some(Reason::Spoofed)
            } else if share.k != self.window_lo {
                Some(Reason::WrongStep)
            } else if let Some(r) = check_content(&share, self.targets) {
                Some(r)
            } else if self.has_share(share.k, share.sender as usize) {
                Some(Reason::Duplicate)
            } else {
                None
            };
            match reason {
                Some(r) => self.rejected.push(r),
                None => self.shares.push(share),
            }
        }
        Ok(())
    }

    /// Take the newest measurement message at or after `from` (a frozen
    /// agent that was re-admitted jumps to the step target-sim is at).
    pub fn take_sense(&mut self, from: u64) -> Option<(Sense, Vec2, Vec2)> {
        let best = self
            .senses
            .iter()
            .filter(|s| s.0.k >= from)
            .map(|s| s.0.k)
            .max()?;
        let i = self.senses.iter().position(|s| s.0.k == best)?;
        let s = self.senses.swap_remove(i);
        self.senses.retain(|x| x.0.k > best);
        Some(s)
    }

    /// Start processing step k: drop everything older.
    pub fn advance_to(&mut self, k: u64) {
        self.window_lo = k;
        self.beacons.retain(|b| b.k >= k);
        let before = self.shares.len();
        self.shares.retain(|s| s.k >= k);
        for _ in self.shares.len()..before {
            self.rejected.push(Reason::WrongStep);
        }
    }

    /// The beacons of step k, one per sender (the first that came).
    pub fn take_beacons(&mut self, k: u64) -> Vec<Option<Beacon>> {
        let mut out = vec![None; self.n];
        for b in self.beacons.iter().filter(|b| b.k == k) {
            if let Some(slot) = out.get_mut(b.sender as usize) {
                slot.get_or_insert(*b);
            }
        }
        self.beacons.retain(|b| b.k > k);
        out
    }

    /// The shares of step k (and any stale ones, which the step logic
    /// rejects as `wrong_step`); later ones stay.
    pub fn take_shares(&mut self, k: u64) -> Vec<Share> {
        let (now, later): (Vec<Share>, Vec<Share>) = self.shares.drain(..).partition(|s| s.k <= k);
        self.shares = later;
        now
    }

    pub fn has_beacon(&self, k: u64, j: usize) -> bool {
        self.beacons
            .iter()
            .any(|b| b.k == k && b.sender as usize == j)
    }

    pub fn has_share(&self, k: u64, j: usize) -> bool {
        self.shares
            .iter()
            .any(|s| s.k == k && s.sender as usize == j)
    }
}

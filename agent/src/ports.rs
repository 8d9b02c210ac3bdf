//! An agent's endpoints and the waits on them: each blocks on the bus
//! (never spins) and drains into the mailbox after every wake-up.

use std::time::{Duration, Instant};

use anyhow::Result;
use colro_core::AgentSet;
use colro_core::linalg::Vec2;
use colro_core::step::Agent;
use colro_core::step::cells::BeaconGrid;
use msgs::bus::AgentBus;
use msgs::{BeaconMsg, DoneMsg};

use crate::mailbox::Mailbox;

/// How [`Ports::wait_sense`] asks a target-sim that went on without us
/// to re-admit us.
pub struct Resend {
    pub done: Option<DoneMsg>,
    pub every: Duration,
    pub stalled: bool,
    pub fresh: Duration,
}

/// Whether a wait reads the beacons: only the beacon wait needs them, and
/// each beacon subscriber is a read at every wake-up.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Beacons {
    Now,
    Later,
}

/// An agent's endpoints (over whichever transport the launch file names)
/// and what they delivered and it has not used yet.
pub struct Ports {
    pub bus: Box<dyn AgentBus>,
    pub mail: Mailbox,
    /// The beacon cells (`uav.r-beacon`), or None: one beacon service.
    pub grid: Option<BeaconGrid>,
}

impl Ports {
    /// Block until `ready(mail)` or `timeout`; false on timeout. Drains
    /// after every wake-up (they coalesce) and never spins; the beacons
    /// only in the beacon wait.
    pub fn wait_for(
        &mut self,
        timeout: Duration,
        beacons: Beacons,
        ready: &dyn Fn(&Mailbox) -> bool,
    ) -> Result<bool> {
        let deadline = Instant::now() + timeout;
        loop {
            let mail = &mut self.mail;
            self.bus
                .drain(beacons == Beacons::Now, &mut |r| mail.admit(r))?;
            if ready(&self.mail) {
                return Ok(true);
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(false);
            }
            self.bus.wait(deadline - now)?;
        }
    }

    /// Wait up to `timeout` for target-sim's measurement of step `k` or
    /// later. If we were stopped or stalled past target-sim's step timeout
    /// (`again.stalled`, or a wait here that overslept by a second), it
    /// has declared us lost and re-admits us when it hears a done of ours;
    /// the one we sent may have been dropped while the transport's
    /// sessions were down (zenoh closes them past its lease), so our last
    /// done goes again every `again.every`, and the wait starts afresh
    /// (`again.fresh`) from when we noticed.
    pub fn wait_sense(&mut self, timeout: Duration, k: u64, again: Resend) -> Result<bool> {
        let ready = |m: &Mailbox| m.senses.iter().any(|s| s.0.k >= k);
        let slack = Duration::from_secs(1);
        let mut stalled = again.stalled;
        let mut deadline = Instant::now() + if stalled { again.fresh } else { timeout };
        if stalled {
            tracing::warn!(
                k,
                "stalled past the step timeout; asking target-sim to re-admit us"
            );
        }
        loop {
            if stalled && let Some(d) = &again.done {
                self.bus.send_done(d)?;
            }
            let slice = again
                .every
                .min(deadline.saturating_duration_since(Instant::now()));
            let t = Instant::now();
            if self.wait_for(slice, Beacons::Later, &ready)? {
                return Ok(true);
            }
            let now = Instant::now();
            if !stalled && now - t > slice + slack {
                tracing::warn!(
                    k,
                    stopped_ms = (now - t).as_millis() as u64,
                    "resumed after a stop; asking target-sim to re-admit us"
                );
                stalled = true;
                deadline = now + again.fresh;
            }
            if now >= deadline {
                return Ok(false);
            }
        }
    }

    /// Wait (up to `timeout`) for the beacon of step k of every peer in
    /// `expect`. Those the push has not brought by the first look
    /// are asked for, once, where the transport may have dropped them
    /// (zenoh's cells: `AgentBus::fetch_beacons`); a peer whose beacon
    /// still does not come is the step logic's to call lost.
    pub fn wait_beacons(&mut self, k: u64, expect: AgentSet, timeout: Duration) -> Result<()> {
        let owed =
            |m: &Mailbox| -> AgentSet { expect.iter().filter(|&j| !m.has_beacon(k, j)).collect() };
        let want = |m: &Mailbox| owed(m).is_empty();
        if !self.wait_for(Duration::ZERO, Beacons::Now, &want)? {
            self.bus.fetch_beacons(k, owed(&self.mail), timeout)?;
            self.wait_for(timeout, Beacons::Now, &want)?;
        }
        Ok(())
    }

    /// Publish our beacon of step k. It wakes nobody: it is published
    /// before our done(k − 1), so it is in every peer's queue before
    /// target-sim's measurements of step k wake them.
    pub fn send_beacon(&mut self, agent: &Agent, k: u64) -> Result<()> {
        let beacon = agent.beacon(k);
        let cell = self.grid.map(|g| g.cell(beacon.position));
        self.bus
            .send_beacon(cell, &BeaconMsg::from_beacon(&beacon))?;
        Ok(())
    }

    /// With beacon cells, the cells' ports for an agent that will be at
    /// `next` (`colro_core::step::cells`: opened a step ahead, off the
    /// step's critical path).
    pub fn beacon_cells(&mut self, next: Vec2) -> Result<()> {
        if let Some(g) = self.grid {
            self.bus.beacon_cells(&g.listen(next), &g.speak(next))?;
        }
        Ok(())
    }

    /// Open the inboxes of `peers` not yet open, a step before their
    /// first share (docs/protocol.md, "Neighbourhoods").
    pub fn open_inboxes(&mut self, peers: AgentSet) -> Result<()> {
        for j in peers {
            self.bus.open_inbox(j)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use colro_core::step::Share;
    use colro_core::step::cells::Cell;
    use msgs::BusError;
    use msgs::bus::Received;
    use std::collections::VecDeque;
    use std::sync::{Arc, Mutex};

    /// A transport whose pushes are `queued` and which has the beacons of
    /// `on_ask` to give when asked; it records what it was asked for.
    #[derive(Default)]
    struct Fake {
        queued: VecDeque<Received>,
        on_ask: Vec<BeaconMsg>,
        /// (k, peers) of each `fetch_beacons`, kept by the test too.
        asked: Arc<Mutex<Vec<(u64, AgentSet)>>>,
    }

    fn beacon(sender: u32, k: u64) -> BeaconMsg {
        BeaconMsg {
            sender,
            k,
            ..BeaconMsg::default()
        }
    }

    fn pushed(b: BeaconMsg) -> Received {
        Received::Beacon {
            publisher: Some(b.sender),
            msg: Ok(b),
        }
    }

    impl AgentBus for Fake {
        fn send_done(&mut self, _: &DoneMsg) -> Result<(), BusError> {
            Ok(())
        }
        fn send_beacon(&mut self, _: Option<Cell>, _: &BeaconMsg) -> Result<(), BusError> {
            Ok(())
        }
        fn beacon_cells(&mut self, _: &[Cell], _: &[Cell]) -> Result<(), BusError> {
            Ok(())
        }
        fn open_inbox(&mut self, _: usize) -> Result<(), BusError> {
            Ok(())
        }
        fn open_wake(&mut self, _: usize) -> Result<(), BusError> {
            Ok(())
        }
        fn send_share(&mut self, _: usize, _: &Share) -> Result<(), BusError> {
            Ok(())
        }
        fn connect(&mut self, _: AgentSet, _: Duration) -> Result<bool, BusError> {
            Ok(true)
        }
        fn drain(&mut self, _: bool, sink: &mut dyn FnMut(Received)) -> Result<(), BusError> {
            self.queued.drain(..).for_each(sink);
            Ok(())
        }
        /// Nothing more comes by waiting: a short sleep, not a spin.
        fn wait(&mut self, timeout: Duration) -> Result<bool, BusError> {
            std::thread::sleep(timeout.min(Duration::from_millis(5)));
            Ok(false)
        }
        fn fetch_beacons(&mut self, k: u64, peers: AgentSet, _: Duration) -> Result<(), BusError> {
            self.asked.lock().unwrap().push((k, peers));
            for b in &self.on_ask {
                if b.k == k && peers.contains(b.sender as usize) {
                    self.queued.push_back(pushed(*b));
                }
            }
            Ok(())
        }
    }

    fn ports(fake: Fake) -> Ports {
        let mut mail = Mailbox::new(
            0,
            4,
            colro_core::step::ContentRules {
                targets: 1,
                labelled: true,
                dims: 6,
                floor: 0.0,
            },
        );
        mail.advance_to(7);
        Ports {
            bus: Box::new(fake),
            mail,
            grid: None,
        }
    }

    /// Agent 0 of 4 at step 7 hears 1, 2 and 3. 1's beacon was pushed;
    /// 2's and 3's were not: it asks for exactly those two, once, and has
    /// all three beacons after (3's from the asking, 2's from neither: 2
    /// is left for the step logic to call lost).
    #[test]
    fn the_beacons_the_push_did_not_bring_are_asked_for_once() {
        let fake = Fake {
            queued: [pushed(beacon(1, 7))].into(),
            on_ask: vec![beacon(3, 7), beacon(3, 8)],
            ..Fake::default()
        };
        let asked = fake.asked.clone();
        let mut p = ports(fake);
        p.wait_beacons(7, AgentSet::from_bits(0b1110), Duration::from_millis(30))
            .unwrap();
        assert!(p.mail.has_beacon(7, 1) && p.mail.has_beacon(7, 3));
        assert!(!p.mail.has_beacon(7, 2) && !p.mail.has_beacon(8, 3));
        assert_eq!(
            *asked.lock().unwrap(),
            vec![(7, AgentSet::from_bits(0b1100))]
        );
    }

    /// Every beacon expected already pushed (the usual case), or none
    /// expected: nothing is asked for. A peer not expected (lost, or
    /// unheard) is not asked for even when its beacon is missing.
    #[test]
    fn nothing_is_asked_for_when_the_push_brought_every_beacon() {
        for (queued, expect) in [
            (vec![pushed(beacon(1, 7)), pushed(beacon(3, 7))], 0b1010),
            (vec![], 0),
        ] {
            let fake = Fake {
                queued: queued.into(),
                on_ask: vec![beacon(2, 7)],
                ..Fake::default()
            };
            let asked = fake.asked.clone();
            let mut p = ports(fake);
            p.wait_beacons(7, AgentSet::from_bits(expect), Duration::from_millis(30))
                .unwrap();
            assert!(asked.lock().unwrap().is_empty(), "{expect:b}");
            assert!(!p.mail.has_beacon(7, 2));
        }
    }
}

//! The zenoh backend of the transport seam ([`crate::bus`]): the processes
//! of a run on any hosts, over TCP between the endpoints the launch file
//! names (colro_core::transport; docs/protocol.md, "Transports").
//!
//! Key expressions of run R (the last segment is the publisher):
//!
//! | key                             | payload       | publisher   | subscriber |
//! |---------------------------------|---------------|-------------|------------|
//! | `colro/R/sense/<i>/target-sim`  | [`SenseMsg`]  | target-sim  | agent i (`colro/R/sense/<i>/*`) |
//! | `colro/R/beacon/<j>`            | [`BeaconMsg`] | agent j     | every agent (`colro/R/beacon/*`) |
//! | `colro/R/share/<i>/<j>`         | [`ShareMsg`]  | agent j     | agent i (`colro/R/share/<i>/*`) |
//! | `colro/R/done/<j>`              | [`DoneMsg`]   | agent j     | target-sim (`colro/R/done/*`) |
//!
//! A message's publisher is taken from its key's last segment, not from the
//! payload's claim; the mailbox compares the two as it compares the
//! iceoryx2 node's name. (A host that joins the mesh can still publish on
//! any key: zenoh's access control, not in this build, is what would bind
//! a key to a certificate.) Payloads travel in the checked byte layout of
//! [`crate::wire`].
//!
//! Waiting: every subscriber's callback (on zenoh's threads) decodes the
//! sample and sends it into one channel, which the process blocks on with
//! `recv_timeout` — never a spin. A zenoh publisher drops what it publishes
//! before the subscriber's declaration has reached it, so before the
//! protocol's first message to a process the sender waits, blocking on
//! the same channel (matching listeners), until its publisher matches.

use core::time::Duration;
use std::collections::VecDeque;
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::time::Instant;

use colro_core::config::Settings;
use colro_core::transport::{ZenohMode, ZenohSettings};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use crate::bus::{AgentBus, DoneIn, Received, SimBus};
use crate::wire::Wire;
use crate::{BeaconMsg, BusError, DoneMsg, SenseMsg, ShareMsg};

/// The last key segment of target-sim's messages.
const TARGET_SIM: &str = "target-sim";

fn zerr(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> BusError {
    let what = what.into();
    move |e| BusError::Ipc {
        what,
        detail: e.to_string(),
    }
}

/// What the callbacks hand the blocked process.
enum Event<M> {
    Got(M),
    /// A publisher's matching status changed: re-check.
    Matching,
}

/// The session configuration of one process: its mode, where it listens
/// and what it connects to, all from the launch file; no multicast or
/// gossip scouting, so a session meets only the endpoints named.
fn config(mode: &str, listen: &[String], connect: &[String]) -> Result<zenoh::Config, BusError> {
    let list = |v: &[String]| {
        let quoted: Vec<String> = v.iter().map(|s| format!("\"{s}\"")).collect();
        format!("[{}]", quoted.join(","))
    };
    let mut c = zenoh::Config::default();
    let mut set = |key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(zerr(format!("zenoh config {key}")))
    };
    set("mode", format!("\"{mode}\""))?;
    set("listen/endpoints", list(listen))?;
    set("connect/endpoints", list(connect))?;
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "false".into())?;
    // Agents start together, so a peer's listener may come up just after
    // our first try: retry soon (the default waits 1 s, then longer).
    set(
        "connect/retry",
        "{period_init_ms: 20, period_max_ms: 500, period_increase_factor: 2}".into(),
    )?;
    Ok(c)
}

fn open_session(c: zenoh::Config) -> Result<Session, BusError> {
    zenoh::open(c)
        .wait()
        .map_err(zerr("opening the zenoh session"))
}

fn key(run: &str, rest: &str) -> String {
    format!("colro/{run}/{rest}")
}

/// The publisher segment of a received sample's key.
fn sender(sample: &Sample) -> &str {
    sample.key_expr().as_str().rsplit('/').next().unwrap_or("")
}

fn agent_id(segment: &str) -> Option<u32> {
    segment.parse().ok()
}

fn publisher(session: &Session, key: String) -> Result<Publisher<'static>, BusError> {
    session
        .declare_publisher(key)
        // Lockstep: a message is never dropped for a full queue (the
        // default for puts); sent at once, not batched.
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(zerr("zenoh publisher"))
}

fn put<T: Wire>(p: &Publisher<'static>, msg: &T) -> Result<(), BusError> {
    p.put(msg.encode()).wait().map_err(zerr("zenoh put"))
}

/// Events from the callbacks, and those taken while waiting for something
/// else (kept for the next drain).
struct Inbox<M> {
    tx: Sender<Event<M>>,
    rx: Receiver<Event<M>>,
    pending: VecDeque<M>,
}

impl<M: Send + 'static> Inbox<M> {
    fn new() -> Self {
        let (tx, rx) = channel();
        Inbox {
            tx,
            rx,
            pending: VecDeque::new(),
        }
    }

    fn drain(&mut self, sink: &mut dyn FnMut(M)) {
        while let Some(m) = self.pending.pop_front() {
            sink(m);
        }
        while let Ok(e) = self.rx.try_recv() {
            if let Event::Got(m) = e {
                sink(m);
            }
        }
    }

    /// Block until an event or `timeout`; whether a message came.
    fn wait(&mut self, timeout: Duration) -> bool {
        match self.rx.recv_timeout(timeout) {
            Ok(Event::Got(m)) => {
                self.pending.push_back(m);
                true
            }
            Ok(Event::Matching) => false,
            // The senders live in this struct: never disconnected.
            Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => false,
        }
    }

    /// Block until every publisher matches a subscriber, or `timeout`.
    fn until_matched<'a>(
        &mut self,
        publishers: impl Iterator<Item = &'a Publisher<'static>> + Clone,
        timeout: Duration,
    ) -> Result<bool, BusError> {
        let deadline = Instant::now() + timeout;
        for p in publishers.clone() {
            let tx = self.tx.clone();
            p.matching_listener()
                .callback(move |_| {
                    let _ = tx.send(Event::Matching);
                })
                .background()
                .wait()
                .map_err(zerr("zenoh matching listener"))?;
        }
        loop {
            let mut all = true;
            for p in publishers.clone() {
                all &= p
                    .matching_status()
                    .wait()
                    .map_err(zerr("zenoh matching status"))?
                    .matching();
            }
            let now = Instant::now();
            if all || now >= deadline {
                return Ok(all);
            }
            self.wait(deadline - now);
        }
    }
}

/// Agent i's session, subscribers and publishers.
///
/// Fields drop in order: the subscribers and publishers are undeclared
/// first, then the session (last) closes gracefully, so that what we
/// published last (our final done) leaves before the process does.
pub struct ZenohAgent {
    run: String,
    id: usize,
    inbox: Inbox<Received>,
    _subscribers: Vec<Subscriber<()>>,
    beacon_pub: Publisher<'static>,
    done_pub: Publisher<'static>,
    /// Peer j's inbox publisher, declared ahead like iceoryx2's.
    shares: Vec<Option<Publisher<'static>>>,
    session: Session,
}

fn zenoh_settings(settings: &Settings) -> &ZenohSettings {
    settings
        .transport
        .zenoh
        .as_ref()
        .expect("validated: zenoh settings with transport = zenoh")
}

impl ZenohAgent {
    /// Open the session, declare the subscribers, and wait (start-up
    /// timeout) until target-sim's done subscriber is known, so that our
    /// ready message is not published into the void.
    pub fn open(settings: &Settings, run: &str, id: usize) -> Result<Self, BusError> {
        let z = zenoh_settings(settings);
        let sim = z.target_sim.locator();
        let c = match z.mode {
            ZenohMode::Peer => {
                // A full mesh: we connect to target-sim and to the agents
                // below us; those above connect to us.
                let connect: Vec<String> = std::iter::once(sim)
                    .chain(z.agents[..id].iter().map(|e| e.locator()))
                    .collect();
                config("peer", &[z.agents[id].locator()], &connect)?
            }
            ZenohMode::Client => config("client", &[], &[sim])?,
        };
        let session = open_session(c)?;
        let inbox = Inbox::new();
        let mut subscribers = Vec::new();
        let mut subscribe = |k: String, f: fn(&Sample) -> Received| -> Result<(), BusError> {
            let tx = inbox.tx.clone();
            let s = session
                .declare_subscriber(k)
                .callback(move |sample| {
                    let _ = tx.send(Event::Got(f(&sample)));
                })
                .wait()
                .map_err(zerr("zenoh subscriber"))?;
            subscribers.push(s);
            Ok(())
        };
        subscribe(key(run, &format!("sense/{id}/*")), |s| Received::Sense {
            from_target_sim: sender(s) == TARGET_SIM,
            msg: SenseMsg::decode(&s.payload().to_bytes()),
        })?;
        subscribe(key(run, "beacon/*"), |s| Received::Beacon {
            publisher: agent_id(sender(s)),
            msg: BeaconMsg::decode(&s.payload().to_bytes()),
        })?;
        subscribe(key(run, &format!("share/{id}/*")), |s| Received::Share {
            publisher: agent_id(sender(s)),
            msg: ShareMsg::decode(&s.payload().to_bytes()),
        })?;
        let beacon_pub = publisher(&session, key(run, &format!("beacon/{id}")))?;
        let done_pub = publisher(&session, key(run, &format!("done/{id}")))?;
        let mut bus = ZenohAgent {
            run: run.to_string(),
            id,
            inbox,
            _subscribers: subscribers,
            beacon_pub,
            done_pub,
            shares: (0..settings.n()).map(|_| None).collect(),
            session,
        };
        let startup = Duration::from_millis(settings.launch.protocol.startup_timeout_ms);
        let done = std::iter::once(&bus.done_pub);
        // Not reached: our ready is lost, and target-sim leaves us out of
        // the run after its start-up timeout, as for an agent that never
        // came up.
        bus.inbox.until_matched(done, startup)?;
        Ok(bus)
    }
}

impl AgentBus for ZenohAgent {
    fn send_done(&mut self, msg: &DoneMsg) -> Result<(), BusError> {
        put(&self.done_pub, msg)
    }

    fn send_beacon(&mut self, msg: &BeaconMsg) -> Result<(), BusError> {
        put(&self.beacon_pub, msg)
    }

    fn open_inbox(&mut self, j: usize) -> Result<(), BusError> {
        if self.shares[j].is_none() {
            let k = key(&self.run, &format!("share/{j}/{}", self.id));
            self.shares[j] = Some(publisher(&self.session, k)?);
        }
        Ok(())
    }

    /// The subscriber's callback wakes the peer: nothing to open.
    fn open_wake(&mut self, _j: usize) -> Result<(), BusError> {
        Ok(())
    }

    fn send_share(&mut self, j: usize, msg: &ShareMsg) -> Result<(), BusError> {
        self.open_inbox(j)?;
        put(self.shares[j].as_ref().expect("opened"), msg)
    }

    /// Every peer up gets an inbox publisher now (a beacon needs the mesh
    /// link to each of them too), and we wait until each matches the
    /// peer's inbox subscriber: then the link to the peer is up and its
    /// subscribers, declared before its ready, are known here.
    fn connect(&mut self, up: u64, timeout: Duration) -> Result<bool, BusError> {
        let peers: Vec<usize> = (0..self.shares.len())
            .filter(|&j| j != self.id && up >> j & 1 == 1)
            .collect();
        for &j in &peers {
            self.open_inbox(j)?;
        }
        let shares = &self.shares;
        let pubs = peers.iter().filter_map(|&j| shares[j].as_ref());
        self.inbox.until_matched(pubs, timeout)
    }

    fn drain(&mut self, sink: &mut dyn FnMut(Received)) -> Result<(), BusError> {
        self.inbox.drain(sink);
        Ok(())
    }

    fn wait(&mut self, timeout: Duration) -> Result<bool, BusError> {
        Ok(self.inbox.wait(timeout))
    }
}

/// target-sim's session: a peer of the mesh, or the router of the agents'
/// client sessions; one sense publisher per agent, the done subscriber.
/// The session drops last, as [`ZenohAgent`]'s.
pub struct ZenohSim {
    inbox: Inbox<DoneIn>,
    _done_sub: Subscriber<()>,
    senses: Vec<Publisher<'static>>,
    _session: Session,
}

impl ZenohSim {
    pub fn open(settings: &Settings, run: &str) -> Result<Self, BusError> {
        let z = zenoh_settings(settings);
        let mode = match z.mode {
            ZenohMode::Peer => "peer",
            ZenohMode::Client => "router",
        };
        let session = open_session(config(mode, &[z.target_sim.locator()], &[])?)?;
        let inbox = Inbox::new();
        let tx = inbox.tx.clone();
        let done_sub = session
            .declare_subscriber(key(run, "done/*"))
            .callback(move |s| {
                let _ = tx.send(Event::Got(DoneIn {
                    publisher: agent_id(sender(&s)),
                    msg: DoneMsg::decode(&s.payload().to_bytes()),
                }));
            })
            .wait()
            .map_err(zerr("zenoh subscriber"))?;
        let senses = (0..settings.n())
            .map(|i| publisher(&session, key(run, &format!("sense/{i}/{TARGET_SIM}"))))
            .collect::<Result<_, _>>()?;
        Ok(ZenohSim {
            _session: session,
            inbox,
            _done_sub: done_sub,
            senses,
        })
    }
}

impl SimBus for ZenohSim {
    fn send_sense(&mut self, i: usize, msg: &SenseMsg) -> Result<(), BusError> {
        put(&self.senses[i], msg)
    }

    fn connect(&mut self, up: u64, timeout: Duration) -> Result<bool, BusError> {
        let senses = &self.senses;
        let pubs = (0..senses.len())
            .filter(|&i| up >> i & 1 == 1)
            .map(|i| &senses[i]);
        self.inbox.until_matched(pubs, timeout)
    }

    fn drain(&mut self, sink: &mut dyn FnMut(DoneIn)) -> Result<(), BusError> {
        self.inbox.drain(sink);
        Ok(())
    }

    fn wait(&mut self, timeout: Duration) -> Result<bool, BusError> {
        Ok(self.inbox.wait(timeout))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_names_its_publisher_by_its_last_segment() {
        // `colro/R/share/0/<j>`: agent j; anything else is no agent's.
        assert_eq!(agent_id("2"), Some(2));
        assert_eq!(agent_id("40"), Some(40));
        for no in ["", "rogue", "target-sim", "-1", "2a"] {
            assert_eq!(agent_id(no), None, "{no}");
        }
        assert_eq!(key("r1", "share/0/2"), "colro/r1/share/0/2");
    }
}

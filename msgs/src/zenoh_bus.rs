//! The zenoh backend of the transport seam ([`crate::bus`]): the processes
//! of a run on any hosts, over TCP between the endpoints the launch file
//! names (crate::transport; docs/protocol.md, "Transports").
//!
//! Key expressions of run R (the last segment is the publisher):
//!
//! | key                             | payload       | publisher   | subscriber |
//! |---------------------------------|---------------|-------------|------------|
//! | `colro/R/sense/<i>/target-sim`  | [`SenseMsg`]  | target-sim  | agent i (`colro/R/sense/<i>/*`) |
//! | `colro/R/beacon/<j>`            | [`BeaconMsg`] | agent j     | every agent (`colro/R/beacon/*`) |
//! | `colro/R/beacon/<x>/<y>/<j>`    | [`BeaconMsg`] | agent j in cell (x, y) | the agents listening to it (`colro/R/beacon/<x>/<y>/*`) |
//! | `colro/R/beacon-of/<j>` (queryable) | [`BeaconMsg`] | agent j | an agent that missed j's beacon |
//! | `colro/R/share/<i>/<j>`         | [`ShareMsg`]  | agent j     | agent i (`colro/R/share/<i>/*`) |
//! | `colro/R/done/<j>`              | [`DoneMsg`]   | agent j     | target-sim (`colro/R/done/*`) |
//!
//! A message's publisher is taken from its key's last segment, not from the
//! payload's claim; the mailbox compares the two as it compares the
//! iceoryx2 node's name. Without `[zenoh.tls]` a host that reaches an
//! endpoint can publish on any key. With it, every link is QUIC (TLS 1.3)
//! with a certificate on both sides, chained to the run's CA, and every process
//! runs zenoh's access control (`access::acl`): a put is accepted only from the
//! neighbour whose certificate's common name is the key's publisher
//! (`agent-<j>` for `.../<j>`, `target-sim`), so that the key's last
//! segment is authenticated as the iceoryx2 node's name is. Payloads
//! travel in the checked byte layout of [`crate::wire`].
//!
//! The first beacon key is a run without a beacon range; the next two are
//! one with it (`uav.r-beacon`, beacon cells: `colro_core::step::cells`).
//! A cell's subscriber is declared a step ahead, as over iceoryx2, but a
//! declaration reaches the cell's publishers when zenoh gets it there, with
//! no bound: a beacon published before that is dropped at its publisher.
//! So every agent with cells also answers queries for its recent beacons
//! (`beacon-of/<j>?k=<step>`), and an agent whose heard peer's beacon is
//! not there when its step's measurements are asks for it
//! ([`AgentBus::fetch_beacons`]): the push is the fast path, the query the
//! guarantee, and the traces are iceoryx2's either way.
//!
//! Waiting: every subscriber's callback (on zenoh's threads) decodes the
//! sample and sends it into one channel, which the process blocks on with
//! `recv_timeout` — never a spin. A zenoh publisher drops what it publishes
//! before the subscriber's declaration has reached it, so before the
//! protocol's first message to a process the sender waits, blocking on
//! the same channel (matching listeners), until its publisher matches.

use core::time::Duration;
use std::collections::btree_map::Entry;
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::time::Instant;

use crate::transport::{TARGET_SIM_NAME, ZenohSettings, agent_name};
use colro_core::AgentSet;
use colro_core::config::ZenohMode;
use colro_core::settings::Settings;
use colro_core::step::cells::{BeaconGrid, Cell};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

mod access;
mod cells;

pub use access::identity_files;
use access::{Identity, config};
use cells::{
    BeaconPorts, CellPorts, Recent, ask_beacon, beacon_of, beacon_subscriber, cell_key,
    declare_beacon_queryable,
};

use crate::bus::{AgentBus, DoneIn, Received, SimBus};
use crate::wire::Wire;
use colro_core::step::Share;

use crate::{BeaconMsg, BusError, DoneMsg, SenseMsg, ShareMsg, TrackShareMsg};

/// The last key segment of target-sim's messages (its certificate's name).
const TARGET_SIM: &str = TARGET_SIM_NAME;

fn zerr(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> BusError {
    let what = what.into();
    move |e| BusError::Zenoh { what, source: e }
}

/// What the callbacks hand the blocked process.
enum Event<M> {
    Got(M),
    /// A publisher's matching status changed: re-check.
    Matching,
}

fn open_session(c: zenoh::Config) -> Result<Session, BusError> {
    zenoh::open(c)
        .wait()
        .map_err(zerr("opening the zenoh session"))
}

/// How long a put may wait for room in a neighbour's full queue before
/// zenoh closes that neighbour's link (its `wait_before_close`, 5 s by
/// default): a quarter of the peer timeout. A neighbour that takes nothing
/// for that long — a subscriber that never returns, a host gone — is cut
/// off instead of holding the publisher so long that the swarm times the
/// publisher out; a genuine peer reconnects when it reads again, as after
/// a freeze.
fn put_bound(settings: &Settings) -> Duration {
    Duration::from_millis((settings.launch.protocol.peer_timeout_ms / 4).max(1))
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
            self.wake_on_matching(p)?;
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

impl<M: Send + 'static> Inbox<M> {
    /// Wake this inbox's waits whenever `p`'s matching status changes.
    fn wake_on_matching(&self, p: &Publisher<'static>) -> Result<(), BusError> {
        let tx = self.tx.clone();
        p.matching_listener()
            .callback(move |_| {
                let _ = tx.send(Event::Matching);
            })
            .background()
            .wait()
            .map_err(zerr("zenoh matching listener"))
    }

    /// Block until `p` matches no subscriber, or `timeout`.
    fn until_unmatched(
        &mut self,
        p: &Publisher<'static>,
        timeout: Duration,
    ) -> Result<(), BusError> {
        let deadline = Instant::now() + timeout;
        self.wake_on_matching(p)?;
        loop {
            let matched = p
                .matching_status()
                .wait()
                .map_err(zerr("zenoh matching status"))?
                .matching();
            let now = Instant::now();
            if !matched || now >= deadline {
                return Ok(());
            }
            self.wait(deadline - now);
        }
    }
}

/// Agent i's session, subscribers and publishers.
///
/// Fields drop in order: the subscribers and publishers are undeclared
/// first, then the session (last) closes. That our final done left before
/// the process does is [`AgentBus::finish`]'s business.
pub struct ZenohAgent {
    run: String,
    id: usize,
    inbox: Inbox<Received>,
    _subscribers: Vec<Subscriber<()>>,
    /// The one beacon key's publisher, or the cells' ports.
    beacons: BeaconPorts,
    done_pub: Publisher<'static>,
    /// Peer j's inbox publisher, declared ahead like iceoryx2's.
    shares: Vec<Option<Publisher<'static>>>,
    /// Whether the shares carry tracks ([`TrackShareMsg`], `[fusion]`).
    tracks: bool,
    session: Session,
}

/// The run's zenoh settings; a launch file whose are not valid is a
/// settings error (every process checks them before it opens anything,
/// `crate::open::check_built`).
fn zenoh_settings(settings: &Settings) -> Result<ZenohSettings, BusError> {
    let t = crate::transport::of("the launch file", settings).map_err(BusError::Settings)?;
    Ok(t.zenoh.expect("transport = zenoh: zenoh settings"))
}

impl ZenohAgent {
    /// Open the session, declare the subscribers, and wait (start-up
    /// timeout) until target-sim's done subscriber is known, so that our
    /// ready message is not published into the void.
    pub fn open(settings: &Settings, run: &str, id: usize) -> Result<Self, BusError> {
        let z = &zenoh_settings(settings)?;
        let sim = z.locator(&z.target_sim);
        let who = z.tls.as_ref().map(|tls| Identity {
            tls,
            name: agent_name(id),
            run,
            n: settings.n(),
            behind_router: z.mode == ZenohMode::Client,
        });
        let c = match z.mode {
            ZenohMode::Peer => {
                // A full mesh: we connect to target-sim and to the agents
                // below us; those above connect to us.
                let connect: Vec<String> = std::iter::once(sim)
                    .chain(z.agents[..id].iter().map(|e| z.locator(e)))
                    .collect();
                config(
                    "peer",
                    &[z.locator(&z.agents[id])],
                    &connect,
                    who.as_ref(),
                    put_bound(settings),
                )?
            }
            ZenohMode::Client => config("client", &[], &[sim], who.as_ref(), put_bound(settings))?,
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
        // With cells, the cells' subscribers come from `beacon_cells`.
        let cells = BeaconGrid::of(settings).is_some();
        if !cells {
            subscribe(key(run, "beacon/*"), beacon_of)?;
        }
        let share_of: fn(&Sample) -> Received = if crate::bus::tracks(settings) {
            |s| Received::Share {
                publisher: agent_id(sender(s)),
                msg: TrackShareMsg::decode(&s.payload().to_bytes()).and_then(|m| m.to_share()),
            }
        } else {
            |s| Received::Share {
                publisher: agent_id(sender(s)),
                msg: ShareMsg::decode(&s.payload().to_bytes()).and_then(|m| m.to_share()),
            }
        };
        subscribe(key(run, &format!("share/{id}/*")), share_of)?;
        // Declared before our ready, as the subscribers: known to every
        // peer once the connect phase has matched our inbox subscriber.
        let beacons = if cells {
            let recent = Recent::default();
            BeaconPorts::Cells(CellPorts {
                listen: BTreeMap::new(),
                speak: BTreeMap::new(),
                _queryable: declare_beacon_queryable(&session, run, id, recent.clone())?,
                recent,
                fetched: 0,
                answered: Arc::default(),
                pending: Default::default(),
            })
        } else {
            BeaconPorts::Global(publisher(&session, key(run, &format!("beacon/{id}")))?)
        };
        let done_pub = publisher(&session, key(run, &format!("done/{id}")))?;
        let mut bus = ZenohAgent {
            run: run.to_string(),
            id,
            inbox,
            _subscribers: subscribers,
            beacons,
            done_pub,
            shares: (0..settings.n()).map(|_| None).collect(),
            tracks: crate::bus::tracks(settings),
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

    /// On the one beacon key, or into `cell`, kept first for a peer
    /// that may ask for it.
    fn send_beacon(&mut self, cell: Option<Cell>, msg: &BeaconMsg) -> Result<(), BusError> {
        match (&mut self.beacons, cell) {
            (BeaconPorts::Global(p), _) => put(p, msg),
            (BeaconPorts::Cells(c), Some(cell)) => {
                let bytes = msg.encode();
                c.recent.push(msg.k, bytes.clone());
                // Declared a step ahead by `beacon_cells`; here only after
                // a jump (a restart, a catch-up).
                c.speaker(&self.session, &self.run, self.id, cell)?
                    .put(bytes)
                    .wait()
                    .map_err(zerr("zenoh put"))
            }
            (BeaconPorts::Cells(_), None) => Err(BusError::NoCell),
        }
    }

    /// Declare the subscribers of `listen` and the publishers of `speak`
    /// not yet declared, and undeclare the others.
    fn beacon_cells(&mut self, listen: &[Cell], speak: &[Cell]) -> Result<(), BusError> {
        let BeaconPorts::Cells(c) = &mut self.beacons else {
            return Ok(());
        };
        c.listen.retain(|cell, _| listen.contains(cell));
        for &cell in listen {
            if let Entry::Vacant(e) = c.listen.entry(cell) {
                let k = cell_key(&self.run, cell, "*");
                e.insert(beacon_subscriber(&self.session, k, self.inbox.tx.clone())?);
            }
        }
        c.speak.retain(|cell, _| speak.contains(cell));
        for &cell in speak {
            c.speaker(&self.session, &self.run, self.id, cell)?;
        }
        Ok(())
    }

    /// With cells, ask each of `peers` for its beacon of step k: its cell's
    /// subscriber may have been declared too late for its publisher (see
    /// the module docs). A reply comes as a beacon, within the peer
    /// timeout the agent waits anyway.
    fn fetch_beacons(
        &mut self,
        k: u64,
        peers: AgentSet,
        timeout: Duration,
    ) -> Result<(), BusError> {
        let BeaconPorts::Cells(c) = &mut self.beacons else {
            return Ok(());
        };
        for j in peers {
            let (tx, answered) = (self.inbox.tx.clone(), c.answered.clone());
            ask_beacon(
                &self.session,
                &self.run,
                (j, k),
                timeout,
                tx,
                (answered, &c.pending),
            )?;
            c.fetched += 1;
        }
        Ok(())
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

    fn send_share(&mut self, j: usize, share: &Share) -> Result<(), BusError> {
        self.open_inbox(j)?;
        let p = self.shares[j].as_ref().expect("opened");
        if self.tracks {
            put(p, &TrackShareMsg::from_share(share))
        } else {
            put(p, &ShareMsg::from_share(share))
        }
    }

    /// Every peer up gets an inbox publisher now (a beacon needs the mesh
    /// link to each of them too), and we wait until each matches the
    /// peer's inbox subscriber: then the link to the peer is up and its
    /// subscribers, declared before its ready, are known here.
    fn connect(&mut self, up: AgentSet, timeout: Duration) -> Result<bool, BusError> {
        let peers: Vec<usize> = (0..self.shares.len())
            .filter(|&j| j != self.id && up.contains(j))
            .collect();
        for &j in &peers {
            self.open_inbox(j)?;
        }
        let shares = &self.shares;
        let pubs = peers.iter().filter_map(|&j| shares[j].as_ref());
        self.inbox.until_matched(pubs, timeout)
    }

    /// One queue for everything: the beacons come with the rest.
    fn drain(&mut self, _beacons: bool, sink: &mut dyn FnMut(Received)) -> Result<(), BusError> {
        self.inbox.drain(sink);
        Ok(())
    }

    fn wait(&mut self, timeout: Duration) -> Result<bool, BusError> {
        Ok(self.inbox.wait(timeout))
    }

    /// Until target-sim's done subscriber is gone: target-sim ends (and
    /// closes its session) only once it has every agent's last done. A
    /// QUIC link's close discards unsent data (zenoh-link-quic closes the
    /// connection at once), so closing first could lose our last done.
    /// Also until every beacon query is over, so that the count of their
    /// replies ([`AgentBus::beacons_fetched`]) is the final one (a query
    /// ends by its own timeout at the latest).
    fn finish(&mut self, timeout: Duration) -> Result<(), BusError> {
        self.inbox.until_unmatched(&self.done_pub, timeout)?;
        if let BeaconPorts::Cells(c) = &self.beacons {
            c.pending.wait_over(timeout);
        }
        Ok(())
    }

    fn beacons_fetched(&self) -> (u64, u64) {
        match &self.beacons {
            BeaconPorts::Cells(c) => (c.fetched, c.answered.load(Ordering::Relaxed)),
            BeaconPorts::Global(_) => (0, 0),
        }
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
        let z = &zenoh_settings(settings)?;
        let mode = match z.mode {
            ZenohMode::Peer => "peer",
            ZenohMode::Client => "router",
        };
        let who = z.tls.as_ref().map(|tls| Identity {
            tls,
            name: TARGET_SIM_NAME.into(),
            run,
            n: settings.n(),
            behind_router: false,
        });
        let listen = [z.locator(&z.target_sim)];
        let session = open_session(config(
            mode,
            &listen,
            &[],
            who.as_ref(),
            put_bound(settings),
        )?)?;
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

    fn connect(&mut self, up: AgentSet, timeout: Duration) -> Result<bool, BusError> {
        let senses = &self.senses;
        let pubs = (0..senses.len())
            .filter(|&i| up.contains(i))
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

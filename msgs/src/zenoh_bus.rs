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
//! runs zenoh's access control (`acl` below): a put is accepted only from the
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
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use colro_core::config::Settings;
use colro_core::step::cells::{BeaconGrid, Cell};
use colro_core::transport::{TARGET_SIM_NAME, TlsSettings, ZenohMode, ZenohSettings, agent_name};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::query::Queryable;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use crate::bus::{AgentBus, DoneIn, Received, SimBus};
use crate::wire::Wire;
use crate::{BeaconMsg, BusError, DoneMsg, SenseMsg, ShareMsg};

/// The last key segment of target-sim's messages (its certificate's name).
const TARGET_SIM: &str = TARGET_SIM_NAME;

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

/// Who a session is, for TLS and access control: the process's name
/// (its certificate's common name), the run and its swarm size.
struct Identity<'a> {
    tls: &'a TlsSettings,
    name: String,
    run: &'a str,
    n: usize,
    /// A client-mode agent: its one neighbour is target-sim, the router.
    behind_router: bool,
}

/// The session configuration of one process: its mode, where it listens
/// and what it connects to, all from the launch file; no multicast or
/// gossip scouting, so a session meets only the endpoints named. With
/// `id`, TLS links only and the run's access control.
fn config(
    mode: &str,
    listen: &[String],
    connect: &[String],
    id: Option<&Identity>,
) -> Result<zenoh::Config, BusError> {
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
    if let Some(id) = id {
        let (cert, key) = id.tls.identity(&id.name);
        let ca = readable("CA certificate (ca)", &id.tls.ca)?;
        let cert = readable("certificate", &cert)?;
        let key = readable("private key (key)", &key)?;
        // No tcp link at all: a session that cannot speak TLS speaks not.
        // QUIC (TLS 1.3 in QUIC), not zenoh 1.10.2's tls/ link, which
        // reads and writes one rustls connection from two threads at once
        // and so drops links and their messages (docs/protocol.md).
        set("transport/link/protocols", "[\"quic\"]".into())?;
        // One identity for both directions, so that whichever side of a
        // pair connected, each learns the other's common name. The name
        // is not checked against the endpoint's address
        // (verify_name_on_connect): the CA vouches for the certificate,
        // and the access control for the name in it.
        set(
            "transport/link/tls",
            format!(
                "{{root_ca_certificate: {ca}, listen_certificate: {cert}, listen_private_key: {key}, \
                 connect_certificate: {cert}, connect_private_key: {key}, \
                 enable_mtls: true, verify_name_on_connect: false}}",
                ca = json_str(&ca),
                cert = json_str(&cert),
                key = json_str(&key),
            ),
        )?;
        let rules = if id.behind_router {
            router_acl(id.run)
        } else {
            acl(id.run, id.n)
        };
        set("access_control", rules)?;
    }
    Ok(c)
}

/// `path` made absolute (zenoh reads it later, on its own threads) after
/// checking that it can be read, so that a wrong path is named here.
fn readable(what: &str, path: &str) -> Result<String, BusError> {
    let fail = |e: std::io::Error| BusError::TlsFile {
        what: what.into(),
        path: path.into(),
        detail: e.to_string(),
    };
    std::fs::File::open(path).map_err(fail)?;
    let abs = std::path::absolute(path).map_err(fail)?;
    abs.into_os_string()
        .into_string()
        .map_err(|_| BusError::TlsFile {
            what: what.into(),
            path: path.into(),
            detail: "not UTF-8".into(),
        })
}

/// A JSON5 string literal.
fn json_str(s: &str) -> String {
    let mut out = String::from("\"");
    for ch in s.chars() {
        match ch {
            '"' | '\\' => {
                out.push('\\');
                out.push(ch);
            }
            c if c.is_control() => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// The access control of a client-mode agent: everything reaches it
/// through the router, so the router's name is all it can check (and the
/// router checked each publisher's). It still refuses anything from a
/// neighbour that is not target-sim — say, a host with a publicly
/// certified key at the router's address, which zenoh's connecting side
/// would trust (it adds the web's roots to the run's CA).
fn router_acl(run: &str) -> String {
    format!(
        "{{enabled: true, default_permission: \"deny\", \
         rules: [{{id: \"router\", messages: [\"put\", \"declare_subscriber\", \"query\", \"reply\", \"declare_queryable\"], \
         flows: [\"ingress\", \"egress\"], permission: \"allow\", key_exprs: [\"colro/{run}/**\"]}}], \
         subjects: [{{id: \"{TARGET_SIM_NAME}\", cert_common_names: [\"{TARGET_SIM_NAME}\"]}}], \
         policies: [{{rules: [\"router\"], subjects: [\"{TARGET_SIM_NAME}\"]}}]}}"
    )
}

/// The access control of run `run` with agents 0..n, the same in every
/// process: default deny, and subjects by certificate common name only.
/// Each process checks what its direct neighbours send it (ingress) and
/// what it sends them (egress):
///
/// * ingress put on `colro/<run>/beacon/<j>`, `beacon/*/*/<j>` (a cell),
///   `share/*/<j>`, `done/<j>` only from `agent-<j>`; on
///   `sense/*/target-sim` only from `target-sim`; ingress reply on
///   `beacon-of/<j>` (a beacon asked for) only from `agent-<j>`;
/// * ingress subscriber and queryable declarations, and egress puts,
///   queries, replies and declarations, on `colro/<run>/**` from and to
///   the swarm's names only (without them nothing flows: a publisher sends
///   only to neighbours whose subscriptions it accepted); ingress queries
///   on `colro/<run>/beacon-of/*` from the swarm's names.
///
/// Anything else — another run's keys, deletes, other queries, liveliness — is
/// denied, and a neighbour whose name is none of these (no certificate
/// gets this far without one from the run's CA) matches no subject.
fn acl(run: &str, n: usize) -> String {
    let names: Vec<String> = std::iter::once(TARGET_SIM_NAME.to_string())
        .chain((0..n).map(agent_name))
        .collect();
    let q = |s: &str| format!("\"{s}\"");
    let mut rules = vec![
        format!(
            "{{id: \"swarm_out\", messages: [\"put\", \"declare_subscriber\", \"query\", \"reply\", \
             \"declare_queryable\"], flows: [\"egress\"], \
             permission: \"allow\", key_exprs: [\"colro/{run}/**\"]}}"
        ),
        format!(
            "{{id: \"swarm_subs\", messages: [\"declare_subscriber\", \"declare_queryable\"], \
             flows: [\"ingress\"], permission: \"allow\", key_exprs: [\"colro/{run}/**\"]}}"
        ),
        format!(
            "{{id: \"swarm_asks\", messages: [\"query\"], flows: [\"ingress\"], \
             permission: \"allow\", key_exprs: [\"colro/{run}/beacon-of/*\"]}}"
        ),
        format!(
            "{{id: \"pub_target_sim\", messages: [\"put\"], flows: [\"ingress\"], \
             permission: \"allow\", key_exprs: [\"colro/{run}/sense/*/{TARGET_SIM_NAME}\"]}}"
        ),
    ];
    let mut policies = vec![
        format!(
            "{{rules: [\"swarm_out\", \"swarm_subs\", \"swarm_asks\"], subjects: [{}]}}",
            names.iter().map(|s| q(s)).collect::<Vec<_>>().join(", ")
        ),
        format!("{{rules: [\"pub_target_sim\"], subjects: [\"{TARGET_SIM_NAME}\"]}}"),
    ];
    for j in 0..n {
        rules.push(format!(
            "{{id: \"pub_agent_{j}\", messages: [\"put\"], flows: [\"ingress\"], permission: \"allow\", \
             key_exprs: [\"colro/{run}/beacon/{j}\", \"colro/{run}/beacon/*/*/{j}\", \
             \"colro/{run}/share/*/{j}\", \"colro/{run}/done/{j}\"]}}"
        ));
        rules.push(format!(
            "{{id: \"reply_agent_{j}\", messages: [\"reply\"], flows: [\"ingress\"], permission: \"allow\", \
             key_exprs: [\"colro/{run}/beacon-of/{j}\"]}}"
        ));
        policies.push(format!(
            "{{rules: [\"pub_agent_{j}\", \"reply_agent_{j}\"], subjects: [\"{}\"]}}",
            agent_name(j)
        ));
    }
    let subjects: Vec<String> = names
        .iter()
        .map(|s| format!("{{id: {}, cert_common_names: [{}]}}", q(s), q(s)))
        .collect();
    format!(
        "{{enabled: true, default_permission: \"deny\", rules: [{}], subjects: [{}], policies: [{}]}}",
        rules.join(", "),
        subjects.join(", "),
        policies.join(", ")
    )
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
    session: Session,
}

fn zenoh_settings(settings: &Settings) -> &ZenohSettings {
    settings
        .transport
        .zenoh
        .as_ref()
        .expect("validated: zenoh settings with transport = zenoh")
}

/// Where an agent's beacons go.
enum BeaconPorts {
    /// `colro/R/beacon/<id>`, to every agent.
    Global(Publisher<'static>),
    Cells(CellPorts),
}

/// With beacon cells: the cells' subscribers and publishers, held as
/// [`AgentBus::beacon_cells`] says, and what answers a peer that missed a
/// beacon of ours.
struct CellPorts {
    listen: BTreeMap<Cell, Subscriber<()>>,
    speak: BTreeMap<Cell, Publisher<'static>>,
    recent: Recent,
    _queryable: Queryable<()>,
    /// Beacons asked for, and the replies that came (logged at the end).
    fetched: u64,
    answered: Arc<AtomicU64>,
}

/// Our last few beacons, encoded, by step: those a peer may still ask for
/// (the one of the step under way and the next, and a margin).
#[derive(Clone, Default)]
struct Recent(Arc<Mutex<VecDeque<Encoded>>>);

/// A beacon's step and bytes.
type Encoded = (u64, Vec<u8>);

impl Recent {
    const KEEP: usize = 4;

    fn push(&self, k: u64, bytes: Vec<u8>) {
        let mut q = self.0.lock().unwrap_or_else(|e| e.into_inner());
        q.retain(|(s, _)| *s != k);
        q.push_back((k, bytes));
        while q.len() > Self::KEEP {
            q.pop_front();
        }
    }

    fn get(&self, k: u64) -> Option<Vec<u8>> {
        let q = self.0.lock().unwrap_or_else(|e| e.into_inner());
        q.iter().find(|(s, _)| *s == k).map(|(_, b)| b.clone())
    }
}

impl CellPorts {
    /// Our publisher in `cell`, declared now if it is not yet.
    fn speaker(
        &mut self,
        session: &Session,
        run: &str,
        id: usize,
        cell: Cell,
    ) -> Result<&Publisher<'static>, BusError> {
        Ok(match self.speak.entry(cell) {
            Entry::Occupied(e) => e.into_mut(),
            Entry::Vacant(e) => e.insert(publisher(session, cell_key(run, cell, &id.to_string()))?),
        })
    }
}

/// A cell's key: `colro/R/beacon/<x>/<y>`, then the publisher or `*`.
fn cell_key(run: &str, [x, y]: Cell, last: &str) -> String {
    key(run, &format!("beacon/{x}/{y}/{last}"))
}

/// Answer `beacon-of/<id>?k=<step>` from `recent`: the beacon of that step
/// if we still hold it, else no reply (the asker's peer timeout decides).
fn declare_beacon_queryable(
    session: &Session,
    run: &str,
    id: usize,
    recent: Recent,
) -> Result<Queryable<()>, BusError> {
    let at = key(run, &format!("beacon-of/{id}"));
    let reply_key = at.clone();
    session
        .declare_queryable(at)
        .callback(move |q| {
            let k = q.parameters().get("k").and_then(|v| v.parse::<u64>().ok());
            if let Some(bytes) = k.and_then(|k| recent.get(k)) {
                // A reply that cannot be sent (the asker gone) changes
                // nothing here.
                let _ = q.reply(reply_key.clone(), bytes).wait();
            }
        })
        .wait()
        .map_err(zerr("zenoh queryable"))
}

/// Ask agent j for its beacon of step k; the reply (if any) comes into
/// `tx` as a beacon published by the reply key's last segment, counted in
/// `answered`.
fn ask_beacon(
    session: &Session,
    run: &str,
    (j, k): (usize, u64),
    timeout: Duration,
    tx: Sender<Event<Received>>,
    answered: Arc<AtomicU64>,
) -> Result<(), BusError> {
    session
        .get(format!("{}?k={k}", key(run, &format!("beacon-of/{j}"))))
        .callback(move |reply| {
            if let Ok(s) = reply.result() {
                answered.fetch_add(1, Ordering::Relaxed);
                let _ = tx.send(Event::Got(beacon_of(s)));
            }
        })
        .timeout(timeout)
        .wait()
        .map_err(zerr("zenoh query"))
}

/// A beacon sample (pushed or a reply), its publisher from its key.
fn beacon_of(s: &Sample) -> Received {
    Received::Beacon {
        publisher: agent_id(sender(s)),
        msg: BeaconMsg::decode(&s.payload().to_bytes()),
    }
}

/// A beacon subscriber on `k` into `tx`.
fn beacon_subscriber(
    session: &Session,
    k: String,
    tx: Sender<Event<Received>>,
) -> Result<Subscriber<()>, BusError> {
    session
        .declare_subscriber(k)
        .callback(move |s| {
            let _ = tx.send(Event::Got(beacon_of(&s)));
        })
        .wait()
        .map_err(zerr("zenoh subscriber"))
}

impl ZenohAgent {
    /// Open the session, declare the subscribers, and wait (start-up
    /// timeout) until target-sim's done subscriber is known, so that our
    /// ready message is not published into the void.
    pub fn open(settings: &Settings, run: &str, id: usize) -> Result<Self, BusError> {
        let z = zenoh_settings(settings);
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
                config("peer", &[z.locator(&z.agents[id])], &connect, who.as_ref())?
            }
            ZenohMode::Client => config("client", &[], &[sim], who.as_ref())?,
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
        subscribe(key(run, &format!("share/{id}/*")), |s| Received::Share {
            publisher: agent_id(sender(s)),
            msg: ShareMsg::decode(&s.payload().to_bytes()),
        })?;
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
            (BeaconPorts::Cells(_), None) => Err(BusError::Ipc {
                what: "beacon".into(),
                detail: "a run with beacon cells sent a beacon without a cell".into(),
            }),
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
    fn fetch_beacons(&mut self, k: u64, peers: u64, timeout: Duration) -> Result<(), BusError> {
        let BeaconPorts::Cells(c) = &mut self.beacons else {
            return Ok(());
        };
        for j in (0..64).filter(|&j| peers >> j & 1 == 1) {
            let (tx, answered) = (self.inbox.tx.clone(), c.answered.clone());
            ask_beacon(&self.session, &self.run, (j, k), timeout, tx, answered)?;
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
    fn finish(&mut self, timeout: Duration) -> Result<(), BusError> {
        self.inbox.until_unmatched(&self.done_pub, timeout)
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
        let z = zenoh_settings(settings);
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
        let session = open_session(config(mode, &listen, &[], who.as_ref())?)?;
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

    /// A free loopback TCP endpoint (the kernel's pick, released).
    fn loopback() -> String {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        format!("tcp/127.0.0.1:{}", l.local_addr().unwrap().port())
    }

    /// Two peer sessions, `b` listening and `a` connected to it, and an
    /// inbox of `a`'s that has seen a subscriber `b` declared after
    /// whatever `declare` declares there: declarations cross one link in
    /// order, so `a` then knows `b`'s (as the connect phase orders them).
    fn pair(declare: impl FnOnce(&Session)) -> (Session, Session, Inbox<Received>) {
        let at = loopback();
        let b =
            open_session(config("peer", std::slice::from_ref(&at), &[], None).unwrap()).unwrap();
        let a = open_session(config("peer", &[], &[at], None).unwrap()).unwrap();
        declare(&b);
        let mut inbox = Inbox::new();
        let p = publisher(&a, key("r-1", "share/2/0")).unwrap();
        std::mem::forget(
            b.declare_subscriber(key("r-1", "share/2/*"))
                .callback(|_| {})
                .wait()
                .unwrap(),
        );
        assert!(
            inbox
                .until_matched(std::iter::once(&p), Duration::from_secs(20))
                .unwrap()
        );
        (a, b, inbox)
    }

    /// The beacons that come within `timeout` (at least one, unless none
    /// does), with their publishers. Other events (a matching status
    /// changed) do not end the wait.
    fn beacons_in(inbox: &mut Inbox<Received>, timeout: Duration) -> Vec<(Option<u32>, BeaconMsg)> {
        let deadline = Instant::now() + timeout;
        let mut got = Vec::new();
        loop {
            inbox.drain(&mut |r| {
                if let Received::Beacon { publisher, msg } = r {
                    got.push((publisher, msg.unwrap()));
                }
            });
            let now = Instant::now();
            if !got.is_empty() || now >= deadline {
                return got;
            }
            inbox.wait(deadline - now);
        }
    }

    /// The guarantee behind zenoh's cells: agent 2 holds its recent
    /// beacons and answers `beacon-of/2?k=…` with the one of that step, as
    /// published by 2 (the reply key's last segment); a step it does not
    /// hold gets no reply.
    #[test]
    fn a_beacon_the_push_did_not_bring_is_had_by_asking() {
        let recent = Recent::default();
        let beacon = |k| BeaconMsg {
            sender: 2,
            k,
            position: [1.5, -2.0],
            ..BeaconMsg::default()
        };
        for k in 3..=8 {
            recent.push(k, beacon(k).encode());
        }
        let mut held = None;
        let (a, _b, mut inbox) = pair(|b| {
            held = Some(declare_beacon_queryable(b, "r-1", 2, recent.clone()).unwrap());
        });
        let long = Duration::from_secs(10);
        let n = Arc::new(AtomicU64::new(0));
        ask_beacon(&a, "r-1", (2, 7), long, inbox.tx.clone(), n.clone()).unwrap();
        assert_eq!(beacons_in(&mut inbox, long), vec![(Some(2), beacon(7))]);
        // Only the last Recent::KEEP = 4 steps (5 … 8) are held.
        for k in [4, 9] {
            let short = Duration::from_secs(2);
            ask_beacon(&a, "r-1", (2, k), short, inbox.tx.clone(), n.clone()).unwrap();
        }
        ask_beacon(&a, "r-1", (2, 5), long, inbox.tx.clone(), n.clone()).unwrap();
        assert_eq!(beacons_in(&mut inbox, long), vec![(Some(2), beacon(5))]);
        // ... and nothing for 4 or 9, whose queries end at 2 s.
        let after = Duration::from_millis(2500);
        assert_eq!(beacons_in(&mut inbox, after), vec![]);
        assert_eq!(n.load(Ordering::Relaxed), 2, "replies counted");
    }

    /// A cell's key: a beacon agent 2 puts into cell (−1, 3) reaches a
    /// subscriber of that cell as 2's, and not one of cell (1, 3).
    #[test]
    fn a_cell_key_carries_the_cell_and_the_publisher() {
        assert_eq!(cell_key("r-1", [-1, 3], "2"), "colro/r-1/beacon/-1/3/2");
        let (a, b, mut inbox) = pair(|_| {});
        let here = beacon_subscriber(&a, cell_key("r-1", [-1, 3], "*"), inbox.tx.clone()).unwrap();
        let there = beacon_subscriber(&a, cell_key("r-1", [1, 3], "*"), inbox.tx.clone()).unwrap();
        let p = publisher(&b, cell_key("r-1", [-1, 3], "2")).unwrap();
        let mut b_inbox: Inbox<Received> = Inbox::new();
        assert!(
            b_inbox
                .until_matched(std::iter::once(&p), Duration::from_secs(20))
                .unwrap()
        );
        let msg = BeaconMsg {
            sender: 2,
            k: 1,
            ..BeaconMsg::default()
        };
        put(&p, &msg).unwrap();
        let long = Duration::from_secs(10);
        assert_eq!(beacons_in(&mut inbox, long), vec![(Some(2), msg)]);
        // Once: the other cell's subscriber did not get it too.
        assert_eq!(beacons_in(&mut inbox, Duration::from_millis(500)), vec![]);
        drop((here, there));
    }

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

    /// zenoh itself accepts the access control we build: the config's
    /// fields, and at open every list present, the ids unique, every
    /// policy's rules and subjects defined. A path with a quote stays one
    /// string.
    #[test]
    fn the_access_control_is_one_zenoh_accepts() {
        for rules in [acl("r-1", 3), router_acl("r-1")] {
            let mut c = config("peer", &[], &[], None).unwrap();
            c.insert_json5("access_control", &rules).unwrap();
            drop(open_session(c).unwrap());
        }
        // ... and checks it: a policy naming a subject that is not there
        // makes the open fail.
        let broken =
            acl("r-1", 3).replacen("subjects: [\"agent-0\"]", "subjects: [\"agent-9\"]", 1);
        assert_ne!(broken, acl("r-1", 3));
        let mut c = config("peer", &[], &[], None).unwrap();
        c.insert_json5("access_control", &broken).unwrap();
        assert!(open_session(c).is_err());
        let text = acl("r-1", 3);
        for j in 0..3 {
            for k in ["share/*", "beacon/*/*", "beacon-of"] {
                assert!(
                    text.contains(&format!("\"colro/r-1/{k}/{j}\"")),
                    "{k}/{j}: {text}"
                );
            }
        }
        assert_eq!(json_str("a\"b\\c"), r#""a\"b\\c""#);
    }
}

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
//! iceoryx2 node's name. Without `[zenoh.tls]` a host that reaches an
//! endpoint can publish on any key. With it, every link is QUIC (TLS 1.3)
//! with a certificate on both sides, chained to the run's CA, and every process
//! runs zenoh's access control (`acl` below): a put is accepted only from the
//! neighbour whose certificate's common name is the key's publisher
//! (`agent-<j>` for `.../<j>`, `target-sim`), so that the key's last
//! segment is authenticated as the iceoryx2 node's name is. Payloads
//! travel in the checked byte layout of [`crate::wire`].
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
use colro_core::step::cells::Cell;
use colro_core::transport::{TARGET_SIM_NAME, TlsSettings, ZenohMode, ZenohSettings, agent_name};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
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
         rules: [{{id: \"router\", messages: [\"put\", \"declare_subscriber\"], \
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
/// * ingress put on `colro/<run>/beacon/<j>`, `share/*/<j>`, `done/<j>`
///   only from `agent-<j>`; on `sense/*/target-sim` only from `target-sim`;
/// * ingress subscriber declarations, and egress puts and subscriber
///   declarations, on `colro/<run>/**` from and to the swarm's names only
///   (without them nothing flows: a publisher sends only to neighbours
///   whose subscriptions it accepted).
///
/// Anything else — another run's keys, deletes, queries, liveliness — is
/// denied, and a neighbour whose name is none of these (no certificate
/// gets this far without one from the run's CA) matches no subject.
fn acl(run: &str, n: usize) -> String {
    let names: Vec<String> = std::iter::once(TARGET_SIM_NAME.to_string())
        .chain((0..n).map(agent_name))
        .collect();
    let q = |s: &str| format!("\"{s}\"");
    let mut rules = vec![
        format!(
            "{{id: \"swarm_out\", messages: [\"put\", \"declare_subscriber\"], flows: [\"egress\"], \
             permission: \"allow\", key_exprs: [\"colro/{run}/**\"]}}"
        ),
        format!(
            "{{id: \"swarm_subs\", messages: [\"declare_subscriber\"], flows: [\"ingress\"], \
             permission: \"allow\", key_exprs: [\"colro/{run}/**\"]}}"
        ),
        format!(
            "{{id: \"pub_target_sim\", messages: [\"put\"], flows: [\"ingress\"], \
             permission: \"allow\", key_exprs: [\"colro/{run}/sense/*/{TARGET_SIM_NAME}\"]}}"
        ),
    ];
    let mut policies = vec![
        format!(
            "{{rules: [\"swarm_out\", \"swarm_subs\"], subjects: [{}]}}",
            names.iter().map(|s| q(s)).collect::<Vec<_>>().join(", ")
        ),
        format!("{{rules: [\"pub_target_sim\"], subjects: [\"{TARGET_SIM_NAME}\"]}}"),
    ];
    for j in 0..n {
        rules.push(format!(
            "{{id: \"pub_agent_{j}\", messages: [\"put\"], flows: [\"ingress\"], permission: \"allow\", \
             key_exprs: [\"colro/{run}/beacon/{j}\", \"colro/{run}/share/*/{j}\", \"colro/{run}/done/{j}\"]}}"
        ));
        policies.push(format!(
            "{{rules: [\"pub_agent_{j}\"], subjects: [\"{}\"]}}",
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

    /// One key per sender, whatever the cell: every agent subscribes to
    /// all of them (docs/protocol.md, "Neighbourhoods").
    fn send_beacon(&mut self, _cell: Option<Cell>, msg: &BeaconMsg) -> Result<(), BusError> {
        put(&self.beacon_pub, msg)
    }

    fn beacon_cells(&mut self, _listen: &[Cell], _speak: &[Cell]) -> Result<(), BusError> {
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
            assert!(
                text.contains(&format!("\"colro/r-1/share/*/{j}\"")),
                "{text}"
            );
        }
        assert_eq!(json_str("a\"b\\c"), r#""a\"b\\c""#);
    }
}

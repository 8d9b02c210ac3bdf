//! The wire contract of colro, in one place: the `#[repr(C)]` zero-copy
//! payloads, the service names under a run id, and the one function per
//! service that opens it with limits sized for the swarm — so every process
//! of a run agrees on them (iceoryx2 fixes a service's limits when it is
//! first created).
//!
//! Services of run `R` with `n` UAVs (docs/protocol.md):
//!
//! | service             | payload       | publishers      | subscribers |
//! |---------------------|---------------|-----------------|-------------|
//! | `colro/R/sense/i`   | [`SenseMsg`]  | target-sim      | agent i     |
//! | `colro/R/beacon`    | [`BeaconMsg`] | every agent     | every agent |
//! | `colro/R/share/i`   | [`ShareMsg`]  | agents linked to i | agent i  |
//! | `colro/R/done`      | [`DoneMsg`]   | every agent     | target-sim  |
//! | `colro/R/wake/i`    | event         | anyone sending to i | agent i |
//! | `colro/R/wake/sim`  | event         | every agent     | target-sim  |
//!
//! `share/i` is agent i's inbox: a measurement is published only on the
//! inbox of a peer with an active link, so an inactive link carries nothing.
//! Each process has one listener (`wake/…`) and blocks on it; a sender
//! publishes, then notifies the receiver's wake service.

pub mod bus;
pub mod ipc_bus;
pub mod records;
pub mod wire;
#[cfg(feature = "zenoh")]
pub mod zenoh_bus;

use core::time::Duration;
use iceoryx2::prelude::Path;

use colro_core::AgentSet;
use colro_core::config::{MAX_AGENTS, MAX_TARGETS};
use colro_core::linalg::{Cov, Mat2, State, Vec2};
use colro_core::step::{Beacon, Done, Fix, Sense, Share, SharedFix, SharedTrack};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

/// Ports (and nodes) beyond the swarm's own on every service: room for a
/// monitor or the fault tests' rogue processes, so that none of them ever
/// takes a legitimate slot.
pub const SPARE_PORTS: usize = 4;

/// Samples a subscriber keeps per publisher connection. A step delivers one
/// message per connection; the rest absorbs early messages of the next step
/// and VM stalls (DEVELOPERS.md measured tens of ms), with the oldest
/// overwritten only after 16 unread messages from one sender.
pub const SUBSCRIBER_BUFFER: usize = 16;

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("colro_core::WireFix")]
pub struct WireFix {
    pub target: u32,
    pub _pad: u32,
    pub z: [f64; 2],
    /// Row-major R (unused in a [`SenseMsg`]).
    pub r: [f64; 4],
}

/// What a [`SenseMsg`] carries: on the wire its `kind` as a `u32`,
/// decoded with [`TryFrom`] where it arrives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum SenseKind {
    /// The measurements of step `k`.
    Fixes = 1,
    /// The connect phase's start (docs/protocol.md, "Start-up"): every
    /// agent in `peers` is up, so every subscriber of the run exists.
    Connect = 2,
}

impl TryFrom<u32> for SenseKind {
    type Error = WireError;
    fn try_from(v: u32) -> Result<Self, WireError> {
        match v {
            1 => Ok(SenseKind::Fixes),
            2 => Ok(SenseKind::Connect),
            _ => Err(WireError::Kind(v)),
        }
    }
}

/// target-sim → agent i: its measurements at step k, or (once, before step
/// 0) the start of the connect phase.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("colro_core::SenseMsg")]
pub struct SenseMsg {
    pub k: u64,
    pub count: u32,
    /// A [`SenseKind`].
    pub kind: u32,
    /// With [`SenseKind::Connect`]: bit j, agent j is up; with
    /// [`SenseKind::Fixes`]: bit j, the agent hears agent j's beacon at
    /// step k (`colro_core::step::heard`).
    pub peers: u64,
    pub fixes: [WireFix; MAX_TARGETS],
    /// The UAV's position and velocity as the system last knew them (its own
    /// report): what a restarted agent resumes from (a GPS fix).
    pub position: [f64; 2],
    pub velocity: [f64; 2],
}

/// Every agent → every agent, once per step.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("colro_core::BeaconMsg")]
pub struct BeaconMsg {
    pub sender: u32,
    pub _pad: u32,
    pub k: u64,
    pub position: [f64; 2],
    pub velocity: [f64; 2],
    pub energy_left: f64,
    /// Bit j: a link with j requested for step k.
    pub requests: u64,
    /// Bit l: the sender follows target l from k on (0: none chosen yet).
    pub targets: u64,
    /// The part of `targets` it follows only to keep them covered.
    pub held: u64,
    /// Its announced plan: the centroid it flies toward, and its velocity.
    pub centroid: [f64; 2],
    pub centroid_velocity: [f64; 2],
    /// Per target id, the position trace of its estimate (0: none).
    pub picture: [f64; MAX_TARGETS],
}

/// Agent → a linked peer's inbox: the sender's measurements at step k.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("colro_core::ShareMsg")]
pub struct ShareMsg {
    pub sender: u32,
    pub count: u32,
    pub k: u64,
    pub fixes: [WireFix; MAX_TARGETS],
}

/// What a [`DoneMsg`] reports: on the wire its `kind` as a `u32`, decoded
/// with [`TryFrom`] where it arrives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum DoneKind {
    /// Ports are up; `position` is the start position.
    Ready = 1,
    /// Step `k` is over; `position` is where the UAV is at k+1.
    Done = 2,
    /// The connect phase is over for this agent: its beacon of step 0 went
    /// to every peer that is up, and it has theirs (or waited them out).
    Connected = 3,
}

impl TryFrom<u32> for DoneKind {
    type Error = WireError;
    fn try_from(v: u32) -> Result<Self, WireError> {
        match v {
            1 => Ok(DoneKind::Ready),
            2 => Ok(DoneKind::Done),
            3 => Ok(DoneKind::Connected),
            _ => Err(WireError::Kind(v)),
        }
    }
}

/// Agent → target-sim.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("colro_core::DoneMsg")]
pub struct DoneMsg {
    pub sender: u32,
    /// A [`DoneKind`].
    pub kind: u32,
    pub k: u64,
    pub position: [f64; 2],
    pub velocity: [f64; 2],
}

impl DoneMsg {
    /// What it reports, if its kind is one of [`DoneKind`]'s.
    pub fn kind(&self) -> Result<DoneKind, WireError> {
        DoneKind::try_from(self.kind)
    }
}

/// One track in a [`TrackShareMsg`]: the sender's posterior of a target
/// after step `k`, its covariance's upper triangle row by row.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("colro_core::WireTrack")]
pub struct WireTrack {
    pub target: u32,
    pub _pad: u32,
    pub k: u64,
    pub mean: [f64; 6],
    pub cov: [f64; 21],
}

/// Agent → a linked peer's inbox with track fusion (`[fusion] mode =
/// "tracks"`): the measurement message and the sender's tracks the peer
/// lacks. Its own service (`tshare/i`) and payload tag: a run with tracks
/// never mixes it with [`ShareMsg`].
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("colro_core::TrackShareMsg")]
pub struct TrackShareMsg {
    pub share: ShareMsg,
    pub track_count: u32,
    pub _pad: u32,
    pub tracks: [WireTrack; MAX_TARGETS],
}

/// Wire size of one measurement message, for the byte counters.
pub const SHARE_BYTES: u64 = core::mem::size_of::<ShareMsg>() as u64;

/// Wire size of one track a share carries, for the byte counters (a
/// [`TrackShareMsg`]'s slots: what is counted is the measurement message
/// and the tracks it holds, as a radio would send them).
pub const TRACK_BYTES: u64 = core::mem::size_of::<WireTrack>() as u64;

/// The sizes the step's byte counters count.
pub const WIRE_SIZES: colro_core::step::WireSizes = colro_core::step::WireSizes {
    share: SHARE_BYTES,
    track: TRACK_BYTES,
};

// ---- conversions between the wire and colro's step types -------------------

fn mat_from(r: &[f64; 4]) -> Mat2 {
    Mat2::new(r[0], r[1], r[2], r[3])
}

fn mat_to(r: &Mat2) -> [f64; 4] {
    [r[(0, 0)], r[(0, 1)], r[(1, 0)], r[(1, 1)]]
}

/// A payload whose fixed-size fields do not describe a valid message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error("count {0} exceeds the {MAX_TARGETS} slots")]
    Count(u32),
    #[error("kind {0} is not one of the message's kinds")]
    Kind(u32),
    #[error("{got} bytes where the layout has {expected}")]
    Length { expected: usize, got: usize },
    #[error("not a colro message (bad magic)")]
    Magic,
    #[error("layout version {0}, not this build's")]
    Version(u16),
    #[error("payload tag {0} is not this message's")]
    Tag(u16),
}

impl SenseMsg {
    pub fn from_sense(s: &Sense, position: Vec2, velocity: Vec2) -> Self {
        let mut fixes = [WireFix::default(); MAX_TARGETS];
        for (w, f) in fixes.iter_mut().zip(&s.fixes) {
            *w = WireFix {
                target: f.target,
                _pad: 0,
                z: f.z.into(),
                r: [0.0; 4],
            };
        }
        SenseMsg {
            k: s.k,
            count: s.fixes.len().min(MAX_TARGETS) as u32,
            kind: SenseKind::Fixes as u32,
            peers: s.heard.bits(),
            fixes,
            position: position.into(),
            velocity: velocity.into(),
        }
    }
    /// The connect phase's start: `peers` are the agents up.
    pub fn connect(peers: AgentSet) -> Self {
        SenseMsg {
            k: 0,
            count: 0,
            kind: SenseKind::Connect as u32,
            peers: peers.bits(),
            fixes: [WireFix::default(); MAX_TARGETS],
            position: [0.0; 2],
            velocity: [0.0; 2],
        }
    }
    /// What it carries, if its kind is one of [`SenseKind`]'s.
    pub fn kind(&self) -> Result<SenseKind, WireError> {
        SenseKind::try_from(self.kind)
    }
    /// The measurements, if this is a [`SenseKind::Fixes`] message.
    pub fn to_sense(&self) -> Result<Sense, WireError> {
        if self.kind()? != SenseKind::Fixes {
            return Err(WireError::Kind(self.kind));
        }
        let n = self.count as usize;
        if n > MAX_TARGETS {
            return Err(WireError::Count(self.count));
        }
        Ok(Sense {
            k: self.k,
            fixes: self.fixes[..n]
                .iter()
                .map(|w| Fix {
                    target: w.target,
                    z: Vec2::from(w.z),
                })
                .collect(),
            heard: AgentSet::from_bits(self.peers),
        })
    }
}

impl BeaconMsg {
    pub fn from_beacon(b: &Beacon) -> Self {
        BeaconMsg {
            sender: b.sender,
            _pad: 0,
            k: b.k,
            position: b.position.into(),
            velocity: b.velocity.into(),
            energy_left: b.energy_left,
            requests: b.requests.bits(),
            targets: b.targets,
            held: b.held,
            centroid: b.centroid.into(),
            centroid_velocity: b.centroid_velocity.into(),
            picture: b.picture,
        }
    }
    pub fn to_beacon(&self) -> Beacon {
        Beacon {
            sender: self.sender,
            k: self.k,
            position: Vec2::from(self.position),
            velocity: Vec2::from(self.velocity),
            energy_left: self.energy_left,
            requests: AgentSet::from_bits(self.requests),
            targets: self.targets,
            held: self.held,
            centroid: Vec2::from(self.centroid),
            centroid_velocity: Vec2::from(self.centroid_velocity),
            picture: self.picture,
        }
    }
}

impl ShareMsg {
    pub fn from_share(s: &Share) -> Self {
        let mut fixes = [WireFix::default(); MAX_TARGETS];
        for (w, f) in fixes.iter_mut().zip(&s.fixes) {
            *w = WireFix {
                target: f.target,
                _pad: 0,
                z: f.z.into(),
                r: mat_to(&f.r),
            };
        }
        ShareMsg {
            sender: s.sender,
            count: s.fixes.len().min(MAX_TARGETS) as u32,
            k: s.k,
            fixes,
        }
    }
    pub fn to_share(&self) -> Result<Share, WireError> {
        let n = self.count as usize;
        if n > MAX_TARGETS {
            return Err(WireError::Count(self.count));
        }
        Ok(Share {
            sender: self.sender,
            k: self.k,
            fixes: self.fixes[..n]
                .iter()
                .map(|w| SharedFix {
                    target: w.target,
                    z: Vec2::from(w.z),
                    r: mat_from(&w.r),
                })
                .collect(),
            tracks: Vec::new(),
        })
    }
}

impl WireTrack {
    fn from_track(t: &SharedTrack) -> Self {
        let mut cov = [0.0; 21];
        let mut n = 0;
        for r in 0..6 {
            for c in r..6 {
                cov[n] = t.cov[(r, c)];
                n += 1;
            }
        }
        WireTrack {
            target: t.target,
            _pad: 0,
            k: t.k,
            mean: t.mean.into(),
            cov,
        }
    }

    /// The track, its covariance symmetric by construction.
    fn to_track(self) -> SharedTrack {
        let mut cov = Cov::zeros();
        let mut n = 0;
        for r in 0..6 {
            for c in r..6 {
                cov[(r, c)] = self.cov[n];
                cov[(c, r)] = self.cov[n];
                n += 1;
            }
        }
        SharedTrack {
            target: self.target,
            k: self.k,
            mean: State::from(self.mean),
            cov,
        }
    }
}

impl TrackShareMsg {
    /// The share's fixes and tracks (at most [`MAX_TARGETS`] of each: a
    /// share holds one track per target).
    pub fn from_share(s: &Share) -> Self {
        let mut tracks = [WireTrack::default(); MAX_TARGETS];
        for (w, t) in tracks.iter_mut().zip(&s.tracks) {
            *w = WireTrack::from_track(t);
        }
        TrackShareMsg {
            share: ShareMsg::from_share(s),
            track_count: s.tracks.len().min(MAX_TARGETS) as u32,
            _pad: 0,
            tracks,
        }
    }
    pub fn to_share(&self) -> Result<Share, WireError> {
        let n = self.track_count as usize;
        if n > MAX_TARGETS {
            return Err(WireError::Count(self.track_count));
        }
        let mut s = self.share.to_share()?;
        s.tracks = self.tracks[..n].iter().map(|t| t.to_track()).collect();
        Ok(s)
    }
}

impl DoneMsg {
    pub fn from_done(d: &Done) -> Self {
        DoneMsg {
            sender: d.sender,
            kind: DoneKind::Done as u32,
            k: d.k,
            position: d.position.into(),
            velocity: d.velocity.into(),
        }
    }
}

// ---- the host's clock -------------------------------------------------------

/// The host's monotonic clock (`CLOCK_MONOTONIC`), µs: one clock for every
/// process of the host, so that the timing files of target-sim and the
/// agents can be laid side by side (`colro bench step`'s hops). Not part of
/// any deterministic trace.
pub fn host_clock_us() -> u64 {
    clock_us(libc::CLOCK_MONOTONIC, "CLOCK_MONOTONIC")
}

/// This process's CPU time so far (user + system, all threads), µs: the
/// timing files' `cpu_us`. Not part of any deterministic trace.
pub fn process_cpu_us() -> u64 {
    clock_us(libc::CLOCK_PROCESS_CPUTIME_ID, "CLOCK_PROCESS_CPUTIME_ID")
}

fn clock_us(clock: libc::clockid_t, name: &str) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer;
    // both clocks exist on every Linux.
    let rc = unsafe { libc::clock_gettime(clock, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime({name})");
    ts.tv_sec as u64 * 1_000_000 + ts.tv_nsec as u64 / 1_000
}

// ---- who sent it ------------------------------------------------------------

/// The node name of agent `i`: a message claiming to come from agent i must
/// be published by the node of this name.
pub fn agent_node_name(i: usize) -> String {
    format!("agent-{i}")
}

/// Maps the iceoryx2 node that published a sample to the agent id it
/// belongs to, by the node's name (`agent-<i>`), so that a message whose
/// claimed sender is not its publisher is rejected as spoofed. A restarted
/// agent has a new node of the same name and is recognized again. This stops
/// injection by any process that is not an agent node; a hostile process on
/// the same host that names its node `agent-<i>` is beyond what shared memory
/// can tell apart (that would need signed messages).
pub struct Identities {
    config: Config,
    known: std::collections::HashMap<u128, String>,
}

/// The node name of target-sim.
pub const TARGET_SIM_NODE: &str = "target-sim";

impl Identities {
    pub fn new(node: &Node<ipc::Service>) -> Self {
        Identities {
            config: node.config().clone(),
            known: std::collections::HashMap::new(),
        }
    }

    /// The name of the live node `node_id`, if it has one.
    pub fn name_of(&mut self, node_id: u128) -> Option<&str> {
        if !self.known.contains_key(&node_id) {
            // One listing learns every live node, not just this one: the
            // first beacons of a swarm come from n − 1 new nodes at once,
            // and a listing per node (each reading every node's files) took
            // 64 agents tens of seconds in the connect phase.
            let known = &mut self.known;
            let _ = Node::<ipc::Service>::list(&self.config, |state| {
                if let NodeState::Alive(view) = &state
                    && let Some(d) = view.details().as_ref()
                {
                    known
                        .entry(view.id().value())
                        .or_insert_with(|| d.name().as_str().to_string());
                }
                CallbackProgression::Continue
            });
            // Only what was found is cached: a node seen before it
            // registered its details is looked up again next time.
        }
        self.known.get(&node_id).map(String::as_str)
    }

    /// The agent id of the node `node_id`, or None if it is no agent's.
    pub fn agent_of(&mut self, node_id: u128) -> Option<u32> {
        self.name_of(node_id)?.strip_prefix("agent-")?.parse().ok()
    }

    /// Whether `node_id` is the run's target-sim.
    pub fn is_target_sim(&mut self, node_id: u128) -> bool {
        self.name_of(node_id) == Some(TARGET_SIM_NODE)
    }
}

/// The node id of a received sample's publisher.
pub fn publisher_node<T: core::fmt::Debug + ZeroCopySend>(
    sample: &iceoryx2::sample::Sample<ipc::Service, T, ()>,
) -> u128 {
    sample.header().node_id().value()
}

// ---- services --------------------------------------------------------------

/// Errors opening the run's services.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("run id `{0}` must be 1–24 characters of [a-z0-9-]")]
    RunId(String),
    /// An iceoryx2 operation that failed, with iceoryx2's error.
    #[error("{what}")]
    Ipc {
        what: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A zenoh operation that failed, with zenoh's error.
    #[error("{what}")]
    Zenoh {
        what: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A beacon without a cell in a run with beacon cells (the caller's
    /// bug: every beacon of such a run goes to its sender's cell).
    #[error("a run with beacon cells sent a beacon without a cell")]
    NoCell,
    #[error("this build has no zenoh transport: rebuild with `--features zenoh`")]
    NoZenoh,
    /// A `[zenoh.tls]` file that cannot be read, or a certificate that is
    /// not the process's.
    #[error("[zenoh.tls] {what} `{path}`: {detail}")]
    TlsFile {
        /// The key under `[zenoh.tls]` that names the file.
        key: &'static str,
        what: String,
        path: String,
        detail: String,
    },
}

/// An error and each of its causes, `: `-separated (as anyhow's `{:#}`).
pub fn with_causes(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        out.push_str(": ");
        out.push_str(&c.to_string());
        cause = c.source();
    }
    out
}

/// `map_err` for an iceoryx2 call: the operation, and iceoryx2's error as
/// the source.
pub(crate) fn ipc_error<E: std::error::Error + Send + Sync + 'static>(
    what: impl Into<String>,
) -> impl FnOnce(E) -> BusError {
    let what = what.into();
    move |e| BusError::Ipc {
        what,
        source: Box::new(e),
    }
}

/// Check a run id: it becomes part of file and service names.
pub fn check_run_id(run: &str) -> Result<(), BusError> {
    let ok = !run.is_empty()
        && run.len() <= 24
        && run
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(BusError::RunId(run.into()))
    }
}

/// The iceoryx2 file prefix of a run: every shared-memory file of the run
/// starts with it, which isolates runs and lets `colro clean` find them.
pub fn prefix(run: &str) -> String {
    format!("colro_{run}_")
}

fn run_config(run: &str) -> Result<Config, BusError> {
    check_run_id(run)?;
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(prefix(run).as_bytes()).map_err(ipc_error("iceoryx2 prefix"))?;
    // No dead-node scans on every open, node creation and node drop: a scan
    // checks the liveness of every node attached to the service, so n
    // agents opening n inboxes cost O(n³) checks (64 agents: most of a
    // 17 s start-up). A run's ids are fresh, so only a restarted agent can
    // meet a dead node of its run, and it cleans up once
    // ([`cleanup_dead_nodes`]); `colro clean` removes what a killed run left.
    config.global.service.cleanup_dead_nodes_on_open = false;
    config.global.node.cleanup_dead_nodes_on_creation = false;
    config.global.node.cleanup_dead_nodes_on_destruction = false;
    if let Some(root) = root() {
        config
            .global
            .set_root_path(&Path::new(root.as_bytes()).map_err(ipc_error("iceoryx2 root path"))?);
    }
    Ok(config)
}

/// Where iceoryx2 keeps the files that are not shared memory (a node's
/// details and a tag file per port, the services' static configs): on
/// Linux in tmpfs beside the segments, not iceoryx2's default /tmp/iceoryx2,
/// which is on disk on many machines (ext4 here). At n = 64 a run creates
/// ~4,200 port tags at start-up; on ext4 the inode allocator was most of
/// the start-up's system time (docs/scaling.md). One directory per user:
/// iceoryx2 makes it readable by its owner's group only, so a directory
/// shared by users would lock out all but the first.
pub fn root() -> Option<String> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: getuid has no preconditions and cannot fail.
        let uid = unsafe { libc::getuid() };
        Some(format!("/dev/shm/colro-iceoryx2-{uid}/"))
    }
    #[cfg(not(target_os = "linux"))]
    {
        None
    }
}

/// How many of run `run`'s iceoryx2 nodes are alive, and how many are dead
/// (their process is gone; iceoryx2's own liveness check).
pub fn nodes_of(run: &str) -> Result<(usize, usize), BusError> {
    let config = run_config(run)?;
    let (mut alive, mut dead) = (0, 0);
    Node::<ipc::Service>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => alive += 1,
            NodeState::Dead(_) => dead += 1,
            // Inaccessible or undefined: counted as alive, so that nothing
            // of a run we cannot see into is ever removed.
            _ => alive += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(ipc_error("listing iceoryx2 nodes"))?;
    Ok((alive, dead))
}

/// Remove what the run's dead nodes left (ports, connections): for a
/// restarted agent, whose old node died with its ports still registered.
/// Returns how many dead nodes were cleaned up.
pub fn cleanup_dead_nodes(node: &Node<ipc::Service>) -> u64 {
    node.try_cleanup_dead_nodes().cleanups
}

/// The node of one process of run `run` (its own iceoryx2 prefix).
pub fn node(run: &str, name: &str) -> Result<Node<ipc::Service>, BusError> {
    let config = run_config(run)?;
    let node_name = NodeName::new(name).map_err(ipc_error("node name"))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&config)
        // Our processes handle SIGINT/SIGTERM themselves (they end the run).
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(ipc_error("iceoryx2 node"))
}

fn name(run: &str, suffix: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(&format!("colro/{run}/{suffix}"))
        .map_err(ipc_error(format!("service name {suffix}")))
}

/// Nodes that may attach to any one service: the swarm, target-sim, a
/// restarted agent's new node beside its dead one, and the spares.
fn max_nodes(n: usize) -> usize {
    n + 2 + SPARE_PORTS
}

pub(crate) type Pubsub<T> = publish_subscribe::PortFactory<ipc::Service, T, ()>;
type Event = event::PortFactory<ipc::Service>;

fn pubsub<T: core::fmt::Debug + ZeroCopySend>(
    node: &Node<ipc::Service>,
    run: &str,
    suffix: &str,
    n: usize,
    publishers: usize,
    subscribers: usize,
) -> Result<Pubsub<T>, BusError> {
    node.service_builder(&name(run, suffix)?)
        .publish_subscribe::<T>()
        .max_publishers(publishers + SPARE_PORTS)
        .max_subscribers(subscribers + SPARE_PORTS)
        .max_nodes(max_nodes(n))
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(ipc_error(format!("service {suffix}")))
}

/// `sense/i`: target-sim → agent i.
pub fn sense_service(
    node: &Node<ipc::Service>,
    run: &str,
    n: usize,
    i: usize,
) -> Result<Pubsub<SenseMsg>, BusError> {
    pubsub(node, run, &format!("sense/{i}"), n, 1, 1)
}

/// `beacon`: every agent → every agent.
pub fn beacon_service(
    node: &Node<ipc::Service>,
    run: &str,
    n: usize,
) -> Result<Pubsub<BeaconMsg>, BusError> {
    pubsub(node, run, "beacon", n, n, n)
}

/// `beacon/x/y`: the beacons sent from cell (x, y), read by the agents
/// near it (`uav.r-beacon`; `colro_core::step::cells`). Created by the
/// first agent to reach the cell, with the limits of the one beacon
/// service.
pub fn beacon_cell_service(
    node: &Node<ipc::Service>,
    run: &str,
    n: usize,
    cell: colro_core::step::cells::Cell,
) -> Result<Pubsub<BeaconMsg>, BusError> {
    pubsub(
        node,
        run,
        &format!("beacon/{}/{}", cell[0], cell[1]),
        n,
        n,
        n,
    )
}

/// `share/i`: agent i's measurement inbox.
pub fn share_service(
    node: &Node<ipc::Service>,
    run: &str,
    n: usize,
    i: usize,
) -> Result<Pubsub<ShareMsg>, BusError> {
    pubsub(node, run, &format!("share/{i}"), n, n, 1)
}

/// `tshare/i`: agent i's inbox with track fusion ([`TrackShareMsg`]).
pub fn track_share_service(
    node: &Node<ipc::Service>,
    run: &str,
    n: usize,
    i: usize,
) -> Result<Pubsub<TrackShareMsg>, BusError> {
    pubsub(node, run, &format!("tshare/{i}"), n, n, 1)
}

/// `done`: agents → target-sim.
pub fn done_service(
    node: &Node<ipc::Service>,
    run: &str,
    n: usize,
) -> Result<Pubsub<DoneMsg>, BusError> {
    pubsub(node, run, "done", n, n, 1)
}

/// Who a wake service belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wake {
    Agent(usize),
    Sim,
}

/// `wake/i` or `wake/sim`: the one event a process blocks on.
pub fn wake_service(
    node: &Node<ipc::Service>,
    run: &str,
    n: usize,
    who: Wake,
) -> Result<Event, BusError> {
    let suffix = match who {
        Wake::Agent(i) => format!("wake/{i}"),
        Wake::Sim => "wake/sim".to_string(),
    };
    node.service_builder(&name(run, &suffix)?)
        .event()
        .max_notifiers(max_nodes(n))
        .max_listeners(1 + SPARE_PORTS)
        .max_nodes(max_nodes(n))
        .open_or_create()
        .map_err(ipc_error(format!("service {suffix}")))
}

/// Block until the listener is notified or `timeout` passes; returns whether
/// anything arrived (notifications are coalesced: drain every subscriber
/// after a wake-up). A signal that interrupts the wait (SIGCONT after a
/// freeze, say) counts as a spurious wake-up: the caller re-checks and waits
/// again until its own deadline.
pub fn wait(
    listener: &iceoryx2::port::listener::Listener<ipc::Service>,
    timeout: Duration,
) -> Result<bool, BusError> {
    let mut any = false;
    match listener.timed_wait(|_| any = true, timeout) {
        Ok(_) => Ok(any),
        Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(false),
        Err(e) => Err(ipc_error("waiting on the wake event")(e)),
    }
}

const _: () = assert!(MAX_AGENTS <= 64, "link requests travel as a u64 bitmask");

#[cfg(test)]
mod tests {
    use super::*;

    /// The typed cause is kept: an iceoryx2 error is the source of the
    /// operation's, and the text names both.
    #[test]
    fn a_bus_error_keeps_its_cause() {
        let e = FileName::new(b"a/b")
            .map_err(ipc_error("iceoryx2 prefix"))
            .unwrap_err();
        let source = std::error::Error::source(&e).expect("a source");
        assert_eq!(e.to_string(), "iceoryx2 prefix");
        assert_eq!(
            with_causes(&e),
            format!("iceoryx2 prefix: {source}"),
            "{e:?}"
        );
    }

    #[test]
    fn kinds_decode_as_the_protocol_numbers_them() {
        // docs/protocol.md, "Services": sense 1 fixes, 2 connect; done 1
        // ready, 2 done, 3 connected; any other number is no kind.
        for (v, k) in [(1, SenseKind::Fixes), (2, SenseKind::Connect)] {
            assert_eq!(SenseKind::try_from(v), Ok(k));
            assert_eq!(k as u32, v);
        }
        let done = [
            (1, DoneKind::Ready),
            (2, DoneKind::Done),
            (3, DoneKind::Connected),
        ];
        for (v, k) in done {
            assert_eq!(DoneKind::try_from(v), Ok(k));
            assert_eq!(k as u32, v);
        }
        for v in [0, 3, 4, u32::MAX] {
            let done = DoneKind::try_from(v);
            assert_eq!(SenseKind::try_from(v), Err(WireError::Kind(v)));
            assert!(v == 3 || done == Err(WireError::Kind(v)));
        }
    }

    #[test]
    fn share_round_trips_through_the_wire_type() {
        let s = Share {
            sender: 2,
            k: 17,
            fixes: vec![SharedFix {
                target: 0,
                z: Vec2::new(1.5, -2.25),
                r: Mat2::new(4.0, 0.5, 0.5, 1.0),
            }],
            tracks: Vec::new(),
        };
        assert_eq!(ShareMsg::from_share(&s).to_share().unwrap(), s);
    }

    /// A track whose covariance has every upper-triangle entry different
    /// (row r, column c ≥ r: 10r + c + 1), so that a slot read from the
    /// wrong place shows.
    fn track(target: u32) -> SharedTrack {
        let mut cov = Cov::zeros();
        for r in 0..6 {
            for c in r..6 {
                let v = (10 * r + c + 1) as f64;
                cov[(r, c)] = v;
                cov[(c, r)] = v;
            }
        }
        SharedTrack {
            target,
            k: 16,
            mean: State::from([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
            cov,
        }
    }

    #[test]
    fn a_share_with_tracks_round_trips_through_its_wire_type() {
        let s = Share {
            sender: 1,
            k: 17,
            fixes: vec![SharedFix {
                target: 2,
                z: Vec2::new(3.0, 4.0),
                r: Mat2::new(2.0, 0.25, 0.25, 1.0),
            }],
            tracks: vec![track(0), track(2)],
        };
        let m = TrackShareMsg::from_share(&s);
        assert_eq!(m.track_count, 2);
        // Row 0 of the upper triangle, then row 1 from the diagonal on.
        assert_eq!(m.tracks[1].cov[..7], [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 12.0]);
        assert_eq!(m.to_share().unwrap(), s);
        // The measurement part is the plain share's.
        assert_eq!(m.share.to_share().unwrap().fixes, s.fixes);
    }

    #[test]
    fn a_count_beyond_the_slots_is_rejected() {
        let empty = Share {
            sender: 0,
            k: 0,
            fixes: vec![],
            tracks: vec![],
        };
        let mut m = ShareMsg::from_share(&empty);
        m.count = MAX_TARGETS as u32 + 1;
        assert_eq!(m.to_share(), Err(WireError::Count(m.count)));
        let mut t = TrackShareMsg::from_share(&empty);
        t.track_count = MAX_TARGETS as u32 + 1;
        assert_eq!(t.to_share(), Err(WireError::Count(t.track_count)));
    }

    #[test]
    fn run_ids_are_checked() {
        assert!(check_run_id("t-01").is_ok());
        for bad in ["", "UPPER", "a/b", "x".repeat(25).as_str()] {
            assert!(check_run_id(bad).is_err(), "{bad}");
        }
    }
}

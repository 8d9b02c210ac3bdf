//! The transport seam: what an agent and target-sim need from the wire,
//! whichever transport carries it (docs/protocol.md, "Transports").
//!
//! A process's endpoints are one value — an [`AgentBus`] or a [`SimBus`],
//! opened by `crate::open::open_agent` / `open_sim` from the launch file's
//! `transport` — with one method per protocol action: publish a beacon, a
//! share to peer j, a done, a measurement to agent i; open an inbox a step
//! ahead; drain what arrived, each message with its *authenticated
//! publisher*; block until something arrives. The agent and target-sim code
//! above it is the same for every transport; the payloads are the
//! `#[repr(C)]` types of this crate on every transport.
//!
//! Backends: [`crate::ipc_bus`] (iceoryx2, one host, the default) and, with
//! the `zenoh` feature, `crate::zenoh_bus` (across hosts).

use core::time::Duration;

use colro_core::AgentSet;
use colro_core::settings::Settings;
use colro_core::step::Share;
use colro_core::step::cells::Cell;

use crate::{BeaconMsg, DoneMsg, SenseMsg, WireError};

/// One message an agent received, with who published it as the transport
/// authenticated it — the iceoryx2 node's name, or the zenoh key
/// expression's sender segment — not as the payload claims. Judging the
/// claim against the publisher is the mailbox's job.
// A sense sample is moved once per step, as it was when a share was as
// large: boxing it would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Received {
    /// On the agent's `sense` service: from the run's target-sim or not.
    Sense {
        from_target_sim: bool,
        msg: Result<SenseMsg, WireError>,
    },
    /// On the beacon service; `publisher`: the agent id of its publisher
    /// (None: no agent's).
    Beacon {
        publisher: Option<u32>,
        msg: Result<BeaconMsg, WireError>,
    },
    /// On the agent's inbox, decoded from the run's share payload
    /// ([`crate::ShareMsg`], or [`crate::TrackShareMsg`] with track
    /// fusion); `publisher` as for a beacon.
    Share {
        publisher: Option<u32>,
        msg: Result<Share, WireError>,
    },
}

/// One done-service message target-sim received; `publisher` as in
/// [`Received`].
#[derive(Debug, Clone, Copy)]
pub struct DoneIn {
    pub publisher: Option<u32>,
    pub msg: Result<DoneMsg, WireError>,
}

/// An agent's endpoints (docs/protocol.md, "Services").
pub trait AgentBus {
    /// Publish `msg` on the done service and wake target-sim.
    fn send_done(&mut self, msg: &DoneMsg) -> Result<(), BusError>;
    /// Publish our beacon (it wakes nobody): on the run's one beacon
    /// service, or with beacon cells (`uav.r-beacon`,
    /// `colro_core::step::cells`) into `cell`, whose publisher
    /// [`Self::beacon_cells`] opened a step ahead.
    fn send_beacon(&mut self, cell: Option<Cell>, msg: &BeaconMsg) -> Result<(), BusError>;
    /// With beacon cells: hold subscribers on the cells `listen` and
    /// publishers on the cells `speak`, opening what is missing and
    /// closing the others (iceoryx2's cell services, zenoh's cell keys);
    /// without cells, nothing.
    fn beacon_cells(&mut self, listen: &[Cell], speak: &[Cell]) -> Result<(), BusError>;
    /// Open peer j's inbox ahead of the first share to it, if not open yet
    /// (docs/protocol.md, "Neighbourhoods"); a no-op where the transport
    /// needs nothing opened.
    fn open_inbox(&mut self, j: usize) -> Result<(), BusError>;
    /// Open the means to wake peer j, if its inbox is open and that is not
    /// open yet (iceoryx2's lazy notifiers); a no-op elsewhere.
    fn open_wake(&mut self, j: usize) -> Result<(), BusError>;
    /// Publish a share on peer j's inbox, as the run's share payload, and
    /// wake j (opening whatever is not open yet).
    fn send_share(&mut self, j: usize, share: &Share) -> Result<(), BusError>;
    /// The connect phase, before our beacon of step 0: wait (up to
    /// `timeout`) until a message to each agent in `up` will reach it.
    /// iceoryx2 needs nothing here (its publishers connect when opened or
    /// on their first send); zenoh drops a message published before the
    /// subscriber's declaration reached the publisher. False on timeout.
    fn connect(&mut self, up: AgentSet, timeout: Duration) -> Result<bool, BusError>;
    /// Ask each agent in `peers` for its beacon of step k, which
    /// the push has not brought by the time our measurements of k came; a
    /// reply comes as a beacon within `timeout`. iceoryx2 needs nothing
    /// (its cells' subscribers are open before any beacon they carry is
    /// sent, `colro_core::step::cells`), nor zenoh without cells (every
    /// agent's subscriber is known to every publisher from the connect
    /// phase on); zenoh's cells do: a new cell subscriber's declaration
    /// reaches the cell's publishers with no bound in time.
    fn fetch_beacons(
        &mut self,
        _k: u64,
        _peers: AgentSet,
        _timeout: Duration,
    ) -> Result<(), BusError> {
        Ok(())
    }
    /// How many beacons [`Self::fetch_beacons`] asked for, and how many
    /// replies came (logged at the end: the cost of the guarantee, and
    /// whether the replies get through).
    fn beacons_fetched(&self) -> (u64, u64) {
        (0, 0)
    }
    /// Hand every message waiting to `sink`, without blocking; the
    /// beacons only with `beacons` (iceoryx2 then leaves them queued, one
    /// per publisher and step, for the beacon wait: each subscriber read is
    /// a cost at every wake-up).
    fn drain(&mut self, beacons: bool, sink: &mut dyn FnMut(Received)) -> Result<(), BusError>;
    /// Block until something may have arrived or `timeout` passes; whether
    /// anything did. Wake-ups may be spurious or coalesced: drain after each.
    fn wait(&mut self, timeout: Duration) -> Result<bool, BusError>;
    /// After our last done, before the process ends: wait (up to
    /// `timeout`) until it has reached target-sim. iceoryx2 needs nothing;
    /// zenoh's QUIC link drops what a closing connection has not sent yet.
    fn finish(&mut self, _timeout: Duration) -> Result<(), BusError> {
        Ok(())
    }
}

/// target-sim's endpoints.
pub trait SimBus {
    /// Publish a measurement (or connect) message to agent i and wake it.
    fn send_sense(&mut self, i: usize, msg: &SenseMsg) -> Result<(), BusError>;
    /// Before the connect phase: wait (up to `timeout`) until a message to
    /// each agent in `up` will reach it (as [`AgentBus::connect`]).
    fn connect(&mut self, up: AgentSet, timeout: Duration) -> Result<bool, BusError>;
    /// Hand every done message waiting to `sink`, without blocking.
    fn drain(&mut self, sink: &mut dyn FnMut(DoneIn)) -> Result<(), BusError>;
    /// As [`AgentBus::wait`].
    fn wait(&mut self, timeout: Duration) -> Result<bool, BusError>;
}

/// What opening an agent's bus did besides opening it.
pub struct AgentOpened {
    pub bus: Box<dyn AgentBus>,
    /// Dead nodes of the run removed (a restarted agent on iceoryx2).
    pub cleaned: Option<u64>,
}

/// Whether the run's shares carry tracks (`[fusion] mode = "tracks"`): its
/// inboxes then carry [`crate::TrackShareMsg`].
pub fn tracks(settings: &Settings) -> bool {
    settings.fusion.mode == colro_core::fusion::FusionMode::Tracks
}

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
    /// Settings a process was given unchecked (each checks its own before
    /// it opens anything).
    #[error("invalid settings")]
    Settings(#[source] colro_core::config::ConfigError),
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

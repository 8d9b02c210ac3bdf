//! The transport seam: what an agent and target-sim need from the wire,
//! whichever transport carries it (docs/protocol.md, "Transports").
//!
//! A process's endpoints are one value — an [`AgentBus`] or a [`SimBus`],
//! opened by [`open_agent`] / [`open_sim`] from the launch file's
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
use colro_core::config::ConfigError;
use colro_core::settings::Settings;
use colro_core::step::cells::{BeaconGrid, Cell};
use colro_core::transport::Transport;

use colro_core::step::Share;

use crate::{BeaconMsg, BusError, DoneMsg, SenseMsg, WireError};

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

/// Whether this build carries the zenoh transport (msgs' `zenoh` feature).
pub const ZENOH_BUILT: bool = cfg!(feature = "zenoh");

/// Refuse, before anything starts, a launch file whose transport this
/// build does not carry; `file` names it in the error (exit 2). Only what
/// opens a transport asks: reading a finished zenoh run needs no zenoh.
pub fn check_built(file: &str, settings: &Settings) -> Result<(), ConfigError> {
    check_carried(file, settings, ZENOH_BUILT)
}

/// [`check_built`] for a build that carries zenoh or not (`zenoh`), so
/// that both answers are tested in either build.
fn check_carried(file: &str, settings: &Settings, zenoh: bool) -> Result<(), ConfigError> {
    if settings.transport.kind == Transport::Zenoh && !zenoh {
        return Err(ConfigError::Invalid {
            file: file.into(),
            key: "transport".into(),
            reason: "this build has no zenoh transport: install one with it, `cargo install \
                     --path orchestrator --locked --features zenoh` (or build with `--features \
                     zenoh`)"
                .into(),
            at: None,
        });
    }
    Ok(())
}

/// Refuse, before anything starts, a `[zenoh.tls]` that the processes
/// `names` (`target-sim`, `agent-<i>`) could not use: a file that cannot be
/// read, a certificate made for another process. `file` names the launch
/// file in the error (exit 2).
pub fn check_identities(
    file: &str,
    settings: &Settings,
    names: impl IntoIterator<Item = String>,
) -> Result<(), ConfigError> {
    #[cfg(feature = "zenoh")]
    if let Some(tls) = settings
        .transport
        .zenoh
        .as_ref()
        .and_then(|z| z.tls.as_ref())
    {
        for name in names {
            match crate::zenoh_bus::identity_files(tls, &name) {
                Ok(_) => {}
                Err(BusError::TlsFile {
                    key,
                    what,
                    path,
                    detail,
                }) => {
                    return Err(ConfigError::Invalid {
                        file: file.into(),
                        key: format!("zenoh.tls.{key}"),
                        reason: format!("{name}'s {what} `{path}`: {detail}"),
                        at: None,
                    });
                }
                Err(e) => {
                    return Err(ConfigError::Invalid {
                        file: file.into(),
                        key: "zenoh.tls".into(),
                        reason: format!("{name}: {}", crate::with_causes(&e)),
                        at: None,
                    });
                }
            }
        }
    }
    #[cfg(not(feature = "zenoh"))]
    let _ = (file, settings, names.into_iter());
    Ok(())
}

/// Whether the run's shares carry tracks (`[fusion] mode = "tracks"`): its
/// inboxes then carry [`crate::TrackShareMsg`].
pub fn tracks(settings: &Settings) -> bool {
    settings.fusion.mode == colro_core::fusion::FusionMode::Tracks
}

/// Open agent `id`'s endpoints on the launch file's transport. `rejoin`:
/// a restarted agent (on iceoryx2 it first frees what its dead node left).
pub fn open_agent(
    settings: &Settings,
    run: &str,
    id: usize,
    rejoin: bool,
) -> Result<AgentOpened, BusError> {
    match settings.transport.kind {
        Transport::Iceoryx2 => crate::ipc_bus::IpcAgent::open(
            settings.n(),
            run,
            id,
            rejoin,
            BeaconGrid::of(settings).is_some(),
            tracks(settings),
        ),
        Transport::Zenoh => open_zenoh_agent(settings, run, id),
    }
}

/// Open target-sim's endpoints, creating every service of the run where
/// the transport has services to create.
pub fn open_sim(settings: &Settings, run: &str) -> Result<Box<dyn SimBus>, BusError> {
    match settings.transport.kind {
        Transport::Iceoryx2 => Ok(Box::new(crate::ipc_bus::IpcSim::open(
            settings.n(),
            run,
            BeaconGrid::of(settings).is_some(),
            tracks(settings),
        )?)),
        Transport::Zenoh => open_zenoh_sim(settings, run),
    }
}

#[cfg(feature = "zenoh")]
fn open_zenoh_agent(settings: &Settings, run: &str, id: usize) -> Result<AgentOpened, BusError> {
    Ok(AgentOpened {
        bus: Box::new(crate::zenoh_bus::ZenohAgent::open(settings, run, id)?),
        cleaned: None,
    })
}

#[cfg(feature = "zenoh")]
fn open_zenoh_sim(settings: &Settings, run: &str) -> Result<Box<dyn SimBus>, BusError> {
    Ok(Box::new(crate::zenoh_bus::ZenohSim::open(settings, run)?))
}

// `check_built` refuses zenoh in a build without it before anything
// starts; this is the same refusal for a caller that skipped it.
#[cfg(not(feature = "zenoh"))]
fn open_zenoh_agent(_: &Settings, _: &str, _: usize) -> Result<AgentOpened, BusError> {
    Err(BusError::NoZenoh)
}

#[cfg(not(feature = "zenoh"))]
fn open_zenoh_sim(_: &Settings, _: &str) -> Result<Box<dyn SimBus>, BusError> {
    Err(BusError::NoZenoh)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(sets: &[&str]) -> Settings {
        let text = include_str!("../../launch/single-3uav.toml");
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        colro_core::settings::parse("single-3uav.toml", text, &sets).unwrap()
    }

    #[test]
    fn iceoryx2_is_in_every_build() {
        for built in [false, true] {
            assert!(check_carried("f", &settings(&[]), built).is_ok());
        }
        assert!(check_built("f", &settings(&[])).is_ok());
    }

    /// Zenoh settings parse in every build; only a build that carries the
    /// transport lets them through, and a build without it says how to
    /// get one, naming the file and the key.
    #[test]
    fn zenoh_needs_the_feature() {
        let s = settings(&[
            "transport=\"zenoh\"",
            "zenoh.mode=\"client\"",
            "zenoh.target-sim=\"tcp/127.0.0.1:7447\"",
        ]);
        assert!(check_carried("single-3uav.toml", &s, true).is_ok());
        match check_carried("single-3uav.toml", &s, false) {
            Err(ConfigError::Invalid {
                file, key, reason, ..
            }) => {
                assert_eq!(
                    (file.as_str(), key.as_str()),
                    ("single-3uav.toml", "transport")
                );
                assert!(reason.contains("--features zenoh"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(check_built("f", &s).is_ok(), ZENOH_BUILT);
    }
}

//! The wire contract of colro, in one place: the `#[repr(C)]` zero-copy
//! payloads, their kinds and their conversions to the step's types; the
//! byte layout other transports carry them in (`wire`). Beside it, apart:
//! the transport traits (`bus`), iceoryx2's services (`ipc`) and endpoints
//! (`ipc_bus`), zenoh's (`zenoh_bus`), the factory that opens a launch
//! file's transport (`open`), the host's clocks (`clock`), the record
//! files (`records`) and the shape of the processes that use them all
//! (`driver`).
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
pub mod clock;
pub mod driver;
pub mod ipc;
pub mod ipc_bus;
pub mod open;
pub mod records;
pub mod transport;
pub mod wire;
#[cfg(feature = "zenoh")]
pub mod zenoh_bus;

pub use bus::{BusError, check_run_id, with_causes};
pub use clock::{host_clock_us, process_cpu_us};
pub use ipc::*;

use colro_core::AgentSet;
use colro_core::config::{MAX_AGENTS, MAX_TARGETS};
use colro_core::linalg::{Cov, Mat2, State, Vec2};
use colro_core::set::AGENT_WORDS;
use colro_core::step::{Beacon, Done, Fix, Sense, Share, SharedFix, SharedTrack};
use iceoryx2::prelude::*;

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("colro_core::WireFix")]
pub struct WireFix {
    /// The target id, or [`NO_LABEL`] for a detection without one.
    pub target: u32,
    pub _pad: u32,
    pub z: [f64; 2],
    /// Row-major R (unused in a [`SenseMsg`]).
    pub r: [f64; 4],
}

/// A [`WireFix`]'s `target` when the detection has no target id
/// (`sensor.association = "unknown"`, clutter).
pub const NO_LABEL: u32 = u32::MAX;

impl WireFix {
    fn label(&self) -> Option<u32> {
        (self.target != NO_LABEL).then_some(self.target)
    }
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
    /// step k (`colro_core::step::heard`); [`AgentSet::words`].
    pub peers: [u64; AGENT_WORDS],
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
    /// Bit j: a link with j requested for step k; [`AgentSet::words`].
    pub requests: [u64; AGENT_WORDS],
    /// Bit l: the sender follows target l from k on (0: none chosen yet).
    pub targets: u64,
    /// The part of `targets` it follows only to keep them covered.
    pub held: u64,
    /// Its announced plan: the centroid it flies toward, and its velocity.
    pub centroid: [f64; 2],
    pub centroid_velocity: [f64; 2],
    /// Per target id, the position trace of its estimate (0: none).
    pub picture: [f64; MAX_TARGETS],
    /// Per target id, its estimate's position (0: none).
    pub picture_at: [[f64; 2]; MAX_TARGETS],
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
                target: f.target.unwrap_or(NO_LABEL),
                _pad: 0,
                z: f.z.into(),
                r: [0.0; 4],
            };
        }
        SenseMsg {
            k: s.k,
            count: s.fixes.len().min(MAX_TARGETS) as u32,
            kind: SenseKind::Fixes as u32,
            peers: s.heard.words(),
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
            peers: peers.words(),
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
                    target: w.label(),
                    z: Vec2::from(w.z),
                })
                .collect(),
            heard: AgentSet::from_words(self.peers),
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
            requests: b.requests.words(),
            targets: b.targets,
            held: b.held,
            centroid: b.centroid.into(),
            centroid_velocity: b.centroid_velocity.into(),
            picture: b.picture,
            picture_at: b.picture_at.map(Into::into),
        }
    }
    pub fn to_beacon(&self) -> Beacon {
        Beacon {
            sender: self.sender,
            k: self.k,
            position: Vec2::from(self.position),
            velocity: Vec2::from(self.velocity),
            energy_left: self.energy_left,
            requests: AgentSet::from_words(self.requests),
            targets: self.targets,
            held: self.held,
            centroid: Vec2::from(self.centroid),
            centroid_velocity: Vec2::from(self.centroid_velocity),
            picture: self.picture,
            picture_at: self.picture_at.map(Vec2::from),
        }
    }
}

impl ShareMsg {
    pub fn from_share(s: &Share) -> Self {
        let mut fixes = [WireFix::default(); MAX_TARGETS];
        for (w, f) in fixes.iter_mut().zip(&s.fixes) {
            *w = WireFix {
                target: f.target.unwrap_or(NO_LABEL),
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
                    target: w.label(),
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

// A set travels as its words: their count is part of the layout
// (`wire::VERSION` 4: 16 words).
const _: () = assert!(
    AGENT_WORDS == 16 && MAX_AGENTS <= 64 * AGENT_WORDS,
    "another set width changes the wire's layout: bump wire::VERSION"
);

#[cfg(test)]
mod tests {
    use super::*;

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
                target: Some(0),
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
                target: Some(2),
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

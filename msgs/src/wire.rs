//! The payloads as bytes, for transports that cross hosts (zenoh): a fixed,
//! checked layout (docs/protocol.md, "Bytes across hosts").
//!
//! A message is an 8-byte header — magic `b"CLRO"`, a `u16` layout
//! version, a `u16` payload tag — then the payload's `#[repr(C)]` fields in
//! declaration order, each little-endian. The payloads have no implicit
//! padding (their `_pad` fields are explicit), so the encoded payload is
//! exactly `size_of::<T>()` bytes and, on a little-endian host, byte for
//! byte its in-memory layout; the field-by-field encoding keeps it so on
//! any host. Decoding checks the total length, the magic, the version and
//! the tag, and fails with a [`WireError`] (counted as `malformed` like any
//! payload that does not decode); the content (counts, kinds, finite
//! numbers) is checked afterwards exactly as for a shared-memory sample.

use crate::{BeaconMsg, DoneMsg, SenseMsg, ShareMsg, TrackShareMsg, WireError, WireFix, WireTrack};
use colro_core::config::MAX_TARGETS;

/// The first four bytes of every message.
pub const MAGIC: [u8; 4] = *b"CLRO";
/// The layout's version: bumped by any change to a payload's fields
/// (2: the beacon's picture; 3: its positions; 4: sets of agents as 16
/// words, for 1,024 agents).
pub const VERSION: u16 = 4;
/// Bytes before the payload.
pub const HEADER: usize = 8;

/// A payload with a fixed byte layout.
pub trait Wire: Sized {
    /// Which payload the bytes hold.
    const TAG: u16;
    fn put(&self, w: &mut Writer);
    fn get(r: &mut Reader<'_>) -> Self;

    /// Header and payload.
    fn encode(&self) -> Vec<u8> {
        let mut w = Writer(Vec::with_capacity(HEADER + core::mem::size_of::<Self>()));
        w.0.extend_from_slice(&MAGIC);
        w.u16(VERSION);
        w.u16(Self::TAG);
        self.put(&mut w);
        w.0
    }

    /// Check the length, magic, version and tag, then read the fields.
    fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        let want = HEADER + core::mem::size_of::<Self>();
        if bytes.len() != want {
            return Err(WireError::Length {
                expected: want,
                got: bytes.len(),
            });
        }
        if bytes[..4] != MAGIC {
            return Err(WireError::Magic);
        }
        let mut r = Reader(&bytes[4..]);
        let version = r.u16();
        if version != VERSION {
            return Err(WireError::Version(version));
        }
        let tag = r.u16();
        if tag != Self::TAG {
            return Err(WireError::Tag(tag));
        }
        Ok(Self::get(&mut r))
    }
}

/// Little-endian output.
pub struct Writer(Vec<u8>);

impl Writer {
    fn u16(&mut self, x: u16) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn u32(&mut self, x: u32) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn u64(&mut self, x: u64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn u64s(&mut self, xs: &[u64]) {
        for &x in xs {
            self.u64(x);
        }
    }
    fn f64s(&mut self, xs: &[f64]) {
        for x in xs {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    fn fixes(&mut self, fixes: &[WireFix; MAX_TARGETS]) {
        for f in fixes {
            self.u32(f.target);
            self.u32(f._pad);
            self.f64s(&f.z);
            self.f64s(&f.r);
        }
    }
}

/// Little-endian input over a slice whose length [`Wire::decode`] checked.
pub struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let (head, rest) = self.0.split_at(N);
        self.0 = rest;
        head.try_into().expect("N bytes")
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
    fn u64s<const N: usize>(&mut self) -> [u64; N] {
        core::array::from_fn(|_| self.u64())
    }
    fn f64s<const N: usize>(&mut self) -> [f64; N] {
        core::array::from_fn(|_| self.f64())
    }
    fn fixes(&mut self) -> [WireFix; MAX_TARGETS] {
        core::array::from_fn(|_| WireFix {
            target: self.u32(),
            _pad: self.u32(),
            z: self.f64s(),
            r: self.f64s(),
        })
    }
}

impl Wire for SenseMsg {
    const TAG: u16 = 1;
    fn put(&self, w: &mut Writer) {
        w.u64(self.k);
        w.u32(self.count);
        w.u32(self.kind);
        w.u64s(&self.peers);
        w.fixes(&self.fixes);
        w.f64s(&self.position);
        w.f64s(&self.velocity);
    }
    fn get(r: &mut Reader<'_>) -> Self {
        SenseMsg {
            k: r.u64(),
            count: r.u32(),
            kind: r.u32(),
            peers: r.u64s(),
            fixes: r.fixes(),
            position: r.f64s(),
            velocity: r.f64s(),
        }
    }
}

impl Wire for BeaconMsg {
    const TAG: u16 = 2;
    fn put(&self, w: &mut Writer) {
        w.u32(self.sender);
        w.u32(self._pad);
        w.u64(self.k);
        w.f64s(&self.position);
        w.f64s(&self.velocity);
        w.f64s(&[self.energy_left]);
        w.u64s(&self.requests);
        w.u64(self.targets);
        w.u64(self.held);
        w.f64s(&self.centroid);
        w.f64s(&self.centroid_velocity);
        w.f64s(&self.picture);
        for p in &self.picture_at {
            w.f64s(p);
        }
    }
    fn get(r: &mut Reader<'_>) -> Self {
        BeaconMsg {
            sender: r.u32(),
            _pad: r.u32(),
            k: r.u64(),
            position: r.f64s(),
            velocity: r.f64s(),
            energy_left: r.f64(),
            requests: r.u64s(),
            targets: r.u64(),
            held: r.u64(),
            centroid: r.f64s(),
            centroid_velocity: r.f64s(),
            picture: r.f64s(),
            picture_at: core::array::from_fn(|_| r.f64s()),
        }
    }
}

impl Wire for ShareMsg {
    const TAG: u16 = 3;
    fn put(&self, w: &mut Writer) {
        w.u32(self.sender);
        w.u32(self.count);
        w.u64(self.k);
        w.fixes(&self.fixes);
    }
    fn get(r: &mut Reader<'_>) -> Self {
        ShareMsg {
            sender: r.u32(),
            count: r.u32(),
            k: r.u64(),
            fixes: r.fixes(),
        }
    }
}

impl Wire for TrackShareMsg {
    const TAG: u16 = 5;
    fn put(&self, w: &mut Writer) {
        self.share.put(w);
        w.u32(self.track_count);
        w.u32(self._pad);
        for t in &self.tracks {
            w.u32(t.target);
            w.u32(t._pad);
            w.u64(t.k);
            w.f64s(&t.mean);
            w.f64s(&t.cov);
        }
    }
    fn get(r: &mut Reader<'_>) -> Self {
        TrackShareMsg {
            share: ShareMsg::get(r),
            track_count: r.u32(),
            _pad: r.u32(),
            tracks: core::array::from_fn(|_| WireTrack {
                target: r.u32(),
                _pad: r.u32(),
                k: r.u64(),
                mean: r.f64s(),
                cov: r.f64s(),
            }),
        }
    }
}

impl Wire for DoneMsg {
    const TAG: u16 = 4;
    fn put(&self, w: &mut Writer) {
        w.u32(self.sender);
        w.u32(self.kind);
        w.u64(self.k);
        w.f64s(&self.position);
        w.f64s(&self.velocity);
    }
    fn get(r: &mut Reader<'_>) -> Self {
        DoneMsg {
            sender: r.u32(),
            kind: r.u32(),
            k: r.u64(),
            position: r.f64s(),
            velocity: r.f64s(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use colro_core::linalg::{Mat2, Vec2};
    use colro_core::step::{Beacon, Done, Fix, Sense, Share, SharedFix};

    fn share() -> ShareMsg {
        ShareMsg::from_share(&Share {
            sender: 2,
            k: 0x0102_0304_0506_0708,
            fixes: vec![SharedFix {
                target: Some(1),
                z: Vec2::new(1.5, -2.25),
                r: Mat2::new(4.0, 0.5, 0.5, 1.0),
            }],
            tracks: Vec::new(),
        })
    }

    /// The bytes of a value's in-memory `#[repr(C)]` layout.
    fn memory<T>(x: &T) -> Vec<u8> {
        // SAFETY: reads size_of::<T>() initialized bytes of a payload with
        // no implicit padding (every field is written, `_pad` included).
        unsafe {
            core::slice::from_raw_parts(x as *const T as *const u8, core::mem::size_of::<T>())
        }
        .to_vec()
    }

    #[test]
    fn every_payload_round_trips_and_is_its_repr_c_layout_on_this_host() {
        let sense = SenseMsg::from_sense(
            &Sense {
                k: 9,
                fixes: vec![Fix {
                    target: Some(0),
                    z: Vec2::new(3.0, 4.0),
                }],
                heard: colro_core::AgentSet::from_bits(0b1010),
            },
            Vec2::new(7.0, 8.0),
            Vec2::new(-1.0, 0.5),
        );
        let beacon = BeaconMsg::from_beacon(&Beacon {
            sender: 1,
            k: 3,
            position: Vec2::new(1.0, 2.0),
            velocity: Vec2::new(0.5, 0.0),
            energy_left: 99.5,
            requests: colro_core::AgentSet::from_bits(0b101),
            targets: 1,
            held: 0,
            centroid: Vec2::new(-3.0, 4.0),
            centroid_velocity: Vec2::new(0.25, 0.0),
            picture: core::array::from_fn(|l| l as f64 * 1.5),
            picture_at: core::array::from_fn(|l| Vec2::new(l as f64, -(l as f64))),
        });
        let done = DoneMsg::from_done(&Done {
            sender: 2,
            k: 4,
            position: Vec2::new(5.0, 6.0),
            velocity: Vec2::new(1.0, -1.0),
        });
        fn check<T: Wire + core::fmt::Debug>(x: &T, same: impl Fn(&T, &T) -> bool) {
            let b = x.encode();
            assert_eq!(b.len(), HEADER + core::mem::size_of::<T>());
            assert!(same(&T::decode(&b).unwrap(), x), "{x:?}");
            if cfg!(target_endian = "little") {
                assert_eq!(b[HEADER..], memory(x)[..]);
            }
        }
        check(&sense, |a, b| memory(a) == memory(b));
        check(&beacon, |a, b| a == b);
        check(&share(), |a, b| memory(a) == memory(b));
        check(&done, |a, b| a == b);
        let mut cov = colro_core::linalg::Cov::identity();
        cov[(0, 1)] = 0.5;
        cov[(1, 0)] = 0.5;
        let tracks = TrackShareMsg::from_share(&Share {
            tracks: vec![colro_core::step::SharedTrack {
                target: 1,
                k: 7,
                mean: colro_core::linalg::State::from([1.0, -2.0, 0.5, 0.0, 0.0, 0.25]),
                cov,
            }],
            ..share().to_share().unwrap()
        });
        check(&tracks, |a, b| memory(a) == memory(b));
    }

    #[test]
    fn the_header_is_magic_version_tag_little_endian() {
        let b = share().encode();
        assert_eq!(&b[..8], &[b'C', b'L', b'R', b'O', 4, 0, 3, 0]);
        // sender 2 as a little-endian u32, then count 1, then k's low byte.
        assert_eq!(&b[8..13], &[2, 0, 0, 0, 1]);
        assert_eq!(b[16], 0x08);
    }

    #[test]
    fn bad_bytes_are_rejected_with_the_reason() {
        let good = share().encode();
        let n = good.len();
        assert_eq!(
            ShareMsg::decode(&good[..n - 1]).unwrap_err(),
            WireError::Length {
                expected: n,
                got: n - 1
            }
        );
        let mut b = good.clone();
        b.push(0);
        assert!(matches!(
            ShareMsg::decode(&b),
            Err(WireError::Length { .. })
        ));
        let mut b = good.clone();
        b[0] = b'X';
        assert_eq!(ShareMsg::decode(&b).unwrap_err(), WireError::Magic);
        let mut b = good.clone();
        b[4] = 1;
        assert_eq!(ShareMsg::decode(&b).unwrap_err(), WireError::Version(1));
        // A beacon's bytes are no share, even at a share's length: the tag.
        let mut b = good.clone();
        b[6] = BeaconMsg::TAG as u8;
        assert_eq!(ShareMsg::decode(&b).unwrap_err(), WireError::Tag(2));
        assert!(ShareMsg::decode(&[]).is_err());
    }
}

//! What an agent has received but not yet used, and the transport-level
//! checks that keep hostile traffic out of it.
//!
//! Every subscriber is drained into the mailbox after each wake-up. A message
//! is dropped and counted (and so never fused) when:
//! * its payload does not decode (`malformed`: a bad count or kind, or
//!   over zenoh bytes that are not the layout of `msgs::wire`);
//! * its publisher is not the agent it claims to be (`spoofed`): the
//!   iceoryx2 node that published it must be `agent-<sender>`, the zenoh
//!   key's last segment `<sender>` (`msgs::bus::Received`);
//! * a share is not for the step being processed (`wrong_step`), or is a
//!   second one from its sender (`duplicate`), or its content cannot be
//!   fused (`non_finite`, `bad_covariance`, `unknown_target`) — so the inbox
//!   never holds more than one share per peer, whatever a flood sends;
//! * a beacon is older than the step being processed (dropped silently).
//!
//! Whether the sender has an active link is judged by
//! `colro_core::step::Agent::fuse`, which checks everything again.

use colro_core::AgentSet;
use colro_core::linalg::Vec2;
use colro_core::step::{Beacon, ContentRules, Sense, Share, check_content};
use colro_core::trace::Reason;
use msgs::WireError;
use msgs::bus::Received;
#[cfg(test)]
use msgs::{SenseMsg, ShareMsg};

/// What target-sim tells an agent at a step: the fixes, and the position
/// and velocity it knows for the agent.
pub type SenseMail = (Sense, Vec2, Vec2);

/// The messages received and not yet used. It knows nothing of the
/// transport: the bus (`msgs::bus::AgentBus::drain`) receives and
/// authenticates each publisher, and [`Mailbox::admit`] hands the message
/// to an `admit_*` method, which decides alone (and so is testable without
/// any transport).
pub struct Mailbox {
    id: u32,
    n: usize,
    rules: ContentRules,
    /// target-sim's messages: the fixes, and the position and velocity it
    /// knows for us.
    pub senses: Vec<SenseMail>,
    /// The connect phase's start, once target-sim sent it: the agents up
    /// (bit j).
    pub connect: Option<AgentSet>,
    pub beacons: Vec<Beacon>,
    pub shares: Vec<Share>,
    /// Rejections not yet written to a step's record.
    pub rejected: Vec<Reason>,
    /// Messages older than this step are stale.
    window_lo: u64,
}

impl Mailbox {
    /// Agent `id` of `n`, checking shares' content by `rules`.
    pub fn new(id: usize, n: usize, rules: ContentRules) -> Self {
        Mailbox {
            id: id as u32,
            n,
            rules,
            senses: Vec::new(),
            connect: None,
            beacons: Vec::new(),
            shares: Vec::new(),
            rejected: Vec::new(),
            window_lo: 0,
        }
    }

    /// Legitimate messages are for the step being processed or the next —
    /// or, for an agent catching up after a freeze or a restart, for a later
    /// step it is about to jump to; older ones are stale.
    fn in_window(&self, k: u64) -> bool {
        k >= self.window_lo
    }

    /// Admit or reject one received message (from `AgentBus::drain`).
    pub fn admit(&mut self, r: Received) {
        match r {
            Received::Sense {
                from_target_sim,
                msg: Ok(s),
            } if s.kind() == Ok(msgs::SenseKind::Connect) => {
                self.admit_connect(from_target_sim, AgentSet::from_words(s.peers));
            }
            Received::Sense {
                from_target_sim,
                msg,
            } => {
                let sense = msg.and_then(|s| {
                    s.to_sense()
                        .map(|x| (x, Vec2::from(s.position), Vec2::from(s.velocity)))
                });
                self.admit_sense(from_target_sim, sense);
            }
            Received::Beacon {
                publisher,
                msg: Ok(b),
            } => self.admit_beacon(publisher, b.to_beacon()),
            // Bytes that are no beacon (zenoh: a bad layout): whoever sent
            // them, nothing of them can be used.
            Received::Beacon { msg: Err(_), .. } => self.rejected.push(Reason::Malformed),
            Received::Share { publisher, msg } => self.admit_share(publisher, msg),
        }
    }

    /// A measurement message; `from_target_sim`: whether its publisher is
    /// the run's target-sim. Spoofed first, then malformed; a stale one is
    /// dropped silently.
    pub fn admit_sense(&mut self, from_target_sim: bool, sense: Result<SenseMail, WireError>) {
        if !from_target_sim {
            self.rejected.push(Reason::Spoofed);
            return;
        }
        match sense {
            // A fix or a state that is not finite would reach the filter
            // or the field: nothing of the message is used.
            Ok(x) if !sense_is_finite(&x) => self.rejected.push(Reason::NonFinite),
            Ok(x) if x.0.k >= self.window_lo => self.senses.push(x),
            Ok(_) => {}
            Err(_) => self.rejected.push(Reason::Malformed),
        }
    }

    /// The connect phase's start; `from_target_sim` as for a sense.
    pub fn admit_connect(&mut self, from_target_sim: bool, peers: AgentSet) {
        if from_target_sim {
            self.connect = Some(peers);
        } else {
            self.rejected.push(Reason::Spoofed);
        }
    }

    /// A beacon; `publisher`: the agent id of its publisher's node (None:
    /// no agent's). Our own is ignored, a spoofed one rejected, a stale one
    /// dropped silently.
    pub fn admit_beacon(&mut self, publisher: Option<u32>, beacon: Beacon) {
        if beacon.sender == self.id {
            return;
        }
        if publisher != Some(beacon.sender) {
            self.rejected.push(Reason::Spoofed);
        } else if !beacon_is_finite(&beacon) {
            // A peer's state feeds every UAV's safety layer and field: one
            // NaN would spread to all of them.
            self.rejected.push(Reason::NonFinite);
        } else if self.in_window(beacon.k) && !self.has_beacon(beacon.k, beacon.sender as usize) {
            // The first of a step's beacons from a sender is the one used
            // (a second is a copy asked for, `AgentBus::fetch_beacons`,
            // after the push came late, or a peer's mistake): kept only
            // once, copies cannot crowd other senders' beacons out.
            // Bounded: when full, the oldest step's beacon makes room
            // (after a freeze the buffers hold many stale steps).
            if self.beacons.len() >= 2 * self.n {
                let oldest = (0..self.beacons.len())
                    .min_by_key(|&i| self.beacons[i].k)
                    .expect("non-empty");
                self.beacons.swap_remove(oldest);
            }
            self.beacons.push(beacon);
        }
    }

    /// A share; `publisher`: the agent id of its publisher's node (None: no
    /// agent's). Checked in order: malformed, spoofed, wrong step, content,
    /// duplicate.
    pub fn admit_share(&mut self, publisher: Option<u32>, share: Result<Share, WireError>) {
        let share = match share {
            Ok(x) => x,
            Err(_) => {
                self.rejected.push(Reason::Malformed);
                return;
            }
        };
        // A peer sends its share for step k only after it has our
        // beacon of k, so a legitimate share is always for the step we
        // are processing, and one per peer.
        let reason = if publisher != Some(share.sender) {
            Some(Reason::Spoofed)
        } else if share.k != self.window_lo {
            Some(Reason::WrongStep)
        } else if let Some(r) = check_content(&share, &self.rules) {
            Some(r)
        } else if self.has_share(share.k, share.sender as usize) {
            Some(Reason::Duplicate)
        } else {
            None
        };
        match reason {
            Some(r) => self.rejected.push(r),
            None => self.shares.push(share),
        }
    }

    /// Take the newest measurement message at or after `from` (a frozen
    /// agent that was re-admitted jumps to the step target-sim is at).
    pub fn take_sense(&mut self, from: u64) -> Option<SenseMail> {
        let best = self
            .senses
            .iter()
            .filter(|s| s.0.k >= from)
            .map(|s| s.0.k)
            .max()?;
        let i = self.senses.iter().position(|s| s.0.k == best)?;
        let s = self.senses.swap_remove(i);
        self.senses.retain(|x| x.0.k > best);
        Some(s)
    }

    /// Start processing step k: drop everything older.
    pub fn advance_to(&mut self, k: u64) {
        self.window_lo = k;
        self.beacons.retain(|b| b.k >= k);
        let before = self.shares.len();
        self.shares.retain(|s| s.k >= k);
        for _ in self.shares.len()..before {
            self.rejected.push(Reason::WrongStep);
        }
    }

    /// The beacons of step k, one per sender (the first that came).
    pub fn take_beacons(&mut self, k: u64) -> Vec<Option<Beacon>> {
        let mut out = vec![None; self.n];
        for b in self.beacons.iter().filter(|b| b.k == k) {
            if let Some(slot) = out.get_mut(b.sender as usize) {
                slot.get_or_insert(*b);
            }
        }
        self.beacons.retain(|b| b.k > k);
        out
    }

    /// The shares of step k (and any stale ones, which the step logic
    /// rejects as `wrong_step`); later ones stay.
    pub fn take_shares(&mut self, k: u64) -> Vec<Share> {
        let (now, later): (Vec<Share>, Vec<Share>) = self.shares.drain(..).partition(|s| s.k <= k);
        self.shares = later;
        now
    }

    pub fn has_beacon(&self, k: u64, j: usize) -> bool {
        self.beacons
            .iter()
            .any(|b| b.k == k && b.sender as usize == j)
    }

    pub fn has_share(&self, k: u64, j: usize) -> bool {
        self.shares
            .iter()
            .any(|s| s.k == k && s.sender as usize == j)
    }
}

/// Whether every number of a measurement message is finite: its fixes,
/// and the position and velocity it gives for this UAV.
fn sense_is_finite((sense, position, velocity): &SenseMail) -> bool {
    position
        .iter()
        .chain(velocity.iter())
        .all(|v| v.is_finite())
        && sense
            .fixes
            .iter()
            .all(|f| f.z.iter().all(|v| v.is_finite()))
}

/// Whether every number of a beacon that a peer computes with is finite
/// (and its picture's traces not negative).
fn beacon_is_finite(b: &Beacon) -> bool {
    let v = [b.position, b.velocity, b.centroid, b.centroid_velocity];
    b.energy_left.is_finite()
        && v.iter().all(|x| x.iter().all(|c| c.is_finite()))
        && b.picture.iter().all(|t| t.is_finite() && *t >= 0.0)
        && b.picture_at.iter().all(|p| p.iter().all(|c| c.is_finite()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use colro_core::linalg::Mat2;
    use colro_core::step::{Fix, SharedFix};

    /// Agent 0 of 3, tracking 2 targets (measurements only: no track
    /// floor).
    fn mailbox() -> Mailbox {
        Mailbox::new(
            0,
            3,
            ContentRules {
                targets: 2,
                labelled: true,
                dims: 6,
                floor: 0.0,
            },
        )
    }

    fn fix(target: u32) -> SharedFix {
        SharedFix {
            target: Some(target),
            z: Vec2::new(10.0, -5.0),
            r: Mat2::new(4.0, 1.0, 1.0, 3.0),
        }
    }

    fn share(sender: u32, k: u64) -> Share {
        Share {
            sender,
            k,
            fixes: vec![fix(0), fix(1)],
            tracks: Vec::new(),
        }
    }

    fn beacon(sender: u32, k: u64) -> Beacon {
        Beacon {
            sender,
            k,
            position: Vec2::new(1.0, 2.0),
            velocity: Vec2::new(0.5, 0.0),
            energy_left: 100.0,
            requests: AgentSet::from_bits(0b110),
            targets: 0,
            held: 0,
            centroid: Vec2::zeros(),
            centroid_velocity: Vec2::zeros(),
            picture: [0.0; 16],
            picture_at: [Vec2::zeros(); 16],
        }
    }

    fn sense(k: u64) -> SenseMail {
        let s = Sense {
            k,
            fixes: vec![Fix {
                target: Some(1),
                z: Vec2::new(3.0, 4.0),
            }],
            heard: AgentSet::from_bits(0b110),
        };
        (s, Vec2::new(7.0, 8.0), Vec2::new(-1.0, 0.0))
    }

    #[test]
    fn a_measurement_message_with_a_number_that_is_not_finite_is_rejected() {
        // From target-sim's key, well formed, but a NaN fix, an infinite
        // position, a NaN velocity: none is kept, each counted.
        let mut m = mailbox();
        let mut fix = sense(0);
        fix.0.fixes[0].z[1] = f64::NAN;
        let mut pos = sense(0);
        pos.1[0] = f64::INFINITY;
        let mut vel = sense(0);
        vel.2[1] = f64::NAN;
        for x in [fix, pos, vel] {
            m.admit_sense(true, Ok(x));
        }
        assert!(m.senses.is_empty());
        assert_eq!(m.rejected, vec![Reason::NonFinite; 3]);
        m.admit_sense(true, Ok(sense(0)));
        assert_eq!(m.senses.len(), 1, "a good one is kept");
    }

    /// A wire share whose count exceeds the slots, decoded as the agent
    /// would.
    fn malformed_share() -> Result<Share, WireError> {
        let mut w = ShareMsg::from_share(&share(1, 0));
        w.count = 99;
        w.to_share()
    }

    fn malformed_sense() -> Result<SenseMail, WireError> {
        let (s, p, v) = sense(0);
        let mut w = SenseMsg::from_sense(&s, p, v);
        w.count = 99;
        w.to_sense().map(|x| (x, p, v))
    }

    fn steps_and_senders(m: &Mailbox) -> Vec<(u64, u32)> {
        let mut v: Vec<_> = m.beacons.iter().map(|b| (b.k, b.sender)).collect();
        v.sort();
        v
    }

    // ---- shares -------------------------------------------------------------

    #[test]
    fn a_valid_share_is_stored() {
        let mut m = mailbox();
        m.admit_share(Some(1), Ok(share(1, 0)));
        assert_eq!(m.shares, vec![share(1, 0)]);
        assert!(m.rejected.is_empty());
        assert!(m.has_share(0, 1));
    }

    #[test]
    fn a_share_published_by_another_agent_is_spoofed_and_not_stored() {
        let mut m = mailbox();
        // agent-2's node sends a share claiming to be agent 1's.
        m.admit_share(Some(2), Ok(share(1, 0)));
        assert_eq!(m.rejected, vec![Reason::Spoofed]);
        assert!(m.shares.is_empty());
        assert!(!m.has_share(0, 1));
    }

    #[test]
    fn a_beacon_with_a_non_finite_state_is_rejected() {
        let mut m = mailbox();
        let mut bad = beacon(1, 0);
        bad.velocity = Vec2::new(0.0, f64::INFINITY);
        m.admit_beacon(Some(1), bad);
        let mut bad = beacon(2, 0);
        bad.position = Vec2::new(f64::NAN, 0.0);
        m.admit_beacon(Some(2), bad);
        let mut bad = beacon(2, 0);
        bad.energy_left = f64::NAN;
        m.admit_beacon(Some(2), bad);
        assert_eq!(m.rejected, vec![Reason::NonFinite; 3]);
        // The real one still gets in.
        m.admit_beacon(Some(1), beacon(1, 0));
        assert_eq!(m.take_beacons(0)[1], Some(beacon(1, 0)));
    }

    #[test]
    fn a_share_from_a_node_that_is_no_agent_is_spoofed() {
        let mut m = mailbox();
        m.admit_share(None, Ok(share(1, 0)));
        assert_eq!(m.rejected, vec![Reason::Spoofed]);
        assert!(m.shares.is_empty());
    }

    #[test]
    fn a_spoofed_share_does_not_take_the_real_senders_place() {
        let mut m = mailbox();
        m.admit_share(None, Ok(share(1, 0)));
        m.admit_share(Some(1), Ok(share(1, 0)));
        assert_eq!(m.rejected, vec![Reason::Spoofed]);
        assert_eq!(m.shares, vec![share(1, 0)]);
    }

    #[test]
    fn a_spoofed_share_is_spoofed_whatever_else_is_wrong_with_it() {
        let mut m = mailbox();
        let mut bad = share(1, 5);
        bad.fixes[0].z = Vec2::new(f64::NAN, 0.0);
        m.admit_share(Some(2), Ok(bad));
        assert_eq!(m.rejected, vec![Reason::Spoofed]);
        assert!(m.shares.is_empty());
    }

    #[test]
    fn a_share_for_another_step_is_wrong_step() {
        let mut m = mailbox();
        m.advance_to(4);
        m.admit_share(Some(1), Ok(share(1, 3)));
        m.admit_share(Some(2), Ok(share(2, 5)));
        assert_eq!(m.rejected, vec![Reason::WrongStep, Reason::WrongStep]);
        assert!(m.shares.is_empty());
        m.admit_share(Some(1), Ok(share(1, 4)));
        assert_eq!(m.rejected.len(), 2);
        assert_eq!(m.shares, vec![share(1, 4)]);
    }

    #[test]
    fn a_wrong_step_share_is_wrong_step_before_its_content_is_judged() {
        let mut m = mailbox();
        let mut bad = share(1, 1);
        bad.fixes[1].target = Some(7);
        m.admit_share(Some(1), Ok(bad));
        assert_eq!(m.rejected, vec![Reason::WrongStep]);
    }

    #[test]
    fn a_second_share_from_the_same_sender_is_duplicate() {
        let mut m = mailbox();
        m.admit_share(Some(1), Ok(share(1, 0)));
        let mut second = share(1, 0);
        second.fixes[0].z = Vec2::new(11.0, -5.0);
        m.admit_share(Some(1), Ok(second));
        m.admit_share(Some(1), Ok(share(1, 0)));
        assert_eq!(m.rejected, vec![Reason::Duplicate, Reason::Duplicate]);
        assert_eq!(m.shares, vec![share(1, 0)]);
        // Another sender's share of the same step is no duplicate.
        m.admit_share(Some(2), Ok(share(2, 0)));
        assert_eq!(m.rejected.len(), 2);
        assert_eq!(m.shares, vec![share(1, 0), share(2, 0)]);
    }

    #[test]
    fn a_share_whose_content_cannot_be_fused_is_rejected_for_that() {
        let mut m = mailbox();
        let mut nan_z = share(1, 0);
        nan_z.fixes[1].z = Vec2::new(0.0, f64::NAN);
        m.admit_share(Some(1), Ok(nan_z));
        let mut not_pd = share(1, 0);
        not_pd.fixes[0].r = Mat2::new(1.0, 2.0, 2.0, 1.0); // eigenvalues 3, -1
        m.admit_share(Some(1), Ok(not_pd));
        let mut unknown = share(1, 0);
        unknown.fixes[1].target = Some(2); // targets are 0 and 1
        m.admit_share(Some(1), Ok(unknown));
        assert_eq!(
            m.rejected,
            vec![
                Reason::NonFinite,
                Reason::BadCovariance,
                Reason::UnknownTarget
            ]
        );
        assert!(m.shares.is_empty());
        // None of them took the sender's place.
        m.admit_share(Some(1), Ok(share(1, 0)));
        assert_eq!(m.rejected.len(), 3);
        assert_eq!(m.shares, vec![share(1, 0)]);
    }

    #[test]
    fn bad_content_is_judged_before_duplication() {
        let mut m = mailbox();
        m.admit_share(Some(1), Ok(share(1, 0)));
        let mut nan_r = share(1, 0);
        nan_r.fixes[0].r = Mat2::new(f64::NAN, 0.0, 0.0, 1.0);
        m.admit_share(Some(1), Ok(nan_r));
        assert_eq!(m.rejected, vec![Reason::NonFinite]);
        assert_eq!(m.shares.len(), 1);
    }

    #[test]
    fn a_share_that_does_not_decode_is_malformed_whoever_sent_it() {
        let mut m = mailbox();
        m.admit_share(Some(1), malformed_share());
        m.admit_share(None, malformed_share());
        assert_eq!(m.rejected, vec![Reason::Malformed, Reason::Malformed]);
        assert!(m.shares.is_empty());
    }

    #[test]
    fn advancing_drops_stale_shares_as_wrong_step_and_keeps_later_ones() {
        let mut m = mailbox();
        m.admit_share(Some(1), Ok(share(1, 0)));
        m.admit_share(Some(2), Ok(share(2, 0)));
        assert!(m.rejected.is_empty());
        m.advance_to(0);
        assert!(m.rejected.is_empty());
        assert_eq!(m.shares.len(), 2);
        m.advance_to(1);
        assert_eq!(m.rejected, vec![Reason::WrongStep, Reason::WrongStep]);
        assert!(m.shares.is_empty());
        m.admit_share(Some(1), Ok(share(1, 1)));
        m.advance_to(1);
        assert_eq!(m.rejected.len(), 2);
        assert_eq!(m.shares, vec![share(1, 1)]);
    }

    #[test]
    fn take_shares_takes_this_step_and_older() {
        let mut m = mailbox();
        m.admit_share(Some(1), Ok(share(1, 0)));
        m.admit_share(Some(2), Ok(share(2, 0)));
        assert_eq!(m.take_shares(0), vec![share(1, 0), share(2, 0)]);
        assert!(m.shares.is_empty());
        assert!(m.rejected.is_empty());
    }

    // ---- beacons ------------------------------------------------------------

    #[test]
    fn a_valid_beacon_is_stored() {
        let mut m = mailbox();
        m.admit_beacon(Some(1), beacon(1, 0));
        assert_eq!(m.beacons, vec![beacon(1, 0)]);
        assert!(m.rejected.is_empty());
        assert!(m.has_beacon(0, 1));
    }

    #[test]
    fn a_spoofed_beacon_is_spoofed_and_not_stored() {
        let mut m = mailbox();
        m.admit_beacon(Some(2), beacon(1, 0));
        m.admit_beacon(None, beacon(2, 0));
        assert_eq!(m.rejected, vec![Reason::Spoofed, Reason::Spoofed]);
        assert!(m.beacons.is_empty());
        assert!(!m.has_beacon(0, 1));
        assert!(!m.has_beacon(0, 2));
    }

    #[test]
    fn a_stale_spoofed_beacon_is_still_spoofed() {
        let mut m = mailbox();
        m.advance_to(3);
        m.admit_beacon(None, beacon(1, 1));
        assert_eq!(m.rejected, vec![Reason::Spoofed]);
        assert!(m.beacons.is_empty());
    }

    #[test]
    fn our_own_beacon_is_ignored_silently() {
        let mut m = mailbox();
        // Ours comes back on the shared beacon service; one claiming to be
        // ours from another node is ignored too (we never read our own).
        m.admit_beacon(Some(0), beacon(0, 0));
        m.admit_beacon(None, beacon(0, 0));
        m.admit_beacon(Some(1), beacon(0, 0));
        assert!(m.rejected.is_empty());
        assert!(m.beacons.is_empty());
    }

    #[test]
    fn a_stale_beacon_is_dropped_silently() {
        let mut m = mailbox();
        m.advance_to(5);
        m.admit_beacon(Some(1), beacon(1, 4));
        m.admit_beacon(Some(2), beacon(2, 0));
        assert!(m.rejected.is_empty());
        assert!(m.beacons.is_empty());
        // This step's and later ones are kept.
        m.admit_beacon(Some(1), beacon(1, 5));
        m.admit_beacon(Some(2), beacon(2, 9));
        assert!(m.rejected.is_empty());
        assert_eq!(steps_and_senders(&m), vec![(5, 1), (9, 2)]);
    }

    #[test]
    fn the_beacon_buffer_holds_two_per_agent_and_evicts_the_oldest_step() {
        let mut m = mailbox(); // n = 3: room for 6
        for k in 0..3 {
            m.admit_beacon(Some(1), beacon(1, k));
            m.admit_beacon(Some(2), beacon(2, k));
        }
        assert_eq!(m.beacons.len(), 6);
        m.admit_beacon(Some(1), beacon(1, 3));
        assert_eq!(
            steps_and_senders(&m),
            vec![(0, 2), (1, 1), (1, 2), (2, 1), (2, 2), (3, 1)]
        );
        m.admit_beacon(Some(2), beacon(2, 3));
        assert_eq!(
            steps_and_senders(&m),
            vec![(1, 1), (1, 2), (2, 1), (2, 2), (3, 1), (3, 2)]
        );
        // An older step than any held still evicts the oldest held.
        m.admit_beacon(Some(1), beacon(1, 0));
        assert_eq!(
            steps_and_senders(&m),
            vec![(0, 1), (1, 2), (2, 1), (2, 2), (3, 1), (3, 2)]
        );
        assert!(m.rejected.is_empty());
    }

    /// A beacon that came twice (pushed late and asked for) takes one
    /// place: six copies of 2's beacon of step 0 in a buffer of 6 leave
    /// 1's beacon of step 0, which a buffer of copies would evict.
    #[test]
    fn copies_of_a_beacon_crowd_no_other_out() {
        let mut m = mailbox(); // n = 3: room for 6
        m.admit_beacon(Some(1), beacon(1, 0));
        for _ in 0..6 {
            m.admit_beacon(Some(2), beacon(2, 0));
        }
        assert_eq!(steps_and_senders(&m), vec![(0, 1), (0, 2)]);
        assert!(m.rejected.is_empty());
    }

    #[test]
    fn advancing_drops_stale_beacons_silently() {
        let mut m = mailbox();
        m.admit_beacon(Some(1), beacon(1, 0));
        m.admit_beacon(Some(2), beacon(2, 1));
        m.advance_to(1);
        assert!(m.rejected.is_empty());
        assert_eq!(steps_and_senders(&m), vec![(1, 2)]);
    }

    #[test]
    fn take_beacons_keeps_the_first_beacon_per_sender() {
        let mut m = mailbox();
        let first = beacon(1, 2);
        let mut second = beacon(1, 2);
        second.energy_left = 50.0;
        m.advance_to(2);
        m.admit_beacon(Some(1), first);
        m.admit_beacon(Some(1), second);
        m.admit_beacon(Some(2), beacon(2, 3));
        // The second of step 2 from 1 is not even held.
        assert_eq!(m.beacons.len(), 2);
        assert_eq!(m.take_beacons(2), vec![None, Some(first), None]);
        // The later step's beacon stays; step 2's are gone.
        assert_eq!(m.beacons, vec![beacon(2, 3)]);
        assert_eq!(m.take_beacons(3), vec![None, None, Some(beacon(2, 3))]);
        assert!(m.beacons.is_empty());
        assert!(m.rejected.is_empty());
    }

    // ---- measurement messages -----------------------------------------------

    #[test]
    fn a_sense_from_target_sim_is_stored() {
        let mut m = mailbox();
        m.admit_sense(true, Ok(sense(0)));
        assert_eq!(m.senses, vec![sense(0)]);
        assert!(m.rejected.is_empty());
        assert_eq!(m.take_sense(0), Some(sense(0)));
        assert!(m.senses.is_empty());
    }

    #[test]
    fn a_sense_not_from_target_sim_is_spoofed_and_not_stored() {
        let mut m = mailbox();
        m.admit_sense(false, Ok(sense(0)));
        // Spoofed is judged before decoding.
        m.admit_sense(false, malformed_sense());
        assert_eq!(m.rejected, vec![Reason::Spoofed, Reason::Spoofed]);
        assert!(m.senses.is_empty());
        assert_eq!(m.take_sense(0), None);
    }

    #[test]
    fn a_sense_that_does_not_decode_is_malformed() {
        let mut m = mailbox();
        m.admit_sense(true, malformed_sense());
        assert_eq!(m.rejected, vec![Reason::Malformed]);
        assert!(m.senses.is_empty());
    }

    #[test]
    fn a_connect_from_target_sim_is_kept_with_its_peers() {
        let mut m = mailbox();
        m.admit_connect(true, AgentSet::from_bits(0b101));
        assert_eq!(m.connect, Some(AgentSet::from_bits(0b101)));
        assert!(m.rejected.is_empty() && m.senses.is_empty());
    }

    #[test]
    fn a_connect_not_from_target_sim_is_spoofed_and_ignored() {
        let mut m = mailbox();
        m.admit_connect(false, AgentSet::from_bits(0b111));
        assert_eq!(m.connect, None);
        assert_eq!(m.rejected, vec![Reason::Spoofed]);
    }

    #[test]
    fn a_connect_message_is_not_a_sense() {
        // A hostile or confused sender that marks a message CONNECT cannot
        // have its fixes fused as a step's measurements.
        let w = SenseMsg::connect(AgentSet::from_bits(0b11));
        assert_eq!(
            w.to_sense(),
            Err(WireError::Kind(msgs::SenseKind::Connect as u32))
        );
        let (s, p, v) = sense(0);
        let mut w = SenseMsg::from_sense(&s, p, v);
        w.kind = 0;
        assert_eq!(w.to_sense(), Err(WireError::Kind(0)));
    }

    #[test]
    fn a_stale_sense_is_dropped_silently() {
        let mut m = mailbox();
        m.advance_to(3);
        m.admit_sense(true, Ok(sense(2)));
        assert!(m.rejected.is_empty());
        assert!(m.senses.is_empty());
    }

    #[test]
    fn take_sense_takes_the_newest_and_drops_the_older() {
        let mut m = mailbox();
        for k in [1, 3, 2, 4] {
            m.admit_sense(true, Ok(sense(k)));
        }
        let (s, position, velocity) = m.take_sense(2).expect("present");
        assert_eq!(s.k, 4);
        assert_eq!((position, velocity), (sense(4).1, sense(4).2));
        assert!(m.senses.is_empty());
        assert!(m.rejected.is_empty());
    }
}

//! One agent's book of the tracks it exchanges (`[fusion] mode =
//! "tracks"`; docs/model.md, "Track fusion"): what it last sent each peer
//! and last heard from it, from which it predicts the peer's picture; which
//! of its tracks a peer gets (event-triggered, rate-limited, no echo); and
//! the fusion of a received track into its estimate.

use super::SharedTrack;
use crate::filter::{self, Gaussian};
use crate::fusion::{self, Fusion, FusionMode};
use crate::linalg::Cov;

/// Per peer and target: the last track sent to it (with the step it was
/// sent at) and the last heard from it. Empty without track fusion.
#[derive(Clone, Debug, Default)]
pub(crate) struct TrackBook {
    sent: Vec<Vec<Option<(u64, SharedTrack)>>>,
    heard: Vec<Vec<Option<SharedTrack>>>,
}

/// The position trace of `t`'s covariance predicted to step `to` (∞ past
/// [`fusion::MAX_TRACK_AGE`]: nothing is known of it then).
fn predicted_trace(t: &SharedTrack, to: u64, f: &Cov, q: &Cov) -> f64 {
    let age = to.saturating_sub(t.k);
    if age > fusion::MAX_TRACK_AGE {
        return f64::INFINITY;
    }
    let mut p = t.cov;
    for _ in 0..age {
        p = filter::predict_cov(&p, f, q);
    }
    filter::position_trace(&p)
}

impl TrackBook {
    /// A book for `n` agents and `m` targets under `mode`.
    pub(crate) fn new(mode: FusionMode, n: usize, m: usize) -> Self {
        match mode {
            FusionMode::Measurements => TrackBook::default(),
            FusionMode::Tracks => TrackBook {
                sent: vec![vec![None; m]; n],
                heard: vec![vec![None; m]; n],
            },
        }
    }

    /// The tracks peer j gets at step k from our `beliefs` (of step `bk`):
    /// ours of each target whose position trace is at most
    /// (1 − `send-threshold`) times what we predict j's to be — the least
    /// of the picture its beacon announced (`announced`, per target, 0:
    /// none), the last track we sent it and the last it sent us, each
    /// predicted to `bk`; ∞ when nothing is known — and not sent to j in
    /// the last `track-period` steps. A peer whose track is as good as ours
    /// gets nothing back: no echo.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn for_peer(
        &self,
        j: usize,
        k: u64,
        bk: u64,
        beliefs: &[Option<Gaussian>],
        announced: &[f64],
        fz: &Fusion,
        f: &Cov,
        q: &Cov,
    ) -> Vec<SharedTrack> {
        if fz.mode != FusionMode::Tracks {
            return Vec::new();
        }
        let mut out = Vec::new();
        for (l, b) in beliefs.iter().enumerate() {
            let Some(b) = b else { continue };
            let sent = self.sent[j][l];
            if sent.is_some_and(|(at, _)| at + fz.track_period > k) {
                continue;
            }
            let told = Some(announced[l]).filter(|&t| t > 0.0);
            let theirs = sent
                .map(|(_, t)| t)
                .iter()
                .chain(self.heard[j][l].iter())
                .map(|t| predicted_trace(t, bk, f, q))
                .chain(told)
                .fold(f64::INFINITY, f64::min);
            if filter::position_trace(&b.cov) <= (1.0 - fz.send_threshold) * theirs {
                out.push(SharedTrack {
                    target: l as u32,
                    k: bk,
                    mean: b.mean,
                    cov: b.cov,
                });
            }
        }
        out
    }

    /// `tracks` went to peer j at step k.
    pub(crate) fn sent(&mut self, j: usize, k: u64, tracks: &[SharedTrack]) {
        for t in tracks {
            self.sent[j][t.target as usize] = Some((k, *t));
        }
    }

    /// A relay loop: peer j sent back the very track we last sent it
    /// (an honest peer never does: its track is of a later step, and it
    /// sends none as good as the one we gave it).
    pub(crate) fn is_echo(&self, j: usize, t: &SharedTrack) -> bool {
        self.sent
            .get(j)
            .and_then(|row| row.get(t.target as usize).copied().flatten())
            .is_some_and(|(_, sent)| sent == *t)
    }

    /// `t` came from peer j.
    pub(crate) fn heard(&mut self, j: usize, t: &SharedTrack) {
        self.heard_as(j, t.target as usize, t);
    }

    /// `t` came from peer j and is of our target (slot) l: with unknown
    /// association a peer's slots are not ours.
    pub(crate) fn heard_as(&mut self, j: usize, l: usize, t: &SharedTrack) {
        self.heard[j][l] = Some(*t);
    }
}

/// Track `t` predicted to step k.
pub(crate) fn predicted(t: &SharedTrack, k: u64, f: &Cov, q: &Cov) -> Gaussian {
    let mut g = Gaussian {
        mean: t.mean,
        cov: t.cov,
    };
    for _ in t.k..k {
        g = filter::predict(&g, f, q);
    }
    g
}

/// Fuse track `t`, predicted to step k, into `g` by covariance intersection
/// over the used states `0..dims`; with no estimate yet, the track is
/// taken as it is (ω = 0). Returns the estimate and ω, the weight of `g`.
pub(crate) fn fuse_track(
    g: Option<Gaussian>,
    t: &SharedTrack,
    k: u64,
    f: &Cov,
    q: &Cov,
    dims: usize,
) -> (Gaussian, f64) {
    let tr = predicted(t, k, f, q);
    match g {
        None => (tr, 0.0),
        // Both were checked positive definite; should round-off make one
        // fail, the estimate is kept.
        Some(prev) => fusion::intersect(&prev, &tr, dims).unwrap_or((prev, 1.0)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::State;
    use crate::model::{ConstantAcceleration, TransitionModel};
    use crate::set::AgentSet;

    fn fz() -> Fusion {
        Fusion {
            mode: FusionMode::Tracks,
            track_cost: 0.25,
            send_threshold: 0.2,
            track_period: 1,
            picture_weight: 0.3,
            floor: 0.0,
        }
    }

    /// A belief whose position trace is `trace` (P = trace/2 on each
    /// position, 1 elsewhere).
    fn belief(trace: f64) -> Gaussian {
        Gaussian {
            mean: State::zeros(),
            cov: Cov::from_diagonal(&State::from([trace / 2.0, trace / 2.0, 1.0, 1.0, 0.1, 0.1])),
        }
    }

    /// A belief of a target at rest, known to be (zero velocity and
    /// acceleration variance), its position trace `trace`: with [`fq`]'s
    /// model its trace stays what it is when predicted.
    fn still(trace: f64) -> Gaussian {
        let mut g = belief(trace);
        for i in 2..6 {
            g.cov[(i, i)] = 0.0;
        }
        g
    }

    /// No process noise.
    fn fq() -> (Cov, Cov) {
        let m = ConstantAcceleration { q: 0.0 };
        (m.transition(1.0), m.process_noise(1.0))
    }

    #[test]
    fn a_track_goes_only_where_the_peer_is_worse_by_the_threshold() {
        // Ours of target 0 has trace 8, of target 1 trace 10. Peer 1
        // announced 9.9 and 20: 8 ≤ 0.8 · 9.9 = 7.92 is false, 10 ≤ 16 is
        // true: only target 1's track goes. A peer that announced nothing
        // gets both.
        let (f, q) = fq();
        let book = TrackBook::new(FusionMode::Tracks, 3, 2);
        let beliefs = [Some(belief(8.0)), Some(belief(10.0))];
        let out = book.for_peer(1, 5, 4, &beliefs, &[9.9, 20.0], &fz(), &f, &q);
        assert_eq!(out.iter().map(|t| t.target).collect::<Vec<_>>(), vec![1]);
        assert_eq!((out[0].k, out[0].cov), (4, beliefs[1].unwrap().cov));
        let out = book.for_peer(2, 5, 4, &beliefs, &[0.0, 0.0], &fz(), &f, &q);
        assert_eq!(out.len(), 2);
        // Measurements mode sends none.
        let mut m = fz();
        m.mode = FusionMode::Measurements;
        assert!(
            book.for_peer(2, 5, 4, &beliefs, &[0.0; 2], &m, &f, &q)
                .is_empty()
        );
    }

    #[test]
    fn what_was_sent_or_heard_stands_for_the_peer_and_stops_an_echo() {
        // We sent peer 1 our target-0 track (trace 8) at step 5. At step 6
        // our track is no better (8): nothing goes (8 > 0.8 · 8), though its
        // beacon announced nothing. A peer that sent us a trace-9 track:
        // 8 ≤ 7.2 is false, nothing goes back to it either.
        let (f, q) = fq();
        let mut book = TrackBook::new(FusionMode::Tracks, 3, 1);
        let beliefs = [Some(still(8.0))];
        let sent = book.for_peer(1, 5, 4, &beliefs, &[0.0], &fz(), &f, &q);
        book.sent(1, 5, &sent);
        assert!(
            book.for_peer(1, 6, 5, &beliefs, &[0.0], &fz(), &f, &q)
                .is_empty()
        );
        let theirs = SharedTrack {
            target: 0,
            k: 5,
            ..sent[0]
        };
        let mut t9 = theirs;
        t9.cov = still(9.0).cov;
        book.heard(2, &t9);
        assert!(
            book.for_peer(2, 6, 5, &beliefs, &[0.0], &fz(), &f, &q)
                .is_empty()
        );
        // Our own track, sent back unchanged, is an echo; the peer's later
        // one is not.
        assert!(book.is_echo(1, &sent[0]));
        assert!(!book.is_echo(1, &theirs));
        assert!(!book.is_echo(2, &sent[0]));
    }

    #[test]
    fn the_rate_limit_holds_a_target_for_its_period() {
        // track-period 3: sent at step 5, not again at 6 or 7 however much
        // better ours becomes, again at 8.
        let (f, q) = fq();
        let mut book = TrackBook::new(FusionMode::Tracks, 2, 1);
        let z = Fusion {
            track_period: 3,
            ..fz()
        };
        let sent = book.for_peer(1, 5, 4, &[Some(belief(8.0))], &[0.0], &z, &f, &q);
        assert_eq!(sent.len(), 1);
        book.sent(1, 5, &sent);
        let better = [Some(belief(1.0))];
        for k in [6, 7] {
            assert!(
                book.for_peer(1, k, k - 1, &better, &[0.0], &z, &f, &q)
                    .is_empty()
            );
        }
        assert_eq!(book.for_peer(1, 8, 7, &better, &[0.0], &z, &f, &q).len(), 1);
    }

    #[test]
    fn a_received_track_is_predicted_to_now_then_intersected() {
        // A ca track of step 3 fused at step 5: two predictions, as the
        // filter's own; with no estimate it is taken as it is (ω = 0).
        let m = ConstantAcceleration { q: 1e-3 };
        let (f, q) = (m.transition(1.0), m.process_noise(1.0));
        let mut mean = State::zeros();
        mean[2] = 10.0;
        let t = SharedTrack {
            target: 0,
            k: 3,
            mean,
            cov: belief(4.0).cov,
        };
        let two = filter::predict(
            &filter::predict(&Gaussian { mean, cov: t.cov }, &f, &q),
            &f,
            &q,
        );
        let (g, w) = fuse_track(None, &t, 5, &f, &q, 6);
        assert_eq!((g, w), (two, 0.0));
        assert_eq!(g.mean[0], 20.0, "10 m/s for 2 s");
        // With an estimate that dominates it, the estimate (ω = 1).
        let sharp = belief(0.5);
        let (g, w) = fuse_track(Some(sharp), &t, 5, &f, &q, 6);
        assert_eq!((g.cov, w), (sharp.cov, 1.0));
    }

    /// The three-UAV launch text of agent.rs's tests under track fusion,
    /// with `sets`.
    fn tracks_settings(sets: &[&str]) -> crate::settings::Settings {
        let mut all = vec!["fusion.mode=\"tracks\"".to_string()];
        all.extend(sets.iter().map(|s| s.to_string()));
        crate::settings::parse("t.toml", crate::step::agent::tests::LAUNCH, &all).unwrap()
    }

    #[test]
    fn with_tracks_the_first_step_asks_every_peer() {
        // Three UAVs: agent 1's beacon of step 0 requests 0 and 2 with
        // tracks, nobody with the paper's exchange.
        let tracks = tracks_settings(&[]);
        assert_eq!(
            crate::step::Agent::new(&tracks, 1, 1).beacon(0).requests,
            AgentSet::from_bits(0b101)
        );
        let paper =
            crate::settings::parse("t.toml", crate::step::agent::tests::LAUNCH, &[]).unwrap();
        assert_eq!(
            crate::step::Agent::new(&paper, 1, 1).beacon(0).requests,
            AgentSet::from_bits(0)
        );
    }

    #[test]
    fn three_uavs_exchanging_tracks_in_a_loop_count_no_fix_twice() {
        // Every link on every step (centralized), tracks sent whenever ours
        // is no worse than the peer's (threshold 0): each UAV gets every
        // fix and, each step, both peers' tracks built from the same fixes.
        // A Kalman filter run by hand over the fixes agent 0 fused (every
        // UAV's, in its records) is what the fixes justify: no UAV's
        // covariance may fall below it. Fusing a track by a Kalman update
        // (counting its fixes again) falls below it within a few steps.
        let s = tracks_settings(&[
            "mode=\"centralized\"",
            "fusion.send-threshold=0",
            "steps=40",
        ]);
        let sink = crate::inproc::collect(&s, 1, crate::step::WireSizes::default());
        let (f, q) = (
            s.motion.transition(s.launch.dt),
            s.motion.process_noise(s.launch.dt),
        );
        let init = &s.launch.filter;
        let mut kf: Option<Cov> = None;
        let mut fused_tracks = 0;
        for k in 0..40 {
            let r0 = &sink.agents[0][k];
            if let Some(p) = kf.as_mut() {
                *p = filter::predict_cov(p, &f, &q);
            }
            for fx in &r0.fused {
                let r = crate::linalg::Mat2::new(fx.r[0], fx.r[1], fx.r[2], fx.r[3]);
                kf = Some(match kf {
                    None => {
                        let mut p = Cov::zeros();
                        p.fixed_view_mut::<2, 2>(0, 0).copy_from(&r);
                        let (sv, sa) = (
                            init.init_velocity_sd.powi(2),
                            init.init_acceleration_sd.powi(2),
                        );
                        for (i, v) in [(2, sv), (3, sv), (4, sa), (5, sa)] {
                            p[(i, i)] = v;
                        }
                        p
                    }
                    Some(p) => filter::update_cov(&p, &r),
                });
            }
            assert_eq!(r0.fused.len(), 3, "every UAV's fix, step {k}");
            let bound = kf.unwrap();
            for (i, recs) in sink.agents.iter().enumerate() {
                let r = &recs[k];
                fused_tracks += r.tracks_fused.len();
                let cov = r.targets[0].cov.as_ref().unwrap();
                let p = Cov::from_row_slice(cov);
                // P − P_fixes positive semidefinite (to round-off).
                let diff = p - bound;
                let least = diff.symmetric_eigen().eigenvalues.min();
                assert!(
                    least >= -1e-9 * bound.trace(),
                    "agent {i} step {k}: below the fixes' covariance by {least}"
                );
            }
        }
        assert!(fused_tracks > 40, "tracks flowed: {fused_tracks}");
    }

    /// Agent 0 of the tracks launch at step 1 with links to 1 and 2
    /// active, having fused step 0; and a valid share of peer `j` carrying
    /// `track`.
    fn agent_at_step_1() -> (crate::settings::Settings, crate::step::Agent) {
        use crate::linalg::Vec2;
        use crate::step::{Agent, Beacon, TargetSim};
        let s = tracks_settings(&["mode=\"centralized\""]);
        let mut a = Agent::new(&s, 0, 1);
        let mut sim = TargetSim::new(&s, 1);
        for k in 0..2 {
            let beacons: Vec<Option<Beacon>> = (0..3)
                .map(|j| Some(Agent::new(&s, j, 1).beacon(k)))
                .collect();
            let links = a.links(k, sim.sense_at(0, Vec2::new(-100.0, 0.0)), &beacons);
            assert_eq!(links.active, AgentSet::from_bits(0b110));
            if k == 0 {
                a.fuse(&[]);
                a.plan();
                a.conclude(crate::step::WireSizes::default());
                sim.advance();
            }
        }
        (s, a)
    }

    #[test]
    fn a_hostile_track_is_rejected_with_its_reason_and_changes_nothing() {
        use crate::step::Share;
        let (s, a0) = agent_at_step_1();
        let good = SharedTrack {
            target: 0,
            k: 0,
            mean: State::from([1.0, 2.0, 10.0, 0.0, 0.0, 0.0]),
            cov: belief(50.0).cov,
        };
        let share = |t: SharedTrack| Share {
            sender: 1,
            k: 1,
            fixes: vec![],
            tracks: vec![t],
        };
        let floor = s.fusion.floor;
        assert!(floor > 0.0);
        let mut nan = good;
        nan.mean[3] = f64::NAN;
        let mut asym = good;
        asym.cov[(0, 2)] = 0.5;
        let mut tiny = good;
        tiny.cov = belief(floor).cov; // least eigenvalue floor/2 < floor
        let cases: Vec<(Share, &str)> = vec![
            (share(nan), "non_finite"),
            (share(asym), "bad_covariance"),
            (share(tiny), "too_certain"),
            (share(SharedTrack { target: 7, ..good }), "unknown_target"),
            (share(SharedTrack { k: 1, ..good }), "wrong_step"),
            (
                Share {
                    tracks: vec![good, good],
                    ..share(good)
                },
                "duplicate",
            ),
            (
                Share {
                    sender: 2,
                    ..share(good)
                },
                "",
            ),
        ];
        let clean = {
            let mut a = agent_at_step_1().1;
            a.fuse(&[]);
            a.conclude(crate::step::WireSizes::default()).0
        };
        for (bad, why) in cases {
            let mut a = agent_at_step_1().1;
            a.fuse(std::slice::from_ref(&bad));
            let rec = a.conclude(crate::step::WireSizes::default()).0;
            let rej = serde_json::to_value(&rec.rejected).unwrap();
            if why.is_empty() {
                // The control: a valid track from peer 2 is fused.
                assert_eq!(rec.rejected.total, 0, "{rej}");
                assert_eq!(rec.tracks_fused.len(), 1);
                continue;
            }
            assert_eq!(rec.rejected.total, 1, "{why}: {rej}");
            assert_eq!(rej[why], 1, "{why}: {rej}");
            assert!(rec.tracks_fused.is_empty());
            assert_eq!(rec.targets, clean.targets, "{why}: the estimate moved");
        }
        // An echo: what agent 0 sent peer 1 at step 1 returned as is.
        let mut a = a0;
        let out = a.outgoing();
        let sent = out
            .iter()
            .find(|(j, _)| *j == 1)
            .map(|(_, s)| s.tracks.clone())
            .unwrap();
        assert_eq!(
            sent.len(),
            1,
            "a first track goes to a peer that announced none"
        );
        a.fuse(&[Share {
            sender: 1,
            k: 1,
            fixes: vec![],
            tracks: sent,
        }]);
        let rec = a.conclude(crate::step::WireSizes::default()).0;
        assert_eq!(rec.rejected.echo, 1, "{:?}", rec.rejected);
    }

    /// `multi-5uav-3tgt` seed 6 in process under `sets`: per step k of
    /// 100..150, agent 0's target-0 error, its distance to target 0, the
    /// distance of the centroid it flies toward from target 0, and whether
    /// it follows target 0 alone.
    fn seed_6(sets: &[&str]) -> Vec<(f64, f64, f64, bool)> {
        let text = include_str!("../../../launch/multi-5uav-3tgt.toml");
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let s = crate::settings::parse("multi-5uav-3tgt.toml", text, &sets).unwrap();
        let sink = crate::inproc::collect(&s, 6, crate::step::WireSizes::default());
        (100..150)
            .map(|k| {
                let r = &sink.agents[0][k];
                let x = sink.truth[k].targets[0].state;
                let m = r.targets[0].mean.as_ref().unwrap();
                let e = (m[0] - x[0]).hypot(m[1] - x[1]);
                let d = (r.position[0] - x[0]).hypot(r.position[1] - x[1]);
                let c = r.planner.centroid;
                let dc = (c[0] - x[0]).hypot(c[1] - x[1]);
                let alone = r.assignment.as_ref().unwrap().targets == [0];
                (e, d, dc, alone)
            })
            .collect()
    }

    #[test]
    fn a_loosely_known_pair_does_not_pull_a_lone_follower_off_its_target() {
        // Seed 6, steps 100–149: UAV 0 follows target 0 alone, 2–3 km from
        // the pair 1, 2. With the paper's exchange and eq. 9 it knows the
        // pair only from its own sensor (σr = 0.1 · range: 200–300 m), its
        // clusters now and then merge the pair with target 0, and its
        // centroid jumps over 1 km off target 0 (it drifts up to 200 m off,
        // its error up to 13 m). With tracks, and clusters seen with the
        // sharper estimate's covariance (`clustering.distance =
        // "sharper"`), a loosely known pair cannot join target 0: UAV 0
        // follows it alone at every step, its centroid never 1 km off, and
        // its error is under half the sensor's range noise at its range on
        // average (σr = 0.1 · max(r0, d), r0 = 50 m: the bar of the
        // multi-target e2e test).
        let paper = seed_6(&[]);
        assert!(
            paper.iter().any(|&(_, _, dc, alone)| !alone && dc > 1000.0),
            "the drift this test is about is not there"
        );
        let fused = seed_6(&["fusion.mode=\"tracks\"", "clustering.distance=\"sharper\""]);
        for (i, &(_, _, dc, alone)) in fused.iter().enumerate() {
            assert!(
                alone && dc < 1000.0,
                "k {}: UAV 0 pulled off target 0",
                100 + i
            );
        }
        let ratio = fused
            .iter()
            .map(|&(e, d, _, _)| e / (0.1 * d.max(50.0)))
            .sum::<f64>()
            / fused.len() as f64;
        assert!(ratio < 0.5, "error / σr = {ratio:.3}");
    }
}

//! In-process mode: the whole run in one thread, messages moved in memory.
//!
//! This is not a second process model: it calls the same [`crate::step`]
//! functions, in the same order, as the `target-sim` and `agent` binaries do
//! over iceoryx2, so the same launch file and seed give byte-identical traces.
//! It exists for Monte Carlo speed and as the reference the multi-process
//! runs are tested against.

use crate::settings::Settings;
use crate::step::{Agent, Beacon, Share, TargetSim, WireSizes};
use crate::trace::{AgentRecord, TruthRecord};

/// Where the records go (files, memory, a summary).
pub trait Sink {
    fn truth(&mut self, record: &TruthRecord);
    fn agent(&mut self, id: usize, record: &AgentRecord);
    /// Wall-clock planner time of agent `id` at step `k`, in ns.
    fn timing(&mut self, id: usize, k: u64, planner_ns: u64);
}

/// colro reads no clock: the caller measures, here the planner's call, and
/// paces the steps (`protocol.pacing = "realtime"`).
pub trait Timer {
    /// Time one decision, in ns. `f` is given the decision's stop signal:
    /// a real-time caller's deadline (`planner.deadline-ms`), else never.
    fn time(&mut self, f: &mut dyn FnMut(&dyn Fn() -> bool)) -> u64;
    /// Called as step k starts; a real-time caller blocks here until the
    /// step's wall-clock start. The default does not wait.
    fn pace(&mut self, _k: u64) {}
}

/// A timer for tests and batch studies that need no wall time.
pub struct NoTimer;

impl Timer for NoTimer {
    fn time(&mut self, f: &mut dyn FnMut(&dyn Fn() -> bool)) -> u64 {
        f(&crate::planner::never);
        0
    }
}

/// A sink that keeps everything in memory (batch studies, tests).
#[derive(Debug, Default, Clone)]
pub struct Collect {
    pub truth: Vec<TruthRecord>,
    pub agents: Vec<Vec<AgentRecord>>,
    /// Planner wall time per agent per step, µs.
    pub timing_us: Vec<Vec<f64>>,
}

impl Sink for Collect {
    fn truth(&mut self, record: &TruthRecord) {
        self.truth.push(record.clone());
    }
    fn agent(&mut self, id: usize, record: &AgentRecord) {
        if self.agents.len() <= id {
            self.agents.resize(id + 1, Vec::new());
        }
        self.agents[id].push(record.clone());
    }
    fn timing(&mut self, id: usize, _k: u64, planner_ns: u64) {
        if self.timing_us.len() <= id {
            self.timing_us.resize(id + 1, Vec::new());
        }
        self.timing_us[id].push(planner_ns as f64 / 1e3);
    }
}

/// Run `settings` with `seed` to the end; `wire` gives the wire sizes the
/// byte counters count.
pub fn run(
    settings: &Settings,
    seed: u64,
    wire: WireSizes,
    sink: &mut dyn Sink,
    timer: &mut dyn Timer,
) {
    let n = settings.n();
    let mut sim = TargetSim::new(settings, seed);
    let mut agents: Vec<Agent> = (0..n).map(|i| Agent::new(settings, i, seed)).collect();
    for k in 0..settings.launch.steps {
        timer.pace(k);
        sink.truth(&sim.truth_record());
        let positions: Vec<_> = agents.iter().map(|a| a.state().position).collect();
        let senses: Vec<_> = (0..n).map(|i| sim.sense(i, &positions)).collect();
        let beacons: Vec<Option<Beacon>> = agents.iter().map(|a| Some(a.beacon(k))).collect();
        let linked: Vec<_> = agents
            .iter_mut()
            .zip(senses)
            .map(|(a, sense)| a.begin(k, sense, &beacons))
            .collect();
        let mut inbox: Vec<Vec<Share>> = vec![Vec::new(); n];
        let mut sent = Vec::with_capacity(n);
        for step in linked {
            let (step, shares) = step.outgoing();
            for (j, share) in shares {
                inbox[j].push(share);
            }
            sent.push(step);
        }
        for (i, step) in sent.into_iter().enumerate() {
            // FnMut: the timer calls it once, moving the step on.
            let mut fused = Some(step.fuse(&inbox[i]));
            let mut planned = None;
            let ns = timer.time(&mut |stop| {
                planned = fused.take().map(|f| f.plan_within(stop));
            });
            let (record, _done) = planned.expect("timed once").conclude(wire);
            sink.agent(i, &record);
            sink.timing(i, k, ns);
        }
        sim.advance();
    }
}

/// A run to the end, untimed, its records collected: what a test or a
/// study that reads the records back wants of [`run`].
pub fn collect(settings: &Settings, seed: u64, wire: WireSizes) -> Collect {
    let mut sink = Collect::default();
    run(settings, seed, wire, &mut sink, &mut NoTimer);
    sink
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_estimate_no_fix_updates_for_delete_after_steps_is_deleted() {
        // come-and-go's target 0 vanishes at step 100: every agent's last
        // fix of it is at 99 (P_D 1, no sensing range, fixes shared, no
        // tracks), so with delete-after 5 the steps 100–104 go without and
        // each agent deletes it at 104, and has no estimate of it from
        // then on; nothing else is ever deleted.
        let text = include_str!("../../launch/come-and-go-5uav-3tgt.toml");
        let s = crate::settings::parse(
            "come-and-go.toml",
            text,
            &["steps=110".into(), "tracker.delete-after=5".into()],
        )
        .unwrap();
        let wire = WireSizes {
            share: 64,
            track: 0,
        };
        let sink = collect(&s, s.launch.seed, wire);
        for (i, recs) in sink.agents.iter().enumerate() {
            for r in recs {
                let want: &[u32] = if r.k == 104 { &[0] } else { &[] };
                assert_eq!(r.deleted, want, "agent {i}, k = {}", r.k);
                let zero = r.targets.iter().find(|t| t.id == 0).unwrap();
                assert_eq!(zero.mean.is_none(), r.k >= 104, "agent {i}, k = {}", r.k);
            }
        }
        // Without the key (the file's [tracker] emptied) nothing is
        // deleted: the estimate goes on.
        let s = crate::settings::parse(
            "come-and-go.toml",
            text,
            &["steps=110".into(), "tracker={}".into()],
        )
        .unwrap();
        let sink = collect(&s, s.launch.seed, wire);
        assert!(sink.agents.iter().flatten().all(|r| r.deleted.is_empty()));
        assert!(sink.agents[0][109].targets[0].mean.is_some());
    }

    #[test]
    fn with_every_target_seen_and_no_clutter_unknown_association_gives_the_known_estimates() {
        // single-3uav (P_D 1, no clutter): with unknown association, a
        // track confirmed at its first detection (M-of-N, 1 of 1) and no
        // detection ever outside its track's gate, association is trivial
        // and every agent's estimate at every step is bit for bit the
        // known-association one (its one track in slot 0), its fixes fused
        // in the same order with the same R. Deleting after 5 steps never
        // happens (every step detects the target).
        let text = include_str!("../../launch/single-3uav.toml");
        let wire = WireSizes {
            share: 64,
            track: 0,
        };
        let known = crate::settings::parse("single-3uav.toml", text, &[]).unwrap();
        let unknown = crate::settings::parse(
            "single-3uav.toml",
            text,
            &[
                "sensor.association=\"unknown\"".into(),
                "tracker.management=\"m-of-n\"".into(),
                "tracker.confirm-hits=1".into(),
                "tracker.confirm-steps=1".into(),
                "tracker.delete-after=5".into(),
            ],
        )
        .unwrap();
        let a = collect(&known, 1, wire);
        let b = collect(&unknown, 1, wire);
        for (i, (ra, rb)) in a.agents.iter().zip(&b.agents).enumerate() {
            assert_eq!(ra.len(), 150);
            for (x, y) in ra.iter().zip(rb) {
                assert_eq!(x.targets, y.targets, "agent {i}, k = {}", x.k);
                assert_eq!(x.position, y.position, "agent {i}, k = {}", x.k);
                let z = |r: &AgentRecord| -> Vec<([f64; 2], [f64; 4])> {
                    r.fused.iter().map(|f| (f.z, f.r)).collect()
                };
                assert_eq!(z(x), z(y), "agent {i}, k = {}", x.k);
                assert_eq!(y.tracks.len(), 1, "agent {i}, k = {}", x.k);
                assert!(y.deleted.is_empty());
            }
        }
    }

    #[test]
    fn two_agents_tracks_of_one_target_end_as_one() {
        // multi-5uav-3tgt, seed 2, P_D 1, no clutter, unknown association
        // and track fusion: each agent's tracks have local ids, a peer's
        // come in the peer's slots. Associated track to track, a peer's
        // track of a target the agent tracks is fused into that track
        // (its id held at the step before), never started beside it; at
        // the run's end every agent holds three confirmed tracks, each
        // nearest another target. Starting every peer's track as a new
        // one would leave (until a merge) two of one target; fusing by
        // slot would pull tracks of different targets together.
        let text = include_str!("../../launch/multi-5uav-3tgt.toml");
        let s = crate::settings::parse(
            "multi-5uav-3tgt.toml",
            text,
            &[
                "sensor.association=\"unknown\"".into(),
                "tracker.delete-after=5".into(),
                "fusion.mode=\"tracks\"".into(),
            ],
        )
        .unwrap();
        let wire = WireSizes {
            share: 64,
            track: 64,
        };
        let sink = collect(&s, 2, wire);
        let truth = sink.truth.last().unwrap();
        for (i, recs) in sink.agents.iter().enumerate() {
            let mut into_held = 0;
            for w in recs.windows(2) {
                let held: Vec<u32> = w[0].tracks.iter().map(|t| t.id).collect();
                into_held += w[1]
                    .tracks_fused
                    .iter()
                    .filter(|f| held.contains(&f.target))
                    .count();
            }
            assert!(into_held > 0, "agent {i} fused no peer's track");
            let last = recs.last().unwrap();
            let mut nearest: Vec<u32> = last
                .tracks
                .iter()
                .filter(|t| t.status == crate::tracker::Status::Confirmed)
                .map(|t| {
                    let d = |x: &crate::trace::TruthTarget| {
                        (t.mean[0] - x.state[0]).hypot(t.mean[1] - x.state[1])
                    };
                    let near = truth
                        .targets
                        .iter()
                        .min_by(|a, b| d(a).total_cmp(&d(b)))
                        .unwrap();
                    near.id
                })
                .collect();
            nearest.sort();
            assert_eq!(nearest, [0, 1, 2], "agent {i}: {:?}", last.tracks);
        }
    }
}

//! Beacon range and beacon cells (`uav.r-beacon`; docs/protocol.md,
//! "Neighbourhoods") over real processes and iceoryx2.

use colro_core::trace::AgentRecord;

/// With a beacon range wider than the swarm every peer is heard, so beacon
/// cells must change nothing: the traces are the one beacon service's
/// byte for byte. The three UAVs of single-3uav fly about 1.7 km east in
/// 60 steps and cross cells: with r-beacon 300 m, v-max 35 m/s and dt 1 s
/// a cell is 2·(300 + 2·35) = 740 m wide, and each UAV's cell changes
/// (checked below from the trace, by that width), so the agents open and
/// close cells as they fly. The UAVs stay within 172 m of each other.
#[test]
fn beacon_cells_change_nothing_when_every_peer_is_in_range() {
    // Over processes, under timeouts no stall reaches: no peer is lost
    // but by the beacon range.
    let sets = |extra: &[&'static str]| {
        let mut v = vec!["--set", "steps=60", "--set", "uav.r-comm=300"];
        for e in extra {
            v.extend(["--set", e]);
        }
        v.extend(e2e::PATIENT);
        v
    };
    let launch = "launch/single-3uav.toml";
    let cells = e2e::run_launch(launch, "beacon-cells", &sets(&["uav.r-beacon=300"]), false);
    let global = e2e::run_launch(launch, "beacon-global", &sets(&[]), false);
    e2e::same_traces(&cells, &global, 3);
    for i in 0..3 {
        let recs = e2e::agent_trace(&cells, i);
        assert_eq!(recs.len(), 60);
        assert!(
            e2e::cell_changes(&recs, 740.0) >= 2,
            "agent {i} stayed in its cells"
        );
        assert!(recs.iter().all(|r| r.peers_lost.is_empty()));
    }
}

/// launch/swarm-wide.toml: four groups of four, 6 km apart, with r-comm
/// and r-beacon 2 km. Each UAV hears the three others of its group and no
/// one else, at every step, and loses nobody; the multi-process traces are
/// the in-process ones.
#[test]
fn a_swarm_wider_than_its_radios_hears_its_group_only() {
    let sets = [&["--set", "steps=5"][..], &e2e::PATIENT].concat();
    let multi = e2e::run_launch("launch/swarm-wide.toml", "beacon-wide", &sets, false);
    let inproc = e2e::run_launch(
        "launch/swarm-wide.toml",
        "beacon-wide-in",
        &[&sets[..], &["--in-process"]].concat(),
        false,
    );
    e2e::same_traces(&multi, &inproc, 16);
    for i in 0..16 {
        let others: Vec<u32> = (0..16).filter(|j| j / 4 != i / 4).collect();
        for r in e2e::agent_trace(&multi, i as usize) {
            assert_eq!(r.peers_unheard, others, "agent {i}");
            assert!(r.peers_lost.is_empty(), "agent {i}");
        }
    }
}

/// A restarted agent with beacon cells (docs/protocol.md, "Beacons: range
/// and cells"): it opens the cells around where it resumes, not its
/// start, on its first measurement k. Its peers' beacons of k were sent
/// before that, and those of k + 1 may be (a peer can finish step k
/// first); from k + 2 on they are sent after its done(k), so after its
/// cells were open (colro_core::step::cells): it loses no peer from then
/// on, and its peers hear it from k + 1, whose beacon it sends through
/// the publishers it opened at k. Agent 1 of single-3uav (r-beacon 300 m:
/// cells 740 m wide, read within 370 m) is killed at step 60, over 1 km
/// from its start, and restarted.
#[test]
fn a_restarted_agent_with_beacon_cells_hears_and_is_heard_again() {
    restarted_with_cells("beacon-restart", &[]);
}

/// The timeouts of [`restarted_with_cells`]: a peer timeout of 10 s, five
/// times the longest stall seen on this machine, so that a peer lost after
/// the return is the protocol's doing, not the machine's. The return
/// costs one or two (over iceoryx2, the restarted agent waits one for its
/// peers' beacons of its first step, sent before its cells were open,
/// while a peer waits one for its first beacon and another for the share
/// it was owed, which the restarted agent, having lost them, does not
/// send). So a step timeout far above twice the peer timeout, or
/// target-sim would time that peer out.
const RESTART_TIMEOUTS: [&str; 4] = [
    "--set",
    "protocol.peer-timeout-ms=10000",
    "--set",
    "protocol.step-timeout-ms=60000",
];

/// The restart of [`a_restarted_agent_with_beacon_cells_hears_and_is_heard_again`]
/// as run `name`, with `extra` arguments (zenoh.rs: over zenoh), under
/// [`RESTART_TIMEOUTS`]. The run is held until the restarted agent and its
/// peers are 30 steps past its return, then interrupted.
pub(crate) fn restarted_with_cells(name: &str, extra: &[&str]) {
    let dir = e2e::fresh_dir(name);
    let out = dir.join("run");
    let id = e2e::run_id(name);
    let mut ranged = vec![
        "--restart",
        "--set",
        "uav.r-comm=300",
        "--set",
        "uav.r-beacon=300",
    ];
    ranged.extend_from_slice(&e2e::HELD);
    ranged.extend_from_slice(extra);
    let run = e2e::start_with(&out, &id, &ranged, &RESTART_TIMEOUTS);
    e2e::wait_records(&out, 1, 60);
    e2e::kill(e2e::pid_of(&id, "agent", "--id 1"), "-KILL");
    // Its first step back, as the restarted agent logs it: after a gap if
    // target-sim had moved on without it, or the very step the dead one
    // left (a restart within the step timeout, which counts as the dead
    // one's report of the step it died in).
    let line = e2e::wait_log(&out.join("agent-1.log"), "its return", |l| {
        l.contains("rejoined the run")
    });
    let back: u64 = e2e::log_field(&line, "k").unwrap().parse().unwrap();
    for i in 0..3 {
        e2e::wait_trace(&out, i, "30 steps past the return", |r| {
            e2e::last_k(r).is_some_and(|k| k >= back + 30)
        });
    }
    let said = e2e::stderr_of(&e2e::interrupt(run));
    assert!(
        said.contains("agent-1 ended with") && said.contains("restarted agent-1 (restart 1 of"),
        "the loss and the restart are reported: {said}"
    );
    let recs: Vec<AgentRecord> = e2e::interrupted_jsonl(&out.join("agent-1.jsonl"));
    let at = recs
        .iter()
        .position(|r| r.k == back)
        .expect("a record of its first step back");
    let k = |r: &AgentRecord| r.k;
    assert!(
        recs.windows(2).all(|w| k(&w[1]) > k(&w[0])),
        "steps increase"
    );
    // Every step before its death and after its return.
    let every = |recs: &[AgentRecord], from: u64| {
        recs.iter()
            .enumerate()
            .all(|(j, r)| k(r) == from + j as u64)
    };
    assert!(every(&recs[..at], 0), "before its death");
    assert!(every(&recs[at..], back), "after its return");
    assert!(recs[at].targets[0].prior_mean.is_none(), "a fresh filter");
    // The cells it read at its start (those meeting the square of
    // half-side 300 + 2·35·1 = 370 m around it, of 740 m) are none of those
    // around where it resumed: they would not carry its peers' beacons.
    let listen = |r: &AgentRecord| {
        let span =
            |v: f64| ((v - 370.0) / 740.0).floor() as i64..=((v + 370.0) / 740.0).floor() as i64;
        let [x, y] = r.position;
        let (xs, ys) = (span(x), span(y));
        let mut cells = Vec::new();
        for y in ys {
            for x in xs.clone() {
                cells.push((x, y));
            }
        }
        cells
    };
    let (at_start, resumed) = (listen(&recs[0]), listen(&recs[at]));
    assert!(
        at_start.iter().all(|c| !resumed.contains(c)),
        "{at_start:?} {resumed:?}"
    );
    // Steps k and k + 1 may lose the peers; none is lost after them.
    for r in &recs[at + 2..] {
        assert!(r.peers_lost.is_empty(), "k = {}: {:?}", r.k, r.peers_lost);
    }
    // And its peers, which ran every step, hear it again from the step
    // after its return on.
    for i in [0, 2] {
        let peer: Vec<AgentRecord> = e2e::interrupted_jsonl(&out.join(format!("agent-{i}.jsonl")));
        assert!(every(&peer, 0), "agent {i}: every step");
        for r in peer.iter().filter(|r| k(r) > back) {
            assert!(
                r.peers_lost.is_empty(),
                "agent {i}, k = {}: {:?}",
                r.k,
                r.peers_lost
            );
        }
    }
}

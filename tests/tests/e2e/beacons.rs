//! Beacon range and beacon cells (`uav.r-beacon`; docs/protocol.md,
//! "Neighbourhoods") over real processes and iceoryx2.

use std::fs;

fn same_traces(a: &std::path::Path, b: &std::path::Path, n: usize) {
    for name in (0..n)
        .map(|i| format!("agent-{i}.jsonl"))
        .chain(["truth.jsonl".to_string()])
    {
        // Not assert_eq!: a difference would print two traces as bytes.
        assert!(
            fs::read(a.join(&name)).unwrap() == fs::read(b.join(&name)).unwrap(),
            "{name}: {} differs from {}",
            a.display(),
            b.display()
        );
    }
}

/// With a beacon range wider than the swarm every peer is heard, so beacon
/// cells must change nothing: the traces are the one beacon service's
/// byte for byte. The three UAVs of single-3uav fly about 1.7 km east in
/// 60 steps and cross cells: with r-beacon 300 m, v-max 35 m/s and dt 1 s
/// a cell is 2·(300 + 2·35) = 740 m wide, and each UAV's cell changes
/// (checked below from the trace, by that width), so the agents open and
/// close cells as they fly. The UAVs stay within 172 m of each other.
#[test]
fn beacon_cells_change_nothing_when_every_peer_is_in_range() {
    let sets = |extra: &[&'static str]| {
        let mut v = vec!["--set", "steps=60", "--set", "uav.r-comm=300"];
        for e in extra {
            v.extend(["--set", e]);
        }
        v
    };
    let launch = "launch/single-3uav.toml";
    let cells = e2e::run_launch(launch, "beacon-cells", &sets(&["uav.r-beacon=300"]), false);
    let global = e2e::run_launch(launch, "beacon-global", &sets(&[]), false);
    same_traces(&cells, &global, 3);
    for i in 0..3 {
        let recs = e2e::jsonl(&cells.join(format!("agent-{i}.jsonl")));
        assert_eq!(recs.len(), 60);
        assert!(
            e2e::cell_changes(&recs, 740.0) >= 2,
            "agent {i} stayed in its cells"
        );
        assert!(
            recs.iter()
                .all(|r| r["peers_lost"] == serde_json::json!([]))
        );
    }
}

/// launch/swarm-wide.toml: four groups of four, 6 km apart, with r-comm
/// and r-beacon 2 km. Each UAV hears the three others of its group and no
/// one else, at every step, and loses nobody; the multi-process traces are
/// the in-process ones.
#[test]
fn a_swarm_wider_than_its_radios_hears_its_group_only() {
    let sets = ["--set", "steps=5"];
    let multi = e2e::run_launch("launch/swarm-wide.toml", "beacon-wide", &sets, false);
    let inproc = e2e::run_launch(
        "launch/swarm-wide.toml",
        "beacon-wide-in",
        &[&sets[..], &["--in-process"]].concat(),
        false,
    );
    same_traces(&multi, &inproc, 16);
    for i in 0..16u64 {
        let others: Vec<u64> = (0..16).filter(|j| j / 4 != i / 4).collect();
        for r in e2e::jsonl(&multi.join(format!("agent-{i}.jsonl"))) {
            assert_eq!(r["peers_unheard"], serde_json::json!(others), "agent {i}");
            assert_eq!(r["peers_lost"], serde_json::json!([]), "agent {i}");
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

/// The restart of [`a_restarted_agent_with_beacon_cells_hears_and_is_heard_again`]
/// as run `name`, with `extra` arguments (zenoh.rs: over zenoh).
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
    ranged.extend_from_slice(extra);
    let mut run = e2e::start_with(&out, &id, &ranged, &e2e::FAST);
    e2e::wait_records(&out, 1, 60);
    e2e::kill(e2e::pid_of(&id, "agent", "--id 1"), "-KILL");
    assert_eq!(run.wait().unwrap().code(), Some(3), "the loss is reported");
    let recs = e2e::jsonl(&out.join("agent-1.jsonl"));
    // Its first step back, as the restarted agent logs it: usually after a
    // gap (target-sim timed the dead agent out first), but a restart
    // quicker than the step timeout (seen over zenoh, whose agents free no
    // dead node first) resumes at the very step the dead one left.
    let back = e2e::rejoined_at(&out, 1);
    let at = recs
        .iter()
        .position(|r| r["k"] == back)
        .expect("a record of its first step back");
    let k = |r: &serde_json::Value| r["k"].as_u64().unwrap();
    assert!(
        recs.windows(2).all(|w| k(&w[1]) > k(&w[0])),
        "steps increase"
    );
    assert_eq!(k(recs.last().unwrap()), 149, "it ran to the end");
    assert!(
        recs[at]["targets"][0]["prior_mean"].is_null(),
        "a fresh filter"
    );
    // The cells it read at its start (those meeting the square of
    // half-side 300 + 2·35·1 = 370 m around it, of 740 m) are none of those
    // around where it resumed: they would not carry its peers' beacons.
    let listen = |r: &serde_json::Value| {
        let span =
            |v: f64| ((v - 370.0) / 740.0).floor() as i64..=((v + 370.0) / 740.0).floor() as i64;
        let p = &r["position"];
        let (xs, ys) = (span(p[0].as_f64().unwrap()), span(p[1].as_f64().unwrap()));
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
        assert_eq!(r["peers_lost"], serde_json::json!([]), "k = {}", r["k"]);
    }
    // And its peers hear it again from the step after its return on.
    for i in [0, 2] {
        for r in e2e::jsonl(&out.join(format!("agent-{i}.jsonl"))) {
            if r["k"].as_u64().unwrap() > back {
                assert_eq!(
                    r["peers_lost"],
                    serde_json::json!([]),
                    "agent {i}, k = {}",
                    r["k"]
                );
            }
        }
    }
}

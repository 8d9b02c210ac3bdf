//! End to end over zenoh (docs/protocol.md, "Transports"): the same launch
//! file and seed give byte-identical traces over zenoh on loopback and over
//! iceoryx2, in both zenoh modes. Each test has its own run id, directory
//! and free TCP ports on 127.0.0.1. The zenoh runs need the `zenoh` feature
//! (`cargo test -p e2e --features zenoh --test e2e zenoh::`); without it, a launch
//! file asking for zenoh is refused with the rebuild command.

#[cfg(feature = "zenoh")]
use std::fs;

use e2e::{colro, fresh_dir};

const LAUNCH: &str = "launch/single-3uav.toml";

#[cfg(feature = "zenoh")]
use e2e::zenoh_sets;

#[cfg(feature = "zenoh")]
fn run_with(name: &str, sets: &[String]) -> std::path::PathBuf {
    let mut extra: Vec<&str> = Vec::new();
    for s in sets {
        extra.extend(["--set", s.as_str()]);
    }
    e2e::run_launch(LAUNCH, name, &extra, false)
}

/// The trace files of a 3-UAV run, which must match byte for byte.
#[cfg(feature = "zenoh")]
fn traces() -> Vec<String> {
    (0..3)
        .map(|i| format!("agent-{i}.jsonl"))
        .chain(["truth.jsonl".to_string()])
        .collect()
}

/// Timeouts no stall reaches ([`e2e::PATIENT`]), as `--set` values: for
/// the runs whose traces are compared, so that no peer or agent is timed
/// out.
#[cfg(feature = "zenoh")]
fn patient() -> Vec<String> {
    e2e::PATIENT
        .iter()
        .filter(|a| **a != "--set")
        .map(|a| a.to_string())
        .collect()
}

#[cfg(feature = "zenoh")]
#[test]
fn three_agents_over_zenoh_give_the_iceoryx2_traces_in_peer_and_client_mode() {
    let ice = run_with("zref-ice", &patient());
    for mode in ["peer", "client"] {
        let mut sets = zenoh_sets(mode, 3);
        sets.extend(patient());
        let z = run_with(&format!("z-{mode}"), &sets);
        // The run really went over zenoh: the resolved launch file says so.
        let launch = fs::read_to_string(z.join("launch.toml")).unwrap();
        assert!(launch.contains("transport = \"zenoh\""), "{launch}");
        for name in traces() {
            let a = fs::read(ice.join(&name)).unwrap();
            let b = fs::read(z.join(&name)).unwrap();
            assert!(!a.is_empty(), "{name}: empty");
            assert!(a == b, "{name}: zenoh ({mode}) differs from iceoryx2");
        }
        // Every step of every agent is there (150 in the launch file),
        // and target-sim timed each.
        let timing = fs::read_to_string(z.join("target-sim.timing.jsonl")).unwrap();
        assert_eq!(timing.lines().count(), 150, "{mode}");
    }
}

#[cfg(feature = "zenoh")]
#[test]
fn bad_zenoh_settings_fail_before_any_process_starts() {
    let dir = fresh_dir("zbad");
    let out = dir.join("run");
    // (sets, key the error must name)
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["transport=\"zenoh\""], "zenoh.target-sim"),
        (
            vec![
                "transport=\"zenoh\"",
                "zenoh.target-sim=\"tcp/0.0.0.0:7447\"",
            ],
            "zenoh.target-sim",
        ),
        (
            vec![
                "transport=\"zenoh\"",
                "zenoh.target-sim=\"tcp/127.0.0.1:7447\"",
                "zenoh.agents=[\"tcp/127.0.0.1:7448\"]",
            ],
            "zenoh.agents",
        ),
        (vec!["transport=\"carrier-pigeon\""], "transport"),
    ];
    for (sets, key) in cases {
        let mut args = vec!["run", LAUNCH, "--out", out.to_str().unwrap(), "--quiet"];
        for s in &sets {
            args.extend(["--set", s]);
        }
        let o = colro(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{sets:?}: {err}");
        assert!(err.contains(key), "{sets:?}: {err}");
        assert!(!out.exists(), "{sets:?}: a run directory was made");
    }
}

#[cfg(not(feature = "zenoh"))]
#[test]
fn zenoh_in_a_build_without_it_says_to_rebuild() {
    let dir = fresh_dir("znofeature");
    let out = dir.join("run");
    let o = colro(&[
        "run",
        LAUNCH,
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--set",
        "transport=\"zenoh\"",
        "--set",
        "zenoh.target-sim=\"tcp/127.0.0.1:7447\"",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("transport") && err.contains("--features zenoh"),
        "{err}"
    );
    assert!(!out.exists(), "a run directory was made");
}

/// `--set` arguments for `sets`.
#[cfg(feature = "zenoh")]
fn set_args(sets: &[String]) -> Vec<&str> {
    sets.iter().flat_map(|s| ["--set", s.as_str()]).collect()
}

/// Impaired links (docs/model.md, "Link impairments"): which shares are
/// lost or late is drawn from the network's own stream, not left to the
/// transport, so a zenoh run gives the iceoryx2 run's traces, losses and
/// all.
#[cfg(feature = "zenoh")]
#[test]
fn impaired_links_give_the_iceoryx2_traces_over_zenoh() {
    let impaired = [&e2e::IMPAIRED[..], &e2e::PATIENT].concat();
    let ice = e2e::run_launch(LAUNCH, "zimp-ice", &impaired, false);
    let sets = zenoh_sets("peer", 3);
    let mut args = impaired.clone();
    args.extend(set_args(&sets));
    let z = e2e::run_launch(LAUNCH, "zimp-z", &args, false);
    for name in traces() {
        let a = fs::read(ice.join(&name)).unwrap();
        assert!(a == fs::read(z.join(&name)).unwrap(), "{name} differs");
    }
    // The network really was impaired: shares were lost and some late
    // (loss 0.1 to 0.5 per link over 150 steps; 2.4 % of the rest late).
    let t = e2e::summary(&z).totals;
    assert!(t.shares_lost > 0 && t.shares_late > 0, "{t:?}");
}

/// A beacon range over zenoh (docs/protocol.md, "Beacons: range and
/// cells"): beacons travel on zenoh's cell keys, and a beacon the push
/// does not bring is asked for, so the traces are those of iceoryx2's
/// cells, in both zenoh modes. With r-beacon 100 m, UAVs 1 and 2 of
/// single-3uav (172 m apart at the start) do not hear each other, UAV 0
/// (86 m from each) hears both. A cell is 2·(100 + 2·35) = 340 m wide
/// (v-max 35 m/s, dt 1 s), and the swarm flies about 1.1 km east in 40
/// steps: each UAV changes cells (checked from the trace), so the agents
/// declare and undeclare cell subscribers as they fly.
#[cfg(feature = "zenoh")]
#[test]
fn a_beacon_range_over_zenoh_gives_the_iceoryx2_traces() {
    let range = [
        &[
            "--set",
            "steps=40",
            "--set",
            "uav.r-comm=100",
            "--set",
            "uav.r-beacon=100",
        ][..],
        &e2e::PATIENT,
    ]
    .concat();
    let ice = e2e::run_launch(LAUNCH, "zrange-ice", &range, false);
    for mode in ["peer", "client"] {
        let sets = zenoh_sets(mode, 3);
        let mut args = range.to_vec();
        args.extend(set_args(&sets));
        let z = e2e::run_launch(LAUNCH, &format!("zrange-{mode}"), &args, false);
        for name in traces() {
            let a = fs::read(ice.join(&name)).unwrap();
            assert!(
                a == fs::read(z.join(&name)).unwrap(),
                "{mode}: {name} differs"
            );
        }
        // A beacon asked for is always there to give (nobody is lost):
        // every query is answered.
        for (i, (asked, answered)) in e2e::beacons_asked(&z, 3).into_iter().enumerate() {
            assert_eq!(asked, answered, "{mode}, agent {i}");
        }
    }
    let recs = |i: usize| e2e::agent_trace(&ice, i);
    assert_eq!(recs(1)[0].peers_unheard, [2]);
    assert_eq!(recs(2)[0].peers_unheard, [1]);
    // Empty, so without the key: the read checks that the record writes
    // back to its bytes.
    assert!(recs(0)[0].peers_unheard.is_empty());
    for i in 0..3 {
        let r = recs(i);
        assert!(
            e2e::cell_changes(&r, 340.0) >= 2,
            "agent {i} stayed in its cells"
        );
        assert!(r.iter().all(|x| x.peers_lost.is_empty()), "agent {i}");
    }
}

/// A restarted agent with beacon cells over zenoh (peer mode): as over
/// iceoryx2 (beacons.rs), it hears and is heard again from its third step
/// back on; its new session's cell subscribers and queryable are what its
/// peers must learn, and a beacon the push misses meanwhile is asked for.
#[cfg(feature = "zenoh")]
#[test]
fn a_restarted_agent_with_beacon_cells_over_zenoh_hears_and_is_heard_again() {
    let sets = zenoh_sets("peer", 3);
    super::beacons::restarted_with_cells("zbeacon-restart", &set_args(&sets));
}

/// A peer lost mid-run (SIGKILL) over zenoh, as over iceoryx2
/// (docs/reliability.md; faults.rs): the others time it out and run on
/// without it, and the run reports it lost.
#[cfg(feature = "zenoh")]
#[test]
fn a_killed_agent_over_zenoh_is_lost_and_the_others_finish() {
    let sets = zenoh_sets("peer", 3);
    super::faults::killed_agent_lost("zkill", &set_args(&sets));
}

/// A peer unreachable at start over zenoh: agent 1's process sleeps, so
/// nothing listens at its endpoint and the agent above it connects to
/// nobody there. target-sim waits the start-up timeout for its ready; the
/// other two run without it (held, then interrupted: faults.rs's
/// never-up test).
#[cfg(feature = "zenoh")]
#[test]
fn an_agent_unreachable_at_start_over_zenoh_is_left_out() {
    use e2e::{HELD, PATIENT, bin_dir, workspace};
    let dir = fresh_dir("znever");
    let bin = e2e::sleeper_bin_dir(&dir, 1);
    let out = dir.join("run");
    let id = e2e::run_id("znever");
    let sets = zenoh_sets("peer", 3);
    let run = std::process::Command::new(bin_dir().join("colro"))
        .args(["run", LAUNCH, "--out", out.to_str().unwrap()])
        .args(["--run-id", &id, "--quiet"])
        .args(HELD)
        .args(["--set", "protocol.startup-timeout-ms=3000"])
        .args(PATIENT)
        .args(set_args(&sets))
        .current_dir(workspace())
        .env("COLRO_BIN_DIR", &bin)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .map(e2e::Held::new)
        .unwrap();
    e2e::assert_never_up_left_out(run, &out, &id, 20);
}

/// A frozen peer (SIGSTOP) over zenoh, under the timeouts of faults.rs's
/// iceoryx2 test: the freeze (one step timeout of 10 s, then 50 steps)
/// outlasts zenoh's session lease (10 s), so the frozen agent's sessions
/// are closed and the done it sends on resume may be dropped before they
/// are back; it notices it was stopped and sends its done again until
/// target-sim re-admits it, and catches up as over iceoryx2.
#[cfg(feature = "zenoh")]
#[test]
fn a_frozen_agent_over_zenoh_is_not_waited_for() {
    let sets = zenoh_sets("peer", 3);
    super::faults::frozen_agent_not_waited_for("zfreeze", &set_args(&sets), &e2e::LOSS);
}

/// target-sim that cannot listen (its port taken) ends before it is
/// ready: colro says so at once, with its exit code and its log's error,
/// not that it "did not become ready" within a start-up timeout.
#[cfg(feature = "zenoh")]
#[test]
fn a_target_sim_on_a_busy_port_is_reported_with_its_error() {
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let sim = format!("tcp/127.0.0.1:{}", busy.local_addr().unwrap().port());
    let (_, agents) = e2e::zenoh_endpoints(3);
    let sets = e2e::zenoh_sets_at("peer", &sim, &agents);
    let out = fresh_dir("zbusy").join("run");
    let id = e2e::run_id("zbusy");
    let mut args = vec![
        "run",
        LAUNCH,
        "--out",
        out.to_str().unwrap(),
        "--run-id",
        &id,
    ];
    args.extend(set_args(&sets));
    let o = colro(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("target-sim ended with exit code") && err.contains("before it was ready"),
        "{err}"
    );
    assert!(err.contains("its log's last error"), "{err}");
    assert!(!err.contains("did not become ready"), "{err}");
    // The key that holds the port, and how to choose another.
    let want = format!(
        "target-sim's endpoint {sim} (`zenoh.target-sim`) is taken by another run or program: \
         choose a free port with --set 'zenoh.target-sim=\"tcp/127.0.0.1:PORT\"'"
    );
    assert!(err.contains(&want), "want `{want}`: {err}");
    drop(busy);
}

/// An agent whose own endpoint (peer mode) is taken ends at once; colro
/// says so with the key that holds it and how to choose others, and the
/// run goes on without that UAV (exit 3: it lost an agent).
#[cfg(feature = "zenoh")]
#[test]
fn an_agent_on_a_busy_port_is_reported_with_the_key_to_change() {
    let (sim, mut agents) = e2e::zenoh_endpoints(3);
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    agents[1] = format!("tcp/127.0.0.1:{}", busy.local_addr().unwrap().port());
    let sets = e2e::zenoh_sets_at("peer", &sim, &agents);
    let out = fresh_dir("zabusy").join("run");
    let id = e2e::run_id("zabusy");
    let mut args = vec![
        "run",
        LAUNCH,
        "--out",
        out.to_str().unwrap(),
        "--run-id",
        &id,
        "--set",
        "steps=3",
        "--set",
        "protocol.startup-timeout-ms=5000",
    ];
    args.extend(set_args(&sets));
    let o = colro(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    let want = format!(
        "agent-1's endpoint {} (`zenoh.agents[1]`) is taken by another run or program: choose \
         free ports, one per agent, with --set 'zenoh.agents=[\"tcp/127.0.0.1:PORT0\", \
         \"tcp/127.0.0.1:PORT1\", \"tcp/127.0.0.1:PORT2\"]'",
        agents[1]
    );
    assert!(err.contains(&want), "want `{want}`: {err}");
    drop(busy);
}

/// A subscriber that never reads is cut off: a rogue peer
/// (src/bin/zrogue.rs `--stall`) connects to agent 0 with a 4 KB receive
/// buffer, subscribes to everything of the run and never returns from its
/// callback. Agent 0's 32 KiB send buffer towards it fills within some
/// tens of steps; a put then waits at most a quarter of the peer timeout
/// for room, and zenoh closes the rogue's link (logged in agent 0's log).
/// The run goes on, at the launch file's own timeouts, with the traces of
/// the clean run. (How long that put held agent 0 is a clock's matter,
/// measured, not asserted: docs/protocol.md, "A neighbour that reads
/// nothing".)
#[cfg(feature = "zenoh")]
#[test]
fn a_subscriber_that_never_reads_does_not_stall_the_swarm() {
    use std::io::BufRead;
    let dir = fresh_dir("zslow");
    let out = dir.join("run");
    let id = e2e::run_id("zslow");
    let (sim, agents) = e2e::zenoh_endpoints(3);
    let mut sets = e2e::zenoh_sets_at("peer", &sim, &agents);
    sets.push(format!("steps={}", e2e::HELD_STEPS));
    sets.push("target-model.q=1e-6".into());
    let run = e2e::start_with(&out, &id, &set_args(&sets), &[]);
    e2e::wait_records(&out, 0, 1);
    let mut rogue = std::process::Command::new(env!("CARGO_BIN_EXE_zrogue"))
        .args(["--run-id", &id, "--connect"])
        .arg(format!("{}#so_rcvbuf=4096", agents[0]))
        .arg("--stall")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("zrogue");
    let mut said = String::new();
    std::io::BufReader::new(rogue.stdout.take().unwrap())
        .read_line(&mut said)
        .unwrap();
    assert!(said.contains("\"stalled\":true"), "zrogue: {said}");
    let closed = e2e::wait_log(&out.join("agent-0.log"), "the rogue's link closed", |l| {
        l.contains("Unable to push non droppable network message")
    });
    eprintln!("{closed}");
    let at = e2e::whole_records::<colro_core::trace::AgentRecord>(&out.join("agent-0.jsonl")).len();
    e2e::wait_records(&out, 0, at + 20);
    let _ = rogue.kill();
    let _ = rogue.wait();
    e2e::interrupt(run);
    let steps = e2e::most_lines(&out, &traces());
    let clean = e2e::run_launch(
        LAUNCH,
        "zslow-clean",
        &[
            "--set",
            &format!("steps={steps}"),
            "--set",
            "target-model.q=1e-6",
            "--in-process",
        ],
        false,
    );
    e2e::assert_prefix_of(
        &clean,
        &out,
        &traces(),
        "with a subscriber that never reads",
    );
    let _ = fs::remove_dir_all(&dir);
}

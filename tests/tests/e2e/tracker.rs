//! End to end, real processes over real iceoryx2: the paper's III-A scenario
//! (three UAVs, one target, 150 steps). Each test has its own run id and
//! directory, so they run in parallel.

use std::fs;

use colro_core::trace::{TimingRecord, TruthRecord};
use e2e::{agent_trace, colro, fresh_dir, jsonl, summary};

const LAUNCH: &str = "launch/single-3uav.toml";
const STEPS: usize = 150;

fn run(name: &str, extra: &[&str]) -> std::path::PathBuf {
    run_with(name, extra, false)
}

/// Over processes under timeouts no stall reaches ([`e2e::PATIENT`]): the
/// traces are compared, and every message checked, so no peer or agent
/// may be timed out (in process they change nothing).
fn run_with(name: &str, extra: &[&str], standalone: bool) -> std::path::PathBuf {
    e2e::run_launch(LAUNCH, name, &[extra, &e2e::PATIENT].concat(), standalone)
}

#[test]
fn three_uav_run_completes_with_every_file() {
    let out = run("complete", &[]);
    for i in 0..3 {
        // Read as `AgentRecord`s: every field the schema requires is there
        // (position, velocity, fused, links, sent, received, energy_left,
        // planner, rejected, …), or the read fails.
        let recs = agent_trace(&out, i);
        assert_eq!(recs.len(), STEPS, "agent {i} records");
        for (k, r) in recs.iter().enumerate() {
            assert_eq!(r.k, k as u64);
            let t = &r.targets[0];
            assert_eq!(t.mean.as_ref().map(Vec::len), Some(6));
            assert_eq!(t.cov.as_ref().map(Vec::len), Some(36));
        }
        let timing: Vec<TimingRecord> = jsonl(&out.join(format!("agent-{i}.timing.jsonl")));
        assert_eq!(timing.len(), STEPS);
    }
    assert_eq!(jsonl::<TruthRecord>(&out.join("truth.jsonl")).len(), STEPS);
    assert!(out.join("launch.toml").exists());
    // A `Summary`: scenario, seed, mode, steps, agents and totals are there,
    // and each figure is a number.
    let s = summary(&out);
    for planner in [&s.totals.planner, &s.agents[0].planner] {
        assert!(planner.median_us > 0.0);
        assert_eq!(planner.name, "dp");
    }
    assert!(s.lost_agents.is_empty());
}

#[test]
#[allow(clippy::needless_range_loop)] // k and i index two dimensions of one table
fn measurement_messages_are_twice_the_active_link_steps() {
    let out = run("messages", &[]);
    let agents: Vec<_> = (0..3).map(|i| agent_trace(&out, i)).collect();
    let (mut sent, mut received, mut link_steps) = (0u64, 0u64, 0u64);
    let (mut requests, mut granted) = ([0u64; 3], [0u64; 3]);
    for k in 0..STEPS {
        for i in 0..3 {
            let r = &agents[i][k];
            sent += r.sent;
            received += r.received;
            let active = &r.links_active;
            for j in &r.links_requested {
                requests[i] += 1;
                granted[i] += active.contains(j) as u64;
            }
            // Links are undirected: both ends agree on every active link.
            for &j in active {
                let back = &agents[j as usize][k].links_active;
                assert!(back.contains(&(i as u32)), "k {k}: {i}->{j} not symmetric");
                if (i as u32) < j {
                    link_steps += 1;
                }
            }
            // An agent fuses its own fix plus one per active link.
            assert_eq!(r.fused.len(), 1 + active.len(), "k {k} agent {i}");
        }
    }
    assert!(link_steps > 0, "the scenario must use links");
    assert_eq!(sent, 2 * link_steps);
    assert_eq!(received, sent, "every message sent was received and fused");
    // summary.json counts the requests and those granted, per agent and in
    // total, as the traces list them.
    let summary = summary(&out);
    for i in 0..3 {
        let a = &summary.agents[i];
        assert_eq!(a.link_requests, requests[i], "agent {i}");
        assert_eq!(a.links_granted, granted[i], "agent {i}");
        assert!(granted[i] <= requests[i]);
    }
    let t = &summary.totals;
    assert_eq!(t.link_requests, requests.iter().sum::<u64>());
    assert_eq!(t.links_granted, granted.iter().sum::<u64>());
}

#[test]
fn one_seed_gives_identical_traces_in_both_modes() {
    // One run through `colro agent` processes, one through the standalone
    // `agent` and `target-sim` binaries: the same code, the same bytes.
    let a = run("det-a", &[]);
    let b = run_with("det-b", &[], true);
    let c = run("det-inproc", &["--in-process"]);
    for name in [
        "agent-0.jsonl",
        "agent-1.jsonl",
        "agent-2.jsonl",
        "truth.jsonl",
    ] {
        let x = fs::read(a.join(name)).unwrap();
        assert_eq!(
            x,
            fs::read(b.join(name)).unwrap(),
            "{name}: two multi-process runs differ"
        );
        assert_eq!(
            x,
            fs::read(c.join(name)).unwrap(),
            "{name}: in-process differs from multi-process"
        );
    }
    // And a different seed really changes them.
    let d = run("det-seed", &["--in-process", "--seed", "2"]);
    assert_ne!(
        fs::read(a.join("truth.jsonl")).unwrap(),
        fs::read(d.join("truth.jsonl")).unwrap()
    );
}

#[test]
fn bad_launch_file_fails_before_anything_starts() {
    let dir = fresh_dir("bad");
    let bad = dir.join("bad.toml");
    fs::write(
        &bad,
        fs::read_to_string(e2e::workspace().join(LAUNCH))
            .unwrap()
            .replace("p = 0.2", "p = 1.5"),
    )
    .unwrap();
    let out = dir.join("run");
    let o = colro(&["run", bad.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("planner.p"),
        "{err}"
    );
    assert!(!out.exists(), "no run directory for a rejected launch file");
}

#[test]
fn realtime_pacing_waits_for_the_clock_and_changes_no_trace() {
    // 12 steps of dt = 50 ms. Paced, step k starts no earlier than k·dt
    // after step 0 (a sleep guarantees at least its length, so load can
    // only make it later: this is the pacing rule, not a speed claim);
    // in lockstep the same 12 steps take a few ms each. The planners count
    // evaluations, not time, so the traces are the same either way.
    let set = ["--set", "dt=0.05", "--set", "steps=12"];
    let paced = run("rt-paced", &[&set[..], &["--realtime"]].concat());
    let lock = run("rt-lock", &set);
    for name in [
        "agent-0.jsonl",
        "agent-1.jsonl",
        "agent-2.jsonl",
        "truth.jsonl",
    ] {
        assert_eq!(
            fs::read(paced.join(name)).unwrap(),
            fs::read(lock.join(name)).unwrap(),
            "{name}: pacing changed a trace"
        );
    }
    let starts = |dir: &std::path::Path| -> Vec<u64> {
        jsonl::<TimingRecord>(&dir.join("target-sim.timing.jsonl"))
            .iter()
            .enumerate()
            .map(|(k, r)| {
                assert_eq!(r.k, k as u64);
                r.start_us.unwrap()
            })
            .collect()
    };
    let p = starts(&paced);
    assert_eq!(p.len(), 12);
    for (k, us) in p.iter().enumerate() {
        assert!(
            *us >= k as u64 * 50_000,
            "paced step {k} started at {us} µs"
        );
    }
    // Lockstep writes the same record of when each step started (its
    // steps take a few ms here, so the bound above is what pacing adds; no
    // upper bound on time is asserted anywhere).
    assert_eq!(starts(&lock).len(), 12);
    // In process, paced too: the run cannot end before step 11's start.
    let inproc = run(
        "rt-inproc",
        &[&set[..], &["--realtime", "--in-process"]].concat(),
    );
    assert_eq!(
        fs::read(inproc.join("agent-0.jsonl")).unwrap(),
        fs::read(lock.join("agent-0.jsonl")).unwrap()
    );
    let wall = summary(&inproc).wall_s;
    assert!(wall.unwrap() >= 0.55, "{wall:?}");
}

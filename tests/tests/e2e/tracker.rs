//! End to end, real processes over real iceoryx2: the paper's III-A scenario
//! (three UAVs, one target, 150 steps). Each test has its own run id and
//! directory, so they run in parallel.

use std::fs;

use e2e::{colro, fresh_dir, jsonl};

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
        let recs = jsonl(&out.join(format!("agent-{i}.jsonl")));
        assert_eq!(recs.len(), STEPS, "agent {i} records");
        for (k, r) in recs.iter().enumerate() {
            assert_eq!(r["k"].as_u64(), Some(k as u64));
            let t = &r["targets"][0];
            assert_eq!(t["mean"].as_array().map(Vec::len), Some(6));
            assert_eq!(t["cov"].as_array().map(Vec::len), Some(36));
            for key in [
                "position",
                "velocity",
                "fused",
                "links_requested",
                "links_active",
                "sent",
                "received",
                "energy_left",
                "planner",
                "rejected",
            ] {
                assert!(!r[key].is_null(), "agent {i} k {k}: {key} missing");
            }
        }
        assert_eq!(
            jsonl(&out.join(format!("agent-{i}.timing.jsonl"))).len(),
            STEPS
        );
    }
    assert_eq!(jsonl(&out.join("truth.jsonl")).len(), STEPS);
    assert!(out.join("launch.toml").exists());
    let s: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in ["scenario", "seed", "mode", "steps", "agents", "totals"] {
        assert!(!s[key].is_null(), "summary.{key}");
    }
    for part in [&s["totals"], &s["agents"][0]] {
        for key in [
            "rmse_position_m",
            "mean_trace_position_m2",
            "messages_sent",
            "energy_used",
            "link_duty",
        ] {
            assert!(part[key].is_number(), "{key}");
        }
        assert!(part["planner"]["median_us"].as_f64().unwrap() > 0.0);
        assert!(part["planner"]["p99_us"].is_number());
        assert_eq!(part["planner"]["name"], "dp");
    }
    assert!(s["lost_agents"].as_array().unwrap().is_empty());
}

#[test]
#[allow(clippy::needless_range_loop)] // k and i index two dimensions of one table
fn measurement_messages_are_twice_the_active_link_steps() {
    let out = run("messages", &[]);
    let agents: Vec<_> = (0..3)
        .map(|i| jsonl(&out.join(format!("agent-{i}.jsonl"))))
        .collect();
    let (mut sent, mut received, mut link_steps) = (0u64, 0u64, 0u64);
    let (mut requests, mut granted) = ([0u64; 3], [0u64; 3]);
    for k in 0..STEPS {
        for i in 0..3 {
            let r = &agents[i][k];
            sent += r["sent"].as_u64().unwrap();
            received += r["received"].as_u64().unwrap();
            let active: Vec<u64> = r["links_active"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap())
                .collect();
            for j in r["links_requested"].as_array().unwrap() {
                requests[i] += 1;
                granted[i] += active.contains(&j.as_u64().unwrap()) as u64;
            }
            // Links are undirected: both ends agree on every active link.
            for &j in &active {
                let back = agents[j as usize][k]["links_active"].as_array().unwrap();
                assert!(
                    back.iter().any(|v| v.as_u64() == Some(i as u64)),
                    "k {k}: {i}->{j} not symmetric"
                );
                if (i as u64) < j {
                    link_steps += 1;
                }
            }
            // An agent fuses its own fix plus one per active link.
            assert_eq!(
                r["fused"].as_array().unwrap().len(),
                1 + active.len(),
                "k {k} agent {i}"
            );
        }
    }
    assert!(link_steps > 0, "the scenario must use links");
    assert_eq!(sent, 2 * link_steps);
    assert_eq!(received, sent, "every message sent was received and fused");
    // summary.json counts the requests and those granted, per agent and in
    // total, as the traces list them.
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for i in 0..3 {
        let a = &summary["agents"][i];
        assert_eq!(a["link_requests"].as_u64(), Some(requests[i]), "agent {i}");
        assert_eq!(a["links_granted"].as_u64(), Some(granted[i]), "agent {i}");
        assert!(granted[i] <= requests[i]);
    }
    let t = &summary["totals"];
    assert_eq!(t["link_requests"].as_u64(), Some(requests.iter().sum()));
    assert_eq!(t["links_granted"].as_u64(), Some(granted.iter().sum()));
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
        jsonl(&dir.join("target-sim.timing.jsonl"))
            .iter()
            .enumerate()
            .map(|(k, r)| {
                assert_eq!(r["k"].as_u64(), Some(k as u64));
                r["start_us"].as_u64().unwrap()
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
    let s: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(inproc.join("summary.json")).unwrap()).unwrap();
    assert!(s["wall_s"].as_f64().unwrap() >= 0.55, "{}", s["wall_s"]);
}

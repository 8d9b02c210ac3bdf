//! Track fusion (`[fusion] mode = "tracks"`, docs/model.md "Track
//! fusion") over real processes: the multi-target scenario's agents share
//! tracks over iceoryx2 (the `tshare` inboxes) and over zenoh, and each
//! run's traces are the in-process run's byte for byte. Each test has its
//! own run id and directory.

use std::fs;
use std::path::Path;

use colro_core::trace::{AgentRecord, Rejected};
use serde_json::json;

const LAUNCH: &str = "launch/multi-5uav-3tgt.toml";
const N: usize = 5;

/// Tracks mode, 60 steps: the swarm is still inside r-comm, so tracks flow.
const TRACKS: [&str; 4] = ["--set", "fusion.mode=\"tracks\"", "--set", "steps=60"];

fn assert_same(a: &Path, b: &Path, what: &str) {
    e2e::assert_same_traces(a, b, N, what)
}

/// Tracks went out and were fused, and the resolved launch file says the
/// mode (a run that silently fell back to measurements would pass the
/// byte comparison).
fn assert_tracks_flowed(run: &Path) {
    let launch = fs::read_to_string(run.join("launch.toml")).unwrap();
    assert!(launch.contains("mode = \"tracks\""), "{launch}");
    let (mut sent, mut fused) = (0, 0);
    for i in 0..N {
        for r in e2e::agent_trace(run, i) {
            sent += r.tracks_sent;
            fused += r.tracks_fused.len();
        }
    }
    assert!(sent > 0 && fused > 0, "sent {sent}, fused {fused}");
    assert!(fused as u64 <= sent, "fused {fused} of {sent} sent");
}

fn in_process(name: &str) -> std::path::PathBuf {
    let mut args = TRACKS.to_vec();
    args.push("--in-process");
    e2e::run_launch(LAUNCH, name, &args, false)
}

#[test]
fn track_fusion_over_processes_gives_the_in_process_traces() {
    let mut args = TRACKS.to_vec();
    args.extend(e2e::PATIENT);
    let mp = e2e::run_launch(LAUNCH, "tracks-mp", &args, false);
    let ip = in_process("tracks-ip");
    assert_tracks_flowed(&mp);
    assert_same(&ip, &mp, "iceoryx2");
}

#[cfg(feature = "zenoh")]
#[test]
fn track_fusion_over_zenoh_gives_the_in_process_traces() {
    let sets = e2e::zenoh_sets("peer", N);
    let mut args: Vec<&str> = TRACKS.to_vec();
    args.extend(e2e::PATIENT);
    for s in &sets {
        args.extend(["--set", s.as_str()]);
    }
    let z = e2e::run_launch(LAUNCH, "tracks-z", &args, false);
    let ip = in_process("tracks-zip");
    assert_tracks_flowed(&z);
    assert_same(&ip, &z, "zenoh");
}

/// `colro compare RUN BASELINE`: a tracks run against the centralized
/// benchmark of the same launch file and seed. Each side's picture is its
/// own summary.json's; the followers are scored at the run's slots in
/// both; runs of another seed are refused (exit 2) naming both.
#[test]
fn a_run_compares_with_its_centralized_baseline() {
    let mut args = TRACKS.to_vec();
    args.push("--in-process");
    let run = e2e::run_launch(LAUNCH, "cmp-run", &args, false);
    args.extend(["--mode", "centralized"]);
    let base = e2e::run_launch(LAUNCH, "cmp-base", &args, false);
    let (r, b) = (run.to_str().unwrap(), base.to_str().unwrap());
    let o = e2e::colro(&["compare", r, b, "--json"]);
    e2e::assert_ok(&o);
    // `colro compare --json` and `colro inspect --json` print the
    // orchestrator's objects, read here as JSON.
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let line = |name: &str| {
        c["lines"]
            .as_array()
            .unwrap()
            .iter()
            .find(|l| l["name"] == name)
            .unwrap_or_else(|| panic!("{name}: {c}"))
            .clone()
    };
    for (side, dir) in [("run", &run), ("baseline", &base)] {
        let s = e2e::summary(dir);
        assert_eq!(
            line("gospa_connected")[side],
            json!(s.totals.gospa_connected_m)
        );
        assert_eq!(
            line("messages")[side].as_f64(),
            Some(s.totals.messages_sent as f64)
        );
    }
    // Centralized: every UAV gets every message, n(n−1) a step.
    assert_eq!(line("messages")["baseline"], (N * (N - 1) * 60) as f64);
    let f = &c["followers"];
    assert!(f["slots"].as_u64().unwrap() > 0, "{c}");
    assert_eq!(line("followers_rmse")["run"], f["rmse_m"]);
    // `colro inspect` over the whole run gives each agent's summary GOSPA.
    let o = e2e::colro(&["inspect", r, "--json"]);
    e2e::assert_ok(&o);
    let ins: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let s = e2e::summary(&run);
    for (i, a) in s.agents.iter().enumerate() {
        assert_eq!(
            ins["agents"][i]["gospa_connected_m"],
            json!(a.gospa_connected.map(|g| g.mean_m)),
            "agent {i}"
        );
        assert_eq!(
            ins["agents"][i]["gospa_m"],
            json!(a.gospa.map(|g| g.mean_m))
        );
    }
    assert_eq!(s.agents.len(), N);
    // Another seed: another truth.
    let mut other = TRACKS.to_vec();
    other.extend(["--in-process", "--seed", "2"]);
    let seed2 = e2e::run_launch(LAUNCH, "cmp-seed2", &other, false);
    let o = e2e::colro(&["compare", r, seed2.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("do not share their truth") && err.contains(r),
        "{err}"
    );
}

/// Hostile tracks over processes (docs/model.md, "Track fusion"): a node
/// named like agent 1 sends agent 0 shares whose one track is bad — a NaN
/// mean, a covariance not positive definite, one far below any real
/// fusion, a target
/// the run does not have. Each is rejected with its reason, and every
/// field of every record but `rejected` is the clean in-process run's.
#[test]
fn hostile_tracks_are_rejected_by_reason_and_change_nothing() {
    use std::process::{Command, Stdio};
    let dir = e2e::fresh_dir("trogue");
    let out = dir.join("run");
    let id = e2e::run_id("trogue");
    let sets = [
        "--set",
        "fusion.mode=\"tracks\"",
        "--set",
        "target-model.q=1e-6",
    ];
    let extra = [&e2e::HELD[..], &sets[..]].concat();
    let run = e2e::start_with(&out, &id, &extra, &e2e::PATIENT);
    e2e::wait_records(&out, 0, 1);
    let rogue = Command::new(env!("CARGO_BIN_EXE_rogue"))
        .args([
            "--run-id", &id, "--n", "3", "--victim", "0", "--name", "agent-1",
        ])
        .args([
            "--claim", "1", "--tracks", "--rate", "400", "--count", "400",
        ])
        .args(["--attack", "track-nan,track-nonpd,track-tiny,track-target"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .expect("rogue");
    assert!(
        rogue.status.success(),
        "rogue: {}",
        String::from_utf8_lossy(&rogue.stderr)
    );
    let reasons: [e2e::Reason; 4] = [
        ("non_finite", |r| r.non_finite),
        ("bad_covariance", |r| r.bad_covariance),
        ("too_certain", |r| r.too_certain),
        ("unknown_target", |r| r.unknown_target),
    ];
    let count = |recs: &[AgentRecord], reason: fn(&Rejected) -> u64| -> u64 {
        recs.iter().map(|r| reason(&r.rejected)).sum()
    };
    e2e::wait_trace(&out, 0, "every bad track rejected", |r| {
        reasons.iter().all(|&(_, reason)| count(r, reason) > 0)
    });
    e2e::interrupt(run);
    let names: Vec<String> = (0..3).map(|i| format!("agent-{i}.jsonl")).collect();
    let steps = format!("steps={}", e2e::most_lines(&out, &names));
    let mut args = sets.to_vec();
    args.extend(["--set", &steps, "--in-process"]);
    let clean = e2e::run_launch("launch/single-3uav.toml", "trogue-clean", &args, false);
    let strip = |r: &AgentRecord| AgentRecord {
        rejected: Rejected::default(),
        ..r.clone()
    };
    for (i, name) in names.iter().enumerate() {
        let got: Vec<AgentRecord> = e2e::interrupted_jsonl(&out.join(name));
        let want: Vec<AgentRecord> = e2e::jsonl(&clean.join(name));
        assert!(got.len() <= want.len(), "agent {i}");
        for (g, w) in got.iter().zip(&want) {
            assert_eq!(strip(g), strip(w), "agent {i} k {}", g.k);
        }
        if i == 0 {
            for (key, reason) in reasons {
                assert!(count(&got, reason) > 0, "{key}");
            }
        }
    }
}

//! Track fusion (`[fusion] mode = "tracks"`, docs/model.md "Track
//! fusion") over real processes: the multi-target scenario's agents share
//! tracks over iceoryx2 (the `tshare` inboxes) and over zenoh, and each
//! run's traces are the in-process run's byte for byte. Each test has its
//! own run id and directory.

use std::fs;
use std::path::Path;

const LAUNCH: &str = "launch/multi-5uav-3tgt.toml";
const N: usize = 5;

/// Tracks mode, 60 steps: the swarm is still inside r-comm, so tracks flow.
const TRACKS: [&str; 4] = ["--set", "fusion.mode=\"tracks\"", "--set", "steps=60"];

fn traces() -> Vec<String> {
    (0..N)
        .map(|i| format!("agent-{i}.jsonl"))
        .chain(["truth.jsonl".to_string()])
        .collect()
}

fn assert_same(a: &Path, b: &Path, what: &str) {
    for name in traces() {
        let x = fs::read(a.join(&name)).unwrap();
        assert!(!x.is_empty(), "{name}: empty");
        assert!(
            x == fs::read(b.join(&name)).unwrap(),
            "{what}: {name} differs"
        );
    }
}

/// Tracks went out and were fused, and the resolved launch file says the
/// mode (a run that silently fell back to measurements would pass the
/// byte comparison).
fn assert_tracks_flowed(run: &Path) {
    let launch = fs::read_to_string(run.join("launch.toml")).unwrap();
    assert!(launch.contains("mode = \"tracks\""), "{launch}");
    let (mut sent, mut fused) = (0, 0);
    for i in 0..N {
        for r in e2e::jsonl(&run.join(format!("agent-{i}.jsonl"))) {
            sent += r["tracks_sent"].as_u64().unwrap_or(0);
            fused += r["tracks_fused"].as_array().map_or(0, |a| a.len());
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
            s["totals"]["gospa_connected_m"]
        );
        assert_eq!(
            line("messages")[side].as_f64(),
            s["totals"]["messages_sent"].as_f64()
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
    for i in 0..N {
        assert_eq!(
            ins["agents"][i]["gospa_connected_m"],
            s["agents"][i]["gospa_connected"]["mean_m"],
            "agent {i}"
        );
        assert_eq!(ins["agents"][i]["gospa_m"], s["agents"][i]["gospa"]["mean_m"]);
    }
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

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

//! End to end over zenoh (docs/protocol.md, "Transports"): the same launch
//! file and seed give byte-identical traces over zenoh on loopback and over
//! iceoryx2, in both zenoh modes. Each test has its own run id, directory
//! and free TCP ports on 127.0.0.1. The zenoh runs need the `zenoh` feature
//! (`cargo test -p e2e --features zenoh --test zenoh`); without it, a launch
//! file asking for zenoh is refused with the rebuild command.

#[cfg(feature = "zenoh")]
use std::fs;

use e2e::{colro, fresh_dir};

const LAUNCH: &str = "launch/single-3uav.toml";

/// `transport = "zenoh"` (as `--set`s) with target-sim and, in peer mode,
/// each of `agents` agents at a free loopback port.
#[cfg(feature = "zenoh")]
fn zenoh_sets(mode: &str, agents: usize) -> Vec<String> {
    // Ports the kernel hands out now, all held until every one is chosen so
    // that no two coincide; freed for the run's processes to listen on.
    let held: Vec<std::net::TcpListener> = (0..=agents)
        .map(|_| std::net::TcpListener::bind("127.0.0.1:0").expect("a free port"))
        .collect();
    let ep =
        |l: &std::net::TcpListener| format!("tcp/127.0.0.1:{}", l.local_addr().unwrap().port());
    let mut sets = vec![
        "transport=\"zenoh\"".to_string(),
        format!("zenoh.mode=\"{mode}\""),
        format!("zenoh.target-sim=\"{}\"", ep(&held[0])),
    ];
    if mode == "peer" {
        let list: Vec<String> = held[1..].iter().map(|l| format!("\"{}\"", ep(l))).collect();
        sets.push(format!("zenoh.agents=[{}]", list.join(",")));
    }
    sets
}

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

#[cfg(feature = "zenoh")]
#[test]
fn three_agents_over_zenoh_give_the_iceoryx2_traces_in_peer_and_client_mode() {
    let ice = run_with("zref-ice", &[]);
    for mode in ["peer", "client"] {
        let z = run_with(&format!("z-{mode}"), &zenoh_sets(mode, 3));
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

//! Link impairments end to end (docs/model.md, "Link impairments"): real
//! processes over real iceoryx2, each run with its own run id. A lossy,
//! late network gives the same traces run after run and in process, the
//! lost and late shares are in the traces and summary.json, and a bad
//! `[network]` value stops the run before anything starts (exit code 2).

use std::fs;
use std::path::Path;

use colro_core::trace::AgentRecord;
use e2e::{IMPAIRED, agent_trace, colro, fresh_dir};

const LAUNCH: &str = "launch/single-3uav.toml";

/// A run on the impaired network, under timeouts no stall reaches
/// ([`e2e::PATIENT`]): its traces are compared.
fn run(name: &str, extra: &[&str]) -> std::path::PathBuf {
    let mut args: Vec<&str> = [&IMPAIRED[..], &e2e::PATIENT].concat();
    args.extend_from_slice(extra);
    e2e::run_launch(LAUNCH, name, &args, false)
}

fn files(dir: &Path) -> Vec<(String, String)> {
    let mut names: Vec<String> = (0..3).map(|i| format!("agent-{i}.jsonl")).collect();
    names.push("truth.jsonl".into());
    names
        .into_iter()
        .map(|n| {
            let text = fs::read_to_string(dir.join(&n)).unwrap_or_else(|e| panic!("{n}: {e}"));
            (n, text)
        })
        .collect()
}

/// How many peers the list `ids` of each record names, over the trace.
fn count(recs: &[AgentRecord], ids: impl Fn(&AgentRecord) -> &Vec<u32>) -> u64 {
    recs.iter().map(|r| ids(r).len() as u64).sum()
}

#[test]
fn a_lossy_network_repeats_and_matches_in_process() {
    let a = run("impair-a", &[]);
    let b = run("impair-b", &[]);
    let ip = run("impair-ip", &["--in-process"]);
    let fa = files(&a);
    assert_eq!(fa, files(&b), "two multi-process runs differ");
    assert_eq!(fa, files(&ip), "in-process differs from multi-process");

    let (mut lost, mut late, mut active, mut sent, mut received) = (0, 0, 0, 0, 0);
    // Shares owed over the link 0–2 and over the others, and those lost.
    let (mut n02, mut lost02, mut n_other, mut lost_other) = (0u64, 0u64, 0u64, 0u64);
    for i in 0..3u32 {
        let recs = agent_trace(&a, i as usize);
        assert_eq!(recs.len(), 150);
        lost += count(&recs, |r| &r.shares_lost);
        late += count(&recs, |r| &r.shares_late);
        active += count(&recs, |r| &r.links_active);
        // Nothing waited for in vain: a lost or late share is not missed.
        assert_eq!(count(&recs, |r| &r.missed), 0, "agent {i}");
        for r in &recs {
            sent += r.sent;
            received += r.received;
            let (links, gone_lost, gone_late) = (&r.links_active, &r.shares_lost, &r.shares_late);
            let fused: Vec<u32> = r.fused.iter().map(|f| f.sender).collect();
            for j in gone_lost.iter().chain(gone_late) {
                // Only an active peer's share can be lost, and it is not fused.
                assert!(links.contains(j), "agent {i}: {j} not linked");
                assert!(!fused.contains(j), "agent {i}: {j} fused");
            }
            for j in links {
                let is_lost = u64::from(gone_lost.contains(j));
                if i + j == 2 && i != *j {
                    n02 += 1;
                    lost02 += is_lost;
                } else {
                    n_other += 1;
                    lost_other += is_lost;
                }
            }
        }
    }
    // Every transmission is paid for, lost or not, and each is received,
    // lost or late (docs/traces.md's invariant).
    assert_eq!(sent, active);
    assert_eq!(sent, received + lost + late);
    assert!(lost > 0 && late > 0, "lost {lost}, late {late}");
    // The lost fraction of each group within 5 binomial sd of its rate,
    // sqrt(q(1−q)/n): 0.5 on the link 0–2, 0.1 on the others.
    for (name, n, l, q) in [
        ("0–2", n02, lost02, 0.5),
        ("others", n_other, lost_other, 0.1),
    ] {
        assert!(n >= 50, "{name}: only {n} shares");
        let (f, sd) = (l as f64 / n as f64, (q * (1.0 - q) / n as f64).sqrt());
        assert!(
            (f - q).abs() < 5.0 * sd,
            "{name}: {l} of {n} lost, want {q}"
        );
    }
    let t = e2e::summary(&a).totals;
    assert_eq!(t.shares_lost, lost);
    assert_eq!(t.shares_late, late);
    assert_eq!(t.missed, 0);
    assert_eq!(t.messages_sent, sent);
    // `colro inspect --json` counts them per agent, from the same traces
    // (its object is the orchestrator's, read as JSON).
    let o = colro(&["inspect", a.to_str().unwrap(), "--json"]);
    e2e::assert_ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let per = |key: &str| -> u64 {
        v["agents"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x[key].as_u64().unwrap_or(0))
            .sum()
    };
    assert_eq!((per("shares_lost"), per("shares_late")), (lost, late));
}

#[test]
fn a_bad_network_value_exits_2_naming_file_and_key() {
    let dir = fresh_dir("impair-bad");
    let out = dir.join("run");
    let o = colro(&[
        "run",
        LAUNCH,
        "--out",
        out.to_str().unwrap(),
        "--set",
        "network.loss=1.5",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("network.loss") && err.contains("[0, 1]"),
        "{err}"
    );
    assert!(!out.join("agent-0.jsonl").exists(), "nothing started");
    // A pair naming a UAV the file does not have (UAVs 0, 1, 2).
    let text = fs::read_to_string(e2e::workspace().join(LAUNCH)).unwrap();
    let bad = dir.join("bad-pair.toml");
    fs::write(
        &bad,
        format!("{text}\n[[network.links]]\npair = [0, 5]\nloss = 0.5\n"),
    )
    .unwrap();
    let o = colro(&["run", bad.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad-pair.toml") && err.contains("network.links[0].pair"),
        "{err}"
    );
}

#[test]
fn the_loss_sweep_writes_its_files_and_plot_redraws_them() {
    let dir = fresh_dir("impair-sweep");
    let out = dir.join("loss");
    let o = colro(&[
        "sweep",
        LAUNCH,
        "--loss",
        "1,0",
        "--seeds",
        "2",
        "--set",
        "steps=20",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    e2e::assert_ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!(v["loss"], serde_json::json!([0.0, 1.0]), "ascending");
    let mut rd = csv::Reader::from_path(out.join("loss.csv")).unwrap();
    let head = rd.headers().unwrap().clone();
    let col = |name: &str| head.iter().position(|h| h == name).unwrap();
    let rows: Vec<csv::StringRecord> = rd.records().map(Result::unwrap).collect();
    // Two rates and no-comm, two seeds each.
    assert_eq!(rows.len(), 6);
    for r in &rows {
        let (sent, lost): (u64, u64) = (
            r[col("messages_sent")].parse().unwrap(),
            r[col("shares_lost")].parse().unwrap(),
        );
        match &r[col("loss")] {
            "0.0" | "0" => assert_eq!(lost, 0),
            // Everything sent is lost (the scenario links from step 0).
            "1.0" | "1" => assert!(lost == sent && sent > 0, "{r:?}"),
            "" => assert_eq!((&r[col("mode")], sent), ("no-comm", 0)),
            other => panic!("loss {other}"),
        }
    }
    assert!(out.join("loss.png").is_file());
    let figs = dir.join("figs");
    e2e::assert_ok(&colro(&[
        "plot",
        out.to_str().unwrap(),
        "--out",
        figs.to_str().unwrap(),
    ]));
    assert_eq!(
        fs::read(figs.join("loss.png")).unwrap(),
        fs::read(out.join("loss.png")).unwrap(),
        "plot redraws the sweep's figure"
    );
    // --loss replaces --p: both at once is a usage error.
    let o = colro(&["sweep", LAUNCH, "--loss", "0.1", "--p", "0.2"]);
    assert_eq!(o.status.code(), Some(2));
}

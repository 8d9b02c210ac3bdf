//! Sensing beyond the paper's ideal sensor (docs/model.md, "Missed
//! detections", "Association") over real processes and iceoryx2.

use std::path::PathBuf;

use colro_core::tracker::Status;
use serde_json::json;

/// `launch` with `sets` run over real processes as `name` and in process
/// as `name-in`, their traces checked equal (n agents): the first's
/// directory.
fn both(launch: &str, name: &str, sets: &[&str], n: usize) -> PathBuf {
    let multi = e2e::run_launch(launch, name, sets, false);
    let inproc = e2e::run_launch(
        launch,
        &format!("{name}-in"),
        &[sets, &["--in-process"]].concat(),
        false,
    );
    e2e::same_traces(&multi, &inproc, n);
    multi
}

/// multi-5uav-3tgt with a detection probability of 0.7: the multi-process
/// traces are the in-process ones, and each agent fused its own fix of a
/// target at about 7 steps in 10 (every target is in range: the file sets
/// no sensing range).
#[test]
fn a_sensor_that_misses_gives_the_same_traces_in_and_out_of_process_at_its_rate() {
    let sets = [
        &[
            "--set",
            "steps=30",
            "--set",
            "sensor.detection-probability=0.7",
        ][..],
        &e2e::PATIENT,
    ]
    .concat();
    let launch = "launch/multi-5uav-3tgt.toml";
    let multi = both(launch, "misses", &sets, 5);
    for i in 0..5u32 {
        let trace = e2e::agent_trace(&multi, i as usize);
        let offered = trace.len() * 3;
        let own = trace
            .iter()
            .flat_map(|r| &r.fused)
            .filter(|f| f.sender == i)
            .count();
        // Binomial(offered, 0.7): within 4 standard deviations,
        // √(offered · 0.7 · 0.3), of 0.7 · offered.
        let (mean, sd) = (0.7 * offered as f64, (offered as f64 * 0.7 * 0.3).sqrt());
        assert_eq!(offered, 90, "agent {i}: 30 steps of 3 targets");
        assert!(
            (own as f64 - mean).abs() <= 4.0 * sd,
            "agent {i}: {own} own fixes of {offered}"
        );
    }
}

/// launch/come-and-go-5uav-3tgt.toml over its first 110 steps: target 2
/// appears at step 40 and target 0 vanishes at step 100. truth.jsonl lists
/// the targets that exist at each step; no agent has an estimate of target
/// 2 before step 40 and each has one from its first detection there; each
/// deletes its estimate of target 0 at step 104, its last fix at 99 and
/// `delete-after` 5; the multi-process traces are the in-process ones.
#[test]
fn targets_that_come_and_go_are_in_the_truth_and_the_estimates_only_while_they_exist() {
    let launch = "launch/come-and-go-5uav-3tgt.toml";
    let sets = [&["--set", "steps=110"][..], &e2e::PATIENT].concat();
    let multi = both(launch, "come-and-go", &sets, 5);
    for t in e2e::truth_trace(&multi) {
        let ids: Vec<u32> = t.targets.iter().map(|x| x.id).collect();
        let want: Vec<u32> = match t.k {
            0..40 => vec![0, 1],
            40..100 => vec![0, 1, 2],
            _ => vec![1, 2],
        };
        assert_eq!(ids, want, "k = {}", t.k);
    }
    for i in 0..5 {
        for r in e2e::agent_trace(&multi, i) {
            let two = r.targets.iter().find(|t| t.id == 2).unwrap();
            assert_eq!(two.mean.is_some(), r.k >= 40, "agent {i}, k = {}", r.k);
            let deleted: &[u32] = if r.k == 104 { &[0] } else { &[] };
            assert_eq!(r.deleted, deleted, "agent {i}, k = {}", r.k);
        }
    }
}

/// launch/clutter-5uav-3tgt.toml over 40 steps (P_D 0.9, 5 false
/// detections per scan, no target ids): the multi-process traces are the
/// in-process ones; each agent used its own scans at their rate (per step
/// Binomial(3, 0.9) detections of targets and Poisson(5) false ones:
/// mean 7.7, variance 3 · 0.9 · 0.1 + 5 = 5.27); every detection a peer
/// sent is one of that peer's own of the step, z and R alike; every
/// agent had a confirmed track of each target within 5 steps of the start;
/// and `colro inspect` reads the tracks as summary.json does.
#[test]
fn detections_without_ids_in_clutter_are_tracked_alike_in_and_out_of_process() {
    let launch = "launch/clutter-5uav-3tgt.toml";
    let sets = [&["--set", "steps=40"][..], &e2e::PATIENT].concat();
    let multi = both(launch, "clutter", &sets, 5);
    let traces: Vec<_> = (0..5).map(|i| e2e::agent_trace(&multi, i)).collect();
    for (i, trace) in traces.iter().enumerate() {
        assert_eq!(trace.len(), 40);
        let own = trace
            .iter()
            .flat_map(|r| &r.fused)
            .filter(|f| f.sender == i as u32)
            .count() as f64;
        let (mean, sd) = (40.0 * 7.7, (40.0 * 5.27f64).sqrt());
        assert!(
            (own - mean).abs() <= 4.0 * sd,
            "agent {i}: {own} own detections"
        );
        for r in trace {
            for f in r.fused.iter().filter(|f| f.sender != i as u32) {
                let theirs = &traces[f.sender as usize][r.k as usize];
                assert!(
                    theirs
                        .fused
                        .iter()
                        .any(|g| g.sender == f.sender && g.z == f.z && g.r == f.r),
                    "agent {i}, k = {}: a detection {} never made",
                    r.k,
                    f.sender
                );
            }
        }
    }
    let s = e2e::summary(&multi);
    let t = s
        .totals
        .tracking
        .expect("unknown association counts tracking");
    assert!(
        t.confirm_steps.iter().all(|c| c.is_some_and(|c| c <= 5)),
        "{:?}",
        t.confirm_steps
    );
    // `colro inspect` over the whole run reads the tracks as summary.json
    // does (matched to the targets): each agent's GOSPA, errors and
    // tracking counts are the summary's.
    let o = e2e::colro(&["inspect", multi.to_str().unwrap(), "--json"]);
    e2e::assert_ok(&o);
    let ins: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for (i, a) in s.agents.iter().enumerate() {
        let got = &ins["agents"][i];
        assert_eq!(
            got["gospa_m"],
            json!(a.gospa.map(|g| g.mean_m)),
            "agent {i}"
        );
        // Summed in another order: equal to round-off.
        let rmse = got["rmse_position_m"].as_f64().unwrap();
        assert!(
            (rmse - a.rmse_position_m).abs() <= 1e-9 * a.rmse_position_m,
            "agent {i}: {rmse} vs {}",
            a.rmse_position_m
        );
        assert_eq!(got["tracking"], json!(a.tracking), "agent {i}");
    }
}

/// launch/clutter-5uav-3tgt.toml with track fusion over 40 steps: the
/// multi-process traces are the in-process ones; every agent fused peers'
/// tracks, each associated track to track with its own (a peer's slots
/// are not its); each fused track was sent at that step by a peer that
/// held a confirmed track in a slot at the step the track is of.
#[test]
fn peers_tracks_without_ids_are_fused_alike_in_and_out_of_process() {
    let launch = "launch/clutter-5uav-3tgt.toml";
    let sets = [
        &["--set", "steps=40", "--set", "fusion.mode=\"tracks\""][..],
        &e2e::PATIENT,
    ]
    .concat();
    let multi = both(launch, "clutter-tracks", &sets, 5);
    let traces: Vec<_> = (0..5).map(|i| e2e::agent_trace(&multi, i)).collect();
    for (i, trace) in traces.iter().enumerate() {
        let fused: Vec<_> = trace
            .iter()
            .flat_map(|r| r.tracks_fused.iter().map(move |f| (r.k, f)))
            .collect();
        assert!(!fused.is_empty(), "agent {i} fused no peer's track");
        for (k, f) in fused {
            let sender = &traces[f.sender as usize];
            assert!(sender[k as usize].tracks_sent > 0, "agent {i}, k = {k}");
            assert!(
                sender[f.k as usize]
                    .tracks
                    .iter()
                    .any(|t| t.status == Status::Confirmed && t.slot.is_some()),
                "agent {i}, k = {k}: {} held no confirmed track at {}",
                f.sender,
                f.k
            );
        }
    }
}

/// A Monte Carlo study of launch/clutter-1uav.toml: each row of runs.csv
/// carries the run's GOSPA parts and tracking counts, those of the same
/// seed's `colro run` summary (the study runs in process, as the run with
/// `--in-process`).
#[test]
fn a_studys_rows_carry_the_runs_gospa_parts_and_tracking_counts() {
    let root = e2e::fresh_dir("mc-clutter");
    let out = root.join("mc");
    let o = e2e::colro(&[
        "monte-carlo",
        "launch/clutter-1uav.toml",
        "--runs",
        "2",
        "--solvers",
        "dp",
        "--set",
        "steps=40",
        "--threads",
        "1",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    e2e::assert_ok(&o);
    let text = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |row: &[&str], name: &str| -> String {
        let i = head.iter().position(|h| *h == name).unwrap();
        row[i].to_string()
    };
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2);
    for row in &rows {
        let seed = col(row, "seed");
        let run = e2e::run_launch(
            "launch/clutter-1uav.toml",
            &format!("mc-clutter-{seed}"),
            &["--set", "steps=40", "--seed", &seed, "--in-process"],
            false,
        );
        let s = e2e::summary(&run);
        let g = s.agents[0].gospa.unwrap();
        let t = s.totals.tracking.unwrap();
        for (name, want) in [
            ("gospa_m", s.totals.gospa_m.unwrap().to_string()),
            ("gospa_missed_m2", g.missed_m2.to_string()),
            ("gospa_false_m2", g.false_m2.to_string()),
            ("id_switches", t.id_switches.to_string()),
            ("track_losses", t.track_losses.to_string()),
            ("false_track_steps", t.false_track_steps.to_string()),
        ] {
            assert_eq!(col(row, name), want, "seed {seed}: {name}");
        }
    }
}

//! `colro bench step` end to end: the real binary, real processes, real
//! iceoryx2. Only the rows' consistency is checked, never a time: the
//! machine is shared.

use e2e::colro;
use serde_json::Value;

#[test]
fn bench_step_gives_consistent_rows_and_leaves_nothing_behind() {
    let steps = 5;
    let out = colro(&[
        "bench",
        "step",
        "--agents",
        "3",
        "--steps",
        &steps.to_string(),
        "--json",
    ]);
    e2e::assert_ok(&out);
    let rows: Vec<Value> = serde_json::from_slice(&out.stdout).expect("stdout is one JSON array");
    assert_eq!(rows.len(), 1);
    let r = &rows[0];
    assert_eq!(r["solver"], "dp", "the system's own solver by default: {r}");
    let f = |key: &str| {
        r[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key} missing: {r}"))
    };
    let u = |key: &str| {
        r[key]
            .as_u64()
            .unwrap_or_else(|| panic!("{key} missing: {r}"))
    };
    assert_eq!(u("agents"), 3);
    assert_eq!(u("steps"), steps);
    // Step 0 (the connect) is apart and the last step's end is not recorded:
    // steps 1 … N − 2.
    assert_eq!(u("periods"), steps - 2);
    for (median, p99) in [
        ("step_median_ms", "step_p99_ms"),
        ("protocol_median_us", "protocol_p99_us"),
        ("latency_median_us", "latency_p99_us"),
    ] {
        assert!(f(median) <= f(p99), "{median} > {p99}: {r}");
    }
    // A step's period holds its slowest planner (target-sim waits for every
    // done, sent after planning), so what is left is not negative.
    // Step by step planner ≤ period, so their medians keep that order.
    assert!(f("protocol_median_us") >= 0.0, "{r}");
    assert!(f("planner_max_median_ms") <= f("step_median_ms"), "{r}");
    assert!(f("latency_median_us") > 0.0);
    let ratio = f("protocol_median_us") / f("latency_median_us");
    assert!(
        (f("protocol_vs_latency") - ratio).abs() <= 1e-12 * ratio.abs(),
        "{r}"
    );
    // Per step the two shares add to 1; with an odd number of periods (3)
    // both medians are the same step's.
    assert!(
        (f("protocol_share") + f("planner_share") - 1.0).abs() < 1e-9,
        "{r}"
    );
    // Each hop ends on a message that its start caused (or, for the fuse
    // part, holds the planner's time), so none is negative; the stamps are
    // whole µs and the planner's time is not: -1 µs of rounding.
    let path = [
        "path_sense_us",
        "path_links_us",
        "path_shares_us",
        "path_planner_us",
        "path_fuse_us",
        "path_done_us",
        "path_sim_us",
    ];
    for part in path.iter().chain(&["hop_share_us"]) {
        assert!(f(part) >= -1.0, "{part}: {r}");
    }
    // The share hop is a part of the wait for shares, and the critical
    // agent's planner no slower than the slowest planner.
    assert!(f("hop_share_us") <= f("path_shares_us") + 1.0, "{r}");
    assert!(
        f("path_planner_us") <= 1e3 * f("planner_max_median_ms") + 1.0,
        "{r}"
    );
    assert!(f("startup_s") > 0.0 && f("startup_s") <= f("wall_s"), "{r}");
    assert!(f("step0_s") > 0.0 && f("steps_per_s") > 0.0 && f("in_process_steps_per_s") > 0.0);
    assert!(u("rss_agents") >= 1 && u("rss_agents") <= 3, "{r}");
    assert!(u("rss_peak_median_kib") > 0 && u("rss_peak_median_kib") <= u("rss_peak_max_kib"));
    assert!(u("shm_files") > 0, "{r}");
    assert_eq!((u("missed"), u("lost_agents")), (0, 0), "{r}");
    assert_eq!(r["traces_match"], Value::Bool(true), "{r}");
    assert!(f("load_1m") >= 0.0, "{r}");

    // The run's directory and shared memory are gone.
    let run_id = r["run_id"].as_str().unwrap();
    let left = |dir: &std::path::Path, prefix: &str| -> Vec<String> {
        std::fs::read_dir(dir)
            .map(|d| {
                d.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.starts_with(prefix))
                    .collect()
            })
            .unwrap_or_default()
    };
    assert_eq!(
        left(&std::env::temp_dir(), &format!("colro-bench-{run_id}-")),
        Vec::<String>::new()
    );
    assert_eq!(
        left(std::path::Path::new("/dev/shm"), &msgs::prefix(run_id)),
        Vec::<String>::new()
    );
}

#[test]
fn bench_step_refuses_bad_arguments_with_exit_2() {
    for args in [
        ["--agents", "0"],
        // MAX_AGENTS: 1,024 UAVs at most.
        ["--agents", "1025"],
        ["--agents", "three"],
        // Fewer than 3 steps leave no ordinary step to measure.
        ["--steps", "2"],
    ] {
        let out = colro(&["bench", "step", args[0], args[1], "--json"]);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(out.stdout.is_empty(), "{args:?}");
    }
}

/// With the solver that does not search, every available link is on: the
/// run's traces still equal the in-process ones, nothing is missed, and
/// the row says which solver ran.
#[test]
fn bench_step_runs_the_fixed_solver_when_asked() {
    let out = colro(&[
        "bench", "step", "--agents", "3", "--steps", "4", "--solver", "fixed", "--json",
    ]);
    e2e::assert_ok(&out);
    let rows: Vec<Value> = serde_json::from_slice(&out.stdout).expect("stdout is one JSON array");
    let r = &rows[0];
    assert_eq!(r["solver"], "fixed", "{r}");
    assert_eq!(r["traces_match"], Value::Bool(true), "{r}");
    assert_eq!(
        (r["missed"].as_u64(), r["lost_agents"].as_u64()),
        (Some(0), Some(0))
    );
    let bad = colro(&["bench", "step", "--solver", "greedy"]);
    assert_eq!(bad.status.code(), Some(2));
}

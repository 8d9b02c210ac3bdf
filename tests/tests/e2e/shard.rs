//! End to end: studies across machines. A Monte Carlo study,
//! a sweep and a loss sweep run in shards (`--shard K/N`) and joined by `colro merge`
//! give the files the whole study writes; merge refuses shards that are not
//! the N shares of one study.

use std::path::Path;
use std::process::Output;

use e2e::{assert_ok, colro, fresh_dir};

const LAUNCH: &str = "launch/single-3uav.toml";

/// Settings that keep a debug-build run short: 10 steps, a small PSO.
const FAST: [&str; 8] = [
    "--set",
    "steps=10",
    "--set",
    "planner.pso.particles=8",
    "--set",
    "planner.pso.iterations=5",
    "--threads",
    "1",
];

fn run(cmd: &str, study: &[&str], extra: &[&str], out: &Path) -> Output {
    let mut args = vec![cmd, LAUNCH];
    args.extend_from_slice(study);
    args.extend_from_slice(&FAST);
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--out", out.to_str().unwrap()]);
    colro(&args)
}

fn merge(dirs: &[&Path], out: &Path) -> Output {
    let mut args = vec!["merge", "-q"];
    args.extend(dirs.iter().map(|d| d.to_str().unwrap()));
    args.extend_from_slice(&["--out", out.to_str().unwrap()]);
    colro(&args)
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn text(dir: &Path, file: &str) -> String {
    std::fs::read_to_string(dir.join(file)).unwrap()
}

/// The wall-clock fields of a Monte Carlo study, which no two runs share
/// (the planner's measured times, the study's wall time), blanked: in
/// runs.csv the planner_median_us and planner_p99_us cells, in summary.json
/// the lines of those keys and of wall_s. Everything else must be the same
/// bytes.
fn without_clock(file: &str, body: &str) -> String {
    if file == "runs.csv" {
        let header: Vec<&str> = body.lines().next().unwrap().split(',').collect();
        let clock: Vec<usize> = ["planner_median_us", "planner_p99_us"]
            .iter()
            .map(|c| header.iter().position(|h| h == c).unwrap())
            .collect();
        return body
            .lines()
            .skip(1)
            .map(|l| {
                let cells: Vec<&str> = l
                    .split(',')
                    .enumerate()
                    .map(|(i, c)| if clock.contains(&i) { "" } else { c })
                    .collect();
                cells.join(",") + "\n"
            })
            .collect();
    }
    body.lines()
        .filter(|l| {
            !["\"wall_s\"", "\"planner_median_us\"", "\"planner_p99_us\""]
                .iter()
                .any(|k| l.trim_start().starts_with(k))
        })
        .map(|l| l.to_string() + "\n")
        .collect()
}

/// The launch file's content is the study's, not its path: shards started
/// from a byte-identical copy elsewhere merge. A shard whose table lacks a
/// column this colro writes (an older build's) is refused naming the file
/// and the column, and nothing is written.
#[test]
fn a_merge_takes_the_launch_file_by_content_and_refuses_other_columns() {
    let dir = fresh_dir("shard-content");
    let copy = dir.join("copy.toml");
    std::fs::copy(e2e::workspace().join(LAUNCH), &copy).unwrap();
    let shard = |launch: &str, k: &str, out: &Path| {
        let mut args = vec![
            "monte-carlo",
            launch,
            "--runs",
            "2",
            "--solvers",
            "dp",
            "-q",
        ];
        args.extend_from_slice(&FAST);
        args.extend_from_slice(&["--shard", k, "--out", out.to_str().unwrap()]);
        colro(&args)
    };
    let (s1, s2) = (dir.join("s1"), dir.join("s2"));
    assert_ok(&shard(LAUNCH, "1/2", &s1));
    assert_ok(&shard(copy.to_str().unwrap(), "2/2", &s2));
    assert_ok(&merge(&[&s1, &s2], &dir.join("merged")));

    let cut = dir.join("cut");
    std::fs::create_dir_all(&cut).unwrap();
    for f in names(&s2) {
        std::fs::copy(s2.join(&f), cut.join(&f)).unwrap();
    }
    let older: String = text(&s2, "runs.csv")
        .lines()
        .map(|l| l.rsplit_once(',').unwrap().0.to_string() + "\n")
        .collect();
    std::fs::write(cut.join("runs.csv"), older).unwrap();
    let out = dir.join("refused");
    let o = merge(&[&s1, &cut], &out);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("cut/runs.csv: not the columns this colro writes (missing: false_track_steps; unknown: none)"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_monte_carlo_study_in_two_shards_merges_into_the_whole_studys_files() {
    let dir = fresh_dir("shard-mc");
    let study = ["--runs", "3", "-q"];
    let whole = dir.join("whole");
    assert_ok(&run("monte-carlo", &study, &[], &whole));
    // 3 runs in 2 shares: runs 0 and 2, then run 1.
    let s1 = dir.join("s1");
    let s2 = dir.join("s2");
    assert_ok(&run("monte-carlo", &study, &["--shard", "1/2"], &s1));
    assert_ok(&run("monte-carlo", &study, &["--shard", "2/2"], &s2));
    let runs_of = |d: &Path| -> Vec<String> {
        text(d, "runs.csv")
            .lines()
            .skip(1)
            .map(|l| l.split(',').take(3).collect::<Vec<_>>().join(","))
            .collect()
    };
    // solver,run,seed: every solver of a run together, seed 1 + run.
    assert_eq!(runs_of(&s1), ["dp,0,1", "pso,0,1", "dp,2,3", "pso,2,3"]);
    assert_eq!(runs_of(&s2), ["dp,1,2", "pso,1,2"]);

    // Given in any order.
    let merged = dir.join("merged");
    assert_ok(&merge(&[&s2, &s1], &merged));
    assert_eq!(names(&merged), names(&whole));
    for f in names(&whole) {
        let (a, b) = (text(&whole, &f), text(&merged, &f));
        if f == "runs.csv" || f == "summary.json" {
            assert_eq!(without_clock(&f, &a), without_clock(&f, &b), "{f}");
        } else {
            assert_eq!(a, b, "{f}");
        }
    }

    // Refusals, each exit 2 and naming the reason.
    let refused = |o: &Output, what: &str| {
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(what), "{what}: {err}");
    };
    let fresh = dir.join("again");
    refused(&merge(&[&s1], &fresh), "missing shard(s) 2/2");
    refused(&merge(&[&s1, &s2, &s1], &fresh), "shard 1/2 given twice");
    refused(&merge(&[&s1, &s2], &merged), "exists and is not empty");
    refused(&merge(&[&whole], &fresh), "not a shard directory");
    // A shard of another study: 4 runs, not 3.
    let other = dir.join("other");
    assert_ok(&run(
        "monte-carlo",
        &["--runs", "4", "-q"],
        &["--shard", "2/2"],
        &other,
    ));
    refused(&merge(&[&s1, &other], &fresh), "of a different study than");
    refused(
        &merge(&[&s1, &other], &fresh),
        "runs is, in the first, 3, here 4",
    );
    assert!(!fresh.exists(), "nothing written");
    for bad in ["0/3", "4/3", "x", "1/0"] {
        let o = run("monte-carlo", &study, &["--shard", bad], &fresh);
        refused(&o, "invalid value");
    }
    // More shares than runs: one would run nothing.
    let o = run("monte-carlo", &study, &["--shard", "1/4"], &fresh);
    refused(&o, "fewer than 4 shares");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `colro sweep` with `study` whole and in `rows.len()` shards (in `dir`),
/// the shards' `csv` having `rows` rows, merged: every file of the merge
/// the same bytes as the whole sweep's, the figure too (a sweep has no
/// clock field). Returns the shard directories.
fn sweep_shards_merge_to_whole(
    dir: &Path,
    study: &[&str],
    csv: &str,
    rows: &[usize],
) -> Vec<std::path::PathBuf> {
    let n = rows.len();
    let whole = dir.join("whole");
    assert_ok(&run("sweep", study, &[], &whole));
    let shards: Vec<_> = (1..=n).map(|k| dir.join(format!("s{k}"))).collect();
    for (k, s) in shards.iter().enumerate() {
        let share = format!("{}/{n}", k + 1);
        assert_ok(&run("sweep", study, &["--shard", &share], s));
    }
    let got: Vec<usize> = shards
        .iter()
        .map(|s| text(s, csv).lines().count() - 1)
        .collect();
    assert_eq!(got, rows);
    let merged = dir.join("merged");
    let refs: Vec<&Path> = shards.iter().map(|p| p.as_path()).collect();
    let o = merge(&refs, &merged);
    assert_ok(&o);
    // `-q`: no table.
    assert!(
        o.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert_eq!(names(&merged), names(&whole));
    for f in names(&whole) {
        let (a, b) = (
            std::fs::read(whole.join(&f)).unwrap(),
            std::fs::read(merged.join(&f)).unwrap(),
        );
        assert!(a == b, "{f} differs");
    }
    shards
}

#[test]
fn a_sweep_in_three_shards_merges_into_the_whole_sweeps_files() {
    let dir = fresh_dir("shard-sweep");
    // 2 p values and 2 references, 2 seeds each: 8 jobs, shares of 3, 3, 2.
    let study = ["--p", "0.2,1", "--seeds", "2"];
    let shards = sweep_shards_merge_to_whole(&dir, &study, "sweep.csv", &[3, 3, 2]);
    // A sweep shard and a Monte Carlo one do not merge.
    let mc = dir.join("mc");
    assert_ok(&run(
        "monte-carlo",
        &["--runs", "3", "-q"],
        &["--shard", "1/3"],
        &mc,
    ));
    let o = merge(&[&shards[0], &mc], &dir.join("mixed"));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("a shard of a `monte-carlo` study, not of the `sweep`"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_loss_sweep_in_two_shards_merges_into_the_whole_sweeps_files() {
    let dir = fresh_dir("shard-loss");
    // 2 loss rates and no-comm, 2 seeds each: 6 jobs, shares of 3 and 3.
    let study = ["--loss", "0,0.5", "--seeds", "2"];
    let shards = sweep_shards_merge_to_whole(&dir, &study, "loss.csv", &[3, 3]);
    assert_eq!(
        names(&dir.join("merged")),
        ["loss.csv", "loss.json", "loss.png"]
    );
    // A loss-sweep shard and a p-sweep shard do not merge.
    let p = dir.join("p");
    assert_ok(&run(
        "sweep",
        &["--p", "1", "--seeds", "1"],
        &["--shard", "1/2"],
        &p,
    ));
    let o = merge(&[&shards[0], &p], &dir.join("mixed"));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("a shard of a `sweep` study, not of the `sweep-loss`"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

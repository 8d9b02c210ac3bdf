//! End to end: a study's directory (docs/cluster.md, "A study's
//! directory"). A study killed at any point and resumed writes the files
//! the uninterrupted study writes; two studies never share a directory;
//! another study or a run is replaced only with --force.

use std::fs;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::thread::sleep;
use std::time::{Duration, Instant};

use e2e::{assert_ok, bin_dir, colro, fresh_dir, kill, workspace};
use serde_json::Value;

const LAUNCH: &str = "launch/single-3uav.toml";

/// Jobs of 10 steps, one at a time: each ends, and is journaled, on its
/// own.
const STUDY: [&str; 8] = [
    "--solvers",
    "dp",
    "--set",
    "steps=10",
    "--threads",
    "1",
    "--quiet",
    "--json",
];
const JOBS: usize = 20;

/// A Monte Carlo study of `runs` runs of `launch` into `out`.
fn start(launch: &str, runs: usize, out: &Path, extra: &[&str]) -> Child {
    let runs = runs.to_string();
    let mut args = vec!["monte-carlo", launch, "--runs", &runs];
    args.extend_from_slice(&STUDY);
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--out", out.to_str().unwrap()]);
    Command::new(bin_dir().join("colro"))
        .args(&args)
        .current_dir(workspace())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Whole lines of the study's journal so far (0 while it has none).
fn journal_lines(out: &Path) -> usize {
    let b = fs::read(out.join("jobs.jsonl")).unwrap_or_default();
    b.iter().filter(|&&c| c == b'\n').count()
}

/// Wait until the journal holds `jobs` jobs past its header, or the study
/// has ended; true if it is still running. The bound is a failure bound.
fn wait_jobs(out: &Path, study: &mut Child, jobs: usize) -> bool {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        if study.try_wait().unwrap().is_some() {
            return false;
        }
        if journal_lines(out) > jobs {
            return true;
        }
        assert!(Instant::now() < deadline, "job {jobs} never came");
        sleep(Duration::from_millis(2));
    }
}

/// What of a study's files does not depend on the clock: runs.csv without
/// the planner's timing columns, steps.csv whole, summary.json without
/// wall_s, the planner's timings and the launch file's path as given.
fn deterministic(dir: &Path) -> (String, String, Value) {
    let runs = fs::read_to_string(dir.join("runs.csv")).unwrap();
    let mut lines = runs.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !matches!(header[i], "planner_median_us" | "planner_p99_us"))
        .collect();
    let cut = |l: &str| {
        let f: Vec<&str> = l.split(',').collect();
        keep.iter().map(|&i| f[i]).collect::<Vec<_>>().join(",")
    };
    let mut table = cut(&header.join(","));
    for l in lines {
        table.push('\n');
        table.push_str(&cut(l));
    }
    fn strip(v: &mut Value) {
        match v {
            Value::Object(o) => {
                for k in ["wall_s", "planner_median_us", "planner_p99_us", "launch"] {
                    o.remove(k);
                }
                o.values_mut().for_each(strip);
            }
            Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let mut summary: Value =
        serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    strip(&mut summary);
    (
        table,
        fs::read_to_string(dir.join("steps.csv")).unwrap(),
        summary,
    )
}

/// Killed (SIGKILL) at ten points — each after a number of finished jobs
/// drawn at random, header-only included — and resumed each time, the
/// study's files equal the uninterrupted study's; no journal or lock is
/// left. The resumes name the launch file by its absolute path: the
/// launch file's content, not its path, is the study's.
#[test]
fn a_study_killed_at_ten_points_and_resumed_writes_the_uninterrupted_files() {
    let dir = fresh_dir("study-kill");
    let whole = dir.join("whole");
    let abs = workspace().join(LAUNCH);
    let abs = abs.to_str().unwrap();
    let o = start(LAUNCH, JOBS, &whole, &[]).wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let want = deterministic(&whole);

    // Ten distinct points in 0..JOBS, drawn by a fixed LCG (Knuth's
    // MMIX constants), ascending so that each resume makes progress.
    let mut x: u64 = 0x5eed;
    let mut points: Vec<usize> = Vec::new();
    while points.len() < 10 {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let p = (x >> 33) as usize % JOBS;
        if !points.contains(&p) {
            points.push(p);
        }
    }
    points.sort();
    let cut = dir.join("cut");
    let mut resumed = 0;
    for (n, &p) in points.iter().enumerate() {
        let mut study = if n == 0 {
            start(LAUNCH, JOBS, &cut, &[])
        } else {
            start(abs, JOBS, &cut, &["--resume"])
        };
        if !wait_jobs(&cut, &mut study, p) {
            // It finished before the point came: nothing to kill.
            let o = study.wait_with_output().unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            break;
        }
        kill(study.id(), "-KILL");
        let o = study.wait_with_output().unwrap();
        assert_eq!(o.status.code(), None, "killed, not ended");
        resumed += 1;
        assert!(journal_lines(&cut) <= JOBS + 1, "kill {n} at {p}");
    }
    if cut.join("jobs.jsonl").exists() {
        let o = start(abs, JOBS, &cut, &["--resume"])
            .wait_with_output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    eprintln!("killed after {points:?} jobs: {resumed} kills found it running");
    assert!(
        resumed >= 5,
        "only {resumed} of the kills found the study running"
    );
    assert!(!cut.join("jobs.jsonl").exists() && !cut.join(".colro.lock").exists());
    let got = deterministic(&cut);
    assert_eq!(got.0, want.0, "runs.csv");
    assert_eq!(got.1, want.1, "steps.csv");
    assert_eq!(got.2, want.2, "summary.json");
    let _ = fs::remove_dir_all(&dir);
}

/// Interrupted (SIGINT, as Ctrl-C sends it) while its jobs run, a study
/// says that the jobs done are kept and how to finish it, and exits 130;
/// the same command with --resume then finishes it.
#[test]
fn an_interrupted_study_says_how_to_finish_it() {
    let dir = fresh_dir("study-int");
    let out = dir.join("cut");
    let mut study = start(LAUNCH, JOBS, &out, &[]);
    assert!(
        wait_jobs(&out, &mut study, 1),
        "it ended before a job was done"
    );
    kill(study.id(), "-INT");
    let o = study.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    let journal = out.join("jobs.jsonl");
    assert!(
        err.contains(&format!(
            "the jobs done are kept in {}: the same command with --resume finishes the study",
            journal.display()
        )),
        "{err}"
    );
    assert!(journal_lines(&out) > 1, "the job done is journaled");
    let abs = workspace().join(LAUNCH);
    let o = start(abs.to_str().unwrap(), JOBS, &out, &["--resume"])
        .wait_with_output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!journal.exists() && out.join("runs.csv").exists());
    let _ = fs::remove_dir_all(&dir);
}

/// While a study runs, a second into its directory is refused (exit 2,
/// naming the first's pid) and changes nothing; an interrupted study is
/// refused without --resume or --force, --resume of another study names
/// the field that differs, and --force replaces it; a run's directory is
/// a study's only with --force, which removes the run's files and leaves
/// the user's.
#[test]
fn a_study_directory_is_one_study_s_and_replaced_only_with_force() {
    let dir = fresh_dir("study-dir");
    let out = dir.join("mc");
    let s = out.to_str().unwrap();
    // Held: more runs than the test's time; it ends by the test's kill.
    let held = 10_000;
    let mut first = start(LAUNCH, held, &out, &[]);
    assert!(wait_jobs(&out, &mut first, 1), "the held study ended");
    let before = fs::read(out.join("jobs.jsonl")).unwrap();
    let small = |extra: &[&str]| {
        let mut a = vec!["monte-carlo", LAUNCH, "--runs", "2", "--solvers", "dp"];
        a.extend_from_slice(&["--set", "steps=5", "--quiet", "--out", s]);
        a.extend_from_slice(extra);
        colro(&a)
    };
    let o = small(&[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("pid {}", first.id())), "{err}");
    assert!(
        fs::read(out.join("jobs.jsonl"))
            .unwrap()
            .starts_with(&before)
    );
    kill(first.id(), "-KILL");
    let _ = first.wait();

    let o = start(LAUNCH, held, &out, &[]).wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("holds an interrupted monte-carlo") && err.contains("of 10000 jobs done"),
        "{err}"
    );
    let o = start(LAUNCH, held, &out, &["--resume", "--set", "planner.p=0.3"])
        .wait_with_output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("p was 0.2 and is now 0.3"), "{err}");
    assert!(
        fs::read(out.join("jobs.jsonl"))
            .unwrap()
            .starts_with(&before)
    );
    assert_ok(&small(&["--force"]));
    assert!(out.join("runs.csv").exists() && !out.join("jobs.jsonl").exists());
    assert_eq!(
        fs::read_to_string(out.join("runs.csv"))
            .unwrap()
            .lines()
            .count(),
        3
    );

    // A run's directory, with a file of the user's.
    let run = dir.join("run");
    let r = run.to_str().unwrap();
    assert_ok(&colro(&[
        "run",
        LAUNCH,
        "--in-process",
        "--set",
        "steps=5",
        "--out",
        r,
        "--quiet",
    ]));
    fs::write(run.join("notes.md"), "mine").unwrap();
    let study = [
        "monte-carlo",
        LAUNCH,
        "--runs",
        "1",
        "--solvers",
        "dp",
        "--set",
        "steps=5",
    ];
    let mut args = study.to_vec();
    args.extend(["--out", r, "--quiet"]);
    let o = colro(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("holds a run (agent-0.jsonl"), "{err}");
    assert!(run.join("truth.jsonl").exists());
    args.push("--force");
    assert_ok(&colro(&args));
    assert!(!run.join("truth.jsonl").exists() && !run.join("agent-0.jsonl").exists());
    assert!(run.join("runs.csv").exists());
    assert_eq!(fs::read_to_string(run.join("notes.md")).unwrap(), "mine");
    let _ = fs::remove_dir_all(&dir);
}

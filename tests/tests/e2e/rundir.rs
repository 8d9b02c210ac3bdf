//! End to end: runs cannot hurt each other's directories or the user's
//! files (docs/traces.md, "The run directory").

use std::fs;
use std::path::Path;
use std::process::{Command, Stdio};

use colro_core::trace::AgentRecord;
use e2e::{Held, bin_dir, colro, fresh_dir, run_id, workspace};

const LAUNCH: &str = "launch/single-3uav.toml";

/// The settings of the paced runs: steps of 50 ms, paced (pacing changes
/// no trace), under timeouts no stall reaches (their traces are compared).
fn paced_sets() -> Vec<&'static str> {
    [&["--set", "dt=0.05"][..], &e2e::PATIENT].concat()
}

/// A paced run over real processes into `out`, held until the test ends
/// it ([`e2e::interrupt`]): live for as long as the test needs it, however
/// slow the machine. Returned once it has written its first truth record.
fn start_paced(out: &str, id: &str) -> Held {
    let child = Command::new(bin_dir().join("colro"))
        .current_dir(workspace())
        .args([
            "run",
            LAUNCH,
            "--out",
            out,
            "--run-id",
            id,
            "--quiet",
            "--realtime",
        ])
        .args(paced_sets())
        .args(e2e::HELD)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map(Held::new)
        .unwrap();
    e2e::wait_log(
        &Path::new(out).join("truth.jsonl"),
        "the first step",
        |_| true,
    );
    child
}

/// The traces of `held` (interrupted) are the first records of an
/// in-process run of the same settings (the same traces as over processes,
/// paced or not) and seed `seed`, as long as the longest of them: the run
/// was whole and its own.
fn assert_whole_and_its_own(held: &Path, seed: &str) {
    let traces: Vec<String> = (0..3)
        .map(|i| format!("agent-{i}.jsonl"))
        .chain(["truth.jsonl".to_string()])
        .collect();
    let steps = format!("steps={}", e2e::most_lines(held, &traces));
    let reference = held.with_file_name("reference");
    let mut args = vec![
        "run",
        LAUNCH,
        "--in-process",
        "--out",
        reference.to_str().unwrap(),
        "--seed",
        seed,
        "--quiet",
        "--set",
        &steps,
    ];
    args.extend(paced_sets());
    e2e::assert_ok(&colro(&args));
    e2e::assert_prefix_of(&reference, held, &traces, "the live run");
}

#[test]
fn a_second_run_into_a_live_run_directory_refuses() {
    let dir = fresh_dir("rundir-live").join("run");
    let out = dir.to_str().unwrap().to_string();
    let id = run_id("rundir-live");
    // A paced run over real processes, held while the others try.
    let first = start_paced(&out, &id);
    let lock = dir.join(".colro.lock");
    assert_eq!(
        fs::read_to_string(&lock).unwrap().trim(),
        first.id().to_string(),
        "the lock names the live run"
    );
    // The second run, even with --force, in process or not, refuses.
    for extra in [&[][..], &["--force"][..], &["--force", "--in-process"][..]] {
        let mut args = vec!["run", LAUNCH, "--out", &out, "--seed", "2", "--quiet"];
        args.extend_from_slice(extra);
        let o = colro(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(
            err.contains("in use by another colro run or study"),
            "{err}"
        );
    }
    // Still under way (the interrupt says so), so undisturbed so far.
    e2e::interrupt(first);
    // Its traces are whole and its own (seed 1 as launched).
    assert_whole_and_its_own(&dir, "1");
    let launch = fs::read_to_string(dir.join("launch.toml")).unwrap();
    assert!(launch.contains("seed = 1"), "{launch}");
    assert!(!lock.exists(), "the lock is released at the end");
}

#[test]
fn an_earlier_run_is_replaced_only_with_force_and_user_files_stay() {
    let dir = fresh_dir("rundir-force").join("run");
    let out = dir.to_str().unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec![
            "run",
            LAUNCH,
            "--out",
            out,
            "--in-process",
            "--quiet",
            "--set",
            "steps=10",
        ];
        args.extend_from_slice(extra);
        colro(&args)
    };
    assert!(run(&[]).status.success());
    // The user's own files, one named like a trace.
    fs::write(dir.join("agent-notes.txt"), "mine").unwrap();
    fs::write(dir.join("notes.md"), "mine too").unwrap();
    let before = fs::read(dir.join("summary.json")).unwrap();
    let o = run(&["--seed", "5"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("holds an earlier run") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(
        fs::read(dir.join("summary.json")).unwrap(),
        before,
        "refusing touched nothing"
    );
    let o = run(&["--seed", "5", "--force"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_ne!(
        fs::read(dir.join("summary.json")).unwrap(),
        before,
        "replaced"
    );
    assert_eq!(
        fs::read_to_string(dir.join("agent-notes.txt")).unwrap(),
        "mine"
    );
    assert_eq!(
        fs::read_to_string(dir.join("notes.md")).unwrap(),
        "mine too"
    );
    // Quiet still says where the run went.
    assert_eq!(
        String::from_utf8_lossy(&o.stdout).trim(),
        format!("run directory: {out}")
    );
    // A directory of the user's with no run in it is used as it is.
    let mine = fresh_dir("rundir-mine");
    fs::write(mine.join("README"), "x").unwrap();
    let o = colro(&[
        "run",
        LAUNCH,
        "--out",
        mine.to_str().unwrap(),
        "--in-process",
        "-q",
        "--set",
        "steps=5",
    ]);
    assert!(o.status.success());
    assert!(mine.join("README").exists() && mine.join("summary.json").exists());
}

#[test]
fn a_live_run_keeps_its_run_id_and_its_shared_memory() {
    // a second run under a live run's id, and
    // `colro clean` while it runs, must leave it alone.
    let dir = fresh_dir("runid-live").join("run");
    let out = dir.to_str().unwrap().to_string();
    let id = run_id("live");
    let first = start_paced(&out, &id);
    // The same run id into another directory: refused, nothing created.
    let other = fresh_dir("runid-live-2").join("run");
    let o = colro(&[
        "run",
        LAUNCH,
        "--out",
        other.to_str().unwrap(),
        "--run-id",
        &id,
        "-q",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("a live run uses it"), "{err}");
    assert!(!other.exists(), "nothing was started");
    // `clean` sees the run's live processes and keeps it whole.
    let dry = colro(&["clean", "--dry-run"]);
    assert!(dry.status.success());
    let said = String::from_utf8_lossy(&dry.stdout);
    assert!(said.contains(&format!("kept run {id}")), "{said}");
    let o = colro(&["clean"]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("kept run {id}")));
    let o = colro(&["clean", "--run-id", &id]);
    assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("kept run {id}")));
    // Still under way (the interrupt says so), and undisturbed: every
    // measurement owed came and every link asked for was granted, and its
    // traces are those of the same run in process, as far as it went.
    e2e::interrupt(first);
    let (mut requests, mut granted) = (0, 0);
    for i in 0..3 {
        let recs: Vec<AgentRecord> = e2e::interrupted_jsonl(&dir.join(format!("agent-{i}.jsonl")));
        for r in recs {
            assert!(r.missed.is_empty(), "agent {i}: {r:?}");
            for j in &r.links_requested {
                requests += 1;
                granted += usize::from(r.links_active.contains(j));
            }
        }
    }
    assert_eq!(granted, requests, "links granted of those requested");
    assert_whole_and_its_own(&dir, "1");
    // After the run its files are gone, and a bad run id is bad input.
    let o = colro(&["clean", "--run-id", "../etc"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_run_directory_whose_name_is_not_utf8_reaches_the_processes_unchanged() {
    use std::ffi::OsStr;
    use std::os::unix::ffi::OsStrExt;
    // "run-\xff": not UTF-8, but a valid Linux file name. Passed on as a
    // lossy string, the children would write into "run-\u{FFFD}" instead.
    let base = fresh_dir("rundir-bytes");
    let dir = base.join(OsStr::from_bytes(b"run-\xff"));
    let id = run_id("rundir-bytes");
    for standalone in [false, true] {
        let mut cmd = Command::new(bin_dir().join("colro"));
        cmd.current_dir(workspace())
            .args([
                "run", LAUNCH, "--set", "steps=3", "--run-id", &id, "-q", "--force",
            ])
            .arg("--out")
            .arg(&dir)
            .env_remove("COLRO_BIN_DIR");
        if standalone {
            cmd.env("COLRO_BIN_DIR", bin_dir());
        }
        let o = cmd.output().unwrap();
        assert!(
            o.status.success(),
            "standalone {standalone}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        for f in [
            "truth.jsonl",
            "agent-0.jsonl",
            "agent-2.jsonl",
            "summary.json",
        ] {
            assert!(dir.join(f).exists(), "standalone {standalone}: {f} missing");
        }
        let names: Vec<_> = fs::read_dir(&base)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(
            names,
            [OsStr::from_bytes(b"run-\xff")],
            "nothing written elsewhere"
        );
    }
}

/// A study's directory is never a run's: `colro run --out STUDY --force`
/// refuses (exit 2) naming the study's table, and the study's files stay
/// byte for byte.
#[test]
fn a_run_never_replaces_a_study_even_with_force() {
    let dir = fresh_dir("notastudy");
    let study = dir.join("mc");
    let s = study.to_str().unwrap();
    let o = colro(&[
        "monte-carlo",
        LAUNCH,
        "--runs",
        "1",
        "--solvers",
        "dp",
        "--set",
        "steps=5",
        "--out",
        s,
        "--quiet",
    ]);
    e2e::assert_ok(&o);
    let before: Vec<(String, Vec<u8>)> = ["runs.csv", "summary.json", "launch.toml"]
        .iter()
        .map(|f| (f.to_string(), fs::read(study.join(f)).unwrap()))
        .collect();
    for force in [false, true] {
        let mut args = vec!["run", LAUNCH, "--in-process", "--out", s, "--quiet"];
        if force {
            args.push("--force");
        }
        let o = colro(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "force {force}: {err}");
        assert!(err.contains("holds a study (runs.csv"), "{err}");
        for (f, bytes) in &before {
            assert!(fs::read(study.join(f)).unwrap() == *bytes, "{f} changed");
        }
        assert!(
            !study.join("truth.jsonl").exists(),
            "a run wrote into the study"
        );
    }
}

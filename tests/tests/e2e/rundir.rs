//! End to end: runs cannot hurt each other's directories or the user's
//! files (issue #15, items 3 and 4; docs/traces.md, "The run directory").

use std::fs;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use e2e::{bin_dir, colro, fresh_dir, run_id, workspace};

const LAUNCH: &str = "launch/single-3uav.toml";

/// A paced run over real processes (`steps` steps of 50 ms) into `out`,
/// returned once it has written its first truth record.
fn start_paced(out: &str, id: &str, steps: u32) -> Child {
    let steps = format!("steps={steps}");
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
            "--set",
            "dt=0.05",
            "--set",
            &steps,
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !std::path::Path::new(out).join("truth.jsonl").exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the run never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

#[test]
fn a_second_run_into_a_live_run_directory_refuses() {
    let dir = fresh_dir("rundir-live").join("run");
    let out = dir.to_str().unwrap().to_string();
    let id = run_id("rundir-live");
    // A paced run of ~2 s (40 steps of 50 ms), real processes.
    let mut first = start_paced(&out, &id, 40);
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
        assert!(err.contains("in use by another colro run"), "{err}");
    }
    let status = first.wait().unwrap();
    assert!(status.success(), "the first run was disturbed: {status:?}");
    // Its traces are whole and its own (seed 1 as launched).
    for i in 0..3 {
        let lines = fs::read_to_string(dir.join(format!("agent-{i}.jsonl"))).unwrap();
        assert_eq!(lines.lines().count(), 40, "agent {i}");
    }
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
    // Quiet still says where the run went (issue #15, item 12).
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
    // Issue #15, items 1 and 2: a second run under a live run's id, and
    // `colro clean` while it runs, must leave it alone.
    let dir = fresh_dir("runid-live").join("run");
    let out = dir.to_str().unwrap().to_string();
    let id = run_id("live");
    let mut first = start_paced(&out, &id, 60);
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
    let status = first.wait().unwrap();
    assert!(status.success(), "the live run was disturbed: {status:?}");
    let s: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let t = &s["totals"];
    assert_eq!(t["missed"].as_u64(), Some(0), "{t}");
    assert_eq!(t["link_requests"], t["links_granted"], "{t}");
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

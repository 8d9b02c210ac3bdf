//! The run directory (docs/traces.md, "The run directory"): one run at a
//! time, and nothing of the user's lost.
//!
//! * A run holds `RUN_DIR/.colro.lock` (its pid) from before it writes
//!   anything until it ends. A second run into a directory whose lock names
//!   a live process refuses (exit 2); a lock left by a dead one is stale
//!   and taken over.
//! * A directory that holds an earlier run (any file a run writes) is
//!   replaced only with `--force`, and then only the files a run writes
//!   are removed, by exact name; every other file stays.

use std::fs::{self, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The file a part's directory is recognized by.
pub const PART: &str = "part.json";

/// Why a run may not start (its directory or its run id in use, a bad run
/// id): bad input, exit 2, nothing started.
#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    #[error(
        "{dir}: in use by another colro run or study (pid {pid}, its lock {dir}/{LOCK}); choose another --out"
    )]
    InUse { dir: String, pid: u32 },
    #[error(
        "{dir}: holds an earlier run ({names}); add --force to replace it (only a run's own files are removed), or choose another --out"
    )]
    Earlier { dir: String, names: String },
    #[error(
        "{dir}: holds a study ({names}), not a run: a run never replaces a study's files, even with --force; choose another --out"
    )]
    Study { dir: String, names: String },
    #[error(
        "--run-id {run_id}: a live run uses it ({alive} process(es)); choose another, or none for a fresh one"
    )]
    RunIdInUse { run_id: String, alive: usize },
    #[error("--run-id: {0}")]
    BadRunId(String),
}

pub const LOCK: &str = ".colro.lock";

/// The lock of a run directory, released (removed) when dropped.
#[derive(Debug)]
pub struct Claim {
    lock: PathBuf,
}

impl Drop for Claim {
    fn drop(&mut self) {
        // Only if it is still ours (a --force run never takes a live lock).
        if read_pid(&self.lock) == Some(std::process::id()) {
            let _ = fs::remove_file(&self.lock);
        }
    }
}

/// Whether `name` (a file directly in a run directory) is one a run writes.
pub fn is_run_file(name: &str) -> bool {
    if matches!(
        name,
        "truth.jsonl"
            | "summary.json"
            | "launch.toml"
            | "target-sim.log"
            | "target-sim.timing.jsonl"
            | PART
    ) {
        return true;
    }
    let Some(rest) = name.strip_prefix("agent-") else {
        return false;
    };
    let id_end = rest
        .find(|c: char| !c.is_ascii_digit())
        .unwrap_or(rest.len());
    id_end > 0 && matches!(&rest[id_end..], ".jsonl" | ".timing.jsonl" | ".log")
}

/// Whether `name` (a file in `RUN_DIR/figures`) is one `colro plot` writes
/// for a run.
pub fn is_figure_file(name: &str) -> bool {
    if matches!(
        name,
        "trajectories.png"
            | "links.png"
            | "communication.png"
            | "multi-trajectories.png"
            | "multi-communication.png"
            | "gospa.png"
            | "gospa-parts.png"
            | "detections.png"
    ) {
        return true;
    }
    ["error-target-", "multi-error-target-"].iter().any(|p| {
        name.strip_prefix(p)
            .and_then(|r| r.strip_suffix(".png"))
            .is_some_and(|id| !id.is_empty() && id.bytes().all(|b| b.is_ascii_digit()))
    })
}

fn read_pid(lock: &Path) -> Option<u32> {
    fs::read_to_string(lock).ok()?.trim().parse().ok()
}

fn alive(pid: u32) -> bool {
    // Signal 0 checks existence and permission without sending anything;
    // EPERM means it exists but belongs to someone else.
    let r = unsafe { libc::kill(pid as libc::pid_t, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// Refuse `out` while a live colro run other than `allowed` (the pid of
/// the `colro run` that started this process, if one did) holds its lock:
/// a process started by hand must not write into another run's directory.
pub fn check_not_held(out: &Path, allowed: u32) -> Result<(), RunDirError> {
    match read_pid(&out.join(LOCK)) {
        Some(pid) if pid != allowed && alive(pid) => Err(RunDirError::InUse {
            dir: out.display().to_string(),
            pid,
        }),
        _ => Ok(()),
    }
}

/// The tables a study directory holds (a Monte Carlo study's, a sweep's,
/// a loss sweep's, a shard's manifest): a directory with one is a study's.
pub const STUDY_FILES: [&str; 4] = ["runs.csv", "sweep.csv", "loss.csv", "shard.json"];

/// Create `out` and take its lock (a run's or a study's): refused while a
/// live process holds it, taken over from a dead one.
pub fn lock(out: &Path) -> anyhow::Result<Claim> {
    use anyhow::Context;
    let dir = out.display().to_string();
    fs::create_dir_all(out).with_context(|| format!("creating {dir}"))?;
    let lock = out.join(LOCK);
    let mine = std::process::id();
    for attempt in 0..2 {
        match OpenOptions::new().write(true).create_new(true).open(&lock) {
            Ok(mut f) => {
                writeln!(f, "{mine}").with_context(|| format!("writing {}", lock.display()))?;
                break;
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && attempt == 0 => {
                match read_pid(&lock) {
                    Some(pid) if pid != mine && alive(pid) => {
                        return Err(RunDirError::InUse { dir, pid }.into());
                    }
                    // Stale (its owner is gone) or unreadable: take it over.
                    _ => {
                        let _ = fs::remove_file(&lock);
                    }
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                // Another run took it between our removal and our create.
                let pid = read_pid(&lock).unwrap_or(0);
                return Err(RunDirError::InUse { dir, pid }.into());
            }
            Err(e) => return Err(e).with_context(|| format!("creating {}", lock.display())),
        }
    }
    Ok(Claim { lock })
}

/// Claim `out` for a run: create it, take its lock, and clear an earlier
/// run's files if `force` (else refuse while there are any). A study's
/// directory is refused whatever `force` says: its tables are not a run's
/// to remove.
pub fn claim(out: &Path, force: bool) -> anyhow::Result<Claim> {
    use anyhow::Context;
    let dir = out.display().to_string();
    let study: Vec<&str> = STUDY_FILES
        .into_iter()
        .filter(|f| out.join(f).exists())
        .collect();
    if !study.is_empty() {
        return Err(RunDirError::Study {
            dir,
            names: study.join(", "),
        }
        .into());
    }
    let claim = lock(out)?;
    let mut earlier: Vec<String> = Vec::new();
    for e in fs::read_dir(out)?.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if is_run_file(&name) && e.path().is_file() {
            earlier.push(name);
        }
    }
    let figures = out.join("figures");
    let mut old_figures: Vec<PathBuf> = Vec::new();
    if figures.is_dir() {
        for e in fs::read_dir(&figures)?.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if is_figure_file(&name) && e.path().is_file() {
                old_figures.push(e.path());
            }
        }
    }
    if earlier.is_empty() && old_figures.is_empty() {
        return Ok(claim);
    }
    if !force {
        earlier.sort();
        let mut names = earlier
            .iter()
            .take(4)
            .cloned()
            .collect::<Vec<_>>()
            .join(", ");
        if earlier.len() > 4 {
            names.push_str(&format!(", … {} files", earlier.len()));
        }
        if earlier.is_empty() {
            names = "figures/".into();
        }
        return Err(RunDirError::Earlier { dir, names }.into());
    }
    for name in &earlier {
        let p = out.join(name);
        fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
    }
    for p in &old_figures {
        fs::remove_file(p).with_context(|| format!("removing {}", p.display()))?;
    }
    // The figures directory goes only if nothing else is in it.
    let _ = fs::remove_dir(&figures);
    Ok(claim)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_files_by_exact_name() {
        for n in [
            "agent-0.jsonl",
            "agent-63.timing.jsonl",
            "agent-7.log",
            "truth.jsonl",
            "summary.json",
            "launch.toml",
            "target-sim.log",
            "target-sim.timing.jsonl",
            "part.json",
        ] {
            assert!(is_run_file(n), "{n}");
        }
        for n in [
            "agent-notes.txt",
            "agent-.jsonl",
            "agent-1.jsonl.bak",
            "agent-1.csv",
            "my-summary.json",
            "notes.md",
            ".colro.lock",
        ] {
            assert!(!is_run_file(n), "{n}");
        }
        assert!(is_figure_file("error-target-3.png") && is_figure_file("links.png"));
        assert!(is_figure_file("gospa-parts.png") && is_figure_file("detections.png"));
        assert!(!is_figure_file("error-target-.png") && !is_figure_file("mine.png"));
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("colro-rundir-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn an_earlier_run_needs_force_and_only_its_files_go() {
        let d = tmp("earlier");
        fs::create_dir_all(d.join("figures")).unwrap();
        for n in [
            "agent-0.jsonl",
            "summary.json",
            "agent-notes.txt",
            "figures/links.png",
            "figures/mine.png",
        ] {
            fs::write(d.join(n), "x").unwrap();
        }
        let e = claim(&d, false).unwrap_err();
        assert!(e.downcast_ref::<RunDirError>().is_some(), "{e}");
        assert!(e.to_string().contains("--force"), "{e}");
        // Refusing touched nothing, and released the lock.
        assert!(d.join("agent-0.jsonl").exists() && !d.join(LOCK).exists());
        let c = claim(&d, true).unwrap();
        assert!(d.join(LOCK).exists());
        assert!(!d.join("agent-0.jsonl").exists() && !d.join("summary.json").exists());
        assert!(!d.join("figures/links.png").exists());
        // The user's files stay.
        assert!(d.join("agent-notes.txt").exists() && d.join("figures/mine.png").exists());
        drop(c);
        assert!(!d.join(LOCK).exists());
        let _ = fs::remove_dir_all(&d);
    }

    #[test]
    fn a_live_lock_refuses_and_a_stale_one_is_taken_over() {
        let d = tmp("lock");
        fs::create_dir_all(&d).unwrap();
        // PID 1 is always alive.
        fs::write(d.join(LOCK), "1\n").unwrap();
        let e = claim(&d, true).unwrap_err();
        assert!(matches!(
            e.downcast_ref::<RunDirError>(),
            Some(RunDirError::InUse { pid: 1, .. })
        ));
        assert_eq!(
            fs::read_to_string(d.join(LOCK)).unwrap(),
            "1\n",
            "not ours to remove"
        );
        // A pid above the kernel's pid_max (2^22) belongs to nobody.
        fs::write(d.join(LOCK), "99999999\n").unwrap();
        let c = claim(&d, false).unwrap();
        assert_eq!(read_pid(&d.join(LOCK)), Some(std::process::id()));
        drop(c);
        let _ = fs::remove_dir_all(&d);
    }
}

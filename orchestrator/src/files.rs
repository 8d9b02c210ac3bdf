//! Run-directory files: reading traces back (with file:line errors), and
//! removing a run's iceoryx2 shared-memory files.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::de::DeserializeOwned;

/// Read a JSON Lines file; an unparsable or truncated line is an error that
/// names the file and the line.
pub fn read_jsonl<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    let text = fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let rec = serde_json::from_str(line)
            .with_context(|| format!("{}:{}: not a valid trace record", path.display(), i + 1))?;
        out.push(rec);
    }
    if !text.is_empty() && !text.ends_with('\n') {
        bail!(
            "{}:{}: truncated last line (no newline)",
            path.display(),
            text.lines().count()
        );
    }
    Ok(out)
}

#[derive(serde::Deserialize)]
struct TimingLine {
    planner_ns: u64,
}

/// Planner wall times (µs) of one agent, from `agent-<i>.timing.jsonl`.
pub fn read_timing_us(path: &Path) -> Result<Vec<f64>> {
    Ok(read_jsonl::<TimingLine>(path)?
        .into_iter()
        .map(|t| t.planner_ns as f64 / 1e3)
        .collect())
}

/// Directories where iceoryx2 keeps a run's files on Linux.
fn shm_dirs() -> [PathBuf; 2] {
    [PathBuf::from("/dev/shm"), PathBuf::from("/tmp/iceoryx2")]
}

/// Every shared-memory file whose name starts with `prefix`, below `dir`.
fn matching(dir: &Path, prefix: &str, out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if path.is_dir() {
            matching(&path, prefix, out);
        } else if name.starts_with(prefix) {
            out.push(path);
        }
    }
}

/// The run ids that have files in shared memory (`colro_<id>_…`).
fn runs_in_shm() -> Vec<String> {
    let mut files = Vec::new();
    for d in shm_dirs() {
        matching(&d, "colro_", &mut files);
    }
    let mut ids: Vec<String> = files
        .iter()
        .filter_map(|p| {
            let name = p.file_name()?.to_str()?;
            let rest = name.strip_prefix("colro_")?;
            let id = &rest[..rest.find('_')?];
            msgs::check_run_id(id).is_ok().then(|| id.to_string())
        })
        .collect();
    ids.sort();
    ids.dedup();
    ids
}

/// What `clean` did (or, dry, would do).
#[derive(Debug, Default, PartialEq)]
pub struct Cleaned {
    /// Per run whose processes are all gone: its id and files removed.
    pub removed: Vec<(String, usize)>,
    /// Per run with live processes: its id and how many; nothing removed.
    pub kept: Vec<(String, usize)>,
}

impl Cleaned {
    pub fn print(&self, dry: bool) {
        let verb = if dry { "would remove" } else { "removed" };
        let files: usize = self.removed.iter().map(|(_, n)| n).sum();
        println!(
            "{verb} {files} file(s) of {} ended run(s)",
            self.removed.len()
        );
        for (id, n) in &self.removed {
            println!("  {id}: {n} file(s)");
        }
        for (id, live) in &self.kept {
            println!("kept run {id}: {live} live process(es)");
        }
    }
}

/// Remove the shared-memory files of ended runs: run `run`, or every colro
/// run. A run with a live iceoryx2 node (`Node::list`) is kept whole:
/// removing a live run's files corrupts it. `dry`: only say what would go.
pub fn clean(run: Option<&str>, dry: bool) -> Result<Cleaned> {
    let ids = match run {
        Some(r) => {
            msgs::check_run_id(r)?;
            vec![r.to_string()]
        }
        None => runs_in_shm(),
    };
    let mut done = Cleaned::default();
    for id in ids {
        let (alive, _dead) = msgs::nodes_of(&id)?;
        if alive > 0 {
            done.kept.push((id, alive));
            continue;
        }
        let mut files = Vec::new();
        for d in shm_dirs() {
            matching(&d, &msgs::prefix(&id), &mut files);
        }
        let mut n = 0;
        for f in &files {
            if dry || fs::remove_file(f).is_ok() {
                n += 1;
            }
        }
        if n > 0 || run.is_some() {
            done.removed.push((id, n));
        }
    }
    Ok(done)
}

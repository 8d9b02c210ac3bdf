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

fn remove_matching(dir: &Path, prefix: &str, removed: &mut usize) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if path.is_dir() {
            remove_matching(&path, prefix, removed);
        } else if name.starts_with(prefix) && fs::remove_file(&path).is_ok() {
            *removed += 1;
        }
    }
}

/// Remove the shared-memory files of run `run` (or of every colro run).
pub fn clean(run: Option<&str>) -> Result<usize> {
    let prefix = match run {
        Some(r) => {
            msgs::check_run_id(r)?;
            msgs::prefix(r)
        }
        None => "colro_".to_string(),
    };
    let mut removed = 0;
    for d in shm_dirs() {
        remove_matching(&d, &prefix, &mut removed);
    }
    Ok(removed)
}

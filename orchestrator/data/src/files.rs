//! Run-directory files: reading traces back (with file:line errors), the
//! study tables (CSV through serde row structs), and removing a run's
//! iceoryx2 shared-memory files.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use colro_core::trace::TimingRecord;
use serde::de::DeserializeOwned;
use serde::{Serialize, Serializer};

/// Read a JSON Lines file; an unparsable or truncated line is an error that
/// names the file and the line. Only a regular file is read (a FIFO or a
/// device in its place would block or never end: #30 F11).
pub fn read_jsonl<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    Ok(read_jsonl_lines(path)?
        .into_iter()
        .map(|(_, r)| r)
        .collect())
}

/// [`read_jsonl`], each record with its line number (from 1).
pub fn read_jsonl_lines<T: DeserializeOwned>(path: &Path) -> Result<Vec<(usize, T)>> {
    let meta = fs::metadata(path).with_context(|| format!("reading {}", path.display()))?;
    if !meta.is_file() {
        bail!("{}: not a regular file", path.display());
    }
    let text = fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let rec = serde_json::from_str(line)
            .with_context(|| format!("{}:{}: not a valid trace record", path.display(), i + 1))?;
        out.push((i + 1, rec));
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

/// An agent's trace, `agent-<i>.jsonl`, read back ([`read_jsonl`]): its
/// steps must rise strictly (a restarted agent's may skip) and stay below
/// the run's `steps`; a duplicated, out-of-order or out-of-range step is an
/// error naming the file and the line (read on, it would change the
/// numbers without a word).
pub fn read_trace(path: &Path, steps: u64) -> Result<Vec<colro_core::trace::AgentRecord>> {
    let recs: Vec<(usize, colro_core::trace::AgentRecord)> = read_jsonl_lines(path)?;
    check_steps(path, recs.iter().map(|(l, r)| (*l, r.k)), steps, false)?;
    Ok(recs.into_iter().map(|(_, r)| r).collect())
}

/// `truth.jsonl` read back: one record per step from 0, in order, below
/// the run's `steps` ([`read_trace`]'s errors).
pub fn read_truth(path: &Path, steps: u64) -> Result<Vec<colro_core::trace::TruthRecord>> {
    let recs: Vec<(usize, colro_core::trace::TruthRecord)> = read_jsonl_lines(path)?;
    check_steps(path, recs.iter().map(|(l, r)| (*l, r.k)), steps, true)?;
    Ok(recs.into_iter().map(|(_, r)| r).collect())
}

/// Steps (with their lines) rising strictly, each below `steps`; with
/// `every`, each the one after the last, from 0.
fn check_steps(
    path: &Path,
    ks: impl Iterator<Item = (usize, u64)>,
    steps: u64,
    every: bool,
) -> Result<()> {
    let mut last: Option<u64> = None;
    for (line, k) in ks {
        let at = format!("{}:{line}", path.display());
        if k >= steps {
            bail!(
                "{at}: step {k} is beyond the run's {steps} steps (0 to {})",
                steps.saturating_sub(1)
            );
        }
        let want = last.map_or(0, |l| l + 1);
        match last {
            Some(l) if k <= l => bail!("{at}: step {k} after step {l}: duplicated or out of order"),
            _ if every && k != want => bail!("{at}: step {k} where step {want} belongs"),
            _ => {}
        }
        last = Some(k);
    }
    Ok(())
}

/// An agent's timing file, `agent-<i>.timing.jsonl`, read back; a line
/// without `planner_ns` (not an agent's) is an error naming the line.
pub fn read_timing(path: &Path) -> Result<Vec<TimingRecord>> {
    let recs: Vec<TimingRecord> = read_jsonl(path)?;
    if let Some(i) = recs.iter().position(|t| t.planner_ns.is_none()) {
        bail!(
            "{}: the line of k = {} has no planner_ns (not an agent's timing file?)",
            path.display(),
            recs[i].k
        );
    }
    Ok(recs)
}

/// Planner wall times (µs) of one agent, from `agent-<i>.timing.jsonl`.
pub fn read_timing_us(path: &Path) -> Result<Vec<f64>> {
    Ok(read_timing(path)?.iter().map(planner_us).collect())
}

/// A record's planner wall time, µs (0 for a record without one, which
/// [`read_timing`] does not return).
pub fn planner_us(t: &TimingRecord) -> f64 {
    t.planner_ns.unwrap_or(0) as f64 / 1e3
}

/// `rows` as a CSV table, the header from the row struct's field names (a
/// table without rows has no header either).
pub fn csv_text<T: Serialize>(rows: &[T]) -> Result<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    Ok(String::from_utf8(w.into_inner()?)?)
}

/// Write `rows` as a CSV table ([`csv_text`]) into `path`.
pub fn write_csv<T: Serialize>(path: &Path, rows: &[T]) -> Result<()> {
    let text = csv_text(rows).with_context(|| format!("writing {}", path.display()))?;
    fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// Read a CSV table into row structs, the columns by name (a column the
/// file lacks takes the field's `#[serde(default)]`, one it has extra is
/// ignored). An error names the file, the line, the column and the cell.
pub fn read_csv<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    let meta = fs::metadata(path).with_context(|| format!("reading {}", path.display()))?;
    if !meta.is_file() {
        bail!("{}: not a regular file", path.display());
    }
    let bytes = fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    // Every row is written whole with its newline: a file that ends inside
    // a row was cut, and its last number may have lost digits.
    if !bytes.is_empty() && !bytes.ends_with(b"\n") {
        let line = bytes.iter().filter(|&&c| c == b'\n').count() + 1;
        bail!(
            "{}:{line}: the last row is cut short (no newline after it)",
            path.display()
        );
    }
    let mut r = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(bytes.as_slice());
    let header = r
        .headers()
        .with_context(|| format!("reading {}", path.display()))?
        .clone();
    let mut out = Vec::new();
    for rec in r.records() {
        let rec = rec.map_err(|e| csv_error(path, &e))?;
        let line = rec.position().map_or(0, |p| p.line());
        let row = rec.deserialize(Some(&header)).map_err(|e| match e.kind() {
            csv::ErrorKind::Deserialize { err, .. } => {
                let at = format!("{}:{line}", path.display());
                match err.field().map(|i| i as usize) {
                    Some(i) => anyhow!(
                        "{at}: `{}` = `{}`: {}",
                        header.get(i).unwrap_or("?"),
                        rec.get(i).unwrap_or(""),
                        err.kind()
                    ),
                    None => anyhow!("{at}: {}", err.kind()),
                }
            }
            _ => csv_error(path, &e),
        })?;
        out.push(row);
    }
    Ok(out)
}

/// A CSV error that is not a cell's: a short line, bad UTF-8, I/O.
fn csv_error(path: &Path, e: &csv::Error) -> anyhow::Error {
    match (e.kind(), e.position()) {
        (
            csv::ErrorKind::UnequalLengths {
                expected_len, len, ..
            },
            Some(p),
        ) => anyhow!(
            "{}:{}: {len} fields, the header has {expected_len}",
            path.display(),
            p.line()
        ),
        (_, Some(p)) => anyhow!("{}:{}: {e}", path.display(), p.line()),
        (_, None) => anyhow!("{}: {e}", path.display()),
    }
}

/// A float cell as `Display` writes it (`1`, `0.0000001`), as the study
/// tables always had them; the csv crate's own (ryu) would write `1.0` and
/// `1e-7`. Both read back to the same bits.
pub fn float<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(x)
}

/// [`float`] for an optional cell: `None` is an empty cell.
pub fn opt_float<S: Serializer>(x: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match x {
        Some(x) => s.collect_str(x),
        None => s.serialize_none(),
    }
}

/// Directories where iceoryx2 keeps a run's files on Linux: the segments
/// in /dev/shm, the rest below it too (`msgs::root`); /tmp/iceoryx2 held
/// the rest before, and may still hold an older build's.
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
    /// Empty iceoryx2 node directories removed (`node_dirs`).
    pub node_dirs: usize,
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
        if self.node_dirs > 0 {
            println!("{verb} {} empty node directory(ies)", self.node_dirs);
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
        // The directories of the run's nodes, now empty.
        let mut dirs: Vec<&Path> = files
            .iter()
            .filter_map(|f| f.parent())
            .filter(|d| is_node_dir(d))
            .collect();
        dirs.sort();
        dirs.dedup();
        done.node_dirs += if dry {
            // Those whose every entry is one of the run's files.
            dirs.into_iter()
                .filter(|d| {
                    fs::read_dir(d).is_ok_and(|r| r.flatten().all(|e| files.contains(&e.path())))
                })
                .count()
        } else {
            dirs.into_iter().filter(|d| remove_empty(d, false)).count()
        };
    }
    // What earlier builds left: only in colro's own root, and only dirs
    // empty for a minute (a node being created fills its directory at
    // once; nobody else's iceoryx2 directory is ever touched).
    if run.is_none()
        && let Some(root) = msgs::root()
    {
        done.node_dirs += node_dirs(Path::new(&root), Duration::from_secs(60))
            .iter()
            .filter(|d| remove_empty(d, dry))
            .count();
    }
    Ok(done)
}

/// `<root>/nodes/<node id>`: where iceoryx2 keeps one node's files (its
/// details, a tag per port), each named with the node's run prefix. Once a
/// run's files are removed its nodes' directories are empty, and at
/// thousands (each a killed process's) they slowed every node listing,
/// hence every start-up: 20,000 made a 3-step run take 1.7 s, not 0.08 s.
fn is_node_dir(d: &Path) -> bool {
    d.parent()
        .and_then(|p| p.file_name())
        .is_some_and(|n| n == "nodes")
        && d.file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

/// The empty node directories below `root` last changed at least `age` ago.
fn node_dirs(root: &Path, age: Duration) -> Vec<PathBuf> {
    let Ok(entries) = fs::read_dir(root.join("nodes")) else {
        return Vec::new();
    };
    let now = std::time::SystemTime::now();
    entries
        .flatten()
        .map(|e| e.path())
        .filter(|d| is_node_dir(d))
        .filter(|d| {
            let old = fs::metadata(d)
                .and_then(|m| m.modified())
                .is_ok_and(|t| now.duration_since(t).is_ok_and(|a| a >= age));
            old && fs::read_dir(d).is_ok_and(|mut r| r.next().is_none())
        })
        .collect()
}

/// Remove `d` if it is empty (`remove_dir` refuses otherwise, so a node
/// that is alive after all keeps its directory); dry: whether it is empty.
fn remove_empty(d: &Path, dry: bool) -> bool {
    if dry {
        fs::read_dir(d).is_ok_and(|mut r| r.next().is_none())
    } else {
        fs::remove_dir(d).is_ok()
    }
}

/// Read and validate a launch file with `--set` overrides (`sets`).
pub fn resolve(launch: &Path, sets: &[String]) -> Result<colro_core::settings::Settings> {
    let text =
        std::fs::read_to_string(launch).map_err(|e| colro_core::config::ConfigError::Parse {
            file: launch.display().to_string(),
            message: format!("cannot read: {e}"),
        })?;
    let file = launch.display().to_string();
    let settings = colro_core::settings::parse(&file, &text, sets)?;
    msgs::open::check_built(&file, &text, sets, &settings)?;
    Ok(settings)
}

/// A directory that holds no run (no `launch.toml`, which every run
/// writes first), as a usage error says it.
pub fn not_a_run(dir: &Path) -> String {
    format!(
        "{}: not a run directory (it has no launch.toml; `colro run --out DIR` makes one)",
        dir.display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A truth record of step k, as target-sim writes it (one target).
    fn truth_line(k: u64) -> String {
        format!("{{\"k\":{k},\"targets\":[{{\"id\":0,\"state\":[0,0,0,0,0,0]}}]}}\n")
    }

    #[test]
    fn steps_duplicated_out_of_order_or_beyond_the_run_are_refused_by_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("truth.jsonl");
        let write = |ks: &[u64]| {
            fs::write(&p, ks.iter().map(|&k| truth_line(k)).collect::<String>()).unwrap()
        };
        write(&[0, 1, 2]);
        assert_eq!(read_truth(&p, 3).unwrap().len(), 3);
        // (steps, the run's steps, what the error says)
        let cases: [(&[u64], u64, &str); 4] = [
            (
                &[0, 1, 1, 2],
                150,
                ":3: step 1 after step 1: duplicated or out of order",
            ),
            (&[0, 2], 150, ":2: step 2 where step 1 belongs"),
            (
                &[0, 1, 18446744073709551615],
                150,
                ":3: step 18446744073709551615 is beyond",
            ),
            (&[0, 1, 2], 2, ":3: step 2 is beyond the run's 2 steps"),
        ];
        for (ks, steps, says) in cases {
            write(ks);
            let e = format!("{:#}", read_truth(&p, steps).unwrap_err());
            assert!(e.contains(says) && e.contains("truth.jsonl"), "{ks:?}: {e}");
        }
        // An agent's trace may skip steps (a restart), never repeat one.
        assert!(check_steps(&p, [(1, 0), (2, 5)].into_iter(), 10, false).is_ok());
        assert!(check_steps(&p, [(1, 5), (2, 5)].into_iter(), 10, false).is_err());
    }

    #[test]
    fn a_study_table_cut_inside_a_row_is_refused_naming_the_line() {
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct Row {
            seed: u64,
            sent: u64,
        }
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("runs.csv");
        fs::write(&p, "seed,sent\n1,144\n2,144\n").unwrap();
        assert_eq!(read_csv::<Row>(&p).unwrap().len(), 2);
        // `truncate -s -2`: the last row's 144 became 14, its newline gone.
        fs::write(&p, "seed,sent\n1,144\n2,14").unwrap();
        let e = format!("{:#}", read_csv::<Row>(&p).unwrap_err());
        assert!(e.contains("runs.csv:3: the last row is cut short"), "{e}");
    }

    #[test]
    fn a_fifo_in_place_of_a_trace_is_refused_not_read() {
        // Reading a FIFO would block for ever.
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("agent-0.jsonl");
        let c = std::ffi::CString::new(p.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path; mkfifo only creates the node.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let e = format!("{:#}", read_jsonl::<serde_json::Value>(&p).unwrap_err());
        assert!(e.contains("not a regular file"), "{e}");
    }

    /// Only node directories (numeric names below `nodes/`) that are empty
    /// and unchanged for the given age are swept: not a fresh one (a node
    /// being created), not one with a file, not another name.
    #[test]
    fn the_sweep_takes_only_old_empty_node_directories() {
        let root = tempfile::tempdir().unwrap();
        let nodes = root.path().join("nodes");
        let old = std::time::SystemTime::now() - Duration::from_secs(120);
        let make = |name: &str, file: bool, aged: bool| {
            let d = nodes.join(name);
            fs::create_dir_all(&d).unwrap();
            if file {
                fs::write(d.join("colro_x_node.details"), "").unwrap();
            }
            if aged {
                fs::File::open(&d).unwrap().set_modified(old).unwrap();
            }
            d
        };
        let swept = make("1234", false, true);
        make("5678", false, false);
        make("9012", true, true);
        make("not-a-node", false, true);
        assert_eq!(
            node_dirs(root.path(), Duration::from_secs(60)),
            std::slice::from_ref(&swept)
        );
        assert!(remove_empty(&swept, true) && swept.exists(), "dry keeps it");
        assert!(remove_empty(&swept, false) && !swept.exists());
        assert!(
            !remove_empty(&nodes.join("9012"), false),
            "a node with a file stays"
        );
        assert!(!is_node_dir(root.path()) && !is_node_dir(&nodes));
    }

    #[test]
    fn an_agents_timing_file_needs_planner_ns_on_every_line() {
        let dir = std::env::temp_dir().join(format!("colro-files-timing-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("agent-0.timing.jsonl");
        fs::write(
            &path,
            "{\"k\":0,\"planner_ns\":1500}\n{\"k\":1,\"planner_ns\":250}\n",
        )
        .unwrap();
        // 1500 ns = 1.5 µs, 250 ns = 0.25 µs.
        assert_eq!(read_timing_us(&path).unwrap(), [1.5, 0.25]);
        // target-sim's lines (start_us) are not an agent's.
        fs::write(
            &path,
            "{\"k\":0,\"planner_ns\":1500}\n{\"k\":1,\"start_us\":7}\n",
        )
        .unwrap();
        let e = format!("{:#}", read_timing_us(&path).unwrap_err());
        assert!(
            e.contains("agent-0.timing.jsonl: the line of k = 1 has no planner_ns"),
            "{e}"
        );
        let _ = fs::remove_dir_all(&dir);
    }
}

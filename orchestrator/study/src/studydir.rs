//! A study's directory (docs/cluster.md, "A study's directory"): one study
//! at a time, nothing of it lost when it is cut short, and nothing of
//! another study or run overwritten unasked.
//!
//! * A study holds `OUT/.colro.lock` as a run does ([`rundir::lock`]).
//! * Each job's result is appended to `OUT/jobs.jsonl` as the job ends and
//!   synced to disk before the next is recorded; the first line names the
//!   study (its kind, its job count and what decides its runs). The
//!   study's files are written from the journal's results when every job
//!   is in, and the journal is then removed.
//! * `--resume` reads the journal of an interrupted study, checks it is the
//!   same study (naming the field that differs), and runs only the jobs
//!   it lacks; the files are those an uninterrupted study writes.
//! * A directory that holds another study, an interrupted one or a run is
//!   refused unless `--force`, which removes exactly the files a study or
//!   a run writes (by name) and the figures `colro plot` drew there.

use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use std::sync::atomic::{AtomicUsize, Ordering};

use colro_core::settings::Settings;

use crate::progress;
use colro_data::rundir::{self, Claim};
use colro_run::batch::{self, Outcome};

pub const JOURNAL: &str = "jobs.jsonl";

/// The journal's layout; a journal of another version is refused.
const VERSION: u32 = 1;

/// Why a study may not start in its directory: bad input, exit 2, nothing
/// started, nothing removed.
#[derive(Debug, thiserror::Error)]
pub enum StudyDirError {
    #[error(
        "{dir}: holds a study ({names}); add --force to replace it (only a study's own files are removed), or choose another --out"
    )]
    Earlier { dir: String, names: String },
    #[error(
        "{dir}: holds a run ({names}); add --force to replace it (only a run's own files are removed), or choose another --out"
    )]
    Run { dir: String, names: String },
    #[error(
        "{dir}: holds an interrupted {kind} ({done} of {jobs} jobs done, {dir}/{JOURNAL}); add --resume to finish it, --force to start over, or choose another --out"
    )]
    Interrupted {
        dir: String,
        kind: String,
        done: usize,
        jobs: u64,
    },
    #[error("{dir}: --resume: {what}; --force starts this study over, or choose another --out")]
    NotResumable { dir: String, what: String },
    #[error("{path}: line {line}: {reason}")]
    Journal {
        path: String,
        line: usize,
        reason: String,
    },
}

/// `--force` and `--resume`, as every study command takes them.
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct StartArgs {
    /// Replace what OUT holds from another study or a run: only the files
    /// a study or a run writes are removed, by name.
    #[arg(long, conflicts_with = "resume")]
    pub force: bool,
    /// Finish the study interrupted in OUT: check it is this study, run
    /// only the jobs its journal (OUT/jobs.jsonl) lacks, and write the
    /// files the whole study would have.
    #[arg(long)]
    pub resume: bool,
}

impl StartArgs {
    pub fn start(self) -> Start {
        Start::of(self.force, self.resume)
    }
}

/// How a study meets what its directory already holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// Refuse anything a study or a run left.
    Fresh,
    /// Remove what a study or a run left, then start afresh.
    Force,
    /// Finish the interrupted study the journal holds.
    Resume,
}

impl Start {
    pub fn of(force: bool, resume: bool) -> Start {
        match (force, resume) {
            (_, true) => Start::Resume,
            (true, false) => Start::Force,
            (false, false) => Start::Fresh,
        }
    }
}

/// Whether `name` (directly in a study directory) is a file some study
/// writes: the Monte Carlo, sweep, loss sweep and shard tables, their
/// summaries and figures, and the journal.
pub fn is_study_file(name: &str) -> bool {
    matches!(
        name,
        "runs.csv"
            | "steps.csv"
            | "summary.json"
            | "launch.toml"
            | "sweep.csv"
            | "sweep.json"
            | "pareto.png"
            | "loss.csv"
            | "loss.json"
            | "loss.png"
            | "shard.json"
            | "shard-runs.csv"
            | "shard-steps.csv"
            | JOURNAL
    )
}

/// Whether `name` (in `OUT/figures`) is one `colro plot` draws for a study.
fn is_study_figure(name: &str) -> bool {
    matches!(
        name,
        "mc-error.png" | "mc-error-time.png" | "pareto.png" | "loss.png"
    )
}

/// A file only a run writes (a study writes `summary.json` and
/// `launch.toml` too).
fn is_run_only_file(name: &str) -> bool {
    rundir::is_run_file(name) && !matches!(name, "summary.json" | "launch.toml")
}

#[derive(Debug, Serialize, Deserialize)]
struct Header {
    colro_study: String,
    version: u32,
    jobs: u64,
    identity: Value,
}

#[derive(Debug, Serialize, Deserialize)]
struct Entry {
    job: u64,
    result: Value,
}

/// A study's claim on its directory and its journal. Dropped without
/// [`Study::finish`] (an error, a signal), it leaves the journal for
/// `--resume`.
#[derive(Debug)]
pub struct Study {
    _claim: Claim,
    path: PathBuf,
    journal: Mutex<File>,
    /// The results the journal held when the study started (`--resume`).
    done: Vec<Option<Value>>,
    error: Mutex<Option<anyhow::Error>>,
}

/// Claim `out` for a study of `kind` with `jobs` jobs, decided by its
/// arguments `args` (shard.json's) and `shard` ([`identity`]). See the
/// module's doc for what each [`Start`] does.
pub fn open<A: Serialize>(
    out: &Path,
    kind: &str,
    args: &A,
    shard: Option<crate::share::Shard>,
    jobs: u64,
    start: Start,
) -> Result<Study> {
    let identity = identity(args, shard)?;
    let dir = out.display().to_string();
    let claim = rundir::lock(out)?;
    let path = out.join(JOURNAL);
    // A journal without a whole first line was cut before its study began.
    // Not a regular file: read() refuses it by name.
    let journaled = match fs::symlink_metadata(&path) {
        Ok(m) if !m.is_file() => true,
        Ok(_) => fs::read(&path)
            .with_context(|| format!("reading {}", path.display()))?
            .contains(&b'\n'),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => false,
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let mut study_files = Vec::new();
    let mut run_files = Vec::new();
    for e in fs::read_dir(out)
        .with_context(|| format!("reading {dir}"))?
        .flatten()
    {
        let name = e.file_name().to_string_lossy().into_owned();
        if (!e.path().is_file() && name != JOURNAL) || (name == JOURNAL && !journaled) {
            continue;
        }
        if is_study_file(&name) {
            study_files.push(name);
        } else if is_run_only_file(&name) {
            run_files.push(name);
        }
    }
    study_files.sort();
    run_files.sort();
    let figures = out.join("figures");
    let old_figures: Vec<PathBuf> = match fs::read_dir(&figures) {
        Ok(rd) => rd
            .flatten()
            .filter(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                (is_study_figure(&n) || rundir::is_figure_file(&n)) && e.path().is_file()
            })
            .map(|e| e.path())
            .collect(),
        Err(_) => Vec::new(),
    };
    let mut done = vec![None; jobs as usize];
    match start {
        Start::Fresh => {
            if journaled {
                let (h, entries) = read(&path, None, false)?;
                return Err(StudyDirError::Interrupted {
                    dir,
                    kind: h.colro_study,
                    done: entries.len(),
                    jobs: h.jobs,
                }
                .into());
            }
            if !run_files.is_empty() {
                return Err(StudyDirError::Run {
                    dir,
                    names: names(&run_files),
                }
                .into());
            }
            if !study_files.is_empty() || !old_figures.is_empty() {
                let n = if study_files.is_empty() {
                    "figures/".to_string()
                } else {
                    names(&study_files)
                };
                return Err(StudyDirError::Earlier { dir, names: n }.into());
            }
        }
        Start::Force => {
            for name in study_files.iter().chain(&run_files) {
                let p = out.join(name);
                fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
            }
            for p in &old_figures {
                fs::remove_file(p).with_context(|| format!("removing {}", p.display()))?;
            }
            let _ = fs::remove_dir(&figures);
        }
        Start::Resume => {
            if journaled {
                let (h, entries) = read(&path, Some(kind), true)?;
                if h.jobs != jobs {
                    return Err(StudyDirError::NotResumable {
                        dir,
                        what: format!("the interrupted study has {} jobs, this one {jobs}", h.jobs),
                    }
                    .into());
                }
                if let Some(d) = differs(&as_today(h.identity), &identity) {
                    return Err(StudyDirError::NotResumable {
                        dir,
                        what: format!(
                            "another study was interrupted here: {} was {} and is now {}",
                            d.field, d.was, d.now
                        ),
                    }
                    .into());
                }
                for (line, e) in entries {
                    let slot =
                        done.get_mut(e.job as usize)
                            .ok_or_else(|| StudyDirError::Journal {
                                path: path.display().to_string(),
                                line,
                                reason: format!("job {} of a study of {jobs}", e.job),
                            })?;
                    if slot.is_some() {
                        return Err(StudyDirError::Journal {
                            path: path.display().to_string(),
                            line,
                            reason: format!("job {} twice", e.job),
                        }
                        .into());
                    }
                    *slot = Some(e.result);
                }
            } else if !study_files.is_empty() || !run_files.is_empty() {
                return Err(StudyDirError::NotResumable {
                    dir,
                    what: format!(
                        "no interrupted study here ({} but no {JOURNAL}: a finished study or a run)",
                        names(&study_files.iter().chain(&run_files).cloned().collect::<Vec<_>>())
                    ),
                }
                .into());
            }
        }
    }
    let journal = if journaled && start == Start::Resume {
        OpenOptions::new()
            .append(true)
            .open(&path)
            .with_context(|| format!("opening {}", path.display()))?
    } else {
        let mut f = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        let header = Header {
            colro_study: kind.into(),
            version: VERSION,
            jobs,
            identity,
        };
        writeln!(f, "{}", serde_json::to_string(&header)?)
            .and_then(|()| f.sync_data())
            .with_context(|| format!("writing {}", path.display()))?;
        f
    };
    Ok(Study {
        _claim: claim,
        path,
        journal: Mutex::new(journal),
        done,
        error: Mutex::new(None),
    })
}

fn names(v: &[String]) -> String {
    let mut s = v.iter().take(4).cloned().collect::<Vec<_>>().join(", ");
    if v.len() > 4 {
        s.push_str(&format!(", … {} files", v.len()));
    }
    s
}

/// The first field (a dotted path) where two studies' identities differ,
/// with its two values (shortened to 80 characters).
#[derive(Debug, PartialEq, Eq)]
pub struct Difference {
    pub field: String,
    pub was: String,
    pub now: String,
}

/// The first field where `was` and `now` differ, in key order.
pub fn differs(was: &Value, now: &Value) -> Option<Difference> {
    fn walk(at: &str, a: &Value, b: &Value) -> Option<Difference> {
        match (a, b) {
            (Value::Object(x), Value::Object(y)) => {
                let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
                keys.sort();
                keys.dedup();
                keys.into_iter().find_map(|k| {
                    let here = if at.is_empty() {
                        k.clone()
                    } else {
                        format!("{at}.{k}")
                    };
                    walk(
                        &here,
                        x.get(k).unwrap_or(&Value::Null),
                        y.get(k).unwrap_or(&Value::Null),
                    )
                })
            }
            _ if a == b => None,
            _ => Some(Difference {
                field: at.to_string(),
                was: short(a),
                now: short(b),
            }),
        }
    }
    fn short(v: &Value) -> String {
        let s = v.to_string();
        if s.chars().count() > 80 {
            format!("{}…", s.chars().take(80).collect::<String>())
        } else {
            s
        }
    }
    walk("", was, now)
}

/// The journal's header and its whole entries (with their line numbers),
/// checked to be a `kind` study's if given. A last line cut short (the
/// study was killed while writing it) is cut off the file if `truncate`;
/// any other line that does not read is an error naming it.
fn read(path: &Path, kind: Option<&str>, truncate: bool) -> Result<(Header, Vec<(usize, Entry)>)> {
    let meta = fs::symlink_metadata(path).with_context(|| format!("reading {}", path.display()))?;
    let bad = |line: usize, reason: String| StudyDirError::Journal {
        path: path.display().to_string(),
        line,
        reason,
    };
    if !meta.is_file() {
        return Err(bad(0, "not a regular file".into()).into());
    }
    let mut f = File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let mut text = Vec::new();
    f.read_to_end(&mut text)
        .with_context(|| format!("reading {}", path.display()))?;
    let whole = text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    if whole < text.len() && truncate {
        let f = OpenOptions::new()
            .write(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        f.set_len(whole as u64)
            .and_then(|()| f.sync_data())
            .with_context(|| format!("cutting the partial last line of {}", path.display()))?;
    }
    let text =
        std::str::from_utf8(&text[..whole]).map_err(|e| bad(0, format!("not UTF-8: {e}")))?;
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    let Some((_, first)) = lines.next() else {
        return Err(bad(
            1,
            "no header line (the study was cut before it began)".into(),
        )
        .into());
    };
    let h: Header =
        serde_json::from_str(first).map_err(|e| bad(1, format!("not a study's header: {e}")))?;
    if h.version != VERSION {
        return Err(bad(
            1,
            format!(
                "journal version {} (this colro writes {VERSION})",
                h.version
            ),
        )
        .into());
    }
    if let Some(kind) = kind.filter(|k| *k != h.colro_study) {
        return Err(bad(
            1,
            format!("a {} study's journal, not a {kind}'s", h.colro_study),
        )
        .into());
    }
    let mut entries = Vec::new();
    for (n, l) in lines {
        let e: Entry =
            serde_json::from_str(l).map_err(|e| bad(n, format!("not a job's result: {e}")))?;
        entries.push((n, e));
    }
    Ok((h, entries))
}

impl Study {
    /// The results of the jobs done before this start (`--resume`), by
    /// job index.
    pub fn done(&self) -> &[Option<Value>] {
        &self.done
    }

    /// Append job `job`'s result and sync it. A failure (a full disk) is
    /// kept for [`Study::check`], which returns it; the jobs recorded
    /// before it stay readable.
    pub fn record(&self, job: usize, result: Result<Value>) {
        let result = match result {
            Ok(v) => v,
            Err(e) => return self.fail(e.context(format!("job {job}'s result"))),
        };
        let line = match serde_json::to_string(&Entry {
            job: job as u64,
            result,
        }) {
            Ok(l) => l + "\n",
            Err(e) => return self.fail(e.into()),
        };
        let mut f = self.journal.lock().expect("no panics while holding");
        if self
            .error
            .lock()
            .expect("no panics while holding")
            .is_some()
        {
            return;
        }
        let pos = f.seek(SeekFrom::End(0));
        if let Err(e) = f.write_all(line.as_bytes()).and_then(|()| f.sync_data()) {
            // Leave whole lines only: cut what part of this one got out.
            if let Ok(p) = pos {
                let _ = f.set_len(p);
            }
            drop(f);
            self.fail(anyhow::Error::new(e).context(format!("writing {}", self.path.display())));
        }
    }

    fn fail(&self, e: anyhow::Error) {
        let mut slot = self.error.lock().expect("no panics while holding");
        if slot.is_none() {
            *slot = Some(e);
        }
    }

    /// The first failure to record a result, if any.
    pub fn check(&self) -> Result<()> {
        match self.error.lock().expect("no panics while holding").take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Every job is in and the study's files are written: remove the
    /// journal and release the directory.
    pub fn finish(self) -> Result<()> {
        self.check()?;
        fs::remove_file(&self.path).with_context(|| format!("removing {}", self.path.display()))
    }
}

/// A journal's identity with its resolved launch file (`settings`) as
/// this colro writes it: a study interrupted before a launch key moved
/// ([`colro_core::config::MOVED_KEYS`]) is the same study, and resumes.
/// Settings that do not parse are left as they are (and then differ).
fn as_today(mut identity: Value) -> Value {
    if let Some(text) = identity.get("settings").and_then(Value::as_str)
        && let Ok(s) = colro_core::settings::parse_saved("the journal's settings", text)
    {
        identity["settings"] = Value::String(s.to_toml());
    }
    identity
}

/// What a journal's study must equal to be resumed by this one: every
/// field of the study's arguments `args` (those of shard.json) but the
/// launch file's path (its content is their `settings`), and the shard.
pub fn identity<T: Serialize>(args: &T, shard: Option<crate::share::Shard>) -> Result<Value> {
    let mut v = serde_json::to_value(args)?;
    if let Some(o) = v.as_object_mut() {
        o.remove("launch");
        o.insert("shard".into(), serde_json::to_value(shard)?);
    }
    Ok(v)
}

/// A job's result as the journal holds it.
pub trait Journaled: Sized {
    fn to_journal(&self) -> Result<Value>;
    fn from_journal(v: &Value) -> Result<Self>;
}

/// A result that is one row of its study's table: journaled as that row's
/// CSV line ([`csv_line`]).
pub trait TableRow: Serialize + DeserializeOwned {}

impl<T: TableRow> Journaled for T {
    fn to_journal(&self) -> Result<Value> {
        Ok(Value::String(csv_line(self)?))
    }
    fn from_journal(v: &Value) -> Result<T> {
        from_csv_line(v.as_str().ok_or_else(|| anyhow::anyhow!("not a line"))?)
    }
}

/// Run the jobs `study` lacks on `threads` workers, each reduced by
/// `reduce(job index, outcome)` and recorded as it ends; the results of
/// every job in job order, the journal's and the new ones alike. Progress:
/// the bar on a terminal, else [`progress_line`] unless `quiet`.
pub fn run_jobs<R: Journaled + Send>(
    study: &Study,
    what: &str,
    jobs: &[Settings],
    threads: usize,
    quiet: bool,
    reduce: &(dyn Fn(usize, &Outcome) -> R + Sync),
) -> Result<Vec<R>> {
    let total = jobs.len();
    let mut results: Vec<Option<R>> = Vec::with_capacity(total);
    for (i, v) in study.done().iter().enumerate() {
        results.push(match v {
            Some(v) => Some(R::from_journal(v).with_context(|| {
                format!(
                    "{}: job {i}: not a {what} job's result",
                    study.path.display()
                )
            })?),
            None => None,
        });
    }
    let missing: Vec<usize> = (0..total).filter(|&i| results[i].is_none()).collect();
    let settings: Vec<Settings> = missing.iter().map(|&i| jobs[i].clone()).collect();
    let done = AtomicUsize::new(total - missing.len());
    let bar = progress::bar(total as u64, what);
    bar.set_position(done.load(Ordering::Relaxed) as u64);
    let lines = !quiet && bar.is_hidden();
    let fresh: Mutex<Vec<Option<R>>> = Mutex::new((0..missing.len()).map(|_| None).collect());
    say_resume_on_interrupt(&study.path);
    batch::run_all(&settings, threads, &|j, o| {
        let i = missing[j];
        let r = reduce(i, o);
        study.record(i, r.to_journal());
        fresh.lock().expect("no panics while holding")[j] = Some(r);
        let d = done.fetch_add(1, Ordering::Relaxed) + 1;
        bar.set_position(d as u64);
        if lines && let Some(l) = progress_line(what, d, total) {
            eprintln!("{l}");
        }
    });
    bar.finish_and_clear();
    study.check()?;
    for (j, r) in fresh
        .into_inner()
        .expect("no panics while holding")
        .into_iter()
        .enumerate()
    {
        results[missing[j]] = r;
    }
    Ok(results
        .into_iter()
        .map(|r| r.expect("every job ran"))
        .collect())
}

/// On SIGINT or SIGTERM while jobs run: say that the jobs done are kept
/// and how to finish the study, and end with the interrupted code (every
/// job ended is already journaled; the one cut short runs again on
/// resume). A study runs in process: no child to end, and the only
/// handler of the process (ctrlc allows one).
fn say_resume_on_interrupt(journal: &Path) {
    let journal = journal.to_path_buf();
    let _ = ctrlc::set_handler(move || {
        eprintln!(
            "colro: interrupted; the jobs done are kept in {}: the same command with \
             --resume finishes the study",
            journal.display()
        );
        std::process::exit(i32::from(colro_data::EXIT_INTERRUPTED));
    });
}

/// One record as a CSV line without a header (floats as the tables write
/// them, which read back to the same bits).
pub fn csv_line<T: Serialize>(v: &T) -> Result<String> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.serialize(v)?;
    let mut s = String::from_utf8(w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?)?;
    while s.ends_with('\n') || s.ends_with('\r') {
        s.pop();
    }
    Ok(s)
}

/// The record of a [`csv_line`].
pub fn from_csv_line<T: DeserializeOwned>(s: &str) -> Result<T> {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(s.as_bytes());
    match r.deserialize().next() {
        Some(v) => Ok(v?),
        None => anyhow::bail!("an empty record"),
    }
}

/// The progress line a study prints on stderr when it is not a terminal's
/// (the bar's place there): at each twentieth of the jobs and at the last.
pub fn progress_line(what: &str, done: usize, total: usize) -> Option<String> {
    let step = total.div_ceil(20).max(1);
    (done == total || done.is_multiple_of(step))
        .then(|| format!("colro {what}: {done}/{total} jobs done"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_journal_written_before_the_planner_keys_moved_is_the_same_study() {
        // single-3uav's resolved file as this colro writes it, and as one
        // written before [planner.dp] / [planner.pso]: their keys in
        // [planner] (which [planner.dp], then [planner.pso], follow), pso's
        // with the old prefix.
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../launch/single-3uav.toml");
        let text = std::fs::read_to_string(path).unwrap();
        let now = colro_core::settings::parse("single-3uav.toml", &text, &[])
            .unwrap()
            .to_toml();
        let mut old = String::new();
        let mut section = "";
        for line in now.lines() {
            if line.starts_with('[') {
                section = line;
                if line == "[planner.dp]" || line == "[planner.pso]" {
                    continue;
                }
            }
            if section == "[planner.pso]" && line.contains(" = ") {
                old += "pso-";
            }
            old += line;
            old += "\n";
        }
        assert!(old.contains("\npso-particles = ") && old != now);
        let id = |settings: &str| serde_json::json!({ "seeds": 2, "settings": settings });
        assert_eq!(differs(&as_today(id(&old)), &id(&now)), None);
        // Another study still differs, and names what.
        let other = now.replace("seed = 1", "seed = 2");
        let d = differs(&as_today(id(&other)), &id(&now)).unwrap();
        assert_eq!(d.field, "settings");
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("colro-studydir-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_cut_study_resumes_with_its_whole_jobs_and_refuses_another() {
        let d = tmp("resume");
        let id = serde_json::json!({"runs": 3, "settings": "steps = 5"});
        let s = open(&d, "monte-carlo", &id, None, 3, Start::Fresh).unwrap();
        s.record(2, Ok(serde_json::json!("c")));
        s.record(0, Ok(serde_json::json!("a")));
        drop(s);
        // A kill in the middle of job 1's line.
        let mut f = OpenOptions::new()
            .append(true)
            .open(d.join(JOURNAL))
            .unwrap();
        f.write_all(b"{\"job\":1,\"res").unwrap();
        drop(f);
        let e = open(&d, "monte-carlo", &id, None, 3, Start::Fresh).unwrap_err();
        assert!(e.to_string().contains("2 of 3 jobs done"), "{e}");
        let other = serde_json::json!({"runs": 3, "settings": "steps = 6"});
        let e = open(&d, "monte-carlo", &other, None, 3, Start::Resume).unwrap_err();
        assert!(
            e.to_string()
                .contains("settings was \"steps = 5\" and is now \"steps = 6\""),
            "{e}"
        );
        let e = open(&d, "sweep", &id, None, 3, Start::Resume).unwrap_err();
        assert!(
            e.to_string()
                .contains("line 1: a monte-carlo study's journal"),
            "{e}"
        );
        let s = open(&d, "monte-carlo", &id, None, 3, Start::Resume).unwrap();
        let done: Vec<Option<&str>> = s
            .done()
            .iter()
            .map(|v| v.as_ref().and_then(|v| v.as_str()))
            .collect();
        assert_eq!(done, vec![Some("a"), None, Some("c")]);
        s.record(1, Ok(serde_json::json!("b")));
        s.finish().unwrap();
        assert!(!d.join(JOURNAL).exists() && !d.join(rundir::LOCK).exists());
        let _ = fs::remove_dir_all(&d);
    }

    #[test]
    fn force_removes_a_study_and_a_run_by_name_and_nothing_else() {
        let d = tmp("force");
        fs::create_dir_all(d.join("figures")).unwrap();
        for n in [
            "runs.csv",
            "summary.json",
            "agent-0.jsonl",
            "notes.md",
            "figures/mc-error.png",
            "figures/mine.png",
        ] {
            fs::write(d.join(n), "x").unwrap();
        }
        let id = serde_json::json!({});
        let e = open(&d, "sweep", &id, None, 1, Start::Fresh).unwrap_err();
        assert!(e.to_string().contains("holds a run (agent-0.jsonl)"), "{e}");
        let e = open(&d, "sweep", &id, None, 1, Start::Resume).unwrap_err();
        assert!(e.to_string().contains("no interrupted study here"), "{e}");
        assert!(d.join("runs.csv").exists() && d.join("agent-0.jsonl").exists());
        let s = open(&d, "sweep", &id, None, 1, Start::Force).unwrap();
        for n in [
            "runs.csv",
            "summary.json",
            "agent-0.jsonl",
            "figures/mc-error.png",
        ] {
            assert!(!d.join(n).exists(), "{n}");
        }
        assert!(d.join("notes.md").exists() && d.join("figures/mine.png").exists());
        drop(s);
        let _ = fs::remove_dir_all(&d);
    }

    #[test]
    fn records_round_trip_through_csv_lines() {
        #[derive(Debug, PartialEq, Serialize, Deserialize)]
        struct R {
            a: f64,
            b: Option<f64>,
            c: u64,
        }
        let r = R {
            a: 0.1 + 0.2,
            b: None,
            c: u64::MAX,
        };
        let line = csv_line(&r).unwrap();
        assert_eq!(line, "0.30000000000000004,,18446744073709551615");
        assert_eq!(from_csv_line::<R>(&line).unwrap(), r);
    }

    #[test]
    fn the_progress_line_comes_at_each_twentieth() {
        // 40 jobs: every 2nd; 7 jobs: every one (⌈7/20⌉ = 1).
        let at: Vec<usize> = (1..=40)
            .filter(|&d| progress_line("x", d, 40).is_some())
            .collect();
        assert_eq!(at, (1..=20).map(|i| 2 * i).collect::<Vec<_>>());
        assert_eq!(
            (1..=7)
                .filter(|&d| progress_line("x", d, 7).is_some())
                .count(),
            7
        );
        assert_eq!(
            progress_line("sweep", 7, 7).unwrap(),
            "colro sweep: 7/7 jobs done"
        );
    }
}

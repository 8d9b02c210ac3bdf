//! Helpers for the end-to-end tests: build the real binaries once, run
//! `colro` in a fresh directory with a run id of the test's own.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::thread::sleep;
use std::time::{Duration, Instant};

use colro_core::metrics::Summary;
use colro_core::trace::{AgentRecord, TruthRecord};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// The launch file of the fault tests.
const FAULT_LAUNCH: &str = "launch/single-3uav.toml";

/// The directory holding `colro`, `agent` and `target-sim`, built for the
/// profile these tests were built with. `cargo test` builds only the
/// binaries of the package under test (`rogue` and `zrogue`, which the
/// tests find at `CARGO_BIN_EXE_<name>`), and names only those, so the
/// others are built here, once.
pub fn bin_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let exe = std::env::current_exe().expect("test executable");
        // target/<profile>/deps/<test> → target/<profile>
        let dir = exe
            .parent()
            .and_then(Path::parent)
            .expect("target dir")
            .to_path_buf();
        let release = dir.file_name().is_some_and(|n| n == "release");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        // The whole workspace's binaries, with the features of the `cargo
        // test --workspace` that built these tests, so that no dependency
        // is built a second time with other ones. `--examples` (there are
        // none) is what makes cargo resolve features with the
        // dev-dependencies, as a test build does: without it, the features
        // that criterion's tree turns on (regex-automata, zerocopy, …)
        // are off, and a dozen crates are compiled again.
        cmd.args(["build", "--quiet", "--workspace", "--bins", "--examples"]);
        if release {
            cmd.arg("--release");
        }
        // The zenoh tests spawn binaries that carry the transport. The
        // README's test command is `cargo test --workspace --all-features`:
        // the same flag here builds nothing again.
        if cfg!(feature = "zenoh") {
            cmd.arg("--all-features");
        }
        // What cargo set for this test process describes the e2e package
        // (CARGO_MANIFEST_DIR, CARGO_PKG_NAME, …), not the build: ring's
        // build script reruns when those change (`rerun-if-env-changed`),
        // and with them rustls and zenoh's tree would compile again here.
        // The nested cargo gets the environment the outer one had.
        for (key, _) in std::env::vars_os() {
            let k = key.to_string_lossy();
            if k.starts_with("CARGO_PKG_")
                || k.starts_with("CARGO_BIN_EXE_")
                || matches!(
                    &*k,
                    "CARGO_MANIFEST_DIR"
                        | "CARGO_MANIFEST_PATH"
                        | "CARGO_CRATE_NAME"
                        | "CARGO_PRIMARY_PACKAGE"
                        | "CARGO_TARGET_TMPDIR"
                        | "OUT_DIR"
                )
            {
                cmd.env_remove(&key);
            }
        }
        cmd.current_dir(workspace());
        let status = cmd.status().expect("running cargo build");
        assert!(status.success(), "building the binaries failed");
        dir
    })
}

/// The workspace root (for launch/).
pub fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace")
        .to_path_buf()
}

/// A fresh, empty directory for one test's run.
pub fn fresh_dir(name: &str) -> PathBuf {
    static SWEPT: std::sync::Once = std::sync::Once::new();
    SWEPT.call_once(sweep_dead_runs);
    let d = std::env::temp_dir().join(format!("colro-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("creating test dir");
    d
}

/// Remove the test directories of test processes that have ended
/// (`colro-e2e-<pid>-…` with no `/proc/<pid>`): each run leaves its own
/// behind for a look after a failure, until the next run starts.
fn sweep_dead_runs() {
    let Ok(entries) = fs::read_dir(std::env::temp_dir()) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let pid = name
            .strip_prefix("colro-e2e-")
            .and_then(|r| r.split('-').next())
            .and_then(|p| p.parse::<u32>().ok());
        if let Some(pid) = pid
            && pid != std::process::id()
            && !Path::new(&format!("/proc/{pid}")).exists()
        {
            let _ = fs::remove_dir_all(e.path());
        }
    }
}

/// Run `colro` with `args`; it spawns its processes as `colro agent` and
/// `colro target-sim`.
pub fn colro(args: &[&str]) -> Output {
    colro_with(args, false)
}

/// Run `colro` with `args`; with `standalone`, it spawns the separate
/// `agent` and `target-sim` binaries instead (COLRO_BIN_DIR).
pub fn colro_with(args: &[&str], standalone: bool) -> Output {
    let mut cmd = Command::new(bin_dir().join("colro"));
    cmd.args(args)
        .current_dir(workspace())
        .env_remove("COLRO_BIN_DIR");
    if standalone {
        cmd.env("COLRO_BIN_DIR", bin_dir());
    }
    cmd.output().expect("running colro")
}

/// A run id unique to this test process and `name`.
pub fn run_id(name: &str) -> String {
    format!("t{:x}-{name}", std::process::id())
}

/// `colro run LAUNCH` into a fresh directory of the test's own, with its
/// own run id, quiet, plus `extra`; `standalone` as in [`colro_with`].
/// Panics unless it succeeds; returns the run directory.
pub fn run_launch(launch: &str, name: &str, extra: &[&str], standalone: bool) -> PathBuf {
    let out = fresh_dir(name).join("run");
    let id = run_id(name);
    let mut args = vec![
        "run",
        launch,
        "--out",
        out.to_str().unwrap(),
        "--run-id",
        &id,
        "--quiet",
    ];
    args.extend_from_slice(extra);
    assert_ok(&colro_with(&args, standalone));
    out
}

/// The lines of a JSON Lines file, each read as a `T` (a trace's records:
/// [`AgentRecord`], [`TruthRecord`], `TimingRecord`).
pub fn jsonl<T: Serialize + DeserializeOwned>(path: &Path) -> Vec<T> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .map(|l| record(l.as_bytes(), path))
        .collect()
}

/// One line of the JSON Lines file `path` read as a `T`, which must write
/// it back byte for byte: the read lost nothing (a key the type does not
/// know, a key it would default or leave out, or a value in another form
/// would each differ).
fn record<T: Serialize + DeserializeOwned>(line: &[u8], path: &Path) -> T {
    let r: T = serde_json::from_slice(line).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let back = colro_core::trace::to_line(&r);
    assert!(
        back.as_bytes() == line,
        "{}: a record reads back otherwise:\n{}\n{back}",
        path.display(),
        String::from_utf8_lossy(line)
    );
    r
}

/// Agent `i`'s trace in run directory `dir`.
pub fn agent_trace(dir: &Path, i: usize) -> Vec<AgentRecord> {
    jsonl(&dir.join(format!("agent-{i}.jsonl")))
}

/// The truth of run directory `dir`.
pub fn truth_trace(dir: &Path) -> Vec<TruthRecord> {
    jsonl(&dir.join("truth.jsonl"))
}

pub fn assert_ok(out: &Output) {
    assert!(
        out.status.success(),
        "colro failed: {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

// The fault tests' helpers (tests/tests/e2e/faults.rs, and zenoh.rs over the
// other transport).

/// Timeouts for a run in which an agent is killed or frozen and must be
/// timed out, as `--set` arguments: the launch defaults, spelled out.
/// target-sim's step timeout, which each such loss costs once, is five
/// times the longest stall seen on this shared machine (2 s), so no
/// survivor is declared lost for a stall; the peer timeout is well under
/// it, so none is for the time it waited for the lost one either.
pub const LOSS: [&str; 4] = [
    "--set",
    "protocol.peer-timeout-ms=2000",
    "--set",
    "protocol.step-timeout-ms=10000",
];

/// A `colro run` in the background that does not outlive its test:
/// dropped while still under way (an assertion failed before the test
/// ended it), it is interrupted as [`interrupt`] ends it, and killed if
/// that does not end it; a held run never goes on after its test. Derefs
/// to the [`Child`]; [`interrupt`] takes it.
pub struct Held(Option<Child>);

impl Held {
    pub fn new(child: Child) -> Held {
        Held(Some(child))
    }

    /// Wait for the run to end by itself, with what it said.
    pub fn wait_with_output(self) -> Output {
        Child::from(self).wait_with_output().unwrap()
    }
}

impl From<Held> for Child {
    fn from(mut held: Held) -> Child {
        held.0.take().expect("a run")
    }
}

impl std::ops::Deref for Held {
    type Target = Child;
    fn deref(&self) -> &Child {
        self.0.as_ref().expect("a run")
    }
}

impl std::ops::DerefMut for Held {
    fn deref_mut(&mut self) -> &mut Child {
        self.0.as_mut().expect("a run")
    }
}

impl Drop for Held {
    fn drop(&mut self) {
        let Some(mut run) = self.0.take() else {
            return;
        };
        if !matches!(run.try_wait(), Ok(None)) {
            return;
        }
        let _ = Command::new("kill")
            .args(["-INT", &run.id().to_string()])
            .status();
        // colro ends its children within a few seconds (2 s of grace,
        // then SIGKILL); its children die with it anyway.
        let deadline = Instant::now() + Duration::from_secs(20);
        while matches!(run.try_wait(), Ok(None)) {
            if Instant::now() > deadline {
                let _ = run.kill();
                break;
            }
            sleep(Duration::from_millis(20));
        }
        let _ = run.wait();
    }
}

/// `colro run LAUNCH` (single-3uav) in the background into `out` with run
/// id `id`, quiet, with `timeouts` and then `extra` as arguments; stderr
/// piped.
pub fn start_with(out: &Path, id: &str, extra: &[&str], timeouts: &[&str]) -> Held {
    let mut args = vec![
        "run",
        FAULT_LAUNCH,
        "--out",
        out.to_str().unwrap(),
        "--run-id",
        id,
        "--quiet",
    ];
    args.extend_from_slice(timeouts);
    args.extend_from_slice(extra);
    Held::new(
        Command::new(bin_dir().join("colro"))
            .args(&args)
            .current_dir(workspace())
            .env_remove("COLRO_BIN_DIR")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("starting colro"),
    )
}

/// The pid of the process of this run whose command line matches `role`
/// (e.g. "agent" with "--id 1"), waiting for it to appear.
pub fn pid_of(id: &str, role: &str, extra: &str) -> u32 {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let out = Command::new("pgrep")
            .args(["-f", &format!("colro {role} .*--run-id {id} .*{extra}")])
            .output()
            .unwrap();
        if let Some(p) = String::from_utf8_lossy(&out.stdout).lines().next() {
            return p.trim().parse().unwrap();
        }
        assert!(
            Instant::now() < deadline,
            "{role} {extra} of {id} never appeared"
        );
        sleep(Duration::from_millis(20));
    }
}

/// The whole records of a JSONL file a process may be writing now: the
/// lines up to the last newline (a line being written is not yet one),
/// parsed; none if the file is not there yet.
pub fn whole_records<T: Serialize + DeserializeOwned>(path: &Path) -> Vec<T> {
    let text = fs::read_to_string(path).unwrap_or_default();
    let whole = text.rfind('\n').map_or("", |end| &text[..end]);
    whole.lines().map(|l| record(l.as_bytes(), path)).collect()
}

/// Wait until `done` holds of agent `i`'s whole records so far, checking
/// each time the trace may have grown; `what` names the wait in the
/// failure. The bound is only a failure bound (far above any stall of a
/// loaded machine): the verdict is what the trace shows. Each look reads
/// and parses only what was appended since the last.
pub fn wait_trace(
    out: &Path,
    i: usize,
    what: &str,
    done: impl Fn(&[AgentRecord]) -> bool,
) -> Vec<AgentRecord> {
    use std::io::{Read, Seek, SeekFrom};
    let p = out.join(format!("agent-{i}.jsonl"));
    let deadline = Instant::now() + Duration::from_secs(120);
    let (mut recs, mut offset, mut buf) = (Vec::new(), 0u64, Vec::new());
    loop {
        if let Ok(mut f) = fs::File::open(&p) {
            buf.clear();
            f.seek(SeekFrom::Start(offset)).unwrap();
            f.read_to_end(&mut buf).unwrap();
            if let Some(end) = buf.iter().rposition(|&c| c == b'\n') {
                for line in buf[..end].split(|&c| c == b'\n') {
                    recs.push(record(line, &p));
                }
                offset += end as u64 + 1;
            }
        }
        if done(&recs) {
            return recs;
        }
        assert!(
            Instant::now() < deadline,
            "{}: {what} never came ({} records)",
            p.display(),
            recs.len()
        );
        sleep(Duration::from_millis(10));
    }
}

/// Wait until agent `i`'s trace has at least `k` whole records (the run is
/// under way).
pub fn wait_records(out: &Path, i: usize, k: usize) {
    wait_trace(out, i, &format!("record {k}"), |r| r.len() >= k);
}

/// Steps for a run the test ends itself ([`interrupt`]) once what it
/// waits for has been observed: more than any machine runs in a test's
/// time, so the run is under way for as long as the test needs it.
pub const HELD_STEPS: u64 = 1_000_000;

/// [`HELD_STEPS`] as `--set` arguments.
pub const HELD: [&str; 2] = ["--set", "steps=1000000"];

/// End a held run as Ctrl-C ends one: it must still be under way (it did
/// not end by itself), and it ends interrupted (exit 130), every process
/// ended. Its traces are whole records but, rarely, for a last line cut
/// short ([`interrupted_jsonl`] reads them). Returns what colro said
/// (stdout, stderr if piped).
pub fn interrupt(run: impl Into<Child>) -> Output {
    let mut run: Child = run.into();
    assert!(
        run.try_wait().unwrap().is_none(),
        "the held run ended before the test ended it"
    );
    kill(run.id(), "-INT");
    let out = run.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "the held run did not end as interrupted: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Timeouts far above any stall of this shared machine (2 s stalls were
/// seen while another build ran), as `--set` arguments: for a run over
/// processes whose traces are compared byte for byte, so that no peer or
/// agent is timed out and the traces depend on the test's own doing
/// alone. A timeout never reached changes no trace. Not for a run in
/// which a peer is timed out: an agent can wait a peer timeout for a
/// beacon and another for a share in one step, and target-sim would time
/// it out too (beacons.rs's restart has its own).
pub const PATIENT: [&str; 4] = [
    "--set",
    "protocol.peer-timeout-ms=15000",
    "--set",
    "protocol.step-timeout-ms=30000",
];

/// The records of a trace of a run ended by [`interrupt`]: its whole lines,
/// each of which must be a record. colro ends its children by SIGTERM,
/// whose default action kills a process at once, and Linux cuts a write
/// to a file short at a page boundary when a fatal signal is pending: a
/// record longer than what is left of its page (most are: 3 to 4 KB),
/// being written just then, is left cut short, as the last line (seen
/// once, an agent's trace cut at 68 pages, in some 250 interrupts). The
/// processes' "one whole line per write: a process killed at any moment
/// leaves complete JSON lines" does not hold; until it does, that last
/// line is not read here. (The tests of what a kill or a signal leaves
/// read their traces whole: [`jsonl`].)
pub fn interrupted_jsonl<T: Serialize + DeserializeOwned>(path: &Path) -> Vec<T> {
    assert!(path.exists(), "{}: not there", path.display());
    whole_records(path)
}

/// Each of `files` in run `b` (ended early, e.g. by [`interrupt`]) is a
/// non-empty prefix, by whole lines, of the same file of run `a`, which
/// ran at least as long; `what` names the comparison. A last line cut
/// short is not compared ([`interrupted_jsonl`]).
pub fn assert_prefix_of(a: &Path, b: &Path, files: &[String], what: &str) {
    for name in files {
        let full = fs::read(a.join(name)).unwrap_or_else(|e| panic!("{what}: {name}: {e}"));
        let part = fs::read(b.join(name)).unwrap_or_else(|e| panic!("{what}: {name}: {e}"));
        let whole = part
            .iter()
            .rposition(|&c| c == b'\n')
            .map_or(0, |end| end + 1);
        let part = &part[..whole];
        assert!(!part.is_empty(), "{what}: {name}: no whole record");
        assert!(
            full.len() >= part.len(),
            "{what}: {name}: the reference is shorter ({} bytes against {})",
            full.len(),
            part.len()
        );
        assert!(full.starts_with(part), "{what}: {name} differs");
    }
}

/// The trace files of a run of `n` agents: each agent's and truth's.
pub fn trace_names(n: usize) -> Vec<String> {
    (0..n)
        .map(|i| format!("agent-{i}.jsonl"))
        .chain(["truth.jsonl".to_string()])
        .collect()
}

/// Runs `a` and `b` of `n` agents have the same traces byte for byte, none
/// empty; `what` names the comparison.
pub fn assert_same_traces(a: &Path, b: &Path, n: usize, what: &str) {
    for name in trace_names(n) {
        let x = fs::read(a.join(&name)).unwrap_or_else(|e| panic!("{what}: {name}: {e}"));
        assert!(!x.is_empty(), "{what}: {name}: empty");
        assert!(
            x == fs::read(b.join(&name)).unwrap_or_default(),
            "{what}: {name} differs"
        );
    }
}

/// The longest of `files` in run `dir`, in lines.
pub fn most_lines(dir: &Path, files: &[String]) -> usize {
    files
        .iter()
        .map(|f| {
            fs::read(dir.join(f))
                .map(|b| b.iter().filter(|&&c| c == b'\n').count())
                .unwrap_or(0)
        })
        .max()
        .unwrap_or(0)
}

/// Send `sig` (e.g. "-KILL") to `pid`.
pub fn kill(pid: u32, sig: &str) {
    assert!(
        Command::new("kill")
            .args([sig, &pid.to_string()])
            .status()
            .unwrap()
            .success()
    );
}

/// The run's summary.json, which must hold what its [`Summary`] writes, no
/// more and no less (no key the type does not know, none it defaults).
pub fn summary(out: &Path) -> Summary {
    let p = out.join("summary.json");
    let text = fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let s: Summary = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let file: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(
        serde_json::to_value(&s).unwrap() == file,
        "{}: reads back otherwise as a Summary",
        p.display()
    );
    s
}

/// A reason a record's `rejected` counts: its name in the trace, and its
/// count.
pub type Reason = (&'static str, fn(&colro_core::trace::Rejected) -> u64);

/// A record of one step: an agent's or the truth's.
pub trait Step {
    /// The step it is of.
    fn k(&self) -> u64;
}

impl Step for AgentRecord {
    fn k(&self) -> u64 {
        self.k
    }
}

impl Step for TruthRecord {
    fn k(&self) -> u64 {
        self.k
    }
}

/// The steps `k` of a trace's records, in order.
pub fn steps_of(recs: &[impl Step]) -> Vec<u64> {
    recs.iter().map(Step::k).collect()
}

/// The trace of an agent that was killed and restarted, or frozen and
/// resumed: its steps have a gap. Returns its steps and the index of the
/// last record before the gap.
pub fn steps_with_gap(recs: &[AgentRecord]) -> (Vec<u64>, usize) {
    let ks = steps_of(recs);
    let gap = ks
        .windows(2)
        .position(|w| w[1] != w[0] + 1)
        .expect("the trace shows the gap");
    (ks, gap)
}

/// The step of a trace's last record (none: no record).
pub fn last_k(recs: &[AgentRecord]) -> Option<u64> {
    recs.last().map(|r| r.k)
}

/// Wait until a whole line of the log `path` (a process may be writing it
/// now) satisfies `hit`, and return that line; `what` names the wait in
/// the failure. The bound is only a failure bound, as [`wait_trace`]'s.
pub fn wait_log(path: &Path, what: &str, hit: impl Fn(&str) -> bool) -> String {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let text = fs::read_to_string(path).unwrap_or_default();
        let whole = text.rfind('\n').map_or("", |end| &text[..end]);
        if let Some(line) = whole.lines().find(|l| hit(l)) {
            return line.to_string();
        }
        assert!(
            Instant::now() < deadline,
            "{}: {what} never came:\n{text}",
            path.display()
        );
        sleep(Duration::from_millis(10));
    }
}

/// The value of field `key` in a log line's `key=value` fields (the
/// processes' tracing format), e.g. `k` of target-sim's "declared lost".
pub fn log_field<'a>(line: &'a str, key: &str) -> Option<&'a str> {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(key)?.strip_prefix('='))
}

/// Wait until process `pid` is stopped (state `T` in /proc/PID/stat): a
/// SIGSTOP sent to it has landed, and it runs no more until SIGCONT.
pub fn wait_stopped(pid: u32) {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let stat = fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
        // "PID (COMM) STATE …": COMM may hold spaces and parentheses.
        let state = stat
            .rfind(')')
            .and_then(|at| stat[at + 1..].split_whitespace().next());
        if state == Some("T") {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "process {pid} never stopped: {stat}"
        );
        sleep(Duration::from_millis(5));
    }
}

/// What a process wrote on stderr (piped), as text.
pub fn stderr_of(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// How many processes of run `id` are alive.
pub fn processes_of(id: &str) -> usize {
    // `--` ends pgrep's options: the pattern itself starts with dashes.
    let out = Command::new("pgrep")
        .args(["-f", "--", &format!("--run-id {id}( |$)")])
        .output()
        .unwrap();
    // pgrep exits 1 when nothing matches, 2 or 3 on a usage error.
    assert!(
        matches!(out.status.code(), Some(0 | 1)),
        "pgrep failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).lines().count()
}

/// The impaired network of the impairment tests (impair.rs, zenoh.rs).
/// Loss 0.1 on every link, 0.5 on the link 0–2; delays of 50 ms plus an
/// exponential of mean 40 ms against a 200 ms deadline: late with
/// probability exp(−150/40) = 2.4 % of the messages not lost.
pub const IMPAIRED: [&str; 10] = [
    "--set",
    "network.loss=0.1",
    "--set",
    "network.latency-ms=50",
    "--set",
    "network.jitter-ms=40",
    "--set",
    "network.deadline-ms=200",
    "--set",
    "network.links=[{pair=[0, 2], loss=0.5}]",
];

/// A directory for COLRO_BIN_DIR whose `agent` sleeps instead of starting
/// when its id is `id` (an agent that never comes up) and is the real one
/// otherwise; `target-sim` is the real one. The sleeper is the shell
/// itself (no `exec`), so its command line keeps the run id and
/// [`processes_of`] sees it.
pub fn sleeper_bin_dir(dir: &Path, id: usize) -> PathBuf {
    use std::os::unix::fs::{PermissionsExt, symlink};
    let bin = dir.join("bin");
    fs::create_dir_all(&bin).unwrap();
    symlink(bin_dir().join("target-sim"), bin.join("target-sim")).unwrap();
    let agent = bin.join("agent");
    fs::write(
        &agent,
        format!(
            "#!/bin/sh\ncase \" $* \" in *\" --id {id} \"*) while :; do sleep 1; done;; esac\nexec {} \"$@\"\n",
            bin_dir().join("agent").display()
        ),
    )
    .unwrap();
    fs::set_permissions(&agent, fs::Permissions::from_mode(0o755)).unwrap();
    bin
}

/// End held run `run` (3 UAVs, run id `id`, into `out`) whose agent 1
/// never came up ([`sleeper_bin_dir`]) once agents 0 and 2 have each
/// recorded `steps` steps, and check what it left: target-sim left agent 1
/// out (its log), agents 0 and 2 ran every step from 0 with 1 among their
/// lost peers throughout, target-sim every step they ran, and no process
/// of run `id` is left (the sleeper ended with the run). Returns what
/// colro said.
pub fn assert_never_up_left_out(run: Held, out: &Path, id: &str, steps: usize) -> Output {
    for i in [0, 2] {
        wait_records(out, i, steps);
    }
    let said = interrupt(run);
    let log = fs::read_to_string(out.join("target-sim.log")).unwrap();
    assert!(
        log.lines()
            .any(|l| l.contains("agents did not come up") && log_field(l, "missing") == Some("1")),
        "agent 1 was not left out: {log}"
    );
    let mut longest = 0;
    for i in [0, 2] {
        let recs: Vec<AgentRecord> = interrupted_jsonl(&out.join(format!("agent-{i}.jsonl")));
        assert!(recs.len() >= steps, "agent {i}: {} records", recs.len());
        let want: Vec<u64> = (0..recs.len() as u64).collect();
        assert_eq!(steps_of(&recs), want, "agent {i}");
        for r in &recs {
            assert_eq!(r.peers_lost, [1], "agent {i}: {r:?}");
        }
        longest = longest.max(recs.len());
    }
    let truth: Vec<TruthRecord> = interrupted_jsonl(&out.join("truth.jsonl"));
    assert!(truth.len() >= longest, "target-sim: {} steps", truth.len());
    assert_eq!(processes_of(id), 0, "the sleeper was ended with the run");
    said
}

/// Free loopback endpoints for a zenoh run: target-sim's and `agents`
/// agents', `tcp/127.0.0.1:<port>`, each port free for UDP too (with
/// `[zenoh.tls]` the links are QUIC at the same port).
pub fn zenoh_endpoints(agents: usize) -> (String, Vec<String>) {
    // Ports the kernel hands out now, all held until every one is chosen so
    // that no two coincide; freed for the run's processes to listen on.
    let free = || loop {
        let tcp = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
        let port = tcp.local_addr().unwrap().port();
        if let Ok(udp) = std::net::UdpSocket::bind(("127.0.0.1", port)) {
            return (port, tcp, udp);
        }
    };
    let held: Vec<_> = (0..=agents).map(|_| free()).collect();
    let ep = |h: &(u16, _, _)| format!("tcp/127.0.0.1:{}", h.0);
    (ep(&held[0]), held[1..].iter().map(ep).collect())
}

/// `transport = "zenoh"` (as `--set`s) in `mode` at these endpoints (the
/// agents' only in peer mode).
pub fn zenoh_sets_at(mode: &str, sim: &str, agents: &[String]) -> Vec<String> {
    let mut sets = vec![
        "transport=\"zenoh\"".to_string(),
        format!("zenoh.mode=\"{mode}\""),
        format!("zenoh.target-sim=\"{sim}\""),
    ];
    if mode == "peer" {
        let list: Vec<String> = agents.iter().map(|e| format!("\"{e}\"")).collect();
        sets.push(format!("zenoh.agents=[{}]", list.join(",")));
    }
    sets
}

/// [`zenoh_sets_at`] free loopback endpoints for `agents` agents.
pub fn zenoh_sets(mode: &str, agents: usize) -> Vec<String> {
    let (sim, list) = zenoh_endpoints(agents);
    zenoh_sets_at(mode, &sim, &list)
}

/// Agent i's beacons asked for by query over zenoh's cells, and the
/// replies that came, for each of the `n` agents of run `out` (from the
/// line its log ends with; none: 0 and 0).
pub fn beacons_asked(out: &Path, n: usize) -> Vec<(u64, u64)> {
    (0..n)
        .map(|i| {
            let log = std::fs::read_to_string(out.join(format!("agent-{i}.log"))).unwrap();
            let field = |line: &str, name: &str| -> u64 {
                line.split_whitespace()
                    .find_map(|w| w.strip_prefix(name))
                    .map_or(0, |v| v.parse().unwrap())
            };
            log.lines()
                .find(|l| l.contains("beacons asked for"))
                .map_or((0, 0), |l| (field(l, "fetched="), field(l, "answered=")))
        })
        .collect()
}

/// How often a trace's UAV changed beacon cells of side `side` (m) from
/// one record to the next (`colro_core::step::cells`: `floor(x / side)`,
/// `floor(y / side)`), from the positions it recorded.
pub fn cell_changes(recs: &[AgentRecord], side: f64) -> usize {
    let cell = |r: &AgentRecord| {
        let [x, y] = r.position;
        ((x / side).floor(), (y / side).floor())
    };
    recs.windows(2)
        .filter(|w| cell(&w[0]) != cell(&w[1]))
        .count()
}

/// The step agent `i` of run `out` rejoined at after a restart, from its
/// log's `rejoined the run k=…` line.
pub fn rejoined_at(out: &Path, i: usize) -> u64 {
    let log = std::fs::read_to_string(out.join(format!("agent-{i}.log"))).unwrap();
    log.lines()
        .find(|l| l.contains("rejoined the run"))
        .and_then(|l| l.split_whitespace().find_map(|w| w.strip_prefix("k=")))
        .unwrap_or_else(|| panic!("agent {i} did not rejoin: {log}"))
        .parse()
        .unwrap()
}

/// Runs `a` and `b` wrote the same traces, byte for byte: the `n` agents'
/// and the truth.
pub fn same_traces(a: &Path, b: &Path, n: usize) {
    for name in (0..n)
        .map(|i| format!("agent-{i}.jsonl"))
        .chain(["truth.jsonl".to_string()])
    {
        // Not assert_eq!: a difference would print two traces as bytes.
        assert!(
            fs::read(a.join(&name)).unwrap() == fs::read(b.join(&name)).unwrap(),
            "{name}: {} differs from {}",
            a.display(),
            b.display()
        );
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn held_sets_the_held_steps() {
        assert_eq!(super::HELD[1], format!("steps={}", super::HELD_STEPS));
    }
}

//! The process side of `colro run`: spawn target-sim and the agents, watch
//! them, restart agents that die (when asked), and make sure that whatever
//! happens — a crash, a hang, SIGINT or SIGTERM — every child ends and the
//! run's shared memory is removed.
//!
//! Waiting is blocking: one thread per child sits in `wait()` and reports on
//! a channel, which also carries the interrupt signal; the supervisor blocks
//! on that channel with the run's deadline.

use std::ffi::OsString;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use colro_core::settings::Settings;

use crate::hosts::Roles;

/// How many times one agent may be restarted in a run.
pub const MAX_RESTARTS: u32 = 3;

/// What the supervisor learns.
enum Event {
    Exited {
        name: String,
        status: std::io::Result<ExitStatus>,
    },
    Interrupted,
}

/// The interrupt channel: ctrlc allows one handler per process, so it is
/// installed once and forwards to whichever run is supervising.
fn interrupts() -> &'static Mutex<Option<Sender<Event>>> {
    static SINK: OnceLock<Mutex<Option<Sender<Event>>>> = OnceLock::new();
    SINK.get_or_init(|| {
        let _ = ctrlc::set_handler(|| {
            if let Some(tx) = interrupts().lock().ok().and_then(|g| g.clone()) {
                let _ = tx.send(Event::Interrupted);
            }
        });
        Mutex::new(None)
    })
}

/// How a supervised run ended.
pub struct Outcome {
    /// Agents whose process failed at least once.
    pub failed: Vec<u32>,
    /// Agents restarted, once per restart.
    pub restarts: Vec<u32>,
    /// target-sim's failure, if it failed.
    pub sim_failure: Option<String>,
    /// target-sim's exit code, when it was ours and exited.
    pub sim_exit: Option<i32>,
    pub interrupted: bool,
}

/// The program and leading arguments that start one `role` process
/// (`agent` or `target-sim`): this executable's own hidden subcommand, so a
/// plain `cargo run -p orchestrator` has everything it needs; or, when
/// `COLRO_BIN_DIR` is set, the standalone binary of that name there. Both run
/// the same library function.
fn program(role: &str) -> Result<(PathBuf, Vec<OsString>)> {
    if let Some(d) = std::env::var_os("COLRO_BIN_DIR") {
        let bin = PathBuf::from(d).join(role);
        if !bin.exists() {
            bail!("COLRO_BIN_DIR: {} not found", bin.display());
        }
        return Ok((bin, Vec::new()));
    }
    let exe = std::env::current_exe().context("locating the colro executable")?;
    Ok((exe, vec![role.into()]))
}

fn spawn(role: &str, args: &[OsString], log: &Path, append: bool, stdout: Stdio) -> Result<Child> {
    let (bin, mut full) = program(role)?;
    full.extend_from_slice(args);
    let err: File = if append {
        OpenOptions::new().append(true).create(true).open(log)
    } else {
        File::create(log)
    }
    .with_context(|| format!("creating {}", log.display()))?;
    let mut cmd = Command::new(&bin);
    cmd.args(&full)
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(err);
    // A child must not outlive the orchestrator, even one killed with
    // SIGKILL: the kernel sends it SIGKILL when its parent dies. SIGKILL,
    // not SIGTERM: a stopped child (SIGSTOP, a debugger) would hold a
    // SIGTERM pending and live on under PID 1 with the run's shared memory.
    // The children write every trace record straight to its file, so
    // nothing written is lost; `colro clean` removes the shared memory.
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: prctl is async-signal-safe; nothing else runs between
        // fork and exec here.
        unsafe {
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    }
    cmd.spawn()
        .with_context(|| format!("starting {} {role}", bin.display()))
}

/// Whether a child ended as an interrupt ends it: killed by SIGINT or
/// SIGTERM, or exiting with the interrupted code.
/// How a process ended, in words: its exit code or signal, and the last
/// error its log holds (or that the log holds none), naming the log.
pub fn ended(status: &std::io::Result<ExitStatus>, log: &Path) -> String {
    use std::os::unix::process::ExitStatusExt;
    let how = match status {
        Ok(s) => match (s.code(), s.signal()) {
            (Some(c), _) if c == i32::from(msgs::records::EXIT_CANNOT_WRITE) => format!(
                "ended with exit code {c}: it could not write its files in the run directory (a full disk?)"
            ),
            (Some(c), _) => format!("ended with exit code {c}"),
            (None, Some(sig)) => {
                let name = match sig {
                    libc::SIGKILL => " (SIGKILL)",
                    libc::SIGTERM => " (SIGTERM)",
                    libc::SIGINT => " (SIGINT)",
                    libc::SIGSEGV => " (SIGSEGV)",
                    libc::SIGABRT => " (SIGABRT)",
                    _ => "",
                };
                format!("ended with signal {sig}{name}")
            }
            _ => format!("ended ({s})"),
        },
        Err(e) => format!("could not be waited for ({e})"),
    };
    match last_error(log) {
        Some(line) => format!("{how}; its log's last error: {line} ({})", log.display()),
        None => format!("{how}; no error in its log {}", log.display()),
    }
}

/// The last line of the log `path` that reports an error (a tracing
/// `ERROR` line, or `error:` as a process's failure prints it), from its
/// last 64 KiB.
fn last_error(path: &Path) -> Option<String> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(path).ok()?;
    let len = f.metadata().ok()?.len();
    f.seek(SeekFrom::Start(len.saturating_sub(64 * 1024)))
        .ok()?;
    let mut buf = Vec::new();
    f.read_to_end(&mut buf).ok()?;
    let text = String::from_utf8_lossy(&buf);
    text.lines()
        .rev()
        .find(|l| l.contains(" ERROR ") || l.contains("error:"))
        .map(|l| l.trim().to_string())
}

fn by_interrupt(status: &std::io::Result<std::process::ExitStatus>) -> bool {
    use std::os::unix::process::ExitStatusExt;
    match status {
        Ok(s) => {
            matches!(s.signal(), Some(libc::SIGINT | libc::SIGTERM))
                || s.code() == Some(i32::from(colro_data::EXIT_INTERRUPTED))
        }
        Err(_) => false,
    }
}

fn signal(pid: u32, sig: libc::c_int) {
    // SAFETY: kill(2) on a pid we spawned; at worst it is already gone.
    unsafe {
        libc::kill(pid as libc::pid_t, sig);
    }
}

struct Supervisor {
    tx: Sender<Event>,
    rx: Receiver<Event>,
    /// Live children by name.
    pids: Vec<(String, u32)>,
}

impl Supervisor {
    fn watch(&mut self, name: String, mut child: Child) {
        self.pids.push((name.clone(), child.id()));
        let tx = self.tx.clone();
        std::thread::spawn(move || {
            let status = child.wait();
            let _ = tx.send(Event::Exited { name, status });
        });
    }

    fn forget(&mut self, name: &str) {
        self.pids.retain(|(n, _)| n != name);
    }

    /// Whether our own interrupt arrives within `grace` (blocking on the
    /// events; the children that exit meanwhile are forgotten).
    fn interrupted_within(&mut self, grace: Duration) -> bool {
        let deadline = Instant::now() + grace;
        loop {
            match self
                .rx
                .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            {
                Ok(Event::Interrupted) => return true,
                Ok(Event::Exited { name, .. }) => self.forget(&name),
                Err(_) => return false,
            }
        }
    }

    /// End every live child: SIGTERM, then SIGKILL after a grace period.
    fn end_all(&mut self, grace: Duration) {
        for (_, pid) in &self.pids {
            signal(*pid, libc::SIGTERM);
        }
        let deadline = Instant::now() + grace;
        while !self.pids.is_empty() {
            let wait = deadline.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(wait) {
                Ok(Event::Exited { name, .. }) => self.forget(&name),
                Ok(Event::Interrupted) => {}
                Err(_) => break,
            }
        }
        for (_, pid) in &self.pids {
            signal(*pid, libc::SIGKILL);
        }
        // Reap them so nothing outlives the run.
        while !self.pids.is_empty() {
            match self.rx.recv_timeout(Duration::from_secs(5)) {
                Ok(Event::Exited { name, .. }) => self.forget(&name),
                Ok(Event::Interrupted) => {}
                Err(_) => break,
            }
        }
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        if let Ok(mut g) = interrupts().lock() {
            *g = None;
        }
    }
}

/// Run the processes of one run to the end.
pub fn supervise(settings: &Settings, out: &Path, run_id: &str, restart: bool) -> Result<Outcome> {
    supervise_part(settings, out, run_id, restart, &Roles::all(settings.n()))
}

/// Run the processes of one run, or of this host's part of it (`roles`),
/// to the end.
pub fn supervise_part(
    settings: &Settings,
    out: &Path,
    run_id: &str,
    restart: bool,
    roles: &Roles,
) -> Result<Outcome> {
    // Paths go to the children as OS strings: a directory whose name is
    // not UTF-8 must reach them unchanged, not with U+FFFD in it.
    let common = |extra: &[&str]| -> Vec<OsString> {
        let mut v: Vec<OsString> = vec!["--launch".into(), out.join("launch.toml").into()];
        v.extend(["--run-id", run_id, "--out"].map(OsString::from));
        v.push(out.into());
        v.extend(extra.iter().map(OsString::from));
        v
    };
    let (tx, rx) = mpsc::channel();
    *interrupts().lock().expect("not poisoned") = Some(tx.clone());
    let mut sup = Supervisor {
        tx,
        rx,
        pids: Vec::new(),
    };
    let proto = &settings.launch.protocol;
    let startup = Duration::from_millis(proto.startup_timeout_ms);

    if roles.target_sim {
        start_target_sim(&mut sup, &common(&[]), out, startup)
            .map_err(|e| busy_port(e, settings))?;
        if !roles.is_all(settings.n()) {
            // The other hosts' agents may start now (not before: an agent
            // says ready once, and target-sim must be there to hear it).
            eprintln!(
                "colro: target-sim is up (run {run_id}); the other parts' agents have \
                 {startup:?} (protocol.startup-timeout-ms) to start"
            );
        }
    }
    for &i in &roles.agents {
        let name = format!("agent-{i}");
        let id = i.to_string();
        match spawn(
            "agent",
            &common(&["--id", &id]),
            &out.join(format!("{name}.log")),
            false,
            Stdio::null(),
        ) {
            Ok(c) => sup.watch(name, c),
            Err(e) => {
                sup.end_all(Duration::from_secs(1));
                return Err(e);
            }
        }
    }

    // Every process bounds its own waits; this deadline only catches a bug.
    // Start-up of target-sim, then the agents' (ready, then the connect
    // phase: a start-up timeout each, and the agents allow twice that), then
    // a step timeout per step. The launch bounds (steps, timeouts) keep this far
    // from overflow; saturating anyway, a deadline past reach is none.
    let steps = settings.launch.steps.max(1);
    let budget_ms = proto
        .step_timeout_ms
        .saturating_mul(steps)
        .saturating_add(4 * proto.startup_timeout_ms);
    let far = Instant::now() + Duration::from_secs(100 * 365 * 86_400);
    let deadline = Instant::now()
        .checked_add(Duration::from_millis(budget_ms))
        .map_or(far, |d| d.min(far));
    let mut outcome = Outcome {
        failed: Vec::new(),
        restarts: Vec::new(),
        sim_failure: None,
        sim_exit: None,
        interrupted: false,
    };
    let mut restarts = vec![0u32; settings.n()];
    let mut sim_done = false;
    // Once target-sim has ended, an agent needs at most this long to see
    // that no step will come (its longest wait) and exit; one still running
    // after it (hung, or never started) is ended, so it cannot hold the run.
    let linger =
        Duration::from_millis((2 * proto.step_timeout_ms).max(2 * proto.startup_timeout_ms) + 1000);
    let mut linger_until: Option<Instant> = None;
    while !sup.pids.is_empty() {
        let now = Instant::now();
        let until = linger_until.map_or(deadline, |l| l.min(deadline));
        match sup.rx.recv_timeout(until.saturating_duration_since(now)) {
            Ok(Event::Interrupted) => {
                eprintln!("colro: interrupted; ending every process");
                outcome.interrupted = true;
                sup.end_all(Duration::from_secs(2));
                break;
            }
            Ok(Event::Exited { name, status }) => {
                sup.forget(&name);
                let ok = matches!(&status, Ok(s) if s.success());
                // A signal to the whole process group (Ctrl-C in a terminal,
                // `kill -TERM -PGID`) reaches the children as well as us, and
                // a child's death can arrive first: then it is the run's
                // interrupt, not the child's failure.
                if !ok
                    && by_interrupt(&status)
                    && sup.interrupted_within(Duration::from_millis(500))
                {
                    eprintln!("colro: interrupted; ending every process");
                    outcome.interrupted = true;
                    sup.end_all(Duration::from_secs(2));
                    break;
                }
                let agent = name
                    .strip_prefix("agent-")
                    .and_then(|s| s.parse::<usize>().ok());
                match agent {
                    None => {
                        sim_done = true;
                        outcome.sim_exit = status.as_ref().ok().and_then(|s| s.code());
                        linger_until = Some(Instant::now() + linger);
                        // Exit 4: it finished, having lost an agent — the
                        // agents' own statuses tell which.
                        let finished = ok
                            || matches!(&status, Ok(s) if s.code() == Some(i32::from(target_sim::EXIT_AGENT_LOST)));
                        if !finished {
                            let why = format!(
                                "target-sim {}",
                                ended(&status, &out.join("target-sim.log"))
                            );
                            eprintln!("colro: {why}; ending the agents");
                            outcome.sim_failure = Some(why);
                            sup.end_all(Duration::from_secs(2));
                            break;
                        }
                    }
                    Some(i) if !ok => {
                        let log = out.join(format!("{name}.log"));
                        eprintln!("colro: {name} {}", ended(&status, &log));
                        if let Some(hint) = busy_agent_port(i, &log, settings) {
                            eprintln!("colro: {hint}");
                        }
                        if !outcome.failed.contains(&(i as u32)) {
                            outcome.failed.push(i as u32);
                        }
                        if restart && !sim_done && restarts[i] < MAX_RESTARTS {
                            restarts[i] += 1;
                            outcome.restarts.push(i as u32);
                            let id = i.to_string();
                            let log = out.join(format!("{name}.log"));
                            match spawn(
                                "agent",
                                &common(&["--id", &id, "--rejoin"]),
                                &log,
                                true,
                                Stdio::null(),
                            ) {
                                Ok(c) => {
                                    eprintln!(
                                        "colro: restarted {name} (restart {} of {MAX_RESTARTS})",
                                        restarts[i]
                                    );
                                    sup.watch(name, c);
                                }
                                Err(e) => eprintln!("colro: could not restart {name}: {e:#}"),
                            }
                        }
                    }
                    Some(_) => {}
                }
            }
            Err(_) if linger_until.is_some_and(|l| Instant::now() >= l) => {
                for (name, _) in &sup.pids {
                    eprintln!(
                        "colro: {name} still running {linger:?} after target-sim ended; ending it"
                    );
                    if let Some(i) = name
                        .strip_prefix("agent-")
                        .and_then(|s| s.parse::<u32>().ok())
                        && !outcome.failed.contains(&i)
                    {
                        outcome.failed.push(i);
                    }
                }
                sup.end_all(Duration::from_secs(1));
            }
            Err(_) => {
                eprintln!("colro: run exceeded its deadline; ending every process");
                sup.end_all(Duration::from_secs(1));
                bail!("run exceeded its deadline");
            }
        }
    }
    outcome.failed.sort_unstable();
    Ok(outcome)
}

/// A target-sim that could not listen: which key holds the port, and how
/// to choose another (two runs on the launch file's endpoints collide).
fn busy_port(e: anyhow::Error, settings: &Settings) -> anyhow::Error {
    let endpoint = settings.launch.zenoh.target_sim.as_deref();
    match endpoint {
        Some(at) if format!("{e:#}").contains(IN_USE) => {
            let (head, _) = at.rsplit_once(':').unwrap_or((at, ""));
            e.context(taken(
                "target-sim",
                at,
                "zenoh.target-sim",
                &format!("a free port with --set 'zenoh.target-sim=\"{head}:PORT\"'"),
            ))
        }
        _ => e,
    }
}

/// What the OS says of a port another socket holds.
const IN_USE: &str = "Address already in use";

/// A process's endpoint `at`, set by `key`, is taken: how to choose
/// another (`how`).
fn taken(who: &str, at: &str, key: &str, how: &str) -> String {
    format!("{who}'s endpoint {at} (`{key}`) is taken by another run or program: choose {how}")
}

/// An agent that ended because its own endpoint (`zenoh.agents`, peer
/// mode) was taken: the key that holds it and how to choose others.
fn busy_agent_port(i: usize, log: &Path, settings: &Settings) -> Option<String> {
    let agents = &settings.launch.zenoh.agents;
    let at = agents.get(i)?;
    last_error(log)?.contains(IN_USE).then(|| {
        let (head, _) = at.rsplit_once(':').unwrap_or((at, ""));
        let ports: Vec<String> = (0..agents.len())
            .map(|j| format!("\"{head}:PORT{j}\""))
            .collect();
        taken(
            &format!("agent-{i}"),
            at,
            &format!("zenoh.agents[{i}]"),
            &format!(
                "free ports, one per agent, with --set 'zenoh.agents=[{}]'",
                ports.join(", ")
            ),
        )
    })
}

/// Start target-sim and wait for its `READY` (it has made every service).
fn start_target_sim(
    sup: &mut Supervisor,
    args: &[OsString],
    out: &Path,
    startup: Duration,
) -> Result<()> {
    let mut sim = spawn(
        "target-sim",
        args,
        &out.join("target-sim.log"),
        false,
        Stdio::piped(),
    )?;
    let stdout = sim.stdout.take().expect("piped");
    let (ready_tx, ready_rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if line.trim() == "READY" {
                let _ = ready_tx.send(());
            }
        }
    });
    sup.watch("target-sim".into(), sim);
    let log = out.join("target-sim.log");
    match ready_rx.recv_timeout(startup) {
        Ok(()) => Ok(()),
        Err(mpsc::RecvTimeoutError::Timeout) => {
            sup.end_all(Duration::from_secs(1));
            bail!(
                "target-sim did not become ready within {startup:?} (see {})",
                log.display()
            );
        }
        Err(mpsc::RecvTimeoutError::Disconnected) => {
            // Its stdout closed without READY: it ended, or is ending. How
            // it ended is the error (a busy port, a bad certificate).
            let how = loop {
                match sup.rx.recv_timeout(Duration::from_secs(5)) {
                    Ok(Event::Exited { name, status }) if name == "target-sim" => {
                        sup.forget(&name);
                        break ended(&status, &log);
                    }
                    Ok(_) => continue,
                    Err(_) => break format!("closed its output (see {})", log.display()),
                }
            };
            sup.end_all(Duration::from_secs(1));
            bail!("target-sim {how}, before it was ready");
        }
    }
}

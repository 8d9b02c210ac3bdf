//! `colro run`: validate the launch file, then either spawn target-sim and
//! one agent process per UAV (the default), or run the same step code in
//! this process (`--in-process`); then summarize the traces.

use std::fs::{self, File};
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use colro::config::{Mode, Settings};
use colro::inproc::Sink;
use colro::trace::{AgentRecord, TruthRecord, to_line};

use crate::{EXIT_DEGRADED, files, report};

#[derive(Args, Debug)]
pub struct RunArgs {
    /// Launch file (TOML).
    pub launch: PathBuf,
    /// Run directory (default: runs/<scenario>-<mode>-seed<N>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the launch file's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// colro | centralized | no-comm.
    #[arg(long)]
    pub mode: Option<Mode>,
    /// Run the same step code in this process (no iceoryx2).
    #[arg(long)]
    pub in_process: bool,
    /// Override any launch-file key, e.g. `--set planner.p=0.01`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// iceoryx2 run id (default: unique per invocation).
    #[arg(long)]
    pub run_id: Option<String>,
    /// Don't print the summary table.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Read and validate the launch file with the command line's overrides.
pub fn load(args: &RunArgs) -> Result<Settings> {
    let text = fs::read_to_string(&args.launch).map_err(|e| colro::config::ConfigError::Parse {
        file: args.launch.display().to_string(),
        message: format!("cannot read: {e}"),
    })?;
    let mut sets = args.set.clone();
    if let Some(s) = args.seed {
        sets.push(format!("seed={s}"));
    }
    if let Some(m) = args.mode {
        sets.push(format!("mode=\"{}\"", m.as_str()));
    }
    Ok(colro::config::parse(
        &args.launch.display().to_string(),
        &text,
        &sets,
    )?)
}

pub fn run(args: RunArgs) -> Result<ExitCode> {
    let settings = load(&args)?;
    let l = &settings.launch;
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/{}-{}-seed{}",
            l.scenario,
            l.mode.as_str(),
            l.seed
        ))
    });
    prepare_dir(&out, settings.n())?;
    fs::write(out.join("launch.toml"), settings.to_toml()).context("writing launch.toml")?;
    let t0 = Instant::now();
    let failed = if args.in_process {
        in_process(&settings, &out)?;
        Vec::new()
    } else {
        let run_id = match &args.run_id {
            Some(r) => r.clone(),
            None => fresh_run_id(),
        };
        msgs::check_run_id(&run_id)?;
        let result = multi_process(&settings, &out, &run_id);
        files::clean(Some(&run_id))?;
        result?
    };
    let wall = t0.elapsed().as_secs_f64();
    let summary = report::summarize_dir(&out, &settings, args.in_process, wall, &failed)?;
    report::write(&out, &summary)?;
    if !args.quiet {
        report::print(&summary);
        println!("run directory: {}", out.display());
    }
    Ok(if summary.lost_agents.is_empty() && failed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_DEGRADED)
    })
}

/// Create the run directory and remove the traces of an earlier run in it.
fn prepare_dir(out: &Path, n: usize) -> Result<()> {
    fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    for e in fs::read_dir(out)?.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let ours = name.starts_with("agent-")
            || matches!(
                name.as_str(),
                "truth.jsonl" | "summary.json" | "target-sim.log"
            );
        if ours && e.path().is_file() {
            fs::remove_file(e.path())?;
        }
    }
    let _ = n;
    Ok(())
}

fn fresh_run_id() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    format!(
        "r{:x}-{:x}",
        std::process::id(),
        (nanos & 0xffff_ffff) as u64
    )
}

/// The program and leading arguments that start one `role` process
/// (`agent` or `target-sim`): this executable's own hidden subcommand, so a
/// plain `cargo run -p orchestrator` has everything it needs; or, when
/// `COLRO_BIN_DIR` is set, the standalone binary of that name there. Both run
/// the same library function.
fn program(role: &str) -> Result<(PathBuf, Vec<String>)> {
    if let Ok(d) = std::env::var("COLRO_BIN_DIR") {
        let bin = PathBuf::from(d).join(role);
        if !bin.exists() {
            bail!("COLRO_BIN_DIR: {} not found", bin.display());
        }
        return Ok((bin, Vec::new()));
    }
    let exe = std::env::current_exe().context("locating the colro executable")?;
    Ok((exe, vec![role.to_string()]))
}

fn spawn(role: &str, args: &[String], log: &Path, stdout: Stdio) -> Result<Child> {
    let (bin, mut full) = program(role)?;
    full.extend_from_slice(args);
    let err = File::create(log).with_context(|| format!("creating {}", log.display()))?;
    Command::new(&bin)
        .args(&full)
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(err)
        .spawn()
        .with_context(|| format!("starting {} {role}", bin.display()))
}

/// Spawn target-sim, wait for its READY, spawn the agents, wait for all of
/// them (blocking, with a deadline after which everything is killed).
/// Returns the agents whose process failed.
fn multi_process(settings: &Settings, out: &Path, run_id: &str) -> Result<Vec<u32>> {
    let launch = out.join("launch.toml").display().to_string();
    let common = |extra: &[String]| -> Vec<String> {
        let mut v = vec![
            "--launch".into(),
            launch.clone(),
            "--run-id".into(),
            run_id.into(),
            "--out".into(),
            out.display().to_string(),
        ];
        v.extend_from_slice(extra);
        v
    };
    let proto = &settings.launch.protocol;
    let startup = Duration::from_millis(proto.startup_timeout_ms);
    let mut sim = spawn(
        "target-sim",
        &common(&[]),
        &out.join("target-sim.log"),
        Stdio::piped(),
    )?;
    let stdout = sim.stdout.take().expect("piped");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if line.trim() == "READY" {
                let _ = tx.send(());
            }
        }
    });
    if rx.recv_timeout(startup).is_err() {
        let _ = sim.kill();
        let _ = sim.wait();
        bail!(
            "target-sim did not become ready within {startup:?} (see {})",
            out.join("target-sim.log").display()
        );
    }
    let mut children: Vec<(String, Child)> = vec![("target-sim".into(), sim)];
    for i in 0..settings.n() {
        let name = format!("agent-{i}");
        match spawn(
            "agent",
            &common(&["--id".into(), i.to_string()]),
            &out.join(format!("{name}.log")),
            Stdio::null(),
        ) {
            Ok(c) => children.push((name, c)),
            Err(e) => {
                for (_, c) in children.iter_mut() {
                    let _ = c.kill();
                    let _ = c.wait();
                }
                return Err(e);
            }
        }
    }
    // Every process bounds its own waits; this deadline only catches a bug.
    let steps = settings.launch.steps as u32;
    let deadline =
        Instant::now() + startup + Duration::from_millis(proto.step_timeout_ms) * steps.max(1);
    let (done_tx, done_rx) = mpsc::channel();
    let mut pids = Vec::new();
    for (idx, (name, mut child)) in children.into_iter().enumerate() {
        pids.push((name.clone(), child.id()));
        let tx = done_tx.clone();
        std::thread::spawn(move || {
            let status = child.wait();
            let _ = tx.send((idx, name, status));
        });
    }
    drop(done_tx);
    let mut failed = Vec::new();
    let mut remaining = pids.len();
    while remaining > 0 {
        let now = Instant::now();
        let wait = deadline.saturating_duration_since(now);
        match done_rx.recv_timeout(wait) {
            Ok((_, name, status)) => {
                remaining -= 1;
                let ok = matches!(&status, Ok(s) if s.success());
                if !ok {
                    eprintln!(
                        "colro: {name} ended with {status:?} (see {}.log)",
                        out.join(&name).display()
                    );
                    if let Some(i) = name
                        .strip_prefix("agent-")
                        .and_then(|s| s.parse::<u32>().ok())
                    {
                        failed.push(i);
                    } else {
                        failed.push(u32::MAX);
                    }
                }
            }
            Err(_) => {
                eprintln!("colro: run exceeded its deadline; killing every process");
                for (_, pid) in &pids {
                    let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
                }
                bail!(
                    "run exceeded its deadline of {:?}",
                    deadline.duration_since(now)
                );
            }
        }
    }
    failed.retain(|&i| i != u32::MAX);
    failed.sort_unstable();
    Ok(failed)
}

/// Files the in-process mode writes, named and formatted as the processes'.
struct FileSink {
    truth: BufWriter<File>,
    agents: Vec<BufWriter<File>>,
    timing: Vec<BufWriter<File>>,
    error: Option<std::io::Error>,
}

impl FileSink {
    fn keep(&mut self, r: std::io::Result<()>) {
        if let Err(e) = r {
            self.error.get_or_insert(e);
        }
    }
}

impl Sink for FileSink {
    fn truth(&mut self, record: &TruthRecord) {
        let r = writeln!(self.truth, "{}", to_line(record));
        self.keep(r);
    }
    fn agent(&mut self, id: usize, record: &AgentRecord) {
        let r = writeln!(self.agents[id], "{}", to_line(record));
        self.keep(r);
    }
    fn timing(&mut self, id: usize, k: u64, planner_ns: u64) {
        let r = writeln!(self.timing[id], "{{\"k\":{k},\"planner_ns\":{planner_ns}}}");
        self.keep(r);
    }
}

fn in_process(settings: &Settings, out: &Path) -> Result<()> {
    let create = |name: String| -> Result<BufWriter<File>> {
        let p = out.join(name);
        Ok(BufWriter::new(
            File::create(&p).with_context(|| format!("creating {}", p.display()))?,
        ))
    };
    let n = settings.n();
    let mut sink = FileSink {
        truth: create("truth.jsonl".into())?,
        agents: (0..n)
            .map(|i| create(format!("agent-{i}.jsonl")))
            .collect::<Result<_>>()?,
        timing: (0..n)
            .map(|i| create(format!("agent-{i}.timing.jsonl")))
            .collect::<Result<_>>()?,
        error: None,
    };
    colro::inproc::run(
        settings,
        settings.launch.seed,
        msgs::SHARE_BYTES,
        &mut sink,
        &mut crate::batch::WallTimer,
    );
    if let Some(e) = sink.error.take() {
        return Err(e).context("writing traces");
    }
    sink.truth.flush()?;
    for w in sink.agents.iter_mut().chain(sink.timing.iter_mut()) {
        w.flush()?;
    }
    Ok(())
}

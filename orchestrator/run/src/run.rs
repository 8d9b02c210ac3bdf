//! `colro run`: validate the launch file, then either spawn target-sim and
//! one agent process per UAV (the default), or run the same step code in
//! this process (`--in-process`); then summarize the traces.

use msgs::transport::TARGET_SIM_NAME;
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use colro_core::config::Mode;
use colro_core::inproc::Sink;
use colro_core::settings::Settings;
use colro_core::trace::{AgentRecord, TimingRecord, TruthRecord, to_line};

use crate::hosts::{Part, Roles, parse_only};
use crate::supervise::supervise_part;
use colro_data::{EXIT_DEGRADED, EXIT_INTERRUPTED, files, report};

#[derive(Args, Debug)]
pub struct RunArgs {
    /// Launch file (TOML).
    pub launch: PathBuf,
    /// Run directory (default: runs/SCENARIO-MODE-seedN).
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
    /// Run id ([a-z0-9-], at most 24; default: unique per invocation; with
    /// --only, the one every host's part shares).
    #[arg(long)]
    pub run_id: Option<String>,
    /// Start only these processes of the run, on this host: `target-sim`,
    /// `agents=I`, `agents=A-B` (A to B, both included), comma-separated (e.g.
    /// `target-sim,agents=0-4`); the other hosts start the rest under the
    /// same --run-id, and `colro gather` joins the parts (docs/hosts.md).
    #[arg(long, value_name = "SPEC", requires = "run_id", conflicts_with_all = ["in_process", "plot"])]
    pub only: Option<String>,
    /// Respawn agents that die (as `restart = true` in the launch file).
    #[arg(long)]
    pub restart: bool,
    /// Pace the steps by the clock, one per `dt` of wall time (as
    /// `protocol.pacing = "realtime"`); the traces are the same.
    #[arg(long)]
    pub realtime: bool,
    /// Don't print the summary table (the run directory is still printed).
    #[arg(long, short)]
    pub quiet: bool,
    /// Print the summary as one JSON object on stdout instead of the table
    /// (everything else goes to stderr): `colro run … --json | jq .totals`.
    #[arg(long)]
    pub json: bool,
    /// Write the figures (`colro plot`) into RUN_DIR/figures at the end.
    #[arg(long)]
    pub plot: bool,
    /// Replace an earlier run in RUN_DIR (only a run's own files are
    /// removed; without it, a directory holding a run is refused).
    #[arg(long)]
    pub force: bool,
}

/// Read and validate the launch file with the command line's overrides.
pub fn load(args: &RunArgs) -> Result<Settings> {
    let mut sets = args.set.clone();
    if let Some(s) = args.seed {
        sets.push(format!("seed={s}"));
    }
    if let Some(m) = args.mode {
        sets.push(format!("mode=\"{}\"", m.as_str()));
    }
    if args.realtime {
        sets.push("protocol.pacing=\"realtime\"".into());
    }
    files::resolve(&args.launch, &sets)
}

pub fn run(args: RunArgs) -> Result<ExitCode> {
    let settings = load(&args)?;
    let l = &settings.launch;
    let roles = match &args.only {
        Some(spec) => parse_only(spec, settings.n())?,
        None => Roles::all(settings.n()),
    };
    if !args.in_process {
        let names = roles
            .agents
            .iter()
            .map(|&i| msgs::transport::agent_name(i))
            .chain(roles.target_sim.then(|| TARGET_SIM_NAME.to_string()));
        msgs::open::check_identities(&args.launch.display().to_string(), &settings, names)?;
    }
    // A run id is one run's: a live run under it (its iceoryx2 nodes) and
    // the two would talk to each other.
    let run_id = match &args.run_id {
        Some(r) => r.clone(),
        None => fresh_run_id(),
    };
    // One host's part of a run lives under the run's id, the same on every
    // host; a whole run under its scenario, mode and seed.
    let out = args.out.clone().unwrap_or_else(|| {
        if args.only.is_some() {
            PathBuf::from("runs").join(&run_id)
        } else {
            PathBuf::from(format!(
                "runs/{}-{}-seed{}",
                l.scenario,
                l.mode.as_str(),
                l.seed
            ))
        }
    });
    if !args.in_process {
        msgs::check_run_id(&run_id)
            .map_err(|e| colro_data::rundir::RunDirError::BadRunId(e.to_string()))?;
        // A part without target-sim joins a run whose other processes may
        // already be up (on this host too): that is the point of its id.
        // One that starts target-sim starts the run, so nothing may be live.
        if roles.target_sim {
            let (alive, _) = msgs::nodes_of(&run_id)?;
            if alive > 0 && args.only.is_some() {
                // Most likely another part's agents, started too early:
                // their ready was said before any target-sim could hear it.
                return Err(colro_data::Usage(format!(
                    "--run-id {run_id}: {alive} live process(es) of the run on this host already; \
                     the part with target-sim must start first, the other parts once it says \
                     target-sim is up (docs/hosts.md), or the id is another run's"
                ))
                .into());
            }
            if alive > 0 {
                return Err(colro_data::rundir::RunDirError::RunIdInUse { run_id, alive }.into());
            }
        }
    }
    // Held until the run ends: a second run into `out` refuses meanwhile.
    let _claim = colro_data::rundir::claim(&out, args.force)?;
    fs::write(out.join("launch.toml"), settings.to_toml()).context("writing launch.toml")?;
    let t0 = Instant::now();
    let outcome = if args.in_process {
        in_process(&settings, &out)?;
        None
    } else {
        let result = supervise_part(
            &settings,
            &out,
            &run_id,
            args.restart || settings.launch.restart,
            &roles,
        );
        // Our own processes have ended: the run's files go.
        files::clean(Some(&run_id), false)?;
        Some(result?)
    };
    if let Some(o) = &outcome {
        if o.interrupted {
            eprintln!(
                "colro: run interrupted; traces so far are in {}",
                out.display()
            );
            return Ok(ExitCode::from(EXIT_INTERRUPTED));
        }
        if let Some(why) = &o.sim_failure {
            bail!("{why}; traces so far are in {}", out.display());
        }
    }
    let failed = outcome
        .as_ref()
        .map(|o| o.failed.clone())
        .unwrap_or_default();
    let wall = t0.elapsed().as_secs_f64();
    if let (Some(spec), Some(o)) = (&args.only, &outcome) {
        let part = Part {
            run_id,
            only: spec.clone(),
            target_sim: roles.target_sim,
            agents: roles.agents.clone(),
            scenario: l.scenario.clone(),
            seed: l.seed,
            n: settings.n(),
            host: crate::hosts::host_name(),
            wall_s: wall,
            failed: failed.clone(),
            restarts: o.restarts.clone(),
            target_sim_exit: o.sim_exit,
        };
        return report_part(&part, &out, args.json, args.quiet);
    }
    let mut summary = report::summarize_dir(&out, &settings, args.in_process, Some(wall), &failed)?;
    summary.restarts = outcome
        .as_ref()
        .map(|o| o.restarts.clone())
        .unwrap_or_default();
    report::write(&out, &summary)?;
    if args.json {
        // stdout holds the JSON alone; the directory is in it, and said on
        // stderr too for the one reading the terminal.
        report::print_json(&summary, &out)?;
        eprintln!("run directory: {}", out.display());
    } else {
        if !args.quiet {
            report::print(&summary);
        }
        // Even quiet, a run says where it went (the default --out is derived).
        println!("run directory: {}", out.display());
    }
    if args.plot {
        colro_plot::after_run(&out, args.quiet, args.json);
    }
    Ok(if summary.lost_agents.is_empty() && failed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_DEGRADED)
    })
}

/// The end of one host's part: `part.json`, and what this part can say on
/// its own (its processes' ends, its traces' lengths). Whether the run was
/// whole is `colro gather`'s to say. Exit 3 if one of its processes failed
/// or target-sim lost an agent.
fn report_part(part: &Part, out: &Path, json: bool, quiet: bool) -> Result<ExitCode> {
    part.write(out)?;
    let records = |name: &str| -> usize {
        fs::read_to_string(out.join(name)).map_or(0, |t| t.lines().count())
    };
    if json {
        let text = serde_json::to_string(part).context("serializing part.json")?;
        println!("{text}");
    } else if !quiet {
        println!(
            "colro run --only {}: {}  seed {}  run {}  wall {:.2} s",
            part.only, part.scenario, part.seed, part.run_id, part.wall_s
        );
        if let Some(code) = part.target_sim_exit {
            println!(
                "  target-sim  exit {code}  {} step(s) in truth.jsonl",
                records("truth.jsonl")
            );
        }
        for &i in &part.agents {
            let state = if part.failed.contains(&(i as u32)) {
                "failed"
            } else {
                "ok"
            };
            println!(
                "  agent {i:<4}  {state:<6}  {} record(s) in agent-{i}.jsonl",
                records(&format!("agent-{i}.jsonl"))
            );
        }
    }
    let say = format!(
        "run directory: {} (one part of run {}: gather it with the other hosts' parts, `colro gather`)",
        out.display(),
        part.run_id
    );
    if json {
        eprintln!("{say}");
    } else {
        println!("{say}");
    }
    let sim_ok = part.target_sim_exit.is_none_or(|c| c == 0);
    Ok(if part.failed.is_empty() && sim_ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_DEGRADED)
    })
}

pub fn fresh_run_id() -> String {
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
        let r = writeln!(
            self.timing[id],
            "{}",
            to_line(&TimingRecord::planner(k, planner_ns))
        );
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
    // Lockstep or realtime: the pacer knows which.
    colro_core::inproc::run(
        settings,
        settings.launch.seed,
        msgs::WIRE_SIZES,
        &mut sink,
        &mut crate::batch::PacedTimer::new(settings),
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

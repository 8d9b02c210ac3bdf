//! `colro`: runs a swarm from a launch file and reports on it.
//!
//! Exit codes (also in docs/protocol.md):
//! * 0 — the run finished and every process exited cleanly;
//! * 1 — an error (I/O, iceoryx2, a process that could not start);
//! * 2 — bad arguments or a bad launch file (nothing was started);
//! * 3 — the run finished but an agent was lost or a process failed (a
//!   `--only` part: one of its processes failed or its target-sim lost an
//!   agent; `gather`: the gathered run lost an agent);
//! * `colro agent` and `colro target-sim` exit with their process's own
//!   codes (docs/protocol.md), and 2 for bad input;
//! * 130 — interrupted (SIGINT or SIGTERM): every child ended, shared memory removed.

use colro_data::{EXIT_BAD_INPUT, EXIT_ERROR, Usage, files, inspect, report, rundir};
use colro_run::{gather, hosts, run};
use colro_study::{bench, bench_step, compare, figures, mc, merge, shard, studydir, sweep};

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context as _, Result};
use clap::{CommandFactory, Parser, Subcommand};

/// What `colro --help` ends with: the exit codes, as the README gives them.
const EXIT_CODES: &str = "Exit codes: 0 success; 1 error; 2 bad arguments or launch file \
(nothing started); 3 the run finished but an agent was lost or a process failed (gather: the \
gathered run lost an agent; a --only part: one of its processes failed or its target-sim lost \
an agent). The agents' and target-sim's own codes: docs/protocol.md.";

#[derive(Parser)]
#[command(
    name = "colro",
    version,
    about = "Decentralized UAV-swarm target tracking (COLRO / NBO)",
    after_help = EXIT_CODES
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Each subcommand's examples (`--help`, after the options): real command
// lines that work from the project root, in this order (later ones read
// what earlier ones wrote); tests/tests/e2e/cli.rs runs their `colro` part.
const RUN_EXAMPLES: &str = "\
Examples:
  $ colro run launch/single-3uav.toml --out runs/demo
  $ colro run launch/single-3uav.toml --out runs/central --mode centralized --in-process -q
  $ colro run launch/multi-5uav-3tgt.toml --out runs/multi --set steps=40 --set planner.p=0.05 --plot
  $ colro run launch/single-3uav.toml --out runs/demo --force --json | jq .totals.rmse_position_m";
const SWEEP_EXAMPLES: &str = "\
Examples:
  $ colro sweep launch/single-3uav.toml --p 0.01,0.2,1 --seeds 2 --set steps=50 --out runs/sweep
  $ colro sweep launch/single-3uav.toml --p 0.2 --seeds 1 --set planner.solver=pso --set steps=50 --out runs/sweep-pso --threads 1
  $ colro sweep launch/single-3uav.toml --p 0.2,1 --seeds 1 --set steps=20 --out runs/sweep-json --json | jq .points
  $ colro sweep launch/single-3uav.toml --loss 0,0.5 --seeds 1 --set steps=20 --out runs/sweep-loss";
const MC_EXAMPLES: &str = "\
Examples:
  $ colro monte-carlo launch/mc-dp-vs-pso.toml --runs 6 --set steps=30 --out runs/mc
  $ colro monte-carlo launch/mc-dp-vs-pso.toml --runs 6 --set steps=20 --solvers dp --out runs/mc-dp -q
  $ colro monte-carlo launch/mc-dp-vs-pso.toml --runs 6 --set steps=20 --out runs/mc-json --json | jq .paired
  (paper III-C, Fig. 13: `--runs 100` and the file's own 100 steps)";
const MERGE_EXAMPLES: &str = "\
Examples:
  $ colro monte-carlo launch/mc-dp-vs-pso.toml --runs 4 --set steps=20 --shard 1/2 --out runs/mc-1 -q
  $ colro monte-carlo launch/mc-dp-vs-pso.toml --runs 4 --set steps=20 --shard 2/2 --out runs/mc-2 -q
  $ colro merge runs/mc-1 runs/mc-2 --out runs/mc-all
  (docs/cluster.md: the sharding rule and a Slurm job array)";
// One run over two hosts, here on one: the part with target-sim first
// (its agents' peers may start once it says target-sim is up).
const GATHER_EXAMPLES: &str = "\
Examples:
  $ colro run launch/single-3uav.toml --only target-sim,agents=0-1 --run-id flight-1 --out runs/host-a &
  $ colro run launch/single-3uav.toml --only agents=2 --run-id flight-1 --out runs/host-b
  $ wait && colro gather runs/host-a runs/host-b --out runs/flight-1
  (once every part has ended; on two computers: each part's directory copied to one, then gathered; docs/hosts.md)";
// The processes of one run started by hand: target-sim first (it prints
// READY), then the agents, each on any host, all with the same run id.
const ROLE_EXAMPLES: &str = "\
Examples:
  $ colro target-sim --launch launch/single-3uav.toml --run-id flight-2 &
  $ colro agent --launch launch/single-3uav.toml --id 0 --run-id flight-2 &
  $ colro agent --launch launch/single-3uav.toml --id 1 --run-id flight-2 &
  $ colro agent --launch launch/single-3uav.toml --id 2 --run-id flight-2
  (each writes into runs/flight-2; on several computers, `colro run --only` and `colro gather`: docs/hosts.md)";
const SUMMARY_EXAMPLES: &str = "\
Examples:
  $ colro summary runs/demo
  $ colro summary runs/demo --json | jq .totals.link_duty";
const INSPECT_EXAMPLES: &str = "\
Examples:
  $ colro inspect runs/demo
  $ colro inspect runs/demo --agent 1 --steps 10..20
  $ colro inspect runs/demo --steps 100.. --json | jq .totals";
const PLOT_EXAMPLES: &str = "\
Examples:
  $ colro plot runs/demo
  $ colro plot runs/demo --baseline runs/central --out runs/demo/vs-central
  $ colro plot runs/sweep
  $ colro plot runs/mc";
const CLEAN_EXAMPLES: &str = "\
Examples:
  $ colro clean --dry-run
  $ colro clean
  $ colro clean --run-id r1a2b-3c4d";
const COMPLETIONS_EXAMPLES: &str = "\
Examples:
  $ source <(colro completions bash)
  $ colro completions fish | source
  $ mkdir -p ~/.zfunc && colro completions zsh > ~/.zfunc/_colro
  (bash and fish: this shell only; zsh: add `fpath+=~/.zfunc` before `compinit` in ~/.zshrc)";

#[derive(Subcommand)]
enum Command {
    /// Run one scenario: target-sim and one agent process per UAV over iceoryx2
    /// (with --only, this host's share of them).
    #[command(after_help = RUN_EXAMPLES)]
    Run(run::RunArgs),
    /// Join the part directories of one run over several hosts (`run --only`)
    /// into one run directory.
    #[command(after_help = GATHER_EXAMPLES)]
    Gather(gather::GatherArgs),
    /// One UAV process, started by hand (what `colro run` starts per UAV).
    #[command(after_help = ROLE_EXAMPLES)]
    Agent(hosts::AgentCmd),
    /// The ground-truth and sensing process, started by hand (what `colro run`
    /// starts first).
    #[command(after_help = ROLE_EXAMPLES)]
    TargetSim(hosts::TargetSimCmd),
    /// Remove the shared-memory files a killed run left behind.
    #[command(after_help = CLEAN_EXAMPLES)]
    Clean {
        /// Only this run id (default: every colro run's files).
        #[arg(long)]
        run_id: Option<String>,
        /// Say what would be removed, remove nothing.
        #[arg(long)]
        dry_run: bool,
    },
    /// Recompute and print the summary of an existing run directory.
    #[command(after_help = SUMMARY_EXAMPLES)]
    Summary {
        /// Run directory (as written by `colro run`).
        dir: PathBuf,
        /// Print the summary as one JSON object instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Per-agent, per-step table of a run's traces (or per-agent totals).
    #[command(after_help = INSPECT_EXAMPLES)]
    Inspect(inspect::InspectArgs),
    /// PNG figures of a run, a Monte Carlo study or a sweep (paper Figs. 3–13).
    #[command(after_help = PLOT_EXAMPLES)]
    Plot(figures::PlotArgs),
    /// Runs over p and seeds, in process: sweep.csv, the Pareto front and its check.
    #[command(after_help = SWEEP_EXAMPLES)]
    Sweep(sweep::SweepArgs),
    /// Two sweeps (e.g. one per solver) on the same seeds, compared run by run per p; or a run against a baseline run of the same truth.
    Compare(compare::CompareArgs),
    /// N seeded runs per solver, in process: runs.csv, summary.json with the
    /// paired Wilcoxon test (paper III-C, Fig. 13).
    #[command(after_help = MC_EXAMPLES)]
    MonteCarlo(mc::McArgs),
    /// Join the shard directories of a `monte-carlo` or `sweep` run with
    /// `--shard K/N` into the files the whole study writes.
    #[command(after_help = MERGE_EXAMPLES)]
    Merge(shard::MergeArgs),
    /// Benchmarks: `bench planner` times the solvers and measures their gaps;
    /// `bench step` the step protocol over real processes.
    Bench(bench::BenchArgs),
    /// Print a shell completion script for colro (to stdout).
    #[command(after_help = COMPLETIONS_EXAMPLES)]
    Completions {
        /// The shell to complete in.
        shell: clap_complete::Shell,
    },
    /// The echo process of `bench step`'s publish→wake ping.
    #[command(hide = true)]
    BenchEcho(bench_step::EchoArgs),
}

/// The command line the completion scripts know: the parser's own, without
/// the hidden `bench-echo`, which clap_complete would offer (it does not
/// skip hidden subcommands, clap#1335). clap has no
/// way to remove a subcommand, so the root is assembled anew from the
/// parser's arguments and visible subcommands: nothing is restated.
fn completion_command() -> clap::Command {
    let full = Cli::command();
    clap::Command::new("colro")
        .version(env!("CARGO_PKG_VERSION"))
        .args(full.get_arguments().cloned())
        .subcommands(full.get_subcommands().filter(|c| !c.is_hide_set()).cloned())
}

/// A `--set` whose value has no `=` (`--set steps 50`): clap would name
/// only the stray `50`.
fn set_without_value() -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.windows(2)
        .find(|w| w[0] == "--set" && !w[1].contains('='))
        .map(|w| w[1].clone())
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            let usage = !matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion);
            if let (true, Some(key)) = (usage, set_without_value()) {
                let form = colro_core::settings::set_form(&key);
                eprintln!("colro: error: --set {key}: {form}");
                return ExitCode::from(2);
            }
            e.exit()
        }
    };
    let result: Result<ExitCode> = match cli.command {
        Command::Run(args) => run::run(args),
        Command::Clean { run_id, dry_run } => {
            files::clean(run_id.as_deref(), dry_run).map(|done| {
                done.print(dry_run);
                ExitCode::SUCCESS
            })
        }
        Command::Gather(args) => gather::gather(args),
        Command::Summary { dir, json } => hosts::refuse_part(&dir)
            .and_then(|_| report::print_existing(&dir, json))
            .map(|_| ExitCode::SUCCESS),
        Command::Inspect(args) => hosts::refuse_part(&args.dir)
            .and_then(|_| inspect::run(args))
            .map(|_| ExitCode::SUCCESS),
        Command::Plot(args) => hosts::refuse_part(&args.dir)
            .and_then(|_| figures::run(args))
            .map(|_| ExitCode::SUCCESS),
        Command::Sweep(args) => sweep::run(args).map(|_| ExitCode::SUCCESS),
        Command::Compare(args) => compare::run(args).map(|_| ExitCode::SUCCESS),
        Command::MonteCarlo(args) => mc::run(args).map(|_| ExitCode::SUCCESS),
        Command::Merge(args) => merge::merge(args).map(|_| ExitCode::SUCCESS),
        Command::Bench(args) => bench::run(args).map(|_| ExitCode::SUCCESS),
        Command::BenchEcho(args) => bench_step::echo(args).map(|_| ExitCode::SUCCESS),
        Command::Completions { shell } => {
            // Into memory first: clap_complete panics on a failed write (a
            // closed pipe); ours is an error like any other.
            let mut script = Vec::new();
            clap_complete::generate(shell, &mut completion_command(), "colro", &mut script);
            std::io::stdout()
                .write_all(&script)
                .context("writing the completion script")
                .map(|_| ExitCode::SUCCESS)
        }
        Command::Agent(cmd) => hosts::agent(cmd),
        Command::TargetSim(cmd) => hosts::target_sim(cmd),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("colro: error: {e:#}");
            if e.downcast_ref::<colro_core::config::ConfigError>()
                .is_some()
                || e.downcast_ref::<rundir::RunDirError>().is_some()
                || e.downcast_ref::<studydir::StudyDirError>().is_some()
                || matches!(
                    e.downcast_ref::<msgs::BusError>(),
                    Some(msgs::BusError::RunId(_))
                )
                || e.downcast_ref::<Usage>().is_some()
            {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::from(EXIT_ERROR)
            }
        }
    }
}

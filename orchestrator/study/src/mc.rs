//! `colro monte-carlo LAUNCH --runs N`: the paper's solver study (III-C,
//! Fig. 13). Every solver runs the same N seeds — run r uses seed = launch
//! seed + r for every solver, so truth and sensor noise (which depend on the
//! seed alone) are common random numbers and the solvers are compared pair
//! by pair. Runs go in process, in parallel over the cores.
//!
//! Writes `DIR/runs.csv` (one row per run and solver; `colro plot DIR` reads
//! it for Fig. 13), `DIR/summary.json` (per solver: mean and sd of each run's
//! average normed position error and RMSE, mean planning time and
//! evaluations; the smallest separation, the violations of d-safe and the
//! pooled link grant rate over the runs; a paired Wilcoxon signed-rank
//! test on the per-run errors
//! between each pair of solvers, `colro_data::stats`; the same test on each
//! quarter of the run, `phases`), `DIR/steps.csv` (per solver and step, the
//! mean over runs: [`crate::mc_time`]) and `DIR/launch.toml` (the resolved
//! launch file before the per-run seed and solver), and prints a short table.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use colro_core::config::{ConfigError, Solver};
use colro_core::metrics::{StepPoint, Summary};
use colro_core::settings::Settings;
use colro_data::stats::{mean, sd};
use serde::{Deserialize, Serialize};

use crate::shard;
use crate::share::Shard;
use crate::study::{self, Ran, Study};
use crate::studydir;
use colro_data::files::{float, opt_float, read_csv, write_csv};
use colro_data::paired::{Metric, Paired, p_cell, paired_tests};
use colro_data::report::{grant_pct, metres_cell, min_separation, pct_cell};
use colro_data::table::Table;
use colro_plot::time_fig::Quarter;
use colro_run::batch;

/// The command, as shard.json names the study.
pub const STUDY: &str = "monte-carlo";

#[derive(Args, Debug)]
pub struct McArgs {
    /// Launch file (TOML).
    pub launch: PathBuf,
    /// Runs per solver: seeds launch seed + 0, …, + N−1 (N from 1 to 1,000,000).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=colro_data::MAX_STUDY_RUNS))]
    pub runs: u64,
    /// Output directory (default: runs/SCENARIO-mc).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Solvers to compare, comma-separated (planner.solver values).
    #[arg(long, value_delimiter = ',', default_value = "dp,pso")]
    pub solvers: Vec<Solver>,
    /// Worker threads (default: the machine's cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub threads: Option<u64>,
    /// Override any launch-file key for every run, e.g. `--set steps=50`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Don't print the table.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print summary.json's object (with the output directory as `out`) on
    /// stdout and nothing else; the table and notes go to stderr.
    #[arg(long)]
    pub json: bool,
    /// Run only the K-th of N shares (K from 1 to N): run r (0-based, every
    /// solver's) is share (r mod N) + 1's, with the seed and settings the
    /// whole study gives it. Writes the runs' rows and shard.json instead
    /// of the study's files; `colro merge` joins the N directories into them.
    #[arg(long, value_name = "K/N", value_parser = crate::share::parse_shard)]
    pub shard: Option<Shard>,
    #[command(flatten)]
    pub start: studydir::StartArgs,
}

/// One line of runs.csv: one run of one solver (its summary's totals). The
/// fields are the columns, in order; `colro plot` reads them by name.
/// Columns added later go at the end, `#[serde(default)]` for older files.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    pub solver: Solver,
    pub run: u64,
    pub seed: u64,
    #[serde(serialize_with = "float")]
    pub mean_error_m: f64,
    #[serde(serialize_with = "float")]
    pub rmse_position_m: f64,
    #[serde(serialize_with = "float")]
    pub mean_trace_position_m2: f64,
    #[serde(serialize_with = "float")]
    pub link_duty: f64,
    pub messages_sent: u64,
    #[serde(serialize_with = "float")]
    pub energy_used: f64,
    #[serde(serialize_with = "float")]
    pub planner_median_us: f64,
    #[serde(serialize_with = "float")]
    pub planner_p99_us: f64,
    #[serde(serialize_with = "float")]
    pub evaluations_mean: f64,
    /// The closest two UAVs came, m (`None`, an empty cell, with one UAV).
    #[serde(default, serialize_with = "opt_float")]
    pub min_separation_m: Option<f64>,
    /// Pair-steps under `uav.d-safe`.
    #[serde(default)]
    pub separation_violations: u64,
    /// Link requests in the beacons, and those that became active links.
    #[serde(default)]
    pub link_requests: u64,
    #[serde(default)]
    pub links_granted: u64,
    /// Mean per-agent GOSPA over every target (`Totals::gospa_m`) and the
    /// agents' means of its missed and false parts (m, m²); empty in
    /// studies from before them.
    #[serde(default, serialize_with = "opt_float")]
    pub gospa_m: Option<f64>,
    #[serde(default, serialize_with = "opt_float")]
    pub gospa_missed_m2: Option<f64>,
    #[serde(default, serialize_with = "opt_float")]
    pub gospa_false_m2: Option<f64>,
    /// Unknown association: ID switches, track losses and false-track
    /// steps summed over the agents (`Totals::tracking`); empty otherwise.
    #[serde(default)]
    pub id_switches: Option<u64>,
    #[serde(default)]
    pub track_losses: Option<u64>,
    #[serde(default)]
    pub false_track_steps: Option<u64>,
}

/// One run of one solver as the study's files need it: its runs.csv row,
/// and what summary.json and steps.csv take beyond it.
#[derive(Clone, Debug)]
pub struct McRun {
    pub row: RunRow,
    pub lost_agents: usize,
    pub by_step: Vec<StepPoint>,
}

impl McRun {
    fn of(solver: Solver, run: u64, o: &batch::Outcome) -> McRun {
        McRun {
            row: RunRow::from_summary(solver, run, &o.summary),
            lost_agents: o.summary.lost_agents.len(),
            by_step: o.by_step.clone(),
        }
    }
}

/// In the journal: the runs.csv row and the steps as shard-steps.csv
/// lines, floats as those tables write them.
impl studydir::Journaled for McRun {
    fn to_journal(&self) -> Result<serde_json::Value> {
        let steps = self
            .by_step
            .iter()
            .map(|p| studydir::csv_line(&ShardStep::of(&self.row, p)))
            .collect::<Result<Vec<_>>>()?;
        Ok(serde_json::json!({
            "row": studydir::csv_line(&self.row)?,
            "lost_agents": self.lost_agents,
            "steps": steps,
        }))
    }

    fn from_journal(v: &serde_json::Value) -> Result<McRun> {
        let text = |key: &str| {
            v.get(key)
                .and_then(|x| x.as_str())
                .ok_or_else(|| anyhow::anyhow!("no {key}"))
        };
        let row: RunRow = studydir::from_csv_line(text("row")?)?;
        let lost_agents = v
            .get("lost_agents")
            .and_then(|x| x.as_u64())
            .ok_or_else(|| anyhow::anyhow!("no lost_agents"))? as usize;
        let by_step = v
            .get("steps")
            .and_then(|x| x.as_array())
            .ok_or_else(|| anyhow::anyhow!("no steps"))?
            .iter()
            .map(|l| {
                let l = l
                    .as_str()
                    .ok_or_else(|| anyhow::anyhow!("a step not a line"))?;
                Ok(studydir::from_csv_line::<ShardStep>(l)?.point())
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(McRun {
            row,
            lost_agents,
            by_step,
        })
    }
}

/// A shard's shard-runs.csv line: a run's [`McRun::lost_agents`].
#[derive(Clone, Debug, Serialize, Deserialize)]
struct ShardRun {
    solver: Solver,
    run: u64,
    lost_agents: usize,
}

/// A shard's shard-steps.csv line: one [`StepPoint`] of a run. Floats as
/// Display writes them, which reads back to the same bits (NaN as `NaN`).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct ShardStep {
    solver: Solver,
    run: u64,
    k: u64,
    estimates: u64,
    #[serde(serialize_with = "float")]
    mean_error_m: f64,
    #[serde(serialize_with = "float")]
    mean_sq_error_m2: f64,
    #[serde(serialize_with = "float")]
    mean_trace_position_m2: f64,
    #[serde(serialize_with = "float")]
    active_links: f64,
}

impl ShardStep {
    fn of(row: &RunRow, p: &StepPoint) -> ShardStep {
        ShardStep {
            solver: row.solver,
            run: row.run,
            k: p.k,
            estimates: p.estimates,
            mean_error_m: p.mean_error_m,
            mean_sq_error_m2: p.mean_sq_error_m2,
            mean_trace_position_m2: p.mean_trace_position_m2,
            active_links: p.active_links,
        }
    }

    fn point(&self) -> StepPoint {
        StepPoint {
            k: self.k,
            estimates: self.estimates,
            mean_error_m: self.mean_error_m,
            mean_sq_error_m2: self.mean_sq_error_m2,
            mean_trace_position_m2: self.mean_trace_position_m2,
            active_links: self.active_links,
        }
    }
}

impl RunRow {
    pub fn from_summary(solver: Solver, run: u64, s: &Summary) -> RunRow {
        let t = &s.totals;
        RunRow {
            solver,
            run,
            seed: s.seed,
            mean_error_m: t.mean_error_m,
            rmse_position_m: t.rmse_position_m,
            mean_trace_position_m2: t.mean_trace_position_m2,
            link_duty: t.link_duty,
            messages_sent: t.messages_sent,
            energy_used: t.energy_used,
            planner_median_us: t.planner.median_us,
            planner_p99_us: t.planner.p99_us,
            evaluations_mean: t.planner.mean_evaluations,
            min_separation_m: t.min_separation_m,
            separation_violations: t.separation_violations,
            link_requests: t.link_requests,
            links_granted: t.links_granted,
            gospa_m: t.gospa_m,
            gospa_missed_m2: s.gospa_missed_false_m2().map(|p| p.0),
            gospa_false_m2: s.gospa_missed_false_m2().map(|p| p.1),
            id_switches: t.tracking.as_ref().map(|x| x.id_switches),
            track_losses: t.tracking.as_ref().map(|x| x.track_losses),
            false_track_steps: t.tracking.as_ref().map(|x| x.false_track_steps),
        }
    }
}

/// Mean and sample standard deviation over the runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanSd {
    pub mean: f64,
    pub sd: f64,
}

impl MeanSd {
    fn of(xs: &[f64]) -> Self {
        MeanSd {
            mean: mean(xs),
            sd: sd(xs),
        }
    }
}

/// One solver over all runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolverStats {
    pub solver: Solver,
    pub runs: usize,
    /// Each run's average normed position error (totals.mean_error_m), m.
    pub mean_error_m: MeanSd,
    pub rmse_position_m: MeanSd,
    pub mean_trace_position_m2: f64,
    pub link_duty: f64,
    pub messages_sent: f64,
    pub energy_used: f64,
    /// Mean over runs of each run's median planner wall time, µs.
    pub planner_median_us: f64,
    /// Mean over runs of each run's 99th-percentile planner time, µs.
    pub planner_p99_us: f64,
    /// Mean objective evaluations per decision.
    pub evaluations_mean: f64,
    /// Runs in which an agent was lost (none expected in process).
    pub runs_with_lost_agents: usize,
    /// The smallest of the runs' `min_separation_m`, m (null with one UAV
    /// and in studies from before it was recorded).
    #[serde(default)]
    pub min_separation_m: Option<f64>,
    /// Pair-steps under `uav.d-safe`, summed over the runs.
    #[serde(default)]
    pub separation_violations: u64,
    /// Link requests and grants summed over the runs, and the pooled grant
    /// rate, % (null without a request).
    #[serde(default)]
    pub link_requests: u64,
    #[serde(default)]
    pub links_granted: u64,
    #[serde(default)]
    pub link_grant_pct: Option<f64>,
}

/// Metric `m` of a run of `n` UAVs and `steps` steps whose eq. 4
/// weight was `p`.
fn metric_of(m: Metric, r: &RunRow, n: usize, steps: u64, p: f64) -> f64 {
    match m {
        Metric::MeanErrorM => r.mean_error_m,
        Metric::RmsePositionM => r.rmse_position_m,
        Metric::MeanTracePositionM2 => r.mean_trace_position_m2,
        Metric::EnergyUsed => r.energy_used,
        Metric::CostEq4 => cost_eq4(r, n, steps, p),
        // Not in [`Metric::ALL`]: runs.csv has no GOSPA.
        Metric::GospaConnectedM => f64::NAN,
    }
}

/// Eq. 4's stage cost as the run realized it, per UAV and step:
/// p·trace(P_pos) (the run's mean) + (1 − p)·f̃energy, where a UAV's
/// f̃energy counts both messages of each of its links, as the planner does;
/// summed over the UAVs that is twice the swarm's battery spent (each
/// message is paid once, by its sender).
fn cost_eq4(r: &RunRow, n: usize, steps: u64, p: f64) -> f64 {
    let per_uav_step = 2.0 * r.energy_used / (n as f64 * steps.max(1) as f64);
    p * r.mean_trace_position_m2 + (1.0 - p) * per_uav_step
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct McSummary {
    pub launch: String,
    pub scenario: String,
    pub base_seed: u64,
    pub runs: u64,
    pub steps: u64,
    pub n: usize,
    pub threads: usize,
    pub wall_s: f64,
    pub solvers: Vec<SolverStats>,
    pub paired: Vec<Paired>,
    /// The paired tests on the mean error over each quarter of the run.
    #[serde(default)]
    pub phases: Vec<crate::mc_time::Phase>,
}

fn solver_stats(solver: Solver, runs: &[&McRun]) -> SolverStats {
    let col = |f: &dyn Fn(&RunRow) -> f64| -> Vec<f64> { runs.iter().map(|r| f(&r.row)).collect() };
    let requests = runs.iter().map(|r| r.row.link_requests).sum();
    let granted = runs.iter().map(|r| r.row.links_granted).sum();
    SolverStats {
        solver,
        runs: runs.len(),
        mean_error_m: MeanSd::of(&col(&|r| r.mean_error_m)),
        rmse_position_m: MeanSd::of(&col(&|r| r.rmse_position_m)),
        mean_trace_position_m2: mean(&col(&|r| r.mean_trace_position_m2)),
        link_duty: mean(&col(&|r| r.link_duty)),
        messages_sent: mean(&col(&|r| r.messages_sent as f64)),
        energy_used: mean(&col(&|r| r.energy_used)),
        planner_median_us: mean(&col(&|r| r.planner_median_us)),
        planner_p99_us: mean(&col(&|r| r.planner_p99_us)),
        evaluations_mean: mean(&col(&|r| r.evaluations_mean)),
        runs_with_lost_agents: runs.iter().filter(|r| r.lost_agents > 0).count(),
        min_separation_m: min_separation(runs.iter().map(|r| r.row.min_separation_m)),
        separation_violations: runs.iter().map(|r| r.row.separation_violations).sum(),
        link_requests: requests,
        links_granted: granted,
        link_grant_pct: grant_pct(requests, granted),
    }
}

/// A bad command line, reported as a configuration error (exit code 2).
fn bad_arg(key: &str, reason: String) -> ConfigError {
    ConfigError::Invalid {
        file: "command line".into(),
        key: key.into(),
        reason,
        at: None,
    }
}

/// The validated settings of each solver (seed still the launch file's).
fn load_solvers(args: &McArgs, text: &str) -> Result<Vec<(Solver, Settings)>> {
    let file = args.launch.display().to_string();
    if args.solvers.is_empty() {
        return Err(bad_arg("--solvers", "no solver given".into()).into());
    }
    let mut out: Vec<(Solver, Settings)> = Vec::new();
    for &solver in &args.solvers {
        if out.iter().any(|(n, _)| *n == solver) {
            return Err(bad_arg("--solvers", format!("solver `{solver}` given twice")).into());
        }
        let mut sets = args.set.clone();
        sets.push(format!("planner.solver=\"{solver}\""));
        // The launch file checked with this solver (e.g. exhaustive's size
        // limit).
        let settings = colro_core::settings::parse(&file, text, &sets)
            .with_context(|| format!("--solvers: solver `{solver}`"))?;
        out.push((solver, settings));
    }
    Ok(out)
}

pub fn run(args: McArgs) -> Result<()> {
    let text = std::fs::read_to_string(&args.launch).map_err(|e| ConfigError::Parse {
        file: args.launch.display().to_string(),
        message: format!("cannot read: {e}"),
    })?;
    let base = colro_core::settings::parse(&args.launch.display().to_string(), &text, &args.set)?;
    msgs::open::check_built(&args.launch.display().to_string(), &text, &args.set, &base)?;
    let solvers = load_solvers(&args, &text)?;
    let base_seed = base.launch.seed;
    if base_seed.checked_add(args.runs - 1).is_none() {
        return Err(bad_arg(
            "--runs",
            format!("seed {base_seed} + {} runs overflows a u64", args.runs),
        )
        .into());
    }
    let scenario = base.launch.scenario.clone();
    let options = study::Options {
        out: args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("runs/{scenario}-mc"))),
        shard: args.shard,
        start: args.start.start(),
        threads: args
            .threads
            .map(|t| t as usize)
            .unwrap_or_else(batch::default_threads),
        json: args.json,
        quiet: args.quiet,
    };
    let args = McStudy {
        launch: args.launch.display().to_string(),
        scenario,
        base_seed,
        runs: args.runs,
        steps: base.launch.steps,
        n: base.n(),
        p: base.launch.planner.p,
        solvers: solvers.iter().map(|(n, _)| *n).collect(),
        sets: args.set.clone(),
        settings: base.to_toml(),
    };
    // Run r of every solver side by side, so that a study cut short still
    // has pairs, and the bar moves evenly.
    let mut jobs: Vec<Settings> = Vec::new();
    for r in 0..args.runs {
        for (_, s) in &solvers {
            let mut job = s.clone();
            job.launch.seed = base_seed + r;
            jobs.push(job);
        }
    }
    study::drive(&MonteCarlo { args, jobs }, &options)
}

/// The Monte Carlo study: run r of every solver, for r from 0 to `runs`.
pub struct MonteCarlo {
    args: McStudy,
    jobs: Vec<Settings>,
}

impl Study for MonteCarlo {
    const NAME: &'static str = STUDY;
    const COMMAND: &'static str = "colro monte-carlo";
    type Args = McStudy;
    type Result = McRun;

    fn args(&self) -> &McStudy {
        &self.args
    }

    fn jobs(&self) -> &[Settings] {
        &self.jobs
    }

    fn jobs_per_share(&self) -> usize {
        self.args.solvers.len()
    }

    fn result(&self, job: usize, o: &batch::Outcome) -> McRun {
        let k = self.args.solvers.len();
        McRun::of(self.args.solvers[job % k], (job / k) as u64, o)
    }

    /// launch.toml: the resolved launch file before each run's seed and
    /// solver.
    fn prepare(st: &McStudy, out: &Path) -> Result<()> {
        std::fs::write(out.join("launch.toml"), &st.settings).context("writing launch.toml")
    }

    fn write(
        st: &McStudy,
        out: &Path,
        runs: &[McRun],
        ran: Ran,
        json: bool,
        quiet: bool,
    ) -> Result<()> {
        let summary = write_study(out, st, ran.threads, ran.wall_s, runs, json, quiet)?;
        let lost: usize = summary
            .solvers
            .iter()
            .map(|s| s.runs_with_lost_agents)
            .sum();
        if lost > 0 {
            eprintln!("colro monte-carlo: warning: {lost} run(s) lost an agent (see runs.csv)");
        }
        Ok(())
    }

    /// Its runs' rows (runs.csv), and what summary.json and steps.csv need
    /// beyond them (shard-runs.csv, shard-steps.csv); no study aggregate,
    /// which needs every run.
    fn write_shard(out: &Path, runs: &[McRun]) -> Result<Vec<PathBuf>> {
        let rows: Vec<RunRow> = runs.iter().map(|r| r.row.clone()).collect();
        let lost: Vec<ShardRun> = runs
            .iter()
            .map(|r| ShardRun {
                solver: r.row.solver,
                run: r.row.run,
                lost_agents: r.lost_agents,
            })
            .collect();
        let steps: Vec<ShardStep> = runs
            .iter()
            .flat_map(|r| r.by_step.iter().map(|p| ShardStep::of(&r.row, p)))
            .collect();
        let paths = ["runs.csv", "shard-runs.csv", "shard-steps.csv"].map(|f| out.join(f));
        write_csv(&paths[0], &rows)?;
        write_csv(&paths[1], &lost)?;
        write_csv(&paths[2], &steps)?;
        Ok(paths.to_vec())
    }

    fn read_shards(st: &McStudy, dirs: &[PathBuf]) -> Result<Vec<McRun>> {
        let k = st.solvers.len();
        let steps = st.steps as usize;
        // A run's place in the study: run-major, solvers in order.
        let place = |solver: Solver, run: u64| -> Option<usize> {
            let si = st.solvers.iter().position(|s| *s == solver)?;
            (run < st.runs).then(|| run as usize * k + si)
        };
        let len = st.runs as usize * k;
        let rows = shard::in_order(
            shard::read_rows::<RunRow>(dirs, "runs.csv")?,
            len,
            |r| place(r.solver, r.run),
            "runs.csv",
        )?;
        let lost = shard::in_order(
            shard::read_rows::<ShardRun>(dirs, "shard-runs.csv")?,
            len,
            |r| place(r.solver, r.run),
            "shard-runs.csv",
        )?;
        let points = shard::in_order(
            shard::read_rows::<ShardStep>(dirs, "shard-steps.csv")?,
            len * steps,
            |p| {
                Some(
                    place(p.solver, p.run)? * steps
                        + usize::try_from(p.k).ok().filter(|&k| k < steps)?,
                )
            },
            "shard-steps.csv",
        )?;
        Ok(rows
            .into_iter()
            .zip(lost)
            .zip(points.chunks(steps.max(1)))
            .map(|((row, l), pts)| McRun {
                row,
                lost_agents: l.lost_agents,
                by_step: pts.iter().map(ShardStep::point).collect(),
            })
            .collect())
    }
}

/// What decides a study's runs and files: equal in every shard of one
/// study (shard.json's `args`), and all that merge needs besides the rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct McStudy {
    /// The launch file as given, the resolved settings (launch.toml), the
    /// `--set` overrides and the solvers compared.
    pub launch: String,
    pub settings: String,
    pub sets: Vec<String>,
    pub solvers: Vec<Solver>,
    pub scenario: String,
    pub base_seed: u64,
    pub runs: u64,
    pub steps: u64,
    pub n: usize,
    /// planner.p, for the realized eq. 4 cost.
    pub p: f64,
}

/// The study's files from its runs (run-major, solvers in order within a
/// run): runs.csv, steps.csv and summary.json; then the report. Both a
/// whole study and `colro merge` write through here.
fn write_study(
    out: &Path,
    st: &McStudy,
    threads: usize,
    wall_s: f64,
    runs: &[McRun],
    json: bool,
    quiet: bool,
) -> Result<McSummary> {
    let names = &st.solvers;
    let k = names.len();
    let rows: Vec<RunRow> = runs.iter().map(|r| r.row.clone()).collect();
    let csv_path = out.join("runs.csv");
    write_csv(&csv_path, &rows)?;

    // Runs alternate solvers run by run: solver si's are every k-th.
    let per_solver: Vec<Vec<&McRun>> = (0..k)
        .map(|si| runs.iter().skip(si).step_by(k).collect())
        .collect();
    let per_solver_steps: Vec<Vec<&[StepPoint]>> = per_solver
        .iter()
        .map(|v| v.iter().map(|r| r.by_step.as_slice()).collect())
        .collect();
    let steps_path = out.join("steps.csv");
    write_csv(
        &steps_path,
        &crate::mc_time::step_rows(names, &per_solver_steps, st.steps),
    )?;
    let mut paired = Vec::new();
    for m in Metric::ALL {
        let values: Vec<Vec<f64>> = per_solver
            .iter()
            .map(|v| {
                v.iter()
                    .map(|r| metric_of(m, &r.row, st.n, st.steps, st.p))
                    .collect()
            })
            .collect();
        paired.extend(paired_tests(names, m, &values));
    }
    let summary = McSummary {
        launch: st.launch.clone(),
        scenario: st.scenario.clone(),
        base_seed: st.base_seed,
        runs: st.runs,
        steps: st.steps,
        n: st.n,
        threads,
        wall_s,
        solvers: names
            .iter()
            .zip(&per_solver)
            .map(|(n, v)| solver_stats(*n, v))
            .collect(),
        paired,
        phases: crate::mc_time::phases(names, &per_solver_steps, st.steps),
    };
    let json_path = out.join("summary.json");
    std::fs::write(
        &json_path,
        colro_data::json::to_string_pretty(&summary)? + "\n",
    )
    .with_context(|| format!("writing {}", json_path.display()))?;
    let wrote = format!(
        "wrote {}, {}, {}",
        csv_path.display(),
        steps_path.display(),
        json_path.display()
    );
    colro_data::json::report_study(json, quiet, &table(&summary), &wrote, &summary, out)?;
    Ok(summary)
}

/// `colro plot` of a Monte Carlo directory: `mc-error.png` from runs.csv,
/// and `mc-error-time.png` from steps.csv when the study has one.
pub fn figures(dir: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    let csv = dir.join("runs.csv");
    let rows: Vec<RunRow> = read_csv(&csv)?;
    let mut groups: Vec<(Solver, Vec<f64>)> = Vec::new();
    for row in &rows {
        // A run without an estimate has a NaN error: not plotted.
        let e = row.mean_error_m;
        if !e.is_finite() {
            continue;
        }
        match groups.iter_mut().find(|(g, _)| *g == row.solver) {
            Some((_, v)) => v.push(e),
            None => groups.push((row.solver, vec![e])),
        }
    }
    if groups.is_empty() {
        bail!("{}: no run with a finite mean_error_m", csv.display());
    }
    let mut figs = vec![colro_plot::study::monte_carlo(&groups, dir, out)?];
    if dir.join("steps.csv").is_file() {
        figs.push(over_time(dir, out)?);
    }
    Ok(figs)
}

/// `mc-error-time.png` from steps.csv, with the quarters' paired tests
/// from summary.json when it is there and readable (the curves alone are
/// still worth drawing without them).
fn over_time(dir: &Path, out: &Path) -> Result<PathBuf> {
    let curves = crate::mc_time::curves(&dir.join("steps.csv"))?;
    let summary: Option<McSummary> = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok());
    let quarters: Vec<Quarter> = summary.as_ref().map_or(Vec::new(), |s| {
        s.phases
            .iter()
            .map(|ph| Quarter {
                from: ph.from,
                // a − b with a the first solver, as the difference curve.
                note: ph
                    .paired
                    .first()
                    .map(|p| format!("{:+.3} m, p {}", p.mean_difference, p_cell(&p.test))),
            })
            .collect()
    });
    colro_plot::time_fig::monte_carlo_over_time(
        &curves,
        summary.as_ref().map(|s| s.runs),
        &quarters,
        dir,
        out,
    )
}

/// The printed report.
pub fn table(s: &McSummary) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "colro monte-carlo: {}  {} runs (seeds {}–{})  {} steps  {} UAVs  wall {:.1} s on {} threads",
        s.scenario,
        s.runs,
        s.base_seed,
        s.base_seed + s.runs - 1,
        s.steps,
        s.n,
        s.wall_s,
        s.threads
    );
    let mut table = Table::new(&[
        ("solver", 11),
        ("err_mean_m", 10),
        ("err_sd", 8),
        ("rmse_mean", 9),
        ("rmse_sd", 8),
        ("plan_med_us", 11),
        ("plan_p99", 10),
        ("evals", 9),
        ("duty", 6),
        ("energy", 8),
        ("min_sep_m", 9),
        ("viol", 5),
        ("grant", 7),
    ]);
    for v in &s.solvers {
        table.row(&[
            &v.solver,
            &format!("{:.3}", v.mean_error_m.mean),
            &format!("{:.3}", v.mean_error_m.sd),
            &format!("{:.3}", v.rmse_position_m.mean),
            &format!("{:.3}", v.rmse_position_m.sd),
            &format!("{:.0}", v.planner_median_us),
            &format!("{:.0}", v.planner_p99_us),
            &format!("{:.0}", v.evaluations_mean),
            &format!("{:.3}", v.link_duty),
            &format!("{:.1}", v.energy_used),
            &metres_cell(v.min_separation_m),
            &v.separation_violations,
            &pct_cell(v.link_grant_pct),
        ]);
    }
    o += &table.finish();
    if !s.paired.is_empty() {
        let _ = writeln!(
            o,
            "paired Wilcoxon signed-rank tests (a − b per run; p two-sided; runs80: runs for 80 % power at the observed difference):"
        );
        let mut table = Table::new(&[
            ("a vs b", 11),
            ("metric", 22),
            ("mean diff", 11),
            ("sd diff", 10),
            ("a lower", 9),
            ("b lower", 9),
            ("z", 7),
            ("p", 10),
            ("runs80", 8),
        ]);
        for p in &s.paired {
            table.row(&[
                &format!("{} vs {}", p.a, p.b),
                &p.metric,
                &format!("{:+.4}", p.mean_difference),
                &format!("{:.4}", p.sd_difference),
                &format!("{}/{}", p.a_lower_runs, p.test.n),
                &format!("{}/{}", p.b_lower_runs, p.test.n),
                &format!("{:.2}", p.test.z),
                &p_cell(&p.test),
                &p.runs_for_power_80
                    .map_or_else(|| "-".to_string(), |n| n.to_string()),
            ]);
        }
        o += &table.finish();
    }
    o += &crate::mc_time::table(&s.phases);
    if s.paired
        .iter()
        .chain(s.phases.iter().flat_map(|p| &p.paired))
        .any(|p| p.test.exact)
    {
        let _ = writeln!(o, "(* exact p; otherwise the normal approximation)");
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use colro_core::metrics::{PlannerStats, Totals};
    use colro_data::stats::wilcoxon_signed_rank;

    /// A summary whose totals are what solver_stats pools; the rest zero.
    fn summary(
        seed: u64,
        sep: Option<f64>,
        violations: u64,
        requests: u64,
        granted: u64,
    ) -> Summary {
        Summary {
            scenario: "hand-made".into(),
            seed,
            mode: "colro".into(),
            steps: 10,
            steps_run: 10,
            n: 3,
            in_process: true,
            wall_s: Some(0.0),
            lost_agents: Vec::new(),
            restarts: Vec::new(),
            agents: Vec::new(),
            totals: Totals {
                rmse_position_m: 2.0,
                mean_error_m: 1.5,
                mean_trace_position_m2: 4.0,
                messages_sent: 2 * granted,
                energy_used: 0.5 * granted as f64,
                link_duty: 0.25,
                link_requests: requests,
                links_granted: granted,
                rejected: 0,
                missed: 0,
                shares_lost: 0,
                shares_late: 0,
                planner: PlannerStats {
                    name: "dp".into(),
                    median_us: 400.0,
                    p99_us: 900.0,
                    mean_evaluations: 180.0,
                    deadline_misses: 0,
                },
                min_separation_m: sep,
                separation_violations: violations,
                safety_bound: 0,
                safety_unmet: 0,
                gospa_m: None,
                gospa_connected_m: None,
                swarm_gospa: None,
                mean_nees_position: None,
                tracking: None,
            },
            targets: Vec::new(),
            communication_cost_by_step: Vec::new(),
        }
    }

    /// A summary's run, as solver_stats takes it.
    fn run_of(s: &Summary) -> McRun {
        McRun {
            row: RunRow::from_summary(Solver::Dp, 0, s),
            lost_agents: s.lost_agents.len(),
            by_step: Vec::new(),
        }
    }

    #[test]
    fn solver_stats_pool_separation_violations_and_grants() {
        // Run 0: closest approach 22.5 m, no violation, 30 of 40 requests
        // granted (75 %); run 1: 17.75 m, 2 pair-steps under d-safe, 20 of
        // 20 (100 %). Over the runs: min 17.75 m, 0 + 2 = 2 violations,
        // and (30 + 20)/(40 + 20) = 50/60 = 83.33… % pooled, not the mean
        // of the rates (87.5 %).
        let (a, b) = (
            summary(1, Some(22.5), 0, 40, 30),
            summary(2, Some(17.75), 2, 20, 20),
        );
        let v = solver_stats(Solver::Dp, &[&run_of(&a), &run_of(&b)]);
        assert_eq!(v.min_separation_m, Some(17.75));
        assert_eq!(v.separation_violations, 2);
        assert_eq!((v.link_requests, v.links_granted), (60, 50));
        assert!((v.link_grant_pct.unwrap() - 250.0 / 3.0).abs() < 1e-12);
        assert!(
            table(&McSummary {
                launch: "x".into(),
                scenario: "hand-made".into(),
                base_seed: 1,
                runs: 2,
                steps: 10,
                n: 3,
                threads: 1,
                wall_s: 0.0,
                solvers: vec![v],
                paired: Vec::new(),
                phases: Vec::new(),
            })
            .contains("17.75     2  83.3 %")
        );
        // One UAV (no separation) and no request: nothing to pool.
        let c = summary(3, None, 0, 0, 0);
        let v = solver_stats(Solver::Dp, &[&run_of(&c)]);
        assert_eq!((v.min_separation_m, v.link_grant_pct), (None, None));
    }

    #[test]
    fn run_rows_round_trip_through_runs_csv() {
        let mut a = RunRow::from_summary(
            Solver::Dp,
            0,
            &summary(1, Some(20.019_950_149_657_57), 3, 139, 120),
        );
        a.link_duty = 0.231_111_111_111_111_1;
        a.gospa_m = Some(5.5);
        a.gospa_missed_m2 = Some(312.5);
        a.gospa_false_m2 = Some(0.0);
        a.id_switches = Some(3);
        a.track_losses = Some(2);
        a.false_track_steps = Some(41);
        let b = RunRow::from_summary(Solver::Pso, 0, &summary(1, None, 0, 0, 0));
        assert_eq!(
            (
                a.seed,
                a.separation_violations,
                a.link_requests,
                a.links_granted
            ),
            (1, 3, 139, 120)
        );
        let dir = scratch("rows");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("runs.csv");
        write_csv(&path, &[a.clone(), b.clone()]).unwrap();
        assert_eq!(read_csv::<RunRow>(&path).unwrap(), vec![a, b]);
        // The bytes runs.csv had when it was written with format!: the
        // columns in their order, and floats as Display writes them (from
        // summary(): 2·120 messages, 0.5·120 = 60 energy, 2.0 as `2`).
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "solver,run,seed,mean_error_m,rmse_position_m,mean_trace_position_m2,\
             link_duty,messages_sent,energy_used,planner_median_us,planner_p99_us,\
             evaluations_mean,min_separation_m,separation_violations,\
             link_requests,links_granted,gospa_m,gospa_missed_m2,gospa_false_m2,\
             id_switches,track_losses,false_track_steps\n\
             dp,0,1,1.5,2,4,0.2311111111111111,240,60,400,900,180,20.01995014965757,3,139,120,\
             5.5,312.5,0,3,2,41\n\
             pso,0,1,1.5,2,4,0.25,0,0,400,900,180,,0,0,0,,,,,,\n"
        );
        // A study from before the last four columns still reads.
        std::fs::write(
            &path,
            "solver,run,seed,mean_error_m,rmse_position_m,mean_trace_position_m2,\
             link_duty,messages_sent,energy_used,planner_median_us,planner_p99_us,\
             evaluations_mean\ndp,0,1,1.5,2,4,0.25,240,60,400,900,180\n",
        )
        .unwrap();
        let old = read_csv::<RunRow>(&path).unwrap();
        assert_eq!((old[0].seed, old[0].min_separation_m), (1, None));
        assert_eq!((old[0].gospa_m, old[0].id_switches), (None, None));
        assert_eq!((old[0].link_requests, old[0].links_granted), (0, 0));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_seed_above_2_pow_53_round_trips_exactly() {
        // 2^53 + 1 is the first integer an f64 cannot hold (it rounds to
        // 2^53): read through f64, as runs.csv and sweep.csv once were, it
        // came back as 9007199254740992.
        let big: u64 = (1 << 53) + 1;
        assert_eq!(big, 9_007_199_254_740_993);
        assert_ne!(big as f64 as u64, big);
        let mut a = RunRow::from_summary(Solver::Dp, 0, &summary(big, Some(20.5), 0, 4, 2));
        a.run = big - 1;
        let dir = scratch("big-seed");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("runs.csv");
        write_csv(&path, std::slice::from_ref(&a)).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.contains(",9007199254740992,9007199254740993,"),
            "{text}"
        );
        let back = read_csv::<RunRow>(&path).unwrap();
        assert_eq!((back[0].run, back[0].seed), (big - 1, big));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_bad_cell_is_named_by_file_line_and_column() {
        let dir = scratch("bad-cell");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("runs.csv");
        let head = "solver,run,seed,mean_error_m,rmse_position_m,mean_trace_position_m2,\
                    link_duty,messages_sent,energy_used,planner_median_us,planner_p99_us,\
                    evaluations_mean\n";
        let good = "dp,0,1,1.5,2,4,0.25,240,60,400,900,180\n";
        // Line 3: a seed that is not a u64 (negative), then a short line.
        std::fs::write(
            &path,
            format!("{head}{good}dp,1,-2,1.5,2,4,0.25,240,60,400,900,180\n"),
        )
        .unwrap();
        let e = format!("{:#}", read_csv::<RunRow>(&path).unwrap_err());
        assert!(e.contains("runs.csv:3: `seed` = `-2`"), "{e}");
        std::fs::write(&path, format!("{head}{good}dp,1,2\n")).unwrap();
        let e = format!("{:#}", read_csv::<RunRow>(&path).unwrap_err());
        assert!(e.contains("runs.csv:3: 3 fields, the header has 12"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_summary_from_before_the_safety_fields_still_reads() {
        // time_fig.rs reads summary.json back: the new fields are optional.
        let v = solver_stats(Solver::Dp, &[&run_of(&summary(1, Some(30.0), 1, 4, 2))]);
        let mut json = serde_json::to_value(&v).unwrap();
        let obj = json.as_object_mut().unwrap();
        for k in [
            "min_separation_m",
            "separation_violations",
            "link_requests",
            "links_granted",
            "link_grant_pct",
        ] {
            assert!(obj.remove(k).is_some(), "{k}");
        }
        let old: SolverStats = serde_json::from_value(json).unwrap();
        assert_eq!((old.min_separation_m, old.separation_violations), (None, 0));
        assert_eq!(old.link_grant_pct, None);
    }

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: McArgs,
    }

    fn launch() -> String {
        format!(
            "{}/../../launch/single-3uav.toml",
            env!("CARGO_MANIFEST_DIR")
        )
    }

    fn parse(extra: &[&str]) -> std::result::Result<McArgs, clap::Error> {
        let l = launch();
        let mut argv = vec!["colro", l.as_str()];
        argv.extend_from_slice(extra);
        Cli::try_parse_from(argv).map(|c| c.args)
    }

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("colro-mc-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// One column of runs.csv's rows, per solver in run order.
    fn column(rows: &[RunRow], m: Metric) -> Vec<(Solver, Vec<f64>)> {
        let mut out: Vec<(Solver, Vec<f64>)> = Vec::new();
        for r in rows {
            let v = match m {
                Metric::MeanErrorM => r.mean_error_m,
                Metric::RmsePositionM => r.rmse_position_m,
                Metric::MeanTracePositionM2 => r.mean_trace_position_m2,
                Metric::EnergyUsed => r.energy_used,
                Metric::CostEq4 | Metric::GospaConnectedM => {
                    panic!("{m} is not a column of runs.csv")
                }
            };
            match out.iter_mut().find(|(s, _)| *s == r.solver) {
                Some((_, col)) => col.push(v),
                None => out.push((r.solver, vec![v])),
            }
        }
        out
    }

    #[test]
    fn small_study_writes_its_files_and_pairs_the_runs() {
        let out = scratch("small");
        let args = parse(&[
            "--runs",
            "3",
            "--solvers",
            "dp,pso",
            "--set",
            "steps=20",
            // A small swarm keeps the debug-build test quick.
            "--set",
            "planner.pso.particles=8",
            "--set",
            "planner.pso.iterations=5",
            "--threads",
            "2",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ])
        .unwrap();
        run(args).unwrap();

        let rows = read_csv::<RunRow>(&out.join("runs.csv")).unwrap();
        assert_eq!(rows.len(), 6);
        // Run r has seed launch seed (1) + r for both solvers.
        for row in &rows {
            assert_eq!(row.seed, 1 + row.run);
        }

        let s: McSummary =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!((s.runs, s.steps, s.n, s.base_seed), (3, 20, 3, 1));
        let names: Vec<Solver> = s.solvers.iter().map(|v| v.solver).collect();
        assert_eq!(names, [Solver::Dp, Solver::Pso]);
        for v in &s.solvers {
            assert_eq!(v.runs, 3);
            assert!(v.mean_error_m.mean.is_finite() && v.mean_error_m.mean > 0.0);
            assert!(v.mean_error_m.sd.is_finite() && v.mean_error_m.sd >= 0.0);
            assert!(
                v.rmse_position_m.mean >= v.mean_error_m.mean,
                "RMSE ≥ mean error"
            );
            assert!(v.planner_median_us > 0.0 && v.evaluations_mean > 0.0);
            assert_eq!(v.runs_with_lost_agents, 0);
        }
        // PSO's budget: 8 particles × 5 generations + 2 constant policies.
        assert_eq!(s.solvers[1].evaluations_mean, 42.0);
        // Each solver's separation, violations and grant rate are those of
        // its rows in runs.csv: the least, the sum, the pooled ratio.
        for v in &s.solvers {
            let mine: Vec<&RunRow> = rows.iter().filter(|r| r.solver == v.solver).collect();
            let least = mine
                .iter()
                .filter_map(|r| r.min_separation_m)
                .reduce(f64::min);
            assert!(least.is_some(), "three UAVs: a separation every run");
            assert_eq!(v.min_separation_m, least);
            let viol: u64 = mine.iter().map(|r| r.separation_violations).sum();
            assert_eq!(v.separation_violations, viol);
            let req: u64 = mine.iter().map(|r| r.link_requests).sum();
            let got: u64 = mine.iter().map(|r| r.links_granted).sum();
            assert_eq!((v.link_requests, v.links_granted), (req, got));
            assert_eq!(v.link_grant_pct, grant_pct(req, got));
            assert!(got <= req);
        }
        // One pair, every metric, the paper's first.
        let metrics: Vec<Metric> = s.paired.iter().map(|p| p.metric).collect();
        assert_eq!(metrics, Metric::ALL);
        let p = &s.paired[0];
        assert_eq!((p.a, p.b, p.test.n), (Solver::Dp, Solver::Pso, 3));
        // Each test is the test of the per-run values in runs.csv.
        for (k, &col) in Metric::ALL[..4].iter().enumerate() {
            let v = column(&rows, col);
            assert_eq!(
                s.paired[k].test,
                wilcoxon_signed_rank(&v[0].1, &v[1].1),
                "{col}"
            );
        }
        // cost_eq4 from the csv columns: p = 0.2 (the launch file), 3 UAVs,
        // 20 steps; a UAV's f̃energy counts both messages of its links, so
        // the swarm's is twice the battery spent.
        let tr = column(&rows, Metric::MeanTracePositionM2);
        let en = column(&rows, Metric::EnergyUsed);
        let cost = |k: usize| -> Vec<f64> {
            (0..3)
                .map(|r| 0.2 * tr[k].1[r] + 0.8 * 2.0 * en[k].1[r] / (3.0 * 20.0))
                .collect()
        };
        let c = &s.paired[4];
        let (ca, cb) = (cost(0), cost(1));
        let want: f64 = (0..3).map(|r| ca[r] - cb[r]).sum::<f64>() / 3.0;
        assert!((c.mean_difference - want).abs() <= 1e-12 * want.abs().max(1.0));
        assert_eq!(p.a_lower_runs + p.b_lower_runs, p.test.n_nonzero);
        // Three pairs can never be significant: the smallest exact
        // two-sided p with n′ = 3 is 2/8.
        assert!(p.test.exact && p.test.p_value >= 0.25 - 1e-12);

        // steps.csv: 20 steps per solver. Every agent has an estimate at
        // every step, so a run's mean error is the mean of its step means,
        // and (finite sums exchange) the mean over runs of runs.csv's
        // mean_error_m is the mean over k of steps.csv's mean_error_m.
        let st: Vec<crate::mc_time::StepsCsvRow> = read_csv(&out.join("steps.csv")).unwrap();
        assert_eq!(st.len(), 2 * 20);
        let err = column(&rows, Metric::MeanErrorM);
        for (name, per_run) in &err {
            let mine: Vec<_> = st.iter().filter(|r| r.solver == *name).collect();
            assert_eq!(mine.len(), 20);
            assert!(mine.iter().all(|r| r.runs == 3));
            let by_k: f64 = mine.iter().map(|r| r.mean_error_m).sum::<f64>() / 20.0;
            let by_run = per_run.iter().sum::<f64>() / 3.0;
            assert!(
                (by_k - by_run).abs() < 1e-9 * by_run,
                "{name}: {by_k} vs {by_run}"
            );
        }
        // Four quarters of 5 steps, each with the one pair's test.
        let spans: Vec<(u64, u64)> = s.phases.iter().map(|p| (p.from, p.to)).collect();
        assert_eq!(spans, [(0, 5), (5, 10), (10, 15), (15, 20)]);
        for ph in &s.phases {
            assert_eq!(ph.paired.len(), 1);
            assert_eq!(ph.paired[0].test.n, 3);
        }
        let _ = std::fs::remove_dir_all(&out);
    }

    #[test]
    fn paired_tests_on_a_known_case() {
        // Solver a below b in 9 of 10 runs: the differences a − b are
        // −1..−10 with +7 in place of −7, so W+ = 7, W− = 48; exact
        // P(W+ ≤ 7) = 19/1024 (subsets of 1..10 with sum ≤ 7: 1+1+1+2+2+3+4+5),
        // two-sided p = 38/1024.
        let b: Vec<f64> = (0..10).map(|_| 20.0).collect();
        let a: Vec<f64> = (1..=10)
            .map(|r| if r == 7 { 27.0 } else { 20.0 - r as f64 })
            .collect();
        let t = paired_tests(&[Solver::Dp, Solver::Pso], Metric::MeanErrorM, &[a, b]);
        assert_eq!((t[0].a_lower_runs, t[0].b_lower_runs), (9, 1));
        assert_eq!((t[0].test.w_plus, t[0].test.w_minus), (7.0, 48.0));
        assert!((t[0].test.p_value - 38.0 / 1024.0).abs() < 1e-15);
        assert!((t[0].mean_difference - (-55.0 + 14.0) / 10.0).abs() < 1e-12);
    }

    #[test]
    fn bad_input_is_a_config_error_or_a_clap_usage_error() {
        // runs = 0 and threads = 0: clap refuses them (exit code 2).
        for extra in [&["--runs", "0"][..], &["--runs", "2", "--threads", "0"]] {
            let Err(e) = parse(extra) else {
                panic!("{extra:?} accepted")
            };
            assert_eq!(e.exit_code(), 2, "{e}");
        }
        // An unknown solver: clap refuses it, naming the flag, the value
        // and the solvers there are.
        let Err(e) = parse(&["--runs", "1", "--solvers", "dp,bogus"]) else {
            panic!("--solvers dp,bogus accepted")
        };
        assert_eq!(e.exit_code(), 2, "{e}");
        let msg = e.to_string();
        assert!(
            msg.contains("invalid value 'bogus' for '--solvers")
                && msg.contains("[possible values: dp, pso, exhaustive, fixed]"),
            "{msg}"
        );
        // A repeated one: a ConfigError, which main maps to 2.
        let out = scratch("bad");
        let args = parse(&[
            "--runs",
            "1",
            "--solvers",
            "dp,dp",
            "--out",
            out.to_str().unwrap(),
        ])
        .unwrap();
        let e = run(args).unwrap_err();
        assert!(e.downcast_ref::<ConfigError>().is_some(), "{e:#}");
        assert!(
            format!("{e:#}").contains("solver `dp` given twice"),
            "{e:#}"
        );
        assert!(!out.join("runs.csv").exists(), "nothing ran");
        let _ = std::fs::remove_dir_all(&out);
    }

    #[test]
    fn metrics_are_named_in_the_files_as_their_columns() {
        // summary.json's `metric` is the runs.csv column (or cost_eq4), and
        // a name that is not a metric does not read.
        for m in Metric::ALL {
            assert_eq!(serde_json::to_value(m).unwrap(), m.as_str());
            assert_eq!(format!("{m}"), m.as_str());
        }
        assert_eq!(
            Metric::MeanTracePositionM2.as_str(),
            "mean_trace_position_m2"
        );
        let e = serde_json::from_str::<Metric>("\"mean_err\"").unwrap_err();
        assert!(e.to_string().contains("unknown variant `mean_err`"), "{e}");
    }
}

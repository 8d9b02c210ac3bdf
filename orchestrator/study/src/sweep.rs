//! `colro sweep LAUNCH --p …`: the trade-off of eq. 4 measured. Every p runs
//! over the same N seeds (seed = launch seed + s), in process and in
//! parallel, with the centralized and no-comm baselines on the same seeds as
//! reference points. Writes `sweep.csv` (one row per run), `sweep.json` (the
//! per-p means and whether they form a non-dominated front, the paper's
//! Pareto-optimality claim of section II-A3) and `pareto.png`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use colro_core::config::{ConfigError, Mode, Solver};
use colro_core::metrics::Summary;
use colro_core::metrics::null_nan;
use colro_core::settings::Settings;
use serde::{Deserialize, Serialize};

use crate::shard;
use crate::share::Shard;
use crate::study::{self, Ran, Study};
use crate::studydir;
#[cfg(test)]
use colro_data::files::read_csv;
use colro_data::files::{self, float, opt_float, write_csv};
use colro_data::paired::Metric;
use colro_data::report::{grant_pct, metres_cell, min_separation, pct_cell};
use colro_data::stats;
use colro_data::table::Table;
use colro_plot::study::ParetoPoint;
use colro_run::batch::{self, Outcome};

pub mod loss;

/// The command, as shard.json names the study.
pub const STUDY: &str = "sweep";

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// Launch file (TOML).
    pub launch: PathBuf,
    /// Weights p of eq. 4 to run, comma-separated, each in [0, 1].
    #[arg(
        long,
        value_delimiter = ',',
        value_parser = parse_p,
        default_value = "0.001,0.01,0.05,0.2,0.5,1"
    )]
    pub p: Vec<f64>,
    /// Sweep the link loss rate (`network.loss`, each in [0, 1]) at the
    /// launch file's p instead of p: writes loss.csv, loss.json and
    /// loss.png (docs/views.md, "Loss sweep").
    #[arg(long, value_delimiter = ',', value_parser = loss::parse_loss, conflicts_with = "p")]
    pub loss: Vec<f64>,
    /// Seeds per p: launch seed + 0, …, + N−1 (N from 1 to 1,000,000).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=colro_data::MAX_STUDY_RUNS))]
    pub seeds: u64,
    /// Output directory (default: runs/SCENARIO-sweep).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override any launch-file key for every run, e.g. `--set steps=50`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Worker threads (default: the machine's cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print sweep.json's object (with the output directory as `out`) on
    /// stdout and nothing else; the table and notes go to stderr.
    #[arg(long)]
    pub json: bool,
    /// Don't print the table.
    #[arg(long, short)]
    pub quiet: bool,
    /// Run only the K-th of N shares (K from 1 to N): job i (0-based, in
    /// sweep.csv's row order: each p's seeds in ascending p, then
    /// centralized's and no-comm's; with --loss, each rate's seeds in
    /// ascending rate, then no-comm's) is share (i mod N) + 1's, with the
    /// seed and settings the whole sweep gives it. Writes the runs' rows
    /// (sweep.csv or loss.csv) and shard.json instead of the sweep's files;
    /// `colro merge` joins them.
    #[arg(long, value_name = "K/N", value_parser = crate::share::parse_shard)]
    pub shard: Option<Shard>,
    #[command(flatten)]
    pub start: studydir::StartArgs,
}

fn parse_p(s: &str) -> Result<f64, String> {
    parse_unit("p", s)
}

/// A number in [0, 1] named `name` in its error (p, a loss rate).
fn parse_unit(name: &str, s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if !(0.0..=1.0).contains(&v) {
        return Err(format!("{name} = {v} is outside [0, 1]"));
    }
    Ok(v)
}

/// One run of the sweep: one line of sweep.csv. The fields are the
/// columns, in order; readers take them by name, and the ones added since
/// the first sweeps are at the end (`#[serde(default)]` for older files).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// `None` for the reference modes, whose planners do not use p.
    #[serde(serialize_with = "opt_float")]
    pub p: Option<f64>,
    pub seed: u64,
    pub mode: Mode,
    #[serde(serialize_with = "float")]
    pub mean_error_m: f64,
    #[serde(serialize_with = "float")]
    pub rmse_position_m: f64,
    #[serde(serialize_with = "float")]
    pub mean_trace_position_m2: f64,
    #[serde(serialize_with = "float")]
    pub energy_used: f64,
    pub messages_sent: u64,
    #[serde(serialize_with = "float")]
    pub link_duty: f64,
    #[serde(default)]
    pub lost_agents: usize,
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
    /// Mean per-agent GOSPA over the radio-connected agent-target steps, m
    /// (`Totals::gospa_connected_m`; empty in sweeps from before it).
    #[serde(default, serialize_with = "opt_float")]
    pub gospa_connected_m: Option<f64>,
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

/// The error a sweep's front is drawn and judged by: the paper's mean
/// normed position error with one target (Fig. 13); with several, the
/// agents' connected GOSPA, which scores each UAV's picture of every target
/// it can reach (docs/model.md, "The picture").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorAxis {
    #[default]
    MeanErrorM,
    GospaConnectedM,
}

impl ErrorAxis {
    pub fn for_targets(m: usize) -> ErrorAxis {
        if m > 1 {
            ErrorAxis::GospaConnectedM
        } else {
            ErrorAxis::MeanErrorM
        }
    }

    pub fn column(self) -> &'static str {
        match self {
            ErrorAxis::MeanErrorM => "mean_error_m",
            ErrorAxis::GospaConnectedM => "gospa_connected_m",
        }
    }

    /// The figure's axis title.
    pub fn describe(self) -> &'static str {
        match self {
            ErrorAxis::MeanErrorM => "mean normed position error (m)",
            ErrorAxis::GospaConnectedM => "mean per-agent GOSPA, connected steps (m)",
        }
    }
}

impl Row {
    /// This run's error on `axis` (NaN where the row has none).
    pub fn error(&self, axis: ErrorAxis) -> f64 {
        match axis {
            ErrorAxis::MeanErrorM => self.mean_error_m,
            ErrorAxis::GospaConnectedM => self.gospa_connected_m.unwrap_or(f64::NAN),
        }
    }

    /// A metric of this run; NaN for the eq. 4 cost, which needs the run's
    /// size (n, steps) that sweep.csv does not hold.
    pub fn metric(&self, m: Metric) -> f64 {
        match m {
            Metric::MeanErrorM => self.mean_error_m,
            Metric::RmsePositionM => self.rmse_position_m,
            Metric::MeanTracePositionM2 => self.mean_trace_position_m2,
            Metric::EnergyUsed => self.energy_used,
            Metric::CostEq4 => f64::NAN,
            Metric::GospaConnectedM => self.gospa_connected_m.unwrap_or(f64::NAN),
        }
    }

    fn from_summary(p: Option<f64>, mode: Mode, s: &Summary) -> Row {
        let t = &s.totals;
        Row {
            p,
            seed: s.seed,
            mode,
            mean_error_m: t.mean_error_m,
            rmse_position_m: t.rmse_position_m,
            mean_trace_position_m2: t.mean_trace_position_m2,
            energy_used: t.energy_used,
            messages_sent: t.messages_sent,
            link_duty: t.link_duty,
            lost_agents: s.lost_agents.len(),
            min_separation_m: t.min_separation_m,
            separation_violations: t.separation_violations,
            link_requests: t.link_requests,
            links_granted: t.links_granted,
            gospa_connected_m: t.gospa_connected_m,
            gospa_m: t.gospa_m,
            gospa_missed_m2: s.gospa_missed_false_m2().map(|p| p.0),
            gospa_false_m2: s.gospa_missed_false_m2().map(|p| p.1),
            id_switches: t.tracking.as_ref().map(|x| x.id_switches),
            track_losses: t.tracking.as_ref().map(|x| x.track_losses),
            false_track_steps: t.tracking.as_ref().map(|x| x.false_track_steps),
        }
    }
}

/// Mean and standard error of the mean of the finite values (a run without
/// an estimate has a NaN error; NaN for both when none is finite).
fn mean_se(xs: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let v: Vec<f64> = xs.into_iter().filter(|x| x.is_finite()).collect();
    (stats::mean(&v), stats::se(&v))
}

/// The means over seeds of one p (or of one reference mode). A mean of no
/// finite value is NaN, which sweep.json holds as null (`colro_core::metrics::null_nan`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Point {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p: Option<f64>,
    pub mode: Mode,
    pub runs: usize,
    #[serde(deserialize_with = "null_nan::f64")]
    pub mean_error_m: f64,
    #[serde(deserialize_with = "null_nan::f64")]
    pub se_error_m: f64,
    #[serde(deserialize_with = "null_nan::f64")]
    pub energy_used: f64,
    #[serde(deserialize_with = "null_nan::f64")]
    pub se_energy_used: f64,
    #[serde(deserialize_with = "null_nan::f64")]
    pub rmse_position_m: f64,
    #[serde(deserialize_with = "null_nan::f64")]
    pub mean_trace_position_m2: f64,
    #[serde(deserialize_with = "null_nan::f64")]
    pub messages_sent: f64,
    #[serde(deserialize_with = "null_nan::f64")]
    pub link_duty: f64,
    /// The smallest of the runs' `min_separation_m`, m (null with one UAV).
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
    /// Mean and standard error of the runs' connected GOSPA (null where no
    /// run has one).
    #[serde(default = "nan", deserialize_with = "null_nan::f64")]
    pub gospa_connected_m: f64,
    #[serde(default = "nan", deserialize_with = "null_nan::f64")]
    pub se_gospa_connected_m: f64,
    /// For a p point: the other p values that dominate it. For a reference:
    /// the p values it dominates (for information; the verdict is over the
    /// p points alone).
    pub dominated_by: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dominates: Vec<f64>,
}

fn nan() -> f64 {
    f64::NAN
}

impl Point {
    pub fn error(&self, axis: ErrorAxis) -> (f64, f64) {
        match axis {
            ErrorAxis::MeanErrorM => (self.mean_error_m, self.se_error_m),
            ErrorAxis::GospaConnectedM => (self.gospa_connected_m, self.se_gospa_connected_m),
        }
    }
}

/// Group the rows: the p points in ascending p, then the references; the
/// dominance marks are by `axis` and energy.
pub fn aggregate(rows: &[Row], axis: ErrorAxis) -> Vec<Point> {
    let mut keys: Vec<(Option<f64>, Mode)> = Vec::new();
    for r in rows {
        let key = (r.p, r.mode);
        if !keys.contains(&key) {
            keys.push(key);
        }
    }
    keys.sort_by(|a, b| match (a.0, b.0) {
        (Some(x), Some(y)) => x.total_cmp(&y),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => std::cmp::Ordering::Equal,
    });
    let mut points: Vec<Point> = keys
        .into_iter()
        .map(|(p, mode)| {
            let g: Vec<&Row> = rows.iter().filter(|r| r.p == p && r.mode == mode).collect();
            let (e, se) = mean_se(g.iter().map(|r| r.mean_error_m));
            let (en, sen) = mean_se(g.iter().map(|r| r.energy_used));
            let (gc, sgc) = mean_se(g.iter().map(|r| r.error(ErrorAxis::GospaConnectedM)));
            let requests = g.iter().map(|r| r.link_requests).sum();
            let granted = g.iter().map(|r| r.links_granted).sum();
            Point {
                p,
                mode,
                runs: g.len(),
                mean_error_m: e,
                se_error_m: se,
                energy_used: en,
                se_energy_used: sen,
                rmse_position_m: mean_se(g.iter().map(|r| r.rmse_position_m)).0,
                mean_trace_position_m2: mean_se(g.iter().map(|r| r.mean_trace_position_m2)).0,
                messages_sent: mean_se(g.iter().map(|r| r.messages_sent as f64)).0,
                link_duty: mean_se(g.iter().map(|r| r.link_duty)).0,
                min_separation_m: min_separation(g.iter().map(|r| r.min_separation_m)),
                separation_violations: g.iter().map(|r| r.separation_violations).sum(),
                link_requests: requests,
                links_granted: granted,
                link_grant_pct: grant_pct(requests, granted),
                gospa_connected_m: gc,
                se_gospa_connected_m: sgc,
                dominated_by: Vec::new(),
                dominates: Vec::new(),
            }
        })
        .collect();
    mark_dominance(&mut points, axis);
    points
}

/// a dominates b: no worse in both error and energy, strictly better in one.
fn dominates(a: &Point, b: &Point, axis: ErrorAxis) -> bool {
    let (ea, eb) = (a.error(axis).0, b.error(axis).0);
    ea <= eb && a.energy_used <= b.energy_used && (ea < eb || a.energy_used < b.energy_used)
}

fn mark_dominance(points: &mut [Point], axis: ErrorAxis) {
    let snapshot = points.to_vec();
    for pt in points.iter_mut() {
        match pt.p {
            Some(_) => {
                pt.dominated_by = snapshot
                    .iter()
                    .filter(|o| o.p.is_some() && dominates(o, pt, axis))
                    .filter_map(|o| o.p)
                    .collect();
            }
            None => {
                pt.dominates = snapshot
                    .iter()
                    .filter(|o| o.p.is_some() && dominates(pt, o, axis))
                    .filter_map(|o| o.p)
                    .collect();
            }
        }
    }
}

/// sweep.json: what was run and the verdict on the front. Written by
/// `colro sweep`, read back by `colro plot` and `colro compare`; the
/// fields added since the first sweeps are `#[serde(default)]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SweepSummary {
    pub launch: String,
    pub scenario: String,
    /// `planner.solver` of every run (`colro compare` labels sweeps by it;
    /// `None` in sweeps from before it was recorded).
    #[serde(default)]
    pub solver: Option<Solver>,
    /// The `--set` overrides every run had, as given: without them a front
    /// run under, say, another link rule would not say so.
    #[serde(default)]
    pub sets: Vec<String>,
    pub base_seed: u64,
    pub seeds: u64,
    pub p: Vec<f64>,
    /// The error the front is judged by (`mean_error_m` in sweeps from
    /// before it was recorded).
    #[serde(default)]
    pub error: ErrorAxis,
    pub criterion: String,
    /// Whether no p point is dominated by another p point.
    pub non_dominated: bool,
    /// The p values that are dominated (see each point's `dominated_by`).
    pub dominated: Vec<f64>,
    pub points: Vec<Point>,
    pub references: Vec<Point>,
    /// Neighbouring p values compared seed by seed.
    #[serde(default)]
    pub paired: Vec<Step>,
}

/// From one p to the next larger one, on the seeds both ran: the seeds are
/// shared, so these differences are much tighter than the spread of the
/// per-p means (which mostly reflects how hard each seed's target path is).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Step {
    pub from_p: f64,
    pub to_p: f64,
    pub seeds: usize,
    /// Mean over seeds of error(to_p) − error(from_p), and its standard error.
    #[serde(deserialize_with = "null_nan::f64")]
    pub error_change_m: f64,
    #[serde(deserialize_with = "null_nan::f64")]
    pub error_change_se: f64,
    /// Seeds on which the larger p tracked better.
    pub seeds_with_lower_error: usize,
    #[serde(deserialize_with = "null_nan::f64")]
    pub energy_change: f64,
    #[serde(deserialize_with = "null_nan::f64")]
    pub energy_change_se: f64,
}

/// Seed-by-seed differences between neighbouring p values (ascending), in
/// `axis` and energy.
pub fn paired(rows: &[Row], ps: &[f64], axis: ErrorAxis) -> Vec<Step> {
    ps.windows(2)
        .map(|w| {
            let of = |p: f64| -> Vec<&Row> {
                rows.iter()
                    .filter(|r| r.p == Some(p) && r.mode == Mode::Colro)
                    .collect()
            };
            let (a, b) = (of(w[0]), of(w[1]));
            let pairs: Vec<(&Row, &Row)> = a
                .iter()
                .filter_map(|x| b.iter().find(|y| y.seed == x.seed).map(|y| (*x, *y)))
                .collect();
            let (de, dse) = mean_se(pairs.iter().map(|(x, y)| y.error(axis) - x.error(axis)));
            let (dn, dnse) = mean_se(pairs.iter().map(|(x, y)| y.energy_used - x.energy_used));
            Step {
                from_p: w[0],
                to_p: w[1],
                seeds: pairs.len(),
                error_change_m: de,
                error_change_se: dse,
                seeds_with_lower_error: pairs
                    .iter()
                    .filter(|(x, y)| y.error(axis) < x.error(axis))
                    .count(),
                energy_change: dn,
                energy_change_se: dnse,
            }
        })
        .collect()
}

fn criterion(axis: ErrorAxis) -> String {
    let e = axis.column();
    format!(
        "over the per-p means across seeds: point a dominates b when {e}(a) <= {e}(b) and \
         energy_used(a) <= energy_used(b) with one strictly lower; the front is non-dominated \
         when no p point is dominated by another p point"
    )
}

/// Parse the launch file with `sets` plus this job's own overrides.
fn load(
    file: &Path,
    text: &str,
    sets: &[String],
    extra: &[String],
) -> Result<Settings, ConfigError> {
    let mut all = sets.to_vec();
    all.extend_from_slice(extra);
    colro_core::settings::parse(&file.display().to_string(), text, &all)
}

/// A sweep's launch file: its text, and its settings under `--set`.
fn read_launch(args: &SweepArgs) -> Result<(String, Settings)> {
    let text = std::fs::read_to_string(&args.launch).map_err(|e| ConfigError::Parse {
        file: args.launch.display().to_string(),
        message: format!("cannot read: {e}"),
    })?;
    let base = load(&args.launch, &text, &args.set, &[])?;
    msgs::open::check_built(&args.launch.display().to_string(), &text, &args.set, &base)?;
    Ok((text, base))
}

/// The place in [`jobs_over`]'s order of the job of `group` (a value's
/// index, then the references' after the values) and `seed`; `None` for a
/// seed outside the study's `seeds` from `base_seed`. Merges put shards'
/// rows back in this order.
fn job_index(group: usize, seed: u64, base_seed: u64, seeds: usize) -> Option<usize> {
    let s = usize::try_from(seed.checked_sub(base_seed)?)
        .ok()
        .filter(|&s| s < seeds)?;
    Some(group * seeds + s)
}

/// A sweep's jobs, (value, settings): a colro run per value of `key` and
/// seed (value-major), then a run per reference mode and seed (value
/// `None`). `{:?}` keeps a decimal point (1 → 1.0), so every value reads
/// as a TOML float.
fn jobs_over(
    args: &SweepArgs,
    text: &str,
    base_seed: u64,
    (key, values): (&str, &[f64]),
    refs: &[Mode],
) -> Result<Vec<(Option<f64>, Settings)>> {
    let mut jobs = Vec::new();
    for &v in values {
        for s in 0..args.seeds {
            let extra = [
                format!("{key}={v:?}"),
                format!("seed={}", base_seed + s),
                format!("mode=\"{}\"", Mode::Colro),
            ];
            jobs.push((Some(v), load(&args.launch, text, &args.set, &extra)?));
        }
    }
    for mode in refs {
        for s in 0..args.seeds {
            let extra = [
                format!("seed={}", base_seed + s),
                format!("mode=\"{mode}\""),
            ];
            jobs.push((None, load(&args.launch, text, &args.set, &extra)?));
        }
    }
    Ok(jobs)
}

pub fn run(args: SweepArgs) -> Result<()> {
    if !args.loss.is_empty() {
        return loss::run(&args);
    }
    let (text, base) = read_launch(&args)?;
    let base_seed = base.launch.seed;
    let scenario = base.launch.scenario.clone();
    let mut ps = args.p.clone();
    ps.sort_by(f64::total_cmp);
    ps.dedup();
    let (values, jobs) = jobs_over(
        &args,
        &text,
        base_seed,
        ("planner.p", &ps),
        &[Mode::Centralized, Mode::NoComm],
    )?
    .into_iter()
    .unzip();
    let options = options(&args, format!("runs/{scenario}-sweep"));
    let sweep = Sweep {
        args: SweepStudy {
            launch: args.launch.display().to_string(),
            settings: base.to_toml(),
            sets: args.set.clone(),
            solver: base.launch.planner.solver,
            scenario,
            base_seed,
            seeds: args.seeds,
            p: ps,
            targets: base.m(),
        },
        values,
        jobs,
    };
    study::drive(&sweep, &options)
}

/// Where and how a sweep runs, from its command line; `out` unless `--out`.
fn options(args: &SweepArgs, out: String) -> study::Options {
    study::Options {
        out: args.out.clone().unwrap_or_else(|| PathBuf::from(out)),
        shard: args.shard,
        start: args.start.start(),
        threads: args.threads.unwrap_or_else(batch::default_threads),
        json: args.json,
        quiet: args.quiet,
    }
}

/// The sweep over p: a run per value and seed, then per reference mode
/// and seed (`jobs_over`).
pub struct Sweep {
    args: SweepStudy,
    /// Each job's p (`None`: a reference mode's run).
    values: Vec<Option<f64>>,
    jobs: Vec<Settings>,
}

impl Study for Sweep {
    const NAME: &'static str = STUDY;
    const COMMAND: &'static str = "colro sweep";
    type Args = SweepStudy;
    type Result = Row;

    fn args(&self) -> &SweepStudy {
        &self.args
    }

    fn jobs(&self) -> &[Settings] {
        &self.jobs
    }

    fn result(&self, job: usize, o: &Outcome) -> Row {
        Row::from_summary(self.values[job], self.jobs[job].launch.mode, &o.summary)
    }

    fn write(
        st: &SweepStudy,
        out: &Path,
        rows: &[Row],
        _: Ran,
        json: bool,
        quiet: bool,
    ) -> Result<()> {
        write_study(out, st, rows, json, quiet)
    }

    fn write_shard(out: &Path, rows: &[Row]) -> Result<Vec<PathBuf>> {
        let path = out.join("sweep.csv");
        write_csv(&path, rows)?;
        Ok(vec![path])
    }

    fn read_shards(st: &SweepStudy, dirs: &[PathBuf]) -> Result<Vec<Row>> {
        let seeds = st.seeds as usize;
        // A row's place in the sweep's job order: each p's seeds, then each
        // reference mode's.
        let place = |r: &Row| -> Option<usize> {
            let group = match (r.p, r.mode) {
                (Some(p), Mode::Colro) => st.p.iter().position(|x| *x == p)?,
                (None, Mode::Centralized) => st.p.len(),
                (None, Mode::NoComm) => st.p.len() + 1,
                _ => return None,
            };
            job_index(group, r.seed, st.base_seed, seeds)
        };
        shard::in_order(
            shard::read_rows::<Row>(dirs, "sweep.csv")?,
            (st.p.len() + 2) * seeds,
            place,
            "sweep.csv",
        )
    }
}

impl studydir::TableRow for Row {}

/// What decides a sweep's runs and files: equal in every shard of one
/// sweep (shard.json's `args`), and all that merge needs besides the rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepStudy {
    /// The launch file as given, the resolved settings, the `--set`
    /// overrides and the solver.
    pub launch: String,
    pub settings: String,
    pub sets: Vec<String>,
    pub solver: Solver,
    pub scenario: String,
    pub base_seed: u64,
    pub seeds: u64,
    /// The p values, ascending, each once.
    pub p: Vec<f64>,
    /// How many targets the launch file has (decides the front's
    /// [`ErrorAxis`]; 1 in shards from before it was recorded).
    #[serde(default = "one")]
    pub targets: usize,
}

fn one() -> usize {
    1
}

/// The sweep's files from its rows (in the sweep's job order): sweep.csv,
/// sweep.json and pareto.png; then the report. Both a whole sweep and
/// `colro merge` write through here.
fn write_study(out: &Path, st: &SweepStudy, rows: &[Row], json: bool, quiet: bool) -> Result<()> {
    let csv_path = out.join("sweep.csv");
    write_csv(&csv_path, rows)?;

    let axis = ErrorAxis::for_targets(st.targets);
    let points = aggregate(rows, axis);
    let verdict = SweepSummary {
        launch: st.launch.clone(),
        scenario: st.scenario.clone(),
        solver: Some(st.solver),
        sets: st.sets.clone(),
        base_seed: st.base_seed,
        seeds: st.seeds,
        p: st.p.clone(),
        error: axis,
        criterion: criterion(axis),
        non_dominated: points.iter().all(|p| p.dominated_by.is_empty()),
        dominated: points
            .iter()
            .filter(|p| !p.dominated_by.is_empty())
            .filter_map(|p| p.p)
            .collect(),
        points: points.iter().filter(|p| p.p.is_some()).cloned().collect(),
        references: points.iter().filter(|p| p.p.is_none()).cloned().collect(),
        paired: paired(rows, &st.p, axis),
    };
    let json_path = out.join("sweep.json");
    std::fs::write(
        &json_path,
        colro_data::json::to_string_pretty(&verdict)? + "\n",
    )
    .with_context(|| format!("writing {}", json_path.display()))?;
    let png = out.join("pareto.png");
    write_pareto(
        &png,
        &st.scenario,
        st.seeds,
        &front_label(Some(&verdict), out),
        &points,
        &[],
        axis,
    )?;
    let wrote = format!(
        "wrote {}, {}, {}",
        csv_path.display(),
        json_path.display(),
        png.display()
    );
    colro_data::json::report_study(json, quiet, &report(&verdict), &wrote, &verdict, out)?;
    let lost: usize = rows.iter().map(|r| r.lost_agents).sum();
    if lost > 0 {
        eprintln!("colro sweep: warning: {lost} agent(s) lost across the runs (see sweep.csv)");
    }
    Ok(())
}

fn fmt_p(p: &Point) -> String {
    match p.p {
        Some(v) => format!("p = {v}"),
        None => p.mode.to_string(),
    }
}

fn report(v: &SweepSummary) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "colro sweep: {}  seeds {}–{}  ({} per point)",
        v.scenario,
        v.base_seed,
        v.base_seed + v.seeds - 1,
        v.seeds
    );
    let _ = writeln!(
        s,
        "(each ± is the standard error of the mean over the seeds, as in the figure)"
    );
    let mut table = Table::new(&[
        ("point", 12),
        ("mean_err_m", 14),
        ("gospa_c_m", 14),
        ("energy_used", 16),
        ("messages", 10),
        ("duty", 6),
        ("min_sep_m", 9),
        ("viol", 5),
        ("grant", 7),
        // Two spaces before it, and unpadded: the last column.
        (" dominated by", 0),
    ]);
    for p in v.points.iter().chain(&v.references) {
        let by = if p.p.is_none() {
            if p.dominates.is_empty() {
                "(reference)".to_string()
            } else {
                format!("(reference; dominates p = {:?})", p.dominates)
            }
        } else if p.dominated_by.is_empty() {
            "-".to_string()
        } else {
            format!("p = {:?}", p.dominated_by)
        };
        table.row(&[
            &fmt_p(p),
            &format!("{:>7.3} ± {:<5.3}", p.mean_error_m, p.se_error_m),
            &format!(
                "{:>7.3} ± {:<5.3}",
                p.gospa_connected_m, p.se_gospa_connected_m
            ),
            &format!("{:>8.2} ± {:<5.2}", p.energy_used, p.se_energy_used),
            &format!("{:.1}", p.messages_sent),
            &format!("{:.3}", p.link_duty),
            &metres_cell(p.min_separation_m),
            &p.separation_violations,
            &pct_cell(p.link_grant_pct),
            &format!(" {by}"),
        ]);
    }
    s.push_str(&table.finish());
    if !v.paired.is_empty() {
        let _ = writeln!(s, "seed by seed, from one p to the next:");
        for st in &v.paired {
            let _ = writeln!(
                s,
                "  p {} -> {}: {} {:+.3} ± {:.3} m (lower on {} of {} seeds), energy {:+.2} ± {:.2}",
                st.from_p,
                st.to_p,
                v.error.column(),
                st.error_change_m,
                st.error_change_se,
                st.seeds_with_lower_error,
                st.seeds,
                st.energy_change,
                st.energy_change_se
            );
        }
    }
    let _ = writeln!(s, "front judged by {} and energy_used", v.error.column());
    if v.non_dominated {
        let _ = writeln!(
            s,
            "front over p: non-dominated (no p point has both lower-or-equal error and energy than another)"
        );
    } else {
        let _ = writeln!(s, "front over p: DOMINATED points at p = {:?}", v.dominated);
    }
    s
}

/// `colro plot SWEEP_DIR`: redraw `pareto.png` from `sweep.csv`.
/// Redraw a sweep's Pareto figure from its files into `out/pareto.png`,
/// with a second sweep's front overlaid if `baseline` is given.
pub fn replot(dir: &Path, baseline: Option<&Path>, out: &Path) -> Result<PathBuf> {
    let (rows, json) = read_sweep(dir)?;
    let scenario = json
        .as_ref()
        .map_or_else(|| dir.display().to_string(), |j| j.scenario.clone());
    let seeds = rows
        .iter()
        .filter(|r| r.p.is_some())
        .map(|r| r.seed)
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    let axis = json.as_ref().map_or(ErrorAxis::MeanErrorM, |j| j.error);
    let mut label = front_label(json.as_ref(), dir);
    let mut others = Vec::new();
    if let Some(b) = baseline {
        let (brows, bjson) = read_sweep(b).with_context(|| format!("baseline {}", b.display()))?;
        let mut other = front_label(bjson.as_ref(), b);
        if other == label {
            // Same solver: tell the fronts apart by their --set overrides
            // where those differ, else by path.
            let sets = |j: Option<&SweepSummary>| j.map(|j| j.sets.join(" ")).unwrap_or_default();
            let (mine, theirs) = (sets(json.as_ref()), sets(bjson.as_ref()));
            if mine != theirs {
                label = format!(
                    "{label} ({})",
                    if mine.is_empty() {
                        "launch file"
                    } else {
                        &mine
                    }
                );
                other = format!(
                    "{other} ({})",
                    if theirs.is_empty() {
                        "launch file"
                    } else {
                        &theirs
                    }
                );
            } else {
                label = format!("{label} ({})", dir.display());
                other = format!("{other} ({})", b.display());
            }
        }
        others.push((other, aggregate(&brows, axis)));
    }
    let png = out.join("pareto.png");
    write_pareto(
        &png,
        &scenario,
        seeds as u64,
        &label,
        &aggregate(&rows, axis),
        &others,
        axis,
    )?;
    Ok(png)
}

/// A sweep's rows and its sweep.json (`None` if the directory has none;
/// one that does not read is an error naming it).
pub(crate) fn read_sweep(dir: &Path) -> Result<(Vec<Row>, Option<SweepSummary>)> {
    let rows = files::read_csv(&dir.join("sweep.csv"))?;
    let path = dir.join("sweep.json");
    let json = match std::fs::read_to_string(&path) {
        Ok(t) => Some(
            serde_json::from_str(&t)
                .with_context(|| format!("{}: not a sweep summary", path.display()))?,
        ),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    Ok((rows, json))
}

/// How a figure names a sweep's front: its solver (recorded in sweep.json
/// since `colro compare`), else its directory.
fn front_label(json: Option<&SweepSummary>, dir: &Path) -> String {
    match json.and_then(|j| j.solver) {
        Some(s) => format!("colro {}", s.as_str()),
        None => format!("colro ({})", dir.display()),
    }
}

/// The Pareto figure of a sweep (`colro sweep`, or `colro plot SWEEP_DIR`),
/// its front labelled `label`, with `others` overlaid.
pub fn write_pareto(
    path: &Path,
    scenario: &str,
    seeds: u64,
    label: &str,
    points: &[Point],
    others: &[(String, Vec<Point>)],
    axis: ErrorAxis,
) -> Result<()> {
    let pts = pareto_points(points, axis);
    let others: Vec<(String, Vec<ParetoPoint>)> = others
        .iter()
        .map(|(l, p)| (l.clone(), pareto_points(p, axis)))
        .collect();
    let dominated = pts.iter().filter(|p| p.dominated).count();
    let sub = format!(
        "{scenario} · mean over {seeds} seed(s) per point · {}",
        if dominated == 0 {
            "no p point is dominated by another".to_string()
        } else {
            format!("{dominated} p point(s) dominated")
        }
    );
    colro_plot::study::pareto(
        path,
        "Tracking error against energy over p (Pareto front)",
        &sub,
        label,
        axis.describe(),
        &pts,
        &others,
    )
}

/// Turn the aggregated points into the figure's.
pub fn pareto_points(points: &[Point], axis: ErrorAxis) -> Vec<ParetoPoint> {
    points
        .iter()
        .map(|p| ParetoPoint {
            label: fmt_p(p),
            p: p.p,
            error_m: p.error(axis).0,
            error_se: p.error(axis).1,
            energy: p.energy_used,
            energy_se: p.se_energy_used,
            dominated: !p.dominated_by.is_empty(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(p: Option<f64>, mode: Mode, seed: u64, err: f64, energy: f64) -> Row {
        Row {
            p,
            seed,
            mode,
            mean_error_m: err,
            rmse_position_m: err,
            mean_trace_position_m2: 1.0,
            energy_used: energy,
            messages_sent: 0,
            link_duty: 0.0,
            lost_agents: 0,
            min_separation_m: Some(25.0),
            separation_violations: 0,
            link_requests: 0,
            links_granted: 0,
            gospa_connected_m: None,
            gospa_m: None,
            gospa_missed_m2: None,
            gospa_false_m2: None,
            id_switches: None,
            track_losses: None,
            false_track_steps: None,
        }
    }

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("colro-sweep-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn rows_round_trip_through_sweep_csv() {
        let mut a = row(Some(0.2), Mode::Colro, 3, 2.5, 41.25);
        a.rmse_position_m = 3.125;
        a.mean_trace_position_m2 = 17.0625;
        a.messages_sent = 208;
        a.link_duty = 0.231_111_111_111_111_1;
        a.lost_agents = 1;
        a.min_separation_m = Some(20.019_950_149_657_57);
        a.separation_violations = 4;
        a.link_requests = 139;
        a.links_granted = 120;
        a.gospa_connected_m = Some(4.375);
        a.gospa_m = Some(5.5);
        a.gospa_missed_m2 = Some(312.5);
        a.gospa_false_m2 = Some(0.0);
        a.id_switches = Some(3);
        a.track_losses = Some(2);
        a.false_track_steps = Some(41);
        // A reference run with one UAV: no separation (an empty cell).
        let mut b = row(None, Mode::NoComm, 4, 7.0, 0.0);
        b.min_separation_m = None;
        let dir = scratch("round-trip");
        let path = dir.join("sweep.csv");
        write_csv(&path, &[a.clone(), b.clone()]).unwrap();
        assert_eq!(read_csv::<Row>(&path).unwrap(), vec![a, b]);
        // The bytes sweep.csv had when it was written with format!: the
        // columns in their order (the last eleven added later), floats as
        // Display writes them, no p, no separation, no GOSPA and no
        // tracking counts as empty cells.
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "p,seed,mode,mean_error_m,rmse_position_m,mean_trace_position_m2,\
             energy_used,messages_sent,link_duty,lost_agents,\
             min_separation_m,separation_violations,link_requests,links_granted,\
             gospa_connected_m,gospa_m,gospa_missed_m2,gospa_false_m2,\
             id_switches,track_losses,false_track_steps\n\
             0.2,3,colro,2.5,3.125,17.0625,41.25,208,0.2311111111111111,1,\
             20.01995014965757,4,139,120,4.375,5.5,312.5,0,3,2,41\n\
             ,4,no-comm,7,7,1,0,0,0,0,,0,0,0,,,,,,,\n"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_seed_above_2_pow_53_round_trips_through_sweep_csv() {
        // 2^53 + 1 = 9007199254740993, the first integer an f64 cannot
        // hold: read through f64 it came back as 2^53.
        let big: u64 = (1 << 53) + 1;
        assert_ne!(big as f64 as u64, big);
        let a = row(Some(1.0), Mode::Colro, big, 2.5, 40.0);
        let dir = scratch("big-seed");
        let path = dir.join("sweep.csv");
        write_csv(&path, std::slice::from_ref(&a)).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("\n1,9007199254740993,colro,"), "{text}");
        assert_eq!(read_csv::<Row>(&path).unwrap()[0].seed, big);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn sweep_json_round_trips_and_an_old_one_reads() {
        let rows = vec![
            row(Some(0.1), Mode::Colro, 1, 5.0, 10.0),
            row(Some(0.5), Mode::Colro, 1, 4.0, 20.0),
            // No finite error: the point's mean is NaN, null in the file.
            row(None, Mode::NoComm, 1, f64::NAN, 0.0),
        ];
        let points = aggregate(&rows, ErrorAxis::MeanErrorM);
        let v = SweepSummary {
            launch: "l.toml".into(),
            scenario: "s".into(),
            solver: Some(Solver::Pso),
            sets: vec!["steps=20".into()],
            base_seed: 1,
            seeds: 1,
            p: vec![0.1, 0.5],
            error: ErrorAxis::MeanErrorM,
            criterion: criterion(ErrorAxis::MeanErrorM),
            non_dominated: true,
            dominated: Vec::new(),
            points: points[..2].to_vec(),
            references: points[2..].to_vec(),
            paired: paired(&rows, &[0.1, 0.5], ErrorAxis::MeanErrorM),
        };
        let text = serde_json::to_string_pretty(&v).unwrap();
        assert!(text.contains("\"mean_error_m\": null"), "{text}");
        let back: SweepSummary = serde_json::from_str(&text).unwrap();
        assert_eq!(back.solver, Some(Solver::Pso));
        assert!(back.references[0].mean_error_m.is_nan());
        assert_eq!(back.points[1].energy_used, 20.0);
        assert_eq!(serde_json::to_string_pretty(&back).unwrap(), text);
        // A sweep.json from before `solver`, `sets`, `paired` and the
        // separation fields: those take their defaults.
        let mut old: serde_json::Value = serde_json::from_str(&text).unwrap();
        let o = old.as_object_mut().unwrap();
        for k in ["solver", "sets", "paired"] {
            o.remove(k).unwrap();
        }
        for pt in o["points"].as_array_mut().unwrap() {
            for k in [
                "min_separation_m",
                "separation_violations",
                "link_grant_pct",
            ] {
                pt.as_object_mut().unwrap().remove(k).unwrap();
            }
        }
        let back: SweepSummary = serde_json::from_value(old).unwrap();
        assert_eq!((back.solver, back.sets.len()), (None, 0));
        assert_eq!(back.points[0].min_separation_m, None);
        // A broken one is an error naming the file.
        let dir = scratch("json");
        write_csv(&dir.join("sweep.csv"), &rows).unwrap();
        std::fs::write(dir.join("sweep.json"), "{\"scenario\": 3}").unwrap();
        let e = format!("{:#}", read_sweep(&dir).unwrap_err());
        assert!(e.contains("sweep.json: not a sweep summary"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_sweep_csv_from_before_the_safety_columns_still_reads() {
        let dir = scratch("old");
        let path = dir.join("sweep.csv");
        std::fs::write(
            &path,
            "p,seed,mode,mean_error_m,rmse_position_m,mean_trace_position_m2,\
             energy_used,messages_sent,link_duty,lost_agents\n\
             0.5,1,colro,2.5,3,9,40,160,0.25,0\n",
        )
        .unwrap();
        let rows = read_csv::<Row>(&path).unwrap();
        assert_eq!(rows.len(), 1);
        let r = &rows[0];
        assert_eq!((r.p, r.seed, r.messages_sent), (Some(0.5), 1, 160));
        assert_eq!(r.min_separation_m, None);
        assert_eq!(
            (r.separation_violations, r.link_requests, r.links_granted),
            (0, 0, 0)
        );
        // No requests recorded: no grant rate, shown as a dash.
        let pts = aggregate(&rows, ErrorAxis::MeanErrorM);
        assert_eq!(pts[0].link_grant_pct, None);
        assert_eq!(pct_cell(pts[0].link_grant_pct), "—");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_several_target_front_is_judged_by_connected_gospa() {
        // p = 0.1: mean error 2 m, GOSPA 10 m, energy 5; p = 0.5: 3 m, 8 m,
        // energy 4. By mean error neither dominates (0.1 tracks better, 0.5
        // spends less); by GOSPA 0.5 is better in both, so 0.1 is
        // dominated. Two seeds at p = 0.5 (GOSPA 7 and 9: mean 8, standard
        // error sd/√2 = √2/√2 = 1); a run without GOSPA counts in neither.
        let mut a = row(Some(0.1), Mode::Colro, 1, 2.0, 5.0);
        a.gospa_connected_m = Some(10.0);
        let mut b = row(Some(0.5), Mode::Colro, 1, 3.0, 4.0);
        b.gospa_connected_m = Some(7.0);
        let mut c = row(Some(0.5), Mode::Colro, 2, 3.0, 4.0);
        c.gospa_connected_m = Some(9.0);
        let d = row(None, Mode::NoComm, 1, 9.0, 0.0);
        let rows = [a, b, c, d];
        let by_error = aggregate(&rows, ErrorAxis::MeanErrorM);
        assert!(by_error.iter().all(|p| p.dominated_by.is_empty()));
        let by_gospa = aggregate(&rows, ErrorAxis::GospaConnectedM);
        assert_eq!(by_gospa[0].dominated_by, vec![0.5]);
        assert!(by_gospa[1].dominated_by.is_empty());
        assert_eq!(by_gospa[1].error(ErrorAxis::GospaConnectedM), (8.0, 1.0));
        assert!(by_gospa[2].gospa_connected_m.is_nan());
        let st = paired(&rows, &[0.1, 0.5], ErrorAxis::GospaConnectedM);
        assert_eq!((st[0].seeds, st[0].error_change_m), (1, -3.0));
        assert_eq!(ErrorAxis::for_targets(1), ErrorAxis::MeanErrorM);
        assert_eq!(ErrorAxis::for_targets(3), ErrorAxis::GospaConnectedM);
    }

    #[test]
    fn a_point_pools_its_runs_separation_violations_and_grants() {
        // Two seeds at p = 0.2: min separations 31.5 and 18.25 m (the point's
        // is the smaller, 18.25), 0 + 3 = 3 violations; requests 40 + 10 =
        // 50, grants 30 + 10 = 40, so the pooled rate is 40/50 = 80 % (the
        // mean of the per-run rates, (75 + 100)/2 = 87.5 %, would weigh the
        // short run as much as the long one). A third run at p = 0.5 has
        // one UAV: no separation at all.
        let mut a = row(Some(0.2), Mode::Colro, 1, 5.0, 10.0);
        (a.min_separation_m, a.separation_violations) = (Some(31.5), 0);
        (a.link_requests, a.links_granted) = (40, 30);
        let mut b = row(Some(0.2), Mode::Colro, 2, 4.0, 12.0);
        (b.min_separation_m, b.separation_violations) = (Some(18.25), 3);
        (b.link_requests, b.links_granted) = (10, 10);
        let mut c = row(Some(0.5), Mode::Colro, 1, 3.0, 30.0);
        c.min_separation_m = None;
        let pts = aggregate(&[a, b, c], ErrorAxis::MeanErrorM);
        let p = &pts[0];
        assert_eq!((p.p, p.runs), (Some(0.2), 2));
        assert_eq!(p.min_separation_m, Some(18.25));
        assert_eq!(p.separation_violations, 3);
        assert_eq!((p.link_requests, p.links_granted), (50, 40));
        assert_eq!(p.link_grant_pct, Some(80.0));
        assert_eq!(pts[1].min_separation_m, None);
        assert_eq!(pts[1].link_grant_pct, None);
    }

    #[test]
    fn a_monotone_trade_off_is_non_dominated() {
        let rows = vec![
            row(Some(0.01), Mode::Colro, 1, 5.0, 10.0),
            row(Some(0.2), Mode::Colro, 1, 4.0, 50.0),
            row(Some(1.0), Mode::Colro, 1, 3.0, 200.0),
            row(None, Mode::Centralized, 1, 2.9, 225.0),
        ];
        let pts = aggregate(&rows, ErrorAxis::MeanErrorM);
        assert!(pts.iter().all(|p| p.dominated_by.is_empty()));
        assert_eq!(pts.last().unwrap().mode, Mode::Centralized);
    }

    #[test]
    fn a_point_worse_in_both_is_dominated_and_ties_are_not() {
        let rows = vec![
            row(Some(0.01), Mode::Colro, 1, 5.0, 10.0),
            row(Some(0.05), Mode::Colro, 1, 6.0, 12.0),
            row(Some(0.2), Mode::Colro, 1, 5.0, 10.0),
            row(None, Mode::NoComm, 1, 7.0, 0.0),
        ];
        let pts = aggregate(&rows, ErrorAxis::MeanErrorM);
        let by = |p: f64| &pts.iter().find(|x| x.p == Some(p)).unwrap().dominated_by;
        assert_eq!(by(0.05), &vec![0.01, 0.2]);
        // Equal in both: neither dominates the other.
        assert!(by(0.01).is_empty() && by(0.2).is_empty());
        let nc = pts.iter().find(|x| x.mode == Mode::NoComm).unwrap();
        assert!(nc.dominates.is_empty());
    }

    #[test]
    fn neighbouring_p_values_are_compared_seed_by_seed() {
        let rows = vec![
            row(Some(0.1), Mode::Colro, 1, 5.0, 10.0),
            row(Some(0.1), Mode::Colro, 2, 9.0, 12.0),
            row(Some(0.5), Mode::Colro, 1, 4.0, 20.0),
            row(Some(0.5), Mode::Colro, 2, 8.5, 30.0),
            row(None, Mode::Centralized, 1, 1.0, 99.0),
        ];
        let st = paired(&rows, &[0.1, 0.5], ErrorAxis::MeanErrorM);
        assert_eq!(st.len(), 1);
        assert_eq!(st[0].seeds, 2);
        assert_eq!(st[0].seeds_with_lower_error, 2);
        assert!((st[0].error_change_m + 0.75).abs() < 1e-12);
        assert!((st[0].energy_change - 14.0).abs() < 1e-12);
    }

    #[test]
    fn means_and_standard_errors() {
        let (m, se) = mean_se([1.0, 3.0, f64::NAN]);
        assert_eq!(m, 2.0);
        assert!((se - 1.0).abs() < 1e-12);
        assert!(mean_se([]).0.is_nan());
    }

    #[test]
    fn p_values_are_checked() {
        assert_eq!(parse_p("0.2"), Ok(0.2));
        assert!(parse_p("1.5").is_err());
        assert!(parse_p("x").is_err());
    }
}

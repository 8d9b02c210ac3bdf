//! `colro inspect RUN_DIR`: read a run's traces back as a table, per agent
//! and step (`--agent I`) or one row of totals per agent. Also the loader
//! that `colro plot` shares: a run directory read into typed records, joined
//! with truth by step index k (never by line number, so a trace that starts
//! late or skips a step still lines up).

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use colro_core::metrics::relabel::{TrackingStats, relabel};
use colro_core::metrics::{self, Separation, quantile};
use colro_core::settings::Settings;
use colro_core::trace::{
    AgentRecord, SafetyRecord, TargetRecord, TimingRecord, TruthRecord, TruthTarget,
};
use serde::Serialize;

use crate::files;
use crate::report::{grant_pct, metres_cell, metres_text, pct_cell};
use crate::stats;
use crate::table::Table;

#[derive(Args, Debug)]
pub struct InspectArgs {
    /// Run directory (as written by `colro run`).
    pub dir: PathBuf,
    /// One row per step for this agent (default: one row of totals per agent).
    #[arg(long)]
    pub agent: Option<usize>,
    /// Steps to show or total over: `A..B` (B excluded), `A..=B`, `A..`, `..B` or `K`.
    #[arg(long, value_parser = parse_steps)]
    pub steps: Option<StepRange>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// A half-open range of steps `[start, end)`; `end = None` runs to the end.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StepRange {
    pub start: u64,
    pub end: Option<u64>,
}

impl StepRange {
    pub fn contains(&self, k: u64) -> bool {
        k >= self.start && self.end.is_none_or(|e| k < e)
    }
}

/// Parse `--steps`; clap reports the message with the flag's name.
pub fn parse_steps(s: &str) -> Result<StepRange, String> {
    let num = |t: &str, what: &str| -> Result<u64, String> {
        t.trim()
            .parse::<u64>()
            .map_err(|_| format!("`{s}`: {what} `{t}` is not a step number (expected A..B)"))
    };
    let r = if let Some((a, b)) = s.split_once("..") {
        let start = if a.trim().is_empty() {
            0
        } else {
            num(a, "start")?
        };
        let end = if let Some(b) = b.strip_prefix('=') {
            Some(num(b, "end")? + 1)
        } else if b.trim().is_empty() {
            None
        } else {
            Some(num(b, "end")?)
        };
        StepRange { start, end }
    } else {
        let k = num(s, "step")?;
        StepRange {
            start: k,
            end: Some(k + 1),
        }
    };
    if let Some(e) = r.end
        && e <= r.start
    {
        return Err(format!(
            "`{s}` is empty: the end must be after the start (A..B excludes B; A..=B includes it)"
        ));
    }
    Ok(r)
}

/// A run directory read back: its resolved launch file, truth and traces.
pub struct RunData {
    pub dir: PathBuf,
    pub settings: Settings,
    pub truth: Vec<TruthRecord>,
    /// `agents[i]`: agent i's records (empty for agents not loaded); with
    /// unknown association relabelled as the metrics read them
    /// (`colro_core::metrics::relabel`: `targets[l]` the track matched to
    /// target l, false tracks after), so every figure and table agrees
    /// with summary.json.
    pub agents: Vec<Vec<AgentRecord>>,
    /// With unknown association the records as written (their `targets`
    /// are the agent's slots); empty otherwise.
    pub written: Vec<Vec<AgentRecord>>,
}

impl RunData {
    /// Read `launch.toml`, `truth.jsonl` and the traces of `which` agents
    /// (all when `None`). A missing or broken file is an error naming it.
    pub fn load(dir: &Path, which: Option<&[usize]>) -> Result<RunData> {
        let launch = dir.join("launch.toml");
        if !dir.is_dir() {
            return Err(crate::Usage(format!("{}: no such run directory", dir.display())).into());
        }
        if !launch.exists() {
            return Err(crate::Usage(files::not_a_run(dir)).into());
        }
        let text = std::fs::read_to_string(&launch)
            .with_context(|| format!("{}: cannot read it", launch.display()))?;
        let settings = colro_core::settings::parse_saved(&launch.display().to_string(), &text)?;
        let steps = settings.launch.steps;
        let truth: Vec<TruthRecord> =
            files::read_truth(&existing(&dir.join("truth.jsonl"))?, steps)?;
        let n = settings.n();
        let mut agents = vec![Vec::new(); n];
        let all: Vec<usize> = (0..n).collect();
        for &i in which.unwrap_or(&all) {
            if i >= n {
                return Err(crate::Usage(format!(
                    "--agent {i}: the run has {n} agent(s) (ids 0 to {})",
                    n.saturating_sub(1)
                ))
                .into());
            }
            agents[i] =
                files::read_trace(&existing(&dir.join(format!("agent-{i}.jsonl")))?, steps)?;
        }
        let (agents, written) =
            match colro_core::metrics::relabel::labelled(&settings, &truth, &agents) {
                Some((relabelled, _)) => (relabelled, agents),
                None => (agents, Vec::new()),
            };
        Ok(RunData {
            dir: dir.to_path_buf(),
            settings,
            truth,
            agents,
            written,
        })
    }

    /// The truth record of step k.
    pub fn truth_at(&self, k: u64) -> Option<&TruthRecord> {
        // Truth is written one record per step from k = 0: try the direct
        // index before searching.
        self.truth
            .get(k as usize)
            .filter(|t| t.k == k)
            .or_else(|| self.truth.iter().find(|t| t.k == k))
    }

    /// The true state of target `id` at step k.
    pub fn truth_of(&self, k: u64, id: u32) -> Option<&TruthTarget> {
        self.truth_at(k)?.targets.iter().find(|t| t.id == id)
    }

    /// Every target id in truth or in any loaded trace, ascending.
    pub fn target_ids(&self) -> Vec<u32> {
        let mut ids: BTreeSet<u32> = self
            .truth
            .iter()
            .flat_map(|t| t.targets.iter().map(|x| x.id))
            .collect();
        for r in self.agents.iter().flatten() {
            ids.extend(r.targets.iter().map(|t| t.id));
        }
        ids.into_iter().collect()
    }

    /// The run's mode for legends and titles, with the weight p of eq. 4
    /// when the mode uses it.
    pub fn label(&self) -> String {
        let l = &self.settings.launch;
        match l.mode {
            colro_core::config::Mode::Colro => format!("colro (p = {})", l.planner.p),
            m => m.as_str().to_string(),
        }
    }
}

fn existing(p: &Path) -> Result<PathBuf> {
    if !p.exists() {
        bail!(
            "{}: missing (the run did not write this trace)",
            p.display()
        );
    }
    Ok(p.to_path_buf())
}

/// Trace of the position block of a row-major 6×6 covariance: `P[0,0] + P[1,1]`.
pub fn trace_position(cov: &[f64]) -> Option<f64> {
    Some(cov.first()? + cov.get(7)?)
}

/// The estimate's position and its normed error against truth, when both exist.
pub fn estimate_error(
    t: &TargetRecord,
    truth: Option<&TruthTarget>,
) -> (Option<[f64; 2]>, Option<f64>) {
    let est = t
        .mean
        .as_ref()
        .filter(|m| m.len() >= 2)
        .map(|m| [m[0], m[1]]);
    let err = match (est, truth) {
        (Some(e), Some(x)) => Some((e[0] - x.state[0]).hypot(e[1] - x.state[1])),
        _ => None,
    };
    (est, err)
}

#[derive(Debug, Serialize)]
struct TargetRow {
    id: u32,
    /// Posterior mean position, m (null before the filter started).
    estimate: Option<[f64; 2]>,
    /// |p̂ − p| against truth at the same k, m.
    error_m: Option<f64>,
    /// trace of the posterior position covariance, m².
    trace_p_m2: Option<f64>,
}

/// One step of one agent in `colro inspect --agent`.
#[derive(Debug, Serialize)]
struct AgentStepRow {
    k: u64,
    position: [f64; 2],
    velocity: [f64; 2],
    targets: Vec<TargetRow>,
    links_requested: Vec<u32>,
    links_active: Vec<u32>,
    /// Peers whose share the link model lost or made late (docs/model.md,
    /// "Link impairments"); absent when empty, as in the trace.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    shares_lost: Vec<u32>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    shares_late: Vec<u32>,
    sent: u64,
    received: u64,
    energy_left: f64,
    objective: f64,
    objective_track: f64,
    objective_energy: f64,
    evaluations: u64,
    /// Planner wall time, µs (null when the timing file has no line for k).
    planner_us: Option<f64>,
    rejected: u64,
    /// The safety layer's step, as traced: the peers whose constraint
    /// changed the command, those within d-safe, and whether it had to
    /// relax (`unmet`, `relaxed`) or brake.
    safety: SafetyRecord,
}

#[derive(Debug, Serialize)]
struct AgentTotals {
    id: u32,
    steps: u64,
    first_k: Option<u64>,
    last_k: Option<u64>,
    /// Its picture over the selected steps: mean GOSPA over every target,
    /// and over the connected ones (docs/traces.md, "Summary").
    gospa_m: Option<f64>,
    gospa_connected_m: Option<f64>,
    /// Unknown association: what matching its tracks to the targets
    /// counted over the selected steps (docs/traces.md, `tracking`).
    #[serde(skip_serializing_if = "Option::is_none")]
    tracking: Option<TrackingStats>,
    /// Over the steps with an estimate, every target pooled.
    mean_error_m: Option<f64>,
    rmse_position_m: Option<f64>,
    max_error_m: Option<f64>,
    mean_trace_p_m2: Option<f64>,
    /// Link-steps: requested by this agent, and active.
    links_requested: u64,
    links_active: u64,
    /// Shares to this agent the link model lost or made late; absent when 0.
    #[serde(skip_serializing_if = "is_zero")]
    shares_lost: u64,
    #[serde(skip_serializing_if = "is_zero")]
    shares_late: u64,
    sent: u64,
    received: u64,
    energy_left: Option<f64>,
    /// Battery spent over the selected steps.
    energy_used: f64,
    mean_objective: Option<f64>,
    planner_median_us: Option<f64>,
    planner_p99_us: Option<f64>,
    planner_total_ms: f64,
    rejected: u64,
    /// Requested link-steps that were active at their step, and their share
    /// of the requests, % (null without a request).
    links_granted: u64,
    link_grant_pct: Option<f64>,
    /// The closest this agent came to any peer, m, continuous as in
    /// summary.json (null when no peer's trace overlaps).
    min_separation_m: Option<f64>,
    /// Steps whose command the safety layer changed, and steps it could
    /// not meet a pair's demand in full.
    safety_bound: u64,
    safety_unmet: u64,
}

/// The run over the selected steps, every agent pooled: what summary.json's
/// `totals` holds over the whole run.
#[derive(Debug, PartialEq, Serialize)]
struct RunTotals {
    /// The smallest distance between two UAVs over the steps k in the
    /// range, each step's straight flight from k to k+1 included, m (null
    /// with one UAV).
    min_separation_m: Option<f64>,
    /// Pair-steps whose closest approach is under `uav.d-safe`.
    separation_violations: u64,
    d_safe_m: f64,
    /// Agent-steps whose command the safety layer changed, or whose pair
    /// demands it could not meet in full.
    safety_bound: u64,
    safety_unmet: u64,
    /// Link requests (link-steps) and those active at their step, and the
    /// grant rate, % (null without a request).
    link_requests: u64,
    links_granted: u64,
    link_grant_pct: Option<f64>,
}

// The JSON documents are structs, not `json!` maps, so that their keys keep
// the order of the table's columns.
#[derive(Serialize)]
struct StepsDoc<'a> {
    run: String,
    scenario: &'a str,
    mode: &'a str,
    agent: usize,
    rows: &'a [AgentStepRow],
}

#[derive(Serialize)]
struct TotalsDoc<'a> {
    run: String,
    scenario: &'a str,
    mode: &'a str,
    /// The `--steps` range totalled over, `[start, end)`; end null = to the end.
    steps_start: u64,
    steps_end: Option<u64>,
    agents: &'a [AgentTotals],
    totals: &'a RunTotals,
}

pub fn run(args: InspectArgs) -> Result<()> {
    let which = args.agent.map(|a| vec![a]);
    let data = RunData::load(&args.dir, which.as_deref())?;
    let range = args.steps.unwrap_or(StepRange {
        start: 0,
        end: None,
    });
    check_range(&data, &args, range)?;
    let agents: Vec<usize> = match args.agent {
        Some(a) => vec![a],
        None => (0..data.settings.n()).collect(),
    };
    let mut timing = Vec::new();
    for &i in &agents {
        timing.push(read_timing(&data.dir, i)?);
    }
    let out = match args.agent {
        Some(a) => {
            let rows = step_rows(&data, a, &timing[0], range);
            if args.json {
                let doc = StepsDoc {
                    run: data.dir.display().to_string(),
                    scenario: &data.settings.launch.scenario,
                    mode: data.settings.launch.mode.as_str(),
                    agent: a,
                    rows: &rows,
                };
                crate::json::to_string_pretty(&doc)? + "\n"
            } else {
                step_table(&data, a, &rows)
            }
        }
        None => {
            let sep = separation(&data.agents, data.settings.launch.uav.d_safe, range);
            let totals: Vec<AgentTotals> = agents
                .iter()
                .zip(&timing)
                .map(|(&i, t)| agent_totals(&data, i, t, range, sep.per_agent[i]))
                .collect();
            let run_totals = run_totals(&data, &totals, &sep);
            if args.json {
                let doc = TotalsDoc {
                    run: data.dir.display().to_string(),
                    scenario: &data.settings.launch.scenario,
                    mode: data.settings.launch.mode.as_str(),
                    steps_start: range.start,
                    steps_end: range.end,
                    agents: &totals,
                    totals: &run_totals,
                };
                crate::json::to_string_pretty(&doc)? + "\n"
            } else {
                totals_table(&data, &totals, &run_totals)
            }
        }
    };
    print!("{out}");
    Ok(())
}

/// A `--steps` range that selects nothing in this run is a mistake, not an
/// empty table.
fn check_range(data: &RunData, args: &InspectArgs, r: StepRange) -> Result<()> {
    let ks: Vec<u64> = data.agents.iter().flatten().map(|r| r.k).collect();
    let (Some(&lo), Some(&hi)) = (ks.iter().min(), ks.iter().max()) else {
        bail!("{}: the traces hold no records", data.dir.display());
    };
    if !ks.iter().any(|&k| r.contains(k)) {
        let shown = match r.end {
            Some(e) => format!("{}..{e}", r.start),
            None => format!("{}..", r.start),
        };
        bail!(
            "--steps {shown}: no such steps; the {} trace(s) hold k = {lo}..={hi}",
            if args.agent.is_some() {
                "agent's"
            } else {
                "run's"
            }
        );
    }
    Ok(())
}

fn read_timing(dir: &Path, i: usize) -> Result<Vec<TimingRecord>> {
    files::read_timing(&existing(&dir.join(format!("agent-{i}.timing.jsonl")))?)
}

fn timing_at(t: &[TimingRecord], k: u64) -> Option<f64> {
    t.get(k as usize)
        .filter(|x| x.k == k)
        .or_else(|| t.iter().find(|x| x.k == k))
        .map(files::planner_us)
}

fn step_rows(data: &RunData, a: usize, timing: &[TimingRecord], r: StepRange) -> Vec<AgentStepRow> {
    data.agents[a]
        .iter()
        .filter(|rec| r.contains(rec.k))
        .map(|rec| AgentStepRow {
            k: rec.k,
            position: rec.position,
            velocity: rec.velocity,
            targets: rec
                .targets
                .iter()
                .map(|t| {
                    let (estimate, error_m) = estimate_error(t, data.truth_of(rec.k, t.id));
                    TargetRow {
                        id: t.id,
                        estimate,
                        error_m,
                        trace_p_m2: t.cov.as_deref().and_then(trace_position),
                    }
                })
                .collect(),
            links_requested: rec.links_requested.clone(),
            links_active: rec.links_active.clone(),
            shares_lost: rec.shares_lost.clone(),
            shares_late: rec.shares_late.clone(),
            sent: rec.sent,
            received: rec.received,
            energy_left: rec.energy_left,
            objective: rec.planner.objective,
            objective_track: rec.planner.track,
            objective_energy: rec.planner.energy,
            evaluations: rec.planner.evaluations,
            planner_us: timing_at(timing, rec.k),
            rejected: rec.rejected.total,
            safety: rec.safety.clone(),
        })
        .collect()
}

/// The mean, `None` (null, a dash) over no values: [`stats::mean`]'s NaN.
fn mean(xs: &[f64]) -> Option<f64> {
    Some(stats::mean(xs)).filter(|m| !m.is_nan())
}

/// Closest approaches over the steps k in a range: `colro_core::metrics`'s, as
/// in summary.json (over the whole run the numbers are summary.json's).
fn separation(agents: &[Vec<AgentRecord>], d_safe: f64, r: StepRange) -> Separation {
    metrics::separation(agents, d_safe, |k| r.contains(k))
}

fn run_totals(data: &RunData, agents: &[AgentTotals], sep: &Separation) -> RunTotals {
    let requests = agents.iter().map(|a| a.links_requested).sum();
    let granted = agents.iter().map(|a| a.links_granted).sum();
    RunTotals {
        min_separation_m: sep.min,
        separation_violations: sep.violations,
        d_safe_m: data.settings.launch.uav.d_safe,
        safety_bound: agents.iter().map(|a| a.safety_bound).sum(),
        safety_unmet: agents.iter().map(|a| a.safety_unmet).sum(),
        link_requests: requests,
        links_granted: granted,
        link_grant_pct: grant_pct(requests, granted),
    }
}

/// Agent i's picture over the steps of `r`, from the records in range of
/// every agent loaded (the radio paths need the others': with `--agent`,
/// only the agents named make them).
fn picture_in(data: &RunData, i: usize, r: StepRange) -> colro_core::metrics::picture::Picture {
    let agents: Vec<Vec<AgentRecord>> = data
        .agents
        .iter()
        .map(|recs| recs.iter().filter(|x| r.contains(x.k)).cloned().collect())
        .collect();
    let s = &data.settings;
    colro_core::metrics::picture::pictures(s.m(), s.launch.uav.r_comm, &data.truth, &agents)
        .swap_remove(i)
}

fn agent_totals(
    data: &RunData,
    i: usize,
    timing: &[TimingRecord],
    r: StepRange,
    min_separation_m: Option<f64>,
) -> AgentTotals {
    let all = &data.agents[i];
    let recs: Vec<&AgentRecord> = all.iter().filter(|x| r.contains(x.k)).collect();
    let (mut errs, mut traces) = (Vec::new(), Vec::new());
    for rec in &recs {
        for t in &rec.targets {
            if let (_, Some(e)) = estimate_error(t, data.truth_of(rec.k, t.id)) {
                errs.push(e);
                if let Some(tr) = t.cov.as_deref().and_then(trace_position) {
                    traces.push(tr);
                }
            }
        }
    }
    // Energy spent inside the range: the battery before its first step (the
    // previous record's, or the full battery) less what is left after its last.
    let before = recs
        .first()
        .and_then(|f| all.iter().rev().find(|x| x.k < f.k))
        .map(|x| x.energy_left)
        .unwrap_or(data.settings.launch.uav.battery);
    let left = recs.last().map(|x| x.energy_left);
    let mut us: Vec<f64> = recs.iter().filter_map(|x| timing_at(timing, x.k)).collect();
    let total_ms = us.iter().sum::<f64>() / 1e3;
    let objectives: Vec<f64> = recs.iter().map(|x| x.planner.objective).collect();
    let links_requested = recs.iter().map(|x| x.links_requested.len() as u64).sum();
    let links_granted = recs
        .iter()
        .map(|x| {
            x.links_requested
                .iter()
                .filter(|j| x.links_active.contains(j))
                .count() as u64
        })
        .sum();
    let picture = picture_in(data, i, r);
    AgentTotals {
        id: i as u32,
        steps: recs.len() as u64,
        first_k: recs.first().map(|x| x.k),
        last_k: recs.last().map(|x| x.k),
        gospa_m: picture.gospa.map(|g| g.mean_m),
        gospa_connected_m: picture.gospa_connected.map(|g| g.mean_m),
        tracking: data.written.get(i).map(|w| {
            let recs: Vec<AgentRecord> = w.iter().filter(|x| r.contains(x.k)).cloned().collect();
            relabel(data.settings.m(), &data.truth, &recs).1
        }),
        mean_error_m: mean(&errs),
        rmse_position_m: mean(&errs.iter().map(|e| e * e).collect::<Vec<_>>()).map(f64::sqrt),
        max_error_m: errs.iter().copied().reduce(f64::max),
        mean_trace_p_m2: mean(&traces),
        links_requested,
        links_active: recs.iter().map(|x| x.links_active.len() as u64).sum(),
        shares_lost: recs.iter().map(|x| x.shares_lost.len() as u64).sum(),
        shares_late: recs.iter().map(|x| x.shares_late.len() as u64).sum(),
        sent: recs.iter().map(|x| x.sent).sum(),
        received: recs.iter().map(|x| x.received).sum(),
        energy_left: left,
        energy_used: left.map_or(0.0, |l| before - l),
        mean_objective: mean(&objectives),
        planner_median_us: (!us.is_empty()).then(|| quantile(&mut us, 0.5)),
        planner_p99_us: (!us.is_empty()).then(|| quantile(&mut us, 0.99)),
        planner_total_ms: total_ms,
        rejected: recs.iter().map(|x| x.rejected.total).sum(),
        links_granted,
        link_grant_pct: grant_pct(links_requested, links_granted),
        min_separation_m,
        safety_bound: recs.iter().filter(|x| !x.safety.bound.is_empty()).count() as u64,
        safety_unmet: recs.iter().filter(|x| x.safety.unmet).count() as u64,
    }
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

fn opt(v: Option<f64>, prec: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.prec$}"),
        Some(x) => format!("{x}"),
        None => "-".into(),
    }
}

fn ids(v: &[u32]) -> String {
    if v.is_empty() {
        "-".into()
    } else {
        v.iter().map(u32::to_string).collect::<Vec<_>>().join(",")
    }
}

fn header(data: &RunData) -> String {
    let l = &data.settings.launch;
    // The loaded traces' longest: short of the launch file's when the run
    // ended early (interrupted, killed), which the header says.
    let went = data
        .agents
        .iter()
        .map(|r| r.len() as u64)
        .max()
        .unwrap_or(0);
    let steps = if went > 0 && went < l.steps {
        format!("{went} of {} steps (the run ended early)", l.steps)
    } else {
        format!("{} steps", l.steps)
    };
    format!(
        "run {}: {}  seed {}  {}  {steps}  {} UAVs\n",
        data.dir.display(),
        l.scenario,
        l.seed,
        data.label(),
        data.settings.n()
    )
}

fn step_table(data: &RunData, a: usize, rows: &[AgentStepRow]) -> String {
    let ids_t = data.target_ids();
    // One target (today's scenarios) gets plain column names; several get
    // the target id in each name.
    let name = |base: &str, unit: &str, id: u32| {
        if ids_t.len() == 1 {
            format!("{base}_{unit}")
        } else {
            format!("{base}{id}_{unit}")
        }
    };
    let mut s = header(data);
    let _ = writeln!(
        s,
        "agent {a}, one row per step (error against truth at the same k)"
    );
    let mut columns = vec![("k".to_string(), 5), ("x_m".into(), 9), ("y_m".into(), 9)];
    for &id in &ids_t {
        columns.push((name("err", "m", id), 9));
        columns.push((name("trP", "m2", id), 10));
    }
    for (c, w) in [
        ("req", 8),
        ("active", 8),
        ("out", 4),
        ("in", 4),
        ("energy", 8),
        ("objective", 10),
        ("plan_us", 9),
        ("rej", 4),
        ("bound", 6),
        ("inside", 6),
        ("unmet", 5),
    ] {
        columns.push((c.into(), w));
    }
    let mut table = Table::new(&columns);
    for r in rows {
        let mut cells: Vec<String> = vec![
            r.k.to_string(),
            format!("{:.1}", r.position[0]),
            format!("{:.1}", r.position[1]),
        ];
        for &id in &ids_t {
            let t = r.targets.iter().find(|t| t.id == id);
            cells.push(opt(t.and_then(|t| t.error_m), 2));
            cells.push(opt(t.and_then(|t| t.trace_p_m2), 2));
        }
        cells.extend([
            ids(&r.links_requested),
            ids(&r.links_active),
            r.sent.to_string(),
            r.received.to_string(),
            format!("{:.2}", r.energy_left),
            format!("{:.3}", r.objective),
            opt(r.planner_us, 0),
            r.rejected.to_string(),
            ids(&r.safety.bound),
            ids(&r.safety.inside),
            unmet(&r.safety).to_string(),
        ]);
        table.row_of(&cells);
    }
    s.push_str(&table.finish());
    s
}

/// Unknown association: per agent what matching its tracks to the targets
/// counted (docs/traces.md, `tracking`).
fn tracking_table(t: &[AgentTotals]) -> String {
    let mut s = String::from(
        "tracking: id_sw, lost: ID switches and track losses (followed: of a target it \
         followed); false: confirmed tracks of no target, summed over steps; confirm: steps \
         from each target's first to its first matched track\n",
    );
    let mut table = Table::new(&[
        ("agent", 5),
        ("id_sw", 5),
        ("lost", 5),
        ("followed", 8),
        ("false", 6),
        ("confirm", 12),
    ]);
    for a in t {
        let Some(x) = &a.tracking else { continue };
        let confirm: Vec<String> = x
            .confirm_steps
            .iter()
            .map(|c| c.map_or("-".into(), |c| c.to_string()))
            .collect();
        table.row(&[
            &a.id,
            &x.id_switches,
            &x.track_losses,
            &x.followed_losses,
            &x.false_track_steps,
            &confirm.join(","),
        ]);
    }
    s.push_str(&table.finish());
    s
}

/// The safety layer's verdict on a step: `brake`, `yes` (relaxed), or `-`.
fn unmet(s: &SafetyRecord) -> &'static str {
    match (s.braked, s.unmet) {
        (true, _) => "brake",
        (false, true) => "yes",
        (false, false) => "-",
    }
}

fn totals_table(data: &RunData, t: &[AgentTotals], run: &RunTotals) -> String {
    let mut s = header(data);
    let _ = writeln!(
        s,
        "one row per agent; links are link-steps, energy in link-cost units"
    );
    let _ = writeln!(
        s,
        "gospa, gospa_c: mean GOSPA over every target and over those a radio path connected \
         to a follower, m; grant: requests active at their step; min_sep: closest approach to \
         any peer, m; bound, unmet: steps the safety layer changed the command, could not meet \
         a demand"
    );
    let mut table = Table::new(&[
        ("agent", 5),
        ("steps", 5),
        ("gospa", 8),
        ("gospa_c", 8),
        ("mean_err", 9),
        ("rmse_m", 9),
        ("max_err", 9),
        ("mean_trP", 10),
        ("req", 5),
        ("active", 6),
        ("out", 5),
        ("in", 5),
        ("e_left", 8),
        ("e_used", 8),
        ("mean_obj", 10),
        ("plan_med", 9),
        ("plan_p99", 9),
        ("rej", 4),
        ("grant", 7),
        ("min_sep", 8),
        ("bound", 5),
        ("unmet", 5),
    ]);
    for a in t {
        table.row(&[
            &a.id,
            &a.steps,
            &opt(a.gospa_m, 3),
            &opt(a.gospa_connected_m, 3),
            &opt(a.mean_error_m, 3),
            &opt(a.rmse_position_m, 3),
            &opt(a.max_error_m, 2),
            &opt(a.mean_trace_p_m2, 3),
            &a.links_requested,
            &a.links_active,
            &a.sent,
            &a.received,
            &opt(a.energy_left, 2),
            &format!("{:.2}", a.energy_used),
            &opt(a.mean_objective, 3),
            &format!("{}us", opt(a.planner_median_us, 0)),
            &format!("{}us", opt(a.planner_p99_us, 0)),
            &a.rejected,
            &pct_cell(a.link_grant_pct),
            &metres_cell(a.min_separation_m),
            &a.safety_bound,
            &a.safety_unmet,
        ]);
    }
    s.push_str(&table.finish());
    if t.iter().any(|a| a.tracking.is_some()) {
        s.push_str(&tracking_table(t));
    }
    let _ = writeln!(
        s,
        "run: min separation {}, {} pair-step(s) under d-safe = {} m\n     \
         safety layer bound {}, unmet {} agent-step(s); links granted {} of {} requested ({})",
        metres_text(run.min_separation_m),
        run.separation_violations,
        run.d_safe_m,
        run.safety_bound,
        run.safety_unmet,
        run.links_granted,
        run.link_requests,
        pct_cell(run.link_grant_pct)
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_ranges_parse() {
        let r = |s| parse_steps(s).unwrap();
        assert_eq!(
            r("3..7"),
            StepRange {
                start: 3,
                end: Some(7)
            }
        );
        assert_eq!(
            r("3..=7"),
            StepRange {
                start: 3,
                end: Some(8)
            }
        );
        assert_eq!(
            r("5"),
            StepRange {
                start: 5,
                end: Some(6)
            }
        );
        assert_eq!(
            r("..4"),
            StepRange {
                start: 0,
                end: Some(4)
            }
        );
        assert_eq!(
            r("10.."),
            StepRange {
                start: 10,
                end: None
            }
        );
        assert!(r("3..7").contains(6) && !r("3..7").contains(7));
        for bad in ["7..3", "3..3", "a..b", "1..x", "-1..4", "", "1...4"] {
            assert!(parse_steps(bad).is_err(), "{bad}");
        }
    }

    /// A record at step k, position `at`, with these links and safety
    /// fields; the rest empty.
    fn rec(
        k: u64,
        at: [f64; 2],
        requested: &[u32],
        active: &[u32],
        bound: &[u32],
        unmet: bool,
    ) -> AgentRecord {
        serde_json::from_value(serde_json::json!({
            "k": k, "position": at, "velocity": [0.0, 0.0], "targets": [], "fused": [],
            "links_requested": requested, "links_active": active, "peers_lost": [], "missed": [],
            "sent": 0, "received": 0, "bytes_sent": 0, "bytes_received": 0, "energy_left": 1000.0,
            "planner": {"solver": "dp", "objective": 0.0, "track": 0.0, "energy": 0.0,
                        "evaluations": 0, "centroid": [0.0, 0.0], "next_links": []},
            "rejected": {"total": 0, "non_finite": 0, "bad_covariance": 0, "wrong_step": 0,
                         "unexpected_sender": 0, "duplicate": 0, "unknown_target": 0,
                         "malformed": 0, "spoofed": 0},
            "repairs": 0,
            "safety": {"bound": bound, "inside": [], "unmet": unmet, "relaxed": 0.0, "braked": unmet},
        }))
        .unwrap()
    }

    /// Three UAVs. A flies (0,0) → (10,0) over step 0 and stays; B flies
    /// (10,−5) → (0,−5) and stays: their offset A − B goes from (−10,5) to
    /// (10,5), so they are √125 ≈ 11.18 m apart at both instants and 5 m
    /// apart halfway (τ = ½), under d-safe = 6 m: one violation, which the
    /// instants alone would miss. C sits at (100,100) and its trace ends
    /// at k = 1, so its step 1 counts the instant only; it comes closest
    /// to A at A's (10,0): √(90² + 100²) = √18100 ≈ 134.5 m.
    fn three() -> Vec<Vec<AgentRecord>> {
        vec![
            vec![
                rec(0, [0.0, 0.0], &[1], &[1], &[1], false),
                rec(1, [10.0, 0.0], &[1, 2], &[1], &[], true),
                rec(2, [10.0, 0.0], &[], &[], &[], false),
            ],
            vec![
                rec(0, [10.0, -5.0], &[], &[1], &[0], false),
                rec(1, [0.0, -5.0], &[], &[0], &[], false),
                rec(2, [0.0, -5.0], &[], &[], &[], false),
            ],
            vec![
                rec(0, [100.0, 100.0], &[], &[], &[], false),
                rec(1, [100.0, 100.0], &[], &[], &[], false),
            ],
        ]
    }

    #[test]
    fn separation_counts_the_closest_approach_inside_a_step() {
        let all = StepRange {
            start: 0,
            end: None,
        };
        let s = separation(&three(), 6.0, all);
        assert_eq!(s.min, Some(5.0));
        assert_eq!(s.violations, 1);
        assert_eq!(s.per_agent[..2], [Some(5.0), Some(5.0)]);
        assert!((s.per_agent[2].unwrap() - 18100f64.sqrt()).abs() < 1e-12);
        // From step 1 on, A and B no longer move: √125 apart, no violation.
        let later = separation(&three(), 6.0, parse_steps("1..").unwrap());
        assert!((later.min.unwrap() - 125f64.sqrt()).abs() < 1e-12);
        assert_eq!(later.violations, 0);
        // One UAV: no pair, no separation.
        let one = separation(&three()[..1], 6.0, all);
        assert_eq!((one.min, one.violations), (None, 0));
    }

    #[test]
    fn totals_pool_the_safety_layer_and_the_link_grants() {
        let file = format!(
            "{}/../../launch/single-3uav.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let text = std::fs::read_to_string(&file).unwrap();
        let data = RunData {
            dir: PathBuf::from("hand-made"),
            settings: colro_core::settings::parse(&file, &text, &["uav.d-safe=6.0".into()])
                .unwrap(),
            truth: Vec::new(),
            agents: three(),
            written: Vec::new(),
        };
        let all = StepRange {
            start: 0,
            end: None,
        };
        let sep = separation(&data.agents, data.settings.launch.uav.d_safe, all);
        let agents: Vec<AgentTotals> = (0..3)
            .map(|i| agent_totals(&data, i, &[], all, sep.per_agent[i]))
            .collect();
        // A: requests 1 + 2 = 3, of which 1 (k 0) + 1 (k 1: peer 1, not 2)
        // were active: 2 of 3; bound at k 0, unmet (braked) at k 1.
        let a = &agents[0];
        assert_eq!((a.links_requested, a.links_granted), (3, 2));
        assert!((a.link_grant_pct.unwrap() - 200.0 / 3.0).abs() < 1e-12);
        assert_eq!((a.safety_bound, a.safety_unmet), (1, 1));
        assert_eq!(a.min_separation_m, Some(5.0));
        // B requested nothing (its links were A's): no grant rate.
        assert_eq!(
            (agents[1].link_grant_pct, agents[1].safety_bound),
            (None, 1)
        );
        let run = run_totals(&data, &agents, &sep);
        assert_eq!(
            run,
            RunTotals {
                min_separation_m: Some(5.0),
                separation_violations: 1,
                d_safe_m: 6.0,
                safety_bound: 2,
                safety_unmet: 1,
                link_requests: 3,
                links_granted: 2,
                link_grant_pct: grant_pct(3, 2),
            }
        );
        let table = totals_table(&data, &agents, &run);
        assert!(table.contains("66.7 %"), "{table}");
        assert!(
            table.contains("run: min separation 5.00 m, 1 pair-step(s) under d-safe = 6 m"),
            "{table}"
        );
        assert!(
            table.contains("links granted 2 of 3 requested (66.7 %)"),
            "{table}"
        );
        // The per-step view flags the braked step.
        let rows = step_rows(&data, 0, &[], all);
        assert_eq!(rows[0].safety.bound, [1]);
        assert_eq!(unmet(&rows[1].safety), "brake");
        assert_eq!(unmet(&rows[2].safety), "-");
    }

    #[test]
    fn trace_of_the_position_block() {
        let mut cov = vec![0.0; 36];
        cov[0] = 2.0;
        cov[7] = 3.0;
        cov[14] = 100.0;
        assert_eq!(trace_position(&cov), Some(5.0));
        assert_eq!(trace_position(&[1.0]), None);
    }
}

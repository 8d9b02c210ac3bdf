//! Summaries: traces + truth → `summary.json` and the printed table.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use colro_core::metrics::{AgentStats, Summary, Totals, summarize};
use colro_core::settings::Settings;
use colro_core::trace::{AgentRecord, TruthRecord};
use serde::Serialize;

use crate::files::{read_timing_us, read_trace, read_truth};
use crate::table::Table;

/// Read a run directory's traces and summarize them.
pub fn summarize_dir(
    dir: &Path,
    settings: &Settings,
    in_process: bool,
    wall_s: Option<f64>,
    failed: &[u32],
) -> Result<Summary> {
    let of = |name: String| dir.join(name);
    summarize_files(
        &of("truth.jsonl".into()),
        |i| {
            (
                of(format!("agent-{i}.jsonl")),
                of(format!("agent-{i}.timing.jsonl")),
            )
        },
        settings,
        in_process,
        wall_s,
        failed,
    )
}

/// [`summarize_dir`] of traces wherever they are: `truth`, and agent i's
/// trace and timing at `agent(i)`. A lost agent may have left no trace
/// at all: counted, not an error.
pub fn summarize_files(
    truth: &Path,
    agent: impl Fn(usize) -> (std::path::PathBuf, std::path::PathBuf),
    settings: &Settings,
    in_process: bool,
    wall_s: Option<f64>,
    failed: &[u32],
) -> Result<Summary> {
    let steps = settings.launch.steps;
    let truth: Vec<TruthRecord> = read_truth(truth, steps)?;
    let mut agents: Vec<Vec<AgentRecord>> = Vec::new();
    let mut timing = Vec::new();
    for i in 0..settings.n() {
        let (p, t) = agent(i);
        agents.push(if p.exists() {
            read_trace(&p, steps)?
        } else {
            Vec::new()
        });
        timing.push(if t.exists() {
            read_timing_us(&t)?
        } else {
            Vec::new()
        });
    }
    Ok(summarize(
        settings, in_process, wall_s, &truth, &agents, &timing, failed,
    ))
}

pub fn write(dir: &Path, s: &Summary) -> Result<()> {
    let p = dir.join("summary.json");
    std::fs::write(&p, crate::json::to_string_pretty(s)? + "\n")
        .with_context(|| format!("writing {}", p.display()))
}

/// The link grant rate, `links_granted / link_requests`, in percent;
/// `None` without a request.
pub fn grant_pct(requests: u64, granted: u64) -> Option<f64> {
    (requests > 0).then(|| 100.0 * granted as f64 / requests as f64)
}

/// A grant rate for a table: `97.3 %`, or `—` without a request.
pub fn pct_cell(pct: Option<f64>) -> String {
    pct.map_or_else(|| "—".to_string(), |p| format!("{p:.1} %"))
}

/// A separation for a table, m: `—` without one (a run with one UAV).
pub fn metres_cell(d: Option<f64>) -> String {
    d.map_or_else(|| "—".to_string(), |d| format!("{d:.2}"))
}

/// A GOSPA for a table, m: `—` without one.
pub fn gospa_cell(g: Option<f64>) -> String {
    g.map_or_else(|| "—".to_string(), |g| format!("{g:.3}"))
}

/// A separation in a sentence: `20.02 m`, or `—`.
pub fn metres_text(d: Option<f64>) -> String {
    d.map_or_else(|| "—".to_string(), |d| format!("{d:.2} m"))
}

/// The smallest of the runs' minimum separations (runs with one UAV have
/// none; `None` when no run has one).
pub fn min_separation(runs: impl IntoIterator<Item = Option<f64>>) -> Option<f64> {
    runs.into_iter().flatten().reduce(f64::min)
}

pub fn print(s: &Summary) {
    print!("{}", table(s));
}

/// What `colro run --json` and `colro summary --json` print: the table's
/// content as one object. Built from the same [`Summary`] as `summary.json`
/// (same field names and values), with the run directory and the table's
/// grant rates added; the per-target and per-step figures stay in
/// `summary.json`.
#[derive(Debug, Serialize)]
pub struct TableJson<'a> {
    /// The run directory (the line the table ends with).
    pub run_dir: String,
    pub scenario: &'a str,
    pub seed: u64,
    pub mode: &'a str,
    pub steps: u64,
    pub steps_run: u64,
    pub n: usize,
    pub in_process: bool,
    pub wall_s: Option<f64>,
    pub lost_agents: &'a [u32],
    pub restarts: &'a [u32],
    pub agents: Vec<AgentJson<'a>>,
    pub totals: TotalsJson<'a>,
}

/// One agent's row: its `summary.json` entry and the `granted` column.
#[derive(Debug, Serialize)]
pub struct AgentJson<'a> {
    #[serde(flatten)]
    pub stats: &'a AgentStats,
    /// `links_granted / link_requests`, %; null without a request.
    pub grant_pct: Option<f64>,
}

/// The `all` row and the line under it: `summary.json`'s `totals` and the
/// `granted` column.
#[derive(Debug, Serialize)]
pub struct TotalsJson<'a> {
    #[serde(flatten)]
    pub totals: &'a Totals,
    /// `links_granted / link_requests`, %; null without a request.
    pub grant_pct: Option<f64>,
}

impl<'a> TableJson<'a> {
    pub fn new(s: &'a Summary, run_dir: &Path) -> Self {
        TableJson {
            run_dir: run_dir.display().to_string(),
            scenario: &s.scenario,
            seed: s.seed,
            mode: &s.mode,
            steps: s.steps,
            steps_run: s.steps_run,
            n: s.n,
            in_process: s.in_process,
            wall_s: s.wall_s,
            lost_agents: &s.lost_agents,
            restarts: &s.restarts,
            agents: s
                .agents
                .iter()
                .map(|a| AgentJson {
                    stats: a,
                    grant_pct: grant_pct(a.link_requests, a.links_granted),
                })
                .collect(),
            totals: TotalsJson {
                totals: &s.totals,
                grant_pct: grant_pct(s.totals.link_requests, s.totals.links_granted),
            },
        }
    }
}

/// Print `--json`'s object, alone on stdout.
pub fn print_json(s: &Summary, run_dir: &Path) -> Result<()> {
    println!(
        "{}",
        crate::json::to_string_pretty(&TableJson::new(s, run_dir))?
    );
    Ok(())
}

/// The table `colro run` and `colro summary` print.
pub fn table(s: &Summary) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "colro run: {}  seed {}  mode {}  {}  {} UAVs  {}  {}",
        s.scenario,
        s.seed,
        s.mode,
        if s.steps_run < s.steps {
            format!("{} of {} steps", s.steps_run, s.steps)
        } else {
            format!("{} steps", s.steps)
        },
        s.n,
        if s.in_process {
            "in-process"
        } else {
            "multi-process"
        },
        match s.wall_s {
            Some(w) => format!("wall {w:.2} s"),
            None => "wall unknown".into(),
        }
    );
    if s.steps_run < s.steps {
        let _ = writeln!(
            o,
            "the run ended early, after {} of its {} steps: the figures are of those",
            s.steps_run, s.steps
        );
    }
    let mut table = Table::new(&[
        ("agent", 6),
        ("gospa_m", 8),
        ("gospa_c", 8),
        ("rmse_m", 9),
        ("trP_m2", 10),
        ("sent", 6),
        ("energy", 8),
        ("duty", 6),
        ("rejected", 8),
        ("plan_med", 10),
        ("plan_p99", 9),
        ("granted", 8),
    ]);
    for a in &s.agents {
        table.row(&[
            &a.id,
            &gospa_cell(a.gospa.map(|g| g.mean_m)),
            &gospa_cell(a.gospa_connected.map(|g| g.mean_m)),
            &format!("{:.3}", a.rmse_position_m),
            &format!("{:.3}", a.mean_trace_position_m2),
            &a.messages_sent,
            &format!("{:.1}", a.energy_used),
            &format!("{:.3}", a.link_duty),
            &a.rejected,
            &format!("{:.0}us", a.planner.median_us),
            &format!("{:.0}us", a.planner.p99_us),
            &pct_cell(grant_pct(a.link_requests, a.links_granted)),
        ]);
    }
    let t = &s.totals;
    table.row(&[
        &"all",
        &gospa_cell(t.gospa_m),
        &gospa_cell(t.gospa_connected_m),
        &format!("{:.3}", t.rmse_position_m),
        &format!("{:.3}", t.mean_trace_position_m2),
        &t.messages_sent,
        &format!("{:.1}", t.energy_used),
        &format!("{:.3}", t.link_duty),
        &t.rejected,
        &format!("{:.0}us", t.planner.median_us),
        &format!("{:.0}us", t.planner.p99_us),
        &pct_cell(grant_pct(t.link_requests, t.links_granted)),
    ]);
    o.push_str(&table.finish());
    let _ = writeln!(
        o,
        "separation: min {}, {} pair-step(s) under d-safe; safety layer: bound {}, unmet {} agent-step(s); links: {} of {} requests granted",
        metres_text(t.min_separation_m),
        t.separation_violations,
        t.safety_bound,
        t.safety_unmet,
        t.links_granted,
        t.link_requests
    );
    let _ = writeln!(
        o,
        "picture: swarm estimate GOSPA {}; position NEES {} (2 when consistent; from step {})",
        t.swarm_gospa
            .map_or_else(|| "—".to_string(), |g| format!("{:.3} m", g.mean_m)),
        t.mean_nees_position
            .map_or_else(|| "—".to_string(), |x| format!("{x:.2}")),
        colro_core::metrics::picture::NEES_FROM
    );
    // Unknown association only (the summary has it only then).
    if let Some(tr) = &t.tracking {
        let confirm: Vec<String> = tr
            .confirm_steps
            .iter()
            .map(|c| c.map_or_else(|| "never".to_string(), |c| c.to_string()))
            .collect();
        let _ = writeln!(
            o,
            "tracking: {} ID switch(es), {} track loss(es) ({} of a followed target), {} false-track step(s); steps to confirm each target (slowest agent): {}",
            tr.id_switches,
            tr.track_losses,
            tr.followed_losses,
            tr.false_track_steps,
            confirm.join(", ")
        );
    }
    // Only impaired runs have the line, so unimpaired tables keep theirs.
    if t.shares_lost + t.shares_late > 0 {
        let _ = writeln!(
            o,
            "link impairments: {} share(s) lost, {} late, of {} sent",
            t.shares_lost, t.shares_late, t.messages_sent
        );
    }
    if !s.lost_agents.is_empty() {
        let _ = writeln!(o, "lost agents: {:?}", s.lost_agents);
    }
    o
}

/// `colro summary DIR [--json]`: recompute from the files of a finished run.
pub fn print_existing(dir: &Path, json: bool) -> Result<()> {
    // A study's directory is not a run's: say which it is and what reads it.
    if dir.join("sweep.csv").is_file() {
        return Err(crate::Usage(format!(
            "{} is a sweep directory (sweep.csv, sweep.json), not a run's: its table was printed by \
             `colro sweep`; `colro plot {0}` draws its front, `colro compare {0} OTHER` pairs it",
            dir.display()
        ))
        .into());
    }
    if dir.join("runs.csv").is_file() {
        return Err(crate::Usage(format!(
            "{} is a Monte Carlo directory (runs.csv, steps.csv, summary.json), not a run's: \
             its tests are in summary.json; `colro plot {0}` draws Fig. 13",
            dir.display()
        ))
        .into());
    }
    if !dir.is_dir() {
        return Err(crate::Usage(format!("{}: no such run directory", dir.display())).into());
    }
    let launch = dir.join("launch.toml");
    if !launch.exists() {
        return Err(crate::Usage(crate::files::not_a_run(dir)).into());
    }
    let text = std::fs::read_to_string(&launch)
        .with_context(|| format!("reading {}", launch.display()))?;
    let settings = colro_core::settings::parse_saved(&launch.display().to_string(), &text)?;
    // What only the run itself knew (its clock, its failed processes) is in
    // the summary.json it wrote as it ended; a run that did not end wrote none.
    let written = dir.join("summary.json");
    let old: Option<Summary> = match std::fs::read_to_string(&written) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            eprintln!(
                "colro: {} has no summary.json: the run did not end (interrupted, or colro was \
                 killed); its wall time and any failed process are not known",
                dir.display()
            );
            None
        }
        read => match read
            .map_err(|e| e.to_string())
            .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
        {
            Ok(s) => Some(s),
            Err(e) => {
                eprintln!(
                    "colro: {}: {e}; summarizing the traces alone",
                    written.display()
                );
                None
            }
        },
    };
    let (in_process, wall, failed, restarts) = old
        .map(|o| (o.in_process, o.wall_s, o.lost_agents, o.restarts))
        .unwrap_or((false, None, Vec::new(), Vec::new()));
    let mut s = summarize_dir(dir, &settings, in_process, wall, &failed)?;
    // Not in the traces: only the run that restarted its agents knew.
    s.restarts = restarts;
    if json {
        print_json(&s, dir)
    } else {
        print(&s);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use colro_core::metrics::PlannerStats;

    fn planner() -> PlannerStats {
        PlannerStats {
            name: "dp".into(),
            median_us: 450.0,
            p99_us: 4500.0,
            mean_evaluations: 180.0,
            deadline_misses: 0,
        }
    }

    fn agent(id: u32, requests: u64, granted: u64) -> AgentStats {
        AgentStats {
            id,
            steps: 10,
            rmse_position_m: 4.0,
            mean_error_m: 2.0,
            mean_trace_position_m2: 24.0,
            messages_sent: 2 * granted,
            messages_received: 2 * granted,
            energy_used: 0.5 * granted as f64,
            link_duty: 0.2,
            link_requests: requests,
            links_granted: granted,
            rejected: 0,
            missed: 0,
            shares_lost: 0,
            shares_late: 0,
            planner: planner(),
            gospa: None,
            gospa_connected: None,
            connected_steps: Vec::new(),
            mean_nees_position: None,
            tracking: None,
        }
    }

    fn hand_made() -> Summary {
        Summary {
            scenario: "hand-made".into(),
            seed: 1,
            mode: "colro".into(),
            steps: 10,
            steps_run: 10,
            n: 2,
            in_process: true,
            wall_s: Some(0.1),
            lost_agents: Vec::new(),
            restarts: Vec::new(),
            agents: vec![agent(0, 4, 3), agent(1, 0, 0)],
            totals: Totals {
                rmse_position_m: 4.0,
                mean_error_m: 2.0,
                mean_trace_position_m2: 24.0,
                messages_sent: 6,
                energy_used: 1.5,
                link_duty: 0.3,
                link_requests: 4,
                links_granted: 3,
                rejected: 0,
                missed: 0,
                shares_lost: 0,
                shares_late: 0,
                planner: planner(),
                min_separation_m: Some(19.876),
                separation_violations: 2,
                safety_bound: 7,
                safety_unmet: 1,
                gospa_m: Some(3.25),
                gospa_connected_m: None,
                swarm_gospa: None,
                mean_nees_position: Some(2.5),
                tracking: None,
            },
            targets: Vec::new(),
            communication_cost_by_step: Vec::new(),
        }
    }

    #[test]
    fn the_table_shows_grant_rates_separation_and_the_safety_layer() {
        // Agent 0 had 3 of 4 requests granted (75 %), agent 1 requested
        // nothing (—); pooled, 3 of 4 (75 %).
        let s = hand_made();
        let t = table(&s);
        let lines: Vec<&str> = t.lines().collect();
        assert!(lines[1].ends_with("granted"), "{t}");
        assert!(lines[2].ends_with("  75.0 %"), "{t}");
        assert!(lines[3].ends_with("       —"), "{t}");
        assert!(
            lines[4].starts_with("   all") && lines[4].ends_with("  75.0 %"),
            "{t}"
        );
        // The picture's columns lead: the mean GOSPA, and `—` for what the
        // summary lacks (no connected step).
        assert!(lines[1].starts_with(" agent  gospa_m  gospa_c"), "{t}");
        assert!(lines[4].starts_with("   all    3.250        —"), "{t}");
        assert_eq!(
            lines[5],
            "separation: min 19.88 m, 2 pair-step(s) under d-safe; safety layer: bound 7, \
             unmet 1 agent-step(s); links: 3 of 4 requests granted"
        );
        assert_eq!(
            lines[6],
            "picture: swarm estimate GOSPA —; position NEES 2.50 (2 when consistent; from step 30)"
        );
    }

    #[test]
    fn a_run_that_ended_early_says_so_and_its_clock_is_unknown() {
        let mut s = hand_made();
        s.steps_run = 4;
        s.wall_s = None;
        let t = table(&s);
        let lines: Vec<&str> = t.lines().collect();
        assert!(
            lines[0].ends_with("  4 of 10 steps  2 UAVs  in-process  wall unknown"),
            "{t}"
        );
        assert_eq!(
            lines[1],
            "the run ended early, after 4 of its 10 steps: the figures are of those"
        );
        // A whole run: neither.
        let t = table(&hand_made());
        assert!(
            t.lines()
                .next()
                .unwrap()
                .ends_with("  10 steps  2 UAVs  in-process  wall 0.10 s"),
            "{t}"
        );
        assert!(!t.contains("ended early"), "{t}");
    }

    #[test]
    fn grant_rates_and_least_separations() {
        assert_eq!(grant_pct(0, 0), None);
        assert_eq!(grant_pct(8, 6), Some(75.0));
        assert_eq!(pct_cell(None), "—");
        assert_eq!(pct_cell(Some(200.0 / 3.0)), "66.7 %");
        assert_eq!(metres_cell(None), "—");
        assert_eq!(metres_cell(Some(20.019_95)), "20.02");
        assert_eq!(metres_text(Some(20.019_95)), "20.02 m");
        assert_eq!(metres_text(None), "—");
        assert_eq!(min_separation([Some(3.5), None, Some(2.25)]), Some(2.25));
        assert_eq!(min_separation([None, None]), None);
    }

    #[test]
    fn summary_json_has_no_negative_zero() {
        let mut s = hand_made();
        s.totals.link_duty = -0.0;
        s.agents[1].energy_used = -0.0;
        s.communication_cost_by_step = vec![0.25, -0.0];
        let d = std::env::temp_dir().join(format!("colro-report-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        write(&d, &s).unwrap();
        let text = std::fs::read_to_string(d.join("summary.json")).unwrap();
        let _ = std::fs::remove_dir_all(&d);
        assert!(!text.contains("-0.0"), "{text}");
        // It reads back as the same summary (0.0 == -0.0).
        assert_eq!(serde_json::from_str::<Summary>(&text).unwrap(), s);
    }

    #[test]
    fn the_json_table_is_the_summary_with_grant_rates() {
        let s = hand_made();
        let v = serde_json::to_value(TableJson::new(&s, Path::new("runs/x"))).unwrap();
        let full = serde_json::to_value(&s).unwrap();
        assert_eq!(v["run_dir"], "runs/x");
        for k in [
            "scenario",
            "seed",
            "mode",
            "steps",
            "n",
            "in_process",
            "wall_s",
            "lost_agents",
            "restarts",
        ] {
            assert_eq!(v[k], full[k], "{k}");
        }
        // Each row: summary.json's fields, plus the `granted` column.
        let mut a0 = full["agents"][0].clone();
        a0["grant_pct"] = 75.0.into();
        assert_eq!(v["agents"][0], a0);
        assert_eq!(v["agents"][1]["grant_pct"], serde_json::Value::Null);
        let mut t = full["totals"].clone();
        t["grant_pct"] = 75.0.into();
        assert_eq!(v["totals"], t);
        // What the table does not show stays in summary.json.
        assert!(v.get("targets").is_none() && v.get("communication_cost_by_step").is_none());
    }
}

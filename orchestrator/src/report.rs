//! Summaries: traces + truth → `summary.json` and the printed table.

use std::path::Path;

use anyhow::{Context, Result};
use colro::config::Settings;
use colro::metrics::{Summary, summarize};
use colro::trace::{AgentRecord, TruthRecord};

use crate::files::{read_jsonl, read_timing_us};

/// Read a run directory's traces and summarize them.
pub fn summarize_dir(
    dir: &Path,
    settings: &Settings,
    in_process: bool,
    wall_s: f64,
    failed: &[u32],
) -> Result<Summary> {
    let truth: Vec<TruthRecord> = read_jsonl(&dir.join("truth.jsonl"))?;
    let mut agents: Vec<Vec<AgentRecord>> = Vec::new();
    let mut timing = Vec::new();
    for i in 0..settings.n() {
        let p = dir.join(format!("agent-{i}.jsonl"));
        // A lost agent may have left no trace at all: count it, don't fail.
        agents.push(if p.exists() {
            read_jsonl(&p)?
        } else {
            Vec::new()
        });
        let t = dir.join(format!("agent-{i}.timing.jsonl"));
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
    std::fs::write(&p, serde_json::to_string_pretty(s)? + "\n")
        .with_context(|| format!("writing {}", p.display()))
}

pub fn print(s: &Summary) {
    println!(
        "colro run: {}  seed {}  mode {}  {} steps  {} UAVs  {}  wall {:.2} s",
        s.scenario,
        s.seed,
        s.mode,
        s.steps,
        s.n,
        if s.in_process {
            "in-process"
        } else {
            "multi-process"
        },
        s.wall_s
    );
    println!(
        "{:>6} {:>9} {:>10} {:>6} {:>8} {:>6} {:>8} {:>10} {:>9}",
        "agent", "rmse_m", "trP_m2", "sent", "energy", "duty", "rejected", "plan_med", "plan_p99"
    );
    for a in &s.agents {
        println!(
            "{:>6} {:>9.3} {:>10.3} {:>6} {:>8.1} {:>6.3} {:>8} {:>8.0}us {:>7.0}us",
            a.id,
            a.rmse_position_m,
            a.mean_trace_position_m2,
            a.messages_sent,
            a.energy_used,
            a.link_duty,
            a.rejected,
            a.planner.median_us,
            a.planner.p99_us
        );
    }
    let t = &s.totals;
    println!(
        "{:>6} {:>9.3} {:>10.3} {:>6} {:>8.1} {:>6.3} {:>8} {:>8.0}us {:>7.0}us",
        "all",
        t.rmse_position_m,
        t.mean_trace_position_m2,
        t.messages_sent,
        t.energy_used,
        t.link_duty,
        t.rejected,
        t.planner.median_us,
        t.planner.p99_us
    );
    if !s.lost_agents.is_empty() {
        println!("lost agents: {:?}", s.lost_agents);
    }
}

/// `colro summary DIR`: recompute from the files of a finished run.
pub fn print_existing(dir: &Path) -> Result<()> {
    let launch = dir.join("launch.toml");
    let text = std::fs::read_to_string(&launch)
        .with_context(|| format!("reading {}", launch.display()))?;
    let settings = colro::config::parse(&launch.display().to_string(), &text, &[])?;
    let old: Option<Summary> = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let (in_process, wall, failed) = old
        .map(|o| (o.in_process, o.wall_s, o.lost_agents))
        .unwrap_or((false, 0.0, Vec::new()));
    let s = summarize_dir(dir, &settings, in_process, wall, &failed)?;
    print(&s);
    Ok(())
}

//! `colro bench planner [--json]`: decision time and optimality of the
//! solvers on a fixed, seeded set of planning instances
//! (`colro_core::planner::exhaustive::instance`: UAVs spread around one target,
//! a mid-run prior covariance, every peer available).
//!
//! Groups: n = 3 with H = 3, where `exhaustive` gives the reference optimum
//! and the gap of every other solver to it, and n = 3, 5, 9, 16, 32 with
//! H = 6 (the paper's horizon). Solvers: `dp` (with the default
//! `planner.dp.beam-rule`); `dp-cheapest` or `dp-spread`, dp with the other
//! beam rule, on the same instances; `pso` at its launch-file
//! defaults (the paper-like budget); `pso@dp` — the same swarm with as many
//! generations as make particles × iterations ≈ dp's evaluations on that
//! instance, i.e. PSO given dp's budget; `exhaustive` where feasible;
//! `dp-safety-off`, dp on the same instances with the safety layer off
//! (`controller.safety = "off"`: the roll-outs fly the field alone), the
//! layer's cost in the planner.
//! Times are wall-clock medians and 99th percentiles over repeated
//! decisions (each repeat the same seeded decision), ratios are against dp
//! in the same run. Timing belongs here, never in tests: the machine is
//! shared and noisy.

use std::fmt::Write as _;
use std::time::Instant;

use anyhow::Result;
use clap::{Args, Subcommand};
use colro_core::config::{PlannerCfg, PsoCfg, Safety};
use colro_core::metrics::quantile;
use colro_core::nbo::Problem;
use colro_core::planner::dp::BeamRule;
use colro_core::planner::exhaustive::{self, Exhaustive, instance};
use colro_core::planner::pso::Pso;
use colro_core::planner::{LinkPolicy, Planner, Solution, dp_from_config};
use colro_core::rng::stream;
use serde::Serialize;

use colro_data::stats::mean;
use colro_data::table::Table;

#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub what: BenchWhat,
}

#[derive(Subcommand, Debug)]
pub enum BenchWhat {
    /// Planner decision times and optimality gaps on seeded instances.
    Planner(PlannerBenchArgs),
    /// The step's protocol cost over real processes against one iceoryx2 hop.
    Step(crate::bench_step::StepBenchArgs),
}

#[derive(Args, Debug)]
pub struct PlannerBenchArgs {
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Seeded instances per group.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u64).range(1..))]
    pub variants: u64,
    /// Least repeats of each decision (more for fast ones, up to ~50 ms
    /// of repeats per decision, at most 50).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..))]
    pub repeats: u64,
}

/// Largest instance (link bits) the bench solves exhaustively.
const EXHAUSTIVE_BITS: usize = 8;

/// One solver on one group of instances.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub n: usize,
    pub horizon: usize,
    pub solver: String,
    pub instances: usize,
    pub median_us: f64,
    pub p99_us: f64,
    pub mean_objective: f64,
    pub mean_evaluations: f64,
    /// Mean and worst (objective − optimum)/optimum over the instances, %,
    /// when the exhaustive optimum exists.
    pub gap_mean_pct: Option<f64>,
    pub gap_max_pct: Option<f64>,
    /// This solver's median time over dp's.
    pub time_vs_dp: f64,
    /// Mean over instances of objective / dp's objective.
    pub objective_vs_dp: f64,
}

#[derive(Serialize)]
struct Report {
    variants: u64,
    beam_rule: BeamRule,
    pso_particles: usize,
    pso_iterations: usize,
    rows: Vec<Row>,
    multi: Vec<MultiRow>,
}

/// Several targets: one whole decision of an agent — clustering, assignment
/// (eqs. 9–12), then links and centroid (eq. 15) by dp — timed at every
/// step of an in-process run of a paper III-B scenario, over all agents.
#[derive(Clone, Debug, Serialize)]
pub struct MultiRow {
    pub scenario: String,
    /// `[fusion] mode`: the fused decision (tracks in the picture) or the
    /// paper's.
    pub fusion: &'static str,
    pub n: usize,
    pub m: usize,
    pub steps: u64,
    pub decisions: usize,
    pub median_us: f64,
    pub p99_us: f64,
    /// Mean over decisions of the clusters the deciding UAV saw.
    pub mean_clusters: f64,
    /// Mean over decisions of the targets the UAV followed (eq. 13's terms).
    pub mean_followed: f64,
}

/// The paper III-B scenarios, built in: the bench runs from any directory.
const MULTI_5_3: &str = include_str!("../../../launch/multi-5uav-3tgt.toml");
const MULTI_9_5: &str = include_str!("../../../launch/multi-9uav-5tgt.toml");

/// `text` with only its first `m` targets, run for `steps` steps: the
/// decision time against m at a fixed swarm.
fn multi_row(name: &str, text: &str, m: usize, steps: u64, tracks: bool) -> Result<MultiRow> {
    let mut table: toml::Table = toml::from_str(text)?;
    if let Some(toml::Value::Array(t)) = table.get_mut("targets") {
        t.truncate(m);
    }
    let fusion = if tracks { "tracks" } else { "measurements" };
    let sets = [
        format!("steps={steps}"),
        format!("fusion.mode=\"{fusion}\""),
    ];
    let settings = colro_core::settings::parse(name, &toml::to_string(&table)?, &sets)?;
    let mut sink = colro_core::inproc::Collect::default();
    colro_core::inproc::run(
        &settings,
        settings.launch.seed,
        msgs::WIRE_SIZES,
        &mut sink,
        &mut colro_run::batch::WallTimer,
    );
    let mut times: Vec<f64> = sink.timing_us.iter().flatten().copied().collect();
    let recs: Vec<&colro_core::trace::AgentRecord> = sink.agents.iter().flatten().collect();
    let per = |f: &dyn Fn(&colro_core::trace::AgentRecord) -> usize| {
        mean(&recs.iter().map(|r| f(r) as f64).collect::<Vec<_>>())
    };
    Ok(MultiRow {
        scenario: settings.launch.scenario.clone(),
        fusion,
        n: settings.n(),
        m: settings.m(),
        steps,
        decisions: times.len(),
        median_us: quantile(&mut times, 0.5),
        p99_us: quantile(&mut times, 0.99),
        mean_clusters: per(&|r| r.assignment.as_ref().map_or(1, |a| a.clusters.len())),
        mean_followed: per(&|r| r.assignment.as_ref().map_or(1, |a| a.targets.len())),
    })
}

/// Repeat one decision: the solution (the same every time: seeded) and
/// the wall time of each repeat, µs.
fn time_decision(
    planner: &mut dyn Planner,
    prob: &Problem,
    seed: u64,
    min_repeats: u64,
    times: &mut Vec<f64>,
) -> Solution {
    let mut total = 0.0;
    let mut reps = 0;
    loop {
        let mut rng = stream(seed, "planner", prob.me as u64);
        let t = Instant::now();
        let sol = planner.plan(prob, LinkPolicy::Free, &mut rng, None);
        let us = t.elapsed().as_secs_f64() * 1e6;
        times.push(us);
        total += us;
        reps += 1;
        if reps >= min_repeats && (total >= 50_000.0 || reps >= 50) {
            return sol;
        }
    }
}

struct Acc {
    name: String,
    times: Vec<f64>,
    objectives: Vec<f64>,
    evaluations: Vec<f64>,
}

impl Acc {
    fn new(name: &str) -> Self {
        Acc {
            name: name.into(),
            times: Vec::new(),
            objectives: Vec::new(),
            evaluations: Vec::new(),
        }
    }
    fn push(&mut self, s: &Solution) {
        self.objectives.push(s.eval.objective);
        self.evaluations.push(s.evaluations as f64);
    }
}

/// Measure one (n, H) group.
fn group(n: usize, h: usize, args: &PlannerBenchArgs, cfg: &PlannerCfg) -> Vec<Row> {
    // The optimum costs 2^bits centroid searches: fine at n = 3, H = 3
    // (6 bits), seconds per decision at 12 bits, hours at 24.
    let with_exhaustive = exhaustive::feasible(n - 1, h) && (n - 1) * h <= EXHAUSTIVE_BITS;
    let mut dp = dp_from_config(cfg);
    // The beam rule the default does not use, measured beside it.
    let other_rule = match cfg.dp.beam_rule {
        BeamRule::Spread => BeamRule::Cheapest,
        BeamRule::Cheapest => BeamRule::Spread,
    };
    let mut dp_other = dp.clone().with_beam_rule(other_rule);
    let pso_with = |iterations: usize| {
        let swarm = PsoCfg {
            iterations,
            ..cfg.pso.clone()
        };
        Pso::from_cfg(&swarm, cfg.max_offset)
    };
    let mut pso = pso_with(cfg.pso.iterations);
    let mut ex = Exhaustive::around(dp.clone());
    let mut accs = vec![
        Acc::new("dp"),
        Acc::new(&format!("dp-{}", other_rule.as_str())),
        Acc::new("pso"),
        Acc::new("pso@dp"),
    ];
    if with_exhaustive {
        accs.push(Acc::new("exhaustive"));
    }
    accs.push(Acc::new("dp-safety-off"));
    let off = accs.len() - 1;
    for v in 0..args.variants {
        let prob = instance(n, h, v);
        let seed = 1000 + v;
        let d = time_decision(&mut dp, &prob, seed, args.repeats, &mut accs[0].times);
        accs[0].push(&d);
        let o = time_decision(&mut dp_other, &prob, seed, args.repeats, &mut accs[1].times);
        accs[1].push(&o);
        let s = time_decision(&mut pso, &prob, seed, args.repeats, &mut accs[2].times);
        accs[2].push(&s);
        // PSO given dp's budget on this instance (its 2 constant-policy
        // checks aside).
        let iters = ((d.evaluations as f64 / cfg.pso.particles as f64).round() as usize).max(1);
        let mut matched = pso_with(iters);
        let m = time_decision(&mut matched, &prob, seed, args.repeats, &mut accs[3].times);
        accs[3].push(&m);
        if with_exhaustive {
            // The optimum is needed once; its time from the minimum repeats.
            let x = time_decision(&mut ex, &prob, seed, 1, &mut accs[4].times);
            accs[4].push(&x);
        }
        let mut field_alone = prob.clone();
        field_alone.field.safety = Safety::Off;
        let f = time_decision(
            &mut dp,
            &field_alone,
            seed,
            args.repeats,
            &mut accs[off].times,
        );
        accs[off].push(&f);
    }
    let opt: Option<Vec<f64>> = with_exhaustive.then(|| accs[4].objectives.clone());
    let dp_obj = accs[0].objectives.clone();
    let dp_med = quantile(&mut accs[0].times.clone(), 0.5);
    accs.iter_mut()
        .map(|a| {
            let gaps: Option<Vec<f64>> = opt.as_ref().map(|o| {
                a.objectives
                    .iter()
                    .zip(o)
                    .map(|(x, y)| 100.0 * (x - y) / y.abs().max(1e-12))
                    .collect()
            });
            let med = quantile(&mut a.times, 0.5);
            Row {
                n,
                horizon: h,
                solver: a.name.clone(),
                instances: a.objectives.len(),
                median_us: med,
                p99_us: quantile(&mut a.times, 0.99),
                mean_objective: mean(&a.objectives),
                mean_evaluations: mean(&a.evaluations),
                gap_mean_pct: gaps.as_ref().map(|g| mean(g)),
                gap_max_pct: gaps
                    .as_ref()
                    .map(|g| g.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
                time_vs_dp: med / dp_med,
                objective_vs_dp: mean(
                    &a.objectives
                        .iter()
                        .zip(&dp_obj)
                        .map(|(x, y)| x / y)
                        .collect::<Vec<_>>(),
                ),
            }
        })
        .collect()
}

pub fn run(args: BenchArgs) -> Result<()> {
    match args.what {
        BenchWhat::Planner(a) => planner(a),
        BenchWhat::Step(a) => crate::bench_step::run(a),
    }
}

fn planner(args: PlannerBenchArgs) -> Result<()> {
    let cfg = PlannerCfg::default();
    let mut rows = Vec::new();
    for (n, h) in [(3, 3), (3, 6), (5, 6), (9, 6), (16, 6), (32, 6)] {
        if !args.json {
            eprintln!("bench planner: n = {n}, H = {h} …");
        }
        rows.extend(group(n, h, &args, &cfg));
    }
    if !args.json {
        eprintln!("bench planner: several targets …");
    }
    // The two scenarios, then the nine-UAV one with 1 … 5 of its targets;
    // then both scenarios' fused decisions (track fusion).
    let mut multi = vec![multi_row("multi-5uav-3tgt.toml", MULTI_5_3, 3, 150, false)?];
    for m in 1..=5 {
        multi.push(multi_row("multi-9uav-5tgt.toml", MULTI_9_5, m, 150, false)?);
    }
    multi.push(multi_row("multi-5uav-3tgt.toml", MULTI_5_3, 3, 150, true)?);
    multi.push(multi_row("multi-9uav-5tgt.toml", MULTI_9_5, 5, 150, true)?);
    let report = Report {
        variants: args.variants,
        beam_rule: cfg.dp.beam_rule,
        pso_particles: cfg.pso.particles,
        pso_iterations: cfg.pso.iterations,
        rows,
        multi,
    };
    if args.json {
        println!("{}", colro_data::json::to_string_pretty(&report)?);
    } else {
        print!("{}", table(&report));
    }
    Ok(())
}

fn table(r: &Report) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "colro bench planner: {} seeded instances per group; dp's beam rule {}; \
         pso = {} particles × {} iterations, pso@dp = dp's evaluations",
        r.variants,
        r.beam_rule.as_str(),
        r.pso_particles,
        r.pso_iterations
    );
    let mut table = Table::new(&[
        ("n", 3),
        ("H", 2),
        ("solver", 11),
        ("median_us", 11),
        ("p99_us", 11),
        ("objective", 10),
        ("evals", 9),
        ("gap_mean%", 9),
        ("gap_max%", 9),
        ("time/dp", 8),
        ("obj/dp", 8),
    ]);
    let pct = |x: Option<f64>| x.map(|v| format!("{v:.3}")).unwrap_or_else(|| "-".into());
    for row in &r.rows {
        table.row(&[
            &row.n,
            &row.horizon,
            &row.solver,
            &format!("{:.0}", row.median_us),
            &format!("{:.0}", row.p99_us),
            &format!("{:.3}", row.mean_objective),
            &format!("{:.0}", row.mean_evaluations),
            &pct(row.gap_mean_pct),
            &pct(row.gap_max_pct),
            &format!("{:.2}", row.time_vs_dp),
            &format!("{:.4}", row.objective_vs_dp),
        ]);
    }
    o += &table.finish();
    let _ = writeln!(
        o,
        "\nseveral targets: one agent's decision (clusters, assignment, dp), every step of a \
         150-step in-process run, all agents"
    );
    let mut table = Table::new(&[
        ("scenario", 16),
        ("fusion", 12),
        ("n", 3),
        ("m", 3),
        ("decisions", 9),
        ("median_us", 11),
        ("p99_us", 11),
        ("clusters", 9),
        ("followed", 9),
    ]);
    for row in &r.multi {
        table.row(&[
            &row.scenario,
            &row.fusion,
            &row.n,
            &row.m,
            &row.decisions,
            &format!("{:.0}", row.median_us),
            &format!("{:.0}", row.p99_us),
            &format!("{:.2}", row.mean_clusters),
            &format!("{:.2}", row.mean_followed),
        ]);
    }
    o += &table.finish();
    o
}

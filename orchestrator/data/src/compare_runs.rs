//! `colro compare RUN BASELINE`: two runs of the same truth (the same
//! launch file and seed, e.g. a colro run and the centralized benchmark),
//! side by side: each one's picture (GOSPA over all steps and over the
//! connected ones, the swarm estimate's), its followers' error at the
//! *run's* follower slots in both (docs/traces.md, "Summary"), and what
//! each run's messages cost.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use colro_core::metrics::Summary;
use colro_core::metrics::picture::{Followers, followers_against};
use serde::Serialize;

use crate::inspect::RunData;
use crate::table::Table;

/// One measure of both runs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Line {
    pub name: &'static str,
    pub unit: &'static str,
    pub run: Option<f64>,
    pub baseline: Option<f64>,
    /// run / baseline (None unless both are there and the baseline > 0).
    pub ratio: Option<f64>,
}

/// `--json`'s object.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunComparison {
    pub run: String,
    pub baseline: String,
    pub lines: Vec<Line>,
    /// The run's follower slots, scored in both runs (null without one).
    pub followers: Option<Followers>,
}

/// Whether `dir` is a run directory (not a study's).
pub fn is_run(dir: &Path) -> bool {
    dir.join("truth.jsonl").is_file() && !dir.join("sweep.csv").exists()
}

fn line(name: &'static str, unit: &'static str, run: Option<f64>, baseline: Option<f64>) -> Line {
    let ratio = match (run, baseline) {
        (Some(a), Some(b)) if b > 0.0 => Some(a / b),
        _ => None,
    };
    Line {
        name,
        unit,
        run,
        baseline,
        ratio,
    }
}

/// Compare run `a` with baseline `b`: refused (exit 2) unless their truth is
/// the same.
pub fn compare(a: &Path, b: &Path) -> Result<RunComparison> {
    let (ra, rb) = (RunData::load(a, None)?, RunData::load(b, None)?);
    if ra.truth != rb.truth {
        return Err(crate::Usage(format!(
            "{} and {} do not share their truth (truth.jsonl): compare runs of one launch file \
             and seed (two sweeps: `colro compare SWEEP_A SWEEP_B`)",
            a.display(),
            b.display()
        ))
        .into());
    }
    let summary = |r: &RunData| -> Result<Summary> {
        crate::report::summarize_dir(&r.dir, &r.settings, false, None, &[])
    };
    let (sa, sb) = (summary(&ra)?, summary(&rb)?);
    let followers = followers_against(ra.settings.m(), &ra.truth, &ra.agents, &rb.agents);
    let swarm = |s: &Summary| s.totals.swarm_gospa.map(|g| g.mean_m);
    let lines = vec![
        line("gospa", "m", sa.totals.gospa_m, sb.totals.gospa_m),
        line(
            "gospa_connected",
            "m",
            sa.totals.gospa_connected_m,
            sb.totals.gospa_connected_m,
        ),
        line("swarm_gospa", "m", swarm(&sa), swarm(&sb)),
        line(
            "followers_rmse",
            "m",
            followers.map(|f| f.rmse_m),
            followers.map(|f| f.baseline_rmse_m),
        ),
        line(
            "rmse_pooled",
            "m",
            Some(sa.totals.rmse_position_m),
            Some(sb.totals.rmse_position_m),
        ),
        line(
            "messages",
            "",
            Some(sa.totals.messages_sent as f64),
            Some(sb.totals.messages_sent as f64),
        ),
        line(
            "energy",
            "link-cost units",
            Some(sa.totals.energy_used),
            Some(sb.totals.energy_used),
        ),
    ];
    Ok(RunComparison {
        run: a.display().to_string(),
        baseline: b.display().to_string(),
        lines,
        followers,
    })
}

fn cell(x: Option<f64>) -> String {
    x.map_or_else(|| "—".to_string(), |x| format!("{x:.3}"))
}

/// The table `colro compare RUN BASELINE` prints.
pub fn table(c: &RunComparison) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "colro compare: {} against {} (baseline)",
        c.run, c.baseline
    );
    let mut table = Table::new(&[("", 16), ("run", 12), ("baseline", 12), ("run/base", 12)]);
    for l in &c.lines {
        table.row(&[&l.name, &cell(l.run), &cell(l.baseline), &cell(l.ratio)]);
    }
    o += &table.finish();
    let _ = match &c.followers {
        Some(f) => writeln!(
            o,
            "followers_rmse: over the run's {} follower slots (agent, step, target), in both runs",
            f.slots
        ),
        None => writeln!(o, "followers_rmse: the run has no follower slot"),
    };
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ratio_needs_both_and_a_baseline_above_zero() {
        assert_eq!(line("x", "m", Some(3.0), Some(2.0)).ratio, Some(1.5));
        assert_eq!(line("x", "m", None, Some(2.0)).ratio, None);
        assert_eq!(line("x", "m", Some(3.0), Some(0.0)).ratio, None);
    }

    #[test]
    fn the_table_has_a_row_per_measure_and_says_where_followers_are_scored() {
        let c = RunComparison {
            run: "a".into(),
            baseline: "b".into(),
            lines: vec![line("gospa", "m", Some(4.5), Some(3.0))],
            followers: Some(Followers {
                slots: 7,
                rmse_m: 2.0,
                baseline_rmse_m: 1.0,
            }),
        };
        let t = table(&c);
        let rows: Vec<&str> = t.lines().collect();
        assert_eq!(rows[0], "colro compare: a against b (baseline)");
        assert_eq!(
            rows[2],
            "           gospa        4.500        3.000        1.500"
        );
        assert!(rows[3].contains("7 follower slots"), "{t}");
    }
}

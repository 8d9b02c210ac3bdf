//! `colro compare A B`: two sweeps (`colro sweep`, e.g. one per solver) on
//! the same seeds, compared run by run. A run of A and a run of B pair when
//! they share p and seed (colro mode; the reference modes do not use the
//! planner), so truth and sensor noise are common and the differences are
//! tight. Per p and pooled over every p, for each metric: the means, the
//! mean difference A − B, how often each side is lower, and the paired
//! Wilcoxon signed-rank test (`colro::stats`).
//!
//! This is the comparison at equal trade-off weight along the whole
//! error–energy front, where `colro monte-carlo` compares at one p: a
//! solver that buys accuracy with energy at one p shows it here as a
//! different position on the front (docs/planners.md, "Over the
//! error–energy front").

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use colro::stats::{Wilcoxon, mean, wilcoxon_signed_rank};
use serde::Serialize;

use crate::sweep::{Row, read_sweep, recorded_solver};

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// First sweep directory (holds sweep.csv).
    pub a: PathBuf,
    /// Second sweep directory, run on the same seeds and p values.
    pub b: PathBuf,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// The metrics compared, columns of sweep.csv.
pub const METRICS: [&str; 4] = [
    "mean_error_m",
    "rmse_position_m",
    "mean_trace_position_m2",
    "energy_used",
];

fn metric(r: &Row, name: &str) -> f64 {
    match name {
        "mean_error_m" => r.mean_error_m,
        "rmse_position_m" => r.rmse_position_m,
        "mean_trace_position_m2" => r.mean_trace_position_m2,
        "energy_used" => r.energy_used,
        other => unreachable!("unknown metric {other}"),
    }
}

/// One metric at one p (or pooled: `p` is `None`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Cell {
    pub p: Option<f64>,
    pub metric: String,
    pub pairs: usize,
    pub mean_a: f64,
    pub mean_b: f64,
    /// Mean over pairs of a − b.
    pub mean_difference: f64,
    pub a_lower: usize,
    pub b_lower: usize,
    pub test: Wilcoxon,
}

#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    pub a: String,
    pub b: String,
    /// Runs of each side with no partner on the other (different seeds or p).
    pub unpaired_a: usize,
    pub unpaired_b: usize,
    pub cells: Vec<Cell>,
}

/// Runs keyed by (p's bits, seed).
type Keyed = Vec<((u64, u64), Row)>;

/// The colro-mode runs of one sweep, keyed by (p bits, seed), and its
/// label: the solver sweep.json records, and the path.
fn runs(dir: &Path) -> Result<(String, Keyed)> {
    let path = dir.join("sweep.csv");
    if !path.exists() {
        bail!(
            "{}: no such file (is {} a `colro sweep` directory?)",
            path.display(),
            dir.display()
        );
    }
    let (rows, json) = read_sweep(dir).with_context(|| format!("reading {}", path.display()))?;
    let label = match recorded_solver(json.as_ref()) {
        Some(s) => format!("{s} ({})", dir.display()),
        None => dir.display().to_string(),
    };
    let runs = rows
        .into_iter()
        .filter_map(|r| match (r.p, r.mode.as_str()) {
            (Some(p), "colro") => Some(((p.to_bits(), r.seed), r)),
            _ => None,
        })
        .collect();
    Ok((label, runs))
}

/// Pair the runs and test every metric per p and pooled.
pub fn compare(
    a_name: &str,
    a: &[((u64, u64), Row)],
    b_name: &str,
    b: &[((u64, u64), Row)],
) -> Result<Comparison> {
    let by_key: std::collections::HashMap<(u64, u64), &Row> =
        b.iter().map(|(k, r)| (*k, r)).collect();
    let pairs: Vec<(&Row, &Row)> = a
        .iter()
        .filter_map(|(k, ra)| by_key.get(k).map(|rb| (ra, *rb)))
        .collect();
    if pairs.is_empty() {
        bail!(
            "{a_name} and {b_name} have no (p, seed) runs in common: run both sweeps with the same --p and --seeds"
        );
    }
    let mut ps: Vec<f64> = pairs.iter().filter_map(|(r, _)| r.p).collect();
    ps.sort_by(f64::total_cmp);
    ps.dedup();
    let mut cells = Vec::new();
    for name in METRICS {
        let groups = ps.iter().map(|&p| Some(p)).chain(std::iter::once(None));
        for p in groups {
            let sel: Vec<&(&Row, &Row)> = pairs
                .iter()
                .filter(|(r, _)| p.is_none() || r.p == p)
                .collect();
            let va: Vec<f64> = sel.iter().map(|(x, _)| metric(x, name)).collect();
            let vb: Vec<f64> = sel.iter().map(|(_, y)| metric(y, name)).collect();
            let d: Vec<f64> = va.iter().zip(&vb).map(|(x, y)| x - y).collect();
            cells.push(Cell {
                p,
                metric: name.into(),
                pairs: sel.len(),
                mean_a: mean(&va),
                mean_b: mean(&vb),
                mean_difference: mean(&d),
                a_lower: d.iter().filter(|x| **x < 0.0).count(),
                b_lower: d.iter().filter(|x| **x > 0.0).count(),
                test: wilcoxon_signed_rank(&va, &vb),
            });
        }
    }
    Ok(Comparison {
        a: a_name.into(),
        b: b_name.into(),
        unpaired_a: a.len() - pairs.len(),
        unpaired_b: b.len() - pairs.len(),
        cells,
    })
}

pub fn run(args: CompareArgs) -> Result<()> {
    let ((la, a), (lb, b)) = (runs(&args.a)?, runs(&args.b)?);
    let c = compare(&la, &a, &lb, &b)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&c)?);
    } else {
        print!("{}", table(&c));
    }
    Ok(())
}

pub fn table(c: &Comparison) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "colro compare: a = {}, b = {}", c.a, c.b);
    if c.unpaired_a + c.unpaired_b > 0 {
        let _ = writeln!(
            o,
            "left out, no partner with the same p and seed: {} run(s) of a, {} of b",
            c.unpaired_a, c.unpaired_b
        );
    }
    let _ = writeln!(
        o,
        "{:>22} {:>6} {:>6} {:>11} {:>11} {:>11} {:>8} {:>8} {:>10}",
        "metric", "p", "pairs", "mean a", "mean b", "a − b", "a lower", "b lower", "p-value"
    );
    for x in &c.cells {
        let _ = writeln!(
            o,
            "{:>22} {:>6} {:>6} {:>11.4} {:>11.4} {:>+11.4} {:>8} {:>8} {:>10}",
            x.metric,
            x.p.map_or_else(|| "all".to_string(), |p| p.to_string()),
            x.pairs,
            x.mean_a,
            x.mean_b,
            x.mean_difference,
            x.a_lower,
            x.b_lower,
            crate::mc::p_cell(&x.test)
        );
    }
    let _ = writeln!(
        o,
        "paired Wilcoxon signed-rank, two-sided (* exact); \"all\" pools every p, pairs still within a p and seed"
    );
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(p: f64, seed: u64, err: f64, energy: f64) -> ((u64, u64), Row) {
        (
            (p.to_bits(), seed),
            Row {
                p: Some(p),
                seed,
                mode: "colro".into(),
                mean_error_m: err,
                rmse_position_m: err * 1.5,
                mean_trace_position_m2: err * err,
                energy_used: energy,
                messages_sent: 0,
                link_duty: 0.0,
                lost_agents: 0,
            },
        )
    }

    #[test]
    fn pairs_by_p_and_seed_and_tests_each_group() {
        // a is lower than b by 0.1 m on each of 6 seeds at both p values,
        // with energy equal; b has one extra seed, which has no partner.
        let mut a = Vec::new();
        let mut b = Vec::new();
        for &p in &[0.1, 0.5] {
            for s in 1..=6 {
                let e = 2.0 + s as f64 * 0.01;
                a.push(row(p, s, e - 0.1, 10.0));
                b.push(row(p, s, e, 10.0));
            }
        }
        b.push(row(0.5, 7, 1.0, 1.0));
        let c = compare("a", &a, "b", &b).unwrap();
        assert_eq!((c.unpaired_a, c.unpaired_b), (0, 1));
        // 4 metrics × (2 p values + pooled).
        assert_eq!(c.cells.len(), 12);
        let err_01 = &c.cells[0];
        assert_eq!((err_01.p, err_01.pairs, err_01.a_lower), (Some(0.1), 6, 6));
        assert!((err_01.mean_difference + 0.1).abs() < 1e-12);
        // Exact two-sided p of 6 pairs all one way: 2/2⁶.
        assert!(err_01.test.exact && (err_01.test.p_value - 2.0 / 64.0).abs() < 1e-15);
        let pooled = &c.cells[2];
        assert_eq!((pooled.p, pooled.pairs, pooled.a_lower), (None, 12, 12));
        // Exact for 12 pairs all one way: 2/2¹².
        assert!((pooled.test.p_value - 2.0 / 4096.0).abs() < 1e-15);
        // Equal energy everywhere: no difference, p = 1.
        let energy = c.cells.iter().find(|x| x.metric == "energy_used").unwrap();
        assert_eq!(
            (energy.a_lower, energy.b_lower, energy.test.p_value),
            (0, 0, 1.0)
        );
    }

    #[test]
    fn sweeps_without_common_runs_or_files_are_errors() {
        let a = vec![row(0.1, 1, 2.0, 1.0)];
        let b = vec![row(0.2, 1, 2.0, 1.0)];
        let e = compare("a", &a, "b", &b).unwrap_err();
        assert!(
            format!("{e}").contains("no (p, seed) runs in common"),
            "{e}"
        );
        let dir = std::env::temp_dir().join(format!("colro-compare-none-{}", std::process::id()));
        let e = runs(&dir).unwrap_err();
        assert!(format!("{e}").contains("sweep.csv: no such file"), "{e}");
    }
}

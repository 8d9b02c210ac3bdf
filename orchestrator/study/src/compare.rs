//! `colro compare A B`: two sweeps (`colro sweep`, e.g. one per solver) on
//! the same seeds, compared run by run. A run of A and a run of B pair when
//! they share p and seed (colro mode; the reference modes do not use the
//! planner), so truth and sensor noise are common and the differences are
//! tight. Per p and pooled over every p, for each metric: the means, the
//! mean difference A − B, how often each side is lower, and the paired
//! Wilcoxon signed-rank test (`colro_data::stats`).
//!
//! This is the comparison at equal trade-off weight along the whole
//! error–energy front, where `colro monte-carlo` compares at one p: a
//! solver that buys accuracy with energy at one p shows it here as a
//! different position on the front (docs/planners.md, "Over the
//! error–energy front").
//!
//! The same p can put two solvers at different energies. So the errors are
//! also compared at equal energy: per seed, one sweep's runs trace an
//! error-against-energy curve (its points over p, sorted by energy, joined
//! by straight lines), and each run of the other sweep is paired with that
//! curve's error at the run's energy. A run whose energy lies outside the
//! curve's range for its seed, or whose seed the other sweep did not run,
//! has no partner and is counted as left out.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use colro_data::stats::{Wilcoxon, mean, wilcoxon_signed_rank};
use colro_data::table::Table;
use serde::Serialize;

use crate::sweep::{ErrorAxis, Row, read_sweep};
use colro_core::config::Mode;
use colro_data::paired::Metric;

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// First sweep directory (holds sweep.csv), or a run directory.
    pub a: PathBuf,
    /// Second sweep directory, run on the same seeds and p values; or, with
    /// a run as A, the baseline run of the same launch file and seed (its
    /// followers scored at A's follower slots).
    pub b: PathBuf,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// The metrics compared, in this order: the columns sweep.csv has of
/// [`Metric::ALL`] (it does not hold a run's size, so no eq. 4 cost).
pub const METRICS: [Metric; 4] = [
    Metric::MeanErrorM,
    Metric::RmsePositionM,
    Metric::MeanTracePositionM2,
    Metric::EnergyUsed,
];

/// The error metrics compared at equal energy.
pub const AT_EQUAL_ENERGY: [Metric; 2] = [Metric::MeanErrorM, Metric::RmsePositionM];

/// `list`, led by the front's own error when it is not the paper's mean
/// error: sweeps of several targets are judged by the connected GOSPA
/// (`sweep.json`'s `error`), so that is compared first.
fn led_by(axis: ErrorAxis, list: &[Metric]) -> Vec<Metric> {
    match axis {
        ErrorAxis::MeanErrorM => list.to_vec(),
        ErrorAxis::GospaConnectedM => std::iter::once(Metric::GospaConnectedM)
            .chain(list.iter().copied())
            .collect(),
    }
}

/// One metric at one p (or pooled: `p` is `None`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Cell {
    pub p: Option<f64>,
    pub metric: Metric,
    pub pairs: usize,
    pub mean_a: f64,
    pub mean_b: f64,
    /// Mean over pairs of a − b.
    pub mean_difference: f64,
    pub a_lower: usize,
    pub b_lower: usize,
    pub test: Wilcoxon,
}

/// One metric compared at equal energy, at one p (of the runs whose energy
/// is matched) or pooled. `at` says whose energies: `"b"` — each run of B
/// against A's curve at B's energy (`mean_a` is then A's interpolated
/// value); `"a"` — the reverse. The difference is always a − b.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MatchedCell {
    pub at: &'static str,
    /// Runs of that side left out: their energy is outside the other
    /// side's range for the seed.
    pub left_out: usize,
    #[serde(flatten)]
    pub cell: Cell,
}

#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    pub a: String,
    pub b: String,
    /// Runs of each side with no partner on the other (different seeds or p).
    pub unpaired_a: usize,
    pub unpaired_b: usize,
    pub cells: Vec<Cell>,
    /// The error metrics at equal energy (module docs).
    pub equal_energy: Vec<MatchedCell>,
}

/// One seed's error-against-energy curve: (energy, metric) sorted by
/// energy, points at the same energy merged into their mean.
fn curve(runs: &[&Row], m: Metric) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = runs.iter().map(|r| (r.energy_used, r.metric(m))).collect();
    pts.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut out: Vec<(f64, f64, usize)> = Vec::new();
    for (e, v) in pts {
        match out.last_mut() {
            Some(last) if last.0 == e => {
                last.1 += v;
                last.2 += 1;
            }
            _ => out.push((e, v, 1)),
        }
    }
    out.into_iter().map(|(e, v, n)| (e, v / n as f64)).collect()
}

/// The curve's value at energy `e`, linear between its neighbours; `None`
/// outside its range.
fn at_energy(curve: &[(f64, f64)], e: f64) -> Option<f64> {
    let (first, last) = (curve.first()?, curve.last()?);
    if e < first.0 || e > last.0 {
        return None;
    }
    let i = curve.partition_point(|pt| pt.0 < e);
    let (e1, v1) = curve[i];
    if e1 == e || i == 0 {
        return Some(v1);
    }
    let (e0, v0) = curve[i - 1];
    Some(v0 + (v1 - v0) * (e - e0) / (e1 - e0))
}

fn cell(p: Option<f64>, metric: Metric, va: Vec<f64>, vb: Vec<f64>) -> Cell {
    let d: Vec<f64> = va.iter().zip(&vb).map(|(x, y)| x - y).collect();
    Cell {
        p,
        metric,
        pairs: d.len(),
        mean_a: mean(&va),
        mean_b: mean(&vb),
        mean_difference: mean(&d),
        a_lower: d.iter().filter(|x| **x < 0.0).count(),
        b_lower: d.iter().filter(|x| **x > 0.0).count(),
        test: wilcoxon_signed_rank(&va, &vb),
    }
}

/// Every run of `runs` against the other side's curve for its seed: per p
/// and pooled, for each of `metrics`. A run whose seed the other
/// side did not run, or whose energy is outside that seed's curve, is left
/// out (counted). `runs_are_b`: whether
/// `runs` is B (then the curve is A's and the pair is (curve, run)).
fn matched(
    runs: &[((u64, u64), Row)],
    other: &[((u64, u64), Row)],
    runs_are_b: bool,
    metrics: &[Metric],
) -> Vec<MatchedCell> {
    // Grouped by the p values of `runs`: the other side need not have run them.
    let mut ps: Vec<f64> = runs.iter().filter_map(|(_, r)| r.p).collect();
    ps.sort_by(f64::total_cmp);
    ps.dedup();
    let mut by_seed: std::collections::HashMap<u64, Vec<&Row>> = std::collections::HashMap::new();
    for (_, r) in other {
        by_seed.entry(r.seed).or_default().push(r);
    }
    let mut out = Vec::new();
    for &m in metrics {
        let curves: std::collections::HashMap<u64, Vec<(f64, f64)>> =
            by_seed.iter().map(|(s, rs)| (*s, curve(rs, m))).collect();
        // (p, curve value, run value) for every run with a partner.
        let mut pairs = Vec::new();
        let mut left_out = Vec::new();
        for (_, r) in runs {
            let hit = curves
                .get(&r.seed)
                .and_then(|c| at_energy(c, r.energy_used));
            match hit {
                Some(v) => pairs.push((r.p, v, r.metric(m))),
                None => left_out.push(r.p),
            }
        }
        let groups = ps.iter().map(|&p| Some(p)).chain(std::iter::once(None));
        for p in groups {
            let sel: Vec<&(Option<f64>, f64, f64)> =
                pairs.iter().filter(|x| p.is_none() || x.0 == p).collect();
            if sel.is_empty() {
                continue;
            }
            let (cv, rv): (Vec<f64>, Vec<f64>) = sel.iter().map(|x| (x.1, x.2)).unzip();
            let (va, vb) = if runs_are_b { (cv, rv) } else { (rv, cv) };
            out.push(MatchedCell {
                at: if runs_are_b { "b" } else { "a" },
                left_out: left_out.iter().filter(|q| p.is_none() || **q == p).count(),
                cell: cell(p, m, va, vb),
            });
        }
    }
    out
}

/// Runs keyed by (p's bits, seed).
type Keyed = Vec<((u64, u64), Row)>;

/// The colro-mode runs of one sweep, keyed by (p bits, seed), its label
/// (the solver sweep.json records, and the path) and its front's error.
fn runs(dir: &Path) -> Result<(String, ErrorAxis, Keyed)> {
    let path = dir.join("sweep.csv");
    if !path.exists() {
        bail!(
            "{}: no such file (is {} a `colro sweep` directory?)",
            path.display(),
            dir.display()
        );
    }
    let (rows, json) = read_sweep(dir).with_context(|| format!("reading {}", path.display()))?;
    let axis = json.as_ref().map(|j| j.error).unwrap_or_default();
    let label = match json.and_then(|j| j.solver) {
        Some(s) => format!("{} ({})", s.as_str(), dir.display()),
        None => dir.display().to_string(),
    };
    let runs = rows
        .into_iter()
        .filter_map(|r| match (r.p, r.mode) {
            (Some(p), Mode::Colro) => Some(((p.to_bits(), r.seed), r)),
            _ => None,
        })
        .collect();
    Ok((label, axis, runs))
}

/// Pair the runs and test every metric per p and pooled.
pub fn compare(
    a_name: &str,
    a: &[((u64, u64), Row)],
    b_name: &str,
    b: &[((u64, u64), Row)],
    axis: ErrorAxis,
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
    for m in led_by(axis, &METRICS) {
        let groups = ps.iter().map(|&p| Some(p)).chain(std::iter::once(None));
        for p in groups {
            let sel: Vec<&(&Row, &Row)> = pairs
                .iter()
                .filter(|(r, _)| p.is_none() || r.p == p)
                .collect();
            let va: Vec<f64> = sel.iter().map(|(x, _)| x.metric(m)).collect();
            let vb: Vec<f64> = sel.iter().map(|(_, y)| y.metric(m)).collect();
            cells.push(cell(p, m, va, vb));
        }
    }
    let at_equal = led_by(axis, &AT_EQUAL_ENERGY);
    let mut equal_energy = matched(b, a, true, &at_equal);
    equal_energy.extend(matched(a, b, false, &at_equal));
    Ok(Comparison {
        a: a_name.into(),
        b: b_name.into(),
        unpaired_a: a.len() - pairs.len(),
        unpaired_b: b.len() - pairs.len(),
        cells,
        equal_energy,
    })
}

pub fn run(args: CompareArgs) -> Result<()> {
    // Two run directories: side by side (`colro_data::compare_runs`).
    if colro_data::compare_runs::is_run(&args.a) && colro_data::compare_runs::is_run(&args.b) {
        let c = colro_data::compare_runs::compare(&args.a, &args.b)?;
        if args.json {
            println!("{}", colro_data::json::to_string_pretty(&c)?);
        } else {
            print!("{}", colro_data::compare_runs::table(&c));
        }
        return Ok(());
    }
    let ((la, xa, a), (lb, xb, b)) = (runs(&args.a)?, runs(&args.b)?);
    if xa != xb {
        return Err(colro_data::Usage(format!(
            "{la} is judged by {} and {lb} by {}: sweeps of different scenarios (one target \
             against several)",
            xa.column(),
            xb.column()
        ))
        .into());
    }
    let c = compare(&la, &a, &lb, &b, xa)?;
    if args.json {
        println!("{}", colro_data::json::to_string_pretty(&c)?);
    } else {
        print!("{}", table(&c));
    }
    Ok(())
}

fn p_label(p: Option<f64>) -> String {
    p.map_or_else(|| "all".to_string(), |p| p.to_string())
}

/// The columns both tables end with: a cell's means, difference, counts
/// and p-value.
const NUMBERS: [(&str, usize); 6] = [
    ("mean a", 11),
    ("mean b", 11),
    ("a − b", 11),
    ("a lower", 8),
    ("b lower", 8),
    ("p-value", 10),
];

/// [`NUMBERS`]' cells of `x`.
fn numbers(x: &Cell) -> [String; 6] {
    [
        format!("{:.4}", x.mean_a),
        format!("{:.4}", x.mean_b),
        format!("{:+.4}", x.mean_difference),
        x.a_lower.to_string(),
        x.b_lower.to_string(),
        colro_data::paired::p_cell(&x.test),
    ]
}

/// A table whose columns are `first`'s, then [`NUMBERS`].
fn with_numbers(first: &[(&str, usize)]) -> Table {
    let columns: Vec<(&str, usize)> = first.iter().chain(&NUMBERS).copied().collect();
    Table::new(&columns)
}

/// One row: `first`'s cells, then `x`'s [`numbers`].
fn row_with_numbers(t: &mut Table, first: &[String], x: &Cell) {
    let cells: Vec<String> = first.iter().cloned().chain(numbers(x)).collect();
    t.row_of(&cells);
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
    let mut t = with_numbers(&[("metric", 22), ("p", 6), ("pairs", 6)]);
    for x in &c.cells {
        row_with_numbers(
            &mut t,
            &[x.metric.to_string(), p_label(x.p), x.pairs.to_string()],
            x,
        );
    }
    o += &t.finish();
    let _ = writeln!(
        o,
        "paired Wilcoxon signed-rank, two-sided (* exact); \"all\" pools every p, pairs still within a p and seed"
    );
    let _ = writeln!(
        o,
        "at equal energy (per seed, one side's error interpolated along its curve over energy at the other side's run):"
    );
    let mut t = with_numbers(&[
        ("metric", 22),
        ("energy of", 9),
        ("p", 6),
        ("pairs", 6),
        ("out", 5),
    ]);
    for m in &c.equal_energy {
        let x = &m.cell;
        row_with_numbers(
            &mut t,
            &[
                x.metric.to_string(),
                m.at.to_string(),
                p_label(x.p),
                x.pairs.to_string(),
                m.left_out.to_string(),
            ],
            x,
        );
    }
    o += &t.finish();
    let _ = writeln!(
        o,
        "\"energy of b\": each run of b against a's curve (mean a is interpolated); \"out\": runs outside the other's energy range or seeds"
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
                mode: Mode::Colro,
                mean_error_m: err,
                rmse_position_m: err * 1.5,
                mean_trace_position_m2: err * err,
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
        let c = compare("a", &a, "b", &b, ErrorAxis::MeanErrorM).unwrap();
        assert_eq!((c.unpaired_a, c.unpaired_b), (0, 1));
        // 4 metrics × (2 p values + pooled).
        assert_eq!(c.cells.len(), 12);
        // Equal energy everywhere, so the equal-energy comparison pairs each
        // run with its own seed's point at that energy: the same 0.1 m.
        for m in &c.equal_energy {
            assert!(
                (m.cell.mean_difference + 0.1).abs() < 1e-12 || m.cell.metric != Metric::MeanErrorM
            );
        }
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
        let energy = c
            .cells
            .iter()
            .find(|x| x.metric == Metric::EnergyUsed)
            .unwrap();
        assert_eq!(
            (energy.a_lower, energy.b_lower, energy.test.p_value),
            (0, 0, 1.0)
        );
    }

    #[test]
    fn compares_errors_at_equal_energy_along_each_seeds_curve() {
        // Per seed s, a's runs lie on error = c_s − 0.01·energy at energies
        // 10, 20, 30 (p = 0.1, 0.2, 0.3); b's on the same line shifted up by
        // 0.05 m, at energies 15, 25, 35. At equal energy a is 0.05 m lower.
        // a at b's energy: b's 35 is beyond a's range (30): left out, and
        // 15, 25 pair with a's interpolated 2.85 − …, 2.75 − …. b at a's
        // energy: a's 10 is below b's range (15): left out.
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for s in 1..=6u64 {
            let c = 3.0 + 0.01 * s as f64;
            for (i, p) in [0.1, 0.2, 0.3].into_iter().enumerate() {
                let (ea, eb) = (10.0 * (i + 1) as f64, 10.0 * (i + 1) as f64 + 5.0);
                a.push(row(p, s, c - 0.01 * ea, ea));
                b.push(row(p, s, c - 0.01 * eb + 0.05, eb));
            }
        }
        let c = compare("a", &a, "b", &b, ErrorAxis::MeanErrorM).unwrap();
        let find = |at: &str, p: Option<f64>| {
            c.equal_energy
                .iter()
                .find(|m| m.at == at && m.cell.p == p && m.cell.metric == Metric::MeanErrorM)
                .map(|m| (m.left_out, &m.cell))
        };
        // At b's energy: p = 0.1 and 0.2 pair on every seed, p = 0.3 none.
        let (out, x) = find("b", Some(0.1)).unwrap();
        assert_eq!((out, x.pairs, x.a_lower), (0, 6, 6));
        assert!(
            (x.mean_difference + 0.05).abs() < 1e-12,
            "{}",
            x.mean_difference
        );
        assert!(find("b", Some(0.3)).is_none());
        let (out, x) = find("b", None).unwrap();
        assert_eq!((out, x.pairs, x.a_lower), (6, 12, 12));
        // Exact two-sided p for 12 pairs all one way: 2/2¹².
        assert!((x.test.p_value - 2.0 / 4096.0).abs() < 1e-15);
        // At a's energy: p = 0.1 left out (10 < 15), 0.2 and 0.3 pair.
        assert!(find("a", Some(0.1)).is_none());
        let (out, x) = find("a", None).unwrap();
        assert_eq!((out, x.pairs, x.a_lower), (6, 12, 12));
        assert!((x.mean_difference + 0.05).abs() < 1e-12);
        // Same p, different energies: the plain comparison sees no
        // difference at p = 0.1 (b's +0.05 m offset, less the 0.05 m its 5
        // extra energy units buy), which equal energy resolves.
        let plain = c
            .cells
            .iter()
            .find(|x| x.metric == Metric::MeanErrorM && x.p == Some(0.1))
            .unwrap();
        assert!(plain.mean_difference.abs() < 1e-12);
    }

    #[test]
    fn sweeps_of_several_targets_are_compared_first_by_their_fronts_gospa() {
        // On 6 seeds at p = 0.2, a's connected GOSPA is 0.3 m below b's and
        // their mean errors are equal, at equal energy: judged by the
        // front's error, a is lower on every seed (exact two-sided p of 6
        // pairs all one way: 2/2⁶), which the mean error alone cannot show.
        let with_gospa = |p: f64, s: u64, g: f64| {
            let (k, mut r) = row(p, s, 2.0, 10.0);
            r.gospa_connected_m = Some(g);
            (k, r)
        };
        let a: Vec<_> = (1..=6)
            .map(|s| with_gospa(0.2, s, 4.0 + 0.01 * s as f64))
            .collect();
        let b: Vec<_> = (1..=6)
            .map(|s| with_gospa(0.2, s, 4.3 + 0.01 * s as f64))
            .collect();
        let c = compare("a", &a, "b", &b, ErrorAxis::GospaConnectedM).unwrap();
        let first = &c.cells[0];
        assert_eq!(first.metric, Metric::GospaConnectedM);
        assert_eq!((first.p, first.pairs, first.a_lower), (Some(0.2), 6, 6));
        assert!(
            (first.mean_difference + 0.3).abs() < 1e-12,
            "{}",
            first.mean_difference
        );
        assert!(first.test.exact && (first.test.p_value - 2.0 / 64.0).abs() < 1e-15);
        // 5 metrics × (1 p + pooled); the mean error shows no difference.
        assert_eq!(c.cells.len(), 10);
        let err = c
            .cells
            .iter()
            .find(|x| x.metric == Metric::MeanErrorM)
            .unwrap();
        assert_eq!((err.a_lower, err.b_lower), (0, 0));
        // At equal energy too, the front's error leads.
        assert_eq!(c.equal_energy[0].cell.metric, Metric::GospaConnectedM);
        assert!((c.equal_energy[0].cell.mean_difference + 0.3).abs() < 1e-12);
        // A single-target comparison keeps the paper's metrics alone.
        let c = compare("a", &a, "b", &b, ErrorAxis::MeanErrorM).unwrap();
        assert!(c.cells.iter().all(|x| x.metric != Metric::GospaConnectedM));
    }

    #[test]
    fn curve_merges_equal_energies_and_interpolates_inside_its_range() {
        let rows: Vec<((u64, u64), Row)> = vec![
            row(0.1, 1, 3.0, 10.0),
            row(0.2, 1, 2.0, 10.0),
            row(0.3, 1, 1.0, 20.0),
        ];
        let refs: Vec<&Row> = rows.iter().map(|(_, r)| r).collect();
        let c = curve(&refs, Metric::MeanErrorM);
        // The two runs at energy 10 merge into their mean, 2.5.
        assert_eq!(c, vec![(10.0, 2.5), (20.0, 1.0)]);
        assert_eq!(at_energy(&c, 10.0), Some(2.5));
        assert_eq!(at_energy(&c, 15.0), Some(1.75));
        assert_eq!(at_energy(&c, 20.0), Some(1.0));
        assert_eq!(at_energy(&c, 9.99), None);
        assert_eq!(at_energy(&c, 20.01), None);
    }

    #[test]
    fn sweeps_without_common_runs_or_files_are_errors() {
        let a = vec![row(0.1, 1, 2.0, 1.0)];
        let b = vec![row(0.2, 1, 2.0, 1.0)];
        let e = compare("a", &a, "b", &b, ErrorAxis::MeanErrorM).unwrap_err();
        assert!(
            format!("{e}").contains("no (p, seed) runs in common"),
            "{e}"
        );
        let dir = std::env::temp_dir().join(format!("colro-compare-none-{}", std::process::id()));
        let e = runs(&dir).unwrap_err();
        assert!(format!("{e}").contains("sweep.csv: no such file"), "{e}");
    }
}

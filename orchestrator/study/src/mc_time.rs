//! The Monte Carlo study over time. A run's mean normed error (Fig. 13)
//! averages steps of very different sizes: the first ~20 s, while the
//! filters converge from one fix, have errors ten times those after. Two
//! solvers can then tie on RMSE (dominated by the start) and differ on the
//! mean error (weighted towards the long converged part), as dp and PSO do
//! at p = 0.2 (docs/planners.md). So `colro monte-carlo` also writes, per
//! solver and step, the mean over runs (`steps.csv`, drawn by `colro plot`
//! as `mc-error-time.png`), and tests the solvers pair by pair on each
//! quarter of the run (`phases` in summary.json, and the table).

use std::fmt::Write as _;

use colro_core::metrics::StepPoint;
use colro_data::stats::{mean, sd};
use serde::{Deserialize, Serialize};

use std::path::Path;

use anyhow::Result;

use colro_core::config::Solver;
use colro_data::files::float;
use colro_data::paired::{Metric, Paired, p_cell, paired_tests};
use colro_plot::time_fig::Curves;

/// One line of steps.csv: one solver at one step k, over the runs with an
/// estimate there. The fields are the columns, in order; `colro plot`
/// reads them by name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepsCsvRow {
    pub solver: Solver,
    pub k: u64,
    pub runs: u64,
    #[serde(serialize_with = "float")]
    pub mean_error_m: f64,
    #[serde(serialize_with = "float")]
    pub sd_error_m: f64,
    #[serde(serialize_with = "float")]
    pub rms_error_m: f64,
    #[serde(serialize_with = "float")]
    pub mean_trace_position_m2: f64,
    #[serde(serialize_with = "float")]
    pub active_links: f64,
}

/// The values at step k of the runs that have an estimate there.
fn finite_at<'a>(
    runs: &'a [&'a [StepPoint]],
    k: usize,
) -> impl Iterator<Item = &'a StepPoint> + 'a {
    runs.iter()
        .filter_map(move |r| r.get(k))
        .filter(|p| p.mean_error_m.is_finite())
}

/// steps.csv's rows: per solver and step, over the runs with an estimate
/// at that step: the mean and sd of the step's mean normed error, the root
/// of the mean squared error, the mean trace(P_pos) and the mean active
/// links per UAV. `per_solver[i]` holds solver i's runs in run order.
pub fn step_rows(
    names: &[Solver],
    per_solver: &[Vec<&[StepPoint]>],
    steps: u64,
) -> Vec<StepsCsvRow> {
    let mut out = Vec::new();
    for (name, runs) in names.iter().zip(per_solver) {
        for k in 0..steps {
            let pts: Vec<&StepPoint> = finite_at(runs, k as usize).collect();
            let col =
                |f: &dyn Fn(&StepPoint) -> f64| -> Vec<f64> { pts.iter().map(|p| f(p)).collect() };
            let err = col(&|p| p.mean_error_m);
            out.push(StepsCsvRow {
                solver: *name,
                k,
                runs: pts.len() as u64,
                mean_error_m: mean(&err),
                sd_error_m: sd(&err),
                rms_error_m: mean(&col(&|p| p.mean_sq_error_m2)).sqrt(),
                mean_trace_position_m2: mean(&col(&|p| p.mean_trace_position_m2)),
                active_links: mean(&col(&|p| p.active_links)),
            });
        }
    }
    out
}

/// One solver over one phase: means over runs of the run's phase means.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseSolver {
    pub solver: Solver,
    pub mean_error_m: f64,
    pub active_links: f64,
}

/// Steps `from..to` (to exclusive) of every run, and the paired test of
/// each pair of solvers on the runs' mean normed error over those steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Phase {
    pub from: u64,
    pub to: u64,
    pub solvers: Vec<PhaseSolver>,
    pub paired: Vec<Paired>,
}

/// Mean of `f` over the run's steps `from..to` that have an estimate (NaN
/// if none has).
fn run_mean(run: &[StepPoint], from: u64, to: u64, f: impl Fn(&StepPoint) -> f64) -> f64 {
    let v: Vec<f64> = run
        .iter()
        .filter(|p| p.k >= from && p.k < to && p.mean_error_m.is_finite())
        .map(f)
        .collect();
    mean(&v)
}

/// The run cut in quarters (`⌊i·steps/4⌋`; one phase if it has fewer than
/// four steps).
pub fn quarters(steps: u64) -> Vec<(u64, u64)> {
    if steps < 4 {
        return vec![(0, steps)];
    }
    (0..4)
        .map(|i| (i * steps / 4, (i + 1) * steps / 4))
        .collect()
}

pub fn phases(names: &[Solver], per_solver: &[Vec<&[StepPoint]>], steps: u64) -> Vec<Phase> {
    quarters(steps)
        .into_iter()
        .map(|(from, to)| {
            let errors: Vec<Vec<f64>> = per_solver
                .iter()
                .map(|runs| {
                    runs.iter()
                        .map(|r| run_mean(r, from, to, |p| p.mean_error_m))
                        .collect()
                })
                .collect();
            let solvers = names
                .iter()
                .zip(per_solver)
                .zip(&errors)
                .map(|((name, runs), err)| PhaseSolver {
                    solver: *name,
                    mean_error_m: mean(err),
                    active_links: mean(
                        &runs
                            .iter()
                            .map(|r| run_mean(r, from, to, |p| p.active_links))
                            .collect::<Vec<_>>(),
                    ),
                })
                .collect();
            Phase {
                from,
                to,
                solvers,
                paired: paired_tests(names, Metric::MeanErrorM, &errors),
            }
        })
        .collect()
}

/// The table's lines for the phases.
pub fn table(phases: &[Phase]) -> String {
    let mut o = String::new();
    if phases.len() < 2 {
        return o;
    }
    let _ = writeln!(
        o,
        "by quarter of the run: mean normed error (m) and active links per UAV and step; \
         paired tests on the runs' quarter means:"
    );
    for ph in phases {
        let mut line = format!("  steps {:>4}–{:<4}", ph.from, ph.to - 1);
        for s in &ph.solvers {
            let _ = write!(
                line,
                " {} {:.3} m {:.3} links ·",
                s.solver, s.mean_error_m, s.active_links
            );
        }
        for p in &ph.paired {
            let _ = write!(
                line,
                " {}−{} {:+.4} m ({} lower in {}/{}, p {})",
                p.a,
                p.b,
                p.mean_difference,
                p.a,
                p.a_lower_runs,
                p.test.n,
                p_cell(&p.test)
            );
        }
        let _ = writeln!(o, "{}", line.trim_end_matches(" ·"));
    }
    o
}

/// steps.csv's curves for the figure over time, one per solver in the
/// table's order; a step no run had an estimate at (a NaN mean) is a gap.
pub fn curves(csv: &Path) -> Result<Vec<Curves>> {
    let rows: Vec<StepsCsvRow> = colro_data::files::read_csv(csv)?;
    let mut out: Vec<Curves> = Vec::new();
    for row in &rows {
        let (k, e, l) = (row.k as f64, row.mean_error_m, row.active_links);
        let c = match out.iter().position(|c| c.name == row.solver) {
            Some(i) => &mut out[i],
            None => {
                out.push(Curves {
                    name: row.solver,
                    error: Vec::new(),
                    links: Vec::new(),
                });
                out.last_mut().expect("just pushed")
            }
        };
        if e.is_finite() {
            c.error.push((k, e));
        }
        c.links.push((k, l));
    }
    if out.iter().all(|c| c.error.is_empty()) {
        anyhow::bail!("{}: no step with a finite mean_error_m", csv.display());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use colro_data::files::csv_text;

    fn run(errors: &[f64], links: f64) -> Vec<StepPoint> {
        errors
            .iter()
            .enumerate()
            .map(|(k, &e)| StepPoint {
                k: k as u64,
                estimates: if e.is_nan() { 0 } else { 3 },
                mean_error_m: e,
                mean_sq_error_m2: e * e,
                mean_trace_position_m2: 2.0 * e,
                active_links: links,
            })
            .collect()
    }

    #[test]
    fn quarters_cover_the_run() {
        assert_eq!(
            quarters(150),
            vec![(0, 37), (37, 75), (75, 112), (112, 150)]
        );
        assert_eq!(quarters(8), vec![(0, 2), (2, 4), (4, 6), (6, 8)]);
        assert_eq!(quarters(3), vec![(0, 3)]);
    }

    #[test]
    fn steps_and_phases_by_hand() {
        // Solver a (dp): two runs over 8 steps, errors 10 in the first quarter and
        // 1 after; solver b (pso): 9 then 2 (better early, worse late). Run 2 of b
        // has no estimate at step 7.
        let a1 = run(&[10.0, 10.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0], 0.5);
        let a2 = run(&[10.0, 10.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0], 1.5);
        let b1 = run(&[9.0, 9.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0], 0.0);
        let b2 = run(&[9.0, 9.0, 2.0, 2.0, 2.0, 2.0, 2.0, f64::NAN], 0.0);
        let names = [Solver::Dp, Solver::Pso];
        let per: Vec<Vec<&[StepPoint]>> = vec![vec![&a1, &a2], vec![&b1, &b2]];
        let rows = step_rows(&names, &per, 8);
        let csv = csv_text(&rows).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        // The header steps.csv always had.
        assert_eq!(
            lines[0],
            "solver,k,runs,mean_error_m,sd_error_m,rms_error_m,mean_trace_position_m2,active_links"
        );
        assert_eq!(lines.len(), 1 + 16);
        // a at k = 0: both runs 10 (sd 0), rms 10, trace 20, links (0.5 + 1.5)/2.
        assert_eq!(lines[1], "dp,0,2,10,0,10,20,1");
        // b at k = 7: one run has an estimate.
        assert_eq!(lines[16], "pso,7,1,2,0,2,4,0");
        // And the rows read back as they were.
        assert_eq!(
            csv::Reader::from_reader(csv.as_bytes())
                .deserialize()
                .collect::<Result<Vec<StepsCsvRow>, _>>()
                .unwrap(),
            rows
        );
        let ph = phases(&names, &per, 8);
        assert_eq!(ph.len(), 4);
        assert_eq!((ph[0].from, ph[0].to), (0, 2));
        assert_eq!(ph[0].solvers[0].mean_error_m, 10.0);
        assert_eq!(ph[0].solvers[1].mean_error_m, 9.0);
        assert_eq!(ph[0].paired[0].mean_difference, 1.0);
        assert_eq!(ph[0].paired[0].b_lower_runs, 2);
        // Last quarter: steps 6, 7; b's run 2 averages its one step.
        assert_eq!(ph[3].paired[0].mean_difference, -1.0);
        assert_eq!(ph[3].paired[0].a_lower_runs, 2);
        assert_eq!(ph[3].solvers[0].active_links, 1.0);
        let t = table(&ph);
        assert!(
            t.contains(
                "steps    0–1    dp 10.000 m 1.000 links · pso 9.000 m 0.000 links · dp−pso +1.0000 m"
            ),
            "{t}"
        );
    }
}

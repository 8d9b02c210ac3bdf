//! The paired comparison of solvers (or sweeps) run by run: the metrics
//! compared, each pair's Wilcoxon signed-rank test, and its p-value as a
//! table writes it.

use colro_core::config::Solver;
use serde::{Deserialize, Serialize};

use crate::stats::{Wilcoxon, mean, paired_runs_for_power, sd, wilcoxon_signed_rank};

/// The paired test of solver `a` against `b` on one per-run metric.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Paired {
    pub a: Solver,
    pub b: Solver,
    pub metric: Metric,
    /// Runs in which a's value was strictly below b's, and the reverse.
    pub a_lower_runs: usize,
    pub b_lower_runs: usize,
    /// Mean and sd over runs of metric(a) − metric(b), in the metric's unit.
    pub mean_difference: f64,
    pub sd_difference: f64,
    /// Runs a study would need for 80 % power at α = 0.05 if the true mean
    /// difference were the observed one (`crate::stats::paired_runs_for_power`):
    /// a planning number, not part of the test.
    pub runs_for_power_80: Option<u64>,
    pub test: Wilcoxon,
}

/// A per-run metric the solvers are compared on: a column of runs.csv, or
/// the realized eq. 4 cost (`cost_eq4`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    MeanErrorM,
    RmsePositionM,
    MeanTracePositionM2,
    EnergyUsed,
    CostEq4,
    /// The mean per-agent GOSPA over the connected steps: the error axis of
    /// a front of several targets (a sweep.csv column, not one of runs.csv).
    GospaConnectedM,
}

impl Metric {
    /// The metrics compared, pair by pair, in this order: the paper's
    /// (Fig. 13: each run's average normed position error), then what eq. 4
    /// trades — the filter's own uncertainty, the energy, and the realized
    /// eq. 4 cost.
    pub const ALL: [Metric; 5] = [
        Metric::MeanErrorM,
        Metric::RmsePositionM,
        Metric::MeanTracePositionM2,
        Metric::EnergyUsed,
        Metric::CostEq4,
    ];
}

impl Metric {
    /// Its name in the files (summary.json, the runs.csv column).
    pub fn as_str(self) -> &'static str {
        match self {
            Metric::MeanErrorM => "mean_error_m",
            Metric::RmsePositionM => "rmse_position_m",
            Metric::MeanTracePositionM2 => "mean_trace_position_m2",
            Metric::EnergyUsed => "energy_used",
            Metric::CostEq4 => "cost_eq4",
            Metric::GospaConnectedM => "gospa_connected_m",
        }
    }
}

impl std::fmt::Display for Metric {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

/// Pairwise tests of one metric, in the order the solvers were given;
/// `values[i]` holds solver i's per-run values in run order.
pub fn paired_tests(names: &[Solver], metric: Metric, values: &[Vec<f64>]) -> Vec<Paired> {
    let mut out = Vec::new();
    for i in 0..names.len() {
        for j in i + 1..names.len() {
            let (a, b) = (&values[i], &values[j]);
            let diffs: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
            let (md, sdd) = (mean(&diffs), sd(&diffs));
            out.push(Paired {
                a: names[i],
                b: names[j],
                metric,
                a_lower_runs: diffs.iter().filter(|d| **d < 0.0).count(),
                b_lower_runs: diffs.iter().filter(|d| **d > 0.0).count(),
                mean_difference: md,
                sd_difference: sdd,
                runs_for_power_80: paired_runs_for_power(md, sdd),
                test: wilcoxon_signed_rank(a, b),
            });
        }
    }
    out
}

/// A p-value for a table: `*` marks an exact one.
pub fn p_cell(t: &Wilcoxon) -> String {
    format!("{:.2e}{}", t.p_value, if t.exact { "*" } else { "" })
}

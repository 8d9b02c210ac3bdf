//! A run with several targets: each UAV's picture of every target over
//! time — its GOSPA (p = 2, c = 100 m, α = 2; docs/traces.md, "Summary")
//! at each step — against a baseline run's (dashed; the centralized
//! benchmark's UAVs share one estimate, so one black line).

use std::path::Path;

use anyhow::Result;
use colro_core::metrics::picture::gospa_by_step;

use super::run_figs::{Series, UavLines, dedup};
use colro_data::inspect::RunData;

/// Each agent's series as (time, GOSPA), equal ones drawn once.
fn series(d: &RunData) -> Vec<(Vec<usize>, Series)> {
    let dt = d.settings.launch.dt;
    dedup(
        gospa_by_step(&d.truth, &d.agents)
            .into_iter()
            .map(|s| s.into_iter().map(|(k, g)| (k as f64 * dt, g)).collect())
            .enumerate()
            .collect(),
    )
}

/// `gospa.png`.
pub fn draw(path: &Path, d: &RunData, base: Option<&RunData>) -> Result<()> {
    let title = match base {
        Some(b) => format!(
            "Each UAV's picture of every target (GOSPA): {} vs {}",
            d.label(),
            b.label()
        ),
        None => "Each UAV's picture of every target (GOSPA)".to_string(),
    };
    let (ours, theirs) = (series(d), base.map(series).unwrap_or_default());
    let dt = d.settings.launch.dt;
    let t_end = (d.settings.launch.steps as f64 * dt).max(base.map_or(0.0, |b| {
        b.settings.launch.steps as f64 * b.settings.launch.dt
    }));
    let lines = UavLines {
        title: &title,
        y_label: "GOSPA over all targets (m)",
        ours,
        theirs,
        t_end,
    };
    super::canvas::render(path, |root| lines.draw(root, d, base))
}

//! A run with several targets: each UAV's picture of every target over
//! time — its GOSPA (p = 2, c = 100 m, α = 2; docs/traces.md, "Summary")
//! at each step — against a baseline run's (dashed; the centralized
//! benchmark's UAVs share one estimate, so one black line).

use std::path::Path;

use anyhow::Result;
use colro_core::metrics::picture::gospa_by_step;
use plotters::prelude::*;

use super::canvas::{
    Area, agent_color, dashed_swatch, draw_err, draw_legend, draw_mesh, extent, swatch, tick_fmt,
};
use super::run_figs::{
    MARGIN, Series, X_LABELS, Y_LABELS, dedup, subtitle_with, titled, uav_names,
};
use crate::inspect::RunData;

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
    super::canvas::render(path, |root| figure(root, d, base))
}

fn figure(root: &Area, d: &RunData, base: Option<&RunData>) -> Result<()> {
    let title = match base {
        Some(b) => format!(
            "Each UAV's picture of every target (GOSPA): {} vs {}",
            d.label(),
            b.label()
        ),
        None => "Each UAV's picture of every target (GOSPA)".to_string(),
    };
    let area = titled(root, &title, &subtitle_with(d, base))?;
    let ours = series(d);
    let theirs = base.map(series).unwrap_or_default();
    let pts = || {
        ours.iter()
            .chain(&theirs)
            .flat_map(|(_, s)| s.iter().copied())
    };
    let t_end = pts().map(|p| p.0).fold(1.0, f64::max);
    let y_max = extent(pts().map(|p| p.1))
        .map_or(1.0, |(_, hi)| hi * 1.08)
        .max(1e-3);
    let mut chart = ChartBuilder::on(&area)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(0.0..t_end, 0.0..y_max)
        .map_err(draw_err)?;
    let (fx, fy) = (tick_fmt(t_end), tick_fmt(y_max));
    draw_mesh(
        &mut chart,
        &fx,
        &fy,
        Some("time (s)"),
        "GOSPA over all targets (m)",
    )?;
    for (ids, s) in &ours {
        let st = agent_color(ids[0]).stroke_width(2);
        chart
            .draw_series(LineSeries::new(s.iter().copied(), st))
            .map_err(draw_err)?
            .label(format!("{} — {}", uav_names(ids), d.label()))
            .legend(swatch(st));
    }
    if let Some(b) = base {
        for (ids, s) in &theirs {
            let c = if ids.len() > 1 {
                BLACK
            } else {
                agent_color(ids[0])
            };
            let st = c.stroke_width(2);
            chart
                .draw_series(DashedLineSeries::new(s.iter().copied(), 8, 5, st))
                .map_err(draw_err)?
                .label(format!("{} — {} (dashed)", uav_names(ids), b.label()))
                .legend(dashed_swatch!(st));
        }
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 15)?;
    Ok(())
}

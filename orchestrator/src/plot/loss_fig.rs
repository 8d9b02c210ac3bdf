//! The loss sweep's figure (`colro sweep --loss`): tracking error against
//! the link loss rate, each seed's run as a dot, the mean over seeds ± one
//! standard error as a line, and no-comm's mean as the floor a swarm that
//! shares nothing reaches.

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;

use super::canvas::{
    agent_color, axis_font, draw_err, draw_legend, extent, note_font, padded, render, swatch,
    tick_fmt, tick_font, title_font,
};
use crate::sweep::loss::{LossRow, LossStudy};

pub fn loss(path: &Path, study: &LossStudy, rows: &[LossRow]) -> Result<()> {
    render(path, |root| {
        let title = "Tracking error against link loss rate";
        let sub = format!(
            "{} · p = {} · {} seed(s) per rate ({}..{}) · in-process runs",
            study.scenario,
            study.p,
            study.seeds,
            study.base_seed,
            study.base_seed + study.seeds.saturating_sub(1)
        );
        let area = root.titled(title, title_font()).map_err(draw_err)?;
        let area = area.titled(&sub, note_font()).map_err(draw_err)?;
        let errs = rows
            .iter()
            .map(|r| r.mean_error_m)
            .chain(study.reference.iter().map(|p| p.mean_error_m))
            .filter(|x| x.is_finite());
        // From 0, so that the rise with loss reads as a share of the error.
        let yr = (0.0, padded(extent(errs).unwrap_or((0.0, 1.0)), 0.1).1);
        let xr = (-0.03, 1.03);
        let mut chart = ChartBuilder::on(&area)
            .margin(25)
            .x_label_area_size(60)
            .y_label_area_size(90)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
            .map_err(draw_err)?;
        let (fx, fy) = (tick_fmt(xr.1 - xr.0), tick_fmt(yr.1 - yr.0));
        chart
            .configure_mesh()
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .x_desc("network.loss: probability that a measurement message is lost")
            .y_desc("mean normed position error (m)")
            .axis_desc_style(axis_font())
            .label_style(tick_font())
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(draw_err)?;
        let blue = agent_color(0);
        let grey = RGBColor(150, 150, 150);
        chart
            .draw_series(
                rows.iter()
                    .filter_map(|r| Some((r.loss?, r.mean_error_m)))
                    .filter(|(_, e)| e.is_finite())
                    .map(|at| Circle::new(at, 3, grey.filled())),
            )
            .map_err(draw_err)?
            .label("one run (one seed)")
            .legend(move |c| Circle::new((c.0 + 12, c.1), 3, grey.filled()));
        for p in &study.points {
            let Some(l) = p.loss else { continue };
            chart
                .draw_series([PathElement::new(
                    vec![
                        (l, p.mean_error_m - p.se_error_m),
                        (l, p.mean_error_m + p.se_error_m),
                    ],
                    blue.stroke_width(2),
                )])
                .map_err(draw_err)?;
        }
        let st = blue.stroke_width(2);
        chart
            .draw_series(LineSeries::new(
                study
                    .points
                    .iter()
                    .filter_map(|p| Some((p.loss?, p.mean_error_m))),
                st,
            ))
            .map_err(draw_err)?
            .label("colro, mean over seeds ± 1 s.e.")
            .legend(swatch(st));
        chart
            .draw_series(
                study
                    .points
                    .iter()
                    .filter_map(|p| Some((p.loss?, p.mean_error_m)))
                    .map(|at| Circle::new(at, 6, blue.filled())),
            )
            .map_err(draw_err)?;
        if let Some(nc) = &study.reference {
            let orange = agent_color(1);
            let st = orange.stroke_width(2);
            chart
                .draw_series(LineSeries::new(
                    [(xr.0, nc.mean_error_m), (xr.1, nc.mean_error_m)],
                    st,
                ))
                .map_err(draw_err)?
                .label("no-comm, mean over the same seeds")
                .legend(swatch(st));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 15)?;
        Ok(())
    })
}

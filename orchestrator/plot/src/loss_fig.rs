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

/// What the figure draws, in plain numbers: each run's (loss rate, mean
/// error), each rate's (rate, mean over seeds, its standard error), and
/// no-comm's mean error, if it ran; `axis` the errors the error axis
/// must hold besides those (the no-comm runs').
pub struct LossSeries {
    pub subtitle: String,
    pub runs: Vec<(f64, f64)>,
    pub means: Vec<(f64, f64, f64)>,
    pub floor: Option<f64>,
    pub axis: Vec<f64>,
}

pub fn loss(path: &Path, s: &LossSeries) -> Result<()> {
    render(path, |root| {
        let title = "Tracking error against link loss rate";
        let area = root.titled(title, title_font()).map_err(draw_err)?;
        let area = area.titled(&s.subtitle, note_font()).map_err(draw_err)?;
        let errs = s
            .runs
            .iter()
            .map(|r| r.1)
            .chain(s.axis.iter().copied())
            .chain(s.floor)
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
                s.runs
                    .iter()
                    .filter(|(_, e)| e.is_finite())
                    .map(|&at| Circle::new(at, 3, grey.filled())),
            )
            .map_err(draw_err)?
            .label("one run (one seed)")
            .legend(move |c| Circle::new((c.0 + 12, c.1), 3, grey.filled()));
        for &(l, mean, se) in &s.means {
            chart
                .draw_series([PathElement::new(
                    vec![(l, mean - se), (l, mean + se)],
                    blue.stroke_width(2),
                )])
                .map_err(draw_err)?;
        }
        let st = blue.stroke_width(2);
        chart
            .draw_series(LineSeries::new(s.means.iter().map(|m| (m.0, m.1)), st))
            .map_err(draw_err)?
            .label("colro, mean over seeds ± 1 s.e.")
            .legend(swatch(st));
        chart
            .draw_series(
                s.means
                    .iter()
                    .map(|m| Circle::new((m.0, m.1), 6, blue.filled())),
            )
            .map_err(draw_err)?;
        if let Some(floor) = s.floor {
            let orange = agent_color(1);
            let st = orange.stroke_width(2);
            chart
                .draw_series(LineSeries::new([(xr.0, floor), (xr.1, floor)], st))
                .map_err(draw_err)?
                .label("no-comm, mean over the same seeds")
                .legend(swatch(st));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 15)?;
        Ok(())
    })
}

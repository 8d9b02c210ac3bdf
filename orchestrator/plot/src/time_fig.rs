//! A Monte Carlo study over time → `mc-error-time.png`: per solver and
//! step, the mean over runs of the normed error (log scale), its difference
//! from the first solver's, with the quarters of the run and their paired
//! tests, and the active links per UAV.

use std::path::{Path, PathBuf};

use anyhow::Result;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::canvas::{
    Area, agent_color, axis_font, draw_err, draw_legend, extent, note_font, padded, render, swatch,
    tick_fmt, tick_font, title_font,
};
use colro_core::config::Solver;

/// One solver's curves, indexed by step.
pub struct Curves {
    pub name: Solver,
    /// (step, mean normed error), steps without a finite mean left out.
    pub error: Vec<(f64, f64)>,
    /// (step, active links per UAV).
    pub links: Vec<(f64, f64)>,
}

/// A quarter of the run: the step it begins at, and the note written in it
/// (its paired test of the first pair of solvers).
pub struct Quarter {
    pub from: u64,
    pub note: Option<String>,
}

/// Draw the curves into `out/mc-error-time.png`; `runs` per solver and the
/// `quarters` when the study's summary gives them. `dir` names the study.
pub fn monte_carlo_over_time(
    curves: &[Curves],
    runs: Option<u64>,
    quarters: &[Quarter],
    dir: &Path,
    out: &Path,
) -> Result<PathBuf> {
    let path = out.join("mc-error-time.png");
    render(&path, |root| figure(root, curves, runs, quarters, dir))?;
    Ok(path)
}

/// The dashed lines between the run's quarters, spanning `(lo, hi)`.
fn quarter_lines(
    at: &[f64],
    (lo, hi): (f64, f64),
) -> impl Iterator<Item = DashedPathElement<std::array::IntoIter<(f64, f64), 2>, i32>> + '_ {
    at.iter().flat_map(move |&q| {
        DashedLineSeries::new(
            [(q, lo), (q, hi)],
            3,
            5,
            RGBColor(120, 120, 120).stroke_width(1),
        )
    })
}

/// 1, 2, 5 × powers of ten inside `(lo, hi)`: log-axis ticks (plotters'
/// own label only the powers of ten).
pub(super) fn log_ticks((lo, hi): (f64, f64)) -> Vec<f64> {
    let mut out = Vec::new();
    let mut decade = 10f64.powf(lo.log10().floor());
    while decade <= hi {
        for m in [1.0, 2.0, 5.0] {
            let v = m * decade;
            if v >= lo && v <= hi {
                out.push(v);
            }
        }
        decade *= 10.0;
    }
    out
}

/// The first solver's mean error minus each other solver's, at the steps
/// both have: `(index of the other, [(step, first − other)])`.
fn differences(curves: &[Curves]) -> Vec<(usize, Vec<(f64, f64)>)> {
    let Some(first) = curves.first() else {
        return Vec::new();
    };
    curves
        .iter()
        .enumerate()
        .skip(1)
        .map(|(i, c)| {
            let d = c
                .error
                .iter()
                .filter_map(|&(k, e)| {
                    first
                        .error
                        .iter()
                        .find(|p| p.0 == k)
                        .map(|&(_, e0)| (k, e0 - e))
                })
                .collect();
            (i, d)
        })
        .collect()
}

fn figure(
    root: &Area,
    curves: &[Curves],
    runs: Option<u64>,
    phases: &[Quarter],
    dir: &Path,
) -> Result<()> {
    let area = root
        .titled(
            "Monte Carlo study over time: mean normed error and links, by solver",
            title_font(),
        )
        .map_err(draw_err)?;
    let runs = runs.map_or(String::new(), |r| format!(" · {r} runs per solver"));
    let area = area
        .titled(
            &format!(
                "{}{runs} · each step: mean over runs of the swarm's mean error · dashed: quarters of the run",
                dir.display()
            ),
            note_font(),
        )
        .map_err(draw_err)?;
    let (_, h) = area.dim_in_pixel();
    let (top, rest) = area.split_vertically(h * 45 / 100);
    let (mid, bottom) = rest.split_vertically(h * 30 / 100);
    let k_max = curves
        .iter()
        .flat_map(|c| c.links.iter().map(|p| p.0))
        .fold(0.0, f64::max);
    let xr = (0.0, k_max.max(1.0));
    let quarters: Vec<f64> = if phases.len() > 1 {
        phases.iter().skip(1).map(|p| p.from as f64).collect()
    } else {
        Vec::new()
    };

    // 1. Mean error, log scale: the start is ten times the rest.
    let yr = extent(curves.iter().flat_map(|c| c.error.iter().map(|p| p.1))).unwrap_or((0.1, 1.0));
    let yr = (yr.0.max(1e-3) * 0.8, yr.1 * 1.25);
    let mut chart = ChartBuilder::on(&top)
        .margin(15)
        .x_label_area_size(10)
        .y_label_area_size(90)
        .build_cartesian_2d(
            xr.0..xr.1,
            (yr.0..yr.1).log_scale().with_key_points(log_ticks(yr)),
        )
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .y_desc("mean error (m, log)")
        .y_label_formatter(&|v| tick_fmt(*v)(v))
        .x_label_formatter(&|_| String::new())
        .axis_desc_style(axis_font())
        .label_style(tick_font())
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(draw_err)?;
    for (i, c) in curves.iter().enumerate() {
        let st = agent_color(i).stroke_width(2);
        chart
            .draw_series(LineSeries::new(c.error.iter().copied(), st))
            .map_err(draw_err)?
            .label(c.name.as_str())
            .legend(swatch(st));
    }
    chart
        .draw_series(quarter_lines(&quarters, (yr.0, yr.1)))
        .map_err(draw_err)?;
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 12)?;

    // 2. The first solver minus each other, step by step (the mean of the
    //    paired differences: every solver ran the same seeds). First minus
    //    other, as the study's table and summary.json give a − b, so one
    //    sign reads the same everywhere: below zero, the first is better.
    let first = &curves[0];
    let diffs = differences(curves);
    // The first steps' differences are metres wide; clip the axis to the
    // spread after the first tenth so the converged part stays readable.
    let skip = (k_max / 10.0).max(1.0);
    let dr = extent(
        diffs
            .iter()
            .flat_map(|(_, d)| d.iter().filter(|p| p.0 >= skip).map(|p| p.1))
            .chain([0.0]),
    )
    .unwrap_or((-1.0, 1.0));
    let dr = padded(dr, 0.25);
    let mut chart = ChartBuilder::on(&mid)
        .margin(15)
        .x_label_area_size(10)
        .y_label_area_size(90)
        .build_cartesian_2d(xr.0..xr.1, dr.0..dr.1)
        .map_err(draw_err)?;
    let fd = tick_fmt(dr.1 - dr.0);
    chart
        .configure_mesh()
        .y_desc(if curves.len() == 2 {
            format!("{} − {} (m)", first.name, curves[1].name)
        } else {
            format!("{} − solver (m)", first.name)
        })
        .y_label_formatter(&fd)
        .x_label_formatter(&|_| String::new())
        .axis_desc_style(axis_font())
        .label_style(tick_font())
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(draw_err)?;
    chart
        .draw_series(LineSeries::new(
            [(xr.0, 0.0), (xr.1, 0.0)],
            BLACK.stroke_width(1),
        ))
        .map_err(draw_err)?;
    for (i, d) in &diffs {
        let clipped = d.iter().map(|&(k, v)| (k, v.clamp(dr.0, dr.1)));
        chart
            .draw_series(LineSeries::new(clipped, agent_color(*i).stroke_width(2)))
            .map_err(draw_err)?;
    }
    chart
        .draw_series(quarter_lines(&quarters, (dr.0, dr.1)))
        .map_err(draw_err)?;
    // Each quarter's paired test of the first pair, written in the quarter.
    for ph in phases {
        let Some(text) = ph.note.clone() else {
            continue;
        };
        let x = ph.from as f64 + 0.03 * (xr.1 - xr.0);
        chart
            .draw_series([Text::new(
                text,
                (x, dr.1 - 0.08 * (dr.1 - dr.0)),
                note_font(),
            )])
            .map_err(draw_err)?;
    }

    // 3. Active links per UAV and step.
    let lr = extent(
        curves
            .iter()
            .flat_map(|c| c.links.iter().map(|p| p.1))
            .chain([0.0]),
    )
    .unwrap_or((0.0, 1.0));
    let lr = (0.0, (lr.1 * 1.1).max(0.1));
    let mut chart = ChartBuilder::on(&bottom)
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(90)
        .build_cartesian_2d(xr.0..xr.1, lr.0..lr.1)
        .map_err(draw_err)?;
    let fl = tick_fmt(lr.1 - lr.0);
    chart
        .configure_mesh()
        .x_desc("step k")
        .y_desc("links per UAV")
        .y_label_formatter(&fl)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .axis_desc_style(axis_font())
        .label_style(tick_font())
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(draw_err)?;
    for (i, c) in curves.iter().enumerate() {
        chart
            .draw_series(LineSeries::new(
                c.links.iter().copied(),
                agent_color(i).stroke_width(2),
            ))
            .map_err(draw_err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(name: Solver, error: &[(f64, f64)]) -> Curves {
        Curves {
            name,
            error: error.to_vec(),
            links: Vec::new(),
        }
    }

    #[test]
    fn the_difference_curve_is_first_minus_other_as_the_table() {
        // The study's table and summary.json give a − b with a the first
        // solver (mc.rs, "a − b per run"); by hand: 3 − 1 = 2, 2 − 2.5 =
        // −0.5; step 2 is missing from the second solver and is skipped.
        let c = [
            curve(Solver::Dp, &[(0.0, 3.0), (1.0, 2.0), (2.0, 1.0)]),
            curve(Solver::Pso, &[(0.0, 1.0), (1.0, 2.5)]),
        ];
        assert_eq!(differences(&c), [(1, vec![(0.0, 2.0), (1.0, -0.5)])]);
        assert!(differences(&c[..1]).is_empty());
    }
}

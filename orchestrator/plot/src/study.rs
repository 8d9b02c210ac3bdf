//! Figures of batch studies: the per-solver distribution of the mean normed
//! error over Monte Carlo runs (Fig. 13), and the Pareto front of tracking
//! error against energy over p.

use std::path::{Path, PathBuf};

use anyhow::Result;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::canvas::{
    Area, agent_color, axis_font, draw_err, draw_legend, extent, note_font, padded, render, swatch,
    tick_fmt, tick_font, title_font,
};
use colro_core::metrics::quantile;

use colro_core::config::Solver;

/// Five-number summary for a box plot (Tukey whiskers: the furthest points
/// within 1.5 IQR of the box).
struct BoxStats {
    q1: f64,
    median: f64,
    q3: f64,
    lo: f64,
    hi: f64,
    outliers: Vec<f64>,
    mean: f64,
}

fn box_stats(xs: &[f64]) -> BoxStats {
    let mut v = xs.to_vec();
    let (q1, median, q3) = (
        quantile(&mut v, 0.25),
        quantile(&mut v, 0.5),
        quantile(&mut v, 0.75),
    );
    let iqr = q3 - q1;
    let (fence_lo, fence_hi) = (q1 - 1.5 * iqr, q3 + 1.5 * iqr);
    let inside: Vec<f64> = v
        .iter()
        .copied()
        .filter(|&x| x >= fence_lo && x <= fence_hi)
        .collect();
    BoxStats {
        q1,
        median,
        q3,
        lo: inside.first().copied().unwrap_or(q1),
        hi: inside.last().copied().unwrap_or(q3),
        outliers: v
            .iter()
            .copied()
            .filter(|&x| x < fence_lo || x > fence_hi)
            .collect(),
        mean: colro_data::stats::mean(&v),
    }
}

/// `mc-error.png`: per solver, a box plot and a histogram of the per-run
/// mean normed error (`groups`: each solver's finite values, in the
/// study's order). `dir` names the study.
pub fn monte_carlo(groups: &[(Solver, Vec<f64>)], dir: &Path, out: &Path) -> Result<PathBuf> {
    let path = out.join("mc-error.png");
    render(&path, |root| mc_figure(root, groups, dir))?;
    Ok(path)
}

fn mc_figure(root: &Area, groups: &[(Solver, Vec<f64>)], dir: &Path) -> Result<()> {
    let total: usize = groups.iter().map(|g| g.1.len()).sum();
    let area = root
        .titled(
            "Mean normed target location error per Monte Carlo run, by solver",
            title_font(),
        )
        .map_err(draw_err)?;
    let area = area
        .titled(
            &format!(
                "{} · {total} runs · box: quartiles, bar: median, ×: mean, \
                 whiskers: 1.5 IQR, ○: outliers",
                dir.display()
            ),
            note_font(),
        )
        .map_err(draw_err)?;
    let (aw, _) = area.dim_in_pixel();
    let (left, right) = area.split_horizontally(aw * 2 / 5);
    let yr = padded(
        extent(groups.iter().flat_map(|g| g.1.iter().copied())).unwrap_or((0.0, 1.0)),
        0.08,
    );
    let yr = (yr.0.max(0.0), yr.1);
    let n = groups.len();
    let mut chart = ChartBuilder::on(&left)
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(-0.5..n as f64 - 0.5, yr.0..yr.1)
        .map_err(draw_err)?;
    let fy = tick_fmt(yr.1 - yr.0);
    chart
        .configure_mesh()
        .y_label_formatter(&fy)
        .disable_x_mesh()
        .x_labels(0)
        .x_desc("solver")
        .y_desc("mean normed error per run (m)")
        .axis_desc_style(axis_font())
        .label_style(tick_font())
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(draw_err)?;
    for (g, (name, xs)) in groups.iter().enumerate() {
        let s = box_stats(xs);
        let c = agent_color(g);
        let x = g as f64;
        let w = 0.28;
        chart
            .draw_series([
                Rectangle::new([(x - w, s.q1), (x + w, s.q3)], c.mix(0.3).filled()),
                Rectangle::new([(x - w, s.q1), (x + w, s.q3)], c.stroke_width(2)),
            ])
            .map_err(draw_err)?;
        let lines = [
            vec![(x - w, s.median), (x + w, s.median)],
            vec![(x, s.q3), (x, s.hi)],
            vec![(x, s.q1), (x, s.lo)],
            vec![(x - w / 2.0, s.hi), (x + w / 2.0, s.hi)],
            vec![(x - w / 2.0, s.lo), (x + w / 2.0, s.lo)],
        ];
        for (li, l) in lines.into_iter().enumerate() {
            let st = if li == 0 {
                BLACK.stroke_width(3)
            } else {
                c.stroke_width(2)
            };
            chart
                .draw_series(LineSeries::new(l, st))
                .map_err(draw_err)?;
        }
        chart
            .draw_series(
                s.outliers
                    .iter()
                    .map(|&o| Circle::new((x, o), 4, c.stroke_width(2))),
            )
            .map_err(draw_err)?;
        chart
            .draw_series([Cross::new((x, s.mean), 6, BLACK.stroke_width(2))])
            .map_err(draw_err)?;
        // Solver names under their boxes (the x axis is categorical).
        let (px, py) = chart.backend_coord(&(x, yr.0));
        let (ox, oy) = left.get_base_pixel();
        let font = axis_font().pos(Pos::new(HPos::Center, VPos::Top));
        left.draw_text(name.as_str(), &font, (px - ox, py - oy + 10))
            .map_err(draw_err)?;
    }
    histogram(&right, groups, yr)
}

fn histogram(area: &Area, groups: &[(Solver, Vec<f64>)], range: (f64, f64)) -> Result<()> {
    let total: usize = groups.iter().map(|g| g.1.len()).max().unwrap_or(1);
    // About 1.5·√n bins: enough to show the shape of 100 runs (Fig. 13)
    // without a comb of empty bins.
    let bins = ((1.5 * (total as f64).sqrt()).ceil() as usize).clamp(5, 40);
    let width = (range.1 - range.0) / bins as f64;
    let counts: Vec<Vec<usize>> = groups
        .iter()
        .map(|(_, xs)| {
            let mut c = vec![0usize; bins];
            for &x in xs {
                let b = (((x - range.0) / width) as usize).min(bins - 1);
                c[b] += 1;
            }
            c
        })
        .collect();
    let y_max = counts.iter().flatten().copied().max().unwrap_or(1) as f64 * 1.15;
    let mut chart = ChartBuilder::on(area)
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(80)
        .build_cartesian_2d(range.0..range.1, 0.0..y_max.max(1.0))
        .map_err(draw_err)?;
    let fx = tick_fmt(range.1 - range.0);
    chart
        .configure_mesh()
        .x_label_formatter(&fx)
        .x_desc("mean normed error per run (m)")
        .y_desc("runs")
        .y_label_formatter(&|v| count_label(*v))
        .axis_desc_style(axis_font())
        .label_style(tick_font())
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(draw_err)?;
    for (g, ((name, xs), c)) in groups.iter().zip(&counts).enumerate() {
        let col = agent_color(g);
        chart
            .draw_series(
                c.iter()
                    .enumerate()
                    .filter(|(_, n)| **n > 0)
                    .map(|(b, &n)| {
                        let x0 = range.0 + b as f64 * width;
                        Rectangle::new([(x0, 0.0), (x0 + width, n as f64)], col.mix(0.3).filled())
                    }),
            )
            .map_err(draw_err)?;
        // Outlined as a step curve so that overlapping solvers stay legible.
        let mut outline = vec![(range.0, 0.0)];
        for (b, &n) in c.iter().enumerate() {
            let x0 = range.0 + b as f64 * width;
            outline.push((x0, n as f64));
            outline.push((x0 + width, n as f64));
        }
        outline.push((range.1, 0.0));
        let st = col.stroke_width(2);
        let mut v = xs.clone();
        chart
            .draw_series(LineSeries::new(outline, st))
            .map_err(draw_err)?
            .label(format!(
                "{name}: {} runs, median {:.2} m",
                xs.len(),
                quantile(&mut v, 0.5)
            ))
            .legend(swatch(st));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 12)?;
    Ok(())
}

/// One point of the Pareto figure: the mean over seeds of one p (or of a
/// reference mode), with standard errors.
#[derive(Clone, Debug)]
pub struct ParetoPoint {
    pub label: String,
    /// `None` for the reference runs (centralized, no-comm).
    pub p: Option<f64>,
    pub error_m: f64,
    pub error_se: f64,
    pub energy: f64,
    pub energy_se: f64,
    pub dominated: bool,
}

/// The Pareto figure: mean error against mean energy per p, joined in p
/// order, dominated points crossed out, the references as their own markers.
///
/// `label` names the front's solver; `others` are more fronts to overlay
/// (another sweep, e.g. another solver on the same seeds): each its line
/// and points in its own colour, without references or p labels.
pub fn pareto(
    path: &Path,
    title: &str,
    sub: &str,
    label: &str,
    y_desc: &str,
    points: &[ParetoPoint],
    others: &[(String, Vec<ParetoPoint>)],
) -> Result<()> {
    render(path, |root| {
        let area = root.titled(title, title_font()).map_err(draw_err)?;
        let area = area.titled(sub, note_font()).map_err(draw_err)?;
        let every = || {
            points
                .iter()
                .chain(others.iter().flat_map(|(_, o)| o.iter()))
        };
        let xs = every().flat_map(|p| [p.energy - p.energy_se, p.energy + p.energy_se]);
        let ys = every().flat_map(|p| [p.error_m - p.error_se, p.error_m + p.error_se]);
        let xr = padded(extent(xs).unwrap_or((0.0, 1.0)), 0.1);
        let yr = padded(extent(ys).unwrap_or((0.0, 1.0)), 0.12);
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
            .x_desc("mean energy used per run, swarm total (link-cost units)")
            .y_desc(y_desc)
            .axis_desc_style(axis_font())
            .label_style(tick_font())
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(draw_err)?;
        let mut front: Vec<&ParetoPoint> = points.iter().filter(|p| p.p.is_some()).collect();
        front.sort_by(|a, b| a.p.partial_cmp(&b.p).unwrap_or(std::cmp::Ordering::Equal));
        let blue = agent_color(0);
        let grey = RGBColor(120, 120, 120);
        // Error bars: ± one standard error over the seeds, both ways.
        for p in every() {
            chart
                .draw_series([
                    PathElement::new(
                        vec![
                            (p.energy - p.energy_se, p.error_m),
                            (p.energy + p.energy_se, p.error_m),
                        ],
                        grey.stroke_width(1),
                    ),
                    PathElement::new(
                        vec![
                            (p.energy, p.error_m - p.error_se),
                            (p.energy, p.error_m + p.error_se),
                        ],
                        grey.stroke_width(1),
                    ),
                ])
                .map_err(draw_err)?;
        }
        let st = blue.stroke_width(2);
        chart
            .draw_series(LineSeries::new(
                front.iter().map(|p| (p.energy, p.error_m)),
                st,
            ))
            .map_err(draw_err)?
            .label(format!(
                "{label}, one point per p (mean over seeds ± 1 s.e.)"
            ))
            .legend(swatch(st));
        for (k, (name, pts)) in others.iter().enumerate() {
            // Colours after the main front's blue, the references' and the
            // red of the dominated crosses.
            let c = agent_color(4 + k);
            let mut line: Vec<&ParetoPoint> = pts.iter().filter(|p| p.p.is_some()).collect();
            line.sort_by(|a, b| a.p.partial_cmp(&b.p).unwrap_or(std::cmp::Ordering::Equal));
            let st = c.stroke_width(2);
            chart
                .draw_series(LineSeries::new(
                    line.iter().map(|p| (p.energy, p.error_m)),
                    st,
                ))
                .map_err(draw_err)?
                .label(format!("{name}, same p values and seeds"))
                .legend(swatch(st));
            chart
                .draw_series(
                    line.iter()
                        .map(|p| Circle::new((p.energy, p.error_m), 7, c.stroke_width(3))),
                )
                .map_err(draw_err)?;
        }
        chart
            .draw_series(
                front
                    .iter()
                    .map(|p| Circle::new((p.energy, p.error_m), 7, blue.filled())),
            )
            .map_err(draw_err)?;
        let red = RGBColor(214, 39, 40);
        let dominated: Vec<&&ParetoPoint> = front.iter().filter(|p| p.dominated).collect();
        chart
            .draw_series(
                dominated
                    .iter()
                    .map(|p| Cross::new((p.energy, p.error_m), 12, red.stroke_width(3))),
            )
            .map_err(draw_err)?
            .label("dominated by another p")
            .legend(move |c| Cross::new((c.0 + 12, c.1), 8, red.stroke_width(3)));
        let green = agent_color(2);
        let orange = agent_color(1);
        for p in points.iter().filter(|p| p.p.is_none()) {
            let at = (p.energy, p.error_m);
            if p.label == "no-comm" {
                chart
                    .draw_series([TriangleMarker::new(at, 11, orange.filled())])
                    .map_err(draw_err)?
                    .label("no-comm (no links)")
                    .legend(move |c| TriangleMarker::new((c.0 + 12, c.1), 8, orange.filled()));
            } else {
                chart
                    .draw_series([
                        EmptyElement::at(at) + Rectangle::new([(-8, -8), (8, 8)], green.filled())
                    ])
                    .map_err(draw_err)?
                    .label(format!("{} (every link, every step)", p.label))
                    .legend(move |c| {
                        Rectangle::new([(c.0 + 6, c.1 - 6), (c.0 + 18, c.1 + 6)], green.filled())
                    });
            }
        }
        // Name every point beside it: p values above their points, the
        // references below theirs, since a reference usually sits next to
        // an extreme p (no-comm by the smallest, centralized by p = 1).
        for p in points {
            let (x, y) = chart.backend_coord(&(p.energy, p.error_m));
            let (ox, oy) = area.get_base_pixel();
            let (text, v, dy) = match p.p {
                Some(v) => (format!("p = {v}"), VPos::Bottom, -8),
                None => (p.label.clone(), VPos::Top, 10),
            };
            // Near the right edge the name goes to the left of its point.
            let right_edge = chart.backend_coord(&(xr.1, yr.0)).0;
            let (h, dx) = if right_edge - x < 130 {
                (HPos::Right, -10)
            } else {
                (HPos::Left, 10)
            };
            area.draw_text(
                &text,
                &tick_font().pos(Pos::new(h, v)),
                (x - ox + dx, y - oy + dy),
            )
            .map_err(draw_err)?;
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 15)?;
        Ok(())
    })
}

/// A count axis's tick label: counts are whole, so a tick between two
/// (plotters' 0.5 for a few runs) is left unlabelled, not rounded onto its
/// neighbour.
fn count_label(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else {
        String::new()
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_count_axis_labels_whole_counts_only() {
        // Plotters' ticks for 0..2.3 runs: 0, 0.5, 1, 1.5, 2.
        let labels: Vec<String> = [0.0, 0.5, 1.0, 1.5, 2.0].map(count_label).to_vec();
        assert_eq!(labels, ["0", "", "1", "", "2"]);
    }

    use super::*;

    #[test]
    fn box_stats_whiskers_and_outliers() {
        let mut xs: Vec<f64> = (1..=9).map(f64::from).collect();
        xs.push(100.0);
        let s = box_stats(&xs);
        assert_eq!(s.median, 5.0);
        assert_eq!(s.outliers, vec![100.0]);
        assert_eq!(s.hi, 9.0);
        assert_eq!(s.lo, 1.0);
    }
}

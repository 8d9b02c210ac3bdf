//! The figures of one run: trajectories (Figs. 3, 7, 8), link status
//! (Figs. 4, 5), normed position error per target (Figs. 6, 9–11) and
//! communication cost (Fig. 12), each optionally against a baseline run.

use std::path::{Path, PathBuf};

use anyhow::Result;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::canvas::{
    Area, agent_color, axis_font, dashed_swatch, draw_err, draw_legend, draw_mesh, equal_aspect,
    extent, note_font, padded, render, shade, swatch, target_color, tick_fmt, tick_font, tint,
    title_font,
};
use super::text::Canvas;
use colro_data::inspect::{RunData, estimate_error};

/// Chart margins and label areas, px (shared so that the plotting area's
/// size is known before the chart is built: see `trajectories`).
pub(super) const MARGIN: u32 = 20;

/// (time or x, value) points of one line.
pub(super) type Series = Vec<(f64, f64)>;
pub(super) const X_LABELS: u32 = 60;
pub(super) const Y_LABELS: u32 = 90;

pub fn all(data: &RunData, base: Option<&RunData>, out: &Path) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    let p = out.join("trajectories.png");
    render(&p, |root| trajectories(root, data))?;
    written.push(p);
    if data.settings.n() >= 2 {
        let p = out.join("links.png");
        render(&p, |root| links(root, data))?;
        written.push(p);
    }
    for id in data.target_ids() {
        let p = out.join(format!("error-target-{id}.png"));
        render(&p, |root| error(root, data, base, id))?;
        written.push(p);
    }
    let p = out.join("communication.png");
    render(&p, |root| communication(root, data, base))?;
    written.push(p);
    Ok(written)
}

/// The scenario line under every title: what was run.
pub(super) fn subtitle(d: &RunData) -> String {
    let l = &d.settings.launch;
    format!(
        "{} · {} · seed {} · {} UAVs · {} steps",
        l.scenario,
        d.label(),
        l.seed,
        d.settings.n(),
        l.steps
    )
}

/// The subtitle of a figure that overlays `base`: which run it is.
pub(super) fn subtitle_with(d: &RunData, base: Option<&RunData>) -> String {
    match base {
        Some(b) => format!(
            "{} · baseline {} ({}, seed {})",
            subtitle(d),
            b.dir.display(),
            b.settings.launch.mode.as_str(),
            b.settings.launch.seed
        ),
        None => subtitle(d),
    }
}

/// Draw a two-line title (the figure's claim, then the run) and return the
/// area below it.
pub(super) fn titled<'a>(root: &Area<'a>, title: &str, sub: &str) -> Result<Area<'a>> {
    let area = root.titled(title, title_font()).map_err(draw_err)?;
    area.titled(sub, note_font()).map_err(draw_err)
}

fn time(d: &RunData, k: u64) -> f64 {
    k as f64 * d.settings.launch.dt
}

/// The corner with the fewest data points, for the legend (points in the
/// chart's own coordinates, `x`/`y` its ranges).
fn free_corner(
    points: impl IntoIterator<Item = (f64, f64)>,
    x: (f64, f64),
    y: (f64, f64),
) -> SeriesLabelPosition {
    let mut count = [0usize; 4]; // UL, UR, LL, LR
    for (px, py) in points {
        let u = (px - x.0) / (x.1 - x.0);
        let v = (py - y.0) / (y.1 - y.0);
        let left = u < 0.4;
        let right = u > 0.6;
        let top = v > 0.55;
        let bottom = v < 0.45;
        if top && left {
            count[0] += 1;
        }
        if top && right {
            count[1] += 1;
        }
        if bottom && left {
            count[2] += 1;
        }
        if bottom && right {
            count[3] += 1;
        }
    }
    // Ties go to the upper right, where readers look first.
    let order = [1, 0, 3, 2];
    let best = order.into_iter().min_by_key(|&c| count[c]).unwrap_or(1);
    match best {
        0 => SeriesLabelPosition::UpperLeft,
        1 => SeriesLabelPosition::UpperRight,
        2 => SeriesLabelPosition::LowerLeft,
        _ => SeriesLabelPosition::LowerRight,
    }
}

/// Each target's true path in the plane, in `target_ids` order.
pub(super) fn target_paths(d: &RunData) -> Vec<(u32, Vec<(f64, f64)>)> {
    d.target_ids()
        .into_iter()
        .map(|id| {
            let path = d
                .truth
                .iter()
                .filter_map(|t| t.targets.iter().find(|x| x.id == id))
                .map(|x| (x.state[0], x.state[1]))
                .collect();
            (id, path)
        })
        .collect()
}

/// A chart of x and y in metres, and its x and y ranges.
pub(super) type Map<'a, 'b> =
    ChartContext<'a, Canvas<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
pub(super) type Bounds = ((f64, f64), (f64, f64));

/// A map around the points `all` yields, padded 6 % and with one metre as
/// long across as up, its grid drawn: the chart and its x and y ranges.
pub(super) fn map_chart<'a, 'b, I: Iterator<Item = (f64, f64)>>(
    area: &'a Area<'b>,
    all: impl Fn() -> I,
) -> Result<(Map<'a, 'b>, Bounds)> {
    let xr = padded(extent(all().map(|p| p.0)).unwrap_or((0.0, 1.0)), 0.06);
    let yr = padded(extent(all().map(|p| p.1)).unwrap_or((0.0, 1.0)), 0.06);
    let (aw, ah) = area.dim_in_pixel();
    let px = (
        aw.saturating_sub(2 * MARGIN + Y_LABELS),
        ah.saturating_sub(2 * MARGIN + X_LABELS),
    );
    let (xr, yr) = equal_aspect(xr, yr, px);
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(draw_err)?;
    let (fx, fy) = (tick_fmt(xr.1 - xr.0), tick_fmt(yr.1 - yr.0));
    draw_mesh(&mut chart, &fx, &fy, Some("x (m)"), "y (m)")?;
    Ok((chart, (xr, yr)))
}

fn trajectories(root: &Area, d: &RunData) -> Result<()> {
    let area = titled(
        root,
        "Trajectories of the targets and the UAVs",
        &subtitle(d),
    )?;
    let targets = target_paths(d);
    let uavs: Vec<Vec<(f64, f64)>> = d
        .agents
        .iter()
        .map(|recs| {
            recs.iter()
                .map(|r| (r.position[0], r.position[1]))
                .collect()
        })
        .collect();
    let all = || {
        targets
            .iter()
            .flat_map(|(_, p)| p.iter())
            .chain(uavs.iter().flatten())
            .copied()
    };
    let (mut chart, (xr, yr)) = map_chart(&area, all)?;
    // Targets as in multi-trajectories.png: a pale band of the target's
    // colour underneath, and its dark centre line over the UAVs, which
    // fly on top of it.
    let centre = |j: usize| shade(target_color(j), 0.6).stroke_width(2);
    for (j, (id, path)) in targets.iter().enumerate() {
        let band = tint(target_color(j), 0.6).stroke_width(12);
        let line = centre(j);
        chart
            .draw_series(LineSeries::new(path.iter().copied(), band))
            .map_err(draw_err)?
            .label(format!("target {id} (truth)"))
            .legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (24, 0)], band)
                    + PathElement::new(vec![(0, 0), (24, 0)], line)
            });
    }
    for (i, path) in uavs.iter().enumerate() {
        let st = agent_color(i).stroke_width(2);
        chart
            .draw_series(LineSeries::new(path.iter().copied(), st))
            .map_err(draw_err)?
            .label(format!("UAV {i}"))
            .legend(swatch(st));
    }
    for (j, (_, path)) in targets.iter().enumerate() {
        chart
            .draw_series(LineSeries::new(path.iter().copied(), centre(j)))
            .map_err(draw_err)?;
    }
    // Starts hollow, ends filled, in each track's own colour.
    let ends = targets
        .iter()
        .enumerate()
        .map(|(j, (_, p))| (shade(target_color(j), 0.6), p))
        .chain(uavs.iter().enumerate().map(|(i, p)| (agent_color(i), p)));
    for (c, p) in ends {
        if let (Some(&a), Some(&b)) = (p.first(), p.last()) {
            chart
                .draw_series([
                    Circle::new(a, 7, c.stroke_width(2)),
                    Circle::new(b, 6, c.filled()),
                ])
                .map_err(draw_err)?;
        }
    }
    let black = BLACK.stroke_width(2);
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
        .map_err(draw_err)?
        .label("start (k = 0)")
        .legend(move |c| Circle::new((c.0 + 12, c.1), 6, black));
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
        .map_err(draw_err)?
        .label(format!(
            "end (k = {})",
            d.settings.launch.steps.saturating_sub(1)
        ))
        .legend(|c| Circle::new((c.0 + 12, c.1), 6, BLACK.filled()));
    draw_legend(&mut chart, free_corner(all(), xr, yr), 15)?;
    Ok(())
}

/// The width an active step is drawn with on a time axis of `t_end`
/// seconds over `px` pixels: its own, or 2 pixels where a step is less (in
/// a long run a step is a fraction of a pixel, and a link on for one step
/// would not show).
fn shown_width(dt: f64, t_end: f64, px: u32) -> f64 {
    dt.max(2.0 * t_end / f64::from(px.max(1)))
}

/// Whether undirected link (i, j) was active at each step, by step index.
/// An active link is in both ends' records; either end's word is taken, so
/// a lost agent's missing records do not hide its partner's.
fn link_status(d: &RunData, i: usize, j: usize) -> Vec<(u64, bool)> {
    let mut by_k = std::collections::BTreeMap::new();
    for r in &d.agents[i] {
        by_k.insert(r.k, r.links_active.contains(&(j as u32)));
    }
    for r in &d.agents[j] {
        let e = by_k.entry(r.k).or_insert(false);
        *e |= r.links_active.contains(&(i as u32));
    }
    by_k.into_iter().collect()
}

fn links(root: &Area, d: &RunData) -> Result<()> {
    let n = d.settings.n();
    let p = &d.settings.launch;
    let title = if p.mode == colro_core::config::Mode::Colro {
        format!(
            "Status of the UAV network links over time, p = {} (1 = active, 0 = inactive)",
            p.planner.p
        )
    } else {
        format!(
            "Status of the UAV network links over time, {} (1 = active, 0 = inactive)",
            p.mode.as_str()
        )
    };
    let area = titled(root, &title, &subtitle(d))?;
    let pairs: Vec<(usize, usize)> = (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .collect();
    let t_end = time(d, p.steps);
    let (_, ah) = area.dim_in_pixel();
    let x_area = 55u32;
    let row_h = (ah.saturating_sub(x_area + 10) / pairs.len() as u32).max(12);
    // Rows of equal plotting height; the last also holds the time axis.
    let mut breaks = Vec::new();
    for r in 1..pairs.len() {
        breaks.push((r as u32 * row_h) as i32);
    }
    let rows = area.split_by_breakpoints([] as [i32; 0], breaks);
    let tall = row_h >= 70;
    let left = 150u32;
    let right = 150u32;
    for (r, (&(i, j), row)) in pairs.iter().zip(rows.iter()).enumerate() {
        let last = r + 1 == pairs.len();
        let status = link_status(d, i, j);
        let mut chart = ChartBuilder::on(row)
            .margin_top(if tall { 8 } else { 2 })
            .margin_bottom(if tall { 8 } else { 2 })
            .margin_left(10)
            .margin_right(right)
            .x_label_area_size(if last { x_area } else { 0 })
            .y_label_area_size(left)
            .build_cartesian_2d(0.0..t_end, -0.2..1.2)
            .map_err(draw_err)?;
        let fx = tick_fmt(t_end);
        let mut mesh = chart.configure_mesh();
        mesh.x_label_formatter(&fx)
            .y_labels(if tall { 2 } else { 0 })
            .y_label_formatter(&|v: &f64| {
                if (v - 1.0).abs() < 1e-9 {
                    "1".into()
                } else if v.abs() < 1e-9 {
                    "0".into()
                } else {
                    String::new()
                }
            })
            .label_style(tick_font())
            .axis_desc_style(axis_font())
            .light_line_style(RGBColor(240, 240, 240))
            .bold_line_style(RGBColor(225, 225, 225));
        // Upper rows keep the time grid but not its numbers.
        let blank = |_: &f64| String::new();
        if last {
            mesh.x_desc("time (s)");
        } else {
            mesh.x_label_formatter(&blank);
        }
        mesh.draw().map_err(draw_err)?;
        // Shade the active stretches, then draw the 0/1 step line over them.
        let c = agent_color(0);
        let dt = p.dt;
        let wide = shown_width(dt, t_end, chart.plotting_area().dim_in_pixel().0);
        chart
            .draw_series(status.iter().filter(|(_, a)| *a).map(|&(k, _)| {
                let t = time(d, k);
                Rectangle::new([(t, 0.0), (t + wide, 1.0)], c.mix(0.25).filled())
            }))
            .map_err(draw_err)?;
        let mut line = Vec::with_capacity(status.len() * 2);
        for &(k, a) in &status {
            let v = if a { 1.0 } else { 0.0 };
            let t = time(d, k);
            line.push((t, v));
            line.push((t + dt, v));
        }
        chart
            .draw_series(LineSeries::new(line, c.stroke_width(2)))
            .map_err(draw_err)?;
        // Row label on the left, duty on the right, both horizontal so that
        // they stay readable however many rows there are.
        let (rw, rh) = row.dim_in_pixel();
        let mid = (rh as i32 - if last { x_area as i32 } else { 0 }) / 2;
        let lab = axis_font().pos(Pos::new(HPos::Left, VPos::Center));
        row.draw_text(&format!("link ({i},{j})"), &lab, (12, mid))
            .map_err(draw_err)?;
        let active = status.iter().filter(|(_, a)| *a).count();
        let duty = if status.is_empty() {
            0.0
        } else {
            100.0 * active as f64 / status.len() as f64
        };
        let note = note_font().pos(Pos::new(HPos::Left, VPos::Center));
        row.draw_text(
            &format!("{duty:.0}% active"),
            &note,
            (rw as i32 - right as i32 + 15, mid - 10),
        )
        .map_err(draw_err)?;
        row.draw_text(
            &format!("{active} of {} steps", status.len()),
            &note,
            (rw as i32 - right as i32 + 15, mid + 12),
        )
        .map_err(draw_err)?;
    }
    Ok(())
}

/// Normed error of agent `a`'s estimate of target `id` over time.
fn error_series(d: &RunData, a: usize, id: u32) -> Vec<(f64, f64)> {
    d.agents[a]
        .iter()
        .filter_map(|r| {
            let t = r.targets.iter().find(|t| t.id == id)?;
            let (_, e) = estimate_error(t, d.truth_of(r.k, id));
            Some((time(d, r.k), e?))
        })
        .collect()
}

/// Series with identical values (every centralized UAV holds the same
/// estimate) are drawn once, labelled with all their agents.
pub(super) fn dedup(series: Vec<(usize, Series)>) -> Vec<(Vec<usize>, Series)> {
    let mut out: Vec<(Vec<usize>, Series)> = Vec::new();
    for (i, s) in series {
        let same = out.iter_mut().find(|(_, o)| {
            o.len() == s.len()
                && o.iter()
                    .zip(&s)
                    .all(|(a, b)| a.0 == b.0 && (a.1 - b.1).abs() <= 1e-9 * a.1.abs().max(1.0))
        });
        match same {
            Some((ids, _)) => ids.push(i),
            None => out.push((vec![i], s)),
        }
    }
    out
}

pub(super) fn uav_names(ids: &[usize]) -> String {
    if ids.len() == 1 {
        format!("UAV {}", ids[0])
    } else {
        let list: Vec<String> = ids.iter().map(usize::to_string).collect();
        format!("UAVs {}", list.join(", "))
    }
}

fn error(root: &Area, d: &RunData, base: Option<&RunData>, id: u32) -> Result<()> {
    let title = match base {
        Some(b) => format!(
            "Normed location error of target {id}: {} vs {}",
            d.label(),
            b.label()
        ),
        None => format!("Normed location error of target {id} at each UAV"),
    };
    let per_uav = |r: &RunData| {
        dedup(
            (0..r.settings.n())
                .map(|a| (a, error_series(r, a, id)))
                .collect(),
        )
    };
    let t_end = time(d, d.settings.launch.steps)
        .max(base.map_or(0.0, |b| time(b, b.settings.launch.steps)));
    let lines = UavLines {
        title: &title,
        y_label: "normed position error |p̂ − p| (m)",
        ours: per_uav(d),
        theirs: base.map(per_uav).unwrap_or_default(),
        t_end,
    };
    lines.draw(root, d, base)
}

/// One value per UAV over time, the run's solid and a baseline's dashed:
/// the per-target error figures and the picture's GOSPA figure
/// (`gospa_fig`) draw the same way. Equal series come [`dedup`]ed.
pub(super) struct UavLines<'a> {
    pub title: &'a str,
    pub y_label: &'a str,
    pub ours: Vec<(Vec<usize>, Series)>,
    pub theirs: Vec<(Vec<usize>, Series)>,
    /// The time axis' end, s.
    pub t_end: f64,
}

impl UavLines<'_> {
    pub fn draw(&self, root: &Area, d: &RunData, base: Option<&RunData>) -> Result<()> {
        let area = titled(root, self.title, &subtitle_with(d, base))?;
        let pts = || {
            self.ours
                .iter()
                .chain(&self.theirs)
                .flat_map(|(_, s)| s.iter().copied())
        };
        let t_end = self.t_end;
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
        draw_mesh(&mut chart, &fx, &fy, Some("time (s)"), self.y_label)?;
        let with = if base.is_some() {
            format!(" — {}", d.label())
        } else {
            String::new()
        };
        for (ids, s) in &self.ours {
            let st = agent_color(ids[0]).stroke_width(2);
            chart
                .draw_series(LineSeries::new(s.iter().copied(), st))
                .map_err(draw_err)?
                .label(format!("{}{with}", uav_names(ids)))
                .legend(swatch(st));
        }
        if let Some(b) = base {
            for (ids, s) in &self.theirs {
                // One baseline line for all UAVs (centralized) is drawn in black.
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
        draw_legend(
            &mut chart,
            free_corner(pts(), (0.0, t_end), (0.0, y_max)),
            15,
        )?;
        Ok(())
    }
}

/// Swarm totals over time: cumulative measurement messages sent and battery
/// spent (sum over UAVs of E0 − energy left; an agent's last known value
/// carries over a step it has no record for).
fn cumulative(d: &RunData) -> (Series, Series) {
    let e0 = d.settings.launch.uav.battery;
    let last_k = d.agents.iter().flatten().map(|r| r.k).max();
    let Some(last_k) = last_k else {
        return (Vec::new(), Vec::new());
    };
    let mut idx = vec![0usize; d.agents.len()];
    let mut left = vec![e0; d.agents.len()];
    let mut sent_total = 0u64;
    let (mut msgs, mut energy) = (Vec::new(), Vec::new());
    for k in 0..=last_k {
        for (a, recs) in d.agents.iter().enumerate() {
            while let Some(r) = recs.get(idx[a]).filter(|r| r.k <= k) {
                sent_total += r.sent;
                left[a] = r.energy_left;
                idx[a] += 1;
            }
        }
        // Plotted at the end of step k, when its messages have gone out.
        let t = time(d, k + 1);
        msgs.push((t, sent_total as f64));
        energy.push((t, left.iter().map(|l| e0 - l).sum()));
    }
    let t0 = (0.0, 0.0);
    msgs.insert(0, t0);
    energy.insert(0, t0);
    (msgs, energy)
}

fn communication(root: &Area, d: &RunData, base: Option<&RunData>) -> Result<()> {
    let title = match base {
        Some(b) => format!("Communication cost: {} vs {}", d.label(), b.label()),
        None => "Communication cost over time (swarm total)".into(),
    };
    let area = titled(root, &title, &subtitle_with(d, base))?;
    let (m1, e1) = cumulative(d);
    let (m2, e2) = base.map(cumulative).unwrap_or_default();
    let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 / 2);
    let t_end = m1.iter().chain(&m2).map(|p| p.0).fold(time(d, 1), f64::max);
    let panels = [
        (
            &top,
            &m1,
            &m2,
            "messages sent (cumulative)",
            false,
            "messages",
        ),
        (
            &bottom,
            &e1,
            &e2,
            "energy used (link-cost units)",
            true,
            "units",
        ),
    ];
    for (panel, ours, theirs, ylabel, last, unit) in panels {
        let y_max = extent(ours.iter().chain(theirs.iter()).map(|p| p.1))
            .map_or(1.0, |(_, hi)| hi * 1.08)
            .max(1.0);
        let mut chart = ChartBuilder::on(panel)
            .margin(MARGIN)
            .margin_bottom(if last { MARGIN } else { 5 })
            .x_label_area_size(if last { X_LABELS } else { 30 })
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(0.0..t_end, 0.0..y_max)
            .map_err(draw_err)?;
        let (fx, fy) = (tick_fmt(t_end), tick_fmt(y_max));
        draw_mesh(&mut chart, &fx, &fy, last.then_some("time (s)"), ylabel)?;
        let fin = |s: &[(f64, f64)]| s.last().map_or(0.0, |p| p.1);
        // Counts print as integers, energies with the link cost's decimals.
        let total = |v: f64| {
            if v.fract() == 0.0 {
                format!("{v:.0}")
            } else {
                format!("{v:.2}")
            }
        };
        let st = agent_color(0).stroke_width(3);
        chart
            .draw_series(LineSeries::new(ours.iter().copied(), st))
            .map_err(draw_err)?
            .label(format!(
                "{}: {} {unit} in total",
                d.label(),
                total(fin(ours))
            ))
            .legend(swatch(st));
        if let Some(b) = base {
            let st = BLACK.stroke_width(3);
            chart
                .draw_series(DashedLineSeries::new(theirs.iter().copied(), 10, 6, st))
                .map_err(draw_err)?
                .label(format!(
                    "{}: {} {unit} in total",
                    b.label(),
                    total(fin(theirs))
                ))
                .legend(dashed_swatch!(st));
        }
        // The curves rise to the right: the upper left stays free.
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 12)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_link_on_for_one_step_is_drawn_at_least_two_pixels_wide() {
        // 150 steps of 1 s over 890 px: a step is 5.9 px, drawn as it is.
        assert_eq!(shown_width(1.0, 150.0, 890), 1.0);
        // 3000 steps over 890 px: a step is 0.34 px; drawn 2 px = 6000/890 s.
        assert!((shown_width(1.0, 3000.0, 890) - 6000.0 / 890.0).abs() < 1e-12);
    }

    use super::*;

    #[test]
    fn identical_series_are_drawn_once() {
        let a = vec![(0.0, 1.0), (1.0, 2.0)];
        let b = vec![(0.0, 1.5), (1.0, 2.0)];
        let out = dedup(vec![(0, a.clone()), (1, b), (2, a)]);
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].0, vec![0, 2]);
        assert_eq!(out[1].0, vec![1]);
    }

    #[test]
    fn legend_goes_where_the_data_is_not() {
        // Data along the diagonal from lower left to upper right.
        let diag = (0..100).map(|i| (i as f64, i as f64));
        let pos = free_corner(diag, (0.0, 100.0), (0.0, 100.0));
        assert!(matches!(
            pos,
            SeriesLabelPosition::UpperLeft | SeriesLabelPosition::LowerRight
        ));
        // Data across the top right: anywhere but the upper right.
        let high_right = (0..100).map(|i| (50.0 + i as f64 / 2.0, 90.0));
        assert!(!matches!(
            free_corner(high_right, (0.0, 100.0), (0.0, 100.0)),
            SeriesLabelPosition::UpperRight
        ));
    }
}

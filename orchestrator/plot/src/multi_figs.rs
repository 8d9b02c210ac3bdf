//! The figures of a run with several targets (paper III-B), drawn besides
//! the per-run figures of `run_figs`: the trajectories with each UAV's path
//! coloured by the targets it follows (Figs. 7, 8), per target the normed
//! error of every UAV's estimate, solid where the UAV followed that target
//! (Figs. 9–11), and the communication cost per step (Fig. 12).
//!
//! Convention: an agent record's `assignment.targets` is chosen at step k
//! and followed from k+1 on, so the stretch from step k to k+1 — the flight
//! to the next measurement and the estimate made there — is drawn in the
//! style of the assignment recorded at k.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Result;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::canvas::{
    Area, FAMILY, agent_color, dashed_swatch, draw_err, draw_legend, draw_mesh, extent, render,
    shade, swatch, target_color, tick_fmt, tint,
};
use super::run_figs::{
    MARGIN, X_LABELS, Y_LABELS, map_chart, subtitle, subtitle_with, target_paths, titled,
};
use super::text::layout;
use super::time_fig::log_ticks;
use colro_data::inspect::{RunData, estimate_error};

/// A run with several targets whose traces carry the assignment: the runs
/// these figures are for. Single-target runs get none of them.
pub fn applies(d: &RunData) -> bool {
    d.settings.m() > 1 && d.agents.iter().flatten().any(|r| r.assignment.is_some())
}

/// Draw the multi-target figures of `d` (with `base` where it applies) into
/// `out`; returns the files.
pub fn all(d: &RunData, base: Option<&RunData>, out: &Path) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    let p = out.join("multi-trajectories.png");
    render(&p, |root| trajectories(root, d))?;
    written.push(p);
    for id in d.target_ids() {
        let p = out.join(format!("multi-error-target-{id}.png"));
        render(&p, |root| error(root, d, base, id))?;
        written.push(p);
    }
    let p = out.join("multi-communication.png");
    render(&p, |root| communication(root, d, base))?;
    written.push(p);
    let p = out.join("gospa.png");
    super::gospa_fig::draw(&p, d, base)?;
    written.push(p);
    Ok(written)
}

fn time(d: &RunData, k: u64) -> f64 {
    k as f64 * d.settings.launch.dt
}

/// Split a sequence of `(point, key)` — the key of the stretch from that
/// point to the next — into maximal runs of equal key; consecutive runs
/// share their end point, so the path stays joined.
fn runs<P: Copy, K: PartialEq + Clone>(pts: &[(P, K)]) -> Vec<(K, Vec<P>)> {
    let mut out: Vec<(K, Vec<P>)> = Vec::new();
    for w in pts.windows(2) {
        let ((a, key), (b, _)) = (&w[0], &w[1]);
        match out.last_mut() {
            Some((k, run)) if k == key => run.push(*b),
            _ => out.push((key.clone(), vec![*a, *b])),
        }
    }
    out
}

/// Cut a path into pieces `len` long (in its own units), numbered 0, 1, …,
/// n−1, 0, … along it: the stripes of a path in n colours.
fn stripes(path: &[(f64, f64)], len: f64, n: usize) -> Vec<(usize, Vec<(f64, f64)>)> {
    let mut out = Vec::new();
    let (Some(&first), true) = (path.first(), len > 0.0 && n > 0) else {
        return out;
    };
    let mut colour = 0;
    let mut left = len;
    let mut cur = vec![first];
    for w in path.windows(2) {
        let (mut from, to) = (w[0], w[1]);
        let mut seg = (to.0 - from.0).hypot(to.1 - from.1);
        while seg > left {
            let f = left / seg;
            let p = (from.0 + (to.0 - from.0) * f, from.1 + (to.1 - from.1) * f);
            cur.push(p);
            out.push((colour, std::mem::replace(&mut cur, vec![p])));
            colour = (colour + 1) % n;
            seg -= left;
            from = p;
            left = len;
        }
        left -= seg;
        cur.push(to);
    }
    if cur.len() > 1 {
        out.push((colour, cur));
    }
    out
}

/// A pixel rectangle `[x0, x1) × [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Rect {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

impl Rect {
    fn around((x, y): (i32, i32), r: i32) -> Rect {
        Rect {
            x0: x - r,
            y0: y - r,
            x1: x + r,
            y1: y + r,
        }
    }
    fn overlaps(&self, o: &Rect, gap: i32) -> bool {
        self.x0 < o.x1 + gap && o.x0 < self.x1 + gap && self.y0 < o.y1 + gap && o.y0 < self.y1 + gap
    }
    fn inside(&self, o: &Rect) -> bool {
        self.x0 >= o.x0 && self.x1 <= o.x1 && self.y0 >= o.y0 && self.y1 <= o.y1
    }
    /// The point of the rectangle nearest to `p` (a leader line's end).
    fn nearest(&self, (x, y): (i32, i32)) -> (i32, i32) {
        (x.clamp(self.x0, self.x1), y.clamp(self.y0, self.y1))
    }
}

/// Labels at points of a map, each placed in the nearest free spot around
/// its point: not over another label, a marker or the legend, and inside
/// the plotting area. A label pushed away from its point gets a leader line.
struct Placer {
    bounds: Rect,
    /// Markers and the legend: no label on them.
    taken: Vec<Rect>,
    /// The labels placed so far: no label and no leader line across them.
    labels: Vec<Rect>,
}

impl Placer {
    /// Where a `w`×`h` box goes for a point at `p`: the box and whether it
    /// is far enough from `p` to need a leader line. Tries rings of growing
    /// distance, eight directions each.
    fn place(&mut self, p: (i32, i32), w: i32, h: i32) -> (Rect, bool) {
        let boxes = |r: i32| {
            let (x, y) = p;
            [
                (x + r, y - h / 2),     // right
                (x - r - w, y - h / 2), // left
                (x - w / 2, y - r - h), // above
                (x - w / 2, y + r),     // below
                (x + r, y - r - h),     // upper right
                (x - r - w, y - r - h), // upper left
                (x + r, y + r),         // lower right
                (x - r - w, y + r),     // lower left
            ]
            .map(|(x0, y0)| Rect {
                x0,
                y0,
                x1: x0 + w,
                y1: y0 + h,
            })
        };
        // Best: a free spot whose leader line crosses no label; then a free
        // spot; then the nearest spot inside at all.
        let (mut crossing, mut inside) = (None, None);
        for r in [10, 26, 44, 64, 88, 116, 150] {
            for b in boxes(r) {
                if !b.inside(&self.bounds) {
                    continue;
                }
                let lead = r > 10;
                inside.get_or_insert((b, lead));
                let free = self
                    .taken
                    .iter()
                    .chain(&self.labels)
                    .all(|t| !t.overlaps(&b, 2));
                if !free {
                    continue;
                }
                if lead && self.crosses_a_label(p, b.nearest(p)) {
                    crossing.get_or_insert((b, lead));
                    continue;
                }
                self.labels.push(b);
                return (b, lead);
            }
        }
        let (b, lead) = crossing.or(inside).unwrap_or((boxes(10)[0], false));
        self.labels.push(b);
        (b, lead)
    }

    /// Whether the segment from `a` to `b` passes through a placed label.
    fn crosses_a_label(&self, a: (i32, i32), b: (i32, i32)) -> bool {
        let n = (b.0 - a.0).abs().max((b.1 - a.1).abs()).max(1);
        (0..=n).any(|i| {
            let x = a.0 + (b.0 - a.0) * i / n;
            let y = a.1 + (b.1 - a.1) * i / n;
            self.labels
                .iter()
                .any(|l| x >= l.x0 && x <= l.x1 && y >= l.y0 && y <= l.y1)
        })
    }
}

/// Draw `text` in `colour` on a white box at the free spot nearest `p`
/// (pixels of `root`).
fn label(
    root: &Area,
    placer: &mut Placer,
    p: (i32, i32),
    text: &str,
    colour: RGBColor,
) -> Result<()> {
    const SIZE: u32 = 17;
    let (w, _) = layout(text, SIZE as f32);
    let (pad_x, pad_y) = (5, 3);
    // The glyphs fill 0.8 of the size from the anchor down (text.rs).
    let (bw, bh) = (
        w.ceil() as i32 + 2 * pad_x,
        (0.8 * SIZE as f32).ceil() as i32 + 2 * pad_y,
    );
    let (b, lead) = placer.place(p, bw, bh);
    if lead {
        let q = b.nearest(p);
        root.draw(&PathElement::new(
            vec![p, q],
            colour.mix(0.8).stroke_width(1),
        ))
        .map_err(draw_err)?;
    }
    root.draw(&Rectangle::new(
        [(b.x0, b.y0), (b.x1, b.y1)],
        WHITE.mix(0.88).filled(),
    ))
    .map_err(draw_err)?;
    root.draw(&Rectangle::new(
        [(b.x0, b.y0), (b.x1, b.y1)],
        colour.mix(0.7).stroke_width(1),
    ))
    .map_err(draw_err)?;
    let style = TextStyle::from((FAMILY, SIZE).into_font())
        .color(&colour)
        .pos(Pos::new(HPos::Left, VPos::Top));
    root.draw_text(text, &style, (b.x0 + pad_x, b.y0 + pad_y))
        .map_err(draw_err)?;
    Ok(())
}

/// A UAV's position at a step and the targets it follows from there on.
type Waypoint = ((f64, f64), Vec<u32>);

/// Figs. 7 and 8: every target's true path as a wide band in its colour,
/// every UAV's path in the colour of the target it follows — striped in
/// the colours of a cluster of several targets — and labels at the ends.
fn trajectories(root: &Area, d: &RunData) -> Result<()> {
    let area = titled(
        root,
        "Trajectories: each UAV coloured by the target(s) it follows",
        &subtitle(d),
    )?;
    let targets = target_paths(d);
    let index: BTreeMap<u32, usize> = targets.iter().enumerate().map(|(j, t)| (t.0, j)).collect();
    // Each UAV's positions, with the targets followed from there on (none
    // where a record has no assignment).
    let uavs: Vec<Vec<Waypoint>> = d
        .agents
        .iter()
        .map(|recs| {
            recs.iter()
                .map(|r| {
                    let t = r
                        .assignment
                        .as_ref()
                        .map_or_else(Vec::new, |x| x.targets.clone());
                    ((r.position[0], r.position[1]), t)
                })
                .collect()
        })
        .collect();
    let all = || {
        targets
            .iter()
            .flat_map(|(_, p)| p.iter().copied())
            .chain(uavs.iter().flatten().map(|(p, _)| *p))
    };
    let (mut chart, (xr, _)) = map_chart(&area, all)?;
    // Metres per pixel (the same on both axes).
    let (pw, _) = chart.plotting_area().dim_in_pixel();
    let m_per_px = (xr.1 - xr.0) / f64::from(pw.max(1));

    // The legend's lines, to know its size before plotters draws it.
    let mut legend: Vec<String> = Vec::new();
    // Targets first, underneath: a pale band with a dark centre line.
    for (j, (id, path)) in targets.iter().enumerate() {
        let c = target_color(j);
        let band = tint(c, 0.6).stroke_width(12);
        let centre = shade(c, 0.6).stroke_width(1);
        chart
            .draw_series(LineSeries::new(path.iter().copied(), band))
            .map_err(draw_err)?
            .label(push(
                &mut legend,
                format!("target {id}: truth, and UAVs following it"),
            ))
            .legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (24, 0)], band)
                    + PathElement::new(vec![(0, 0), (24, 0)], c.stroke_width(3))
            });
        chart
            .draw_series(LineSeries::new(path.iter().copied(), centre))
            .map_err(draw_err)?;
    }
    // UAVs: one run per followed set; a single target in its colour, a
    // cluster of several in stripes of theirs, nothing known in grey.
    let stripe = 10.0 * m_per_px;
    let grey = RGBColor(150, 150, 150);
    let mut several = false;
    for path in &uavs {
        for (set, pts) in runs(path) {
            let colours: Vec<RGBColor> = set
                .iter()
                .filter_map(|id| index.get(id).map(|&j| target_color(j)))
                .collect();
            match colours.len() {
                0 => {
                    chart
                        .draw_series(LineSeries::new(pts, grey.stroke_width(3)))
                        .map_err(draw_err)?;
                }
                1 => {
                    chart
                        .draw_series(LineSeries::new(pts, colours[0].stroke_width(3)))
                        .map_err(draw_err)?;
                }
                n => {
                    several = true;
                    for (c, piece) in stripes(&pts, stripe, n) {
                        chart
                            .draw_series(LineSeries::new(piece, colours[c].stroke_width(3)))
                            .map_err(draw_err)?;
                    }
                }
            }
        }
    }
    if several {
        let (c0, c1) = (target_color(0), target_color(1));
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(draw_err)?
            .label(push(
                &mut legend,
                "following a cluster: stripes of its targets' colours".into(),
            ))
            .legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (8, 0)], c0.stroke_width(3))
                    + PathElement::new(vec![(8, 0), (16, 0)], c1.stroke_width(3))
                    + PathElement::new(vec![(16, 0), (24, 0)], c0.stroke_width(3))
            });
    }
    // Starts hollow, ends filled: targets in their dark shade, UAVs grey.
    let uav_mark = RGBColor(60, 60, 60);
    let mut marks = Vec::new();
    for (j, (_, p)) in targets.iter().enumerate() {
        marks.push((
            shade(target_color(j), 0.6),
            p.first().copied(),
            p.last().copied(),
            8,
        ));
    }
    for path in &uavs {
        marks.push((
            uav_mark,
            path.first().map(|x| x.0),
            path.last().map(|x| x.0),
            5,
        ));
    }
    for &(c, a, b, r) in &marks {
        if let (Some(a), Some(b)) = (a, b) {
            chart
                .draw_series([
                    Circle::new(a, r, c.stroke_width(2)),
                    Circle::new(b, r - 1, c.filled()),
                ])
                .map_err(draw_err)?;
        }
    }
    let black = BLACK.stroke_width(2);
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
        .map_err(draw_err)?
        .label(push(
            &mut legend,
            "start (k = 0): targets large, UAVs small".into(),
        ))
        .legend(move |c| Circle::new((c.0 + 12, c.1), 6, black));
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
        .map_err(draw_err)?
        .label(push(
            &mut legend,
            format!("end (k = {})", d.settings.launch.steps.saturating_sub(1)),
        ))
        .legend(|c| Circle::new((c.0 + 12, c.1), 6, BLACK.filled()));
    // The legend goes in the corner where its box covers the fewest points
    // of the paths; the labels keep off it, the markers and each other.
    let (xs, ys) = chart.plotting_area().get_pixel_range();
    let bounds = Rect {
        x0: xs.start,
        y0: ys.start,
        x1: xs.end,
        y1: ys.end,
    };
    let pixels: Vec<(i32, i32)> = all().map(|p| chart.backend_coord(&p)).collect();
    let corner = emptiest_corner(&bounds, &legend, &pixels);
    let mut taken: Vec<Rect> = marks
        .iter()
        .flat_map(|&(_, a, b, r)| [a, b].into_iter().flatten().map(move |p| (p, r)))
        .map(|(p, r)| Rect::around(chart.backend_coord(&p), r + 1))
        .collect();
    taken.push(legend_box(&bounds, &corner, &legend));
    let mut placer = Placer {
        bounds,
        taken,
        labels: Vec::new(),
    };
    for (j, (id, p)) in targets.iter().enumerate() {
        let c = shade(target_color(j), 0.6);
        if let Some(&e) = p.last() {
            label(
                root,
                &mut placer,
                chart.backend_coord(&e),
                &format!("target {id} end"),
                c,
            )?;
        }
    }
    for (j, (id, p)) in targets.iter().enumerate() {
        let c = shade(target_color(j), 0.6);
        if let Some(&s) = p.first() {
            label(
                root,
                &mut placer,
                chart.backend_coord(&s),
                &format!("target {id} start"),
                c,
            )?;
        }
    }
    for (i, path) in uavs.iter().enumerate() {
        if let Some((e, _)) = path.last() {
            label(
                root,
                &mut placer,
                chart.backend_coord(e),
                &format!("UAV {i}"),
                uav_mark,
            )?;
        }
    }
    draw_legend(&mut chart, corner, 15)?;
    Ok(())
}

/// The corner whose legend box holds the fewest of `pixels` (ties to the
/// upper right, then upper left, lower right, lower left).
fn emptiest_corner(bounds: &Rect, legend: &[String], pixels: &[(i32, i32)]) -> SeriesLabelPosition {
    let corners = [
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::LowerRight,
        SeriesLabelPosition::LowerLeft,
    ];
    let covered = |c: &SeriesLabelPosition| {
        let b = legend_box(bounds, c, legend);
        pixels
            .iter()
            .filter(|&&(x, y)| x >= b.x0 && x < b.x1 && y >= b.y0 && y < b.y1)
            .count()
    };
    corners
        .into_iter()
        .min_by_key(covered)
        .unwrap_or(SeriesLabelPosition::UpperRight)
}

/// `text`, kept in `lines` too (a legend's lines, to size it).
fn push(lines: &mut Vec<String>, text: String) -> String {
    lines.push(text.clone());
    text
}

/// Where `draw_legend` puts a legend of `lines` in `corner` (plotters
/// 0.3.7: 5 px from the corner; the widest line plus the 30 px swatch area
/// and the 15 px margin on both sides across; 22.5 px a line plus the
/// margins down, measured on the figures): kept free of labels.
fn legend_box(bounds: &Rect, corner: &SeriesLabelPosition, lines: &[String]) -> Rect {
    let widest = lines
        .iter()
        .map(|l| layout(l, 18.0).0)
        .fold(0.0f32, f32::max);
    let w = widest.ceil() as i32 + 30 + 2 * 15 + 2;
    let h = (lines.len() as f32 * 22.5).ceil() as i32 + 24;
    let m = 5;
    let (x0, y0) = match corner {
        SeriesLabelPosition::UpperLeft => (bounds.x0 + m, bounds.y0 + m),
        SeriesLabelPosition::UpperRight => (bounds.x1 - m - w, bounds.y0 + m),
        SeriesLabelPosition::LowerLeft => (bounds.x0 + m, bounds.y1 - m - h),
        _ => (bounds.x1 - m - w, bounds.y1 - m - h),
    };
    Rect {
        x0,
        y0,
        x1: x0 + w,
        y1: y0 + h,
    }
}

/// Agent `a`'s normed error of target `id` at each of its records, with
/// whether it followed `id` from that step on.
fn error_points(d: &RunData, a: usize, id: u32) -> Vec<(u64, Option<f64>, bool)> {
    d.agents[a]
        .iter()
        .map(|r| {
            let e = r
                .targets
                .iter()
                .find(|t| t.id == id)
                .and_then(|t| estimate_error(t, d.truth_of(r.k, id)).1);
            let follows = r
                .assignment
                .as_ref()
                .is_some_and(|x| x.targets.contains(&id));
            (r.k, e, follows)
        })
        .collect()
}

/// The mean over `b`'s UAVs of their error of target `id`, per step.
fn mean_over_uavs(b: &RunData, id: u32) -> Vec<(u64, f64)> {
    let mut by_k: BTreeMap<u64, (f64, usize)> = BTreeMap::new();
    for a in 0..b.agents.len() {
        for (k, e, _) in error_points(b, a, id) {
            if let Some(e) = e {
                let s = by_k.entry(k).or_insert((0.0, 0));
                s.0 += e;
                s.1 += 1;
            }
        }
    }
    by_k.into_iter()
        .map(|(k, (s, n))| (k, s / n as f64))
        .collect()
}

/// Figs. 9–11: target `id`'s normed error at every UAV over time, solid
/// where the UAV followed the target, thin and dashed where it did not;
/// `base`'s mean over its UAVs as the reference.
fn error(root: &Area, d: &RunData, base: Option<&RunData>, id: u32) -> Result<()> {
    let title = match base {
        Some(b) => format!(
            "Normed location error of target {id}: {} vs {}",
            d.label(),
            b.label()
        ),
        None => format!("Normed location error of target {id}, by assignment"),
    };
    let area = titled(root, &title, &subtitle_with(d, base))?;
    let uavs: Vec<Vec<(u64, Option<f64>, bool)>> = (0..d.agents.len())
        .map(|a| error_points(d, a, id))
        .collect();
    let reference = base.map(|b| mean_over_uavs(b, id)).unwrap_or_default();
    let values = || {
        uavs.iter()
            .flatten()
            .filter_map(|p| p.1)
            .chain(reference.iter().map(|p| p.1))
            .filter(|e| *e > 0.0)
    };
    let t_end = time(d, d.settings.launch.steps)
        .max(base.map_or(0.0, |b| time(b, b.settings.launch.steps)));
    let (lo, hi) = extent(values()).unwrap_or((0.1, 1.0));
    let lo = (lo.max(1e-3) * 0.8).min(hi * 0.5);
    let hi = hi * 1.25;
    // Ticks and grid lines over the data only, not the legend's room.
    let ticks = log_ticks((lo, hi));
    // The legend sits above the curves: room for its rows at the top.
    let rows = uavs.len() + 2 + usize::from(base.is_some());
    let (_, ah) = area.dim_in_pixel();
    let plot_h = f64::from(ah.saturating_sub(2 * MARGIN + X_LABELS).max(1));
    let free = ((rows as f64 * 24.0 + 40.0) / plot_h).min(0.6);
    let hi = 10f64.powf(lo.log10() + (hi.log10() - lo.log10()) / (1.0 - free));
    let mut chart = ChartBuilder::on(&area)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(0.0..t_end, (lo..hi).log_scale().with_key_points(ticks))
        .map_err(draw_err)?;
    let fx = tick_fmt(t_end);
    draw_mesh(
        &mut chart,
        &fx,
        &|v| tick_fmt(*v)(v),
        Some("time (s)"),
        "normed position error |p̂ − p| (m, log)",
    )?;
    // Each UAV's stretches: (time, error) points with the style of the
    // stretch to the next; a step without an estimate breaks the line.
    let mut solid = Vec::new();
    let mut thin = Vec::new();
    for (a, pts) in uavs.iter().enumerate() {
        let mut piece: Vec<((f64, f64), bool)> = Vec::new();
        let mut flush = |piece: &mut Vec<((f64, f64), bool)>| {
            for (follows, line) in runs(piece) {
                if follows {
                    solid.push((a, line));
                } else {
                    thin.push((a, line));
                }
            }
            piece.clear();
        };
        for &(k, e, follows) in pts {
            match e.filter(|e| *e > 0.0) {
                Some(e) => piece.push(((time(d, k), e.max(lo)), follows)),
                None => flush(&mut piece),
            }
        }
        flush(&mut piece);
    }
    for (a, line) in &thin {
        chart
            .draw_series(DashedLineSeries::new(
                line.iter().copied(),
                6,
                4,
                agent_color(*a).stroke_width(1),
            ))
            .map_err(draw_err)?;
    }
    for (a, line) in &solid {
        chart
            .draw_series(LineSeries::new(
                line.iter().copied(),
                agent_color(*a).stroke_width(3),
            ))
            .map_err(draw_err)?;
    }
    if let Some(b) = base {
        let st = BLACK.stroke_width(2);
        let pts: Vec<(f64, f64)> = reference
            .iter()
            .filter(|p| p.1 > 0.0)
            .map(|&(k, e)| (time(b, k), e.max(lo)))
            .collect();
        let r = colro_data::stats::rmse(reference.iter().map(|p| p.1)).unwrap_or(f64::NAN);
        chart
            .draw_series(LineSeries::new(pts, st))
            .map_err(draw_err)?
            .label(format!("{}: mean over its UAVs (RMSE {r:.1} m)", b.label()))
            .legend(swatch(st));
    }
    // One legend entry per UAV: how long it followed the target, and its
    // RMSE over the run; then what the two line styles mean.
    for (a, pts) in uavs.iter().enumerate() {
        let st = agent_color(a).stroke_width(3);
        let follows = pts.iter().filter(|p| p.2).count();
        let r = colro_data::stats::rmse(pts.iter().filter_map(|p| p.1))
            .map_or("no estimate".to_string(), |r| format!("RMSE {r:.1} m"));
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(draw_err)?
            .label(format!(
                "UAV {a}: follows it {follows} of {} steps, {r}",
                pts.len()
            ))
            .legend(swatch(st));
    }
    let grey = RGBColor(90, 90, 90);
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
        .map_err(draw_err)?
        .label("solid: the UAV follows this target")
        .legend(swatch(grey.stroke_width(3)));
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
        .map_err(draw_err)?
        .label("thin, dashed: it follows another")
        .legend(dashed_swatch!(grey.stroke_width(1)));
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 12)?;
    Ok(())
}

/// The communication cost of each step, summed over the UAVs: summary.json's
/// `communication_cost_by_step`, or (a summary from before it, or none)
/// the battery each UAV's `energy_left` lost at each step — the price of
/// its messages under either link-cost model.
fn cost_by_step(d: &RunData) -> Vec<f64> {
    let from_summary = std::fs::read_to_string(d.dir.join("summary.json"))
        .ok()
        .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
        .and_then(|v| {
            v.get("communication_cost_by_step")?
                .as_array()?
                .iter()
                .map(serde_json::Value::as_f64)
                .collect::<Option<Vec<f64>>>()
        })
        .filter(|v| !v.is_empty());
    if let Some(v) = from_summary {
        return v;
    }
    let mut by = vec![0.0; d.settings.launch.steps as usize];
    for recs in &d.agents {
        let mut before = d.settings.launch.uav.battery;
        for r in recs {
            if let Some(b) = by.get_mut(r.k as usize) {
                *b += before - r.energy_left;
            }
            before = r.energy_left;
        }
    }
    by
}

/// Fig. 12: the swarm's communication cost per step (top) and summed up to
/// each step (bottom), the run against `base`.
fn communication(root: &Area, d: &RunData, base: Option<&RunData>) -> Result<()> {
    let title = match base {
        Some(b) => format!(
            "Communication cost per step: {} vs {}",
            d.label(),
            b.label()
        ),
        None => "Communication cost per step (swarm total)".into(),
    };
    let area = titled(root, &title, &subtitle_with(d, base))?;
    let ours = cost_by_step(d);
    let theirs = base.map(cost_by_step).unwrap_or_default();
    // Step k's cost is drawn over [k, k+1) (its messages go out during it).
    let steps = |d: &RunData, c: &[f64]| -> Vec<(f64, f64)> {
        c.iter()
            .enumerate()
            .flat_map(|(k, &v)| [(time(d, k as u64), v), (time(d, k as u64 + 1), v)])
            .collect()
    };
    let cumulative = |d: &RunData, c: &[f64]| -> Vec<(f64, f64)> {
        let mut s = 0.0;
        std::iter::once((0.0, 0.0))
            .chain(c.iter().enumerate().map(|(k, &v)| {
                s += v;
                (time(d, k as u64 + 1), s)
            }))
            .collect()
    };
    let (s1, c1) = (steps(d, &ours), cumulative(d, &ours));
    let (s2, c2) = match base {
        Some(b) => (steps(b, &theirs), cumulative(b, &theirs)),
        None => (Vec::new(), Vec::new()),
    };
    let total = |c: &[f64]| c.iter().sum::<f64>();
    let (t1, t2) = (total(&ours), total(&theirs));
    let units = |v: f64| {
        if v.fract() == 0.0 {
            format!("{v:.0}")
        } else {
            format!("{v:.2}")
        }
    };
    let t_end = s1.iter().chain(&s2).map(|p| p.0).fold(time(d, 1), f64::max);
    let (_, h) = area.dim_in_pixel();
    let (top, bottom) = area.split_vertically(h / 2);
    let ours_c = agent_color(0);

    // Per step. Headroom above the curves for the legend.
    let y_max = extent(s1.iter().chain(&s2).map(|p| p.1))
        .map_or(1.0, |(_, hi)| hi * 1.45)
        .max(1.0);
    let mut chart = ChartBuilder::on(&top)
        .margin(MARGIN)
        .margin_bottom(5)
        .x_label_area_size(30)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(0.0..t_end, 0.0..y_max)
        .map_err(draw_err)?;
    let (fx, fy) = (tick_fmt(t_end), tick_fmt(y_max));
    draw_mesh(&mut chart, &fx, &fy, None, "cost per step (units)")?;
    if !s1.is_empty() {
        let mut fill = s1.clone();
        fill.push((s1[s1.len() - 1].0, 0.0));
        fill.push((s1[0].0, 0.0));
        chart
            .draw_series([Polygon::new(fill, tint(ours_c, 0.7).filled())])
            .map_err(draw_err)?;
    }
    let st = ours_c.stroke_width(2);
    chart
        .draw_series(LineSeries::new(s1.iter().copied(), st))
        .map_err(draw_err)?
        .label(format!("{}: cost of each step", d.label()))
        .legend(swatch(st));
    if let Some(b) = base {
        let st = BLACK.stroke_width(2);
        chart
            .draw_series(DashedLineSeries::new(s2.iter().copied(), 10, 6, st))
            .map_err(draw_err)?
            .label(format!("{} (dashed)", b.label()))
            .legend(dashed_swatch!(st));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 12)?;

    // Summed up to each step, with the totals.
    let y_max = extent(c1.iter().chain(&c2).map(|p| p.1))
        .map_or(1.0, |(_, hi)| hi * 1.08)
        .max(1.0);
    let mut chart = ChartBuilder::on(&bottom)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(0.0..t_end, 0.0..y_max)
        .map_err(draw_err)?;
    let fy = tick_fmt(y_max);
    draw_mesh(
        &mut chart,
        &fx,
        &fy,
        Some("time (s)"),
        "cumulative cost (units)",
    )?;
    let share = match base {
        Some(b) if t2 > 0.0 => format!(" ({:.0} % of {})", 100.0 * t1 / t2, b.label()),
        _ => String::new(),
    };
    let st = ours_c.stroke_width(3);
    chart
        .draw_series(LineSeries::new(c1.iter().copied(), st))
        .map_err(draw_err)?
        .label(format!(
            "{}: {} units in total{share}",
            d.label(),
            units(t1)
        ))
        .legend(swatch(st));
    if let Some(b) = base {
        let st = BLACK.stroke_width(3);
        chart
            .draw_series(DashedLineSeries::new(c2.iter().copied(), 10, 6, st))
            .map_err(draw_err)?
            .label(format!("{}: {} units in total", b.label(), units(t2)))
            .legend(dashed_swatch!(st));
    }
    // The curves rise to the right: the upper left stays free.
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 12)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_split_where_the_key_changes_and_share_their_ends() {
        let pts = [(0, 'a'), (1, 'a'), (2, 'b'), (3, 'a'), (4, 'a')];
        let r = runs(&pts);
        assert_eq!(
            r,
            vec![('a', vec![0, 1, 2]), ('b', vec![2, 3]), ('a', vec![3, 4])]
        );
        assert!(runs(&[(0, 'a')]).is_empty());
    }

    #[test]
    fn stripes_cut_a_path_into_equal_pieces_in_turn() {
        let path = [(0.0, 0.0), (10.0, 0.0), (10.0, 5.0)];
        let s = stripes(&path, 4.0, 2);
        // 15 long: pieces of 4, 4, 4 and 3, colours 0, 1, 0, 1.
        assert_eq!(s.len(), 4);
        assert_eq!(s.iter().map(|p| p.0).collect::<Vec<_>>(), vec![0, 1, 0, 1]);
        let len = |p: &[(f64, f64)]| {
            p.windows(2)
                .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
                .sum::<f64>()
        };
        for (i, (_, p)) in s.iter().enumerate() {
            let want = if i < 3 { 4.0 } else { 3.0 };
            assert!((len(p) - want).abs() < 1e-9, "piece {i}: {}", len(p));
        }
        // The corner at (10, 0) is inside the third piece.
        assert!(s[2].1.contains(&(10.0, 0.0)));
    }

    #[test]
    fn labels_avoid_each_other_and_stay_inside() {
        let bounds = Rect {
            x0: 0,
            y0: 0,
            x1: 400,
            y1: 300,
        };
        let mut p = Placer {
            bounds,
            taken: vec![Rect::around((200, 150), 8)],
            labels: Vec::new(),
        };
        let boxes: Vec<Rect> = (0..6).map(|_| p.place((200, 150), 80, 20).0).collect();
        for (i, a) in boxes.iter().enumerate() {
            assert!(a.inside(&bounds));
            assert!(!a.overlaps(&Rect::around((200, 150), 8), 0), "{a:?}");
            for b in &boxes[i + 1..] {
                assert!(!a.overlaps(b, 0), "{a:?} {b:?}");
            }
        }
        // Near an edge the box goes the other way.
        let mut p = Placer {
            bounds,
            taken: Vec::new(),
            labels: Vec::new(),
        };
        let (b, _) = p.place((395, 10), 80, 20);
        assert!(b.inside(&bounds) && b.x1 <= 395);
        // A leader line does not cross another label: with everything
        // within 50 px of the point taken, the first free spot (right, 64 px
        // out) would draw its line through a narrow label; the next (left)
        // does not.
        let mut p = Placer {
            bounds,
            taken: vec![Rect::around((200, 150), 50)],
            labels: vec![Rect {
                x0: 252,
                y0: 100,
                x1: 262,
                y1: 200,
            }],
        };
        let (b, lead) = p.place((200, 150), 60, 16);
        assert!(lead && b.x1 <= 200, "{b:?}");
        p.labels.pop();
        assert!(!p.crosses_a_label((200, 150), b.nearest((200, 150))));
        assert!(p.crosses_a_label((200, 150), (264, 150)));
    }
}

//! A run with unknown association: what each UAV's tracker was given and
//! what it made of it (`detections.png`). One map per UAV, all on the same
//! area and scale, over the targets' true paths: its own detections, those
//! its peers shared, those its tracker took for clutter (JPDA; GNN takes
//! none for clutter), and each confirmed track's positions as a line.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use colro_core::config::Association;
use colro_core::trace::AgentRecord;
use colro_core::tracker::Status;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::canvas::{
    Area, FAMILY, agent_color, draw_err, equal_aspect, extent, legend_font, padded, render, shade,
    target_color, tick_fmt, tint,
};
use super::run_figs::{target_paths, titled};
use super::text::layout;
use colro_data::inspect::RunData;

/// (x, y) positions, m.
type Points = Vec<(f64, f64)>;

/// The runs `detections.png` is drawn for: unknown association, where the
/// trace records every detection and track.
pub fn applies(d: &RunData) -> bool {
    d.settings.launch.sensor.association == Association::Unknown
}

/// One agent's detections over the run, by kind, and its confirmed tracks.
#[derive(Debug, Default, PartialEq)]
pub(super) struct Detections {
    /// Its own (`sender` is the agent), not taken for clutter.
    pub own: Points,
    /// Its peers', not taken for clutter.
    pub shared: Points,
    /// Own or shared, taken for clutter (`clutter` in the trace).
    pub clutter: Points,
    /// Each track's positions at the steps it was confirmed, by local id
    /// (ascending).
    pub tracks: Vec<(u32, Points)>,
}

/// [`Detections`] of agent `id` from its records.
pub(super) fn detections(id: u32, recs: &[AgentRecord]) -> Detections {
    let mut d = Detections::default();
    let mut tracks: BTreeMap<u32, Points> = BTreeMap::new();
    for r in recs {
        for f in &r.fused {
            let p = (f.z[0], f.z[1]);
            match (f.clutter, f.sender == id) {
                (true, _) => d.clutter.push(p),
                (false, true) => d.own.push(p),
                (false, false) => d.shared.push(p),
            }
        }
        for t in r.tracks.iter().filter(|t| t.status == Status::Confirmed) {
            if let [x, y, ..] = t.mean[..] {
                tracks.entry(t.id).or_default().push((x, y));
            }
        }
    }
    d.tracks = tracks.into_iter().collect();
    d
}

/// Columns and rows for `cells` panels in a `w`×`h` px area: the grid
/// whose cells hold the largest square (a map of equal scale), of the
/// fewest cells on a tie.
fn grid(cells: usize, (w, h): (u32, u32)) -> (usize, usize) {
    let cells = cells.max(1);
    (1..=cells)
        .map(|cols| (cols, cells.div_ceil(cols)))
        .max_by(|a, b| {
            let side = |&(c, r): &(usize, usize)| (w as f64 / c as f64).min(h as f64 / r as f64);
            side(a)
                .total_cmp(&side(b))
                .then((b.0 * b.1).cmp(&(a.0 * a.1)))
        })
        .unwrap_or((1, 1))
}

const OWN: RGBColor = RGBColor(150, 150, 150);
const SHARED: RGBColor = RGBColor(70, 70, 70);
const CLUTTER: RGBColor = BLACK;

/// A track's colour, by its rank among the agent's: the ten-colour cycle
/// past the first three targets' colours (a track's colour must not
/// suggest the target it is of) and its grey (the own detections').
fn track_color(rank: usize) -> RGBColor {
    const OF: [usize; 6] = [3, 4, 5, 6, 8, 9];
    agent_color(OF[rank % OF.len()])
}

/// `detections.png`: one panel per agent, and one with the legend.
pub fn draw(path: &Path, d: &RunData) -> Result<()> {
    let per: Vec<Detections> = d
        .agents
        .iter()
        .enumerate()
        .map(|(i, recs)| detections(i as u32, recs))
        .collect();
    let targets = target_paths(d);
    // One area for every panel: the truth, every detection and track.
    let all = || {
        targets
            .iter()
            .flat_map(|(_, p)| p.iter().copied())
            .chain(per.iter().flat_map(|a| {
                a.own
                    .iter()
                    .chain(&a.shared)
                    .chain(&a.clutter)
                    .chain(a.tracks.iter().flat_map(|t| &t.1))
                    .copied()
            }))
    };
    let xr = padded(extent(all().map(|p| p.0)).unwrap_or((0.0, 1.0)), 0.04);
    let yr = padded(extent(all().map(|p| p.1)).unwrap_or((0.0, 1.0)), 0.04);
    render(path, |root| {
        let area = titled(
            root,
            "What each UAV's tracker was given, and the tracks it confirmed",
            &super::run_figs::subtitle(d),
        )?;
        let (cols, rows) = grid(per.len() + 1, area.dim_in_pixel());
        let cells = area.split_evenly((rows, cols));
        for (i, (a, cell)) in per.iter().zip(&cells).enumerate() {
            panel(cell, i, a, &targets, (xr, yr))?;
        }
        if let Some(cell) = cells.get(per.len()) {
            legend(cell, &targets)?;
        }
        Ok(())
    })
}

/// Agent `i`'s map in `cell`.
fn panel(
    cell: &Area,
    i: usize,
    a: &Detections,
    targets: &[(u32, Points)],
    (xr, yr): ((f64, f64), (f64, f64)),
) -> Result<()> {
    let head = format!(
        "UAV {i}: {} own, {} shared, {} clutter, {} tracks",
        a.own.len(),
        a.shared.len(),
        a.clutter.len(),
        a.tracks.len()
    );
    // As large as fits the cell, 16 px at most.
    let width = cell.dim_in_pixel().0 as f32 - 8.0;
    let size = (11..=16)
        .rev()
        .find(|&s| layout(&head, s as f32).0 <= width)
        .unwrap_or(11);
    let cell = cell
        .titled(&head, (FAMILY, size).into_font())
        .map_err(draw_err)?;
    let (x_lab, y_lab, margin) = (26u32, 50u32, 6u32);
    let (w, h) = cell.dim_in_pixel();
    let px = (
        w.saturating_sub(2 * margin + y_lab),
        h.saturating_sub(2 * margin + x_lab),
    );
    let (xr, yr) = equal_aspect(xr, yr, px);
    let mut chart = ChartBuilder::on(&cell)
        .margin(margin)
        .x_label_area_size(x_lab)
        .y_label_area_size(y_lab)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(draw_err)?;
    let (fx, fy) = (tick_fmt(xr.1 - xr.0), tick_fmt(yr.1 - yr.0));
    let ticks = (FAMILY, 13).into_font();
    chart
        .configure_mesh()
        .x_labels(5)
        .y_labels(5)
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .label_style(ticks)
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(225, 225, 225))
        .draw()
        .map_err(draw_err)?;
    for (j, (_, p)) in targets.iter().enumerate() {
        let band = tint(target_color(j), 0.55).stroke_width(8);
        chart
            .draw_series(LineSeries::new(p.iter().copied(), band))
            .map_err(draw_err)?;
    }
    chart
        .draw_series(a.own.iter().map(|&p| Circle::new(p, 2, OWN.filled())))
        .map_err(draw_err)?;
    chart
        .draw_series(
            a.shared
                .iter()
                .map(|&p| Circle::new(p, 3, SHARED.stroke_width(1))),
        )
        .map_err(draw_err)?;
    chart
        .draw_series(
            a.clutter
                .iter()
                .map(|&p| Cross::new(p, 4, CLUTTER.stroke_width(2))),
        )
        .map_err(draw_err)?;
    for (j, (_, p)) in targets.iter().enumerate() {
        let centre = shade(target_color(j), 0.6).stroke_width(1);
        chart
            .draw_series(LineSeries::new(p.iter().copied(), centre))
            .map_err(draw_err)?;
    }
    // Tracks on top, each labelled with its id at its last position.
    let label = TextStyle::from((FAMILY, 14).into_font()).pos(Pos::new(HPos::Left, VPos::Bottom));
    for (rank, (id, p)) in a.tracks.iter().enumerate() {
        let c = track_color(rank);
        chart
            .draw_series(LineSeries::new(p.iter().copied(), c.stroke_width(2)))
            .map_err(draw_err)?;
        // A dot at its end, so that a track of a few steps shows too.
        // The id on a white box, readable over the detections.
        if let Some(&e) = p.last() {
            let id = id.to_string();
            let w = layout(&id, 14.0).0.ceil() as i32;
            let dark = shade(c, 0.7);
            let mark = EmptyElement::at(e)
                + Circle::new((0, 0), 3, c.filled())
                + Rectangle::new([(3, -18), (w + 9, -2)], WHITE.mix(0.85).filled())
                + Text::new(id, (6, -3), label.color(&dark));
            chart.draw_series([mark]).map_err(draw_err)?;
        }
    }
    Ok(())
}

/// The legend, in the cell after the last panel.
fn legend(cell: &Area, targets: &[(u32, Points)]) -> Result<()> {
    let font = legend_font().pos(Pos::new(HPos::Left, VPos::Center));
    let (x0, x1) = (24, 64);
    let mut y = 30;
    let row = 30;
    let text = |y: i32, s: &str| cell.draw_text(s, &font, (x1 + 10, y)).map_err(draw_err);
    cell.draw(&Circle::new((44, y), 3, OWN.filled()))
        .map_err(draw_err)?;
    text(y, "own detection")?;
    y += row;
    cell.draw(&Circle::new((44, y), 4, SHARED.stroke_width(1)))
        .map_err(draw_err)?;
    text(y, "shared by a peer")?;
    y += row;
    cell.draw(&Cross::new((44, y), 5, CLUTTER.stroke_width(2)))
        .map_err(draw_err)?;
    text(y, "taken for clutter (JPDA)")?;
    y += row;
    for (j, (id, _)) in targets.iter().enumerate() {
        let band = tint(target_color(j), 0.55).stroke_width(8);
        let centre = shade(target_color(j), 0.6).stroke_width(1);
        cell.draw(&PathElement::new(vec![(x0, y), (x1, y)], band))
            .map_err(draw_err)?;
        cell.draw(&PathElement::new(vec![(x0, y), (x1, y)], centre))
            .map_err(draw_err)?;
        text(y, &format!("target {id} (truth)"))?;
        y += row;
    }
    for (r, dy) in [(0usize, -5), (1, 0), (2, 5)] {
        let c = track_color(r);
        cell.draw(&PathElement::new(
            vec![(x0, y + dy), (x1, y + dy)],
            c.stroke_width(2),
        ))
        .map_err(draw_err)?;
        cell.draw(&Circle::new((x1, y + dy), 3, c.filled()))
            .map_err(draw_err)?;
    }
    text(y, "confirmed track (a colour")?;
    y += row - 8;
    text(y, "each), its local id at its end")?;
    y += row;
    let note = super::canvas::note_font().pos(Pos::new(HPos::Left, VPos::Center));
    cell.draw_text("x, y in m; one area and", &note, (x0, y))
        .map_err(draw_err)?;
    cell.draw_text("scale in every panel", &note, (x0, y + 20))
        .map_err(draw_err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_records::rec;
    use colro_core::trace::FusedRecord;

    fn fix(sender: u32, z: [f64; 2], clutter: bool) -> FusedRecord {
        FusedRecord {
            sender,
            target: 0,
            z,
            r: [1.0, 0.0, 0.0, 1.0],
            clutter,
        }
    }

    #[test]
    fn detections_by_kind_and_confirmed_tracks_by_id() {
        // Agent 2 over two steps. k = 0: its own fixes at (1, 1) and
        // (50, 50), the second taken for clutter; agent 0's at (2, 2).
        // k = 1: its own at (3, 3), agent 4's at (4, 4) taken for clutter.
        // Own: (1, 1), (3, 3); shared: (2, 2); clutter: (50, 50), (4, 4).
        // Tracks: 7 confirmed at both steps (at (1, 1), then (3, 3)), 3
        // confirmed at k = 1 only (at (9, 9)), 5 tentative throughout:
        // lines 3 [(9, 9)] and 7 [(1, 1), (3, 3)], by id.
        let mut r0 = rec(0, &[], &[(7, true, [1.0, 1.0]), (5, false, [0.0, 0.0])]);
        r0.fused = vec![
            fix(2, [1.0, 1.0], false),
            fix(2, [50.0, 50.0], true),
            fix(0, [2.0, 2.0], false),
        ];
        let mut r1 = rec(
            1,
            &[],
            &[
                (3, true, [9.0, 9.0]),
                (5, false, [0.0, 0.0]),
                (7, true, [3.0, 3.0]),
            ],
        );
        r1.fused = vec![fix(2, [3.0, 3.0], false), fix(4, [4.0, 4.0], true)];
        let d = detections(2, &[r0, r1]);
        assert_eq!(
            d,
            Detections {
                own: vec![(1.0, 1.0), (3.0, 3.0)],
                shared: vec![(2.0, 2.0)],
                clutter: vec![(50.0, 50.0), (4.0, 4.0)],
                tracks: vec![(3, vec![(9.0, 9.0)]), (7, vec![(1.0, 1.0), (3.0, 3.0)])],
            }
        );
    }

    #[test]
    fn the_grid_holds_every_panel_and_the_legend() {
        // In 1200 × 720 px: 5 UAVs and the legend, 3 × 2 (squares of 360
        // px; 2 × 3 holds 240); 3 and the legend, 2 × 2 (3 × 2 also holds
        // 360, in more cells); one, side by side (600); 9, 5 × 2 (240, as
        // 4 × 3 in 12 cells).
        let px = (1200, 720);
        assert_eq!(grid(6, px), (3, 2));
        assert_eq!(grid(4, px), (2, 2));
        assert_eq!(grid(2, px), (2, 1));
        assert_eq!(grid(10, px), (5, 2));
    }
}

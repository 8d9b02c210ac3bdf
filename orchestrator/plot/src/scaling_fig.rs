//! `colro bench step --json` output → `scaling.png` (docs/scaling.md): what
//! one step costs by swarm size, on log–log axes — the step period, its
//! protocol part, the slowest agent's planning, step 0 and the start-up —
//! and each agent's peak memory.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use plotters::prelude::*;

use super::canvas::{
    Area, agent_color, draw_err, draw_legend, draw_mesh, note_font, render, swatch, tick_fmt,
    title_font,
};
use super::time_fig::log_ticks;
use colro_data::rows::SizeRow;

/// Read a `colro bench step --json` file: its rows, or why it is not one.
pub fn read(path: &Path) -> Result<Vec<SizeRow>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let rows: Vec<SizeRow> = serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: not the output of `colro bench step --json`",
            path.display()
        )
    })?;
    if rows.is_empty() {
        bail!("{}: no rows", path.display());
    }
    Ok(rows)
}

/// One curve of the time panel: its label and (agents, ms) points in the
/// order of the rows.
pub(super) struct Series {
    pub label: &'static str,
    pub points: Vec<(f64, f64)>,
}

/// The time panel's curves, every time in ms.
pub(super) fn time_series(rows: &[SizeRow]) -> Vec<Series> {
    let of = |label, f: &dyn Fn(&SizeRow) -> f64| Series {
        label,
        points: rows.iter().map(|r| (r.agents as f64, f(r))).collect(),
    };
    vec![
        of("step period (median)", &|r| r.step_median_ms),
        of("protocol: period − slowest planner (median)", &|r| {
            r.protocol_median_us / 1e3
        }),
        of("slowest agent's planner (median)", &|r| {
            r.planner_max_median_ms
        }),
        of("step 0", &|r| r.step0_s * 1e3),
        of("start-up to step 0 (ready + connect)", &|r| {
            r.startup_s * 1e3
        }),
    ]
}

/// Draw `json` (the bench's rows) into `out/scaling.png`.
pub fn scaling(json: &Path, out: &Path) -> Result<PathBuf> {
    let rows = read(json)?;
    let path = out.join("scaling.png");
    render(&path, |root| figure(root, &rows, json))?;
    Ok(path)
}

fn figure(root: &Area, rows: &[SizeRow], json: &Path) -> Result<()> {
    let area = root
        .titled(
            "What one step costs by swarm size (colro bench step)",
            title_font(),
        )
        .map_err(draw_err)?;
    let loads = rows.iter().map(|r| r.load_1m);
    let (lo, hi) = loads.fold((f64::INFINITY, 0.0f64), |(a, b), l| (a.min(l), b.max(l)));
    // A size whose run lost agents measured a broken run: say so.
    let lost: String = rows
        .iter()
        .filter(|r| r.lost_agents > 0)
        .map(|r| format!(" · n = {}: {} agents lost", r.agents, r.lost_agents))
        .collect();
    let area = area
        .titled(
            &format!(
                "{} · release, multi-process, {} steps per size · machine load {lo:.1}–{hi:.1} (1 min){lost}",
                json.display(),
                rows[0].steps
            ),
            note_font(),
        )
        .map_err(draw_err)?;
    let (_, h) = area.dim_in_pixel();
    let (top, bottom) = area.split_vertically(h * 68 / 100);
    let n_max = rows.iter().map(|r| r.agents).max().unwrap_or(1) as f64;
    let xr = (2.0, n_max * 1.4);

    let series = time_series(rows);
    let ys = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .filter(|v| *v > 0.0);
    let (ylo, yhi) = ys.fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let yr = (ylo * 0.6, yhi * 1.6);
    let mut chart = ChartBuilder::on(&top)
        .margin(15)
        .x_label_area_size(10)
        .y_label_area_size(90)
        .build_cartesian_2d(
            (xr.0..xr.1).log_scale().with_key_points(x_ticks(rows)),
            (yr.0..yr.1).log_scale().with_key_points(log_ticks(yr)),
        )
        .map_err(draw_err)?;
    draw_mesh(
        &mut chart,
        &|_| String::new(),
        &|v| tick_fmt(*v)(v),
        None,
        "time (ms, log)",
    )?;
    for (i, s) in series.iter().enumerate() {
        let st = agent_color(i).stroke_width(2);
        let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(|p| p.1 > 0.0).collect();
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), st))
            .map_err(draw_err)?
            .label(s.label)
            .legend(swatch(st));
        chart
            .draw_series(
                pts.iter()
                    .map(|&p| Circle::new(p, 4, agent_color(i).filled())),
            )
            .map_err(draw_err)?;
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 12)?;

    // Peak memory per agent, MiB (VmHWM: the largest agent of each run).
    let mib: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r.agents as f64, r.rss_peak_max_kib as f64 / 1024.0))
        .collect();
    let mhi = mib.iter().map(|p| p.1).fold(0.0, f64::max).max(1.0);
    let mut chart = ChartBuilder::on(&bottom)
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(90)
        .build_cartesian_2d(
            (xr.0..xr.1).log_scale().with_key_points(x_ticks(rows)),
            0.0..mhi * 1.25,
        )
        .map_err(draw_err)?;
    draw_mesh(
        &mut chart,
        &|v| format!("{v:.0}"),
        &|v| format!("{v:.0}"),
        Some("UAVs (log)"),
        "peak RSS per agent (MiB)",
    )?;
    let st = agent_color(5).stroke_width(2);
    chart
        .draw_series(LineSeries::new(mib.iter().copied(), st))
        .map_err(draw_err)?;
    chart
        .draw_series(
            mib.iter()
                .map(|&p| Circle::new(p, 4, agent_color(5).filled())),
        )
        .map_err(draw_err)?;
    Ok(())
}

/// The swarm sizes measured: the x ticks.
fn x_ticks(rows: &[SizeRow]) -> Vec<f64> {
    let mut n: Vec<f64> = rows.iter().map(|r| r.agents as f64).collect();
    n.sort_by(f64::total_cmp);
    n.dedup();
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_time_curves_are_the_rows_in_ms() {
        // A row of `colro bench step --json` (n = 3, docs/scaling.json at
        // 47d364f; kept here so that re-running the bench does not move the
        // test), converted by hand: protocol 889.97 µs = 0.88997 ms, step 0
        // 0.001681 s = 1.681 ms, start-up 0.065483 s = 65.483 ms.
        let text = r#"[{"agents": 3, "steps": 20, "solver": "dp", "run_id": "r4ed0-1905f2ab", "periods": 18, "step_median_ms": 1.555, "step_p99_ms": 3.952, "planner_max_median_ms": 0.624996, "protocol_median_us": 889.97, "protocol_p99_us": 2448.224, "protocol_share": 0.5862781228433402, "planner_share": 0.4037643818849449, "latency_median_us": 18.533, "latency_p99_us": 47.574999999999996, "protocol_vs_latency": 48.02082771272865, "path_sense_us": 72.0, "path_links_us": 3.0, "path_shares_us": 765.0, "path_planner_us": 599.483, "path_fuse_us": 16.517000000000053, "path_done_us": 63.0, "path_sim_us": 12.0, "hop_share_us": 726.0, "startup_s": 0.065483, "step0_s": 0.001681, "wall_s": 0.103432264, "steps_per_s": 596.7576169479163, "in_process_steps_per_s": 745.7326381945118, "rss_peak_max_kib": 8908, "rss_peak_median_kib": 8812, "rss_agents": 3, "shm_files": 41, "missed": 0, "lost_agents": 0, "traces_match": true, "load_1m": 0.24}]"#;
        let rows: Vec<SizeRow> = serde_json::from_str(text).unwrap();
        let s = time_series(&rows[..1]);
        let at = |label: &str| {
            s.iter()
                .find(|c| c.label.starts_with(label))
                .unwrap()
                .points[0]
        };
        assert_eq!(at("step period"), (3.0, 1.555));
        assert!((at("protocol").1 - 0.88997).abs() < 1e-12);
        assert_eq!(at("slowest"), (3.0, 0.624996));
        assert!((at("step 0").1 - 1.681).abs() < 1e-9);
        assert!((at("start-up").1 - 65.483).abs() < 1e-9);
    }

    #[test]
    fn the_figure_is_drawn_from_the_bench_file() {
        let dir = tempfile::tempdir().unwrap();
        let json = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/scaling.json");
        let png = scaling(&json, dir.path()).unwrap();
        // A PNG: the 8-byte signature of RFC 2083.
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    }

    #[test]
    fn a_file_that_is_not_bench_output_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.json");
        std::fs::write(&p, "{\"totals\": {}}").unwrap();
        let e = format!("{:#}", read(&p).unwrap_err());
        assert!(
            e.contains("not the output of `colro bench step --json`"),
            "{e}"
        );
        std::fs::write(&p, "[]").unwrap();
        assert!(format!("{:#}", read(&p).unwrap_err()).contains("no rows"));
    }
}

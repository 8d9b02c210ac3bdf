//! A run's picture of every target, GOSPA (p = 2, c = 100 m, α = 2;
//! docs/traces.md, "Summary"): `gospa.png`, each UAV's at each step
//! against a baseline run's (dashed; the centralized benchmark's UAVs
//! share one estimate, so one black line); `gospa-parts.png`, the swarm's
//! mean localisation, missed and false parts at each step.
//!
//! Both score the records summary.json's `gospa` scores: the loaded run's,
//! which with unknown association are each step's confirmed tracks
//! relabelled by the targets they match, false tracks after them
//! (`RunData::load`, `colro_core::metrics::relabel`).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use colro_core::config::Association;
use colro_core::gospa;
use colro_core::metrics::picture::{gospa_by_step, gospa_parts_by_step};
use colro_core::trace::{AgentRecord, TruthRecord};
use plotters::prelude::*;

use super::canvas::{
    agent_color, draw_err, draw_legend, draw_mesh, extent, swatch, target_color, tick_fmt,
};
use super::run_figs::{MARGIN, Series, UavLines, X_LABELS, Y_LABELS, dedup, subtitle, titled};
use colro_data::inspect::RunData;

/// The runs `gospa-parts.png` is drawn for: several targets (the missed
/// part tells a target left out from one tracked badly), or unknown
/// association (false tracks). A single target known by its id has no
/// false part and its missed part is the steps before its first fix.
pub fn parts_apply(d: &RunData) -> bool {
    d.settings.m() > 1 || d.settings.launch.sensor.association == Association::Unknown
}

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

/// GOSPA's parts over time, each the mean over the agents with a record
/// at the step (m²): (time, value) per step.
#[derive(Debug, Default, PartialEq)]
pub(super) struct Parts {
    pub localisation: Series,
    pub missed: Series,
    pub false_: Series,
}

/// [`Parts`] of `agents` (records as scored) against `truth`, steps `dt`
/// seconds apart.
pub(super) fn mean_parts(truth: &[TruthRecord], agents: &[Vec<AgentRecord>], dt: f64) -> Parts {
    let mut by_k: BTreeMap<u64, ([f64; 3], usize)> = BTreeMap::new();
    for (k, g) in gospa_parts_by_step(truth, agents).into_iter().flatten() {
        let (sum, n) = by_k.entry(k).or_insert(([0.0; 3], 0));
        sum[0] += g.localisation;
        sum[1] += g.missed;
        sum[2] += g.false_;
        *n += 1;
    }
    let mut p = Parts::default();
    for (k, (sum, n)) in by_k {
        let (t, n) = (k as f64 * dt, n as f64);
        p.localisation.push((t, sum[0] / n));
        p.missed.push((t, sum[1] / n));
        p.false_.push((t, sum[2] / n));
    }
    p
}

/// `gospa-parts.png`: the localisation part above (the assigned pairs' Σ
/// d², the error of what is tracked), the missed and false parts below
/// (c²/2 = 5000 m² per target missed or estimate false; the right axis
/// counts them per UAV).
pub fn draw_parts(path: &Path, d: &RunData) -> Result<()> {
    let p = mean_parts(&d.truth, &d.agents, d.settings.launch.dt);
    super::canvas::render(path, |root| {
        let area = titled(
            root,
            "The swarm's GOSPA by part: the mean over the UAVs at each step",
            &subtitle(d),
        )?;
        let (_, h) = area.dim_in_pixel();
        let (top, bottom) = area.split_vertically(h * 9 / 20);
        let t_end = (d.settings.launch.steps as f64 * d.settings.launch.dt).max(1e-9);
        let fx = tick_fmt(t_end);
        let mean = |s: &Series| s.iter().map(|q| q.1).sum::<f64>() / s.len().max(1) as f64;
        let colour = [agent_color(0), agent_color(1), target_color(3)];

        let y_max = extent(p.localisation.iter().map(|q| q.1))
            .map_or(1.0, |(_, hi)| hi * 1.3)
            .max(1.0);
        let mut chart = ChartBuilder::on(&top)
            .margin(MARGIN)
            .margin_bottom(5)
            // The lower panel's right axis' room, so that the time axes align.
            .margin_right(MARGIN + Y_LABELS)
            .x_label_area_size(30)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(0.0..t_end, 0.0..y_max)
            .map_err(draw_err)?;
        let fy = tick_fmt(y_max);
        draw_mesh(&mut chart, &fx, &fy, None, "localisation (m²)")?;
        let st = colour[0].stroke_width(2);
        chart
            .draw_series(LineSeries::new(p.localisation.iter().copied(), st))
            .map_err(draw_err)?
            .label(format!(
                "localisation: Σ d² of the assigned pairs (mean {:.1} m²)",
                mean(&p.localisation)
            ))
            .legend(swatch(st));
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 12)?;

        // Whole targets: ticks on the right at each one per UAV.
        let half = gospa::C.powf(gospa::P) / 2.0;
        let hi = extent(p.missed.iter().chain(&p.false_).map(|q| q.1)).map_or(0.0, |e| e.1);
        let y_max = (hi.max(half) * 1.3).max(1.0);
        let mut chart = ChartBuilder::on(&bottom)
            .margin(MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .right_y_label_area_size(Y_LABELS)
            .build_cartesian_2d(0.0..t_end, 0.0..y_max)
            .map_err(draw_err)?
            .set_secondary_coord(0.0..t_end, 0.0..y_max / half);
        let fy = tick_fmt(y_max);
        draw_mesh(&mut chart, &fx, &fy, Some("time (s)"), "missed, false (m²)")?;
        let fy2 = tick_fmt(y_max / half);
        chart
            .configure_secondary_axes()
            .y_label_formatter(&fy2)
            .y_desc("count per UAV")
            .axis_desc_style(super::canvas::axis_font())
            .label_style(super::canvas::tick_font())
            .draw()
            .map_err(draw_err)?;
        for (s, c, what) in [
            (
                &p.missed,
                colour[1],
                "missed: c²/2 per target without an estimate",
            ),
            (
                &p.false_,
                colour[2],
                "false: c²/2 per estimate of no target",
            ),
        ] {
            let st = c.stroke_width(2);
            chart
                .draw_series(LineSeries::new(s.iter().copied(), st))
                .map_err(draw_err)?
                .label(format!("{what} (mean {:.0} m²)", mean(s)))
                .legend(swatch(st));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 12)?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_records::rec;
    use colro_core::metrics::relabel::relabel;
    use colro_core::trace::TruthTarget;

    /// Truth of steps 0..n: target 0 at (0, 0) and target 1 at (1000, 0).
    fn two_targets(n: u64) -> Vec<TruthRecord> {
        let at = |id, x: f64| TruthTarget {
            id,
            state: [x, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        (0..n)
            .map(|k| TruthRecord {
                k,
                targets: vec![at(0, 0.0), at(1, 1000.0)],
            })
            .collect()
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9 * b.abs().max(1.0)
    }

    #[test]
    fn parts_are_averaged_over_the_agents_of_each_step() {
        // Two targets, c²/2 = 5000, steps 0.5 s apart.
        // k = 0: agent 0 has 0 at (3, 4) and 1 at (1000, 10): localisation
        // 25 + 100; agent 1 has 0 at (0, 2) and nothing of 1: 4, and 5000
        // missed. Means: 64.5, 2500, 0.
        // k = 1: agent 0 has 0 at (6, 8), 100, and 1 at (1200, 0), 200 m
        // off: 1 missed and the estimate false; agent 1 has no record.
        // Means: 100, 5000, 5000.
        let agents = vec![
            vec![
                rec(0, &[(0, [3.0, 4.0]), (1, [1000.0, 10.0])], &[]),
                rec(1, &[(0, [6.0, 8.0]), (1, [1200.0, 0.0])], &[]),
            ],
            vec![rec(0, &[(0, [0.0, 2.0])], &[])],
        ];
        let p = mean_parts(&two_targets(2), &agents, 0.5);
        let want = Parts {
            localisation: vec![(0.0, 64.5), (0.5, 100.0)],
            missed: vec![(0.0, 2500.0), (0.5, 5000.0)],
            false_: vec![(0.0, 0.0), (0.5, 5000.0)],
        };
        for (got, want) in [
            (&p.localisation, &want.localisation),
            (&p.missed, &want.missed),
            (&p.false_, &want.false_),
        ] {
            assert_eq!(got.len(), want.len(), "{p:?}");
            for (g, w) in got.iter().zip(want) {
                assert!(g.0 == w.0 && close(g.1, w.1), "{p:?}");
            }
        }
    }

    #[test]
    fn unknown_association_scores_every_confirmed_track() {
        // One target at (0, 0) (truth's target 1 dropped), and one agent
        // whose trace's picture (its slot, `targets`) holds nothing: its
        // confirmed tracks 4 at (0, 3) and 7 at (500, 0) are scored as the
        // summary scores them, 4 as target 0 (9 m²) and 7 false (5000);
        // its tentative track 5 at (1, 1) is not. As recorded (no
        // relabelling) the target is missed.
        let mut truth = two_targets(1);
        truth[0].targets.truncate(1);
        let agents = vec![vec![rec(
            0,
            &[],
            &[
                (4, true, [0.0, 3.0]),
                (5, false, [1.0, 1.0]),
                (7, true, [500.0, 0.0]),
            ],
        )]];
        let relabelled: Vec<Vec<AgentRecord>> =
            agents.iter().map(|r| relabel(1, &truth, r).0).collect();
        let p = mean_parts(&truth, &relabelled, 1.0);
        assert!(close(p.localisation[0].1, 9.0), "{p:?}");
        assert!(
            p.missed[0].1 == 0.0 && close(p.false_[0].1, 5000.0),
            "{p:?}"
        );
        let p = mean_parts(&truth, &agents, 1.0);
        assert!(
            close(p.missed[0].1, 5000.0) && p.false_[0].1 == 0.0,
            "{p:?}"
        );
    }
}

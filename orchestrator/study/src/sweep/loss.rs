//! `colro sweep LAUNCH --loss L,…`: what lost measurements do to tracking.
//! Every loss rate (`network.loss`, docs/model.md "Link impairments") runs
//! over the same N seeds at the launch file's p, in process and in
//! parallel, with no-comm on the same seeds as the floor a swarm that
//! shares nothing reaches. Writes `loss.csv` (one row per run),
//! `loss.json` (per-rate means, spreads and seed-by-seed changes against
//! loss 0) and `loss.png` (`colro plot DIR` redraws it).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use colro_core::config::Mode;
use colro_core::metrics::Summary;
use colro_core::settings::Settings;
use serde::{Deserialize, Serialize};

use super::{SweepArgs, job_index, jobs_over, options, read_launch};
use crate::shard;
use crate::study::{self, Ran, Study};
use crate::studydir;
use colro_data::files::{self, float, opt_float, write_csv};
use colro_data::stats;
use colro_data::table::Table;
use colro_run::batch::Outcome;

/// `--loss`'s values: probabilities.
pub fn parse_loss(s: &str) -> Result<f64, String> {
    super::parse_unit("loss", s)
}

/// One run: one line of loss.csv.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossRow {
    /// `None` for the no-comm reference, which sends nothing to lose.
    #[serde(serialize_with = "opt_float")]
    pub loss: Option<f64>,
    pub seed: u64,
    pub mode: Mode,
    #[serde(serialize_with = "float")]
    pub mean_error_m: f64,
    #[serde(serialize_with = "float")]
    pub rmse_position_m: f64,
    #[serde(serialize_with = "float")]
    pub mean_trace_position_m2: f64,
    #[serde(serialize_with = "float")]
    pub energy_used: f64,
    pub messages_sent: u64,
    pub shares_lost: u64,
    pub shares_late: u64,
    #[serde(serialize_with = "float")]
    pub link_duty: f64,
    pub lost_agents: usize,
}

impl LossRow {
    fn from_summary(loss: Option<f64>, mode: Mode, s: &Summary) -> Self {
        let t = &s.totals;
        LossRow {
            loss,
            seed: s.seed,
            mode,
            mean_error_m: t.mean_error_m,
            rmse_position_m: t.rmse_position_m,
            mean_trace_position_m2: t.mean_trace_position_m2,
            energy_used: t.energy_used,
            messages_sent: t.messages_sent,
            shares_lost: t.shares_lost,
            shares_late: t.shares_late,
            link_duty: t.link_duty,
            lost_agents: s.lost_agents.len(),
        }
    }
}

/// The runs of one loss rate (or of no-comm): means and spreads over seeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossPoint {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<f64>,
    pub mode: Mode,
    pub runs: usize,
    /// Mean normed position error (the paper's Figs. 6, 13): mean, sample
    /// sd and standard error over the seeds, m.
    pub mean_error_m: f64,
    pub sd_error_m: f64,
    pub se_error_m: f64,
    pub rmse_position_m: f64,
    pub sd_rmse_m: f64,
    pub mean_trace_position_m2: f64,
    pub energy_used: f64,
    pub messages_sent: f64,
    /// Shares lost over shares sent, pooled over the runs (the realized
    /// loss rate; null without a message).
    pub lost_fraction: Option<f64>,
    pub link_duty: f64,
    /// Seed by seed against loss 0 (null for loss 0 itself, for no-comm
    /// and without loss 0 in the study): the mean change of the mean error
    /// and its standard error, m, and on how many seeds it rose.
    pub error_change_m: Option<f64>,
    pub error_change_se: Option<f64>,
    pub seeds_worse: Option<usize>,
}

/// loss.json.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossStudy {
    pub launch: String,
    pub scenario: String,
    pub sets: Vec<String>,
    pub base_seed: u64,
    pub seeds: u64,
    /// `planner.p` of every colro run.
    pub p: f64,
    /// The loss rates, ascending, each once.
    pub loss: Vec<f64>,
    pub points: Vec<LossPoint>,
    pub reference: Option<LossPoint>,
}

fn finite(xs: impl IntoIterator<Item = f64>) -> Vec<f64> {
    xs.into_iter().filter(|x| x.is_finite()).collect()
}

fn point(loss: Option<f64>, mode: Mode, g: &[&LossRow], base: &[&LossRow]) -> LossPoint {
    let err = finite(g.iter().map(|r| r.mean_error_m));
    let rmse = finite(g.iter().map(|r| r.rmse_position_m));
    let sent: u64 = g.iter().map(|r| r.messages_sent).sum();
    let lost: u64 = g.iter().map(|r| r.shares_lost).sum();
    let diffs: Vec<(f64, bool)> = g
        .iter()
        .filter_map(|r| {
            let b = base.iter().find(|b| b.seed == r.seed)?;
            let d = r.mean_error_m - b.mean_error_m;
            d.is_finite().then_some((d, d > 0.0))
        })
        .collect();
    let paired = loss.is_some_and(|l| l > 0.0) && !diffs.is_empty();
    let d: Vec<f64> = diffs.iter().map(|x| x.0).collect();
    LossPoint {
        loss,
        mode,
        runs: g.len(),
        mean_error_m: stats::mean(&err),
        sd_error_m: stats::sd(&err),
        se_error_m: stats::se(&err),
        rmse_position_m: stats::mean(&rmse),
        sd_rmse_m: stats::sd(&rmse),
        mean_trace_position_m2: stats::mean(&finite(g.iter().map(|r| r.mean_trace_position_m2))),
        energy_used: stats::mean(&finite(g.iter().map(|r| r.energy_used))),
        messages_sent: stats::mean(&finite(g.iter().map(|r| r.messages_sent as f64))),
        lost_fraction: (sent > 0).then(|| lost as f64 / sent as f64),
        link_duty: stats::mean(&finite(g.iter().map(|r| r.link_duty))),
        error_change_m: paired.then(|| stats::mean(&d)),
        error_change_se: paired.then(|| stats::se(&d)),
        seeds_worse: paired.then(|| diffs.iter().filter(|x| x.1).count()),
    }
}

/// The per-rate points, ascending, and the no-comm reference.
pub fn aggregate(rows: &[LossRow]) -> (Vec<LossPoint>, Option<LossPoint>) {
    let mut rates: Vec<f64> = rows.iter().filter_map(|r| r.loss).collect();
    rates.sort_by(f64::total_cmp);
    rates.dedup();
    let of = |l: Option<f64>, mode: Mode| -> Vec<&LossRow> {
        rows.iter()
            .filter(|r| r.loss == l && r.mode == mode)
            .collect()
    };
    let base = of(Some(0.0), Mode::Colro);
    let points = rates
        .iter()
        .map(|&l| point(Some(l), Mode::Colro, &of(Some(l), Mode::Colro), &base))
        .collect();
    let nc = of(None, Mode::NoComm);
    let reference = (!nc.is_empty()).then(|| point(None, Mode::NoComm, &nc, &[]));
    (points, reference)
}

/// The study name in a loss sweep's shard.json (`colro merge`).
pub const STUDY: &str = "sweep-loss";

/// What decides a loss sweep's runs and files: equal in every shard of one
/// sweep (shard.json's `args`), and all that merge needs besides the rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossArgs {
    /// The launch file as given, the resolved settings and the `--set`
    /// overrides.
    pub launch: String,
    pub settings: String,
    pub sets: Vec<String>,
    pub scenario: String,
    pub base_seed: u64,
    pub seeds: u64,
    pub p: f64,
    /// The loss rates, ascending, each once.
    pub loss: Vec<f64>,
}

pub fn run(args: &SweepArgs) -> Result<()> {
    let (text, base) = read_launch(args)?;
    let base_seed = base.launch.seed;
    let scenario = base.launch.scenario.clone();
    let mut rates = args.loss.clone();
    rates.sort_by(f64::total_cmp);
    rates.dedup();
    // Job order (what a shard's share and merge's order refer to): each
    // rate's seeds, ascending rates, then no-comm's seeds.
    let (values, jobs) = jobs_over(
        args,
        &text,
        base_seed,
        ("network.loss", &rates),
        &[Mode::NoComm],
    )?
    .into_iter()
    .unzip();
    let options = options(args, format!("runs/{scenario}-loss"));
    let sweep = LossSweep {
        args: LossArgs {
            launch: args.launch.display().to_string(),
            settings: base.to_toml(),
            sets: args.set.clone(),
            scenario,
            base_seed,
            seeds: args.seeds,
            p: base.launch.planner.p,
            loss: rates,
        },
        values,
        jobs,
    };
    study::drive(&sweep, &options)
}

/// The loss sweep: a run per rate and seed, then no-comm's per seed.
pub struct LossSweep {
    args: LossArgs,
    /// Each job's loss rate (`None`: a no-comm run).
    values: Vec<Option<f64>>,
    jobs: Vec<Settings>,
}

impl Study for LossSweep {
    const NAME: &'static str = STUDY;
    const COMMAND: &'static str = "colro sweep --loss";
    type Args = LossArgs;
    type Result = LossRow;

    fn args(&self) -> &LossArgs {
        &self.args
    }

    fn jobs(&self) -> &[Settings] {
        &self.jobs
    }

    fn result(&self, job: usize, o: &Outcome) -> LossRow {
        LossRow::from_summary(self.values[job], self.jobs[job].launch.mode, &o.summary)
    }

    fn write(
        st: &LossArgs,
        out: &Path,
        rows: &[LossRow],
        _: Ran,
        json: bool,
        quiet: bool,
    ) -> Result<()> {
        write_study(out, st, rows, json, quiet)
    }

    fn write_shard(out: &Path, rows: &[LossRow]) -> Result<Vec<PathBuf>> {
        let path = out.join("loss.csv");
        write_csv(&path, rows)?;
        Ok(vec![path])
    }

    fn read_shards(st: &LossArgs, dirs: &[PathBuf]) -> Result<Vec<LossRow>> {
        let seeds = st.seeds as usize;
        let place = |r: &LossRow| -> Option<usize> {
            let group = match (r.loss, r.mode) {
                (Some(l), Mode::Colro) => st.loss.iter().position(|x| *x == l)?,
                (None, Mode::NoComm) => st.loss.len(),
                _ => return None,
            };
            job_index(group, r.seed, st.base_seed, seeds)
        };
        shard::in_order(
            shard::read_rows::<LossRow>(dirs, "loss.csv")?,
            (st.loss.len() + 1) * seeds,
            place,
            "loss.csv",
        )
    }
}

impl studydir::TableRow for LossRow {}

/// The whole study's files from all its rows, in job order: loss.csv,
/// loss.json, loss.png, the report (or `--json`'s object).
fn write_study(out: &Path, st: &LossArgs, rows: &[LossRow], json: bool, quiet: bool) -> Result<()> {
    let csv_path = out.join("loss.csv");
    write_csv(&csv_path, rows)?;
    let (points, reference) = aggregate(rows);
    let study = LossStudy {
        launch: st.launch.clone(),
        scenario: st.scenario.clone(),
        sets: st.sets.clone(),
        base_seed: st.base_seed,
        seeds: st.seeds,
        p: st.p,
        loss: st.loss.clone(),
        points,
        reference,
    };
    let json_path = out.join("loss.json");
    std::fs::write(
        &json_path,
        colro_data::json::to_string_pretty(&study)? + "\n",
    )
    .with_context(|| format!("writing {}", json_path.display()))?;
    let png = out.join("loss.png");
    figure(&png, &study, rows)?;
    let wrote = format!(
        "wrote {}, {}, {}",
        csv_path.display(),
        json_path.display(),
        png.display()
    );
    colro_data::json::report_study(json, quiet, &report(&study), &wrote, &study, out)?;
    let lost: usize = rows.iter().map(|r| r.lost_agents).sum();
    if lost > 0 {
        eprintln!("colro sweep: warning: {lost} agent(s) lost across the runs (see loss.csv)");
    }
    Ok(())
}

fn report(v: &LossStudy) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "colro sweep --loss: {}  p = {}  seeds {}–{}  ({} per point)",
        v.scenario,
        v.p,
        v.base_seed,
        v.base_seed + v.seeds - 1,
        v.seeds
    );
    let _ = writeln!(
        s,
        "(mean ± sd over the seeds; change: seed by seed against loss 0, ± its standard error)"
    );
    let mut table = Table::new(&[
        ("loss", 8),
        ("mean_err_m", 15),
        ("rmse_m", 15),
        ("messages", 9),
        ("lost", 9),
        ("duty", 6),
        // Two spaces before it, and unpadded: the last column.
        (" change vs loss 0", 0),
    ]);
    for p in v.points.iter().chain(&v.reference) {
        let name = p.loss.map_or_else(|| p.mode.to_string(), |l| l.to_string());
        let change = match (p.error_change_m, p.error_change_se, p.seeds_worse) {
            (Some(d), Some(se), Some(w)) => {
                format!("{d:+.3} ± {se:.3} m (worse on {w} of {})", p.runs)
            }
            _ => "-".into(),
        };
        let lost = p
            .lost_fraction
            .map_or_else(|| "-".into(), |f| format!("{:.1} %", 100.0 * f));
        table.row(&[
            &name,
            &format!("{:>7.3} ± {:<5.3}", p.mean_error_m, p.sd_error_m),
            &format!("{:>7.3} ± {:<5.3}", p.rmse_position_m, p.sd_rmse_m),
            &format!("{:.1}", p.messages_sent),
            &lost,
            &format!("{:.3}", p.link_duty),
            &format!(" {change}"),
        ]);
    }
    s.push_str(&table.finish());
    s
}

/// `colro plot LOSS_DIR`: redraw loss.png from loss.csv and loss.json.
pub fn replot(dir: &Path, out: &Path) -> Result<PathBuf> {
    let rows: Vec<LossRow> = files::read_csv(&dir.join("loss.csv"))?;
    let path = dir.join("loss.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let study: LossStudy = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a loss study", path.display()))?;
    let png = out.join("loss.png");
    figure(&png, &study, &rows)?;
    Ok(png)
}

/// loss.png from the study's rows, as plain series: each run's error
/// (the error as the figure reads it, NaN skipped there), each rate's mean
/// ± one standard error, and no-comm's mean.
fn figure(png: &Path, study: &LossStudy, rows: &[LossRow]) -> Result<()> {
    let series = colro_plot::loss_fig::LossSeries {
        subtitle: format!(
            "{} · p = {} · {} seed(s) per rate ({}..{}) · in-process runs",
            study.scenario,
            study.p,
            study.seeds,
            study.base_seed,
            study.base_seed + study.seeds.saturating_sub(1)
        ),
        runs: rows
            .iter()
            .filter_map(|r| Some((r.loss?, r.mean_error_m)))
            .collect(),
        means: study
            .points
            .iter()
            .filter_map(|p| Some((p.loss?, p.mean_error_m, p.se_error_m)))
            .collect(),
        floor: study.reference.as_ref().map(|p| p.mean_error_m),
        axis: rows
            .iter()
            .filter(|r| r.loss.is_none())
            .map(|r| r.mean_error_m)
            .collect(),
    };
    colro_plot::loss_fig::loss(png, &series)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(loss: Option<f64>, seed: u64, err: f64, sent: u64, lost: u64) -> LossRow {
        LossRow {
            loss,
            seed,
            mode: if loss.is_some() {
                Mode::Colro
            } else {
                Mode::NoComm
            },
            mean_error_m: err,
            rmse_position_m: 2.0 * err,
            mean_trace_position_m2: 1.0,
            energy_used: 0.5 * sent as f64,
            messages_sent: sent,
            shares_lost: lost,
            shares_late: 0,
            link_duty: 0.3,
            lost_agents: 0,
        }
    }

    #[test]
    fn points_by_hand() {
        // Seeds 1, 2. Loss 0: errors 2, 4. Loss 0.5: 3, 4 (changes +1, 0:
        // mean 0.5, sd 0.7071, se 0.5, worse on one seed), 100 sent and
        // 50 lost in all. No-comm: errors 6, 8 (mean 7, sd sqrt 2).
        let rows = vec![
            row(Some(0.5), 1, 3.0, 60, 30),
            row(Some(0.0), 1, 2.0, 60, 0),
            row(Some(0.0), 2, 4.0, 40, 0),
            row(Some(0.5), 2, 4.0, 40, 20),
            row(None, 1, 6.0, 0, 0),
            row(None, 2, 8.0, 0, 0),
        ];
        let (pts, nc) = aggregate(&rows);
        assert_eq!(
            pts.iter().map(|p| p.loss).collect::<Vec<_>>(),
            [Some(0.0), Some(0.5)]
        );
        let (zero, half) = (&pts[0], &pts[1]);
        assert_eq!((zero.mean_error_m, zero.error_change_m), (3.0, None));
        assert_eq!(zero.lost_fraction, Some(0.0));
        assert_eq!(half.mean_error_m, 3.5);
        assert_eq!(half.lost_fraction, Some(0.5));
        assert_eq!(half.error_change_m, Some(0.5));
        assert!((half.error_change_se.unwrap() - 0.5).abs() < 1e-12);
        assert_eq!(half.seeds_worse, Some(1));
        assert_eq!(half.rmse_position_m, 7.0);
        let nc = nc.expect("no-comm rows");
        assert_eq!((nc.mean_error_m, nc.lost_fraction), (7.0, None));
        assert!((nc.sd_error_m - 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn rows_round_trip_through_csv() {
        let dir = std::env::temp_dir().join(format!("colro-loss-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let rows = vec![row(Some(0.1), 3, 2.5, 10, 1), row(None, 3, 6.0, 0, 0)];
        let path = dir.join("loss.csv");
        write_csv(&path, &rows).unwrap();
        let back: Vec<LossRow> = files::read_csv(&path).unwrap();
        assert_eq!(back, rows);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

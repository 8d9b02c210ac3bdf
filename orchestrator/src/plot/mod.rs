//! `colro plot DIR`: PNG figures of a run (the paper's Figs. 3–12), of a
//! Monte Carlo study (Fig. 13, from `runs.csv`, and the study over time,
//! from `steps.csv`), of a sweep over p (the Pareto front, from
//! `sweep.csv`) or over the loss rate (from `loss.csv`), or of `colro
//! bench step --json`'s rows (`scaling.png`). plotters draws into memory; the `png`
//! crate writes the file. No external tools, no system fonts.

mod canvas;
mod gospa_fig;
pub mod loss_fig;
mod multi_figs;
mod run_figs;
mod scaling_fig;
pub mod study;
mod text;
pub mod time_fig;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;

use crate::inspect::RunData;

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// A run directory, a Monte Carlo directory (runs.csv), a sweep
    /// directory (sweep.csv), a loss sweep's (loss.csv), or the JSON file
    /// of `colro bench step --json`.
    pub dir: PathBuf,
    /// Where to write the PNGs (default: DIR/figures; for a bench file, the
    /// figures/ directory beside it).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A second run of the same scenario (e.g. `--mode centralized`) to
    /// overlay on the error and communication figures; for a sweep
    /// directory, a second sweep (e.g. another solver) whose front to
    /// overlay on the Pareto figure.
    #[arg(long)]
    pub baseline: Option<PathBuf>,
}

pub fn run(args: PlotArgs) -> Result<()> {
    if args.dir.is_file() {
        // `colro bench step --json > FILE`: the scaling figure.
        baseline_unused(&args);
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| args.dir.parent().unwrap_or(Path::new(".")).join("figures"));
        prepare(&out)?;
        println!("{}", scaling_fig::scaling(&args.dir, &out)?.display());
        return Ok(());
    }
    let out = args.out.clone().unwrap_or_else(|| args.dir.join("figures"));
    let written = if args.dir.join("runs.csv").is_file() {
        baseline_unused(&args);
        prepare(&out)?;
        crate::mc::figures(&args.dir, &out)?
    } else if args.dir.join("loss.csv").is_file() {
        baseline_unused(&args);
        prepare(&out)?;
        vec![crate::sweep::loss::replot(&args.dir, &out)?]
    } else if args.dir.join("sweep.csv").is_file() {
        prepare(&out)?;
        vec![crate::sweep::replot(
            &args.dir,
            args.baseline.as_deref(),
            &out,
        )?]
    } else {
        write_run_figures(&args.dir, args.baseline.as_deref(), &out)?
    };
    for p in &written {
        println!("{}", p.display());
    }
    Ok(())
}

fn baseline_unused(args: &PlotArgs) {
    if args.baseline.is_some() {
        eprintln!(
            "colro plot: --baseline applies to a run or sweep directory; ignored for {}",
            args.dir.display()
        );
    }
}

fn prepare(out: &Path) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))
}

/// The figures of one run (and its baseline) into `out`; returns the files.
/// `colro run --plot` calls this too.
pub fn write_run_figures(dir: &Path, baseline: Option<&Path>, out: &Path) -> Result<Vec<PathBuf>> {
    let data = RunData::load(dir, None)?;
    let base = match baseline {
        Some(b) => {
            let b = RunData::load(b, None).with_context(|| format!("baseline {}", b.display()))?;
            let (l, m) = (&data.settings.launch, &b.settings.launch);
            // Step-by-step overlays compare like with like only on the same
            // truth: say so when the seeds or scenarios differ, but draw.
            if l.seed != m.seed || l.targets != m.targets || l.steps != m.steps {
                eprintln!(
                    "colro plot: note: baseline {} (seed {}, {} steps) is not the same scenario \
                     instance as {} (seed {}, {} steps); the overlay compares different truths",
                    b.dir.display(),
                    m.seed,
                    m.steps,
                    data.dir.display(),
                    l.seed,
                    l.steps
                );
            }
            Some(b)
        }
        None => None,
    };
    prepare(out)?;
    let mut written = run_figs::all(&data, base.as_ref(), out)?;
    // Several targets: the assignment's figures too (none for one target).
    if multi_figs::applies(&data) {
        written.extend(multi_figs::all(&data, base.as_ref(), out)?);
    }
    Ok(written)
}

/// `colro run --plot`: the run's figures into RUN_DIR/figures. A figure
/// that cannot be drawn (a lost agent left no trace) is reported, not made
/// the run's failure: the run's own exit code says how the run went.
/// With `json` (stdout holds the summary alone) the note goes to stderr.
pub fn after_run(dir: &Path, quiet: bool, json: bool) {
    match write_run_figures(dir, None, &dir.join("figures")) {
        Ok(files) if !quiet => {
            let note = format!(
                "figures: {} PNG(s) in {}",
                files.len(),
                dir.join("figures").display()
            );
            if json {
                eprintln!("{note}");
            } else {
                println!("{note}");
            }
        }
        Ok(_) => {}
        Err(e) => eprintln!("colro: warning: no figures: {e:#}"),
    }
}

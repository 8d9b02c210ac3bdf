//! `colro plot DIR`: the figures of whatever DIR holds: a run, a Monte
//! Carlo study (runs.csv), a sweep over p (sweep.csv) or over the loss rate
//! (loss.csv), or the JSON file of `colro bench step --json`.

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::Args;
use colro_plot::{prepare, scaling_fig, write_run_figures};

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

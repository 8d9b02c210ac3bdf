//! The figures: PNGs of a run (the paper's Figs. 3–12, the assignment's
//! with several targets, GOSPA's parts, and with unknown association the
//! detections and tracks), drawn from the loaded run; of the studies (Fig.
//! 13, the study over time, the Pareto front, the loss sweep), drawn from
//! the plain series the studies give; and of `colro bench step --json`'s
//! rows (`scaling.png`). plotters draws into memory; the `png`
//! crate writes the file. No external tools, no system fonts.

mod canvas;
mod detections_fig;
mod gospa_fig;
pub mod loss_fig;
mod multi_figs;
mod run_figs;
pub mod scaling_fig;
pub mod study;
#[cfg(test)]
mod test_records;
mod text;
pub mod time_fig;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use colro_data::inspect::RunData;

/// Create the figures' directory `out`.
pub fn prepare(out: &Path) -> Result<()> {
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
    // Several targets or unknown association: GOSPA's parts.
    if gospa_fig::parts_apply(&data) {
        let p = out.join("gospa-parts.png");
        gospa_fig::draw_parts(&p, &data)?;
        written.push(p);
    }
    // Unknown association: the detections and the tracks.
    if detections_fig::applies(&data) {
        let p = out.join("detections.png");
        detections_fig::draw(&p, &data)?;
        written.push(p);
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

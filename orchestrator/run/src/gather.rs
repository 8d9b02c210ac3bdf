//! `colro gather PART_DIR… --out RUN_DIR`: the parts of one run over
//! several hosts (`colro run --only`, each with its `part.json`) joined
//! into the run directory one `colro run` would have written: the traces
//! as the processes wrote them, `launch.toml`, the logs, and
//! `summary.json` computed from the traces (docs/hosts.md).
//!
//! Everything is checked before anything is written: the parts must be of
//! one run (run id, launch file as resolved) and hold every process of it
//! exactly once.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context as _, Result};
use clap::Args;
use colro_core::settings::Settings;

use crate::hosts::Part;
use colro_data::rundir::PART;
use colro_data::{EXIT_DEGRADED, Usage, report};

#[derive(Args, Debug)]
pub struct GatherArgs {
    /// Part directories (`colro run --only` on each host), together holding
    /// target-sim and every agent of one run exactly once.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// The run directory to write: must not exist or be empty.
    #[arg(long)]
    pub out: PathBuf,
    /// Don't print the summary table.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print the summary as one JSON object on stdout (as `colro run --json`).
    #[arg(long)]
    pub json: bool,
}

/// One part, read and checked against the first.
struct Input {
    dir: PathBuf,
    part: Part,
}

/// A part's resolved launch file, as text and as settings.
fn launch_of(dir: &Path) -> Result<(String, Settings)> {
    let p = dir.join("launch.toml");
    let text = fs::read_to_string(&p).map_err(|e| {
        Usage(format!(
            "{}: cannot read ({e}): not a part of a run",
            p.display()
        ))
    })?;
    let settings = colro_core::settings::parse_saved(&p.display().to_string(), &text)?;
    Ok((text, settings))
}

/// How two resolved launch files differ, in the words a user set them with.
fn launch_difference(a: &Settings, b: &Settings) -> String {
    let (a, b) = (&a.launch, &b.launch);
    if a.scenario != b.scenario {
        format!("scenario {}, not {}", b.scenario, a.scenario)
    } else if a.seed != b.seed {
        format!("seed {}, not {}", b.seed, a.seed)
    } else if a.mode != b.mode {
        format!("mode {}, not {}", b.mode.as_str(), a.mode.as_str())
    } else {
        "another launch file or --set".into()
    }
}

/// Which part holds each process: target-sim's, then agent i's. A usage
/// error naming the directories when one is held twice or by none.
fn owners(inputs: &[Input], n: usize) -> Result<(usize, Vec<usize>)> {
    let mut sim: Option<usize> = None;
    let mut agents: Vec<Option<usize>> = vec![None; n];
    for (k, input) in inputs.iter().enumerate() {
        let here = input.dir.display();
        if input.part.target_sim {
            if let Some(first) = sim {
                return Err(Usage(format!(
                    "{here}: target-sim is also in {}: a process in two parts",
                    inputs[first].dir.display()
                ))
                .into());
            }
            sim = Some(k);
        }
        for &i in &input.part.agents {
            let slot = agents.get_mut(i).ok_or_else(|| {
                Usage(format!(
                    "{here}: agent {i}, but the run has {n} UAV(s) (its {PART} is not this launch file's)"
                ))
            })?;
            if let Some(first) = slot {
                return Err(Usage(format!(
                    "{here}: agent {i} is also in {}: a process in two parts",
                    inputs[*first].dir.display()
                ))
                .into());
            }
            *slot = Some(k);
        }
    }
    let given = || {
        inputs
            .iter()
            .map(|i| i.dir.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let sim = sim.ok_or_else(|| {
        Usage(format!(
            "no part holds target-sim (parts: {}); gather every host's part",
            given()
        ))
    })?;
    let missing: Vec<String> = (0..n)
        .filter(|&i| agents[i].is_none())
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(Usage(format!(
            "no part holds agent(s) {} of the run's {n} (parts: {}); gather every host's part",
            missing.join(", "),
            given()
        ))
        .into());
    }
    Ok((
        sim,
        agents.into_iter().map(|a| a.expect("checked")).collect(),
    ))
}

/// The files of one process, required first (its trace), then the
/// optional ones (timing, log: a process that failed early may lack them).
fn files_of(agent: Option<usize>) -> (String, [String; 2]) {
    match agent {
        None => (
            "truth.jsonl".into(),
            ["target-sim.timing.jsonl".into(), "target-sim.log".into()],
        ),
        Some(i) => (
            format!("agent-{i}.jsonl"),
            [format!("agent-{i}.timing.jsonl"), format!("agent-{i}.log")],
        ),
    }
}

pub fn gather(args: GatherArgs) -> Result<ExitCode> {
    let nonempty = fs::read_dir(&args.out).is_ok_and(|mut d| d.next().is_some());
    if nonempty || args.out.is_file() {
        return Err(Usage(format!(
            "--out {}: exists and is not empty; gather writes only into a new or empty directory",
            args.out.display()
        ))
        .into());
    }
    let mut inputs: Vec<Input> = Vec::new();
    let (first_text, settings) = launch_of(&args.dirs[0])?;
    for dir in &args.dirs {
        let part = Part::read(dir)?;
        let (text, s) = launch_of(dir)?;
        if let Some(first) = inputs.first() {
            if part.run_id != first.part.run_id {
                return Err(Usage(format!(
                    "{}: run id {}, not {} as in {}: parts of different runs",
                    dir.display(),
                    part.run_id,
                    first.part.run_id,
                    first.dir.display()
                ))
                .into());
            }
            if text != first_text {
                return Err(Usage(format!(
                    "{}: launch.toml differs from {}'s ({}): parts of different runs",
                    dir.display(),
                    first.dir.display(),
                    launch_difference(&settings, &s)
                ))
                .into());
            }
        }
        inputs.push(Input {
            dir: dir.clone(),
            part,
        });
    }
    let n = settings.n();
    let (sim, agents) = owners(&inputs, n)?;
    // Every process's trace where its part says it ran.
    let mut copies: Vec<(PathBuf, String)> = Vec::new();
    let who =
        std::iter::once((sim, None)).chain(agents.iter().enumerate().map(|(i, &k)| (k, Some(i))));
    for (k, agent) in who {
        let dir = &inputs[k].dir;
        let (trace, optional) = files_of(agent);
        if !dir.join(&trace).is_file() {
            return Err(Usage(format!(
                "{}: its {PART} lists {} but {trace} is not there",
                dir.display(),
                agent.map_or("target-sim".into(), |i| format!("agent {i}"))
            ))
            .into());
        }
        copies.push((dir.join(&trace), trace));
        for f in optional {
            if dir.join(&f).is_file() {
                copies.push((dir.join(&f), f));
            }
        }
    }
    let mut failed: Vec<u32> = inputs
        .iter()
        .flat_map(|i| i.part.failed.iter().copied())
        .collect();
    failed.sort_unstable();
    let mut restarts: Vec<u32> = inputs
        .iter()
        .flat_map(|i| i.part.restarts.iter().copied())
        .collect();
    restarts.sort_unstable();
    // The parts ran side by side: the run took as long as the longest.
    let wall = inputs.iter().map(|i| i.part.wall_s).fold(0.0, f64::max);
    // Every trace is read whole where it is before anything is written: a
    // part's trace that does not read (cut mid-record, a step twice) is
    // refused naming its file and line, and --out stays as it was.
    let at = |k: usize, name: String| inputs[k].dir.join(name);
    let mut summary = report::summarize_files(
        &at(sim, "truth.jsonl".into()),
        |i| {
            (
                at(agents[i], format!("agent-{i}.jsonl")),
                at(agents[i], format!("agent-{i}.timing.jsonl")),
            )
        },
        &settings,
        false,
        Some(wall),
        &failed,
    )
    .map_err(|e| Usage(format!("{e:#}; nothing gathered")))?;
    summary.restarts = restarts;

    // Held while writing, as a run holds its directory.
    let _claim = colro_data::rundir::claim(&args.out, false)?;
    fs::write(args.out.join("launch.toml"), &first_text).context("writing launch.toml")?;
    for (from, name) in &copies {
        let to = args.out.join(name);
        fs::copy(from, &to)
            .with_context(|| format!("copying {} to {}", from.display(), to.display()))?;
    }
    report::write(&args.out, &summary)?;
    if args.json {
        report::print_json(&summary, &args.out)?;
        eprintln!("run directory: {}", args.out.display());
    } else {
        if !args.quiet {
            report::print(&summary);
        }
        println!("run directory: {}", args.out.display());
    }
    Ok(if summary.lost_agents.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_DEGRADED)
    })
}

//! One driver for every study that runs jobs: a [`Study`] says what its
//! jobs are, what a job's run leaves, and which files its results make;
//! [`drive`] runs it (a share of it with `--shard`, journaled, resumable)
//! and [`merge`] joins its shards. Monte Carlo, the sweep over p and the
//! loss sweep are its implementations.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, Result};
use colro_core::settings::Settings;
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::shard::{self, Manifest, MergeArgs};
use crate::share::Shard;
use crate::studydir::{self, Journaled, Start};
use colro_run::batch::Outcome;

/// What the driver needs of the threads and time a study took, for the
/// files that record them.
#[derive(Clone, Copy, Debug)]
pub struct Ran {
    /// The most worker threads any part used.
    pub threads: usize,
    /// The wall time of the runs (summed over shards after a merge).
    pub wall_s: f64,
}

/// A study: its jobs, in the order shards and merges refer to, and its files.
pub trait Study: Sync {
    /// The study as shard.json and the journal name it.
    const NAME: &'static str;
    /// The command its messages begin with (`colro sweep --loss`).
    const COMMAND: &'static str;
    /// What decides the study's runs and files: equal in every shard of one
    /// study (shard.json's `args`), and all that a merge needs besides the
    /// results.
    type Args: Serialize + DeserializeOwned;
    /// What one job's run leaves: journaled as it ends, a shard's rows.
    type Result: Journaled + Send;

    fn args(&self) -> &Self::Args;

    /// Every job of the whole study, in its order.
    fn jobs(&self) -> &[Settings];

    /// How many consecutive jobs a shard takes together (Monte Carlo: one
    /// run of every solver, so that a shard's runs are pairs).
    fn jobs_per_share(&self) -> usize {
        1
    }

    /// Job `job`'s (its place in [`Study::jobs`]) result from its run.
    fn result(&self, job: usize, outcome: &Outcome) -> Self::Result;

    /// Files a study writes before its jobs run (and a merge before its
    /// results are written).
    fn prepare(_args: &Self::Args, _out: &Path) -> Result<()> {
        Ok(())
    }

    /// The whole study's files from every job's result in job order, then
    /// its report (or `--json`'s object). A study and a merge of its
    /// shards both write through here.
    fn write(
        args: &Self::Args,
        out: &Path,
        results: &[Self::Result],
        ran: Ran,
        json: bool,
        quiet: bool,
    ) -> Result<()>;

    /// A shard's files besides shard.json: its results as rows. Returns the
    /// files written.
    fn write_shard(out: &Path, results: &[Self::Result]) -> Result<Vec<PathBuf>>;

    /// Every job's result back from all the shards' files, in job order;
    /// a missing, doubled or foreign row is an error.
    fn read_shards(args: &Self::Args, dirs: &[PathBuf]) -> Result<Vec<Self::Result>>;
}

/// Where and how a study runs: the options every study command takes.
#[derive(Clone, Debug)]
pub struct Options {
    pub out: PathBuf,
    pub shard: Option<Shard>,
    pub start: Start,
    pub threads: usize,
    pub json: bool,
    pub quiet: bool,
}

/// Run `study`'s jobs (those of `--shard`'s share alone), each journaled
/// as it ends, then write the study's files, or a shard's rows and
/// shard.json.
pub fn drive<S: Study>(study: &S, o: &Options) -> Result<()> {
    let all = study.jobs();
    let per = study.jobs_per_share().max(1);
    let picked: Vec<usize> = match o.shard {
        Some(sh) => sh
            .select((all.len() / per) as u64)?
            .into_iter()
            .flat_map(|u| (u as usize * per)..((u as usize + 1) * per))
            .collect(),
        None => (0..all.len()).collect(),
    };
    let dir = studydir::open(
        &o.out,
        S::NAME,
        study.args(),
        o.shard,
        picked.len() as u64,
        o.start,
    )?;
    S::prepare(study.args(), &o.out)?;
    let jobs: Vec<Settings> = picked.iter().map(|&i| all[i].clone()).collect();
    let t0 = Instant::now();
    let results = studydir::run_jobs(&dir, S::NAME, &jobs, o.threads, o.quiet, &|i, out| {
        study.result(picked[i], out)
    })?;
    let ran = Ran {
        threads: o.threads,
        wall_s: t0.elapsed().as_secs_f64(),
    };
    let Some(sh) = o.shard else {
        S::write(study.args(), &o.out, &results, ran, o.json, o.quiet)?;
        return dir.finish();
    };
    let mut wrote = S::write_shard(&o.out, &results)?;
    wrote.push(shard::write_manifest(
        &o.out,
        &Manifest {
            study: S::NAME.into(),
            colro: env!("CARGO_PKG_VERSION").into(),
            shard: sh,
            args: study.args(),
            threads: ran.threads,
            wall_s: ran.wall_s,
        },
    )?);
    if !o.quiet {
        let names: Vec<String> = wrote.iter().map(|p| p.display().to_string()).collect();
        eprintln!(
            "{}: shard {}/{}: {} run(s); wrote {}",
            S::COMMAND,
            sh.k,
            sh.n,
            results.len(),
            names.join(", ")
        );
    }
    dir.finish()
}

/// `colro merge` of `S`'s shards: the study's files, as the whole study
/// writes them. The wall time is the shards' sum and the threads the most
/// any shard used (neither decides a result).
pub fn merge<S: Study>(m: &MergeArgs) -> Result<()> {
    let ms = shard::read_all::<S::Args>(S::NAME, &m.dirs)?;
    let args = &ms[0].args;
    let results = S::read_shards(args, &m.dirs)?;
    std::fs::create_dir_all(&m.out).with_context(|| format!("creating {}", m.out.display()))?;
    S::prepare(args, &m.out)?;
    let ran = Ran {
        threads: ms.iter().map(|s| s.threads).max().unwrap_or(1),
        wall_s: ms.iter().map(|s| s.wall_s).sum(),
    };
    S::write(args, &m.out, &results, ran, m.json, m.quiet)
}

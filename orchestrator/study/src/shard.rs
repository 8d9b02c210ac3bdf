//! Studies across machines: `--shard K/N` runs one share of a
//! Monte Carlo study or a sweep, and `colro merge` joins the shares into the
//! files the whole study would have written.
//!
//! A shard runs exactly the jobs of the whole study that are its share, with
//! the same seeds and settings, so each run's results are the same bits; it
//! writes its runs' rows (and what the study's aggregates need beyond them)
//! and `shard.json`, which says which study it is part of. `merge` checks
//! the shards belong together, puts the rows back in the study's order and
//! calls the study's own aggregation, so the merged files are the study's.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use clap::Args;
use serde::{Deserialize, Serialize};

use crate::share::Shard;
use colro_data::Usage;

/// The file a shard directory is recognized by.
pub const MANIFEST: &str = "shard.json";

/// `shard.json`: which study a shard directory is part of. `study` is the
/// command, `args` everything that decides the study's runs and files
/// (equal in every shard of one study); `threads` and `wall_s` are the
/// shard's own.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Manifest<A> {
    pub study: String,
    /// The version of colro that wrote the shard (empty in shards from
    /// before it was recorded).
    #[serde(default)]
    pub colro: String,
    pub shard: Shard,
    pub args: A,
    pub threads: usize,
    pub wall_s: f64,
}

/// Write `dir/shard.json`.
pub fn write_manifest<A: Serialize>(dir: &Path, m: &Manifest<A>) -> Result<PathBuf> {
    let path = dir.join(MANIFEST);
    std::fs::write(&path, colro_data::json::to_string_pretty(m)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// The study a shard directory belongs to, from its manifest alone.
#[derive(Deserialize)]
pub struct Kind {
    pub study: String,
}

pub fn read_text(dir: &Path) -> Result<(PathBuf, String)> {
    let path = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        Usage(format!(
            "{}: not a shard directory ({e}; `--shard K/N` writes it)",
            path.display()
        ))
    })?;
    Ok((path, text))
}

/// Read every shard's manifest and check they are the N shares of one
/// study: the same study and arguments, each K from 1 to N once.
pub fn read_all<A>(study: &str, dirs: &[PathBuf]) -> Result<Vec<Manifest<A>>>
where
    A: for<'de> Deserialize<'de> + Serialize,
{
    let mut out: Vec<Manifest<A>> = Vec::new();
    for dir in dirs {
        let (path, text) = read_text(dir)?;
        let kind: Kind = serde_json::from_str(&text)
            .map_err(|e| Usage(format!("{}: not a shard manifest: {e}", path.display())))?;
        if kind.study != study {
            return Err(Usage(format!(
                "{}: a shard of a `{}` study, not of the `{study}` study in {}",
                path.display(),
                kind.study,
                dirs[0].display()
            ))
            .into());
        }
        let m: Manifest<A> = serde_json::from_str(&text)
            .map_err(|e| Usage(format!("{}: not a shard manifest: {e}", path.display())))?;
        if let Some(first) = out.first() {
            // The launch file's path is not the study's: its resolved
            // content (`settings`) is.
            let what = if m.colro != first.colro {
                Some(format!(
                    "written by colro {}, the first by colro {}",
                    or_unknown(&m.colro),
                    or_unknown(&first.colro)
                ))
            } else if m.shard.n != first.shard.n {
                Some(format!("N is {}, the first's {}", m.shard.n, first.shard.n))
            } else {
                crate::studydir::differs(
                    &crate::studydir::identity(&first.args, None)?,
                    &crate::studydir::identity(&m.args, None)?,
                )
                .map(|d| format!("{} is, in the first, {}, here {}", d.field, d.was, d.now))
            };
            if let Some(what) = what {
                return Err(Usage(format!(
                    "{}: shard {}/{} of a different study than {}: {what}",
                    path.display(),
                    m.shard.k,
                    m.shard.n,
                    dirs[0].join(MANIFEST).display()
                ))
                .into());
            }
        }
        if let Some(i) = out.iter().position(|o| o.shard.k == m.shard.k) {
            return Err(Usage(format!(
                "{}: shard {}/{} given twice (also {})",
                path.display(),
                m.shard.k,
                m.shard.n,
                dirs[i].join(MANIFEST).display()
            ))
            .into());
        }
        out.push(m);
    }
    let n = out[0].shard.n;
    let missing: Vec<String> = (1..=n)
        .filter(|k| !out.iter().any(|m| m.shard.k == *k))
        .map(|k| format!("{k}/{n}"))
        .collect();
    if !missing.is_empty() {
        return Err(Usage(format!(
            "missing shard(s) {} of the study in {}",
            missing.join(", "),
            dirs[0].display()
        ))
        .into());
    }
    Ok(out)
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Shard directories (written by `monte-carlo --shard` or `sweep --shard`), all N of one study.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Output directory: must not exist or be empty.
    #[arg(long)]
    pub out: PathBuf,
    /// Don't print the table.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print the study's summary object (with `out`) on stdout and nothing
    /// else, as the study's own `--json` does.
    #[arg(long)]
    pub json: bool,
}

/// Put `rows` (from all shards) in the study's order: `index` is a row's
/// place among the study's `len` rows (`None`: not one of them), and every
/// place must be filled exactly once.
pub fn in_order<R>(
    rows: Vec<R>,
    len: usize,
    index: impl Fn(&R) -> Option<usize>,
    file: &str,
) -> Result<Vec<R>> {
    let mut slots: Vec<Option<R>> = (0..len).map(|_| None).collect();
    for r in rows {
        let i = index(&r)
            .filter(|&i| i < len)
            .ok_or_else(|| Usage(format!("{file}: a row that is not one of the study's")))?;
        if slots[i].replace(r).is_some() {
            return Err(Usage(format!(
                "{file}: row {i} of the study is in more than one shard"
            ))
            .into());
        }
    }
    slots
        .into_iter()
        .enumerate()
        .map(|(i, s)| {
            s.ok_or_else(|| Usage(format!("{file}: no shard has row {i} of the study")).into())
        })
        .collect()
}

fn or_unknown(v: &str) -> &str {
    if v.is_empty() {
        "(unrecorded: an older build)"
    } else {
        v
    }
}

/// Read `file` from every shard directory, rows in shard order. Each file
/// must have the columns this colro writes, in its order: a shard from a
/// build with other columns would read with defaults in the missing cells.
pub fn read_rows<R>(dirs: &[PathBuf], file: &str) -> Result<Vec<R>>
where
    R: serde::de::DeserializeOwned + Serialize,
{
    let mut out = Vec::new();
    let mut heads = Vec::new();
    for d in dirs {
        let path = d.join(file);
        out.extend(colro_data::files::read_csv::<R>(&path)?);
        let mut first = String::new();
        use std::io::BufRead as _;
        std::io::BufReader::new(
            std::fs::File::open(&path).with_context(|| format!("reading {}", path.display()))?,
        )
        .read_line(&mut first)
        .with_context(|| format!("reading {}", path.display()))?;
        heads.push((path, first.trim_end().to_string()));
    }
    let Some(row) = out.first() else {
        return Ok(out);
    };
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(row)?;
    let bytes = w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?;
    let text = String::from_utf8(bytes)?;
    let want = text.lines().next().unwrap_or_default();
    for (path, have) in heads {
        if have != want {
            let (h, w): (Vec<&str>, Vec<&str>) =
                (have.split(',').collect(), want.split(',').collect());
            let missing: Vec<&str> = w.iter().filter(|c| !h.contains(c)).copied().collect();
            let unknown: Vec<&str> = h.iter().filter(|c| !w.contains(c)).copied().collect();
            return Err(Usage(format!(
                "{}: not the columns this colro writes (missing: {}; unknown: {}{}); a shard of another build?",
                path.display(),
                if missing.is_empty() { "none".into() } else { missing.join(", ") },
                if unknown.is_empty() { "none".into() } else { unknown.join(", ") },
                if missing.is_empty() && unknown.is_empty() { "; in another order" } else { "" },
            ))
            .into());
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_go_back_in_order_and_gaps_or_doubles_are_refused() {
        // Rows 10, 20, 30 are places 0, 1, 2.
        let place = |r: &u64| r.is_multiple_of(10).then(|| (*r / 10) as usize - 1);
        assert_eq!(
            in_order(vec![30, 10, 20], 3, place, "f").unwrap(),
            [10, 20, 30]
        );
        let e = in_order(vec![30, 10], 3, place, "f").unwrap_err();
        assert!(e.to_string().contains("f: no shard has row 1 "), "{e}");
        let e = in_order(vec![10, 10, 20, 30], 3, place, "f").unwrap_err();
        assert!(
            e.to_string()
                .contains("row 0 of the study is in more than one shard"),
            "{e}"
        );
        assert!(in_order(vec![10, 40], 3, place, "f").is_err());
        assert!(in_order(vec![15], 3, place, "f").is_err());
    }
}

//! `colro merge`: the shards of one study joined into the files the whole
//! study writes, by the merge of the study the first shard names.

use anyhow::Result;

use crate::shard::{Kind, MergeArgs, read_text};
use crate::study;
use colro_data::Usage;

/// `colro merge`: the study the first shard names decides which merge runs.
pub fn merge(args: MergeArgs) -> Result<()> {
    let (path, text) = read_text(&args.dirs[0])?;
    let kind: Kind = serde_json::from_str(&text)
        .map_err(|e| Usage(format!("{}: not a shard manifest: {e}", path.display())))?;
    let nonempty = std::fs::read_dir(&args.out).is_ok_and(|mut d| d.next().is_some());
    if nonempty || args.out.is_file() {
        return Err(Usage(format!(
            "--out {}: exists and is not empty; merge writes only into a new or empty directory",
            args.out.display()
        ))
        .into());
    }
    match kind.study.as_str() {
        crate::mc::STUDY => study::merge::<crate::mc::MonteCarlo>(&args),
        crate::sweep::STUDY => study::merge::<crate::sweep::Sweep>(&args),
        crate::sweep::loss::STUDY => study::merge::<crate::sweep::loss::LossSweep>(&args),
        other => Err(Usage(format!("{}: unknown study `{other}`", path.display())).into()),
    }
}

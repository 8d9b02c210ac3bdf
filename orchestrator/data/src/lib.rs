//! What the commands read and write: run directories and their claim
//! (`rundir`), the launch file's resolution and the record files
//! (`files`), summaries (`report`), the views of a run (`inspect`,
//! `compare_runs`), the rows other commands read back (`rows`), the
//! statistics and paired comparisons, and the JSON the commands print.

pub mod compare_runs;
pub mod files;
pub mod inspect;
pub mod json;
pub mod paired;
pub mod report;
pub mod rows;
pub mod rundir;
pub mod stats;
pub mod table;

/// Exit codes (`colro --help`, docs/protocol.md).
pub const EXIT_ERROR: u8 = 1;
pub const EXIT_BAD_INPUT: u8 = 2;
pub const EXIT_DEGRADED: u8 = 3;
pub const EXIT_INTERRUPTED: u8 = 130;

/// The most runs a study's `--runs` or `--seeds` asks for: a million, far
/// beyond a study's days of CPU, and the job lists stay allocatable.
pub const MAX_STUDY_RUNS: u64 = 1_000_000;

/// A bad argument found after parsing (a directory of the wrong kind, an
/// agent the run does not have): exit 2, like clap's own usage errors.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Usage(pub String);

//! The studies: one driver (`study`) for those that run jobs — Monte Carlo
//! (`mc`, `mc_time`), the sweeps over p and the loss rate (`sweep`) — with
//! their directories and journals (`studydir`), shards (`share`, `shard`)
//! and merges (`merge`); the comparison of two finished studies or runs
//! (`compare`); the benches (`bench`, `bench_step`); and `colro plot`'s
//! choice of figures for a directory (`figures`).

pub mod bench;
pub mod bench_step;
pub mod compare;
pub mod figures;
pub mod mc;
pub mod mc_time;
pub mod merge;
pub mod progress;
pub mod shard;
pub mod share;
pub mod study;
pub mod studydir;
pub mod sweep;

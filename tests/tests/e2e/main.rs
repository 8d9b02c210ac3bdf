//! Every end-to-end test in one test binary, a module per theme.
//!
//! One binary rather than one per file: each integration-test binary is a
//! link of the whole dependency tree (zenoh's too, with `--all-features`),
//! and `cargo test` runs binaries one after the other, each waiting for its
//! slowest test while a core idles. One test: `cargo test -p e2e --test e2e
//! faults::` (a module), or a test's name.

mod beacons;
mod bench_step;
mod cli;
mod deadline;
mod faults;
mod hosts;
mod impair;
mod multi;
mod readme;
mod rundir;
mod safety;
mod scale;
mod sensing;
mod shard;
mod study;
mod tracker;
mod tracks;
mod views;
mod zenoh;
mod zenoh_tls;

//! Standalone `target-sim` binary: the same process `colro run` spawns (as
//! `colro target-sim`), for running one by hand or on another host.

use clap::Parser;

fn main() -> std::process::ExitCode {
    target_sim::main_with(target_sim::Args::parse())
}

//! Standalone `agent` binary: the same process `colro run` spawns (as
//! `colro agent`), for running one by hand or on another host.

use clap::Parser;

fn main() -> std::process::ExitCode {
    agent::main_with(agent::Args::parse())
}

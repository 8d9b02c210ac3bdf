//! The shape of colro's two processes, agent and target-sim: a [`Driver`]
//! connects to its run, takes the run's steps one at a time and finishes;
//! [`main`] runs any driver the same way and turns how it ended into the
//! process's exit code (docs/protocol.md, "Exit codes").
//!
//! Here beside the transports, not in `colro-core`: a driver opens a bus,
//! files and clocks, of which the core knows nothing.

use std::ops::ControlFlow;
use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context, Result};
use colro_core::settings::Settings;

use crate::records;

/// How a driver goes on: `Continue` with what comes next, or `Break`
/// with the process's exit code (its peer fell silent, say).
pub type Flow<T> = ControlFlow<ExitCode, T>;

/// One process of a run. [`main`] reads its launch file and starts its
/// log, calls `connect`, then `step` from step 0 until the run's last step
/// or a `Break`, then `finish` — only after the last step: a process that
/// ends early (a `Break`, an error) drops its driver without it.
pub trait Driver: Sized {
    /// Its command line.
    type Args;
    /// Its name, which begins its error line.
    const NAME: &'static str;

    /// The launch file `args` name.
    fn launch(args: &Self::Args) -> &Path;

    /// Open the ports and take part in the run's start-up
    /// (docs/protocol.md, "Start-up"), up to where step 0 may begin.
    fn connect(args: Self::Args, settings: Settings) -> Result<Flow<Self>>;

    /// The run's number of steps.
    fn steps(&self) -> u64;

    /// Take step `k` (or, where the run went on without this process, the
    /// step it is at); `Continue` with the step to take next.
    fn step(&mut self, k: u64) -> Result<Flow<u64>>;

    /// After the last step: what is left to send, log or write, and the
    /// exit code.
    fn finish(self) -> Result<ExitCode>;
}

/// A process's `main`: run its driver from the launch file to its
/// finish; an error is printed on stderr and ends it with exit code 1, or
/// [`records::EXIT_CANNOT_WRITE`] where a record could not be written.
pub fn main<D: Driver>(args: D::Args) -> ExitCode {
    records::file_size_limit_is_an_error();
    exit_code(D::NAME, run::<D>(args))
}

fn run<D: Driver>(args: D::Args) -> Result<ExitCode> {
    let settings = read_launch(D::launch(&args))?;
    log_to_stderr();
    match D::connect(args, settings)? {
        ControlFlow::Continue(driver) => step_to_finish(driver),
        ControlFlow::Break(code) => Ok(code),
    }
}

/// Step a connected driver from step 0 to its finish, or to a `Break`.
fn step_to_finish<D: Driver>(mut driver: D) -> Result<ExitCode> {
    let mut k = 0;
    while k < driver.steps() {
        match driver.step(k)? {
            ControlFlow::Continue(next) => k = next,
            ControlFlow::Break(code) => return Ok(code),
        }
    }
    driver.finish()
}

fn exit_code(name: &str, ended: Result<ExitCode>) -> ExitCode {
    match ended {
        Ok(code) => code,
        Err(e) => {
            eprintln!("{name}: error: {e:#}");
            if records::is_write_error(e.as_ref()) {
                ExitCode::from(records::EXIT_CANNOT_WRITE)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// The launch file at `path`, validated, with a transport this build has.
fn read_launch(path: &Path) -> Result<Settings> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let file = path.display().to_string();
    let settings = colro_core::settings::parse(&file, &text, &[])?;
    crate::open::check_built(&file, &text, &[], &settings)?;
    Ok(settings)
}

/// The process's log: on stderr, without colours, at `RUST_LOG`'s levels
/// (`info` unless it says otherwise).
fn log_to_stderr() {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    /// A driver of `steps` steps that jumps from step 2 to step 5, breaks
    /// with exit code 3 at `stop_at` and fails at `fail_at`; `calls` has
    /// what was called.
    #[derive(Default)]
    struct Fake {
        steps: u64,
        stop_at: Option<u64>,
        fail_at: Option<u64>,
        calls: Arc<Mutex<Vec<String>>>,
    }

    impl Fake {
        fn call(&self, what: String) {
            self.calls.lock().unwrap().push(what);
        }
    }

    impl Driver for Fake {
        type Args = ();
        const NAME: &'static str = "fake";

        fn launch(_: &()) -> &Path {
            Path::new("")
        }
        fn connect(_: (), _: Settings) -> Result<Flow<Self>> {
            unreachable!("the tests connect a fake themselves")
        }
        fn steps(&self) -> u64 {
            self.steps
        }
        fn step(&mut self, k: u64) -> Result<Flow<u64>> {
            self.call(format!("step {k}"));
            if self.fail_at == Some(k) {
                anyhow::bail!("step {k} failed");
            }
            if self.stop_at == Some(k) {
                return Ok(ControlFlow::Break(ExitCode::from(3)));
            }
            Ok(ControlFlow::Continue(if k == 2 { 5 } else { k + 1 }))
        }
        fn finish(self) -> Result<ExitCode> {
            self.call("finish".into());
            Ok(ExitCode::SUCCESS)
        }
    }

    /// What `fake` was called for, and the exit code it ended with.
    fn calls_of(fake: Fake) -> (ExitCode, Vec<String>) {
        let calls = fake.calls.clone();
        let code = exit_code(Fake::NAME, step_to_finish(fake));
        (code, calls.lock().unwrap().clone())
    }

    #[test]
    fn a_driver_steps_from_0_where_each_step_says_and_finishes_only_after_the_last() {
        let steps = |steps| Fake {
            steps,
            ..Fake::default()
        };
        let (code, calls) = calls_of(steps(7));
        assert_eq!(code, ExitCode::SUCCESS);
        assert_eq!(
            calls,
            ["step 0", "step 1", "step 2", "step 5", "step 6", "finish"]
        );
        // A jump past the last step ends the run as well.
        let (_, calls) = calls_of(steps(4));
        assert_eq!(calls, ["step 0", "step 1", "step 2", "finish"]);
        // A break ends it with its code, without the finish.
        let (code, calls) = calls_of(Fake {
            stop_at: Some(1),
            ..steps(7)
        });
        assert_eq!(code, ExitCode::from(3));
        assert_eq!(calls, ["step 0", "step 1"]);
        // An error is exit code 1.
        let (code, calls) = calls_of(Fake {
            fail_at: Some(5),
            ..steps(7)
        });
        assert_eq!(code, ExitCode::FAILURE);
        assert_eq!(calls, ["step 0", "step 1", "step 2", "step 5"]);
    }

    #[test]
    fn a_record_that_could_not_be_written_is_its_own_exit_code() {
        let failed = records::WriteError {
            path: "truth.jsonl".into(),
            source: std::io::Error::other("disk full"),
        };
        let e = anyhow::Error::new(failed).context("step 3");
        let code = exit_code(Fake::NAME, Err(e));
        assert_eq!(code, ExitCode::from(records::EXIT_CANNOT_WRITE));
    }
}

//! Many in-process runs at once (Monte Carlo, sweeps): spread over the
//! cores, each run in memory, each reduced to its summary. In-process runs
//! give the same traces as multi-process ones (tested), so a batch study is
//! the swarm's real behaviour, only faster.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use colro_core::inproc::{Collect, Timer};
use colro_core::metrics::relabel::labelled;
use colro_core::metrics::{StepPoint, Summary, by_step, summarize};
use colro_core::settings::Settings;

/// Wall-clock timer for the planner call; no deadline.
pub struct WallTimer;

impl Timer for WallTimer {
    fn time(&mut self, f: &mut dyn FnMut(&dyn Fn() -> bool)) -> u64 {
        let t = Instant::now();
        f(&colro_core::planner::never);
        t.elapsed().as_nanos() as u64
    }
}

/// [`WallTimer`] that also paces the steps as target-sim does
/// (`target_sim::Pacer`), for `--in-process` runs, and gives each decision
/// the wall-clock deadline `planner.deadline-ms`, as an agent process does.
pub struct PacedTimer {
    pub pacer: target_sim::Pacer,
    pub deadline: Option<Duration>,
}

impl PacedTimer {
    pub fn new(settings: &Settings) -> Self {
        PacedTimer {
            pacer: target_sim::Pacer::new(settings),
            deadline: settings.launch.planner.deadline(),
        }
    }
}

impl Timer for PacedTimer {
    fn time(&mut self, f: &mut dyn FnMut(&dyn Fn() -> bool)) -> u64 {
        let t = Instant::now();
        match self.deadline {
            Some(d) => f(&|| t.elapsed() >= d),
            None => f(&colro_core::planner::never),
        }
        t.elapsed().as_nanos() as u64
    }
    fn pace(&mut self, k: u64) {
        self.pacer.wait(k);
    }
}

/// One run of a batch: its summary, and the run step by step.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub summary: Summary,
    pub by_step: Vec<StepPoint>,
}

/// Run one configuration in memory and summarize it.
pub fn run_one(settings: &Settings) -> Outcome {
    let mut sink = Collect::default();
    let t0 = Instant::now();
    colro_core::inproc::run(
        settings,
        settings.launch.seed,
        msgs::WIRE_SIZES,
        &mut sink,
        &mut WallTimer,
    );
    let wall = t0.elapsed().as_secs_f64();
    Outcome {
        summary: summarize(
            settings,
            true,
            Some(wall),
            &sink.truth,
            &sink.agents,
            &sink.timing_us,
            &[],
        ),
        // With unknown association the errors are of the matched tracks.
        by_step: match labelled(settings, &sink.truth, &sink.agents) {
            Some((agents, _)) => by_step(settings.launch.steps, &sink.truth, &agents),
            None => by_step(settings.launch.steps, &sink.truth, &sink.agents),
        },
    }
}

/// Run every job on `threads` worker threads; outcomes come back in job
/// order whatever the scheduling, so a study's output is deterministic
/// (apart from its wall-clock fields). `ended(i, outcome)` is called as
/// job i ends, on its worker thread.
pub fn run_all(
    jobs: &[Settings],
    threads: usize,
    ended: &(dyn Fn(usize, &Outcome) + Sync),
) -> Vec<Outcome> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Outcome>>> = Mutex::new(vec![None; jobs.len()]);
    std::thread::scope(|s| {
        for _ in 0..threads.max(1).min(jobs.len().max(1)) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(i) else { break };
                    let outcome = run_one(job);
                    ended(i, &outcome);
                    results.lock().expect("no panics while holding")[i] = Some(outcome);
                }
            });
        }
    });
    results
        .into_inner()
        .expect("poisoned")
        .into_iter()
        .map(|r| r.expect("every job ran"))
        .collect()
}

/// Worker threads for batch studies: the machine's cores.
pub fn default_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

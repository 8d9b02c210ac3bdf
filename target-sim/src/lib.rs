//! `target-sim`: ground truth and noisy sensing for one run, over the run's
//! transport (`msgs::bus`: iceoryx2 on one host, or zenoh).
//!
//! Opens its endpoints — on iceoryx2 it creates every service of the run
//! with the swarm's limits, so that they are fixed before any agent opens
//! them —, prints `READY` on stdout, waits for
//! every agent's ready message, runs the connect phase (every agent up
//! connects its publishers, then reports connected), then the lockstep: truth(k) to
//! `truth.jsonl`, each live UAV's measurement from the position it reported,
//! then every live agent's done(k). An agent silent past the step timeout is
//! declared lost and no longer waited for; one that speaks again (a frozen
//! agent resumed, or a restarted one saying ready) is re-admitted from the
//! next step, which it jumps to, from where target-sim has its UAV. A lost
//! agent's UAV flies its autopilot's failsafe: it brakes to rest from its
//! last reported state (`colro_core::control::halt`), as its peers predict.
//! Math: `colro_core::step::TargetSim`; the process is a driver
//! (`msgs::driver`).

use std::fs::File;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Parser;
use colro_core::AgentSet;
use colro_core::config::Pacing;
use colro_core::control::UavState;
use colro_core::linalg::Vec2;
use colro_core::settings::Settings;
use colro_core::step::TargetSim;
use colro_core::trace::{TimingRecord, to_line};
use msgs::bus::{DoneIn, SimBus};
use msgs::driver::{Driver, Flow};
use msgs::records::RecordFile;
use msgs::{DoneKind, DoneMsg, SenseMsg};

/// Exit codes (docs/protocol.md): 0 every agent finished, 1 error, 4 an
/// agent was lost or never came up.
pub const EXIT_AGENT_LOST: u8 = 4;

#[derive(Parser, Debug)]
#[command(about = "colro ground truth and sensing (spawned by `colro run`)")]
pub struct Args {
    #[arg(long)]
    pub launch: PathBuf,
    #[arg(long)]
    pub run_id: String,
    #[arg(long)]
    pub out: PathBuf,
}

/// The pacing rule of `protocol.pacing` (docs/protocol.md, "Pacing"), for
/// target-sim and for the in-process runner alike: under `realtime`, step k
/// starts no earlier than k·dt of wall time after step 0; under `lockstep`
/// it does not wait.
pub struct Pacer {
    dt: Option<Duration>,
    start: Option<Instant>,
}

impl Pacer {
    pub fn new(settings: &colro_core::settings::Settings) -> Self {
        let l = &settings.launch;
        Pacer {
            dt: (l.protocol.pacing == Pacing::Realtime).then(|| Duration::from_secs_f64(l.dt)),
            start: None,
        }
    }

    /// Block until step k may start (step 0 starts the clock).
    pub fn wait(&mut self, k: u64) {
        let start = *self.start.get_or_insert_with(Instant::now);
        if let Some(dt) = self.dt {
            // A blocking sleep, not a spin.
            let at = start + dt.mul_f64(k as f64);
            std::thread::sleep(at.saturating_duration_since(Instant::now()));
        }
    }
}

/// What target-sim waits for from the agents.
#[derive(Clone, Copy, Debug)]
enum Phase {
    /// Ready: ports open.
    Ready,
    /// Connected: the connect phase is over.
    Connected,
    /// Done with step k.
    Step(u64),
}

/// Whether the `count`-th of a repeated warning is logged: the 1st, 10th,
/// 100th, … (a power of ten).
fn log_at(count: u64) -> bool {
    count > 0 && count == 10u64.pow(count.ilog10())
}

pub fn main_with(args: Args) -> ExitCode {
    msgs::driver::main::<Process>(args)
}

/// Done messages ignored over the run. A flood of dones that do not
/// decode, or from a node that is not the agent they name, logs at its
/// 1st, 10th, 100th, … (a log line per message grew a log by 1.2 MB in
/// 6 s); the dones for a state no UAV can reach at the first only. The
/// counts are logged at the end.
#[derive(Default)]
struct Ignored {
    implausible: u64,
    undecodable: u64,
    impostors: u64,
}

/// Count one more of `count`; whether to log it.
fn tally(count: &mut u64) -> bool {
    *count += 1;
    log_at(*count)
}

impl Ignored {
    /// The counts, once the run is over.
    fn report(&self) {
        if self.implausible > 0 {
            tracing::warn!(
                ignored = self.implausible,
                "dones with a state no UAV can reach, ignored over the run"
            );
        }
        if self.undecodable + self.impostors > 0 {
            tracing::warn!(
                undecodable = self.undecodable,
                impostors = self.impostors,
                "done messages ignored over the run"
            );
        }
    }

    /// A done that decodes, of a known kind, from the agent it names (its
    /// iceoryx2 node or its zenoh key: the bus authenticates the
    /// publisher), one of `n`; None, counted, for any other.
    fn check(&mut self, done: DoneIn, n: usize) -> Option<(DoneMsg, DoneKind, usize)> {
        let DoneIn { publisher, msg } = done;
        // A done of no known kind does not decode either.
        let Ok((d, kind)) = msg.and_then(|d| Ok((d, d.kind()?))) else {
            if tally(&mut self.undecodable) {
                tracing::warn!(
                    ?publisher,
                    count = self.undecodable,
                    "done message that does not decode: ignored"
                );
            }
            return None;
        };
        let i = d.sender as usize;
        if i >= n || publisher != Some(d.sender) {
            if tally(&mut self.impostors) {
                tracing::warn!(
                    claimed = d.sender,
                    count = self.impostors,
                    "done message from a node that is not that agent: ignored"
                );
            }
            return None;
        }
        Some((d, kind, i))
    }
}

/// The agents as target-sim has them: where each one's UAV is (the state
/// its agent last reported, or where its failsafe flew it), which take
/// part, and what their dones said.
struct Swarm {
    settings: Settings,
    positions: Vec<Vec2>,
    velocities: Vec<Vec2>,
    /// The agents taking part.
    alive: AgentSet,
    /// Agents that spoke while not alive: re-admitted at the next step.
    rejoining: AgentSet,
    /// Agents lost at some step, or never up.
    ever_lost: AgentSet,
    ignored: Ignored,
}

impl Swarm {
    fn new(settings: &Settings) -> Swarm {
        let n = settings.n();
        Swarm {
            settings: settings.clone(),
            positions: (0..n).map(|i| settings.uav_start(i).0).collect(),
            velocities: (0..n).map(|i| settings.uav_start(i).1).collect(),
            alive: AgentSet::EMPTY,
            rejoining: AgentSet::EMPTY,
            ever_lost: AgentSet::EMPTY,
            ignored: Ignored::default(),
        }
    }

    /// One step of UAV `i` with its agent silent.
    fn halt(&mut self, i: usize) {
        let uav = &self.settings.launch.uav;
        let s = colro_core::control::halt(
            uav.a_max,
            UavState {
                position: self.positions[i],
                velocity: self.velocities[i],
            },
            self.settings.launch.dt,
        );
        (self.positions[i], self.velocities[i]) = (s.position, s.velocity);
    }

    /// Ready, then the connect phase (docs/protocol.md, "Start-up"), each
    /// within `timeout`: once every agent up has all its subscribers,
    /// every connection can be made before step 0, which then runs under
    /// the ordinary timeouts.
    fn start_up(&mut self, bus: &mut dyn SimBus, timeout: Duration) -> Result<()> {
        let everyone = AgentSet::first(self.settings.n());
        for phase in [Phase::Ready, Phase::Connected] {
            let need = if let Phase::Connected = phase {
                // Where the transport needs it (zenoh), until a message to
                // every agent up will reach it.
                if !bus.connect(self.alive, timeout)? {
                    tracing::warn!("not every agent up was reachable before the connect phase");
                }
                for i in self.alive {
                    bus.send_sense(i, &SenseMsg::connect(self.alive))?;
                }
                self.alive
            } else {
                everyone
            };
            let t = Instant::now();
            self.alive = self.collect(bus, need, phase, timeout)?;
            tracing::info!(
                agents = self.alive.len(),
                ms = t.elapsed().as_millis() as u64,
                "agents {}",
                if let Phase::Ready = phase {
                    "ready"
                } else {
                    "connected"
                }
            );
        }
        if self.alive != everyone {
            tracing::error!(
                missing = %(everyone - self.alive),
                "agents did not come up and connect in {timeout:?} each"
            );
        }
        self.ever_lost = everyone - self.alive;
        Ok(())
    }

    /// Wait (blocking) until every agent in `need` reported what `phase`
    /// asks for, or `timeout`: those that did.
    fn collect(
        &mut self,
        bus: &mut dyn SimBus,
        need: AgentSet,
        phase: Phase,
        timeout: Duration,
    ) -> Result<AgentSet> {
        let deadline = Instant::now() + timeout;
        let mut got = AgentSet::EMPTY;
        loop {
            let mut arrived = Vec::new();
            bus.drain(&mut |d| arrived.push(d))?;
            for done in arrived {
                if let Some(i) = self.take(done, need, phase) {
                    got.insert(i);
                }
            }
            let now = Instant::now();
            if got == need || now >= deadline {
                return Ok(got);
            }
            bus.wait(deadline - now)?;
        }
    }

    /// What one done says in `phase`: the agent it counts for, if any.
    fn take(&mut self, done: DoneIn, need: AgentSet, phase: Phase) -> Option<usize> {
        let (d, kind, i) = self.ignored.check(done, self.settings.n())?;
        let alive = self.alive.contains(i);
        match (phase, kind) {
            (Phase::Ready, DoneKind::Ready) => Some(i),
            (Phase::Connected, DoneKind::Connected) if need.contains(i) => Some(i),
            (Phase::Connected | Phase::Step(_), DoneKind::Ready) => {
                // A restarted agent: it resumes from the state we have of
                // its UAV. If it still counted as alive (its old process
                // died during this step), it needs no more waiting for: it
                // takes part again from the next step, and this step (if
                // it is one: not the connect phase) its UAV flies the
                // failsafe, as a lost one's does.
                if !alive {
                    self.rejoining.insert(i);
                    return None;
                }
                if let Phase::Step(_) = phase {
                    self.halt(i);
                }
                Some(i)
            }
            (Phase::Step(k), DoneKind::Done) if d.k == k && alive => self.flown(i, k, &d),
            (Phase::Step(_), DoneKind::Done) if !alive => {
                // A lost agent speaks again (a frozen one resumed). Its
                // UAV is where its failsafe flew it, not where it thinks:
                // it takes that from its next measurement message.
                self.rejoining.insert(i);
                None
            }
            _ => None,
        }
    }

    /// Agent `i`'s done `d` of step `k`: its UAV's new state, unless no
    /// UAV can reach it (a NaN, a jump): a forged done, never flown or
    /// sensed from; the agent's own comes all the same.
    fn flown(&mut self, i: usize, k: u64, d: &DoneMsg) -> Option<usize> {
        let (p, v) = (Vec2::from(d.position), Vec2::from(d.velocity));
        let from = (self.positions[i], self.velocities[i]);
        if !colro_core::step::plausible_done(&self.settings, from, p, v) {
            if self.ignored.implausible == 0 {
                tracing::warn!(
                    agent = i,
                    k,
                    "done with a state no UAV can reach: ignored (counted at the end)"
                );
            }
            self.ignored.implausible += 1;
            return None;
        }
        self.positions[i] = p;
        self.velocities[i] = v;
        Some(i)
    }

    /// Agents that spoke while not alive take part from step `k`.
    fn readmit(&mut self, k: u64) {
        if !self.rejoining.is_empty() {
            tracing::info!(k, ids = %self.rejoining, "re-admitting agents");
            self.alive |= self.rejoining;
            self.rejoining = AgentSet::EMPTY;
        }
    }

    /// The end of step `k`, whose dones came from `got`: the alive agents
    /// silent past the step timeout are declared lost, and every UAV whose
    /// agent did not report this step (lost now or before, never up, or
    /// restarting) flies its failsafe to k+1.
    fn conclude(&mut self, k: u64, got: AgentSet) {
        if got != self.alive {
            let silent = self.alive - got;
            tracing::warn!(
                k,
                lost = %silent,
                "agents silent past the step timeout: declared lost"
            );
            for i in silent {
                // The state its failsafe starts from, and its peers'
                // picture of it starts from (docs/model.md, "Collision
                // freedom").
                tracing::warn!(
                    k,
                    agent = i,
                    x = self.positions[i].x,
                    y = self.positions[i].y,
                    vx = self.velocities[i].x,
                    vy = self.velocities[i].y,
                    "lost agent's UAV halts from its last reported state"
                );
            }
            self.ever_lost |= silent;
            self.alive = got;
        }
        for i in AgentSet::first(self.settings.n()) - got {
            self.halt(i);
        }
    }
}

/// A record file of target-sim's, created anew.
fn create_record(p: &Path) -> Result<RecordFile> {
    File::create(p)
        .and_then(|f| RecordFile::new(f, p))
        .with_context(|| format!("creating {}", p.display()))
}

/// target-sim's process: its endpoints, the swarm as it has it, the truth
/// and its records, and the pace of the steps.
struct Process {
    bus: Box<dyn SimBus>,
    swarm: Swarm,
    sim: TargetSim,
    /// One whole line per write: a kill leaves only complete records, a
    /// failed write cuts its own part off.
    truth: RecordFile,
    /// When each step started, relative to step 0 (wall clock, apart from
    /// the deterministic traces like the agents' timing files).
    timing: RecordFile,
    pacer: Pacer,
    t0: Instant,
    step_timeout: Duration,
}

impl Driver for Process {
    type Args = Args;
    const NAME: &'static str = "target-sim";

    fn launch(args: &Args) -> &Path {
        &args.launch
    }

    fn connect(args: Args, settings: Settings) -> Result<Flow<Process>> {
        let proto = &settings.launch.protocol;
        // Every service of the run first, with the swarm's limits
        // (iceoryx2), or the listening session (zenoh).
        let mut bus = msgs::open::open_sim(&settings, &args.run_id)?;
        println!("READY");
        std::io::Write::flush(&mut std::io::stdout())?;
        let mut swarm = Swarm::new(&settings);
        swarm.start_up(
            bus.as_mut(),
            Duration::from_millis(proto.startup_timeout_ms),
        )?;
        let truth = create_record(&args.out.join("truth.jsonl"))?;
        let sim = TargetSim::new(&settings, settings.launch.seed);
        let timing = create_record(&args.out.join("target-sim.timing.jsonl"))?;
        Ok(ControlFlow::Continue(Process {
            bus,
            swarm,
            sim,
            truth,
            timing,
            pacer: Pacer::new(&settings),
            t0: Instant::now(),
            step_timeout: Duration::from_millis(proto.step_timeout_ms),
        }))
    }

    fn steps(&self) -> u64 {
        self.swarm.settings.launch.steps
    }

    /// The truth of `k`, each live UAV's measurement, then the dones.
    fn step(&mut self, k: u64) -> Result<Flow<u64>> {
        self.pacer.wait(k);
        let start_us = self.t0.elapsed().as_micros() as u64;
        self.swarm.readmit(k);
        self.truth.append(&to_line(&self.sim.truth_record()))?;
        let sending = msgs::host_clock_us();
        let s = &self.swarm;
        for i in s.alive {
            let sense = self.sim.sense(i, &s.positions);
            let msg = SenseMsg::from_sense(&sense, s.positions[i], s.velocities[i]);
            self.bus.send_sense(i, &msg)?;
        }
        let alive = self.swarm.alive;
        let got =
            self.swarm
                .collect(self.bus.as_mut(), alive, Phase::Step(k), self.step_timeout)?;
        let collected = msgs::host_clock_us();
        // Written when the step ends, with its hops' clock stamps.
        let line = TimingRecord {
            sending_clock_us: Some(sending),
            collected_clock_us: Some(collected),
            cpu_us: Some(msgs::process_cpu_us()),
            ..TimingRecord::start(k, start_us)
        };
        self.timing.append(&to_line(&line))?;
        self.swarm.conclude(k, got);
        self.sim.advance();
        Ok(ControlFlow::Continue(k + 1))
    }

    fn finish(self) -> Result<ExitCode> {
        let Process { bus, swarm, .. } = self;
        drop(bus);
        swarm.ignored.report();
        Ok(if swarm.ever_lost.is_empty() {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(EXIT_AGENT_LOST)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::log_at;

    #[test]
    fn a_repeated_warning_is_logged_at_each_power_of_ten() {
        let at: Vec<u64> = (0..=12_000).filter(|&c| log_at(c)).collect();
        assert_eq!(at, [1, 10, 100, 1000, 10_000]);
        assert!(log_at(10u64.pow(19)) && !log_at(u64::MAX));
    }
}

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
//! Math: `colro_core::step::TargetSim`.

use std::fs::File;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Parser;
use colro_core::AgentSet;
use colro_core::config::Pacing;
use colro_core::control::UavState;
use colro_core::linalg::Vec2;
use colro_core::step::TargetSim;
use colro_core::trace::{TimingRecord, to_line};
use msgs::bus::{DoneIn, SimBus};
use msgs::records::RecordFile;
use msgs::{DoneKind, SenseMsg};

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
    msgs::records::file_size_limit_is_an_error();
    match run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("target-sim: error: {e:#}");
            if msgs::records::is_write_error(e.as_ref()) {
                ExitCode::from(msgs::records::EXIT_CANNOT_WRITE)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

fn run(args: Args) -> Result<ExitCode> {
    let text = std::fs::read_to_string(&args.launch)
        .with_context(|| format!("reading {}", args.launch.display()))?;
    let file = args.launch.display().to_string();
    let settings = colro_core::settings::parse(&file, &text, &[])?;
    msgs::open::check_built(&file, &text, &[], &settings)?;
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
    let (n, run) = (settings.n(), args.run_id.as_str());
    let proto = &settings.launch.protocol;
    let step_timeout = Duration::from_millis(proto.step_timeout_ms);
    let startup_timeout = Duration::from_millis(proto.startup_timeout_ms);

    // Every service of the run first, with the swarm's limits (iceoryx2),
    // or the listening session (zenoh).
    let mut bus = msgs::open::open_sim(&settings, run)?;
    println!("READY");
    std::io::Write::flush(&mut std::io::stdout())?;

    let mut positions: Vec<Vec2> = (0..n).map(|i| settings.uav_start(i).0).collect();
    let mut velocities: Vec<Vec2> = (0..n).map(|i| settings.uav_start(i).1).collect();
    let mut alive = AgentSet::EMPTY;
    let (a_max, dt) = (settings.launch.uav.a_max, settings.launch.dt);
    // One step of a UAV whose agent is silent.
    let halt = |p: &mut Vec2, v: &mut Vec2| {
        let s = colro_core::control::halt(
            a_max,
            UavState {
                position: *p,
                velocity: *v,
            },
            dt,
        );
        (*p, *v) = (s.position, s.velocity);
    };
    // Agents that spoke while not alive: re-admitted at the next step.
    let mut rejoining = AgentSet::EMPTY;
    // Wait (blocking) until every agent in `need` reported what `phase`
    // asks for.
    // Dones ignored for a state no UAV can reach (logged at the end).
    let implausible = std::cell::Cell::new(0u64);
    // Dones that do not decode, and dones from a node that is not the
    // agent they name: a flood of either logs at its 1st, 10th, 100th, …
    // (a log line per message grew a log by 1.2 MB in 6 s), counted at the
    // end.
    let undecodable = std::cell::Cell::new(0u64);
    let impostors = std::cell::Cell::new(0u64);
    let tally = |c: &std::cell::Cell<u64>| {
        c.set(c.get() + 1);
        log_at(c.get())
    };
    let collect = |bus: &mut dyn SimBus,
                   need: AgentSet,
                   phase: Phase,
                   timeout: Duration,
                   alive: AgentSet,
                   rejoining: &mut AgentSet,
                   positions: &mut [Vec2],
                   velocities: &mut [Vec2]|
     -> Result<AgentSet> {
        let deadline = Instant::now() + timeout;
        let mut got = AgentSet::EMPTY;
        loop {
            let mut arrived = Vec::new();
            bus.drain(&mut |d| arrived.push(d))?;
            for DoneIn { publisher, msg } in arrived {
                // A done of no known kind does not decode either.
                let Ok((d, kind)) = msg.and_then(|d| Ok((d, d.kind()?))) else {
                    if tally(&undecodable) {
                        tracing::warn!(
                            ?publisher,
                            count = undecodable.get(),
                            "done message that does not decode: ignored"
                        );
                    }
                    continue;
                };
                let i = d.sender as usize;
                // Only agent i may speak for agent i (its iceoryx2 node or
                // its zenoh key: the bus authenticates the publisher).
                if i >= n || publisher != Some(d.sender) {
                    if tally(&impostors) {
                        tracing::warn!(
                            claimed = d.sender,
                            count = impostors.get(),
                            "done message from a node that is not that agent: ignored"
                        );
                    }
                    continue;
                }
                match (phase, kind) {
                    (Phase::Ready, DoneKind::Ready) => got.insert(i),
                    (Phase::Connected, DoneKind::Connected) if need.contains(i) => got.insert(i),
                    (Phase::Connected | Phase::Step(_), DoneKind::Ready) => {
                        // A restarted agent: it resumes from the state we
                        // have of its UAV. If it still counted as alive
                        // (its old process died during this step), it
                        // needs no more waiting for: it takes part again
                        // from the next step, and this step (if it is one:
                        // not the connect phase) its UAV flies the
                        // failsafe, as a lost one's does.
                        if alive.contains(i) {
                            if let Phase::Step(_) = phase {
                                halt(&mut positions[i], &mut velocities[i]);
                            }
                            got.insert(i);
                        } else {
                            rejoining.insert(i);
                        }
                    }
                    (Phase::Step(k), DoneKind::Done) if d.k == k && alive.contains(i) => {
                        let (p, v) = (Vec2::from(d.position), Vec2::from(d.velocity));
                        // A state no UAV can reach (a NaN, a jump): a forged
                        // done, never flown or sensed from; the agent's own
                        // comes all the same.
                        if !colro_core::step::plausible_done(
                            &settings,
                            (positions[i], velocities[i]),
                            p,
                            v,
                        ) {
                            if implausible.get() == 0 {
                                tracing::warn!(
                                    agent = i,
                                    k,
                                    "done with a state no UAV can reach: ignored (counted at the end)"
                                );
                            }
                            implausible.set(implausible.get() + 1);
                            continue;
                        }
                        got.insert(i);
                        positions[i] = p;
                        velocities[i] = v;
                    }
                    (Phase::Step(_), DoneKind::Done) if !alive.contains(i) => {
                        // A lost agent speaks again (a frozen one resumed).
                        // Its UAV is where its failsafe flew it, not where
                        // it thinks: it takes that from its next
                        // measurement message.
                        rejoining.insert(i);
                    }
                    _ => {}
                }
            }
            let now = Instant::now();
            if got == need || now >= deadline {
                return Ok(got);
            }
            bus.wait(deadline - now)?;
        }
    };
    let everyone = AgentSet::first(n);
    // Ready, then the connect phase (docs/protocol.md, "Start-up"): once
    // every agent up has all its subscribers, every connection can be made
    // before step 0, which then runs under the ordinary timeouts.
    for phase in [Phase::Ready, Phase::Connected] {
        let need = if let Phase::Connected = phase {
            // Where the transport needs it (zenoh), until a message to
            // every agent up will reach it.
            if !bus.connect(alive, startup_timeout)? {
                tracing::warn!("not every agent up was reachable before the connect phase");
            }
            for i in alive {
                bus.send_sense(i, &SenseMsg::connect(alive))?;
            }
            alive
        } else {
            everyone
        };
        let t = Instant::now();
        alive = collect(
            bus.as_mut(),
            need,
            phase,
            startup_timeout,
            alive,
            &mut rejoining,
            &mut positions,
            &mut velocities,
        )?;
        tracing::info!(
            agents = alive.len(),
            ms = t.elapsed().as_millis() as u64,
            "agents {}",
            if let Phase::Ready = phase {
                "ready"
            } else {
                "connected"
            }
        );
    }
    if alive != everyone {
        tracing::error!(
            missing = %(everyone - alive),
            "agents did not come up and connect in {startup_timeout:?} each"
        );
    }
    let mut ever_lost = everyone - alive;
    let truth_path = args.out.join("truth.jsonl");
    let mut truth = File::create(&truth_path)
        .and_then(|f| RecordFile::new(f, &truth_path))
        .with_context(|| format!("creating {}", truth_path.display()))?;
    let mut sim = TargetSim::new(&settings, settings.launch.seed);
    // When each step started, relative to step 0 (wall clock, apart from
    // the deterministic traces like the agents' timing files).
    let timing_path = args.out.join("target-sim.timing.jsonl");
    let mut timing = File::create(&timing_path)
        .and_then(|f| RecordFile::new(f, &timing_path))
        .with_context(|| format!("creating {}", timing_path.display()))?;
    let mut pacer = Pacer::new(&settings);
    let t0 = Instant::now();
    for k in 0..settings.launch.steps {
        pacer.wait(k);
        let start_us = t0.elapsed().as_micros() as u64;
        if !rejoining.is_empty() {
            tracing::info!(k, ids = %rejoining, "re-admitting agents");
            alive |= rejoining;
            rejoining = AgentSet::EMPTY;
        }
        // One whole line per write: a kill leaves only complete records, a
        // failed write cuts its own part off.
        truth.append(&to_line(&sim.truth_record()))?;
        let sending = msgs::host_clock_us();
        for i in alive {
            bus.send_sense(
                i,
                &SenseMsg::from_sense(&sim.sense(i, &positions), positions[i], velocities[i]),
            )?;
        }
        let got = collect(
            bus.as_mut(),
            alive,
            Phase::Step(k),
            step_timeout,
            alive,
            &mut rejoining,
            &mut positions,
            &mut velocities,
        )?;
        let collected = msgs::host_clock_us();
        // Written when the step ends, with its hops' clock stamps.
        let line = TimingRecord {
            sending_clock_us: Some(sending),
            collected_clock_us: Some(collected),
            cpu_us: Some(msgs::process_cpu_us()),
            ..TimingRecord::start(k, start_us)
        };
        timing.append(&to_line(&line))?;
        if got != alive {
            tracing::warn!(
                k,
                lost = %(alive - got),
                "agents silent past the step timeout: declared lost"
            );
            for i in alive - got {
                // The state its failsafe starts from, and its peers'
                // picture of it starts from (docs/model.md, "Collision
                // freedom").
                tracing::warn!(
                    k,
                    agent = i,
                    x = positions[i].x,
                    y = positions[i].y,
                    vx = velocities[i].x,
                    vy = velocities[i].y,
                    "lost agent's UAV halts from its last reported state"
                );
            }
            ever_lost |= alive - got;
            alive = got;
        }
        // Every UAV whose agent did not report this step (lost now or
        // before, never up, or restarting) flies its failsafe to k+1.
        for i in AgentSet::first(n) - got {
            halt(&mut positions[i], &mut velocities[i]);
        }
        sim.advance();
    }
    drop(bus);
    if implausible.get() > 0 {
        tracing::warn!(
            ignored = implausible.get(),
            "dones with a state no UAV can reach, ignored over the run"
        );
    }
    if undecodable.get() + impostors.get() > 0 {
        tracing::warn!(
            undecodable = undecodable.get(),
            impostors = impostors.get(),
            "done messages ignored over the run"
        );
    }
    Ok(if ever_lost.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_AGENT_LOST)
    })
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

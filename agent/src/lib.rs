//! `agent`: one UAV as its own process — colro's step logic over the run's
//! transport (`msgs::bus`: iceoryx2 on one host, or zenoh).
//!
//! Spawned by the orchestrator (`colro run`); see docs/protocol.md for the
//! step protocol and exit codes. All math is in `colro_core::step::Agent`;
//! this is the driver (`msgs::driver`) that moves its messages and blocks
//! (never spins) between them.

mod mailbox;
mod ports;

use std::fs::{File, OpenOptions};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use colro_core::AgentSet;
use colro_core::control::UavState;
use colro_core::settings::Settings;
use colro_core::step::cells::BeaconGrid;
use colro_core::step::{Agent, Beacon, Done, Sense, neighbours};
use colro_core::trace::{AgentRecord, TimingRecord, to_line};
use mailbox::{Mailbox, SenseMail};
use msgs::driver::{Driver, Flow};
use msgs::records::RecordFile;
use msgs::{DoneKind, DoneMsg, WIRE_SIZES};
use ports::{Beacons, Ports, Resend};

/// Exit codes (docs/protocol.md): 0 done, 1 error, 2 bad arguments or launch
/// file, 3 target-sim went silent, 5 its files could not be written
/// ([`msgs::records::EXIT_CANNOT_WRITE`]).
pub const EXIT_TARGET_SIM_SILENT: u8 = 3;

#[derive(Parser, Debug)]
#[command(about = "One colro UAV (spawned by `colro run`)")]
pub struct Args {
    /// Resolved launch file of the run.
    #[arg(long)]
    pub launch: PathBuf,
    #[arg(long)]
    pub run_id: String,
    #[arg(long)]
    pub id: usize,
    /// Run directory for the trace files.
    #[arg(long)]
    pub out: PathBuf,
    /// A restarted agent: append to the trace, resume from the position in
    /// the first measurement message, re-initialize the filter.
    #[arg(long)]
    pub rejoin: bool,
}

pub fn main_with(args: Args) -> ExitCode {
    msgs::driver::main::<Process>(args)
}

/// Cut a file back to its last newline: the record a killed process was
/// writing when it died (a write of a few KB can be cut at a page) is not
/// a record, and a restarted agent appends after whole ones only.
fn cut_partial_tail(f: &File) -> Result<()> {
    use std::io::{Read, Seek, SeekFrom};
    let len = f.metadata()?.len();
    // Records are a few KB: the last newline is in the last 1 MiB unless
    // the tail is not a trace at all, which is then cut whole.
    let from = len.saturating_sub(1 << 20);
    let mut tail = Vec::new();
    let mut r = f;
    r.seek(SeekFrom::Start(from))?;
    r.read_to_end(&mut tail)?;
    let keep = match tail.iter().rposition(|&c| c == b'\n') {
        Some(i) => from + i as u64 + 1,
        None => from,
    };
    if keep < len {
        f.set_len(keep)?;
        tracing::warn!(cut = len - keep, "a partial last record cut from the trace");
    }
    Ok(())
}

/// The two record files of an agent: its trace and its timing.
struct Records {
    trace: RecordFile,
    timing: RecordFile,
}

impl Records {
    fn open(out: &Path, id: usize, rejoin: bool) -> Result<Records> {
        Ok(Records {
            trace: open_record(&out.join(format!("agent-{id}.jsonl")), rejoin)?,
            timing: open_record(&out.join(format!("agent-{id}.timing.jsonl")), rejoin)?,
        })
    }
}

/// One whole line per write: a process killed at any moment leaves a
/// trace of complete JSON lines, but for the one being written when it
/// died (a write can be cut at a page boundary; a restarted agent cuts
/// it off, [`cut_partial_tail`]). A write that fails cuts its own.
fn open_record(p: &Path, rejoin: bool) -> Result<RecordFile> {
    let mut o = OpenOptions::new();
    if rejoin {
        // Read too: its tail is checked for a cut record.
        o.read(true).append(true).create(true)
    } else {
        o.write(true).create(true).truncate(true)
    };
    let f = o
        .open(p)
        .with_context(|| format!("opening {}", p.display()))?;
    if rejoin {
        cut_partial_tail(&f).with_context(|| format!("mending {}", p.display()))?;
    }
    RecordFile::new(f, p).with_context(|| format!("opening {}", p.display()))
}

/// What an agent waits for its peers and target-sim.
#[derive(Clone, Copy)]
struct Timeouts {
    /// A peer's beacon or shares.
    peer: Duration,
    /// target-sim's measurement: target-sim may itself wait one step
    /// timeout for a silent agent before it sends the next step, so an
    /// agent gives target-sim twice that before it concludes target-sim
    /// is gone.
    sense: Duration,
    /// target-sim's own step timeout: a step of ours that outlasts it
    /// means we were stopped or stalled and target-sim went on without us
    /// (`Ports::wait_sense`).
    sim_step: Duration,
    /// target-sim's start-up timeout (each phase of it).
    startup: Duration,
}

impl Timeouts {
    fn of(settings: &Settings) -> Timeouts {
        let proto = &settings.launch.protocol;
        Timeouts {
            peer: Duration::from_millis(proto.peer_timeout_ms),
            sense: Duration::from_millis(2 * proto.step_timeout_ms),
            sim_step: Duration::from_millis(proto.step_timeout_ms),
            startup: Duration::from_millis(proto.startup_timeout_ms),
        }
    }
}

/// One agent's process: its UAV's step logic, its ports and records, and
/// what it carries from one step to the next.
struct Process {
    settings: Settings,
    id: usize,
    /// Every agent of the run but this one.
    others: AgentSet,
    /// A restarted agent (`--rejoin`).
    rejoin: bool,
    ports: Ports,
    records: Records,
    agent: Agent,
    /// The decision's wall-clock budget (realtime runs with
    /// `planner.deadline-ms` only; validated when the launch file is read).
    budget: Option<Duration>,
    timeouts: Timeouts,
    /// The step whose beacon we last published.
    beacon_sent: Option<u64>,
    /// Peers not waited for: silent at our last step, or not up at the
    /// connect phase; one that comes back is re-admitted when its beacon
    /// arrives.
    lost: AgentSet,
    /// No measurement of target-sim's taken yet.
    first: bool,
    /// Our last done, and when we took our last measurement: a step that
    /// outlasts target-sim's step timeout means we were stopped or stalled
    /// and target-sim went on without us (`Ports::wait_sense`).
    last_done: Option<DoneMsg>,
    step_began: Instant,
}

/// target-sim went silent.
fn silent<T>() -> Flow<T> {
    ControlFlow::Break(ExitCode::from(EXIT_TARGET_SIM_SILENT))
}

impl Driver for Process {
    type Args = Args;
    const NAME: &'static str = "agent";

    fn launch(args: &Args) -> &Path {
        &args.launch
    }

    fn connect(args: Args, settings: Settings) -> Result<Flow<Process>> {
        let (n, id) = (settings.n(), args.id);
        if id >= n {
            bail!("--id {id} but the launch file has {n} UAVs");
        }
        let opened = msgs::open::open_agent(&settings, &args.run_id, id, args.rejoin)?;
        if let Some(cleaned) = opened.cleaned {
            tracing::info!(cleaned, "dead nodes of the run cleaned up");
        }
        let ports = Ports {
            bus: opened.bus,
            mail: Mailbox::new(id, n, colro_core::step::ContentRules::of(&settings)),
            grid: BeaconGrid::of(&settings),
        };
        let records = Records::open(&args.out, id, args.rejoin)?;
        let mut process = Process {
            agent: Agent::new(&settings, id, settings.launch.seed),
            budget: settings.launch.planner.deadline(),
            timeouts: Timeouts::of(&settings),
            others: AgentSet::first(n).without(id),
            settings,
            id,
            rejoin: args.rejoin,
            ports,
            records,
            beacon_sent: None,
            lost: AgentSet::EMPTY,
            first: true,
            last_done: None,
            step_began: Instant::now(),
        };
        if let ControlFlow::Break(code) = process.start_up()? {
            return Ok(ControlFlow::Break(code));
        }
        process.step_began = Instant::now();
        Ok(ControlFlow::Continue(process))
    }

    fn steps(&self) -> u64 {
        self.settings.launch.steps
    }

    /// Step `next_k`, or the later one target-sim is at if we were frozen
    /// and it moved on (we jump to its step).
    fn step(&mut self, next_k: u64) -> Result<Flow<u64>> {
        let Some((sense, sensed)) = self.sense(next_k)? else {
            return Ok(silent());
        };
        let k = sense.0.k;
        let beacons = self.beacons(k, sense.0.heard)?;
        let (record, done, mut marks) = self.decide(k, sense.0, &beacons)?;
        marks.sensed_clock_us = Some(sensed);
        marks.done_clock_us = Some(self.report(k, &done)?);
        self.prepare(k + 1, &beacons)?;
        self.records.trace.append(&to_line(&record))?;
        marks.cpu_us = Some(msgs::process_cpu_us());
        self.records.timing.append(&to_line(&marks))?;
        Ok(ControlFlow::Continue(k + 1))
    }

    fn finish(mut self) -> Result<ExitCode> {
        // target-sim may wait a step timeout for another agent's last done.
        self.ports.bus.finish(self.timeouts.sense)?;
        let (fetched, answered) = self.ports.bus.beacons_fetched();
        if fetched > 0 {
            tracing::info!(
                fetched,
                answered,
                "beacons asked for, which the push had not brought in time"
            );
        }
        Ok(ExitCode::SUCCESS)
    }
}

impl Process {
    /// A done of start-up (ready, connected), from where our UAV starts.
    fn start_done(&self, kind: DoneKind) -> DoneMsg {
        let start = self.agent.state();
        DoneMsg {
            sender: self.id as u32,
            kind: kind as u32,
            k: 0,
            position: start.position.into(),
            velocity: start.velocity.into(),
        }
    }

    /// Ready, then the connect phase (docs/protocol.md, "Start-up"):
    /// target-sim says who is up once every agent reported ready. A
    /// restarted agent skips the connect phase: target-sim sends it a
    /// step's measurements.
    fn start_up(&mut self) -> Result<Flow<()>> {
        // With beacon cells, those around the start before our ready: they
        // then exist before any beacon of step 0, 1 or 2 is sent.
        self.ports.beacon_cells(self.agent.state().position)?;
        self.ports
            .bus
            .send_done(&self.start_done(DoneKind::Ready))?;
        // target-sim may wait a start-up timeout for the slowest agent, in
        // each phase, from about when we started: we give it twice that.
        let startup = self.timeouts.startup;
        if !self.ports.wait_for(2 * startup, Beacons::Later, &|m| {
            m.connect.is_some() || !m.senses.is_empty()
        })? {
            tracing::error!(
                "target-sim started neither the connect phase nor a step within {:?}; ending",
                2 * startup
            );
            return Ok(silent());
        }
        // Peers not up at the connect phase are not waited for at step 0.
        let mail = &self.ports.mail;
        self.lost = self.others - mail.connect.unwrap_or(self.others);
        match mail.connect.filter(|_| mail.senses.is_empty()) {
            Some(up) => self.connect_phase(up),
            None => Ok(ControlFlow::Continue(())),
        }
    }

    /// The connect phase, with the agents `up`: every publisher connects
    /// to its subscribers here, before step 0, with our real beacon of
    /// step 0 as the first message on the beacon service.
    fn connect_phase(&mut self, up: AgentSet) -> Result<Flow<()>> {
        let (id, startup) = (self.id, self.timeouts.startup);
        // The inboxes of the peers we may link with at step 0 (or 1).
        let peers: Vec<_> = (0..self.settings.n())
            .filter(|&j| j != id && up.contains(j))
            .map(|j| (j, self.settings.uav_start(j).0))
            .collect();
        let start = self.agent.state().position;
        self.ports
            .open_inboxes(neighbours(&self.settings, start, &peers))?;
        // Where the transport needs it (zenoh), until a message to every
        // peer up will reach it; a peer not reached then is waited for at
        // step 0 like any other, under the peer timeout. Half a start-up
        // timeout, so that our connected still reaches target-sim within
        // the start-up timeout it allows from its connect message.
        if !self.ports.bus.connect(up & self.others, startup / 2)? {
            tracing::warn!("not every peer up was reachable by the end of the connect phase");
        }
        self.ports.send_beacon(&self.agent, 0)?;
        self.beacon_sent = Some(0);
        self.ports
            .bus
            .send_done(&self.start_done(DoneKind::Connected))?;
        // target-sim starts step 0 once the slowest agent is connected.
        if !self
            .ports
            .wait_for(2 * startup, Beacons::Later, &|m| !m.senses.is_empty())?
        {
            tracing::error!(
                "target-sim did not start step 0 within {:?} of the connect phase; ending",
                2 * startup
            );
            return Ok(silent());
        }
        self.first = false;
        Ok(ControlFlow::Continue(()))
    }

    /// 1. Our measurement from target-sim, of step `next_k` or later, and
    ///    when we took it; None if target-sim went silent. A restarted
    ///    agent's first one may take as long as start-up: target-sim ends
    ///    the step it is in before re-admitting it.
    fn sense(&mut self, next_k: u64) -> Result<Option<(SenseMail, u64)>> {
        let t = self.timeouts;
        let timeout = if self.first { t.startup } else { t.sense };
        let stalled = self.last_done.is_some() && self.step_began.elapsed() > t.sim_step;
        let again = Resend {
            done: self.last_done,
            every: t.peer,
            stalled,
            fresh: t.startup.max(t.sense),
        };
        if !self.ports.wait_sense(timeout, next_k, again)? {
            tracing::error!(
                k = next_k,
                "target-sim sent no measurement within {timeout:?}; ending"
            );
            return Ok(None);
        }
        let sense_msg = self.ports.mail.take_sense(next_k).expect("present");
        let sensed = msgs::host_clock_us();
        self.step_began = Instant::now();
        let k = sense_msg.0.k;
        if k != next_k {
            tracing::warn!(
                from = next_k,
                to = k,
                "catching up: skipping to target-sim's step"
            );
        }
        // Back after a gap, restarted or resumed: our UAV is where its
        // failsafe flew it while we were silent (target-sim's state of it,
        // in this message), not where we last put it.
        if self.first && self.rejoin || k != next_k {
            self.agent.rejoin_at(UavState {
                position: sense_msg.1,
                velocity: sense_msg.2,
            });
            // The cells around where we resume (not our start, nor where
            // we fell silent); this step's beacons were sent before they
            // were open.
            self.ports.beacon_cells(sense_msg.1)?;
        }
        if self.first && self.rejoin {
            tracing::info!(k, "rejoined the run");
        }
        self.first = false;
        self.ports.mail.advance_to(k);
        Ok(Some((sense_msg, sensed)))
    }

    /// 2. Beacons of step `k`: ours out (already, unless we jumped steps
    ///    or are new), then every live peer's in that target-sim says we
    ///    hear (`heard`).
    fn beacons(&mut self, k: u64, heard: AgentSet) -> Result<Vec<Option<Beacon>>> {
        if self.beacon_sent != Some(k) {
            self.ports.send_beacon(&self.agent, k)?;
            self.beacon_sent = Some(k);
        }
        let expect = (heard & self.others) - self.lost;
        self.ports.wait_beacons(k, expect, self.timeouts.peer)?;
        Ok(self.ports.mail.take_beacons(k))
    }

    /// 3–6. The step's stages: links, our measurement to every active
    /// peer's inbox, the measurements we are owed, fused, then the plan
    /// (timed) and the flight. The step's record and done, and its timing
    /// so far.
    fn decide(
        &mut self,
        k: u64,
        sense: Sense,
        beacons: &[Option<Beacon>],
    ) -> Result<(AgentRecord, Done, TimingRecord)> {
        let step = self.agent.begin(k, sense, beacons);
        let links = step.links();
        if !links.lost.is_subset(self.lost) {
            tracing::warn!(
                k,
                lost = %links.lost,
                "peers silent; not waiting for them until they return"
            );
        }
        self.lost = links.lost;

        let (mut step, shares) = step.outgoing();
        let shared = msgs::host_clock_us();
        for (j, share) in shares.iter().filter(|(j, _)| *j != self.id) {
            self.ports.bus.send_share(*j, share)?;
        }

        let expected = step.expected();
        let got = |m: &Mailbox| expected.iter().all(|j| m.has_share(k, j));
        self.ports
            .wait_for(self.timeouts.peer, Beacons::Later, &got)?;
        let shares_in = msgs::host_clock_us();
        for r in self.ports.mail.rejected.drain(..) {
            step.reject(r);
        }
        let step = step.fuse(&self.ports.mail.take_shares(k));

        let t0 = Instant::now();
        let step = match self.budget {
            Some(d) => step.plan_within(&|| t0.elapsed() >= d),
            None => step.plan(),
        };
        let planner_ns = t0.elapsed().as_nanos() as u64;
        let (record, done) = step.conclude(WIRE_SIZES);
        let marks = TimingRecord {
            shared_clock_us: Some(shared),
            shares_in_clock_us: Some(shares_in),
            ..TimingRecord::planner(k, planner_ns)
        };
        Ok((record, done, marks))
    }

    /// 7. The beacon of k+1, then done(k); when the done went. The beacon
    ///    goes first: everything in it (state at k+1, requests and plan
    ///    decided at k) is known, and published now it is in every peer's
    ///    queue before target-sim, which waits for our done(k), wakes them
    ///    for step k+1 — so no beacon round and no beacon wake-up
    ///    (docs/protocol.md). Our window moves first, so that a peer's
    ///    share of k+1 (sent once it has this beacon) is taken.
    fn report(&mut self, k: u64, done: &Done) -> Result<u64> {
        let next_k = k + 1;
        if next_k < self.steps() {
            self.ports.mail.advance_to(next_k);
            self.ports.send_beacon(&self.agent, next_k)?;
            self.beacon_sent = Some(next_k);
        }
        let done_at = msgs::host_clock_us();
        let done_msg = DoneMsg::from_done(done);
        self.ports.bus.send_done(&done_msg)?;
        self.last_done = Some(done_msg);
        Ok(done_at)
    }

    /// Off the critical path, after done(k): the inboxes of step
    /// `next_k`'s possible links (from the `beacons` of k), the beacon
    /// cells around where we will be, and the means to wake the peers of
    /// the links we asked for at `next_k` (iceoryx2's notifiers); those a
    /// peer asks for are opened at their first share.
    fn prepare(&mut self, next_k: u64, beacons: &[Option<Beacon>]) -> Result<()> {
        let peers: Vec<_> = beacons
            .iter()
            .flatten()
            .filter(|b| b.sender as usize != self.id)
            .map(|b| (b.sender as usize, b.position))
            .collect();
        let at = self.agent.state().position;
        self.ports
            .open_inboxes(neighbours(&self.settings, at, &peers))?;
        self.ports.beacon_cells(at)?;
        for j in self.agent.beacon(next_k).requests {
            self.ports.bus.open_wake(j)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_restart_cuts_the_record_its_killed_process_left_half_written() {
        let dir = std::env::temp_dir().join(format!("colro-agent-cut-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("agent-0.jsonl");
        for (before, after) in [
            (
                "{\"k\":0}\n{\"k\":1}\n{\"k\":2,\"pos",
                "{\"k\":0}\n{\"k\":1}\n",
            ),
            ("{\"k\":0}\n", "{\"k\":0}\n"),
            ("", ""),
            ("{\"k\":0,\"cut", ""),
        ] {
            std::fs::write(&p, before).unwrap();
            let f = OpenOptions::new().read(true).append(true).open(&p).unwrap();
            cut_partial_tail(&f).unwrap();
            assert_eq!(std::fs::read_to_string(&p).unwrap(), after, "{before:?}");
            // What is appended next follows the whole records.
            let mut f = RecordFile::new(f, &p).unwrap();
            f.append("{\"k\":9}").unwrap();
            assert_eq!(
                std::fs::read_to_string(&p).unwrap(),
                format!("{after}{{\"k\":9}}\n")
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

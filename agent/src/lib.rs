//! `agent`: one UAV as its own process — colro's step logic over the run's
//! transport (`msgs::bus`: iceoryx2 on one host, or zenoh).
//!
//! Spawned by the orchestrator (`colro run`); see docs/protocol.md for the
//! step protocol and exit codes. All math is in `colro_core::step::Agent`; this is
//! the loop that moves its messages and blocks (never spins) between them.

mod mailbox;

use std::fs::{File, OpenOptions};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use colro_core::AgentSet;
use colro_core::control::UavState;
use colro_core::linalg::Vec2;
use colro_core::step::cells::BeaconGrid;
use colro_core::step::{Agent, neighbours};
use colro_core::trace::{TimingRecord, to_line};
use mailbox::Mailbox;
use msgs::bus::AgentBus;
use msgs::records::RecordFile;
use msgs::{BeaconMsg, DoneKind, DoneMsg, WIRE_SIZES};

/// How [`Ports::wait_sense`] asks a target-sim that went on without us
/// to re-admit us.
struct Resend {
    done: Option<DoneMsg>,
    every: Duration,
    stalled: bool,
    fresh: Duration,
}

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
    msgs::records::file_size_limit_is_an_error();
    match run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("agent: error: {e:#}");
            if msgs::records::is_write_error(e.as_ref()) {
                ExitCode::from(msgs::records::EXIT_CANNOT_WRITE)
            } else {
                ExitCode::FAILURE
            }
        }
    }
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

fn run(args: Args) -> Result<ExitCode> {
    let settings = colro_read(&args.launch)?;
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
    let (n, id, run) = (settings.n(), args.id, args.run_id.as_str());
    if id >= n {
        bail!("--id {id} but the launch file has {n} UAVs");
    }
    let proto = &settings.launch.protocol;
    // target-sim may itself wait one step timeout for a silent agent before
    // it sends the next step, so an agent gives target-sim twice that
    // before it concludes target-sim is gone.
    let (peer_timeout, step_timeout) = (
        Duration::from_millis(proto.peer_timeout_ms),
        Duration::from_millis(2 * proto.step_timeout_ms),
    );

    let opened = msgs::open::open_agent(&settings, run, id, args.rejoin)?;
    if let Some(cleaned) = opened.cleaned {
        tracing::info!(cleaned, "dead nodes of the run cleaned up");
    }
    let mut ports = Ports {
        bus: opened.bus,
        mail: Mailbox::new(id, n, colro_core::step::ContentRules::of(&settings)),
        grid: BeaconGrid::of(&settings),
    };

    // One whole line per write: a process killed at any moment leaves a
    // trace of complete JSON lines, but for the one being written when it
    // died (a write can be cut at a page boundary; a restarted agent cuts
    // it off, [`cut_partial_tail`]). A write that fails cuts its own.
    let open = |name: String| -> Result<RecordFile> {
        let p = args.out.join(name);
        let mut o = OpenOptions::new();
        if args.rejoin {
            // Read too: its tail is checked for a cut record.
            o.read(true).append(true).create(true)
        } else {
            o.write(true).create(true).truncate(true)
        };
        let f = o
            .open(&p)
            .with_context(|| format!("opening {}", p.display()))?;
        if args.rejoin {
            cut_partial_tail(&f).with_context(|| format!("mending {}", p.display()))?;
        }
        RecordFile::new(f, &p).with_context(|| format!("opening {}", p.display()))
    };
    let mut trace = open(format!("agent-{id}.jsonl"))?;
    let mut timing = open(format!("agent-{id}.timing.jsonl"))?;

    let mut agent = Agent::new(&settings, id, settings.launch.seed);
    // The decision's wall-clock budget (realtime runs with
    // `planner.deadline-ms` only; validated when the launch file is read).
    let decision_budget = settings.launch.planner.deadline();
    let start = agent.state();
    // With beacon cells, those around the start before our ready: they
    // then exist before any beacon of step 0, 1 or 2 is sent.
    ports.beacon_cells(start.position)?;
    let done_msg = |kind: DoneKind| DoneMsg {
        sender: id as u32,
        kind: kind as u32,
        k: 0,
        position: start.position.into(),
        velocity: start.velocity.into(),
    };
    ports.bus.send_done(&done_msg(DoneKind::Ready))?;

    let others = AgentSet::first(n).without(id);
    // The step whose beacon we last published.
    let mut beacon_sent: Option<u64> = None;

    // The connect phase (docs/protocol.md, "Start-up"): target-sim says
    // who is up once every agent reported ready; then every publisher
    // connects to its subscribers here, before step 0, with our real
    // beacon of step 0 as the first message on the beacon service. A
    // restarted agent skips it: target-sim sends it a step's measurements.
    // target-sim may wait a start-up timeout for the slowest agent, in each
    // phase, from about when we started: we give it twice that.
    let startup = Duration::from_millis(proto.startup_timeout_ms);
    if !ports.wait_for(2 * startup, Beacons::Later, &|m| {
        m.connect.is_some() || !m.senses.is_empty()
    })? {
        tracing::error!(
            "target-sim started neither the connect phase nor a step within {:?}; ending",
            2 * startup
        );
        return Ok(ExitCode::from(EXIT_TARGET_SIM_SILENT));
    }
    // Peers not up at the connect phase are not waited for at step 0; one
    // that comes up later is re-admitted when its beacon arrives.
    let mut lost: AgentSet = others - ports.mail.connect.unwrap_or(others);
    let mut first = true;
    if let Some(up) = ports.mail.connect.filter(|_| ports.mail.senses.is_empty()) {
        // The inboxes of the peers we may link with at step 0 (or 1).
        let peers: Vec<_> = (0..n)
            .filter(|&j| j != id && up.contains(j))
            .map(|j| (j, settings.uav_start(j).0))
            .collect();
        ports.open_inboxes(neighbours(&settings, start.position, &peers))?;
        // Where the transport needs it (zenoh), until a message to every
        // peer up will reach it; a peer not reached then is waited for at
        // step 0 like any other, under the peer timeout. Half a start-up
        // timeout, so that our connected still reaches target-sim within
        // the start-up timeout it allows from its connect message.
        if !ports.bus.connect(up & others, startup / 2)? {
            tracing::warn!("not every peer up was reachable by the end of the connect phase");
        }
        ports.send_beacon(&agent, 0)?;
        beacon_sent = Some(0);
        ports.bus.send_done(&done_msg(DoneKind::Connected))?;
        // target-sim starts step 0 once the slowest agent is connected.
        if !ports.wait_for(2 * startup, Beacons::Later, &|m| !m.senses.is_empty())? {
            tracing::error!(
                "target-sim did not start step 0 within {:?} of the connect phase; ending",
                2 * startup
            );
            return Ok(ExitCode::from(EXIT_TARGET_SIM_SILENT));
        }
        first = false;
    }

    let steps = settings.launch.steps;
    let mut next_k = 0u64;
    // Our last done, and when we took our last measurement: a step that
    // outlasts target-sim's step timeout means we were stopped or stalled
    // and target-sim went on without us (`Ports::wait_sense`).
    let mut last_done: Option<DoneMsg> = None;
    let mut step_began = Instant::now();
    let sim_step_timeout = Duration::from_millis(proto.step_timeout_ms);
    while next_k < steps {
        // 1. our measurement from target-sim: step next_k, or later if we
        //    were frozen and target-sim moved on (we jump to its step).
        //    A restarted agent's first one may take as long as start-up:
        //    target-sim ends the step it is in before re-admitting it.
        let timeout = if first { startup } else { step_timeout };
        let stalled = last_done.is_some() && step_began.elapsed() > sim_step_timeout;
        let again = Resend {
            done: last_done,
            every: peer_timeout,
            stalled,
            fresh: startup.max(step_timeout),
        };
        if !ports.wait_sense(timeout, next_k, again)? {
            tracing::error!(
                k = next_k,
                "target-sim sent no measurement within {timeout:?}; ending"
            );
            return Ok(ExitCode::from(EXIT_TARGET_SIM_SILENT));
        }
        let sense_msg = ports.mail.take_sense(next_k).expect("present");
        let sensed = msgs::host_clock_us();
        step_began = Instant::now();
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
        if first && args.rejoin || k != next_k {
            agent.rejoin_at(UavState {
                position: sense_msg.1,
                velocity: sense_msg.2,
            });
            // The cells around where we resume (not our start, nor where
            // we fell silent); this step's beacons were sent before they
            // were open.
            ports.beacon_cells(sense_msg.1)?;
        }
        if first && args.rejoin {
            tracing::info!(k, "rejoined the run");
        }
        first = false;
        ports.mail.advance_to(k);

        // 2. beacons: ours out (already, unless we jumped steps or are
        //    new), every live peer's in that target-sim says we hear.
        if beacon_sent != Some(k) {
            ports.send_beacon(&agent, k)?;
            beacon_sent = Some(k);
        }
        // Every live peer we hear.
        ports.wait_beacons(k, (sense_msg.0.heard & others) - lost, peer_timeout)?;
        let beacons = ports.mail.take_beacons(k);
        let step = agent.begin(k, sense_msg.0, &beacons);
        let links = step.links();
        if !links.lost.is_subset(lost) {
            tracing::warn!(
                k,
                lost = %links.lost,
                "peers silent; not waiting for them until they return"
            );
        }
        lost = links.lost;

        // 3. our measurement to every active peer's inbox.
        let (mut step, shares) = step.outgoing();
        let shared = msgs::host_clock_us();
        for (j, share) in shares.iter().filter(|(j, _)| *j != id) {
            ports.bus.send_share(*j, share)?;
        }

        // 4. the measurements we are owed, then fuse.
        let expected = step.expected();
        let got = |m: &Mailbox| expected.iter().all(|j| m.has_share(k, j));
        ports.wait_for(peer_timeout, Beacons::Later, &got)?;
        let shares_in = msgs::host_clock_us();
        for r in ports.mail.rejected.drain(..) {
            step.reject(r);
        }
        let step = step.fuse(&ports.mail.take_shares(k));

        // 5–6. plan (timed), fly, record, report.
        let t0 = Instant::now();
        let step = match decision_budget {
            Some(d) => step.plan_within(&|| t0.elapsed() >= d),
            None => step.plan(),
        };
        let planner_ns = t0.elapsed().as_nanos() as u64;
        let (record, done) = step.conclude(WIRE_SIZES);
        next_k = k + 1;
        // 7. the beacon of k+1, before done(k): everything in it (state at
        //    k+1, requests and plan decided at k) is known, and published
        //    now it is in every peer's queue before target-sim, which waits
        //    for our done(k), wakes them for step k+1 — so no beacon round
        //    and no beacon wake-up (docs/protocol.md). Our window moves
        //    first, so that a peer's share of k+1 (sent once it has this
        //    beacon) is taken.
        if next_k < steps {
            ports.mail.advance_to(next_k);
            ports.send_beacon(&agent, next_k)?;
            beacon_sent = Some(next_k);
        }
        let done_at = msgs::host_clock_us();
        let done_msg = DoneMsg::from_done(&done);
        ports.bus.send_done(&done_msg)?;
        last_done = Some(done_msg);
        // Off the critical path: the inboxes of the next step's possible
        // links, then the trace.
        let peers: Vec<_> = beacons
            .iter()
            .flatten()
            .filter(|b| b.sender as usize != id)
            .map(|b| (b.sender as usize, b.position))
            .collect();
        ports.open_inboxes(neighbours(&settings, agent.state().position, &peers))?;
        ports.beacon_cells(agent.state().position)?;
        // And the means to wake the peers of the links we asked for at
        // k+1 (iceoryx2's notifiers); those a peer asks for are opened at
        // their first share.
        let asked = agent.beacon(next_k).requests;
        for j in asked {
            ports.bus.open_wake(j)?;
        }
        trace.append(&to_line(&record))?;
        let marks = TimingRecord {
            sensed_clock_us: Some(sensed),
            shared_clock_us: Some(shared),
            shares_in_clock_us: Some(shares_in),
            done_clock_us: Some(done_at),
            cpu_us: Some(msgs::process_cpu_us()),
            ..TimingRecord::planner(k, planner_ns)
        };
        timing.append(&to_line(&marks))?;
    }
    // target-sim may wait a step timeout for another agent's last done.
    ports.bus.finish(step_timeout)?;
    let (fetched, answered) = ports.bus.beacons_fetched();
    if fetched > 0 {
        tracing::info!(
            fetched,
            answered,
            "beacons asked for, which the push had not brought in time"
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Whether a wait reads the beacons: only the beacon wait needs them, and
/// each beacon subscriber is a read at every wake-up.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Beacons {
    Now,
    Later,
}

/// An agent's endpoints (over whichever transport the launch file names)
/// and what they delivered and it has not used yet.
struct Ports {
    bus: Box<dyn AgentBus>,
    mail: Mailbox,
    /// The beacon cells (`uav.r-beacon`), or None: one beacon service.
    grid: Option<BeaconGrid>,
}

impl Ports {
    /// Block until `ready(mail)` or `timeout`; false on timeout. Drains
    /// after every wake-up (they coalesce) and never spins; the beacons
    /// only in the beacon wait.
    fn wait_for(
        &mut self,
        timeout: Duration,
        beacons: Beacons,
        ready: &dyn Fn(&Mailbox) -> bool,
    ) -> Result<bool> {
        let deadline = Instant::now() + timeout;
        loop {
            let mail = &mut self.mail;
            self.bus
                .drain(beacons == Beacons::Now, &mut |r| mail.admit(r))?;
            if ready(&self.mail) {
                return Ok(true);
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(false);
            }
            self.bus.wait(deadline - now)?;
        }
    }

    /// Wait up to `timeout` for target-sim's measurement of step `k` or
    /// later. If we were stopped or stalled past target-sim's step timeout
    /// (`again.stalled`, or a wait here that overslept by a second), it
    /// has declared us lost and re-admits us when it hears a done of ours;
    /// the one we sent may have been dropped while the transport's
    /// sessions were down (zenoh closes them past its lease), so our last
    /// done goes again every `again.every`, and the wait starts afresh
    /// (`again.fresh`) from when we noticed.
    fn wait_sense(&mut self, timeout: Duration, k: u64, again: Resend) -> Result<bool> {
        let ready = |m: &Mailbox| m.senses.iter().any(|s| s.0.k >= k);
        let slack = Duration::from_secs(1);
        let mut stalled = again.stalled;
        let mut deadline = Instant::now() + if stalled { again.fresh } else { timeout };
        if stalled {
            tracing::warn!(
                k,
                "stalled past the step timeout; asking target-sim to re-admit us"
            );
        }
        loop {
            if stalled && let Some(d) = &again.done {
                self.bus.send_done(d)?;
            }
            let slice = again
                .every
                .min(deadline.saturating_duration_since(Instant::now()));
            let t = Instant::now();
            if self.wait_for(slice, Beacons::Later, &ready)? {
                return Ok(true);
            }
            let now = Instant::now();
            if !stalled && now - t > slice + slack {
                tracing::warn!(
                    k,
                    stopped_ms = (now - t).as_millis() as u64,
                    "resumed after a stop; asking target-sim to re-admit us"
                );
                stalled = true;
                deadline = now + again.fresh;
            }
            if now >= deadline {
                return Ok(false);
            }
        }
    }

    /// Wait (up to `timeout`) for the beacon of step k of every peer in
    /// `expect`. Those the push has not brought by the first look
    /// are asked for, once, where the transport may have dropped them
    /// (zenoh's cells: `AgentBus::fetch_beacons`); a peer whose beacon
    /// still does not come is the step logic's to call lost.
    fn wait_beacons(&mut self, k: u64, expect: AgentSet, timeout: Duration) -> Result<()> {
        let owed =
            |m: &Mailbox| -> AgentSet { expect.iter().filter(|&j| !m.has_beacon(k, j)).collect() };
        let want = |m: &Mailbox| owed(m).is_empty();
        if !self.wait_for(Duration::ZERO, Beacons::Now, &want)? {
            self.bus.fetch_beacons(k, owed(&self.mail), timeout)?;
            self.wait_for(timeout, Beacons::Now, &want)?;
        }
        Ok(())
    }

    /// Publish our beacon of step k. It wakes nobody: it is published
    /// before our done(k − 1), so it is in every peer's queue before
    /// target-sim's measurements of step k wake them.
    fn send_beacon(&mut self, agent: &Agent, k: u64) -> Result<()> {
        let beacon = agent.beacon(k);
        let cell = self.grid.map(|g| g.cell(beacon.position));
        self.bus
            .send_beacon(cell, &BeaconMsg::from_beacon(&beacon))?;
        Ok(())
    }

    /// With beacon cells, the cells' ports for an agent that will be at
    /// `next` (`colro_core::step::cells`: opened a step ahead, off the
    /// step's critical path).
    fn beacon_cells(&mut self, next: Vec2) -> Result<()> {
        if let Some(g) = self.grid {
            self.bus.beacon_cells(&g.listen(next), &g.speak(next))?;
        }
        Ok(())
    }

    /// Open the inboxes of `peers` not yet open, a step before their
    /// first share (docs/protocol.md, "Neighbourhoods").
    fn open_inboxes(&mut self, peers: AgentSet) -> Result<()> {
        for j in peers {
            self.bus.open_inbox(j)?;
        }
        Ok(())
    }
}

fn colro_read(path: &std::path::Path) -> Result<colro_core::settings::Settings> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let file = path.display().to_string();
    let settings = colro_core::settings::parse(&file, &text, &[])?;
    msgs::open::check_built(&file, &text, &[], &settings)?;
    Ok(settings)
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
    use colro_core::step::Share;
    use colro_core::step::cells::Cell;
    use msgs::BusError;
    use msgs::bus::Received;
    use std::collections::VecDeque;
    use std::sync::{Arc, Mutex};

    /// A transport whose pushes are `queued` and which has the beacons of
    /// `on_ask` to give when asked; it records what it was asked for.
    #[derive(Default)]
    struct Fake {
        queued: VecDeque<Received>,
        on_ask: Vec<BeaconMsg>,
        /// (k, peers) of each `fetch_beacons`, kept by the test too.
        asked: Arc<Mutex<Vec<(u64, AgentSet)>>>,
    }

    fn beacon(sender: u32, k: u64) -> BeaconMsg {
        BeaconMsg {
            sender,
            k,
            ..BeaconMsg::default()
        }
    }

    fn pushed(b: BeaconMsg) -> Received {
        Received::Beacon {
            publisher: Some(b.sender),
            msg: Ok(b),
        }
    }

    impl AgentBus for Fake {
        fn send_done(&mut self, _: &DoneMsg) -> Result<(), BusError> {
            Ok(())
        }
        fn send_beacon(&mut self, _: Option<Cell>, _: &BeaconMsg) -> Result<(), BusError> {
            Ok(())
        }
        fn beacon_cells(&mut self, _: &[Cell], _: &[Cell]) -> Result<(), BusError> {
            Ok(())
        }
        fn open_inbox(&mut self, _: usize) -> Result<(), BusError> {
            Ok(())
        }
        fn open_wake(&mut self, _: usize) -> Result<(), BusError> {
            Ok(())
        }
        fn send_share(&mut self, _: usize, _: &Share) -> Result<(), BusError> {
            Ok(())
        }
        fn connect(&mut self, _: AgentSet, _: Duration) -> Result<bool, BusError> {
            Ok(true)
        }
        fn drain(&mut self, _: bool, sink: &mut dyn FnMut(Received)) -> Result<(), BusError> {
            self.queued.drain(..).for_each(sink);
            Ok(())
        }
        /// Nothing more comes by waiting: a short sleep, not a spin.
        fn wait(&mut self, timeout: Duration) -> Result<bool, BusError> {
            std::thread::sleep(timeout.min(Duration::from_millis(5)));
            Ok(false)
        }
        fn fetch_beacons(&mut self, k: u64, peers: AgentSet, _: Duration) -> Result<(), BusError> {
            self.asked.lock().unwrap().push((k, peers));
            for b in &self.on_ask {
                if b.k == k && peers.contains(b.sender as usize) {
                    self.queued.push_back(pushed(*b));
                }
            }
            Ok(())
        }
    }

    fn ports(fake: Fake) -> Ports {
        let mut mail = Mailbox::new(
            0,
            4,
            colro_core::step::ContentRules {
                targets: 1,
                dims: 6,
                floor: 0.0,
            },
        );
        mail.advance_to(7);
        Ports {
            bus: Box::new(fake),
            mail,
            grid: None,
        }
    }

    /// Agent 0 of 4 at step 7 hears 1, 2 and 3. 1's beacon was pushed;
    /// 2's and 3's were not: it asks for exactly those two, once, and has
    /// all three beacons after (3's from the asking, 2's from neither: 2
    /// is left for the step logic to call lost).
    #[test]
    fn the_beacons_the_push_did_not_bring_are_asked_for_once() {
        let fake = Fake {
            queued: [pushed(beacon(1, 7))].into(),
            on_ask: vec![beacon(3, 7), beacon(3, 8)],
            ..Fake::default()
        };
        let asked = fake.asked.clone();
        let mut p = ports(fake);
        p.wait_beacons(7, AgentSet::from_bits(0b1110), Duration::from_millis(30))
            .unwrap();
        assert!(p.mail.has_beacon(7, 1) && p.mail.has_beacon(7, 3));
        assert!(!p.mail.has_beacon(7, 2) && !p.mail.has_beacon(8, 3));
        assert_eq!(
            *asked.lock().unwrap(),
            vec![(7, AgentSet::from_bits(0b1100))]
        );
    }

    /// Every beacon expected already pushed (the usual case), or none
    /// expected: nothing is asked for. A peer not expected (lost, or
    /// unheard) is not asked for even when its beacon is missing.
    #[test]
    fn nothing_is_asked_for_when_the_push_brought_every_beacon() {
        for (queued, expect) in [
            (vec![pushed(beacon(1, 7)), pushed(beacon(3, 7))], 0b1010),
            (vec![], 0),
        ] {
            let fake = Fake {
                queued: queued.into(),
                on_ask: vec![beacon(2, 7)],
                ..Fake::default()
            };
            let asked = fake.asked.clone();
            let mut p = ports(fake);
            p.wait_beacons(7, AgentSet::from_bits(expect), Duration::from_millis(30))
                .unwrap();
            assert!(asked.lock().unwrap().is_empty(), "{expect:b}");
            assert!(!p.mail.has_beacon(7, 2));
        }
    }
}

//! `agent`: one UAV as its own process — colro's step logic over iceoryx2.
//!
//! Spawned by the orchestrator (`colro run`); see docs/protocol.md for the
//! step protocol and exit codes. All math is in `colro_core::step::Agent`; this is
//! the loop that moves its messages and blocks (never spins) between them.

mod mailbox;

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use colro_core::control::UavState;
use colro_core::step::{Agent, neighbours};
use colro_core::trace::{TimingRecord, to_line};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::ipc;
use mailbox::{Mailbox, Ports};
use msgs::{BeaconMsg, DoneMsg, Identities, SHARE_BYTES, ShareMsg, Wake, done_kind};

/// Exit codes (docs/protocol.md): 0 done, 1 error, 2 bad arguments or launch
/// file, 3 target-sim went silent.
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
    match run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("agent: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// One whole line per write: a process killed at any moment leaves a trace
/// of complete JSON lines.
fn write_line(f: &mut File, line: &str) -> Result<()> {
    let mut buf = String::with_capacity(line.len() + 1);
    buf.push_str(line);
    buf.push('\n');
    f.write_all(buf.as_bytes())?;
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

    let node = msgs::node(run, &msgs::agent_node_name(id))?;
    if args.rejoin {
        // Our old node died with its ports still registered: free them
        // before opening ours (docs/reliability.md).
        let cleaned = msgs::cleanup_dead_nodes(&node);
        tracing::info!(cleaned, "dead nodes of the run cleaned up");
    }
    let beacon_svc = msgs::beacon_service(&node, run, n)?;
    let mut ports = Ports {
        sense: msgs::sense_service(&node, run, n, id)?
            .subscriber_builder()
            .create()
            .context("sense subscriber")?,
        beacon: beacon_svc
            .subscriber_builder()
            .create()
            .context("beacon subscriber")?,
        inbox: msgs::share_service(&node, run, n, id)?
            .subscriber_builder()
            .create()
            .context("inbox")?,
        ids: Identities::new(&node),
    };
    let beacon_pub = beacon_svc
        .publisher_builder()
        .create()
        .context("beacon publisher")?;
    // A publisher on a peer's inbox (docs/protocol.md, "Neighbourhoods").
    let open_link = |j: usize| -> Result<Link> {
        let publisher = msgs::share_service(&node, run, n, j)?
            .publisher_builder()
            .create()
            .context("share publisher")?;
        // Connect to the inbox's subscriber now, not on the first send.
        publisher
            .update_connections()
            .context("share publisher connections")?;
        Ok(Link {
            publisher,
            wake: None,
        })
    };
    // A notifier of a peer's wake service (a share is the only message that
    // wakes a peer). Opened for a link we request, a step ahead, or at the
    // first share on a link a peer requested: it is half of what a link
    // costs to open, and a pair that never links never pays it. Unlike a
    // publisher it may be opened in the step it is first used (a share
    // whose wake-up were lost would still be drained at the wait's end).
    let open_wake = |j: usize| -> Result<Notifier<ipc::Service>> {
        msgs::wake_service(&node, run, n, Wake::Agent(j))?
            .notifier_builder()
            .create()
            .context("peer notifier")
    };
    let mut inboxes: Vec<Option<Link>> = (0..n).map(|_| None).collect();
    // Open the inboxes of `peers` not yet open. A publisher is opened at
    // least a step before its first share (docs/protocol.md,
    // "Neighbourhoods"): a share sent in the step its publisher was opened
    // was lost in debug builds (16 agents, 4 of 4 runs; 0 of 3 opened a
    // step ahead), below anything colro can see.
    let open_ahead = |inboxes: &mut Vec<Option<Link>>, peers: u64| -> Result<()> {
        for j in (0..n).filter(|&j| peers >> j & 1 == 1) {
            if inboxes[j].is_none() {
                inboxes[j] = Some(open_link(j)?);
            }
        }
        Ok(())
    };
    let done_pub = msgs::done_service(&node, run, n)?
        .publisher_builder()
        .create()
        .context("done publisher")?;
    let wake_sim = msgs::wake_service(&node, run, n, Wake::Sim)?
        .notifier_builder()
        .create()
        .context("sim notifier")?;
    let listener = msgs::wake_service(&node, run, n, Wake::Agent(id))?
        .listener_builder()
        .create()
        .context("listener")?;

    let open = |name: String| -> Result<File> {
        let p = args.out.join(name);
        let mut o = OpenOptions::new();
        if args.rejoin {
            o.append(true).create(true)
        } else {
            o.write(true).create(true).truncate(true)
        };
        o.open(&p)
            .with_context(|| format!("opening {}", p.display()))
    };
    let mut trace = open(format!("agent-{id}.jsonl"))?;
    let mut timing = open(format!("agent-{id}.timing.jsonl"))?;

    let mut agent = Agent::new(&settings, id, settings.launch.seed);
    // The decision's wall-clock budget (realtime runs with
    // `planner.deadline-ms` only; validated when the launch file is read).
    let decision_budget = settings.launch.planner.deadline();
    let start = agent.state();
    let done_msg = |kind: u32| DoneMsg {
        sender: id as u32,
        kind,
        k: 0,
        position: start.position.into(),
        velocity: start.velocity.into(),
    };
    done_pub.send_copy(done_msg(done_kind::READY))?;
    wake_sim.notify()?;

    let mut mail = Mailbox::new(id, n, settings.m());
    // Block until `ready(mail)` or `timeout`; false on timeout.
    let mut wait_for =
        |mail: &mut Mailbox, timeout: Duration, ready: &dyn Fn(&Mailbox) -> bool| -> Result<bool> {
            let deadline = Instant::now() + timeout;
            loop {
                mail.drain(&mut ports)?;
                if ready(mail) {
                    return Ok(true);
                }
                let now = Instant::now();
                if now >= deadline {
                    return Ok(false);
                }
                msgs::wait(&listener, deadline - now)?;
            }
        };
    let others = colro_core::low_bits(n) & !(1u64 << id);
    // Publish our beacon of step k. It wakes nobody: it is published
    // before our done(k − 1), so it is in every peer's queue before
    // target-sim's measurements of step k wake them.
    let send_beacon = |agent: &Agent, k: u64| -> Result<()> {
        beacon_pub.send_copy(BeaconMsg::from_beacon(&agent.beacon(k)))?;
        Ok(())
    };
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
    if !wait_for(&mut mail, 2 * startup, &|m| {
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
    let mut lost: u64 = others & !mail.connect.unwrap_or(others);
    let mut first = true;
    if let Some(up) = mail.connect.filter(|_| mail.senses.is_empty()) {
        // The inboxes of the peers we may link with at step 0 (or 1).
        let peers: Vec<_> = (0..n)
            .filter(|&j| j != id && up >> j & 1 == 1)
            .map(|j| (j, settings.uav_start(j).0))
            .collect();
        open_ahead(&mut inboxes, neighbours(&settings, start.position, &peers))?;
        send_beacon(&agent, 0)?;
        beacon_sent = Some(0);
        done_pub.send_copy(done_msg(done_kind::CONNECTED))?;
        wake_sim.notify()?;
        // target-sim starts step 0 once the slowest agent is connected.
        if !wait_for(&mut mail, 2 * startup, &|m| !m.senses.is_empty())? {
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
    while next_k < steps {
        // 1. our measurement from target-sim: step next_k, or later if we
        //    were frozen and target-sim moved on (we jump to its step).
        //    A restarted agent's first one may take as long as start-up:
        //    target-sim ends the step it is in before re-admitting it.
        let timeout = if first { startup } else { step_timeout };
        if !wait_for(&mut mail, timeout, &|m| {
            m.senses.iter().any(|s| s.0.k >= next_k)
        })? {
            tracing::error!(
                k = next_k,
                "target-sim sent no measurement within {timeout:?}; ending"
            );
            return Ok(ExitCode::from(EXIT_TARGET_SIM_SILENT));
        }
        let sense_msg = mail.take_sense(next_k).expect("present");
        let sensed = msgs::host_clock_us();
        let k = sense_msg.0.k;
        if k != next_k {
            tracing::warn!(
                from = next_k,
                to = k,
                "catching up: skipping to target-sim's step"
            );
        }
        if first && args.rejoin {
            agent.rejoin_at(UavState {
                position: sense_msg.1,
                velocity: sense_msg.2,
            });
            tracing::info!(k, "rejoined the run");
        }
        first = false;
        mail.advance_to(k);

        // 2. beacons: ours out (already, unless we jumped steps or are
        //    new), every live peer's in.
        if beacon_sent != Some(k) {
            send_beacon(&agent, k)?;
            beacon_sent = Some(k);
        }
        let want = |m: &Mailbox| {
            (0..n)
                .filter(|&j| j != id && lost >> j & 1 == 0)
                .all(|j| m.has_beacon(k, j))
        };
        wait_for(&mut mail, peer_timeout, &want)?;
        let beacons = mail.take_beacons(k);
        let links = agent.links(k, sense_msg.0, &beacons);
        if links.lost & !lost != 0 {
            tracing::warn!(
                k,
                lost = links.lost,
                "peers silent; not waiting for them until they return"
            );
        }
        lost = links.lost;

        // 3. our measurement to every active peer's inbox.
        let (share, to) = agent.outgoing();
        let wire = ShareMsg::from_share(&share);
        let shared = msgs::host_clock_us();
        for j in to.into_iter().filter(|&j| j != id) {
            if inboxes[j].is_none() {
                inboxes[j] = Some(open_link(j)?);
            }
            let link = inboxes[j].as_mut().expect("opened");
            link.publisher.send_copy(wire)?;
            if link.wake.is_none() {
                link.wake = Some(open_wake(j)?);
            }
            link.wake.as_ref().expect("opened").notify()?;
        }

        // 4. the measurements we are owed, then fuse.
        let expected = agent.expected();
        let got = |m: &Mailbox| {
            (0..n)
                .filter(|j| expected >> j & 1 == 1)
                .all(|j| m.has_share(k, j))
        };
        wait_for(&mut mail, peer_timeout, &got)?;
        let shares_in = msgs::host_clock_us();
        for r in mail.rejected.drain(..) {
            agent.reject(r);
        }
        agent.fuse(&mail.take_shares(k));

        // 5–6. plan (timed), fly, record, report.
        let t0 = Instant::now();
        match decision_budget {
            Some(d) => agent.plan_within(&|| t0.elapsed() >= d),
            None => agent.plan(),
        }
        let planner_ns = t0.elapsed().as_nanos() as u64;
        let (record, done) = agent.conclude(SHARE_BYTES);
        next_k = k + 1;
        // 7. the beacon of k+1, before done(k): everything in it (state at
        //    k+1, requests and plan decided at k) is known, and published
        //    now it is in every peer's queue before target-sim, which waits
        //    for our done(k), wakes them for step k+1 — so no beacon round
        //    and no beacon wake-up (docs/protocol.md). Our window moves
        //    first, so that a peer's share of k+1 (sent once it has this
        //    beacon) is taken.
        if next_k < steps {
            mail.advance_to(next_k);
            send_beacon(&agent, next_k)?;
            beacon_sent = Some(next_k);
        }
        let done_at = msgs::host_clock_us();
        done_pub.send_copy(DoneMsg::from_done(&done))?;
        wake_sim.notify()?;
        // Off the critical path: the inboxes of the next step's possible
        // links, then the trace.
        let peers: Vec<_> = beacons
            .iter()
            .flatten()
            .filter(|b| b.sender as usize != id)
            .map(|b| (b.sender as usize, b.position))
            .collect();
        open_ahead(
            &mut inboxes,
            neighbours(&settings, agent.state().position, &peers),
        )?;
        // And the notifiers of the links we asked for at k+1; those a
        // peer asks for are opened at their first share.
        let asked = agent.beacon(next_k).requests;
        for (j, link) in inboxes.iter_mut().enumerate() {
            if let Some(link) = link
                && asked >> j & 1 == 1
                && link.wake.is_none()
            {
                link.wake = Some(open_wake(j)?);
            }
        }
        write_line(&mut trace, &to_line(&record))?;
        let marks = TimingRecord {
            sensed_clock_us: Some(sensed),
            shared_clock_us: Some(shared),
            shares_in_clock_us: Some(shares_in),
            done_clock_us: Some(done_at),
            ..TimingRecord::planner(k, planner_ns)
        };
        write_line(&mut timing, &to_line(&marks))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// What an agent holds to reach one peer's inbox.
struct Link {
    publisher: Publisher<ipc::Service, ShareMsg, ()>,
    /// Opened at the first share: see `open_wake`.
    wake: Option<Notifier<ipc::Service>>,
}

fn colro_read(path: &std::path::Path) -> Result<colro_core::config::Settings> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(colro_core::config::parse(
        &path.display().to_string(),
        &text,
        &[],
    )?)
}

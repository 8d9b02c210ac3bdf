//! `agent`: one UAV as its own process — colro's step logic over iceoryx2.
//!
//! Spawned by the orchestrator (`colro run`); see docs/protocol.md for the
//! step protocol and exit codes. All math is in `colro::step::Agent`; this is
//! the loop that moves its messages and blocks (never spins) between them.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use colro::step::{Agent, Beacon, Sense, Share};
use colro::trace::{Reason, to_line};
use msgs::{BeaconMsg, DoneMsg, SHARE_BYTES, ShareMsg, Wake, done_kind};

/// Exit codes (docs/protocol.md): 0 done, 1 error, 2 bad arguments or launch
/// file, 3 target-sim went silent.
const EXIT_TARGET_SIM_SILENT: u8 = 3;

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

/// Messages drained from the subscribers but not yet consumed.
#[derive(Default)]
struct Mailbox {
    senses: Vec<Sense>,
    beacons: Vec<Beacon>,
    shares: Vec<Share>,
    /// Transport-level rejections (malformed payloads) not yet counted.
    malformed: u64,
}

struct Silent;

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
    let (peer_timeout, step_timeout) = (
        Duration::from_millis(proto.peer_timeout_ms),
        Duration::from_millis(proto.step_timeout_ms),
    );

    let node = msgs::node(run, &format!("agent-{id}"))?;
    let sense_sub = msgs::sense_service(&node, run, n, id)?
        .subscriber_builder()
        .create()
        .context("sense subscriber")?;
    let beacon_svc = msgs::beacon_service(&node, run, n)?;
    let beacon_pub = beacon_svc
        .publisher_builder()
        .create()
        .context("beacon publisher")?;
    let beacon_sub = beacon_svc
        .subscriber_builder()
        .create()
        .context("beacon subscriber")?;
    let inbox = msgs::share_service(&node, run, n, id)?
        .subscriber_builder()
        .create()
        .context("inbox")?;
    let mut share_pubs = Vec::with_capacity(n);
    let mut wake_peers = Vec::with_capacity(n);
    for j in 0..n {
        if j == id {
            share_pubs.push(None);
            wake_peers.push(None);
            continue;
        }
        share_pubs.push(Some(
            msgs::share_service(&node, run, n, j)?
                .publisher_builder()
                .create()
                .context("share publisher")?,
        ));
        wake_peers.push(Some(
            msgs::wake_service(&node, run, n, Wake::Agent(j))?
                .notifier_builder()
                .create()
                .context("peer notifier")?,
        ));
    }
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

    let create = |name: String| -> Result<BufWriter<File>> {
        let p = args.out.join(name);
        Ok(BufWriter::new(
            File::create(&p).with_context(|| format!("creating {}", p.display()))?,
        ))
    };
    let mut trace = create(format!("agent-{id}.jsonl"))?;
    let mut timing = create(format!("agent-{id}.timing.jsonl"))?;

    let mut agent = Agent::new(&settings, id, settings.launch.seed);
    let start = agent.state();
    done_pub.send_copy(DoneMsg {
        sender: id as u32,
        kind: done_kind::READY,
        k: 0,
        position: start.position.into(),
        velocity: start.velocity.into(),
    })?;
    wake_sim.notify()?;

    let mut mail = Mailbox::default();
    // Drain every subscriber into the mailbox.
    let drain = |mail: &mut Mailbox| -> Result<()> {
        while let Some(s) = sense_sub.receive()? {
            match s.to_sense() {
                Ok(x) => mail.senses.push(x),
                Err(_) => mail.malformed += 1,
            }
        }
        while let Some(b) = beacon_sub.receive()? {
            if b.sender as usize != id {
                mail.beacons.push(b.to_beacon());
            }
        }
        while let Some(s) = inbox.receive()? {
            match s.to_share() {
                Ok(x) => mail.shares.push(x),
                Err(_) => mail.malformed += 1,
            }
        }
        Ok(())
    };
    // Block until `ready(mail)` or the deadline; Err(Silent) on timeout.
    let wait_for = |mail: &mut Mailbox,
                    timeout: Duration,
                    ready: &dyn Fn(&Mailbox) -> bool|
     -> Result<Result<(), Silent>> {
        let deadline = Instant::now() + timeout;
        loop {
            drain(mail)?;
            if ready(mail) {
                return Ok(Ok(()));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(Err(Silent));
            }
            msgs::wait(&listener, deadline - now)?;
        }
    };

    let mut lost: u64 = 0;
    for k in 0..settings.launch.steps {
        // 1. our measurement from target-sim.
        if wait_for(&mut mail, step_timeout, &|m| {
            m.senses.iter().any(|s| s.k == k)
        })?
        .is_err()
        {
            tracing::error!(
                k,
                "target-sim sent no measurement within {step_timeout:?}; ending"
            );
            trace.flush()?;
            timing.flush()?;
            return Ok(ExitCode::from(EXIT_TARGET_SIM_SILENT));
        }
        let pos = mail.senses.iter().position(|s| s.k == k).expect("present");
        let sense = mail.senses.swap_remove(pos);
        mail.senses.retain(|s| s.k > k);

        // 2. beacons: ours out, every live peer's in.
        beacon_pub.send_copy(BeaconMsg::from_beacon(&agent.beacon(k)))?;
        for w in wake_peers.iter().flatten() {
            w.notify()?;
        }
        let want = |m: &Mailbox| {
            (0..n)
                .filter(|&j| j != id && lost >> j & 1 == 0)
                .all(|j| m.beacons.iter().any(|b| b.k == k && b.sender as usize == j))
        };
        let _ = wait_for(&mut mail, peer_timeout, &want)?;
        let mut beacons: Vec<Option<Beacon>> = vec![None; n];
        for b in mail.beacons.iter().filter(|b| b.k == k) {
            if let Some(slot) = beacons.get_mut(b.sender as usize) {
                slot.get_or_insert(*b);
            }
        }
        mail.beacons.retain(|b| b.k > k);
        let links = agent.links(k, sense, &beacons);
        if links.lost & !lost != 0 {
            tracing::warn!(
                k,
                lost = links.lost,
                "peers silent; not waiting for them until they return"
            );
        }
        lost = links.lost;
        for _ in 0..std::mem::take(&mut mail.malformed) {
            agent.reject(Reason::Malformed);
        }

        // 3. our measurement to every active peer's inbox.
        let (share, to) = agent.outgoing();
        let wire = ShareMsg::from_share(&share);
        for j in to {
            if let (Some(p), Some(w)) = (&share_pubs[j], &wake_peers[j]) {
                p.send_copy(wire)?;
                w.notify()?;
            }
        }

        // 4. the measurements we are owed, then fuse.
        let expected = agent.expected();
        let got = |m: &Mailbox| {
            (0..n)
                .filter(|j| expected >> j & 1 == 1)
                .all(|j| m.shares.iter().any(|s| s.k == k && s.sender as usize == j))
        };
        let _ = wait_for(&mut mail, peer_timeout, &got)?;
        let (now, later): (Vec<Share>, Vec<Share>) = mail.shares.drain(..).partition(|s| s.k <= k);
        mail.shares = later;
        agent.fuse(&now);

        // 5–6. plan (timed), fly, record, report.
        let t0 = Instant::now();
        agent.plan();
        let planner_ns = t0.elapsed().as_nanos() as u64;
        let (record, done) = agent.conclude(SHARE_BYTES);
        writeln!(trace, "{}", to_line(&record))?;
        writeln!(timing, "{{\"k\":{k},\"planner_ns\":{planner_ns}}}")?;
        done_pub.send_copy(DoneMsg::from_done(&done))?;
        wake_sim.notify()?;
    }
    trace.flush()?;
    timing.flush()?;
    Ok(ExitCode::SUCCESS)
}

fn colro_read(path: &std::path::Path) -> Result<colro::config::Settings> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(colro::config::parse(
        &path.display().to_string(),
        &text,
        &[],
    )?)
}

//! `colro bench step [--agents 3,9,16,32,64] [--steps N] [--json]`: what one
//! lockstep step costs over real processes, planning excluded, against the
//! raw cost of one iceoryx2 hop measured in the same invocation.
//!
//! Per swarm size n, in this order:
//! 1. a ping between this process and a child (`colro bench-echo`) over
//!    the sense and done services of a run id of its own (the two hops
//!    target-sim ↔ agent of every step): publish, notify, the other side
//!    wakes from its listener and answers; half the round trip is one
//!    publish→wake latency. A ping every millisecond, so that each finds
//!    the other process asleep, as a step's hops do;
//! 2. a real multi-process run (`supervise`, as `colro run`) of the swarm
//!    layout of `launch/swarm-64.toml` with n UAVs, in a temporary
//!    directory removed afterwards, under a run id of its own. Planning is
//!    excluded by subtraction (and, with `--solver fixed`, by a planner
//!    that does not search: one evaluation, every available link): the
//!    protocol cost of step k
//!    is target-sim's step period (`target-sim.timing.jsonl`, start(k+1) −
//!    start(k)) minus the slowest agent's planner time at k
//!    (`agent-*.timing.jsonl`). On 2 cores the subtraction leaves in what
//!    the planners cost the protocol by keeping a woken agent off the cores. Step 0 is
//!    reported apart. The same files stamp each hop of a step on the host's
//!    monotonic clock, which gives the hop costs (the `hop_*`, `agent_*` and
//!    `sim_us` fields: docs/protocol.md's sequence diagram), and each
//!    line carries its process's CPU time, which gives what a step costs
//!    the cores (`cpu_median_us`, `cores_busy`);
//! 3. the same settings in process, for steps per second and to check the
//!    traces are the multi-process ones byte for byte.
//!
//! Peak RSS per agent is each agent process's `VmHWM` in
//! `/proc/<pid>/status`, sampled while it runs (a high-water mark, so the
//! last sample is its peak up to then). Timing belongs here, never in tests:
//! the machine is shared and noisy.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail, ensure};
use clap::Args;
use colro_core::config::Transport;
use colro_core::config::{MAX_AGENTS, MAX_TARGETS, Solver};
use colro_core::inproc::{Collect, Timer};
use colro_core::metrics::quantile;
use colro_core::settings::Settings;
use colro_core::trace::{TimingRecord, to_line};
use msgs::{DoneMsg, SenseMsg, Wake, WireFix};

pub use colro_data::rows::{Layout, SizeRow};
use colro_data::table::Table;

#[derive(Args, Debug)]
pub struct StepBenchArgs {
    /// Swarm sizes, comma-separated, each from 1 to 64: one row each.
    #[arg(long, value_delimiter = ',', default_value = "3,9,16,32,64",
          value_parser = clap::value_parser!(u64).range(1..=MAX_AGENTS as u64))]
    pub agents: Vec<u64>,
    /// Steps per run, at least 3: step 0 (the connect) and the last (whose end is not
    /// recorded) leave N − 2 ordinary step periods.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(3..))]
    pub steps: u64,
    /// Pings of the raw publish→wake measurement (after 10 not counted).
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..))]
    pub pings: u64,
    /// The agents' solver. With `dp` (the system as it runs) the planners
    /// compete with the protocol for the cores, and subtracting the
    /// planner time does not remove what that costs the protocol; `fixed`
    /// (no search, one evaluation, every available link: the messaging of
    /// a fully linked swarm) leaves the cores to the protocol.
    #[arg(long, default_value = "dp")]
    pub solver: Solver,
    /// The transports, each swarm size run on each: `iceoryx2,zenoh`
    /// measures zenoh on loopback (free ports on 127.0.0.1) against
    /// iceoryx2 in one invocation and prints the ratio (zenoh needs a build
    /// with `--features zenoh`).
    #[arg(long, value_delimiter = ',', default_value = "iceoryx2")]
    pub transport: Vec<Transport>,
    /// Where the UAVs start: `ring`, the swarm files' layout (everyone
    /// within reach of everyone), or `groups`, groups of 4 at 6 km from
    /// each other, wider than the radios (`uav.r-comm` 2 km).
    #[arg(long, value_enum, default_value_t = Layout::Ring)]
    pub layout: Layout,
    /// Set `uav.r-beacon` (m): beacons heard within it only, over beacon
    /// cells (docs/protocol.md, "Neighbourhoods"); unset, every agent
    /// reads every beacon.
    #[arg(long)]
    pub r_beacon: Option<f64>,
    /// Print the rows as a JSON array instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// The scale scenario: `launch/swarm-64.toml`'s target, sensor and planner,
/// with its layout rule applied to n UAVs.
const SWARM_64: &str = include_str!("../../../launch/swarm-64.toml");

/// UAV i of n in the swarm layout (`launch/swarm-*.toml`): at angle
/// i·360°/n on the ring of radius 120 + 40·(i mod 4) m around (−1000, 450),
/// rounded to 0.1 m as the files write it. Four rings keep neighbours in
/// angle 40 m apart in radius, twice `uav.d-safe`, even at n = 64.
pub fn swarm_position(n: usize, i: usize) -> [f64; 2] {
    let angle = i as f64 * std::f64::consts::TAU / n as f64;
    let r = 120.0 + 40.0 * (i % 4) as f64;
    let round = |v: f64| (v * 10.0).round() / 10.0;
    [
        round(-1000.0 + r * angle.cos()),
        round(450.0 + r * angle.sin()),
    ]
}

/// UAV i in the `groups` layout: group g = i div 4 centred at
/// (−1000, 450) + 6 km·(g mod 4, g div 4), the group's 4 UAVs on the
/// diagonals of its centre at 150 m (212 m apart, more than 2·d-safe).
/// Groups are 6 km apart: beyond `uav.r-comm` (2 km) plus a step's
/// motion, so that no UAV can link with, or needs to hear, another group.
pub fn groups_position(i: usize) -> [f64; 2] {
    let (g, q) = (i / 4, i % 4);
    let angle = std::f64::consts::FRAC_PI_4 + q as f64 * std::f64::consts::FRAC_PI_2;
    let round = |v: f64| (v * 10.0).round() / 10.0;
    [
        round(-1000.0 + 6000.0 * (g % 4) as f64 + 150.0 * angle.cos()),
        round(450.0 + 6000.0 * (g / 4) as f64 + 150.0 * angle.sin()),
    ]
}

/// The launch text of the n-UAV swarm in `layout` (scenario `swarm-n`,
/// or `swarm-n-groups`).
pub fn launch_of(n: usize, layout: Layout) -> Result<String> {
    let mut table: toml::Table = toml::from_str(SWARM_64).context("launch/swarm-64.toml")?;
    let scenario = match layout {
        Layout::Ring => format!("swarm-{n}"),
        Layout::Groups => format!("swarm-{n}-groups"),
    };
    table.insert("scenario".into(), scenario.into());
    let uavs: Vec<toml::Value> = (0..n)
        .map(|i| {
            let [x, y] = match layout {
                Layout::Ring => swarm_position(n, i),
                Layout::Groups => groups_position(i),
            };
            let mut u = toml::Table::new();
            u.insert("id".into(), (i as i64).into());
            u.insert("position".into(), vec![x, y].into());
            u.into()
        })
        .collect();
    table.insert("uavs".into(), uavs.into());
    Ok(toml::to_string(&table)?)
}

pub fn run(args: StepBenchArgs) -> Result<()> {
    let mut rows = Vec::new();
    for &n in &args.agents {
        for &t in &args.transport {
            if !args.json {
                eprintln!("bench step: n = {n}, {} …", t.as_str());
            }
            rows.push(
                row(n as usize, t, &args)
                    .with_context(|| format!("bench step, n = {n}, {}", t.as_str()))?,
            );
        }
    }
    if args.json {
        println!("{}", colro_data::json::to_string_pretty(&rows)?);
    } else {
        print!("{}", table(&rows));
        print!("{}", transport_ratios(&rows));
    }
    Ok(())
}

/// Per swarm size measured on both transports: zenoh's protocol cost per
/// step over iceoryx2's, the same invocation.
fn transport_ratios(rows: &[SizeRow]) -> String {
    let mut o = String::new();
    for z in rows.iter().filter(|r| r.transport == Transport::Zenoh) {
        let ice = rows
            .iter()
            .find(|r| r.transport == Transport::Iceoryx2 && r.agents == z.agents);
        if let Some(i) = ice {
            let _ = writeln!(
                o,
                "n = {}: protocol per step, zenoh (loopback) / iceoryx2 = {:.0} / {:.0} µs = {:.2}; step period {:.2} / {:.2} ms",
                z.agents,
                z.protocol_median_us,
                i.protocol_median_us,
                z.protocol_median_us / i.protocol_median_us,
                z.step_median_ms,
                i.step_median_ms
            );
        }
    }
    o
}

/// `--set`s putting the run on zenoh at free loopback ports: target-sim's
/// and each agent's, all held at once so that no two coincide, then freed
/// for the run's processes to listen on.
fn zenoh_loopback(n: usize) -> Result<Vec<String>> {
    let held = (0..=n)
        .map(|_| std::net::TcpListener::bind("127.0.0.1:0"))
        .collect::<std::io::Result<Vec<_>>>()
        .context("finding free loopback ports")?;
    let ep = |l: &std::net::TcpListener| -> Result<String> {
        Ok(format!("\"tcp/127.0.0.1:{}\"", l.local_addr()?.port()))
    };
    let agents = held[1..].iter().map(ep).collect::<Result<Vec<_>>>()?;
    Ok(vec![
        "transport=\"zenoh\"".into(),
        format!("zenoh.target-sim={}", ep(&held[0])?),
        format!("zenoh.agents=[{}]", agents.join(",")),
    ])
}

fn row(n: usize, transport: Transport, args: &StepBenchArgs) -> Result<SizeRow> {
    let load_1m = load_1m()?;
    let mut sets = vec![
        format!("steps={}", args.steps),
        format!("planner.solver=\"{}\"", args.solver),
    ];
    if transport == Transport::Zenoh {
        sets.extend(zenoh_loopback(n)?);
    }
    if let Some(r) = args.r_beacon {
        sets.push(format!("uav.r-beacon={r:?}"));
    }
    let (name, text) = (format!("swarm-{n}"), launch_of(n, args.layout)?);
    let settings = colro_core::settings::parse(&name, &text, &sets)?;
    msgs::open::check_built(&name, &text, &sets, &settings)?;
    let (latency_median_us, latency_p99_us) = ping(args.pings)?;
    let multi = multi_process(&settings)?;
    let inproc = in_process(&settings);

    let k_max = args.steps as usize;
    let sim_timing = multi.dir.join("target-sim.timing.jsonl");
    let sim_lines = colro_data::files::read_jsonl::<TimingRecord>(&sim_timing)?;
    let start_us: Vec<u64> = sim_lines
        .iter()
        .map(|l| {
            l.start_us
                .with_context(|| format!("{}: k = {} has no start_us", sim_timing.display(), l.k))
        })
        .collect::<Result<_>>()?;
    ensure!(
        start_us.len() == k_max,
        "target-sim recorded {} of {k_max} step starts",
        start_us.len()
    );
    // The slowest agent's planner per step (a lost agent's missing steps
    // simply do not count).
    let mut planner_max_us = vec![0.0f64; k_max];
    // Each process's CPU stamps by step: target-sim's, then the agents'.
    let stamps = |lines: &[TimingRecord]| {
        let mut v = vec![None; k_max];
        for l in lines {
            if let Some(slot) = v.get_mut(l.k as usize) {
                *slot = l.cpu_us;
            }
        }
        v
    };
    // Each agent's timing lines, read once (None: no file, a lost agent).
    let agent_timing = (0..n)
        .map(|i| {
            let path = multi.dir.join(format!("agent-{i}.timing.jsonl"));
            path.exists()
                .then(|| colro_data::files::read_timing(&path))
                .transpose()
        })
        .collect::<Result<Vec<_>>>()?;
    let mut cpu_stamps = vec![stamps(&sim_lines)];
    for lines in agent_timing.iter().flatten() {
        for l in lines {
            if let Some(m) = planner_max_us.get_mut(l.k as usize) {
                *m = m.max(colro_data::files::planner_us(l));
            }
        }
        cpu_stamps.push(stamps(lines));
    }
    let period_us = |k: usize| (start_us[k + 1] - start_us[k]) as f64;
    let ordinary = 1..k_max - 1;
    let mut periods: Vec<f64> = ordinary.clone().map(period_us).collect();
    let mut planners: Vec<f64> = ordinary.clone().map(|k| planner_max_us[k]).collect();
    let mut protocol: Vec<f64> = ordinary
        .clone()
        .map(|k| period_us(k) - planner_max_us[k])
        .collect();
    let mut protocol_share: Vec<f64> = ordinary
        .clone()
        .map(|k| (period_us(k) - planner_max_us[k]) / period_us(k))
        .collect();
    let mut planner_share: Vec<f64> = ordinary
        .clone()
        .map(|k| planner_max_us[k] / period_us(k))
        .collect();
    let cpu: Vec<(f64, f64)> = ordinary
        .clone()
        .filter_map(|k| Some((cpu_of_step(&cpu_stamps, k)?, period_us(k))))
        .collect();
    let cpu_median_us =
        (!cpu.is_empty()).then(|| quantile(&mut cpu.iter().map(|c| c.0).collect::<Vec<_>>(), 0.5));
    let cores_busy = (!cpu.is_empty())
        .then(|| quantile(&mut cpu.iter().map(|(c, p)| c / p).collect::<Vec<_>>(), 0.5));
    let ordinary_s = (start_us[k_max - 1] - start_us[1]) as f64 / 1e6;
    let in_ordinary_s = inproc.starts[k_max - 1]
        .duration_since(inproc.starts[1])
        .as_secs_f64();

    let summary = colro_data::report::summarize_dir(
        &multi.dir,
        &settings,
        false,
        Some(multi.wall_s),
        &multi.failed,
    )?;
    let traces_match = (0..n).all(|i| {
        let file =
            fs::read_to_string(multi.dir.join(format!("agent-{i}.jsonl"))).unwrap_or_default();
        let want: Vec<String> = inproc.sink.agents[i].iter().map(to_line).collect();
        file.lines().eq(want.iter().map(String::as_str))
    });
    let mut rss: Vec<u64> = multi.rss_kib.clone();
    let protocol_median_us = quantile(&mut protocol.clone(), 0.5);
    let path = critical_path(&multi.dir, &agent_timing, &sim_lines, ordinary.clone())?;
    let startup_us = sim_lines[0]
        .sending_clock_us
        .context("target-sim's step 0 has no sending_clock_us")?
        .saturating_sub(multi.spawn_clock_us);
    Ok(SizeRow {
        agents: n,
        steps: args.steps,
        layout: args.layout,
        r_beacon: args.r_beacon,
        solver: args.solver,
        transport,
        run_id: multi.run_id.clone(),
        periods: periods.len(),
        step_median_ms: quantile(&mut periods.clone(), 0.5) / 1e3,
        step_p99_ms: quantile(&mut periods, 0.99) / 1e3,
        planner_max_median_ms: quantile(&mut planners, 0.5) / 1e3,
        protocol_median_us,
        protocol_p99_us: quantile(&mut protocol, 0.99),
        protocol_share: quantile(&mut protocol_share, 0.5),
        planner_share: quantile(&mut planner_share, 0.5),
        latency_median_us,
        latency_p99_us,
        protocol_vs_latency: protocol_median_us / latency_median_us,
        path_sense_us: path.sense,
        path_links_us: path.links,
        path_shares_us: path.shares,
        path_planner_us: path.planner,
        path_fuse_us: path.fuse,
        path_done_us: path.done,
        path_sim_us: path.sim,
        hop_share_us: path.share_hop,
        cpu_median_us,
        cores_busy,
        cores: std::thread::available_parallelism().map_or(1, |c| c.get()),
        startup_s: startup_us as f64 / 1e6,
        step0_s: period_us(0) / 1e6,
        wall_s: multi.wall_s,
        steps_per_s: (k_max - 2) as f64 / ordinary_s,
        in_process_steps_per_s: (k_max - 2) as f64 / in_ordinary_s,
        rss_peak_max_kib: rss.iter().copied().max().unwrap_or(0),
        rss_peak_median_kib: median_u64(&mut rss),
        rss_agents: rss.len(),
        shm_files: multi.shm_files,
        missed: summary.totals.missed,
        lost_agents: summary.lost_agents.len(),
        traces_match,
        load_1m,
    })
}

/// Medians of the parts of the ordinary steps' critical paths, µs (see
/// [`SizeRow`]).
struct CriticalPath {
    sense: Option<f64>,
    links: Option<f64>,
    shares: Option<f64>,
    planner: Option<f64>,
    fuse: Option<f64>,
    done: Option<f64>,
    sim: Option<f64>,
    share_hop: Option<f64>,
}

fn critical_path(
    dir: &Path,
    agent_timing: &[Option<Vec<TimingRecord>>],
    sim: &[TimingRecord],
    ordinary: std::ops::Range<usize>,
) -> Result<CriticalPath> {
    let need = |v: Option<u64>, what: &str, k: usize| {
        v.with_context(|| format!("a timing line of k = {k} has no {what}"))
    };
    let n = agent_timing.len();
    // Each agent's stamps by step, and whom it fused a share from (its trace).
    let mut marks: Vec<Vec<Option<TimingRecord>>> = vec![vec![None; sim.len()]; n];
    let mut senders: Vec<Vec<Vec<usize>>> = vec![vec![Vec::new(); sim.len()]; n];
    for (i, lines) in agent_timing.iter().enumerate() {
        let Some(lines) = lines else { continue };
        for l in lines {
            if let Some(slot) = marks[i].get_mut(l.k as usize) {
                *slot = Some(*l);
            }
        }
        let trace = dir.join(format!("agent-{i}.jsonl"));
        for r in colro_data::files::read_jsonl::<colro_core::trace::AgentRecord>(&trace)? {
            if let Some(slot) = senders[i].get_mut(r.k as usize) {
                *slot = r
                    .fused
                    .iter()
                    .map(|f| f.sender as usize)
                    .filter(|&s| s != i)
                    .collect();
            }
        }
    }
    let mut parts: [Vec<f64>; 8] = Default::default();
    let diff = |a: u64, b: u64| a as f64 - b as f64;
    for k in ordinary {
        let Some(next) = sim.get(k + 1) else { continue };
        let sending = need(sim[k].sending_clock_us, "sending_clock_us", k)?;
        let collected = need(sim[k].collected_clock_us, "collected_clock_us", k)?;
        let next_sending = need(next.sending_clock_us, "sending_clock_us", k + 1)?;
        // The agent whose done came last.
        let mut last: Option<(usize, TimingRecord, u64)> = None;
        for (i, m) in (0..n).filter_map(|i| Some((i, marks[i][k]?))) {
            let done_at = need(m.done_clock_us, "done_clock_us", k)?;
            if last.is_none_or(|(_, _, t)| done_at > t) {
                last = Some((i, m, done_at));
            }
        }
        let Some((c, m, done_at)) = last else {
            continue;
        };
        let sensed = need(m.sensed_clock_us, "sensed_clock_us", k)?;
        let shared = need(m.shared_clock_us, "shared_clock_us", k)?;
        let shares_in = need(m.shares_in_clock_us, "shares_in_clock_us", k)?;
        let planner = colro_data::files::planner_us(&m);
        for (part, v) in parts.iter_mut().zip([
            diff(sensed, sending),
            diff(shared, sensed),
            diff(shares_in, shared),
            planner,
            diff(done_at, shares_in) - planner,
            diff(collected, done_at),
            diff(next_sending, collected),
        ]) {
            part.push(v);
        }
        let last_share = senders[c][k]
            .iter()
            .filter_map(|&j| marks.get(j)?.get(k).copied().flatten()?.shared_clock_us)
            .max();
        // The share hop: from the later of "the last share is published"
        // and "this agent has sent its own and waits" to having them all.
        if let Some(t) = last_share {
            parts[7].push(diff(shares_in, t.max(shared)));
        }
    }
    let [sense, links, shares, planner, fuse, done, sim, share_hop] =
        parts.map(|mut v| (!v.is_empty()).then(|| quantile(&mut v, 0.5)));
    Ok(CriticalPath {
        sense,
        links,
        shares,
        planner,
        fuse,
        done,
        sim,
        share_hop,
    })
}

/// The CPU time all processes spent on step k, µs: the sum over processes
/// of their stamp at k less their stamp at k − 1 (each writes its line as
/// its step ends). None unless every process has both stamps: a lost
/// agent's step is not half counted.
fn cpu_of_step(stamps: &[Vec<Option<u64>>], k: usize) -> Option<f64> {
    let prev = k.checked_sub(1)?;
    stamps.iter().try_fold(0.0, |sum, s| {
        let (a, b) = (s.get(prev).copied()??, s.get(k).copied()??);
        Some(sum + b.checked_sub(a)? as f64)
    })
}

fn load_1m() -> Result<f64> {
    let text = fs::read_to_string("/proc/loadavg").context("reading /proc/loadavg")?;
    text.split_whitespace()
        .next()
        .and_then(|v| v.parse().ok())
        .with_context(|| format!("/proc/loadavg: {text:?}"))
}

fn median_u64(v: &mut [u64]) -> u64 {
    let mut f: Vec<f64> = v.iter().map(|&x| x as f64).collect();
    quantile(&mut f, 0.5) as u64
}

/// What the multi-process run left, in a directory removed with it.
struct Multi {
    _tmp: tempfile::TempDir,
    dir: PathBuf,
    run_id: String,
    wall_s: f64,
    failed: Vec<u32>,
    /// The host clock as target-sim was spawned.
    spawn_clock_us: u64,
    rss_kib: Vec<u64>,
    shm_files: usize,
}

fn multi_process(settings: &Settings) -> Result<Multi> {
    let run_id = colro_run::run::fresh_run_id();
    let tmp = tempfile::Builder::new()
        .prefix(&format!("colro-bench-{run_id}-"))
        .tempdir()
        .context("creating the run's temporary directory")?;
    let dir = tmp.path().to_path_buf();
    fs::write(dir.join("launch.toml"), settings.to_toml()).context("writing launch.toml")?;
    let stop = Arc::new(AtomicBool::new(false));
    let t0 = Instant::now();
    let spawn_clock_us = msgs::host_clock_us();
    let sampler = {
        let (stop, prefix) = (stop.clone(), msgs::prefix(&run_id));
        std::thread::spawn(move || sample(&stop, &prefix))
    };
    let result = colro_run::supervise::supervise(settings, &dir, &run_id, false);
    let wall_s = t0.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    let samples = sampler.join().expect("the sampler does not panic");
    colro_data::files::clean(Some(&run_id), false)?;
    let outcome = result?;
    if outcome.interrupted {
        bail!("interrupted");
    }
    if let Some(why) = outcome.sim_failure {
        bail!("{why}");
    }
    Ok(Multi {
        _tmp: tmp,
        dir,
        run_id,
        wall_s,
        failed: outcome.failed,
        spawn_clock_us,
        rss_kib: samples.rss_kib.into_iter().map(|(_, kib)| kib).collect(),
        shm_files: samples.shm_files,
    })
}

/// How often RSS and /dev/shm are read. Both only grow while a run lasts
/// (VmHWM is a high-water mark; the inboxes, once open, stay open), so the
/// last sample before the processes exit is the peak. Every 5 ms for the
/// first 200 ms: a 20-step run of 3 UAVs is over in about 40 ms, and at
/// 50 ms from the start it was seen by no sample (RSS 0, no files).
const SAMPLE_EVERY: Duration = Duration::from_millis(50);
const SAMPLE_FIRST: (Duration, u32) = (Duration::from_millis(5), 40);

#[derive(Default)]
struct Samples {
    /// Last VmHWM read of each agent process, by pid.
    rss_kib: Vec<(u32, u64)>,
    shm_files: usize,
}

fn sample(stop: &AtomicBool, prefix: &str) -> Samples {
    let mut s = Samples::default();
    let mut round = 0;
    while !stop.load(Ordering::Relaxed) {
        {
            for pid in agent_children() {
                if let Some(kib) = vm_hwm_kib(pid) {
                    match s.rss_kib.iter_mut().find(|(p, _)| *p == pid) {
                        Some(e) => e.1 = e.1.max(kib),
                        None => s.rss_kib.push((pid, kib)),
                    }
                }
            }
            s.shm_files = s.shm_files.max(shm_count(prefix));
        }
        round += 1;
        std::thread::sleep(if round <= SAMPLE_FIRST.1 {
            SAMPLE_FIRST.0
        } else {
            SAMPLE_EVERY
        });
    }
    s
}

/// Our child processes that are agents (their command line has `--id`):
/// every thread's `children` list, since a child is listed under the thread
/// that spawned it.
fn agent_children() -> Vec<u32> {
    let Ok(tasks) = fs::read_dir("/proc/self/task") else {
        return Vec::new();
    };
    let mut pids = Vec::new();
    for t in tasks.flatten() {
        let Ok(list) = fs::read_to_string(t.path().join("children")) else {
            continue;
        };
        for pid in list
            .split_whitespace()
            .filter_map(|p| p.parse::<u32>().ok())
        {
            let cmd = fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            if cmd.split(|&b| b == 0).any(|a| a == b"--id") {
                pids.push(pid);
            }
        }
    }
    pids
}

/// `VmHWM` of a process, KiB (None once it is gone).
fn vm_hwm_kib(pid: u32) -> Option<u64> {
    let status = fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn shm_count(prefix: &str) -> usize {
    fs::read_dir("/dev/shm").map_or(0, |d| {
        d.flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
            .count()
    })
}

/// The in-process run: its records and when each step started.
struct InProcess {
    sink: Collect,
    starts: Vec<Instant>,
}

/// Records each step's start; planner times as `WallTimer`.
struct StepClock(Vec<Instant>);

impl Timer for StepClock {
    fn time(&mut self, f: &mut dyn FnMut(&dyn Fn() -> bool)) -> u64 {
        colro_run::batch::WallTimer.time(f)
    }
    fn pace(&mut self, _k: u64) {
        self.0.push(Instant::now());
    }
}

fn in_process(settings: &Settings) -> InProcess {
    let mut sink = Collect::default();
    let mut clock = StepClock(Vec::new());
    colro_core::inproc::run(
        settings,
        settings.launch.seed,
        msgs::WIRE_SIZES,
        &mut sink,
        &mut clock,
    );
    InProcess {
        sink,
        starts: clock.0,
    }
}

/// Warm-up pings not counted (the first sends connect the ports).
const WARMUP: u64 = 10;
/// How long either side waits for one message before giving up.
const PING_TIMEOUT: Duration = Duration::from_secs(5);

/// The echo of `ping`: a process of its own, as an agent is.
#[derive(Args, Debug)]
pub struct EchoArgs {
    #[arg(long)]
    pub run_id: String,
    /// Pings to answer before exiting.
    #[arg(long)]
    pub pings: u64,
}

/// The agent side of the ping: wake on `wake/0`, take the sample from
/// `sense/0`, answer on `done` and notify `wake/sim`.
pub fn echo(args: EchoArgs) -> Result<()> {
    let run = &args.run_id;
    let node = msgs::node(run, &msgs::agent_node_name(0))?;
    let sub = msgs::sense_service(&node, run, 1, 0)?
        .subscriber_builder()
        .create()
        .context("ping subscriber")?;
    let listener = msgs::wake_service(&node, run, 1, Wake::Agent(0))?
        .listener_builder()
        .create()
        .context("ping listener")?;
    let done = msgs::done_service(&node, run, 1)?
        .publisher_builder()
        .create()
        .context("pong publisher")?;
    let wake_sim = msgs::wake_service(&node, run, 1, Wake::Sim)?
        .notifier_builder()
        .create()
        .context("pong notifier")?;
    // Ready: the ports exist, the sender may start.
    done.send_copy(DoneMsg::default())?;
    wake_sim.notify()?;
    let mut answered = 0;
    while answered < args.pings {
        // The sender pings every millisecond: a silence this long means it
        // is gone, and waiting on would leave this process behind.
        ensure!(
            msgs::wait(&listener, PING_TIMEOUT)?,
            "no ping within {PING_TIMEOUT:?}"
        );
        while let Some(s) = sub.receive()? {
            done.send_copy(DoneMsg {
                k: s.k,
                ..DoneMsg::default()
            })?;
            wake_sim.notify()?;
            answered += 1;
        }
    }
    Ok(())
}

/// A child ended when dropped: killed if it still runs (an error left
/// it waiting), then reaped.
struct Reaped(std::process::Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
        }
        let _ = self.0.wait();
    }
}

/// One-way publish→wake latency between two processes, median and p99, µs.
/// This process plays target-sim: it publishes on `sense/0` and notifies
/// `wake/0`; a child `colro bench-echo` plays agent 0 ([`echo`]) — the
/// services and waits of the protocol's two hops, under a run id of their
/// own. Half of each round trip is one hop. Between pings the sender sleeps
/// 1 ms, so the echo is asleep in its wait when a ping comes, as an agent is.
fn ping(pings: u64) -> Result<(f64, f64)> {
    let run_id = colro_run::run::fresh_run_id();
    let total = WARMUP + pings;
    let result = (|| -> Result<Vec<f64>> {
        // The services first: the echo opens them with the same limits.
        let node = msgs::node(&run_id, msgs::TARGET_SIM_NODE)?;
        let sense = msgs::sense_service(&node, &run_id, 1, 0)?
            .publisher_builder()
            .create()
            .context("ping publisher")?;
        let wake_agent = msgs::wake_service(&node, &run_id, 1, Wake::Agent(0))?
            .notifier_builder()
            .create()
            .context("ping notifier")?;
        let done = msgs::done_service(&node, &run_id, 1)?
            .subscriber_builder()
            .create()
            .context("pong subscriber")?;
        let listener = msgs::wake_service(&node, &run_id, 1, Wake::Sim)?
            .listener_builder()
            .create()
            .context("pong listener")?;
        let exe = std::env::current_exe().context("locating the colro executable")?;
        let mut child = Reaped(
            std::process::Command::new(&exe)
                .args(["bench-echo", "--run-id", &run_id, "--pings"])
                .arg(total.to_string())
                .stdin(std::process::Stdio::null())
                .stdout(std::process::Stdio::null())
                .spawn()
                .with_context(|| format!("starting {} bench-echo", exe.display()))?,
        );
        let pong = |want: Option<u64>| -> Result<()> {
            let deadline = Instant::now() + PING_TIMEOUT;
            loop {
                while let Some(d) = done.receive()? {
                    if want.is_none_or(|k| d.k == k) {
                        return Ok(());
                    }
                }
                let now = Instant::now();
                ensure!(
                    now < deadline,
                    "no answer to the ping within {PING_TIMEOUT:?}"
                );
                msgs::wait(&listener, deadline - now)?;
            }
        };
        pong(None)?;
        let mut half_us = Vec::new();
        for k in 0..total {
            let msg = SenseMsg {
                k,
                count: 0,
                kind: msgs::SenseKind::Fixes as u32,
                peers: colro_core::AgentSet::EMPTY.words(),
                fixes: [WireFix::default(); MAX_TARGETS],
                position: [0.0; 2],
                velocity: [0.0; 2],
            };
            let t = Instant::now();
            sense.send_copy(msg)?;
            wake_agent.notify()?;
            pong(Some(k))?;
            if k >= WARMUP {
                half_us.push(t.elapsed().as_secs_f64() * 1e6 / 2.0);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let status = child.0.wait().context("waiting for the echo")?;
        ensure!(status.success(), "the echo ended with {status}");
        Ok(half_us)
    })();
    colro_data::files::clean(Some(&run_id), false)?;
    let mut half_us = result?;
    Ok((
        quantile(&mut half_us.clone(), 0.5),
        quantile(&mut half_us, 0.99),
    ))
}

/// A median in whole µs, or `-` where there was nothing to measure (no
/// share at all, say).
fn us(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{x:.0}"))
}

fn table(rows: &[SizeRow]) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "colro bench step (solver {}, layout {}, r-beacon {}): protocol = target-sim's step period − \
         the slowest agent's planner time, per step (steps 1 … N−2); latency = one publish→wake \
         over iceoryx2, the same invocation; RSS = agents' VmHWM",
        rows.first().map_or("-", |r| r.solver.as_str()),
        rows.first().map_or("-", |r| match r.layout {
            Layout::Ring => "ring",
            Layout::Groups => "groups",
        }),
        rows.first()
            .and_then(|r| r.r_beacon)
            .map_or("none".to_string(), |r| format!("{r} m")),
    );
    let mut table = Table::new(&[
        ("n", 3),
        ("step_ms", 9),
        ("planner_ms", 10),
        ("protocol_us", 11),
        ("p99_us", 11),
        ("lat_us", 8),
        ("ratio", 7),
        ("proto%", 7),
        ("startup_s", 9),
        ("step0_s", 8),
        ("steps/s", 8),
        ("inproc/s", 8),
        ("rss_MiB", 8),
        ("shm", 8),
        ("missed", 6),
        ("lost", 6),
        ("same", 5),
        ("load", 5),
        ("transport", 9),
    ]);
    for r in rows {
        table.row(&[
            &r.agents,
            &format!("{:.2}", r.step_median_ms),
            &format!("{:.2}", r.planner_max_median_ms),
            &format!("{:.0}", r.protocol_median_us),
            &format!("{:.0}", r.protocol_p99_us),
            &format!("{:.1}", r.latency_median_us),
            &format!("{:.1}", r.protocol_vs_latency),
            &format!("{:.1}", 100.0 * r.protocol_share),
            &format!("{:.2}", r.startup_s),
            &format!("{:.2}", r.step0_s),
            &format!("{:.2}", r.steps_per_s),
            &format!("{:.2}", r.in_process_steps_per_s),
            &format!("{:.1}", r.rss_peak_max_kib as f64 / 1024.0),
            &r.shm_files,
            &r.missed,
            &r.lost_agents,
            &if r.traces_match { "yes" } else { "NO" },
            &format!("{:.1}", r.load_1m),
            &r.transport.as_str(),
        ]);
    }
    o.push_str(&table.finish());
    let _ = writeln!(
        o,
        "\nan ordinary step along its critical path (through the agent whose done came last), \
         medians, µs, host clock; docs/protocol.md, \"One step\"; cpu = every process's CPU \
         time in the step, busy = cpu / period of the cores:"
    );
    let mut table = Table::new(&[
        ("n", 3),
        ("sense", 9),
        ("links", 9),
        ("shares", 9),
        ("planner", 9),
        ("fuse", 9),
        ("done", 9),
        ("sim", 9),
        ("share_hop", 11),
        ("cpu", 9),
        ("busy", 8),
    ]);
    for r in rows {
        let busy = r
            .cores_busy
            .map_or("-".into(), |b| format!("{b:.2}/{}", r.cores));
        table.row(&[
            &r.agents,
            &us(r.path_sense_us),
            &us(r.path_links_us),
            &us(r.path_shares_us),
            &us(r.path_planner_us),
            &us(r.path_fuse_us),
            &us(r.path_done_us),
            &us(r.path_sim_us),
            &us(r.hop_share_us),
            &us(r.cpu_median_us),
            &busy,
        ]);
    }
    o.push_str(&table.finish());
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The launch files beside swarm-64 are the bench's layout at their n:
    /// each parses and validates, and equals what `launch_of` builds.
    #[test]
    fn the_swarm_launch_files_are_the_bench_layout() {
        for n in [16, 32, 64] {
            let path = format!("{}/../../launch/swarm-{n}.toml", env!("CARGO_MANIFEST_DIR"));
            let text = fs::read_to_string(&path).unwrap();
            let file = colro_core::settings::parse(&path, &text, &[]).unwrap();
            let built =
                colro_core::settings::parse("built", &launch_of(n, Layout::Ring).unwrap(), &[])
                    .unwrap();
            assert_eq!(file.n(), n, "{path}");
            assert_eq!(file.launch, built.launch, "{path}");
        }
    }

    /// The groups layout by hand: UAV 0 at (−1000 + 150·cos 45°, 450 +
    /// 150·sin 45°) = (−893.9, 556.1); UAV 6 in group 1, 6 km east, at
    /// 225°: (5000 − 106.1, 450 − 106.1); UAV 17 in group 4, the second
    /// row, at 135°: (−1106.1, 6556.1). Groups 6 km apart keep every pair
    /// of groups beyond r-comm + 2·v-max·dt (2,070 m): the nearest UAVs of
    /// two groups are 6000 − 2·106.1 m apart.
    #[test]
    fn the_groups_layout_by_hand() {
        assert_eq!(groups_position(0), [-893.9, 556.1]);
        assert_eq!(groups_position(6), [4893.9, 343.9]);
        assert_eq!(groups_position(17), [-1106.1, 6556.1]);
        let text = launch_of(64, Layout::Groups).unwrap();
        let s = colro_core::settings::parse("groups", &text, &[]).unwrap();
        let p: Vec<[f64; 2]> = (0..64).map(groups_position).collect();
        for i in 0..64 {
            assert_eq!(<[f64; 2]>::from(s.uav_start(i).0), p[i]);
            for j in i + 1..64 {
                let d = (p[i][0] - p[j][0]).hypot(p[i][1] - p[j][1]);
                if i / 4 == j / 4 {
                    // Adjacent corners 150·√2 = 212.1 m, opposite 300 m
                    // (to the rounding of 0.1 m).
                    let near = |x: f64| (d - x).abs() < 0.2;
                    assert!(near(212.13) || near(300.0), "{i}, {j}: {d}");
                } else {
                    assert!(d > 5787.0, "{i}, {j}: {d}");
                }
            }
        }
    }

    /// The layout keeps every pair of UAVs at least 2·d-safe apart, the
    /// margin the field's collision repulsion starts at, at every n the bench
    /// runs by default and at its smallest.
    #[test]
    fn the_layout_keeps_uavs_apart() {
        let d_safe = colro_core::config::UavCfg::default().d_safe;
        for n in [2, 3, 9, 16, 32, 64] {
            let p: Vec<[f64; 2]> = (0..n).map(|i| swarm_position(n, i)).collect();
            for i in 0..n {
                for j in i + 1..n {
                    let d = (p[i][0] - p[j][0]).hypot(p[i][1] - p[j][1]);
                    assert!(d >= 2.0 * d_safe, "n {n}: UAVs {i}, {j} {d} m apart");
                }
            }
        }
    }
    /// A step's CPU is each process's stamp at k less its stamp at k − 1,
    /// summed: target-sim 100 → 130 and agents 50 → 70, 10 → 55 give
    /// 30 + 20 + 45 = 95 µs at k = 1; a process without the stamp of k or
    /// k − 1 (lost, or a line from before `cpu_us`) leaves the step out.
    #[test]
    fn a_steps_cpu_is_every_process_s_difference_of_stamps() {
        let stamps = vec![
            vec![Some(100), Some(130), Some(131)],
            vec![Some(50), Some(70), None],
            vec![Some(10), Some(55), Some(60)],
        ];
        assert_eq!(cpu_of_step(&stamps, 1), Some(95.0));
        assert_eq!(cpu_of_step(&stamps, 2), None);
        assert_eq!(cpu_of_step(&stamps, 0), None);
        assert_eq!(cpu_of_step(&stamps, 3), None);
    }
}

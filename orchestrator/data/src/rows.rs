//! Rows that commands write and others read back: `colro bench step
//! --json`'s, which `colro plot` draws.

use colro_core::config::{Solver, Transport};
use serde::{Deserialize, Serialize};

/// Where the bench's UAVs start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    /// One ring of rings around the target (`colro bench step`'s
    /// `swarm_position`).
    #[default]
    Ring,
    /// Groups of 4, 6 km apart (`groups_position`).
    Groups,
}

/// One swarm size on one transport: a row of `colro bench step`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SizeRow {
    pub agents: usize,
    pub steps: u64,
    /// `--layout` (rows before it existed: ring).
    #[serde(default)]
    pub layout: Layout,
    /// `--r-beacon`, m (none: every beacon to every agent).
    #[serde(default)]
    pub r_beacon: Option<f64>,
    /// The agents' solver (`--solver`; rows written before it existed were
    /// dp's).
    #[serde(default = "solver_dp")]
    pub solver: Solver,
    /// The multi-process run's transport (`--transport`; iceoryx2 before it
    /// existed).
    #[serde(default)]
    pub transport: Transport,
    /// The multi-process run's iceoryx2 run id.
    pub run_id: String,
    /// Ordinary step periods measured (steps 1 … N − 2).
    pub periods: usize,
    /// target-sim's step period, median and 99th percentile, ms.
    pub step_median_ms: f64,
    pub step_p99_ms: f64,
    /// The slowest agent's planner time per step, median, ms.
    pub planner_max_median_ms: f64,
    /// Step period minus the slowest agent's planner time, per step, µs.
    pub protocol_median_us: f64,
    pub protocol_p99_us: f64,
    /// Median over the steps of protocol / period, and of planner / period.
    pub protocol_share: f64,
    pub planner_share: f64,
    /// Half the round trip of the ping: one publish→wake, µs.
    pub latency_median_us: f64,
    pub latency_p99_us: f64,
    /// protocol_median_us / latency_median_us.
    pub protocol_vs_latency: f64,
    /// One ordinary step along its critical path, medians over the steps,
    /// µs, from the processes' stamps on the host's monotonic clock
    /// (docs/protocol.md, "One step"). The path runs through the agent whose
    /// done came last; per step its parts add up to the step period:
    /// target-sim starts publishing the measurements → that agent has its
    /// own (the sense hop, with target-sim's publishing before it);
    #[serde(default)]
    pub path_sense_us: Option<f64>,
    /// → it starts publishing its shares (links from the beacons);
    #[serde(default)]
    pub path_links_us: Option<f64>,
    /// → it has every share it is owed (its own publishing, then the wait
    /// for the slowest peer);
    #[serde(default)]
    pub path_shares_us: Option<f64>,
    /// its planner;
    #[serde(default)]
    pub path_planner_us: Option<f64>,
    /// the rest until it publishes done (fuse, fly, the next beacon);
    #[serde(default)]
    pub path_fuse_us: Option<f64>,
    /// → target-sim has every done (the done hop);
    #[serde(default)]
    pub path_done_us: Option<f64>,
    /// → target-sim starts the next step (the truth file, the targets'
    /// motion; pacing, if realtime).
    #[serde(default)]
    pub path_sim_us: Option<f64>,
    /// Within `path_shares_us`, the share hop: from the later of the last
    /// share's publishing (its sender's start of publishing) and this
    /// agent's own, to having every share.
    #[serde(default)]
    pub hop_share_us: Option<f64>,
    /// The CPU time (user + system) of target-sim and every agent together
    /// per ordinary step, median, µs: the differences of their timing
    /// lines' `cpu_us` (rows before it existed have none).
    #[serde(default)]
    pub cpu_median_us: Option<f64>,
    /// Per ordinary step, that CPU time over the step period, median: how
    /// many of the machine's `cores` the step kept busy. Near `cores`, the
    /// step is bound by the CPU its processes need, not by how soon a
    /// woken process runs: the period cannot fall below cpu / cores.
    #[serde(default)]
    pub cores_busy: Option<f64>,
    /// The cores this process may run on (`available_parallelism`).
    #[serde(default)]
    pub cores: usize,
    /// From spawning target-sim to step 0's first measurement (every agent
    /// ready and connected), s, on the host's monotonic clock.
    pub startup_s: f64,
    /// Step 0's period, s: since the connect phase, an ordinary step.
    pub step0_s: f64,
    /// The multi-process run from spawn to the last process's exit, s.
    pub wall_s: f64,
    /// Steps per second over the ordinary steps, multi-process and in process.
    pub steps_per_s: f64,
    pub in_process_steps_per_s: f64,
    /// Peak RSS (VmHWM) per agent: the largest and the median, KiB, over the
    /// `rss_agents` agents sampled.
    pub rss_peak_max_kib: u64,
    pub rss_peak_median_kib: u64,
    pub rss_agents: usize,
    /// Most of the run's files in /dev/shm seen at once.
    pub shm_files: usize,
    /// Shares missed, summed over agents and steps, and agents lost.
    pub missed: u64,
    pub lost_agents: usize,
    /// Every agent's multi-process trace equals the in-process one byte for byte.
    pub traces_match: bool,
    /// The machine's 1-minute load average as the row started
    /// (`/proc/loadavg`): on a shared machine, what the times ran against.
    pub load_1m: f64,
}

fn solver_dp() -> Solver {
    Solver::Dp
}

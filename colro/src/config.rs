//! Launch files: the serde shape (kebab-case keys, unknown keys rejected) and
//! its validation into typed [`Settings`], before anything is spawned.
//!
//! Every default is written once, here, in the `Default` impls; `docs/model.md`
//! lists them with the paper's numbers. colro does no file IO: callers read
//! the text and pass the file name for error messages.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::linalg::Vec2;
use crate::model::{ConstantAcceleration, ConstantVelocity, Motion};
use crate::sensor::{FusionR, SensorModel};

/// Most agents one run supports: link requests travel as a `u64` bitmask.
pub const MAX_AGENTS: usize = 64;
/// Most targets one run supports (fixed-size wire payloads).
pub const MAX_TARGETS: usize = 16;
/// Longest horizon a planner accepts (fixed-size plan buffers).
pub const MAX_HORIZON: usize = 32;

/// Bounds on launch values that are finite but would overflow a deadline,
/// an allocation or the planner's arithmetic (docs/model.md, "Limits").
/// Steps of one run.
pub const MAX_STEPS: u64 = 10_000_000;
/// Any protocol timeout: one hour.
pub const MAX_TIMEOUT_MS: u64 = 3_600_000;
/// |coordinate| of a start position, m (10,000 km: any scenario on Earth;
/// squared distances stay far from overflow).
pub const MAX_COORDINATE: f64 = 1e7;
/// |component| of a start velocity or acceleration, m/s (m/s²).
pub const MAX_START_RATE: f64 = 1e4;
/// PSO particles, PSO iterations, dp's beam width and centroid rounds: each
/// bounds one factor of a decision's evaluations (and the beam its memory).
pub const MAX_PSO_PARTICLES: usize = 10_000;
pub const MAX_PSO_ITERATIONS: usize = 10_000;
pub const MAX_BEAM_WIDTH: usize = 1_000;
pub const MAX_CENTROID_ROUNDS: usize = 1_000;

/// A launch file that could not be turned into settings.
#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    /// A launch file that is not TOML, or not the launch file's schema: at
    /// its line and column (1-based, in characters).
    #[error("{file}:{line}:{column}: {message}")]
    Syntax {
        file: String,
        line: usize,
        column: usize,
        message: String,
    },
    /// A value out of its range; `at` is where the file sets it (none when
    /// it is a default or a `--set`'s).
    #[error("{file}{}: key `{key}`: {reason}", Place::show(at))]
    Invalid {
        file: String,
        key: String,
        reason: String,
        at: Option<Place>,
    },
    #[error("--set {arg}: {reason}")]
    Override { arg: String, reason: String },
}

mod diagnose;
pub use diagnose::Place;
use diagnose::{blame, placed, syntax};

/// Run mode (paper III-A): COLRO, or the two baselines.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Links and centroid from the NBO planner (eq. 4).
    Colro,
    /// Every UAV gets every measurement; motion planned for tracking alone.
    Centralized,
    /// No links at all.
    NoComm,
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // pad, not write: a table's `{:>11}` applies.
        f.pad(self.as_str())
    }
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Colro => "colro",
            Mode::Centralized => "centralized",
            Mode::NoComm => "no-comm",
        }
    }
}

/// How steps follow each other in wall time (docs/protocol.md). The
/// planners' budgets count evaluations in both, so a seed gives the same
/// traces either way; `realtime` only waits for the clock.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Pacing {
    Lockstep,
    Realtime,
}

/// When an undirected link (i, j) is active at step k.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinkRule {
    /// Both i and j requested it (the design's rule; a planner then assumes
    /// grants it cannot count on: docs/model.md, "Links that come true").
    Both,
    /// Either requested it (default): a request in range and paid for is
    /// granted, as each planner assumes.
    Either,
}

/// The safety layer between the potential field and the vehicle
/// (`safety.rs`, docs/model.md "Collision freedom").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Safety {
    /// The decentralized barrier filter: no pair within `uav.d-safe`
    /// (default).
    Barrier,
    /// The field alone, as before the layer (soft repulsion only).
    Off,
}

/// Whether the planner's roll-outs fly the safety layer
/// (`planner.rollout-safety`, docs/model.md "Collision freedom").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RolloutSafety {
    /// The roll-outs predict the motion as flown, layer included (default).
    #[default]
    AsFlown,
    /// The roll-outs predict with the field alone; the UAVs still fly the
    /// layer. Most of a decision's time in a dense swarm is the layer's
    /// pair search (docs/scaling.md): this trades that prediction for speed.
    Off,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelKind {
    Ca,
    Cv,
}

/// The planner's solver (`planner.solver`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Solver {
    /// Dynamic-programming beam search over links + centroid pattern search.
    Dp,
    /// The paper's hybrid particle swarm (eqs. 16–19).
    Pso,
    /// Every link sequence (small instances only): the reference optimum.
    Exhaustive,
    /// No search: zero centroid offsets, every available link (for
    /// measuring the rest of a step; `colro bench step`).
    Fixed,
}

impl std::fmt::Display for Solver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

impl Solver {
    pub fn as_str(self) -> &'static str {
        match self {
            Solver::Dp => "dp",
            Solver::Pso => "pso",
            Solver::Exhaustive => "exhaustive",
            Solver::Fixed => "fixed",
        }
    }
}

/// The launch file as written (TOML). Every section has defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct Launch {
    pub scenario: String,
    pub seed: u64,
    pub steps: u64,
    /// Step length, s.
    pub dt: f64,
    pub mode: Mode,
    /// Respawn an agent process that dies during the run (it rejoins with a
    /// fresh filter).
    pub restart: bool,
    pub target_model: TargetModelCfg,
    pub sensor: SensorCfg,
    pub uav: UavCfg,
    pub controller: ControllerCfg,
    pub planner: PlannerCfg,
    pub filter: FilterCfg,
    pub clustering: ClusteringCfg,
    /// What travels over a link: the paper's fixes, or tracks too
    /// (crate::fusion, docs/model.md "Track fusion").
    #[serde(skip_serializing_if = "crate::fusion::FusionCfg::is_default")]
    pub fusion: crate::fusion::FusionCfg,
    pub protocol: ProtocolCfg,
    pub network: crate::network::NetworkCfg,
    /// The wire between the processes, and zenoh's endpoints
    /// (crate::transport, docs/protocol.md "Transports").
    pub transport: crate::transport::Transport,
    #[serde(skip_serializing_if = "crate::transport::ZenohCfg::is_default")]
    pub zenoh: crate::transport::ZenohCfg,
    pub targets: Vec<TargetCfg>,
    pub uavs: Vec<UavStartCfg>,
}

impl Default for Launch {
    fn default() -> Self {
        Launch {
            scenario: "unnamed".into(),
            seed: 1,
            steps: 150,
            dt: 1.0,
            mode: Mode::Colro,
            restart: false,
            target_model: TargetModelCfg::default(),
            sensor: SensorCfg::default(),
            uav: UavCfg::default(),
            controller: ControllerCfg::default(),
            planner: PlannerCfg::default(),
            filter: FilterCfg::default(),
            clustering: ClusteringCfg::default(),
            fusion: Default::default(),
            protocol: ProtocolCfg::default(),
            network: Default::default(),
            transport: Default::default(),
            zenoh: Default::default(),
            targets: Vec::new(),
            uavs: Vec::new(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct TargetModelCfg {
    /// `ca` (white jerk) or `cv` (white acceleration).
    pub kind: ModelKind,
    /// Process-noise intensity q: m²/s⁵ for ca, m²/s³ for cv. Used by truth and
    /// by every filter (matched model).
    pub q: f64,
}

impl Default for TargetModelCfg {
    fn default() -> Self {
        TargetModelCfg {
            kind: ModelKind::Ca,
            q: 1e-4,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct SensorCfg {
    /// Range error per metre of range, σr = eta-r · r.
    pub eta_r: f64,
    /// Angular error, rad: cross-range σc = sigma-theta · r.
    pub sigma_theta: f64,
    /// Minimum effective range r0, m.
    pub r0: f64,
    /// Optional sensing range, m (no measurement beyond it).
    pub max_range: Option<f64>,
    /// The `R` a fix is fused with: "expected" (`E[R]` over the predicted
    /// position, default) or "mean" (R at the predicted mean).
    pub fusion_r: FusionR,
}

impl Default for SensorCfg {
    fn default() -> Self {
        let d = SensorModel::default();
        SensorCfg {
            eta_r: d.eta_r,
            sigma_theta: d.sigma_theta,
            r0: d.r0,
            max_range: d.max_range,
            fusion_r: d.fusion_r,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct UavCfg {
    /// m/s.
    pub v_max: f64,
    /// m/s².
    pub a_max: f64,
    /// Minimum separation the collision field enforces, m.
    pub d_safe: f64,
    /// Communication range: a link is possible only inside it, m.
    pub r_comm: f64,
    /// Beacon range, m: a UAV hears the beacons of the peers inside it
    /// (none: every peer, the paper's assumption; docs/protocol.md,
    /// "Neighbourhoods"). At least `r-comm`, since a link needs a beacon.
    pub r_beacon: Option<f64>,
    /// Battery E0 in link-cost units.
    pub battery: f64,
    /// Battery pacing ρ ∈ [0, 1]: at step k a UAV takes part in a link only
    /// if its battery after the message stays at or above ρ·E0·(K − k)/K
    /// (K = `steps`), so that no UAV spends its battery before the mission
    /// ends faster than ρ allows; 0 (default): off, the paper's battery.
    pub pacing: f64,
}

impl Default for UavCfg {
    fn default() -> Self {
        UavCfg {
            v_max: 35.0,
            a_max: 6.0,
            d_safe: 20.0,
            r_comm: 2000.0,
            r_beacon: None,
            battery: 1000.0,
            pacing: 0.0,
        }
    }
}

/// Gains of the potential field (paper II-A2); see `control.rs`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct ControllerCfg {
    /// Attraction to the centroid, 1/s².
    pub k_centroid: f64,
    /// Velocity matching to the centroid's velocity, 1/s.
    pub k_velocity: f64,
    /// Attraction between linked UAVs beyond `link-distance`, 1/s².
    pub k_link: f64,
    /// Linked UAVs are pulled together only beyond this distance, m.
    pub link_distance: f64,
    /// Repulsion between unlinked UAVs inside `spread-distance`, m/s².
    pub k_unlink: f64,
    pub spread_distance: f64,
    /// Short-range collision repulsion (inside 2·d-safe), m/s².
    pub k_collision: f64,
    /// The safety layer on the field's command.
    pub safety: Safety,
}

impl Default for ControllerCfg {
    fn default() -> Self {
        ControllerCfg {
            k_centroid: 0.08,
            k_velocity: 0.6,
            k_link: 0.02,
            link_distance: 100.0,
            k_unlink: 0.5,
            spread_distance: 60.0,
            k_collision: 4.0,
            safety: Safety::Barrier,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct PlannerCfg {
    pub solver: Solver,
    /// Weight p of eq. 4: p·f̃track + (1−p)·f̃energy.
    pub p: f64,
    /// Horizon H, steps.
    pub horizon: usize,
    /// linkcost(i, j) of eq. 2 per message sent (single target: constant).
    pub link_cost: f64,
    /// When set, linkcost(i, j) = φ · |s_i − s_j| per message instead of the
    /// constant `link-cost` (eq. 14, the paper's multi-target cost), φ in
    /// link-cost units per metre.
    pub link_cost_per_m: Option<f64>,
    pub link_rule: LinkRule,
    /// dp: beam width of the link search.
    pub beam_width: usize,
    /// dp: which nodes of the (cost, trace) front the beam keeps when there
    /// are more than `beam_width`: "cheapest" (default) or "spread"
    /// (docs/planners.md, "The beam rule").
    pub beam_rule: crate::planner::dp::BeamRule,
    /// dp: pattern-search rounds over the centroid offsets.
    pub centroid_rounds: usize,
    /// dp: first pattern-search step, m.
    pub centroid_step: f64,
    /// Largest centroid offset from the predicted target position, m.
    pub max_offset: f64,
    /// pso: inertia weight w of eq. 16.
    pub pso_inertia: f64,
    /// pso: cognitive factor c1 of eq. 16.
    pub pso_c1: f64,
    /// pso: social factor c2 of eq. 16.
    pub pso_c2: f64,
    /// pso: swarm size.
    pub pso_particles: usize,
    /// pso: generations, the initial swarm included (particles × iterations
    /// evaluations).
    pub pso_iterations: usize,
    /// pso: clamp of the centroid-offset velocities, m per iteration.
    pub pso_vmax: f64,
    /// pso: clamp of the link-bit velocities (sigmoid rule, eq. 18).
    pub pso_vmax_binary: f64,
    /// pso: start particle 0 at the warm start (the previous plan, shifted)
    /// instead of at random like the rest of the swarm.
    pub pso_warm_start: bool,
    /// A wall-clock budget for one decision, ms, under
    /// `protocol.pacing = "realtime"` only: when it runs out the solver
    /// returns its best plan so far and the step records a miss. Unset (the
    /// default), decisions are bounded by their evaluation budgets alone and
    /// a seed fixes every plan; set, plans depend on the machine's speed.
    pub deadline_ms: Option<f64>,
    /// Whether the roll-outs fly the safety layer (`controller.safety`) or
    /// the field alone.
    pub rollout_safety: RolloutSafety,
}

impl PlannerCfg {
    /// The decision's wall-clock budget, if `deadline-ms` is set (validated:
    /// realtime pacing only). The callers that own a clock apply it.
    pub fn deadline(&self) -> Option<std::time::Duration> {
        self.deadline_ms
            .map(|ms| std::time::Duration::from_secs_f64(ms / 1e3))
    }
}

impl Default for PlannerCfg {
    fn default() -> Self {
        PlannerCfg {
            solver: Solver::Dp,
            p: 0.2,
            horizon: 6,
            link_cost: 0.5,
            link_cost_per_m: None,
            link_rule: LinkRule::Either,
            beam_width: 8,
            beam_rule: crate::planner::dp::BeamRule::default(),
            centroid_rounds: 6,
            centroid_step: 40.0,
            max_offset: 150.0,
            // Clerc–Kennedy constriction values (χ = 0.7298, χ·2.05): the
            // standard settings that converge without tuning; see
            // docs/planners.md for these and the budget.
            pso_inertia: 0.7298,
            pso_c1: 1.49618,
            pso_c2: 1.49618,
            pso_particles: 30,
            pso_iterations: 50,
            // Half the default max-offset: a particle crosses the disk in a
            // few iterations but cannot jump across it in one.
            pso_vmax: 75.0,
            // Kennedy–Eberhart's binary-PSO clamp: Sig(±4) keeps every bit a
            // ≥ 1.8 % chance to flip.
            pso_vmax_binary: 4.0,
            pso_warm_start: true,
            deadline_ms: None,
            rollout_safety: RolloutSafety::AsFlown,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct FilterCfg {
    /// Prior sd of velocity at initialization (position from the first fix), m/s.
    pub init_velocity_sd: f64,
    /// Prior sd of acceleration at initialization, m/s².
    pub init_acceleration_sd: f64,
}

impl Default for FilterCfg {
    fn default() -> Self {
        FilterCfg {
            init_velocity_sd: 30.0,
            init_acceleration_sd: 1.0,
        }
    }
}

/// Several targets (paper II-B): how the targets are clustered (eq. 9).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct ClusteringCfg {
    /// Bhattacharyya threshold R of single-linkage clustering
    /// (dimensionless, > 0): two targets are linked when the distance
    /// between their position estimates is at most R. With equal isotropic
    /// covariances σ²I it is d²/(8σ²) (docs/model.md, "Several targets").
    pub threshold: f64,
    /// `"bhattacharyya"` (eq. 9, default) or `"sharper"`: eq. 9 with both
    /// estimates as sharp as the sharper (`crate::cluster::sharper`).
    #[serde(skip_serializing_if = "is_default_distance")]
    pub distance: crate::cluster::Distance,
}

fn is_default_distance(d: &crate::cluster::Distance) -> bool {
    *d == crate::cluster::Distance::default()
}

impl Default for ClusteringCfg {
    fn default() -> Self {
        // Joins estimates up to ~130 m apart at σ = 2 m, ~320 m at σ = 5 m.
        ClusteringCfg {
            threshold: 500.0,
            distance: Default::default(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct ProtocolCfg {
    /// `lockstep` (default): a step starts as soon as every live UAV has
    /// finished the last one. `realtime`: also no earlier than `dt` of wall
    /// time after the previous step started.
    pub pacing: Pacing,
    /// How long an agent waits for a peer's beacon or measurement, ms.
    pub peer_timeout_ms: u64,
    /// How long an agent waits for target-sim, and target-sim for agents, ms.
    pub step_timeout_ms: u64,
    /// How long the orchestrator waits for processes to come up, ms.
    pub startup_timeout_ms: u64,
}

impl Default for ProtocolCfg {
    fn default() -> Self {
        ProtocolCfg {
            pacing: Pacing::Lockstep,
            peer_timeout_ms: 2000,
            step_timeout_ms: 10_000,
            startup_timeout_ms: 30_000,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct TargetCfg {
    pub id: u32,
    pub position: [f64; 2],
    pub velocity: [f64; 2],
    #[serde(default)]
    pub acceleration: [f64; 2],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct UavStartCfg {
    pub id: u32,
    pub position: [f64; 2],
    #[serde(default)]
    pub velocity: [f64; 2],
}

/// Validated settings: what every process runs on.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    pub launch: Launch,
    pub motion: Motion,
    pub sensor: SensorModel,
    pub network: crate::network::Network,
    pub transport: crate::transport::TransportSettings,
    pub fusion: crate::fusion::Fusion,
}

impl Settings {
    pub fn n(&self) -> usize {
        self.launch.uavs.len()
    }
    pub fn m(&self) -> usize {
        self.launch.targets.len()
    }
    pub fn uav_start(&self, i: usize) -> (Vec2, Vec2) {
        let u = &self.launch.uavs[i];
        (Vec2::from(u.position), Vec2::from(u.velocity))
    }
    /// The resolved launch file, as TOML (saved into the run directory).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(&self.launch).expect("a validated launch serializes")
    }
}

/// How a `--set` is written, for one of `key` that is not.
pub fn set_form(key: &str) -> String {
    format!("a --set takes KEY=VALUE as one argument: `--set {key}=VALUE`")
}

/// Parse and validate a launch file's text; `file` names it in errors.
pub fn parse(file: &str, text: &str, overrides: &[String]) -> Result<Settings, ConfigError> {
    let base: toml::Table = toml::from_str(text).map_err(|e| syntax(file, text, &e))?;
    let mut value = base.clone();
    for arg in overrides {
        apply_override(&mut value, arg)?;
    }
    let launch: Launch = match value.try_into() {
        Ok(l) => l,
        Err(e) => return Err(blame(file, text, &base, overrides, &e)),
    };
    validate(file, launch).map_err(|e| placed(e, text, overrides))
}

/// `--set key.path=value`: the value is parsed as a TOML value (so `0.01`,
/// `"dp"`, `[1, 2]` and `true` all work), falling back to a bare string.
pub fn apply_override(table: &mut toml::Table, arg: &str) -> Result<(), ConfigError> {
    let err = |reason: &str| ConfigError::Override {
        arg: arg.into(),
        reason: reason.into(),
    };
    let (key, raw) = arg.split_once('=').ok_or_else(|| {
        let key = arg.trim();
        err(&set_form(if key.is_empty() { "KEY" } else { key }))
    })?;
    let key = key.trim();
    if key.is_empty() {
        return Err(err("empty key"));
    }
    let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").expect("parsed table has v"),
        Err(_) => toml::Value::String(raw.trim().to_string()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    let mut cur = table;
    for part in &parts[..parts.len() - 1] {
        let entry = cur
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = entry
            .as_table_mut()
            .ok_or_else(|| err(&format!("`{part}` is not a table")))?;
    }
    cur.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

fn validate(file: &str, launch: Launch) -> Result<Settings, ConfigError> {
    let bad = |key: &str, reason: String| ConfigError::Invalid {
        file: file.into(),
        key: key.into(),
        reason,
        at: None,
    };
    let check_start = |key: &str, pos: &[f64; 2], rates: &[&[f64; 2]]| {
        if pos.iter().any(|x| x.abs() > MAX_COORDINATE) {
            return Err(bad(
                key,
                format!("position {pos:?} is beyond ±{MAX_COORDINATE:e} m"),
            ));
        }
        if rates
            .iter()
            .any(|r| r.iter().any(|x| x.abs() > MAX_START_RATE))
        {
            return Err(bad(
                key,
                format!("a velocity or acceleration component is beyond ±{MAX_START_RATE:e}"),
            ));
        }
        Ok(())
    };
    let finite_pos = |key: &str, v: f64| -> Result<(), ConfigError> {
        if !v.is_finite() || v <= 0.0 {
            Err(bad(key, format!("must be a finite number > 0, got {v}")))
        } else {
            Ok(())
        }
    };
    let finite_nonneg = |key: &str, v: f64| -> Result<(), ConfigError> {
        if !v.is_finite() || v < 0.0 {
            Err(bad(key, format!("must be a finite number >= 0, got {v}")))
        } else {
            Ok(())
        }
    };
    let l = &launch;
    if l.steps == 0 || l.steps > MAX_STEPS {
        return Err(bad(
            "steps",
            format!("must be from 1 to {MAX_STEPS}, got {}", l.steps),
        ));
    }
    finite_pos("dt", l.dt)?;
    finite_nonneg("target-model.q", l.target_model.q)?;
    finite_pos("sensor.eta-r", l.sensor.eta_r)?;
    finite_pos("sensor.sigma-theta", l.sensor.sigma_theta)?;
    finite_pos("sensor.r0", l.sensor.r0)?;
    if let Some(r) = l.sensor.max_range {
        finite_pos("sensor.max-range", r)?;
    }
    finite_pos("uav.v-max", l.uav.v_max)?;
    finite_pos("uav.a-max", l.uav.a_max)?;
    finite_nonneg("uav.d-safe", l.uav.d_safe)?;
    finite_pos("uav.r-comm", l.uav.r_comm)?;
    if let Some(r) = l.uav.r_beacon {
        finite_pos("uav.r-beacon", r)?;
        if r < l.uav.r_comm {
            return Err(bad(
                "uav.r-beacon",
                format!(
                    "must be at least uav.r-comm ({}), got {r}: a link needs the peer's beacon",
                    l.uav.r_comm
                ),
            ));
        }
    }
    finite_nonneg("uav.battery", l.uav.battery)?;
    finite_nonneg("uav.pacing", l.uav.pacing)?;
    if l.uav.pacing > 1.0 {
        return Err(bad(
            "uav.pacing",
            format!("must be in [0, 1], got {}", l.uav.pacing),
        ));
    }
    let c = &l.controller;
    for (k, v) in [
        ("controller.k-centroid", c.k_centroid),
        ("controller.k-velocity", c.k_velocity),
        ("controller.k-link", c.k_link),
        ("controller.link-distance", c.link_distance),
        ("controller.k-unlink", c.k_unlink),
        ("controller.spread-distance", c.spread_distance),
        ("controller.k-collision", c.k_collision),
    ] {
        finite_nonneg(k, v)?;
    }
    let p = &l.planner;
    if !(p.p.is_finite() && (0.0..=1.0).contains(&p.p)) {
        return Err(bad("planner.p", format!("must lie in [0, 1], got {}", p.p)));
    }
    if p.horizon == 0 || p.horizon > MAX_HORIZON {
        return Err(bad(
            "planner.horizon",
            format!("must be from 1 to {MAX_HORIZON}, got {}", p.horizon),
        ));
    }
    finite_nonneg("planner.link-cost", p.link_cost)?;
    if let Some(phi) = p.link_cost_per_m {
        finite_nonneg("planner.link-cost-per-m", phi)?;
    }
    for (k, v, max) in [
        ("planner.beam-width", p.beam_width, MAX_BEAM_WIDTH),
        (
            "planner.centroid-rounds",
            p.centroid_rounds,
            MAX_CENTROID_ROUNDS,
        ),
        ("planner.pso-particles", p.pso_particles, MAX_PSO_PARTICLES),
        (
            "planner.pso-iterations",
            p.pso_iterations,
            MAX_PSO_ITERATIONS,
        ),
    ] {
        if v == 0 || v > max {
            return Err(bad(k, format!("must be from 1 to {max}, got {v}")));
        }
    }
    // planner.beam-rule: a name other than "spread" or "cheapest" fails the
    // parse, naming the key; either rule is valid at every width.
    finite_pos("planner.centroid-step", p.centroid_step)?;
    finite_nonneg("planner.max-offset", p.max_offset)?;
    for (k, v) in [
        ("planner.pso-inertia", p.pso_inertia),
        ("planner.pso-c1", p.pso_c1),
        ("planner.pso-c2", p.pso_c2),
    ] {
        finite_nonneg(k, v)?;
    }
    finite_pos("planner.pso-vmax", p.pso_vmax)?;
    finite_pos("planner.pso-vmax-binary", p.pso_vmax_binary)?;
    let peers = l.uavs.len().saturating_sub(1);
    if p.solver == Solver::Exhaustive && !crate::planner::exhaustive::feasible(peers, p.horizon) {
        return Err(bad(
            "planner.solver",
            format!(
                "exhaustive enumerates 2^(peers·H) link sequences: {peers} peers × H = {} is {} bits, \
                 more than {}; use dp or pso, or fewer UAVs or a shorter horizon",
                p.horizon,
                peers * p.horizon,
                crate::planner::exhaustive::MAX_BITS
            ),
        ));
    }
    finite_pos("filter.init-velocity-sd", l.filter.init_velocity_sd)?;
    finite_pos("filter.init-acceleration-sd", l.filter.init_acceleration_sd)?;
    for (k, v) in [
        ("protocol.peer-timeout-ms", l.protocol.peer_timeout_ms),
        ("protocol.step-timeout-ms", l.protocol.step_timeout_ms),
        ("protocol.startup-timeout-ms", l.protocol.startup_timeout_ms),
    ] {
        if v == 0 || v > MAX_TIMEOUT_MS {
            return Err(bad(
                k,
                format!("must be from 1 to {MAX_TIMEOUT_MS} (one hour), got {v}"),
            ));
        }
    }
    // Agents give target-sim twice the step timeout, and target-sim may
    // spend one of them on a silent agent: a paced step must fit in the
    // other.
    if l.protocol.pacing == Pacing::Realtime && l.dt * 1000.0 >= l.protocol.step_timeout_ms as f64 {
        return Err(bad(
            "protocol.pacing",
            format!(
                "\"realtime\" paces one step per dt = {} s of wall time, which must be below \
                 protocol.step-timeout-ms ({} ms)",
                l.dt, l.protocol.step_timeout_ms
            ),
        ));
    }
    if let Some(ms) = p.deadline_ms {
        if l.protocol.pacing != Pacing::Realtime {
            return Err(bad(
                "planner.deadline-ms",
                "a wall-clock deadline needs protocol.pacing = \"realtime\" (`colro run \
                 --realtime`): a lockstep run is bounded by evaluation budgets, which keeps it \
                 deterministic"
                    .into(),
            ));
        }
        if !(ms.is_finite() && ms > 0.0 && ms < l.dt * 1000.0) {
            return Err(bad(
                "planner.deadline-ms",
                format!(
                    "must lie in (0, dt) = (0, {} ms), got {ms}: a decision must leave the step \
                     time to fly and report",
                    l.dt * 1000.0
                ),
            ));
        }
    }
    let n = l.uavs.len();
    if n == 0 {
        return Err(bad(
            "uavs",
            "at least one [[uavs]] entry is required".into(),
        ));
    }
    if n > MAX_AGENTS {
        return Err(bad(
            "uavs",
            format!("{n} UAVs; at most {MAX_AGENTS} are supported"),
        ));
    }
    for (i, u) in l.uavs.iter().enumerate() {
        if u.id as usize != i {
            return Err(bad(
                &format!("uavs[{i}].id"),
                format!(
                    "ids must be 0, 1, …, {} in order, got {}",
                    n.saturating_sub(1),
                    u.id
                ),
            ));
        }
        for (j, v) in u.position.iter().chain(u.velocity.iter()).enumerate() {
            if !v.is_finite() {
                return Err(bad(
                    &format!("uavs[{i}]"),
                    format!("component {j} is not finite"),
                ));
            }
        }
        check_start(&format!("uavs[{i}]"), &u.position, &[&u.velocity])?;
    }
    let m = l.targets.len();
    if m == 0 {
        return Err(bad(
            "targets",
            "at least one [[targets]] entry is required".into(),
        ));
    }
    if m > MAX_TARGETS {
        return Err(bad(
            "targets",
            format!("{m} targets; at most {MAX_TARGETS} are supported"),
        ));
    }
    for (i, t) in l.targets.iter().enumerate() {
        if let Some(h) = l.targets[..i].iter().position(|u| u.id == t.id) {
            return Err(bad(
                &format!("targets[{i}].id"),
                format!("duplicate target id {} (targets[{h}] has it)", t.id),
            ));
        }
    }
    if m > n {
        // The paper's swarm splits into groups, one or more UAVs per
        // cluster (II-B); with fewer UAVs than targets some target could
        // never be followed once they part.
        return Err(bad(
            "targets",
            format!(
                "{m} targets but {n} UAVs: multi-target tracking (paper II-B) needs at least as many UAVs as targets"
            ),
        ));
    }
    {
        let r = l.clustering.threshold;
        if !(r.is_finite() && r > 0.0) {
            return Err(bad(
                "clustering.threshold",
                format!("must be a finite number > 0 (a Bhattacharyya distance), got {r}"),
            ));
        }
    }
    for (i, t) in l.targets.iter().enumerate() {
        if t.id as usize != i {
            return Err(bad(
                &format!("targets[{i}].id"),
                format!(
                    "ids must be 0, 1, …, {} in order, got {}",
                    m.saturating_sub(1),
                    t.id
                ),
            ));
        }
        let all = t.position.iter().chain(&t.velocity).chain(&t.acceleration);
        if all.clone().any(|v| !v.is_finite()) {
            return Err(bad(
                &format!("targets[{i}]"),
                "a component is not finite".into(),
            ));
        }
        check_start(
            &format!("targets[{i}]"),
            &t.position,
            &[&t.velocity, &t.acceleration],
        )?;
    }
    let motion = match l.target_model.kind {
        ModelKind::Ca => Motion::Ca(ConstantAcceleration {
            q: l.target_model.q,
        }),
        ModelKind::Cv => Motion::Cv(ConstantVelocity {
            q: l.target_model.q,
        }),
    };
    let sensor = SensorModel {
        eta_r: l.sensor.eta_r,
        sigma_theta: l.sensor.sigma_theta,
        r0: l.sensor.r0,
        max_range: l.sensor.max_range,
        fusion_r: l.sensor.fusion_r,
    };
    let network = crate::network::Network::from_cfg(file, &l.network, n, l.dt)?;
    let transport = crate::transport::validate(file, l.transport, &l.zenoh, n)?;
    let fusion = crate::fusion::Fusion::from_cfg(file, &l.fusion, || {
        crate::fusion::track_floor(&motion, &sensor, &l.filter, n, l.steps, l.dt)
    })?;
    Ok(Settings {
        launch,
        motion,
        sensor,
        network,
        transport,
        fusion,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A mode or solver has one name: in launch files and summaries
    /// (serde), on the command line (clap) and in tables (`as_str`).
    #[cfg(feature = "clap")]
    #[test]
    fn modes_and_solvers_have_one_name_everywhere() {
        use clap::ValueEnum;
        fn check<T: ValueEnum + Serialize + std::fmt::Display>(name: fn(&T) -> &'static str) {
            for v in T::value_variants() {
                let clap_name = v.to_possible_value().unwrap().get_name().to_string();
                assert_eq!(clap_name, name(v));
                assert_eq!(serde_json::to_value(v).unwrap(), name(v));
                assert_eq!(v.to_string(), name(v));
            }
        }
        check::<Mode>(|m| m.as_str());
        check::<Solver>(|s| s.as_str());
        assert_eq!(Mode::value_variants().len(), 3);
        assert_eq!(Solver::value_variants().len(), 4);
        // A name clap does not know is refused with the ones it does.
        let e = Solver::from_str("bogus", false).unwrap_err();
        assert!(e.contains("bogus"), "{e}");
    }

    const MINIMAL: &str = r#"
        [[targets]]
        id = 0
        position = [0.0, 0.0]
        velocity = [10.0, 0.0]
        [[uavs]]
        id = 0
        position = [-100.0, 0.0]
    "#;

    #[test]
    fn rollout_safety_reads_its_two_values_and_names_the_key_otherwise() {
        let read = |sets: &[&str]| {
            parse(
                "t.toml",
                MINIMAL,
                &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
            )
            .map(|s| s.launch.planner.rollout_safety)
        };
        assert_eq!(read(&[]).unwrap(), RolloutSafety::AsFlown);
        let off = read(&["planner.rollout-safety=\"off\""]).unwrap();
        assert_eq!(off, RolloutSafety::Off);
        let e = read(&["planner.rollout-safety=\"barrier\""]).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("planner.rollout-safety") && text.contains("as-flown"),
            "{text}"
        );
    }

    #[test]
    fn a_decision_deadline_needs_realtime_pacing_and_room_in_the_step() {
        let key = |sets: &[&str]| match parse(
            "t.toml",
            MINIMAL,
            &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
        ) {
            Err(ConfigError::Invalid { key, .. }) => Some(key),
            Err(e) => panic!("{e}"),
            Ok(_) => None,
        };
        // Lockstep (the default): refused, the run must stay deterministic.
        assert_eq!(
            key(&["planner.deadline-ms=5"]).as_deref(),
            Some("planner.deadline-ms")
        );
        let rt = "protocol.pacing=\"realtime\"";
        // dt = 1 s: the budget must lie in (0, 1000) ms.
        assert_eq!(key(&[rt, "planner.deadline-ms=5"]), None);
        for bad in ["0", "-1", "1000", "inf"] {
            let set = format!("planner.deadline-ms={bad}");
            assert_eq!(
                key(&[rt, &set]).as_deref(),
                Some("planner.deadline-ms"),
                "{bad}"
            );
        }
    }

    #[test]
    fn minimal_file_gets_defaults() {
        let s = parse("t.toml", MINIMAL, &[]).unwrap();
        assert_eq!(s.launch.steps, 150);
        assert_eq!(s.launch.planner.horizon, 6);
        assert_eq!(s.n(), 1);
    }

    #[test]
    fn unknown_key_is_named() {
        let e = parse("t.toml", &format!("bogus = 1\n{MINIMAL}"), &[]).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("t.toml") && msg.contains("bogus"), "{msg}");
    }

    #[test]
    fn override_sets_nested_keys_and_is_validated() {
        let s = parse("t.toml", MINIMAL, &["planner.p=0.01".into()]).unwrap();
        assert_eq!(s.launch.planner.p, 0.01);
        let e = parse("t.toml", MINIMAL, &["planner.p=1.5".into()]).unwrap_err();
        assert!(e.to_string().contains("planner.p"), "{e}");
        let e = parse("t.toml", MINIMAL, &["planner.nope=1".into()]).unwrap_err();
        assert!(e.to_string().contains("nope"), "{e}");
    }

    #[test]
    fn out_of_range_values_are_rejected() {
        for (set, key) in [
            ("dt=0", "dt"),
            ("dt=-1.0", "dt"),
            ("planner.horizon=0", "planner.horizon"),
            ("sensor.eta-r=-0.1", "sensor.eta-r"),
            ("sensor.r0=nan", "sensor.r0"),
            // Finite but overflowing (issue #15, items 9 and 10).
            ("steps=10000001", "steps"),
            (
                "protocol.step-timeout-ms=9223372036854775807",
                "protocol.step-timeout-ms",
            ),
            (
                "protocol.peer-timeout-ms=3600001",
                "protocol.peer-timeout-ms",
            ),
            ("planner.pso-particles=1000000000", "planner.pso-particles"),
            ("planner.pso-iterations=10001", "planner.pso-iterations"),
            (
                "planner.centroid-rounds=1000000000000",
                "planner.centroid-rounds",
            ),
            ("planner.beam-width=1001", "planner.beam-width"),
            ("uav.r-beacon=inf", "uav.r-beacon"),
            // Below r-comm (2,000 m by default): a link needs the beacon.
            ("uav.r-beacon=1999.9", "uav.r-beacon"),
        ] {
            let e = parse("t.toml", MINIMAL, &[set.into()]).unwrap_err();
            assert!(e.to_string().contains(key), "{set}: {e}");
        }
    }

    #[test]
    fn huge_start_coordinates_are_refused() {
        // Finite but huge (issue #15, item 8): dp's arithmetic squares them.
        for (text, key) in [
            (
                MINIMAL.replace("[-100.0, 0.0]", "[1e100, 1e100]"),
                "uavs[0]",
            ),
            (
                MINIMAL.replace("[0.0, 0.0]", "[0.0, 1.0000001e7]"),
                "targets[0]",
            ),
            (
                MINIMAL.replace("[10.0, 0.0]", "[10001.0, 0.0]"),
                "targets[0]",
            ),
        ] {
            let e = parse("t.toml", &text, &[]).unwrap_err();
            assert!(e.to_string().contains(key), "{e}");
        }
        // The bounds themselves are allowed.
        let edge = MINIMAL.replace("[-100.0, 0.0]", "[-1e7, 1e7]");
        assert!(parse("t.toml", &edge, &[]).is_ok());
    }

    #[test]
    fn a_launch_file_s_errors_point_at_their_line_and_column() {
        // Counted by hand: line 2 of "a = 1\nbé = [2\n" is `bé = [2`, and
        // its `[`, byte 12, is the sixth character (é is two bytes, one
        // character).
        assert_eq!(
            Place::of("a = 1\nbé = [2\n", 12),
            Place { line: 2, column: 6 }
        );
        assert_eq!(Place::of("a = 1\n", 0), Place { line: 1, column: 1 });
        // MINIMAL's lines: 1 is empty, 2–5 the target, 6–8 the UAV; the
        // planner table follows at 9 and its key at 10, indented 8 spaces.
        let with = |line: &str| format!("{MINIMAL}        [planner]\n        {line}\n");
        // A mistyped key in the file: its line, column 9, and the guess.
        let e = parse("t.toml", &with("horizn = 6"), &[]).unwrap_err();
        match &e {
            ConfigError::Syntax {
                file,
                line,
                column,
                message,
            } => {
                assert_eq!((file.as_str(), *line, *column), ("t.toml", 10, 9));
                assert!(
                    message.starts_with(
                        "unknown key `planner.horizn`; did you mean `planner.horizon`?"
                    ),
                    "{message}"
                );
                assert!(!message.contains('\n'), "{message}");
            }
            other => panic!("{other:?}"),
        }
        assert!(
            e.to_string()
                .starts_with("t.toml:10:9: unknown key `planner.horizn`"),
            "{e}"
        );
        // A value of the wrong type: its key, at the value.
        let e = parse("t.toml", &with("horizon = \"six\""), &[]).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("t.toml:10:19: key `planner.horizon`: invalid type"),
            "{e}"
        );
        // A value out of range in the file: at the value, column 13.
        let e = parse("t.toml", &with("p = 1.5"), &[]).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("t.toml:10:13: key `planner.p`: must lie in [0, 1]"),
            "{e}"
        );
        // The same value from --set is the --set's: no place in the file.
        let e = parse("t.toml", &with("horizon = 6"), &["planner.p=1.5".into()]).unwrap_err();
        assert!(e.to_string().starts_with("t.toml: key `planner.p`:"), "{e}");
        // An entry of an array of tables: its header, `[[uavs]]` at line 6.
        let far = MINIMAL.replace("[-100.0, 0.0]", "[1e9, 0.0]");
        let e = parse("t.toml", &far, &[]).unwrap_err();
        assert!(
            e.to_string().starts_with("t.toml:6:9: key `uavs[0]`:"),
            "{e}"
        );
        // Not TOML: where the parser stopped, the message on one line.
        let e = parse("t.toml", "steps = 10\nseed = [1\n", &[]).unwrap_err();
        assert!(
            e.to_string().starts_with("t.toml:2:10: unclosed array"),
            "{e}"
        );
        // A --set written as two arguments names the form it takes.
        let e = parse("t.toml", MINIMAL, &["steps".into()]).unwrap_err();
        assert!(e.to_string().contains("`--set steps=VALUE`"), "{e}");
        // A mistyped --set: one line, with the guess.
        let e = parse("t.toml", MINIMAL, &["planner.pp=0.1".into()]).unwrap_err();
        assert!(!e.to_string().contains('\n'), "{e}");
        assert!(
            e.to_string()
                .contains("unknown key `planner.pp`; did you mean `planner.p`?"),
            "{e}"
        );
    }

    #[test]
    fn a_mistyped_set_is_blamed_with_a_suggestion() {
        // The file is fine; the --set is not (issue #15, item 11).
        let e = parse("t.toml", MINIMAL, &["planner.pp=0.1".into()]).unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("--set planner.pp=0.1"), "{msg}");
        assert!(msg.contains("did you mean `planner.p`?"), "{msg}");
        let e = parse("t.toml", MINIMAL, &["stpes=10".into()]).unwrap_err();
        assert!(e.to_string().contains("did you mean `steps`?"), "{e}");
        // Far from any key: no guess.
        let e = parse("t.toml", MINIMAL, &["planner.zzzzzz=1".into()]).unwrap_err();
        assert!(!e.to_string().contains("did you mean"), "{e}");
        // A broken file is still the file's, --set or not.
        let bad = format!("bogus = 1\n{MINIMAL}");
        let e = parse("t.toml", &bad, &["steps=10".into()]).unwrap_err();
        assert!(
            e.to_string().contains("t.toml") && e.to_string().contains("bogus"),
            "{e}"
        );
    }

    #[test]
    fn a_deeply_nested_file_gets_a_short_error() {
        let text = format!("x = {}1{}", "[".repeat(50_000), "]".repeat(50_000));
        let e = parse("deep.toml", &text, &[]).unwrap_err();
        assert!(e.to_string().len() < 2200, "{} bytes", e.to_string().len());
        assert!(e.to_string().contains("deep.toml"));
    }

    #[test]
    fn resolved_toml_round_trips() {
        let s = parse("t.toml", MINIMAL, &[]).unwrap();
        let again = parse("resolved.toml", &s.to_toml(), &[]).unwrap();
        assert_eq!(s, again);
    }
}

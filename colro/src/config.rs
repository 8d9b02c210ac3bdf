//! The launch file's vocabulary: its serde shape (kebab-case keys, unknown
//! keys rejected), section by section, the run's limits and the names of
//! modes, solvers and rules. Turning a file into validated settings is
//! [`crate::settings`]'s.
//!
//! Every default is written once, here, in the `Default` impls; `docs/model.md`
//! lists them with the paper's numbers.

use serde::{Deserialize, Serialize};

use crate::sensor::FusionR;

/// Most agents one run supports: a set of agents (`AgentSet`) has a bit
/// for each, and travels as its words (docs/protocol.md).
pub const MAX_AGENTS: usize = 1024;
/// Most UAVs one agent plans and flies among at a step (its view: itself
/// and its nearest heard peers, `step::view`): the planner's, the field's
/// and the safety layer's sets of members are `u64` masks, their loops the
/// hot ones.
pub const MAX_VIEW: usize = 64;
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

pub mod error;
pub use error::{ConfigError, Place};

/// Which nodes of the (cost, trace) front the beam keeps when the front is
/// longer than `planner.dp.beam-width` (`planner.dp.beam-rule`); see
/// `planner::dp`'s `prune`.
/// The default is `Cheapest`: at the same time it planned a lower objective
/// than `Spread` in 5468 of 9000 decisions of the default scenario (higher
/// in 565) and 1–2 % lower at n = 16, 32 in `colro bench planner`
/// (docs/planners.md, "The beam rule").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BeamRule {
    /// The `width` cheapest nodes of the front (default).
    #[default]
    Cheapest,
    /// `width` nodes spread evenly along the front ordered by cost, from the
    /// cheapest to the least uncertain.
    Spread,
}

impl BeamRule {
    pub fn as_str(self) -> &'static str {
        match self {
            BeamRule::Spread => "spread",
            BeamRule::Cheapest => "cheapest",
        }
    }
}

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
    #[serde(skip_serializing_if = "FusionCfg::is_default")]
    pub fusion: FusionCfg,
    /// Track management (docs/model.md, "Track deletion").
    #[serde(skip_serializing_if = "TrackerCfg::is_default")]
    pub tracker: TrackerCfg,
    pub protocol: ProtocolCfg,
    pub network: crate::network::NetworkCfg,
    /// The wire between the processes, and zenoh's endpoints
    /// (crate::transport, docs/protocol.md "Transports").
    pub transport: Transport,
    #[serde(skip_serializing_if = "ZenohCfg::is_default")]
    pub zenoh: ZenohCfg,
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
            tracker: TrackerCfg::default(),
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
    /// The chance that a target in range is detected at a step, at range 0
    /// (1: every target in range, every step).
    #[serde(skip_serializing_if = "is_one")]
    pub detection_probability: f64,
    /// Range, m, at which the detection probability has fallen to half of
    /// `detection-probability` (P_D(r) = P_D · 2^−(r/r½)²); unset: the same
    /// at every range.
    pub detection_half_range: Option<f64>,
    /// Expected false detections per UAV and step (Poisson), uniform over
    /// the disc of `clutter-radius` around the UAV (0: none).
    #[serde(skip_serializing_if = "is_zero_f")]
    pub clutter_per_scan: f64,
    /// The radius, m, of the disc clutter falls in; unset: `max-range`.
    pub clutter_radius: Option<f64>,
    /// Whether a detection carries the id of the target it is of.
    #[serde(skip_serializing_if = "Association::is_known")]
    pub association: Association,
}

/// `sensor.association`: "known", each detection labelled with its target
/// (the paper's II-B), or "unknown", no label and the scan shuffled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Association {
    #[default]
    Known,
    Unknown,
}

impl Association {
    fn is_known(&self) -> bool {
        *self == Association::Known
    }
}

fn is_zero_f(x: &f64) -> bool {
    *x == 0.0
}

/// A default of 1 is left out of the resolved launch file, which then reads
/// as it did before the key existed.
fn is_one(x: &f64) -> bool {
    *x == 1.0
}

impl Default for SensorCfg {
    fn default() -> Self {
        let d = crate::sensor::SensorModel::default();
        SensorCfg {
            eta_r: d.eta_r,
            sigma_theta: d.sigma_theta,
            r0: d.r0,
            max_range: d.max_range,
            fusion_r: d.fusion_r,
            detection_probability: d.detection_probability,
            detection_half_range: d.detection_half_range,
            clutter_per_scan: 0.0,
            clutter_radius: None,
            association: Association::Known,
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
    /// Largest centroid offset from the predicted target position, m (every
    /// solver's search stays inside this disk).
    pub max_offset: f64,
    /// A wall-clock budget for one decision, ms, under
    /// `protocol.pacing = "realtime"` only: when it runs out the solver
    /// returns its best plan so far and the step records a miss. Unset (the
    /// default), decisions are bounded by their evaluation budgets alone and
    /// a seed fixes every plan; set, plans depend on the machine's speed.
    pub deadline_ms: Option<f64>,
    /// Whether the roll-outs fly the safety layer (`controller.safety`) or
    /// the field alone.
    pub rollout_safety: RolloutSafety,
    /// `[planner.dp]`: the dp solver's search (also exhaustive's start).
    pub dp: DpCfg,
    /// `[planner.pso]`: the PSO solver's swarm.
    pub pso: PsoCfg,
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
            max_offset: 150.0,
            deadline_ms: None,
            rollout_safety: RolloutSafety::AsFlown,
            dp: DpCfg::default(),
            pso: PsoCfg::default(),
        }
    }
}

/// `[planner.dp]`: dynamic-programming beam search over the links, then a
/// pattern search over the centroid offsets (docs/planners.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct DpCfg {
    /// Beam width of the link search.
    pub beam_width: usize,
    /// Which nodes of the (cost, trace) front the beam keeps when there are
    /// more than `beam-width`: "cheapest" (default) or "spread"
    /// (docs/planners.md, "The beam rule").
    pub beam_rule: BeamRule,
    /// Pattern-search rounds over the centroid offsets.
    pub centroid_rounds: usize,
    /// First pattern-search step, m.
    pub centroid_step: f64,
}

impl Default for DpCfg {
    fn default() -> Self {
        DpCfg {
            beam_width: 8,
            beam_rule: BeamRule::default(),
            centroid_rounds: 6,
            centroid_step: 40.0,
        }
    }
}

/// `[planner.pso]`: the paper's hybrid particle swarm (eqs. 16–19).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct PsoCfg {
    /// Swarm size.
    pub particles: usize,
    /// Generations, the initial swarm included (particles × iterations
    /// evaluations).
    pub iterations: usize,
    /// Inertia weight w of eq. 16.
    pub inertia: f64,
    /// Cognitive factor c1 of eq. 16.
    pub c1: f64,
    /// Social factor c2 of eq. 16.
    pub c2: f64,
    /// Clamp of the centroid-offset velocities, m per iteration.
    pub vmax: f64,
    /// Clamp of the link-bit velocities (sigmoid rule, eq. 18).
    pub vmax_binary: f64,
    /// Start particle 0 at the warm start (the previous plan, shifted)
    /// instead of at random like the rest of the swarm.
    pub warm_start: bool,
}

impl Default for PsoCfg {
    fn default() -> Self {
        PsoCfg {
            particles: 30,
            iterations: 50,
            // Clerc–Kennedy constriction values (χ = 0.7298, χ·2.05): the
            // standard settings that converge without tuning; see
            // docs/planners.md for these and the budget.
            inertia: 0.7298,
            c1: 1.49618,
            c2: 1.49618,
            // Half the default max-offset: a particle crosses the disk in a
            // few iterations but cannot jump across it in one.
            vmax: 75.0,
            // Kennedy–Eberhart's binary-PSO clamp: Sig(±4) keeps every bit a
            // ≥ 1.8 % chance to flip.
            vmax_binary: 4.0,
            warm_start: true,
        }
    }
}

/// The planner keys that moved into `[planner.dp]` and `[planner.pso]`:
/// (the old dotted key, the new one). A launch file or `--set` that still
/// names an old key is refused with the new one (`settings::parse`).
pub const MOVED_KEYS: &[(&str, &str)] = &[
    ("planner.beam-width", "planner.dp.beam-width"),
    ("planner.beam-rule", "planner.dp.beam-rule"),
    ("planner.centroid-rounds", "planner.dp.centroid-rounds"),
    ("planner.centroid-step", "planner.dp.centroid-step"),
    ("planner.pso-particles", "planner.pso.particles"),
    ("planner.pso-iterations", "planner.pso.iterations"),
    ("planner.pso-inertia", "planner.pso.inertia"),
    ("planner.pso-c1", "planner.pso.c1"),
    ("planner.pso-c2", "planner.pso.c2"),
    ("planner.pso-vmax", "planner.pso.vmax"),
    ("planner.pso-vmax-binary", "planner.pso.vmax-binary"),
    ("planner.pso-warm-start", "planner.pso.warm-start"),
];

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
    /// Where the target is, and its motion, at the step it appears.
    pub position: [f64; 2],
    pub velocity: [f64; 2],
    #[serde(default)]
    pub acceleration: [f64; 2],
    /// The first step the target exists at (unset: 0); before it, no truth
    /// and no detection of it, and it does not move.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub appear: Option<u64>,
    /// The first step it no longer exists at (unset: it stays to the end).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vanish: Option<u64>,
}

impl TargetCfg {
    /// Whether the target exists at step `k`.
    pub fn alive(&self, k: u64) -> bool {
        k >= self.appear.unwrap_or(0) && self.vanish.is_none_or(|v| k < v)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct UavStartCfg {
    pub id: u32,
    pub position: [f64; 2],
    #[serde(default)]
    pub velocity: [f64; 2],
}

/// What travels over an active link.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FusionMode {
    /// The paper's exchange (II-A): the step's fixes, one hop, each fused
    /// once by a Kalman update.
    #[default]
    Measurements,
    /// The fixes, and the sender's own tracks that the receiver's picture
    /// lacks (covariance intersection on arrival).
    Tracks,
}

impl FusionMode {
    pub fn as_str(self) -> &'static str {
        match self {
            FusionMode::Measurements => "measurements",
            FusionMode::Tracks => "tracks",
        }
    }
}

/// `[fusion]` of a launch file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct FusionCfg {
    pub mode: FusionMode,
    /// The energy one track adds to the message carrying it, in link costs
    /// (the message itself costs one): a track's wire size against a
    /// measurement message's (docs/model.md, "Track fusion").
    pub track_cost: f64,
    /// A track of a target goes to a peer only when its position trace is
    /// at most (1 − this) times what the sender predicts the peer's is
    /// (event-triggered sending; in [0, 1)).
    pub send_threshold: f64,
    /// At most one track of a target to a peer per this many steps.
    pub track_period: u64,
    /// With several targets, the weight in the planner's f̃track of each
    /// target outside the chosen clusters (theirs is eq. 13's 1/s_c): what
    /// a link that brings a better track of it is worth.
    pub picture_weight: f64,
}

impl Default for FusionCfg {
    fn default() -> Self {
        FusionCfg {
            mode: FusionMode::Measurements,
            track_cost: TRACK_COST,
            send_threshold: 0.2,
            track_period: 1,
            picture_weight: 0.3,
        }
    }
}

impl FusionCfg {
    pub fn is_default(&self) -> bool {
        *self == FusionCfg::default()
    }
}

/// `[tracker]`: how an agent manages its estimates.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct TrackerCfg {
    /// An estimate no fix or track has updated for this many steps in a row
    /// is deleted (unset: never); the target's next fix starts a new one.
    /// With unknown association, a confirmed track's.
    pub delete_after: Option<u64>,
    /// Unknown association only: how detections are assigned to tracks.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub association: Option<TrackerAssociation>,
    /// Unknown association only: the probability that a detection of a
    /// track falls inside its gate (χ² on the innovation, 2 degrees of
    /// freedom); default [`GATE_PROBABILITY`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gate_probability: Option<f64>,
    /// Unknown association only: how tracks are confirmed and deleted,
    /// by their score (default) or M of N.
    /// With "m-of-n", a tentative track is confirmed once `confirm-hits`
    /// of its first `confirm-steps` steps updated it, and deleted when they
    /// cannot; defaults [`CONFIRM_HITS`] of [`CONFIRM_STEPS`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub management: Option<Management>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub confirm_hits: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub confirm_steps: Option<u64>,
}

/// `tracker.association`: global nearest neighbour or joint probabilistic
/// data association.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrackerAssociation {
    #[default]
    Gnn,
    Jpda,
}

/// `tracker.management`: M-of-N counting, or the track score.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Management {
    MOfN,
    #[default]
    Score,
}

/// Default `tracker.gate-probability`.
pub const GATE_PROBABILITY: f64 = 0.999;
/// Default `tracker.confirm-hits` and `tracker.confirm-steps` (2 of 3).
pub const CONFIRM_HITS: u64 = 2;
pub const CONFIRM_STEPS: u64 = 3;

impl TrackerCfg {
    pub fn is_default(&self) -> bool {
        *self == TrackerCfg::default()
    }
    pub fn association(&self) -> TrackerAssociation {
        self.association.unwrap_or_default()
    }
    pub fn gate_probability(&self) -> f64 {
        self.gate_probability.unwrap_or(GATE_PROBABILITY)
    }
    /// (M, N) of the M-of-N confirmation.
    pub fn confirm(&self) -> (u64, u64) {
        (
            self.confirm_hits.unwrap_or(CONFIRM_HITS),
            self.confirm_steps.unwrap_or(CONFIRM_STEPS),
        )
    }
    /// Whether any key that applies to unknown association only is set.
    pub fn sets_association_keys(&self) -> bool {
        self.association.is_some()
            || self.gate_probability.is_some()
            || self.management.is_some()
            || self.confirm_hits.is_some()
            || self.confirm_steps.is_some()
    }
}

/// The default `track-cost`: a track's 232 bytes on the wire (its target
/// id, step, six means and 21 covariance entries) against the 912 of a
/// measurement message (msgs: `TRACK_BYTES`, `SHARE_BYTES`), rounded.
pub const TRACK_COST: f64 = 0.25;

/// The wire between the run's processes (`transport`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    /// iceoryx2 shared memory: every process on one host (default).
    #[default]
    Iceoryx2,
    /// zenoh over TCP: the processes may be on different hosts.
    Zenoh,
}

impl Transport {
    pub fn as_str(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Zenoh => "zenoh",
        }
    }
}

/// How the zenoh sessions of a run connect (`zenoh.mode`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ZenohMode {
    /// A full mesh of peers (default).
    #[default]
    Peer,
    /// Agents are clients of target-sim, which routes.
    Client,
}

/// The `[zenoh]` table as written.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct ZenohCfg {
    pub mode: ZenohMode,
    /// target-sim's endpoint, `tcp/<ip>:<port>`.
    pub target_sim: Option<String>,
    /// Agent i's endpoint at index i (peer mode; empty in client mode).
    pub agents: Vec<String>,
    /// `[zenoh.tls]`: TLS with a certificate per process, and access control.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tls: Option<TlsCfg>,
}

/// The `[zenoh.tls]` table as written.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct TlsCfg {
    /// The CA certificate (PEM) every process's certificate chains to.
    pub ca: Option<String>,
    /// Each process's certificate (PEM), `{name}` standing for its name.
    pub certificate: Option<String>,
    /// Each process's private key (PEM), `{name}` as in `certificate`.
    pub key: Option<String>,
}

impl ZenohCfg {
    /// Whether the table is absent (it is then left out of the resolved
    /// launch file).
    pub fn is_default(&self) -> bool {
        *self == ZenohCfg::default()
    }
}

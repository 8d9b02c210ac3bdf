//! One UAV's step logic: links from beacons, shares, fusion, planning,
//! motion, and its trace record.

use super::tracks::{TrackBook, fuse_track, predicted};
use super::view::{GlobalPlan, View};
use super::{Beacon, Done, Sense, Share, SharedFix, SharedTrack, WireSizes};
use crate::assign;
use crate::cluster;
use crate::config::{LinkRule, MAX_TARGETS, Mode, RolloutSafety, Safety};
use crate::control::{self, Field, UavState};
use crate::filter::{self, Gaussian};
use crate::fusion::{self, FusionMode};
use crate::linalg::{Cov, State, Vec2};
use crate::model::TransitionModel;
use crate::nbo::{PeerPlan, Problem, TargetBelief};
use crate::network::Fate;
use crate::planner::{self, LinkPolicy, Planner, Solution};
use crate::rng::{self, Stream};
use crate::set::AgentSet;
use crate::settings::Settings;
use crate::trace::{
    AgentRecord, AssignmentRecord, FusedRecord, PlannerRecord, Reason, Rejected, SafetyRecord,
    TargetRecord, TrackFusedRecord, TrackRecord,
};
use crate::tracker::{self, Detection, Tracker, TrackerRules};

/// What a share's content is checked against: the run's targets, and with
/// track fusion the states a track uses and the least position covariance
/// it can have ([`fusion::track_floor`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContentRules {
    pub targets: usize,
    /// Whether fixes carry target ids (`sensor.association = "known"`).
    pub labelled: bool,
    pub dims: usize,
    pub floor: f64,
}

impl ContentRules {
    pub fn of(settings: &Settings) -> Self {
        ContentRules {
            targets: settings.m(),
            labelled: settings.launch.sensor.association == crate::config::Association::Known,
            dims: settings.motion.state_dim_used(),
            floor: settings.fusion.floor,
        }
    }
}

/// Whether a share's content can be fused: known target ids, finite z and
/// R, R symmetric positive definite; each track of a known target, at most
/// one per target, finite, with a covariance a track may carry
/// ([`fusion::valid_covariance`]) no smaller than any fusion of real fixes
/// gives, and of an earlier step no older than [`fusion::MAX_TRACK_AGE`].
/// The transport checks this on arrival (so a flood of garbage never takes
/// room) and the step logic again.
pub fn check_content(s: &Share, rules: &ContentRules) -> Option<Reason> {
    for f in &s.fixes {
        match f.target {
            Some(_) if !rules.labelled => return Some(Reason::WrongLabel),
            None if rules.labelled => return Some(Reason::WrongLabel),
            Some(l) if l as usize >= rules.targets => return Some(Reason::UnknownTarget),
            _ => {}
        }
        match filter::validate_measurement(&f.z, &f.r) {
            Ok(()) => {}
            Err(filter::FilterError::NonFinite) => return Some(Reason::NonFinite),
            Err(_) => return Some(Reason::BadCovariance),
        }
    }
    let mut seen = 0u64; // target ids
    for t in &s.tracks {
        if t.target as usize >= rules.targets {
            return Some(Reason::UnknownTarget);
        }
        if seen >> t.target & 1 == 1 {
            return Some(Reason::Duplicate);
        }
        seen |= 1 << t.target;
        if !t.mean.iter().chain(t.cov.iter()).all(|v| v.is_finite()) {
            return Some(Reason::NonFinite);
        }
        if !fusion::valid_covariance(&t.cov, rules.dims) {
            return Some(Reason::BadCovariance);
        }
        if fusion::least_eigenvalue(&filter::position_cov(&t.cov)) < rules.floor {
            return Some(Reason::TooCertain);
        }
        if t.k >= s.k || s.k - t.k > fusion::MAX_TRACK_AGE {
            return Some(Reason::WrongStep);
        }
    }
    None
}

/// What the beacons of step k decided ([`Agent::begin`], [`super::Linked::links`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkState {
    /// Peers with an active link at k.
    pub active: AgentSet,
    /// Peers heard at k whose beacon for k was missing.
    pub lost: AgentSet,
    /// Peers beyond beacon range at k (`uav.r-beacon`): not heard, so not
    /// lost either ([`super::heard`]).
    pub unheard: AgentSet,
}

impl LinkState {
    /// The peers this UAV has no beacon of at k, lost or out of range:
    /// unavailable for links and left out of the assignment (the lost
    /// ones in the view as their failsafe flies them, the unheard ones not
    /// in it).
    fn absent(&self) -> AgentSet {
        self.lost | self.unheard
    }
}

/// What the link model (`crate::network`) decided for this step's shares
/// over the active links, both directions.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Impaired {
    /// Peers whose share to us is lost, or late.
    lost_in: AgentSet,
    late_in: AgentSet,
    /// Peers our share will not reach in time (lost or late): not handed
    /// to the transport, though paid for.
    undelivered_out: AgentSet,
}

/// One UAV: its filter, its planner, its battery and its motion.
pub struct Agent {
    id: usize,
    n: usize,
    settings: Settings,
    field: Field,
    f: Cov,
    q: Cov,
    me: UavState,
    /// Its own charge, and the rules it and its peers spend by.
    energy: f64,
    battery: Battery,
    /// What it knows of every peer.
    peers: PeerTable,
    /// Links requested for the current step.
    requests: AgentSet,
    /// Several targets: the target ids this UAV follows (announced in its
    /// beacon; 0 before its first assignment), the targets it holds for
    /// coverage, and each peer's announcement heard this step.
    following: u64,
    held: u64,
    /// The centroid (and its velocity) this UAV flies toward after its last
    /// step, announced in its beacon.
    flying: (Vec2, Vec2),
    /// The weight of each target in f̃track (eq. 13's 1/s_c of its chosen
    /// cluster; 0 when not followed). With one target, always 1.
    weights: Vec<f64>,
    assignment: Option<AssignmentRecord>,
    beliefs: Vec<Option<Gaussian>>,
    /// Per target, the steps in a row its estimate has gone without a fix
    /// or a track (`tracker.delete-after`).
    unupdated: Vec<u64>,
    plan: Option<GlobalPlan>,
    planner: Box<dyn Planner>,
    planner_rng: Stream,
    /// The run's seed: the link model's draws are keyed by it.
    seed: u64,
    /// The last step this agent processed (None before its first): the
    /// step of `beliefs` once it has fused.
    last_k: Option<u64>,
    /// Track fusion only (empty otherwise): the tracks sent to and heard
    /// from each peer.
    tracks: TrackBook,
    /// The step `beliefs` are of during a step (the last one processed
    /// before it), which the tracks sent carry.
    belief_k: Option<u64>,
    /// Unknown association only: its tracks, of which the confirmed ones
    /// with a slot are `beliefs`.
    tracker: Option<Tracker>,
    /// What the step in flight has gathered.
    step: StepScratch,
}

/// What an agent knows of its peers (its own entries unused): each one's
/// state, battery and picture at its last beacon ([`Beacon::picture`]),
/// and the assignment and plan it announced there (`None` once it falls
/// silent, or before it chose).
struct PeerTable {
    state: Vec<UavState>,
    energy: Vec<f64>,
    picture: Vec<[f64; MAX_TARGETS]>,
    picture_at: Vec<[Vec2; MAX_TARGETS]>,
    following: Vec<Option<assign::Announced>>,
    plans: Vec<Option<Announcement>>,
}

/// The battery's rules, which every UAV applies alike to its own charge
/// and to each peer's (from its beacon), so both ends of a link agree:
/// what a message costs, and what must stay in reserve at step k. The
/// centralized benchmark ignores energy.
#[derive(Clone, Copy, Debug)]
struct Battery {
    /// `uav.battery`, E0.
    capacity: f64,
    /// `uav.pacing`, ρ.
    pacing: f64,
    steps: u64,
    link_cost: f64,
    link_cost_per_m: Option<f64>,
    ignored: bool,
}

impl Battery {
    fn of(settings: &Settings) -> Self {
        let l = &settings.launch;
        Battery {
            capacity: l.uav.battery,
            pacing: l.uav.pacing,
            steps: l.steps,
            link_cost: l.planner.link_cost,
            link_cost_per_m: l.planner.link_cost_per_m,
            ignored: l.mode == Mode::Centralized,
        }
    }

    /// linkcost(i, j) per message from `from` to `to`: the constant, or
    /// φ·distance (eq. 14) at this step's positions.
    fn link_cost(&self, from: Vec2, to: Vec2) -> f64 {
        match self.link_cost_per_m {
            None => self.link_cost,
            Some(phi) => phi * (to - from).norm(),
        }
    }

    /// The cheapest message a UAV could send: what it must be able to pay
    /// to request links at all (with φ·distance, any battery left).
    fn least_cost(&self) -> f64 {
        match self.link_cost_per_m {
            None => self.link_cost,
            Some(_) => f64::MIN_POSITIVE,
        }
    }

    /// ρ·E0·(K − k)/K: the battery a UAV keeps at step k (0 without
    /// pacing).
    fn reserve(&self, k: u64) -> f64 {
        if self.pacing == 0.0 {
            return 0.0;
        }
        let left = self.steps.saturating_sub(k) as f64 / self.steps as f64;
        self.pacing * self.capacity * left
    }

    /// Whether a battery holding `energy` can pay a message costing `cost`
    /// at step k, keeping the reserve.
    fn affords(&self, k: u64, energy: f64, cost: f64) -> bool {
        self.ignored || energy - self.reserve(k) >= cost
    }

    /// Whether a battery holding `energy` can take part in a link at all.
    fn can_pay(&self, k: u64, energy: f64) -> bool {
        self.affords(k, energy, self.least_cost())
    }
}

/// What one step gathers from its begin to its conclusion; each begin
/// starts a fresh one.
struct StepScratch {
    k: u64,
    links: LinkState,
    impaired: Impaired,
    /// Our measurement message of the step.
    own: Sense,
    priors: Vec<Option<Gaussian>>,
    fused: Vec<FusedRecord>,
    tracks_fused: Vec<TrackFusedRecord>,
    tracks_out: u64,
    tracks_in: u64,
    rejected: Rejected,
    received: u64,
    /// Peers that owed a share this step and sent none.
    missed: AgentSet,
    sent: u64,
    repairs: u64,
    /// Targets whose estimate this step deleted.
    deleted: Vec<u32>,
    /// This step's planning problem and the planner's answer to it (kept
    /// so that flying the plan does not rebuild either), numbered as
    /// `view`.
    solution: Option<(Problem, Solution)>,
    view: View,
}

impl StepScratch {
    /// Step k of a swarm of n with m targets, nothing gathered yet.
    fn new(k: u64, own: Sense, n: usize, m: usize) -> Self {
        StepScratch {
            k,
            links: LinkState {
                active: AgentSet::EMPTY,
                lost: AgentSet::EMPTY,
                unheard: AgentSet::EMPTY,
            },
            impaired: Impaired::default(),
            own,
            priors: vec![None; m],
            fused: Vec::new(),
            tracks_fused: Vec::new(),
            tracks_out: 0,
            tracks_in: 0,
            rejected: Rejected::default(),
            received: 0,
            missed: AgentSet::EMPTY,
            sent: 0,
            repairs: 0,
            deleted: Vec::new(),
            solution: None,
            view: View::without(n, AgentSet::EMPTY),
        }
    }
}

/// A target's first estimate, from its first fix: position from it, R as
/// its uncertainty; velocity (and with `ca` acceleration) from the
/// configured priors.
fn initial(
    z: Vec2,
    r: &crate::linalg::Mat2,
    fcfg: &crate::config::FilterCfg,
    ca: bool,
) -> Gaussian {
    let mut mean = State::zeros();
    mean[0] = z[0];
    mean[1] = z[1];
    let mut cov = Cov::zeros();
    cov.fixed_view_mut::<2, 2>(0, 0).copy_from(r);
    let sv = fcfg.init_velocity_sd.powi(2);
    let acc = if ca {
        fcfg.init_acceleration_sd.powi(2)
    } else {
        0.0
    };
    for (i, v) in [(2, sv), (3, sv), (4, acc), (5, acc)] {
        cov[(i, i)] = v;
    }
    Gaussian { mean, cov }
}

/// The tracker of an agent with unknown association: the launch file's
/// `[tracker]`, the clutter density from `[sensor]`, a slot per target.
fn tracker_rules(settings: &Settings) -> TrackerRules {
    let (t, s) = (&settings.launch.tracker, &settings.launch.sensor);
    let density = match s.clutter_radius.or(s.max_range) {
        Some(r) if s.clutter_per_scan > 0.0 => s.clutter_per_scan / (std::f64::consts::PI * r * r),
        _ => 0.0,
    };
    TrackerRules {
        association: t.association(),
        management: t.management.unwrap_or_default(),
        gate: tracker::gate_threshold(t.gate_probability()),
        gate_probability: t.gate_probability(),
        confirm: t.confirm(),
        delete_after: t
            .delete_after
            .expect("validated: unknown association has delete-after"),
        clutter_density: density,
        slots: settings.m(),
    }
}

/// A set of targets or clusters (bit l) as a trace writes it.
fn bits(mask: u64) -> Vec<u32> {
    (0..64).filter(|j| mask >> j & 1 == 1).collect()
}

/// A set of UAVs as a trace writes it.
fn ids(set: AgentSet) -> Vec<u32> {
    set.iter().map(|j| j as u32).collect()
}

/// A peer's plan as its beacon announced it, its requests by id (the
/// problem's [`PeerPlan`] numbers them as the view).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Announcement {
    centroid: Vec2,
    velocity: Vec2,
    requests: AgentSet,
}

fn mat_vec(m: &Cov) -> Vec<f64> {
    // Row-major, as documented in traces.md (nalgebra stores column-major).
    let mut v = Vec::with_capacity(36);
    for r in 0..6 {
        for c in 0..6 {
            v.push(m[(r, c)]);
        }
    }
    v
}

/// The potential field a UAV flies (and plans its roll-outs) by. The
/// centralized benchmark's fixes reach every UAV over an ideal channel, not
/// over radio links that want the pair close: its links exert no pull
/// (`k_link` = 0). With the pull, every UAV was drawn toward all the others,
/// and a swarm that splits over several targets was held together: in
/// `multi-5uav-3tgt` seed 1 the one UAV assigned to target 0 ended 2.0 km
/// from it (docs/model.md, "Modes"). With track fusion and several
/// targets no link pulls either: a link is worth the fixes and tracks it
/// carries, within `uav.r-comm` wherever the pair is, and a follower flies
/// to its cluster, not toward the peers it shares with (docs/model.md,
/// "Track fusion").
fn motion_field(l: &crate::config::Launch) -> Field {
    let mut f = Field::new(&l.controller, &l.uav);
    let tracks = l.fusion.mode == FusionMode::Tracks && l.targets.len() > 1;
    if l.mode == Mode::Centralized || tracks {
        f.k_link = 0.0;
    }
    f
}

/// The field the planner's roll-outs fly: the one flown, or without the
/// safety layer (`planner.rollout-safety = "off"`).
fn predicted_field(flown: Field, rollout: RolloutSafety) -> Field {
    match rollout {
        RolloutSafety::AsFlown => flown,
        RolloutSafety::Off => Field {
            safety: Safety::Off,
            ..flown
        },
    }
}

impl Agent {
    pub fn new(settings: &Settings, id: usize, seed: u64) -> Self {
        let n = settings.n();
        let l = &settings.launch;
        let starts: Vec<UavState> = (0..n)
            .map(|j| {
                let (position, velocity) = settings.uav_start(j);
                UavState { position, velocity }
            })
            .collect();
        let p = &l.planner;
        Agent {
            id,
            n,
            settings: settings.clone(),
            field: motion_field(l),
            f: settings.motion.transition(l.dt),
            q: settings.motion.process_noise(l.dt),
            me: starts[id],
            energy: l.uav.battery,
            battery: Battery::of(settings),
            peers: PeerTable {
                state: starts,
                energy: vec![l.uav.battery; n],
                picture: vec![[0.0; MAX_TARGETS]; n],
                picture_at: vec![[Vec2::zeros(); MAX_TARGETS]; n],
                following: vec![None; n],
                plans: vec![None; n],
            },
            // With track fusion a UAV knows nothing at its start and asks
            // every peer for what it has: its first step's requests are all
            // of them (the paper's exchange starts with none).
            requests: match settings.fusion.mode {
                FusionMode::Tracks => AgentSet::first(n).without(id),
                FusionMode::Measurements => AgentSet::EMPTY,
            },
            following: 0,
            held: 0,
            flying: (settings.uav_start(id).0, Vec2::zeros()),
            weights: vec![1.0; settings.m()],
            assignment: None,
            beliefs: vec![None; settings.m()],
            unupdated: vec![0; settings.m()],
            plan: None,
            planner: planner::from_config(p),
            planner_rng: rng::stream(seed, "planner", id as u64),
            seed,
            last_k: None,
            tracks: TrackBook::new(settings.fusion.mode, n, settings.m()),
            belief_k: None,
            tracker: (l.sensor.association == crate::config::Association::Unknown)
                .then(|| Tracker::new(tracker_rules(settings))),
            step: StepScratch::new(
                0,
                Sense {
                    k: 0,
                    fixes: Vec::new(),
                    heard: AgentSet::EMPTY,
                },
                n,
                settings.m(),
            ),
        }
    }

    pub fn id(&self) -> usize {
        self.id
    }

    pub fn state(&self) -> UavState {
        self.me
    }

    /// Back in the run after a gap (a restarted process, or a frozen one
    /// resumed): it resumes from the state target-sim has of its UAV, which
    /// flew its failsafe meanwhile (in its first measurement message after
    /// the gap), and drops the plan and requests made for a step long
    /// past. A restarted process's filter is empty and re-initializes from
    /// fresh measurements; a resumed one's predicts across the gap.
    pub fn rejoin_at(&mut self, state: UavState) {
        self.me = state;
        self.requests = AgentSet::EMPTY;
        self.plan = None;
    }

    fn mode(&self) -> Mode {
        self.settings.launch.mode
    }

    /// linkcost(i, j) per message to a peer at `peer`, from here.
    fn link_cost(&self, peer: Vec2) -> f64 {
        self.battery.link_cost(self.me.position, peer)
    }

    fn all_peers(&self) -> AgentSet {
        AgentSet::first(self.n).without(self.id)
    }

    /// Step 1: the beacon of step k.
    pub fn beacon(&self, k: u64) -> Beacon {
        let requests = match self.mode() {
            Mode::Centralized => self.all_peers(),
            Mode::NoComm => AgentSet::EMPTY,
            Mode::Colro if !self.battery.can_pay(k, self.energy) => AgentSet::EMPTY,
            Mode::Colro => self.requests,
        };
        Beacon {
            sender: self.id as u32,
            k,
            position: self.me.position,
            velocity: self.me.velocity,
            energy_left: self.energy,
            requests,
            targets: self.following,
            held: self.held,
            centroid: self.flying.0,
            centroid_velocity: self.flying.1,
            picture: self.picture(),
            picture_at: self.picture_at(k),
        }
    }

    /// Our picture as a beacon announces it: per target, the position
    /// trace of our estimate (0: none).
    /// Each estimate's position predicted to step k (by the mean alone;
    /// 0 for none): what the beacon of k announces it at.
    fn picture_at(&self, k: u64) -> [Vec2; MAX_TARGETS] {
        let ahead = self.last_k.map_or(0, |last| k.saturating_sub(last));
        core::array::from_fn(|l| {
            self.beliefs
                .get(l)
                .copied()
                .flatten()
                .map_or(Vec2::zeros(), |g| {
                    let mut x = g.mean;
                    for _ in 0..ahead {
                        x = self.f * x;
                    }
                    Vec2::new(x[0], x[1])
                })
        })
    }

    fn picture(&self) -> [f64; MAX_TARGETS] {
        let mut out = [0.0; MAX_TARGETS];
        for (o, b) in out.iter_mut().zip(&self.beliefs) {
            if let Some(g) = b {
                *o = filter::position_trace(&g.cov);
            }
        }
        out
    }

    /// Step 2: the active links at k from the beacons received for k
    /// (`beacons[j]` is j's beacon, `None` if it did not arrive; our own slot
    /// is ignored, and so is the beacon of a peer `own.heard` leaves out,
    /// which a transport may deliver all the same). Also the start of step
    /// k: per-step counters reset and the filter predicted to k here.
    pub(super) fn links(&mut self, k: u64, own: Sense, beacons: &[Option<Beacon>]) -> LinkState {
        let heard = own.heard;
        self.step = StepScratch::new(k, own, self.n, self.settings.m());
        // Normally one step; more after a gap (a frozen or restarted agent
        // catching up): the filter predicts across every missed step.
        let gap = match self.last_k {
            Some(last) if k > last => k - last,
            _ => 1,
        };
        self.belief_k = self.last_k;
        self.last_k = Some(k);
        for l in 0..self.beliefs.len() {
            self.step.priors[l] = self.beliefs[l].map(|mut g| {
                for _ in 0..gap {
                    g = filter::predict(&g, &self.f, &self.q);
                }
                g
            });
        }
        if let Some(tr) = self.tracker.as_mut() {
            for t in tr.tracks.iter_mut() {
                for _ in 0..gap {
                    t.g = filter::predict(&t.g, &self.f, &self.q);
                }
            }
        }
        let mine = self.beacon(k);
        let dt = self.settings.launch.dt;
        let (mut active, mut lost, mut unheard) =
            (AgentSet::EMPTY, AgentSet::EMPTY, AgentSet::EMPTY);
        for j in 0..self.n {
            if j == self.id {
                continue;
            }
            let in_reach = heard.contains(j);
            let Some(b) = beacons.get(j).copied().flatten().filter(|_| in_reach) else {
                if in_reach {
                    lost.insert(j);
                    // A lost peer's autopilot holds it, braking to rest
                    // from its last beacon's state, as target-sim flies a
                    // lost agent's UAV (`control::halt`; docs/model.md,
                    // "Collision freedom"). Dead reckoning at its last
                    // velocity flew the picture away from the UAV.
                    let a_max = self.settings.launch.uav.a_max;
                    self.peers.state[j] = control::halt(a_max, self.peers.state[j], dt);
                } else {
                    // Out of beacon range: not in the view, so its picture
                    // waits unchanged for its next beacon.
                    unheard.insert(j);
                }
                self.peers.following[j] = None;
                self.peers.plans[j] = None;
                continue;
            };
            self.peers.state[j] = UavState {
                position: b.position,
                velocity: b.velocity,
            };
            self.peers.energy[j] = b.energy_left;
            self.peers.picture[j] = b.picture;
            self.peers.picture_at[j] = b.picture_at;
            // 0: nothing chosen yet, which covers nothing.
            self.peers.following[j] = (b.targets != 0).then_some(assign::Announced {
                targets: b.targets,
                held: b.held,
            });
            // A peer that has chosen its cluster has a plan to predict it by.
            self.peers.plans[j] = (b.targets != 0).then_some(Announcement {
                centroid: b.centroid,
                velocity: b.centroid_velocity,
                requests: b.requests,
            });
            let (mine_req, theirs) = (mine.requests.contains(j), b.requests.contains(self.id));
            let requested = match self.mode() {
                Mode::Centralized => true,
                Mode::NoComm => false,
                Mode::Colro => match self.settings.launch.planner.link_rule {
                    LinkRule::Both => mine_req && theirs,
                    LinkRule::Either => mine_req || theirs,
                },
            };
            let in_range = self.mode() == Mode::Centralized
                || (b.position - self.me.position).norm() <= self.settings.launch.uav.r_comm;
            let cost = self.link_cost(b.position);
            if requested
                && in_range
                && self.battery.affords(k, self.energy, cost)
                && self.battery.affords(k, b.energy_left, cost)
            {
                active.insert(j);
            }
        }
        self.step.links = LinkState {
            active,
            lost,
            unheard,
        };
        let state = &self.peers.state;
        let me = (self.id, self.me.position);
        self.step.view = View::nearest(self.n, self.id, unheard, |j| {
            if j == me.0 { me.1 } else { state[j].position }
        });
        self.step.impaired = self.impair(k, active);
        self.step.links
    }

    /// Both ends of a link draw its shares' fates from the same key (seed,
    /// k, sender, receiver), so a sender skips what will not arrive and a
    /// receiver waits for none of it, whatever the transport.
    fn impair(&self, k: u64, active: AgentSet) -> Impaired {
        let net = &self.settings.network;
        let mut out = Impaired::default();
        for j in active {
            match net.fate(self.seed, k, j, self.id) {
                Fate::Delivered => {}
                Fate::Lost => out.lost_in.insert(j),
                Fate::Late => out.late_in.insert(j),
            }
            if net.fate(self.seed, k, self.id, j) != Fate::Delivered {
                out.undelivered_out.insert(j);
            }
        }
        out
    }

    /// R of one of our own fixes. The agent never knows the true target
    /// position, so R(s, x) of eq. 1 is evaluated from its own prediction:
    /// by default its expectation over the predicted position, `E[R(s, p)]`,
    /// `p ~ N(p̂, P_pos)`, or with `sensor.fusion-r = "mean"` R at the
    /// predicted mean (sensor.rs says why the expectation; filter.rs's
    /// close-sensor NEES test measures it). Only before the filter has a
    /// prior is R evaluated at the fix itself. At the fix would be biased
    /// later on: a fix that falls short of the target gets a smaller R and
    /// too much weight — measured in filter.rs's NEES test, where it leaves
    /// the 95 % band. The share carries this R, so a receiver fuses what the
    /// sender's sensor reported.
    fn own_fixes(&self) -> Vec<SharedFix> {
        let s = self.me.position;
        let sensor = &self.settings.sensor;
        if let Some(tr) = &self.tracker {
            return self.own_detections(tr).into_iter().map(|d| d.0).collect();
        }
        self.step
            .own
            .fixes
            .iter()
            .map(|f| {
                let prior = f
                    .target
                    .and_then(|l| self.step.priors.get(l as usize).copied().flatten());
                let r = match prior {
                    Some(g) => sensor.fusion_covariance(
                        s,
                        Vec2::new(g.mean[0], g.mean[1]),
                        &filter::position_cov(&g.cov),
                    ),
                    None => sensor.covariance(s, f.z),
                };
                SharedFix {
                    target: f.target,
                    z: f.z,
                    r,
                }
            })
            .collect()
    }

    /// Unknown association: our detections with their R. Which track a
    /// detection is of is not known, so R is evaluated as for a labelled
    /// fix from the prediction of the track global nearest neighbour gives
    /// it among every track (each pair gated with the R it would have), and
    /// at the detection when none (docs/model.md, "Association"). The share
    /// carries this R and the agent fuses with it.
    fn own_detections(&self, tr: &Tracker) -> Vec<(SharedFix, bool)> {
        let s = self.me.position;
        let sensor = &self.settings.sensor;
        let own = &self.step.own.fixes;
        // R of each detection were it of each track: as a labelled fix's,
        // from the track's prediction.
        let rs: Vec<crate::linalg::Mat2> = tr
            .tracks
            .iter()
            .map(|t| {
                sensor.fusion_covariance(
                    s,
                    Vec2::new(t.g.mean[0], t.g.mean[1]),
                    &filter::position_cov(&t.g.cov),
                )
            })
            .collect();
        let cost: Vec<Vec<Option<f64>>> = tr
            .tracks
            .iter()
            .zip(&rs)
            .map(|(t, r)| {
                own.iter()
                    .map(|f| {
                        let (nu, sc) = tracker::innovation(&t.g, &f.z, r);
                        tracker::distance(&nu, &sc)
                            .map(|(d2, _)| d2)
                            .filter(|d2| *d2 <= tr.rules.gate)
                    })
                    .collect()
            })
            .collect();
        let mut of: Vec<Option<usize>> = vec![None; own.len()];
        for (t, j) in tracker::gnn(&cost, own.len(), tr.rules.gate)
            .into_iter()
            .enumerate()
        {
            if let Some(j) = j {
                of[j] = Some(t);
            }
        }
        own.iter()
            .zip(of)
            .map(|(f, t)| {
                // A label here is forged (target-sim sends none): kept, so
                // that fuse rejects it and no share carries it.
                let fix = SharedFix {
                    target: f.target,
                    z: f.z,
                    r: t.map_or_else(|| sensor.covariance(s, f.z), |t| rs[t]),
                };
                let confirmed =
                    t.is_some_and(|t| tr.tracks[t].status == tracker::Status::Confirmed);
                (fix, confirmed)
            })
            .collect()
    }

    /// The fixes a share carries: every own fix; with unknown association
    /// the detections its nearest neighbour gives to a confirmed track of
    /// ours (docs/model.md, "Association": a peer's clutter is not
    /// multiplied by every receiver, and a target another UAV sees is
    /// shared once that UAV has confirmed it).
    fn shared_fixes(&self) -> Vec<SharedFix> {
        match &self.tracker {
            None => self.own_fixes(),
            Some(tr) => self
                .own_detections(tr)
                .into_iter()
                .filter(|d| d.1 && d.0.target.is_none())
                .map(|d| d.0)
                .collect(),
        }
    }

    /// Unknown association, step 4: associate our scan, then each accepted
    /// share's in sender order, with the tracker, as labelled fixes are
    /// fused (own first, then the senders'); then manage the tracks and lay
    /// the confirmed ones with a slot out as the picture.
    fn fuse_unlabelled(&mut self, own: &Share, accepted: &[&Share]) {
        let mut tr = self
            .tracker
            .take()
            .expect("unknown association has a tracker");
        let fcfg = self.settings.launch.filter.clone();
        let ca = self.settings.motion.state_dim_used() == 6;
        let start = |d: &Detection| initial(d.z, &d.r, &fcfg, ca);
        // Peers' tracks first, in sender order, each predicted to k, as
        // with labelled fixes.
        self.step.tracks_in = accepted.iter().map(|s| s.tracks.len() as u64).sum();
        let dims = self.settings.motion.state_dim_used();
        for s in accepted.iter().filter(|s| !s.tracks.is_empty()) {
            let theirs: Vec<Gaussian> = s
                .tracks
                .iter()
                .map(|t| predicted(t, self.step.k, &self.f, &self.q))
                .collect();
            for (t, taken) in s.tracks.iter().zip(tr.take(&theirs, dims)) {
                let (id, omega) = match taken {
                    tracker::Taken::Fused(id, omega) => (id, omega),
                    tracker::Taken::Started(id) => (id, 0.0),
                };
                let slot = tr.tracks.iter().find(|x| x.id == id).and_then(|x| x.slot);
                if let Some(l) = slot {
                    self.tracks.heard_as(s.sender as usize, l, t);
                }
                self.step.tracks_fused.push(TrackFusedRecord {
                    sender: s.sender,
                    target: id,
                    k: t.k,
                    omega,
                });
            }
        }
        for s in std::iter::once(own).chain(accepted.iter().copied()) {
            let at = if s.sender as usize == self.id {
                self.me.position
            } else {
                self.peers.state[s.sender as usize].position
            };
            let sensor = &self.settings.sensor;
            let pd = |p: Vec2| sensor.detection_probability(at, p);
            let dets: Vec<Detection> = s
                .fixes
                .iter()
                .map(|f| Detection {
                    sender: s.sender,
                    z: f.z,
                    r: f.r,
                })
                .collect();
            let mine = s.sender as usize == self.id;
            for (d, fate) in dets.iter().zip(tr.scan(&dets, mine, &pd, &start)) {
                let (target, clutter) = match fate {
                    tracker::Fate::Updated(id) | tracker::Fate::Started(id) => (id, false),
                    tracker::Fate::Clutter(id) => (id, true),
                };
                self.step.fused.push(FusedRecord {
                    sender: d.sender,
                    target,
                    z: d.z.into(),
                    r: [d.r[(0, 0)], d.r[(0, 1)], d.r[(1, 0)], d.r[(1, 1)]],
                    clutter,
                });
            }
        }
        for t in tr.tracks.iter_mut() {
            if filter::repair_spd(&mut t.g.cov) {
                self.step.repairs += 1;
            }
        }
        self.step.deleted = tr.conclude().iter().map(|t| t.id).collect();
        self.beliefs.iter_mut().for_each(|b| *b = None);
        for t in &tr.tracks {
            if let Some(l) = t.slot {
                self.beliefs[l] = Some(t.g);
            }
        }
        self.tracker = Some(tr);
    }

    /// Step 3: the share to send to each active peer, with the peer it
    /// goes to; pays for each message. The fixes are the same in each;
    /// with track fusion each also carries the tracks that peer's picture
    /// lacks (`Agent::tracks_for`). The peers returned are those the link
    /// model lets it reach in time; a lost or late message is paid for all
    /// the same (it was transmitted) but not handed to the transport.
    pub(super) fn outgoing(&mut self) -> Vec<(usize, Share)> {
        let fixes = self.shared_fixes();
        let to: Vec<usize> = (0..self.n)
            .filter(|&j| self.step.links.active.contains(j))
            .collect();
        self.step.sent = to.len() as u64;
        let spent: f64 = match self.settings.launch.planner.link_cost_per_m {
            None => self.link_cost(self.me.position) * to.len() as f64,
            Some(_) => to
                .iter()
                .map(|&j| self.link_cost(self.peers.state[j].position))
                .sum(),
        };
        let tracks: Vec<Vec<SharedTrack>> = to.iter().map(|&j| self.tracks_for(j)).collect();
        // Each track adds `track-cost` of its message's price.
        let per_track: f64 = to
            .iter()
            .zip(&tracks)
            .map(|(&j, t)| self.link_cost(self.peers.state[j].position) * t.len() as f64)
            .sum();
        self.energy -= spent + self.settings.fusion.track_cost * per_track;
        if self.mode() != Mode::Centralized {
            self.energy = self.energy.max(0.0);
        }
        self.step.tracks_out = tracks.iter().map(|t| t.len() as u64).sum();
        let undelivered = self.step.impaired.undelivered_out;
        let mut out = Vec::with_capacity(to.len());
        for (j, tracks) in to.into_iter().zip(tracks) {
            if undelivered.contains(j) {
                continue;
            }
            self.tracks.sent(j, self.step.k, &tracks);
            out.push((
                j,
                Share {
                    sender: self.id as u32,
                    k: self.step.k,
                    fixes: fixes.clone(),
                    tracks,
                },
            ));
        }
        out
    }

    /// Track fusion: the tracks peer j gets at this step
    /// ([`TrackBook::for_peer`]).
    fn tracks_for(&self, j: usize) -> Vec<SharedTrack> {
        let Some(bk) = self.belief_k else {
            return Vec::new();
        };
        let announced = match &self.tracker {
            None => self.peers.picture[j].to_vec(),
            Some(tr) => self.in_our_slots(j, tr.rules.gate, &self.peers.picture[j]),
        };
        self.tracks.for_peer(
            j,
            self.step.k,
            bk,
            &self.beliefs,
            &announced,
            &self.settings.fusion,
            &self.f,
            &self.q,
        )
    }

    /// Unknown association: peer j's per-slot `values` laid out in our
    /// slots, by where its beacon's estimates are ([`tracker::slot_map`]);
    /// 0 where none of its slots maps to ours.
    fn in_our_slots(&self, j: usize, gate: f64, values: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.beliefs.len()];
        for (s, l) in self.slots_of(j, gate).into_iter().enumerate() {
            if let Some(l) = l {
                out[l] = values[s];
            }
        }
        out
    }

    /// Unknown association: which of our slots each of peer j's is of, by
    /// its beacon ([`tracker::slot_map`]).
    fn slots_of(&self, j: usize, gate: f64) -> Vec<Option<usize>> {
        let theirs: Vec<(Vec2, f64)> = (0..self.settings.m())
            .map(|s| (self.peers.picture_at[j][s], self.peers.picture[j][s]))
            .collect();
        tracker::slot_map(&self.beliefs, &theirs, gate)
    }

    /// Peers that owe us a measurement at this step: the active links whose
    /// share the link model delivers in time.
    pub(super) fn expected(&self) -> AgentSet {
        self.step.links.active - (self.step.impaired.lost_in | self.step.impaired.late_in)
    }

    /// Check one received share; `None` if it is acceptable.
    fn check(&self, s: &Share, seen: AgentSet) -> Option<Reason> {
        let j = s.sender as usize;
        if s.k != self.step.k {
            return Some(Reason::WrongStep);
        }
        if j >= self.n || j == self.id || !self.expected().contains(j) {
            return Some(Reason::UnexpectedSender);
        }
        if seen.contains(j) {
            return Some(Reason::Duplicate);
        }
        if let Some(r) = check_content(s, &ContentRules::of(&self.settings)) {
            return Some(r);
        }
        // A relay loop: the very track we last sent j, back from it.
        if s.tracks.iter().any(|t| self.tracks.is_echo(j, t)) {
            return Some(Reason::Echo);
        }
        None
    }

    /// Count a message that the transport itself rejected (e.g. malformed).
    pub(super) fn reject(&mut self, reason: Reason) {
        self.step.rejected.add(reason);
    }

    /// Step 4: fuse (onto the prior predicted in `links`) our own fixes and every valid share,
    /// in sender order. Invalid shares are counted, never fused.
    pub(super) fn fuse(&mut self, shares: &[Share]) {
        let mut accepted: Vec<&Share> = Vec::new();
        let mut seen = AgentSet::EMPTY;
        for s in shares {
            match self.check(s, seen) {
                None => {
                    seen.insert(s.sender as usize);
                    accepted.push(s);
                }
                Some(r) => self.step.rejected.add(r),
            }
        }
        accepted.sort_by_key(|s| s.sender);
        self.step.received = accepted.len() as u64;
        self.step.missed = self.expected() - seen;
        // Our own fixes come from target-sim, checked on arrival; a fix
        // that still cannot be fused (not finite, an unknown target) is
        // counted and left out, never fused.
        let mut fixes = self.own_fixes();
        let m = self.settings.m();
        let labelled = self.tracker.is_none();
        fixes.retain(|f| {
            let reason = if f.target.is_some() != labelled {
                Some(Reason::WrongLabel)
            } else if f.target.is_some_and(|l| l as usize >= m) {
                Some(Reason::UnknownTarget)
            } else {
                match filter::validate_measurement(&f.z, &f.r) {
                    Ok(()) => None,
                    Err(filter::FilterError::NonFinite) => Some(Reason::NonFinite),
                    Err(_) => Some(Reason::BadCovariance),
                }
            };
            if let Some(r) = reason {
                self.step.rejected.add(r);
            }
            reason.is_none()
        });
        let own = Share {
            sender: self.id as u32,
            k: self.step.k,
            fixes,
            tracks: Vec::new(),
        };
        if self.tracker.is_some() {
            self.fuse_unlabelled(&own, &accepted);
            return;
        }
        let fcfg = self.settings.launch.filter.clone();
        let dims = self.settings.motion.state_dim_used();
        self.step.tracks_in = accepted.iter().map(|s| s.tracks.len() as u64).sum();
        for l in 0..self.beliefs.len() {
            let mut g = self.step.priors[l];
            let fused_before = (self.step.fused.len(), self.step.tracks_fused.len());
            // Peers' tracks first, in sender order, each predicted to k:
            // they are of earlier steps, and this step's fixes are
            // independent of both them and the prior.
            for s in &accepted {
                for t in s.tracks.iter().filter(|t| t.target as usize == l) {
                    let (fused, omega) = fuse_track(g, t, self.step.k, &self.f, &self.q, dims);
                    g = Some(fused);
                    self.tracks.heard(s.sender as usize, t);
                    self.step.tracks_fused.push(TrackFusedRecord {
                        sender: s.sender,
                        target: t.target,
                        k: t.k,
                        omega,
                    });
                }
            }
            for s in std::iter::once(&own).chain(accepted.iter().copied()) {
                for fx in s.fixes.iter().filter(|f| f.target == Some(l as u32)) {
                    g = Some(match g {
                        None => initial(fx.z, &fx.r, &fcfg, dims == 6),
                        Some(prev) => filter::update(&prev, &fx.z, &fx.r)
                            .expect("validated measurement fuses"),
                    });
                    self.step.fused.push(FusedRecord {
                        sender: s.sender,
                        target: l as u32,
                        z: fx.z.into(),
                        r: [fx.r[(0, 0)], fx.r[(0, 1)], fx.r[(1, 0)], fx.r[(1, 1)]],
                        clutter: false,
                    });
                }
            }
            if let Some(g) = g.as_mut()
                && filter::repair_spd(&mut g.cov)
            {
                self.step.repairs += 1;
            }
            let updated = fused_before != (self.step.fused.len(), self.step.tracks_fused.len());
            if self.stale(l, g.is_some(), updated) {
                g = None;
                self.step.deleted.push(l as u32);
            }
            self.beliefs[l] = g;
        }
    }

    /// Whether target l's estimate (`held`: there is one) has now gone
    /// `tracker.delete-after` steps without a fix or a track (this step's
    /// `updated` or not), counting the steps in a row without.
    fn stale(&mut self, l: usize, held: bool, updated: bool) -> bool {
        let quiet = &mut self.unupdated[l];
        *quiet = if held && !updated { *quiet + 1 } else { 0 };
        match self.settings.launch.tracker.delete_after {
            Some(d) if *quiet >= d => {
                *quiet = 0;
                true
            }
            _ => false,
        }
    }

    /// The states of the view's members, ours current.
    fn view_swarm(&self) -> Vec<UavState> {
        self.step
            .view
            .ids
            .iter()
            .map(|&j| {
                if j == self.id {
                    self.me
                } else {
                    self.peers.state[j]
                }
            })
            .collect()
    }

    /// The planning problem at this step, from our own estimate, over the
    /// view (its ids are the view's indices).
    pub(super) fn problem(&self) -> Option<Problem> {
        let l = &self.settings.launch;
        let tracks = self.settings.fusion.mode == FusionMode::Tracks;
        // With track fusion every target known counts in f̃track, those
        // outside the chosen clusters with the picture's weight; only the
        // chosen ones steer the centroid (eq. 13).
        let picture = if tracks && self.settings.m() > 1 {
            self.settings.fusion.picture_weight
        } else {
            0.0
        };
        let (mut ids, mut beliefs) = (Vec::new(), Vec::new());
        for (id, (g, &steer)) in self.beliefs.iter().zip(&self.weights).enumerate() {
            let weight = if steer > 0.0 { steer } else { picture };
            if let (Some(g), true) = (g, weight > 0.0) {
                ids.push(id);
                beliefs.push(TargetBelief {
                    mean: g.mean,
                    cov: g.cov,
                    weight,
                    steer,
                    fixes: steer > 0.0,
                });
            }
        }
        if beliefs.is_empty() {
            return None;
        }
        let swarm = self.view_swarm();
        let mut available = AgentSet::EMPTY;
        if self.battery.can_pay(self.step.k, self.energy) {
            for j in 0..self.n {
                if j != self.id
                    && !self.step.links.absent().contains(j)
                    && self.battery.can_pay(self.step.k, self.peers.energy[j])
                {
                    available.insert(j);
                }
            }
        }
        let (p, r_comm) = match l.mode {
            Mode::Colro => (l.planner.p, l.uav.r_comm),
            // The baselines plan motion for tracking alone.
            Mode::Centralized => (1.0, f64::INFINITY),
            Mode::NoComm => (1.0, l.uav.r_comm),
        };
        let view = &self.step.view;
        Some(Problem {
            me: view.index(self.id),
            swarm,
            beliefs,
            f: self.f,
            q: self.q,
            sensor: self.settings.sensor,
            field: predicted_field(self.field, l.planner.rollout_safety),
            dt: l.dt,
            horizon: l.planner.horizon,
            p,
            link_cost: l.planner.link_cost,
            link_cost_per_m: l.planner.link_cost_per_m,
            r_comm,
            available: view.local(available),
            // Several targets: the swarm splits, and each peer is rolled out
            // toward the centroid it announced (docs/model.md).
            peer_plans: if self.settings.m() > 1 {
                view.ids
                    .iter()
                    .map(|&j| {
                        self.peers.plans[j].map(|p| PeerPlan {
                            centroid: p.centroid,
                            velocity: p.velocity,
                            requests: view.local(p.requests),
                        })
                    })
                    .collect()
            } else {
                Vec::new()
            },
            peer_link_either: l.planner.link_rule == LinkRule::Either,
            pull: view.local(self.pull()),
            peer_pictures: if tracks {
                view.ids
                    .iter()
                    .map(|&j| {
                        let mut out = [0.0; MAX_TARGETS];
                        if j != self.id {
                            for (b, &id) in ids.iter().enumerate() {
                                out[b] = self.peers.picture[j][id];
                            }
                        }
                        out
                    })
                    .collect()
            } else {
                Vec::new()
            },
        })
    }

    /// The peers whose link counts as one in the field: every peer,
    /// but with track fusion and several targets only those whose announced
    /// targets share one with ours (or that announced none, as before any
    /// assignment). Track fusion of several targets flies without the link
    /// pull ([`motion_field`]), so there the mask decides the field's
    /// spreading term alone: a UAV of another cluster is pushed apart as if
    /// unlinked — its link carries tracks, not a formation (docs/model.md,
    /// "Track fusion").
    fn pull(&self) -> AgentSet {
        if self.settings.fusion.mode != FusionMode::Tracks || self.settings.m() == 1 {
            return AgentSet::first(self.n);
        }
        (0..self.n)
            .filter(|&j| {
                self.peers.following[j]
                    .is_none_or(|a| self.following == 0 || a.targets & self.following != 0)
            })
            .collect()
    }

    /// Paper II-B before eq. 15, with several targets: cluster the own
    /// estimates (eq. 9, single linkage), then choose the clusters to follow
    /// (eqs. 10–12 with the coverage rule of `assign`; docs/model.md,
    /// "Several targets"). Sets the targets' weights in f̃track (eq. 13:
    /// 1/s_c inside the chosen clusters, 0 elsewhere) and what the next
    /// beacon announces.
    fn assign(&mut self) {
        let l = &self.settings.launch;
        let (m, h, n) = (self.settings.m(), l.planner.horizon, self.n);
        let clusters =
            cluster::clusters(&self.beliefs, l.clustering.threshold, l.clustering.distance);
        // Nominal target tracks (F alone, as NBO), at k+1..k+H.
        let mut tracks = vec![[Vec2::zeros(); MAX_TARGETS]; h];
        let mut means: Vec<Option<State>> =
            self.beliefs.iter().map(|b| b.map(|g| g.mean)).collect();
        let mut vels = vec![[Vec2::zeros(); MAX_TARGETS]; h];
        for t in 0..h {
            for (li, mean) in means.iter_mut().enumerate() {
                if let Some(x) = mean {
                    *x = self.f * *x;
                    tracks[t][li] = Vec2::new(x[0], x[1]);
                    vels[t][li] = Vec2::new(x[2], x[3]);
                }
            }
        }
        // A cluster's reference centroid: the mean of its targets (equal
        // weights 1/s_c inside a cluster), and its velocity.
        let centre = |c: u64, t: usize| {
            let ids = (0..m).filter(|&li| c >> li & 1 == 1);
            let s = c.count_ones() as f64;
            let p: Vec2 = ids.clone().map(|li| tracks[t][li]).sum();
            let v: Vec2 = ids.map(|li| vels[t][li]).sum();
            (p / s, v / s)
        };
        let alive: AgentSet = (0..n)
            .filter(|&j| j == self.id || !self.step.links.absent().contains(j))
            .collect();
        let mut swarm = self.peers.state.clone();
        swarm[self.id] = self.me;
        // Each UAV's horizon cost of each cluster: it flies the field alone
        // toward the cluster's centroid (the motion the UAVs fly, without
        // the pair terms, which depend on plans not known here).
        let cost_of = |j: usize, c: u64| {
            let mut s = [swarm[j]];
            let track: Vec<Vec2> = (0..h)
                .map(|t| {
                    let (p, v) = centre(c, t);
                    s[0] = control::step_one(&self.field, &s, 0, p, v, |_| false, l.dt);
                    s[0].position
                })
                .collect();
            assign::cluster_cost(m, c, &track, &tracks)
        };
        let costs: Vec<Vec<f64>> = (0..n)
            .map(|j| {
                if alive.contains(j) {
                    clusters.iter().map(|&c| cost_of(j, c)).collect()
                } else {
                    vec![f64::INFINITY; clusters.len()]
                }
            })
            .collect();
        let mut announced = self.peers.following.clone();
        if let Some(tr) = &self.tracker {
            // Unknown association: a peer announces its own slots; read
            // them as ours by where its estimates are.
            for j in (0..n).filter(|&j| j != self.id) {
                let Some(a) = announced[j].as_mut() else {
                    continue;
                };
                let map = self.slots_of(j, tr.rules.gate);
                let ours = |mask: u64| {
                    (0..m)
                        .filter(|&s| mask >> s & 1 == 1)
                        .filter_map(|s| map[s])
                        .fold(0u64, |acc, l| acc | 1 << l)
                };
                *a = assign::Announced {
                    targets: ours(a.targets),
                    held: ours(a.held),
                };
            }
        }
        announced[self.id] = (self.following != 0).then_some(assign::Announced {
            targets: self.following,
            held: self.held,
        });
        let d = assign::decide(self.id, m, &clusters, &costs, alive, &announced);
        self.held = d.held;
        self.following = d.targets;
        for (li, w) in self.weights.iter_mut().enumerate() {
            *w = clusters
                .iter()
                .enumerate()
                .find(|(c, set)| d.clusters >> c & 1 == 1 && *set >> li & 1 == 1)
                .map_or(0.0, |(_, set)| 1.0 / set.count_ones() as f64);
        }
        self.assignment = Some(AssignmentRecord {
            clusters: clusters.iter().map(|&c| bits(c)).collect(),
            centroids: clusters.iter().map(|&c| centre(c, 0).0.into()).collect(),
            costs: costs[self.id].clone(),
            chosen: bits(d.clusters),
            targets: bits(d.targets),
            cost: d.cost,
            anchor: d.anchor,
            repaired: bits(d.repaired),
            held: bits(d.held),
            kept: bits(d.kept),
            peer_plans: (0..n)
                .filter(|&j| j != self.id && self.peers.plans[j].is_some())
                .map(|j| j as u32)
                .collect(),
        });
    }

    /// Step 5: solve eq. 4 (the caller times this call).
    pub(super) fn plan(&mut self) {
        self.plan_within(&planner::never);
    }

    /// Step 5 under a wall-clock deadline the caller's `stop` reads: the
    /// solver returns its best plan so far when it fires, and the record
    /// says the decision was cut (`planner.deadline_missed`).
    pub(super) fn plan_within(&mut self, stop: &dyn Fn() -> bool) {
        if self.settings.m() > 1 {
            self.assign();
        }
        let Some(prob) = self.problem() else {
            self.step.solution = None;
            return;
        };
        let policy = match self.mode() {
            Mode::Colro => LinkPolicy::Free,
            Mode::Centralized => LinkPolicy::AllOn,
            Mode::NoComm => LinkPolicy::AllOff,
        };
        // The plan is kept by id: the view may differ from the last step's.
        let warm = self
            .plan
            .map(|p| self.step.view.plan_local(&p).shifted(prob.horizon));
        let sol =
            self.planner
                .plan_within(&prob, policy, &mut self.planner_rng, warm.as_ref(), stop);
        self.plan = Some(self.step.view.plan_global(&sol.plan));
        self.step.solution = Some((prob, sol));
    }

    /// Step 6: fly toward C*_{k+1}, keep the links requested for k+1, and
    /// return the step's record and the done message (position at k+1).
    /// `wire` gives the wire sizes the byte counters count.
    pub(super) fn conclude(&mut self, wire: WireSizes) -> (AgentRecord, Done) {
        let dt = self.settings.launch.dt;
        let k = self.step.k;
        let here = self.me;
        let requested_now = self.beacon(k).requests;
        let swarm = self.view_swarm();
        let view = &self.step.view;
        // `next_links` in the view's numbering (the problem's) until it
        // is mapped back to ids after the flight.
        let (centroid, cvel, next_links) = match &self.step.solution {
            Some((prob, sol)) => {
                let r = prob.rollout(&sol.plan);
                (
                    r.centroid[0],
                    r.centroid_velocity[0],
                    sol.plan.links[0] & prob.available,
                )
            }
            // No estimate yet: hold position.
            _ => (self.me.position, Vec2::zeros(), 0),
        };
        self.flying = (centroid, cvel);
        let pull = view.local(self.pull());
        let (next, safety) = control::fly(
            &self.field,
            &swarm,
            view.index(self.id),
            centroid,
            cvel,
            |i| (next_links & pull) >> i & 1 == 1,
            view.local(self.step.links.lost),
            dt,
        );
        let next_links = view.global(next_links);
        let (bound, inside) = (view.global(safety.bound), view.global(safety.inside));
        self.requests = next_links;
        self.me = next;
        let planner = match &self.step.solution {
            Some((_, sol)) => PlannerRecord {
                solver: self.planner.name().into(),
                objective: sol.eval.objective,
                track: sol.eval.track,
                energy: sol.eval.energy,
                evaluations: sol.evaluations,
                centroid: centroid.into(),
                next_links: ids(next_links),
                deadline_missed: sol.cut,
            },
            None => PlannerRecord {
                solver: self.planner.name().into(),
                objective: 0.0,
                track: 0.0,
                energy: 0.0,
                evaluations: 0,
                centroid: centroid.into(),
                next_links: Vec::new(),
                deadline_missed: false,
            },
        };
        let targets = (0..self.beliefs.len())
            .map(|l| TargetRecord {
                id: l as u32,
                prior_mean: self.step.priors[l].map(|g| g.mean.iter().copied().collect()),
                prior_cov: self.step.priors[l].map(|g| mat_vec(&g.cov)),
                mean: self.beliefs[l].map(|g| g.mean.iter().copied().collect()),
                cov: self.beliefs[l].map(|g| mat_vec(&g.cov)),
            })
            .collect();
        let record = AgentRecord {
            k,
            position: here.position.into(),
            velocity: here.velocity.into(),
            targets,
            fused: std::mem::take(&mut self.step.fused),
            links_requested: ids(requested_now),
            links_active: ids(self.step.links.active),
            peers_lost: ids(self.step.links.lost),
            peers_unheard: ids(self.step.links.unheard),
            missed: ids(self.step.missed),
            shares_lost: ids(self.step.impaired.lost_in),
            shares_late: ids(self.step.impaired.late_in),
            sent: self.step.sent,
            received: self.step.received,
            bytes_sent: self.step.sent * wire.share + self.step.tracks_out * wire.track,
            bytes_received: self.step.received * wire.share + self.step.tracks_in * wire.track,
            tracks_sent: self.step.tracks_out,
            tracks_fused: std::mem::take(&mut self.step.tracks_fused),
            energy_left: self.energy,
            planner,
            rejected: self.step.rejected.clone(),
            repairs: self.step.repairs,
            deleted: std::mem::take(&mut self.step.deleted),
            tracks: self.tracker.as_ref().map_or_else(Vec::new, |tr| {
                tr.tracks
                    .iter()
                    .map(|t| TrackRecord {
                        id: t.id,
                        status: t.status,
                        slot: t.slot.map(|s| s as u32),
                        mean: t.g.mean.iter().copied().collect(),
                        cov: mat_vec(&t.g.cov),
                    })
                    .collect()
            }),
            safety: SafetyRecord {
                bound: ids(bound),
                inside: ids(inside),
                unmet: safety.unmet,
                relaxed: safety.relaxed,
                braked: safety.braked,
            },
            assignment: self.assignment.take(),
        };
        let done = Done {
            sender: self.id as u32,
            k,
            position: self.me.position,
            velocity: self.me.velocity,
        };
        (record, done)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::linalg::Mat2;
    use crate::step::TargetSim;

    /// `Sense::heard` for the three UAVs of [`LAUNCH`], every peer within
    /// beacon range (an agent ignores its own bit).
    const EVERY_PEER: AgentSet = AgentSet::from_bits(0b111);

    /// Three UAVs 100 m behind a target (also metrics.rs's test run).
    pub(crate) const LAUNCH: &str = r#"
        [[targets]]
        id = 0
        position = [0.0, 0.0]
        velocity = [10.0, 0.0]
        [[uavs]]
        id = 0
        position = [-100.0, 0.0]
        [[uavs]]
        id = 1
        position = [-100.0, 50.0]
        [[uavs]]
        id = 2
        position = [-100.0, -50.0]
    "#;

    /// Agent 0 at step k with links to 1 and 2 active.
    fn linked_agent() -> (Settings, Agent) {
        let s = crate::settings::parse("t.toml", LAUNCH, &["mode=\"centralized\"".into()]).unwrap();
        let mut a = Agent::new(&s, 0, 1);
        let sim = TargetSim::new(&s, 1);
        let beacons: Vec<Option<Beacon>> = (0..3)
            .map(|j| Some(Agent::new(&s, j, 1).beacon(0)))
            .collect();
        let links = a.links(0, sim.sense_at(0, Vec2::new(-100.0, 0.0)), &beacons);
        assert_eq!(links.active.bits(), 0b110);
        (s, a)
    }

    #[test]
    fn battery_pacing_keeps_a_reserve_falling_to_zero_at_the_mission_end() {
        // ρ = 0.5, E0 = 1000, K = 100 steps: the reserve ρ·E0·(K − k)/K is
        // 500 at k = 0, 250 at k = 50, 0 at k = 100. At k = 50 a battery of
        // 300 can pay a message of 50 (300 − 250 = 50), one of 299 cannot.
        let sets = |extra: &[&str]| -> Vec<String> {
            ["steps=100", "uav.battery=1000.0"]
                .iter()
                .chain(extra)
                .map(|s| s.to_string())
                .collect()
        };
        let s = crate::settings::parse("t.toml", LAUNCH, &sets(&["uav.pacing=0.5"])).unwrap();
        let a = Agent::new(&s, 0, 1);
        assert_eq!(
            [
                a.battery.reserve(0),
                a.battery.reserve(50),
                a.battery.reserve(100)
            ],
            [500.0, 250.0, 0.0]
        );
        assert!(a.battery.affords(50, 300.0, 50.0) && !a.battery.affords(50, 299.0, 50.0));
        // Off by default: the paper's battery, any charge that covers the cost.
        let s = crate::settings::parse("t.toml", LAUNCH, &sets(&[])).unwrap();
        let a = Agent::new(&s, 0, 1);
        assert_eq!(a.battery.reserve(0), 0.0);
        assert!(a.battery.affords(50, 50.0, 50.0) && !a.battery.affords(50, 49.0, 50.0));
        // The centralized benchmark ignores energy, pacing too.
        let s = crate::settings::parse(
            "t.toml",
            LAUNCH,
            &sets(&["uav.pacing=0.5", "mode=\"centralized\""]),
        )
        .unwrap();
        assert!(Agent::new(&s, 0, 1).battery.affords(50, 0.0, 50.0));
        let e = crate::settings::parse("t.toml", LAUNCH, &sets(&["uav.pacing=1.5"])).unwrap_err();
        assert!(e.to_string().contains("uav.pacing"), "{e}");
    }

    #[test]
    fn the_centralized_benchmark_and_track_fusion_of_several_targets_fly_without_the_link_pull() {
        // UAV 0 at (-100, 0) at rest with its centroid on itself; both peers
        // at rest 200 m east. With every link on, the colro field pulls it
        // k_l (|d| - d_l) = 0.02 (200 - 100) = 2 m/s² toward each peer, 4 in
        // all along +x, inside a_max = 6 (no collision term beyond 2 d_safe
        // = 40 m); the centralized benchmark's links pull nothing, nor,
        // with several targets, do those of track fusion.
        let accel_in = |text: &str, set: &str| {
            let s = crate::settings::parse("t.toml", text, &[set.to_string()]).unwrap();
            let a = Agent::new(&s, 0, 1);
            let mut swarm = a.peers.state.clone();
            for peer in &mut swarm[1..] {
                peer.position = Vec2::new(100.0, 0.0);
            }
            let me = swarm[0].position;
            control::acceleration(&a.field, &swarm, 0, me, Vec2::zeros(), |_| true)
        };
        let accel = |set: &str| accel_in(LAUNCH, set);
        // A second target, far north, as a [[targets]] entry of its own.
        let two = LAUNCH.replacen(
            "[[uavs]]",
            "[[targets]]\n id = 1\n position = [0.0, 500.0]\n velocity = [10.0, 0.0]\n [[uavs]]",
            1,
        );
        let colro = accel("mode=\"colro\"");
        assert!((colro - Vec2::new(4.0, 0.0)).norm() < 1e-12, "{colro}");
        assert_eq!(accel("mode=\"centralized\""), Vec2::zeros());
        // Track fusion pulls the same with one target; with two, nothing.
        let one = accel("fusion.mode=\"tracks\"");
        assert!((one - Vec2::new(4.0, 0.0)).norm() < 1e-12, "{one}");
        assert_eq!(accel_in(&two, "fusion.mode=\"tracks\""), Vec2::zeros());
        let paper = accel_in(&two, "fusion.mode=\"measurements\"");
        assert!((paper - Vec2::new(4.0, 0.0)).norm() < 1e-12, "{paper}");
    }

    fn share(sender: u32, k: u64, z: Vec2, r: Mat2) -> Share {
        Share {
            sender,
            k,
            fixes: vec![SharedFix {
                target: Some(0),
                z,
                r,
            }],
            tracks: Vec::new(),
        }
    }

    #[test]
    fn fuse_rejects_and_counts_every_bad_share() {
        let (_, mut a) = linked_agent();
        let good = Mat2::new(4.0, 0.5, 0.5, 2.0);
        let z = Vec2::new(1.0, 2.0);
        a.fuse(&[
            share(1, 0, z, good),                           // accepted
            share(1, 0, z, good),                           // duplicate
            share(2, 5, z, good),                           // wrong step
            share(0, 0, z, good),                           // ourselves
            share(7, 0, z, good),                           // no such UAV
            share(2, 0, Vec2::new(f64::NAN, 0.0), good),    // NaN
            share(2, 0, z, Mat2::new(1.0, 3.0, 3.0, 1.0)),  // not PD
            share(2, 0, z, Mat2::new(4.0, 1.0, -1.0, 2.0)), // not symmetric
        ]);
        let (rec, _) = a.conclude(WireSizes::default());
        let r = &rec.rejected;
        assert_eq!(
            (
                r.duplicate,
                r.wrong_step,
                r.unexpected_sender,
                r.non_finite,
                r.bad_covariance
            ),
            (1, 1, 2, 1, 2)
        );
        assert_eq!(r.total, 7);
        assert_eq!(rec.received, 1);
        // Own fix and the one good share; agent 2 owed one and sent only junk.
        assert_eq!(rec.fused.len(), 2);
        assert_eq!(rec.missed, vec![2]);
    }

    #[test]
    fn a_gap_is_predicted_across() {
        // Predicting 3 steps at once equals predicting step by step.
        let s = crate::settings::parse("t.toml", LAUNCH, &[]).unwrap();
        let sim = TargetSim::new(&s, 1);
        let none: Vec<Option<Beacon>> = vec![None; 3];
        let mut a = Agent::new(&s, 0, 1);
        a.links(0, sim.sense_at(0, Vec2::new(-100.0, 0.0)), &none);
        a.fuse(&[]);
        let post = a.beliefs[0].unwrap();
        a.links(
            3,
            Sense {
                k: 3,
                fixes: vec![],
                heard: EVERY_PEER,
            },
            &none,
        );
        let mut g = post;
        for _ in 0..3 {
            g = filter::predict(&g, &a.f, &a.q);
        }
        assert_eq!(a.step.priors[0].unwrap(), g);
    }

    #[test]
    fn an_own_fix_that_is_not_finite_is_counted_and_never_fused() {
        // A forged measurement message with a NaN fix: at the first step
        // there is then no estimate at all; at a later one the prior stands.
        let s = crate::settings::parse("t.toml", LAUNCH, &[]).unwrap();
        let none: Vec<Option<Beacon>> = vec![None; 3];
        let nan = |k| Sense {
            k,
            fixes: vec![super::super::Fix {
                target: Some(0),
                z: Vec2::new(f64::NAN, 1.0),
            }],
            heard: EVERY_PEER,
        };
        let mut a = Agent::new(&s, 0, 1);
        a.links(0, nan(0), &none);
        a.fuse(&[]);
        assert_eq!(a.beliefs[0], None);
        let rec = a.conclude(WireSizes::default()).0;
        assert_eq!((rec.rejected.total, rec.rejected.non_finite), (1, 1));
        assert!(rec.fused.is_empty());
        // A valid step, then a forged one: the estimate is the prior.
        let sim = TargetSim::new(&s, 1);
        a.links(1, sim.sense_at(0, Vec2::new(-100.0, 0.0)), &none);
        a.fuse(&[]);
        a.links(2, nan(2), &none);
        a.fuse(&[]);
        assert_eq!(a.beliefs[0], a.step.priors[0]);
        assert!(a.beliefs[0].is_some());
    }

    #[test]
    fn a_fix_labelled_against_the_association_is_rejected_as_wrong_label() {
        // Known association: an own fix without a target id is counted and
        // left out. Unknown: one with an id is, and a share carrying one
        // fails the content check, as does an unlabelled one with a NaN z
        // or an R that is not positive definite.
        let fix = |target| Sense {
            k: 0,
            fixes: vec![super::super::Fix {
                target,
                z: Vec2::new(10.0, 1.0),
            }],
            heard: EVERY_PEER,
        };
        let none: Vec<Option<Beacon>> = vec![None; 3];
        let unknown: Vec<String> = ["sensor.association=\"unknown\"", "tracker.delete-after=3"]
            .iter()
            .map(|x| x.to_string())
            .collect();
        for (sets, target) in [(vec![], None), (unknown.clone(), Some(0))] {
            let s = crate::settings::parse("t.toml", LAUNCH, &sets).unwrap();
            let mut a = Agent::new(&s, 0, 1);
            a.links(0, fix(target), &none);
            a.fuse(&[]);
            let rec = a.conclude(WireSizes::default()).0;
            assert_eq!(
                (rec.rejected.total, rec.rejected.wrong_label),
                (1, 1),
                "{sets:?}"
            );
            assert!(rec.fused.is_empty() && rec.tracks.is_empty());
        }
        let s = crate::settings::parse("t.toml", LAUNCH, &unknown).unwrap();
        let rules = ContentRules::of(&s);
        let with = |target, z: Vec2, r: Mat2| Share {
            sender: 1,
            k: 0,
            fixes: vec![SharedFix { target, z, r }],
            tracks: Vec::new(),
        };
        let (z, r) = (Vec2::new(1.0, 2.0), Mat2::identity());
        assert_eq!(check_content(&with(None, z, r), &rules), None);
        assert_eq!(
            check_content(&with(Some(0), z, r), &rules),
            Some(Reason::WrongLabel)
        );
        let nan = Vec2::new(f64::NAN, 0.0);
        assert_eq!(
            check_content(&with(None, nan, r), &rules),
            Some(Reason::NonFinite)
        );
        let flat = Mat2::new(1.0, 2.0, 2.0, 1.0);
        assert_eq!(
            check_content(&with(None, z, flat), &rules),
            Some(Reason::BadCovariance)
        );
    }

    /// A peer's beacon for step 0, written by hand.
    fn beacon_of(sender: u32, position: Vec2, energy_left: f64, requests: u64) -> Beacon {
        Beacon {
            sender,
            k: 0,
            position,
            velocity: Vec2::zeros(),
            energy_left,
            requests: AgentSet::from_bits(requests),
            targets: 0,
            held: 0,
            centroid: Vec2::zeros(),
            centroid_velocity: Vec2::zeros(),
            picture: [0.0; MAX_TARGETS],
            picture_at: [Vec2::zeros(); MAX_TARGETS],
        }
    }

    /// Agent 0 in `colro` mode under `sets`, having requested `requests`
    /// for step 0, given the peers' beacons for step 0.
    fn colro_links(sets: &[&str], requests: u64, peers: [Beacon; 2]) -> LinkState {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let s = crate::settings::parse("t.toml", LAUNCH, &sets).unwrap();
        assert_eq!(s.launch.mode, Mode::Colro);
        let mut a = Agent::new(&s, 0, 1);
        a.requests = AgentSet::from_bits(requests);
        let beacons = [None, Some(peers[0]), Some(peers[1])];
        let sim = TargetSim::new(&s, 1);
        a.links(0, sim.sense_at(0, Vec2::new(-100.0, 0.0)), &beacons)
    }

    // The link rule of docs/protocol.md on hand-made beacons: under "both" a
    // link is active only when each end requested the other, under "either"
    // when one did; never beyond r-comm or to a peer that cannot pay.
    #[test]
    fn link_rule_both_needs_both_ends_either_one() {
        let (p1, p2) = (Vec2::new(-100.0, 50.0), Vec2::new(-100.0, -50.0));
        // Agent 0 requests peer 1 only; peer 1 requests nobody; peer 2
        // requests agent 0. Each link is one-sided.
        let peers = [beacon_of(1, p1, 1000.0, 0), beacon_of(2, p2, 1000.0, 0b001)];
        assert_eq!(
            colro_links(&["planner.link-rule=\"both\""], 0b010, peers).active,
            AgentSet::from_bits(0)
        );
        let either = colro_links(&["planner.link-rule=\"either\""], 0b010, peers);
        assert_eq!(either.active.bits(), 0b110);
        // Both ends request 0–1; 0–2 stays one-sided.
        let peers = [
            beacon_of(1, p1, 1000.0, 0b001),
            beacon_of(2, p2, 1000.0, 0b001),
        ];
        assert_eq!(
            colro_links(&["planner.link-rule=\"both\""], 0b010, peers).active,
            AgentSet::from_bits(0b010)
        );
        // A request for a link between two others is not a request to us.
        let peers = [
            beacon_of(1, p1, 1000.0, 0b100),
            beacon_of(2, p2, 1000.0, 0b010),
        ];
        assert_eq!(
            colro_links(&["planner.link-rule=\"either\""], 0, peers).active,
            AgentSet::from_bits(0)
        );
    }

    #[test]
    fn no_link_beyond_range_or_to_an_empty_battery() {
        // Peer 1 is 50 m away, peer 2 is 2000.5 m away (r-comm 2000 m).
        let (p1, far) = (Vec2::new(-100.0, 50.0), Vec2::new(1900.5, 0.0));
        let peers = [
            beacon_of(1, p1, 1000.0, 0b001),
            beacon_of(2, far, 1000.0, 0b001),
        ];
        let links = colro_links(&["planner.link-rule=\"both\""], 0b110, peers);
        assert_eq!(links.active.bits(), 0b010);
        assert_eq!(links.lost.bits(), 0);
        // Peer 1 has less than one message's cost left (link cost 0.5).
        let peers = [
            beacon_of(1, p1, 0.4, 0b001),
            beacon_of(2, far, 1000.0, 0b001),
        ];
        assert_eq!(
            colro_links(&["planner.link-rule=\"both\""], 0b110, peers).active,
            AgentSet::from_bits(0)
        );
        // Our own battery empty: we request nothing and take no link.
        let peers = [
            beacon_of(1, p1, 1000.0, 0b001),
            beacon_of(2, p1, 1000.0, 0b001),
        ];
        let links = colro_links(
            &["uav.battery=0.4", "planner.link-rule=\"either\""],
            0b110,
            peers,
        );
        assert_eq!(links.active.bits(), 0);
    }

    #[test]
    fn a_share_from_a_live_unlinked_peer_is_rejected() {
        // Agent 0 linked to peer 1 only; peer 2 is alive (its beacon came)
        // but not linked, so its share is unexpected and not fused.
        let (p1, p2) = (Vec2::new(-100.0, 50.0), Vec2::new(-100.0, -50.0));
        let s = crate::settings::parse("t.toml", LAUNCH, &[]).unwrap();
        let mut a = Agent::new(&s, 0, 1);
        a.requests = AgentSet::from_bits(0b010);
        let beacons = [
            None,
            Some(beacon_of(1, p1, 1000.0, 0b001)),
            Some(beacon_of(2, p2, 1000.0, 0)),
        ];
        let sim = TargetSim::new(&s, 1);
        assert_eq!(
            a.links(0, sim.sense_at(0, Vec2::new(-100.0, 0.0)), &beacons)
                .active,
            AgentSet::from_bits(0b010)
        );
        let (z, r) = (Vec2::new(1.0, 2.0), Mat2::new(4.0, 0.5, 0.5, 2.0));
        a.fuse(&[share(2, 0, z, r), share(1, 0, z, r)]);
        let (rec, _) = a.conclude(WireSizes::default());
        assert_eq!(rec.rejected.unexpected_sender, 1);
        assert_eq!(rec.rejected.total, 1);
        assert_eq!(rec.received, 1);
        // The own fix and peer 1's share.
        assert_eq!(rec.fused.len(), 2);
        assert!(rec.fused.iter().all(|f| f.sender != 2));
    }

    #[test]
    fn a_message_costs_phi_times_the_distance() {
        // φ = 0.01 per metre (eq. 14); agent 0 at (-100, 0), peer 1 at
        // (-100, 50) (50 m: 0.5 per message), peer 2 at (-100, -150) (150 m:
        // 1.5 per message). Under "either" agent 0's requests make both links.
        let sets: Vec<String> = [
            "planner.link-cost-per-m=0.01",
            "planner.link-rule=\"either\"",
        ]
        .map(String::from)
        .to_vec();
        let s = crate::settings::parse("t.toml", LAUNCH, &sets).unwrap();
        let mut a = Agent::new(&s, 0, 1);
        a.requests = AgentSet::from_bits(0b110);
        let beacons = [
            None,
            Some(beacon_of(1, Vec2::new(-100.0, 50.0), 1000.0, 0)),
            Some(beacon_of(2, Vec2::new(-100.0, -150.0), 1000.0, 0)),
        ];
        let sim = TargetSim::new(&s, 1);
        assert_eq!(
            a.links(0, sim.sense_at(0, Vec2::new(-100.0, 0.0)), &beacons)
                .active,
            AgentSet::from_bits(0b110)
        );
        let to: Vec<usize> = a.outgoing().into_iter().map(|(j, _)| j).collect();
        assert_eq!(to, vec![1, 2]);
        assert!(
            (a.energy - (1000.0 - 0.5 - 1.5)).abs() < 1e-12,
            "{}",
            a.energy
        );
        // A peer with 1.0 left can pay the 0.5 message but not the 1.5 one.
        let beacons = [
            None,
            Some(beacon_of(1, Vec2::new(-100.0, 50.0), 1.0, 0)),
            Some(beacon_of(2, Vec2::new(-100.0, -150.0), 1.0, 0)),
        ];
        a.requests = AgentSet::from_bits(0b110);
        assert_eq!(
            a.links(1, sim.sense_at(0, a.me.position), &beacons).active,
            AgentSet::from_bits(0b010)
        );
    }

    /// Agent `id` in `colro` mode under `sets`, having requested `requests`
    /// for step 0, given `beacons` for step 0 (its own slot ignored).
    fn colro_links_as(
        id: usize,
        sets: &[&str],
        requests: u64,
        beacons: &[Option<Beacon>],
    ) -> (Agent, LinkState) {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let s = crate::settings::parse("t.toml", LAUNCH, &sets).unwrap();
        assert_eq!(s.launch.mode, Mode::Colro);
        let mut a = Agent::new(&s, id, 1);
        a.requests = AgentSet::from_bits(requests);
        let sim = TargetSim::new(&s, 1);
        let links = a.links(0, sim.sense_at(id, a.me.position), beacons);
        (a, links)
    }

    #[test]
    fn a_uav_that_cannot_pay_beacons_no_requests() {
        // Link cost 0.5 per message (the default); a battery of 0.4 cannot
        // pay one, so whatever was planned, the beacon requests nobody.
        let sets: Vec<String> = vec!["uav.battery=0.4".into()];
        let s = crate::settings::parse("t.toml", LAUNCH, &sets).unwrap();
        let mut a = Agent::new(&s, 1, 1);
        a.requests = AgentSet::from_bits(0b101);
        assert_eq!(a.beacon(0).requests, AgentSet::from_bits(0));
        // With the default battery the same plan is announced.
        let s = crate::settings::parse("t.toml", LAUNCH, &[]).unwrap();
        let mut a = Agent::new(&s, 1, 1);
        a.requests = AgentSet::from_bits(0b101);
        assert_eq!(a.beacon(0).requests, AgentSet::from_bits(0b101));
    }

    #[test]
    fn a_gap_after_a_nonzero_step_predicts_the_missed_steps_only() {
        // Last processed step 5, next 8: three predictions (not 5 + 8), then
        // 8 → 9: one.
        let s = crate::settings::parse("t.toml", LAUNCH, &[]).unwrap();
        let sim = TargetSim::new(&s, 1);
        let none: Vec<Option<Beacon>> = vec![None; 3];
        let mut a = Agent::new(&s, 0, 1);
        let fixes = sim.sense_at(0, Vec2::new(-100.0, 0.0)).fixes;
        assert!(!fixes.is_empty());
        a.links(
            5,
            Sense {
                k: 5,
                fixes,
                heard: EVERY_PEER,
            },
            &none,
        );
        a.fuse(&[]);
        let post = a.beliefs[0].unwrap();
        let empty = |k| Sense {
            k,
            fixes: Vec::new(),
            heard: EVERY_PEER,
        };
        a.links(8, empty(8), &none);
        let mut g = post;
        for _ in 0..3 {
            g = filter::predict(&g, &a.f, &a.q);
        }
        assert_eq!(a.step.priors[0].unwrap(), g);
        a.fuse(&[]);
        a.links(9, empty(9), &none);
        assert_eq!(a.step.priors[0].unwrap(), filter::predict(&g, &a.f, &a.q));
    }

    /// `Sense::heard` decides whose beacons count: a beacon the transport
    /// delivers from a peer out of beacon range is ignored (no link, even
    /// with both requests, in range of r-comm and paid for), and a peer out
    /// of range with no beacon is unheard, not lost.
    #[test]
    fn only_the_beacons_heard_count() {
        let s = crate::settings::parse("t.toml", LAUNCH, &[]).unwrap();
        let sim = TargetSim::new(&s, 1);
        let mut a = Agent::new(&s, 0, 1);
        a.requests = AgentSet::from_bits(0b110);
        let (p1, p2) = (Vec2::new(-100.0, 50.0), Vec2::new(-100.0, -50.0));
        let beacons = [
            None,
            Some(beacon_of(1, p1, 1000.0, 0b001)),
            Some(beacon_of(2, p2, 1000.0, 0b001)),
        ];
        let only_1 = Sense {
            heard: AgentSet::from_bits(0b010),
            ..sim.sense_at(0, a.me.position)
        };
        let links = a.links(0, only_1, &beacons);
        assert_eq!(
            links,
            LinkState {
                active: AgentSet::from_bits(0b010),
                lost: AgentSet::from_bits(0),
                unheard: AgentSet::from_bits(0b100),
            }
        );
        // Peer 2 told nothing: no announcement, and no link at planning.
        assert_eq!(a.peers.following[2], None);
        assert_eq!(a.peers.state[2].position, s.uav_start(2).0);
        // The same beacons with both heard: both links.
        let mut b = Agent::new(&s, 0, 1);
        b.requests = AgentSet::from_bits(0b110);
        assert_eq!(
            b.links(0, sim.sense_at(0, b.me.position), &beacons).active,
            AgentSet::from_bits(0b110)
        );
        // Nobody heard and nothing came: two unheard peers, none lost.
        let mut c = Agent::new(&s, 0, 1);
        let nobody = Sense {
            heard: AgentSet::from_bits(0),
            ..sim.sense_at(0, c.me.position)
        };
        assert_eq!(
            c.links(0, nobody, &[None, None, None]),
            LinkState {
                active: AgentSet::from_bits(0),
                lost: AgentSet::from_bits(0),
                unheard: AgentSet::from_bits(0b110),
            }
        );
        c.fuse(&[]);
        c.plan();
        let (record, _) = c.conclude(WireSizes::default());
        assert_eq!(
            (record.peers_lost, record.peers_unheard),
            (vec![], vec![1, 2])
        );
    }

    /// An unheard peer is not in the agent's picture at all: agent 0 of a
    /// swarm with an unheard UAV 1 decides and flies exactly as agent 0 of
    /// the swarm without it, its peers renumbered (2, 3 → 1, 2). UAV 1 is
    /// 55 m away, beyond r-beacon (50 m) but inside the field's spread
    /// distance (60 m): heard, it would push agent 0 away (checked too).
    #[test]
    fn an_unheard_peer_is_left_out_of_planning_and_flight() {
        let head = r#"
            [uav]
            r-comm = 50.0
            r-beacon = R
            [[targets]]
            id = 0
            position = [0.0, 0.0]
            velocity = [10.0, 0.0]
        "#;
        let uav = |id: usize, p: Vec2| {
            format!("[[uavs]]\nid = {id}\nposition = [{:?}, {:?}]\n", p.x, p.y)
        };
        let (p0, p1, p2, p3) = (
            Vec2::new(-100.0, 0.0),
            Vec2::new(-100.0, -55.0),
            Vec2::new(-100.0, 40.0),
            Vec2::new(-60.0, 0.0),
        );
        // Agent 0 with `peers` (id, position) beside it, both peers asking
        // for a link with it and it with them, after one step.
        let decide = |r_beacon: &str, peers: &[(usize, Vec2)]| {
            let mut text = head.replace("R", r_beacon) + &uav(0, p0);
            for &(j, p) in peers {
                text += &uav(j, p);
            }
            let s = crate::settings::parse("t.toml", &text, &[]).unwrap();
            let n = s.n();
            let sim = TargetSim::new(&s, 1);
            let mut a = Agent::new(&s, 0, 1);
            let mut positions = vec![p0; n];
            let mut beacons = vec![None; n];
            for &(j, p) in peers {
                positions[j] = p;
                beacons[j] = Some(beacon_of(j as u32, p, 1000.0, 0b1));
            }
            a.requests = AgentSet::from_bits(crate::low_bits(n) & !1);
            let links = a.links(0, sim.sense(0, &positions), &beacons);
            a.fuse(&[]);
            a.plan();
            let (record, done) = a.conclude(WireSizes::default());
            (links, record, done)
        };
        let (links4, rec4, done4) = decide("50.0", &[(1, p1), (2, p2), (3, p3)]);
        let (links3, rec3, done3) = decide("50.0", &[(1, p2), (2, p3)]);
        assert_eq!(
            (links4.active.bits(), links4.unheard.bits()),
            (0b1100, 0b0010)
        );
        assert_eq!(links3.active.bits(), 0b110);
        assert_eq!(done4.position, done3.position);
        assert_eq!(rec4.planner.objective, rec3.planner.objective);
        assert_eq!(rec4.planner.centroid, rec3.planner.centroid);
        let renumbered: Vec<u32> = rec3.planner.next_links.iter().map(|j| j + 1).collect();
        assert_eq!(rec4.planner.next_links, renumbered);
        assert_eq!(rec4.links_active, vec![2, 3]);
        // Heard (r-beacon 60 m, still no link: r-comm 50 m), UAV 1 pushes.
        let (heard, _, done_heard) = decide("60.0", &[(1, p1), (2, p2), (3, p3)]);
        assert_eq!(heard.unheard.bits(), 0);
        assert_ne!(done_heard.position, done4.position);
    }

    #[test]
    fn a_missing_beacon_marks_its_peer_lost() {
        let (p0, p1, p2) = (
            Vec2::new(-100.0, 0.0),
            Vec2::new(-100.0, 50.0),
            Vec2::new(-100.0, -50.0),
        );
        // Agent 0: peer 1's beacon came, peer 2's did not → lost = {2}.
        let beacons = [None, Some(beacon_of(1, p1, 1000.0, 0)), None];
        assert_eq!(
            colro_links_as(0, &["planner.link-rule=\"both\""], 0, &beacons)
                .1
                .lost,
            AgentSet::from_bits(0b100)
        );
        // Agent 1: peer 0's missing, peer 2's came → lost = {0}.
        let beacons = [None, None, Some(beacon_of(2, p2, 1000.0, 0))];
        assert_eq!(
            colro_links_as(1, &["planner.link-rule=\"both\""], 0, &beacons)
                .1
                .lost,
            AgentSet::from_bits(0b001)
        );
        // Agent 2: both missing → lost = {0, 1}; none missing → {}.
        assert_eq!(
            colro_links_as(2, &["planner.link-rule=\"both\""], 0, &[None, None, None])
                .1
                .lost,
            AgentSet::from_bits(0b011)
        );
        let beacons = [
            Some(beacon_of(0, p0, 1000.0, 0)),
            Some(beacon_of(1, p1, 1000.0, 0)),
            None,
        ];
        let (a, links) = colro_links_as(2, &["planner.link-rule=\"both\""], 0, &beacons);
        assert_eq!(links.lost.bits(), 0);
        assert_eq!(a.peers.following, vec![None; 3]);
    }

    #[test]
    fn a_lost_peer_brakes_to_rest_from_its_last_beacon() {
        // dt = 0.5 s, a-max 6 m/s² (the default): 3 m/s less per step.
        // Peer 2's beacon at step 0: at (−100, −50) moving (24, −18), 30
        // m/s along (0.8, −0.6). Silent at steps 1 and 2 (heard, so lost):
        // 27 m/s → v (21.6, −16.2), p (−89.2, −58.1); 24 m/s → v (19.2,
        // −14.4), p (−79.6, −65.3), as target-sim flies a lost UAV.
        let s = crate::settings::parse("t.toml", LAUNCH, &["dt=0.5".into()]).unwrap();
        assert_eq!((s.launch.dt, s.launch.uav.a_max), (0.5, 6.0));
        let sim = TargetSim::new(&s, 1);
        let mut a = Agent::new(&s, 0, 1);
        let mut b2 = beacon_of(2, Vec2::new(-100.0, -50.0), 1000.0, 0);
        b2.velocity = Vec2::new(24.0, -18.0);
        let b1 = beacon_of(1, Vec2::new(-100.0, 50.0), 1000.0, 0);
        a.links(
            0,
            sim.sense_at(0, a.me.position),
            &[None, Some(b1), Some(b2)],
        );
        let mut b1 = b1;
        let close = |a: Vec2, b: Vec2| (a - b).norm() < 1e-9;
        for (k, p, v) in [
            (1, Vec2::new(-89.2, -58.1), Vec2::new(21.6, -16.2)),
            (2, Vec2::new(-79.6, -65.3), Vec2::new(19.2, -14.4)),
        ] {
            b1.k = k;
            let links = a.links(
                k,
                Sense {
                    k,
                    fixes: Vec::new(),
                    heard: EVERY_PEER,
                },
                &[None, Some(b1), None],
            );
            assert_eq!(links.lost.bits(), 0b100);
            assert!(
                close(a.peers.state[2].position, p),
                "k = {k}: {:?}",
                a.peers.state[2]
            );
            assert!(
                close(a.peers.state[2].velocity, v),
                "k = {k}: {:?}",
                a.peers.state[2]
            );
        }
    }

    /// A whole flight past a lost peer: UAV 1 falls silent at (−60, 3)
    /// after a beacon saying it flew on at 10 m/s (+x); its failsafe brakes
    /// it by a-max (6 m/s²) to 4 m/s, to (−56, 3) at step 1, and to rest
    /// there, as target-sim flies it. UAV 0 starts 40 m behind it and
    /// chases the target (at the origin, +x at 10 m/s, v-max 35 m/s) along
    /// y ≈ 0, straight through where UAV 1 stops. Its flown segments, by
    /// `metrics::closest_approach`, keep d-safe (20 m) from UAV 1: the
    /// safety layer guards the halted UAV, which it cannot do for a picture
    /// dead-reckoned away from it (the dead reckoning at its last velocity
    /// that came before passed within 4.4 m of it here).
    #[test]
    fn a_flight_keeps_d_safe_from_a_lost_peer_as_it_halts() {
        let launch = r#"
            steps = 30
            [[targets]]
            id = 0
            position = [0.0, 0.0]
            velocity = [10.0, 0.0]
            [[uavs]]
            id = 0
            position = [-100.0, 0.0]
            [[uavs]]
            id = 1
            position = [-60.0, 3.0]
        "#;
        let s = crate::settings::parse("t.toml", launch, &[]).unwrap();
        let d_safe = s.launch.uav.d_safe;
        assert_eq!((d_safe, s.launch.uav.a_max, s.launch.dt), (20.0, 6.0, 1.0));
        let mut sim = TargetSim::new(&s, 1);
        let mut a = Agent::new(&s, 0, 1);
        let mut b1 = beacon_of(1, Vec2::new(-60.0, 3.0), 1000.0, 0);
        b1.velocity = Vec2::new(10.0, 0.0);
        let uav1 = |k: u64| Vec2::new(if k == 0 { -60.0 } else { -56.0 }, 3.0);
        let (mut least, mut passed) = (f64::INFINITY, false);
        for k in 0..s.launch.steps {
            let here = a.me.position;
            let beacon = (k == 0).then_some(b1);
            let links = a.links(k, sim.sense(0, &[here, uav1(k)]), &[None, beacon]);
            assert_eq!(links.lost.bits(), (k > 0) as u64 * 0b10, "k = {k}");
            a.fuse(&[]);
            a.plan();
            let (_, done) = a.conclude(WireSizes::default());
            let next = done.position;
            let d = crate::metrics::closest_approach(here, next, uav1(k), uav1(k + 1));
            least = least.min(d);
            passed |= next.x > uav1(k + 1).x;
            sim.advance();
        }
        assert!(passed, "UAV 0 went past UAV 1");
        assert!(least >= d_safe - 1e-6, "least separation {least} m");
    }

    #[test]
    fn a_peers_announced_targets_and_plan_are_kept() {
        // Peer 1 announces targets {0, 2} and the centroid (1, 2) moving
        // (3, −4); peer 2 announces nothing (targets 0): no set, no plan.
        let mut b1 = beacon_of(1, Vec2::new(-100.0, 50.0), 1000.0, 0);
        b1.targets = 0b101;
        b1.centroid = Vec2::new(1.0, 2.0);
        b1.centroid_velocity = Vec2::new(3.0, -4.0);
        let mut b2 = beacon_of(2, Vec2::new(-100.0, -50.0), 1000.0, 0);
        b2.centroid = Vec2::new(7.0, 7.0);
        let (mut a, _) = colro_links_as(
            0,
            &["planner.link-rule=\"both\""],
            0,
            &[None, Some(b1), Some(b2)],
        );
        let said = assign::Announced {
            targets: 0b101,
            held: 0,
        };
        assert_eq!(a.peers.following, vec![None, Some(said), None]);
        let plan = Announcement {
            centroid: Vec2::new(1.0, 2.0),
            velocity: Vec2::new(3.0, -4.0),
            requests: AgentSet::EMPTY,
        };
        assert_eq!(a.peers.plans, vec![None, Some(plan), None]);
        // Peer 1 silent at the next step: its announcement is forgotten.
        let empty = Sense {
            k: 1,
            fixes: Vec::new(),
            heard: EVERY_PEER,
        };
        a.links(1, empty, &[None, None, Some(b2)]);
        assert_eq!(a.peers.following, vec![None; 3]);
        assert_eq!(a.peers.plans, vec![None; 3]);
    }

    #[test]
    fn link_rules_seen_from_agents_1_and_2() {
        let (p0, p1, p2) = (
            Vec2::new(-100.0, 0.0),
            Vec2::new(-100.0, 50.0),
            Vec2::new(-100.0, -50.0),
        );
        // Agent 1 requests peer 0 (bit 0). Peer 0 requests agent 1 (bit 1);
        // peer 2 requests agents 0 and 1 (bits 0, 1), which agent 1 did not
        // ask for. "both": only 1–0; "either": 1–0 and 1–2.
        let beacons = [
            Some(beacon_of(0, p0, 1000.0, 0b010)),
            None,
            Some(beacon_of(2, p2, 1000.0, 0b011)),
        ];
        assert_eq!(
            colro_links_as(1, &["planner.link-rule=\"both\""], 0b001, &beacons)
                .1
                .active,
            AgentSet::from_bits(0b001)
        );
        let either = ["planner.link-rule=\"either\""];
        assert_eq!(
            colro_links_as(1, &either, 0, &beacons).1.active,
            AgentSet::from_bits(0b101)
        );
        // Peer 2 requesting agent 0 only (bit 0) is no request to agent 1.
        let beacons = [
            Some(beacon_of(0, p0, 1000.0, 0)),
            None,
            Some(beacon_of(2, p2, 1000.0, 0b001)),
        ];
        assert_eq!(
            colro_links_as(1, &either, 0, &beacons).1.active,
            AgentSet::from_bits(0)
        );
        // Agent 2 requests peer 1 (bit 1), peer 1 requests agent 2 (bit 2),
        // peer 0 requests agent 1 (bit 1): "both" gives 2–1 only.
        let beacons = [
            Some(beacon_of(0, p0, 1000.0, 0b010)),
            Some(beacon_of(1, p1, 1000.0, 0b100)),
            None,
        ];
        assert_eq!(
            colro_links_as(2, &["planner.link-rule=\"both\""], 0b010, &beacons)
                .1
                .active,
            AgentSet::from_bits(0b010)
        );
        assert_eq!(
            colro_links_as(2, &either, 0, &beacons).1.active,
            AgentSet::from_bits(0b010)
        );
    }

    #[test]
    fn a_share_from_a_sender_id_beyond_64_is_unexpected() {
        // Three UAVs: senders 3, 64 and 65 do not exist. 64 and 65 are also
        // beyond the width of the 64-bit link mask.
        let (_, mut a) = linked_agent();
        let (z, r) = (Vec2::new(1.0, 2.0), Mat2::new(4.0, 0.5, 0.5, 2.0));
        a.fuse(&[share(3, 0, z, r), share(64, 0, z, r), share(65, 0, z, r)]);
        let (rec, _) = a.conclude(WireSizes::default());
        assert_eq!(rec.rejected.unexpected_sender, 3);
        assert_eq!(rec.rejected.total, 3);
        assert_eq!(rec.received, 0);
    }
}

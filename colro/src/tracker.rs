//! A multi-target tracker for detections that carry no target id
//! (`sensor.association = "unknown"`; docs/model.md, "Association"):
//! gating, global nearest neighbour or JPDA, and M-of-N track management
//! with local track ids. The agent feeds it one scan at a time (its own
//! detections, then each peer's in sender order, as it fuses labelled
//! fixes); everything here is plain arithmetic on the tracks it is given.
//!
//! * **Gate**: a detection (z, R) can be of track x̂, P when its innovation
//!   ν = z − H x̂, S = H P Hᵀ + R has νᵀ S⁻¹ ν ≤ γ, with γ the χ² quantile
//!   of 2 degrees of freedom at the gate probability P_G:
//!   γ = −2 ln(1 − P_G) (the χ²₂ CDF is 1 − e^(−x/2)).
//! * **GNN**: the assignment of detections to tracks, each at most once,
//!   of least total νᵀ S⁻¹ ν over the gated pairs, a track left without a
//!   detection costing γ (Hungarian algorithm, [`crate::assign`]); each
//!   track is updated by its detection with the Kalman filter.
//! * **JPDA** (Bar-Shalom & Fortmann, 1988): over the joint events θ (each
//!   track takes at most one gated detection, each detection at most one
//!   track, the rest clutter), P(θ) ∝ Π_{(t,j)∈θ} P_D,t N(ν_tj; 0, S_tj)/λ
//!   · Π_{t missed} (1 − P_D,t P_G), λ the clutter density (m⁻²); β_tj is
//!   the probability of the events pairing t with j, β_t0 of those missing
//!   t. Each track becomes the moment-matched mixture of its prior (weight
//!   β_t0) and its Kalman updates by each gated detection (weights β_tj);
//!   with one R for every detection that is the textbook PDA update. The
//!   events are enumerated exactly within each group of tracks that share
//!   a gated detection.
//! * **Start**: a detection no track took (GNN), or inside no track's gate
//!   (JPDA), starts a tentative track with the next local id.
//! * **Merge**: at a step's end, of a tentative track and another inside
//!   the gate on their difference (Δpᵀ (P₁ + P₂)⁻¹ Δp ≤ γ), or of two
//!   confirmed tracks within [`MERGE_CONFIRMED`] (a track started at the
//!   step merges as a tentative one), the tentative or younger one is
//!   deleted: two tracks of one target, each fed by another UAV's
//!   detections, would otherwise both live on.
//! * **M of N**: a tentative track is confirmed once M of its first N steps
//!   updated it, and deleted as soon as it no longer can; a confirmed track
//!   is deleted after `delete-after` steps in a row without an update.
//! * **Score** (`tracker.management = "score"`, instead of M of N): each
//!   track carries its log-likelihood ratio, target against clutter
//!   (Blackman & Popoli, 1999, §6.2), from 0 at its start: a detection t
//!   takes adds ln(P_D N(ν; 0, S) / λ) (JPDA: ln(1 − P_D P_G + Σ_j P_D
//!   N(ν_j; 0, S_j) / λ) over its gated detections), a scan of its own
//!   sensor without one adds ln(1 − P_D P_G); it is confirmed at
//!   [`SCORE_CONFIRM`], deleted at [`SCORE_DELETE`] while tentative, and
//!   once confirmed when its score falls [`SCORE_CONFIRM`] −
//!   [`SCORE_DELETE`] below its best (or after `delete-after` steps
//!   without a detection). A track fed by clutter at random inside a wide
//!   gate gains little per detection and loses much per miss; one of a
//!   target gains much (its detections fall near its prediction).
//!   Without clutter (λ = 0) a detection cannot be false: the ratio is
//!   infinite from the first, and a track is confirmed as it starts.
//! * **Peers' tracks** (`[fusion] mode = "tracks"`): a peer's confirmed
//!   track, predicted to the step, is associated with ours before any
//!   scan, track to track: GNN over the gate on their difference,
//!   Δpᵀ (P_ours + P_theirs)⁻¹ Δp ≤ γ (the two taken as independent; their
//!   correlation only shrinks the difference's true covariance, so the
//!   gate admits at least what it should). A matched pair is fused by
//!   covariance intersection (`crate::fusion::intersect`) and confirmed if
//!   it was tentative; an unmatched one starts a confirmed track (its
//!   sender confirmed it). Either counts as an update of the track.
//! * **Slots**: a confirmed track takes the lowest free slot of the
//!   agent's picture (as many as the run's targets: what the planner plans
//!   over); one confirmed while every slot is taken waits for one.

use crate::config::TrackerAssociation;
use crate::filter::{self, Gaussian};
use crate::linalg::{Mat2, Vec2};

/// γ: the χ² quantile of 2 degrees of freedom at probability `p`.
pub fn gate_threshold(p: f64) -> f64 {
    -2.0 * (1.0 - p).ln()
}

/// A detection to associate: its position, covariance and who sensed it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    pub sender: u32,
    pub z: Vec2,
    pub r: Mat2,
}

/// The innovation of `(z, r)` against `g` and its covariance S.
pub fn innovation(g: &Gaussian, z: &Vec2, r: &Mat2) -> (Vec2, Mat2) {
    let nu = z - Vec2::new(g.mean[0], g.mean[1]);
    (nu, filter::position_cov(&g.cov) + r)
}

/// νᵀ S⁻¹ ν and the Gaussian density N(ν; 0, S), `None` if S is singular.
pub fn distance(nu: &Vec2, s: &Mat2) -> Option<(f64, f64)> {
    let det = s.determinant();
    let inv = s.try_inverse().filter(|_| det > 0.0)?;
    let d2 = (nu.transpose() * inv * nu)[(0, 0)];
    let density = (-0.5 * d2).exp() / (2.0 * std::f64::consts::PI * det.sqrt());
    Some((d2, density))
}

/// GNN: `cost[t][j]` is νᵀ S⁻¹ ν of track t and detection j when j is in
/// t's gate (`None` outside), `gate` what a track without a detection
/// costs. Returns each track's detection.
pub fn gnn(cost: &[Vec<Option<f64>>], detections: usize, gate: f64) -> Vec<Option<usize>> {
    let tracks = cost.len();
    if tracks == 0 || detections == 0 {
        return vec![None; tracks];
    }
    // Columns: the detections, then one "no detection" per track, which
    // only its own track may take; a pair no assignment should use costs
    // more than every track going without.
    let cols = detections + tracks;
    let never = gate * (tracks as f64 + 1.0) + 1.0;
    let mut a = vec![never; tracks * cols];
    for (t, row) in cost.iter().enumerate() {
        for (j, c) in row.iter().enumerate() {
            if let Some(c) = c {
                a[t * cols + j] = *c;
            }
        }
        a[t * cols + detections + t] = gate;
    }
    crate::assign::hungarian(&a, tracks, cols)
        .into_iter()
        .enumerate()
        .map(|(t, j)| (j < detections && cost[t][j].is_some()).then_some(j))
        .collect()
}

/// JPDA's association probabilities. `w[t][j]` is P_D,t N(ν_tj; 0, S_tj)/λ
/// for a detection j in track t's gate (`None` outside), `miss[t]` is
/// 1 − P_D,t P_G. Returns `β[t]`: `detections` entries, then β_t0.
pub fn jpda(w: &[Vec<Option<f64>>], miss: &[f64], detections: usize) -> Vec<Vec<f64>> {
    let tracks = w.len();
    let mut beta = vec![vec![0.0; detections + 1]; tracks];
    // Groups of tracks linked by a shared gated detection: the events of
    // one group are independent of another's.
    let mut group: Vec<usize> = (0..tracks).collect();
    fn root(g: &mut [usize], mut t: usize) -> usize {
        while g[t] != t {
            g[t] = g[g[t]];
            t = g[t];
        }
        t
    }
    let mut first: Vec<Option<usize>> = vec![None; detections];
    for (t, row) in w.iter().enumerate() {
        for (f, x) in first.iter_mut().zip(row) {
            match (x, *f) {
                (None, _) => {}
                (Some(_), None) => *f = Some(t),
                (Some(_), Some(u)) => {
                    let (a, b) = (root(&mut group, u), root(&mut group, t));
                    group[a.max(b)] = a.min(b);
                }
            }
        }
    }
    let roots: Vec<usize> = (0..tracks).map(|t| root(&mut group, t)).collect();
    let mut done = vec![false; tracks];
    for t0 in 0..tracks {
        if done[roots[t0]] {
            continue;
        }
        done[roots[t0]] = true;
        let members: Vec<usize> = (0..tracks).filter(|&t| roots[t] == roots[t0]).collect();
        let mut acc = vec![vec![0.0; detections + 1]; members.len()];
        let mut total = 0.0;
        let mut used = vec![false; detections];
        let mut pick = vec![detections; members.len()];
        // Depth-first over the group's tracks: each takes a free gated
        // detection or none; every complete event adds its weight to the
        // (track, choice) pairs it holds.
        #[allow(clippy::too_many_arguments)]
        fn walk(
            i: usize,
            p: f64,
            members: &[usize],
            w: &[Vec<Option<f64>>],
            miss: &[f64],
            used: &mut [bool],
            pick: &mut [usize],
            acc: &mut [Vec<f64>],
            total: &mut f64,
        ) {
            if i == members.len() {
                *total += p;
                for (a, &j) in acc.iter_mut().zip(pick.iter()) {
                    a[j] += p;
                }
                return;
            }
            let t = members[i];
            let d = used.len();
            pick[i] = d;
            walk(i + 1, p * miss[t], members, w, miss, used, pick, acc, total);
            for j in 0..d {
                if let (Some(wt), false) = (w[t][j], used[j]) {
                    used[j] = true;
                    pick[i] = j;
                    walk(i + 1, p * wt, members, w, miss, used, pick, acc, total);
                    used[j] = false;
                }
            }
        }
        walk(
            0, 1.0, &members, w, miss, &mut used, &mut pick, &mut acc, &mut total,
        );
        for (i, &t) in members.iter().enumerate() {
            for (b, a) in beta[t].iter_mut().zip(&acc[i]) {
                *b = a / total;
            }
        }
    }
    beta
}

/// The moment-matched mixture of `prior` (weight `beta0`) and its updates
/// (weights `beta`, summing with `beta0` to 1).
pub fn mixture(prior: &Gaussian, updates: &[(f64, Gaussian)], beta0: f64) -> Gaussian {
    let mut mean = prior.mean * beta0;
    for (b, g) in updates {
        mean += g.mean * *b;
    }
    let spread = |g: &Gaussian| {
        let d = g.mean - mean;
        g.cov + d * d.transpose()
    };
    let mut cov = spread(prior) * beta0;
    for (b, g) in updates {
        cov += spread(g) * *b;
    }
    Gaussian {
        mean,
        cov: (cov + cov.transpose()) * 0.5,
    }
}

/// Which of our picture's slots each of a peer's is of, by the peer's
/// beacon (its estimates' positions and position traces; a trace of 0 is
/// no estimate): global nearest neighbour on Δpᵀ (P_pos + tr/2 · I)⁻¹ Δp,
/// P_pos ours, tr/2 the peer's variance per axis (its covariance is not on
/// the beacon), gated by `gate`.
pub fn slot_map(own: &[Option<Gaussian>], theirs: &[(Vec2, f64)], gate: f64) -> Vec<Option<usize>> {
    let cost: Vec<Vec<Option<f64>>> = theirs
        .iter()
        .map(|&(p, tr)| {
            own.iter()
                .map(|g| {
                    let g = g.as_ref().filter(|_| tr > 0.0)?;
                    let d = p - Vec2::new(g.mean[0], g.mean[1]);
                    let s = filter::position_cov(&g.cov) + Mat2::identity() * (tr / 2.0);
                    distance(&d, &s).map(|x| x.0).filter(|d2| *d2 <= gate)
                })
                .collect()
        })
        .collect();
    gnn(&cost, own.len(), gate)
}

fn mean_of(g: &Gaussian) -> Vec2 {
    Vec2::new(g.mean[0], g.mean[1])
}

/// A track's standing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    Tentative,
    Confirmed,
}

/// One track of the agent's.
#[derive(Clone, Debug, PartialEq)]
pub struct Track {
    /// The agent's local id: 0, 1, … in the order tracks start.
    pub id: u32,
    pub g: Gaussian,
    pub status: Status,
    /// Its slot in the agent's picture, once confirmed and one was free.
    pub slot: Option<usize>,
    /// Steps it has lived through (its first counts once concluded).
    age: u64,
    /// Steps among its first N that updated it.
    hits: u64,
    /// Steps in a row without an update.
    quiet: u64,
    /// Whether the step in flight has updated it.
    hit: bool,
    /// Its log-likelihood ratio, target against clutter (0 at its start),
    /// and the most it has been.
    pub score: f64,
    best: f64,
}

/// What became of a peer's track ([`Tracker::take`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Taken {
    /// Fused into this track by covariance intersection; ω is the weight
    /// of ours.
    Fused(u32, f64),
    /// It started this confirmed track.
    Started(u32),
}

/// What became of one detection in a scan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fate {
    /// It updated this track (GNN), or this track took the largest share
    /// of it (JPDA).
    Updated(u32),
    /// It started this tentative track.
    Started(u32),
    /// JPDA: inside some gate, but more likely clutter than this track's,
    /// the likeliest.
    Clutter(u32),
}

/// How the tracker is set up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackerRules {
    pub association: TrackerAssociation,
    /// γ ([`gate_threshold`] of `tracker.gate-probability`) and P_G.
    pub gate: f64,
    pub gate_probability: f64,
    /// M of N, or the score.
    pub management: Management,
    /// (M, N).
    pub confirm: (u64, u64),
    pub delete_after: u64,
    /// λ, false detections per m² per scan (JPDA; at least [`LEAST_CLUTTER`]).
    pub clutter_density: f64,
    /// The picture's slots.
    pub slots: usize,
}

/// The gate two confirmed tracks merge within (χ²₂ at 0.39: their means
/// about one standard deviation of the difference apart). Tracks of one
/// target fed alike converge far closer; tracks of two targets whose
/// gates overlap (far from every sensor) are not merged by γ.
pub const MERGE_CONFIRMED: f64 = 1.0;

/// How tracks are confirmed and deleted (`tracker.management`).
pub use crate::config::Management;

/// Score management: Wald's sequential test with false-confirmation and
/// missed-confirmation probabilities of 1 % each confirms a tentative
/// track at ln(0.99/0.01) and deletes it at ln(0.01/0.99); a confirmed
/// track is deleted once its score has fallen the distance between the
/// two below the most it reached (Blackman & Popoli, 1999, §6.2).
pub const SCORE_CONFIRM: f64 = 4.59511985013459;
pub const SCORE_DELETE: f64 = -4.59511985013459;

/// The least clutter density JPDA assumes, m⁻²: a tracker that held
/// clutter impossible could not weigh two detections in one gate.
pub const LEAST_CLUTTER: f64 = 1e-9;

/// An agent's tracks.
#[derive(Clone, Debug, PartialEq)]
pub struct Tracker {
    pub rules: TrackerRules,
    pub tracks: Vec<Track>,
    next_id: u32,
}

impl Tracker {
    pub fn new(rules: TrackerRules) -> Self {
        Tracker {
            rules,
            tracks: Vec::new(),
            next_id: 0,
        }
    }

    /// Associate one scan and update (or start) tracks by it. `pd` gives
    /// the scan's sensor's detection probability at a position (a track's
    /// predicted one for a miss, a detection's for a detection: it was in
    /// view), `start` the
    /// first estimate of a track a detection starts.
    /// `own`: the scan is the agent's own sensor's (a track it misses
    /// scores a miss; a peer shares only what it associated, so a track
    /// missing from a peer's scan scores nothing).
    pub fn scan(
        &mut self,
        detections: &[Detection],
        own: bool,
        pd: &dyn Fn(Vec2) -> f64,
        start: &dyn Fn(&Detection) -> Gaussian,
    ) -> Vec<Fate> {
        let d = detections.len();
        let lambda = self.rules.clutter_density.max(LEAST_CLUTTER);
        let pg = self.rules.gate_probability;
        let pairs: Vec<Vec<Option<(f64, f64)>>> = self
            .tracks
            .iter()
            .map(|t| {
                detections
                    .iter()
                    .map(|x| {
                        let (nu, s) = innovation(&t.g, &x.z, &x.r);
                        distance(&nu, &s).filter(|(d2, _)| *d2 <= self.rules.gate)
                    })
                    .collect()
            })
            .collect();
        let mut fate: Vec<Option<Fate>> = vec![None; d];
        match self.rules.association {
            TrackerAssociation::Gnn => {
                let cost: Vec<Vec<Option<f64>>> = pairs
                    .iter()
                    .map(|r| r.iter().map(|p| p.map(|(d2, _)| d2)).collect())
                    .collect();
                for (t, j) in gnn(&cost, d, self.rules.gate).into_iter().enumerate() {
                    let track = &mut self.tracks[t];
                    match j {
                        Some(j) => {
                            let x = &detections[j];
                            let n = pairs[t][j].expect("assigned inside the gate").1;
                            track.score += (pd(x.z) * n / lambda).ln();
                            track.g = filter::update(&track.g, &x.z, &x.r)
                                .expect("a detection is validated before it is associated");
                            track.hit = true;
                            fate[j] = Some(Fate::Updated(track.id));
                        }
                        None if own => track.score += (1.0 - pd(mean_of(&track.g)) * pg).ln(),
                        None => {}
                    }
                }
            }
            TrackerAssociation::Jpda => {
                let pds: Vec<f64> = self.tracks.iter().map(|t| pd(mean_of(&t.g))).collect();
                let w: Vec<Vec<Option<f64>>> = pairs
                    .iter()
                    .map(|r| {
                        r.iter()
                            .zip(detections)
                            .map(|(x, det)| x.map(|(_, n)| pd(det.z) * n / lambda))
                            .collect()
                    })
                    .collect();
                let miss: Vec<f64> = pds
                    .iter()
                    .map(|p| 1.0 - p * self.rules.gate_probability)
                    .collect();
                let beta = jpda(&w, &miss, d);
                let mut best: Vec<Option<(f64, u32)>> = vec![None; d];
                for (t, track) in self.tracks.iter_mut().enumerate() {
                    let updates: Vec<(f64, Gaussian)> = (0..d)
                        .filter(|&j| w[t][j].is_some())
                        .map(|j| {
                            let x = &detections[j];
                            let g = filter::update(&track.g, &x.z, &x.r)
                                .expect("a detection is validated before it is associated");
                            (beta[t][j], g)
                        })
                        .collect();
                    // The PDA likelihood ratio of the scan: missed, or
                    // any one of the gated detections.
                    let ratio = miss[t] + w[t].iter().flatten().sum::<f64>();
                    if own || !updates.is_empty() {
                        track.score += ratio.ln();
                    }
                    if updates.is_empty() {
                        continue;
                    }
                    track.g = mixture(&track.g, &updates, beta[t][d]);
                    track.hit = true;
                    for j in (0..d).filter(|&j| w[t][j].is_some()) {
                        if best[j].is_none_or(|(b, _)| beta[t][j] > b) {
                            best[j] = Some((beta[t][j], track.id));
                        }
                    }
                }
                for j in 0..d {
                    if let Some((b, id)) = best[j] {
                        let clutter = 1.0 - (0..self.tracks.len()).map(|t| beta[t][j]).sum::<f64>();
                        fate[j] = Some(if b >= clutter {
                            Fate::Updated(id)
                        } else {
                            Fate::Clutter(id)
                        });
                    }
                }
            }
        }
        // Without clutter every detection is of a target: the score's
        // ratio of target against clutter is infinite from the first, so
        // a track is confirmed as it starts (M of N counts as set).
        let sure = self.rules.management == Management::Score && self.rules.clutter_density == 0.0;
        let (status, score) = if sure {
            (Status::Confirmed, SCORE_CONFIRM)
        } else {
            (Status::Tentative, 0.0)
        };
        fate.into_iter()
            .zip(detections)
            .map(|(f, x)| f.unwrap_or_else(|| Fate::Started(self.start(start(x), status, score))))
            .collect()
    }

    /// Associate one peer's confirmed tracks (`theirs`, predicted to this
    /// step) with ours, track to track, and fuse or start each over the
    /// used states `0..dims` (module docs, "Peers' tracks").
    pub fn take(&mut self, theirs: &[Gaussian], dims: usize) -> Vec<Taken> {
        let gate = self.rules.gate;
        let cost: Vec<Vec<Option<f64>>> = self
            .tracks
            .iter()
            .map(|t| {
                theirs
                    .iter()
                    .map(|x| {
                        let d = mean_of(&t.g) - mean_of(x);
                        let s = filter::position_cov(&t.g.cov) + filter::position_cov(&x.cov);
                        distance(&d, &s).map(|x| x.0).filter(|d2| *d2 <= gate)
                    })
                    .collect()
            })
            .collect();
        let mut fate: Vec<Option<Taken>> = vec![None; theirs.len()];
        for (t, j) in gnn(&cost, theirs.len(), gate).into_iter().enumerate() {
            let Some(j) = j else { continue };
            let track = &mut self.tracks[t];
            // Both were checked positive definite; should round-off make
            // one fail, ours is kept.
            let (g, omega) =
                crate::fusion::intersect(&track.g, &theirs[j], dims).unwrap_or((track.g, 1.0));
            track.g = g;
            track.hit = true;
            if track.status == Status::Tentative {
                track.status = Status::Confirmed;
                track.score = track.score.max(SCORE_CONFIRM);
            }
            fate[j] = Some(Taken::Fused(track.id, omega));
        }
        fate.into_iter()
            .zip(theirs)
            .map(|(f, x)| {
                f.unwrap_or_else(|| {
                    Taken::Started(self.start(*x, Status::Confirmed, SCORE_CONFIRM))
                })
            })
            .collect()
    }

    /// A new track at `g`, updated at this step, with the next local id.
    fn start(&mut self, g: Gaussian, status: Status, score: f64) -> u32 {
        let id = self.next_id;
        self.next_id += 1;
        self.tracks.push(Track {
            id,
            g,
            status,
            slot: None,
            age: 0,
            hits: 0,
            quiet: 0,
            hit: true,
            score,
            best: score,
        });
        id
    }

    /// The step is over: count it for every track, confirm, delete, give
    /// newly confirmed tracks their slots. Returns the tracks deleted.
    pub fn conclude(&mut self) -> Vec<Track> {
        let (m, n) = self.rules.confirm;
        let mut gone = self.merge();
        let mut kept = Vec::with_capacity(self.tracks.len());
        for mut t in std::mem::take(&mut self.tracks) {
            t.age += 1;
            if t.hit {
                t.quiet = 0;
                if t.age <= n {
                    t.hits += 1;
                }
            } else {
                t.quiet += 1;
            }
            t.hit = false;
            t.best = t.best.max(t.score);
            let quiet = t.quiet >= self.rules.delete_after;
            let delete = match (self.rules.management, t.status) {
                (Management::MOfN, Status::Tentative) if t.hits >= m => {
                    t.status = Status::Confirmed;
                    false
                }
                // The steps left of its first N cannot make up the hits.
                (Management::MOfN, Status::Tentative) => t.hits + n.saturating_sub(t.age) < m,
                (Management::Score, Status::Tentative) if t.score >= SCORE_CONFIRM => {
                    t.status = Status::Confirmed;
                    false
                }
                (Management::Score, Status::Tentative) => t.score <= SCORE_DELETE,
                (Management::MOfN, Status::Confirmed) => quiet,
                (Management::Score, Status::Confirmed) => {
                    quiet || t.best - t.score >= SCORE_CONFIRM - SCORE_DELETE
                }
            };
            if delete {
                gone.push(t);
            } else {
                kept.push(t);
            }
        }
        self.tracks = kept;
        self.give_slots();
        gone
    }

    /// Two tracks of one target: their positions closer than the gate on
    /// the difference, Δpᵀ (P₁ + P₂)⁻¹ Δp ≤ γ. The younger (or the
    /// tentative one) is deleted; what updated it is in the other.
    fn merge(&mut self) -> Vec<Track> {
        let mut gone = Vec::new();
        let mut i = 0;
        while i < self.tracks.len() {
            let a = &self.tracks[i];
            let pa = Vec2::new(a.g.mean[0], a.g.mean[1]);
            let dup = (0..self.tracks.len()).find(|&j| {
                let b = &self.tracks[j];
                // b outranks a: confirmed where a is not, or as confirmed
                // and older.
                let better = (b.status == Status::Confirmed && a.status == Status::Tentative)
                    || (b.status == a.status && b.id < a.id);
                let d = pa - Vec2::new(b.g.mean[0], b.g.mean[1]);
                let s = filter::position_cov(&a.g.cov) + filter::position_cov(&b.g.cov);
                // A track started this step (age 0: confirmed at its
                // start without clutter) merges as a tentative one.
                let within = if a.status == Status::Tentative || a.age == 0 {
                    self.rules.gate
                } else {
                    MERGE_CONFIRMED
                };
                j != i && better && distance(&d, &s).is_some_and(|(d2, _)| d2 <= within)
            });
            if dup.is_some() {
                gone.push(self.tracks.remove(i));
            } else {
                i += 1;
            }
        }
        gone
    }

    fn give_slots(&mut self) {
        for i in 0..self.tracks.len() {
            if self.tracks[i].status != Status::Confirmed || self.tracks[i].slot.is_some() {
                continue;
            }
            let free =
                (0..self.rules.slots).find(|&s| self.tracks.iter().all(|t| t.slot != Some(s)));
            match free {
                Some(s) => self.tracks[i].slot = Some(s),
                None => return,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::{Cov, State};
    use crate::rng::{stream, uniform01};

    /// A track at (x, y) at rest, position variance 1 m² (the rest 100),
    /// and R = I: S = 2 I for every detection.
    fn at(x: f64, y: f64) -> Gaussian {
        let mut cov = Cov::identity() * 100.0;
        cov[(0, 0)] = 1.0;
        cov[(1, 1)] = 1.0;
        Gaussian {
            mean: State::from([x, y, 0.0, 0.0, 0.0, 0.0]),
            cov,
        }
    }

    fn det(x: f64, y: f64) -> Detection {
        Detection {
            sender: 0,
            z: Vec2::new(x, y),
            r: Mat2::identity(),
        }
    }

    fn rules(association: TrackerAssociation, confirm: (u64, u64)) -> TrackerRules {
        // Every test here counts M of N but the score's own.
        TrackerRules {
            association,
            management: Management::MOfN,
            gate: gate_threshold(0.99),
            gate_probability: 0.99,
            confirm,
            delete_after: 3,
            clutter_density: 1e-4,
            slots: 1,
        }
    }

    fn start(d: &Detection) -> Gaussian {
        at(d.z[0], d.z[1])
    }

    fn one(_: Vec2) -> f64 {
        0.9
    }

    /// A tentative track of ours with local id `id` at `g`.
    fn tentative(id: u32, g: Gaussian) -> Track {
        Track {
            id,
            g,
            status: Status::Tentative,
            slot: None,
            age: 1,
            hits: 1,
            quiet: 0,
            hit: false,
            score: 0.0,
            best: 0.0,
        }
    }

    /// `at` with the position variances `vx`, `vy`.
    fn spread(x: f64, y: f64, vx: f64, vy: f64) -> Gaussian {
        let mut g = at(x, y);
        g.cov[(0, 0)] = vx;
        g.cov[(1, 1)] = vy;
        g
    }

    #[test]
    fn without_clutter_a_scored_track_is_confirmed_as_it_starts() {
        // λ = 0: a detection cannot be false, so the score's ratio is
        // infinite from the first detection; with any clutter (or M of N)
        // the track starts tentative at 0.
        for (management, lambda, status, score) in [
            (Management::Score, 0.0, Status::Confirmed, SCORE_CONFIRM),
            (Management::Score, 1e-4, Status::Tentative, 0.0),
            (Management::MOfN, 0.0, Status::Tentative, 0.0),
        ] {
            let mut r = rules(TrackerAssociation::Gnn, (2, 3));
            r.management = management;
            r.clutter_density = lambda;
            let mut t = Tracker::new(r);
            assert_eq!(
                t.scan(&[det(0.0, 0.0)], true, &one, &start),
                vec![Fate::Started(0)]
            );
            assert_eq!((t.tracks[0].status, t.tracks[0].score), (status, score));
            // Two detections 2 m apart in one scan, no track yet: two
            // tracks start; at the step's end the younger merges into the
            // older, within γ on their difference (P = I each: d² = 4/2 =
            // 2 ≤ 9.21), as a tentative one does, though confirmed tracks
            // merge only within 1.
            let mut t = Tracker::new(r);
            t.scan(&[det(0.0, 0.0), det(2.0, 0.0)], true, &one, &start);
            assert_eq!(t.tracks.len(), 2);
            let gone = t.conclude();
            assert_eq!(gone.iter().map(|g| g.id).collect::<Vec<_>>(), [1]);
        }
    }

    #[test]
    fn a_peers_track_of_our_target_is_fused_into_ours_by_covariance_intersection() {
        // Ours at (0, 0), P_pos = diag(1, 4); theirs at (1, 1), diag(4, 1);
        // the other states alike (100). Difference: S = diag(5, 5), d² =
        // 1/5 + 1/5 = 0.4 ≤ γ(0.99) = 9.21: one target. The position trace
        // of CI, 1/(ω + (1−ω)/4) + 1/(ω/4 + (1−ω)), is symmetric about
        // ω = 1/2 and convex: ω = 1/2, P_pos⁻¹ = ½ diag(1, 1/4) + ½
        // diag(1/4, 1) = 0.625 I, P_pos = 1.6 I, and the mean P(½ P_b⁻¹ b)
        // = 1.6 · ½ · (1/4, 1) = (0.2, 0.8).
        let mut t = Tracker::new(rules(TrackerAssociation::Gnn, (3, 3)));
        t.tracks.push(tentative(4, spread(0.0, 0.0, 1.0, 4.0)));
        let taken = t.take(&[spread(1.0, 1.0, 4.0, 1.0)], 6);
        let [Taken::Fused(4, omega)] = taken[..] else {
            panic!("{taken:?}")
        };
        assert!((omega - 0.5).abs() < 1e-6, "{omega}");
        let g = &t.tracks[0].g;
        for (got, want) in [
            (g.mean[0], 0.2),
            (g.mean[1], 0.8),
            (g.cov[(0, 0)], 1.6),
            (g.cov[(1, 1)], 1.6),
            (g.cov[(0, 1)], 0.0),
        ] {
            assert!((got - want).abs() < 1e-5, "{got} vs {want}");
        }
        // One track, now confirmed (its peer confirmed it), updated.
        assert_eq!(t.tracks.len(), 1);
        assert_eq!(t.tracks[0].status, Status::Confirmed);
        t.conclude();
        assert_eq!(t.tracks[0].quiet, 0);
        assert_eq!(t.tracks[0].slot, Some(0));
    }

    #[test]
    fn a_peers_track_beyond_the_gate_starts_a_confirmed_track_of_ours() {
        // P_pos = I each: S = 2 I, d² = |Δ|²/2; the gate's edge at
        // |Δ| = √(2γ) = 4.292 (γ(0.99) = 9.210).
        let edge = (2.0 * gate_threshold(0.99)).sqrt();
        for (x, fused) in [(edge * (1.0 - 1e-9), true), (edge * (1.0 + 1e-9), false)] {
            let mut t = Tracker::new(rules(TrackerAssociation::Gnn, (3, 3)));
            t.tracks.push(tentative(0, at(0.0, 0.0)));
            t.next_id = 1;
            let taken = t.take(&[at(x, 0.0)], 6);
            if fused {
                assert!(matches!(taken[..], [Taken::Fused(0, _)]), "{taken:?}");
                assert_eq!(t.tracks.len(), 1);
            } else {
                assert_eq!(taken, vec![Taken::Started(1)]);
                assert_eq!(t.tracks.len(), 2);
                assert_eq!(t.tracks[1].status, Status::Confirmed);
                assert_eq!(t.tracks[1].g, at(x, 0.0));
                assert_eq!(t.tracks[0].status, Status::Tentative);
            }
        }
    }

    #[test]
    fn peers_tracks_pair_with_ours_by_least_total_distance() {
        // Ours at x = 0 and 10, theirs at 9 and 1 (P_pos = I each, S = 2 I):
        // 0–1 and 10–9 cost 0.5 each; 0–9 and 10–1 cost 40.5, beyond γ.
        let mut t = Tracker::new(rules(TrackerAssociation::Gnn, (3, 3)));
        t.tracks.push(tentative(0, at(0.0, 0.0)));
        t.tracks.push(tentative(1, at(10.0, 0.0)));
        let taken = t.take(&[at(9.0, 0.0), at(1.0, 0.0)], 6);
        assert!(
            matches!(taken[..], [Taken::Fused(1, _), Taken::Fused(0, _)]),
            "{taken:?}"
        );
        // Equal covariances: ω is any (the trace is flat), the mean between.
        assert!(t.tracks[0].g.mean[0] >= 0.0 && t.tracks[0].g.mean[0] <= 1.0);
        assert!(t.tracks[1].g.mean[0] >= 9.0 && t.tracks[1].g.mean[0] <= 10.0);
    }

    #[test]
    fn the_gate_is_the_chi_square_quantile_of_two_degrees_of_freedom() {
        // χ²₂ table values (e.g. NIST/SEMATECH e-Handbook, table 1.3.6.7.4):
        // 5.991 at 0.95, 9.210 at 0.99, 13.816 at 0.999.
        assert!((gate_threshold(0.95) - 5.991).abs() < 5e-4);
        assert!((gate_threshold(0.99) - 9.210).abs() < 5e-4);
        assert!((gate_threshold(0.999) - 13.816).abs() < 5e-4);
    }

    #[test]
    fn a_detection_on_the_gate_is_inside_and_just_beyond_it_starts_a_track() {
        // S = 2 I, so d² = |ν|²/2: the gate's edge is at |ν| = √(2γ).
        let edge = (2.0 * gate_threshold(0.99)).sqrt();
        for (r, inside) in [(edge * (1.0 - 1e-9), true), (edge * (1.0 + 1e-9), false)] {
            let mut t = Tracker::new(rules(TrackerAssociation::Gnn, (1, 1)));
            t.tracks.push(Track {
                id: 0,
                g: at(0.0, 0.0),
                status: Status::Confirmed,
                slot: Some(0),
                age: 5,
                hits: 1,
                quiet: 0,
                hit: false,
                score: 0.0,
                best: 0.0,
            });
            t.next_id = 1;
            let fate = t.scan(&[det(r, 0.0)], true, &one, &start);
            let want = if inside {
                Fate::Updated(0)
            } else {
                Fate::Started(1)
            };
            assert_eq!(fate, vec![want], "|ν| = {r}, edge {edge}");
        }
    }

    #[test]
    fn gnn_takes_the_least_total_distance_not_the_closest_pair_first() {
        // Tracks A at 0 and B at 1 (x axis); detections at 0.6 and 2.0.
        // d² = |ν|²/2. Closest pair first: B–0.6 (0.08) then A–2.0 (2.0),
        // total 2.08. Least total: A–0.6 (0.18) and B–2.0 (0.5), 0.68.
        let cost = vec![
            vec![Some(0.36 / 2.0), Some(4.0 / 2.0)],
            vec![Some(0.16 / 2.0), Some(1.0 / 2.0)],
        ];
        assert_eq!(gnn(&cost, 2, 9.21), vec![Some(0), Some(1)]);
        // A detection outside every gate goes to no track, and a track
        // whose only detection another takes goes without.
        let cost = vec![vec![Some(1.0), None], vec![Some(0.5), None]];
        assert_eq!(gnn(&cost, 2, 9.21), vec![None, Some(0)]);
        // Going without (γ) beats a pair dearer than γ? Never offered: a
        // pair beyond the gate is None. Two tracks, no detection.
        assert_eq!(gnn(&[vec![], vec![]], 0, 9.21), vec![None, None]);
    }

    #[test]
    fn jpda_probabilities_by_hand() {
        // One track, two detections: PDA, β_j = w_j / (miss + Σ w):
        // w = 2, 1, miss 0.5 → 2/3.5, 1/3.5, 0.5/3.5.
        let b = jpda(&[vec![Some(2.0), Some(1.0)]], &[0.5], 2);
        for (got, want) in b[0].iter().zip([2.0 / 3.5, 1.0 / 3.5, 0.5 / 3.5]) {
            assert!((got - want).abs() < 1e-15);
        }
        // Two tracks, one detection: events none 0.5·0.25 = 0.125, track 0
        // takes it 2·0.25 = 0.5, track 1 takes it 0.5·3 = 1.5 (sum 2.125).
        let b = jpda(&[vec![Some(2.0)], vec![Some(3.0)]], &[0.5, 0.25], 1);
        let want = [[0.5 / 2.125, 1.625 / 2.125], [1.5 / 2.125, 0.625 / 2.125]];
        for t in 0..2 {
            for j in 0..2 {
                assert!((b[t][j] - want[t][j]).abs() < 1e-15, "{t} {j}");
            }
        }
    }

    /// β by enumerating, for every detection, its origin (clutter or a
    /// track), keeping the maps that give no track two detections.
    fn brute(w: &[Vec<Option<f64>>], miss: &[f64], d: usize) -> Vec<Vec<f64>> {
        let t = w.len();
        let mut beta = vec![vec![0.0; d + 1]; t];
        let mut total = 0.0;
        let mut origin = vec![0usize; d]; // 0 clutter, 1 + track
        loop {
            let mut taken = vec![None; t];
            let mut ok = true;
            let mut p = 1.0;
            for (j, &o) in origin.iter().enumerate() {
                if o > 0 {
                    match (taken[o - 1], w[o - 1][j]) {
                        (None, Some(x)) => {
                            taken[o - 1] = Some(j);
                            p *= x;
                        }
                        _ => ok = false,
                    }
                }
            }
            if ok {
                for (tr, tk) in taken.iter().enumerate() {
                    if tk.is_none() {
                        p *= miss[tr];
                    }
                }
                total += p;
                for (tr, tk) in taken.iter().enumerate() {
                    beta[tr][tk.unwrap_or(d)] += p;
                }
            }
            // Next map, as a number in base t + 1.
            let mut i = 0;
            while i < d {
                origin[i] += 1;
                if origin[i] <= t {
                    break;
                }
                origin[i] = 0;
                i += 1;
            }
            if i == d {
                break;
            }
        }
        beta.iter()
            .map(|r| r.iter().map(|x| x / total).collect())
            .collect()
    }

    #[test]
    fn jpda_matches_brute_force_enumeration_of_joint_events() {
        let mut rng = stream(5, "jpda-test", 0);
        for case in 0..300 {
            let t = 1 + (uniform01(&mut rng) * 4.0) as usize;
            let d = (uniform01(&mut rng) * 5.0) as usize;
            let w: Vec<Vec<Option<f64>>> = (0..t)
                .map(|_| {
                    (0..d)
                        .map(|_| {
                            (uniform01(&mut rng) < 0.6).then(|| 0.01 + 5.0 * uniform01(&mut rng))
                        })
                        .collect()
                })
                .collect();
            let miss: Vec<f64> = (0..t).map(|_| 0.05 + 0.9 * uniform01(&mut rng)).collect();
            let (a, b) = (jpda(&w, &miss, d), brute(&w, &miss, d));
            for tr in 0..t {
                for j in 0..=d {
                    assert!(
                        (a[tr][j] - b[tr][j]).abs() < 1e-12,
                        "case {case}: {a:?} {b:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn with_one_r_the_mixture_is_the_textbook_pda_update() {
        // Bar-Shalom & Fortmann's PDA: x = x̄ + K ν, ν = Σ β_j ν_j;
        // P = β0 P̄ + (1 − β0) P_c + K (Σ β_j ν_j ν_jᵀ − ν νᵀ) Kᵀ,
        // P_c = P̄ − K S Kᵀ.
        let prior = at(1.0, 2.0);
        let r = Mat2::new(2.0, 0.3, 0.3, 1.0);
        let zs = [Vec2::new(1.5, 2.5), Vec2::new(0.2, 1.1)];
        let (b1, b2, b0) = (0.5, 0.3, 0.2);
        let updates: Vec<(f64, Gaussian)> = zs
            .iter()
            .zip([b1, b2])
            .map(|(z, b)| (b, filter::update(&prior, z, &r).unwrap()))
            .collect();
        let got = mixture(&prior, &updates, b0);
        let mut h = nalgebra::SMatrix::<f64, 2, 6>::zeros();
        h[(0, 0)] = 1.0;
        h[(1, 1)] = 1.0;
        let s = h * prior.cov * h.transpose() + r;
        let k = prior.cov * h.transpose() * s.try_inverse().unwrap();
        let nus: Vec<Vec2> = zs.iter().map(|z| z - h * prior.mean).collect();
        let nu = nus[0] * b1 + nus[1] * b2;
        let mean = prior.mean + k * nu;
        let pc = prior.cov - k * s * k.transpose();
        let spread = nus[0] * nus[0].transpose() * b1 + nus[1] * nus[1].transpose() * b2
            - nu * nu.transpose();
        let cov = prior.cov * b0 + pc * (1.0 - b0) + k * spread * k.transpose();
        assert!((got.mean - mean).norm() < 1e-9);
        assert!((got.cov - cov).norm() < 1e-9);
    }

    /// Steps a tracker of one track through hits (true) and misses.
    fn life(confirm: (u64, u64), hits: &[bool]) -> Vec<(Option<Status>, Vec<u32>)> {
        let mut t = Tracker::new(rules(TrackerAssociation::Gnn, confirm));
        hits.iter()
            .map(|&hit| {
                let scan = if hit { vec![det(0.0, 0.0)] } else { vec![] };
                t.scan(&scan, true, &one, &start);
                let gone = t.conclude().iter().map(|x| x.id).collect();
                (t.tracks.first().map(|x| x.status), gone)
            })
            .collect()
    }

    #[test]
    fn m_of_n_confirms_and_deletes_at_the_step_counts() {
        use Status::*;
        // 2 of 3: hit, miss, hit → confirmed at its third step.
        let l = life((2, 3), &[true, false, true]);
        assert_eq!(
            l.iter().map(|x| x.0).collect::<Vec<_>>(),
            [Some(Tentative), Some(Tentative), Some(Confirmed)]
        );
        // Hit, miss, miss: at the third step one hit of three, deleted then
        // (after the second it could still have made two).
        let l = life((2, 3), &[true, false, false]);
        assert_eq!(l[1], (Some(Tentative), vec![]));
        assert_eq!(l[2], (None, vec![0]));
        // 3 of 3: a first miss already makes it impossible.
        let l = life((3, 3), &[true, false]);
        assert_eq!(l[1], (None, vec![0]));
        // 1 of 1: confirmed at its first step; then delete-after = 3 misses
        // in a row delete it at the third, not before.
        let l = life((1, 1), &[true, false, false, false]);
        assert_eq!(l[0].0, Some(Confirmed));
        assert_eq!(l[2], (Some(Confirmed), vec![]));
        assert_eq!(l[3], (None, vec![0]));
        // A hit between misses restarts the count.
        let l = life((1, 1), &[true, false, false, true, false, false, false]);
        assert_eq!(l[5].1, Vec::<u32>::new());
        assert_eq!(l[6].1, vec![0]);
    }

    #[test]
    fn a_track_confirmed_while_every_slot_is_taken_waits_for_one() {
        // One slot; tracks at 0 and 100 m, both confirmed at once (1 of 1):
        // the first started has the slot. When it is deleted (3 steps
        // without), the other takes it.
        let mut t = Tracker::new(rules(TrackerAssociation::Gnn, (1, 1)));
        t.scan(&[det(0.0, 0.0), det(100.0, 0.0)], true, &one, &start);
        t.conclude();
        assert_eq!(
            t.tracks.iter().map(|x| x.slot).collect::<Vec<_>>(),
            [Some(0), None]
        );
        for _ in 0..3 {
            t.scan(&[det(100.0, 0.0)], true, &one, &start);
            t.conclude();
        }
        assert_eq!(t.tracks.len(), 1);
        assert_eq!((t.tracks[0].id, t.tracks[0].slot), (1, Some(0)));
    }

    #[test]
    fn scans_of_clutter_alone_confirm_nothing_with_two_of_three() {
        // Uniform clutter over a 1 km square, 5 per scan, no target: a
        // tentative track needs a second detection in its gate (|ν| ≤ 4.3 m
        // with S = 2 I) within three steps; at 5 / 10⁶ m² that happens for
        // about 5 · π · 4.3² / 10⁶ ≈ 3e-4 of tracks per later step.
        let mut rng = stream(9, "clutter-test", 0);
        let mut t = Tracker::new(rules(TrackerAssociation::Gnn, (2, 3)));
        let mut confirmed = 0;
        for _ in 0..200 {
            let scan: Vec<Detection> = (0..5)
                .map(|_| det(1000.0 * uniform01(&mut rng), 1000.0 * uniform01(&mut rng)))
                .collect();
            t.scan(&scan, true, &one, &start);
            t.conclude();
            confirmed += t
                .tracks
                .iter()
                .filter(|x| x.status == Status::Confirmed)
                .count();
        }
        assert_eq!(confirmed, 0);
    }

    #[test]
    fn two_tracks_inside_the_gate_on_their_difference_merge_into_the_older() {
        // P_pos = I each: Δpᵀ (2 I)⁻¹ Δp ≤ γ(0.99) = 9.21 for |Δp| ≤ 4.29 m.
        for (dx, kept) in [(4.2, vec![0]), (4.4, vec![0, 1]), (30.0, vec![0, 1])] {
            let mut t = Tracker::new(rules(TrackerAssociation::Gnn, (1, 1)));
            t.scan(&[det(0.0, 0.0), det(dx, 0.0)], true, &one, &start);
            let gone = t.conclude();
            assert_eq!(
                t.tracks.iter().map(|x| x.id).collect::<Vec<_>>(),
                kept,
                "{dx}"
            );
            assert_eq!(gone.len(), 2 - kept.len());
        }
        // Two confirmed tracks merge only within MERGE_CONFIRMED = 1:
        // |Δp|²/2 ≤ 1, |Δp| ≤ 1.414 m.
        for (dx, left) in [(1.4, 1), (1.5, 2)] {
            let mut t = Tracker::new(rules(TrackerAssociation::Gnn, (1, 1)));
            t.scan(&[det(0.0, 0.0), det(30.0, 0.0)], true, &one, &start);
            t.conclude();
            t.tracks[1].g = at(dx, 0.0);
            t.conclude();
            assert_eq!(t.tracks.len(), left, "{dx}");
        }
        // A confirmed track outranks an older tentative one.
        let mut t = Tracker::new(rules(TrackerAssociation::Gnn, (2, 3)));
        t.scan(&[det(0.0, 0.0)], true, &one, &start);
        t.conclude();
        t.tracks[0].status = Status::Tentative;
        t.tracks.push(Track {
            id: 7,
            g: at(1.0, 0.0),
            status: Status::Confirmed,
            slot: Some(0),
            age: 3,
            hits: 3,
            quiet: 0,
            hit: true,
            score: 0.0,
            best: 0.0,
        });
        let gone = t.conclude();
        assert_eq!((gone[0].id, t.tracks[0].id), (0, 7));
    }
}

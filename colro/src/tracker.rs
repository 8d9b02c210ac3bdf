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
//! * **M of N**: a tentative track is confirmed once M of its first N steps
//!   updated it, and deleted as soon as it no longer can; a confirmed track
//!   is deleted after `delete-after` steps in a row without an update.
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
    for j in 0..detections {
        let mut first = None;
        for t in 0..tracks {
            if w[t][j].is_some() {
                match first {
                    None => first = Some(t),
                    Some(f) => {
                        let (a, b) = (root(&mut group, f), root(&mut group, t));
                        group[a.max(b)] = a.min(b);
                    }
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
    /// (M, N).
    pub confirm: (u64, u64),
    pub delete_after: u64,
    /// λ, false detections per m² per scan (JPDA; at least [`LEAST_CLUTTER`]).
    pub clutter_density: f64,
    /// The picture's slots.
    pub slots: usize,
}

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
    /// the scan's sensor's detection probability of a track, `start` the
    /// first estimate of a track a detection starts.
    pub fn scan(
        &mut self,
        detections: &[Detection],
        pd: &dyn Fn(&Gaussian) -> f64,
        start: &dyn Fn(&Detection) -> Gaussian,
    ) -> Vec<Fate> {
        let d = detections.len();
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
                    if let Some(j) = j {
                        let x = &detections[j];
                        let track = &mut self.tracks[t];
                        track.g = filter::update(&track.g, &x.z, &x.r)
                            .expect("a detection is validated before it is associated");
                        track.hit = true;
                        fate[j] = Some(Fate::Updated(track.id));
                    }
                }
            }
            TrackerAssociation::Jpda => {
                let lambda = self.rules.clutter_density.max(LEAST_CLUTTER);
                let pds: Vec<f64> = self.tracks.iter().map(|t| pd(&t.g)).collect();
                let w: Vec<Vec<Option<f64>>> = pairs
                    .iter()
                    .zip(&pds)
                    .map(|(r, p)| r.iter().map(|x| x.map(|(_, n)| p * n / lambda)).collect())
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
        fate.into_iter()
            .zip(detections)
            .map(|(f, x)| {
                f.unwrap_or_else(|| {
                    let id = self.next_id;
                    self.next_id += 1;
                    self.tracks.push(Track {
                        id,
                        g: start(x),
                        status: Status::Tentative,
                        slot: None,
                        age: 0,
                        hits: 0,
                        quiet: 0,
                        hit: true,
                    });
                    Fate::Started(id)
                })
            })
            .collect()
    }

    /// The step is over: count it for every track, confirm, delete, give
    /// newly confirmed tracks their slots. Returns the tracks deleted.
    pub fn conclude(&mut self) -> Vec<Track> {
        let (m, n) = self.rules.confirm;
        let mut gone = Vec::new();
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
            let delete = match t.status {
                Status::Tentative if t.hits >= m => {
                    t.status = Status::Confirmed;
                    false
                }
                // The steps left of its first N cannot make up the hits.
                Status::Tentative => t.hits + n.saturating_sub(t.age) < m,
                Status::Confirmed => t.quiet >= self.rules.delete_after,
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

    fn give_slots(&mut self) {
        for i in 0..self.tracks.len() {
            if self.tracks[i].status != Status::Confirmed || self.tracks[i].slot.is_some() {
                continue;
            }
            let free = (0..self.rules.slots).find(|&s| self.tracks.iter().all(|t| t.slot != Some(s)));
            match free {
                Some(s) => self.tracks[i].slot = Some(s),
                None => return,
            }
        }
    }
}

//! How well each UAV knows every target, not only those it follows
//! (docs/traces.md, "Summary"): GOSPA per agent ([`crate::gospa`]), over
//! every step and over the steps at which the target could have reached
//! it; the swarm estimate of each target; the position NEES.
//!
//! * *Follower* of target l at step k: an agent whose record at k lists l
//!   in its assignment (`assignment.targets`); with one target, every
//!   agent with a record at k.
//! * *Radio path*: the agents with a record at k, an edge between two of
//!   them within `uav.r-comm` of each other at their recorded positions;
//!   target l is *connected* for agent i at k when some follower of l is
//!   in i's component (i itself, when it follows l). This is the geometry
//!   alone, whatever the links and whatever the mode: the steps at which
//!   a picture of l could have reached i over the radio.
//! * `gospa`: per agent, at each step it has a record, GOSPA between the
//!   true positions of every target that exists and all its estimates (of
//!   those targets, of targets gone, false tracks), averaged over those
//!   steps (the parts too: their mean, m²).
//!   `gospa_connected`: the same with truth and estimates restricted to
//!   the targets connected for it at that step, over the steps with at
//!   least one.
//! * Swarm estimate of target l at k: the estimate of the agent with the
//!   least trace(P_pos) of l at k (the most-informed UAV; ties to the lower
//!   id). `swarm_gospa` is GOSPA of these against truth, per step.
//! * `mean_nees_position`: (p̂ − p)ᵀ P_pos⁻¹ (p̂ − p), averaged over the
//!   agent's estimates from step [`NEES_FROM`] on (2 for a consistent
//!   filter: the position has two dimensions).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::gospa::{self, Gospa};
use crate::linalg::{Mat2, Vec2};
use crate::trace::{AgentRecord, TruthRecord};

/// The first step whose estimates count in the NEES: the filters have
/// converged from their first fix by then.
pub const NEES_FROM: u64 = 30;

/// GOSPA averaged over steps.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GospaStats {
    /// Mean of the per-step GOSPA distance, m.
    pub mean_m: f64,
    /// Means of its parts (each per step in m², adding up to the step's
    /// distance squared).
    pub localisation_m2: f64,
    pub missed_m2: f64,
    pub false_m2: f64,
    /// Steps averaged over.
    pub steps: u64,
}

#[derive(Clone, Default)]
struct GospaAcc {
    sum: f64,
    loc: f64,
    missed: f64,
    false_: f64,
    steps: u64,
}

impl GospaAcc {
    fn add(&mut self, g: Gospa) {
        self.sum += g.distance;
        self.loc += g.localisation;
        self.missed += g.missed;
        self.false_ += g.false_;
        self.steps += 1;
    }
    fn stats(&self) -> Option<GospaStats> {
        let n = self.steps as f64;
        (self.steps > 0).then(|| GospaStats {
            mean_m: self.sum / n,
            localisation_m2: self.loc / n,
            missed_m2: self.missed / n,
            false_m2: self.false_ / n,
            steps: self.steps,
        })
    }
}

/// One agent's picture of the targets over a run.
#[derive(Clone, Debug, PartialEq)]
pub struct Picture {
    pub gospa: Option<GospaStats>,
    pub gospa_connected: Option<GospaStats>,
    /// Per target id: the steps at which it was connected for this agent.
    pub connected_steps: Vec<u64>,
    pub mean_nees_position: Option<f64>,
    /// The estimates that NEES averages over.
    pub nees_count: u64,
}

/// The position estimate and its covariance an agent record holds of
/// target `id` (None before its first fix).
fn estimate(r: &AgentRecord, id: u32) -> Option<(Vec2, Mat2)> {
    let t = r.targets.iter().find(|t| t.id == id)?;
    let (mean, cov) = (t.mean.as_ref()?, t.cov.as_ref()?);
    Some((
        Vec2::new(mean[0], mean[1]),
        Mat2::new(cov[0], cov[1], cov[6], cov[7]),
    ))
}

/// The targets (bit = id) agent record `r` follows at its step.
fn follows(r: &AgentRecord, m: usize) -> u64 {
    match &r.assignment {
        Some(a) => a.targets.iter().fold(0, |s, &l| s | 1 << l),
        None if m == 1 => 1,
        None => 0,
    }
}

/// Component labels of the agents at `at` (index into it) under edges
/// within `range`: the lowest index of each one's component.
fn components(at: &[(usize, Vec2)], range: f64) -> Vec<usize> {
    let mut label: Vec<usize> = (0..at.len()).collect();
    // Propagate the least label along edges until nothing changes: n is
    // small (a record per agent), and this needs no union-find.
    loop {
        let mut changed = false;
        for a in 0..at.len() {
            for b in 0..at.len() {
                if (at[a].1 - at[b].1).norm() <= range && label[b] < label[a] {
                    label[a] = label[b];
                    changed = true;
                }
            }
        }
        if !changed {
            return label;
        }
    }
}

/// GOSPA of record `r`'s picture against truth `t` of its step: every
/// target that exists against all its estimates, those of no target that
/// exists (one that vanished, a false track) false ones.
fn step_gospa(t: &TruthRecord, r: &AgentRecord) -> Gospa {
    let xs: Vec<Vec2> = t
        .targets
        .iter()
        .map(|x| Vec2::new(x.state[0], x.state[1]))
        .collect();
    // Those of the targets in truth's order, then the others in the
    // record's.
    let exists = |id: u32| t.targets.iter().any(|x| x.id == id);
    let ys: Vec<Vec2> = t
        .targets
        .iter()
        .map(|x| x.id)
        .chain(r.targets.iter().map(|e| e.id).filter(|&id| !exists(id)))
        .filter_map(|id| estimate(r, id).map(|(p, _)| p))
        .collect();
    gospa::gospa(&xs, &ys, gospa::C, gospa::P)
}

/// Every agent's [`Picture`], `m` targets (ids 0..m), radio range `r_comm`.
pub fn pictures(
    m: usize,
    r_comm: f64,
    truth: &[TruthRecord],
    agents: &[Vec<AgentRecord>],
) -> Vec<Picture> {
    let n = agents.len();
    let mut all = vec![GospaAcc::default(); n];
    let mut conn = vec![GospaAcc::default(); n];
    let mut connected_steps = vec![vec![0u64; m]; n];
    let mut nees = vec![(0.0, 0u64); n];
    // Each step's records, by agent.
    let mut by_k: BTreeMap<u64, Vec<(usize, &AgentRecord)>> = BTreeMap::new();
    for (i, recs) in agents.iter().enumerate() {
        for r in recs {
            by_k.entry(r.k).or_default().push((i, r));
        }
    }
    for (&k, recs) in &by_k {
        let Some(t) = truth.get(k as usize).filter(|t| t.k == k) else {
            continue;
        };
        let at: Vec<(usize, Vec2)> = recs
            .iter()
            .map(|(i, r)| (*i, Vec2::from(r.position)))
            .collect();
        let label = components(&at, r_comm);
        // Per component label, the targets some member follows.
        let mut followed = vec![0u64; recs.len()];
        for (a, (_, r)) in recs.iter().enumerate() {
            followed[label[a]] |= follows(r, m);
        }
        for (a, &(i, r)) in recs.iter().enumerate() {
            let reach = followed[label[a]];
            let (mut cx, mut cy) = (vec![], vec![]);
            for x in &t.targets {
                let p = Vec2::new(x.state[0], x.state[1]);
                let on = reach >> x.id & 1 == 1;
                if on {
                    cx.push(p);
                    if let Some(c) = connected_steps[i].get_mut(x.id as usize) {
                        *c += 1;
                    }
                }
                if let Some((e, cov)) = estimate(r, x.id) {
                    if on {
                        cy.push(e);
                    }
                    if k >= NEES_FROM
                        && let Some(inv) = cov.try_inverse()
                    {
                        let d = e - p;
                        nees[i].0 += (d.transpose() * inv * d)[(0, 0)];
                        nees[i].1 += 1;
                    }
                }
            }
            all[i].add(step_gospa(t, r));
            if !cx.is_empty() {
                conn[i].add(gospa::gospa(&cx, &cy, gospa::C, gospa::P));
            }
        }
    }
    (0..n)
        .map(|i| Picture {
            gospa: all[i].stats(),
            gospa_connected: conn[i].stats(),
            connected_steps: connected_steps[i].clone(),
            mean_nees_position: (nees[i].1 > 0).then(|| nees[i].0 / nees[i].1 as f64),
            nees_count: nees[i].1,
        })
        .collect()
}

/// Each agent's GOSPA over every target, with its parts, at each step it
/// has a record and truth has the step (the per-step values [`pictures`]'
/// `gospa` averages): `(k, GOSPA)`.
pub fn gospa_parts_by_step(
    truth: &[TruthRecord],
    agents: &[Vec<AgentRecord>],
) -> Vec<Vec<(u64, Gospa)>> {
    agents
        .iter()
        .map(|recs| {
            recs.iter()
                .filter_map(|r| {
                    let t = truth.get(r.k as usize).filter(|t| t.k == r.k)?;
                    Some((r.k, step_gospa(t, r)))
                })
                .collect()
        })
        .collect()
}

/// [`gospa_parts_by_step`]'s distances alone: `(k, distance)`.
pub fn gospa_by_step(truth: &[TruthRecord], agents: &[Vec<AgentRecord>]) -> Vec<Vec<(u64, f64)>> {
    gospa_parts_by_step(truth, agents)
        .into_iter()
        .map(|s| s.into_iter().map(|(k, g)| (k, g.distance)).collect())
        .collect()
}

/// A run's followers against a baseline run of the same truth (e.g. the
/// centralized benchmark of the same launch file and seed), at the run's
/// follower slots: the agent-step-target triples at which the run's agent
/// followed the target ([`pictures`]' doc) and both runs' agent had an
/// estimate of it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Followers {
    pub slots: u64,
    /// sqrt(mean |p̂ − p|²) over the slots, the run's and the baseline's.
    pub rmse_m: f64,
    pub baseline_rmse_m: f64,
}

/// [`Followers`] of `run` against `baseline` over `truth` (`m` targets),
/// or None without a slot.
pub fn followers_against(
    m: usize,
    truth: &[TruthRecord],
    run: &[Vec<AgentRecord>],
    baseline: &[Vec<AgentRecord>],
) -> Option<Followers> {
    let (mut sq, mut sq_b, mut slots) = (0.0, 0.0, 0u64);
    for (recs, base) in run.iter().zip(baseline) {
        let base: BTreeMap<u64, &AgentRecord> = base.iter().map(|r| (r.k, r)).collect();
        for r in recs {
            let (Some(t), Some(b)) = (
                truth.get(r.k as usize).filter(|t| t.k == r.k),
                base.get(&r.k),
            ) else {
                continue;
            };
            let follows = follows(r, m);
            for x in t.targets.iter().filter(|x| follows >> x.id & 1 == 1) {
                let p = Vec2::new(x.state[0], x.state[1]);
                if let (Some((e, _)), Some((eb, _))) = (estimate(r, x.id), estimate(b, x.id)) {
                    sq += (e - p).norm_squared();
                    sq_b += (eb - p).norm_squared();
                    slots += 1;
                }
            }
        }
    }
    (slots > 0).then(|| Followers {
        slots,
        rmse_m: (sq / slots as f64).sqrt(),
        baseline_rmse_m: (sq_b / slots as f64).sqrt(),
    })
}

/// The swarm's estimate of each target at each step ([`pictures`]' doc):
/// per target id the RMSE of the most-informed UAV's estimates (NaN if no
/// agent ever had one), and GOSPA of those estimates against truth over
/// the steps.
pub fn swarm(
    m: usize,
    truth: &[TruthRecord],
    agents: &[Vec<AgentRecord>],
) -> (Vec<f64>, Option<GospaStats>) {
    let mut by_k: BTreeMap<u64, Vec<&AgentRecord>> = BTreeMap::new();
    for recs in agents {
        for r in recs {
            by_k.entry(r.k).or_default().push(r);
        }
    }
    let mut sq = vec![(0.0, 0u64); m];
    let mut acc = GospaAcc::default();
    for (&k, recs) in &by_k {
        let Some(t) = truth.get(k as usize).filter(|t| t.k == k) else {
            continue;
        };
        let (mut xs, mut ys) = (vec![], vec![]);
        for x in &t.targets {
            let p = Vec2::new(x.state[0], x.state[1]);
            xs.push(p);
            // Records are in agent order: the strict `<` keeps the lower id.
            let best = recs.iter().filter_map(|r| estimate(r, x.id)).fold(
                None,
                |b: Option<(Vec2, f64)>, (e, c)| {
                    let tr = c.trace();
                    match b {
                        Some((_, btr)) if btr <= tr => b,
                        _ => Some((e, tr)),
                    }
                },
            );
            if let Some((e, _)) = best {
                ys.push(e);
                if let Some(s) = sq.get_mut(x.id as usize) {
                    s.0 += (e - p).norm_squared();
                    s.1 += 1;
                }
            }
        }
        acc.add(gospa::gospa(&xs, &ys, gospa::C, gospa::P));
    }
    let rmse = sq
        .iter()
        .map(|&(s, c)| {
            if c > 0 {
                (s / c as f64).sqrt()
            } else {
                f64::NAN
            }
        })
        .collect();
    (rmse, acc.stats())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trace::{AssignmentRecord, TargetRecord, TruthTarget};

    /// A real record of the three-UAV run, re-dressed: at step `k`, at
    /// `at`, following `follows`, with estimates (id, mean, isotropic
    /// variance) of the targets it knows.
    fn record(k: u64, at: [f64; 2], follows: &[u32], est: &[(u32, [f64; 2], f64)]) -> AgentRecord {
        let settings = crate::settings::parse(
            "p.toml",
            crate::step::agent::tests::LAUNCH,
            &["steps=1".into()],
        )
        .unwrap();
        let sink = crate::inproc::collect(
            &settings,
            1,
            crate::step::WireSizes {
                share: 64,
                track: 0,
            },
        );
        let mut r = sink.agents[0][0].clone();
        r.k = k;
        r.position = at;
        r.targets = est
            .iter()
            .map(|&(id, m, var)| {
                let mut cov = vec![0.0; 36];
                cov[0] = var;
                cov[7] = var;
                TargetRecord {
                    id,
                    prior_mean: None,
                    prior_cov: None,
                    mean: Some(vec![m[0], m[1], 0.0, 0.0, 0.0, 0.0]),
                    cov: Some(cov),
                }
            })
            .collect();
        r.assignment = Some(AssignmentRecord {
            clusters: vec![],
            centroids: vec![],
            costs: vec![],
            chosen: vec![],
            targets: follows.to_vec(),
            cost: 0.0,
            anchor: false,
            repaired: vec![],
            held: vec![],
            kept: vec![],
            peer_plans: vec![],
        });
        r
    }

    fn truth_at(k: u64) -> Vec<TruthRecord> {
        let at = |id, x: f64| TruthTarget {
            id,
            state: [x, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        (0..=k)
            .map(|k| TruthRecord {
                k,
                targets: vec![at(0, 0.0), at(1, 5000.0)],
            })
            .collect()
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9 * b.abs().max(1.0)
    }

    #[test]
    fn an_estimate_of_a_target_that_does_not_exist_is_a_false_one() {
        // Truth at k: targets 0 and 1 (at (0, 0) and (5000, 0)). The agent
        // estimates 0 at (3, 4), 1 exactly, and 2 — which exists at no
        // step (vanished, or a false track relabelled past the targets) —
        // at (100, 100): localisation 25, false 100²/2 = 5000, so GOSPA
        // √5025; without the false one it was 5 m.
        let k = 3;
        let agents = vec![vec![record(
            k,
            [0.0, 0.0],
            &[0, 1],
            &[
                (0, [3.0, 4.0], 4.0),
                (1, [5000.0, 0.0], 4.0),
                (2, [100.0, 100.0], 4.0),
            ],
        )]];
        let p = pictures(2, 2000.0, &truth_at(k), &agents);
        let g = p[0].gospa.unwrap();
        assert!(
            close(g.false_m2, 5000.0) && close(g.localisation_m2, 25.0),
            "{g:?}"
        );
        assert!(close(g.mean_m, 5025f64.sqrt()));
        // Connected GOSPA is of the targets followed alone: 5 m.
        assert!(close(p[0].gospa_connected.unwrap().mean_m, 5.0));
    }

    #[test]
    fn pictures_by_hand() {
        // Targets 0 at (0, 0) and 1 at (5000, 0); r-comm 2000 m. Agents 0
        // at (0, 100) following 0 and 1 at (1500, 0) following nothing
        // are one radio component, which reaches target 0 only; agent 2
        // at (9000, 0), 7500 m from 1, follows 1 alone.
        let k = NEES_FROM;
        let agents = vec![
            vec![record(
                k,
                [0.0, 100.0],
                &[0],
                &[(0, [3.0, 4.0], 4.0), (1, [5000.0, 30.0], 4.0)],
            )],
            vec![record(k, [1500.0, 0.0], &[], &[])],
            vec![record(k, [9000.0, 0.0], &[1], &[(1, [5006.0, 8.0], 1.0)])],
        ];
        let truth = truth_at(k);
        let p = pictures(2, 2000.0, &truth, &agents);
        let g = |i: usize| p[i].gospa.unwrap();
        let c = |i: usize| p[i].gospa_connected.unwrap();
        // Agent 0: errors 5 and 30 m: √(25 + 900); connected to target 0
        // alone: 5 m.
        assert!(close(g(0).mean_m, 925f64.sqrt()) && close(c(0).mean_m, 5.0));
        assert!(close(g(0).localisation_m2, 925.0) && g(0).missed_m2 == 0.0);
        assert_eq!(p[0].connected_steps, vec![1, 0]);
        // Agent 1 knows nothing: both missed, √(2 · 100²/2) = 100 m; its
        // component reaches target 0, which it misses: √5000.
        assert!(close(g(1).mean_m, 100.0) && close(c(1).mean_m, 5000f64.sqrt()));
        assert_eq!(p[1].connected_steps, vec![1, 0]);
        // Agent 2: target 1 at √(36 + 64) = 10 m, target 0 missed:
        // √(100 + 5000); connected to target 1 alone: 10 m.
        assert!(close(g(2).mean_m, 5100f64.sqrt()) && close(c(2).mean_m, 10.0));
        assert!(close(g(2).missed_m2, 5000.0));
        assert_eq!(p[2].connected_steps, vec![0, 1]);
        // NEES at k = 30, P_pos = 4 I: agent 0's errors² 25 and 900 over
        // 4, averaged: (6.25 + 225) / 2; agent 2: 100 / 1.
        assert!(close(
            p[0].mean_nees_position.unwrap(),
            (6.25 + 225.0) / 2.0
        ));
        assert!(close(p[2].mean_nees_position.unwrap(), 100.0));
        assert_eq!(p[1].mean_nees_position, None);
        // The swarm estimate: target 0 only agent 0 knows (5 m); target 1
        // agent 2's (trace 2 < 8): 10 m. GOSPA √(25 + 100).
        let (rmse, sg) = swarm(2, &truth, &agents);
        assert!(close(rmse[0], 5.0) && close(rmse[1], 10.0), "{rmse:?}");
        assert!(close(sg.unwrap().mean_m, 125f64.sqrt()));
    }

    #[test]
    fn the_step_series_is_what_the_mean_averages() {
        // The by-hand pictures' run: one step each, so each agent's series
        // is its one value, the mean of `pictures`.
        let k = 3;
        let agents = vec![
            vec![record(k, [0.0, 100.0], &[0], &[(0, [3.0, 4.0], 4.0)])],
            vec![record(k, [1500.0, 0.0], &[], &[])],
        ];
        let truth = truth_at(k);
        let series = gospa_by_step(&truth, &agents);
        let p = pictures(2, 2000.0, &truth, &agents);
        for (s, pic) in series.iter().zip(&p) {
            assert_eq!(s.len(), 1);
            assert_eq!(s[0].0, k);
            assert!(close(s[0].1, pic.gospa.unwrap().mean_m));
        }
        // Agent 0: 5 m and target 1 missed: √(25 + 5000).
        assert!(close(series[0][0].1, 5025f64.sqrt()));
    }

    #[test]
    fn the_parts_at_each_step_by_hand() {
        // Truth: at k = 0 target 0 at (0, 0) and target 1 at (5000, 0); at
        // k = 1 target 0 alone (1 vanished). c = 100 m, c²/2 = 5000.
        let at = |id, x: f64| TruthTarget {
            id,
            state: [x, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        let truth = vec![
            TruthRecord {
                k: 0,
                targets: vec![at(0, 0.0), at(1, 5000.0)],
            },
            TruthRecord {
                k: 1,
                targets: vec![at(0, 0.0)],
            },
        ];
        let agents = vec![
            vec![
                // k = 0: 0 at (3, 4), 25; 1 at (5006, 8), 36 + 64 = 100.
                // Localisation 125, nothing missed or false: √125.
                record(
                    0,
                    [0.0, 0.0],
                    &[0],
                    &[(0, [3.0, 4.0], 1.0), (1, [5006.0, 8.0], 1.0)],
                ),
                // k = 1: 0 at (0, 6), 36; the estimates of 1 (gone) and 2
                // (never was) are false: 2 · 5000. √10036.
                record(
                    1,
                    [0.0, 0.0],
                    &[0],
                    &[
                        (0, [0.0, 6.0], 1.0),
                        (1, [5000.0, 0.0], 1.0),
                        (2, [300.0, 0.0], 1.0),
                    ],
                ),
            ],
            vec![
                // k = 0: its one estimate is 150 m from target 0, beyond c:
                // both targets missed (10000) and the estimate false
                // (5000): √15000.
                record(0, [0.0, 0.0], &[], &[(0, [150.0, 0.0], 1.0)]),
                // k = 2: truth has no such step; left out.
                record(2, [0.0, 0.0], &[], &[(0, [0.0, 0.0], 1.0)]),
            ],
        ];
        let parts = gospa_parts_by_step(&truth, &agents);
        let want = [
            vec![(0, 125.0, 0.0, 0.0), (1, 36.0, 0.0, 10000.0)],
            vec![(0, 0.0, 10000.0, 5000.0)],
        ];
        for (got, want) in parts.iter().zip(&want) {
            assert_eq!(got.len(), want.len());
            for (&(k, g), &(wk, loc, missed, false_)) in got.iter().zip(want) {
                assert_eq!(k, wk);
                assert!(close(g.localisation, loc), "k {k}: {g:?}");
                assert!(
                    close(g.missed, missed) && close(g.false_, false_),
                    "k {k}: {g:?}"
                );
                assert!(
                    close(g.distance, (loc + missed + false_).sqrt()),
                    "k {k}: {g:?}"
                );
            }
        }
        // The distances are gospa_by_step's, and their mean the picture's.
        let by_step = gospa_by_step(&truth, &agents);
        for (d, p) in by_step.iter().zip(&parts) {
            let ds: Vec<(u64, f64)> = p.iter().map(|&(k, g)| (k, g.distance)).collect();
            assert_eq!(d, &ds);
        }
        let g = pictures(3, 2000.0, &truth, &agents)[0].gospa.unwrap();
        assert!(
            close(g.mean_m, (125f64.sqrt() + 10036f64.sqrt()) / 2.0),
            "{g:?}"
        );
        assert!(
            close(g.localisation_m2, 80.5) && close(g.false_m2, 5000.0),
            "{g:?}"
        );
    }

    #[test]
    fn followers_are_scored_at_the_runs_slots_in_both_runs() {
        // The run: agent 0 follows target 0 (error 5), agent 2 target 1
        // (error 10); agent 1 follows nothing. The baseline's agents have
        // errors 1 (agent 0, target 0) and 2 (agent 2, target 1) there —
        // and an estimate of everything else, which does not count. Slots
        // 2: RMSE √((25 + 100)/2), baseline √((1 + 4)/2).
        let k = 0;
        let run = vec![
            vec![record(
                k,
                [0.0, 0.0],
                &[0],
                &[(0, [3.0, 4.0], 1.0), (1, [5000.0, 50.0], 1.0)],
            )],
            vec![record(k, [0.0, 0.0], &[], &[(0, [0.0, 90.0], 1.0)])],
            vec![record(k, [0.0, 0.0], &[1], &[(1, [5006.0, 8.0], 1.0)])],
        ];
        let all = |e0: [f64; 2], e1: [f64; 2]| {
            vec![record(
                k,
                [0.0, 0.0],
                &[0, 1],
                &[(0, e0, 1.0), (1, e1, 1.0)],
            )]
        };
        let baseline = vec![
            all([1.0, 0.0], [5000.0, 40.0]),
            all([0.0, 7.0], [5000.0, 7.0]),
            all([0.0, 30.0], [5000.0, 2.0]),
        ];
        let f = followers_against(2, &truth_at(k), &run, &baseline).unwrap();
        assert_eq!(f.slots, 2);
        assert!(close(f.rmse_m, (125.0f64 / 2.0).sqrt()), "{f:?}");
        assert!(close(f.baseline_rmse_m, (5.0f64 / 2.0).sqrt()), "{f:?}");
        // No follower, no slot.
        let idle = vec![vec![record(k, [0.0, 0.0], &[], &[(0, [0.0, 0.0], 1.0)])]];
        assert_eq!(
            followers_against(2, &truth_at(k), &idle, &baseline[..1]),
            None
        );
    }

    #[test]
    fn a_chain_of_radio_links_connects_and_a_gap_does_not() {
        // Agents 1500 m apart in a line reach each other hop by hop within
        // 2000 m: agent 0 is connected to target 1, followed by agent 3
        // 4500 m away. Moved 2001 m apart they are not.
        let k = 0;
        let line = |gap: f64| -> Vec<Vec<AgentRecord>> {
            (0..4)
                .map(|i| {
                    let follows: &[u32] = if i == 3 { &[1] } else { &[0] };
                    vec![record(k, [gap * i as f64, 0.0], follows, &[])]
                })
                .collect()
        };
        let p = pictures(2, 2000.0, &truth_at(k), &line(1500.0));
        assert_eq!(p[0].connected_steps, vec![1, 1]);
        let p = pictures(2, 2000.0, &truth_at(k), &line(2001.0));
        assert_eq!(p[0].connected_steps, vec![1, 0]);
        assert_eq!(p[3].connected_steps, vec![0, 1]);
    }
}

//! Run metrics: the traces joined with truth (what `summary.json` holds).
//!
//! * `rmse_position_m` = sqrt(mean over steps of |p̂ − p|²), over the steps at
//!   which the agent had an estimate (pooled over agents in `totals`).
//! * `mean_trace_position_m2` = mean of trace(P_pos) after fusion.
//! * `link_duty` = active link-steps / possible link-steps: per agent over its
//!   n−1 links, in `totals` over the n(n−1)/2 undirected links.
//! * `energy_used` = battery spent on messages (link-cost units).
//! * `link_requests`, `links_granted`: link requests in the beacons, and
//!   those that became active links at their step. Under the default
//!   `link-rule = "either"` a request in range and paid for is granted;
//!   under `"both"` a peer must request the link too, so the ratio says how
//!   much of what was planned happened (docs/model.md, "Links that come
//!   true").
//! * `min_separation_m`, `separation_violations`: the closest approach of
//!   any two UAVs (inside steps too), and the pair-steps under d_safe;
//!   `safety_bound`, `safety_unmet`: agent-steps the safety layer changed
//!   the command, or could not meet a pair's demand (docs/model.md,
//!   "Collision freedom").
//! * planner `median_us` / `p99_us`: wall time of the planner call (from the
//!   timing files — the only nondeterministic numbers of a run);
//!   `deadline_misses`: decisions cut short by `planner.deadline-ms`.

pub mod picture;
pub mod relabel;

/// JSON holds a NaN (a mean of nothing) as `null`: these read it back as
/// NaN, so a summary colro wrote reads back whole.
pub mod null_nan {
    use serde::{Deserialize, Deserializer};

    /// A number, or NaN for `null`.
    pub fn f64<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }

    /// Numbers, each NaN for `null`.
    pub fn vec<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Ok(Vec::<Option<f64>>::deserialize(d)?
            .into_iter()
            .map(|x| x.unwrap_or(f64::NAN))
            .collect())
    }
}

use serde::{Deserialize, Serialize};

pub use picture::GospaStats;

use crate::linalg::Vec2;
use crate::settings::Settings;
use crate::trace::{AgentRecord, TruthRecord};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlannerStats {
    pub name: String,
    pub median_us: f64,
    pub p99_us: f64,
    pub mean_evaluations: f64,
    /// Decisions the wall-clock deadline cut short (`planner.deadline-ms`,
    /// realtime runs only; 0 without a deadline).
    #[serde(default)]
    pub deadline_misses: u64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentStats {
    pub id: u32,
    pub steps: u64,
    #[serde(deserialize_with = "null_nan::f64")]
    pub rmse_position_m: f64,
    /// Mean normed position error |p̂ − p| (the paper's Figs. 6, 13), m.
    #[serde(deserialize_with = "null_nan::f64")]
    pub mean_error_m: f64,
    #[serde(deserialize_with = "null_nan::f64")]
    pub mean_trace_position_m2: f64,
    pub messages_sent: u64,
    pub messages_received: u64,
    pub energy_used: f64,
    pub link_duty: f64,
    #[serde(default)]
    pub link_requests: u64,
    #[serde(default)]
    pub links_granted: u64,
    pub rejected: u64,
    pub missed: u64,
    /// Shares to this UAV (to any, in the totals) the link model lost, and
    /// those it made late (docs/model.md, "Link impairments").
    #[serde(default)]
    pub shares_lost: u64,
    #[serde(default)]
    pub shares_late: u64,
    pub planner: PlannerStats,
    /// This agent's picture of every target ([`picture`]): GOSPA over all
    /// its steps, and over the steps and targets a radio path connected it
    /// to a follower of; per target id, how many steps that was; its mean
    /// position NEES from step [`picture::NEES_FROM`]. Absent from older
    /// summaries.
    #[serde(default)]
    pub gospa: Option<GospaStats>,
    #[serde(default)]
    pub gospa_connected: Option<GospaStats>,
    #[serde(default)]
    pub connected_steps: Vec<u64>,
    #[serde(default)]
    pub mean_nees_position: Option<f64>,
    /// Unknown association only (absent otherwise): ID switches, track
    /// losses, false tracks and time to confirm ([`relabel`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracking: Option<relabel::TrackingStats>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Totals {
    #[serde(deserialize_with = "null_nan::f64")]
    pub rmse_position_m: f64,
    #[serde(deserialize_with = "null_nan::f64")]
    pub mean_error_m: f64,
    #[serde(deserialize_with = "null_nan::f64")]
    pub mean_trace_position_m2: f64,
    pub messages_sent: u64,
    pub energy_used: f64,
    pub link_duty: f64,
    #[serde(default)]
    pub link_requests: u64,
    #[serde(default)]
    pub links_granted: u64,
    pub rejected: u64,
    pub missed: u64,
    /// Shares to this UAV (to any, in the totals) the link model lost, and
    /// those it made late (docs/model.md, "Link impairments").
    #[serde(default)]
    pub shares_lost: u64,
    #[serde(default)]
    pub shares_late: u64,
    pub planner: PlannerStats,
    /// The smallest distance between two UAVs over the run, continuous:
    /// inside each step as well as at its instants (null with one UAV).
    #[serde(default)]
    pub min_separation_m: Option<f64>,
    /// Pair-steps whose closest approach is under `uav.d-safe`.
    #[serde(default)]
    pub separation_violations: u64,
    /// Agent-steps whose command the safety layer changed, and those where
    /// it could not meet a pair's demand in full (`safety.unmet` in the
    /// traces: a silent peer, a start inside the braking distance).
    #[serde(default)]
    pub safety_bound: u64,
    #[serde(default)]
    pub safety_unmet: u64,
    /// The agents' mean GOSPA (each agent's mean over its steps, averaged
    /// over the agents that have one), over all steps and over the
    /// connected ones; GOSPA of the swarm estimate (the most-informed UAV's
    /// estimate of each target, [`picture`]); the mean position NEES over
    /// every agent's estimates from step [`picture::NEES_FROM`].
    #[serde(default)]
    pub gospa_m: Option<f64>,
    #[serde(default)]
    pub gospa_connected_m: Option<f64>,
    #[serde(default)]
    pub swarm_gospa: Option<GospaStats>,
    #[serde(default)]
    pub mean_nees_position: Option<f64>,
    /// Unknown association only: the agents' counts summed, and per target
    /// the longest any agent took to confirm it (null if one never did).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracking: Option<relabel::TrackingStats>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub scenario: String,
    pub seed: u64,
    pub mode: String,
    /// The launch file's steps: the run's length as planned.
    pub steps: u64,
    /// The steps the run went: the most any agent's trace holds. Short of
    /// `steps` when the run ended early (interrupted, killed, target-sim
    /// lost); the figures are of these steps. Absent from older summaries.
    #[serde(default)]
    pub steps_run: u64,
    pub n: usize,
    pub in_process: bool,
    /// Wall time of the run, s; null when not known (the traces of a run
    /// that did not end: nothing wrote it).
    pub wall_s: Option<f64>,
    /// Agents whose process failed, or whose trace ends before the run's
    /// last step (before `steps`; when the run ended early, before the
    /// step it was cut inside, which not every agent may have recorded).
    pub lost_agents: Vec<u32>,
    /// Agents the orchestrator restarted, once per restart.
    #[serde(default)]
    pub restarts: Vec<u32>,
    pub agents: Vec<AgentStats>,
    pub totals: Totals,
    /// One entry per target id (paper II-B; with one target, its one
    /// entry). Absent from summaries written before multi-target runs.
    #[serde(default)]
    pub targets: Vec<TargetStats>,
    /// Communication cost (battery spent on messages, link-cost units) of
    /// each step, summed over the UAVs (Fig. 12).
    #[serde(default)]
    pub communication_cost_by_step: Vec<f64>,
}

impl Summary {
    /// The means over the agents that have one of their GOSPA's missed and
    /// false parts, m² (a study's row; `None` without any).
    pub fn gospa_missed_false_m2(&self) -> Option<(f64, f64)> {
        let g: Vec<&GospaStats> = self
            .agents
            .iter()
            .filter_map(|a| a.gospa.as_ref())
            .collect();
        (!g.is_empty()).then(|| {
            let n = g.len() as f64;
            (
                g.iter().map(|x| x.missed_m2).sum::<f64>() / n,
                g.iter().map(|x| x.false_m2).sum::<f64>() / n,
            )
        })
    }
}

/// One target over a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetStats {
    pub id: u32,
    /// sqrt(mean |p̂ − p|²) over every agent's estimates of this target.
    #[serde(deserialize_with = "null_nan::f64")]
    pub rmse_position_m: f64,
    /// Each agent's RMSE for this target (null where it never had an
    /// estimate).
    #[serde(deserialize_with = "null_nan::vec")]
    pub per_agent: Vec<f64>,
    /// UAVs that had this target assigned, and for how many steps (with one
    /// target, every UAV at every step it planned).
    pub followed_by: Vec<Follower>,
    /// RMSE of the swarm estimate: at each step the estimate of the UAV
    /// with the least trace(P_pos) of it ([`picture`]). Absent from older
    /// summaries.
    #[serde(default)]
    pub swarm_rmse_m: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Follower {
    pub uav: u32,
    pub steps: u64,
}

/// The closest approach of two UAVs over one step: each flies a straight
/// line from its position at k (`a0`, `b0`) to its position at k+1 (`a1`,
/// `b1`) at constant velocity, as `control::integrate` moves it, so their
/// offset is d(τ) = d0 + (d1 − d0)·τ, τ ∈ [0, 1], and its norm is least at
/// τ* = clamp(−d0·e / |e|², 0, 1), e = d1 − d0.
pub fn closest_approach(a0: Vec2, a1: Vec2, b0: Vec2, b1: Vec2) -> f64 {
    let d0 = a0 - b0;
    let e = (a1 - b1) - d0;
    let ee = e.norm_squared();
    let tau = if ee > 0.0 {
        (-d0.dot(&e) / ee).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (d0 + e * tau).norm()
}

/// Closest approaches between the agents ([`closest_approach`] per step):
/// step k counts the straight flight from k to k+1 (its instant alone when
/// either agent has no record at k+1).
#[derive(Clone, Debug, PartialEq)]
pub struct Separation {
    /// The smallest over every pair (None with fewer than two agents).
    pub min: Option<f64>,
    /// Pair-steps under d_safe.
    pub violations: u64,
    /// `per_agent[i]`: the smallest over the pairs agent i is in.
    pub per_agent: Vec<Option<f64>>,
}

/// [`Separation`] over the steps k for which `counts(k)`: the whole run for
/// summary.json, a step range for `colro inspect` (over disjoint ranges the
/// violations add up).
pub fn separation(
    agents: &[Vec<AgentRecord>],
    d_safe: f64,
    counts: impl Fn(u64) -> bool,
) -> Separation {
    use std::collections::BTreeMap;
    // Position of each agent at each step it recorded.
    let at: Vec<BTreeMap<u64, Vec2>> = agents
        .iter()
        .map(|recs| recs.iter().map(|r| (r.k, Vec2::from(r.position))).collect())
        .collect();
    let lower = |m: &mut Option<f64>, d: f64| *m = Some(m.map_or(d, |m| m.min(d)));
    let mut s = Separation {
        min: None,
        violations: 0,
        per_agent: vec![None; agents.len()],
    };
    for i in 0..at.len() {
        for j in i + 1..at.len() {
            for (&k, &a0) in at[i].iter().filter(|(k, _)| counts(**k)) {
                let Some(&b0) = at[j].get(&k) else { continue };
                let (a1, b1) = match (at[i].get(&(k + 1)), at[j].get(&(k + 1))) {
                    (Some(&a1), Some(&b1)) => (a1, b1),
                    _ => (a0, b0),
                };
                let d = closest_approach(a0, a1, b0, b1);
                lower(&mut s.min, d);
                lower(&mut s.per_agent[i], d);
                lower(&mut s.per_agent[j], d);
                s.violations += (d < d_safe) as u64;
            }
        }
    }
    s
}

/// Battery spent at each of an agent's steps, from its `energy_left`
/// (the price of each message under φ·distance, eq. 14).
fn spent_by_step(battery: f64, recs: &[AgentRecord]) -> Vec<(u64, f64)> {
    let mut before = battery;
    recs.iter()
        .map(|r| {
            let e = before - r.energy_left;
            before = r.energy_left;
            (r.k, e)
        })
        .collect()
}

/// Per-target errors and followers (see [`TargetStats`]).
fn target_stats(m: usize, truth: &[TruthRecord], agents: &[Vec<AgentRecord>]) -> Vec<TargetStats> {
    let rmse = |sq: f64, c: u64| {
        if c > 0 {
            (sq / c as f64).sqrt()
        } else {
            f64::NAN
        }
    };
    (0..m as u32)
        .map(|id| {
            let (mut sq_all, mut c_all) = (0.0, 0u64);
            let mut per_agent = Vec::new();
            let mut followed_by = Vec::new();
            for (i, recs) in agents.iter().enumerate() {
                let (mut sq, mut c) = (0.0, 0u64);
                let mut follows = 0u64;
                for r in recs {
                    for (_, e2, _) in estimate_errors(r, truth).filter(|(t, _, _)| *t == id) {
                        sq += e2;
                        c += 1;
                    }
                    // The assignment made at step k is followed from k+1 on;
                    // without one (a single target) every UAV follows it.
                    let assigned = match &r.assignment {
                        Some(a) => a.targets.contains(&id),
                        None => m == 1,
                    };
                    follows += assigned as u64;
                }
                sq_all += sq;
                c_all += c;
                per_agent.push(rmse(sq, c));
                if follows > 0 {
                    followed_by.push(Follower {
                        uav: i as u32,
                        steps: follows,
                    });
                }
            }
            TargetStats {
                id,
                rmse_position_m: rmse(sq_all, c_all),
                per_agent,
                followed_by,
                swarm_rmse_m: None,
            }
        })
        .collect()
}

/// The q-quantile (nearest rank) of `xs` (sorted in place); 0 if empty.
pub fn quantile(xs: &mut [f64], q: f64) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    xs.sort_by(f64::total_cmp);
    let rank = ((q * xs.len() as f64).ceil() as usize).clamp(1, xs.len());
    xs[rank - 1]
}

struct Acc {
    sq_err: f64,
    err: f64,
    est_steps: u64,
    trace: f64,
}

/// `(|p̂ − p|², trace(P_pos))` of each target agent record `r` has an
/// estimate of and truth knows at r's step.
fn estimate_errors<'a>(
    r: &'a AgentRecord,
    truth: &'a [TruthRecord],
) -> impl Iterator<Item = (u32, f64, f64)> + 'a {
    let t = truth.get(r.k as usize);
    r.targets.iter().filter_map(move |tr| {
        let (Some(mean), Some(cov)) = (&tr.mean, &tr.cov) else {
            return None;
        };
        let x = t?.targets.iter().find(|x| x.id == tr.id)?;
        let e2 = (mean[0] - x.state[0]).powi(2) + (mean[1] - x.state[1]).powi(2);
        Some((tr.id, e2, cov[0] + cov[7]))
    })
}

fn accumulate(records: &[AgentRecord], truth: &[TruthRecord]) -> Acc {
    let mut a = Acc {
        sq_err: 0.0,
        err: 0.0,
        est_steps: 0,
        trace: 0.0,
    };
    for r in records {
        for (_, e2, trace) in estimate_errors(r, truth) {
            a.sq_err += e2;
            a.err += e2.sqrt();
            a.trace += trace;
            a.est_steps += 1;
        }
    }
    a
}

/// One step of a run, pooled over the agents and their targets: what
/// `colro monte-carlo` averages over runs into `steps.csv`, to show when in
/// a run two solvers' errors part.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct StepPoint {
    pub k: u64,
    /// Estimates (agent, target) with truth at this step.
    pub estimates: u64,
    /// Mean of |p̂ − p| over those estimates, m (NaN without one).
    pub mean_error_m: f64,
    /// Mean of |p̂ − p|², m².
    pub mean_sq_error_m2: f64,
    /// Mean of trace(P_pos) after fusion, m².
    pub mean_trace_position_m2: f64,
    /// Active links per agent that has a record at this step.
    pub active_links: f64,
}

/// The run step by step, `steps` points (k = 0 … steps−1). The mean of the
/// points' `mean_error_m` is the run's `totals.mean_error_m` whenever every
/// step has the same number of estimates (every agent alive, as in an
/// in-process study); otherwise `totals` weighs steps by their estimates.
pub fn by_step(steps: u64, truth: &[TruthRecord], agents: &[Vec<AgentRecord>]) -> Vec<StepPoint> {
    let mut out: Vec<StepPoint> = (0..steps)
        .map(|k| StepPoint {
            k,
            estimates: 0,
            mean_error_m: 0.0,
            mean_sq_error_m2: 0.0,
            mean_trace_position_m2: 0.0,
            active_links: 0.0,
        })
        .collect();
    let mut present = vec![0u64; steps as usize];
    for recs in agents {
        for r in recs {
            let Some(p) = out.get_mut(r.k as usize) else {
                continue;
            };
            present[r.k as usize] += 1;
            p.active_links += r.links_active.len() as f64;
            for (_, e2, trace) in estimate_errors(r, truth) {
                p.estimates += 1;
                p.mean_error_m += e2.sqrt();
                p.mean_sq_error_m2 += e2;
                p.mean_trace_position_m2 += trace;
            }
        }
    }
    for (p, &agents) in out.iter_mut().zip(&present) {
        let m = p.estimates as f64;
        // 0/0 is NaN: a step without an estimate has no error.
        p.mean_error_m /= m;
        p.mean_sq_error_m2 /= m;
        p.mean_trace_position_m2 /= m;
        p.active_links = if agents > 0 {
            p.active_links / agents as f64
        } else {
            0.0
        };
    }
    out
}

fn planner_stats(name: &str, us: &[f64], records: &[&AgentRecord]) -> PlannerStats {
    let mut v = us.to_vec();
    let evals: u64 = records.iter().map(|r| r.planner.evaluations).sum();
    PlannerStats {
        name: name.into(),
        median_us: quantile(&mut v, 0.5),
        p99_us: quantile(&mut v, 0.99),
        mean_evaluations: if records.is_empty() {
            0.0
        } else {
            evals as f64 / records.len() as f64
        },
        deadline_misses: records.iter().filter(|r| r.planner.deadline_missed).count() as u64,
    }
}

/// Summarize a run. `agents[i]` are agent i's records, `timing_us[i]` its
/// planner times.
pub fn summarize(
    settings: &Settings,
    in_process: bool,
    wall_s: Option<f64>,
    truth: &[TruthRecord],
    agents: &[Vec<AgentRecord>],
    timing_us: &[Vec<f64>],
    failed: &[u32],
) -> Summary {
    let l = &settings.launch;
    let n = settings.n();
    let solver = l.planner.solver.as_str();
    let mut stats = Vec::new();
    let (mut sq, mut err, mut cnt, mut tr) = (0.0, 0.0, 0u64, 0.0);
    let (mut active_sum, mut msgs, mut energy, mut rej, mut missed) = (0u64, 0u64, 0.0, 0u64, 0u64);
    let (mut requests_sum, mut granted_sum) = (0u64, 0u64);
    let (mut lost_sum, mut late_sum) = (0u64, 0u64);
    let mut lost: Vec<u32> = failed.to_vec();
    let steps_run = agents
        .iter()
        .map(|r| r.len() as u64)
        .max()
        .unwrap_or(0)
        .min(l.steps);
    // A run that ended early was cut inside its last step, which only some
    // agents may have recorded: only a trace that ends before it is lost.
    let whole = if steps_run < l.steps {
        steps_run.saturating_sub(1)
    } else {
        steps_run
    };
    let (owned, tracking) = relabel::labelled(settings, truth, agents).unwrap_or_default();
    let agents: &[Vec<AgentRecord>] = if tracking.is_empty() { agents } else { &owned };
    let pictures = picture::pictures(settings.m(), l.uav.r_comm, truth, agents);
    for (i, recs) in agents.iter().enumerate() {
        let a = accumulate(recs, truth);
        sq += a.sq_err;
        err += a.err;
        cnt += a.est_steps;
        tr += a.trace;
        let active: u64 = recs.iter().map(|r| r.links_active.len() as u64).sum();
        active_sum += active;
        let requests: u64 = recs.iter().map(|r| r.links_requested.len() as u64).sum();
        let granted: u64 = recs
            .iter()
            .map(|r| {
                r.links_requested
                    .iter()
                    .filter(|j| r.links_active.contains(j))
                    .count() as u64
            })
            .sum();
        requests_sum += requests;
        granted_sum += granted;
        let sent: u64 = recs.iter().map(|r| r.sent).sum();
        let received: u64 = recs.iter().map(|r| r.received).sum();
        let used = match l.planner.link_cost_per_m {
            None => l.planner.link_cost * sent as f64,
            // φ·distance: each message its own price; the battery says.
            Some(_) => spent_by_step(l.uav.battery, recs)
                .iter()
                .map(|(_, e)| e)
                .sum(),
        };
        let r_total: u64 = recs.iter().map(|r| r.rejected.total).sum();
        let m_total: u64 = recs.iter().map(|r| r.missed.len() as u64).sum();
        let s_lost: u64 = recs.iter().map(|r| r.shares_lost.len() as u64).sum();
        let s_late: u64 = recs.iter().map(|r| r.shares_late.len() as u64).sum();
        lost_sum += s_lost;
        late_sum += s_late;
        msgs += sent;
        energy += used;
        rej += r_total;
        missed += m_total;
        if (recs.len() as u64) < whole && !lost.contains(&(i as u32)) {
            lost.push(i as u32);
        }
        let possible = ((n.max(2) - 1) as u64 * steps_run) as f64;
        let refs: Vec<&AgentRecord> = recs.iter().collect();
        stats.push(AgentStats {
            id: i as u32,
            steps: recs.len() as u64,
            rmse_position_m: if a.est_steps > 0 {
                (a.sq_err / a.est_steps as f64).sqrt()
            } else {
                f64::NAN
            },
            mean_error_m: if a.est_steps > 0 {
                a.err / a.est_steps as f64
            } else {
                f64::NAN
            },
            mean_trace_position_m2: if a.est_steps > 0 {
                a.trace / a.est_steps as f64
            } else {
                f64::NAN
            },
            messages_sent: sent,
            messages_received: received,
            energy_used: used,
            link_duty: if n > 1 && steps_run > 0 {
                active as f64 / possible
            } else {
                0.0
            },
            link_requests: requests,
            links_granted: granted,
            rejected: r_total,
            missed: m_total,
            shares_lost: s_lost,
            shares_late: s_late,
            planner: planner_stats(
                solver,
                timing_us.get(i).map(|v| v.as_slice()).unwrap_or(&[]),
                &refs,
            ),
            gospa: pictures[i].gospa,
            gospa_connected: pictures[i].gospa_connected,
            connected_steps: pictures[i].connected_steps.clone(),
            mean_nees_position: pictures[i].mean_nees_position,
            tracking: tracking.get(i).cloned(),
        });
    }
    let (swarm_rmse, swarm_gospa) = picture::swarm(settings.m(), truth, agents);
    let mean_of = |xs: Vec<f64>| (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64);
    let gospa_m = mean_of(
        pictures
            .iter()
            .filter_map(|p| p.gospa.map(|g| g.mean_m))
            .collect(),
    );
    let gospa_connected_m = mean_of(
        pictures
            .iter()
            .filter_map(|p| p.gospa_connected.map(|g| g.mean_m))
            .collect(),
    );
    // Pooled over every agent's estimates, not a mean of the agents' means.
    let nees_sum: f64 = pictures
        .iter()
        .filter_map(|p| p.mean_nees_position.map(|m| (p, m)))
        .map(|(p, m)| m * p.nees_count as f64)
        .sum();
    let nees_count: u64 = pictures.iter().map(|p| p.nees_count).sum();
    let mut targets = target_stats(settings.m(), truth, agents);
    for (t, r) in targets.iter_mut().zip(swarm_rmse) {
        t.swarm_rmse_m = (!r.is_nan()).then_some(r);
    }
    lost.sort_unstable();
    let all_us: Vec<f64> = timing_us.iter().flatten().copied().collect();
    let all_recs: Vec<&AgentRecord> = agents.iter().flatten().collect();
    let pairs = (n * n.saturating_sub(1) / 2) as f64;
    let sep = separation(agents, l.uav.d_safe, |_| true);
    Summary {
        scenario: l.scenario.clone(),
        seed: l.seed,
        mode: l.mode.as_str().into(),
        steps: l.steps,
        steps_run,
        n,
        in_process,
        wall_s,
        lost_agents: lost,
        restarts: Vec::new(),
        agents: stats,
        totals: Totals {
            rmse_position_m: if cnt > 0 {
                (sq / cnt as f64).sqrt()
            } else {
                f64::NAN
            },
            mean_error_m: if cnt > 0 { err / cnt as f64 } else { f64::NAN },
            mean_trace_position_m2: if cnt > 0 { tr / cnt as f64 } else { f64::NAN },
            messages_sent: msgs,
            energy_used: energy,
            // Each active undirected link appears in both ends' records.
            link_duty: if pairs > 0.0 && steps_run > 0 {
                active_sum as f64 / 2.0 / (pairs * steps_run as f64)
            } else {
                0.0
            },
            link_requests: requests_sum,
            links_granted: granted_sum,
            rejected: rej,
            missed,
            shares_lost: lost_sum,
            shares_late: late_sum,
            planner: planner_stats(solver, &all_us, &all_recs),
            min_separation_m: sep.min,
            separation_violations: sep.violations,
            safety_bound: agents
                .iter()
                .flatten()
                .filter(|r| !r.safety.bound.is_empty())
                .count() as u64,
            safety_unmet: agents.iter().flatten().filter(|r| r.safety.unmet).count() as u64,
            gospa_m,
            gospa_connected_m,
            swarm_gospa,
            mean_nees_position: (nees_count > 0).then(|| nees_sum / nees_count as f64),
            tracking: (!tracking.is_empty()).then(|| relabel::TrackingStats {
                id_switches: tracking.iter().map(|t| t.id_switches).sum(),
                track_losses: tracking.iter().map(|t| t.track_losses).sum(),
                followed_losses: tracking.iter().map(|t| t.followed_losses).sum(),
                false_track_steps: tracking.iter().map(|t| t.false_track_steps).sum(),
                confirm_steps: (0..settings.m())
                    .map(|l| {
                        tracking
                            .iter()
                            .map(|t| t.confirm_steps[l])
                            .try_fold(0, |worst, c| c.map(|c| c.max(worst)))
                    })
                    .collect(),
            }),
        },
        targets,
        communication_cost_by_step: {
            let mut by = vec![0.0; l.steps as usize];
            for recs in agents {
                let spent: Vec<(u64, f64)> = match l.planner.link_cost_per_m {
                    None => recs
                        .iter()
                        .map(|r| (r.k, l.planner.link_cost * r.sent as f64))
                        .collect(),
                    Some(_) => spent_by_step(l.uav.battery, recs),
                };
                for (k, e) in spent {
                    if let Some(b) = by.get_mut(k as usize) {
                        *b += e;
                    }
                }
            }
            by
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantile_is_nearest_rank() {
        let mut v = vec![5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(quantile(&mut v, 0.5), 3.0);
        assert_eq!(quantile(&mut v, 0.99), 5.0);
        assert_eq!(quantile(&mut v, 0.0), 1.0);
        assert_eq!(quantile(&mut [], 0.5), 0.0);
    }

    /// A short in-process run of agent.rs's three-UAV launch text, planning
    /// links (p = 0.5, so links are worth their cost early on).
    fn short_run() -> (Settings, crate::inproc::Collect) {
        let sets = ["steps=25", "planner.p=0.5", "planner.link-cost=0.25"].map(String::from);
        let settings =
            crate::settings::parse("by-step.toml", crate::step::agent::tests::LAUNCH, &sets)
                .unwrap();
        let sink = crate::inproc::collect(
            &settings,
            3,
            crate::step::WireSizes {
                share: 64,
                track: 0,
            },
        );
        (settings, sink)
    }

    #[test]
    fn a_summary_of_means_of_nothing_reads_back_whole() {
        // A sensing range of 1 m with every UAV far from the target: no fix
        // and no estimate ever, so every error mean is of nothing (NaN),
        // which JSON holds as null; read back, each is NaN again and the
        // rest is as written.
        let sets = ["steps=5", "sensor.max-range=1.0"].map(String::from);
        let settings =
            crate::settings::parse("none.toml", crate::step::agent::tests::LAUNCH, &sets).unwrap();
        let wire = crate::step::WireSizes {
            share: 64,
            track: 0,
        };
        let sink = crate::inproc::collect(&settings, 3, wire);
        let s = summarize(&settings, true, None, &sink.truth, &sink.agents, &[], &[]);
        assert!(s.totals.rmse_position_m.is_nan() && s.targets[0].per_agent[0].is_nan());
        let json = serde_json::to_string(&s).unwrap();
        assert!(json.contains("\"rmse_position_m\":null"), "{json}");
        let back: Summary = serde_json::from_str(&json).unwrap();
        let nan = |x: f64| x.is_nan();
        assert!(nan(back.totals.rmse_position_m) && nan(back.totals.mean_error_m));
        assert!(nan(back.agents[1].mean_trace_position_m2));
        assert!(back.targets[0].per_agent.iter().all(|x| x.is_nan()));
        assert!(nan(back.targets[0].rmse_position_m));
        assert_eq!(serde_json::to_string(&back).unwrap(), json);
    }

    #[test]
    fn by_step_pools_the_runs_totals() {
        // Every agent has an estimate at every step of an in-process run, so
        // each step pools n estimates and the run's totals are plain means of
        // the step points: mean error = mean over k of the step means;
        // RMSE = √(mean over k of the step mean squares); link duty = Σ_k
        // (active links per agent · n / 2) / (n(n−1)/2 · steps).
        let (settings, sink) = short_run();
        let s = summarize(&settings, true, None, &sink.truth, &sink.agents, &[], &[]);
        let pts = by_step(settings.launch.steps, &sink.truth, &sink.agents);
        let (n, steps) = (settings.n() as f64, settings.launch.steps as f64);
        assert_eq!(pts.len(), 25);
        assert!(
            pts.iter()
                .enumerate()
                .all(|(k, p)| p.k == k as u64 && p.estimates == 3)
        );
        let mean = |f: &dyn Fn(&StepPoint) -> f64| pts.iter().map(f).sum::<f64>() / steps;
        let t = &s.totals;
        assert!((mean(&|p| p.mean_error_m) - t.mean_error_m).abs() < 1e-12 * t.mean_error_m);
        assert!(
            (mean(&|p| p.mean_sq_error_m2).sqrt() - t.rmse_position_m).abs()
                < 1e-12 * t.rmse_position_m
        );
        let tr = mean(&|p| p.mean_trace_position_m2);
        assert!((tr - t.mean_trace_position_m2).abs() < 1e-12 * tr);
        let duty = pts.iter().map(|p| p.active_links * n / 2.0).sum::<f64>() / (3.0 * steps);
        assert!(
            (duty - t.link_duty).abs() < 1e-12,
            "{duty} vs {}",
            t.link_duty
        );
        assert!(
            t.link_duty > 0.0,
            "the run should use links, or the check above is empty"
        );
        // Step 0 by hand from agent 0..2's records and truth.
        let x = sink.truth[0].targets[0].state;
        let e0: f64 = sink
            .agents
            .iter()
            .map(|recs| {
                let m = recs[0].targets[0].mean.as_ref().unwrap();
                ((m[0] - x[0]).powi(2) + (m[1] - x[1]).powi(2)).sqrt()
            })
            .sum::<f64>()
            / 3.0;
        assert!((pts[0].mean_error_m - e0).abs() < 1e-12 * e0);
    }

    #[test]
    fn a_run_that_ended_early_is_summarized_over_the_steps_it_went() {
        // Every trace cut after 10 of the 25 steps, as an interrupted run's:
        // 10 steps run, nobody lost, the link duty over those 10 steps:
        // Σ active links / 2 / (n(n−1)/2 · 10), the pairs' count by hand.
        let (settings, mut sink) = short_run();
        for recs in &mut sink.agents {
            recs.truncate(10);
        }
        sink.truth.truncate(11);
        let s = summarize(&settings, false, None, &sink.truth, &sink.agents, &[], &[]);
        assert_eq!((s.steps, s.steps_run), (25, 10));
        assert!(s.lost_agents.is_empty(), "{:?}", s.lost_agents);
        let active: usize = sink
            .agents
            .iter()
            .flatten()
            .map(|r| r.links_active.len())
            .sum();
        assert!(
            active > 0,
            "the run should use links, or the check is empty"
        );
        let duty = active as f64 / 2.0 / (3.0 * 10.0);
        assert!(
            (s.totals.link_duty - duty).abs() < 1e-12,
            "{}",
            s.totals.link_duty
        );
        // The run was cut inside its last step: an agent that had not yet
        // recorded it is not lost; one whose trace ends before it is.
        sink.agents[0].truncate(9);
        sink.agents[1].truncate(8);
        let s = summarize(&settings, false, None, &sink.truth, &sink.agents, &[], &[]);
        assert_eq!((s.steps_run, s.lost_agents.clone()), (10, vec![1]));
    }

    #[test]
    fn by_step_counts_what_is_missing() {
        // Agent 2's trace ends after 10 steps (a lost agent): later steps
        // pool two estimates; a step no agent reached has none and a NaN error.
        let (_, mut sink) = short_run();
        sink.agents[2].truncate(10);
        let pts = by_step(30, &sink.truth, &sink.agents);
        assert_eq!(pts.len(), 30);
        assert_eq!(pts[9].estimates, 3);
        assert_eq!(pts[10].estimates, 2);
        assert_eq!(pts[24].estimates, 2);
        assert_eq!(pts[25].estimates, 0);
        assert!(pts[25].mean_error_m.is_nan());
        assert_eq!(pts[25].active_links, 0.0);
    }

    #[test]
    fn closest_approach_inside_a_step_by_hand() {
        let v = Vec2::new;
        // Head-on, 1 m apart laterally: a (0,0)→(10,0), b (10,1)→(0,1).
        // d0 = (−10,−1), e = (20, 0), τ* = 0.5, d = (0,−1): 1 m, though
        // both instants are √101 ≈ 10.05 m apart.
        assert_eq!(
            closest_approach(v(0.0, 0.0), v(10.0, 0.0), v(10.0, 1.0), v(0.0, 1.0)),
            1.0
        );
        // Parallel at equal speed: the distance never changes (e = 0): 5 m.
        assert_eq!(
            closest_approach(v(0.0, 0.0), v(7.0, 0.0), v(3.0, 4.0), v(10.0, 4.0)),
            5.0
        );
        // Diverging: τ* clamps to 0, the start is closest: |(3,4)| = 5.
        assert_eq!(
            closest_approach(v(0.0, 0.0), v(-3.0, -4.0), v(3.0, 4.0), v(6.0, 8.0)),
            5.0
        );
        // Still closing at the end: τ* clamps to 1: a at (6,0), b at (9,4): 5.
        assert_eq!(
            closest_approach(v(0.0, 0.0), v(6.0, 0.0), v(20.0, 4.0), v(9.0, 4.0)),
            5.0
        );
    }

    #[test]
    fn a_runs_separation_is_continuous_and_counts_pair_steps() {
        // Over a real run: the continuous minimum is at most the minimum over
        // the step instants, and every pair-instant under d_safe is a
        // violating pair-step.
        let (settings, sink) = short_run();
        let s = summarize(&settings, true, None, &sink.truth, &sink.agents, &[], &[]);
        let d_safe = settings.launch.uav.d_safe;
        let (mut at_instants, mut under) = (f64::INFINITY, 0u64);
        let a = &sink.agents;
        for i in 0..a.len() {
            for j in i + 1..a.len() {
                for (ri, rj) in a[i].iter().zip(&a[j]) {
                    let d = (Vec2::from(ri.position) - Vec2::from(rj.position)).norm();
                    at_instants = at_instants.min(d);
                    under += (d < d_safe) as u64;
                }
            }
        }
        let min = s.totals.min_separation_m.unwrap();
        assert!(min <= at_instants, "{min} vs {at_instants}");
        assert!(s.totals.separation_violations >= under);
        assert!(s.totals.separation_violations <= 3 * 25);
    }
}

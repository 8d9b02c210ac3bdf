//! Unknown association (docs/traces.md, "Summary"): an agent's tracks carry
//! its own local ids, not the targets', so before the per-target metrics a
//! step's confirmed tracks are matched to the true targets that exist at it
//! by GOSPA's assignment (least Σ d², pairs under the cut-off
//! [`gospa::C`]; the Hungarian algorithm). The record is rewritten with
//! `targets[l]` the track matched to target l (none if none), the
//! confirmed tracks matched to no target after them with ids m, m+1, …
//! (false tracks: they count in GOSPA and in no target's error), and the
//! assignment's slots mapped to the targets their tracks are matched to.
//!
//! Counted on the way, per agent:
//!
//! * an **ID switch** of target l: the track matched to l at k is not the
//!   one matched at the last step l was matched;
//! * a **track loss** of target l: l matched at k − 1, existing at k and
//!   matched to nothing; a *followed* one when the agent followed l at
//!   k − 1 (its assignment there; with one target, always);
//! * **false tracks**: confirmed tracks matched to no target, summed over
//!   steps;
//! * **time to confirm** target l: from the first step l exists to the
//!   first step a track is matched to it (steps), per agent.

use serde::{Deserialize, Serialize};

use crate::gospa;
use crate::trace::{AgentRecord, TargetRecord, TrackRecord, TruthRecord};
use crate::tracker::Status;

/// What matching an agent's tracks to the targets counted.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrackingStats {
    pub id_switches: u64,
    pub track_losses: u64,
    /// Of them, losses of a target the agent followed at the step before.
    #[serde(default)]
    pub followed_losses: u64,
    /// Confirmed tracks matched to no target, summed over steps.
    pub false_track_steps: u64,
    /// Per target id, steps from its first to its first matched track
    /// (null: never matched).
    pub confirm_steps: Vec<Option<u64>>,
}

/// Every agent's records as the metrics read them: with unknown
/// association (`sensor.association`) relabelled by
/// [`relabel`], with what each matching counted; `None` with known
/// association (the records are read as written).
pub fn labelled(
    settings: &crate::settings::Settings,
    truth: &[TruthRecord],
    agents: &[Vec<AgentRecord>],
) -> Option<(Vec<Vec<AgentRecord>>, Vec<TrackingStats>)> {
    (settings.launch.sensor.association == crate::config::Association::Unknown).then(|| {
        agents
            .iter()
            .map(|recs| relabel(settings.m(), truth, recs))
            .unzip()
    })
}

/// One agent's records with targets relabelled by the truth they match,
/// and what the matching counted. `m` is the run's targets.
pub fn relabel(
    m: usize,
    truth: &[TruthRecord],
    records: &[AgentRecord],
) -> (Vec<AgentRecord>, TrackingStats) {
    let mut stats = TrackingStats {
        confirm_steps: vec![None; m],
        ..TrackingStats::default()
    };
    let first_seen: Vec<Option<u64>> = (0..m as u32)
        .map(|l| {
            truth
                .iter()
                .find(|t| t.targets.iter().any(|x| x.id == l))
                .map(|t| t.k)
        })
        .collect();
    // Per target: the track last matched, and whether at the step before.
    let mut last: Vec<Option<u32>> = vec![None; m];
    let mut before: Vec<bool> = vec![false; m];
    let mut followed: Vec<bool> = vec![m == 1; m];
    let out = records
        .iter()
        .map(|r| {
            let here = truth.get(r.k as usize).filter(|t| t.k == r.k);
            let confirmed: Vec<&TrackRecord> = r
                .tracks
                .iter()
                .filter(|t| t.status == Status::Confirmed)
                .collect();
            let truths: Vec<(u32, crate::linalg::Vec2)> = here
                .map(|t| {
                    t.targets
                        .iter()
                        .map(|x| (x.id, crate::linalg::Vec2::new(x.state[0], x.state[1])))
                        .collect()
                })
                .unwrap_or_default();
            let estimates: Vec<crate::linalg::Vec2> = confirmed
                .iter()
                .map(|t| crate::linalg::Vec2::new(t.mean[0], t.mean[1]))
                .collect();
            let points: Vec<crate::linalg::Vec2> = truths.iter().map(|x| x.1).collect();
            let pairs = gospa::assignment(&points, &estimates, gospa::C, gospa::P);
            // matched[l]: the confirmed track (index) matched to target l.
            let mut matched: Vec<Option<usize>> = vec![None; m];
            let mut taken = vec![false; confirmed.len()];
            for (a, b) in pairs {
                matched[truths[a].0 as usize] = Some(b);
                taken[b] = true;
            }
            for l in 0..m {
                let exists = truths.iter().any(|x| x.0 as usize == l);
                match matched[l] {
                    Some(b) => {
                        let id = confirmed[b].id;
                        if last[l].is_some_and(|x| x != id) {
                            stats.id_switches += 1;
                        }
                        last[l] = Some(id);
                        if stats.confirm_steps[l].is_none() {
                            stats.confirm_steps[l] =
                                Some(r.k - first_seen[l].unwrap_or(r.k).min(r.k));
                        }
                    }
                    None if exists && before[l] => {
                        stats.track_losses += 1;
                        stats.followed_losses += followed[l] as u64;
                    }
                    None => {}
                }
                before[l] = matched[l].is_some();
            }
            stats.false_track_steps += taken.iter().filter(|t| !**t).count() as u64;
            let slot_of = |t: &TrackRecord| t.slot.and_then(|s| r.targets.get(s as usize));
            let entry = |id: u32, t: Option<&TrackRecord>| TargetRecord {
                id,
                prior_mean: t.and_then(slot_of).and_then(|x| x.prior_mean.clone()),
                prior_cov: t.and_then(slot_of).and_then(|x| x.prior_cov.clone()),
                mean: t.map(|t| t.mean.clone()),
                cov: t.map(|t| t.cov.clone()),
            };
            let mut targets: Vec<TargetRecord> = (0..m)
                .map(|l| entry(l as u32, matched[l].map(|b| confirmed[b])))
                .collect();
            let mut extra = m as u32;
            for (b, t) in confirmed.iter().enumerate() {
                if !taken[b] {
                    targets.push(entry(extra, Some(t)));
                    extra += 1;
                }
            }
            // Slot s → the target its track is matched to.
            let target_of_slot =
                |s: u32| (0..m).find(|&l| matched[l].is_some_and(|b| confirmed[b].slot == Some(s)));
            let mut rec = r.clone();
            rec.targets = targets;
            if let Some(a) = rec.assignment.as_mut() {
                let map = |v: &Vec<u32>| -> Vec<u32> {
                    let mut out: Vec<u32> = v
                        .iter()
                        .filter_map(|&s| target_of_slot(s).map(|l| l as u32))
                        .collect();
                    out.sort_unstable();
                    out
                };
                a.targets = map(&a.targets);
                for (l, f) in followed.iter_mut().enumerate() {
                    *f = a.targets.contains(&(l as u32));
                }
                a.held = map(&a.held);
                a.kept = map(&a.kept);
                a.repaired = map(&a.repaired);
            }
            rec
        })
        .collect();
    (out, stats)
}

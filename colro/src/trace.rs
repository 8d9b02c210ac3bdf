//! Trace records: one JSON object per agent per step, and one per step of
//! ground truth. The schema is documented in `docs/traces.md`; field names
//! here are the schema. Serialization lives here so that the multi-process
//! agents and the in-process mode write the same bytes.

use serde::{Deserialize, Serialize};

/// Per-target part of an agent record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetRecord {
    pub id: u32,
    /// Predicted mean and covariance (before fusion); null before the filter
    /// was initialized.
    pub prior_mean: Option<Vec<f64>>,
    pub prior_cov: Option<Vec<f64>>,
    /// After fusion (6 and 36 numbers, row-major); null while no measurement
    /// has ever been received.
    pub mean: Option<Vec<f64>>,
    pub cov: Option<Vec<f64>>,
}

/// A measurement fused this step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FusedRecord {
    pub sender: u32,
    /// The target's id; with unknown association the local id of the track
    /// the detection updated or started (with JPDA, the track of its
    /// largest association probability).
    pub target: u32,
    pub z: [f64; 2],
    #[serde(rename = "R")]
    pub r: [f64; 4],
    /// JPDA: the detection was more likely clutter than any track's
    /// (absent when false).
    #[serde(default, skip_serializing_if = "is_false")]
    pub clutter: bool,
}

fn is_false(x: &bool) -> bool {
    !*x
}

/// Unknown association: one of the agent's tracks after the step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackRecord {
    /// Its local id.
    pub id: u32,
    pub status: crate::tracker::Status,
    /// Its slot in the picture (`targets[slot]`), once it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slot: Option<u32>,
    pub mean: Vec<f64>,
    pub cov: Vec<f64>,
}

/// The planner's result at this step (wall time goes to the timing file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlannerRecord {
    pub solver: String,
    pub objective: f64,
    pub track: f64,
    pub energy: f64,
    pub evaluations: u64,
    /// Centroid C*_{k+1} the UAV flies toward.
    pub centroid: [f64; 2],
    /// Links requested for the next step.
    pub next_links: Vec<u32>,
    /// The wall-clock deadline (`planner.deadline-ms`, realtime runs only)
    /// cut this decision short: the plan is the best found by then. Absent
    /// when false, so runs without a deadline keep their traces.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub deadline_missed: bool,
}

/// Messages rejected this step, by reason (a hostile or broken peer).
/// Reasons added later read as 0 from older traces.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct Rejected {
    pub total: u64,
    /// NaN or infinite z or R.
    pub non_finite: u64,
    /// R not symmetric or not positive definite.
    pub bad_covariance: u64,
    /// A step other than the current one (late, early or replayed).
    pub wrong_step: u64,
    /// A sender that has no active link to us, is unknown, or is ourselves
    /// (or whose share the link model lost or made late this step).
    pub unexpected_sender: u64,
    /// A second message from the same sender for the same step.
    pub duplicate: u64,
    /// A target id outside the run's targets.
    pub unknown_target: u64,
    /// A payload whose fields do not describe a message (e.g. a count beyond
    /// the fixed slots), rejected by the transport before decoding.
    pub malformed: u64,
    /// The claimed sender is not the process that published it (its
    /// iceoryx2 node is not the agent of that id).
    pub spoofed: u64,
    /// Track fusion: a track whose position covariance is smaller than any
    /// fusion of real fixes could make it (`crate::fusion::track_floor`).
    /// Absent when 0, as the next, so traces without tracks keep their
    /// bytes.
    #[serde(skip_serializing_if = "is_zero")]
    pub too_certain: u64,
    /// Track fusion: a relay loop, a peer sending back the very track this
    /// agent last sent it.
    #[serde(skip_serializing_if = "is_zero")]
    pub echo: u64,
    /// A fix with a target id where association is unknown, or without one
    /// where it is known (absent when 0).
    #[serde(skip_serializing_if = "is_zero")]
    pub wrong_label: u64,
}

fn is_zero(x: &u64) -> bool {
    *x == 0
}

impl Rejected {
    pub fn add(&mut self, reason: Reason) {
        self.total += 1;
        match reason {
            Reason::NonFinite => self.non_finite += 1,
            Reason::BadCovariance => self.bad_covariance += 1,
            Reason::WrongStep => self.wrong_step += 1,
            Reason::UnexpectedSender => self.unexpected_sender += 1,
            Reason::Duplicate => self.duplicate += 1,
            Reason::UnknownTarget => self.unknown_target += 1,
            Reason::Malformed => self.malformed += 1,
            Reason::Spoofed => self.spoofed += 1,
            Reason::TooCertain => self.too_certain += 1,
            Reason::Echo => self.echo += 1,
            Reason::WrongLabel => self.wrong_label += 1,
        }
    }
}

/// Why a message was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reason {
    NonFinite,
    BadCovariance,
    WrongStep,
    UnexpectedSender,
    Duplicate,
    UnknownTarget,
    Malformed,
    Spoofed,
    TooCertain,
    Echo,
    WrongLabel,
}

/// One agent, one step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentRecord {
    pub k: u64,
    /// Where the UAV measured at step k, and its velocity there.
    pub position: [f64; 2],
    pub velocity: [f64; 2],
    pub targets: Vec<TargetRecord>,
    pub fused: Vec<FusedRecord>,
    /// Peers this UAV requested links with for step k (in its beacon).
    pub links_requested: Vec<u32>,
    /// Peers with an active link at step k.
    pub links_active: Vec<u32>,
    /// Peers whose beacon did not arrive in time this step.
    pub peers_lost: Vec<u32>,
    /// Peers beyond beacon range this step (`uav.r-beacon`; never with
    /// the default, which hears every peer): not heard, so not lost.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub peers_unheard: Vec<u32>,
    /// Peers that owed a measurement this step and did not deliver it.
    pub missed: Vec<u32>,
    /// Peers whose share to this UAV the link model lost this step, and
    /// those whose share came after the fusion deadline (docs/model.md,
    /// "Link impairments"); neither is fused nor counted as missed. Absent
    /// when empty, so unimpaired traces keep their bytes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub shares_lost: Vec<u32>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub shares_late: Vec<u32>,
    /// Measurement messages sent (transmitted and paid for, lost or not)
    /// and received (accepted) this step.
    pub sent: u64,
    pub received: u64,
    pub bytes_sent: u64,
    pub bytes_received: u64,
    /// Track fusion (`[fusion] mode = "tracks"`; absent otherwise, and when
    /// 0 or empty): the tracks sent in this step's messages (each on the
    /// message it rides, and in its energy and bytes), and the tracks
    /// fused, before this step's fixes.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub tracks_sent: u64,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tracks_fused: Vec<TrackFusedRecord>,
    /// Battery after this step's messages.
    pub energy_left: f64,
    pub planner: PlannerRecord,
    pub rejected: Rejected,
    /// Covariances repaired after losing positive definiteness.
    pub repairs: u64,
    /// Targets whose estimate was deleted this step, no fix or track having
    /// updated it for `tracker.delete-after` steps (absent when empty).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub deleted: Vec<u32>,
    /// Unknown association (absent otherwise): every track, tentative and
    /// confirmed, in the order they started.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tracks: Vec<TrackRecord>,
    /// What the safety layer did to the command flown from k to k+1.
    #[serde(default)]
    pub safety: SafetyRecord,
    /// Multi-target runs only (absent with one target, so single-target
    /// traces keep their bytes): the clusters and the cluster assignment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub assignment: Option<AssignmentRecord>,
}

/// A peer's track fused this step by covariance intersection
/// (`crate::fusion::intersect`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackFusedRecord {
    pub sender: u32,
    pub target: u32,
    /// The step the track is of (its age is this record's k minus it).
    pub k: u64,
    /// The weight of this agent's own estimate in the intersection (1: the
    /// track added nothing; 0: it replaced the estimate, or was the first).
    pub omega: f64,
}

/// The safety layer's step (`safety.rs`; docs/model.md, "Collision
/// freedom").
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SafetyRecord {
    /// Peers whose separation constraint changed the field's command.
    pub bound: Vec<u32>,
    /// Peers within d_safe at k.
    pub inside: Vec<u32>,
    /// A pair's demand could not be met in full (a silent peer, a UAV
    /// squeezed between two others): the command was relaxed.
    pub unmet: bool,
    /// The slack, m/s of closing speed, the half-planes were relaxed by.
    pub relaxed: f64,
    /// Not even the UAV's own limits could be met: it braked.
    pub braked: bool,
}

/// One UAV's clusters and cluster assignment at step k (paper II-B, eqs.
/// 9–12; docs/model.md, "Several targets").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AssignmentRecord {
    /// The clusters of this UAV's own estimates (eq. 9, single linkage),
    /// each as target ids, ordered by their lowest id.
    pub clusters: Vec<Vec<u32>>,
    /// Each cluster's reference centroid: its targets' predicted mean
    /// positions at k+1, weighted as in f̃track.
    pub centroids: Vec<[f64; 2]>,
    /// Each cluster's horizon cost for this UAV (eq. 12).
    pub costs: Vec<f64>,
    /// A_i: the indices into `clusters` of the clusters this UAV follows
    /// from k+1 on.
    pub chosen: Vec<u32>,
    /// The target ids it follows (announced in its next beacon).
    pub targets: Vec<u32>,
    /// Σ of the chosen clusters' costs.
    pub cost: f64,
    /// Whether it is the coverage anchor of its cluster.
    pub anchor: bool,
    /// Targets taken this step because nobody announced them.
    pub repaired: Vec<u32>,
    /// The followed targets outside the base cluster: followed only to keep
    /// them covered (announced as such).
    pub held: Vec<u32>,
    /// The announced targets this UAV kept because it is their keeper.
    #[serde(default)]
    pub kept: Vec<u32>,
    /// Peers the planner rolled out by the plan they announced (their
    /// beacon's centroid); the others fly toward this UAV's centroid.
    #[serde(default)]
    pub peer_plans: Vec<u32>,
}

/// Ground truth at one step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TruthRecord {
    pub k: u64,
    pub targets: Vec<TruthTarget>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TruthTarget {
    pub id: u32,
    /// `[px, py, vx, vy, ax, ay]`.
    pub state: [f64; 6],
}

/// One line of a `*.timing.jsonl` file: wall times, kept apart from the
/// deterministic traces. An agent's lines carry `planner_ns`, target-sim's
/// `start_us`; fields a line does not have are absent (not null). The
/// multi-process run also stamps each step's hops on the host's monotonic
/// clock (`*_clock_us`, µs, one clock for all processes of a host), which
/// `colro bench step` lays side by side (docs/protocol.md, "One step").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TimingRecord {
    pub k: u64,
    /// The planner's wall time at step k, ns (`agent-<i>.timing.jsonl`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planner_ns: Option<u64>,
    /// When step k started, µs after step 0 (`target-sim.timing.jsonl`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_us: Option<u64>,
    /// target-sim: about to publish the first measurement of k.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sending_clock_us: Option<u64>,
    /// target-sim: every live agent's done(k) is in.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collected_clock_us: Option<u64>,
    /// Agent: its measurement of k taken from the mailbox.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensed_clock_us: Option<u64>,
    /// Agent: about to publish its first share of k.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shared_clock_us: Option<u64>,
    /// Agent: every share it was owed at k is in (or the wait timed out).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shares_in_clock_us: Option<u64>,
    /// Agent: about to publish done(k).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub done_clock_us: Option<u64>,
    /// The process's CPU time (user + system, every thread) when it wrote
    /// this line, µs since it started: between two lines, what its step
    /// cost the cores (`colro bench step`'s `cpu_us`). Multi-process runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_us: Option<u64>,
}

impl TimingRecord {
    pub fn planner(k: u64, planner_ns: u64) -> Self {
        TimingRecord {
            k,
            planner_ns: Some(planner_ns),
            ..Default::default()
        }
    }

    pub fn start(k: u64, start_us: u64) -> Self {
        TimingRecord {
            k,
            start_us: Some(start_us),
            ..Default::default()
        }
    }
}

/// One JSON line, without the newline. The same function serves both modes,
/// which is what makes their traces compare byte for byte.
pub fn to_line<T: Serialize>(record: &T) -> String {
    serde_json::to_string(record).expect("trace records always serialize")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_records_keep_the_bytes_the_files_always_had() {
        // The agents' and target-sim's lines, as they were hand-formatted.
        let agent = TimingRecord::planner(12, 884_956);
        let sim = TimingRecord::start(12, 64_589);
        assert_eq!(to_line(&agent), r#"{"k":12,"planner_ns":884956}"#);
        assert_eq!(to_line(&sim), r#"{"k":12,"start_us":64589}"#);
        for t in [agent, sim] {
            assert_eq!(
                serde_json::from_str::<TimingRecord>(&to_line(&t)).unwrap(),
                t
            );
        }
    }
}

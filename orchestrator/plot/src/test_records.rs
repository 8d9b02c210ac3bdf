//! Hand-made agent records for the figures' extraction tests.

use colro_core::trace::AgentRecord;

/// A record at step `k` holding estimates (id, position) of targets,
/// and with unknown association its `tracks` (id, confirmed,
/// position); the rest empty.
pub fn rec(k: u64, est: &[(u32, [f64; 2])], tracks: &[(u32, bool, [f64; 2])]) -> AgentRecord {
    let six = |p: [f64; 2]| vec![p[0], p[1], 0.0, 0.0, 0.0, 0.0];
    let mut cov = vec![0.0; 36];
    cov[0] = 1.0;
    cov[7] = 1.0;
    let targets: Vec<serde_json::Value> = est
        .iter()
        .map(|&(id, p)| {
            serde_json::json!({"id": id, "prior_mean": null, "prior_cov": null,
                               "mean": six(p), "cov": cov})
        })
        .collect();
    let tracks: Vec<serde_json::Value> = tracks
        .iter()
        .map(|&(id, c, p)| {
            serde_json::json!({"id": id, "status": if c { "confirmed" } else { "tentative" },
                               "mean": six(p), "cov": cov})
        })
        .collect();
    serde_json::from_value(serde_json::json!({
        "k": k, "position": [0.0, 0.0], "velocity": [0.0, 0.0], "targets": targets,
        "fused": [], "links_requested": [], "links_active": [], "peers_lost": [],
        "missed": [], "sent": 0, "received": 0, "bytes_sent": 0, "bytes_received": 0,
        "energy_left": 1000.0,
        "planner": {"solver": "dp", "objective": 0.0, "track": 0.0, "energy": 0.0,
                    "evaluations": 0, "centroid": [0.0, 0.0], "next_links": []},
        "rejected": {"total": 0}, "repairs": 0, "tracks": tracks,
    }))
    .unwrap()
}

//! End to end, real processes over real iceoryx2: the safety layer keeps
//! every pair of UAVs at d_safe or more, inside the steps as well as at
//! them, and under the default link rule the planned links come true. Read
//! from the traces' `position`, `links_requested` and `links_active`
//! fields, as a user would, not from the code's own metrics.

use std::path::Path;

use e2e::{agent_trace, summary};

pub(crate) const D_SAFE: f64 = 20.0; // uav.d-safe's default (docs/model.md)

fn positions(dir: &Path, n: usize) -> Vec<Vec<[f64; 2]>> {
    (0..n)
        .map(|i| agent_trace(dir, i).iter().map(|r| r.position).collect())
        .collect()
}

/// The least distance of two points each moving in a straight line at
/// constant speed over [0, 1] from `a0`/`b0` to `a1`/`b1`: the offset is
/// e(τ) = e0 + τ·(e1 − e0); |e|² is a parabola in τ with its vertex at
/// τ* = −e0·(e1 − e0)/|e1 − e0|², clamped to [0, 1].
fn closest(a0: [f64; 2], a1: [f64; 2], b0: [f64; 2], b1: [f64; 2]) -> f64 {
    let e0 = [a0[0] - b0[0], a0[1] - b0[1]];
    let e1 = [a1[0] - b1[0], a1[1] - b1[1]];
    let de = [e1[0] - e0[0], e1[1] - e0[1]];
    let dd = de[0] * de[0] + de[1] * de[1];
    let tau = if dd > 0.0 {
        (-(e0[0] * de[0] + e0[1] * de[1]) / dd).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = [e0[0] + tau * de[0], e0[1] + tau * de[1]];
    (x[0] * x[0] + x[1] * x[1]).sqrt()
}

/// The least closest approach over every pair and step, and the pair-steps
/// under d_safe.
fn separation(path: &[Vec<[f64; 2]>]) -> (f64, usize) {
    let (mut least, mut under) = (f64::INFINITY, 0);
    for a in 0..path.len() {
        for b in a + 1..path.len() {
            for k in 0..path[a].len().min(path[b].len()) - 1 {
                let d = closest(path[a][k], path[a][k + 1], path[b][k], path[b][k + 1]);
                least = least.min(d);
                under += (d < D_SAFE) as usize;
            }
        }
    }
    (least, under)
}

#[test]
fn closest_approach_by_hand() {
    // Head-on, 10 m apart at the start, swapping places: they meet at τ = ½.
    assert_eq!(
        closest([0.0, 0.0], [10.0, 0.0], [10.0, 0.0], [0.0, 0.0]),
        0.0
    );
    // Passing 3 m abreast: 3 m at τ = ½.
    let d = closest([0.0, 0.0], [10.0, 0.0], [10.0, 3.0], [0.0, 3.0]);
    assert!((d - 3.0).abs() < 1e-12);
    // Diverging: the start is the closest.
    assert_eq!(
        closest([0.0, 0.0], [-1.0, 0.0], [5.0, 0.0], [6.0, 0.0]),
        5.0
    );
}

#[test]
fn no_pair_under_d_safe_over_processes() {
    // Seed 7 of the paper's scenario squeezes one UAV between the two others
    // at step 32 (docs/model.md, "Several pairs"); seed 2 is another
    // closing run. Without the layer both come within d_safe. Over
    // processes under timeouts no stall reaches: a peer timed out would
    // fly another run than the one these numbers are of.
    for seed in ["7", "2"] {
        let dir = e2e::run_launch(
            "launch/single-3uav.toml",
            &format!("safety-{seed}"),
            &[&["--seed", seed][..], &e2e::PATIENT].concat(),
            false,
        );
        let (least, under) = separation(&positions(&dir, 3));
        assert!(least >= D_SAFE, "seed {seed}: {least} m");
        assert_eq!(under, 0, "seed {seed}");
        let t = summary(&dir).totals;
        assert!(t.min_separation_m.unwrap() >= D_SAFE);
        assert_eq!(t.separation_violations, 0);
        assert_eq!(t.safety_unmet, 0);
        // The layer did act: some step's command was bound by a peer.
        assert!(t.safety_bound > 0, "seed {seed}");
        // Velocities within v_max, and changes within a_max·dt (35 m/s,
        // 6 m/s² · 1 s: docs/model.md's defaults).
        for i in 0..3 {
            let v: Vec<[f64; 2]> = agent_trace(&dir, i).iter().map(|r| r.velocity).collect();
            for w in v.windows(2) {
                assert!((w[1][0].hypot(w[1][1])) <= 35.0 + 1e-6);
                assert!((w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) <= 6.0 + 1e-6);
            }
        }
    }
    // The same measurement sees the violations of the field alone.
    let off = e2e::run_launch(
        "launch/single-3uav.toml",
        "safety-off",
        &[
            "--seed",
            "7",
            "--in-process",
            "--set",
            "controller.safety=\"off\"",
        ],
        false,
    );
    let (least, under) = separation(&positions(&off, 3));
    assert!(least < D_SAFE && under > 0, "{least} m, {under}");
    assert_eq!(summary(&off).totals.separation_violations, under as u64);
}

#[test]
fn requested_links_are_granted_over_processes() {
    // Under the default rule ("either") the grant rate is read from the
    // traces: a request of i for j at step k
    // (`links_requested`) is granted when (i, j) is in `links_active` at k.
    // Over processes under timeouts no stall reaches: a peer timed out
    // is a link not granted.
    let dir = e2e::run_launch("launch/single-3uav.toml", "grant", &e2e::PATIENT, false);
    let (mut asked, mut granted) = (0u64, 0u64);
    for i in 0..3 {
        for r in agent_trace(&dir, i) {
            for j in &r.links_requested {
                asked += 1;
                granted += r.links_active.contains(j) as u64;
            }
        }
    }
    assert!(asked > 50, "{asked} requests");
    assert!(
        granted as f64 >= 0.95 * asked as f64,
        "{granted} of {asked}"
    );
    let t = summary(&dir).totals;
    assert_eq!(t.link_requests, asked);
    assert_eq!(t.links_granted, granted);
    // Under "both", the same scenario grants far fewer (the planner's
    // assumption the default rule removes).
    let both = e2e::run_launch(
        "launch/single-3uav.toml",
        "grant-both",
        &["--in-process", "--set", "planner.link-rule=\"both\""],
        false,
    );
    let t = summary(&both).totals;
    let rate = t.links_granted as f64 / t.link_requests as f64;
    assert!(rate < 0.95, "both: {rate}");
}

#[test]
fn roll_outs_without_the_layer_still_fly_it() {
    // `planner.rollout-safety = "off"` changes what the planner predicts,
    // not what the UAVs fly: seed 7's squeeze (above) stays outside d_safe,
    // the layer still binds, and the plans, so the traces, differ from the
    // as-flown prediction's.
    let run = |name: &str, extra: &[&str]| {
        let mut args = vec!["--seed", "7", "--in-process"];
        args.extend_from_slice(extra);
        e2e::run_launch("launch/single-3uav.toml", name, &args, false)
    };
    let off = run("rollout-off", &["--set", "planner.rollout-safety=\"off\""]);
    let flown = run("rollout-as-flown", &[]);
    let (least, under) = separation(&positions(&off, 3));
    assert!(least >= D_SAFE, "{least} m");
    assert_eq!(under, 0);
    let t = summary(&off).totals;
    assert_eq!(t.safety_unmet, 0);
    assert!(t.safety_bound > 0);
    assert_ne!(positions(&off, 3), positions(&flown, 3));
}

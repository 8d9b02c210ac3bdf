//! End to end: the wall-clock decision deadline of realtime runs
//! (`planner.deadline-ms`): a cut decision is recorded in the
//! trace and counted in the summary; runs without a deadline keep their
//! traces (no new field). Real processes over real iceoryx2, and in-process.

use std::fs;

use e2e::{agent_trace, run_launch, summary};

const LAUNCH: &str = "launch/single-3uav.toml";
const N: usize = 3;
const STEPS: usize = 20;

/// The flags of a realtime run of `steps` paced steps of 50 ms under the
/// deadline `deadline` (a `planner.deadline-ms=…` setting).
fn paced<'a>(steps: &'a str, deadline: &'a str) -> Vec<&'a str> {
    vec![
        "--realtime",
        "--set",
        "dt=0.05",
        "--set",
        steps,
        "--set",
        deadline,
    ]
}

#[test]
fn an_absurdly_short_deadline_cuts_every_decision_and_is_counted() {
    // 1 µs: less than one objective evaluation (about 4 µs, docs/results.md
    // "Performance"), so every decision with a problem to solve is cut.
    // 20 paced steps of 50 ms.
    let steps = format!("steps={STEPS}");
    for (name, in_process) in [("deadline-mp", false), ("deadline-ip", true)] {
        let mut extra = paced(&steps, "planner.deadline-ms=0.001");
        if in_process {
            extra.push("--in-process");
        } else {
            // Every step of every agent recorded: none may be timed out.
            extra.extend(e2e::PATIENT);
        }
        let dir = run_launch(LAUNCH, name, &extra, false);
        let s = summary(&dir);
        let mut total = 0;
        for i in 0..N {
            let recs = agent_trace(&dir, i);
            assert_eq!(recs.len(), STEPS, "{name} agent {i}: every step recorded");
            let cut = recs.iter().filter(|r| r.planner.deadline_missed).count();
            // Every step but those without an estimate to plan on (none
            // here: the first fix arrives at step 0) is cut.
            let planned = recs.iter().filter(|r| r.planner.evaluations > 0).count();
            assert_eq!(cut, planned, "{name} agent {i}");
            assert!(
                planned >= STEPS - 1,
                "{name} agent {i}: {planned} decisions"
            );
            // Each cut plan is still a plan: finite, with its centroid.
            for r in &recs {
                assert!(r.planner.objective.is_finite());
            }
            let counted = s.agents[i].planner.deadline_misses;
            assert_eq!(counted, cut as u64, "{name} agent {i}: summary");
            total += cut;
        }
        assert_eq!(
            s.totals.planner.deadline_misses, total as u64,
            "{name}: totals"
        );
    }
}

#[test]
fn without_a_deadline_the_trace_has_no_deadline_field() {
    let dir = run_launch(
        LAUNCH,
        "deadline-none",
        &["--in-process", "--set", "steps=5"],
        false,
    );
    for i in 0..N {
        let text = fs::read_to_string(dir.join(format!("agent-{i}.jsonl"))).unwrap();
        assert!(!text.contains("deadline_missed"), "agent {i}");
    }
    assert_eq!(summary(&dir).totals.planner.deadline_misses, 0);
}

/// docs/scaling.md: a realtime run whose deadline cut no decision has the
/// traces of the lockstep run byte for byte (the 64-UAV run there was
/// compared by hand). Here over real processes: 3 UAVs, 20 paced steps of
/// 50 ms under a 40 ms deadline, against the lockstep in-process run
/// without one. A decision takes about 0.3 ms (docs/results.md, "Performance"), so
/// nothing should be cut; should a stall of the machine cut one anyway,
/// the records before the first cut are compared (a cut changes its plan
/// and everything after it, never what came before).
#[test]
fn a_deadline_that_cuts_nothing_keeps_the_lockstep_traces() {
    let steps = format!("steps={STEPS}");
    // Over processes, under timeouts no stall reaches: a timed-out peer
    // would change the traces.
    let loose = run_launch(
        LAUNCH,
        "deadline-loose",
        &[&paced(&steps, "planner.deadline-ms=40")[..], &e2e::PATIENT].concat(),
        false,
    );
    let lockstep = run_launch(
        LAUNCH,
        "deadline-lockstep",
        &["--in-process", "--set", "dt=0.05", "--set", &steps],
        false,
    );
    let lines = |dir: &std::path::Path, i: usize| -> Vec<String> {
        fs::read_to_string(dir.join(format!("agent-{i}.jsonl")))
            .unwrap()
            .lines()
            .map(String::from)
            .collect()
    };
    // The first step any agent's decision was cut at (none: every step).
    let first_cut = (0..N)
        .filter_map(|i| {
            agent_trace(&loose, i)
                .iter()
                .position(|r| r.planner.deadline_missed)
        })
        .min()
        .unwrap_or(STEPS);
    for i in 0..N {
        let (p, l) = (lines(&loose, i), lines(&lockstep, i));
        assert_eq!((p.len(), l.len()), (STEPS, STEPS), "agent {i}");
        assert_eq!(p[..first_cut], l[..first_cut], "agent {i}");
    }
    let truth = |dir: &std::path::Path| fs::read_to_string(dir.join("truth.jsonl")).unwrap();
    assert_eq!(truth(&loose), truth(&lockstep));
}

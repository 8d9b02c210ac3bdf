//! The swarm launch files beyond the paper's sizes over real processes on
//! this 2-core machine (not timed). That the swarm files are the layout
//! `colro bench step` runs is checked in `orchestrator/study/src/bench_step.rs`.

use std::fs;

const LAUNCH: &str = "launch/swarm-16.toml";
/// Three steps after the connect phase: the first share on every link
/// opened in it (step 0), and two ordinary steps.
const STEPS: &str = "steps=3";

/// Under timeouts no stall reaches ([`e2e::PATIENT`]): no agent may be
/// lost, and the traces are compared.
fn run(name: &str, extra: &[&str]) -> std::path::PathBuf {
    e2e::run_launch(
        LAUNCH,
        name,
        &[&["--set", STEPS][..], &e2e::PATIENT, extra].concat(),
        false,
    )
}

#[test]
fn sixteen_agents_run_over_processes_to_the_end() {
    let out = run("swarm16", &[]);
    for i in 0..16 {
        assert_eq!(e2e::agent_trace(&out, i).len(), 3, "agent {i}");
    }
    assert!(e2e::summary(&out).lost_agents.is_empty());
    // The truth does not depend on the messages: the same as in process.
    let inproc = run("swarm16-truth", &["--in-process"]);
    assert!(
        fs::read(out.join("truth.jsonl")).unwrap() == fs::read(inproc.join("truth.jsonl")).unwrap()
    );
}

/// The agents' traces as well. Before the connect phase opened the inboxes
/// a step ahead, this failed in 4 of 4 debug runs: agent 15 missed at step 2
/// the first share of the 6 peers that opened a publisher on its inbox in
/// that step (docs/protocol.md, "Neighbourhoods").
#[test]
fn sixteen_agents_over_processes_match_in_process() {
    let multi = run("swarm16-multi", &[]);
    let inproc = run("swarm16-in", &["--in-process"]);
    for i in 0..16 {
        let name = format!("agent-{i}.jsonl");
        // Not assert_eq!: a difference would print two traces as bytes.
        assert!(
            fs::read(multi.join(&name)).unwrap() == fs::read(inproc.join(&name)).unwrap(),
            "{name}: in-process differs from multi-process"
        );
    }
}

/// 65 UAVs, one past a `u64`'s bits (launch/swarm-64.toml and one UAV
/// more): every set of agents is wider than a word, and each agent plans
/// among itself and its 63 nearest peers (every UAV hears all 64 others).
/// Over real processes and iceoryx2 the traces are the in-process ones,
/// and no agent is lost.
#[test]
fn sixty_five_agents_over_processes_match_in_process() {
    let dir = e2e::fresh_dir("swarm65-launch");
    let launch = dir.join("swarm-65.toml");
    let text = fs::read_to_string(e2e::workspace().join("launch/swarm-64.toml")).unwrap();
    fs::write(
        &launch,
        text.replace("scenario = \"swarm-64\"", "scenario = \"swarm-65\"")
            + "\n[[uavs]]\nid = 64\nposition = [-700.0, 300.0]\n",
    )
    .unwrap();
    let launch = launch.to_str().unwrap();
    let sets = [&["--set", STEPS][..], &e2e::PATIENT].concat();
    let multi = e2e::run_launch(launch, "swarm65-multi", &sets, false);
    let inproc = e2e::run_launch(
        launch,
        "swarm65-in",
        &[&sets[..], &["--in-process"]].concat(),
        false,
    );
    assert!(e2e::summary(&multi).lost_agents.is_empty());
    for name in (0..65)
        .map(|i| format!("agent-{i}.jsonl"))
        .chain(["truth.jsonl".to_string()])
    {
        assert!(
            fs::read(multi.join(&name)).unwrap() == fs::read(inproc.join(&name)).unwrap(),
            "{name}: in-process differs from multi-process"
        );
    }
    assert_eq!(e2e::agent_trace(&multi, 64).len(), 3);
}

//! End to end, real processes over real iceoryx2: several targets (paper
//! III-B, Fig. 8: five UAVs, three targets). Each test has its own run id
//! and directory.

use std::fs;

use colro_core::trace::AgentRecord;
use e2e::{agent_trace, assert_ok, colro, fresh_dir, summary, truth_trace};

const LAUNCH: &str = "launch/multi-5uav-3tgt.toml";
const N: usize = 5;
const M: usize = 3;

fn run(name: &str, extra: &[&str]) -> std::path::PathBuf {
    e2e::run_launch(LAUNCH, name, extra, false)
}

#[test]
fn five_uavs_three_targets_over_processes() {
    // Compared with in process: under timeouts no stall reaches.
    let mp = run("multi-mp", &e2e::PATIENT);
    let ip = run("multi-ip", &["--in-process"]);
    // The same bytes in both modes.
    for name in (0..N)
        .map(|i| format!("agent-{i}.jsonl"))
        .chain(["truth.jsonl".to_string()])
    {
        assert_eq!(
            fs::read(mp.join(&name)).unwrap(),
            fs::read(ip.join(&name)).unwrap(),
            "{name}: in-process differs from multi-process"
        );
    }
    let truth = truth_trace(&mp);
    let steps = truth.len();
    let agents: Vec<Vec<AgentRecord>> = (0..N).map(|i| agent_trace(&mp, i)).collect();
    for (i, recs) in agents.iter().enumerate() {
        assert_eq!(recs.len(), steps, "agent {i}");
        // Every target ends tracked by every agent: over the last 20 steps
        // the position error is well below (under half) the sensor's range
        // noise σ_r = η_r · max(r0, range) at that range (η_r = 0.1,
        // r0 = 50 m in the launch file) — a filtered estimate, not a fix.
        for l in 0..M {
            let ratios: Vec<f64> = recs[steps - 20..]
                .iter()
                .map(|r| {
                    let x = truth[r.k as usize].targets[l].state;
                    let mean = r.targets[l].mean.as_ref().unwrap();
                    let e = (mean[0] - x[0]).hypot(mean[1] - x[1]);
                    let d = (r.position[0] - x[0]).hypot(r.position[1] - x[1]);
                    e / (0.1 * d.max(50.0))
                })
                .collect();
            let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
            assert!(mean < 0.5, "agent {i} target {l}: error/σ_r = {mean:.3}");
        }
        // The assignment is recorded at every step, and names real targets.
        for r in recs {
            let a = r.assignment.as_ref();
            let a = a.unwrap_or_else(|| panic!("agent {i} k {}: no assignment", r.k));
            for &t in &a.targets {
                assert!((t as usize) < M);
            }
        }
    }
    // Coverage: once every UAV has chosen (step 0's choice is announced at
    // step 1), every target is followed by some UAV at every step.
    let followed_by = |r: &AgentRecord| r.assignment.as_ref().unwrap().targets.clone();
    for k in 0..steps {
        let followed: u64 = agents
            .iter()
            .flat_map(|recs| followed_by(&recs[k]))
            .fold(0, |acc, t| acc | 1 << t);
        assert_eq!(followed, 0b111, "step {k}: targets followed {followed:03b}");
    }
    // summary.json: one entry per target, followed_by from the traces.
    let s = summary(&mp);
    assert_eq!(s.targets.len(), M);
    for (l, t) in s.targets.iter().enumerate() {
        assert_eq!(t.id, l as u32);
        assert_eq!(t.per_agent.len(), N);
        let by: u64 = t.followed_by.iter().map(|f| f.steps).sum();
        let counted = agents
            .iter()
            .flatten()
            .filter(|r| followed_by(r).contains(&(l as u32)))
            .count() as u64;
        assert_eq!(by, counted, "target {l}: followed_by");
    }
    let cost: f64 = s.communication_cost_by_step.iter().sum();
    let energy = s.totals.energy_used;
    assert!(
        (cost - energy).abs() <= 1e-9 * energy.max(1.0),
        "{cost} vs {energy}"
    );
    // Far less communication than the centralized benchmark.
    let c = run("multi-central", &["--in-process", "--mode", "centralized"]);
    let (mine, central) = (s.totals.messages_sent, summary(&c).totals.messages_sent);
    assert!(mine < central, "messages {mine} vs centralized {central}");
}

#[test]
fn bad_multi_target_input_fails_before_anything_starts() {
    let dir = fresh_dir("multi-bad");
    let text = fs::read_to_string(e2e::workspace().join(LAUNCH)).unwrap();
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "threshold",
            text.replace("threshold = 500.0", "threshold = 0.0"),
            "clustering.threshold",
        ),
        (
            "duplicate",
            text.replace(
                "id = 2\nposition = [100.0, 0.0]",
                "id = 1\nposition = [100.0, 0.0]",
            ),
            "duplicate target id 1",
        ),
        (
            // Five UAVs, six targets.
            "fewer-uavs",
            text.clone()
                + "\n[[targets]]\nid = 3\nposition = [0.0, 0.0]\nvelocity = [1.0, 0.0]\n\
                   [[targets]]\nid = 4\nposition = [0.0, 10.0]\nvelocity = [1.0, 0.0]\n\
                   [[targets]]\nid = 5\nposition = [0.0, 20.0]\nvelocity = [1.0, 0.0]\n",
            "at least as many UAVs as targets",
        ),
    ];
    for (name, body, expect) in cases {
        let file = dir.join(format!("{name}.toml"));
        fs::write(&file, body).unwrap();
        let out = dir.join(format!("run-{name}"));
        let o = colro(&[
            "run",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{name}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(&format!("{name}.toml")) && err.contains(expect),
            "{name}: {err}"
        );
        assert!(
            !out.exists(),
            "{name}: no run directory for a rejected launch file"
        );
    }
    // More targets than the wire's slots (MAX_TARGETS = 16), with as many UAVs.
    let mut many = String::from("[planner]\nhorizon = 2\n");
    for l in 0..17 {
        many += &format!("[[targets]]\nid = {l}\nposition = [{l}.0, 0.0]\nvelocity = [1.0, 0.0]\n");
    }
    for i in 0..17 {
        many += &format!("[[uavs]]\nid = {i}\nposition = [{i}.0, -100.0]\n");
    }
    let file = dir.join("slots.toml");
    fs::write(&file, many).unwrap();
    let o = colro(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        dir.join("run-slots").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("at most 16"), "{err}");
}

#[test]
fn studies_run_multi_target_files() {
    // Monte Carlo and sweep take several targets: short runs, both solvers.
    let dir = fresh_dir("multi-studies");
    let mc = dir.join("mc");
    let o = colro(&[
        "monte-carlo",
        LAUNCH,
        "--runs",
        "2",
        "--set",
        "steps=20",
        "--out",
        mc.to_str().unwrap(),
        "--quiet",
    ]);
    assert_ok(&o);
    let runs = fs::read_to_string(mc.join("runs.csv")).unwrap();
    // A header and two runs per solver.
    assert_eq!(runs.lines().count(), 1 + 2 * 2, "{runs}");
    let sw = dir.join("sweep");
    let o = colro(&[
        "sweep",
        LAUNCH,
        "--p",
        "0.05,0.5",
        "--seeds",
        "1",
        "--set",
        "steps=20",
        "--out",
        sw.to_str().unwrap(),
    ]);
    assert_ok(&o);
    assert!(sw.join("sweep.json").exists());
    // And no-comm: no message, every target still followed by someone.
    let nc = run(
        "multi-nocomm",
        &["--in-process", "--mode", "no-comm", "--set", "steps=20"],
    );
    let s = summary(&nc);
    assert_eq!(s.totals.messages_sent, 0);
    for t in &s.targets {
        assert!(!t.followed_by.is_empty(), "{t:?}");
    }
}

#[test]
fn the_centralized_benchmark_follows_every_target_after_the_split() {
    // docs/model.md, "Baselines": the centralized swarm's links pull
    // nothing, so a swarm that splits over the targets is not held together.
    // With the pull, the one UAV on target 0 of seed 1 ended 1993 m from it;
    // without, the nearest UAV to each target stays within 42 m after the
    // first 30 s (65 m over seeds 1-3 of both multi-target files). The
    // bound, 150 m, is over twice the worst measured and far below the 2 km
    // of the failure.
    // 80 steps: by step 60 the pulled swarm's UAV had fallen 701 m behind.
    let dir = run(
        "multi-central-follows",
        &["--in-process", "--mode", "centralized", "--set", "steps=80"],
    );
    let truth = truth_trace(&dir);
    let agents: Vec<Vec<AgentRecord>> = (0..N).map(|i| agent_trace(&dir, i)).collect();
    for (k, t) in truth.iter().enumerate().skip(30) {
        for target in &t.targets {
            let [tx, ty, ..] = target.state;
            let nearest = agents
                .iter()
                .map(|a| {
                    let [x, y] = a[k].position;
                    (x - tx).hypot(y - ty)
                })
                .fold(f64::INFINITY, f64::min);
            assert!(
                nearest < 150.0,
                "k {k}, target {}: nearest UAV {nearest:.0} m away",
                target.id
            );
        }
    }
}

//! Faults injected into real processes over real iceoryx2: crashes, stalls,
//! interrupts, hostile messages, an empty battery and bad launch files.
//! Every test has its own run id and directory. A test that injects a
//! fault into a run holds the run ([`e2e::HELD`]: more steps than it
//! needs), waits for what it must see (a record, a log line), then ends
//! the run itself ([`e2e::interrupt`]): no run has to be long enough for
//! the fault to land.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::thread::sleep;
use std::time::{Duration, Instant};

use colro_core::trace::{AgentRecord, Rejected, TruthRecord};
use e2e::{
    HELD, Held, LOSS, PATIENT, agent_trace, assert_ok, bin_dir, colro, fresh_dir, interrupt,
    interrupted_jsonl, kill, last_k, log_field, pid_of, processes_of, run_id, start_with,
    stderr_of, steps_of, truth_trace, wait_log, wait_records, wait_trace, whole_records, workspace,
};
use serde_json::Value;

const LAUNCH: &str = "launch/single-3uav.toml";

/// `colro run` held in the background ([`HELD`]) with `extra`, under the
/// timeouts of a run that loses an agent ([`LOSS`]).
fn start_held(out: &Path, id: &str, extra: &[&str]) -> Held {
    start_with(out, id, &[&HELD[..], extra].concat(), &LOSS)
}

/// `colro run` in the background with timeouts no stall reaches
/// ([`PATIENT`]): for the tests that inject no loss and compare traces, so
/// that a loaded machine cannot turn a slow peer into a lost one.
fn start_patient(out: &Path, id: &str, extra: &[&str]) -> Held {
    start_with(out, id, extra, &PATIENT)
}

/// The steps of every record, 0 on: none missing.
fn every_step<R>(recs: &[R]) -> Vec<u64> {
    (0..recs.len() as u64).collect()
}

/// Agent `i`'s trace in run `out` as a run ended by [`interrupt`] left it.
fn interrupted_trace(out: &Path, i: usize) -> Vec<AgentRecord> {
    interrupted_jsonl(&out.join(format!("agent-{i}.jsonl")))
}

/// The "declared lost" lines of run `out`'s target-sim log, each as (k,
/// the set lost as a bit mask).
fn declared_lost(out: &Path) -> Vec<(u64, String)> {
    fs::read_to_string(out.join("target-sim.log"))
        .unwrap()
        .lines()
        .filter(|l| l.contains("declared lost"))
        .map(|l| {
            let f = |key: &str| log_field(l, key).unwrap();
            (f("k").parse().unwrap(), f("lost").to_string())
        })
        .collect()
}

fn shm_files_of(id: &str) -> Vec<PathBuf> {
    let prefix = format!("colro_{id}_");
    let mut found = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        let mut stack = vec![PathBuf::from(dir)];
        while let Some(d) = stack.pop() {
            for e in fs::read_dir(&d).into_iter().flatten().flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                } else if e.file_name().to_string_lossy().starts_with(&prefix) {
                    found.push(p);
                }
            }
        }
    }
    found
}

/// The iceoryx2 node directories (`<root>/nodes/<node id>`) holding run
/// `id`'s files.
fn node_dirs_of(id: &str) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = shm_files_of(id)
        .into_iter()
        .filter_map(|f| Some(f.parent()?.to_path_buf()))
        .filter(|d| {
            d.parent()
                .and_then(Path::file_name)
                .is_some_and(|n| n == "nodes")
        })
        .collect();
    dirs.sort();
    dirs.dedup();
    dirs
}

#[test]
fn a_killed_agent_is_lost_and_the_others_finish() {
    killed_agent_lost("kill", &[]);
}

/// Agent 1 of a held run `name` (with `extra` arguments; zenoh.rs: over
/// zenoh) killed at its 20th record: target-sim times it out and flies its
/// UAV by its failsafe, the others run on without it — 30 steps past the
/// loss are waited for — and the run says it lost it.
pub(crate) fn killed_agent_lost(name: &str, extra: &[&str]) {
    let dir = fresh_dir(name);
    let out = dir.join("run");
    let id = run_id(name);
    let run = start_held(&out, &id, extra);
    wait_records(&out, 1, 20);
    kill(pid_of(&id, "agent", "--id 1"), "-KILL");
    // target-sim flies its UAV by its failsafe from its last reported
    // state, which it logs once it has timed the agent out.
    let line = wait_log(&out.join("target-sim.log"), "agent 1's failsafe", |l| {
        l.contains("lost agent's UAV halts") && log_field(l, "agent") == Some("1")
    });
    let field = |name: &str| -> f64 { log_field(&line, name).unwrap().parse().unwrap() };
    let lost_at = field("k") as u64;
    for i in [0, 2] {
        wait_trace(&out, i, "30 steps past the loss", |r| {
            last_k(r).is_some_and(|k| k >= lost_at + 30)
        });
    }
    let said = stderr_of(&interrupt(run));
    assert!(
        said.contains("agent-1 ended with"),
        "the loss is reported: {said}"
    );
    assert_eq!(
        declared_lost(&out),
        [(lost_at, "1".to_string())],
        "agent 1 alone lost"
    );
    let mut longest = 0;
    for i in [0, 2] {
        let recs = interrupted_trace(&out, i);
        assert_eq!(steps_of(&recs), every_step(&recs), "survivor {i}");
        longest = longest.max(recs.len());
    }
    // The run was interrupted: its summary is of the steps it went, with
    // agent 1 alone lost, and no clock (nothing wrote summary.json).
    let summary = colro(&["summary", out.to_str().unwrap(), "--json"]);
    assert_ok(&summary);
    // The orchestrator's object (summary.json's figures and the table's),
    // read as JSON.
    let s: Value = serde_json::from_slice(&summary.stdout).unwrap();
    assert_eq!(s["steps_run"], longest as u64, "{s}");
    assert_eq!(s["lost_agents"], serde_json::json!([1]), "{s}");
    assert!(s["wall_s"].is_null(), "{s}");
    let dead = agent_trace(&out, 1); // valid records, every line
    assert!(dead.len() >= 20, "{} records", dead.len());
    assert_eq!(steps_of(&dead), every_step(&dead));
    // Its last record is of a step before the one it was lost at, or of
    // that step if the done it sent just before the kill died with it
    // (zenoh's, still queued).
    assert!(
        (dead.len() as u64) <= lost_at + 1,
        "agent 1 recorded step {} but was lost at {lost_at}",
        dead.len() - 1
    );
    assert!(
        interrupted_jsonl::<TruthRecord>(&out.join("truth.jsonl")).len() >= longest,
        "target-sim did not stall"
    );
    // target-sim flies its UAV by its failsafe from its last reported
    // state: braking by a-max (6 m/s², dt 1 s: 6 m/s less each step) to
    // rest, moving by the new velocity each step. Its peers predict it so
    // from its last beacon, the same state (docs/model.md, "Collision
    // freedom"), so from the step after it was declared lost their safety
    // layer's picture of it is the truth: it counts agent 1 `inside`
    // d-safe exactly when it is. (The distance is not asserted: a UAV can
    // brake into a peer's d-safe faster than the peer can leave, and
    // `inside` is how the trace says so.) Over every step the survivors
    // recorded.
    let mut halted = vec![([field("x"), field("y")], [field("vx"), field("vy")])];
    while halted.len() < longest {
        let (p, v) = *halted.last().unwrap();
        let speed = (v[0] * v[0] + v[1] * v[1]).sqrt();
        let f = if speed <= 6.0 {
            0.0
        } else {
            (speed - 6.0) / speed
        };
        let v = [v[0] * f, v[1] * f];
        halted.push(([p[0] + v[0], p[1] + v[1]], v));
    }
    for i in [0, 2] {
        let recs = interrupted_trace(&out, i);
        for r in recs.iter().filter(|r| r.k > lost_at) {
            let k = r.k;
            let (q, _) = halted[(k - lost_at) as usize];
            let p = r.position;
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
            let inside = r.safety.inside.contains(&1);
            if (d - crate::safety::D_SAFE).abs() > 1e-6 {
                assert_eq!(inside, d < crate::safety::D_SAFE, "agent {i} k {k}: {d} m");
            }
        }
        // After the kill, the survivors saw agent 1 as lost and linked
        // with it no more.
        let last = recs.last().unwrap();
        assert!(!last.links_active.contains(&1), "agent {i}: {last:?}");
    }
}

/// The connect phase with an agent that never comes up (its process sleeps
/// instead of starting): target-sim waits the start-up timeout for its
/// ready, then the other two connect and run without it. Nobody waits for
/// it after the connect phase, so no timeout but the start-up one is
/// reached: the others' verdict (agent 1 lost, and no one else, at every
/// step) depends on no stall.
#[test]
fn an_agent_that_never_comes_up_is_left_out_and_the_others_run() {
    let dir = fresh_dir("never-up");
    let bin = e2e::sleeper_bin_dir(&dir, 1);
    let out = dir.join("run");
    let id = run_id("never-up");
    let run = Command::new(bin_dir().join("colro"))
        .args([
            "run",
            LAUNCH,
            "--out",
            out.to_str().unwrap(),
            "--run-id",
            &id,
            "--quiet",
        ])
        .args(HELD)
        .args(["--set", "protocol.startup-timeout-ms=1500"])
        .args(PATIENT)
        .current_dir(workspace())
        .env("COLRO_BIN_DIR", &bin)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map(Held::new)
        .unwrap();
    e2e::assert_never_up_left_out(run, &out, &id, 20);
    let log = fs::read_to_string(out.join("target-sim.log")).unwrap();
    assert!(log.contains("agents connected agents=2"), "{log}");
}

#[test]
fn a_restarted_agent_rejoins_with_a_fresh_filter() {
    let dir = fresh_dir("restart");
    let out = dir.join("run");
    let id = run_id("restart");
    let run = start_held(&out, &id, &["--restart"]);
    wait_records(&out, 1, 20);
    kill(pid_of(&id, "agent", "--id 1"), "-KILL");
    // The killed agent's node is dead until the restarted one, which
    // comes up with its replacement, removes it (the run's processes do
    // not scan for dead nodes on every open: docs/protocol.md).
    let log = out.join("agent-1.log");
    wait_log(&log, "the dead node's cleanup", |l| {
        l.contains("dead nodes of the run cleaned up cleaned=1")
    });
    assert_eq!(msgs::nodes_of(&id).unwrap().1, 0, "a dead node is left");
    let back: u64 = log_field(
        &wait_log(&log, "its return", |l| l.contains("rejoined the run")),
        "k",
    )
    .unwrap()
    .parse()
    .unwrap();
    // 100 steps back: its estimate has converged again by then.
    let settled = back + 100;
    wait_trace(&out, 1, "100 steps after its return", |r| {
        last_k(r).is_some_and(|k| k >= settled)
    });
    let said = stderr_of(&interrupt(run));
    assert!(
        said.contains("agent-1 ended with"),
        "the failure is reported: {said}"
    );
    // Restarted once.
    assert!(said.contains("restarted agent-1 (restart 1 of"), "{said}");
    assert!(!said.contains("(restart 2 of"), "{said}");
    // Every whole line a record, the killed agent's last one too.
    let recs = interrupted_trace(&out, 1);
    let (ks, gap) = e2e::steps_with_gap(&recs);
    assert!(ks[gap + 1] > ks[gap] + 1);
    assert_eq!(ks[gap + 1], back, "its log and its trace agree");
    let back = &recs[gap + 1];
    assert!(
        back.targets[0].prior_mean.is_none(),
        "filter re-initialized from fresh measurements"
    );
    assert!(back.targets[0].mean.is_some());
    assert!(
        ks.windows(2).all(|w| w[1] > w[0]),
        "steps strictly increase"
    );
    // Its estimate converges again: error 100 steps after its return like
    // its peers'.
    let truth: Vec<TruthRecord> = interrupted_jsonl(&out.join("truth.jsonl"));
    let err = |r: &AgentRecord| {
        let m = r.targets[0].mean.as_ref().unwrap();
        let t = truth[r.k as usize].targets[0].state;
        ((m[0] - t[0]).powi(2) + (m[1] - t[1]).powi(2)).sqrt()
    };
    let then = recs.iter().find(|r| r.k == settled).unwrap();
    // 60 m: several times the steady-state error (~5 m), far below the
    // ~200 m of a first fix at range.
    assert!(err(then) < 60.0, "{}", err(then));
}

/// Agent 1 of a held run `name` (with `extra` arguments and `timeouts`;
/// zenoh.rs: over zenoh) frozen by SIGSTOP at its 20th record: the others
/// wait one step timeout, go on without it for 50 steps, and it catches
/// up when resumed, skipping the steps it was frozen for; target-sim logs
/// both.
pub(crate) fn frozen_agent_not_waited_for(name: &str, extra: &[&str], timeouts: &[&str]) {
    let dir = fresh_dir(name);
    let out = dir.join("run");
    let id = run_id(name);
    // The target drifts slowly, so it stays in the region for all the
    // steps.
    let extra = [&HELD[..], &["--set", "target-model.q=1e-6"], extra].concat();
    let run = start_with(&out, &id, &extra, timeouts);
    wait_records(&out, 1, 20);
    let pid = pid_of(&id, "agent", "--id 1");
    kill(pid, "-STOP");
    e2e::wait_stopped(pid);
    let a0 = out.join("agent-0.jsonl");
    let frozen_at = whole_records::<AgentRecord>(&a0).len() as u64;
    // The others stall one step timeout, then go on.
    wait_records(&out, 0, frozen_at as usize + 50);
    let resumed_at = whole_records::<AgentRecord>(&a0).len() as u64;
    kill(pid, "-CONT");
    wait_trace(&out, 1, "20 steps after its resume", |r| {
        last_k(r).is_some_and(|k| k >= resumed_at + 20)
    });
    interrupt(run);
    // One gap: from about where agent 0 was when it froze (agent 1 may
    // have been a step ahead, and may finish a step it was sent before
    // it was timed out) to no earlier than where agent 0 was when it
    // resumed.
    let (ks, gap) = e2e::steps_with_gap(&interrupted_trace(&out, 1));
    assert!(ks[gap] <= frozen_at + 2, "{} then {frozen_at}", ks[gap]);
    assert!(
        ks[gap + 1] >= resumed_at,
        "{} then {resumed_at}",
        ks[gap + 1]
    );
    assert_eq!(
        ks[..=gap],
        (0..=ks[gap]).collect::<Vec<_>>(),
        "before the gap"
    );
    assert!(
        ks[gap + 1..].windows(2).all(|w| w[1] == w[0] + 1),
        "after the gap: {:?}",
        &ks[gap + 1..]
    );
    for i in [0, 2] {
        let recs = interrupted_trace(&out, i);
        assert_eq!(steps_of(&recs), every_step(&recs), "agent {i}");
    }
    // The freeze is reported: lost, then re-admitted.
    let lost = declared_lost(&out);
    assert_eq!(lost.len(), 1, "{lost:?}");
    assert_eq!(lost[0].1, "1", "{lost:?}");
    wait_log(&out.join("target-sim.log"), "agent 1 re-admitted", |l| {
        l.contains("re-admitting agents") && log_field(l, "ids") == Some("1")
    });
}

#[test]
fn a_frozen_agent_is_not_waited_for_and_catches_up_on_resume() {
    frozen_agent_not_waited_for("freeze", &[], &LOSS);
}

#[test]
fn killing_target_sim_ends_the_run_with_a_clear_error() {
    let dir = fresh_dir("simkill");
    let out = dir.join("run");
    let id = run_id("simkill");
    // Held: the run ends by the kill, not by its steps.
    let run = start_held(&out, &id, &[]);
    wait_records(&out, 0, 20);
    kill(pid_of(&id, "target-sim", ""), "-KILL");
    let o = run.wait_with_output();
    assert_eq!(o.status.code(), Some(1));
    let err = stderr_of(&o);
    assert!(err.contains("target-sim"), "{err}");
    let truth = truth_trace(&out); // panics on an invalid line
    for i in 0..3 {
        let recs = agent_trace(&out, i);
        // Each agent stopped where target-sim did: no step of its own.
        assert!(
            !recs.is_empty() && recs.len() <= truth.len(),
            "agent {i}: {} records, truth {}",
            recs.len(),
            truth.len()
        );
    }
    assert_eq!(processes_of(&id), 0, "no process of the run is left");
    assert!(shm_files_of(&id).is_empty());
}

#[test]
fn a_signal_to_the_whole_process_group_is_an_interrupt() {
    // Ctrl-C in a terminal, or `kill -TERM -PGID`, reaches the children
    // too, and a child's death could arrive before colro's own signal: it
    // exited 1, "target-sim ended with signal 15", about 1 run in 10
    //. Each signal, three times.
    use std::io::Read;
    use std::os::unix::process::CommandExt;
    for sig in ["INT", "TERM"] {
        for round in 0..3 {
            let dir = fresh_dir(&format!("pgrp-{sig}-{round}"));
            let out = dir.join("run");
            let id = run_id(&format!("pg{}{round}", sig.to_lowercase()));
            let mut run = Command::new(bin_dir().join("colro"))
                .args([
                    "run",
                    LAUNCH,
                    "--out",
                    out.to_str().unwrap(),
                    "--run-id",
                    &id,
                    "--quiet",
                ])
                .args(HELD)
                .current_dir(workspace())
                .env_remove("COLRO_BIN_DIR")
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .process_group(0)
                .spawn()
                .map(Held::new)
                .expect("starting colro");
            wait_records(&out, 2, 3);
            // The negative pid: the whole group, colro and its children.
            let group = format!("-{}", run.id());
            let ok = Command::new("kill")
                .args([&format!("-{sig}"), "--", &group])
                .status()
                .unwrap();
            assert!(ok.success());
            let status = run.wait().unwrap();
            let mut err = String::new();
            run.stderr.take().unwrap().read_to_string(&mut err).unwrap();
            assert_eq!(status.code(), Some(130), "SIG{sig} round {round}: {err}");
            assert!(err.contains("interrupted"), "{err}");
            assert!(!err.contains("ended with"), "SIG{sig} round {round}: {err}");
            assert_eq!(processes_of(&id), 0, "every child ended");
        }
    }
}

#[test]
fn sigint_and_sigterm_end_every_child_and_remove_shared_memory() {
    for sig in ["-INT", "-TERM"] {
        let dir = fresh_dir(&format!("sig{sig}"));
        let out = dir.join("run");
        let id = run_id(&format!("sig{}", &sig[1..].to_lowercase()));
        let mut run = start_held(&out, &id, &[]);
        wait_records(&out, 2, 10);
        // colro, target-sim and three agents carry the run id: the probe sees them.
        assert_eq!(processes_of(&id), 5, "{sig}: the run is up");
        kill(run.id(), sig);
        let status = run.wait().unwrap();
        assert_eq!(status.code(), Some(130), "{sig}");
        assert_eq!(processes_of(&id), 0, "{sig}: every child ended");
        assert!(
            shm_files_of(&id).is_empty(),
            "{sig}: {:?}",
            shm_files_of(&id)
        );
        for i in 0..3 {
            assert!(!agent_trace(&out, i).is_empty());
        }
    }
}

#[test]
fn clean_removes_what_a_sigkilled_run_left() {
    let dir = fresh_dir("sigkill");
    let out = dir.join("run");
    let id = run_id("sigkill");
    let mut run = start_held(&out, &id, &[]);
    wait_records(&out, 2, 10);
    assert_eq!(processes_of(&id), 5, "the run is up");
    // target-sim's node and the agents' (the orchestrator has none).
    let nodes = node_dirs_of(&id);
    assert_eq!(nodes.len(), 4, "{nodes:?}");
    kill(run.id(), "-KILL");
    run.wait().unwrap();
    // The children die with their parent (PR_SET_PDEATHSIG)…
    let deadline = Instant::now() + Duration::from_secs(30);
    while processes_of(&id) > 0 {
        assert!(
            Instant::now() < deadline,
            "children outlived a SIGKILLed orchestrator"
        );
        sleep(Duration::from_millis(20));
    }
    // …and `colro clean` removes their shared memory, and the nodes'
    // directories it leaves empty (thousands slowed every start-up).
    assert_ok(&colro(&["clean", "--run-id", &id]));
    assert!(shm_files_of(&id).is_empty(), "{:?}", shm_files_of(&id));
    for d in &nodes {
        assert!(!d.exists(), "{} is left", d.display());
    }
}

#[test]
fn a_stopped_agent_does_not_outlive_a_sigkilled_orchestrator() {
    // with SIGTERM as the parent-death signal a stopped
    // agent kept it pending and lived on under PID 1.
    let dir = fresh_dir("sigkill-stopped");
    let out = dir.join("run");
    let id = run_id("sigkill-stop");
    let mut run = start_held(&out, &id, &[]);
    wait_records(&out, 2, 5);
    let agent = pid_of(&id, "agent", "--id 1");
    kill(agent, "-STOP");
    kill(run.id(), "-KILL");
    run.wait().unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    while processes_of(&id) > 0 {
        assert!(
            Instant::now() < deadline,
            "{} process(es) outlived a SIGKILLed orchestrator",
            processes_of(&id)
        );
        sleep(Duration::from_millis(20));
    }
    assert_ok(&colro(&["clean", "--run-id", &id]));
    assert!(shm_files_of(&id).is_empty(), "{:?}", shm_files_of(&id));
}

#[test]
fn two_runs_at_once_never_see_each_others_messages() {
    let dir = fresh_dir("twin");
    let (oa, ob) = (dir.join("a"), dir.join("b"));
    let mut a = start_patient(&oa, &run_id("twin-a"), &[]);
    let mut b = start_patient(&ob, &run_id("twin-b"), &["--seed", "7"]);
    assert!(a.wait().unwrap().success());
    assert!(b.wait().unwrap().success());
    // Each equals its own in-process reference: nothing crossed over.
    for (out, seed) in [(&oa, "1"), (&ob, "7")] {
        let refdir = dir.join(format!("ref{seed}"));
        assert_ok(&colro(&[
            "run",
            LAUNCH,
            "--in-process",
            "--seed",
            seed,
            "--out",
            refdir.to_str().unwrap(),
            "--quiet",
        ]));
        for name in ["agent-0.jsonl", "agent-1.jsonl", "agent-2.jsonl"] {
            assert_eq!(
                fs::read(out.join(name)).unwrap(),
                fs::read(refdir.join(name)).unwrap(),
                "seed {seed} {name}"
            );
        }
    }
}

#[test]
fn an_empty_battery_stops_sending_and_keeps_tracking() {
    let dir = fresh_dir("battery");
    let out = dir.join("run");
    // 3 units at 0.25 a message: 12 messages, then nothing. Every step
    // of every agent is recorded, and its fusion checked: no peer or agent
    // may be timed out (PATIENT).
    let id = run_id("battery");
    let args = [
        "run",
        LAUNCH,
        "--out",
        out.to_str().unwrap(),
        "--run-id",
        &id,
        "--quiet",
        "--set",
        "uav.battery=3",
    ];
    assert_ok(&colro(&[&args[..], &PATIENT].concat()));
    for i in 0..3 {
        let recs = agent_trace(&out, i);
        assert_eq!(recs.len(), 150);
        let sent: u64 = recs.iter().map(|r| r.sent).sum();
        assert!(sent <= 12, "agent {i} sent {sent}");
        let empty = recs
            .iter()
            .position(|r| r.energy_left < 0.25)
            .expect("the battery ran out");
        for r in &recs[empty + 1..] {
            assert_eq!(r.sent, 0);
            assert!(r.links_requested.is_empty());
            assert!(
                r.fused.iter().any(|f| f.sender as usize == i),
                "agent {i} k {}: own fix fused",
                r.k
            );
            assert!(r.targets[0].mean.is_some());
        }
        assert!(recs.iter().all(|r| r.energy_left >= 0.0));
    }
}

/// Every field of a record but `rejected`.
fn without_rejected(r: &AgentRecord) -> AgentRecord {
    AgentRecord {
        rejected: Rejected::default(),
        ..r.clone()
    }
}

#[test]
fn hostile_messages_are_rejected_counted_and_change_nothing() {
    let dir = fresh_dir("rogue");
    let out = dir.join("run");
    let id = run_id("rogue");
    // Held until every rogue has sent all it has and the victims have
    // counted what they rejected, however long that takes; no timeout
    // reached, so the traces depend on the rogues alone. The target
    // drifts slowly, so it stays in the region for all the steps.
    let q = ["--set", "target-model.q=1e-6"];
    let run = start_patient(&out, &id, &[&HELD[..], &q].concat());
    // The rogues join a run under way: started with it, one could create
    // the run's node before `colro run` checks that the run id is free
    // (exit 2), or a service before target-sim fixes its limits.
    wait_records(&out, 0, 1);
    let rogue = |victim: &str, name: &str, claim: &str, attack: &str, rate: &str, count: &str| {
        Command::new(env!("CARGO_BIN_EXE_rogue"))
            .args([
                "--run-id", &id, "--n", "3", "--victim", victim, "--name", name, "--claim", claim,
                "--attack", attack, "--rate", rate, "--count", count,
            ])
            .stdout(Stdio::piped())
            // The rogue leaves the run's services about when the run's own
            // processes do; iceoryx2 in whichever leaves second may then warn
            // that "the static storage was already removed" (16 such lines
            // in a debug CI run): two processes removing the same service
            // file, not a broken machine. That goes in a failure's message,
            // not in the test output a newcomer reads.
            .stderr(Stdio::piped())
            .spawn()
            .expect("rogue")
    };
    // A node named like agent 1 sends garbage as agent 1 to agent 0; a
    // node named agent-40 claims to be a UAV that does not exist; a plain
    // rogue impersonates agent 0 with valid-looking fixes, as a flood.
    let r0 = rogue(
        "0",
        "agent-1",
        "1",
        "nan,inf,asym,nonpd,unknown-target,stale,future",
        "400",
        "700",
    );
    let r1 = rogue("1", "agent-40", "40", "unknown-sender", "300", "300");
    let r2 = rogue("2", "rogue", "0", "spoof,flood", "20000", "40000");
    // Each ends once it has sent its count.
    for r in [r0, r1, r2] {
        let o = r.wait_with_output().unwrap();
        assert!(
            o.status.success(),
            "rogue: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    // What each victim must have counted rejected, in its trace.
    let wanted: [(usize, &[e2e::Reason]); 3] = [
        (
            0,
            &[
                ("non_finite", |r| r.non_finite),
                ("bad_covariance", |r| r.bad_covariance),
                ("unknown_target", |r| r.unknown_target),
                ("wrong_step", |r| r.wrong_step),
            ],
        ),
        (1, &[("unexpected_sender", |r| r.unexpected_sender)]),
        (2, &[("spoofed", |r| r.spoofed)]),
    ];
    let rejected = |recs: &[AgentRecord], reason: fn(&Rejected) -> u64| -> u64 {
        recs.iter().map(|r| reason(&r.rejected)).sum()
    };
    for (i, reasons) in wanted {
        let keys: Vec<&str> = reasons.iter().map(|r| r.0).collect();
        wait_trace(&out, i, &format!("{keys:?} rejected"), |r| {
            reasons.iter().all(|&(_, reason)| rejected(r, reason) > 0)
        });
    }
    interrupt(run);
    // The clean run, in process (the same traces as over processes), as
    // long as the longest trace.
    let names: Vec<String> = (0..3).map(|i| format!("agent-{i}.jsonl")).collect();
    let steps = format!("steps={}", e2e::most_lines(&out, &names));
    let refdir = dir.join("ref");
    assert_ok(&colro(&[
        "run",
        LAUNCH,
        "--in-process",
        "--out",
        refdir.to_str().unwrap(),
        "--quiet",
        "--set",
        &steps,
        q[0],
        q[1],
    ]));
    let mut traces = Vec::new();
    for i in 0..names.len() {
        let got = interrupted_trace(&out, i);
        let want = agent_trace(&refdir, i);
        assert!(
            got.len() <= want.len(),
            "agent {i}: {} against {}",
            got.len(),
            want.len()
        );
        for (g, w) in got.iter().zip(&want) {
            assert!(
                g.missed.is_empty(),
                "agent {i} k {}: a legitimate measurement was lost",
                g.k
            );
            assert_eq!(
                without_rejected(g),
                without_rejected(w),
                "agent {i} k {}: the rogue changed the estimate",
                g.k
            );
        }
        traces.push(got);
    }
    for (i, reasons) in wanted {
        for &(key, reason) in reasons {
            let n = rejected(&traces[i], reason);
            assert!(n > 0, "agent {i} {key}: {n}");
        }
    }
}

#[test]
fn bad_launch_files_fail_before_any_process_starts() {
    let dir = fresh_dir("badfiles");
    let base = fs::read_to_string(workspace().join(LAUNCH)).unwrap();
    let uav = |id: u32| format!("\n[[uavs]]\nid = {id}\nposition = [0.0, 0.0]\n");
    let many: String = (3..1025).map(uav).collect();
    // (what, file text, words the error must contain)
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "unknown key",
            base.replace("steps = 150", "steps = 150\nstepz = 3"),
            vec!["stepz"],
        ),
        (
            "wrong type",
            base.replace("steps = 150", "steps = \"many\""),
            vec!["steps"],
        ),
        (
            "missing field",
            base.replace("position = [-800.0, 600.0]\n", ""),
            vec!["position"],
        ),
        (
            "no uavs",
            base.split("[[uavs]]").next().unwrap().to_string(),
            vec!["uavs"],
        ),
        ("too many uavs", format!("{base}{many}"), vec!["uavs", "1024"]),
        (
            "p above 1",
            base.replace("p = 0.2", "p = 1.5"),
            vec!["planner.p"],
        ),
        (
            "p below 0",
            base.replace("p = 0.2", "p = -0.1"),
            vec!["planner.p"],
        ),
        (
            "horizon 0",
            base.replace("horizon = 6", "horizon = 0"),
            vec!["planner.horizon"],
        ),
        (
            "realtime step longer than the step timeout",
            format!(
                "{}\n[protocol]\npacing = \"realtime\"\n",
                base.replace("dt = 1.0", "dt = 20.0")
            ),
            vec!["protocol.pacing", "dt = 20", "step-timeout"],
        ),
        (
            "unknown pacing",
            format!("{base}\n[protocol]\npacing = \"fast\"\n"),
            vec!["pacing", "fast"],
        ),
        (
            "negative noise",
            base.replace("r0 = 50.0", "r0 = 50.0\neta-r = -0.1"),
            vec!["sensor.eta-r"],
        ),
        ("dt zero", base.replace("dt = 1.0", "dt = 0.0"), vec!["dt"]),
        (
            "NaN",
            base.replace("\nq = ", "\nq = nan\n# was "),
            vec!["target-model.q"],
        ),
        (
            "duplicate id",
            base.replace("id = 2", "id = 1"),
            vec!["uavs[2].id"],
        ),
        (
            // Several targets run (paper II-B), but not more than UAVs.
            "more targets than UAVs",
            base.replacen(
                "[[uavs]]",
                &((1..4)
                    .map(|l| format!("[[targets]]\nid = {l}\nposition = [0.0, {l}0.0]\nvelocity = [0.0, 0.0]\n\n"))
                    .collect::<String>()
                    + "[[uavs]]"),
                1,
            ),
            vec!["targets", "at least as many UAVs as targets"],
        ),
        (
            "not TOML",
            "this is not toml = = =".to_string(),
            vec!["bad.toml"],
        ),
        // Finite but past what the run can hold:
        // before the bounds these panicked inside dp, overflowed a Duration
        // after every process had started, or allocated ~96 GB.
        (
            "huge coordinates",
            base.replace("position = [-1000.0, 450.0]", "position = [1e100, 1e100]"),
            vec!["uavs[0]", "position"],
        ),
        (
            "huge step timeout",
            format!("{base}
[protocol]
step-timeout-ms = 9223372036854775807
"),
            vec!["protocol.step-timeout-ms"],
        ),
        (
            "steps beyond the bound",
            base.replace("steps = 150", "steps = 4294967296"),
            vec!["steps"],
        ),
        (
            "a billion particles",
            base.replace("solver = \"dp\"", "solver = \"pso\"\npso.particles = 1000000000"),
            vec!["planner.pso.particles"],
        ),
        (
            "a trillion centroid rounds",
            base.replace("horizon = 6", "horizon = 6\ndp.centroid-rounds = 1000000000000"),
            vec!["planner.dp.centroid-rounds"],
        ),
        (
            "a planner key that moved into its solver's table",
            base.replace("horizon = 6", "horizon = 6\npso-particles = 30"),
            vec![
                "bad.toml:",
                "`planner.pso-particles` is now `planner.pso.particles` ([planner.pso] particles)",
            ],
        ),
    ];
    for (what, text, words) in cases {
        assert_ne!(text, base, "{what}: the case must change the file");
        let file = dir.join("bad.toml");
        fs::write(&file, &text).unwrap();
        let out = dir.join("run");
        let o = colro(&[
            "run",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(
            err.contains("bad.toml"),
            "{what}: the error names the file: {err}"
        );
        for w in words {
            assert!(err.contains(w), "{what}: the error names `{w}`: {err}");
        }
        assert!(!out.exists(), "{what}: nothing was started");
    }
    let o = colro(&["run", dir.join("missing.toml").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.toml"));
    // The file's errors at their line and column (counted in the text
    // written), the mistyped key with its guess; a --set in two arguments
    // named with the form it takes.
    let file = dir.join("bad.toml");
    let line_of = |text: &str, line: &str| text.lines().position(|l| l == line).unwrap() + 1;
    let typo = base.replace("steps = 150", "steps = 150\nstepz = 3");
    let range = base.replace("p = 0.2", "p = 1.5");
    for (text, want) in [
        (
            &typo,
            format!(
                "bad.toml:{}:1: unknown key `stepz`; did you mean `steps`?",
                line_of(&typo, "stepz = 3")
            ),
        ),
        (
            &range,
            format!(
                "bad.toml:{}:5: key `planner.p`: must lie in [0, 1]",
                line_of(&range, "p = 1.5")
            ),
        ),
    ] {
        fs::write(&file, text).unwrap();
        let o = colro(&[
            "run",
            file.to_str().unwrap(),
            "--out",
            dir.join("run").to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(&want), "want `{want}`: {err}");
    }
    let launch = workspace().join(LAUNCH);
    let o = colro(&["run", launch.to_str().unwrap(), "--set", "steps", "50"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--set steps: a --set takes KEY=VALUE as one argument: `--set steps=VALUE`"),
        "{err}"
    );
    assert!(!dir.join("run").exists(), "nothing was started");
}

/// A write that fails (as on a full disk; here agent 1's file-size limit,
/// lowered by prlimit to a few KB past its trace, makes the next writes
/// fail with EFBIG): agent 1 cuts the part of the record that got out,
/// says so in its log naming the file, and ends with exit code 5; colro
/// reports that code, what it means and the log's error; the others run
/// on without it; every trace is whole records.
#[test]
fn an_agent_that_cannot_write_its_trace_says_so_and_the_run_goes_on() {
    let dir = fresh_dir("fulldisk");
    let out = dir.join("run");
    let id = run_id("fulldisk");
    let run = start_held(&out, &id, &[]);
    wait_records(&out, 1, 10);
    let pid = pid_of(&id, "agent", "--id 1");
    let size = fs::metadata(out.join("agent-1.jsonl")).unwrap().len();
    // Room for part of one more record (each is several KB).
    limit_file_size(pid, size + 1000);
    let line = wait_log(&out.join("agent-1.log"), "the write error", |l| {
        l.contains("agent: error: writing")
    });
    assert!(
        line.contains("agent-1.jsonl: File too large")
            || line.contains("agent-1.timing.jsonl: File too large"),
        "{line}"
    );
    let lost_at = wait_log(&out.join("target-sim.log"), "agent 1 declared lost", |l| {
        l.contains("declared lost")
    });
    let k: u64 = log_field(&lost_at, "k").unwrap().parse().unwrap();
    for i in [0, 2] {
        wait_trace(&out, i, "20 steps past the loss", |r| {
            last_k(r).is_some_and(|l| l >= k + 20)
        });
    }
    let said = stderr_of(&interrupt(run));
    assert!(
        said.contains(
            "agent-1 ended with exit code 5: it could not write its files in the run directory"
        ) && said.contains("its log's last error: agent: error: writing")
            && said.contains("File too large"),
        "{said}"
    );
    // Agent 1's trace ends with its last whole record; the others' are
    // whole and every step.
    let text = fs::read_to_string(out.join("agent-1.jsonl")).unwrap();
    assert!(text.ends_with('\n'), "a partial record left");
    let recs = agent_trace(&out, 1);
    assert_eq!(steps_of(&recs), every_step(&recs));
    for i in [0, 2] {
        let recs = interrupted_trace(&out, i);
        assert_eq!(steps_of(&recs), every_step(&recs), "agent {i}");
    }
    let _ = fs::remove_dir_all(&dir);
}

/// Lower process `pid`'s RLIMIT_FSIZE to `bytes`: from then on a write
/// past that offset of any file fails with EFBIG, as on a full disk.
fn limit_file_size(pid: u32, bytes: u64) {
    let limit = libc::rlimit {
        rlim_cur: bytes,
        rlim_max: libc::RLIM_INFINITY,
    };
    // SAFETY: prlimit on a child of ours with a valid rlimit, no old value.
    let r = unsafe {
        libc::prlimit(
            pid as libc::pid_t,
            libc::RLIMIT_FSIZE,
            &limit,
            std::ptr::null_mut(),
        )
    };
    assert_eq!(r, 0, "prlimit: {}", std::io::Error::last_os_error());
}

/// The same for target-sim: its truth or timing file can take part of one
/// more record, then every write fails. target-sim cuts what got out, says
/// so naming the file and ends with exit code 5; without it no step can
/// come, so colro ends the agents and the run (exit 1) with that code and
/// that error, and every file of the run is whole records.
#[test]
fn a_target_sim_that_cannot_write_ends_the_run_saying_why() {
    let dir = fresh_dir("simfull");
    let out = dir.join("run");
    let id = run_id("simfull");
    let run = start_held(&out, &id, &[]);
    wait_records(&out, 0, 10);
    let pid = pid_of(&id, "target-sim", "");
    let size = fs::metadata(out.join("truth.jsonl")).unwrap().len().max(
        fs::metadata(out.join("target-sim.timing.jsonl"))
            .unwrap()
            .len(),
    );
    // A truth record is ~150 bytes: room for part of one more.
    limit_file_size(pid, size + 100);
    // colro ends by itself: target-sim's end ends the run.
    let o = run.wait_with_output();
    let said = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{said}");
    assert!(
        said.contains("target-sim ended with exit code 5: it could not write its files")
            && said.contains("its log's last error: target-sim: error: writing")
            && said.contains("File too large"),
        "{said}"
    );
    for name in ["truth.jsonl", "target-sim.timing.jsonl"] {
        let text = fs::read_to_string(out.join(name)).unwrap();
        assert!(
            text.is_empty() || text.ends_with('\n'),
            "{name}: a partial record left"
        );
    }
    let truth = truth_trace(&out);
    assert_eq!(steps_of(&truth), every_step(&truth));
    for i in 0..3 {
        let recs = interrupted_trace(&out, i);
        assert_eq!(steps_of(&recs), every_step(&recs), "agent {i}");
    }
    let _ = fs::remove_dir_all(&dir);
}

//! End to end: one run over several hosts (docs/hosts.md), here
//! on one. Two `colro run --only` orchestrators share a run id and each
//! starts its share of single-3uav's processes; `colro gather` joins their
//! directories into the run directory of a plain `colro run`, traces byte
//! for byte. And the processes started by hand, as a user would.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::sync::mpsc;
use std::time::Duration;

use e2e::{PATIENT, assert_ok, bin_dir, colro, fresh_dir, run_id, workspace};
use serde_json::{Value, json};

const LAUNCH: &str = "launch/single-3uav.toml";

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn colro_cmd(args: &[&str]) -> Command {
    let mut cmd = Command::new(bin_dir().join("colro"));
    cmd.args(args)
        .current_dir(workspace())
        .env_remove("COLRO_BIN_DIR")
        .env_remove("COLRO_RUN_ID");
    cmd
}

/// Start `args` and wait until a line of its stdout (`on_stdout`) or
/// stderr contains `marker`; the rest of that stream is kept draining so
/// the child never blocks on a full pipe. Returns the child and the lines
/// read up to the marker.
fn start_until(args: &[&str], marker: &str, on_stdout: bool) -> (Child, Vec<String>) {
    start_cmd_until(colro_cmd(args), marker, on_stdout)
}

/// [`start_until`] for any command.
fn start_cmd_until(mut cmd: Command, marker: &str, on_stdout: bool) -> (Child, Vec<String>) {
    let args: Vec<String> = cmd.get_args().map(|a| a.to_string_lossy().into()).collect();
    if on_stdout {
        cmd.stdout(Stdio::piped()).stderr(Stdio::null());
    } else {
        cmd.stderr(Stdio::piped()).stdout(Stdio::null());
    }
    let mut child = cmd.spawn().expect("starting colro");
    let stream: Box<dyn Read + Send> = if on_stdout {
        Box::new(child.stdout.take().unwrap())
    } else {
        Box::new(child.stderr.take().unwrap())
    };
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let mut seen = Vec::new();
    loop {
        match rx.recv_timeout(Duration::from_secs(60)) {
            Ok(line) => {
                let hit = line.contains(marker);
                seen.push(line);
                if hit {
                    return (child, seen);
                }
            }
            Err(_) => {
                let _ = child.kill();
                let _ = child.wait();
                panic!("{args:?}: no `{marker}` within 60 s; said {seen:#?}");
            }
        }
    }
}

fn wait_ok(mut child: Child, what: &str) {
    let status = child.wait().unwrap();
    assert!(status.success(), "{what}: {status:?}");
}

fn bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The run's traces (what a seed decides) are the same bytes in both.
fn assert_same_traces(got: &Path, want: &Path) {
    for f in [
        "truth.jsonl",
        "agent-0.jsonl",
        "agent-1.jsonl",
        "agent-2.jsonl",
    ] {
        let (g, w) = (bytes(&got.join(f)), bytes(&want.join(f)));
        assert!(!w.is_empty(), "{f}: empty reference");
        assert!(
            g == w,
            "{}: {f} differs from {}",
            got.display(),
            want.display()
        );
    }
    assert_eq!(
        bytes(&got.join("launch.toml")),
        bytes(&want.join("launch.toml"))
    );
}

/// `colro run LAUNCH --only SPEC --run-id ID --out DIR` and `extra`.
fn part_args<'a>(spec: &'a str, id: &'a str, out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![
        "run",
        LAUNCH,
        "--only",
        spec,
        "--run-id",
        id,
        "--out",
        out.to_str().unwrap(),
    ];
    v.extend_from_slice(extra);
    v
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

/// A JSON file of the orchestrator's own (part.json), read as JSON.
fn json_file(p: &Path) -> Value {
    serde_json::from_slice(&bytes(p)).unwrap()
}

/// A plain run and the same run as two parts on this host, once for the
/// tests below: (plain run dir, part A, part B).
struct Parts {
    plain: PathBuf,
    a: PathBuf,
    b: PathBuf,
}

fn parts() -> &'static Parts {
    static P: OnceLock<Parts> = OnceLock::new();
    P.get_or_init(|| {
        let dir = fresh_dir("hosts-parts");
        let plain = dir.join("plain");
        let id = run_id("plain");
        assert_ok(&colro(
            &[
                &[
                    "run",
                    LAUNCH,
                    "--out",
                    plain.to_str().unwrap(),
                    "--run-id",
                    &id,
                    "-q",
                ][..],
                &PATIENT,
            ]
            .concat(),
        ));
        let (a, b) = (dir.join("host-a"), dir.join("host-b"));
        let id = run_id("two-parts");
        // The part with target-sim first; the other once it says so.
        let (part_a, _) = start_until(
            &part_args("target-sim,agents=0-1", &id, &a, &PATIENT),
            "target-sim is up",
            false,
        );
        let o = colro(&part_args(
            "agents=2",
            &id,
            &b,
            &[&["--json"][..], &PATIENT].concat(),
        ));
        assert_ok(&o);
        // --json: part.json alone on stdout.
        let said: Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(said, json_file(&b.join("part.json")));
        assert!(stderr(&o).contains("one part of run"), "{}", stderr(&o));
        wait_ok(part_a, "the part with target-sim");
        Parts { plain, a, b }
    })
}

#[test]
fn two_parts_gathered_are_the_plain_run_byte_for_byte() {
    let p = parts();
    // Each part holds its own processes' files and a part.json, no summary.
    let (pa, pb) = (
        json_file(&p.a.join("part.json")),
        json_file(&p.b.join("part.json")),
    );
    assert_eq!(pa["target_sim"], true);
    assert_eq!(pa["agents"], serde_json::json!([0, 1]));
    assert_eq!(pa["target_sim_exit"], 0);
    assert_eq!(pb["target_sim"], false);
    assert_eq!(pb["agents"], serde_json::json!([2]));
    assert_eq!(pa["run_id"], pb["run_id"]);
    for f in ["truth.jsonl", "agent-2.jsonl", "summary.json"] {
        assert_eq!(p.a.join(f).exists(), f == "truth.jsonl", "host-a: {f}");
    }
    for f in [
        "truth.jsonl",
        "agent-0.jsonl",
        "target-sim.log",
        "summary.json",
    ] {
        assert!(!p.b.join(f).exists(), "host-b: {f}");
    }
    assert!(p.b.join("agent-2.log").is_file() && p.a.join("agent-1.timing.jsonl").is_file());
    // A part is not a whole run: summary, inspect and plot say so.
    for sub in ["summary", "inspect", "plot"] {
        let o = colro(&[sub, p.b.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{sub}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("one part of run"),
            "{sub}: {}",
            stderr(&o)
        );
    }

    let g = fresh_dir("hosts-gathered").join("run");
    let o = colro(&[
        "gather",
        p.a.to_str().unwrap(),
        p.b.to_str().unwrap(),
        "--out",
        g.to_str().unwrap(),
        "--json",
    ]);
    assert_ok(&o);
    // `--json`'s object is the orchestrator's (summary.json's figures and
    // the table's), read as JSON.
    let gathered: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_same_traces(&g, &p.plain);
    for f in [
        "target-sim.timing.jsonl",
        "target-sim.log",
        "agent-0.timing.jsonl",
        "agent-2.log",
        "summary.json",
    ] {
        assert!(g.join(f).is_file(), "gathered: no {f}");
    }
    assert!(!g.join("part.json").exists() && !g.join(".colro.lock").exists());
    // The summary is the plain run's, but for what a clock measures.
    let plain = e2e::summary(&p.plain);
    let mine = e2e::summary(&g);
    assert!(mine.lost_agents.is_empty());
    assert_eq!(mine.scenario, plain.scenario);
    assert_eq!(mine.seed, plain.seed);
    assert_eq!(mine.n, plain.n);
    assert_eq!(mine.steps, plain.steps);
    assert_eq!(mine.in_process, plain.in_process);
    assert_eq!(mine.targets, plain.targets);
    let (t, pt) = (&mine.totals, &plain.totals);
    assert_eq!(t.rmse_position_m, pt.rmse_position_m);
    assert_eq!(t.messages_sent, pt.messages_sent);
    assert_eq!(t.energy_used, pt.energy_used);
    assert_eq!(t.link_duty, pt.link_duty);
    assert_eq!(t.min_separation_m, pt.min_separation_m);
    assert_eq!(gathered["totals"]["messages_sent"], json!(pt.messages_sent));
    // What reads a run reads it.
    let o = colro(&["summary", g.to_str().unwrap(), "--json"]);
    assert_ok(&o);
    let again: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        again["totals"]["rmse_position_m"],
        json!(pt.rmse_position_m)
    );
    let o = colro(&[
        "inspect",
        g.to_str().unwrap(),
        "--agent",
        "2",
        "--steps",
        "0..5",
    ]);
    assert_ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).lines().count() >= 5);
    assert_ok(&colro(&["plot", g.to_str().unwrap()]));
    assert!(g.join("figures/trajectories.png").is_file());
}

/// `colro gather` with `dirs` into a fresh --out: exit 2, a message with
/// every one of `says`, and nothing written.
fn refused(dirs: &[&Path], says: &[&str]) {
    let out = fresh_dir("hosts-refused").join("out");
    let mut args: Vec<&str> = vec!["gather"];
    args.extend(dirs.iter().map(|d| d.to_str().unwrap()));
    args.extend(["--out", out.to_str().unwrap()]);
    let o = colro(&args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{dirs:?}: {err}");
    for s in says {
        assert!(err.contains(s), "{dirs:?}: `{s}` not in {err}");
    }
    assert!(!out.exists(), "{dirs:?}: wrote {}", out.display());
}

/// A copy of part `from` as `to`, with `edit` applied to `file`.
fn edited_copy(from: &Path, to: &Path, file: &str, edit: impl Fn(String) -> String) {
    let _ = std::fs::remove_dir_all(to);
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
    let p = to.join(file);
    let text = edit(std::fs::read_to_string(&p).unwrap());
    std::fs::write(p, text).unwrap();
}

#[test]
fn gather_refuses_parts_that_are_not_one_whole_run() {
    let p = parts();
    let dir = fresh_dir("hosts-mismatch");
    let a = p.a.to_str().unwrap();
    // A process missing, or held twice.
    refused(&[&p.a], &["no part holds agent(s) 2", a]);
    refused(&[&p.b], &["no part holds target-sim"]);
    let b2 = dir.join("host-b-again");
    edited_copy(&p.b, &b2, "part.json", |t| t);
    refused(
        &[&p.a, &p.b, &b2],
        &[
            b2.to_str().unwrap(),
            "agent 2 is also in",
            p.b.to_str().unwrap(),
        ],
    );
    // Another run: its id, its seed.
    let other_id = dir.join("other-id");
    edited_copy(&p.b, &other_id, "part.json", |t| {
        t.replace("\"run_id\": \"", "\"run_id\": \"x")
    });
    refused(
        &[&p.a, &other_id],
        &[other_id.to_str().unwrap(), "run id x"],
    );
    let other_seed = dir.join("other-seed");
    edited_copy(&p.b, &other_seed, "launch.toml", |t| {
        assert!(t.contains("\nseed = 1\n"), "{t}");
        t.replace("\nseed = 1\n", "\nseed = 2\n")
    });
    refused(
        &[&p.a, &other_seed],
        &[other_seed.to_str().unwrap(), "seed 2, not 1"],
    );
    // A whole run's directory is not a part.
    refused(
        &[&p.a, &p.plain],
        &[p.plain.to_str().unwrap(), "no part.json"],
    );
    // A part whose trace is gone.
    let no_trace = dir.join("no-trace");
    edited_copy(&p.b, &no_trace, "part.json", |t| t);
    std::fs::remove_file(no_trace.join("agent-2.jsonl")).unwrap();
    refused(&[&p.a, &no_trace], &["agent-2.jsonl is not there"]);
    // A part whose trace was cut inside a record, or holds a step twice:
    // refused naming the file and the line, before anything is written.
    let cut = dir.join("cut-trace");
    edited_copy(&p.b, &cut, "agent-2.jsonl", |t| {
        t[..t.len() - 7].to_string()
    });
    refused(
        &[&p.a, &cut],
        &[
            "agent-2.jsonl:",
            "not a valid trace record",
            "nothing gathered",
        ],
    );
    let twice = dir.join("step-twice");
    edited_copy(&p.b, &twice, "agent-2.jsonl", |t| {
        let first = t.lines().next().unwrap();
        format!("{first}\n{t}")
    });
    refused(&[&p.a, &twice], &["agent-2.jsonl:2: step 0 after step 0"]);
    // --out with something in it: refused and left as it was.
    let full = dir.join("full");
    std::fs::create_dir_all(&full).unwrap();
    std::fs::write(full.join("notes.txt"), "mine").unwrap();
    let o = colro(&[
        "gather",
        a,
        p.b.to_str().unwrap(),
        "--out",
        full.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--out") && stderr(&o).contains("not empty"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read_dir(&full).unwrap().count(), 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_part_with_target_sim_refuses_to_start_after_another_parts_agents() {
    let dir = fresh_dir("hosts-order");
    let (a, b) = (dir.join("host-a"), dir.join("host-b"));
    let id = run_id("order");
    // Agent 2, which no target-sim hears, gives up after twice the
    // start-up timeout: 10 s, within which part A must have seen its node
    // (a failure bound on part A's start, five times the longest stall
    // seen here, not a race with it), and the wait for the early part's
    // own end.
    let fast = "protocol.startup-timeout-ms=5000";
    let early = colro_cmd(&part_args("agents=2", &id, &b, &["--set", fast]))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Until agent 2's process is up under the run id.
    let t0 = std::time::Instant::now();
    while msgs::nodes_of(&id).unwrap().0 == 0 {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "agent 2 never came up"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = colro(&part_args(
        "target-sim,agents=0-1",
        &id,
        &a,
        &["--set", fast],
    ));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("the part with target-sim must start first"),
        "{}",
        stderr(&o)
    );
    assert!(!a.exists(), "created {}", a.display());
    // The early part ends by itself: its agent heard no target-sim (exit 3).
    let status = { early }.wait().unwrap();
    assert_eq!(status.code(), Some(3));
    let part = json_file(&b.join("part.json"));
    assert_eq!(part["failed"], serde_json::json!([2]));
    let log = std::fs::read_to_string(b.join("agent-2.log")).unwrap();
    assert!(
        log.contains("target-sim started neither the connect phase nor a step"),
        "{log}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_only_specs_exit_2_naming_the_option_and_start_nothing() {
    let dir = fresh_dir("hosts-bad-only");
    let out = dir.join("out");
    let out_s = out.to_str().unwrap();
    let id = run_id("bad-only");
    for (spec, says) in [
        ("agents=5-9", "the launch file has 3 UAV(s)"),
        ("target-sim,agents=0-1,agents=1", "agent 1 is named twice"),
        ("target-sim,target-sim", "named twice"),
        ("drones=0", "not an item"),
        ("agents=2-0", "2 is above 0"),
        ("", "empty item"),
    ] {
        let o = colro(&[
            "run", LAUNCH, "--only", spec, "--run-id", &id, "--out", out_s,
        ]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{spec}: {err}");
        assert!(
            err.contains(&format!("--only {spec}")) && err.contains(says),
            "{spec}: {err}"
        );
        assert!(!out.exists(), "{spec}: created {out_s}");
    }
    // Without the run id every host shares, or with what --only cannot do.
    for (args, says) in [
        (&["--only", "agents=0"][..], "--run-id"),
        (
            &["--only", "agents=0", "--run-id", &id, "--in-process"][..],
            "--in-process",
        ),
        (
            &["--only", "agents=0", "--run-id", &id, "--plot"][..],
            "--plot",
        ),
    ] {
        let mut all = vec!["run", LAUNCH, "--out", out_s];
        all.extend_from_slice(args);
        let o = colro(&all);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?}: created {out_s}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn processes_started_by_hand_complete_a_run_with_each_other() {
    let p = parts();
    let dir = fresh_dir("hosts-by-hand");
    let out = dir.join("run");
    let out_s = out.to_str().unwrap();
    let id = run_id("by-hand");
    // The plain run's timeouts, so that its launch.toml is this run's.
    let role = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
        v.extend(["--launch", LAUNCH, "--run-id", &id, "--out", out_s].map(String::from));
        v.extend(PATIENT.map(String::from));
        v
    };
    let sim_args = role(&["target-sim"]);
    let (sim, _) = start_until(&strs(&sim_args), "READY", true);
    let agents: Vec<Child> = (0..3)
        .map(|i| {
            let i = i.to_string();
            let mut cmd = if i == "0" {
                // Agent 0 has its run id from its shell, as a host may.
                let mut c = colro_cmd(&["agent", "--launch", LAUNCH, "--id", "0", "--out", out_s]);
                c.args(PATIENT);
                c.env("COLRO_RUN_ID", &id);
                c
            } else {
                colro_cmd(&strs(&role(&["agent", "--id", &i])))
            };
            cmd.stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    for (i, a) in agents.into_iter().enumerate() {
        wait_ok(a, &format!("agent {i}"));
    }
    wait_ok(sim, "target-sim");
    assert_same_traces(&out, &p.plain);
    assert_ok(&colro(&["clean", "--run-id", &id]));

    // Refused, exit 2, and nothing of the run changed: an agent whose trace
    // is there, an id the launch file lacks, another seed into this run's
    // directory, no run id at all.
    let before = bytes(&out.join("agent-1.jsonl"));
    for (args, says) in [
        (role(&["agent", "--id", "1"]), "add --force"),
        (
            role(&["agent", "--id", "3"]),
            "--id 3: the launch file has 3 UAV(s)",
        ),
        (
            role(&["agent", "--id", "0", "--seed", "2"]),
            "the launch file of another run",
        ),
        (role(&["target-sim"]), "truth.jsonl"),
        (
            vec!["agent", "--launch", LAUNCH, "--id", "0", "--out", out_s]
                .into_iter()
                .map(String::from)
                .collect(),
            "--run-id",
        ),
    ] {
        let o = colro_cmd(&strs(&args)).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{args:?}: {}", stderr(&o));
    }
    // A directory a live colro run holds (PID 1 is always alive) is not
    // a process's to write into, whoever started it.
    let held = dir.join("held");
    std::fs::create_dir_all(&held).unwrap();
    std::fs::write(held.join(".colro.lock"), "1\n").unwrap();
    let o = colro_cmd(&[
        "agent",
        "--launch",
        LAUNCH,
        "--id",
        "0",
        "--run-id",
        &id,
        "--out",
        held.to_str().unwrap(),
    ])
    .output()
    .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("in use by another colro run or study (pid 1"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read_dir(&held).unwrap().count(),
        1,
        "wrote into it"
    );
    assert_eq!(bytes(&out.join("agent-1.jsonl")), before);
    assert_eq!(
        bytes(&out.join("launch.toml")),
        bytes(&p.plain.join("launch.toml"))
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Network namespaces for a test, removed (with every process in them)
/// when dropped, also on a panic.
#[cfg(feature = "zenoh")]
struct Netns(Vec<String>);

#[cfg(feature = "zenoh")]
impl Drop for Netns {
    fn drop(&mut self) {
        for ns in &self.0 {
            let _ = Command::new("ip")
                .args(["netns", "pids", ns])
                .output()
                .map(|o| {
                    for pid in String::from_utf8_lossy(&o.stdout).split_whitespace() {
                        let _ = Command::new("kill").args(["-KILL", pid]).status();
                    }
                });
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

/// `ip ARGS`, which must succeed.
#[cfg(feature = "zenoh")]
fn ip(args: &[&str]) {
    let o = Command::new("ip").args(args).output().expect("running ip");
    assert!(
        o.status.success(),
        "ip {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Hosts `names` on one machine: a network namespace each, joined by veth
/// pairs to a bridge in a namespace of its own (the "switch"), host `h`
/// at 10.77.0.(h + 1)/24 on its `eth0` and nothing else but its own `lo`:
/// no route out, so a process in one can reach only the others'
/// addresses. None when this machine cannot make namespaces (not root, no
/// `ip`), with the reason.
#[cfg(feature = "zenoh")]
fn hosts_on_one_machine(names: &[&str]) -> Result<Netns, String> {
    let probe = format!("colro-probe-{}", std::process::id());
    match Command::new("ip").args(["netns", "add", &probe]).output() {
        Err(e) => return Err(format!("no `ip` command ({e})")),
        Ok(o) if !o.status.success() => {
            return Err(format!(
                "`ip netns add` failed: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            ));
        }
        Ok(_) => {
            let _ = Command::new("ip").args(["netns", "del", &probe]).status();
        }
    }
    let tag = format!("c{:x}", std::process::id());
    let switch = format!("{tag}-sw");
    let mut all = Netns(vec![switch.clone()]);
    ip(&["netns", "add", &switch]);
    ip(&["-n", &switch, "link", "add", "br0", "type", "bridge"]);
    ip(&["-n", &switch, "link", "set", "br0", "up"]);
    for (h, name) in names.iter().enumerate() {
        let ns = format!("{tag}-{name}");
        all.0.push(ns.clone());
        ip(&["netns", "add", &ns]);
        let port = format!("p{h}");
        ip(&[
            "-n", &switch, "link", "add", &port, "type", "veth", "peer", "name", "eth0", "netns",
            &ns,
        ]);
        ip(&["-n", &switch, "link", "set", &port, "master", "br0", "up"]);
        let addr = format!("10.77.0.{}/24", h + 1);
        ip(&["-n", &ns, "addr", "add", &addr, "dev", "eth0"]);
        ip(&["-n", &ns, "link", "set", "eth0", "up"]);
        ip(&["-n", &ns, "link", "set", "lo", "up"]);
    }
    Ok(all)
}

/// Bytes that left namespace `ns` through its `eth0`.
#[cfg(feature = "zenoh")]
fn tx_bytes(ns: &str) -> u64 {
    let o = Command::new("ip")
        .args([
            "netns",
            "exec",
            ns,
            "cat",
            "/sys/class/net/eth0/statistics/tx_bytes",
        ])
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout).trim().parse().unwrap()
}

/// Several hosts on one machine: target-sim and each agent in
/// a network namespace of its own, joined only by veth pairs, one `colro
/// run --only` per "host" over zenoh in peer mode at the namespaces'
/// addresses, then `colro gather`: the run completes, every host sent its
/// messages through its own link, and the traces are the plain iceoryx2
/// run's, byte for byte. Skipped, saying why, where namespaces cannot be
/// made (they need root).
#[cfg(feature = "zenoh")]
#[test]
fn a_run_across_network_namespaces_gives_the_plain_runs_traces() {
    let names = ["sim", "a0", "a1", "a2"];
    let hosts = match hosts_on_one_machine(&names) {
        Ok(h) => h,
        Err(why) => {
            eprintln!("skipped: cannot make network namespaces here: {why}");
            return;
        }
    };
    let ns = |h: usize| hosts.0[h + 1].clone();
    let p = parts();
    let dir = fresh_dir("hosts-netns");
    let id = run_id("netns");
    let port = 7447;
    let mut sets = vec![
        "transport=\"zenoh\"".to_string(),
        "zenoh.mode=\"peer\"".to_string(),
        format!("zenoh.target-sim=\"tcp/10.77.0.1:{port}\""),
        format!(
            "zenoh.agents=[{}]",
            (0..3)
                .map(|i| format!("\"tcp/10.77.0.{}:{port}\"", i + 2))
                .collect::<Vec<_>>()
                .join(",")
        ),
    ];
    sets.extend(
        PATIENT
            .iter()
            .filter(|a| **a != "--set")
            .map(|a| a.to_string()),
    );
    // `colro run --only SPEC` inside host h's namespace.
    let part = |h: usize, spec: &str| -> Command {
        let out = dir.join(names[h]);
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", &ns(h)])
            .arg(bin_dir().join("colro"))
            .args(part_args(spec, &id, &out, &[]))
            .current_dir(workspace())
            .env_remove("COLRO_BIN_DIR")
            .env_remove("COLRO_RUN_ID");
        for s in &sets {
            cmd.args(["--set", s]);
        }
        cmd
    };
    let (sim, _) = start_cmd_until(part(0, "target-sim"), "target-sim is up", false);
    let agents: Vec<Child> = (0..3)
        .map(|i| {
            let mut cmd = part(i + 1, &format!("agents={i}"));
            cmd.stdout(Stdio::null()).stderr(Stdio::null());
            cmd.spawn().unwrap()
        })
        .collect();
    for (i, a) in agents.into_iter().enumerate() {
        wait_ok(a, &format!("the part of agent {i}"));
    }
    wait_ok(sim, "the part with target-sim");
    // Each host's messages left through its own link: nothing else joins
    // the namespaces, so the run's traffic went over these addresses. A
    // floor, not a measurement: every process sends at least one message
    // a step for 150 steps (a done and a beacon for an agent, a fix for
    // target-sim), each in a TCP segment of at least 66 bytes of headers
    // on Ethernet: 150 × 66 = 9,900.
    for (h, name) in names.iter().enumerate() {
        assert!(tx_bytes(&ns(h)) >= 9_900, "{name}: sent nothing");
    }
    let g = dir.join("gathered");
    let mut args = vec!["gather".to_string()];
    args.extend(names.iter().map(|n| dir.join(n).display().to_string()));
    args.extend(["--out".into(), g.display().to_string()]);
    assert_ok(&colro(&strs(&args)));
    for f in [
        "truth.jsonl",
        "agent-0.jsonl",
        "agent-1.jsonl",
        "agent-2.jsonl",
    ] {
        assert!(
            bytes(&g.join(f)) == bytes(&p.plain.join(f)),
            "{f}: the run across namespaces differs from the plain run"
        );
    }
    drop(hosts);
    let _ = std::fs::remove_dir_all(&dir);
}

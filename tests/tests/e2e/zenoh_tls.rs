//! Only the swarm can speak (docs/protocol.md, "Transports"): zenoh with
//! `[zenoh.tls]` — mutual TLS, a certificate per process, access control by
//! the certificate's name — gives the iceoryx2 traces, and a rogue zenoh
//! peer (src/bin/zrogue.rs) that forges a share into agent 0's inbox while
//! the run is under way is refused without a certificate of the run's CA
//! and not heard with another agent's. The same forgery into a run without
//! TLS is heard: the check can fail. Certificates are made with the
//! `openssl` command in each test's own directory.
#![cfg(feature = "zenoh")]

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use colro_core::trace::AgentRecord;
use e2e::{fresh_dir, run_id, start_with, wait_records, zenoh_endpoints, zenoh_sets_at};
use serde_json::Value;

const LAUNCH: &str = "launch/single-3uav.toml";

fn openssl(dir: &Path, args: &[&str]) {
    let o = Command::new("openssl")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("running openssl");
    assert!(
        o.status.success(),
        "openssl {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A CA `<ca>.pem`/`<ca>.key` in `dir`.
fn make_ca(dir: &Path, ca: &str) {
    let key = format!("{ca}.key");
    openssl(
        dir,
        &[
            "genpkey",
            "-algorithm",
            "EC",
            "-pkeyopt",
            "ec_paramgen_curve:P-256",
            "-out",
            &key,
        ],
    );
    openssl(
        dir,
        &[
            "req",
            "-x509",
            "-new",
            "-key",
            &key,
            "-sha256",
            "-days",
            "30",
            "-subj",
            &format!("/CN={ca}"),
            "-addext",
            "basicConstraints=critical,CA:TRUE",
            "-addext",
            "keyUsage=critical,keyCertSign,cRLSign",
            "-out",
            &format!("{ca}.pem"),
        ],
    );
}

/// `<file>.pem`/`<file>.key` in `dir`: common name `cn`, signed by CA `ca`.
/// X.509 v3, not a CA, for both ends of a link (webpki insists on all three).
fn make_cert(dir: &Path, ca: &str, file: &str, cn: &str) {
    let (key, csr, ext) = (
        format!("{file}.key"),
        format!("{file}.csr"),
        format!("{file}.ext"),
    );
    openssl(
        dir,
        &[
            "genpkey",
            "-algorithm",
            "EC",
            "-pkeyopt",
            "ec_paramgen_curve:P-256",
            "-out",
            &key,
        ],
    );
    openssl(
        dir,
        &[
            "req",
            "-new",
            "-key",
            &key,
            "-subj",
            &format!("/CN={cn}"),
            "-out",
            &csr,
        ],
    );
    fs::write(
        dir.join(&ext),
        "basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\n\
         extendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=IP:127.0.0.1\n",
    )
    .unwrap();
    openssl(
        dir,
        &[
            "x509",
            "-req",
            "-in",
            &csr,
            "-CA",
            &format!("{ca}.pem"),
            "-CAkey",
            &format!("{ca}.key"),
            "-CAcreateserial",
            "-days",
            "30",
            "-sha256",
            "-extfile",
            &ext,
            "-out",
            &format!("{file}.pem"),
        ],
    );
}

/// The run's CA and a certificate for target-sim and each of 3 agents in
/// `dir/pki`, and a foreign CA's certificate named agent-2
/// (`foreign-agent-2`); the `[zenoh.tls]` settings for the run's.
fn pki(dir: &Path) -> (PathBuf, Vec<String>) {
    let p = dir.join("pki");
    fs::create_dir_all(&p).unwrap();
    make_ca(&p, "ca");
    for name in ["target-sim", "agent-0", "agent-1", "agent-2"] {
        make_cert(&p, "ca", name, name);
    }
    make_ca(&p, "foreign-ca");
    make_cert(&p, "foreign-ca", "foreign-agent-2", "agent-2");
    let s = |k: &str, v: String| format!("zenoh.tls.{k}=\"{v}\"");
    let sets = vec![
        s("ca", p.join("ca.pem").display().to_string()),
        s("certificate", p.join("{name}.pem").display().to_string()),
        s("key", p.join("{name}.key").display().to_string()),
    ];
    (p, sets)
}

fn set_args(sets: &[String]) -> Vec<&str> {
    sets.iter().flat_map(|s| ["--set", s.as_str()]).collect()
}

/// The trace files of a 3-UAV run.
fn traces() -> Vec<String> {
    e2e::trace_names(3)
}

fn assert_same_traces(a: &Path, b: &Path, what: &str) {
    e2e::assert_same_traces(a, b, 3, what)
}

// Over zenoh's tls/ link this failed in most runs (a link dropped, its
// message lost, a peer timed out); over quic/ it passes. docs/protocol.md,
// "Why QUIC, not zenoh's tls/ link".
#[test]
fn three_agents_over_tls_give_the_iceoryx2_traces_in_peer_and_client_mode() {
    let dir = fresh_dir("ztls");
    let (_, tls) = pki(&dir);
    let ice = e2e::run_launch(LAUNCH, "ztls-ice", &set_args(&patient()), false);
    for mode in ["peer", "client"] {
        let (sim, agents) = zenoh_endpoints(3);
        let mut sets = zenoh_sets_at(mode, &sim, &agents);
        sets.extend(tls.iter().cloned());
        sets.extend(patient());
        let z = e2e::run_launch(LAUNCH, &format!("ztls-{mode}"), &set_args(&sets), false);
        let launch = fs::read_to_string(z.join("launch.toml")).unwrap();
        assert!(launch.contains("[zenoh.tls]"), "{launch}");
        assert_same_traces(&ice, &z, mode);
    }
}

/// Beacon cells over TLS (the access control's cell keys, and its
/// queries and replies for a beacon asked for): the iceoryx2 cells'
/// traces, in both modes. The run of zenoh.rs's beacon-range test: UAVs 1
/// and 2 do not hear each other, and every UAV changes cells.
#[test]
fn beacon_cells_over_tls_give_the_iceoryx2_traces() {
    let dir = fresh_dir("ztlscells");
    let (_, tls) = pki(&dir);
    let mut range: Vec<String> = ["steps=40", "uav.r-comm=100", "uav.r-beacon=100"]
        .map(String::from)
        .to_vec();
    range.extend(patient());
    let ice = e2e::run_launch(LAUNCH, "ztlscells-ice", &set_args(&range), false);
    for mode in ["peer", "client"] {
        let (sim, agents) = zenoh_endpoints(3);
        let mut sets = zenoh_sets_at(mode, &sim, &agents);
        sets.extend(tls.iter().cloned());
        sets.extend(range.iter().cloned());
        let z = e2e::run_launch(
            LAUNCH,
            &format!("ztlscells-{mode}"),
            &set_args(&sets),
            false,
        );
        assert_same_traces(&ice, &z, mode);
        // Every beacon asked for is given: the access control lets the
        // queries and agent j's replies on `beacon-of/j` through.
        for (i, (asked, answered)) in e2e::beacons_asked(&z, 3).into_iter().enumerate() {
            assert_eq!(asked, answered, "{mode}, agent {i}");
        }
    }
}

/// What a rogue printed: zrogue's one JSON line, whose keys differ by
/// outcome (`session` "refused" with `error`; "open" with its counts),
/// read as JSON.
fn report(child: std::process::Child) -> Value {
    let o = child.wait_with_output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "zrogue: {out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{e}: {out}"))
}

/// Timeouts far above any stall of this shared machine (2 s stalls were
/// seen while another build ran), so that no peer or agent is timed out
/// and the traces depend on the rogue alone.
fn patient() -> Vec<String> {
    vec![
        "protocol.peer-timeout-ms=15000".to_string(),
        "protocol.step-timeout-ms=30000".to_string(),
    ]
}

/// A run held until the test ends it ([`e2e::interrupt`]), so that the
/// rogues do their work while it is under way however long they take; the
/// target drifts slowly, so it stays in the region for all the steps (as
/// the freeze test's).
fn held_run() -> Vec<String> {
    let mut v = vec![
        format!("steps={}", e2e::HELD_STEPS),
        "target-model.q=1e-6".to_string(),
    ];
    v.extend(patient());
    v
}

/// The clean run the held ones are compared with: in process (the same
/// traces as over processes, docs/protocol.md), at least as long as the
/// longest trace of `held`.
fn clean_run(held: &Path, name: &str) -> PathBuf {
    let steps = e2e::most_lines(held, &traces());
    let sets = [format!("steps={steps}"), "target-model.q=1e-6".to_string()];
    let mut args = set_args(&sets);
    args.push("--in-process");
    e2e::run_launch(LAUNCH, name, &args, false)
}

/// The rogue's forged share is for agent 0 on agent 1's key; its payload
/// claims `sender`: 1, a perfect forgery, or 2, a marker — a payload that
/// disagrees with its key is counted `spoofed` on arrival, which nothing
/// else in these runs is (the key is always the publisher's own id), not
/// even a message held back by a stalled link.
fn rogue(id: &str, connect: &str, sender: &str, creds: &[&str]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_zrogue"))
        .args(["--run-id", id, "--connect", connect])
        .args(["--victim", "0", "--claim", "1", "--sender", sender])
        .args(["--count", "100", "--rate", "100"])
        .args(creds)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("zrogue")
}

/// How many messages these records of agent 0 rejected as spoofed.
fn spoofed_in(recs: &[AgentRecord]) -> u64 {
    recs.iter().map(|r| r.rejected.spoofed).sum()
}

#[test]
fn a_forged_share_is_heard_without_tls_and_refused_or_denied_with_it() {
    let dir = fresh_dir("ztlsrogue");
    let (p, tls) = pki(&dir);
    let pem = |f: &str| p.join(f).display().to_string();

    // Without TLS the rogue is heard: agent 0 counts or fuses the forgery,
    // so its trace is not the clean run's. (The check below can fail.)
    // The run is held until agent 0 has counted every marker put; how many
    // steps that took after the rogues reported is the wait for the puts
    // that must never arrive with TLS.
    let lag = {
        let out = dir.join("plain");
        let id = run_id("ztrp");
        let (sim, agents) = zenoh_endpoints(3);
        let mut sets = zenoh_sets_at("peer", &sim, &agents);
        sets.extend(held_run());
        let run = start_with(&out, &id, &set_args(&sets), &[]);
        wait_records(&out, 0, 1);
        let perfect = rogue(&id, &agents[0], "1", &[]);
        let marker = rogue(&id, &agents[0], "2", &[]);
        let (perfect, marker) = (report(perfect), report(marker));
        let reported = e2e::whole_records::<AgentRecord>(&out.join("agent-0.jsonl")).len();
        for r in [&perfect, &marker] {
            assert_eq!(r["session"], "open", "{r}");
            assert_eq!(r["matched"], true, "{r}");
            // Agent 0's dones are heard by anyone without TLS.
            assert!(r["dones"].as_u64().unwrap() > 0, "{r}");
        }
        // Each marker put that arrives is counted once.
        let heard = e2e::wait_trace(&out, 0, "the marker's 100 puts counted", |r| {
            spoofed_in(r) >= 100
        });
        e2e::interrupt(run);
        assert_eq!(
            spoofed_in(&e2e::interrupted_jsonl(&out.join("agent-0.jsonl"))),
            100,
            "the marker was not heard once a put without TLS"
        );
        let clean = clean_run(&out, "ztlsrogue-clean-plain");
        let clean = fs::read(clean.join("agent-0.jsonl")).unwrap();
        let got = fs::read(out.join("agent-0.jsonl")).unwrap();
        assert!(
            !clean.starts_with(&got),
            "the forgeries were not heard without TLS"
        );
        heard.len().saturating_sub(reported)
    };

    // With TLS: no certificate, and one of a foreign CA, are refused at
    // the handshake; agent 2's genuine certificate opens a session, but
    // its puts as agent 1 are denied by agent 0's access control.
    let out = dir.join("tls");
    let id = run_id("ztrt");
    let (sim, agents) = zenoh_endpoints(3);
    let tls_at = agents[0].replacen("tcp/", "quic/", 1);
    let mut sets = zenoh_sets_at("peer", &sim, &agents);
    sets.extend(held_run());
    sets.extend(tls);
    let run = start_with(&out, &id, &set_args(&sets), &[]);
    wait_records(&out, 0, 1);
    let ca = pem("ca.pem");
    let (a2, a2k) = (pem("agent-2.pem"), pem("agent-2.key"));
    let (f2, f2k) = (pem("foreign-agent-2.pem"), pem("foreign-agent-2.key"));
    let none = rogue(&id, &tls_at, "1", &["--ca", &ca]);
    let foreign = rogue(
        &id,
        &tls_at,
        "1",
        &["--ca", &ca, "--cert", &f2, "--key", &f2k],
    );
    let stolen_creds = ["--ca", &ca, "--cert", &a2, "--key", &a2k];
    let stolen = rogue(&id, &tls_at, "1", &stolen_creds);
    let marker = rogue(&id, &tls_at, "2", &stolen_creds);
    let (none, foreign) = (report(none), report(foreign));
    let (stolen, marker) = (report(stolen), report(marker));
    eprintln!("rogues: {none}\n{foreign}\n{stolen}\n{marker}");
    // Twice the steps the puts took to be counted without TLS, and at
    // least ten: had the access control let them through, they would be
    // counted by then.
    let reported = e2e::whole_records::<AgentRecord>(&out.join("agent-0.jsonl")).len();
    wait_records(&out, 0, reported + (2 * lag).max(10));
    e2e::interrupt(run);
    assert_eq!(none["session"], "refused", "no certificate: {none}");
    assert_eq!(foreign["session"], "refused", "foreign CA: {foreign}");
    // In the mesh, subscribed to agent 0's inbox, 100 puts sent: denied
    // on arrival, not lost on the way.
    for r in [&stolen, &marker] {
        assert_eq!(r["session"], "open", "agent 2's certificate: {r}");
        assert_eq!(r["matched"], true, "{r}");
        assert_eq!(r["sent"], 100, "{r}");
        // It hears the beacons, as agent 2 may, but not agent 0's dones:
        // only target-sim may subscribe to them.
        assert!(r["beacons"].as_u64().unwrap() > 0, "{r}");
        assert_eq!(r["dones"], 0, "{r}");
    }
    // The marker's 100 puts, each counted `spoofed` without TLS, never
    // arrived; the perfect forgery went on the same key from the same
    // certificate, and the access control never reads a payload: so
    // every trace is byte for byte the clean run's, as far as it went.
    assert_eq!(
        spoofed_in(&e2e::interrupted_jsonl(&out.join("agent-0.jsonl"))),
        0,
        "a forged share reached agent 0"
    );
    let clean = clean_run(&out, "ztlsrogue-clean-tls");
    e2e::assert_prefix_of(&clean, &out, &traces(), "tls with rogues");
}

/// A `[zenoh.tls]` value that cannot be right exits 2 naming its key
/// before anything starts; a file that is not there is named by the
/// process that reads it, and the run fails.
#[test]
fn bad_tls_settings_fail_naming_the_key_or_the_file() {
    let dir = fresh_dir("ztlsbad");
    let (sim, agents) = zenoh_endpoints(3);
    let base = zenoh_sets_at("peer", &sim, &agents);
    let cases = [
        (
            vec!["zenoh.tls.ca=\"ca.pem\"", "zenoh.tls.key=\"{name}.key\""],
            "zenoh.tls.certificate",
        ),
        (
            vec![
                "zenoh.tls.ca=\"ca.pem\"",
                "zenoh.tls.certificate=\"swarm.pem\"",
                "zenoh.tls.key=\"{name}.key\"",
            ],
            "zenoh.tls.certificate",
        ),
        (
            vec![
                "zenoh.tls.ca=\"ca.pem\"",
                "zenoh.tls.certificate=\"{name}.pem\"",
                "zenoh.tls.key=\"{name}.key\"",
                "zenoh.tls.crl=\"x\"",
            ],
            "crl",
        ),
    ];
    let out = dir.join("run");
    // A run with `sets` refused before anything started: what it said.
    let refused = |sets: &[String]| -> String {
        let mut args = vec!["run", LAUNCH, "--out", out.to_str().unwrap(), "--quiet"];
        args.extend(set_args(sets));
        let o = e2e::colro(&args);
        let said = String::from_utf8_lossy(&o.stderr).to_string();
        assert_eq!(o.status.code(), Some(2), "{sets:?}: {said}");
        assert!(!out.exists(), "{sets:?}: a run directory was made");
        said
    };
    for (tls, key) in cases {
        let mut sets = base.clone();
        sets.extend(tls.iter().map(|s| s.to_string()));
        let err = refused(&sets);
        assert!(err.contains(key), "{tls:?}: {err}");
    }
    // Valid strings, but no such files.
    let missing = dir.join("nowhere");
    let mut sets = base;
    for (k, f) in [
        ("ca", "ca.pem"),
        ("certificate", "{name}.pem"),
        ("key", "{name}.key"),
    ] {
        sets.push(format!("zenoh.tls.{k}=\"{}\"", missing.join(f).display()));
    }
    let said = refused(&sets);
    let ca = missing.join("ca.pem").display().to_string();
    assert!(
        said.contains("zenoh.tls.ca") && said.contains(&ca),
        "the missing CA is not named: {said}"
    );
    // Agent 1's file holds a certificate of the run's CA made for agent 2:
    // the others would refuse all it sends. Refused before anything starts,
    // naming the file, the process and the name the certificate has.
    let (p, tls) = pki(&dir);
    fs::copy(p.join("agent-2.pem"), p.join("agent-1.pem")).unwrap();
    fs::copy(p.join("agent-2.key"), p.join("agent-1.key")).unwrap();
    let mut sets = zenoh_sets_at("peer", &sim, &agents);
    sets.extend(tls);
    let said = refused(&sets);
    let cert = p.join("agent-1.pem").display().to_string();
    for part in [
        "zenoh.tls.certificate",
        "agent-1's certificate",
        cert.as_str(),
        "made for `agent-2`",
    ] {
        assert!(said.contains(part), "{part:?} is not said: {said}");
    }
}

//! A hostile zenoh peer for the TLS tests (tests/tests/e2e/zenoh_tls.rs): it
//! connects to one endpoint of a run under way and publishes forged shares
//! into a victim's inbox, valid in every byte, claiming to be agent
//! `--claim` on the key `colro/<run>/share/<victim>/<claim>`.
//!
//! zrogue --run-id R --connect LOCATOR --victim I --claim J [--sender S]
//!        [--ca PEM] [--cert PEM --key PEM] [--count C] [--rate HZ]
//! zrogue --run-id R --connect LOCATOR --stall
//!
//! `tcp/` locators connect in the clear; `quic/` ones (the runs' TLS)
//! trust `--ca` for the server and present `--cert` (none without it). It prints one JSON line:
//! `{"session":"refused","error":…}` when no link to the victim opened
//! (its handshake failed), else `{"session":"open","matched":M,"sent":S,
//! "beacons":B,"dones":D}` — M: the victim's inbox subscription reached us, so the
//! puts were sent to it (whether it accepts them is its own business); B:
//! the run's beacons we overheard; D: the agents' dones we overheard
//! (`colro/<run>/done/*`, which only target-sim may read).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use colro_core::linalg::{Mat2, Vec2};
use colro_core::step::{Share, SharedFix};
use msgs::wire::Wire;
use msgs::{BeaconMsg, ShareMsg};
use zenoh::Wait;

fn arg(args: &[String], key: &str) -> Option<String> {
    args.iter()
        .position(|a| a == key)
        .and_then(|i| args.get(i + 1).cloned())
}

/// A JSON string literal (the error messages have quotes in them).
fn json(s: &str) -> String {
    let mut o = String::from("\"");
    for c in s.chars() {
        match c {
            '"' | '\\' => {
                o.push('\\');
                o.push(c);
            }
            c if c.is_control() => o.push(' '),
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

fn config(args: &[String], connect: &str) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    let mut set = |k: &str, v: String| {
        c.insert_json5(k, &v)
            .map_err(|e| anyhow::anyhow!("zenoh config {k}: {e}"))
    };
    set("mode", "\"peer\"".into())?;
    set("listen/endpoints", "[]".into())?;
    set("connect/endpoints", format!("[{}]", json(connect)))?;
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "false".into())?;
    // Give up (and say so) if no session can be opened within 3 s, rather
    // than retrying for ever as a peer does by default.
    set("connect/timeout_ms", "3000".into())?;
    set("connect/exit_on_failure", "true".into())?;
    if connect.starts_with("quic/") {
        let ca = arg(args, "--ca").context("--ca is required with a quic/ locator")?;
        let mut tls = format!(
            "root_ca_certificate: {}, verify_name_on_connect: false",
            json(&ca)
        );
        match (arg(args, "--cert"), arg(args, "--key")) {
            (Some(cert), Some(key)) => tls.push_str(&format!(
                ", enable_mtls: true, connect_certificate: {}, connect_private_key: {}",
                json(&cert),
                json(&key)
            )),
            (None, None) => {}
            _ => bail!("--cert and --key go together"),
        }
        set("transport/link/protocols", "[\"quic\"]".into())?;
        set("transport/link/tls", format!("{{{tls}}}"))?;
    }
    Ok(c)
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let need = |k: &str| arg(&args, k).with_context(|| format!("{k} is required"));
    let run = need("--run-id")?;
    let connect = need("--connect")?;
    let refused = |why: &str| {
        println!("{{\"session\":\"refused\",\"error\":{}}}", json(why));
    };
    let session = match zenoh::open(config(&args, &connect)?).wait() {
        Ok(s) => s,
        Err(e) => {
            refused(&e.to_string());
            return Ok(());
        }
    };
    // A peer's open may succeed with no link at all (zenoh 1.10 ignores a
    // peer's failed connect once its retries are spent), so a link to the
    // victim is what counts.
    if session.info().peers_zid().wait().next().is_none() {
        refused("no link to the victim was opened");
        return Ok(());
    }
    if args.iter().any(|a| a == "--stall") {
        return stall(&session, &run);
    }
    let victim: usize = need("--victim")?.parse().context("--victim")?;
    let claim: u32 = need("--claim")?.parse().context("--claim")?;
    // The payload's sender: the key's claim unless told otherwise (a
    // payload that disagrees with its key is `spoofed` on arrival, which
    // no genuine message ever is: a marker that one got through).
    let sender: u32 =
        arg(&args, "--sender").map_or(Ok(claim), |s| s.parse().context("--sender"))?;
    let count: u64 = arg(&args, "--count").map_or(Ok(100), |s| s.parse().context("--count"))?;
    let rate: f64 = arg(&args, "--rate").map_or(Ok(100.0), |s| s.parse().context("--rate"))?;
    // The newest step overheard, so that the forgery is for the step the
    // victim is at (the most harmful one) when the beacons reach us.
    let k = Arc::new(Mutex::new(0u64));
    // Also listening where only target-sim may: every agent's done. The
    // subscription is declared before the beacons' on the same link, so a
    // beacon heard means it was judged by then.
    let dones = Arc::new(AtomicU64::new(0));
    let d2 = dones.clone();
    let _dones = session
        .declare_subscriber(format!("colro/{run}/done/*"))
        .callback(move |_| {
            d2.fetch_add(1, Ordering::Relaxed);
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("subscriber: {e}"))?;
    let beacons = Arc::new(AtomicU64::new(0));
    let (k2, b2) = (k.clone(), beacons.clone());
    let _sub = session
        .declare_subscriber(format!("colro/{run}/beacon/*"))
        .callback(move |s| {
            if let Ok(b) = BeaconMsg::decode(&s.payload().to_bytes()) {
                let mut k = k2.lock().unwrap();
                *k = (*k).max(b.k);
                b2.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("subscriber: {e}"))?;
    let publisher = session
        .declare_publisher(format!("colro/{run}/share/{victim}/{claim}"))
        .wait()
        .map_err(|e| anyhow::anyhow!("publisher: {e}"))?;
    // Blocks until the victim's inbox subscription reaches us (a listener
    // declared before the status is read misses no change), or gives up
    // after a bound far above any declaration's way on a loaded machine.
    let listener = publisher
        .matching_listener()
        .wait()
        .map_err(|e| anyhow::anyhow!("matching listener: {e}"))?;
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut matched = publisher
        .matching_status()
        .wait()
        .map_err(|e| anyhow::anyhow!("matching: {e}"))?
        .matching();
    while !matched {
        match listener
            .recv_deadline(deadline)
            .map_err(|e| anyhow::anyhow!("matching listener: {e}"))?
        {
            Some(status) => matched = status.matching(),
            None => break,
        }
    }
    drop(listener);
    let period = Duration::from_secs_f64(1.0 / rate.max(1e-3));
    let mut sent = 0;
    while sent < count {
        let share = Share {
            sender,
            k: *k.lock().unwrap(),
            tracks: Vec::new(),
            fixes: vec![SharedFix {
                target: Some(0),
                z: Vec2::new(1.0, 2.0),
                r: Mat2::new(4.0, 0.5, 0.5, 2.0),
            }],
        };
        publisher
            .put(ShareMsg::from_share(&share).encode())
            .wait()
            .map_err(|e| anyhow::anyhow!("put: {e}"))?;
        sent += 1;
        std::thread::sleep(period);
    }
    drop(publisher);
    session
        .close()
        .wait()
        .map_err(|e| anyhow::anyhow!("close: {e}"))?;
    println!(
        "{{\"session\":\"open\",\"matched\":{matched},\"sent\":{sent},\"beacons\":{},\"dones\":{}}}",
        beacons.load(Ordering::Relaxed),
        dones.load(Ordering::Relaxed)
    );
    Ok(())
}

/// `--stall`: a subscriber to everything of the run whose callback never
/// returns once it has had a sample, so that this session stops reading
/// its links and the victim's queue towards it fills. Says
/// `{"session":"open","stalled":true}` when the first sample is held, then
/// stays until killed.
fn stall(session: &zenoh::Session, run: &str) -> Result<()> {
    let (tx, rx) = std::sync::mpsc::channel::<()>();
    let tx = Mutex::new(tx);
    let _sub = session
        .declare_subscriber(format!("colro/{run}/**"))
        .callback(move |_| {
            let _ = tx.lock().unwrap().send(());
            loop {
                std::thread::park();
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("subscriber: {e}"))?;
    rx.recv().context("the subscriber ended")?;
    println!("{{\"session\":\"open\",\"stalled\":true}}");
    loop {
        std::thread::park();
    }
}

//! A hostile process for the fault tests: it joins a run's services (on the
//! spare ports) and sends measurement messages that must be rejected.
//! It learns the run's current step from the beacons it overhears.
//!
//! rogue --run-id R --n N --victim I --attack KIND [--name NODE] [--claim J]
//!       [--count C] [--rate HZ]
//! KIND: nan | inf | asym | nonpd | unknown-target | stale | future |
//!       unknown-sender | spoof | flood, or several separated by commas
//!       (cycled through, one message each)

use std::time::{Duration, Instant};

use colro_core::linalg::{Mat2, Vec2};
use colro_core::step::{Share, SharedFix};
use msgs::{ShareMsg, Wake};

fn arg(args: &[String], key: &str) -> Option<String> {
    args.iter()
        .position(|a| a == key)
        .and_then(|i| args.get(i + 1).cloned())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let need = |k: &str| arg(&args, k).unwrap_or_else(|| panic!("rogue: {k} is required"));
    let run = need("--run-id");
    let n: usize = need("--n").parse().expect("--n");
    let victim: usize = need("--victim").parse().expect("--victim");
    let attacks: Vec<String> = need("--attack").split(',').map(str::to_string).collect();
    let name = arg(&args, "--name").unwrap_or_else(|| "rogue".into());
    let claim: u32 = arg(&args, "--claim")
        .map(|s| s.parse().expect("--claim"))
        .unwrap_or(1);
    let count: u64 = arg(&args, "--count")
        .map(|s| s.parse().expect("--count"))
        .unwrap_or(200);
    let rate: f64 = arg(&args, "--rate")
        .map(|s| s.parse().expect("--rate"))
        .unwrap_or(200.0);

    let node = msgs::node(&run, &name).expect("node");
    let beacons = msgs::beacon_service(&node, &run, n)
        .expect("beacon service")
        .subscriber_builder()
        .create()
        .expect("sub");
    let inbox = msgs::share_service(&node, &run, n, victim)
        .expect("share service")
        .publisher_builder()
        .create()
        .expect("pub");
    let wake = msgs::wake_service(&node, &run, n, Wake::Agent(victim))
        .expect("wake")
        .notifier_builder()
        .create()
        .expect("notifier");

    let mut k = 0u64;
    let mut last_beacon = Instant::now();
    let mut sent = 0u64;
    let period = Duration::from_secs_f64(1.0 / rate.max(1e-3));
    let started = Instant::now();
    while sent < count {
        while let Ok(Some(b)) = beacons.receive() {
            k = k.max(b.k);
            last_beacon = Instant::now();
        }
        if last_beacon.elapsed() > Duration::from_secs(3) && sent > 0 {
            break; // the run is over
        }
        let good_r = Mat2::new(4.0, 0.5, 0.5, 2.0);
        let attack = &attacks[(sent % attacks.len() as u64) as usize];
        let (z, r, step, target, sender) = match attack.as_str() {
            "nan" => (Vec2::new(f64::NAN, 0.0), good_r, k, 0, claim),
            "inf" => (
                Vec2::new(1.0, 2.0),
                Mat2::new(f64::INFINITY, 0.0, 0.0, 1.0),
                k,
                0,
                claim,
            ),
            "asym" => (
                Vec2::new(1.0, 2.0),
                Mat2::new(4.0, 1.0, -1.0, 2.0),
                k,
                0,
                claim,
            ),
            "nonpd" => (
                Vec2::new(1.0, 2.0),
                Mat2::new(1.0, 3.0, 3.0, 1.0),
                k,
                0,
                claim,
            ),
            "unknown-target" => (Vec2::new(1.0, 2.0), good_r, k, 9, claim),
            // k is the newest beacon's step: an agent that has finished
            // step k − 1 publishes beacon(k) at once (docs/protocol.md), while
            // the victim may still be at k − 1, so k − 2 is what is surely
            // past.
            "stale" => (Vec2::new(1.0, 2.0), good_r, k.saturating_sub(2), 0, claim),
            "future" => (Vec2::new(1.0, 2.0), good_r, k + 1000, 0, claim),
            "unknown-sender" => (Vec2::new(1.0, 2.0), good_r, k, 0, 40),
            // Valid content from a node that is not the claimed agent's.
            "spoof" | "flood" => (Vec2::new(1.0, 2.0), good_r, k, 0, claim),
            other => panic!("rogue: unknown attack {other}"),
        };
        let share = Share {
            sender,
            k: step,
            tracks: Vec::new(),
            fixes: vec![SharedFix { target, z, r }],
        };
        if inbox.send_copy(ShareMsg::from_share(&share)).is_ok() {
            sent += 1;
        }
        let _ = wake.notify();
        if attack != "flood" {
            std::thread::sleep(period);
        } else if sent.is_multiple_of(64) {
            // Bursts of 64, paced to the requested average rate.
            let due = started + period * (sent as u32);
            if let Some(d) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(d);
            }
        }
    }
    let secs = started.elapsed().as_secs_f64();
    println!(
        "{{\"sent\":{sent},\"seconds\":{secs:.3},\"rate\":{:.0}}}",
        sent as f64 / secs.max(1e-9)
    );
}

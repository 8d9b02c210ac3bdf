//! A hostile process for the fault tests: it joins a run's services (on the
//! spare ports) and sends measurement messages that must be rejected.
//! It learns the run's current step from the beacons it overhears.
//!
//! rogue --run-id R --n N --victim I --attack KIND [--name NODE] [--claim J]
//!       [--count C] [--rate HZ] [--tracks]
//! KIND: nan | inf | asym | nonpd | unknown-target | stale | future |
//!       unknown-sender | spoof | flood, or several separated by commas
//!       (cycled through, one message each); with `--tracks` (a run with
//!       track fusion: the `tshare` inbox) also track-nan | track-nonpd |
//!       track-tiny | track-target, a share whose one track is bad.

use std::time::{Duration, Instant};

use colro_core::linalg::{Cov, Mat2, State, Vec2};
use colro_core::step::{Share, SharedFix, SharedTrack};
use msgs::{ShareMsg, TrackShareMsg, Wake};

/// A share of step k whose one track is `kind`'s: a NaN mean, a covariance
/// that is not positive definite, one far smaller than any real fusion
/// gives, a target the run does not have.
fn bad_track(kind: &str, sender: u32, k: u64) -> Share {
    let mut t = SharedTrack {
        target: 0,
        k: k.saturating_sub(1),
        mean: State::from([1.0, 2.0, 0.0, 0.0, 0.0, 0.0]),
        cov: Cov::identity() * 25.0,
    };
    match kind {
        "track-nan" => t.mean[0] = f64::NAN,
        // The wire carries the upper triangle, so no asymmetry arrives;
        // an indefinite one does.
        "track-nonpd" => {
            t.cov[(0, 1)] = 100.0;
            t.cov[(1, 0)] = 100.0;
        }
        "track-tiny" => t.cov = Cov::identity() * 1e-12,
        "track-target" => t.target = 9,
        other => panic!("rogue: unknown attack {other}"),
    }
    Share {
        sender,
        k,
        fixes: Vec::new(),
        tracks: vec![t],
    }
}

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
    let tracks = args.iter().any(|a| a == "--tracks");
    let inbox = (!tracks).then(|| {
        msgs::share_service(&node, &run, n, victim)
            .expect("share service")
            .publisher_builder()
            .create()
            .expect("pub")
    });
    let track_inbox = tracks.then(|| {
        msgs::track_share_service(&node, &run, n, victim)
            .expect("track share service")
            .publisher_builder()
            .create()
            .expect("pub")
    });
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
            a if a.starts_with("track-") => (Vec2::zeros(), good_r, k, 0, claim),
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
        let share = if attack.starts_with("track-") {
            bad_track(attack, sender, step)
        } else {
            Share {
                sender,
                k: step,
                tracks: Vec::new(),
                fixes: vec![SharedFix {
                    target: Some(target),
                    z,
                    r,
                }],
            }
        };
        let ok = match (&inbox, &track_inbox) {
            (Some(p), _) => p.send_copy(ShareMsg::from_share(&share)).is_ok(),
            (_, Some(p)) => p.send_copy(TrackShareMsg::from_share(&share)).is_ok(),
            _ => unreachable!("one inbox"),
        };
        if ok {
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

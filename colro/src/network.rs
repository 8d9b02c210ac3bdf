//! Link impairments for study (docs/model.md, "Link impairments"): each
//! measurement message over an active link may be lost, or arrive after the
//! step's fusion deadline (late), with the loss rate and the delay of the
//! launch file's `[network]` table and its per-pair overrides.
//!
//! The fate of the message of step k from UAV i to UAV j is a function of
//! (seed, k, i, j) alone: a counter-based draw from the `network` stream
//! indexed by (k, i, j). The sender and the receiver compute it each on its
//! own, so the sender does not transmit into the transport what would not
//! arrive and the receiver does not wait for it; no arrival order, process
//! or swarm size enters, so adding a UAV changes no other pair's draws, and
//! a multi-process run gives the in-process traces on any transport.

use serde::{Deserialize, Serialize};

use crate::config::error::ConfigError;
use crate::rng;

/// Largest latency or jitter a launch file may set, ms (an hour, like the
/// protocol timeouts): beyond it every message is late anyway.
pub const MAX_DELAY_MS: f64 = 3_600_000.0;

/// `[network]` as written in a launch file. The defaults are an ideal
/// network: nothing lost, nothing late.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub struct NetworkCfg {
    /// Probability that one message is lost, in [0, 1].
    pub loss: f64,
    /// Fixed part of a message's delay, ms.
    pub latency_ms: f64,
    /// Mean of the exponential part of a message's delay, ms (queueing).
    pub jitter_ms: f64,
    /// A message whose delay exceeds this is late and not fused, ms; by
    /// default the step, `dt`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deadline_ms: Option<f64>,
    /// Per-pair overrides of `loss`, `latency-ms` and `jitter-ms`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub links: Vec<LinkCfg>,
}

/// One `[[network.links]]` entry: the link between the two UAVs of `pair`,
/// both directions. A key left out keeps the `[network]` value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct LinkCfg {
    pub pair: [u32; 2],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency_ms: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jitter_ms: Option<f64>,
}

/// One link's validated parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkModel {
    pub loss: f64,
    pub latency_ms: f64,
    pub jitter_ms: f64,
}

/// What became of one message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fate {
    Delivered,
    /// Lost on the way (the sender paid for it all the same).
    Lost,
    /// Arrived after the fusion deadline: discarded.
    Late,
}

/// The validated `[network]`: every link's model and the deadline.
#[derive(Clone, Debug, PartialEq)]
pub struct Network {
    default: LinkModel,
    /// Overrides by unordered pair (lower id first).
    pairs: Vec<((u32, u32), LinkModel)>,
    deadline_ms: f64,
}

impl Network {
    /// Validate `cfg` for a run of `n` UAVs with step `dt` (s); `file`
    /// names the launch file in errors.
    pub fn from_cfg(file: &str, cfg: &NetworkCfg, n: usize, dt: f64) -> Result<Self, ConfigError> {
        let bad = |key: String, reason: String| ConfigError::Invalid {
            file: file.into(),
            key,
            reason,
            at: None,
        };
        let prob = |key: String, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(v)
            } else {
                Err(bad(
                    key,
                    format!("must be a probability in [0, 1], got {v}"),
                ))
            }
        };
        let delay = |key: String, v: f64| {
            if v.is_finite() && (0.0..=MAX_DELAY_MS).contains(&v) {
                Ok(v)
            } else {
                Err(bad(
                    key,
                    format!("must be in [0, {MAX_DELAY_MS}] ms, got {v}"),
                ))
            }
        };
        let default = LinkModel {
            loss: prob("network.loss".into(), cfg.loss)?,
            latency_ms: delay("network.latency-ms".into(), cfg.latency_ms)?,
            jitter_ms: delay("network.jitter-ms".into(), cfg.jitter_ms)?,
        };
        let step_ms = dt * 1e3;
        let deadline_ms = match cfg.deadline_ms {
            None => step_ms,
            // A fix is fused at the step it was taken: the deadline lies
            // inside that step.
            Some(d) if d.is_finite() && d > 0.0 && d <= step_ms => d,
            Some(d) => {
                return Err(bad(
                    "network.deadline-ms".into(),
                    format!("must be in (0, dt = {step_ms}] ms, got {d}"),
                ));
            }
        };
        let mut pairs: Vec<((u32, u32), LinkModel)> = Vec::new();
        for (x, l) in cfg.links.iter().enumerate() {
            let key = |field: &str| format!("network.links[{x}].{field}");
            let [a, b] = l.pair;
            if a == b || a as usize >= n || b as usize >= n {
                return Err(bad(
                    key("pair"),
                    format!(
                        "must name two different UAVs, ids from 0 to {}, got [{a}, {b}]",
                        n.saturating_sub(1)
                    ),
                ));
            }
            let pair = (a.min(b), a.max(b));
            if pairs.iter().any(|(p, _)| *p == pair) {
                return Err(bad(key("pair"), format!("[{a}, {b}] is overridden twice")));
            }
            let model = LinkModel {
                loss: match l.loss {
                    Some(v) => prob(key("loss"), v)?,
                    None => default.loss,
                },
                latency_ms: match l.latency_ms {
                    Some(v) => delay(key("latency-ms"), v)?,
                    None => default.latency_ms,
                },
                jitter_ms: match l.jitter_ms {
                    Some(v) => delay(key("jitter-ms"), v)?,
                    None => default.jitter_ms,
                },
            };
            pairs.push((pair, model));
        }
        Ok(Network {
            default,
            pairs,
            deadline_ms,
        })
    }

    /// The model of the link between `i` and `j` (either direction).
    pub fn link(&self, i: usize, j: usize) -> LinkModel {
        let pair = (i.min(j) as u32, i.max(j) as u32);
        self.pairs
            .iter()
            .find(|(p, _)| *p == pair)
            .map_or(self.default, |(_, m)| *m)
    }

    pub fn deadline_ms(&self) -> f64 {
        self.deadline_ms
    }

    /// The fate of step k's message from `from` to `to` in run `seed`.
    pub fn fate(&self, seed: u64, k: u64, from: usize, to: usize) -> Fate {
        let m = self.link(from, to);
        // An ideal link needs no draw (the draw could not change its fate).
        if m.loss == 0.0 && m.jitter_ms == 0.0 && m.latency_ms <= self.deadline_ms {
            return Fate::Delivered;
        }
        let (u_loss, u_delay) = draw(seed, k, from, to);
        if u_loss < m.loss {
            Fate::Lost
        } else if delay_ms(&m, u_delay) > self.deadline_ms {
            Fate::Late
        } else {
            Fate::Delivered
        }
    }
}

/// The two uniforms on [0, 1) of step k's message from `from` to `to`: the
/// first decides loss, the second the delay. Both are always drawn, so a
/// message's delay does not depend on the loss rate, and the messages lost
/// at one rate are among those lost at any higher rate (common random
/// numbers across a loss sweep).
pub fn draw(seed: u64, k: u64, from: usize, to: usize) -> (f64, f64) {
    let mut s = rng::stream(seed, "network", index(k, from, to));
    let u_loss = rng::uniform01(&mut s);
    (u_loss, rng::uniform01(&mut s))
}

/// The stream index of (k, from, to): 8 bits per UAV id (ids < 64) and the
/// step above them (k < 2^48, far above `MAX_STEPS`), so that no two
/// messages share a stream and the swarm's size does not enter.
fn index(k: u64, from: usize, to: usize) -> u64 {
    debug_assert!(from < 256 && to < 256 && k < 1 << 48);
    k << 16 | (from as u64) << 8 | to as u64
}

/// latency + jitter·E, E a unit exponential by inversion of `u` in [0, 1).
fn delay_ms(m: &LinkModel, u: f64) -> f64 {
    m.latency_ms - m.jitter_ms * (1.0 - u).ln()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inproc::Collect;

    fn net(cfg: &NetworkCfg, n: usize) -> Network {
        Network::from_cfg("t.toml", cfg, n, 1.0).expect("valid")
    }

    fn lossy(loss: f64) -> NetworkCfg {
        NetworkCfg {
            loss,
            ..Default::default()
        }
    }

    /// Messages of steps 0..steps between every ordered pair of 5 UAVs.
    fn messages(steps: u64) -> impl Iterator<Item = (u64, usize, usize)> {
        (0..steps).flat_map(|k| {
            (0..5).flat_map(move |i| (0..5).filter(move |&j| j != i).map(move |j| (k, i, j)))
        })
    }

    #[test]
    fn loss_frequency_is_within_a_binomial_bound() {
        // 2000 steps × 20 ordered pairs = N = 40 000 messages. At loss p the
        // count lost is Binomial(N, p): mean Np, sd sqrt(Np(1−p)). p = 0.1:
        // 4000 ± 60; p = 0.5: 20 000 ± 100. Bounds at 5 sd (a false alarm
        // about once in 1.7 million).
        for (p, mean, sd) in [(0.1, 4000.0, 60.0), (0.5, 20_000.0, 100.0)] {
            let n = net(&lossy(p), 5);
            let lost = messages(2000)
                .filter(|&(k, i, j)| n.fate(7, k, i, j) == Fate::Lost)
                .count() as f64;
            assert!((lost - mean).abs() < 5.0 * sd, "p = {p}: {lost} lost");
        }
    }

    #[test]
    fn late_frequency_follows_the_exponential_tail() {
        // latency 50 ms + Exp(mean 100 ms), deadline 200 ms: late when the
        // exponential part exceeds 150 ms, P = exp(−1.5) = 0.223130. Over
        // N = 40 000 messages: 8925.2 ± sqrt(N·0.22313·0.77687) = 83.3.
        let cfg = NetworkCfg {
            latency_ms: 50.0,
            jitter_ms: 100.0,
            deadline_ms: Some(200.0),
            ..Default::default()
        };
        let n = net(&cfg, 5);
        let late = messages(2000)
            .filter(|&(k, i, j)| n.fate(3, k, i, j) == Fate::Late)
            .count() as f64;
        assert!((late - 8925.2).abs() < 5.0 * 83.3, "{late} late");
        // A fixed latency beyond the deadline makes every message late,
        // one under it none.
        for (latency, want) in [(250.0, Fate::Late), (150.0, Fate::Delivered)] {
            let cfg = NetworkCfg {
                latency_ms: latency,
                deadline_ms: Some(200.0),
                ..Default::default()
            };
            let n = net(&cfg, 5);
            assert!(messages(50).all(|(k, i, j)| n.fate(3, k, i, j) == want));
        }
    }

    #[test]
    fn the_extremes_lose_nothing_or_everything() {
        let (none, all) = (net(&lossy(0.0), 5), net(&lossy(1.0), 5));
        assert!(messages(200).all(|(k, i, j)| none.fate(1, k, i, j) == Fate::Delivered));
        assert!(messages(200).all(|(k, i, j)| all.fate(1, k, i, j) == Fate::Lost));
    }

    #[test]
    fn a_message_lost_at_one_rate_is_lost_at_every_higher_rate() {
        let (lo, hi) = (net(&lossy(0.1), 5), net(&lossy(0.3), 5));
        let mut at_lo = 0;
        for (k, i, j) in messages(500) {
            if lo.fate(2, k, i, j) == Fate::Lost {
                at_lo += 1;
                assert_eq!(hi.fate(2, k, i, j), Fate::Lost);
            }
        }
        assert!(at_lo > 0);
    }

    #[test]
    fn a_draw_names_its_message_and_nothing_else() {
        // Directions, steps and seeds draw apart; the swarm's size does not
        // enter (a 3-UAV and a 5-UAV network give pair 0→1 one fate).
        assert_ne!(draw(1, 4, 0, 1), draw(1, 4, 1, 0));
        assert_ne!(draw(1, 4, 0, 1), draw(1, 5, 0, 1));
        assert_ne!(draw(1, 4, 0, 1), draw(2, 4, 0, 1));
        assert_eq!(draw(1, 4, 0, 1), draw(1, 4, 0, 1));
        let (three, five) = (net(&lossy(0.5), 3), net(&lossy(0.5), 5));
        for k in 0..300 {
            assert_eq!(three.fate(9, k, 0, 1), five.fate(9, k, 0, 1));
        }
    }

    #[test]
    fn a_pair_override_changes_that_pair_alone() {
        // Default ideal; the link 2–0 (written in either order) always lost.
        let cfg = NetworkCfg {
            links: vec![LinkCfg {
                pair: [2, 0],
                loss: Some(1.0),
                latency_ms: None,
                jitter_ms: None,
            }],
            ..Default::default()
        };
        let n = net(&cfg, 4);
        for (k, i, j) in messages(100).filter(|&(_, i, j)| i < 4 && j < 4) {
            let want = if (i, j) == (0, 2) || (i, j) == (2, 0) {
                Fate::Lost
            } else {
                Fate::Delivered
            };
            assert_eq!(n.fate(5, k, i, j), want, "k {k} {i}→{j}");
        }
        // The override keeps the keys it does not set.
        let cfg = NetworkCfg {
            latency_ms: 30.0,
            links: vec![LinkCfg {
                pair: [1, 0],
                loss: Some(0.25),
                latency_ms: None,
                jitter_ms: None,
            }],
            ..Default::default()
        };
        let m = net(&cfg, 2).link(0, 1);
        assert_eq!((m.loss, m.latency_ms, m.jitter_ms), (0.25, 30.0, 0.0));
    }

    fn key_of(sets: &[&str]) -> String {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        match crate::settings::parse("bad.toml", LAUNCH, &sets) {
            Err(ConfigError::Invalid { file, key, .. }) => {
                assert_eq!(file, "bad.toml");
                key
            }
            other => panic!("{sets:?}: {other:?}"),
        }
    }

    #[test]
    fn bad_values_name_their_key() {
        assert_eq!(key_of(&["network.loss=1.5"]), "network.loss");
        assert_eq!(key_of(&["network.loss=-0.1"]), "network.loss");
        assert_eq!(key_of(&["network.loss=nan"]), "network.loss");
        assert_eq!(key_of(&["network.latency-ms=-1"]), "network.latency-ms");
        assert_eq!(key_of(&["network.jitter-ms=inf"]), "network.jitter-ms");
        // dt = 1 s: the deadline lies in (0, 1000] ms.
        assert_eq!(key_of(&["network.deadline-ms=1001"]), "network.deadline-ms");
        assert_eq!(key_of(&["network.deadline-ms=0"]), "network.deadline-ms");
        // The file has UAVs 0, 1, 2.
        let pair = |p: &str| format!("network.links=[{{pair={p}, loss=0.5}}]");
        for p in ["[0, 3]", "[1, 1]"] {
            assert_eq!(key_of(&[&pair(p)]), "network.links[0].pair");
        }
        assert_eq!(
            key_of(&["network.links=[{pair=[0, 1]}, {pair=[1, 0]}]"]),
            "network.links[1].pair"
        );
        assert_eq!(
            key_of(&["network.links=[{pair=[0, 1], loss=2}]"]),
            "network.links[0].loss"
        );
        let ok: Vec<String> = vec![pair("[2, 0]"), "network.deadline-ms=1000".into()];
        assert!(crate::settings::parse("ok.toml", LAUNCH, &ok).is_ok());
    }

    const LAUNCH: &str = include_str!("../../launch/single-3uav.toml");

    fn run(sets: &[&str]) -> Collect {
        let mut all = vec!["steps=25".to_string()];
        all.extend(sets.iter().map(|s| s.to_string()));
        let s = crate::settings::parse("t.toml", LAUNCH, &all).expect("valid");
        crate::inproc::collect(
            &s,
            s.launch.seed,
            crate::step::WireSizes {
                share: 100,
                track: 0,
            },
        )
    }

    fn lines(c: &Collect) -> Vec<String> {
        c.agents
            .iter()
            .flatten()
            .map(crate::trace::to_line)
            .collect()
    }

    #[test]
    fn loss_zero_changes_no_byte_of_the_traces() {
        let (plain, zero) = (run(&[]), run(&["network.loss=0.0"]));
        assert_eq!(lines(&plain), lines(&zero));
        assert!(lines(&zero).iter().all(|l| !l.contains("shares_")));
    }

    #[test]
    fn at_loss_one_no_share_is_fused_and_every_one_is_counted() {
        let c = run(&["network.loss=1.0"]);
        let mut links = 0;
        for (i, recs) in c.agents.iter().enumerate() {
            for r in recs {
                // Only the UAV's own fixes are fused.
                assert!(
                    r.fused.iter().all(|f| f.sender == i as u32),
                    "{i} k {}",
                    r.k
                );
                assert_eq!(r.received, 0);
                // Every active peer's share lost, none late or missed.
                assert_eq!(r.shares_lost, r.links_active);
                assert!(r.shares_late.is_empty() && r.missed.is_empty());
                // Transmitted, so paid: one message per active link.
                assert_eq!(r.sent, r.links_active.len() as u64);
                links += r.links_active.len();
            }
        }
        // The scenario starts with every link on (the filters converge):
        // the test would pass vacuously without links.
        assert!(links > 0);
    }

    #[test]
    fn a_lossy_pair_loses_only_its_own_shares() {
        let c = run(&["network.links=[{pair=[0, 1], loss=1.0}]"]);
        let mut lost = 0;
        for (i, recs) in c.agents.iter().enumerate() {
            for r in recs {
                let other = match i {
                    0 => Some(1),
                    1 => Some(0),
                    _ => None,
                };
                let want: Vec<u32> = other
                    .filter(|o| r.links_active.contains(o))
                    .into_iter()
                    .collect();
                assert_eq!(r.shares_lost, want, "agent {i} k {}", r.k);
                assert!(r.fused.iter().all(|f| Some(f.sender) != other));
                lost += r.shares_lost.len();
                // Agent 2's links are ideal: every active peer fused.
                if i == 2 {
                    assert_eq!(r.received, r.links_active.len() as u64);
                }
            }
        }
        assert!(lost > 0);
    }
}

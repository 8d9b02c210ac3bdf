//! The launch file's `transport` key and `[zenoh]` table (their
//! vocabulary in `colro_core::config`), validated into typed
//! [`TransportSettings`] before anything starts (docs/protocol.md,
//! "Transports").
//!
//! `transport = "iceoryx2"` (default): shared memory, one host. `transport
//! = "zenoh"`: TCP between the processes, each at an address the launch
//! file names — so that no traffic leaves those addresses, multicast
//! scouting is always off and every connection is one the file lists:
//!
//! ```toml
//! transport = "zenoh"
//! [zenoh]
//! mode = "peer"                                   # or "client"
//! target-sim = "tcp/127.0.0.1:7447"               # where target-sim listens
//! agents = ["tcp/127.0.0.1:7448", "tcp/127.0.0.1:7449"]  # agent i listens at agents[i]
//! ```
//!
//! In `peer` mode every process listens at its endpoint and connects to
//! those of target-sim and of the agents with a lower id: a full mesh, one
//! TCP connection per pair, every message one hop. In `client` mode the
//! agents listen nowhere and connect to target-sim alone, which routes
//! (`agents` must then be empty). No IO here. Whether a build carries the
//! transport is checked apart (the `zenoh` feature, `crate::open::check_built`):
//! these settings are checked the same in every build.
//!
//! An optional `[zenoh.tls]` table puts every link on mutually
//! authenticated TLS, each process with a certificate of its own, and
//! makes every process enforce zenoh's access control by the peer's
//! certificate name (msgs' `zenoh_bus`, docs/protocol.md "Transports"):
//!
//! ```toml
//! [zenoh.tls]
//! ca = "/etc/colro/ca.pem"                  # the run's CA certificate (PEM)
//! certificate = "/etc/colro/{name}.pem"     # {name}: target-sim, agent-0, agent-1, …
//! key = "/etc/colro/{name}.key"
//! ```
//!
//! The endpoints stay `tcp/<ip>:<port>` in the file; the table switches
//! their links to zenoh's `quic/` at the same address and port, over UDP
//! (QUIC carries TLS 1.3 itself; zenoh 1.10.2's `tls/` link loses messages:
//! docs/protocol.md, "Why QUIC, not zenoh's tls/ link"). Relative paths are
//! relative to each process's working directory (a launch file names no
//! other files, and its resolved copy in the run directory is what the
//! processes read). Here only the strings are checked; the files are read,
//! and a missing one named, where the session opens.

use std::net::SocketAddr;

use colro_core::config::{ConfigError, TlsCfg, Transport, ZenohCfg, ZenohMode};
use colro_core::settings::Settings;

/// The placeholder for a process's name in `certificate` and `key`.
pub const NAME: &str = "{name}";

/// The validated `[zenoh.tls]`: paths as written, `{name}` still in the
/// per-process ones.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TlsSettings {
    pub ca: String,
    pub certificate: String,
    pub key: String,
}

impl TlsSettings {
    /// The certificate and key paths of the process `name` (`target-sim`,
    /// `agent-<i>`: also its certificate's common name).
    pub fn identity(&self, name: &str) -> (String, String) {
        (
            self.certificate.replace(NAME, name),
            self.key.replace(NAME, name),
        )
    }
}

/// The certificate name of agent i (and of its zenoh identity).
pub fn agent_name(i: usize) -> String {
    format!("agent-{i}")
}

/// The certificate name of target-sim.
pub const TARGET_SIM_NAME: &str = "target-sim";

/// A TCP endpoint at one named address.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Endpoint(pub SocketAddr);

impl Endpoint {
    /// The zenoh TCP locator: `tcp/127.0.0.1:7447`, `tcp/[::1]:7447`.
    pub fn locator(&self) -> String {
        format!("tcp/{}", self.0)
    }
}

/// The validated zenoh settings.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ZenohSettings {
    pub mode: ZenohMode,
    pub target_sim: Endpoint,
    /// One per agent in peer mode, none in client mode.
    pub agents: Vec<Endpoint>,
    /// Some: every link is QUIC (TLS 1.3) with these identities.
    pub tls: Option<TlsSettings>,
}

impl ZenohSettings {
    /// The locator of `e` on this run's links: `quic/<ip>:<port>` (UDP)
    /// with `[zenoh.tls]`, else `tcp/<ip>:<port>`.
    pub fn locator(&self, e: &Endpoint) -> String {
        match self.tls {
            Some(_) => format!("quic/{}", e.0),
            None => e.locator(),
        }
    }
}

/// The validated transport of a run.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TransportSettings {
    pub kind: Transport,
    /// Some exactly when `kind` is zenoh.
    pub zenoh: Option<ZenohSettings>,
}

/// The run's transport from its validated settings; `file` names the
/// launch file in errors.
pub fn of(file: &str, settings: &Settings) -> Result<TransportSettings, ConfigError> {
    let l = &settings.launch;
    validate(file, l.transport, &l.zenoh, settings.n())
}

/// Validate `transport` and `[zenoh]` for a swarm of `n`; `file` names the
/// launch file in errors.
pub fn validate(
    file: &str,
    kind: Transport,
    cfg: &ZenohCfg,
    n: usize,
) -> Result<TransportSettings, ConfigError> {
    let bad = |key: &str, reason: String| ConfigError::Invalid {
        file: file.into(),
        key: key.into(),
        reason,
        at: None,
    };
    if kind == Transport::Iceoryx2 {
        // A `[zenoh]` table beside iceoryx2 is kept but unused, so that
        // `--set transport=iceoryx2` switches a zenoh launch file back.
        return Ok(TransportSettings::default());
    }
    let target_sim = match &cfg.target_sim {
        Some(s) => endpoint(s).map_err(|r| bad("zenoh.target-sim", r))?,
        None => {
            return Err(bad(
                "zenoh.target-sim",
                "missing: transport = \"zenoh\" needs target-sim's endpoint, e.g. \"tcp/127.0.0.1:7447\"".into(),
            ));
        }
    };
    let mut agents = Vec::with_capacity(cfg.agents.len());
    match cfg.mode {
        ZenohMode::Peer => {
            if cfg.agents.len() != n {
                return Err(bad(
                    "zenoh.agents",
                    format!(
                        "peer mode needs one endpoint per UAV ({n}), got {}",
                        cfg.agents.len()
                    ),
                ));
            }
            for (i, s) in cfg.agents.iter().enumerate() {
                let e = endpoint(s).map_err(|r| bad(&format!("zenoh.agents[{i}]"), r))?;
                if e == target_sim || agents.contains(&e) {
                    return Err(bad(
                        &format!("zenoh.agents[{i}]"),
                        format!("{} is already another process's endpoint", e.locator()),
                    ));
                }
                agents.push(e);
            }
        }
        ZenohMode::Client => {
            if !cfg.agents.is_empty() {
                return Err(bad(
                    "zenoh.agents",
                    "client mode: agents listen nowhere (they connect to target-sim); remove the list or use mode = \"peer\"".into(),
                ));
            }
        }
    }
    let tls = match &cfg.tls {
        None => None,
        Some(t) => Some(tls(t).map_err(|(k, r)| bad(&format!("zenoh.tls.{k}"), r))?),
    };
    Ok(TransportSettings {
        kind,
        zenoh: Some(ZenohSettings {
            mode: cfg.mode,
            target_sim,
            agents,
            tls,
        }),
    })
}

/// `[zenoh.tls]`: all three paths, `{name}` in each per-process one (one
/// certificate shared by all would let any process speak as any other)
/// and not in the CA's; on error the key and the reason.
fn tls(t: &TlsCfg) -> Result<TlsSettings, (&'static str, String)> {
    let path = |key: &'static str, v: &Option<String>, per_process: bool| {
        let v = v.as_deref().ok_or_else(|| {
            (
                key,
                "missing: [zenoh.tls] needs ca, certificate and key".to_string(),
            )
        })?;
        if v.trim().is_empty() {
            return Err((key, "an empty path".to_string()));
        }
        let named = v.contains(NAME);
        // Any brace but the placeholder's is a typo (`{nmae}`, `{id}`).
        if v.replace(NAME, "").contains(['{', '}']) {
            return Err((key, format!("`{v}`: the only placeholder is {NAME}")));
        }
        if per_process && !named {
            return Err((
                key,
                format!(
                    "`{v}`: needs {NAME} (target-sim, agent-0, …): each process has a certificate of its own"
                ),
            ));
        }
        if !per_process && named {
            return Err((
                key,
                format!("`{v}`: the CA is the run's, one for every process: no {NAME}"),
            ));
        }
        Ok(v.to_string())
    };
    let s = TlsSettings {
        ca: path("ca", &t.ca, false)?,
        certificate: path("certificate", &t.certificate, true)?,
        key: path("key", &t.key, true)?,
    };
    if s.certificate == s.key {
        return Err(("key", "the same path as the certificate".into()));
    }
    Ok(s)
}

/// `tcp/<ip>:<port>` at a named address: neither an unspecified address
/// (0.0.0.0 or ::, which would listen on every interface) nor port 0
/// (the others must know where to connect).
fn endpoint(s: &str) -> Result<Endpoint, String> {
    if s.starts_with("tls/") || s.starts_with("quic/") {
        return Err(format!(
            "`{s}`: write tcp/<ip>:<port>; a [zenoh.tls] table puts every link on TLS"
        ));
    }
    let addr = s
        .strip_prefix("tcp/")
        .ok_or_else(|| format!("`{s}`: expected tcp/<ip>:<port>, e.g. tcp/127.0.0.1:7447"))?;
    let addr: SocketAddr = addr
        .parse()
        .map_err(|_| format!("`{s}`: `{addr}` is not an <ip>:<port> (IPv6 as [::1]:7447)"))?;
    if addr.ip().is_unspecified() {
        return Err(format!(
            "`{s}`: an unspecified address listens on every interface; name the one to use"
        ));
    }
    if addr.port() == 0 {
        return Err(format!(
            "`{s}`: port 0; name the port the others connect to"
        ));
    }
    Ok(Endpoint(addr))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(mode: ZenohMode, sim: &str, agents: &[&str]) -> ZenohCfg {
        ZenohCfg {
            mode,
            target_sim: Some(sim.into()),
            agents: agents.iter().map(|s| s.to_string()).collect(),
            tls: None,
        }
    }

    fn reason(e: ConfigError) -> (String, String) {
        match e {
            ConfigError::Invalid { key, reason, .. } => (key, reason),
            other => panic!("{other}"),
        }
    }

    #[test]
    fn iceoryx2_needs_no_table() {
        let t = validate("f", Transport::Iceoryx2, &ZenohCfg::default(), 3).unwrap();
        assert_eq!(t, TransportSettings::default());
    }

    #[test]
    fn endpoints_are_checked_by_hand() {
        assert_eq!(
            endpoint("tcp/127.0.0.1:7447").unwrap().locator(),
            "tcp/127.0.0.1:7447"
        );
        assert_eq!(endpoint("tcp/[::1]:9").unwrap().locator(), "tcp/[::1]:9");
        for bad in [
            "udp/127.0.0.1:7447",
            "tls/127.0.0.1:7447",
            "quic/127.0.0.1:7447",
            "tcp/localhost:7447",
            "tcp/127.0.0.1",
            "tcp/0.0.0.0:7447",
            "tcp/[::]:7447",
            "tcp/127.0.0.1:0",
        ] {
            assert!(endpoint(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn peer_mode_needs_one_distinct_endpoint_per_agent() {
        let sim = "tcp/127.0.0.1:7447";
        let ok = cfg(
            ZenohMode::Peer,
            sim,
            &["tcp/127.0.0.1:7448", "tcp/127.0.0.1:7449"],
        );
        let t = validate("f", Transport::Zenoh, &ok, 2).unwrap();
        let z = t.zenoh.unwrap();
        assert_eq!(z.agents.len(), 2);
        assert_eq!(z.target_sim.locator(), sim);
        let (key, _) = reason(validate("f", Transport::Zenoh, &ok, 3).unwrap_err());
        assert_eq!(key, "zenoh.agents");
        let dup = cfg(ZenohMode::Peer, sim, &["tcp/127.0.0.1:7448", sim]);
        let (key, why) = reason(validate("f", Transport::Zenoh, &dup, 2).unwrap_err());
        assert_eq!(key, "zenoh.agents[1]");
        assert!(why.contains("already"), "{why}");
        let bad = cfg(ZenohMode::Peer, sim, &["tcp/0.0.0.0:7448"]);
        let (key, _) = reason(validate("f", Transport::Zenoh, &bad, 1).unwrap_err());
        assert_eq!(key, "zenoh.agents[0]");
    }

    #[test]
    fn client_mode_lists_no_agents_and_target_sim_is_required() {
        let c = cfg(
            ZenohMode::Client,
            "tcp/127.0.0.1:7447",
            &["tcp/127.0.0.1:7448"],
        );
        let (key, _) = reason(validate("f", Transport::Zenoh, &c, 1).unwrap_err());
        assert_eq!(key, "zenoh.agents");
        let none = ZenohCfg::default();
        let (key, _) = reason(validate("f", Transport::Zenoh, &none, 1).unwrap_err());
        assert_eq!(key, "zenoh.target-sim");
        let c = cfg(ZenohMode::Client, "tcp/127.0.0.1:7447", &[]);
        assert!(
            validate("f", Transport::Zenoh, &c, 5)
                .unwrap()
                .zenoh
                .unwrap()
                .agents
                .is_empty()
        );
    }

    #[test]
    fn tls_needs_three_paths_and_a_name_in_each_identity() {
        let good = TlsCfg {
            ca: Some("pki/ca.pem".into()),
            certificate: Some("pki/{name}.pem".into()),
            key: Some("pki/{name}.key".into()),
        };
        let mut c = cfg(ZenohMode::Client, "tcp/127.0.0.1:7447", &[]);
        c.tls = Some(good.clone());
        let z = validate("f", Transport::Zenoh, &c, 2)
            .unwrap()
            .zenoh
            .unwrap();
        assert_eq!(z.locator(&z.target_sim), "quic/127.0.0.1:7447");
        let t = z.tls.unwrap();
        assert_eq!(
            t.identity(&agent_name(1)),
            ("pki/agent-1.pem".to_string(), "pki/agent-1.key".to_string())
        );
        // (the table, the key the error names)
        let cases = [
            (
                TlsCfg {
                    ca: None,
                    ..good.clone()
                },
                "zenoh.tls.ca",
            ),
            (
                TlsCfg {
                    ca: Some("pki/{name}-ca.pem".into()),
                    ..good.clone()
                },
                "zenoh.tls.ca",
            ),
            (
                TlsCfg {
                    certificate: Some("pki/swarm.pem".into()),
                    ..good.clone()
                },
                "zenoh.tls.certificate",
            ),
            (
                TlsCfg {
                    certificate: Some("pki/{id}.pem".into()),
                    ..good.clone()
                },
                "zenoh.tls.certificate",
            ),
            (
                TlsCfg {
                    key: Some(" ".into()),
                    ..good.clone()
                },
                "zenoh.tls.key",
            ),
            (
                TlsCfg {
                    key: good.certificate.clone(),
                    ..good.clone()
                },
                "zenoh.tls.key",
            ),
        ];
        for (t, want) in cases {
            c.tls = Some(t.clone());
            let (key, _) = reason(validate("f", Transport::Zenoh, &c, 2).unwrap_err());
            assert_eq!(key, want, "{t:?}");
        }
    }
}

//! A zenoh session's configuration, and with `[zenoh.tls]` its access
//! control (docs/protocol.md, "TLS and access control").

use crate::transport::{TARGET_SIM_NAME, TlsSettings, agent_name};

use super::zerr;
use crate::BusError;

/// Who a session is, for TLS and access control: the process's name
/// (its certificate's common name), the run and its swarm size.
pub(super) struct Identity<'a> {
    pub(super) tls: &'a TlsSettings,
    pub(super) name: String,
    pub(super) run: &'a str,
    pub(super) n: usize,
    /// A client-mode agent: its one neighbour is target-sim, the router.
    pub(super) behind_router: bool,
}

/// The session configuration of one process: its mode, where it listens
/// and what it connects to, all from the launch file; no multicast or
/// gossip scouting, so a session meets only the endpoints named; a put
/// waits at most `put_bound` for a neighbour's full queue, then that
/// neighbour's link is closed. With `id`, TLS links only and the run's
/// access control.
pub(super) fn config(
    mode: &str,
    listen: &[String],
    connect: &[String],
    id: Option<&Identity>,
    put_bound: std::time::Duration,
) -> Result<zenoh::Config, BusError> {
    let list = |v: &[String]| {
        let quoted: Vec<String> = v.iter().map(|s| format!("\"{s}\"")).collect();
        format!("[{}]", quoted.join(","))
    };
    let mut c = zenoh::Config::default();
    let mut set = |key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(zerr(format!("zenoh config {key}")))
    };
    set("mode", format!("\"{mode}\""))?;
    set("listen/endpoints", list(listen))?;
    set("connect/endpoints", list(connect))?;
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "false".into())?;
    set(
        "transport/link/tx/queue/congestion_control/block/wait_before_close",
        put_bound.as_micros().to_string(),
    )?;
    // What a TCP link may hold unsent for a neighbour that reads nothing:
    // 32 KiB (the kernel doubles it), a few hundred steps of a UAV's
    // messages to it, so that such a neighbour fills it, and is cut off
    // (above), within those steps rather than after the kernel's 4 MiB.
    set("transport/link/tcp/so_sndbuf", (32 * 1024).to_string())?;
    // Agents start together, so a peer's listener may come up just after
    // our first try: retry soon (the default waits 1 s, then longer).
    set(
        "connect/retry",
        "{period_init_ms: 20, period_max_ms: 500, period_increase_factor: 2}".into(),
    )?;
    if let Some(id) = id {
        let (ca, cert, key) = identity_files(id.tls, &id.name)?;
        // No tcp link at all: a session that cannot speak TLS speaks not.
        // QUIC (TLS 1.3 in QUIC), not zenoh 1.10.2's tls/ link, which
        // reads and writes one rustls connection from two threads at once
        // and so drops links and their messages (docs/protocol.md).
        set("transport/link/protocols", "[\"quic\"]".into())?;
        // One identity for both directions, so that whichever side of a
        // pair connected, each learns the other's common name. The name
        // is not checked against the endpoint's address
        // (verify_name_on_connect): the CA vouches for the certificate,
        // and the access control for the name in it.
        set(
            "transport/link/tls",
            format!(
                "{{root_ca_certificate: {ca}, listen_certificate: {cert}, listen_private_key: {key}, \
                 connect_certificate: {cert}, connect_private_key: {key}, \
                 enable_mtls: true, verify_name_on_connect: false}}",
                ca = json_str(&ca),
                cert = json_str(&cert),
                key = json_str(&key),
            ),
        )?;
        let rules = if id.behind_router {
            router_acl(id.run)
        } else {
            acl(id.run, id.n)
        };
        set("access_control", rules)?;
    }
    Ok(c)
}

/// The CA, certificate and key of the process `name`, absolute, after
/// checking that each can be read and that the certificate is `name`'s:
/// its common name is what every peer's access control knows the process
/// by, so a certificate made for another process (agent-2's given to
/// agent-1) would have every put it makes refused, silently, by the
/// others. `colro run` checks each process of its part so before it starts
/// any; each process checks itself as it opens its session.
pub fn identity_files(tls: &TlsSettings, name: &str) -> Result<(String, String, String), BusError> {
    let (cert, key) = tls.identity(name);
    let ca = readable("ca", "CA certificate", &tls.ca)?;
    let abs_cert = readable("certificate", "certificate", &cert)?;
    let key = readable("key", "private key", &key)?;
    let bad = |detail: String| BusError::TlsFile {
        key: "certificate",
        what: "certificate".into(),
        path: cert.clone(),
        detail,
    };
    let pem = std::fs::read(&cert).map_err(|e| bad(e.to_string()))?;
    let cn = common_name(&pem).map_err(bad)?;
    if cn != name {
        return Err(bad(format!(
            "made for `{cn}` (its common name), not for `{name}`, the process that would use it: \
             the others' access control would refuse what it sends (each process needs the \
             certificate of its own name, docs/protocol.md \"TLS and access control\")"
        )));
    }
    Ok((ca, abs_cert, key))
}

/// The common name of the first certificate in a PEM file.
fn common_name(pem: &[u8]) -> Result<String, String> {
    use x509_parser::pem::parse_x509_pem;
    let (_, block) = parse_x509_pem(pem).map_err(|e| format!("not a PEM certificate ({e})"))?;
    if block.label != "CERTIFICATE" {
        return Err(format!(
            "its first PEM block is a `{}`, not a CERTIFICATE",
            block.label
        ));
    }
    let x509 = block
        .parse_x509()
        .map_err(|e| format!("not an X.509 certificate ({e})"))?;
    let mut names = x509.subject().iter_common_name();
    match (names.next(), names.next()) {
        (Some(cn), None) => cn
            .as_str()
            .map(str::to_string)
            .map_err(|e| format!("its common name is not a string ({e})")),
        (None, _) => Err("it has no common name (CN): no process's name".into()),
        (Some(_), Some(_)) => Err("it has more than one common name (CN)".into()),
    }
}

/// `path` made absolute (zenoh reads it later, on its own threads) after
/// checking that it can be read, so that a wrong path is named here.
fn readable(key: &'static str, what: &str, path: &str) -> Result<String, BusError> {
    let fail = |e: std::io::Error| BusError::TlsFile {
        key,
        what: what.into(),
        path: path.into(),
        detail: e.to_string(),
    };
    std::fs::File::open(path).map_err(fail)?;
    let abs = std::path::absolute(path).map_err(fail)?;
    abs.into_os_string()
        .into_string()
        .map_err(|_| BusError::TlsFile {
            key,
            what: what.into(),
            path: path.into(),
            detail: "not UTF-8".into(),
        })
}

/// A JSON5 string literal.
fn json_str(s: &str) -> String {
    let mut out = String::from("\"");
    for ch in s.chars() {
        match ch {
            '"' | '\\' => {
                out.push('\\');
                out.push(ch);
            }
            c if c.is_control() => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// The access control of a client-mode agent: everything reaches it
/// through the router, so the router's name is all it can check (and the
/// router checked each publisher's). It still refuses anything from a
/// neighbour that is not target-sim — say, a host with a publicly
/// certified key at the router's address, which zenoh's connecting side
/// would trust (it adds the web's roots to the run's CA).
fn router_acl(run: &str) -> String {
    format!(
        "{{enabled: true, default_permission: \"deny\", \
         rules: [{{id: \"router\", messages: [\"put\", \"declare_subscriber\", \"query\", \"reply\", \"declare_queryable\"], \
         flows: [\"ingress\", \"egress\"], permission: \"allow\", key_exprs: [\"colro/{run}/**\"]}}], \
         subjects: [{{id: \"{TARGET_SIM_NAME}\", cert_common_names: [\"{TARGET_SIM_NAME}\"]}}], \
         policies: [{{rules: [\"router\"], subjects: [\"{TARGET_SIM_NAME}\"]}}]}}"
    )
}

/// The access control of run `run` with agents 0..n, the same in every
/// process: default deny, and subjects by certificate common name only.
/// Each process checks what its direct neighbours send it (ingress) and
/// what it sends them (egress):
///
/// * ingress put on `colro/<run>/beacon/<j>`, `beacon/*/*/<j>` (a cell),
///   `share/*/<j>`, `done/<j>` only from `agent-<j>`; on
///   `sense/*/target-sim` only from `target-sim`; ingress reply on
///   `beacon-of/<j>` (a beacon asked for) only from `agent-<j>`;
/// * ingress subscriber declarations only on what each process reads: from
///   `agent-<j>` on its own inboxes `sense/<j>/*` and `share/<j>/*` and the
///   beacons (`beacon/*`, `beacon/*/*/*`), from `target-sim` on `done/*`;
///   a queryable only on `beacon-of/<j>` from `agent-<j>` (a publisher
///   sends only to neighbours whose subscriptions it accepted: so a holder
///   of agent 2's certificate cannot read agent 1's inbox or the dones);
/// * egress puts only of what the neighbour reads, the same keys: to
///   `agent-<j>` its inboxes and the beacons, to `target-sim` the dones
///   (the ingress rule on declarations alone let one done of a run reach
///   a holder of agent 2's certificate whose subscription it denied: the
///   egress rule stops what zenoh sends before it has judged one);
/// * egress queries, replies and declarations on `colro/<run>/**` to the
///   swarm's names only; ingress queries on `colro/<run>/beacon-of/*` from
///   the swarm's names.
///
/// Anything else — another run's keys, deletes, other queries, liveliness — is
/// denied, and a neighbour whose name is none of these (no certificate
/// gets this far without one from the run's CA) matches no subject.
fn acl(run: &str, n: usize) -> String {
    let names: Vec<String> = std::iter::once(TARGET_SIM_NAME.to_string())
        .chain((0..n).map(agent_name))
        .collect();
    let q = |s: &str| format!("\"{s}\"");
    let list = |v: &[String]| v.iter().map(|s| q(s)).collect::<Vec<_>>().join(", ");
    // One allowing rule: its id, messages, flow and keys under colro/<run>/.
    let rule = |id: &str, messages: &[&str], flow: &str, keys: &[String]| {
        let messages: Vec<String> = messages.iter().map(|m| m.to_string()).collect();
        let keys: Vec<String> = keys.iter().map(|k| format!("colro/{run}/{k}")).collect();
        format!(
            "{{id: {}, messages: [{}], flows: [{}], permission: \"allow\", key_exprs: [{}]}}",
            q(id),
            list(&messages),
            q(flow),
            list(&keys)
        )
    };
    let keys = |v: &[&str]| v.iter().map(|k| k.to_string()).collect::<Vec<_>>();
    let mut rules = vec![
        rule(
            "swarm_out",
            &["declare_subscriber", "query", "reply", "declare_queryable"],
            "egress",
            &keys(&["**"]),
        ),
        rule("swarm_asks", &["query"], "ingress", &keys(&["beacon-of/*"])),
        rule(
            "pub_target_sim",
            &["put"],
            "ingress",
            &[format!("sense/*/{TARGET_SIM_NAME}")],
        ),
        rule(
            "sub_target_sim",
            &["declare_subscriber"],
            "ingress",
            &keys(&["done/*"]),
        ),
        rule("to_target_sim", &["put"], "egress", &keys(&["done/*"])),
    ];
    let mut policies = vec![
        format!(
            "{{rules: [\"swarm_out\", \"swarm_asks\"], subjects: [{}]}}",
            list(&names)
        ),
        format!(
            "{{rules: [\"pub_target_sim\", \"sub_target_sim\", \"to_target_sim\"], \
             subjects: [\"{TARGET_SIM_NAME}\"]}}"
        ),
    ];
    for j in 0..n {
        // What agent j reads: its inboxes and every beacon.
        let reads = [
            format!("sense/{j}/*"),
            "beacon/*".to_string(),
            "beacon/*/*/*".to_string(),
            format!("share/{j}/*"),
        ];
        let own = |what: &str| format!("{what}_agent_{j}");
        rules.extend([
            rule(
                &own("pub"),
                &["put"],
                "ingress",
                &[
                    format!("beacon/{j}"),
                    format!("beacon/*/*/{j}"),
                    format!("share/*/{j}"),
                    format!("done/{j}"),
                ],
            ),
            rule(
                &own("reply"),
                &["reply"],
                "ingress",
                &[format!("beacon-of/{j}")],
            ),
            rule(&own("sub"), &["declare_subscriber"], "ingress", &reads),
            rule(
                &own("answer"),
                &["declare_queryable"],
                "ingress",
                &[format!("beacon-of/{j}")],
            ),
            rule(&own("to"), &["put"], "egress", &reads),
        ]);
        let ids: Vec<String> = ["pub", "reply", "sub", "answer", "to"].map(own).to_vec();
        policies.push(format!(
            "{{rules: [{}], subjects: [{}]}}",
            list(&ids),
            q(&agent_name(j))
        ));
    }
    let subjects: Vec<String> = names
        .iter()
        .map(|s| format!("{{id: {}, cert_common_names: [{}]}}", q(s), q(s)))
        .collect();
    format!(
        "{{enabled: true, default_permission: \"deny\", rules: [{}], subjects: [{}], policies: [{}]}}",
        rules.join(", "),
        subjects.join(", "),
        policies.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::super::open_session;
    use super::*;

    /// A peer's configuration without TLS, a put waiting at most 500 ms.
    fn plain() -> zenoh::Config {
        config(
            "peer",
            &[],
            &[],
            None,
            std::time::Duration::from_millis(500),
        )
        .unwrap()
    }

    /// zenoh itself accepts the access control we build: the config's
    /// fields, and at open every list present, the ids unique, every
    /// policy's rules and subjects defined. A path with a quote stays one
    /// string.
    #[test]
    fn the_access_control_is_one_zenoh_accepts() {
        for rules in [acl("r-1", 3), router_acl("r-1")] {
            let mut c = plain();
            c.insert_json5("access_control", &rules).unwrap();
            drop(open_session(c).unwrap());
        }
        // ... and checks it: a policy naming a subject that is not there
        // makes the open fail.
        let broken =
            acl("r-1", 3).replacen("subjects: [\"agent-0\"]", "subjects: [\"agent-9\"]", 1);
        assert_ne!(broken, acl("r-1", 3));
        let mut c = plain();
        c.insert_json5("access_control", &broken).unwrap();
        assert!(open_session(c).is_err());
        let text = acl("r-1", 3);
        for j in 0..3 {
            for k in ["share/*", "beacon/*/*", "beacon-of"] {
                assert!(
                    text.contains(&format!("\"colro/r-1/{k}/{j}\"")),
                    "{k}/{j}: {text}"
                );
            }
        }
        assert_eq!(json_str("a\"b\\c"), r#""a\"b\\c""#);
        // A put waits for a full queue as long as it is told, in µs, and a
        // TCP link buffers 32 KiB for a neighbour.
        let c = plain();
        let get = |k: &str| c.get_json(k).unwrap();
        assert_eq!(
            get("transport/link/tx/queue/congestion_control/block/wait_before_close"),
            "500000"
        );
        assert_eq!(get("transport/link/tcp/so_sndbuf"), "32768");
    }
}

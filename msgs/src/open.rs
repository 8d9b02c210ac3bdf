//! Opening a launch file's transport: the checks before anything starts
//! (the build carries it, the certificates are the processes') and the
//! factory of each process's endpoints.

use colro_core::config::ConfigError;
use colro_core::config::Transport;
use colro_core::settings::Settings;
use colro_core::step::cells::BeaconGrid;

use crate::bus::{AgentOpened, BusError, SimBus, tracks};

/// Whether this build carries the zenoh transport (msgs' `zenoh` feature).
pub const ZENOH_BUILT: bool = cfg!(feature = "zenoh");

/// Refuse, before anything starts, a launch file whose `transport` and
/// `[zenoh]` are not valid (at the place `text`, the file, or `overrides`
/// set them) or whose transport this build does not carry; `file` names it
/// in the error (exit 2). Only what opens a transport asks: reading a
/// finished zenoh run needs no zenoh.
pub fn check_built(
    file: &str,
    text: &str,
    overrides: &[String],
    settings: &Settings,
) -> Result<(), ConfigError> {
    crate::transport::of(file, settings)
        .map_err(|e| colro_core::settings::place(e, text, overrides))?;
    check_carried(file, settings, ZENOH_BUILT)
}

/// [`check_built`] for a build that carries zenoh or not (`zenoh`), so
/// that both answers are tested in either build.
fn check_carried(file: &str, settings: &Settings, zenoh: bool) -> Result<(), ConfigError> {
    if settings.launch.transport == Transport::Zenoh && !zenoh {
        return Err(ConfigError::Invalid {
            file: file.into(),
            key: "transport".into(),
            reason: "this build has no zenoh transport: install one with it, `cargo install \
                     --path orchestrator --locked --features zenoh` (or build with `--features \
                     zenoh`)"
                .into(),
            at: None,
        });
    }
    Ok(())
}

/// Refuse, before anything starts, a `[zenoh.tls]` that the processes
/// `names` (`target-sim`, `agent-<i>`) could not use: a file that cannot be
/// read, a certificate made for another process. `file` names the launch
/// file in the error (exit 2).
pub fn check_identities(
    file: &str,
    settings: &Settings,
    names: impl IntoIterator<Item = String>,
) -> Result<(), ConfigError> {
    #[cfg(feature = "zenoh")]
    if let Some(tls) = crate::transport::of(file, settings)?
        .zenoh
        .and_then(|z| z.tls)
        .as_ref()
    {
        for name in names {
            match crate::zenoh_bus::identity_files(tls, &name) {
                Ok(_) => {}
                Err(BusError::TlsFile {
                    key,
                    what,
                    path,
                    detail,
                }) => {
                    return Err(ConfigError::Invalid {
                        file: file.into(),
                        key: format!("zenoh.tls.{key}"),
                        reason: format!("{name}'s {what} `{path}`: {detail}"),
                        at: None,
                    });
                }
                Err(e) => {
                    return Err(ConfigError::Invalid {
                        file: file.into(),
                        key: "zenoh.tls".into(),
                        reason: format!("{name}: {}", crate::with_causes(&e)),
                        at: None,
                    });
                }
            }
        }
    }
    #[cfg(not(feature = "zenoh"))]
    let _ = (file, settings, names.into_iter());
    Ok(())
}

/// Open agent `id`'s endpoints on the launch file's transport. `rejoin`:
/// a restarted agent (on iceoryx2 it first frees what its dead node left).
pub fn open_agent(
    settings: &Settings,
    run: &str,
    id: usize,
    rejoin: bool,
) -> Result<AgentOpened, BusError> {
    match settings.launch.transport {
        Transport::Iceoryx2 => crate::ipc_bus::IpcAgent::open(
            settings.n(),
            run,
            id,
            rejoin,
            BeaconGrid::of(settings).is_some(),
            tracks(settings),
        ),
        Transport::Zenoh => open_zenoh_agent(settings, run, id),
    }
}

/// Open target-sim's endpoints, creating every service of the run where
/// the transport has services to create.
pub fn open_sim(settings: &Settings, run: &str) -> Result<Box<dyn SimBus>, BusError> {
    match settings.launch.transport {
        Transport::Iceoryx2 => Ok(Box::new(crate::ipc_bus::IpcSim::open(
            settings.n(),
            run,
            BeaconGrid::of(settings).is_some(),
            tracks(settings),
        )?)),
        Transport::Zenoh => open_zenoh_sim(settings, run),
    }
}

#[cfg(feature = "zenoh")]
fn open_zenoh_agent(settings: &Settings, run: &str, id: usize) -> Result<AgentOpened, BusError> {
    Ok(AgentOpened {
        bus: Box::new(crate::zenoh_bus::ZenohAgent::open(settings, run, id)?),
        cleaned: None,
    })
}

#[cfg(feature = "zenoh")]
fn open_zenoh_sim(settings: &Settings, run: &str) -> Result<Box<dyn SimBus>, BusError> {
    Ok(Box::new(crate::zenoh_bus::ZenohSim::open(settings, run)?))
}

// `check_built` refuses zenoh in a build without it before anything
// starts; this is the same refusal for a caller that skipped it.
#[cfg(not(feature = "zenoh"))]
fn open_zenoh_agent(_: &Settings, _: &str, _: usize) -> Result<AgentOpened, BusError> {
    Err(BusError::NoZenoh)
}

#[cfg(not(feature = "zenoh"))]
fn open_zenoh_sim(_: &Settings, _: &str) -> Result<Box<dyn SimBus>, BusError> {
    Err(BusError::NoZenoh)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(sets: &[&str]) -> Settings {
        let text = include_str!("../../launch/single-3uav.toml");
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        colro_core::settings::parse("single-3uav.toml", text, &sets).unwrap()
    }

    #[test]
    fn iceoryx2_is_in_every_build() {
        for built in [false, true] {
            assert!(check_carried("f", &settings(&[]), built).is_ok());
        }
        assert!(check_built("f", "", &[], &settings(&[])).is_ok());
    }

    /// Zenoh settings parse in every build; only a build that carries the
    /// transport lets them through, and a build without it says how to
    /// get one, naming the file and the key.
    #[test]
    fn zenoh_needs_the_feature() {
        let s = settings(&[
            "transport=\"zenoh\"",
            "zenoh.mode=\"client\"",
            "zenoh.target-sim=\"tcp/127.0.0.1:7447\"",
        ]);
        assert!(check_carried("single-3uav.toml", &s, true).is_ok());
        match check_carried("single-3uav.toml", &s, false) {
            Err(ConfigError::Invalid {
                file, key, reason, ..
            }) => {
                assert_eq!(
                    (file.as_str(), key.as_str()),
                    ("single-3uav.toml", "transport")
                );
                assert!(reason.contains("--features zenoh"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(check_built("f", "", &[], &s).is_ok(), ZENOH_BUILT);
    }

    /// A `[zenoh]` value out of its form is refused before anything
    /// starts, at the line and column of the value the file sets.
    #[test]
    fn a_bad_endpoint_is_refused_at_its_place() {
        let base = include_str!("../../launch/single-3uav.toml");
        let text = format!(
            "transport = \"zenoh\"\n{base}\n[zenoh]\nmode = \"client\"\ntarget-sim = \"tcp/nowhere\"\n"
        );
        let s = colro_core::settings::parse("f.toml", &text, &[]).unwrap();
        let line = 1 + text
            .lines()
            .position(|l| l.starts_with("target-sim"))
            .unwrap();
        match check_built("f.toml", &text, &[], &s) {
            // The value starts after `target-sim = `: column 14.
            Err(ConfigError::Invalid { key, at, .. }) => {
                assert_eq!(key, "zenoh.target-sim");
                assert_eq!(at, Some(colro_core::config::Place { line, column: 14 }));
            }
            other => panic!("{other:?}"),
        }
    }
}

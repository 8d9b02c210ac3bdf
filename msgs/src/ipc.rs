//! iceoryx2's side of the contract: the run's services under its id, each
//! opened by one function with limits sized for the swarm — so every
//! process of a run agrees on them (iceoryx2 fixes a service's limits
//! when it is first created) — and who published a sample.

use core::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::bus::{BusError, check_run_id, ipc_error};
use crate::{BeaconMsg, DoneMsg, SenseMsg, ShareMsg, TrackShareMsg};

/// Ports (and nodes) beyond the swarm's own on every service: room for a
/// monitor or the fault tests' rogue processes, so that none of them ever
/// takes a legitimate slot.
pub const SPARE_PORTS: usize = 4;

/// Samples a subscriber keeps per publisher connection. A step delivers one
/// message per connection; the rest absorbs early messages of the next step
/// and VM stalls (DEVELOPERS.md measured tens of ms), with the oldest
/// overwritten only after 16 unread messages from one sender.
pub const SUBSCRIBER_BUFFER: usize = 16;

/// The node name of agent `i`: a message claiming to come from agent i must
/// be published by the node of this name.
pub fn agent_node_name(i: usize) -> String {
    format!("agent-{i}")
}

/// Maps the iceoryx2 node that published a sample to the agent id it
/// belongs to, by the node's name (`agent-<i>`), so that a message whose
/// claimed sender is not its publisher is rejected as spoofed. A restarted
/// agent has a new node of the same name and is recognized again. This stops
/// injection by any process that is not an agent node; a hostile process on
/// the same host that names its node `agent-<i>` is beyond what shared memory
/// can tell apart (that would need signed messages).
pub struct Identities {
    config: Config,
    known: std::collections::HashMap<u128, String>,
}

/// The node name of target-sim.
pub const TARGET_SIM_NODE: &str = "target-sim";

impl Identities {
    pub fn new(node: &Node<ipc::Service>) -> Self {
        Identities {
            config: node.config().clone(),
            known: std::collections::HashMap::new(),
        }
    }

    /// The name of the live node `node_id`, if it has one.
    pub fn name_of(&mut self, node_id: u128) -> Option<&str> {
        if !self.known.contains_key(&node_id) {
            // One listing learns every live node, not just this one: the
            // first beacons of a swarm come from n − 1 new nodes at once,
            // and a listing per node (each reading every node's files) took
            // 64 agents tens of seconds in the connect phase.
            let known = &mut self.known;
            let _ = Node::<ipc::Service>::list(&self.config, |state| {
                if let NodeState::Alive(view) = &state
                    && let Some(d) = view.details().as_ref()
                {
                    known
                        .entry(view.id().value())
                        .or_insert_with(|| d.name().as_str().to_string());
                }
                CallbackProgression::Continue
            });
            // Only what was found is cached: a node seen before it
            // registered its details is looked up again next time.
        }
        self.known.get(&node_id).map(String::as_str)
    }

    /// The agent id of the node `node_id`, or None if it is no agent's.
    pub fn agent_of(&mut self, node_id: u128) -> Option<u32> {
        self.name_of(node_id)?.strip_prefix("agent-")?.parse().ok()
    }

    /// Whether `node_id` is the run's target-sim.
    pub fn is_target_sim(&mut self, node_id: u128) -> bool {
        self.name_of(node_id) == Some(TARGET_SIM_NODE)
    }
}

/// The node id of a received sample's publisher.
pub fn publisher_node<T: core::fmt::Debug + ZeroCopySend>(
    sample: &iceoryx2::sample::Sample<ipc::Service, T, ()>,
) -> u128 {
    sample.header().node_id().value()
}

/// The iceoryx2 file prefix of a run: every shared-memory file of the run
/// starts with it, which isolates runs and lets `colro clean` find them.
pub fn prefix(run: &str) -> String {
    format!("colro_{run}_")
}

fn run_config(run: &str) -> Result<Config, BusError> {
    check_run_id(run)?;
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(prefix(run).as_bytes()).map_err(ipc_error("iceoryx2 prefix"))?;
    // No dead-node scans on every open, node creation and node drop: a scan
    // checks the liveness of every node attached to the service, so n
    // agents opening n inboxes cost O(n³) checks (64 agents: most of a
    // 17 s start-up). A run's ids are fresh, so only a restarted agent can
    // meet a dead node of its run, and it cleans up once
    // ([`cleanup_dead_nodes`]); `colro clean` removes what a killed run left.
    config.global.service.cleanup_dead_nodes_on_open = false;
    config.global.node.cleanup_dead_nodes_on_creation = false;
    config.global.node.cleanup_dead_nodes_on_destruction = false;
    if let Some(root) = root() {
        config
            .global
            .set_root_path(&Path::new(root.as_bytes()).map_err(ipc_error("iceoryx2 root path"))?);
    }
    Ok(config)
}

/// Where iceoryx2 keeps the files that are not shared memory (a node's
/// details and a tag file per port, the services' static configs): on
/// Linux in tmpfs beside the segments, not iceoryx2's default /tmp/iceoryx2,
/// which is on disk on many machines (ext4 here). At n = 64 a run creates
/// ~4,200 port tags at start-up; on ext4 the inode allocator was most of
/// the start-up's system time (docs/scaling.md). One directory per user:
/// iceoryx2 makes it readable by its owner's group only, so a directory
/// shared by users would lock out all but the first.
pub fn root() -> Option<String> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: getuid has no preconditions and cannot fail.
        let uid = unsafe { libc::getuid() };
        Some(format!("/dev/shm/colro-iceoryx2-{uid}/"))
    }
    #[cfg(not(target_os = "linux"))]
    {
        None
    }
}

/// How many of run `run`'s iceoryx2 nodes are alive, and how many are dead
/// (their process is gone; iceoryx2's own liveness check).
pub fn nodes_of(run: &str) -> Result<(usize, usize), BusError> {
    let config = run_config(run)?;
    let (mut alive, mut dead) = (0, 0);
    Node::<ipc::Service>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => alive += 1,
            NodeState::Dead(_) => dead += 1,
            // Inaccessible or undefined: counted as alive, so that nothing
            // of a run we cannot see into is ever removed.
            _ => alive += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(ipc_error("listing iceoryx2 nodes"))?;
    Ok((alive, dead))
}

/// Remove what the run's dead nodes left (ports, connections): for a
/// restarted agent, whose old node died with its ports still registered.
/// Returns how many dead nodes were cleaned up.
pub fn cleanup_dead_nodes(node: &Node<ipc::Service>) -> u64 {
    node.try_cleanup_dead_nodes().cleanups
}

/// The node of one process of run `run` (its own iceoryx2 prefix).
pub fn node(run: &str, name: &str) -> Result<Node<ipc::Service>, BusError> {
    let config = run_config(run)?;
    let node_name = NodeName::new(name).map_err(ipc_error("node name"))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&config)
        // Our processes handle SIGINT/SIGTERM themselves (they end the run).
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(ipc_error("iceoryx2 node"))
}

fn name(run: &str, suffix: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(&format!("colro/{run}/{suffix}"))
        .map_err(ipc_error(format!("service name {suffix}")))
}

/// Nodes that may attach to any one service: the swarm, target-sim, a
/// restarted agent's new node beside its dead one, and the spares.
fn max_nodes(n: usize) -> usize {
    n + 2 + SPARE_PORTS
}

pub(crate) type Pubsub<T> = publish_subscribe::PortFactory<ipc::Service, T, ()>;
type Event = event::PortFactory<ipc::Service>;

fn pubsub<T: core::fmt::Debug + ZeroCopySend>(
    node: &Node<ipc::Service>,
    run: &str,
    suffix: &str,
    n: usize,
    publishers: usize,
    subscribers: usize,
) -> Result<Pubsub<T>, BusError> {
    node.service_builder(&name(run, suffix)?)
        .publish_subscribe::<T>()
        .max_publishers(publishers + SPARE_PORTS)
        .max_subscribers(subscribers + SPARE_PORTS)
        .max_nodes(max_nodes(n))
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(ipc_error(format!("service {suffix}")))
}

/// `sense/i`: target-sim → agent i.
pub fn sense_service(
    node: &Node<ipc::Service>,
    run: &str,
    n: usize,
    i: usize,
) -> Result<Pubsub<SenseMsg>, BusError> {
    pubsub(node, run, &format!("sense/{i}"), n, 1, 1)
}

/// `beacon`: every agent → every agent.
pub fn beacon_service(
    node: &Node<ipc::Service>,
    run: &str,
    n: usize,
) -> Result<Pubsub<BeaconMsg>, BusError> {
    pubsub(node, run, "beacon", n, n, n)
}

/// `beacon/x/y`: the beacons sent from cell (x, y), read by the agents
/// near it (`uav.r-beacon`; `colro_core::step::cells`). Created by the
/// first agent to reach the cell, with the limits of the one beacon
/// service.
pub fn beacon_cell_service(
    node: &Node<ipc::Service>,
    run: &str,
    n: usize,
    cell: colro_core::step::cells::Cell,
) -> Result<Pubsub<BeaconMsg>, BusError> {
    pubsub(
        node,
        run,
        &format!("beacon/{}/{}", cell[0], cell[1]),
        n,
        n,
        n,
    )
}

/// `share/i`: agent i's measurement inbox.
pub fn share_service(
    node: &Node<ipc::Service>,
    run: &str,
    n: usize,
    i: usize,
) -> Result<Pubsub<ShareMsg>, BusError> {
    pubsub(node, run, &format!("share/{i}"), n, n, 1)
}

/// `tshare/i`: agent i's inbox with track fusion ([`TrackShareMsg`]).
pub fn track_share_service(
    node: &Node<ipc::Service>,
    run: &str,
    n: usize,
    i: usize,
) -> Result<Pubsub<TrackShareMsg>, BusError> {
    pubsub(node, run, &format!("tshare/{i}"), n, n, 1)
}

/// `done`: agents → target-sim.
pub fn done_service(
    node: &Node<ipc::Service>,
    run: &str,
    n: usize,
) -> Result<Pubsub<DoneMsg>, BusError> {
    pubsub(node, run, "done", n, n, 1)
}

/// Who a wake service belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wake {
    Agent(usize),
    Sim,
}

/// `wake/i` or `wake/sim`: the one event a process blocks on.
pub fn wake_service(
    node: &Node<ipc::Service>,
    run: &str,
    n: usize,
    who: Wake,
) -> Result<Event, BusError> {
    let suffix = match who {
        Wake::Agent(i) => format!("wake/{i}"),
        Wake::Sim => "wake/sim".to_string(),
    };
    node.service_builder(&name(run, &suffix)?)
        .event()
        .max_notifiers(max_nodes(n))
        .max_listeners(1 + SPARE_PORTS)
        .max_nodes(max_nodes(n))
        .open_or_create()
        .map_err(ipc_error(format!("service {suffix}")))
}

/// Block until the listener is notified or `timeout` passes; returns whether
/// anything arrived (notifications are coalesced: drain every subscriber
/// after a wake-up). A signal that interrupts the wait (SIGCONT after a
/// freeze, say) counts as a spurious wake-up: the caller re-checks and waits
/// again until its own deadline.
pub fn wait(
    listener: &iceoryx2::port::listener::Listener<ipc::Service>,
    timeout: Duration,
) -> Result<bool, BusError> {
    let mut any = false;
    match listener.timed_wait(|_| any = true, timeout) {
        Ok(_) => Ok(any),
        Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(false),
        Err(e) => Err(ipc_error("waiting on the wake event")(e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The typed cause is kept: an iceoryx2 error is the source of the
    /// operation's, and the text names both.
    #[test]
    fn a_bus_error_keeps_its_cause() {
        let e = FileName::new(b"a/b")
            .map_err(ipc_error("iceoryx2 prefix"))
            .unwrap_err();
        let source = std::error::Error::source(&e).expect("a source");
        assert_eq!(e.to_string(), "iceoryx2 prefix");
        assert_eq!(
            crate::bus::with_causes(&e),
            format!("iceoryx2 prefix: {source}"),
            "{e:?}"
        );
    }
}

//! The iceoryx2 backend of the transport seam ([`crate::bus`]): shared
//! memory on one host, the services of docs/protocol.md ("Services of run
//! R"). The publisher of a sample is authenticated by its iceoryx2 node's
//! name ([`Identities`]); every process blocks on its one listener.

use core::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use crate::bus::{AgentBus, AgentOpened, DoneIn, Received, SimBus};
use crate::{
    BeaconMsg, BusError, DoneMsg, Identities, SenseMsg, ShareMsg, Wake, ipc_error as ipc,
    publisher_node,
};

type Pub<T> = Publisher<ipc::Service, T, ()>;
type Sub<T> = Subscriber<ipc::Service, T, ()>;

/// What an agent holds to reach one peer's inbox.
struct Link {
    publisher: Pub<ShareMsg>,
    /// Opened at the first share or for a link we request (`open_wake`).
    wake: Option<Notifier<ipc::Service>>,
}

/// Agent i's ports: its three subscribers and who published to them, its
/// beacon and done publishers, target-sim's notifier, its listener, and
/// the inboxes of the peers it may link with.
pub struct IpcAgent {
    node: Node<ipc::Service>,
    run: String,
    n: usize,
    sense: Sub<SenseMsg>,
    beacon: Sub<BeaconMsg>,
    inbox: Sub<ShareMsg>,
    ids: Identities,
    beacon_pub: Pub<BeaconMsg>,
    done_pub: Pub<DoneMsg>,
    wake_sim: Notifier<ipc::Service>,
    listener: Listener<ipc::Service>,
    links: Vec<Option<Link>>,
}

impl IpcAgent {
    /// Open agent `id`'s 7 ports (docs/protocol.md, "Start-up": 3.). A
    /// restarted agent first removes what its dead node left.
    pub fn open(n: usize, run: &str, id: usize, rejoin: bool) -> Result<AgentOpened, BusError> {
        let node = crate::node(run, &crate::agent_node_name(id))?;
        // Our old node died with its ports still registered: free them
        // before opening ours (docs/reliability.md).
        let cleaned = rejoin.then(|| crate::cleanup_dead_nodes(&node));
        let beacon_svc = crate::beacon_service(&node, run, n)?;
        let sense = crate::sense_service(&node, run, n, id)?
            .subscriber_builder()
            .create()
            .map_err(ipc("sense subscriber"))?;
        let beacon = beacon_svc
            .subscriber_builder()
            .create()
            .map_err(ipc("beacon subscriber"))?;
        let inbox = crate::share_service(&node, run, n, id)?
            .subscriber_builder()
            .create()
            .map_err(ipc("inbox"))?;
        let ids = Identities::new(&node);
        let beacon_pub = beacon_svc
            .publisher_builder()
            .create()
            .map_err(ipc("beacon publisher"))?;
        let done_pub = crate::done_service(&node, run, n)?
            .publisher_builder()
            .create()
            .map_err(ipc("done publisher"))?;
        let wake_sim = crate::wake_service(&node, run, n, Wake::Sim)?
            .notifier_builder()
            .create()
            .map_err(ipc("sim notifier"))?;
        let listener = crate::wake_service(&node, run, n, Wake::Agent(id))?
            .listener_builder()
            .create()
            .map_err(ipc("listener"))?;
        let bus = IpcAgent {
            run: run.to_string(),
            n,
            sense,
            beacon,
            inbox,
            ids,
            beacon_pub,
            done_pub,
            wake_sim,
            listener,
            links: (0..n).map(|_| None).collect(),
            node,
        };
        Ok(AgentOpened {
            bus: Box::new(bus),
            cleaned,
        })
    }

    /// A publisher on peer j's inbox, connected to its subscriber now, not
    /// on the first send.
    fn open_link(&self, j: usize) -> Result<Link, BusError> {
        let publisher = crate::share_service(&self.node, &self.run, self.n, j)?
            .publisher_builder()
            .create()
            .map_err(ipc("share publisher"))?;
        publisher
            .update_connections()
            .map_err(ipc("share publisher connections"))?;
        Ok(Link {
            publisher,
            wake: None,
        })
    }

    fn notifier(&self, j: usize) -> Result<Notifier<ipc::Service>, BusError> {
        crate::wake_service(&self.node, &self.run, self.n, Wake::Agent(j))?
            .notifier_builder()
            .create()
            .map_err(ipc("peer notifier"))
    }
}

impl AgentBus for IpcAgent {
    fn send_done(&mut self, msg: &DoneMsg) -> Result<(), BusError> {
        self.done_pub.send_copy(*msg).map_err(ipc("done"))?;
        self.wake_sim.notify().map_err(ipc("waking target-sim"))?;
        Ok(())
    }

    fn send_beacon(&mut self, msg: &BeaconMsg) -> Result<(), BusError> {
        self.beacon_pub.send_copy(*msg).map_err(ipc("beacon"))?;
        Ok(())
    }

    /// A publisher is opened at least a step before its first share
    /// (docs/protocol.md, "Neighbourhoods"): a share sent in the step its
    /// publisher was opened was lost in debug builds (16 agents, 4 of 4
    /// runs; 0 of 3 opened a step ahead), below anything colro can see.
    fn open_inbox(&mut self, j: usize) -> Result<(), BusError> {
        if self.links[j].is_none() {
            self.links[j] = Some(self.open_link(j)?);
        }
        Ok(())
    }

    /// A notifier of a peer's wake service (a share is the only message
    /// that wakes a peer). Opened for a link we request, a step ahead, or
    /// at the first share on a link a peer requested: it is half of what a
    /// link costs to open, and a pair that never links never pays it.
    /// Unlike a publisher it may be opened in the step it is first used (a
    /// share whose wake-up were lost would still be drained at the wait's
    /// end).
    fn open_wake(&mut self, j: usize) -> Result<(), BusError> {
        if self.links[j].as_ref().is_some_and(|l| l.wake.is_none()) {
            let wake = self.notifier(j)?;
            self.links[j].as_mut().expect("open").wake = Some(wake);
        }
        Ok(())
    }

    fn send_share(&mut self, j: usize, msg: &ShareMsg) -> Result<(), BusError> {
        self.open_inbox(j)?;
        let link = self.links[j].as_mut().expect("opened");
        link.publisher.send_copy(*msg).map_err(ipc("share"))?;
        self.open_wake(j)?;
        let link = self.links[j].as_ref().expect("opened");
        link.wake
            .as_ref()
            .expect("opened")
            .notify()
            .map_err(ipc("waking a peer"))?;
        Ok(())
    }

    /// Nothing to wait for: inbox publishers connect when opened, the
    /// beacon publisher on its first send.
    fn connect(&mut self, _up: u64, _timeout: Duration) -> Result<bool, BusError> {
        Ok(true)
    }

    fn drain(&mut self, sink: &mut dyn FnMut(Received)) -> Result<(), BusError> {
        while let Some(s) = self.sense.receive().map_err(ipc("sense"))? {
            let from_target_sim = self.ids.is_target_sim(publisher_node(&s));
            sink(Received::Sense {
                from_target_sim,
                msg: Ok(*s),
            });
        }
        while let Some(b) = self.beacon.receive().map_err(ipc("beacon"))? {
            let publisher = self.ids.agent_of(publisher_node(&b));
            sink(Received::Beacon {
                publisher,
                msg: Ok(*b),
            });
        }
        while let Some(s) = self.inbox.receive().map_err(ipc("inbox"))? {
            let publisher = self.ids.agent_of(publisher_node(&s));
            sink(Received::Share {
                publisher,
                msg: Ok(*s),
            });
        }
        Ok(())
    }

    fn wait(&mut self, timeout: Duration) -> Result<bool, BusError> {
        crate::wait(&self.listener, timeout)
    }
}

/// target-sim's ports. Creating them creates every service of the run, with
/// the swarm's limits, before any agent opens one; the beacon and inbox
/// services are held (unused) so that they live as long as the run.
pub struct IpcSim {
    sense_pubs: Vec<Pub<SenseMsg>>,
    wakes: Vec<Notifier<ipc::Service>>,
    done_sub: Sub<DoneMsg>,
    listener: Listener<ipc::Service>,
    ids: Identities,
    _services: (
        crate::Pubsub<BeaconMsg>,
        Vec<crate::Pubsub<ShareMsg>>,
        Node<ipc::Service>,
    ),
}

impl IpcSim {
    pub fn open(n: usize, run: &str) -> Result<Self, BusError> {
        let node = crate::node(run, crate::TARGET_SIM_NODE)?;
        let beacon = crate::beacon_service(&node, run, n)?;
        let mut sense_pubs = Vec::with_capacity(n);
        let mut wakes = Vec::with_capacity(n);
        let mut inboxes = Vec::with_capacity(n);
        for i in 0..n {
            sense_pubs.push(
                crate::sense_service(&node, run, n, i)?
                    .publisher_builder()
                    .create()
                    .map_err(ipc("sense publisher"))?,
            );
            wakes.push(
                crate::wake_service(&node, run, n, Wake::Agent(i))?
                    .notifier_builder()
                    .create()
                    .map_err(ipc("notifier"))?,
            );
            inboxes.push(crate::share_service(&node, run, n, i)?);
        }
        let done_sub = crate::done_service(&node, run, n)?
            .subscriber_builder()
            .create()
            .map_err(ipc("done subscriber"))?;
        let listener = crate::wake_service(&node, run, n, Wake::Sim)?
            .listener_builder()
            .create()
            .map_err(ipc("listener"))?;
        let ids = Identities::new(&node);
        Ok(IpcSim {
            sense_pubs,
            wakes,
            done_sub,
            listener,
            ids,
            _services: (beacon, inboxes, node),
        })
    }
}

impl SimBus for IpcSim {
    fn send_sense(&mut self, i: usize, msg: &SenseMsg) -> Result<(), BusError> {
        self.sense_pubs[i].send_copy(*msg).map_err(ipc("sense"))?;
        self.wakes[i].notify().map_err(ipc("waking an agent"))?;
        Ok(())
    }

    fn connect(&mut self, _up: u64, _timeout: Duration) -> Result<bool, BusError> {
        Ok(true)
    }

    fn drain(&mut self, sink: &mut dyn FnMut(DoneIn)) -> Result<(), BusError> {
        while let Some(d) = self.done_sub.receive().map_err(ipc("done"))? {
            let publisher = self.ids.agent_of(publisher_node(&d));
            sink(DoneIn {
                publisher,
                msg: Ok(*d),
            });
        }
        Ok(())
    }

    fn wait(&mut self, timeout: Duration) -> Result<bool, BusError> {
        crate::wait(&self.listener, timeout)
    }
}

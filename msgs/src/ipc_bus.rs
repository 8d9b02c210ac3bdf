//! The iceoryx2 backend of the transport seam ([`crate::bus`]): shared
//! memory on one host, the services of docs/protocol.md ("Services of run
//! R"). The publisher of a sample is authenticated by its iceoryx2 node's
//! name ([`Identities`]); every process blocks on its one listener.

use core::time::Duration;
use std::collections::BTreeMap;

use colro_core::AgentSet;
use colro_core::step::cells::Cell;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use colro_core::step::Share;

use crate::bus::{AgentBus, AgentOpened, DoneIn, Received, SimBus, ipc_error as ipc};
use crate::{
    BeaconMsg, BusError, DoneMsg, Identities, SenseMsg, ShareMsg, TrackShareMsg, Wake,
    publisher_node,
};

type Pub<T> = Publisher<ipc::Service, T, ()>;
type Sub<T> = Subscriber<ipc::Service, T, ()>;

/// A publisher on a peer's inbox, of the run's share payload.
enum SharePub {
    Fixes(Pub<ShareMsg>),
    Tracks(Pub<TrackShareMsg>),
}

/// An agent's own inbox.
enum ShareSub {
    Fixes(Sub<ShareMsg>),
    Tracks(Sub<TrackShareMsg>),
}

/// What an agent holds to reach one peer's inbox.
struct Link {
    publisher: SharePub,
    /// Opened at the first share or for a link we request (`open_wake`).
    wake: Option<Notifier<ipc::Service>>,
}

/// How an agent's beacons travel: one service every agent reads, or one
/// per cell (`uav.r-beacon`; `colro_core::step::cells`).
enum Beacons {
    Global {
        subscriber: Sub<BeaconMsg>,
        publisher: Pub<BeaconMsg>,
    },
    Cells {
        /// Every cell service this agent opened, kept while it runs: a
        /// service whose last holder drops it is removed, and removing
        /// one while a peer opens it is a race iceoryx2 may lose.
        services: BTreeMap<Cell, crate::Pubsub<BeaconMsg>>,
        subscribers: BTreeMap<Cell, Sub<BeaconMsg>>,
        publishers: BTreeMap<Cell, Pub<BeaconMsg>>,
    },
}

/// Agent i's ports: its subscribers and who published to them, its beacon
/// and done publishers, target-sim's notifier, its listener, and the
/// inboxes of the peers it may link with.
pub struct IpcAgent {
    node: Node<ipc::Service>,
    run: String,
    n: usize,
    sense: Sub<SenseMsg>,
    beacons: Beacons,
    inbox: ShareSub,
    /// Whether the shares carry tracks (`tshare/i`, [`TrackShareMsg`]).
    tracks: bool,
    ids: Identities,
    done_pub: Pub<DoneMsg>,
    wake_sim: Notifier<ipc::Service>,
    listener: Listener<ipc::Service>,
    links: Vec<Option<Link>>,
}

impl IpcAgent {
    /// Open agent `id`'s 7 ports (docs/protocol.md, "Start-up": 3.; with
    /// beacon `cells`, 5, and the cells' ports once the agent knows where
    /// it is). A restarted agent first removes what its dead node left.
    pub fn open(
        n: usize,
        run: &str,
        id: usize,
        rejoin: bool,
        cells: bool,
        tracks: bool,
    ) -> Result<AgentOpened, BusError> {
        let node = crate::node(run, &crate::agent_node_name(id))?;
        // Our old node died with its ports still registered: free them
        // before opening ours (docs/reliability.md).
        let cleaned = rejoin.then(|| crate::cleanup_dead_nodes(&node));
        let sense = crate::sense_service(&node, run, n, id)?
            .subscriber_builder()
            .create()
            .map_err(ipc("sense subscriber"))?;
        let beacons = if cells {
            Beacons::Cells {
                services: BTreeMap::new(),
                subscribers: BTreeMap::new(),
                publishers: BTreeMap::new(),
            }
        } else {
            let svc = crate::beacon_service(&node, run, n)?;
            Beacons::Global {
                subscriber: svc
                    .subscriber_builder()
                    .create()
                    .map_err(ipc("beacon subscriber"))?,
                publisher: svc
                    .publisher_builder()
                    .create()
                    .map_err(ipc("beacon publisher"))?,
            }
        };
        let inbox = if tracks {
            ShareSub::Tracks(
                crate::track_share_service(&node, run, n, id)?
                    .subscriber_builder()
                    .create()
                    .map_err(ipc("inbox"))?,
            )
        } else {
            ShareSub::Fixes(
                crate::share_service(&node, run, n, id)?
                    .subscriber_builder()
                    .create()
                    .map_err(ipc("inbox"))?,
            )
        };
        let ids = Identities::new(&node);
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
            beacons,
            inbox,
            tracks,
            ids,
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
        let publisher = if self.tracks {
            let p = crate::track_share_service(&self.node, &self.run, self.n, j)?
                .publisher_builder()
                .create()
                .map_err(ipc("share publisher"))?;
            p.update_connections()
                .map_err(ipc("share publisher connections"))?;
            SharePub::Tracks(p)
        } else {
            let p = crate::share_service(&self.node, &self.run, self.n, j)?
                .publisher_builder()
                .create()
                .map_err(ipc("share publisher"))?;
            p.update_connections()
                .map_err(ipc("share publisher connections"))?;
            SharePub::Fixes(p)
        };
        Ok(Link {
            publisher,
            wake: None,
        })
    }

    /// Open the subscribers of `listen` and the publishers of `speak` not
    /// open yet; with `close`, close the cells' ports not listed.
    fn open_cells(&mut self, listen: &[Cell], speak: &[Cell], close: bool) -> Result<(), BusError> {
        let Beacons::Cells {
            services,
            subscribers,
            publishers,
        } = &mut self.beacons
        else {
            return Ok(());
        };
        if close {
            subscribers.retain(|c, _| listen.contains(c));
            publishers.retain(|c, _| speak.contains(c));
        }
        use std::collections::btree_map::Entry;
        for &c in listen.iter().chain(speak) {
            if let Entry::Vacant(e) = services.entry(c) {
                e.insert(crate::beacon_cell_service(
                    &self.node, &self.run, self.n, c,
                )?);
            }
        }
        for &c in listen {
            if let Entry::Vacant(e) = subscribers.entry(c) {
                e.insert(
                    services[&c]
                        .subscriber_builder()
                        .create()
                        .map_err(ipc("beacon cell subscriber"))?,
                );
            }
        }
        for &c in speak {
            if let Entry::Vacant(e) = publishers.entry(c) {
                let publisher = services[&c]
                    .publisher_builder()
                    .create()
                    .map_err(ipc("beacon cell publisher"))?;
                publisher
                    .update_connections()
                    .map_err(ipc("beacon cell publisher connections"))?;
                e.insert(publisher);
            }
        }
        Ok(())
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

    fn send_beacon(&mut self, cell: Option<Cell>, msg: &BeaconMsg) -> Result<(), BusError> {
        match (&mut self.beacons, cell) {
            (Beacons::Global { publisher, .. }, _) => {
                publisher.send_copy(*msg).map_err(ipc("beacon"))?;
            }
            (Beacons::Cells { .. }, Some(c)) => {
                // Opened a step ahead by `beacon_cells`; opened now only
                // after a jump (a restarted or frozen agent), whose first
                // beacon may then be missed (docs/protocol.md).
                self.open_cells(&[], &[c], false)?;
                let Beacons::Cells { publishers, .. } = &mut self.beacons else {
                    unreachable!("cells")
                };
                publishers[&c].send_copy(*msg).map_err(ipc("beacon"))?;
            }
            (Beacons::Cells { .. }, None) => {
                return Err(BusError::NoCell);
            }
        }
        Ok(())
    }

    fn beacon_cells(&mut self, listen: &[Cell], speak: &[Cell]) -> Result<(), BusError> {
        self.open_cells(listen, speak, true)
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

    fn send_share(&mut self, j: usize, share: &Share) -> Result<(), BusError> {
        self.open_inbox(j)?;
        let link = self.links[j].as_mut().expect("opened");
        match &link.publisher {
            SharePub::Fixes(p) => p.send_copy(ShareMsg::from_share(share)),
            SharePub::Tracks(p) => p.send_copy(TrackShareMsg::from_share(share)),
        }
        .map_err(ipc("share"))?;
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
    fn connect(&mut self, _up: AgentSet, _timeout: Duration) -> Result<bool, BusError> {
        Ok(true)
    }

    fn drain(&mut self, beacons: bool, sink: &mut dyn FnMut(Received)) -> Result<(), BusError> {
        while let Some(s) = self.sense.receive().map_err(ipc("sense"))? {
            let from_target_sim = self.ids.is_target_sim(publisher_node(&s));
            sink(Received::Sense {
                from_target_sim,
                msg: Ok(*s),
            });
        }
        let subscribers: Vec<&Sub<BeaconMsg>> = match &self.beacons {
            _ if !beacons => Vec::new(),
            Beacons::Global { subscriber, .. } => vec![subscriber],
            Beacons::Cells { subscribers, .. } => subscribers.values().collect(),
        };
        for sub in subscribers {
            while let Some(b) = sub.receive().map_err(ipc("beacon"))? {
                let publisher = self.ids.agent_of(publisher_node(&b));
                sink(Received::Beacon {
                    publisher,
                    msg: Ok(*b),
                });
            }
        }
        match &self.inbox {
            ShareSub::Fixes(sub) => {
                while let Some(s) = sub.receive().map_err(ipc("inbox"))? {
                    let publisher = self.ids.agent_of(publisher_node(&s));
                    sink(Received::Share {
                        publisher,
                        msg: s.to_share(),
                    });
                }
            }
            ShareSub::Tracks(sub) => {
                while let Some(s) = sub.receive().map_err(ipc("inbox"))? {
                    let publisher = self.ids.agent_of(publisher_node(&s));
                    sink(Received::Share {
                        publisher,
                        msg: s.to_share(),
                    });
                }
            }
        }
        Ok(())
    }

    fn wait(&mut self, timeout: Duration) -> Result<bool, BusError> {
        crate::wait(&self.listener, timeout)
    }
}

/// The services target-sim holds so that they live as long as the run:
/// the beacon service, the inboxes (of the run's share payload), its node.
struct Held {
    _beacon: Option<crate::Pubsub<BeaconMsg>>,
    _inboxes: Vec<crate::Pubsub<ShareMsg>>,
    _track_inboxes: Vec<crate::Pubsub<TrackShareMsg>>,
    _node: Node<ipc::Service>,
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
    _services: Held,
}

impl IpcSim {
    /// With beacon `cells` the agents create the cells' services as they
    /// reach them (with the same limits), and there is no one beacon
    /// service.
    pub fn open(n: usize, run: &str, cells: bool, tracks: bool) -> Result<Self, BusError> {
        let node = crate::node(run, crate::TARGET_SIM_NODE)?;
        let beacon = if cells {
            None
        } else {
            Some(crate::beacon_service(&node, run, n)?)
        };
        let mut sense_pubs = Vec::with_capacity(n);
        let mut wakes = Vec::with_capacity(n);
        let (mut inboxes, mut track_inboxes) = (Vec::new(), Vec::new());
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
            if tracks {
                track_inboxes.push(crate::track_share_service(&node, run, n, i)?);
            } else {
                inboxes.push(crate::share_service(&node, run, n, i)?);
            }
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
            _services: Held {
                _beacon: beacon,
                _inboxes: inboxes,
                _track_inboxes: track_inboxes,
                _node: node,
            },
        })
    }
}

impl SimBus for IpcSim {
    fn send_sense(&mut self, i: usize, msg: &SenseMsg) -> Result<(), BusError> {
        self.sense_pubs[i].send_copy(*msg).map_err(ipc("sense"))?;
        self.wakes[i].notify().map_err(ipc("waking an agent"))?;
        Ok(())
    }

    fn connect(&mut self, _up: AgentSet, _timeout: Duration) -> Result<bool, BusError> {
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

//! Beacon cells over zenoh (`uav.r-beacon`; docs/protocol.md, "Beacons:
//! range and cells"): the cells' keys, subscribers and publishers, and the
//! query that brings a beacon the push did not.

use std::collections::btree_map::Entry;
use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use colro_core::step::cells::Cell;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::query::{ConsolidationMode, Queryable};
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use super::{Event, agent_id, key, publisher, sender, zerr};
use crate::bus::Received;
use crate::wire::Wire;
use crate::{BeaconMsg, BusError};

/// Where an agent's beacons go.
pub(super) enum BeaconPorts {
    /// `colro/R/beacon/<id>`, to every agent.
    Global(Publisher<'static>),
    Cells(CellPorts),
}

/// With beacon cells: the cells' subscribers and publishers, held as
/// `AgentBus::beacon_cells` says, and what answers a peer that missed a
/// beacon of ours.
pub(super) struct CellPorts {
    pub(super) listen: BTreeMap<Cell, Subscriber<()>>,
    pub(super) speak: BTreeMap<Cell, Publisher<'static>>,
    pub(super) recent: Recent,
    pub(super) _queryable: Queryable<()>,
    /// Beacons asked for, and the replies that came (logged at the end).
    pub(super) fetched: u64,
    pub(super) answered: Arc<AtomicU64>,
    /// The queries not yet over (their replies may still come).
    pub(super) pending: Pending,
}

/// The queries under way: each holds a [`PendingQuery`] in its callback,
/// which zenoh drops when the query is over (its final reply, or its
/// timeout), so the count falls to 0 once every reply has been handed on.
#[derive(Clone, Default)]
pub(super) struct Pending(Arc<(Mutex<u64>, Condvar)>);

/// One query under way, for as long as its callback lives.
struct PendingQuery(Pending);

impl Drop for PendingQuery {
    fn drop(&mut self) {
        let (n, done) = &*(self.0).0;
        let mut n = n.lock().unwrap_or_else(|e| e.into_inner());
        *n = n.saturating_sub(1);
        done.notify_all();
    }
}

impl Pending {
    fn start(&self) -> PendingQuery {
        *self.0.0.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        PendingQuery(self.clone())
    }

    /// Block until no query is under way, or `timeout` passes; whether none
    /// is.
    pub(super) fn wait_over(&self, timeout: Duration) -> bool {
        let (n, done) = &*self.0;
        let n = n.lock().unwrap_or_else(|e| e.into_inner());
        let (n, _) = done
            .wait_timeout_while(n, timeout, |n| *n > 0)
            .unwrap_or_else(|e| e.into_inner());
        *n == 0
    }
}

/// Our last few beacons, encoded, by step: those a peer may still ask for
/// (the one of the step under way and the next, and a margin).
#[derive(Clone, Default)]
pub(super) struct Recent(Arc<Mutex<VecDeque<Encoded>>>);

/// A beacon's step and bytes.
type Encoded = (u64, Vec<u8>);

impl Recent {
    pub(super) const KEEP: usize = 4;

    pub(super) fn push(&self, k: u64, bytes: Vec<u8>) {
        let mut q = self.0.lock().unwrap_or_else(|e| e.into_inner());
        q.retain(|(s, _)| *s != k);
        q.push_back((k, bytes));
        while q.len() > Self::KEEP {
            q.pop_front();
        }
    }

    pub(super) fn get(&self, k: u64) -> Option<Vec<u8>> {
        let q = self.0.lock().unwrap_or_else(|e| e.into_inner());
        q.iter().find(|(s, _)| *s == k).map(|(_, b)| b.clone())
    }
}

impl CellPorts {
    /// Our publisher in `cell`, declared now if it is not yet.
    pub(super) fn speaker(
        &mut self,
        session: &Session,
        run: &str,
        id: usize,
        cell: Cell,
    ) -> Result<&Publisher<'static>, BusError> {
        Ok(match self.speak.entry(cell) {
            Entry::Occupied(e) => e.into_mut(),
            Entry::Vacant(e) => e.insert(publisher(session, cell_key(run, cell, &id.to_string()))?),
        })
    }
}

/// A cell's key: `colro/R/beacon/<x>/<y>`, then the publisher or `*`.
pub(super) fn cell_key(run: &str, [x, y]: Cell, last: &str) -> String {
    key(run, &format!("beacon/{x}/{y}/{last}"))
}

/// Answer `beacon-of/<id>?k=<step>` from `recent`: the beacon of that step
/// if we still hold it, else no reply (the asker's peer timeout decides).
pub(super) fn declare_beacon_queryable(
    session: &Session,
    run: &str,
    id: usize,
    recent: Recent,
) -> Result<Queryable<()>, BusError> {
    let at = key(run, &format!("beacon-of/{id}"));
    let reply_key = at.clone();
    session
        .declare_queryable(at)
        .callback(move |q| {
            let k = q.parameters().get("k").and_then(|v| v.parse::<u64>().ok());
            if let Some(bytes) = k.and_then(|k| recent.get(k)) {
                // A reply that cannot be sent (the asker gone) changes
                // nothing here.
                let _ = q.reply(reply_key.clone(), bytes).wait();
            }
        })
        .wait()
        .map_err(zerr("zenoh queryable"))
}

/// Ask agent j for its beacon of step k; the reply (if any) comes into
/// `tx` as a beacon published by the reply key's last segment, counted in
/// `answered`.
pub(super) fn ask_beacon(
    session: &Session,
    run: &str,
    (j, k): (usize, u64),
    timeout: Duration,
    tx: Sender<Event<Received>>,
    (answered, pending): (Arc<AtomicU64>, &Pending),
) -> Result<(), BusError> {
    let under_way = pending.start();
    session
        .get(format!("{}?k={k}", key(run, &format!("beacon-of/{j}"))))
        // Each reply as it comes, not held back to the query's end (the
        // default for a key without a time range): the asker waits for it.
        .consolidation(ConsolidationMode::None)
        .callback(move |reply| {
            let _held = &under_way;
            if let Ok(s) = reply.result() {
                answered.fetch_add(1, Ordering::Relaxed);
                let _ = tx.send(Event::Got(beacon_of(s)));
            }
        })
        .timeout(timeout)
        .wait()
        .map_err(zerr("zenoh query"))
}

/// A beacon sample (pushed or a reply), its publisher from its key.
pub(super) fn beacon_of(s: &Sample) -> Received {
    Received::Beacon {
        publisher: agent_id(sender(s)),
        msg: BeaconMsg::decode(&s.payload().to_bytes()),
    }
}

/// A beacon subscriber on `k` into `tx`.
pub(super) fn beacon_subscriber(
    session: &Session,
    k: String,
    tx: Sender<Event<Received>>,
) -> Result<Subscriber<()>, BusError> {
    session
        .declare_subscriber(k)
        .callback(move |s| {
            let _ = tx.send(Event::Got(beacon_of(&s)));
        })
        .wait()
        .map_err(zerr("zenoh subscriber"))
}

#[cfg(test)]
mod tests {
    use super::super::{Inbox, config, open_session, put};
    use super::*;
    use std::time::Instant;

    /// The put bound of a run at the default peer timeout (2 s / 4).
    const BOUND: Duration = Duration::from_millis(500);

    /// A free loopback TCP endpoint (the kernel's pick, released).
    fn loopback() -> String {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        format!("tcp/127.0.0.1:{}", l.local_addr().unwrap().port())
    }

    /// Two peer sessions, `b` listening and `a` connected to it, and an
    /// inbox of `a`'s that has seen a subscriber `b` declared after
    /// whatever `declare` declares there: declarations cross one link in
    /// order, so `a` then knows `b`'s (as the connect phase orders them).
    fn pair(declare: impl FnOnce(&Session)) -> (Session, Session, Inbox<Received>) {
        let at = loopback();
        let b = open_session(config("peer", std::slice::from_ref(&at), &[], None, BOUND).unwrap())
            .unwrap();
        let a = open_session(config("peer", &[], &[at], None, BOUND).unwrap()).unwrap();
        declare(&b);
        let mut inbox = Inbox::new();
        let p = publisher(&a, key("r-1", "share/2/0")).unwrap();
        std::mem::forget(
            b.declare_subscriber(key("r-1", "share/2/*"))
                .callback(|_| {})
                .wait()
                .unwrap(),
        );
        assert!(
            inbox
                .until_matched(std::iter::once(&p), Duration::from_secs(20))
                .unwrap()
        );
        (a, b, inbox)
    }

    /// The beacons that come within `timeout` (at least one, unless none
    /// does), with their publishers. Other events (a matching status
    /// changed) do not end the wait.
    fn beacons_in(inbox: &mut Inbox<Received>, timeout: Duration) -> Vec<(Option<u32>, BeaconMsg)> {
        let deadline = Instant::now() + timeout;
        let mut got = Vec::new();
        loop {
            inbox.drain(&mut |r| {
                if let Received::Beacon { publisher, msg } = r {
                    got.push((publisher, msg.unwrap()));
                }
            });
            let now = Instant::now();
            if !got.is_empty() || now >= deadline {
                return got;
            }
            inbox.wait(deadline - now);
        }
    }

    /// The guarantee behind zenoh's cells: agent 2 holds its recent
    /// beacons and answers `beacon-of/2?k=…` with the one of that step, as
    /// published by 2 (the reply key's last segment); a step it does not
    /// hold gets no reply.
    #[test]
    fn a_beacon_the_push_did_not_bring_is_had_by_asking() {
        let recent = Recent::default();
        let beacon = |k| BeaconMsg {
            sender: 2,
            k,
            position: [1.5, -2.0],
            ..BeaconMsg::default()
        };
        for k in 3..=8 {
            recent.push(k, beacon(k).encode());
        }
        let mut held = None;
        let (a, _b, mut inbox) = pair(|b| {
            held = Some(declare_beacon_queryable(b, "r-1", 2, recent.clone()).unwrap());
        });
        let long = Duration::from_secs(10);
        let n = Arc::new(AtomicU64::new(0));
        let pending = Pending::default();
        let tx = inbox.tx.clone();
        let ask = |k, t| ask_beacon(&a, "r-1", (2, k), t, tx.clone(), (n.clone(), &pending));
        ask(7, long).unwrap();
        assert_eq!(beacons_in(&mut inbox, long), vec![(Some(2), beacon(7))]);
        // Only the last Recent::KEEP = 4 steps (5 … 8) are held.
        for k in [4, 9] {
            ask(k, Duration::from_secs(2)).unwrap();
        }
        ask(5, long).unwrap();
        // Every query over (4's and 9's by their 2 s timeout): the one
        // reply they brought is 5's, and two replies came in all.
        assert!(
            pending.wait_over(Duration::from_secs(30)),
            "queries never ended"
        );
        assert_eq!(
            beacons_in(&mut inbox, Duration::ZERO),
            vec![(Some(2), beacon(5))]
        );
        assert_eq!(n.load(Ordering::Relaxed), 2, "replies counted");
    }

    /// A cell's key: a beacon agent 2 puts into cell (−1, 3) reaches a
    /// subscriber of that cell as 2's, and not one of cell (1, 3).
    #[test]
    fn a_cell_key_carries_the_cell_and_the_publisher() {
        assert_eq!(cell_key("r-1", [-1, 3], "2"), "colro/r-1/beacon/-1/3/2");
        let (a, b, mut inbox) = pair(|_| {});
        let here = beacon_subscriber(&a, cell_key("r-1", [-1, 3], "*"), inbox.tx.clone()).unwrap();
        let there = beacon_subscriber(&a, cell_key("r-1", [1, 3], "*"), inbox.tx.clone()).unwrap();
        let p = publisher(&b, cell_key("r-1", [-1, 3], "2")).unwrap();
        let mut b_inbox: Inbox<Received> = Inbox::new();
        assert!(
            b_inbox
                .until_matched(std::iter::once(&p), Duration::from_secs(20))
                .unwrap()
        );
        let msg = BeaconMsg {
            sender: 2,
            k: 1,
            ..BeaconMsg::default()
        };
        put(&p, &msg).unwrap();
        let long = Duration::from_secs(10);
        assert_eq!(beacons_in(&mut inbox, long), vec![(Some(2), msg)]);
        // Once: the other cell's subscriber did not get it too.
        assert_eq!(beacons_in(&mut inbox, Duration::from_millis(500)), vec![]);
        drop((here, there));
    }
}

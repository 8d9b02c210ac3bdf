//! Beacon cells: with `uav.r-beacon` set, beacons travel on one service per
//! square cell of the plane, so that an agent reads the cells around it and
//! no other (docs/protocol.md, "Neighbourhoods"). Pure geometry: the agent
//! binary opens the services, target-sim decides who hears whom
//! ([`super::heard`]), and the cells only have to deliver a superset of
//! that.
//!
//! A UAV moves at most `drift` = v_max·dt in a step. At the end of step k
//! an agent knows where it will be at k+1, p(k+1), and then
//! * publishes its beacon of k+1 into `cell(p(k+1))`;
//! * opens the publishers of [`BeaconGrid::speak`] (p(k+1)): every cell
//!   within `drift` of it, so the cell of its beacon of k+2 (published at
//!   the end of step k+1) has a publisher a step old, as the inboxes have;
//! * opens the subscribers of [`BeaconGrid::listen`] (p(k+1)): every cell
//!   within `r-beacon + 2·drift` of it, and closes the others.
//!
//! Those subscribers are open before its done(k+1), so before target-sim
//! starts step k+2 and before any peer publishes its beacon of k+3; a peer
//! heard at k+3 is within r-beacon of p(k+3), which is within 2·drift of
//! p(k+1). (The beacons of k+1 and k+2 are covered in the same way by the
//! cells opened at the ends of steps k−2 and k−1; those of steps 0 to 2
//! by the cells an agent opens around its start before its ready.) The
//! cells closed at the end of step k are beyond
//! `r-beacon + drift` of p(k+2), so none holds a beacon of k+2 it hears.
//! The publisher closed at the end of step k is beyond `drift` of p(k+1),
//! so it is not that of the beacon of k (p(k) is within `drift`), which a
//! slower peer may not have read yet.

use crate::config::Mode;
use crate::linalg::Vec2;
use crate::settings::Settings;

/// A cell's column and row: `floor(x / side)`, `floor(y / side)`.
pub type Cell = [i64; 2];

/// The cells of a run with a beacon range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeaconGrid {
    /// A cell's side: twice the listening radius, so that the listening
    /// square spans at most 2 cells per axis (4 cells: each is a
    /// subscriber to drain at every wake-up; with cells as wide as the
    /// radius, 9 of them made a 16-UAV step dearer than one service).
    side: f64,
    r_beacon: f64,
    drift: f64,
}

impl BeaconGrid {
    /// The grid of `settings`, or None where every beacon reaches every
    /// UAV (no `uav.r-beacon`, or centralized mode): one beacon service.
    pub fn of(settings: &Settings) -> Option<Self> {
        let l = &settings.launch;
        let r_beacon = l.uav.r_beacon.filter(|_| l.mode != Mode::Centralized)?;
        // A hair over v_max·dt: a step's displacement is |v|·dt with |v|
        // clamped to v_max, which rounding may exceed by an ulp.
        let drift = l.uav.v_max * l.dt * (1.0 + 1e-9);
        Some(BeaconGrid {
            side: 2.0 * (r_beacon + 2.0 * drift),
            r_beacon,
            drift,
        })
    }

    /// The cell a beacon sent from `p` goes to.
    pub fn cell(&self, p: Vec2) -> Cell {
        [
            (p.x / self.side).floor() as i64,
            (p.y / self.side).floor() as i64,
        ]
    }

    /// The cells whose subscribers an agent at `p` (its next position)
    /// keeps open: those meeting the square of half-side
    /// `r-beacon + 2·drift` around `p`, row by row.
    pub fn listen(&self, p: Vec2) -> Vec<Cell> {
        self.square(p, self.r_beacon + 2.0 * self.drift)
    }

    /// The cells an agent at `p` (its next position) may publish its
    /// beacon of the step after into: those meeting the square of
    /// half-side `drift` around `p`.
    pub fn speak(&self, p: Vec2) -> Vec<Cell> {
        self.square(p, self.drift)
    }

    fn square(&self, p: Vec2, half: f64) -> Vec<Cell> {
        let [x0, y0] = self.cell(p - Vec2::new(half, half));
        let [x1, y1] = self.cell(p + Vec2::new(half, half));
        (y0..=y1)
            .flat_map(|y| (x0..=x1).map(move |x| [x, y]))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(sets: &[&str]) -> Option<BeaconGrid> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let s = crate::settings::parse(
            "test.toml",
            include_str!("../../../launch/single-3uav.toml"),
            &sets,
        )
        .expect("valid");
        BeaconGrid::of(&s)
    }

    #[test]
    fn cells_by_hand() {
        // r-beacon 900 m, v_max 25 m/s, dt 2 s: drift 50 m (and a hair),
        // listening half-side 900 + 2·50 = 1000 m, side 2000 m; speaking
        // half-side 50 m.
        let g = grid(&["uav.r-comm=900", "uav.r-beacon=900", "uav.v-max=25", "dt=2"]).unwrap();
        assert_eq!(g.cell(Vec2::new(0.0, 0.0)), [0, 0]);
        assert_eq!(g.cell(Vec2::new(1999.0, -0.5)), [0, -1]);
        assert_eq!(g.cell(Vec2::new(-2000.5, 4500.0)), [-2, 2]);
        // At (500, 500): the square [−500, 1500]² meets columns and rows
        // −1 and 0.
        assert_eq!(
            g.listen(Vec2::new(500.0, 500.0)),
            vec![[-1, -1], [0, -1], [-1, 0], [0, 0]]
        );
        // At (1500, 3500): [500, 2500] × [2500, 4500] meets columns 0 and 1,
        // rows 1 and 2.
        assert_eq!(
            g.listen(Vec2::new(1500.0, 3500.0)),
            vec![[0, 1], [1, 1], [0, 2], [1, 2]]
        );
        // At (20, 1980): [−30, 70] × [1930, 2030] for speaking: columns −1
        // and 0, rows 0 and 1.
        assert_eq!(
            g.speak(Vec2::new(20.0, 1980.0)),
            vec![[-1, 0], [0, 0], [-1, 1], [0, 1]]
        );
        // Well inside a cell: its own only.
        assert_eq!(g.speak(Vec2::new(500.0, 500.0)), vec![[0, 0]]);
    }

    /// The guarantees of the module docs, over random walks of top speed
    /// or less: with `trail` = p(k), p(k+1), p(k+2), p(k+3),
    /// * a peer exactly r-beacon from p(k+3) publishes into a cell of
    ///   `listen(p(k+1))`, opened at the end of step k;
    /// * the beacon of k+2 goes into a cell of `speak(p(k+1))`;
    /// * the beacon of k does too (its publisher is not closed yet).
    #[test]
    fn the_cells_opened_ahead_cover_every_beacon_heard() {
        use crate::rng::uniform01;
        let g = grid(&["uav.r-comm=900", "uav.r-beacon=900", "uav.v-max=25", "dt=2"]).unwrap();
        let mut rng = crate::rng::stream(7, "test", 0);
        let top = 25.0 * 2.0;
        let dir = |rng: &mut crate::rng::Stream| {
            let t = uniform01(rng) * std::f64::consts::TAU;
            Vec2::new(t.cos(), t.sin())
        };
        for _ in 0..2000 {
            let mut p = Vec2::new(uniform01(&mut rng), uniform01(&mut rng)) * 6e3;
            let mut trail = vec![p];
            for _ in 0..3 {
                // Half the moves at top speed exactly.
                let f = if uniform01(&mut rng) < 0.5 {
                    1.0
                } else {
                    uniform01(&mut rng)
                };
                p += dir(&mut rng) * top * f;
                trail.push(p);
            }
            let peer = trail[3] + dir(&mut rng) * 900.0;
            assert!(g.listen(trail[1]).contains(&g.cell(peer)));
            assert!(g.speak(trail[1]).contains(&g.cell(trail[2])));
            assert!(g.speak(trail[1]).contains(&g.cell(trail[0])));
        }
    }

    #[test]
    fn without_r_beacon_or_centralized_there_are_no_cells() {
        assert_eq!(grid(&[]), None);
        assert_eq!(grid(&["uav.r-beacon=2000", "mode=\"centralized\""]), None);
        assert!(grid(&["uav.r-beacon=2000"]).is_some());
    }
}

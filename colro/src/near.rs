//! Which UAVs can be near each other: a candidate set per UAV for the
//! pairwise loops of the potential field (`control`) and the safety layer
//! (`safety::Shared::prepare`).
//!
//! Both loops skip a pair beyond a range r before doing any work on it, and
//! the planner's roll-outs run them for the whole swarm at every horizon
//! step: at n = 64 the O(n²) distance tests were most of a decision
//! (docs/scaling.md). [`within`] finds the pairs that can pass such a test
//! on a grid of cells at least r wide (each UAV's candidates are the UAVs
//! of its own and the 8 adjacent cells), O(n), and returns them as one bit
//! mask per UAV. The masks are a superset of the pairs within r, so a
//! loop that visits the bits of a mask in increasing order and keeps its
//! own exact test visits the same pairs in the same order as the full loop
//! did: the sums, and the traces, are bit for bit those of the O(n²) loop.

use crate::config::MAX_VIEW;
use crate::linalg::Vec2;

/// Cells per axis of the grid at most: 16 × 16 masks on the stack.
const GRID: usize = 16;

/// For every UAV i < n, `out[i]` gets bit j set for every j ≠ i with
/// |p_j − p_i| ≤ r (and possibly some farther ones; never i itself).
/// A non-finite position or range makes every mask full, which keeps the
/// callers' exact tests in charge (they then see every pair, as before).
pub fn within(position: impl Fn(usize) -> Vec2, n: usize, r: f64, out: &mut [u64]) {
    assert!(n <= MAX_VIEW && out.len() >= n);
    let mut p = [Vec2::zeros(); MAX_VIEW];
    let (mut lo, mut hi) = (Vec2::repeat(f64::INFINITY), Vec2::repeat(f64::NEG_INFINITY));
    let mut finite = r.is_finite();
    for (i, q) in p.iter_mut().enumerate().take(n) {
        *q = position(i);
        finite &= q.x.is_finite() && q.y.is_finite();
        lo = lo.inf(q);
        hi = hi.sup(q);
    }
    let all = crate::low_bits(n);
    let span = (hi - lo).max();
    if !(finite && span.is_finite()) {
        for (i, m) in out.iter_mut().enumerate().take(n) {
            *m = all & !(1 << i);
        }
        return;
    }
    // Square cells at least r wide (widened against rounding), and no more
    // than GRID a side: a pair within r then lies in the same or adjacent
    // cells.
    let cell = (r.abs() * (1.0 + 1e-6)).max(span / (GRID - 1) as f64) + f64::MIN_POSITIVE;
    let index = |q: &Vec2| {
        let c = |v: f64| ((v / cell) as usize).min(GRID - 1);
        (c(q.x - lo.x), c(q.y - lo.y))
    };
    let mut grid = [0u64; GRID * GRID];
    let mut at = [(0usize, 0usize); MAX_VIEW];
    for i in 0..n {
        at[i] = index(&p[i]);
        grid[at[i].1 * GRID + at[i].0] |= 1 << i;
    }
    for i in 0..n {
        let (cx, cy) = at[i];
        let mut m = 0;
        for y in cy.saturating_sub(1)..=(cy + 1).min(GRID - 1) {
            for x in cx.saturating_sub(1)..=(cx + 1).min(GRID - 1) {
                m |= grid[y * GRID + x];
            }
        }
        out[i] = m & !(1 << i);
    }
}

/// The indices of the set bits of `mask`, in increasing order.
pub fn bits(mut mask: u64) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        (mask != 0).then(|| {
            let j = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            j
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream, uniform01};

    /// The reference: every pair tested by its distance.
    fn brute(p: &[Vec2], r: f64) -> Vec<u64> {
        (0..p.len())
            .map(|i| {
                (0..p.len())
                    .filter(|&j| j != i && (p[j] - p[i]).norm_squared() <= r * r)
                    .fold(0u64, |m, j| m | 1 << j)
            })
            .collect()
    }

    #[test]
    fn the_masks_hold_every_pair_within_r_and_only_pairs_in_adjacent_cells() {
        let mut rng = stream(7, "near-test", 0);
        for trial in 0..300 {
            let n = 1 + trial % 64;
            // Up to 5 km a side: from cells of r (60 m) to cells of
            // span / 15, wider than r.
            let side = 50.0 + 5000.0 * uniform01(&mut rng).powi(2);
            let p: Vec<Vec2> = (0..n)
                .map(|_| Vec2::new(side * uniform01(&mut rng), side * uniform01(&mut rng)))
                .collect();
            let r = 60.0;
            let mut got = vec![0u64; n];
            within(|i| p[i], n, r, &mut got);
            for (i, (&g, &b)) in got.iter().zip(&brute(&p, r)).enumerate() {
                assert_eq!(
                    b & !g,
                    0,
                    "trial {trial}: a pair within r of {i} is missing"
                );
                assert_eq!(g >> i & 1, 0, "{i} is its own candidate");
                // A candidate is in an adjacent cell: less than two cells
                // away on each axis, a cell being max(r, span / 15).
                let cell = r.max(side / 15.0) * (1.0 + 1e-6);
                for j in bits(g) {
                    let d = p[j] - p[i];
                    assert!(d.x.abs() < 2.0 * cell && d.y.abs() < 2.0 * cell);
                    assert_eq!(got[j] >> i & 1, 1, "the masks are symmetric");
                }
            }
        }
    }

    #[test]
    fn a_pair_at_exactly_r_is_a_candidate_and_one_two_cells_away_is_not() {
        // 1 at exactly r = 60 m from 0 (the same 60 m cell), 2 at
        // (120.001, 60.001): two cells from both along x.
        let p = [
            Vec2::new(0.0, 0.0),
            Vec2::new(60.0, 0.0),
            Vec2::new(120.001, 60.001),
        ];
        let mut got = [0u64; 3];
        within(|i| p[i], 3, 60.0, &mut got);
        assert_eq!(got[0], 0b010);
        assert_eq!(got[1], 0b001);
        assert_eq!(got[2], 0);
    }

    #[test]
    fn a_non_finite_position_makes_every_pair_a_candidate() {
        let p = [
            Vec2::new(0.0, 0.0),
            Vec2::new(f64::NAN, 0.0),
            Vec2::new(1e6, 0.0),
        ];
        let mut got = [0u64; 3];
        within(|i| p[i], 3, 60.0, &mut got);
        assert_eq!(got, [0b110, 0b101, 0b011]);
    }

    #[test]
    fn bits_lists_the_set_bits_in_increasing_order() {
        assert_eq!(bits(0b1010_0101).collect::<Vec<_>>(), vec![0, 2, 5, 7]);
        assert_eq!(bits(1 << 63).collect::<Vec<_>>(), vec![63]);
        assert_eq!(bits(0).count(), 0);
    }
}

//! Seeded, portable random streams.
//!
//! Every stream is derived from the run seed and a fixed label (docs/model.md,
//! "Randomness"): `truth`, `sensor` + UAV index, `detect` + UAV index (only
//! with a detection probability below 1), `clutter` and `shuffle` + UAV
//! index (only with clutter, and with unknown association), `planner` + UAV index. Adding a
//! UAV therefore never changes the draws another UAV or the truth sees. The
//! generator is ChaCha8 (`rand_chacha`: a named algorithm that will not change
//! between releases, unlike `StdRng`); uniforms come from `rand`'s standard
//! `f64` distribution and normals from `rand_distr`'s `StandardNormal`
//! (ziggurat). The three crates are pinned exactly in the workspace, since a
//! new release of any of them may change a draw and with it every trace.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The generator used everywhere in colro.
pub type Stream = ChaCha8Rng;

/// FNV-1a over the label, then mixed with the seed and index by SplitMix64.
/// Only the mapping `(seed, label, index) -> 256-bit ChaCha seed` has to be
/// stable; these two well-known mixers make it so without a hashing crate.
fn mix(seed: u64, label: &str, index: u64) -> [u8; 32] {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in label.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    let mut state = seed ^ h.rotate_left(17) ^ index.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    let mut out = [0u8; 32];
    for chunk in out.chunks_exact_mut(8) {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        chunk.copy_from_slice(&z.to_le_bytes());
    }
    out
}

/// The stream for `label` (and `index`, e.g. the UAV id) of run `seed`.
pub fn stream(seed: u64, label: &str, index: u64) -> Stream {
    ChaCha8Rng::from_seed(mix(seed, label, index))
}

/// Uniform on [0, 1) with 53 bits of precision.
pub fn uniform01(rng: &mut Stream) -> f64 {
    rng.random::<f64>()
}

/// A standard normal deviate. The ziggurat consumes one `u64` most of the
/// time and more in its tails, so two streams stay aligned only if they draw
/// in the same order; every stream here has a single consumer that does.
pub fn standard_normal(rng: &mut Stream) -> f64 {
    StandardNormal.sample(rng)
}

/// A Poisson count of mean `lambda` (> 0), by `rand_distr`'s `Poisson`.
pub fn poisson(rng: &mut Stream, lambda: f64) -> u64 {
    let p = rand_distr::Poisson::new(lambda).expect("validated: a positive, finite mean");
    p.sample(rng) as u64
}

/// Shuffle `v` in place (Fisher–Yates, from the last element down).
pub fn shuffle<T>(rng: &mut Stream, v: &mut [T]) {
    for i in (1..v.len()).rev() {
        let j = (uniform01(rng) * (i + 1) as f64) as usize;
        v.swap(i, j.min(i));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn uniform_is_the_top_53_bits() {
        // rand's documented f64 conversion: the 53 most significant bits of
        // one u64, times 2^-53; so a uniform consumes exactly one u64.
        let mut a = stream(3, "planner", 1);
        let mut b = a.clone();
        for _ in 0..1000 {
            let want = (b.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            assert_eq!(uniform01(&mut a).to_bits(), want.to_bits());
        }
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4).map(|_| stream(7, "truth", 0).next_u64()).collect();
        assert!(
            a.windows(2).all(|w| w[0] == w[1]),
            "same seed and label, same draw"
        );
        let mut s0 = stream(7, "sensor", 0);
        let mut s1 = stream(7, "sensor", 1);
        let mut t = stream(8, "sensor", 0);
        let x0 = s0.next_u64();
        assert_ne!(x0, s1.next_u64());
        assert_ne!(x0, t.next_u64());
    }

    #[test]
    fn normal_moments() {
        // 20 000 draws: the sample mean has sd 1/sqrt(20000) = 0.0071 and the
        // sample variance sd sqrt(2/20000) = 0.01; bounds are ~5 sd.
        let mut r = stream(1, "test", 0);
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| standard_normal(&mut r)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        assert!(mean.abs() < 0.035, "mean {mean}");
        assert!((var - 1.0).abs() < 0.05, "var {var}");
        // The tails, where a ziggurat is most easily wrong: P(X > 2) =
        // 1 - Φ(2) = 0.02275 (normal table), so 455 of 20 000 expected,
        // binomial sd sqrt(20000·0.02275·0.97725) = 21; bounds ~5 sd.
        let above = xs.iter().filter(|&&x| x > 2.0).count() as f64;
        let below = xs.iter().filter(|&&x| x < -2.0).count() as f64;
        for tail in [above, below] {
            assert!((tail - 455.0).abs() < 105.0, "tail count {tail}");
        }
    }
}

//! Seeded, portable random streams.
//!
//! Every stream is derived from the run seed and a fixed label (docs/model.md,
//! "Randomness"): `truth`, `sensor` + UAV index, `planner` + UAV index. Adding a
//! UAV therefore never changes the draws another UAV or the truth sees. The
//! generator is ChaCha8 (a named algorithm that will not change between
//! releases, unlike `StdRng`), and the normal deviates come from our own
//! Box–Muller transform so that no distribution crate's algorithm choice can
//! change a trace.

use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};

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
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A standard normal deviate (Box–Muller, one of the pair; the second is
/// dropped so that every call consumes exactly two uniforms, which keeps
/// streams aligned however the draws are interleaved).
pub fn standard_normal(rng: &mut Stream) -> f64 {
    // 1 - u lies in (0, 1], so the logarithm is finite.
    let u1 = 1.0 - uniform01(rng);
    let u2 = uniform01(rng);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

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
    }
}

//! The one seeded random generator of rhplan: the random rivers
//! (`random-N`), the optimizer's random starts, and the randomized tests.
//!
//! It is [`ChaCha8Rng`] from `rand_chacha`, seeded with
//! [`SeedableRng::seed_from_u64`]. Why this one:
//! - its output is **value-stable**: rand_chacha documents its generators
//!   as deterministic and portable, tested against reference vectors (the
//!   ChaCha stream is a published cipher, not an implementation detail),
//!   and rand_core documents `seed_from_u64` (it expands the `u64` into the
//!   32-byte key with PCG32) and calls any change of it value-breaking.
//!   "Same scenario and seed, same trajectory, bit for bit" therefore does
//!   not hang on rand's internals, and the test `stream_is_pinned` says so
//!   if a dependency update ever changes the stream;
//! - it is a well-kept crate that the dependency tree already holds (via
//!   rerun), so it costs no new code;
//! - 8 rounds are ample for simulation and tests, and fast.
//!
//! The conversions to floats and integers below are written here, from
//! [`RngCore::next_u64`] alone, so the values never depend on rand's
//! distribution code either.

use rand_chacha::ChaCha8Rng;
pub use rand_core::{RngCore, SeedableRng};

/// The generator.
pub type Rng = ChaCha8Rng;

/// A generator whose whole stream is decided by `seed`.
pub fn seeded(seed: u64) -> Rng {
    Rng::seed_from_u64(seed)
}

/// Uniform in `[0, 1)`: the top 53 bits of the next `u64`, scaled by 2⁻⁵³
/// (exact: every value is a multiple of 2⁻⁵³).
pub fn unit(rng: &mut Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// Uniform in `[lo, hi)` (`lo` when `hi == lo`).
pub fn range(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * unit(rng)
}

/// Uniform in `0..n` (`n > 0`): the high 64 bits of the 128-bit product of
/// the next `u64` and `n`, whose bias (at most n / 2⁶⁴) is far below
/// anything a run or a test can see.
pub fn below(rng: &mut Rng, n: usize) -> usize {
    assert!(n > 0, "rng::below(0)");
    ((u128::from(rng.next_u64()) * n as u128) >> 64) as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first outputs for seed 0 and 42, recorded with rand_chacha 0.9.0
    /// and rand_core 0.9.5 (seed 42's is also the value other projects
    /// publish for rand_chacha 0.3 with rand_core 0.6). If this fails after a dependency update, every
    /// trajectory and every random river changed: that update is
    /// value-breaking and must not be taken silently.
    #[test]
    fn stream_is_pinned() {
        let mut a = seeded(0);
        let got: Vec<u64> = (0..3).map(|_| a.next_u64()).collect();
        assert_eq!(got, PINNED_0);
        assert_eq!(seeded(42).next_u64(), PINNED_42);
    }

    const PINNED_0: [u64; 3] = [
        13_080_132_717_333_068_652,
        8_594_738_769_458_413_623,
        12_896_916_468_484_187_878,
    ];
    const PINNED_42: u64 = 12_578_764_544_318_200_737;

    #[test]
    fn same_seed_same_stream_other_seed_other_stream() {
        let (mut a, mut b, mut c) = (seeded(7), seeded(7), seeded(8));
        for _ in 0..100 {
            let x = a.next_u64();
            assert_eq!(x, b.next_u64());
            assert_ne!(x, c.next_u64());
        }
    }

    #[test]
    fn unit_range_below_stay_in_bounds() {
        let mut r = seeded(1);
        let mut counts = [0usize; 5];
        let mut sum = 0.0;
        for _ in 0..20_000 {
            let u = unit(&mut r);
            assert!((0.0..1.0).contains(&u));
            sum += u;
            let x = range(&mut r, -2.0, 3.0);
            assert!((-2.0..3.0).contains(&x));
            counts[below(&mut r, 5)] += 1;
        }
        assert_eq!(below(&mut r, 1), 0);
        assert_eq!(range(&mut r, 4.0, 4.0), 4.0);
        // Mean 0.5 within 5 standard errors (σ/√n = 0.289/141).
        assert!((sum / 20_000.0 - 0.5).abs() < 0.011, "{sum}");
        // Each of 5 bins expects 4000 (σ ≈ 57).
        assert!(
            counts.iter().all(|&c| (3700..4300).contains(&c)),
            "{counts:?}"
        );
    }
}

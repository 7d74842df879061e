//! One master seed, many independent streams.
//!
//! Every random choice in diffmorl flows from one user seed. Work that runs in parallel
//! (one trajectory per task, one environment per preference) must not depend on thread
//! scheduling, so each unit of work gets its own generator derived from
//! `(master seed, purpose, index)` instead of sharing one.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The generator used throughout diffmorl: fast, portable, reproducible across platforms.
pub type Rng = ChaCha8Rng;

/// SplitMix64 finaliser: a bijective mixer with good avalanche, so nearby inputs give
/// unrelated outputs.
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A named family of seeds derived from one master seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SeedStream {
    base: u64,
}

impl SeedStream {
    /// A stream for `purpose` (a short label such as `"collect"` or `"eval"`), so that
    /// different stages given the same master seed do not reuse random numbers.
    pub fn new(master: u64, purpose: &str) -> Self {
        let mut h = splitmix64(master);
        for b in purpose.bytes() {
            h = splitmix64(h ^ u64::from(b));
        }
        Self { base: h }
    }

    /// The seed for work item `index`.
    pub fn seed(&self, index: u64) -> u64 {
        splitmix64(self.base ^ splitmix64(index.wrapping_add(1)))
    }

    /// A generator for work item `index`.
    pub fn rng(&self, index: u64) -> Rng {
        Rng::seed_from_u64(self.seed(index))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a = SeedStream::new(7, "collect");
        let b = SeedStream::new(7, "collect");
        let c = SeedStream::new(7, "eval");
        let d = SeedStream::new(8, "collect");
        assert_eq!(a.seed(3), b.seed(3));
        assert_ne!(a.seed(3), a.seed(4));
        assert_ne!(a.seed(3), c.seed(3));
        assert_ne!(a.seed(3), d.seed(3));
        let x: f64 = a.rng(5).random();
        let y: f64 = b.rng(5).random();
        assert_eq!(x, y);
    }
}

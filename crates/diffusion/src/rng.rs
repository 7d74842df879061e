//! A seeded, counter-based random number generator that draws directly on the tensor
//! device.
//!
//! tch 0.24 exposes no `torch.Generator`; the only seeded source is libtorch's global
//! generator (`tch::manual_seed`), shared by every thread of the process, so two
//! trainings (or two tests) running side by side would disturb each other's streams.
//! [`NoiseRng`] instead owns its state: every draw hashes (seed, draw counter, element
//! index) with SplitMix64 using int64 tensor ops on the device, then maps the bits to
//! uniforms or, by Box–Muller, to normals. The stream is therefore reproducible per
//! object, independent of other threads, and needs no host-to-device copy: only the
//! 64-bit key of a draw crosses as a scalar.

use tch::{Device, Kind, Tensor};

/// Weyl increment of SplitMix64 (2^64 / φ).
const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;
const MIX1: u64 = 0xBF58_476D_1CE4_E5B9;
const MIX2: u64 = 0x94D0_49BB_1331_11EB;
/// 2^-24: uniforms use 24 random bits, the full mantissa of an f32.
const INV_2_24: f64 = 1.0 / 16_777_216.0;

/// SplitMix64 finaliser on the host (used to derive per-draw keys).
fn splitmix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(MIX1);
    z = (z ^ (z >> 27)).wrapping_mul(MIX2);
    z ^ (z >> 31)
}

/// Logical right shift of an int64 tensor (torch's shift is arithmetic on signed
/// types, so the sign-extended high bits are masked off).
fn lsr(z: &Tensor, s: i64) -> Tensor {
    z.bitwise_right_shift_tensor_scalar(s)
        .bitwise_and(((1u64 << (64 - s)) - 1) as i64)
}

/// The same finaliser on an int64 tensor. Multiplication wraps modulo 2^64 in
/// libtorch's integer kernels (CPU and CUDA), which is what SplitMix64 needs.
fn splitmix64_tensor(z: Tensor) -> Tensor {
    let z = z.bitwise_xor_tensor(&lsr(&z, 30)) * (MIX1 as i64);
    let z = z.bitwise_xor_tensor(&lsr(&z, 27)) * (MIX2 as i64);
    z.bitwise_xor_tensor(&lsr(&z, 31))
}

/// A reproducible random stream on one device (see the module docs for why it is not
/// libtorch's global generator).
#[derive(Debug, Clone)]
pub struct NoiseRng {
    seed: u64,
    counter: u64,
    device: Device,
}

impl NoiseRng {
    /// A stream from `seed`, producing tensors on `device`.
    pub fn new(seed: u64, device: Device) -> Self {
        Self {
            seed,
            counter: 0,
            device,
        }
    }

    /// The device the tensors are created on.
    pub fn device(&self) -> Device {
        self.device
    }

    /// A new, statistically independent stream derived from this one (advances this
    /// stream by one draw), e.g. one stream for training noise and one for planning.
    pub fn fork(&mut self) -> NoiseRng {
        let key = self.next_key();
        NoiseRng::new(splitmix64(key ^ GOLDEN), self.device)
    }

    /// The key of the next draw: different draws hash disjoint-looking sequences.
    fn next_key(&mut self) -> u64 {
        let c = self.counter;
        self.counter = self.counter.wrapping_add(1);
        splitmix64(self.seed ^ splitmix64(c.wrapping_mul(GOLDEN).wrapping_add(GOLDEN)))
    }

    /// `n` hashed 64-bit words (int64 tensor `[n]`).
    fn words(&mut self, n: i64) -> Tensor {
        let key = self.next_key() as i64;
        let idx = Tensor::arange(n, (Kind::Int64, self.device));
        splitmix64_tensor(idx * (GOLDEN as i64) + key)
    }

    /// 24-bit uniform in (0, 1) from bits `[shift, shift + 24)` of each word.
    fn to_uniform(words: &Tensor, shift: i64) -> Tensor {
        let bits = if shift == 40 {
            lsr(words, 40)
        } else {
            lsr(words, shift).bitwise_and(0xFF_FFFF)
        };
        // +0.5 keeps the value strictly inside (0, 1) so ln(u) is finite.
        (bits.to_kind(Kind::Float) + 0.5) * INV_2_24
    }

    /// Uniform float32 samples in (0, 1) of the given shape.
    pub fn uniform(&mut self, shape: &[i64]) -> Tensor {
        let n: i64 = shape.iter().product();
        Self::to_uniform(&self.words(n), 40).view(shape)
    }

    /// Standard normal float32 samples of the given shape (Box–Muller; the 24-bit
    /// uniform truncates the tails at about 5.9σ, a probability of ~4e-9).
    pub fn normal(&mut self, shape: &[i64]) -> Tensor {
        let n: i64 = shape.iter().product();
        let pairs = (n + 1) / 2;
        let w = self.words(pairs);
        let u1 = Self::to_uniform(&w, 40);
        let u2 = Self::to_uniform(&w, 16);
        let r = (u1.log() * -2.0).sqrt();
        let theta = u2 * (2.0 * std::f64::consts::PI);
        let z = Tensor::cat(&[&r * theta.cos(), r * theta.sin()], 0);
        if 2 * pairs == n {
            z.view(shape)
        } else {
            z.narrow(0, 0, n).view(shape)
        }
    }

    /// Float32 {0, 1} samples that are 1 with probability `p`.
    pub fn bernoulli(&mut self, p: f64, shape: &[i64]) -> Tensor {
        self.uniform(shape).lt(p).to_kind(Kind::Float)
    }

    /// Int64 samples uniform on {0, …, high − 1} (`1 ≤ high < 2^31`), by Lemire's
    /// multiply-shift on 31 random bits (bias below high / 2^31).
    pub fn randint(&mut self, high: i64, shape: &[i64]) -> Tensor {
        assert!(
            (1..(1i64 << 31)).contains(&high),
            "randint bound out of range: {high}"
        );
        let n: i64 = shape.iter().product();
        let bits = lsr(&self.words(n), 33);
        (bits * high)
            .bitwise_right_shift_tensor_scalar(31)
            .view(shape)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mean_std(x: &Tensor) -> (f64, f64) {
        let x = x.to_kind(Kind::Double);
        (
            x.mean(Kind::Double).double_value(&[]),
            x.std(true).double_value(&[]),
        )
    }

    #[test]
    fn host_and_tensor_hash_agree() {
        let words: Vec<u64> = vec![0, 1, 42, u64::MAX, GOLDEN, 0x8000_0000_0000_0000];
        let t = Tensor::from_slice(&words.iter().map(|w| *w as i64).collect::<Vec<_>>());
        let h: Vec<i64> = Vec::try_from(splitmix64_tensor(t)).unwrap();
        for (w, h) in words.iter().zip(h) {
            assert_eq!(splitmix64(*w), h as u64, "word {w:#x}");
        }
    }

    #[test]
    fn normal_has_unit_moments_and_is_reproducible() {
        let mut a = NoiseRng::new(7, Device::Cpu);
        let x = a.normal(&[400, 501]);
        assert_eq!(x.size(), vec![400, 501]);
        assert_eq!(x.kind(), Kind::Float);
        let (m, s) = mean_std(&x);
        assert!(m.abs() < 0.01, "mean {m}");
        assert!((s - 1.0).abs() < 0.01, "std {s}");
        // Fourth moment of N(0,1) is 3.
        let k4 = x
            .to_kind(Kind::Double)
            .pow_tensor_scalar(4)
            .mean(Kind::Double)
            .double_value(&[]);
        assert!((k4 - 3.0).abs() < 0.1, "kurtosis {k4}");
        let mut b = NoiseRng::new(7, Device::Cpu);
        assert!(b.normal(&[400, 501]).equal(&x));
        // Odd element counts use half of the last Box–Muller pair.
        let odd = b.normal(&[3, 5]);
        assert_eq!(odd.size(), vec![3, 5]);
        assert!(odd.isfinite().all().int64_value(&[]) == 1);
        // The next draw of the same stream and another seed differ.
        assert!(!a.normal(&[400, 501]).equal(&x));
        assert!(!NoiseRng::new(8, Device::Cpu).normal(&[400, 501]).equal(&x));
        // Neighbouring elements are uncorrelated.
        let flat = x.view([-1]);
        let n = flat.size()[0];
        let c = (flat.narrow(0, 0, n - 1) * flat.narrow(0, 1, n - 1))
            .mean(Kind::Float)
            .double_value(&[]);
        assert!(c.abs() < 0.01, "lag-1 correlation {c}");
    }

    #[test]
    fn uniform_bernoulli_randint() {
        let mut r = NoiseRng::new(3, Device::Cpu);
        let u = r.uniform(&[100_000]);
        let (m, _) = mean_std(&u);
        assert!((m - 0.5).abs() < 0.005);
        assert!(u.min().double_value(&[]) > 0.0 && u.max().double_value(&[]) < 1.0);
        let b = r.bernoulli(0.75, &[100_000]);
        let (m, _) = mean_std(&b);
        assert!((m - 0.75).abs() < 0.01, "keep fraction {m}");
        let k = r.randint(20, &[100_000]);
        assert_eq!(k.kind(), Kind::Int64);
        assert_eq!(k.min().int64_value(&[]), 0);
        assert_eq!(k.max().int64_value(&[]), 19);
        let counts = k.bincount(None::<Tensor>, 20);
        let counts: Vec<i64> = Vec::try_from(counts).unwrap();
        for c in counts {
            assert!((c - 5000).abs() < 400, "bin count {c}");
        }
    }

    #[test]
    fn fork_is_independent() {
        let mut a = NoiseRng::new(1, Device::Cpu);
        let mut f = a.fork();
        let x = a.normal(&[1000]);
        let y = f.normal(&[1000]);
        assert!(!x.equal(&y));
        let corr = (&x * &y).mean(Kind::Float).double_value(&[]);
        assert!(corr.abs() < 0.1);
    }
}

//! Mish, `x · tanh(softplus(x))`, in one pass for inference.
//!
//! libtorch's CPU `mish` evaluates three transcendental functions per element (exp, log1p, tanh).
//! At the planner's batch (1 002 rows) it was 31 % of a cpu-size U-Net forward in the PyTorch
//! profiler, 8× the cost of SiLU on the same tensor. Since
//! `tanh(log(1 + eˣ)) = n / (n + 2)` with `n = eˣ(eˣ + 2)`, one exponential and one division give
//! the same function; [`mish_owned`] computes that in place, in one pass over memory.
//!
//! The fused path is taken only where no gradient is needed (planning, evaluation, EMA models);
//! training keeps libtorch's `mish` and its backward. The two agree to a few units in the last
//! place (tests/activation.rs), so a trained network plans with the function it was trained with.

use tch::{Device, Kind, Tensor};

/// Mish of `x`, reusing `x`'s storage when the fused path applies (a contiguous float32 CPU
/// tensor that needs no gradient); otherwise libtorch's `mish`.
///
/// Takes `x` by value because it may overwrite it: pass a tensor that nothing else reads, such as
/// the fresh output of a layer. (A `shallow_clone` elsewhere would see the overwrite, as it would
/// after libtorch's in-place `mish_`.)
pub fn mish_owned(x: Tensor) -> Tensor {
    if x.requires_grad()
        || x.kind() != Kind::Float
        || x.device() != Device::Cpu
        || !x.is_contiguous()
    {
        return x.mish();
    }
    let n = x.numel();
    if n == 0 {
        return x;
    }
    // SAFETY: `x` is a contiguous float32 CPU tensor of `n` elements, so its data pointer
    // addresses `n` initialised, aligned f32s. It was passed by value and the caller promises
    // that nothing else reads it meanwhile (see above), so this is the only live reference.
    let data = unsafe { std::slice::from_raw_parts_mut(x.data_ptr() as *mut f32, n) };
    mish_slice(data);
    x
}

/// Mish of every element of `data`, in place, on the calling thread.
///
/// One thread on purpose: splitting a call this small over a second thread gained nothing
/// inside a forward pass, where libtorch's OpenMP worker is still spin-waiting on the other
/// core after the preceding GroupNorm (the timings: BENCHMARKS.md, "Fused Mish and trimmed
/// convolutions", and git history of this comment).
pub fn mish_slice(data: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        unsafe { mish_avx2(data) };
        return;
    }
    for v in data.iter_mut() {
        *v = mish_scalar(*v);
    }
}

/// The same loop compiled for AVX2, so that LLVM vectorises it 8 lanes wide.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn mish_avx2(data: &mut [f32]) {
    for v in data.iter_mut() {
        *v = mish_scalar(*v);
    }
}

/// `x · (n / (n + 2))` with `n = eˣ(eˣ + 2)`.
///
/// Above x = 20 the factor is 1 in float32 (its distance from 1 is below 1e-17), so the exponent
/// is clamped there, which keeps `n` finite. NaN stays NaN (`x` multiplies the result);
/// +∞ gives +∞ and −∞ gives NaN, as libtorch's `mish` does.
#[inline(always)]
fn mish_scalar(x: f32) -> f32 {
    let e = exp_approx(x.min(20.0));
    let n = e * (e + 2.0);
    x * (n / (n + 2.0))
}

/// eˣ for x ≤ 20 in branch-free arithmetic that vectorises (Cephes' `expf` polynomial, about
/// 1 ulp); x below −87.3 gives 0. NaN gives a finite number: [`mish_scalar`] still returns NaN
/// because it multiplies by x.
#[inline(always)]
fn exp_approx(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // 1.5·2²³: adding it rounds to the nearest integer and leaves that integer in the low
    // mantissa bits.
    const ROUND: f32 = 12_582_912.0;
    let underflow = x < -87.3;
    let x = x.max(-87.3);
    let k = x * LOG2E + ROUND;
    let n = k - ROUND;
    let r = x - n * LN2_HI - n * LN2_LO;
    let mut p = 1.987_569_1e-4_f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let er = p * r * r + r + 1.0;
    // 2ⁿ from the integer n held in k's low bits (k's bits minus ROUND's bits is n).
    let ni = k.to_bits().wrapping_sub(ROUND.to_bits()) as i32;
    let pow2 = f32::from_bits((ni.wrapping_add(127) as u32) << 23);
    let y = er * pow2;
    if underflow {
        0.0
    } else {
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_matches_std_to_two_ulp() {
        let mut worst = 0f64;
        let mut x = -87.0f32;
        while x <= 20.0 {
            let got = exp_approx(x) as f64;
            let want = (x as f64).exp();
            worst = worst.max((got - want).abs() / want);
            x += 0.001_37;
        }
        assert!(worst < 2.5e-7, "worst relative error {worst}");
        assert_eq!(exp_approx(-100.0), 0.0);
    }

    /// Machines without AVX2 take the plain loop: it must give the same bits.
    #[test]
    fn vector_and_scalar_paths_agree_bit_for_bit() {
        let v: Vec<f32> = (0..100_003)
            .map(|i| (i as f32 - 50_000.0) * 1.7e-3)
            .collect();
        let mut fast = v.clone();
        mish_slice(&mut fast);
        let plain: Vec<f32> = v.iter().map(|&x| mish_scalar(x)).collect();
        assert!(fast
            .iter()
            .zip(&plain)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}

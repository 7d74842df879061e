//! Adam with state we can save: tch's optimiser does not expose its moments, and a
//! checkpoint that drops them does not resume to the same numbers.

use tch::{Device, Kind, Tensor};

/// Adam (Kingma & Ba) over named parameters.
#[derive(Debug)]
pub struct Adam {
    /// Learning rate.
    pub lr: f64,
    /// Decoupled weight decay (AdamW, Loshchilov & Hutter): each update also subtracts
    /// `lr · weight_decay · p`. 0 (the default) is plain Adam.
    pub weight_decay: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    /// Number of updates taken.
    pub t: i64,
    names: Vec<String>,
    params: Vec<Tensor>,
    /// First moments, one per parameter.
    pub m: Vec<Tensor>,
    /// Second moments.
    pub v: Vec<Tensor>,
}

/// The trainable variables of `vs` whose names start with one of `prefixes` (all of them
/// when `prefixes` is empty), sorted by name: the parameter list of an [`Adam`] that is
/// the same on every run, and that a checkpoint's moments are restored into by name.
pub fn trainable_by_name(vs: &tch::nn::VarStore, prefixes: &[&str]) -> Vec<(String, Tensor)> {
    let mut params: Vec<(String, Tensor)> = vs
        .variables()
        .into_iter()
        .filter(|(n, t)| {
            t.requires_grad() && (prefixes.is_empty() || prefixes.iter().any(|p| n.starts_with(p)))
        })
        .collect();
    params.sort_by(|a, b| a.0.cmp(&b.0));
    params
}

impl Adam {
    /// Adam over `params` (name, tensor), in the given order (sort the names for
    /// reproducibility), with β = (0.9, 0.999), ε = 1e-8.
    pub fn new(params: Vec<(String, Tensor)>, lr: f64) -> Self {
        let (names, params): (Vec<String>, Vec<Tensor>) = params.into_iter().unzip();
        let m = params
            .iter()
            .map(|p| p.zeros_like().set_requires_grad(false))
            .collect();
        let v = params
            .iter()
            .map(|p| p.zeros_like().set_requires_grad(false))
            .collect();
        Self {
            lr,
            weight_decay: 0.0,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            t: 0,
            names,
            params,
            m,
            v,
        }
    }

    /// One optimiser over the parameters of several, in the order given, sharing their
    /// parameter and moment tensors (shallow copies), with update count `t`. A method with
    /// several optimisers (actor and critics, or the networks of MODULI) hands this view to
    /// the checkpoint, which stores one optimiser's moments by parameter name; the names
    /// must be unique across `groups` so that each group's moments are restored by name.
    /// The view is for saving: its learning rate is 0.
    pub fn merged(groups: &[&Adam], t: i64) -> Adam {
        let shallow = |v: &[Tensor]| v.iter().map(Tensor::shallow_clone).collect::<Vec<_>>();
        Adam {
            lr: 0.0,
            weight_decay: 0.0,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            t,
            names: groups.iter().flat_map(|a| a.names.clone()).collect(),
            params: groups.iter().flat_map(|a| shallow(&a.params)).collect(),
            m: groups.iter().flat_map(|a| shallow(&a.m)).collect(),
            v: groups.iter().flat_map(|a| shallow(&a.v)).collect(),
        }
    }

    /// Parameter names, in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Clears the gradients.
    pub fn zero_grad(&mut self) {
        for p in &mut self.params {
            let mut g = p.grad();
            if g.defined() {
                let _ = g.detach_().zero_();
            }
        }
    }

    /// One update from the current gradients.
    ///
    /// Contiguous float32 CPU parameters (all of ours) take [`fused_update`]: one pass over
    /// p, g, m and v per element instead of 7 libtorch kernels (18 passes over memory). At the
    /// paper size (61 M parameters) the update is memory-bound, and those passes were a
    /// measurable part of a training step. Other tensors (CUDA, non-contiguous, other dtypes)
    /// take the same formula in libtorch operations.
    pub fn step(&mut self) {
        let _guard = tch::no_grad_guard();
        self.t += 1;
        let k = AdamStep::new(
            self.lr,
            self.beta1,
            self.beta2,
            self.eps,
            self.weight_decay,
            self.t,
        );
        for ((p, m), v) in self.params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
            let g = p.grad();
            if !g.defined() {
                continue;
            }
            let n = p.numel();
            let fusable = [&*p, &g, &*m, &*v]
                .iter()
                .all(|t| t.kind() == Kind::Float && t.device() == Device::Cpu && t.is_contiguous())
                && g.numel() == n
                && m.numel() == n
                && v.numel() == n;
            if !fusable {
                tensor_update(p, &g, m, v, &k);
            } else if n > 0 {
                // SAFETY: the four tensors are contiguous float32 CPU tensors of `n` elements,
                // alive for this call. They are distinct allocations (the moments were made with
                // zeros_like, g is p's gradient), and nothing else touches them while autograd
                // is off. A parameter listed twice (tied weights) is simply updated twice, in
                // order, as the kernels would.
                let (ps, gs, ms, vs) = unsafe {
                    (
                        std::slice::from_raw_parts_mut(p.data_ptr() as *mut f32, n),
                        std::slice::from_raw_parts(g.data_ptr() as *const f32, n),
                        std::slice::from_raw_parts_mut(m.data_ptr() as *mut f32, n),
                        std::slice::from_raw_parts_mut(v.data_ptr() as *mut f32, n),
                    )
                };
                fused_update(ps, gs, ms, vs, &k);
            }
        }
    }
}

/// The scalars of one Adam step, in float32 as libtorch uses them for float32 tensors.
#[derive(Debug, Clone, Copy)]
pub struct AdamStep {
    /// `1 − lr·weight_decay`, applied to p first (1 for plain Adam, which skips it).
    pub decay: f32,
    /// `1 − β₁`, the weight of the gradient in the first moment.
    pub w1: f32,
    /// `1 − β₂`, the weight of the squared gradient in the second moment.
    pub w2: f32,
    /// `ε·√(1 − β₂ᵗ)`.
    pub eps: f32,
    /// `(1 − β₁ᵗ) / (lr·√(1 − β₂ᵗ))`.
    pub scale: f32,
}

impl AdamStep {
    /// The scalars of update number `t` (from 1):
    /// p −= lr/bc1 · m / (√v/√bc2 + ε), written as p −= m / ((√v + ε√bc2) · bc1/(lr√bc2)).
    pub fn new(lr: f64, beta1: f64, beta2: f64, eps: f64, weight_decay: f64, t: i64) -> Self {
        let bc1 = 1.0 - beta1.powi(t as i32);
        let bc2_sqrt = (1.0 - beta2.powi(t as i32)).sqrt();
        Self {
            decay: (1.0 - lr * weight_decay) as f32,
            w1: (1.0 - beta1) as f32,
            w2: (1.0 - beta2) as f32,
            eps: (eps * bc2_sqrt) as f32,
            scale: (bc1 / (lr * bc2_sqrt)) as f32,
        }
    }
}

/// The update of [`fused_update`] in libtorch operations, for any tensor: 7 kernels, the moments
/// updated in place and the step size folded into the denominator of one `addcdiv_`. The
/// scalars are the float32 values of `k`, as libtorch rounds them for float32 tensors anyway.
pub fn tensor_update(p: &mut Tensor, g: &Tensor, m: &mut Tensor, v: &mut Tensor, k: &AdamStep) {
    let _guard = tch::no_grad_guard();
    if k.decay != 1.0 {
        let _ = p.g_mul_scalar_(f64::from(k.decay));
    }
    let _ = m.lerp_(g, f64::from(k.w1));
    let _ = v.lerp_(&g.square(), f64::from(k.w2));
    let mut denom = v.sqrt();
    let _ = denom
        .g_add_scalar_(f64::from(k.eps))
        .g_mul_scalar_(-f64::from(k.scale));
    let _ = p.addcdiv_(m, &denom);
}

/// The Adam update of one parameter in one pass, in place:
/// `m ← m + w1(g − m)`, `v ← v + w2(g² − v)`, `p ← p − m / ((√v + eps)·scale)` (libtorch's
/// `lerp` for weights below ½, which both moment weights are).
///
/// # Panics
/// If the four slices differ in length.
pub fn fused_update(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: &AdamStep) {
    assert!(
        g.len() == p.len() && m.len() == p.len() && v.len() == p.len(),
        "fused_update: slices of {}, {}, {} and {} elements",
        p.len(),
        g.len(),
        m.len(),
        v.len()
    );
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        unsafe { fused_update_avx2(p, g, m, v, k) };
        return;
    }
    fused_update_plain(p, g, m, v, k);
}

/// The same loop compiled for AVX2, so that LLVM vectorises it 8 lanes wide. No FMA is
/// enabled, so both paths round the same way.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn fused_update_avx2(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: &AdamStep) {
    fused_update_plain(p, g, m, v, k)
}

#[inline(always)]
fn fused_update_plain(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: &AdamStep) {
    for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
        if k.decay != 1.0 {
            *p *= k.decay;
        }
        *m += k.w1 * (g - *m);
        *v += k.w2 * (g * g - *v);
        *p -= *m / ((v.sqrt() + k.eps) * k.scale);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Kind;

    #[test]
    fn a_merged_view_shares_the_groups_moments_in_order() {
        let a = Tensor::from_slice(&[1.0f32, 2.0]).set_requires_grad(true);
        let b = Tensor::from_slice(&[3.0f32]).set_requires_grad(true);
        let mut adam_a = Adam::new(vec![("a".into(), a.shallow_clone())], 0.1);
        let mut adam_b = Adam::new(vec![("b".into(), b.shallow_clone())], 0.1);
        for (opt, p) in [(&mut adam_a, &a), (&mut adam_b, &b)] {
            opt.zero_grad();
            (p * p).sum(Kind::Float).backward();
            opt.step();
        }
        let merged = Adam::merged(&[&adam_a, &adam_b], 7);
        assert_eq!(merged.names(), ["a", "b"]);
        assert_eq!(merged.t, 7);
        assert_eq!(merged.m.len(), 2);
        // The view's moments are the groups' tensors, not copies: a later step shows in it.
        let before = merged.m[1].double_value(&[0]);
        adam_b.zero_grad();
        (&b * &b).sum(Kind::Float).backward();
        adam_b.step();
        assert_ne!(merged.m[1].double_value(&[0]), before);
        assert_eq!(
            merged.v[0].double_value(&[1]),
            adam_a.v[0].double_value(&[1])
        );
    }

    #[test]
    fn matches_the_adam_formula_and_minimises() {
        // One scalar parameter, loss (x − 3)²: compare the first update with the formula.
        let x = Tensor::from_slice(&[0.0f32]).set_requires_grad(true);
        let mut opt = Adam::new(vec![("x".into(), x.shallow_clone())], 0.1);
        let loss = (&x - 3.0).square().sum(Kind::Float);
        opt.zero_grad();
        loss.backward();
        opt.step();
        // g = −6; m̂ = g, v̂ = g², update = lr · g/(|g| + ε) ≈ −0.1 → x ≈ 0.1.
        let after = x.double_value(&[0]);
        assert!((after - 0.1).abs() < 1e-6, "{after}");
        for _ in 0..500 {
            let loss = (&x - 3.0).square().sum(Kind::Float);
            opt.zero_grad();
            loss.backward();
            opt.step();
        }
        assert!((x.double_value(&[0]) - 3.0).abs() < 0.05);
        assert_eq!(opt.t, 501);
    }

    #[test]
    fn follows_the_textbook_update_over_many_steps_with_weight_decay() {
        // Per-coordinate gradients of very different sizes (and a zero one), 30 steps,
        // against Adam written out in f64.
        let scale = [1e-4, 0.5, 3.0, 0.0, 40.0];
        let start = [0.3f32, -1.0, 2.0, 0.7, -0.2];
        let x = Tensor::from_slice(&start).set_requires_grad(true);
        let c = Tensor::from_slice(&scale.map(|v| v as f32));
        let mut opt = Adam::new(vec![("x".into(), x.shallow_clone())], 0.01);
        opt.weight_decay = 0.1;
        let (b1, b2, eps, lr, wd) = (0.9f64, 0.999f64, 1e-8f64, 0.01f64, 0.1f64);
        let mut p: Vec<f64> = start.iter().map(|&v| v as f64).collect();
        let (mut m, mut v) = (vec![0.0; 5], vec![0.0; 5]);
        for t in 1..=30 {
            // loss = Σ c_i (x_i − 1)² → g_i = 2 c_i (x_i − 1)
            let loss = (&c * (&x - 1.0).square()).sum(Kind::Float);
            opt.zero_grad();
            loss.backward();
            opt.step();
            for i in 0..5 {
                let g = 2.0 * scale[i] * (p[i] - 1.0);
                p[i] *= 1.0 - lr * wd;
                m[i] = b1 * m[i] + (1.0 - b1) * g;
                v[i] = b2 * v[i] + (1.0 - b2) * g * g;
                let m_hat = m[i] / (1.0 - b1.powi(t));
                let v_hat = v[i] / (1.0 - b2.powi(t));
                p[i] -= lr * m_hat / (v_hat.sqrt() + eps);
            }
        }
        for (i, want) in p.iter().enumerate() {
            let got = x.double_value(&[i as i64]);
            assert!((got - want).abs() < 1e-5, "x[{i}] = {got}, textbook {want}");
        }
    }
}

#[cfg(test)]
mod fused_tests {
    use super::*;

    fn step_constants(t: i64, weight_decay: f64) -> AdamStep {
        AdamStep::new(3e-4, 0.9, 0.999, 1e-8, weight_decay, t)
    }

    /// The fused loop and the libtorch kernels compute the same update: 20 steps with fresh
    /// gradients spanning 12 orders of magnitude (and exact zeros), with and without weight decay.
    #[test]
    fn fused_update_matches_the_libtorch_kernels() {
        tch::manual_seed(7);
        for wd in [0.0, 0.01] {
            let n = 10_007;
            let p0 = Tensor::randn([n], (Kind::Float, Device::Cpu));
            let (mut p_t, mut m_t, mut v_t) = (p0.copy(), p0.zeros_like(), p0.zeros_like());
            let mut p_f: Vec<f32> = Vec::<f32>::try_from(&p0).unwrap();
            let (mut m_f, mut v_f) = (vec![0f32; n as usize], vec![0f32; n as usize]);
            // Largest |g| seen per element: the moments' rounding errors scale with it, not
            // with the moment itself, which can be small after cancellation.
            let mut g_max = vec![0f32; n as usize];
            for t in 1..=20 {
                let mag = (Tensor::rand([n], (Kind::Float, Device::Cpu)) * 12.0 - 9.0)
                    * std::f64::consts::LN_10;
                let g = Tensor::randn([n], (Kind::Float, Device::Cpu)) * mag.exp();
                let _ = g.narrow(0, 0, 100).zero_();
                let k = step_constants(t, wd);
                tensor_update(&mut p_t, &g, &mut m_t, &mut v_t, &k);
                let g_f: Vec<f32> = Vec::<f32>::try_from(&g).unwrap();
                for (mx, g) in g_max.iter_mut().zip(&g_f) {
                    *mx = mx.max(g.abs());
                }
                fused_update(&mut p_f, &g_f, &mut m_f, &mut v_f, &k);
            }
            // libtorch's vectorised lerp uses fused multiply-adds, the loop does not: the two
            // differ by rounding only. Each step moves p by at most about lr.
            let lr_steps = 3e-4 * 20.0;
            for (name, t, f) in [("p", &p_t, &p_f), ("m", &m_t, &m_f), ("v", &v_t, &v_f)] {
                let t: Vec<f32> = Vec::<f32>::try_from(t).unwrap();
                for (i, (a, b)) in t.iter().zip(f.iter()).enumerate() {
                    let scale = match name {
                        "p" => a.abs() + lr_steps,
                        "m" => a.abs() + g_max[i],
                        _ => a.abs() + g_max[i] * g_max[i],
                    };
                    assert!(
                        (a - b).abs() <= 4e-6 * scale,
                        "wd {wd}: {name}[{i}] kernels {a}, fused {b}"
                    );
                }
            }
        }
    }

    /// Machines without AVX2 take the plain loop: it must give the same bits.
    #[test]
    fn vector_and_plain_loops_agree_bit_for_bit() {
        let n = 4_099;
        let init = |i: usize, s: f32| (i as f32 * 0.37 + s).sin() * 3.0;
        let g: Vec<f32> = (0..n)
            .map(|i| init(i, 1.0) * 10f32.powi(i as i32 % 9 - 5))
            .collect();
        let mut a = [
            (0..n).map(|i| init(i, 0.0)).collect::<Vec<_>>(),
            vec![0.0; n],
            vec![0.0; n],
        ];
        let mut b = a.clone();
        for t in 1..=5 {
            let k = step_constants(t, 0.1);
            let [p, m, v] = &mut a;
            fused_update(p, &g, m, v, &k);
            let [p, m, v] = &mut b;
            fused_update_plain(p, &g, m, v, &k);
        }
        for (x, y) in a.iter().zip(&b) {
            assert!(x.iter().zip(y).all(|(x, y)| x.to_bits() == y.to_bits()));
        }
    }

    /// `step` takes the fused path for ordinary parameters and the kernels for the others: a
    /// float64 parameter beside a float32 one gives the same trajectory as each would alone.
    #[test]
    fn step_handles_parameters_the_fused_loop_cannot_take() {
        let x32 = Tensor::from_slice(&[0.5f32, -2.0]).set_requires_grad(true);
        let x64 = Tensor::from_slice(&[0.5f64, -2.0]).set_requires_grad(true);
        let mut opt = Adam::new(
            vec![
                ("a".into(), x32.shallow_clone()),
                ("b".into(), x64.shallow_clone()),
            ],
            0.05,
        );
        for _ in 0..300 {
            let loss =
                (&x32 - 1.0).square().sum(Kind::Float) + (&x64 - 1.0).square().sum(Kind::Float);
            opt.zero_grad();
            loss.backward();
            opt.step();
        }
        for i in 0..2 {
            let (a, b) = (x32.double_value(&[i]), x64.double_value(&[i]));
            assert!((a - b).abs() < 1e-4, "[{i}]: float32 {a}, float64 {b}");
            assert!((a - 1.0).abs() < 0.1, "[{i}] = {a} did not reach 1");
        }
    }
}

#[cfg(test)]
mod weight_decay_tests {
    use super::*;
    use tch::Kind;

    #[test]
    fn decoupled_weight_decay_shrinks_parameters_without_a_gradient_signal() {
        // Loss 0·x has gradient 0: plain Adam leaves x alone, AdamW multiplies it by
        // (1 − lr·wd) per step.
        let x = Tensor::from_slice(&[2.0f32]).set_requires_grad(true);
        let mut opt = Adam::new(vec![("x".into(), x.shallow_clone())], 0.1);
        opt.weight_decay = 0.5;
        for _ in 0..3 {
            let loss = (&x * 0.0).sum(Kind::Float);
            opt.zero_grad();
            loss.backward();
            opt.step();
        }
        let expected = 2.0 * (1.0f64 - 0.1 * 0.5).powi(3);
        assert!((x.double_value(&[0]) - expected).abs() < 1e-6);
    }
}

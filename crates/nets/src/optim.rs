//! Adam with state we can save: tch's optimiser does not expose its moments, and a
//! checkpoint that drops them does not resume to the same numbers.

use tch::Tensor;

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
    pub fn step(&mut self) {
        let _guard = tch::no_grad_guard();
        self.t += 1;
        let bc1 = 1.0 - self.beta1.powi(self.t as i32);
        let bc2_sqrt = (1.0 - self.beta2.powi(self.t as i32)).sqrt();
        // p −= lr/bc1 · m / (√v/√bc2 + ε) as one addcdiv, with the step size folded into the
        // denominator, and the moments updated in place: each pass over a large parameter
        // costs memory bandwidth, and this makes 7 passes where the plain formula makes 13.
        let denom_scale = -bc1 / (self.lr * bc2_sqrt);
        for ((p, m), v) in self.params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
            let g = p.grad();
            if !g.defined() {
                continue;
            }
            if self.weight_decay > 0.0 {
                let _ = p.g_mul_scalar_(1.0 - self.lr * self.weight_decay);
            }
            let _ = m.lerp_(&g, 1.0 - self.beta1);
            let _ = v.lerp_(&g.square(), 1.0 - self.beta2);
            let mut denom = v.sqrt();
            let _ = denom
                .g_add_scalar_(self.eps * bc2_sqrt)
                .g_mul_scalar_(denom_scale);
            let _ = p.addcdiv_(m, &denom);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Kind;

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

//! Adam with state we can save: tch's optimiser does not expose its moments, and a
//! checkpoint that drops them does not resume to the same numbers.

use tch::{Kind, Tensor};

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
        let bc2 = 1.0 - self.beta2.powi(self.t as i32);
        for ((p, m), v) in self.params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
            let g = p.grad();
            if !g.defined() {
                continue;
            }
            if self.weight_decay > 0.0 {
                let _ = p.g_mul_scalar_(1.0 - self.lr * self.weight_decay);
            }
            let _ = m
                .g_mul_scalar_(self.beta1)
                .g_add_(&(&g * (1.0 - self.beta1)));
            let _ = v
                .g_mul_scalar_(self.beta2)
                .g_add_(&(g.square() * (1.0 - self.beta2)));
            let denom = (v.sqrt() / bc2.sqrt()).g_add_scalar(self.eps);
            let update = (&*m / denom) * (self.lr / bc1);
            let _ = p.g_sub_(&update.to_kind(Kind::Float));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}

#[cfg(test)]
mod weight_decay_tests {
    use super::*;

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

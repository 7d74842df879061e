//! CQL(P)'s networks: the tanh-squashed Gaussian actor, the twin critics and their
//! Polyak-averaged targets (see the module docs of [`super`]).

use diffmorl_core::seed::splitmix64;
use diffmorl_nets::{Activation, Mlp, MlpConfig};
use tch::{nn, Kind, Tensor};

use super::CqlMeta;
use crate::MethodError;

/// Bounds of the actor's log-std (CQL repository, `d4rl/rlkit/torch/sac/policies.py`).
const LOG_STD_MIN: f64 = -5.0;
const LOG_STD_MAX: f64 = 2.0;
/// rlkit clamps the mean to this range when it scores data actions (BC warm-up).
const MEAN_BOUND: f64 = 9.0;
/// Data actions reach ±1 exactly (min-max normalisation); atanh needs them inside.
const ATANH_BOUND: f64 = 1.0 - 1e-6;

pub(super) fn actor_net(meta: &CqlMeta, p: nn::Path) -> Result<Mlp, MethodError> {
    let cfg = MlpConfig::new(
        super::policy_input(meta),
        meta.config.hidden.clone(),
        2 * meta.data.act_dim,
    )
    .with_activation(Activation::Relu);
    Ok(Mlp::new(&p, &cfg)?)
}

pub(super) fn critic_net(meta: &CqlMeta, p: nn::Path) -> Result<Mlp, MethodError> {
    let cfg = MlpConfig::new(
        super::policy_input(meta) + meta.data.act_dim,
        meta.config.hidden.clone(),
        1,
    )
    .with_activation(Activation::Relu);
    Ok(Mlp::new(&p, &cfg)?)
}

/// Mean and clamped log-std of π(·|s, ω) for inputs `[rows, obs + n_obj]`.
pub(super) fn mean_log_std(actor: &Mlp, input: &Tensor, act_dim: i64) -> (Tensor, Tensor) {
    let out = actor.forward(input, false);
    let mean = out.narrow(1, 0, act_dim);
    let log_std = out
        .narrow(1, act_dim, act_dim)
        .clamp(LOG_STD_MIN, LOG_STD_MAX);
    (mean, log_std)
}

/// log π of the squashed action tanh(u) given the pre-tanh value u = mean + std · ε:
/// the Gaussian log-density of u minus log |d tanh(u)/du| = 2 (log 2 − u − softplus(−2u)),
/// summed over action dimensions (`[rows]`).
pub(super) fn squashed_log_prob(eps: &Tensor, log_std: &Tensor, pre: &Tensor) -> Tensor {
    let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
    let gauss =
        (eps.square() * -0.5 - log_std - half_log_2pi).sum_dim_intlist(1, false, Kind::Float);
    let jacobian = ((-pre + std::f64::consts::LN_2) - (pre * -2.0).softplus()) * 2.0;
    gauss - jacobian.sum_dim_intlist(1, false, Kind::Float)
}

/// A reparameterised sample of π(·|input) with noise `eps` (`[rows, act_dim]`): the action
/// and its log-density.
pub(super) fn sample_policy(
    actor: &Mlp,
    input: &Tensor,
    eps: &Tensor,
    act_dim: i64,
) -> (Tensor, Tensor) {
    let (mean, log_std) = mean_log_std(actor, input, act_dim);
    let pre = &mean + log_std.exp() * eps;
    let logp = squashed_log_prob(eps, &log_std, &pre);
    (pre.tanh(), logp)
}

/// log π(a|input) of given actions in [−1, 1] (the BC warm-up's term).
pub(super) fn data_log_prob(actor: &Mlp, input: &Tensor, action: &Tensor, act_dim: i64) -> Tensor {
    let (mean, log_std) = mean_log_std(actor, input, act_dim);
    let mean = mean.clamp(-MEAN_BOUND, MEAN_BOUND);
    let pre = action.clamp(-ATANH_BOUND, ATANH_BOUND).atanh();
    let eps = (&pre - mean) / log_std.exp();
    squashed_log_prob(&eps, &log_std, &pre)
}

/// Q(input, action) as `[rows]`.
pub(super) fn q_value(q: &Mlp, input: &Tensor, action: &Tensor) -> Tensor {
    q.forward(&Tensor::cat(&[input, action], 1), false)
        .squeeze_dim(1)
}

/// Every network of a training run, in one var store under `actor`, `q1`, `q2`,
/// `q1_target`, `q2_target` and `log_alpha`.
pub(super) struct Nets {
    pub(super) actor: Mlp,
    pub(super) q1: Mlp,
    pub(super) q2: Mlp,
    pub(super) q1_target: Mlp,
    pub(super) q2_target: Mlp,
    pub(super) log_alpha: Tensor,
    /// (target variable, live variable) pairs for the Polyak update, by name.
    pub(super) target_pairs: Vec<(Tensor, Tensor)>,
}

pub(super) fn build_nets(meta: &CqlMeta, vs: &nn::VarStore) -> Result<Nets, MethodError> {
    let root = vs.root();
    let (actor, q1, q2, q1_target, q2_target) =
        diffmorl_nets::with_seeded_init(splitmix64(meta.config.train.seed), || {
            Ok::<_, MethodError>((
                actor_net(meta, &root / "actor")?,
                critic_net(meta, &root / "q1")?,
                critic_net(meta, &root / "q2")?,
                critic_net(meta, &root / "q1_target")?,
                critic_net(meta, &root / "q2_target")?,
            ))
        })?;
    let log_alpha = root.var("log_alpha", &[1], nn::Init::Const(0.0));
    let vars = vs.variables();
    let mut target_pairs = Vec::new();
    let mut names: Vec<&String> = vars.keys().collect();
    names.sort();
    for name in names {
        for (target, live) in [("q1_target.", "q1."), ("q2_target.", "q2.")] {
            if let Some(rest) = name.strip_prefix(target) {
                let source = vars.get(&format!("{live}{rest}")).ok_or_else(|| {
                    MethodError::Config(format!("target variable '{name}' has no source"))
                })?;
                target_pairs.push((vars[name].shallow_clone(), source.shallow_clone()));
            }
        }
    }
    let nets = Nets {
        actor,
        q1,
        q2,
        q1_target,
        q2_target,
        log_alpha,
        target_pairs,
    };
    // Targets start as copies of their critics (SimpleSAC's deepcopy).
    nets.polyak(1.0);
    Ok(nets)
}

impl Nets {
    /// target ← (1 − τ) target + τ live.
    pub(super) fn polyak(&self, tau: f64) {
        let _g = tch::no_grad_guard();
        for (target, live) in &self.target_pairs {
            let mixed = target * (1.0 - tau) + live * tau;
            target.shallow_clone().copy_(&mixed);
        }
    }
}

//! CQL(P)'s training: the transitions, one step of the three losses, and the run (see the
//! module docs of [`super`]).

use diffmorl_core::seed::splitmix64;
use diffmorl_core::SeedStream;
use diffmorl_data::fragments::{Batch, FragmentConfig, FragmentSampler, ReturnLabel};
use diffmorl_data::normaliser::Normaliser;
use diffmorl_data::Dataset;
use diffmorl_diffusion::NoiseRng;
use diffmorl_nets::optim::{trainable_by_name, Adam};
use diffmorl_nets::Mlp;
use diffmorl_train::checkpoint::{TrainOutcome, TrainProgress};
use diffmorl_train::{start_run, AdamRef, NoExtra, TrainRequest, TrainStep, Weights};
use tch::{nn, Device, Kind, Tensor};

use super::network::{build_nets, data_log_prob, q_value, sample_policy, Nets};
use super::{CqlConfig, ALGO};
use crate::MethodError;

/// An Adam over the variables of `vs` whose names start with one of `prefixes`, in name
/// order.
fn adam_over(vs: &nn::VarStore, prefixes: &[&str], lr: f64) -> Adam {
    Adam::new(trainable_by_name(vs, prefixes), lr)
}

/// Weight of each transition in the critic losses: 0 for a time-out without a next state
/// (row 1 padding and `done` 0), else 1.
pub(super) fn transition_weights(b: &Batch) -> Vec<f32> {
    (0..b.size)
        .map(|i| {
            let next_real = b.mask[i * 2 + 1] > 0.0;
            let terminal = b.done[i * 2] != 0.0;
            if next_real || terminal {
                1.0
            } else {
                0.0
            }
        })
        .collect()
}

/// The terms of one training step, for logging.
struct StepLosses {
    bellman: f64,
    critic: f64,
    actor: f64,
}

/// The optimisers of a run.
struct Optimisers {
    actor: Adam,
    critic: Adam,
    alpha: Adam,
}

#[allow(clippy::too_many_arguments)]
fn train_step(
    nets: &Nets,
    opt: &mut Optimisers,
    cfg: &CqlConfig,
    b: &Batch,
    step: usize,
    dims: (usize, usize, usize),
    device: Device,
) -> StepLosses {
    let (o, u, n) = dims;
    let (o, u, n) = (o as i64, u as i64, n as i64);
    let rows = b.size as i64;
    let x = Tensor::from_slice(&b.x)
        .view([rows, 2, o + u])
        .to_device(device);
    let w = Tensor::from_slice(&b.preference)
        .view([rows, n])
        .to_device(device);
    let reward = Tensor::from_slice(&b.reward)
        .view([rows, 2, n])
        .to_device(device)
        .select(1, 0);
    let done = Tensor::from_slice(&b.done)
        .view([rows, 2])
        .to_device(device)
        .select(1, 0);
    let weight = Tensor::from_slice(&transition_weights(b)).to_device(device);
    let weight_sum = weight.sum(Kind::Float).clamp_min(1.0);
    let row0 = x.select(1, 0);
    let s = row0.narrow(1, 0, o);
    let a = row0.narrow(1, o, u);
    let s_next = x.select(1, 1).narrow(1, 0, o);
    let sw = Tensor::cat(&[&s, &w], 1);
    let sw_next = Tensor::cat(&[&s_next, &w], 1);
    let r = (&reward * &w).sum_dim_intlist(1, false, Kind::Float);

    // Every random draw of the step from (seed, step): resume is bit-for-bit.
    let mut rng = NoiseRng::new(
        splitmix64(cfg.train.seed ^ splitmix64(step as u64 ^ 0xC0C1_C0C1)),
        device,
    );
    let big_n = cfg.cql_samples as i64;

    // 1. Temperature (rlkit updates it first; the actor loss then uses the new α).
    let (a_pi, logp_pi) = sample_policy(&nets.actor, &sw, &rng.normal(&[rows, u]), u);
    let target_entropy = -(u as f64);
    let alpha_loss = -(&nets.log_alpha * (logp_pi.detach() + target_entropy)).mean(Kind::Float);
    opt.alpha.zero_grad();
    alpha_loss.backward();
    opt.alpha.step();
    let alpha = nets.log_alpha.detach().exp();

    // 2. Actor.
    let actor_loss = if step < cfg.bc_warmup_steps {
        (&alpha * &logp_pi - data_log_prob(&nets.actor, &sw, &a, u)).mean(Kind::Float)
    } else {
        let q_pi = q_value(&nets.q1, &sw, &a_pi).minimum(&q_value(&nets.q2, &sw, &a_pi));
        (&alpha * &logp_pi - q_pi).mean(Kind::Float)
    };

    // 3. Critics: Bellman target and the penalty's sampled actions carry no gradient.
    let (target, cql_actions, cql_log_density) = tch::no_grad(|| {
        let (a_next, logp_next) = sample_policy(&nets.actor, &sw_next, &rng.normal(&[rows, u]), u);
        let mut q_next = q_value(&nets.q1_target, &sw_next, &a_next).minimum(&q_value(
            &nets.q2_target,
            &sw_next,
            &a_next,
        ));
        if !cfg.deterministic_backup {
            q_next -= &alpha * logp_next;
        }
        let target = &r + (1.0 - &done) * q_next * cfg.discount;
        // N copies of each state, sample-major within a state (as rlkit's repeat + view).
        let repeat = |t: &Tensor| {
            let d = t.size()[1];
            t.unsqueeze(1)
                .expand([rows, big_n, d], false)
                .reshape([rows * big_n, d])
        };
        let (sw_rep, sw_next_rep) = (repeat(&sw), repeat(&sw_next));
        let uniform = rng.uniform(&[rows * big_n, u]) * 2.0 - 1.0;
        let (a_cur, logp_cur) =
            sample_policy(&nets.actor, &sw_rep, &rng.normal(&[rows * big_n, u]), u);
        let (a_nxt, logp_nxt) = sample_policy(
            &nets.actor,
            &sw_next_rep,
            &rng.normal(&[rows * big_n, u]),
            u,
        );
        // Uniform density on [−1, 1]^u is 2^−u.
        let log_uniform = Tensor::full(
            [rows * big_n],
            -(u as f64) * std::f64::consts::LN_2,
            (Kind::Float, device),
        );
        let actions = Tensor::cat(&[uniform, a_cur, a_nxt], 0);
        let log_density = Tensor::cat(&[log_uniform, logp_cur, logp_nxt], 0);
        (target, actions, log_density)
    });
    let sw_rep3 = sw
        .unsqueeze(0)
        .unsqueeze(2)
        .expand([3, rows, big_n, o + n], false)
        .reshape([3 * rows * big_n, o + n]);
    let temp = cfg.cql_temperature;
    let critic_terms = |q: &Mlp| {
        let q_data = q_value(q, &sw, &a);
        let bellman = ((&q_data - &target).square() * &weight).sum(Kind::Float) / &weight_sum;
        // [3, B, N] → [B, 3N]: one log-sum-exp per state over all 3N importance samples.
        let q_samples = (q_value(q, &sw_rep3, &cql_actions) - &cql_log_density)
            .view([3, rows, big_n])
            .permute([1, 0, 2])
            .reshape([rows, 3 * big_n]);
        let lse = (q_samples / temp).logsumexp([1], false) * temp;
        let penalty = ((lse - &q_data) * &weight).sum(Kind::Float) / &weight_sum;
        (bellman, penalty)
    };
    let (bellman1, penalty1) = critic_terms(&nets.q1);
    let (bellman2, penalty2) = critic_terms(&nets.q2);
    let critic_loss = &bellman1 + &bellman2 + (penalty1 + penalty2) * cfg.cql_alpha;

    // The actor's loss also reaches the critics' gradients: cleared before theirs.
    opt.actor.zero_grad();
    actor_loss.backward();
    opt.critic.zero_grad();
    critic_loss.backward();
    opt.actor.step();
    opt.critic.step();
    nets.polyak(cfg.tau);
    StepLosses {
        bellman: ((bellman1 + bellman2) / 2.0).double_value(&[]),
        critic: critic_loss.double_value(&[]),
        actor: actor_loss.double_value(&[]),
    }
}

/// The sampler of CQL(P)'s transitions: horizon-2 fragments with row labels, so row 0
/// holds (s, a, r, done) and row 1's state is s'.
pub fn transition_sampler(
    dataset: &Dataset,
    norm: &Normaliser,
) -> Result<FragmentSampler, MethodError> {
    Ok(FragmentSampler::new(
        dataset,
        norm,
        FragmentConfig::new(2, ReturnLabel::Trajectory).with_row_labels(),
    )?)
}

/// The (augmented) batch of training step `step`: `batch_size` transitions drawn from
/// `(seed, step)`, followed by the augmentation's synthetic ones.
pub fn training_batch(cfg: &CqlConfig, sampler: &FragmentSampler, step: usize) -> Batch {
    let mut rng = SeedStream::new(cfg.train.seed, "cql-batch").rng(step as u64);
    cfg.data.augmentation.apply(
        sampler.sample(cfg.train.batch_size, &mut rng),
        step,
        &mut rng,
    )
}

/// Trains CQL(P) as `request` asks (see the module docs for the run directory and
/// resuming).
pub fn train(
    request: &TrainRequest<'_, CqlConfig>,
    on_progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, MethodError> {
    let (cfg, dataset, run_dir, device) = request.parts();
    let (previous, meta) = start_run(request, ALGO, |_, _| Ok::<_, MethodError>(NoExtra {}))?;
    let dims = (meta.data.obs_dim, meta.data.act_dim, meta.data.n_objectives);
    let sampler = transition_sampler(dataset, &meta.data.normaliser)?;
    let mut vs = nn::VarStore::new(device);
    let nets = build_nets(&meta, &vs)?;
    let mut opt = Optimisers {
        actor: adam_over(&vs, &["actor."], cfg.policy_lr),
        critic: adam_over(&vs, &["q1.", "q2."], cfg.critic_lr),
        alpha: adam_over(&vs, &["log_alpha"], cfg.policy_lr),
    };
    let adams: &mut [&mut Adam] = &mut [&mut opt.actor, &mut opt.critic, &mut opt.alpha];
    let schedule = diffmorl_train::restore(previous.as_ref(), request, &mut vs, adams)?;
    let mut learner = CqlStep {
        cfg,
        sampler,
        nets,
        vs,
        opt,
        dims,
        device,
    };
    diffmorl_train::fit(&mut learner, &meta, run_dir, schedule, on_progress)
}

/// CQL(P)'s optimisation step ([`train_step`]); it logs the Bellman error and checks the
/// critic and actor losses itself.
struct CqlStep<'a> {
    cfg: &'a CqlConfig,
    sampler: FragmentSampler,
    nets: Nets,
    vs: nn::VarStore,
    opt: Optimisers,
    dims: (usize, usize, usize),
    device: Device,
}

impl TrainStep for CqlStep<'_> {
    type Error = MethodError;

    fn step(&mut self, step: usize) -> Result<f64, MethodError> {
        let b = training_batch(self.cfg, &self.sampler, step);
        let l = train_step(
            &self.nets,
            &mut self.opt,
            self.cfg,
            &b,
            step,
            self.dims,
            self.device,
        );
        if !(l.critic.is_finite() && l.actor.is_finite()) {
            return Err(MethodError::Diverged(format!(
                "CQL losses are critic {} and actor {} at step {step}; lower critic_lr or policy_lr",
                l.critic, l.actor
            )));
        }
        Ok(l.bellman)
    }

    fn weights(&self) -> Weights<'_> {
        let groups = [&self.opt.actor, &self.opt.critic, &self.opt.alpha];
        let adam = Adam::merged(&groups, self.opt.actor.t);
        Weights {
            model: &self.vs,
            ema: None,
            adam: AdamRef::Owned(adam),
        }
    }
}

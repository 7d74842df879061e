//! Timing of the U-Net's forward pass and training step.
//!
//! Used by the `bench_unet` example and mirrored operation for operation by
//! `benchmarks/pytorch_unet.py`, so numbers from the two are comparable on the same machine.
//! (`diffmorl bench train` and `bench planner` time the whole training step, through the
//! learner's own `TrainStep`, and the whole planner instead.) The two figures:
//! * **forward**: batch [`BenchOptions::forward_batch`] (1002 = 501 preferences × 2 for the
//!   conditional and null passes of classifier-free guidance), under `no_grad`;
//! * **train step**: batch [`BenchOptions::train_batch`], a quarter of the rows with the return
//!   condition blocked, MSE against a random target, `zero_grad` + backward + Adam(2e-4) step.
//!
//! Inputs are drawn once before timing; each figure is the median (and the minimum) over
//! [`BenchOptions::reps`] timed calls after [`BenchOptions::warmup`] untimed ones. The minimum is
//! reported too because on a shared 2-core machine other processes make libtorch's OpenMP
//! threads wait for each other, which inflates single calls many times over; the minimum is the
//! better estimate of the network's own cost, the median of what a busy machine delivers.

use std::time::Instant;

use serde::{Deserialize, Serialize};
use tch::nn::{self, OptimizerConfig};
use tch::{Device, Kind, Tensor};

use crate::condition::Condition;
use crate::error::NetError;
use crate::unet::{TemporalUnet, UnetConfig};

/// What to time and how often.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchOptions {
    /// Batch of the timed forward pass.
    pub forward_batch: usize,
    /// Batch of the timed training step.
    pub train_batch: usize,
    /// Untimed calls before timing (allocator and oneDNN/cuDNN warm-up).
    pub warmup: usize,
    /// Timed calls; the median is reported.
    pub reps: usize,
    /// Where the network and data live.
    #[serde(skip, default = "default_device")]
    pub device: Device,
}

fn default_device() -> Device {
    Device::Cpu
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            forward_batch: 1002,
            train_batch: 256,
            warmup: 2,
            reps: 5,
            device: Device::Cpu,
        }
    }
}

/// Result of [`time_unet`]; times in milliseconds per call.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UnetTiming {
    /// Trainable parameters of the network.
    pub params: i64,
    /// Median forward time at `forward_batch`.
    pub forward_ms: f64,
    /// Fastest forward call.
    pub forward_min_ms: f64,
    /// Median training-step time at `train_batch`.
    pub train_step_ms: f64,
    /// Fastest training step.
    pub train_step_min_ms: f64,
    /// Batch of the forward pass.
    pub forward_batch: usize,
    /// Batch of the training step.
    pub train_batch: usize,
    /// libtorch intra-op threads during the measurement.
    pub threads: i32,
}

/// Random network inputs for a batch of `b` (x, t, condition with a quarter of returns blocked).
pub fn random_inputs(cfg: &UnetConfig, b: usize, device: Device) -> (Tensor, Tensor, Condition) {
    let (b, h, c, n) = (
        b as i64,
        cfg.horizon as i64,
        cfg.transition_dim as i64,
        cfg.n_objectives as i64,
    );
    let x = Tensor::randn([b, h, c], (Kind::Float, device));
    let t = Tensor::randint(20, [b], (Kind::Int64, device));
    let preference = Tensor::rand([b, n], (Kind::Float, device));
    let preference = &preference / preference.sum_dim_intlist(1, true, Kind::Float);
    let value = &preference * Tensor::rand([b, n], (Kind::Float, device));
    let value_mask = Tensor::rand([b], (Kind::Float, device))
        .ge(0.25)
        .to_kind(Kind::Float);
    (
        x,
        t,
        Condition {
            extra: Vec::new(),
            preference,
            value,
            value_mask,
        },
    )
}

fn sync(device: Device) {
    if let Device::Cuda(i) = device {
        tch::Cuda::synchronize(i as i64);
    }
}

/// (median, minimum) milliseconds per call of `f`.
fn time_ms(mut f: impl FnMut(), warmup: usize, reps: usize, device: Device) -> (f64, f64) {
    for _ in 0..warmup {
        f();
    }
    sync(device);
    let mut times: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let start = Instant::now();
            f();
            sync(device);
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    (times[times.len() / 2], times[0])
}

/// Builds a fresh network from `cfg` on `opts.device` and times its forward pass and training step.
pub fn time_unet(cfg: &UnetConfig, opts: &BenchOptions) -> Result<UnetTiming, NetError> {
    let vs = nn::VarStore::new(opts.device);
    let net = TemporalUnet::new(&vs.root(), cfg)?;
    let params = crate::num_parameters(&vs);

    let (x, t, cond) = random_inputs(cfg, opts.forward_batch, opts.device);
    net.check_inputs(&x, &t, &cond)?;
    let (forward_ms, forward_min_ms) = tch::no_grad(|| {
        time_ms(
            || drop(net.forward(&x, &t, &cond)),
            opts.warmup,
            opts.reps,
            opts.device,
        )
    });

    let (x, t, cond) = random_inputs(cfg, opts.train_batch, opts.device);
    let target = Tensor::randn_like(&x);
    let mut opt = nn::Adam::default().build(&vs, 2e-4)?;
    let (train_step_ms, train_step_min_ms) = time_ms(
        || {
            let loss = net
                .forward(&x, &t, &cond)
                .mse_loss(&target, tch::Reduction::Mean);
            opt.zero_grad();
            loss.backward();
            opt.step();
        },
        opts.warmup,
        opts.reps,
        opts.device,
    );
    Ok(UnetTiming {
        params,
        forward_ms,
        forward_min_ms,
        train_step_ms,
        train_step_min_ms,
        forward_batch: opts.forward_batch,
        train_batch: opts.train_batch,
        threads: tch::get_num_threads(),
    })
}

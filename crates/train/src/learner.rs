//! The one training loop: every method's `train` builds its networks and data, restores
//! a checkpoint with [`restore`], and hands a [`TrainStep`] to [`fit`], which runs the
//! steps, checks the loss, logs it, reports progress and writes checkpoints (with the
//! loss log beside them) on one schedule. A resumed run continues at its checkpoint's
//! step with the same per-step seeds, so it reproduces an uninterrupted one bit for bit.

use std::collections::BTreeMap;
use std::ops::Deref;
use std::path::Path;

use diffmorl_nets::optim::Adam;
use serde::Serialize;
use tch::nn::VarStore;
use tch::{Device, Tensor};

use crate::checkpoint::{
    self, Checkpoint, CheckpointError, CheckpointParts, LossLog, TrainOutcome, TrainProgress,
};
use crate::run::{MethodConfig, TrainRequest};

/// The optimiser state a checkpoint holds: the algorithm's own Adam, or one built for the
/// checkpoint from several (CQL(P)'s actor, critic and temperature; MODULI's phases).
pub enum AdamRef<'a> {
    /// The algorithm's only optimiser.
    Borrowed(&'a Adam),
    /// Several optimisers merged for the checkpoint.
    Owned(Adam),
}

impl Deref for AdamRef<'_> {
    type Target = Adam;
    fn deref(&self) -> &Adam {
        match self {
            AdamRef::Borrowed(a) => a,
            AdamRef::Owned(a) => a,
        }
    }
}

/// A logged loss that is not finite; each method's error type converts it into its own
/// divergence variant.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct Diverged(pub String);

/// What goes into a checkpoint besides the step and the metadata.
pub struct Weights<'a> {
    /// Live weights (every network of the method, by variable name).
    pub model: &'a VarStore,
    /// The exponential average, for methods that plan with one.
    pub ema: Option<&'a BTreeMap<String, Tensor>>,
    /// Optimiser moments.
    pub adam: AdamRef<'a>,
}

impl<'a> Weights<'a> {
    /// One store and one optimiser, no average.
    pub fn plain(model: &'a VarStore, adam: &'a Adam) -> Self {
        Self {
            model,
            ema: None,
            adam: AdamRef::Borrowed(adam),
        }
    }

    /// One store, its exponential average and optimiser state `adam`.
    pub fn with_ema(
        model: &'a VarStore,
        ema: &'a BTreeMap<String, Tensor>,
        adam: AdamRef<'a>,
    ) -> Self {
        Self {
            model,
            ema: Some(ema),
            adam,
        }
    }
}

/// One algorithm's training state as the loop sees it.
pub trait TrainStep {
    /// The algorithm's error type.
    type Error: From<CheckpointError> + From<Diverged>;

    /// Runs optimisation step `step` (0-based; the same step of a resumed run draws the
    /// same batch and noise) and returns the loss to log. A step with several losses
    /// checks the ones not logged itself and returns its divergence error.
    fn step(&mut self, step: usize) -> Result<f64, Self::Error>;

    /// The weights and optimiser state to checkpoint now.
    fn weights(&self) -> Weights<'_>;
}

/// Where a run starts and ends and how often it logs and checkpoints.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// First step to run (the checkpoint's step when resuming, else 0).
    pub start: usize,
    /// Steps of the whole run.
    pub total: usize,
    /// Mean loss logged every this many steps.
    pub log_every: usize,
    /// Checkpoint every this many steps (and after the last).
    pub checkpoint_every: usize,
    /// The loss log of the steps before `start` (from [`restore`]).
    pub history: Vec<(usize, f64)>,
}

impl Schedule {
    /// A new run of `total` steps (start 0, no history; [`restore`] moves the start).
    pub fn new(total: usize, log_every: usize, checkpoint_every: usize) -> Self {
        Self {
            start: 0,
            total,
            log_every,
            checkpoint_every,
            history: Vec::new(),
        }
    }
}

/// The name of a variable of `store` with a NaN or infinite value, if there is one.
fn non_finite_variable(store: &VarStore) -> Option<String> {
    let _guard = tch::no_grad_guard();
    let mut variables: Vec<(String, Tensor)> = store.variables().into_iter().collect();
    variables.sort_by(|a, b| a.0.cmp(&b.0));
    variables
        .into_iter()
        .find(|(_, t)| t.isfinite().all().int64_value(&[]) == 0)
        .map(|(name, _)| name)
}

/// Runs `learner` from `schedule.start` to `schedule.total` in `run_dir`, writing
/// checkpoints with `meta` (see [`crate::checkpoint`] for the layout).
pub fn fit<S: TrainStep, M: Serialize>(
    learner: &mut S,
    meta: &M,
    run_dir: &Path,
    schedule: Schedule,
    on_progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, S::Error> {
    let Schedule {
        start,
        total,
        log_every,
        checkpoint_every,
        history,
    } = schedule;
    let mut log = LossLog::new(history, start, total, log_every);
    for step in start..total {
        let loss = learner.step(step)?;
        if !loss.is_finite() {
            return Err(Diverged(format!(
                "loss is {loss} at step {step}; lower learning_rate"
            ))
            .into());
        }
        let done = step + 1;
        log.record(done, loss, on_progress);
        if log.checkpoint_due(done, checkpoint_every) {
            let w = learner.weights();
            // A finite loss can still leave non-finite weights (a step too large); such a
            // checkpoint could never be evaluated, so it is not written.
            if let Some(name) = non_finite_variable(w.model) {
                return Err(Diverged(format!(
                    "weight '{name}' is not finite after step {done}; lower learning_rate"
                ))
                .into());
            }
            log.save_checkpoint(
                run_dir,
                &CheckpointParts {
                    step: done,
                    meta,
                    model: w.model,
                    ema: w.ema,
                    adam: &w.adam,
                },
            )?;
        }
    }
    Ok(log.finish())
}

/// The resume head: loads `previous`'s live weights into `vs` and its moments into each
/// of `adams`, and returns the run's schedule ([`MethodConfig::schedule`] of the request's
/// configuration) starting at the checkpoint's step with its loss history (from step 0
/// for a new run). Methods with an average load it (`previous.load_into("ema", …)`)
/// before this call, since the average is built from the store's weights.
pub fn restore<C: MethodConfig, M>(
    previous: Option<&Checkpoint<M>>,
    request: &TrainRequest<'_, C>,
    vs: &mut VarStore,
    adams: &mut [&mut Adam],
) -> Result<Schedule, CheckpointError> {
    let schedule = request.config.schedule();
    restore_from(
        previous,
        request.run_dir,
        vs,
        adams,
        request.device,
        schedule,
    )
}

/// [`restore`] with the schedule given.
fn restore_from<M>(
    previous: Option<&Checkpoint<M>>,
    run_dir: &Path,
    vs: &mut VarStore,
    adams: &mut [&mut Adam],
    device: Device,
    schedule: Schedule,
) -> Result<Schedule, CheckpointError> {
    let Some(p) = previous else {
        return Ok(schedule);
    };
    p.load_into("model", vs)?;
    for adam in adams.iter_mut() {
        checkpoint::restore_adam(p, adam, device)?;
    }
    Ok(Schedule {
        start: p.step,
        history: checkpoint::read_log(run_dir, p.step),
        ..schedule
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    /// Fits w to 3 by gradient descent on (w − 3)²; `poison` makes one step's loss NaN.
    struct Quadratic {
        vs: VarStore,
        w: Tensor,
        adam: Adam,
        poison: Option<usize>,
        seen: Vec<usize>,
    }

    impl Quadratic {
        fn new(poison: Option<usize>) -> Self {
            let vs = VarStore::new(Device::Cpu);
            let w = vs.root().zeros("w", &[1]);
            let adam = Adam::new(vec![("w".to_string(), w.shallow_clone())], 0.1);
            Self {
                vs,
                w,
                adam,
                poison,
                seen: Vec::new(),
            }
        }
    }

    #[derive(Debug, thiserror::Error)]
    enum QuadraticError {
        #[error(transparent)]
        Checkpoint(#[from] CheckpointError),
        #[error("diverged: {0}")]
        Diverged(#[from] Diverged),
    }

    impl TrainStep for Quadratic {
        type Error = QuadraticError;
        fn step(&mut self, step: usize) -> Result<f64, QuadraticError> {
            self.seen.push(step);
            let loss = (&self.w - 3.0).square().sum(Kind::Float);
            self.adam.zero_grad();
            loss.backward();
            self.adam.step();
            if self.poison == Some(step) {
                return Ok(f64::NAN);
            }
            Ok(loss.double_value(&[]))
        }
        fn weights(&self) -> Weights<'_> {
            Weights::plain(&self.vs, &self.adam)
        }
    }

    fn schedule(total: usize) -> Schedule {
        Schedule::new(total, 2, 3)
    }

    #[test]
    fn a_run_stopped_and_resumed_equals_one_run_through() {
        let dir = tempfile::tempdir().unwrap();
        let meta = serde_json::json!({"algo": "quadratic"});
        let (one, two) = (dir.path().join("one"), dir.path().join("two"));
        std::fs::create_dir_all(&one).unwrap();
        std::fs::create_dir_all(&two).unwrap();
        let mut through = Quadratic::new(None);
        let full = fit(&mut through, &meta, &one, schedule(10), &mut |_| {}).unwrap();
        // Stop after 6 steps (a checkpoint falls on 6), then resume from the checkpoint.
        let mut first = Quadratic::new(None);
        fit(&mut first, &meta, &two, schedule(6), &mut |_| {}).unwrap();
        let ckpt: Checkpoint<serde_json::Value> = Checkpoint::load(&two).unwrap();
        let mut resumed = Quadratic::new(None);
        let rest_schedule = restore_from(
            Some(&ckpt),
            &two,
            &mut resumed.vs,
            &mut [&mut resumed.adam],
            Device::Cpu,
            schedule(10),
        )
        .unwrap();
        assert_eq!(rest_schedule.start, 6);
        assert_eq!(rest_schedule.history, checkpoint::read_log(&two, 6));
        let rest = fit(&mut resumed, &meta, &two, rest_schedule, &mut |_| {}).unwrap();
        assert_eq!(resumed.seen, (6..10).collect::<Vec<_>>());
        assert_eq!(rest.step, 10);
        assert_eq!(rest.history, full.history);
        assert_eq!(
            Vec::<f32>::try_from(&resumed.w).unwrap(),
            Vec::<f32>::try_from(&through.w).unwrap()
        );
        assert_eq!(
            checkpoint::read_log(&one, 10),
            checkpoint::read_log(&two, 10)
        );
        // The JSON-lines log was rewritten from the same history: no step twice.
        let jsonl =
            |d: &std::path::Path| std::fs::read_to_string(d.join("train_log.jsonl")).unwrap();
        assert_eq!(jsonl(&two), jsonl(&one));
        let steps: Vec<u64> = jsonl(&two)
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["global_step"]
                    .as_u64()
                    .unwrap()
            })
            .collect();
        assert_eq!(steps, vec![2, 4, 6, 8, 10]);
    }

    #[test]
    fn a_non_finite_loss_stops_the_run_with_the_algorithms_error_and_no_checkpoint_after_it() {
        let dir = tempfile::tempdir().unwrap();
        let meta = serde_json::json!({"algo": "quadratic"});
        let mut q = Quadratic::new(Some(4));
        let e = fit(&mut q, &meta, dir.path(), schedule(10), &mut |_| {})
            .unwrap_err()
            .to_string();
        assert_eq!(e, "diverged: loss is NaN at step 4; lower learning_rate");
        let ckpt: Checkpoint<serde_json::Value> = Checkpoint::load(dir.path()).unwrap();
        assert_eq!(
            ckpt.step, 3,
            "the last checkpoint is the one before the bad step"
        );
    }

    #[test]
    fn progress_is_reported_per_log_window_and_at_the_end() {
        let dir = tempfile::tempdir().unwrap();
        let mut steps = Vec::new();
        fit(
            &mut Quadratic::new(None),
            &serde_json::json!({}),
            dir.path(),
            schedule(5),
            &mut |p| steps.push((p.step, p.total)),
        )
        .unwrap();
        assert_eq!(steps, vec![(2, 5), (4, 5), (5, 5)]);
    }
}

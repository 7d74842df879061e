//! A method whose training and loading are plain functions of its crate (`train(&cfg,
//! dataset, name, run_dir, resume, device, progress)` and `load(run, device)`), without
//! sampler settings: the shape of MODT(P), CQL(P) and MODULI. Each of those is one
//! `static` of [`StandardMethod`] in its own file.

use std::path::Path;

use diffmorl_core::config::RunConfig;
use diffmorl_data::{Dataset, TrainingData};
use diffmorl_eval::Agent;
use diffmorl_train::checkpoint::{TrainOutcome, TrainProgress};
use tch::Device;

use crate::method::{refuse_sampling, resolve, resolve_json, Method, OpenedRun, TrainRequest};
use crate::runs::{ConfigChoice, SamplingOverrides};
use crate::ExperimentError;

/// The crate function that trains a method with configuration `C`.
pub type TrainFn<C, E> = fn(
    &C,
    &Dataset,
    &str,
    &Path,
    bool,
    Device,
    &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, E>;

/// The function that opens a run directory as an agent and its training data.
pub type LoadFn<E> = fn(&Path, Device) -> Result<(Box<dyn Agent>, TrainingData), E>;

/// A method given by its names and its crate's two functions.
pub struct StandardMethod<C: 'static, E: 'static> {
    /// `--algo` name.
    pub name: &'static str,
    /// Table label.
    pub label: &'static str,
    /// Trains.
    pub train: TrainFn<C, E>,
    /// Opens a run.
    pub load: LoadFn<E>,
}

impl<C, E> Method for StandardMethod<C, E>
where
    C: RunConfig + 'static,
    E: 'static,
    ExperimentError: From<C::Error> + From<E>,
{
    fn name(&self) -> &'static str {
        self.name
    }

    fn label(&self) -> &'static str {
        self.label
    }

    fn resolve_config(&self, choice: &ConfigChoice) -> Result<serde_json::Value, ExperimentError> {
        resolve_json::<C>(choice)
    }

    fn train(
        &self,
        r: &TrainRequest<'_>,
        on_progress: &mut dyn FnMut(&TrainProgress),
    ) -> Result<TrainOutcome, ExperimentError> {
        let cfg: C = resolve(r.config)?;
        Ok((self.train)(
            &cfg,
            r.dataset,
            r.dataset_name,
            r.run_dir,
            r.resume,
            r.device,
            on_progress,
        )?)
    }

    fn load(
        &self,
        run: &Path,
        device: Device,
        sampling: &SamplingOverrides,
    ) -> Result<OpenedRun, ExperimentError> {
        refuse_sampling(self, run, sampling)?;
        let (agent, data) = (self.load)(run, device)?;
        Ok(OpenedRun {
            agent,
            data,
            sampling: serde_json::Value::Null,
        })
    }
}

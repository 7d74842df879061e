//! A method given by its crate's two functions, `train(&request, progress)` and a loader: the shape of every method here, so each is
//! one `static` of [`MethodFns`] in its own file.

use std::path::Path;

use diffmorl_core::config::RunConfig;
use diffmorl_data::TrainingData;
use diffmorl_eval::Agent;
use diffmorl_train::checkpoint::{TrainOutcome, TrainProgress};
use diffmorl_train::MethodError;
use tch::Device;

use crate::method::{refuse_sampling, resolve, resolve_json, Method, OpenedRun, TrainRequest};
use crate::runs::{ConfigChoice, SamplingOverrides};
use crate::ExperimentError;

/// The crate function that trains a method with configuration `C` (every method fails
/// with the one [`MethodError`]).
pub type TrainFn<C> = fn(
    &diffmorl_train::TrainRequest<'_, C>,
    &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, MethodError>;

/// The function that opens a run directory, with the sampler settings to apply.
pub type LoadFn = fn(&Path, Device, &SamplingOverrides) -> Result<OpenedRun, ExperimentError>;

/// A method given by its names and its crate's functions.
pub struct MethodFns<C: 'static> {
    /// `--algo` name.
    pub name: &'static str,
    /// Table label.
    pub label: &'static str,
    /// Whether it has sampler settings that `eval --sampler/--steps/--guidance/
    /// --temperature` may replace (others refuse them).
    pub has_sampler: bool,
    /// Its [`Method::sampling_keys`].
    pub sampling_keys: &'static [&'static str],
    /// Trains.
    pub train: TrainFn<C>,
    /// Opens a run.
    pub load: LoadFn,
}

/// A run opened as `agent` trained on `data`, without sampler settings to record.
pub fn opened<A: Agent + 'static>(agent: A, data: TrainingData) -> OpenedRun {
    OpenedRun {
        data,
        agent: Box::new(agent),
        sampling: serde_json::Value::Null,
    }
}

impl<C> Method for MethodFns<C>
where
    C: RunConfig + 'static,
    ExperimentError: From<C::Error>,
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

    fn footprint(
        &self,
        choice: &ConfigChoice,
        task: &diffmorl_core::memory::TaskShape,
    ) -> Result<diffmorl_core::memory::Footprint, ExperimentError> {
        Ok(resolve::<C>(choice)?.footprint(task))
    }

    fn train(
        &self,
        r: &TrainRequest<'_>,
        on_progress: &mut dyn FnMut(&TrainProgress),
    ) -> Result<TrainOutcome, ExperimentError> {
        let cfg: C = resolve(r.config)?;
        Ok((self.train)(&r.with_config(&cfg), on_progress)?)
    }

    fn sampling_keys(&self) -> &'static [&'static str] {
        self.sampling_keys
    }

    fn load(
        &self,
        run: &Path,
        device: Device,
        sampling: &SamplingOverrides,
    ) -> Result<OpenedRun, ExperimentError> {
        if !self.has_sampler {
            refuse_sampling(self, run, sampling)?;
        }
        (self.load)(run, device, sampling)
    }
}

//! DiffMORL, the paper's planner (`diffmorl_planner`): the only method with sampler
//! settings to replace at evaluation.

use std::path::Path;

use diffmorl_planner::{DiffmorlPlanner, PlannerConfig};
use diffmorl_train::checkpoint::{TrainOutcome, TrainProgress};
use tch::Device;

use crate::method::{resolve, resolve_json, Method, OpenedRun, TrainRequest};
use crate::runs::{ConfigChoice, SamplingOverrides};
use crate::ExperimentError;

/// DiffMORL (`--algo diffmorl`).
pub struct Diffmorl;

impl Method for Diffmorl {
    fn name(&self) -> &'static str {
        "diffmorl"
    }

    fn label(&self) -> &'static str {
        "DiffMORL"
    }

    fn resolve_config(&self, choice: &ConfigChoice) -> Result<serde_json::Value, ExperimentError> {
        resolve_json::<PlannerConfig>(choice)
    }

    fn train(
        &self,
        r: &TrainRequest<'_>,
        on_progress: &mut dyn FnMut(&TrainProgress),
    ) -> Result<TrainOutcome, ExperimentError> {
        let cfg: PlannerConfig = resolve(r.config)?;
        Ok(diffmorl_planner::train(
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
        let mut planner = DiffmorlPlanner::load(run, device)?;
        planner.set_sampling(sampling.sampler()?, sampling.guidance, sampling.temperature)?;
        let recorded = serde_json::to_value(planner.sampling())
            .map_err(|e| ExperimentError::Other(e.to_string()))?;
        Ok(OpenedRun {
            data: planner.meta().data.clone(),
            agent: Box::new(planner),
            sampling: recorded,
        })
    }
}

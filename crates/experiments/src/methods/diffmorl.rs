//! DiffMORL, the paper's planner (`diffmorl_planner`): the only method with sampler
//! settings to replace at evaluation.

use diffmorl_planner::{DiffmorlPlanner, PlannerConfig, PlannerError};

use super::fns::MethodFns;
use crate::method::OpenedRun;
use crate::ExperimentError;

/// DiffMORL (`--algo diffmorl`).
pub static DIFFMORL: MethodFns<PlannerConfig, PlannerError> = MethodFns {
    name: "diffmorl",
    label: "DiffMORL",
    has_sampler: true,
    sampling_keys: &["guidance", "temperature"],
    train: diffmorl_planner::train,
    load: |run, device, sampling| {
        let mut planner = DiffmorlPlanner::load(run, device)?;
        planner.set_sampling(sampling.sampler()?, sampling.guidance, sampling.temperature)?;
        let recorded = serde_json::to_value(planner.sampling())
            .map_err(|e| ExperimentError::Invalid(e.to_string()))?;
        Ok(OpenedRun {
            data: planner.meta().data.clone(),
            agent: Box::new(planner),
            sampling: recorded,
        })
    },
};

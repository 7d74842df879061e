//! DiffMORL, the paper's planner (`diffmorl_planner`): the only method with sampler
//! settings to replace at evaluation.

use diffmorl_planner::{DiffmorlPlanner, PlannerConfig};

use super::fns::MethodFns;
use crate::method::OpenedRun;

/// DiffMORL (`--algo diffmorl`).
pub static DIFFMORL: MethodFns<PlannerConfig> = MethodFns {
    name: "diffmorl",
    label: "DiffMORL",
    has_sampler: true,
    sampling_keys: &["guidance", "temperature", "return_target", "support"],
    train: diffmorl_planner::train,
    load: |run, device, sampling| {
        let mut planner = DiffmorlPlanner::load(run, device)?;
        planner.set_sampling(sampling.sampler()?, sampling.guidance, sampling.temperature)?;
        planner.set_conditioning(sampling.return_target, sampling.support);
        if let Some(note) = planner.support_note() {
            eprintln!("{}: {note}", run.display());
        }
        let mut recorded = serde_json::to_value(planner.sampling()).expect("plain data");
        // The conditioning keys are recorded only where they are not the paper's, as in
        // `config.json`, so that evaluations recorded before they existed compare equal.
        let (target, support) = planner.conditioning();
        if !target.is_unit() {
            recorded["return_target"] = serde_json::to_value(target).expect("plain data");
        }
        if !support.is_extrapolate() {
            recorded["support"] = serde_json::to_value(support).expect("plain data");
        }
        Ok(OpenedRun {
            data: planner.meta().data.clone(),
            agent: Box::new(planner),
            sampling: recorded,
        })
    },
};

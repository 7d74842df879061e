//! BC(P) and MORvS(P): PEDA's MLP policies, one mechanism with a parameter
//! ([`PolicyKind`]), registered as two methods.

use std::path::Path;

use diffmorl_baselines::mlp_policy::{self, MlpPolicy, MlpPolicyConfig, PolicyKind};
use diffmorl_train::checkpoint::{TrainOutcome, TrainProgress};
use tch::Device;

use crate::method::{refuse_sampling, resolve, resolve_json, Method, OpenedRun, TrainRequest};
use crate::runs::{ConfigChoice, SamplingOverrides};
use crate::ExperimentError;

/// An MLP policy of one [`PolicyKind`].
pub struct MlpPolicyMethod {
    kind: PolicyKind,
    label: &'static str,
}

/// BC(P) (`--algo bc`): behaviour cloning conditioned on the preference.
pub static BC: MlpPolicyMethod = MlpPolicyMethod {
    kind: PolicyKind::Bc,
    label: "BC(P)",
};

/// MORvS(P) (`--algo morvs`): BC(P) also conditioned on the weighted return-to-go.
pub static MORVS: MlpPolicyMethod = MlpPolicyMethod {
    kind: PolicyKind::Rvs,
    label: "MORvS(P)",
};

impl Method for MlpPolicyMethod {
    fn name(&self) -> &'static str {
        self.kind.algo()
    }

    fn label(&self) -> &'static str {
        self.label
    }

    fn resolve_config(&self, choice: &ConfigChoice) -> Result<serde_json::Value, ExperimentError> {
        resolve_json::<MlpPolicyConfig>(choice)
    }

    fn train(
        &self,
        r: &TrainRequest<'_>,
        on_progress: &mut dyn FnMut(&TrainProgress),
    ) -> Result<TrainOutcome, ExperimentError> {
        let cfg: MlpPolicyConfig = resolve(r.config)?;
        Ok(mlp_policy::train(
            self.kind,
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
        let p = MlpPolicy::load(run, device)?;
        Ok(OpenedRun {
            data: p.meta().data.clone(),
            agent: Box::new(p),
            sampling: serde_json::Value::Null,
        })
    }
}

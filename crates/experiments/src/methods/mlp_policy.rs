//! BC(P) and MORvS(P): PEDA's MLP policies, one mechanism with a parameter
//! ([`PolicyKind`]), registered as methods; and BC without the preference, the sanity
//! baseline.

use diffmorl_baselines::mlp_policy::{self, MlpPolicy, MlpPolicyConfig, PolicyKind};
use diffmorl_baselines::BaselineError;

use super::fns::{opened, MethodFns};

/// BC(P) (`--algo bc`): behaviour cloning conditioned on the preference.
pub static BC: MethodFns<MlpPolicyConfig, BaselineError> = MethodFns {
    name: "bc",
    label: "BC(P)",
    has_sampler: false,
    train: |cfg, data, name, run, resume, device, progress| {
        mlp_policy::train(
            PolicyKind::Bc,
            cfg,
            data,
            name,
            run,
            resume,
            device,
            progress,
        )
    },
    load: load_mlp_policy,
};

/// MORvS(P) (`--algo morvs`): BC(P) also conditioned on the weighted return-to-go.
pub static MORVS: MethodFns<MlpPolicyConfig, BaselineError> = MethodFns {
    name: "morvs",
    label: "MORvS(P)",
    has_sampler: false,
    train: |cfg, data, name, run, resume, device, progress| {
        mlp_policy::train(
            PolicyKind::Rvs,
            cfg,
            data,
            name,
            run,
            resume,
            device,
            progress,
        )
    },
    load: load_mlp_policy,
};

/// BC (`--algo bc-plain`): behaviour cloning that does not see the preference, the
/// sanity baseline a preference-conditioned method must beat.
pub static BC_PLAIN: MethodFns<MlpPolicyConfig, BaselineError> = MethodFns {
    name: "bc-plain",
    label: "BC (no ω)",
    has_sampler: false,
    train: |cfg, data, name, run, resume, device, progress| {
        mlp_policy::train(
            PolicyKind::Plain,
            cfg,
            data,
            name,
            run,
            resume,
            device,
            progress,
        )
    },
    load: load_mlp_policy,
};

/// Any kind: the checkpoint records which.
fn load_mlp_policy(
    run: &std::path::Path,
    device: tch::Device,
    _: &crate::runs::SamplingOverrides,
) -> Result<crate::method::OpenedRun, crate::ExperimentError> {
    let p = MlpPolicy::load(run, device)?;
    let data = p.meta().data.clone();
    Ok(opened(p, data))
}

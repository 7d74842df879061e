//! BC(P) and MORvS(P): PEDA's MLP policies, one mechanism with a parameter
//! ([`PolicyKind`]), registered as methods; and BC without the preference, the sanity
//! baseline.

use diffmorl_baselines::mlp_policy::{self, MlpPolicy, MlpPolicyConfig, PolicyKind};
use diffmorl_train::checkpoint::{TrainOutcome, TrainProgress};
use diffmorl_train::MethodError;
use diffmorl_train::TrainRequest;

use super::fns::{opened, MethodFns};

/// BC(P) (`--algo bc`): behaviour cloning conditioned on the preference.
pub static BC: MethodFns<MlpPolicyConfig> = of_kind::<{ PolicyKind::Bc as u8 }>("BC(P)");

/// MORvS(P) (`--algo morvs`): BC(P) also conditioned on the weighted return-to-go.
pub static MORVS: MethodFns<MlpPolicyConfig> = of_kind::<{ PolicyKind::Rvs as u8 }>("MORvS(P)");

/// BC (`--algo bc-plain`): behaviour cloning that does not see the preference, the
/// sanity baseline a preference-conditioned method must beat.
pub static BC_PLAIN: MethodFns<MlpPolicyConfig> =
    of_kind::<{ PolicyKind::Plain as u8 }>("BC (no ω)");

/// The method of the kind whose discriminant is `K` (`PolicyKind::Bc as u8`) under the
/// table label `label`.
const fn of_kind<const K: u8>(label: &'static str) -> MethodFns<MlpPolicyConfig> {
    MethodFns {
        name: PolicyKind::from_discriminant(K).algo(),
        label,
        has_sampler: false,
        sampling_keys: &[],
        train: train_kind::<K>,
        load: load_mlp_policy,
    }
}

fn train_kind<const K: u8>(
    request: &TrainRequest<'_, MlpPolicyConfig>,
    progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, MethodError> {
    mlp_policy::train(PolicyKind::from_discriminant(K), request, progress)
}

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

//! What the planner's test files share: MO-LQR data from its behaviour policy.

use diffmorl_collect::{collect, CollectConfig};
use diffmorl_core::{PreferenceBounds, PreferenceSampler, SamplerKind};
use diffmorl_data::Dataset;

/// The task of these tests, whose optimum is known exactly.
pub const ENV: &str = "MO-LQR-2obj";

/// `n` trajectories of the behaviour policy with action noise `noise`, preferences from
/// `kind` within `bounds`.
pub fn lqr_data(
    n: usize,
    noise: f64,
    seed: u64,
    kind: SamplerKind,
    bounds: PreferenceBounds,
) -> Dataset {
    let sampler = PreferenceSampler::new(kind, bounds).unwrap();
    let policy = diffmorl_envs::behaviour_policy(ENV, noise).unwrap();
    collect(
        &CollectConfig::new(ENV, n, seed, sampler),
        policy.as_ref(),
        None,
        &|_| {},
    )
    .unwrap()
}

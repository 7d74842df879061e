//! Every baseline refuses, by key, the configuration values serde reads but training or
//! sampling cannot use: a negative mixup λ0 (an empty λ range) or a huge one, and MODULI's
//! guidance or temperature beyond what the sampler's float32 arithmetic can hold.

use diffmorl_baselines::{
    cql::CqlConfig, mlp_policy::MlpPolicyConfig, modt::ModtConfig, moduli::ModuliConfig,
};
use diffmorl_core::config::RunConfig;

/// `C`'s defaults with `sets` applied are refused, and the error names `key`.
fn refused<C: RunConfig + Default>(sets: &[&str], key: &str)
where
    C::Error: std::fmt::Display,
{
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let e = match C::default().with_overrides(&sets) {
        Ok(_) => panic!("{sets:?} was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains(key), "{sets:?}: {e}");
}

#[test]
fn every_baseline_refuses_a_mixup_lambda0_out_of_range() {
    for set in ["augmentation.lambda0=-3", "augmentation.lambda0=1e9"] {
        let mixup = ["augmentation.kind=mixup", set];
        refused::<MlpPolicyConfig>(&mixup, "augmentation.lambda0");
        refused::<CqlConfig>(&mixup, "augmentation.lambda0");
        refused::<ModtConfig>(&mixup, "augmentation.lambda0");
        refused::<ModuliConfig>(&mixup, "augmentation.lambda0");
    }
}

#[test]
fn moduli_refuses_guidance_and_temperature_out_of_range() {
    refused::<ModuliConfig>(&["guidance=1e300"], "guidance");
    refused::<ModuliConfig>(&["temperature=1e30"], "temperature");
    ModuliConfig::default()
        .with_overrides(&["guidance=3".to_string(), "temperature=1".to_string()])
        .unwrap();
}

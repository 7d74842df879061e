//! Every baseline refuses, by key, the configuration values serde reads but training or
//! sampling cannot use: a negative mixup λ0 (an empty λ range) or a huge one, and MODULI's
//! guidance or temperature beyond what the sampler's float32 arithmetic can hold.

use diffmorl_baselines::{
    cql::CqlConfig, mlp_policy::MlpPolicyConfig, modt::ModtConfig, moduli::ModuliConfig,
};
use diffmorl_core::config::RunConfig;

fn refused<C: RunConfig + Default>(set: &str, key: &str)
where
    C::Error: std::fmt::Display,
{
    let e = match C::default().with_overrides(&[set.to_string()]) {
        Ok(_) => panic!("{set} was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains(key), "{set}: {e}");
}

#[test]
fn every_baseline_refuses_a_mixup_lambda0_out_of_range() {
    for set in ["augmentation.lambda0=-3", "augmentation.lambda0=1e9"] {
        let mixup = ["augmentation.kind=mixup".to_string(), set.to_string()];
        for e in [
            MlpPolicyConfig::default()
                .with_overrides(&mixup)
                .err()
                .map(|e| e.to_string()),
            CqlConfig::default()
                .with_overrides(&mixup)
                .err()
                .map(|e| e.to_string()),
            ModtConfig::default()
                .with_overrides(&mixup)
                .err()
                .map(|e| e.to_string()),
            ModuliConfig::default()
                .with_overrides(&mixup)
                .err()
                .map(|e| e.to_string()),
        ] {
            let e = e.unwrap_or_else(|| panic!("{set} was accepted"));
            assert!(e.contains("augmentation.lambda0"), "{set}: {e}");
        }
    }
}

#[test]
fn moduli_refuses_guidance_and_temperature_out_of_range() {
    refused::<ModuliConfig>("guidance=1e300", "guidance");
    refused::<ModuliConfig>("temperature=1e30", "temperature");
    ModuliConfig::default()
        .with_overrides(&["guidance=3".to_string(), "temperature=1".to_string()])
        .unwrap();
}

use diffmorl_data::fragments::Batch;
use tch::Tensor;

use super::network::squashed_log_prob;
use super::train::transition_weights;
use super::*;

#[test]
fn squashed_log_prob_matches_the_change_of_variables() {
    // One dimension: u = 0.3 + e^{-0.5} · 0.7; log π(tanh u) = log N(u) − log(1 − tanh² u).
    let eps = Tensor::from_slice(&[0.7f32]).view([1, 1]);
    let log_std = Tensor::from_slice(&[-0.5f32]).view([1, 1]);
    let pre = Tensor::from_slice(&[0.3f32]).view([1, 1]) + log_std.exp() * &eps;
    let got = squashed_log_prob(&eps, &log_std, &pre).double_value(&[0]);
    let u = pre.double_value(&[0, 0]);
    let gauss = -0.5 * 0.49 + 0.5 - 0.5 * (2.0 * std::f64::consts::PI).ln();
    let want = gauss - (1.0 - u.tanh().powi(2)).ln();
    assert!((got - want).abs() < 1e-5, "{got} vs {want}");
}

#[test]
fn time_outs_lose_their_weight_terminations_keep_it() {
    let b = Batch {
        size: 3,
        horizon: 2,
        obs_dim: 1,
        act_dim: 1,
        n_objectives: 1,
        x: vec![0.0; 12],
        mask: vec![1.0, 1.0, 1.0, 0.0, 1.0, 0.0],
        preference: vec![1.0; 3],
        ret: vec![0.0; 3],
        row_ret: vec![0.0; 6],
        reward: vec![0.0; 6],
        timestep: vec![0.0; 6],
        done: vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
    };
    assert_eq!(transition_weights(&b), vec![1.0, 1.0, 0.0]);
}

#[test]
fn presets_validate_and_bad_values_are_refused() {
    for p in ["cpu", "paper"] {
        CqlConfig::preset(p).unwrap().validate().unwrap();
    }
    assert!(CqlConfig::preset("gpu").is_err());
    let bad = CqlConfig::default().with_overrides(&["tau=0".into()]);
    assert!(bad.unwrap_err().to_string().contains("tau"));
    let bad = CqlConfig::default().with_overrides(&["cql_samples=0".into()]);
    assert!(bad.is_err());
}

//! The fused inference Mish against libtorch's `mish`, and the U-Net planning with it.

use diffmorl_nets::activation::{mish_owned, mish_slice};
use diffmorl_nets::{Condition, Denoiser, UnetConfig};
use tch::{nn, Device, Kind, Tensor};

fn values() -> Vec<f32> {
    // Dense around the interesting part (the minimum near −1.19, the bend near 0) and sparse out
    // to where eˣ under- and overflows.
    let mut v: Vec<f32> = (-40_000..=40_000).map(|i| i as f32 * 1e-3).collect();
    v.extend((-1000..=1000).map(|i| i as f32 * 0.1));
    v.extend([
        1e-30, -1e-30, 1e-7, -1e-7, 0.0, -0.0, 19.999, 20.0, 20.001, 88.0, 89.0, 1e30,
    ]);
    v.extend([-87.0, -87.5, -88.5, -103.0, -1e30, f32::MAX, f32::MIN]);
    v
}

#[test]
fn fused_mish_matches_libtorch_to_a_few_ulp() {
    let v = values();
    let want = Vec::<f32>::try_from(Tensor::from_slice(&v).mish()).unwrap();
    let mut got = v.clone();
    mish_slice(&mut got);
    for ((&x, &g), &w) in v.iter().zip(&got).zip(&want) {
        // Relative 1e-6 (about 8 ulp) where the result is normal; absolute 1e-30 below that,
        // where both are denormal or zero.
        let tol = 1e-6 * w.abs() + 1e-30;
        assert!(
            (g - w).abs() <= tol || (x < -80.0 && g.abs() < 1e-30 && w.abs() < 1e-30),
            "mish({x:e}) = {g:e}, libtorch {w:e}"
        );
    }
}

#[test]
fn special_values_behave_as_libtorch() {
    let v = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
    let want = Vec::<f32>::try_from(Tensor::from_slice(&v).mish()).unwrap();
    let mut got = v.to_vec();
    mish_slice(&mut got);
    assert!(got[0].is_nan() && want[0].is_nan());
    assert_eq!(got[1], f32::INFINITY);
    assert_eq!(got[1], want[1]);
    assert_eq!(
        got[2].is_nan(),
        want[2].is_nan(),
        "−∞: {} vs {}",
        got[2],
        want[2]
    );
}

#[test]
fn fused_path_is_in_place_and_the_others_are_not() {
    // Large enough to be a realistic layer output (120 000 elements).
    let x = Tensor::randn([300, 400], (Kind::Float, Device::Cpu)) * 5.0;
    let reference = x.mish();
    let ptr = x.data_ptr();
    let y = mish_owned(x);
    assert_eq!(y.data_ptr(), ptr, "eligible tensor: computed in place");
    assert!(y.allclose(&reference, 1e-6, 1e-7, false));

    // Needs a gradient: libtorch's mish, which autograd can differentiate.
    let x = Tensor::randn([64, 8], (Kind::Float, Device::Cpu)).set_requires_grad(true);
    let y = mish_owned(x.shallow_clone());
    assert_ne!(y.data_ptr(), x.data_ptr());
    y.sum(Kind::Float).backward();
    assert!(x.grad().defined());

    // Not contiguous, or not float32: libtorch's mish, same values.
    let x = Tensor::randn([50, 70], (Kind::Float, Device::Cpu)).transpose(0, 1);
    let want = x.mish();
    let y = mish_owned(x.shallow_clone());
    assert_ne!(y.data_ptr(), x.data_ptr());
    assert!(y.equal(&want));
    let x = Tensor::randn([40], (Kind::Double, Device::Cpu));
    assert!(mish_owned(x.shallow_clone()).equal(&x.mish()));
}

#[test]
fn unet_plans_with_the_function_it_trains_with() {
    // Under no_grad the U-Net takes the fused Mish; with gradients, libtorch's. Same network,
    // same inputs: the outputs must agree to float32 rounding.
    tch::manual_seed(7);
    let cfg = UnetConfig::new(16, 9, 2);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = cfg.build(&vs.root()).unwrap();
    let b = 64;
    let x = Tensor::randn([b, 16, 9], (Kind::Float, Device::Cpu));
    let t = Tensor::randint(20, [b], (Kind::Int64, Device::Cpu));
    let w = Tensor::rand([b, 2], (Kind::Float, Device::Cpu)) + 0.1;
    let preference = &w / w.sum_dim_intlist(1, true, Kind::Float);
    let cond = Condition {
        extra: Vec::new(),
        value: &preference * 0.7,
        preference,
        value_mask: Tensor::ones([b], (Kind::Float, Device::Cpu)),
    };
    let trained = net.denoise(&x, &t, &cond, true);
    assert!(trained.requires_grad());
    let planned = tch::no_grad(|| net.denoise(&x, &t, &cond, false));
    let diff = (&trained - &planned).abs().max().double_value(&[]);
    let scale = trained.abs().max().double_value(&[]);
    assert!(
        diff < 1e-5 * scale.max(1.0),
        "max |Δ| {diff} at scale {scale}"
    );
}

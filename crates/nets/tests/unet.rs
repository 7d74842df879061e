//! Behaviour of the temporal U-Net: shapes, gradient flow, conditioning, validation, determinism,
//! checkpoints and parameter counts.

use std::sync::{Mutex, MutexGuard};

use diffmorl_nets::{
    num_parameters, Condition, ConditionMode, Denoiser, NetError, TemporalUnet, UnetConfig,
};
use tch::{nn, Device, Kind, Tensor};

/// libtorch's generator is global and the test harness runs tests on several threads: every test
/// draws random numbers under this lock so the seeded ones are reproducible.
static RNG: Mutex<()> = Mutex::new(());

fn rng_lock() -> MutexGuard<'static, ()> {
    RNG.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn build(cfg: &UnetConfig) -> (nn::VarStore, TemporalUnet) {
    let vs = nn::VarStore::new(Device::Cpu);
    let net = TemporalUnet::new(&vs.root(), cfg).expect("valid config");
    (vs, net)
}

/// A batch of `b` with preferences on the simplex, half the return conditions blocked.
fn inputs(cfg: &UnetConfig, b: i64) -> (Tensor, Tensor, Condition) {
    let (h, c, n) = (
        cfg.horizon as i64,
        cfg.transition_dim as i64,
        cfg.n_objectives as i64,
    );
    let x = Tensor::randn([b, h, c], (Kind::Float, Device::Cpu));
    let t = Tensor::randint(20, [b], (Kind::Int64, Device::Cpu));
    let w = Tensor::rand([b, n], (Kind::Float, Device::Cpu)) + 0.1;
    let preference = &w / w.sum_dim_intlist(1, true, Kind::Float);
    let value = &preference * Tensor::rand([b, n], (Kind::Float, Device::Cpu));
    let value_mask = Tensor::arange(b, (Kind::Float, Device::Cpu)).remainder(2.0);
    (
        x,
        t,
        Condition {
            extra: Vec::new(),
            preference,
            value,
            value_mask,
        },
    )
}

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).abs().max().double_value(&[])
}

fn pc() -> UnetConfig {
    UnetConfig {
        condition_mode: ConditionMode::Pc,
        ..UnetConfig::default()
    }
}

#[test]
fn output_shape_equals_input_shape() {
    let _g = rng_lock();
    let configs = [
        UnetConfig::default(),
        pc(),
        UnetConfig {
            return_condition: false,
            ..UnetConfig::default()
        },
        UnetConfig {
            return_condition: false,
            ..pc()
        },
        UnetConfig {
            dim_mults: vec![1],
            horizon: 7,
            ..UnetConfig::default()
        },
        UnetConfig {
            dim_mults: vec![2, 4],
            ..UnetConfig::default()
        },
        UnetConfig {
            kernel_size: 3,
            horizon: 8,
            dim: 16,
            ..UnetConfig::new(8, 14, 3)
        },
        UnetConfig {
            dim_mults: vec![1, 2, 2, 2],
            horizon: 64,
            ..UnetConfig::new(64, 11, 3)
        },
    ];
    for cfg in &configs {
        let (_vs, net) = build(cfg);
        let (x, t, cond) = inputs(cfg, 3);
        let eps = net.denoise(&x, &t, &cond, true);
        assert_eq!(eps.size(), x.size(), "{cfg:?}");
        assert_eq!(eps.kind(), Kind::Float);
        assert!(eps.isfinite().all().int64_value(&[]) == 1, "{cfg:?}");
    }
}

#[test]
fn other_horizons_with_the_right_factor_work() {
    let _g = rng_lock();
    // The network is fully convolutional: any multiple of 2^(levels-1) is accepted at call time.
    let cfg = UnetConfig::default();
    let (_vs, net) = build(&cfg);
    for h in [4usize, 16, 100] {
        let c = UnetConfig {
            horizon: h,
            ..cfg.clone()
        };
        let (x, t, cond) = inputs(&c, 2);
        assert_eq!(net.try_forward(&x, &t, &cond).unwrap().size(), x.size());
    }
    let c = UnetConfig {
        horizon: 6,
        ..cfg.clone()
    };
    let (x, t, cond) = inputs(&c, 2);
    assert!(matches!(
        net.try_forward(&x, &t, &cond),
        Err(NetError::Shape(_))
    ));
}

#[test]
fn paper_size_runs_and_has_about_60m_parameters() {
    let _g = rng_lock();
    let cfg = UnetConfig::paper();
    let (vs, net) = build(&cfg);
    let n = num_parameters(&vs);
    println!("paper-size U-Net (dim 128, mults [1,4,8], 23 channels, H 32, IPE): {n} parameters");
    // Decision Diffuser's U-Net at this size without conditions has ≈60 M; the encoders and cond_mlp add ≈0.5 M.
    assert!((59_000_000..62_000_000).contains(&n), "{n}");
    let (x, t, cond) = inputs(&cfg, 2);
    let eps = tch::no_grad(|| net.denoise(&x, &t, &cond, false));
    assert_eq!(eps.size(), x.size());
}

#[test]
fn parameter_counts() {
    let _g = rng_lock();
    let (vs, _net) = build(&UnetConfig::default());
    let n = num_parameters(&vs);
    println!("default U-Net (dim 32, mults [1,2,4], 23 channels, IPE): {n} parameters");
    // The same trunk without condition encoders has 1.05 M.
    assert!((1_050_000..1_150_000).contains(&n), "{n}");
    let (vs, _net) = build(&pc());
    let n_pc = num_parameters(&vs);
    println!("default U-Net, PC mode: {n_pc} parameters");
    // PC drops the preference encoder and shrinks the embedding, but adds 2 input channels.
    assert!(n_pc < n);
}

#[test]
fn gradients_reach_every_parameter() {
    let _g = rng_lock();
    for cfg in [
        UnetConfig::default(),
        pc(),
        UnetConfig {
            dim_mults: vec![1, 2],
            dim: 16,
            ..UnetConfig::default()
        },
    ] {
        let (vs, net) = build(&cfg);
        let (x, t, cond) = inputs(&cfg, 4);
        let target = Tensor::randn_like(&x);
        let loss = net
            .denoise(&x, &t, &cond, true)
            .mse_loss(&target, tch::Reduction::Mean);
        loss.backward();
        let mut names: Vec<_> = vs.variables().into_iter().collect();
        names.sort_by(|a, b| a.0.cmp(&b.0));
        assert!(!names.is_empty());
        for (name, var) in names {
            let grad = var.grad();
            assert!(grad.defined(), "{name}: no gradient");
            let g = grad.abs().sum(Kind::Float).double_value(&[]);
            assert!(
                g > 0.0 && g.is_finite(),
                "{name}: gradient sum {g} ({:?})",
                cfg.condition_mode
            );
        }
    }
}

#[test]
fn value_mask_switches_the_output() {
    let _g = rng_lock();
    let cfg = UnetConfig::default();
    let (vs, net) = build(&cfg);
    // Give the null embedding a value unlike its zero start, as after training.
    tch::no_grad(|| {
        vs.root()
            .get("ret_null")
            .unwrap()
            .copy_(&Tensor::randn([cfg.dim as i64], (Kind::Float, Device::Cpu)))
    });
    let (x, t, mut cond) = inputs(&cfg, 4);
    cond.value_mask = Tensor::ones([4], (Kind::Float, Device::Cpu));
    let on = net.forward(&x, &t, &cond);
    cond.value_mask = Tensor::zeros([4], (Kind::Float, Device::Cpu));
    let off = net.forward(&x, &t, &cond);
    assert!(
        max_abs_diff(&on, &off) > 1e-4,
        "blocking the return did not change the output"
    );

    // Blocked rows ignore the weighted return entirely, even a NaN placeholder.
    let mut other = cond.shallow_clone();
    other.value = Tensor::rand([4, 2], (Kind::Float, Device::Cpu)) * 5.0;
    assert_eq!(max_abs_diff(&off, &net.forward(&x, &t, &other)), 0.0);
    other.value = Tensor::full([4, 2], f64::NAN, (Kind::Float, Device::Cpu));
    assert_eq!(max_abs_diff(&off, &net.forward(&x, &t, &other)), 0.0);

    // Unblocked rows do depend on it.
    let mut on_cond = cond.shallow_clone();
    on_cond.value_mask = Tensor::ones([4], (Kind::Float, Device::Cpu));
    let mut on_other = other.shallow_clone();
    on_other.value_mask = on_cond.value_mask.shallow_clone();
    on_other.value = Tensor::rand([4, 2], (Kind::Float, Device::Cpu)) * 5.0;
    assert!(max_abs_diff(&on, &net.forward(&x, &t, &on_other)) > 1e-4);

    // A mixed mask treats each row on its own.
    let mut mixed = on_cond.shallow_clone();
    mixed.value_mask = Tensor::from_slice(&[1.0f32, 0.0, 1.0, 0.0]);
    let m = net.forward(&x, &t, &mixed);
    assert!(max_abs_diff(&m.get(0), &on.get(0)) < 1e-5);
    assert!(max_abs_diff(&m.get(1), &off.get(1)) < 1e-5);
}

#[test]
fn preference_changes_the_output_even_with_the_return_blocked() {
    let _g = rng_lock();
    for cfg in [
        UnetConfig::default(),
        pc(),
        UnetConfig {
            return_condition: false,
            ..UnetConfig::default()
        },
    ] {
        let (_vs, net) = build(&cfg);
        let (x, t, mut cond) = inputs(&cfg, 4);
        cond.value_mask = Tensor::zeros([4], (Kind::Float, Device::Cpu));
        let a = net.forward(&x, &t, &cond);
        cond.preference = cond.preference.flip([1]);
        let b = net.forward(&x, &t, &cond);
        assert!(max_abs_diff(&a, &b) > 1e-4, "{:?}", cfg.condition_mode);
    }
}

#[test]
fn diffusion_step_changes_the_output() {
    let _g = rng_lock();
    let cfg = UnetConfig::default();
    let (_vs, net) = build(&cfg);
    let (x, t, cond) = inputs(&cfg, 4);
    let a = net.forward(&x, &t, &cond);
    let b = net.forward(&x, &(&t + 1), &cond);
    assert!(max_abs_diff(&a, &b) > 1e-5);
}

#[test]
fn rows_are_independent() {
    let _g = rng_lock();
    // No batch statistics: a row's output does not depend on the rest of the batch.
    let cfg = pc();
    let (_vs, net) = build(&cfg);
    let (x, t, cond) = inputs(&cfg, 4);
    let all = net.forward(&x, &t, &cond);
    let one = Condition {
        extra: Vec::new(),
        preference: cond.preference.narrow(0, 2, 1),
        value: cond.value.narrow(0, 2, 1),
        value_mask: cond.value_mask.narrow(0, 2, 1),
    };
    let single = net.forward(&x.narrow(0, 2, 1), &t.narrow(0, 2, 1), &one);
    assert!(max_abs_diff(&all.narrow(0, 2, 1), &single) < 1e-5);
}

#[test]
fn config_validation_errors() {
    let d = UnetConfig::default;
    let field = |cfg: UnetConfig| match cfg.validate() {
        Err(NetError::InvalidConfig { field, .. }) => field,
        other => panic!("{cfg:?}: expected InvalidConfig, got {other:?}"),
    };
    assert_eq!(field(UnetConfig { horizon: 0, ..d() }), "horizon");
    assert_eq!(
        field(UnetConfig {
            transition_dim: 0,
            ..d()
        }),
        "transition_dim"
    );
    assert_eq!(
        field(UnetConfig {
            n_objectives: 0,
            ..d()
        }),
        "n_objectives"
    );
    assert_eq!(field(UnetConfig { dim: 2, ..d() }), "dim");
    assert_eq!(field(UnetConfig { dim: 33, ..d() }), "dim");
    assert_eq!(
        field(UnetConfig {
            dim_mults: vec![],
            ..d()
        }),
        "dim_mults"
    );
    assert_eq!(
        field(UnetConfig {
            dim_mults: vec![1, 0],
            ..d()
        }),
        "dim_mults"
    );
    assert_eq!(
        field(UnetConfig {
            kernel_size: 4,
            ..d()
        }),
        "kernel_size"
    );
    assert_eq!(
        field(UnetConfig {
            norm_groups: 0,
            ..d()
        }),
        "norm_groups"
    );

    let err = UnetConfig { horizon: 30, ..d() }.validate().unwrap_err();
    assert!(
        matches!(
            err,
            NetError::HorizonNotDivisible {
                horizon: 30,
                levels: 3,
                factor: 4
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("divisible by 4"), "{err}");
    assert!(UnetConfig { horizon: 28, ..d() }.validate().is_ok());
    assert!(UnetConfig {
        horizon: 5,
        dim_mults: vec![1],
        ..d()
    }
    .validate()
    .is_ok());

    let err = UnetConfig { dim: 36, ..d() }.validate().unwrap_err();
    assert!(
        matches!(
            err,
            NetError::GroupNormChannels {
                channels: 36,
                groups: 8,
                ..
            }
        ),
        "{err}"
    );
    let err = UnetConfig {
        dim: 12,
        dim_mults: vec![2, 3],
        norm_groups: 8,
        ..d()
    }
    .validate()
    .unwrap_err();
    assert!(
        matches!(
            err,
            NetError::GroupNormChannels { channels: 24, .. }
                | NetError::GroupNormChannels { channels: 36, .. }
        ),
        "{err}"
    );
    assert!(UnetConfig {
        dim: 36,
        norm_groups: 4,
        ..d()
    }
    .validate()
    .is_ok());

    // Building refuses the same configs.
    let vs = nn::VarStore::new(Device::Cpu);
    assert!(TemporalUnet::new(&vs.root(), &UnetConfig { horizon: 30, ..d() }).is_err());
    assert!(
        vs.variables().is_empty(),
        "a rejected config must not create variables"
    );
    assert!(UnetConfig::paper().validate().is_ok());
}

#[test]
fn input_checks() {
    let _g = rng_lock();
    let cfg = UnetConfig::default();
    let (_vs, net) = build(&cfg);
    let (x, t, cond) = inputs(&cfg, 3);
    assert!(net.check_inputs(&x, &t, &cond).is_ok());
    let wrong_c = Tensor::randn([3, 32, 22], (Kind::Float, Device::Cpu));
    assert!(
        matches!(net.check_inputs(&wrong_c, &t, &cond), Err(NetError::Shape(m)) if m.contains("channels"))
    );
    assert!(net
        .check_inputs(&x.to_kind(Kind::Double), &t, &cond)
        .is_err());
    assert!(net.check_inputs(&x, &t.narrow(0, 0, 2), &cond).is_err());
    let mut bad = cond.shallow_clone();
    bad.preference = Tensor::rand([3, 3], (Kind::Float, Device::Cpu));
    assert!(
        matches!(net.check_inputs(&x, &t, &bad), Err(NetError::Shape(m)) if m.contains("preference"))
    );
    let mut bad = cond.shallow_clone();
    bad.value_mask = Tensor::ones([3, 1], (Kind::Float, Device::Cpu));
    assert!(net.check_inputs(&x, &t, &bad).is_err());
}

#[test]
#[should_panic(expected = "TemporalUnet::denoise")]
fn denoise_panics_with_a_clear_message() {
    let _g = rng_lock();
    let cfg = UnetConfig::default();
    let (_vs, net) = build(&cfg);
    let (_x, t, cond) = inputs(&cfg, 3);
    let x = Tensor::randn([3, 32, 5], (Kind::Float, Device::Cpu));
    let denoiser: &dyn Denoiser = &net;
    let _ = denoiser.denoise(&x, &t, &cond, false);
}

#[test]
fn same_seed_same_network() {
    let _g = rng_lock();
    let cfg = UnetConfig::default();
    let run = |seed: i64| {
        tch::manual_seed(seed);
        let (vs, net) = build(&cfg);
        let (x, t, cond) = inputs(&cfg, 3);
        let out = net.forward(&x, &t, &cond);
        let mut vars: Vec<_> = vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        (vars, out)
    };
    let (va, a) = run(7);
    let (vb, b) = run(7);
    assert_eq!(va.len(), vb.len());
    for ((na, ta), (nb, tb)) in va.iter().zip(&vb) {
        assert_eq!(na, nb);
        assert!(
            ta.equal(tb),
            "{na} differs between two builds with the same seed"
        );
    }
    assert!(a.equal(&b));
    let (_, c) = run(8);
    assert!(!a.equal(&c));
}

#[test]
fn safetensors_round_trip_and_names() {
    let _g = rng_lock();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("unet.safetensors");
    for cfg in [UnetConfig::default(), pc()] {
        tch::manual_seed(1);
        let (vs, net) = build(&cfg);
        tch::no_grad(|| {
            vs.root()
                .get("ret_null")
                .unwrap()
                .copy_(&Tensor::randn([32], (Kind::Float, Device::Cpu)))
        });
        let (x, t, cond) = inputs(&cfg, 4);
        let expected = net.forward(&x, &t, &cond);
        vs.save(&path).unwrap();

        tch::manual_seed(2);
        let (mut vs2, net2) = build(&cfg);
        assert!(!net2.forward(&x, &t, &cond).equal(&expected));
        vs2.load(&path).unwrap();
        assert!(net2.forward(&x, &t, &cond).equal(&expected));

        // The file is readable by name, independently of tch's VarStore.
        let named = Tensor::read_safetensors(&path).unwrap();
        let names: std::collections::BTreeSet<_> = named.iter().map(|(n, _)| n.as_str()).collect();
        for name in [
            "time_mlp.lin0.weight",
            "time_mlp.lin1.bias",
            "ret_enc.lin0.weight",
            "ret_null",
            "cond_mlp.lin1.weight",
            "down.0.res0.block0.conv.weight",
            "down.0.res0.block0.norm.weight",
            "down.0.res0.emb.weight",
            "down.0.res0.res_conv.weight",
            "down.0.res1.block1.conv.bias",
            "down.0.downsample.weight",
            "down.2.res1.block1.norm.bias",
            "mid.res0.block0.conv.weight",
            "mid.res1.emb.bias",
            "up.0.res0.res_conv.weight",
            "up.1.upsample.weight",
            "final_block.conv.weight",
            "final_block.norm.weight",
            "final_conv.weight",
        ] {
            assert!(names.contains(name), "{name} missing from {names:?}");
        }
        assert_eq!(
            names.contains("pref_enc.lin0.weight"),
            cfg.condition_mode == ConditionMode::Ipe
        );
        assert!(
            !names.contains("down.2.downsample.weight"),
            "the last level does not downsample"
        );
        assert!(
            !names.contains("down.1.res1.res_conv.weight"),
            "no 1x1 conv without a channel change"
        );
        let first = &named
            .iter()
            .find(|(n, _)| n == "down.0.res0.block0.conv.weight")
            .unwrap()
            .1;
        assert_eq!(first.size(), [32, cfg.input_channels() as i64, 5]);
        assert_eq!(names.len(), vs.variables().len());
    }
}

#[test]
fn config_serde() {
    let cfg = UnetConfig {
        condition_mode: ConditionMode::Pc,
        ..UnetConfig::paper()
    };
    let json = serde_json::to_string(&cfg).unwrap();
    assert!(json.contains("\"condition_mode\":\"pc\""), "{json}");
    let back: UnetConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(back, cfg);
    // Missing fields take their defaults; unknown ones are rejected.
    let partial: UnetConfig = serde_json::from_str(r#"{"dim": 64, "transition_dim": 14}"#).unwrap();
    assert_eq!(
        partial,
        UnetConfig {
            dim: 64,
            transition_dim: 14,
            ..UnetConfig::default()
        }
    );
    assert!(serde_json::from_str::<UnetConfig>(r#"{"dims": 64}"#).is_err());
    assert_eq!(UnetConfig::paper().dim, 128);
    assert_eq!(UnetConfig::paper().dim_mults, vec![1, 4, 8]);
    assert_eq!(UnetConfig::default().embed_dim(), 96);
    assert_eq!(pc().embed_dim(), 64);
    assert_eq!(pc().input_channels(), 25);
}

#[test]
fn crate_doc_example() {
    // The crate-level example, which rustdoc cannot run (no libtorch rpath for doctests).
    let _g = rng_lock();
    let vs = nn::VarStore::new(Device::Cpu);
    let cfg = UnetConfig::new(32, 23, 2);
    let net = cfg.build(&vs.root()).unwrap();
    let opts = (Kind::Float, Device::Cpu);
    let x_t = Tensor::randn([4, 32, 23], opts);
    let t = Tensor::from_slice(&[0i64, 5, 10, 19]);
    let preference = Tensor::from_slice2(&[[0.2f32, 0.8], [0.5, 0.5], [1.0, 0.0], [0.0, 1.0]]);
    let cond = Condition {
        extra: Vec::new(),
        value: &preference * 0.9,
        preference,
        value_mask: Tensor::from_slice(&[1.0f32, 1.0, 0.0, 0.0]),
    };
    let eps = net.denoise(&x_t, &t, &cond, false);
    assert_eq!(eps.size(), [4, 32, 23]);
}

/// The U-Net under another method's condition encoder (here the DiT's independent
/// preference and return encoders): the embedding width follows the encoder, the variables
/// are the encoder's, and ω still changes the output.
#[test]
fn another_condition_encoder_plugs_into_the_unet() {
    use diffmorl_nets::dit::PreferenceReturnEncoder;
    use diffmorl_nets::ConditionEncoder;
    let _g = rng_lock();
    tch::manual_seed(3);
    let cfg = UnetConfig::default();
    let vs = nn::VarStore::new(Device::Cpu);
    let enc = PreferenceReturnEncoder::new(&(vs.root() / "condition"), 2, 16);
    let net = TemporalUnet::with_condition(&vs.root(), &cfg, enc).unwrap();
    assert_eq!(net.condition().dim(), 16);
    let names: Vec<String> = vs.variables().into_keys().collect();
    assert!(names.iter().any(|n| n.starts_with("condition.preference")));
    assert!(!names
        .iter()
        .any(|n| n.starts_with("pref_enc") || n == "ret_null"));
    let (x, t, cond) = inputs(&cfg, 4);
    let out = net.denoise(&x, &t, &cond, false);
    assert_eq!(out.size(), x.size());
    assert_eq!(net.embedding(&t, &cond).size(), [4, cfg.dim as i64 + 16]);
    let other = Condition {
        extra: Vec::new(),
        preference: cond.preference.flip([1]),
        ..cond.shallow_clone()
    };
    assert!(max_abs_diff(&out, &net.denoise(&x, &t, &other, false)) > 1e-6);
}

/// DiffMORL's own encoder has the width the configuration says (one `dim` per embedding
/// besides the step's).
#[test]
fn the_default_condition_has_the_configured_width() {
    use diffmorl_nets::ConditionEncoder;
    let _g = rng_lock();
    for cfg in [UnetConfig::default(), pc()] {
        let (_vs, net) = build(&cfg);
        assert_eq!(
            net.condition().dim() as usize + cfg.dim,
            cfg.embed_dim(),
            "{:?}",
            cfg.condition_mode
        );
    }
}

/// The parameter count computed from the configuration is the one the built network has.
#[test]
fn the_computed_parameter_count_matches_the_built_network() {
    let _g = rng_lock();
    let configs = [
        UnetConfig::default(),
        pc(),
        UnetConfig {
            return_condition: false,
            ..UnetConfig::default()
        },
        UnetConfig {
            dim_mults: vec![1, 2],
            horizon: 8,
            transition_dim: 5,
            n_objectives: 3,
            kernel_size: 3,
            ..UnetConfig::default()
        },
        UnetConfig {
            dim_mults: vec![2, 4, 8],
            dim: 16,
            ..pc()
        },
    ];
    for cfg in configs {
        let (vs, _net) = build(&cfg);
        assert_eq!(cfg.parameter_count(), num_parameters(&vs) as u64, "{cfg:?}");
    }
}

/// A configuration whose training memory exceeds what the machine has is refused before
/// anything is allocated (on systems that report their available memory).
#[test]
fn a_network_too_large_for_the_machine_is_refused_before_allocation() {
    let cfg = UnetConfig {
        dim: 100_000,
        norm_groups: 8,
        ..UnetConfig::default()
    };
    assert!(cfg.parameter_count() > 100_000_000_000);
    if !std::path::Path::new("/proc/meminfo").exists() {
        return; // nothing to check against: building it would try to allocate it
    }
    let vs = nn::VarStore::new(Device::Cpu);
    match TemporalUnet::new(&vs.root(), &cfg) {
        Err(NetError::TooLarge { parameters, .. }) => {
            assert_eq!(parameters, cfg.parameter_count())
        }
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("built a {}-parameter network", cfg.parameter_count()),
    }
    assert!(vs.variables().is_empty());
}

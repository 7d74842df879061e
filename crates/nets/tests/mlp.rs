//! Behaviour of the MLP helper.

use diffmorl_nets::{num_parameters, Activation, Mlp, MlpConfig, NetError};
use tch::{nn, Device, Kind, Tensor};

#[test]
fn peda_mlp_shape_names_and_size() {
    let vs = nn::VarStore::new(Device::Cpu);
    let cfg = MlpConfig::peda(19, 6).with_output_activation(Activation::Tanh);
    let mlp = Mlp::new(&(vs.root() / "policy"), &cfg).unwrap();
    let x = Tensor::randn([5, 19], (Kind::Float, Device::Cpu));
    let y = mlp.forward(&x, false);
    assert_eq!(y.size(), [5, 6]);
    assert!(y.abs().max().double_value(&[]) <= 1.0, "tanh output");
    let mut names: Vec<_> = vs.variables().into_keys().collect();
    names.sort();
    let expected: Vec<String> = (0..4)
        .flat_map(|i| {
            [
                format!("policy.lin{i}.bias"),
                format!("policy.lin{i}.weight"),
            ]
        })
        .collect();
    assert_eq!(names, expected);
    assert_eq!(
        num_parameters(&vs),
        (19 * 512 + 512) + 2 * (512 * 512 + 512) + (512 * 6 + 6)
    );
}

#[test]
fn dropout_only_in_training() {
    let vs = nn::VarStore::new(Device::Cpu);
    let mlp = MlpConfig::new(8, vec![64, 64], 3)
        .with_dropout(0.5)
        .build(&vs.root())
        .unwrap();
    let x = Tensor::randn([16, 8], (Kind::Float, Device::Cpu));
    assert!(mlp.forward(&x, false).equal(&mlp.forward(&x, false)));
    assert!(!mlp.forward(&x, true).equal(&mlp.forward(&x, true)));
    // Through the ModuleT trait, as baselines may use it.
    let y = x.apply_t(&mlp, false);
    assert!(y.equal(&mlp.forward(&x, false)));
}

#[test]
fn activations_and_linear_layer() {
    for act in [
        Activation::Relu,
        Activation::Mish,
        Activation::Silu,
        Activation::Gelu,
        Activation::Tanh,
        Activation::Sigmoid,
        Activation::Identity,
    ] {
        let vs = nn::VarStore::new(Device::Cpu);
        let mlp = MlpConfig::new(4, vec![], 2)
            .with_activation(act)
            .build(&vs.root())
            .unwrap();
        assert_eq!(
            mlp.forward(&Tensor::randn([3, 4], (Kind::Float, Device::Cpu)), true)
                .size(),
            [3, 2]
        );
        assert_eq!(vs.variables().len(), 2, "no hidden layer: one Linear");
    }
    let x = Tensor::from_slice(&[-1.0f32, 0.5]);
    assert_eq!(Activation::Relu.apply(&x).double_value(&[0]), 0.0);
    assert!(Activation::Identity.apply(&x).equal(&x));
}

#[test]
fn validation() {
    let field = |cfg: MlpConfig| match cfg.validate() {
        Err(NetError::InvalidConfig { field, .. }) => field,
        other => panic!("expected InvalidConfig, got {other:?}"),
    };
    assert_eq!(field(MlpConfig::new(0, vec![8], 1)), "input_dim");
    assert_eq!(field(MlpConfig::new(2, vec![8], 0)), "output_dim");
    assert_eq!(field(MlpConfig::new(2, vec![8, 0], 1)), "hidden_dims");
    assert_eq!(
        field(MlpConfig::new(2, vec![8], 1).with_dropout(1.0)),
        "dropout"
    );
    assert_eq!(
        field(MlpConfig::new(2, vec![8], 1).with_dropout(-0.1)),
        "dropout"
    );
    let json = serde_json::to_string(&MlpConfig::peda(3, 2)).unwrap();
    assert_eq!(
        serde_json::from_str::<MlpConfig>(&json).unwrap(),
        MlpConfig::peda(3, 2)
    );
}

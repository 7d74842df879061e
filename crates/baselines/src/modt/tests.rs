//! Unit tests of MODT(P).

use super::train::clip_grad_norm;
use super::*;
use diffmorl_data::normaliser::StateScaling;
use diffmorl_data::TrainingData;

fn toy_meta(d: usize, heads: usize, layers: usize) -> ModtMeta {
    let data = diffmorl_collect::behaviour_dataset("MO-LQR-2obj", 3, 0.1, 0).unwrap();
    ModtMeta {
        algo: ALGO.into(),
        config: ModtConfig {
            embed_dim: d,
            n_head: heads,
            n_layer: layers,
            ..ModtConfig::default()
        },
        extra: ModtExtra { max_ep_len: 50 },
        data: TrainingData::describe(&data, "toy", StateScaling::MinMax).unwrap(),
    }
}

/// Reference attention: softmax(q kᵀ/√d_h + causal mask) v, as GPT-2's `_attn`.
fn manual_attention(q: &Tensor, k: &Tensor, v: &Tensor) -> Tensor {
    let t = q.size()[2];
    let dh = q.size()[3] as f64;
    let w = q.matmul(&k.transpose(-2, -1)) / dh.sqrt();
    let causal = Tensor::ones([t, t], (Kind::Bool, Device::Cpu)).tril(0);
    let w = w.masked_fill(&causal.logical_not(), f64::NEG_INFINITY);
    w.softmax(-1, Kind::Float).matmul(v)
}

#[test]
fn sdpa_matches_plain_causal_attention() {
    tch::manual_seed(3);
    let q = Tensor::randn([2, 4, 9, 8], (Kind::Float, Device::Cpu));
    let k = Tensor::randn([2, 4, 9, 8], (Kind::Float, Device::Cpu));
    let v = Tensor::randn([2, 4, 9, 8], (Kind::Float, Device::Cpu));
    let got = Tensor::scaled_dot_product_attention(
        &q,
        &k,
        &v,
        None::<Tensor>,
        0.0,
        true,
        None::<f64>,
        false,
    );
    let want = manual_attention(&q, &k, &v);
    let err = (got - want).abs().max().double_value(&[]);
    assert!(err < 1e-5, "max |sdpa − manual| = {err}");
}

#[test]
fn tokens_never_see_later_steps_so_end_padding_is_harmless() {
    let meta = toy_meta(16, 2, 2);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = build(&meta, &vs);
    let opts = (Kind::Float, Device::Cpu);
    tch::manual_seed(1);
    let (b, l) = (3, 6);
    let s = Tensor::randn([b, l, 2], opts);
    let a = Tensor::randn([b, l, 2], opts);
    let r = Tensor::randn([b, l, 2], opts);
    let w = Tensor::from_slice2(&[[0.2f32, 0.8], [0.5, 0.5], [1.0, 0.0]]);
    let t = Tensor::arange(l, opts).unsqueeze(0).expand([b, l], false) + 3.0;
    let full = net.forward(&s, &a, &r, &w, &t, false);
    assert_eq!(full.size(), [b, l, 2]);
    // Overwrite steps 4.. with junk: predictions at steps 0..4 must not move.
    let junk = |x: &Tensor| {
        Tensor::cat(
            &[x.narrow(1, 0, 4), Tensor::randn([b, 2, 2], opts) * 100.0],
            1,
        )
    };
    let t2 = Tensor::cat(&[t.narrow(1, 0, 4), t.narrow(1, 4, 2) * 0.0 + 40.0], 1);
    let padded = net.forward(&junk(&s), &junk(&a), &junk(&r), &w, &t2, false);
    let diff = (full.narrow(1, 0, 4) - padded.narrow(1, 0, 4))
        .abs()
        .max()
        .double_value(&[]);
    assert!(
        diff < 1e-5,
        "later tokens leaked into earlier steps: {diff}"
    );
    // A step's own action token is after its state token: it does not matter either.
    let a3 = a.copy();
    let _ = a3.narrow(1, l - 1, 1).fill_(5.0);
    let same = net.forward(&s, &a3, &r, &w, &t, false);
    assert!(
        (same.narrow(1, l - 1, 1) - full.narrow(1, l - 1, 1))
            .abs()
            .max()
            .double_value(&[])
            < 1e-5
    );
    // But earlier actions do, and so do the preference and the return token.
    let a4 = a.copy();
    let _ = a4.narrow(1, 0, 1).fill_(5.0);
    let moved = net.forward(&s, &a4, &r, &w, &t, false);
    assert!((moved - &full).abs().max().double_value(&[]) > 1e-4);
    let w2 = Tensor::from_slice2(&[[0.3f32, 0.7], [0.5, 0.5], [1.0, 0.0]]);
    let moved = net.forward(&s, &a, &r, &w2, &t, false);
    assert!(
        (moved.get(0) - full.get(0)).abs().max().double_value(&[]) > 1e-4
            && (moved.get(1) - full.get(1)).abs().max().double_value(&[]) < 1e-6
    );
    // Fractional timesteps (mixup) round to the nearest row and clamp into range.
    let frac = net.forward(&s, &a, &r, &w, &(&t - 0.3), false);
    assert!((frac - &full).abs().max().double_value(&[]) < 1e-6);
    let beyond = net.forward(&s, &a, &r, &w, &(&t * 0.0 + 1e4), false);
    let last = net.forward(&s, &a, &r, &w, &(&t * 0.0 + 49.0), false);
    assert!((beyond - last).abs().max().double_value(&[]) < 1e-6);
}

#[test]
fn tensor_names_are_stable() {
    let meta = toy_meta(8, 1, 2);
    let vs = nn::VarStore::new(Device::Cpu);
    let _net = build(&meta, &vs);
    let vars = vs.variables();
    for name in [
        "embed_timestep.weight",
        "embed_return.weight",
        "embed_state.bias",
        "embed_action.weight",
        "embed_ln.weight",
        "blocks.0.ln_1.weight",
        "blocks.1.attn.qkv.weight",
        "blocks.1.attn.proj.bias",
        "blocks.0.ln_2.bias",
        "blocks.0.mlp.fc.weight",
        "blocks.1.mlp.proj.weight",
        "ln_f.weight",
        "predict_action.weight",
    ] {
        assert!(vars.contains_key(name), "missing {name}: {:?}", vars.keys());
    }
    assert_eq!(vars["embed_timestep.weight"].size(), [50, 8]);
    assert_eq!(vars["embed_return.weight"].size(), [8, 4], "[ω ⊙ g, ω]");
    assert_eq!(vars["blocks.1.attn.qkv.weight"].size(), [24, 8]);
    assert_eq!(vars["blocks.0.mlp.fc.weight"].size(), [32, 8]);
}

#[test]
fn warm_up_and_gradient_clipping_follow_pedas_formulas() {
    let cfg = ModtConfig {
        learning_rate: 1e-4,
        warmup_steps: 10_000,
        ..ModtConfig::default()
    };
    assert!((cfg.learning_rate_at(0) - 1e-8).abs() < 1e-15);
    assert!((cfg.learning_rate_at(4_999) - 5e-5).abs() < 1e-12);
    assert_eq!(cfg.learning_rate_at(9_999), 1e-4);
    assert_eq!(cfg.learning_rate_at(50_000), 1e-4);
    // Gradients (3, 4) and (12): global norm 13 → scaled to 0.25.
    let x = Tensor::from_slice(&[0.0f32, 0.0]).set_requires_grad(true);
    let y = Tensor::from_slice(&[0.0f32]).set_requires_grad(true);
    let loss =
        (&x * Tensor::from_slice(&[3.0f32, 4.0])).sum(Kind::Float) + (&y * 12.0).sum(Kind::Float);
    loss.backward();
    let norm = clip_grad_norm(&[x.shallow_clone(), y.shallow_clone()], 0.25);
    assert!((norm - 13.0).abs() < 1e-5);
    let gx = Vec::<f32>::try_from(&x.grad()).unwrap();
    let gy = y.grad().double_value(&[0]);
    let k = 0.25 / (13.0 + 1e-6);
    assert!((gx[0] as f64 - 3.0 * k).abs() < 1e-6 && (gy - 12.0 * k).abs() < 1e-6);
    // Below the bound nothing changes.
    let z = Tensor::from_slice(&[0.0f32]).set_requires_grad(true);
    (&z * 0.1).sum(Kind::Float).backward();
    clip_grad_norm(&[z.shallow_clone()], 0.25);
    assert!((z.grad().double_value(&[0]) - 0.1).abs() < 1e-7);
}

#[test]
fn config_validation_names_the_problem() {
    let ok = ModtConfig::default();
    assert!(ok.validate().is_ok());
    assert!(ModtConfig::preset("paper").unwrap().validate().is_ok());
    assert!(ModtConfig::preset("gpu").is_err());
    for (bad, word) in [
        (
            ModtConfig {
                n_head: 3,
                ..ok.clone()
            },
            "divisible",
        ),
        (
            ModtConfig {
                eval_context: 21,
                ..ok.clone()
            },
            "eval_context",
        ),
        (
            ModtConfig {
                warmup_steps: 0,
                ..ok.clone()
            },
            "warmup_steps",
        ),
        (
            ModtConfig {
                grad_clip: -1.0,
                ..ok.clone()
            },
            "grad_clip",
        ),
    ] {
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains(word), "{e}");
    }
    let o = ok
        .with_overrides(&["embed_dim=32".into(), "eval_context=5".into()])
        .unwrap();
    assert_eq!((o.embed_dim, o.eval_context), (32, 5));
    assert!(ok.with_overrides(&["n_head=7".into()]).is_err());
}

#[test]
fn the_metadata_keeps_its_layout_with_the_extra_beside_the_config() {
    // The layout MODT(P)'s checkpoints have always had: `max_ep_len` between `config` and
    // `data`, so that runs recorded before RunMeta<Config, Extra> read and write the same.
    let meta = toy_meta(8, 2, 1);
    let text = serde_json::to_string(&meta).unwrap();
    let (config, data) = (
        serde_json::to_string(&meta.config).unwrap(),
        serde_json::to_string(&meta.data).unwrap(),
    );
    assert_eq!(
        text,
        format!(r#"{{"algo":"modt","config":{config},"max_ep_len":50,"data":{data}}}"#)
    );
    let read: ModtMeta = serde_json::from_str(&text).unwrap();
    assert_eq!(read, meta);
}

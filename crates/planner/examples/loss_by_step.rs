//! Diagnostic: a trained planner's error per diffusion step on dataset fragments, as
//! ε-MSE and as the implied x̂0 error on the first action a_t (the executed one).
//! `cargo run --release -p diffmorl-planner --example loss_by_step -- RUN DATA [B]`
use diffmorl_core::SeedStream;
use diffmorl_data::fragments::{FragmentConfig, FragmentSampler};
use diffmorl_diffusion::NoiseRng;
use diffmorl_planner::train::{batch_tensors, build_model};
use diffmorl_planner::Checkpoint;
use std::path::PathBuf;
use tch::{nn::VarStore, Device, Kind, Tensor};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let run = PathBuf::from(&args[1]);
    let data = diffmorl_data::load(&PathBuf::from(&args[2])).unwrap();
    let b: usize = args.get(3).map_or(512, |s| s.parse().unwrap());
    let ckpt = Checkpoint::load(&run).unwrap();
    let meta = &ckpt.meta;
    let (o, u, k) = (meta.data.obs_dim, meta.data.act_dim, meta.data.n_objectives);
    let mut vs = VarStore::new(Device::Cpu);
    let (unet, diffusion) = build_model(&meta.config, o, u, k, &vs).unwrap();
    // DIFFMORL_WEIGHTS=model reads the live weights instead of the EMA.
    let which = std::env::var("DIFFMORL_WEIGHTS").unwrap_or_else(|_| "ema".into());
    ckpt.load_into(&which, &mut vs).unwrap();
    let sampler = FragmentSampler::new(
        &data,
        &meta.data.normaliser,
        FragmentConfig::new(meta.config.horizon, meta.config.return_label),
    )
    .unwrap();
    let mut rng = SeedStream::new(7, "diag").rng(0);
    let batch = sampler.sample(b, &mut rng);
    let (x0, _mask, cond) = batch_tensors(&batch, Device::Cpu);
    let _g = tch::no_grad_guard();
    let ac = diffusion.schedule().alphas_cumprod().to_vec();
    let mut noise = NoiseRng::new(11, Device::Cpu);
    let bi = b as i64;
    for r in 0..meta.config.horizon as i64 {
        let row = x0.narrow(1, r, 1);
        let so = row.narrow(2, 0, o as i64).abs().max().double_value(&[]);
        let sa = row
            .narrow(2, o as i64, u as i64)
            .abs()
            .max()
            .double_value(&[]);
        let sd = row
            .narrow(2, o as i64, u as i64)
            .std(true)
            .double_value(&[]);
        println!("row {r}: max|s| {so:.3} max|a| {sa:.3} std(a) {sd:.3}");
    }
    println!("t  alpha_bar  eps_mse(actions, all rows)  eps_mse(a_t)  x0_mse(a_t)  x0_mse(a_t, eps=0 baseline)");
    for (t, &a) in ac.iter().enumerate() {
        let tt = Tensor::full([bi], t as i64, (Kind::Int64, Device::Cpu));
        let eps = noise.normal(&x0.size());
        let mut xt = diffusion.q_sample(&x0, &tt, &eps);
        diffusion.inpaint().apply(
            &mut xt,
            &x0.narrow(1, 0, 1).narrow(2, 0, o as i64).squeeze_dim(1),
        );
        let err = unet.denoise(&xt, &tt, &cond, false) - &eps;
        let act_sq = err.narrow(2, o as i64, u as i64).square();
        let all = act_sq.mean(Kind::Float).double_value(&[]);
        let ea = act_sq.narrow(1, 0, 1).mean(Kind::Float).double_value(&[]);
        let x0a = ea * (1.0 - a) / a;
        // x̂0 from ε̂ = 0 (i.e. x_t/√ᾱ): what a network that ignores its input gets.
        let e0 = eps
            .narrow(1, 0, 1)
            .narrow(2, o as i64, u as i64)
            .square()
            .mean(Kind::Float)
            .double_value(&[]);
        let per_row: Vec<String> = (0..meta.config.horizon as i64)
            .map(|r| {
                let v = act_sq.narrow(1, r, 1).mean(Kind::Float).double_value(&[]);
                format!("{v:.3}")
            })
            .collect();
        println!("   per-row action eps mse {}", per_row.join(" "));
        println!(
            "{t:2} {a:.5} {all:.4} {ea:.4} {x0a:.4} {:.4}",
            e0 * (1.0 - a) / a
        );
    }
}

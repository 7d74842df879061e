//! Diagnostic: how close are a trained planner's first actions to the dataset's actions on
//! dataset states? `cargo run --release -p diffmorl-planner --example action_check -- RUN DATA [N]`
use diffmorl_diffusion::Sampler;
use diffmorl_planner::DiffmorlPlanner;
use std::path::PathBuf;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let run = PathBuf::from(&args[1]);
    let data = diffmorl_data::load(&PathBuf::from(&args[2])).unwrap();
    let n: usize = args.get(3).map_or(64, |s| s.parse().unwrap());
    let mut planner = DiffmorlPlanner::load(&run, tch::Device::Cpu).unwrap();
    let (o, u) = (data.meta().obs_dim, data.meta().act_dim);
    let (mut obs, mut prefs, mut acts) = (Vec::new(), Vec::new(), Vec::new());
    let mut k = 0usize;
    for i in 0..n {
        let t = data.trajectory((i * 7919) % data.len());
        k = (k * 31 + 17) % t.len();
        obs.extend(t.observations[k * o..(k + 1) * o].iter().map(|&v| v as f64));
        prefs.push(t.preference.to_vec());
        acts.extend_from_slice(&t.actions[k * u..(k + 1) * u]);
    }
    let mean: Vec<f64> = (0..u)
        .map(|j| {
            acts.iter()
                .skip(j)
                .step_by(u)
                .map(|&a| a as f64)
                .sum::<f64>()
                / n as f64
        })
        .collect();
    let base: f64 = acts
        .iter()
        .enumerate()
        .map(|(i, &a)| (a as f64 - mean[i % u]).powi(2))
        .sum::<f64>()
        / acts.len() as f64;
    let samplers = [
        ("ddim8", Sampler::ddim(8)),
        ("ddim20", Sampler::ddim(20)),
        ("ddpm", Sampler::Ddpm),
    ];
    for (name, sampler, temp, w) in samplers
        .iter()
        .flat_map(|&(n, s)| [(n, s, 0.5, 1.2), (n, s, 1.0, 1.2), (n, s, 0.5, 0.0)])
    {
        planner
            .set_sampling(Some(sampler), Some(w), Some(temp))
            .unwrap();
        let p: Vec<&[f64]> = prefs.iter().map(|v| v.as_slice()).collect();
        let a = planner.plan(&obs, &p, None).unwrap();
        let mse: f64 = a
            .iter()
            .zip(&acts)
            .map(|(x, y)| (x - *y as f64).powi(2))
            .sum::<f64>()
            / acts.len() as f64;
        println!("{name} temperature {temp} guidance {w}: action MSE {mse:.4} (predicting the mean action: {base:.4}); first planned {:?} data {:?}", &a[..u.min(6)], &acts[..u.min(6)]);
    }
}

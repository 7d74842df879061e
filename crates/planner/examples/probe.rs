use diffmorl_diffusion::Sampler;
use diffmorl_planner::DiffmorlPlanner;
fn main() {
    let run = std::env::args().nth(1).unwrap();
    let mut p = DiffmorlPlanner::load(std::path::Path::new(&run), tch::Device::Cpu).unwrap();
    let pref = [0.5, 0.5];
    for s in [Sampler::Ddpm, Sampler::ddim(20), Sampler::ddim(8)] {
        p.set_sampling(Some(s), Some(1.2)).unwrap();
        for x in [10.0, 2.0, 0.5] {
            let obs: Vec<f64> = (0..8).flat_map(|_| [x, x]).collect();
            let prefs: Vec<&[f64]> = (0..8).map(|_| &pref[..]).collect();
            let a = p.plan(&obs, &prefs).unwrap();
            println!("{s:?} x={x}: {:?}", a.chunks(2).map(|c| format!("{:.2},{:.2}", c[0], c[1])).collect::<Vec<_>>());
        }
    }
}

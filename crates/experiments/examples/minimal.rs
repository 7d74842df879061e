//! The library from end to end in one page: collect an offline dataset on MO-LQR, train
//! DiffMORL briefly, and plan for three preferences, comparing the returns with the
//! task's exact Pareto front.
//!
//! ```text
//! cargo run --release -p diffmorl-experiments --example minimal
//! ```
//!
//! Everything goes through the same calls as `diffmorl train` and `diffmorl eval`; the
//! sizes are small (1 500 steps of a small U-Net; the README's demo trains a larger network
//! for longer), so it runs in well under a minute once built.

use diffmorl_core::{PreferenceBounds, PreferenceSampler, SamplerKind};
use diffmorl_experiments::runs::{self, ConfigChoice, SamplingOverrides, TrainRequest};
use diffmorl_experiments::Algorithm;

const ENV: &str = "MO-LQR-2obj";

fn main() -> anyhow::Result<()> {
    // 1. Data: 200 trajectories of the task's noisy behaviour policy, one preference
    //    each, drawn uniformly from the simplex.
    let sampler = PreferenceSampler::new(SamplerKind::Uniform, PreferenceBounds::simplex(2))?;
    let collect = diffmorl_collect::CollectConfig::new(ENV, 200, 0, sampler);
    let behaviour = diffmorl_envs::behaviour_policy(ENV, 0.3)?;
    let dataset = diffmorl_collect::collect(&collect, behaviour.as_ref(), None, &|_| {})?;
    println!("collected {} trajectories of {ENV}", dataset.len());

    // 2. Train: the cpu preset, shortened; any registered method works the same way.
    let work = tempfile::tempdir()?;
    let run_dir = work.path().join("run");
    let config = ConfigChoice {
        preset: Some("cpu".into()),
        file: None,
        overrides: [
            "horizon=4",
            "dim=16",
            "dim_mults=[1,2]",
            "train.steps=1500",
            "train.batch_size=64",
            "action_weight=10",
            "learning_rate=0.001",
            "train.checkpoint_every=1500",
            "train.log_every=500",
        ]
        .map(String::from)
        .to_vec(),
    };
    let request = TrainRequest {
        config: &config,
        dataset: &dataset,
        dataset_name: "collected in memory",
        run_dir: &run_dir,
        resume: false,
        device: tch::Device::Cpu,
    };
    let diffmorl = Algorithm::parse("diffmorl")?;
    let outcome = runs::train_run(diffmorl, &request, &mut |p| {
        println!("step {}/{}  loss {:.4}", p.step, p.total, p.loss)
    })?;
    println!("trained {} steps", outcome.step);

    // 3. Plan: open the run as an agent and roll it out for three preferences at once.
    let mut loaded = runs::load_agent(&run_dir, tch::Device::Cpu, &SamplingOverrides::default())?;
    let prefs = vec![vec![1.0, 0.0], vec![0.5, 0.5], vec![0.0, 1.0]];
    let returns =
        diffmorl_eval::run_episodes(loaded.agent.as_mut(), ENV, &prefs, 0, 1, &mut |_| {})?;
    let optimal = diffmorl_eval::known_front(ENV, &prefs).expect("MO-LQR has an exact front");
    println!("\npreference    planned return         optimal return");
    for ((w, g), o) in prefs.iter().zip(&returns).zip(&optimal) {
        println!(
            "({:.1}, {:.1})    ({:7.1}, {:7.1})     ({:7.1}, {:7.1})",
            w[0], w[1], g[0], g[1], o[0], o[1]
        );
    }
    // The plan follows the preference: weighting objective 0 fully gives the best return
    // on objective 0, and the other way round (CI runs this example and fails if not).
    anyhow::ensure!(
        returns[0][0] > returns[2][0] && returns[2][1] > returns[0][1],
        "the planned returns do not follow the preference: {returns:?}"
    );
    Ok(())
}

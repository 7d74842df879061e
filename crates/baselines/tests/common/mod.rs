//! What every baseline's integration tests share: MO-LQR data from the task's behaviour
//! policy and the scores of a policy against the exact (Riccati) optimum.
#![allow(dead_code)] // each test file uses its own subset

use diffmorl_core::PreferenceGrid;
use diffmorl_data::Dataset;
use diffmorl_eval::{known_front, run_episodes, Agent};
use diffmorl_train::checkpoint::TrainProgress;

/// The task with a known front.
pub const ENV: &str = "MO-LQR-2obj";

/// `n` trajectories of the LQR behaviour policy with `noise` (0.1: near-expert).
pub fn lqr_data(n: usize, noise: f64, seed: u64) -> Dataset {
    diffmorl_collect::behaviour_dataset(ENV, n, noise, seed).unwrap()
}

/// A progress callback that prints nothing.
pub fn quiet(_: &TrainProgress) {}

/// Tests time and compare numbers on one libtorch thread (reproducible, and the test
/// harness runs several tests at once).
pub fn one_thread() {
    tch::set_num_threads(1);
}

/// How close a policy comes to the exact optimum over 21 preferences.
#[derive(Debug, Clone, Copy)]
pub struct LqrScore {
    /// HV of its returns / HV of the optimal returns.
    pub hv_ratio: f64,
    /// Worst scalarised regret (ωᵀG* − ωᵀG)/|ωᵀG*| over the preferences.
    pub worst_regret: f64,
    /// Correlation of ω₀ with the return on objective 0: a policy that ignored ω would
    /// give one point, whose HV alone is a large share of the front's.
    pub corr_w0_g0: f64,
}

/// Rolls `agent` out on 21 evenly spaced preferences (seed 0) and scores it.
pub fn score_on_lqr(agent: &mut dyn Agent) -> LqrScore {
    let grid = PreferenceGrid::with_count(2, 21).unwrap();
    let returns = run_episodes(agent, ENV, grid.points(), 0, 1, &mut |_| {}).unwrap();
    let optimal = known_front(ENV, grid.points()).unwrap();
    let mut worst: f64 = 0.0;
    for ((w, g), o) in grid.points().iter().zip(&returns).zip(&optimal) {
        let v: f64 = w.iter().zip(g).map(|(a, b)| a * b).sum();
        let vo: f64 = w.iter().zip(o).map(|(a, b)| a * b).sum();
        worst = worst.max((vo - v) / vo.abs());
    }
    let reference = diffmorl_envs::make_env(ENV)
        .unwrap()
        .spec()
        .hv_reference
        .clone();
    let hv_ratio = diffmorl_metrics::hypervolume(&returns, &reference).unwrap()
        / diffmorl_metrics::hypervolume(&optimal, &reference).unwrap();
    let w0: Vec<f64> = grid.points().iter().map(|w| w[0]).collect();
    let g0: Vec<f64> = returns.iter().map(|g| g[0]).collect();
    LqrScore {
        hv_ratio,
        worst_regret: worst,
        corr_w0_g0: correlation(&w0, &g0),
    }
}

/// Pearson correlation.
pub fn correlation(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let cov: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let vx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    let vy: f64 = y.iter().map(|b| (b - my).powi(2)).sum();
    cov / (vx * vy).sqrt().max(1e-12)
}

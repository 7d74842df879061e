//! The grid case study (paper §5.2, Fig. 2).
//!
//! An agent starts bottom-left and makes 4 moves, Up or Right, ending on one of five goals
//! g1..g5 on the anti-diagonal (g_k after k − 1 rights). The training data are random-policy
//! trajectories that happened to end at g2 or g4, labelled with their normalised return as
//! preference. Each method is then asked for every goal (preference and return of g_k) many
//! times; the matrix of achieved-vs-requested goal frequencies and its total-variation
//! distances to the identity measure in-distribution accuracy (g2, g4), interpolation (g3)
//! and extrapolation (g1, g5).

use std::path::Path;

use diffmorl_baselines::mlp_policy::{train_in_memory, MlpPolicyConfig, PolicyKind};
use diffmorl_collect::CollectConfig;
use diffmorl_core::{OverwritePolicy, PreferenceBounds, PreferenceSampler, SamplerKind};
use diffmorl_data::mixup::Augmentation;
use diffmorl_envs::grid::{
    achieved_matrix, case_study_distances, goal_of_return, goal_preference, goal_return, n_goals,
};
use diffmorl_eval::{run_episodes, Agent};
use diffmorl_planner::{train, DiffmorlPlanner, PlannerConfig};
use diffmorl_plot::{Heatmap, PlotOptions};
use diffmorl_train::TrainSettings;
use serde::{Deserialize, Serialize};

use crate::ExperimentError;

const ENV: &str = "MO-Grid";
const SIDE: usize = 4;

/// Settings of the case study.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GridStudyConfig {
    /// Training trajectories (all ending at g2 or g4).
    pub trajectories: usize,
    /// Requests per goal.
    pub episodes_per_goal: usize,
    /// DiffMORL settings.
    pub planner: PlannerConfig,
    /// BC(P) settings (the stand-in for the MLP baseline until MORvS(P) lands).
    pub bc: MlpPolicyConfig,
    /// Seed.
    pub seed: u64,
}

impl Default for GridStudyConfig {
    fn default() -> Self {
        let planner = PlannerConfig {
            horizon: 4,
            dim: 32,
            dim_mults: vec![1, 2],
            train: TrainSettings {
                steps: 2000,
                batch_size: 256,
                checkpoint_every: 2000,
                log_every: 200,
                seed: 0,
            },
            ..PlannerConfig::default()
        };
        let bc = MlpPolicyConfig {
            learning_rate: 1e-3,
            train: TrainSettings {
                steps: 2000,
                batch_size: 256,
                checkpoint_every: 2000,
                ..MlpPolicyConfig::default().train
            },
            ..MlpPolicyConfig::default()
        };
        Self {
            trajectories: 1000,
            episodes_per_goal: 200,
            planner,
            bc,
            seed: 0,
        }
    }
}

/// The outcome for one method.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GridStudyResult {
    /// Method label.
    pub method: String,
    /// `matrix[achieved][requested]`: frequency of reaching goal `achieved` when asked for
    /// `requested` (0-based; columns sum to 1).
    pub matrix: Vec<Vec<f64>>,
    /// ½ Σ_{i ∈ {2,4}} D_TV(G[:, i] ‖ I[:, i]).
    pub in_distribution: f64,
    /// D_TV(G[:, 3] ‖ I[:, 3]).
    pub interpolation: f64,
    /// ½ Σ_{i ∈ {1,5}} D_TV(G[:, i] ‖ I[:, i]).
    pub extrapolation: f64,
}

fn evaluate(
    agent: &mut dyn Agent,
    label: &str,
    episodes: usize,
    seed: u64,
) -> Result<GridStudyResult, ExperimentError> {
    let goals = n_goals(SIDE);
    let prefs: Vec<Vec<f64>> = (0..goals)
        .flat_map(|k| std::iter::repeat_n(goal_preference(SIDE, k), episodes))
        .collect();
    let returns = run_episodes(agent, ENV, &prefs, seed, 1, &mut |_| {})?;
    let pairs: Vec<(usize, Option<usize>)> = returns
        .iter()
        .enumerate()
        .map(|(i, r)| (i / episodes, goal_of_return(SIDE, r)))
        .collect();
    let matrix = achieved_matrix(SIDE, &pairs);
    let (in_distribution, interpolation, extrapolation) = case_study_distances(&matrix);
    Ok(GridStudyResult {
        method: label.into(),
        matrix,
        in_distribution,
        interpolation,
        extrapolation,
    })
}

/// Runs the case study, writing data, runs, heat maps and a table into `out` (which must
/// not exist yet). `log` receives progress lines.
pub fn run_grid_case_study(
    cfg: &GridStudyConfig,
    out: &Path,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<GridStudyResult>, ExperimentError> {
    crate::create_fresh_dir(out)?;
    let sampler = PreferenceSampler::new(SamplerKind::Uniform, PreferenceBounds::simplex(2))?;
    let mut cc = CollectConfig::new(ENV, cfg.trajectories, cfg.seed, sampler);
    cc.label_from_return = true;
    let policy = diffmorl_envs::behaviour_policy(ENV, 0.0)?;
    // The paper's data: random trajectories ending at g2 or g4 (0-based 1 and 3).
    let accept = |r: &[f64]| matches!(goal_of_return(SIDE, r), Some(1) | Some(3));
    let data = diffmorl_collect::collect(&cc, policy.as_ref(), Some(&accept), &|_| {})?;
    diffmorl_data::save(
        &data,
        &out.join("data.safetensors"),
        OverwritePolicy::Refuse,
    )?;
    log(&format!(
        "grid: {} random trajectories ending at g2 or g4",
        data.len()
    ));

    let run_dir = out.join("run-diffmorl");
    let mut pcfg = cfg.planner.clone();
    pcfg.train.seed = cfg.seed;
    let request =
        diffmorl_train::TrainRequest::new(&pcfg, &data, &run_dir).named("data.safetensors");
    train(&request, &mut |p| {
        log(&format!(
            "grid: diffmorl step {}/{} loss {:.4} ({:.1} steps/s)",
            p.step, p.total, p.loss, p.steps_per_sec
        ))
    })?;
    let mut planner = DiffmorlPlanner::load(&run_dir, tch::Device::Cpu)?;
    // Ask for each goal's own return, not ω ⊙ R_max: the requested goal *is* the return.
    let targets: Vec<Vec<f64>> = (0..n_goals(SIDE))
        .flat_map(|k| std::iter::repeat_n(goal_return(SIDE, k), cfg.episodes_per_goal))
        .collect();
    planner.set_return_targets(Some(&targets));
    let mut results = vec![evaluate(
        &mut planner,
        "DiffMORL",
        cfg.episodes_per_goal,
        cfg.seed,
    )?];

    let mut bcfg = cfg.bc.clone();
    bcfg.train.seed = cfg.seed;
    bcfg.data.augmentation = Augmentation::None;
    let mut bc = train_in_memory(
        PolicyKind::Bc,
        &bcfg,
        &data,
        tch::Device::Cpu,
        &mut |s, l| {
            if s % 500 == 0 {
                log(&format!("grid: bc step {s} loss {l:.4}"))
            }
        },
    )?;
    results.push(evaluate(&mut bc, "BC(P)", cfg.episodes_per_goal, cfg.seed)?);

    let mut table = diffmorl_core::markdown::Table::new([
        "method",
        "in-distribution (g2, g4)",
        "interpolation (g3)",
        "extrapolation (g1, g5)",
    ]);
    for r in &results {
        table.row([
            r.method.clone(),
            format!("{:.3}", r.in_distribution),
            format!("{:.3}", r.interpolation),
            format!("{:.3}", r.extrapolation),
        ]);
        // Named by the method's label: `heatmap-diffmorl`, `heatmap-bc-p`.
        let name = format!("heatmap-{}", crate::experiment::slug(&r.method));
        Heatmap::goal_matrix(
            format!("{}: achieved (rows) vs requested (columns)", r.method),
            r.matrix.clone(),
        )
        .write(&out.join(name), &PlotOptions::default())?;
    }
    let mut md = format!(
        "# Grid case study (paper Fig. 2)\n\nTotal-variation distance to the identity (lower is better).\n\n{table}"
    );
    md += &format!(
        "\n{} trajectories, {} requests per goal, DiffMORL {} steps (horizon {}), BC(P) {} steps.\n",
        data.len(),
        cfg.episodes_per_goal,
        pcfg.train.steps,
        pcfg.horizon,
        bcfg.train.steps
    );
    let json = serde_json::to_vec_pretty(&serde_json::json!({"config": cfg, "results": results}))
        .expect("json");
    for (name, bytes) in [
        ("case_study.json", json),
        ("case_study.md", md.clone().into_bytes()),
    ] {
        let p = out.join(name);
        diffmorl_core::io::write_bytes_atomic(&p, OverwritePolicy::Refuse, &bytes)
            .map_err(ExperimentError::io(&p))?;
    }
    log(&md);
    Ok(results)
}

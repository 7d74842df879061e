//! `diffmorl diagnose`: diagnostics of a trained agent (docs/results/diffmorl-diagnosis.md).

use std::path::PathBuf;

use clap::{Args, Subcommand};
use diffmorl_core::PreferenceGrid;
use diffmorl_experiments::diagnose::{action_errors, first_actions, rollout_errors};
use diffmorl_experiments::runs::{self, SamplingOverrides};

/// The diagnostics.
#[derive(Subcommand)]
pub enum DiagnoseCommand {
    /// MO-LQR: the agent's first action at the initial state per ω against the Riccati optimum.
    FirstAction(FirstActionArgs),
    /// DiffMORL: per diffusion step, the first-action error of x̂0 and how much it moves with ω.
    NoiseLevels(NoiseLevelsArgs),
    /// Any method: the agent's action at dataset states (with their trajectory's ω) against
    /// the recorded action, overall and by ω0.
    ActionError(ActionErrorArgs),
    /// D4MORL tasks: the agent's own episodes, its action against the PGMORL expert's at every
    /// state it visits, and when its states leave the data's range.
    RolloutError(RolloutErrorArgs),
}

/// The trained agent a diagnostic loads, with the sampler settings `diffmorl eval` takes.
#[derive(Args)]
pub struct AgentArgs {
    /// Run directory written by `diffmorl train`.
    #[arg(long)]
    run: PathBuf,
    /// ddim or ddpm (DiffMORL; default: the run's).
    #[arg(long)]
    sampler: Option<String>,
    /// DDIM steps (default: the run's).
    #[arg(long)]
    steps: Option<usize>,
    /// Guidance scale w (default: the run's).
    #[arg(long, value_parser = crate::run_cmd::parse_guidance)]
    guidance: Option<f64>,
    /// Sampler noise scale (default: the run's).
    #[arg(long, value_parser = crate::run_cmd::parse_temperature)]
    temperature: Option<f64>,
    /// DiffMORL's return target, unit or front (default: the run's; as `diffmorl eval`).
    #[arg(long)]
    return_target: Option<String>,
    /// DiffMORL's preferences outside the data's range: extrapolate, nearest,
    /// nearest:MARGIN or nearest:MARGIN:MIN_UTILITY (default: the run's; as `diffmorl eval`).
    #[arg(long)]
    support: Option<String>,
    /// Print JSON instead of Markdown.
    #[arg(long)]
    json: bool,
}

impl AgentArgs {
    /// The run's agent on the CPU with these sampler settings.
    fn load(&self) -> anyhow::Result<runs::LoadedAgent> {
        let sampling = SamplingOverrides {
            sampler: self.sampler.clone(),
            steps: self.steps,
            guidance: self.guidance,
            temperature: self.temperature,
            ..Default::default()
        }
        .with_conditioning(self.return_target.as_deref(), self.support.as_deref())?;
        Ok(runs::load_agent(&self.run, tch::Device::Cpu, &sampling)?)
    }

    /// Prints `value` as JSON with `--json`, else as `markdown` renders it.
    fn print<T: serde::Serialize>(
        &self,
        value: &T,
        markdown: impl FnOnce(&T) -> String,
    ) -> anyhow::Result<()> {
        if self.json {
            println!("{}", serde_json::to_string_pretty(value)?);
        } else {
            println!("{}", markdown(value));
        }
        Ok(())
    }
}

/// Arguments of `diffmorl diagnose rollout-error`.
#[derive(Args)]
pub struct RolloutErrorArgs {
    #[command(flatten)]
    agent: AgentArgs,
    /// Dataset whose recorded actions set the error's unit and whose states set the range.
    #[arg(long)]
    dataset: PathBuf,
    /// Number of preferences (a linspace grid for 2 objectives).
    #[arg(long, default_value_t = 51)]
    prefs: usize,
    /// Seed of the episodes, as `diffmorl eval --seed`.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Arguments of `diffmorl diagnose action-error`.
#[derive(Args)]
pub struct ActionErrorArgs {
    #[command(flatten)]
    agent: AgentArgs,
    /// Dataset to draw states from (normally the run's training data, or its complete
    /// version to include the lacking region).
    #[arg(long)]
    dataset: PathBuf,
    /// States drawn.
    #[arg(long, default_value_t = 2048)]
    samples: usize,
    /// Equal bins of ω0 over the dataset's preference range.
    #[arg(long, default_value_t = 6)]
    bins: usize,
    /// Seed of the draw and of the agent.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Arguments of `diffmorl diagnose noise-levels`.
#[derive(Args)]
pub struct NoiseLevelsArgs {
    /// Run directory of a DiffMORL run.
    #[arg(long)]
    run: PathBuf,
    /// Dataset to draw fragments from (normally the run's training data).
    #[arg(long)]
    dataset: PathBuf,
    /// Fragments in the batch.
    #[arg(long, default_value_t = 2048)]
    batch: usize,
    /// Seed of the batch and the noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print JSON instead of Markdown.
    #[arg(long)]
    json: bool,
}

/// Arguments of `diffmorl diagnose first-action`.
#[derive(Args)]
pub struct FirstActionArgs {
    #[command(flatten)]
    agent: AgentArgs,
    /// Number of preferences (a linspace grid for 2 objectives).
    #[arg(long, default_value_t = 11)]
    prefs: usize,
    /// Seed of the reset and the sampler.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Runs a diagnostic.
pub fn run(c: DiagnoseCommand) -> anyhow::Result<()> {
    match c {
        DiagnoseCommand::FirstAction(a) => {
            let mut loaded = a.agent.load()?;
            let env = loaded.data.env_id.clone();
            let grid = PreferenceGrid::with_count(loaded.data.n_objectives, a.prefs)?;
            let s = first_actions(loaded.agent.as_mut(), &env, grid.points(), a.seed)?;
            a.agent.print(&s, |s| s.to_markdown())
        }
        DiagnoseCommand::ActionError(a) => {
            let mut loaded = a.agent.load()?;
            let dataset = runs::load_dataset(&loaded.data.env_id, &a.dataset)?;
            let s = action_errors(loaded.agent.as_mut(), &dataset, a.samples, a.bins, a.seed)?;
            a.agent.print(&s, |s| s.to_markdown())
        }
        DiagnoseCommand::RolloutError(a) => {
            let mut loaded = a.agent.load()?;
            let env = loaded.data.env_id.clone();
            let dataset = runs::load_dataset(&env, &a.dataset)?;
            let file = diffmorl_collect::pgmorl::policy_file_from_env(&env).ok_or_else(|| {
                anyhow::anyhow!(
                    "the rollout-error diagnostic needs {env}'s PGMORL policies: set DIFFMORL_PGMORL to the folder holding {env}.safetensors (see `diffmorl dataset generate --help`)"
                )
            })?;
            use diffmorl_collect::pgmorl::{D4morlBehaviour, PgmorlPolicies, Quality};
            let policies = PgmorlPolicies::load(&file)?;
            let spec = diffmorl_envs::make_env(&env)?.spec().clone();
            let expert = D4morlBehaviour::new(&policies, &spec, Quality::Expert)?;
            let grid = PreferenceGrid::with_count(loaded.data.n_objectives, a.prefs)?;
            let s = rollout_errors(
                loaded.agent.as_mut(),
                &env,
                grid.points(),
                a.seed,
                &dataset,
                &expert,
            )?;
            a.agent.print(&s, |s| s.to_markdown())
        }
        DiagnoseCommand::NoiseLevels(a) => {
            let planner = diffmorl_planner::DiffmorlPlanner::load(&a.run, tch::Device::Cpu)?;
            let env = planner.meta().data.env_id.clone();
            let dataset = runs::load_dataset(&env, &a.dataset)?;
            let levels = planner.noise_level_profile(&dataset, a.batch, a.seed)?;
            if a.json {
                println!("{}", serde_json::to_string_pretty(&levels)?);
            } else {
                println!(
                    "{}",
                    diffmorl_planner::diagnose::noise_levels_markdown(&levels)
                );
            }
            Ok(())
        }
    }
}

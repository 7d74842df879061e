//! `diffmorl train` and `diffmorl eval`.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Args;
use diffmorl_core::PreferenceGrid;
use diffmorl_diffusion::Sampler;
use diffmorl_eval::report::build_report;
use diffmorl_eval::{run_episodes, write_results, EvalReport, EvalSetup};
use diffmorl_planner::{parse_device, train, DiffmorlPlanner, PlannerConfig};
use indicatif::{ProgressBar, ProgressStyle};

/// Arguments of `diffmorl train`.
#[derive(Args)]
pub struct TrainArgs {
    /// Environment id; must match the dataset's (or names it if the dataset has none).
    #[arg(long)]
    pub env: String,
    /// Training data (.safetensors or D4MORL .pkl).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Algorithm: diffmorl, bc (BC(P)) or morvs (MORvS(P)); the other baselines come with a
    /// later release.
    #[arg(long, default_value = "diffmorl")]
    pub algo: String,
    /// Config file (.toml or .json); unset keys take the preset's values.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Preset: cpu (default) or paper.
    #[arg(long, default_value = "cpu")]
    pub preset: String,
    /// Override a config key, e.g. --set train_steps=5000 --set augmentation.kind=none.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Run directory (config, checkpoint, training log).
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the run in --out from its checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    pub device: String,
}

/// Resolves the configuration of `train` from preset, file and overrides.
pub fn resolve_config(a: &TrainArgs) -> anyhow::Result<PlannerConfig> {
    let base = match &a.config {
        Some(f) => PlannerConfig::from_file(f)?,
        None => PlannerConfig::preset(&a.preset)?,
    };
    Ok(base.with_overrides(&a.set)?)
}

/// Resolves an MLP-policy baseline's configuration from preset, file and overrides.
pub fn resolve_policy_config(a: &TrainArgs) -> anyhow::Result<diffmorl_baselines::MlpPolicyConfig> {
    use diffmorl_baselines::MlpPolicyConfig;
    let base = match &a.config {
        Some(f) => MlpPolicyConfig::from_file(f)?,
        None => MlpPolicyConfig::preset(&a.preset)?,
    };
    Ok(base.with_overrides(&a.set)?)
}

/// `diffmorl train`.
pub fn train_cmd(a: TrainArgs) -> anyhow::Result<()> {
    let baseline = diffmorl_baselines::PolicyKind::from_algo(&a.algo);
    if a.algo != "diffmorl" && baseline.is_none() {
        bail!(
            "--algo {}: expected diffmorl, bc or morvs (MODT(P), CQL(P) and MODULI are not implemented yet)",
            a.algo
        );
    }
    let mut dataset = diffmorl_data::load(&a.dataset)?;
    match dataset.meta().env_id.clone() {
        Some(id) if id != a.env => bail!(
            "--env {} but {} was collected on {id}",
            a.env,
            a.dataset.display()
        ),
        Some(_) => {}
        None => {
            let env = diffmorl_envs::make_env(&a.env)?;
            let s = env.spec();
            let m = dataset.meta();
            if (s.obs_dim, s.act_dim, s.n_objectives) != (m.obs_dim, m.act_dim, m.n_objectives) {
                bail!(
                    "{} has (obs {}, act {}, objectives {}) but {} has ({}, {}, {})",
                    a.dataset.display(),
                    m.obs_dim,
                    m.act_dim,
                    m.n_objectives,
                    a.env,
                    s.obs_dim,
                    s.act_dim,
                    s.n_objectives
                );
            }
            dataset.meta_mut().env_id = Some(a.env.clone());
            dataset.meta_mut().objective_names = s.objective_names.clone();
        }
    }
    let device = parse_device(&a.device)?;
    let name = a.dataset.display().to_string();
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("train {bar:30} {pos}/{len} steps  {msg}  ETA {eta}")
            .expect("template"),
    );
    let mut report = |p: &diffmorl_planner::TrainProgress| {
        bar.set_length(p.total as u64);
        bar.set_position(p.step as u64);
        bar.set_message(format!(
            "loss {:.4}  {:.1} steps/s",
            p.loss, p.steps_per_sec
        ));
        if !bar.is_hidden() {
            return;
        }
        // Not a terminal (CI, logs): one line per report.
        eprintln!(
            "train step {}/{} loss {:.5} {:.1} steps/s",
            p.step, p.total, p.loss, p.steps_per_sec
        );
    };
    let outcome = if let Some(kind) = baseline {
        let cfg = resolve_policy_config(&a)?;
        diffmorl_baselines::mlp_policy::train(
            kind,
            &cfg,
            &dataset,
            &name,
            &a.out,
            a.resume,
            device,
            &mut report,
        )?
    } else {
        let cfg = resolve_config(&a)?;
        train(&cfg, &dataset, &name, &a.out, a.resume, device, &mut report)?
    };
    bar.finish_and_clear();
    eprintln!(
        "trained {} steps (final loss {:.5}, {:.1} steps/s); run directory {}",
        outcome.step,
        outcome.final_loss,
        outcome.steps_per_sec,
        a.out.display()
    );
    Ok(())
}

/// Arguments of `diffmorl eval`.
#[derive(Args)]
pub struct EvalArgs {
    /// Run directory written by `diffmorl train`.
    #[arg(long)]
    pub run: PathBuf,
    /// Number of preferences (2 objectives: linspace; 3: a triangular count such as 325).
    #[arg(long)]
    pub prefs: Option<usize>,
    /// Number of evaluation seeds.
    #[arg(long, default_value_t = 3)]
    pub seeds: usize,
    /// Episodes per preference and seed.
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// ddim or ddpm (default: the run's).
    #[arg(long)]
    pub sampler: Option<String>,
    /// DDIM steps (default: the run's).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Guidance scale w (default: the run's).
    #[arg(long)]
    pub guidance: Option<f64>,
    /// Sampler noise scale (default: the run's).
    #[arg(long)]
    pub temperature: Option<f64>,
    /// Complete dataset for Return Mismatch (G*(ω) from its closest-preference trajectory).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Hypervolume reference point (default: the task's).
    #[arg(long = "ref", allow_hyphen_values = true)]
    pub hv_ref: Option<String>,
    /// Results directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace earlier results in --out.
    #[arg(long)]
    pub force: bool,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// Base seed (seed i is base + i).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Evaluates a trained run; returns the report (also written to `--out`).
pub fn eval_cmd(a: EvalArgs) -> anyhow::Result<EvalReport> {
    if !a.force && a.out.join("results.json").exists() {
        bail!(
            "{} already holds results; choose another --out or pass --force",
            a.out.display()
        );
    }
    let device = parse_device(&a.device)?;
    let algo = diffmorl_nets::checkpoint::read_meta_json(&a.run)?["algo"]
        .as_str()
        .unwrap_or("diffmorl")
        .to_string();
    type Loaded = (
        Box<dyn diffmorl_eval::Agent>,
        diffmorl_data::TrainingData,
        serde_json::Value,
    );
    let (mut agent, meta, sampling): Loaded = if diffmorl_baselines::PolicyKind::from_algo(&algo)
        .is_some()
    {
        if a.sampler.is_some()
            || a.steps.is_some()
            || a.guidance.is_some()
            || a.temperature.is_some()
        {
            bail!("--sampler, --steps, --guidance and --temperature apply to diffmorl runs; {} is a {algo} run", a.run.display());
        }
        let policy = diffmorl_baselines::MlpPolicy::load(&a.run, device)?;
        let data = policy.meta().data.clone();
        (Box::new(policy), data, serde_json::Value::Null)
    } else {
        let mut planner = DiffmorlPlanner::load(&a.run, device)?;
        let sampler = match (a.sampler.as_deref(), a.steps) {
            (None, None) => None,
            (Some("ddpm"), None) => Some(Sampler::Ddpm),
            (Some("ddpm"), Some(_)) => {
                bail!("--steps applies to --sampler ddim only (DDPM uses all K steps)")
            }
            (Some("ddim") | None, Some(s)) => Some(Sampler::ddim(s)),
            (Some("ddim"), None) => Some(Sampler::ddim(8)),
            (Some(other), _) => bail!("--sampler {other}: expected ddim or ddpm"),
        };
        planner.set_sampling(sampler, a.guidance, a.temperature)?;
        let data = planner.meta().data.clone();
        let sampling = serde_json::to_value(planner.sampling())?;
        (Box::new(planner), data, sampling)
    };
    let env = diffmorl_envs::make_env(&meta.env_id)?;
    let spec = env.spec().clone();
    let grid = match a.prefs {
        Some(n) => PreferenceGrid::with_count(spec.n_objectives, n).context("--prefs")?,
        None => PreferenceGrid::default_for(spec.n_objectives),
    };
    let mut setup = EvalSetup::for_task(
        &meta.env_id,
        &algo,
        grid.points().to_vec(),
        meta.region.clone(),
        meta.dataset_front.clone(),
    )?;
    if let Some(r) = &a.hv_ref {
        setup.hv_reference = diffmorl_core::preference::parse_vector(r)
            .map_err(anyhow::Error::msg)
            .context("--ref")?;
    }
    if let Some(p) = &a.reference {
        setup = setup.with_rm_reference(&p.display().to_string(), &diffmorl_data::load(p)?)?;
    }
    setup.settings = serde_json::json!({
        "run": a.run.display().to_string(),
        "sampling": sampling,
        "episodes": a.episodes,
        "seeds": a.seeds,
        "device": a.device,
    });
    let runs = rollout_seeds(agent.as_mut(), &setup, a.seed, a.seeds, a.episodes)?;
    let report = build_report(setup, runs)?;
    write_results(&a.out, &report, a.force)?;
    print!("{}", report.to_markdown());
    eprintln!("results in {}", a.out.display());
    Ok(report)
}

/// Runs `seeds` evaluation seeds with a progress bar.
pub fn rollout_seeds(
    agent: &mut dyn diffmorl_eval::Agent,
    setup: &EvalSetup,
    base_seed: u64,
    seeds: usize,
    episodes: usize,
) -> anyhow::Result<Vec<(u64, Vec<Vec<f64>>)>> {
    if seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    let max_steps = diffmorl_envs::make_env(&setup.env_id)?
        .spec()
        .max_episode_steps;
    let mut runs = Vec::new();
    for s in 0..seeds as u64 {
        let seed = base_seed + s;
        let bar = ProgressBar::new((max_steps * episodes) as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "eval seed {prefix} {bar:30} {pos}/{len} env steps  {msg}  {per_sec}  ETA {eta}",
            )
            .expect("template"),
        );
        bar.set_prefix(seed.to_string());
        let start = std::time::Instant::now();
        let returns = run_episodes(
            agent,
            &setup.env_id,
            &setup.prefs,
            seed,
            episodes,
            &mut |p| {
                bar.set_position((p.episode * max_steps + p.step) as u64);
                bar.set_message(format!("{}/{} running", p.running, p.total));
            },
        )?;
        bar.finish_and_clear();
        let secs = start.elapsed().as_secs_f64();
        eprintln!(
            "eval seed {seed}: {} preferences × {episodes} episode(s) in {secs:.1} s",
            setup.prefs.len()
        );
        runs.push((seed, returns));
    }
    Ok(runs)
}

//! `diffmorl dataset …`: stats, convert, make-incomplete, collect, generate, replay.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Args, Subcommand};
use diffmorl_collect::{collect_to_file, CollectConfig};
use diffmorl_core::preference::parse_vector;
use diffmorl_core::{
    LackingRegion, OverwritePolicy, PreferenceBounds, PreferenceSampler, SamplerKind,
};
use indicatif::{ProgressBar, ProgressStyle};

/// Dataset subcommands.
#[derive(Subcommand)]
pub enum DatasetCommand {
    /// Sizes, R_max, preference coverage and the behaviour front's HV/SP.
    Stats(StatsArgs),
    /// Convert between formats (by extension: .safetensors native, .pkl D4MORL pickle).
    Convert(ConvertArgs),
    /// Remove trajectories whose preference lies in L1 balls (paper §4.1).
    MakeIncomplete(IncompleteArgs),
    /// Collect a dataset from a behaviour policy on a built-in task.
    Collect(CollectArgs),
    /// Generate D4MORL-style data on a MuJoCo task from PGMORL's behaviour policies.
    Generate(GenerateArgs),
    /// Replay PGMORL's behaviour policies and compare with their recorded objectives.
    Replay(ReplayArgs),
}

/// Where the policy files come from, for error messages and help texts.
use diffmorl_collect::pgmorl::POLICY_SOURCE;

#[derive(Args)]
pub struct GenerateArgs {
    /// Environment id: MO-HalfCheetah-v2, MO-Hopper-v2, MO-Hopper-v3, MO-Walker2d-v2,
    /// MO-Ant-v2 or MO-Swimmer-v2.
    #[arg(long)]
    env: String,
    /// PGMORL policy file (<env>.safetensors); default: $DIFFMORL_PGMORL/<env>.safetensors.
    #[arg(long)]
    policies: Option<PathBuf>,
    /// expert (deterministic actions) or amateur (perturbed actions).
    #[arg(long, default_value = "expert")]
    quality: String,
    /// Preference distribution: uniform, wide or narrow (D4MORL's High-/Med-/Low-H).
    #[arg(long, default_value = "uniform")]
    preferences: String,
    /// Number of trajectories (D4MORL: 50000).
    #[arg(long, default_value_t = 1000)]
    trajectories: usize,
    /// Master seed (same seed, same data, on any number of threads).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output dataset: .safetensors (native) or .pkl (D4MORL layout, readable by PEDA).
    #[arg(long)]
    out: PathBuf,
    /// Replace OUT if it exists.
    #[arg(long)]
    force: bool,
}

#[derive(Args)]
pub struct ReplayArgs {
    /// Environment id.
    #[arg(long)]
    env: String,
    /// PGMORL policy file; default: $DIFFMORL_PGMORL/<env>.safetensors.
    #[arg(long)]
    policies: Option<PathBuf>,
    /// Policies to replay, e.g. 0,5,17 (default: all).
    #[arg(long)]
    only: Option<String>,
    /// Episodes per policy (reset noise differs between episodes).
    #[arg(long, default_value_t = 1)]
    episodes: usize,
    /// Seed of the reset noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Reset-noise scale: default the task's (1e-3); 0 is the deterministic reset under
    /// which PGMORL recorded its objectives.
    #[arg(long)]
    reset_noise: Option<f64>,
    /// Flag policies whose replayed objectives deviate more than this fraction.
    #[arg(long, default_value_t = 0.05)]
    tolerance: f64,
    /// Print JSON instead of the table.
    #[arg(long)]
    json: bool,
}

fn policy_file(env: &str, given: &Option<PathBuf>) -> anyhow::Result<PathBuf> {
    match given {
        Some(p) => Ok(p.clone()),
        None => diffmorl_collect::pgmorl::policy_file_from_env(env).ok_or_else(|| {
            anyhow::anyhow!(
                "no policy file for {env}: pass --policies FILE or set DIFFMORL_PGMORL to a folder holding {env}.safetensors. {POLICY_SOURCE}"
            )
        }),
    }
}

type Factory =
    Box<dyn Fn() -> Result<Box<dyn diffmorl_envs::MoEnv>, diffmorl_envs::EnvError> + Sync>;

/// Builds copies of `env`, with the MuJoCo reset noise set when one is given.
fn make_task_env(env: &str, reset_noise: Option<f64>) -> anyhow::Result<Factory> {
    diffmorl_envs::make_env(env)?;
    let id = env.to_string();
    match reset_noise {
        None => Ok(Box::new(move || diffmorl_envs::make_env(&id))),
        #[cfg(feature = "mujoco")]
        Some(noise) => {
            use diffmorl_envs::mujoco::{MujocoEnv, Task};
            let task = Task::from_id(env).ok_or_else(|| {
                anyhow::anyhow!("--reset-noise applies to the MuJoCo tasks only (got {env})")
            })?;
            MujocoEnv::new(task)?.set_reset_noise(noise)?;
            Ok(Box::new(move || {
                let mut e = MujocoEnv::new(task)?;
                e.set_reset_noise(noise)?;
                Ok(Box::new(e) as Box<dyn diffmorl_envs::MoEnv>)
            }))
        }
        #[cfg(not(feature = "mujoco"))]
        Some(_) => anyhow::bail!("--reset-noise needs a build with the mujoco feature"),
    }
}

fn generate_cmd(a: GenerateArgs) -> anyhow::Result<()> {
    use diffmorl_collect::pgmorl::{generate_to_file, GenerateConfig, PgmorlPolicies, Quality};
    refuse_existing(&a.out, a.force)?;
    diffmorl_data::Format::from_path(&a.out)?;
    let quality: Quality = a.quality.parse().map_err(anyhow::Error::msg)?;
    let preferences: SamplerKind = a.preferences.parse().map_err(anyhow::Error::msg)?;
    diffmorl_envs::make_env(&a.env)?;
    let file = policy_file(&a.env, &a.policies)?;
    let policies = PgmorlPolicies::load(&file)?;
    let cfg = GenerateConfig {
        env_id: a.env.clone(),
        quality,
        preferences,
        n_trajectories: a.trajectories,
        seed: a.seed,
    };
    eprintln!(
        "generate: {} {}-{} from {} PGMORL policies ({}), {} trajectories on {} threads",
        a.env,
        quality.name(),
        a.preferences,
        policies.len(),
        file.display(),
        a.trajectories,
        rayon::current_num_threads()
    );
    let bar = ProgressBar::new(a.trajectories as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "generate {bar:40} {pos}/{len} trajectories  {per_sec}  ETA {eta}",
        )
        .expect("template"),
    );
    let start = std::time::Instant::now();
    let w = generate_to_file(
        &cfg,
        &policies,
        &|k| bar.set_position(k as u64),
        &a.out,
        policy(a.force),
    )?;
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    eprintln!(
        "wrote {} ({} trajectories, {} steps) in {secs:.1} s ({:.1} trajectories/s)",
        a.out.display(),
        w.trajectories,
        w.steps,
        w.trajectories as f64 / secs
    );
    Ok(())
}

fn replay_cmd(a: ReplayArgs) -> anyhow::Result<()> {
    use diffmorl_collect::pgmorl::{replay, PgmorlPolicies};
    let file = policy_file(&a.env, &a.policies)?;
    let policies = PgmorlPolicies::load(&file)?;
    let indices: Vec<usize> = match &a.only {
        Some(s) => s
            .split(',')
            .map(|x| {
                x.trim()
                    .parse::<usize>()
                    .map_err(|_| anyhow::anyhow!("--only: '{x}' is not a policy index"))
            })
            .collect::<anyhow::Result<_>>()?,
        None => (0..policies.len()).collect(),
    };
    let make = make_task_env(&a.env, a.reset_noise)?;
    let rows = replay(&policies, &*make, &indices, a.episodes, a.seed)?;
    let outside: Vec<&diffmorl_collect::pgmorl::ReplayRow> = rows
        .iter()
        .filter(|r| r.worst_deviation() > a.tolerance)
        .collect();
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "env": a.env,
                "policies": file.display().to_string(),
                "episodes": a.episodes,
                "tolerance": a.tolerance,
                "rows": rows,
                "outside": outside.iter().map(|r| r.policy).collect::<Vec<_>>(),
            }))?
        );
        return Ok(());
    }
    let fmt = |v: &[f64], prec: usize| {
        v.iter()
            .map(|x| format!("{x:.prec$}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut table =
        diffmorl_core::markdown::Table::new(["policy", "recorded", "replayed", "ratio", "length"]);
    for r in &rows {
        let mark = if r.worst_deviation() > a.tolerance {
            " **"
        } else {
            ""
        };
        table.row([
            format!("{}{mark}", r.policy),
            fmt(&r.recorded, 1),
            fmt(&r.replayed, 1),
            fmt(&r.ratio, 3),
            format!("{:.0}", r.mean_length),
        ]);
    }
    print!("{table}");
    let worst = rows.iter().map(|r| r.worst_deviation()).fold(0.0, f64::max);
    let median = {
        let mut d: Vec<f64> = rows.iter().map(|r| r.worst_deviation()).collect();
        d.sort_by(f64::total_cmp);
        d[d.len() / 2]
    };
    println!(
        "\n{}: {} policies replayed ({} episode(s) each, reset noise {}), {} outside ±{:.0} % (marked **); median worst deviation {:.2} %, largest {:.2} %",
        a.env,
        rows.len(),
        a.episodes,
        a.reset_noise.map_or("1e-3 (the task's)".to_string(), |n| n.to_string()),
        outside.len(),
        100.0 * a.tolerance,
        100.0 * median,
        100.0 * worst
    );
    Ok(())
}

#[derive(Args)]
pub struct StatsArgs {
    /// Dataset file (.pkl or .safetensors).
    file: PathBuf,
    /// Hypervolume reference point (default: the environment's, else the origin).
    #[arg(long = "ref", allow_hyphen_values = true)]
    reference: Option<String>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct ConvertArgs {
    /// Input dataset.
    input: PathBuf,
    /// Output dataset; must not exist unless --force.
    output: PathBuf,
    /// Replace OUT if it exists.
    #[arg(long)]
    force: bool,
}

#[derive(Args)]
pub struct IncompleteArgs {
    /// Input dataset.
    input: PathBuf,
    /// Output dataset; must not exist unless --force.
    output: PathBuf,
    /// Centre of a lacking ball (a preference, e.g. 0.5,0.5); repeat with one --radius each.
    #[arg(long = "center", required = true)]
    centers: Vec<String>,
    /// Radius r of the matching ball; it removes ‖ω − c‖₁ ≤ r · n_objectives.
    #[arg(long = "radius", required = true)]
    radii: Vec<f64>,
    /// Replace OUT if it exists.
    #[arg(long)]
    force: bool,
}

#[derive(Args)]
pub struct CollectArgs {
    /// Environment id (see `diffmorl envs`).
    #[arg(long)]
    env: String,
    /// Number of trajectories.
    #[arg(long, default_value_t = 1000)]
    trajectories: usize,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Standard deviation of the behaviour policy's Gaussian action noise.
    #[arg(long, default_value_t = 0.1)]
    noise: f64,
    /// Preference distribution: uniform, wide or narrow (D4MORL's High-/Med-/Low-H).
    #[arg(long, default_value = "uniform")]
    preferences: String,
    /// Lower preference bound per objective (default 0 each).
    #[arg(long)]
    pref_min: Option<String>,
    /// Upper preference bound per objective (default 1 each).
    #[arg(long)]
    pref_max: Option<String>,
    /// MO-Grid only: keep trajectories ending at these goals (1-based), e.g. 2,4 as in
    /// the paper's case study; preferences are then the normalised returns.
    #[arg(long)]
    goals: Option<String>,
    /// Output dataset (.safetensors or .pkl).
    #[arg(long)]
    out: PathBuf,
    /// Replace OUT if it exists.
    #[arg(long)]
    force: bool,
}

fn policy(force: bool) -> OverwritePolicy {
    if force {
        OverwritePolicy::Replace
    } else {
        OverwritePolicy::Refuse
    }
}

fn refuse_existing(path: &std::path::Path, force: bool) -> anyhow::Result<()> {
    if !force && path.exists() {
        bail!(
            "{} already exists; refusing to overwrite it (choose another path or pass --force)",
            path.display()
        );
    }
    Ok(())
}

pub fn run(cmd: DatasetCommand) -> anyhow::Result<()> {
    match cmd {
        DatasetCommand::Stats(a) => stats(a),
        DatasetCommand::Convert(a) => {
            refuse_existing(&a.output, a.force)?;
            diffmorl_data::Format::from_path(&a.output)?;
            let d = diffmorl_data::load(&a.input)?;
            diffmorl_data::save(&d, &a.output, policy(a.force))?;
            eprintln!(
                "wrote {} ({} trajectories, {} steps)",
                a.output.display(),
                d.len(),
                d.n_steps()
            );
            Ok(())
        }
        DatasetCommand::MakeIncomplete(a) => {
            refuse_existing(&a.output, a.force)?;
            diffmorl_data::Format::from_path(&a.output)?;
            let d = diffmorl_data::load(&a.input)?;
            let centers = a
                .centers
                .iter()
                .map(|c| parse_vector(c).map_err(anyhow::Error::msg))
                .collect::<anyhow::Result<Vec<_>>>()
                .context("--center")?;
            let region = LackingRegion::new(centers, a.radii.clone(), d.meta().n_objectives)?;
            let out = diffmorl_data::make_incomplete(&d, &region)?;
            diffmorl_data::save(&out, &a.output, policy(a.force))?;
            eprintln!(
                "kept {} of {} trajectories ({} removed); wrote {}",
                out.len(),
                d.len(),
                d.len() - out.len(),
                a.output.display()
            );
            Ok(())
        }
        DatasetCommand::Collect(a) => collect_cmd(a),
        DatasetCommand::Generate(a) => generate_cmd(a),
        DatasetCommand::Replay(a) => replay_cmd(a),
    }
}

fn stats(a: StatsArgs) -> anyhow::Result<()> {
    let d = diffmorl_data::load(&a.file)?;
    // A label no task answers to is a damaged or foreign file: every other command would
    // refuse it, so its statistics are not printed as if it were fine.
    if let Some(id) = &d.meta().env_id {
        diffmorl_envs::make_env(id)
            .with_context(|| format!("{}: labelled with task '{id}'", a.file.display()))?;
    }
    let reference = match &a.reference {
        Some(r) => parse_vector(r)
            .map_err(anyhow::Error::msg)
            .context("--ref")?,
        None => diffmorl_data::stats::default_reference(&d),
    };
    if reference.len() != d.meta().n_objectives {
        bail!(
            "--ref has {} values but {} has {} objectives",
            reference.len(),
            a.file.display(),
            d.meta().n_objectives
        );
    }
    let s = diffmorl_data::stats::dataset_stats(&d, &reference)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        print!("{}", s.to_text());
    }
    Ok(())
}

fn collect_cmd(a: CollectArgs) -> anyhow::Result<()> {
    refuse_existing(&a.out, a.force)?;
    diffmorl_data::Format::from_path(&a.out)?;
    let env = diffmorl_envs::make_env(&a.env)?;
    let n = env.spec().n_objectives;
    let kind: SamplerKind = a.preferences.parse().map_err(anyhow::Error::msg)?;
    let parse_bound = |s: &Option<String>, default: f64, flag: &str| -> anyhow::Result<Vec<f64>> {
        match s {
            Some(s) => {
                let v = parse_vector(s)
                    .map_err(anyhow::Error::msg)
                    .context(flag.to_string())?;
                if v.len() != n {
                    bail!(
                        "{flag} has {} values but {} has {n} objectives",
                        v.len(),
                        a.env
                    );
                }
                Ok(v)
            }
            None => Ok(vec![default; n]),
        }
    };
    let bounds = PreferenceBounds::new(
        parse_bound(&a.pref_min, 0.0, "--pref-min")?,
        parse_bound(&a.pref_max, 1.0, "--pref-max")?,
    )
    .context("--pref-min/--pref-max")?;
    let sampler = PreferenceSampler::new(kind, bounds)?;
    if !(a.noise.is_finite() && a.noise >= 0.0) {
        bail!("--noise must be a finite number >= 0 (got {})", a.noise);
    }
    let behaviour = diffmorl_envs::behaviour_policy(&a.env, a.noise)?;
    let mut cfg = CollectConfig::new(&a.env, a.trajectories, a.seed, sampler);
    let goals: Option<Vec<usize>> = match &a.goals {
        Some(g) => {
            if !a.env.starts_with("MO-Grid") {
                bail!("--goals applies to MO-Grid only (got --env {})", a.env);
            }
            cfg.label_from_return = true;
            Some(
                g.split(',')
                    .map(|x| {
                        x.trim()
                            .parse::<usize>()
                            .map_err(|_| anyhow::anyhow!("--goals: '{x}' is not a goal number"))
                    })
                    .collect::<anyhow::Result<Vec<usize>>>()
                    .and_then(|goals| {
                        // The grid the collector steps is 4 × 4 (goal_of_return(4, …) below).
                        let n = diffmorl_envs::grid::n_goals(4);
                        match goals.iter().find(|&&k| k == 0 || k > n) {
                            Some(k) => {
                                bail!("--goals: MO-Grid has goals 1 to {n}, there is no goal {k}")
                            }
                            None => Ok(goals),
                        }
                    })?,
            )
        }
        None => None,
    };
    let accept = goals.map(|goals| {
        // goal_of_return is 0-based; --goals uses the paper's g1..g5.
        move |ret: &[f64]| {
            diffmorl_envs::grid::goal_of_return(4, ret).is_some_and(|g| goals.contains(&(g + 1)))
        }
    });
    let bar = ProgressBar::new(a.trajectories as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "collect {bar:40} {pos}/{len} trajectories  {per_sec}  ETA {eta}",
        )
        .expect("template"),
    );
    let progress = |k: usize| bar.set_position(k as u64);
    let w = collect_to_file(
        &cfg,
        behaviour.as_ref(),
        accept
            .as_ref()
            .map(|f| f as &(dyn Fn(&[f64]) -> bool + Sync)),
        &progress,
        &a.out,
        policy(a.force),
    )?;
    bar.finish_and_clear();
    eprintln!(
        "wrote {} ({} trajectories, {} steps)",
        a.out.display(),
        w.trajectories,
        w.steps
    );
    Ok(())
}

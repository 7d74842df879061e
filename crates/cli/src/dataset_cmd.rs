//! `diffmorl dataset …`: stats, convert, make-incomplete, collect.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Args, Subcommand};
use diffmorl_core::preference::parse_vector;
use diffmorl_core::{
    LackingRegion, OverwritePolicy, PreferenceBounds, PreferenceSampler, SamplerKind,
};
use diffmorl_data::{collect, CollectConfig, Dataset};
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
    }
}

fn default_reference(d: &Dataset) -> Vec<f64> {
    d.meta()
        .env_id
        .as_deref()
        .and_then(|id| diffmorl_envs::make_env(id).ok())
        .map(|e| e.spec().hv_reference.clone())
        .unwrap_or_else(|| vec![0.0; d.meta().n_objectives])
}

fn stats(a: StatsArgs) -> anyhow::Result<()> {
    let d = diffmorl_data::load(&a.file)?;
    let reference = match &a.reference {
        Some(r) => parse_vector(r)
            .map_err(anyhow::Error::msg)
            .context("--ref")?,
        None => default_reference(&d),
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
    )?;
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
                    .collect::<anyhow::Result<_>>()?,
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
    let d = collect(
        &cfg,
        behaviour.as_ref(),
        accept
            .as_ref()
            .map(|f| f as &(dyn Fn(&[f64]) -> bool + Sync)),
        &progress,
    )?;
    bar.finish_and_clear();
    diffmorl_data::save(&d, &a.out, policy(a.force))?;
    eprintln!(
        "wrote {} ({} trajectories, {} steps)",
        a.out.display(),
        d.len(),
        d.n_steps()
    );
    Ok(())
}

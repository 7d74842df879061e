//! `diffmorl train`, `diffmorl distill` and `diffmorl eval`.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Args;
use diffmorl_eval::{write_results, EvalReport};
use diffmorl_experiments::runs::{self, ConfigChoice, EvalSpec, SamplingOverrides};
use diffmorl_experiments::Algorithm;
use diffmorl_planner::distill::{self, DistillSettings};
use diffmorl_planner::parse_device;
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
    /// Algorithm: a registered method's name (`diffmorl methods` lists them).
    #[arg(long, default_value = "diffmorl")]
    pub algo: String,
    /// Config file (.toml or .json); unset keys take the preset's values.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Preset: cpu (default) or paper.
    #[arg(long, default_value = "cpu")]
    pub preset: String,
    /// Override a config key, e.g. --set train.steps=5000 --set data.augmentation.kind=none (the flat `train_steps`, `augmentation.…` of older configurations are aliases).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Run directory: config.json, checkpoint.safetensors and the training log,
    /// train_log.csv (step,loss) and train_log.jsonl (always written: the same rows as
    /// JSON lines {"global_step", "train/loss"} in morl-baselines' key style, for wandb or
    /// TensorBoard; rewritten with every checkpoint, so --resume repeats no step).
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the run in --out from its checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    pub device: String,
}

/// `diffmorl train`.
pub fn train_cmd(a: TrainArgs) -> anyhow::Result<()> {
    let algo = Algorithm::parse(&a.algo).context("--algo")?;
    let choice = ConfigChoice {
        preset: Some(a.preset.clone()),
        file: a.config.clone(),
        overrides: a.set.clone(),
    };
    let dataset = runs::load_dataset(&a.env, &a.dataset)?;
    let device = parse_device(&a.device)?;
    let name = a.dataset.display().to_string();
    let bar = train_bar();
    let mut report = |p: &diffmorl_planner::TrainProgress| report_progress(&bar, p);
    let request = runs::TrainRequest {
        config: &choice,
        dataset: &dataset,
        dataset_name: &name,
        run_dir: &a.out,
        resume: a.resume,
        device,
    };
    let outcome = runs::train_run(algo, &request, &mut report)?;
    bar.finish_and_clear();
    let threads = tch::get_num_threads();
    eprintln!(
        "trained {} {} steps (final loss {:.5}, {:.1} steps/s on {threads} libtorch thread{}); run directory {}",
        algo.label(),
        outcome.step,
        outcome.final_loss,
        outcome.steps_per_sec,
        if threads == 1 { "" } else { "s" },
        a.out.display()
    );
    Ok(())
}

/// The progress bar of a training run.
fn train_bar() -> ProgressBar {
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("train {bar:30} {pos}/{len} steps  {msg}  ETA {eta}")
            .expect("template"),
    );
    bar
}

/// Shows a training run's progress on `bar`, or as one line per report where the bar is
/// hidden (not a terminal: CI, logs).
fn report_progress(bar: &ProgressBar, p: &diffmorl_planner::TrainProgress) {
    crate::busy::warn_once();
    bar.set_length(p.total as u64);
    bar.set_position(p.step as u64);
    bar.set_message(format!(
        "loss {:.4}  {:.1} steps/s",
        p.loss, p.steps_per_sec
    ));
    if bar.is_hidden() {
        eprintln!(
            "train step {}/{} loss {:.5} {:.1} steps/s",
            p.step, p.total, p.loss, p.steps_per_sec
        );
    }
}

/// Arguments of `diffmorl distill`.
#[derive(Args)]
pub struct DistillArgs {
    /// The teacher: a trained DiffMORL run directory.
    #[arg(long)]
    pub run: PathBuf,
    /// The teacher's training data (default: the path its run recorded).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// The student's run directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Network evaluations per decision of the student (its DDIM steps; the teacher's
    /// steps must include them: 1, 2, 4 or 8 of the default 8).
    #[arg(long, default_value_t = 1)]
    pub evals: usize,
    /// Distillation steps.
    #[arg(long, default_value_t = DistillSettings::default().train_steps)]
    pub steps: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = DistillSettings::default().learning_rate)]
    pub lr: f64,
    /// Fragments per batch.
    #[arg(long, default_value_t = DistillSettings::default().batch_size)]
    pub batch: usize,
    /// Share of each batch whose preference is drawn uniformly from the simplex (the rest
    /// keep their fragment's).
    #[arg(long, default_value_t = DistillSettings::default().uniform_preferences)]
    pub uniform_preferences: f64,
    /// Seed of the distillation's batches and noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Continue the distillation in --out from its checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    pub device: String,
}

/// `diffmorl distill`.
pub fn distill_cmd(a: DistillArgs) -> anyhow::Result<()> {
    let device = parse_device(&a.device)?;
    let teacher = diffmorl_planner::checkpoint::load(&a.run)?;
    let data_path = match &a.dataset {
        Some(p) => p.clone(),
        None => {
            let recorded = PathBuf::from(&teacher.meta.data.dataset_name);
            if !recorded.is_file() {
                bail!(
                    "{}: the teacher's recorded dataset '{}' is not a file here; pass --dataset",
                    a.run.display(),
                    recorded.display()
                );
            }
            recorded
        }
    };
    let dataset = runs::load_dataset(&teacher.meta.data.env_id, &data_path)?;
    let settings = DistillSettings {
        evals: a.evals,
        train_steps: a.steps,
        learning_rate: a.lr,
        batch_size: a.batch,
        uniform_preferences: a.uniform_preferences,
        seed: a.seed,
    };
    let config = distill::student_config(&teacher.meta.config, &a.run, teacher.step, &settings);
    let name = data_path.display().to_string();
    let request = distill::TrainRequest::new(&config, &dataset, &a.out)
        .named(&name)
        .resume(a.resume)
        .device(device);
    let bar = train_bar();
    let outcome = distill::distill(&a.run, &request, &mut |p| report_progress(&bar, p))?;
    bar.finish_and_clear();
    eprintln!(
        "distilled {} into {} network evaluation{} per decision: {} steps (final loss {:.5}, {:.1} steps/s); run directory {}",
        a.run.display(),
        a.evals,
        if a.evals == 1 { "" } else { "s" },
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
    #[arg(long, default_value_t = 3, value_parser = crate::experiment_cmd::parse_at_least_one)]
    pub seeds: usize,
    /// Most preferences rolled out at once: more run in batches of this size, one after
    /// another, which bounds the memory an evaluation holds (the environments' seeds do not
    /// depend on it; the planner's noise of each later batch is its own).
    #[arg(long, default_value_t = diffmorl_eval::DEFAULT_BATCH,
          value_parser = crate::experiment_cmd::parse_at_least_one)]
    pub batch: usize,
    /// Episodes per preference and seed.
    #[arg(long, default_value_t = 1, value_parser = crate::experiment_cmd::parse_at_least_one)]
    pub episodes: usize,
    /// ddim, ddpm or dpm2m (DPM-Solver++(2M)) (default: the run's).
    #[arg(long)]
    pub sampler: Option<String>,
    /// Steps of ddim or dpm2m (default: the run's; 8 for dpm2m).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Guidance scale w (default: the run's).
    #[arg(long, value_parser = crate::run_cmd::parse_guidance)]
    pub guidance: Option<f64>,
    /// Sampler noise scale (default: the run's).
    #[arg(long, value_parser = crate::run_cmd::parse_temperature)]
    pub temperature: Option<f64>,
    /// DiffMORL's return target: unit (ω ⊙ 1, the paper's) or front (the training data's
    /// best return for ω) (default: the run's).
    #[arg(long)]
    pub return_target: Option<String>,
    /// DiffMORL's preferences outside the data's range: extrapolate (condition on them as
    /// asked, the paper's), nearest (plan for the nearest one inside the range),
    /// nearest:MARGIN (up to MARGIN, in preference units, further inside) or
    /// nearest:MARGIN:MIN_UTILITY (the range where the data's median utility around a
    /// preference is at least MIN_UTILITY) (default: the run's).
    #[arg(long)]
    pub support: Option<String>,
    /// Complete dataset for Return Mismatch (G*(ω) from its closest-preference trajectory).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Hypervolume reference point (default: the task's; recorded in every output).
    #[arg(long = "ref", allow_hyphen_values = true)]
    pub hv_ref: Option<String>,
    /// Results directory: results.json, returns.csv, summary.md, pareto.png/svg and
    /// metrics.jsonl (always written: one JSON line with morl-baselines' keys global_step,
    /// eval/hypervolume, eval/sparsity, eval/eum, eval/cardinality, eval/igd (with a
    /// reference front), eval/rm_interpolation and eval/rm_all (with --reference), the
    /// means over the seeds, and hv_reference, eum_weights, igd_reference).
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
    // Checked before the (long) evaluation, not when its results are written.
    if a.out.exists() && !a.out.is_dir() {
        bail!(
            "--out {} is a file; the results go into a directory (choose another --out)",
            a.out.display()
        );
    }
    if !a.force && a.out.join("results.json").exists() {
        bail!(
            "{} already holds results; choose another --out or pass --force",
            a.out.display()
        );
    }
    // One writer per --out, and a folder that cannot be made or written is refused now.
    let made = diffmorl_core::io::MadeHere::before(&a.out, &[diffmorl_core::io::LOCK_FILE]);
    std::fs::create_dir_all(&a.out)
        .and_then(|()| diffmorl_core::io::lock_dir(&a.out))
        .with_context(|| format!("--out {}", a.out.display()))?;
    made.clean_up_after("results.json", || evaluate_into(&a))
}

/// The evaluation of `eval_cmd` once its output folder is locked.
fn evaluate_into(a: &EvalArgs) -> anyhow::Result<EvalReport> {
    let device = parse_device(&a.device)?;
    let sampling = SamplingOverrides {
        sampler: a.sampler.clone(),
        steps: a.steps,
        guidance: a.guidance,
        temperature: a.temperature,
        ..Default::default()
    }
    .with_conditioning(a.return_target.as_deref(), a.support.as_deref())?;
    let mut loaded = runs::load_agent(&a.run, device, &sampling)?;
    let hv_reference = match &a.hv_ref {
        Some(r) => Some(
            diffmorl_core::preference::parse_vector(r)
                .map_err(anyhow::Error::msg)
                .context("--ref")?,
        ),
        None => None,
    };
    let spec = EvalSpec {
        prefs: a.prefs,
        seeds: a.seeds,
        episodes: a.episodes,
        seed: a.seed,
        reference: a.reference.clone(),
        hv_reference,
        label: None,
        batch: a.batch,
    };
    let report = evaluate_with_progress(&mut loaded, &a.run, &spec, &a.device)?;
    write_results(&a.out, &report, a.force)?;
    print!("{}", report.to_markdown());
    eprintln!("results in {}", a.out.display());
    Ok(report)
}

/// [`runs::evaluate`] with a progress bar per seed, and a line per finished batch where
/// the preferences run in several batches (the bar is not drawn off a terminal).
pub fn evaluate_with_progress(
    loaded: &mut runs::LoadedAgent,
    run: &std::path::Path,
    spec: &EvalSpec,
    device_name: &str,
) -> anyhow::Result<EvalReport> {
    let max_steps = diffmorl_envs::make_env(&loaded.data.env_id)?
        .spec()
        .max_episode_steps;
    let n_prefs = spec.prefs;
    let bar = ProgressBar::new((max_steps * spec.episodes) as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "eval seed {prefix} {bar:30} {pos}/{len} env steps  {msg}  {per_sec}  ETA {eta}",
        )
        .expect("template"),
    );
    let mut batch_start = std::time::Instant::now();
    let report = runs::evaluate(
        loaded,
        run,
        spec,
        device_name,
        &mut |seed, p| {
            crate::busy::warn_once();
            if p.step == 0 {
                batch_start = std::time::Instant::now();
            }
            bar.set_prefix(seed.to_string());
            bar.set_length((max_steps * spec.episodes * p.batches) as u64);
            let done = (p.episode * p.batches + p.batch) * max_steps;
            bar.set_position((done + p.step) as u64);
            let batch = if p.batches > 1 {
                format!("batch {}/{}: ", p.batch + 1, p.batches)
            } else {
                String::new()
            };
            bar.set_message(format!("{batch}{}/{} running", p.running, p.total));
            if p.batches > 1 && p.running == 0 {
                bar.suspend(|| {
                    eprintln!(
                        "eval seed {seed}: episode {}/{}, batch {}/{} ({} preferences) in {:.1} s",
                        p.episode + 1,
                        spec.episodes,
                        p.batch + 1,
                        p.batches,
                        p.total,
                        batch_start.elapsed().as_secs_f64()
                    )
                });
            }
        },
        &mut |seed, secs| {
            bar.reset();
            eprintln!(
                "eval seed {seed}: {} preferences × {} episode(s) in {secs:.1} s",
                n_prefs.map_or("default".to_string(), |n| n.to_string()),
                spec.episodes
            );
        },
    )?;
    bar.finish_and_clear();
    Ok(report)
}

/// `--guidance`, checked at parse time against the sampler's bounds.
pub(crate) fn parse_guidance(s: &str) -> Result<f64, String> {
    let w: f64 = s.parse().map_err(|e| format!("{e}"))?;
    diffmorl_diffusion::check_guidance(w).map_err(|e| e.to_string())?;
    Ok(w)
}

/// `--temperature`, checked at parse time against the sampler's bounds.
pub(crate) fn parse_temperature(s: &str) -> Result<f64, String> {
    let t: f64 = s.parse().map_err(|e| format!("{e}"))?;
    diffmorl_diffusion::check_temperature(t).map_err(|e| e.to_string())?;
    Ok(t)
}

//! `diffmorl experiment run|prepare|list|slurm` and `diffmorl report`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::{Args, Subcommand};
use diffmorl_experiments::experiment::{self, CellOutcome, ExperimentConfig, RunOptions};
use diffmorl_experiments::report;
use diffmorl_planner::parse_device;

/// `diffmorl experiment …`.
#[derive(Subcommand)]
pub enum ExperimentCommand {
    /// Train and evaluate every cell (dataset × algorithm × seed); finished cells are skipped,
    /// interrupted ones resume.
    Run(RunArgs),
    /// Make the experiment's datasets (generate / collect / load, incomplete variants).
    Prepare(CommonArgs),
    /// List the cells with their index and state.
    List(CommonArgs),
    /// Write a Slurm job-array script, one cell per array task.
    Slurm(SlurmArgs),
}

/// Arguments shared by the experiment commands.
#[derive(Args)]
pub struct CommonArgs {
    /// The experiment file (TOML).
    pub config: PathBuf,
    /// Output directory (default: results/<experiment name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Arguments of `experiment run`.
#[derive(Args)]
pub struct RunArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Cells in parallel (at least 1).
    #[arg(long, default_value_t = 1, value_parser = parse_at_least_one)]
    jobs: usize,
    /// Run only this cell (repeatable; indices from `experiment list`).
    #[arg(long = "cell")]
    cells: Vec<usize>,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// Arguments of `experiment slurm`.
#[derive(Args)]
pub struct SlurmArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Extra `#SBATCH` header line (repeatable), e.g. "--gres=gpu:1" or "--time=04:00:00".
    #[arg(long = "sbatch", allow_hyphen_values = true)]
    sbatch: Vec<String>,
    /// Device each task uses.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Where to write the script (default: OUT/slurm.sh).
    #[arg(long)]
    script: Option<PathBuf>,
}

/// Arguments of `diffmorl report`.
#[derive(Args)]
pub struct ReportArgs {
    /// Result directories (experiment outputs, or any folders holding cells).
    #[arg(required = true)]
    pub results: Vec<PathBuf>,
    /// Where to write tables.md, tables.csv and figures/.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an earlier report in --out.
    #[arg(long)]
    pub force: bool,
}

fn load(a: &CommonArgs) -> anyhow::Result<(ExperimentConfig, PathBuf)> {
    let cfg = ExperimentConfig::from_file(&a.config)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| Path::new("results").join(&cfg.name));
    Ok((cfg, out))
}

fn log(line: &str) {
    eprintln!("[{}] {line}", clock());
}

/// Seconds since the first call, as mm:ss (progress lines of long runs).
fn clock() -> String {
    static START: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();
    let s = START
        .get_or_init(std::time::Instant::now)
        .elapsed()
        .as_secs();
    format!("{:02}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
}

/// Runs an experiment command.
pub fn run(cmd: ExperimentCommand) -> anyhow::Result<()> {
    match cmd {
        ExperimentCommand::Run(a) => {
            let (cfg, out) = load(&a.common)?;
            let device = parse_device(&a.device)?;
            let cells = cfg.cells();
            log(&format!(
                "experiment {}: {} cells into {}",
                cfg.name,
                cells.len(),
                out.display()
            ));
            let opts = RunOptions {
                jobs: a.jobs,
                only: a.cells.clone(),
                device,
                device_name: a.device.clone(),
            };
            let outcomes = experiment::run(&cfg, &out, &opts, &log)?;
            let (mut done, mut skipped, mut failed) = (0, 0, 0);
            for (cell, o) in &outcomes {
                match o {
                    CellOutcome::AlreadyDone => skipped += 1,
                    CellOutcome::Done(_) => done += 1,
                    CellOutcome::Failed(e) => {
                        failed += 1;
                        eprintln!("cell {} ({}): {e}", cell.index, cell.dir(&out).display());
                    }
                }
            }
            log(&format!(
                "{done} cells done now, {skipped} already finished, {failed} failed; `diffmorl report {}` builds the tables",
                out.display()
            ));
            if failed > 0 {
                bail!("{failed} of {} cells failed", outcomes.len());
            }
            Ok(())
        }
        ExperimentCommand::Prepare(a) => {
            let (cfg, out) = load(&a)?;
            for d in &cfg.datasets {
                let p = experiment::prepare_dataset(d, &out, &log)?;
                println!("{}: {}", d.name, p.train.display());
            }
            Ok(())
        }
        ExperimentCommand::List(a) => {
            let (cfg, out) = load(&a)?;
            println!("index  state        dataset / algorithm / seed");
            for c in cfg.cells() {
                let state = cfg.cell_state(&c, &out)?;
                let why = match &state {
                    experiment::CellState::Changed(what)
                    | experiment::CellState::Resample(what) => format!("  ({what})"),
                    _ => String::new(),
                };
                println!(
                    "{:>5}  {:<11}  {} / {} / {}{why}",
                    c.index,
                    state.word(),
                    c.dataset,
                    c.label,
                    c.seed
                );
            }
            Ok(())
        }
        ExperimentCommand::Slurm(a) => {
            let (cfg, out) = load(&a.common)?;
            let lines: Vec<String> = a
                .sbatch
                .iter()
                .map(|l| {
                    if l.starts_with("#SBATCH") {
                        l.clone()
                    } else {
                        format!("#SBATCH {l}")
                    }
                })
                .collect();
            // Absolute paths: array tasks may start in another directory.
            let config = std::fs::canonicalize(&a.common.config)
                .with_context(|| a.common.config.display().to_string())?;
            let out = std::path::absolute(&out).with_context(|| out.display().to_string())?;
            let script = experiment::slurm_script(&cfg, &config, &out, &a.device, &lines);
            // Slurm opens each task's `--output` file before the script runs, so a log
            // folder the script would make itself is too late (every task fails).
            let logs = out.join("slurm");
            std::fs::create_dir_all(&logs).with_context(|| logs.display().to_string())?;
            let path = a.script.clone().unwrap_or_else(|| out.join("slurm.sh"));
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
            }
            diffmorl_core::write_atomic(&path, diffmorl_core::OverwritePolicy::Replace, |w| {
                std::io::Write::write_all(w, script.as_bytes())
            })
            .map_err(|e: std::io::Error| anyhow::anyhow!("{}: {e}", path.display()))?;
            eprintln!(
                "wrote {} ({} array tasks); submit with `sbatch {}`",
                path.display(),
                cfg.cells().len(),
                path.display()
            );
            Ok(())
        }
    }
}

/// Arguments of `diffmorl paper-comparison`.
#[derive(Args)]
pub struct PaperComparisonArgs {
    /// The paper's values and claims (TOML: `[[value]]` rows of its tables, `[[claim]]`s
    /// of its text; this repository's is docs/results/paper-values.toml).
    #[arg(long)]
    pub values: PathBuf,
    /// Folders holding finished cells (searched recursively).
    #[arg(long, required = true)]
    pub cells: Vec<PathBuf>,
    /// The Markdown page to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an earlier page.
    #[arg(long)]
    pub force: bool,
    /// Write nothing: fail unless --out is what the cells and values give now.
    #[arg(long, conflicts_with = "force")]
    pub check: bool,
}

/// `diffmorl paper-comparison`.
pub fn paper_comparison_cmd(a: PaperComparisonArgs) -> anyhow::Result<()> {
    let values = report::read_paper_values(&a.values)?;
    let cells = report::collect_cells(&a.cells)?;
    let rows = report::compare_with_paper(&values, &cells);
    let page_dir = match a.out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let md = report::comparison_markdown(&rows, &a.values, &page_dir);
    if a.check {
        let current =
            std::fs::read_to_string(&a.out).with_context(|| a.out.display().to_string())?;
        if current != md {
            bail!(
                "{} is not what the cells and {} give now; regenerate it with \
                 `diffmorl paper-comparison --values {} --cells {} --out {} --force`",
                a.out.display(),
                a.values.display(),
                a.values.display(),
                a.cells
                    .iter()
                    .map(|c| c.display().to_string())
                    .collect::<Vec<_>>()
                    .join(" --cells "),
                a.out.display()
            );
        }
        eprintln!("{} is current ({} rows)", a.out.display(), rows.len());
        return Ok(());
    }
    let policy = if a.force {
        diffmorl_core::OverwritePolicy::Replace
    } else {
        diffmorl_core::OverwritePolicy::Refuse
    };
    diffmorl_core::write_atomic(&a.out, policy, |w| {
        std::io::Write::write_all(w, md.as_bytes())
    })
    .with_context(|| a.out.display().to_string())?;
    let count = |v: report::Verdict| rows.iter().filter(|r| r.verdict == v).count();
    eprintln!(
        "wrote {}: {} rows, {} reproduced, {} partly, {} not reproduced, {} not run",
        a.out.display(),
        rows.len(),
        count(report::Verdict::Reproduced),
        count(report::Verdict::Partly),
        count(report::Verdict::NotReproduced),
        count(report::Verdict::NotRun)
    );
    Ok(())
}

/// `diffmorl report`.
pub fn report_cmd(a: ReportArgs) -> anyhow::Result<()> {
    let cells = report::collect_cells(&a.results)?;
    let written = report::write_report(&cells, &a.out, a.force)?;
    print!("{}", std::fs::read_to_string(&written.markdown)?);
    eprintln!(
        "wrote {}, {} and {} figures",
        written.markdown.display(),
        written.csv.display(),
        written.figures.len()
    );
    Ok(())
}

/// A count option (`--jobs`, `--seeds`, `--episodes`): a whole number of at least 1 (0
/// used to run as 1, or to fail only after the work had started).
pub(crate) fn parse_at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!("expected a whole number of at least 1, got '{s}'")),
    }
}

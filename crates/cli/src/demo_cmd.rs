//! `diffmorl demo`: the README's main job ([`diffmorl_experiments::demo`]) with progress
//! on the terminal.

use std::path::{Path, PathBuf};

use clap::Args;
use diffmorl_eval::EvalReport;
use diffmorl_experiments::demo::{run_demo, DemoHooks, DemoOptions};
use diffmorl_experiments::runs::{EvalSpec, LoadedAgent};
use diffmorl_experiments::ExperimentError;

use crate::run_cmd::evaluate_with_progress;

/// Arguments of `diffmorl demo`.
#[derive(Args)]
pub struct DemoArgs {
    /// Output folder (default: the first free runs/demo, runs/demo-2, …).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Training steps per model.
    #[arg(long, default_value_t = 3000)]
    pub steps: usize,
    /// Preferences evaluated.
    #[arg(long, default_value_t = 101)]
    pub prefs: usize,
    /// Evaluation seeds.
    #[arg(long, default_value_t = 3)]
    pub seeds: usize,
    /// Trajectories collected.
    #[arg(long, default_value_t = 1000)]
    pub trajectories: usize,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// The command line's view of the demo: log lines on stderr, a progress bar per
/// evaluation seed.
struct Terminal;

impl DemoHooks for Terminal {
    fn log(&mut self, line: &str) {
        // The first line comes after every argument check, when the work starts.
        crate::busy::warn_once();
        eprintln!("{line}");
    }

    fn evaluate(
        &mut self,
        loaded: &mut LoadedAgent,
        run: &Path,
        spec: &EvalSpec,
    ) -> Result<EvalReport, ExperimentError> {
        evaluate_with_progress(loaded, run, spec, "cpu")
            .map_err(|e| ExperimentError::Other(format!("{e:#}")))
    }
}

fn free_dir(base: &Path) -> PathBuf {
    if !base.exists() {
        return base.to_path_buf();
    }
    (2..)
        .map(|k| PathBuf::from(format!("{}-{k}", base.display())))
        .find(|p| !p.exists())
        .expect("some free name")
}

/// Runs the demo ([`diffmorl_experiments::demo`]).
pub fn demo_cmd(a: DemoArgs) -> anyhow::Result<()> {
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| free_dir(Path::new("runs/demo")));
    let opts = DemoOptions {
        steps: a.steps,
        prefs: a.prefs,
        seeds: a.seeds,
        trajectories: a.trajectories,
        seed: a.seed,
    };
    let summary = run_demo(&opts, &out, &mut Terminal)?;
    println!("{summary}");
    Ok(())
}

//! `diffmorl case-study grid`.

use std::path::PathBuf;

use clap::{Args, Subcommand};
use diffmorl_experiments::grid::{run_grid_case_study, GridStudyConfig};

/// Case studies.
#[derive(Subcommand)]
pub enum CaseStudy {
    /// The grid navigation case study of the paper (Fig. 2).
    Grid(GridArgs),
}

/// Options of `case-study grid`.
#[derive(Args)]
pub struct GridArgs {
    /// Output folder (must not exist).
    #[arg(long, default_value = "runs/case-study-grid")]
    out: PathBuf,
    /// Training steps of each method.
    #[arg(long, default_value_t = 2000)]
    steps: usize,
    /// Requests per goal.
    #[arg(long, default_value_t = 200)]
    episodes: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Runs a case study.
pub fn run(c: CaseStudy) -> anyhow::Result<()> {
    match c {
        CaseStudy::Grid(a) => {
            let mut cfg = GridStudyConfig {
                episodes_per_goal: a.episodes,
                seed: a.seed,
                ..GridStudyConfig::default()
            };
            cfg.planner.train.steps = a.steps;
            cfg.planner.train.checkpoint_every = a.steps.max(1);
            cfg.bc.train.steps = a.steps;
            run_grid_case_study(&cfg, &a.out, &mut |l| eprintln!("{l}"))?;
            eprintln!("case study written to {}", a.out.display());
            Ok(())
        }
    }
}

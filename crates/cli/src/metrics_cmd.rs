//! `diffmorl metrics FILE [--ref 0,0] [--json]`.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Arguments of `diffmorl metrics`.
#[derive(Args)]
pub struct MetricsArgs {
    /// CSV (one return vector a row, optional header) or JSON (list of lists).
    file: PathBuf,
    /// Hypervolume reference point, comma-separated (default: the origin).
    #[arg(long = "ref", value_name = "X,Y,..", allow_hyphen_values = true)]
    reference: Option<String>,
    /// Print a JSON object with keys hv, sp, n_points, n_nondominated.
    #[arg(long)]
    json: bool,
}

pub fn run(a: MetricsArgs) -> anyhow::Result<()> {
    let points = diffmorl_data::points::read_points(&a.file)?;
    let d = points[0].len();
    let reference = match &a.reference {
        Some(r) => diffmorl_core::preference::parse_vector(r)
            .map_err(anyhow::Error::msg)
            .context("--ref")?,
        None => vec![0.0; d],
    };
    if reference.len() != d {
        bail!(
            "--ref has {} values but the points in {} have {d}",
            reference.len(),
            a.file.display()
        );
    }
    // Large fronts of 4+ objectives take seconds to minutes; the bar shows
    // the hypervolume sweep (drawn only on a terminal, and only once it runs).
    let bar = ProgressBar::hidden();
    bar.set_style(
        ProgressStyle::with_template("hypervolume {bar:40} {pos}/{len} points  ETA {eta}")
            .expect("template"),
    );
    let mut progress = |done: usize, total: usize| {
        if bar.is_hidden() && done < total {
            bar.set_draw_target(ProgressDrawTarget::stderr());
        }
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let s = diffmorl_metrics::summarize_with_progress(&points, &reference, &mut progress)
        .with_context(|| a.file.display().to_string())?;
    bar.finish_and_clear();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        println!("hypervolume:    {:.10e}", s.hv);
        println!("sparsity:       {:.10e}", s.sp);
        println!("points:         {}", s.n_points);
        println!("non-dominated:  {}", s.n_nondominated);
    }
    Ok(())
}

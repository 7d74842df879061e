//! `diffmorl metrics FILE [--ref 0,0] [--weights N] [--igd-front FRONT] [--json]`.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Args;
use diffmorl_core::PreferenceGrid;
use diffmorl_metrics::FrontSummary;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;

/// Arguments of `diffmorl metrics`.
#[derive(Args)]
pub struct MetricsArgs {
    /// CSV (one return vector a row, optional header) or JSON (list of lists).
    file: PathBuf,
    /// Hypervolume reference point, comma-separated (default: the origin).
    #[arg(long = "ref", value_name = "X,Y,..", allow_hyphen_values = true)]
    reference: Option<String>,
    /// Weights of the expected utility (EUM): the uniform simplex lattice with this many
    /// points (2 objectives: w0 = linspace(0, 1, N); 3 or more: a lattice size such as
    /// 325). Default: the evaluation's preference grid (501 for 2 objectives, 325 for 3).
    #[arg(long, value_name = "N")]
    weights: Option<usize>,
    /// Reference front for IGD, in the same formats as FILE. As morl-baselines, EUM,
    /// cardinality and IGD are computed on FILE's distinct non-dominated points (without
    /// this option IGD is not computed: null in --json).
    #[arg(long, value_name = "FRONT")]
    igd_front: Option<PathBuf>,
    /// Print a JSON object with keys hv, sp, n_points, n_nondominated, hv_reference, eum,
    /// eum_weights, cardinality, igd, igd_reference.
    #[arg(long)]
    json: bool,
}

/// What `diffmorl metrics --json` prints.
#[derive(Serialize)]
struct Output {
    #[serde(flatten)]
    summary: FrontSummary,
    /// The HV reference point used.
    hv_reference: Vec<f64>,
    /// Expected utility over `eum_weights` weights of the uniform simplex lattice.
    eum: f64,
    /// Number of weights of the lattice.
    eum_weights: usize,
    /// Distinct non-dominated points (morl-baselines' cardinality).
    cardinality: usize,
    /// IGD of the non-dominated points against `igd_reference`.
    igd: Option<f64>,
    /// The file of the IGD reference front.
    igd_reference: Option<String>,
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
    let grid = match a.weights {
        Some(n) => PreferenceGrid::with_count(d, n).context("--weights")?,
        None => PreferenceGrid::default_for(d),
    };
    let igd_front = match &a.igd_front {
        Some(p) => {
            let front = diffmorl_data::points::read_points(p).context("--igd-front")?;
            if front[0].len() != d {
                bail!(
                    "--igd-front {} has points of {} values, those in {} have {d}",
                    p.display(),
                    front[0].len(),
                    a.file.display()
                );
            }
            Some(front)
        }
        None => None,
    };
    let m = diffmorl_metrics::multi_policy_metrics(&points, grid.points(), igd_front.as_deref())
        .with_context(|| a.file.display().to_string())?;
    let s = diffmorl_metrics::summarize_with_progress(&points, &reference, &mut progress)
        .with_context(|| format!("{} against --ref {reference:?}", a.file.display()))?;
    bar.finish_and_clear();
    let out = Output {
        summary: s,
        hv_reference: reference,
        eum: m.eum,
        eum_weights: grid.len(),
        cardinality: m.cardinality,
        igd: m.igd,
        igd_reference: a.igd_front.as_ref().map(|p| p.display().to_string()),
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        let vector = |v: &[f64]| {
            v.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        };
        println!(
            "hypervolume:    {:.10e}  (reference point [{}])",
            s.hv,
            vector(&out.hv_reference)
        );
        println!("sparsity:       {:.10e}", s.sp);
        println!(
            "EUM:            {:.10e}  (mean over {} weights of the uniform simplex lattice)",
            out.eum, out.eum_weights
        );
        match (out.igd, &out.igd_reference) {
            (Some(igd), Some(f)) => println!("IGD:            {igd:.10e}  (reference front {f})"),
            _ => println!("IGD:            n/a (no --igd-front)"),
        }
        println!("points:         {}", s.n_points);
        println!("non-dominated:  {}", s.n_nondominated);
        println!("cardinality:    {}", out.cardinality);
    }
    Ok(())
}

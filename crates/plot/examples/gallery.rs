//! Writes one figure of each kind into a directory, to look at them:
//! `cargo run -p diffmorl-plot --example gallery -- DIR` (default: a
//! `diffmorl-gallery` folder in the system's temporary directory).

use std::path::PathBuf;

use diffmorl_core::PreferenceKind;
use diffmorl_plot::{EvaluatedPoint, Heatmap, LinePlot, ParetoPlot, PlotOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Default outside the work tree, so a bare `cargo run --example gallery` leaves the
    // repository clean.
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("diffmorl-gallery"));
    // The gallery is disposable, so re-running it replaces the previous images.
    let opts = PlotOptions::replace();

    let kind_of = |w: f64| {
        if !(0.1..=0.9).contains(&w) {
            PreferenceKind::Extrapolation
        } else if (0.4..=0.6).contains(&w) {
            PreferenceKind::Interpolation
        } else {
            PreferenceKind::InDistribution
        }
    };
    let curve = |w: f64| {
        [
            -134.0 - 138.0 * (1.0 - w).powi(2),
            -134.0 - 138.0 * w.powi(2),
        ]
    };

    let mut p2 = ParetoPlot::new("MO-LQR (2 objectives): DiffMORL", ["return 1", "return 2"]);
    p2.true_front = Some(
        (0..=100)
            .map(|i| curve(f64::from(i) / 100.0).to_vec())
            .collect(),
    );
    p2.dataset_front = (0..200)
        .map(|i| {
            let w = f64::from(i) / 199.0;
            let c = curve(w);
            vec![
                c[0] - 5.0 - f64::from(i % 13) * 2.5,
                c[1] - 5.0 - f64::from(i % 7) * 4.0,
            ]
        })
        .filter(|v| !(-215.0..-190.0).contains(&v[0]))
        .collect();
    p2.evaluated = (0..=40)
        .map(|i| {
            let w = f64::from(i) / 40.0;
            let c = curve(w);
            EvaluatedPoint::new(vec![c[0] - 3.0, c[1] - 2.0], kind_of(w))
        })
        .collect();
    p2.write(&dir.join("pareto2"), &opts)?;

    let mut p3 = ParetoPlot::new(
        "MO-LQR (3 objectives)",
        ["return 1", "return 2", "return 3"],
    );
    let mut front = Vec::new();
    for i in 0..=12 {
        for j in 0..=(12 - i) {
            let (a, b) = (f64::from(i) / 12.0, f64::from(j) / 12.0);
            let c = 1.0 - a - b;
            front.push(vec![
                -90.0 - 90.0 * (1.0 - a),
                -90.0 - 90.0 * (1.0 - b),
                -90.0 - 90.0 * (1.0 - c),
            ]);
        }
    }
    p3.dataset_front = front
        .iter()
        .map(|v| v.iter().map(|x| x - 12.0).collect())
        .collect();
    p3.evaluated = front
        .iter()
        .enumerate()
        .map(|(i, v)| {
            EvaluatedPoint::new(
                v.iter().map(|x| x - 3.0).collect(),
                kind_of((i % 11) as f64 / 10.0),
            )
        })
        .collect();
    p3.true_front = Some(front);
    p3.write(&dir.join("pareto3"), &opts)?;

    let m = vec![
        vec![0.02, 0.00, 0.00, 0.00, 0.00],
        vec![0.85, 0.97, 0.41, 0.03, 0.00],
        vec![0.03, 0.02, 0.22, 0.02, 0.05],
        vec![0.10, 0.01, 0.37, 0.95, 0.81],
        vec![0.00, 0.00, 0.00, 0.00, 0.14],
    ];
    Heatmap::goal_matrix("Grid case study: achieved vs requested goal", m)
        .write(&dir.join("grid_heatmap"), &opts)?;

    let loss: Vec<(f64, f64)> = (0..2000)
        .map(|i| {
            (
                f64::from(i),
                1.5 * (-f64::from(i) / 300.0).exp() + 0.02 + 0.01 * (f64::from(i) * 0.37).sin(),
            )
        })
        .collect();
    let val: Vec<(f64, f64)> = (0..2000)
        .step_by(100)
        .map(|i| (f64::from(i), 1.6 * (-f64::from(i) / 320.0).exp() + 0.04))
        .collect();
    let mut lp = LinePlot::new("Training loss", "gradient step", "loss")
        .with_series("train (diffusion)", loss)
        .with_series("validation", val);
    lp.write(&dir.join("loss"), &opts)?;
    lp.log_y = true;
    lp.write(&dir.join("loss_log"), &opts)?;

    LinePlot::new("Sensitivity to λ0", "λ0", "hypervolume (×10⁴)")
        .with_series(
            "Hopper",
            vec![(0.1, 2.1), (0.3, 2.4), (0.5, 2.5), (0.7, 2.45), (0.9, 2.2)],
        )
        .with_series(
            "Walker2d",
            vec![(0.1, 1.7), (0.3, 1.9), (0.5, 2.0), (0.7, 1.95), (0.9, 1.8)],
        )
        .write(&dir.join("sensitivity"), &opts)?;
    // Degenerate input at a small size: every point equal.
    let mut eq = ParetoPlot::new("all points equal", ["a", "b"]);
    eq.dataset_front = vec![vec![-150.0, -150.0]; 3];
    eq.evaluated = vec![EvaluatedPoint::new(
        vec![-150.0, -150.0],
        PreferenceKind::Interpolation,
    )];
    let small = PlotOptions {
        size: Some((480, 360)),
        ..opts
    };
    eq.write(&dir.join("degenerate_small"), &small)?;
    println!("wrote figures to {}", dir.display());
    Ok(())
}

//! End-to-end checks: every figure writes a decodable PNG of the requested size and an
//! SVG carrying its text, degenerate inputs render, and existing files are not replaced.

use std::fs;
use std::io::Cursor;
use std::path::Path;

use diffmorl_core::PreferenceKind;
use diffmorl_plot::{
    heatmap, line_plot, pareto_plot, EvaluatedPoint, Heatmap, LinePlot, LineSeries, ParetoPlot,
    PlotError, PlotOptions,
};

const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];

/// Decodes the PNG fully (so a corrupt stream fails): RGB pixels, width and height.
fn png_pixels(path: &Path) -> (Vec<u8>, u32, u32) {
    let bytes = fs::read(path).unwrap();
    assert!(
        bytes.len() > 1000,
        "{} is suspiciously small",
        path.display()
    );
    assert_eq!(bytes[..8], PNG_SIGNATURE, "{} is not a PNG", path.display());
    let mut reader = png::Decoder::new(Cursor::new(bytes)).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    (buf, info.width, info.height)
}

/// Decodes the PNG fully and returns its dimensions.
fn png_dims(path: &Path) -> (u32, u32) {
    let (buf, w, h) = png_pixels(path);
    // A figure is never a single colour: axes, text and markers are drawn on white.
    assert!(buf.iter().any(|&b| b < 128), "{} is blank", path.display());
    (w, h)
}

fn svg_text(path: &Path) -> String {
    let s = fs::read_to_string(path).unwrap();
    assert!(s.starts_with("<svg"), "{} is not an SVG", path.display());
    assert!(
        s.trim_end().ends_with("</svg>"),
        "{} is truncated",
        path.display()
    );
    s
}

/// A 2-objective MO-LQR-like case: negative returns, a true front, all three kinds.
fn lqr2() -> ParetoPlot {
    let mut p = ParetoPlot::new("MO-LQR, 2 objectives", ["return 1", "return 2"]);
    let front: Vec<Vec<f64>> = (0..=50)
        .map(|i| {
            let w = f64::from(i) / 50.0;
            vec![
                -134.0 - 138.0 * (1.0 - w).powi(2),
                -134.0 - 138.0 * w.powi(2),
            ]
        })
        .collect();
    p.dataset_front = front
        .iter()
        .enumerate()
        .map(|(i, v)| {
            vec![
                v[0] - 10.0 - (i % 7) as f64 * 3.0,
                v[1] - 8.0 - (i % 5) as f64 * 4.0,
            ]
        })
        .collect();
    for (i, v) in front.iter().enumerate().step_by(3) {
        let kind = match i {
            0..=5 | 45.. => PreferenceKind::Extrapolation,
            20..=30 => PreferenceKind::Interpolation,
            _ => PreferenceKind::InDistribution,
        };
        p.evaluated
            .push(EvaluatedPoint::new(vec![v[0] - 2.0, v[1] - 3.0], kind));
    }
    p.true_front = Some(front);
    p
}

fn lqr3() -> ParetoPlot {
    let mut p = ParetoPlot::new("MO-LQR, 3 objectives", ["obj A", "obj B", "obj C"]);
    let mut front = Vec::new();
    for i in 0..=10 {
        for j in 0..=(10 - i) {
            let (a, b) = (f64::from(i) / 10.0, f64::from(j) / 10.0);
            let c = 1.0 - a - b;
            front.push(vec![
                -100.0 - 80.0 * (1.0 - a),
                -100.0 - 80.0 * (1.0 - b),
                -100.0 - 80.0 * (1.0 - c),
            ]);
        }
    }
    p.dataset_front = front
        .iter()
        .map(|v| v.iter().map(|x| x - 15.0).collect())
        .collect();
    for (i, v) in front.iter().enumerate() {
        let kind = [
            PreferenceKind::InDistribution,
            PreferenceKind::Interpolation,
            PreferenceKind::Extrapolation,
        ][i % 3];
        p.evaluated.push(EvaluatedPoint::new(
            v.iter().map(|x| x - 4.0).collect(),
            kind,
        ));
    }
    p.true_front = Some(front);
    p
}

#[test]
fn pareto_two_objectives_writes_png_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let files = pareto_plot(&dir.path().join("front"), &lqr2(), &PlotOptions::default()).unwrap();
    assert_eq!(files.png, dir.path().join("front.png"));
    assert_eq!(files.svg, dir.path().join("front.svg"));
    assert_eq!(png_dims(&files.png), (900, 760));
    let svg = svg_text(&files.svg);
    for label in [
        "MO-LQR, 2 objectives",
        "return 1",
        "return 2",
        "dataset front (51)",
        "true Pareto front",
        "in-distribution",
        "interpolation",
        "extrapolation",
    ] {
        assert!(svg.contains(label), "SVG lacks {label:?}");
    }
    // Negative returns must reach the tick labels.
    assert!(
        svg.contains(">\n-") || svg.contains(">-"),
        "no negative tick label"
    );
    // Only the two figures, no temporary files left behind.
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 2);
}

#[test]
fn a_long_title_shrinks_to_fit_instead_of_being_clipped() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = lqr2();
    p.title =
        "MO-HalfCheetah-v2 · hc-expert-uniform-incomplete · DiffMORL (seed 1, median HV)".into();
    let files = pareto_plot(&dir.path().join("long"), &p, &PlotOptions::default()).unwrap();
    let (px, w, _) = png_pixels(&files.png);
    let w = w as usize;
    // The title band is the top 40 rows; clipped text would darken its first or last column.
    let dark = |x: usize| {
        (0..40).any(|y| {
            px[(y * w + x) * 3..(y * w + x) * 3 + 3]
                .iter()
                .all(|&c| c < 160)
        })
    };
    let title_ink = (0..w).filter(|&x| dark(x)).count();
    assert!(
        title_ink > w / 3,
        "the title is drawn ({title_ink} dark columns of {w})"
    );
    assert!(
        !dark(0) && !dark(1) && !dark(w - 1) && !dark(w - 2),
        "the title touches an edge"
    );
}

#[test]
fn pareto_three_objectives_has_three_panels() {
    let dir = tempfile::tempdir().unwrap();
    let opts = PlotOptions::default();
    let files = lqr3().write(&dir.path().join("front3"), &opts).unwrap();
    assert_eq!(png_dims(&files.png), (1800, 680));
    let svg = svg_text(&files.svg);
    // Each objective is the x axis or y axis of two panels.
    for name in ["obj A", "obj B", "obj C"] {
        assert_eq!(svg.matches(name).count(), 2, "{name} should label two axes");
    }
    assert!(svg.contains("extrapolation (22)"));
}

#[test]
fn pareto_degenerate_inputs_render() {
    let kinds = [
        PreferenceKind::InDistribution,
        PreferenceKind::Interpolation,
        PreferenceKind::Extrapolation,
    ];
    let mut cases = Vec::new();
    // Nothing at all.
    cases.push(ParetoPlot::new("empty", ["a", "b"]));
    // Dataset only, no evaluated points.
    let mut p = ParetoPlot::new("dataset only", ["a", "b"]);
    p.dataset_front = vec![vec![-1.0, -2.0], vec![-2.0, -1.0]];
    cases.push(p);
    // A single evaluated point.
    let mut p = ParetoPlot::new("single", ["a", "b", "c"]);
    p.evaluated = vec![EvaluatedPoint::new(vec![-5.0, 3.0, 0.0], kinds[1])];
    cases.push(p);
    // Every point equal, including a one-point true front.
    let mut p = ParetoPlot::new("all equal", ["a", "b"]);
    p.dataset_front = vec![vec![-150.0, -150.0]; 4];
    p.true_front = Some(vec![vec![-150.0, -150.0]]);
    p.evaluated = kinds
        .iter()
        .map(|&k| EvaluatedPoint::new(vec![-150.0, -150.0], k))
        .collect();
    cases.push(p);
    // All zero.
    let mut p = ParetoPlot::new("zeros", ["a", "b"]);
    p.evaluated = vec![EvaluatedPoint::new(vec![0.0, 0.0], kinds[0])];
    cases.push(p);
    // Huge magnitudes, an empty title and a non-finite point that is skipped.
    let mut p = ParetoPlot::new("", ["a", "b"]);
    p.evaluated = vec![
        EvaluatedPoint::new(vec![1e9, -1e9], kinds[2]),
        EvaluatedPoint::new(vec![f64::NAN, 1.0], kinds[2]),
    ];
    cases.push(p);

    let dir = tempfile::tempdir().unwrap();
    for (i, plot) in cases.iter().enumerate() {
        let files = plot
            .write(
                &dir.path().join(format!("case{i}")),
                &PlotOptions::default(),
            )
            .unwrap_or_else(|e| panic!("case {i} ({}): {e}", plot.title));
        png_dims(&files.png);
        svg_text(&files.svg);
    }
}

/// Several methods on one figure: the colour says the series, and a point of a series that
/// has no name is refused.
#[test]
fn pareto_series_colour_the_points_by_method() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = lqr2();
    p.series = vec!["Method A".into(), "Method B".into()];
    let second: Vec<EvaluatedPoint> = p
        .evaluated
        .iter()
        .map(|e| {
            EvaluatedPoint::new(e.returns.iter().map(|x| x - 3.0).collect(), e.kind).in_series(1)
        })
        .collect();
    p.evaluated.extend(second);
    let files = p
        .write(&dir.path().join("all"), &PlotOptions::default())
        .unwrap();
    let svg = svg_text(&files.svg);
    let n = |k: PreferenceKind| p.evaluated.iter().filter(|e| e.kind == k).count();
    let counted = [
        format!("in-distribution ({})", n(PreferenceKind::InDistribution)),
        format!("extrapolation ({})", n(PreferenceKind::Extrapolation)),
    ];
    assert_eq!(
        n(PreferenceKind::InDistribution),
        2 * {
            let q = lqr2();
            q.evaluated
                .iter()
                .filter(|e| e.kind == PreferenceKind::InDistribution)
                .count()
        }
    );
    for label in ["Method A", "Method B"]
        .into_iter()
        .chain(counted.iter().map(String::as_str))
    {
        assert!(svg.contains(label), "SVG lacks {label:?}");
    }
    // Series 0 takes the palette's first colour and series 1 its second, in place of the
    // kinds' colours (the palette's first three).
    let mut single = lqr2();
    single.series = vec!["only".into()];
    let one = single.to_svg(None).unwrap();
    let kinds = lqr2().to_svg(None).unwrap();
    let count = |svg: &str, rgb: &str| svg.matches(rgb).count();
    // #FF7F0E (the second palette colour) marks interpolation points by kind, and no point
    // of a single series.
    assert!(count(&kinds, "#FF7F0E") > 0 && count(&one, "#FF7F0E") == 0);
    assert!(
        count(&svg, "#FF7F0E") > 0,
        "series 1 is drawn in the second colour"
    );
    p.evaluated[0].series = 2;
    let err = p.to_png(None).unwrap_err();
    assert!(err.to_string().contains("series 2"), "{err}");
}

#[test]
fn pareto_rejects_bad_dimensions() {
    let p = ParetoPlot::new("one objective", ["a"]);
    assert!(p.to_png(None).is_err());
    let mut p = ParetoPlot::new("mismatch", ["a", "b"]);
    p.dataset_front = vec![vec![1.0, 2.0, 3.0]];
    let dir = tempfile::tempdir().unwrap();
    let err = p
        .write(&dir.path().join("bad"), &PlotOptions::default())
        .unwrap_err();
    assert!(matches!(err, PlotError::Render { .. }));
    assert!(err.to_string().contains("bad.png"), "{err}");
    assert_eq!(
        fs::read_dir(dir.path()).unwrap().count(),
        0,
        "nothing written"
    );
}

#[test]
fn refuses_to_overwrite_unless_told() {
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("front");
    let plot = lqr2();
    plot.write(&stem, &PlotOptions::default()).unwrap();
    let before = fs::read(dir.path().join("front.png")).unwrap();

    let err = plot.write(&stem, &PlotOptions::default()).unwrap_err();
    match &err {
        PlotError::Exists { path } => assert_eq!(path, &dir.path().join("front.png")),
        other => panic!("expected Exists, got {other}"),
    }
    assert!(err.to_string().contains("front.png"));

    // Only the SVG exists: still refused, and the PNG is not written either.
    fs::remove_file(dir.path().join("front.png")).unwrap();
    let err = plot.write(&stem, &PlotOptions::default()).unwrap_err();
    assert!(matches!(err, PlotError::Exists { ref path } if path.ends_with("front.svg")));
    assert!(!dir.path().join("front.png").exists());

    let mut smaller = plot.clone();
    smaller.title = "replaced".into();
    let opts = PlotOptions {
        size: Some((400, 300)),
        ..PlotOptions::replace()
    };
    smaller.write(&stem, &opts).unwrap();
    assert_eq!(png_dims(&dir.path().join("front.png")), (400, 300));
    assert_ne!(before, fs::read(dir.path().join("front.png")).unwrap());
    assert!(svg_text(&dir.path().join("front.svg")).contains("replaced"));
}

#[test]
fn heatmap_goal_matrix() {
    let m = vec![
        vec![0.10, 0.00, 0.00, 0.00, 0.00],
        vec![0.80, 0.95, 0.40, 0.05, 0.00],
        vec![0.05, 0.05, 0.20, 0.05, 0.10],
        vec![0.05, 0.00, 0.40, 0.90, 0.70],
        vec![0.00, 0.00, 0.00, 0.00, 0.20],
    ];
    let map = Heatmap::goal_matrix("Grid case study: achieved vs requested goal", m);
    let dir = tempfile::tempdir().unwrap();
    let files = heatmap(&dir.path().join("grid"), &map, &PlotOptions::default()).unwrap();
    assert_eq!(png_dims(&files.png), (860, 760));
    let svg = svg_text(&files.svg);
    for text in [
        "Grid case study",
        "requested goal",
        "achieved goal",
        "g1",
        "g5",
        "0.95",
        "0.40",
    ] {
        assert!(svg.contains(text), "SVG lacks {text:?}");
    }
}

#[test]
fn heatmap_degenerate_and_invalid() {
    let dir = tempfile::tempdir().unwrap();
    let opts = PlotOptions::default();
    // 1x1, every value equal with a data-driven scale, a NaN cell.
    let one = Heatmap::goal_matrix("one goal", vec![vec![1.0]]);
    png_dims(&one.write(&dir.path().join("one"), &opts).unwrap().png);
    let flat = Heatmap::new("flat", vec![vec![0.3; 3]; 2]);
    png_dims(&flat.write(&dir.path().join("flat"), &opts).unwrap().png);
    let nan = Heatmap::new("nan", vec![vec![0.3, f64::NAN]]);
    assert!(svg_text(&nan.write(&dir.path().join("nan"), &opts).unwrap().svg).contains("n/a"));

    assert!(Heatmap::new("empty", vec![]).to_png(None).is_err());
    assert!(Heatmap::new("ragged", vec![vec![1.0, 2.0], vec![1.0]])
        .to_svg(None)
        .is_err());
    let mut labels = Heatmap::goal_matrix("labels", vec![vec![1.0, 0.0], vec![0.0, 1.0]]);
    labels.row_labels.pop();
    assert!(labels.to_png(None).is_err());
}

#[test]
fn line_plot_with_legend() {
    let loss: Vec<(f64, f64)> = (0..500)
        .map(|i| (f64::from(i), 2.0 * (-f64::from(i) / 80.0).exp() + 0.01))
        .collect();
    let val: Vec<(f64, f64)> = (0..500)
        .step_by(50)
        .map(|i| (f64::from(i), 2.2 * (-f64::from(i) / 90.0).exp() + 0.02))
        .collect();
    let plot = LinePlot::new("Training loss", "step", "loss")
        .with_series("train loss", loss.clone())
        .with_series("validation loss", val.clone());
    let dir = tempfile::tempdir().unwrap();
    let files = line_plot(&dir.path().join("loss"), &plot, &PlotOptions::default()).unwrap();
    assert_eq!(png_dims(&files.png), (960, 680));
    let svg = svg_text(&files.svg);
    for text in [
        "Training loss",
        "step",
        "loss",
        "train loss",
        "validation loss",
    ] {
        assert!(svg.contains(text), "SVG lacks {text:?}");
    }

    let mut log = plot.clone();
    log.log_y = true;
    log.title = "log".into();
    let files = log
        .write(&dir.path().join("loss_log"), &PlotOptions::default())
        .unwrap();
    png_dims(&files.png);
    assert!(svg_text(&files.svg).contains("loss (log scale)"));
}

#[test]
fn line_plot_error_bars_are_drawn_and_checked() {
    let points = vec![(0.05, 4.0), (0.1, 3.0), (0.15, 3.5)];
    // A second series spans the bars' range, so that both plots have the same axes (and
    // grid lines) and differ only by the bars.
    let span =
        LinePlot::new("sweep", "radius", "HV").with_series("span", vec![(0.05, 3.0), (0.15, 4.5)]);
    let plain = span.clone().with_series("m", points.clone());
    let with_bars =
        span.with_line(LineSeries::new("m", points.clone()).with_errors(vec![0.5, 0.0, 0.25]));
    let polylines = |p: &LinePlot| p.to_svg(None).unwrap().matches("<polyline").count();
    // Two bars (a zero error draws none), each a line and two caps.
    assert_eq!(polylines(&with_bars), polylines(&plain) + 6);
    let log = |p: &LinePlot| LinePlot {
        log_y: true,
        ..p.clone()
    };
    assert_eq!(polylines(&log(&with_bars)), polylines(&log(&plain)) + 6);
    for errors in [vec![1.0], vec![1.0, -1.0, 0.0], vec![f64::NAN, 0.0, 0.0]] {
        let bad = LinePlot::new("bad", "x", "y")
            .with_line(LineSeries::new("m", points.clone()).with_errors(errors.clone()));
        let err = bad.to_png(None).unwrap_err().to_string();
        assert!(err.contains("series \"m\""), "{errors:?}: {err}");
    }
}

#[test]
fn line_plot_degenerate_inputs_render() {
    let dir = tempfile::tempdir().unwrap();
    let opts = PlotOptions::default();
    let cases = [
        LinePlot::new("no series", "x", "y"),
        LinePlot::new("empty series", "x", "y").with_series("nothing", vec![]),
        LinePlot::new("one point", "x", "y").with_series("p", vec![(3.0, -2.0)]),
        LinePlot::new("flat", "x", "y").with_series("c", vec![(0.0, 1.0), (1.0, 1.0)]),
        {
            let mut p = LinePlot::new("log of non-positive", "x", "y")
                .with_series("z", vec![(0.0, 0.0), (1.0, -1.0)]);
            p.log_y = true;
            p
        },
        // More series than colours: the palette wraps and the legend wraps onto rows.
        (0..12).fold(LinePlot::new("many", "x", "y"), |p, i| {
            p.with_series(
                format!("series number {i}"),
                vec![(0.0, f64::from(i)), (1.0, 1.0)],
            )
        }),
    ];
    for (i, plot) in cases.iter().enumerate() {
        let files = plot
            .write(&dir.path().join(format!("line{i}")), &opts)
            .unwrap_or_else(|e| panic!("case {i} ({}): {e}", plot.title));
        png_dims(&files.png);
        svg_text(&files.svg);
    }
}

#[test]
fn rejects_unusable_sizes() {
    let plot = lqr2();
    assert!(plot.to_png(Some((0, 0))).is_err());
    assert!(plot.to_svg(Some((100_000, 10))).is_err());
    let png = plot.to_png(Some((320, 240))).unwrap();
    assert_eq!(png[..8], PNG_SIGNATURE);
}

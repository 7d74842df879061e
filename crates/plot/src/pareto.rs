//! Pareto-front figure: the dataset's behaviour front, the true front where known, and
//! the evaluated return vectors split by where their preference lies.

use std::ops::Range;
use std::path::Path;

use diffmorl_core::PreferenceKind;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::render::{render_png, render_svg, write_figure, Figure};
use crate::style::{
    below_title, draw_chart_markers, draw_legend, font, legend_height, padded_range, scale_for,
    tick_label, LegendEntry, Marker, DATASET_GREY, EXTRAP_COLOR, INTERP_COLOR, IN_DIST_COLOR,
    PALETTE,
};
use crate::{PlotError, PlotOptions, RenderError, WrittenFiles};

/// The three kinds in drawing order: in-distribution underneath, because there are
/// usually most of them and the out-of-data points are the ones the figure is about.
const KINDS: [PreferenceKind; 3] = [
    PreferenceKind::InDistribution,
    PreferenceKind::Interpolation,
    PreferenceKind::Extrapolation,
];

fn kind_style(kind: PreferenceKind) -> (&'static str, RGBColor, Marker) {
    match kind {
        PreferenceKind::InDistribution => ("in-distribution", IN_DIST_COLOR, Marker::Circle),
        PreferenceKind::Interpolation => ("interpolation", INTERP_COLOR, Marker::Triangle),
        PreferenceKind::Extrapolation => ("extrapolation", EXTRAP_COLOR, Marker::Square),
    }
}

/// Colour of the evaluated points outside their series' colour: the kinds' legend when
/// the colour says the series.
const KIND_GREY: RGBColor = RGBColor(90, 90, 90);

/// One evaluated preference: its (undiscounted) return vector, its kind and its series.
#[derive(Debug, Clone, PartialEq)]
pub struct EvaluatedPoint {
    /// Return per objective, in the order of [`ParetoPlot::objective_names`].
    pub returns: Vec<f64>,
    /// Where the preference that produced it lies relative to the training data.
    pub kind: PreferenceKind,
    /// Index into [`ParetoPlot::series`] (ignored when that is empty).
    pub series: usize,
}

impl EvaluatedPoint {
    /// Bundles a return vector with its preference kind (series 0).
    pub fn new(returns: Vec<f64>, kind: PreferenceKind) -> Self {
        Self {
            returns,
            kind,
            series: 0,
        }
    }

    /// The same point in series `series` of [`ParetoPlot::series`].
    pub fn in_series(self, series: usize) -> Self {
        Self { series, ..self }
    }
}

/// A Pareto-front figure. With 2 objectives it is one scatter plot; with 3 it is the
/// three pairwise projections side by side (objective 0–1, 0–2, 1–2), sharing each
/// objective's axis range so the panels can be compared.
///
/// Non-finite coordinates are skipped rather than drawn (the input is expected to be
/// NaN-free; skipping keeps one bad episode from breaking the whole figure).
///
/// The colour of an evaluated point says its preference kind, or, where
/// [`ParetoPlot::series`] names series (several methods on one figure), its series; the
/// marker's shape always says the kind.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ParetoPlot {
    /// Figure title (e.g. task, dataset and algorithm).
    pub title: String,
    /// One name per objective; 2 or 3 of them. They label the axes.
    pub objective_names: Vec<String>,
    /// Return vectors of the dataset's trajectories (its behaviour front), drawn as small
    /// grey points in the background.
    pub dataset_front: Vec<Vec<f64>>,
    /// The true optimal front where it is known (MO-LQR): a line through the points
    /// sorted by the first objective for 2 objectives, small black dots in the 3-objective
    /// projections (where a surface's projection is an area, not a line).
    pub true_front: Option<Vec<Vec<f64>>>,
    /// The evaluated return vectors, shaped by kind and coloured by kind or series.
    pub evaluated: Vec<EvaluatedPoint>,
    /// Names of the series that colour the evaluated points (for example one per method);
    /// empty: the colour says the kind.
    pub series: Vec<String>,
}

impl ParetoPlot {
    /// An empty figure with a title and the objective names.
    pub fn new<I>(title: impl Into<String>, objective_names: I) -> Self
    where
        I: IntoIterator,
        I::Item: Into<String>,
    {
        Self {
            title: title.into(),
            objective_names: objective_names.into_iter().map(Into::into).collect(),
            ..Self::default()
        }
    }

    /// Writes `stem.png` and `stem.svg` (see [`PlotOptions`]).
    pub fn write(&self, stem: &Path, opts: &PlotOptions) -> Result<WrittenFiles, PlotError> {
        write_figure(self, stem, opts)
    }

    /// Renders the PNG in memory; `size` as in [`PlotOptions::size`].
    pub fn to_png(&self, size: Option<(u32, u32)>) -> Result<Vec<u8>, RenderError> {
        render_png(self, size)
    }

    /// Renders the SVG in memory; `size` as in [`PlotOptions::size`].
    pub fn to_svg(&self, size: Option<(u32, u32)>) -> Result<String, RenderError> {
        render_svg(self, size)
    }

    fn dims(&self) -> usize {
        self.objective_names.len()
    }

    fn all_points(&self) -> impl Iterator<Item = &[f64]> {
        self.dataset_front
            .iter()
            .chain(self.true_front.iter().flatten())
            .map(Vec::as_slice)
            .chain(self.evaluated.iter().map(|e| e.returns.as_slice()))
    }

    fn legend_entries(&self) -> Vec<LegendEntry> {
        let mut entries = Vec::new();
        if !self.dataset_front.is_empty() {
            entries.push(LegendEntry {
                label: format!("dataset front ({})", self.dataset_front.len()),
                color: DATASET_GREY,
                marker: Marker::Circle,
            });
        }
        if self.true_front.is_some() {
            entries.push(LegendEntry {
                label: "true Pareto front".into(),
                color: BLACK,
                marker: if self.dims() == 2 {
                    Marker::Line
                } else {
                    Marker::Circle
                },
            });
        }
        for (i, name) in self.series.iter().enumerate() {
            entries.push(LegendEntry {
                label: name.clone(),
                color: self.point_color(i, PreferenceKind::InDistribution),
                marker: Marker::Circle,
            });
        }
        // All three kinds always appear, with their counts, so that figures of different
        // runs read the same and "0 extrapolation points" is visible rather than implied.
        for kind in KINDS {
            let (name, color, marker) = kind_style(kind);
            let n = self.evaluated.iter().filter(|e| e.kind == kind).count();
            entries.push(LegendEntry {
                label: format!("{name} ({n})"),
                color: if self.series.is_empty() {
                    color
                } else {
                    KIND_GREY
                },
                marker,
            });
        }
        entries
    }

    /// The colour of a point of `series` and `kind`.
    fn point_color(&self, series: usize, kind: PreferenceKind) -> RGBColor {
        if self.series.is_empty() {
            kind_style(kind).1
        } else {
            PALETTE[series % PALETTE.len()]
        }
    }

    fn draw_panel<DB: DrawingBackend>(
        &self,
        panel: &DrawingArea<DB, Shift>,
        (i, j): (usize, usize),
        ranges: &[Range<f64>],
        s: f64,
    ) -> Result<(), RenderError> {
        let (xr, yr) = (ranges[i].clone(), ranges[j].clone());
        let (xspan, yspan) = (xr.end - xr.start, yr.end - yr.start);
        let mut chart = ChartBuilder::on(panel)
            .margin((14.0 * s) as i32)
            .x_label_area_size((52.0 * s) as i32)
            .y_label_area_size((78.0 * s) as i32)
            .build_cartesian_2d(xr, yr)?;
        chart
            .configure_mesh()
            .x_desc(self.objective_names[i].as_str())
            .y_desc(self.objective_names[j].as_str())
            .label_style(font(15.0 * s))
            .axis_desc_style(font(18.0 * s))
            .x_label_formatter(&|v| tick_label(*v, xspan))
            .y_label_formatter(&|v| tick_label(*v, yspan))
            .bold_line_style(RGBColor(215, 215, 215))
            .light_line_style(RGBColor(242, 242, 242))
            .max_light_lines(2)
            .draw()?;

        let project = |pts: &mut dyn Iterator<Item = &[f64]>| -> Vec<(f64, f64)> {
            pts.map(|p| (p[i], p[j]))
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect()
        };
        let r = |px: f64| (px * s).round().max(1.0) as i32;

        let data = project(&mut self.dataset_front.iter().map(Vec::as_slice));
        draw_chart_markers(&mut chart, Marker::Circle, &data, r(2.0), DATASET_GREY)?;

        if let Some(front) = &self.true_front {
            let mut pts = project(&mut front.iter().map(Vec::as_slice));
            if self.dims() == 2 && pts.len() > 1 {
                // A 2-objective front is monotone, so sorting by the first objective
                // turns the points into the curve.
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                draw_chart_markers(&mut chart, Marker::Line, &pts, r(2.0), BLACK)?;
            } else {
                draw_chart_markers(&mut chart, Marker::Circle, &pts, r(1.5), BLACK)?;
            }
        }

        // Series in order (later ones on top), and within each the kinds in KINDS' order.
        for series in 0..self.series.len().max(1) {
            for kind in KINDS {
                let (_, _, marker) = kind_style(kind);
                let pts = project(
                    &mut self
                        .evaluated
                        .iter()
                        .filter(|e| {
                            e.kind == kind && (self.series.is_empty() || e.series == series)
                        })
                        .map(|e| e.returns.as_slice()),
                );
                let color = self.point_color(series, kind);
                draw_chart_markers(&mut chart, marker, &pts, r(4.5), color)?;
            }
        }
        Ok(())
    }
}

impl Figure for ParetoPlot {
    fn validate(&self) -> Result<(), RenderError> {
        let n = self.dims();
        if n != 2 && n != 3 {
            return Err(RenderError::Input(format!(
                "a Pareto plot needs 2 or 3 objective names, got {n}"
            )));
        }
        if let Some(e) = self
            .evaluated
            .iter()
            .find(|e| !self.series.is_empty() && e.series >= self.series.len())
        {
            return Err(RenderError::Input(format!(
                "a point is in series {} but only {} series are named",
                e.series,
                self.series.len()
            )));
        }
        if let Some(p) = self.all_points().find(|p| p.len() != n) {
            return Err(RenderError::Input(format!(
                "a point has {} coordinates but there are {n} objectives",
                p.len()
            )));
        }
        Ok(())
    }

    fn default_size(&self) -> (u32, u32) {
        if self.dims() == 3 {
            (1800, 680)
        } else {
            (900, 760)
        }
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), RenderError> {
        root.fill(&WHITE)?;
        let (w, h) = root.dim_in_pixel();
        let s = scale_for(h);
        let body = below_title(root, &self.title, s)?;
        let entries = self.legend_entries();
        let (_, body_h) = body.dim_in_pixel();
        let legend_h = legend_height(&body, &entries, s, w as i32)?.min(body_h / 2);
        let (plots, legend) = body.split_vertically(body_h - legend_h);
        draw_legend(&legend, &entries, s)?;

        let n = self.dims();
        let ranges: Vec<Range<f64>> = (0..n)
            .map(|k| padded_range(self.all_points().map(|p| p[k])))
            .collect();
        let pairs: &[(usize, usize)] = if n == 2 {
            &[(0, 1)]
        } else {
            &[(0, 1), (0, 2), (1, 2)]
        };
        let panels = plots.split_evenly((1, pairs.len()));
        for (panel, &pair) in panels.iter().zip(pairs) {
            self.draw_panel(panel, pair, &ranges, s)?;
        }
        Ok(())
    }
}

/// Writes `plot` to `stem.png` and `stem.svg`; same as [`ParetoPlot::write`].
pub fn pareto_plot(
    stem: &Path,
    plot: &ParetoPlot,
    opts: &PlotOptions,
) -> Result<WrittenFiles, PlotError> {
    plot.write(stem, opts)
}

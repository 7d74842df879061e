//! Matrix heatmap with the value printed in every cell (the grid case study's
//! achieved-vs-requested goal matrix, paper Fig. 2).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::render::{render_png, render_svg, write_figure, Figure};
use crate::style::{below_title, font, scale_for, tick_label, TickAxis};
use crate::{PlotError, PlotOptions, RenderError, WrittenFiles};

/// A heatmap of `values[row][col]`: row 0 is drawn at the top (matrix convention), column
/// 0 at the left. Cell colour runs from near-white (low) to dark blue (high); each cell
/// shows its value as text, in white on dark cells so it stays readable.
#[derive(Debug, Clone, PartialEq)]
pub struct Heatmap {
    /// Figure title.
    pub title: String,
    /// The matrix, one `Vec` per row; all rows must have the same length.
    pub values: Vec<Vec<f64>>,
    /// One label per row, shown on the vertical axis.
    pub row_labels: Vec<String>,
    /// One label per column, shown on the horizontal axis.
    pub col_labels: Vec<String>,
    /// Description of the horizontal axis (what the columns are).
    pub x_label: String,
    /// Description of the vertical axis (what the rows are).
    pub y_label: String,
    /// Values mapped to the lightest and darkest colour; `None` uses the data's minimum
    /// and maximum. Probabilities should use `Some((0.0, 1.0))` so that figures of
    /// different runs share one scale.
    pub value_range: Option<(f64, f64)>,
    /// Decimals printed in each cell.
    pub decimals: usize,
}

impl Heatmap {
    /// A heatmap with rows and columns labelled `1..`, empty axis descriptions, the
    /// data's own colour range and 2 decimals.
    pub fn new(title: impl Into<String>, values: Vec<Vec<f64>>) -> Self {
        let rows = values.len();
        let cols = values.first().map_or(0, Vec::len);
        Self {
            title: title.into(),
            row_labels: (1..=rows).map(|i| i.to_string()).collect(),
            col_labels: (1..=cols).map(|i| i.to_string()).collect(),
            values,
            x_label: String::new(),
            y_label: String::new(),
            value_range: None,
            decimals: 2,
        }
    }

    /// The grid case study's matrix as `diffmorl_envs::grid::achieved_matrix` returns it:
    /// `matrix[a][r]` = fraction of episodes requesting goal `r` that reached goal `a`.
    /// Rows (achieved goal) and columns (requested goal) are labelled `g1..gK`, and the
    /// colour scale is fixed to probabilities, 0..1.
    pub fn goal_matrix(title: impl Into<String>, matrix: Vec<Vec<f64>>) -> Self {
        let k = matrix.len();
        let cols = matrix.first().map_or(0, Vec::len);
        Self {
            row_labels: (1..=k).map(|i| format!("g{i}")).collect(),
            col_labels: (1..=cols).map(|i| format!("g{i}")).collect(),
            x_label: "requested goal".into(),
            y_label: "achieved goal".into(),
            value_range: Some((0.0, 1.0)),
            ..Self::new(title, matrix)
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

    fn shape(&self) -> (usize, usize) {
        (self.values.len(), self.values.first().map_or(0, Vec::len))
    }

    /// Colour-scale bounds (lo, hi); lo == hi is allowed and handled by `unit`.
    fn bounds(&self) -> (f64, f64) {
        if let Some(r) = self.value_range {
            return r;
        }
        let finite = self.values.iter().flatten().filter(|v| v.is_finite());
        let lo = finite.clone().copied().fold(f64::INFINITY, f64::min);
        let hi = finite.copied().fold(f64::NEG_INFINITY, f64::max);
        if lo > hi {
            (0.0, 1.0)
        } else {
            (lo, hi)
        }
    }
}

/// Position of `v` on the colour scale, in 0..=1. A flat scale (every value equal) maps
/// to the middle, so the cells are visibly coloured and their text readable.
fn unit(v: f64, (lo, hi): (f64, f64)) -> f64 {
    if hi - lo <= f64::EPSILON * lo.abs().max(hi.abs()).max(1.0) {
        0.5
    } else {
        ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
    }
}

/// Sequential blue scale (like matplotlib's "Blues"), piecewise linear through three stops.
fn colour(t: f64) -> RGBColor {
    const STOPS: [(f64, [f64; 3]); 3] = [
        (0.0, [247.0, 251.0, 255.0]),
        (0.5, [107.0, 174.0, 214.0]),
        (1.0, [8.0, 48.0, 107.0]),
    ];
    let (a, b) = if t <= 0.5 {
        (STOPS[0], STOPS[1])
    } else {
        (STOPS[1], STOPS[2])
    };
    let f = ((t - a.0) / (b.0 - a.0)).clamp(0.0, 1.0);
    let c = |k: usize| (a.1[k] + f * (b.1[k] - a.1[k])).round() as u8;
    RGBColor(c(0), c(1), c(2))
}

/// Grey for a non-finite cell, so it reads as "no value" rather than as low or high.
const MISSING: RGBColor = RGBColor(200, 200, 200);

impl Figure for Heatmap {
    fn validate(&self) -> Result<(), RenderError> {
        let (rows, cols) = self.shape();
        if rows == 0 || cols == 0 {
            return Err(RenderError::Input("heatmap matrix is empty".into()));
        }
        if let Some((i, r)) = self
            .values
            .iter()
            .enumerate()
            .find(|(_, r)| r.len() != cols)
        {
            return Err(RenderError::Input(format!(
                "heatmap row {i} has {} values, row 0 has {cols}",
                r.len()
            )));
        }
        if self.row_labels.len() != rows || self.col_labels.len() != cols {
            return Err(RenderError::Input(format!(
                "heatmap is {rows}x{cols} but has {} row and {} column labels",
                self.row_labels.len(),
                self.col_labels.len()
            )));
        }
        let (lo, hi) = self.bounds();
        if !lo.is_finite() || !hi.is_finite() || lo > hi {
            return Err(RenderError::Input(format!(
                "heatmap value range {lo}..{hi} is not a finite, ordered range"
            )));
        }
        Ok(())
    }

    fn default_size(&self) -> (u32, u32) {
        (860, 760)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), RenderError> {
        root.fill(&WHITE)?;
        let (w, h) = root.dim_in_pixel();
        let s = scale_for(h.min(w));
        let body = below_title(root, &self.title, s)?;
        let (rows, cols) = self.shape();
        let (k, m) = (rows as f64, cols as f64);
        let bounds = self.bounds();

        let bar_w = (120.0 * s) as u32;
        let (body_w, _) = body.dim_in_pixel();
        let (main, bar) = body.split_horizontally(body_w.saturating_sub(bar_w));
        let margin = (16.0 * s) as i32;
        let x_area = (60.0 * s) as i32;

        // y runs upwards, so row r occupies k-r-1..k-r.
        let mut chart = ChartBuilder::on(&main)
            .margin(margin)
            .x_label_area_size(x_area)
            .y_label_area_size((90.0 * s) as i32)
            .build_cartesian_2d(TickAxis::cells(cols), TickAxis::cells(rows))?;
        let col_label = |v: &f64| {
            let c = (v - 0.5).round().clamp(0.0, m - 1.0) as usize;
            self.col_labels[c].clone()
        };
        let row_label = |v: &f64| {
            let r = (k - v - 0.5).round().clamp(0.0, k - 1.0) as usize;
            self.row_labels[r].clone()
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(cols)
            .y_labels(rows)
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style(font(17.0 * s))
            .axis_desc_style(font(19.0 * s))
            .x_label_formatter(&col_label)
            .y_label_formatter(&row_label)
            .draw()?;

        let (pw, ph) = chart.plotting_area().dim_in_pixel();
        let cell_px = (f64::from(pw) / m).min(f64::from(ph) / k);
        let text_px = (cell_px * 0.22).clamp(7.0, 30.0 * s);
        let centred = Pos::new(HPos::Center, VPos::Center);
        for (r, row) in self.values.iter().enumerate() {
            let y0 = k - r as f64;
            for (c, &v) in row.iter().enumerate() {
                let x0 = c as f64;
                let (fill, label, dark) = if v.is_finite() {
                    let t = unit(v, bounds);
                    (colour(t), format!("{v:.*}", self.decimals), t > 0.55)
                } else {
                    (MISSING, "n/a".to_string(), false)
                };
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x0, y0), (x0 + 1.0, y0 - 1.0)],
                    fill.filled(),
                )))?;
                // Thin white borders keep neighbouring cells of similar colour apart.
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x0, y0), (x0 + 1.0, y0 - 1.0)],
                    WHITE.stroke_width(1),
                )))?;
                let text_colour = if dark { WHITE } else { BLACK };
                chart.draw_series(std::iter::once(Text::new(
                    label,
                    (x0 + 0.5, y0 - 0.5),
                    font(text_px).color(&text_colour).pos(centred),
                )))?;
            }
        }

        // Colour bar with the same top margin and bottom label area as the matrix, so
        // its scale spans exactly the matrix's height.
        let (lo, hi) = bounds;
        let (bar_lo, bar_hi) = if hi > lo {
            (lo, hi)
        } else {
            (lo - 0.5, hi + 0.5)
        };
        let span = bar_hi - bar_lo;
        let mut cbar = ChartBuilder::on(&bar)
            .margin_top(margin)
            .margin_bottom(margin)
            .margin_right((8.0 * s) as i32)
            .x_label_area_size(x_area)
            .right_y_label_area_size((62.0 * s) as i32)
            .build_cartesian_2d(0.0..1.0, bar_lo..bar_hi)?;
        cbar.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_labels(6)
            .label_style(font(15.0 * s))
            .y_label_formatter(&|v| tick_label(*v, span))
            .draw()?;
        const STEPS: usize = 64;
        cbar.draw_series((0..STEPS).map(|i| {
            let a = bar_lo + span * i as f64 / STEPS as f64;
            let b = bar_lo + span * (i + 1) as f64 / STEPS as f64;
            let t = unit(0.5 * (a + b), bounds);
            Rectangle::new([(0.0, a), (1.0, b)], colour(t).filled())
        }))?;
        Ok(())
    }
}

/// Writes `map` to `stem.png` and `stem.svg`; same as [`Heatmap::write`].
pub fn heatmap(stem: &Path, map: &Heatmap, opts: &PlotOptions) -> Result<WrittenFiles, PlotError> {
    map.write(stem, opts)
}

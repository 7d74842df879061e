//! Line plots of named (x, y) series: training-loss curves, sensitivity sweeps (with
//! optional error bars, e.g. a standard error over seeds).

use std::path::Path;

use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::render::{render_png, render_svg, write_figure, Figure};
use crate::style::{
    below_title, draw_chart_markers, draw_legend, font, legend_height, padded_range, scale_for,
    tick_label, LegendEntry, Marker, TickAxis, PALETTE,
};
use crate::{PlotError, PlotOptions, RenderError, WrittenFiles};

/// Series with at most this many points also get a marker at every point: a sensitivity
/// sweep has a handful of settings and each one is a measurement, while a loss curve has
/// thousands of steps where markers would only blur the line.
const MARKER_MAX_POINTS: usize = 40;

/// One named curve.
#[derive(Debug, Clone, PartialEq)]
pub struct LineSeries {
    /// Legend label.
    pub name: String,
    /// Points in drawing order (not re-sorted: the caller decides what connects to what).
    pub points: Vec<(f64, f64)>,
    /// Half-lengths of vertical error bars, one per point (a bar spans y ± e; 0 draws
    /// none), or empty for a series without bars.
    pub errors: Vec<f64>,
}

impl LineSeries {
    /// A named series without error bars.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            errors: Vec::new(),
        }
    }

    /// The same series with error bars (see [`Self::errors`]).
    pub fn with_errors(mut self, errors: Vec<f64>) -> Self {
        self.errors = errors;
        self
    }
}

/// A line plot of several series, coloured from a fixed 10-colour cycle, with a legend
/// below the axes. Non-finite points (and, with [`LinePlot::log_y`], points with y ≤ 0)
/// are skipped.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LinePlot {
    /// Figure title.
    pub title: String,
    /// Horizontal axis description.
    pub x_label: String,
    /// Vertical axis description.
    pub y_label: String,
    /// The curves, drawn and listed in the legend in this order.
    pub series: Vec<LineSeries>,
    /// Logarithmic vertical axis (training losses spanning decades). The axis is drawn in
    /// log10 space with tick labels showing the original values.
    pub log_y: bool,
}

impl LinePlot {
    /// An empty plot with a title and axis descriptions.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Self::default()
        }
    }

    /// Adds a series (builder style).
    pub fn with_series(self, name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        self.with_line(LineSeries::new(name, points))
    }

    /// Adds a series built by the caller, e.g. one with error bars (builder style).
    pub fn with_line(mut self, series: LineSeries) -> Self {
        self.series.push(series);
        self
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

    /// The drawable points of a series, with y already in axis space.
    fn axis_points(&self, s: &LineSeries) -> Vec<(f64, f64)> {
        s.points
            .iter()
            .filter(|(x, y)| self.drawable(*x, *y))
            .map(|&(x, y)| (x, self.axis_y(y)))
            .collect()
    }

    /// The error bars of a series in axis space, as (x, low end, high end). On a log axis
    /// a bar reaching 0 or below is cut at its point.
    fn axis_bars(&self, s: &LineSeries) -> Vec<(f64, f64, f64)> {
        s.points
            .iter()
            .zip(&s.errors)
            .filter(|&(&(x, y), &e)| self.drawable(x, y) && e > 0.0)
            .map(|(&(x, y), &e)| {
                let low = if self.log_y && y - e <= 0.0 { y } else { y - e };
                (x, self.axis_y(low), self.axis_y(y + e))
            })
            .collect()
    }

    fn drawable(&self, x: f64, y: f64) -> bool {
        x.is_finite() && y.is_finite() && (!self.log_y || y > 0.0)
    }

    fn axis_y(&self, y: f64) -> f64 {
        if self.log_y {
            y.log10()
        } else {
            y
        }
    }
}

impl Figure for LinePlot {
    fn validate(&self) -> Result<(), RenderError> {
        // Every set of points draws something (an empty plot shows empty axes); only
        // error bars that do not pair with the points are rejected.
        for s in &self.series {
            if !s.errors.is_empty() && s.errors.len() != s.points.len() {
                return Err(RenderError::Input(format!(
                    "series {:?} has {} points but {} error bars; give one per point or none",
                    s.name,
                    s.points.len(),
                    s.errors.len()
                )));
            }
            if let Some(e) = s.errors.iter().find(|e| !(e.is_finite() && **e >= 0.0)) {
                return Err(RenderError::Input(format!(
                    "series {:?} has an error bar of {e}; expected a finite number >= 0",
                    s.name
                )));
            }
        }
        Ok(())
    }

    fn default_size(&self) -> (u32, u32) {
        (960, 680)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), RenderError> {
        root.fill(&WHITE)?;
        let (w, h) = root.dim_in_pixel();
        let s = scale_for(h);
        let body = below_title(root, &self.title, s)?;
        let entries: Vec<LegendEntry> = self
            .series
            .iter()
            .enumerate()
            .map(|(i, ser)| LegendEntry {
                label: ser.name.clone(),
                color: PALETTE[i % PALETTE.len()],
                marker: Marker::Line,
            })
            .collect();
        let (_, body_h) = body.dim_in_pixel();
        let legend_h = legend_height(&body, &entries, s, w as i32)?.min(body_h / 2);
        let (plot_area, legend) = body.split_vertically(body_h - legend_h);
        draw_legend(&legend, &entries, s)?;

        let pts: Vec<Vec<(f64, f64)>> = self.series.iter().map(|x| self.axis_points(x)).collect();
        let bars: Vec<Vec<(f64, f64, f64)>> =
            self.series.iter().map(|x| self.axis_bars(x)).collect();
        let xr = padded_range(pts.iter().flatten().map(|p| p.0));
        let bar_ends = bars.iter().flatten().flat_map(|b| [b.1, b.2]);
        let yr = padded_range(pts.iter().flatten().map(|p| p.1).chain(bar_ends));
        let (xspan, yspan) = (xr.end - xr.start, yr.end - yr.start);
        let log_y = self.log_y;
        let y_fmt = move |v: &f64| {
            if log_y {
                let real = 10f64.powf(*v);
                // The label is the value itself, so its precision follows its magnitude.
                tick_label(real, real.abs().max(f64::MIN_POSITIVE))
            } else {
                tick_label(*v, yspan)
            }
        };
        // A log axis gets 1-2-5 ticks; a linear one keeps plotters' own tick choice
        // (hence the two coordinate types, and the chart drawn by a generic helper).
        let mut builder = ChartBuilder::on(&plot_area);
        builder
            .margin((16.0 * s) as i32)
            .x_label_area_size((52.0 * s) as i32)
            .y_label_area_size((84.0 * s) as i32);
        if log_y {
            let chart = builder.build_cartesian_2d(xr, TickAxis::log10(yr))?;
            self.draw_chart(chart, &pts, &bars, xspan, &y_fmt, s)
        } else {
            let chart = builder.build_cartesian_2d(xr, yr)?;
            self.draw_chart(chart, &pts, &bars, xspan, &y_fmt, s)
        }
    }
}

impl LinePlot {
    fn draw_chart<DB: DrawingBackend, Y>(
        &self,
        mut chart: ChartContext<'_, DB, Cartesian2d<RangedCoordf64, Y>>,
        pts: &[Vec<(f64, f64)>],
        bars: &[Vec<(f64, f64, f64)>],
        xspan: f64,
        y_fmt: &dyn Fn(&f64) -> String,
        s: f64,
    ) -> Result<(), RenderError>
    where
        Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
    {
        let y_desc = if self.log_y && !self.y_label.is_empty() {
            format!("{} (log scale)", self.y_label)
        } else {
            self.y_label.clone()
        };
        chart
            .configure_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(y_desc)
            .label_style(font(15.0 * s))
            .axis_desc_style(font(18.0 * s))
            .x_label_formatter(&|v| tick_label(*v, xspan))
            .y_label_formatter(y_fmt)
            .bold_line_style(RGBColor(215, 215, 215))
            .light_line_style(RGBColor(242, 242, 242))
            .max_light_lines(2)
            .draw()?;

        let line_w = (2.0 * s).round().max(1.0) as i32;
        for (i, p) in pts.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            draw_chart_markers(&mut chart, Marker::Line, p, line_w, color)?;
            if p.len() <= MARKER_MAX_POINTS {
                let r = (4.0 * s).round().max(2.0) as i32;
                draw_chart_markers(&mut chart, Marker::Circle, p, r, color)?;
            }
            // Each bar: a vertical line with a short cap at both ends.
            let cap = 0.01 * xspan;
            let bar_style = color.stroke_width((1.5 * s).round().max(1.0) as u32);
            chart.draw_series(bars[i].iter().flat_map(|&(x, low, high)| {
                [
                    vec![(x, low), (x, high)],
                    vec![(x - cap, low), (x + cap, low)],
                    vec![(x - cap, high), (x + cap, high)],
                ]
                .map(|path| PathElement::new(path, bar_style))
            }))?;
        }
        Ok(())
    }
}

/// Writes `plot` to `stem.png` and `stem.svg`; same as [`LinePlot::write`].
pub fn line_plot(
    stem: &Path,
    plot: &LinePlot,
    opts: &PlotOptions,
) -> Result<WrittenFiles, PlotError> {
    plot.write(stem, opts)
}

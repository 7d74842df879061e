//! Shared look: font, colours, markers, the legend strip and axis ranges.

use std::ops::Range;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::RenderError;

/// Family name the embedded font is registered under. It doubles as the SVG
/// `font-family` attribute, so it is written as a CSS fallback list: viewers that have
/// DejaVu Sans show the SVG exactly like the PNG (same metrics the layout was computed
/// with), and the rest fall back to their sans-serif.
pub(crate) const FONT_FAMILY: &str = "DejaVu Sans, sans-serif";

/// Text style of `px` pixels in the embedded font.
pub(crate) fn font(px: f64) -> TextStyle<'static> {
    TextStyle::from((FONT_FAMILY, px).into_font()).color(&BLACK)
}

/// `root` below `title` (all of `root` when the title is empty). The title is set at
/// 26·`s` pixels, or smaller when that would be wider than the figure (long task and dataset
/// names), so it is never clipped at the edges; it keeps at least 12 pixels to stay legible.
pub(crate) fn below_title<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    s: f64,
) -> Result<DrawingArea<DB, Shift>, RenderError> {
    if title.is_empty() {
        return Ok(root.clone());
    }
    let (w, _) = root.dim_in_pixel();
    let room = 0.96 * f64::from(w);
    let mut px = 26.0 * s;
    let (text_w, _) = root.estimate_text_size(title, &font(px))?;
    if f64::from(text_w) > room {
        px = (px * room / f64::from(text_w)).max(12.0);
    }
    Ok(root.titled(title, font(px))?)
}

/// Scale factor for text and markers, so a larger image does not get tiny text; the
/// sizes below were chosen for a 700-pixel-high figure. Small images keep at least 70 %
/// of that, since text below about 10 pixels stops being readable.
pub(crate) fn scale_for(height: u32) -> f64 {
    (f64::from(height) / 700.0).clamp(0.7, 4.0)
}

/// Grey for the dataset's behaviour front: present but in the background.
pub(crate) const DATASET_GREY: RGBColor = RGBColor(170, 170, 170);
/// In-distribution points (matplotlib's tab:blue).
pub(crate) const IN_DIST_COLOR: RGBColor = RGBColor(31, 119, 180);
/// Interpolation points (tab:orange).
pub(crate) const INTERP_COLOR: RGBColor = RGBColor(255, 127, 14);
/// Extrapolation points (tab:green); together with distinct marker shapes the three stay
/// apart in greyscale and for the common colour-vision deficiencies.
pub(crate) const EXTRAP_COLOR: RGBColor = RGBColor(44, 160, 44);

/// Cycle for line-plot series (matplotlib's tab10).
pub(crate) const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Marker shapes shared by the charts and the legend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Marker {
    /// Filled circle.
    Circle,
    /// Filled upward triangle.
    Triangle,
    /// Filled square.
    Square,
    /// A short line segment (line series, true front).
    Line,
}

/// Draws `marker` of half-size `r` at each of `points` on a cartesian f64 chart.
pub(crate) fn draw_chart_markers<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, impl Ranged<ValueType = f64>>>,
    marker: Marker,
    points: &[(f64, f64)],
    r: i32,
    color: RGBColor,
) -> Result<(), RenderError> {
    let style = color.filled();
    let pts = points.iter().copied();
    match marker {
        Marker::Circle => {
            chart.draw_series(pts.map(|p| Circle::new(p, r, style)))?;
        }
        Marker::Triangle => {
            chart.draw_series(pts.map(|p| TriangleMarker::new(p, r + 1, style)))?;
        }
        Marker::Square => {
            chart.draw_series(
                pts.map(|p| EmptyElement::at(p) + Rectangle::new([(-r, -r), (r, r)], style)),
            )?;
        }
        Marker::Line => {
            chart.draw_series(LineSeries::new(pts, color.stroke_width(r.max(1) as u32)))?;
        }
    }
    Ok(())
}

/// Draws a marker at pixel `(x, y)` of `area` (used for the legend).
pub(crate) fn draw_marker<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    marker: Marker,
    (x, y): (i32, i32),
    r: i32,
    color: RGBColor,
    line_width: u32,
) -> Result<(), RenderError> {
    match marker {
        Marker::Circle => area.draw(&Circle::new((x, y), r, color.filled()))?,
        Marker::Triangle => area.draw(&TriangleMarker::new((x, y), r + 1, color.filled()))?,
        Marker::Square => area.draw(&Rectangle::new(
            [(x - r, y - r), (x + r, y + r)],
            color.filled(),
        ))?,
        Marker::Line => area.draw(&PathElement::new(
            vec![(x - 3 * r, y), (x + 3 * r, y)],
            color.stroke_width(line_width),
        ))?,
    }
    Ok(())
}

/// One legend entry.
#[derive(Debug, Clone)]
pub(crate) struct LegendEntry {
    pub label: String,
    pub color: RGBColor,
    pub marker: Marker,
}

/// Geometry of the legend strip: entries flow left to right and wrap onto new rows.
struct LegendLayout {
    rows: Vec<Vec<(usize, i32)>>, // (entry index, entry width)
    row_h: i32,
    r: i32,
    gap: i32,
}

fn legend_layout<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[LegendEntry],
    scale: f64,
    width: i32,
) -> Result<LegendLayout, RenderError> {
    let style = font(16.0 * scale);
    let r = (5.0 * scale).round().max(2.0) as i32;
    let gap = (22.0 * scale) as i32;
    let row_h = (28.0 * scale) as i32;
    let mut rows: Vec<Vec<(usize, i32)>> = vec![Vec::new()];
    let mut used = 0;
    for (i, e) in entries.iter().enumerate() {
        let (tw, _) = area.estimate_text_size(&e.label, &style)?;
        let w = 8 * r + tw as i32;
        let last = rows.last_mut().expect("rows is never empty");
        if !last.is_empty() && used + gap + w > width {
            rows.push(vec![(i, w)]);
            used = w;
        } else {
            used += if last.is_empty() { w } else { gap + w };
            last.push((i, w));
        }
    }
    Ok(LegendLayout {
        rows,
        row_h,
        r,
        gap,
    })
}

/// Pixel height the legend needs when drawn `width` pixels wide.
pub(crate) fn legend_height<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[LegendEntry],
    scale: f64,
    width: i32,
) -> Result<u32, RenderError> {
    if entries.is_empty() {
        return Ok(0);
    }
    let l = legend_layout(area, entries, scale, width)?;
    Ok((l.rows.len() as i32 * l.row_h + l.row_h / 2) as u32)
}

/// Draws the legend centred in `area`. A strip of its own (rather than plotters' legend
/// box inside the axes) never hides data, wherever the front happens to lie.
pub(crate) fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[LegendEntry],
    scale: f64,
) -> Result<(), RenderError> {
    if entries.is_empty() {
        return Ok(());
    }
    let (w, h) = area.dim_in_pixel();
    let l = legend_layout(area, entries, scale, w as i32)?;
    let style = font(16.0 * scale).pos(Pos::new(HPos::Left, VPos::Center));
    let total_h = l.rows.len() as i32 * l.row_h;
    let mut y = (h as i32 - total_h) / 2 + l.row_h / 2;
    for row in &l.rows {
        let row_w: i32 = row.iter().map(|(_, w)| *w).sum::<i32>() + l.gap * (row.len() as i32 - 1);
        let mut x = (w as i32 - row_w).max(0) / 2;
        for &(i, ew) in row {
            let e = &entries[i];
            let lw = (2.0 * scale).round().max(1.0) as u32;
            draw_marker(area, e.marker, (x + 3 * l.r, y), l.r, e.color, lw)?;
            area.draw(&Text::new(e.label.clone(), (x + 7 * l.r, y), style.clone()))?;
            x += ew + l.gap;
        }
        y += l.row_h;
    }
    Ok(())
}

/// Axis range covering `values` with a 5 % margin. Degenerate cases get a usable range
/// instead of a zero-width axis (which plotters cannot map): no finite value gives 0..1,
/// a single distinct value v gives v ± max(10 % of |v|, 1).
pub(crate) fn padded_range(values: impl IntoIterator<Item = f64>) -> Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.into_iter().filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return 0.0..1.0;
    }
    let span = hi - lo;
    let magnitude = lo.abs().max(hi.abs()).max(1.0);
    if span <= 1e-9 * magnitude {
        let pad = (0.1 * lo.abs()).max(1.0);
        return (lo - pad)..(hi + pad);
    }
    let pad = 0.05 * span;
    (lo - pad)..(hi + pad)
}

/// Formats a tick value with just enough decimals for an axis spanning `span`, so labels
/// read `-150` or `0.25` rather than `-150.00000000001`.
pub(crate) fn tick_label(v: f64, span: f64) -> String {
    let v = if v.abs() < 1e-12 * span.max(1e-300) {
        0.0
    } else {
        v
    };
    let mag = v.abs();
    if mag != 0.0 && !(1e-4..1e6).contains(&mag) {
        return format!("{v:.2e}");
    }
    let decimals = if span > 0.0 && span.is_finite() {
        (2.0 - span.log10().floor()).clamp(0.0, 8.0) as usize
    } else {
        2
    };
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn padded_range_handles_degenerate_input() {
        assert_eq!(padded_range([]), 0.0..1.0);
        assert_eq!(padded_range([f64::NAN]), 0.0..1.0);
        let r = padded_range([-150.0, -150.0]);
        assert!(r.start < -150.0 && r.end > -150.0);
        let r = padded_range([0.0]);
        assert_eq!(r, -1.0..1.0);
        let r = padded_range([0.0, 10.0]);
        assert!((r.start + 0.5).abs() < 1e-12 && (r.end - 10.5).abs() < 1e-12);
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(-150.0, 140.0), "-150");
        assert_eq!(tick_label(0.25, 1.0), "0.25");
        assert_eq!(tick_label(1e-17, 1.0), "0");
        assert_eq!(tick_label(2.5e7, 1e7), "2.50e7");
    }

    #[test]
    fn log_ticks_use_round_values() {
        let t = TickAxis::log10(-2.1..0.4);
        assert_eq!(t.ticks, vec![-2.0, -1.0, 0.0]);
        let t = TickAxis::log10(-1.1..0.1);
        let real: Vec<f64> = t
            .ticks
            .iter()
            .map(|v| (10f64.powf(*v) * 1e6).round() / 1e6)
            .collect();
        assert_eq!(real, vec![0.1, 0.2, 0.5, 1.0]);
        let t = TickAxis::log10(0.31..0.32);
        assert_eq!(t.ticks.len(), 5);
        assert_eq!(TickAxis::cells(3).ticks, vec![0.5, 1.5, 2.5]);
    }
}

/// A linear f64 axis whose tick positions are given rather than chosen by plotters: the
/// cell centres of a heatmap (one label per row or column), or 1-2-5 steps on a log10
/// axis. (plotters' `with_key_points` wrapper would do, but it drops the default label
/// formatting that custom label formatters rely on.)
#[derive(Debug, Clone)]
pub(crate) struct TickAxis {
    range: Range<f64>,
    ticks: Vec<f64>,
}

impl TickAxis {
    /// 0..n with a tick at the centre of every unit cell.
    pub(crate) fn cells(n: usize) -> Self {
        Self {
            range: 0.0..n as f64,
            ticks: (0..n).map(|i| i as f64 + 0.5).collect(),
        }
    }

    /// `range` in log10 units with ticks at values 1, 2 and 5 × 10^k (only the powers of
    /// ten when those alone give 3 or more ticks); a range inside one such step gets 5
    /// evenly spaced ticks instead, so the axis is never unlabelled.
    pub(crate) fn log10(range: Range<f64>) -> Self {
        let inside = |t: &f64| range.start <= *t && *t <= range.end;
        let decades = (range.start.floor() as i64)..=(range.end.ceil() as i64);
        let mut ticks: Vec<f64> = decades.clone().map(|d| d as f64).filter(inside).collect();
        if ticks.len() < 3 {
            ticks = decades
                .flat_map(|d| [1.0f64, 2.0, 5.0].map(|m| d as f64 + m.log10()))
                .filter(inside)
                .collect();
        }
        if ticks.len() < 2 {
            let step = (range.end - range.start) / 4.0;
            ticks = (0..5).map(|i| range.start + step * f64::from(i)).collect();
        }
        Self { range, ticks }
    }
}

impl Ranged for TickAxis {
    type ValueType = f64;
    type FormatOption = DefaultFormatting;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let span = self.range.end - self.range.start;
        let f = if span > 0.0 {
            (value - self.range.start) / span
        } else {
            0.5
        };
        limit.0 + (f * f64::from(limit.1 - limit.0)).round() as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        // Light (minor) points would only feed faint grid lines; the given ticks are all
        // there is.
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> Range<f64> {
        self.range.clone()
    }
}

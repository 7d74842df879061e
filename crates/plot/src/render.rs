//! Backend-independent rendering: one drawing routine per figure, run once into an RGB
//! buffer (PNG) and once into a string (SVG), then both written atomically.

use std::ffi::OsString;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ab_glyph::FontRef;
use diffmorl_core::io::{write_atomic, OverwritePolicy};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::canvas::PngCanvas;
use crate::style::FONT_FAMILY;
use crate::{PlotError, PlotOptions, RenderError, WrittenFiles};

/// DejaVu Sans, embedded so text renders without any system font (see assets/fonts/).
static DEJAVU_SANS: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// Smallest and largest accepted image side; below the lower bound the axes and legend no
/// longer fit, above the upper one the RGB buffer alone would be gigabytes.
const MIN_SIDE: u32 = 120;
const MAX_SIDE: u32 = 16_384;

/// Registers the embedded font with plotters once per process and returns it parsed for
/// [`PngCanvas`]. plotters measures text by looking fonts up by family name in a global
/// table, so every figure's text must use [`FONT_FAMILY`], the name registered here.
pub(crate) fn ensure_font() -> Result<&'static FontRef<'static>, RenderError> {
    static FONT: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FONT.get_or_init(|| {
        plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, DEJAVU_SANS).ok()?;
        FontRef::try_from_slice(DEJAVU_SANS).ok()
    })
    .as_ref()
    .ok_or(RenderError::Font)
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for RenderError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        RenderError::Draw(e.to_string())
    }
}

/// A figure that can draw itself on any plotters backend.
pub(crate) trait Figure {
    /// Checks the input before anything is drawn, so bad data gives a clear message
    /// rather than an odd plot.
    fn validate(&self) -> Result<(), RenderError>;
    /// Size used when [`PlotOptions::size`] is `None`.
    fn default_size(&self) -> (u32, u32);
    /// Draws the whole figure on `root`, which covers the full image.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), RenderError>;
}

fn checked_size(fig: &impl Figure, size: Option<(u32, u32)>) -> Result<(u32, u32), RenderError> {
    let (w, h) = size.unwrap_or_else(|| fig.default_size());
    if !(MIN_SIDE..=MAX_SIDE).contains(&w) || !(MIN_SIDE..=MAX_SIDE).contains(&h) {
        return Err(RenderError::Input(format!(
            "image size {w}x{h} outside {MIN_SIDE}..={MAX_SIDE} pixels per side"
        )));
    }
    Ok((w, h))
}

/// Renders `fig` to PNG bytes.
pub(crate) fn render_png(
    fig: &impl Figure,
    size: Option<(u32, u32)>,
) -> Result<Vec<u8>, RenderError> {
    fig.validate()?;
    let font = ensure_font()?;
    let (w, h) = checked_size(fig, size)?;
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    {
        let root = PngCanvas::new(&mut rgb, (w, h), font).into_drawing_area();
        fig.draw(&root)?;
        root.present()?;
    }
    let mut out = Vec::with_capacity(rgb.len() / 8);
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let enc_err = |e: png::EncodingError| RenderError::Encode(e.to_string());
        let mut writer = enc.write_header().map_err(enc_err)?;
        writer.write_image_data(&rgb).map_err(enc_err)?;
        writer.finish().map_err(enc_err)?;
    }
    Ok(out)
}

/// Renders `fig` to an SVG document.
pub(crate) fn render_svg(
    fig: &impl Figure,
    size: Option<(u32, u32)>,
) -> Result<String, RenderError> {
    fig.validate()?;
    // The SVG backend still measures text through the registered font to place labels.
    ensure_font()?;
    let (w, h) = checked_size(fig, size)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        fig.draw(&root)?;
        root.present()?;
    }
    Ok(svg)
}

/// `X` → (`X.png`, `X.svg`). A trailing `.png` or `.svg` on `stem` is dropped so that
/// passing either file name works too; any other extension is kept (`front.v2` →
/// `front.v2.png`), because `Path::with_extension` would silently eat it.
pub(crate) fn output_paths(stem: &Path) -> Result<(PathBuf, PathBuf), RenderError> {
    let name = stem
        .file_name()
        .ok_or_else(|| RenderError::Input(format!("{} has no file name", stem.display())))?;
    let base = match stem.extension().and_then(|e| e.to_str()) {
        Some(ext) if ext.eq_ignore_ascii_case("png") || ext.eq_ignore_ascii_case("svg") => {
            stem.with_extension("")
        }
        _ => stem.to_path_buf(),
    };
    let with = |ext: &str| {
        let mut n: OsString = base.file_name().unwrap_or(name).to_os_string();
        n.push(ext);
        base.with_file_name(n)
    };
    Ok((with(".png"), with(".svg")))
}

fn write_one(path: &Path, policy: OverwritePolicy, bytes: &[u8]) -> Result<(), PlotError> {
    write_atomic(path, policy, |w| w.write_all(bytes)).map_err(|e: io::Error| {
        if e.kind() == io::ErrorKind::AlreadyExists {
            PlotError::Exists {
                path: path.to_path_buf(),
            }
        } else {
            PlotError::Io {
                path: path.to_path_buf(),
                source: e,
            }
        }
    })
}

/// Renders both images in memory, then writes `X.png` and `X.svg`. Both destinations are
/// checked before either is written so that a refusal leaves no half-updated pair.
pub(crate) fn write_figure(
    fig: &impl Figure,
    stem: &Path,
    opts: &PlotOptions,
) -> Result<WrittenFiles, PlotError> {
    let (png_path, svg_path) = output_paths(stem).map_err(|source| PlotError::Render {
        path: stem.to_path_buf(),
        source,
    })?;
    if opts.overwrite == OverwritePolicy::Refuse {
        for p in [&png_path, &svg_path] {
            if p.exists() {
                return Err(PlotError::Exists { path: p.clone() });
            }
        }
    }
    let png = render_png(fig, opts.size).map_err(|source| PlotError::Render {
        path: png_path.clone(),
        source,
    })?;
    let svg = render_svg(fig, opts.size).map_err(|source| PlotError::Render {
        path: svg_path.clone(),
        source,
    })?;
    write_one(&png_path, opts.overwrite, &png)?;
    write_one(&svg_path, opts.overwrite, svg.as_bytes())?;
    Ok(WrittenFiles {
        png: png_path,
        svg: svg_path,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_paths_append_extensions() {
        let (p, s) = output_paths(Path::new("out/front")).unwrap();
        assert_eq!(p, Path::new("out/front.png"));
        assert_eq!(s, Path::new("out/front.svg"));
        let (p, s) = output_paths(Path::new("out/front.v2")).unwrap();
        assert_eq!(p, Path::new("out/front.v2.png"));
        assert_eq!(s, Path::new("out/front.v2.svg"));
        let (p, s) = output_paths(Path::new("front.PNG")).unwrap();
        assert_eq!(p, Path::new("front.png"));
        assert_eq!(s, Path::new("front.svg"));
        assert!(output_paths(Path::new("..")).is_err());
    }

    #[test]
    fn embedded_font_registers() {
        ensure_font().unwrap();
        ensure_font().unwrap();
    }
}

//! Figures for diffmorl runs: Pareto fronts, the grid case study's goal matrix, and line
//! plots (training losses, sensitivity sweeps), each written as a PNG and an SVG.
//!
//! Everything here renders on a bare machine: plotters is built without its default
//! features (which would need fontconfig and freetype through `font-kit`), text is drawn
//! with ab_glyph from DejaVu Sans embedded in the binary (`assets/fonts/`, Bitstream Vera
//! licence), and PNGs are encoded in memory with the pure-Rust `png` crate.
//!
//! Files go through [`diffmorl_core::io::write_atomic`]: both images are rendered in
//! memory first, so a drawing error writes nothing, and each file appears in one rename,
//! so a crash never leaves a truncated image. An existing file is refused unless
//! [`PlotOptions::overwrite`] says [`OverwritePolicy::Replace`].
//!
//! ```no_run
//! use diffmorl_core::PreferenceKind;
//! use diffmorl_plot::{EvaluatedPoint, ParetoPlot, PlotOptions};
//!
//! let mut plot = ParetoPlot::new("MO-LQR (2 objectives)", ["objective 1", "objective 2"]);
//! plot.dataset_front = vec![vec![-250.0, -160.0], vec![-200.0, -200.0]];
//! plot.evaluated.push(EvaluatedPoint::new(vec![-180.0, -190.0], PreferenceKind::Interpolation));
//! let files = plot.write("runs/lqr/pareto".as_ref(), &PlotOptions::default()).unwrap();
//! println!("{} and {}", files.png.display(), files.svg.display());
//! ```

#![warn(missing_docs)]

mod canvas;
mod heatmap;
mod lines;
mod pareto;
mod render;
mod style;

use std::io;
use std::path::PathBuf;

pub use diffmorl_core::io::OverwritePolicy;
pub use heatmap::{heatmap, Heatmap};
pub use lines::{line_plot, LinePlot, LineSeries};
pub use pareto::{pareto_plot, EvaluatedPoint, ParetoPlot};

/// How a figure is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlotOptions {
    /// Whether an existing `X.png` / `X.svg` may be replaced. Default: refuse, because a
    /// figure usually sits next to the results it was drawn from and silently replacing it
    /// would hide which run produced it.
    pub overwrite: OverwritePolicy,
    /// Image size in pixels (width, height); `None` picks a size that suits the figure
    /// (wider for the three side-by-side panels of a 3-objective Pareto plot). The SVG
    /// uses the same size in user units.
    pub size: Option<(u32, u32)>,
}

impl Default for PlotOptions {
    fn default() -> Self {
        Self {
            overwrite: OverwritePolicy::Refuse,
            size: None,
        }
    }
}

impl PlotOptions {
    /// Default options but replacing existing files (`--force`).
    pub fn replace() -> Self {
        Self {
            overwrite: OverwritePolicy::Replace,
            ..Self::default()
        }
    }
}

/// The two files a figure was written to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WrittenFiles {
    /// The raster image.
    pub png: PathBuf,
    /// The vector image.
    pub svg: PathBuf,
}

/// Why a figure could not be rendered in memory (no file involved yet).
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The input data cannot make this figure (wrong dimensions, no objectives, ...).
    #[error("invalid figure input: {0}")]
    Input(String),
    /// plotters failed while drawing.
    #[error("drawing failed: {0}")]
    Draw(String),
    /// The PNG encoder failed.
    #[error("PNG encoding failed: {0}")]
    Encode(String),
    /// The embedded font could not be parsed (a corrupted build, never user input).
    #[error("the embedded DejaVu Sans font could not be loaded")]
    Font,
}

/// Why a figure could not be written; every variant names the file concerned.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The destination exists and the policy was [`OverwritePolicy::Refuse`].
    #[error("{} already exists; refusing to overwrite it (choose another path or pass --force)", path.display())]
    Exists {
        /// The existing file.
        path: PathBuf,
    },
    /// Creating, writing or renaming the file failed.
    #[error("cannot write figure {}: {source}", path.display())]
    Io {
        /// The destination file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
    /// Rendering failed before anything was written.
    #[error("cannot render figure {}: {source}", path.display())]
    Render {
        /// The destination file that was not written.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: RenderError,
    },
}

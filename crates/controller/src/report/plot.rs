//! PNG figures for the vibration-test reports, drawn with plotters: PSD of control against
//! reference with tolerance bands (log-log), FRF magnitude and coherence (log-x), sine
//! amplitude against frequency, replication error per iteration (linear).
//!
//! plotters' bitmap backend draws into an RGB buffer and the `png` crate encodes it. This file
//! holds what the reports need on top of plotters: a [`Figure`] of [`Panel`]s in a grid, the
//! axis ranges and ticks, the legend's place, and errors instead of panics: every input, NaN,
//! infinities, huge, tiny or negative data on a log axis included, gives an image or a
//! [`PlotError`].
//!
//! A [`Figure`] is a grid of [`Panel`]s, `columns` to a row, under the figure title. Each panel
//! has a frame, ticks and tick labels (linear steps of 1, 2 or 5 × 10^k; decades with minor
//! grid lines 2…9 on a log axis), light grey grid lines, axis labels, a title and a legend of
//! its labelled series, placed in the corner (or edge middle) of the plot area where it hides
//! the least data. plotters' own log axis labels a handful of linear steps inside a decade and
//! its numbers print 1e-5 as `0.00001`, so both axis kinds are one coordinate type of this
//! file (`Axis`) with the tick choice below.
//!
//! Data rules:
//! - A point whose x or y is NaN or infinite, or not positive on a log axis, is skipped and
//!   breaks the line: no segment is drawn across it. A point with no plottable neighbour is
//!   drawn as a dot, so an isolated sample stays visible.
//! - A series with no plottable point at all is an error ([`PlotError::NoPlottableData`]), as
//!   is a panel without series and a figure without panels: a trace silently missing from a
//!   test report is worse than a report that fails to render. Leave such series out on purpose.
//! - Without an explicit range an axis spans the data: linear with a 5 % margin on each side
//!   (all-equal data get ±10 % of the value, or ±1 around 0), log rounded outwards to whole or
//!   half decades. With an explicit x range the automatic y range spans the points inside it.
//!   Lines are clipped to the plot area here, before plotters sees them: plotters moves a point
//!   outside the area onto its edge, which would draw data that is not there.
//!
//! Text is DejaVu Sans, embedded by the `dejavu` crate and registered with plotters' `ab_glyph`
//! renderer from those bytes on first use: no system font or fontconfig is looked up, so a bare
//! CI machine draws the same figures. What the font covers (`µ`, `°`, `²`, `±`, `→`, Greek) is
//! drawn as itself; text too long for its place is cut with `...`. The text size follows the
//! panel size.
//!
//! ```
//! use shaketable_controller::report::plot::{Figure, Panel, Scale, Series, Style, PALETTE};
//!
//! let psd: Vec<(f64, f64)> = (1..=200).map(|i| (i as f64 * 10.0, 0.01)).collect();
//! let figure = Figure::new("Random vibration", 1, (480, 320)).with_panel(
//!     Panel::new("x", "Frequency (Hz)", "PSD (g²/Hz)", Scale::Log10, Scale::Log10)
//!         .with_series(Series::new("control", psd, Style::solid(PALETTE[0], 2))),
//! );
//! let png = figure.to_png()?;
//! assert!(png.starts_with(b"\x89PNG"));
//! # Ok::<(), shaketable_controller::report::plot::PlotError>(())
//! ```

#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use plotters::backend::{BitMapBackend, DrawingBackend, RGBPixel};
use plotters::chart::{ChartBuilder, SeriesLabelPosition};
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::drawing::{DrawingArea, DrawingAreaErrorKind, IntoDrawingArea};
use plotters::element::{
    Circle, DashedPathElement, DynElement, IntoDynElement, MultiLineText, PathElement, Rectangle,
};
use plotters::series::{DashedLineSeries, LineSeries};
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{
    register_font, Color, FontDesc, FontFamily, FontStyle, RGBColor, ShapeStyle, TextStyle,
};
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A few distinct default colours for series: the Okabe–Ito colour-blind friendly palette
/// without its yellow, which is illegible on white. In order: blue, vermilion, bluish green,
/// reddish purple, orange, sky blue, black.
pub const PALETTE: [[u8; 3]; 7] = [
    [0, 114, 178],
    [213, 94, 0],
    [0, 158, 115],
    [204, 121, 167],
    [230, 159, 0],
    [86, 180, 233],
    [0, 0, 0],
];

/// Largest width or height of a rendered figure, in pixels.
const MAX_SIDE: u32 = 16_384;
/// Largest number of pixels in a rendered figure (32 Mpx, 96 MiB of RGB).
const MAX_PIXELS: u64 = 32 * 1024 * 1024;
/// Smallest panel size (width, height) in pixels that still holds frame, ticks and labels.
const MIN_PANEL_SIZE: (u32, u32) = (160, 120);
/// Widest line drawn, in pixels; wider [`Style::width`]s are drawn at this width.
const MAX_LINE_WIDTH: u32 = 32;

/// How an axis maps data to pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Scale {
    /// Linear: equal data steps are equal pixel steps.
    #[default]
    Linear,
    /// Base-10 logarithmic: each decade is the same length. Only positive data are plotted.
    Log10,
}

/// How a series' line is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Style {
    /// RGB colour.
    color: [u8; 3],
    /// Line width in pixels; 0 is drawn as 1, more than [`MAX_LINE_WIDTH`] as that.
    width: u32,
    /// Dash pattern `(on, off)` in pixels along the line, `None` for a solid line. The pattern
    /// runs on across the segments of a line and starts anew after a gap in the data; an `on`
    /// of 0 is drawn as 1 px dashes, an `off` of 0 is solid.
    dash: Option<(u32, u32)>,
}

impl Style {
    /// A solid line.
    pub const fn solid(color: [u8; 3], width: u32) -> Self {
        Self {
            color,
            width,
            dash: None,
        }
    }

    /// A dashed line: `on` pixels drawn, `off` pixels skipped.
    pub(crate) const fn dashed(color: [u8; 3], width: u32, on: u32, off: u32) -> Self {
        Self {
            color,
            width,
            dash: Some((on, off)),
        }
    }
}

impl Default for Style {
    /// A solid 2 px line in the first [`PALETTE`] colour.
    fn default() -> Self {
        Self::solid(PALETTE[0], 2)
    }
}

/// One line of data in a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text; an empty label leaves the series out of the legend. Entries with the same
    /// label and style (the upper and lower line of a tolerance band) are listed once.
    label: String,
    /// `(x, y)` data points, joined in order. Unplottable points break the line (module docs).
    points: Vec<(f64, f64)>,
    /// How the line is drawn.
    style: Style,
}

impl Series {
    /// A series from its label, points and style.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, style: Style) -> Self {
        Self {
            label: label.into(),
            points,
            style,
        }
    }
}

/// One plot: axes, their labels and the series drawn in it.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Title above the plot area.
    title: String,
    /// Label under the x axis.
    x_label: String,
    /// Label left of the y axis, reading upwards.
    y_label: String,
    /// Scale of the x axis.
    x_scale: Scale,
    /// Scale of the y axis.
    y_scale: Scale,
    /// Explicit x range `(min, max)`, `None` to fit the data. Must be finite with min < max,
    /// and min > 0 on a log axis.
    x_range: Option<(f64, f64)>,
    /// Explicit y range `(min, max)`, `None` to fit the data; same rules as `x_range`.
    y_range: Option<(f64, f64)>,
    /// The series, drawn in order (later ones on top).
    series: Vec<Series>,
}

impl Panel {
    /// A panel with automatic ranges and no series yet.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
        x_scale: Scale,
        y_scale: Scale,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_scale,
            y_scale,
            x_range: None,
            y_range: None,
            series: Vec::new(),
        }
    }

    /// The panel with `series` added on top.
    #[must_use]
    pub fn with_series(mut self, series: Series) -> Self {
        self.series.push(series);
        self
    }

    /// The panel with an explicit x range.
    #[must_use]
    #[cfg(test)]
    fn with_x_range(mut self, min: f64, max: f64) -> Self {
        self.x_range = Some((min, max));
        self
    }

    /// The panel with an explicit y range.
    #[must_use]
    pub(crate) fn with_y_range(mut self, min: f64, max: f64) -> Self {
        self.y_range = Some((min, max));
        self
    }
}

/// A figure: panels in a grid under a title, rendered to an RGB raster or a PNG.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Title across the top; empty for none.
    title: String,
    /// Panels per row (at least 1); rows are added as needed, the last one may be partial.
    pub(crate) columns: usize,
    /// Size of each panel's cell `(width, height)` in pixels, at least [`MIN_PANEL_SIZE`]. The
    /// text size follows from it: 11 px up to 420×280 px panels, growing with them to 32 px.
    panel_size: (u32, u32),
    /// The panels, row by row.
    pub(crate) panels: Vec<Panel>,
}

/// An RGB raster, 8 bits a channel, rows top to bottom: the buffer plotters drew into.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Image {
    /// Width in pixels.
    width: u32,
    /// Height in pixels.
    height: u32,
    /// `width × height × 3` bytes, R, G, B for each pixel, row after row.
    rgb: Vec<u8>,
}

/// Why a figure could not be rendered or written.
#[derive(Debug)]
#[non_exhaustive]
pub enum PlotError {
    /// The figure has no panels.
    EmptyFigure {
        /// The figure's title.
        title: String,
    },
    /// A panel has no series.
    EmptyPanel {
        /// Index of the panel in [`Figure::panels`].
        panel: usize,
        /// The panel's title.
        title: String,
    },
    /// A series has no plottable point: each is NaN, infinite or, on a log axis, not positive
    /// (in x or y). Empty series included.
    NoPlottableData {
        /// Index of the panel in [`Figure::panels`].
        panel: usize,
        /// The panel's title.
        panel_title: String,
        /// The series' label.
        series: String,
    },
    /// An explicit axis range is unusable.
    InvalidRange {
        /// Index of the panel in [`Figure::panels`].
        panel: usize,
        /// The panel's title.
        title: String,
        /// `"x"` or `"y"`.
        axis: &'static str,
        /// The range as given.
        range: (f64, f64),
        /// What is wrong with it.
        reason: &'static str,
    },
    /// `columns` is 0 or the panel size is below [`MIN_PANEL_SIZE`].
    InvalidLayout {
        /// What is wrong.
        reason: String,
    },
    /// The figure would exceed [`MAX_SIDE`] or [`MAX_PIXELS`].
    TooLarge {
        /// Width the figure would have, in pixels.
        width: u64,
        /// Height the figure would have, in pixels.
        height: u64,
    },
    /// plotters failed to draw: a font that did not load or a backend error.
    Draw {
        /// plotters' message.
        message: String,
    },
    /// The PNG encoder failed.
    Encode {
        /// The encoder's message.
        message: String,
    },
    /// Writing the PNG file failed.
    Io {
        /// The file written.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

impl fmt::Display for PlotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::EmptyFigure { title } => {
                write!(f, "figure \"{title}\" has no panels: nothing to plot")
            }
            Self::EmptyPanel { panel, title } => {
                write!(
                    f,
                    "panels[{panel}] (\"{title}\") has no series: nothing to plot"
                )
            }
            Self::NoPlottableData {
                panel,
                panel_title,
                series,
            } => write!(
                f,
                "series \"{series}\" in panels[{panel}] (\"{panel_title}\") has no plottable \
                 point: every point is NaN or infinite, or not positive on a log axis"
            ),
            Self::InvalidRange {
                panel,
                title,
                axis,
                range,
                reason,
            } => write!(
                f,
                "panels[{panel}] (\"{title}\"): {axis} range ({}, {}) is invalid: {reason}",
                range.0, range.1
            ),
            Self::InvalidLayout { reason } => write!(f, "invalid figure layout: {reason}"),
            Self::TooLarge { width, height } => write!(
                f,
                "figure would be {width}×{height} px, above the limit of {MAX_SIDE} px a side \
                 and {MAX_PIXELS} px in all"
            ),
            Self::Draw { message } => write!(f, "drawing the figure failed: {message}"),
            Self::Encode { message } => write!(f, "PNG encoding failed: {message}"),
            Self::Io { path, source } => {
                write!(f, "cannot write plot {}: {source}", path.display())
            }
        }
    }
}

impl std::error::Error for PlotError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for PlotError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        Self::Draw {
            message: e.to_string(),
        }
    }
}

impl Figure {
    /// A figure without panels yet.
    pub fn new(title: impl Into<String>, columns: usize, panel_size: (u32, u32)) -> Self {
        Self {
            title: title.into(),
            columns,
            panel_size,
            panels: Vec::new(),
        }
    }

    /// The figure with `panel` appended.
    #[must_use]
    pub fn with_panel(mut self, panel: Panel) -> Self {
        self.panels.push(panel);
        self
    }

    /// The size `(width, height)` in pixels the figure renders at, or why it cannot.
    #[cfg(test)]
    fn size(&self) -> Result<(u32, u32), PlotError> {
        self.grid().map(|g| (g.width, g.height))
    }

    /// Renders the figure to an RGB raster.
    fn render(&self) -> Result<Image, PlotError> {
        self.render_with_geometry().map(|(image, _)| image)
    }

    /// Renders the figure and encodes it as a PNG (RGB, 8 bits a channel).
    pub fn to_png(&self) -> Result<Vec<u8>, PlotError> {
        self.render()?.to_png()
    }

    /// Renders the figure and writes it as a PNG file at `path`; an I/O error names the path.
    pub(crate) fn write_png(&self, path: &Path) -> Result<(), PlotError> {
        let png = self.to_png()?;
        std::fs::write(path, png).map_err(|source| PlotError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    fn grid(&self) -> Result<Grid, PlotError> {
        if self.panels.is_empty() {
            return Err(PlotError::EmptyFigure {
                title: self.title.clone(),
            });
        }
        if self.columns == 0 {
            return Err(PlotError::InvalidLayout {
                reason: "columns must be at least 1".into(),
            });
        }
        let (pw, ph) = self.panel_size;
        if pw < MIN_PANEL_SIZE.0 || ph < MIN_PANEL_SIZE.1 {
            return Err(PlotError::InvalidLayout {
                reason: format!(
                    "panel size {pw}×{ph} px is below the minimum {}×{} px",
                    MIN_PANEL_SIZE.0, MIN_PANEL_SIZE.1
                ),
            });
        }
        let cols = self.columns.min(self.panels.len());
        let rows = self.panels.len().div_ceil(cols);
        let title_h = if self.title.trim().is_empty() {
            0
        } else {
            Metrics::new(self.panel_size).title_band()
        };
        let width = (cols as u64).saturating_mul(u64::from(pw));
        let height = (rows as u64)
            .saturating_mul(u64::from(ph))
            .saturating_add(title_h as u64);
        // Checked before the buffer is allocated: the limits keep every pixel coordinate, and
        // plotters' u32 arithmetic on them, far from overflowing.
        if width > u64::from(MAX_SIDE)
            || height > u64::from(MAX_SIDE)
            || width.saturating_mul(height) > MAX_PIXELS
        {
            return Err(PlotError::TooLarge { width, height });
        }
        Ok(Grid {
            cols,
            title_h,
            width: width as u32,
            height: height as u32,
        })
    }

    fn render_with_geometry(&self) -> Result<(Image, Vec<PanelGeometry>), PlotError> {
        let grid = self.grid()?;
        let prepared = self
            .panels
            .iter()
            .enumerate()
            .map(|(i, p)| prepare(i, p))
            .collect::<Result<Vec<_>, _>>()?;
        register_fonts()?;
        let m = Metrics::new(self.panel_size);
        // White to begin with: the background needs no drawing.
        let mut rgb = vec![255u8; grid.width as usize * grid.height as usize * 3];
        let geometry = {
            let backend = BitMapBackend::<RGBPixel>::with_buffer_and_format(
                &mut rgb,
                (grid.width, grid.height),
            )
            .map_err(|e| PlotError::Draw {
                message: e.to_string(),
            })?;
            let root = backend.into_drawing_area();
            if grid.title_h > 0 {
                // Larger than the panels' text, unless it only fits at their size.
                let max = grid.width as i32 - 4 * m.pad;
                let font = [m.title, m.text]
                    .map(|size| font(size, FontStyle::Bold))
                    .into_iter()
                    .find(|f| text_width(f, self.title.trim()) <= max)
                    .unwrap_or_else(|| font(m.text, FontStyle::Bold));
                let text = fit_text(&font, &self.title, max);
                let y = m.pad + top_inset(font.get_size());
                let style = text_style(font, TITLE, HPos::Center, VPos::Top);
                root.draw_text(&text, &style, (grid.width as i32 / 2, y))?;
            }
            let (pw, ph) = (self.panel_size.0 as i32, self.panel_size.1 as i32);
            let mut geometry = Vec::with_capacity(prepared.len());
            for (i, (panel, prep)) in self.panels.iter().zip(&prepared).enumerate() {
                let (row, col) = ((i / grid.cols) as i32, (i % grid.cols) as i32);
                let origin = (col * pw, grid.title_h + row * ph);
                let cell = root.clone().shrink(origin, self.panel_size);
                geometry.push(draw_panel(&cell, origin, &m, panel, prep)?);
            }
            root.present()?;
            geometry
        };
        let image = Image {
            width: grid.width,
            height: grid.height,
            rgb,
        };
        Ok((image, geometry))
    }
}

impl Image {
    /// The colour at `(x, y)`, `None` outside the image.
    #[cfg(test)]
    fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        match self.rgb.get(i..i + 3) {
            Some(&[r, g, b]) => Some([r, g, b]),
            _ => None,
        }
    }

    /// Encodes the raster as a PNG (RGB, 8 bits a channel).
    fn to_png(&self) -> Result<Vec<u8>, PlotError> {
        let expected = self.width as usize * self.height as usize * 3;
        if self.width == 0 || self.height == 0 || self.rgb.len() != expected {
            return Err(PlotError::Encode {
                message: format!(
                    "a {}×{} image needs {expected} RGB bytes (and no side 0), has {}",
                    self.width,
                    self.height,
                    self.rgb.len()
                ),
            });
        }
        let encode = |e: png::EncodingError| PlotError::Encode {
            message: e.to_string(),
        };
        let mut out = Vec::new();
        let mut encoder = png::Encoder::new(&mut out, self.width, self.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Balanced);
        let mut writer = encoder.write_header().map_err(encode)?;
        writer.write_image_data(&self.rgb).map_err(encode)?;
        writer.finish().map_err(encode)?;
        Ok(out)
    }
}

const TITLE: [u8; 3] = [0, 0, 0];
const TEXT: [u8; 3] = [30, 30, 30];
const FRAME: [u8; 3] = [60, 60, 60];
const GRID_MAJOR: [u8; 3] = [218, 218, 218];
const GRID_MINOR: [u8; 3] = [238, 238, 238];
const LEGEND_BORDER: [u8; 3] = [150, 150, 150];
const WHITE: [u8; 3] = [255, 255, 255];

struct Grid {
    cols: usize,
    title_h: i32,
    width: u32,
    height: u32,
}

/// Half-open pixel rectangle `[x0, x1) × [y0, y1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Rect {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

impl Rect {
    #[cfg(test)]
    fn contains(&self, x: i32, y: i32) -> bool {
        x >= self.x0 && x < self.x1 && y >= self.y0 && y < self.y1
    }

    fn w(&self) -> i32 {
        (self.x1 - self.x0).max(0)
    }

    fn h(&self) -> i32 {
        (self.y1 - self.y0).max(0)
    }
}

/// Sizes in pixels that follow from the panel size, so that text keeps its proportion to the
/// plot whatever size a report asks for.
#[derive(Debug, Clone, Copy)]
struct Metrics {
    /// Text size: plotters' font size, the height from the font's ascent to its descent.
    text: f64,
    /// Size of the figure title.
    title: f64,
    /// Space around text and between the parts of a panel.
    pad: i32,
    /// Length of a tick mark; plotters puts tick labels twice that far from the axis.
    tick: i32,
    /// Height of a line of text.
    line: i32,
}

impl Metrics {
    fn new((w, h): (u32, u32)) -> Self {
        let text = (f64::from(w) / 38.0)
            .min(f64::from(h) / 25.0)
            .clamp(11.0, 32.0)
            .round();
        Self {
            text,
            title: (text * 1.25).round(),
            pad: (text / 3.0).round() as i32,
            tick: (text / 3.5).round().max(3.0) as i32,
            line: text.ceil() as i32,
        }
    }

    /// Height of the band the figure title takes above the panels.
    fn title_band(&self) -> i32 {
        self.title.ceil() as i32 + 2 * self.pad
    }
}

// ---------------------------------------------------------------------------------------------
// Text

/// plotters' name for the family: its default, so that any plotters default (legend, mesh)
/// finds DejaVu too.
const FAMILY: FontFamily<'static> = FontFamily::SansSerif;

/// Registers DejaVu Sans, regular and bold, with plotters once per process.
fn register_fonts() -> Result<(), PlotError> {
    static LOADED: OnceLock<bool> = OnceLock::new();
    let loaded = *LOADED.get_or_init(|| {
        [
            (FontStyle::Normal, dejavu::sans::regular()),
            (FontStyle::Bold, dejavu::sans::bold()),
        ]
        .into_iter()
        .all(|(style, bytes)| register_font(FAMILY.as_str(), style, bytes).is_ok())
    });
    if loaded {
        Ok(())
    } else {
        Err(PlotError::Draw {
            message: "the embedded DejaVu Sans font did not load".into(),
        })
    }
}

fn font(size: f64, style: FontStyle) -> FontDesc<'static> {
    FontDesc::new(FAMILY, size, style)
}

fn rgb([r, g, b]: [u8; 3]) -> RGBColor {
    RGBColor(r, g, b)
}

fn text_style(font: FontDesc<'static>, color: [u8; 3], h: HPos, v: VPos) -> TextStyle<'static> {
    TextStyle {
        font,
        color: rgb(color).to_backend_color(),
        pos: Pos::new(h, v),
    }
}

fn stroke(color: [u8; 3], width: u32) -> ShapeStyle {
    ShapeStyle {
        color: rgb(color).to_rgba(),
        filled: false,
        stroke_width: width,
    }
}

/// How far below a top anchor to put text: plotters' `ab_glyph` renderer puts the baseline half
/// the font size below the anchor, so capitals start above it by about 0.13 of the size.
fn top_inset(size: f64) -> i32 {
    (size * 0.15).round() as i32
}

/// Width in pixels of `text` in `font` (0 if the font cannot lay it out).
fn text_width(font: &FontDesc<'_>, text: &str) -> i32 {
    font.box_size(text)
        .map_or(0, |(w, _)| i32::try_from(w).unwrap_or(i32::MAX))
}

/// `text`, shortened with "..." to fit `max` pixels in `font`; empty if not even that fits.
fn fit_text(font: &FontDesc<'_>, text: &str, max: i32) -> String {
    let text = text.trim();
    if text_width(font, text) <= max {
        return text.to_string();
    }
    let cut = |end: usize| format!("{}...", text.get(..end).unwrap_or("").trim_end());
    // Cut points at character boundaries; a glyph is at least a pixel wide, so no more than
    // `max` characters fit and a very long text costs no more than a short one.
    let ends: Vec<usize> = text
        .char_indices()
        .map(|(i, _)| i)
        .take(usize::try_from(max).unwrap_or(0) + 1)
        .collect();
    // The longest prefix that fits, by bisection: width grows with the prefix.
    let (mut lo, mut hi) = (0usize, ends.len());
    while lo < hi {
        let mid = (lo + hi).div_ceil(2);
        let end = ends.get(mid).copied().unwrap_or(text.len());
        if text_width(font, &cut(end)) <= max {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    let best = cut(ends.get(lo).copied().unwrap_or(0));
    if text_width(font, &best) <= max {
        best
    } else {
        String::new()
    }
}

// ---------------------------------------------------------------------------------------------
// Axes and ticks

/// An axis range in transformed coordinates `t` (the value, or its log10).
#[derive(Debug, Clone, Copy, PartialEq)]
struct AxisMap {
    scale: Scale,
    t0: f64,
    t1: f64,
}

impl AxisMap {
    /// The transformed coordinate of a data value, `None` where it cannot be plotted.
    fn t(scale: Scale, v: f64) -> Option<f64> {
        match scale {
            Scale::Linear => v.is_finite().then_some(v),
            Scale::Log10 => (v.is_finite() && v > 0.0).then(|| v.log10()),
        }
    }

    /// 0 at the start of the axis, 1 at its end; `None` if not representable.
    fn unit(&self, t: f64) -> Option<f64> {
        let u = (t - self.t0) / (self.t1 - self.t0);
        u.is_finite().then_some(u)
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Tick {
    t: f64,
    major: bool,
    label: Option<String>,
}

/// A step of 1, 2 or 5 × 10^e giving about `target` intervals over `span`, with `e`.
fn nice_step(span: f64, target: i64) -> Option<(f64, i32)> {
    let raw = span / target.max(1) as f64;
    if !(raw.is_finite() && raw > 0.0) {
        return None;
    }
    let mut e = raw.log10().floor();
    let mag = 10f64.powf(e);
    if !(mag.is_finite() && mag > 0.0) {
        return None;
    }
    let norm = raw / mag;
    let m = if norm < 1.5 {
        1.0
    } else if norm < 3.0 {
        2.0
    } else if norm < 7.0 {
        5.0
    } else {
        e += 1.0;
        1.0
    };
    let step = m * 10f64.powf(e);
    (step.is_finite() && step > 0.0).then_some((step, e as i32))
}

fn linear_ticks(t0: f64, t1: f64, target: i64) -> Vec<Tick> {
    let Some((step, e)) = nice_step(t1 - t0, target) else {
        return Vec::new();
    };
    let k0 = (t0 / step - 1e-9).ceil();
    let k1 = (t1 / step + 1e-9).floor();
    if !(k0.is_finite() && k1.is_finite()) || k1 < k0 || k1 - k0 > 1000.0 || k0.abs() > 1e15 {
        return Vec::new();
    }
    let values: Vec<f64> = ((k0 as i64)..=(k1 as i64))
        .map(|k| if k == 0 { 0.0 } else { k as f64 * step })
        .collect();
    let labels = linear_labels(&values, step, e, t0.abs().max(t1.abs()));
    values
        .into_iter()
        .zip(labels)
        .map(|(t, label)| Tick {
            t,
            major: true,
            label: Some(label),
        })
        .collect()
}

/// Labels for tick values `step` = m × 10^`e` apart on an axis reaching `maxabs`: fixed
/// decimals from 0.001 to 10^6, else scientific with as few digits as the values need.
fn linear_labels(values: &[f64], step: f64, e: i32, maxabs: f64) -> Vec<String> {
    if (1e-3..1e6).contains(&maxabs) && e >= -6 {
        let decimals = (-e).max(0) as usize;
        return values.iter().map(|v| format!("{v:.decimals$}")).collect();
    }
    let sci = |digits: usize| -> Vec<String> {
        values
            .iter()
            .map(|&v| {
                if v == 0.0 {
                    "0".into()
                } else {
                    format!("{v:.digits$e}")
                }
            })
            .collect()
    };
    (0..8)
        .map(sci)
        .find(|labels| {
            labels
                .iter()
                .zip(values)
                .all(|(l, &v)| l.parse::<f64>().is_ok_and(|p| (p - v).abs() <= step * 1e-3))
        })
        .unwrap_or_else(|| sci(8))
}

fn format_log(m: u32, d: i64, plain: bool) -> String {
    if plain {
        let v = f64::from(m) * 10f64.powf(d as f64);
        let decimals = (-d).max(0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{m}e{d}")
    }
}

/// Decade ticks, with minor ticks 2…9 where a decade is long enough, on an axis `len` pixels
/// long. `need(a, b)` is the distance in pixels that adjacent labels `a` and `b` need between
/// their centres: decades are labelled every 1, 2, 3, 5, 10, … as they fit, and with fewer than
/// three decade labels the minor ticks get labels too (all, 2-3-5 or 2-5, whichever fits).
fn log_ticks(t0: f64, t1: f64, len: f64, need: &dyn Fn(&str, &str) -> f64) -> Vec<Tick> {
    let span = t1 - t0;
    if !(span > 0.0 && span.is_finite() && t0.is_finite() && len > 0.0) {
        return Vec::new();
    }
    let ppd = len / span;
    let d0 = (t0 - 1e-9).ceil() as i64;
    let d1 = (t1 + 1e-9).floor() as i64;
    let plain = t0.floor() >= -4.0 && d1 <= 4;
    // Whether labels at (t, text), sorted by t, keep their distances.
    let fits = |labels: &[(f64, String)]| {
        labels
            .windows(2)
            .all(|w| matches!(w, [a, b] if (b.0 - a.0) * ppd >= need(&a.1, &b.1)))
    };
    let decade_labels = |stride: i64| -> Vec<(f64, String)> {
        (d0..=d1)
            .filter(|d| d.rem_euclid(stride) == 0)
            .map(|d| (d as f64, format_log(1, d, plain)))
            .collect()
    };
    let stride = [1i64, 2, 3, 5, 10, 20, 25, 50, 100, 200, 500, 1000]
        .into_iter()
        .find(|&k| k > 700 || fits(&decade_labels(k)))
        .unwrap_or(1000);
    let mut ticks = Vec::new();
    for d in d0..=d1 {
        let labelled = d.rem_euclid(stride) == 0;
        if labelled || ppd >= 3.0 {
            ticks.push(Tick {
                t: d as f64,
                major: labelled,
                label: labelled.then(|| format_log(1, d, plain)),
            });
        }
    }
    if stride == 1 && ppd >= 20.0 {
        let minors: Vec<(f64, u32, i64)> = ((d0 - 1)..=d1)
            .flat_map(|d| (2..=9u32).map(move |m| (d as f64 + f64::from(m).log10(), m, d)))
            .filter(|&(t, _, _)| t >= t0 - 1e-9 && t <= t1 + 1e-9)
            .collect();
        let sets: [&[u32]; 3] = [&[2, 3, 4, 5, 6, 7, 8, 9], &[2, 3, 5], &[2, 5]];
        let chosen: &[u32] = if ticks.len() < 3 {
            sets.into_iter()
                .find(|set| {
                    let mut labels = decade_labels(1);
                    labels.extend(
                        minors
                            .iter()
                            .filter(|(_, m, _)| set.contains(m))
                            .map(|&(t, m, d)| (t, format_log(m, d, plain))),
                    );
                    labels.sort_by(|a, b| a.0.total_cmp(&b.0));
                    fits(&labels)
                })
                .unwrap_or(&[])
        } else {
            &[]
        };
        ticks.extend(minors.into_iter().map(|(t, m, d)| Tick {
            t,
            major: false,
            label: chosen.contains(&m).then(|| format_log(m, d, plain)),
        }));
    }
    ticks.sort_by(|a, b| a.t.total_cmp(&b.t));
    ticks
}

/// Parses the explicit range of an axis.
fn explicit_range(
    panel: usize,
    p: &Panel,
    axis: &'static str,
    scale: Scale,
    range: (f64, f64),
) -> Result<AxisMap, PlotError> {
    let bad = |reason| PlotError::InvalidRange {
        panel,
        title: p.title.clone(),
        axis,
        range,
        reason,
    };
    let (lo, hi) = range;
    if !(lo.is_finite() && hi.is_finite()) {
        return Err(bad("both ends must be finite"));
    }
    if lo >= hi {
        return Err(bad("the minimum must be below the maximum"));
    }
    if scale == Scale::Log10 && lo <= 0.0 {
        return Err(bad("a log axis needs a positive minimum"));
    }
    let (t0, t1) = match scale {
        Scale::Linear => (lo, hi),
        Scale::Log10 => (lo.log10(), hi.log10()),
    };
    if !((t1 - t0).is_finite() && t1 > t0) {
        return Err(bad("its span is too large or too small to draw"));
    }
    Ok(AxisMap { scale, t0, t1 })
}

/// The automatic range of an axis over transformed data coordinates (at least one).
fn auto_range(scale: Scale, data: impl Iterator<Item = f64>) -> AxisMap {
    let (lo, hi) = data.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
        (lo.min(t), hi.max(t))
    });
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (0.0, 0.0) };
    let (t0, t1) = match scale {
        Scale::Linear => {
            // Keep the span finite for data reaching ±f64::MAX.
            let (lo, hi) = (lo.max(-f64::MAX / 4.0), hi.min(f64::MAX / 4.0));
            let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, hi) };
            let mid = lo / 2.0 + hi / 2.0;
            let span = hi - lo;
            let size = lo.abs().max(hi.abs());
            if span > size * 1e-12 && span > 1e-300 {
                (lo - span * 0.05, hi + span * 0.05)
            } else {
                let half = if mid.abs() > 1e-290 {
                    mid.abs() * 0.1
                } else {
                    1.0
                };
                (mid - half, mid + half)
            }
        }
        Scale::Log10 => {
            let a = (lo * 2.0 + 1e-9).floor() / 2.0;
            let b = (hi * 2.0 - 1e-9).ceil() / 2.0;
            if b - a < 0.25 {
                (a - 0.5, b + 0.5)
            } else {
                (a, b)
            }
        }
    };
    AxisMap { scale, t0, t1 }
}

/// A panel's data in transformed coordinates and its axis ranges.
struct Prepared {
    x: AxisMap,
    y: AxisMap,
    series: Vec<Vec<Option<(f64, f64)>>>,
}

fn prepare(index: usize, p: &Panel) -> Result<Prepared, PlotError> {
    if p.series.is_empty() {
        return Err(PlotError::EmptyPanel {
            panel: index,
            title: p.title.clone(),
        });
    }
    let mut series = Vec::with_capacity(p.series.len());
    for s in &p.series {
        let pts: Vec<Option<(f64, f64)>> = s
            .points
            .iter()
            .map(|&(x, y)| Some((AxisMap::t(p.x_scale, x)?, AxisMap::t(p.y_scale, y)?)))
            .collect();
        if pts.iter().all(Option::is_none) {
            return Err(PlotError::NoPlottableData {
                panel: index,
                panel_title: p.title.clone(),
                series: s.label.clone(),
            });
        }
        series.push(pts);
    }
    let all = || series.iter().flatten().flatten();
    let x = match p.x_range {
        Some(r) => explicit_range(index, p, "x", p.x_scale, r)?,
        None => auto_range(p.x_scale, all().map(|q| q.0)),
    };
    let y = match p.y_range {
        Some(r) => explicit_range(index, p, "y", p.y_scale, r)?,
        None => {
            let inside = |q: &&(f64, f64)| q.0 >= x.t0 && q.0 <= x.t1;
            if p.x_range.is_some() && all().any(|q| inside(&q)) {
                auto_range(p.y_scale, all().filter(inside).map(|q| q.1))
            } else {
                auto_range(p.y_scale, all().map(|q| q.1))
            }
        }
    };
    Ok(Prepared { x, y, series })
}

/// x ticks whose labels do not overlap, on an axis `len` pixels long.
fn x_ticks(axis: AxisMap, len: i32, font: &FontDesc<'_>) -> Vec<Tick> {
    // About the advance of a digit: the gap kept between neighbouring labels is two of them.
    let digit = font.get_size() * 0.55;
    let width = |l: &str| f64::from(text_width(font, l));
    match axis.scale {
        Scale::Linear => {
            let mut target = ((f64::from(len) / (digit * 12.0)) as i64).clamp(2, 10);
            loop {
                let ticks = linear_ticks(axis.t0, axis.t1, target);
                let widest = ticks
                    .iter()
                    .filter_map(|t| t.label.as_deref())
                    .map(width)
                    .fold(0.0, f64::max);
                let step_px = match (ticks.first(), ticks.get(1)) {
                    (Some(a), Some(b)) => (b.t - a.t) / (axis.t1 - axis.t0) * f64::from(len),
                    _ => f64::INFINITY,
                };
                if target <= 1 || step_px >= widest + 2.0 * digit {
                    return ticks;
                }
                target -= 1;
            }
        }
        Scale::Log10 => log_ticks(axis.t0, axis.t1, f64::from(len), &|a, b| {
            (width(a) + width(b)) / 2.0 + 2.0 * digit
        }),
    }
}

/// One axis as plotters sees it. Its values are transformed coordinates (the datum, or its
/// log10 on a log axis), so that every panel is one `Cartesian2d<Axis, Axis>` whatever its
/// scales, and its key points and labels are this file's ticks: the labelled ones are
/// plotters' bold points (label, tick mark, darker grid line), the others light grid lines.
#[derive(Debug, Clone)]
struct Axis {
    map: AxisMap,
    ticks: Vec<Tick>,
}

impl Ranged for Axis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, t: &f64, limit: (i32, i32)) -> i32 {
        // Data arrive clipped to the range; the clamp only keeps the cast in range for
        // anything else plotters may map.
        let u = self.map.unit(*t).unwrap_or(0.0).clamp(-1.0, 2.0);
        (f64::from(limit.0) + u * f64::from(limit.1 - limit.0)).round() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        let light = hint.weight().allow_light_points();
        self.ticks
            .iter()
            .filter(|t| light || t.label.is_some())
            .map(|t| t.t)
            .collect()
    }

    fn range(&self) -> Range<f64> {
        self.map.t0..self.map.t1
    }
}

impl ValueFormatter<f64> for Axis {
    fn format(value: &f64) -> String {
        value.to_string()
    }

    fn format_ext(&self, value: &f64) -> String {
        self.ticks
            .iter()
            .find(|t| t.t == *value)
            .and_then(|t| t.label.clone())
            .unwrap_or_default()
    }
}

// ---------------------------------------------------------------------------------------------
// Panel drawing

type Area<'a> = DrawingArea<BitMapBackend<'a, RGBPixel>, Shift>;

/// Where a panel was drawn: its plot area (inside the frame) and its axes.
#[derive(Debug, Clone, Copy)]
struct PanelGeometry {
    plot: Rect,
    x: AxisMap,
    y: AxisMap,
}

impl PanelGeometry {
    /// Pixel column of the unit coordinate `u` (not clamped), as plotters maps it.
    fn px(&self, u: f64) -> f64 {
        f64::from(self.plot.x0) + u * f64::from((self.plot.w() - 1).max(0))
    }

    /// Pixel row of the unit coordinate `u` (not clamped; 0 at the bottom).
    fn py(&self, u: f64) -> f64 {
        f64::from(self.plot.y1 - 1) - u * f64::from((self.plot.h() - 1).max(0))
    }

    /// The pixel of a point in transformed coordinates, relative to the plot area.
    fn pixel(&self, (x, y): (f64, f64)) -> (i32, i32) {
        let u = self.x.unit(x).unwrap_or(0.0).clamp(-1.0, 2.0);
        let v = self.y.unit(y).unwrap_or(0.0).clamp(-1.0, 2.0);
        (
            (self.px(u).round() as i32) - self.plot.x0,
            (self.py(v).round() as i32) - self.plot.y0,
        )
    }
}

/// Draws one panel into `cell`, whose top-left corner is `origin` in the figure.
fn draw_panel(
    cell: &Area<'_>,
    origin: (i32, i32),
    m: &Metrics,
    p: &Panel,
    prep: &Prepared,
) -> Result<PanelGeometry, PlotError> {
    let (cw, ch) = cell.dim_in_pixel();
    let (cw, ch) = (cw as i32, ch as i32);
    let normal = font(m.text, FontStyle::Normal);
    let (pad, tick, line) = (m.pad, m.tick, m.line);
    let (title, x_label, y_label) = (p.title.trim(), p.x_label.trim(), p.y_label.trim());

    // The layout is worked out here rather than left to plotters, because the ticks need the
    // plot area's size and the left margin needs the y tick labels' width.
    let top = pad + if title.is_empty() { 0 } else { line + pad };
    let x_area = 2 * tick + line + if x_label.is_empty() { 0 } else { pad + line };
    let bottom = pad / 2 + 1;
    let plot_h = (ch - top - x_area - bottom).max(8);
    let y_ticks = match prep.y.scale {
        Scale::Linear => linear_ticks(
            prep.y.t0,
            prep.y.t1,
            i64::from(plot_h / (line * 4)).clamp(2, 10),
        ),
        Scale::Log10 => log_ticks(prep.y.t0, prep.y.t1, f64::from(plot_h), &|_, _| {
            f64::from(line * 2)
        }),
    };
    let y_labels_w = y_ticks
        .iter()
        .filter_map(|t| t.label.as_deref())
        .map(|l| text_width(&normal, l))
        .max()
        .unwrap_or(0);
    let y_desc_w = if y_label.is_empty() { 0 } else { line + pad };
    let y_area = (y_desc_w + y_labels_w + 2 * tick + pad / 2).min(cw * 45 / 100);
    // Room for half of the last x tick label.
    let right = 2 * pad + line;
    let plot_w = (cw - pad - y_area - right).max(8);
    let x_ticks = x_ticks(prep.x, plot_w, &normal);

    let mut chart = ChartBuilder::on(cell)
        .margin_top(top)
        .margin_bottom(bottom)
        .margin_left(pad)
        .margin_right(right)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area)
        .build_cartesian_2d(
            Axis {
                map: prep.x,
                ticks: x_ticks,
            },
            Axis {
                map: prep.y,
                ticks: y_ticks,
            },
        )?;
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    let geo = PanelGeometry {
        plot: Rect {
            x0: xr.start,
            y0: yr.start,
            x1: xr.end,
            y1: yr.end,
        },
        x: prep.x,
        y: prep.y,
    };

    let label_style = text_style(normal.clone(), TEXT, HPos::Center, VPos::Top);
    let mut mesh = chart.configure_mesh();
    mesh.label_style(label_style.clone())
        .axis_desc_style(label_style.clone())
        .bold_line_style(stroke(GRID_MAJOR, 1))
        .light_line_style(stroke(GRID_MINOR, 1))
        .axis_style(stroke(FRAME, 1))
        .set_all_tick_mark_size(tick)
        // plotters centres a y tick label's layout box on the tick, which sits higher than
        // its digits (see `top_inset`).
        .y_label_offset((m.text * 0.2).round() as i32);
    if !x_label.is_empty() {
        mesh.x_desc(fit_text(&normal, x_label, plot_w + y_area));
    }
    if !y_label.is_empty() {
        mesh.y_desc(fit_text(&normal, y_label, plot_h));
    }
    mesh.draw()?;

    // Series, with a mask of the pixels they cover for placing the legend.
    let mut mask = Mask::new(geo.plot.w(), geo.plot.h());
    for (series, pts) in p.series.iter().zip(&prep.series) {
        let width = series.style.width.clamp(1, MAX_LINE_WIDTH);
        let style = stroke(series.style.color, width);
        for run in visible_runs(pts, &prep.x, &prep.y) {
            let pixels: Vec<(i32, i32)> = run.iter().map(|&q| geo.pixel(q)).collect();
            mask.polyline(&pixels);
            match (run.as_slice(), series.style.dash) {
                ([q], _) => {
                    let radius = (width + 2).max(4) / 2;
                    chart.draw_series(std::iter::once(Circle::new(*q, radius, style.filled())))?;
                }
                (_, Some((on, off))) if off > 0 => {
                    // The pattern runs on across the segments; a wide dash round a corner gets
                    // plotters' mitre (the reports' dashed lines are 1 px).
                    chart.draw_series(DashedLineSeries::new(run, on.max(1), off, style))?;
                }
                _ if width == 1 => {
                    chart.draw_series(LineSeries::new(run, style))?;
                }
                _ => {
                    // A wider line segment by segment: plotters fills a wide path as one
                    // polygon, even-odd, which leaves holes where noisy data fold back on
                    // themselves, and mitres its corners up to twice the width beyond them.
                    let segments = run.windows(2).filter_map(|pair| match pair {
                        [a, b] => Some(PathElement::new(vec![*a, *b], style)),
                        _ => None,
                    });
                    chart.draw_series(segments)?;
                }
            }
        }
    }

    // The legend: plotters draws it from series annotations, one empty series per entry so
    // that an entry stands once however many lines share it, at the place chosen here.
    let entries = legend_entries(&p.series);
    if !entries.is_empty() {
        let swatch = (m.text * 2.2).round() as i32;
        let legend_area = swatch + pad;
        let max_label = geo.plot.w() - legend_area - 4 * pad;
        let labels: Vec<String> = entries
            .iter()
            .map(|(l, _)| fit_text(&normal, l, max_label))
            .collect();
        // plotters draws the legend's lines from their top-left corners.
        let legend_style = text_style(normal.clone(), TEXT, HPos::Left, VPos::Top);
        // The box plotters will draw: its text block and a margin of `pad` all round.
        let mut block = MultiLineText::<(i32, i32), &str>::new((0, 0), legend_style.clone());
        for l in &labels {
            block.push_line(l.as_str());
        }
        let (tw, th) = block.estimate_dimension().map_err(|e| PlotError::Draw {
            message: e.to_string(),
        })?;
        let (x, y) = mask.quietest(tw + legend_area + 2 * pad, th + 2 * pad, pad);
        // plotters puts a swatch at the middle of its line's layout box, below the middle of
        // the lower-case letters (see `top_inset`).
        let lift = (m.text * 0.12).round() as i32;
        for ((_, style), label) in entries.into_iter().zip(labels) {
            chart
                .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
                .label(label)
                .legend(move |(x, y)| swatch_element(x, y - lift, swatch, style, line / 4));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::Coordinate(x, y))
            .margin(pad)
            .legend_area_size(legend_area)
            .label_font(legend_style)
            .background_style(rgb(WHITE).filled())
            .border_style(stroke(LEGEND_BORDER, 1))
            .draw()?;
    }

    // The frame over everything, and the title.
    let (x0, y0) = (geo.plot.x0 - origin.0, geo.plot.y0 - origin.1);
    let (x1, y1) = (geo.plot.x1 - origin.0, geo.plot.y1 - origin.1);
    cell.draw(&Rectangle::new(
        [(x0 - 1, y0 - 1), (x1, y1)],
        stroke(FRAME, 1),
    ))?;
    if !title.is_empty() {
        let bold = font(m.text, FontStyle::Bold);
        let text = fit_text(&bold, title, cw - 2 * pad);
        let half = text_width(&bold, &text) / 2;
        // Centred over the plot area as far as the cell allows.
        let lo = pad + half;
        let cx = ((x0 + x1) / 2).max(lo).min((cw - pad - half).max(lo));
        let style = text_style(bold, TITLE, HPos::Center, VPos::Top);
        cell.draw_text(&text, &style, (cx, pad + top_inset(m.text)))?;
    }
    Ok(geo)
}

/// The legend's entries: labelled series, one entry for each label and style (the upper and
/// lower line of a tolerance band are listed once).
fn legend_entries(series: &[Series]) -> Vec<(&str, Style)> {
    let mut entries: Vec<(&str, Style)> = Vec::new();
    for s in series {
        let label = s.label.trim();
        if !label.is_empty() && !entries.iter().any(|&(l, st)| l == label && st == s.style) {
            entries.push((label, s.style));
        }
    }
    entries
}

/// A legend entry's sample line, `len` pixels from `(x, y)`, in the series' style but no
/// wider than `max_width`, which keeps it inside its row of the legend.
fn swatch_element<DB: DrawingBackend>(
    x: i32,
    y: i32,
    len: i32,
    style: Style,
    max_width: i32,
) -> DynElement<'static, DB, (i32, i32)> {
    let max = u32::try_from(max_width).unwrap_or(1).max(1);
    let line = stroke(style.color, style.width.clamp(1, max));
    let points = vec![(x, y), (x + len, y)];
    match style.dash {
        Some((on, off)) if off > 0 => {
            DashedPathElement::new(points, on.max(1), off, line).into_dyn()
        }
        _ => PathElement::new(points, line).into_dyn(),
    }
}

/// The parts of a series inside the axis ranges, in transformed coordinates: polylines of two
/// points or more, and isolated points (one point, drawn as a dot).
fn visible_runs(pts: &[Option<(f64, f64)>], x: &AxisMap, y: &AxisMap) -> Vec<Vec<(f64, f64)>> {
    let inside = |q: (f64, f64)| q.0 >= x.t0 && q.0 <= x.t1 && q.1 >= y.t0 && q.1 <= y.t1;
    let mut runs = Vec::new();
    let mut run: Vec<(f64, f64)> = Vec::new();
    let end = |run: &mut Vec<(f64, f64)>, runs: &mut Vec<Vec<(f64, f64)>>| {
        if run.len() > 1 {
            runs.push(std::mem::take(run));
        }
        run.clear();
    };
    let mut prev: Option<(f64, f64)> = None;
    // Plottable points in a row: a single one between gaps is a dot.
    let mut streak = 0usize;
    for q in pts.iter().copied().chain(std::iter::once(None)) {
        match q {
            None => {
                if let (1, Some(a)) = (streak, prev) {
                    if inside(a) {
                        runs.push(vec![a]);
                    }
                }
                end(&mut run, &mut runs);
                prev = None;
                streak = 0;
            }
            Some(b) => {
                if let Some(a) = prev {
                    match clip_segment(a, b, (x.t0, x.t1), (y.t0, y.t1)) {
                        Some((c0, c1)) => {
                            // A segment clipped at its start begins a new line.
                            if run.last() != Some(&c0) {
                                end(&mut run, &mut runs);
                                run.push(c0);
                            }
                            run.push(c1);
                        }
                        None => end(&mut run, &mut runs),
                    }
                }
                prev = Some(b);
                streak += 1;
            }
        }
    }
    runs
}

/// Which pixels of the plot area the series cover, to put the legend where it hides least.
struct Mask {
    w: i32,
    h: i32,
    bits: Vec<bool>,
}

impl Mask {
    fn new(w: i32, h: i32) -> Self {
        let n = usize::try_from(w.max(0)).unwrap_or(0) * usize::try_from(h.max(0)).unwrap_or(0);
        Self {
            w,
            h,
            bits: vec![false; n],
        }
    }

    fn set(&mut self, x: i32, y: i32) {
        if (0..self.w).contains(&x) && (0..self.h).contains(&y) {
            if let Some(b) = self.bits.get_mut((y * self.w + x) as usize) {
                *b = true;
            }
        }
    }

    /// Marks the pixels along a polyline, a point for a single one.
    fn polyline(&mut self, pts: &[(i32, i32)]) {
        if let [p] = pts {
            self.set(p.0, p.1);
        }
        for pair in pts.windows(2) {
            if let [a, b] = pair {
                let n = (b.0 - a.0).abs().max((b.1 - a.1).abs()).max(1);
                for i in 0..=n {
                    let f = f64::from(i) / f64::from(n);
                    let x = f64::from(a.0) + f * f64::from(b.0 - a.0);
                    let y = f64::from(a.1) + f * f64::from(b.1 - a.1);
                    self.set(x.round() as i32, y.round() as i32);
                }
            }
        }
    }

    fn count(&self, x0: i32, y0: i32, w: i32, h: i32) -> usize {
        let mut n = 0;
        for y in y0.max(0)..(y0 + h).min(self.h) {
            for x in x0.max(0)..(x0 + w).min(self.w) {
                if self.bits.get((y * self.w + x) as usize) == Some(&true) {
                    n += 1;
                }
            }
        }
        n
    }

    /// The top-left corner of a `w × h` box `inset` pixels inside the area's corners or edge
    /// middles that covers the fewest marked pixels; the first such place in the order
    /// top right, top left, bottom right, bottom left, bottom middle, top middle, middle right,
    /// middle left.
    fn quietest(&self, w: i32, h: i32, inset: i32) -> (i32, i32) {
        let (left, centre, right) = (inset, (self.w - w) / 2, self.w - inset - w);
        let (top, middle, bottom) = (inset, (self.h - h) / 2, self.h - inset - h);
        let candidates = [
            (right, top),
            (left, top),
            (right, bottom),
            (left, bottom),
            (centre, bottom),
            (centre, top),
            (right, middle),
            (left, middle),
        ];
        let mut best = (right, top);
        let mut best_n = usize::MAX;
        for (x, y) in candidates {
            let n = self.count(x, y, w, h);
            if n < best_n {
                best = (x, y);
                best_n = n;
            }
        }
        best
    }
}

/// Liang–Barsky: the part of segment `a`–`b` inside `[x0, x1] × [y0, y1]`.
fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let dx = b.0 - a.0;
    let dy = b.1 - a.1;
    if !(dx.is_finite() && dy.is_finite()) {
        return None;
    }
    let (mut s0, mut s1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - x0),
        (dx, x1 - a.0),
        (-dy, a.1 - y0),
        (dy, y1 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                if r > s1 {
                    return None;
                }
                if r > s0 {
                    s0 = r;
                }
            } else {
                if r < s0 {
                    return None;
                }
                if r < s1 {
                    s1 = r;
                }
            }
        }
    }
    Some((
        (a.0 + s0 * dx, a.1 + s0 * dy),
        (a.0 + s1 * dx, a.1 + s1 * dy),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const RED: [u8; 3] = [250, 10, 20];

    fn decode(png: &[u8]) -> (u32, u32, Vec<u8>) {
        let decoder = png::Decoder::new(std::io::Cursor::new(png));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf)
    }

    fn out_dir() -> PathBuf {
        std::env::var_os("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(std::env::temp_dir)
    }

    fn one(panel: Panel) -> Figure {
        Figure::new("test", 1, (400, 300)).with_panel(panel)
    }

    /// Pixels for which `pick` holds, as (x, y).
    fn pixels_where(img: &Image, pick: impl Fn([u8; 3]) -> bool) -> Vec<(i32, i32)> {
        let mut out = Vec::new();
        for y in 0..img.height {
            for x in 0..img.width {
                if img.pixel(x, y).is_some_and(&pick) {
                    out.push((x as i32, y as i32));
                }
            }
        }
        out
    }

    /// Pixels of exactly `color`: the inside of a line, whose edges plotters anti-aliases.
    fn pixels_of(img: &Image, color: [u8; 3]) -> Vec<(i32, i32)> {
        pixels_where(img, |px| px == color)
    }

    /// A pixel of [`RED`] or a blend of it with the white background or the grey grid: nothing
    /// else in the test figures is that red.
    fn reddish([r, g, b]: [u8; 3]) -> bool {
        r >= 200 && i32::from(r) - i32::from(g) > 50 && i32::from(r) - i32::from(b) > 50
    }

    /// A coloured pixel (a series in a palette colour), not white, grey or black.
    fn coloured(px: [u8; 3]) -> bool {
        px.iter().max().unwrap() - px.iter().min().unwrap() > 40
    }

    /// `r` grown by `by` pixels on every side.
    fn grown(r: Rect, by: i32) -> Rect {
        Rect {
            x0: r.x0 - by,
            y0: r.y0 - by,
            x1: r.x1 + by,
            y1: r.y1 + by,
        }
    }

    #[test]
    fn png_decodes_with_the_figure_size() {
        let fig = Figure::new("two by two", 2, (300, 200));
        let fig = (0..3).fold(fig, |f, i| {
            f.with_panel(
                Panel::new(format!("p{i}"), "x", "y", Scale::Linear, Scale::Linear).with_series(
                    Series::new("s", vec![(0.0, 0.0), (1.0, 1.0)], Style::default()),
                ),
            )
        });
        assert_eq!(fig.size().unwrap().0, 600);
        let (w, h, rgb) = decode(&fig.to_png().unwrap());
        assert_eq!((w, h), fig.size().unwrap());
        assert_eq!(rgb, fig.render().unwrap().rgb);
        // Two rows of 200 px under the title band.
        assert!(h > 400 && h < 450, "{h}");
        // The title band has text in it: the embedded font loaded and drew.
        let img = fig.render().unwrap();
        let dark = pixels_where(&img, |px| px.iter().all(|&c| c < 100));
        let band = h as i32 - 400;
        assert!(dark.iter().filter(|&&(_, y)| y < band).count() > 30);
    }

    #[test]
    fn series_colour_is_inside_the_plot_area_only() {
        let pts: Vec<_> = (0..200)
            .map(|i| {
                let x = f64::from(i) * 0.05;
                (x, (x * 3.0).sin() * 4.0)
            })
            .collect();
        let fig = one(
            Panel::new("sine", "t (s)", "a (m/s²)", Scale::Linear, Scale::Linear)
                // Narrower than the data: the line must be clipped.
                .with_x_range(1.0, 8.5)
                .with_y_range(-3.0, 3.0)
                .with_series(Series::new("sine", pts, Style::solid(RED, 3))),
        );
        let (img, geo) = fig.render_with_geometry().unwrap();
        let plot = geo[0].plot;
        let red = pixels_where(&img, reddish);
        assert!(red.len() > 500, "{}", red.len());
        // Inside but for the half width of the line where it runs along an edge (the frame
        // covers that), nothing of the data outside the ranges.
        assert!(red.iter().all(|&(x, y)| grown(plot, 2).contains(x, y)));
        // The line reaches the left and right edges and the clipped peaks touch the frame.
        assert!(red.iter().any(|&(x, _)| x <= plot.x0));
        assert!(red.iter().any(|&(x, _)| x >= plot.x1 - 1));
        assert!(red.iter().any(|&(_, y)| y <= plot.y0));
        // Clipped, not squashed onto the edge: along the top edge the line runs only where the
        // sine is above 3 (plotters alone would draw every point above the range there).
        let top_row = red.iter().filter(|&&(_, y)| y <= plot.y0).count();
        assert!(top_row < plot.w() as usize / 2, "{top_row}");
    }

    #[test]
    fn log_axes_put_decades_at_equal_distances() {
        let colours = [[255, 0, 0], [0, 255, 0], [0, 0, 255]];
        let panel = [10.0, 100.0, 1000.0].iter().zip(colours).fold(
            Panel::new("log", "f", "y", Scale::Log10, Scale::Log10).with_x_range(1.0, 1e4),
            |p, (&x, c)| {
                p.with_series(Series::new(
                    "",
                    vec![(x, 1.0), (x, 100.0)],
                    Style::solid(c, 1),
                ))
            },
        );
        let (img, geo) = one(panel).render_with_geometry().unwrap();
        let cols: Vec<i32> = colours
            .iter()
            .map(|&c| {
                let px = pixels_of(&img, c);
                assert!(!px.is_empty());
                assert!(px.iter().all(|&(x, _)| x == px[0].0), "a vertical line");
                px[0].0
            })
            .collect();
        let decade = (geo[0].plot.w() - 1) as f64 / 4.0;
        for pair in cols.windows(2) {
            assert!(
                ((pair[1] - pair[0]) as f64 - decade).abs() <= 1.0,
                "{cols:?} {decade}"
            );
        }
        // 10 is one decade from the left edge (1).
        assert!(((cols[0] - geo[0].plot.x0) as f64 - decade).abs() <= 1.0);
        // The y range was fitted to whole decades: 1 at the bottom, 100 at the top.
        assert_eq!((geo[0].y.t0, geo[0].y.t1), (0.0, 2.0));
    }

    #[test]
    fn nan_splits_the_line() {
        let pts = vec![
            (0.0, 1.0),
            (1.0, 1.0),
            (f64::NAN, 1.0),
            (2.0, 1.0),
            (3.0, 1.0),
            (4.0, f64::INFINITY),
            (5.0, 1.0),
            (6.0, 1.0),
        ];
        let panel = Panel::new("nan", "x", "y", Scale::Linear, Scale::Linear)
            .with_x_range(0.0, 6.0)
            .with_y_range(0.0, 2.0)
            .with_series(Series::new("", pts, Style::solid(RED, 2)));
        let (img, geo) = one(panel).render_with_geometry().unwrap();
        let g = geo[0];
        let red = pixels_of(&img, RED);
        let col = |x: f64| g.px(g.x.unit(x).unwrap()).round() as i32;
        let has = |lo: i32, hi: i32| red.iter().any(|&(x, _)| x > lo && x < hi);
        assert!(has(col(0.0), col(1.0)));
        assert!(has(col(2.0), col(3.0)));
        assert!(has(col(5.0), col(6.0)));
        // Nothing across the NaN (1 → 2) or the infinity (3 → 5), the pen's width aside.
        assert!(!has(col(1.0) + 2, col(2.0) - 2), "segment across NaN");
        assert!(!has(col(3.0) + 2, col(5.0) - 2), "segment across infinity");
    }

    #[test]
    fn isolated_point_is_a_dot_and_dashes_leave_gaps() {
        let panel = Panel::new("dot", "x", "y", Scale::Linear, Scale::Linear)
            .with_x_range(0.0, 10.0)
            .with_y_range(0.0, 10.0)
            .with_series(Series::new(
                "",
                vec![(f64::NAN, 0.0), (5.0, 5.0)],
                Style::solid(RED, 1),
            ))
            .with_series(Series::new(
                "",
                vec![(0.0, 2.0), (10.0, 2.0)],
                Style::dashed([0, 0, 250], 1, 6, 4),
            ));
        let (img, geo) = one(panel).render_with_geometry().unwrap();
        let dot = pixels_where(&img, reddish);
        assert!(dot.len() >= 9, "{}", dot.len());
        let (cx, cy) = (geo[0].px(0.5).round() as i32, geo[0].py(0.5).round() as i32);
        assert!(dot
            .iter()
            .all(|&(x, y)| (x - cx).abs() <= 3 && (y - cy).abs() <= 3));
        let blue = pixels_of(&img, [0, 0, 250]);
        let w = geo[0].plot.w() as usize;
        // 6 of every 10 px drawn (plotters draws a dash's last pixel too: 7).
        assert!(
            blue.len() > w / 2 && blue.len() < w * 8 / 10,
            "{} of {w}",
            blue.len()
        );
    }

    #[test]
    fn documented_errors_instead_of_panics() {
        let empty = Figure::new("nothing", 2, (400, 300));
        assert!(matches!(empty.render(), Err(PlotError::EmptyFigure { .. })));
        assert!(empty
            .to_png()
            .unwrap_err()
            .to_string()
            .contains("no panels"));

        let no_series = one(Panel::new("p", "x", "y", Scale::Linear, Scale::Linear));
        assert!(matches!(
            no_series.render(),
            Err(PlotError::EmptyPanel { panel: 0, .. })
        ));

        let nan = vec![(f64::NAN, f64::NAN); 10];
        let all_nan = one(Panel::new("p", "x", "y", Scale::Linear, Scale::Linear)
            .with_series(Series::new("nan", nan, Style::default())));
        let err = all_nan.render().unwrap_err();
        assert!(matches!(err, PlotError::NoPlottableData { .. }));
        assert!(err.to_string().contains("\"nan\""), "{err}");

        let negative_on_log = one(Panel::new("p", "x", "y", Scale::Log10, Scale::Linear)
            .with_series(Series::new(
                "neg",
                vec![(-1.0, 1.0), (0.0, 2.0)],
                Style::default(),
            )));
        assert!(matches!(
            negative_on_log.render(),
            Err(PlotError::NoPlottableData { .. })
        ));

        let series = || Series::new("s", vec![(1.0, 1.0), (2.0, 2.0)], Style::default());
        let log_range = one(Panel::new("p", "x", "y", Scale::Log10, Scale::Linear)
            .with_x_range(0.0, 10.0)
            .with_series(series()));
        let err = log_range.render().unwrap_err();
        assert!(err.to_string().contains("positive minimum"), "{err}");
        for (lo, hi) in [
            (1.0, 1.0),
            (2.0, 1.0),
            (f64::NAN, 1.0),
            (-f64::MAX, f64::MAX),
        ] {
            let bad = one(Panel::new("p", "x", "y", Scale::Linear, Scale::Linear)
                .with_y_range(lo, hi)
                .with_series(series()));
            assert!(matches!(
                bad.render(),
                Err(PlotError::InvalidRange { axis: "y", .. })
            ));
        }

        let mut fig =
            one(Panel::new("p", "x", "y", Scale::Linear, Scale::Linear).with_series(series()));
        fig.columns = 0;
        assert!(matches!(fig.render(), Err(PlotError::InvalidLayout { .. })));
        fig.columns = 1;
        fig.panel_size = (100, 50);
        assert!(matches!(fig.render(), Err(PlotError::InvalidLayout { .. })));
        fig.panel_size = (u32::MAX, u32::MAX);
        assert!(matches!(fig.render(), Err(PlotError::TooLarge { .. })));

        fig.panel_size = (400, 300);
        let path = Path::new("/nonexistent-dir/plot.png");
        let err = fig.write_png(path).unwrap_err();
        assert!(matches!(err, PlotError::Io { .. }));
        assert!(
            err.to_string().contains("/nonexistent-dir/plot.png"),
            "{err}"
        );
    }

    #[test]
    fn degenerate_data_still_plots() {
        for pts in [
            vec![(1.0, 5.0); 4],
            vec![(0.0, 0.0)],
            vec![(f64::MAX, -f64::MAX), (-f64::MAX, f64::MAX)],
            vec![(5e-324, 1e-320), (1e-320, 5e-324)],
            vec![(1.0, 1.0), (1.0 + f64::EPSILON, 1.0)],
        ] {
            for scale in [Scale::Linear, Scale::Log10] {
                let fig = one(
                    Panel::new("p", "x", "y", scale, scale).with_series(Series::new(
                        "s",
                        pts.clone(),
                        Style::default(),
                    )),
                );
                match fig.render() {
                    Ok(img) => assert_eq!((img.width, img.height), fig.size().unwrap()),
                    Err(e) => assert!(matches!(e, PlotError::NoPlottableData { .. }), "{e}"),
                }
            }
        }
    }

    #[test]
    fn ticks_are_nice() {
        let labels = |t: Vec<Tick>| t.into_iter().filter_map(|t| t.label).collect::<Vec<_>>();
        assert_eq!(
            labels(linear_ticks(-0.05, 1.05, 5)),
            ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]
        );
        assert_eq!(
            labels(linear_ticks(0.0, 100.0, 4)),
            ["0", "20", "40", "60", "80", "100"]
        );
        assert_eq!(
            labels(linear_ticks(0.0, 3e7, 3)),
            ["0", "1e7", "2e7", "3e7"]
        );
        assert_eq!(
            labels(linear_ticks(-2.2e7, 2.2e7, 8)),
            ["-2.0e7", "-1.5e7", "-1.0e7", "-5.0e6", "0", "5.0e6", "1.0e7", "1.5e7", "2.0e7"]
        );
        assert_eq!(labels(linear_ticks(0.0, 1.05e-4, 2)), ["0", "5e-5", "1e-4"]);
        assert_eq!(
            labels(linear_ticks(0.0, 5e-5, 5)),
            ["0", "1e-5", "2e-5", "3e-5", "4e-5", "5e-5"]
        );
        let log = log_ticks(1.0, 3.0, 600.0, &|_, _| 30.0);
        assert_eq!(labels(log.clone()), ["10", "100", "1000"]);
        assert_eq!(log.iter().filter(|t| !t.major).count(), 16);
        assert_eq!(
            labels(log_ticks(-6.0, -1.0, 300.0, &|_, _| 30.0)),
            ["1e-6", "1e-5", "1e-4", "1e-3", "1e-2", "1e-1"]
        );
        // Two decades or less: minor ticks get labels.
        assert_eq!(
            labels(log_ticks(5f64.log10(), 500f64.log10(), 400.0, &|_, _| 40.0)),
            ["5", "10", "20", "50", "100", "200", "500"]
        );
        assert_eq!(
            labels(log_ticks(1.5, 2.5, 300.0, &|_, _| 30.0)),
            ["50", "100", "200", "300"]
        );
    }

    #[test]
    fn long_text_is_cut_to_fit() {
        register_fonts().unwrap();
        let f = font(14.0, FontStyle::Normal);
        assert_eq!(fit_text(&f, "  abc  ", 1000), "abc");
        let w = text_width(&f, "abcdefgh");
        assert!(w > 40, "{w}");
        assert_eq!(fit_text(&f, "abcdefgh", w), "abcdefgh");
        let cut = fit_text(&f, "abcdefgh", w - 1);
        assert!(cut.starts_with("abc") && cut.ends_with("..."), "{cut}");
        assert!(text_width(&f, &cut) < w);
        assert_eq!(fit_text(&f, "abcdefgh", 5), "");
        // Cut at character boundaries, whatever the characters.
        let units = "PSD (g²/Hz) 10 µm ±3 dB 90° a→b θ Δ ☃ ".repeat(4);
        let cut = fit_text(&f, &units, 120);
        assert!(cut.ends_with("...") && text_width(&f, &cut) <= 120, "{cut}");
        let long = "x".repeat(1_000_000);
        let cut = fit_text(&f, &long, 600);
        assert!(
            cut.len() > 50 && text_width(&f, &cut) <= 600,
            "{}",
            cut.len()
        );
    }

    #[test]
    fn legend_lists_a_band_once_where_it_hides_least() {
        let s = |l: &str, style| Series::new(l, vec![(1.0, 1.0)], style);
        let band = Style::dashed(PALETTE[1], 1, 6, 4);
        let series = [
            s("control", Style::default()),
            s("+/-3 dB", band),
            s(" +/-3 dB ", band),
            s("", Style::default()),
            s("+/-3 dB", Style::solid(PALETTE[1], 1)),
        ];
        let entries = legend_entries(&series);
        assert_eq!(
            entries,
            [
                ("control", Style::default()),
                ("+/-3 dB", band),
                ("+/-3 dB", Style::solid(PALETTE[1], 1)),
            ]
        );
        // Data in the top right corner: the legend goes top left, then bottom right.
        let mut mask = Mask::new(200, 100);
        mask.polyline(&[(150, 2), (198, 30)]);
        assert_eq!(mask.quietest(40, 20, 4), (4, 4));
        mask.polyline(&[(0, 10), (60, 10)]);
        assert_eq!(mask.quietest(40, 20, 4), (156, 76));
        let none = Figure::new("", 1, (400, 300)).with_panel(
            Panel::new("p", "x", "y", Scale::Linear, Scale::Linear).with_series(Series::new(
                "",
                vec![(0.0, 0.0), (1.0, 1.0)],
                Style::default(),
            )),
        );
        assert!(none.render().is_ok());
    }

    #[test]
    fn runs_are_clipped_and_split() {
        let axis = AxisMap {
            scale: Scale::Linear,
            t0: 0.0,
            t1: 10.0,
        };
        let pts = [
            Some((-5.0, 5.0)),
            Some((5.0, 5.0)),
            Some((15.0, 5.0)),
            Some((20.0, 5.0)),
            Some((8.0, 5.0)),
            None,
            Some((3.0, 3.0)),
            None,
            Some((30.0, 30.0)),
        ];
        assert_eq!(
            visible_runs(&pts, &axis, &axis),
            [
                vec![(0.0, 5.0), (5.0, 5.0), (10.0, 5.0)],
                vec![(10.0, 5.0), (8.0, 5.0)],
                vec![(3.0, 3.0)],
            ]
        );
    }

    fn arb_f64() -> impl Strategy<Value = f64> {
        prop_oneof![
            4 => -1e3..1e3f64,
            2 => any::<f64>(),
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => Just(f64::NEG_INFINITY),
            1 => Just(0.0),
            1 => Just(f64::MAX),
            1 => Just(-f64::MAX),
            1 => Just(f64::MIN_POSITIVE),
            1 => Just(5e-324),
            1 => 1e-300..1e-290f64,
            1 => 1e290..1e300f64,
        ]
    }

    fn arb_scale() -> impl Strategy<Value = Scale> {
        prop_oneof![Just(Scale::Linear), Just(Scale::Log10)]
    }

    fn arb_range() -> impl Strategy<Value = Option<(f64, f64)>> {
        prop_oneof![3 => Just(None), 1 => (arb_f64(), arb_f64()).prop_map(Some)]
    }

    fn arb_series() -> impl Strategy<Value = Series> {
        (
            proptest::collection::vec((arb_f64(), arb_f64()), 0..40),
            0u32..40,
            proptest::option::of((0u32..20, 0u32..20)),
            "[ -~µ²°±→θ]{0,30}",
        )
            .prop_map(|(points, width, dash, label)| Series {
                label,
                points,
                style: Style {
                    color: RED,
                    width,
                    dash,
                },
            })
    }

    fn arb_panel() -> impl Strategy<Value = Panel> {
        (
            arb_scale(),
            arb_scale(),
            arb_range(),
            arb_range(),
            proptest::collection::vec(arb_series(), 0..4),
            "[ -~]{0,60}",
        )
            .prop_map(
                |(x_scale, y_scale, x_range, y_range, series, title)| Panel {
                    title: title.clone(),
                    x_label: title.clone(),
                    y_label: title,
                    x_scale,
                    y_scale,
                    x_range,
                    y_range,
                    series,
                },
            )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn arbitrary_data_never_panics(
            panels in proptest::collection::vec(arb_panel(), 0..4),
            columns in 0usize..4,
            w in 150u32..420,
            h in 110u32..320,
        ) {
            let fig = Figure { title: "prop".into(), columns, panel_size: (w, h), panels };
            match fig.render_with_geometry() {
                Ok((img, geo)) => {
                    prop_assert_eq!((img.width, img.height), fig.size().unwrap());
                    for g in &geo {
                        prop_assert!(g.plot.w() > 0 && g.plot.h() > 0);
                    }
                    // The series colour never leaves the plot areas, but for what a line's
                    // width reaches past the edge it runs along: half of it, or for a wide
                    // dashed line, whose dashes plotters draws as paths, the mitre of a corner
                    // (up to twice the width).
                    let reach = fig
                        .panels
                        .iter()
                        .flat_map(|p| &p.series)
                        .map(|s| {
                            let w = s.style.width.clamp(1, MAX_LINE_WIDTH) as i32;
                            if s.style.dash.is_some_and(|(_, off)| off > 0) {
                                2 * w
                            } else {
                                w / 2 + 1
                            }
                        })
                        .max()
                        .unwrap_or(0);
                    let areas: Vec<Rect> = geo.iter().map(|g| grown(g.plot, reach + 3)).collect();
                    for (x, y) in pixels_where(&img, reddish) {
                        prop_assert!(areas.iter().any(|a| a.contains(x, y)), "({}, {})", x, y);
                    }
                    let (pw, ph, rgb) = decode(&img.to_png().unwrap());
                    prop_assert_eq!((pw, ph), (img.width, img.height));
                    prop_assert_eq!(rgb, img.rgb);
                }
                Err(e) => {
                    prop_assert!(
                        matches!(
                            e,
                            PlotError::EmptyFigure { .. }
                                | PlotError::EmptyPanel { .. }
                                | PlotError::NoPlottableData { .. }
                                | PlotError::InvalidRange { .. }
                                | PlotError::InvalidLayout { .. }
                        ),
                        "{}", e
                    );
                    prop_assert!(!e.to_string().is_empty());
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// With automatic ranges and one good point in every series, rendering always works.
        #[test]
        fn one_plottable_point_is_enough(
            series in proptest::collection::vec(arb_series(), 1..4),
            x_scale in arb_scale(),
            y_scale in arb_scale(),
            at in 0usize..40,
        ) {
            let series = series
                .into_iter()
                .map(|mut s| {
                    s.points.insert(at.min(s.points.len()), (1.5, 2.5));
                    s
                })
                .collect();
            let panel = Panel { series, ..Panel::new("p", "x", "y", x_scale, y_scale) };
            let fig = Figure::new("prop", 2, (300, 200)).with_panel(panel.clone()).with_panel(panel);
            let (w, h, _) = decode(&fig.to_png().unwrap());
            prop_assert_eq!((w, h), fig.size().unwrap());
            prop_assert!(!pixels_where(&fig.render().unwrap(), reddish).is_empty());
        }
    }

    /// A deterministic pseudo-random sequence in [0, 1).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// The random-vibration reference: +6 dB/oct from 5 to 20 Hz, flat to 200 Hz, −6 dB/oct to
    /// 500 Hz.
    fn reference_psd(f: f64, level: f64) -> f64 {
        if f < 20.0 {
            level * (f / 20.0).powi(2)
        } else if f <= 200.0 {
            level
        } else {
            level * (200.0 / f).powi(2)
        }
    }

    fn psd_figure() -> Figure {
        let dofs = [
            ("x", "PSD (g²/Hz)", 0.02),
            ("y", "PSD (g²/Hz)", 0.02),
            ("z", "PSD (g²/Hz)", 0.05),
            ("roll", "PSD ((rad/s²)²/Hz)", 4.0),
            ("pitch", "PSD ((rad/s²)²/Hz)", 4.0),
            ("yaw", "PSD ((rad/s²)²/Hz)", 2.0),
        ];
        let mut rng = Lcg(7);
        let freqs: Vec<f64> = (0..=400)
            .map(|i| 5.0 * 100f64.powf(f64::from(i) / 400.0))
            .collect();
        let band = |db: f64, level: f64| -> Vec<(f64, f64)> {
            freqs
                .iter()
                .map(|&f| (f, reference_psd(f, level) * 10f64.powf(db / 10.0)))
                .collect()
        };
        let mut fig = Figure::new(
            "Random vibration 5-500 Hz, 6-DOF: control vs reference PSD (±3 dB / ±6 dB)",
            3,
            (600, 400),
        );
        for (name, unit, level) in dofs {
            let mut smooth = 0.0;
            let control: Vec<(f64, f64)> = freqs
                .iter()
                .map(|&f| {
                    smooth = 0.8 * smooth + 0.2 * (rng.next() - 0.5) * 6.0;
                    let notch = if (f - 140.0).abs() < 8.0 { -4.5 } else { 0.0 };
                    (
                        f,
                        reference_psd(f, level) * 10f64.powf((smooth + notch) / 10.0),
                    )
                })
                .collect();
            let panel = Panel::new(
                format!("{name}: control PSD"),
                "Frequency (Hz)",
                unit,
                Scale::Log10,
                Scale::Log10,
            )
            .with_x_range(5.0, 500.0)
            .with_series(Series::new(
                "±6 dB",
                band(6.0, level),
                Style::dashed(PALETTE[1], 1, 8, 4),
            ))
            .with_series(Series::new(
                "±6 dB",
                band(-6.0, level),
                Style::dashed(PALETTE[1], 1, 8, 4),
            ))
            .with_series(Series::new(
                "±3 dB",
                band(3.0, level),
                Style::dashed(PALETTE[4], 1, 4, 3),
            ))
            .with_series(Series::new(
                "±3 dB",
                band(-3.0, level),
                Style::dashed(PALETTE[4], 1, 4, 3),
            ))
            .with_series(Series::new(
                "reference",
                band(0.0, level),
                Style::solid(PALETTE[6], 1),
            ))
            .with_series(Series::new("control", control, Style::solid(PALETTE[0], 2)));
            fig = fig.with_panel(panel);
        }
        fig
    }

    fn frf_figure() -> Figure {
        let freqs: Vec<f64> = (0..=300)
            .map(|i| 1.0 * 1000f64.powf(f64::from(i) / 300.0))
            .collect();
        let mag = |f: f64, fn_: f64, zeta: f64| {
            let r = f / fn_;
            1.0 / ((1.0 - r * r).powi(2) + (2.0 * zeta * r).powi(2)).sqrt()
        };
        let frf = Panel::new(
            "FRF x/x_ref",
            "Frequency (Hz)",
            "|H| (-)",
            Scale::Log10,
            Scale::Log10,
        )
        .with_series(Series::new(
            "x",
            freqs.iter().map(|&f| (f, mag(f, 80.0, 0.2))).collect(),
            Style::solid(PALETTE[0], 2),
        ))
        .with_series(Series::new(
            "y",
            freqs.iter().map(|&f| (f, mag(f, 65.0, 0.15))).collect(),
            Style::solid(PALETTE[1], 2),
        ));
        let coh = Panel::new(
            "Coherence",
            "Frequency (Hz)",
            "γ² (-)",
            Scale::Log10,
            Scale::Linear,
        )
        .with_y_range(0.0, 1.05)
        .with_series(Series::new(
            "x",
            freqs
                .iter()
                .map(|&f| {
                    (
                        f,
                        1.0 - 0.3 * (-(f - 1.0) / 2.0).exp() - 0.4 * (f / 1000.0).powi(2),
                    )
                })
                .collect(),
            Style::solid(PALETTE[0], 2),
        ));
        let sine = Panel::new(
            "Sine sweep amplitude",
            "Frequency (Hz)",
            "Amplitude (mm)",
            Scale::Log10,
            Scale::Log10,
        )
        .with_series(Series::new(
            "measured",
            freqs
                .iter()
                .map(|&f| (f, 5.0 * mag(f, 80.0, 0.3) / (1.0 + f / 50.0)))
                .collect(),
            Style::solid(PALETTE[2], 2),
        ))
        .with_series(Series::new(
            "target",
            freqs.iter().map(|&f| (f, 5.0 / (1.0 + f / 50.0))).collect(),
            Style::dashed(PALETTE[6], 1, 6, 4),
        ));
        let rep = Panel::new(
            "Replication error",
            "Iteration",
            "RMS error (%)",
            Scale::Linear,
            Scale::Linear,
        )
        .with_series(Series::new(
            "x",
            (1..=8)
                .map(|i| (f64::from(i), 40.0 * 0.55f64.powi(i)))
                .collect(),
            Style::solid(PALETTE[0], 2),
        ))
        .with_series(Series::new(
            "roll",
            (1..=8)
                .map(|i| (f64::from(i), 25.0 * 0.6f64.powi(i) + 1.0))
                .collect(),
            Style::solid(PALETTE[3], 2),
        ))
        .with_series(Series::new(
            "limit",
            vec![(1.0, 5.0), (8.0, 5.0)],
            Style::dashed(PALETTE[1], 1, 6, 4),
        ));
        Figure::new(
            "Characterisation: FRF, coherence, sine, replication (µ, °, →)",
            2,
            (520, 360),
        )
        .with_panel(frf)
        .with_panel(coh)
        .with_panel(sine)
        .with_panel(rep)
    }

    /// Awkward data: one iteration, constant values, NaN gaps, values ≤ 0 on a log axis,
    /// large numbers, a log range within a decade, text too long for the panel.
    fn edge_figure() -> Figure {
        let gaps: Vec<(f64, f64)> = (0..60)
            .map(|i| {
                let x = f64::from(i);
                (
                    x,
                    if i % 15 == 7 {
                        f64::NAN
                    } else {
                        (x / 5.0).sin() * 2e7
                    },
                )
            })
            .collect();
        let log_neg: Vec<(f64, f64)> = (0..60)
            .map(|i| (f64::from(i) + 1.0, (f64::from(i) / 6.0).sin()))
            .collect();
        let long = "a label far too long for the panel it is in, going on and on";
        Figure::new("Edge cases", 3, (480, 320))
            .with_panel(
                Panel::new(
                    "One iteration",
                    "Iteration",
                    "Error (%)",
                    Scale::Linear,
                    Scale::Linear,
                )
                .with_series(Series::new(
                    "x",
                    vec![(1.0, 12.5)],
                    Style::solid(PALETTE[0], 2),
                )),
            )
            .with_panel(
                Panel::new("Constant", "t (s)", "F (N)", Scale::Linear, Scale::Log10).with_series(
                    Series::new(
                        "flat",
                        vec![(0.0, 250.0), (10.0, 250.0)],
                        Style::solid(PALETTE[1], 2),
                    ),
                ),
            )
            .with_panel(
                Panel::new(
                    "NaN gaps, large values",
                    "Sample",
                    "Force (N)",
                    Scale::Linear,
                    Scale::Linear,
                )
                .with_series(Series::new("f", gaps, Style::solid(PALETTE[2], 2))),
            )
            .with_panel(
                Panel::new(
                    "Values <= 0 on log y skipped",
                    "f (Hz)",
                    "y",
                    Scale::Log10,
                    Scale::Log10,
                )
                .with_series(Series::new(
                    "sin",
                    log_neg,
                    Style::solid(PALETTE[3], 2),
                )),
            )
            .with_panel(
                Panel::new(
                    "Within a decade",
                    "f (Hz)",
                    "|H|",
                    Scale::Log10,
                    Scale::Log10,
                )
                .with_series(Series::new(
                    "h",
                    vec![(22.0, 1.1), (35.0, 1.5), (61.0, 1.25)],
                    Style::dashed(PALETTE[4], 3, 10, 5),
                )),
            )
            .with_panel(
                Panel::new(long, long, long, Scale::Linear, Scale::Linear).with_series(
                    Series::new(
                        long,
                        vec![(0.0, 0.0), (1.0, 1e-4)],
                        Style::solid(PALETTE[5], 40),
                    ),
                ),
            )
    }

    #[test]
    fn example_report_figures() {
        let dir = out_dir();
        let psd = psd_figure();
        let path = dir.join("plot-example-psd.png");
        psd.write_png(&path).unwrap();
        let (w, h, _) = decode(&std::fs::read(&path).unwrap());
        assert_eq!((w, h), (1800, psd.size().unwrap().1));
        frf_figure()
            .write_png(&dir.join("plot-example-frf.png"))
            .unwrap();
        edge_figure()
            .write_png(&dir.join("plot-example-edge.png"))
            .unwrap();

        // Every panel shows its data: coloured pixels inside each plot area.
        for fig in [psd, frf_figure(), edge_figure()] {
            let (img, geo) = fig.render_with_geometry().unwrap();
            for (i, g) in geo.iter().enumerate() {
                let n = pixels_where(&img, coloured)
                    .into_iter()
                    .filter(|&(x, y)| g.plot.contains(x, y))
                    .count();
                assert!(n > 20, "{}: panels[{i}] has {n} coloured pixels", fig.title);
            }
        }
    }
}

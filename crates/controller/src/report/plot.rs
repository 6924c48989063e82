//! PNG plots for the vibration-test reports: PSD of control against reference with tolerance
//! bands (log-log), FRF magnitude and coherence (log-x), sine amplitude against frequency,
//! replication error per iteration (linear).
//!
//! Self-contained: a small raster renderer with its own 5×7 bitmap font, and the `png` crate
//! for the encoding. Not real-time, but it never panics: every input, NaN, infinities, huge,
//! tiny or negative data on a log axis included, gives an image or a [`PlotError`].
//!
//! A [`Figure`] is a grid of [`Panel`]s, `columns` to a row, under the figure title. Each panel
//! has a frame, ticks and tick labels (linear steps of 1, 2 or 5 × 10^k; decades with minor
//! ticks 2…9 on a log axis), light grey grid lines, axis labels, a title and a legend of its
//! labelled series, placed in the corner (or edge middle) of the plot area where it hides
//! the least data.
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
//!   Lines are clipped to the plot area.
//!
//! Text is ASCII drawn with the built-in font, scaled by [`Figure::text_scale`]. A few non-ASCII
//! characters have glyphs of their own: `µ` (and Greek `μ`), `°`, `²`, `³`, `±`, `×`, `·`.
//! Others are drawn as an ASCII substitute: `→` `->`, `←` `<-`, `−` `–` `—` `-`, `≤` `<=`,
//! `≥` `>=`, `≈` `~`, `≠` `!=`, `∞` `inf`, `√` `sqrt`, `…` `...`, curly quotes as straight
//! ones, `¹` `^1`, Greek letters by name (`θ` `theta`, `Δ` `Delta`, `ω` `omega`, …), and
//! anything else as `?`.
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

use std::fmt;
use std::path::{Path, PathBuf};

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
pub const MAX_SIDE: u32 = 16_384;
/// Largest number of pixels in a rendered figure (32 Mpx, 96 MiB of RGB).
pub const MAX_PIXELS: u64 = 32 * 1024 * 1024;
/// Smallest panel size (width, height) in pixels that still holds frame, ticks and labels.
pub const MIN_PANEL_SIZE: (u32, u32) = (160, 120);
/// Widest line drawn, in pixels; wider [`Style::width`]s are drawn at this width.
pub const MAX_LINE_WIDTH: u32 = 32;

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
    pub color: [u8; 3],
    /// Line width in pixels; 0 is drawn as 1, more than [`MAX_LINE_WIDTH`] as that.
    pub width: u32,
    /// Dash pattern `(on, off)` in pixels along the line, `None` for a solid line. The pattern
    /// runs on across the segments of a series; an `on` of 0 is drawn as 1 px dots, an `off`
    /// of 0 is solid.
    pub dash: Option<(u32, u32)>,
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
    pub const fn dashed(color: [u8; 3], width: u32, on: u32, off: u32) -> Self {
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
    pub label: String,
    /// `(x, y)` data points, joined in order. Unplottable points break the line (module docs).
    pub points: Vec<(f64, f64)>,
    /// How the line is drawn.
    pub style: Style,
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
    pub title: String,
    /// Label under the x axis.
    pub x_label: String,
    /// Label left of the y axis, reading upwards.
    pub y_label: String,
    /// Scale of the x axis.
    pub x_scale: Scale,
    /// Scale of the y axis.
    pub y_scale: Scale,
    /// Explicit x range `(min, max)`, `None` to fit the data. Must be finite with min < max,
    /// and min > 0 on a log axis.
    pub x_range: Option<(f64, f64)>,
    /// Explicit y range `(min, max)`, `None` to fit the data; same rules as `x_range`.
    pub y_range: Option<(f64, f64)>,
    /// The series, drawn in order (later ones on top).
    pub series: Vec<Series>,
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
    pub fn with_x_range(mut self, min: f64, max: f64) -> Self {
        self.x_range = Some((min, max));
        self
    }

    /// The panel with an explicit y range.
    #[must_use]
    pub fn with_y_range(mut self, min: f64, max: f64) -> Self {
        self.y_range = Some((min, max));
        self
    }
}

/// A figure: panels in a grid under a title, rendered to an RGB raster or a PNG.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Title across the top; empty for none.
    pub title: String,
    /// Panels per row (at least 1); rows are added as needed, the last one may be partial.
    pub columns: usize,
    /// Size of each panel's cell `(width, height)` in pixels, at least [`MIN_PANEL_SIZE`].
    pub panel_size: (u32, u32),
    /// The panels, row by row.
    pub panels: Vec<Panel>,
}

/// An RGB raster, 8 bits a channel, rows top to bottom.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height × 3` bytes, R, G, B for each pixel, row after row.
    pub rgb: Vec<u8>,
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

    /// The integer factor the 5×7 font is drawn at, from the panel size: 1 below 480×320 px
    /// panels, 2 from 480×320, 3 from 720×480, 4 from 960×640. The figure title is one step
    /// larger where it fits.
    pub fn text_scale(&self) -> u32 {
        let (w, h) = self.panel_size;
        (w / 240).min(h / 160).clamp(1, 4)
    }

    /// The size `(width, height)` in pixels the figure renders at, or why it cannot.
    pub fn size(&self) -> Result<(u32, u32), PlotError> {
        self.grid().map(|g| (g.width, g.height))
    }

    /// Renders the figure to an RGB raster.
    pub fn render(&self) -> Result<Image, PlotError> {
        self.render_with_geometry().map(|(image, _)| image)
    }

    /// Renders the figure and encodes it as a PNG (RGB, 8 bits a channel).
    pub fn to_png(&self) -> Result<Vec<u8>, PlotError> {
        self.render()?.to_png()
    }

    /// Renders the figure and writes it as a PNG file at `path`; an I/O error names the path.
    pub fn write_png(&self, path: &Path) -> Result<(), PlotError> {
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
        let s = i64::from(self.text_scale());
        let cols = self.columns.min(self.panels.len());
        let rows = self.panels.len().div_ceil(cols);
        let title_h = if self.title.trim().is_empty() {
            0
        } else {
            4 * s + font::HEIGHT * (s + 1) + 2 * s
        };
        let width = (cols as u64).saturating_mul(u64::from(pw));
        let height = (rows as u64)
            .saturating_mul(u64::from(ph))
            .saturating_add(title_h as u64);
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
        let s = i64::from(self.text_scale());
        let mut image = Image::filled(grid.width, grid.height, WHITE);
        let full = Rect::new(0, 0, i64::from(grid.width), i64::from(grid.height));
        if grid.title_h > 0 {
            // One step larger than the panels' text, unless it only fits at their size.
            let max = full.w() - 8 * s;
            let scale = if text_width(self.title.trim(), s + 1) <= max {
                s + 1
            } else {
                s
            };
            let ts = TextStyle {
                scale,
                color: TITLE,
                bold: true,
            };
            let text = fit_text(&self.title, max, ts.scale);
            let x = (full.w() - text_width(&text, ts.scale)) / 2;
            draw_text(&mut image, full, x, 4 * s, &text, ts);
        }
        let (pw, ph) = (i64::from(self.panel_size.0), i64::from(self.panel_size.1));
        let mut geometry = Vec::with_capacity(prepared.len());
        for (i, (panel, prep)) in self.panels.iter().zip(&prepared).enumerate() {
            let (row, col) = ((i / grid.cols) as i64, (i % grid.cols) as i64);
            let cell = Rect::new(
                col * pw,
                grid.title_h + row * ph,
                (col + 1) * pw,
                grid.title_h + (row + 1) * ph,
            );
            geometry.push(draw_panel(&mut image, cell, s, panel, prep));
        }
        Ok((image, geometry))
    }
}

impl Image {
    fn filled(width: u32, height: u32, color: [u8; 3]) -> Self {
        let n = width as usize * height as usize;
        let mut rgb = Vec::with_capacity(n * 3);
        for _ in 0..n {
            rgb.extend_from_slice(&color);
        }
        Self { width, height, rgb }
    }

    /// The colour at `(x, y)`, `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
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
    pub fn to_png(&self) -> Result<Vec<u8>, PlotError> {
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

    /// Sets one pixel if it lies inside both `clip` and the image.
    fn put(&mut self, x: i64, y: i64, color: [u8; 3], clip: Rect) {
        if !clip.contains(x, y)
            || x < 0
            || y < 0
            || x >= i64::from(self.width)
            || y >= i64::from(self.height)
        {
            return;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        if let Some(px) = self.rgb.get_mut(i..i + 3) {
            px.copy_from_slice(&color);
        }
    }

    fn fill(&mut self, r: Rect, color: [u8; 3], clip: Rect) {
        let r = r.intersect(clip).intersect(Rect::new(
            0,
            0,
            i64::from(self.width),
            i64::from(self.height),
        ));
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                self.put(x, y, color, clip);
            }
        }
    }

    fn hline(&mut self, x0: i64, x1: i64, y: i64, color: [u8; 3], clip: Rect) {
        self.fill(Rect::new(x0, y, x1 + 1, y + 1), color, clip);
    }

    fn vline(&mut self, x: i64, y0: i64, y1: i64, color: [u8; 3], clip: Rect) {
        self.fill(Rect::new(x, y0, x + 1, y1 + 1), color, clip);
    }

    fn outline(&mut self, r: Rect, color: [u8; 3], clip: Rect) {
        self.hline(r.x0, r.x1 - 1, r.y0, color, clip);
        self.hline(r.x0, r.x1 - 1, r.y1 - 1, color, clip);
        self.vline(r.x0, r.y0, r.y1 - 1, color, clip);
        self.vline(r.x1 - 1, r.y0, r.y1 - 1, color, clip);
    }
}

const WHITE: [u8; 3] = [255, 255, 255];
const TITLE: [u8; 3] = [0, 0, 0];
const TEXT: [u8; 3] = [30, 30, 30];
const FRAME: [u8; 3] = [60, 60, 60];
const GRID_MAJOR: [u8; 3] = [218, 218, 218];
const GRID_MINOR: [u8; 3] = [238, 238, 238];
const LEGEND_BORDER: [u8; 3] = [150, 150, 150];

struct Grid {
    cols: usize,
    title_h: i64,
    width: u32,
    height: u32,
}

/// Half-open pixel rectangle `[x0, x1) × [y0, y1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Rect {
    x0: i64,
    y0: i64,
    x1: i64,
    y1: i64,
}

impl Rect {
    const fn new(x0: i64, y0: i64, x1: i64, y1: i64) -> Self {
        Self { x0, y0, x1, y1 }
    }

    fn contains(&self, x: i64, y: i64) -> bool {
        x >= self.x0 && x < self.x1 && y >= self.y0 && y < self.y1
    }

    fn w(&self) -> i64 {
        (self.x1 - self.x0).max(0)
    }

    fn h(&self) -> i64 {
        (self.y1 - self.y0).max(0)
    }

    fn intersect(&self, o: Rect) -> Rect {
        Rect::new(
            self.x0.max(o.x0),
            self.y0.max(o.y0),
            self.x1.min(o.x1),
            self.y1.min(o.y1),
        )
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

// ---------------------------------------------------------------------------------------------
// Panel drawing

/// Where a panel was drawn: its plot area (inside the frame) and its axes.
#[derive(Debug, Clone, Copy)]
struct PanelGeometry {
    plot: Rect,
    x: AxisMap,
    y: AxisMap,
}

impl PanelGeometry {
    /// Pixel column of the unit coordinate `u` (not clamped).
    fn px(&self, u: f64) -> f64 {
        self.plot.x0 as f64 + u * (self.plot.w() - 1).max(0) as f64
    }

    /// Pixel row of the unit coordinate `u` (not clamped; 0 at the bottom).
    fn py(&self, u: f64) -> f64 {
        (self.plot.y1 - 1) as f64 - u * (self.plot.h() - 1).max(0) as f64
    }
}

fn draw_panel(img: &mut Image, cell: Rect, s: i64, p: &Panel, prep: &Prepared) -> PanelGeometry {
    let ch = font::HEIGHT * s;
    let cw = font::ADVANCE * s;
    let pad = 4 * s;
    let tick_len = 3 * s + 1;
    let gap = 2 * s;
    let text = TextStyle {
        scale: s,
        color: TEXT,
        bold: false,
    };

    let top = cell.y0
        + pad
        + if p.title.trim().is_empty() {
            0
        } else {
            ch + pad
        };
    let x_label_h = if p.x_label.trim().is_empty() {
        0
    } else {
        ch + pad
    };
    let bottom = cell.y1 - (tick_len + gap + ch + pad + x_label_h + pad / 2);
    let plot_h = (bottom - top).max(8);

    // y ticks first: their label width sets the left margin.
    let y_ticks = match prep.y.scale {
        Scale::Linear => linear_ticks(prep.y.t0, prep.y.t1, (plot_h / (ch * 4)).clamp(2, 10)),
        Scale::Log10 => log_ticks(prep.y.t0, prep.y.t1, plot_h as f64, &|_, _| (ch * 2) as f64),
    };
    let y_label_w = y_ticks
        .iter()
        .filter_map(|t| t.label.as_deref())
        .map(|l| text_width(l, s))
        .max()
        .unwrap_or(0);
    let y_axis_label_w = if p.y_label.trim().is_empty() {
        0
    } else {
        ch + pad
    };
    let left = (pad + y_axis_label_w + y_label_w + gap + tick_len).min(cell.w() * 45 / 100);
    let right = pad * 2 + cw * 3;
    let plot = Rect::new(
        cell.x0 + left,
        top,
        (cell.x1 - right).max(cell.x0 + left + 8),
        top + plot_h,
    );
    let geo = PanelGeometry {
        plot,
        x: prep.x,
        y: prep.y,
    };

    let x_ticks = x_ticks(prep.x, plot.w(), s);

    // Grid: minor lines under major ones.
    for major in [false, true] {
        let color = if major { GRID_MAJOR } else { GRID_MINOR };
        for t in x_ticks.iter().filter(|t| t.major == major) {
            if let Some(u) = geo.x.unit(t.t) {
                let x = geo.px(u.clamp(0.0, 1.0)).round() as i64;
                img.vline(x, plot.y0, plot.y1 - 1, color, plot);
            }
        }
        for t in y_ticks.iter().filter(|t| t.major == major) {
            if let Some(u) = geo.y.unit(t.t) {
                let y = geo.py(u.clamp(0.0, 1.0)).round() as i64;
                img.hline(plot.x0, plot.x1 - 1, y, color, plot);
            }
        }
    }

    // Series, with a mask of the pixels they cover for placing the legend.
    let mut mask = Mask::new(plot);
    for (series, pts) in p.series.iter().zip(&prep.series) {
        draw_series(img, &mut mask, &geo, &series.style, pts);
    }
    draw_legend(img, &mask, plot, s, &p.series);

    // Frame, ticks and tick labels.
    let frame = Rect::new(plot.x0 - 1, plot.y0 - 1, plot.x1 + 1, plot.y1 + 1);
    img.outline(frame, FRAME, cell);
    for t in &x_ticks {
        let Some(u) = geo.x.unit(t.t) else { continue };
        let x = geo.px(u.clamp(0.0, 1.0)).round() as i64;
        let len = if t.major { tick_len } else { tick_len / 2 + 1 };
        img.vline(x, plot.y1, plot.y1 + len, FRAME, cell);
        if let Some(label) = &t.label {
            let w = text_width(label, s);
            draw_text(
                img,
                cell,
                x - w / 2,
                plot.y1 + 1 + tick_len + gap,
                label,
                text,
            );
        }
    }
    for t in &y_ticks {
        let Some(u) = geo.y.unit(t.t) else { continue };
        let y = geo.py(u.clamp(0.0, 1.0)).round() as i64;
        let len = if t.major { tick_len } else { tick_len / 2 + 1 };
        img.hline(plot.x0 - 1 - len, plot.x0 - 1, y, FRAME, cell);
        if let Some(label) = &t.label {
            let w = text_width(label, s);
            let x = plot.x0 - 1 - tick_len - gap - w;
            draw_text(img, cell, x, y - font::CAP * s / 2, label, text);
        }
    }

    // Axis labels and title.
    if !p.x_label.trim().is_empty() {
        let label = fit_text(&p.x_label, cell.w() - 2 * pad, s);
        let w = text_width(&label, s);
        let x = (plot.x0 + (plot.w() - w) / 2).clamp(cell.x0 + pad, (cell.x1 - pad - w).max(0));
        draw_text(
            img,
            cell,
            x,
            plot.y1 + 1 + tick_len + gap + ch + pad,
            &label,
            text,
        );
    }
    if !p.y_label.trim().is_empty() {
        let label = fit_text(&p.y_label, plot.h(), s);
        let w = text_width(&label, s);
        let y = plot.y1 - (plot.h() - w) / 2;
        draw_text_up(img, cell, cell.x0 + pad, y, &label, text);
    }
    if !p.title.trim().is_empty() {
        let ts = TextStyle {
            scale: s,
            color: TITLE,
            bold: true,
        };
        let label = fit_text(&p.title, cell.w() - 2 * pad, s);
        let w = text_width(&label, s);
        let x = (plot.x0 + (plot.w() - w) / 2).clamp(cell.x0 + pad, (cell.x1 - pad - w).max(0));
        draw_text(img, cell, x, cell.y0 + pad, &label, ts);
    }
    geo
}

/// x ticks whose labels do not overlap.
fn x_ticks(axis: AxisMap, len: i64, s: i64) -> Vec<Tick> {
    let cw = font::ADVANCE * s;
    match axis.scale {
        Scale::Linear => {
            let mut target = (len / (cw * 8)).clamp(2, 10);
            loop {
                let ticks = linear_ticks(axis.t0, axis.t1, target);
                let widest = ticks
                    .iter()
                    .filter_map(|t| t.label.as_deref())
                    .map(|l| text_width(l, s))
                    .max()
                    .unwrap_or(0);
                let step_px = match (ticks.first(), ticks.get(1)) {
                    (Some(a), Some(b)) => (b.t - a.t) / (axis.t1 - axis.t0) * len as f64,
                    _ => f64::INFINITY,
                };
                if target <= 1 || step_px >= (widest + 2 * cw) as f64 {
                    return ticks;
                }
                target -= 1;
            }
        }
        Scale::Log10 => log_ticks(axis.t0, axis.t1, len as f64, &|a, b| {
            (text_width(a, s) + text_width(b, s)) as f64 / 2.0 + (2 * cw) as f64
        }),
    }
}

/// Which pixels of the plot area the series cover.
struct Mask {
    rect: Rect,
    bits: Vec<bool>,
}

impl Mask {
    fn new(rect: Rect) -> Self {
        Self {
            rect,
            bits: vec![false; (rect.w() * rect.h()) as usize],
        }
    }

    fn set(&mut self, x: i64, y: i64) {
        if self.rect.contains(x, y) {
            let i = ((y - self.rect.y0) * self.rect.w() + (x - self.rect.x0)) as usize;
            if let Some(b) = self.bits.get_mut(i) {
                *b = true;
            }
        }
    }

    fn count(&self, r: Rect) -> usize {
        let r = r.intersect(self.rect);
        let mut n = 0;
        for y in r.y0..r.y1 {
            let row = ((y - self.rect.y0) * self.rect.w()) as usize;
            let (a, b) = (
                row + (r.x0 - self.rect.x0) as usize,
                row + (r.x1 - self.rect.x0) as usize,
            );
            n += self
                .bits
                .get(a..b)
                .map_or(0, |s| s.iter().filter(|&&b| b).count());
        }
        n
    }
}

/// Draws lines in one style: width, dash phase, clip and optional coverage mask.
struct Pen<'m> {
    color: [u8; 3],
    offsets: Vec<(i64, i64)>,
    dash_on: f64,
    dash_period: f64,
    phase: f64,
    clip: Rect,
    mask: Option<&'m mut Mask>,
}

impl<'m> Pen<'m> {
    fn new(style: &Style, clip: Rect, mask: Option<&'m mut Mask>) -> Self {
        let width = style.width.clamp(1, MAX_LINE_WIDTH);
        let (dash_on, dash_period) = match style.dash {
            Some((on, off)) if off > 0 => {
                let on = f64::from(on.max(1));
                (on, on + f64::from(off))
            }
            _ => (1.0, 0.0),
        };
        Self {
            color: style.color,
            offsets: disc(width),
            dash_on,
            dash_period,
            phase: 0.0,
            clip,
            mask,
        }
    }

    fn stamp(&mut self, img: &mut Image, x: i64, y: i64, offsets: &[(i64, i64)]) {
        for &(dx, dy) in offsets {
            let (px, py) = (x + dx, y + dy);
            if self.clip.contains(px, py) {
                img.put(px, py, self.color, self.clip);
                if let Some(m) = self.mask.as_deref_mut() {
                    m.set(px, py);
                }
            }
        }
    }

    /// Bresenham from `a` to `b`, both inclusive, stamping the pen where the dash is on.
    fn segment(&mut self, img: &mut Image, a: (i64, i64), b: (i64, i64)) {
        let offsets = std::mem::take(&mut self.offsets);
        let (mut x, mut y) = a;
        let dx = (b.0 - x).abs();
        let dy = -(b.1 - y).abs();
        let sx = if x < b.0 { 1 } else { -1 };
        let sy = if y < b.1 { 1 } else { -1 };
        let steps = dx.max(-dy);
        let step_len = if steps > 0 {
            ((dx * dx + dy * dy) as f64).sqrt() / steps as f64
        } else {
            0.0
        };
        let mut err = dx + dy;
        for _ in 0..=steps {
            if self.dash_period <= 0.0 || self.phase % self.dash_period < self.dash_on {
                self.stamp(img, x, y, &offsets);
            }
            if x == b.0 && y == b.1 {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
            self.phase += step_len;
        }
        if self.dash_period > 0.0 {
            self.phase %= self.dash_period;
        }
        self.offsets = offsets;
    }

    /// A round dot of `diameter` px at `(x, y)`.
    fn dot(&mut self, img: &mut Image, x: i64, y: i64, diameter: u32) {
        let offsets = disc(diameter);
        self.stamp(img, x, y, &offsets);
    }
}

/// Pixel offsets of a filled disc `width` px across.
fn disc(width: u32) -> Vec<(i64, i64)> {
    let w = i64::from(width.max(1));
    let c = (w - 1) as f64 / 2.0;
    let r2 = (w as f64 / 2.0).powi(2);
    let mut out = Vec::new();
    for dy in 0..w {
        for dx in 0..w {
            let (fx, fy) = (dx as f64 - c, dy as f64 - c);
            if w <= 2 || fx * fx + fy * fy <= r2 {
                out.push((dx - (w - 1) / 2, dy - (w - 1) / 2));
            }
        }
    }
    out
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

fn draw_series(
    img: &mut Image,
    mask: &mut Mask,
    geo: &PanelGeometry,
    style: &Style,
    pts: &[Option<(f64, f64)>],
) {
    let plot = geo.plot;
    let mut pen = Pen::new(style, plot, Some(mask));
    let width = style.width.clamp(1, MAX_LINE_WIDTH);
    // Clip a little outside the plot area so thick lines reach its edge; the pen clips pixels.
    let mx = (f64::from(width) / 2.0 + 1.0) / (plot.w().max(2) - 1) as f64;
    let my = (f64::from(width) / 2.0 + 1.0) / (plot.h().max(2) - 1) as f64;
    let to_px = |u: (f64, f64)| (geo.px(u.0).round() as i64, geo.py(u.1).round() as i64);
    let unit = |q: &Option<(f64, f64)>| q.and_then(|(x, y)| Some((geo.x.unit(x)?, geo.y.unit(y)?)));
    let mut prev: Option<(f64, f64)> = None;
    let mut run = 0usize;
    let dot = |pen: &mut Pen<'_>, img: &mut Image, u: (f64, f64)| {
        if (0.0..=1.0).contains(&u.0) && (0.0..=1.0).contains(&u.1) {
            let (x, y) = to_px(u);
            pen.dot(img, x, y, (width + 2).max(4));
        }
    };
    for q in pts {
        match unit(q) {
            None => {
                if let (1, Some(u)) = (run, prev) {
                    dot(&mut pen, img, u);
                }
                prev = None;
                run = 0;
            }
            Some(u) => {
                if let Some(a) = prev {
                    if let Some((c0, c1)) = clip_segment(a, u, (-mx, 1.0 + mx), (-my, 1.0 + my)) {
                        pen.segment(img, to_px(c0), to_px(c1));
                    }
                }
                prev = Some(u);
                run += 1;
            }
        }
    }
    if let (1, Some(u)) = (run, prev) {
        dot(&mut pen, img, u);
    }
}

fn draw_legend(img: &mut Image, mask: &Mask, plot: Rect, s: i64, series: &[Series]) {
    let mut entries: Vec<(&str, &Style)> = Vec::new();
    for sr in series {
        let label = sr.label.trim();
        if !label.is_empty() && !entries.iter().any(|&(l, st)| l == label && *st == sr.style) {
            entries.push((label, &sr.style));
        }
    }
    if entries.is_empty() {
        return;
    }
    let ch = font::HEIGHT * s;
    let pad = 4 * s;
    let inner = 3 * s;
    let row_h = ch + 3 * s;
    let swatch = 18 * s + 6;
    let max_label = plot.w() - 2 * pad - 3 * inner - swatch - s;
    let labels: Vec<String> = entries
        .iter()
        .map(|(l, _)| fit_text(l, max_label, s))
        .collect();
    let label_w = labels.iter().map(|l| text_width(l, s)).max().unwrap_or(0);
    let w = inner * 3 + swatch + s + label_w;
    let h = inner * 2 + row_h * entries.len() as i64 - 3 * s;
    // Corners first, then the middles of the edges; the first that hides the least data wins.
    let (left, centre, right) = (
        plot.x0 + pad,
        plot.x0 + (plot.w() - w) / 2,
        plot.x1 - pad - w,
    );
    let (top, middle, bottom) = (
        plot.y0 + pad,
        plot.y0 + (plot.h() - h) / 2,
        plot.y1 - pad - h,
    );
    let candidates = [
        (right, top),
        (left, top),
        (right, bottom),
        (left, bottom),
        (centre, bottom),
        (centre, top),
        (right, middle),
        (left, middle),
    ]
    .map(|(x, y)| Rect::new(x, y, x + w, y + h));
    let mut best = candidates[0];
    let mut best_n = usize::MAX;
    for c in candidates {
        let n = mask.count(c);
        if n < best_n {
            best = c;
            best_n = n;
        }
    }
    let clip = best.intersect(plot);
    img.fill(best, WHITE, clip);
    img.outline(best, LEGEND_BORDER, clip);
    let text = TextStyle {
        scale: s,
        color: TEXT,
        bold: false,
    };
    for (i, ((_, style), label)) in entries.iter().zip(&labels).enumerate() {
        let y = best.y0 + inner + row_h * i as i64;
        let cy = y + ch / 2;
        let sw_clip = Rect::new(best.x0 + 1, best.y0 + 1, best.x1 - 1, best.y1 - 1).intersect(clip);
        let mut pen = Pen::new(style, sw_clip, None);
        pen.segment(img, (best.x0 + inner, cy), (best.x0 + inner + swatch, cy));
        draw_text(img, clip, best.x0 + inner * 2 + swatch + s, y, label, text);
    }
}

// ---------------------------------------------------------------------------------------------
// Text

#[derive(Debug, Clone, Copy)]
struct TextStyle {
    scale: i64,
    color: [u8; 3],
    bold: bool,
}

/// Width in pixels of `text` drawn at `scale`.
fn text_width(text: &str, scale: i64) -> i64 {
    let n = font::glyphs(text).len() as i64;
    if n == 0 {
        0
    } else {
        n * font::ADVANCE * scale - scale
    }
}

/// `text`, shortened with "..." to fit `max` pixels at `scale`.
fn fit_text(text: &str, max: i64, scale: i64) -> String {
    let text = text.trim();
    if text_width(text, scale) <= max {
        return text.to_string();
    }
    // Glyphs that fit: n glyphs are n × advance − scale wide.
    let room = (max + scale) / (font::ADVANCE * scale).max(1) - 3;
    let mut out = String::new();
    let mut n = 0;
    for c in text.chars() {
        n += font::glyph_count(c) as i64;
        if n > room {
            break;
        }
        out.push(c);
    }
    if room < 0 {
        return String::new();
    }
    out.truncate(out.trim_end().len());
    out + "..."
}

/// Draws `text` with its top-left corner at `(x, y)`.
fn draw_text(img: &mut Image, clip: Rect, x: i64, y: i64, text: &str, st: TextStyle) {
    let s = st.scale;
    for (i, g) in font::glyphs(text).iter().enumerate() {
        let gx = x + i as i64 * font::ADVANCE * s;
        for (col, bits) in g.iter().enumerate() {
            for row in 0..font::HEIGHT {
                if (bits >> row) & 1 == 1 {
                    let (px, py) = (gx + col as i64 * s, y + row * s);
                    let w = if st.bold { s + 1 } else { s };
                    img.fill(Rect::new(px, py, px + w, py + s), st.color, clip);
                }
            }
        }
    }
}

/// Draws `text` rotated a quarter turn anticlockwise (reading upwards), starting at the
/// bottom-left corner `(x, y)`.
fn draw_text_up(img: &mut Image, clip: Rect, x: i64, y: i64, text: &str, st: TextStyle) {
    let s = st.scale;
    for (i, g) in font::glyphs(text).iter().enumerate() {
        let h0 = i as i64 * font::ADVANCE * s;
        for (col, bits) in g.iter().enumerate() {
            for row in 0..font::HEIGHT {
                if (bits >> row) & 1 == 1 {
                    let (h, v) = (h0 + col as i64 * s, row * s);
                    img.fill(
                        Rect::new(x + v, y - h - s, x + v + s, y - h),
                        st.color,
                        clip,
                    );
                }
            }
        }
    }
}

/// A 5×7 bitmap font for printable ASCII, column by column, bit 0 the top row; descenders
/// (`g j p q y , ;` and `µ`) use an eighth row.
mod font {
    /// Glyph advance in font pixels (5 columns and 1 of spacing).
    pub(super) const ADVANCE: i64 = 6;
    /// Line height in font pixels: 7 rows and a descender row.
    pub(super) const HEIGHT: i64 = 8;
    /// Height of capitals and digits in font pixels.
    pub(super) const CAP: i64 = 7;

    const QUESTION: [u8; 5] = [0x02, 0x01, 0x51, 0x09, 0x06];

    /// ASCII 32 (space) to 126 (`~`).
    const ASCII: [[u8; 5]; 95] = [
        [0x00, 0x00, 0x00, 0x00, 0x00], // space
        [0x00, 0x00, 0x5F, 0x00, 0x00], // !
        [0x00, 0x07, 0x00, 0x07, 0x00], // "
        [0x14, 0x7F, 0x14, 0x7F, 0x14], // #
        [0x24, 0x2A, 0x7F, 0x2A, 0x12], // $
        [0x23, 0x13, 0x08, 0x64, 0x62], // %
        [0x36, 0x49, 0x55, 0x22, 0x50], // &
        [0x00, 0x05, 0x03, 0x00, 0x00], // '
        [0x00, 0x1C, 0x22, 0x41, 0x00], // (
        [0x00, 0x41, 0x22, 0x1C, 0x00], // )
        [0x14, 0x08, 0x3E, 0x08, 0x14], // *
        [0x08, 0x08, 0x3E, 0x08, 0x08], // +
        [0x00, 0xA0, 0x60, 0x00, 0x00], // ,
        [0x08, 0x08, 0x08, 0x08, 0x08], // -
        [0x00, 0x60, 0x60, 0x00, 0x00], // .
        [0x20, 0x10, 0x08, 0x04, 0x02], // /
        [0x3E, 0x51, 0x49, 0x45, 0x3E], // 0
        [0x00, 0x42, 0x7F, 0x40, 0x00], // 1
        [0x42, 0x61, 0x51, 0x49, 0x46], // 2
        [0x21, 0x41, 0x45, 0x4B, 0x31], // 3
        [0x18, 0x14, 0x12, 0x7F, 0x10], // 4
        [0x27, 0x45, 0x45, 0x45, 0x39], // 5
        [0x3C, 0x4A, 0x49, 0x49, 0x30], // 6
        [0x01, 0x71, 0x09, 0x05, 0x03], // 7
        [0x36, 0x49, 0x49, 0x49, 0x36], // 8
        [0x06, 0x49, 0x49, 0x29, 0x1E], // 9
        [0x00, 0x36, 0x36, 0x00, 0x00], // :
        [0x00, 0xAC, 0x6C, 0x00, 0x00], // ;
        [0x08, 0x14, 0x22, 0x41, 0x00], // <
        [0x14, 0x14, 0x14, 0x14, 0x14], // =
        [0x00, 0x41, 0x22, 0x14, 0x08], // >
        [0x02, 0x01, 0x51, 0x09, 0x06], // ?
        [0x32, 0x49, 0x79, 0x41, 0x3E], // @
        [0x7E, 0x11, 0x11, 0x11, 0x7E], // A
        [0x7F, 0x49, 0x49, 0x49, 0x36], // B
        [0x3E, 0x41, 0x41, 0x41, 0x22], // C
        [0x7F, 0x41, 0x41, 0x22, 0x1C], // D
        [0x7F, 0x49, 0x49, 0x49, 0x41], // E
        [0x7F, 0x09, 0x09, 0x09, 0x01], // F
        [0x3E, 0x41, 0x49, 0x49, 0x7A], // G
        [0x7F, 0x08, 0x08, 0x08, 0x7F], // H
        [0x00, 0x41, 0x7F, 0x41, 0x00], // I
        [0x20, 0x40, 0x41, 0x3F, 0x01], // J
        [0x7F, 0x08, 0x14, 0x22, 0x41], // K
        [0x7F, 0x40, 0x40, 0x40, 0x40], // L
        [0x7F, 0x02, 0x0C, 0x02, 0x7F], // M
        [0x7F, 0x04, 0x08, 0x10, 0x7F], // N
        [0x3E, 0x41, 0x41, 0x41, 0x3E], // O
        [0x7F, 0x09, 0x09, 0x09, 0x06], // P
        [0x3E, 0x41, 0x51, 0x21, 0x5E], // Q
        [0x7F, 0x09, 0x19, 0x29, 0x46], // R
        [0x46, 0x49, 0x49, 0x49, 0x31], // S
        [0x01, 0x01, 0x7F, 0x01, 0x01], // T
        [0x3F, 0x40, 0x40, 0x40, 0x3F], // U
        [0x1F, 0x20, 0x40, 0x20, 0x1F], // V
        [0x3F, 0x40, 0x38, 0x40, 0x3F], // W
        [0x63, 0x14, 0x08, 0x14, 0x63], // X
        [0x07, 0x08, 0x70, 0x08, 0x07], // Y
        [0x61, 0x51, 0x49, 0x45, 0x43], // Z
        [0x00, 0x7F, 0x41, 0x41, 0x00], // [
        [0x02, 0x04, 0x08, 0x10, 0x20], // backslash
        [0x00, 0x41, 0x41, 0x7F, 0x00], // ]
        [0x04, 0x02, 0x01, 0x02, 0x04], // ^
        [0x40, 0x40, 0x40, 0x40, 0x40], // _
        [0x00, 0x01, 0x02, 0x04, 0x00], // `
        [0x20, 0x54, 0x54, 0x54, 0x78], // a
        [0x7F, 0x48, 0x44, 0x44, 0x38], // b
        [0x38, 0x44, 0x44, 0x44, 0x20], // c
        [0x38, 0x44, 0x44, 0x48, 0x7F], // d
        [0x38, 0x54, 0x54, 0x54, 0x18], // e
        [0x08, 0x7E, 0x09, 0x01, 0x02], // f
        [0x18, 0xA4, 0xA4, 0xA4, 0x7C], // g
        [0x7F, 0x08, 0x04, 0x04, 0x78], // h
        [0x00, 0x44, 0x7D, 0x40, 0x00], // i
        [0x40, 0x80, 0x80, 0x7D, 0x00], // j
        [0x7F, 0x10, 0x28, 0x44, 0x00], // k
        [0x00, 0x41, 0x7F, 0x40, 0x00], // l
        [0x7C, 0x04, 0x18, 0x04, 0x78], // m
        [0x7C, 0x08, 0x04, 0x04, 0x78], // n
        [0x38, 0x44, 0x44, 0x44, 0x38], // o
        [0xFC, 0x24, 0x24, 0x24, 0x18], // p
        [0x18, 0x24, 0x24, 0x24, 0xFC], // q
        [0x7C, 0x08, 0x04, 0x04, 0x08], // r
        [0x48, 0x54, 0x54, 0x54, 0x20], // s
        [0x04, 0x3F, 0x44, 0x40, 0x20], // t
        [0x3C, 0x40, 0x40, 0x20, 0x7C], // u
        [0x1C, 0x20, 0x40, 0x20, 0x1C], // v
        [0x3C, 0x40, 0x30, 0x40, 0x3C], // w
        [0x44, 0x28, 0x10, 0x28, 0x44], // x
        [0x1C, 0xA0, 0xA0, 0xA0, 0x7C], // y
        [0x44, 0x64, 0x54, 0x4C, 0x44], // z
        [0x00, 0x08, 0x36, 0x41, 0x00], // {
        [0x00, 0x00, 0x7F, 0x00, 0x00], // |
        [0x00, 0x41, 0x36, 0x08, 0x00], // }
        [0x08, 0x04, 0x08, 0x10, 0x08], // ~
    ];

    /// The glyph drawn for `c` itself, if the font has one.
    fn glyph(c: char) -> Option<[u8; 5]> {
        match c {
            ' '..='~' => ASCII.get(c as usize - 32).copied(),
            'µ' | 'μ' => Some([0xFC, 0x40, 0x40, 0x20, 0x7C]),
            '°' => Some([0x00, 0x02, 0x05, 0x02, 0x00]),
            '²' => Some([0x09, 0x0D, 0x0A, 0x00, 0x00]),
            '³' => Some([0x09, 0x0B, 0x0F, 0x00, 0x00]),
            '±' => Some([0x44, 0x44, 0x5F, 0x44, 0x44]),
            '×' => Some([0x22, 0x14, 0x08, 0x14, 0x22]),
            '·' => Some([0x00, 0x00, 0x08, 0x00, 0x00]),
            _ => None,
        }
    }

    /// The ASCII text drawn for a character without a glyph of its own.
    fn substitute(c: char) -> &'static str {
        match c {
            '\t' | '\u{a0}' | '\u{2009}' | '\u{202f}' => " ",
            '→' => "->",
            '←' => "<-",
            '↑' => "^",
            '−' | '–' | '—' | '‐' => "-",
            '≤' => "<=",
            '≥' => ">=",
            '≈' => "~",
            '≠' => "!=",
            '∞' => "inf",
            '√' => "sqrt",
            '…' => "...",
            '‘' | '’' | '′' => "'",
            '“' | '”' | '″' => "\"",
            '¹' => "^1",
            'α' => "alpha",
            'β' => "beta",
            'γ' => "gamma",
            'δ' => "delta",
            'Δ' => "Delta",
            'ε' => "eps",
            'ζ' => "zeta",
            'η' => "eta",
            'θ' => "theta",
            'λ' => "lambda",
            'π' => "pi",
            'ρ' => "rho",
            'σ' => "sigma",
            'Σ' => "Sigma",
            'τ' => "tau",
            'φ' | 'ϕ' => "phi",
            'ψ' => "psi",
            'ω' => "omega",
            'Ω' => "Omega",
            _ => "?",
        }
    }

    /// How many glyphs `c` is drawn with.
    pub(super) fn glyph_count(c: char) -> usize {
        match glyph(c) {
            Some(_) => 1,
            None => substitute(c).len(),
        }
    }

    /// The glyphs drawn for `text`, substitutes expanded.
    pub(super) fn glyphs(text: &str) -> Vec<[u8; 5]> {
        let mut out = Vec::with_capacity(text.len());
        for c in text.chars() {
            match glyph(c) {
                Some(g) => out.push(g),
                None => out.extend(substitute(c).chars().map(|s| glyph(s).unwrap_or(QUESTION))),
            }
        }
        out
    }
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

    /// Pixels of `color` in the image, as (x, y).
    fn pixels_of(img: &Image, color: [u8; 3]) -> Vec<(i64, i64)> {
        let mut out = Vec::new();
        for y in 0..img.height {
            for x in 0..img.width {
                if img.pixel(x, y) == Some(color) {
                    out.push((i64::from(x), i64::from(y)));
                }
            }
        }
        out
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
        let red = pixels_of(&img, RED);
        assert!(red.len() > 500, "{}", red.len());
        assert!(red.iter().all(|&(x, y)| plot.contains(x, y)));
        // The line reaches the left and right edges and the clipped peaks touch the frame.
        assert!(red.iter().any(|&(x, _)| x == plot.x0));
        assert!(red.iter().any(|&(x, _)| x == plot.x1 - 1));
        assert!(red.iter().any(|&(_, y)| y == plot.y0));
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
        let cols: Vec<i64> = colours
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
        let col = |x: f64| g.px(g.x.unit(x).unwrap()).round() as i64;
        let has = |lo: i64, hi: i64| red.iter().any(|&(x, _)| x > lo && x < hi);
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
        assert!(pixels_of(&img, RED).len() >= 9);
        let blue = pixels_of(&img, [0, 0, 250]);
        let w = geo[0].plot.w() as usize;
        // 6 of every 10 px drawn.
        assert!(
            blue.len() > w / 2 && blue.len() < w * 7 / 10,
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
    fn text_substitutes_non_ascii() {
        assert_eq!(font::glyphs("µ²°±").len(), 4);
        assert_eq!(font::glyphs("→").len(), 2);
        assert_eq!(font::glyphs("θ"), font::glyphs("theta"));
        assert_eq!(font::glyphs("\u{1F600}"), font::glyphs("?"));
        assert_eq!(text_width("", 2), 0);
        assert_eq!(text_width("ab", 2), 22);
        assert_eq!(fit_text("abcdefgh", 6 * 6 - 1, 1), "abc...");
        assert_eq!(fit_text("abcdefgh", 6 * 8 - 1, 1), "abcdefgh");
        assert_eq!(fit_text("a→bcdefgh", 6 * 6 - 1, 1), "a→...");
        assert_eq!(fit_text("abcdefgh", 10, 1), "");
        let long = "x".repeat(1_000_000);
        assert_eq!(fit_text(&long, 600, 1).len(), 100);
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
                    // The series colour never leaves the plot areas.
                    let areas: Vec<Rect> = geo.iter().map(|g| g.plot).collect();
                    for (x, y) in pixels_of(&img, RED) {
                        prop_assert!(areas.iter().any(|a| a.contains(x, y)));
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
            prop_assert!(!pixels_of(&fig.render().unwrap(), RED).is_empty());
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

        // Font sheet: every glyph at scale 1 and 3.
        let ascii: String = (32u8..127).map(char::from).collect();
        let mut img = Image::filled(900, 200, WHITE);
        let full = Rect::new(0, 0, 900, 200);
        let st = |scale| TextStyle {
            scale,
            color: TEXT,
            bold: false,
        };
        draw_text(&mut img, full, 4, 4, &ascii[..48], st(1));
        draw_text(&mut img, full, 4, 16, &ascii[48..], st(1));
        draw_text(&mut img, full, 4, 30, "µ ° ² ³ ± × · → ≤ θ Δ ☃", st(1));
        draw_text(&mut img, full, 4, 44, &ascii[..47], st(3));
        draw_text(&mut img, full, 4, 74, &ascii[47..], st(3));
        draw_text(
            &mut img,
            full,
            4,
            104,
            "PSD (g²/Hz) 10 µm ±3 dB 90° a→b θ",
            st(3),
        );
        draw_text_up(&mut img, full, 860, 190, "Upwards g²/Hz", st(2));
        std::fs::write(dir.join("plot-example-font.png"), img.to_png().unwrap()).unwrap();
    }
}

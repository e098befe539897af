//! PNG pictures: line plots (convergence histories, time series) and mesh pictures.
//!
//! Everything is rendered with `plotters`' bitmap backend. Text uses the DejaVu Sans font
//! compiled into the binary (crate `dejavu`), registered with plotters on first use, so no
//! system font or font library is needed.
//!
//! * [`write_line_plot`] draws a [`LinePlot`]: any number of [`Series`] on linear or
//!   logarithmic axes, with automatic ranges, a legend placed in the emptiest corner,
//!   reference-slope triangles for log-log convergence plots, and horizontal/vertical
//!   reference lines.
//! * [`write_mesh_picture`] draws a quadrilateral mesh ([`MeshPicture`]) with cells filled by
//!   explicit colours or by values mapped through a viridis-like colour map (with a colour
//!   bar), optional cell edges and overlaid polylines (e.g. the fluid-structure interface).
//!   Cells are rasterized directly into a pixel buffer, so 10⁵–10⁶ cells take well under a
//!   second; cells smaller than a pixel still colour the pixel containing their centre, so
//!   refined regions do not show holes.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{register_font, FontStyle};

use crate::error::{Error, Result};

/// How a [`Series`] is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SeriesStyle {
    /// Solid line through the points.
    #[default]
    Line,
    /// Markers only.
    Points,
    /// Solid line with a marker at every point.
    LinePoints,
    /// Dashed line through the points.
    Dashed,
}

/// One data series of a [`LinePlot`].
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Legend entry; an empty label leaves the series out of the legend.
    pub label: String,
    /// The `(x, y)` points, drawn in the given order.
    pub points: Vec<(f64, f64)>,
    /// Line and marker style. The colour (and marker shape) is chosen from the series index.
    pub style: SeriesStyle,
}

/// A line plot; see [`write_line_plot`].
///
/// Points with a non-finite coordinate are ignored. On a logarithmic axis, points with a
/// non-positive coordinate on that axis are ignored as well (and so are non-positive
/// [`LinePlot::hlines`] / [`LinePlot::vlines`]); lines connect the remaining neighbours.
#[derive(Debug, Clone, Default)]
pub struct LinePlot {
    /// Title above the plot (may be empty).
    pub title: String,
    /// Label of the x axis.
    pub x_label: String,
    /// Label of the y axis.
    pub y_label: String,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// The data.
    pub series: Vec<Series>,
    /// Reference slopes `(slope, label)` such as `(2.0, "O(h²)")` or `(-1.0, "O(N⁻¹)")`,
    /// drawn as small triangles near the lower-left corner (or another empty corner if the
    /// data is in the way). Only drawn if both axes are logarithmic.
    pub reference_slopes: Vec<(f64, String)>,
    /// Horizontal reference lines `(y, label)`, drawn dashed across the plot (e.g. a
    /// reference value of a benchmark quantity).
    pub hlines: Vec<(f64, String)>,
    /// Vertical reference lines `(x, label)`, drawn dashed (e.g. the time of contact).
    pub vlines: Vec<(f64, String)>,
}

/// A picture of a quadrilateral mesh; see [`write_mesh_picture`].
#[derive(Debug, Clone)]
pub struct MeshPicture<'a> {
    /// Vertex coordinates.
    pub points: &'a [[f64; 2]],
    /// Vertex indices per cell in *lexicographic* order of the reference cell:
    /// `(0,0), (1,0), (0,1), (1,1)`.
    pub cells: &'a [[usize; 4]],
    /// Fill colour per cell (RGB). Takes precedence over `cell_values`.
    pub cell_colors: Option<&'a [[u8; 3]]>,
    /// Value per cell, mapped through a viridis-like colour map between the smallest and the
    /// largest finite value (a colour bar is drawn); NaN cells are grey. Used only if
    /// `cell_colors` is `None`. With neither, cells are light grey.
    pub cell_values: Option<&'a [f64]>,
    /// Draw the cell edges (dark grey, one pixel).
    pub draw_edges: bool,
    /// Zoom box `(min, max)`; `None` means the bounding box of the mesh.
    pub window: Option<([f64; 2], [f64; 2])>,
    /// Title above the picture (may be empty).
    pub title: String,
    /// Polylines drawn in red on top (e.g. the interface curve).
    pub overlay_polylines: Vec<Vec<[f64; 2]>>,
}

/// Family name under which the embedded font is registered.
const FONT: &str = "sans-serif";

/// Distinct series colours (the "tab10" palette).
const PALETTE: [RGBColor; 10] = [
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

type DynResult<T> = std::result::Result<T, Box<dyn std::error::Error>>;
type Root<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Registers the DejaVu fonts with plotters (once per process).
fn ensure_fonts() -> Result<()> {
    static OK: OnceLock<bool> = OnceLock::new();
    let ok = *OK.get_or_init(|| {
        let mut ok = true;
        for family in [FONT, "serif"] {
            ok &= register_font(family, FontStyle::Normal, dejavu::sans::regular()).is_ok();
            ok &= register_font(family, FontStyle::Bold, dejavu::sans::bold()).is_ok();
            ok &= register_font(family, FontStyle::Oblique, dejavu::sans::oblique()).is_ok();
            ok &= register_font(family, FontStyle::Italic, dejavu::sans::oblique()).is_ok();
        }
        ok &= register_font("monospace", FontStyle::Normal, dejavu::sans_mono::regular()).is_ok();
        ok
    });
    if ok {
        Ok(())
    } else {
        Err(Error::Output("cannot load the embedded DejaVu font".into()))
    }
}

fn font(px: f64) -> TextStyle<'static> {
    TextStyle::from((FONT, px).into_font()).color(&BLACK)
}

/// Creates (truncates) the file up front so that an unwritable path gives a clear error.
fn check_creatable(path: &Path) -> Result<()> {
    std::fs::File::create(path)
        .map(drop)
        .map_err(|e| Error::io(path, e))
}

fn draw_err(path: &Path) -> impl Fn(Box<dyn std::error::Error>) -> Error + '_ {
    move |e| Error::Output(format!("{}: drawing failed: {e}", path.display()))
}

// ---------------------------------------------------------------------------------------
// axes and tick labels
// ---------------------------------------------------------------------------------------

/// One axis: log or linear, with its range in *transformed* units (log10 for log axes).
#[derive(Debug, Clone, Copy)]
struct Axis {
    log: bool,
    lo: f64,
    hi: f64,
}

impl Axis {
    fn accepts(&self, v: f64) -> bool {
        v.is_finite() && (!self.log || v > 0.0)
    }
    fn t(&self, v: f64) -> f64 {
        if self.log {
            v.log10()
        } else {
            v
        }
    }
    fn inv(&self, t: f64) -> f64 {
        if self.log {
            10f64.powf(t)
        } else {
            t
        }
    }
    fn at_norm(&self, s: f64) -> f64 {
        self.inv(self.lo + s * (self.hi - self.lo))
    }
    fn data_range(&self) -> (f64, f64) {
        (self.inv(self.lo), self.inv(self.hi))
    }

    /// Range of the accepted values plus a 5% margin. Log axes always show at least two
    /// powers of ten or start at one, so that there are labelled ticks.
    fn fit(log: bool, values: impl Iterator<Item = f64>) -> Axis {
        let probe = Axis {
            log,
            lo: 0.0,
            hi: 1.0,
        };
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter(|&v| probe.accepts(v)) {
            let t = probe.t(v);
            lo = lo.min(t);
            hi = hi.max(t);
        }
        if lo > hi {
            return Axis {
                log,
                lo: 0.0,
                hi: 1.0,
            };
        }
        let span = hi - lo;
        let pad = if span > 1e-12 * lo.abs().max(hi.abs()) && span > 0.0 {
            0.05 * span
        } else if log {
            0.5
        } else if lo == 0.0 {
            1.0
        } else {
            0.1 * lo.abs()
        };
        let (mut lo, hi) = (lo - pad, hi + pad);
        if log && hi.floor() - lo.ceil() < 1.0 {
            lo = lo.floor();
        }
        Axis { log, lo, hi }
    }

    /// Fewer than two powers of ten on a log axis: label 1-2-5 ticks, not only powers.
    fn narrow_log(&self) -> bool {
        self.hi.floor() - self.lo.ceil() < 1.0
    }

    fn label(&self, v: f64) -> String {
        if self.log {
            log_label(v, self.narrow_log())
        } else {
            let scale = self.lo.abs().max(self.hi.abs());
            if v.abs() < 1e-10 * scale {
                "0".into()
            } else {
                format_number(v)
            }
        }
    }

    /// Plausible tick labels, to size the label areas.
    fn sample_labels(&self) -> Vec<String> {
        if self.log {
            let mut v: Vec<String> = (self.lo.ceil() as i64..=self.hi.floor() as i64)
                .map(|k| self.label(10f64.powi(k as i32)))
                .collect();
            v.push(self.label(2.0 * 10f64.powf(self.lo.floor())));
            v
        } else {
            [5, 10]
                .iter()
                .flat_map(|&n| nice_ticks(self.lo, self.hi, n))
                .map(|t| self.label(t))
                .collect()
        }
    }
}

/// Ticks at multiples of 1, 2 or 5 times a power of ten, about `target` of them.
fn nice_ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    let span = hi - lo;
    if span.is_nan() || span <= 0.0 || !span.is_finite() {
        return vec![lo];
    }
    let raw = span / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let r = raw / mag;
    let step = mag
        * if r < 1.5 {
            1.0
        } else if r < 3.0 {
            2.0
        } else if r < 7.0 {
            5.0
        } else {
            10.0
        };
    let (a, b) = ((lo / step).ceil() as i64, (hi / step).floor() as i64);
    (a..=b).map(|k| k as f64 * step).collect()
}

/// Compact number: plain with up to 6 decimals, or `1.5e-4` style for very small/large.
fn format_number(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.2e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let m = if m.contains('.') {
            m.trim_end_matches('0').trim_end_matches('.')
        } else {
            m
        };
        format!("{m}e{e}")
    } else {
        let s = format!("{v:.6}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.to_string()
        }
    }
}

fn superscript(n: i64) -> String {
    const DIGITS: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut s = String::new();
    if n < 0 {
        s.push('⁻');
    }
    for c in n.unsigned_abs().to_string().chars() {
        s.push(DIGITS[c.to_digit(10).unwrap_or(0) as usize]);
    }
    s
}

/// Log-axis label: powers of ten as `10⁻³`; on narrow axes 1-2-5 multiples as numbers;
/// everything else unlabelled.
fn log_label(v: f64, narrow: bool) -> String {
    if v.is_nan() || v <= 0.0 {
        return String::new();
    }
    let l = v.log10();
    let k = l.round();
    if !narrow {
        return if (l - k).abs() < 1e-6 {
            format!("10{}", superscript(k as i64))
        } else {
            String::new()
        };
    }
    let m = v / 10f64.powf(l.floor());
    let m_round = m.round();
    if (m - m_round).abs() < 1e-6 * m && [1.0, 2.0, 5.0, 10.0].contains(&m_round) {
        format_number(v)
    } else {
        String::new()
    }
}

// ---------------------------------------------------------------------------------------
// line plots
// ---------------------------------------------------------------------------------------

/// Writes `plot` as a PNG image of `size = (width, height)` pixels to `path`.
///
/// Axis ranges are chosen automatically from the data (and the reference lines) with a 5%
/// margin; on logarithmic axes only positive values are considered and non-positive points
/// are silently ignored (see [`LinePlot`]). Log axes are labelled at powers of ten (`10⁻³`).
/// Series get distinct colours (and marker shapes) by index; the legend lists every series
/// with a non-empty label and is put into the corner with the least data.
///
/// # Errors
/// [`Error::Output`] if the size is smaller than 200×150 or larger than 16384 pixels, or
/// drawing fails; [`Error::Io`] if the file cannot be created.
pub fn write_line_plot(path: &Path, plot: &LinePlot, size: (u32, u32)) -> Result<()> {
    if size.0 < 200 || size.1 < 150 || size.0 > 16384 || size.1 > 16384 {
        return Err(Error::Output(format!(
            "{}: plot size {}x{} out of range (200x150 to 16384x16384)",
            path.display(),
            size.0,
            size.1
        )));
    }
    ensure_fonts()?;
    check_creatable(path)?;
    let xs = plot
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .chain(plot.vlines.iter().map(|l| l.0));
    let ys = plot
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .chain(plot.hlines.iter().map(|l| l.0));
    let xa = Axis::fit(plot.log_x, xs);
    let ya = Axis::fit(plot.log_y, ys);
    let root = BitMapBackend::new(path, size).into_drawing_area();
    let (x0, x1) = xa.data_range();
    let (y0, y1) = ya.data_range();
    let result = match (plot.log_x, plot.log_y) {
        (false, false) => draw_line_plot(&root, plot, xa, ya, x0..x1, y0..y1),
        (true, false) => draw_line_plot(&root, plot, xa, ya, (x0..x1).log_scale(), y0..y1),
        (false, true) => draw_line_plot(&root, plot, xa, ya, x0..x1, (y0..y1).log_scale()),
        (true, true) => draw_line_plot(
            &root,
            plot,
            xa,
            ya,
            (x0..x1).log_scale(),
            (y0..y1).log_scale(),
        ),
    };
    result
        .and_then(|_| Ok(root.present()?))
        .map_err(draw_err(path))
}

/// Pixel rectangle `[x0, y0, x1, y1]`.
type Rect = [i32; 4];

fn rect_contains(r: &Rect, p: (i32, i32)) -> bool {
    p.0 >= r[0] && p.0 <= r[2] && p.1 >= r[1] && p.1 <= r[3]
}

fn rects_overlap(a: &Rect, b: &Rect) -> bool {
    a[0] <= b[2] && b[0] <= a[2] && a[1] <= b[3] && b[1] <= a[3]
}

fn draw_line_plot<X, Y>(
    root: &Root,
    plot: &LinePlot,
    xa: Axis,
    ya: Axis,
    xr: X,
    yr: Y,
) -> DynResult<()>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    root.fill(&WHITE)?;
    let (w, h) = root.dim_in_pixel();
    let s = (f64::from(w.min(h)) / 600.0).clamp(0.8, 3.0);
    let px = |v: f64| (v * s).round() as i32;
    let tick_font = font(15.0 * s);
    let desc_font = font(18.0 * s);
    let title_font = font(21.0 * s);

    let text_w = |t: &str, f: &TextStyle| {
        root.estimate_text_size(t, f)
            .map(|d| d.0 as i32)
            .unwrap_or(0)
    };
    let y_tick_w = ya
        .sample_labels()
        .iter()
        .map(|l| text_w(l, &tick_font))
        .max()
        .unwrap_or(0);
    let desc_h = px(18.0 * 1.3);
    let y_area = y_tick_w + px(16.0) + if plot.y_label.is_empty() { 0 } else { desc_h };
    let x_area = px(15.0 * 1.3) + px(14.0) + if plot.x_label.is_empty() { 0 } else { desc_h };

    let mut builder = ChartBuilder::on(root);
    builder
        .margin(px(12.0))
        .margin_right(px(22.0))
        .x_label_area_size(x_area)
        .y_label_area_size(y_area);
    if !plot.title.is_empty() {
        builder.caption(&plot.title, title_font.clone());
    }
    let mut chart = builder.build_cartesian_2d(xr, yr)?;

    let xf = |v: &f64| xa.label(*v);
    let yf = |v: &f64| ya.label(*v);
    // Narrow log axes need >= 10 key points for plotters to emit the 2..9 multiples.
    let n_labels = |ax: &Axis, px_len: u32, spacing: f64| {
        if ax.log && ax.narrow_log() {
            12
        } else {
            ((f64::from(px_len) / s) / spacing).clamp(3.0, 12.0) as usize
        }
    };
    let n_x_labels = n_labels(&xa, w, 70.0);
    let n_y_labels = n_labels(&ya, h, 50.0);
    chart
        .configure_mesh()
        .x_desc(plot.x_label.as_str())
        .y_desc(plot.y_label.as_str())
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .x_labels(n_x_labels)
        .y_labels(n_y_labels)
        .label_style(tick_font.clone())
        .axis_desc_style(desc_font.clone())
        .set_all_tick_mark_size(px(5.0))
        .bold_line_style(BLACK.mix(0.16))
        .light_line_style(BLACK.mix(0.06))
        .max_light_lines(4)
        .draw()?;

    let (prx, pry) = chart.plotting_area().get_pixel_range();
    let area: Rect = [prx.start, pry.start, prx.end - 1, pry.end - 1];
    let (xlo, xhi) = xa.data_range();
    let (ylo, yhi) = ya.data_range();
    let grey = RGBColor(70, 70, 70);

    // reference lines with labels; the label boxes are kept free of the legend
    let ref_font = font(14.0 * s);
    let ref_h = px(14.0 * 1.3);
    let mut reserved: Vec<Rect> = Vec::new();
    for (y, label) in plot.hlines.iter().filter(|l| ya.accepts(l.0)) {
        chart.draw_series(DashedLineSeries::new(
            vec![(xlo, *y), (xhi, *y)],
            px(8.0),
            px(5.0),
            grey.stroke_width(px(1.5) as u32),
        ))?;
        let (_, py) = chart.backend_coord(&(xhi, *y));
        let (x1, y1) = (area[2] - px(6.0), py - px(3.0));
        root.draw(&Text::new(
            label.clone(),
            (x1, y1),
            ref_font.clone().pos(Pos::new(HPos::Right, VPos::Bottom)),
        ))?;
        reserved.push([x1 - text_w(label, &ref_font), y1 - ref_h, x1, y1]);
    }
    for (x, label) in plot.vlines.iter().filter(|l| xa.accepts(l.0)) {
        chart.draw_series(DashedLineSeries::new(
            vec![(*x, ylo), (*x, yhi)],
            px(8.0),
            px(5.0),
            grey.stroke_width(px(1.5) as u32),
        ))?;
        let (pxx, _) = chart.backend_coord(&(*x, yhi));
        let (x0, y0) = (pxx + px(5.0), area[1] + px(6.0));
        root.draw(&Text::new(
            label.clone(),
            (x0, y0),
            ref_font.clone().pos(Pos::new(HPos::Left, VPos::Top)),
        ))?;
        reserved.push([x0, y0, x0 + text_w(label, &ref_font), y0 + ref_h]);
    }

    // data
    let line_w = px(2.0).max(1) as u32;
    let marker_r = px(4.0).max(2);
    let mut occupied: Vec<(i32, i32)> = Vec::new(); // pixel samples of the data, for placement
    for (i, series) in plot.series.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let pts: Vec<(f64, f64)> = series
            .points
            .iter()
            .copied()
            .filter(|p| xa.accepts(p.0) && ya.accepts(p.1))
            .collect();
        let pix: Vec<(i32, i32)> = pts.iter().map(|p| chart.backend_coord(p)).collect();
        occupied.extend(&pix);
        let has_line = series.style != SeriesStyle::Points;
        if has_line {
            for seg in pix.windows(2) {
                for k in 1..16 {
                    let t = k as f64 / 16.0;
                    occupied.push((
                        (seg[0].0 as f64 * (1.0 - t) + seg[1].0 as f64 * t) as i32,
                        (seg[0].1 as f64 * (1.0 - t) + seg[1].1 as f64 * t) as i32,
                    ));
                }
            }
        }
        match series.style {
            SeriesStyle::Line | SeriesStyle::LinePoints => {
                chart.draw_series(LineSeries::new(
                    pts.iter().copied(),
                    color.stroke_width(line_w),
                ))?;
            }
            SeriesStyle::Dashed => {
                chart.draw_series(DashedLineSeries::new(
                    pts.iter().copied(),
                    px(10.0),
                    px(6.0),
                    color.stroke_width(line_w),
                ))?;
            }
            SeriesStyle::Points => {}
        }
        if matches!(series.style, SeriesStyle::Points | SeriesStyle::LinePoints) {
            for &p in &pix {
                draw_marker(root, i, p, marker_r, color)?;
            }
        }
    }

    // legend placement: the corner overlapping the least data
    let entries: Vec<(usize, &Series)> = plot
        .series
        .iter()
        .enumerate()
        .filter(|(_, s)| !s.label.is_empty())
        .collect();
    let legend_font = font(15.0 * s);
    let row_h = px(22.0);
    let sample_w = px(36.0);
    let legend_rect: Option<Rect> = if entries.is_empty() {
        None
    } else {
        let tw = entries
            .iter()
            .map(|(_, s)| text_w(&s.label, &legend_font))
            .max()
            .unwrap_or(0);
        let bw = sample_w + tw + px(24.0);
        let bh = row_h * entries.len() as i32 + px(10.0);
        let inset = px(10.0);
        let candidates = [
            [
                area[2] - inset - bw,
                area[1] + inset,
                area[2] - inset,
                area[1] + inset + bh,
            ],
            [
                area[0] + inset,
                area[1] + inset,
                area[0] + inset + bw,
                area[1] + inset + bh,
            ],
            [
                area[2] - inset - bw,
                area[3] - inset - bh,
                area[2] - inset,
                area[3] - inset,
            ],
            [
                area[0] + inset,
                area[3] - inset - bh,
                area[0] + inset + bw,
                area[3] - inset,
            ],
        ];
        candidates
            .iter()
            .min_by_key(|r| {
                occupied.iter().filter(|&&p| rect_contains(r, p)).count()
                    + 100_000 * reserved.iter().filter(|q| rects_overlap(r, q)).count()
            })
            .copied()
    };

    // reference slope triangles (log-log only)
    if xa.log && ya.log && !plot.reference_slopes.is_empty() {
        draw_slope_triangles(root, &chart, plot, xa, ya, area, &occupied, legend_rect, s)?;
    }

    if let (Some(r), false) = (legend_rect, entries.is_empty()) {
        root.draw(&Rectangle::new(
            [(r[0], r[1]), (r[2], r[3])],
            WHITE.mix(0.9).filled(),
        ))?;
        root.draw(&Rectangle::new(
            [(r[0], r[1]), (r[2], r[3])],
            BLACK.mix(0.6).stroke_width(1),
        ))?;
        for (row, (i, series)) in entries.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let cy = r[1] + px(5.0) + row_h * row as i32 + row_h / 2;
            let (lx0, lx1) = (r[0] + px(8.0), r[0] + px(8.0) + sample_w);
            let style = color.stroke_width(line_w);
            match series.style {
                SeriesStyle::Line | SeriesStyle::LinePoints => {
                    root.draw(&PathElement::new(vec![(lx0, cy), (lx1, cy)], style))?;
                }
                SeriesStyle::Dashed => {
                    let d = (lx1 - lx0) / 5;
                    for k in [0, 2, 4] {
                        root.draw(&PathElement::new(
                            vec![(lx0 + k * d, cy), (lx0 + (k + 1) * d, cy)],
                            style,
                        ))?;
                    }
                }
                SeriesStyle::Points => {}
            }
            if matches!(series.style, SeriesStyle::Points | SeriesStyle::LinePoints) {
                draw_marker(root, *i, ((lx0 + lx1) / 2, cy), marker_r, color)?;
            }
            root.draw(&Text::new(
                series.label.clone(),
                (lx1 + px(8.0), cy),
                legend_font.clone().pos(Pos::new(HPos::Left, VPos::Center)),
            ))?;
        }
    }
    Ok(())
}

/// Marker shape by series index: circle, triangle, square, diamond, cross.
fn draw_marker(root: &Root, index: usize, p: (i32, i32), r: i32, color: RGBColor) -> DynResult<()> {
    let fill = color.filled();
    let (x, y) = p;
    match (index / PALETTE.len() + index) % 5 {
        0 => root.draw(&Circle::new(p, r, fill))?,
        1 => root.draw(&Polygon::new(
            vec![(x, y - r - 1), (x - r - 1, y + r), (x + r + 1, y + r)],
            fill,
        ))?,
        2 => root.draw(&Rectangle::new(
            [(x - r + 1, y - r + 1), (x + r - 1, y + r - 1)],
            fill,
        ))?,
        3 => root.draw(&Polygon::new(
            vec![
                (x, y - r - 1),
                (x + r + 1, y),
                (x, y + r + 1),
                (x - r - 1, y),
            ],
            fill,
        ))?,
        _ => {
            let st = color.stroke_width(2);
            root.draw(&PathElement::new(vec![(x - r, y - r), (x + r, y + r)], st))?;
            root.draw(&PathElement::new(vec![(x - r, y + r), (x + r, y - r)], st))?;
        }
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn draw_slope_triangles<X, Y>(
    root: &Root,
    chart: &ChartContext<BitMapBackend, Cartesian2d<X, Y>>,
    plot: &LinePlot,
    xa: Axis,
    ya: Axis,
    area: Rect,
    occupied: &[(i32, i32)],
    legend: Option<Rect>,
    s: f64,
) -> DynResult<()>
where
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>,
{
    let slopes: Vec<&(f64, String)> = plot
        .reference_slopes
        .iter()
        .filter(|r| r.0.is_finite())
        .collect();
    if slopes.is_empty() {
        return Ok(());
    }
    let label_font = font(14.0 * s);
    let (aw, ah) = (f64::from(area[2] - area[0]), f64::from(area[3] - area[1]));
    // normalized slope: dy_n / dx_n
    let ratio = (xa.hi - xa.lo) / (ya.hi - ya.lo);
    // triangle widths and heights in normalized units, plus label widths
    let mut dims = Vec::new();
    for (p, label) in &slopes {
        let mut wn: f64 = 0.15;
        let max_h = 0.3;
        if (p * ratio * wn).abs() > max_h {
            wn = max_h / (p * ratio).abs();
        }
        let hn = p * ratio * wn;
        let lw = root
            .estimate_text_size(label, &label_font)
            .map(|d| d.0)
            .unwrap_or(40) as f64
            / aw;
        dims.push((wn, hn, lw + 12.0 * s / aw));
    }
    let total_w: f64 = dims.iter().map(|d| d.0 + d.2).sum::<f64>() + 0.03 * (dims.len() - 1) as f64;
    let max_h = dims.iter().map(|d| d.1.abs()).fold(0.0, f64::max);
    let (ix, iy) = (0.06, 0.08);
    // candidate origins (lower-left of the group, normalized): LL, LR, UL, UR
    let candidates = [
        (ix, iy),
        (1.0 - ix - total_w, iy),
        (ix, 1.0 - iy - max_h),
        (1.0 - ix - total_w, 1.0 - iy - max_h),
    ];
    let to_px = |nx: f64, ny: f64| (area[0] + (nx * aw) as i32, area[3] - (ny * ah) as i32);
    let score = |(ox, oy): (f64, f64)| {
        let (a, b) = (
            to_px(ox - 0.02, oy + max_h + 0.03),
            to_px(ox + total_w + 0.02, oy - 0.03),
        );
        let r: Rect = [a.0, a.1, b.0, b.1];
        let hits = occupied.iter().filter(|&&p| rect_contains(&r, p)).count();
        hits + if legend.is_some_and(|l| rects_overlap(&l, &r)) {
            1_000_000
        } else {
            0
        }
    };
    let mut best = candidates[0];
    let mut best_score = score(best);
    for &c in &candidates[1..] {
        let sc = score(c);
        if sc < best_score {
            best = c;
            best_score = sc;
        }
    }
    let (mut ox, oy) = best;
    let to_data = |nx: f64, ny: f64| (xa.at_norm(nx), ya.at_norm(ny));
    let ink = RGBColor(40, 40, 40);
    for ((_, label), (wn, hn, lw)) in slopes.iter().zip(&dims) {
        let (x0, x1) = (ox, ox + wn);
        let (y_lo, y_hi) = (oy, oy + hn.abs());
        // positive slope: hypotenuse from lower-left to upper-right; negative: upper-left to lower-right
        let (a, c) = if *hn >= 0.0 {
            ((x0, y_lo), (x1, y_hi))
        } else {
            ((x0, y_hi), (x1, y_lo))
        };
        let corner = if *hn >= 0.0 { (x1, y_lo) } else { (x0, y_lo) };
        let tri: Vec<(i32, i32)> = [a, corner, c]
            .iter()
            .map(|&(nx, ny)| chart.backend_coord(&to_data(nx, ny)))
            .collect();
        root.draw(&Polygon::new(tri.clone(), ink.mix(0.08).filled()))?;
        let mut closed = tri.clone();
        closed.push(tri[0]);
        root.draw(&PathElement::new(
            closed,
            ink.stroke_width((1.5 * s).round().max(1.0) as u32),
        ))?;
        let anchor = chart.backend_coord(&to_data(x1, 0.5 * (y_lo + y_hi)));
        root.draw(&Text::new(
            label.clone(),
            (anchor.0 + (6.0 * s) as i32, anchor.1),
            label_font.clone().pos(Pos::new(HPos::Left, VPos::Center)),
        ))?;
        ox = x1 + lw + 0.03;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// mesh pictures
// ---------------------------------------------------------------------------------------

/// Viridis-like colour map, `t` in `[0, 1]` (clamped); NaN gives grey.
pub fn colormap(t: f64) -> [u8; 3] {
    const V: [[f64; 3]; 9] = [
        [68.0, 1.0, 84.0],
        [71.0, 44.0, 122.0],
        [59.0, 81.0, 139.0],
        [44.0, 113.0, 142.0],
        [33.0, 144.0, 141.0],
        [39.0, 173.0, 129.0],
        [92.0, 200.0, 99.0],
        [170.0, 220.0, 50.0],
        [253.0, 231.0, 37.0],
    ];
    if t.is_nan() {
        return [150, 150, 150];
    }
    let x = t.clamp(0.0, 1.0) * 8.0;
    let i = (x.floor() as usize).min(7);
    let f = x - i as f64;
    let mut c = [0u8; 3];
    for k in 0..3 {
        c[k] = (V[i][k] * (1.0 - f) + V[i + 1][k] * f).round() as u8;
    }
    c
}

/// An RGB raster of the plot area.
struct Raster {
    w: usize,
    h: usize,
    buf: Vec<u8>,
}

impl Raster {
    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let k = 3 * (y as usize * self.w + x as usize);
            self.buf[k..k + 3].copy_from_slice(&c);
        }
    }

    /// Fills a polygon by sampling pixel centres (half-open rule: no gaps, no double cover
    /// between neighbours). Returns the number of pixels set.
    fn fill_polygon(&mut self, poly: &[[f64; 2]], c: [u8; 3]) -> usize {
        let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in poly {
            ymin = ymin.min(p[1]);
            ymax = ymax.max(p[1]);
        }
        let j0 = ((ymin - 0.5).ceil().max(0.0)) as i64;
        let j1 = ((ymax - 0.5).floor().min(self.h as f64 - 1.0)) as i64;
        let mut count = 0;
        let mut xs = [0.0f64; 8];
        for j in j0..=j1 {
            let yc = j as f64 + 0.5;
            let mut n = 0;
            for k in 0..poly.len() {
                let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
                if (a[1] > yc) != (b[1] > yc) && n < xs.len() {
                    xs[n] = a[0] + (yc - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
                    n += 1;
                }
            }
            let xs = &mut xs[..n];
            xs.sort_by(f64::total_cmp);
            for pair in xs.chunks_exact(2) {
                let i0 = ((pair[0] - 0.5).ceil().max(0.0)) as i64;
                // pixel centre x + 0.5 < pair[1]
                let i1 = ((pair[1] - 0.5).ceil() as i64 - 1).min(self.w as i64 - 1);
                for i in i0..=i1 {
                    self.put(i, j, c);
                    count += 1;
                }
            }
        }
        count
    }

    /// Draws a segment with a square brush of `width` pixels (clipped to the raster).
    fn line(&mut self, a: [f64; 2], b: [f64; 2], c: [u8; 3], width: i64) {
        let Some((a, b)) =
            clip_segment(a, b, [-2.0, -2.0, self.w as f64 + 2.0, self.h as f64 + 2.0])
        else {
            return;
        };
        let n = (b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil().max(1.0) as usize;
        let off = (width - 1) / 2;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let x = (a[0] + t * (b[0] - a[0])).floor() as i64;
            let y = (a[1] + t * (b[1] - a[1])).floor() as i64;
            for dy in 0..width {
                for dx in 0..width {
                    self.put(x + dx - off, y + dy - off, c);
                }
            }
        }
    }
}

/// Liang–Barsky clipping of a segment to the box `[x0, y0, x1, y1]`.
fn clip_segment(a: [f64; 2], b: [f64; 2], r: [f64; 4]) -> Option<([f64; 2], [f64; 2])> {
    let d = [b[0] - a[0], b[1] - a[1]];
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-d[0], a[0] - r[0]),
        (d[0], r[2] - a[0]),
        (-d[1], a[1] - r[1]),
        (d[1], r[3] - a[1]),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    Some((
        [a[0] + t0 * d[0], a[1] + t0 * d[1]],
        [a[0] + t1 * d[0], a[1] + t1 * d[1]],
    ))
}

/// Writes a PNG picture of the mesh `pic`, `width_px` pixels wide (200 to 16384).
///
/// The height follows from the aspect ratio of the window (the mesh's bounding box if
/// `pic.window` is `None`) so that the geometry is not distorted; extremely elongated
/// windows are widened in the short direction (centred) to keep the picture at most 4 times
/// as tall as wide and at least 40 pixels tall. Axes show the coordinates. If the cells are
/// coloured by `cell_values`, a colour bar with the value range is drawn on the right.
///
/// # Errors
/// [`Error::Output`] if the width is out of range, a cell refers to a missing point, a
/// point is not finite, `cell_colors`/`cell_values` do not have one entry per cell, the
/// window is empty or not finite, or drawing fails; [`Error::Io`] if the file cannot be
/// created.
pub fn write_mesh_picture(path: &Path, pic: &MeshPicture, width_px: u32) -> Result<()> {
    let err = |m: String| Err(Error::Output(format!("{}: {m}", path.display())));
    if !(200..=16384).contains(&width_px) {
        return err(format!(
            "picture width {width_px} out of range (200 to 16384)"
        ));
    }
    let n = pic.points.len();
    if let Some(i) = pic
        .points
        .iter()
        .position(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        return err(format!("point {i} is not finite: {:?}", pic.points[i]));
    }
    if let Some((c, cell)) = pic
        .cells
        .iter()
        .enumerate()
        .find(|(_, c)| c.iter().any(|&v| v >= n))
    {
        return err(format!(
            "cell {c} refers to a missing point ({cell:?}, {n} points)"
        ));
    }
    if let Some(colors) = pic.cell_colors.filter(|c| c.len() != pic.cells.len()) {
        return err(format!(
            "cell_colors has {} entries for {} cells",
            colors.len(),
            pic.cells.len()
        ));
    }
    if let Some(values) = pic.cell_values.filter(|v| v.len() != pic.cells.len()) {
        return err(format!(
            "cell_values has {} entries for {} cells",
            values.len(),
            pic.cells.len()
        ));
    }
    let (mut lo, mut hi) = match pic.window {
        Some(w) => w,
        None => {
            let mut lo = [f64::INFINITY; 2];
            let mut hi = [f64::NEG_INFINITY; 2];
            let mut add = |p: &[f64; 2]| {
                for k in 0..2 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            };
            if pic.cells.is_empty() {
                pic.points.iter().for_each(&mut add);
            } else {
                pic.cells
                    .iter()
                    .flatten()
                    .for_each(|&v| add(&pic.points[v]));
            }
            (lo, hi)
        }
    };
    if !(lo.iter().chain(&hi).all(|v| v.is_finite()) && lo[0] < hi[0] && lo[1] < hi[1]) {
        return err(format!(
            "empty or invalid window {lo:?}..{hi:?} (no cells or points, or zero extent)"
        ));
    }
    ensure_fonts()?;
    check_creatable(path)?;

    // colour-bar range
    let use_values = pic.cell_colors.is_none() && pic.cell_values.is_some();
    let vrange = pic.cell_values.filter(|_| use_values).map(|v| {
        let (mut a, mut b) = (f64::INFINITY, f64::NEG_INFINITY);
        for &x in v.iter().filter(|x| x.is_finite()) {
            a = a.min(x);
            b = b.max(x);
        }
        if a > b {
            (0.0, 1.0)
        } else if b - a <= 1e-14 * a.abs().max(b.abs()) {
            let d = if a == 0.0 { 0.5 } else { 0.05 * a.abs() };
            (a - d, b + d)
        } else {
            (a, b)
        }
    });

    // layout
    let width = width_px as i32;
    let s = (f64::from(width_px) / 900.0).clamp(0.75, 3.0);
    let px = |v: f64| (v * s).round() as i32;
    let tick_font = font(14.0 * s);
    let title_font = font(19.0 * s);
    let margin = px(10.0);
    let title_h = if pic.title.is_empty() { 0 } else { px(34.0) };
    let ya = Axis {
        log: false,
        lo: lo[1],
        hi: hi[1],
    };
    // label width estimate (the layout is only needed roughly here)
    let est_w = |labels: Vec<String>| {
        labels
            .iter()
            .map(|l| (l.chars().count() as f64 * 8.5 * s) as i32)
            .max()
            .unwrap_or(0)
    };
    let y_area = est_w(ya.sample_labels()) + px(14.0);
    let x_area = px(30.0);
    let cbar_w = match vrange {
        Some((a, b)) => {
            let labels: Vec<String> = nice_ticks(a, b, 6)
                .into_iter()
                .map(|t| {
                    Axis {
                        log: false,
                        lo: a,
                        hi: b,
                    }
                    .label(t)
                })
                .collect();
            px(22.0) + px(12.0) + est_w(labels) + px(16.0)
        }
        None => 0,
    };
    let plot_w = width - 2 * margin - y_area - cbar_w;
    if plot_w < 50 {
        return err(format!("picture width {width_px} too small for the axes"));
    }
    let (max_h, min_h) = (4 * width, 40);
    let mut plot_h = (f64::from(plot_w) * (hi[1] - lo[1]) / (hi[0] - lo[0])).round() as i64;
    if plot_h > i64::from(max_h) {
        plot_h = i64::from(max_h);
        let wx = (hi[1] - lo[1]) * f64::from(plot_w) / plot_h as f64;
        let cx = 0.5 * (lo[0] + hi[0]);
        (lo[0], hi[0]) = (cx - 0.5 * wx, cx + 0.5 * wx);
    } else if plot_h < i64::from(min_h) {
        plot_h = i64::from(min_h);
        let wy = (hi[0] - lo[0]) * plot_h as f64 / f64::from(plot_w);
        let cy = 0.5 * (lo[1] + hi[1]);
        (lo[1], hi[1]) = (cy - 0.5 * wy, cy + 0.5 * wy);
    }
    let plot_h = plot_h as i32;
    let height = title_h + 2 * margin + plot_h + x_area;

    let root = BitMapBackend::new(path, (width_px, height as u32)).into_drawing_area();
    let draw = || -> DynResult<()> {
        root.fill(&WHITE)?;
        let (top, rest) = root.split_vertically(title_h);
        if !pic.title.is_empty() {
            top.draw(&Text::new(
                pic.title.clone(),
                (width / 2, title_h / 2 + px(4.0)),
                title_font.clone().pos(Pos::new(HPos::Center, VPos::Center)),
            ))?;
        }
        let (main, _) = rest.split_horizontally(width - cbar_w);
        let mut chart = ChartBuilder::on(&main)
            .margin(margin)
            .x_label_area_size(x_area)
            .y_label_area_size(y_area)
            .build_cartesian_2d(lo[0]..hi[0], lo[1]..hi[1])?;
        let xa = Axis {
            log: false,
            lo: lo[0],
            hi: hi[0],
        };
        let ya = Axis {
            log: false,
            lo: lo[1],
            hi: hi[1],
        };
        let xf = |v: &f64| xa.label(*v);
        let yf = |v: &f64| ya.label(*v);
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .x_label_formatter(&xf)
            .y_label_formatter(&yf)
            .x_labels((f64::from(plot_w) / (90.0 * s)).clamp(3.0, 12.0) as usize)
            .y_labels((f64::from(plot_h) / (45.0 * s)).clamp(4.0, 12.0) as usize)
            .label_style(tick_font.clone())
            .set_all_tick_mark_size(px(4.0))
            .draw()?;
        let (rx, ry) = chart.plotting_area().get_pixel_range();
        let (pw, ph) = (
            (rx.end - rx.start).max(1) as usize,
            (ry.end - ry.start).max(1) as usize,
        );

        // rasterize the cells
        let mut raster = Raster {
            w: pw,
            h: ph,
            buf: vec![255; 3 * pw * ph],
        };
        let sx = pw as f64 / (hi[0] - lo[0]);
        let sy = ph as f64 / (hi[1] - lo[1]);
        let to_px = |p: [f64; 2]| [(p[0] - lo[0]) * sx, (hi[1] - p[1]) * sy];
        for (c, cell) in pic.cells.iter().enumerate() {
            let poly = [
                to_px(pic.points[cell[0]]),
                to_px(pic.points[cell[1]]),
                to_px(pic.points[cell[3]]),
                to_px(pic.points[cell[2]]),
            ];
            let (mut xmin, mut xmax, mut ymin, mut ymax) = (
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            );
            for p in &poly {
                xmin = xmin.min(p[0]);
                xmax = xmax.max(p[0]);
                ymin = ymin.min(p[1]);
                ymax = ymax.max(p[1]);
            }
            if xmax < 0.0 || ymax < 0.0 || xmin > pw as f64 || ymin > ph as f64 {
                continue;
            }
            let color = match (pic.cell_colors, vrange) {
                (Some(colors), _) => colors[c],
                (None, Some((a, b))) => {
                    colormap((pic.cell_values.map_or(f64::NAN, |v| v[c]) - a) / (b - a))
                }
                (None, None) => [215, 215, 215],
            };
            if raster.fill_polygon(&poly, color) == 0 {
                let cx = 0.25 * poly.iter().map(|p| p[0]).sum::<f64>();
                let cy = 0.25 * poly.iter().map(|p| p[1]).sum::<f64>();
                raster.put(cx.floor() as i64, cy.floor() as i64, color);
            }
        }
        if pic.draw_edges {
            let edge = [45, 45, 45];
            for cell in pic.cells {
                for (a, b) in [(0, 1), (1, 3), (3, 2), (2, 0)] {
                    raster.line(
                        to_px(pic.points[cell[a]]),
                        to_px(pic.points[cell[b]]),
                        edge,
                        1,
                    );
                }
            }
        }
        let overlay_w = px(2.5).max(2) as i64;
        for line in &pic.overlay_polylines {
            for seg in line.windows(2) {
                if seg.iter().all(|p| p[0].is_finite() && p[1].is_finite()) {
                    raster.line(to_px(seg[0]), to_px(seg[1]), [220, 20, 30], overlay_w);
                }
            }
        }
        let element = BitMapElement::with_owned_buffer(
            (rx.start, ry.start),
            (pw as u32, ph as u32),
            raster.buf,
        )
        .ok_or("raster buffer size mismatch")?;
        root.draw(&element)?;
        root.draw(&Rectangle::new(
            [(rx.start - 1, ry.start - 1), (rx.end, ry.end)],
            BLACK.stroke_width(1),
        ))?;

        // colour bar
        if let Some((a, b)) = vrange {
            let bx0 = width - cbar_w + px(6.0);
            let bw = px(22.0) as usize;
            let mut bar = vec![0u8; 3 * bw * ph];
            for j in 0..ph {
                let c = colormap(1.0 - (j as f64 + 0.5) / ph as f64);
                for i in 0..bw {
                    bar[3 * (j * bw + i)..3 * (j * bw + i) + 3].copy_from_slice(&c);
                }
            }
            let bar =
                BitMapElement::with_owned_buffer((bx0, ry.start), (bw as u32, ph as u32), bar)
                    .ok_or("colour bar buffer size mismatch")?;
            root.draw(&bar)?;
            let bx1 = bx0 + bw as i32;
            root.draw(&Rectangle::new(
                [(bx0 - 1, ry.start - 1), (bx1, ry.end)],
                BLACK.stroke_width(1),
            ))?;
            let cax = Axis {
                log: false,
                lo: a,
                hi: b,
            };
            for t in nice_ticks(a, b, (ph / (45.0 * s) as usize).clamp(2, 8)) {
                let y = ry.end - 1 - ((t - a) / (b - a) * (ph as f64 - 1.0)).round() as i32;
                root.draw(&PathElement::new(
                    vec![(bx1, y), (bx1 + px(5.0), y)],
                    BLACK.stroke_width(1),
                ))?;
                root.draw(&Text::new(
                    cax.label(t),
                    (bx1 + px(8.0), y),
                    tick_font.clone().pos(Pos::new(HPos::Left, VPos::Center)),
                ))?;
            }
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(draw_err(path))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn out_dir() -> PathBuf {
        let d = std::env::temp_dir().join(format!("eulerfsi_plot_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn assert_png(path: &Path, min_bytes: u64) {
        let bytes = std::fs::read(path).unwrap();
        assert_eq!(
            &bytes[..8],
            b"\x89PNG\r\n\x1a\n",
            "{} is not a PNG",
            path.display()
        );
        assert!(
            bytes.len() as u64 >= min_bytes,
            "{} is only {} bytes",
            path.display(),
            bytes.len()
        );
    }

    /// Width and height from the PNG header.
    fn png_size(path: &Path) -> (u32, u32) {
        let b = std::fs::read(path).unwrap();
        let be = |k: usize| u32::from_be_bytes([b[k], b[k + 1], b[k + 2], b[k + 3]]);
        (be(16), be(20))
    }

    #[test]
    fn log_log_convergence_plot() {
        let path = out_dir().join("convergence.png");
        let h: Vec<f64> = (0..6).map(|k| 0.1 / 2f64.powi(k)).collect();
        let plot = LinePlot {
            title: "Convergence of the drag".into(),
            x_label: "h".into(),
            y_label: "|J(u) − J(u_h)|".into(),
            log_x: true,
            log_y: true,
            series: vec![
                Series {
                    label: "drag".into(),
                    points: h.iter().map(|&h| (h, 3.0 * h * h)).collect(),
                    style: SeriesStyle::LinePoints,
                },
                Series {
                    label: "lift".into(),
                    points: h.iter().map(|&h| (h, 0.5 * h)).collect(),
                    style: SeriesStyle::LinePoints,
                },
                Series {
                    label: "estimate".into(),
                    // a zero and a negative value are ignored on the log axis
                    points: h
                        .iter()
                        .map(|&h| (h, 2.5 * h * h))
                        .chain([(0.05, 0.0), (0.02, -1.0)])
                        .collect(),
                    style: SeriesStyle::Dashed,
                },
            ],
            reference_slopes: vec![(1.0, "O(h)".into()), (2.0, "O(h²)".into())],
            ..Default::default()
        };
        write_line_plot(&path, &plot, (800, 600)).unwrap();
        assert_png(&path, 15_000);
        assert_eq!(png_size(&path), (800, 600));
    }

    #[test]
    fn time_series_with_reference_lines() {
        let path = out_dir().join("timeseries.png");
        let t: Vec<f64> = (0..=400).map(|k| k as f64 * 0.01).collect();
        let plot = LinePlot {
            title: "Lift over time".into(),
            x_label: "t [s]".into(),
            y_label: "lift [N]".into(),
            series: vec![
                Series {
                    label: "lift".into(),
                    points: t
                        .iter()
                        .map(|&t| (t, 0.6 * (8.0 * t).sin() * (1.0 - (-t).exp())))
                        .collect(),
                    style: SeriesStyle::Line,
                },
                Series {
                    label: "samples".into(),
                    points: t
                        .iter()
                        .step_by(20)
                        .map(|&t| (t, 0.5 * (8.0 * t).sin()))
                        .collect(),
                    style: SeriesStyle::Points,
                },
                Series {
                    label: String::new(),
                    points: vec![
                        (0.0, f64::NAN),
                        (1.0, -0.2),
                        (2.0, f64::INFINITY),
                        (3.0, -0.1),
                    ],
                    style: SeriesStyle::Dashed,
                },
            ],
            hlines: vec![(0.5, "reference 0.5".into())],
            vlines: vec![(2.5, "contact".into())],
            ..Default::default()
        };
        write_line_plot(&path, &plot, (900, 500)).unwrap();
        assert_png(&path, 15_000);
        // semi-log plot with an empty series and a narrow range
        let path = out_dir().join("semilog.png");
        let plot = LinePlot {
            title: "Newton residual".into(),
            x_label: "iteration".into(),
            y_label: "residual".into(),
            log_y: true,
            series: vec![
                Series {
                    label: "cycle 0".into(),
                    points: (0..8)
                        .map(|k| (k as f64, 10f64.powf(-1.5 * k as f64)))
                        .collect(),
                    style: SeriesStyle::LinePoints,
                },
                Series {
                    label: "empty".into(),
                    points: vec![],
                    style: SeriesStyle::Line,
                },
            ],
            ..Default::default()
        };
        write_line_plot(&path, &plot, (600, 450)).unwrap();
        assert_png(&path, 8_000);
        let path = out_dir().join("narrow.png");
        let plot = LinePlot {
            title: "narrow log range".into(),
            log_x: true,
            log_y: true,
            series: vec![Series {
                label: "a".into(),
                points: vec![(2.0, 3.0), (5.0, 7.0)],
                style: SeriesStyle::LinePoints,
            }],
            ..Default::default()
        };
        write_line_plot(&path, &plot, (400, 300)).unwrap();
        assert_png(&path, 3_000);
    }

    #[test]
    fn line_plot_errors() {
        let plot = LinePlot::default();
        assert!(matches!(
            write_line_plot(&out_dir().join("tiny.png"), &plot, (10, 10)),
            Err(Error::Output(_))
        ));
        assert!(matches!(
            write_line_plot(&out_dir().join("no/such/dir.png"), &plot, (400, 300)),
            Err(Error::Io { .. })
        ));
        // an empty plot still renders
        let path = out_dir().join("empty.png");
        write_line_plot(&path, &plot, (400, 300)).unwrap();
        assert_png(&path, 1_000);
    }

    /// A channel mesh `nx x ny` of [0, 2.2] x [0, 0.41], slightly distorted.
    fn channel(nx: usize, ny: usize) -> (Vec<[f64; 2]>, Vec<[usize; 4]>) {
        let mut points = Vec::with_capacity((nx + 1) * (ny + 1));
        for j in 0..=ny {
            for i in 0..=nx {
                let (x, y) = (2.2 * i as f64 / nx as f64, 0.41 * j as f64 / ny as f64);
                let bump = 0.02 * (3.0 * x).sin() * (std::f64::consts::PI * y / 0.41).sin();
                points.push([x, y + bump]);
            }
        }
        let mut cells = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let v = j * (nx + 1) + i;
                cells.push([v, v + 1, v + nx + 1, v + nx + 2]);
            }
        }
        (points, cells)
    }

    #[test]
    fn mesh_picture_with_values_edges_and_overlay() {
        let (points, cells) = channel(44, 8);
        let values: Vec<f64> = cells
            .iter()
            .map(|c| {
                let p = points[c[0]];
                (p[0] - 0.2).hypot(p[1] - 0.2)
            })
            .collect();
        let circle: Vec<[f64; 2]> = (0..=64)
            .map(|k| {
                let a = k as f64 / 64.0 * std::f64::consts::TAU;
                [0.2 + 0.05 * a.cos(), 0.2 + 0.05 * a.sin()]
            })
            .collect();
        let pic = MeshPicture {
            points: &points,
            cells: &cells,
            cell_colors: None,
            cell_values: Some(&values),
            draw_edges: true,
            window: None,
            title: "distance to the cylinder centre".into(),
            overlay_polylines: vec![circle],
        };
        let path = out_dir().join("mesh_values.png");
        write_mesh_picture(&path, &pic, 1000).unwrap();
        assert_png(&path, 20_000);
        let (w, h) = png_size(&path);
        assert_eq!(w, 1000);
        assert!(
            h > 200 && h < 400,
            "height {h} should follow the 2.2 x 0.41 aspect"
        );

        // zoom with explicit colours, no edges
        let colors: Vec<[u8; 3]> = cells
            .iter()
            .enumerate()
            .map(|(i, _)| {
                if i % 2 == 0 {
                    [200, 60, 60]
                } else {
                    [60, 60, 200]
                }
            })
            .collect();
        let pic = MeshPicture {
            cell_colors: Some(&colors),
            draw_edges: false,
            window: Some(([0.0, 0.0], [0.5, 0.41])),
            title: String::new(),
            ..pic
        };
        let path = out_dir().join("mesh_zoom.png");
        write_mesh_picture(&path, &pic, 600).unwrap();
        assert_png(&path, 5_000);
        let (w, h) = png_size(&path);
        assert_eq!(w, 600);
        assert!(h > 400, "zoom box is nearly square, height {h}");
    }

    #[test]
    fn mesh_picture_errors() {
        let (points, cells) = channel(4, 2);
        let short = [1.0; 3];
        let base = MeshPicture {
            points: &points,
            cells: &cells,
            cell_colors: None,
            cell_values: None,
            draw_edges: true,
            window: None,
            title: String::new(),
            overlay_polylines: vec![],
        };
        let path = out_dir().join("bad_mesh.png");
        let e = write_mesh_picture(
            &path,
            &MeshPicture {
                cell_values: Some(&short),
                ..base.clone()
            },
            400,
        )
        .unwrap_err();
        assert!(
            matches!(&e, Error::Output(m) if m.contains("cell_values")),
            "{e}"
        );
        let bad = [[0, 1, 2, 99]];
        assert!(write_mesh_picture(
            &path,
            &MeshPicture {
                cells: &bad,
                ..base.clone()
            },
            400
        )
        .is_err());
        assert!(write_mesh_picture(
            &path,
            &MeshPicture {
                window: Some(([0.0, 0.0], [0.0, 1.0])),
                ..base.clone()
            },
            400
        )
        .is_err());
        assert!(write_mesh_picture(&path, &base, 50).is_err());
        // constant values and no title still work
        let constant = vec![2.0; cells.len()];
        write_mesh_picture(
            &path,
            &MeshPicture {
                cell_values: Some(&constant),
                ..base
            },
            400,
        )
        .unwrap();
        assert_png(&path, 1_000);
    }

    #[test]
    fn large_mesh_is_fast_and_has_no_holes() {
        // 2e5 cells, locally refined in x so that many cells are narrower than a pixel
        let (nx, ny) = (1000, 200);
        let mut points = Vec::with_capacity((nx + 1) * (ny + 1));
        for j in 0..=ny {
            for i in 0..=nx {
                let s = i as f64 / nx as f64;
                points.push([2.2 * s.powi(3), 0.41 * j as f64 / ny as f64]);
            }
        }
        let mut cells = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let v = j * (nx + 1) + i;
                cells.push([v, v + 1, v + nx + 1, v + nx + 2]);
            }
        }
        let values: Vec<f64> = cells
            .iter()
            .map(|c| points[c[0]][0].sin() + points[c[0]][1])
            .collect();
        let pic = MeshPicture {
            points: &points,
            cells: &cells,
            cell_colors: None,
            cell_values: Some(&values),
            draw_edges: false,
            window: None,
            title: "200000 cells".into(),
            overlay_polylines: vec![],
        };
        let path = out_dir().join("mesh_large.png");
        let start = std::time::Instant::now();
        write_mesh_picture(&path, &pic, 1200).unwrap();
        let elapsed = start.elapsed().as_secs_f64();
        assert!(elapsed < 5.0, "took {elapsed} s");
        assert_png(&path, 10_000);

        // the raster itself covers every pixel of a mesh that fills the window
        let mut raster = Raster {
            w: 300,
            h: 60,
            buf: vec![255; 3 * 300 * 60],
        };
        let (sx, sy) = (300.0 / 2.2, 60.0 / 0.41);
        for c in &cells {
            let p = |k: usize| [points[c[k]][0] * sx, (0.41 - points[c[k]][1]) * sy];
            let poly = [p(0), p(1), p(3), p(2)];
            if raster.fill_polygon(&poly, [0, 0, 0]) == 0 {
                let cx = 0.25 * poly.iter().map(|q| q[0]).sum::<f64>();
                let cy = 0.25 * poly.iter().map(|q| q[1]).sum::<f64>();
                raster.put(cx.floor() as i64, cy.floor() as i64, [0, 0, 0]);
            }
        }
        assert!(
            raster.buf.iter().all(|&b| b == 0),
            "holes in the rasterized mesh"
        );
    }

    #[test]
    fn tick_labels() {
        assert_eq!(log_label(1e-3, false), "10⁻³");
        assert_eq!(log_label(100.0, false), "10²");
        assert_eq!(log_label(2e-3, false), "");
        assert_eq!(log_label(2e-3, true), "0.002");
        assert_eq!(log_label(3e-3, true), "");
        assert_eq!(format_number(0.30000000000000004), "0.3");
        assert_eq!(format_number(-1.5e-5), "-1.5e-5");
        assert_eq!(format_number(250000.0), "2.5e5");
        assert_eq!(
            nice_ticks(0.0, 1.0, 5),
            vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]
        );
        let a = Axis::fit(true, [2.0, 5.0].into_iter());
        assert!(a.lo <= 0.0 && a.hi > 5f64.log10(), "{a:?}");
        assert_eq!(colormap(0.0), [68, 1, 84]);
        assert_eq!(colormap(1.0), [253, 231, 37]);
    }
}

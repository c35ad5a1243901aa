//! What every figure shares: the figure type, the greyscale-safe styles,
//! clipping to the view window, and the one plotters renderer all figure
//! kinds go through.
//!
//! Rendering: each figure is described as [`Panel`]s of [`Series`] in data
//! coordinates; [`render`] clips every series to its panel's window (in
//! log₁₀ coordinates on a log axis), drops non-finite points (a gap, never a
//! `NaN` in the SVG), draws it with plotters' SVG backend (no fonts needed:
//! text is left to the viewer, laid out with plotters' built-in estimate)
//! and records per series how many points and polylines it drew.
//!
//! Greyscale: every series has its own colour from a palette ordered by
//! luminance (dark first) *and* its own dash pattern or marker shape, so a
//! figure stays readable printed in black and white. Dash patterns are SVG
//! `stroke-dasharray` attributes added after rendering (plotters' SVG
//! backend has none); series are told apart in the SVG by their unique
//! colour, which is what the tests count.

use std::fmt::Write as _;

use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use serde::Serialize;

use crate::error::{Error, Result};

/// Figure size, px: readable at 800 × 500.
pub const WIDTH: u32 = 800;
pub const HEIGHT: u32 = 500;

/// One rendered figure.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Figure {
    /// File stem, e.g. `sensitivity` (written as `sensitivity.svg`).
    pub name: String,
    /// Title drawn above the figure.
    pub title: String,
    /// The SVG document.
    pub svg: String,
    /// What each panel shows.
    pub panels: Vec<PanelInfo>,
    /// Things the figure could not show (e.g. a prototype fit that failed).
    pub warnings: Vec<String>,
}

impl Figure {
    /// All series of all panels.
    pub fn series(&self) -> impl Iterator<Item = &SeriesInfo> {
        self.panels.iter().flat_map(|p| p.series.iter())
    }
}

/// One panel's axes and series.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PanelInfo {
    pub x_label: String,
    pub y_label: String,
    /// View window [min, max] in data units (what the axes show).
    pub x_range: [f64; 2],
    pub y_range: [f64; 2],
    pub x_log: bool,
    pub y_log: bool,
    pub series: Vec<SeriesInfo>,
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SeriesKind {
    /// Polylines (`<polyline>`); `segments` of them, `points` vertices in all.
    Line,
    /// One marker per point: `<circle>` for [`Mark::Circle`], `<polygon>`
    /// for triangles and diamonds, `<rect>` for squares.
    Markers,
    /// A filled region (`<polygon>`).
    Area,
}

/// What was drawn for one series (after clipping).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeriesInfo {
    /// Legend text (empty when the series is not in the legend).
    pub label: String,
    pub kind: SeriesKind,
    /// Marker shape for `markers` series.
    pub mark: Option<Mark>,
    /// `#RRGGBB`, unique within the figure.
    pub colour: String,
    /// SVG dash pattern, if dashed.
    pub dash: Option<String>,
    /// Vertices (lines, areas) or markers drawn inside the window.
    pub points: usize,
    /// Separate polylines (lines), after clipping and gaps.
    pub segments: usize,
    /// Input points dropped as non-finite.
    pub non_finite: usize,
    /// [x_min, x_max, y_min, y_max] of the drawn points, data units.
    pub bounds: Option<[f64; 4]>,
    /// Whether the series has a legend entry.
    pub in_legend: bool,
}

/// Marker shapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mark {
    Circle,
    Triangle,
    Square,
    Diamond,
}

/// Data colours ordered by luminance, dark to light (Okabe–Ito, which also
/// survives colour blindness); each gets a different dash pattern.
const PALETTE: [(u8, u8, u8); 7] = [
    (0x11, 0x11, 0x11), // near-black (pure black is plotters' axis colour)
    (0x00, 0x72, 0xB2), // blue
    (0xD5, 0x5E, 0x00), // vermilion
    (0x00, 0x9E, 0x73), // bluish green
    (0xCC, 0x79, 0xA7), // reddish purple
    (0x56, 0xB4, 0xE9), // sky blue
    (0xE6, 0x9F, 0x00), // orange
];
/// Dash patterns, px (none = solid).
const DASHES: [Option<&str>; 6] = [
    None,
    Some("9 4"),
    Some("2 3"),
    Some("10 3 2 3"),
    Some("5 5"),
    Some("14 4 2 4 2 4"),
];

/// A line or marker style.
#[derive(Debug, Clone, PartialEq)]
pub struct Style {
    pub colour: RGBColor,
    pub dash: Option<String>,
    pub width: u32,
}

/// Hands out unique colours: palette entry k with the k-th dash pattern,
/// greys for reference lines; a colour already used is nudged by one unit
/// so that every series stays identifiable in the SVG.
#[derive(Debug, Default)]
pub struct Styles {
    used: Vec<(u8, u8, u8)>,
    next: usize,
}

impl Styles {
    /// `c`, or the first unused colour after it in blue, then green
    /// (2¹⁶ candidates at most: a figure never holds that many series, and
    /// past them the colour is reused rather than searched for ever).
    fn unique(&mut self, c: (u8, u8, u8)) -> RGBColor {
        let pick = (0..=u16::MAX)
            .map(|k| {
                let [hi, lo] = k.to_be_bytes();
                (c.0, c.1.wrapping_add(hi), c.2.wrapping_add(lo))
            })
            .find(|x| !self.used.contains(x))
            .unwrap_or(c);
        self.used.push(pick);
        RGBColor(pick.0, pick.1, pick.2)
    }

    /// The next data style: colours darkest first, each with its own dash.
    pub fn data(&mut self) -> Style {
        let k = self.next;
        self.next += 1;
        Style {
            colour: self.unique(PALETTE[k % PALETTE.len()]),
            dash: DASHES[k % DASHES.len()].map(str::to_string),
            width: 2,
        }
    }

    /// A thin grey reference line (guides, unit circle, bandwidths).
    pub fn reference(&mut self, level: u8, dash: Option<&str>) -> Style {
        Style {
            colour: self.unique((level, level, level)),
            dash: dash.map(str::to_string),
            width: 1,
        }
    }

    /// A specific colour (e.g. a marker in a series' colour family).
    pub fn fixed(&mut self, rgb: (u8, u8, u8), dash: Option<&str>, width: u32) -> Style {
        Style {
            colour: self.unique(rgb),
            dash: dash.map(str::to_string),
            width,
        }
    }
}

/// What to draw.
#[derive(Debug, Clone)]
pub enum Shape {
    Line,
    Markers {
        mark: Mark,
        size: u32,
        filled: bool,
    },
    /// Filled polygon, with opacity 0..1.
    Area {
        opacity: f64,
    },
}

/// One series in data coordinates.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text; `None` keeps it out of the legend.
    pub label: Option<String>,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
    pub shape: Shape,
}

impl Series {
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>, style: Style) -> Self {
        Series {
            label: Some(label.into()),
            points,
            style,
            shape: Shape::Line,
        }
    }
    pub fn unlabelled_line(points: Vec<(f64, f64)>, style: Style) -> Self {
        Series {
            label: None,
            points,
            style,
            shape: Shape::Line,
        }
    }
    pub fn markers(
        label: impl Into<String>,
        points: Vec<(f64, f64)>,
        style: Style,
        mark: Mark,
        size: u32,
    ) -> Self {
        Series {
            label: Some(label.into()),
            points,
            style,
            shape: Shape::Markers {
                mark,
                size,
                filled: true,
            },
        }
    }
}

/// A text label at a data point, offset in px.
#[derive(Debug, Clone)]
pub struct Note {
    pub at: (f64, f64),
    pub offset: (i32, i32),
    pub text: String,
    pub anchor_right: bool,
}

/// One axis: label with units, window, scale.
#[derive(Debug, Clone)]
pub struct Axis {
    pub label: String,
    pub range: [f64; 2],
    pub log: bool,
}

impl Axis {
    pub fn linear(label: impl Into<String>, range: [f64; 2]) -> Self {
        Axis {
            label: label.into(),
            range,
            log: false,
        }
    }
    pub fn log(label: impl Into<String>, range: [f64; 2]) -> Self {
        Axis {
            label: label.into(),
            range,
            log: true,
        }
    }
    fn to_view(&self, v: f64) -> f64 {
        if self.log {
            if v > 0.0 {
                v.log10()
            } else {
                f64::NAN
            }
        } else {
            v
        }
    }
    fn view_to_data(&self, v: f64) -> f64 {
        if self.log {
            10f64.powf(v)
        } else {
            v
        }
    }
    fn validate(&self, field: &str) -> Result<()> {
        let [a, b] = self.range;
        if !(a.is_finite() && b.is_finite() && b > a) || (self.log && a <= 0.0) {
            return Err(Error::invalid(
                field,
                format!(
                    "axis range [{a}, {b}] is empty or not finite{}",
                    if self.log {
                        " (or not positive on a log axis)"
                    } else {
                        ""
                    }
                ),
            ));
        }
        Ok(())
    }
}

/// One chart.
#[derive(Debug, Clone)]
pub struct Panel {
    pub caption: Option<String>,
    pub x: Axis,
    pub y: Axis,
    pub series: Vec<Series>,
    pub notes: Vec<Note>,
    /// Widen the shorter axis so one unit is the same length on both (for
    /// the Nyquist plot: circles stay round).
    pub equal_aspect: bool,
}

// ------------------------------------------------------------------ helpers

/// 20 log₁₀ x.
pub fn db(x: f64) -> f64 {
    20.0 * x.log10()
}

/// `n` log-spaced frequencies on [a, b] (a, b > 0).
pub fn logspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    let (la, lb) = (a.log10(), b.log10());
    let n = n.max(2);
    (0..n)
        .map(|k| 10f64.powf(la + (lb - la) * k as f64 / (n - 1) as f64))
        .collect()
}

/// `v` rounded to 7 significant digits (keeps the saved figure data small;
/// far below a pixel).
pub fn sig(v: f64) -> f64 {
    if v.is_finite() && v != 0.0 {
        format!("{v:.6e}").parse().unwrap_or(v)
    } else {
        v
    }
}

/// Powers of ten enclosing [lo, hi] (both > 0).
pub fn decades(lo: f64, hi: f64) -> [f64; 2] {
    [
        10f64.powf(lo.log10().floor()),
        10f64.powf(hi.log10().ceil()),
    ]
}

/// Finite min and max of some values.
pub fn finite_range(values: impl IntoIterator<Item = f64>) -> Option<[f64; 2]> {
    let mut r: Option<[f64; 2]> = None;
    for v in values.into_iter().filter(|v| v.is_finite()) {
        r = Some(match r {
            None => [v, v],
            Some([a, b]) => [a.min(v), b.max(v)],
        });
    }
    r
}

/// [a, b] widened by a fraction of its span (or ±1 when empty).
pub fn pad(r: [f64; 2], frac: f64) -> [f64; 2] {
    let span = r[1] - r[0];
    if span > 0.0 {
        [r[0] - frac * span, r[1] + frac * span]
    } else {
        let m = r[0].abs().max(1.0) * 0.1;
        [r[0] - m, r[1] + m]
    }
}

/// A compact number for labels (4 significant digits).
pub fn num(v: f64) -> String {
    if !v.is_finite() {
        return "n/a".into();
    }
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        format!("{v:.3e}")
    } else {
        let digits = if a == 0.0 {
            0
        } else {
            (3 - a.log10().floor() as i32).clamp(0, 6) as usize
        };
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    }
}

/// Tick label of a log axis: powers of ten as 0.01 … 1000 (1eN beyond),
/// other ticks (narrow ranges) as plain numbers.
fn log_tick(v: f64) -> String {
    let e = v.log10();
    if (e - e.round()).abs() < 1e-6 {
        let e = e.round() as i32;
        if (-3..=4).contains(&e) {
            num(10f64.powi(e))
        } else {
            format!("1e{e}")
        }
    } else {
        num(v)
    }
}

fn lin_tick(v: f64) -> String {
    num(if v.abs() < 1e-12 { 0.0 } else { v })
}

/// Clips a polyline to the window (Liang–Barsky per segment, in view
/// coordinates, i.e. log₁₀ on a log axis). Non-finite points end a piece.
/// Returns the pieces (each ≥ 2 points) and the number of non-finite inputs.
fn clip_polyline(pts: &[(f64, f64)], x: &Axis, y: &Axis) -> (Vec<Vec<(f64, f64)>>, usize) {
    let (x0, x1) = (x.to_view(x.range[0]), x.to_view(x.range[1]));
    let (y0, y1) = (y.to_view(y.range[0]), y.to_view(y.range[1]));
    let mut pieces: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let mut bad = 0;
    let mut prev: Option<(f64, f64)> = None;
    let flush = |cur: &mut Vec<(f64, f64)>, pieces: &mut Vec<Vec<(f64, f64)>>| {
        if cur.len() >= 2 {
            pieces.push(std::mem::take(cur));
        } else {
            cur.clear();
        }
    };
    for &(px, py) in pts {
        let v = (x.to_view(px), y.to_view(py));
        if !(v.0.is_finite() && v.1.is_finite()) {
            bad += 1;
            flush(&mut cur, &mut pieces);
            prev = None;
            continue;
        }
        let Some(p) = prev else {
            prev = Some(v);
            if v.0 >= x0 && v.0 <= x1 && v.1 >= y0 && v.1 <= y1 {
                cur.push(v);
            }
            continue;
        };
        prev = Some(v);
        // Liang–Barsky on p → v.
        let (dx, dy) = (v.0 - p.0, v.1 - p.1);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        let mut visible = true;
        for (pk, qk) in [
            (-dx, p.0 - x0),
            (dx, x1 - p.0),
            (-dy, p.1 - y0),
            (dy, y1 - p.1),
        ] {
            if pk == 0.0 {
                if qk < 0.0 {
                    visible = false;
                    break;
                }
            } else {
                let r = qk / pk;
                if pk < 0.0 {
                    t0 = t0.max(r);
                } else {
                    t1 = t1.min(r);
                }
                if t0 > t1 {
                    visible = false;
                    break;
                }
            }
        }
        if !visible {
            flush(&mut cur, &mut pieces);
            continue;
        }
        let a = (p.0 + t0 * dx, p.1 + t0 * dy);
        let b = (p.0 + t1 * dx, p.1 + t1 * dy);
        if t0 > 0.0 {
            // Entering the window: a new piece.
            flush(&mut cur, &mut pieces);
            cur.push(a);
        } else if cur.is_empty() {
            cur.push(a);
        }
        cur.push(b);
        if t1 < 1.0 {
            flush(&mut cur, &mut pieces);
        }
    }
    flush(&mut cur, &mut pieces);
    let back = |pc: Vec<(f64, f64)>| {
        pc.into_iter()
            .map(|(a, b)| (x.view_to_data(a), y.view_to_data(b)))
            .collect::<Vec<_>>()
    };
    (pieces.into_iter().map(back).collect(), bad)
}

/// Points inside the window (markers), and the number of non-finite ones.
fn clip_points(pts: &[(f64, f64)], x: &Axis, y: &Axis) -> (Vec<(f64, f64)>, usize) {
    let mut bad = 0;
    let inside = pts
        .iter()
        .copied()
        .filter(|&(px, py)| {
            let v = (x.to_view(px), y.to_view(py));
            if !(v.0.is_finite() && v.1.is_finite()) {
                bad += 1;
                return false;
            }
            px >= x.range[0] && px <= x.range[1] && py >= y.range[0] && py <= y.range[1]
        })
        .collect();
    (inside, bad)
}

/// Clips a polygon to the window (Sutherland–Hodgman, view coordinates).
fn clip_polygon(pts: &[(f64, f64)], x: &Axis, y: &Axis) -> (Vec<(f64, f64)>, usize) {
    let bad = pts
        .iter()
        .filter(|&&(a, b)| !(x.to_view(a).is_finite() && y.to_view(b).is_finite()))
        .count();
    let mut poly: Vec<(f64, f64)> = pts
        .iter()
        .map(|&(a, b)| (x.to_view(a), y.to_view(b)))
        .filter(|v| v.0.is_finite() && v.1.is_finite())
        .collect();
    let (x0, x1) = (x.to_view(x.range[0]), x.to_view(x.range[1]));
    let (y0, y1) = (y.to_view(y.range[0]), y.to_view(y.range[1]));
    // (axis 0 = x, 1 = y; keep >= bound if lower else <= bound)
    for (axis, bound, lower) in [(0, x0, true), (0, x1, false), (1, y0, true), (1, y1, false)] {
        if poly.is_empty() {
            break;
        }
        let get = |p: (f64, f64)| if axis == 0 { p.0 } else { p.1 };
        let inside = |p: (f64, f64)| {
            if lower {
                get(p) >= bound
            } else {
                get(p) <= bound
            }
        };
        let mut out = Vec::with_capacity(poly.len() + 4);
        for i in 0..poly.len() {
            let cur = poly[i];
            let prv = poly[(i + poly.len() - 1) % poly.len()];
            let cross = |a: (f64, f64), b: (f64, f64)| {
                let t = (bound - get(a)) / (get(b) - get(a));
                (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
            };
            match (inside(prv), inside(cur)) {
                (true, true) => out.push(cur),
                (true, false) => out.push(cross(prv, cur)),
                (false, true) => {
                    out.push(cross(prv, cur));
                    out.push(cur);
                }
                (false, false) => {}
            }
        }
        poly = out;
    }
    let poly = poly
        .into_iter()
        .map(|(a, b)| (x.view_to_data(a), y.view_to_data(b)))
        .collect();
    (poly, bad)
}

fn bounds(pts: impl IntoIterator<Item = (f64, f64)>) -> Option<[f64; 4]> {
    let mut b: Option<[f64; 4]> = None;
    for (x, y) in pts {
        b = Some(match b {
            None => [x, x, y, y],
            Some([a, c, d, e]) => [a.min(x), c.max(x), d.min(y), e.max(y)],
        });
    }
    b
}

fn hex(c: RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

fn plot_error(e: impl std::fmt::Display) -> Error {
    Error::numerical("plot rendering", e.to_string())
}

// ------------------------------------------------------------------ render

const FONT: &str = "sans-serif";

/// Legend row height and column layout, px.
const LEGEND_ROW: i32 = 18;

/// Renders panels laid out in `rows` × `cols` into one SVG figure, with one
/// legend for all of them in a strip below (never over the data).
pub fn render(
    name: &str,
    title: &str,
    panels: Vec<Panel>,
    rows: usize,
    cols: usize,
    warnings: Vec<String>,
) -> Result<Figure> {
    for (i, p) in panels.iter().enumerate() {
        p.x.validate(&format!("panels[{i}].x"))?;
        p.y.validate(&format!("panels[{i}].y"))?;
    }
    let entries: Vec<&Series> = panels
        .iter()
        .flat_map(|p| p.series.iter())
        .filter(|s| s.label.is_some())
        .collect();
    let longest = entries
        .iter()
        .filter_map(|s| s.label.as_ref())
        .map(|l| l.chars().count())
        .max()
        .unwrap_or(0);
    let legend_cols: usize = if longest > 54 { 1 } else { 2 };
    let mut svg = String::new();
    let mut infos = Vec::with_capacity(panels.len());
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let root = root.titled(title, (FONT, 19)).map_err(plot_error)?;
        let (_, h) = root.dim_in_pixel();
        // Rows needed if every labelled series is drawn (an upper bound).
        let legend_rows = entries.len().div_ceil(legend_cols) as i32;
        let legend_h = if legend_rows == 0 {
            0
        } else {
            legend_rows * LEGEND_ROW + 10
        };
        let (top, bottom) = root.split_vertically(h as i32 - legend_h);
        let areas = top.split_evenly((rows.max(1), cols.max(1)));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            infos.push(draw_panel_any(area, panel)?);
        }
        // Legend: the drawn, labelled series in order, column-major rows.
        let drawn: Vec<(&Series, &SeriesInfo)> = panels
            .iter()
            .zip(&infos)
            .flat_map(|(p, i)| p.series.iter().zip(i.series.iter()))
            .filter(|(_, i)| i.in_legend)
            .collect();
        let (w, _) = bottom.dim_in_pixel();
        let col_w = w as i32 / legend_cols as i32;
        for (k, (s, _)) in drawn.iter().enumerate() {
            let (r, c) = ((k / legend_cols) as i32, (k % legend_cols) as i32);
            let x = 70 + c * col_w;
            let y = 6 + r * LEGEND_ROW + LEGEND_ROW / 2;
            legend_entry(&bottom, s, (x, y))?;
        }
        root.present().map_err(plot_error)?;
    }
    let svg = add_dashes(&svg, &infos);
    if svg.contains("NaN") || svg.contains("inf\"") {
        return Err(Error::numerical(
            "plot rendering",
            format!("figure {name} contains a non-finite coordinate"),
        ));
    }
    Ok(Figure {
        name: name.to_string(),
        title: title.to_string(),
        svg,
        panels: infos,
        warnings,
    })
}

/// One legend entry: a 28 px sample of the line (or the marker, or a swatch)
/// and the label, at (x, y) px of the legend strip.
fn legend_entry(area: &Area<'_>, s: &Series, (x, y): (i32, i32)) -> Result<()> {
    let colour = s.style.colour;
    match &s.shape {
        Shape::Line => {
            let style = ShapeStyle {
                color: colour.to_rgba(),
                filled: false,
                stroke_width: s.style.width,
            };
            area.draw(&PathElement::new(vec![(x, y), (x + 28, y)], style))
                .map_err(plot_error)?;
        }
        Shape::Markers { mark, size, filled } => {
            let style = ShapeStyle {
                color: colour.to_rgba(),
                filled: *filled,
                stroke_width: 1,
            };
            area.draw(&(EmptyElement::at((x + 14, y)) + marker(*mark, *size as i32, style)))
                .map_err(plot_error)?;
        }
        Shape::Area { opacity } => {
            let fill = colour.mix(opacity.clamp(0.0, 1.0)).filled();
            area.draw(&Rectangle::new([(x, y - 5), (x + 28, y + 5)], fill))
                .map_err(plot_error)?;
        }
    }
    let style = TextStyle::from((FONT, 12).into_font())
        .color(&RGBColor(0x10, 0x10, 0x10))
        .pos(Pos::new(HPos::Left, VPos::Center));
    area.draw(&Text::new(
        s.label.clone().unwrap_or_default(),
        (x + 36, y),
        style,
    ))
    .map_err(plot_error)?;
    Ok(())
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// Margins and label areas of a panel, px (see `draw_panel`).
const MARGIN: u32 = 8;
const MARGIN_RIGHT: u32 = 18;
const X_LABEL_AREA: u32 = 44;
const Y_LABEL_AREA: u32 = 62;
const CAPTION_H: u32 = 24;

fn draw_panel_any(area: &Area<'_>, p: &Panel) -> Result<PanelInfo> {
    let mut adjusted;
    let mut p = p;
    if p.equal_aspect && !p.x.log && !p.y.log {
        let (w, h) = area.dim_in_pixel();
        let pw = w
            .saturating_sub(MARGIN + MARGIN_RIGHT + Y_LABEL_AREA)
            .max(10) as f64;
        let caption = if p.caption.is_some() { CAPTION_H } else { 0 };
        let ph = h
            .saturating_sub(2 * MARGIN + X_LABEL_AREA + caption)
            .max(10) as f64;
        let (sx, sy) = (p.x.range[1] - p.x.range[0], p.y.range[1] - p.y.range[0]);
        adjusted = p.clone();
        if sx / pw > sy / ph {
            let extra = (sx / pw * ph - sy) / 2.0;
            adjusted.y.range = [p.y.range[0] - extra, p.y.range[1] + extra];
        } else {
            let extra = (sy / ph * pw - sx) / 2.0;
            adjusted.x.range = [p.x.range[0] - extra, p.x.range[1] + extra];
        }
        p = &adjusted;
    }
    let (xa, xb) = (p.x.range[0], p.x.range[1]);
    let (ya, yb) = (p.y.range[0], p.y.range[1]);
    match (p.x.log, p.y.log) {
        (false, false) => draw_panel(area, p, xa..xb, ya..yb),
        (true, false) => draw_panel(area, p, (xa..xb).log_scale(), ya..yb),
        (false, true) => draw_panel(area, p, xa..xb, (ya..yb).log_scale()),
        (true, true) => draw_panel(area, p, (xa..xb).log_scale(), (ya..yb).log_scale()),
    }
}

fn draw_panel<XR, YR, X, Y>(area: &Area<'_>, p: &Panel, xr: XR, yr: YR) -> Result<PanelInfo>
where
    XR: plotters::coord::ranged1d::AsRangedCoord<CoordDescType = X, Value = f64>,
    YR: plotters::coord::ranged1d::AsRangedCoord<CoordDescType = Y, Value = f64>,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(MARGIN)
        .margin_right(MARGIN_RIGHT)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA);
    if let Some(c) = &p.caption {
        builder.caption(c, (FONT, 15));
    }
    let mut chart = builder.build_cartesian_2d(xr, yr).map_err(plot_error)?;
    let xfmt = |v: &f64| if p.x.log { log_tick(*v) } else { lin_tick(*v) };
    let yfmt = |v: &f64| if p.y.log { log_tick(*v) } else { lin_tick(*v) };
    chart
        .configure_mesh()
        .x_desc(p.x.label.as_str())
        .y_desc(p.y.label.as_str())
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .light_line_style(RGBColor(0xEE, 0xEE, 0xEE))
        .bold_line_style(RGBColor(0xD8, 0xD8, 0xD8))
        .x_labels(8)
        .y_labels(8)
        .draw()
        .map_err(plot_error)?;

    let mut infos = Vec::with_capacity(p.series.len());
    for s in &p.series {
        let colour = s.style.colour;
        let line_style = ShapeStyle {
            color: colour.to_rgba(),
            filled: false,
            stroke_width: s.style.width,
        };
        let (info, drew) = match &s.shape {
            Shape::Line => {
                let (pieces, bad) = clip_polyline(&s.points, &p.x, &p.y);
                // Consecutive points on the same pixel add nothing.
                let pieces: Vec<Vec<(f64, f64)>> = pieces
                    .into_iter()
                    .map(|pc| {
                        let last = pc.len() - 1;
                        let mut prev: Option<(i32, i32)> = None;
                        pc.into_iter()
                            .enumerate()
                            .filter(|&(k, pt)| {
                                let px = chart.backend_coord(&pt);
                                let keep = prev != Some(px) || k == last;
                                prev = Some(px);
                                keep
                            })
                            .map(|(_, pt)| pt)
                            .collect::<Vec<_>>()
                    })
                    .filter(|pc| pc.len() >= 2)
                    .collect();
                let n: usize = pieces.iter().map(Vec::len).sum();
                let b = bounds(pieces.iter().flatten().copied());
                let segments = pieces.len();
                let drew = if pieces.is_empty() {
                    false
                } else {
                    chart
                        .draw_series(
                            pieces
                                .into_iter()
                                .map(|pc| PathElement::new(pc, line_style)),
                        )
                        .map_err(plot_error)?;
                    true
                };
                (
                    SeriesInfo {
                        label: s.label.clone().unwrap_or_default(),
                        kind: SeriesKind::Line,
                        mark: None,
                        colour: hex(colour),
                        dash: s.style.dash.clone(),
                        points: n,
                        segments,
                        non_finite: bad,
                        bounds: b,
                        in_legend: false,
                    },
                    drew,
                )
            }
            Shape::Markers { mark, size, filled } => {
                let (pts, bad) = clip_points(&s.points, &p.x, &p.y);
                let style = ShapeStyle {
                    color: colour.to_rgba(),
                    filled: *filled,
                    stroke_width: 1,
                };
                let (mark, size) = (*mark, *size as i32);
                let b = bounds(pts.iter().copied());
                let n = pts.len();
                let drew = if pts.is_empty() {
                    false
                } else {
                    chart
                        .draw_series(
                            pts.into_iter()
                                .map(|pt| EmptyElement::at(pt) + marker(mark, size, style)),
                        )
                        .map_err(plot_error)?;
                    true
                };
                (
                    SeriesInfo {
                        label: s.label.clone().unwrap_or_default(),
                        kind: SeriesKind::Markers,
                        mark: Some(mark),
                        colour: hex(colour),
                        dash: None,
                        points: n,
                        segments: 0,
                        non_finite: bad,
                        bounds: b,
                        in_legend: false,
                    },
                    drew,
                )
            }
            Shape::Area { opacity } => {
                let (poly, bad) = clip_polygon(&s.points, &p.x, &p.y);
                let fill = colour.mix(opacity.clamp(0.0, 1.0)).filled();
                let b = bounds(poly.iter().copied());
                let n = poly.len();
                let drew = if poly.len() < 3 {
                    false
                } else {
                    chart
                        .draw_series(std::iter::once(Polygon::new(poly, fill)))
                        .map_err(plot_error)?;
                    true
                };
                (
                    SeriesInfo {
                        label: s.label.clone().unwrap_or_default(),
                        kind: SeriesKind::Area,
                        mark: None,
                        colour: hex(colour),
                        dash: None,
                        points: n,
                        segments: usize::from(drew),
                        non_finite: bad,
                        bounds: b,
                        in_legend: false,
                    },
                    drew,
                )
            }
        };
        let in_legend = drew && s.label.is_some();
        infos.push(SeriesInfo { in_legend, ..info });
    }
    for n in &p.notes {
        let inside = n.at.0 >= p.x.range[0]
            && n.at.0 <= p.x.range[1]
            && n.at.1 >= p.y.range[0]
            && n.at.1 <= p.y.range[1]
            && n.at.0.is_finite()
            && n.at.1.is_finite();
        if !inside {
            continue;
        }
        let pos = if n.anchor_right {
            Pos::new(HPos::Right, VPos::Center)
        } else {
            Pos::new(HPos::Left, VPos::Center)
        };
        let style = TextStyle::from((FONT, 12).into_font())
            .color(&RGBColor(0x20, 0x20, 0x20))
            .pos(pos);
        chart
            .draw_series(std::iter::once(
                EmptyElement::at(n.at) + Text::new(n.text.clone(), n.offset, style),
            ))
            .map_err(plot_error)?;
    }
    Ok(PanelInfo {
        x_label: p.x.label.clone(),
        y_label: p.y.label.clone(),
        x_range: p.x.range,
        y_range: p.y.range,
        x_log: p.x.log,
        y_log: p.y.log,
        series: infos,
    })
}

/// A marker in px around its anchor.
fn marker<DB: DrawingBackend>(
    mark: Mark,
    s: i32,
    style: ShapeStyle,
) -> DynElement<'static, DB, (i32, i32)> {
    match mark {
        Mark::Circle => Circle::new((0, 0), s as u32, style).into_dyn(),
        Mark::Square => Rectangle::new([(-s, -s), (s, s)], style).into_dyn(),
        Mark::Triangle => {
            Polygon::new(vec![(0, -s - 1), (s + 1, s), (-s - 1, s)], style).into_dyn()
        }
        Mark::Diamond => Polygon::new(
            vec![(0, -s - 1), (s + 1, 0), (0, s + 1), (-s - 1, 0)],
            style,
        )
        .into_dyn(),
    }
}

/// Adds `stroke-dasharray` to the polylines of dashed series (found by
/// their unique colour).
fn add_dashes(svg: &str, panels: &[PanelInfo]) -> String {
    let dashed: Vec<(String, String)> = panels
        .iter()
        .flat_map(|p| p.series.iter())
        .filter_map(|s| {
            s.dash
                .as_ref()
                .map(|d| (format!("stroke=\"{}\"", s.colour), d.clone()))
        })
        .collect();
    if dashed.is_empty() {
        return svg.to_string();
    }
    let mut out = String::with_capacity(svg.len() + 1024);
    for line in svg.lines() {
        if line.starts_with("<polyline") {
            if let Some((key, d)) = dashed.iter().find(|(k, _)| line.contains(k.as_str())) {
                let with = format!("{key} stroke-dasharray=\"{d}\"");
                let _ = writeln!(out, "{}", line.replacen(key.as_str(), &with, 1));
                continue;
            }
        }
        let _ = writeln!(out, "{line}");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_splits_at_the_window_and_at_gaps() {
        let x = Axis::linear("x", [0.0, 10.0]);
        let y = Axis::linear("y", [0.0, 1.0]);
        let pts = vec![
            (1.0, 0.5),
            (2.0, 0.5),
            (3.0, 5.0), // leaves
            (4.0, 0.5), // re-enters
            (5.0, f64::NAN),
            (6.0, 0.2),
            (7.0, 0.3),
        ];
        let (pieces, bad) = clip_polyline(&pts, &x, &y);
        assert_eq!(bad, 1);
        assert_eq!(pieces.len(), 3);
        for pc in &pieces {
            for &(a, b) in pc {
                assert!((0.0..=10.0).contains(&a) && (0.0..=1.0 + 1e-12).contains(&b));
            }
        }
    }

    #[test]
    fn clip_on_log_axis_uses_log_coordinates() {
        let x = Axis::log("w", [0.1, 100.0]);
        let y = Axis::linear("y", [-10.0, 10.0]);
        let pts = vec![(0.01, 0.0), (1.0, 0.0), (1000.0, 0.0)];
        let (pieces, _) = clip_polyline(&pts, &x, &y);
        assert_eq!(pieces.len(), 1);
        let p = &pieces[0];
        assert!((p[0].0 - 0.1).abs() < 1e-9 && (p[p.len() - 1].0 - 100.0).abs() < 1e-6);
    }

    #[test]
    fn polygon_clipped_to_window() {
        let x = Axis::linear("x", [0.0, 1.0]);
        let y = Axis::linear("y", [0.0, 1.0]);
        let sq = vec![(-1.0, -1.0), (2.0, -1.0), (2.0, 2.0), (-1.0, 2.0)];
        let (poly, _) = clip_polygon(&sq, &x, &y);
        assert_eq!(poly.len(), 4);
    }

    #[test]
    fn styles_are_unique() {
        let mut s = Styles::default();
        let mut seen = Vec::new();
        for _ in 0..20 {
            let c = s.data().colour;
            assert!(!seen.contains(&c));
            seen.push(c);
        }
    }

    #[test]
    fn numbers_are_compact() {
        assert_eq!(num(2.0048), "2.005");
        assert_eq!(num(40.0), "40");
        assert_eq!(num(0.25), "0.25");
        assert_eq!(log_tick(0.1), "0.1");
        assert_eq!(log_tick(1000.0), "1000");
    }
}

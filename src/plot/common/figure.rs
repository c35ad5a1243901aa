//! The figure model: a figure is panels of series in data coordinates,
//! with axes and notes, and what rendering recorded about each.

use super::*;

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
    pub(super) fn to_view(&self, v: f64) -> f64 {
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
    pub(super) fn view_to_data(&self, v: f64) -> f64 {
        if self.log {
            10f64.powf(v)
        } else {
            v
        }
    }
    pub(super) fn validate(&self, field: &str) -> Result<()> {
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

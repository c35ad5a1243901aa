//! The figure model: a figure is panels of series in data coordinates,
//! with axes and notes, and what rendering recorded about each.

use super::*;

/// Figure size, px: readable at 800 × 500.
pub const WIDTH: u32 = 800;
/// Figure height, px.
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
    /// x-axis label, with units.
    pub x_label: String,
    /// y-axis label, with units.
    pub y_label: String,
    /// View window [min, max] in data units (what the axes show).
    pub x_range: [f64; 2],
    /// View window [min, max] of the y axis, data units.
    pub y_range: [f64; 2],
    /// Whether the x axis is logarithmic.
    pub x_log: bool,
    /// Whether the y axis is logarithmic.
    pub y_log: bool,
    /// What was drawn for each series, in order.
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
    /// How the series is drawn.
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
    /// A circle.
    Circle,
    /// An upward triangle.
    Triangle,
    /// A square.
    Square,
    /// A diamond.
    Diamond,
}

/// What to draw.
#[derive(Debug, Clone)]
pub enum Shape {
    /// A polyline through the points.
    Line,
    /// One marker per point.
    Markers {
        /// Marker shape.
        mark: Mark,
        /// Marker half-size, px.
        size: u32,
        /// Whether the marker is filled.
        filled: bool,
    },
    /// Filled polygon, with opacity 0..1.
    Area {
        /// Opacity of the fill, 0..1.
        opacity: f64,
    },
}

/// One series in data coordinates.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text; `None` keeps it out of the legend.
    pub label: Option<String>,
    /// Points in data coordinates (non-finite ones are dropped, leaving gaps).
    pub points: Vec<(f64, f64)>,
    /// Colour, dash and width.
    pub style: Style,
    /// Line, markers or area.
    pub shape: Shape,
}

impl Series {
    /// A labelled line through `points` (data coordinates).
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>, style: Style) -> Self {
        Series {
            label: Some(label.into()),
            points,
            style,
            shape: Shape::Line,
        }
    }
    /// A line through `points` (data coordinates) kept out of the legend.
    pub fn unlabelled_line(points: Vec<(f64, f64)>, style: Style) -> Self {
        Series {
            label: None,
            points,
            style,
            shape: Shape::Line,
        }
    }
    /// Labelled filled markers of shape `mark` and half-size `size` px at `points`.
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
    /// Anchor point, data coordinates.
    pub at: (f64, f64),
    /// Offset of the text from the anchor, px.
    pub offset: (i32, i32),
    /// The text.
    pub text: String,
    /// Whether the text ends at the anchor (else it starts there).
    pub anchor_right: bool,
}

/// One axis: label with units, window, scale.
#[derive(Debug, Clone)]
pub struct Axis {
    /// Label with units.
    pub label: String,
    /// View window [min, max], data units.
    pub range: [f64; 2],
    /// Whether the scale is logarithmic (base 10).
    pub log: bool,
}

impl Axis {
    /// A linear axis labelled `label` over `range` (data units).
    pub fn linear(label: impl Into<String>, range: [f64; 2]) -> Self {
        Axis {
            label: label.into(),
            range,
            log: false,
        }
    }
    /// A logarithmic axis labelled `label` over `range` (data units, > 0).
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
    /// Drawn above the panel.
    pub caption: Option<String>,
    /// The horizontal axis.
    pub x: Axis,
    /// The vertical axis.
    pub y: Axis,
    /// The series, drawn in order.
    pub series: Vec<Series>,
    /// Text labels at data points.
    pub notes: Vec<Note>,
    /// Widen the shorter axis so one unit is the same length on both (for
    /// the Nyquist plot: circles stay round).
    pub equal_aspect: bool,
}

//! Step responses of closed loops side by side (issue 14): y under a unit
//! reference step with the 2 % settling band, and the actuator demand u
//! (in the actuator's units) — in the demo, the optimal design beside the
//! hand-tuned loop.

use serde::{Deserialize, Serialize};

use super::common::{finite_range, pad, render, Axis, Figure, Panel, Series, Styles};
use crate::analysis::time_response::TimeResponse;
use crate::error::{Error, Result};

/// Name of the step-response figure.
pub const STEP_FIGURE: &str = "step_responses";

/// One loop's curves: times (s), y under the reference step and, when the
/// controller is known, the actuator demand u.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepCurve {
    /// Legend text.
    pub label: String,
    /// Sample times, s.
    pub t: Vec<f64>,
    /// y(t) under the unit reference step.
    pub y: Vec<f64>,
    /// u(t) under the same step (empty when unknown).
    #[serde(default)]
    pub u: Vec<f64>,
    /// Steady state of y.
    pub final_value: f64,
}

impl StepCurve {
    /// The curves of a report's `time_response`.
    pub fn of(label: impl Into<String>, r: &TimeResponse) -> Self {
        StepCurve {
            label: label.into(),
            t: r.t.clone(),
            y: r.reference.y.clone(),
            u: r.actuator.as_ref().map(|a| a.u.clone()).unwrap_or_default(),
            final_value: r.reference.final_value,
        }
    }
}

/// y and u against t for every curve (u's panel only when some curve has
/// it). Errors name `step_responses` (no curves) and
/// `step_responses[i]` (lengths that do not match).
pub fn step_figure(curves: &[StepCurve]) -> Result<Figure> {
    if curves.is_empty() {
        return Err(Error::invalid(
            "step_responses",
            "is empty: nothing to plot",
        ));
    }
    for (i, c) in curves.iter().enumerate() {
        if c.y.len() != c.t.len() || !(c.u.is_empty() || c.u.len() == c.t.len()) {
            return Err(Error::invalid(
                format!("step_responses[{i}]"),
                format!(
                    "{} times but {} samples of y and {} of u",
                    c.t.len(),
                    c.y.len(),
                    c.u.len()
                ),
            ));
        }
    }
    let t_range =
        finite_range(curves.iter().flat_map(|c| c.t.iter().copied())).unwrap_or([0.0, 1.0]);
    let mut st = Styles::default();
    let mut y_series = Vec::new();
    let mut u_series = Vec::new();
    for c in curves {
        let style = st.data();
        let points = |v: &[f64]| {
            c.t.iter()
                .copied()
                .zip(v.iter().copied())
                .collect::<Vec<_>>()
        };
        y_series.push(Series::line(c.label.clone(), points(&c.y), style.clone()));
        if !c.u.is_empty() {
            u_series.push(Series::line(format!("{}: u", c.label), points(&c.u), style));
        }
    }
    let f = curves[0].final_value;
    if f.is_finite() && f != 0.0 {
        let band = st.reference(0x80, Some("6 3"));
        let mut upper = Series::line(
            "±2 % of the final value (settling band)",
            vec![(t_range[0], 1.02 * f), (t_range[1], 1.02 * f)],
            band.clone(),
        );
        let mut lower = Series::line(
            "",
            vec![(t_range[0], 0.98 * f), (t_range[1], 0.98 * f)],
            band,
        );
        lower.label = None;
        if f < 0.0 {
            std::mem::swap(&mut upper.points, &mut lower.points);
        }
        y_series.extend([upper, lower]);
    }
    let range = |series: &[Series]| {
        pad(
            finite_range(
                series
                    .iter()
                    .flat_map(|s| s.points.iter().map(|p| p.1))
                    .chain([0.0]),
            )
            .unwrap_or([0.0, 1.0]),
            0.06,
        )
    };
    let mut panels = vec![Panel {
        caption: Some("output y under a unit reference step".into()),
        x: Axis::linear("time, s", t_range),
        y: Axis::linear("y (units of the reference)", range(&y_series)),
        series: y_series,
        notes: Vec::new(),
        equal_aspect: false,
    }];
    if !u_series.is_empty() {
        panels.push(Panel {
            caption: Some("actuator demand u (after the delay)".into()),
            x: Axis::linear("time, s", t_range),
            y: Axis::linear("u (actuator units)", range(&u_series)),
            series: u_series,
            notes: Vec::new(),
            equal_aspect: false,
        });
    }
    let rows = panels.len();
    render(
        STEP_FIGURE,
        "Closed-loop step responses",
        panels,
        rows,
        1,
        Vec::new(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(label: &str, n: usize, u: bool) -> StepCurve {
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 0.01).collect();
        let y: Vec<f64> = t.iter().map(|t| 1.0 - (-3.0 * t).exp()).collect();
        StepCurve {
            label: label.into(),
            u: if u {
                y.iter().map(|y| 3.0 * (1.0 - y)).collect()
            } else {
                Vec::new()
            },
            t,
            y,
            final_value: 1.0,
        }
    }

    #[test]
    fn draws_y_and_u_panels_with_the_settling_band() {
        let f = step_figure(&[curve("a", 300, true), curve("b", 300, true)]).expect("figure");
        assert_eq!(f.name, STEP_FIGURE);
        assert_eq!(f.panels.len(), 2);
        assert!(f.svg.contains("settling band") && f.svg.contains("b: u"));
        let only_y = step_figure(&[curve("a", 300, false)]).expect("figure");
        assert_eq!(only_y.panels.len(), 1);
    }

    #[test]
    fn refuses_nothing_and_mismatched_curves_naming_them() {
        let e = step_figure(&[]).expect_err("empty");
        assert_eq!(e.field(), Some("step_responses"));
        let mut bad = curve("b", 10, true);
        bad.y.pop();
        let e = step_figure(&[curve("a", 10, true), bad]).expect_err("mismatch");
        assert_eq!(e.field(), Some("step_responses[1]"));
    }
}

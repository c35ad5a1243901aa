//! Trade-off curve: the M_s achieved by designs at several performance
//! bandwidths Ω₁, beside Stein's estimate (Eq. 12c) and the plant's
//! rigorous floor — how much robustness each rad/s of Ω₁ costs.

use serde::{Deserialize, Serialize};

use super::common::{finite_range, pad, render, Axis, Figure, Mark, Panel, Series, Styles};
use crate::error::{Error, Result};
use crate::limits::{ms_for_gain_margin_db, ms_for_phase_margin_deg};

/// One design of a sweep over Ω₁ (all absolute M_s; null when unknown or
/// infeasible).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TradeoffPoint {
    /// Performance bandwidth Ω₁, rad/s.
    pub omega_1: f64,
    /// M_s achieved by the design.
    #[serde(default)]
    pub ms: Option<f64>,
    /// Stein's estimate, Eq. 12c.
    #[serde(default)]
    pub stein: Option<f64>,
    /// Rigorous floor on M_s.
    #[serde(default)]
    pub floor: Option<f64>,
}

fn ok(v: Option<f64>) -> Option<f64> {
    v.filter(|m| m.is_finite() && *m > 0.0)
}

/// The points in increasing Ω₁, refused when there are none or an Ω₁ is
/// not a positive frequency (rad/s).
fn sorted_points(points: &[TradeoffPoint]) -> Result<Vec<TradeoffPoint>> {
    if points.is_empty() {
        return Err(Error::invalid("tradeoff", "is empty: nothing to plot"));
    }
    for (i, p) in points.iter().enumerate() {
        if !(p.omega_1.is_finite() && p.omega_1 > 0.0) {
            return Err(Error::invalid(
                format!("tradeoff[{i}].omega_1"),
                format!("is {}; must be a positive frequency in rad/s", p.omega_1),
            ));
        }
    }
    let mut pts = points.to_vec();
    pts.sort_by(|a, b| a.omega_1.total_cmp(&b.omega_1));
    Ok(pts)
}

/// M_s achieved, Stein's estimate and the floor against Ω₁. Errors name
/// `tradeoff[i].omega_1` (must be positive) and `tradeoff` (empty).
pub fn tradeoff_figure(points: &[TradeoffPoint]) -> Result<Figure> {
    let pts = sorted_points(points)?;
    let mut warnings = Vec::new();
    let infeasible = pts.iter().filter(|p| ok(p.ms).is_none()).count();
    if infeasible > 0 {
        warnings.push(format!(
            "{infeasible} of {} designs have no M_s (infeasible or failed) and are not drawn",
            pts.len()
        ));
    }
    let values = pts
        .iter()
        .flat_map(|p| [ok(p.ms), ok(p.stein), ok(p.floor)])
        .flatten();
    let [lo, hi] = finite_range(values).unwrap_or([1.0, 2.0]);
    let gm6 = ms_for_gain_margin_db(6.0)?;
    let pm45 = ms_for_phase_margin_deg(45.0)?;
    let y = pad([lo.min(1.0), hi], 0.06);
    let [xa, xb] = pad(
        finite_range(pts.iter().map(|p| p.omega_1)).unwrap_or([0.0, 1.0]),
        0.05,
    );
    let x = [xa.max(0.0), xb];

    let mut st = Styles::default();
    let mut series = Vec::new();
    let curve = |f: fn(&TradeoffPoint) -> Option<f64>| -> Vec<(f64, f64)> {
        pts.iter()
            .filter_map(|p| ok(f(p)).map(|m| (p.omega_1, m)))
            .collect()
    };
    type Pick = fn(&TradeoffPoint) -> Option<f64>;
    let specs: [(&str, Pick, Mark); 3] = [
        ("achieved M_s (designs)", |p| p.ms, Mark::Circle),
        ("Stein's estimate, Eq. 12c", |p| p.stein, Mark::Triangle),
        ("rigorous floor of the plant", |p| p.floor, Mark::Square),
    ];
    for (label, f, mark) in specs {
        let c = curve(f);
        let line = st.data();
        if c.is_empty() {
            continue;
        }
        let dots = st.fixed((line.colour.0, line.colour.1, line.colour.2), None, 1);
        series.push(Series::line(label, c.clone(), line));
        series.push(Series::markers(
            format!("{label}, points"),
            c,
            dots,
            mark,
            4,
        ));
    }
    for (v, what) in [(gm6, "6 dB gain margin"), (pm45, "45° phase margin")] {
        series.push(Series::line(
            format!("M_s = {}: {what} guaranteed (Eq. 7)", super::common::num(v)),
            vec![(x[0], v), (x[1], v)],
            st.reference(if v > 2.0 { 0x50 } else { 0x90 }, Some("8 3 2 3")),
        ));
    }
    render(
        "tradeoff",
        "Robustness against performance bandwidth: M_s vs Ω₁",
        vec![Panel {
            caption: None,
            x: Axis::linear("performance bandwidth Ω₁, rad/s", x),
            y: Axis::linear("peak sensitivity M_s (absolute)", y),
            series,
            notes: Vec::new(),
            equal_aspect: false,
        }],
        1,
        1,
        warnings,
    )
}

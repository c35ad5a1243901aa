//! Peak sensitivity against the unstable pole: the (p_u, M_s) points of a
//! flight envelope, Stein's curves M_s = exp((π p_u + Ω₁)/Ω_a) (Eq. 12c)
//! for chosen (Ω₁, Ω_a), the fitted mean, lower and upper lines
//! ([`crate::limits::fit_cloud`]), and the M_s below which Eq. 7
//! guarantees a 6 dB gain margin (2.0048) and a 45° phase margin (1.3066) —
//! the paper's Figs. 4(b), 7 and 10.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use super::common::{num, render, Axis, Figure, Mark, Panel, Series, Styles};
use crate::error::{Error, Result};
use crate::limits::{ms_for_gain_margin_db, ms_for_phase_margin_deg, CloudFit, CloudPoint};

/// One of Stein's curves, Eq. 12c, rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SteinCurve {
    /// Performance bandwidth Ω₁, rad/s.
    pub omega_1: f64,
    /// Available bandwidth Ω_a, rad/s.
    pub omega_a: f64,
}

/// Stein's curves of the paper's Fig. 4(b): Ω_a = 40 rad/s and four
/// performance bandwidths between 0.3 and 10 rad/s (the paper gives the
/// range, not the values; these are 0.3, 1, 3 and 10 rad/s).
pub const STEIN_FIG4B: [SteinCurve; 4] = [
    SteinCurve {
        omega_1: 0.3,
        omega_a: 40.0,
    },
    SteinCurve {
        omega_1: 1.0,
        omega_a: 40.0,
    },
    SteinCurve {
        omega_1: 3.0,
        omega_a: 40.0,
    },
    SteinCurve {
        omega_1: 10.0,
        omega_a: 40.0,
    },
];

/// A fitted line ln M_s = a·p_u + b (Ω_a = π/a, Ω₁ = πb/a, rad/s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CloudLineData {
    /// `mean`, `lower` or `upper`.
    pub name: String,
    /// Slope a of ln M_s against p_u, s.
    pub a: f64,
    /// Intercept b of ln M_s.
    pub b: f64,
    /// Ω₁ = πb/a, rad/s (null when not positive).
    #[serde(default)]
    pub omega_1: Option<f64>,
    /// Ω_a = π/a, rad/s.
    pub omega_a: f64,
}

/// What the cloud figure draws (saved beside the SVG).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CloudData {
    /// Figure title.
    pub title: String,
    /// The (p_u, M_s) points.
    pub points: Vec<CloudPoint>,
    /// The fitted lines (mean and bounds).
    #[serde(default)]
    pub lines: Vec<CloudLineData>,
    /// Stein's curves drawn for comparison (Eq. 12c).
    #[serde(default)]
    pub stein: Vec<SteinCurve>,
}

/// Collects the figure's data; errors name `points[i].p_u` / `.ms` and
/// `stein[i].omega_1` / `.omega_a`.
pub fn cloud_data(
    points: &[CloudPoint],
    fit: Option<&CloudFit>,
    stein_curves: &[SteinCurve],
) -> Result<CloudData> {
    for (i, p) in points.iter().enumerate() {
        if !p.p_u.is_finite() {
            return Err(Error::invalid(
                format!("points[{i}].p_u"),
                format!("is {}; must be finite (rad/s)", p.p_u),
            ));
        }
        if !(p.ms.is_finite() && p.ms > 0.0) {
            return Err(Error::invalid(
                format!("points[{i}].ms"),
                format!("is {}; must be a positive, finite M_s", p.ms),
            ));
        }
    }
    check_curve_count(stein_curves.len())?;
    for (i, c) in stein_curves.iter().enumerate() {
        if !(c.omega_1.is_finite() && c.omega_1 >= 0.0) {
            return Err(Error::invalid(
                format!("stein[{i}].omega_1"),
                format!(
                    "is {}; must be a non-negative frequency in rad/s",
                    c.omega_1
                ),
            ));
        }
        if !(c.omega_a.is_finite() && c.omega_a > 0.0) {
            return Err(Error::invalid(
                format!("stein[{i}].omega_a"),
                format!("is {}; must be a positive frequency in rad/s", c.omega_a),
            ));
        }
    }
    if points.is_empty() && stein_curves.is_empty() {
        return Err(Error::invalid(
            "points",
            "is empty and no Stein curves are given: nothing to plot",
        ));
    }
    let lines = fit
        .map(|f| {
            [("mean", &f.mean), ("lower", &f.lower), ("upper", &f.upper)]
                .into_iter()
                .map(|(name, l)| CloudLineData {
                    name: name.into(),
                    a: l.a,
                    b: l.b,
                    omega_1: l.omega_1,
                    omega_a: l.omega_a,
                })
                .collect()
        })
        .unwrap_or_default();
    Ok(CloudData {
        title: "Peak sensitivity vs unstable pole (cf. Grauer Figs. 4(b), 7, 10)".into(),
        points: points.to_vec(),
        lines,
        stein: stein_curves.to_vec(),
    })
}

/// Most Stein curves one cloud figure may draw (each is a legend entry).
pub const MAX_STEIN_CURVES: usize = 32;

fn check_curve_count(n: usize) -> Result<()> {
    if n > MAX_STEIN_CURVES {
        return Err(Error::invalid(
            "stein",
            format!("{n} Stein curves requested; the limit is {MAX_STEIN_CURVES} per figure"),
        ));
    }
    Ok(())
}

/// The axes' windows: p_u (rad/s) from 0 (or below, for negative points) to
/// 1.2× the largest, rounded out to integers (0–10 without points); M_s from
/// 1 to 1.25× the largest point or `gm6` (at least 2.3).
fn cloud_window(d: &CloudData, gm6: f64) -> ([f64; 2], [f64; 2]) {
    let pu_max = d
        .points
        .iter()
        .map(|p| p.p_u)
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    let x_max = if d.points.is_empty() {
        10.0
    } else {
        (pu_max * 1.2).max(1.0).ceil()
    };
    let pu_min = d
        .points
        .iter()
        .map(|p| p.p_u)
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::min);
    let x_min = pu_min.min(0.0).floor();
    let ms_max = d
        .points
        .iter()
        .map(|p| p.ms)
        .filter(|v| v.is_finite())
        .fold(gm6, f64::max);
    let y = [1.0, (ms_max * 1.25).max(2.3)];
    ([x_min, x_max], y)
}

/// Stein's curves (Eq. 12c), M_s = e^{(π p_u + Ω₁)/Ω_a}, at the p_u values
/// `xs` (rad/s), each with its own dash.
fn stein_curves(d: &CloudData, xs: &[f64], st: &mut Styles, series: &mut Vec<Series>) {
    let stein_dash = ["2 3", "6 3", "10 3 2 3", "14 4"];
    for (k, c) in d.stein.iter().enumerate() {
        let pts = xs
            .iter()
            .map(|&x| (x, ((PI * x + c.omega_1) / c.omega_a).exp()))
            .collect();
        series.push(Series::line(
            format!(
                "Stein, Eq. 12c: Ω₁ = {}, Ωa = {} rad/s",
                num(c.omega_1),
                num(c.omega_a)
            ),
            pts,
            st.fixed(
                (0x00, 0x9E, 0x73),
                Some(stein_dash[k % stein_dash.len()]),
                1,
            ),
        ));
    }
}

/// Draws saved cloud data (at most [`MAX_STEIN_CURVES`] Stein curves).
pub fn render_cloud(d: &CloudData) -> Result<Figure> {
    check_curve_count(d.stein.len())?;
    let gm6 = ms_for_gain_margin_db(6.0)?;
    let pm45 = ms_for_phase_margin_deg(45.0)?;
    let ([x_min, x_max], y) = cloud_window(d, gm6);
    let xs: Vec<f64> = (0..=200)
        .map(|k| x_min + (x_max - x_min) * k as f64 / 200.0)
        .collect();

    let mut st = Styles::default();
    let mut series = Vec::new();
    if !d.points.is_empty() {
        series.push(Series::markers(
            format!("linear models ({} points)", d.points.len()),
            d.points.iter().map(|p| (p.p_u, p.ms)).collect(),
            st.data(),
            Mark::Circle,
            4,
        ));
    } else {
        st.data();
    }
    for l in &d.lines {
        let mut style = st.fixed(
            (0xD5, 0x5E, 0x00),
            if l.name == "mean" { None } else { Some("9 4") },
            2,
        );
        if l.name == "lower" {
            style.dash = Some("3 3".into());
        }
        let pts = xs.iter().map(|&x| (x, (l.a * x + l.b).exp())).collect();
        series.push(Series::line(
            format!(
                "{} fit: Ω̂₁ = {}, Ω̂a = {} rad/s",
                l.name,
                l.omega_1.map_or("n/a".to_string(), num),
                num(l.omega_a)
            ),
            pts,
            style,
        ));
    }
    stein_curves(d, &xs, &mut st, &mut series);
    series.push(Series::line(
        format!("M_s = {}: 6 dB gain margin guaranteed (Eq. 7)", num(gm6)),
        vec![(x_min, gm6), (x_max, gm6)],
        st.reference(0x50, Some("8 3 2 3")),
    ));
    series.push(Series::line(
        format!("M_s = {}: 45° phase margin guaranteed (Eq. 7)", num(pm45)),
        vec![(x_min, pm45), (x_max, pm45)],
        st.reference(0x90, Some("8 3 2 3")),
    ));
    let panel = Panel {
        caption: None,
        x: Axis::linear("unstable pole Σ Re p_u, rad/s", [x_min, x_max]),
        y: Axis::linear("peak sensitivity M_s (absolute)", y),
        series,
        notes: Vec::new(),
        equal_aspect: false,
    };
    render("cloud", &d.title, vec![panel], 1, 1, Vec::new())
}

/// (p_u, M_s) points, the fitted lines of `fit` and Stein's curves (paper
/// Figs. 4(b), 7, 10).
pub fn cloud_figure(
    points: &[CloudPoint],
    fit: Option<&CloudFit>,
    stein_curves: &[SteinCurve],
) -> Result<Figure> {
    render_cloud(&cloud_data(points, fit, stein_curves)?)
}

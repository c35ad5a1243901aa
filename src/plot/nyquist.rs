//! Polar (Nyquist) plot of L(jω) with the unit circle, the critical point
//! −1, the disk of radius s_m = 1/M_s around it (Eq. 6), and the gain- and
//! phase-margin points — the paper's Fig. 3.
//!
//! View window: an unstable aircraft's loop has |L| ≫ 1 at low frequency
//! (an integrator makes it unbounded as ω → 0), so the figure shows a window
//! around the unit circle only: Re L ∈ [min(−2.2, 1.15·(leftmost
//! gain-margin point)), 1.6] (the leftmost point capped at −10) and
//! Im L ∈ [−1.6, 1.6], widened so one unit has the same length on both axes.
//! The curve is clipped at the window's edge; the title says so.

use num_complex::Complex64;
use serde::{Deserialize, Serialize};

use super::common::{
    logspace, num, render, sig, Axis, Figure, Mark, Note, Panel, Series, Shape, Styles,
};
use super::response::{below_top, LoopResponse};
use crate::analysis::AnalysisReport;
use crate::error::{Error, Result};

/// Default number of frequency samples.
pub const DEFAULT_POINTS: usize = 2000;

/// Options of the Nyquist figure.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NyquistPlotOptions {
    /// View window [re_min, re_max, im_min, im_max]; default as in the
    /// module docs.
    pub window: Option<[f64; 4]>,
    /// Frequency samples (log-spaced on the analysis grid; default 2000).
    pub points: Option<usize>,
    /// Figure title (default "Nyquist plot").
    pub title: Option<String>,
}

/// A gain-margin point: L(jω_pc) on the negative real axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainMarginPoint {
    /// Re L = −1/factor.
    pub re: f64,
    /// Margin, dB.
    pub db: f64,
    /// ω_pc, rad/s.
    pub freq: f64,
    /// Whether it is the critical (nearest) margin on its side.
    pub critical: bool,
}

/// A phase-margin point: L(jω_gc) on the unit circle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseMarginPoint {
    /// Re L(jω_gc).
    pub re: f64,
    /// Im L(jω_gc).
    pub im: f64,
    /// Margin, degrees.
    pub deg: f64,
    /// ω_gc, rad/s.
    pub freq: f64,
    /// Whether it is the loop's smallest |phase margin|.
    pub critical: bool,
}

/// What the Nyquist figure draws (saved beside the SVG).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NyquistData {
    /// Figure title.
    pub title: String,
    /// Samples [ω rad/s, Re L, Im L] for ω > 0 (the ω < 0 branch is the
    /// mirror image).
    pub l: Vec<[f64; 3]>,
    /// M_s; the disk has radius s_m = 1/M_s.
    pub ms: f64,
    /// L(jω) where |1 + L| is least (at the M_s frequency), if finite.
    #[serde(default)]
    pub nearest: Option<[f64; 2]>,
    /// Frequency of M_s, rad/s.
    #[serde(default)]
    pub ms_freq: Option<f64>,
    /// The phase crossovers' points.
    #[serde(default)]
    pub gain_margins: Vec<GainMarginPoint>,
    /// The gain crossovers' points.
    #[serde(default)]
    pub phase_margins: Vec<PhaseMarginPoint>,
    /// [re_min, re_max, im_min, im_max] before equal-aspect widening.
    pub window: [f64; 4],
}

/// `points` (default [`DEFAULT_POINTS`], 10 to 50 000; errors name
/// `points`) log-spaced frequencies, rad/s, over the analysis grid of
/// `report` (1e-3 to 1e3 when it has none): the samples of the Nyquist and
/// Nichols curves.
pub(super) fn polar_frequencies(
    report: &AnalysisReport,
    points: Option<usize>,
) -> Result<Vec<f64>> {
    let n = points.unwrap_or(DEFAULT_POINTS);
    if !(10..=50_000).contains(&n) {
        return Err(Error::invalid(
            "points",
            format!("is {n}; must be between 10 and 50000"),
        ));
    }
    let (a, b) = (report.grid.w_min, report.grid.w_max);
    let (a, b) = if a.is_finite() && b.is_finite() && a > 0.0 && b > a {
        (a, b)
    } else {
        (1e-3, 1e3)
    };
    Ok(logspace(a, b, n))
}

fn default_window(gms: &[GainMarginPoint]) -> [f64; 4] {
    let left = gms
        .iter()
        .map(|g| g.re)
        .filter(|r| r.is_finite() && *r >= -10.0)
        .fold(-2.2f64 / 1.15, f64::min);
    [1.15 * left, 1.6, -1.6, 1.6]
}

/// Samples L(jω) and collects the margin points of `report`.
pub fn nyquist_data(
    l: &dyn LoopResponse,
    report: &AnalysisReport,
    opts: &NyquistPlotOptions,
) -> Result<NyquistData> {
    if let Some(w) = opts.window {
        if !(w.iter().all(|v| v.is_finite()) && w[1] > w[0] && w[3] > w[2]) {
            return Err(Error::invalid(
                "window",
                format!("is {w:?}; must be finite [re_min, re_max, im_min, im_max] with min < max"),
            ));
        }
    }
    let w = below_top(l, polar_frequencies(report, opts.points)?);
    let resp = l.on(&w);
    let samples: Vec<[f64; 3]> = w
        .iter()
        .zip(&resp)
        .map(|(&wk, z)| [sig(wk), sig(z.re), sig(z.im)])
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .collect();
    let gain_margins: Vec<GainMarginPoint> = report
        .gain_margins
        .iter()
        .filter(|g| g.factor.is_finite() && g.factor > 0.0)
        .map(|g| GainMarginPoint {
            re: -1.0 / g.factor,
            db: g.db,
            freq: g.freq,
            critical: g.critical,
        })
        .collect();
    let phase_margins = report
        .phase_margins
        .iter()
        .map(|p| {
            let z: Complex64 = l.at(p.freq);
            PhaseMarginPoint {
                re: z.re,
                im: z.im,
                deg: p.deg,
                freq: p.freq,
                critical: p.critical,
            }
        })
        .filter(|p| p.re.is_finite() && p.im.is_finite())
        .collect();
    let nearest = report
        .ms_freq
        .map(|wk| l.at(wk))
        .filter(|z| z.re.is_finite() && z.im.is_finite())
        .map(|z| [z.re, z.im]);
    let window = opts.window.unwrap_or_else(|| default_window(&gain_margins));
    Ok(NyquistData {
        title: opts.title.clone().unwrap_or_else(|| {
            "Nyquist plot of L(jω), window around the unit circle (clipped; cf. Grauer Fig. 3)"
                .into()
        }),
        l: samples,
        ms: report.ms,
        nearest,
        ms_freq: report.ms_freq,
        gain_margins,
        phase_margins,
        window,
    })
}

fn circle(c: (f64, f64), r: f64, n: usize) -> Vec<(f64, f64)> {
    (0..=n)
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / n as f64;
            (c.0 + r * t.cos(), c.1 + r * t.sin())
        })
        .collect()
}

/// Draws saved Nyquist data.
pub fn render_nyquist(d: &NyquistData) -> Result<Figure> {
    check_nyquist_data(d)?;
    let w = d.window;
    let sm = 1.0 / d.ms;
    let mut st = Styles::default();
    let mut series = Vec::new();
    let mut notes = Vec::new();
    series.push(Series {
        label: Some(format!(
            "disk |1 + L| < s_m = 1/M_s = {} (M_s = {})",
            num(sm),
            num(d.ms)
        )),
        points: circle((-1.0, 0.0), sm, 180),
        style: st.fixed((0xD5, 0x5E, 0x00), None, 1),
        shape: Shape::Area { opacity: 0.22 },
    });
    series.push(Series::line(
        "unit circle |L| = 1",
        circle((0.0, 0.0), 1.0, 360),
        st.reference(0x80, Some("6 4")),
    ));
    series.push(Series::unlabelled_line(
        vec![(w[0] - 100.0, 0.0), (w[1] + 100.0, 0.0)],
        st.reference(0xB0, None),
    ));
    series.push(Series::unlabelled_line(
        vec![(0.0, w[2] - 100.0), (0.0, w[3] + 100.0)],
        st.reference(0xB1, None),
    ));
    let pos: Vec<(f64, f64)> = d.l.iter().map(|p| (p[1], p[2])).collect();
    let neg: Vec<(f64, f64)> = d.l.iter().rev().map(|p| (p[1], -p[2])).collect();
    series.push(Series::line("L(jω), ω > 0", pos, st.data()));
    let mut mirror = st.data();
    mirror.width = 1;
    series.push(Series::line("mirror image, ω < 0", neg, mirror));
    series.push(Series::markers(
        "critical point −1",
        vec![(-1.0, 0.0)],
        st.fixed((0x00, 0x00, 0x00), None, 1),
        Mark::Circle,
        3,
    ));
    if let Some([re, im]) = d.nearest {
        series.push(Series::line(
            "s_m: shortest distance to −1",
            vec![(-1.0, 0.0), (re, im)],
            st.fixed((0xD5, 0x5E, 0x01), None, 2),
        ));
        if let Some(wk) = d.ms_freq {
            notes.push(Note {
                at: (re, im),
                offset: (6, 14),
                text: format!("s_m at ω = {} rad/s", num(wk)),
                anchor_right: false,
            });
        }
    }
    margin_marks(d, &mut st, &mut series, &mut notes);
    let panel = Panel {
        caption: None,
        x: Axis::linear("Re L(jω)", [w[0], w[1]]),
        y: Axis::linear("Im L(jω)", [w[2], w[3]]),
        series,
        notes,
        equal_aspect: true,
    };
    render("nyquist", &d.title, vec![panel], 1, 1, Vec::new())
}

/// Refuses a window that is not finite with min < max on both axes, and an
/// M_s that is not finite and ≥ 1.
fn check_nyquist_data(d: &NyquistData) -> Result<()> {
    let w = d.window;
    if !(w.iter().all(|v| v.is_finite()) && w[1] > w[0] && w[3] > w[2]) {
        return Err(Error::invalid(
            "nyquist.window",
            format!("is {w:?}; must be finite [re_min, re_max, im_min, im_max] with min < max"),
        ));
    }
    if !(d.ms.is_finite() && d.ms >= 1.0) {
        return Err(Error::invalid(
            "nyquist.ms",
            format!("is {}; M_s of a loop is finite and at least 1", d.ms),
        ));
    }
    Ok(())
}

/// The gain-margin points on the negative real axis and the phase-margin
/// points on the unit circle, the critical ones labelled.
fn margin_marks(d: &NyquistData, st: &mut Styles, series: &mut Vec<Series>, notes: &mut Vec<Note>) {
    let gm: Vec<(f64, f64)> = d.gain_margins.iter().map(|g| (g.re, 0.0)).collect();
    if !gm.is_empty() {
        series.push(Series::markers(
            "gain-margin points (phase crossovers; critical ones labelled)",
            gm,
            st.fixed((0x00, 0x72, 0xB2), None, 1),
            Mark::Triangle,
            5,
        ));
    }
    // Only the critical margins (the nearest on each side) are labelled: a
    // delay adds infinitely many phase crossovers near the origin.
    for (k, g) in d.gain_margins.iter().filter(|g| g.critical).enumerate() {
        notes.push(Note {
            at: (g.re, 0.0),
            offset: (0, if k % 2 == 0 { -16 } else { 16 }),
            text: format!("k_m{} = {} dB at {} rad/s", k + 1, num(g.db), num(g.freq),),
            anchor_right: false,
        });
    }
    let pm: Vec<(f64, f64)> = d.phase_margins.iter().map(|p| (p.re, p.im)).collect();
    if !pm.is_empty() {
        series.push(Series::markers(
            "phase-margin points (gain crossovers; critical labelled)",
            pm,
            st.fixed((0x00, 0x9E, 0x73), None, 1),
            Mark::Square,
            4,
        ));
    }
    for p in d.phase_margins.iter().filter(|p| p.critical) {
        notes.push(Note {
            at: (p.re, p.im),
            offset: (-8, if p.im <= 0.0 { 12 } else { -12 }),
            text: format!("φ_m = {}° at {} rad/s", num(p.deg), num(p.freq),),
            anchor_right: true,
        });
    }
}

/// Nyquist plot of `l` with the margins of `report` (paper Fig. 3).
pub fn nyquist_figure(
    l: &dyn LoopResponse,
    report: &AnalysisReport,
    opts: &NyquistPlotOptions,
) -> Result<Figure> {
    render_nyquist(&nyquist_data(l, report, opts)?)
}

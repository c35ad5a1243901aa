//! Nichols chart: 20·log10|L(jω)| against arg L(jω) in degrees, with the
//! critical point (−180°, 0 dB), the loop's M_s contour |1 + L| = 1/M_s
//! (Eq. 6), the contours at which Eq. 7 guarantees ±6 dB (M_s = 2.0048)
//! and 45° (M_s = 1.3066), the ±6 dB / ±45° exclusion region the paper's
//! flight-control requirements draw around the critical point, the
//! balanced disk margin's excluded region, and the gain- and phase-margin
//! points.
//!
//! Phase is shown modulo 360°, in (−360°, 0°]: the chart is periodic in
//! phase, and folding it puts every approach of the loop to −1 (a delay
//! adds infinitely many phase crossovers) beside the one critical point at
//! −180°. The fold is at the positive real axis of L, as far from −1 as a
//! loop can be; the curve is broken there, never joined across the chart.
//!
//! Every contour is the image of a circle in the L plane: the M_s contour
//! of L = −1 + e^{jψ}/M_s, the disk margin's of L = −1/F with F the
//! disk's boundary (see [`disk_region`]); none of them crosses the fold.

use num_complex::Complex64;
use serde::{Deserialize, Serialize};

use super::common::{num, render, sig, Axis, Figure, Mark, Note, Panel, Series, Shape, Styles};
use super::response::{below_top, LoopResponse};
use crate::analysis::AnalysisReport;
use crate::error::{Error, Result};
use crate::limits::{ms_for_gain_margin_db, ms_for_phase_margin_deg};

/// Vertices of each contour (closed curves).
const CONTOUR_POINTS: usize = 360;

/// The flight-control requirements the exclusion region draws (paper,
/// Sec. II: ±6 dB of gain margin and ±45° of phase margin).
pub const EXCLUSION_GAIN_DB: f64 = 6.0;
/// Phase half-width of the exclusion region, degrees.
pub const EXCLUSION_PHASE_DEG: f64 = 45.0;

/// Options of the Nichols chart.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NicholsPlotOptions {
    /// View window [phase_min °, phase_max °, gain_min dB, gain_max dB];
    /// default (−360°, 0°] by the larger of ±24 dB and 6 dB beyond the
    /// margin points, at most ±60 dB.
    pub window: Option<[f64; 4]>,
    /// Frequency samples (log-spaced on the analysis grid; default
    /// [`super::nyquist::DEFAULT_POINTS`]).
    pub points: Option<usize>,
    /// Figure title.
    pub title: Option<String>,
}

/// A margin point on the chart: a gain-margin point sits at −180° (gain
/// −k_m dB), a phase-margin point at 0 dB (phase −180° + φ_m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NicholsPoint {
    /// arg L, degrees in (−360, 0].
    pub phase_deg: f64,
    /// 20·log10|L|, dB.
    pub gain_db: f64,
    /// The margin: dB for a gain margin, degrees for a phase margin.
    pub margin: f64,
    /// Crossover frequency, rad/s.
    pub freq: f64,
    /// Whether it is a critical margin (labelled).
    pub critical: bool,
}

/// The disk margin whose excluded region is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NicholsDisk {
    /// Skew σ.
    pub skew: f64,
    /// α_max of the loop at that skew.
    pub alpha: f64,
    /// Where it is attained, rad/s.
    #[serde(default)]
    pub freq: Option<f64>,
}

/// What the Nichols chart draws (saved beside the SVG).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NicholsData {
    /// Figure title.
    pub title: String,
    /// Samples [ω rad/s, arg L ° in (−360, 0], |L| dB] for ω > 0; phase
    /// and gain rounded to 7 digits, ω exact (a delay's phase is ωτ).
    pub l: Vec<[f64; 3]>,
    /// M_s of the loop; its contour is |1 + L| = 1/M_s.
    pub ms: f64,
    /// Frequency of M_s, rad/s.
    #[serde(default)]
    pub ms_freq: Option<f64>,
    /// [phase °, dB] of L at the M_s frequency (on the contour), if finite.
    #[serde(default)]
    pub nearest: Option<[f64; 2]>,
    /// The phase crossovers' points (at −180°).
    #[serde(default)]
    pub gain_margins: Vec<NicholsPoint>,
    /// The gain crossovers' points (at 0 dB).
    #[serde(default)]
    pub phase_margins: Vec<NicholsPoint>,
    /// The balanced disk margin (or the first asked for), if the report has one.
    #[serde(default)]
    pub disk: Option<NicholsDisk>,
    /// [phase_min, phase_max, gain_min, gain_max], degrees and dB.
    pub window: [f64; 4],
}

/// arg z in degrees folded into (−360, 0].
pub fn folded_phase_deg(z: Complex64) -> f64 {
    let p = z.im.atan2(z.re).to_degrees();
    if p > 0.0 {
        p - 360.0
    } else {
        p
    }
}

/// [arg z folded °, 20·log10|z| dB] (`None` if either is not finite, e.g.
/// z = 0 or ∞).
pub fn nichols_point(z: Complex64) -> Option<[f64; 2]> {
    let p = [folded_phase_deg(z), 20.0 * z.norm().log10()];
    p.iter().all(|v| v.is_finite()).then_some(p)
}

/// A folded phase rounded to 7 digits and still in (−360, 0] (−359.99999…
/// rounds to −360, which is 0).
fn saved_phase(p: f64) -> f64 {
    let r = sig(p);
    if r <= -360.0 {
        r + 360.0
    } else {
        r
    }
}

/// The contour |1 + L| = 1/`ms` as [phase °, dB] points (the point L = 0,
/// reached only at M_s = 1, is left out).
pub fn ms_contour(ms: f64) -> Vec<[f64; 2]> {
    let r = 1.0 / ms;
    (0..=CONTOUR_POINTS)
        .filter_map(|k| {
            let psi = std::f64::consts::TAU * k as f64 / CONTOUR_POINTS as f64;
            nichols_point(Complex64::new(-1.0 + r * psi.cos(), r * psi.sin()))
        })
        .collect()
}

/// The boundary of the L values a disk margin α at skew σ excludes, as
/// [phase °, dB] points: the loop keeps its closed-loop stability under
/// every gain-phase factor F = (1 + (1 − σ)δ/2)/(1 − (1 + σ)δ/2), |δ| < α,
/// so L must avoid −1/F; the boundary is |δ| = α. Points where F is 0 or
/// ∞ (L = ∞ or 0) are left out.
pub fn disk_region(alpha: f64, skew: f64) -> Vec<[f64; 2]> {
    (0..=CONTOUR_POINTS)
        .filter_map(|k| {
            let psi = std::f64::consts::TAU * k as f64 / CONTOUR_POINTS as f64;
            let delta = Complex64::from_polar(alpha, psi);
            let f = (1.0 + 0.5 * (1.0 - skew) * delta) / (1.0 - 0.5 * (1.0 + skew) * delta);
            nichols_point(-1.0 / f)
        })
        .collect()
}

fn default_window(points: &[NicholsPoint]) -> [f64; 4] {
    let (lo, hi) = points
        .iter()
        .map(|p| p.gain_db)
        .filter(|g| g.abs() <= 54.0)
        .fold((-24.0f64, 24.0f64), |(lo, hi), g| {
            (lo.min(g - 6.0), hi.max(g + 6.0))
        });
    [-360.0, 0.0, lo, hi]
}

fn check_window(w: &[f64; 4], field: &str) -> Result<()> {
    if !(w.iter().all(|v| v.is_finite()) && w[1] > w[0] && w[3] > w[2]) {
        return Err(Error::invalid(
            field,
            format!("is {w:?}; must be finite [phase_min, phase_max, gain_min, gain_max] with min < max"),
        ));
    }
    Ok(())
}

/// Samples L(jω) and collects the margin points and the disk margin of
/// `report`.
pub fn nichols_data(
    l: &dyn LoopResponse,
    report: &AnalysisReport,
    opts: &NicholsPlotOptions,
) -> Result<NicholsData> {
    if let Some(w) = &opts.window {
        check_window(w, "window")?;
    }
    let w = below_top(l, super::nyquist::polar_frequencies(report, opts.points)?);
    let samples: Vec<[f64; 3]> = w
        .iter()
        .zip(l.on(&w))
        .filter_map(|(&wk, z)| nichols_point(z).map(|[p, g]| [wk, saved_phase(p), sig(g)]))
        .collect();
    let at = |freq: f64| nichols_point(l.at(freq));
    let gain_margins: Vec<NicholsPoint> = report
        .gain_margins
        .iter()
        .filter_map(|g| {
            at(g.freq).map(|[p, db]| NicholsPoint {
                phase_deg: p,
                gain_db: db,
                margin: g.db,
                freq: g.freq,
                critical: g.critical,
            })
        })
        .collect();
    let phase_margins: Vec<NicholsPoint> = report
        .phase_margins
        .iter()
        .filter_map(|m| {
            at(m.freq).map(|[p, db]| NicholsPoint {
                phase_deg: p,
                gain_db: db,
                margin: m.deg,
                freq: m.freq,
                critical: m.critical,
            })
        })
        .collect();
    let disk = report
        .disk_margins
        .iter()
        .find(|d| d.skew == 0.0)
        .or(report.disk_margins.first())
        .filter(|d| d.alpha.is_finite() && d.alpha > 0.0)
        .map(|d| NicholsDisk {
            skew: d.skew,
            alpha: d.alpha,
            freq: d.freq,
        });
    let window = opts.window.unwrap_or_else(|| {
        let all: Vec<NicholsPoint> = gain_margins.iter().chain(&phase_margins).copied().collect();
        default_window(&all)
    });
    Ok(NicholsData {
        title: opts.title.clone().unwrap_or_else(|| {
            "Nichols chart of L(jω), phase modulo 360° (M_s contour, Eq. 7; ±6 dB / ±45° region)"
                .into()
        }),
        l: samples,
        ms: report.ms,
        ms_freq: report.ms_freq,
        nearest: report.ms_freq.and_then(at),
        gain_margins,
        phase_margins,
        disk,
        window,
    })
}

/// The sampled curve as chart points, broken (a non-finite point) where
/// consecutive phases jump by more than 180°: the fold at 0° / −360°.
fn folded_curve(l: &[[f64; 3]]) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(l.len() + 8);
    for (k, p) in l.iter().enumerate() {
        if k > 0 && (p[1] - l[k - 1][1]).abs() > 180.0 {
            out.push((f64::NAN, f64::NAN));
        }
        out.push((p[1], p[2]));
    }
    out
}

/// The ±6 dB / ±45° exclusion region around (−180°, 0 dB): the diamond
/// whose vertices are the four requirements.
fn exclusion_region() -> Vec<(f64, f64)> {
    let (g, p) = (EXCLUSION_GAIN_DB, EXCLUSION_PHASE_DEG);
    vec![
        (-180.0 - p, 0.0),
        (-180.0, g),
        (-180.0 + p, 0.0),
        (-180.0, -g),
        (-180.0 - p, 0.0),
    ]
}

fn pairs(v: Vec<[f64; 2]>) -> Vec<(f64, f64)> {
    v.into_iter().map(|[a, b]| (a, b)).collect()
}

/// Draws saved Nichols data.
pub fn render_nichols(d: &NicholsData) -> Result<Figure> {
    check_window(&d.window, "nichols.window")?;
    if !(d.ms.is_finite() && d.ms >= 1.0) {
        return Err(Error::invalid(
            "nichols.ms",
            format!("is {}; M_s of a loop is finite and at least 1", d.ms),
        ));
    }
    let w = d.window;
    let mut st = Styles::default();
    let mut series = vec![Series {
        label: Some(format!(
            "|1 + L| < 1/M_s (loop's M_s = {}, Eq. 6)",
            num(d.ms)
        )),
        points: pairs(ms_contour(d.ms)),
        style: st.fixed((0xD5, 0x5E, 0x00), None, 1),
        shape: Shape::Area { opacity: 0.22 },
    }];
    series.push(Series::line(
        "±6 dB / ±45° exclusion region",
        exclusion_region(),
        st.fixed((0x1A, 0x1A, 0x1A), Some("2 2"), 2),
    ));
    let gm6 = ms_for_gain_margin_db(EXCLUSION_GAIN_DB)?;
    let pm45 = ms_for_phase_margin_deg(EXCLUSION_PHASE_DEG)?;
    for (v, what, level) in [(gm6, "6 dB", 0x60), (pm45, "45°", 0x98)] {
        series.push(Series::line(
            format!("M_s = {} contour: Eq. 7 guarantees {what}", num(v)),
            pairs(ms_contour(v)),
            st.reference(level, Some("8 3 2 3")),
        ));
    }
    if let Some(disk) = &d.disk {
        series.push(Series::line(
            format!(
                "disk margin α = {} (skew {}): excluded L",
                num(disk.alpha),
                num(disk.skew)
            ),
            pairs(disk_region(disk.alpha, disk.skew)),
            st.fixed((0xCC, 0x79, 0xA7), Some("6 3"), 2),
        ));
    }
    series.push(Series::unlabelled_line(
        vec![(w[0] - 1e3, 0.0), (w[1] + 1e3, 0.0)],
        st.reference(0xB0, None),
    ));
    series.push(Series::line("L(jω), ω > 0", folded_curve(&d.l), st.data()));
    series.push(Series::markers(
        "critical point (−180°, 0 dB)",
        vec![(-180.0, 0.0)],
        st.fixed((0x00, 0x00, 0x01), None, 1),
        Mark::Circle,
        3,
    ));
    let mut notes = Vec::new();
    if let Some([p, g]) = d.nearest {
        series.push(Series::markers(
            "L at the M_s frequency (touches its contour)",
            vec![(p, g)],
            st.fixed((0xD5, 0x5E, 0x01), None, 1),
            Mark::Diamond,
            5,
        ));
        if let Some(wk) = d.ms_freq {
            // Right of the point, away from 0 dB, where the phase-margin
            // label sits.
            notes.push(Note {
                at: (p, g),
                offset: (10, if g > 0.0 { -14 } else { 16 }),
                text: format!("M_s at ω = {} rad/s", num(wk)),
                anchor_right: false,
            });
        }
    }
    margin_marks(d, &mut st, &mut series, &mut notes);
    let panel = Panel {
        caption: None,
        x: Axis::linear("arg L(jω), degrees (modulo 360°)", [w[0], w[1]]),
        y: Axis::linear("|L(jω)|, dB", [w[2], w[3]]),
        series,
        notes,
        equal_aspect: false,
    };
    render("nichols", &d.title, vec![panel], 1, 1, Vec::new())
}

/// The gain-margin points at −180° and the phase-margin points at 0 dB,
/// the critical ones labelled.
fn margin_marks(d: &NicholsData, st: &mut Styles, series: &mut Vec<Series>, notes: &mut Vec<Note>) {
    let specs = [
        (
            &d.gain_margins,
            "gain-margin points (at −180°; critical labelled)",
            (0x00, 0x72, 0xB2),
            Mark::Triangle,
            ("GM ", " dB"),
        ),
        (
            &d.phase_margins,
            "phase-margin points (at 0 dB; critical labelled)",
            (0x00, 0x9E, 0x73),
            Mark::Square,
            ("PM ", "°"),
        ),
    ];
    for (k, (points, label, rgb, mark, (name, unit))) in specs.into_iter().enumerate() {
        if points.is_empty() {
            continue;
        }
        series.push(Series::markers(
            label,
            points.iter().map(|p| (p.phase_deg, p.gain_db)).collect(),
            st.fixed(rgb, None, 1),
            mark,
            5 - k as u32,
        ));
        // Only the critical margins: a delay adds a phase crossover per 360°.
        for (j, p) in points.iter().filter(|p| p.critical).enumerate() {
            notes.push(Note {
                at: (p.phase_deg, p.gain_db),
                // Above right; the second gain margin below left.
                offset: if k == 1 || j % 2 == 0 {
                    (8, -14)
                } else {
                    (-8, 16)
                },
                text: format!("{name}{}{unit} at {} rad/s", num(p.margin), num(p.freq)),
                anchor_right: k == 0 && j % 2 == 1,
            });
        }
    }
}

/// Nichols chart of `l` with the margins of `report`.
pub fn nichols_figure(
    l: &dyn LoopResponse,
    report: &AnalysisReport,
    opts: &NicholsPlotOptions,
) -> Result<Figure> {
    render_nichols(&nichols_data(l, report, opts)?)
}

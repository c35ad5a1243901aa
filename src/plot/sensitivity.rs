//! Sensitivity magnitude |S(jω)| in dB on a log frequency axis, with
//! Stein's ideal prototype (Eq. 11) and the realizable prototype (Eq. 16)
//! fitted to it, the peak M_s marked, and Ω₁ and Ω_a as vertical lines —
//! the paper's Figs. 6 and 9. Optionally |T(jω)| and |L(jω)|.

use serde::{Deserialize, Serialize};

use super::common::{
    db, decades, finite_range, logspace, num, render, sig, Axis, Figure, Mark, Note, Panel, Series,
    Styles,
};
use super::response::{below_top, LoopResponse};
use crate::analysis::AnalysisReport;
use crate::error::{Error, Result};
use crate::limits::{
    fit_ideal_loop, fit_realizable_loop, ideal_prototype, realizable_prototype, FitOptions,
};
use crate::lti::OpenLoop;

/// Lowest dB shown: deep notches of |S| and low-frequency |T| roll-off are
/// clipped here.
pub const DB_FLOOR: f64 = -40.0;
/// Highest dB shown for |L| (an integrator's |L| grows without bound as
/// ω → 0; |S| and |T| always fit).
pub const DB_CEIL_L: f64 = 40.0;

/// What to put in the sensitivity figure.
#[derive(Debug, Clone, PartialEq)]
pub struct SensitivityPlotOptions {
    /// Frequency range, rad/s; by default the decades around
    /// [min(0.1, Ω₁/3, ω_Ms/30), max(100, 3 Ω_a, 30 ω_Ms)] (the paper's
    /// figures use 0.1–100 rad/s).
    pub w_min: Option<f64>,
    /// Upper end of the frequency range, rad/s (default above).
    pub w_max: Option<f64>,
    /// Log-spaced samples of the loop (default 600).
    pub points: usize,
    /// Also |T(jω)| (default true).
    pub show_t: bool,
    /// Also |L(jω)| (default false), clipped to [−40, 40] dB.
    pub show_l: bool,
    /// Fit and draw the ideal (Eq. 11) and realizable (Eq. 16) prototypes
    /// (the paper's 1000 points on 0.1–100 rad/s; default true).
    pub fit_prototypes: bool,
    /// Ω₁ for the vertical line, rad/s (default: the fitted ideal Ω̂₁).
    pub omega_1: Option<f64>,
    /// Ω_a for the vertical line, rad/s (default: the fitted ideal Ω̂_a).
    pub omega_a: Option<f64>,
    /// Figure title (default "Sensitivity magnitude").
    pub title: Option<String>,
}

impl Default for SensitivityPlotOptions {
    fn default() -> Self {
        SensitivityPlotOptions {
            w_min: None,
            w_max: None,
            points: 600,
            show_t: true,
            show_l: false,
            fit_prototypes: true,
            omega_1: None,
            omega_a: None,
            title: None,
        }
    }
}

/// Fitted ideal prototype (Eq. 11) parameters, rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdealCurve {
    /// Performance bandwidth Ω₁, rad/s.
    pub omega_1: f64,
    /// Available bandwidth Ω_a, rad/s.
    pub omega_a: f64,
    /// Peak the prototype is held at (the loop's M_s, absolute).
    pub ms: f64,
}

/// Fitted realizable prototype (Eq. 16, magnitude) parameters, rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealizableCurve {
    /// Performance bandwidth Ω₁, rad/s.
    pub omega_1: f64,
    /// Second corner Ω₂, rad/s.
    pub omega_2: f64,
    /// Available bandwidth Ω_a, rad/s.
    pub omega_a: f64,
}

/// Everything the sensitivity figure draws (saved beside the SVG, so the
/// figure can be re-rendered without recomputing). Magnitudes in dB,
/// frequencies in rad/s; non-finite samples are left out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensitivityData {
    /// Figure title.
    pub title: String,
    /// [w_min, w_max] of the axis, rad/s.
    pub w_range: [f64; 2],
    /// Samples (ω, 20 log₁₀|S|).
    pub s_db: Vec<[f64; 2]>,
    /// Samples (ω, 20 log₁₀|T|), if drawn.
    #[serde(default)]
    pub t_db: Option<Vec<[f64; 2]>>,
    /// Samples (ω, 20 log₁₀|L|), if drawn.
    #[serde(default)]
    pub l_db: Option<Vec<[f64; 2]>>,
    /// M_s (absolute) and its frequency (null: approached as ω → ∞).
    pub ms: f64,
    /// Frequency of M_s, rad/s.
    #[serde(default)]
    pub ms_freq: Option<f64>,
    /// The fitted ideal prototype (Eq. 11), if any.
    #[serde(default)]
    pub ideal: Option<IdealCurve>,
    /// The fitted realizable prototype (Eq. 16), if any.
    #[serde(default)]
    pub realizable: Option<RealizableCurve>,
    /// Vertical lines, rad/s.
    #[serde(default)]
    pub omega_1: Option<f64>,
    /// Ω_a's vertical line, rad/s.
    #[serde(default)]
    pub omega_a: Option<f64>,
    /// What the figure could not show.
    #[serde(default)]
    pub warnings: Vec<String>,
}

fn check_freq(field: &str, v: Option<f64>) -> Result<()> {
    match v {
        Some(w) if !(w.is_finite() && w > 0.0) => Err(Error::invalid(
            field,
            format!("is {w}; must be a positive frequency in rad/s"),
        )),
        _ => Ok(()),
    }
}

/// Refuses frequencies (rad/s) that are not positive and finite and a
/// sample count outside 10..=20000.
fn check_options(opts: &SensitivityPlotOptions) -> Result<()> {
    check_freq("w_min", opts.w_min)?;
    check_freq("w_max", opts.w_max)?;
    check_freq("omega_1", opts.omega_1)?;
    check_freq("omega_a", opts.omega_a)?;
    if !(10..=20_000).contains(&opts.points) {
        return Err(Error::invalid(
            "points",
            format!("is {}; must be between 10 and 20000", opts.points),
        ));
    }
    Ok(())
}

/// The ideal (Eq. 11, peak held at the loop's M_s) and realizable (Eq. 16)
/// prototypes fitted to `l`, when asked for; a failed fit is a warning.
fn fit_curves(
    l: &OpenLoop,
    report: &AnalysisReport,
    opts: &SensitivityPlotOptions,
    warnings: &mut Vec<String>,
) -> (Option<IdealCurve>, Option<RealizableCurve>) {
    let (mut ideal, mut realizable) = (None, None);
    if opts.fit_prototypes {
        let fo = FitOptions::default();
        match fit_ideal_loop(l, Some(report.ms), &fo) {
            Ok(f) => {
                ideal = Some(IdealCurve {
                    omega_1: f.omega_1,
                    omega_a: f.omega_a,
                    ms: f.ms,
                })
            }
            Err(e) => warnings.push(format!("ideal prototype (Eq. 11) not fitted: {e}")),
        }
        match fit_realizable_loop(l, &fo) {
            Ok(f) => {
                realizable = Some(RealizableCurve {
                    omega_1: f.omega_1,
                    omega_2: f.omega_2,
                    omega_a: f.omega_a,
                })
            }
            Err(e) => warnings.push(format!("realizable prototype (Eq. 16) not fitted: {e}")),
        }
    }
    (ideal, realizable)
}

/// The frequency axis [w_min, w_max], rad/s: the given ends, else the
/// decades around 0.1–100 rad/s widened to Ω₁/3 and 3Ω₁, Ω_a/3 and 3Ω_a, and
/// ω_Ms/30 and 30ω_Ms (`wpk`); refused when not increasing.
fn frequency_range(
    opts: &SensitivityPlotOptions,
    omega_1: Option<f64>,
    omega_a: Option<f64>,
    wpk: Option<f64>,
) -> Result<[f64; 2]> {
    let mut lo = 0.1f64;
    let mut hi = 100.0f64;
    for (w, f_lo, f_hi) in [
        (omega_1, 1.0 / 3.0, 3.0),
        (omega_a, 1.0 / 3.0, 3.0),
        (wpk, 1.0 / 30.0, 30.0),
    ] {
        if let Some(w) = w {
            lo = lo.min(w * f_lo);
            hi = hi.max(w * f_hi);
        }
    }
    let [mut w_min, mut w_max] = decades(lo, hi);
    if let Some(w) = opts.w_min {
        w_min = w;
    }
    if let Some(w) = opts.w_max {
        w_max = w;
    }
    if w_max <= w_min {
        return Err(Error::invalid(
            "w_max",
            format!("is {w_max}; must be above w_min = {w_min} rad/s"),
        ));
    }
    Ok([w_min, w_max])
}

/// Samples the loop and fits the prototypes. Errors name `w_min`, `w_max`,
/// `points`, `omega_1`, `omega_a`; a failed prototype fit is a warning.
pub fn sensitivity_data(
    l: &dyn LoopResponse,
    report: &AnalysisReport,
    opts: &SensitivityPlotOptions,
) -> Result<SensitivityData> {
    check_options(opts)?;
    let mut warnings = Vec::new();
    let (ideal, realizable) = match l.continuous() {
        Some(c) => fit_curves(c, report, opts, &mut warnings),
        None => (None, None),
    };
    let omega_1 = opts.omega_1.or(ideal.map(|f| f.omega_1));
    let omega_a = opts.omega_a.or(ideal.map(|f| f.omega_a));
    let wpk = report.ms_freq.filter(|w| w.is_finite() && *w > 0.0);
    let [w_min, mut w_max] = frequency_range(opts, omega_1, omega_a, wpk)?;
    if let Some(top) = l.top_frequency() {
        if w_min >= top {
            return Err(Error::invalid(
                "w_min",
                format!("is {w_min}; a discrete loop's figure ends at π/T = {top} rad/s"),
            ));
        }
        w_max = w_max.min(top);
    }
    let w = below_top(l, logspace(w_min, w_max, opts.points));
    let resp = l.on(&w);
    let finite = |v: Vec<[f64; 2]>| -> Vec<[f64; 2]> {
        v.into_iter()
            .filter(|p| p[0].is_finite() && p[1].is_finite())
            .map(|p| [sig(p[0]), sig(p[1])])
            .collect()
    };
    let s_db = finite(
        w.iter()
            .zip(&resp)
            .map(|(&wk, lk)| [wk, -db((1.0 + lk).norm())])
            .collect(),
    );
    let t_db = opts.show_t.then(|| {
        finite(
            w.iter()
                .zip(&resp)
                .map(|(&wk, lk)| [wk, db(lk.norm() / (1.0 + lk).norm())])
                .collect(),
        )
    });
    let l_db = opts.show_l.then(|| {
        finite(
            w.iter()
                .zip(&resp)
                .map(|(&wk, lk)| [wk, db(lk.norm())])
                .collect(),
        )
    });
    Ok(SensitivityData {
        title: opts
            .title
            .clone()
            .unwrap_or_else(|| "Sensitivity magnitude (cf. Grauer Figs. 6, 9)".into()),
        w_range: [w_min, w_max],
        s_db,
        t_db,
        l_db,
        ms: report.ms,
        ms_freq: report.ms_freq,
        ideal,
        realizable,
        omega_1,
        omega_a,
        warnings,
    })
}

/// Refuses a frequency range that is not positive, finite and increasing
/// and an M_s that is not positive and finite.
fn check_sensitivity_data(d: &SensitivityData) -> Result<()> {
    let [w_min, w_max] = d.w_range;
    if !(w_min.is_finite() && w_min > 0.0 && w_max.is_finite() && w_max > w_min) {
        return Err(Error::invalid(
            "sensitivity.w_range",
            format!("is [{w_min}, {w_max}]; must be positive, finite and increasing (rad/s)"),
        ));
    }
    if !(d.ms.is_finite() && d.ms > 0.0) {
        return Err(Error::invalid(
            "sensitivity.ms",
            format!("is {}; must be a positive, finite M_s", d.ms),
        ));
    }
    Ok(())
}

/// The magnitude axis, dB: the data of |S| and |T| inside the frequency
/// range, at least [−20, max(M_s, 6 dB) + 4], to 20 dB with |L|,
/// within [DB_FLOOR, DB_CEIL_L], rounded out to 10 and 5 dB.
fn y_window(d: &SensitivityData, ms_db: f64) -> [f64; 2] {
    let [w_min, w_max] = d.w_range;
    let in_band = |v: &[[f64; 2]]| {
        finite_range(
            v.iter()
                .filter(|p| p[0] >= w_min && p[0] <= w_max)
                .map(|p| p[1]),
        )
    };
    let mut y = [-20.0f64, ms_db.max(6.0) + 4.0];
    for r in [Some(in_band(&d.s_db)), d.t_db.as_deref().map(in_band)]
        .into_iter()
        .flatten()
        .flatten()
    {
        y[0] = y[0].min(r[0]);
        y[1] = y[1].max(r[1] + 2.0);
    }
    if d.l_db.is_some() {
        y[1] = y[1].max(20.0);
    }
    y[0] = (y[0].max(DB_FLOOR) / 10.0).floor() * 10.0;
    y[1] = ((y[1].min(DB_CEIL_L)) / 5.0).ceil() * 5.0;
    y
}

/// The vertices (ω rad/s, dB) from `w_min` to `w_max` of the ideal
/// prototype `f` (Eq. 11).
fn ideal_vertices(f: &IdealCurve, w_min: f64, w_max: f64) -> Vec<(f64, f64)> {
    // Exact vertices of the piecewise-linear (log-log) Eq. 11, with the
    // step at Ω_a drawn vertical.
    let mut v: Vec<(f64, f64)> = Vec::new();
    let o1 = f.omega_1.min(f.omega_a);
    v.push((
        w_min,
        db(ideal_prototype(w_min, f.omega_1, f.omega_a, f.ms)),
    ));
    if o1 > w_min {
        v.push((o1, db(ideal_prototype(o1, f.omega_1, f.omega_a, f.ms))));
    }
    v.push((
        f.omega_a,
        db(ideal_prototype(f.omega_a, f.omega_1, f.omega_a, f.ms)),
    ));
    v.push((f.omega_a, 0.0));
    v.push((w_max, 0.0));
    v.retain(|p| p.0 >= w_min);
    v
}

/// M_s (absolute `d.ms`, `ms_db` in dB) as a marked point at its frequency,
/// or as a dotted level when it is approached only as ω → ∞.
fn ms_mark(
    d: &SensitivityData,
    ms_db: f64,
    st: &mut Styles,
    series: &mut Vec<Series>,
    notes: &mut Vec<Note>,
) {
    let [w_min, w_max] = d.w_range;
    if let Some(wp) = d.ms_freq.filter(|w| w.is_finite() && *w > 0.0) {
        series.push(Series::markers(
            format!("M_s = {} ({} dB)", num(d.ms), num(ms_db)),
            vec![(wp, ms_db)],
            st.fixed((0xD5, 0x5E, 0x00), None, 1),
            Mark::Diamond,
            5,
        ));
        notes.push(Note {
            at: (wp, ms_db),
            offset: (9, -10),
            text: format!("M_s at {} rad/s", num(wp)),
            anchor_right: false,
        });
    } else {
        series.push(Series::line(
            format!("M_s = {} ({} dB), as ω → ∞", num(d.ms), num(ms_db)),
            vec![(w_min, ms_db), (w_max, ms_db)],
            st.fixed((0xD5, 0x5E, 0x00), Some("1 3"), 1),
        ));
    }
}

/// The fitted prototypes' lines (each takes its data colour even when
/// absent, so the colours do not depend on which fits succeeded).
fn prototype_series(d: &SensitivityData, st: &mut Styles, series: &mut Vec<Series>) {
    let [w_min, w_max] = d.w_range;
    let w_plot = logspace(w_min, w_max, 400);
    if let Some(f) = d.ideal {
        let v = ideal_vertices(&f, w_min, w_max);
        series.push(Series::line(
            format!(
                "ideal prototype, Eq. 11 (Ω̂₁ = {}, Ω̂a = {} rad/s)",
                num(f.omega_1),
                num(f.omega_a)
            ),
            v,
            st.data(),
        ));
    } else {
        st.data();
    }
    if let Some(f) = d.realizable {
        let v = w_plot
            .iter()
            .map(|&w| {
                (
                    w,
                    db(realizable_prototype(w, f.omega_1, f.omega_2, f.omega_a)),
                )
            })
            .collect();
        series.push(Series::line(
            format!(
                "realizable prototype, Eq. 16 (Ω̂₁ = {}, Ω̂₂ = {}, Ω̂a = {})",
                num(f.omega_1),
                num(f.omega_2),
                num(f.omega_a)
            ),
            v,
            st.data(),
        ));
    } else {
        st.data();
    }
}

/// Draws saved sensitivity data.
pub fn render_sensitivity(d: &SensitivityData) -> Result<Figure> {
    check_sensitivity_data(d)?;
    let [w_min, w_max] = d.w_range;
    let ms_db = db(d.ms);
    let pts = |v: &[[f64; 2]]| v.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>();
    let y = y_window(d, ms_db);
    let mut st = Styles::default();
    let mut series = Vec::new();
    let mut notes = Vec::new();
    series.push(Series::line("|S(jω)|", pts(&d.s_db), st.data()));
    prototype_series(d, &mut st, &mut series);
    if let Some(t) = &d.t_db {
        series.push(Series::line("|T(jω)|", pts(t), st.data()));
    }
    if let Some(l) = &d.l_db {
        series.push(Series::line("|L(jω)|", pts(l), st.data()));
    }
    series.push(Series::unlabelled_line(
        vec![(w_min, 0.0), (w_max, 0.0)],
        st.reference(0x70, None),
    ));
    for (w, name) in [(d.omega_1, "Ω₁"), (d.omega_a, "Ωa")] {
        if let Some(w) = w.filter(|w| w.is_finite() && *w > 0.0) {
            series.push(Series::line(
                format!("{name} = {} rad/s", num(w)),
                vec![(w, y[0]), (w, y[1])],
                st.reference(
                    if name == "Ω₁" { 0x55 } else { 0x90 },
                    Some(if name == "Ω₁" { "6 3" } else { "2 2" }),
                ),
            ));
        }
    }
    ms_mark(d, ms_db, &mut st, &mut series, &mut notes);
    let panel = Panel {
        caption: None,
        x: Axis::log("frequency ω, rad/s", [w_min, w_max]),
        y: Axis::linear("magnitude, dB", y),
        series,
        notes,
        equal_aspect: false,
    };
    render(
        "sensitivity",
        &d.title,
        vec![panel],
        1,
        1,
        d.warnings.clone(),
    )
}

/// |S(jω)| of `l` with its fitted prototypes (paper Figs. 6, 9).
pub fn sensitivity_figure(
    l: &dyn LoopResponse,
    report: &AnalysisReport,
    opts: &SensitivityPlotOptions,
) -> Result<Figure> {
    render_sensitivity(&sensitivity_data(l, report, opts)?)
}

//! The gains of a scheduled law over one scheduling variable beside each
//! case's own optimum (issue 13): one panel per gain (k_p, k_i, and k_d
//! when the structure has one) against a scheduling variable (the law's
//! first unless another is chosen). Per case it draws the law's gain there,
//! evaluated from the reported table ([`ScheduleOutcome::gains_at`]), and
//! the gain an independent design of that case alone finds (the job run
//! without its `schedule`), joined by a thin line: how far one law is from
//! what each condition would choose for itself. A one-variable law is also
//! drawn along its variable, and a table's breakpoints as vertical lines.
//! With several scheduling variables the law's values at the cases are not
//! a curve of the plotted one (the others change from case to case), so
//! they are drawn as points only.

use serde::{Deserialize, Serialize};

use super::common::{finite_range, pad, render, Axis, Figure, Mark, Panel, Series, Styles};
use crate::design::schedule::ScheduleBasis;
use crate::design::scheduled::ScheduleOutcome;
use crate::design::{ControllerReport, EnvelopeOutcome};
use crate::error::{Error, Result};
use crate::job::PreparedEnvelope;

/// File stem of the figure (`gains.svg`).
pub const GAINS_FIGURE: &str = "gains";

/// Points of the law drawn along a one-variable law's variable.
const CURVE_POINTS: usize = 201;

/// One flight condition of the gains figure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainCase {
    /// 0-based index of the case in the job.
    pub index: usize,
    /// The case's name.
    pub name: String,
    /// The case's value of the plotted scheduling variable, in the unit
    /// the job gives it.
    pub x: f64,
    /// The law's (k_p, k_i[, k_d]) at the case (k_i in 1/s, k_d in s),
    /// from the table; null when the case's models are invalid.
    #[serde(default)]
    pub law: Option<Vec<f64>>,
    /// The gains (same units) of the case's independent design; null when
    /// that design failed.
    #[serde(default)]
    pub optimum: Option<Vec<f64>>,
}

/// The law at one value of the plotted variable (one-variable laws).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainCurvePoint {
    /// The variable's value, in the job's unit.
    pub x: f64,
    /// (k_p, k_i[, k_d]) there (k_i in 1/s, k_d in s).
    pub gains: Vec<f64>,
}

/// What the gains figure draws (saved beside the SVG).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleGainsData {
    /// Figure title.
    pub title: String,
    /// The plotted scheduling variable's name.
    pub variable: String,
    /// Gains per controller: 2 (k_p, k_i) or 3 (k_p, k_i, k_d).
    pub n_gains: usize,
    /// Every case of the job, in index order.
    pub cases: Vec<GainCase>,
    /// The law along the variable (one-variable laws; empty otherwise).
    #[serde(default)]
    pub curve: Vec<GainCurvePoint>,
    /// The table's breakpoints in the variable (piecewise-linear laws).
    #[serde(default)]
    pub breakpoints: Vec<f64>,
}

/// (k_p, k_i[, k_d]) of a controller.
fn gains_of(c: &ControllerReport) -> Vec<f64> {
    let mut g = vec![c.kp, c.ki];
    g.extend(c.kd);
    g
}

/// The position of `variable` (default: the first) among the law's.
fn variable_index(law: &ScheduleOutcome, variable: Option<&str>) -> Result<usize> {
    match variable {
        None => Ok(0),
        Some(v) => law.variables.iter().position(|n| n == v).ok_or_else(|| {
            Error::invalid(
                "variable",
                format!(
                    "is {v:?}; the law's scheduling variables are {:?}",
                    law.variables
                ),
            )
        }),
    }
}

/// The gains figure's data of a scheduled envelope: `scheduled` is the
/// law's run of `prepared`, `independent` the same cases designed one by
/// one ([`crate::job::run_independent`]); `variable` is the plotted
/// scheduling variable (default: the law's first). Errors name `schedule`
/// (not a scheduled envelope), `variable` and `cases` (runs of other jobs).
pub fn schedule_gains_data(
    prepared: &PreparedEnvelope,
    scheduled: &EnvelopeOutcome,
    independent: &EnvelopeOutcome,
    variable: Option<&str>,
) -> Result<ScheduleGainsData> {
    let not_scheduled = || {
        Error::invalid(
            "schedule",
            "the envelope has no gain law: the gains figure is of scheduled envelopes",
        )
    };
    let law = scheduled.schedule.as_ref().ok_or_else(not_scheduled)?;
    let (_, points) = prepared.law.as_ref().ok_or_else(not_scheduled)?;
    let v = variable_index(law, variable)?;
    let n = points.len();
    if scheduled.cases.len() != n || independent.cases.len() != n {
        return Err(Error::invalid(
            "cases",
            format!(
                "the job has {n} cases, the law's run {} and the independent run {}: not runs of one job",
                scheduled.cases.len(),
                independent.cases.len()
            ),
        ));
    }
    let mut cases = Vec::with_capacity(n);
    for (i, sigma) in points.iter().enumerate() {
        let mine = &scheduled.cases[i];
        let law_gains = match mine.controller {
            Some(_) => Some(
                law.gains_at(sigma)
                    .map_err(|e| e.within(&format!("cases[{i}]")))?,
            ),
            None => None,
        };
        let own = &independent.cases[i];
        cases.push(GainCase {
            index: i,
            name: mine.name.clone(),
            x: sigma[v],
            law: law_gains,
            optimum: own
                .controller
                .as_ref()
                .filter(|_| own.error.is_none())
                .map(gains_of),
        });
    }
    let breakpoints = match &law.basis {
        ScheduleBasis::PiecewiseLinear { breakpoints } => {
            breakpoints.get(v).cloned().unwrap_or_default()
        }
        ScheduleBasis::Polynomial { .. } => Vec::new(),
    };
    let curve = if law.variables.len() == 1 {
        law_curve(law, &cases, &breakpoints)?
    } else {
        Vec::new()
    };
    Ok(ScheduleGainsData {
        title: format!(
            "Scheduled law's gains over {} beside each case's own optimum",
            law.variables[v]
        ),
        variable: law.variables[v].clone(),
        n_gains: law.table.first().map_or(0, |e| e.gains.len()),
        cases,
        curve,
        breakpoints,
    })
}

/// A one-variable law from the table at [`CURVE_POINTS`] values spanning
/// the cases and the breakpoints.
fn law_curve(
    law: &ScheduleOutcome,
    cases: &[GainCase],
    breakpoints: &[f64],
) -> Result<Vec<GainCurvePoint>> {
    let xs = cases
        .iter()
        .filter(|c| c.law.is_some())
        .map(|c| c.x)
        .chain(breakpoints.iter().copied());
    let Some([a, b]) = finite_range(xs) else {
        return Ok(Vec::new());
    };
    (0..CURVE_POINTS)
        .map(|k| {
            let x = a + (b - a) * k as f64 / (CURVE_POINTS - 1) as f64;
            Ok(GainCurvePoint {
                x,
                gains: law.gains_at(&[x])?,
            })
        })
        .collect()
}

/// Refuses data the figure cannot draw; errors name the field.
fn check(d: &ScheduleGainsData) -> Result<()> {
    if !(2..=3).contains(&d.n_gains) {
        return Err(Error::invalid(
            "n_gains",
            format!("is {}; a PI/lead has 2 gains, a PID 3", d.n_gains),
        ));
    }
    let bad_len = |v: &Option<Vec<f64>>| v.as_ref().is_some_and(|g| g.len() != d.n_gains);
    for (i, c) in d.cases.iter().enumerate() {
        if !c.x.is_finite() {
            return Err(Error::invalid(
                format!("cases[{i}].x"),
                format!("is {}; must be finite", c.x),
            ));
        }
        for (field, v) in [("law", &c.law), ("optimum", &c.optimum)] {
            if bad_len(v) {
                return Err(Error::invalid(
                    format!("cases[{i}].{field}"),
                    format!("must hold {} gains", d.n_gains),
                ));
            }
        }
    }
    if let Some(i) = d.curve.iter().position(|p| p.gains.len() != d.n_gains) {
        return Err(Error::invalid(
            format!("curve[{i}].gains"),
            format!("must hold {} gains", d.n_gains),
        ));
    }
    if d.cases
        .iter()
        .all(|c| c.law.is_none() && c.optimum.is_none())
    {
        return Err(Error::invalid(
            "cases",
            "no case has the law's or its own gains: nothing to plot",
        ));
    }
    Ok(())
}

/// Axis label (with units) and caption of gain g.
fn gain_axis(g: usize) -> (&'static str, &'static str) {
    match g {
        0 => ("proportional gain k_p (loop units)", "k_p"),
        1 => ("integral gain k_i, 1/s", "k_i"),
        _ => ("derivative gain k_d, s", "k_d"),
    }
}

/// Base colours of the figure's series (nudged per panel to stay unique).
const LAW: (u8, u8, u8) = (0x11, 0x11, 0x11);
const OWN: (u8, u8, u8) = (0x00, 0x72, 0xB2);
const CURVE: (u8, u8, u8) = (0xD5, 0x5E, 0x00);

/// The y window of gain g: every drawn value, padded.
fn gain_window(d: &ScheduleGainsData, g: usize) -> [f64; 2] {
    let values = d
        .cases
        .iter()
        .flat_map(|c| [c.law.as_ref(), c.optimum.as_ref()])
        .flatten()
        .chain(d.curve.iter().map(|p| &p.gains))
        .map(|v| v[g]);
    pad(finite_range(values).unwrap_or([0.0, 1.0]), 0.08)
}

/// The panel of gain g in the x window `x`; only the first panel's
/// series carry legend labels (the panels share one legend).
fn gain_panel(d: &ScheduleGainsData, g: usize, x: [f64; 2], st: &mut Styles) -> Panel {
    let (y_label, caption) = gain_axis(g);
    let y = gain_window(d, g);
    let at = |pick: fn(&GainCase) -> Option<&Vec<f64>>| -> Vec<(f64, f64)> {
        d.cases
            .iter()
            .filter_map(|c| pick(c).map(|v| (c.x, v[g])))
            .collect()
    };
    let gaps: Vec<(f64, f64)> = d
        .cases
        .iter()
        .filter_map(|c| Some((c.x, c.optimum.as_ref()?[g], c.law.as_ref()?[g])))
        .flat_map(|(x, own, law)| [(x, own), (x, law), (f64::NAN, f64::NAN)])
        .collect();
    let mut series = vec![
        Series::line(
            "law − own optimum at a case",
            gaps,
            st.reference(0x90, None),
        ),
        Series::markers(
            "each case's own optimum (independent design)",
            at(|c| c.optimum.as_ref()),
            st.fixed(OWN, None, 1),
            Mark::Triangle,
            5,
        ),
        Series::markers(
            "the law at each case (from its table)",
            at(|c| c.law.as_ref()),
            st.fixed(LAW, None, 1),
            Mark::Circle,
            4,
        ),
    ];
    if !d.curve.is_empty() {
        series.push(Series::line(
            format!("the law along {}", d.variable),
            d.curve.iter().map(|p| (p.x, p.gains[g])).collect(),
            st.fixed(CURVE, Some("9 4"), 2),
        ));
    }
    if !d.breakpoints.is_empty() {
        let lines = d
            .breakpoints
            .iter()
            .flat_map(|&b| [(b, y[0]), (b, y[1]), (f64::NAN, f64::NAN)])
            .collect();
        series.push(Series::line(
            format!("table breakpoints in {}", d.variable),
            lines,
            st.reference(0x50, Some("2 3")),
        ));
    }
    if g > 0 {
        for s in &mut series {
            s.label = None;
        }
    }
    Panel {
        caption: Some(caption.into()),
        x: Axis::linear(
            format!("{} (scheduling variable, unit as in the cases)", d.variable),
            x,
        ),
        y: Axis::linear(y_label, y),
        series,
        notes: Vec::new(),
        equal_aspect: false,
    }
}

/// Draws saved gains data: one panel per gain, side by side.
pub fn render_schedule_gains(d: &ScheduleGainsData) -> Result<Figure> {
    check(d)?;
    let xs = d
        .cases
        .iter()
        .filter(|c| c.law.is_some() || c.optimum.is_some())
        .map(|c| c.x)
        .chain(d.curve.iter().map(|p| p.x))
        .chain(d.breakpoints.iter().copied());
    let x = pad(finite_range(xs).unwrap_or([0.0, 1.0]), 0.05);
    let mut st = Styles::default();
    let panels: Vec<Panel> = (0..d.n_gains)
        .map(|g| gain_panel(d, g, x, &mut st))
        .collect();
    let mut warnings = Vec::new();
    let no_own = d
        .cases
        .iter()
        .filter(|c| c.law.is_some() && c.optimum.is_none())
        .count();
    if no_own > 0 {
        warnings.push(format!(
            "{no_own} of {} cases have no independent optimum (their own design failed): the law only",
            d.cases.len()
        ));
    }
    render(GAINS_FIGURE, &d.title, panels, 1, d.n_gains, warnings)
}

/// The gains figure of a scheduled envelope (see [`schedule_gains_data`]).
pub fn schedule_gains_figure(
    prepared: &PreparedEnvelope,
    scheduled: &EnvelopeOutcome,
    independent: &EnvelopeOutcome,
    variable: Option<&str>,
) -> Result<Figure> {
    render_schedule_gains(&schedule_gains_data(
        prepared,
        scheduled,
        independent,
        variable,
    )?)
}

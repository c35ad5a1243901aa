//! A flight envelope: many linearized flight conditions, each designed (or,
//! with its own controller, analysed), in parallel, then the point-cloud
//! fit of (p_u, M_s) over all of them — Grauer's Figs. 7 and 10 (the X-59
//! study linearized 1303 conditions).
//!
//! Cases run on a rayon pool of `workers` threads; `on_case` sees each
//! result as it finishes (any order), the returned outcome holds them in
//! index order. A case that no controller can stabilize is a result with
//! `error` set, not a failure of the envelope; cancellation and the
//! deadline stop all cases within one SOCP solve.

use std::sync::Mutex;
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use super::control::RunControl;
use super::design_with;
use super::problem::DesignProblem;
use super::report::ControllerReport;
use crate::analysis::{analyze, unstable_poles, AnalysisOptions};
use crate::error::{Error, Result};
use crate::limits::{fit_cloud, CloudFit, CloudPoint};
use crate::lti::OpenLoop;

/// Largest number of cases one envelope may hold.
pub const MAX_ENVELOPE_CASES: usize = 10_000;

/// One flight condition.
#[derive(Debug, Clone)]
pub struct EnvelopeCase {
    /// Free text (e.g. "M0.9 h40kft"); defaults to `case[i]`.
    pub name: String,
    /// Everything in the loop except the controller.
    pub plant: OpenLoop,
    /// When given the case is analysed with it (plant · controller);
    /// otherwise the controller is designed from the template.
    pub controller: Option<OpenLoop>,
}

/// How a case was handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CaseMode {
    Analyzed,
    Designed,
}

/// The result of one case.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseResult {
    pub index: usize,
    pub name: String,
    pub mode: CaseMode,
    /// Σ Re p_u of the plant, rad/s (the cloud's abscissa).
    pub p_u: f64,
    /// Peak sensitivity (None when the case failed).
    pub ms: Option<f64>,
    pub mt: Option<f64>,
    pub closed_loop_stable: Option<bool>,
    /// Smallest upper and largest lower gain margin, dB; smallest |phase
    /// margin|, degrees.
    pub gain_margin_upper_db: Option<f64>,
    pub gain_margin_lower_db: Option<f64>,
    pub phase_margin_deg: Option<f64>,
    /// The designed controller (design mode).
    pub controller: Option<ControllerReport>,
    pub error: Option<String>,
    pub elapsed_ms: f64,
}

/// All results and the cloud fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EnvelopeOutcome {
    /// In index order.
    pub cases: Vec<CaseResult>,
    /// Fit over the stable cases (None with fewer than 2 usable points).
    pub fit: Option<CloudFit>,
    pub warnings: Vec<String>,
    pub elapsed_ms: f64,
}

/// Runs every case (see the module docs). `template` designs the cases
/// without a controller (its `plant` is replaced by each case's); it is
/// required when such a case exists. `workers` ≥ 1 threads.
pub fn run_envelope(
    cases: &[EnvelopeCase],
    template: Option<&DesignProblem>,
    workers: usize,
    control: &RunControl,
    on_case: impl Fn(&CaseResult) + Sync,
) -> Result<EnvelopeOutcome> {
    let t0 = Instant::now();
    if cases.is_empty() {
        return Err(Error::invalid(
            "cases",
            "give at least one flight condition",
        ));
    }
    if cases.len() > MAX_ENVELOPE_CASES {
        return Err(Error::invalid(
            "cases",
            format!("{} cases; the limit is {MAX_ENVELOPE_CASES}", cases.len()),
        ));
    }
    if let Some(i) = cases.iter().position(|c| c.controller.is_none()) {
        match template {
            None => {
                return Err(Error::invalid(
                    format!("cases[{i}].controller"),
                    "is absent and no design section was given: give a controller to analyse or a design to run",
                ))
            }
            Some(t) => t.validate()?,
        }
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(workers.max(1))
        .build()
        .map_err(|e| Error::numerical("envelope worker pool", e.to_string()))?;
    // The first interrupt stops the other cases.
    let interrupt: Mutex<Option<Error>> = Mutex::new(None);
    let stop = |e: Error| {
        if let Ok(mut g) = interrupt.lock() {
            g.get_or_insert(e);
        }
    };
    let results: Vec<Option<CaseResult>> = pool.install(|| {
        cases
            .par_iter()
            .enumerate()
            .map(|(index, case)| {
                if interrupt.lock().map_or(true, |g| g.is_some()) {
                    return None;
                }
                if let Err(e) = control.check() {
                    stop(e);
                    return None;
                }
                match run_case(index, case, template, control) {
                    Ok(r) => {
                        on_case(&r);
                        Some(r)
                    }
                    Err(e) => {
                        stop(e);
                        None
                    }
                }
            })
            .collect()
    });
    if let Some(e) = interrupt.into_inner().ok().flatten() {
        return Err(e);
    }
    let cases: Vec<CaseResult> = results.into_iter().flatten().collect();
    let points: Vec<CloudPoint> = cases
        .iter()
        .filter(|c| c.closed_loop_stable == Some(true))
        .filter_map(|c| c.ms.map(|ms| CloudPoint { p_u: c.p_u, ms }))
        .collect();
    let mut warnings = Vec::new();
    let failed = cases.iter().filter(|c| c.error.is_some()).count();
    if failed > 0 {
        warnings.push(format!(
            "{failed} of {} cases gave no stable loop and are left out of the fit",
            cases.len()
        ));
    }
    let fit = if points.len() >= 2 {
        match fit_cloud(&points) {
            Ok(f) => Some(f),
            Err(e) => {
                warnings.push(format!("cloud fit not computed: {e}"));
                None
            }
        }
    } else {
        warnings.push(format!(
            "cloud fit needs at least 2 stable cases; {} available",
            points.len()
        ));
        None
    };
    Ok(EnvelopeOutcome {
        cases,
        fit,
        warnings,
        elapsed_ms: t0.elapsed().as_secs_f64() * 1e3,
    })
}

/// One case; Err only for interrupts and invalid input (a case that cannot
/// be stabilized is an Ok result with `error`).
fn run_case(
    index: usize,
    case: &EnvelopeCase,
    template: Option<&DesignProblem>,
    control: &RunControl,
) -> Result<CaseResult> {
    let t0 = Instant::now();
    let p_u: f64 = unstable_poles(&case.plant).iter().map(|p| p.re).sum();
    let mut r = CaseResult {
        index,
        name: case.name.clone(),
        mode: CaseMode::Analyzed,
        p_u,
        ms: None,
        mt: None,
        closed_loop_stable: None,
        gain_margin_upper_db: None,
        gain_margin_lower_db: None,
        phase_margin_deg: None,
        controller: None,
        error: None,
        elapsed_ms: 0.0,
    };
    let analysis = match (&case.controller, template) {
        (Some(c), _) => {
            let blocks: Vec<_> = case
                .plant
                .blocks()
                .iter()
                .chain(c.blocks())
                .cloned()
                .collect();
            let l = OpenLoop::new(blocks).map_err(|e| e.within(&format!("cases[{index}]")))?;
            match analyze(&l, &AnalysisOptions::default()) {
                Ok(a) => Some(a),
                Err(e @ Error::Precondition { .. }) => {
                    r.error = Some(e.within(&format!("cases[{index}]")).to_string());
                    None
                }
                Err(e) => return Err(e),
            }
        }
        (None, Some(t)) => {
            r.mode = CaseMode::Designed;
            let mut p = t.clone();
            p.plant = case.plant.clone();
            match design_with(&p, control) {
                Ok(d) => {
                    r.controller = Some(d.controller.clone());
                    Some(d.analysis)
                }
                Err(e @ Error::Precondition { .. }) => {
                    r.error = Some(e.to_string());
                    None
                }
                Err(e) if e.is_interrupt() => return Err(e),
                Err(e) => {
                    r.error = Some(e.to_string());
                    None
                }
            }
        }
        (None, None) => {
            return Err(Error::invalid(
                format!("cases[{index}].controller"),
                "is absent and no design section was given",
            ))
        }
    };
    if let Some(a) = analysis {
        r.ms = Some(a.ms);
        r.mt = Some(a.mt);
        r.closed_loop_stable = Some(a.closed_loop_stable);
        if !a.closed_loop_stable {
            r.error = Some("the closed loop is unstable".into());
        }
        use crate::analysis::MarginSide;
        r.gain_margin_upper_db = a
            .gain_margins
            .iter()
            .filter(|g| g.side == MarginSide::Upper)
            .map(|g| g.db)
            .reduce(f64::min);
        r.gain_margin_lower_db = a
            .gain_margins
            .iter()
            .filter(|g| g.side == MarginSide::Lower)
            .map(|g| g.db)
            .reduce(f64::max);
        r.phase_margin_deg =
            a.phase_margins
                .iter()
                .map(|p| p.deg)
                .reduce(|x, y| if y.abs() < x.abs() { y } else { x });
    }
    r.elapsed_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(r)
}

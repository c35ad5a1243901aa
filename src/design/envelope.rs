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
use super::problem::DesignProblem;
use super::report::ControllerReport;
use super::{design_reporting_from, LimitDepth};
use crate::analysis::requirements::{LoopMargins, RequirementResult};
use crate::analysis::{analyze, unstable_poles, AnalysisOptions, AnalysisReport};
use crate::error::{Error, Result};
use crate::limits::{fit_cloud, CloudFit, CloudPoint};
use crate::lti::OpenLoop;
use crate::numerics::interrupt;

/// Largest number of cases one envelope may hold.
pub const MAX_ENVELOPE_CASES: usize = 10_000;

/// Most threads one envelope may use (`workers`); more than the machine's
/// cores only adds switching, and each thread costs a stack.
pub const MAX_ENVELOPE_WORKERS: usize = 256;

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

/// A flight condition whose models could not be built: it is reported as a
/// result with `error` set, and the other cases go on.
#[derive(Debug, Clone)]
pub struct InvalidCase {
    /// The case's name.
    pub name: String,
    /// Whether the case was to be designed (it has no controller).
    pub designed: bool,
    /// Names the field, e.g. `cases[3].plant.blocks[0].tf.den`.
    pub error: Error,
}

/// A flight condition as given: its models, or why they could not be built.
pub type CaseInput = std::result::Result<EnvelopeCase, InvalidCase>;

/// How a case was handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CaseMode {
    /// Analysed with its own controller.
    Analyzed,
    /// Designed from the template.
    Designed,
}

/// The result of one case.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseResult {
    /// Position of the case in the input.
    pub index: usize,
    /// The case's name.
    pub name: String,
    /// Analysed or designed.
    pub mode: CaseMode,
    /// Σ Re p_u of the plant, rad/s (the cloud's abscissa; None when the
    /// plant could not be built).
    pub p_u: Option<f64>,
    /// Peak sensitivity M_s (None when the case failed).
    pub ms: Option<f64>,
    /// Peak complementary sensitivity M_t (None when the case failed).
    pub mt: Option<f64>,
    /// Whether the closed loop is stable (None when the case failed before the analysis).
    pub closed_loop_stable: Option<bool>,
    /// Smallest upper gain margin, dB (None without an upper crossover).
    pub gain_margin_upper_db: Option<f64>,
    /// Largest lower gain margin, dB (negative; None without a lower
    /// crossover).
    pub gain_margin_lower_db: Option<f64>,
    /// The phase margin of smallest magnitude, degrees (None without a
    /// gain crossover).
    pub phase_margin_deg: Option<f64>,
    /// The designed controller (design mode; of a scheduled envelope, the
    /// law at this case).
    pub controller: Option<ControllerReport>,
    /// Stein's estimate of M_s for this case's p_u and Ω_a (Eq. 12c;
    /// designed cases whose limit section could be made).
    pub stein_ms: Option<f64>,
    /// The loop's disk margins (the balanced disk; empty without a loop).
    pub disk_margins: Vec<crate::analysis::DiskMargin>,
    /// The job's clearance requirements checked on the case's loop (empty
    /// without `requirements`, or without a loop).
    pub requirements: Vec<RequirementResult>,
    /// With the job's `time_response`: the closed loop's step responses
    /// (None without the section, or with the reason in `warnings`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_response: Option<crate::analysis::time_response::TimeResponse>,
    /// What the case's result could not include (e.g. why there is no
    /// `time_response`); the case's numbers stand.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// Why the case gave no stable loop (invalid models, no stabilizing
    /// controller, an unstable closed loop).
    pub error: Option<String>,
    /// Wall time of the case, ms.
    pub elapsed_ms: f64,
}

/// All results and the cloud fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EnvelopeOutcome {
    /// In index order.
    pub cases: Vec<CaseResult>,
    /// Fit over the stable cases (None with fewer than 2 usable points).
    pub fit: Option<CloudFit>,
    /// Cases left out of the fit, and why a fit was not computed.
    pub warnings: Vec<String>,
    /// Wall time of the whole envelope, ms.
    pub elapsed_ms: f64,
    /// The gain law of a scheduled envelope (None: each case designed on
    /// its own).
    pub schedule: Option<super::scheduled::ScheduleOutcome>,
    /// With `requirements`: the cases that fail clearance (a clearance
    /// requirement failed, or no loop), in index order.
    pub clearance_failed: Vec<usize>,
}

/// Runs every case (see the module docs). `template` designs the cases
/// without a controller (its `plant` is replaced by each case's); it is
/// required when such a case exists. `workers` threads, 1 to
/// [`MAX_ENVELOPE_WORKERS`] (no more than there are cases are started).
/// The thread's [`interrupt`] watch, if any, is carried to every case.
/// `control`'s progress hook is not called: the cases' outer iterations
/// would interleave from every worker, and `on_case` is the progress here.
/// Err only for invalid job-level input (no cases, too many, no template)
/// and interrupts; a case that fails is a result with `error` set.
pub fn run_envelope(
    cases: &[CaseInput],
    template: Option<&DesignProblem>,
    workers: usize,
    control: &RunControl,
    on_case: impl Fn(&CaseResult) + Sync,
) -> Result<EnvelopeOutcome> {
    let t0 = Instant::now();
    check_job(cases, template, workers)?;
    let control = &control.without_progress();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(workers.clamp(1, cases.len()))
        .build()
        .map_err(|e| Error::numerical("envelope worker pool", e.to_string()))?;
    let watch = interrupt::current();
    // The first interrupt stops the other cases.
    let interrupt: Mutex<Option<Error>> = Mutex::new(None);
    let stop = |e: Error| {
        if let Ok(mut g) = interrupt.lock() {
            g.get_or_insert(e);
        }
    };
    let results: Vec<Option<CaseResult>> = pool.install(|| {
        cases
            .par_chunks(CONTINUATION_BLOCK)
            .enumerate()
            .flat_map_iter(|(b, block)| {
                let _watch = watch.clone().map(interrupt::watch);
                let mut hint: Option<Vec<f64>> = None;
                let mut out = Vec::with_capacity(block.len());
                for (k, case) in block.iter().enumerate() {
                    let index = b * CONTINUATION_BLOCK + k;
                    if interrupt.lock().map_or(true, |g| g.is_some()) {
                        out.push(None);
                        continue;
                    }
                    let result = control.check().and_then(|()| match case {
                        Ok(c) => run_case(index, c, template, control, hint.take()),
                        Err(bad) => Ok(invalid_result(index, bad)),
                    });
                    // A result computed past the interrupt may be partial.
                    match result.and_then(|r| interrupt::check().map(|()| r)) {
                        Ok(r) => {
                            on_case(&r);
                            hint = r.controller.as_ref().map(gains_of);
                            out.push(Some(r));
                        }
                        Err(e) => {
                            stop(e);
                            out.push(None);
                        }
                    }
                }
                out
            })
            .collect()
    });
    if let Some(e) = interrupt.into_inner().ok().flatten() {
        return Err(e);
    }
    let cases: Vec<CaseResult> = results.into_iter().flatten().collect();
    let (fit, warnings) = fit_stable_cases(&cases);
    Ok(EnvelopeOutcome {
        cases,
        fit,
        warnings,
        elapsed_ms: t0.elapsed().as_secs_f64() * 1e3,
        schedule: None,
        clearance_failed: Vec::new(),
    })
}

/// The job-level checks: 1 to [`MAX_ENVELOPE_CASES`] cases, 1 to
/// [`MAX_ENVELOPE_WORKERS`] workers, a valid template when a case is to
/// be designed (its settings; each case's plant is checked with the case).
fn check_job(cases: &[CaseInput], template: Option<&DesignProblem>, workers: usize) -> Result<()> {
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
    if !(1..=MAX_ENVELOPE_WORKERS).contains(&workers) {
        return Err(Error::invalid(
            "workers",
            format!("is {workers}; give 1 to {MAX_ENVELOPE_WORKERS} threads"),
        ));
    }
    let designed = |c: &CaseInput| match c {
        Ok(c) => c.controller.is_none(),
        Err(bad) => bad.designed,
    };
    if let Some(i) = cases.iter().position(designed) {
        match template {
            None => {
                return Err(Error::invalid(
                    format!("cases[{i}].controller"),
                    "is absent and no design section was given: give a controller to analyse or a design to run",
                ))
            }
            Some(t) => t.validate_settings()?,
        }
    }
    Ok(())
}

/// The (p_u, M_s) points of the stable cases (what the cloud fit and its
/// figure use).
pub fn stable_cloud_points(cases: &[CaseResult]) -> Vec<CloudPoint> {
    cases
        .iter()
        .filter(|c| c.closed_loop_stable == Some(true))
        .filter_map(|c| {
            Some(CloudPoint {
                p_u: c.p_u?,
                ms: c.ms?,
            })
        })
        .collect()
}

/// The cloud fit over the stable cases, and the warnings of the outcome.
pub(crate) fn fit_stable_cases(cases: &[CaseResult]) -> (Option<CloudFit>, Vec<String>) {
    let points = stable_cloud_points(cases);
    let mut warnings = Vec::new();
    let failed = cases.iter().filter(|c| c.error.is_some()).count();
    if failed > 0 {
        warnings.push(format!(
            "{failed} of {} cases gave no stable loop (or were invalid) and are left out of the fit",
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
    (fit, warnings)
}

/// A case result with nothing computed yet.
pub(crate) fn blank_result(
    index: usize,
    name: &str,
    mode: CaseMode,
    p_u: Option<f64>,
) -> CaseResult {
    CaseResult {
        index,
        name: name.to_string(),
        mode,
        p_u,
        ms: None,
        mt: None,
        closed_loop_stable: None,
        gain_margin_upper_db: None,
        gain_margin_lower_db: None,
        phase_margin_deg: None,
        controller: None,
        stein_ms: None,
        disk_margins: Vec::new(),
        requirements: Vec::new(),
        time_response: None,
        warnings: Vec::new(),
        error: None,
        elapsed_ms: 0.0,
    }
}

/// The result of a case whose models could not be built.
pub(crate) fn invalid_result(index: usize, bad: &InvalidCase) -> CaseResult {
    let mode = if bad.designed {
        CaseMode::Designed
    } else {
        CaseMode::Analyzed
    };
    CaseResult {
        error: Some(bad.error.to_string()),
        ..blank_result(index, &bad.name, mode, None)
    }
}

/// Consecutive cases are designed in blocks of this many, one after
/// another, each from the previous case's gains (continuation: neighbours
/// in a swept envelope have similar plants, so those gains usually start
/// the first outer evaluation and save its sweep). The blocks run in
/// parallel; their size is fixed, so results do not depend on the number
/// of workers.
pub const CONTINUATION_BLOCK: usize = 8;

/// A designed controller's gains (k_p, k_i[, k_d]).
fn gains_of(c: &ControllerReport) -> Vec<f64> {
    let mut g = vec![c.kp, c.ki];
    g.extend(c.kd);
    g
}

/// One case (designed from `hint`, a neighbour's gains, when given); Err
/// only for interrupts (a case that is invalid or cannot be stabilized is
/// an Ok result with `error` naming why).
fn run_case(
    index: usize,
    case: &EnvelopeCase,
    template: Option<&DesignProblem>,
    control: &RunControl,
    hint: Option<Vec<f64>>,
) -> Result<CaseResult> {
    let t0 = Instant::now();
    // `+ 0.0`: an empty sum is −0.0.
    let p_u: f64 = unstable_poles(&case.plant)
        .iter()
        .map(|p| p.re)
        .sum::<f64>()
        + 0.0;
    let mut r = blank_result(index, &case.name, CaseMode::Analyzed, Some(p_u));
    let here = format!("cases[{index}]");
    let outcome = match (&case.controller, template) {
        (Some(c), _) => analyze_case(&case.plant, c).map_err(|e| e.within(&here)),
        (None, Some(t)) => {
            r.mode = CaseMode::Designed;
            let mut p = t.clone();
            p.plant = case.plant.clone();
            design_reporting_from(&p, control, LimitDepth::SteinOnly, hint)
                .map(|(d, stein)| {
                    r.controller = Some(d.controller.clone());
                    r.stein_ms = stein;
                    d.analysis
                })
                // The plant is the case's; the other fields are the job's.
                .map_err(|e| match &e {
                    Error::InvalidInput { field, .. } | Error::Precondition { field, .. }
                        if field.starts_with("plant") =>
                    {
                        e.within(&here)
                    }
                    _ => e,
                })
        }
        (None, None) => Err(Error::invalid(
            format!("{here}.controller"),
            "is absent and no design section was given",
        )),
    };
    match outcome {
        Ok(a) => record_analysis(&mut r, &a),
        Err(e) if e.is_interrupt() => return Err(e),
        Err(e) => r.error = Some(e.to_string()),
    }
    r.elapsed_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(r)
}

/// The loop plant · controller, analysed (errors name `plant…`/`controller`
/// fields relative to the case).
fn analyze_case(plant: &OpenLoop, controller: &OpenLoop) -> Result<AnalysisReport> {
    let blocks: Vec<_> = plant
        .blocks()
        .iter()
        .chain(controller.blocks())
        .cloned()
        .collect();
    let l = OpenLoop::new(blocks).map_err(|e| match e {
        // The loop's own checks (its total order) concern both models.
        Error::InvalidInput { field, reason } if field == "blocks" => Error::invalid(
            "controller",
            format!("plant and controller together: {reason}"),
        ),
        e => e,
    })?;
    analyze(&l, &AnalysisOptions::default())
}

/// M_s, M_t, stability and the critical margins of an analysed case.
pub(crate) fn record_analysis(r: &mut CaseResult, a: &AnalysisReport) {
    r.ms = Some(a.ms);
    r.mt = Some(a.mt);
    r.disk_margins.clone_from(&a.disk_margins);
    r.closed_loop_stable = Some(a.closed_loop_stable);
    if !a.closed_loop_stable {
        r.error = Some("the closed loop is unstable".into());
    }
    let m = LoopMargins::of_analysis(a);
    r.gain_margin_upper_db = m.gain_margin_upper_db;
    r.gain_margin_lower_db = m.gain_margin_lower_db;
    r.phase_margin_deg = m.phase_margin_deg;
}

impl CaseResult {
    /// The margins the case's result holds (`None` without a loop).
    pub fn margins(&self) -> Option<LoopMargins> {
        Some(LoopMargins {
            stable: self.closed_loop_stable?,
            gain_margin_upper_db: self.gain_margin_upper_db,
            gain_margin_lower_db: self.gain_margin_lower_db,
            phase_margin_deg: self.phase_margin_deg,
            ms: self.ms?,
            disk: self.disk_margins.iter().find(|d| d.skew == 0.0).copied(),
        })
    }
}

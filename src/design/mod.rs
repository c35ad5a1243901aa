//! Controller design: the PI, PI + lead or PID controller with the smallest
//! peak sensitivity M_s the limits allow (issue 4).
//!
//! The problem ([`problem`]): minimise M_s = max|S(jω)| over the gains
//! x and the lead parameters θ subject to closed-loop stability, the
//! bandwidth cap |L(jω)| ≤ 1 for ω ≥ ω_c (and optional structural-mode
//! bounds), Stein's performance line |S(jω)| ≤ M_s·ω/Ω₁ on (0, Ω₁]
//! (Grauer's Eq. 11a, so the result compares with Eq. 12c) and an optional
//! M_t bound; or (`max_ki`) maximise k_i subject to M_s ≤ ms_max.
//!
//! Method, one file per concept: [`structure`] gives the basis responses,
//! L = Σ x_i B_i(jω; θ), linear in the gains; for fixed θ the
//! convex-concave procedure (`ccp`; its public face is [`evaluator`]) solves a sequence of SOCPs
//! (`socp`, a dense interior-point method with Clarabel as fallback) from a stable start (`start`) with a stability
//! screen and backtracking after every step and an exact stability proof of
//! each run's result, then verifies the continuous
//! peak and constraints; `outer` searches θ with argmin's Nelder–Mead
//! (optionally from several starts) or its particle swarm;
//! [`report`] is the output.

pub(crate) mod ccp;
pub mod control;
pub mod envelope;
pub mod evaluator;
pub mod lead_regions;
pub(crate) mod outer;
pub(crate) mod parity;
pub mod problem;
pub mod report;
pub mod schedule;
pub mod scheduled;
pub mod smoothing;
pub(crate) mod socp;
pub(crate) mod start;
pub mod structure;
pub mod sweep;

use std::time::Instant;

pub use control::{Progress, RunControl};
pub use envelope::{
    run_envelope, CaseInput, CaseMode, CaseResult, EnvelopeCase, EnvelopeOutcome, InvalidCase,
    MAX_ENVELOPE_CASES, MAX_ENVELOPE_WORKERS,
};
pub use outer::OuterEval;
pub use problem::{
    DesignLimits, DesignProblem, DesignSpec, GainBounds, Objective, OptimizerOptions, OuterMethod,
    StructuralModeBound, DEFAULT_LEAD_RATIO_MAX, DEFAULT_MAX_INNER, DEFAULT_MAX_ITERS,
    DEFAULT_MULTISTART, DEFAULT_PSO_ITERS, DEFAULT_TOL, DESIGN_FREQUENCY_RANGE, MAX_MULTISTART,
    MAX_OUTER_ITERS, PSO_PARTICLES, VERIFY_TOL,
};
pub use report::{
    ConstraintReport, ControllerReport, DesignReport, ImplementationReport, PlantResult, Totals,
    BINDING_TOL,
};
pub use structure::{Structure, StructureKind};
pub use sweep::{sweep, SweepPoint, SweepVariable, MAX_SWEEP_VALUES};

use crate::error::Result;
use crate::limits::{limit_report, stein_estimate};
use ccp::{verify, Verified, Workspace};
use outer::{outer_search, OuterOutcome, Search, SEARCH_INNER_TOL};

/// Inner tolerance of the final polish (relative progress of M_s or k_i).
pub const FINAL_INNER_TOL: f64 = 1e-10;

/// Designs the controller: the gains (and lead) with the smallest M_s
/// (or, for `max_ki`, the largest |k_i| under `ms_max`) such that |L(jω)| ≤ 1
/// above the bandwidth cap and |S| stays under Stein's line up to Ω₁
/// (Eq. 11a), every closed loop proven stable and the result verified on
/// the continuous frequency axis. Errors: invalid input (field paths under
/// `limits.` and `design.`), infeasible specifications (precondition, with
/// the plant's unstable pole and rigorous floor), numerical failures.
///
/// ```
/// use waterbed::design::{design, DesignProblem, Structure, StructureKind};
/// use waterbed::job::demo_plant;
/// use waterbed::limits::HardwareLimits;
///
/// // The X-29-class pitch plant (p_u ≈ 3.14 rad/s): PI + two leads with the
/// // zero in [0.5, 30] rad/s (the default box stops at the cap), |L| ≤ 1
/// // above 6.5 rad/s, Ω₁ = 2 rad/s, the 20.2 rad/s actuator for Ω_a.
/// let hardware = HardwareLimits { actuator_bandwidth: Some(20.2), ..Default::default() };
/// let leads = Structure::PiLead { order: 2, z_min: 0.5, z_max: 30.0, r_max: 20.0 };
/// let problem = DesignProblem::new(demo_plant()?, StructureKind::PiLead2, 6.5, 2.0)
///     .with_structure(leads)
///     .with_hardware(hardware);
/// let report = design(&problem)?;
/// assert!(report.analysis.closed_loop_stable && report.constraints.verified);
/// // Bode's integral forbids M_s = 1; Stein's estimate (Eq. 12c) is the
/// // limit the distance report compares with.
/// let limit = report.limit.as_ref().expect("limit section");
/// let stein = limit.stein_ms.expect("Stein's M_s");
/// assert!(report.ms > 1.0 && report.ms < stein, "M_s {} vs Stein {stein}", report.ms);
/// # Ok::<(), waterbed::Error>(())
/// ```
pub fn design(problem: &DesignProblem) -> Result<DesignReport> {
    design_with(problem, &RunControl::default())
}

/// A plant whose rigorous floor on M_s or M_t is beyond f64 (an unstable
/// pole p behind a delay τ with p·τ > 709: M_t ≥ e^{pτ}) has no stabilizing
/// controller with a representable sensitivity peak: refused at once, not
/// after a search that cannot succeed.
fn refuse_unbounded_floor(problem: &DesignProblem) -> Result<()> {
    for (i, plant) in problem.plants().enumerate() {
        let Ok(f) = crate::limits::plant_floor(plant) else {
            continue;
        };
        if f.ms_floor.is_finite() && f.mt_floor.is_finite() {
            continue;
        }
        return Err(crate::Error::precondition(
            problem.plant_field(i),
            format!(
                "the plant's rigorous floor is M_s ≥ {}, M_t ≥ {} ({}): no stabilizing controller has a sensitivity peak within f64",
                f.ms_floor, f.mt_floor, f.mt_theorem
            ),
        ));
    }
    Ok(())
}

/// [`design`] under `control`: stops with [`crate::Error::Cancelled`] or
/// [`crate::Error::DeadlineExceeded`] within one SOCP solve of the flag or
/// the deadline, and reports [`Progress`] once per outer iteration.
pub fn design_with(problem: &DesignProblem, control: &RunControl) -> Result<DesignReport> {
    design_reporting(problem, control, LimitDepth::Full).map(|(report, _)| report)
}

/// How much of the distance to the limit a design reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum LimitDepth {
    /// Every plant's full limit section (floor, decomposition).
    Full,
    /// Stein's estimate for the worst loop only, returned beside a report
    /// whose `limit` is `None` and `plants` empty: an envelope's cases
    /// report nothing else, and the floor and prototype fits are a tenth of
    /// a design's time.
    SteinOnly,
}

/// [`design_with`] with the limit section at `depth`; also returns Stein's
/// M_s of the worst loop (`None` where it cannot be formed).
pub(crate) fn design_reporting(
    problem: &DesignProblem,
    control: &RunControl,
    depth: LimitDepth,
) -> Result<(DesignReport, Option<f64>)> {
    design_reporting_from(problem, control, depth, None)
}

/// [`design_reporting`] with `hint`, the gains of a design of a nearby
/// problem (an envelope's previous case), tried as the start of the first
/// outer evaluation before the start sweep. The hint only saves the sweep:
/// it must pass the same cap, bound and stability checks as any start.
pub(crate) fn design_reporting_from(
    problem: &DesignProblem,
    control: &RunControl,
    depth: LimitDepth,
    hint: Option<Vec<f64>>,
) -> Result<(DesignReport, Option<f64>)> {
    let t0 = Instant::now();
    problem.validate()?;
    control.check()?;
    refuse_unbounded_floor(problem)?;
    let mut ws = Workspace::new(problem);
    ws.control = control.clone();
    let search = Search::new(ws, t0, SEARCH_INNER_TOL).with_hint(hint);
    let outcome = search_theta(&search, problem, control, t0)?;
    let mut ws = search.ws.into_inner();
    ws.set_theta(&outcome.best.theta);
    let v = verify(
        &mut ws,
        &outcome.best.x,
        &outcome.best.signs,
        problem.spec.objective,
        FINAL_INNER_TOL,
        problem.options.max_inner.max(200),
    )?;
    let (v, smoothing) = smoothing::smooth_design(&mut ws, problem, v, &outcome.best.signs)?;
    check_requirements(problem, &v)?;
    check_finite(&v)?;
    let mut warnings = v.analysis.warnings.clone();
    if v.j_true > v.analysis.ms * (1.0 + VERIFY_TOL) {
        warnings.push(format!(
            "only Stein's line binds: |S(jω)| ≤ M·ω/Ω₁ holds with M = {:.6} (constraints.ms_bound), above the peak M_s = {:.6}; Ω₁ = {} rad/s is ambitious for this cap",
            v.j_true, v.analysis.ms, problem.spec.omega_1
        ));
    }
    if !v.verified {
        warnings.push(format!(
            "the continuous check did not confirm the design within {VERIFY_TOL:e} after {} rounds (M_s bound on the grid {:.9}, continuous {:.9}; |L| above the cap exceeds its bound by {:.3e}): constraints.verified is false",
            v.rounds, v.j_grid, v.j_true, v.cap_excess.max(0.0)
        ));
    }
    let (converged, reason) = final_status(&v, outcome.converged, &outcome.reason);
    let binding = binding_plants(problem, &v);
    let (limit, plants, stein) = limit_section(&ws, problem, &v, &binding, &mut warnings, depth)?;
    let counters = ws.counters;
    let trace = search.trace.into_inner();
    let totals = totals_of(&counters, trace.len(), &outcome, &v);
    let report = DesignReport {
        controller: controller_report(problem.structure, &ws.gains_of(0, &v.x), ws.theta_of(0)),
        coefficients: v.x.clone(),
        ms: v.analysis.ms,
        ms_freq: v.analysis.ms_freq,
        constraints: constraint_report(problem, &v),
        analysis: v.analysis,
        limit,
        totals,
        trace,
        converged,
        reason,
        elapsed_ms: t0.elapsed().as_secs_f64() * 1e3,
        socp_ms: counters.socp_us as f64 * 1e-3,
        stability_ms: counters.stability_us as f64 * 1e-3,
        warnings,
        binding_plants: binding,
        time_response: None,
        requirements: Vec::new(),
        plants,
        smoothing,
        implementation: None,
    };
    Ok((report, stein))
}

/// The report's limit section at `depth`, its per-plant results and
/// Stein's M_s of the worst loop.
fn limit_section(
    ws: &Workspace,
    problem: &DesignProblem,
    v: &Verified,
    binding: &[usize],
    warnings: &mut Vec<String>,
    depth: LimitDepth,
) -> Result<(
    Option<crate::limits::LimitReport>,
    Vec<PlantResult>,
    Option<f64>,
)> {
    Ok(match depth {
        LimitDepth::Full => {
            let (limit, plants) = per_plant(ws, problem, v, binding, warnings)?;
            let stein = limit.as_ref().and_then(|l| l.stein_ms);
            (limit, plants, stein)
        }
        LimitDepth::SteinOnly => {
            let l = ws.open_loop_of(worst_plant(v), &v.x)?;
            let hw = &problem.limits.hardware;
            let stein = stein_estimate(&l, &v.analysis, hw, Some(problem.spec.omega_1));
            (None, Vec::new(), stein.ok().flatten())
        }
    })
}

/// The work counts of a design.
fn totals_of(
    counters: &ccp::Counters,
    outer_evaluations: usize,
    outcome: &OuterOutcome,
    v: &Verified,
) -> Totals {
    Totals {
        socp_solves: counters.socp_solves,
        response_evaluations: counters.response_evaluations,
        stability_checks: counters.stability_checks,
        grid_rejections: counters.grid_rejections,
        socp_rows: counters.socp_rows,
        inner_iterations: counters.inner_iterations,
        outer_evaluations: outer_evaluations as u64,
        outer_iterations: outcome.iterations,
        outer_runs: outcome.runs,
        verification_rounds: v.rounds as u64,
    }
}

/// The distance to the limit of the loop with the largest M_s and, for a
/// multi-model design, every plant's result; a limit section that cannot
/// be made is left out with a warning.
fn per_plant(
    ws: &Workspace,
    problem: &DesignProblem,
    v: &Verified,
    binding: &[usize],
    warnings: &mut Vec<String>,
) -> Result<(Option<crate::limits::LimitReport>, Vec<PlantResult>)> {
    let worst = worst_plant(v);
    let multi = problem.plant_count() > 1;
    let mut limit = None;
    let mut plants = Vec::new();
    for (i, analysis) in v.analyses.iter().enumerate() {
        let l = ws.open_loop_of(i, &v.x)?;
        let section = match limit_report(
            &l,
            analysis,
            Some(problem.plant_at(i)),
            &problem.limits.hardware,
            Some(problem.spec.omega_1),
        ) {
            Ok(r) => Some(r),
            Err(e) => {
                let which = if multi {
                    format!(" for plants[{i}]")
                } else {
                    String::new()
                };
                warnings.push(format!("limit section{which} not computed: {e}"));
                None
            }
        };
        if i == worst {
            limit.clone_from(&section);
        }
        if multi {
            let controller = problem.schedule.as_ref().map(|_| {
                controller_report(problem.structure, &ws.gains_of(i, &v.x), ws.theta_of(i))
            });
            plants.push(PlantResult {
                index: i,
                controller,
                ms: analysis.ms,
                ms_freq: analysis.ms_freq,
                mt: analysis.mt,
                binding: binding.contains(&i),
                analysis: analysis.clone(),
                limit: section,
                time_response: None,
                requirements: Vec::new(),
            });
        }
    }
    Ok((limit, plants))
}

/// The plant whose loop has the largest M_s (the first on ties), as
/// [`ccp::worst_loop`] picks it.
fn worst_plant(v: &Verified) -> usize {
    let mut worst = 0;
    for (i, a) in v.analyses.iter().enumerate() {
        if a.ms > v.analyses[worst].ms {
            worst = i;
        }
    }
    worst
}

/// The plants of a multi-model design whose M_s is within [`BINDING_TOL`]
/// of the worst (for `max_ki`: of `ms_max`); empty for one plant.
fn binding_plants(problem: &DesignProblem, v: &Verified) -> Vec<usize> {
    if problem.plant_count() < 2 {
        return Vec::new();
    }
    let reference = match (problem.spec.objective, problem.spec.ms_max) {
        (Objective::MaxKi, Some(m)) => m,
        _ => v.analysis.ms,
    };
    v.analyses
        .iter()
        .enumerate()
        .filter(|(_, a)| a.ms >= reference * (1.0 - BINDING_TOL))
        .map(|(i, _)| i)
        .collect()
}

/// The best lead parameters θ: the outer search, or with no θ (PI, PID)
/// the inner problem alone, refused when infeasible.
fn search_theta(
    search: &Search,
    problem: &DesignProblem,
    control: &RunControl,
    t0: Instant,
) -> Result<OuterOutcome> {
    if problem.searches_lead() {
        return outer_search(search, &problem.options);
    }
    search.phase.set((0, "inner_only"));
    let e = search.evaluate(&[])?;
    if e.cost >= outer::PENALTY {
        return Err(search.infeasibility());
    }
    control.report(&Progress {
        phase: "inner_only",
        run: 0,
        iteration: 0,
        theta: Vec::new(),
        ms: Some(e.j),
        ki: e.x.get(1).copied(),
        evaluations: 1,
        elapsed_ms: t0.elapsed().as_secs_f64() * 1e3,
    });
    Ok(OuterOutcome {
        best: e,
        iterations: 0,
        runs: 0,
        converged: true,
        reason: "no outer parameters (θ empty)".to_string(),
    })
}

/// Refuses a verified design that misses a requirement on the result: with
/// `min_ms`, `ms_max` on M_s; `mt_max` on M_t. The message gives the
/// plant's rigorous floor.
fn check_requirements(problem: &DesignProblem, v: &Verified) -> Result<()> {
    if let (Objective::MaxKi, Some(m)) = (problem.spec.objective, problem.spec.ms_max) {
        // ms_max is this objective's constraint: a loop above it is no answer.
        if v.analysis.ms > m * (1.0 + VERIFY_TOL) {
            return Err(crate::Error::numerical(
                "design verification",
                format!(
                    "the largest-k_i {} controller found has M_s = {:.6}, above design.ms_max = {m}, after {} verification rounds",
                    problem.structure.name(),
                    v.analysis.ms,
                    v.rounds
                ),
            ));
        }
    }
    if let (Objective::MinMs, Some(m)) = (problem.spec.objective, problem.spec.ms_max) {
        if v.analysis.ms > m * (1.0 + VERIFY_TOL) {
            return Err(crate::Error::precondition(
                "design.ms_max",
                format!(
                    "no stabilizing {} controller found meets M_s ≤ {m} with the other limits: the smallest M_s found is {:.4} (the plant's rigorous floor is M_s ≥ {})",
                    problem.structure.name(),
                    v.analysis.ms,
                    crate::limits::plant_floor(&problem.plant)
                        .map(|f| format!("{:.4}", f.ms_floor))
                        .unwrap_or_else(|e| format!("unknown: {e}"))
                ),
            ));
        }
    }
    if let Some(m) = problem.spec.mt_max {
        if v.analysis.mt > m * (1.0 + VERIFY_TOL) {
            return Err(crate::Error::precondition(
                "design.mt_max",
                format!(
                    "no stabilizing {} controller found meets M_t ≤ {m} with the other limits: the best reached M_t = {:.4} (the plant's rigorous floor is M_t ≥ {})",
                    problem.structure.name(),
                    v.analysis.mt,
                    crate::limits::plant_floor(&problem.plant)
                        .map(|f| format!("{:.4}", f.mt_floor))
                        .unwrap_or_else(|e| format!("unknown: {e}"))
                ),
            ));
        }
    }
    Ok(())
}

/// Refuses a design whose |L| above the cap or M_s bound overflowed: the
/// cap cannot be said to hold, and a report would carry a non-number.
fn check_finite(v: &Verified) -> Result<()> {
    if !(v.cap_excess.is_finite() && v.j_true.is_finite()) {
        return Err(crate::Error::precondition(
            "plant",
            "the designed loop's |L| above the cap or its M_s bound is not a finite number in f64 \
             (the plant's gain is out of range); rescale the model",
        ));
    }
    Ok(())
}

/// Whether the design converged and why: the outer search's verdict and
/// reason, with the continuous verification's or the inner solver's.
fn final_status(v: &Verified, converged: bool, reason: &str) -> (bool, String) {
    if !v.verified {
        let reason = format!(
            "{reason}; continuous verification did not reach 1e-6 after {} rounds (grid M_s {:.9}, continuous {:.9}, cap excess {:.3e})",
            v.rounds, v.j_grid, v.j_true, v.cap_excess
        );
        (false, reason)
    } else {
        (converged, format!("{reason}; inner: {}", v.ccp_reason))
    }
}

/// The designed gains `x` (k_p, k_i, k_d) and lead parameters `theta`
/// (zero, pole; rad/s) of structure `st`.
fn controller_report(st: Structure, x: &[f64], theta: &[f64]) -> ControllerReport {
    ControllerReport {
        structure: st.kind(),
        kp: x[0],
        ki: x[1],
        kd: x.get(2).copied(),
        lead_zero: theta.first().copied(),
        lead_pole: theta.get(1).copied(),
        tf: match st {
            Structure::Pid { tf } => Some(tf),
            _ => None,
        },
    }
}

/// The constraints as the verified design meets them.
fn constraint_report(problem: &DesignProblem, v: &Verified) -> ConstraintReport {
    ConstraintReport {
        bandwidth_cap: problem.limits.bandwidth_cap,
        max_gain_above_cap: 1.0 + v.cap_excess,
        omega_1: problem.spec.omega_1,
        ms_bound: v.j_true,
        mt: v.analysis.mt,
        mt_max: problem.spec.mt_max,
        verified: v.verified,
    }
}

//! A scheduled envelope: one gain law over every flight condition (issue
//! 13). The valid cases become the plants of one multi-model design whose
//! gains follow a [`GainSchedule`] of the cases' scheduling variables; the
//! lead is shared, or fixed per region ([`super::lead_regions`]). Each case's result is the law evaluated there, its loop
//! analysed, and its distance to Stein's estimate; the cloud fit of
//! (p_u, M_s) is that of the law, as Grauer's Figs. 7 and 10 show a flown
//! law's clouds.
//!
//! A case whose models cannot be built is reported with its error and left
//! out of the law. The law itself must stabilise every remaining case: a
//! refusal (no stabilising law under the cap) names the case it concerns.

use std::time::Instant;

use serde::Serialize;

use super::control::RunControl;
use super::design_with;
use super::envelope::{
    blank_result, fit_stable_cases, invalid_result, record_analysis, CaseInput, CaseMode,
    CaseResult, EnvelopeOutcome,
};
use super::lead_regions::{describe, design_with_region_leads, LeadRegionOutcome};
use super::problem::DesignProblem;
use super::report::{DesignReport, Totals, BINDING_TOL};
use super::schedule::{hat_values, GainSchedule, ScheduleBasis, ScheduleEntry};
use crate::analysis::unstable_poles;
use crate::error::{Error, Result};

/// The designed law.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScheduleOutcome {
    /// The scheduling variables, in the table's order.
    pub variables: Vec<String>,
    /// The basis (polynomial degree, or the table's breakpoints).
    pub basis: ScheduleBasis,
    /// Polynomial normalisation σ̂ = (σ − centre)/half_range per variable
    /// (0 and 1 for a table).
    pub centre: Vec<f64>,
    /// See `centre`.
    pub half_range: Vec<f64>,
    /// The coefficients per term: table entries (gains at the nodes) or
    /// monomial coefficients, each (k_p, k_i[, k_d]).
    pub table: Vec<ScheduleEntry>,
    /// The shared lead zero and pole, rad/s (leads shared by the whole
    /// envelope only; see `lead_regions` otherwise).
    pub lead_zero: Option<f64>,
    /// See `lead_zero`.
    pub lead_pole: Option<f64>,
    /// Each lead region's cases, lead and M_s (empty: one shared lead).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub lead_regions: Vec<LeadRegionOutcome>,
    /// With `lead_regions`: the worst M_s of the law with one lead shared
    /// by every case (what fixing the lead per region is compared with).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shared_lead_ms: Option<f64>,
    /// With `schedule.smoothness`: what smoothing the table did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub smoothing: Option<super::smoothing::SmoothingReport>,
    /// The largest M_s over the cases under the law.
    pub worst_ms: f64,
    /// The minimised bound max |S|·max(1, Ω₁/ω) over the cases (Eq. 11a).
    pub ms_bound: f64,
    /// The cases (0-based job indices) whose M_s is within 1e-3 of the worst.
    pub binding_cases: Vec<usize>,
    /// The design's convergence verdict and reason.
    pub converged: bool,
    /// See `converged`.
    pub reason: String,
    /// Work done by the law's design.
    pub totals: Totals,
    /// Of the wall time, in the subproblem solves and in the exact stability checks, ms.
    pub socp_ms: f64,
    /// See `socp_ms`.
    pub stability_ms: f64,
    /// Wall time of the law's design, ms.
    pub elapsed_ms: f64,
}

impl ScheduleOutcome {
    /// The law's gains (k_p, k_i[, k_d]; k_i in 1/s, k_d in s) at the
    /// scheduling point `sigma` (the variables' values in `variables`
    /// order, in the cases' units), from the reported table alone: what a
    /// flight computer loading the table would fly there. Errors name
    /// `sigma` (wrong length or a value not finite) and `table[j].term`.
    pub fn gains_at(&self, sigma: &[f64]) -> Result<Vec<f64>> {
        if sigma.len() != self.variables.len() || sigma.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "sigma",
                format!(
                    "is {sigma:?}; give a finite value of each of {:?}",
                    self.variables
                ),
            ));
        }
        let n = self.table.first().map_or(0, |e| e.gains.len());
        let mut gains = vec![0.0; n];
        for (j, entry) in self.table.iter().enumerate() {
            if entry.term.len() != sigma.len() || entry.gains.len() != n {
                return Err(Error::invalid(
                    format!("table[{j}].term"),
                    "does not match the law's variables and gains",
                ));
            }
            let phi = self.basis_value(&entry.term, sigma);
            for (g, c) in gains.iter_mut().zip(&entry.gains) {
                *g += phi * c;
            }
        }
        Ok(gains)
    }

    /// One basis function's value at σ: the monomial of the normalised
    /// variables, or the product of the node's hat functions.
    fn basis_value(&self, term: &[usize], sigma: &[f64]) -> f64 {
        match &self.basis {
            ScheduleBasis::Polynomial { .. } => term
                .iter()
                .zip(sigma)
                .zip(self.centre.iter().zip(&self.half_range))
                .map(|((&k, v), (c, h))| ((v - c) / h).powi(k as i32))
                .product(),
            ScheduleBasis::PiecewiseLinear { breakpoints } => term
                .iter()
                .zip(breakpoints)
                .zip(sigma)
                .map(|((&i, b), &v)| hat_values(b, v).get(i).copied().unwrap_or(0.0))
                .product(),
        }
    }
}

/// Designs one law over the valid cases of `cases` (`points[i]`: case i's
/// scheduling values) from `template` (limits, structure, specification)
/// and `schedule` (its points are replaced by the valid cases'); every case
/// gets a result, in index order, with the law's controller at it, and the
/// outcome holds the law (`schedule`). `control`'s progress hook sees each
/// outer iteration of the law's design, all before the first `on_case`:
/// the cases are known only once the law is.
pub fn run_scheduled_envelope(
    cases: &[CaseInput],
    points: &[Vec<f64>],
    template: &DesignProblem,
    schedule: GainSchedule,
    control: &RunControl,
    on_case: impl Fn(&CaseResult),
) -> Result<EnvelopeOutcome> {
    let t0 = Instant::now();
    let valid: Vec<usize> = (0..cases.len()).filter(|&i| cases[i].is_ok()).collect();
    let Some(&first) = valid.first() else {
        return Err(Error::invalid(
            "cases",
            "no case has valid models: a scheduled law needs at least one",
        ));
    };
    let plant_of = |i: usize| cases[i].as_ref().map(|c| c.plant.clone()).ok();
    let mut problem = template.clone();
    problem.plant = plant_of(first).unwrap_or_else(|| template.plant.clone());
    problem.other_plants = valid[1..].iter().filter_map(|&i| plant_of(i)).collect();
    let schedule = schedule.with_points(valid.iter().map(|&i| points[i].clone()).collect());
    schedule.check_determined()?;
    problem.schedule = Some(schedule.clone());
    let (report, regions, shared_lead_ms) = match &schedule.lead_regions {
        Some(lr) => {
            let (report, mut regions, shared_ms) = design_with_region_leads(&problem, control)
                .map_err(|e| to_case_field(e, &valid))?;
            describe(&mut regions, lr);
            (report, regions, Some(shared_ms))
        }
        None => (
            design_with(&problem, control).map_err(|e| to_case_field(e, &valid))?,
            Vec::new(),
            None,
        ),
    };
    let results = case_results(cases, &valid, &report, &on_case);
    let (fit, warnings) = fit_stable_cases(&results);
    let mut outcome = schedule_outcome(&schedule, &problem, &report, &valid, t0);
    outcome.shared_lead_ms = shared_lead_ms;
    outcome.lead_regions = regions
        .into_iter()
        .map(|mut r| {
            r.cases = r
                .cases
                .iter()
                .filter_map(|&k| valid.get(k).copied())
                .collect();
            r
        })
        .collect();
    if !outcome.lead_regions.is_empty() {
        (outcome.lead_zero, outcome.lead_pole) = (None, None);
    }
    Ok(EnvelopeOutcome {
        cases: results,
        fit,
        warnings,
        elapsed_ms: t0.elapsed().as_secs_f64() * 1e3,
        schedule: Some(outcome),
        clearance_failed: Vec::new(),
    })
}

/// A design error naming `plants[k]` (or `plant`) names the case it is,
/// in its field and its text.
fn to_case_field(e: Error, valid: &[usize]) -> Error {
    let names: Vec<String> = valid.iter().map(|c| format!("cases[{c}].plant")).collect();
    rename_plants(e, &names)
}

/// The error with `plants[k]` renamed `names[k]` in its field and text,
/// and a field under a bare `plant` (the first plant's) put under
/// `names[0]`. Each name is put in one pass, so a name that reads like
/// another plant's index is not renamed again.
pub(crate) fn rename_plants(e: Error, names: &[String]) -> Error {
    let rename = |text: &str| {
        let mut t = text.to_string();
        // The closing bracket keeps plants[1] from matching plants[12].
        for k in 0..names.len() {
            t = t.replace(&format!("plants[{k}]"), &format!("\u{0}{k}\u{0}"));
        }
        for (k, name) in names.iter().enumerate() {
            t = t.replace(&format!("\u{0}{k}\u{0}"), name);
        }
        t
    };
    let field_of = |field: &str| match (field.strip_prefix("plant"), names.first()) {
        (Some(rest), Some(first)) if !rest.starts_with('s') => format!("{first}{rest}"),
        _ => rename(field),
    };
    match e {
        Error::InvalidInput { field, reason } => Error::invalid(field_of(&field), rename(&reason)),
        Error::Precondition { field, reason } => {
            Error::precondition(field_of(&field), rename(&reason))
        }
        other => other,
    }
}

/// Every case's result: the law's controller, analysis and distance to
/// Stein's estimate at a valid case; the error of an invalid one.
fn case_results(
    cases: &[CaseInput],
    valid: &[usize],
    report: &DesignReport,
    on_case: &impl Fn(&CaseResult),
) -> Vec<CaseResult> {
    let mut out = Vec::with_capacity(cases.len());
    for (index, case) in cases.iter().enumerate() {
        let r = match case {
            Err(bad) => invalid_result(index, bad),
            Ok(c) => {
                let p_u = unstable_poles(&c.plant).iter().map(|p| p.re).sum::<f64>() + 0.0;
                let mut r = blank_result(index, &c.name, CaseMode::Designed, Some(p_u));
                let k = valid.iter().position(|&v| v == index).unwrap_or(0);
                match report.plants.get(k) {
                    Some(p) => {
                        record_analysis(&mut r, &p.analysis);
                        r.controller = p.controller.clone();
                        r.stein_ms = p.limit.as_ref().and_then(|l| l.stein_ms);
                    }
                    // One valid case: the design's own loop.
                    None => {
                        record_analysis(&mut r, &report.analysis);
                        r.controller = Some(report.controller.clone());
                        r.stein_ms = report.limit.as_ref().and_then(|l| l.stein_ms);
                    }
                }
                r
            }
        };
        on_case(&r);
        out.push(r);
    }
    out
}

/// The law's table, lead, worst M_s and binding cases.
fn schedule_outcome(
    schedule: &GainSchedule,
    problem: &DesignProblem,
    report: &DesignReport,
    valid: &[usize],
    t0: Instant,
) -> ScheduleOutcome {
    let (centre, half_range) = schedule.normalisation();
    let n = problem.structure.n_gains();
    let binding_cases = if report.plants.is_empty() {
        valid.to_vec()
    } else {
        report
            .plants
            .iter()
            .filter(|p| p.ms >= report.ms * (1.0 - BINDING_TOL))
            .filter_map(|p| valid.get(p.index).copied())
            .collect()
    };
    ScheduleOutcome {
        variables: schedule.variables.clone(),
        basis: schedule.basis.clone(),
        centre: centre.to_vec(),
        half_range: half_range.to_vec(),
        table: schedule.table(&report.coefficients, n),
        lead_zero: report.controller.lead_zero,
        lead_pole: report.controller.lead_pole,
        lead_regions: Vec::new(),
        shared_lead_ms: None,
        smoothing: report.smoothing.clone(),
        worst_ms: report.ms,
        ms_bound: report.constraints.ms_bound,
        binding_cases,
        converged: report.converged,
        reason: report.reason.clone(),
        totals: report.totals,
        socp_ms: report.socp_ms,
        stability_ms: report.stability_ms,
        elapsed_ms: t0.elapsed().as_secs_f64() * 1e3,
    }
}

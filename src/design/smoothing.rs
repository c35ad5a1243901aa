//! Smoothing a scheduled gain table (`schedule.smoothness`, issue 13): the
//! minimax design leaves the entries that bind no case loosely chosen, and
//! a table that zig-zags between breakpoints is one no engineer loads.
//! After the law is designed and verified, the design returns the table
//! of least roughness ‖D z‖₂ ([`GainSchedule::roughness_rows`]: the
//! changes of slope at interior breakpoints, per gain scaled by that
//! gain's largest entry) whose worst M_s bound is at most (1 + ε) times
//! the optimum's, at the optimum's lead. That is the convex-concave
//! procedure once more, the objective the cone t ≥ ‖D z‖₂ with the bound
//! r ≥ 1/((1 + ε)·M) held, verified continuously as every design is.

use serde::Serialize;

use super::ccp::{roughness, smooth_verified, Verified, Workspace};
use super::problem::DesignProblem;
use super::schedule::GainSchedule;
use super::FINAL_INNER_TOL;
use crate::error::Result;

/// What smoothing did to the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SmoothingReport {
    /// ε: the relative rise of the worst M_s bound allowed.
    pub ms_tolerance: f64,
    /// The optimal table's worst M_s bound (max |S|·max(1, Ω₁/ω), Eq. 11a).
    pub ms_bound_before: f64,
    /// The smoothed table's, ≤ (1 + ε)·`ms_bound_before` (to the
    /// verification tolerance).
    pub ms_bound: f64,
    /// ‖D z‖₂ of the optimal table (D scaled by its entries).
    pub roughness_before: f64,
    /// ‖D z‖₂ of the reported table, with the same D.
    pub roughness: f64,
    /// The scale of each gain in D: its largest |entry| in the optimal table.
    pub gain_scale: Vec<f64>,
    /// Why the table is or is not the optimal one, in words.
    pub note: String,
}

/// Each gain's largest |entry| over the table's terms (coefficients z with
/// gain g of term j at z[j·n + g]).
pub fn gain_scales(z: &[f64], n: usize) -> Vec<f64> {
    (0..n)
        .map(|g| {
            z.iter()
                .skip(g)
                .step_by(n.max(1))
                .fold(0.0, |m: f64, v| m.max(v.abs()))
        })
        .collect()
}

/// The smoothed design of a verified `v` when `problem`'s schedule asks for
/// it (`None` otherwise): the new verified gains (v's when smoothing
/// cannot improve on them) and what was done.
pub(crate) fn smooth_design(
    ws: &mut Workspace,
    problem: &DesignProblem,
    v: Verified,
    signs: &[f64],
) -> Result<(Verified, Option<SmoothingReport>)> {
    let Some((schedule, eps)) = problem
        .schedule
        .as_ref()
        .and_then(|s: &GainSchedule| s.smoothness.map(|e| (s, e)))
    else {
        return Ok((v, None));
    };
    let n = problem.structure.n_gains();
    let gain_scale = gain_scales(&v.x, n);
    let rows = schedule.roughness_rows(n, &gain_scale);
    let before = roughness(&rows, &v.x);
    let j_before = v.j_true;
    let cap = j_before * (1.0 + eps);
    let max_iter = problem.options.max_inner.max(200);
    let smoothed = smooth_verified(ws, &v, signs, (&rows, cap), FINAL_INNER_TOL, max_iter)?;
    let (out, note) = match smoothed {
        Some(s) if roughness(&rows, &s.x) < before => {
            let note = format!(
                "smoothest table with the worst M_s bound at most {:.6} = (1 + {eps})·{:.6}",
                cap, v.j_true
            );
            (s, note)
        }
        _ => {
            let note = if before == 0.0 {
                "the optimal table is already multilinear: nothing to smooth".to_string()
            } else {
                format!("no smoother table verified within M_s bound {cap:.6}: the optimal table is reported")
            };
            (v, note)
        }
    };
    let report = SmoothingReport {
        ms_tolerance: eps,
        ms_bound_before: j_before,
        ms_bound: out.j_true,
        roughness_before: before,
        roughness: roughness(&rows, &out.x),
        gain_scale,
        note,
    };
    Ok((out, Some(report)))
}

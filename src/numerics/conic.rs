//! The one adapter to Clarabel that the design subproblems (SOCPs) and the
//! cloud's bound lines (LPs) share: a conic program with a linear objective,
//!
//!   minimise qᵀz  subject to  A z + s = h,  s ∈ K,
//!
//! solved first by the dense interior-point method of
//! [`super::dense_conic`] when it has few variables, and otherwise — or
//! when that method cannot certify a solution to Clarabel's tolerances
//! (infeasible and unbounded programs among them) — by Clarabel with its
//! default settings, quietly, returning the primal solution or how the
//! solver ended, and its construction errors as [`Error::numerical`].

use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus};

pub(crate) use clarabel::algebra::CscMatrix;
pub(crate) use clarabel::solver::{NonnegativeConeT, SecondOrderConeT, SupportedConeT};

use super::dense_conic::{solve_dense_conic, Cone, DenseConic, MAX_VARIABLES};
use crate::{Error, Result};

/// How a solve ended.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Conic {
    /// Solved (or almost, to Clarabel's reduced tolerances): the primal z,
    /// every entry finite.
    Solved(Vec<f64>),
    /// Any other end (infeasible, iteration limit, non-finite values), in
    /// Clarabel's words.
    Failed(String),
}

/// `a` (m × n) and `h` (m) with the cones `cones` covering the m rows in
/// order; `q` has n entries.
pub(crate) fn solve_linear_conic(
    q: &[f64],
    a: &CscMatrix<f64>,
    h: &[f64],
    cones: &[SupportedConeT<f64>],
) -> Result<Conic> {
    if let Some(z) = dense_first(q, a, h, cones) {
        return Ok(Conic::Solved(z));
    }
    clarabel_solve(q, a, h, cones)
}

/// [`solve_linear_conic`] with A given dense, row-major (`a[i·n + j]`,
/// m × n with m = `h.len()`, n = `q.len()`): the subproblems build it so,
/// and Clarabel's sparse copy is made only when the dense method declines.
pub(crate) fn solve_linear_conic_dense(
    q: &[f64],
    a: &[f64],
    h: &[f64],
    cones: &[SupportedConeT<f64>],
) -> Result<Conic> {
    let (m, n) = (h.len(), q.len());
    if a.len() != m * n {
        return Err(Error::numerical(
            "conic program",
            format!("A has {} entries, not {m} × {n}", a.len()),
        ));
    }
    if let Some(z) = dense_solution(q, a, h, cones) {
        return Ok(Conic::Solved(z));
    }
    clarabel_solve(q, &csc_of_rows(a, m, n), h, cones)
}

/// Row-major dense m × n to CSC, exact zeros left out.
fn csc_of_rows(a: &[f64], m: usize, n: usize) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..n {
        for i in 0..m {
            let v = a[i * n + j];
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

/// Clarabel with default settings, quietly.
fn clarabel_solve(
    q: &[f64],
    a: &CscMatrix<f64>,
    h: &[f64],
    cones: &[SupportedConeT<f64>],
) -> Result<Conic> {
    let numerical = |e: String| Error::numerical("Clarabel", e);
    let n = q.len();
    let p = CscMatrix::<f64>::zeros((n, n));
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .map_err(|e| numerical(e.to_string()))?;
    let mut solver =
        DefaultSolver::new(&p, q, a, h, cones, settings).map_err(|e| numerical(e.to_string()))?;
    solver.solve();
    let status = solver.solution.status;
    if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        return Ok(Conic::Failed(format!("{status:?}")));
    }
    let z = solver.solution.x.clone();
    if z.iter().any(|v| !v.is_finite()) {
        return Ok(Conic::Failed("a non-finite solution".into()));
    }
    Ok(Conic::Solved(z))
}

/// The dense method's certified solution, when the program is small and
/// its cones are nonnegative orthants and second-order cones.
fn dense_first(
    q: &[f64],
    a: &CscMatrix<f64>,
    h: &[f64],
    cones: &[SupportedConeT<f64>],
) -> Option<Vec<f64>> {
    let n = q.len();
    let m = h.len();
    if n > MAX_VARIABLES || a.n != n || a.m != m {
        return None;
    }
    let mut dense = vec![0.0; m * n];
    for j in 0..n {
        for k in a.colptr[j]..a.colptr[j + 1] {
            dense[a.rowval[k] * n + j] += a.nzval[k];
        }
    }
    dense_solution(q, &dense, h, cones)
}

/// The dense method on row-major `a` (see [`solve_linear_conic_dense`]).
fn dense_solution(
    q: &[f64],
    a: &[f64],
    h: &[f64],
    cones: &[SupportedConeT<f64>],
) -> Option<Vec<f64>> {
    if q.len() > MAX_VARIABLES {
        return None;
    }
    let mut list = Vec::with_capacity(cones.len());
    let mut start = 0;
    for c in cones {
        let (cone, dim) = match *c {
            NonnegativeConeT(dim) => (Cone::Nonnegative { start, dim }, dim),
            SecondOrderConeT(dim) => (Cone::SecondOrder { start, dim }, dim),
            _ => return None,
        };
        start += dim;
        list.push(cone);
    }
    solve_dense_conic(&DenseConic {
        n: q.len(),
        a,
        h,
        q,
        cones: &list,
    })
    .filter(|z| z.iter().all(|v| v.is_finite()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// max x + y on the unit disk (a second-order cone) is √2 at (1, 1)/√2;
    /// the same objective with x + y ≤ −1 and x, y ≥ 0 is infeasible.
    #[test]
    fn solves_a_cone_and_reports_infeasibility() {
        // (1, x, y) ∈ SOC: rows s = h − A z with h = (1, 0, 0), A = [0 0; −1 0; 0 −1].
        let a = CscMatrix::new(3, 2, vec![0, 1, 2], vec![1, 2], vec![-1.0, -1.0]);
        let out = solve_linear_conic(&[-1.0, -1.0], &a, &[1.0, 0.0, 0.0], &[SecondOrderConeT(3)])
            .expect("builds");
        let Conic::Solved(z) = out else {
            panic!("{out:?}")
        };
        let r = std::f64::consts::FRAC_1_SQRT_2;
        assert!((z[0] - r).abs() < 1e-7 && (z[1] - r).abs() < 1e-7, "{z:?}");
        // x + y ≤ −1, −x ≤ 0, −y ≤ 0.
        let a = CscMatrix::new(
            3,
            2,
            vec![0, 2, 4],
            vec![0, 1, 0, 2],
            vec![1.0, -1.0, 1.0, -1.0],
        );
        let out = solve_linear_conic(&[1.0, 1.0], &a, &[-1.0, 0.0, 0.0], &[NonnegativeConeT(3)])
            .expect("builds");
        assert!(matches!(out, Conic::Failed(_)), "{out:?}");
    }

    /// Clarabel's own solve of the same program (the dense path skipped).
    fn clarabel(
        q: &[f64],
        a: &CscMatrix<f64>,
        h: &[f64],
        cones: &[SupportedConeT<f64>],
    ) -> Vec<f64> {
        let n = q.len();
        let p = CscMatrix::<f64>::zeros((n, n));
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .build()
            .expect("settings");
        let mut solver = DefaultSolver::new(&p, q, a, h, cones, settings).expect("builds");
        solver.solve();
        assert_eq!(solver.solution.status, SolverStatus::Solved);
        solver.solution.x.clone()
    }

    /// 300 random bounded, feasible programs shaped like the design's
    /// subproblems (a box, linear rows and 3-row cones, all met at z = 0)
    /// and rows scaled over 1e-4..1e4: the dense method certifies each and
    /// its optimal value equals Clarabel's to 1e-6 relative.
    #[test]
    fn dense_method_matches_clarabel_on_random_programs() {
        let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for case in 0..300 {
            let n = 2 + case % 5;
            let n_lin = 3 + case % 11;
            let n_soc = case % 7;
            let mut rows: Vec<Vec<f64>> = Vec::new();
            let mut h = Vec::new();
            for j in 0..n {
                for s in [1.0, -1.0] {
                    let mut r = vec![0.0; n];
                    r[j] = s;
                    rows.push(r);
                    h.push(5.0);
                }
            }
            for _ in 0..n_lin {
                let scale = 10f64.powf(4.0 * next());
                rows.push((0..n).map(|_| scale * next()).collect());
                h.push(scale * (0.1 + next().abs()));
            }
            let n_nonneg = rows.len();
            for _ in 0..n_soc {
                let scale = 10f64.powf(4.0 * next());
                // s = (1 + a₀z, a₁z, a₂z): rows −a₀, −a₁, −a₂.
                for _ in 0..3 {
                    rows.push((0..n).map(|_| -scale * next()).collect());
                }
                h.extend([scale, 0.0, 0.0]);
            }
            let m = rows.len();
            let mut colptr = vec![0];
            let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
            for j in 0..n {
                for (i, r) in rows.iter().enumerate() {
                    rowval.push(i);
                    nzval.push(r[j]);
                }
                colptr.push(rowval.len());
            }
            let a = CscMatrix::new(m, n, colptr, rowval, nzval);
            let mut cones = vec![NonnegativeConeT(n_nonneg)];
            cones.extend((0..n_soc).map(|_| SecondOrderConeT(3)));
            let q: Vec<f64> = (0..n).map(|_| next()).collect();
            let dense = dense_first(&q, &a, &h, &cones)
                .unwrap_or_else(|| panic!("case {case}: the dense method did not certify"));
            let reference = clarabel(&q, &a, &h, &cones);
            let value = |z: &[f64]| z.iter().zip(&q).map(|(z, q)| z * q).sum::<f64>();
            let (vd, vr) = (value(&dense), value(&reference));
            assert!(
                (vd - vr).abs() <= 1e-6 * vr.abs().max(1.0),
                "case {case}: dense {vd} vs Clarabel {vr}"
            );
        }
    }
}

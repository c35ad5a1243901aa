//! One convex subproblem of the convex-concave procedure, solved by the dense
//! interior-point method (Clarabel when that cannot certify a solution).
//!
//! Variables z = (x, r): the gains x = (k_p, k_i[, k_d]) and r, a lower
//! bound on the weighted return difference. With u_k = (1 + L_k(x_j))/
//! |1 + L_k(x_j)| at the current iterate x_j and L_k(x) = Σ x_i B_ik:
//!
//! - sensitivity rows (one per frequency of the active set):
//!   Re(ū_k (1 + L_k(x))) ≥ c_k·r, with c_k = 1 above Ω₁ and c_k = Ω₁/ω_k on
//!   (0, Ω₁] (Stein's Eq. 11a, |S| ≤ M_s ω/Ω₁). By Cauchy–Schwarz
//!   |1 + L_k| ≥ Re(ū_k(1 + L_k)), so every solution is truly feasible on
//!   the active set and M_s ≤ 1/r there;
//! - cap rows (second-order cones): ‖(Re L_k, Im L_k)‖₂ ≤ g_k (g_k = 1 for
//!   ω_k ≥ ω_c, the structural-mode bound at listed frequencies);
//! - M_t rows (cones): |L_k(x)| ≤ M_t,max·Re(ū_k(1 + L_k(x))), which implies
//!   |T_k| ≤ M_t,max;
//! - gain signs σ_i x_i ≥ 0 (the signs of the stabilising start);
//! - gain bounds lo_i ≤ x_i ≤ hi_i (`design.controller.gain_bounds`, linear
//!   rows; the solution is projected onto them to remove the interior-point
//!   solver's ~1e-9 slack, so reported gains meet them exactly).
//!
//! A gain schedule (`super::schedule`) makes the variables the table's
//! coefficients z, the gains at each scheduling point linear in them,
//! x_g = Σ_j φ_j z_{j·n + g}; the sign and bound rows then hold at every
//! distinct point φ of the law (`law`), and the basis B of a row already
//! carries its case's φ.
//!
//! Objectives: `MaxR` (maximise r, i.e. minimise the M_s bound 1/r),
//! `MaxKi` (maximise σ_i k_i with r ≥ 1/M_s,max fixed) or `MinNorm`
//! (minimise t ≥ ‖D z‖₂, a schedule's roughness, with r ≥ r_min fixed: one
//! more variable t and one cone of dimension 1 + rows of D).

use crate::numerics::conic::{
    solve_linear_conic_dense, Conic, NonnegativeConeT, SecondOrderConeT, SupportedConeT,
};
use num_complex::Complex64;

use crate::error::Result;

/// Largest r allowed (M_s ≥ 0.01): keeps the problem bounded when the
/// active set holds no high-frequency point.
const R_MAX: f64 = 100.0;

/// A sensitivity row: basis B_k (one entry per variable), weight c_k ≥ 1,
/// direction u_k (|u_k| = 1).
#[derive(Debug, Clone, Copy)]
pub(crate) struct SensRow<'a> {
    pub b: &'a [Complex64],
    pub c: f64,
    pub u: Complex64,
}

/// A cone row |L_k(x)| ≤ bound.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CapRow<'a> {
    pub b: &'a [Complex64],
    pub bound: f64,
}

/// What the subproblem optimises.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum SocpObjective<'a> {
    /// Maximise r.
    MaxR,
    /// Maximise sign·k_i subject to r ≥ r_min (= 1/M_s,max).
    MaxKi { r_min: f64, sign: f64 },
    /// Minimise ‖D z‖₂ (D's rows dense over the variables) subject to
    /// r ≥ r_min.
    MinNorm { r_min: f64, rows: &'a [Vec<f64>] },
}

/// One subproblem.
#[derive(Debug, Clone)]
pub(crate) struct Socp<'a> {
    /// Variables (gains, or a schedule's coefficients), r excluded.
    pub n: usize,
    /// The scheduling points' basis values φ (each of length n / gains);
    /// `[[1.0]]` for a plain controller, whose variables are the gains.
    pub law: &'a [Vec<f64>],
    pub sens: &'a [SensRow<'a>],
    pub caps: &'a [CapRow<'a>],
    /// M_t rows: the sensitivity rows' (B, u) with this bound.
    pub mt: Option<(f64, &'a [SensRow<'a>])>,
    /// σ_g per gain: +1 (x_g ≥ 0), −1 (x_g ≤ 0) or 0 (free).
    pub signs: &'a [f64],
    /// (lo, hi) per gain, ±∞ where unbounded (empty: none).
    pub bounds: &'a [(f64, f64)],
    pub objective: SocpObjective<'a>,
}

/// Solution: the gains and r.
#[derive(Debug, Clone)]
pub(crate) struct SocpSolution {
    pub x: Vec<f64>,
    pub r: f64,
}

/// The rows A z ≤ h (or A z + s = h, s in a cone) of a subproblem, A dense
/// and row-major over the variables z = (gains, r).
struct Rows {
    nv: usize,
    a: Vec<f64>,
    h: Vec<f64>,
}

impl Rows {
    /// Appends a zero row with right-hand side `h`, returned to be filled.
    fn push(&mut self, h: f64) -> &mut [f64] {
        let start = self.a.len();
        self.a.resize(start + self.nv, 0.0);
        self.h.push(h);
        &mut self.a[start..]
    }

    fn len(&self) -> usize {
        self.h.len()
    }
}

impl Socp<'_> {
    /// Solves with Clarabel (verbose off). Returns `Ok(None)` when Clarabel
    /// reports the subproblem infeasible or fails to converge, errors only
    /// for a solver set-up failure.
    pub fn solve(&self) -> Result<Option<SocpSolution>> {
        let n = self.n;
        // Gains, r, then t for MinNorm.
        let min_norm = matches!(self.objective, SocpObjective::MinNorm { .. });
        let nv = n + 1 + usize::from(min_norm);
        let ri = n;
        let rows_hint = self.sens.len() + 3 * (self.caps.len() + self.mt.map_or(0, |m| m.1.len()));
        let mut rows = Rows {
            nv,
            a: Vec::with_capacity((rows_hint + 2 * nv + 2) * nv),
            h: Vec::with_capacity(rows_hint + 2 * nv + 2),
        };
        self.push_nonnegative_rows(&mut rows);
        let mut cones: Vec<SupportedConeT<f64>> = vec![NonnegativeConeT(rows.len())];
        self.push_cone_rows(&mut rows, &mut cones);
        let mut q = vec![0.0; nv];
        match self.objective {
            SocpObjective::MaxR => q[ri] = -1.0,
            SocpObjective::MaxKi { sign, .. } => q[1] = -sign,
            SocpObjective::MinNorm { rows: d, .. } => {
                // s = (t, D z) ∈ SOC(1 + rows).
                rows.push(0.0)[ri + 1] = -1.0;
                for drow in d {
                    for (a, v) in rows.push(0.0).iter_mut().zip(drow).take(n) {
                        *a = -v;
                    }
                }
                cones.push(SecondOrderConeT(1 + d.len()));
                q[ri + 1] = 1.0;
            }
        }
        let Conic::Solved(z) = solve_linear_conic_dense(&q, &rows.a, &rows.h, &cones)? else {
            return Ok(None);
        };
        // The projection onto the bounds is exact only where the variables
        // are the gains; a law's rows hold to the solver's tolerance.
        let plain = self.law.len() == 1 && self.law[0] == [1.0];
        let x: Vec<f64> = z[..n]
            .iter()
            .enumerate()
            .map(|(i, &v)| match self.bounds.get(i) {
                Some(&(lo, hi)) if plain => v.clamp(lo, hi),
                _ => v,
            })
            .collect();
        Ok(Some(SocpSolution { x, r: z[ri] }))
    }

    /// Appends the linear rows A z ≤ h of z = (gains, r): the sensitivity
    /// rows, the gains' signs and bounds, r ≤ [`R_MAX`] and, for
    /// [`SocpObjective::MaxKi`], r ≥ r_min.
    fn push_nonnegative_rows(&self, rows: &mut Rows) {
        let n = self.n;
        let ri = n;
        // Nonnegative block: A z + s = h, s ≥ 0  ⇔  A z ≤ h.
        for row in self.sens {
            // c r − Σ x_i Re(ū B_i) ≤ Re(ū)
            let a = rows.push(row.u.re);
            for (ai, b) in a.iter_mut().zip(row.b).take(n) {
                *ai = -(row.u.conj() * b).re;
            }
            a[ri] = row.c;
        }
        let gains = self.signs.len().max(1);
        // The row a·z of gain g at the law's point φ: a_{j·gains + g} = s·φ_j.
        let gain_row = |rows: &mut Rows, h: f64, phi: &[f64], g: usize, s: f64| {
            let a = rows.push(h);
            for (j, &f) in phi.iter().enumerate() {
                if j * gains + g < n {
                    a[j * gains + g] = s * f;
                }
            }
        };
        for phi in self.law {
            for (g, &s) in self.signs.iter().enumerate().take(n) {
                if s != 0.0 {
                    gain_row(rows, 0.0, phi, g, -s);
                }
            }
        }
        for phi in self.law {
            for (g, &(lo, hi)) in self.bounds.iter().enumerate().take(n) {
                if hi.is_finite() {
                    gain_row(rows, hi, phi, g, 1.0);
                }
                if lo.is_finite() {
                    gain_row(rows, -lo, phi, g, -1.0);
                }
            }
        }
        rows.push(R_MAX)[ri] = 1.0;
        if let SocpObjective::MaxKi { r_min, .. } | SocpObjective::MinNorm { r_min, .. } =
            self.objective
        {
            rows.push(-r_min)[ri] = -1.0;
        }
    }

    /// Appends the second-order cones, three rows each: the bandwidth caps
    /// |L_k| ≤ bound and, with an M_t bound, |L_k| ≤ M_t,max·Re(ū_k(1 + L_k))
    /// per sensitivity row.
    fn push_cone_rows(&self, rows: &mut Rows, cones: &mut Vec<SupportedConeT<f64>>) {
        let n = self.n;
        // The (Re L, Im L) rows of a cone: s = −A z.
        let push_l = |rows: &mut Rows, b: &[Complex64]| {
            for (a, b) in rows.push(0.0).iter_mut().zip(b).take(n) {
                *a = -b.re;
            }
            for (a, b) in rows.push(0.0).iter_mut().zip(b).take(n) {
                *a = -b.im;
            }
        };
        // Cones: s = h − A z ∈ SOC(3) with s = (bound, Re L, Im L).
        for cap in self.caps {
            rows.push(cap.bound);
            push_l(rows, cap.b);
            cones.push(SecondOrderConeT(3));
        }
        if let Some((mt, mrows)) = self.mt {
            for row in mrows {
                // s0 = M_t Re(ū (1 + L)) = M_t Re ū + Σ x_i M_t Re(ū B_i)
                let a0 = rows.push(mt * row.u.re);
                for (a, b) in a0.iter_mut().zip(row.b).take(n) {
                    *a = -mt * (row.u.conj() * b).re;
                }
                push_l(rows, row.b);
                cones.push(SecondOrderConeT(3));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn max_r_on_a_static_gain() {
        // L = x·1 at one frequency, u = 1: maximise r s.t. 1 + x ≥ r, |x| ≤ 0.5.
        let one = Complex64::new(1.0, 0.0);
        let zero = Complex64::new(0.0, 0.0);
        let sens = [SensRow {
            b: &[one, zero],
            c: 1.0,
            u: one,
        }];
        let caps = [CapRow {
            b: &[one, zero],
            bound: 0.5,
        }];
        let law = [vec![1.0]];
        let socp = Socp {
            n: 2,
            law: &law,
            sens: &sens,
            caps: &caps,
            mt: None,
            signs: &[0.0, 0.0],
            bounds: &[],
            objective: SocpObjective::MaxR,
        };
        let s = socp.solve().unwrap().unwrap();
        assert!((s.r - 1.5).abs() < 1e-6, "{s:?}");
        assert!((s.x[0] - 0.5).abs() < 1e-6);
        // A gain bound x ≤ 0.2 binds instead of the cone: r = 1.2.
        let bounded = Socp {
            bounds: &[(f64::NEG_INFINITY, 0.2), (f64::NEG_INFINITY, f64::INFINITY)],
            ..socp
        };
        let s = bounded.solve().unwrap().unwrap();
        assert!((s.r - 1.2).abs() < 1e-6, "{s:?}");
        assert!(s.x[0] <= 0.2);
        // Least |x₀ − x₁| with r ≥ 1.3 (x₀ ≥ 0.3): x₀ = 0.3 and x₁ free to
        // follow it; with x₁ ≤ 0.1 as well, ‖D z‖ = 0.2.
        let d = [vec![1.0, -1.0]];
        let norm = Socp {
            objective: SocpObjective::MinNorm {
                r_min: 1.3,
                rows: &d,
            },
            bounds: &[(f64::NEG_INFINITY, f64::INFINITY), (f64::NEG_INFINITY, 0.1)],
            ..socp
        };
        let s = norm.solve().unwrap().unwrap();
        assert!(s.r >= 1.3 - 1e-7 && s.x[0] >= 0.3 - 1e-7, "{s:?}");
        assert!((s.x[0] - s.x[1] - 0.2).abs() < 1e-6, "{s:?}");
    }
}

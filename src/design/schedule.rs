//! Gain schedules: gains as linear combinations of basis functions of the
//! scheduling variables (dynamic pressure, Mach, angle of attack …), so a
//! whole envelope is designed as one law (issue 13).
//!
//! With basis values φ_j(σ) at the scheduling point σ and table
//! coefficients z, gain g is x_g(σ) = Σ_j φ_j(σ) z_{j·n + g} (n gains): L
//! stays linear in z at every case, so each step of the convex-concave
//! procedure is still one SOCP, now over the coefficients of the table.
//!
//! - `polynomial`: every monomial of total degree ≤ d in the normalised
//!   variables σ̂ = (σ − c)/h, with c and h the centre and half-range of the
//!   cases' values (so the coefficients are of one scale whatever the units);
//! - `piecewise_linear`: the tensor-product hat functions on the given
//!   breakpoints, i.e. the gain table flight-control computers load, looked
//!   up by multilinear interpolation and held constant beyond its edges; the
//!   coefficients are the table's entries.
//!
//! The lead (θ) is shared by the whole envelope, or fixed per region of
//! the scheduling space ([`LeadRegions`]).

use serde::Serialize;

pub use super::lead_regions::LeadRegions;

use crate::error::{Error, Result};

/// Highest polynomial degree of a schedule.
pub const MAX_SCHEDULE_DEGREE: usize = 4;
/// Most basis functions (monomials or table nodes) of a schedule: each adds
/// one variable per gain to every subproblem.
pub const MAX_SCHEDULE_BASIS: usize = 64;
/// Most scheduling variables.
pub const MAX_SCHEDULE_VARIABLES: usize = 4;
/// Largest relative rise of the worst M_s a smoothed table may cost.
pub const MAX_SMOOTHNESS_TOLERANCE: f64 = 0.5;

/// The family of basis functions.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ScheduleBasis {
    /// Monomials of total degree ≤ `degree` in the normalised variables.
    Polynomial {
        /// The total degree d.
        degree: usize,
    },
    /// Multilinear interpolation on a grid of breakpoints (one increasing
    /// list per variable, in the variables' order).
    PiecewiseLinear {
        /// Breakpoints per variable, in the variable's unit.
        breakpoints: Vec<Vec<f64>>,
    },
}

/// A gain schedule over the plants of a design: the variables, the basis
/// and each plant's scheduling point.
#[derive(Debug, Clone, PartialEq)]
pub struct GainSchedule {
    /// Names of the scheduling variables.
    pub variables: Vec<String>,
    /// The basis functions.
    pub basis: ScheduleBasis,
    /// Each plant's values of the variables (in `variables` order).
    pub points: Vec<Vec<f64>>,
    /// Centre c and half-range h per variable (polynomial normalisation).
    centre: Vec<f64>,
    half_range: Vec<f64>,
    /// Exponents of each monomial (polynomial) or node indices (table).
    terms: Vec<Vec<usize>>,
    /// Regions of the scheduling space each with its own fixed lead
    /// (`None`: one lead shared by the whole envelope).
    pub lead_regions: Option<LeadRegions>,
    /// Smoothing of a table: the relative rise ε of the worst M_s allowed
    /// for the smoothest table (see [`GainSchedule::roughness_rows`];
    /// `None`: no smoothing).
    pub smoothness: Option<f64>,
}

impl GainSchedule {
    /// A polynomial schedule of total degree `degree` in `variables`, with
    /// each plant's scheduling point in `points`. Errors name
    /// `schedule.polynomial_degree` and `schedule.variables`.
    pub fn polynomial(
        variables: Vec<String>,
        degree: usize,
        points: Vec<Vec<f64>>,
    ) -> Result<Self> {
        check_variables(&variables)?;
        if degree > MAX_SCHEDULE_DEGREE {
            return Err(Error::invalid(
                "schedule.polynomial_degree",
                format!("is {degree}; the limit is {MAX_SCHEDULE_DEGREE}"),
            ));
        }
        let terms = monomials(variables.len(), degree);
        check_basis_size(terms.len())?;
        let (centre, half_range) = normalisation(&points, variables.len());
        Ok(GainSchedule {
            basis: ScheduleBasis::Polynomial { degree },
            variables,
            points,
            centre,
            half_range,
            terms,
            lead_regions: None,
            smoothness: None,
        })
    }

    /// One controller for every plant (`n` of them): the law of degree 0
    /// over no variable, its one term the constant 1. The CCP over it is
    /// the multi-model design (the worst M_s over all plants).
    pub fn one_controller(n: usize) -> Self {
        GainSchedule {
            basis: ScheduleBasis::Polynomial { degree: 0 },
            variables: Vec::new(),
            points: vec![Vec::new(); n],
            centre: Vec::new(),
            half_range: Vec::new(),
            terms: vec![Vec::new()],
            lead_regions: None,
            smoothness: None,
        }
    }

    /// A piecewise-linear table on `breakpoints` (one strictly increasing
    /// list of at least two finite values per variable). Errors name
    /// `schedule.breakpoints.<variable>`.
    pub fn piecewise_linear(
        variables: Vec<String>,
        breakpoints: Vec<Vec<f64>>,
        points: Vec<Vec<f64>>,
    ) -> Result<Self> {
        check_variables(&variables)?;
        for (name, b) in variables.iter().zip(&breakpoints) {
            let ok = b.len() >= 2
                && b.iter().all(|v| v.is_finite())
                && b.windows(2).all(|w| w[0] < w[1]);
            if !ok {
                return Err(Error::invalid(
                    format!("schedule.breakpoints.{name}"),
                    format!("is {b:?}; give at least two finite, strictly increasing breakpoints"),
                ));
            }
        }
        let mut terms = vec![Vec::new()];
        for b in &breakpoints {
            terms = terms
                .into_iter()
                .flat_map(|t| {
                    (0..b.len()).map(move |i| {
                        let mut t = t.clone();
                        t.push(i);
                        t
                    })
                })
                .collect();
            check_basis_size(terms.len())?;
        }
        let n = variables.len();
        Ok(GainSchedule {
            basis: ScheduleBasis::PiecewiseLinear { breakpoints },
            variables,
            points,
            centre: vec![0.0; n],
            half_range: vec![1.0; n],
            terms,
            lead_regions: None,
            smoothness: None,
        })
    }

    /// The law with its lead fixed per region of `regions`.
    pub fn with_lead_regions(mut self, regions: LeadRegions) -> Self {
        self.lead_regions = Some(regions);
        self
    }

    /// The same schedule at other scheduling points (a polynomial's
    /// normalisation is recomputed over them).
    pub fn with_points(mut self, points: Vec<Vec<f64>>) -> Self {
        if matches!(self.basis, ScheduleBasis::Polynomial { .. }) {
            (self.centre, self.half_range) = normalisation(&points, self.variables.len());
        }
        self.points = points;
        self
    }

    /// Refuses a law that the scheduling points do not determine: a table
    /// breakpoint where no point's hat weight is nonzero, or a basis whose
    /// values at the points are linearly dependent (rank of the points ×
    /// terms matrix below the number of terms, singular values under
    /// 1e-10 of the largest). Such a law's free coefficients would be
    /// arbitrary: the cases say nothing about the gains there. Errors name
    /// `schedule.breakpoints.<variable>`, `schedule.breakpoints` or
    /// `schedule.polynomial_degree`.
    pub fn check_determined(&self) -> Result<()> {
        if let ScheduleBasis::PiecewiseLinear { breakpoints } = &self.basis {
            for (v, (name, b)) in self.variables.iter().zip(breakpoints).enumerate() {
                self.check_breakpoints_carry_points(v, name, b)?;
            }
        }
        let mut rows: Vec<Vec<f64>> = Vec::new();
        for p in &self.points {
            let phi = self.basis_at(p);
            if phi.iter().any(|v| !v.is_finite()) {
                return Err(Error::invalid(
                    "schedule",
                    format!(
                        "the scheduling point {p:?} gives basis values beyond f64 ({phi:?}): a variable whose cases span too narrow a range to normalise (half-ranges {:?}), or values too large for the degree; rescale the variable or lower the degree",
                        self.half_range
                    ),
                ));
            }
            if !rows.contains(&phi) {
                rows.push(phi);
            }
        }
        let m = self.terms.len();
        let rank = numerical_rank(&rows, m);
        if rank >= m {
            return Ok(());
        }
        let (field, what) = match &self.basis {
            ScheduleBasis::Polynomial { degree } => (
                "schedule.polynomial_degree",
                format!(
                    "a polynomial of degree {degree} in {} variable(s)",
                    self.variables.len()
                ),
            ),
            ScheduleBasis::PiecewiseLinear { .. } => (
                "schedule.breakpoints",
                "the table on these breakpoints".to_string(),
            ),
        };
        Err(Error::invalid(
            field,
            format!(
                "the cases' {} distinct scheduling points determine only {rank} of the {m} terms of {what}: the other coefficients would be arbitrary; lower the degree, remove breakpoints or add cases",
                rows.len()
            ),
        ))
    }

    /// Breakpoint i of variable `v` must carry some point (a nonzero hat).
    fn check_breakpoints_carry_points(&self, v: usize, name: &str, b: &[f64]) -> Result<()> {
        let values: Vec<f64> = self
            .points
            .iter()
            .filter_map(|p| p.get(v).copied())
            .collect();
        let (lo, hi) = values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, c), &x| {
                (a.min(x), c.max(x))
            });
        for (i, node) in b.iter().enumerate() {
            if values.iter().any(|&x| hat_values(b, x)[i] > 0.0) {
                continue;
            }
            let left = if i > 0 { b[i - 1] } else { *node };
            let right = b.get(i + 1).copied().unwrap_or(*node);
            return Err(Error::invalid(
                format!("schedule.breakpoints.{name}"),
                format!(
                    "breakpoint {node} carries no case: the cases' {name} lie in [{lo}, {hi}], so the table's gains at {name} = {node} would be arbitrary; remove the breakpoint or add a case with {name} in ({left}, {right})"
                ),
            ));
        }
        Ok(())
    }

    /// The same family of law over `points` only (a lead region's cases),
    /// reduced until those points determine it: a polynomial keeps its
    /// degree; a table keeps, per variable, the breakpoints that carry one
    /// of the points (a variable left with fewer than two is dropped: the
    /// law is constant along it there). A law the points still do not
    /// determine is one controller. The hats at the points are unchanged,
    /// since a dropped breakpoint carries none of them.
    pub fn restricted_to(&self, points: Vec<Vec<f64>>) -> GainSchedule {
        let n = points.len();
        let law = match &self.basis {
            ScheduleBasis::Polynomial { degree } => {
                GainSchedule::polynomial(self.variables.clone(), *degree, points)
            }
            ScheduleBasis::PiecewiseLinear { breakpoints } => {
                let mut variables = Vec::new();
                let mut lists = Vec::new();
                let mut keep = Vec::new();
                for (v, (name, b)) in self.variables.iter().zip(breakpoints).enumerate() {
                    let carried: Vec<f64> = (0..b.len())
                        .filter(|&i| points.iter().any(|p| hat_values(b, p[v])[i] > 0.0))
                        .map(|i| b[i])
                        .collect();
                    if carried.len() >= 2 {
                        variables.push(name.clone());
                        lists.push(carried);
                        keep.push(v);
                    }
                }
                if variables.is_empty() {
                    return GainSchedule::one_controller(n);
                }
                let reduced = points
                    .iter()
                    .map(|p| keep.iter().map(|&v| p[v]).collect())
                    .collect();
                GainSchedule::piecewise_linear(variables, lists, reduced)
            }
        };
        match law {
            Ok(l) if l.check_determined().is_ok() => l,
            _ => GainSchedule::one_controller(n),
        }
    }

    /// The table smoothed: the design then returns the smoothest table
    /// whose worst M_s is at most (1 + `ms_tolerance`) times the optimum's
    /// (the roughness penalty in its constrained form: the tolerance is
    /// what an engineer can sign off, a penalty weight is not). Errors name
    /// `schedule.smoothness.ms_tolerance` (not finite, or outside
    /// [0, 0.5]) and `schedule.smoothness` (a polynomial law, whose
    /// smoothness is its degree, or a table without a variable of three
    /// or more breakpoints, which has no curvature to lower).
    pub fn with_smoothness(mut self, ms_tolerance: f64) -> Result<Self> {
        if !(ms_tolerance.is_finite() && (0.0..=MAX_SMOOTHNESS_TOLERANCE).contains(&ms_tolerance)) {
            return Err(Error::invalid(
                "schedule.smoothness.ms_tolerance",
                format!(
                    "is {ms_tolerance}; give the relative rise of the worst M_s allowed, in [0, {MAX_SMOOTHNESS_TOLERANCE}]"
                ),
            ));
        }
        let ScheduleBasis::PiecewiseLinear { breakpoints } = &self.basis else {
            return Err(Error::invalid(
                "schedule.smoothness",
                "applies to a piecewise-linear table (breakpoints); a polynomial law's smoothness is its degree",
            ));
        };
        if breakpoints.iter().all(|b| b.len() < 3) {
            return Err(Error::invalid(
                "schedule.smoothness",
                "the table has no variable with three or more breakpoints: a table linear between two has no kink to smooth",
            ));
        }
        self.smoothness = Some(ms_tolerance);
        Ok(self)
    }

    /// The roughness of a table as rows D over its coefficients z (gain g
    /// of term j at z[j·n + g], `n` gains): per gain, per variable with
    /// three or more breakpoints b and per interior node i, the change of
    /// slope there, (z₊ − z)/(b_{i+1} − b_i) − (z − z₋)/(b_i − b_{i−1}),
    /// times the variable's span b_last − b_first (so N·(z₊ − 2z + z₋) on
    /// N equal intervals) and divided by `scale[g]` (the gain's largest
    /// |entry|, so k_p and k_i weigh alike). ‖D z‖₂ is 0 exactly for a
    /// table multilinear in each variable. Empty for a polynomial law.
    pub fn roughness_rows(&self, n: usize, scale: &[f64]) -> Vec<Vec<f64>> {
        let ScheduleBasis::PiecewiseLinear { breakpoints } = &self.basis else {
            return Vec::new();
        };
        let index_of = |t: &[usize]| self.terms.iter().position(|u| u == t);
        let mut rows = Vec::new();
        for (j, t) in self.terms.iter().enumerate() {
            for (v, b) in breakpoints.iter().enumerate() {
                let i = t[v];
                if i == 0 || i + 1 >= b.len() {
                    continue;
                }
                let mut lo = t.clone();
                lo[v] = i - 1;
                let mut hi = t.clone();
                hi[v] = i + 1;
                let (Some(jl), Some(jh)) = (index_of(&lo), index_of(&hi)) else {
                    continue;
                };
                let span = b[b.len() - 1] - b[0];
                let (h1, h2) = (b[i] - b[i - 1], b[i + 1] - b[i]);
                for g in 0..n {
                    let w = span / scale.get(g).copied().filter(|s| *s > 0.0).unwrap_or(1.0);
                    let mut row = vec![0.0; self.terms.len() * n];
                    row[jh * n + g] = w / h2;
                    row[j * n + g] = -w / h2 - w / h1;
                    row[jl * n + g] = w / h1;
                    rows.push(row);
                }
            }
        }
        rows
    }

    /// The number of basis functions (coefficients per gain).
    pub fn n_basis(&self) -> usize {
        self.terms.len()
    }

    /// The basis values φ_j(σ) at the scheduling point σ.
    pub fn basis_at(&self, sigma: &[f64]) -> Vec<f64> {
        match &self.basis {
            ScheduleBasis::Polynomial { .. } => {
                let s: Vec<f64> = sigma
                    .iter()
                    .zip(self.centre.iter().zip(&self.half_range))
                    .map(|(v, (c, h))| (v - c) / h)
                    .collect();
                self.terms
                    .iter()
                    .map(|e| e.iter().zip(&s).map(|(&k, v)| v.powi(k as i32)).product())
                    .collect()
            }
            ScheduleBasis::PiecewiseLinear { breakpoints } => {
                let hats: Vec<Vec<f64>> = breakpoints
                    .iter()
                    .zip(sigma)
                    .map(|(b, &v)| hat_values(b, v))
                    .collect();
                self.terms
                    .iter()
                    .map(|t| t.iter().zip(&hats).map(|(&i, h)| h[i]).product())
                    .collect()
            }
        }
    }

    /// The coefficients of the constant function 1: a law whose gains are
    /// the same at every point embeds as z_{j·n + g} = constant_j · x_g.
    pub fn constant(&self) -> Vec<f64> {
        match &self.basis {
            // The first monomial has every exponent 0.
            ScheduleBasis::Polynomial { .. } => {
                let mut c = vec![0.0; self.terms.len()];
                c[0] = 1.0;
                c
            }
            // The hats are a partition of unity.
            ScheduleBasis::PiecewiseLinear { .. } => vec![1.0; self.terms.len()],
        }
    }

    /// Gain g's value at the point with basis values `phi`, from the
    /// coefficients `z` of `n` gains.
    pub fn gains(phi: &[f64], z: &[f64], n: usize) -> Vec<f64> {
        (0..n)
            .map(|g| phi.iter().enumerate().map(|(j, f)| f * z[j * n + g]).sum())
            .collect()
    }

    /// The table for the report: each term's description and coefficients.
    pub fn table(&self, z: &[f64], n: usize) -> Vec<ScheduleEntry> {
        self.terms
            .iter()
            .enumerate()
            .map(|(j, t)| ScheduleEntry {
                term: t.clone(),
                at: match &self.basis {
                    ScheduleBasis::PiecewiseLinear { breakpoints } => {
                        t.iter().zip(breakpoints).map(|(&i, b)| b[i]).collect()
                    }
                    ScheduleBasis::Polynomial { .. } => Vec::new(),
                },
                gains: z[j * n..(j + 1) * n].to_vec(),
            })
            .collect()
    }

    /// Centre and half-range of each variable (the polynomial's σ̂ =
    /// (σ − c)/h; 0 and 1 for a table).
    pub fn normalisation(&self) -> (&[f64], &[f64]) {
        (&self.centre, &self.half_range)
    }
}

/// One term of a schedule's table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScheduleEntry {
    /// The monomial's exponents per variable (polynomial) or the node's
    /// breakpoint indices (table).
    pub term: Vec<usize>,
    /// The node's values of the variables (table; empty for a polynomial).
    pub at: Vec<f64>,
    /// The coefficients of (k_p, k_i[, k_d]) for this term: the table's
    /// gains at the node, or the monomial's coefficients.
    pub gains: Vec<f64>,
}

/// 1 to [`MAX_SCHEDULE_VARIABLES`] names, non-empty and distinct; errors
/// name `schedule.variables…`.
pub(crate) fn check_variables(variables: &[String]) -> Result<()> {
    if variables.is_empty() || variables.len() > MAX_SCHEDULE_VARIABLES {
        return Err(Error::invalid(
            "schedule.variables",
            format!(
                "names {} variables; give 1 to {MAX_SCHEDULE_VARIABLES}",
                variables.len()
            ),
        ));
    }
    for (i, v) in variables.iter().enumerate() {
        if v.is_empty() || variables[..i].contains(v) {
            return Err(Error::invalid(
                format!("schedule.variables[{i}]"),
                format!("is {v:?}; the names must be non-empty and distinct"),
            ));
        }
    }
    Ok(())
}

fn check_basis_size(n: usize) -> Result<()> {
    if n > MAX_SCHEDULE_BASIS {
        return Err(Error::invalid(
            "schedule",
            format!("has {n} basis functions (monomials or table nodes); the limit is {MAX_SCHEDULE_BASIS}"),
        ));
    }
    Ok(())
}

/// Exponent vectors of every monomial of total degree ≤ d in m variables,
/// by increasing degree (the constant first).
fn monomials(m: usize, d: usize) -> Vec<Vec<usize>> {
    let mut out = Vec::new();
    for total in 0..=d {
        let mut stack = vec![(Vec::new(), total)];
        while let Some((prefix, left)) = stack.pop() {
            if prefix.len() + 1 == m {
                let mut e = prefix;
                e.push(left);
                out.push(e);
                continue;
            }
            for k in (0..=left).rev() {
                let mut p = prefix.clone();
                p.push(k);
                stack.push((p, left - k));
            }
        }
    }
    out
}

/// Centre and half-range of each variable over the points (half-range 1
/// where every point has the same value).
fn normalisation(points: &[Vec<f64>], m: usize) -> (Vec<f64>, Vec<f64>) {
    (0..m)
        .map(|v| {
            let (lo, hi) = points
                .iter()
                .filter_map(|p| p.get(v))
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                    (a.min(x), b.max(x))
                });
            if lo.is_finite() && hi > lo {
                (0.5 * (lo + hi), 0.5 * (hi - lo))
            } else if lo.is_finite() {
                (lo, 1.0)
            } else {
                (0.0, 1.0)
            }
        })
        .unzip()
}

/// The numerical rank of the rows (each of length `m`, finite): singular
/// values above 1e-10 of the largest, after each column is scaled to a
/// largest magnitude of 1 (which keeps the rank and any overflow out of
/// the decomposition).
fn numerical_rank(rows: &[Vec<f64>], m: usize) -> usize {
    if rows.is_empty() || m == 0 {
        return 0;
    }
    let scale: Vec<f64> = (0..m)
        .map(|j| rows.iter().map(|r| r[j].abs()).fold(0.0, f64::max))
        .map(|s| if s > 0.0 { 1.0 / s } else { 1.0 })
        .collect();
    let a = nalgebra::DMatrix::from_fn(rows.len(), m, |i, j| rows[i][j] * scale[j]);
    if a.iter().any(|v| !v.is_finite()) {
        return 0;
    }
    let sv = a.singular_values();
    let largest = sv.iter().fold(0.0f64, |x, &y| x.max(y));
    sv.iter().filter(|&&s| s > 1e-10 * largest).count()
}

/// The hat functions of breakpoints `b` at v (clamped to [b₀, b_last]):
/// two neighbours share the weight linearly, the rest are 0.
pub(super) fn hat_values(b: &[f64], v: f64) -> Vec<f64> {
    let mut h = vec![0.0; b.len()];
    let last = b.len() - 1;
    if v <= b[0] {
        h[0] = 1.0;
    } else if v >= b[last] {
        h[last] = 1.0;
    } else {
        let i = b
            .partition_point(|&x| x <= v)
            .saturating_sub(1)
            .min(last - 1);
        let t = (v - b[i]) / (b[i + 1] - b[i]);
        h[i] = 1.0 - t;
        h[i + 1] = t;
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monomials_of_degree_two_in_two_variables() {
        let m = monomials(2, 2);
        assert_eq!(m.len(), 6);
        assert_eq!(m[0], vec![0, 0]);
        for e in &m {
            assert!(e.iter().sum::<usize>() <= 2);
        }
    }

    #[test]
    fn hats_interpolate_and_sum_to_one() {
        let b = [100.0, 200.0, 400.0];
        assert_eq!(hat_values(&b, 50.0), vec![1.0, 0.0, 0.0]);
        assert_eq!(hat_values(&b, 300.0), vec![0.0, 0.5, 0.5]);
        assert_eq!(hat_values(&b, 400.0), vec![0.0, 0.0, 1.0]);
        let s = GainSchedule::piecewise_linear(
            vec!["qbar".into(), "mach".into()],
            vec![b.to_vec(), vec![0.5, 0.9]],
            vec![vec![150.0, 0.7]],
        )
        .expect("valid");
        let phi = s.basis_at(&[150.0, 0.7]);
        assert_eq!(phi.len(), 6);
        assert!((phi.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        // A table with every entry the same gain is that gain everywhere.
        let z: Vec<f64> = s
            .constant()
            .iter()
            .flat_map(|c| [2.0 * c, 3.0 * c])
            .collect();
        let g = GainSchedule::gains(&phi, &z, 2);
        assert!((g[0] - 2.0).abs() < 1e-15 && (g[1] - 3.0).abs() < 1e-15);
    }

    #[test]
    fn a_law_the_points_do_not_determine_is_refused() {
        let q = |v: &[f64]| v.iter().map(|&x| vec![x]).collect::<Vec<_>>();
        let table = |b: Vec<f64>, pts: &[f64]| {
            GainSchedule::piecewise_linear(vec!["qbar".into()], vec![b], q(pts)).expect("valid")
        };
        // Breakpoints beyond the cases at both ends: 0 and 900 carry none.
        let e = table(vec![0.0, 150.0, 450.0, 900.0], &[150.0, 300.0, 450.0])
            .check_determined()
            .expect_err("undetermined");
        assert_eq!(e.field(), Some("schedule.breakpoints.qbar"));
        assert!(
            e.to_string().contains("breakpoint 0 carries no case"),
            "{e}"
        );
        // Two breakpoints with no case between them: the one at 200 carries none.
        let e = table(vec![100.0, 200.0, 300.0], &[100.0, 300.0])
            .check_determined()
            .expect_err("undetermined");
        assert!(e.to_string().contains("breakpoint 200"), "{e}");
        table(vec![100.0, 200.0, 300.0], &[100.0, 250.0, 300.0])
            .check_determined()
            .expect("every node carries a case");
        // A quadratic through two distinct points is not determined.
        let e = GainSchedule::polynomial(vec!["qbar".into()], 2, q(&[100.0, 500.0, 100.0]))
            .expect("valid")
            .check_determined()
            .expect_err("rank 2 of 3");
        assert_eq!(e.field(), Some("schedule.polynomial_degree"));
        assert!(e.to_string().contains("determine only 2 of the 3"), "{e}");
        GainSchedule::polynomial(vec!["qbar".into()], 2, q(&[100.0, 300.0, 500.0]))
            .expect("valid")
            .check_determined()
            .expect("three points fix a quadratic");
        // A 2 × 2 table whose cases lie on its diagonal: every node carries
        // a case, yet the bilinear term is not determined.
        let diag = GainSchedule::piecewise_linear(
            vec!["qbar".into(), "mach".into()],
            vec![vec![0.0, 1.0], vec![0.0, 1.0]],
            vec![vec![0.0, 0.0], vec![0.5, 0.5], vec![1.0, 1.0]],
        )
        .expect("valid");
        let e = diag.check_determined().expect_err("rank 3 of 4");
        assert_eq!(e.field(), Some("schedule.breakpoints"));
        GainSchedule::one_controller(5)
            .check_determined()
            .expect("one controller");
        // A variable spanning a denormal range cannot be normalised: the
        // cubic's basis values overflow (found by the proto fuzzer, where
        // the decomposition used to panic on them).
        let e = GainSchedule::polynomial(vec!["alpha".into()], 3, q(&[0.0, 5e-324]))
            .expect("valid")
            .check_determined()
            .expect_err("beyond f64");
        assert_eq!(e.field(), Some("schedule"));
        // Huge but finite values are scaled before the decomposition.
        GainSchedule::polynomial(vec!["q".into()], 1, q(&[1e300, -1e300, 0.0]))
            .expect("valid")
            .check_determined()
            .expect("a line through three points");
    }

    #[test]
    fn a_polynomial_reproduces_its_constant() {
        let s = GainSchedule::polynomial(vec!["qbar".into()], 2, vec![vec![100.0], vec![500.0]])
            .expect("valid");
        assert_eq!(s.basis_at(&[500.0]), vec![1.0, 1.0, 1.0]);
        assert_eq!(s.basis_at(&[300.0]), vec![1.0, 0.0, 0.0]);
        assert_eq!(s.constant(), vec![1.0, 0.0, 0.0]);
        let e = GainSchedule::polynomial(vec!["q".into(), "q".into()], 1, vec![]).expect_err("dup");
        assert!(e.to_string().contains("schedule.variables[1]"), "{e}");
    }
}

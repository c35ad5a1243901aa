//! Point-cloud fits of Eq. 12c (Grauer Figs. 7 and 10, Table 4).
//!
//! Over a flight envelope each linear model gives one (p_u, M_s) point. Taking
//! logs of Eq. 12c, ln M_s = (π/Ω_a)·p_u + Ω₁/Ω_a, a straight line y = a·x + b
//! in x = p_u (rad/s), y = ln M_s. Three lines are fitted:
//!
//! - mean trend: ordinary least squares (closed form);
//! - lower bound: the line below every point, a·x_i + b ≤ y_i, with the least
//!   total gap Σ(y_i − a·x_i − b) — the best-case robustness achieved;
//! - upper bound: the line above every point with the least total gap — the
//!   worst case.
//!
//! Each bound is a linear program in (a, b) with one inequality row per
//! point, solved by `numerics::conic` (dense interior point, else Clarabel); rows that cannot bind (points off the relevant
//! convex hull) are dropped first, which leaves the LP unchanged (see
//! `hull_rows`). An interior-point answer is accurate to ~1e-8, so it is then
//! moved onto the exact vertex: the line through the extreme touching points
//! (or, if the optimum is not a vertex, shifted to touch the cloud), making
//! "lower ≤ every point ≤ upper" hold to rounding. Its objective equals the
//! optimum's; the line is unique unless the mean p_u coincides with a hull
//! vertex (then a range of slopes is optimal and a warning says so).
//!
//! Conversion: Ω_a = π/a, Ω₁ = b·Ω_a = πb/a (rad/s). A slope a ≤ 0 has no
//! bandwidth (error); an intercept b < 0 would mean Ω₁ < 0 and is reported
//! as null with a warning.
//!
//! Table 2 → Table 4. On the paper's six X-29 pairs (p_u, M_s) = (1.51, 1.3),
//! (1.52, 1.3), (2.86, 1.8), (3.05, 1.7), (5.12, 2.7), (5.18, 2.0) this gives
//! (Ω₁ / Ω_a, rad/s; slope a, intercept b):
//!
//! | fit   | here            | a, b here      | Table 4     | a, b of Table 4 |
//! |-------|-----------------|----------------|-------------|-----------------|
//! | upper | 1.308 / 17.51   | 0.1794, 0.0747 | 1.19 / 17.3 | 0.1816, 0.0688  |
//! | mean  | 1.103 / 20.14   | 0.1560, 0.0548 | 1.94 / 21.4 | 0.1468, 0.0907  |
//! | lower | 2.228 / 26.69   | 0.1177, 0.0835 | 3.52 / 29.5 | 0.1065, 0.1193  |
//!
//! The upper line runs through models 3 and 5 (the mean p_u, 3.207, lies on
//! that hull edge), the lower line through models 2 and 6. Table 4 was fitted
//! to unrounded M_s: Table 2 prints one decimal, and ±0.05 in M_s moves
//! ln M_s by up to ±0.04, which moves the small intercept b (hence
//! Ω₁ = πb/a) by tens of percent while Ω_a = π/a moves far less. The upper
//! lines agree closely: Table 4's passes through M_s = 1.801 at p_u = 2.86 and
//! 2.715 at 5.12, i.e. models 3 and 5 again. Table 4's lower line gives
//! M_s = 1.323 at p_u = 1.51 and 1.956 at 5.18, so it is consistent with the
//! rounded table only if models 1–2 had M_s ≥ 1.32 and model 6 ≥ 1.96, both
//! of which round as printed. The mean differs most (Ω₁ 1.10 vs 1.94): with
//! six points the least-squares intercept is dominated by that rounding (and
//! the paper does not say whether it fitted ln M_s or M_s; least squares on
//! M_s itself gives 1.46 / 20.5 here, no closer).

use crate::numerics::conic::{solve_linear_conic, Conic, CscMatrix, NonnegativeConeT};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

use std::f64::consts::PI;

/// Gap (in ln M_s) within which a point counts as on a line.
pub const ON_LINE_TOL: f64 = 1e-9;

/// One linear model's unstable pole (Σ Re p_u, rad/s) and peak sensitivity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CloudPoint {
    /// Σ Re p_u of the model's unstable poles, rad/s (≥ 0).
    pub p_u: f64,
    /// The model's peak sensitivity M_s, absolute (not dB), > 0.
    pub ms: f64,
}

/// How far the points sit from a line, in ln M_s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LineResiduals {
    /// Largest |y_i − (a·x_i + b)|.
    pub max_gap: f64,
    /// √(mean gap²).
    pub rms_gap: f64,
    /// Points within [`ON_LINE_TOL`] of the line.
    pub on_line: usize,
}

/// One fitted line and its Eq. 12c bandwidths.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CloudLine {
    /// Ω₁ = πb/a, rad/s; null when b < 0 (see warnings).
    pub omega_1: Option<f64>,
    /// Ω_a = π/a, rad/s.
    pub omega_a: f64,
    /// Slope, 1/(rad/s).
    pub a: f64,
    /// Intercept, ln M_s at p_u = 0.
    pub b: f64,
    /// How far the points sit from the line.
    pub residuals: LineResiduals,
}

/// Mean trend and bounds of a cloud.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CloudFit {
    /// Number of points.
    pub points: usize,
    /// Mean trend (least squares on ln M_s).
    pub mean: CloudLine,
    /// Lower bound: the line below every point (best-case robustness).
    pub lower: CloudLine,
    /// Upper bound: the line above every point (worst-case robustness).
    pub upper: CloudLine,
    /// Notes on the fit (an intercept b < 0, a bound not unique).
    pub warnings: Vec<String>,
}

#[derive(Clone, Copy, PartialEq)]
enum Side {
    Lower,
    Upper,
}

impl Side {
    fn name(self) -> &'static str {
        match self {
            Side::Lower => "lower",
            Side::Upper => "upper",
        }
    }
    /// +1 when the gap is y − line (lower), −1 when it is line − y.
    fn sign(self) -> f64 {
        match self {
            Side::Lower => 1.0,
            Side::Upper => -1.0,
        }
    }
}

/// Most points one fit takes (the CLI and the service alike).
pub const MAX_CLOUD_POINTS: usize = 100_000;
/// Largest Σ Re p_u of a point, rad/s: beyond it the bounding LPs lose
/// their scaling (a pole at 10⁶ rad/s is far past any airframe).
pub const MAX_CLOUD_P_U: f64 = 1e6;
/// Largest M_s of a point (ln M_s ≤ 13.8; an M_s of 10⁶ is no design).
pub const MAX_CLOUD_MS: f64 = 1e6;

fn validate(points: &[CloudPoint]) -> Result<(Vec<f64>, Vec<f64>)> {
    if points.is_empty() {
        return Err(Error::invalid(
            "points",
            "is empty; a fit needs points from at least two models",
        ));
    }
    if points.len() > MAX_CLOUD_POINTS {
        return Err(Error::invalid(
            "points",
            format!("{} points; the limit is {MAX_CLOUD_POINTS}", points.len()),
        ));
    }
    let mut x = Vec::with_capacity(points.len());
    let mut y = Vec::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        if !p.p_u.is_finite() {
            return Err(Error::invalid(
                format!("points[{i}].p_u"),
                format!("is {}; must be finite", p.p_u),
            ));
        }
        if p.p_u < 0.0 {
            return Err(Error::invalid(
                format!("points[{i}].p_u"),
                format!(
                    "is {}; Σ Re p_u of unstable poles cannot be negative",
                    p.p_u
                ),
            ));
        }
        if p.p_u > MAX_CLOUD_P_U {
            return Err(Error::invalid(
                format!("points[{i}].p_u"),
                format!("is {:e}; the limit is {MAX_CLOUD_P_U:e} rad/s", p.p_u),
            ));
        }
        if p.ms > MAX_CLOUD_MS && p.ms.is_finite() {
            return Err(Error::invalid(
                format!("points[{i}].ms"),
                format!("is {:e}; the limit is {MAX_CLOUD_MS:e}", p.ms),
            ));
        }
        if !p.ms.is_finite() || p.ms <= 0.0 {
            return Err(Error::invalid(
                format!("points[{i}].ms"),
                format!(
                    "is {}; M_s must be positive and finite (absolute, not dB)",
                    p.ms
                ),
            ));
        }
        x.push(p.p_u);
        y.push(p.ms.ln());
    }
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    if hi - lo <= 1e-12 * hi.abs().max(1.0) {
        return Err(Error::invalid(
            "points",
            format!(
                "all {} points have p_u = {lo}; a line needs at least two distinct p_u values",
                points.len()
            ),
        ));
    }
    Ok((x, y))
}

fn residuals(x: &[f64], y: &[f64], a: f64, b: f64) -> LineResiduals {
    let gaps: Vec<f64> = x
        .iter()
        .zip(y)
        .map(|(xi, yi)| (yi - (a * xi + b)).abs())
        .collect();
    LineResiduals {
        max_gap: gaps.iter().copied().fold(0.0, f64::max),
        rms_gap: (gaps.iter().map(|g| g * g).sum::<f64>() / gaps.len() as f64).sqrt(),
        on_line: gaps.iter().filter(|&&g| g <= ON_LINE_TOL).count(),
    }
}

/// Ordinary least squares, centred sums.
fn mean_line(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let xm = x.iter().sum::<f64>() / n;
    let ym = y.iter().sum::<f64>() / n;
    let sxx: f64 = x.iter().map(|v| (v - xm).powi(2)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(u, v)| (u - xm) * (v - ym)).sum();
    let a = sxy / sxx;
    (a, ym - a * xm)
}

/// Rows that can bind: the vertices of the lower convex hull of (x, σ·y)
/// (Andrew's monotone chain, O(n log n)). A line below every hull vertex is
/// below the whole hull and hence below every point, so the other rows are
/// implied and dropped — the LP is equivalent, and Clarabel's per-iteration
/// cost (~0.2 ms at 1303 rows) no longer scales with the cloud.
fn hull_rows(x: &[f64], y: &[f64], side: Side) -> Vec<usize> {
    let sigma = side.sign();
    let mut idx: Vec<usize> = (0..x.len()).collect();
    idx.sort_by(|&a, &b| {
        x[a].total_cmp(&x[b])
            .then((sigma * y[a]).total_cmp(&(sigma * y[b])))
    });
    let mut hull: Vec<usize> = Vec::new();
    for i in idx {
        // Same p_u as the previous vertex but higher (in σ·y): never binding.
        if hull.last().is_some_and(|&last| x[last] == x[i]) {
            continue;
        }
        while hull.len() >= 2 {
            let (a, b) = (hull[hull.len() - 2], hull[hull.len() - 1]);
            let cross =
                (x[b] - x[a]) * (sigma * (y[i] - y[a])) - (sigma * (y[b] - y[a])) * (x[i] - x[a]);
            if cross <= 0.0 {
                hull.pop();
            } else {
                break;
            }
        }
        hull.push(i);
    }
    hull
}

/// The bound LP: minimise Σ gaps over all points subject to gap ≥ 0 on
/// `rows`, i.e. min qᵀz s.t. A z + s = h, s ≥ 0 with z = (a, b) and one row
/// σ·(x_i, 1)·z ≤ σ·y_i per entry of `rows`.
fn bound_lp(x: &[f64], y: &[f64], rows: &[usize], side: Side) -> Result<(f64, f64)> {
    let (n, m) = (x.len(), rows.len());
    let sigma = side.sign();
    let q = vec![-sigma * x.iter().sum::<f64>(), -sigma * n as f64];
    // Column 0 holds σ·x_i (explicit zeros left out), column 1 holds σ.
    let mut rowval = Vec::with_capacity(2 * m);
    let mut nzval = Vec::with_capacity(2 * m);
    for (r, &i) in rows.iter().enumerate() {
        if x[i] != 0.0 {
            rowval.push(r);
            nzval.push(sigma * x[i]);
        }
    }
    let col1 = rowval.len();
    rowval.extend(0..m);
    nzval.extend(std::iter::repeat_n(sigma, m));
    let a_mat = CscMatrix::new(m, 2, vec![0, col1, col1 + m], rowval, nzval);
    let h: Vec<f64> = rows.iter().map(|&i| sigma * y[i]).collect();
    let cones = [NonnegativeConeT(m)];
    match solve_linear_conic(&q, &a_mat, &h, &cones)? {
        Conic::Solved(z) => Ok((z[0], z[1])),
        Conic::Failed(why) => Err(Error::numerical(
            "Clarabel",
            format!("the {} bound LP ended with status {why}", side.name()),
        )),
    }
}

/// Moves an interior-point solution onto the exact optimal vertex (see the
/// module docs). Returns (a, b, touches at two distinct p_u).
fn polish(x: &[f64], y: &[f64], side: Side, a: f64, b: f64) -> (f64, f64, bool) {
    let sigma = side.sign();
    let scale = 1.0 + y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let gap = |a: f64, b: f64, i: usize| sigma * (y[i] - a * x[i] - b);
    let total = |a: f64, b: f64| (0..x.len()).map(|i| gap(a, b, i)).sum::<f64>();
    let feasible = |a: f64, b: f64| (0..x.len()).all(|i| gap(a, b, i) >= -1e-13 * scale);
    let reference = total(a, b);
    for tol in [1e-6, 1e-8, 1e-10] {
        let active: Vec<usize> = (0..x.len())
            .filter(|&i| gap(a, b, i) <= tol * scale)
            .collect();
        let (Some(&i), Some(&j)) = (
            active.iter().min_by(|&&p, &&q| x[p].total_cmp(&x[q])),
            active.iter().max_by(|&&p, &&q| x[p].total_cmp(&x[q])),
        ) else {
            continue;
        };
        if x[j] - x[i] <= 1e-12 * x[j].abs().max(1.0) {
            continue;
        }
        let a2 = (y[j] - y[i]) / (x[j] - x[i]);
        let b2 = y[i] - a2 * x[i];
        if feasible(a2, b2) && total(a2, b2) <= reference + 1e-7 * scale * x.len() as f64 {
            return (a2, b2, true);
        }
    }
    // Not at a vertex: keep the slope, shift the line until it touches.
    let shift = (0..x.len())
        .map(|i| gap(a, b, i))
        .fold(f64::INFINITY, f64::min);
    (a, b + sigma * shift, false)
}

fn to_line(
    x: &[f64],
    y: &[f64],
    a: f64,
    b: f64,
    which: &str,
    warnings: &mut Vec<String>,
) -> Result<CloudLine> {
    if a.is_nan() || a <= 0.0 || !a.is_finite() || !b.is_finite() {
        return Err(Error::precondition(
            "points",
            format!(
                "the {which} line has slope a = {a} (intercept {b}): ln M_s does not grow with \
                 p_u across this cloud, so Ω_a = π/a is no bandwidth (Eq. 12c needs a > 0)"
            ),
        ));
    }
    let omega_a = PI / a;
    let omega_1 = if b >= 0.0 {
        Some(b * omega_a)
    } else {
        warnings.push(format!(
            "the {which} line has intercept b = {b:.6} < 0 (M_s < 1 at p_u = 0): Ω₁ = πb/a \
             would be negative and is not reported"
        ));
        None
    };
    Ok(CloudLine {
        omega_1,
        omega_a,
        a,
        b,
        residuals: residuals(x, y, a, b),
    })
}

/// Mean trend (least squares) and lower/upper bounds (LPs) of ln M_s vs p_u.
/// Errors name `points`, `points[i].p_u`, `points[i].ms`.
///
/// ```
/// use waterbed::limits::{fit_cloud, CloudPoint};
///
/// let points: Vec<CloudPoint> = [(1.5, 1.3), (2.9, 1.8), (5.1, 2.7), (3.5, 1.9)]
///     .iter()
///     .map(|&(p_u, ms)| CloudPoint { p_u, ms })
///     .collect();
/// let fit = fit_cloud(&points)?;
/// // Every point lies between the bounding lines ln M_s = a·p_u + b.
/// for p in &points {
///     let y = p.ms.ln();
///     assert!(y >= fit.lower.a * p.p_u + fit.lower.b - 1e-9);
///     assert!(y <= fit.upper.a * p.p_u + fit.upper.b + 1e-9);
/// }
/// # Ok::<(), waterbed::Error>(())
/// ```
pub fn fit_cloud(points: &[CloudPoint]) -> Result<CloudFit> {
    let (x, y) = validate(points)?;
    let mut warnings = Vec::new();
    let (am, bm) = mean_line(&x, &y);
    let mut bounds = Vec::with_capacity(2);
    for side in [Side::Lower, Side::Upper] {
        let (a0, b0) = bound_lp(&x, &y, &hull_rows(&x, &y, side), side)?;
        let (a, b, vertex) = polish(&x, &y, side, a0, b0);
        if !vertex {
            warnings.push(format!(
                "the {} line touches the cloud at a single p_u: the mean p_u coincides with a \
                 hull vertex, so a range of slopes is equally optimal (the interior-point \
                 solution is reported)",
                side.name()
            ));
        }
        // The bound must hold (to rounding) for every point.
        let sigma = side.sign();
        let worst = x
            .iter()
            .zip(&y)
            .map(|(xi, yi)| sigma * (yi - a * xi - b))
            .fold(f64::INFINITY, f64::min);
        if worst < -ON_LINE_TOL {
            return Err(Error::numerical(
                "cloud fit",
                format!("the {} line misses a point by {}", side.name(), -worst),
            ));
        }
        bounds.push((a, b));
    }
    let mean = to_line(&x, &y, am, bm, "mean", &mut warnings)?;
    let lower = to_line(&x, &y, bounds[0].0, bounds[0].1, "lower", &mut warnings)?;
    let upper = to_line(&x, &y, bounds[1].0, bounds[1].1, "upper", &mut warnings)?;
    Ok(CloudFit {
        points: points.len(),
        mean,
        lower,
        upper,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dropping the non-hull rows leaves the LP's solution unchanged.
    #[test]
    fn hull_presolve_matches_the_full_lp() {
        let mut seed: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut unif = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let x: Vec<f64> = (0..300).map(|_| 6.0 * unif()).collect();
        let y: Vec<f64> = x.iter().map(|v| 0.15 * v + 0.3 * unif()).collect();
        let all: Vec<usize> = (0..x.len()).collect();
        for side in [Side::Lower, Side::Upper] {
            let rows = hull_rows(&x, &y, side);
            assert!(rows.len() < 40, "{}", rows.len());
            let full = bound_lp(&x, &y, &all, side).unwrap();
            let hull = bound_lp(&x, &y, &rows, side).unwrap();
            let pf = polish(&x, &y, side, full.0, full.1);
            let ph = polish(&x, &y, side, hull.0, hull.1);
            assert!(
                (pf.0 - ph.0).abs() < 1e-12 && (pf.1 - ph.1).abs() < 1e-12,
                "{pf:?} {ph:?}"
            );
            assert!(pf.2 && ph.2);
        }
    }
}

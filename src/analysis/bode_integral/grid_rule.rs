//! The grid part by one rule: Gregory's corrected trapezoidal rule on the
//! analysis grid's log-uniform nodes.

use super::*;

/// The grid part by one rule: Gregory's corrected trapezoidal rule on all of
/// the grid's log-uniform nodes up to Ω.
pub(super) struct GridPart {
    pub(super) value: f64,
    /// ∫ max(f, 0) over the same range.
    pub(super) positive: f64,
    pub(super) error: f64,
    pub(super) evaluations: usize,
}

/// Fewest grid intervals for the Gregory rule: its half-density companion
/// (the error estimate) needs 16 intervals for the order-8 corrections at
/// both ends not to overlap.
pub(super) const GREGORY_MIN_INTERVALS: usize = 32;

/// The Gregory rule is accepted when |G_h − G_2h| is below this × scale.
pub(super) const GREGORY_TOL: f64 = 1e-7;

/// The grid part [w₀, Ω] (`f` = ω·ln|S| at the log-uniform nodes, `step`
/// apart in ln ω, from `w0`) by [`gregory`]. Error estimate: |G_h − G_2h|
/// (the same rule on every other node, whose interior error dominates the
/// difference) plus the size of G_h's last two end-correction terms (the
/// truncation of the corrections, which |G_h − G_2h| can miss when both
/// spacings under-resolve an end: a property test found a delayed loop
/// where the two end errors nearly cancelled). `None` — the caller then integrates panel by panel — when the
/// estimate exceeds [`GREGORY_TOL`]·scale or when at a split frequency (the
/// M_s peak, a gain crossover, a lightly damped mode) the nodes miss the
/// integrand: a feature narrower than the spacing that neither rule sees.
pub(super) fn grid_by_gregory<F: Fn(f64) -> f64>(
    f: &[f64],
    step: f64,
    w0: f64,
    splits: &[f64],
    f_at: F,
    scale: f64,
) -> Option<GridPart> {
    let n = f.len() - 1;
    if n < GREGORY_MIN_INTERVALS || !n.is_multiple_of(PANEL) || f.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let tol = GREGORY_TOL * scale;
    let (value, end_terms) = gregory_with_last_terms(f, 1, step);
    let error = (value - gregory(f, 2, step)).abs() + end_terms;
    if error.is_nan() || error > tol {
        return None;
    }
    let mut evaluations = 0;
    for &ws in splits {
        let x = (ws / w0).ln() / step;
        if !(x > 0.0 && x < n as f64) {
            continue;
        }
        let block = ((x / PANEL as f64) as usize).min(n / PANEL - 1) * PANEL;
        let miss = (interpolate(&f[block..=block + PANEL], x - block as f64) - f_at(ws)).abs();
        evaluations += 1;
        // A missed bump narrower than a step moves the integral by at most
        // about miss·step.
        if miss.is_nan() || miss * step > tol {
            return None;
        }
    }
    Some(GridPart {
        value,
        positive: positive_area(f, step),
        error,
        evaluations,
    })
}

/// Adds the grid part by [`grid_by_gregory`] to `acc` (`f_grid` = ω·ln|S|
/// at the lattice nodes, `step` apart in ln ω) when that rule is accepted;
/// says whether it was.
pub(super) fn add_by_grid_rule(
    part: &Integrand,
    f_grid: &[f64],
    step: f64,
    acc: &mut Areas,
) -> bool {
    let ln_s = |w: f64| part.h(w) * w;
    let Some(q) = grid_by_gregory(f_grid, step, part.lat.w[0], &part.splits, ln_s, part.scale)
    else {
        return false;
    };
    acc.evaluations += q.evaluations;
    acc.error += q.error;
    acc.positive += q.positive;
    acc.negative += q.value - q.positive;
    true
}

/// ∫ max(f, 0) for node values `f` spaced `step` (length minus one a
/// multiple of [`PANEL`]): runs of panels with no negative node by Gregory's
/// rule (Romberg's R(3,3) for a run of one panel), panels with both signs by
/// [`positive_part`] of their interpolating polynomial.
pub(super) fn positive_area(f: &[f64], step: f64) -> f64 {
    let panels = (f.len() - 1) / PANEL;
    let nodes = |p: usize| &f[p * PANEL..=(p + 1) * PANEL];
    let mut total = 0.0;
    let mut p = 0;
    while p < panels {
        if nodes(p).iter().all(|&v| v <= 0.0) {
            p += 1;
            continue;
        }
        if nodes(p).iter().any(|&v| v < 0.0) {
            total += positive_part(nodes(p)) * step;
            p += 1;
            continue;
        }
        let start = p;
        while p < panels && nodes(p).iter().all(|&v| v >= 0.0) {
            p += 1;
        }
        let run = &f[start * PANEL..=p * PANEL];
        total += if p - start >= 2 {
            gregory(run, 1, step)
        } else {
            romberg(run, step).map_or(0.0, |q| q.value)
        };
    }
    total
}

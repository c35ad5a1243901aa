//! Bode's sensitivity integral (the paper's Eq. 8), computed and compared
//! with theory.
//!
//! Theory (closed loop stable, L with unstable poles p_u):
//! - relative degree ≥ 2, or any strictly proper loop with a delay:
//!   ∫₀^∞ ln|S(jω)| dω = π Σ Re p_u;
//! - relative degree 1 without delay: π Σ Re p_u − (π/2)·lim_{s→∞} s·L(s).
//!
//! Numerics, in t = ln ω (ω dω = e^t dt makes the log grid uniform):
//! - on the analysis grid's log-uniform part up to Ω, first one rule over
//!   all of it: Gregory's corrected trapezoidal rule (order-8 end
//!   corrections) on the values of L the grid already holds. ω·ln|S| is
//!   analytic in a strip around the real t axis, where the trapezoidal rule
//!   converges exponentially and all of its error sits at the two ends, which
//!   the corrections remove; the error estimate is |G_h − G_2h| (the same
//!   rule on every other node, whose error dominates the difference). It is
//!   accepted when that is below 1e-7 × scale (scale being the larger of
//!   |theory| and the integrand's area) and the nodes match ln|S| at the
//!   split frequencies (the M_s peak, the gain crossovers, lightly damped
//!   modes: a feature narrower than the spacing would be invisible to both
//!   rules). On the demo loop this needs no evaluation beyond the grid's
//!   and the split checks, with an actual error of ~1e-10 relative;
//! - otherwise panel by panel: 8 grid intervals integrated by Romberg's
//!   R(3,3), accepted when |R(k,k) − R(k−1,k−1)| (the same rule on the
//!   subgrid of every other node, a conservative estimate) is below
//!   1e-9 × scale and the panel's interpolant matches ln|S| at the split
//!   frequencies inside it. Otherwise its spacing is halved (L at the
//!   midpoints, R(4,4), then R(5,5)), and a panel still failing goes to
//!   adaptive Gauss–Kronrod;
//! - [0, ω_first] by Gauss–Kronrod in u = ln(ω_first/ω), and any part of
//!   [ω_first, Ω] beyond the grid's uniform part (or a whole non-uniform
//!   grid) by adaptive Gauss–Kronrod split at the sign changes of ln|S|, at
//!   the split frequencies and every factor of two in ω (at most half a
//!   delay period), each piece to 1e-11 × scale absolute or 1e-10 relative;
//! - with a delay that turns more than 4096 half-periods below Ω, only
//!   [0, ω_s] (ω_s = ω_first + 4096·π/τ) numerically, and [ω_s, Ω] as the
//!   integrand's mean over a delay period, −ln max(1, |L|) (Jensen's
//!   formula), plus the closed-form antiderivative of its oscillation
//!   (a dilogarithm) at both ends: exact to O(|L'/L|/τ²), never more than
//!   a few thousand evaluations whatever τ (see `averaged_part`); the areas
//!   there from the period mean of max(ln|S|, 0), exact to O(1/τ). A
//!   warning says so. Where ω·τ exceeds 1e12 (e^{−jωτ} not known in double
//!   precision) the oscillating terms are bounded, not summed;
//! - [Ω, ∞) in closed form from the expansion of L at infinity,
//!   L = e^{−sτ} Σ aₖ s^{−k}, and ln|S| = −Re ln(1 + L) = Σ_m (−1)^m Re(L^m)/m,
//!   integrated term by term with generalised exponential integrals (exact
//!   for the oscillating delay terms). Ω is at least 4× the largest pole
//!   modulus (where the expansion converges geometrically), has
//!   |L(jΩ)| ≤ 0.1 and is a panel boundary of the grid when the grid reaches
//!   that far; up to ten powers of L and, in each, the expansion terms above
//!   1e-16 of its largest are kept (the smaller ones are below the rounding
//!   of the largest term's contribution: each term's weight is at most 1).
//!
//! `error_estimate` is the sum of the grid rule's (or the panels')
//! estimates, the Gauss–Kronrod error bounds and the bound on the tail's
//! truncated powers. It is an estimate, not a guarantee: the total is within
//! it on the resonant, delayed and unstable loops of tests/bode_integral.rs
//! (on the demo loop the estimate is ~3e-8 relative and the actual error
//! ~1.3e-10), but a search over 5000 random loops found a delayed one
//! (τ = 0.17 s) where a Romberg panel's estimate was ~10× low (actual error
//! 2.2e-7 absolute, 2.5e-8 relative: still far inside the 1e-6 promised,
//! which the property tests check on every random stable loop).
//!
//! The positive and negative areas split the same total: on the grid rule's
//! range, runs of panels without a negative node by Gregory's rule, panels
//! where ln|S| changes sign by the positive part of their interpolating
//! polynomial (within ~4e-9 of a dense reference on the demo loop).

use num_complex::Complex64;
use serde::Serialize;

use super::sensitivity::{ln_sensitivity, ln_sensitivity_into, ln_sensitivity_of};
use super::{modulus, GridResponse};
use crate::lti::OpenLoop;
use crate::numerics::{
    brent_root, expint_imag, gauss_kronrod_adaptive, gauss_kronrod_bounded, interrupt,
    kronrod15_batch, kronrod15_nodes, QuadratureResult,
};
use crate::{Error, Result};

use crate::numerics::{gregory, gregory_with_last_terms, romberg};

mod delay;
mod grid_rule;
mod panels;
mod tail;

use delay::*;
use grid_rule::*;
use panels::*;
use tail::*;

/// The integral, its theoretical value and how the "dirt" is distributed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BodeIntegral {
    /// ∫₀^∞ ln|S(jω)| dω computed numerically, rad/s (natural-log units).
    pub numeric: f64,
    /// The theoretical value (see `formula`).
    pub theory: f64,
    /// |numeric − theory| / |theory|; when theory = 0, relative to the larger
    /// of |positive_area| and |negative_area|.
    pub relative_error: f64,
    /// ∫ max(ln|S|, 0) dω: sensitivity amplification.
    pub positive_area: f64,
    /// ∫ min(ln|S|, 0) dω: sensitivity reduction (≤ 0).
    pub negative_area: f64,
    /// Which theorem applies, in words.
    pub formula: String,
    /// False when the identity does not hold (closed loop unstable).
    pub applies: bool,
    /// Upper limit Ω of the numerical part, rad/s (the tail beyond is closed form).
    pub tail_start: f64,
    /// Gauss–Kronrod error bound of the numerical part (absolute).
    pub error_estimate: f64,
    /// Integrand evaluations used.
    pub evaluations: usize,
    /// What the computation approximated (a huge delay's oscillation),
    /// for the report's warnings; not part of the serialised result.
    #[serde(skip)]
    pub notes: Vec<String>,
}

/// Powers of L kept in the tail expansion of ln(1 + L); with |L(jΩ)| ≤ 0.1
/// the remainder is below 10⁻¹¹·Ω.
const POWERS: usize = 10;
/// Expansion terms kept beyond the leading ones (they decay like 4^{−k}).
const EXTRA_TERMS: usize = 32;
/// |L(jΩ)| at the start of the closed-form tail.
const TAIL_LOOP_GAIN: f64 = 0.1;
/// Evaluation budget of the whole numerical part (a safeguard against a
/// near-singular integrand; a normal loop needs a few thousand, a delay of
/// 1e300 s about 183 000). Spent, the integral is refused, not truncated.
const MAX_EVALS: usize = 400_000;
/// Delay half-periods π/τ below Ω integrated numerically (Gauss–Kronrod
/// pieces of at most one each); beyond ω_first + this·π/τ the integrand is
/// replaced by its period mean (see [`averaged_part`]).
const MAX_DELAY_PIECES: f64 = 4096.0;
/// Above this delay phase ω·τ (rad), e^{−jωτ} is not known in double
/// precision: oscillating terms are bounded rather than summed.
const MAX_KNOWN_DELAY_PHASE: f64 = 1e12;
/// Pieces of at most a delay half-period [`integrate_gk`] may cut (a safety
/// net: the callers keep far below it).
const MAX_GK_PIECES: f64 = 65_536.0;

/// ∫₀^∞ ln|S(jω)| dω for a strictly proper loop. `sum_re_pu` is Σ Re p_u,
/// `split_at` frequencies (rad/s, e.g. peaks) where the integrand should be
/// split, `closed_loop_stable` decides whether the identity applies.
pub fn bode_integral(
    l: &OpenLoop,
    g: &GridResponse,
    sum_re_pu: f64,
    closed_loop_stable: bool,
    split_at: &[f64],
) -> Result<BodeIntegral> {
    let r = l.relative_degree();
    if r < 1 {
        return Err(Error::precondition(
            "loop",
            "the Bode integral needs a strictly proper loop (relative degree ≥ 1); \
             with L(∞) ≠ 0, ln|S| does not decay and the integral diverges",
        ));
    }
    let r = r as usize;
    let tau = l.delay();
    let pi = std::f64::consts::PI;

    // Theory.
    let (theory, mut formula) = if r >= 2 {
        (
            pi * sum_re_pu,
            "pi*sum(Re p_u) (relative degree >= 2)".to_string(),
        )
    } else if tau > 0.0 {
        (
            pi * sum_re_pu,
            "pi*sum(Re p_u) (relative degree 1 with delay: lim s*L(s) = 0 in the right half plane)"
                .to_string(),
        )
    } else {
        let a1 = l.expansion_at_infinity(2)[1];
        (
            pi * sum_re_pu - 0.5 * pi * a1,
            format!("pi*sum(Re p_u) - (pi/2)*lim s*L(s) (relative degree 1, lim s*L(s) = {a1})"),
        )
    };
    if !closed_loop_stable {
        formula.push_str("; closed loop unstable: the identity does not apply");
    }

    // Tail start Ω: at least 4× the largest pole modulus (where the
    // expansion at infinity converges geometrically) with |L(jΩ)| ≤ 0.1.
    // On the grid's log-uniform prefix Ω is the first panel boundary that
    // qualifies (the tail is exact wherever it starts), so the whole finite
    // part lies on the grid.
    // The rules below need the grid's log-uniform lattice: the points the
    // automatic grid adds (resonance ladders) are left out of it; they are
    // split frequencies of the integrand (`split_at`) all the same.
    let prefix = uniform_prefix(&g.w);
    let lattice = log_lattice(g, prefix, tau);
    let lat: &GridResponse = lattice.as_ref().unwrap_or(g);
    let r_max = l.poles().iter().map(|p| p.norm()).fold(0.0f64, f64::max);
    let omega_min = (4.0 * r_max).max(g.w[0] * 10.0).max(1e-9);
    let uniform = if lattice.is_some() {
        uniform_prefix(&lat.w)
    } else {
        prefix
    };
    let on_grid = (PANEL..=uniform)
        .step_by(PANEL)
        .find(|&m| lat.w[m] >= omega_min && modulus(lat.l[m]) <= TAIL_LOOP_GAIN);
    let (omega, mut grid_end) = match on_grid {
        Some(m) => (lat.w[m], m),
        None => {
            let mut omega = omega_min;
            for _ in 0..200 {
                if l.response(omega).norm() <= TAIL_LOOP_GAIN {
                    break;
                }
                omega *= 1.5;
            }
            // Whole panels of the uniform prefix below Ω.
            let end = (0..=uniform)
                .step_by(PANEL)
                .take_while(|&m| lat.w[m] <= omega)
                .last()
                .unwrap_or(0);
            (omega, end)
        }
    };
    // A delay that turns more than MAX_DELAY_PIECES half-periods below Ω:
    // numerically up to ω_s only, the rest from its period mean.
    let w_start = g.w[0].min(omega);
    let averaged_from = (tau > 0.0 && tau * (omega - w_start) > MAX_DELAY_PIECES * pi)
        .then(|| w_start + MAX_DELAY_PIECES * pi / tau);
    let num_end = averaged_from.unwrap_or(omega);
    if averaged_from.is_some() {
        grid_end = (0..=uniform)
            .step_by(PANEL)
            .take_while(|&m| lat.w[m] <= num_end)
            .last()
            .unwrap_or(0);
    }

    let h = |w: f64| ln_sensitivity(l, w);
    // ln|S| on the grid up to Ω (each value once: the rule, the sign scan
    // and the scale below all use it).
    let n_scan = g.w.partition_point(|&w| w <= num_end);
    let mut h_grid = vec![0.0; n_scan];
    ln_sensitivity_into(&g.l[..n_scan], &mut h_grid);

    // Tolerances are relative to the size of the integrand: the larger of
    // |theory| and a trapezoidal estimate of ∫|ln|S|| dω on the grid below Ω
    // (so a loop with a tiny gain, whose areas are tiny, is integrated as
    // accurately as any other).
    let area_estimate: f64 = (1..n_scan)
        .map(|k| 0.5 * (h_grid[k - 1].abs() + h_grid[k].abs()) * (g.w[k] - g.w[k - 1]))
        .sum();
    let averaged = averaged_from.map(|ws| averaged_part(l, g, ws, omega, tau));
    let scale = theory
        .abs()
        .max(area_estimate)
        .max(averaged.as_ref().map_or(0.0, |a| a.size))
        .max(f64::MIN_POSITIVE);
    let max_width = if tau > 0.0 { pi / tau } else { f64::INFINITY };

    let mut acc = Areas::default();
    // [0, ω_first] with ω = ω_first·e^{−u}: the (integrable) logarithmic
    // singularity of an integrator loop becomes an exponentially small tail.
    let w_first = g.w[0].min(num_end);
    // Each panel is first tried as one G7–K15 with its 15 frequencies
    // evaluated together; a panel that fails the tolerance test (the same
    // test as the adaptive routine's first step) goes to the adaptive routine.
    // The panels are fixed, so are e^{−u} at their nodes: computed once.
    static LOW_EXP: std::sync::OnceLock<[[f64; 15]; LOW_PANELS.len() - 1]> =
        std::sync::OnceLock::new();
    let low_exp = LOW_EXP.get_or_init(|| {
        let mut t = [[0.0; 15]; LOW_PANELS.len() - 1];
        for (row, pair) in t.iter_mut().zip(LOW_PANELS.windows(2)) {
            for (e, u) in row.iter_mut().zip(kronrod15_nodes(pair[0], pair[1])) {
                *e = (-u).exp();
            }
        }
        t
    });
    for (pair, exp_u) in LOW_PANELS.windows(2).zip(low_exp) {
        let mut low = |_u: &[f64; 15], out: &mut [f64; 15]| {
            let mut w = [0.0; 15];
            for (wi, &e) in w.iter_mut().zip(exp_u) {
                *wi = w_first * e;
            }
            let mut v = [Complex64::new(0.0, 0.0); 15];
            l.response_into(&w, &mut v);
            ln_sensitivity_into(&v, out);
            for (o, &wi) in out.iter_mut().zip(&w) {
                *o = low_integrand(*o, wi);
            }
        };
        let (value, err) = kronrod15_batch(&mut low, pair[0], pair[1]);
        let abs_tol = 1e-12 * scale;
        if value.is_finite() && err.abs() <= abs_tol.max(1e-10 * value.abs()) {
            acc.add(QuadratureResult {
                value,
                error: err.abs(),
                evaluations: 15,
            });
            continue;
        }
        let f = |u: f64| {
            let w = w_first * (-u).exp();
            low_integrand(h(w), w)
        };
        acc.evaluations += 15;
        let budget = acc.budget();
        acc.add(gauss_kronrod_bounded(
            f, pair[0], pair[1], abs_tol, 1e-10, 30, budget,
        ));
    }
    // The grid part, panel by panel.
    let mut splits: Vec<f64> = split_at
        .iter()
        .copied()
        .filter(|&w| w.is_finite() && w > w_first && w < num_end)
        .collect();
    splits.sort_by(f64::total_cmp);
    let mut grid_done = false;
    let (step, f_grid) = if grid_end > 0 {
        let step = (lat.w[1] / lat.w[0]).ln();
        let f_grid: Vec<f64> = if lattice.is_some() {
            (0..=grid_end)
                .map(|k| ln_sensitivity_of(lat.l[k]) * lat.w[k])
                .collect()
        } else {
            (0..=grid_end).map(|k| h_grid[k] * g.w[k]).collect()
        };
        (step, f_grid)
    } else {
        (0.0, Vec::new())
    };
    if grid_end >= GREGORY_MIN_INTERVALS {
        let ln_s = |w: f64| h(w) * w;
        if let Some(part) = grid_by_gregory(&f_grid, step, lat.w[0], &splits, ln_s, scale) {
            acc.evaluations += part.evaluations;
            acc.error += part.error;
            acc.positive += part.positive;
            acc.negative += part.value - part.positive;
            grid_done = true;
        }
    }
    if grid_end > 0 && !grid_done {
        // Buffers reused across panels (the loop is allocation-free once
        // they have grown to the finest level used).
        let mut inside: Vec<f64> = Vec::new();
        let (mut w_nodes, mut l_nodes, mut f) = (Vec::new(), Vec::new(), Vec::new());
        let (mut w2, mut l2, mut f2) = (Vec::new(), Vec::new(), Vec::new());
        let (mut mids, mut l_mids) = (Vec::new(), Vec::new());
        for p0 in (0..grid_end).step_by(PANEL) {
            if interrupt::requested() {
                break;
            }
            let (wa, wb) = (lat.w[p0], lat.w[p0 + PANEL]);
            inside.clear();
            inside.extend(splits.iter().copied().filter(|&w| w > wa && w < wb));
            w_nodes.clear();
            w_nodes.extend_from_slice(&lat.w[p0..=p0 + PANEL]);
            l_nodes.clear();
            l_nodes.extend_from_slice(&lat.l[p0..=p0 + PANEL]);
            f.clear();
            f.extend_from_slice(&f_grid[p0..=p0 + PANEL]);
            let mut h_step = step;
            let mut done = false;
            for level in 0..=MAX_LEVEL {
                let accepted = romberg(&f, h_step).filter(|q| {
                    q.error <= PANEL_TOL * scale
                        && inside.iter().all(|&ws| {
                            // A feature the peak search found (e.g. a narrow
                            // resonance) must be visible to the panel's
                            // nodes: their interpolant must match the
                            // integrand there.
                            let x = (ws / wa).ln() / h_step;
                            let block = ((x / PANEL as f64) as usize).min(f.len() / PANEL - 1);
                            let fb = &f[block * PANEL..=(block + 1) * PANEL];
                            let xb = x - (block * PANEL) as f64;
                            let miss = (interpolate(fb, xb) - h(ws) * ws).abs()
                                * (f.len() - 1) as f64
                                * h_step;
                            acc.evaluations += 1;
                            miss <= PANEL_TOL * scale
                        })
                });
                if let Some(q) = accepted {
                    acc.add_panel(&f, h_step, q);
                    done = true;
                    break;
                }
                if level == MAX_LEVEL {
                    break;
                }
                // Halve the spacing: L at the geometric midpoints (uniform
                // in t), evaluated together.
                mids.clear();
                mids.extend(w_nodes.windows(2).map(|p| (p[0] * p[1]).sqrt()));
                l_mids.clear();
                l_mids.resize(mids.len(), Complex64::new(0.0, 0.0));
                l.response_into(&mids, &mut l_mids);
                acc.evaluations += mids.len();
                let n = w_nodes.len();
                w2.clear();
                l2.clear();
                f2.clear();
                for k in 0..n {
                    w2.push(w_nodes[k]);
                    l2.push(l_nodes[k]);
                    f2.push(f[k]);
                    if k + 1 < n {
                        w2.push(mids[k]);
                        l2.push(l_mids[k]);
                        f2.push(ln_sensitivity_of(l_mids[k]) * mids[k]);
                    }
                }
                std::mem::swap(&mut w_nodes, &mut w2);
                std::mem::swap(&mut l_nodes, &mut l2);
                std::mem::swap(&mut f, &mut f2);
                h_step *= 0.5;
            }
            if !done {
                let h_nodes: Vec<f64> = l_nodes.iter().map(|&v| ln_sensitivity_of(v)).collect();
                integrate_gk(&h, &w_nodes, &h_nodes, &inside, max_width, scale, &mut acc);
            }
        }
    }
    // Above the grid's log-uniform part (or the whole range for a grid that
    // has none): adaptive Gauss–Kronrod, the nodes of the scan being the grid
    // points in range extended by 20 per decade up to Ω.
    let w_rest = lat.w[grid_end].min(num_end);
    if w_rest < num_end {
        let k0 = g.w.partition_point(|&w| w < w_rest).min(n_scan);
        let mut w_scan: Vec<f64> = g.w[k0..n_scan].to_vec();
        let mut h_scan: Vec<f64> = h_grid[k0..n_scan].to_vec();
        if w_scan.first() != Some(&w_rest) {
            w_scan.insert(0, w_rest);
            h_scan.insert(0, h(w_rest));
        }
        let mut w_ext = w_scan.last().copied().unwrap_or(w_rest);
        // 20 points per decade from a positive start: at most 20 per decade
        // of the f64 range (the cap only guards a start at 0).
        for _ in 0..MAX_SCAN_EXTENSION {
            if w_ext.partial_cmp(&num_end) != Some(std::cmp::Ordering::Less) {
                break;
            }
            w_ext = (w_ext.max(f64::MIN_POSITIVE) * 10f64.powf(0.05)).min(num_end);
            w_scan.push(w_ext);
            h_scan.push(h(w_ext));
        }
        let rest_splits: Vec<f64> = splits
            .iter()
            .copied()
            .filter(|&w| w > w_rest && w < num_end)
            .collect();
        integrate_gk(
            &h,
            &w_scan,
            &h_scan,
            &rest_splits,
            max_width,
            scale,
            &mut acc,
        );
    }
    let Areas {
        mut positive,
        mut negative,
        evaluations,
        error: error_estimate,
    } = acc;
    let (tail, tail_remainder) = tail_integral(l, omega, r, tau, scale);
    let mut error_estimate = error_estimate + tail_remainder;
    let mut notes = Vec::new();
    if let (Some(a), Some(ws)) = (&averaged, averaged_from) {
        positive += a.positive;
        negative += a.value - a.positive;
        error_estimate += a.error;
        notes.push(format!(
            "Bode integral: the delay turns about {:.3e} times between {ws:.6e} rad/s and the \
             tail start {omega:.6e} rad/s; there ln|S| is integrated as its mean over a delay \
             period plus the closed-form antiderivative of its oscillation at both ends \
             (error O(1/τ²), estimate {:.1e}), and the positive and negative areas from their \
             period means (error O(1/τ))",
            tau * (omega - ws) / (2.0 * pi),
            a.error
        ));
    }
    let evaluations = evaluations + averaged.as_ref().map_or(0, |a| a.evaluations);
    if tail >= 0.0 {
        positive += tail;
    } else {
        negative += tail;
    }
    let numeric = positive + negative;
    if !numeric.is_finite() {
        return Err(Error::numerical(
            "Bode integral",
            "the integrand is not finite on the imaginary axis (a closed-loop pole on the axis?)",
        ));
    }
    if evaluations >= MAX_EVALS {
        return Err(Error::numerical(
            "Bode integral",
            format!(
                "not computed within {MAX_EVALS} evaluations of L (ln|S| varies on too many \
                 scales between {:.3e} and {omega:.3e} rad/s)",
                g.w[0]
            ),
        ));
    }
    if !error_estimate.is_finite() {
        return Err(Error::numerical(
            "Bode integral",
            format!(
                "its error cannot be bounded in f64 (the tail from {omega:.3e} rad/s or the \
                 delay-averaged part overflows the estimate)"
            ),
        ));
    }
    // Relative to the theory; for a theory of 0 (open-loop stable), relative
    // to the area moved around (the larger of the two areas), else to 1.
    let area = positive.max(-negative);
    let denom = if theory.abs() > 1e-12 * area {
        theory.abs()
    } else if area > 0.0 {
        area
    } else {
        1.0
    };
    Ok(BodeIntegral {
        numeric,
        theory,
        relative_error: (numeric - theory).abs() / denom,
        positive_area: positive,
        negative_area: negative,
        formula,
        applies: closed_loop_stable,
        tail_start: omega,
        error_estimate,
        evaluations,
        notes,
    })
}

/// Most points of the scan that extends the grid to the end of the numeric
/// part (20 per decade over the whole f64 range).
const MAX_SCAN_EXTENSION: usize = 20 * 640;

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫ max(f, 0) over runs of one sign and panels where f changes sign.
    #[test]
    fn positive_area_of_a_sine() {
        // f = sin t on [0, 3π] (positive on [0, π] and [2π, 3π]): area 4.
        let n = 8 * 30;
        let step = 3.0 * std::f64::consts::PI / n as f64;
        let f: Vec<f64> = (0..=n).map(|k| (step * k as f64).sin()).collect();
        let got = positive_area(&f, step);
        assert!((got - 4.0).abs() <= 1e-9, "{got}");
        // All negative: nothing; all positive: the whole integral.
        let neg: Vec<f64> = f.iter().map(|v| -v.abs() - 1.0).collect();
        assert_eq!(positive_area(&neg, step), 0.0);
        let pos: Vec<f64> = f.iter().map(|v| v + 2.0).collect();
        let whole = gregory(&pos, 1, step);
        assert!((positive_area(&pos, step) - whole).abs() <= 1e-14 * whole);
    }
}

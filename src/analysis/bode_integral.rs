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

/// The part [ω_s, Ω] of a loop whose delay turns too often there to be
/// integrated numerically.
struct Averaged {
    value: f64,
    positive: f64,
    error: f64,
    evaluations: usize,
    /// ∫|mean of ln|S|| + positive area: the size of this part, for the
    /// tolerances of the others.
    size: f64,
}

/// ∫_{ω_s}^{Ω} ln|S(jω)| dω for L = R·e^{−jωτ} with τ large against the
/// scales of R: with z = R(jω) and θ = ωτ, ln|S| = −ln|1 + z e^{−jθ}| is the
/// period mean −ln max(1, |z|) (Jensen's formula) plus an oscillation of
/// zero mean whose antiderivative, z frozen, is
/// O = −Im Li₂(−z e^{−jθ})/τ for |z| ≤ 1 and Im Li₂(−e^{jθ}/z)/τ for |z| > 1
/// (term by term from the series of ln(1 + x)); it is continuous where
/// |z| = 1. So the integral is ∫ mean dω + O(Ω) − O(ω_s) up to terms of
/// order |R'/R|/τ², estimated from Σ 1/|jω − p| over the poles and zeros
/// at both ends and the gain crossovers. Where ω·τ > [`MAX_KNOWN_DELAY_PHASE`]
/// O is bounded (|O| ≤ Li₂(min(|z|, 1/|z|))/τ) instead.
///
/// The positive area is ∫ of the period mean of max(ln|S|, 0)
/// ([`mean_positive_part`]), exact to O(1/τ). The means are integrated by
/// adaptive Gauss–Kronrod on pieces of a factor of 2 in ω, split where
/// |L| = 1 and |L| = 2 (their kinks), to 1e-10 relative.
fn averaged_part(l: &OpenLoop, g: &GridResponse, ws: f64, omega: f64, tau: f64) -> Averaged {
    let mag = |w: f64| l.response(w).norm();
    // Breaks: factors of 2, the grid points' brackets of |L| = 1 and 2.
    let mut breaks = Vec::new();
    let mut w = ws;
    // Factors of 2 over at most the whole f64 range (ws > 0).
    for _ in 0..2 * f64::MAX_EXP as usize {
        if w.partial_cmp(&omega) != Some(std::cmp::Ordering::Less) {
            break;
        }
        breaks.push(w);
        w = (2.0 * w).max(f64::MIN_POSITIVE);
    }
    let k0 = g.w.partition_point(|&w| w <= ws);
    let k1 = g.w.partition_point(|&w| w < omega);
    let mut scan: Vec<(f64, f64)> = vec![(ws, mag(ws))];
    scan.extend((k0..k1).map(|k| (g.w[k], modulus(g.l[k]))));
    scan.push((omega, mag(omega)));
    let mut evaluations = 2;
    let mut kinks = Vec::new();
    for pair in scan.windows(2) {
        let ((wa, ma), (wb, mb)) = (pair[0], pair[1]);
        for level in [1.0, 2.0] {
            if (ma < level) != (mb < level) && ma.is_finite() && mb.is_finite() {
                let root = brent_root(
                    |x: f64| {
                        evaluations += 1;
                        (mag(x.exp()) / level).ln()
                    },
                    wa.ln(),
                    wb.ln(),
                    1e-13,
                );
                if let Some(x) = root {
                    kinks.push((x.exp(), level));
                }
            }
        }
    }
    breaks.extend(kinks.iter().map(|k| k.0));
    breaks.push(omega);
    breaks.sort_by(f64::total_cmp);
    breaks.dedup_by(|x, y| (*x - *y).abs() <= 1e-14 * y.abs());
    let mean = |w: f64| -mag(w).ln().max(0.0);
    let (mut value, mut positive, mut error) = (0.0, 0.0, 0.0);
    for pair in breaks.windows(2) {
        if interrupt::requested() {
            break;
        }
        let (a, b) = (pair[0], pair[1]);
        let abs_tol = 1e-13 * (b - a);
        let budget = MAX_EVALS.saturating_sub(evaluations) / 2;
        let m = gauss_kronrod_bounded(mean, a, b, abs_tol, 1e-10, 30, budget);
        let p = gauss_kronrod_bounded(
            |w| mean_positive_part(mag(w)),
            a,
            b,
            abs_tol,
            1e-10,
            30,
            budget,
        );
        value += m.value;
        positive += p.value;
        error += m.error + p.error;
        evaluations += m.evaluations + p.evaluations;
    }
    let size = value.abs() + positive;
    // The oscillation's antiderivative at both ends, and the estimate of
    // the next order (|R'/R|/τ² at the ends and the gain crossovers).
    let ends = [(ws, -1.0), (omega, 1.0)];
    let mut corrections = 0.0;
    for (w, sign) in ends {
        let v = l.response(w);
        let o = oscillation_antiderivative(v, tau);
        if w * tau <= MAX_KNOWN_DELAY_PHASE && o.is_finite() {
            corrections += sign * o;
        } else {
            // |O| ≤ Li₂(min(|z|, 1/|z|))/τ ≤ (π²/6)/τ.
            let r = v.norm();
            let bound = li2_real(r.min(1.0 / r));
            error += if bound.is_finite() {
                bound
            } else {
                li2_real(1.0)
            } / tau;
        }
    }
    value += corrections;
    let slope = |w: f64| -> f64 {
        l.poles()
            .iter()
            .chain(l.zeros())
            .map(|p| 1.0 / (Complex64::new(0.0, w) - p).norm())
            .filter(|x| x.is_finite())
            .sum()
    };
    let second_order: f64 = [ws, omega]
        .into_iter()
        .chain(kinks.iter().filter(|k| k.1 == 1.0).map(|k| k.0))
        .map(|w| 4.0 * slope(w) / (tau * tau))
        .sum();
    Averaged {
        value,
        positive,
        error: error + second_order,
        evaluations,
        size,
    }
}

/// The antiderivative of ln|S| − mean over a delay period at L(jω) = v (z
/// frozen), see [`averaged_part`].
fn oscillation_antiderivative(v: Complex64, tau: f64) -> f64 {
    let r = v.norm();
    if r <= 1.0 {
        -im_li2(-v) / tau
    } else {
        // 1/v as conj(v)/|v|/|v|: |v|² may overflow.
        im_li2(-(v.conj() / r) / r) / tau
    }
}

/// Im Li₂(x) for |x| ≤ 1 from Li₂(x) = −∫₀¹ ln(1 − x·t)/t dt: the integrand's
/// imaginary part −arg(1 − x·t)/t is smooth (Re(1 − x·t) ≥ 0) and bounded by
/// |Im x|·π/2 … integrated by adaptive Gauss–Kronrod to 1e-13.
fn im_li2(x: Complex64) -> f64 {
    let f = |t: f64| {
        let arg = (Complex64::new(1.0, 0.0) - x * t).arg();
        -arg / t
    };
    gauss_kronrod_adaptive(f, 0.0, 1.0, 1e-13, 1e-12, 40).value
}

/// Li₂(r) = Σ r^k/k² for real 0 ≤ r ≤ 1 (a bound on |Li₂| over the circle
/// |x| = r); at most 2000 terms, the remainder then below r^2000/2000².
fn li2_real(r: f64) -> f64 {
    let r = r.clamp(0.0, 1.0);
    let mut sum = 0.0;
    let mut p = 1.0;
    for k in 1..=2000 {
        p *= r;
        let term = p / (k * k) as f64;
        sum += term;
        if term < 1e-17 * sum {
            break;
        }
    }
    sum
}

/// (1/2π)∫ max(−ln|1 + r·e^{jφ}|, 0) dφ over a period: the mean of the
/// positive part of ln|S| over a delay period at |L| = r. Zero for r ≥ 2;
/// else −ln|1 + r·e^{jφ}| > 0 where cos φ < −r/2, and with ψ = π − φ,
/// |1 + r·e^{jφ}|² = (1 − r)² + 4r·sin²(ψ/2) (no cancellation near r = 1,
/// where the integrand has an integrable log singularity at ψ = 0).
/// Adaptive Gauss–Kronrod to 1e-12 absolute.
fn mean_positive_part(r: f64) -> f64 {
    if !(r > 0.0 && r < 2.0) {
        return 0.0;
    }
    let psi1 = std::f64::consts::PI - (-0.5 * r).acos();
    let f = |psi: f64| {
        let s = (0.5 * psi).sin();
        -0.5 * ((1.0 - r) * (1.0 - r) + 4.0 * r * s * s).ln()
    };
    gauss_kronrod_adaptive(f, 0.0, psi1, 1e-12, 1e-10, 40).value / std::f64::consts::PI
}

/// The grid's log-uniform lattice when the grid holds extra points inside
/// it (the automatic grid's resonance ladders): the points on w₀·ρᵏ
/// (ρ = w₁/w₀, to 1e-12 relative) from the start up to the first lattice
/// interval across which a delay's phase moves more than π/4 (where the
/// automatic grid adds the delay's points: from there on the rules cannot
/// use the lattice anyway). `prefix` is [`uniform_prefix`] of the grid.
/// `None` when the grid has no such extra points.
fn log_lattice(g: &GridResponse, prefix: usize, tau: f64) -> Option<GridResponse> {
    let w = &g.w;
    let n = w.len();
    if n < 3 || prefix + 1 >= n {
        return None;
    }
    let ratio = w[1] / w[0];
    let max_step = if tau > 0.0 {
        std::f64::consts::FRAC_PI_4 / tau * (1.0 + 1e-9)
    } else {
        f64::INFINITY
    };
    let mut lw = w[..=prefix].to_vec();
    let mut ll = g.l[..=prefix].to_vec();
    let mut next = w[prefix] * ratio;
    if next - w[prefix] > max_step {
        return None;
    }
    for (&wk, &lk) in w[prefix + 1..].iter().zip(&g.l[prefix + 1..]) {
        if (wk - next).abs() <= 1e-12 * next {
            lw.push(wk);
            ll.push(lk);
            next = wk * ratio;
            if next - wk > max_step {
                break;
            }
        } else if wk > next {
            break;
        }
    }
    (lw.len() > prefix + 1).then_some(GridResponse { w: lw, l: ll })
}

/// The grid part by one rule: Gregory's corrected trapezoidal rule on all of
/// the grid's log-uniform nodes up to Ω.
struct GridPart {
    value: f64,
    /// ∫ max(f, 0) over the same range.
    positive: f64,
    error: f64,
    evaluations: usize,
}

/// Gregory's end-correction coefficients γ₁ … γ₈: the trapezoidal rule
/// minus h·Σₖ γₖ (∇ᵏfₙ + (−1)ᵏ Δᵏf₀) is exact for polynomials of degree ≤ 8
/// on any number n ≥ 8 of intervals.
const GREGORY: [f64; 8] = [
    1.0 / 12.0,
    1.0 / 24.0,
    19.0 / 720.0,
    3.0 / 160.0,
    863.0 / 60480.0,
    275.0 / 24192.0,
    33953.0 / 3628800.0,
    8183.0 / 1036800.0,
];

/// Fewest grid intervals for the Gregory rule: its half-density companion
/// (the error estimate) needs 16 intervals for the order-8 corrections at
/// both ends not to overlap.
const GREGORY_MIN_INTERVALS: usize = 32;

/// The Gregory rule is accepted when |G_h − G_2h| is below this × scale.
const GREGORY_TOL: f64 = 1e-7;

/// Gregory's rule on `f[0], f[stride], f[2·stride], …` (the length minus one
/// a multiple of `stride`, at least 8 intervals), nodes `step·stride` apart.
///
/// Why it suits ln|S| on a log grid: in t = ln ω the integrand is analytic in
/// a strip around the real axis (half-width about the damping angle of the
/// nearest pole of S), where the plain trapezoidal rule converges like
/// exp(−2π·width/h) — far faster than any fixed-order rule — and all of its
/// error sits at the two ends, which the corrections remove to O(h¹⁰).
fn gregory(f: &[f64], stride: usize, step: f64) -> f64 {
    gregory_with_last_terms(f, stride, step).0
}

/// [`gregory`] and the size of its last two end-correction terms (both
/// ends, in the integral's units): where the integrand is resolved at the
/// ends they shrink geometrically and bound the first term left out; where
/// it is not (a delay's oscillation near Ω at half a radian per step), they
/// stay large and say so.
fn gregory_with_last_terms(f: &[f64], stride: usize, step: f64) -> (f64, f64) {
    let n = (f.len() - 1) / stride;
    debug_assert!(n >= GREGORY.len() && (f.len() - 1).is_multiple_of(stride));
    let at = |i: usize| f[i * stride];
    let mut sum = 0.5 * (at(0) + at(n));
    for i in 1..n {
        sum += at(i);
    }
    // Forward differences at the start (Δᵏf₀) and, on the reversed values at
    // the end, (−1)ᵏ∇ᵏfₙ: one difference table each.
    const Q: usize = GREGORY.len();
    let mut a = [0.0; Q + 1];
    let mut b = [0.0; Q + 1];
    for i in 0..=Q {
        a[i] = at(i);
        b[i] = at(n - i);
    }
    let mut correction = 0.0;
    let mut last_terms = 0.0;
    for (k, gamma) in GREGORY.iter().enumerate().map(|(i, g)| (i + 1, g)) {
        for j in 0..=Q - k {
            a[j] = a[j + 1] - a[j];
            b[j] = b[j + 1] - b[j];
        }
        let sign = if k % 2 == 1 { -1.0 } else { 1.0 };
        let term = gamma * sign * (a[0] + b[0]);
        correction += term;
        if k + 1 >= Q {
            last_terms += gamma * (a[0].abs() + b[0].abs());
        }
    }
    let h = step * stride as f64;
    ((sum - correction) * h, last_terms * h)
}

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
fn grid_by_gregory<F: Fn(f64) -> f64>(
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

/// ∫ max(f, 0) for node values `f` spaced `step` (length minus one a
/// multiple of [`PANEL`]): runs of panels with no negative node by Gregory's
/// rule (Romberg's R(3,3) for a run of one panel), panels with both signs by
/// [`positive_part`] of their interpolating polynomial.
fn positive_area(f: &[f64], step: f64) -> f64 {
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

/// ω·ln|S(jω)| on [0, ω_first]; where L overflows (an integrator loop far
/// below 1e-280 rad/s) its limit 0: |ω·ln|S|| ≤ ω·(m·|ln ω| + |ln c|) is
/// below 1e-270 there.
#[inline]
fn low_integrand(h: f64, w: f64) -> f64 {
    if h.is_finite() || w > 1e-280 {
        h * w
    } else {
        0.0
    }
}

/// Panels of [0, ω_first] in u = ln(ω_first/ω): the integrand decays like
/// e^{−u}, so wider panels further down (beyond u = 40 it is below 1e-17 of
/// its size at ω_first).
const LOW_PANELS: [f64; 6] = [0.0, 3.0, 8.0, 14.0, 24.0, 40.0];

/// Intervals per grid panel: 8, for Romberg's table up to R(3,3).
const PANEL: usize = 8;
/// A grid panel is accepted when its error estimate is below this × scale.
const PANEL_TOL: f64 = 1e-9;
/// Halvings of a grid panel's spacing before it is handed to Gauss–Kronrod.
const MAX_LEVEL: usize = 2;

/// Running totals of the numerical part.
#[derive(Default)]
struct Areas {
    positive: f64,
    negative: f64,
    error: f64,
    evaluations: usize,
}

impl Areas {
    /// Evaluations left of [`MAX_EVALS`] for the whole integral (a cap per
    /// call would let 65 536 pieces take 65 536 caps).
    fn budget(&self) -> usize {
        MAX_EVALS.saturating_sub(self.evaluations)
    }

    fn add(&mut self, q: QuadratureResult) {
        self.evaluations += q.evaluations;
        self.error += q.error;
        if q.value >= 0.0 {
            self.positive += q.value;
        } else {
            self.negative += q.value;
        }
    }

    /// An accepted grid panel (values `f` at nodes `step` apart in t = ln ω,
    /// integral `q`): a panel of one sign goes to its area whole; across a
    /// sign change the positive part is that of the interpolating
    /// polynomials of its blocks of 9 nodes (whose error is of the order of
    /// the rule's), the negative part the rest, so that the two areas still
    /// add up to the value.
    fn add_panel(&mut self, f: &[f64], step: f64, q: QuadratureResult) {
        self.error += q.error;
        if f.iter().all(|&v| v >= 0.0) {
            self.positive += q.value;
        } else if f.iter().all(|&v| v <= 0.0) {
            self.negative += q.value;
        } else {
            let p: f64 = (0..f.len() / PANEL)
                .map(|b| positive_part(&f[b * PANEL..=(b + 1) * PANEL]) * step)
                .sum();
            self.positive += p;
            self.negative += q.value - p;
        }
    }
}

/// Number of intervals from the start of `w` over which the grid is
/// uniform in ln ω (ratio constant to 1e-12: the rule's weights then hold
/// to that accuracy); 0 if the first two intervals already differ.
fn uniform_prefix(w: &[f64]) -> usize {
    if w.len() < 3 {
        return w.len().saturating_sub(1);
    }
    let ratio = w[1] / w[0];
    let mut k = 1;
    while k + 1 < w.len() && (w[k + 1] - w[k] * ratio).abs() <= 1e-12 * w[k + 1] {
        k += 1;
    }
    k
}

/// Romberg's table on 2^k + 1 equispaced values (k ≥ 3, spacing `step`):
/// R(k, k) (exact for polynomials of degree 2k + 1), with |R(k,k) − R(k−1,k−1)|
/// as the error estimate: the difference from the same construction on the
/// subgrid of every other node, i.e. the error of a rule one order lower on
/// twice the spacing — conservative wherever the integrand is resolved, and
/// not fooled by an accidental agreement of two rules on the same nodes
/// (|R(k,k) − R(k,k−1)| is, on oscillating stretches). `None` for non-finite
/// values.
fn romberg(f: &[f64], step: f64) -> Option<QuadratureResult> {
    let n = f.len() - 1;
    debug_assert!(n.is_power_of_two() && n >= PANEL);
    let k = n.trailing_zeros() as usize;
    // Trapezoidal sums, coarsest first: spacing n·step, n·step/2, …, step.
    let ends = 0.5 * (f[0] + f[n]);
    let mut row = [0.0f64; 16];
    let mut prev = [0.0f64; 16];
    let mut interior = 0.0;
    let mut value_lower = 0.0;
    let mut value = 0.0;
    for i in 0..=k {
        let stride = n >> i;
        // New nodes at this level: odd multiples of the stride.
        if i > 0 {
            let mut j = stride;
            while j < n {
                interior += f[j];
                j += 2 * stride;
            }
        }
        row[0] = (ends + interior) * (stride as f64 * step);
        // R(i, m) = (4^m R(i, m−1) − R(i−1, m−1)) / (4^m − 1), written as
        // R(i, m−1) + (R(i, m−1) − R(i−1, m−1))/(4^m − 1) with the reciprocals
        // tabulated (a division per entry dominated the whole rule).
        const INV_4M1: [f64; 16] = {
            let mut t = [0.0; 16];
            let mut m = 1;
            let mut p = 4.0;
            while m < 16 {
                t[m] = 1.0 / (p - 1.0);
                p *= 4.0;
                m += 1;
            }
            t
        };
        for m in 1..=i {
            row[m] = row[m - 1] + (row[m - 1] - prev[m - 1]) * INV_4M1[m];
        }
        value_lower = value;
        value = row[i];
        prev[..=i].copy_from_slice(&row[..=i]);
    }
    let error = (value - value_lower).abs();
    (value.is_finite() && error.is_finite()).then_some(QuadratureResult {
        value,
        error,
        evaluations: 0,
    })
}

/// The interpolating polynomial of 9 values at nodes 0, 1, …, 8 in Newton
/// form (forward differences Δᵏf₀): p(x) = f₀ + x(Δf₀ + (x−1)/2·(Δ²f₀ + …)).
struct Newton9([f64; PANEL + 1]);

impl Newton9 {
    fn new(f: &[f64]) -> Self {
        let mut d = [0.0; PANEL + 1];
        d.copy_from_slice(&f[..=PANEL]);
        for k in 1..=PANEL {
            for j in (k..=PANEL).rev() {
                d[j] -= d[j - 1];
            }
        }
        Newton9(d)
    }

    #[inline]
    fn at(&self, x: f64) -> f64 {
        let mut p = self.0[PANEL];
        for k in (1..=PANEL).rev() {
            p = self.0[k - 1] + (x - (k - 1) as f64) * NEWTON_INV[k] * p;
        }
        p
    }

    /// p(x) and p'(x), by the same recurrence differentiated.
    #[inline]
    fn with_derivative(&self, x: f64) -> (f64, f64) {
        let (mut p, mut dp) = (self.0[PANEL], 0.0);
        for k in (1..=PANEL).rev() {
            let c = NEWTON_INV[k];
            dp = c * p + (x - (k - 1) as f64) * c * dp;
            p = self.0[k - 1] + (x - (k - 1) as f64) * c * p;
        }
        (p, dp)
    }

    /// The root of p in [a, b] (p(a) = fa and p(b) = fb of opposite signs,
    /// the node values): Newton's method from the chord's root, a bisection
    /// step whenever it would leave the shrinking bracket, until a step is
    /// below 1e-9.
    fn root_between(&self, a: f64, b: f64, fa: f64, fb: f64) -> f64 {
        let (mut lo, mut hi) = (a, b);
        let mut x = if fa != fb {
            a + fa / (fa - fb) * (b - a)
        } else {
            0.5 * (a + b)
        };
        for _ in 0..60 {
            let (v, d) = self.with_derivative(x);
            if v == 0.0 {
                return x;
            }
            if (v > 0.0) == (fa > 0.0) {
                lo = x;
            } else {
                hi = x;
            }
            let mut next = x - v / d;
            if !(next > lo.min(hi) && next < lo.max(hi)) {
                next = 0.5 * (lo + hi);
            }
            if (next - x).abs() <= 1e-9 {
                return next;
            }
            x = next;
        }
        x
    }
}

/// 1/k for the Newton form's recurrence.
const NEWTON_INV: [f64; PANEL + 1] = [
    0.0,
    1.0,
    1.0 / 2.0,
    1.0 / 3.0,
    1.0 / 4.0,
    1.0 / 5.0,
    1.0 / 6.0,
    1.0 / 7.0,
    1.0 / 8.0,
];

/// The polynomial through the 9 values `f` at nodes 0..8, at x ∈ [0, 8].
fn interpolate(f: &[f64], x: f64) -> f64 {
    Newton9::new(f).at(x)
}

/// ∫₀⁸ max(p, 0) dx for the interpolating polynomial p of 9 values: p's
/// roots are located between nodes of opposite sign (safeguarded Newton,
/// until a step moves the root by less than 1e-9 of a node spacing: p
/// vanishes at the root, so an error δ there changes the area only by
/// ~½|p'|δ²), and p is integrated exactly (5-point Gauss–Legendre,
/// degree 9) on the pieces between them where it is positive.
fn positive_part(f: &[f64]) -> f64 {
    const X: [f64; 5] = [
        -0.906_179_845_938_664,
        -0.538_469_310_105_683,
        0.0,
        0.538_469_310_105_683,
        0.906_179_845_938_664,
    ];
    const W: [f64; 5] = [
        0.236_926_885_056_189,
        0.478_628_670_499_366,
        0.568_888_888_888_889,
        0.478_628_670_499_366,
        0.236_926_885_056_189,
    ];
    let poly = Newton9::new(f);
    let p = |x: f64| poly.at(x);
    let gauss = |a: f64, b: f64| {
        let (c, r) = (0.5 * (a + b), 0.5 * (b - a));
        r * X
            .iter()
            .zip(&W)
            .map(|(&x, &w)| w * p(c + r * x))
            .sum::<f64>()
    };
    // The roots between nodes of opposite sign split [0, 8] into pieces,
    // each holding at least one node; a piece whose nodes are all ≤ 0 adds
    // nothing, the others their (non-negative) integral.
    let mut total = 0.0;
    let mut start = 0.0;
    let mut first_node = 0;
    let mut piece = |a: f64, b: f64, nodes: &[f64]| {
        if nodes.iter().any(|&v| v > 0.0) {
            total += gauss(a, b).max(0.0);
        }
    };
    for j in 0..PANEL {
        if (f[j] > 0.0 && f[j + 1] < 0.0) || (f[j] < 0.0 && f[j + 1] > 0.0) {
            let x = poly.root_between(j as f64, j as f64 + 1.0, f[j], f[j + 1]);
            piece(start, x, &f[first_node..=j]);
            start = x;
            first_node = j + 1;
        }
    }
    piece(start, PANEL as f64, &f[first_node..=PANEL]);
    total
}

/// ∫ ln|S| over [scan_w[0], scan_w[last]] by adaptive Gauss–Kronrod on
/// pieces of at most a factor of 2 in ω (and half a delay period), split at
/// the sign changes of ln|S| between the scan nodes (`scan_h` = ln|S| there;
/// polished by Brent's method in ln ω) and at `splits`. Each piece to
/// 1e-11·scale absolute or 1e-10 relative.
fn integrate_gk<H: Fn(f64) -> f64>(
    h: &H,
    scan_w: &[f64],
    scan_h: &[f64],
    splits: &[f64],
    max_width: f64,
    scale: f64,
    acc: &mut Areas,
) {
    let (a, b) = (scan_w[0], scan_w[scan_w.len() - 1]);
    let max_width = max_width.max((b - a) / MAX_GK_PIECES);
    let mut breaks: Vec<f64> = Vec::new();
    let mut w = a;
    // Doubling from a > 0 or steps of max_width: bounded by both counts
    // (a start at 0 steps by max_width first).
    for _ in 0..MAX_GK_PIECES as usize + 2 * f64::MAX_EXP as usize {
        if w.partial_cmp(&b) != Some(std::cmp::Ordering::Less) {
            break;
        }
        breaks.push(w);
        let next = (2.0 * w).min(w + max_width);
        w = if next > w {
            next
        } else {
            w + max_width.max(b - w)
        };
    }
    for k in 0..scan_w.len() - 1 {
        let (ha, hb) = (scan_h[k], scan_h[k + 1]);
        if ha.is_finite() && hb.is_finite() && ha.signum() != hb.signum() && ha != 0.0 && hb != 0.0
        {
            let mut evals = 0;
            let root = brent_root(
                |x| {
                    evals += 1;
                    h(x.exp())
                },
                scan_w[k].ln(),
                scan_w[k + 1].ln(),
                1e-13,
            );
            acc.evaluations += evals;
            if let Some(x) = root {
                breaks.push(x.exp());
            }
        }
    }
    breaks.extend(splits.iter().copied().filter(|&w| w > a && w < b));
    breaks.push(b);
    breaks.sort_by(f64::total_cmp);
    breaks.dedup_by(|x, y| (*x - *y).abs() <= 1e-14 * y.abs());
    for (i, pair) in breaks.windows(2).enumerate() {
        if i % 64 == 63 && interrupt::requested() {
            break;
        }
        let budget = acc.budget();
        acc.add(gauss_kronrod_bounded(
            h,
            pair[0],
            pair[1],
            1e-11 * scale,
            1e-10,
            50,
            budget,
        ));
    }
}

/// ∫_Ω^∞ ln|S(jω)| dω from the expansion of L at infinity (see module docs).
/// Returns the value and a bound on the truncation of the series in powers
/// of L (|L(jΩ)|^{m+1}·Ω/(m + 1) after m powers).
fn tail_integral(l: &OpenLoop, omega: f64, r: usize, tau: f64, scale: f64) -> (f64, f64) {
    // Powers of L needed: the remainder after m terms is below
    // |L(jΩ)|^{m+1}·Ω/(m + 1), so stop once that is negligible.
    let l_omega = l.response(omega).norm();
    let powers = (1..=POWERS)
        .find(|&m| l_omega.powi(m as i32 + 1) * omega / (m + 1) as f64 <= 1e-16 * scale)
        .unwrap_or(POWERS);
    let k_max = powers * r + EXTRA_TERMS;
    let a = scaled_expansion(l, omega, k_max);
    // j^{-k} for k mod 4.
    let jpow = |k: usize| match k % 4 {
        0 => num_complex::Complex64::new(1.0, 0.0),
        1 => num_complex::Complex64::new(0.0, -1.0),
        2 => num_complex::Complex64::new(-1.0, 0.0),
        _ => num_complex::Complex64::new(0.0, 1.0),
    };
    let mut a = a;
    prune(&mut a);
    let mut power = a.clone(); // coefficients of L^m, in u^{-k}
    let mut total = 0.0;
    // Beyond MAX_KNOWN_DELAY_PHASE the delay's terms are bounded:
    // |Ω·E_k(jσ)| ≤ 2Ω/σ.
    let phase_known = tau * omega <= MAX_KNOWN_DELAY_PHASE;
    let mut bound = 0.0;
    for m in 1..=powers {
        if m > 1 {
            power = convolve(&power, &a, k_max);
        }
        let last = power.iter().rposition(|&b| b != 0.0).unwrap_or(0);
        let sign = if m % 2 == 0 { 1.0 } else { -1.0 } / m as f64;
        let sigma = m as f64 * tau * omega; // e^{−jmωτ} = e^{−jσu}
        if sigma > 0.0 && !phase_known {
            let sum: f64 = power.iter().map(|b| b.abs()).sum();
            bound += 2.0 * sum / (m as f64 * sigma);
            continue;
        }
        let e = if sigma > 0.0 {
            expint_imag(last.max(1), sigma)
        } else {
            Vec::new()
        };
        for (k, &b) in power.iter().enumerate().take(last + 1) {
            if k == 0 || b == 0.0 {
                continue;
            }
            let ek = if sigma > 0.0 {
                e[k - 1]
            } else if k % 2 == 1 {
                // Real coefficient × j^{−k} is imaginary: no real part.
                continue;
            } else {
                num_complex::Complex64::new(1.0 / (k as f64 - 1.0), 0.0)
            };
            total += sign * (b * jpow(k) * ek).re;
        }
    }
    let remainder = l_omega.powi(powers as i32 + 1) * omega / (powers + 1) as f64;
    (total * omega, remainder + bound * omega)
}

/// Coefficients âₖ with L_rational(jω) = Σ âₖ (j u)^{−k}, u = ω/Ω, computed by
/// long division of the scaled polynomials (in logs, so no overflow).
fn scaled_expansion(l: &OpenLoop, omega: f64, k_max: usize) -> Vec<f64> {
    let n = l.num().coeffs();
    let d = l.den().coeffs();
    let ln_o = omega.ln();
    let scaled = |c: &[f64]| -> Vec<f64> {
        let c0 = c[0];
        c.iter()
            .enumerate()
            .map(|(i, &ci)| {
                if ci == 0.0 {
                    0.0
                } else {
                    let v = (ci.abs().ln() - c0.abs().ln() - i as f64 * ln_o).exp();
                    v * (ci / c0).signum()
                }
            })
            .collect()
    };
    let ns = scaled(n);
    let ds = scaled(d);
    let r = (d.len() - n.len()) as i64;
    let prefactor =
        (n[0] / d[0]).signum() * ((n[0].abs().ln() - d[0].abs().ln()) - r as f64 * ln_o).exp();
    let mut q: Vec<f64> = Vec::with_capacity(k_max + 1);
    for k in 0..=k_max {
        let mut acc = ns.get(k).copied().unwrap_or(0.0);
        for (i, qi) in q.iter().enumerate() {
            if let Some(dj) = ds.get(k - i) {
                acc -= qi * dj;
            }
        }
        q.push(acc);
    }
    let mut out = vec![0.0; k_max + 1];
    for (i, qi) in q.into_iter().enumerate() {
        if i + (r as usize) <= k_max {
            out[i + r as usize] = prefactor * qi;
        }
    }
    out
}

/// Truncated product of two series in u^{−k}; terms below 1e-16 of the
/// largest are dropped (see [`prune`]).
///
/// Only the range of `b` between its first and last non-zero term is
/// visited (the zero terms outside it contribute nothing), without a branch
/// per term so that the inner loop vectorises.
fn convolve(a: &[f64], b: &[f64], k_max: usize) -> Vec<f64> {
    let mut out = vec![0.0; k_max + 1];
    let (Some(j0), Some(j1)) = (
        b.iter().position(|&x| x != 0.0),
        b.iter().rposition(|&x| x != 0.0),
    ) else {
        return out;
    };
    for (i, &ai) in a.iter().enumerate() {
        if ai == 0.0 || i + j0 > k_max {
            continue;
        }
        let j_end = j1.min(k_max - i);
        if j_end < j0 {
            continue;
        }
        for (o, &bj) in out[i + j0..=i + j_end].iter_mut().zip(&b[j0..=j_end]) {
            *o += ai * bj;
        }
    }
    prune(&mut out);
    out
}

/// Zeroes the terms below 1e-16 of the largest: their contributions
/// (coefficient × a generalised exponential integral of modulus ≤ 1) are
/// below the rounding of the largest one's.
fn prune(v: &mut [f64]) {
    let big = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for x in v.iter_mut() {
        if x.abs() < 1e-16 * big {
            *x = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Gregory's rule with its order-8 corrections is exact for polynomials
    /// of degree ≤ 8 on any number of intervals from 8 up.
    #[test]
    fn gregory_is_exact_for_degree_eight() {
        for n in [8usize, 16, 33, 100] {
            for degree in 0..=8 {
                let (a, step) = (-0.7, 0.05);
                let f: Vec<f64> = (0..=n)
                    .map(|k| (a + step * k as f64).powi(degree))
                    .collect();
                let b = a + step * n as f64;
                let exact = (b.powi(degree + 1) - a.powi(degree + 1)) / (degree + 1) as f64;
                let got = gregory(&f, 1, step);
                assert!(
                    (got - exact).abs() <= 1e-13 * exact.abs().max(1.0),
                    "n {n}, degree {degree}: {got} vs {exact}"
                );
            }
        }
        // Every other node: the same rule on twice the spacing.
        let f: Vec<f64> = (0..=64).map(|k| (0.1 * k as f64).powi(5)).collect();
        let exact = 6.4f64.powi(6) / 6.0;
        assert!((gregory(&f, 2, 0.1) - exact).abs() <= 1e-12 * exact);
    }

    /// On an analytic integrand it converges far faster than its order: the
    /// trapezoidal rule's interior error is exponentially small, the ends are
    /// corrected to O(h¹⁰); and |G_h − G_2h| bounds the error of G_h.
    #[test]
    fn gregory_converges_on_an_analytic_integrand() {
        // ∫₀³ 1/(1 + t²) dt = atan 3 (poles at ±j).
        let exact = 3.0f64.atan();
        let n = 96;
        let step = 3.0 / n as f64;
        let f: Vec<f64> = (0..=n)
            .map(|k| 1.0 / (1.0 + (step * k as f64).powi(2)))
            .collect();
        let fine = gregory(&f, 1, step);
        let coarse = gregory(&f, 2, step);
        assert!((fine - exact).abs() <= 1e-11, "{:e}", fine - exact);
        assert!((fine - exact).abs() <= (fine - coarse).abs());
    }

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

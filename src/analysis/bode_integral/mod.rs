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

/// ∫₀^∞ ln|S(jω)| dω (the paper's Eq. 8, natural-log units × rad/s) for a
/// strictly proper loop, beside its theoretical value. `sum_re_pu` is
/// Σ Re p_u (rad/s) over the open loop's unstable poles, `split_at`
/// frequencies (rad/s, e.g. peaks) where the integrand should be split,
/// `closed_loop_stable` decides whether the identity applies.
pub fn bode_integral(
    l: &OpenLoop,
    g: &GridResponse,
    sum_re_pu: f64,
    closed_loop_stable: bool,
    split_at: &[f64],
) -> Result<BodeIntegral> {
    let r = strict_relative_degree(l)?;
    let tau = l.delay();
    let (theory, formula) = theory_of(l, r, tau, sum_re_pu, closed_loop_stable);

    // The rules below need the grid's log-uniform lattice: the points the
    // automatic grid adds (resonance ladders) are left out of it; they are
    // split frequencies of the integrand (`split_at`) all the same.
    let prefix = uniform_prefix(&g.w);
    let lattice = log_lattice(g, prefix, tau);
    let lat: &GridResponse = lattice.as_ref().unwrap_or(g);
    let uniform = if lattice.is_some() {
        uniform_prefix(&lat.w)
    } else {
        prefix
    };
    let range = NumericRange::new(l, g, lat, uniform, tau);
    let (part, averaged) = Integrand::new(l, g, lat, lattice.is_some(), &range, theory, split_at);

    let mut acc = Areas::default();
    low_band(l, g.w[0].min(range.num_end), part.scale, &mut acc);
    if part.grid_end > 0 {
        let (step, f_grid) = part.grid_samples();
        let by_one_rule = part.grid_end >= GREGORY_MIN_INTERVALS
            && add_by_grid_rule(&part, &f_grid, step, &mut acc);
        if !by_one_rule {
            grid_panels(&part, &f_grid, step, &mut acc);
        }
    }
    above_grid(&part, &mut acc);

    let tail = tail_integral(l, range.omega, r, tau, part.scale);
    let totals = Totals::sum(acc, averaged.as_ref(), &range, tail, tau);
    totals.check(range.omega, g.w[0])?;
    Ok(BodeIntegral {
        numeric: totals.numeric(),
        theory,
        relative_error: totals.relative_error(theory),
        positive_area: totals.positive,
        negative_area: totals.negative,
        formula,
        applies: closed_loop_stable,
        tail_start: range.omega,
        error_estimate: totals.error_estimate,
        evaluations: totals.evaluations,
        notes: totals.notes,
    })
}

/// The loop's relative degree, refused below 1: with L(∞) ≠ 0, ln|S| does
/// not decay and the integral diverges.
fn strict_relative_degree(l: &OpenLoop) -> Result<usize> {
    let r = l.relative_degree();
    if r < 1 {
        return Err(Error::precondition(
            "loop",
            "the Bode integral needs a strictly proper loop (relative degree ≥ 1); \
             with L(∞) ≠ 0, ln|S| does not decay and the integral diverges",
        ));
    }
    Ok(r as usize)
}

/// The theoretical value (rad/s) of Eq. 8 for relative degree `r` and delay
/// `tau` (s), and the theorem that gives it, in words.
fn theory_of(
    l: &OpenLoop,
    r: usize,
    tau: f64,
    sum_re_pu: f64,
    closed_loop_stable: bool,
) -> (f64, String) {
    let pi = std::f64::consts::PI;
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
    (theory, formula)
}

/// Where the numerical part runs: up to the tail start Ω, on whole panels
/// of the lattice below it, and only up to ω_s for a long delay.
struct NumericRange {
    /// Tail start Ω, rad/s.
    omega: f64,
    /// Lattice index ending the whole panels integrated on the grid.
    grid_end: usize,
    /// ω_s, rad/s: beyond it a long delay is integrated as its period mean.
    averaged_from: Option<f64>,
    /// End of the numerical integration (ω_s, else Ω), rad/s.
    num_end: f64,
}

impl NumericRange {
    /// Ω is at least 4× the largest pole modulus (where the expansion at
    /// infinity converges geometrically) with |L(jΩ)| ≤ 0.1. On the lattice's
    /// log-uniform prefix (`uniform` intervals) it is the first panel
    /// boundary that qualifies (the tail is exact wherever it starts), so the
    /// whole finite part lies on the grid.
    fn new(l: &OpenLoop, g: &GridResponse, lat: &GridResponse, uniform: usize, tau: f64) -> Self {
        let pi = std::f64::consts::PI;
        let r_max = l.poles().iter().map(|p| p.norm()).fold(0.0f64, f64::max);
        let omega_min = (4.0 * r_max).max(g.w[0] * 10.0).max(1e-9);
        // Whole panels of the uniform prefix up to `w`.
        let panels_below = |w: f64| {
            (0..=uniform)
                .step_by(PANEL)
                .take_while(|&m| lat.w[m] <= w)
                .last()
                .unwrap_or(0)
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
                (omega, panels_below(omega))
            }
        };
        // A delay that turns more than MAX_DELAY_PIECES half-periods below Ω:
        // numerically up to ω_s only, the rest from its period mean.
        let w_start = g.w[0].min(omega);
        let averaged_from = (tau > 0.0 && tau * (omega - w_start) > MAX_DELAY_PIECES * pi)
            .then(|| w_start + MAX_DELAY_PIECES * pi / tau);
        let num_end = averaged_from.unwrap_or(omega);
        if averaged_from.is_some() {
            grid_end = panels_below(num_end);
        }
        NumericRange {
            omega,
            grid_end,
            averaged_from,
            num_end,
        }
    }
}

/// What the steps of the numerical part share: the loop, its samples up to
/// the end of the numerical part and the tolerances' scale.
struct Integrand<'a> {
    l: &'a OpenLoop,
    /// The analysis grid.
    g: &'a GridResponse,
    /// Its log-uniform lattice (`g` itself when it is one).
    lat: &'a GridResponse,
    /// Whether `lat` is a lattice built apart from `g`.
    own_lattice: bool,
    /// Points of `g` up to `num_end`.
    n_scan: usize,
    /// ln|S| at those points.
    h_grid: Vec<f64>,
    /// See [`NumericRange`].
    grid_end: usize,
    num_end: f64,
    /// Size of the integrand (rad/s) the tolerances are relative to.
    scale: f64,
    /// Widest Gauss–Kronrod piece: half a delay period π/τ, rad/s.
    max_width: f64,
    /// Split frequencies inside (ω_first, num_end), rad/s, sorted.
    splits: Vec<f64>,
}

impl<'a> Integrand<'a> {
    /// The samples of ln|S| on the grid up to the end of the numerical part
    /// (each value once: the rules, the sign scan and the scale all use it)
    /// and the tolerances' scale: the larger of |theory| and a trapezoidal
    /// estimate of ∫|ln|S|| dω on the grid below Ω (so a loop with a tiny
    /// gain, whose areas are tiny, is integrated as accurately as any
    /// other), and the long-delay band's size, which is also returned.
    fn new(
        l: &'a OpenLoop,
        g: &'a GridResponse,
        lat: &'a GridResponse,
        own_lattice: bool,
        range: &NumericRange,
        theory: f64,
        split_at: &[f64],
    ) -> (Self, Option<Averaged>) {
        let tau = l.delay();
        let num_end = range.num_end;
        let n_scan = g.w.partition_point(|&w| w <= num_end);
        let mut h_grid = vec![0.0; n_scan];
        ln_sensitivity_into(&g.l[..n_scan], &mut h_grid);
        let area_estimate: f64 = (1..n_scan)
            .map(|k| 0.5 * (h_grid[k - 1].abs() + h_grid[k].abs()) * (g.w[k] - g.w[k - 1]))
            .sum();
        let averaged = range
            .averaged_from
            .map(|ws| averaged_part(l, g, ws, range.omega, tau));
        let scale = theory
            .abs()
            .max(area_estimate)
            .max(averaged.as_ref().map_or(0.0, |a| a.size))
            .max(f64::MIN_POSITIVE);
        let max_width = if tau > 0.0 {
            std::f64::consts::PI / tau
        } else {
            f64::INFINITY
        };
        let w_first = g.w[0].min(num_end);
        let mut splits: Vec<f64> = split_at
            .iter()
            .copied()
            .filter(|&w| w.is_finite() && w > w_first && w < num_end)
            .collect();
        splits.sort_by(f64::total_cmp);
        let part = Integrand {
            l,
            g,
            lat,
            own_lattice,
            n_scan,
            h_grid,
            grid_end: range.grid_end,
            num_end,
            scale,
            max_width,
            splits,
        };
        (part, averaged)
    }

    /// ln|S(jω)| at `w` rad/s.
    fn h(&self, w: f64) -> f64 {
        ln_sensitivity(self.l, w)
    }

    /// The lattice's step in t = ln ω and f = ω·ln|S| at its nodes up to
    /// `grid_end`.
    fn grid_samples(&self) -> (f64, Vec<f64>) {
        let lat = self.lat;
        let step = (lat.w[1] / lat.w[0]).ln();
        let f_grid: Vec<f64> = if self.own_lattice {
            (0..=self.grid_end)
                .map(|k| ln_sensitivity_of(lat.l[k]) * lat.w[k])
                .collect()
        } else {
            (0..=self.grid_end)
                .map(|k| self.h_grid[k] * self.g.w[k])
                .collect()
        };
        (step, f_grid)
    }
}

/// The areas, error estimate (absolute, rad/s) and evaluations of the whole
/// integral: the numerical part, a long delay's averaged band and the tail.
struct Totals {
    positive: f64,
    negative: f64,
    error_estimate: f64,
    evaluations: usize,
    notes: Vec<String>,
}

impl Totals {
    /// The numerical part `acc`, the band `averaged` from ω_s (if any) and
    /// the tail's value and truncation bound.
    fn sum(
        acc: Areas,
        averaged: Option<&Averaged>,
        range: &NumericRange,
        (tail, tail_remainder): (f64, f64),
        tau: f64,
    ) -> Self {
        let omega = range.omega;
        let Areas {
            mut positive,
            mut negative,
            evaluations,
            error: error_estimate,
        } = acc;
        let mut error_estimate = error_estimate + tail_remainder;
        let mut notes = Vec::new();
        if let (Some(a), Some(ws)) = (averaged, range.averaged_from) {
            positive += a.positive;
            negative += a.value - a.positive;
            error_estimate += a.error;
            notes.push(format!(
                "Bode integral: the delay turns about {:.3e} times between {ws:.6e} rad/s and the \
                 tail start {omega:.6e} rad/s; there ln|S| is integrated as its mean over a delay \
                 period plus the closed-form antiderivative of its oscillation at both ends \
                 (error O(1/τ²), estimate {:.1e}), and the positive and negative areas from their \
                 period means (error O(1/τ))",
                tau * (omega - ws) / (2.0 * std::f64::consts::PI),
                a.error
            ));
        }
        let evaluations = evaluations + averaged.map_or(0, |a| a.evaluations);
        if tail >= 0.0 {
            positive += tail;
        } else {
            negative += tail;
        }
        Totals {
            positive,
            negative,
            error_estimate,
            evaluations,
            notes,
        }
    }

    /// ∫₀^∞ ln|S| dω, rad/s.
    fn numeric(&self) -> f64 {
        self.positive + self.negative
    }

    /// Refuses a total that is not finite, took the whole evaluation budget
    /// or whose error cannot be bounded (`omega` the tail start and `w0` the
    /// grid's first point, rad/s, for the messages).
    fn check(&self, omega: f64, w0: f64) -> Result<()> {
        if !self.numeric().is_finite() {
            return Err(Error::numerical(
                "Bode integral",
                "the integrand is not finite on the imaginary axis (a closed-loop pole on the axis?)",
            ));
        }
        if self.evaluations >= MAX_EVALS {
            return Err(Error::numerical(
                "Bode integral",
                format!(
                    "not computed within {MAX_EVALS} evaluations of L (ln|S| varies on too many \
                     scales between {w0:.3e} and {omega:.3e} rad/s)"
                ),
            ));
        }
        if !self.error_estimate.is_finite() {
            return Err(Error::numerical(
                "Bode integral",
                format!(
                    "its error cannot be bounded in f64 (the tail from {omega:.3e} rad/s or the \
                     delay-averaged part overflows the estimate)"
                ),
            ));
        }
        Ok(())
    }

    /// |numeric − theory| relative to the theory; for a theory of 0
    /// (open-loop stable), relative to the area moved around (the larger of
    /// the two areas), else to 1.
    fn relative_error(&self, theory: f64) -> f64 {
        let area = self.positive.max(-self.negative);
        let denom = if theory.abs() > 1e-12 * area {
            theory.abs()
        } else if area > 0.0 {
            area
        } else {
            1.0
        };
        (self.numeric() - theory).abs() / denom
    }
}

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

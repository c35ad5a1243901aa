//! Unstable open-loop poles and closed-loop stability.
//!
//! Rational loops: the closed-loop poles with certified inclusion disks
//! ([`super::closed_loop`]); when a disk component meets the imaginary axis
//! the argument principle decides (and the report says so).
//! Loops with a delay: the Nyquist criterion, counting the winding of
//! 1 + L(s) along the imaginary axis with small indentations to the right of
//! open-loop poles on the axis (integrators, undamped modes).
//!
//! The sweep only needs to resolve the curve where it can cross the negative
//! real axis, that is where |L(jω)| > 1, and |L| does not depend on the
//! delay: a step on which a Lipschitz bound of ln|L| proves |L| < 1 is
//! accepted as it stands, whatever the delay turns on it; on a step where
//! it proves |L| > 1 the crossings are counted from the unwrapped phase
//! (the rational part's change plus −τ·Δω), so the work inside such a band
//! does not grow with τ either. Elsewhere steps are refined until 1 + L
//! moves by less than a quarter of its distance to the origin.

use num_complex::Complex64;
use serde::Serialize;

use super::closed_loop::{self, closed_loop_poles};
use super::GridResponse;
use crate::lti::{OpenLoop, Poly};
use crate::numerics::interrupt;
use crate::{Error, Result};

/// Poles with |Re p| ≤ this × max(1, |p|) are treated as on the imaginary axis.
pub const AXIS_TOL: f64 = 1e-9;

/// Open-loop poles with Re p > 0 (strictly right of the axis tolerance).
pub fn unstable_poles(l: &OpenLoop) -> Vec<Complex64> {
    l.poles()
        .iter()
        .copied()
        .filter(|p| p.re > AXIS_TOL * p.norm().max(1.0))
        .collect()
}

/// How closed-loop stability was decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StabilityMethod {
    /// Roots of den + num (rational loops).
    ClosedLoopPoles,
    /// Winding number of 1 + L(jω) (loops with a delay).
    Nyquist,
}

/// Closed-loop stability verdict.
#[derive(Debug, Clone, PartialEq)]
pub struct Stability {
    /// Whether every closed-loop pole lies in the open left half plane.
    pub stable: bool,
    /// How it was decided.
    pub method: StabilityMethod,
    /// Closed-loop poles (rational loops only), conjugate pairs exact.
    pub closed_loop_poles: Vec<Complex64>,
    /// Error bounds of each closed-loop pole (its inclusion radius, or the
    /// bounds of its polished value): parallel to `closed_loop_poles`.
    pub pole_errors: Vec<closed_loop::PoleError>,
    /// A closed-loop pole lies on the imaginary axis to working precision
    /// (1 + L(jω) vanishes within its rounding error): M_s = ∞.
    pub marginal: bool,
    /// Frequency of that pole, rad/s, when known.
    pub marginal_freq: Option<f64>,
    /// Number of closed-loop poles in the closed right half plane (for the
    /// Nyquist method, Z = P − (winding of the half contour)/π).
    pub unstable_count: usize,
    /// Why the verdict may be doubtful or was not reached cleanly, in words.
    pub warnings: Vec<String>,
}

/// Closed-loop stability of L under negative feedback. A pole cancelled by a
/// zero in the right half plane (or on the axis) stays in the closed loop:
/// such a loop is never reported stable.
pub fn closed_loop_stability(l: &OpenLoop) -> Result<Stability> {
    stability(l, None)
}

/// [`closed_loop_stability`] reusing the samples of L on a grid `g` for the
/// Nyquist sweep of a loop with a delay (the same verdict, fewer evaluations):
/// the grid's points replace the sweep's initial samples where the grid is
/// at least as dense (steps ≤ a tenth of a decade), and the sweep refines
/// between them exactly as it does between its own samples.
pub fn closed_loop_stability_on(l: &OpenLoop, g: &GridResponse) -> Result<Stability> {
    stability(l, Some(g))
}

fn stability(l: &OpenLoop, g: Option<&GridResponse>) -> Result<Stability> {
    let mut st = if l.delay() == 0.0 {
        rational_stability(l, g)?
    } else {
        nyquist_stability(l, g)?
    };
    if l.delay() > 0.0 && l.cancellations().iter().any(|c| c.unstable) {
        st.stable = false;
        st.warnings.push(
            "an unstable open-loop pole is cancelled by a zero: the hidden mode is unstable in closed loop"
                .into(),
        );
    }
    Ok(st)
}

/// Closed-loop stability of L by the argument principle alone (the winding
/// of 1 + L(jω) along the indented imaginary axis), for loops with or
/// without a delay: the method loops with a delay use, and an independent
/// check of the certified closed-loop poles of a rational loop.
pub fn argument_principle_stability(l: &OpenLoop) -> Result<Stability> {
    nyquist_stability(l, None)
}

fn rational_stability(l: &OpenLoop, g: Option<&GridResponse>) -> Result<Stability> {
    let mut warnings = Vec::new();
    let improper = l.den().add(l.num()).degree() < l.den().degree();
    if improper {
        warnings.push(
            "1 + L(∞) = 0: the closed loop is improper (the feedback is not well posed)".into(),
        );
        return improper_stability(l, warnings);
    }
    let cl = match closed_loop_poles(l) {
        Ok(cl) => cl,
        Err(e) if !e.is_interrupt() => {
            return match nyquist_stability(l, g) {
                Ok(mut st) => {
                    st.warnings.insert(
                        0,
                        format!("closed-loop poles not computed ({e}): stability decided by the argument principle"),
                    );
                    Ok(st)
                }
                Err(n) if !n.is_interrupt() => coefficient_stability(l, &format!("{e}; {n}")),
                Err(n) => Err(n),
            };
        }
        Err(e) => return Err(e),
    };
    interrupt::check()?;
    let cert = cl.certificate();
    if cert.uncertain == 0 {
        return Ok(Stability {
            stable: cert.unstable == 0,
            method: StabilityMethod::ClosedLoopPoles,
            closed_loop_poles: cl.poles,
            pole_errors: cl
                .radii
                .iter()
                .map(|&r| closed_loop::PoleError::radius(r))
                .collect(),
            marginal: false,
            marginal_freq: None,
            unstable_count: cert.unstable,
            warnings,
        });
    }
    // A component of inclusion disks meets the imaginary axis: the poles
    // alone cannot tell the side; the winding can.
    let mut st = nyquist_stability(l, g)?;
    let polished = closed_loop::polished_on_coefficients(&cl, l.den().add(l.num()).coeffs());
    warnings.push(uncertain_poles_warning(&cl, cert.uncertain));
    warnings.append(&mut st.warnings);
    st.warnings = warnings;
    st.closed_loop_poles = polished.poles;
    st.pole_errors = polished.errors;
    if st.marginal && st.marginal_freq.is_none() {
        st.marginal_freq = st
            .closed_loop_poles
            .iter()
            .zip(&cl.radii)
            .filter(|(p, r)| p.re.abs() <= **r)
            .map(|(p, _)| p.im.abs())
            .reduce(f64::min);
    }
    Ok(st)
}

/// An improper closed loop (1 + L(∞) = 0) is never stable: the feedback is
/// not well posed. Its finite poles are the roots of den + num, whose degree
/// has dropped below the loop's order, so the factored form's Aberth
/// iteration (which seeks one root per open-loop pole) does not apply; they
/// are listed with an unknown error bound. Roots beyond the range of f64 are
/// counted in a warning rather than reported as numbers they are not.
fn improper_stability(l: &OpenLoop, mut warnings: Vec<String>) -> Result<Stability> {
    let char_poly = finite_root_part(l.den().add(l.num()).coeffs());
    let poles: Vec<Complex64> = match char_poly.roots() {
        Ok(r) => r.into_iter().filter(|p| p.is_finite()).collect(),
        Err(e) if !e.is_interrupt() => {
            warnings.push(format!("closed-loop poles not computed: {e}"));
            Vec::new()
        }
        Err(e) => return Err(e),
    };
    let at_infinity = l.poles().len() - poles.len().min(l.poles().len());
    if at_infinity > 0 {
        warnings.push(format!(
            "{at_infinity} closed-loop pole(s) at infinity (1 + L(∞) = 0 drops the degree of den + num): not listed"
        ));
    }
    let unstable_count = poles
        .iter()
        .filter(|p| p.re >= -AXIS_TOL * p.norm().max(1.0))
        .count();
    Ok(Stability {
        stable: false,
        method: StabilityMethod::ClosedLoopPoles,
        pole_errors: vec![closed_loop::PoleError::radius(f64::INFINITY); poles.len()],
        closed_loop_poles: poles,
        marginal: false,
        marginal_freq: None,
        unstable_count,
        warnings,
    })
}

/// The polynomial without the leading coefficients whose roots lie beyond
/// the range of f64 (Fujiwara's bound max_k |c_k/c_0|^{1/k} above f64::MAX,
/// taken in logarithms so that it cannot overflow): those roots are at
/// infinity for every purpose of a report. At most `degree` coefficients go.
fn finite_root_part(desc: &[f64]) -> Poly {
    let ln_max = f64::MAX.ln();
    let mut c = desc;
    while c.len() > 1 {
        let ln_lead = c[0].abs().ln();
        let beyond = c[1..]
            .iter()
            .enumerate()
            .filter(|(_, x)| **x != 0.0)
            .any(|(k, x)| (x.abs().ln() - ln_lead) / (k + 1) as f64 > ln_max - 1.0);
        if !beyond {
            break;
        }
        c = &c[1..];
    }
    Poly::new(c)
}

/// Last resort when the loop's stored poles or zeros are not finite numbers
/// (neither the certified poles nor the sweep can use them): the roots of
/// den + num, with a warning that says why. Reliable at low order only.
fn coefficient_stability(l: &OpenLoop, why: &str) -> Result<Stability> {
    let poles = l.den().add(l.num()).roots()?;
    if poles.iter().any(|p| !p.is_finite()) {
        return Err(Error::numerical(
            "closed-loop stability",
            format!("no method applies ({why})"),
        ));
    }
    let unstable = poles
        .iter()
        .filter(|p| p.re >= -AXIS_TOL * p.norm().max(1.0))
        .count();
    Ok(Stability {
        stable: unstable == 0,
        method: StabilityMethod::ClosedLoopPoles,
        pole_errors: vec![closed_loop::PoleError::radius(f64::INFINITY); poles.len()],
        closed_loop_poles: poles,
        marginal: false,
        marginal_freq: None,
        unstable_count: unstable,
        warnings: vec![format!(
            "stability from the roots of den + num (coefficient form, reliable at low order only): {why}"
        )],
    })
}

/// Initial samples of the sweep per decade on the axis: twelve, so that
/// below the grid, where an integrator makes |L| ∝ 1/ω, consecutive samples
/// already pass the step test (ratio 1.21 < 1.25; at ten per decade, 1.259,
/// every step needed a bisection, one scalar evaluation each).
const SWEEP_PER_DECADE: f64 = 12.0;

/// Coarsest grid whose samples the sweep uses in place of its own: ten per
/// decade.
const SWEEP_RATIO: f64 = 1.258_925_411_794_167_3 * (1.0 + 1e-9);

/// Maximum number of evaluations of L in the Nyquist sweep before giving up
/// (a closed-loop pole on the axis makes 1 + L vanish on the contour).
const NYQUIST_MAX_EVALS: usize = 400_000;

/// Closed-loop stability from the Nyquist criterion: Z = P − N, the
/// winding N of 1 + L(s) around the origin counted along the half contour
/// s = jω, ω ≥ 0 (indented around open-loop poles on the axis), P the
/// open-loop poles in the right half plane.
fn nyquist_stability(l: &OpenLoop, g: Option<&GridResponse>) -> Result<Stability> {
    let p_rhp = unstable_poles(l).len();
    let (tracker, first) = nyquist_sweep(l, g);
    interrupt::check()?;
    if tracker.out_of_budget {
        return Err(Error::precondition(
            "loop",
            format!(
                "the Nyquist sweep needs more than {NYQUIST_MAX_EVALS} evaluations of L \
                 (where |L(jω)| > 1 the delay of {:e} s turns the phase too fast to follow): \
                 closed-loop stability not decided",
                l.delay()
            ),
        ));
    }
    if let Some(t) = tracker.undefined {
        // Not established as stable (the verdict callers that only ask
        // "stable?" need), with the reason.
        let warning = format!(
            "L(jω) is not a finite number near ω = {t:e} rad/s (an open-loop pole, zero or gain is not finite): \
             closed-loop stability not established"
        );
        return Ok(nyquist_result(false, 0, vec![warning]));
    }
    if tracker.exhausted {
        let warning = "1 + L(jω) passes through the origin within its rounding error: a closed-loop pole lies on the imaginary axis (marginal stability)"
            .into();
        let mut marginal = nyquist_result(false, 0, vec![warning]);
        marginal.marginal = true;
        marginal.marginal_freq = tracker.origin_freq;
        return Ok(marginal);
    }
    winding_verdict(l, p_rhp, first, &tracker)
}

/// Follows 1 + L along the half contour ([`nyquist_contour`]): the
/// tracker with its count, and the first sample of 1 + L.
fn nyquist_sweep<'a>(
    l: &'a OpenLoop,
    g: Option<&GridResponse>,
) -> (WindingTracker<'a>, Option<Complex64>) {
    // On the axis L(jω) by the fast path (`response`); on the indentations
    // the general complex evaluation.
    let f = |seg: &Segment, t: f64| {
        let v = match seg {
            Segment::Axis { .. } => l.response(t),
            Segment::Arc { .. } => l.eval(seg.point(t)),
        };
        1.0 + finite_value(l, seg.point(t), v)
    };
    // Grid samples usable as initial samples: only where the grid is at
    // least as dense as the sweep's own ten points per decade.
    let grid = g.filter(|g| {
        g.w.len() >= 2
            && g.w.len() == g.l.len()
            && g.w.windows(2).all(|p| p[1] <= p[0] * SWEEP_RATIO)
    });
    let mut tracker = WindingTracker::new(l, NYQUIST_MAX_EVALS, resonance_samples(l));
    let mut first: Option<Complex64> = None;
    for seg in &nyquist_contour(l) {
        tracker.segment(&f, seg, grid);
        first = first.or(tracker.first);
        if tracker.interrupted {
            break;
        }
    }
    (tracker, first)
}

/// A Nyquist verdict without closed-loop poles (the criterion counts them,
/// it does not place them) and not marginal.
fn nyquist_result(stable: bool, unstable_count: usize, warnings: Vec<String>) -> Stability {
    Stability {
        stable,
        method: StabilityMethod::Nyquist,
        closed_loop_poles: Vec::new(),
        pole_errors: Vec::new(),
        marginal: false,
        marginal_freq: None,
        unstable_count,
        warnings,
    }
}

/// The half contour, in order: from ω = 0 (or a quarter circle around an
/// open-loop pole at the origin) up the axis, half circles of radius
/// 1e-6 × the smallest corner around the poles on the axis, up to where
/// |L| < 1/2 (from there 1 + L stays in the right half plane and its
/// remaining winding is the principal angle). Frequencies in rad/s.
fn nyquist_contour(l: &OpenLoop) -> Vec<Segment> {
    // Open-loop poles on the axis at ω ≥ 0 (conjugates are covered by symmetry).
    let mut axis: Vec<f64> = l
        .poles()
        .iter()
        .filter(|p| p.re.abs() <= AXIS_TOL * p.norm().max(1.0) && p.im >= 0.0)
        .map(|p| p.im)
        .collect();
    axis.sort_by(f64::total_cmp);
    axis.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * b.abs().max(1.0));
    let (corner_lo, corner_hi) = rational_corners(l);
    // Indentation radius: well inside every pole/zero spacing near the axis.
    let eps = |w0: f64| 1e-6 * corner_lo.min(if w0 > 0.0 { w0 } else { f64::INFINITY });

    let has_origin_pole = axis.first().is_some_and(|&w| w == 0.0);
    let mut path: Vec<Segment> = Vec::new();
    let mut w_start;
    if has_origin_pole {
        let e = eps(0.0);
        path.push(Segment::Arc {
            center: 0.0,
            radius: e,
            from: 0.0,
            to: std::f64::consts::FRAC_PI_2,
        });
        w_start = e;
    } else {
        // From ω = 0 (where 1 + L is real) linearly up to well below every corner.
        let w_a = 1e-2 * corner_lo.min(axis.first().copied().unwrap_or(f64::INFINITY));
        path.push(Segment::Axis { from: 0.0, to: w_a });
        w_start = w_a;
    }
    for &w0 in axis.iter().filter(|&&w| w > 0.0) {
        let e = eps(w0);
        path.push(Segment::Axis {
            from: w_start,
            to: w0 - e,
        });
        path.push(Segment::Arc {
            center: w0,
            radius: e,
            from: -std::f64::consts::FRAC_PI_2,
            to: std::f64::consts::FRAC_PI_2,
        });
        w_start = w0 + e;
    }
    let w_end = sweep_end(l, corner_hi, w_start);
    path.push(Segment::Axis {
        from: w_start,
        to: w_end,
    });
    path
}

/// Z = P − N from the sweep's count (`p_rhp` = P, `first` the first sample
/// of 1 + L). The unwrapped change of arg(1 + L) along the half contour in
/// half-turns is from the first sample to the last (principal values) plus
/// two per crossing of the negative real axis; the last sample lies in the
/// right half plane (|L| < 1/4), from where 1 + L goes to 1 without crossing
/// it again. Crossings are an interval where the delay turns the phase
/// faster than rounding lets the sweep follow: a verdict only when even its
/// lower end leaves poles in the right half plane.
fn winding_verdict(
    l: &OpenLoop,
    p_rhp: usize,
    first: Option<Complex64>,
    tracker: &WindingTracker,
) -> Result<Stability> {
    let mut warnings = Vec::new();
    let principal = |z: Complex64| Complex64::new(z.re, z.im + 0.0).arg();
    let base = first.map_or(0.0, |f0| -principal(f0) / std::f64::consts::PI);
    let (n_lo, n_hi) = (
        base + 2.0 * tracker.crossings_lo,
        base + 2.0 * tracker.crossings_hi,
    );
    let p = p_rhp as f64;
    if n_lo != n_hi {
        let (z_lo, z_hi) = (p - n_hi, p - n_lo);
        if z_lo >= 0.5 {
            warnings.push(format!(
                "the delay of {:e} s turns the phase of L faster than the sweep can resolve where |L(jω)| > 1: \
                 at least {z_lo:.0} closed-loop poles in the right half plane (the exact count is not resolved)",
                l.delay()
            ));
            let count = z_lo.min(usize::MAX as f64) as usize;
            return Ok(nyquist_result(false, count, warnings));
        }
        // The upper end of the interval can overflow (a delay of 1e300 s
        // turns ~1e300 times): say so rather than print a non-number.
        let upper = if z_hi.is_finite() {
            format!("{z_hi:.0}")
        } else {
            "more than f64 can count".to_string()
        };
        return Err(Error::precondition(
            "loop",
            format!(
                "the delay of {:e} s turns the phase of L faster than the sweep can resolve where |L(jω)| > 1: \
                 between {:.0} and {upper} closed-loop poles in the right half plane; stability not decided",
                l.delay(),
                z_lo.max(0.0),
            ),
        ));
    }
    let half_turns = n_lo;
    let n = half_turns.round();
    if (half_turns - n).abs() > 1e-3 {
        warnings.push(format!(
            "Nyquist winding {half_turns:.4} half-turns is not an integer: result uncertain"
        ));
    }
    let z = p - n;
    let stable = z == 0.0 && (half_turns - n).abs() <= 1e-3;
    let count = z.max(0.0).min(usize::MAX as f64) as usize;
    Ok(nyquist_result(stable, count, warnings))
}

/// `v` = L(s) when finite, otherwise L(s) from the overflow-free product
/// of linear factors (beyond |s| ≈ 1e154 the factored form overflows).
#[inline]
fn finite_value(l: &OpenLoop, s: Complex64, v: Complex64) -> Complex64 {
    if v.re.is_finite() && v.im.is_finite() {
        return v;
    }
    let r = closed_loop::rational_value(l, s);
    if l.delay() > 0.0 {
        let (sin, cos) = crate::numerics::trig::sin_cos(s.im * l.delay());
        r * Complex64::new(cos, -sin) * (-s.re * l.delay()).exp()
    } else {
        r
    }
}

/// (slowest, fastest) characteristic frequency of the loop's rational part,
/// rad/s: the non-zero pole and zero moduli and the frequency where the
/// high-frequency asymptote of |L| crosses 1. Unlike
/// [`crate::lti::characteristic_range`] it leaves out 1/τ: the winding
/// depends on the delay only where |L| > 1, which the rational part alone
/// locates, and a tiny delay would otherwise push the sweep to 100/τ.
fn rational_corners(l: &OpenLoop) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi: f64 = 0.0;
    for m in l.poles().iter().chain(l.zeros()).map(|z| z.norm()) {
        if m > 1e-300 && m.is_finite() {
            lo = lo.min(m);
            hi = hi.max(m);
        }
    }
    let r = l.relative_degree();
    if r > 0 {
        let a = l.expansion_at_infinity(r as usize + 1);
        let c = a[r as usize].abs().powf(1.0 / r as f64);
        if c > 0.0 && c.is_finite() {
            lo = lo.min(c);
            hi = hi.max(c);
        }
    }
    // Integrators only (no finite corner): the loop's own crossover from
    // the shared range.
    if !(lo.is_finite() && hi > 0.0) {
        let (a, b) = crate::lti::characteristic_range(l);
        return (a.min(1.0), b.max(1.0));
    }
    let (a, _) = crate::lti::characteristic_range(l);
    // The low-frequency asymptote's crossover (integrators) is in the shared
    // range's lower end; 1/τ only lowers it for a huge delay, harmlessly.
    (lo.min(a), hi)
}

/// A frequency beyond which |L(jω)| < 1/2 (checked on a fine log grid up to
/// 100× that point, the loop being strictly proper with its corners below).
/// `hi` is the loop's highest characteristic frequency.
fn sweep_end(l: &OpenLoop, hi: f64, from: f64) -> f64 {
    let mut w = (100.0 * hi).max(from * 2.0).max(1e-6);
    for _ in 0..60 {
        if l.response(w).norm() < 0.25 {
            break;
        }
        w *= 2.0;
    }
    w
}

#[derive(Clone, Copy)]
enum Segment {
    /// s = jω for ω in [from, to].
    Axis { from: f64, to: f64 },
    /// s = j·center + radius·e^{jθ}, θ from `from` to `to`.
    Arc {
        center: f64,
        radius: f64,
        from: f64,
        to: f64,
    },
}

impl Segment {
    /// Point of the contour at parameter t: ω for the axis, θ for an arc.
    fn point(&self, t: f64) -> Complex64 {
        match *self {
            Segment::Axis { .. } => Complex64::new(0.0, t),
            Segment::Arc { center, radius, .. } => {
                Complex64::new(0.0, center) + radius * Complex64::from_polar(1.0, t)
            }
        }
    }

    /// Parameter half way between a and b (geometric on the axis).
    fn midpoint(&self, a: f64, b: f64) -> f64 {
        match *self {
            // √a·√b: a·b overflows beyond 1e154.
            Segment::Axis { .. } if a > 0.0 => a.sqrt() * b.sqrt(),
            _ => 0.5 * (a + b),
        }
    }

    /// Initial parameter samples: [`SWEEP_PER_DECADE`] per decade on the axis
    /// (linear from 0), sixteen on an arc.
    fn initial_samples(&self) -> Vec<f64> {
        match *self {
            Segment::Axis { from, to } => {
                if from > 0.0 {
                    let n =
                        (((to / from).log10() * SWEEP_PER_DECADE).ceil() as usize).clamp(4, 4000);
                    // Successive products instead of a power per sample: the
                    // positions only need to be increasing and end exactly on
                    // `to` (the drift over ≤ 4000 products is ~1e-13 relative).
                    let q = (to / from).powf(1.0 / n as f64);
                    let mut out = Vec::with_capacity(n + 1);
                    let mut w = from;
                    for _ in 0..n {
                        out.push(w);
                        w *= q;
                    }
                    out.push(to);
                    out
                } else {
                    (0..=16).map(|k| to * k as f64 / 16.0).collect()
                }
            }
            Segment::Arc { from, to, .. } => (0..=16)
                .map(|k| from + (to - from) * k as f64 / 16.0)
                .collect(),
        }
    }
}

/// Follows 1 + L along the contour and counts its signed crossings of the
/// negative real axis (counter-clockwise +1): the winding number without a
/// single arctangent on the steps that 1 + L resolves.
struct WindingTracker<'a> {
    l: &'a OpenLoop,
    /// The loop's delay, s.
    tau: f64,
    /// Open-loop poles and zeros (for the Lipschitz bound of ln|L|).
    roots: Vec<Complex64>,
    /// Relative rounding error of a computed L(jω) (16(n + m + 2) ulp).
    eta: f64,
    evals: usize,
    max_evals: usize,
    /// 1 + L passes through the origin within rounding (at `origin_freq`).
    exhausted: bool,
    origin_freq: Option<f64>,
    /// The evaluation budget ran out before the contour was resolved.
    out_of_budget: bool,
    /// An interruption was requested; the sweep stopped.
    interrupted: bool,
    /// L(jω) evaluated to a non-finite value at this parameter.
    undefined: Option<f64>,
    /// First and latest sample of 1 + L.
    first: Option<Complex64>,
    last: Option<Complex64>,
    /// Net crossings, enclosed in [lo, hi] (equal unless the delay turns
    /// faster than the sweep can resolve somewhere); f64 because a huge
    /// delay makes the count exceed any integer type.
    crossings_lo: f64,
    crossings_hi: f64,
    /// Extra frequencies (sorted) every axis segment samples: the
    /// neighbourhoods of open-loop poles and zeros near the axis.
    extra: Vec<f64>,
}

/// What a Lipschitz bound of ln|L| proves on a step of the axis.
enum Band {
    /// |L| < 1 on the whole step: 1 + L stays in the right half plane.
    Below,
    /// |L| > 1 on the whole step.
    Above,
    /// Neither; `near_unity` when ln|L| is within 4η of 0 on the whole
    /// step (η the rounding of L), where no bisection can decide it.
    Mixed { near_unity: bool },
}

/// Deepest bisection of one step (2⁻⁴⁸ of it: the resolution of f64 in ω).
const MAX_DEPTH: u32 = 48;

/// Largest delay rotation τ·Δω, rad, of a step accepted from its chord:
/// well below π, so that the chord cannot alias whole turns.
const MAX_STEP_ROTATION: f64 = 1.0;

/// Relative width (of its frequency) below which a step that the delay
/// turns too fast to ever resolve is enclosed rather than bisected: 2⁻³⁶,
/// so the band where |L| > 1 is measured to 1.5e-11 of ω, and the
/// enclosure (which the verdict needs only to prove instability) loses no
/// more.
const HOPELESS_WIDTH: f64 = 1.455_191_522_836_685_2e-11;

/// Turns of the delay on a step where |L| is within rounding of 1 beyond
/// which the step is enclosed, not bisected (each turn would cost a
/// bisection to full depth near the origin).
const HOPELESS_TURNS: f64 = 2.0;

/// (floor, ceil) of the number of odd multiples of π a continuous phase
/// crosses (net, counter-clockwise positive) when it changes by Δ ∈ [lo, hi]
/// from an unknown start.
fn turns_enclosure(lo: f64, hi: f64) -> (f64, f64) {
    let tau = std::f64::consts::TAU;
    ((lo / tau).floor(), (hi / tau).ceil())
}

/// Number of odd multiples of π strictly below φ, offset: steps by one
/// just past each, so that a phase of exactly π (1 + L on the negative real
/// axis) is still on the upper side, as in [`WindingTracker::step`].
fn odd_pi_index(phi: f64) -> f64 {
    ((phi + std::f64::consts::PI) / std::f64::consts::TAU).ceil() - 1.0
}

/// Frequencies that resolve every lightly damped open-loop pole and zero:
/// near p = −σ + jω₀, L changes on the scale σ, so sample ω₀ + k·σ for
/// k ∈ {0, ±½, ±1, ±2, ±4, ±8, ±16}. The chord refinement then follows the
/// excursion of 1 + L however large it is; without these points a resonance
/// narrower than the initial spacing could be stepped over entirely.
fn resonance_samples(l: &OpenLoop) -> Vec<f64> {
    let mut out = Vec::new();
    for p in l.poles().iter().chain(l.zeros()) {
        if p.im <= 0.0 || p.re.abs() >= 0.5 * p.norm() {
            continue;
        }
        let sigma = p.re.abs().max(1e-9 * p.norm());
        for k in [
            -16.0, -8.0, -4.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0,
        ] {
            let w = p.im + k * sigma;
            if w > 0.0 {
                out.push(w);
            }
        }
    }
    out.sort_by(f64::total_cmp);
    out
}

impl<'a> WindingTracker<'a> {
    fn new(l: &'a OpenLoop, max_evals: usize, extra: Vec<f64>) -> Self {
        let roots: Vec<Complex64> = l.poles().iter().chain(l.zeros()).copied().collect();
        let eta = 16.0 * f64::EPSILON * (roots.len() + 2) as f64;
        WindingTracker {
            l,
            tau: l.delay(),
            roots,
            eta,
            evals: 0,
            max_evals,
            exhausted: false,
            origin_freq: None,
            out_of_budget: false,
            interrupted: false,
            undefined: None,
            first: None,
            last: None,
            crossings_lo: 0.0,
            crossings_hi: 0.0,
            extra,
        }
    }

    /// Whether refining the axis step [ta, tb] at bisection depth `depth`
    /// is pointless, so that its count is enclosed at once:
    /// - |L| is within rounding of 1 all over it (`near_unity`) and the
    ///   delay turns L more than [`HOPELESS_TURNS`] times on it: 1 + L
    ///   passes within rounding of the origin on every turn, so no
    ///   bisection can classify any part or decide any crossing;
    /// - or even its finest bisection (2^(depth − 48) of it) turns the
    ///   delay by more than [`MAX_STEP_ROTATION`], so no part of it will
    ///   ever be accepted from a chord, and it is narrower than
    ///   [`HOPELESS_WIDTH`] of its frequency (or near unity), so refining
    ///   it only moves a sliver between the bands.
    ///
    /// Without this, a loop whose |L| runs within rounding of 1 over a band
    /// (a design with its crossover on the bandwidth cap) bisects that band
    /// to the full depth at every level: ~10⁵ evaluations per check.
    fn hopeless(&self, seg: &Segment, ta: f64, tb: f64, depth: u32, near_unity: bool) -> bool {
        if !matches!(seg, Segment::Axis { .. }) {
            return false;
        }
        let rotation = self.tau * (tb - ta);
        let finest = rotation * 0.5f64.powi((MAX_DEPTH - depth.min(MAX_DEPTH)) as i32);
        let never_slow = finest > MAX_STEP_ROTATION;
        (near_unity && (never_slow || rotation > HOPELESS_TURNS * std::f64::consts::TAU))
            || (never_slow && tb - ta <= HOPELESS_WIDTH * tb)
    }

    /// Counts a crossing of the negative real axis on the straight step a → b
    /// (valid because accepted steps are short against |1 + L|). Points on
    /// the real axis count as upper half plane, matching arg = π there.
    fn step(&mut self, a: Complex64, b: Complex64) {
        let (ua, ub) = (a.im >= 0.0, b.im >= 0.0);
        if ua != ub {
            let t = a.im / (a.im - b.im);
            let x = a.re + t * (b.re - a.re);
            if x < 0.0 {
                let d = if ua { 1.0 } else { -1.0 };
                self.crossings_lo += d;
                self.crossings_hi += d;
            }
        }
    }

    /// Whether a step from ta to tb turns the delay slowly enough to be
    /// accepted from its chord.
    #[inline]
    fn slow(&self, seg: &Segment, ta: f64, tb: f64) -> bool {
        match seg {
            Segment::Axis { .. } => self.tau * (tb - ta) <= MAX_STEP_ROTATION,
            Segment::Arc { .. } => true,
        }
    }

    /// Accepts the step (ta, fa) → (tb, fb) when 1 + L moves by less than a
    /// quarter of its distance to the origin, refines it otherwise.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn take<F: Fn(&Segment, f64) -> Complex64>(
        &mut self,
        f: &F,
        seg: &Segment,
        ta: f64,
        tb: f64,
        fa: Complex64,
        fb: Complex64,
    ) {
        if chord_short(fa, fb) && self.slow(seg, ta, tb) {
            self.step(fa, fb);
        } else {
            self.refine(f, seg, ta, tb, fa, fb, 0);
        }
    }

    /// Classifies the axis step [a, b] (rad/s) with L = la, lb at its ends
    /// by two bounds on ℓ = ln|L(jω)|, whichever is tighter:
    /// - first order: |dℓ/dω| ≤ B = Σ 1/dist(root, j[a, b]) over the poles
    ///   and zeros, so ℓ lies within (ℓa + ℓb)/2 ± B·(b − a)/2;
    /// - second order: |d²ℓ/dω²| ≤ C = Σ 1/dist(root, j[a, b])², so ℓ lies
    ///   within C·(b − a)²/8 of its chord, between min and max of ℓa, ℓb
    ///   widened by that much. Where |L| stays near 1 over a wide band
    ///   (a flat lead, a crossover on the bandwidth cap) the first bound
    ///   needs steps of 2η/B; the second proves the band with steps of
    ///   √(8η/C).
    fn band(&self, a: f64, b: f64, la: Complex64, lb: Complex64) -> Band {
        let (ma, mb) = (la.norm(), lb.norm());
        if !(ma.is_finite() && mb.is_finite()) {
            return Band::Mixed { near_unity: false };
        }
        let (slope, curvature) = self.log_bounds(a, b);
        let (ea, eb) = (ma.ln(), mb.ln());
        let half = 0.5 * slope * (b - a);
        let bow = 0.125 * curvature * (b - a) * (b - a);
        let mid = 0.5 * (ea + eb);
        let upper = (mid + half).min(ea.max(eb) + bow);
        let lower = (mid - half).max(ea.min(eb) - bow);
        // A margin of the rounding of L keeps |L| = 1 exactly out of both.
        if upper < -self.eta {
            Band::Below
        } else if lower > self.eta {
            Band::Above
        } else {
            Band::Mixed {
                near_unity: upper <= 4.0 * self.eta && lower >= -4.0 * self.eta,
            }
        }
    }

    /// Counts the crossings on an axis step on which |L| > 1 throughout from
    /// the unwrapped phase of L: the rational part's change (principal, when
    /// its chord is short) minus τ·Δω. Returns false (refine) when the
    /// rational part moves too much for its principal change to be trusted.
    fn count_by_phase(&mut self, a: f64, b: f64, la: Complex64, lb: Complex64) -> bool {
        // Rounding of the delay's phase at the two ends and of τ·Δω.
        let err = 4.0 * f64::EPSILON * self.tau * (a + b) + 1e-9;
        if err >= std::f64::consts::PI {
            self.count_by_rotation(a, b);
            return true;
        }
        let rational = |t: f64, v: Complex64| {
            let (sin, cos) = crate::numerics::trig::sin_cos(t * self.tau);
            v * Complex64::new(cos, sin)
        };
        let (ra, rb) = (rational(a, la), rational(b, lb));
        if !chord_short(ra, rb) {
            return false;
        }
        // Smith's division: |ra|² overflows where |L| > 1e154.
        let d_phase = crate::numerics::complex_div(rb, ra).arg() - self.tau * (b - a);
        if err < 0.25 {
            let (pa, pb) = (la.arg(), lb.arg());
            let wraps = ((pa + d_phase - pb) / std::f64::consts::TAU).round();
            let n = odd_pi_index(pb + std::f64::consts::TAU * wraps) - odd_pi_index(pa);
            self.crossings_lo += n;
            self.crossings_hi += n;
        } else {
            let (lo, hi) = turns_enclosure(d_phase - err, d_phase + err);
            self.crossings_lo += lo;
            self.crossings_hi += hi;
        }
        true
    }

    /// Encloses the crossings on an axis step [a, b] on which |L| > 1
    /// throughout when not even the delay's phase at its ends is a number
    /// f64 resolves (τ·ω beyond 2⁵³·π: a delay of 1e300 s): L's phase
    /// changes by −τ(b − a) from the delay (to 4ε relative) plus at most
    /// B·(b − a) from the rational part (B the bound of
    /// [`WindingTracker::band`], which bounds |d arg L/dω| as well as
    /// |d ln|L|/dω|). With |L| > 1, L and 1 + L cross the negative real axis
    /// at the same points.
    fn count_by_rotation(&mut self, a: f64, b: f64) {
        let rot = self.tau * (b - a);
        let rational = self.slope_bound(a, b) * (b - a);
        let slack = rational + 4.0 * f64::EPSILON * rot + std::f64::consts::PI;
        let (lo, hi) = turns_enclosure(-rot - slack, -rot + slack);
        self.crossings_lo += lo;
        self.crossings_hi += hi;
    }

    /// B = Σ 1/dist(root, j[a, b]) over the poles and zeros: a bound on
    /// |d ln L(jω)/dω| on [a, b] (rad/s), so on both |d ln|L|/dω| and
    /// |d arg L/dω|.
    fn slope_bound(&self, a: f64, b: f64) -> f64 {
        self.log_bounds(a, b).0
    }

    /// (B, C): B as in [`WindingTracker::slope_bound`] and
    /// C = Σ 1/dist(root, j[a, b])², a bound on |d² ln L(jω)/dω²| (each
    /// factor jω − r contributes 1/(jω − r)²; the delay's −jωτ none).
    fn log_bounds(&self, a: f64, b: f64) -> (f64, f64) {
        let (mut slope, mut curvature) = (0.0, 0.0);
        for r in &self.roots {
            let dy = if r.im < a {
                a - r.im
            } else if r.im > b {
                r.im - b
            } else {
                0.0
            };
            let d2 = r.re * r.re + dy * dy;
            // Squares near the underflow (or overflow) range lose their
            // relative accuracy: the distance by hypot there.
            let d = if (1e-290..1e290).contains(&d2) {
                d2.sqrt()
            } else {
                r.re.hypot(dy)
            };
            slope += 1.0 / d;
            curvature += 1.0 / (d * d);
        }
        (slope, curvature)
    }

    /// A step refined to the resolution limit (or out of budget) without
    /// being accepted. On the axis with the delay slow and L's chord short,
    /// 1 + L is near the origin: the crossing is decided from the signs of
    /// Im(1 + L) (exact from Im L) and the crossing point against the
    /// rounding of 1 + L; within it, the origin is on the contour. With the
    /// delay turning faster than the step can be resolved, the count is
    /// enclosed.
    fn unresolved(&mut self, seg: &Segment, ta: f64, tb: f64, fa: Complex64, fb: Complex64) {
        if self.evals >= self.max_evals {
            self.out_of_budget = true;
            return;
        }
        let (la, lb) = (fa - 1.0, fb - 1.0);
        let chord_short = chord_short(la, lb);
        if self.slow(seg, ta, tb) && chord_short {
            if fa.im != 0.0 && fb.im != 0.0 && (fa.im > 0.0) == (fb.im > 0.0) {
                return;
            }
            let t = if fa.im == fb.im {
                0.5
            } else {
                fa.im / (fa.im - fb.im)
            };
            let x = fa.re + t * (fb.re - fa.re);
            let err = 4.0 * self.eta * la.norm().max(lb.norm()) + f64::EPSILON;
            if x < -err {
                self.step(fa, fb);
            } else if x <= err {
                self.exhausted = true;
                if let Segment::Axis { .. } = seg {
                    self.origin_freq.get_or_insert(0.5 * (ta + tb));
                }
            }
            return;
        }
        match seg {
            Segment::Axis { .. } => {
                // L's phase changes by −τ(tb − ta) (to 4ε relative) plus the
                // rational part's change (at most B·(tb − ta)); half a turn of
                // slack besides. The absolute phase at the ends, whose
                // rounding grows with τ·ω, does not enter the count.
                let rot = self.tau * (tb - ta);
                let err = std::f64::consts::PI
                    + self.slope_bound(ta, tb) * (tb - ta)
                    + 4.0 * f64::EPSILON * rot;
                let (lo, hi) = turns_enclosure(-rot - err, -rot + err);
                self.crossings_lo += lo.min(0.0);
                self.crossings_hi += hi.max(0.0);
            }
            Segment::Arc { .. } => {
                self.exhausted = true;
                self.step(fa, fb);
            }
        }
    }

    /// Follows f along the segment, starting from the previous segment's last
    /// sample (the segments join at the same point up to the indentation).
    /// On the axis, `grid` (frequencies, L there) supplies the initial
    /// samples inside its range in place of the segment's own.
    fn segment<F: Fn(&Segment, f64) -> Complex64>(
        &mut self,
        f: &F,
        seg: &Segment,
        grid: Option<&GridResponse>,
    ) {
        let own = seg.initial_samples();
        let (i0, i1) = match *seg {
            Segment::Axis { from, to } => (
                self.extra.partition_point(|&w| w <= from),
                self.extra.partition_point(|&w| w < to),
            ),
            Segment::Arc { .. } => (0, 0),
        };
        // The common case — an axis segment over the grid, no resonance
        // samples to merge — straight from the grid's samples.
        if let (Segment::Axis { from, to }, Some(g), true) = (*seg, grid, i0 == i1) {
            self.segment_on_grid(f, seg, (from, to), g, &own);
            return;
        }
        let samples = merged_samples(seg, grid, &own, &self.extra[i0..i1]);
        self.follow(f, seg, &samples);
    }

    /// An axis segment from `from` to `to` (rad/s) over the grid `g`: the
    /// grid's samples inside it, the segment's own `own` missing below and
    /// above the grid evaluated in two batches.
    fn segment_on_grid<F: Fn(&Segment, f64) -> Complex64>(
        &mut self,
        f: &F,
        seg: &Segment,
        (from, to): (f64, f64),
        g: &GridResponse,
        own: &[f64],
    ) {
        let (g_lo, g_hi) = (g.w[0], g.w[g.w.len() - 1]);
        let below = |t: f64| t < g_lo || t == from;
        let low: Vec<f64> = own.iter().copied().filter(|&t| below(t)).collect();
        let high: Vec<f64> = own
            .iter()
            .copied()
            .filter(|&t| !below(t) && (t > g_hi || t == to))
            .collect();
        let k0 = g.w.partition_point(|&w| w <= from);
        let k1 = g.w.partition_point(|&w| w < to);
        let mut prev = None;
        let mut values = vec![Complex64::new(0.0, 0.0); low.len().max(high.len())];
        self.l.response_into(&low, &mut values);
        for (&t, &v) in low.iter().zip(&values) {
            let v = finite_value(self.l, Complex64::new(0.0, t), v);
            self.advance(f, seg, &mut prev, t, 1.0 + v);
        }
        for k in k0..k1 {
            self.advance(f, seg, &mut prev, g.w[k], 1.0 + g.l[k]);
        }
        self.l.response_into(&high, &mut values);
        for (&t, &v) in high.iter().zip(&values) {
            let v = finite_value(self.l, Complex64::new(0.0, t), v);
            self.advance(f, seg, &mut prev, t, 1.0 + v);
        }
        self.evals += low.len() + high.len();
        if let Some((_, v)) = prev {
            self.last = Some(v);
        }
    }

    /// Follows f through `samples` (parameter, 1 + L if already known, in
    /// increasing order): the missing values on the axis all at once (the
    /// vectorised response), on an arc one by one; then step by step.
    fn follow<F: Fn(&Segment, f64) -> Complex64>(
        &mut self,
        f: &F,
        seg: &Segment,
        samples: &[(f64, Option<Complex64>)],
    ) {
        let missing: Vec<f64> = samples
            .iter()
            .filter(|s| s.1.is_none())
            .map(|s| s.0)
            .collect();
        let mut fresh = vec![Complex64::new(0.0, 0.0); missing.len()];
        match *seg {
            Segment::Axis { .. } => {
                self.l.response_into(&missing, &mut fresh);
                for (v, &t) in fresh.iter_mut().zip(&missing) {
                    *v = 1.0 + finite_value(self.l, Complex64::new(0.0, t), *v);
                }
            }
            Segment::Arc { .. } => {
                for (v, &t) in fresh.iter_mut().zip(&missing) {
                    *v = f(seg, t);
                }
            }
        }
        self.evals += missing.len();
        let mut next = fresh.into_iter();
        let mut value = |v: Option<Complex64>| {
            v.or_else(|| next.next())
                .unwrap_or(Complex64::new(f64::NAN, 0.0))
        };
        let f0 = value(samples[0].1);
        match self.last {
            Some(p) => self.step(p, f0),
            None => self.first = Some(f0),
        }
        let (mut ta, mut fa) = (samples[0].0, f0);
        for &(tb, known) in &samples[1..] {
            let fb = value(known);
            // Most steps are short: test here, recurse only when not.
            self.take(f, seg, ta, tb, fa, fb);
            ta = tb;
            fa = fb;
        }
        self.last = Some(fa);
    }

    /// Takes the next sample (t, 1 + L) of a segment: the first joins the
    /// previous segment's last sample, each later one is a step from the
    /// sample before (refined when long), as in [`WindingTracker::segment`].
    #[inline]
    fn advance<F: Fn(&Segment, f64) -> Complex64>(
        &mut self,
        f: &F,
        seg: &Segment,
        prev: &mut Option<(f64, Complex64)>,
        tb: f64,
        fb: Complex64,
    ) {
        match *prev {
            None => match self.last {
                Some(p) => self.step(p, fb),
                None => self.first = Some(fb),
            },
            Some((ta, fa)) => self.take(f, seg, ta, tb, fa, fb),
        }
        *prev = Some((tb, fb));
    }

    #[allow(clippy::too_many_arguments)]
    fn refine<F: Fn(&Segment, f64) -> Complex64>(
        &mut self,
        f: &F,
        seg: &Segment,
        ta: f64,
        tb: f64,
        fa: Complex64,
        fb: Complex64,
        depth: u32,
    ) {
        if self.interrupted || self.out_of_budget || self.undefined.is_some() {
            return;
        }
        if !(fa.re.is_finite() && fa.im.is_finite() && fb.re.is_finite() && fb.im.is_finite()) {
            self.undefined = Some(if fa.re.is_finite() { tb } else { ta });
            return;
        }
        // Accept a step shorter than a quarter of the distance to the origin.
        let short = chord_short(fa, fb);
        if short && self.slow(seg, ta, tb) {
            self.step(fa, fb);
            return;
        }
        let mut near_unity = false;
        if let Segment::Axis { .. } = seg {
            let (la, lb) = (fa - 1.0, fb - 1.0);
            match self.band(ta, tb, la, lb) {
                Band::Below => return,
                Band::Above => {
                    if self.count_by_phase(ta, tb, la, lb) {
                        return;
                    }
                }
                Band::Mixed { near_unity: n } => near_unity = n,
            }
        }
        if depth >= MAX_DEPTH
            || self.evals >= self.max_evals
            || self.hopeless(seg, ta, tb, depth, near_unity)
        {
            self.unresolved(seg, ta, tb, fa, fb);
            return;
        }
        if self.evals.is_multiple_of(4096) && interrupt::requested() {
            self.interrupted = true;
            return;
        }
        let tm = seg.midpoint(ta, tb);
        let fm = f(seg, tm);
        self.evals += 1;
        self.refine(f, seg, ta, tm, fa, fm, depth + 1);
        self.refine(f, seg, tm, tb, fm, fb, depth + 1);
    }
}

/// A segment's samples (parameter, 1 + L if already known) in increasing
/// order: its own samples `own` below the grid, the grid's inside the
/// segment, its own above the grid; merged with the resonance samples
/// `extra` inside it.
fn merged_samples(
    seg: &Segment,
    grid: Option<&GridResponse>,
    own: &[f64],
    extra: &[f64],
) -> Vec<(f64, Option<Complex64>)> {
    let mut base: Vec<(f64, Option<Complex64>)> = Vec::with_capacity(own.len());
    match (*seg, grid) {
        (Segment::Axis { from, to }, Some(g)) => {
            let (g_lo, g_hi) = (g.w[0], g.w[g.w.len() - 1]);
            let k0 = g.w.partition_point(|&w| w <= from);
            let k1 = g.w.partition_point(|&w| w < to);
            base.extend(
                own.iter()
                    .filter(|&&t| t < g_lo || t == from)
                    .map(|&t| (t, None)),
            );
            base.extend((k0..k1).map(|k| (g.w[k], Some(1.0 + g.l[k]))));
            base.extend(
                own.iter()
                    .filter(|&&t| !(t < g_lo || t == from) && (t > g_hi || t == to))
                    .map(|&t| (t, None)),
            );
        }
        _ => base.extend(own.iter().map(|&t| (t, None))),
    }
    let mut samples: Vec<(f64, Option<Complex64>)> = Vec::with_capacity(base.len() + extra.len());
    let mut i = 0;
    for &b in &base {
        while i < extra.len() && extra[i] < b.0 {
            samples.push((extra[i], None));
            i += 1;
        }
        samples.push(b);
    }
    samples.extend(extra[i..].iter().map(|&w| (w, None)));
    samples
}

/// The warning for closed-loop poles whose inclusion disks meet the
/// imaginary axis: how many, where, and how uncertain their real parts are
/// before polishing. (What that uncertainty means for M_s is said by the
/// peak search: [`closed_loop::narrow_resonances`].)
fn uncertain_poles_warning(cl: &closed_loop::ClosedLoopPoles, count: usize) -> String {
    let near: Vec<(Complex64, f64)> = cl
        .poles
        .iter()
        .zip(&cl.radii)
        .filter(|(p, r)| p.re.abs() <= **r && p.im >= 0.0)
        .map(|(p, r)| (*p, *r))
        .collect();
    let radius = near.iter().map(|x| x.1).fold(0.0f64, f64::max);
    let freqs: Vec<String> = near
        .iter()
        .take(3)
        .map(|x| format!("{:.6e}", x.0.im))
        .collect();
    format!(
        "{count} closed-loop pole(s) lie within their error bound of the imaginary axis \
         (near ω = {} rad/s; real parts known only to ±{radius:.1e} before polishing): \
         stability decided by the argument principle",
        freqs.join(", "),
    )
}

/// The step from a to b is shorter than a quarter of the nearer end's
/// distance to the origin: its chord cannot wind around the origin.
#[inline]
fn chord_short(a: Complex64, b: Complex64) -> bool {
    (b - a).norm_sqr() <= 0.0625 * a.norm_sqr().min(b.norm_sqr())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lti::{Block, Delay, TransferFunction};

    /// k/(1 + s/c)² · e^(−sτ).
    fn lag2(k: f64, c: f64, tau: f64) -> OpenLoop {
        let tf = TransferFunction::new(&[k], &[1.0 / (c * c), 2.0 / c, 1.0]).unwrap();
        OpenLoop::new(vec![Block::Tf(tf), Block::Delay(Delay::new(tau).unwrap())]).unwrap()
    }

    /// The evaluations the Nyquist sweep spends on `l`, and its verdict.
    fn sweep_cost(l: &OpenLoop) -> (usize, Result<Stability>) {
        let (tracker, _) = nyquist_sweep(l, None);
        (tracker.evals, nyquist_stability(l, None))
    }

    /// |L| within 1.5e-7 of 1 over (0, ~1) rad/s behind a delay: |L| < 1
    /// must be proven step by step. The first-order bound on ln|L| alone
    /// needs steps of ~1e-5 rad/s there (5 430 evaluations at τ = 1e6 s,
    /// 7 158 at 1e150 s); with the second-order bound the sweep takes 162
    /// and 1 890.
    #[test]
    fn gain_near_one_behind_a_huge_delay_is_proven_cheaply() {
        for (tau, most) in [(1e6, 500), (1e150, 2_500)] {
            let (evals, verdict) = sweep_cost(&lag2(0.999_999_85, 100.0, tau));
            assert!(evals < most, "τ = {tau:e}: {evals} evaluations");
            assert!(verdict.unwrap().stable, "τ = {tau:e}");
        }
    }

    /// |L| within 1e-15 of 1 near ω = 0, below the rounding of L: 1 + L
    /// passes within rounding of the origin where the delay first turns L
    /// onto −1 (ω = π/τ), and a delay of 1e150 s turns it ~1e146 more
    /// times before |L| leaves rounding. The sweep reports the first pass
    /// (marginal) and encloses the rest at once instead of bisecting turn
    /// by turn to the evaluation budget (400 000 evaluations, then
    /// "not decided").
    #[test]
    fn gain_within_rounding_of_one_behind_a_huge_delay_is_enclosed_at_once() {
        let tau = 1e150;
        let l = lag2(1.0 - 1e-15, 1e3, tau);
        let (evals, verdict) = sweep_cost(&l);
        assert!(evals < 20_000, "{evals} evaluations");
        let v = verdict.unwrap();
        assert!(!v.stable && v.marginal, "{v:?}");
        let w = v.marginal_freq.unwrap();
        assert!((w * tau / std::f64::consts::PI - 1.0).abs() < 1e-6, "{w:e}");
    }
}

//! Analysis of a discrete loop L(z) under negative feedback, on the unit
//! circle z = e^{jωT} for 0 < ω ≤ π/T (the Nyquist frequency): stability
//! from the closed-loop poles (all inside the unit circle), every gain and
//! phase crossover (delay margins in seconds and in samples), M_s, M_t, the
//! disk margins, and the discrete Bode integral.
//!
//! The discrete Bode integral (Sung & Hara, "Properties of sensitivity and
//! complementary sensitivity functions in single-input single-output
//! digital control systems", Int. J. Control 48 (1988); Mohtadi, IEE Proc.
//! D 137 (1990)): for a stable closed loop,
//!
//! (1/π) ∫₀^π ln|S(e^{jθ})| dθ = Σ ln|λᵤ| − ln|1 + L(∞)|,
//!
//! the sum over the open-loop poles outside the unit circle; the last term
//! vanishes when L is strictly proper (at least one sample passes before
//! the output sees the input). It is Jensen's formula for S(1/w) on the
//! unit disk. With θ = ωT it reads ∫₀^{π/T} ln|S| dω = (π/T)(Σ ln|λᵤ| − …):
//! the continuous Eq. 8 with p = ln(λ)/T and the integral ending at the
//! Nyquist frequency.
//!
//! Numerics: the θ interval [0, π] is compact and ln|S| is analytic on it
//! away from open-loop poles on the circle (integrators), whose logarithmic
//! singularities are subtracted in closed form (Σ_{|p|=1} ln|e^{jθ} − p|
//! integrates to 0 over [0, π] for a conjugate-closed set); the rest is
//! adaptive Gauss–Kronrod split at the peaks, crossovers and lightly damped
//! roots, to 1e-13 absolute or 1e-11 relative per piece.

use nalgebra::DMatrix;
use num_complex::Complex64;

use super::disk::disk_of_peak;
use super::margins::{gain_margin, mark_critical, phase_margin, Margins};
use super::report::{AnalysisOptions, AnalysisReport, GridInfo, DEFAULT_POINTS_PER_DECADE};
use super::sensitivity::ln_sensitivity_of;
use super::{guaranteed_margins, BodeIntegral, DiskMargin, Peak, StabilityMethod};
use super::{DEFAULT_DISK_SKEWS, MAX_DISK_SKEWS};
use crate::lti::DiscreteLoop;
use crate::numerics::{brent_maximize, brent_root, gauss_kronrod_bounded};
use crate::{Error, Result};

/// A closed-loop pole with 1 − |z| below this is taken to lie on the unit
/// circle (marginal): the loop is reported unstable and M_s infinite.
pub const UNIT_CIRCLE_TOL: f64 = 1e-10;

/// An open-loop pole or zero with |z| above 1 + this lies outside the unit
/// circle (unstable pole, non-minimum-phase zero).
pub const UNSTABLE_POLE_TOL: f64 = 1e-12;

/// An open-loop pole with ||p| − 1| below this is on the circle: its
/// logarithmic singularity is subtracted from the Bode integrand.
const ON_CIRCLE_POLE_TOL: f64 = 1e-6;

/// Points of the automatic grid spaced uniformly in θ over (0, π].
const UNIFORM_POINTS: usize = 512;

/// Roots within this distance of the unit circle get a ladder of grid
/// points across their feature (its width is the distance).
const LADDER_DISTANCE: f64 = 0.05;

/// Evaluations of the Bode integrand in all (the pieces share it); spent,
/// the integral is reported with a warning that it is approximate.
const MAX_INTEGRAND_EVALS: usize = 400_000;

/// Local maxima of a grid that are refined, at most (the largest first).
const MAX_REFINED_PEAKS: usize = 32;

/// Analyse the discrete loop `l` (see the module documentation). The
/// report is the continuous one's, read on the unit circle: frequencies in
/// rad/s up to π/T, poles in z, `sum_unstable_real` = Σ ln|λᵤ|/T (the Re p
/// of the equivalent continuous poles, λ = e^{pT}), `bode_integral` in its
/// discrete form (`formula` says so), `sample_time` = T.
pub fn analyze_discrete(l: &DiscreteLoop, opts: &AnalysisOptions) -> Result<AnalysisReport> {
    let w = frequencies(l, opts)?;
    let v: Vec<Complex64> = w.iter().map(|&wk| l.response(wk)).collect();
    if let Some(k) = v.iter().position(|x| x.re.is_nan() || x.im.is_nan()) {
        return Err(Error::precondition(
            "loop",
            format!(
                "L(e^(jωT)) is not a number at ω = {} rad/s: the model's scaling is beyond f64; rescale it",
                w[k]
            ),
        ));
    }
    let mut warnings = Vec::new();
    let nyquist = l.nyquist_frequency();
    let dt = l.dt();

    let unstable: Vec<Complex64> = l
        .poles()
        .iter()
        .copied()
        .filter(|p| p.norm() > 1.0 + UNSTABLE_POLE_TOL)
        .collect();
    let sum_ln: f64 = unstable.iter().map(|p| p.norm().ln()).sum::<f64>() + 0.0;
    let cl = closed_loop_poles(l)?;
    let radius = cl.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let marginal = (1.0 - UNIT_CIRCLE_TOL..=1.0 + UNIT_CIRCLE_TOL).contains(&radius);
    let stable = radius < 1.0 - UNIT_CIRCLE_TOL;
    if marginal {
        warnings.push(format!(
            "a closed-loop pole lies on the unit circle (|z| = {radius:.12}, within {UNIT_CIRCLE_TOL}): \
             the loop is marginally stable and M_s is unbounded"
        ));
    }
    if !stable {
        warnings.push(
            "closed loop is UNSTABLE: margins and peaks below describe an unstable loop".into(),
        );
    }

    let margins = unit_circle_crossovers(l, &w, &v);
    warnings.extend(margins.warnings.iter().cloned());
    let (mut ms, mut mt) = (
        unit_circle_peak(l, &w, &v, |x| 1.0 / (1.0 + x).norm()),
        unit_circle_peak(l, &w, &v, |x| x.norm() / (1.0 + x).norm()),
    );
    if marginal {
        let z = cl
            .iter()
            .max_by(|a, b| a.norm().total_cmp(&b.norm()))
            .copied()
            .unwrap_or(Complex64::new(1.0, 0.0));
        let freq = Some(z.arg().abs() / dt);
        ms = Peak {
            value: f64::INFINITY,
            freq,
        };
        mt = Peak {
            value: f64::INFINITY,
            freq,
        };
    }
    for (what, peak) in [("M_s", &ms), ("M_t", &mt)] {
        if peak.value.is_nan() || peak.value <= 0.0 {
            return Err(Error::precondition(
                "loop",
                format!("{what} is {} on the unit circle: the loop's response is not representable in f64; rescale the model", peak.value),
            ));
        }
    }
    let skews = opts.disk_skews.as_deref().unwrap_or(&DEFAULT_DISK_SKEWS);
    super::disk::check_skews(skews, "disk_skews")?;
    debug_assert!(skews.len() <= MAX_DISK_SKEWS);
    let disks = unit_circle_disks(l, &w, &v, skews, stable && ms.value.is_finite());

    let mut split: Vec<f64> = ms.freq.into_iter().collect();
    split.extend(margins.phase_margins.iter().map(|m| m.freq));
    let bode = discrete_bode_integral(l, sum_ln, stable, &split);
    if bode.evaluations >= MAX_INTEGRAND_EVALS {
        warnings.push(
            "the discrete Bode integral spent its evaluation budget: it is approximate".into(),
        );
    }
    let finite = [
        bode.numeric,
        bode.theory,
        bode.positive_area,
        bode.negative_area,
        bode.relative_error,
        bode.error_estimate,
    ]
    .iter()
    .all(|x| x.is_finite());
    let bode = if finite {
        Some(bode)
    } else {
        warnings.push(format!(
            "Bode integral not computed: ln|S| on the unit circle is not finite everywhere \
             (numeric {}, theory {}); the model's scaling is beyond f64",
            bode.numeric, bode.theory
        ));
        None
    };
    let mut margins = margins;
    for m in &mut margins.phase_margins {
        m.delay_margin_samples = Some(m.delay_margin / dt);
    }
    Ok(AnalysisReport {
        open_loop_unstable_poles: unstable.iter().map(|p| [p.re, p.im]).collect(),
        sum_unstable_real: sum_ln / dt,
        closed_loop_stable: stable,
        stability_method: StabilityMethod::ClosedLoopPoles,
        closed_loop_poles: cl.iter().map(|p| [p.re, p.im]).collect(),
        gain_margins: margins.gain_margins,
        phase_margins: margins.phase_margins,
        ms: ms.value,
        ms_freq: ms.freq,
        mt: mt.value,
        mt_freq: mt.freq,
        stability_margin: (1.0 / ms.value).min(f64::MAX),
        guaranteed: guaranteed_margins(ms.value),
        disk_margins: disks,
        bode_integral: bode,
        relative_degree: l.relative_degree(),
        delay: l.delay_samples() as f64 * dt,
        grid: GridInfo {
            w_min: w[0],
            w_max: nyquist,
            points: w.len(),
        },
        warnings,
        sample_time: Some(dt),
    })
}

/// The grid, rad/s, increasing, ending exactly at π/T: the given grid's
/// points below π/T, or the automatic grid — log-spaced from well below
/// the slowest root's equivalent frequency, 512 points uniform in θ, and a
/// ladder across every root near the unit circle.
fn frequencies(l: &DiscreteLoop, opts: &AnalysisOptions) -> Result<Vec<f64>> {
    let nyquist = l.nyquist_frequency();
    let mut w: Vec<f64> = match &opts.grid {
        Some(g) => {
            let below: Vec<f64> = g
                .as_slice()
                .iter()
                .copied()
                .filter(|&x| x < nyquist)
                .collect();
            if below.is_empty() {
                return Err(Error::invalid(
                    "grid.w_min",
                    format!(
                        "is {}; a discrete loop is analysed up to its Nyquist frequency π/T = {nyquist} rad/s, \
                         so the grid must start below it",
                        g.first()
                    ),
                ));
            }
            below
        }
        None => auto_frequencies(
            l,
            opts.points_per_decade.unwrap_or(DEFAULT_POINTS_PER_DECADE),
        ),
    };
    w.retain(|&x| x > 0.0 && x < nyquist);
    w.push(nyquist);
    w.sort_by(f64::total_cmp);
    w.dedup();
    Ok(w)
}

fn auto_frequencies(l: &DiscreteLoop, per_decade: usize) -> Vec<f64> {
    let nyquist = l.nyquist_frequency();
    let dt = l.dt();
    let roots = l.poles().iter().chain(l.zeros()).copied();
    // Integrators (z = 1) have no frequency of their own.
    let slowest = roots
        .clone()
        .filter(|r| r.norm() > 0.0 && (r - 1.0).norm() > 1e-9)
        .map(|r| r.ln().norm() / dt)
        .filter(|&x| x > 0.0 && x.is_finite())
        .fold(f64::INFINITY, f64::min);
    let lo = (slowest / 100.0).min(nyquist * 1e-4).max(nyquist * 1e-12);
    let decades = (nyquist / lo).log10();
    let points = ((decades * per_decade.max(1) as f64).ceil() as usize).max(2);
    let step = (nyquist / lo).ln() / (points - 1) as f64;
    let mut w: Vec<f64> = (0..points).map(|k| lo * (step * k as f64).exp()).collect();
    w.extend((1..UNIFORM_POINTS).map(|k| nyquist * k as f64 / UNIFORM_POINTS as f64));
    for r in roots {
        let distance = (1.0 - r.norm()).abs();
        // A root on the circle is a zero or a pole of L, not a peak of S.
        if distance < LADDER_DISTANCE && distance > 1e-9 {
            let width = distance;
            let theta = r.arg().abs();
            for k in -40..=40 {
                w.push((theta + width * f64::from(k) / 4.0) / dt);
            }
        }
    }
    w
}

/// Poles of the closed loop x⁺ = (A − B C/(1 + D)) x: the eigenvalues of
/// the loop's realization closed through unity negative feedback.
fn closed_loop_poles(l: &DiscreteLoop) -> Result<Vec<Complex64>> {
    let r = l.realization().map_err(|e| e.within("loop"))?;
    let gain = 1.0 + r.d;
    if gain == 0.0 {
        return Err(Error::precondition(
            "loop",
            "1 + L(∞) = 0: the closed loop is not causal (an algebraic loop with no solution)",
        ));
    }
    let n = r.order();
    let a_cl = DMatrix::from_fn(n, n, |i, j| r.a[(i, j)] - r.b[i] * r.c[j] / gain);
    if a_cl.iter().any(|x| !x.is_finite()) {
        return Err(Error::precondition(
            "loop",
            "the closed loop's state matrix overflows f64 (coefficients too far apart in scale); \
             rescale the model",
        ));
    }
    crate::numerics::eigen::eigenvalues(a_cl, "closed-loop poles of the discrete loop")
}

/// All crossovers on the grid, each refined by Brent's method, plus the
/// phase crossover at the Nyquist frequency when L(−1) < 0.
fn unit_circle_crossovers(l: &DiscreteLoop, w: &[f64], v: &[Complex64]) -> Margins {
    let mut gms = Vec::new();
    let mut pms = Vec::new();
    let ln_mag = |x: f64| l.response(x).norm().ln();
    let imag = |x: f64| l.response(x).im;
    for i in 0..w.len() - 1 {
        let (a, b) = (v[i], v[i + 1]);
        let xtol = 1e-15 * w[i + 1];
        let (ga, gb) = (a.norm().ln(), b.norm().ln());
        if ga.is_finite() && gb.is_finite() && (ga < 0.0) != (gb < 0.0) {
            if let Some(x) = brent_root(ln_mag, w[i], w[i + 1], xtol) {
                pms.push(phase_margin(l.response(x), x));
            }
        }
        let crosses = (a.im < 0.0) != (b.im < 0.0) && (a.re < 0.0 || b.re < 0.0);
        if crosses && a.is_finite() && b.is_finite() {
            if let Some(x) = brent_root(imag, w[i], w[i + 1], xtol) {
                let at = l.response(x);
                if at.re < 0.0 && at.is_finite() {
                    gms.push(gain_margin(at, x));
                }
            }
        }
    }
    // The ends of the circle, z = 1 and z = −1, where L is real: a
    // negative L there is a phase crossover the scan cannot bracket.
    // A pole there (an integrator at z = 1) makes L infinite, not negative.
    let pole_at = |z: f64| {
        l.poles()
            .iter()
            .any(|p| (p - z).norm() < ON_CIRCLE_POLE_TOL)
    };
    let dc = l.eval(Complex64::new(1.0, 0.0));
    if dc.re < 0.0 && dc.im == 0.0 && dc.re.is_finite() && !pole_at(1.0) {
        gms.insert(0, gain_margin(dc, 0.0));
    }
    let last = w.len() - 1;
    let end = v[last];
    let found = gms
        .last()
        .is_some_and(|m| (m.freq - w[last]).abs() <= 1e-9 * w[last]);
    if end.re < 0.0 && end.im == 0.0 && end.re.is_finite() && !found && !pole_at(-1.0) {
        gms.push(gain_margin(end, w[last]));
    }
    let mut warnings = Vec::new();
    let before = gms.len();
    gms.retain(|m| m.representable());
    if gms.len() < before {
        warnings.push(format!(
            "{} phase crossover(s) where |L| is outside the f64 range: their gain margins \
             (beyond 1.8e308) are not listed",
            before - gms.len()
        ));
    }
    mark_critical(&mut gms, &mut pms);
    Margins {
        gain_margins: gms,
        phase_margins: pms,
        warnings,
    }
}

/// sup of `f(L(e^{jωT}))` over [0, π/T]: the grid's local maxima (the
/// largest [`MAX_REFINED_PEAKS`] within half the top), each refined by
/// Brent's maximiser between its neighbours, and the value at z = 1.
fn unit_circle_peak<F: Fn(Complex64) -> f64>(
    l: &DiscreteLoop,
    w: &[f64],
    v: &[Complex64],
    f: F,
) -> Peak {
    let m: Vec<f64> = v
        .iter()
        .map(|&x| {
            let y = f(x);
            if y.is_nan() {
                0.0
            } else {
                y
            }
        })
        .collect();
    let n = m.len();
    let mut best = Peak {
        value: 0.0,
        freq: None,
    };
    let dc = f(l.eval(Complex64::new(1.0, 0.0)));
    if dc.is_finite() {
        best = Peak {
            value: dc,
            freq: Some(0.0),
        };
    }
    let top = m.iter().copied().fold(0.0, f64::max);
    let mut maxima: Vec<usize> = (0..n)
        .filter(|&i| {
            (i == 0 || m[i] >= m[i - 1]) && (i + 1 == n || m[i] >= m[i + 1]) && m[i] >= 0.5 * top
        })
        .collect();
    maxima.sort_by(|&a, &b| m[b].total_cmp(&m[a]));
    maxima.truncate(MAX_REFINED_PEAKS);
    for i in maxima {
        if m[i] > best.value {
            best = Peak {
                value: m[i],
                freq: Some(w[i]),
            };
        }
        let (a, b) = (w[i.saturating_sub(1)], w[(i + 1).min(n - 1)]);
        let a = if i == 0 { 0.5 * w[0] } else { a };
        let (x, y) = brent_maximize(|x| f(l.response(x)), a, b, 1e-12 * b);
        if y.is_finite() && y > best.value {
            best = Peak {
                value: y,
                freq: Some(x),
            };
        }
    }
    best
}

/// The disk margin at each skew: α = 1/sup|S + (σ − 1)/2|, found as M_s is.
fn unit_circle_disks(
    l: &DiscreteLoop,
    w: &[f64],
    v: &[Complex64],
    skews: &[f64],
    stable: bool,
) -> Vec<DiskMargin> {
    skews
        .iter()
        .map(|&skew| {
            disk_of_peak(skew, stable, || {
                let shift = (skew - 1.0) / 2.0;
                unit_circle_peak(l, w, v, |x| (1.0 / (1.0 + x) + shift).norm())
            })
        })
        .collect()
}

/// The discrete Bode integral (module documentation), its theory value and
/// areas, all as (1/π)∫₀^π … dθ (nats); `split` are frequencies (rad/s)
/// where the integrand has features.
fn discrete_bode_integral(
    l: &DiscreteLoop,
    sum_ln_unstable: f64,
    stable: bool,
    split: &[f64],
) -> BodeIntegral {
    let pi = std::f64::consts::PI;
    let dt = l.dt();
    let on_circle: Vec<Complex64> = l
        .poles()
        .iter()
        .copied()
        .filter(|p| (p.norm() - 1.0).abs() < ON_CIRCLE_POLE_TOL)
        .collect();
    let compensation: f64 = on_circle.iter().map(|p| p.norm().max(1.0).ln()).sum();
    let ln_s = |theta: f64| ln_sensitivity_far(l.response(theta / dt));
    let smooth = |theta: f64| {
        let z = Complex64::from_polar(1.0, theta);
        ln_s(theta) - on_circle.iter().map(|&p| (z - p).norm().ln()).sum::<f64>()
    };
    let mut breaks = vec![0.0, pi];
    breaks.extend(split.iter().map(|&x| x * dt));
    for r in l.poles().iter().chain(l.zeros()) {
        let distance = (1.0 - r.norm()).abs();
        if distance < LADDER_DISTANCE && r.norm() > 0.0 {
            let theta = r.arg().abs();
            for k in [-16.0, -4.0, -1.0, 0.0, 1.0, 4.0, 16.0] {
                breaks.push(theta + k * distance);
            }
        }
    }
    breaks.retain(|&x| (0.0..=pi).contains(&x));
    breaks.sort_by(f64::total_cmp);
    breaks.dedup_by(|a, b| (*a - *b).abs() <= 1e-15 * pi);
    let (mut error, mut evaluations) = (0.0, 0usize);
    let total = integrate_pieces(smooth, &breaks, &mut error, &mut evaluations);
    let positive_breaks = sign_change_breaks(&breaks, &ln_s);
    let positive = integrate_pieces(
        |t| ln_s(t).max(0.0),
        &positive_breaks,
        &mut error,
        &mut evaluations,
    );
    let numeric = total / pi + compensation;
    let positive = positive / pi;
    let at_inf = l.at_infinity();
    let theory = sum_ln_unstable - (1.0 + at_inf).abs().ln();
    let formula = if at_inf == 0.0 {
        "(1/pi)*int_0^pi ln|S(e^jθ)| dθ = sum(ln|λ_u|) (discrete; L strictly proper)".to_string()
    } else {
        "(1/pi)*int_0^pi ln|S(e^jθ)| dθ = sum(ln|λ_u|) − ln|1 + L(∞)| (discrete; L biproper)"
            .to_string()
    };
    let negative = numeric - positive;
    let scale = if theory != 0.0 {
        theory.abs()
    } else {
        positive.abs().max(negative.abs())
    };
    let relative_error = if scale > 0.0 {
        (numeric - theory).abs() / scale
    } else {
        (numeric - theory).abs()
    };
    BodeIntegral {
        numeric,
        theory,
        relative_error,
        positive_area: positive,
        negative_area: negative,
        formula,
        applies: stable,
        tail_start: l.nyquist_frequency(),
        error_estimate: error / pi,
        evaluations,
        notes: Vec::new(),
    }
}

/// ∫ f over consecutive `breaks` by adaptive Gauss–Kronrod (1e-13
/// absolute or 1e-11 relative per piece), adding each piece's error bound
/// and evaluations to the tallies; all pieces together stay within
/// [`MAX_INTEGRAND_EVALS`].
fn integrate_pieces<F: FnMut(f64) -> f64>(
    mut f: F,
    breaks: &[f64],
    error: &mut f64,
    evaluations: &mut usize,
) -> f64 {
    let mut total = 0.0;
    for piece in breaks.windows(2) {
        let budget = MAX_INTEGRAND_EVALS.saturating_sub(*evaluations).max(15);
        let q = gauss_kronrod_bounded(&mut f, piece[0], piece[1], 1e-13, 1e-11, 50, budget);
        total += q.value;
        *error += q.error;
        *evaluations += q.evaluations;
    }
    total
}

/// ln|S| from L, also where |L|² overflows (a biproper loop's large
/// feedthrough): there −ln|1 + L| by `norm`'s scaled hypot.
pub(crate) fn ln_sensitivity_far(x: Complex64) -> f64 {
    if x.re.abs() < 1e100 && x.im.abs() < 1e100 {
        ln_sensitivity_of(x)
    } else {
        -(1.0 + x).norm().ln()
    }
}

/// `breaks` refined with the sign changes of `f` between 64 equal parts of
/// each piece (where max(f, 0) has a kink).
fn sign_change_breaks<F: Fn(f64) -> f64>(breaks: &[f64], f: &F) -> Vec<f64> {
    let mut out = vec![breaks[0]];
    for piece in breaks.windows(2) {
        let (a, b) = (piece[0], piece[1]);
        let h = (b - a) / 64.0;
        let mut prev = (a, f(a));
        for k in 1..=64 {
            let x = if k == 64 { b } else { a + h * k as f64 };
            let fx = f(x);
            if prev.1.is_finite() && fx.is_finite() && (prev.1 < 0.0) != (fx < 0.0) {
                if let Some(r) = brent_root(f, prev.0, x, 1e-15) {
                    out.push(r);
                }
            }
            prev = (x, fx);
        }
        out.push(b);
    }
    out.sort_by(f64::total_cmp);
    out.dedup();
    out
}

//! The part of a long delay's band integrated as its period mean (Jensen's
//! formula) plus the closed-form antiderivative of the oscillation.

use super::*;

/// The part [ω_s, Ω] of a loop whose delay turns too often there to be
/// integrated numerically.
pub(super) struct Averaged {
    pub(super) value: f64,
    pub(super) positive: f64,
    pub(super) error: f64,
    pub(super) evaluations: usize,
    /// ∫|mean of ln|S|| + positive area: the size of this part, for the
    /// tolerances of the others.
    pub(super) size: f64,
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
pub(super) fn averaged_part(
    l: &OpenLoop,
    g: &GridResponse,
    ws: f64,
    omega: f64,
    tau: f64,
) -> Averaged {
    let (breaks, kinks, evaluations) = mean_breaks(l, g, ws, omega);
    let mut means = integrate_means(l, &breaks, evaluations);
    let size = means.value.abs() + means.positive;
    let corrections = end_corrections(l, ws, omega, tau, &mut means.error);
    means.value += corrections;
    let second_order = second_order_error(l, ws, omega, &kinks, tau);
    Averaged {
        value: means.value,
        positive: means.positive,
        error: means.error + second_order,
        evaluations: means.evaluations,
        size,
    }
}

/// Where [ω_s, Ω] (`ws`, `omega`, rad/s) is cut for the means: factors of 2
/// and the kinks where |L| crosses 1 and 2 (bracketed by the grid points,
/// polished by Brent's method in ln ω). Returns the sorted breaks, the kinks
/// (frequency, level) and the evaluations of L spent.
fn mean_breaks(
    l: &OpenLoop,
    g: &GridResponse,
    ws: f64,
    omega: f64,
) -> (Vec<f64>, Vec<(f64, f64)>, usize) {
    let mag = |w: f64| l.response(w).norm();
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
    (breaks, kinks, evaluations)
}

/// The period means' integrals over the pieces between `breaks` (rad/s).
struct Means {
    /// ∫ −ln max(1, |L|) dω, rad/s.
    value: f64,
    /// ∫ of the period mean of max(ln|S|, 0), rad/s.
    positive: f64,
    /// Gauss–Kronrod error bounds, rad/s.
    error: f64,
    /// Evaluations of L, `evaluations` spent before included.
    evaluations: usize,
}

/// The means by adaptive Gauss–Kronrod on each piece to 1e-13·width
/// absolute or 1e-10 relative, within what is left of [`MAX_EVALS`].
fn integrate_means(l: &OpenLoop, breaks: &[f64], mut evaluations: usize) -> Means {
    let mag = |w: f64| l.response(w).norm();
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
    Means {
        value,
        positive,
        error,
        evaluations,
    }
}

/// O(Ω) − O(ω_s), the oscillation's antiderivative at both ends (rad/s);
/// where it is not known in double precision its bound is added to `error`
/// instead.
fn end_corrections(l: &OpenLoop, ws: f64, omega: f64, tau: f64, error: &mut f64) -> f64 {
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
            *error += if bound.is_finite() {
                bound
            } else {
                li2_real(1.0)
            } / tau;
        }
    }
    corrections
}

/// The estimate of the next order, |R'/R|/τ² (rad/s), at both ends and the
/// gain crossovers among `kinks`: |R'/R| ≤ Σ 1/|jω − p| over the poles and
/// zeros.
fn second_order_error(l: &OpenLoop, ws: f64, omega: f64, kinks: &[(f64, f64)], tau: f64) -> f64 {
    let slope = |w: f64| -> f64 {
        l.poles()
            .iter()
            .chain(l.zeros())
            .map(|p| 1.0 / (Complex64::new(0.0, w) - p).norm())
            .filter(|x| x.is_finite())
            .sum()
    };
    [ws, omega]
        .into_iter()
        .chain(kinks.iter().filter(|k| k.1 == 1.0).map(|k| k.0))
        .map(|w| 4.0 * slope(w) / (tau * tau))
        .sum()
}

/// The antiderivative of ln|S| − mean over a delay period at L(jω) = v (z
/// frozen), see [`averaged_part`].
pub(super) fn oscillation_antiderivative(v: Complex64, tau: f64) -> f64 {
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
pub(super) fn im_li2(x: Complex64) -> f64 {
    let f = |t: f64| {
        let arg = (Complex64::new(1.0, 0.0) - x * t).arg();
        -arg / t
    };
    gauss_kronrod_adaptive(f, 0.0, 1.0, 1e-13, 1e-12, 40).value
}

/// Li₂(r) = Σ r^k/k² for real 0 ≤ r ≤ 1 (a bound on |Li₂| over the circle
/// |x| = r); at most 2000 terms, the remainder then below r^2000/2000².
pub(super) fn li2_real(r: f64) -> f64 {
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
pub(super) fn mean_positive_part(r: f64) -> f64 {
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
pub(super) fn log_lattice(g: &GridResponse, prefix: usize, tau: f64) -> Option<GridResponse> {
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

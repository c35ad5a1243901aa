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

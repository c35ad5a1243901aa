//! Sine and cosine integrals Si(x), Ci(x) (used for the oscillatory tail of
//! the Bode integral of loops with a time delay).
//!
//! Power series for x ≤ 2, the continued fraction of E₁(ix) evaluated by the
//! modified Lentz method otherwise (Press et al., Numerical Recipes, §6.9);
//! accurate to about 1e-15 relative.

use num_complex::Complex64;

const EULER_GAMMA: f64 = 0.577_215_664_901_532_9;

/// (Ci(x), Si(x)) for x > 0.
fn cisi(x: f64) -> (f64, f64) {
    let t = x.abs();
    if t == 0.0 {
        return (f64::NEG_INFINITY, 0.0);
    }
    if t > 2.0 {
        // E1(it) by continued fraction; Ci = −Re E1, Si = π/2 + Im E1.
        let mut b = Complex64::new(1.0, t);
        let mut c = Complex64::new(1.0 / f64::MIN_POSITIVE.sqrt(), 0.0);
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..200 {
            let a = -((i * i) as f64);
            b += 2.0;
            d = 1.0 / (a * d + b);
            c = b + a / c;
            let del = c * d;
            h *= del;
            if (del.re - 1.0).abs() + del.im.abs() < 1e-16 {
                break;
            }
        }
        h *= Complex64::new(t.cos(), -t.sin());
        let ci = -h.re;
        let si = std::f64::consts::FRAC_PI_2 + h.im;
        return (ci, if x < 0.0 { -si } else { si });
    }
    // Power series.
    let (mut sum_c, mut sum_s) = (0.0, 0.0);
    let mut term = 1.0;
    let mut odd = true;
    let mut k = 1;
    let (mut sign_s, mut sign_c) = (1.0, -1.0);
    loop {
        term *= t / k as f64;
        let contrib = term / k as f64;
        if odd {
            sum_s += sign_s * contrib;
            sign_s = -sign_s;
        } else {
            sum_c += sign_c * contrib;
            sign_c = -sign_c;
        }
        if contrib < 1e-17 * (sum_s.abs() + sum_c.abs()).max(1e-300) {
            break;
        }
        odd = !odd;
        k += 1;
        if k > 100 {
            break;
        }
    }
    let ci = EULER_GAMMA + t.ln() + sum_c;
    (ci, if x < 0.0 { -sum_s } else { sum_s })
}

/// Sine integral Si(x) = ∫₀ˣ sin(t)/t dt.
pub fn sin_integral(x: f64) -> f64 {
    cisi(x).1
}

/// Cosine integral Ci(x) = γ + ln x + ∫₀ˣ (cos t − 1)/t dt, for x > 0.
pub fn cos_integral(x: f64) -> f64 {
    cisi(x).0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_values() {
        // Abramowitz & Stegun, Table 5.1.
        assert!((sin_integral(1.0) - 0.946_083_070_367_183).abs() < 1e-14);
        assert!((cos_integral(1.0) - 0.337_403_922_900_968_1).abs() < 1e-14);
        assert!((sin_integral(5.0) - 1.549_931_244_944_674).abs() < 1e-14);
        assert!((cos_integral(5.0) + 0.190_029_749_656_644_1).abs() < 1e-14);
        assert!((sin_integral(2.0) - 1.605_412_976_802_695).abs() < 1e-14);
        assert!((sin_integral(1e4) - std::f64::consts::FRAC_PI_2).abs() < 1.1e-4);
    }
}

/// Generalised exponential integrals E_k(jx) = ∫₁^∞ e^{−jxt} t^{−k} dt for
/// k = 1..=k_max and x > 0, returned as a vector indexed k − 1.
///
/// Below x = 2: E₁(jx) = −Ci(x) − j(π/2 − Si(x)) and the upward recurrence
/// E_{k+1} = (e^{−z} − z·E_k)/k (errors shrink by |z|/k < 1 per step).
/// Above: one continued fraction (modified Lentz, Numerical Recipes §6.3) at
/// k₀ ≈ x, then the upward recurrence for k > k₀ and the downward one,
/// E_k = (e^{−z} − k·E_{k+1})/z, for k < k₀ — each direction is the stable
/// one (errors shrink by |z|/k resp. k/|z|).
pub(crate) fn expint_imag(k_max: usize, x: f64) -> Vec<Complex64> {
    let z = Complex64::new(0.0, x);
    let ez = (-z).exp();
    let mut out = vec![Complex64::new(0.0, 0.0); k_max];
    if k_max == 0 {
        return out;
    }
    if x < 2.0 {
        let (ci, si) = cisi(x);
        let mut e = Complex64::new(-ci, -(std::f64::consts::FRAC_PI_2 - si));
        out[0] = e;
        for (k, slot) in out.iter_mut().enumerate().skip(1) {
            e = (ez - z * e) / k as f64;
            *slot = e;
        }
        return out;
    }
    let k0 = (x.round() as usize).clamp(1, k_max);
    out[k0 - 1] = expint_imag_k(k0, x);
    for k in k0..k_max {
        out[k] = (ez - z * out[k - 1]) / k as f64;
    }
    for k in (1..k0).rev() {
        out[k - 1] = (ez - k as f64 * out[k]) / z;
    }
    out
}

/// E_k(jx) for one k ≥ 1: the continued fraction for x ≥ 2 (converging in a
/// few terms once x ≫ k), the series and recurrence below.
pub(crate) fn expint_imag_k(k: usize, x: f64) -> Complex64 {
    if x < 2.0 || k == 0 {
        let (ci, si) = cisi(x);
        let z = Complex64::new(0.0, x);
        let ez = (-z).exp();
        let mut e = Complex64::new(-ci, -(std::f64::consts::FRAC_PI_2 - si));
        for j in 1..k.max(1) {
            e = (ez - z * e) / j as f64;
        }
        return e;
    }
    let z = Complex64::new(0.0, x);
    let n = k as f64;
    let mut b = z + n;
    let mut c = Complex64::new(1.0 / 1e-300, 0.0);
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..10_000 {
        let a = -(i as f64) * (n - 1.0 + i as f64);
        b += 2.0;
        d = 1.0 / (a * d + b);
        c = b + a / c;
        let del = c * d;
        h *= del;
        if (del - 1.0).norm() < 1e-16 {
            break;
        }
    }
    h * (-z).exp()
}

#[cfg(test)]
mod expint_tests {
    use super::*;

    #[test]
    fn expint_branches_agree_and_match_quadrature() {
        // Both branches at x = 2 (just below / at the switch).
        let a = expint_imag(6, 2.0 - 1e-12);
        let b = expint_imag(6, 2.0);
        for k in 0..6 {
            assert!(
                (a[k] - b[k]).norm() < 1e-11,
                "k={} {} {}",
                k + 1,
                a[k],
                b[k]
            );
        }
        // The recurrences agree with the continued fraction term by term.
        for x in [2.0, 3.7, 25.0, 300.0] {
            let v = expint_imag(60, x);
            for k in [1usize, 2, 5, 17, 40, 60] {
                let one = expint_imag_k(k, x);
                assert!(
                    (v[k - 1] - one).norm() < 1e-12 * one.norm().max(1e-3),
                    "x={x} k={k}: {} vs {one}",
                    v[k - 1]
                );
            }
        }
        // Above the switch the continued fraction must agree with the
        // closed forms: E₁(jx) = −Ci(x) − j(π/2 − Si(x)) and the recurrence
        // E₂ = e^{−z} − z·E₁.
        for x in [2.5, 5.0, 40.0, 1e3] {
            let e1 = expint_imag_k(1, x);
            let want = Complex64::new(
                -cos_integral(x),
                -(std::f64::consts::FRAC_PI_2 - sin_integral(x)),
            );
            assert!((e1 - want).norm() < 1e-13, "x={x}: {e1} vs {want}");
            let z = Complex64::new(0.0, x);
            let e2 = expint_imag_k(2, x);
            assert!((e2 - ((-z).exp() - z * e1)).norm() < 1e-13 * (1.0 + x));
        }
    }
}

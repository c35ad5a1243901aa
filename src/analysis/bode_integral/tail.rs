//! ∫_Ω^∞ ln|S(jω)| dω in closed form from the expansion of L at infinity.

use super::*;

/// ∫_Ω^∞ ln|S(jω)| dω from the expansion of L at infinity (see module docs).
/// Returns the value and a bound on the truncation of the series in powers
/// of L (|L(jΩ)|^{m+1}·Ω/(m + 1) after m powers).
pub(super) fn tail_integral(
    l: &OpenLoop,
    omega: f64,
    r: usize,
    tau: f64,
    scale: f64,
) -> (f64, f64) {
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
pub(super) fn scaled_expansion(l: &OpenLoop, omega: f64, k_max: usize) -> Vec<f64> {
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
pub(super) fn convolve(a: &[f64], b: &[f64], k_max: usize) -> Vec<f64> {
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
pub(super) fn prune(v: &mut [f64]) {
    let big = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for x in v.iter_mut() {
        if x.abs() < 1e-16 * big {
            *x = 0.0;
        }
    }
}

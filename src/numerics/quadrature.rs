//! Adaptive Gauss–Kronrod (G7–K15) quadrature.

/// Result of an adaptive integration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadratureResult {
    /// Integral estimate (K15 on every accepted panel).
    pub value: f64,
    /// Sum of |K15 − G7| over accepted panels: a conservative error estimate.
    pub error: f64,
    /// Number of integrand evaluations.
    pub evaluations: usize,
}

const XGK: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
const WGK: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_2,
    0.140_653_259_715_525_9,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_8,
];
const WG: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

fn kronrod15<F: FnMut(f64) -> f64>(f: &mut F, a: f64, b: f64) -> (f64, f64) {
    let c = 0.5 * (a + b);
    let h = 0.5 * (b - a);
    let fc = f(c);
    let mut k = WGK[7] * fc;
    let mut g = WG[3] * fc;
    for j in 0..7 {
        let dx = h * XGK[j];
        let s = f(c - dx) + f(c + dx);
        k += WGK[j] * s;
        if j % 2 == 1 {
            g += WG[j / 2] * s;
        }
    }
    (k * h, (k - g) * h)
}

/// ∫ₐᵇ f by adaptive bisection of G7–K15 panels until the estimated error of
/// every panel is below `max(abs_tol, rel_tol·|panel|)·max(panel width / (b − a), 10⁻³)`,
/// or `max_depth` bisections are reached, or `max_evals` evaluations are
/// spent, or an interruption is requested (polled every 64 panels; the
/// remaining panels are then accepted as they are; `error` says how good the
/// result is). Intended for smooth (analytic) integrands; split
/// the interval at kinks and peaks before calling.
pub fn gauss_kronrod_adaptive<F: FnMut(f64) -> f64>(
    mut f: F,
    a: f64,
    b: f64,
    abs_tol: f64,
    rel_tol: f64,
    max_depth: u32,
) -> QuadratureResult {
    gauss_kronrod_bounded(
        &mut f,
        a,
        b,
        abs_tol,
        rel_tol,
        max_depth,
        MAX_ADAPTIVE_EVALS,
    )
}

/// Evaluations of one [`gauss_kronrod_adaptive`] call at most: an integrand
/// that never settles (rounding noise of a badly scaled model) would
/// otherwise split down to `max_depth` everywhere — 2^depth panels. A call
/// that reaches the cap returns `evaluations ≥ MAX_ADAPTIVE_EVALS`, so the
/// caller can say so.
pub const MAX_ADAPTIVE_EVALS: usize = 100_000;

/// The 15 Kronrod nodes of [a, b] in the order [`kronrod15_batch`] passes
/// them: pairs c ∓ h·x_j, then the centre.
pub(crate) fn kronrod15_nodes(a: f64, b: f64) -> [f64; 15] {
    let c = 0.5 * (a + b);
    let h = 0.5 * (b - a);
    let mut x = [c; 15];
    for j in 0..7 {
        x[2 * j] = c - h * XGK[j];
        x[2 * j + 1] = c + h * XGK[j];
    }
    x
}

/// G7–K15 on one panel [a, b] with the integrand evaluated at all 15 nodes
/// in one call (`f(nodes, values)`, e.g. a vectorised frequency response):
/// (K15 value, |K15 − G7|). The same rule as every panel of
/// [`gauss_kronrod_bounded`].
pub(crate) fn kronrod15_batch<F: FnMut(&[f64; 15], &mut [f64; 15])>(
    f: &mut F,
    a: f64,
    b: f64,
) -> (f64, f64) {
    let h = 0.5 * (b - a);
    let x = kronrod15_nodes(a, b);
    let mut y = [0.0; 15];
    f(&x, &mut y);
    let fc = y[14];
    let mut k = WGK[7] * fc;
    let mut g = WG[3] * fc;
    for j in 0..7 {
        let s = y[2 * j] + y[2 * j + 1];
        k += WGK[j] * s;
        if j % 2 == 1 {
            g += WG[j / 2] * s;
        }
    }
    (k * h, (k - g) * h)
}

/// [`gauss_kronrod_adaptive`] with a cap on the number of evaluations.
pub fn gauss_kronrod_bounded<F: FnMut(f64) -> f64>(
    mut f: F,
    a: f64,
    b: f64,
    abs_tol: f64,
    rel_tol: f64,
    max_depth: u32,
    max_evals: usize,
) -> QuadratureResult {
    let mut result = QuadratureResult {
        value: 0.0,
        error: 0.0,
        evaluations: 0,
    };
    if a == b {
        return result;
    }
    let width = b - a;
    // Explicit stack: (a, b, depth).
    let mut stack: Vec<(f64, f64, u32)> = Vec::with_capacity(64);
    stack.push((a, b, 0));
    let mut panels = 0usize;
    while let Some((lo, hi, depth)) = stack.pop() {
        panels += 1;
        // A coarse poll; an interrupted integration accepts its remaining
        // panels as they are (the caller reports the interruption).
        let stop = panels.is_multiple_of(64) && crate::numerics::interrupt::requested();
        let (value, err) = kronrod15(&mut f, lo, hi);
        result.evaluations += 15;
        let share = (hi - lo) / width;
        let allowed = abs_tol.max(rel_tol * value.abs()) * share.max(1e-3);
        if err.abs() <= allowed
            || depth >= max_depth
            || !value.is_finite()
            || result.evaluations >= max_evals
            || stop
        {
            result.value += value;
            result.error += err.abs();
        } else {
            let mid = 0.5 * (lo + hi);
            stack.push((mid, hi, depth + 1));
            stack.push((lo, mid, depth + 1));
        }
    }
    result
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

/// Gregory's rule on `f[0], f[stride], f[2·stride], …` (the length minus one
/// a multiple of `stride`, at least 8 intervals), nodes `step·stride` apart.
///
/// Why it suits ln|S| on a log grid: in t = ln ω the integrand is analytic in
/// a strip around the real axis (half-width about the damping angle of the
/// nearest pole of S), where the plain trapezoidal rule converges like
/// exp(−2π·width/h) — far faster than any fixed-order rule — and all of its
/// error sits at the two ends, which the corrections remove to O(h¹⁰).
pub(crate) fn gregory(f: &[f64], stride: usize, step: f64) -> f64 {
    gregory_with_last_terms(f, stride, step).0
}

/// [`gregory`] and the size of its last two end-correction terms (both
/// ends, in the integral's units): where the integrand is resolved at the
/// ends they shrink geometrically and bound the first term left out; where
/// it is not (a delay's oscillation near Ω at half a radian per step), they
/// stay large and say so.
pub(crate) fn gregory_with_last_terms(f: &[f64], stride: usize, step: f64) -> (f64, f64) {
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

/// Romberg's table on 2^k + 1 equispaced values (k ≥ 3, spacing `step`):
/// R(k, k) (exact for polynomials of degree 2k + 1), with |R(k,k) − R(k−1,k−1)|
/// as the error estimate: the difference from the same construction on the
/// subgrid of every other node, i.e. the error of a rule one order lower on
/// twice the spacing — conservative wherever the integrand is resolved, and
/// not fooled by an accidental agreement of two rules on the same nodes
/// (|R(k,k) − R(k,k−1)| is, on oscillating stretches). `None` for non-finite
/// values.
pub(crate) fn romberg(f: &[f64], step: f64) -> Option<QuadratureResult> {
    let n = f.len() - 1;
    debug_assert!(n.is_power_of_two() && n >= 8);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrates_smooth_and_log_singular() {
        let r = gauss_kronrod_adaptive(f64::exp, 0.0, 1.0, 1e-14, 1e-14, 30);
        assert!((r.value - (1f64.exp() - 1.0)).abs() < 1e-14);
        // ∫₀¹ ln x dx = −1 (integrable singularity at an end point).
        let r = gauss_kronrod_adaptive(f64::ln, 0.0, 1.0, 1e-12, 1e-12, 60);
        assert!((r.value + 1.0).abs() < 1e-10, "{}", r.value);
    }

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
}

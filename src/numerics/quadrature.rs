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
pub fn kronrod15_nodes(a: f64, b: f64) -> [f64; 15] {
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
pub fn kronrod15_batch<F: FnMut(&[f64; 15], &mut [f64; 15])>(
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
}

//! Sensitivity functions of a loop under negative feedback (Eqs. 2–3).

use num_complex::Complex64;

use crate::lti::OpenLoop;

/// S(jω) = 1/(1 + L(jω)) (Eq. 2), ω in rad/s.
pub fn sensitivity(l: &OpenLoop, w: f64) -> Complex64 {
    1.0 / (1.0 + l.response(w))
}

/// T(jω) = L(jω)/(1 + L(jω)) (Eq. 3), ω in rad/s. S + T = 1 (Eq. 4).
pub fn complementary_sensitivity(l: &OpenLoop, w: f64) -> Complex64 {
    let v = l.response(w);
    v / (1.0 + v)
}

/// ln|S| from L: −½·ln(1 + 2 Re L + |L|²), via ln_1p so that it keeps full
/// relative accuracy when |L| ≪ 1 (where ln|1 + L| ≈ Re L would otherwise
/// drown in the rounding of 1 + L); ln_1p is `crate::numerics::log::ln_1p`
/// (within 2 ulp of libm's, branch-free).
#[inline]
pub fn ln_sensitivity_of(l: Complex64) -> f64 {
    -0.5 * crate::numerics::log::ln_1p(2.0 * l.re + l.norm_sqr())
}

/// [`ln_sensitivity_of`] for each value of L in `l`, into `out` (same
/// length): the same values, computed in vectorisable passes.
pub fn ln_sensitivity_into(l: &[Complex64], out: &mut [f64]) {
    debug_assert_eq!(l.len(), out.len());
    let mut x = [0.0; 64];
    for (lc, oc) in l.chunks(64).zip(out.chunks_mut(64)) {
        let m = lc.len();
        for (xi, v) in x.iter_mut().zip(lc) {
            *xi = 2.0 * v.re + v.norm_sqr();
        }
        crate::numerics::log::ln_1p_into(&x[..m], &mut oc[..m]);
        for o in oc.iter_mut() {
            *o *= -0.5;
        }
    }
}

/// ln|S(jω)| (natural log; the integrand of Eq. 8), ω in rad/s.
pub fn ln_sensitivity(l: &OpenLoop, w: f64) -> f64 {
    ln_sensitivity_of(l.response(w))
}

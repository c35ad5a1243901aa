//! A branch-free ln(1 + x) for the integrand of the Bode integral,
//! ln|S| = −½·ln(1 + 2 Re L + |L|²), evaluated at every grid frequency of
//! every analysis (glibc's `log1p` was a tenth of the analysis).
//!
//! ln u by fdlibm's `__ieee754_log` (reduction to m ∈ [√½, √2) by bit
//! operations, its minimax polynomial in s = (m − 1)/(m + 1); < 1 ulp),
//! then ln(1 + x) = ln(u)·x/(u − 1) with u = fl(1 + x) (Kahan's formula:
//! the rounding of u cancels between ln u and u − 1), x itself where u
//! rounds to 1. Within 2 ulp of libm's `log1p` (itself < 1 ulp) for every
//! x > −1 whose 1 + x is a normal number (tested: 1.6 ulp at worst); other arguments
//! (x ≤ −1 + 2⁻¹⁰²², ∞, NaN) go to `f64::ln_1p`.

// fdlibm's constants, digits as published.
#![allow(clippy::excessive_precision)]

const LN2_HI: f64 = 6.931_471_803_691_238_164_90e-01;
const LN2_LO: f64 = 1.908_214_929_270_587_700_02e-10;
const LG1: f64 = 6.666_666_666_666_735_130e-01;
const LG2: f64 = 3.999_999_999_940_941_908e-01;
const LG3: f64 = 2.857_142_874_366_239_149e-01;
const LG4: f64 = 2.222_219_843_214_978_396e-01;
const LG5: f64 = 1.818_357_216_161_805_012e-01;
const LG6: f64 = 1.531_383_769_920_937_332e-01;
const LG7: f64 = 1.479_819_860_511_658_591e-01;

/// ln(1 + x), within 2 ulp of libm's (see the module documentation).
#[inline]
pub fn ln_1p(x: f64) -> f64 {
    let u = 1.0 + x;
    if !in_fast_range(u) {
        return x.ln_1p();
    }
    ln_1p_reduced(x, u)
}

/// Whether u = 1 + x is a finite normal number (NaN fails the comparison).
#[inline(always)]
fn in_fast_range(u: f64) -> bool {
    (f64::MIN_POSITIVE..=f64::MAX).contains(&u)
}

/// ln(1 + x[i]) into out[i] (same lengths): identical values to [`ln_1p`],
/// without a branch per element so that it vectorises.
pub fn ln_1p_into(x: &[f64], out: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor supports AVX2 (detected just above), the only
        // requirement of `ln_1p_into_avx2`.
        unsafe { ln_1p_into_avx2(x, out) };
        return;
    }
    ln_1p_into_lanes(x, out);
}

/// [`ln_1p_into`] compiled for AVX2 (the same operations, so the same
/// values, on four-wide vectors).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn ln_1p_into_avx2(x: &[f64], out: &mut [f64]) {
    ln_1p_into_lanes(x, out);
}

#[inline(always)]
fn ln_1p_into_lanes(x: &[f64], out: &mut [f64]) {
    debug_assert_eq!(x.len(), out.len());
    if x.iter().all(|&v| in_fast_range(1.0 + v)) {
        for (o, &v) in out.iter_mut().zip(x) {
            *o = ln_1p_reduced(v, 1.0 + v);
        }
    } else {
        for (o, &v) in out.iter_mut().zip(x) {
            *o = ln_1p(v);
        }
    }
}

/// The fast path for a normal u = fl(1 + x), branch-free.
#[inline(always)]
fn ln_1p_reduced(x: f64, u: f64) -> f64 {
    // u = m·2^k with m ∈ [√½, √2): fdlibm's reduction on the high word.
    let bits = u.to_bits();
    let hx = bits >> 32;
    // i = 2²⁰ when the mantissa is above √2 (then m is halved and k raised).
    let i = ((hx & 0x000f_ffff) + 0x95f64) & 0x10_0000;
    // k + 1023 ≥ 0: converted through the mantissa of 2⁵² (a plain integer
    // conversion has no vector instruction before AVX-512).
    let k_biased = (hx >> 20) + (i >> 20);
    let k = f64::from_bits(0x4330_0000_0000_0000 | k_biased) - (4_503_599_627_370_496.0 + 1023.0);
    let m_bits = (((hx & 0x000f_ffff) | (i ^ 0x3ff0_0000)) << 32) | (bits & 0xffff_ffff);
    let f = f64::from_bits(m_bits) - 1.0;
    let hfsq = 0.5 * f * f;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG2 + w * (LG4 + w * LG6));
    let t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)));
    let r = t2 + t1;
    let ln_u = k * LN2_HI - ((hfsq - (s * (hfsq + r) + k * LN2_LO)) - f);
    // Kahan: ln(1 + x) = ln(u)·x/(u − 1); where u = 1, ln(1 + x) = x to
    // within rounding. The select is by mask, not a branch.
    let d = u - 1.0;
    let exact = d == 0.0;
    let ratio = x / if exact { 1.0 } else { d };
    let general = ln_u * ratio;
    let mask = 0u64.wrapping_sub(exact as u64);
    f64::from_bits((x.to_bits() & mask) | (general.to_bits() & !mask))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f64, b: f64) -> f64 {
        if a == b {
            return 0.0;
        }
        (a - b).abs() / (f64::EPSILON * b.abs().max(f64::MIN_POSITIVE))
    }

    #[test]
    fn matches_std_within_two_ulp() {
        let mut worst = 0.0f64;
        let mut check = |x: f64| {
            let got = ln_1p(x);
            let want = x.ln_1p();
            worst = worst.max(ulps(got, want));
        };
        // Irregular samples over many binades, both signs of small x, and
        // x close to −1 (u small) and large (u huge).
        let mut k = 1u64;
        for _ in 0..200_000 {
            k = k
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let unit = (k >> 11) as f64 / (1u64 << 53) as f64;
            let e = -60.0 + 360.0 * unit;
            let x = 2f64.powf(e);
            check(x);
            check(-x.min(1.0 - 1e-16));
            check(unit * 4.0 - 1.0 + 1e-300);
        }
        for x in [0.0, -0.0, 1e-300, -1e-300, 1e-17, -1e-17, 1.0, -0.5, 1e300] {
            check(x);
        }
        assert!(worst <= 2.0, "worst {worst} ulp");
        // Outside the fast range: libm's values.
        assert_eq!(ln_1p(-1.0), f64::NEG_INFINITY);
        assert!(ln_1p(f64::NAN).is_nan());
        assert_eq!(ln_1p(f64::INFINITY), f64::INFINITY);
        assert!(ln_1p(-2.0).is_nan());
    }

    #[test]
    fn batch_gives_the_same_bits() {
        let xs = [
            -0.999, -0.5, -1e-9, 0.0, 1e-20, 3e-8, 0.7, 12.0, 1e10, 1e200,
        ];
        let mut out = [0.0; 10];
        ln_1p_into(&xs, &mut out);
        for (&x, &o) in xs.iter().zip(&out) {
            assert_eq!(o.to_bits(), ln_1p(x).to_bits(), "{x}");
        }
        // A batch with an argument outside the fast range.
        let mixed = [0.5, -1.0, 2.0];
        let mut out = [0.0; 3];
        ln_1p_into(&mixed, &mut out);
        assert_eq!(out[1], f64::NEG_INFINITY);
        assert_eq!(out[2].to_bits(), ln_1p(2.0).to_bits());
    }
}

//! A fast sin_cos for the delay rotation e^{−jωτ}, evaluated at every
//! frequency of every analysis (about a third of the cost of L(jω) with
//! glibc's `sin_cos`).
//!
//! Cody–Waite reduction by π/2 in two parts (fdlibm's `pio2_1`, 33 bits, and
//! its tail `pio2_1t`), exact for |x| < 2¹⁷·π/2 up to ~1e-21, then fdlibm's
//! minimax kernels on [−π/4, π/4] (< 1 ulp). Over |x| ≤ [`FAST_MAX`] the
//! result is within 2.3e-16 absolute of the exact values (tested against
//! `f64::sin_cos`); beyond it, and for non-finite x, `f64::sin_cos` is used.

// fdlibm's constants, digits as published.
#![allow(clippy::excessive_precision)]

/// Largest |x| reduced by the two-part Cody–Waite step (n < 2¹⁶ keeps n·pio2_1 exact).
pub const FAST_MAX: f64 = 1.0e5;

const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;
const PIO2_1: f64 = 1.570_796_326_734_125_614_17e0;
const PIO2_1T: f64 = 6.077_100_506_506_192_249_32e-11;
/// 1.5·2⁵²: adding and subtracting it rounds to the nearest integer.
const ROUNDER: f64 = 6_755_399_441_055_744.0;

const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// (sin x, cos x), to 2.3e-16 absolute for |x| ≤ [`FAST_MAX`].
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    // Large or non-finite (NaN fails every comparison) arguments: libm.
    if !in_fast_range(x) {
        return x.sin_cos();
    }
    sin_cos_reduced(x)
}

/// Whether [`sin_cos`] takes its fast path at x.
#[inline(always)]
fn in_fast_range(x: f64) -> bool {
    x.abs() <= FAST_MAX
}

/// sin and cos of each `x[i]` into `sin[i]`, `cos[i]` (all three the same
/// length): identical values to [`sin_cos`], computed without a branch per
/// element so that the compiler can use vector instructions.
pub fn sin_cos_into(x: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor supports AVX2 (detected just above), the only
        // requirement of `sin_cos_into_avx2`.
        unsafe { sin_cos_into_avx2(x, sin, cos) };
        return;
    }
    sin_cos_into_lanes(x, sin, cos);
}

/// [`sin_cos_into`] compiled for AVX2 (the same operations, so the same
/// values, on four-wide vectors).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sin_cos_into_avx2(x: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    sin_cos_into_lanes(x, sin, cos);
}

#[inline(always)]
fn sin_cos_into_lanes(x: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    debug_assert!(x.len() == sin.len() && x.len() == cos.len());
    if x.iter().all(|&v| in_fast_range(v)) {
        for ((&v, s), c) in x.iter().zip(sin.iter_mut()).zip(cos.iter_mut()) {
            (*s, *c) = sin_cos_reduced(v);
        }
    } else {
        for ((&v, s), c) in x.iter().zip(sin.iter_mut()).zip(cos.iter_mut()) {
            (*s, *c) = sin_cos(v);
        }
    }
}

/// The fast path for |x| ≤ [`FAST_MAX`], branch-free: the quadrant comes
/// from the low bits of the rounded x·2/π and selects and negates the
/// kernels by bit masks (a `match` on it is an unpredictable branch when x
/// sweeps a frequency grid).
#[inline(always)]
fn sin_cos_reduced(x: f64) -> (f64, f64) {
    let shifted = x * INV_PIO2 + ROUNDER;
    // ROUNDER's low mantissa bits are zero, so those of `shifted` hold n
    // modulo 4 (two's complement for negative n).
    let q = shifted.to_bits() & 3;
    let nf = shifted - ROUNDER;
    // x − n·pio2_1 is exact (n·pio2_1 has ≤ 50 bits, and the two are within a
    // factor of 2 of each other, Sterbenz); the tail term is off by ~n·1e-27.
    let r = (x - nf * PIO2_1) - nf * PIO2_1T;
    let z = r * r;
    let s = r + z * r * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    let cr = z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let c = w + (((1.0 - w) - hz) + cr);
    // Quadrant 0: (s, c); 1: (c, −s); 2: (−s, −c); 3: (−c, s).
    let swap = 0u64.wrapping_sub(q & 1);
    let (sb, cb) = (s.to_bits(), c.to_bits());
    let sin_bits = (cb & swap) | (sb & !swap);
    let cos_bits = (sb & swap) | (cb & !swap);
    let sin_sign = (q & 2) << 62;
    let cos_sign = ((q + 1) & 2) << 62;
    (
        f64::from_bits(sin_bits ^ sin_sign),
        f64::from_bits(cos_bits ^ cos_sign),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_std_to_rounding() {
        let mut worst = 0.0f64;
        let mut x = -FAST_MAX;
        // Irregular steps, so the samples do not sit on a lattice of π/2.
        let mut k = 0u64;
        while x <= FAST_MAX {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
            k = k
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            x += 0.01 + (k >> 11) as f64 / (1u64 << 53) as f64 * 0.7;
        }
        // Small arguments and near multiples of π/2.
        for m in -1000i64..=1000 {
            for d in [-1e-9, -1e-13, 0.0, 1e-13, 1e-9] {
                let x = m as f64 * std::f64::consts::FRAC_PI_2 + d;
                let (s, c) = sin_cos(x);
                let (s0, c0) = x.sin_cos();
                worst = worst.max((s - s0).abs()).max((c - c0).abs());
            }
        }
        assert!(worst <= 2.3e-16, "worst {worst:e}");
        // The batch form gives the same bits, inside and outside the fast range.
        let xs = [
            -3.0,
            -1e-300,
            0.0,
            0.7,
            2.0,
            4.0,
            1e4,
            -7.5e4,
            2e5,
            f64::NAN,
        ];
        let (mut s, mut c) = ([0.0; 10], [0.0; 10]);
        sin_cos_into(&xs, &mut s, &mut c);
        for (i, &x) in xs.iter().enumerate() {
            let (s1, c1) = sin_cos(x);
            assert_eq!(
                (s[i].to_bits(), c[i].to_bits()),
                (s1.to_bits(), c1.to_bits()),
                "{x}"
            );
        }
        sin_cos_into(&xs[..9], &mut s[..9], &mut c[..9]);
        assert_eq!(s[8], 2e5f64.sin());
        assert_eq!(sin_cos(1e300), 1e300f64.sin_cos());
        assert!(sin_cos(f64::NAN).0.is_nan());
    }
}

//! Complex arithmetic that stays finite where num-complex's does not.

use num_complex::Complex64;

/// a/b by Smith's algorithm (no overflow of |b|² for |b| up to f64::MAX).
pub(crate) fn complex_div(a: Complex64, b: Complex64) -> Complex64 {
    if b.re.abs() >= b.im.abs() {
        if b.re == 0.0 {
            return a / b;
        }
        let r = b.im / b.re;
        let t = 1.0 / (b.re + b.im * r);
        Complex64::new((a.re + a.im * r) * t, (a.im - a.re * r) * t)
    } else {
        let r = b.re / b.im;
        let t = 1.0 / (b.re * r + b.im);
        Complex64::new((a.re * r + a.im) * t, (a.im * r - a.re) * t)
    }
}

//! Fast evaluation of a loop's rational part in factored form: a gain times
//! first- and second-order real sections built from the poles and zeros.
//!
//! At s = jω a section costs two or three real operations ((|r|² − ω²) +
//! j(−2 Re r)ω for a conjugate pair r, r̄), so the whole response is about
//! one complex multiply per section — several times faster than evaluating
//! the blocks one by one, and as accurate: each section is well conditioned
//! (relative error ≲ ε/ζ for damping ζ) and the roots come from backward-stable
//! eigenvalue computations polished by Newton steps.

use num_complex::Complex64;

/// One real factor: `s − a` (linear) or `s² + b·s + c` (quadratic).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Section {
    Linear { a: f64 },
    Quadratic { b: f64, c: f64 },
}

impl Section {
    #[inline]
    fn at_jw(self, w: f64) -> Complex64 {
        match self {
            Section::Linear { a } => Complex64::new(-a, w),
            Section::Quadratic { b, c } => Complex64::new(c - w * w, b * w),
        }
    }

    #[inline]
    fn at(self, s: Complex64) -> Complex64 {
        match self {
            Section::Linear { a } => s - a,
            Section::Quadratic { b, c } => s * s + b * s + c,
        }
    }
}

/// k·Π(num sections)/Π(den sections).
#[derive(Debug, Clone, PartialEq)]
pub struct Factored {
    gain: f64,
    num: Vec<Section>,
    den: Vec<Section>,
    /// The same sections split by kind for the fast path of [`Factored::at_jw`]:
    /// quadratics as (b, c), linears as a.
    num_quad: Vec<(f64, f64)>,
    num_lin: Vec<f64>,
    den_quad: Vec<(f64, f64)>,
    den_lin: Vec<f64>,
}

/// Partial products whose squared modulus stays in [SAFE_MIN, SAFE_MAX] can
/// be formed without scaling: no overflow, no underflow, no subnormal loss of
/// precision.
const SAFE_MIN: f64 = 1e-280;
const SAFE_MAX: f64 = 1e280;

/// Π over sections at s = jω in real arithmetic, (re, im), plus a flag that
/// every partial product stayed in range (checked at every step, branch-free:
/// a product may leave the range and come back, losing precision on the way).
#[inline(always)]
fn product_jw(quad: &[(f64, f64)], lin: &[f64], w: f64, start: f64) -> (f64, f64, bool) {
    let w2 = w * w;
    let (mut re, mut im) = (start, 0.0);
    // The start (the gain) is checked too: with no sections the loop below
    // never runs, and a gain of 1e300 would overflow the final division.
    let mut ok = (SAFE_MIN..=SAFE_MAX).contains(&(start * start));
    for &(b, c) in quad {
        let (x, y) = (c - w2, b * w);
        let t = re * x - im * y;
        im = re * y + im * x;
        re = t;
        let m = re * re + im * im;
        ok &= (SAFE_MIN..=SAFE_MAX).contains(&m);
    }
    for &a in lin {
        let t = -re * a - im * w;
        im = re * w - im * a;
        re = t;
        let m = re * re + im * im;
        ok &= (SAFE_MIN..=SAFE_MAX).contains(&m);
    }
    (re, im, ok)
}

fn sections(roots: &[Complex64]) -> Vec<Section> {
    let mut out = Vec::with_capacity(roots.len());
    let mut used = vec![false; roots.len()];
    let mut lone_real: Option<f64> = None;
    for i in 0..roots.len() {
        if used[i] {
            continue;
        }
        used[i] = true;
        let r = roots[i];
        if r.im == 0.0 {
            // Two real roots make one quadratic (s − a)(s − b): half the work
            // per frequency, and no loss of accuracy (see the module doc).
            match lone_real.take() {
                Some(a) => out.push(Section::Quadratic {
                    b: -(a + r.re),
                    c: a * r.re,
                }),
                None => lone_real = Some(r.re),
            }
            continue;
        }
        // Pair with the conjugate (roots of real models come in exact pairs).
        let partner = (i + 1..roots.len()).filter(|&j| !used[j]).min_by(|&a, &b| {
            (roots[a] - r.conj())
                .norm()
                .total_cmp(&(roots[b] - r.conj()).norm())
        });
        if let Some(j) = partner {
            used[j] = true;
            let rc = roots[j];
            // (s − r)(s − r̄') with r̄' ≈ r̄: real coefficients.
            out.push(Section::Quadratic {
                b: -(r.re + rc.re),
                c: r.re * rc.re + r.im.abs() * rc.im.abs(),
            });
        } else {
            out.push(Section::Linear { a: r.re });
        }
    }
    if let Some(a) = lone_real {
        out.push(Section::Linear { a });
    }
    out
}

/// Frequencies evaluated together by [`Factored::at_jw_into`]: independent
/// chains the processor overlaps (one point's product is a chain of
/// dependent multiplies, latency-bound on its own).
const LANES: usize = 4;

/// [`product_jw`] on `LANES` frequencies at once; `ok` is and-ed with the
/// per-lane range flags.
#[inline(always)]
fn product_jw_lanes(
    quad: &[(f64, f64)],
    lin: &[f64],
    w: &[f64; LANES],
    start: f64,
    ok: &mut [bool; LANES],
) -> ([f64; LANES], [f64; LANES]) {
    let mut w2 = [0.0; LANES];
    for i in 0..LANES {
        w2[i] = w[i] * w[i];
    }
    let mut re = [start; LANES];
    let mut im = [0.0; LANES];
    let start_ok = (SAFE_MIN..=SAFE_MAX).contains(&(start * start));
    for o in ok.iter_mut() {
        *o &= start_ok;
    }
    for &(b, c) in quad {
        for i in 0..LANES {
            let (x, y) = (c - w2[i], b * w[i]);
            let t = re[i] * x - im[i] * y;
            im[i] = re[i] * y + im[i] * x;
            re[i] = t;
            let m = re[i] * re[i] + im[i] * im[i];
            ok[i] &= (SAFE_MIN..=SAFE_MAX).contains(&m);
        }
    }
    for &a in lin {
        for i in 0..LANES {
            let t = -re[i] * a - im[i] * w[i];
            im[i] = re[i] * w[i] - im[i] * a;
            re[i] = t;
            let m = re[i] * re[i] + im[i] * im[i];
            ok[i] &= (SAFE_MIN..=SAFE_MAX).contains(&m);
        }
    }
    (re, im)
}

impl Factored {
    /// From the gain (ratio of leading coefficients) and all zeros and poles.
    pub fn new(gain: f64, zeros: &[Complex64], poles: &[Complex64]) -> Self {
        let num = sections(zeros);
        let den = sections(poles);
        let split = |secs: &[Section]| {
            let mut quad = Vec::new();
            let mut lin = Vec::new();
            for s in secs {
                match *s {
                    Section::Quadratic { b, c } => quad.push((b, c)),
                    Section::Linear { a } => lin.push(a),
                }
            }
            (quad, lin)
        };
        let (num_quad, num_lin) = split(&num);
        let (den_quad, den_lin) = split(&den);
        Factored {
            gain,
            num,
            den,
            num_quad,
            num_lin,
            den_quad,
            den_lin,
        }
    }

    /// Value at s = jω.
    ///
    /// Fast path: the sections multiplied in real arithmetic without
    /// per-step rescaling and one reciprocal instead of a complex division,
    /// taken when every partial product stays in [SAFE_MIN, SAFE_MAX] (then no
    /// rounding beyond the ordinary ≲ 4ε per multiply occurs, the same as
    /// the scaled product); otherwise the scaled product below.
    #[inline]
    pub fn at_jw(&self, w: f64) -> Complex64 {
        let (nr, ni, nok) = product_jw(&self.num_quad, &self.num_lin, w, self.gain);
        let (dr, di, dok) = product_jw(&self.den_quad, &self.den_lin, w, 1.0);
        if nok && dok {
            let inv = 1.0 / (dr * dr + di * di);
            Complex64::new((nr * dr + ni * di) * inv, (ni * dr - nr * di) * inv)
        } else {
            self.at_jw_scaled(w)
        }
    }

    /// [`Factored::at_jw`] at every frequency of `w`, written to `out`
    /// (same length): the same arithmetic, identical results, about 2.5×
    /// faster per point (four frequencies at a time, on AVX2 where the
    /// processor has it).
    pub fn at_jw_into(&self, w: &[f64], out: &mut [Complex64]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor supports AVX2 (detected just above), the
            // only requirement of `at_jw_into_avx2`.
            unsafe { self.at_jw_into_avx2(w, out) };
            return;
        }
        self.at_jw_into_lanes(w, out);
    }

    /// [`Factored::at_jw_into`] compiled for AVX2: the same operations in
    /// the same order (no fused multiply-adds), so the same values, on
    /// four-wide vectors.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn at_jw_into_avx2(&self, w: &[f64], out: &mut [Complex64]) {
        self.at_jw_into_lanes(w, out);
    }

    #[inline(always)]
    fn at_jw_into_lanes(&self, w: &[f64], out: &mut [Complex64]) {
        debug_assert_eq!(w.len(), out.len());
        let mut wc = w.chunks_exact(LANES);
        let mut oc = out.chunks_exact_mut(LANES);
        for (wl, ol) in (&mut wc).zip(&mut oc) {
            let mut wa = [0.0; LANES];
            wa.copy_from_slice(wl);
            ol.copy_from_slice(&self.at_jw_lanes(&wa));
        }
        // The last few frequencies as one more group, padded with the last
        // of them (small batches, e.g. 15 quadrature nodes, stay vectorised).
        let (wr, or) = (wc.remainder(), oc.into_remainder());
        if let Some(&last) = wr.last() {
            let mut wa = [last; LANES];
            wa[..wr.len()].copy_from_slice(wr);
            or.copy_from_slice(&self.at_jw_lanes(&wa)[..wr.len()]);
        }
    }

    /// [`Factored::at_jw`] at `LANES` frequencies (the same arithmetic).
    #[inline(always)]
    fn at_jw_lanes(&self, wa: &[f64; LANES]) -> [Complex64; LANES] {
        let mut ok = [true; LANES];
        let (nr, ni) = product_jw_lanes(&self.num_quad, &self.num_lin, wa, self.gain, &mut ok);
        let (dr, di) = product_jw_lanes(&self.den_quad, &self.den_lin, wa, 1.0, &mut ok);
        let mut out = [Complex64::new(0.0, 0.0); LANES];
        for i in 0..LANES {
            let inv = 1.0 / (dr[i] * dr[i] + di[i] * di[i]);
            out[i] = Complex64::new(
                (nr[i] * dr[i] + ni[i] * di[i]) * inv,
                (ni[i] * dr[i] - nr[i] * di[i]) * inv,
            );
            if !ok[i] {
                out[i] = self.at_jw_scaled(wa[i]);
            }
        }
        out
    }

    /// The rescaling product for [`Factored::at_jw`]'s rare out-of-range
    /// case; kept out of line so the fast path stays small.
    #[cold]
    #[inline(never)]
    fn at_jw_scaled(&self, w: f64) -> Complex64 {
        self.product(|sec| sec.at_jw(w))
    }

    /// Value at complex s.
    pub fn at(&self, s: Complex64) -> Complex64 {
        self.product(|sec| sec.at(s))
    }

    #[inline]
    fn product<F: Fn(Section) -> Complex64>(&self, f: F) -> Complex64 {
        // Numerator and denominator each kept in range by powers of two
        // (exact), their exponents accumulated separately: neither
        // overflows even when a section value or the gain is near 1e300.
        let mut n = Complex64::new(self.gain, 0.0);
        let mut d = Complex64::new(1.0, 0.0);
        let (mut en, mut ed) = (0i32, 0i32);
        let len = self.num.len().max(self.den.len());
        for i in 0..len {
            if let Some(&s) = self.num.get(i) {
                n = rescale(n * rescale(f(s), &mut en), &mut en);
            }
            if let Some(&s) = self.den.get(i) {
                d = rescale(d * rescale(f(s), &mut ed), &mut ed);
            }
        }
        let q = complex_div(n, d);
        scale_by_power_of_two(q, en - ed)
    }
}

/// `v`·2^{−k} with k chosen so max(|re|, |im|) is of order one, k added to
/// `e`; unchanged when already within [2^−400, 2^400] or zero.
#[inline]
fn rescale(v: Complex64, e: &mut i32) -> Complex64 {
    let m = v.re.abs().max(v.im.abs());
    if m == 0.0 || !m.is_finite() || (1e-120..=1e120).contains(&m) {
        return v;
    }
    let k = m.log2().round() as i32;
    *e += k;
    scale_by_power_of_two(v, -k)
}

/// v·2^k (exact unless the result leaves the f64 range).
fn scale_by_power_of_two(v: Complex64, k: i32) -> Complex64 {
    let mut v = v;
    let mut k = k;
    while k > 1000 {
        v *= 2f64.powi(1000);
        k -= 1000;
    }
    while k < -1000 {
        v *= 2f64.powi(-1000);
        k += 1000;
    }
    v * 2f64.powi(k)
}

pub(crate) use crate::numerics::complex_div;

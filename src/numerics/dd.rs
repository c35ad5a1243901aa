//! Double-double arithmetic (about 106 significant bits) for the few places
//! where binary64 cannot decide a question the data does decide: the
//! eigenvalues of a nearly defective cluster of a state matrix, whose
//! binary64 values carry errors of order √(ε·‖A‖²) (Higham, *Accuracy and
//! Stability of Numerical Algorithms*, 2nd ed., §1.10; error-free
//! transformations after Dekker 1971 and Knuth, TAOCP vol. 2, §4.2.2).
//!
//! A [`Dd`] is an unevaluated sum hi + lo with |lo| ≤ ulp(hi)/2. Products
//! use `f64::mul_add` for the exact rounding error of a product (a fused
//! multiply-add, in hardware or correctly rounded in software).

use num_complex::Complex64;

/// hi + lo, |lo| ≤ ulp(hi)/2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dd {
    pub hi: f64,
    pub lo: f64,
}

/// s + e = a + b exactly, s = fl(a + b) (Knuth's two-sum).
#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

/// s + e = a + b exactly when |a| ≥ |b| (Dekker's fast two-sum).
#[inline]
fn quick_two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    (s, b - (s - a))
}

/// p + e = a·b exactly, p = fl(a·b).
#[inline]
fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, a.mul_add(b, -p))
}

impl Dd {
    pub fn new(x: f64) -> Dd {
        Dd { hi: x, lo: 0.0 }
    }

    #[inline]
    fn renormalised(hi: f64, lo: f64) -> Dd {
        let (hi, lo) = quick_two_sum(hi, lo);
        Dd { hi, lo }
    }

    #[inline]
    pub fn add(self, o: Dd) -> Dd {
        let (s, e) = two_sum(self.hi, o.hi);
        let (t, f) = two_sum(self.lo, o.lo);
        let (s, e) = quick_two_sum(s, e + t);
        Dd::renormalised(s, e + f)
    }

    #[inline]
    pub fn neg(self) -> Dd {
        Dd {
            hi: -self.hi,
            lo: -self.lo,
        }
    }

    #[inline]
    pub fn sub(self, o: Dd) -> Dd {
        self.add(o.neg())
    }

    #[inline]
    pub fn mul(self, o: Dd) -> Dd {
        let (p, e) = two_prod(self.hi, o.hi);
        Dd::renormalised(p, e + (self.hi * o.lo + self.lo * o.hi))
    }

    /// self/o to double-double accuracy (two correction steps).
    pub fn div(self, o: Dd) -> Dd {
        let q1 = self.hi / o.hi;
        let r = self.sub(o.mul(Dd::new(q1)));
        let q2 = r.hi / o.hi;
        let r = r.sub(o.mul(Dd::new(q2)));
        let q3 = r.hi / o.hi;
        let (q1, q2) = quick_two_sum(q1, q2);
        Dd { hi: q1, lo: q2 }.add(Dd::new(q3))
    }

    /// ·2^k, exact (k small enough that nothing leaves the range).
    pub fn scale(self, k: i32) -> Dd {
        let f = 2f64.powi(k);
        Dd {
            hi: self.hi * f,
            lo: self.lo * f,
        }
    }
}

/// A complex double-double.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cdd {
    pub re: Dd,
    pub im: Dd,
}

impl Cdd {
    pub fn from_c64(z: Complex64) -> Cdd {
        Cdd {
            re: Dd::new(z.re),
            im: Dd::new(z.im),
        }
    }

    /// The nearest binary64 complex.
    pub fn to_c64(self) -> Complex64 {
        Complex64::new(self.re.hi + self.re.lo, self.im.hi + self.im.lo)
    }

    #[inline]
    pub fn add(self, o: Cdd) -> Cdd {
        Cdd {
            re: self.re.add(o.re),
            im: self.im.add(o.im),
        }
    }

    #[inline]
    pub fn sub(self, o: Cdd) -> Cdd {
        Cdd {
            re: self.re.sub(o.re),
            im: self.im.sub(o.im),
        }
    }

    #[inline]
    pub fn mul(self, o: Cdd) -> Cdd {
        Cdd {
            re: self.re.mul(o.re).sub(self.im.mul(o.im)),
            im: self.re.mul(o.im).add(self.im.mul(o.re)),
        }
    }

    /// max(|re|, |im|) of the leading parts.
    pub fn size(self) -> f64 {
        self.re.hi.abs().max(self.im.hi.abs())
    }

    /// ·2^k, exact.
    pub fn scale(self, k: i32) -> Cdd {
        Cdd {
            re: self.re.scale(k),
            im: self.im.scale(k),
        }
    }

    /// self/o (o ≠ 0), o first scaled to order one so that |o|² neither
    /// over- nor underflows.
    pub fn div(self, o: Cdd) -> Cdd {
        let k = o.size().log2().round() as i32;
        let o = o.scale(-k);
        let d = o.re.mul(o.re).add(o.im.mul(o.im));
        let num = Cdd {
            re: self.re.mul(o.re).add(self.im.mul(o.im)),
            im: self.im.mul(o.re).sub(self.re.mul(o.im)),
        };
        Cdd {
            re: num.re.div(d),
            im: num.im.div(d),
        }
        .scale(-k)
    }
}

/// det(z·I − A) in double-double arithmetic by Gaussian elimination with
/// partial pivoting, z = c + δ (c real part of the point's centre, δ the
/// offset: both binary64, their sum formed exactly). Returned as
/// (mantissa, exponent): the determinant is mantissa·2^exponent, so it
/// neither overflows nor underflows at order 200. `a` is row-major n×n.
///
/// The computed value is the exact determinant of a matrix within about
/// n·2⁻¹⁰⁴·‖A‖ of z·I − A (backward stability of elimination, in the
/// double-double unit roundoff). `None` if an entry is not finite.
pub fn shifted_determinant(
    a: &[f64],
    n: usize,
    c: Complex64,
    delta: Complex64,
) -> Option<(Complex64, i32)> {
    let z = Cdd::from_c64(c).add(Cdd::from_c64(delta));
    let mut m: Vec<Cdd> = (0..n * n)
        .map(|k| {
            let v = Cdd::from_c64(Complex64::new(-a[k], 0.0));
            if k / n == k % n {
                v.add(z)
            } else {
                v
            }
        })
        .collect();
    if m.iter().any(|v| !v.size().is_finite()) {
        return None;
    }
    let mut det = Cdd::from_c64(Complex64::new(1.0, 0.0));
    let mut exp = 0i32;
    for k in 0..n {
        let p = (k..n)
            .max_by(|&i, &j| m[i * n + k].size().total_cmp(&m[j * n + k].size()))
            .unwrap_or(k);
        if m[p * n + k].size() == 0.0 {
            return Some((Complex64::new(0.0, 0.0), 0));
        }
        if p != k {
            for j in 0..n {
                m.swap(k * n + j, p * n + j);
            }
            det = Cdd {
                re: det.re.neg(),
                im: det.im.neg(),
            };
        }
        let pivot = m[k * n + k];
        for i in k + 1..n {
            let f = m[i * n + k].div(pivot);
            if f.size() == 0.0 {
                continue;
            }
            for j in k + 1..n {
                let v = m[k * n + j];
                m[i * n + j] = m[i * n + j].sub(f.mul(v));
            }
        }
        det = det.mul(pivot);
        // Keep the running product of order one.
        let s = det.size();
        if s != 0.0 && !(1e-100..=1e100).contains(&s) {
            let e = s.log2().round() as i32;
            det = det.scale(-e);
            exp += e;
        }
    }
    Some((det.to_c64(), exp))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_and_quotients_keep_106_bits() {
        // (1 + 2⁻⁶⁰)² = 1 + 2⁻⁵⁹ + 2⁻¹²⁰: binary64 loses both small terms.
        let x = Dd::new(1.0).add(Dd::new(2f64.powi(-60)));
        let sq = x.mul(x);
        assert_eq!(sq.hi, 1.0);
        assert_eq!(sq.lo, 2f64.powi(-59));
        // (1/3)·3 = 1 to double-double accuracy.
        let third = Dd::new(1.0).div(Dd::new(3.0));
        let back = third.mul(Dd::new(3.0)).sub(Dd::new(1.0));
        assert!(back.hi.abs() < 1e-31, "{back:?}");
    }

    #[test]
    fn complex_division_survives_extreme_scales() {
        let a = Cdd::from_c64(Complex64::new(3.0, 4.0));
        for s in [1e-300, 1.0, 1e300] {
            let b = Cdd::from_c64(Complex64::new(1.0 * s, 2.0 * s));
            let q = a.div(b).to_c64();
            let want = Complex64::new(11.0 / 5.0 / s, -2.0 / 5.0 / s);
            assert!(
                (q - want).norm() / want.norm() < 1e-15,
                "{s}: {q} vs {want}"
            );
        }
    }

    #[test]
    fn determinant_resolves_what_binary64_cannot() {
        // det((1 + 2⁻⁶⁰)·I − A) for A = diag(1, 3) is 2⁻⁶⁰·(2⁻⁶⁰ − 2): the
        // point 1 + 2⁻⁶⁰ is not even representable in binary64.
        let d = 2f64.powi(-60);
        let a = [1.0, 0.0, 0.0, 3.0];
        let (m, e) =
            shifted_determinant(&a, 2, Complex64::new(1.0, 0.0), Complex64::new(d, 0.0)).unwrap();
        let got = m * 2f64.powi(e);
        let want = d * (d - 2.0);
        assert!(((got - want) / want).norm() < 1e-15, "{got} vs {want}");
        // A non-diagonal case with pivoting: [[0, 1], [1, 0]], det(zI − A) = z² − 1.
        let (m, e) = shifted_determinant(
            &[0.0, 1.0, 1.0, 0.0],
            2,
            Complex64::new(1.0, 0.0),
            Complex64::new(d, 0.0),
        )
        .unwrap();
        let got = m * 2f64.powi(e);
        let want = d * (2.0 + d);
        assert!(((got - want) / want).norm() < 1e-15, "{got} vs {want}");
    }
}

//! Real polynomials in descending coefficient order (MATLAB / python-control
//! convention): `[a0, a1, …, an]` is a0·sⁿ + a1·sⁿ⁻¹ + … + an.

use num_complex::Complex64;

use crate::error::Result;
use crate::numerics::polyroots::{root_model, RootModel};

/// A real polynomial, descending coefficients, leading coefficient non-zero
/// (the zero polynomial is `[0.0]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Poly {
    coeffs: Vec<f64>,
}

impl Poly {
    /// From descending coefficients; leading zeros are trimmed.
    pub fn new(coeffs: &[f64]) -> Self {
        let first = coeffs.iter().position(|&c| c != 0.0);
        match first {
            Some(i) => Poly {
                coeffs: coeffs[i..].to_vec(),
            },
            None => Poly { coeffs: vec![0.0] },
        }
    }

    /// The constant polynomial `c`.
    pub fn constant(c: f64) -> Self {
        Poly { coeffs: vec![c] }
    }

    /// Monic polynomial with the given roots. Complex roots must come in
    /// conjugate pairs (the imaginary parts of the coefficients are dropped).
    pub fn from_roots(roots: &[Complex64]) -> Self {
        let mut c = vec![Complex64::new(1.0, 0.0)];
        for &r in roots {
            let mut next = vec![Complex64::new(0.0, 0.0); c.len() + 1];
            for (i, &ci) in c.iter().enumerate() {
                next[i] += ci;
                next[i + 1] -= ci * r;
            }
            c = next;
        }
        Poly::new(&c.iter().map(|z| z.re).collect::<Vec<_>>())
    }

    /// Descending coefficients.
    pub fn coeffs(&self) -> &[f64] {
        &self.coeffs
    }

    /// Degree (0 for constants, including the zero polynomial).
    pub fn degree(&self) -> usize {
        self.coeffs.len() - 1
    }

    /// Whether this is the zero polynomial.
    pub fn is_zero(&self) -> bool {
        self.coeffs.len() == 1 && self.coeffs[0] == 0.0
    }

    /// Leading coefficient.
    pub fn leading(&self) -> f64 {
        self.coeffs[0]
    }

    /// Value at complex `s` by Horner's rule.
    pub fn eval(&self, s: Complex64) -> Complex64 {
        let mut acc = Complex64::new(0.0, 0.0);
        for &c in &self.coeffs {
            acc = acc * s + c;
        }
        acc
    }

    /// Value of the *reversed* polynomial at `z`: Σ aₖ zᵏ = sⁿ·p(1/s)/… with
    /// z = 1/s. Used to evaluate ratios at large |s| without overflow.
    pub fn eval_reversed(&self, z: Complex64) -> Complex64 {
        let mut acc = Complex64::new(0.0, 0.0);
        for &c in self.coeffs.iter().rev() {
            acc = acc * z + c;
        }
        acc
    }

    /// (p(s), p'(s)).
    pub fn eval_with_derivative(&self, s: Complex64) -> (Complex64, Complex64) {
        let mut p = Complex64::new(0.0, 0.0);
        let mut dp = Complex64::new(0.0, 0.0);
        for &c in &self.coeffs {
            dp = dp * s + p;
            p = p * s + c;
        }
        (p, dp)
    }

    /// Product self·other.
    pub fn mul(&self, other: &Poly) -> Poly {
        let mut out = vec![0.0; self.coeffs.len() + other.coeffs.len() - 1];
        for (i, &a) in self.coeffs.iter().enumerate() {
            for (j, &b) in other.coeffs.iter().enumerate() {
                out[i + j] += a * b;
            }
        }
        Poly::new(&out)
    }

    /// Sum self + other (leading zeros trimmed).
    pub fn add(&self, other: &Poly) -> Poly {
        let n = self.coeffs.len().max(other.coeffs.len());
        let mut out = vec![0.0; n];
        for (i, &a) in self.coeffs.iter().rev().enumerate() {
            out[n - 1 - i] += a;
        }
        for (i, &b) in other.coeffs.iter().rev().enumerate() {
            out[n - 1 - i] += b;
        }
        Poly::new(&out)
    }

    /// Every coefficient times `k`.
    pub fn scale(&self, k: f64) -> Poly {
        Poly::new(&self.coeffs.iter().map(|c| c * k).collect::<Vec<_>>())
    }

    /// Roots, each repeated by its multiplicity, complex ones in exact
    /// conjugate pairs; zero roots split off exactly. See
    /// `crate::numerics::polyroots`: Newton-polygon scaling, eigenvalues of
    /// the balanced companion matrix (bounded balancing and QR), Newton
    /// polish, and multiple roots recognised when the rebuilt polynomial
    /// matches the coefficients within rounding. Always terminates; errors
    /// only on a root beyond the f64 range or a QR iteration at its cap.
    pub fn roots(&self) -> Result<Vec<Complex64>> {
        Ok(self.root_model()?.roots)
    }

    /// [`Poly::roots`] with the backward error of the chosen roots.
    pub(crate) fn root_model(&self) -> Result<RootModel> {
        if self.is_zero() {
            return Ok(RootModel {
                roots: Vec::new(),
                backward_error: 0.0,
                verified: true,
                clustered: false,
            });
        }
        root_model(&self.coeffs)
    }
}

/// Descending coefficients of the Padé approximant of e^{−sτ}: (num, den).
///
/// Only for time-domain use and for cross-checking the exact Nyquist test;
/// frequency responses in waterbed evaluate delays exactly.
pub fn pade_delay(tau: f64, order: usize) -> (Poly, Poly) {
    // den_k = (2n−k)! n! / ((2n)! k! (n−k)!) τᵏ, num_k = (−1)ᵏ den_k (ascending).
    let n = order;
    let mut den_asc = vec![1.0; n + 1];
    for k in 1..=n {
        den_asc[k] =
            den_asc[k - 1] * tau * (n - k + 1) as f64 / (k as f64 * (2 * n - k + 1) as f64);
    }
    let num_asc: Vec<f64> = den_asc
        .iter()
        .enumerate()
        .map(|(k, &d)| if k % 2 == 1 { -d } else { d })
        .collect();
    let rev = |v: Vec<f64>| Poly::new(&v.into_iter().rev().collect::<Vec<_>>());
    (rev(num_asc), rev(den_asc))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trims_leading_zeros_and_evaluates() {
        let p = Poly::new(&[0.0, 0.0, 1.0, 2.0, 3.0]);
        assert_eq!(p.degree(), 2);
        let v = p.eval(Complex64::new(2.0, 0.0));
        assert_eq!(v, Complex64::new(11.0, 0.0));
    }

    #[test]
    fn roots_of_wilkinson_like_polynomial() {
        let want: Vec<Complex64> = (1..=10).map(|k| Complex64::new(-(k as f64), 0.0)).collect();
        let p = Poly::from_roots(&want);
        let mut got = p.roots().unwrap();
        got.sort_by(|a, b| b.re.total_cmp(&a.re));
        for (g, w) in got.iter().zip(want.iter()) {
            assert!((g - w).norm() < 1e-8 * w.norm(), "{g} vs {w}");
        }
    }

    #[test]
    fn conjugate_roots_and_zero_roots() {
        let p = Poly::new(&[1.0, 2.0, 5.0, 0.0]);
        let r = p.roots().unwrap();
        assert_eq!(r.len(), 3);
        assert!(r.contains(&Complex64::new(0.0, 0.0)));
        assert!(r
            .iter()
            .any(|z| (z - Complex64::new(-1.0, 2.0)).norm() < 1e-14));
        assert!(r
            .iter()
            .any(|z| (z - Complex64::new(-1.0, -2.0)).norm() < 1e-14));
    }

    #[test]
    fn pade_matches_delay_at_low_frequency() {
        let (n, d) = pade_delay(0.1, 6);
        let s = Complex64::new(0.0, 3.0);
        let exact = (-s * 0.1).exp();
        assert!((n.eval(s) / d.eval(s) - exact).norm() < 1e-12);
    }
}

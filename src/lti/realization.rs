//! State-space realizations of the rational part of blocks in series, for
//! time-domain simulation.
//!
//! Poles and zeros of factored blocks (zpk, and tf whose roots reproduce
//! them) are pooled and realized as a cascade of first- and second-order
//! sections, each scaled so that its matrix entries are of the order of its
//! natural frequency (a companion matrix of the whole product would carry
//! coefficients spanning hundreds of decades at order 200). State-space
//! blocks keep their own (balanced Hessenberg) realization; transfer
//! functions whose roots do not reproduce them are realized from their
//! coefficients. Delays are not part of a realization: the caller sums
//! them.

use nalgebra::{DMatrix, DVector};
use num_complex::Complex64;

use super::block::Block;
use super::poly::Poly;
use crate::error::{Error, Result};

/// SISO realization ẋ = A x + B u, y = C x + D u (seconds, the blocks'
/// units).
#[derive(Debug, Clone, PartialEq)]
pub struct Realization {
    /// n×n state matrix.
    pub a: DMatrix<f64>,
    /// Input vector (n).
    pub b: DVector<f64>,
    /// Output vector (n).
    pub c: DVector<f64>,
    /// Feedthrough.
    pub d: f64,
}

impl Realization {
    /// The static gain `d` (no states).
    pub fn gain(d: f64) -> Self {
        Realization {
            a: DMatrix::zeros(0, 0),
            b: DVector::zeros(0),
            c: DVector::zeros(0),
            d,
        }
    }

    /// Number of states.
    pub fn order(&self) -> usize {
        self.b.len()
    }

    /// `self` followed by `next` (u → self → next → y).
    pub fn then(&self, next: &Realization) -> Realization {
        let (n1, n2) = (self.order(), next.order());
        let mut a = DMatrix::zeros(n1 + n2, n1 + n2);
        a.view_mut((0, 0), (n1, n1)).copy_from(&self.a);
        a.view_mut((n1, n1), (n2, n2)).copy_from(&next.a);
        // x₂' = A₂x₂ + B₂(C₁x₁ + D₁u).
        a.view_mut((n1, 0), (n2, n1))
            .copy_from(&(&next.b * self.c.transpose()));
        let mut b = DVector::zeros(n1 + n2);
        b.rows_mut(0, n1).copy_from(&self.b);
        b.rows_mut(n1, n2).copy_from(&(&next.b * self.d));
        let mut c = DVector::zeros(n1 + n2);
        c.rows_mut(0, n1).copy_from(&(&self.c * next.d));
        c.rows_mut(n1, n2).copy_from(&next.c);
        Realization {
            a,
            b,
            c,
            d: self.d * next.d,
        }
    }

    /// C(sI − A)⁻¹B + D at complex `s` (LU; for tests and checks, not for
    /// the hot frequency loops).
    pub fn eval(&self, s: Complex64) -> Complex64 {
        let n = self.order();
        if n == 0 {
            return Complex64::new(self.d, 0.0);
        }
        let m = DMatrix::from_fn(n, n, |i, j| {
            let diag = if i == j { s } else { Complex64::new(0.0, 0.0) };
            diag - Complex64::new(self.a[(i, j)], 0.0)
        });
        let rhs = DVector::from_fn(n, |i, _| Complex64::new(self.b[i], 0.0));
        match m.lu().solve(&rhs) {
            Some(x) => {
                let cx: Complex64 = (0..n).map(|i| x[i] * self.c[i]).sum();
                cx + self.d
            }
            None => Complex64::new(f64::INFINITY, 0.0),
        }
    }
}

/// The rational part of `blocks` in series, realized as described in the
/// module documentation. Errors (`blocks`) when the pooled factored blocks
/// have more zeros than poles or a transfer function realized from its
/// coefficients is improper.
pub fn realize_series(blocks: &[Block]) -> Result<Realization> {
    let mut zeros = Vec::new();
    let mut poles = Vec::new();
    let mut gain = 1.0;
    let mut out = Realization::gain(1.0);
    for (i, b) in blocks.iter().enumerate() {
        match b {
            Block::Delay(_) => {}
            Block::Ss(ss) => {
                let (a, bb, c, d) = ss.realization();
                out = out.then(&Realization { a, b: bb, c, d });
            }
            _ if b.factorable() => {
                let (num, den) = b.rational();
                gain *= num.leading() / den.leading();
                zeros.extend_from_slice(b.zeros());
                poles.extend_from_slice(b.poles());
            }
            _ => {
                let (num, den) = b.rational();
                out = out
                    .then(&companion(&num, &den).map_err(|e| e.within(&format!("blocks[{i}]")))?);
            }
        }
    }
    if zeros.len() > poles.len() {
        return Err(Error::invalid(
            "blocks",
            format!(
                "the rational part has {} zeros and {} poles; a time response needs a proper \
                 controller and a proper plant",
                zeros.len(),
                poles.len()
            ),
        ));
    }
    let sections = cascade(&zeros, &poles, gain)?;
    Ok(sections.then(&out))
}

/// Controllable companion realization of num/den (proper), its state
/// scaled by powers of the largest root magnitude bound.
fn companion(num: &Poly, den: &Poly) -> Result<Realization> {
    let n = den.degree();
    if num.degree() > n {
        return Err(Error::invalid(
            "tf",
            "improper transfer function: a time response needs a proper block",
        ));
    }
    let lead = den.leading();
    let a_coef: Vec<f64> = den.coeffs()[1..].iter().map(|c| c / lead).collect();
    let mut b_coef = vec![0.0; n + 1];
    let off = n - num.degree();
    for (k, c) in num.coeffs().iter().enumerate() {
        b_coef[off + k] = c / lead;
    }
    let d = b_coef[0];
    // y = Σ (b_{k} − d a_{k}) s^{n−k} X: the companion's output row.
    let mut real = Realization {
        a: DMatrix::zeros(n, n),
        b: DVector::zeros(n),
        c: DVector::zeros(n),
        d,
    };
    for j in 0..n {
        // State x_j = s^j X; ẋ_{n−1} = −Σ a_k x_{n−k} + u.
        if j + 1 < n {
            real.a[(j, j + 1)] = 1.0;
        }
        real.a[(n - 1, j)] = -a_coef[n - 1 - j];
        real.c[j] = b_coef[n - j] - d * a_coef[n - 1 - j];
    }
    if n > 0 {
        real.b[n - 1] = 1.0;
    }
    Ok(real)
}

/// A second- or first-order factor s² + a₁s + a₀ (or s + a₀).
#[derive(Debug, Clone, Copy)]
enum Factor {
    Linear(f64),
    Quadratic(f64, f64),
}

/// Real factors of the roots: conjugate pairs (imaginary part > 0 taken
/// with its conjugate) and real roots paired into quadratics, one linear
/// factor left when the real roots are odd in number.
fn factors(roots: &[Complex64]) -> Result<Vec<Factor>> {
    let mut out = Vec::new();
    let mut reals = Vec::new();
    let (mut upper, mut lower) = (0usize, 0usize);
    for r in roots {
        if r.im > 0.0 {
            upper += 1;
            out.push(Factor::Quadratic(-2.0 * r.re, r.norm_sqr()));
        } else if r.im < 0.0 {
            lower += 1;
        } else {
            reals.push(r.re);
        }
    }
    if upper != lower {
        return Err(Error::invalid(
            "blocks",
            "complex roots without their conjugates: not a real system",
        ));
    }
    reals.sort_by(|a, b| a.total_cmp(b));
    let mut pairs = reals.chunks_exact(2);
    for p in pairs.by_ref() {
        out.push(Factor::Quadratic(-(p[0] + p[1]), p[0] * p[1]));
    }
    if let [r] = pairs.remainder() {
        out.push(Factor::Linear(-r));
    }
    Ok(out)
}

/// The cascade realization of gain·Π(s − zᵢ)/Π(s − pᵢ): numerator factors
/// attached to denominator factors of at least their degree, the gain
/// spread evenly over the sections (its sign on the first).
fn cascade(zeros: &[Complex64], poles: &[Complex64], gain: f64) -> Result<Realization> {
    let den = factors(poles)?;
    let mut num = factors(zeros)?;
    let mut assigned: Vec<Option<Factor>> = vec![None; den.len()];
    // Quadratic numerators to quadratic denominators, the linear one to the
    // linear denominator when there is one, else to a free quadratic.
    num.sort_by_key(|f| matches!(f, Factor::Linear(_)));
    for f in num {
        let fits = |d: &Factor, slot: &Option<Factor>| {
            slot.is_none()
                && match (f, d) {
                    (Factor::Quadratic(..), Factor::Quadratic(..)) => true,
                    (Factor::Linear(_), _) => true,
                    (Factor::Quadratic(..), Factor::Linear(_)) => false,
                }
        };
        let slot = den
            .iter()
            .zip(&assigned)
            .enumerate()
            .filter(|(_, (d, s))| fits(d, s))
            .map(|(i, (d, _))| (i, matches!(d, Factor::Quadratic(..))))
            // A linear numerator prefers the linear denominator.
            .min_by_key(|&(_, quadratic)| quadratic)
            .map(|(i, _)| i)
            .ok_or_else(|| {
                Error::invalid("blocks", "more zeros than poles: not a proper system")
            })?;
        assigned[slot] = Some(f);
    }
    let count = den.len().max(1) as i32;
    let per = gain.abs().powf(1.0 / f64::from(count));
    let mut out = Realization::gain(if den.is_empty() { gain } else { 1.0 });
    for (i, (d, n)) in den.iter().zip(&assigned).enumerate() {
        let k = if i == 0 { per.copysign(gain) } else { per };
        out = out.then(&section(*d, *n, k));
    }
    Ok(out)
}

/// k·n(s)/d(s) for one factor d and an optional numerator factor n of at
/// most its degree; a quadratic's state is scaled by ω₀ = √|a₀| so that A
/// has entries of order ω₀.
fn section(d: Factor, n: Option<Factor>, k: f64) -> Realization {
    match d {
        Factor::Linear(a0) => {
            let (b1, b0) = match n {
                Some(Factor::Linear(z0)) => (1.0, z0),
                _ => (0.0, 1.0),
            };
            Realization {
                a: DMatrix::from_element(1, 1, -a0),
                b: DVector::from_element(1, 1.0),
                c: DVector::from_element(1, k * (b0 - b1 * a0)),
                d: k * b1,
            }
        }
        Factor::Quadratic(a1, a0) => {
            let (b2, b1, b0) = match n {
                Some(Factor::Quadratic(z1, z0)) => (1.0, z1, z0),
                Some(Factor::Linear(z0)) => (0.0, 1.0, z0),
                None => (0.0, 0.0, 1.0),
            };
            // Companion x₁' = x₂, x₂' = −a₀x₁ − a₁x₂ + u with x₁ scaled:
            // z₁ = ω₀x₁.
            let w0 = if a0 != 0.0 { a0.abs().sqrt() } else { 1.0 };
            let c1 = b0 - b2 * a0;
            let c2 = b1 - b2 * a1;
            Realization {
                a: DMatrix::from_row_slice(2, 2, &[0.0, w0, -a0 / w0, -a1]),
                b: DVector::from_row_slice(&[0.0, 1.0]),
                c: DVector::from_row_slice(&[k * c1 / w0, k * c2]),
                d: k * b2,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lti::{jw, BlockSpec, LoopSpec};

    fn blocks(json: &str) -> Vec<Block> {
        let spec: LoopSpec = serde_json::from_str(json).expect("spec");
        spec.blocks
            .iter()
            .map(|b: &BlockSpec| b.to_block().expect("block"))
            .collect()
    }

    fn assert_matches(blocks: &[Block], tol: f64) {
        let r = realize_series(blocks).expect("realization");
        for w in [1e-2, 0.3, 1.0, 7.0, 55.0, 400.0] {
            let s = jw(w);
            let want: Complex64 = blocks
                .iter()
                .filter(|b| b.delay() == 0.0)
                .map(|b| b.eval(s))
                .product();
            let got = r.eval(s);
            assert!(
                (got - want).norm() <= tol * want.norm(),
                "ω {w}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn sections_reproduce_pooled_zpk_and_tf_blocks() {
        // An improper zero block is fine once pooled with the plant's poles.
        assert_matches(
            &blocks(
                r#"{"blocks": [{"tf": {"num": [2, 3], "den": [1]}},
                    {"zpk": {"zeros": [[-1, 2], [-1, -2], [-5, 0]],
                             "poles": [[3, 0], [-0.5, 4], [-0.5, -4], [-20, 0], [0, 0]],
                             "gain": 40}},
                    {"delay": 0.02}]}"#,
            ),
            1e-12,
        );
    }

    #[test]
    fn state_space_and_companion_blocks_in_series() {
        assert_matches(
            &blocks(
                r#"{"blocks": [{"ss": {"a": [[-1, 2], [-3, -4]], "b": [[1], [0]],
                                        "c": [[0, 1]], "d": [[0.5]]}},
                    {"tf": {"num": [1, 2], "den": [1, 3, 5]}}]}"#,
            ),
            1e-12,
        );
    }

    #[test]
    fn companion_is_the_transfer_function() {
        let r = companion(
            &Poly::new(&[2.0, 1.0, 3.0]),
            &Poly::new(&[4.0, 1.0, 2.0, 8.0]),
        )
        .expect("proper");
        for w in [0.1, 1.0, 10.0] {
            let s = jw(w);
            let want = (s * s * 2.0 + s + 3.0) / (s * s * s * 4.0 + s * s + s * 2.0 + 8.0);
            assert!((r.eval(s) - want).norm() < 1e-13 * want.norm());
        }
        assert!(companion(&Poly::new(&[1.0, 0.0]), &Poly::new(&[1.0])).is_err());
    }

    #[test]
    fn more_zeros_than_poles_is_refused_naming_blocks() {
        let e = realize_series(&blocks(
            r#"{"blocks": [{"tf": {"num": [1, 1], "den": [1]}}]}"#,
        ))
        .expect_err("improper");
        assert!(e.to_string().contains("blocks"), "{e}");
    }
}

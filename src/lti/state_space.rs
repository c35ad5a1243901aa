//! SISO state-space model ẋ = Ax + Bu, y = Cx + Du.

use nalgebra::{DMatrix, DVector};
use num_complex::Complex64;

use super::block::{check_finite, MAX_ORDER};
use super::factored::complex_div;
use super::poly::Poly;
use crate::error::{Error, Result};

/// SISO state space, evaluated as C(sI − A)⁻¹B + D through the Hessenberg
/// form computed once: each frequency costs one O(n²) Hessenberg solve
/// instead of an O(n³) factorisation.
///
/// The Hessenberg form is taken of the normalised, balanced matrix
/// A = u·D·(Q·H·Qᵀ)·D⁻¹ (u and D powers of two, so exact): entries up to
/// f64::MAX neither overflow the Householder norms nor spoil the solve.
#[derive(Debug, Clone)]
pub struct StateSpace {
    /// Power of two near max|Aᵢⱼ|: H is of order one, s is divided by it.
    unit: f64,
    h: DMatrix<f64>,
    bq: DVector<f64>,
    cq: DVector<f64>,
    d: f64,
    poles: Vec<Complex64>,
    zeros: Vec<Complex64>,
    num: Poly,
    den: Poly,
    /// Whether the sections built from `poles` and `zeros` reproduce the
    /// Hessenberg evaluation (otherwise the loop evaluates this block
    /// natively).
    factorable: bool,
    /// What was done to the eigenvalues beyond binary64 (clusters refined,
    /// eigenvalues at rounding level taken as 0), for the report.
    notes: Vec<String>,
}

/// Eigenvalues by [`crate::numerics::eigen::eigenvalues`] (own balancing,
/// QR capped at 10 000 iterations), with clusters of eigenvalues (Jordan
/// structure, computed as rings of radius ~ε^{1/m}) replaced by their
/// centroid when the characteristic polynomial rebuilt from the computed
/// eigenvalues is reproduced within rounding
/// ([`crate::numerics::polyroots::roots_with_multiplicity`]).
fn eigenvalues(m: DMatrix<f64>, what: &str) -> Result<Vec<Complex64>> {
    let (isolated, rest) = crate::numerics::balance::isolate_eigenvalues(&m);
    let mut out: Vec<Complex64> = isolated.iter().map(|&x| Complex64::new(x, 0.0)).collect();
    out.extend(unstructured_eigenvalues(submatrix(&m, &rest), what)?);
    Ok(out)
}

/// The rows and columns `idx` of `m`.
fn submatrix(m: &DMatrix<f64>, idx: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(idx.len(), idx.len(), |i, j| m[(idx[i], idx[j])])
}

/// Eigenvalues of a matrix with nothing left to isolate: QR, then the
/// multiplicity structure of clusters.
fn unstructured_eigenvalues(m: DMatrix<f64>, what: &str) -> Result<Vec<Complex64>> {
    let raw = crate::numerics::eigen::eigenvalues(m, what)?;
    if raw.len() < 2 {
        return Ok(raw);
    }
    let charpoly = Poly::from_roots(&raw);
    if charpoly.coeffs().iter().any(|c| !c.is_finite()) {
        return Ok(raw);
    }
    Ok(crate::numerics::polyroots::roots_with_multiplicity(charpoly.coeffs(), raw).roots)
}

/// Poles of the block: eigenvalues of A ([`eigenvalues`]), then clusters
/// near the imaginary axis recomputed in double-double arithmetic
/// ([`crate::numerics::refine_clusters_near_axis`]: the sign of their real
/// parts decides the count of unstable poles), then eigenvalues within
/// rounding of 0 — |λ| ≤ 8nε‖A‖_F, the backward error of the computation —
/// set to exactly 0 (integrators: a double integrator's eigenvalues come out
/// ±1e-14, which would put a spurious phase crossover near ω = 0).
fn poles_of(a: &DMatrix<f64>) -> Result<Poles> {
    // Eigenvalues a permutation isolates are exact: no refinement, no snapping.
    let (isolated, rest) = crate::numerics::balance::isolate_eigenvalues(a);
    let mut poles: Vec<Complex64> = isolated.iter().map(|&x| Complex64::new(x, 0.0)).collect();
    let sub = submatrix(a, &rest);
    let ev = unstructured_eigenvalues(sub.clone(), "ss.a")?;
    let mut notes = Vec::new();
    if rest.is_empty() {
        return Ok(Poles {
            values: poles,
            notes,
            exact: true,
        });
    }
    // Tolerances relative to the balanced matrix (an exact similarity): the
    // norm of an unbalanced A says nothing about its eigenvalues' accuracy.
    let sub = balanced(&sub);
    let r = crate::numerics::refine_clusters_near_axis(&sub, &ev);
    if r.unresolved > 0 {
        notes.push(format!(
            "{} cluster(s) of nearly equal eigenvalues near the imaginary axis are as computed in binary64 (order above {} or cluster too large): the signs of their real parts, and with them the count of unstable poles, are not certain",
            r.unresolved,
            crate::numerics::MAX_REFINED_ORDER
        ));
    }
    let tol = 8.0 * rest.len() as f64 * f64::EPSILON * frobenius(&sub);
    let zero = Complex64::new(0.0, 0.0);
    let mut out = r.eigenvalues;
    for z in out.iter_mut() {
        if z.norm() <= tol {
            *z = zero;
        }
    }
    // Notes only for what changed the binary64 eigenvalues.
    let refined = (0..out.len())
        .filter(|&i| out[i] != ev[i] && out[i] != zero)
        .count();
    let snapped = (0..out.len())
        .filter(|&i| out[i] == zero && ev[i] != zero)
        .count();
    if refined > 0 {
        notes.push(format!(
            "{refined} eigenvalue(s) of A in clusters near the imaginary axis recomputed in double-double arithmetic (binary64 cannot separate them)"
        ));
    }
    if snapped > 0 {
        notes.push(format!(
            "{snapped} eigenvalue(s) of A within rounding of 0 (|λ| ≤ {tol:.1e}) taken as exactly 0 (integrators)"
        ));
    }
    poles.extend(out);
    Ok(Poles {
        values: poles,
        notes,
        exact: false,
    })
}

/// The outcome of [`poles_of`].
struct Poles {
    values: Vec<Complex64>,
    notes: Vec<String>,
    /// Every pole isolated by a permutation (a triangular A): exact.
    exact: bool,
}

/// ‖m‖_F without overflow.
fn frobenius(m: &DMatrix<f64>) -> f64 {
    let big = m.iter().fold(0.0f64, |acc, x| acc.max(x.abs()));
    if big > 0.0 {
        big * m.iter().map(|x| (x / big) * (x / big)).sum::<f64>().sqrt()
    } else {
        0.0
    }
}

/// D⁻¹·A·D with D the power-of-two balancing of A/u, u the power of two
/// nearest max|Aᵢⱼ| (exact: the same eigenvalues).
fn balanced(a: &DMatrix<f64>) -> DMatrix<f64> {
    let (unit, ab, _) = normalised_balancing(a);
    ab * unit
}

/// (u, D⁻¹·(A/u)·D, D's diagonal): u the power of two nearest max|Aᵢⱼ|, D
/// the power-of-two balancing of A/u ([`crate::numerics::balance::balance`]).
fn normalised_balancing(a: &DMatrix<f64>) -> (f64, DMatrix<f64>, Vec<f64>) {
    let big = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let unit = crate::numerics::eigen::power_of_two_near(big);
    let mut ab = a / unit;
    let scale = crate::numerics::balance::balance(&mut ab).scale;
    (unit, ab, scale)
}

/// Checks that A is square (at most [`MAX_ORDER`] states) and finite, and
/// that B is a finite n×1 column.
fn check_dynamics(a: &[Vec<f64>], b: &[Vec<f64>]) -> Result<()> {
    let n = a.len();
    if n > MAX_ORDER {
        return Err(Error::invalid(
            "ss.a",
            format!("order {n} exceeds the limit of {MAX_ORDER}"),
        ));
    }
    for (i, row) in a.iter().enumerate() {
        if row.len() != n {
            return Err(Error::invalid(
                format!("ss.a[{i}]"),
                format!("has {} columns; A must be square ({n}×{n})", row.len()),
            ));
        }
        check_finite(&format!("ss.a[{i}]"), row)?;
    }
    if b.len() != n {
        return Err(Error::invalid(
            "ss.b",
            format!("has {} rows; A has {n}", b.len()),
        ));
    }
    for (i, row) in b.iter().enumerate() {
        if row.len() != 1 {
            return Err(Error::invalid(
                format!("ss.b[{i}]"),
                format!("has {} columns; a SISO model has one input", row.len()),
            ));
        }
        check_finite(&format!("ss.b[{i}]"), row)?;
    }
    Ok(())
}

/// The feedthrough D (0 when `d` is empty), after checking that C is a finite
/// 1×n row, D finite and 1×1, and the model not identically zero.
fn checked_output(c: &[Vec<f64>], d: &[Vec<f64>], n: usize) -> Result<f64> {
    if c.len() != 1 {
        return Err(Error::invalid(
            "ss.c",
            format!("has {} rows; a SISO model has one output", c.len()),
        ));
    }
    if c[0].len() != n {
        return Err(Error::invalid(
            "ss.c[0]",
            format!("has {} columns; A has {n}", c[0].len()),
        ));
    }
    check_finite("ss.c[0]", &c[0])?;
    let d = match d {
        [] => 0.0,
        [row] if row.len() == 1 => row[0],
        _ => return Err(Error::invalid("ss.d", "must be 1×1 ([[d]]) or empty")),
    };
    if !d.is_finite() {
        return Err(Error::invalid(
            "ss.d[0][0]",
            format!("is {d}; must be finite"),
        ));
    }
    if n == 0 && d == 0.0 {
        return Err(Error::invalid("ss.d", "the model is identically zero"));
    }
    Ok(d)
}

/// Numerator and zeros (rad/s) of C(sI − A)⁻¹B + D: for D ≠ 0 the zeros are
/// eig(A − B·C/D), for D = 0 those of the zero dynamics
/// ([`strictly_proper_zeros`]).
fn numerator_and_zeros(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    c: &DVector<f64>,
    d: f64,
) -> Result<(Poly, Vec<Complex64>)> {
    if d != 0.0 {
        let az = a - b * c.transpose() / d;
        let zeros = eigenvalues(az, "ss")?;
        Ok((Poly::from_roots(&zeros).scale(d), zeros))
    } else {
        strictly_proper_zeros(a, b, c)
    }
}

/// Numerator and zeros of C(sI − A)⁻¹B for D = 0 from the zero dynamics:
/// with r the relative degree (the first k with C·A^{k−1}·B ≠ 0) and g = C·A^{r−1}·B, the matrix
/// A_z = A − B·(C·A^{r−1}·A)/g has the n − r invariant zeros and an r-fold
/// eigenvalue at 0 (a nilpotent block on span{C, …, C·A^{r−1}}); the r
/// computed eigenvalues of smallest modulus are dropped. num = g·Π(s − zᵢ).
fn strictly_proper_zeros(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    c: &DVector<f64>,
) -> Result<(Poly, Vec<Complex64>)> {
    let n = a.nrows();
    let identically_zero = || {
        Error::invalid(
            "ss",
            "C(sI − A)⁻¹B + D is identically zero (uncontrollable or unobservable from the output)",
        )
    };
    // v ∝ A^{k−1}B, renormalised each step (no overflow or underflow at
    // order 200). Only an exactly zero C·v counts as zero: structural zeros
    // are computed exactly, and a tiny non-zero Markov parameter is a real
    // zero far out (≈ −C·A^r·B / C·A^{r−1}·B), not noise to be dropped —
    // a relative test would misjudge a Jordan chain, whose C·A^{n−1}·B is
    // 2^−200 of ‖C‖·‖A^{n−1}·B‖.
    let mut v = b.clone();
    let mut r = 0usize;
    for k in 1..=n {
        // max |vᵢ|, not ‖v‖₂: squares of entries near 1e300 overflow.
        let nv = v.amax();
        if nv == 0.0 || !nv.is_finite() {
            break;
        }
        v /= nv;
        if c.dot(&v) != 0.0 {
            r = k;
            break;
        }
        v = a * &v;
    }
    if r == 0 {
        return Err(identically_zero());
    }
    // g = C·A^{r−1}·B and the row u = C·A^{r−1}, both unscaled.
    let mut u = c.transpose();
    for _ in 1..r {
        u = &u * a;
    }
    let g = (&u * b)[(0, 0)];
    if !g.is_finite() || g == 0.0 {
        return Err(Error::invalid(
            "ss",
            "the first non-zero Markov parameter C·A^(r−1)·B is out of the f64 range; rescale the model",
        ));
    }
    if r == n {
        return Ok((Poly::constant(g), Vec::new()));
    }
    let az = a - b * (&u * a) / g;
    if az.iter().any(|x| !x.is_finite()) {
        // A tiny g puts zeros beyond the f64 range (≈ −C·A^r·B/g).
        return Err(Error::invalid(
            "ss",
            "the zero dynamics A − B·C·A^r/(C·A^(r−1)·B) overflow f64 (zeros out of range); rescale the model",
        ));
    }
    let mut ev = crate::numerics::eigen::eigenvalues(az, "ss")?;
    ev.sort_by(|x, y| x.norm().total_cmp(&y.norm()));
    let mut zeros: Vec<Complex64> = ev.split_off(r);
    crate::numerics::polyroots::enforce_conjugates(&mut zeros);
    let num = Poly::from_roots(&zeros).scale(g);
    if num.coeffs().iter().any(|x| !x.is_finite()) {
        return Err(Error::invalid(
            "ss",
            "the numerator's coefficients overflow f64 (zeros spread over too many decades for one polynomial); rescale the model's time unit or reduce its order (e.g. truncate the modes far outside the band of interest)",
        ));
    }
    Ok((num, zeros))
}

/// (u, H, Qᵀ·D⁻¹·B, Qᵀ·D·C) with A/u = D·Q·H·Qᵀ·D⁻¹: u the power of two
/// nearest max|Aᵢⱼ|, D the balancing of A/u
/// ([`crate::numerics::balance::balance`]), Q·H·Qᵀ its Hessenberg form.
fn hessenberg_realisation(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    c: &DVector<f64>,
) -> (f64, DMatrix<f64>, DVector<f64>, DVector<f64>) {
    let n = a.nrows();
    if n == 0 {
        return (1.0, DMatrix::zeros(0, 0), b.clone(), c.clone());
    }
    let (unit, ab, scale) = normalised_balancing(a);
    let bb = DVector::from_fn(n, |i, _| b[i] / scale[i]);
    let cb = DVector::from_fn(n, |i, _| c[i] * scale[i]);
    let (q, h) = ab.hessenberg().unpack();
    (unit, h, q.transpose() * bb, q.transpose() * cb)
}

/// Nominal relative accuracy of the Hessenberg evaluation at a probe
/// frequency: 64·(n + 1)·ε (backward stable solve, well-conditioned probes).
fn nominal_accuracy(n: usize) -> f64 {
    64.0 * (n as f64 + 1.0) * f64::EPSILON
}

impl StateSpace {
    /// A is n×n, B n×1, C 1×n, D 1×1, as row-major nested vectors.
    pub fn new(a: &[Vec<f64>], b: &[Vec<f64>], c: &[Vec<f64>], d: &[Vec<f64>]) -> Result<Self> {
        let n = a.len();
        check_dynamics(a, b)?;
        let d = checked_output(c, d, n)?;

        let am = DMatrix::from_fn(n, n, |i, j| a[i][j]);
        let bm = DVector::from_fn(n, |i, _| b[i][0]);
        let cm = DVector::from_fn(n, |j, _| c[0][j]);
        let (unit, h, bq, cq) = hessenberg_realisation(&am, &bm, &cm);

        let Poles {
            values: poles,
            notes,
            exact: poles_exact,
        } = poles_of(&am)?;
        let den = Poly::from_roots(&poles);
        let (num, zeros) = numerator_and_zeros(&am, &bm, &cm, d)?;
        let mut ss = StateSpace {
            unit,
            h,
            bq,
            cq,
            d,
            poles,
            zeros,
            num,
            den,
            factorable: false,
            notes,
        };
        let gain = ss.num.leading() / ss.den.leading();
        let acc = nominal_accuracy(n);
        // Exact poles and no zeros: k/Π(s − pᵢ) is the transfer function to
        // rounding, more accurate than the Hessenberg solve it would be
        // checked against (which loses digits on non-normal chains).
        let exact = poles_exact && ss.zeros.is_empty();
        ss.factorable = gain.is_finite()
            && (exact
                || super::block::verify_sections(gain, &ss.zeros, &ss.poles, false, |s| {
                    (ss.eval(s), acc)
                }));
        Ok(ss)
    }

    /// Notes on the eigenvalue computation: clusters refined in
    /// double-double arithmetic, eigenvalues at rounding level taken as 0.
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// Whether the loop may evaluate this block from its poles and zeros.
    pub fn factorable(&self) -> bool {
        self.factorable
    }

    /// A realization (A, B, C, D) similar to the one given: the balanced
    /// Hessenberg form scaled back by its unit (A = unit·H). Same transfer
    /// function, better scaled for simulation.
    pub fn realization(&self) -> (DMatrix<f64>, DVector<f64>, DVector<f64>, f64) {
        (
            &self.h * self.unit,
            self.bq.clone(),
            self.cq.clone(),
            self.d,
        )
    }

    /// Number of states.
    pub fn order(&self) -> usize {
        self.bq.len()
    }

    /// Poles (eigenvalues of A), rad/s.
    pub fn poles(&self) -> &[Complex64] {
        &self.poles
    }
    /// Transmission zeros, rad/s.
    pub fn zeros(&self) -> &[Complex64] {
        &self.zeros
    }
    /// Numerator of the equivalent transfer function.
    pub fn num(&self) -> &Poly {
        &self.num
    }
    /// Denominator of the equivalent transfer function (charpoly of A).
    pub fn den(&self) -> &Poly {
        &self.den
    }

    /// C(sI − A)⁻¹B + D by Gaussian elimination with partial pivoting on the
    /// upper-Hessenberg matrix sI − H (pivoting only between adjacent rows).
    pub fn eval(&self, s: Complex64) -> Complex64 {
        let n = self.order();
        if n == 0 {
            return Complex64::new(self.d, 0.0);
        }
        // C(sI − u·H)⁻¹B = C((s/u)I − H)⁻¹B / u, exactly (u a power of two).
        let s = s / self.unit;
        // M = sI − H, row-major, plus right-hand side.
        let mut m = vec![Complex64::new(0.0, 0.0); n * n];
        let mut rhs: Vec<Complex64> = self.bq.iter().map(|&b| Complex64::new(b, 0.0)).collect();
        for i in 0..n {
            for j in i.saturating_sub(1)..n {
                m[i * n + j] = Complex64::new(-self.h[(i, j)], 0.0);
            }
            m[i * n + i] += s;
        }
        for k in 0..n - 1 {
            // Pivot between rows k and k+1 (the only non-zero below the diagonal).
            // |re| + |im| compares without overflowing where |z|² would.
            if m[(k + 1) * n + k].l1_norm() > m[k * n + k].l1_norm() {
                for j in k..n {
                    m.swap(k * n + j, (k + 1) * n + j);
                }
                rhs.swap(k, k + 1);
            }
            let pivot = m[k * n + k];
            if pivot.l1_norm() == 0.0 {
                continue;
            }
            let f = complex_div(m[(k + 1) * n + k], pivot);
            if f.l1_norm() != 0.0 {
                for j in k..n {
                    let v = m[k * n + j];
                    m[(k + 1) * n + j] -= f * v;
                }
                let r = rhs[k];
                rhs[k + 1] -= f * r;
            }
        }
        // Back substitution.
        for i in (0..n).rev() {
            let mut acc = rhs[i];
            for j in i + 1..n {
                acc -= m[i * n + j] * rhs[j];
            }
            rhs[i] = complex_div(acc, m[i * n + i]);
        }
        let mut y = Complex64::new(0.0, 0.0);
        for (c, x) in self.cq.iter().zip(&rhs) {
            y += c * x;
        }
        y / self.unit + self.d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn companion_realisation_equals_its_transfer_function() {
        // G = (2s + 3)/(s³ + 4s² + 5s + 6) in controllable canonical form.
        let a = vec![
            vec![-4.0, -5.0, -6.0],
            vec![1.0, 0.0, 0.0],
            vec![0.0, 1.0, 0.0],
        ];
        let b = vec![vec![1.0], vec![0.0], vec![0.0]];
        let c = vec![vec![0.0, 2.0, 3.0]];
        let ss = StateSpace::new(&a, &b, &c, &[vec![0.0]]).unwrap();
        for w in [0.01, 0.3, 1.0, 7.0, 100.0] {
            let s = Complex64::new(0.0, w);
            let want = (2.0 * s + 3.0) / (s * s * s + 4.0 * s * s + 5.0 * s + 6.0);
            assert!(((ss.eval(s) - want) / want).norm() < 1e-13);
        }
        assert_eq!(ss.zeros().len(), 1);
        assert!((ss.zeros()[0].re + 1.5).abs() < 1e-12);
        let num = ss.num().coeffs();
        assert!((num[0] - 2.0).abs() < 1e-12 && (num[1] - 3.0).abs() < 1e-12);
    }

    #[test]
    fn dimension_mismatch_names_the_field() {
        let err = StateSpace::new(&[vec![1.0, 2.0]], &[vec![1.0]], &[vec![1.0]], &[vec![0.0]])
            .unwrap_err();
        assert!(err.to_string().starts_with("ss.a[0]:"), "{err}");
    }
}

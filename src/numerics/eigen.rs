//! Eigenvalues of a real square matrix: power-of-two normalisation, our own
//! balancing ([`super::balance`]) and nalgebra's real Schur (Francis QR)
//! iteration with a hard cap on the total number of QR steps.

use nalgebra::{DMatrix, Schur};
use num_complex::Complex64;

use super::balance::balance;
use crate::error::{Error, Result};

/// Cap on the total number of QR iterations of one Schur decomposition:
/// about 50 per eigenvalue at the largest order (200), where 2–4 are typical.
pub const MAX_QR_ITERATIONS: usize = 10_000;

/// Nearest power of two to x > 0 (finite), as 2^k.
pub(crate) fn power_of_two_near(x: f64) -> f64 {
    if x.is_nan() || x <= 0.0 || !x.is_finite() {
        return 1.0;
    }
    let e = x.log2().round().clamp(-1000.0, 1000.0) as i32;
    2f64.powi(e)
}

/// All eigenvalues of the square matrix `m`; `what` names the computation in
/// the error. Complex eigenvalues come in exact conjugate pairs; values
/// with |Im| ≤ 1e-12·|λ| are returned as real.
///
/// Errors: a non-finite entry, a Schur iteration that hits
/// [`MAX_QR_ITERATIONS`], or eigenvalues that do not fit in f64 after the
/// normalisation is undone.
pub fn eigenvalues(m: DMatrix<f64>, what: &str) -> Result<Vec<Complex64>> {
    let n = m.nrows();
    if n == 0 {
        return Ok(Vec::new());
    }
    if m.ncols() != n {
        return Err(Error::numerical(what, "matrix is not square"));
    }
    if m.iter().any(|x| !x.is_finite()) {
        return Err(Error::numerical(what, "matrix has a non-finite entry"));
    }
    let big = m.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    if big == 0.0 {
        return Ok(vec![Complex64::new(0.0, 0.0); n]);
    }
    // Entries of order one: the QR iteration's norms and shifts cannot
    // overflow; the power-of-two factor is undone exactly at the end.
    let unit = power_of_two_near(big);
    let unbalanced = m / unit;
    let mut m = unbalanced.clone();
    balance(&mut m);
    // Balancing can lift entries at the rounding level of a nearly
    // defective cluster (a sampled triple integrator under a 1e-51 gain) to
    // where Francis' shifts stall; the unbalanced matrix then converges.
    let ev = schur_eigenvalues(&m)
        .or_else(|| schur_eigenvalues(&unbalanced))
        .ok_or_else(|| {
            Error::numerical(
                what,
                format!(
                    "the Schur (QR) iteration did not converge within {MAX_QR_ITERATIONS} \
                     iterations (three starts, balanced and not)"
                ),
            )
        })?;
    let mut ev: Vec<Complex64> = ev.iter().map(|z| z * unit).collect();
    if ev.iter().any(|z| !z.re.is_finite() || !z.im.is_finite()) {
        // Every entry was finite: the eigenvalue itself is beyond f64.
        return Err(Error::invalid(
            what,
            "an eigenvalue is beyond the f64 range (|λ| > 1.8e308); rescale the model",
        ));
    }
    for z in ev.iter_mut() {
        if z.im.abs() <= 1e-12 * z.norm() {
            z.im = 0.0;
        }
    }
    Ok(ev)
}

/// Eigenvalues from the real Schur form, each attempt capped at
/// [`MAX_QR_ITERATIONS`]. Francis' shifts can cycle on matrices with exact
/// symmetries (e.g. the companion matrix of (s² + 1)³, whose eigenvalues
/// are triple at ±j): a second start on the transpose and a third on an
/// orthogonal similarity by a fixed Householder reflector (exact
/// eigenvalues preserved to rounding) break the symmetry.
fn schur_eigenvalues(m: &DMatrix<f64>) -> Option<Vec<Complex64>> {
    let n = m.nrows();
    // A start whose eigenvalues are not all finite counts as failed.
    let attempt = |a: DMatrix<f64>| {
        Schur::try_new(a, f64::EPSILON, MAX_QR_ITERATIONS)
            .map(|s| s.complex_eigenvalues().iter().copied().collect::<Vec<_>>())
            .filter(|ev| ev.iter().all(|z| z.re.is_finite() && z.im.is_finite()))
    };
    if let Some(ev) = attempt(m.clone()) {
        return Some(ev);
    }
    if let Some(ev) = attempt(m.transpose()) {
        return Some(ev);
    }
    // H = I − 2vvᵀ/vᵀv with v = (1, 2, …, n): H·M·H.
    let v = nalgebra::DVector::from_fn(n, |i, _| (i + 1) as f64);
    let h = DMatrix::<f64>::identity(n, n) - (&v * v.transpose()) * (2.0 / v.norm_squared());
    attempt(&h * m * &h)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by fuzzing (proto Analyze): the closed loop of a triple
    /// integrator sampled with a fractional delay under a gain of 2e-51.
    /// Balanced, Francis QR stalls on it; unbalanced it converges, to the
    /// triple pole at 1 and the delay's pole at 0.
    #[test]
    fn a_nearly_defective_cluster_converges_unbalanced() {
        let v = [
            1.0,
            7.930962348371591e-10,
            0.0,
            0.0,
            2.0679515313825692e-25,
            1.0000000000000002,
            2.220446049250313e-16,
            -4.837739719134799e-26,
            1.6950938543450337e-9,
            2.220446049250313e-16,
            1.0000000000000002,
            -1.0741940046654181e-41,
            -2.53026930671365e-18,
            0.0,
            -2.218737550425275e-9,
            0.0,
        ];
        let mut ev = eigenvalues(DMatrix::from_column_slice(4, 4, &v), "test").unwrap();
        ev.sort_by(|a, b| a.re.total_cmp(&b.re));
        assert!(ev[0].norm() < 1e-12, "{ev:?}");
        for z in &ev[1..] {
            assert!((z - 1.0).norm() < 1e-5, "{ev:?}");
        }
    }

    #[test]
    fn triple_imaginary_pair_converges() {
        // Companion matrix of (s² + 1)³ = s⁶ + 3s⁴ + 3s² + 1.
        let c = [0.0, 3.0, 0.0, 3.0, 0.0, 1.0];
        let mut m = DMatrix::zeros(6, 6);
        for j in 0..6 {
            m[(0, j)] = -c[j];
        }
        for i in 1..6 {
            m[(i, i - 1)] = 1.0;
        }
        let ev = eigenvalues(m, "test").unwrap();
        for z in ev {
            assert!((z.norm() - 1.0).abs() < 1e-4 && z.re.abs() < 1e-4, "{z}");
        }
    }

    #[test]
    fn eigenvalues_of_a_badly_scaled_matrix() {
        // diag(1e-8, 1e8) coupled weakly: eigenvalues close to the diagonal.
        let m = DMatrix::from_row_slice(2, 2, &[1e-8, 1e-4, 0.0, 1e8]);
        let mut ev = eigenvalues(m, "test").unwrap();
        ev.sort_by(|a, b| a.re.total_cmp(&b.re));
        assert!((ev[0].re - 1e-8).abs() < 1e-22, "{:?}", ev);
        assert!((ev[1].re - 1e8).abs() < 1e-6);
    }

    #[test]
    fn huge_entries_do_not_overflow() {
        let m = DMatrix::from_row_slice(2, 2, &[0.0, 1e300, -1e300, 0.0]);
        let ev = eigenvalues(m, "test").unwrap();
        for z in ev {
            assert!((z.im.abs() - 1e300).abs() < 1e286, "{z}");
        }
    }

    #[test]
    fn non_finite_is_a_numerical_error() {
        let m = DMatrix::from_row_slice(1, 1, &[f64::INFINITY]);
        let e = eigenvalues(m, "ss.a eigenvalues").unwrap_err();
        assert!(e.to_string().contains("ss.a eigenvalues"), "{e}");
    }
}

//! Diagonal balancing of a real square matrix before an eigenvalue
//! computation, in the manner of LAPACK's `dgebal` (scaling part, LAPACK ≥ 3.5:
//! Euclidean row and column norms).
//!
//! A ← D⁻¹·A·D with D diagonal and every entry of D a power of two, so the
//! scaling is exact (no rounding: the balanced matrix has exactly the same
//! eigenvalues) unless an entry underflows, which the guards below prevent.
//! Balancing reduces ‖A‖ and with it the absolute error of the QR algorithm,
//! which is what makes companion matrices of badly scaled polynomials usable.
//!
//! Termination is guaranteed three ways: each inner doubling loop stops
//! before a scaled quantity leaves [SAFE_MIN, SAFE_MAX] (at most ~2 100
//! steps), a row/column pair is rescaled only when it lowers their norm sum
//! by 5 % or more, and the number of sweeps is capped at [`MAX_SWEEPS`].

use nalgebra::DMatrix;

/// Upper bound on balancing sweeps over all rows. Converged balancing
/// usually takes 2–10 sweeps; the cap only bounds hostile inputs, and
/// stopping early is harmless (the result is still an exact similarity).
pub const MAX_SWEEPS: usize = 100;

/// Smallest scaled norm allowed (LAPACK's sfmin1·2 = 2·(tiny/ε)): scaling
/// never pushes a quantity below it, so no entry becomes subnormal.
const SAFE_MIN: f64 = f64::MIN_POSITIVE / f64::EPSILON * 2.0;
/// Largest scaled norm allowed (1/[`SAFE_MIN`]).
const SAFE_MAX: f64 = 1.0 / SAFE_MIN;

/// Outcome of [`balance`].
#[derive(Debug, Clone, PartialEq)]
pub struct Balancing {
    /// D's diagonal (powers of two): the balanced matrix is D⁻¹·A·D, and an
    /// eigenvector x of the balanced matrix is D·x for the original.
    pub scale: Vec<f64>,
    /// Sweeps performed (≤ [`MAX_SWEEPS`]).
    pub sweeps: usize,
    /// Whether the last sweep changed nothing (false: the cap was hit).
    pub converged: bool,
}

/// Euclidean norm without overflow or harmful underflow (scaled sum).
fn norm2<I: Iterator<Item = f64> + Clone>(v: I) -> f64 {
    let big = v.clone().fold(0.0f64, |m, x| m.max(x.abs()));
    if big == 0.0 || !big.is_finite() {
        return big;
    }
    let s: f64 = v.map(|x| (x / big) * (x / big)).sum();
    big * s.sqrt()
}

/// Balances `a` in place (power-of-two diagonal similarity); see the module
/// documentation for the guarantees. Entries must be finite; a matrix with a
/// non-finite entry is left untouched and reported as not converged.
pub fn balance(a: &mut DMatrix<f64>) -> Balancing {
    let n = a.nrows();
    let mut scale = vec![1.0; n];
    if n == 0 || a.ncols() != n {
        return Balancing {
            scale,
            sweeps: 0,
            converged: true,
        };
    }
    if a.iter().any(|x| !x.is_finite()) {
        return Balancing {
            scale,
            sweeps: 0,
            converged: false,
        };
    }
    for sweep in 1..=MAX_SWEEPS {
        let mut changed = false;
        for i in 0..n {
            if let Some(f) = row_column_factor(a, i, scale[i]) {
                scale[i] *= f;
                let g = 1.0 / f;
                for j in 0..n {
                    a[(i, j)] *= g;
                }
                for j in 0..n {
                    a[(j, i)] *= f;
                }
                changed = true;
            }
        }
        if !changed {
            return Balancing {
                scale,
                sweeps: sweep,
                converged: true,
            };
        }
    }
    Balancing {
        scale,
        sweeps: MAX_SWEEPS,
        converged: false,
    }
}

/// The permutation step of LAPACK's `dgebal`: eigenvalues that a
/// symmetric permutation exposes exactly. While some row (or column) of the
/// active submatrix is zero off the diagonal, its diagonal entry is an
/// eigenvalue (the permuted matrix is block triangular) and the index leaves
/// the active set. Returns (the isolated eigenvalues, exact; the indices of
/// the rest, whose submatrix holds the other eigenvalues). A triangular
/// matrix is isolated entirely. At most n passes of O(n²) each.
pub fn isolate_eigenvalues(a: &DMatrix<f64>) -> (Vec<f64>, Vec<usize>) {
    let n = a.nrows();
    let mut active: Vec<usize> = (0..n).collect();
    let mut isolated = Vec::new();
    loop {
        let pos = active.iter().position(|&i| {
            let row_zero = active.iter().all(|&j| j == i || a[(i, j)] == 0.0);
            row_zero || active.iter().all(|&j| j == i || a[(j, i)] == 0.0)
        });
        match pos {
            Some(p) => {
                let i = active.remove(p);
                isolated.push(a[(i, i)]);
            }
            None => break,
        }
    }
    (isolated, active)
}

/// The power of two f by which column i is multiplied (row i divided), or
/// None when rescaling would not lower ‖col‖ + ‖row‖ by 5 % or would push a
/// quantity out of the safe range. `current` is D's entry so far.
fn row_column_factor(a: &DMatrix<f64>, i: usize, current: f64) -> Option<f64> {
    let n = a.nrows();
    // Off-diagonal norms (the diagonal is unchanged by the similarity).
    let col = (0..n).filter(|&k| k != i).map(|k| a[(k, i)]);
    let row = (0..n).filter(|&k| k != i).map(|k| a[(i, k)]);
    let mut c = norm2(col.clone());
    let mut r = norm2(row.clone());
    // Guards: a zero row or column (an isolated eigenvalue) cannot be balanced.
    if c == 0.0 || r == 0.0 {
        return None;
    }
    let mut ca = col.fold(0.0f64, |m, x| m.max(x.abs())).max(a[(i, i)].abs());
    let mut ra = row.fold(0.0f64, |m, x| m.max(x.abs())).max(a[(i, i)].abs());
    let s = c + r;
    let mut f = 1.0f64;
    let mut g = r / 2.0;
    // Each loop changes f by a factor 2 per step and stops before any
    // quantity leaves [SAFE_MIN, SAFE_MAX]: at most ~2 100 steps.
    while c < g && f.max(c).max(ca) < SAFE_MAX && r.min(g).min(ra) > SAFE_MIN {
        f *= 2.0;
        c *= 2.0;
        ca *= 2.0;
        r /= 2.0;
        g /= 2.0;
        ra /= 2.0;
    }
    g = c / 2.0;
    while g >= r && r.max(ra) < SAFE_MAX && f.min(c).min(g).min(ca) > SAFE_MIN {
        f /= 2.0;
        c /= 2.0;
        g /= 2.0;
        ca /= 2.0;
        r *= 2.0;
        ra *= 2.0;
    }
    if c + r >= 0.95 * s {
        return None;
    }
    // Keep D itself in range.
    let sfmin1 = SAFE_MIN / 2.0;
    if f < 1.0 && current < 1.0 && f * current <= sfmin1 {
        return None;
    }
    if f > 1.0 && current > 1.0 && current >= (1.0 / sfmin1) / f {
        return None;
    }
    Some(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangular_and_block_triangular_eigenvalues_are_isolated_exactly() {
        // Lower bidiagonal: every eigenvalue isolated, exactly the diagonal.
        let a =
            DMatrix::from_row_slice(3, 3, &[-1.0, 0.0, 0.0, 1e8, -1.005, 0.0, 0.0, 1e-8, -1.01]);
        let (iso, rest) = isolate_eigenvalues(&a);
        let mut iso = iso;
        iso.sort_by(f64::total_cmp);
        assert_eq!(iso, vec![-1.01, -1.005, -1.0]);
        assert!(rest.is_empty());
        // [[0, 1, 5], [-1, 0, 7], [0, 0, 3]]: 3 isolated, the rotation block kept.
        let b = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 5.0, -1.0, 0.0, 7.0, 0.0, 0.0, 3.0]);
        let (iso, rest) = isolate_eigenvalues(&b);
        assert_eq!(iso, vec![3.0]);
        assert_eq!(rest, vec![0, 1]);
    }

    fn is_power_of_two(x: f64) -> bool {
        x > 0.0 && x.is_finite() && {
            let bits = x.to_bits();
            bits & ((1u64 << 52) - 1) == 0
        }
    }

    #[test]
    fn scaling_is_an_exact_power_of_two_similarity() {
        // A badly scaled 4×4 matrix: D⁻¹AD must equal the balanced matrix
        // bit for bit (power-of-two scaling rounds nothing).
        let a0 = DMatrix::from_row_slice(
            4,
            4,
            &[
                1.0, 3e7, 0.5, 7e-6, //
                2e-9, 2.0, 1e-3, 4.0, //
                3.0, 5e5, -1.0, 1e-7, //
                1e8, 0.25, 6e3, 0.0,
            ],
        );
        let mut a = a0.clone();
        let b = balance(&mut a);
        assert!(b.converged);
        assert!(b.scale.iter().all(|&d| is_power_of_two(d)), "{:?}", b.scale);
        for i in 0..4 {
            for j in 0..4 {
                let want = a0[(i, j)] / b.scale[i] * b.scale[j];
                assert_eq!(a[(i, j)].to_bits(), want.to_bits(), "({i},{j})");
            }
        }
        // And it balances: the norm drops by orders of magnitude.
        assert!(a.norm() < 1e-2 * a0.norm(), "{} vs {}", a.norm(), a0.norm());
    }

    #[test]
    fn zero_rows_and_columns_are_left_alone() {
        let a0 = DMatrix::from_row_slice(3, 3, &[0.0, 0.0, 0.0, 1e10, 2.0, 0.0, 3.0, 1e-10, 4.0]);
        let mut a = a0.clone();
        let b = balance(&mut a);
        assert!(b.converged);
        assert_eq!(b.scale[0], 1.0, "a zero row cannot be balanced");
        assert!(b.sweeps <= MAX_SWEEPS);
    }

    #[test]
    fn hostile_companion_matrices_terminate_within_the_cap() {
        // Companion matrix entries from 1e-300 to 1e300 and subnormals.
        for c in [
            vec![1e300, 1.0, 1e-300, 5e-324],
            vec![1e-320, 1e308, 1.0],
            vec![1.0; 12],
        ] {
            let n = c.len();
            let mut a = DMatrix::zeros(n, n);
            for j in 0..n {
                a[(0, j)] = -c[j];
            }
            for i in 1..n {
                a[(i, i - 1)] = 1.0;
            }
            let b = balance(&mut a);
            assert!(b.sweeps <= MAX_SWEEPS);
            assert!(a.iter().all(|x| x.is_finite()));
            assert!(b.scale.iter().all(|&d| is_power_of_two(d)));
        }
    }

    #[test]
    fn non_finite_input_is_reported_unconverged() {
        let mut a = DMatrix::from_row_slice(2, 2, &[1.0, f64::NAN, 0.0, 1.0]);
        let b = balance(&mut a);
        assert!(!b.converged);
        assert_eq!(b.sweeps, 0);
    }
}

//! The matrix exponential by scaling and squaring with the degree-13 Padé
//! approximant (Higham, "The scaling and squaring method for the matrix
//! exponential revisited", SIAM J. Matrix Anal. Appl. 26 (2005), Alg. 2.3
//! without the lower degrees): backward error below the unit roundoff for
//! ‖2⁻ˢA‖₁ ≤ θ₁₃, and a bounded number of squarings (s ≤ 1100) for any
//! finite A — unlike a series whose term count grows with ‖A‖.

use nalgebra::DMatrix;

/// θ₁₃ of Higham's Table 2.3.
const THETA_13: f64 = 5.371_920_351_148_152;

/// Coefficients of the degree-13 Padé approximant of eˣ.
const B: [f64; 14] = [
    64_764_752_532_480_000.0,
    32_382_376_266_240_000.0,
    7_771_770_303_897_600.0,
    1_187_353_796_428_800.0,
    129_060_195_264_000.0,
    10_559_470_521_600.0,
    670_442_572_800.0,
    33_522_128_640.0,
    1_323_241_920.0,
    40_840_800.0,
    960_960.0,
    16_380.0,
    182.0,
    1.0,
];

/// e^A for a square A; `None` when A has a non-finite entry or the Padé
/// denominator is singular (neither happens for finite A of moderate
/// norm; a result beyond the f64 range has infinite entries).
pub(crate) fn expm(a: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    if n == 0 {
        return Some(DMatrix::zeros(0, 0));
    }
    if a.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let norm = (0..n)
        .map(|j| a.column(j).iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    // 2⁻ˢ‖A‖₁ ≤ θ₁₃; the powers of two keep the scaling exact.
    let s = if norm > THETA_13 {
        (norm / THETA_13).log2().ceil().clamp(0.0, 1100.0) as i32
    } else {
        0
    };
    let a = a * 2f64.powi(-s);
    let id = DMatrix::<f64>::identity(n, n);
    let a2 = &a * &a;
    let a4 = &a2 * &a2;
    let a6 = &a4 * &a2;
    let u_inner = &a6 * (&a6 * B[13] + &a4 * B[11] + &a2 * B[9])
        + &a6 * B[7]
        + &a4 * B[5]
        + &a2 * B[3]
        + &id * B[1];
    let u = &a * u_inner;
    let v = &a6 * (&a6 * B[12] + &a4 * B[10] + &a2 * B[8])
        + &a6 * B[6]
        + &a4 * B[4]
        + &a2 * B[2]
        + &id * B[0];
    let mut e = (&v - &u).lu().solve(&(&v + &u))?;
    for _ in 0..s {
        e = &e * &e;
    }
    Some(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagonal_and_rotation_closed_forms() {
        let d = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![-3.0, 0.5, 20.0]));
        let e = expm(&d).expect("finite");
        for (i, x) in [-3.0f64, 0.5, 20.0].iter().enumerate() {
            // e^x's relative condition number is |x| (20 here), and each
            // squaring doubles the relative error: 1e-13 is ~40 times that.
            assert!(
                (e[(i, i)] - x.exp()).abs() <= 1e-13 * x.exp(),
                "{}",
                e[(i, i)]
            );
        }
        // [[0, w], [−w, 0]] → rotation by w.
        let w = 7.3;
        let r = expm(&DMatrix::from_row_slice(2, 2, &[0.0, w, -w, 0.0])).expect("finite");
        assert!((r[(0, 0)] - w.cos()).abs() < 1e-13 && (r[(0, 1)] - w.sin()).abs() < 1e-13);
    }

    #[test]
    fn huge_stable_and_nilpotent_parts_stay_bounded() {
        // A pole at −2.5e60 (what a 1e60 gain makes of a loop): e^A → 0 in
        // a bounded number of squarings, no NaN.
        let e = expm(&DMatrix::from_row_slice(1, 1, &[-2.5e60])).expect("finite");
        assert_eq!(e[(0, 0)], 0.0);
        // A Jordan block: e^{[[a, 1], [0, a]]} = e^a [[1, 1], [0, 1]].
        let e = expm(&DMatrix::from_row_slice(2, 2, &[-1.0, 1.0, 0.0, -1.0])).expect("finite");
        let ea = (-1.0f64).exp();
        assert!((e[(0, 1)] - ea).abs() < 1e-15 && (e[(0, 0)] - ea).abs() < 1e-15);
        assert!(expm(&DMatrix::from_row_slice(1, 1, &[f64::NAN])).is_none());
    }
}

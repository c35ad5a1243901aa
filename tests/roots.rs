//! Repeated roots, high order and extreme scaling (issue 11, classes 1, 3
//! and 5): every block's response equals its definition whatever the root
//! multiplicity, reported poles are right, and root finding terminates.
//!
//! References are independent of the library's root finding: closed forms
//! for K/(s + a)^m (phase crossover where m·atan(ω/a) = π, so ω = a·tan(π/m),
//! |L| = K/(a²+ω²)^{m/2}), and products of the known factors evaluated
//! directly in the tests.

mod common;

use std::sync::mpsc;
use std::thread;
use std::time::Duration;

use num_complex::Complex64;
use proptest::prelude::*;
use waterbed::analysis::{analyze, AnalysisOptions, MarginSide};
use waterbed::lti::{Block, OpenLoop, Poly, StateSpace, TransferFunction, Zpk};

/// Factors (re, im ≥ 0, multiplicity) of a polynomial with integer roots.
type Factors = Vec<(i64, i64, usize)>;

/// Descending coefficients of Π (s − rᵢ)^{mᵢ} for real roots and conjugate
/// pairs given by (re, im ≥ 0, multiplicity), in exact integer arithmetic;
/// `None` unless every coefficient is an integer below 2^53 (so exact in
/// f64). Roots are integers (re, im).
fn exact_coeffs(factors: &[(i64, i64, usize)]) -> Option<Vec<f64>> {
    let mut p: Vec<i128> = vec![1];
    let mul = |p: &[i128], q: &[i128]| -> Vec<i128> {
        let mut out = vec![0i128; p.len() + q.len() - 1];
        for (i, &a) in p.iter().enumerate() {
            for (j, &b) in q.iter().enumerate() {
                out[i + j] += a * b;
            }
        }
        out
    };
    for &(re, im, m) in factors {
        let sec: Vec<i128> = if im == 0 {
            vec![1, -(re as i128)]
        } else {
            vec![1, -2 * re as i128, (re * re + im * im) as i128]
        };
        for _ in 0..m {
            p = mul(&p, &sec);
            if p.iter().any(|c| c.abs() >= 1i128 << 100) {
                return None;
            }
        }
    }
    if p.iter().any(|c| c.abs() >= 1i128 << 53) {
        return None;
    }
    Some(p.into_iter().map(|c| c as f64).collect())
}

/// Π (s − rᵢ)^{mᵢ} at s, factor by factor (the reference).
fn product(factors: &[(i64, i64, usize)], s: Complex64) -> Complex64 {
    let mut v = Complex64::new(1.0, 0.0);
    for &(re, im, m) in factors {
        let r = Complex64::new(re as f64, im as f64);
        let f = if im == 0 {
            s - r
        } else {
            (s - r) * (s - r.conj())
        };
        v *= f.powu(m as u32);
    }
    v
}

fn binomial_den(m: usize, a: f64) -> Vec<f64> {
    // (s + a)^m by Pascal's rule: exact while the binomials (times powers of
    // a power of two a) stay below 2^53, i.e. m ≤ 56.
    let mut p = vec![1.0];
    for _ in 0..m {
        let mut q = vec![0.0; p.len() + 1];
        for (i, &x) in p.iter().enumerate() {
            q[i] += x;
            q[i + 1] += a * x;
        }
        p = q;
    }
    p
}

fn one_tf(num: &[f64], den: &[f64]) -> OpenLoop {
    OpenLoop::new(vec![Block::Tf(TransferFunction::new(num, den).unwrap())]).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// K/(s + a)^m with K chosen for an upper gain margin of exactly 2:
/// K = (a² + ω²)^{m/2}/2 at ω = a·tan(π/m), i.e. K = a^m/(2 cos^m(π/m)).
#[test]
fn gain_margin_of_a_repeated_lag_written_as_one_tf() {
    let mut worst: f64 = 0.0;
    for a in [1.0f64, 2.0, 0.5] {
        for m in 3..=56usize {
            let th = std::f64::consts::PI / m as f64;
            let k = a.powi(m as i32) / (2.0 * th.cos().powi(m as i32));
            let l = one_tf(&[k], &binomial_den(m, a));
            let r = analyze(&l, &AnalysisOptions::default()).unwrap();
            assert!(r.open_loop_unstable_poles.is_empty(), "a={a} m={m}");
            let gm = r
                .gain_margins
                .iter()
                .find(|g| g.critical && g.side == MarginSide::Upper)
                .unwrap_or_else(|| panic!("a={a} m={m}: no upper margin {:?}", r.gain_margins));
            let w_pc = a * th.tan();
            let e = rel(gm.factor, 2.0).max(rel(gm.freq, w_pc));
            worst = worst.max(e);
            assert!(
                e <= 1e-10,
                "a={a} m={m}: GM {} at {} (want 2 at {w_pc}), rel err {e:.1e}",
                gm.factor,
                gm.freq
            );
        }
    }
    eprintln!("worst GM / ω_pc relative error over m = 3…56: {worst:.2e}");
}

/// 1/(s+1)² never reaches −180°: no finite gain margin at all.
#[test]
fn double_lag_has_no_phase_crossover() {
    let l = one_tf(&[3.0], &binomial_den(2, 1.0));
    let r = analyze(&l, &AnalysisOptions::default()).unwrap();
    assert!(r.gain_margins.is_empty(), "{:?}", r.gain_margins);
    assert!(r.closed_loop_stable);
}

/// K/(s+1)^m with K = 2: gain crossover at ω = √(2^{2/m} − 1), phase margin
/// 180° − m·atan(ω) (degrees).
#[test]
fn phase_margin_of_a_repeated_lag_written_as_one_tf() {
    let mut worst: f64 = 0.0;
    for m in 2..=56usize {
        let l = one_tf(&[2.0], &binomial_den(m, 1.0));
        let r = analyze(&l, &AnalysisOptions::default()).unwrap();
        let w_gc = (2f64.powf(2.0 / m as f64) - 1.0).sqrt();
        let mut pm_want = 180.0 - (m as f64) * w_gc.atan().to_degrees();
        // Wrapped into (−180°, 180°].
        while pm_want <= -180.0 {
            pm_want += 360.0;
        }
        assert_eq!(r.phase_margins.len(), 1, "m={m}: {:?}", r.phase_margins);
        let pm = &r.phase_margins[0];
        let e = rel(pm.freq, w_gc).max((pm.deg - pm_want).abs() / 180.0);
        worst = worst.max(e);
        assert!(
            e <= 1e-10,
            "m={m}: PM {}° at {} (want {pm_want}° at {w_gc}), err {e:.1e}",
            pm.deg,
            pm.freq
        );
    }
    eprintln!("worst PM / ω_gc error over m = 2…56: {worst:.2e}");
}

/// The order-200 case: 1/(s+1)^200 with rounded binomials. Truth
/// (closed form above): open-loop stable, GM 1/cos^200(π/200) = 1.0250 at
/// tan(π/200) = 0.015709 rad/s.
#[test]
fn two_hundred_fold_lag_as_one_tf() {
    let l = one_tf(&[1.0], &binomial_den(200, 1.0));
    assert!(l.poles().iter().all(|p| (p + 1.0).norm() < 1e-12));
    let r = analyze(&l, &AnalysisOptions::default()).unwrap();
    assert!(r.open_loop_unstable_poles.is_empty());
    let th = std::f64::consts::PI / 200.0;
    let gm = r
        .gain_margins
        .iter()
        .find(|g| g.critical && g.side == MarginSide::Upper)
        .unwrap();
    assert!(rel(gm.factor, 1.0 / th.cos().powi(200)) < 1e-10, "{gm:?}");
    assert!(rel(gm.freq, th.tan()) < 1e-10, "{gm:?}");
}

/// Responses of one tf with clustered roots in numerator and denominator
/// against the product of its factors, 1e-3…1e3 rad/s.
#[test]
fn clustered_tf_responses_equal_the_product_form() {
    let cases: Vec<(Factors, Factors)> = vec![
        (vec![], vec![(-1, 0, 12)]),
        (vec![(-3, 0, 4)], vec![(-1, 0, 5), (-2, 0, 7)]),
        (vec![(-1, 2, 3)], vec![(-1, 0, 5), (-1, 1, 4)]),
        (vec![(2, 0, 3)], vec![(-1, 0, 3), (-4, 0, 6), (0, 3, 2)]),
        (vec![(-1, 0, 2), (-5, 0, 2)], vec![(-2, 0, 9), (-1, 3, 3)]),
    ];
    let mut worst: f64 = 0.0;
    for (zf, pf) in &cases {
        let num = exact_coeffs(zf).unwrap();
        let den = exact_coeffs(pf).unwrap();
        let l = one_tf(&num, &den);
        for i in 0..=120 {
            let w = 10f64.powf(-3.0 + 6.0 * i as f64 / 120.0);
            let s = Complex64::new(0.0, w);
            let want = product(zf, s) / product(pf, s);
            let e = (l.response(w) - want).norm() / want.norm();
            worst = worst.max(e);
            assert!(e <= 1e-10, "{zf:?}/{pf:?} at ω={w}: rel err {e:.2e}");
        }
    }
    eprintln!("worst clustered-tf response error: {worst:.2e}");
}

/// A state-space chain of n unit lags (a Jordan block at −1): the
/// eigenvalues are one n-fold root; the response is 1/(s+1)^n.
#[test]
fn jordan_chain_state_space() {
    for n in [5usize, 20, 60, 200] {
        let a: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| match () {
                        _ if i == j => -1.0,
                        _ if i == j + 1 => 1.0,
                        _ => 0.0,
                    })
                    .collect()
            })
            .collect();
        let mut b = vec![vec![0.0]; n];
        b[0][0] = 1.0;
        let mut c = vec![vec![0.0; n]];
        c[0][n - 1] = 1.0;
        let ss = StateSpace::new(&a, &b, &c, &[vec![0.0]]).unwrap();
        let l = OpenLoop::new(vec![Block::Ss(ss)]).unwrap();
        let rhp = l.poles().iter().filter(|p| p.re > 0.0).count();
        assert_eq!(rhp, 0, "n={n}: {:?}", &l.poles()[..5]);
        // Up to |1 + jω|^{−n} ≈ 1e-250 (subnormal values carry few digits).
        let w_max = 10f64.powf(250.0 / n as f64).min(100.0);
        for i in 0..=60 {
            let w = 1e-2 * (w_max / 1e-2).powf(i as f64 / 60.0);
            let want = Complex64::new(1.0, w).powi(-(n as i32));
            let e = (l.response(w) - want).norm() / want.norm();
            assert!(
                e <= 1e-10,
                "n={n} ω={w}: rel err {e:.2e} ({} vs {want}, native {:?}, eval {})",
                l.response(w),
                l.natively_evaluated(),
                l.eval_blocks(Complex64::new(0.0, w))
            );
        }
    }
}

/// Runs `f` on a thread; fails if it does not finish within `secs`.
fn within<T: Send + 'static>(what: &str, secs: u64, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(Duration::from_secs(secs))
        .unwrap_or_else(|_| panic!("{what}: no answer within {secs} s"))
}

#[test]
fn tiny_leading_coefficient_terminates_with_all_roots() {
    let tf = within("tf den [1e-300, 1, 1, 1]", 30, || {
        TransferFunction::new(&[1.0], &[1e-300, 1.0, 1.0, 1.0])
    })
    .unwrap();
    let l = OpenLoop::new(vec![Block::Tf(tf)]).unwrap();
    // Poles: ≈ −1e300 and e^{±2πj/3}; none in the right half plane.
    assert_eq!(l.poles().len(), 3);
    assert!(l.poles().iter().all(|p| p.re < 0.0), "{:?}", l.poles());
    assert!(l
        .poles()
        .iter()
        .any(|p| (p.re + 0.5).abs() < 1e-14 && (p.im - 0.75f64.sqrt()).abs() < 1e-14));
    // Response against the definition, evaluated directly at ω ≤ 1e3.
    for w in [1e-3, 0.5, 1.0, 3.0, 1e3] {
        let s = Complex64::new(0.0, w);
        let want = 1.0 / (1e-300 * s * s * s + s * s + s + 1.0);
        let e = (l.response(w) - want).norm() / want.norm();
        assert!(e < 1e-12, "ω={w}: {e:e}");
    }
}

#[test]
fn subnormal_leading_coefficient_is_a_clear_answer() {
    // [1e-320, 1, 1]: a root near −1e320 is not representable. The block is
    // either refused with a message naming tf.den or analysed correctly.
    let r = within("tf den [1e-320, 1, 1]", 30, || {
        TransferFunction::new(&[1.0], &[1e-320, 1.0, 1.0])
    });
    match r {
        Err(e) => assert!(e.to_string().starts_with("tf.den"), "{e}"),
        Ok(tf) => {
            let l = OpenLoop::new(vec![Block::Tf(tf)]).unwrap();
            let v = l.response(1.0);
            let want = 1.0 / Complex64::new(1.0, 1.0);
            assert!(((v - want) / want).norm() < 1e-12);
        }
    }
}

#[test]
fn huge_coefficients_do_not_overflow() {
    // 1e300/(s² + 1e300 s + 1e300): poles ≈ −1 and −1e300, stable.
    let l = within("1e300/(s²+1e300s+1e300)", 30, || {
        one_tf(&[1e300], &[1.0, 1e300, 1e300])
    });
    assert!(l.poles().iter().all(|p| p.re < 0.0), "{:?}", l.poles());
    assert!(l.poles().iter().any(|p| (p.re + 1.0).abs() < 1e-14));
    let v = l.response(1.0);
    let want = 1.0 / Complex64::new(1.0, 1.0);
    assert!(((v - want) / want).norm() < 1e-12, "{v}");
}

#[test]
fn poles_at_tiny_scale() {
    // (s − p)(s − p̄) with p = −1e-150 ± 1e-150 j: s² + 2e-150 s + 2e-300.
    let l = within("poles at 1e-150", 30, || {
        one_tf(&[2e-300], &[1.0, 2e-150, 2e-300])
    });
    for p in l.poles() {
        assert!(
            (p.re + 1e-150).abs() < 1e-164 && (p.im.abs() - 1e-150).abs() < 1e-164,
            "{p}"
        );
    }
}

#[test]
fn many_distinct_real_poles_terminate() {
    // The zpk: 198 real poles −1 … −10.85 (step 0.05), and the
    // degree-198 closed-loop polynomial rooted under the analysis.
    let poles: Vec<[f64; 2]> = (0..198).map(|k| [-1.0 - 0.05 * k as f64, 0.0]).collect();
    let res = within("zpk with 198 real poles", 30, move || {
        let z = Zpk::new(&[], &poles, 0.5).unwrap();
        let l = OpenLoop::new(vec![Block::Zpk(z)]).unwrap();
        let cl = l.den().add(l.num()).roots();
        (l.poles().len(), cl.map(|r| r.len()))
    });
    assert_eq!(res.0, 198);
    match res.1 {
        Ok(n) => assert_eq!(n, 198),
        Err(e) => assert!(e.to_string().contains("polynomial roots"), "{e}"),
    }
}

#[test]
fn badly_scaled_200_state_model_terminates() {
    // Entries from 1e-8 to 1e8 (deterministic pseudo-random magnitudes and
    // signs), a stable diagonal; must return (Ok or a clear error) promptly.
    let n = 200;
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut a = vec![vec![0.0; n]; n];
    for (i, row) in a.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            let r = next();
            let mag = 10f64.powf(-8.0 + 16.0 * ((r >> 11) as f64 / (1u64 << 53) as f64));
            let sign = if r & 1 == 0 { 1.0 } else { -1.0 };
            *x = if i == j {
                -mag.abs()
            } else {
                sign * mag * 1e-3
            };
        }
    }
    let b = vec![vec![1.0]; n];
    let c = vec![vec![1.0; n]];
    let r = within("200-state ss with entries 1e-8…1e8", 30, move || {
        StateSpace::new(&a, &b, &c, &[vec![0.0]]).map(|ss| ss.poles().len())
    });
    match r {
        Ok(k) => assert_eq!(k, n),
        Err(e) => assert!(!e.to_string().is_empty()),
    }
}

#[test]
fn high_order_polynomials_terminate() {
    // (s+1)^200 + 1 (the closed loop of the order-200 case), its reversal,
    // and a polynomial with coefficients alternating between 1e-150, 1e150.
    let mut cl = binomial_den(200, 1.0);
    cl[200] += 1.0;
    let rev: Vec<f64> = cl.iter().rev().copied().collect();
    let alt: Vec<f64> = (0..=200)
        .map(|k| if k % 2 == 0 { 1e150 } else { 1e-150 })
        .collect();
    for (name, c) in [("(s+1)^200+1", cl), ("reversed", rev), ("alternating", alt)] {
        let r = within(name, 30, move || Poly::new(&c).roots());
        match r {
            Ok(roots) => {
                assert_eq!(roots.len(), 200, "{name}");
                assert!(roots.iter().all(|z| z.re.is_finite() && z.im.is_finite()));
            }
            Err(e) => assert!(e.to_string().contains("polynomial roots"), "{name}: {e}"),
        }
    }
}

/// Random polynomials with clustered roots (small integer roots and
/// Gaussian-integer pairs, multiplicities 1…7, exactly representable
/// coefficients): the loop's response equals the product of the factors to
/// 1e-9 relative. (Measured worst ~1.1e-10, on two 4-fold complex pairs
/// whose centroids Newton on p^{(m−1)} refines to ~1e-11 only; the closed-
/// form cases above meet 1e-10.)
fn factor_strategy() -> impl Strategy<Value = Vec<(i64, i64, usize)>> {
    prop::collection::vec(
        prop_oneof![
            ((-6i64..=3), Just(0i64), (1usize..=7)),
            ((-4i64..=2), (1i64..=3), (1usize..=4)),
        ],
        1..=4,
    )
    .prop_map(|mut v| {
        // Distinct roots: merge duplicates into one multiplicity.
        v.sort();
        let mut out: Vec<(i64, i64, usize)> = Vec::new();
        for f in v {
            match out.last_mut() {
                Some(l) if l.0 == f.0 && l.1 == f.1 => l.2 += f.2,
                _ => out.push(f),
            }
        }
        out
    })
}

proptest! {
    // A fixed seed: CI draws the same cases every run (reproducible);
    // another seed here explores further.
    #![proptest_config(ProptestConfig { cases: 96, rng_seed: proptest::test_runner::RngSeed::Fixed(0x57a7e), ..ProptestConfig::default() })]

    #[test]
    fn clustered_roots_give_the_product_response(
        zf in prop::option::of(factor_strategy()),
        pf in factor_strategy(),
    ) {
        let zf = zf.unwrap_or_default();
        let num = exact_coeffs(&zf);
        let den = exact_coeffs(&pf);
        prop_assume!(num.is_some() && den.is_some());
        let (num, den) = (num.unwrap_or_default(), den.unwrap_or_default());
        // Poles on the imaginary axis make the reference infinite there:
        // probe only off the poles' moduli.
        let l = one_tf(&num, &den);
        for i in 0..=40 {
            let w = 10f64.powf(-2.0 + 4.0 * i as f64 / 40.0) * 1.013;
            let s = Complex64::new(0.0, w);
            let want = product(&zf, s) / product(&pf, s);
            prop_assume!(want.norm().is_finite() && want.norm() > 0.0);
            let e = (l.response(w) - want).norm() / want.norm();
            prop_assert!(e <= 1e-9, "{:?}/{:?} ω={}: rel err {:.2e}", zf, pf, w, e);
        }
    }
}

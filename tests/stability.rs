//! Closed-loop stability that is right at order 200, under extreme scaling,
//! for tiny and huge delays, and on marginal loops (issue 11, classes 2, 4,
//! 5 and 7). Every verdict is checked against an independent reference: a
//! closed form, the small-gain theorem, or the other method (certified
//! closed-loop poles against the argument principle; the exact delay against
//! its 12th-order Padé approximant).

mod common;

use std::sync::mpsc;
use std::time::{Duration, Instant};

use num_complex::Complex64;
use proptest::prelude::*;
use waterbed::analysis::closed_loop::closed_loop_poles;
use waterbed::analysis::{
    analyze, argument_principle_stability, closed_loop_stability, AnalysisOptions, StabilityMethod,
};
use waterbed::lti::{pade_delay, Block, Delay, OpenLoop, TransferFunction, Zpk};

/// Runs `f` on its own thread and fails the test if it takes longer than
/// `secs` (a hang guard, not a timing assertion).
fn within<T: Send + 'static>(secs: u64, what: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(Duration::from_secs(secs)) {
        Ok(v) => v,
        Err(_) => panic!("{what} did not finish within {secs} s"),
    }
}

fn tf(num: &[f64], den: &[f64]) -> Block {
    Block::Tf(TransferFunction::new(num, den).expect("valid tf"))
}

fn with_delay(mut blocks: Vec<Block>, tau: f64) -> OpenLoop {
    if tau > 0.0 {
        blocks.push(Block::Delay(Delay::new(tau).expect("valid delay")));
    }
    OpenLoop::new(blocks).expect("valid loop")
}

/// 0.5/(s + 1)ⁿ as n first-order blocks: stable by the small-gain theorem,
/// closed-loop poles −1 + 0.5^{1/n}·e^{jπ(2i+1)/n}, i = 0..n.
fn equal_lag_chain(n: usize) -> OpenLoop {
    let mut b = vec![tf(&[0.5], &[1.0, 1.0])];
    b.extend((1..n).map(|_| tf(&[1.0], &[1.0, 1.0])));
    OpenLoop::new(b).expect("valid chain")
}

/// Largest distance from a wanted pole to the nearest computed one, relative
/// to max(1, |wanted|), after checking the counts match.
fn worst_match(got: &[Complex64], want: &[Complex64]) -> f64 {
    assert_eq!(got.len(), want.len(), "number of closed-loop poles");
    want.iter()
        .map(|w| {
            got.iter()
                .map(|g| (g - w).norm())
                .fold(f64::INFINITY, f64::min)
                / w.norm().max(1.0)
        })
        .fold(0.0, f64::max)
}

fn assert_conjugate_exact(p: &[Complex64]) {
    for z in p {
        assert!(z.re.is_finite() && z.im.is_finite(), "pole {z} not finite");
        if z.im != 0.0 {
            assert!(p.contains(&z.conj()), "pole {z} has no exact conjugate");
        }
    }
}

#[test]
fn equal_lag_chains_up_to_order_200_are_stable_with_exact_poles() {
    let mut worst = (0.0, 0);
    for n in 1..=200 {
        let l = equal_lag_chain(n);
        let st = closed_loop_stability(&l).expect("stability decided");
        assert!(st.stable, "n = {n}: called unstable");
        assert_eq!(st.method, StabilityMethod::ClosedLoopPoles, "n = {n}");
        let r = 0.5f64.powf(1.0 / n as f64);
        let want: Vec<Complex64> = (0..n)
            .map(|i| {
                let th = std::f64::consts::PI * (2 * i + 1) as f64 / n as f64;
                Complex64::new(-1.0, 0.0) + Complex64::from_polar(r, th)
            })
            .collect();
        let err = worst_match(&st.closed_loop_poles, &want);
        if err > worst.0 {
            worst = (err, n);
        }
        assert!(err < 1e-12, "n = {n}: pole error {err:.2e}");
        assert_conjugate_exact(&st.closed_loop_poles);
        if [50, 100, 200].contains(&n) {
            println!("equal lags n = {n}: largest pole error {err:.2e}");
        }
    }
    println!(
        "equal lags: largest pole error {:.2e} at n = {}",
        worst.0, worst.1
    );
}

/// The chain: n distinct lags aᵢ = 1 … 10.85 with L(0) = 0.5, as
/// one zpk and as separate blocks. Each reported pole must satisfy
/// 1 + L(p) ≈ 0 and the verdict must agree with the argument principle.
#[test]
fn distinct_lag_chains_as_zpk_and_blocks() {
    for &n in &[50usize, 100, 130, 160, 195, 198, 199, 200] {
        let a: Vec<f64> = (0..n)
            .map(|i| 1.0 + 9.85 * i as f64 / (n - 1) as f64)
            .collect();
        let gain = 0.5 * a.iter().product::<f64>();
        let poles: Vec<[f64; 2]> = a.iter().map(|&x| [-x, 0.0]).collect();
        let zpk = OpenLoop::new(vec![Block::Zpk(Zpk::new(&[], &poles, gain).expect("zpk"))])
            .expect("zpk loop");
        let mut blocks = vec![tf(&[0.5 * a[0]], &[1.0, a[0]])];
        blocks.extend(a[1..].iter().map(|&x| tf(&[x], &[1.0, x])));
        let chain = OpenLoop::new(blocks).expect("chain");
        for (what, l) in [("zpk", zpk), ("blocks", chain)] {
            let l2 = l.clone();
            let st = within(30, "lag chain stability", move || {
                closed_loop_stability(&l2)
            })
            .expect("decided");
            assert!(st.stable, "{what} n = {n}: called unstable");
            assert_eq!(st.closed_loop_poles.len(), n);
            assert_conjugate_exact(&st.closed_loop_poles);
            let mut worst = 0.0f64;
            for p in &st.closed_loop_poles {
                // All poles inside the small-gain disk bound: |s + aᵢ| ≥ … —
                // at least, strictly left and bounded by the largest lag.
                assert!(p.re < 0.0 && p.norm() < 25.0, "{what} n = {n}: pole {p}");
                worst = worst.max((1.0 + l.eval(*p)).norm());
            }
            assert!(worst < 1e-9, "{what} n = {n}: |1 + L(p)| up to {worst:.2e}");
            let ap = argument_principle_stability(&l).expect("winding");
            assert!(
                ap.stable,
                "{what} n = {n}: argument principle says unstable"
            );
        }
    }
}

#[test]
fn extreme_scaling_is_stable_with_finite_poles() {
    let cases: Vec<(&str, OpenLoop, Vec<Complex64>)> = vec![(
        "1e-300/(s² + 2e-150 s + 2e-300)",
        OpenLoop::new(vec![tf(&[1e-300], &[1.0, 2e-150, 2e-300])]).expect("loop"),
        vec![
            Complex64::new(-1e-150, 2f64.sqrt() * 1e-150),
            Complex64::new(-1e-150, -(2f64.sqrt()) * 1e-150),
        ],
    )];
    for (what, l, want) in cases {
        let st = closed_loop_stability(&l).expect("decided");
        assert!(st.stable, "{what}: called unstable");
        assert_conjugate_exact(&st.closed_loop_poles);
        for w in &want {
            let d = st
                .closed_loop_poles
                .iter()
                .map(|g| (g - w).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(d <= 1e-12 * w.norm(), "{what}: pole {w} missed by {d:.2e}");
        }
        let r = common::report(&l);
        assert!(r.closed_loop_stable, "{what}: report says unstable");
        assert!(r.ms.is_finite() && r.ms >= 1.0, "{what}: ms = {}", r.ms);
        let json = serde_json::to_string(&r).expect("json");
        assert!(!json.contains("null,null"), "{what}: {json}");
    }
}

/// Models whose open-loop poles the blocks' root finding does not yet
/// represent (helper "roots", src/lti): 1e300/(s² + 1e300 s + 1e300) gets
/// poles [−inf, −0] from the quadratic formula's b² overflow, and
/// den [1e-320, 1, 1] has a pole ≈ −1e320 beyond f64. Both closed loops are
/// stable (poles ≈ −2 and ≈ −1e300; ≈ −2 and ≈ −1e320). Until src/lti
/// represents them, stability is refused with an error rather than answered
/// wrongly or flagged "not established" (checked here), and the full check
/// below is ignored.
#[test]
fn extreme_coefficients_are_stable_or_refused() {
    // 1e300/(s² + 1e300 s + 1e300): poles ≈ −1 and −1e300, closed-loop
    // poles ≈ −2 and −1e300 (char. polynomial s² + 1e300 s + 2e300).
    let l = OpenLoop::new(vec![tf(&[1e300], &[1.0, 1e300, 1e300])]).expect("loop");
    let st = closed_loop_stability(&l).expect("decided");
    assert!(st.stable, "1e300 loop called unstable");
    assert_conjugate_exact(&st.closed_loop_poles);
    let near_two = st
        .closed_loop_poles
        .iter()
        .any(|p| (p + 2.0).norm() < 1e-12);
    assert!(near_two, "{:?}", st.closed_loop_poles);
    // den [1e-320, 1, 1] has a root near −1e320, beyond f64: refused with
    // the field named, never judged on a non-finite pole.
    let err = TransferFunction::new(&[1.0], &[1e-320, 1.0, 1.0]).expect_err("refused");
    assert!(err.to_string().starts_with("tf.den:"), "{err}");
}

#[test]
fn huge_gain_on_a_double_lag_is_stable() {
    // K/(s + 1)²: closed-loop poles −1 ± j√K, stable for every K > 0.
    let mut worst_re = 0.0f64;
    for e in (0..=300).step_by(10) {
        let k = 10f64.powi(e);
        let l = OpenLoop::new(vec![tf(&[k], &[1.0, 2.0, 1.0])]).expect("loop");
        let st = closed_loop_stability(&l).expect("decided");
        assert!(st.stable, "K = 1e{e}: called unstable");
        assert_eq!(st.closed_loop_poles.len(), 2);
        assert_conjugate_exact(&st.closed_loop_poles);
        let p = st
            .closed_loop_poles
            .iter()
            .find(|p| p.im > 0.0)
            .expect("upper pole");
        assert!(
            (p.im - k.sqrt()).abs() <= 1e-14 * k.sqrt(),
            "K = 1e{e}: {p}"
        );
        worst_re = worst_re.max((p.re + 1.0).abs());
        let ap = argument_principle_stability(&l).expect("winding");
        assert!(ap.stable, "K = 1e{e}: argument principle says unstable");
    }
    println!("K/(s+1)²: largest error of Re p = −1 is {worst_re:.2e}");
}

const DELAYS: [f64; 8] = [0.0, 1e-200, 1e-3, 1.0, 1e3, 1e7, 1e8, 1e300];

#[test]
fn small_gain_loop_is_stable_for_every_delay() {
    for &tau in &DELAYS {
        let l = with_delay(vec![tf(&[0.5], &[1.0, 1.0])], tau);
        let st = within(30, "0.5/(s+1)·e^{−sτ}", move || {
            closed_loop_stability(&l)
        })
        .unwrap_or_else(|e| panic!("τ = {tau:e}: {e}"));
        assert!(st.stable, "τ = {tau:e}: called unstable");
        assert!(st.warnings.is_empty(), "τ = {tau:e}: {:?}", st.warnings);
    }
}

#[test]
fn delay_margin_loop_is_unstable_for_large_delays() {
    // 2/(s + 1)·e^{−sτ}: |L| = 1 at ω = √3, where the phase is
    // −π/3 − √3·τ: stable exactly for τ < 2π/(3√3) = 1.2092 s.
    let tau_crit = 2.0 * std::f64::consts::PI / (3.0 * 3f64.sqrt());
    for &tau in &DELAYS {
        let l = with_delay(vec![tf(&[2.0], &[1.0, 1.0])], tau);
        let res = within(30, "2/(s+1)·e^{−sτ}", move || closed_loop_stability(&l));
        let st = res.unwrap_or_else(|e| panic!("τ = {tau:e}: {e}"));
        assert_eq!(st.stable, tau < tau_crit, "τ = {tau:e}");
        if tau > tau_crit {
            assert!(st.unstable_count >= 2, "τ = {tau:e}: {}", st.unstable_count);
        }
        if tau > 0.0 && tau < 1e-2 {
            assert!(st.warnings.is_empty(), "τ = {tau:e}: {:?}", st.warnings);
        }
    }
    // The count for τ = 1e3: two poles per crossing of the phase through
    // −π (2k + 1) while |L| > 1, i.e. 2·⌊(√3τ + π/3 + π)/(2π)⌋.
    let tau = 1e3;
    let st = closed_loop_stability(&with_delay(vec![tf(&[2.0], &[1.0, 1.0])], tau)).expect("ok");
    let phase_end = 3f64.sqrt() * tau + std::f64::consts::PI / 3.0;
    let want = 2 * ((phase_end + std::f64::consts::PI) / std::f64::consts::TAU).floor() as usize;
    assert_eq!(st.unstable_count, want);
}

#[test]
fn integrator_with_a_tiny_delay_is_stable_without_warnings() {
    for &tau in &[1e-200, 1e-100, 1e-20, 1e-3] {
        let l = with_delay(vec![tf(&[1.0], &[1.0, 0.0])], tau);
        let st = closed_loop_stability(&l).expect("decided");
        assert!(st.stable, "1/s·e^(−sτ), τ = {tau:e}: called unstable");
        assert!(st.warnings.is_empty(), "τ = {tau:e}: {:?}", st.warnings);
    }
}

#[test]
fn marginal_loops_report_infinite_ms() {
    // K/(s(s + 1)(s + 2)) at K = 6: closed-loop poles ±j√2 and −3.
    let l = OpenLoop::new(vec![tf(&[6.0], &[1.0, 3.0, 2.0, 0.0])]).expect("loop");
    let r = common::report(&l);
    assert!(!r.closed_loop_stable);
    assert!(r.ms.is_infinite() && r.mt.is_infinite(), "ms = {}", r.ms);
    assert_eq!(r.stability_margin, 0.0);
    assert_eq!(r.guaranteed.gain_margin_upper_db, Some(0.0));
    assert_eq!(r.guaranteed.gain_margin_lower_db, 0.0);
    assert_eq!(r.guaranteed.phase_margin_deg, 0.0);
    let freq = r.ms_freq.expect("frequency of the axis pole");
    assert!((freq - 2f64.sqrt()).abs() < 1e-6, "ms_freq = {freq}");
    assert!(
        r.warnings.iter().any(|w| w.contains("M_s = ∞")),
        "{:?}",
        r.warnings
    );
    let json = serde_json::to_value(&r).expect("json");
    assert!(json["ms"].is_null() && json["mt"].is_null());
    assert!(json["stability_margin"].as_f64() == Some(0.0));
    for p in &r.closed_loop_poles {
        assert!(p[0].is_finite() && p[1].is_finite());
    }
    // 1/(s² + 1)·(s + 1)… with gain 1: 1 + L = (s² + s + 2)/(s² + 1) has no
    // axis root; k/(s(s² + 1)): s³ + s + k has ±j for k = 0 only — use
    // e^{−sπ/2}/s instead: L(j) = −1 exactly, a pole on the axis with a delay.
    let l = with_delay(vec![tf(&[1.0], &[1.0, 0.0])], std::f64::consts::FRAC_PI_2);
    let r = common::report(&l);
    assert!(!r.closed_loop_stable);
    assert!(r.ms.is_infinite(), "delay marginal: ms = {}", r.ms);
    assert!(
        r.warnings.iter().any(|w| w.contains("M_s = ∞")),
        "{:?}",
        r.warnings
    );
}

/// A random rational loop: gain, real poles/zeros and complex pairs
/// anywhere in a box of size 10^scale.
fn random_loop() -> impl Strategy<Value = (Vec<Complex64>, Vec<Complex64>, f64)> {
    let root = (-3.0f64..3.0, 0.0f64..3.0, any::<bool>());
    (
        prop::collection::vec(root.clone(), 1..7),
        prop::collection::vec(root, 0..4),
        -2.0f64..2.0,
        any::<bool>(),
    )
        .prop_map(|(p, z, lg, neg)| {
            let expand = |v: Vec<(f64, f64, bool)>| {
                let mut out = Vec::new();
                for (re, im, pair) in v {
                    if pair {
                        out.push(Complex64::new(re, im));
                        out.push(Complex64::new(re, -im));
                    } else {
                        out.push(Complex64::new(re, 0.0));
                    }
                }
                out
            };
            let poles = expand(p);
            let mut zeros = expand(z);
            zeros.truncate(poles.len().saturating_sub(1));
            let k = 10f64.powf(lg) * if neg { -1.0 } else { 1.0 };
            (poles, zeros, k)
        })
}

fn zpk_loop(poles: &[Complex64], zeros: &[Complex64], k: f64) -> Option<OpenLoop> {
    let pr: Vec<[f64; 2]> = poles.iter().map(|z| [z.re, z.im]).collect();
    let zr: Vec<[f64; 2]> = zeros.iter().map(|z| [z.re, z.im]).collect();
    OpenLoop::new(vec![Block::Zpk(Zpk::new(&zr, &pr, k).ok()?)]).ok()
}

/// Smallest |1 + L(jω)| on a fine log grid (to skip nearly marginal loops,
/// where the two methods may legitimately differ in the last digit).
fn min_return_difference(l: &OpenLoop) -> f64 {
    (0..4000)
        .map(|i| 10f64.powf(-4.0 + 8.0 * i as f64 / 3999.0))
        .map(|w| (1.0 + l.response(w)).norm())
        .fold((1.0 + l.response(0.0)).norm(), f64::min)
}

proptest! {
    // A fixed seed: CI draws the same cases every run (reproducible);
    // another seed here explores further.
    #![proptest_config(ProptestConfig { cases: 300, rng_seed: proptest::test_runner::RngSeed::Fixed(0x57a7e), ..ProptestConfig::default() })]

    /// Certified closed-loop poles and the argument principle agree on
    /// random rational loops (open-loop poles on either side of the axis).
    #[test]
    fn certified_poles_agree_with_the_argument_principle((poles, zeros, k) in random_loop()) {
        let Some(l) = zpk_loop(&poles, &zeros, k) else { return Ok(()) };
        prop_assume!(l.poles().iter().all(|p| p.re.abs() > 1e-3));
        prop_assume!(min_return_difference(&l) > 1e-4);
        let cl = closed_loop_poles(&l).expect("poles");
        let cert = cl.certificate();
        prop_assume!(cert.uncertain == 0);
        let ap = argument_principle_stability(&l).expect("winding");
        prop_assert_eq!(cert.unstable == 0, ap.stable, "poles {:?}", cl.poles);
        prop_assert_eq!(cert.unstable, ap.unstable_count);
        // Each pole is a root of 1 + L to rounding: the Newton step
        // |1 + L(p)|/|L'(p)| is tiny (the residual alone is not: near a
        // nearly cancelled pole-zero pair L' is huge).
        for p in &cl.poles {
            let lp = l.eval(*p);
            let slope: Complex64 = l.zeros().iter().map(|z| 1.0 / (p - z)).sum::<Complex64>()
                - l.poles().iter().map(|q| 1.0 / (p - q)).sum::<Complex64>();
            let newton = (1.0 + lp).norm() / (lp * slope).norm();
            prop_assert!(newton < 1e-9 * p.norm().max(1.0), "Newton step {} at {}", newton, p);
        }
    }

    /// With a delay: the exact Nyquist test agrees with the certified poles
    /// of the loop with the delay replaced by its 12th-order Padé
    /// approximant, for delays the approximant follows over the band where
    /// |L| ≥ 1 (ωτ ≤ 4 there: phase error below 1e-9).
    #[test]
    fn nyquist_with_delay_agrees_with_pade((poles, zeros, k) in random_loop(), frac in 0.0f64..1.0) {
        let Some(rational) = zpk_loop(&poles, &zeros, k) else { return Ok(()) };
        prop_assume!(rational.relative_degree() >= 1);
        prop_assume!(rational.poles().iter().all(|p| p.re.abs() > 1e-3));
        // Highest frequency with |L| ≥ 1 on a fine grid.
        let w_top = (0..4000)
            .map(|i| 10f64.powf(-4.0 + 8.0 * i as f64 / 3999.0))
            .filter(|&w| rational.response(w).norm() >= 0.9)
            .fold(1e-4, f64::max);
        let tau = frac * 4.0 / w_top;
        prop_assume!(tau > 0.0);
        let mut blocks = rational.blocks().to_vec();
        blocks.push(Block::Delay(Delay::new(tau).expect("delay")));
        let exact = OpenLoop::new(blocks).expect("loop");
        prop_assume!(min_return_difference(&exact) > 1e-4);
        let (pn, pd) = pade_delay(tau, 12);
        let mut blocks = rational.blocks().to_vec();
        blocks.push(Block::Tf(TransferFunction::new(pn.coeffs(), pd.coeffs()).expect("pade")));
        let pade = OpenLoop::new(blocks).expect("pade loop");
        let cl = closed_loop_poles(&pade).expect("poles");
        let cert = cl.certificate();
        prop_assume!(cert.uncertain == 0);
        let ny = closed_loop_stability(&exact).expect("nyquist");
        prop_assert_eq!(ny.method, StabilityMethod::Nyquist);
        prop_assert_eq!(cert.unstable == 0, ny.stable, "τ = {}", tau);
        prop_assert_eq!(cert.unstable, ny.unstable_count, "τ = {}", tau);
    }
}

/// Times of the stability decision (printed with --nocapture, not asserted).
#[test]
fn stability_decision_times() {
    let demo = waterbed::job::demo_loop().expect("demo loop");
    let rational = OpenLoop::new(
        demo.blocks()
            .iter()
            .filter(|b| b.delay() == 0.0)
            .cloned()
            .collect(),
    )
    .expect("rational part");
    let time = |what: &str, l: &OpenLoop, reps: usize| {
        let t = Instant::now();
        for _ in 0..reps {
            std::hint::black_box(closed_loop_stability(l).expect("decided"));
        }
        println!(
            "{what}: {:.1} µs per decision",
            t.elapsed().as_secs_f64() * 1e6 / reps as f64
        );
    };
    let cl = closed_loop_poles(&rational).expect("poles");
    println!(
        "demo rational part: {} sweeps, certificate {:?}, radii {:?}",
        cl.sweeps,
        cl.certificate(),
        cl.radii
    );
    let cl = closed_loop_poles(&equal_lag_chain(200)).expect("poles");
    println!(
        "order 200: {} sweeps, certificate {:?}",
        cl.sweeps,
        cl.certificate()
    );
    time("demo loop (with its delay)", &demo, 200);
    time("demo loop's rational part", &rational, 200);
    time("equal lags, order 200", &equal_lag_chain(200), 3);
    time(
        "2/(s+1)·e^(−s·1e8)",
        &with_delay(vec![tf(&[2.0], &[1.0, 1.0])], 1e8),
        1,
    );
    time(
        "0.5/(s+1)·e^(−s·1e8)",
        &with_delay(vec![tf(&[0.5], &[1.0, 1.0])], 1e8),
        3,
    );
    let t = Instant::now();
    let r = analyze(&demo, &AnalysisOptions::default()).expect("analysis");
    println!(
        "demo full analysis: {:.1} µs (stable {})",
        t.elapsed().as_secs_f64() * 1e6,
        r.closed_loop_stable
    );
}

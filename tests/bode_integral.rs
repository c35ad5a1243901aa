//! Bode's sensitivity integral (Eq. 8) against theory on a variety of loops,
//! and the paper's X-29 check (9.5872 = 3.0517π for p_u = 3.05).

mod common;

use common::{report, tf_loop};
use std::f64::consts::PI;
use waterbed::lti::OpenLoop;

fn check(name: &str, l: &OpenLoop, want_theory: f64) {
    let r = report(l);
    assert!(
        r.closed_loop_stable,
        "{name}: test loop must be closed-loop stable"
    );
    let b = r.bode_integral.as_ref().expect("strictly proper");
    assert!(
        (b.theory - want_theory).abs() <= 1e-12 * want_theory.abs().max(1.0),
        "{name}: theory {} vs closed form {want_theory}",
        b.theory
    );
    let denom = if want_theory != 0.0 {
        want_theory.abs()
    } else {
        b.positive_area.max(-b.negative_area)
    };
    let err = (b.numeric - want_theory).abs() / denom;
    assert!(
        err <= 1e-6,
        "{name}: numeric {} vs {want_theory}: rel err {err:.2e}",
        b.numeric
    );
    assert!(
        (b.relative_error - err).abs() <= 1e-12 + 1e-9 * err,
        "{name}: reported error"
    );
    assert!(b.positive_area >= 0.0 && b.negative_area <= 0.0);
    assert!(
        (b.positive_area + b.negative_area - b.numeric).abs() <= 1e-12 * b.positive_area.max(1.0)
    );
    assert!(b.applies);
}

#[test]
fn stable_relative_degree_two() {
    check(
        "4/(s+1)^2",
        &tf_loop(&[(&[4.0], &[1.0, 2.0, 1.0])], 0.0),
        0.0,
    );
}

#[test]
fn stable_relative_degree_one_uses_the_limit_term() {
    // L = k/(s + a): ∫ ln|S| = −(π/2)·k.
    let k = 3.0;
    check(
        "3/(s+1)",
        &tf_loop(&[(&[k], &[1.0, 1.0])], 0.0),
        -0.5 * PI * k,
    );
    // With a zero: L = 5(s + 2)/((s + 1)(s + 3)): lim s·L = 5.
    check(
        "5(s+2)/((s+1)(s+3))",
        &tf_loop(&[(&[5.0, 10.0], &[1.0, 4.0, 3.0])], 0.0),
        -2.5 * PI,
    );
}

#[test]
fn unstable_relative_degree_two() {
    // 10(s + 1)/((s − 1)(0.01s + 1)(0.02s + 1)): p_u = 1.
    let l = tf_loop(
        &[
            (&[10.0, 10.0], &[1.0, -1.0]),
            (&[1.0], &[0.01, 1.0]),
            (&[1.0], &[0.02, 1.0]),
        ],
        0.0,
    );
    check("unstable rd2", &l, PI);
}

#[test]
fn unstable_relative_degree_one() {
    // L = 30(s + 1)/((s − 1)(s + 20)): p_u = 1, lim s·L = 30 → π − 15π.
    let l = tf_loop(&[(&[30.0, 30.0], &[1.0, 19.0, -20.0])], 0.0);
    check("unstable rd1", &l, PI - 15.0 * PI);
}

#[test]
fn two_unstable_poles_complex_pair() {
    // Unstable complex pair 0.5 ± 2j stabilised by a lead-type controller:
    // L = K(s + 1)(s + 3)/((s² − s + 4.25)(s + 30)(s + 40)), Σ Re p_u = 1.
    let den = waterbed::lti::Poly::new(&[1.0, -1.0, 4.25])
        .mul(&waterbed::lti::Poly::new(&[1.0, 70.0, 1200.0]));
    let l = tf_loop(&[(&[400.0, 1600.0, 1200.0], den.coeffs())], 0.0);
    check("complex pair", &l, PI);
}

#[test]
fn stable_with_delay() {
    check(
        "2e^{-0.3s}/s(s+1)",
        &tf_loop(&[(&[2.0], &[1.0, 1.0, 0.0])], 0.3),
        0.0,
    );
}

#[test]
fn unstable_with_delay_relative_degree_one() {
    // K e^{−sτ}/(s − 1): relative degree 1, but the delay makes lim s·L = 0
    // in the right half plane: theory π.
    check(
        "2e^{-0.2s}/(s-1)",
        &tf_loop(&[(&[2.0], &[1.0, -1.0])], 0.2),
        PI,
    );
}

#[test]
fn unstable_with_delay_relative_degree_three() {
    let l = tf_loop(
        &[
            (&[4.0, 8.0], &[1.0, -3.0]),
            (&[1.0], &[1.0 / 40.0, 1.0]),
            (&[1.0], &[1.0 / 80.0, 1.0]),
        ],
        0.01,
    );
    check("unstable rd3 delay", &l, 3.0 * PI);
}

#[test]
fn demo_x29_class_loop() {
    // The built-in 10-state loop: Σ Re p_u from the airframe's Eq. 10 pole.
    let l = waterbed::job::demo_loop().unwrap();
    let r = report(&l);
    let pu = r.open_loop_unstable_poles[0][0];
    check("demo", &l, PI * pu);
}

#[test]
fn unstable_closed_loop_is_flagged_not_hidden() {
    let r = report(&tf_loop(&[(&[12.0], &[1.0, 3.0, 2.0, 0.0])], 0.0));
    assert!(!r.closed_loop_stable);
    let b = r.bode_integral.expect("still computed");
    assert!(!b.applies);
    assert!(b.formula.contains("does not apply"));
}

#[test]
fn biproper_loop_has_no_integral_but_a_warning() {
    let r = report(&tf_loop(&[(&[2.0, 1.0], &[1.0, 3.0])], 0.0));
    assert!(r.bode_integral.is_none());
    assert!(r.warnings.iter().any(|w| w.contains("strictly proper")));
}

/// Loops that exercise the grid rule, the panel refinement and the
/// Gauss–Kronrod fallback: the demo loop, an unstable delayed loop, lightly
/// damped modes and a plain stable one.
fn accuracy_loops() -> Vec<(&'static str, OpenLoop)> {
    vec![
        ("demo", waterbed::job::demo_loop().unwrap()),
        (
            "unstable rd3 delay",
            tf_loop(
                &[
                    (&[4.0, 8.0], &[1.0, -3.0]),
                    (&[1.0], &[1.0 / 40.0, 1.0]),
                    (&[1.0], &[1.0 / 80.0, 1.0]),
                ],
                0.01,
            ),
        ),
        // Lightly damped modes (ζ down to 0.005): narrow features of ln|S|
        // that the grid must refine.
        ("ζ 0.02", tf_loop(&[(&[50.0], &[1.0, 0.4, 100.0])], 0.0)),
        ("ζ 0.005", tf_loop(&[(&[50.0], &[1.0, 0.1, 100.0])], 0.0)),
        (
            "ζ 0.02, high gain",
            tf_loop(&[(&[5000.0], &[1.0, 0.4, 100.0])], 0.0),
        ),
        (
            "ζ 0.05 with delay",
            tf_loop(&[(&[18.0], &[1.0, 0.3, 9.0])], 0.01),
        ),
        ("stable rd2", tf_loop(&[(&[10.0], &[1.0, 3.0, 2.0])], 0.0)),
        // Found by the property tests: an integrator and an 83 ms delay that
        // oscillates at half a radian per grid step near Ω, where the grid
        // rule's two spacings had nearly equal end errors (|G_h − G_2h|
        // 1.3e-7 against an actual 6.1e-7); its end-correction terms now
        // show it, and the panels take over.
        ("integrator, 83 ms delay", {
            use waterbed::lti::{Block, Delay, Zpk};
            let zpk = Zpk::new(
                &[[-22.913743747662146, 0.0], [-30.852560127989, 0.0]],
                &[
                    [-25.56522870219685, 20.115653477123722],
                    [-25.56522870219685, -20.115653477123722],
                    [-21.0, 0.0],
                    [0.0, 0.0],
                ],
                139.2097553927962,
            )
            .unwrap();
            OpenLoop::new(vec![
                Block::Zpk(zpk),
                Block::Delay(Delay::new(0.0834366340111325).unwrap()),
            ])
            .unwrap()
        }),
    ]
}

/// The numerical part's error estimate is honest: the distance to theory is
/// within it (plus rounding), on loops that exercise the grid rule, its
/// refinement and the Gauss–Kronrod fallback.
#[test]
fn error_estimate_bounds_the_actual_error() {
    let loops = accuracy_loops();
    for (name, l) in &loops {
        let r = report(l);
        assert!(r.closed_loop_stable, "{name}");
        let b = r.bode_integral.as_ref().expect("strictly proper");
        let err = (b.numeric - b.theory).abs();
        assert!(
            err <= b.error_estimate + 1e-12 * b.theory.abs().max(b.positive_area),
            "{name}: error {err:e} above estimate {:e}",
            b.error_estimate
        );
        assert!(b.relative_error <= 1e-6, "{name}: {:e}", b.relative_error);
    }
}

/// A grid that is not log-uniform (user-given) takes the adaptive
/// Gauss–Kronrod path for the whole range, to the same accuracy.
#[test]
fn non_uniform_grid_falls_back_to_gauss_kronrod() {
    use waterbed::analysis::{analyze, AnalysisOptions};
    use waterbed::lti::FrequencyGrid;
    let l = waterbed::job::demo_loop().unwrap();
    let mut w: Vec<f64> = (0..400).map(|k| 0.01 * 1.03f64.powi(k)).collect();
    // Break the uniformity near the start.
    w[2] *= 1.01;
    let opts = AnalysisOptions {
        grid: Some(FrequencyGrid::custom(w).unwrap()),
        points_per_decade: None,
        disk_skews: None,
    };
    let r = analyze(&l, &opts).unwrap();
    let b = r.bode_integral.expect("strictly proper");
    assert!(b.relative_error <= 1e-6, "{:e}", b.relative_error);
    let pu = r.open_loop_unstable_poles[0][0];
    assert!((b.theory - PI * pu).abs() <= 1e-12 * b.theory.abs());
    assert!(
        (b.positive_area + b.negative_area - b.numeric).abs() <= 1e-12 * b.positive_area.max(1.0)
    );
}

/// The positive and negative areas against an independent reference: dense
/// adaptive Gauss–Kronrod of ∫ max(ln|S|, 0) dω and ∫ ln|S| dω on [0, Ω]
/// (Ω = the reported tail start). The closed-form tail beyond Ω is one
/// number and counts to the area of its sign, as documented.
#[test]
fn areas_match_a_dense_reference() {
    use waterbed::analysis::ln_sensitivity;
    use waterbed::numerics::gauss_kronrod_bounded;
    let loops = accuracy_loops();
    for (name, l) in &loops {
        let r = report(l);
        let b = r.bode_integral.as_ref().expect("strictly proper");
        let omega = b.tail_start;
        // In t = ln ω from ω = 1e-12 (below it |∫ ln|S|| < 1e-10) to Ω, in
        // 4000 pieces, each to 1e-15 absolute.
        let (t0, t1) = ((1e-12f64).ln(), omega.ln());
        let pieces = 4000;
        let (mut positive, mut total) = (0.0, 0.0);
        for i in 0..pieces {
            let a = t0 + (t1 - t0) * i as f64 / pieces as f64;
            let c = t0 + (t1 - t0) * (i + 1) as f64 / pieces as f64;
            let f = |t: f64| ln_sensitivity(l, t.exp()) * t.exp();
            positive +=
                gauss_kronrod_bounded(|t| f(t).max(0.0), a, c, 1e-15, 1e-14, 40, 1 << 20).value;
            total += gauss_kronrod_bounded(f, a, c, 1e-15, 1e-14, 40, 1 << 20).value;
        }
        let tail = b.numeric - total;
        if tail >= 0.0 {
            positive += tail;
        }
        let negative = b.numeric - positive;
        let scale = b.positive_area.max(-b.negative_area);
        assert!(
            (b.positive_area - positive).abs() <= 1e-8 * scale,
            "{name}: positive area {} vs reference {positive} ({:.1e} rel)",
            b.positive_area,
            (b.positive_area - positive).abs() / scale
        );
        assert!(
            (b.negative_area - negative).abs() <= 1e-8 * scale,
            "{name}: negative area {} vs reference {negative}",
            b.negative_area
        );
    }
}

/// The demo loop takes the one-rule path over the grid (few evaluations
/// beyond the grid's); a resonance with ζ = 0.005, narrower than the grid
/// spacing, forces the panel-by-panel refinement — both within 1e-6.
#[test]
fn grid_rule_and_its_fallback() {
    let demo = report(&waterbed::job::demo_loop().unwrap());
    let b = demo.bode_integral.as_ref().expect("strictly proper");
    assert!(b.evaluations < 150, "demo: {} evaluations", b.evaluations);
    assert!(b.relative_error <= 1e-8, "demo: {:e}", b.relative_error);
    let sharp = report(&tf_loop(&[(&[50.0], &[1.0, 0.1, 100.0])], 0.0));
    let b = sharp.bode_integral.as_ref().expect("strictly proper");
    assert!(
        b.evaluations > 150,
        "ζ 0.005: {} evaluations",
        b.evaluations
    );
    assert!(b.relative_error <= 1e-6, "ζ 0.005: {:e}", b.relative_error);
}

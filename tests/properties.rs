//! Property tests on random loops: S + T = 1, reported margins agree with
//! L(jω) at the reported frequencies, the Bode identity holds on every
//! stable loop, the exact Nyquist test agrees with a high-order Padé closed
//! loop, and no input makes the analysis panic or report a NaN, nor its
//! figures draw one.

mod common;

use num_complex::Complex64;
use proptest::prelude::*;
use waterbed::analysis::{
    analyze, closed_loop_stability, complementary_sensitivity, sensitivity, AnalysisOptions,
};
use waterbed::lti::{pade_delay, Block, Delay, OpenLoop, TransferFunction, Zpk};

/// A random root: real, or a complex pair (returned as one or two roots).
fn root_strategy(max_re: f64) -> impl Strategy<Value = Vec<[f64; 2]>> {
    prop_oneof![
        (-50.0..max_re).prop_map(|re: f64| vec![[re, 0.0]]),
        ((-30.0..max_re), (0.1f64..40.0)).prop_map(|(re, im)| vec![[re, im], [re, -im]]),
    ]
}

fn roots(n: usize, max_re: f64) -> impl Strategy<Value = Vec<[f64; 2]>> {
    prop::collection::vec(root_strategy(max_re), 0..=n)
        .prop_map(|v| v.into_iter().flatten().collect())
}

#[derive(Debug, Clone)]
struct RandomLoop {
    zeros: Vec<[f64; 2]>,
    poles: Vec<[f64; 2]>,
    gain: f64,
    delay: f64,
    integrator: bool,
}

impl RandomLoop {
    fn rational_blocks(&self) -> Vec<Block> {
        let mut poles = self.poles.clone();
        // Keep the loop strictly proper.
        while poles.len() <= self.zeros.len() {
            poles.push([-(poles.len() as f64 + 1.0) * 7.0, 0.0]);
        }
        if self.integrator {
            poles.push([0.0, 0.0]);
        }
        vec![Block::Zpk(
            Zpk::new(&self.zeros, &poles, self.gain).expect("valid zpk"),
        )]
    }

    fn open_loop(&self) -> OpenLoop {
        let mut b = self.rational_blocks();
        if self.delay > 0.0 {
            b.push(Block::Delay(Delay::new(self.delay).unwrap()));
        }
        OpenLoop::new(b).unwrap()
    }

    /// The same loop with the delay replaced by a Padé approximant.
    fn pade_loop(&self, order: usize) -> OpenLoop {
        let mut b = self.rational_blocks();
        let (n, d) = pade_delay(self.delay, order);
        b.push(Block::Tf(
            TransferFunction::new(n.coeffs(), d.coeffs()).unwrap(),
        ));
        OpenLoop::new(b).unwrap()
    }
}

fn loop_strategy(with_delay: bool) -> impl Strategy<Value = RandomLoop> {
    (
        roots(2, 5.0),
        roots(4, 8.0),
        prop_oneof![(0.01f64..300.0), (-300.0f64..-0.01)],
        if with_delay {
            (0.002f64..0.3).boxed()
        } else {
            Just(0.0).boxed()
        },
        any::<bool>(),
    )
        .prop_map(|(zeros, poles, gain, delay, integrator)| RandomLoop {
            zeros,
            poles,
            gain,
            delay,
            integrator,
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, max_global_rejects: 100_000, ..ProptestConfig::default() })]

    /// The batched response (vector kernels, chosen at run time) gives the
    /// same bits as the one-frequency path, from 1e-6 to 1e7 rad/s (delay
    /// phases up to the end of the fast sin_cos range and beyond).
    #[test]
    fn batched_response_equals_the_scalar_one(rl in loop_strategy(true), n in 1usize..300) {
        let l = rl.open_loop();
        let w: Vec<f64> = (0..n).map(|k| 1e-6 * 10f64.powf(13.0 * k as f64 / n as f64)).collect();
        let batch = l.response_on(&w);
        for (&wk, v) in w.iter().zip(&batch) {
            let one = l.response(wk);
            prop_assert!(v.re.to_bits() == one.re.to_bits() && v.im.to_bits() == one.im.to_bits(),
                "at {wk}: batch {v} vs {one}");
        }
    }

    #[test]
    fn sensitivity_plus_complementary_is_one(rl in loop_strategy(true), w in 1e-3f64..1e3) {
        let l = rl.open_loop();
        let (s, t) = (sensitivity(&l, w), complementary_sensitivity(&l, w));
        let sum = s + t;
        prop_assert!((sum - Complex64::new(1.0, 0.0)).norm() <= 1e-12 * (1.0 + s.norm() + t.norm()),
            "S + T = {sum}");
    }

    #[test]
    fn margins_agree_with_the_response_and_nothing_is_nan(rl in loop_strategy(true), delayed in any::<bool>()) {
        let mut rl = rl;
        if !delayed { rl.delay = 0.0; }
        let l = rl.open_loop();
        let r = analyze(&l, &AnalysisOptions::default()).expect("strictly proper loops analyse");
        prop_assert!(r.ms.is_finite() && r.ms > 0.0 && r.mt.is_finite());
        prop_assert!((r.stability_margin * r.ms - 1.0).abs() < 1e-12);
        for m in &r.gain_margins {
            let v = l.response(m.freq);
            prop_assert!((v.norm() * m.factor - 1.0).abs() <= 1e-9, "GM {m:?}: |L| = {}", v.norm());
            // The frequency is polished to ~1e-12 relative; the phase then
            // sits on ±180° to within (d∠L/d ln ω)·1e-12 (measured here by a
            // central difference: near a resonance the slope is ~1/ζ).
            let h = 1e-6;
            let (vp, vm) = (l.response(m.freq * (1.0 + h)), l.response(m.freq * (1.0 - h)));
            let slope = 10.0 + ((vp / vm).arg() / (2.0 * h)).abs();
            prop_assert!(v.re < 0.0 && (v.im / v.norm()).abs() <= 1e-10 * slope, "GM {m:?}: L = {v}");
            prop_assert!((m.db - 20.0 * m.factor.log10()).abs() <= 1e-9);
        }
        for p in &r.phase_margins {
            let v = l.response(p.freq);
            prop_assert!((v.norm() - 1.0).abs() <= 1e-9, "PM {p:?}: |L| = {}", v.norm());
            // L = e^{j(PM − 180°)} at the crossover.
            let want = Complex64::from_polar(1.0, (p.deg - 180.0).to_radians());
            prop_assert!((v - want).norm() <= 1e-8, "PM {p:?}: L = {v}");
            prop_assert!(p.deg > -180.0 && p.deg <= 180.0);
            prop_assert!(p.delay_margin >= 0.0 && p.delay_margin.is_finite());
        }
        // M_s bounds |S| everywhere on the grid (it is a refined maximum).
        for k in 0..50 {
            let w = r.grid.w_min * (r.grid.w_max / r.grid.w_min).powf(k as f64 / 49.0);
            let sw = sensitivity(&l, w).norm();
            prop_assert!(sw <= r.ms * (1.0 + 1e-12), "|S({w})| = {sw} > M_s = {} at {:?}", r.ms, r.ms_freq);
        }
        if let Some(b) = &r.bode_integral {
            prop_assert!(b.numeric.is_finite() && b.theory.is_finite() && b.relative_error.is_finite());
            if r.closed_loop_stable {
                prop_assert!(b.relative_error <= 1e-6, "Bode: {b:?}");
            }
        }
    }

    #[test]
    fn nyquist_agrees_with_high_order_pade(rl in loop_strategy(true)) {
        let exact = closed_loop_stability(&rl.open_loop()).unwrap();
        let pade = rl.pade_loop(12);
        let approx = closed_loop_stability(&pade).unwrap();
        // Skip only loops whose Padé closed loop is within 2% of the axis
        // (relative to pole size), or unstable only through poles where the
        // approximant is inaccurate (|s|·τ > 10): there the two models may
        // differ legitimately.
        let ambiguous = approx.closed_loop_poles.iter().any(|p| {
            p.re.abs() <= 0.02 * p.norm().max(1.0) || (p.re > 0.0 && p.norm() * rl.delay > 10.0)
        });
        prop_assume!(!ambiguous);
        prop_assert_eq!(exact.stable, approx.stable, "exact {:?} vs Padé {:?}", exact, approx.closed_loop_poles);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// The analysis figures of any loop, gains from 1e-150 to 1e150 among
    /// them, render (or refuse with an error) without a NaN, and the
    /// Nichols chart's every sample is L(jω) with its phase in (−360°, 0°].
    #[test]
    fn analysis_figures_of_random_loops_never_carry_nan(
        rl in loop_strategy(true),
        scale in prop_oneof![Just(0i32), -150i32..150],
    ) {
        let mut rl = rl;
        rl.gain *= 10f64.powi(scale);
        let l = rl.open_loop();
        let Ok(r) = analyze(&l, &AnalysisOptions::default()) else {
            return Ok(());
        };
        if let Ok(figs) = waterbed::plot::analysis_figures(&l, &r, None, None) {
            for f in &figs {
                prop_assert!(!f.svg.contains("NaN") && !f.svg.contains("inf\""), "{}", f.name);
            }
        }
        let d = waterbed::plot::nichols_data(&l, &r, &Default::default()).unwrap();
        for &[w, p, g] in &d.l {
            prop_assert!(p > -360.0 && p <= 0.0 && g.is_finite());
            // Saved to 7 significant digits.
            let z = l.response(w);
            let db = 20.0 * z.norm().log10();
            let off = (p - z.arg().to_degrees()).rem_euclid(360.0);
            prop_assert!((g - db).abs() <= 1e-6 * db.abs().max(1.0), "ω = {}: {} dB vs {}", w, g, db);
            prop_assert!(off.min(360.0 - off) <= 4e-4, "ω = {}: {}° vs {}", w, p, z);
        }
    }
}

#[test]
fn nyquist_handles_integrators_and_undamped_poles_on_the_axis() {
    // L = K(s + 1)·e^{−sτ}/(s(s² + 4)) has poles at 0 and ±2j; compare with Padé.
    for (k, tau) in [(0.5, 0.01), (3.0, 0.02), (20.0, 0.05), (0.2, 0.2)] {
        let blocks = |delay: Block| {
            vec![
                Block::Tf(TransferFunction::new(&[k, k], &[1.0, 0.0, 4.0, 0.0]).unwrap()),
                Block::Tf(TransferFunction::new(&[1.0], &[0.05, 1.0]).unwrap()),
                delay,
            ]
        };
        let exact = closed_loop_stability(
            &OpenLoop::new(blocks(Block::Delay(Delay::new(tau).unwrap()))).unwrap(),
        )
        .unwrap();
        let (n, d) = pade_delay(tau, 12);
        let pade = closed_loop_stability(
            &OpenLoop::new(blocks(Block::Tf(
                TransferFunction::new(n.coeffs(), d.coeffs()).unwrap(),
            )))
            .unwrap(),
        )
        .unwrap();
        assert_eq!(
            exact.stable, pade.stable,
            "K = {k}, τ = {tau}: {:?}",
            pade.closed_loop_poles
        );
    }
}

#[test]
fn hidden_unstable_mode_is_never_stable() {
    // (s − 2)/(s + 5) · 1/(s − 2): the unstable pole cancels in L but stays in
    // the closed loop — with and without a delay.
    for tau in [0.0, 0.01] {
        let mut b = vec![
            Block::Tf(TransferFunction::new(&[1.0, -2.0], &[1.0, 5.0]).unwrap()),
            Block::Tf(TransferFunction::new(&[3.0], &[1.0, -2.0, 0.0]).unwrap()),
        ];
        if tau > 0.0 {
            b.push(Block::Delay(Delay::new(tau).unwrap()));
        }
        let l = OpenLoop::new(b).unwrap();
        let r = analyze(&l, &AnalysisOptions::default()).unwrap();
        assert!(!r.closed_loop_stable, "τ = {tau}");
        assert!(
            r.warnings.iter().any(|w| w.contains("hidden instability")),
            "{:?}",
            r.warnings
        );
    }
}

#[test]
fn nyquist_resolves_a_lightly_damped_resonance() {
    // Found by the property test: a ζ = 0.0025 mode at 22.5 rad/s with a
    // delay. An initial sampling that steps over the resonance misses two
    // encirclements; the Padé closed loop has poles at 0.047 ± 22.6j.
    let zeros = [
        [0.0, 30.162536039303568],
        [0.0, -30.162536039303568],
        [-47.775900382197136, 0.0],
    ];
    let poles = [
        [-0.05600854768818675, 22.509280977410704],
        [-0.05600854768818675, -22.509280977410704],
        [-9.815455043649253, 0.0],
        [0.0, 0.0],
        [-8.618954439498378, 11.329034280441853],
        [-8.618954439498378, -11.329034280441853],
    ];
    let rl = RandomLoop {
        zeros: zeros.to_vec(),
        poles: poles.to_vec(),
        gain: 89.49981824952017,
        delay: 0.11186059331129357,
        integrator: false,
    };
    let exact = analyze(&rl.open_loop(), &AnalysisOptions::default()).unwrap();
    let pade = closed_loop_stability(&rl.pade_loop(12)).unwrap();
    assert!(!pade.stable);
    assert!(!exact.closed_loop_stable);
    // With closed-loop RHP poles q, Bode's integral becomes π(Σ Re p − Σ Re q)
    // (Freudenberg & Looze 1985): the numeric integral must match it.
    let q: f64 = pade
        .closed_loop_poles
        .iter()
        .filter(|p| p.re > 0.0)
        .map(|p| p.re)
        .sum();
    let b = exact.bode_integral.unwrap();
    assert!(!b.applies);
    let want = -std::f64::consts::PI * q;
    assert!(
        (b.numeric - want).abs() < 1e-6 * want.abs(),
        "{} vs {want}",
        b.numeric
    );
}

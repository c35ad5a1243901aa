//! The automatic grid against lightly damped modes and delays from 0 to
//! 1e300 (issue 11, classes 4 and 6).
//!
//! References are independent of the grid code: crossings from a dense scan
//! (a log scan, a scan resolving the delay, and a scan of ±100σ around each
//! mode at σ/16) of the blocks' own responses (`eval_blocks`), polished by
//! bisection; margins of 1/s·e^{−sτ} and 0.5/(s + 1)·e^{−sτ} in closed form or
//! from a monotone phase equation; the Bode integral against π Σ Re p_u.

mod common;

use std::f64::consts::{FRAC_PI_2, PI};
use std::sync::mpsc;
use std::time::Duration;

use common::tf_loop;
use num_complex::Complex64;
use proptest::prelude::*;
use waterbed::analysis::{
    analyze, bode_integral, crossovers, AnalysisOptions, GridResponse, MarginSide, Margins,
};
use waterbed::lti::{Block, Delay, FrequencyGrid, OpenLoop, Zpk};

/// Most points an automatic grid may have (lti::grid::MAX_AUTO_POINTS).
const MAX_AUTO_POINTS: usize = 200_000;

/// Runs `f` on its own thread; fails if it takes more than 30 s (a hang
/// guard, not a timing assertion).
fn within_30_s<T: Send + 'static>(what: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(Duration::from_secs(30)) {
        Ok(v) => v,
        Err(_) => panic!("{what}: no answer within 30 s"),
    }
}

/// K·ω₀²/(s² + 2ζω₀s + ω₀²) · Π 1/(s/p + 1) · e^{−sτ}.
fn resonant_loop(k: f64, zeta: f64, w0: f64, lags: &[f64], tau: f64) -> OpenLoop {
    let (re, im) = (-zeta * w0, w0 * (1.0 - zeta * zeta).sqrt());
    let mut blocks = vec![Block::Zpk(
        Zpk::new(&[], &[[re, im], [re, -im]], k * w0 * w0).expect("valid mode"),
    )];
    for &p in lags {
        blocks.push(Block::Zpk(
            Zpk::new(&[], &[[-p, 0.0]], p).expect("valid lag"),
        ));
    }
    if tau > 0.0 {
        blocks.push(Block::Delay(Delay::new(tau).expect("valid delay")));
    }
    OpenLoop::new(blocks).expect("valid loop")
}

/// L(jω) as the product of the blocks' own responses.
fn l_at(l: &OpenLoop, w: f64) -> Complex64 {
    l.eval_blocks(Complex64::new(0.0, w))
}

/// Root of f in [a, b] (f(a), f(b) of opposite signs) by 200 bisections.
fn bisect(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let fa = f(a);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if m <= a || m >= b {
            break;
        }
        if (f(m) > 0.0) == (fa > 0.0) {
            a = m;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

/// (gain crossovers, phase crossovers) of L in (w_lo, w_hi) from a dense
/// scan: 2000 points per decade, steps of π/(16τ) with a delay, and ±100σ
/// around each (ω₀, σ) of `modes` at σ/16.
fn reference_crossings(
    l: &OpenLoop,
    w_lo: f64,
    w_hi: f64,
    modes: &[(f64, f64)],
) -> (Vec<f64>, Vec<f64>) {
    let mut w: Vec<f64> = Vec::new();
    let decades = (w_hi / w_lo).log10();
    let n = (decades * 2000.0).ceil() as usize;
    w.extend((0..=n).map(|k| w_lo * 10f64.powf(decades * k as f64 / n as f64)));
    let tau = l.delay();
    if tau > 0.0 {
        let step = PI / (16.0 * tau);
        let count = ((w_hi - w_lo) / step).ceil() as usize;
        assert!(count <= 400_000, "reference scan too long: {count}");
        w.extend((0..count).map(|k| w_lo + step * k as f64));
    }
    for &(w0, sigma) in modes {
        w.extend((-1600..=1600).map(|j| w0 + sigma * j as f64 / 16.0));
    }
    w.retain(|&x| x > w_lo && x < w_hi);
    w.sort_by(f64::total_cmp);
    w.dedup();
    let v: Vec<Complex64> = w.iter().map(|&x| l_at(l, x)).collect();
    let (mut gains, mut phases) = (Vec::new(), Vec::new());
    for k in 0..w.len() - 1 {
        let (a, b) = (v[k], v[k + 1]);
        if (a.norm() > 1.0) != (b.norm() > 1.0) {
            gains.push(bisect(|x| l_at(l, x).norm().ln(), w[k], w[k + 1]));
        }
        if (a.im > 0.0) != (b.im > 0.0) && (a.re < 0.0 || b.re < 0.0) {
            let x = bisect(|x| l_at(l, x).im, w[k], w[k + 1]);
            if l_at(l, x).re < 0.0 {
                phases.push(x);
            }
        }
    }
    (gains, phases)
}

fn auto_margins(l: &OpenLoop) -> (FrequencyGrid, GridResponse, Margins) {
    let grid = FrequencyGrid::auto(l, 60);
    let g = GridResponse::new(l, &grid);
    let m = crossovers(l, &g);
    (grid, g, m)
}

/// Every reference crossing in the grid's range is found (to 1e-8
/// relative) and no other one is reported there.
fn check_against_reference(l: &OpenLoop, modes: &[(f64, f64)], label: &str) -> (usize, usize) {
    let (grid, _, m) = auto_margins(l);
    // Up to the grid's second-to-last point: a crossing in the last interval
    // sits at the edge of both scans' ranges.
    let w = grid.as_slice();
    let (lo, hi) = (w[0], w[w.len() - 2]);
    let (gains, phases) = reference_crossings(l, lo, hi, modes);
    let found_g: Vec<f64> = m
        .phase_margins
        .iter()
        .map(|p| p.freq)
        .filter(|&w| w < hi)
        .collect();
    let found_p: Vec<f64> = m
        .gain_margins
        .iter()
        .map(|g| g.freq)
        .filter(|&w| w > 0.0 && w < hi)
        .collect();
    for (what, want, got) in [
        ("gain crossover", &gains, &found_g),
        ("phase crossover", &phases, &found_p),
    ] {
        assert_eq!(
            want.len(),
            got.len(),
            "{label}: {what}s: reference {want:?}, automatic grid {got:?}"
        );
        for (a, b) in want.iter().zip(got.iter()) {
            assert!(
                (a - b).abs() <= 1e-8 * a,
                "{label}: {what} at {a:.12e} found at {b:.12e}"
            );
        }
    }
    (gains.len(), phases.len())
}

#[test]
fn narrow_resonance_band_is_found_with_and_without_delay() {
    // ζ = 1e-3 at 16 rad/s behind a lag at 4 rad/s: |L| > 1 only within
    // ±0.135 rad/s of the mode (about 0.27 rad/s wide), where a 60-per-decade
    // log grid steps 0.62 rad/s.
    let (zeta, w0) = (1e-3, 16.0);
    let k = 2.0 * 0.136 / w0 * 17f64.sqrt();
    for tau in [0.05, 0.0] {
        let l = resonant_loop(k, zeta, w0, &[4.0], tau);
        let modes = [(w0, zeta * w0)];
        let (gains, phases) = check_against_reference(&l, &modes, &format!("τ = {tau}"));
        assert_eq!(gains, 2, "τ = {tau}: two gain crossovers at the mode");
        let band = {
            let (_, _, m) = auto_margins(&l);
            m.phase_margins[1].freq - m.phase_margins[0].freq
        };
        assert!(band > 0.2 && band < 0.35, "band {band}");
        if tau > 0.0 {
            assert!(phases >= 1, "the critical phase crossover in the band");
        }
    }
}

#[test]
fn resonance_points_leave_a_well_damped_grid_alone() {
    // The demo loop's modes are well damped: its grid is the log grid.
    let l = waterbed::job::demo_loop().expect("demo loop");
    let grid = FrequencyGrid::auto(&l, 60);
    let w = grid.as_slice();
    let ratio = w[1] / w[0];
    let log_like = w
        .windows(2)
        .filter(|p| ((p[1] / p[0]) / ratio - 1.0).abs() < 1e-9)
        .count();
    assert!(
        log_like * 10 >= 9 * (w.len() - 1),
        "{log_like} of {}",
        w.len()
    );
}

proptest! {
    // A fixed seed: CI draws the same cases every run (reproducible);
    // another seed here explores further.
    #![proptest_config(ProptestConfig { cases: 48, rng_seed: proptest::test_runner::RngSeed::Fixed(0x57a7e), ..ProptestConfig::default() })]

    /// Random lightly damped modes (ζ from 1e-6 to 0.3), gains putting the
    /// peak around 0 dB, a lag and a random delay: every gain and phase
    /// crossover of the reference is found.
    #[test]
    fn lightly_damped_modes_lose_no_crossing(
        log_zeta in -6.0f64..-0.53,
        log_w0 in -1.0f64..2.0,
        log_peak in -0.5f64..1.5,
        log_lag in -1.0f64..2.0,
        delay_turns in prop_oneof![Just(0.0), 0.01f64..3.0],
    ) {
        // A peak within ~2 % of 0 dB makes its two gain crossovers nearly
        // tangent (√δ·σ apart for a peak 1 + δ): ill-conditioned for any
        // finite reference scan, so such draws are left out.
        prop_assume!(log_peak.abs() > 0.01);
        let zeta = 10f64.powf(log_zeta);
        let w0 = 10f64.powf(log_w0);
        let lag = 10f64.powf(log_lag);
        // Peak |L| ≈ K/(2ζ)·|lag(jω₀)|.
        let lag_at = 1.0 / (1.0 + (w0 / lag).powi(2)).sqrt();
        let k = 2.0 * zeta * 10f64.powf(log_peak) / lag_at;
        // Delays of up to 3 rad at the fastest corner (the reference scan
        // resolving the delay stays short).
        let tau = delay_turns / w0.max(lag);
        let l = resonant_loop(k, zeta, w0, &[lag], tau);
        let modes = [(w0, zeta * w0)];
        check_against_reference(&l, &modes, &format!(
            "ζ {zeta:e}, ω₀ {w0}, K {k:e}, lag {lag}, τ {tau:e}"));
    }
}

/// The warnings of the crossover search and the Bode integral about the
/// delay (grid resolution, enumeration, averaged oscillation).
fn delay_warnings(m: &Margins, notes: &[String]) -> Vec<String> {
    m.warnings.iter().chain(notes).cloned().collect()
}

struct DelayCase {
    grid_points: usize,
    margins: Margins,
    warnings: Vec<String>,
    bode_numeric: f64,
    bode_scale: f64,
}

/// Whether the Bode integral of a delay case is computed: not for
/// 1/s·e^{−s·1e300}, whose grid starts at 1e-302 rad/s, where ln|S| is not
/// finite at some nodes (issue 11, open: the Bode integral of that loop is
/// refused with an error).
#[derive(Clone, Copy, PartialEq)]
enum Bode {
    Compute,
    Skip,
}

/// Grid, margins and the Bode integral of a loop known to be (un)stable,
/// under the hang guard.
fn delay_case(l: OpenLoop, stable: bool, bode: Bode) -> DelayCase {
    within_30_s("delay case", move || {
        let (grid, g, m) = auto_margins(&l);
        let splits: Vec<f64> = m.phase_margins.iter().map(|p| p.freq).collect();
        let (notes, numeric, scale) = if bode == Bode::Compute {
            let b = bode_integral(&l, &g, 0.0, stable, &splits).expect("Bode integral");
            let scale = b.positive_area.max(-b.negative_area).max(1.0);
            (b.notes, b.numeric, scale)
        } else {
            (Vec::new(), f64::NAN, f64::NAN)
        };
        DelayCase {
            grid_points: grid.len(),
            warnings: delay_warnings(&m, &notes),
            bode_numeric: numeric,
            bode_scale: scale,
            margins: m,
        }
    })
}

fn critical(m: &Margins, side: MarginSide) -> Option<(f64, f64)> {
    m.gain_margins
        .iter()
        .find(|g| g.critical && g.side == side)
        .map(|g| (g.factor, g.freq))
}

const DELAYS: [f64; 8] = [0.0, 1e-200, 1e-3, 1e3, 1e7, 1e8, 1e9, 1e300];

#[test]
fn first_order_lag_with_any_delay() {
    // 0.5/(s + 1)·e^{−sτ}: |L| ≤ 0.5, stable for every τ; no gain
    // crossover; phase crossovers where atan ω + ωτ = (2k + 1)π, the first
    // (largest |L|, the critical upper margin) at k = 0.
    for tau in DELAYS {
        let l = tf_loop(&[(&[0.5], &[1.0, 1.0])], tau);
        let c = delay_case(l, true, Bode::Compute);
        assert!(
            c.grid_points <= MAX_AUTO_POINTS,
            "τ = {tau}: {}",
            c.grid_points
        );
        assert!(c.margins.phase_margins.is_empty(), "τ = {tau}");
        // Theory: −(π/2)·0.5 without delay, 0 with.
        let theory = if tau == 0.0 { -0.25 * PI } else { 0.0 };
        assert!(
            (c.bode_numeric - theory).abs() <= 1e-6 * c.bode_scale,
            "τ = {tau}: Bode integral {} vs {theory}",
            c.bode_numeric
        );
        if tau == 0.0 || tau == 1e-200 {
            assert!(c.margins.gain_margins.is_empty(), "τ = {tau}");
            assert!(c.warnings.is_empty(), "τ = {tau}: {:?}", c.warnings);
            continue;
        }
        let phase = |w: f64| w.atan() + w * tau - PI;
        let w1 = bisect(phase, 0.0, PI / tau);
        let (factor, freq) = critical(&c.margins, MarginSide::Upper).expect("critical GM");
        assert!(
            (freq - w1).abs() <= 1e-9 * w1,
            "τ = {tau}: ω {freq:e} vs {w1:e}"
        );
        let want = 2.0 * (1.0 + w1 * w1).sqrt();
        assert!(
            (factor - want).abs() <= 1e-9 * want,
            "τ = {tau}: {factor} vs {want}"
        );
        // Counts: every crossover on the grid's range is either enumerated
        // or counted in a warning (for τ ≥ 1e7 far too many to enumerate).
        if tau >= 1e7 {
            assert!(
                c.warnings.iter().any(|w| w.contains("not enumerated")),
                "τ = {tau}: {:?}",
                c.warnings
            );
            assert!(
                c.warnings.iter().any(|w| w.contains("none nearer to 0 dB")),
                "τ = {tau}: {:?}",
                c.warnings
            );
        }
        if tau == 1e3 {
            // ~τ·100/(2π) ≈ 15 900 crossovers below the grid's top, 100 rad/s:
            // all enumerated, nothing to warn about.
            let n = c.margins.gain_margins.len() as f64;
            let expected = ((100.0 * tau + 100f64.atan() - PI) / (2.0 * PI)).floor() + 1.0;
            assert!((n - expected).abs() <= 1.0, "{n} vs {expected}");
            assert!(c.warnings.is_empty(), "{:?}", c.warnings);
        }
    }
}

#[test]
fn integrator_with_any_delay() {
    // 1/s·e^{−sτ}: ω_gc = 1, PM = 90° − τ·180°/π (wrapped), phase
    // crossovers at ω_k = (π/2 + 2πk)/τ with |L| = 1/ω_k: GM factor ω_k.
    // Closed loop stable iff τ < π/2.
    for tau in DELAYS {
        let l = tf_loop(&[(&[1.0], &[1.0, 0.0])], tau);
        let stable = tau < FRAC_PI_2;
        let bode = if tau == 1e300 {
            Bode::Skip
        } else {
            Bode::Compute
        };
        let c = delay_case(l, stable, bode);
        assert!(
            c.grid_points <= MAX_AUTO_POINTS,
            "τ = {tau}: {}",
            c.grid_points
        );
        assert_eq!(c.margins.phase_margins.len(), 1, "τ = {tau}");
        let pm = &c.margins.phase_margins[0];
        assert!(
            (pm.freq - 1.0).abs() <= 1e-12,
            "τ = {tau}: ω_gc {}",
            pm.freq
        );
        if tau <= 1e9 {
            let phase = -FRAC_PI_2 - tau.rem_euclid(2.0 * PI);
            let mut want = 180.0 + phase.to_degrees();
            if want <= -180.0 {
                want += 360.0;
            }
            // ω_gc is exact to an ulp, which moves the delay's phase by τ·2.2e-16.
            let tol = 1e-6 + (tau * 2.5e-16).to_degrees();
            assert!(
                (pm.deg - want).abs() <= tol,
                "τ = {tau}: PM {} vs {want}",
                pm.deg
            );
        } else {
            assert!(
                c.warnings.iter().any(|w| w.contains("not meaningful")),
                "τ = {tau}: {:?}",
                c.warnings
            );
        }
        if stable {
            let theory = if tau == 0.0 { -FRAC_PI_2 } else { 0.0 };
            assert!(
                (c.bode_numeric - theory).abs() <= 1e-6 * c.bode_scale,
                "τ = {tau}: Bode integral {} vs {theory}",
                c.bode_numeric
            );
        }
        if tau <= 1e-3 {
            // Tiny delays: nothing truncated, nothing to warn about; for
            // τ = 1e-3 the crossovers with |L| ≥ 1e-5 are all enumerated
            // (GM = π/(2τ) first).
            assert!(c.warnings.is_empty(), "τ = {tau}: {:?}", c.warnings);
            if tau == 1e-3 {
                let (factor, _) = critical(&c.margins, MarginSide::Upper).expect("GM");
                let want = FRAC_PI_2 / tau;
                assert!((factor - want).abs() <= 1e-9 * want, "{factor} vs {want}");
            } else {
                assert!(c.margins.gain_margins.is_empty(), "τ = {tau}");
            }
            continue;
        }
        // The critical margins sit on both sides of ω_gc = 1: the last
        // crossover below (lower side) and the first above (upper side).
        let k_below = ((tau - FRAC_PI_2) / (2.0 * PI)).floor();
        let w_below = (FRAC_PI_2 + 2.0 * PI * k_below) / tau;
        let w_above = (FRAC_PI_2 + 2.0 * PI * (k_below + 1.0)) / tau;
        if tau <= 1e8 {
            let (f_lo, _) = critical(&c.margins, MarginSide::Lower).expect("lower GM");
            let (f_up, _) = critical(&c.margins, MarginSide::Upper).expect("upper GM");
            assert!(
                (f_lo - w_below).abs() <= 1e-9,
                "τ = {tau}: {f_lo} vs {w_below}"
            );
            assert!(
                (f_up - w_above).abs() <= 1e-9,
                "τ = {tau}: {f_up} vs {w_above}"
            );
        }
        if tau >= 1e7 {
            assert!(
                c.warnings.iter().any(|w| w.contains("not enumerated")),
                "τ = {tau}: {:?}",
                c.warnings
            );
        }
        if tau >= 1e9 {
            // Near ω_gc the delay's phase is beyond what the grid resolves:
            // the enumerated margins are not claimed to be the nearest.
            assert!(
                c.warnings.iter().any(|w| w.contains("may be nearer")),
                "τ = {tau}: {:?}",
                c.warnings
            );
        }
    }
}

#[test]
fn full_analysis_of_huge_delays_finishes() {
    // The whole analysis (stability included) answers for the largest
    // delays, with the grid bounded and the truncations in `warnings`.
    for tau in [1e8, 1e300] {
        let l = tf_loop(&[(&[0.5], &[1.0, 1.0])], tau);
        let r = within_30_s("analysis", move || analyze(&l, &AnalysisOptions::default()));
        let r = r.expect("analysis succeeds");
        assert!(r.grid.points <= MAX_AUTO_POINTS);
        assert!(
            r.warnings.iter().any(|w| w.contains("not enumerated")),
            "τ = {tau}: {:?}",
            r.warnings
        );
        let b = r.bode_integral.expect("Bode integral");
        assert!(
            b.numeric.abs() <= 1e-6 * b.positive_area.max(1.0),
            "{}",
            b.numeric
        );
    }
}

#[test]
fn averaged_oscillation_matches_theory_at_moderate_delays() {
    // 0.5/(s + 1)·e^{−sτ} with τ from 3e3 (the delay turns ~2 900 times
    // below the tail start: the averaged part is used, and its oscillation's
    // end terms are of order 1e-4, so a wrong one shows) up to 1e5.
    for tau in [3e3, 1e4, 1e5] {
        let l = tf_loop(&[(&[0.5], &[1.0, 1.0])], tau);
        let c = delay_case(l, true, Bode::Compute);
        assert!(
            c.warnings
                .iter()
                .any(|w| w.contains("mean over a delay period")),
            "τ = {tau}: {:?}",
            c.warnings
        );
        assert!(
            c.bode_numeric.abs() <= 1e-6 * c.bode_scale,
            "τ = {tau}: Bode integral {} vs 0",
            c.bode_numeric
        );
    }
}

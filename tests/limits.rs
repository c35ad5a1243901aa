//! Tests of `waterbed::limits` against independent references: the paper's
//! printed numbers (Grauer, NASA: Eq. 7 lines, Stein's X-29 point, Tables 2
//! and 4), closed forms written out here, and brute-force quadrature.

use std::f64::consts::{PI, SQRT_2};

use num_complex::Complex64;
use waterbed::analysis::{analyze, guaranteed_margins, AnalysisOptions};
use waterbed::limits::*;
use waterbed::lti::{Block, Delay, OpenLoop, TransferFunction};
use waterbed::Error;

fn round4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// The error's field path (the part before ": ").
fn field(e: &Error) -> String {
    match e {
        Error::InvalidInput { field, .. } | Error::Precondition { field, .. } => field.clone(),
        Error::Numerical { what, .. } => format!("numerical:{what}"),
        Error::Cancelled { .. } => "cancelled".into(),
        Error::DeadlineExceeded { .. } => "deadline".into(),
    }
}

fn tf(num: &[f64], den: &[f64]) -> Block {
    Block::Tf(TransferFunction::new(num, den).unwrap())
}

/// An X-29-class pitch loop: PI (0.4 (s + 4)/s), the 20.2 rad/s actuator
/// ram pole of Eq. 13, and a short-period airframe q/δ = (25s + 27.3)/
/// (s² + 2.2s − 16.8) with p_u = −1.1 + √18.01 ≈ 3.144 rad/s.
fn x29_like_plant() -> Vec<Block> {
    vec![
        tf(&[20.2], &[1.0, 20.2]),
        tf(&[25.0, 27.3], &[1.0, 2.2, -16.8]),
    ]
}

fn x29_like_loop() -> OpenLoop {
    let mut blocks = vec![tf(&[0.4, 1.6], &[1.0, 0.0])];
    blocks.extend(x29_like_plant());
    OpenLoop::new(blocks).unwrap()
}

// ------------------------------------------------------------------ stein

#[test]
fn stein_x29_design_point() {
    // Stein's X-29 point (paper §III.B): p_u = 6, Ω₁ = 3, Ω_a = 40 rad/s.
    let ms = stein_ms(6.0, 3.0, 40.0).unwrap();
    assert_eq!(round4(ms), 1.7267);
    assert!(rel(ms, ((PI * 6.0 + 3.0) / 40.0).exp()) < 1e-15);
}

#[test]
fn stein_inverses_round_trip() {
    let ms = stein_ms(6.0, 3.0, 40.0).unwrap();
    assert!(rel(stein_omega_a(6.0, 3.0, ms).unwrap(), 40.0) < 1e-12);
    assert!(rel(stein_omega_1(6.0, 40.0, ms).unwrap(), 3.0) < 1e-12);
    assert!(rel(stein_max_sum_pu(3.0, 40.0, ms).unwrap(), 6.0) < 1e-12);
    // The printed 1.7267 itself inverts to Stein's bandwidths within its rounding.
    assert!(rel(stein_omega_a(6.0, 3.0, 1.7267).unwrap(), 40.0) < 1e-4);
}

#[test]
fn eq7_margin_lines() {
    let gm = ms_for_gain_margin_db(6.0).unwrap();
    let pm = ms_for_phase_margin_deg(45.0).unwrap();
    assert_eq!(round4(gm), 2.0048);
    assert_eq!(round4(pm), 1.3066);
    // Closed forms, and the analysis' own Eq. 7 evaluated at those levels.
    let k = 10f64.powf(6.0 / 20.0);
    assert!(rel(gm, k / (k - 1.0)) < 1e-15);
    let g = guaranteed_margins(gm);
    assert!((g.gain_margin_upper_db.unwrap() - 6.0).abs() < 1e-12);
    assert!((guaranteed_margins(pm).phase_margin_deg - 45.0).abs() < 1e-12);
    // Lower side (Eq. 7b): k_m ≤ M_s/(M_s + 1) ⇒ M_s = k/(1 − k).
    let lo = ms_for_gain_margin_db(-6.0).unwrap();
    let k = 10f64.powf(-6.0 / 20.0);
    assert!(rel(lo, k / (1.0 - k)) < 1e-15);
    assert!((guaranteed_margins(lo).gain_margin_lower_db + 6.0).abs() < 1e-12);
}

#[test]
fn stein_terms_sum_to_the_bode_integral() {
    let ms = stein_ms(6.0, 3.0, 40.0).unwrap();
    let t = stein_terms(3.0, 40.0, ms).unwrap();
    assert!(rel(t.low, 3.0 * (ms.ln() - 1.0)) < 1e-15);
    assert!(rel(t.mid, 37.0 * ms.ln()) < 1e-15);
    assert_eq!(t.high, 0.0);
    assert!(rel(t.total, 6.0 * PI) < 1e-14);
}

#[test]
fn stein_bad_input_names_the_field() {
    let cases: Vec<(waterbed::Result<f64>, &str)> = vec![
        (stein_ms(6.0, 3.0, 0.0), "omega_a"),
        (stein_ms(6.0, -3.0, 40.0), "omega_1"),
        (stein_ms(6.0, 3.0, f64::NAN), "omega_a"),
        (stein_ms(f64::NAN, 3.0, 40.0), "p_u"),
        (stein_ms(-1.0, 3.0, 40.0), "p_u"),
        (stein_ms(6.0, 50.0, 40.0), "omega_1"),
        (stein_omega_a(6.0, 3.0, 1.0), "ms"),
        (stein_omega_a(6.0, 3.0, 0.5), "ms"),
        (stein_omega_1(6.0, 40.0, f64::INFINITY), "ms"),
        (stein_max_sum_pu(3.0, 40.0, 1.0), "ms"),
        (stein_omega_a(6.0, f64::INFINITY, 1.7), "omega_1"),
        (stein_max_sum_pu(3.0, -40.0, 1.7), "omega_a"),
        (ms_for_gain_margin_db(0.0), "gain_margin_db"),
        (ms_for_phase_margin_deg(f64::NAN), "phase_margin_deg"),
        (ms_for_phase_margin_deg(200.0), "phase_margin_deg"),
        // Valid but extreme: the answer would overflow.
        (stein_ms(6.0, 1e-300, 1e-300), "omega_a"),
        (ms_for_gain_margin_db(1e-300), "gain_margin_db"),
        (ms_for_phase_margin_deg(1e-320), "phase_margin_deg"),
    ];
    for (i, (r, want)) in cases.into_iter().enumerate() {
        let e = r.expect_err(&format!("case {i} should fail"));
        assert_eq!(field(&e), want, "case {i}: {e}");
    }
}

#[test]
fn stein_inverses_refuse_negative_or_meaningless_answers() {
    // Σp_u = 6 at Ω_a = 40 alone forces M_s ≥ e^{6π/40} = 1.60: Ω₁ would be negative.
    let e = stein_omega_1(6.0, 40.0, 1.5).unwrap_err();
    assert_eq!(field(&e), "ms");
    assert!(e.to_string().contains("unattainable"), "{e}");
    // A stable plant still needs M_s ≥ e^{Ω₁/Ω_a}: negative Σp_u.
    let e = stein_max_sum_pu(3.0, 40.0, 1.05).unwrap_err();
    assert!(e.to_string().contains("negative"), "{e}");
    // Ω_a below Ω₁ is not an Eq. 11 shape.
    let e = stein_omega_a(6.0, 3.0, 1e6).unwrap_err();
    assert!(e.to_string().contains("Ω₁"), "{e}");
}

// -------------------------------------------------------------- bandwidth

#[test]
fn hardware_bandwidth_names_the_binding_source() {
    let hw = HardwareLimits {
        actuator_bandwidth: Some(20.2),
        structural_mode: Some(70.0),
        sample_rate_hz: Some(40.0),
        ..Default::default()
    };
    let h = hardware_bandwidth(&hw).unwrap().unwrap();
    assert_eq!(h.value, 20.2);
    assert_eq!(h.source, BandwidthSource::Actuator);
    assert_eq!(h.candidates.len(), 3);
    // Sampling rule: 2π·40/10 = 25.13 rad/s; with divisor 2 it is the 126 rad/s Nyquist frequency.
    let s = HardwareLimits {
        sample_rate_hz: Some(40.0),
        structural_mode: Some(70.0),
        ..Default::default()
    };
    let h = hardware_bandwidth(&s).unwrap().unwrap();
    assert_eq!(h.source, BandwidthSource::Sampling);
    assert!(rel(h.value, 2.0 * PI * 4.0) < 1e-15);
    let ny = HardwareLimits {
        sample_divisor: Some(2.0),
        ..s
    };
    let h = hardware_bandwidth(&ny).unwrap().unwrap();
    assert_eq!(h.source, BandwidthSource::StructuralMode);
    assert!(hardware_bandwidth(&HardwareLimits::default())
        .unwrap()
        .is_none());
}

#[test]
fn hardware_bandwidth_bad_input() {
    let bad = [
        (
            HardwareLimits {
                actuator_bandwidth: Some(0.0),
                ..Default::default()
            },
            "actuator_bandwidth",
        ),
        (
            HardwareLimits {
                structural_mode: Some(-5.0),
                ..Default::default()
            },
            "structural_mode",
        ),
        (
            HardwareLimits {
                sample_rate_hz: Some(f64::NAN),
                ..Default::default()
            },
            "sample_rate_hz",
        ),
        (
            HardwareLimits {
                available_bandwidth: Some(f64::INFINITY),
                ..Default::default()
            },
            "available_bandwidth",
        ),
        (
            HardwareLimits {
                sample_rate_hz: Some(40.0),
                sample_divisor: Some(1.5),
                ..Default::default()
            },
            "sample_divisor",
        ),
    ];
    for (hw, want) in bad {
        assert_eq!(field(&hardware_bandwidth(&hw).unwrap_err()), want);
    }
}

#[test]
fn effective_bandwidth_inverts_stein() {
    let ms = stein_ms(6.0, 3.0, 40.0).unwrap();
    assert!(rel(effective_bandwidth(6.0, 3.0, ms).unwrap(), 40.0) < 1e-12);
    assert_eq!(
        field(&effective_bandwidth(6.0, 3.0, 1.0).unwrap_err()),
        "ms"
    );
}

// -------------------------------------------------------------- prototype

/// Eq. 11 written out independently of the library.
fn eq11(w: f64, o1: f64, oa: f64, ms: f64) -> f64 {
    if w <= o1 {
        ms * w / o1
    } else if w <= oa {
        ms
    } else {
        1.0
    }
}

/// The full Eq. 16 transfer function at jω, all-pass factor included.
fn eq16(w: f64, o1: f64, o2: f64, oa: f64, pu: f64) -> f64 {
    let s = Complex64::new(0.0, w);
    let v = s / (s + o1) * (s * s + SQRT_2 * oa * s + oa * oa)
        / (s * s + SQRT_2 * o2 * s + o2 * o2)
        * (s - pu)
        / (s + pu);
    v.norm()
}

#[test]
fn ideal_fit_recovers_exact_eq11() {
    let (o1, oa) = (3.0, 40.0);
    let ms = ((PI * 6.0 + 3.0) / 40.0).exp();
    // Default grid: Ω₁ is continuous in J and exact; Ω_a only to its sample interval.
    let opts = FitOptions::default();
    let s = SensitivitySamples::from_fn(|w| eq11(w, o1, oa, ms), &opts).unwrap();
    let f = fit_ideal(&s, ms, &opts).unwrap();
    assert!(rel(f.omega_1, o1) < 1e-6, "{f:?}");
    assert!(
        f.omega_a_range.low <= oa && oa <= f.omega_a_range.high.unwrap(),
        "{f:?}"
    );
    assert!(
        f.cost < 1e-10 && f.converged && f.warnings.is_empty(),
        "{f:?}"
    );
    // A grid fine enough that one interval is < 1e-3 wide recovers Ω_a to 1e-3.
    let fine = FitOptions {
        points: 5000,
        ..FitOptions::default()
    };
    let s = SensitivitySamples::from_fn(|w| eq11(w, o1, oa, ms), &fine).unwrap();
    let f = fit_ideal(&s, ms, &fine).unwrap();
    assert!(rel(f.omega_1, o1) < 1e-6, "{f:?}");
    assert!(rel(f.omega_a, oa) < 1e-3, "{f:?}");
}

#[test]
fn ideal_fit_with_fixed_omega_1_places_the_step() {
    let ms = 1.8;
    let s =
        SensitivitySamples::from_fn(|w| eq11(w, 4.0, 25.0, ms), &FitOptions::default()).unwrap();
    let f = fit_ideal_fixed_omega_1(&s, ms, 4.0).unwrap();
    assert!(f.omega_a_range.low <= 25.0 && 25.0 <= f.omega_a_range.high.unwrap());
    assert!(f.cost < 1e-12);
}

#[test]
fn realizable_fit_recovers_eq16() {
    let (o1, o2, oa) = (3.0, 30.0, 40.0);
    let opts = FitOptions::default();
    let s = SensitivitySamples::from_fn(|w| eq16(w, o1, o2, oa, 6.0), &opts).unwrap();
    let f = fit_realizable(&s, &opts).unwrap();
    assert!(rel(f.omega_1, o1) < 1e-3, "{f:?}");
    assert!(rel(f.omega_2, o2) < 1e-3, "{f:?}");
    assert!(rel(f.omega_a, oa) < 1e-3, "{f:?}");
    assert!(f.converged && f.warnings.is_empty(), "{f:?}");
    // The fitted peak is the prototype's own maximum (checked on a dense grid).
    let dense = (0..20001)
        .map(|k| 10f64.powf(-1.0 + 3.0 * k as f64 / 20000.0))
        .map(|w| eq16(w, o1, o2, oa, 6.0))
        .fold(0.0, f64::max);
    assert!(rel(f.peak, dense) < 1e-6, "{} vs {dense}", f.peak);
}

#[test]
fn realizable_fit_warns_when_omega_1_exceeds_omega_2() {
    // Exact Eq. 16 at the paper's X-59 estimates (30.8, 11.7, 31.1), where Ω₁ > Ω₂.
    let opts = FitOptions::default();
    let s = SensitivitySamples::from_fn(|w| eq16(w, 30.8, 11.7, 31.1, 3.1), &opts).unwrap();
    let f = fit_realizable(&s, &opts).unwrap();
    assert!(
        rel(f.omega_1, 30.8) < 1e-3 && rel(f.omega_2, 11.7) < 1e-3,
        "{f:?}"
    );
    assert!(rel(f.omega_a, 31.1) < 1e-3, "{f:?}");
    assert!(
        f.warnings
            .iter()
            .any(|w| w.contains("Ω₁") && w.contains("Ω₂")),
        "{f:?}"
    );
}

#[test]
fn prototype_bad_input_names_the_field() {
    let good: Vec<(f64, f64)> = (1..=10).map(|k| (k as f64, 1.0 + 0.1 * k as f64)).collect();
    let mut nan = good.clone();
    nan[2].1 = f64::NAN;
    let mut neg_w = good.clone();
    neg_w[0].0 = -1.0;
    let mut unsorted = good.clone();
    unsorted[5].0 = 1.5;
    assert_eq!(
        field(&SensitivitySamples::from_pairs(&nan).unwrap_err()),
        "samples[2].mag"
    );
    assert_eq!(
        field(&SensitivitySamples::from_pairs(&neg_w).unwrap_err()),
        "samples[0].w"
    );
    assert_eq!(
        field(&SensitivitySamples::from_pairs(&unsorted).unwrap_err()),
        "samples[5].w"
    );
    assert_eq!(
        field(&SensitivitySamples::from_pairs(&good[..2]).unwrap_err()),
        "samples"
    );
    let s = SensitivitySamples::from_pairs(&good).unwrap();
    assert_eq!(
        field(&fit_ideal(&s, 1.0, &FitOptions::default()).unwrap_err()),
        "ms"
    );
    assert_eq!(
        field(&fit_ideal(&s, f64::NAN, &FitOptions::default()).unwrap_err()),
        "ms"
    );
    let bad_grid = FitOptions {
        w_min: 0.0,
        ..FitOptions::default()
    };
    assert_eq!(
        field(&SensitivitySamples::from_fn(|_| 1.0, &bad_grid).unwrap_err()),
        "frequencies.w_min"
    );
    let bad_grid = FitOptions {
        w_max: 0.05,
        ..FitOptions::default()
    };
    assert_eq!(
        field(&SensitivitySamples::from_fn(|_| 1.0, &bad_grid).unwrap_err()),
        "frequencies.w_max"
    );
}

// ------------------------------------------------------------------ cloud

fn table2() -> Vec<CloudPoint> {
    [
        (1.51, 1.3),
        (1.52, 1.3),
        (2.86, 1.8),
        (3.05, 1.7),
        (5.12, 2.7),
        (5.18, 2.0),
    ]
    .iter()
    .map(|&(p_u, ms)| CloudPoint { p_u, ms })
    .collect()
}

/// The line through points i and j of the cloud, in (x = p_u, y = ln M_s).
fn line_through(pts: &[CloudPoint], i: usize, j: usize) -> (f64, f64) {
    let (x1, y1, x2, y2) = (pts[i].p_u, pts[i].ms.ln(), pts[j].p_u, pts[j].ms.ln());
    let a = (y2 - y1) / (x2 - x1);
    (a, y1 - a * x1)
}

#[test]
fn cloud_fit_on_table2() {
    let pts = table2();
    let f = fit_cloud(&pts).unwrap();
    let at = |l: &CloudLine, x: f64| l.a * x + l.b;
    for p in &pts {
        let y = p.ms.ln();
        assert!(at(&f.lower, p.p_u) <= y + 1e-9, "lower above {p:?}");
        assert!(at(&f.upper, p.p_u) >= y - 1e-9, "upper below {p:?}");
    }
    let xm = pts.iter().map(|p| p.p_u).sum::<f64>() / 6.0;
    assert!(at(&f.lower, xm) <= at(&f.mean, xm) && at(&f.mean, xm) <= at(&f.upper, xm));

    // Independent references: the mean is ordinary least squares; the bounds
    // are the lower/upper convex-hull edges over the mean p_u (3.207):
    // models 2–6 below, models 3–5 above.
    let ys: Vec<f64> = pts.iter().map(|p| p.ms.ln()).collect();
    let ym = ys.iter().sum::<f64>() / 6.0;
    let sxy: f64 = pts
        .iter()
        .zip(&ys)
        .map(|(p, y)| (p.p_u - xm) * (y - ym))
        .sum();
    let sxx: f64 = pts.iter().map(|p| (p.p_u - xm).powi(2)).sum();
    assert!(rel(f.mean.a, sxy / sxx) < 1e-12);
    assert!(rel(f.mean.b, ym - sxy / sxx * xm) < 1e-12);
    let (al, bl) = line_through(&pts, 1, 5);
    let (au, bu) = line_through(&pts, 2, 4);
    assert!(
        rel(f.lower.a, al) < 1e-9 && rel(f.lower.b, bl) < 1e-9,
        "{:?}",
        f.lower
    );
    assert!(
        rel(f.upper.a, au) < 1e-9 && rel(f.upper.b, bu) < 1e-9,
        "{:?}",
        f.upper
    );
    assert_eq!(f.lower.residuals.on_line, 2);
    assert_eq!(f.upper.residuals.on_line, 2);
    assert!(rel(f.upper.omega_a, PI / au) < 1e-12);
    assert!(rel(f.upper.omega_1.unwrap(), PI * bu / au) < 1e-12);

    // Table 4 (fitted by the paper to unrounded M_s; see the cloud.rs docs):
    // the Ω_a of the upper and mean lines agree within 1.2 % and 6 %.
    assert!(rel(f.upper.omega_a, 17.3) < 0.015, "{}", f.upper.omega_a);
    assert!(rel(f.mean.omega_a, 21.4) < 0.065, "{}", f.mean.omega_a);
    assert!(f.lower.omega_a < 29.5 && f.lower.omega_a > f.mean.omega_a);
    println!(
        "Table 2 fit: upper {:.3}/{:.2}  mean {:.3}/{:.2}  lower {:.3}/{:.2}",
        f.upper.omega_1.unwrap(),
        f.upper.omega_a,
        f.mean.omega_1.unwrap(),
        f.mean.omega_a,
        f.lower.omega_1.unwrap(),
        f.lower.omega_a
    );
}

#[test]
fn cloud_fit_on_1303_synthetic_points_bounds_every_point() {
    // Eq. 12c with Ω₁ ∈ [2, 19] and Ω_a ∈ [14, 23] (the X-59 ranges of
    // Fig. 10), deterministic pseudo-random scatter.
    let mut seed: u64 = 0x2545_f491_4f6c_dd1d;
    let mut unif = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let pts: Vec<CloudPoint> = (0..1303)
        .map(|_| {
            let p_u = 0.5 + 2.6 * unif();
            let (o1, oa) = (2.0 + 17.0 * unif(), 14.0 + 9.0 * unif());
            CloudPoint {
                p_u,
                ms: ((PI * p_u + o1) / oa).exp(),
            }
        })
        .collect();
    let f = fit_cloud(&pts).unwrap();
    for p in &pts {
        let y = p.ms.ln();
        assert!(f.lower.a * p.p_u + f.lower.b <= y + 1e-9);
        assert!(f.upper.a * p.p_u + f.upper.b >= y - 1e-9);
    }
    assert!(f.lower.residuals.on_line >= 1 && f.upper.residuals.on_line >= 1);
}

#[test]
fn cloud_bad_input_names_the_field() {
    let mut pts = table2();
    assert_eq!(field(&fit_cloud(&[]).unwrap_err()), "points");
    let same: Vec<CloudPoint> = (0..4)
        .map(|k| CloudPoint {
            p_u: 2.0,
            ms: 1.0 + k as f64,
        })
        .collect();
    let e = fit_cloud(&same).unwrap_err();
    assert_eq!(field(&e), "points");
    assert!(e.to_string().contains("distinct"), "{e}");
    pts[3].ms = f64::NAN;
    assert_eq!(field(&fit_cloud(&pts).unwrap_err()), "points[3].ms");
    pts[3].ms = 0.0;
    assert_eq!(field(&fit_cloud(&pts).unwrap_err()), "points[3].ms");
    pts[3].ms = 1.7;
    pts[1].p_u = f64::INFINITY;
    assert_eq!(field(&fit_cloud(&pts).unwrap_err()), "points[1].p_u");
    // M_s falling with p_u: no bandwidth (a ≤ 0), reported, not returned negative.
    let falling = [
        CloudPoint { p_u: 1.0, ms: 3.0 },
        CloudPoint { p_u: 4.0, ms: 1.5 },
    ];
    let e = fit_cloud(&falling).unwrap_err();
    assert_eq!(field(&e), "points");
    assert!(e.to_string().contains("slope"), "{e}");
}

// ----------------------------------------------------------------- floors

#[test]
fn floor_of_rhp_zero_and_pole_is_attained() {
    // P = (s − 26)/(s − 6): M_s ≥ |z + p|/|z − p| = 32/20.
    let plant = OpenLoop::new(vec![tf(&[1.0, -26.0], &[1.0, -6.0])]).unwrap();
    let f = plant_floor(&plant).unwrap();
    assert!(rel(f.ms_floor, 1.6) < 1e-12, "{f:?}");
    assert!(rel(f.mt_floor, 1.6) < 1e-12, "{f:?}");
    assert_eq!(f.basis, FloorBasis::Plant);

    // K = −3/8 stabilises (closed-loop pole −6) and makes S = 1.6 (s − 6)/(s + 6), all-pass.
    let l = OpenLoop::new(vec![tf(&[-0.375], &[1.0]), tf(&[1.0, -26.0], &[1.0, -6.0])]).unwrap();
    let a = analyze(&l, &AnalysisOptions::default()).unwrap();
    assert!(a.closed_loop_stable);
    assert!(rel(a.ms, 1.6) < 1e-9, "M_s = {}", a.ms);
    assert!(
        a.bode_integral.is_none(),
        "biproper loop: no Bode integral expected"
    );

    // Every stabilising constant gain K ∈ (−1, −3/13) has M_s = max(6/|6 + 26K|, 1/|1 + K|) ≥ 1.6.
    for k in 1..200 {
        let g = -1.0 + (1.0 - 3.0 / 13.0) * k as f64 / 200.0;
        let ms = (6.0 / (6.0 + 26.0 * g).abs()).max(1.0 / (1.0 + g).abs());
        assert!(ms >= 1.6 - 1e-12, "K = {g}: {ms}");
    }
}

#[test]
fn floor_with_delay_bounds_t_and_s() {
    // G = e^{−θs}/(s − p): M_t ≥ e^{pθ} (a bound on T), M_s ≥ e^{pθ} − 1.
    let (p, theta) = (1.0, 0.5);
    let plant = OpenLoop::new(vec![
        tf(&[1.0], &[1.0, -p]),
        Block::Delay(Delay::new(theta).unwrap()),
    ])
    .unwrap();
    let f = plant_floor(&plant).unwrap();
    assert!(rel(f.mt_floor, (p * theta).exp()) < 1e-14);
    assert!(
        rel(f.ms_floor, 1.0) < 1e-14,
        "strictly proper: M_s ≥ 1 beats e^0.5 − 1 {f:?}"
    );
    let big = OpenLoop::new(vec![
        tf(&[1.0], &[1.0, -p]),
        Block::Delay(Delay::new(1.2).unwrap()),
    ])
    .unwrap();
    let f = plant_floor(&big).unwrap();
    assert!(rel(f.ms_floor, 1.2f64.exp() - 1.0) < 1e-14, "{f:?}");
    assert!(f.ms_theorem.contains("M_t floor - 1"));

    // A stabilising controller (K = 1.3 for θ = 0.2) respects both floors.
    let l = OpenLoop::new(vec![
        tf(&[1.3], &[1.0]),
        tf(&[1.0], &[1.0, -p]),
        Block::Delay(Delay::new(0.2).unwrap()),
    ])
    .unwrap();
    let a = analyze(&l, &AnalysisOptions::default()).unwrap();
    assert!(a.closed_loop_stable);
    let plant = OpenLoop::new(vec![
        tf(&[1.0], &[1.0, -p]),
        Block::Delay(Delay::new(0.2).unwrap()),
    ])
    .unwrap();
    let f = plant_floor(&plant).unwrap();
    assert!(
        a.mt >= f.mt_floor && a.ms >= f.ms_floor,
        "{} {} vs {f:?}",
        a.ms,
        a.mt
    );
}

#[test]
fn floor_products_over_complex_pairs() {
    // RHP zeros 1 ± 2j, RHP poles 3 and 0.5: each zero's S-bound is Π |z + p̄|/|z − p|.
    let z = [Complex64::new(1.0, 2.0), Complex64::new(1.0, -2.0)];
    let p = [
        Complex64::new(3.0, 0.0),
        Complex64::new(0.5, 0.0),
        Complex64::new(-4.0, 0.0),
    ];
    let f = sensitivity_floor(&p, &z, 0.0, true).unwrap();
    let zb = |zz: Complex64| {
        ((zz + 3.0).norm() / (zz - 3.0).norm()) * ((zz + 0.5).norm() / (zz - 0.5).norm())
    };
    let pb = |pp: f64| {
        let pp = Complex64::new(pp, 0.0);
        z.iter()
            .map(|zz| (pp + zz.conj()).norm() / (pp - zz).norm())
            .product::<f64>()
    };
    assert!(rel(f.ms_floor, zb(z[0]).max(pb(3.0).max(pb(0.5)) - 1.0)) < 1e-14);
    assert!(rel(f.mt_floor, pb(3.0).max(pb(0.5)).max(zb(z[0]) - 1.0)) < 1e-14);
    assert_eq!(f.rhp_poles.len(), 2);
}

#[test]
fn floor_bad_input() {
    let e = sensitivity_floor(
        &[Complex64::new(2.0, 0.0)],
        &[Complex64::new(2.0, 0.0)],
        0.0,
        true,
    )
    .unwrap_err();
    assert_eq!(field(&e), "plant");
    let e = sensitivity_floor(&[Complex64::new(f64::NAN, 0.0)], &[], 0.0, true).unwrap_err();
    assert_eq!(field(&e), "poles[0]");
    let e = sensitivity_floor(&[], &[], -0.1, true).unwrap_err();
    assert_eq!(field(&e), "delay");
    let improper = OpenLoop::new(vec![tf(&[1.0, 0.0, 1.0], &[1.0, -1.0])]).unwrap();
    assert_eq!(field(&plant_floor(&improper).unwrap_err()), "plant");
}

// ----------------------------------------------------------------- report

#[test]
fn report_on_an_x29_like_loop() {
    let l = x29_like_loop();
    let a = analyze(&l, &AnalysisOptions::default()).unwrap();
    assert!(a.closed_loop_stable);
    let plant = OpenLoop::new(x29_like_plant()).unwrap();
    let hw = HardwareLimits {
        actuator_bandwidth: Some(20.2),
        sample_rate_hz: Some(40.0),
        ..Default::default()
    };
    let r = limit_report(&l, &a, Some(&plant), &hw, None).unwrap();
    let pu = -1.1 + 18.01f64.sqrt();
    assert!(rel(r.sum_unstable_real, pu) < 1e-9);
    assert_eq!(r.omega_1_source, Omega1Source::Estimated);
    assert_eq!(r.omega_a.used_for_stein, Some(OmegaASource::Hardware));
    assert_eq!(r.omega_a.value_for_stein, Some(20.2));
    let stein = ((PI * pu + r.omega_1) / 20.2).exp();
    assert!(rel(r.stein_ms.unwrap(), stein) < 1e-9);
    assert!(rel(r.ratio.unwrap(), a.ms / stein) < 1e-9);
    assert!(rel(r.log_ratio.unwrap(), a.ms.ln() / stein.ln()) < 1e-9);
    let floor = r.floor.as_ref().unwrap();
    assert_eq!(floor.basis, FloorBasis::Plant);
    assert!(a.ms >= floor.ms_floor);

    // Ω₁ by its definition: the line M_s ω/Ω₁ bounds |S| on (0, Ω₁] and touches it.
    let s_mag = |w: f64| 1.0 / (1.0 + l.response(w)).norm();
    let wp = a.ms_freq.unwrap();
    let mut touch = f64::INFINITY;
    for k in 0..=4000 {
        let w = wp * 10f64.powf(-4.0 + 4.0 * k as f64 / 4000.0);
        let ratio = a.ms * w / (r.omega_1 * s_mag(w));
        if w <= r.omega_1 {
            assert!(ratio >= 1.0 - 1e-9, "line below |S| at {w}");
        }
        touch = touch.min(ratio);
    }
    assert!((touch - 1.0).abs() < 1e-6, "{touch}");

    // Decomposition: the three bands add up to the analysis' integral, and
    // the low band agrees with a brute-force Simpson rule in ln ω.
    let d = &r.decomposition;
    let total = a.bode_integral.as_ref().unwrap().numeric;
    let achieved_low = d.achieved_low.expect("a finite low band");
    assert!(
        (achieved_low + d.achieved_mid.unwrap() + d.achieved_high.unwrap() - total).abs() < 1e-9
    );
    assert!(rel(d.theory_total, PI * pu) < 1e-12);
    let simpson = |lo: f64, hi: f64| {
        let n = 200_000;
        let h = (hi.ln() - lo.ln()) / n as f64;
        let f = |u: f64| -(1.0 + l.response(u.exp())).norm().ln() * u.exp();
        let mut s = f(lo.ln()) + f(hi.ln());
        for k in 1..n {
            s += f(lo.ln() + k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * h / 3.0
    };
    let low = simpson(1e-9, r.omega_1);
    assert!((achieved_low - low).abs() < 1e-6, "{achieved_low} vs {low}");
    let mid = simpson(r.omega_1, 20.2);
    assert!((d.achieved_mid.unwrap() - mid).abs() < 1e-6);
    let st = d.stein.unwrap();
    assert!(rel(st.total, PI * pu) < 1e-9);

    // JSON: snake_case contract.
    let v = serde_json::to_value(&r).unwrap();
    for key in [
        "sum_unstable_real",
        "omega_1",
        "omega_a",
        "stein_ms",
        "achieved_ms",
        "ratio",
        "log_ratio",
        "floor",
        "decomposition",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    for key in ["hardware", "effective", "fitted", "used_for_stein"] {
        assert!(v["omega_a"].get(key).is_some(), "missing omega_a.{key}");
    }
    assert_eq!(v["omega_a"]["hardware"]["source"], "actuator");
}

#[test]
fn report_uses_the_fitted_bandwidth_without_hardware() {
    let l = x29_like_loop();
    let a = analyze(&l, &AnalysisOptions::default()).unwrap();
    let r = limit_report(&l, &a, None, &HardwareLimits::default(), Some(3.0)).unwrap();
    assert_eq!(r.omega_1, 3.0);
    assert_eq!(r.omega_1_source, Omega1Source::Given);
    assert_eq!(r.omega_a.used_for_stein, Some(OmegaASource::Fitted));
    let fitted = r.omega_a.fitted.as_ref().unwrap().omega_a;
    assert_eq!(r.omega_a.value_for_stein, Some(fitted));
    assert!(
        rel(
            r.stein_ms.unwrap(),
            ((PI * a.sum_unstable_real + 3.0) / fitted).exp()
        ) < 1e-12
    );
    assert_eq!(r.floor.as_ref().unwrap().basis, FloorBasis::Loop);
    let eff = (PI * a.sum_unstable_real + 3.0) / a.ms.ln();
    assert!(rel(r.omega_a.effective.unwrap(), eff) < 1e-12);
}

#[test]
fn report_bad_input() {
    let l = x29_like_loop();
    let a = analyze(&l, &AnalysisOptions::default()).unwrap();
    let hw = HardwareLimits::default();
    assert_eq!(
        field(&limit_report(&l, &a, None, &hw, Some(0.0)).unwrap_err()),
        "omega_1"
    );
    assert_eq!(
        field(&limit_report(&l, &a, None, &hw, Some(f64::NAN)).unwrap_err()),
        "omega_1"
    );
    let bad_hw = HardwareLimits {
        actuator_bandwidth: Some(-20.0),
        ..Default::default()
    };
    assert_eq!(
        field(&limit_report(&l, &a, None, &bad_hw, None).unwrap_err()),
        "hardware.actuator_bandwidth"
    );
    // Too little gain: the short-period pole stays unstable in closed loop.
    let weak = OpenLoop::new(vec![
        tf(&[0.01], &[1.0]),
        tf(&[25.0, 27.3], &[1.0, 2.2, -16.8]),
    ])
    .unwrap();
    let aw = analyze(&weak, &AnalysisOptions::default()).unwrap();
    assert!(!aw.closed_loop_stable);
    assert_eq!(
        field(&limit_report(&weak, &aw, None, &hw, None).unwrap_err()),
        "analysis.closed_loop_stable"
    );
}

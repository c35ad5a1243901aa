//! Discrete loops: c2d and the unit-circle analysis against python-control
//! (tests/golden/gen_discrete.py: `sample_system`, discrete
//! `stability_margins`, a dense M_s reference), closed forms, the discrete
//! Bode integral on random loops, and refusals naming the field.

mod common;

use num_complex::Complex64;
use proptest::prelude::*;
use serde::Deserialize;
use waterbed::analysis::{analyze_discrete, AnalysisOptions, AnalysisReport};
use waterbed::job::{run_analyze, AnalyzeJob};
use waterbed::lti::{BlockSpec, DiscreteBlock, DiscreteLoop, LoopSpec};

const GOLDEN: &str = include_str!("golden/discrete.json");

#[derive(Deserialize)]
struct Golden {
    sampled: Vec<Sampled>,
    loops: Vec<GoldenLoop>,
}

#[derive(Deserialize)]
struct Sampled {
    name: String,
    block: BlockSpec,
    thetas: Vec<f64>,
    response: Vec<[f64; 2]>,
}

#[derive(Deserialize)]
struct GoldenLoop {
    name: String,
    #[serde(rename = "loop")]
    spec: LoopSpec,
    dt: f64,
    gm: Vec<Option<f64>>,
    wpc: Vec<Option<f64>>,
    gm_residual: Vec<Option<f64>>,
    phase_crossovers: Vec<[f64; 2]>,
    gain_crossovers: Vec<[f64; 2]>,
    pm: Vec<Option<f64>>,
    wgc: Vec<Option<f64>>,
    closed_loop_stable: bool,
    ms: f64,
    ms_freq: f64,
}

fn golden() -> Golden {
    serde_json::from_str(GOLDEN).expect("golden/discrete.json parses")
}

fn analyze_spec(spec: &LoopSpec) -> AnalysisReport {
    let job = AnalyzeJob {
        loop_spec: spec.clone(),
        grid: None,
        limits: None,
        disk_skews: None,
        requirements: None,
        time_response: None,
    };
    run_analyze(&job).expect("discrete analysis").analysis
}

#[test]
fn c2d_matches_python_control_sample_system() {
    let mut worst: f64 = 0.0;
    for case in golden().sampled {
        let block = case.block.to_discrete_block().expect(&case.name);
        for (theta, want) in case.thetas.iter().zip(&case.response) {
            let want = Complex64::new(want[0], want[1]);
            let got = block.eval(Complex64::from_polar(1.0, *theta));
            let err = (got - want).norm() / want.norm();
            worst = worst.max(err);
            assert!(
                err < 1e-9,
                "{} at θ = {theta}: {got} vs {want} ({err:.1e})",
                case.name
            );
        }
    }
    eprintln!("c2d vs python-control sample_system: worst relative error {worst:.1e}");
}

#[test]
fn margins_and_peaks_match_python_control() {
    for case in golden().loops {
        let r = analyze_spec(&case.spec);
        let name = &case.name;
        assert_eq!(r.sample_time, Some(case.dt), "{name}");
        assert_eq!(r.closed_loop_stable, case.closed_loop_stable, "{name}");
        common::assert_rel(&format!("{name} M_s"), r.ms, case.ms, 1e-9);
        common::assert_rel(
            &format!("{name} M_s frequency"),
            r.ms_freq.expect("finite peak"),
            case.ms_freq,
            1e-5,
        );
        // Against the dense reference: every crossover, to 1e-8.
        for &[w, gm] in &case.phase_crossovers {
            let m = r
                .gain_margins
                .iter()
                .find(|m| (m.freq - w).abs() <= 1e-8 * w)
                .unwrap_or_else(|| panic!("{name}: no gain margin at {w}: {:?}", r.gain_margins));
            common::assert_rel(&format!("{name} gain margin at {w}"), m.factor, gm, 1e-8);
        }
        for &[w, pm] in &case.gain_crossovers {
            let m = r
                .phase_margins
                .iter()
                .find(|m| (m.freq - w).abs() <= 1e-8 * w)
                .unwrap_or_else(|| panic!("{name}: no phase margin at {w}"));
            assert!((m.deg - pm).abs() < 1e-7, "{name}: {} vs {pm}", m.deg);
            let samples = m.delay_margin_samples.expect("discrete delay margin");
            common::assert_rel(
                "delay margin in samples",
                samples * case.dt,
                m.delay_margin,
                1e-12,
            );
        }
        assert_eq!(r.phase_margins.len(), case.gain_crossovers.len(), "{name}");
        // Against python-control's stability_margins: its crossovers at
        // ω = 0 (the dense grid starts above 0) and wherever its own
        // crossover satisfies Im L = 0 to 1e-6. It reports gm ≈ 1e-8 at
        // ω = 0 for a loop with an integrator, where L is infinite, not on
        // the negative real axis: no margin there.
        let mut at_dc = 0;
        for ((gm, w), res) in case.gm.iter().zip(&case.wpc).zip(&case.gm_residual) {
            let (Some(gm), Some(w)) = (*gm, *w) else {
                continue;
            };
            if gm < 1e-6 || (w > 0.0 && !res.is_some_and(|x| x < 1e-6)) {
                continue;
            }
            at_dc += usize::from(w == 0.0);
            let m = r
                .gain_margins
                .iter()
                .find(|m| (m.freq - w).abs() <= 1e-6 * w.max(1.0))
                .unwrap_or_else(|| panic!("{name}: no gain margin at {w}: {:?}", r.gain_margins));
            common::assert_rel(
                &format!("{name} python-control gm at {w}"),
                m.factor,
                gm,
                1e-6,
            );
        }
        assert_eq!(
            r.gain_margins.len(),
            case.phase_crossovers.len() + at_dc,
            "{name}: {:?}",
            r.gain_margins
        );
        for (pm, w) in case.pm.iter().zip(&case.wgc) {
            let (pm, w) = (pm.expect("finite"), w.expect("finite"));
            let m = r
                .phase_margins
                .iter()
                .find(|m| (m.freq - w).abs() <= 1e-6 * w);
            let m = m.unwrap_or_else(|| panic!("{name}: no phase margin at {w}"));
            assert!((m.deg - pm).abs() < 1e-5, "{name}: {} vs {pm}", m.deg);
        }
    }
}

#[test]
fn first_order_unstable_loop_has_its_closed_forms() {
    // L = 1/(z − 1.5), T = 0.1 s: closed-loop pole 0.5; |S| = |z − 1.5|/|z − 0.5|
    // peaks at z = −1 (5/3); stable for 0.5 < k < 2.5; the integral is ln 1.5.
    let l = DiscreteLoop::new(vec![DiscreteBlock::tf(&[1.0], &[1.0, -1.5], 0.1).unwrap()]).unwrap();
    let r = analyze_discrete(&l, &AnalysisOptions::default()).unwrap();
    let nyquist = std::f64::consts::PI / 0.1;
    assert!(r.closed_loop_stable);
    assert_eq!(r.closed_loop_poles.len(), 1);
    assert!((r.closed_loop_poles[0][0] - 0.5).abs() < 1e-15);
    assert!((r.ms - 5.0 / 3.0).abs() < 1e-14 && r.ms_freq == Some(nyquist));
    assert!((r.mt - 2.0).abs() < 1e-14 && r.mt_freq == Some(0.0));
    let factors: Vec<(f64, f64)> = r.gain_margins.iter().map(|m| (m.factor, m.freq)).collect();
    assert_eq!(factors, vec![(0.5, 0.0), (2.5, nyquist)]);
    let b = r.bode_integral.expect("integral");
    assert!(b.applies && (b.theory - 1.5f64.ln()).abs() < 1e-15);
    assert!(b.relative_error < 1e-12, "{}", b.relative_error);
    assert!(b.formula.contains("discrete"));
    // One sample of extra delay puts the closed-loop poles of z² − 1.5z + 1
    // on the circle: the delay margin is exactly one sample.
    let pm = &r.phase_margins[0];
    assert!((pm.delay_margin_samples.unwrap() - 1.0).abs() < 1e-12);
}

#[test]
fn a_pole_on_the_unit_circle_is_marginal() {
    // L = 1/z: 1 + L = 0 at z = −1.
    let l = DiscreteLoop::new(vec![DiscreteBlock::tf(&[1.0], &[1.0, 0.0], 0.02).unwrap()]).unwrap();
    let r = analyze_discrete(&l, &AnalysisOptions::default()).unwrap();
    assert!(!r.closed_loop_stable);
    assert!(r.ms.is_infinite());
    assert!(
        r.warnings.iter().any(|w| w.contains("unit circle")),
        "{:?}",
        r.warnings
    );
    assert!(r.disk_margins.iter().all(|d| d.alpha == 0.0));
}

#[test]
fn biproper_loop_integral_includes_the_feedthrough() {
    // L = (0.5z + 0.2)/(z − 1.2): L(∞) = 0.5, theory ln 1.2 − ln 1.5.
    let l = DiscreteLoop::new(vec![
        DiscreteBlock::tf(&[0.5, 0.2], &[1.0, -1.2], 0.1).unwrap()
    ])
    .unwrap();
    let r = analyze_discrete(&l, &AnalysisOptions::default()).unwrap();
    assert!(r.closed_loop_stable, "{:?}", r.closed_loop_poles);
    let b = r.bode_integral.unwrap();
    assert!((b.theory - (1.2f64.ln() - 1.5f64.ln())).abs() < 1e-15);
    assert!(b.relative_error < 1e-9, "{b:?}");
    assert!(b.formula.contains("L(∞)"));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, max_global_rejects: 100_000, ..ProptestConfig::default() })]

    /// The discrete Bode integral equals Σ ln|λᵤ| − ln|1 + L(∞)| to 1e-6
    /// of its scale on every closed-loop stable random loop; S + T = 1
    /// bounds M_t by M_s + 1.
    #[test]
    fn discrete_bode_integral_holds_on_random_loops((num, den, delay, _k) in common::random_discrete_tf()) {
        let causal = num.len() <= den.len();
        prop_assume!(causal);
        let dt = 0.01;
        let mut blocks = vec![DiscreteBlock::tf(&num, &den, dt).unwrap()];
        if delay > 0 {
            blocks.push(DiscreteBlock::delay(delay, dt).unwrap());
        }
        let l = DiscreteLoop::new(blocks).unwrap();
        let r = analyze_discrete(&l, &AnalysisOptions::default()).unwrap();
        prop_assert!(r.ms.is_finite() || !r.closed_loop_stable);
        prop_assert!(r.mt <= r.ms + 1.0 + 1e-9 * r.ms);
        let radius = r.closed_loop_poles.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max);
        prop_assume!(r.closed_loop_stable && radius < 0.999);
        let b = r.bode_integral.unwrap();
        let unstable: f64 = l.poles().iter().filter(|p| p.norm() > 1.0).map(|p| p.norm().ln()).sum();
        prop_assert!((b.theory - (unstable - (1.0 + l.at_infinity()).abs().ln())).abs() < 1e-12);
        prop_assert!(b.relative_error < 1e-6, "{:?} num {:?} den {:?}", b, num, den);
        // The peak is the supremum: no point of a dense θ grid exceeds it.
        for k in 1..=4000 {
            let w = std::f64::consts::PI / dt * k as f64 / 4000.0;
            let s = 1.0 / (1.0 + l.response(w)).norm();
            prop_assert!(s <= r.ms * (1.0 + 1e-9), "|S| = {} > M_s = {} at {}", s, r.ms, w);
        }
    }
}

fn refusal(job: &str) -> String {
    let job: AnalyzeJob = serde_json::from_str(job).expect("job parses");
    run_analyze(&job).expect_err("refused").to_string()
}

#[test]
fn bad_discrete_loops_are_refused_naming_the_field() {
    let cases = [
        (
            r#"{"loop": {"blocks": [{"dtf": {"num": [1], "den": [1, -0.5], "dt": 0.1}}, {"tf": {"num": [1], "den": [1, 1]}}]}}"#,
            "loop.blocks[1].tf:",
        ),
        (
            r#"{"loop": {"blocks": [{"dtf": {"num": [1], "den": [1, -0.5], "dt": 0.1}}, {"dtf": {"num": [1], "den": [1, 0], "dt": 0.2}}]}}"#,
            "loop.blocks[1]:",
        ),
        (
            r#"{"loop": {"blocks": [{"dtf": {"num": [1], "den": [1, -0.5], "dt": 0}}]}}"#,
            "loop.blocks[0].dtf.dt:",
        ),
        (
            r#"{"loop": {"blocks": [{"dtf": {"num": [1, 0, 0], "den": [1, -0.5], "dt": 0.1}}]}}"#,
            "loop.blocks[0].dtf.num:",
        ),
        (
            r#"{"loop": {"blocks": [{"dtf": {"num": [1, "NaN"], "den": [1, -0.5], "dt": 0.1}}]}}"#,
            "",
        ),
        (
            r#"{"loop": {"blocks": [{"c2d": {"dt": 0.1, "method": "tustin", "blocks": [{"tf": {"num": [1], "den": [1, 1]}}, {"delay": 0.05}]}}]}}"#,
            "loop.blocks[0].c2d.method:",
        ),
        (
            r#"{"loop": {"blocks": [{"c2d": {"dt": 0.1, "prewarp": 3, "blocks": [{"tf": {"num": [1], "den": [1, 1]}}]}}]}}"#,
            "loop.blocks[0].c2d.prewarp:",
        ),
        (
            r#"{"loop": {"blocks": [{"c2d": {"dt": 0.1, "method": "tustin", "prewarp": 40, "blocks": [{"tf": {"num": [1], "den": [1, 1]}}]}}]}}"#,
            "loop.blocks[0].c2d.prewarp:",
        ),
        (
            r#"{"loop": {"blocks": [{"c2d": {"dt": 0.1, "blocks": [{"dtf": {"num": [1], "den": [1, 0], "dt": 0.1}}]}}]}}"#,
            "loop.blocks[0].c2d.blocks[0].dtf:",
        ),
        (
            r#"{"loop": {"blocks": [{"c2d": {"dt": 0.1, "blocks": [{"tf": {"num": [1], "den": [1, -8000]}}]}}]}}"#,
            "loop.blocks[0].c2d.dt:",
        ),
        (
            r#"{"loop": {"blocks": [{"c2d": {"dt": 1e-4, "blocks": [{"tf": {"num": [1], "den": [1, 1]}}, {"delay": 1}]}}]}}"#,
            "loop.blocks[0].c2d.blocks:",
        ),
        (
            r#"{"loop": {"blocks": [{"dtf": {"num": [1], "den": [1, -0.5], "dt": 0.1}}]}, "time_response": {"t_final": 1, "dt": 0.01}}"#,
            "time_response.dt:",
        ),
        (
            r#"{"loop": {"blocks": [{"dtf": {"num": [1], "den": [1, 1], "dt": 0.1}}]}, "grid": {"w_min": 40, "w_max": 50, "points": 10}}"#,
            "grid.w_min:",
        ),
    ];
    for (job, field) in cases {
        if field.is_empty() {
            // NaN is not JSON: the parser refuses it before validation.
            assert!(serde_json::from_str::<AnalyzeJob>(job).is_err());
            continue;
        }
        let e = refusal(job);
        assert!(e.starts_with(field), "{job}\n→ {e}\nwanted {field}");
    }
}

#[test]
fn design_jobs_refuse_discrete_plants_naming_the_block() {
    let job: waterbed::job::DesignJob = serde_json::from_str(
        r#"{"plant": {"blocks": [{"dtf": {"num": [1], "den": [1, -1.2], "dt": 0.025}}]},
            "limits": {"bandwidth_cap": 6.5},
            "design": {"controller": {"structure": "STRUCTURE_PI"}, "omega_1": 2}}"#,
    )
    .unwrap();
    let e = waterbed::job::run_design(&job)
        .expect_err("refused")
        .to_string();
    assert!(e.starts_with("plant.blocks[0].dtf:"), "{e}");
}

#[test]
fn sampling_the_demo_loop_at_40_hz_costs_margin() {
    // The docs' example: Tustin controller, ZOH plant with the 25 ms delay
    // (one sample), against the continuous demo loop with the same delay.
    let digital: AnalyzeJob =
        serde_json::from_str(include_str!("../docs/examples/analyze_digital.json")).unwrap();
    let continuous: AnalyzeJob =
        serde_json::from_str(include_str!("../docs/examples/analyze.json")).unwrap();
    let d = run_analyze(&digital).unwrap().analysis;
    let c = run_analyze(&continuous).unwrap().analysis;
    assert!(d.closed_loop_stable && c.closed_loop_stable);
    assert!(d.ms > c.ms * 1.1, "digital {} vs continuous {}", d.ms, c.ms);
    // The open-loop unstable pole maps to e^{pT}: the discrete Σ ln|λ| /T
    // is the continuous Σ Re p.
    common::assert_rel("Σ ln|λ|/T", d.sum_unstable_real, c.sum_unstable_real, 1e-9);
    let b = d.bode_integral.unwrap();
    assert!(b.relative_error < 1e-9, "{b:?}");
}

/// Hard but valid discrete models finish with a finite report or a clear
/// refusal: order 200 behind a zero-order hold, 200 samples of delay,
/// clustered poles near z = 1 from fast sampling, extreme coefficient
/// scales.
#[test]
fn hard_discrete_loops_finish_with_a_report_or_a_named_refusal() {
    let lag = |order: usize| {
        let mut c = vec![1.0];
        for _ in 0..order {
            let mut next = vec![0.0; c.len() + 1];
            for (i, x) in c.iter().enumerate() {
                next[i] += x;
                next[i + 1] += x;
            }
            c = next;
        }
        c
    };
    let job = |blocks: serde_json::Value| -> Result<AnalysisReport, String> {
        let job: AnalyzeJob =
            serde_json::from_value(serde_json::json!({"loop": {"blocks": blocks}}))
                .map_err(|e| e.to_string())?;
        run_analyze(&job)
            .map(|o| o.analysis)
            .map_err(|e| e.to_string())
    };
    // (s + 1)^-80 sampled at 100 Hz: 80 poles clustered at e^{-0.01}.
    let r = job(serde_json::json!([{"c2d": {"dt": 0.01, "blocks": [{"tf": {"num": [0.5], "den": lag(80)}}]}}]))
        .expect("order 80 is analysed");
    assert!(r.closed_loop_stable && r.ms.is_finite(), "{:?}", r.warnings);
    assert!(r.bode_integral.as_ref().unwrap().relative_error < 1e-6);
    // At order 200 the sampled model's first Markov parameter, ~T^200/200!,
    // is below f64: a known limit of the state-space block, refused naming
    // the c2d (not a wrong answer).
    let e = job(serde_json::json!([{"c2d": {"dt": 0.01, "blocks": [{"tf": {"num": [0.5], "den": lag(200)}}]}}]))
        .unwrap_err();
    assert!(
        e.starts_with("loop.blocks[0].c2d.blocks: the sampled model"),
        "{e}"
    );
    let lag200 = lag(200);
    let e = job(serde_json::json!([{"c2d": {"dt": 0.01, "blocks": [
        {"tf": {"num": [1.0], "den": lag200}}, {"tf": {"num": [1.0], "den": [1.0, 1.0]}}]}}]))
    .unwrap_err();
    assert!(e.starts_with("loop.blocks[0].c2d.blocks:"), "{e}");
    // 200 samples of delay on a fast lag: a 400-state closed loop.
    let r = job(serde_json::json!([
        {"dtf": {"num": [0.004], "den": [1.0, -0.99], "dt": 0.001}},
        {"c2d": {"dt": 0.001, "blocks": [{"tf": {"num": [1.0], "den": [1.0, 1.0]}}, {"delay": 0.2}]}}]))
    .expect("200 samples are within the limits");
    assert_eq!(r.delay, 0.2);
    assert!(r.ms.is_finite() && r.closed_loop_poles.len() >= 200);
    let e = job(serde_json::json!([{"c2d": {"dt": 0.001, "blocks": [{"tf": {"num": [1.0], "den": [1.0, 1.0]}}, {"delay": 0.3}]}}]))
        .unwrap_err();
    assert!(e.starts_with("loop.blocks[0].c2d.blocks:"), "{e}");
    // Coefficients near the ends of f64, a fast sample of a stiff plant,
    // and a very slow one: each a report with finite numbers.
    for blocks in [
        serde_json::json!([{"dtf": {"num": [1e-300, 5e-301], "den": [1e-300, -1.2e-300, 3e-301], "dt": 1e-6}}]),
        serde_json::json!([{"c2d": {"dt": 1e-7, "blocks": [{"tf": {"num": [1e12], "den": [1.0, 1e6, 1e12]}}]}}]),
        serde_json::json!([{"c2d": {"dt": 1e4, "method": "tustin", "blocks": [{"tf": {"num": [1e-3], "den": [1.0, 1e-3]}}]}}]),
    ] {
        let r = job(blocks.clone()).unwrap_or_else(|e| panic!("{blocks}: {e}"));
        let text = serde_json::to_string(&r).unwrap();
        assert!(
            !text.contains("NaN") && !text.contains("null,\"mt"),
            "{blocks}: {text}"
        );
        assert!(r.ms.is_finite() || !r.closed_loop_stable, "{blocks}");
    }
}

/// Inputs the fuzzers (tests/fuzz_jobs.rs) found, kept as a corpus: each
/// gives a report without NaN, infinity outside M_s/M_t, or a refusal
/// naming the loop.
#[test]
fn fuzzer_found_discrete_inputs_stay_fixed() {
    let corpus = [
        r#"{"loop":{"blocks":[{"dss":{"a":[[0.0,0.0],[1e+300,0.0]],"b":[[-0.4],[-1.0]],"c":[[-1.0,4.45]],"dt":5e-324}}]}}"#,
        r#"{"loop":{"blocks":[{"dtf":{"num":[4.6355734774595945],"den":[-1e-149,0.0,-1e160],"dt":5.57}}]}}"#,
        r#"{"loop":{"blocks":[{"dtf":{"num":[1e-320],"den":[-2.5036309745605254],"dt":0.001}}]}}"#,
        r#"{"loop":{"blocks":[{"dtf":{"num":[1.0000000000000002e+155],"den":[5.560877660128002],"dt":0.001}}]}}"#,
        r#"{"loop":{"blocks":[{"c2d":{"dt":0.1637,"method":"tustin","blocks":[{"short_period":{"z_alpha":0.0,"m_alpha":0.0,"m_q":0.0,"m_delta":1.7976931348623157e+308,"output":"alpha"}},{"zpk":{"zeros":[],"poles":[[7.22,0.0],[-7.34,0.0],[1.0,-1e-156],[1.0,1e-156]],"gain":-8.86}}]}}]}}"#,
        r#"{"loop":{"blocks":[{"dtf":{"num":[-2.395804020530959],"den":[0.0,1.7976931348623157e+308],"dt":0.14774471118286472}},{"c2d":{"dt":0.14774471118286472,"method":"zoh","blocks":[{"short_period":{"z_alpha":-0.0,"m_alpha":-7.109848440420282,"m_q":1e-300,"m_delta":-9.143373123466866,"output":"alpha"}}]}}]}}"#,
        // A triple integrator under a 2e-51 gain with a fractional delay:
        // balanced, the closed-loop Schur iteration stalled (INTERNAL).
        r#"{"loop":{"blocks":[{"c2d":{"dt":0.45502329175390666,"blocks":[{"tf":{"num":[0.23403725590094432],"den":[-1e50,0.0,0.0,0.0]}},{"delay":0.29779391304636577}]}}]}}"#,
    ];
    for text in corpus {
        let job: AnalyzeJob = serde_json::from_str(text).unwrap();
        match run_analyze(&job) {
            Ok(out) => {
                let r = out.analysis;
                let numbers = r
                    .gain_margins
                    .iter()
                    .map(|m| m.factor)
                    .chain(r.phase_margins.iter().map(|m| m.deg))
                    .chain(r.bode_integral.iter().flat_map(|b| [b.numeric, b.theory]));
                for x in numbers {
                    assert!(x.is_finite(), "{text}: {x}");
                }
                assert!(!r.ms.is_nan() && !r.mt.is_nan(), "{text}");
            }
            Err(e) => assert!(e.to_string().starts_with("loop"), "{text}: {e}"),
        }
    }
}

fn digital_design_job() -> waterbed::job::DesignJob {
    // The docs example is in protobuf's JSON mapping, which the CLI reads.
    waterbed::cli::parse_job(include_str!("../docs/examples/design_digital.json"), "-").unwrap()
}

/// The digital design of the docs example (40 Hz, Tustin, one sample of
/// computation): the law in z, rebuilt by the test from the reported
/// coefficients, gives on the unit circle the M_s the w-plane design
/// reached (the bilinear map is exact), with every closed-loop pole inside
/// the circle and the discrete Bode integral met; the law is the Tustin
/// map of the reported continuous controller.
#[test]
fn digital_design_is_rechecked_on_the_unit_circle() {
    let job = digital_design_job();
    let r = waterbed::job::run_design(&job).unwrap();
    let imp = r.implementation.as_ref().expect("implementation section");
    assert!(r.constraints.verified, "{:?}", r.warnings);
    assert_eq!(imp.sample_time, 0.025);
    common::assert_rel(
        "unit-circle M_s vs w-plane M_s",
        imp.ms,
        imp.w_plane_ms,
        1e-9,
    );
    let law = DiscreteBlock::tf(&imp.controller_num, &imp.controller_den, 0.025).unwrap();
    let plant = job.plant.as_ref().unwrap().to_open_loop("plant").unwrap();
    let sampled =
        waterbed::lti::c2d(plant.blocks(), 0.025, waterbed::lti::Discretization::Zoh).unwrap();
    let delay = DiscreteBlock::delay(1, 0.025).unwrap();
    let l = DiscreteLoop::new(vec![law, sampled, delay]).unwrap();
    let again = analyze_discrete(&l, &AnalysisOptions::default()).unwrap();
    assert!(again.closed_loop_stable);
    common::assert_rel("rebuilt loop's M_s", again.ms, imp.ms, 1e-9);
    assert!(again
        .closed_loop_poles
        .iter()
        .all(|p| p[0].hypot(p[1]) < 1.0));
    assert!(again.bode_integral.unwrap().relative_error < 1e-9);
    assert_eq!(r.analysis.sample_time, Some(0.025));
    assert_eq!(r.analysis.ms, imp.ms);
    // The law is the Tustin map of the continuous controller reported.
    let c = r.controller.to_block().unwrap();
    let tustin = waterbed::lti::c2d(
        std::slice::from_ref(&c),
        0.025,
        waterbed::lti::Discretization::Tustin { prewarp: None },
    )
    .unwrap();
    let law = DiscreteBlock::tf(&imp.controller_num, &imp.controller_den, 0.025).unwrap();
    for theta in [0.01, 0.5, 2.0, 3.1] {
        let z = Complex64::from_polar(1.0, theta);
        let (a, b) = (law.eval(z), tustin.eval(z));
        assert!((a - b).norm() < 1e-9 * b.norm(), "θ = {theta}: {a} vs {b}");
    }
    // The continuous optimum of the same plant with the 25 ms delay, run
    // at 40 Hz in the same way, is worse than the digital design (here:
    // its closed loop is unstable).
    let continuous: waterbed::job::DesignJob =
        waterbed::cli::parse_job(include_str!("../docs/examples/design.json"), "-").unwrap();
    let cont = waterbed::job::run_design(&continuous).unwrap();
    assert!(cont.ms < imp.ms, "the continuous model is optimistic");
    let c = cont.controller.to_block().unwrap();
    let law = waterbed::lti::c2d(
        std::slice::from_ref(&c),
        0.025,
        waterbed::lti::Discretization::Tustin { prewarp: None },
    )
    .unwrap();
    let sampled =
        waterbed::lti::c2d(plant.blocks(), 0.025, waterbed::lti::Discretization::Zoh).unwrap();
    let l = DiscreteLoop::new(vec![law, sampled, DiscreteBlock::delay(1, 0.025).unwrap()]).unwrap();
    let run = analyze_discrete(&l, &AnalysisOptions::default()).unwrap();
    assert!(
        !run.closed_loop_stable || run.ms > imp.ms,
        "{} vs {}",
        run.ms,
        imp.ms
    );
}

/// Sampled fast enough, the digital design approaches the continuous one
/// of the same (delay-free) plant.
#[test]
fn digital_design_converges_to_the_continuous_one_as_the_rate_grows() {
    let mut job = digital_design_job();
    let mut continuous = job.clone();
    continuous.implementation = None;
    let c = waterbed::job::run_design(&continuous).unwrap();
    job.implementation = Some(waterbed::job::digital::Implementation {
        sample_rate_hz: 2000.0,
        discretization: Default::default(),
        computation_delay_samples: 0,
    });
    let d = waterbed::job::run_design(&job).unwrap();
    let rel = (d.implementation.as_ref().unwrap().ms / c.ms - 1.0).abs();
    assert!(rel < 0.01, "2 kHz digital {} vs continuous {}", d.ms, c.ms);
}

#[test]
fn digital_design_refusals_name_the_field() {
    let cases = [
        (
            r#""implementation": {"sample_rate_hz": 0}"#,
            "implementation.sample_rate_hz:",
        ),
        (
            r#""implementation": {"sample_rate_hz": 40, "computation_delay_samples": 500}"#,
            "implementation.computation_delay_samples:",
        ),
        (
            r#""implementation": {"sample_rate_hz": 40, "discretization": "zoh"}"#,
            "",
        ),
        (
            r#""implementation": {"sample_rate_hz": 0.5}"#,
            "limits.bandwidth_cap:",
        ),
        (
            r#""implementation": {"sample_rate_hz": 40}, "time_response": {"t_final": 1, "dt": 0.001}"#,
            "time_response.dt:",
        ),
    ];
    let plant = r#"{"plant": {"blocks": [{"tf": {"num": [20.2], "den": [1, 20.2]}}, {"short_period": {"z_alpha": -1.2, "m_alpha": 18, "m_q": -1, "z_delta": -0.15, "m_delta": 25}}]},
        "limits": {"bandwidth_cap": 6.5}, "design": {"controller": {"structure": "pi_lead2"}, "omega_1": 2}, "#;
    for (extra, field) in cases {
        let text = format!("{plant}{extra}}}");
        let job: Result<waterbed::job::DesignJob, _> = serde_json::from_str(&text);
        if field.is_empty() {
            assert!(job.is_err(), "{text}");
            continue;
        }
        let e = waterbed::job::run_design(&job.unwrap())
            .expect_err(&text)
            .to_string();
        assert!(e.starts_with(field), "{text}\n→ {e}");
    }
    // A bad plant of a multi-model digital design is named by its index.
    let multi = r#"{"plants": [{"blocks": [{"tf": {"num": [1], "den": [1, 1, 0]}}]}, {"blocks": [{"tf": {"num": [2], "den": [0, 0]}}]}],
        "limits": {"bandwidth_cap": 2}, "design": {"controller": {"structure": "pi"}, "omega_1": 0.5},
        "implementation": {"sample_rate_hz": 40}}"#;
    let job: waterbed::job::DesignJob = serde_json::from_str(multi).unwrap();
    let e = waterbed::job::run_design(&job).unwrap_err().to_string();
    assert!(e.starts_with("plants[1]"), "{e}");
}

/// The docs example's plant with M_α = `m_alpha` (1/s²).
fn airframe(m_alpha: f64) -> serde_json::Value {
    serde_json::json!({"blocks": [
        {"tf": {"num": [20.2], "den": [1, 20.2]}},
        {"short_period": {"z_alpha": -1.2, "m_alpha": m_alpha, "m_q": -1, "z_delta": -0.15, "m_delta": 25}},
        {"tf": {"num": [1], "den": [0.02, 1]}}]})
}

fn digital_job(plants: serde_json::Value) -> waterbed::job::DesignJob {
    serde_json::from_value(serde_json::json!({
        "plants": plants,
        "limits": {"bandwidth_cap": 6.5, "actuator_bandwidth": 20.2},
        "design": {"controller": {"structure": "pi_lead2", "lead_zero": [0.5, 30]}, "omega_1": 2},
        "implementation": {"sample_rate_hz": 40, "computation_delay_samples": 1},
        "time_response": {"t_final": 3}}))
    .unwrap()
}

/// One digital law for three airframes (M_α = 12, 18, 24): every plant's
/// digital loop, rebuilt here from the reported law in z, has the reported
/// M_s; the worst is the law's, at least each airframe's own digital
/// optimum; each plant has its discrete limit (p̄_u its short-period pole)
/// and step responses; over one plant it is the single digital design.
#[test]
fn multi_model_digital_design_is_rechecked_plant_by_plant() {
    let alphas = [12.0, 18.0, 24.0];
    let job = digital_job(serde_json::json!(alphas.map(airframe)));
    let r = waterbed::job::run_design(&job).unwrap();
    let imp = r.implementation.as_ref().unwrap();
    assert_eq!(r.plants.len(), 3);
    common::assert_rel("w-plane vs unit circle", imp.ms, imp.w_plane_ms, 1e-9);
    let mut worst: f64 = 0.0;
    for (p, m_alpha) in r.plants.iter().zip(alphas) {
        let law = DiscreteBlock::tf(&imp.controller_num, &imp.controller_den, 0.025).unwrap();
        let plant: LoopSpec = serde_json::from_value(airframe(m_alpha)).unwrap();
        let plant = plant.to_open_loop("plant").unwrap();
        let sampled =
            waterbed::lti::c2d(plant.blocks(), 0.025, waterbed::lti::Discretization::Zoh).unwrap();
        let l =
            DiscreteLoop::new(vec![law, sampled, DiscreteBlock::delay(1, 0.025).unwrap()]).unwrap();
        let a = analyze_discrete(&l, &AnalysisOptions::default()).unwrap();
        assert!(a.closed_loop_stable);
        common::assert_rel(&format!("M_α = {m_alpha}: M_s"), p.ms, a.ms, 1e-9);
        let limit = p.limit.as_ref().expect("per-plant limit");
        assert_eq!(limit.sample_time, Some(0.025));
        // Eigenvalue of [[Z_α, 1], [M_α, M_q]]: trace −2.2, det 1.2 − M_α.
        let p_u = (-2.2 + (0.04f64 + 4.0 * m_alpha).sqrt()) / 2.0;
        common::assert_rel("p̄_u", limit.sum_unstable_real, p_u, 1e-9);
        assert!(p.time_response.is_some());
        worst = worst.max(a.ms);
    }
    common::assert_rel("worst plant", imp.ms, worst, 1e-9);
    assert_eq!(r.analysis.ms, imp.ms);
    assert!(r.time_response.is_some());
    for m_alpha in alphas {
        let own = waterbed::job::run_design(&digital_job(serde_json::json!([airframe(m_alpha)])))
            .unwrap();
        assert!(own.plants.is_empty() || own.plants.len() == 1);
        let own_ms = own.implementation.unwrap().ms;
        assert!(
            imp.ms >= own_ms * (1.0 - 1e-3),
            "M_α = {m_alpha}: {} < own {own_ms}",
            imp.ms
        );
    }
    // One plant in `plants` is the single design.
    let single = digital_job_single(airframe(18.0));
    let one = waterbed::job::run_design(&digital_job(serde_json::json!([airframe(18.0)]))).unwrap();
    let s = waterbed::job::run_design(&single).unwrap();
    common::assert_rel(
        "plants: [P] vs plant: P",
        one.implementation.unwrap().ms,
        s.implementation.unwrap().ms,
        1e-9,
    );
}

fn digital_job_single(plant: serde_json::Value) -> waterbed::job::DesignJob {
    let mut job = digital_job(serde_json::json!([]));
    job.plants.clear();
    job.plant = Some(serde_json::from_value(plant).unwrap());
    job
}

//! Step responses of discrete loops at their sample instants
//! (src/analysis/discrete_response.rs): against python-control's
//! step_response of the same closed loops (tests/golden/gen_discrete.py,
//! "responses"), closed forms of L = k/(z − 1), the identity S + T = 1,
//! and refusals naming the field.

use serde::Deserialize;
use waterbed::analysis::discrete_response::discrete_time_response;
use waterbed::analysis::time_response::{TimeResponse, TimeResponseSpec};
use waterbed::job::{run_analyze, AnalyzeJob};
use waterbed::lti::{DiscreteBlock, LoopSpec};

#[derive(Deserialize)]
struct Golden {
    responses: Vec<GoldenResponse>,
}

#[derive(Deserialize)]
struct GoldenResponse {
    name: String,
    #[serde(rename = "loop")]
    spec: LoopSpec,
    controller_blocks: usize,
    dt: f64,
    steps: usize,
    reference: Vec<f64>,
    output_disturbance: Vec<f64>,
    input_disturbance: Vec<f64>,
    actuator: Vec<f64>,
}

fn spec(t_final: f64) -> TimeResponseSpec {
    TimeResponseSpec {
        t_final,
        dt: None,
        controller_blocks: None,
        max_error: None,
    }
}

fn analyze_with_response(json: &str) -> waterbed::job::AnalyzeOutput {
    let job: AnalyzeJob = serde_json::from_str(json).expect("analyze job parses");
    run_analyze(&job).expect("analysis")
}

/// max |got − want| / max(1, max|want|).
fn worst(got: &[f64], want: &[f64]) -> f64 {
    assert_eq!(got.len(), want.len());
    let scale = want.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    got.iter()
        .zip(want)
        .map(|(g, w)| (g - w).abs() / scale)
        .fold(0.0, f64::max)
}

/// Every sample of the four responses of four loops matches python-control
/// to 1e-10 (2.7e-11 at worst): the demo at 40 Hz without the computation
/// sample, with it as a 1/z factor and as a delay block, and a PI on a lag.
#[test]
fn step_responses_match_python_control() {
    let golden: Golden =
        serde_json::from_str(include_str!("golden/discrete.json")).expect("golden parses");
    assert_eq!(golden.responses.len(), 4);
    for g in &golden.responses {
        let l = g.spec.to_discrete_loop("loop").unwrap();
        let blocks = l.blocks();
        let (c, p) = blocks.split_at(g.controller_blocks);
        let t_final = g.steps as f64 * g.dt;
        let r = discrete_time_response(Some(c), p, l.dt(), &spec(t_final)).unwrap();
        assert_eq!(r.t.len(), g.steps + 1, "{}", g.name);
        let input = r.input_disturbance.as_ref().unwrap();
        let actuator = r.actuator.as_ref().unwrap();
        for (what, got, want) in [
            ("reference", &r.reference.y, &g.reference),
            (
                "output disturbance",
                &r.output_disturbance.y,
                &g.output_disturbance,
            ),
            ("input disturbance", &input.y, &g.input_disturbance),
            ("actuator", &actuator.u, &g.actuator),
        ] {
            let e = worst(got, want);
            assert!(e < 1e-10, "{} {what}: worst error {e:e}", g.name);
        }
        assert_eq!((r.substeps, r.error_estimate), (1, 0.0));
    }
}

/// L = k/(z − 1): T = k/(z − 1 + k), so y_k = 1 − (1 − k)^k; S gives
/// (1 − k)^k, PS gives (1 − (1 − k)^k)/k and CS = k(1 − k)^k, with steady
/// states 1, 0, 1/k and 0 — for a monotone (k = 0.5) and an alternating
/// (k = 1.5) loop.
#[test]
fn a_discrete_integrator_loop_matches_its_closed_forms() {
    for k in [0.5, 1.5] {
        let c = DiscreteBlock::tf(&[k], &[1.0], 0.1).unwrap();
        let p = DiscreteBlock::tf(&[1.0], &[1.0, -1.0], 0.1).unwrap();
        let r = discrete_time_response(Some(&[c]), &[p], 0.1, &spec(6.0)).unwrap();
        assert_eq!(r.t.len(), 61);
        let a = 1.0 - k;
        let close = |got: &[f64], want: &dyn Fn(i32) -> f64, what: &str| {
            for (i, g) in got.iter().enumerate() {
                let w = want(i as i32);
                assert!((g - w).abs() < 1e-13, "k = {k}, {what}[{i}]: {g} vs {w}");
            }
        };
        close(&r.reference.y, &|i| 1.0 - a.powi(i), "T");
        close(&r.output_disturbance.y, &|i| a.powi(i), "S");
        let input = r.input_disturbance.as_ref().unwrap();
        close(&input.y, &|i| (1.0 - a.powi(i)) / k, "PS");
        let actuator = r.actuator.as_ref().unwrap();
        close(&actuator.u, &|i| k * a.powi(i), "CS");
        assert_eq!(r.reference.final_value, 1.0);
        assert!(r.output_disturbance.final_value.abs() < 1e-15);
        assert!((input.final_value - 1.0 / k).abs() < 1e-15);
        assert_eq!(actuator.peak, k);
        let overshoot = if k > 1.0 { 100.0 * (k - 1.0) } else { 0.0 };
        assert!((r.reference.overshoot_pct - overshoot).abs() < 1e-9);
    }
}

/// The analyze job of the docs' digital loop: the responses at the sample
/// instants, S + T = 1 at every one, the actuator demand one sample late
/// (the computation delay in the plant), the delay reported in seconds.
#[test]
fn the_digital_loop_answers_its_time_response_section() {
    let mut job: serde_json::Value =
        serde_json::from_str(include_str!("../docs/examples/analyze_digital.json")).unwrap();
    job["time_response"] = serde_json::json!({"t_final": 3.0, "controller_blocks": 1});
    let out = analyze_with_response(&job.to_string());
    let r: &TimeResponse = out.time_response.as_ref().expect("time_response");
    assert_eq!(r.dt, 0.025);
    assert_eq!(r.t.len(), 121);
    for (i, (y, s)) in r
        .reference
        .y
        .iter()
        .zip(&r.output_disturbance.y)
        .enumerate()
    {
        assert!(
            (y + s - 1.0).abs() < 1e-12,
            "T + S at sample {i}: {}",
            y + s
        );
    }
    let actuator = r.actuator.as_ref().unwrap();
    assert_eq!(actuator.u[0], 0.0);
    assert!(actuator.u[1] > 0.0 && actuator.peak_time >= 0.025);
    assert!((r.delay - 0.025).abs() < 1e-15);
    assert!(r.reference.settling_time.is_finite() && r.reference.rise_time > 0.0);
}

#[test]
fn bad_discrete_time_responses_are_refused_naming_the_field() {
    let refused = |section: &str| {
        let text = format!(
            r#"{{"loop": {{"blocks": [{{"dtf": {{"num": [0.5], "den": [1, -1], "dt": 0.1}}}}]}},
                "time_response": {section}}}"#
        );
        let job: AnalyzeJob = serde_json::from_str(&text).unwrap();
        run_analyze(&job).unwrap_err().to_string()
    };
    assert!(refused(r#"{"t_final": 1, "dt": 0.01}"#).starts_with("time_response.dt:"));
    assert!(refused(r#"{"t_final": 0.05}"#).starts_with("time_response.t_final:"));
    assert!(refused(r#"{"t_final": 1e9}"#).starts_with("time_response.dt:"));
    assert!(refused(r#"{"t_final": 1, "controller_blocks": 2}"#)
        .starts_with("time_response.controller_blocks:"));
    // An unstable loop keeps its analysis and says why it has no response.
    let out = analyze_with_response(
        r#"{"loop": {"blocks": [{"dtf": {"num": [3], "den": [1, -1], "dt": 0.1}}]},
            "time_response": {"t_final": 1}}"#,
    );
    assert!(out.time_response.is_none());
    assert!(out
        .analysis
        .warnings
        .iter()
        .any(|w| w.contains("time_response not computed")));
}

/// A cancelled job stops a long discrete run at its next checkpoint.
#[test]
fn a_cancelled_job_stops_a_discrete_step_response() {
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;
    use waterbed::numerics::interrupt::{watch, Watch};
    let p = DiscreteBlock::tf(&[0.5], &[1.0, -1.0], 0.001).unwrap();
    let guard = watch(Watch {
        cancel: Some(Arc::new(AtomicBool::new(true))),
        deadline: None,
    });
    let e =
        discrete_time_response(None, std::slice::from_ref(&p), 0.001, &spec(100.0)).unwrap_err();
    assert!(matches!(e, waterbed::Error::Cancelled { .. }), "{e}");
    drop(guard);
    let r = discrete_time_response(None, &[p], 0.001, &spec(100.0)).unwrap();
    assert_eq!(r.reference.final_value, 1.0);
}

/// A digital design with `time_response`: the responses of the law that
/// flies, recomputed here from the reported coefficients in z and the
/// sampled plant, sample for sample; integral action takes y to 1.
#[test]
fn the_digital_design_reports_the_step_response_of_its_law() {
    let mut job: waterbed::job::DesignJob =
        waterbed::cli::parse_job(include_str!("../docs/examples/design_digital.json"), "-")
            .unwrap();
    job.time_response = Some(spec(4.0));
    let r = waterbed::job::run_design(&job).unwrap();
    let got = r.time_response.as_ref().expect("time_response");
    let imp = r.implementation.as_ref().unwrap();
    let law = DiscreteBlock::tf(&imp.controller_num, &imp.controller_den, 0.025).unwrap();
    let plant = job.plant.as_ref().unwrap().to_open_loop("plant").unwrap();
    let sampled =
        waterbed::lti::c2d(plant.blocks(), 0.025, waterbed::lti::Discretization::Zoh).unwrap();
    let delay = DiscreteBlock::delay(1, 0.025).unwrap();
    let want = discrete_time_response(Some(&[law]), &[sampled, delay], 0.025, &spec(4.0)).unwrap();
    assert_eq!(got.t.len(), 161);
    assert!(worst(&got.reference.y, &want.reference.y) < 1e-9);
    assert!(
        worst(
            &got.actuator.as_ref().unwrap().u,
            &want.actuator.as_ref().unwrap().u
        ) < 1e-9
    );
    assert!((got.reference.final_value - 1.0).abs() < 1e-12);
    assert!(
        got.reference.settling_time < 4.0,
        "{}",
        got.reference.settling_time
    );
}

/// Found by fuzzing: a static loop (no states) panicked in the steady
/// state's LU of a 0 × 0 matrix. Now T = k/(1 + k) at every sample, and
/// with the gain as the controller, PS = 1/(1 + k) and CS = k/(1 + k).
#[test]
fn a_static_discrete_loop_has_its_closed_forms() {
    let k = -0.6;
    let gain = DiscreteBlock::tf(&[k], &[1.0], 0.1).unwrap();
    let r = discrete_time_response(None, std::slice::from_ref(&gain), 0.1, &spec(1.0)).unwrap();
    assert!(r
        .reference
        .y
        .iter()
        .all(|&y| (y - k / (1.0 + k)).abs() < 1e-15));
    assert!((r.reference.final_value - k / (1.0 + k)).abs() < 1e-15);
    let r = discrete_time_response(Some(&[gain]), &[], 0.1, &spec(1.0)).unwrap();
    let input = r.input_disturbance.unwrap();
    assert!((input.final_value - 1.0 / (1.0 + k)).abs() < 1e-15);
    let u = r.actuator.unwrap();
    assert!(
        u.u.iter().all(|&v| (v - k / (1.0 + k)).abs() < 1e-15),
        "{:?}",
        &u.u[..3]
    );
}

//! Closed-loop step responses against closed forms, identities and
//! self-convergence (the python-control golden comparison is in
//! `time_response_golden.rs`).

mod common;

use serde_json::json;
use waterbed::analysis::time_response::{time_response, TimeResponse, TimeResponseSpec};
use waterbed::design::RunControl;
use waterbed::job::{
    run_envelope_job, synthetic_envelope, synthetic_scheduled_envelope, EnvelopeJob, ScheduleSpec,
};
use waterbed::lti::{Block, BlockSpec, LoopSpec};

fn blocks(json: &str) -> Vec<Block> {
    let spec: LoopSpec = serde_json::from_str(json).expect("loop spec");
    spec.blocks
        .iter()
        .map(|b| b.to_block().expect("block"))
        .collect()
}

fn respond(controller: &str, plant: &str, t_final: f64, dt: f64) -> TimeResponse {
    respond_to(controller, plant, t_final, dt, None)
}

/// With `max_error`: Some(1.0) keeps the first pair of runs (4 and 2
/// internal steps per dt), so the error at a given dt can be studied.
fn respond_to(
    controller: &str,
    plant: &str,
    t_final: f64,
    dt: f64,
    max_error: Option<f64>,
) -> TimeResponse {
    time_response(
        Some(&blocks(controller)),
        &blocks(plant),
        &TimeResponseSpec {
            t_final,
            dt: Some(dt),
            controller_blocks: None,
            max_error,
        },
    )
    .expect("time response")
}

fn max_error(got: &[f64], t: &[f64], want: impl Fn(f64) -> f64) -> f64 {
    got.iter()
        .zip(t)
        .map(|(g, &t)| (g - want(t)).abs())
        .fold(0.0, f64::max)
}

#[test]
fn first_order_loop_matches_its_closed_form() {
    // L = k/s: T = k/(s + k), S = s/(s + k), P S = 1/(s + k), C S = k s/(s + k).
    let k = 3.0;
    let r = respond(
        r#"{"blocks": [{"tf": {"num": [3], "den": [1]}}]}"#,
        r#"{"blocks": [{"tf": {"num": [1], "den": [1, 0]}}]}"#,
        4.0,
        1e-3,
    );
    let t = &r.t;
    let e = |t: f64| (-k * t).exp();
    assert!(max_error(&r.reference.y, t, |t| 1.0 - e(t)) < 1e-12);
    assert_eq!((r.substeps, r.error_estimate), (1, 0.0));
    assert!(max_error(&r.output_disturbance.y, t, e) < 1e-12);
    let input = r.input_disturbance.as_ref().expect("controller known");
    assert!(max_error(&input.y, t, |t| (1.0 - e(t)) / k) < 1e-12);
    let act = r.actuator.as_ref().expect("controller known");
    assert!(max_error(&act.u, t, |t| k * e(t)) < 1e-12);
    assert!((act.peak - k).abs() < 1e-12 && act.peak_time == 0.0);

    // Metrics: interpolated crossings of an exponential, O(dt²).
    assert!((r.reference.rise_time - 9f64.ln() / k).abs() < 1e-6);
    assert!((r.reference.settling_time - 50f64.ln() / k).abs() < 1e-6);
    assert_eq!(r.reference.overshoot_pct, 0.0);
    assert_eq!(r.reference.final_value, 1.0);
    let iae = (1.0 - e(4.0)) / k;
    assert!((r.reference.iae - iae).abs() < 1e-6, "{}", r.reference.iae);
    assert!((input.final_value - 1.0 / k).abs() < 1e-14);
    assert!(r.output_disturbance.final_value.abs() < 1e-14);
}

/// Found by fuzzing: a subnormal delay over a 4 s step divides to τ/dt = 0
/// and indexed a sample not yet computed. A delay below 1e-9·dt is none:
/// the response is the undelayed one, to the last bit.
#[test]
fn a_delay_that_divides_to_zero_steps_is_no_delay() {
    let plant = r#"{"blocks": [{"tf": {"num": [1], "den": [1, 1]}}]}"#;
    let delayed = r#"{"blocks": [{"tf": {"num": [1], "den": [1, 1]}}, {"delay": 5e-324}]}"#;
    let controller = r#"{"blocks": [{"tf": {"num": [2], "den": [1]}}]}"#;
    let a = respond(controller, delayed, 40.0, 4.0);
    let b = respond(controller, plant, 40.0, 4.0);
    assert_eq!(a.reference.y, b.reference.y);
    assert_eq!(a.output_disturbance.y, b.output_disturbance.y);
}

#[test]
fn second_order_loop_matches_overshoot_and_peak_time() {
    // L = ωn²/(s(s + 2ζωn)): the standard second-order closed loop.
    let (wn, zeta) = (4.0_f64, 0.3_f64);
    let wd = wn * (1.0 - zeta * zeta).sqrt();
    let controller = format!(
        r#"{{"blocks": [{{"tf": {{"num": [{}], "den": [1]}}}}]}}"#,
        wn * wn
    );
    let plant = format!(
        r#"{{"blocks": [{{"tf": {{"num": [1], "den": [1, {}, 0]}}}}]}}"#,
        2.0 * zeta * wn
    );
    let r = respond(&controller, &plant, 8.0, 1e-3);
    let y = |t: f64| {
        1.0 - (-zeta * wn * t).exp()
            * ((wd * t).cos() + zeta / (1.0 - zeta * zeta).sqrt() * (wd * t).sin())
    };
    assert!(max_error(&r.reference.y, &r.t, y) < 1e-11);
    let overshoot = 100.0 * (-std::f64::consts::PI * zeta / (1.0 - zeta * zeta).sqrt()).exp();
    // The sampled peak is within dt of the true one: O(dt²) in value.
    assert!(
        (r.reference.overshoot_pct - overshoot).abs() < 1e-3,
        "{} vs {overshoot}",
        r.reference.overshoot_pct
    );
    assert!((r.reference.peak_time - std::f64::consts::PI / wd).abs() <= 1e-3);
}

/// y of the pure-delay loop L = k e^{−sτ}/s under a unit reference step:
/// Σₙ (−1)ⁿ⁺¹ kⁿ (t − nτ)₊ⁿ / n! (the inverse transform of
/// Σₙ (−1)ⁿ⁺¹ Lⁿ / s).
fn delay_loop_y(k: f64, tau: f64, t: f64) -> f64 {
    let mut sum = 0.0;
    let mut n = 1;
    while t > n as f64 * tau {
        let x = k * (t - n as f64 * tau);
        let term = (1..=n).fold(1.0, |acc, i| acc * x / i as f64);
        sum += if n % 2 == 1 { term } else { -term };
        // xⁿ/n! for x ≤ k·t: past n = 3kt the tail is below rounding.
        if n as f64 > 3.0 * k * t + 30.0 && term < 1e-18 {
            break;
        }
        n += 1;
    }
    sum
}

fn delay_loop_error(k: f64, tau: f64, dt: f64) -> f64 {
    let controller = format!(r#"{{"blocks": [{{"tf": {{"num": [{k}], "den": [1]}}}}]}}"#);
    let plant =
        format!(r#"{{"blocks": [{{"tf": {{"num": [1], "den": [1, 0]}}}}, {{"delay": {tau}}}]}}"#);
    let r = respond_to(&controller, &plant, 6.0, dt, Some(1.0));
    assert_eq!(r.delay, tau);
    assert_eq!(r.substeps, 4);
    let err = max_error(&r.reference.y, &r.t, |t| delay_loop_y(k, tau, t));
    // The report's own estimate is of the right size.
    assert!(
        (0.25 * r.error_estimate..=3.0 * r.error_estimate).contains(&err),
        "τ {tau}, dt {dt}: error {err:.3e}, estimate {:.3e}",
        r.error_estimate
    );
    err
}

#[test]
fn pure_delay_loop_matches_the_method_of_steps() {
    // τ a multiple of dt (the buffer alone), with a fractional part, and
    // shorter than dt (the implicit step).
    for (tau, dt, tol) in [(0.35, 1e-3, 1e-6), (0.3505, 1e-3, 1e-6), (4e-4, 1e-3, 1e-6)] {
        let err = delay_loop_error(1.0, tau, dt);
        assert!(err < tol, "τ {tau}, dt {dt}: error {err:.3e}");
    }
}

#[test]
fn delayed_loops_are_refined_to_the_error_target() {
    let (k, tau) = (1.2, 0.3503);
    let controller = format!(r#"{{"blocks": [{{"tf": {{"num": [{k}], "den": [1]}}}}]}}"#);
    let plant =
        format!(r#"{{"blocks": [{{"tf": {{"num": [1], "den": [1, 0]}}}}, {{"delay": {tau}}}]}}"#);
    // At 4 steps per dt the estimates exceed these targets.
    for (dt, target) in [(4e-3, Some(1e-8)), (2e-2, None), (2e-2, Some(1e-7))] {
        let r = respond_to(&controller, &plant, 6.0, dt, target);
        let want = target.unwrap_or(1e-6);
        let err = max_error(&r.reference.y, &r.t, |t| delay_loop_y(k, tau, t));
        assert!(
            r.error_estimate <= want,
            "dt {dt}: estimate {:.3e}",
            r.error_estimate
        );
        assert!(
            err <= 3.0 * want,
            "dt {dt}: error {err:.3e}, target {want:.1e}"
        );
        assert!(
            r.substeps > 4 && r.substeps.is_power_of_two(),
            "{}",
            r.substeps
        );
    }
}

#[test]
fn delayed_loop_converges_at_second_order() {
    // Neither internal step (dt/4) divides τ = 0.3503, so both runs carry a
    // fractional delay; the observed order must be at least two.
    for tau in [0.3503, 4e-4] {
        let (e1, e2) = (
            delay_loop_error(1.2, tau, 4e-3),
            delay_loop_error(1.2, tau, 2e-3),
        );
        let order = (e1 / e2).log2();
        assert!(
            order >= 1.7,
            "τ {tau}: errors {e1:.3e}, {e2:.3e}, order {order:.2}"
        );
    }
}

/// The README's loop (`docs/examples/analyze.json`): PI and a double lead,
/// then actuator, short-period airframe, sensor filter and a 25 ms delay.
const DEMO_CONTROLLER: &str = r#"{"blocks": [
    {"tf": {"num": [0.18, 1.9], "den": [1, 0]}},
    {"zpk": {"zeros": [[-12, 0], [-12, 0]], "poles": [[-60, 0], [-60, 0]], "gain": 25}}]}"#;
const DEMO_PLANT: &str = r#"{"blocks": [
    {"tf": {"num": [20.2], "den": [1, 20.2]}},
    {"short_period": {"z_alpha": -1.2, "m_alpha": 18, "m_q": -1, "z_delta": -0.15, "m_delta": 25}},
    {"tf": {"num": [1], "den": [0.02, 1]}},
    {"delay": 0.025}]}"#;

#[test]
fn output_and_reference_responses_sum_to_one() {
    // S + T = 1 sample by sample, through the delay.
    let r = respond(DEMO_CONTROLLER, DEMO_PLANT, 10.0, 1e-3);
    for (a, b) in r.reference.y.iter().zip(&r.output_disturbance.y) {
        assert!((a + b - 1.0).abs() < 1e-12, "{a} + {b}");
    }
    assert!((r.reference.final_value - 1.0).abs() < 1e-12);
    assert!((r.reference.y.last().copied().unwrap_or(0.0) - 1.0).abs() < 1e-6);
    let act = r.actuator.as_ref().expect("controller known");
    // The actuator receives nothing before the delay has passed.
    for (t, u) in r.t.iter().zip(&act.u) {
        if *t < r.delay - 1e-12 {
            assert_eq!(*u, 0.0, "u({t}) before τ");
        }
    }
}

#[test]
fn fractional_delay_self_converges_on_the_demo_loop() {
    // At 4 internal steps per dt (no refinement): a 4× finer dt agrees
    // within the estimates.
    let fine = respond_to(DEMO_CONTROLLER, DEMO_PLANT, 3.0, 2.5e-4, Some(1.0));
    let coarse = respond_to(DEMO_CONTROLLER, DEMO_PLANT, 3.0, 1e-3, Some(1.0));
    let gap_to_fine = |r: &TimeResponse| {
        r.reference
            .y
            .iter()
            .enumerate()
            .map(|(k, y)| (y - fine.reference.y[4 * k]).abs())
            .fold(0.0, f64::max)
    };
    let gap = gap_to_fine(&coarse);
    assert!(gap < 1e-4, "dt 1e-3 vs 2.5e-4: {gap:.3e}");
    let bound = 3.0 * (coarse.error_estimate + fine.error_estimate);
    assert!(gap <= bound && gap > 0.0, "{gap:.3e} vs {bound:.3e}");
    // Refined to the default target, dt 1e-3 meets it against the fine run.
    let refined = respond(DEMO_CONTROLLER, DEMO_PLANT, 3.0, 1e-3);
    assert!(refined.substeps > 4 && refined.error_estimate <= 1e-6);
    let gap = gap_to_fine(&refined);
    let bound = 3.0 * (refined.error_estimate + fine.error_estimate);
    assert!(gap <= bound, "{gap:.3e} vs {bound:.3e}");
}

#[test]
fn without_the_split_only_the_loop_responses_are_given() {
    let mut all = blocks(DEMO_CONTROLLER);
    all.extend(blocks(DEMO_PLANT));
    let r = time_response(
        None,
        &all,
        &TimeResponseSpec {
            t_final: 2.0,
            dt: Some(1e-3),
            controller_blocks: None,
            max_error: None,
        },
    )
    .expect("response");
    let with = respond(DEMO_CONTROLLER, DEMO_PLANT, 2.0, 1e-3);
    assert!(r.input_disturbance.is_none() && r.actuator.is_none());
    let gap = max_error(&r.reference.y, &r.t, |t| {
        with.reference.y[(t / 1e-3).round() as usize]
    });
    // The same T, but the held signal differs (e here, u with the split), so
    // the two agree to the discretization error each run estimates.
    let bound = 2.0 * (r.error_estimate + with.error_estimate);
    assert!(gap < bound && gap < 1e-4, "{gap:.3e} vs bound {bound:.3e}");
}

// ------------------------------------------------------------ envelopes

fn spec_blocks(specs: &[BlockSpec]) -> Vec<Block> {
    specs.iter().map(|b| b.to_block().expect("block")).collect()
}

/// The largest difference between two responses' samples, relative to
/// the larger magnitude of each signal.
fn response_gap(a: &TimeResponse, b: &TimeResponse) -> f64 {
    let gap = |x: &[f64], y: &[f64]| {
        let scale = x.iter().chain(y).fold(1e-300, |m: f64, v| m.max(v.abs()));
        assert_eq!(x.len(), y.len());
        x.iter()
            .zip(y)
            .fold(0.0, |m: f64, (p, q)| m.max((p - q).abs() / scale))
    };
    assert_eq!(a.t, b.t);
    [
        gap(&a.reference.y, &b.reference.y),
        gap(&a.output_disturbance.y, &b.output_disturbance.y),
        gap(
            &a.input_disturbance.as_ref().expect("split").y,
            &b.input_disturbance.as_ref().expect("split").y,
        ),
        gap(
            &a.actuator.as_ref().expect("split").u,
            &b.actuator.as_ref().expect("split").u,
        ),
    ]
    .into_iter()
    .fold(0.0, f64::max)
}

/// Every case of an envelope gets its own loop's step responses: designed
/// cases with the reported controller (rebuilt from its numbers), an
/// analysed case with its own; an unstable case keeps its analysis and a
/// warning instead, an invalid case only its error.
#[test]
fn envelope_cases_get_their_own_step_responses() {
    let base = synthetic_envelope(3, 0.5, 2.0).expect("envelope");
    let first = run_envelope_job(&base, &RunControl::new()).expect("designed");
    let designed = first.cases[0].controller.as_ref().expect("controller");
    let mut job = serde_json::to_value(&base).expect("json");
    let plant = job["cases"][0]["plant"].clone();
    let cases = job["cases"].as_array_mut().expect("cases");
    cases.push(json!({"name": "own", "plant": plant,
        "controller": {"blocks": [common::controller_spec(designed)]}}));
    cases.push(json!({"name": "unstable", "plant": plant,
        "controller": {"blocks": [{"tf": {"num": [-1.0], "den": [1.0]}}]}}));
    cases
        .push(json!({"name": "invalid", "plant": {"blocks": [{"tf": {"num": [1.0], "den": []}}]}}));
    let spec = TimeResponseSpec {
        t_final: 4.0,
        dt: Some(0.01),
        controller_blocks: None,
        max_error: None,
    };
    job["time_response"] = serde_json::to_value(spec).expect("json");
    let j: EnvelopeJob = serde_json::from_value(job.clone()).expect("job");
    let out = run_envelope_job(&j, &RunControl::new()).expect("envelope");
    assert_eq!(out.cases.len(), 6);
    for (i, c) in out.cases.iter().enumerate().take(4) {
        let r = c
            .time_response
            .as_ref()
            .unwrap_or_else(|| panic!("case {i}: {:?}", c.warnings));
        let own: LoopSpec = match c.controller.as_ref() {
            Some(designed) => LoopSpec {
                blocks: vec![common::controller_spec(designed)],
            },
            None => serde_json::from_value(job["cases"][i]["controller"].clone()).expect("own"),
        };
        let plant: LoopSpec =
            serde_json::from_value(job["cases"][i]["plant"].clone()).expect("plant");
        let want = time_response(
            Some(&spec_blocks(&own.blocks)),
            &spec_blocks(&plant.blocks),
            &spec,
        )
        .expect("reference");
        let gap = response_gap(r, &want);
        assert!(gap <= 1e-9, "case {i}: {gap}");
        assert_eq!(r.t.len(), 401);
        assert!(
            (r.reference.final_value - 1.0).abs() < 1e-9,
            "case {i}: integral action"
        );
        assert!(c.warnings.is_empty(), "case {i}: {:?}", c.warnings);
    }
    // Case 3 flies case 0's designed controller on case 0's plant.
    assert!(
        response_gap(
            out.cases[3].time_response.as_ref().expect("own"),
            out.cases[0].time_response.as_ref().expect("designed")
        ) <= 1e-9
    );
    let unstable = &out.cases[4];
    assert_eq!(unstable.closed_loop_stable, Some(false));
    assert!(unstable.ms.is_some() && unstable.time_response.is_none());
    assert!(
        unstable.warnings.iter().any(|w| w.contains("unstable")),
        "{:?}",
        unstable.warnings
    );
    let invalid = &out.cases[5];
    assert!(
        invalid.error.is_some() && invalid.time_response.is_none() && invalid.warnings.is_empty()
    );

    // A scheduled law: every case flies the law at its point.
    let law = ScheduleSpec {
        variables: vec!["qbar".into()],
        polynomial_degree: Some(1),
        breakpoints: None,
        lead_regions: None,
        smoothness: None,
    };
    let mut scheduled = synthetic_scheduled_envelope(3, 0.5, 2.0, law).expect("scheduled");
    scheduled.time_response = Some(spec);
    let out = run_envelope_job(&scheduled, &RunControl::new()).expect("law");
    for c in &out.cases {
        let r = c.time_response.as_ref().expect("law's response");
        assert!((r.reference.final_value - 1.0).abs() < 1e-9);
    }
}

/// A bad envelope `time_response` is refused before any case runs, naming
/// the field; so are responses that would hold more than 2e6 samples.
#[test]
fn bad_envelope_time_responses_name_the_field() {
    let refuse = |n: usize, t: serde_json::Value, field: &str| {
        let mut job =
            serde_json::to_value(synthetic_envelope(n, 0.5, 2.0).expect("envelope")).expect("json");
        job["time_response"] = t;
        let j: EnvelopeJob = serde_json::from_value(job).expect("parses");
        let e = j.prepare().expect_err("refused");
        assert_eq!(e.field(), Some(field), "{e}");
        e.to_string()
    };
    refuse(
        2,
        json!({"t_final": 1.0, "controller_blocks": 1}),
        "time_response.controller_blocks",
    );
    refuse(2, json!({"t_final": 0.0}), "time_response.t_final");
    refuse(2, json!({"t_final": 1e6, "dt": 1e-3}), "time_response.dt");
    let e = refuse(
        20,
        json!({"t_final": 100.0, "dt": 5e-4}),
        "time_response.dt",
    );
    assert!(e.contains("20 cases × 200001 samples"), "{e}");
}

/// A step response stops at its next checkpoint when the job on its thread
/// is cancelled or past its deadline, and reports the interruption, never
/// a partial trace: rational and delayed loops alike (the service turns
/// the error into CANCELLED / DEADLINE_EXCEEDED).
#[test]
fn step_responses_stop_when_the_job_is_interrupted() {
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;
    use waterbed::numerics::interrupt::{watch, Watch};
    let plant = r#"{"blocks": [{"tf": {"num": [1], "den": [1, 1]}}]}"#;
    let delayed = r#"{"blocks": [{"tf": {"num": [1], "den": [1, 1]}}, {"delay": 0.013}]}"#;
    let spec = TimeResponseSpec {
        t_final: 50.0,
        dt: Some(1e-3),
        controller_blocks: None,
        max_error: None,
    };
    for loop_json in [plant, delayed] {
        let cancelled = Watch {
            cancel: Some(Arc::new(AtomicBool::new(true))),
            deadline: None,
        };
        let guard = watch(cancelled);
        let e = time_response(None, &blocks(loop_json), &spec).unwrap_err();
        assert!(matches!(e, waterbed::Error::Cancelled { .. }), "{e}");
        drop(guard);
        let expired = Watch {
            cancel: None,
            deadline: Some(std::time::Instant::now()),
        };
        let guard = watch(expired);
        let e = time_response(None, &blocks(loop_json), &spec).unwrap_err();
        assert!(matches!(e, waterbed::Error::DeadlineExceeded { .. }), "{e}");
        drop(guard);
        // Without a watch the same run completes.
        let r = time_response(None, &blocks(loop_json), &spec).unwrap();
        assert!((r.reference.final_value - 0.5).abs() < 1e-6);
    }
}

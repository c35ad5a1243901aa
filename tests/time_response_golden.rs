//! Step responses against python-control 0.10's `step_response` and
//! `step_info` on rational loops (golden file written by the committed
//! `tests/golden/gen_step_responses.py`).

use serde_json::Value;
use waterbed::analysis::time_response::{time_response, TimeResponseSpec};
use waterbed::lti::{Block, TransferFunction};

fn tf(v: &Value) -> Block {
    let coeffs = |k: &str| -> Vec<f64> {
        v[k].as_array()
            .expect("coefficients")
            .iter()
            .map(|c| c.as_f64().expect("number"))
            .collect()
    };
    Block::Tf(TransferFunction::new(&coeffs("num"), &coeffs("den")).expect("tf"))
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

#[test]
fn step_responses_match_python_control() {
    let text = include_str!("golden/step_responses.json");
    let golden: Value = serde_json::from_str(text).expect("golden json");
    let cases = golden["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 4);
    let mut worst: f64 = 0.0;
    for case in cases {
        let name = case["name"].as_str().unwrap_or("?");
        let dt = case["dt"].as_f64().expect("dt");
        let every = case["store_every"].as_u64().expect("store_every") as usize;
        let r = time_response(
            Some(&[tf(&case["c"])]),
            &[tf(&case["p"])],
            &TimeResponseSpec {
                t_final: case["t_final"].as_f64().expect("t_final"),
                dt: Some(dt),
                controller_blocks: None,
                max_error: None,
            },
        )
        .expect("time response");
        let input = r.input_disturbance.as_ref().expect("controller known");
        let actuator = r.actuator.as_ref().expect("controller known");
        let ours = [
            ("t", &r.reference.y),
            ("s", &r.output_disturbance.y),
            ("ps", &input.y),
            ("cs", &actuator.u),
        ];
        for (key, y) in ours {
            let want = numbers(&case["responses"][key]);
            assert_eq!(want.len(), (y.len() - 1) / every + 1, "{name} {key}");
            let scale = want.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
            for (i, w) in want.iter().enumerate() {
                let err = (y[i * every] - w).abs() / scale;
                worst = worst.max(err);
                assert!(
                    err < 1e-9,
                    "{name} {key}[{}]: {} vs {w}",
                    i * every,
                    y[i * every]
                );
            }
        }
        // python-control reads its metrics off the samples; ours are
        // interpolated between them: within one step.
        let info = &case["step_info"];
        let get = |k: &str| info[k].as_f64().expect("step_info field");
        assert!(
            (r.reference.rise_time - get("RiseTime")).abs() <= 2.0 * dt,
            "{name} rise"
        );
        assert!(
            (r.reference.settling_time - get("SettlingTime")).abs() <= dt,
            "{name} settling {} vs {}",
            r.reference.settling_time,
            get("SettlingTime")
        );
        assert!(
            (r.reference.overshoot_pct - get("Overshoot")).abs() < 1e-7,
            "{name} overshoot"
        );
        assert!((r.reference.peak - get("Peak")).abs() < 1e-9, "{name} peak");
        assert!(
            (r.reference.peak_time - get("PeakTime")).abs() < 1e-12,
            "{name} peak time"
        );
    }
    eprintln!("worst relative sample error against python-control: {worst:.2e}");
}

//! The `waterbed` binary: the analyze contract, the demo, and bad input
//! (exit code 2 and a message naming the field — never a panic).

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn waterbed(args: &[&str], stdin: Option<&str>) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_waterbed"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("binary runs");
    if let Some(text) = stdin {
        child
            .stdin
            .take()
            .unwrap()
            .write_all(text.as_bytes())
            .unwrap();
    } else {
        drop(child.stdin.take());
    }
    child.wait_with_output().unwrap()
}

fn analyze_stdin(json: &str) -> Output {
    waterbed(&["analyze", "-"], Some(json))
}

/// The run succeeded; its stdout as JSON.
fn json_of(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn analyze_reports_the_contract_fields() {
    let job = r#"{"loop": {"blocks": [{"tf": {"num": [0, 0, 4.0], "den": [0, 1.0, 2.0, 1.0]}}]},
                 "grid": {"w_min": 0.001, "w_max": 1000.0, "points": 2000}}"#;
    let out = analyze_stdin(job);
    let r = json_of(&out);
    for key in [
        "open_loop_unstable_poles",
        "closed_loop_stable",
        "gain_margins",
        "phase_margins",
        "ms",
        "ms_freq",
        "mt",
        "mt_freq",
        "stability_margin",
        "guaranteed",
        "bode_integral",
        "warnings",
    ] {
        assert!(r.get(key).is_some(), "missing {key}");
    }
    for key in [
        "gain_margin_upper_db",
        "gain_margin_lower_db",
        "phase_margin_deg",
    ] {
        assert!(
            r["guaranteed"].get(key).is_some(),
            "missing guaranteed.{key}"
        );
    }
    for key in [
        "numeric",
        "theory",
        "relative_error",
        "positive_area",
        "negative_area",
        "formula",
    ] {
        assert!(
            r["bode_integral"].get(key).is_some(),
            "missing bode_integral.{key}"
        );
    }
    // 4/(s+1)² (leading zeros trimmed): PM 60° at √3, M_s = √2.
    assert!((r["phase_margins"][0]["deg"].as_f64().unwrap() - 60.0).abs() < 1e-9);
    assert!((r["ms"].as_f64().unwrap() - 2f64.sqrt()).abs() < 1e-9);
    assert_eq!(r["grid"]["points"], 2000);
}

#[test]
fn analyze_reads_a_file_and_all_block_kinds() {
    let dir = std::env::temp_dir().join(format!("waterbed-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("job.json");
    let job = r#"{"loop": {"blocks": [
        {"zpk": {"zeros": [[-2.0, 0.0]], "poles": [[-1.0, 3.0], [-1.0, -3.0]], "gain": 2.0}},
        {"ss": {"a": [[-5.0]], "b": [[1.0]], "c": [[5.0]], "d": [[0.0]]}},
        {"short_period": {"z_alpha": -1.2, "m_alpha": 18.0, "m_q": -1.0, "z_delta": -0.15, "m_delta": 25.0, "output": "alpha"}},
        {"tf": {"num": [1.0], "den": [1.0, 20.0]}},
        {"delay": 0.01}]}}"#;
    std::fs::write(&path, job).unwrap();
    let out = waterbed(&["analyze", path.to_str().unwrap(), "--pretty"], None);
    let r = json_of(&out);
    assert_eq!(r["stability_method"], "STABILITY_METHOD_NYQUIST");
    assert_eq!(r["open_loop_unstable_poles"].as_array().unwrap().len(), 1);
}

#[test]
fn demo_prints_a_table_and_json() {
    let out = waterbed(&["demo"], None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    for needle in [
        "unstable open-loop poles",
        "gain margins",
        "phase margins",
        "M_s",
        "Eq. 7",
        "Eq. 8",
    ] {
        assert!(
            text.contains(needle),
            "demo output lacks {needle:?}:\n{text}"
        );
    }
    // The demo is a gRPC client of an in-process server: it shows each RPC.
    for needle in [
        "in-process gRPC server on 127.0.0.1:",
        "DesignStream",
        "Optimized design",
        "Envelope",
        "point-cloud fit",
    ] {
        assert!(
            text.contains(needle),
            "demo output lacks {needle:?}:\n{text}"
        );
    }
    let dir = std::env::temp_dir().join(format!("waterbed-demo-test-{}", std::process::id()));
    let out = waterbed(
        &["demo", "--json", "--figures", dir.to_str().unwrap()],
        None,
    );
    assert!(out.status.success());
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let a = &r["analysis"];
    assert_eq!(a["closed_loop_stable"], true);
    // Enums by name, as in the protobuf JSON mapping, never bare integers.
    assert_eq!(a["stability_method"], "STABILITY_METHOD_NYQUIST");
    assert_eq!(a["gain_margins"][0]["side"], "MARGIN_SIDE_LOWER");
    assert_eq!(r["design"]["controller"]["structure"], "STRUCTURE_PI_LEAD2");
    assert_eq!(r["envelope_cases"][0]["mode"], "CASE_MODE_DESIGNED");
    let pu = a["open_loop_unstable_poles"][0]["re"].as_f64().unwrap();
    assert!(
        (2.5..3.5).contains(&pu),
        "X-29-class p_u ≈ 3 rad/s, got {pu}"
    );
    // Live progress, then a design better than the hand-tuned loop.
    let progress = r["design_progress"].as_array().unwrap();
    assert!(progress.len() > 5);
    let design_ms = r["design"]["ms"].as_f64().unwrap();
    assert!(design_ms < a["ms"].as_f64().unwrap());
    // The envelope: every case, then the fit over them.
    let cases = r["envelope_cases"].as_array().unwrap();
    assert_eq!(cases.len(), 10);
    let pus: Vec<f64> = cases.iter().map(|c| c["p_u"].as_f64().unwrap()).collect();
    assert!(pus.iter().any(|&p| p <= 0.5 + 1e-12) && pus.iter().any(|&p| p >= 5.0 - 1e-12));
    assert_eq!(r["envelope"]["cases"], 10);
    // The same conditions under one law (linear in q̄ and Mach): every case
    // with the law's controller and Stein's estimate; the worst is the law's.
    let law_cases = r["scheduled_cases"].as_array().unwrap();
    assert_eq!(law_cases.len(), 10);
    let law = &r["scheduled"]["schedule"];
    assert_eq!(law["variables"], serde_json::json!(["qbar", "mach"]));
    assert_eq!(law["table"].as_array().unwrap().len(), 3);
    let mut worst: f64 = 0.0;
    for c in law_cases {
        assert!(
            c["controller"]["kp"].is_number() && c["stein_ms"].is_number(),
            "{c}"
        );
        worst = worst.max(c["ms"].as_f64().unwrap());
    }
    assert_eq!(law["worst_ms"].as_f64().unwrap(), worst);
    // The figures of the run, in the folder it names.
    let figures = r["figures"].as_array().unwrap();
    assert_eq!(figures.len(), 12, "{figures:?}");
    for name in ["hand_tuned_nichols.svg", "design_nichols.svg"] {
        assert!(
            figures.iter().any(|f| f.as_str().unwrap().ends_with(name)),
            "{name}: {figures:?}"
        );
    }
    // The optimal design's step response beside the hand-tuned one, as
    // data (both replies) and as a figure.
    assert!(figures
        .iter()
        .any(|f| f.as_str().unwrap().ends_with("compare_step_responses.svg")));
    for reply in [a, &r["design"]] {
        let t = &reply["time_response"];
        let final_value = t["reference"]["final_value"].as_f64().unwrap();
        assert!(
            (final_value - 1.0).abs() < 1e-9,
            "integral action: {final_value}"
        );
        assert_eq!(t["t"].as_array().unwrap().len(), 2001);
        assert!(t["actuator"]["peak"].as_f64().unwrap() > 0.0);
    }
    assert!(
        figures
            .iter()
            .any(|f| f.as_str().unwrap().ends_with("scheduled_gains.svg")),
        "the law's gains beside each case's own optimum: {figures:?}"
    );
    for f in figures {
        let svg = std::fs::read_to_string(f.as_str().unwrap()).unwrap();
        assert!(svg.contains("<svg") && !svg.contains("NaN"));
    }
    assert!(r["envelope"]["fit"]["mean"]["omega_a"].as_f64().unwrap() > 0.0);
}

/// Each case: job text, expected fragment of the error message.
const BAD_INPUT: &[(&str, &str)] = &[
    (
        r#"{"loop": {"blocks": [{"tf": {"num": [0, 0], "den": [1, 1]}}]}}"#,
        "loop.blocks[0].tf.num: all coefficients are zero",
    ),
    (
        r#"{"loop": {"blocks": [{"tf": {"num": [1], "den": []}}]}}"#,
        "loop.blocks[0].tf.den: is empty",
    ),
    (
        r#"{"loop": {"blocks": [{"tf": {"num": [1], "den": [0, 0, 0]}}]}}"#,
        "loop.blocks[0].tf.den: all coefficients are zero",
    ),
    (
        r#"{"loop": {"blocks": [{"tf": {"num": [1], "den": [1, 1]}}, {"tf": {"num": [1], "den": [1, 2]}}, {"tf": {"num": [1, 2, 3, 4], "den": [1]}}]}}"#,
        "loop: the loop is improper",
    ),
    (
        r#"{"loop": {"blocks": [{"tf": {"num": [1], "den": [1, 1]}}, {"delay": -0.1}]}}"#,
        "loop.blocks[1].delay: is -0.1 s",
    ),
    (
        r#"{"loop": {"blocks": [{"ss": {"a": [[1, 0], [0, 1]], "b": [[1]], "c": [[1, 0]]}}]}}"#,
        "loop.blocks[0].ss.b: has 1 rows; A has 2",
    ),
    (
        r#"{"loop": {"blocks": [{"ss": {"a": [[1, 0], [0]], "b": [[1], [1]], "c": [[1, 0]]}}]}}"#,
        "loop.blocks[0].ss.a[1]: has 1 columns",
    ),
    (
        r#"{"loop": {"blocks": [{"zpk": {"poles": [[-1, 2]], "gain": 1}}]}}"#,
        "loop.blocks[0].zpk.poles[0]: complex value [-1, 2] has no conjugate",
    ),
    (
        r#"{"loop": {"blocks": [{"zpk": {"poles": [[-1, 0]], "gain": 0}}]}}"#,
        "loop.blocks[0].zpk.gain: is zero",
    ),
    (
        r#"{"loop": {"blocks": []}}"#,
        "loop.blocks: a loop needs at least one block",
    ),
    (
        r#"{"loop": {"blocks": [{"tf": {"num": [1], "den": [1, 1]}}]}, "grid": {"w_min": -1, "w_max": 10, "points": 100}}"#,
        "grid.w_min",
    ),
    (
        r#"{"loop": {"blocks": [{"tf": {"num": [1], "den": [1, 1]}}]}, "grid": {"w_min": 1, "w_max": 10, "points": 1}}"#,
        "grid.points",
    ),
    (
        r#"{"loop": {"blocks": [{"tf": {"num": [1, 1], "den": [1, 2]}}, {"delay": 0.1}]}}"#,
        "loop: a loop with a delay must be strictly proper",
    ),
    (
        r#"{"loop": {"blocks": [{"tf": {"num": [1], "den": [1, 1]}}]}, "gird": {}}"#,
        "unknown field `gird`",
    ),
    (
        r#"{"loop": {"blocks": [{"tf": {"num": [1], "den": [1, 1e999]}}]}}"#,
        "invalid job",
    ),
    (
        r#"{"loop": {"blocks": [{"transfer": {"num": [1], "den": [1, 1]}}]}}"#,
        "unknown variant `transfer`",
    ),
    (
        r#"{"loop": {"blocks": [{"tf": {"num": [1], "den": [1, 1]}}]"#,
        "invalid job",
    ),
    (
        r#"{"loop": {"blocks": [{"short_period": {"z_alpha": -1, "m_alpha": 2, "m_q": -1, "m_delta": 0}}]}}"#,
        "loop.blocks[0].short_period.m_delta",
    ),
];

#[test]
fn bad_input_exits_2_and_names_the_field() {
    for (job, fragment) in BAD_INPUT {
        let out = analyze_stdin(job);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "job {job}: stderr {err}");
        assert!(
            err.contains(fragment),
            "job {job}: expected {fragment:?} in {err:?}"
        );
        assert!(!err.contains("panicked"), "{err}");
        assert!(out.stdout.is_empty());
    }
}

#[test]
fn order_over_200_is_rejected() {
    let den: Vec<String> = std::iter::once("1".to_string())
        .chain(std::iter::repeat_n("0.5".to_string(), 201))
        .collect();
    let job = format!(
        r#"{{"loop": {{"blocks": [{{"tf": {{"num": [1], "den": [{}]}}}}]}}}}"#,
        den.join(",")
    );
    let out = analyze_stdin(&job);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("loop.blocks[0].tf.den: degree 201 exceeds the limit of 200"),
        "{err}"
    );
}

#[test]
fn missing_file_and_bad_arguments_exit_2() {
    let out = waterbed(&["analyze", "/nonexistent/job.json"], None);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/job.json"));
    let out = waterbed(&["frobnicate"], None);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn non_finite_values_from_library_callers_are_rejected() {
    use waterbed::lti::{Delay, StateSpace, TransferFunction, Zpk};
    let e = TransferFunction::new(&[f64::NAN], &[1.0, 1.0]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "tf.num[0]: coefficient is NaN; all values must be finite"
    );
    let e = TransferFunction::new(&[1.0], &[1.0, f64::INFINITY]).unwrap_err();
    assert!(e.to_string().starts_with("tf.den[1]: coefficient is inf"));
    assert!(Zpk::new(&[[f64::NAN, 0.0]], &[], 1.0).is_err());
    assert!(Delay::new(f64::NAN).is_err());
    let e = StateSpace::new(&[vec![f64::NAN]], &[vec![1.0]], &[vec![1.0]], &[]).unwrap_err();
    assert!(e.to_string().starts_with("ss.a[0][0]"), "{e}");
}

#[test]
fn benchmark_loop_file_is_the_demo_loop() {
    // benches/data/loop10_delay.json (used by the python-control timing script)
    // must describe the same loop as the built-in demo.
    let job: waterbed::job::AnalyzeJob =
        serde_json::from_str(include_str!("../benches/data/loop10_delay.json")).unwrap();
    let file = job.loop_spec.to_open_loop("loop").unwrap();
    let demo = waterbed::job::demo_loop().unwrap();
    for w in [0.01, 1.0, 7.0, 30.0, 300.0] {
        let (a, b) = (file.response(w), demo.response(w));
        assert!((a - b).norm() <= 1e-12 * b.norm(), "ω = {w}: {a} vs {b}");
    }
    assert_eq!(file.delay(), demo.delay());
}

#[test]
fn limit_stein_and_its_inverses() {
    // Stein's X-29 design point (paper §III.B): p_u = 6, Ω₁ = 3, Ω_a = 40 → 1.7267.
    let out = waterbed(
        &[
            "limit",
            "stein",
            "--pu",
            "6",
            "--omega1",
            "3",
            "--omega-a",
            "40",
        ],
        None,
    );
    let r = json_of(&out);
    let ms = r["stein_ms"].as_f64().unwrap();
    assert!((ms - ((6.0 * std::f64::consts::PI + 3.0) / 40.0).exp()).abs() < 1e-12);
    assert_eq!(format!("{ms:.4}"), "1.7267");
    // Inverse: the Ω_a needed for that M_s.
    let ms_arg = format!("{ms}");
    let out = waterbed(
        &[
            "limit", "stein", "--pu", "6", "--omega1", "3", "--ms", &ms_arg,
        ],
        None,
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((r["omega_a"].as_f64().unwrap() - 40.0).abs() < 1e-9);
    // Bad input names the flag and exits 2.
    let out = waterbed(
        &[
            "limit",
            "stein",
            "--pu",
            "6",
            "--omega1",
            "3",
            "--omega-a",
            "0",
        ],
        None,
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--omega-a"));
    let out = waterbed(
        &[
            "limit", "stein", "--pu", "6", "--omega1", "3", "--ms", "0.9",
        ],
        None,
    );
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn limit_fit_cloud_brackets_the_table_2_points() {
    let job = r#"{"points": [{"p_u": 1.51, "ms": 1.3}, {"p_u": 1.52, "ms": 1.3}, {"p_u": 2.86, "ms": 1.8},
                             {"p_u": 3.05, "ms": 1.7}, {"p_u": 5.12, "ms": 2.7}, {"p_u": 5.18, "ms": 2.0}]}"#;
    let out = waterbed(&["limit", "fit-cloud", "-"], Some(job));
    let r = json_of(&out);
    let line = |name: &str, pu: f64| {
        let (a, b) = (
            r[name]["a"].as_f64().unwrap(),
            r[name]["b"].as_f64().unwrap(),
        );
        (a * pu + b).exp()
    };
    for (pu, ms) in [
        (1.51, 1.3),
        (1.52, 1.3),
        (2.86, 1.8),
        (3.05, 1.7),
        (5.12, 2.7),
        (5.18, 2.0),
    ] {
        assert!(line("lower", pu) <= ms * (1.0 + 1e-9) && ms <= line("upper", pu) * (1.0 + 1e-9));
        assert!(line("lower", pu) <= line("mean", pu) && line("mean", pu) <= line("upper", pu));
    }
    let out = waterbed(
        &["limit", "fit-cloud", "-"],
        Some(r#"{"points": [{"p_u": 1.0, "ms": 1.2}]}"#),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("points"));
}

#[test]
fn analyze_with_limits_adds_the_limit_section() {
    let mut job: serde_json::Value = serde_json::to_value(waterbed::job::AnalyzeJob {
        loop_spec: waterbed::job::demo_loop_spec(),
        grid: None,
        limits: None,
        disk_skews: None,
        requirements: None,
        time_response: None,
    })
    .unwrap();
    job["limits"] = serde_json::json!({"actuator_bandwidth": 20.2, "structural_mode": 70.0, "sample_rate_hz": 40.0});
    let out = analyze_stdin(&job.to_string());
    let r = json_of(&out);
    let limit = &r["limit"];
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
        assert!(limit.get(key).is_some(), "limit.{key} missing");
    }
    assert_eq!(limit["omega_a"]["hardware"]["value"], 20.2);
    let (pu, o1) = (
        limit["sum_unstable_real"].as_f64().unwrap(),
        limit["omega_1"].as_f64().unwrap(),
    );
    let stein = ((std::f64::consts::PI * pu + o1) / 20.2).exp();
    assert!((limit["stein_ms"].as_f64().unwrap() - stein).abs() < 1e-12);
    assert!((limit["achieved_ms"].as_f64().unwrap() - r["ms"].as_f64().unwrap()).abs() < 1e-15);
    // Bad limits name the field.
    job["limits"] = serde_json::json!({"sample_rate_hz": -40.0});
    let out = analyze_stdin(&job.to_string());
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("limits.sample_rate_hz"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn demo_reports_the_distance_to_the_limit() {
    let out = waterbed(&["demo", "--json"], None);
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(r["analysis"]["limit"]["stein_ms"].as_f64().unwrap() > 1.0);
    let text = String::from_utf8(waterbed(&["demo"], None).stdout).unwrap();
    assert!(
        text.contains("Stein's M_s") && text.contains("rigorous floor"),
        "{text}"
    );
    // Both controllers at 40 Hz: stable, M_s above the continuous loop's,
    // equal to the library's unit-circle analysis of the same loop, and the
    // discrete Bode integral met.
    let digital = r["digital"].as_array().expect("digital section");
    assert_eq!(digital.len(), 3);
    let (kp, ki, z, p) = waterbed::job::DEMO_CONTROLLER;
    let spec = waterbed::job::examples::demo_digital_loop_spec(
        waterbed::job::pi_lead2(kp, ki, z, p),
        40.0,
    );
    let l = spec.to_discrete_loop("loop").unwrap();
    let want = waterbed::analysis::analyze_discrete(&l, &Default::default()).unwrap();
    let hand = &digital[0];
    assert_eq!(hand["ms"].as_f64().unwrap(), want.ms);
    assert!(want.ms > r["analysis"]["ms"].as_f64().unwrap());
    for d in digital {
        assert_eq!(d["closed_loop_stable"], true);
        assert_eq!(d["sample_time"], 0.025);
        let rel = d["bode_integral"]["relative_error"].as_f64().unwrap();
        assert!(rel < 1e-9, "{rel}");
    }
    assert!(digital[1]["ms"].as_f64().unwrap() > r["design"]["ms"].as_f64().unwrap());
    // The gains designed for the 40 Hz loop beat the continuous optimum run
    // at 40 Hz (on this plant; the w-plane cap is a different constraint).
    assert!(digital[2]["ms"].as_f64().unwrap() < digital[1]["ms"].as_f64().unwrap());
    assert!(text.contains("digital design"), "{text}");
    assert!(text.contains("At 40 Hz"), "{text}");
}

#[test]
fn design_runs_from_a_job_file_and_rejects_infeasible_specs() {
    let job = serde_json::to_string(&waterbed::job::demo_design_job().unwrap()).unwrap();
    let out = waterbed(&["design", "-"], Some(&job));
    let r = json_of(&out);
    for key in [
        "controller",
        "ms",
        "ms_freq",
        "analysis",
        "limit",
        "trace",
        "converged",
        "elapsed_ms",
    ] {
        assert!(r.get(key).is_some(), "missing {key}");
    }
    for key in ["structure", "kp", "ki", "lead_zero", "lead_pole"] {
        assert!(
            r["controller"].get(key).is_some(),
            "missing controller.{key}"
        );
    }
    // A PI + lead controller has no derivative gain: the field is left out.
    for key in ["kd", "tf"] {
        assert!(r["controller"].get(key).is_none(), "controller.{key}");
    }
    assert_eq!(r["analysis"]["closed_loop_stable"], true);
    // The optimized loop beats the hand-tuned demo controller on M_s.
    let hand =
        waterbed::analysis::analyze(&waterbed::job::demo_loop().unwrap(), &Default::default())
            .unwrap();
    assert!(r["ms"].as_f64().unwrap() < hand.ms);
    // Ω₁ beyond the cap cannot be met: a clear error, exit 2.
    let mut bad: serde_json::Value = serde_json::from_str(&job).unwrap();
    bad["design"]["omega_1"] = serde_json::json!(10.0);
    let out = waterbed(&["design", "-"], Some(&bad.to_string()));
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("omega_1"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Unknown fields are rejected.
    let mut bad: serde_json::Value = serde_json::from_str(&job).unwrap();
    bad["design"]["colour"] = serde_json::json!("red");
    let out = waterbed(&["design", "-"], Some(&bad.to_string()));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown field `colour`"));
}

#[test]
fn envelope_and_sweep_run_from_job_files() {
    let mut job =
        serde_json::to_value(waterbed::job::synthetic_envelope(4, 0.5, 3.0).unwrap()).unwrap();
    job["workers"] = serde_json::json!(2);
    let out = waterbed(&["envelope", "-"], Some(&job.to_string()));
    let r = json_of(&out);
    let cases = r["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 4);
    for (i, c) in cases.iter().enumerate() {
        assert_eq!(c["index"], i, "in index order");
        assert_eq!(c["mode"], "CASE_MODE_DESIGNED");
        assert_eq!(c["closed_loop_stable"], true);
    }
    assert!(r["summary"]["fit"]["upper"]["omega_a"].as_f64().unwrap() > 0.0);
    // A case without a controller and no design section: exit 2, the field.
    let bad = serde_json::json!({"cases": [job["cases"][0].clone()]});
    let out = waterbed(&["envelope", "-"], Some(&bad.to_string()));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cases[0].controller"));

    let mut sweep = serde_json::to_value(waterbed::job::demo_design_job().unwrap()).unwrap();
    sweep["sweep"] = serde_json::json!({"variable": "bandwidth_cap", "values": [5.0, 6.5]});
    let out = waterbed(&["sweep", "-"], Some(&sweep.to_string()));
    let r = json_of(&out);
    let points = r.as_array().unwrap();
    assert_eq!(points.len(), 2);
    // A wider cap can only help: M_s does not grow.
    let (a, b) = (
        points[0]["ms"].as_f64().unwrap(),
        points[1]["ms"].as_f64().unwrap(),
    );
    assert!(b <= a * (1.0 + 1e-6), "{b} > {a}");
    assert_eq!(points[1]["bandwidth_cap"], 6.5);
    sweep["sweep"]["values"] = serde_json::json!([]);
    let out = waterbed(&["sweep", "-"], Some(&sweep.to_string()));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("sweep.values"));
}

/// Progress goes to stderr only when it is a terminal: piped (as here,
/// and in every pipeline), stderr stays empty with or without `--quiet`,
/// and stdout is the whole JSON report.
#[test]
fn envelope_and_sweep_progress_never_touches_piped_output() {
    let mut job =
        serde_json::to_value(waterbed::job::synthetic_envelope(2, 0.5, 1.5).unwrap()).unwrap();
    job["workers"] = serde_json::json!(1);
    for args in [&["envelope", "-"][..], &["envelope", "--quiet", "-"][..]] {
        let out = waterbed(args, Some(&job.to_string()));
        assert!(
            out.stderr.is_empty(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(json_of(&out)["cases"].as_array().map(Vec::len), Some(2));
    }
    // A scheduled envelope's law design progress too.
    let scheduled = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/docs/examples/envelope_scheduled.json"
    );
    let out = waterbed(&["envelope", scheduled], None);
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(json_of(&out)["summary"]["schedule"]["worst_ms"]
        .as_f64()
        .is_some());
    let mut sweep = serde_json::to_value(waterbed::job::demo_design_job().unwrap()).unwrap();
    sweep["sweep"] = serde_json::json!({"values": [2.0]});
    let out = waterbed(&["sweep", "-q", "-"], Some(&sweep.to_string()));
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(json_of(&out).as_array().map(Vec::len), Some(1));
}

/// `waterbed envelope FILE > OUT` with stderr on a pseudo-terminal (util-linux
/// `script`, part of every Linux base system this project builds on): what
/// the terminal showed, the JSON written to OUT.
fn envelope_on_a_terminal(file: &str, quiet: bool, out: &std::path::Path) -> String {
    let command = format!(
        "'{}' envelope {} '{file}' > '{}'",
        env!("CARGO_BIN_EXE_waterbed"),
        if quiet { "--quiet" } else { "" },
        out.display()
    );
    let run = Command::new("script")
        .args(["-q", "-e", "-c", &command, "/dev/null"])
        .stdin(Stdio::null())
        .output()
        .expect("util-linux `script` runs (it gives the test its pseudo-terminal)");
    assert!(run.status.success(), "{command}: {run:?}");
    String::from_utf8_lossy(&run.stdout).into_owned()
}

/// A scheduled envelope has no case done until its law is designed: on a
/// terminal its bar follows the law's design, one outer iteration at a
/// time; `--quiet` draws nothing; the JSON on stdout is the same report.
#[test]
fn scheduled_envelope_shows_the_law_design_on_a_terminal() {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/docs/examples/envelope_scheduled.json"
    );
    let dir = std::env::temp_dir().join(format!("waterbed-tty-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (loud, silent) = (dir.join("loud.json"), dir.join("quiet.json"));
    let shown = envelope_on_a_terminal(file, false, &loud);
    assert!(
        shown.contains("cases; law design: nelder_mead run 0 it "),
        "{shown:?}"
    );
    assert!(shown.contains("best M_s 1."), "{shown:?}");
    let quiet = envelope_on_a_terminal(file, true, &silent);
    assert!(!quiet.contains("law design"), "{quiet:?}");
    let report = |p: &std::path::Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    };
    let (a, b) = (report(&loud), report(&silent));
    assert_eq!(
        a["summary"]["schedule"]["table"],
        b["summary"]["schedule"]["table"]
    );
    assert_eq!(a["cases"].as_array().map(Vec::len), Some(4));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn serve_rejects_bad_flags_with_exit_code_2() {
    let out = waterbed(&["serve", "--workers", "0"], None);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--workers"));
    let out = waterbed(&["serve", "--drain-secs", "-1"], None);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn load_drives_an_in_process_server() {
    let out = waterbed(
        &[
            "load",
            "--seconds",
            "0.3",
            "--clients",
            "1,2",
            "--envelope",
            "4",
        ],
        None,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    // One row per (method, clients) with requests served and none failed.
    for method in ["Analyze", "Design"] {
        for clients in ["1", "2"] {
            let row = text
                .lines()
                .find(|l| {
                    let f: Vec<&str> = l.split_whitespace().collect();
                    f.len() == 7 && f[0] == method && f[1] == clients
                })
                .unwrap_or_else(|| panic!("no {method} × {clients} row:\n{text}"));
            let f: Vec<&str> = row.split_whitespace().collect();
            assert!(f[2].parse::<usize>().unwrap() > 0, "{row}");
            assert_eq!(f[3], "0", "errors in {row}");
        }
    }
    assert!(text.contains("Envelope of 4 synthetic"), "{text}");
    assert!(text.contains("4 results"), "{text}");
    let out = waterbed(&["load", "--clients", "0"], None);
    assert_eq!(out.status.code(), Some(2));
}

/// Exit code 2 and a message that starts with `field` (after `error: `).
fn assert_refused(out: &Output, field: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.starts_with(&format!("error: {field}")), "{err}");
}

#[test]
fn envelope_with_bad_cases_returns_every_case() {
    // Case 1: plant and controller together above order 200; case 2: a
    // product of coefficients that overflows; case 3: a zero denominator.
    let (kp, ki, z, p) = waterbed::job::DEMO_CONTROLLER;
    let controller = serde_json::json!({"blocks": [waterbed::job::pi_lead2(kp, ki, z, p)]});
    let plant = serde_json::json!({"blocks": [{"tf": {"num": [1.0], "den": [1.0, 1.0]}},
                                               {"tf": {"num": [1.0], "den": [0.05, 1.0]}}]});
    let chain: Vec<[f64; 2]> = (0..200).map(|i| [-1.0 - 0.01 * i as f64, 0.0]).collect();
    let job = serde_json::json!({"cases": [
        {"plant": plant, "controller": controller},
        {"plant": plant, "controller": {"blocks": [{"zpk": {"zeros": [], "poles": chain, "gain": 1.0}}]}},
        {"plant": {"blocks": [{"tf": {"num": [1e300], "den": [1.0, 1.0]}}]},
         "controller": {"blocks": [{"tf": {"num": [1e300], "den": [1.0, 1.0]}}]}},
        {"plant": {"blocks": [{"tf": {"num": [1.0], "den": [0.0, 0.0]}}]}, "controller": controller},
        {"plant": plant, "controller": controller}
    ]});
    let out = waterbed(&["envelope", "-"], Some(&job.to_string()));
    let r = json_of(&out);
    let cases = r["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 5);
    for i in [0, 4] {
        assert_eq!(cases[i]["error"], "", "{}", cases[i]);
        assert!(cases[i]["ms"].as_f64().unwrap() > 1.0);
    }
    let error = |i: usize| cases[i]["error"].as_str().unwrap().to_string();
    assert!(
        error(1).starts_with("cases[1].controller: plant and controller together: total order 202"),
        "{}",
        error(1)
    );
    assert!(
        error(2).starts_with("cases[2].controller") && error(2).contains("overflows"),
        "{}",
        error(2)
    );
    assert!(
        error(3).starts_with("cases[3].plant.blocks[0].tf.den"),
        "{}",
        error(3)
    );
    assert!(cases[3].get("p_u").is_none(), "{}", cases[3]);
    assert!(r["summary"]["warnings"][0]
        .as_str()
        .unwrap()
        .starts_with("3 of 5 cases"));
    // Threads are capped.
    let mut job = job;
    job["workers"] = serde_json::json!(100_000);
    assert_refused(
        &waterbed(&["envelope", "-"], Some(&job.to_string())),
        "workers",
    );
}

#[test]
fn cli_limits_match_the_service() {
    // fit-cloud: 10⁵ points at most (the service's limit), finite scales.
    let points: Vec<_> = (0..100_001)
        .map(|i| serde_json::json!({"p_u": 1.0 + i as f64 * 1e-5, "ms": 1.5}))
        .collect();
    let job = serde_json::json!({"points": points}).to_string();
    assert_refused(
        &waterbed(&["limit", "fit-cloud", "-"], Some(&job)),
        "points: 100001 points; the limit is 100000",
    );
    let job = r#"{"points": [{"p_u": 1e300, "ms": 1e300}, {"p_u": 1, "ms": 1.5}, {"p_u": 2, "ms": 1.8}]}"#;
    assert_refused(
        &waterbed(&["limit", "fit-cloud", "-"], Some(job)),
        "points[0].p_u",
    );
    let job = r#"{"points": [{"p_u": 1, "ms": 1e300}, {"p_u": 2, "ms": 1.8}]}"#;
    assert_refused(
        &waterbed(&["limit", "fit-cloud", "-"], Some(job)),
        "points[0].ms",
    );
    // Stein curves per figure.
    let dir = std::env::temp_dir().join(format!("waterbed-cli-curves-{}", std::process::id()));
    let cloud = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/jobs/x29_cloud.json");
    let mut args = vec!["limit", "fit-cloud", cloud, "--plot", dir.to_str().unwrap()];
    let curves: Vec<String> = (1..=33).map(|i| format!("1:{i}")).collect();
    for c in &curves {
        args.push("--stein");
        args.push(c);
    }
    assert_refused(
        &waterbed(&args, None),
        "stein: 33 Stein curves requested; the limit is 32",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn design_caps_and_the_constraint_that_binds() {
    let job = serde_json::to_value(waterbed::job::demo_design_job().unwrap()).unwrap();
    let run = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut j = job.clone();
        edit(&mut j);
        waterbed(&["design", "-"], Some(&j.to_string()))
    };
    let out = run(&|j| j["design"]["optimizer"]["multistart"] = serde_json::json!(1_000_000));
    assert_refused(
        &out,
        "design.optimizer.multistart: is 1000000; must be at least 1 and at most 100",
    );
    let out = run(&|j| j["design"]["optimizer"]["max_iters"] = serde_json::json!(1_000_000_000u64));
    assert_refused(&out, "design.optimizer.max_iters");
    let out = run(&|j| j["design"]["controller"]["lead_ratio_max"] = serde_json::json!(1e300));
    assert_refused(&out, "design.controller.lead_ratio_max: is 1e300");
    let out = run(&|j| j["design"]["controller"]["lead_zero"] = serde_json::json!([1e-300, 1e300]));
    assert_refused(&out, "design.controller.lead_zero: is [1e-300, 1e300]");
    // An M_s no controller reaches is blamed on ms_max, not on the cap.
    let out = run(&|j| j["design"]["ms_max"] = serde_json::json!(1.0001));
    assert_refused(&out, "design.ms_max");
    let out = run(&|j| {
        j["design"]["ms_max"] = serde_json::json!(1.0001);
        j["design"]["objective"] = serde_json::json!("max_ki");
    });
    assert_refused(&out, "design.ms_max");
    // A hidden unstable mode: (s − 2) cancels 1/(s − 2).
    let out = run(&|j| {
        let blocks = j["plant"]["blocks"].as_array_mut().unwrap();
        blocks.push(serde_json::json!({"tf": {"num": [1.0, -2.0], "den": [1.0, 3.0]}}));
        blocks.push(serde_json::json!({"tf": {"num": [1.0], "den": [1.0, -2.0]}}));
    });
    let n = job["plant"]["blocks"].as_array().unwrap().len();
    assert_refused(
        &out,
        &format!("plant.blocks[{}]: its pole at 2 rad/s", n + 1),
    );
    // docs/cli.md's sweep spelling.
    let mut sweep = job.clone();
    sweep["sweep"] = serde_json::json!({"variable": "omega_1", "values": [1.5]});
    let r = json_of(&waterbed(&["sweep", "-"], Some(&sweep.to_string())));
    assert_eq!(r[0]["omega_1"], 1.5);
    sweep["sweep"]["variable"] = serde_json::json!("omega1");
    let r = json_of(&waterbed(&["sweep", "-"], Some(&sweep.to_string())));
    assert_eq!(r[0]["omega_1"], 1.5);
}

#[test]
fn undamped_plant_designs_under_the_cap() {
    // 1/(s² + 1): poles on the imaginary axis. The design's grid skips
    // the resonance (|P| = ∞, S = 0 there) and its Nyquist count passes
    // the poles on the indentation; the closed loop is checked here from
    // the reported gains by Routh–Hurwitz on
    // s(s/p + 1)(s² + 1) + (k_p s + k_i)(s/z + 1).
    let job = r#"{"plant": {"blocks": [{"tf": {"num": [1.0], "den": [1.0, 0.0, 1.0]}}]},
                  "limits": {"bandwidth_cap": 5.0},
                  "design": {"controller": {"structure": "pi_lead"}, "omega_1": 1.0}}"#;
    let r = json_of(&waterbed(&["design", "-"], Some(job)));
    let c = &r["controller"];
    let (kp, ki) = (c["kp"].as_f64().unwrap(), c["ki"].as_f64().unwrap());
    let (z, p) = (
        c["lead_zero"].as_f64().unwrap(),
        c["lead_pole"].as_f64().unwrap(),
    );
    // a4 s⁴ + a3 s³ + a2 s² + a1 s + a0.
    let a = [1.0 / p, 1.0, 1.0 / p + kp / z, 1.0 + kp + ki / z, ki];
    let b1 = (a[1] * a[2] - a[0] * a[3]) / a[1];
    let c1 = (b1 * a[3] - a[1] * a[4]) / b1;
    assert!(
        a.iter().all(|v| *v > 0.0) && b1 > 0.0 && c1 > 0.0,
        "{a:?} {b1} {c1}"
    );
    assert_eq!(r["analysis"]["closed_loop_stable"], true);
    assert!(r["constraints"]["max_gain_above_cap"].as_f64().unwrap() <= 1.0 + 1e-6);
    assert!(r["ms"].as_f64().unwrap() < 1.24, "{}", r["ms"]);
}

/// `waterbed plot` of a sweep's output: an Ω₁ sweep is a trade-off figure;
/// a sweep of the cap (no Ω₁ axis) is refused with exit 2, saying why.
#[test]
fn plot_takes_a_sweep_over_omega_1_only() {
    let dir = std::env::temp_dir().join(format!("waterbed-plot-sweep-{}", std::process::id()));
    let out_dir = dir.to_string_lossy().into_owned();
    let omega = r#"[{"omega_1": 1.0, "bandwidth_cap": 6.5, "ms": 1.45, "stein_ms": 1.71, "floor": 1.0},
                    {"omega_1": 2.0, "bandwidth_cap": 6.5, "ms": 1.46, "stein_ms": 1.80, "floor": 1.0}]"#;
    let out = waterbed(&["plot", "-", "--out", &out_dir], Some(omega));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let svg = std::fs::read_to_string(dir.join("tradeoff.svg")).expect("tradeoff.svg written");
    assert!(
        svg.starts_with("<svg") || svg.contains("<svg"),
        "{svg:.200}"
    );
    let cap = r#"[{"omega_1": 2.0, "bandwidth_cap": 5.0, "ms": 1.5},
                  {"omega_1": 2.0, "bandwidth_cap": 6.5, "ms": 1.45}]"#;
    let out = waterbed(&["plot", "-", "--out", &out_dir], Some(cap));
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("sweep of bandwidth_cap"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

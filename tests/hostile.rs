//! The hostile corpus of issue 11, one test per class 1–10, run through the
//! CLI's JSON path (the `waterbed` binary with a job on stdin) — class 8
//! through an in-process gRPC server. Each asserts the *right answer*
//! (closed forms, or identities independent of waterbed) or a clear refusal
//! (exit code 2 and a message naming the field); never a panic, a NaN, a
//! `null` where a number belongs (only `ms`/`ms_freq` may be null, for a
//! marginal loop and a supremum at infinity), or a hang: every run is killed
//! after [`HANG_GUARD`] and the test fails saying so.

use std::io::Write;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// A run that takes longer than this is a hang (the bound for a
/// whole analysis is 100 ms; this is generous for unoptimised test builds).
const HANG_GUARD: Duration = Duration::from_secs(30);

/// The outcome of one run of the binary.
struct Run {
    what: String,
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Run {
    /// The report of a successful run, or a failure that says what happened.
    fn report(&self) -> Value {
        assert_eq!(
            self.code,
            Some(0),
            "{}: expected a report, got exit {:?}: {}",
            self.what,
            self.code,
            self.stderr.trim()
        );
        let v: Value = serde_json::from_str(&self.stdout)
            .unwrap_or_else(|e| panic!("{}: stdout is not JSON ({e}): {}", self.what, self.stdout));
        assert_numbers_finite(&self.what, &v, "");
        v
    }

    /// A refusal: exit code 2 and an error line naming `field`.
    fn refusal(&self, field: &str) {
        assert_eq!(
            self.code,
            Some(2),
            "{}: expected exit 2 naming {field}, got exit {:?}; stderr: {}; stdout: {:.300}",
            self.what,
            self.code,
            self.stderr.trim(),
            self.stdout
        );
        assert!(
            self.stderr.contains(field),
            "{}: the error should name `{field}`: {}",
            self.what,
            self.stderr.trim()
        );
        assert!(
            !self.stderr.contains("panicked"),
            "{}: {}",
            self.what,
            self.stderr
        );
    }

    fn ok(&self) -> bool {
        self.code == Some(0)
    }
}

/// Runs `waterbed ARGS` with `stdin`, killing it after the hang guard.
fn waterbed(what: &str, args: &[&str], stdin: &str) -> Run {
    let mut child = Command::new(env!("CARGO_BIN_EXE_waterbed"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts");
    let mut input = child.stdin.take().expect("stdin is piped");
    let text = stdin.to_string();
    let writer = std::thread::spawn(move || {
        let _ = input.write_all(text.as_bytes());
    });
    // Read the pipes on threads so a large output cannot block the child.
    let mut out = child.stdout.take().expect("stdout is piped");
    let mut err = child.stderr.take().expect("stderr is piped");
    let out_t = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut out, &mut s);
        s
    });
    let err_t = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut err, &mut s);
        s
    });
    let t0 = Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(st)) => break st,
            Ok(None) if t0.elapsed() > HANG_GUARD => {
                let _ = child.kill();
                let _ = child.wait();
                return Run {
                    what: what.to_string(),
                    code: None,
                    stdout: String::new(),
                    stderr: format!("HANG — no answer after {HANG_GUARD:?} (killed)"),
                };
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(10)),
            Err(e) => panic!("{what}: wait failed: {e}"),
        }
    };
    let _ = writer.join();
    let stdout = out_t.join().unwrap_or_default();
    let stderr = err_t.join().unwrap_or_default();
    assert!(
        !stderr.contains("panicked"),
        "{what}: PANIC (exit {:?}): {}",
        status.code(),
        stderr.trim()
    );
    assert!(
        status.code().is_some(),
        "{what}: killed by a signal (abort or out of memory?): {}",
        stderr.trim()
    );
    Run {
        what: what.to_string(),
        code: status.code(),
        stdout,
        stderr,
    }
}

/// Runs one sub-case, turning its failure (a panic of the helpers above)
/// into a line of `bad`, so one test reports every failing sub-case.
fn sub_case(bad: &mut Vec<String>, f: impl FnOnce(&mut Vec<String>)) {
    let mut local = Vec::new();
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(&mut local)));
    bad.extend(local);
    if let Err(p) = r {
        let msg = p
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default();
        bad.push(msg);
    }
}

fn analyze(what: &str, job: &Value) -> Run {
    waterbed(what, &["analyze", "-"], &job.to_string())
}

/// Every number in a report is finite, there is never a `null` (an unset
/// optional field is left out), and `"Infinity"` (protobuf's JSON mapping
/// of +∞) appears only where the contract allows an unbounded value: M_s
/// and M_t of a marginal or improper loop (T = 1 − S), Stein's estimate and
/// its ratios, the floors of the limit section, a disk margin's gain
/// interval and α (∞ where S + (σ − 1)/2 ≡ 0, e.g. L = 1 at σ = 0).
fn assert_numbers_finite(what: &str, v: &Value, path: &str) {
    const UNBOUNDED: [&str; 5] = ["ms", "mt", "stein_ms", "ratio", "log_ratio"];
    match v {
        Value::Null => panic!("{what}: null at {path}"),
        Value::String(s) if ["Infinity", "-Infinity", "NaN"].contains(&s.as_str()) => {
            let last = path.rsplit('.').next().unwrap_or("");
            // A disk that reaches gain 0 or ∞ guarantees an unbounded
            // gain margin on that side.
            let disk_side = path.contains("disk_margins")
                && ["gain_margin_db[0]", "gain_margin_db[1]", "alpha"].contains(&last)
                // A requirement on a side where the loop has no crossing.
                || (path.contains("requirements") && last == "value")
                // A step response that never rises or settles by t_final.
                || (path.contains("time_response")
                    && ["rise_time", "settling_time"].contains(&last));
            assert!(
                s != "NaN"
                    && (disk_side
                        || (!path.ends_with(']')
                            && (UNBOUNDED.contains(&last) || path.contains("limit")))),
                "{what}: {s} at {path} where a number belongs"
            );
        }
        Value::Number(n) => {
            let x = n.as_f64().unwrap_or(f64::NAN);
            assert!(x.is_finite(), "{what}: non-finite number at {path}: {n}");
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                assert_numbers_finite(what, x, &format!("{path}[{i}]"));
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                assert_numbers_finite(what, x, &format!("{path}.{k}"));
            }
        }
        _ => {}
    }
}

/// M_s of a report: a number, or +∞ (`"Infinity"`).
fn ms_of(r: &Value) -> f64 {
    match &r["ms"] {
        Value::String(s) if s == "Infinity" => f64::INFINITY,
        v => v
            .as_f64()
            .unwrap_or_else(|| panic!("ms is neither a number nor \"Infinity\": {r}")),
    }
}

fn f(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number: {}", v[key]))
}

fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

fn loop_job(blocks: Value) -> Value {
    serde_json::json!({ "loop": { "blocks": blocks } })
}

/// Descending coefficients of K(s + 1)^m, binomials in binary64.
fn binomial_poly(m: usize) -> Vec<f64> {
    let mut c = vec![1.0f64];
    for _ in 0..m {
        let mut next = vec![0.0; c.len() + 1];
        for (i, x) in c.iter().enumerate() {
            next[i] += x;
            next[i + 1] += x;
        }
        c = next;
    }
    c
}

/// M_s of a loop given in closed form, by a dense log scan on [lo, hi] and a
/// golden-section polish in ln ω (to 1e-14): an independent reference.
fn ms_closed_form(l: impl Fn(f64) -> (f64, f64), lo: f64, hi: f64) -> f64 {
    let s = |w: f64| {
        let (re, im) = l(w);
        1.0 / ((1.0 + re).powi(2) + im * im).sqrt()
    };
    let n = 200_000;
    let (a, b) = (lo.ln(), hi.ln());
    let u = |i: usize| a + (b - a) * i as f64 / n as f64;
    let best = (0..=n)
        .max_by(|&i, &j| s(u(i).exp()).total_cmp(&s(u(j).exp())))
        .unwrap_or(0);
    let (mut x0, mut x1) = (u(best.saturating_sub(1)), u((best + 1).min(n)));
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..200 {
        if x1 - x0 < 1e-14 {
            break;
        }
        let c = x1 - g * (x1 - x0);
        let d = x0 + g * (x1 - x0);
        if s(c.exp()) > s(d.exp()) {
            x1 = d;
        } else {
            x0 = c;
        }
    }
    s(((x0 + x1) / 2.0).exp())
}

/// (1 + jω)^(−m) times k, in polar form: exact for any m.
fn lag_power(k: f64, m: f64, w: f64) -> (f64, f64) {
    let mag = k * (1.0 + w * w).powf(-m / 2.0);
    let ph = -m * w.atan();
    (mag * ph.cos(), mag * ph.sin())
}

fn gms(r: &Value) -> Vec<(f64, f64)> {
    r["gain_margins"]
        .as_array()
        .map(|a| a.iter().map(|m| (f(m, "freq"), f(m, "factor"))).collect())
        .unwrap_or_default()
}

fn pms(r: &Value) -> Vec<(f64, f64)> {
    r["phase_margins"]
        .as_array()
        .map(|a| a.iter().map(|m| (f(m, "freq"), f(m, "deg"))).collect())
        .unwrap_or_default()
}

/// Class 1: K/(s+1)^m as one `tf` has its first phase crossover at
/// ω = tan(π/m); with K = 1/(2 cos^m(π/m)) the gain margin there is exactly
/// 2, and the gain crossover (when K > 1) is at √(K^{2/m} − 1) with
/// PM = 180° − m·atan ω. And 1/(s+1)^200 as one tf: stable, GM
/// (1 + tan²(π/200))^100 = 1.0250 at tan(π/200) = 0.01571, M_s 41.03.
#[test]
fn class1_repeated_roots_in_one_tf() {
    let mut bad = Vec::new();
    for m in [3usize, 5, 8, 12, 20] {
        sub_case(&mut bad, |bad| {
            let wpc = (std::f64::consts::PI / m as f64).tan();
            let k = 0.5 / (std::f64::consts::PI / m as f64).cos().powi(m as i32);
            let num = vec![k];
            let job =
                loop_job(serde_json::json!([{ "tf": { "num": num, "den": binomial_poly(m) } }]));
            let r = analyze(&format!("K/(s+1)^{m} as one tf"), &job).report();
            if r["closed_loop_stable"] != Value::Bool(true) {
                bad.push(format!(
                    "m = {m}: called unstable (GM 2 upper: it is stable)"
                ));
            }
            match gms(&r).first() {
                Some(&(w, g)) if rel(w, wpc) < 1e-10 && rel(g, 2.0) < 1e-10 => {}
                other => bad.push(format!(
                    "m = {m}: first gain margin {other:?}, exactly (ω = {wpc}, factor 2)"
                )),
            }
            let p = pms(&r);
            if k > 1.0 {
                let wgc = (k.powf(2.0 / m as f64) - 1.0).sqrt();
                let pm = 180.0 - m as f64 * wgc.atan().to_degrees();
                match p.as_slice() {
                    [(w, d)] if rel(*w, wgc) < 1e-10 && (d - pm).abs() < 1e-8 => {}
                    other => bad.push(format!(
                        "m = {m}: phase margins {other:?}, exactly [({wgc}, {pm})]"
                    )),
                }
            } else if !p.is_empty() {
                bad.push(format!(
                    "m = {m}: |L| ≤ K = {k} < 1 has no gain crossover, got {p:?}"
                ));
            }
        });
    }
    // 1/(s+1)^200.
    let job = loop_job(serde_json::json!([{ "tf": { "num": [1.0], "den": binomial_poly(200) } }]));
    let r = analyze("1/(s+1)^200 as one tf", &job).report();
    let wpc = (std::f64::consts::PI / 200.0).tan();
    let gm = (1.0 + wpc * wpc).powi(100);
    let ms = ms_closed_form(|w| lag_power(1.0, 200.0, w), 1e-4, 1.0);
    if r["open_loop_unstable_poles"]
        .as_array()
        .is_none_or(|a| !a.is_empty())
    {
        bad.push(format!(
            "1/(s+1)^200: open-loop unstable poles {} (none: all 200 are at −1)",
            r["open_loop_unstable_poles"]
                .to_string()
                .chars()
                .take(120)
                .collect::<String>()
        ));
    }
    if r["closed_loop_stable"] != Value::Bool(true) {
        bad.push("1/(s+1)^200: called UNSTABLE; it is stable (GM 1.0250)".into());
    }
    match gms(&r).first() {
        Some(&(w, g)) if rel(w, wpc) < 1e-10 && rel(g, gm) < 1e-10 => {}
        other => bad.push(format!(
            "1/(s+1)^200: first gain margin {other:?}, exactly ({wpc}, {gm})"
        )),
    }
    if rel(f(&r, "ms"), ms) > 1e-8 {
        bad.push(format!("1/(s+1)^200: M_s {}, exactly {ms}", r["ms"]));
    }
    assert!(
        bad.is_empty(),
        "repeated roots in a tf:\n  {}",
        bad.join("\n  ")
    );
}

/// Class 2: a chain of n first-order lags with L(0) = 0.5 is stable for
/// every n (|L| ≤ 0.5: small gain), has no gain crossover and M_s ≤ 2; its
/// closed-loop poles satisfy 1 + L(s) = 0, Σ s_k = Σ(−p_i) (the s^{n−1}
/// coefficient is unchanged) and Π|s_k| = 1.5·Π p_i.
#[test]
fn class2_order_200_lag_chains() {
    let mut bad = Vec::new();
    for n in [100usize, 130, 195, 198, 200] {
        let poles: Vec<f64> = (0..n).map(|i| 1.0 + 0.05 * i as f64).collect();
        let k = 0.5f64.powf(1.0 / n as f64);
        let chain: Vec<Value> = poles
            .iter()
            .map(|p| serde_json::json!({ "tf": { "num": [k * p], "den": [1.0, *p] } }))
            .collect();
        let log_prod: f64 = poles.iter().map(|p| p.ln()).sum();
        let zpk = serde_json::json!([{ "zpk": {
            "zeros": [],
            "poles": poles.iter().map(|p| [-p, 0.0]).collect::<Vec<_>>(),
            "gain": 0.5 * log_prod.exp() } }]);
        for (form, blocks) in [("chain of tf", Value::Array(chain)), ("one zpk", zpk)] {
            sub_case(&mut bad, |bad| {
                let what = format!("{n} lags, L(0) = 0.5, {form}");
                let r = analyze(&what, &loop_job(blocks)).report();
                if r["closed_loop_stable"] != Value::Bool(true) {
                    bad.push(format!("{what}: called UNSTABLE (small gain: stable)"));
                }
                if !pms(&r).is_empty() {
                    bad.push(format!(
                        "{what}: gain crossovers reported where |L| ≤ 0.5: {:?}",
                        pms(&r)
                    ));
                }
                if let Some(g) = gms(&r).iter().find(|(_, g)| *g < 2.0 - 1e-9) {
                    bad.push(format!("{what}: gain margin {g:?} below 1/max|L| = 2"));
                }
                let ms = f(&r, "ms");
                if !(1.0..=2.0 + 1e-9).contains(&ms) {
                    bad.push(format!("{what}: M_s {ms} outside [1, 2]"));
                }
                let cl: Vec<(f64, f64)> = r["closed_loop_poles"]
                    .as_array()
                    .map(|a| {
                        a.iter()
                            .map(|p| {
                                (
                                    p["re"].as_f64().unwrap_or(f64::NAN),
                                    p["im"].as_f64().unwrap_or(f64::NAN),
                                )
                            })
                            .collect()
                    })
                    .unwrap_or_default();
                if cl.len() == n {
                    let sum_re: f64 = cl.iter().map(|p| p.0).sum();
                    let want: f64 = -poles.iter().sum::<f64>();
                    let log_abs: f64 = cl.iter().map(|p| p.0.hypot(p.1).ln()).sum();
                    if rel(sum_re, want) > 1e-6 || (log_abs - (1.5f64.ln() + log_prod)).abs() > 1e-6
                    {
                        bad.push(format!(
                        "{what}: closed-loop poles fail Σs = {want} (got {sum_re}) or ln Π|s| = {} (got {log_abs})",
                        1.5f64.ln() + log_prod
                    ));
                    }
                    // 1 + L(s) = 0 at each pole, L(s) = 0.5 Π p/(s + p), in logs.
                    let worst = cl
                        .iter()
                        .map(|&(re, im)| {
                            let (mut lr, mut ang) = (0.5f64.ln(), 0.0);
                            for p in &poles {
                                let (a, b) = (re + p, im);
                                lr += p.ln() - a.hypot(b).ln();
                                ang -= b.atan2(a);
                            }
                            let (lre, lim) = (lr.exp() * ang.cos(), lr.exp() * ang.sin());
                            ((1.0 + lre).powi(2) + lim * lim).sqrt()
                        })
                        .fold(0.0, f64::max);
                    // NaN counts as a failure too.
                    if worst.is_nan() || worst >= 1e-6 {
                        bad.push(format!(
                            "{what}: a reported closed-loop pole has |1 + L(s)| = {worst:.2e}"
                        ));
                    }
                } else if r["stability_method"] == "STABILITY_METHOD_CLOSED_LOOP_POLES" {
                    bad.push(format!(
                        "{what}: {} closed-loop poles for order {n}",
                        cl.len()
                    ));
                }
            });
        }
    }
    assert!(bad.is_empty(), "order-200 chains:\n  {}", bad.join("\n  "));
}

/// Class 3: models that sent pole finding into an infinite loop, each with
/// its right answer.
#[test]
fn class3_former_infinite_loops() {
    let mut bad = Vec::new();
    sub_case(&mut bad, |bad| {
        // 198 real poles −1 … −10.85, L(0) = 0.5: stable by small gain.
        let poles: Vec<f64> = (0..198).map(|i| 1.0 + 0.05 * i as f64).collect();
        let gain = 0.5 * poles.iter().map(|p| p.ln()).sum::<f64>().exp();
        let job = loop_job(serde_json::json!([{ "zpk": {
        "poles": poles.iter().map(|p| [-p, 0.0]).collect::<Vec<_>>(), "gain": gain } }]));
        let r = analyze("zpk of 198 real poles −1 … −10.85", &job).report();
        if r["closed_loop_stable"] != Value::Bool(true) || !pms(&r).is_empty() {
            bad.push(format!(
                "198 poles: stable {} with gain crossovers {:?} (stable, none)",
                r["closed_loop_stable"],
                pms(&r)
            ));
        }
    });
    sub_case(&mut bad, |bad| {
        // den [1e-300, 1, 1, 1]: 1/((1e-300 s + 1)(s² + s + 1)) in effect; closed loop
        // ≈ (s² + s + 2) and a pole near −1e300: stable; |L| = 1 at ω = 1 with ∠L = −90°.
        let job = loop_job(
            serde_json::json!([{ "tf": { "num": [1.0], "den": [1e-300, 1.0, 1.0, 1.0] } }]),
        );
        let run = analyze("den [1e-300, 1, 1, 1]", &job);
        if run.ok() {
            let r = run.report();
            if r["closed_loop_stable"] != Value::Bool(true) {
                bad.push("den [1e-300, 1, 1, 1]: called unstable (stable)".into());
            }
            match pms(&r).as_slice() {
                [(w, d)] if rel(*w, 1.0) < 1e-10 && (d - 90.0).abs() < 1e-8 => {}
                other => bad.push(format!(
                    "den [1e-300, 1, 1, 1]: phase margins {other:?}, exactly [(1, 90)]"
                )),
            }
        } else {
            run.refusal("loop.blocks[0].tf.den");
        }
    });
    sub_case(&mut bad, |bad| {
        // Design jobs with extreme lead boxes: a design or a refusal naming the field.
        for (field, controller) in [
            (
                "lead_ratio_max",
                serde_json::json!({"structure": "pi_lead", "lead_ratio_max": 1e300}),
            ),
            (
                "lead_zero",
                serde_json::json!({"structure": "pi_lead", "lead_zero": [1e-300, 1e300]}),
            ),
        ] {
            let job = design_job(controller, 6.5, 2.0);
            let run = waterbed(
                &format!("design with extreme {field}"),
                &["design", "-"],
                &job.to_string(),
            );
            if run.ok() {
                let r = run.report();
                if r["analysis"]["closed_loop_stable"] != Value::Bool(true) {
                    bad.push(format!(
                        "design with extreme {field}: reported loop is not stable"
                    ));
                }
            } else {
                run.refusal(field);
            }
        }
    });
    sub_case(&mut bad, |_| {
        // Found by fuzzing: coefficients of 1e281 / 1e180 beside O(1) ones
        // made the Bode integral's quadrature take 65 536 pieces of 2e6
        // evaluations each (a hang). Now one budget bounds the whole
        // integral: a report (the integral refused, said in `warnings`).
        for (what, tf) in [
            (
                "tf with 1e281 and 1e263 coefficients",
                serde_json::json!({"num": [-1e169, 7.835846303522486, 0.0, -0.730520546683194],
                    "den": [-1e281, -3.8441451519891467, -1e263, -9.792101733173956, -5e-324, -0.0, -0.0]}),
            ),
            (
                "tf with a 1e180 coefficient",
                serde_json::json!({"num": [-5.042692389785525, -0.0],
                    "den": [0.0, 4.297542061519976, 1e180, 1.455255159099691, 2.2250738585072014e-308, -1.0, -0.0]}),
            ),
        ] {
            analyze(what, &loop_job(serde_json::json!([{ "tf": tf }]))).report();
        }
    });
    sub_case(&mut bad, |bad| {
        // Found by fuzzing (proto Design): an ss block with 1e116 entries in
        // B and C. The core cannot decide its candidate loops' stability;
        // each undecided check cost a full sweep, for every candidate (a
        // hang). A design now gives up after a few and names the plant.
        let job = serde_json::json!({
            "plant": {"blocks": [
                {"short_period": {"z_alpha": 0.0, "m_alpha": 2.725401189428863,
                    "m_q": 5.982428964032363, "z_delta": 0.0, "m_delta": -6.009020016963008}},
                {"ss": {"a": [[-3.3894516702771913, 0.0], [-4.131062314042358, -4.058411835045796]],
                    "b": [[-4.131062314042358], [-1e116]], "c": [[-1e116, -3.1742559556827885]]}}]},
            "limits": {"bandwidth_cap": 60.02779417397359},
            "design": {"controller": {"structure": "pi_lead"}, "omega_1": 12.119240319278385,
                "optimizer": {"max_iters": 3}}});
        stable_design_or_refusal(bad, "design with 1e116 ss entries", &job, "plant");
        // Found by fuzzing: plant poles at −1e-125 and −2e201 rad/s spread
        // the design grid over 326 decades (8 000-row SOCPs, 31 s). A report
        // (its loop stable) or a refusal naming a field, promptly.
        let job = serde_json::json!({
            "plant": {"blocks": [{"tf": {"num": [-2.5330551711727463, 7.255778820787853],
                "den": [4.6515353056167354, 1e202, 1e77]}}]},
            "limits": {"bandwidth_cap": 97.92592498866426},
            "design": {"controller": {"structure": "pi_lead2",
                "lead_zero": [8.018812715671935, 60.00213113974296]},
                "omega_1": 18.069249390794344, "mt_max": 1e300,
                "optimizer": {"max_iters": 2, "multistart": 1}}});
        stable_design_or_refusal(bad, "design, plant poles 1e-125 and 2e201", &job, "plant");
        // Found by fuzzing (proto Design): M_q = −1e12. The limit report's
        // band integrals of a noisy ln|S| split to depth 40 (> 2 minutes);
        // each is now capped and the report says so.
        let job = serde_json::json!({
            "plant": {"blocks": [{"short_period": {"z_alpha": 0.0, "m_alpha": -1e6, "m_q": -1e12,
                "z_delta": 0.0, "m_delta": -9.547936058460566}}]},
            "limits": {"bandwidth_cap": 80.7170279568214},
            "design": {"controller": {"structure": "pi_lead"}, "omega_1": 8.498118512086354,
                "optimizer": {"max_iters": 1}}});
        stable_design_or_refusal(bad, "design, M_q = -1e12", &job, "plant");
        // Found by fuzzing: a plant gain of f64::MAX; |L| above the cap
        // overflowed and the report carried a null.
        let job = serde_json::json!({
            "plant": {"blocks": [{"tf": {"num": [f64::MAX, 0.0], "den": [-6.880533431022027, 0.0, -1.0]}}]},
            "limits": {"bandwidth_cap": 85.52026939304356},
            "design": {"controller": {"structure": "pi"}, "omega_1": 70.29843811001531,
                "mt_max": 68.22238080725802, "optimizer": {"max_iters": 1, "multistart": 1}}});
        stable_design_or_refusal(bad, "design, plant gain f64::MAX", &job, "plant");
    });
    sub_case(&mut bad, |bad| {
        // The diagonal 200-state ss with poles −1e-8 … −1e8 (L(0) = 0.5,
        // stable): its transfer-function coefficients reach ~1e400, beyond
        // f64 — outside the documented limits of representation (docs/cli.md,
        // "Limits of representation"). The right answer or a clear refusal
        // naming the block and saying to rescale — never a hang or a wrong
        // verdict.
        let job = loop_job(diagonal_ss_1e8(200));
        let run = analyze("diagonal 200-state ss, poles 1e-8 … 1e8", &job);
        if run.ok() {
            let r = run.report();
            if r["closed_loop_stable"] != Value::Bool(true) {
                bad.push("diagonal 200-state ss: called UNSTABLE (stable: |L| ≤ 0.5)".into());
            }
        } else {
            run.refusal("loop.blocks[0].ss");
            assert!(run.stderr.contains("rescale"), "{}", run.stderr);
        }
    });
    assert!(
        bad.is_empty(),
        "former infinite loops:\n  {}",
        bad.join("\n  ")
    );
}

/// A design job's report whose loop is stable, or a refusal naming `field`.
fn stable_design_or_refusal(bad: &mut Vec<String>, what: &str, job: &Value, field: &str) {
    let run = waterbed(what, &["design", "-"], &job.to_string());
    if run.ok() {
        if run.report()["analysis"]["closed_loop_stable"] != Value::Bool(true) {
            bad.push(format!("{what}: reported loop not stable"));
        }
    } else {
        run.refusal(field);
    }
}

/// A 200-state diagonal state space with poles −1e-8 … −1e8 and
/// L = Σ cᵢ/(s + aᵢ), cᵢ = 0.5·aᵢ/200: L(0) = 0.5 = max |L| (stable).
fn diagonal_ss_1e8(n: usize) -> Value {
    let a_diag: Vec<f64> = (0..n)
        .map(|i| 10f64.powf(-8.0 + 16.0 * i as f64 / (n - 1) as f64))
        .collect();
    let a: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| if i == j { -a_diag[i] } else { 0.0 })
                .collect()
        })
        .collect();
    let b: Vec<Vec<f64>> = (0..n).map(|_| vec![1.0]).collect();
    let c = vec![a_diag
        .iter()
        .map(|x| 0.5 * x / n as f64)
        .collect::<Vec<f64>>()];
    serde_json::json!([{ "ss": { "a": a, "b": b, "c": c } }])
}

/// The demo plant: Eq. 13 actuator and the X-29-class short period.
fn demo_plant() -> Value {
    serde_json::json!({ "blocks": [
        { "tf": { "num": [20.2], "den": [1.0, 20.2] } },
        { "short_period": { "z_alpha": -1.2, "m_alpha": 18.0, "m_q": -1.0, "z_delta": -0.15, "m_delta": 25.0 } }
    ]})
}

fn design_job(controller: Value, cap: f64, omega_1: f64) -> Value {
    serde_json::json!({
        "plant": demo_plant(),
        "limits": { "bandwidth_cap": cap },
        "design": { "controller": controller, "omega_1": omega_1,
                    "optimizer": { "max_iters": 20 } }
    })
}

/// Class 4: 0.5/(s+1)·e^{−sτ} is stable for every τ (|L| ≤ 0.5), with no
/// gain crossover and M_s ≤ 2; every phase crossover in the searched range
/// is reported or the truncation is in `warnings`. 1/s·e^{−sτ} with a tiny τ:
/// stable, PM 90° at 1 rad/s, no warnings.
#[test]
fn class4_delays_from_1e_200_to_1e300() {
    let mut bad = Vec::new();
    for tau in [1e-200, 1e-3, 1.0, 1e3, 1e7, 1e8, 1e9, 1e12, 1e300] {
        sub_case(&mut bad, |bad| {
            let job = loop_job(serde_json::json!([
            { "tf": { "num": [0.5], "den": [1.0, 1.0] } }, { "delay": tau }]));
            let what = format!("0.5/(s+1) e^(-s {tau:e})");
            let r = analyze(&what, &job).report();
            if r["closed_loop_stable"] != Value::Bool(true) {
                bad.push(format!("{what}: called UNSTABLE (|L| ≤ 0.5: stable)"));
            }
            if !pms(&r).is_empty() {
                bad.push(format!(
                    "{what}: gain crossovers where |L| ≤ 0.5: {:?}",
                    pms(&r)
                ));
            }
            let ms = f(&r, "ms");
            if !(1.0..=2.0 + 1e-9).contains(&ms) {
                bad.push(format!("{what}: M_s {ms} outside [1, 2]"));
            }
            // Phase crossovers: ωτ + atan ω = (2k − 1)π; count them on the searched grid.
            let (w0, w1) = (f(&r["grid"], "w_min"), f(&r["grid"], "w_max"));
            let turns = |w: f64| {
                ((w * tau + w.atan() + std::f64::consts::PI) / (2.0 * std::f64::consts::PI)).floor()
            };
            let exact = turns(w1) - turns(w0);
            let got = gms(&r).iter().filter(|(w, _)| *w > 0.0).count() as f64;
            let warned = r["warnings"].as_array().is_some_and(|w| !w.is_empty());
            if exact.is_finite() && got < exact && !warned {
                bad.push(format!(
                "{what}: {got} phase crossovers reported of {exact} on [{w0:e}, {w1:e}], without a warning"
            ));
            }
            for (w, g) in gms(&r) {
                let want = (1.0 + w * w).sqrt() / 0.5;
                if rel(g, want) > 1e-9 {
                    bad.push(format!(
                        "{what}: gain margin {g} at ω = {w}, exactly 1/|L| = {want}"
                    ));
                    break;
                }
            }
        });
    }
    let job = loop_job(serde_json::json!([
        { "tf": { "num": [1.0], "den": [1.0, 0.0] } }, { "delay": 1e-200 }]));
    let r = analyze("1/s e^(-s 1e-200)", &job).report();
    if r["closed_loop_stable"] != Value::Bool(true) {
        bad.push("1/s e^(-s 1e-200): called UNSTABLE (PM 90°)".into());
    }
    match pms(&r).as_slice() {
        [(w, d)] if rel(*w, 1.0) < 1e-12 && (d - 90.0).abs() < 1e-9 => {}
        other => bad.push(format!(
            "1/s e^(-s 1e-200): phase margins {other:?}, exactly [(1, 90)]"
        )),
    }
    // The same warnings as without the delay (1/s alone: M_s = 1 is
    // approached only as ω → ∞), none about the delay.
    let undelayed = analyze(
        "1/s",
        &loop_job(serde_json::json!([{ "tf": { "num": [1.0], "den": [1.0, 0.0] } }])),
    )
    .report();
    if r["warnings"] != undelayed["warnings"] {
        bad.push(format!(
            "1/s e^(-s 1e-200): false warnings {}",
            r["warnings"]
        ));
    }
    // 1/s·e^(−sτ) is unstable for τ > π/2: |L| > 1 on (0, 1) rad/s, where the
    // delay turns L by τ, so 1 + s·e^(sτ) has τ/π zeros in the right half
    // plane to O(1) (one conjugate pair per turn). At τ ≥ 1e100 not even
    // the delay's phase at one frequency is a number f64 resolves: the
    // count comes from the rotation τ·Δω of each step alone.
    for tau in [1e3, 1e100, 1e200, 1e300] {
        sub_case(&mut bad, |bad| {
            let what = format!("1/s e^(-s {tau:e})");
            let job = loop_job(serde_json::json!([
                { "tf": { "num": [1.0], "den": [1.0, 0.0] } }, { "delay": tau }]));
            let r = analyze(&what, &job).report();
            if r["closed_loop_stable"] != Value::Bool(false) {
                bad.push(format!("{what}: called stable (unstable for τ > π/2)"));
            }
            let count = r["warnings"]
                .as_array()
                .into_iter()
                .flatten()
                .find_map(|w| {
                    let (_, tail) = w.as_str()?.split_once("at least ")?;
                    tail.split_whitespace().next()?.parse::<f64>().ok()
                });
            if tau > 1e15 && !count.is_some_and(|n| rel(n, tau / std::f64::consts::PI) < 1e-9) {
                bad.push(format!(
                    "{what}: right-half-plane count {count:?}, exactly τ/π = {:e} to O(1)",
                    tau / std::f64::consts::PI
                ));
            }
        });
    }
    assert!(bad.is_empty(), "delays:\n  {}", bad.join("\n  "));
}

/// Class 5: extreme scaling, each a stable loop.
#[test]
fn class5_scaling() {
    let mut bad = Vec::new();
    sub_case(&mut bad, |bad| {
        // 1e300/(s² + 1e300 s + 1e300) ≈ 1/(s + 1) below 1e150 rad/s: stable, M_s → 1.
        let job =
            loop_job(serde_json::json!([{ "tf": { "num": [1e300], "den": [1.0, 1e300, 1e300] } }]));
        let r = analyze("1e300/(s² + 1e300 s + 1e300)", &job).report();
        check_stable_with_poles(bad, "1e300/(s²+1e300 s+1e300)", &r);
        let ms = f(&r, "ms");
        if !(1.0 - 1e-9..=1.0 + 1e-6).contains(&ms) {
            bad.push(format!(
                "1e300/(s²+1e300 s+1e300): M_s {ms}, exactly 1 (approached)"
            ));
        }
    });
    sub_case(&mut bad, |bad| {
        // den [1e-320, 1, 1]: a pole beyond binary64 (−1e320): stable, or refused by name.
        let job =
            loop_job(serde_json::json!([{ "tf": { "num": [1.0], "den": [1e-320, 1.0, 1.0] } }]));
        let run = analyze("den [1e-320, 1, 1]", &job);
        if run.ok() {
            let r = run.report();
            check_stable_with_poles(bad, "den [1e-320, 1, 1]", &r);
            let ms = f(&r, "ms");
            if !(1.0 - 1e-9..=1.0 + 1e-6).contains(&ms) {
                bad.push(format!(
                    "den [1e-320, 1, 1]: M_s {ms}, exactly 1 (|S| = |1+jω|/|2+jω| → 1)"
                ));
            }
        } else {
            run.refusal("loop.blocks[0].tf.den");
        }
    });
    sub_case(&mut bad, |bad| {
        // 4e-300/((s + 1e-150)² + 1e-300): 4/((s+1)² + 1) with time scaled by 1e150.
        let job = loop_job(serde_json::json!([{ "zpk": {
        "poles": [[-1e-150, 1e-150], [-1e-150, -1e-150]], "gain": 4e-300 } }]));
        let r = analyze("poles at −1e-150 ± 1e-150 j", &job).report();
        check_stable_with_poles(bad, "poles at 1e-150 scale", &r);
        let l1 = |w: f64| {
            // 4/((1 + jω)² + 1) = 4/(2 − ω² + 2jω)
            let (a, b) = (2.0 - w * w, 2.0 * w);
            let d = a * a + b * b;
            (4.0 * a / d, -4.0 * b / d)
        };
        let ms = ms_closed_form(l1, 1e-3, 1e3);
        if rel(f(&r, "ms"), ms) > 1e-9 {
            bad.push(format!(
                "poles at 1e-150 scale: M_s {}, exactly {ms} (scale-free)",
                r["ms"]
            ));
        }
        let wgc = 12f64.powf(0.25);
        let pm = 180.0 - (2.0 * wgc).atan2(2.0 - wgc * wgc).to_degrees();
        match pms(&r).as_slice() {
            [(w, d)] if rel(*w, wgc * 1e-150) < 1e-10 && (d - pm).abs() < 1e-8 => {}
            other => bad.push(format!(
                "poles at 1e-150 scale: phase margins {other:?}, exactly [({:e}, {pm})]",
                wgc * 1e-150
            )),
        }
    });
    sub_case(&mut bad, |bad| {
        // Short period with M_α = 1e300 (found by fuzzing: the Householder
        // norms of the Hessenberg reduction overflowed and L was NaN):
        // L = 25(s + 1.2)/(s² + 2.2 s + 1.2 − 1e300), poles ≈ ±1e150; the
        // closed loop s² + 27.2 s + 31.2 − 1e300 keeps a root near +1e150.
        let job = loop_job(serde_json::json!([{ "short_period": {
            "z_alpha": -1.2, "m_alpha": 1e300, "m_q": -1.0, "m_delta": 25.0, "output": "q" } }]));
        let r = analyze("short period, M_α = 1e300", &job).report();
        if r["closed_loop_stable"] != Value::Bool(false) {
            bad.push("short period, M_α = 1e300: called stable (a root near +1e150)".into());
        }
        match r["open_loop_unstable_poles"].as_array().map(Vec::as_slice) {
            Some([p]) if rel(p["re"].as_f64().unwrap_or(0.0), 1e150) < 1e-12 => {}
            other => bad.push(format!(
                "short period, M_α = 1e300: open-loop unstable poles {other:?}, exactly [1e150]"
            )),
        }
        // L(0) = 30/(1.2 − 1e300): the upper gain margin factor is 1e300/30.
        match gms(&r).as_slice() {
            [(w, k)] if *w == 0.0 && rel(*k, 1e300 / 30.0) < 1e-12 => {}
            other => bad.push(format!(
                "short period, M_α = 1e300: gain margins {other:?}, exactly [(0, {:e})]",
                1e300 / 30.0
            )),
        }
    });
    sub_case(&mut bad, |bad| {
        // K/(s+1)² for K = 1e10 … 1e300: closed-loop poles −1 ± j√K, stable
        // (a gain of 1e300 with no numerator section once overflowed the
        // factored form's final division: NaN, "UNSTABLE").
        for k in [1e10f64, 1e100, 1e200, 1e300] {
            let job =
                loop_job(serde_json::json!([{ "tf": { "num": [k], "den": [1.0, 2.0, 1.0] } }]));
            let r = analyze(&format!("{k:e}/(s+1)²"), &job).report();
            if r["closed_loop_stable"] != Value::Bool(true) {
                bad.push(format!("{k:e}/(s+1)²: called UNSTABLE (poles −1 ± j√K)"));
            }
            // The real parts: binary64 evaluation of D + K cannot place them
            // (±7e10 at K = 1e50); the coefficients can (Vieta: −1).
            for p in r["closed_loop_poles"].as_array().into_iter().flatten() {
                let (re, im) = (
                    p["re"].as_f64().unwrap_or(f64::NAN),
                    p["im"].as_f64().unwrap_or(0.0),
                );
                if (re + 1.0).abs() > 1e-9 || rel(im.abs(), k.sqrt()) > 1e-12 {
                    bad.push(format!(
                        "{k:e}/(s+1)²: closed-loop pole {p}, exactly −1 ± j√K"
                    ));
                }
            }
        }
    });
    sub_case(&mut bad, |_| {
        // Found by fuzzing: L ≡ −1 (a zpk of gain −1, or −(s+2)/(s+2) as a
        // tf): 1 + L ≡ 0, no closed loop exists. A refusal naming the loop.
        for blocks in [
            serde_json::json!([{ "zpk": { "zeros": [], "poles": [], "gain": -1.0 } }]),
            serde_json::json!([{ "tf": { "num": [-1.0, -2.0], "den": [1.0, 2.0] } }]),
        ] {
            analyze("L ≡ −1", &loop_job(blocks)).refusal("loop");
        }
    });
    sub_case(&mut bad, |bad| {
        // Found by fuzzing: the gain f64::MAX alone. min |1 + L| = 1.8e308 is
        // a number, not ∞ (1/M_s overflowed).
        let job = loop_job(
            serde_json::json!([{ "zpk": { "zeros": [], "poles": [], "gain": f64::MAX } }]),
        );
        let r = analyze("zpk gain f64::MAX", &job).report();
        if f(&r, "stability_margin") != f64::MAX {
            bad.push(format!(
                "zpk gain f64::MAX: stability margin {}, exactly f64::MAX",
                r["stability_margin"]
            ));
        }
    });
    sub_case(&mut bad, |bad| {
        // ss with entries ±1e300: 1e300/(s + 1e300) ≈ 1 up to 1e300 rad/s;
        // the closed-loop pole is −2e300 and |S| rises from 1/2 to 1.
        let job = loop_job(serde_json::json!([{ "ss": {
            "a": [[-1e300]], "b": [[1e300]], "c": [[1.0]] } }]));
        let r = analyze("ss a = −1e300, b = 1e300", &job).report();
        check_stable_with_poles(bad, "ss a = −1e300, b = 1e300", &r);
        if rel(f(&r, "ms"), 1.0) > 1e-12 {
            bad.push(format!(
                "ss a = −1e300, b = 1e300: M_s {}, exactly 1 (approached)",
                r["ms"]
            ));
        }
    });
    sub_case(&mut bad, |bad| {
        // 1e100/(s+1)²: poles −1 ± 1e50 j, stable, M_s = (2 + K)/(2√(1 + K)).
        // The peak is 1e-50 wide relative and the poles' real parts are
        // known only to ±6e19 (double-double Horner at |s| = 1e50): the
        // exact M_s, or a report that says the peak may be higher.
        let k: f64 = 1e100;
        let job = loop_job(serde_json::json!([{ "tf": { "num": [k], "den": [1.0, 2.0, 1.0] } }]));
        let r = analyze("1e100/(s+1)²", &job).report();
        if r["closed_loop_stable"] != Value::Bool(true) {
            bad.push("1e100/(s+1)²: called UNSTABLE (stable)".into());
        }
        let ms = (2.0 + k) / (2.0 * (1.0 + k).sqrt());
        let said = warned(&r, "peak higher than reported");
        if rel(f(&r, "ms"), ms) > 1e-9 && !said {
            bad.push(format!(
                "1e100/(s+1)²: M_s {} (exactly {ms}) without a warning that the peak is not resolved",
                r["ms"]
            ));
        }
    });
    assert!(bad.is_empty(), "scaling:\n  {}", bad.join("\n  "));
}

/// Found by fuzzing: L = 5e-324·s²/(0.1 − 5e-324·s²) has L(∞) = −1, so
/// 1 + L(∞) = 0 and |S(jω)| = 1 + 5e-323·ω² grows without bound. The
/// report said M_s = 0 and a null guaranteed margin; it must say M_s = ∞
/// (`"Infinity"`) with a warning, and guarantee 0 dB.
#[test]
fn improper_closed_loop_has_unbounded_sensitivity() {
    let job = loop_job(serde_json::json!([{ "tf": {
        "num": [5e-324, 0.0, 0.0], "den": [-5e-324, 0.0, 0.1] } }]));
    let r = analyze("5e-324 s²/(0.1 − 5e-324 s²)", &job).report();
    assert_eq!(r["closed_loop_stable"], Value::Bool(false), "{r}");
    assert!(
        ms_of(&r) == f64::INFINITY && r.get("ms_freq").is_none(),
        "{r}"
    );
    assert_eq!(r["guaranteed"]["gain_margin_lower_db"], 0.0, "{r}");
    assert_eq!(r["stability_margin"], 0.0, "{r}");
    assert!(
        warned(&r, "1 + L(∞) = 0, so |S(jω)| grows without bound"),
        "{r}"
    );
}

/// Found by fuzzing: an improper closed loop whose den + num has lost two
/// of its three degrees (gain −1, as many zeros as poles, the zeros within
/// 1e-300 of the poles at 0 and ±j·0): den + num = 5e-324 s² + 1.1518 s,
/// whose finite root is 0 and whose other root (−2.3e323) is beyond f64.
/// Every listed pole is a finite number, the others are counted as at
/// infinity, and the loop is not stable.
#[test]
fn improper_closed_loop_lists_only_finite_poles() {
    let job = serde_json::json!({
        "grid": { "points": 866, "w_max": 1.7976931348623157e308, "w_min": 41.926577275196045 },
        "loop": { "blocks": [{ "zpk": {
            "gain": -1.0,
            "poles": [[0.0, 1.0732479987330714], [0.0, -1.0732479987330714], [0.0, 0.0]],
            "zeros": [[5e-324, 0.0], [0.0, 1e-300], [0.0, -1e-300]] } }] }
    });
    let r = analyze("improper zpk with subnormal zeros", &job).report();
    assert_eq!(r["closed_loop_stable"], Value::Bool(false), "{r}");
    let poles = r["closed_loop_poles"].as_array().expect("poles");
    assert_eq!(poles.len(), 1, "{r}");
    assert_eq!(poles[0]["re"].as_f64(), Some(0.0), "{r}");
    assert_eq!(poles[0]["im"].as_f64(), Some(0.0), "{r}");
    assert!(warned(&r, "2 closed-loop pole(s) at infinity"), "{r}");
    assert!(ms_of(&r) == f64::INFINITY, "{r}");
}

/// Found by fuzzing: L = −1e292/(s − 1.8e308) as a 1-state `ss`. The
/// closed-loop pole 1.8e308 + 1e292 lies beyond f64 (it rounds to ∞): no
/// pole is listed rather than a null, and the loop — open-loop unstable
/// with |L| ≤ 6e-17 — is UNSTABLE, decided by the argument principle.
#[test]
fn closed_loop_pole_beyond_f64_is_not_listed() {
    let job = loop_job(serde_json::json!([{ "ss": {
        "a": [[1.7976931348623157e308]], "b": [[-1.0000000000000002e138]],
        "c": [[1.0000000000000003e154]] } }]));
    let r = analyze("ss pole at f64::MAX", &job).report();
    assert_eq!(r["closed_loop_stable"], Value::Bool(false), "{r}");
    assert_eq!(r["closed_loop_poles"], serde_json::json!([]), "{r}");
    assert!(
        warned(&r, "a closed-loop pole lies beyond the f64 range"),
        "{r}"
    );
    assert!(
        r["ms"].as_f64().is_some_and(|m| (m - 1.0).abs() < 1e-12),
        "{r}"
    );
}

/// Found by fuzzing: two delays, each within f64, whose sum is not
/// (1e300 + 1.8e308 s): refused naming the blocks, never a null delay.
#[test]
fn delays_summing_beyond_f64_are_refused() {
    let job = loop_job(serde_json::json!([
        { "tf": { "num": [6.30809214731666], "den": [1e300, 0.0] } },
        { "delay": 1e300 },
        { "delay": 1.7976931348623157e308 }
    ]));
    analyze("delays summing to ∞", &job).refusal("loop.blocks");
}

/// Found by fuzzing (a hang under load: ~11 s of search per case): an
/// unstable pole at 1 rad/s behind a delay of 1e28 s has the rigorous floor
/// M_t ≥ e^{pτ}, beyond f64. The design is refused at once naming the
/// plant, before any search.
#[test]
fn design_with_an_unbounded_floor_is_refused_at_once() {
    let job = serde_json::json!({
        "plant": {"blocks": [{"tf": {"num": [2.373868720154993], "den": [1.0, -1.0]}},
                             {"delay": 1e28}]},
        "limits": {"bandwidth_cap": 91.05700701041309},
        "design": {"controller": {"structure": "pi_lead2", "lead_ratio_max": 80.47508324602995},
                   "omega_1": 81.56354991831464, "mt_max": 47.142649732538096,
                   "optimizer": {"max_iters": 1, "multistart": 1}}
    });
    let run = waterbed("design, p·τ = 1e28", &["design", "-"], &job.to_string());
    run.refusal("plant");
    assert!(run.stderr.contains("M_t ≥ inf"), "{}", run.stderr);
}

/// |L| = k/(1 + ω/100)² with k = 1 − 1.5e-7 stays within 1.5e-7 of 1 over
/// (0, ~1) rad/s: stable for every delay (|L| < 1), with M_s → 1/(1 − k)
/// once the delay turns L through −1 near ω = 0. With a delay the sweep
/// cannot follow, |L| < 1 must be proven step by step.
#[test]
fn delay_beyond_resolution_with_gain_within_1e7_of_one_is_stable() {
    let k = 0.999_999_85;
    let sup = 1.0 / (1.0 - k);
    let mut bad = Vec::new();
    for tau in [1e6, 1e12, 1e150, 1e300] {
        sub_case(&mut bad, |bad| {
            let what = format!("k/(1 + s/100)² e^(-s {tau:e})");
            let job = loop_job(serde_json::json!([
                { "tf": { "num": [k], "den": [1e-4, 2e-2, 1.0] } }, { "delay": tau }]));
            let r = analyze(&what, &job).report();
            if r["closed_loop_stable"] != Value::Bool(true) {
                bad.push(format!("{what}: not called stable (|L| < 1 everywhere)"));
            }
            // sup |S| = 1/(1 − k), approached where the delay puts L on −1;
            // the peak search samples the spin, so it may fall short.
            let ms = f(&r, "ms");
            if !(ms <= sup * (1.0 + 1e-9) && ms >= sup * (1.0 - 1e-4)) {
                bad.push(format!("{what}: M_s {ms}, sup 1/(1 − k) = {sup}"));
            }
        });
    }
    assert!(
        bad.is_empty(),
        "near-unit gain behind huge delays:\n  {}",
        bad.join("\n  ")
    );
}

/// Found by fuzzing (a slow refusal: 38 s): a stable first-order plant
/// behind a delay of 1e150 s with `pi_lead2` under a bandwidth cap. Every
/// start candidate passes the grid's winding count, which cannot see the
/// delay, and its exact check used to spend up to 10⁵ evaluations where
/// |L| runs within 1e-7 of 1 (the crossover on the cap, flat lead
/// stretches), ~1 400 checks in all. No stabilising controller exists
/// (|L| > 1 near ω = 0, where the delay turns L through −1 ~1e150
/// times): a refusal naming the cap.
#[test]
fn design_behind_a_delay_of_1e150_is_refused_naming_the_cap() {
    let job = serde_json::json!({
        "plant": {"blocks": [
            {"ss": {"a": [[-6.58833414292925]], "b": [[8.080478974667017]],
                    "c": [[-4.061588929333219]], "d": []}},
            {"delay": 1e150}]},
        "limits": {"bandwidth_cap": 71.90909355407175},
        "design": {"controller": {"structure": "pi_lead2", "lead_ratio_max": 52.62601515137887},
                   "omega_1": 56.531720693681905, "optimizer": {"max_iters": 3}}
    });
    let run = waterbed(
        "design behind τ = 1e150",
        &["design", "-"],
        &job.to_string(),
    );
    run.refusal("limits.bandwidth_cap");
}

/// Stable, with every reported closed-loop pole a finite number with Re < 0.
fn check_stable_with_poles(bad: &mut Vec<String>, what: &str, r: &Value) {
    if r["closed_loop_stable"] != Value::Bool(true) {
        bad.push(format!("{what}: called UNSTABLE (stable)"));
    }
    for p in r["closed_loop_poles"].as_array().into_iter().flatten() {
        let re = p["re"].as_f64();
        if !re.is_some_and(|x| x < 0.0) {
            bad.push(format!(
                "{what}: closed-loop pole {p} (finite with Re < 0 expected)"
            ));
            break;
        }
    }
}

/// Class 6: the lightly damped loop of ControlSystems.jl issue 941 (ζ ≈ 9.4e-4
/// at 16 rad/s, with a 1 s delay): every crossover of the exact computation
/// (tests/golden/peers.json, case csj_issue941) is reported by the automatic
/// grid; without the delay the gain crossovers are the same (|L| does not
/// depend on the delay).
#[test]
fn class6_lightly_damped_resonance() {
    let golden: Value =
        serde_json::from_str(include_str!("golden/peers.json")).expect("peers.json");
    let case = golden["cases"]
        .as_array()
        .and_then(|a| a.iter().find(|c| c["name"] == "csj_issue941"))
        .expect("csj_issue941 in peers.json")
        .clone();
    let mut bad = Vec::new();
    let r = analyze(
        "issue 941 loop with delay",
        &serde_json::json!({ "loop": case["loop"] }),
    )
    .report();
    let ours = gms(&r);
    // Above the automatic grid's top the crossovers are not enumerated; a
    // warning must say so (checked below).
    let top = r["grid"]["w_max"].as_f64().unwrap_or(f64::INFINITY);
    let mut above_top = 0;
    for g in case["gain_margins"].as_array().into_iter().flatten() {
        let (w, x) = (f(g, "freq"), f(g, "factor"));
        // A decade inside the automatic grid's top (|L| < 1e-5, docs/cli.md).
        if x > 1e4 {
            continue;
        }
        if w > top {
            above_top += 1;
            continue;
        }
        if !ours
            .iter()
            .any(|(ow, ox)| rel(*ow, w) < 1e-9 && rel(*ox, x) < 1e-9)
        {
            bad.push(format!(
                "with delay: phase crossover ω = {w} (GM {x}) missed; ours {ours:?}"
            ));
        }
    }
    let warned = r["warnings"].as_array().is_some_and(|ws| {
        ws.iter()
            .any(|w| w.as_str().is_some_and(|t| t.contains("not enumerated")))
    });
    if above_top > 0 && !warned {
        bad.push(format!(
            "with delay: {above_top} crossovers above the grid's top {top} rad/s and no warning"
        ));
    }
    let want_gc: Vec<f64> = case["phase_margins"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|p| f(p, "freq"))
        .collect();
    let got_gc: Vec<f64> = pms(&r).iter().map(|p| p.0).collect();
    if want_gc.len() != got_gc.len() || want_gc.iter().zip(&got_gc).any(|(a, b)| rel(*a, *b) > 1e-9)
    {
        bad.push(format!(
            "with delay: gain crossovers {got_gc:?}, exactly {want_gc:?}"
        ));
    }
    let mut blocks = case["loop"]["blocks"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    blocks.retain(|b| b.get("delay").is_none());
    let r = analyze(
        "issue 941 loop without delay",
        &loop_job(Value::Array(blocks)),
    )
    .report();
    let got_gc: Vec<f64> = pms(&r).iter().map(|p| p.0).collect();
    if want_gc.len() != got_gc.len() || want_gc.iter().zip(&got_gc).any(|(a, b)| rel(*a, *b) > 1e-9)
    {
        bad.push(format!(
            "without delay: gain crossovers {got_gc:?}, exactly {want_gc:?}"
        ));
    }
    let more = bad.len().saturating_sub(10);
    bad.truncate(10);
    if more > 0 {
        bad.push(format!("... and {more} more"));
    }
    assert!(
        bad.is_empty(),
        "lightly damped resonance:\n  {}",
        bad.join("\n  ")
    );
}

/// Class 7: closed-loop poles on the imaginary axis: not stable, M_s = ∞
/// (`"Infinity"`) with a warning saying why.
#[test]
fn class7_marginal_loops() {
    let mut bad = Vec::new();
    for (what, blocks) in [
        // closed loop s² + 1
        (
            "1/s²",
            serde_json::json!([{ "tf": { "num": [1.0], "den": [1.0, 0.0, 0.0] } }]),
        ),
        // closed loop (s + 3)(s² + 2): GM exactly 1 at √2
        (
            "6/(s(s+1)(s+2))",
            serde_json::json!([{ "tf": { "num": [6.0], "den": [1.0, 3.0, 2.0, 0.0] } }]),
        ),
        // closed loop s³ + s² + 2s + 2 = (s + 1)(s² + 2)
        (
            "2/(s(s²+s+2))",
            serde_json::json!([{ "tf": { "num": [2.0], "den": [1.0, 1.0, 2.0, 0.0] } }]),
        ),
    ] {
        let r = analyze(what, &loop_job(blocks)).report();
        if r["closed_loop_stable"] != Value::Bool(false) {
            bad.push(format!(
                "{what}: called stable; a closed-loop pole is on the axis"
            ));
        }
        if ms_of(&r) != f64::INFINITY {
            bad.push(format!("{what}: M_s {} (must be \"Infinity\")", r["ms"]));
        }
        let says = r["warnings"].as_array().into_iter().flatten().any(|w| {
            let w = w.as_str().unwrap_or("").to_lowercase();
            w.contains("axis") || w.contains("marginal") || w.contains("infinite")
        });
        if !says {
            bad.push(format!(
                "{what}: no warning explaining the infinite M_s: {}",
                r["warnings"]
            ));
        }
    }
    assert!(bad.is_empty(), "marginal loops:\n  {}", bad.join("\n  "));
}

/// Class 9: an envelope with one bad case (plant + controller over order
/// 200) returns a result for every case, the bad one with `error` set.
#[test]
fn class9_envelope_with_one_bad_case() {
    let good_controller =
        serde_json::json!({ "blocks": [{ "tf": { "num": [0.18, 1.9], "den": [1.0, 0.0] } }] });
    let big = serde_json::json!({ "blocks": [{ "zpk": {
        "poles": (0..150).map(|i| [-1.0 - 0.01 * i as f64, 0.0]).collect::<Vec<_>>(), "gain": 1.0 } }] });
    let bad_controller = serde_json::json!({ "blocks": [{ "zpk": {
        "poles": (0..100).map(|i| [-50.0 - 0.01 * i as f64, 0.0]).collect::<Vec<_>>(), "gain": 1.0 } }] });
    let mut cases: Vec<Value> = (0..4)
        .map(|i| serde_json::json!({ "name": format!("good {i}"), "plant": demo_plant(), "controller": good_controller }))
        .collect();
    cases.insert(
        2,
        serde_json::json!({ "name": "order 250", "plant": big, "controller": bad_controller }),
    );
    let job = serde_json::json!({ "cases": cases, "workers": 2 });
    let run = waterbed(
        "envelope with one case over order 200",
        &["envelope", "-"],
        &job.to_string(),
    );
    let r = run.report();
    let results = r["cases"]
        .as_array()
        .or_else(|| r["results"].as_array())
        .cloned()
        .unwrap_or_default();
    assert_eq!(
        results.len(),
        5,
        "one result per case expected: {:.400}",
        run.stdout
    );
    let errors: Vec<&Value> = results
        .iter()
        .filter(|c| c["error"].as_str().is_some_and(|e| !e.is_empty()))
        .collect();
    assert_eq!(
        errors.len(),
        1,
        "exactly the bad case has an error: {:.600}",
        run.stdout
    );
    assert!(
        errors[0]["name"] == "order 250" || errors[0]["index"] == 2,
        "the error belongs to the order-250 case: {}",
        errors[0]
    );
}

/// Cases that do not even read — a block of unknown type, a block with no
/// type, a gain given as text, a schedule value as text, a case that is not
/// an object — cost those cases only: each is a result with the error
/// naming its field, and the other cases' results are exactly those of the
/// job without the bad cases.
#[test]
fn envelope_cases_that_do_not_read_cost_only_themselves() {
    let controller =
        serde_json::json!({ "blocks": [{ "tf": { "num": [0.18, 1.9], "den": [1.0, 0.0] } }] });
    let good = |i: usize| serde_json::json!({ "name": format!("good {i}"), "plant": demo_plant(), "controller": controller });
    let bad = [
        (
            serde_json::json!({ "name": "tff", "plant": { "blocks": [{ "tff": { "num": [1.0], "den": [1.0, 1.0] } }] }, "controller": controller }),
            "cases[1].plant.blocks[0]",
        ),
        (
            serde_json::json!({ "name": "typeless", "plant": { "blocks": [{ "delay": 0.01 }, {}] }, "controller": controller }),
            "cases[3].plant.blocks[1]",
        ),
        (
            serde_json::json!({ "name": "text gain", "plant": demo_plant(), "controller": { "blocks": [{ "zpk": { "gain": "high" } }] } }),
            "cases[5].controller.blocks[0]",
        ),
        (
            serde_json::json!({ "name": "unknown field", "plant": demo_plant(), "controller": controller, "mach": 0.9 }),
            "cases[7]",
        ),
        (serde_json::json!(17), "cases[9]"),
    ];
    let mut cases = Vec::new();
    for (i, (b, _)) in bad.iter().enumerate() {
        cases.push(good(i));
        cases.push(b.clone());
    }
    let job = serde_json::json!({ "cases": cases, "workers": 2 });
    let run = waterbed(
        "envelope with unreadable cases",
        &["envelope", "-"],
        &job.to_string(),
    );
    let r = run.report();
    let results = r["cases"].as_array().cloned().unwrap_or_default();
    assert_eq!(
        results.len(),
        10,
        "one result per case: {:.400}",
        run.stdout
    );
    let clean: Vec<Value> = (0..bad.len()).map(good).collect();
    let alone = waterbed(
        "envelope of the good cases",
        &["envelope", "-"],
        &serde_json::json!({ "cases": clean, "workers": 2 }).to_string(),
    )
    .report();
    for (k, (_, field)) in bad.iter().enumerate() {
        let (g, b) = (&results[2 * k], &results[2 * k + 1]);
        let error = b["error"].as_str().unwrap_or("");
        assert!(
            error.starts_with(&format!("{field}:")),
            "case {}: error {error:?} should name {field}",
            2 * k + 1
        );
        // Equal but for the index and the time taken.
        let strip = |c: &Value| {
            let mut c = c.clone();
            if let Some(o) = c.as_object_mut() {
                o.remove("index");
                o.remove("elapsed_ms");
            }
            c
        };
        assert_eq!(g["index"], 2 * k, "results in case order");
        assert_eq!(
            strip(g),
            strip(&alone["cases"][k]),
            "good case {} differs from its result without the bad cases",
            2 * k
        );
    }
}

/// Class 10: contract and limits.
#[test]
fn class10_contract_and_limits() {
    let mut bad = Vec::new();
    // docs/cli.md's sweep spelling.
    let mut job = design_job(serde_json::json!({"structure": "pi"}), 6.5, 2.0);
    job["sweep"] = serde_json::json!({ "variable": "omega_1", "values": [2.0] });
    let run = waterbed(
        "sweep with variable omega_1",
        &["sweep", "-"],
        &job.to_string(),
    );
    if !run.ok() {
        bad.push(format!(
            "docs/cli.md's \"variable\": \"omega_1\" rejected: {}",
            run.stderr.trim()
        ));
    }
    // fit-cloud: more than 10⁵ points is refused like the service does.
    let points: Vec<Value> = (0..100_001)
        .map(|i| serde_json::json!({ "p_u": 0.5 + (i % 100) as f64 * 0.05, "ms": 1.5 + (i % 7) as f64 * 0.01 }))
        .collect();
    let dir = std::env::temp_dir().join(format!("waterbed-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("cloud.json");
    std::fs::write(&path, serde_json::json!({ "points": points }).to_string())
        .expect("write cloud");
    let p = path.to_string_lossy().to_string();
    let run = waterbed(
        "fit-cloud with 100 001 points",
        &["limit", "fit-cloud", &p],
        "",
    );
    if run.code != Some(2) || !run.stderr.contains("points") {
        bad.push(format!(
            "fit-cloud with 100 001 points: exit {:?} {}",
            run.code,
            run.stderr.trim()
        ));
    }
    // fit-cloud with p_u = M_s = 1e300: refused naming points[0].
    std::fs::write(
        &path,
        serde_json::json!({ "points": [{"p_u": 1e300, "ms": 1e300}, {"p_u": 1.0, "ms": 1.5}, {"p_u": 2.0, "ms": 2.0}] })
            .to_string(),
    )
    .expect("write cloud");
    let run = waterbed("fit-cloud with 1e300", &["limit", "fit-cloud", &p], "");
    if run.code != Some(2) || !run.stderr.contains("points[0]") {
        bad.push(format!(
            "fit-cloud with p_u = M_s = 1e300: exit {:?} {}",
            run.code,
            run.stderr.trim()
        ));
    }
    // multistart 1e6: refused by name (a cap), not hours of work.
    let mut job = design_job(serde_json::json!({"structure": "pi"}), 6.5, 2.0);
    job["design"]["optimizer"]["multistart"] = serde_json::json!(1_000_000);
    let run = waterbed("multistart 1e6", &["design", "-"], &job.to_string());
    if run.code != Some(2) || !run.stderr.contains("multistart") {
        bad.push(format!(
            "multistart 1e6: exit {:?} {}",
            run.code,
            run.stderr.trim()
        ));
    }
    // workers 100000: capped (refused by name, or run on a bounded pool).
    let job = serde_json::json!({ "cases": [{ "name": "a", "plant": demo_plant(),
        "controller": { "blocks": [{ "tf": { "num": [0.18, 1.9], "den": [1.0, 0.0] } }] } }], "workers": 100000 });
    let run = waterbed("workers 100000", &["envelope", "-"], &job.to_string());
    if !(run.ok() || (run.code == Some(2) && run.stderr.contains("workers"))) {
        bad.push(format!(
            "workers 100000: exit {:?} {}",
            run.code,
            run.stderr.trim()
        ));
    }
    // plot of a cloud with more than 256 --stein curves: refused, not an endless loop.
    let analyze_path = dir.join("job.json");
    std::fs::write(
        &analyze_path,
        serde_json::json!({ "points": [{"p_u": 1.0, "ms": 1.5}, {"p_u": 2.0, "ms": 2.0}, {"p_u": 3.0, "ms": 2.4}] }).to_string(),
    )
    .expect("write job");
    let mut args: Vec<String> = vec![
        "plot".into(),
        analyze_path.to_string_lossy().to_string(),
        "--out".into(),
        dir.join("figs").to_string_lossy().to_string(),
    ];
    for i in 0..257 {
        args.push("--stein".into());
        args.push(format!("{}:{}", 1.0 + i as f64 * 0.01, 20.0));
    }
    let argv: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
    let run = waterbed("plot with 257 --stein curves", &argv, "");
    if run.code != Some(2) || !run.stderr.contains("stein") {
        bad.push(format!(
            "257 --stein curves: exit {:?} {}",
            run.code,
            run.stderr.trim()
        ));
    }
    // 1/(s² + 1) with a pi_lead in the default box: a stable design exists
    // (M_s 1.24 with |L| = 0.019 above a 5 rad/s cap), so no bandwidth_cap error.
    let job = serde_json::json!({
        "plant": { "blocks": [{ "tf": { "num": [1.0], "den": [1.0, 0.0, 1.0] } }] },
        "limits": { "bandwidth_cap": 5.0 },
        "design": { "controller": { "structure": "pi_lead" }, "omega_1": 0.5, "optimizer": { "max_iters": 40 } } });
    let run = waterbed("pi_lead on 1/(s²+1)", &["design", "-"], &job.to_string());
    if run.ok() {
        let r = run.report();
        if f(&r, "ms") > 1.24 * 1.05 {
            bad.push(format!(
                "pi_lead on 1/(s²+1): M_s {} (1.24 is attainable)",
                r["ms"]
            ));
        }
    } else {
        bad.push(format!(
            "pi_lead on 1/(s²+1): {} (a stable design with M_s 1.24 exists)",
            run.stderr.trim()
        ));
    }
    // A plant with a hidden unstable cancellation: the error names the cancellation.
    let job = serde_json::json!({
        "plant": { "blocks": [{ "tf": { "num": [1.0, -1.0], "den": [1.0, 2.0] } },
                              { "tf": { "num": [1.0], "den": [1.0, -1.0] } }] },
        "limits": { "bandwidth_cap": 5.0 },
        "design": { "controller": { "structure": "pi" }, "omega_1": 0.5, "optimizer": { "max_iters": 20 } } });
    let run = waterbed(
        "hidden unstable cancellation",
        &["design", "-"],
        &job.to_string(),
    );
    let text = run.stderr.to_lowercase();
    if run.code != Some(2) || !text.contains("cancel") || text.contains("bandwidth_cap") {
        bad.push(format!(
            "hidden unstable cancellation: exit {:?} {}",
            run.code,
            run.stderr.trim()
        ));
    }
    // An impossible ms_max: the error names ms_max.
    let job = serde_json::json!({
        "plant": demo_plant(), "limits": { "bandwidth_cap": 6.5 },
        "design": { "controller": { "structure": "pi" }, "objective": "max_ki", "ms_max": 1.0001,
                    "omega_1": 2.0, "optimizer": { "max_iters": 20 } } });
    let run = waterbed("ms_max 1.0001", &["design", "-"], &job.to_string());
    if run.code != Some(2) || !run.stderr.contains("ms_max") {
        bad.push(format!(
            "ms_max 1.0001: exit {:?} {}",
            run.code,
            run.stderr.trim()
        ));
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        bad.is_empty(),
        "contract and limits:\n  {}",
        bad.join("\n  ")
    );
}

/// Class 8: the service cannot be wedged by one client. Two Analyze calls
/// with the 198-pole plant and a 2 s deadline; then a normal Analyze is
/// answered (within the hang guard) with the library's result. The runtime
/// is shut down with a timeout, so a worker spinning forever cannot hang
/// the test binary.
#[test]
fn class8_service_survives_hostile_requests() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime");
    let outcome = rt.block_on(service_scenario());
    rt.shutdown_timeout(Duration::from_secs(1));
    if let Err(why) = outcome {
        panic!("{why}");
    }
}

async fn service_scenario() -> Result<(), String> {
    use tonic::transport::Channel;
    use waterbed::service::pb::waterbed_service_client::WaterbedServiceClient;
    use waterbed::service::{convert, pb, serve_with_shutdown};

    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .map_err(|e| format!("bind: {e}"))?;
    let addr = listener.local_addr().map_err(|e| format!("addr: {e}"))?;
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        let _ = serve_with_shutdown(listener, async {
            let _ = rx.await;
        })
        .await;
    });
    let ch = Channel::from_shared(format!("http://{addr}"))
        .map_err(|e| format!("uri: {e}"))?
        .connect()
        .await
        .map_err(|e| format!("connect: {e}"))?;
    let client = WaterbedServiceClient::new(ch);

    let poles: Vec<[f64; 2]> = (0..198).map(|i| [-1.0 - 0.05 * i as f64, 0.0]).collect();
    let hostile: waterbed::lti::LoopSpec = serde_json::from_value(
        serde_json::json!({ "blocks": [{ "zpk": { "poles": poles, "gain": 1.0 } }] }),
    )
    .map_err(|e| format!("loop spec: {e}"))?;
    let mut calls = Vec::new();
    for _ in 0..2 {
        let mut c = client.clone();
        let mut req = tonic::Request::new(pb::AnalyzeRequest {
            r#loop: Some(convert::loop_message(&hostile)),
            ..Default::default()
        });
        req.set_timeout(Duration::from_secs(2));
        calls.push(tokio::spawn(
            async move { c.analyze(req).await.map(|_| ()) },
        ));
    }
    for h in calls {
        if tokio::time::timeout(HANG_GUARD, h).await.is_err() {
            let _ = tx.send(());
            return Err(format!(
                "HANG: a hostile Analyze with a 2 s deadline got no answer in {HANG_GUARD:?}"
            ));
        }
    }
    // A normal call must now be served, with the library's answer.
    let job = waterbed::job::AnalyzeJob {
        loop_spec: waterbed::job::demo_loop_spec(),
        grid: None,
        limits: None,
        disk_skews: None,
        requirements: None,
        time_response: None,
    };
    let want = waterbed::job::run_analyze(&job)
        .map(|o| convert::analyze_output(&o))
        .map_err(|e| format!("the library fails the demo loop: {e}"))?;
    let mut c = client.clone();
    let mut req = tonic::Request::new(pb::AnalyzeRequest {
        r#loop: Some(convert::loop_message(&job.loop_spec)),
        ..Default::default()
    });
    req.set_timeout(Duration::from_secs(30));
    let got = tokio::time::timeout(HANG_GUARD, c.analyze(req)).await;
    let _ = tx.send(());
    match got {
        Err(_) => Err(
            "HANG: a normal Analyze after the hostile ones got no answer within the guard".into(),
        ),
        Ok(Err(e)) => Err(format!(
            "the server is wedged: a normal Analyze after two hostile ones answered {:?}: {}",
            e.code(),
            e.message()
        )),
        Ok(Ok(r)) if r.get_ref() == &want => Ok(()),
        Ok(Ok(_)) => Err("the normal Analyze differs from the library's".into()),
    }
}

/// Class 5: K/(s+1)² with K = 1e30 and 1e50 — the closed-loop resonance at
/// √K is 1/√K wide relative, narrower than an ulp of ω, so no sampling in ω
/// finds M_s = √K/2: it is taken from the closed-loop factored form with
/// the polished poles, and the report states its error bound.
#[test]
fn class5_huge_gain_peak() {
    let mut bad = Vec::new();
    for k in [1e30f64, 1e50] {
        sub_case(&mut bad, |bad| {
            // Closed-loop poles −1 ± j√K, stable; M_s = (2 + K)/(2√(1 + K))
            // to relative 1/K.
            let what = format!("{k:e}/(s+1)²");
            let job =
                loop_job(serde_json::json!([{ "tf": { "num": [k], "den": [1.0, 2.0, 1.0] } }]));
            let r = analyze(&what, &job).report();
            check_stable_with_poles(bad, &what, &r);
            let ms = (2.0 + k) / (2.0 * (1.0 + k).sqrt());
            let Some(stated) = stated_resonance_error(&r) else {
                bad.push(format!(
                    "{what}: no warning giving M_s from the factored form"
                ));
                return;
            };
            if stated.is_nan() || stated > 1e-5 || rel(f(&r, "ms"), ms) > stated {
                bad.push(format!(
                    "{what}: M_s {}, exactly {ms}, stated relative error {stated:e} (≤ 1e-5)",
                    r["ms"]
                ));
            }
            if rel(f(&r, "ms_freq"), k.sqrt()) > 1e-15 {
                bad.push(format!("{what}: M_s at {} rad/s, exactly √K", r["ms_freq"]));
            }
        });
    }
    assert!(bad.is_empty(), "K/(s+1)²:\n  {}", bad.join("\n  "));
}

/// Whether a warning of the report contains `text`.
fn warned(r: &Value, text: &str) -> bool {
    r["warnings"].as_array().is_some_and(|w| {
        w.iter()
            .any(|x| x.as_str().is_some_and(|t| t.contains(text)))
    })
}

/// The relative error bound stated by the warning that gives M_s from the
/// closed-loop factored form ("… relative error ≤ 6.0e-6").
fn stated_resonance_error(r: &Value) -> Option<f64> {
    let w = r["warnings"].as_array()?;
    w.iter().filter_map(|x| x.as_str()).find_map(|t| {
        let (_, tail) = t.split_once("from the closed-loop factored form")?;
        let (_, bound) = tail.split_once("relative error ≤ ")?;
        bound.trim().parse().ok()
    })
}

/// The README loop (PI and double lead, actuator, short period, sensor,
/// 25 ms delay) with a `time_response` section.
fn readme_loop_with(time_response: Value) -> Value {
    let mut job: Value =
        serde_json::from_str(include_str!("../docs/examples/analyze.json")).expect("README loop");
    job["time_response"] = time_response;
    job
}

/// Class 11: time responses. Hostile sections are refused naming their
/// field before any work; loops that cannot be simulated keep their
/// analysis with a warning; stiff, high-order, delayed and badly scaled
/// loops give finite responses with the right steady state.
#[test]
fn class11_time_responses() {
    use serde_json::json;
    let mut bad = Vec::new();
    for (what, section, field) in [
        (
            "t_final 1e308 at dt 1e-3",
            json!({"t_final": 1e308, "dt": 1e-3}),
            "time_response.dt",
        ),
        (
            "t_final −1",
            json!({"t_final": -1.0}),
            "time_response.t_final",
        ),
        (
            "dt 1e-300",
            json!({"t_final": 1.0, "dt": 1e-300}),
            "time_response.dt",
        ),
        (
            "dt > t_final",
            json!({"t_final": 1.0, "dt": 2.0}),
            "time_response.dt",
        ),
        (
            "split past the loop",
            json!({"t_final": 1.0, "controller_blocks": 99}),
            "time_response.controller_blocks",
        ),
        (
            "max_error 0",
            json!({"t_final": 1.0, "max_error": 0.0}),
            "time_response.max_error",
        ),
        (
            "unknown field",
            json!({"t_final": 1.0, "substeps": 8}),
            "substeps",
        ),
    ] {
        sub_case(&mut bad, |_| {
            analyze(what, &readme_loop_with(section)).refusal(field)
        });
    }
    sub_case(&mut bad, |bad| {
        // Unstable closed loop: analysis kept, no response, a warning.
        let job = json!({"loop": {"blocks": [{"tf": {"num": [0.5], "den": [1.0, -1.0]}}]},
                         "time_response": {"t_final": 2.0}});
        let r = analyze("unstable loop", &job).report();
        if r.get("time_response").is_some() || !warned(&r, "closed loop is unstable") {
            bad.push(format!(
                "unstable loop: response given or no warning: {:.300}",
                r
            ));
        }
    });
    sub_case(&mut bad, |bad| {
        // An improper controller (PD) in a proper loop: the split cannot be
        // simulated, the unsplit loop can.
        let blocks = json!([{"tf": {"num": [1.0, 1.0], "den": [1.0]}},
                            {"tf": {"num": [1.0], "den": [1.0, 3.0, 2.0]}}]);
        let split = json!({"loop": {"blocks": blocks}, "time_response": {"t_final": 5.0, "controller_blocks": 1}});
        let r = analyze("improper controller", &split).report();
        if r.get("time_response").is_some() || !warned(&r, "time_response not computed") {
            bad.push("improper controller: no warning".into());
        }
        let whole = json!({"loop": {"blocks": blocks}, "time_response": {"t_final": 5.0}});
        let r = analyze("improper controller, unsplit", &whole).report();
        // L = 1/(s + 2): T = 1/(s + 3), y = (1 − e^{−3t})/3.
        let t = &r["time_response"];
        let y = t["reference"]["y"].as_array().expect("y");
        let times = t["t"].as_array().expect("t");
        let err = y
            .iter()
            .zip(times)
            .map(|(y, t)| {
                let (y, t) = (
                    y.as_f64().unwrap_or(f64::NAN),
                    t.as_f64().unwrap_or(f64::NAN),
                );
                (y - (1.0 - (-3.0 * t).exp()) / 3.0).abs()
            })
            .fold(0.0, f64::max);
        if err.is_nan() || err >= 1e-12 {
            bad.push(format!(
                "unsplit PD loop: error {err:.3e} against the closed form"
            ));
        }
    });
    sub_case(&mut bad, |bad| {
        // Stiff: 40 states with poles from −1e-8 to −1e8, L(0) = 0.5.
        let job =
            json!({"loop": {"blocks": diagonal_ss_1e8(40)}, "time_response": {"t_final": 1.0}});
        let r = analyze("stiff 200-state loop", &job).report();
        let fv = f(&r["time_response"]["reference"], "final_value");
        if rel(fv, 0.5 / 1.5) > 1e-9 {
            bad.push(format!("stiff loop: final value {fv}, want 1/3"));
        }
    });
    sub_case(&mut bad, |bad| {
        // A 190-lag chain, gain 0.5: 0.5/(s + 1)^190 behind a 0.3 s delay.
        let poles: Vec<Value> = (0..190).map(|_| json!([-1.0, 0.0])).collect();
        let job = json!({"loop": {"blocks": [{"zpk": {"zeros": [], "poles": poles, "gain": 0.5}},
                                             {"delay": 0.3}]},
                         "time_response": {"t_final": 20.0, "dt": 0.01}});
        let r = analyze("190-lag chain", &job).report();
        match r.get("time_response") {
            Some(t) => {
                let fv = f(&t["reference"], "final_value");
                if rel(fv, 1.0 / 3.0) > 1e-9 {
                    bad.push(format!("190 lags: final value {fv}, want 1/3"));
                }
            }
            None => {
                if !warned(&r, "time_response not computed") {
                    bad.push("190 lags: neither a response nor a warning".into());
                }
            }
        }
    });
    sub_case(&mut bad, |bad| {
        // Badly scaled split: 1e150 controller gain, 1e-150 plant gain.
        let job = json!({"loop": {"blocks": [{"tf": {"num": [1e150], "den": [1.0]}},
                                             {"tf": {"num": [2e-150], "den": [1.0, 1.0]}},
                                             {"delay": 1e-3}]},
                         "time_response": {"t_final": 3.0, "controller_blocks": 1}});
        let r = analyze("gains 1e±150", &job).report();
        let t = &r["time_response"];
        // L = 2/(s + 1): T(0) = 2/3, S(0) = 1/3; u = C S r, C S(0) = 1e150/3.
        if rel(f(&t["reference"], "final_value"), 2.0 / 3.0) > 1e-12
            || rel(f(&t["output_disturbance"], "final_value"), 1.0 / 3.0) > 1e-12
            || rel(f(&t["actuator"], "peak"), 1e150) > 1e-6
        {
            bad.push(format!("gains 1e±150: {:.400}", t));
        }
    });
    sub_case(&mut bad, |bad| {
        // A delay far beyond t_final: nothing reaches the plant.
        let job = json!({"loop": {"blocks": [{"tf": {"num": [0.5], "den": [1.0, 1.0]}}, {"delay": 1e6}]},
                         "time_response": {"t_final": 1.0}});
        let r = analyze("delay 1e6 s", &job).report();
        let t = &r["time_response"];
        let moved = t["reference"]["y"]
            .as_array()
            .is_none_or(|y| y.iter().any(|v| v.as_f64() != Some(0.0)));
        if moved || t["reference"]["rise_time"] != json!("Infinity") {
            bad.push(format!(
                "delay 1e6: the output moved or rose: {:.300}",
                t["reference"]
            ));
        }
    });
    sub_case(&mut bad, |bad| {
        // An end time of 1e308 s at the default step: the loop has long
        // settled, or the section is refused.
        let run = analyze(
            "t_final 1e308",
            &readme_loop_with(json!({"t_final": 1e308})),
        );
        if run.ok() {
            let r = run.report();
            let y = r["time_response"]["reference"]["y"]
                .as_array()
                .cloned()
                .unwrap_or_default();
            let last = y.last().and_then(Value::as_f64).unwrap_or(f64::NAN);
            if rel(last, 1.0) > 1e-9 {
                bad.push(format!("t_final 1e308: y(t_final) = {last}, want 1"));
            }
        } else {
            run.refusal("time_response");
        }
    });
    sub_case(&mut bad, |bad| {
        // Found by the fuzzer: a 1e60 gain puts a closed-loop pole at
        // −2.5e60, whose matrix exponential must stay bounded (it hung).
        let job = json!({"loop": {"blocks": [
                            {"ss": {"a": [[3.662525679148774]], "b": [[-2.5145176313979705]], "c": [[-1e60]]}},
                            {"delay": 0.0}]},
                         "time_response": {"t_final": 2.15, "dt": 0.0267, "controller_blocks": 2}});
        let r = analyze("pole at −2.5e60", &job).report();
        if r.get("time_response").is_none() && !warned(&r, "time_response not computed") {
            bad.push("pole at −2.5e60: neither a response nor a warning".into());
        }
    });
    sub_case(&mut bad, |bad| {
        // Found by the fuzzer: samples within f64 whose IAE is not (a
        // plant gain of 1e308 behind a 1e-308 controller, L = 1/(s + 1)).
        let job = json!({"loop": {"blocks": [{"tf": {"num": [1e-308], "den": [1.0]}},
                                             {"tf": {"num": [1e308], "den": [1.0, 1.0]}}]},
                         "time_response": {"t_final": 5.0, "controller_blocks": 1}});
        let r = analyze("IAE beyond f64", &job).report();
        if r.get("time_response").is_some() || !warned(&r, "leave the f64") {
            bad.push(format!("IAE beyond f64: {:.300}", r["warnings"]));
        }
    });
    sub_case(&mut bad, |_| {
        // A design job knows its controller.
        let mut job = design_job(json!({"structure": "pi"}), 10.0, 4.0);
        job["time_response"] = json!({"t_final": 1.0, "controller_blocks": 1});
        waterbed("design with a split", &["design", "-"], &job.to_string())
            .refusal("time_response.controller_blocks");
    });
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

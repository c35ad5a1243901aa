//! Fuzz / property targets over the JSON and proto input paths (issue 11):
//! random analyze and design jobs (valid-ish structure with extreme numbers
//! — ±1e±300, subnormals, zeros, orders up to 200, repeated roots, delays —
//! and random mutations: wrong types, missing and unknown fields) through the
//! CLI's in-process entry points (`parse_job`, which reads the CLI's JSON
//! or protobuf's JSON mapping, then `run_analyze` / `run_design`), and
//! random proto requests (built at random, and random bytes decoded)
//! through the gRPC handlers in-process; and envelope jobs and Envelope
//! requests the same ways, scheduled or not (`schedule` sections with
//! unsorted, duplicate, NaN and huge breakpoints, cases missing their
//! scheduling values, unknown variables), with a sentinel case whose
//! result must not depend on the bad cases around it.
//!
//! Each case must: not panic (`catch_unwind`), finish within [`HANG_GUARD`],
//! and either give a report whose every number is finite (`null` only where
//! the contract allows it) or an error naming a field (exit code 2 /
//! INVALID_ARGUMENT, FAILED_PRECONDITION, RESOURCE_EXHAUSTED). A numerical
//! failure (exit code 1, INTERNAL) on generated input is reported too: the
//! docs/service.md promises it only for failures on valid input, and none is expected.
//!
//! Running long: by default each target runs a few cases (seconds in
//! `cargo test`). `PROPTEST_CASES=N` runs N cases per target;
//! `WATERBED_FUZZ_SECS=600` runs each target for 10 minutes instead (new
//! random cases until the time is up) and prints the count, e.g.
//!
//! ```text
//! WATERBED_FUZZ_SECS=600 cargo test --release --test fuzz_jobs -- --nocapture --test-threads 1
//! ```
//!
//! Failing inputs are printed in full (proptest shrinks them when the run is
//! case-counted; with a time budget the first failure stops the target).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};
use serde_json::{json, Value};

/// A case that takes longer than this is a hang.
const HANG_GUARD: Duration = Duration::from_secs(30);

// ------------------------------------------------------------ the harness

/// Cases per target: PROPTEST_CASES, else `default`.
fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// Runs `check` on values of `strategy`: `cases(default)` of them, or for
/// WATERBED_FUZZ_SECS seconds. Prints the count.
fn fuzz<S>(
    name: &str,
    default: u32,
    strategy: S,
    check: impl Fn(S::Value) -> Result<(), TestCaseError>,
) where
    S: Strategy,
    S::Value: std::fmt::Debug,
{
    let budget = std::env::var("WATERBED_FUZZ_SECS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .map(Duration::from_secs_f64);
    let t0 = Instant::now();
    let mut total = 0u64;
    loop {
        let n = if budget.is_some() { 32 } else { cases(default) };
        let config = Config {
            cases: n,
            failure_persistence: None,
            // A hanging case costs the whole guard per shrink step: bound the
            // shrinking by time (ms) as well as by steps.
            max_shrink_iters: 32,
            max_shrink_time: 90_000,
            ..Config::default()
        };
        // The short default run (CI) draws the same cases every time; a
        // timed run explores with fresh randomness.
        let mut runner = if budget.is_some() {
            TestRunner::new(config)
        } else {
            TestRunner::new_with_rng(
                config,
                proptest::test_runner::TestRng::deterministic_rng(
                    proptest::test_runner::RngAlgorithm::ChaCha,
                ),
            )
        };
        let result = runner.run(&strategy, &check);
        total += u64::from(n);
        if let Err(e) = result {
            panic!("{name}: failure after ≤ {total} cases: {e}");
        }
        match budget {
            Some(b) if t0.elapsed() < b => continue,
            _ => break,
        }
    }
    eprintln!(
        "{name}: {total} cases passed in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
}

/// Runs `f` on a thread with a panic catcher and the hang guard.
fn guarded<T: Send + 'static>(
    what: &str,
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<T, TestCaseError> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let r = catch_unwind(AssertUnwindSafe(f));
        let _ = tx.send(r);
    });
    match rx.recv_timeout(HANG_GUARD) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(p)) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            Err(TestCaseError::fail(format!("PANIC in {what}: {msg}")))
        }
        // The thread is left behind: the case has failed anyway.
        Err(_) => Err(TestCaseError::fail(format!(
            "HANG in {what}: no answer after {HANG_GUARD:?}"
        ))),
    }
}

/// With `WATERBED_FUZZ_LOG=FILE`, the case about to run replaces FILE's
/// content: a case that kills the process (out of memory, abort) is then
/// on disk.
fn log_case(text: &str) {
    if let Ok(path) = std::env::var("WATERBED_FUZZ_LOG") {
        let _ = std::fs::write(path, text);
    }
}

/// Every number finite, never a `null` (an unset optional field is left
/// out), and `"Infinity"` (protobuf's JSON mapping of +∞) only where the
/// contract allows an unbounded value: `ms`/`mt` of a marginal or improper
/// loop, Stein's estimate and its ratios, the floors of the limit section,
/// a disk margin's gain interval and α.
fn check_report(v: &Value, path: &str) -> Result<(), String> {
    const UNBOUNDED: [&str; 5] = ["ms", "mt", "stein_ms", "ratio", "log_ratio"];
    match v {
        Value::Null => return Err(format!("null at {path}")),
        Value::String(s) if ["Infinity", "-Infinity", "NaN"].contains(&s.as_str()) => {
            let last = path.rsplit('.').next().unwrap_or("");
            // A disk reaching gain 0 or ∞ (an unbounded side of its
            // interval), or of unbounded size (S + (σ − 1)/2 ≡ 0).
            let disk_side = path.contains("disk_margins")
                && ["gain_margin_db[0]", "gain_margin_db[1]", "alpha"].contains(&last)
                // A requirement on a side where the loop has no crossing.
                || (path.contains("requirements") && last == "value")
                // A step response that never rises or settles by t_final.
                || (path.contains("time_response")
                    && ["rise_time", "settling_time"].contains(&last));
            let allowed = disk_side
                || (!path.ends_with(']') && (UNBOUNDED.contains(&last) || path.contains("limit")));
            if s == "NaN" || !allowed {
                return Err(format!("{s} at {path} where a number belongs"));
            }
        }
        Value::Number(n) if !n.as_f64().is_some_and(f64::is_finite) => {
            return Err(format!("non-finite number at {path}"));
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                check_report(x, &format!("{path}[{i}]"))?;
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                check_report(x, &format!("{path}.{k}"))?;
            }
        }
        _ => {}
    }
    Ok(())
}

/// An input error must name the field: `path: reason`, or serde's
/// "invalid job: ..." (which names the field or the position).
fn names_a_field(msg: &str, roots: &[&str]) -> bool {
    msg.contains("invalid job") || roots.iter().any(|r| msg.contains(r)) && msg.contains(':')
}

// ------------------------------------------------------------ generators

/// Numbers engineers never mean but users send: extremes, subnormals, zeros.
fn extreme() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -10.0f64..10.0,
        1 => Just(0.0),
        1 => Just(-0.0),
        1 => prop::sample::select(vec![1e300, -1e300, 1e-300, -1e-300, 5e-324, -5e-324, 1e-320, 1e150,
                                       1e-150, f64::MAX, f64::MIN_POSITIVE, 1.0, -1.0]),
        1 => (-300i32..300).prop_map(|e| 10f64.powi(e)),
        1 => (-300i32..300).prop_map(|e| -(10f64.powi(e))),
    ]
}

fn positive_extreme() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => 0.01f64..100.0,
        1 => (-300i32..300).prop_map(|e| 10f64.powi(e)),
        1 => prop::sample::select(vec![0.0, 5e-324, 1e-320, 1e300, f64::MAX]),
    ]
}

fn coeffs(max_len: usize) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(extreme(), 1..max_len)
}

/// (s + a)^m in binary64 — a cluster of multiplicity m in one tf.
fn repeated_root_den() -> impl Strategy<Value = Vec<f64>> {
    (prop_oneof![Just(1.0), 0.001f64..1000.0], 2usize..=200).prop_map(|(a, m)| {
        let mut c = vec![1.0f64];
        for _ in 0..m {
            let mut next = vec![0.0; c.len() + 1];
            for (i, x) in c.iter().enumerate() {
                next[i] += x;
                next[i + 1] += x * a;
            }
            c = next;
        }
        c
    })
}

fn pair() -> impl Strategy<Value = [f64; 2]> {
    (extreme(), extreme()).prop_map(|(a, b)| [a, b])
}

/// Zeros or poles, usually with their conjugates.
fn roots(max: usize) -> impl Strategy<Value = Vec<[f64; 2]>> {
    (prop::collection::vec(pair(), 0..max), any::<bool>()).prop_map(|(v, conj)| {
        if !conj {
            return v;
        }
        let mut out = Vec::new();
        for [re, im] in v {
            out.push([re, im]);
            if im != 0.0 {
                out.push([re, -im]);
            }
        }
        out
    })
}

fn block() -> impl Strategy<Value = Value> {
    prop_oneof![
        4 => (coeffs(5), coeffs(8)).prop_map(|(n, d)| json!({"tf": {"num": n, "den": d}})),
        1 => (extreme(), repeated_root_den()).prop_map(|(k, d)| json!({"tf": {"num": [k], "den": d}})),
        3 => (roots(5), roots(7), extreme()).prop_map(|(z, p, k)| json!({"zpk": {"zeros": z, "poles": p, "gain": k}})),
        1 => (1usize..=200, 0.01f64..100.0, 0.0f64..1.0, extreme()).prop_map(|(n, p0, step, k)| {
            let poles: Vec<[f64; 2]> = (0..n).map(|i| [-(p0 + step * i as f64), 0.0]).collect();
            json!({"zpk": {"zeros": [], "poles": poles, "gain": k}})
        }),
        2 => (1usize..5).prop_flat_map(|n| (
            prop::collection::vec(prop::collection::vec(extreme(), n), n),
            prop::collection::vec(prop::collection::vec(extreme(), 1), n),
            prop::collection::vec(extreme(), n),
        )).prop_map(|(a, b, c)| json!({"ss": {"a": a, "b": b, "c": [c]}})),
        2 => prop_oneof![positive_extreme(), Just(0.0), -1.0f64..0.0].prop_map(|t| json!({"delay": t})),
        1 => (extreme(), extreme(), extreme(), extreme(), any::<bool>()).prop_map(|(za, ma, mq, md, q)| json!(
            {"short_period": {"z_alpha": za, "m_alpha": ma, "m_q": mq, "m_delta": md,
                              "output": if q { "q" } else { "alpha" }}})),
    ]
}

fn loop_spec() -> impl Strategy<Value = Value> {
    prop::collection::vec(block(), 1..4).prop_map(|b| json!({"blocks": b}))
}

/// A sample time: ordinary, extreme, zero or negative.
fn sample_time() -> impl Strategy<Value = f64> {
    prop_oneof![6 => 1e-3f64..0.2, 2 => positive_extreme(), 1 => Just(0.0), 1 => -1.0f64..0.0]
}

/// Blocks in z: dtf, dss, c2d of random continuous blocks (any method,
/// prewarp, delay), and now and then a continuous block (a mixed loop).
fn discrete_block() -> impl Strategy<Value = Value> {
    let method = prop_oneof![
        Just(json!("zoh")),
        Just(json!("tustin")),
        Just(json!("foh"))
    ];
    prop_oneof![
        4 => (coeffs(5), coeffs(7), sample_time()).prop_map(|(n, d, dt)| json!({"dtf": {"num": n, "den": d, "dt": dt}})),
        2 => (1usize..5).prop_flat_map(|n| (
            prop::collection::vec(prop::collection::vec(extreme(), n), n),
            prop::collection::vec(prop::collection::vec(extreme(), 1), n),
            prop::collection::vec(extreme(), n),
            sample_time(),
        )).prop_map(|(a, b, c, dt)| json!({"dss": {"a": a, "b": b, "c": [c], "dt": dt}})),
        4 => (prop::collection::vec(block(), 1..3), sample_time(), method,
              prop::option::weighted(0.3, prop_oneof![1.0f64..100.0, extreme()]))
            .prop_map(|(blocks, dt, m, prewarp)| {
                let mut c = json!({"dt": dt, "method": m, "blocks": blocks});
                if let Some(p) = prewarp {
                    c["prewarp"] = json!(p);
                }
                json!({"c2d": c})
            }),
        1 => block(),
    ]
}

fn discrete_loop_spec() -> impl Strategy<Value = Value> {
    // One sample time for most loops, so that the analysis itself is reached.
    (
        prop::collection::vec(discrete_block(), 1..4),
        any::<bool>(),
        sample_time(),
    )
        .prop_map(|(mut blocks, same, dt)| {
            if same {
                for b in &mut blocks {
                    for kind in ["dtf", "dss", "c2d"] {
                        if let Some(x) = b.get_mut(kind) {
                            x["dt"] = json!(dt);
                        }
                    }
                }
            }
            json!({"blocks": blocks})
        })
}

fn grid() -> impl Strategy<Value = Option<Value>> {
    prop::option::weighted(
        0.3,
        (positive_extreme(), positive_extreme(), 0usize..4000)
            .prop_map(|(a, b, n)| json!({"w_min": a, "w_max": b, "points": n})),
    )
}

/// A random edit of a valid-ish job: a wrong type, a missing or an unknown
/// field, somewhere in the tree.
#[derive(Debug, Clone)]
enum Mutation {
    None,
    WrongType(usize, Value),
    Remove(usize),
    Unknown(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        3 => Just(Mutation::None),
        1 => (any::<usize>(), prop::sample::select(vec![json!("x"), json!(true), json!([]), json!({}),
                json!(null), json!(-1), json!(1e308), json!([[1.0]])]))
            .prop_map(|(i, v)| Mutation::WrongType(i, v)),
        1 => any::<usize>().prop_map(Mutation::Remove),
        1 => any::<usize>().prop_map(Mutation::Unknown),
    ]
}

/// Paths to every object field of `v`.
fn fields(v: &Value, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        Value::Object(o) => {
            for (k, x) in o {
                path.push(k.clone());
                out.push(path.clone());
                fields(x, path, out);
                path.pop();
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(format!("#{i}"));
                fields(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn at<'a>(v: &'a mut Value, path: &[String]) -> Option<&'a mut Value> {
    let mut cur = v;
    for p in path {
        cur = match p.strip_prefix('#') {
            Some(i) => cur.get_mut(i.parse::<usize>().ok()?)?,
            None => cur.get_mut(p)?,
        };
    }
    Some(cur)
}

/// The path `m` edits in `v` (None: no edit).
fn mutated_path(v: &Value, m: &Mutation) -> Option<Vec<String>> {
    let mut all = Vec::new();
    fields(v, &mut Vec::new(), &mut all);
    let i = match m {
        Mutation::None => return None,
        Mutation::WrongType(i, _) | Mutation::Remove(i) | Mutation::Unknown(i) => *i,
    };
    (!all.is_empty()).then(|| all[i % all.len()].clone())
}

fn mutate(mut v: Value, m: &Mutation) -> Value {
    let mut all = Vec::new();
    fields(&v, &mut Vec::new(), &mut all);
    if all.is_empty() {
        return v;
    }
    match m {
        Mutation::None => {}
        Mutation::WrongType(i, x) => {
            if let Some(t) = at(&mut v, &all[i % all.len()]) {
                *t = x.clone();
            }
        }
        Mutation::Remove(i) => {
            let p = &all[i % all.len()];
            if let Some(Value::Object(o)) = at(&mut v, &p[..p.len() - 1]) {
                o.remove(&p[p.len() - 1]);
            }
        }
        Mutation::Unknown(i) => {
            let p = &all[i % all.len()];
            if let Some(Value::Object(o)) = at(&mut v, &p[..p.len() - 1]) {
                o.insert("surprise".into(), json!(1));
            }
        }
    }
    v
}

/// Disk-margin skews: none (the default) most of the time, else a few
/// ordinary or extreme ones, now and then too many.
fn disk_skews() -> impl Strategy<Value = Option<Vec<f64>>> {
    prop::option::weighted(
        0.3,
        prop_oneof![
            6 => prop::collection::vec(-3.0f64..3.0, 0..4),
            2 => prop::collection::vec(extreme(), 1..3),
            1 => Just(vec![0.0; 17]),
        ],
    )
}

/// A `requirements` section now and then: defaults, ordinary limits or
/// extreme ones.
fn requirements() -> impl Strategy<Value = Option<Value>> {
    prop::option::weighted(
        0.25,
        prop_oneof![
            2 => Just(json!({})),
            3 => (0.5f64..20.0, 5.0f64..90.0).prop_map(|(g, p)| json!({"gain_margin_db": g, "phase_margin_deg": p})),
            2 => (extreme(), extreme(), extreme()).prop_map(|(g, p, m)| json!({"gain_margin_db": g, "phase_margin_deg": p, "ms_max": m})),
        ],
    )
}

/// A `time_response` section now and then: short ordinary runs, or
/// extreme times, steps, splits and error targets.
fn time_response() -> impl Strategy<Value = Option<Value>> {
    let ordinary = (
        0.05f64..3.0,
        prop::option::of(1e-3f64..0.05),
        prop::option::of(0usize..4),
        prop::option::of(1e-9f64..1e-3),
    );
    let wild = (
        extreme(),
        prop::option::of(extreme()),
        prop::option::of(prop::sample::select(vec![0usize, 1, 3, 99, usize::MAX])),
        prop::option::of(extreme()),
    );
    prop::option::weighted(
        0.25,
        prop_oneof![3 => ordinary, 1 => wild].prop_map(|(t, dt, k, e)| {
            let mut v = json!({"t_final": t});
            if let Some(dt) = dt {
                v["dt"] = json!(dt);
            }
            if let Some(k) = k {
                v["controller_blocks"] = json!(k);
            }
            if let Some(e) = e {
                v["max_error"] = json!(e);
            }
            v
        }),
    )
}

/// Hardware limits and Ω₁ for the `limit` section, each absent or extreme.
fn limit_fields() -> impl Strategy<Value = [Option<f64>; 4]> {
    (
        prop::option::of(positive_extreme()),
        prop::option::of(positive_extreme()),
        prop::option::of(extreme()),
        prop::option::of(extreme()),
    )
        .prop_map(|(actuator, rate, available, omega_1)| [actuator, rate, available, omega_1])
}

/// An analyze job's `limits` section now and then.
fn analyze_limits() -> impl Strategy<Value = Option<Value>> {
    prop::option::weighted(
        0.3,
        limit_fields().prop_map(|f| {
            let mut v = json!({});
            for (name, x) in [
                "actuator_bandwidth",
                "sample_rate_hz",
                "available_bandwidth",
                "omega_1",
            ]
            .iter()
            .zip(f)
            {
                if let Some(x) = x {
                    v[*name] = json!(x);
                }
            }
            v
        }),
    )
}

fn analyze_job() -> impl Strategy<Value = Value> {
    (
        prop_oneof![3 => loop_spec(), 1 => discrete_loop_spec()],
        grid(),
        disk_skews(),
        requirements(),
        time_response(),
        analyze_limits(),
        mutation(),
    )
        .prop_map(|(l, g, skews, req, tr, lim, m)| {
            let mut job = json!({"loop": l});
            if let Some(lim) = lim {
                job["limits"] = lim;
            }
            if let Some(t) = tr {
                job["time_response"] = t;
            }
            if let Some(g) = g {
                job["grid"] = g;
            }
            if let Some(k) = skews {
                job["disk_skews"] = json!(k);
            }
            if let Some(r) = req {
                job["requirements"] = r;
            }
            mutate(job, &m)
        })
}

/// Plants of low order (designs are expensive), with extreme numbers.
fn small_plant() -> impl Strategy<Value = Value> {
    prop_oneof![
        3 => Just(json!({"blocks": [{"tf": {"num": [20.2], "den": [1.0, 20.2]}},
            {"short_period": {"z_alpha": -1.2, "m_alpha": 18.0, "m_q": -1.0, "z_delta": -0.15, "m_delta": 25.0}}]})),
        2 => (coeffs(3), coeffs(4)).prop_map(|(n, d)| json!({"blocks": [{"tf": {"num": n, "den": d}}]})),
        1 => (extreme(), positive_extreme()).prop_map(|(k, t)| json!({"blocks": [
            {"tf": {"num": [k], "den": [1.0, -1.0]}}, {"delay": t}]})),
    ]
}

fn design_job() -> impl Strategy<Value = Value> {
    let structure = prop::sample::select(vec!["pi", "pi_lead", "pi_lead2", "pid"]);
    let controller = (
        structure,
        prop::option::of((positive_extreme(), positive_extreme())),
        prop::option::of(positive_extreme()),
    )
        .prop_map(|(s, z, r)| {
            let mut c = json!({"structure": s});
            if let Some((a, b)) = z {
                c["lead_zero"] = json!([a, b]);
            }
            if let Some(r) = r {
                c["lead_ratio_max"] = json!(r);
            }
            c
        });
    (
        small_plant(),
        positive_extreme(),
        positive_extreme(),
        controller,
        prop::option::of(positive_extreme()),
        1u64..4,
        prop::sample::select(vec![1usize, 1, 2]),
        prop::option::weighted(0.3, prop_oneof![1.0f64..4.0, positive_extreme()]),
        mutation(),
        // A multi-model job now and then: the plant and up to two more.
        prop::option::weighted(0.2, prop::collection::vec(small_plant(), 1..3)),
        (
            time_response(),
            requirements(),
            // A digital design now and then (rates that put the cap or Ω₁
            // beyond π/T included).
            prop::option::weighted(
                0.15,
                (
                    prop_oneof![3 => 5.0f64..400.0, 1 => positive_extreme()],
                    0usize..3,
                ),
            ),
        ),
    )
        .prop_map(
            |(plant, cap, w1, c, mt, iters, starts, ki_ms, m, more, (tr, req, imp))| {
                let mut design = json!({"controller": c, "omega_1": w1,
                "optimizer": {"max_iters": iters, "multistart": starts}});
                if let Some(mt) = mt {
                    design["mt_max"] = json!(mt);
                }
                if let Some(ms_max) = ki_ms {
                    design["objective"] = json!("max_ki");
                    design["ms_max"] = json!(ms_max);
                }
                let mut job = json!({"limits": {"bandwidth_cap": cap}, "design": design});
                if let Some(t) = tr {
                    job["time_response"] = t;
                }
                if let Some(r) = req {
                    job["requirements"] = r;
                }
                if let Some((f, k)) = imp {
                    job["implementation"] =
                        json!({"sample_rate_hz": f, "computation_delay_samples": k});
                }
                match more {
                    Some(more) => {
                        let mut plants = vec![plant];
                        plants.extend(more);
                        job["plants"] = json!(plants);
                    }
                    None => job["plant"] = json!(plant),
                }
                mutate(job, &m)
            },
        )
}

// ------------------------------------------------------------ JSON targets

/// One JSON job through the CLI's entry point, as `waterbed analyze -` and
/// `waterbed design -` run it (parse, validate, compute, serialise).
fn run_json(kind: &'static str, job: &Value) -> Result<(), TestCaseError> {
    let text = job.to_string();
    log_case(&text);
    let what = format!("{kind} {text:.2000}");
    let out = guarded(&what, move || -> Result<Value, waterbed::cli::CliError> {
        match kind {
            "analyze" => {
                let job: waterbed::job::AnalyzeJob = waterbed::cli::parse_job(&text, "-")?;
                waterbed::cli::reply::analyze(&waterbed::job::run_analyze(&job)?)
            }
            _ => {
                let job: waterbed::job::DesignJob = waterbed::cli::parse_job(&text, "-")?;
                waterbed::cli::reply::design(&waterbed::job::run_design(&job)?)
            }
        }
    })?;
    match out {
        Ok(report) => {
            check_report(&report, "").map_err(|e| TestCaseError::fail(format!("{what}: {e}")))?;
            // A design with ms_max (either objective) meets it.
            if let (Some(m), Some(ms)) = (job["design"]["ms_max"].as_f64(), report["ms"].as_f64()) {
                prop_assert!(
                    ms <= m * (1.0 + 1e-6),
                    "{}: M_s {} above ms_max {}",
                    what,
                    ms,
                    m
                );
            }
            Ok(())
        }
        Err(e) if e.code == 2 => {
            let roots = [
                "loop",
                "grid",
                "limits",
                "plant",
                "plants",
                "design",
                "disk_skews",
                "requirements",
                "implementation",
                "time_response",
                "-",
            ];
            prop_assert!(
                names_a_field(&e.message, &roots),
                "{what}: error names no field: {}",
                e.message
            );
            Ok(())
        }
        Err(e) => Err(TestCaseError::fail(format!(
            "{what}: exit code {} ({}) on generated input",
            e.code, e.message
        ))),
    }
}

#[test]
fn fuzz_analyze_json_jobs() {
    fuzz("analyze JSON", 24, analyze_job(), |job| {
        run_json("analyze", &job)
    });
}

#[test]
fn fuzz_design_json_jobs() {
    fuzz("design JSON", 6, design_job(), |job| {
        run_json("design", &job)
    });
}

// ------------------------------------------------------------ proto targets

use waterbed::service::pb;
use waterbed::service::pb::waterbed_service_server::WaterbedService as _;

fn pb_block() -> impl Strategy<Value = pb::Block> {
    use pb::block::Kind;
    let cx = || (extreme(), extreme()).prop_map(|(re, im)| pb::Complex { re, im });
    prop_oneof![
        3 => (prop::collection::vec(extreme(), 0..6), prop::collection::vec(extreme(), 0..9))
            .prop_map(|(num, den)| Kind::Tf(pb::Tf { num, den })),
        2 => (prop::collection::vec(cx(), 0..5), prop::collection::vec(cx(), 0..8), extreme())
            .prop_map(|(zeros, poles, gain)| Kind::Zpk(pb::Zpk { zeros, poles, gain })),
        1 => (1usize..=201, extreme()).prop_map(|(n, k)| Kind::Zpk(pb::Zpk {
            zeros: vec![],
            poles: (0..n).map(|i| pb::Complex { re: -1.0 - 0.05 * i as f64, im: 0.0 }).collect(),
            gain: k,
        })),
        2 => (0usize..4, 0usize..4, prop::collection::vec(extreme(), 16)).prop_map(|(n, m, x)| {
            let row = |k: usize, w: usize| pb::Row { values: (0..w).map(|j| x[(k * 4 + j) % 16]).collect() };
            Kind::Ss(pb::Ss {
                a: (0..n).map(|k| row(k, n)).collect(),
                b: (0..n).map(|k| row(k + 1, 1)).collect(),
                c: (0..m.min(1).max(usize::from(n > 0))).map(|k| row(k + 2, n)).collect(),
                d: vec![],
            })
        }),
        2 => extreme().prop_map(Kind::Delay),
        1 => (extreme(), extreme(), extreme(), extreme(), 0i32..4).prop_map(|(za, ma, mq, md, o)| {
            Kind::ShortPeriod(pb::ShortPeriod { z_alpha: za, m_alpha: ma, m_q: mq, m_delta: md, output: o,
                ..Default::default() })
        }),
        2 => (prop::collection::vec(extreme(), 0..5), prop::collection::vec(extreme(), 0..7),
              prop_oneof![3 => 1e-3f64..0.2, 1 => extreme()])
            .prop_map(|(num, den, dt)| Kind::Dtf(pb::Dtf { num, den, dt })),
        2 => (prop::collection::vec(extreme(), 1..4), prop::collection::vec(extreme(), 1..5),
              prop_oneof![3 => 1e-3f64..0.2, 1 => extreme()], 0i32..4,
              prop::option::of(extreme()), 0.0f64..0.3)
            .prop_map(|(num, den, dt, method, prewarp, tau)| Kind::C2d(pb::C2d {
                dt,
                method,
                prewarp,
                blocks: vec![
                    pb::Block { kind: Some(Kind::Tf(pb::Tf { num, den })) },
                    pb::Block { kind: Some(Kind::Delay(tau)) },
                ],
            })),
    ]
    .prop_map(|k| pb::Block { kind: Some(k) })
    .boxed()
    .prop_union(Just(pb::Block { kind: None }).boxed())
}

fn pb_loop() -> impl Strategy<Value = Option<pb::Loop>> {
    prop::option::weighted(
        0.95,
        prop::collection::vec(pb_block(), 0..4).prop_map(|blocks| pb::Loop { blocks }),
    )
}

fn pb_analyze() -> impl Strategy<Value = pb::AnalyzeRequest> {
    (
        pb_loop(),
        prop::option::weighted(
            0.3,
            (
                extreme(),
                extreme(),
                prop_oneof![0u32..3000, Just(u32::MAX), Just(200_001)],
            )
                .prop_map(|(w_min, w_max, points)| pb::Grid {
                    w_min,
                    w_max,
                    points,
                }),
        ),
        disk_skews(),
        pb_requirements(0.25),
        pb_time_response(),
        prop::option::weighted(0.3, limit_fields()),
    )
        .prop_map(|(l, grid, skews, req, tr, lim)| pb::AnalyzeRequest {
            r#loop: l,
            grid,
            limits: lim.map(|[actuator, rate, available, omega_1]| pb::AnalyzeLimits {
                actuator_bandwidth: actuator,
                sample_rate_hz: rate,
                available_bandwidth: available,
                omega_1,
                ..Default::default()
            }),
            plots: false,
            disk_skews: skews.unwrap_or_default(),
            requirements: req,
            time_response: tr,
        })
}

/// A `Requirements` message with probability `weight`, each limit absent
/// or extreme.
fn pb_requirements(weight: f64) -> impl Strategy<Value = Option<pb::Requirements>> {
    prop::option::weighted(
        weight,
        (
            prop::option::of(extreme()),
            prop::option::of(extreme()),
            prop::option::of(extreme()),
        )
            .prop_map(|(g, p, m)| pb::Requirements {
                gain_margin_db: g,
                phase_margin_deg: p,
                ms_max: m,
            }),
    )
}

/// The proto form of [`time_response`]'s sections (`controller_blocks`
/// up to u32::MAX).
fn pb_time_response() -> impl Strategy<Value = Option<pb::TimeResponseSpec>> {
    prop::option::weighted(
        0.25,
        (
            prop_oneof![3 => 0.05f64..3.0, 1 => extreme()],
            prop::option::of(prop_oneof![3 => 1e-3f64..0.05, 1 => extreme()]),
            prop::option::of(prop::sample::select(vec![0u32, 1, 3, 99, u32::MAX])),
            prop::option::of(prop_oneof![3 => 1e-9f64..1e-3, 1 => extreme()]),
        )
            .prop_map(
                |(t_final, dt, controller_blocks, max_error)| pb::TimeResponseSpec {
                    t_final,
                    dt,
                    controller_blocks,
                    max_error,
                },
            ),
    )
}

fn pb_design() -> impl Strategy<Value = pb::DesignRequest> {
    (
        pb_loop(),
        positive_extreme(),
        positive_extreme(),
        0i32..6,
        prop::option::of(positive_extreme()),
        1u32..4,
        prop::option::weighted(0.2, prop::collection::vec(pb_loop(), 1..3)),
        pb_time_response(),
        (
            pb_requirements(0.2),
            prop::option::weighted(
                0.2,
                (
                    prop_oneof![3 => 20.0f64..400.0, 1 => extreme()],
                    0u32..3,
                    0i32..3,
                ),
            ),
        ),
    )
        .prop_map(
            |(plant, cap, w1, structure, ratio, iters, more, tr, (req, imp))| {
                // A multi-model request now and then: the plant and up to
                // two more in `plants`, `plant` unset.
                let (plant, plants) = match (plant, more) {
                    (Some(p), Some(more)) => (
                        None,
                        std::iter::once(p)
                            .chain(more.into_iter().flatten())
                            .collect(),
                    ),
                    (plant, _) => (plant, Vec::new()),
                };
                pb::DesignRequest {
                    implementation: imp.map(|(f, k, d)| pb::Implementation {
                        sample_rate_hz: f,
                        computation_delay_samples: k,
                        discretization: d,
                    }),
                    plant,
                    plants,
                    limits: Some(pb::DesignLimits {
                        bandwidth_cap: cap,
                        ..Default::default()
                    }),
                    design: Some(pb::DesignSection {
                        controller: Some(pb::ControllerSpec {
                            structure,
                            lead_ratio_max: ratio,
                            ..Default::default()
                        }),
                        omega_1: w1,
                        optimizer: Some(pb::OptimizerSpec {
                            max_iters: Some(iters),
                            ..Default::default()
                        }),
                        ..Default::default()
                    }),
                    plots: false,
                    time_response: tr,
                    requirements: req,
                }
            },
        )
}

/// Numbers of an analysis report that must be finite (M_s and M_t are +∞
/// together, for a marginal loop, and only then).
fn check_pb_analysis(r: &pb::AnalyzeResponse) -> Result<(), String> {
    let mut xs: Vec<(&str, f64)> = vec![
        ("sum_unstable_real", r.sum_unstable_real),
        ("stability_margin", r.stability_margin),
        ("delay", r.delay),
    ];
    let marginal = r.ms == f64::INFINITY && r.mt == f64::INFINITY;
    if !marginal {
        xs.extend([("ms", r.ms), ("mt", r.mt)]);
    }
    for m in &r.gain_margins {
        xs.extend([
            ("gain_margins.factor", m.factor),
            ("gain_margins.db", m.db),
            ("gain_margins.freq", m.freq),
        ]);
    }
    for m in &r.phase_margins {
        xs.extend([
            ("phase_margins.deg", m.deg),
            ("phase_margins.freq", m.freq),
            ("delay_margin", m.delay_margin),
        ]);
    }
    for p in r
        .closed_loop_poles
        .iter()
        .chain(&r.open_loop_unstable_poles)
    {
        xs.extend([("pole.re", p.re), ("pole.im", p.im)]);
    }
    // Step responses: every sample and metric finite, except the rise and
    // settling times of a response that does not rise or settle (∞).
    let samples: Vec<f64>;
    if let Some(t) = &r.time_response {
        let reference = t.reference.clone().unwrap_or_default();
        let disturbances = t.output_disturbance.iter().chain(&t.input_disturbance);
        let actuator = t.actuator.clone().unwrap_or_default();
        samples =
            t.t.iter()
                .chain(&reference.y)
                .chain(&actuator.u)
                .chain(disturbances.clone().flat_map(|d| d.y.iter()))
                .copied()
                .collect();
        xs.extend(samples.iter().map(|&x| ("time_response sample", x)));
        xs.extend([
            ("time_response.error_estimate", t.error_estimate),
            ("reference.final_value", reference.final_value),
            ("reference.overshoot_pct", reference.overshoot_pct),
            ("reference.iae", reference.iae),
            ("actuator.peak", actuator.peak),
            ("actuator.peak_rate", actuator.peak_rate),
        ]);
        for d in disturbances {
            xs.extend([
                ("disturbance.final_value", d.final_value),
                ("disturbance.iae", d.iae),
            ]);
        }
        if reference.rise_time.is_nan() || reference.settling_time.is_nan() {
            return Err("NaN rise or settling time".into());
        }
    }
    match xs.iter().find(|(_, x)| !x.is_finite()) {
        Some((k, x)) => Err(format!("{k} = {x}")),
        None => Ok(()),
    }
}

/// The status of a refused request: a documented code naming a field.
fn check_status(what: &str, s: &tonic::Status) -> Result<(), TestCaseError> {
    use tonic::Code;
    match s.code() {
        Code::InvalidArgument | Code::FailedPrecondition | Code::ResourceExhausted => {
            prop_assert!(
                !s.message().is_empty(),
                "{what}: {:?} without a message",
                s.code()
            );
            Ok(())
        }
        c => Err(TestCaseError::fail(format!(
            "{what}: status {c:?}: {}",
            s.message()
        ))),
    }
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime")
}

fn service() -> waterbed::service::WaterbedService {
    waterbed::service::WaterbedService::new(waterbed::service::ServerConfig {
        workers: 2,
        drain: Duration::from_secs(1),
    })
}

fn send_analyze(req: pb::AnalyzeRequest) -> Result<(), TestCaseError> {
    let what = format!("Analyze {req:?}");
    let short: String = what.chars().take(2000).collect();
    let out = guarded(&short, move || {
        runtime().block_on(async move {
            service()
                .analyze(tonic::Request::new(req))
                .await
                .map(|r| r.into_inner())
        })
    })?;
    match out {
        Ok(r) => check_pb_analysis(&r).map_err(|e| TestCaseError::fail(format!("{short}: {e}"))),
        Err(s) => check_status(&short, &s),
    }
}

fn send_design(req: pb::DesignRequest) -> Result<(), TestCaseError> {
    let what: String = format!("Design {req:?}").chars().take(2000).collect();
    let w = what.clone();
    let out = guarded(&what, move || {
        runtime().block_on(async move {
            service()
                .design(tonic::Request::new(req))
                .await
                .map(|r| r.into_inner())
        })
    })?;
    match out {
        Ok(r) => {
            prop_assert!(r.ms.is_finite(), "{w}: design ms {}", r.ms);
            match &r.analysis {
                Some(a) => {
                    check_pb_analysis(a).map_err(|e| TestCaseError::fail(format!("{w}: {e}")))
                }
                None => Ok(()),
            }
        }
        Err(s) => check_status(&w, &s),
    }
}

#[test]
fn fuzz_proto_analyze_requests() {
    fuzz("proto Analyze", 24, pb_analyze(), send_analyze);
}

#[test]
fn fuzz_proto_design_requests() {
    fuzz("proto Design", 6, pb_design(), send_design);
}

/// Random bytes (and valid requests with random bytes spliced in) decoded
/// as requests: a decode error is fine, a decoded request goes to the
/// handler like any other.
#[test]
fn fuzz_proto_random_bytes() {
    use prost::Message;
    let bytes = prop_oneof![
        prop::collection::vec(any::<u8>(), 0..256),
        (
            pb_analyze(),
            prop::collection::vec(any::<u8>(), 0..16),
            any::<usize>()
        )
            .prop_map(|(r, junk, at)| {
                let mut b = r.encode_to_vec();
                let i = if b.is_empty() { 0 } else { at % b.len() };
                b.splice(i..i, junk);
                b
            }),
    ];
    fuzz(
        "proto random bytes",
        48,
        bytes,
        |b| match pb::AnalyzeRequest::decode(b.as_slice()) {
            Ok(req) => send_analyze(req),
            Err(_) => Ok(()),
        },
    );
}

// ------------------------------------------------------------ envelope targets

/// The scheduling variables the generators use: the first two are real
/// ones, `alpha` is one that cases seldom carry.
const VARIABLES: [&str; 3] = ["qbar", "mach", "alpha"];

/// A plant of the demo family (actuator and short period) with a
/// hand-tuned PI, as in docs/examples/envelope.json: the sentinel case
/// analysed in every independent envelope, whose result must not depend
/// on the cases around it.
fn sentinel_case() -> (Value, Value) {
    let plant = json!({"blocks": [{"tf": {"num": [20.2], "den": [1.0, 20.2]}},
        {"short_period": {"z_alpha": -1.2, "m_alpha": 18.0, "m_q": -1.0, "z_delta": -0.15, "m_delta": 25.0}}]});
    let controller = json!({"blocks": [{"tf": {"num": [0.18, 1.9], "den": [1.0, 0.0]}}]});
    (plant, controller)
}

/// M_s of the sentinel loop (plant · controller), analysed on its own.
fn sentinel_ms() -> f64 {
    let (plant, controller) = sentinel_case();
    let blocks: Vec<Value> = [plant, controller]
        .iter()
        .flat_map(|l| l["blocks"].as_array().cloned().unwrap_or_default())
        .collect();
    let spec: waterbed::lti::LoopSpec =
        serde_json::from_value(json!({ "blocks": blocks })).expect("the sentinel loop's spec");
    let open_loop = spec.to_open_loop("loop").expect("the sentinel loop builds");
    waterbed::analysis::analyze(&open_loop, &Default::default())
        .expect("the sentinel loop analyses")
        .ms
}

/// The sentinel's result among the other cases: stable, with its M_s
/// analysed alone (to rounding: the envelope multiplies plant and
/// controller in its own order).
fn check_sentinel(what: &str, stable: Option<bool>, ms: Option<f64>) -> Result<(), TestCaseError> {
    let want = sentinel_ms();
    prop_assert_eq!(stable, Some(true), "{}: the sentinel is not stable", what);
    let got = ms.unwrap_or(f64::NAN);
    prop_assert!(
        (got - want).abs() <= 1e-12 * want,
        "{}: sentinel M_s {} alone {}",
        what,
        got,
        want
    );
    Ok(())
}

/// A scheduling value: mostly in a flight envelope's range, sometimes
/// extreme.
fn schedule_value() -> impl Strategy<Value = f64> {
    prop_oneof![4 => 50.0f64..500.0, 1 => extreme()]
}

/// Breakpoints as users get them wrong: sorted, unsorted, duplicated,
/// huge, too few.
fn breakpoint_list() -> impl Strategy<Value = Vec<f64>> {
    prop_oneof![
        3 => prop::collection::btree_set(0u32..500, 2..4)
            .prop_map(|s| s.into_iter().map(f64::from).collect::<Vec<f64>>()),
        1 => prop::collection::vec(extreme(), 0..5),
        1 => schedule_value().prop_map(|v| vec![v, v, v + 1.0]),
        1 => Just(vec![1e308, -1e308]),
    ]
}

/// A case's `schedule` values: each variable present or missing, now and
/// then a wrong type or an out-of-range number.
fn case_schedule() -> impl Strategy<Value = Option<Value>> {
    let one = prop_oneof![
        40 => schedule_value().prop_map(|v| json!(v)),
        2 => Just(json!(1e308)),
        1 => prop::sample::select(vec![json!("NaN"), json!(null), json!([1.0])]),
    ];
    prop::option::weighted(
        0.95,
        prop::collection::vec(prop::option::weighted(0.95, one), VARIABLES.len()).prop_map(
            |values| {
                let mut m = serde_json::Map::new();
                for (name, v) in VARIABLES.iter().zip(values) {
                    if let Some(v) = v {
                        m.insert((*name).to_string(), v);
                    }
                }
                Value::Object(m)
            },
        ),
    )
}

/// The plant of a flight condition: mostly the demo's family (its
/// instability varies), sometimes anything [`small_plant`] makes.
fn envelope_plant() -> impl Strategy<Value = Value> {
    prop_oneof![
        3 => (4.0f64..30.0).prop_map(|m_alpha| json!({"blocks": [
            {"tf": {"num": [20.2], "den": [1.0, 20.2]}},
            {"short_period": {"z_alpha": -1.2, "m_alpha": m_alpha, "m_q": -1.0,
                              "z_delta": -0.15, "m_delta": 25.0}}]})),
        1 => small_plant(),
    ]
}

/// One case: a plant, now and then its own controller, usually its
/// scheduling values.
fn envelope_case() -> impl Strategy<Value = Value> {
    (
        envelope_plant(),
        prop::option::weighted(0.08, (coeffs(3), coeffs(3))),
        case_schedule(),
    )
        .prop_map(|(plant, controller, schedule)| {
            let mut c = json!({"plant": plant});
            if let Some((num, den)) = controller {
                c["controller"] = json!({"blocks": [{"tf": {"num": num, "den": den}}]});
            }
            if let Some(s) = schedule {
                c["schedule"] = s;
            }
            c
        })
}

/// Which of a law's two bases a `schedule` section gives: one (valid),
/// both or neither (both invalid).
fn basis_choice() -> impl Strategy<Value = (bool, bool)> {
    prop_oneof![
        4 => Just((true, false)),
        4 => Just((false, true)),
        1 => Just((true, true)),
        1 => Just((false, false)),
    ]
}

/// Now and then (a quarter of the laws) boundaries of lead regions: on
/// one or two of the variables (unknown ones included), sorted or not.
fn lead_regions() -> impl Strategy<Value = Option<Vec<(&'static str, Vec<f64>)>>> {
    let one = (
        prop::sample::select(vec!["qbar", "mach", "alpha", ""]),
        prop_oneof![
            4 => prop::collection::btree_set(0u32..500, 1..3)
                .prop_map(|s| s.into_iter().map(f64::from).collect::<Vec<f64>>()),
            1 => breakpoint_list(),
        ],
    );
    prop::option::weighted(0.25, prop::collection::vec(one, 0..3))
}

/// A `schedule.smoothness` section: the default, a tolerance (in range,
/// out of it, not finite), a wrong type or an unknown field.
fn smoothness_section() -> impl Strategy<Value = Value> {
    prop_oneof![
        2 => Just(json!({})),
        4 => (0.0f64..0.5).prop_map(|v| json!({"ms_tolerance": v})),
        1 => prop::sample::select(vec![-0.1, 0.6, 1e300, -0.0]).prop_map(|v| json!({"ms_tolerance": v})),
        1 => Just(json!({"ms_tolerance": "1%"})),
        1 => Just(json!({"weight": 1.0})),
    ]
}

/// A job-level `schedule`: a polynomial law, a table, both or neither, over
/// any of the variables (unknown ones included, none now and then).
fn schedule_section() -> impl Strategy<Value = Value> {
    let names = || {
        prop_oneof![
            9 => prop::sample::subsequence(VARIABLES.to_vec(), 1..=2),
            1 => Just(Vec::new()),
        ]
    };
    (
        names(),
        prop_oneof![6 => 0usize..5, 1 => 5usize..7, 1 => Just(usize::MAX), 1 => Just(1_000_000)],
        // The table's variables: usually the law's, now and then others.
        prop::option::weighted(0.15, names()),
        prop::collection::vec(breakpoint_list(), 2),
        basis_choice(),
        lead_regions(),
        prop::option::weighted(0.3, smoothness_section()),
    )
        .prop_map(
            |(variables, degree, others, lists, (poly, table), regions, smooth)| {
                let mut s = json!({});
                if let Some(sm) = smooth {
                    s["smoothness"] = sm;
                }
                if let Some(r) = regions {
                    s["lead_regions"] = Value::Object(
                        r.into_iter()
                            .map(|(k, v)| (k.to_string(), json!(v)))
                            .collect(),
                    );
                }
                if !variables.is_empty() {
                    s["variables"] = json!(variables);
                }
                if poly {
                    s["polynomial_degree"] = json!(degree);
                }
                if table {
                    let keys = others.unwrap_or_else(|| variables.clone());
                    let b: serde_json::Map<_, _> = keys
                        .iter()
                        .zip(lists)
                        .map(|(k, v)| ((*k).to_string(), json!(v)))
                        .collect();
                    s["breakpoints"] = Value::Object(b);
                }
                s
            },
        )
}

/// The design settings of an envelope: quick designs (one start, a few
/// iterations), an extreme number now and then.
fn envelope_design() -> impl Strategy<Value = Value> {
    (
        prop::sample::select(vec!["pi", "pi_lead", "pi_lead", "pid"]),
        prop_oneof![3 => 0.5f64..2.0, 1 => positive_extreme()],
        1u64..4,
    )
        .prop_map(|(s, w1, iters)| {
            json!({"controller": {"structure": s}, "omega_1": w1,
                   "optimizer": {"max_iters": iters, "multistart": 1}})
        })
}

/// An envelope job: 1 to 4 cases, scheduled about half the time and
/// robust (one controller for all, now and then together with a
/// schedule: an error) a tenth; an independent one carries the sentinel
/// case at a random index. Returns the job, the sentinel's index, and
/// whether the job's one edit lies inside a case of an independent job
/// (which then may cost that case only, never the job).
fn envelope_job() -> impl Strategy<Value = (Value, Option<usize>, bool)> {
    (
        prop::collection::vec(envelope_case(), 1..4),
        prop_oneof![3 => 4.0f64..10.0, 1 => positive_extreme()],
        envelope_design(),
        prop::option::weighted(0.5, schedule_section()),
        prop::option::weighted(
            0.2,
            prop_oneof![4 => 1usize..3, 1 => Just(0), 1 => Just(10_000)],
        ),
        mutation(),
        (
            any::<usize>(),
            prop::bool::weighted(0.1),
            requirements(),
            time_response(),
        ),
    )
        .prop_map(
            |(cases, cap, design, schedule, workers, m, (at, robust, req, tr))| {
                let mut job =
                    json!({"cases": cases, "limits": {"bandwidth_cap": cap}, "design": design});
                if let Some(r) = req {
                    job["requirements"] = r;
                }
                if let Some(t) = tr {
                    job["time_response"] = t;
                }
                if let Some(w) = workers {
                    job["workers"] = json!(w);
                }
                if robust {
                    job["robust"] = json!(true);
                }
                let scheduled = schedule.is_some() || robust;
                if let Some(s) = schedule {
                    job["schedule"] = s;
                }
                let inside_a_case = !scheduled
                    && mutated_path(&job, &m).is_some_and(|p| p.len() >= 3 && p[0] == "cases");
                // The sentinel goes in after the mutation: it is never edited.
                let mut job = mutate(job, &m);
                let sentinel = match job.get_mut("cases").and_then(Value::as_array_mut) {
                    Some(cases) if !scheduled => {
                        let (plant, controller) = sentinel_case();
                        let i = at % (cases.len() + 1);
                        cases.insert(
                            i,
                            json!({"name": "sentinel", "plant": plant, "controller": controller}),
                        );
                        Some(i)
                    }
                    _ => None,
                };
                (job, sentinel, inside_a_case)
            },
        )
}

/// The index `i` of every `cases[i]` that `text` names.
fn named_cases(text: &str) -> Vec<usize> {
    text.match_indices("cases[")
        .filter_map(|(at, m)| {
            let rest = &text[at + m.len()..];
            rest[..rest.find(']')?].parse().ok()
        })
        .collect()
}

/// A case's own error names no other case.
fn check_case_errors(cases: &[Value], what: &str) -> Result<(), TestCaseError> {
    for (i, c) in cases.iter().enumerate() {
        prop_assert_eq!(c["index"].as_u64(), Some(i as u64), "{}: order", what);
        // The reply writes every field, `error` empty when there is none.
        if let Some(e) = c.get("error").and_then(Value::as_str) {
            prop_assert!(
                named_cases(e).iter().all(|&k| k == i),
                "{}: case {}'s error names another case: {}",
                what,
                i,
                e
            );
        }
    }
    Ok(())
}

/// An envelope job as `waterbed envelope -` runs it.
fn run_envelope_json(
    job: Value,
    sentinel: Option<usize>,
    inside_a_case: bool,
) -> Result<(), TestCaseError> {
    let text = job.to_string();
    log_case(&text);
    let what = format!("envelope {text:.2000}");
    let out = guarded(&what, move || -> Result<Value, waterbed::cli::CliError> {
        let job: waterbed::job::EnvelopeJob = waterbed::cli::parse_job(&text, "-")?;
        let control = waterbed::design::RunControl::new();
        waterbed::cli::reply::envelope(&waterbed::job::run_envelope_job(&job, &control)?)
    })?;
    let report = match out {
        Ok(r) => r,
        Err(e) if e.code == 2 => {
            // An edit inside one case of an independent envelope costs that
            // case only (its result carries the error): the job may fail
            // for its own fields only.
            prop_assert!(
                !inside_a_case || named_cases(&e.message).is_empty(),
                "{what}: an edit inside a case failed the whole job: {}",
                e.message
            );
            let roots = [
                "cases",
                "limits",
                "design",
                "schedule",
                "workers",
                "requirements",
                "time_response",
                "-",
            ];
            prop_assert!(
                names_a_field(&e.message, &roots),
                "{what}: error names no field: {}",
                e.message
            );
            let n = job["cases"].as_array().map_or(0, Vec::len);
            prop_assert!(
                named_cases(&e.message).iter().all(|&k| k < n),
                "{what}: error names a case that is not there: {}",
                e.message
            );
            return Ok(());
        }
        Err(e) => {
            return Err(TestCaseError::fail(format!(
                "{what}: exit code {} ({}) on generated input",
                e.code, e.message
            )))
        }
    };
    check_report(&report, "").map_err(|e| TestCaseError::fail(format!("{what}: {e}")))?;
    let cases = report["cases"].as_array().cloned().unwrap_or_default();
    prop_assert_eq!(
        Some(cases.len()),
        job["cases"].as_array().map(Vec::len),
        "{}: one result per case",
        &what
    );
    check_case_errors(&cases, &what)?;
    // A mutation may have set `schedule` to null: no law then.
    let scheduled = job.get("schedule").is_some_and(|s| !s.is_null())
        || job.get("robust") == Some(&Value::Bool(true));
    prop_assert_eq!(
        report["summary"].get("schedule").is_some(),
        scheduled,
        "{}: the law iff scheduled",
        &what
    );
    if let Some(s) = sentinel.and_then(|i| cases.get(i)) {
        check_sentinel(&what, s["closed_loop_stable"].as_bool(), s["ms"].as_f64())?;
    }
    Ok(())
}

#[test]
fn fuzz_envelope_json_jobs() {
    fuzz(
        "envelope JSON",
        6,
        envelope_job(),
        |(job, sentinel, inside_a_case)| run_envelope_json(job, sentinel, inside_a_case),
    );
}

/// The demo family's plant in the proto: actuator and short period.
fn pb_demo_plant(m_alpha: f64) -> pb::Loop {
    use pb::block::Kind;
    let blocks = vec![
        Kind::Tf(pb::Tf {
            num: vec![20.2],
            den: vec![1.0, 20.2],
        }),
        Kind::ShortPeriod(pb::ShortPeriod {
            z_alpha: -1.2,
            m_alpha,
            m_q: -1.0,
            z_delta: -0.15,
            m_delta: 25.0,
            ..Default::default()
        }),
    ];
    pb::Loop {
        blocks: blocks
            .into_iter()
            .map(|k| pb::Block { kind: Some(k) })
            .collect(),
    }
}

/// The sentinel case in the proto (see [`sentinel_case`]).
fn pb_sentinel() -> pb::EnvelopeCase {
    pb::EnvelopeCase {
        name: "sentinel".into(),
        plant: Some(pb_demo_plant(18.0)),
        controller: Some(pb::Loop {
            blocks: vec![pb::Block {
                kind: Some(pb::block::Kind::Tf(pb::Tf {
                    num: vec![0.18, 1.9],
                    den: vec![1.0, 0.0],
                })),
            }],
        }),
        schedule: Default::default(),
    }
}

/// A number the proto can carry and JSON cannot: NaN and ±∞ too.
fn pb_number() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => schedule_value(),
        1 => prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -0.0]),
    ]
}

fn pb_envelope_case() -> impl Strategy<Value = pb::EnvelopeCase> {
    (
        prop_oneof![8 => (4.0f64..30.0).prop_map(|m| Some(pb_demo_plant(m))), 1 => pb_loop()],
        prop::option::weighted(0.05, pb_loop()),
        prop::collection::vec(prop::option::weighted(0.95, pb_number()), VARIABLES.len()),
        "[a-z]{0,6}",
    )
        .prop_map(|(plant, controller, values, name)| pb::EnvelopeCase {
            name,
            plant,
            controller: controller.flatten(),
            schedule: VARIABLES
                .iter()
                .zip(values)
                .filter_map(|(k, v)| Some(((*k).to_string(), v?)))
                .collect(),
        })
}

fn pb_schedule() -> impl Strategy<Value = pb::ScheduleSpec> {
    let names = || {
        prop_oneof![
            9 => prop::sample::subsequence(VARIABLES.to_vec(), 1..=2),
            1 => prop::sample::subsequence(vec!["qbar", "qbar", ""], 0..=2),
        ]
    };
    let list = prop_oneof![
        3 => breakpoint_list(),
        1 => prop::collection::vec(pb_number(), 0..4),
    ];
    (
        names(),
        prop_oneof![6 => 0u32..5, 1 => Just(5u32), 1 => Just(u32::MAX)],
        prop::option::weighted(0.15, names()),
        prop::collection::vec(list, 2),
        basis_choice(),
        lead_regions(),
        prop::option::weighted(0.3, prop::option::of(pb_number())),
    )
        .prop_map(
            |(variables, degree, others, lists, (poly, table), regions, smooth)| {
                let keys = others.unwrap_or_else(|| variables.clone());
                let breakpoints = keys
                    .iter()
                    .zip(lists)
                    .map(|(k, values)| ((*k).to_string(), pb::Breakpoints { values }))
                    .collect();
                pb::ScheduleSpec {
                    variables: variables.into_iter().map(String::from).collect(),
                    polynomial_degree: poly.then_some(degree),
                    breakpoints: if table {
                        breakpoints
                    } else {
                        Default::default()
                    },
                    lead_regions: regions
                        .into_iter()
                        .flatten()
                        .map(|(k, values)| (k.to_string(), pb::Breakpoints { values }))
                        .collect(),
                    smoothness: smooth.map(|ms_tolerance| pb::SmoothnessSpec { ms_tolerance }),
                }
            },
        )
}

/// An Envelope request: 1 to 4 cases, scheduled about half the time, the
/// sentinel in an independent one. Returns the request and the sentinel's
/// index.
fn pb_envelope() -> impl Strategy<Value = (pb::EnvelopeRequest, Option<usize>)> {
    (
        prop::collection::vec(pb_envelope_case(), 1..4),
        prop_oneof![3 => 4.0f64..10.0, 1 => positive_extreme()],
        prop_oneof![9 => 1i32..5, 1 => prop::sample::select(vec![0, 5, -1, i32::MAX])],
        prop_oneof![3 => 0.5f64..2.0, 1 => positive_extreme()],
        1u32..4,
        prop::option::weighted(0.5, pb_schedule()),
        (
            any::<usize>(),
            prop::bool::weighted(0.1),
            prop::sample::select(vec!["", "", "", "qbar", "mach", "nope"]),
            pb_time_response(),
        ),
    )
        .prop_map(
            |(mut cases, cap, structure, w1, iters, schedule, (at, robust, over, tr))| {
                let sentinel = (schedule.is_none() && !robust).then(|| {
                    let i = at % (cases.len() + 1);
                    cases.insert(i, pb_sentinel());
                    i
                });
                let request = pb::EnvelopeRequest {
                    cases,
                    limits: Some(pb::DesignLimits {
                        bandwidth_cap: cap,
                        ..Default::default()
                    }),
                    design: Some(pb::DesignSection {
                        controller: Some(pb::ControllerSpec {
                            structure,
                            ..Default::default()
                        }),
                        omega_1: w1,
                        optimizer: Some(pb::OptimizerSpec {
                            max_iters: Some(iters),
                            multistart: Some(1),
                            ..Default::default()
                        }),
                        ..Default::default()
                    }),
                    plots: false,
                    schedule,
                    gains_over: over.to_string(),
                    robust,
                    requirements: None,
                    time_response: tr,
                };
                (request, sentinel)
            },
        )
}

/// The events of an Envelope stream, or the status that refused it or
/// ended it.
fn envelope_events(
    req: pb::EnvelopeRequest,
) -> Result<Vec<pb::envelope_response::Event>, tonic::Status> {
    runtime().block_on(async move {
        let mut stream = service()
            .envelope(tonic::Request::new(req))
            .await?
            .into_inner();
        let mut events = Vec::new();
        while let Some(item) = tokio_stream::StreamExt::next(&mut stream).await {
            events.extend(item?.event);
        }
        Ok(events)
    })
}

/// A streamed case's numbers as [`check_report`] has them: finite, but
/// M_s, M_t and Stein's estimate may be +∞ (a marginal or improper loop).
fn check_pb_case(c: &pb::CaseResult) -> Result<(), String> {
    let mut finite = vec![("elapsed_ms", Some(c.elapsed_ms)), ("p_u", c.p_u)];
    finite.extend([
        ("gain_margin_upper_db", c.gain_margin_upper_db),
        ("gain_margin_lower_db", c.gain_margin_lower_db),
        ("phase_margin_deg", c.phase_margin_deg),
    ]);
    if let Some(k) = &c.controller {
        finite.extend([("controller.kp", Some(k.kp)), ("controller.ki", Some(k.ki))]);
        finite.extend([
            ("controller.kd", k.kd),
            ("controller.lead_zero", k.lead_zero),
        ]);
        finite.push(("controller.lead_pole", k.lead_pole));
    }
    let unbounded = [("ms", c.ms), ("mt", c.mt), ("stein_ms", c.stein_ms)];
    let bad = finite
        .iter()
        .find(|(_, x)| x.is_some_and(|x| !x.is_finite()))
        .or_else(|| {
            unbounded
                .iter()
                .find(|(_, x)| x.is_some_and(|x| x.is_nan() || x == f64::NEG_INFINITY))
        });
    match bad {
        Some((k, x)) => Err(format!("case {}: {k} = {x:?}", c.index)),
        None => Ok(()),
    }
}

/// The law and the fit of a summary: every number finite.
fn check_pb_summary(s: &pb::EnvelopeSummary) -> Result<(), String> {
    let mut xs = vec![("elapsed_ms", s.elapsed_ms)];
    if let Some(l) = &s.schedule {
        xs.extend([("worst_ms", l.worst_ms), ("ms_bound", l.ms_bound)]);
        xs.extend(l.lead_zero.map(|x| ("lead_zero", x)));
        xs.extend(l.lead_pole.map(|x| ("lead_pole", x)));
        for e in &l.table {
            xs.extend(e.gains.iter().chain(&e.at).map(|&x| ("table", x)));
        }
        xs.extend(
            l.centre
                .iter()
                .chain(&l.half_range)
                .map(|&x| ("normalisation", x)),
        );
    }
    if let Some(f) = &s.fit {
        for line in [&f.mean, &f.lower, &f.upper].into_iter().flatten() {
            xs.extend([("fit.a", line.a), ("fit.b", line.b)]);
        }
    }
    match xs.iter().find(|(_, x)| !x.is_finite()) {
        Some((k, x)) => Err(format!("summary {k} = {x}")),
        None => Ok(()),
    }
}

/// A finished Envelope stream: progress (scheduled only) before any case,
/// one result per case, the summary last; the sentinel as analysed alone.
fn check_envelope_stream(
    what: &str,
    req_cases: usize,
    scheduled: bool,
    sentinel: Option<usize>,
    events: &[pb::envelope_response::Event],
) -> Result<(), TestCaseError> {
    use pb::envelope_response::Event;
    let fail = |e: String| TestCaseError::fail(format!("{what}: {e}"));
    let Some((Event::Summary(summary), rest)) = events.split_last() else {
        return Err(fail("the stream ended without the summary".into()));
    };
    let mut cases: Vec<Option<&pb::CaseResult>> = vec![None; req_cases];
    for e in rest {
        match e {
            Event::Progress(p) => {
                prop_assert!(scheduled, "{}: progress of an independent envelope", what);
                prop_assert!(
                    cases.iter().all(Option::is_none),
                    "{}: progress after a case",
                    what
                );
                prop_assert!(
                    p.ms.is_none_or(f64::is_finite),
                    "{}: progress M_s {:?}",
                    what,
                    p.ms
                );
            }
            Event::Case(c) => {
                check_pb_case(c).map_err(fail)?;
                let slot = cases.get_mut(c.index as usize);
                prop_assert!(
                    slot.as_ref().is_some_and(|s| s.is_none()),
                    "{}: case {} again or out of range",
                    what,
                    c.index
                );
                if let Some(s) = slot {
                    *s = Some(c);
                }
                prop_assert!(
                    named_cases(&c.error).iter().all(|&k| k == c.index as usize),
                    "{}: case {}'s error names another case: {}",
                    what,
                    c.index,
                    c.error
                );
            }
            Event::Summary(_) => return Err(fail("two summaries".into())),
        }
    }
    prop_assert!(
        cases.iter().all(Option::is_some),
        "{}: a case is missing",
        what
    );
    prop_assert_eq!(
        summary.schedule.is_some(),
        scheduled,
        "{}: the law iff scheduled",
        what
    );
    check_pb_summary(summary).map_err(fail)?;
    if let Some(s) = sentinel.and_then(|i| cases[i]) {
        check_sentinel(what, s.closed_loop_stable, s.ms)?;
    }
    Ok(())
}

fn send_envelope(req: pb::EnvelopeRequest, sentinel: Option<usize>) -> Result<(), TestCaseError> {
    let what: String = format!("Envelope {req:?}").chars().take(2000).collect();
    log_case(&what);
    let (n, scheduled) = (req.cases.len(), req.schedule.is_some() || req.robust);
    let out = guarded(&what, move || envelope_events(req))?;
    match out {
        Ok(events) => check_envelope_stream(&what, n, scheduled, sentinel, &events),
        Err(s) => {
            prop_assert!(
                named_cases(s.message()).iter().all(|&k| k < n),
                "{}: status names a case that is not there: {}",
                what,
                s.message()
            );
            // Cases of independent designs cost themselves only: a bad
            // case is a result with its error, never a failed call.
            prop_assert!(
                scheduled || named_cases(s.message()).is_empty(),
                "{}: one case failed the whole call: {}",
                what,
                s.message()
            );
            check_status(&what, &s)
        }
    }
}

#[test]
fn fuzz_proto_envelope_requests() {
    fuzz("proto Envelope", 6, pb_envelope(), |(req, sentinel)| {
        send_envelope(req, sentinel)
    });
}

//! `waterbed bench-optimizers` and the `BenchOptimizers` RPC (issue 13,
//! part 4) on the two-problem `smoke` suite: every score is recomputed
//! from the reported runs (best known = the smallest M over the methods,
//! time and evaluations to target from each run's running minimum, the
//! ratios, the profile's ρ), the JSON has the reply dialect's shape, bad
//! input exits 2 naming `suite`, `--plot` writes a well-formed SVG, and the
//! RPC streams every run before the summary with the job runner's best
//! known values.

use std::net::SocketAddr;
use std::process::{Command, Output};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use serde_json::Value;
use tokio::net::TcpListener;
use tokio_stream::StreamExt;
use tonic::transport::Channel;
use tonic::Code;

use waterbed::design::RunControl;
use waterbed::job::{bench_methods, bench_suite, run_bench, BenchJob, TARGET_TOLERANCE};
use waterbed::service::pb::waterbed_service_client::WaterbedServiceClient;
use waterbed::service::{json::reply_to_json, pb, serve_with_shutdown};

const SUITE: &str = "smoke";

fn waterbed(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_waterbed"))
        .args(args)
        .output()
        .expect("binary runs")
}

fn f(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is a number in {v}"))
}

fn u(v: &Value, key: &str) -> u64 {
    v[key]
        .as_u64()
        .unwrap_or_else(|| panic!("{key} is a count in {v}"))
}

fn s<'a>(v: &'a Value, key: &str) -> &'a str {
    v[key]
        .as_str()
        .unwrap_or_else(|| panic!("{key} is a string in {v}"))
}

fn arr<'a>(v: &'a Value, key: &str) -> &'a Vec<Value> {
    v[key]
        .as_array()
        .unwrap_or_else(|| panic!("{key} is an array in {v}"))
}

/// No `null` anywhere, every key snake_case.
fn check_shape(v: &Value, path: &str) {
    match v {
        Value::Null => panic!("null at {path}"),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .for_each(|(i, x)| check_shape(x, &format!("{path}[{i}]"))),
        Value::Object(o) => {
            for (k, x) in o {
                assert!(
                    k.chars()
                        .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_'),
                    "{path}.{k}: not snake_case"
                );
                check_shape(x, &format!("{path}.{k}"));
            }
        }
        _ => {}
    }
}

/// Time (ms) and evaluations to `target` recomputed from a reported run:
/// none when its final M is above; else the first running-minimum point
/// at or under it, or the whole design.
fn to_target(run: &Value, target: f64) -> Option<(f64, u64)> {
    if f(run, "ms_bound") > target {
        return None;
    }
    let hit = arr(run, "best_so_far")
        .iter()
        .find(|b| f(b, "ms") <= target)
        .map(|b| (f(b, "elapsed_ms"), u(b, "evaluation")));
    Some(hit.unwrap_or((f(run, "time_ms"), u(run, "evaluations"))))
}

/// The running minimum of a run really is one: improving, in evaluation
/// and time order, within the run's evaluations and time.
fn check_running_minimum(run: &Value) {
    let pts = arr(run, "best_so_far");
    assert!(!pts.is_empty(), "no stable evaluation in {run}");
    for w in pts.windows(2) {
        assert!(f(&w[1], "ms") < f(&w[0], "ms"), "{run}");
        assert!(u(&w[1], "evaluation") > u(&w[0], "evaluation"), "{run}");
        assert!(f(&w[1], "elapsed_ms") >= f(&w[0], "elapsed_ms"), "{run}");
    }
    let last = &pts[pts.len() - 1];
    assert!(u(last, "evaluation") <= u(run, "evaluations"));
    assert!(f(last, "elapsed_ms") <= f(run, "time_ms"));
}

/// One problem's scores against its runs.
fn check_problem(p: &Value, runs: &[&Value], methods: &[&str]) {
    let best = runs
        .iter()
        .map(|r| f(r, "ms_bound"))
        .fold(f64::INFINITY, f64::min);
    assert_eq!(f(p, "best_known"), best, "best known = min over methods");
    assert_eq!(f(p, "target"), best * (1.0 + TARGET_TOLERANCE));
    let scores = arr(p, "methods");
    assert_eq!(scores.len(), methods.len());
    let hits: Vec<Option<(f64, u64)>> = runs.iter().map(|r| to_target(r, f(p, "target"))).collect();
    let fastest = hits
        .iter()
        .flatten()
        .map(|h| h.0)
        .fold(f64::INFINITY, f64::min);
    assert!(fastest.is_finite(), "the best method reaches its own value");
    for ((m, r), hit) in scores.iter().zip(runs).zip(&hits) {
        assert_eq!(s(m, "method"), s(r, "method"));
        assert_eq!(f(m, "ms_bound"), f(r, "ms_bound"));
        assert!(
            f(m, "gap") >= 0.0 && (f(m, "gap") - (f(r, "ms_bound") / best - 1.0)).abs() < 1e-15
        );
        assert_eq!(m["within_target"].as_bool(), Some(hit.is_some()));
        match hit {
            Some((t, e)) => {
                assert_eq!(f(m, "time_to_target_ms"), *t);
                assert_eq!(u(m, "evaluations_to_target"), *e);
                let ratio = f(m, "ratio");
                assert!(ratio >= 1.0, "ratio {ratio} < 1");
                let expect = t.max(1e-3) / fastest.max(1e-3);
                assert!(
                    (ratio - expect).abs() <= 1e-12 * expect,
                    "{ratio} vs {expect}"
                );
                assert!(*t <= f(r, "time_ms") && *e <= u(r, "evaluations"));
            }
            None => {
                for key in ["time_to_target_ms", "evaluations_to_target", "ratio"] {
                    assert!(m.get(key).is_none(), "{key} given for a failed target");
                }
            }
        }
    }
}

/// The profile against the problems' ratios.
fn check_profile(profile: &Value, problems: &[Value], methods: &[&str]) {
    let tau: Vec<f64> = arr(profile, "tau")
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    assert_eq!(tau[0], 1.0);
    assert!(tau.windows(2).all(|w| w[0] < w[1]), "τ increasing: {tau:?}");
    let n = problems.len() as f64;
    assert_eq!(u(profile, "problems"), problems.len() as u64);
    let curves = arr(profile, "curves");
    assert_eq!(curves.len(), methods.len());
    let mut win_total = 0.0;
    for (c, m) in curves.iter().zip(methods) {
        assert_eq!(s(c, "method"), *m);
        let ratios: Vec<Option<f64>> = problems
            .iter()
            .map(|p| {
                let sc = arr(p, "methods").iter().find(|x| s(x, "method") == *m);
                sc.and_then(|x| x["ratio"].as_f64())
            })
            .collect();
        let rho: Vec<f64> = arr(c, "rho").iter().filter_map(Value::as_f64).collect();
        assert_eq!(rho.len(), tau.len());
        assert!(
            rho.windows(2).all(|w| w[0] <= w[1]),
            "ρ nondecreasing: {rho:?}"
        );
        for (&t, &r) in tau.iter().zip(&rho) {
            assert!((0.0..=1.0).contains(&r));
            let expect = ratios.iter().flatten().filter(|&&x| x <= t).count() as f64 / n;
            assert_eq!(r, expect, "ρ_{m}({t})");
        }
        let wins = ratios.iter().flatten().filter(|&&x| x == 1.0).count() as f64 / n;
        assert_eq!(f(c, "wins"), wins);
        assert_eq!(rho[0], wins, "ρ(1) is the share of wins");
        assert_eq!(f(c, "solved"), ratios.iter().flatten().count() as f64 / n);
        win_total += wins;
    }
    // Every problem has a winner (ties count for each).
    assert!(win_total >= 1.0 - 1e-12, "wins add up to {win_total}");
}

/// Every reported number of a bench report (`{"runs", "summary"}`)
/// recomputed from its runs.
fn check_report(v: &Value) {
    check_shape(v, "$");
    let methods: Vec<&str> = bench_methods().iter().map(|m| m.name).collect();
    let problems = bench_suite(SUITE).expect("suite");
    let runs = arr(v, "runs");
    assert_eq!(runs.len(), problems.len() * methods.len());
    runs.iter().for_each(check_running_minimum);
    let summary = &v["summary"];
    assert_eq!(s(summary, "suite"), SUITE);
    assert_eq!(f(summary, "tolerance"), TARGET_TOLERANCE);
    let scored = arr(summary, "problems");
    assert_eq!(scored.len(), problems.len());
    for (i, (p, problem)) in scored.iter().zip(&problems).enumerate() {
        assert_eq!(s(p, "name"), problem.name);
        let mine: Vec<&Value> = runs
            .iter()
            .filter(|r| u(r, "problem_index") == i as u64)
            .collect();
        check_problem(p, &mine, &methods);
    }
    check_profile(&summary["profile"], scored, &methods);
    let default_ok = scored.iter().all(|p| {
        arr(p, "methods")
            .iter()
            .any(|m| s(m, "method") == "nelder_mead" && m["within_target"] == Value::Bool(true))
    });
    assert_eq!(summary["default_within_target"].as_bool(), Some(default_ok));
    assert!(s(summary, "summary").contains(if default_ok { "yes" } else { "no" }));
}

#[test]
fn cli_report_recomputes_and_plots_the_profile() {
    let dir = std::env::temp_dir().join(format!("waterbed-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_string_lossy().into_owned();
    let out = waterbed(&[
        "bench-optimizers",
        "--suite",
        SUITE,
        "--quiet",
        "--plot",
        &d,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    check_report(&v);
    let svg = std::fs::read_to_string(dir.join("performance_profile.svg")).expect("figure");
    let doc = roxmltree::Document::parse(&svg).expect("SVG is well-formed XML");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    // One step curve per method at least.
    let lines = doc
        .descendants()
        .filter(|n| n.has_tag_name("polyline"))
        .count();
    assert!(lines >= bench_methods().len(), "{lines} polylines");
    assert!(String::from_utf8_lossy(&out.stderr).contains("performance_profile.svg"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unknown_suite_exits_2_naming_suite() {
    let out = waterbed(&["bench-optimizers", "--suite", "bogus"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("suite") && err.contains("bogus"), "{err}");
    for name in waterbed::job::SUITES {
        assert!(err.contains(name), "{err} lists {name}");
    }
    assert!(out.stdout.is_empty());
}

#[test]
fn a_cancelled_bench_stops_before_any_design() {
    let flag = Arc::new(AtomicBool::new(true));
    let control = RunControl::new().with_cancel(flag);
    let mut seen = 0;
    let job = BenchJob {
        suite: Some(SUITE.into()),
    };
    let e = run_bench(&job, &control, |_| seen += 1).unwrap_err();
    assert!(matches!(e, waterbed::Error::Cancelled { .. }), "{e}");
    assert_eq!(seen, 0);
}

async fn start() -> (SocketAddr, tokio::sync::oneshot::Sender<()>) {
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("address");
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        serve_with_shutdown(listener, async {
            let _ = rx.await;
        })
        .await
        .expect("server runs");
    });
    (addr, tx)
}

async fn client(addr: SocketAddr) -> WaterbedServiceClient<Channel> {
    let ch = Channel::from_shared(format!("http://{addr}"))
        .expect("uri")
        .connect()
        .await
        .expect("connect");
    WaterbedServiceClient::new(ch)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rpc_streams_each_run_then_the_summary_of_the_job_runner() {
    use pb::bench_optimizers_response::Event;
    let (addr, _stop) = start().await;
    let mut c = client(addr).await;
    let e = c
        .bench_optimizers(pb::BenchOptimizersRequest {
            suite: "bogus".into(),
            plots: false,
        })
        .await
        .expect_err("unknown suite");
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("suite"), "{}", e.message());

    let mut stream = c
        .bench_optimizers(pb::BenchOptimizersRequest {
            suite: SUITE.into(),
            plots: true,
        })
        .await
        .expect("stream")
        .into_inner();
    let mut runs = Vec::new();
    let mut summary = None;
    while let Some(m) = stream.next().await {
        match m.expect("event").event {
            Some(Event::Run(r)) => {
                assert!(summary.is_none(), "a run after the summary");
                runs.push(r);
            }
            Some(Event::Summary(s)) => summary = Some(s),
            None => panic!("empty event"),
        }
    }
    let summary = summary.expect("summary last");
    assert_eq!(summary.figures.len(), 1, "{:?}", summary.warnings);
    assert_eq!(summary.figures[0].name, "performance_profile");
    // The streamed runs and the summary are a report like the CLI's.
    let runs_json: Vec<Value> = runs
        .iter()
        .map(|r| reply_to_json("BenchRun", r).expect("json"))
        .collect();
    let mut summary_json = reply_to_json("BenchSummary", &summary).expect("json");
    if let Value::Object(o) = &mut summary_json {
        o.remove("figures");
    }
    check_report(&serde_json::json!({"runs": runs_json, "summary": summary_json}));

    // The job runner in-process: the same best known values (the designs
    // are deterministic; only the times differ).
    let job = BenchJob {
        suite: Some(SUITE.into()),
    };
    let local = tokio::task::spawn_blocking(move || run_bench(&job, &RunControl::new(), |_| {}))
        .await
        .expect("joined")
        .expect("bench runs");
    assert_eq!(local.problems.len(), summary.problems.len());
    for (a, b) in local.problems.iter().zip(&summary.problems) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.best_known, b.best_known, "{}", a.name);
        assert_eq!(a.best_method, b.best_method, "{}", a.name);
        for (x, y) in a.methods.iter().zip(&b.methods) {
            assert_eq!(
                (x.ms_bound, x.evaluations),
                (y.ms_bound, u64::from(y.evaluations))
            );
        }
    }
}

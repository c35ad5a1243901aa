//! One reply dialect, whichever door: for every example job of the docs,
//! the report the `waterbed` CLI prints equals, field by field and value by
//! value, the service's reply to the same file sent as a request (read in
//! protobuf's JSON mapping, as grpcurl `-d @` sends it) and written back in
//! that mapping as grpcurl `-emit-defaults` and Python's
//! `json_format.MessageToDict(always_print_fields_with_no_presence=True)`
//! print it (`waterbed::service::json::reply_to_json`). Wall times differ
//! run to run and are left out; the design report's `trace` is the one
//! field only the CLI carries.
//!
//! The shape itself is checked too: snake_case names, enums by name,
//! complex numbers as `{"re", "im"}`, never a `null`.

use std::path::Path;
use std::process::Command;

use serde_json::Value;
use tokio_stream::StreamExt;
use tonic::Request;
use waterbed::service::json::{reply_to_json, request_from_json};
use waterbed::service::pb;
use waterbed::service::pb::waterbed_service_server::WaterbedService as _;
use waterbed::service::WaterbedService;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Fields whose value is a wall time.
const TIMES: [&str; 3] = ["elapsed_ms", "socp_ms", "stability_ms"];

fn cli(args: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_waterbed"))
        .args(args)
        .current_dir(ROOT)
        .output()
        .expect("run waterbed");
    assert!(
        out.status.success(),
        "waterbed {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("CLI report is JSON")
}

fn request<M: prost::Message + Default>(name: &str, file: &str) -> M {
    let text = std::fs::read_to_string(Path::new(ROOT).join(file)).expect("example file");
    request_from_json(name, &text).unwrap_or_else(|e| panic!("{file}: {e}"))
}

fn json<M: prost::Message>(name: &str, msg: &M) -> Value {
    reply_to_json(name, msg).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn ok<T>(r: Result<tonic::Response<T>, tonic::Status>, what: &str) -> T {
    r.unwrap_or_else(|e| panic!("{what}: {e:?}")).into_inner()
}

/// Every stream item, in order.
async fn all<S, T>(mut s: S, what: &str) -> Vec<T>
where
    S: tokio_stream::Stream<Item = Result<T, tonic::Status>> + Unpin,
{
    let mut items = Vec::new();
    while let Some(item) = s.next().await {
        items.push(item.unwrap_or_else(|e| panic!("{what}: {e:?}")));
    }
    items
}

/// `v` without its wall times.
fn timeless(mut v: Value) -> Value {
    fn strip(v: &mut Value) {
        match v {
            Value::Object(o) => {
                o.retain(|k, _| !TIMES.contains(&k.as_str()));
                o.values_mut().for_each(strip);
            }
            Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    strip(&mut v);
    v
}

/// The mapping's shape: no `null`, snake_case keys, complex numbers as
/// objects, enum fields by name.
fn check_shape(v: &Value, path: &str, bad: &mut Vec<String>) {
    const ENUMS: [(&str, &str); 6] = [
        ("stability_method", "STABILITY_METHOD_"),
        ("side", "MARGIN_SIDE_"),
        ("structure", "STRUCTURE_"),
        ("mode", "CASE_MODE_"),
        ("objective", "OBJECTIVE_"),
        ("outer", "OUTER_METHOD_"),
    ];
    const COMPLEX: [&str; 4] = [
        "open_loop_unstable_poles",
        "closed_loop_poles",
        "rhp_zeros",
        "rhp_poles",
    ];
    match v {
        Value::Null => bad.push(format!("null at {path}")),
        Value::Array(a) => {
            let last = path.rsplit('.').next().unwrap_or("");
            for (i, x) in a.iter().enumerate() {
                if COMPLEX.contains(&last) && !(x.get("re").is_some() && x.get("im").is_some()) {
                    bad.push(format!("{path}[{i}] is not {{re, im}}: {x}"));
                }
                check_shape(x, &format!("{path}[{i}]"), bad);
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                if k.chars().any(|c| c.is_ascii_uppercase()) {
                    bad.push(format!("{path}.{k}: not snake_case"));
                }
                if let Some((_, prefix)) = ENUMS.iter().find(|(name, _)| name == k) {
                    if !x.as_str().is_some_and(|s| s.starts_with(prefix)) {
                        bad.push(format!("{path}.{k} = {x}: not an enum name {prefix}*"));
                    }
                }
                check_shape(x, &format!("{path}.{k}"), bad);
            }
        }
        _ => {}
    }
}

/// The CLI's report and the service's reply agree exactly (wall times
/// aside), and have the mapping's shape.
fn same(what: &str, cli: Value, service: Value) -> usize {
    let mut bad = Vec::new();
    check_shape(&cli, what, &mut bad);
    assert!(bad.is_empty(), "{what}: {bad:#?}");
    let (cli, service) = (timeless(cli), timeless(service));
    assert!(
        cli == service,
        "{what}: the CLI's report and the service's reply differ\nCLI:     {cli:.3000}\nservice: {service:.3000}"
    );
    1
}

#[test]
fn the_cli_report_is_the_service_reply() {
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let s = WaterbedService::default();
    let mut n = 0;
    rt.block_on(async {
        for file in [
            "docs/examples/analyze.json",
            "docs/examples/grpc/analyze.json",
        ] {
            let r: pb::AnalyzeRequest = request("AnalyzeRequest", file);
            let reply = ok(s.analyze(Request::new(r)).await, file);
            n += same(
                file,
                cli(&["analyze", file]),
                json("AnalyzeResponse", &reply),
            );
        }
        for file in [
            "docs/examples/design.json",
            "docs/examples/grpc/design.json",
        ] {
            let r: pb::DesignRequest = request("DesignRequest", file);
            let reply = ok(s.design(Request::new(r.clone())).await, file);
            let mut report = cli(&["design", file]);
            let trace = report
                .as_object_mut()
                .and_then(|o| o.remove("trace"))
                .and_then(|t| t.as_array().map(Vec::len));
            assert!(trace.is_some_and(|n| n > 0), "{file}: no trace");
            n += same(file, report.clone(), json("DesignResponse", &reply));
            // The streamed design ends with the same report.
            let events = all(
                ok(
                    s.design_stream(Request::new(pb::DesignStreamRequest::from(r)))
                        .await,
                    file,
                ),
                file,
            )
            .await;
            let last = events.last().and_then(|e| match &e.event {
                Some(pb::design_stream_response::Event::Report(r)) => Some(r.clone()),
                _ => None,
            });
            let last = last.unwrap_or_else(|| panic!("{file}: stream without a report"));
            n += same(file, report, json("DesignResponse", &last));
        }
        let file = "docs/examples/grpc/fit_cloud.json";
        let r: pb::FitCloudRequest = request("FitCloudRequest", file);
        let reply = ok(s.fit_cloud(Request::new(r)).await, file);
        n += same(
            file,
            cli(&["limit", "fit-cloud", file]),
            json("FitCloudResponse", &reply),
        );
        let file = "docs/examples/grpc/fit_prototype.json";
        let r: pb::FitPrototypeRequest = request("FitPrototypeRequest", file);
        let reply = ok(s.fit_prototype(Request::new(r)).await, file);
        n += same(
            file,
            cli(&["limit", "fit-prototype", file]),
            json("FitPrototypeResponse", &reply),
        );
        // Limit's floor section is `waterbed limit floor` of the same plant.
        let file = "docs/examples/grpc/limit.json";
        let r: pb::LimitRequest = request("LimitRequest", file);
        let reply = ok(s.limit(Request::new(r)).await, file);
        let floor = reply
            .floor
            .as_ref()
            .expect("Limit with a plant has a floor");
        let text = std::fs::read_to_string(Path::new(ROOT).join(file)).expect("limit.json");
        let job: Value = serde_json::from_str(&text).expect("JSON");
        let dir = std::env::temp_dir().join(format!("waterbed-dialect-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let floor_job = dir.join("floor.json");
        std::fs::write(
            &floor_job,
            serde_json::json!({"plant": job["plant"]}).to_string(),
        )
        .expect("write");
        n += same(
            file,
            cli(&["limit", "floor", &floor_job.to_string_lossy()]),
            json("SensitivityFloor", floor),
        );
        let _ = std::fs::remove_dir_all(&dir);
        let file = "docs/examples/grpc/sweep.json";
        let r: pb::SweepRequest = request("SweepRequest", file);
        let points = all(ok(s.sweep(Request::new(r)).await, file), file).await;
        let points: Vec<Value> = points.iter().map(|p| json("SweepResponse", p)).collect();
        n += same(file, cli(&["sweep", "-q", file]), Value::Array(points));
        let file = "docs/examples/grpc/envelope.json";
        let r: pb::EnvelopeRequest = request("EnvelopeRequest", file);
        let events = all(ok(s.envelope(Request::new(r)).await, file), file).await;
        let mut cases = Vec::new();
        let mut summary = None;
        for e in &events {
            match &e.event {
                Some(pb::envelope_response::Event::Case(c)) => cases.push(c.clone()),
                Some(pb::envelope_response::Event::Summary(s)) => summary = Some(s.clone()),
                Some(pb::envelope_response::Event::Progress(p)) => {
                    panic!("{file}: progress of independent designs: {p:?}")
                }
                None => panic!("{file}: empty event"),
            }
        }
        cases.sort_by_key(|c| c.index);
        let service = serde_json::json!({
            "cases": cases.iter().map(|c| json("CaseResult", c)).collect::<Vec<_>>(),
            "summary": json("EnvelopeSummary", &summary.expect("summary last")),
        });
        n += same(file, cli(&["envelope", "-q", file]), service);
    });
    assert_eq!(n, 11);
}

/// An unbounded M_s is `"Infinity"`, as in the mapping: the CLI writes no
/// `null`.
#[test]
fn an_unbounded_peak_is_infinity_and_never_null() {
    let dir = std::env::temp_dir().join(format!("waterbed-dialect-inf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("marginal.json");
    std::fs::write(
        &file,
        r#"{"loop": {"blocks": [{"tf": {"num": [1], "den": [1, 0, 0]}}]}}"#,
    )
    .expect("write");
    let path = file.to_string_lossy().into_owned();
    let r = cli(&["analyze", &path]);
    assert_eq!(r["ms"], "Infinity", "{r}");
    assert_eq!(r["mt"], "Infinity", "{r}");
    let mut bad = Vec::new();
    check_shape(&r, "marginal", &mut bad);
    assert!(bad.is_empty(), "{bad:#?}");
    let text = std::fs::read_to_string(&file).expect("read");
    let req: pb::AnalyzeRequest = request_from_json("AnalyzeRequest", &text).expect("request");
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let reply = rt.block_on(async {
        ok(
            WaterbedService::default().analyze(Request::new(req)).await,
            "marginal",
        )
    });
    same("marginal", r, json("AnalyzeResponse", &reply));
    let _ = std::fs::remove_dir_all(&dir);
}

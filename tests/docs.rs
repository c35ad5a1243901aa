//! The documentation runs: README.md and docs/*.md are read, and
//!
//! * every JSON block marked `<!-- file: PATH -->` is that file;
//! * every block marked `<!-- output: waterbed ARGS -->` shows what the
//!   command really prints (each shown value equals the report's to the
//!   5 significant digits `scripts/readme_examples.py` writes);
//! * every line of a `sh` block runs verbatim from the repository root
//!   (`waterbed ARGS` and `cargo run --release -- ARGS` as the built binary;
//!   output paths under `target/` and `--plot`/`--out` folders go to a
//!   temporary folder instead, so the committed figures are not rewritten;
//!   `waterbed serve` is started and must accept a connection);
//! * every `grpcurl … -d @ … METHOD < FILE` line of a `grpc` block sends
//!   FILE, parsed with protobuf's JSON mapping (prost-reflect over the
//!   served descriptor set, unknown fields refused as grpcurl does), to
//!   the method of an in-process service, which must answer without error.
//!
//! Blocks tagged `bench` (benchmarks, minutes each) are the only commands
//! not run.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use prost::Message;
use prost_reflect::{DescriptorPool, DynamicMessage};
use serde_json::Value;
use tokio_stream::StreamExt;
use waterbed::service::pb;
use waterbed::service::pb::waterbed_service_server::WaterbedService as _;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// A fenced block: its language tag, its text, and the marker comment on the
/// line just before the fence, if any.
struct Block {
    doc: String,
    lang: String,
    text: String,
    marker: Option<String>,
}

fn docs() -> Vec<PathBuf> {
    let mut files = vec![Path::new(ROOT).join("README.md")];
    let mut more: Vec<PathBuf> = std::fs::read_dir(Path::new(ROOT).join("docs"))
        .expect("docs/")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    more.sort();
    files.extend(more);
    files
}

fn blocks() -> Vec<Block> {
    let mut out = Vec::new();
    for path in docs() {
        let text = std::fs::read_to_string(&path).expect("readable doc");
        let doc = path.file_name().unwrap().to_string_lossy().into_owned();
        let lines: Vec<&str> = text.lines().collect();
        let mut i = 0;
        while i < lines.len() {
            if let Some(lang) = lines[i].strip_prefix("```") {
                let marker = i
                    .checked_sub(1)
                    .map(|j| lines[j].trim())
                    .filter(|l| l.starts_with("<!--") && l.ends_with("-->"))
                    .map(|l| l[4..l.len() - 3].trim().to_string());
                let end = (i + 1..lines.len())
                    .find(|&j| lines[j].starts_with("```"))
                    .unwrap_or_else(|| panic!("{doc}: unclosed block at line {}", i + 1));
                out.push(Block {
                    doc: doc.clone(),
                    lang: lang.trim().to_string(),
                    text: lines[i + 1..end].join("\n"),
                    marker,
                });
                i = end + 1;
            } else {
                i += 1;
            }
        }
    }
    out
}

fn waterbed(args: &[String]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_waterbed"))
        .args(args)
        .current_dir(ROOT)
        .stdin(Stdio::null())
        .output()
        .expect("binary runs")
}

/// The output of a command that must succeed (`what` names it if not).
fn waterbed_ok(args: &[String], what: &str) -> std::process::Output {
    let out = waterbed(args);
    assert!(
        out.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn file_blocks_are_the_files() {
    let mut n = 0;
    for b in blocks() {
        let Some(path) = b.marker.as_deref().and_then(|m| m.strip_prefix("file:")) else {
            continue;
        };
        let path = path.trim();
        let file = std::fs::read_to_string(Path::new(ROOT).join(path))
            .unwrap_or_else(|e| panic!("{}: {path}: {e}", b.doc));
        let shown: Value = serde_json::from_str(&b.text)
            .unwrap_or_else(|e| panic!("{}: block of {path}: {e}", b.doc));
        let real: Value = serde_json::from_str(&file).expect("file is JSON");
        assert_eq!(shown, real, "{}: the block differs from {path}", b.doc);
        n += 1;
    }
    assert!(n >= 5, "only {n} file blocks found");
}

/// Every value of `shown` is in `real`: equal strings, booleans and nulls,
/// numbers equal to the 5 significant digits shown, arrays entry by entry
/// for the entries shown.
fn check_shown(shown: &Value, real: &Value, path: &str, bad: &mut Vec<String>) {
    match (shown, real) {
        (Value::Object(s), Value::Object(r)) => {
            for (k, v) in s {
                match r.get(k) {
                    Some(rv) => check_shown(v, rv, &format!("{path}.{k}"), bad),
                    None => bad.push(format!("{path}.{k}: not in the report")),
                }
            }
        }
        (Value::Array(s), Value::Array(r)) => {
            if s.len() > r.len() {
                bad.push(format!(
                    "{path}: {} entries shown, {} real",
                    s.len(),
                    r.len()
                ));
            }
            for (i, (sv, rv)) in s.iter().zip(r).enumerate() {
                check_shown(sv, rv, &format!("{path}[{i}]"), bad);
            }
        }
        (Value::Number(s), Value::Number(r)) => {
            let (s, r) = (
                s.as_f64().unwrap_or(f64::NAN),
                r.as_f64().unwrap_or(f64::NAN),
            );
            if !((s - r).abs() <= 1e-4 * r.abs().max(s.abs()) || (s - r).abs() <= 1e-9) {
                bad.push(format!("{path}: shown {s}, real {r}"));
            }
        }
        (s, r) if s == r => {}
        (s, r) => bad.push(format!("{path}: shown {s}, real {r}")),
    }
}

#[test]
fn outputs_are_what_their_inputs_give() {
    let mut n = 0;
    let mut bad = Vec::new();
    for b in blocks() {
        let Some(cmd) = b.marker.as_deref().and_then(|m| m.strip_prefix("output:")) else {
            continue;
        };
        let args: Vec<String> = cmd.split_whitespace().skip(1).map(String::from).collect();
        let out = waterbed_ok(&args, &format!("{}: {cmd}", b.doc));
        let real: Value = serde_json::from_slice(&out.stdout).expect("JSON report");
        let shown: Value = serde_json::from_str(&b.text)
            .unwrap_or_else(|e| panic!("{}: output of {cmd}: {e}", b.doc));
        check_shown(&shown, &real, &format!("{}: {cmd}", b.doc), &mut bad);
        n += 1;
    }
    assert!(
        bad.is_empty(),
        "rerun scripts/readme_examples.py:\n{}",
        bad.join("\n")
    );
    assert!(n >= 3, "only {n} output blocks found");
}

/// The arguments of a documented command with its output paths moved into
/// `tmp`, and the file its stdout goes to (`> PATH`), if any.
fn relocated(words: &[&str], tmp: &Path) -> (Vec<String>, Option<PathBuf>) {
    let moved = |w: &str| -> String {
        if w.starts_with("target/") || w == "docs" {
            tmp.join(w).to_string_lossy().into_owned()
        } else {
            w.to_string()
        }
    };
    let (mut args, mut stdout) = (Vec::new(), None);
    let mut it = words.iter();
    while let Some(&w) = it.next() {
        match w {
            ">" => stdout = it.next().map(|p| PathBuf::from(moved(p))),
            "--plot" | "--out" => {
                args.push(w.to_string());
                if let Some(p) = it.next() {
                    args.push(moved(p));
                }
            }
            _ => args.push(moved(w)),
        }
    }
    (args, stdout)
}

fn run_serve(args: &[String], line: &str) {
    let addr = args
        .windows(2)
        .find(|w| w[0] == "--addr")
        .map(|w| w[1].clone())
        .unwrap_or_else(|| panic!("{line}: give --addr"));
    let mut child = Command::new(env!("CARGO_BIN_EXE_waterbed"))
        .args(args)
        .current_dir(ROOT)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("serve starts");
    let t0 = Instant::now();
    let mut up = false;
    while t0.elapsed() < Duration::from_secs(30) && !up {
        up = std::net::TcpStream::connect(&addr).is_ok();
        if child.try_wait().ok().flatten().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
    assert!(up, "{line}: the server did not accept a connection");
}

#[test]
fn sh_commands_run_verbatim() {
    let mut n = 0;
    for b in blocks().into_iter().filter(|b| b.lang == "sh") {
        let tmp = std::env::temp_dir().join(format!("waterbed-docs-{}", std::process::id()));
        std::fs::create_dir_all(tmp.join("target")).expect("temp dir");
        for line in b.text.lines().map(str::trim).filter(|l| !l.is_empty()) {
            assert!(
                !line.contains(['\'', '"', '|', '&', ';', '$']),
                "{}: keep sh lines free of quoting and pipes: {line}",
                b.doc
            );
            let words: Vec<&str> = line.split_whitespace().collect();
            let rest = match words.as_slice() {
                ["cargo", "test", ..] => continue, // the command running this test
                ["cargo", "run", "--release", "--", rest @ ..] | ["waterbed", rest @ ..] => rest,
                _ => panic!("{}: not a waterbed command: {line}", b.doc),
            };
            let (args, stdout) = relocated(rest, &tmp);
            if args.first().is_some_and(|a| a == "serve") {
                run_serve(&args, line);
            } else {
                let out = waterbed_ok(&args, &format!("{}: {line}", b.doc));
                if let Some(path) = stdout {
                    std::fs::create_dir_all(path.parent().expect("a folder")).expect("folder");
                    std::fs::write(&path, &out.stdout).expect("stdout file");
                }
            }
            n += 1;
        }
        let _ = std::fs::remove_dir_all(&tmp);
    }
    assert!(n >= 12, "only {n} sh commands found");
}

/// FILE in protobuf's JSON mapping, as the request message of `method`.
fn request_bytes(pool: &DescriptorPool, method: &str, file: &str) -> Vec<u8> {
    let service = pool
        .get_service_by_name("waterbed.v1.WaterbedService")
        .expect("service in the descriptor set");
    let m = service
        .methods()
        .find(|m| m.name() == method)
        .unwrap_or_else(|| panic!("no method {method}"));
    let text = std::fs::read_to_string(Path::new(ROOT).join(file)).expect("body file");
    let mut de = serde_json::Deserializer::from_str(&text);
    let msg = DynamicMessage::deserialize(m.input(), &mut de)
        .unwrap_or_else(|e| panic!("{file} is not a {}: {e}", m.input().full_name()));
    msg.encode_to_vec()
}

fn decoded<M: Message + Default>(bytes: &[u8]) -> M {
    M::decode(bytes).expect("re-encoded request decodes")
}

/// Every event of a stream, none of them an error.
async fn events<S, T>(mut s: S, what: &str) -> Vec<T>
where
    S: tokio_stream::Stream<Item = Result<T, tonic::Status>> + Unpin,
{
    let mut out = Vec::new();
    while let Some(item) = s.next().await {
        out.push(item.unwrap_or_else(|e| panic!("{what}: {e:?}")));
    }
    assert!(!out.is_empty(), "{what}: empty stream");
    out
}

async fn drain<S, T>(s: S, what: &str)
where
    S: tokio_stream::Stream<Item = Result<T, tonic::Status>> + Unpin,
{
    events(s, what).await;
}

/// A BenchOptimizers stream: one run per problem × method, then the
/// summary scoring every problem of the suite.
async fn check_bench<S>(s: S, what: &str)
where
    S: tokio_stream::Stream<Item = Result<pb::BenchOptimizersResponse, tonic::Status>> + Unpin,
{
    use pb::bench_optimizers_response::Event;
    let mut all = events(s, what).await;
    let Some(Event::Summary(summary)) = all.pop().and_then(|e| e.event) else {
        panic!("{what}: the last event is not the summary");
    };
    let problems = waterbed::job::bench_suite(&summary.suite).expect("the suite run");
    let runs = all
        .iter()
        .filter(|e| matches!(e.event, Some(Event::Run(_))))
        .count();
    assert_eq!(runs, all.len(), "{what}: only runs before the summary");
    assert_eq!(
        runs,
        problems.len() * waterbed::job::bench_methods().len(),
        "{what}"
    );
    assert_eq!(summary.problems.len(), problems.len(), "{what}");
}

fn ok<T>(r: Result<T, tonic::Status>, what: &str) -> T {
    r.unwrap_or_else(|e| panic!("{what}: {e:?}"))
}

async fn call(method: &str, bytes: &[u8], what: &str) {
    use tonic::Request;
    let s = waterbed::service::WaterbedService::default();
    match method {
        "Analyze" => drop(ok(s.analyze(Request::new(decoded(bytes))).await, what)),
        "Limit" => drop(ok(s.limit(Request::new(decoded(bytes))).await, what)),
        "FitCloud" => drop(ok(s.fit_cloud(Request::new(decoded(bytes))).await, what)),
        "FitPrototype" => drop(ok(
            s.fit_prototype(Request::new(decoded(bytes))).await,
            what,
        )),
        "Design" => drop(ok(s.design(Request::new(decoded(bytes))).await, what)),
        "DesignStream" => {
            let r = ok(s.design_stream(Request::new(decoded(bytes))).await, what);
            drain(r.into_inner(), what).await
        }
        "Sweep" => {
            let r = ok(s.sweep(Request::new(decoded(bytes))).await, what);
            drain(r.into_inner(), what).await
        }
        "Envelope" => {
            let r = ok(s.envelope(Request::new(decoded(bytes))).await, what);
            drain(r.into_inner(), what).await
        }
        "BenchOptimizers" => {
            let r = ok(s.bench_optimizers(Request::new(decoded(bytes))).await, what);
            check_bench(r.into_inner(), what).await
        }
        _ => panic!("{what}: unknown method {method}"),
    }
}

#[test]
fn grpcurl_bodies_are_valid_requests_that_succeed() {
    let pool = DescriptorPool::decode(pb::FILE_DESCRIPTOR_SET).expect("descriptor set");
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let mut methods = std::collections::BTreeSet::new();
    for b in blocks().into_iter().filter(|b| b.lang == "grpc") {
        for line in b.text.lines().map(str::trim).filter(|l| !l.is_empty()) {
            let words: Vec<&str> = line.split_whitespace().collect();
            assert!(
                words.first() == Some(&"grpcurl") && words.contains(&"@"),
                "{}: a grpc block holds `grpcurl … -d @ … < FILE` lines: {line}",
                b.doc
            );
            let file = words
                .windows(2)
                .find(|w| w[0] == "<")
                .map(|w| w[1])
                .unwrap_or_else(|| panic!("{line}: no `< FILE`"));
            let method = words
                .iter()
                .find_map(|w| w.strip_prefix("waterbed.v1.WaterbedService/"))
                .unwrap_or_else(|| panic!("{line}: no method"));
            let bytes = request_bytes(&pool, method, file);
            rt.block_on(call(method, &bytes, line));
            methods.insert(method.to_string());
        }
    }
    assert_eq!(
        methods.len(),
        9,
        "every RPC has a documented call: {methods:?}"
    );
}

/// The CLI command line that runs the request of `method` in `file`.
fn cli_args(method: &str, file: &str) -> Vec<String> {
    let command: &[&str] = match method {
        "Analyze" => &["analyze"],
        "Design" => &["design"],
        "FitCloud" => &["limit", "fit-cloud"],
        "FitPrototype" => &["limit", "fit-prototype"],
        "Sweep" => &["sweep", "-q"],
        "Envelope" => &["envelope", "-q"],
        _ => panic!("no CLI command runs {method}"),
    };
    command
        .iter()
        .map(|s| s.to_string())
        .chain([file.to_string()])
        .collect()
}

/// One JSON between the doors: every documented gRPC body runs unchanged
/// through the CLI, and the README's example jobs (written in protobuf's
/// JSON mapping) are valid requests that the service answers with the same
/// M_s as the CLI, bit for bit.
#[test]
fn job_files_move_unchanged_between_the_cli_and_the_service() {
    let grpc = Path::new(ROOT).join("docs/examples/grpc");
    let mut n = 0;
    for (file, method) in [
        ("analyze.json", "Analyze"),
        ("design.json", "Design"),
        ("fit_cloud.json", "FitCloud"),
        ("fit_prototype.json", "FitPrototype"),
        ("sweep.json", "Sweep"),
        ("envelope.json", "Envelope"),
    ] {
        let path = grpc.join(file).to_string_lossy().into_owned();
        waterbed_ok(&cli_args(method, &path), &path);
        n += 1;
    }
    let pool = DescriptorPool::decode(pb::FILE_DESCRIPTOR_SET).expect("descriptor set");
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let s = waterbed::service::WaterbedService::default();
    for (file, method) in [
        ("docs/examples/analyze.json", "Analyze"),
        ("docs/examples/design.json", "Design"),
        ("docs/examples/step_response.json", "Analyze"),
    ] {
        let bytes = request_bytes(&pool, method, file);
        let out = waterbed_ok(&cli_args(method, file), file);
        let cli: Value = serde_json::from_slice(&out.stdout).expect("CLI report");
        let service_ms = rt.block_on(async {
            use tonic::Request;
            match method {
                "Analyze" => {
                    ok(s.analyze(Request::new(decoded(&bytes))).await, file)
                        .into_inner()
                        .ms
                }
                _ => {
                    ok(s.design(Request::new(decoded(&bytes))).await, file)
                        .into_inner()
                        .ms
                }
            }
        });
        assert_eq!(
            cli["ms"].as_f64(),
            Some(service_ms),
            "{file}: CLI and service disagree"
        );
        n += 1;
    }
    assert_eq!(n, 9);
}

/// A job in neither dialect is refused by the CLI with both reasons.
#[test]
fn a_job_in_neither_dialect_gives_both_reasons() {
    let dir = std::env::temp_dir().join(format!("waterbed-dialect-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let bad = dir.join("bad.json");
    std::fs::write(&bad, r#"{"loop": {"blocks": []}, "bogus": 1}"#).expect("write");
    let out = waterbed(&["analyze".into(), bad.to_string_lossy().into_owned()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("unknown field `bogus`") && err.contains("protobuf's JSON mapping"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

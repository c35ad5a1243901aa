//! `waterbed serve` (the gRPC server) and `waterbed load` (a load test
//! driving it with tonic clients over loopback).

use std::fmt::Write as _;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

use tokio::net::TcpListener;
use tonic::transport::Channel;

use super::CliError;
use crate::job::examples::{demo_design_job, demo_loop_spec, synthetic_envelope};
use crate::service::pb::waterbed_service_client::WaterbedServiceClient;
use crate::service::{convert, pb, serve_service, ServerConfig, WaterbedService};

pub(super) fn runtime() -> Result<tokio::runtime::Runtime, CliError> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError {
            code: 1,
            message: format!("cannot start the runtime: {e}"),
        })
}

/// Logs to stderr; `WATERBED_LOG` sets the filter (default `info`).
fn init_logs() {
    let filter = tracing_subscriber::EnvFilter::try_from_env("WATERBED_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // A second initialisation (tests) is harmless.
    use std::io::IsTerminal as _;
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .try_init();
}

/// `waterbed serve`.
pub(crate) fn run_serve(
    addr: SocketAddr,
    workers: Option<usize>,
    drain_secs: f64,
) -> Result<String, CliError> {
    if workers == Some(0) {
        return Err(CliError::input("--workers: must be at least 1"));
    }
    if !(drain_secs.is_finite() && drain_secs >= 0.0) {
        return Err(CliError::input(format!(
            "--drain-secs: is {drain_secs}; must be a finite number of seconds ≥ 0"
        )));
    }
    init_logs();
    let mut config = ServerConfig {
        drain: Duration::from_secs_f64(drain_secs),
        ..ServerConfig::default()
    };
    if let Some(w) = workers {
        config.workers = w;
    }
    runtime()?
        .block_on(crate::service::serve(addr, config))
        .map_err(|e| CliError {
            code: 1,
            message: format!("serve {addr}: {e}"),
        })?;
    Ok(String::new())
}

/// Starts an in-process server on an ephemeral loopback port; it stops when
/// the returned sender is dropped.
pub(crate) async fn start_in_process(
    config: ServerConfig,
) -> Result<(SocketAddr, tokio::sync::oneshot::Sender<()>), CliError> {
    let io = |e: std::io::Error| CliError {
        code: 1,
        message: format!("cannot bind a loopback port: {e}"),
    };
    let listener = TcpListener::bind("127.0.0.1:0").await.map_err(io)?;
    let addr = listener.local_addr().map_err(io)?;
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        let _ = serve_service(listener, WaterbedService::new(config), async {
            let _ = rx.await;
        })
        .await;
    });
    Ok((addr, tx))
}

/// A channel to `addr` (`host:port` or a URL).
pub(crate) async fn connect(addr: &str) -> Result<Channel, CliError> {
    let url = if addr.starts_with("http") {
        addr.to_string()
    } else {
        format!("http://{addr}")
    };
    let fail = |e: String| CliError {
        code: 1,
        message: format!("cannot connect to {url}: {e}"),
    };
    Channel::from_shared(url.clone())
        .map_err(|e| CliError::input(format!("--addr: {e}")))?
        .connect()
        .await
        .map_err(|e| fail(e.to_string()))
}

/// Latency statistics of one load cell.
#[derive(Debug, Clone, serde::Serialize)]
pub(crate) struct LoadCell {
    pub method: &'static str,
    pub clients: usize,
    pub requests: usize,
    pub errors: usize,
    pub seconds: f64,
    pub requests_per_s: f64,
    pub p50_ms: f64,
    pub p99_ms: f64,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// `clients` concurrent clients (one connection each) calling `method`
/// back to back for `seconds`.
async fn load_cell(
    addr: &str,
    method: &'static str,
    clients: usize,
    seconds: f64,
) -> Result<LoadCell, CliError> {
    let analyze = pb::AnalyzeRequest {
        r#loop: Some(convert::loop_message(&demo_loop_spec())),
        ..Default::default()
    };
    let design = convert::design_request(&demo_design_job()?);
    let mut tasks = Vec::new();
    let t0 = Instant::now();
    let stop = t0 + Duration::from_secs_f64(seconds);
    for _ in 0..clients {
        let mut client = WaterbedServiceClient::new(connect(addr).await?);
        let (analyze, design) = (analyze.clone(), design.clone());
        tasks.push(tokio::spawn(async move {
            let mut lat = Vec::new();
            let mut errors = 0usize;
            while Instant::now() < stop {
                let t = Instant::now();
                let ok = match method {
                    "Analyze" => client.analyze(analyze.clone()).await.is_ok(),
                    _ => client.design(design.clone()).await.is_ok(),
                };
                if ok {
                    lat.push(t.elapsed().as_secs_f64() * 1e3);
                } else {
                    errors += 1;
                }
            }
            (lat, errors)
        }));
    }
    let mut all = Vec::new();
    let mut errors = 0;
    for t in tasks {
        let (lat, e) = t.await.map_err(|e| CliError {
            code: 1,
            message: format!("load client failed: {e}"),
        })?;
        all.extend(lat);
        errors += e;
    }
    let elapsed = t0.elapsed().as_secs_f64();
    all.sort_by(f64::total_cmp);
    Ok(LoadCell {
        method,
        clients,
        requests: all.len(),
        errors,
        seconds: elapsed,
        requests_per_s: all.len() as f64 / elapsed,
        p50_ms: percentile(&all, 0.5),
        p99_ms: percentile(&all, 0.99),
    })
}

/// `waterbed load`: the table of requests/s and latencies, and optionally
/// the wall time of an envelope of synthetic conditions.
pub(crate) fn run_load(
    addr: Option<&str>,
    seconds: f64,
    clients: &str,
    envelope: usize,
) -> Result<String, CliError> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(CliError::input(format!(
            "--seconds: is {seconds}; must be positive"
        )));
    }
    let counts = client_counts(clients)?;
    runtime()?.block_on(async {
        let (target, _stop) = match addr {
            Some(a) => (a.to_string(), None),
            None => {
                let (a, stop) = start_in_process(ServerConfig::default()).await?;
                (a.to_string(), Some(stop))
            }
        };
        let mut out = String::new();
        write_load_table(&mut out, &target, seconds, &counts).await?;
        if envelope > 0 {
            write_envelope_timing(&mut out, &target, envelope).await?;
        }
        Ok(out)
    })
}

/// The concurrent client counts of `--clients` (comma-separated, each ≥ 1).
fn client_counts(clients: &str) -> Result<Vec<usize>, CliError> {
    clients
        .split(',')
        .map(|c| match c.trim().parse::<usize>() {
            Ok(n) if n >= 1 => Ok(n),
            _ => Err(CliError::input(format!(
                "--clients: `{c}` is not a positive integer"
            ))),
        })
        .collect()
}

/// Appends the load table: one row (requests/s, p50 and p99 in ms) per
/// method and client count, each cell run for `seconds` s.
async fn write_load_table(
    out: &mut String,
    target: &str,
    seconds: f64,
    counts: &[usize],
) -> Result<(), CliError> {
    let _ = writeln!(
        out,
        "waterbed load against {target} ({} s per cell)\n",
        seconds
    );
    let _ = writeln!(
        out,
        "{:<8} {:>7} {:>9} {:>8} {:>10} {:>10} {:>10}",
        "method", "clients", "requests", "errors", "req/s", "p50 ms", "p99 ms"
    );
    for method in ["Analyze", "Design"] {
        for &n in counts {
            let c = load_cell(target, method, n, seconds).await?;
            let _ = writeln!(
                out,
                "{:<8} {:>7} {:>9} {:>8} {:>10.1} {:>10.3} {:>10.3}",
                c.method, c.clients, c.requests, c.errors, c.requests_per_s, c.p50_ms, c.p99_ms
            );
        }
    }
    Ok(())
}

/// Appends the wall time (s, and ms per case) of one Envelope call over
/// `envelope` synthetic conditions, and its cloud fit.
async fn write_envelope_timing(
    out: &mut String,
    target: &str,
    envelope: usize,
) -> Result<(), CliError> {
    let job = synthetic_envelope(envelope, 0.0, 3.5)?;
    let request = convert::envelope_request(&job);
    let mut client = WaterbedServiceClient::new(connect(target).await?);
    let t0 = Instant::now();
    let mut stream = client
        .envelope(request)
        .await
        .map_err(|s| CliError {
            code: 1,
            message: format!("Envelope: {s}"),
        })?
        .into_inner();
    let (mut cases, mut summary) = (0usize, None);
    while let Some(ev) = stream.message().await.map_err(|s| CliError {
        code: 1,
        message: format!("Envelope: {s}"),
    })? {
        match ev.event {
            Some(pb::envelope_response::Event::Case(_)) => cases += 1,
            Some(pb::envelope_response::Event::Summary(s)) => summary = Some(s),
            // Independent designs: no law, no design progress.
            Some(pb::envelope_response::Event::Progress(_)) | None => {}
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    let _ = writeln!(
        out,
        "\nEnvelope of {envelope} synthetic X-59-sized conditions (p_u 0–3.5 rad/s, pi_lead designs): {cases} results in {wall:.2} s ({:.1} ms per case)",
        wall * 1e3 / envelope as f64
    );
    if let Some(s) = summary {
        write_envelope_fit(out, s);
    }
    Ok(())
}

/// Appends the failed-case count and the fitted lines ln M_s = a·p_u + b
/// (a in s/rad, Ω_a in rad/s) of an envelope summary.
fn write_envelope_fit(out: &mut String, s: pb::EnvelopeSummary) {
    let fit_names = if s.fit.is_some() {
        "mean, lower, upper"
    } else {
        "none"
    };
    let _ = writeln!(out, "  failed cases: {}; fit: {fit_names}", s.failed);
    if let Some(f) = s.fit {
        for (name, l) in [("mean", f.mean), ("lower", f.lower), ("upper", f.upper)] {
            if let Some(l) = l {
                let _ = writeln!(
                    out,
                    "  {name:<5} ln M_s = {:.4}·p_u + {:.4}  (Ω_a {:.2} rad/s)",
                    l.a, l.b, l.omega_a
                );
            }
        }
    }
}

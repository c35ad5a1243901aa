//! The service's control of running work: a dropped stream stops the
//! server-side work (observed through the server's counters), a short
//! deadline yields DEADLINE_EXCEEDED, the worker limit holds, and a shutdown
//! drains, then cancels what is left.

use std::net::SocketAddr;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::net::TcpListener;
use tonic::transport::Channel;
use tonic::Code;

use waterbed::job::demo_design_job;
use waterbed::service::pb::waterbed_service_client::WaterbedServiceClient;
use waterbed::service::{convert, pb, serve_service, Metrics, ServerConfig, WaterbedService};

struct Server {
    addr: SocketAddr,
    metrics: Arc<Metrics>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    done: tokio::task::JoinHandle<()>,
}

async fn start(config: ServerConfig) -> Server {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let service = WaterbedService::new(config);
    let metrics = service.metrics();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let done = tokio::spawn(async move {
        serve_service(listener, service, async {
            let _ = rx.await;
        })
        .await
        .unwrap();
    });
    Server {
        addr,
        metrics,
        stop: Some(tx),
        done,
    }
}

async fn client(addr: SocketAddr) -> WaterbedServiceClient<Channel> {
    let ch = Channel::from_shared(format!("http://{addr}"))
        .unwrap()
        .connect()
        .await
        .unwrap();
    WaterbedServiceClient::new(ch)
}

/// A design that runs for many seconds: 40 Nelder–Mead starts of up to 400
/// iterations with a tolerance it cannot reach.
fn long_design() -> pb::DesignRequest {
    let mut job = demo_design_job().unwrap();
    job.design.optimizer.multistart = Some(40);
    job.design.optimizer.max_iters = Some(400);
    job.design.optimizer.tol = Some(1e-15);
    convert::design_request(&job)
}

/// Polls `cond` every millisecond until it holds; the time it took.
async fn wait_until(limit: Duration, cond: impl Fn() -> bool) -> Option<Duration> {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if cond() {
            return Some(t0.elapsed());
        }
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    None
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dropped_design_stream_stops_the_work() {
    let server = start(ServerConfig::default()).await;
    let mut c = client(server.addr).await;
    let mut stream = c
        .design_stream(pb::DesignStreamRequest::from(long_design()))
        .await
        .unwrap()
        .into_inner();
    // Live progress arrives while the design runs.
    for _ in 0..3 {
        let ev = stream.message().await.unwrap().unwrap();
        assert!(matches!(
            ev.event,
            Some(pb::design_stream_response::Event::Progress(_))
        ));
    }
    assert_eq!(server.metrics.active.load(Ordering::SeqCst), 1);
    let checks_running = server.metrics.checks.load(Ordering::Relaxed);
    assert!(checks_running > 0);
    drop(stream);
    let t_drop = Instant::now();
    work_stops_after_the_drop(&server, "the design").await;
    eprintln!("stream dropped → work stopped in {:?}", t_drop.elapsed());
}

/// After a dropped stream: the server's only job stops within 100 ms, is
/// counted as cancelled, and makes no further checks (the work is really
/// gone). `what` names the work in the failure message.
async fn work_stops_after_the_drop(server: &Server, what: &str) {
    let stopped = wait_until(Duration::from_secs(10), || {
        server.metrics.active.load(Ordering::SeqCst) == 0
    })
    .await
    .unwrap_or_else(|| panic!("{what} never stopped after the stream was dropped"));
    assert!(
        stopped < Duration::from_millis(100),
        "work stopped {stopped:?} after the drop (limit 100 ms)"
    );
    assert_eq!(server.metrics.cancelled.load(Ordering::Relaxed), 1);
    let checks = server.metrics.checks.load(Ordering::Relaxed);
    let _ = wait_until(Duration::from_millis(30), || false).await;
    assert_eq!(server.metrics.checks.load(Ordering::Relaxed), checks);
}

/// A scheduled envelope whose law's design runs for many seconds (the
/// settings of [`long_design`]).
fn long_scheduled_envelope() -> pb::EnvelopeRequest {
    let law = serde_json::from_value(serde_json::json!({"breakpoints": {"qbar": [100.0, 375.0]}}))
        .unwrap();
    let mut job = waterbed::job::synthetic_scheduled_envelope(6, 0.5, 2.5, law).unwrap();
    let design = job.design.as_mut().expect("a designed envelope");
    design.optimizer.multistart = Some(40);
    design.optimizer.max_iters = Some(400);
    design.optimizer.tol = Some(1e-15);
    convert::envelope_request(&job)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dropped_scheduled_envelope_stream_stops_the_work() {
    let server = start(ServerConfig::default()).await;
    let mut c = client(server.addr).await;
    let mut stream = c
        .envelope(long_scheduled_envelope())
        .await
        .unwrap()
        .into_inner();
    // The law's design progress arrives live, before any case.
    for i in 0..3 {
        let ev = stream.message().await.unwrap().unwrap();
        let Some(pb::envelope_response::Event::Progress(p)) = ev.event else {
            panic!("event {i} is not progress: {ev:?}");
        };
        assert_eq!(p.index, i);
    }
    assert_eq!(server.metrics.active.load(Ordering::SeqCst), 1);
    drop(stream);
    work_stops_after_the_drop(&server, "the law's design").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dropped_unary_design_stops_the_work() {
    let server = start(ServerConfig::default()).await;
    let mut c = client(server.addr).await;
    let call = tokio::spawn(async move { c.design(long_design()).await });
    wait_until(Duration::from_secs(10), || {
        server.metrics.active.load(Ordering::SeqCst) == 1
    })
    .await
    .expect("the design never started");
    call.abort();
    let stopped = wait_until(Duration::from_secs(10), || {
        server.metrics.active.load(Ordering::SeqCst) == 0
    })
    .await
    .expect("the design never stopped after the call was dropped");
    assert!(stopped < Duration::from_millis(100), "{stopped:?}");
    assert_eq!(server.metrics.cancelled.load(Ordering::Relaxed), 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn short_deadline_gives_deadline_exceeded() {
    let server = start(ServerConfig::default()).await;
    let mut c = client(server.addr).await;
    let mut request = tonic::Request::new(long_design());
    request.set_timeout(Duration::from_millis(200));
    let t0 = Instant::now();
    let e = c.design(request).await.unwrap_err();
    assert_eq!(e.code(), Code::DeadlineExceeded, "{e:?}");
    assert!(t0.elapsed() < Duration::from_secs(5));
    // The client's own timer may fire first; the server counts the call as
    // its handler ends, within one SOCP solve of the deadline.
    wait_until(Duration::from_secs(5), || {
        server.metrics.deadline_exceeded.load(Ordering::Relaxed) == 1
            && server.metrics.active.load(Ordering::SeqCst) == 0
    })
    .await
    .expect("the server counts the deadline and ends the call");
    // Streams too: the stream ends with the status.
    let mut request = tonic::Request::new(pb::DesignStreamRequest::from(long_design()));
    request.set_timeout(Duration::from_millis(200));
    let mut stream = c.design_stream(request).await.unwrap().into_inner();
    let status = loop {
        match stream.message().await {
            Ok(Some(_)) => continue,
            Ok(None) => panic!("the stream ended without the deadline status"),
            Err(s) => break s,
        }
    };
    assert_eq!(status.code(), Code::DeadlineExceeded, "{status:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn worker_limit_holds() {
    let server = start(ServerConfig {
        workers: 1,
        ..ServerConfig::default()
    })
    .await;
    let job = demo_design_job().unwrap();
    let mut calls = Vec::new();
    for _ in 0..3 {
        let mut c = client(server.addr).await;
        let r = convert::design_request(&job);
        calls.push(tokio::spawn(async move { c.design(r).await }));
    }
    let metrics = server.metrics.clone();
    let watcher = tokio::spawn(async move {
        let mut max = 0;
        for _ in 0..2000 {
            max = max.max(metrics.active.load(Ordering::SeqCst));
            tokio::time::sleep(Duration::from_micros(200)).await;
        }
        max
    });
    let mut ms = Vec::new();
    for c in calls {
        ms.push(c.await.unwrap().unwrap().into_inner().ms);
    }
    assert!(ms.windows(2).all(|w| w[0] == w[1]), "same job, same M_s");
    assert_eq!(watcher.await.unwrap(), 1, "one worker: one job at a time");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_drains_then_cancels() {
    let mut server = start(ServerConfig {
        drain: Duration::from_millis(100),
        ..ServerConfig::default()
    })
    .await;
    let mut c = client(server.addr).await;
    let mut stream = c
        .design_stream(pb::DesignStreamRequest::from(long_design()))
        .await
        .unwrap()
        .into_inner();
    stream.message().await.unwrap().unwrap();
    let t0 = Instant::now();
    drop(server.stop.take());
    // The running design is cancelled after the drain time, its stream ends
    // with CANCELLED, and the server returns.
    let status = loop {
        match stream.message().await {
            Ok(Some(_)) => continue,
            Ok(None) => panic!("the stream ended without a status"),
            Err(s) => break s,
        }
    };
    assert_eq!(status.code(), Code::Cancelled, "{status:?}");
    tokio::time::timeout(Duration::from_secs(5), &mut server.done)
        .await
        .expect("the server did not return after the drain")
        .unwrap();
    let took = t0.elapsed();
    assert!(took >= Duration::from_millis(100), "{took:?}: no drain");
    assert_eq!(server.metrics.cancelled.load(Ordering::Relaxed), 1);
}

//! Hostile requests against an in-process server (issue 11, classes 8–10):
//! models that take long, a flood of stream validations, an oversize
//! message, a malformed frame, a cancelled envelope, an envelope with bad
//! cases. After each the server must still answer a normal Analyze of the
//! demo loop with the library's result, health must say SERVING, and its
//! computing jobs (`Metrics.active`) and threads must return to normal.
//!
//! Bounds here are hang guards (generous), not timings; the measured
//! latencies and thread counts are printed (`-- --nocapture`).

use std::net::SocketAddr;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::net::TcpListener;
use tonic::transport::Channel;
use tonic::Code;

use waterbed::job::{demo_design_job, demo_loop_spec, synthetic_envelope, AnalyzeJob};
use waterbed::service::pb::waterbed_service_client::WaterbedServiceClient;
use waterbed::service::{convert, pb, serve_service, Metrics, ServerConfig, WaterbedService};

/// Hang guard of every wait.
const GUARD: Duration = Duration::from_secs(30);
/// Workers of the test server (the machine may have more cores; two keeps
/// the worker limit the thing under test).
const WORKERS: usize = 2;

struct Server {
    addr: SocketAddr,
    metrics: Arc<Metrics>,
    _stop: tokio::sync::oneshot::Sender<()>,
}

async fn start() -> Server {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let service = WaterbedService::new(ServerConfig {
        workers: WORKERS,
        ..ServerConfig::default()
    });
    let metrics = service.metrics();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        serve_service(listener, service, async {
            let _ = rx.await;
        })
        .await
        .unwrap();
    });
    Server {
        addr,
        metrics,
        _stop: tx,
    }
}

async fn channel(addr: SocketAddr) -> Channel {
    Channel::from_shared(format!("http://{addr}"))
        .unwrap()
        .connect()
        .await
        .unwrap()
}

async fn client(addr: SocketAddr) -> WaterbedServiceClient<Channel> {
    WaterbedServiceClient::new(channel(addr).await).max_encoding_message_size(64 << 20)
}

fn with_timeout<T>(message: T, timeout: Duration) -> tonic::Request<T> {
    let mut r = tonic::Request::new(message);
    r.set_timeout(timeout);
    r
}

/// Threads of this process (Linux), for the thread-count checks.
fn threads() -> Option<usize> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("Threads:"))
        .and_then(|v| v.trim().parse().ok())
}

/// Polls `cond` every millisecond until it holds or `limit` passes.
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

/// A normal Analyze of the demo loop is answered (within the hang guard)
/// with the library's report, health says SERVING, and no job is left
/// computing. Returns the Analyze latency.
async fn still_serving(server: &Server, after: &str) -> Duration {
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::health_client::HealthClient;
    use tonic_health::pb::HealthCheckRequest;
    let idle = wait_until(GUARD, || server.metrics.active.load(Ordering::SeqCst) == 0).await;
    assert!(idle.is_some(), "after {after}: jobs still computing");
    let job = AnalyzeJob {
        loop_spec: demo_loop_spec(),
        grid: None,
        limits: None,
        disk_skews: None,
        requirements: None,
        time_response: None,
    };
    let want = convert::analyze_output(&waterbed::job::run_analyze(&job).unwrap());
    let request = pb::AnalyzeRequest {
        r#loop: Some(convert::loop_message(&job.loop_spec)),
        ..Default::default()
    };
    let mut c = client(server.addr).await;
    let t0 = Instant::now();
    let got = tokio::time::timeout(Duration::from_secs(10), c.analyze(request))
        .await
        .unwrap_or_else(|_| panic!("after {after}: a normal Analyze hung"))
        .unwrap_or_else(|e| panic!("after {after}: a normal Analyze failed: {e:?}"))
        .into_inner();
    let took = t0.elapsed();
    assert_eq!(got, want, "after {after}: wrong analysis");
    let mut health = HealthClient::new(channel(server.addr).await);
    let h = health
        .check(HealthCheckRequest {
            service: "waterbed.v1.WaterbedService".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(h.status, ServingStatus::Serving as i32, "after {after}");
    eprintln!("after {after}: demo Analyze answered in {took:?}");
    took
}

/// A chain of real poles −1 … −10.85 as one `zpk` (issue 11, class 3: pole
/// finding of its closed loop used to spin for ever).
fn zpk_198_poles() -> pb::Loop {
    let poles = (0..198)
        .map(|i| pb::Complex {
            re: -1.0 - 9.85 * i as f64 / 197.0,
            im: 0.0,
        })
        .collect();
    pb::Loop {
        blocks: vec![pb::Block {
            kind: Some(pb::block::Kind::Zpk(pb::Zpk {
                zeros: vec![],
                poles,
                gain: 1.0,
            })),
        }],
    }
}

/// 0.5/(s + 1)·e^{−sτ} with a huge τ (class 4: slow grid and quadrature).
fn huge_delay(tau: f64) -> pb::Loop {
    pb::Loop {
        blocks: vec![
            pb::Block {
                kind: Some(pb::block::Kind::Tf(pb::Tf {
                    num: vec![0.5],
                    den: vec![1.0, 1.0],
                })),
            },
            pb::Block {
                kind: Some(pb::block::Kind::Delay(tau)),
            },
        ],
    }
}

/// 1/(s + 1)^200 as one `tf`: a plant whose validation (pole finding)
/// is real CPU work.
fn hard_plant_spec() -> waterbed::lti::LoopSpec {
    let mut den = vec![1.0f64];
    for _ in 0..200 {
        let mut next = vec![0.0; den.len() + 1];
        for (i, c) in den.iter().enumerate() {
            next[i] += c;
            next[i + 1] += c;
        }
        den = next;
    }
    serde_json::from_value(serde_json::json!({"blocks": [{"tf": {"num": [1.0], "den": den}}]}))
        .unwrap()
}

/// Analyze calls with a 2 s deadline on models that take long: each gets
/// its answer at the deadline, and the workers are free again soon after.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_models_free_their_workers() {
    let server = start().await;
    still_serving(&server, "start").await;
    for (name, lp) in [
        ("the 198-pole zpk", zpk_198_poles()),
        ("a 1e8 s delay", huge_delay(1e8)),
    ] {
        let mut calls = Vec::new();
        for _ in 0..2 {
            let mut c = client(server.addr).await;
            let r = pb::AnalyzeRequest {
                r#loop: Some(lp.clone()),
                ..Default::default()
            };
            calls.push(tokio::spawn(async move {
                let t0 = Instant::now();
                let out = c.analyze(with_timeout(r, Duration::from_secs(2))).await;
                (out.map(|_| ()), t0.elapsed())
            }));
        }
        for call in calls {
            let (out, took) = tokio::time::timeout(GUARD, call).await.unwrap().unwrap();
            // Either answered in time or stopped at the deadline; never
            // tonic's CANCELLED, never a hang.
            if let Err(e) = &out {
                assert_eq!(e.code(), Code::DeadlineExceeded, "{name}: {e:?}");
            }
            eprintln!("{name}: {:?} after {took:?}", out.map_err(|e| e.code()));
        }
        let t0 = Instant::now();
        let freed = wait_until(GUARD, || server.metrics.active.load(Ordering::SeqCst) == 0).await;
        assert!(freed.is_some(), "{name}: the workers never came free");
        eprintln!("{name}: workers free {:?} after the answers", t0.elapsed());
        still_serving(&server, name).await;
    }
}

/// 40 concurrent DesignStream, Sweep and Envelope requests on a plant whose
/// validation is CPU work: the validations queue for the two workers
/// instead of pinning a thread each, and the server keeps answering.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stream_validations_stay_within_the_worker_limit() {
    let server = start().await;
    still_serving(&server, "start").await;
    let base_threads = threads();
    let mut job = demo_design_job().unwrap();
    job.plant = Some(hard_plant_spec());
    let design = convert::design_request(&job);
    let sweep = pb::SweepRequest {
        base: Some(design.clone()),
        variable: pb::SweepVariable::Omega1 as i32,
        values: vec![1.0, 2.0],
        plots: false,
    };
    let mut envelope = convert::envelope_request(&synthetic_envelope(3, 1.0, 3.0).unwrap());
    for c in &mut envelope.cases {
        c.plant = design.plant.clone();
    }
    let mut calls = Vec::new();
    for i in 0..40 {
        let mut c = client(server.addr).await;
        let (d, s, e) = (design.clone(), sweep.clone(), envelope.clone());
        let t = Duration::from_secs(3);
        calls.push(tokio::spawn(async move {
            // Each call runs to its end (its stream drained): validation,
            // then the work, or the deadline.
            let code = match i % 3 {
                0 => match c
                    .design_stream(with_timeout(pb::DesignStreamRequest::from(d), t))
                    .await
                {
                    Ok(r) => drain(r.into_inner()).await,
                    Err(e) => e.code(),
                },
                1 => match c.sweep(with_timeout(s, t)).await {
                    Ok(r) => drain(r.into_inner()).await,
                    Err(e) => e.code(),
                },
                _ => match c.envelope(with_timeout(e, t)).await {
                    Ok(r) => drain(r.into_inner()).await,
                    Err(e) => e.code(),
                },
            };
            code
        }));
    }
    // Thread count and concurrency while the flood is in.
    let metrics = server.metrics.clone();
    let sampler = tokio::spawn(async move {
        let (mut peak_threads, mut peak_active) = (0, 0);
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(4) {
            peak_threads = peak_threads.max(threads().unwrap_or(0));
            peak_active = peak_active.max(metrics.active.load(Ordering::SeqCst));
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        (peak_threads, peak_active)
    });
    let during = still_serving_while_busy(&server).await;
    let mut codes = Vec::new();
    for call in calls {
        codes.push(tokio::time::timeout(GUARD, call).await.unwrap().unwrap());
    }
    let (peak_threads, peak_active) = sampler.await.unwrap();
    eprintln!(
        "40 stream floods: codes {codes:?}; threads {base_threads:?} before, peak {peak_threads}; \
         peak active jobs {peak_active}; a demo Analyze during the flood took {during:?}"
    );
    assert!(peak_active <= WORKERS, "{peak_active} jobs at once");
    for code in &codes {
        assert!(
            matches!(
                code,
                Code::Ok | Code::DeadlineExceeded | Code::FailedPrecondition
            ),
            "{codes:?}"
        );
    }
    if let Some(base) = base_threads {
        // Tokio's blocking pool and an envelope's rayon pool: at most one
        // thread per worker permit each; the slack covers connection tasks.
        assert!(
            peak_threads <= base + 2 * WORKERS + 8,
            "{peak_threads} threads at the peak, {base} before"
        );
    }
    still_serving(&server, "the stream flood").await;
}

/// A demo Analyze in the middle of a flood: it waits its turn for a worker
/// but is answered (hang guard), with the right result.
async fn still_serving_while_busy(server: &Server) -> Duration {
    let job = AnalyzeJob {
        loop_spec: demo_loop_spec(),
        grid: None,
        limits: None,
        disk_skews: None,
        requirements: None,
        time_response: None,
    };
    let want = convert::analyze_output(&waterbed::job::run_analyze(&job).unwrap());
    let mut c = client(server.addr).await;
    let t0 = Instant::now();
    let got = tokio::time::timeout(
        GUARD,
        c.analyze(pb::AnalyzeRequest {
            r#loop: Some(convert::loop_message(&job.loop_spec)),
            ..Default::default()
        }),
    )
    .await
    .expect("a demo Analyze hung during the flood")
    .expect("a demo Analyze failed during the flood")
    .into_inner();
    assert_eq!(got, want);
    t0.elapsed()
}

/// Reads a stream to its end: OK, or the status it ended with.
async fn drain<T>(mut s: tonic::Streaming<T>) -> Code {
    loop {
        match s.message().await {
            Ok(Some(_)) => continue,
            Ok(None) => return Code::Ok,
            Err(e) => return e.code(),
        }
    }
}

/// Raw bytes as a request body, for frames no generated client would send.
#[derive(Debug, Clone, Default)]
struct RawCodec;

impl tonic::codec::Codec for RawCodec {
    type Encode = Vec<u8>;
    type Decode = Vec<u8>;
    type Encoder = RawCodec;
    type Decoder = RawCodec;
    fn encoder(&mut self) -> Self::Encoder {
        RawCodec
    }
    fn decoder(&mut self) -> Self::Decoder {
        RawCodec
    }
}

impl tonic::codec::Encoder for RawCodec {
    type Item = Vec<u8>;
    type Error = tonic::Status;
    fn encode(
        &mut self,
        item: Vec<u8>,
        dst: &mut tonic::codec::EncodeBuf<'_>,
    ) -> Result<(), tonic::Status> {
        use prost::bytes::BufMut;
        dst.put_slice(&item);
        Ok(())
    }
}

impl tonic::codec::Decoder for RawCodec {
    type Item = Vec<u8>;
    type Error = tonic::Status;
    fn decode(
        &mut self,
        src: &mut tonic::codec::DecodeBuf<'_>,
    ) -> Result<Option<Vec<u8>>, tonic::Status> {
        use prost::bytes::Buf;
        let mut v = vec![0; src.remaining()];
        src.copy_to_slice(&mut v);
        Ok(Some(v))
    }
}

/// Sends `body` as the one message of a unary Analyze call.
async fn raw_analyze(addr: SocketAddr, body: Vec<u8>) -> tonic::Status {
    let mut grpc = tonic::client::Grpc::new(channel(addr).await);
    grpc.ready().await.unwrap();
    let path = tonic::codegen::http::uri::PathAndQuery::from_static(
        "/waterbed.v1.WaterbedService/Analyze",
    );
    grpc.unary(tonic::Request::new(body), path, RawCodec)
        .await
        .unwrap_err()
}

/// Frames tonic rejects before our handler: the documented codes.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversize_and_malformed_messages_get_the_documented_codes() {
    let server = start().await;
    // 16 MiB + 62 bytes of encoded request (the measurement).
    let mut den = vec![1.0; (16 << 20) / 8];
    den[0] = 1.0;
    let big = pb::AnalyzeRequest {
        r#loop: Some(pb::Loop {
            blocks: vec![pb::Block {
                kind: Some(pb::block::Kind::Tf(pb::Tf {
                    num: vec![1.0],
                    den,
                })),
            }],
        }),
        ..Default::default()
    };
    let size = prost::Message::encoded_len(&big);
    assert!(size > 16 << 20, "{size}");
    let e = client(server.addr).await.analyze(big).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{size} bytes: {e:?}");
    eprintln!("{size} bytes: {:?} {}", e.code(), e.message());

    // Not a protobuf message: a field with wire type 7, a truncated varint.
    for body in [vec![0x0f, 0x01], vec![0x0a, 0xff, 0xff, 0xff]] {
        let e = raw_analyze(server.addr, body.clone()).await;
        assert_eq!(e.code(), Code::InvalidArgument, "{body:?}: {e:?}");
    }
    still_serving(&server, "the oversize and malformed messages").await;
}

/// A dropped envelope stream stops every case: no job is left computing
/// and the checks stop growing.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancelled_envelope_stops_all_cases() {
    let server = start().await;
    let job = synthetic_envelope(200, 0.5, 6.0).unwrap();
    let mut c = client(server.addr).await;
    let mut stream = c
        .envelope(convert::envelope_request(&job))
        .await
        .unwrap()
        .into_inner();
    let first = tokio::time::timeout(GUARD, stream.message())
        .await
        .expect("no case result")
        .unwrap();
    assert!(first.is_some());
    drop(stream);
    let t0 = Instant::now();
    let stopped = wait_until(GUARD, || server.metrics.active.load(Ordering::SeqCst) == 0)
        .await
        .expect("the envelope kept computing after its stream was dropped");
    let checks = server.metrics.checks.load(Ordering::Relaxed);
    let _ = wait_until(Duration::from_millis(50), || false).await;
    assert_eq!(server.metrics.checks.load(Ordering::Relaxed), checks);
    assert!(server.metrics.cancelled.load(Ordering::Relaxed) >= 1);
    eprintln!(
        "envelope dropped → every case stopped in {stopped:?} ({:?})",
        t0.elapsed()
    );
    still_serving(&server, "the cancelled envelope").await;
}

/// An envelope whose 5th of 9 cases is bad (plant and controller together
/// above order 200) and whose 7th overflows: every case comes back, the
/// bad ones with `error` naming them, and the summary arrives.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_envelope_cases_lose_no_data() {
    let server = start().await;
    let mut job = synthetic_envelope(9, 0.5, 6.0).unwrap();
    job.limits = None;
    job.design = None;
    // Every case analysed with the demo's hand-tuned controller…
    let (kp, ki, z, p) = waterbed::job::DEMO_CONTROLLER;
    let controller = waterbed::lti::LoopSpec {
        blocks: vec![waterbed::job::pi_lead2(kp, ki, z, p)],
    };
    for c in &mut job.cases {
        c.controller = Some(controller.clone());
    }
    // …but case 4 with a controller of order 200 on top of the plant,
    // case 6 with coefficients whose product overflows.
    job.cases[4].controller = Some(
        serde_json::from_value(serde_json::json!({"blocks": [
            {"zpk": {"zeros": [], "poles": (0..200).map(|i| [-1.0 - i as f64 * 0.01, 0.0]).collect::<Vec<_>>(), "gain": 1.0}}
        ]}))
        .unwrap(),
    );
    job.cases[6].controller = Some(
        serde_json::from_value(serde_json::json!({"blocks": [
            {"tf": {"num": [1e300], "den": [1.0, 1.0]}},
            {"tf": {"num": [1e300], "den": [1.0, 1.0]}}
        ]}))
        .unwrap(),
    );
    // Case 2 with a block that has no type, case 7 with no plant at all:
    // models that do not even convert.
    let mut request = convert::envelope_request(&job);
    request.cases[2].plant.as_mut().unwrap().blocks[0].kind = None;
    request.cases[7].plant = None;
    let mut c = client(server.addr).await;
    let mut stream = c.envelope(request.clone()).await.unwrap().into_inner();
    let mut cases = Vec::new();
    let mut summary = None;
    while let Some(ev) = tokio::time::timeout(GUARD, stream.message())
        .await
        .unwrap()
        .unwrap()
    {
        match ev.event {
            Some(pb::envelope_response::Event::Case(r)) => cases.push(r),
            Some(pb::envelope_response::Event::Summary(s)) => summary = Some(s),
            Some(pb::envelope_response::Event::Progress(p)) => {
                panic!("progress of independent designs: {p:?}")
            }
            None => panic!("empty event"),
        }
    }
    let summary = summary.expect("the summary was lost");
    assert_eq!(cases.len(), 9);
    assert_eq!(summary.cases, 9);
    cases.sort_by_key(|r| r.index);
    for r in &cases {
        match r.index {
            4 | 6 => assert!(
                r.error
                    .starts_with(&format!("cases[{}].controller", r.index)),
                "{}: {}",
                r.index,
                r.error
            ),
            2 => assert!(
                r.error
                    .starts_with("cases[2].plant.blocks[0]: no block kind"),
                "{}",
                r.error
            ),
            7 => assert!(r.error.starts_with("cases[7].plant:"), "{}", r.error),
            _ => assert!(r.ms.is_some(), "case {} lost: {}", r.index, r.error),
        }
    }
    // The job layer gives the same cases.
    let job = convert::envelope_job(&request, 2).unwrap();
    let out = waterbed::job::run_envelope_job(&job, &waterbed::design::RunControl::new()).unwrap();
    assert_eq!(out.cases.len(), 9);
    for (got, want) in cases.iter().zip(&out.cases) {
        let mut want = convert::case_result(want);
        let mut got = got.clone();
        (want.elapsed_ms, got.elapsed_ms) = (0.0, 0.0);
        assert_eq!(got, want, "case {}", want.index);
    }
}

//! The tonic server. Each RPC converts its request at the edge
//! ([`super::convert`]), checks the request limits (RESOURCE_EXHAUSTED),
//! runs the domain code on a worker ([`super::calls`]: concurrency limit,
//! cancellation when the client goes away, our own deadline, logs) and maps
//! [`crate::Error`] onto status codes. Streams send each event as the work
//! produces it. The standard `grpc.health.v1` health service reports
//! SERVING, and server reflection lists our service. The server keeps no
//! state between calls: replicas behind a gRPC load balancer scale it out.

use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::task::{Context, Poll};

use tokio::net::TcpListener;
use tokio::sync::mpsc;
use tokio_stream::wrappers::UnboundedReceiverStream;
use tokio_stream::Stream;
use tonic::{Code, Request, Response, Status};

use super::calls::{status, Call, CancelOnDrop, Metrics, ServerConfig, Shared};
use super::codes::DocumentedCodes;
use super::convert;
use super::figures;
use super::pb;
use super::pb::waterbed_service_server::{WaterbedService as WaterbedApi, WaterbedServiceServer};
use crate::design::{design_with, MAX_ENVELOPE_CASES, MAX_ENVELOPE_WORKERS, MAX_SWEEP_VALUES};
use crate::job::{add_report_sections, run_bench, run_fit_prototype, run_stein, run_sweep_job};
use crate::limits::{fit_cloud, plant_floor, MAX_CLOUD_POINTS};
use crate::lti::MAX_ORDER;

/// Largest grid (and point cloud) a request may ask for.
pub const MAX_GRID_POINTS: u64 = crate::lti::MAX_GRID_POINTS as u64;

/// Largest encoded request accepted, bytes.
pub const MAX_MESSAGE_BYTES: usize = 16 * 1024 * 1024;

/// The `waterbed.v1.WaterbedService` implementation; it keeps no state between
/// calls (only the worker limit and counters).
#[derive(Debug, Clone)]
pub struct WaterbedService {
    shared: Arc<Shared>,
}

impl Default for WaterbedService {
    fn default() -> Self {
        Self::new(ServerConfig::default())
    }
}

impl WaterbedService {
    /// A service with `config`, and no call in flight.
    pub fn new(config: ServerConfig) -> Self {
        WaterbedService {
            shared: Arc::new(Shared::new(config)),
        }
    }

    /// The server's counters (active jobs, cancellations, checks …).
    pub fn metrics(&self) -> Arc<Metrics> {
        self.shared.metrics.clone()
    }
}

fn check_count(field: &str, n: u64, limit: u64, what: &str) -> Result<(), Status> {
    if n > limit {
        return Err(super::calls::limit_status(
            field,
            &format!("{n} {what} requested; the limit is {limit}"),
        ));
    }
    Ok(())
}

fn check_points(field: &str, points: u64) -> Result<(), Status> {
    check_count(field, points, MAX_GRID_POINTS, "points")
}

/// Order of each block and of the whole loop ≤ [`MAX_ORDER`].
/// [`check_order`] for a design's `plant` and each of its `plants`.
fn check_plant_orders(plant: Option<&pb::Loop>, plants: &[pb::Loop]) -> Result<(), Status> {
    check_order(plant, "plant")?;
    for (i, p) in plants.iter().enumerate() {
        check_order(Some(p), &format!("plants[{i}]"))?;
    }
    Ok(())
}

fn check_order(l: Option<&pb::Loop>, path: &str) -> Result<(), Status> {
    use pb::block::Kind;
    let Some(l) = l else { return Ok(()) };
    let limit = MAX_ORDER as u64;
    let mut total = 0u64;
    for (i, b) in l.blocks.iter().enumerate() {
        let (field, order) = match &b.kind {
            Some(Kind::Tf(tf)) => (
                "tf.den",
                tf.den.len().max(tf.num.len()).saturating_sub(1) as u64,
            ),
            Some(Kind::Zpk(z)) => ("zpk.poles", z.poles.len().max(z.zeros.len()) as u64),
            Some(Kind::Ss(ss)) => ("ss.a", ss.a.len() as u64),
            Some(Kind::ShortPeriod(_)) => ("short_period", 2),
            _ => continue,
        };
        check_count(
            &format!("{path}.blocks[{i}].{field}"),
            order,
            limit,
            "states (order)",
        )?;
        total += order;
    }
    check_count(path, total, limit, "states (loop order)")
}

/// The final `Result` of a call, logged with its code; successful replies
/// carry the request id in `x-request-id`.
fn respond<T>(call: &Call, out: Result<T, Status>) -> Result<Response<T>, Status> {
    call.finish(out.as_ref().map_or_else(Status::code, |_| Code::Ok));
    let id = tonic::metadata::MetadataValue::try_from(call.id.as_str()).ok();
    match out {
        Ok(v) => {
            let mut r = Response::new(v);
            if let Some(id) = id {
                r.metadata_mut().insert("x-request-id", id);
            }
            Ok(r)
        }
        Err(mut s) => {
            if let Some(id) = id {
                s.metadata_mut().insert("x-request-id", id);
            }
            Err(s)
        }
    }
}

impl WaterbedService {
    /// Every unary RPC: the call is begun (request id, span, metrics), its
    /// work is cancelled if the client goes away (the guard), `work` runs
    /// on the request, and the outcome is logged and answered.
    async fn unary<Req, Rep>(
        &self,
        method: &'static str,
        request: Request<Req>,
        work: impl AsyncFnOnce(&Call, Req) -> Result<Rep, Status>,
    ) -> Result<Response<Rep>, Status> {
        let call = self.shared.begin(method, &request);
        let _guard = call.guard();
        let out = work(&call, request.into_inner()).await;
        respond(&call, out)
    }
}

/// A response stream that cancels its call's work when tonic drops it (the
/// client cancelled or disconnected).
pub struct GuardedStream<T> {
    inner: UnboundedReceiverStream<Result<T, Status>>,
    _guard: CancelOnDrop,
}

impl<T> Stream for GuardedStream<T> {
    type Item = Result<T, Status>;
    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        Pin::new(&mut self.inner).poll_next(cx)
    }
}

/// Spawns `work` (which sends events on the channel and returns its last
/// event or an error) and returns the guarded stream of its events.
fn stream_of<T, F, Fut>(call: Call, work: F) -> Response<GuardedStream<T>>
where
    T: Send + 'static,
    F: FnOnce(Arc<Call>, mpsc::UnboundedSender<Result<T, Status>>) -> Fut + Send + 'static,
    Fut: std::future::Future<Output = Result<T, Status>> + Send + 'static,
{
    let (tx, rx) = mpsc::unbounded_channel();
    let guard = call.guard();
    let call = Arc::new(call);
    tokio::spawn(async move {
        let out = work(call.clone(), tx.clone()).await;
        call.finish(out.as_ref().map_or_else(Status::code, |_| Code::Ok));
        // A closed channel means the client has gone: nothing to tell.
        let _ = tx.send(out);
    });
    Response::new(GuardedStream {
        inner: UnboundedReceiverStream::new(rx),
        _guard: guard,
    })
}

/// The progress hook of a stream: each outer iteration as a
/// `DesignProgress` event (`index` counting them), wrapped by `event` into
/// the stream's response and sent live.
fn progress_sender<T: Send + 'static>(
    tx: mpsc::UnboundedSender<Result<T, Status>>,
    event: impl Fn(pb::DesignProgress) -> T + Send + Sync + 'static,
) -> impl Fn(&crate::design::Progress) + Send + Sync + 'static {
    let sent = AtomicU64::new(0);
    move |p| {
        let i = sent.fetch_add(1, Ordering::Relaxed);
        // A closed channel means the client has gone; the drop guard
        // cancels the work.
        let _ = tx.send(Ok(event(convert::design_progress(p, i))));
    }
}

/// A design reply with its figures (when asked for).
fn design_reply(
    report: &crate::design::DesignReport,
    figures: Option<crate::Result<Vec<crate::plot::Figure>>>,
) -> pb::DesignResponse {
    let mut reply = convert::design_report(report);
    if let Some(f) = figures {
        reply.figures = figures::or_warning(f, &mut reply.warnings);
    }
    reply
}

/// Validation of a stream request that builds models (pole finding: CPU
/// work): on a worker, under the worker limit, the deadline and the
/// cancellation, before the stream starts, so that its errors are the
/// call's status. The guard cancels it if the client goes away meanwhile.
async fn validate_on_worker<T, F>(call: &Call, f: F) -> Result<T, Status>
where
    T: Send + 'static,
    F: FnOnce() -> crate::Result<T> + Send + 'static,
{
    let guard = call.guard();
    let out = call.run(move |_| f()).await;
    guard.disarm();
    out
}

/// Validation failures of a stream request, before any work: logged and
/// returned as the call's status.
fn reject<T>(call: &Call, s: Status) -> Result<T, Status> {
    call.finish(s.code());
    Err(s)
}

#[tonic::async_trait]
impl WaterbedApi for WaterbedService {
    type DesignStreamStream = GuardedStream<pb::DesignStreamResponse>;
    type SweepStream = GuardedStream<pb::SweepResponse>;
    type EnvelopeStream = GuardedStream<pb::EnvelopeResponse>;
    type BenchOptimizersStream = GuardedStream<pb::BenchOptimizersResponse>;

    async fn analyze(
        &self,
        request: Request<pb::AnalyzeRequest>,
    ) -> Result<Response<pb::AnalyzeResponse>, Status> {
        self.unary("Analyze", request, async |call, r| {
            if let Some(g) = &r.grid {
                check_points("grid.points", u64::from(g.points))?;
            }
            check_order(r.r#loop.as_ref(), "loop")?;
            let job = convert::analyze_job(&r).map_err(status)?;
            let plots = r.plots;
            let (out, figures) = call
                .run(move |_| {
                    let out = crate::job::run_analyze(&job)?;
                    let figures = plots.then(|| figures::analyze(&job, &out));
                    Ok((out, figures))
                })
                .await?;
            let mut report = convert::analyze_output(&out);
            if let Some(f) = figures {
                report.figures = figures::or_warning(f, &mut report.warnings);
            }
            Ok(report)
        })
        .await
    }

    async fn limit(
        &self,
        request: Request<pb::LimitRequest>,
    ) -> Result<Response<pb::LimitResponse>, Status> {
        self.unary("Limit", request, async |call, r| {
            check_order(r.plant.as_ref(), "plant")?;
            let spec = match &r.plant {
                Some(p) => Some(convert::loop_spec(Some(p), "plant").map_err(status)?),
                None => None,
            };
            // The plant's poles and floors: CPU work, on a worker.
            let plant = call
                .run(move |_| match spec {
                    Some(s) => {
                        let p = s.to_open_loop("plant")?;
                        let p_u: f64 = crate::analysis::unstable_poles(&p)
                            .iter()
                            .map(|z| z.re)
                            .sum();
                        Ok(Some((p_u, plant_floor(&p)?)))
                    }
                    None => Ok(None),
                })
                .await?;
            let mut job = convert::stein_job(&r);
            if let (None, Some((p_u, _))) = (job.p_u, &plant) {
                job.p_u = Some(*p_u);
            }
            let out = run_stein(&job).map_err(status)?;
            let mut report = convert::stein_report(&out);
            report.floor = plant.map(|(_, f)| convert::floor(&f));
            Ok(report)
        })
        .await
    }

    async fn fit_cloud(
        &self,
        request: Request<pb::FitCloudRequest>,
    ) -> Result<Response<pb::FitCloudResponse>, Status> {
        self.unary("FitCloud", request, async |call, r| {
            check_count(
                "points",
                r.points.len() as u64,
                MAX_CLOUD_POINTS as u64,
                "points",
            )?;
            let job = convert::fit_cloud_job(&r);
            let plots = r.plots;
            let (fit, figures) = call
                .run(move |_| {
                    let fit = fit_cloud(&job.points)?;
                    let figures = plots.then(|| figures::cloud(&job.points, &fit));
                    Ok((fit, figures))
                })
                .await?;
            let mut reply = convert::cloud_fit(&fit);
            if let Some(f) = figures {
                reply.figures = figures::or_warning(f, &mut reply.warnings);
            }
            Ok(reply)
        })
        .await
    }

    async fn fit_prototype(
        &self,
        request: Request<pb::FitPrototypeRequest>,
    ) -> Result<Response<pb::FitPrototypeResponse>, Status> {
        self.unary("FitPrototype", request, async |call, r| {
            if let Some(g) = &r.frequencies {
                check_points("frequencies.points", u64::from(g.points))?;
            }
            check_order(r.r#loop.as_ref(), "loop")?;
            let job = convert::fit_prototype_job(&r).map_err(status)?;
            let out = call.run(move |_| run_fit_prototype(&job)).await?;
            Ok(convert::prototype_fit(&out))
        })
        .await
    }

    async fn design(
        &self,
        request: Request<pb::DesignRequest>,
    ) -> Result<Response<pb::DesignResponse>, Status> {
        self.unary("Design", request, async |call, r| {
            check_plant_orders(r.plant.as_ref(), &r.plants)?;
            let job = convert::design_job(&r).map_err(status)?;
            let plots = r.plots;
            let (report, figures) = call
                .run(move |c| {
                    let problem = job.to_problem()?;
                    let mut report = design_with(&problem, &c)?;
                    add_report_sections(&problem, &job.report_sections(), &mut report);
                    let figures = plots.then(|| figures::design(&problem, &report));
                    Ok((report, figures))
                })
                .await?;
            Ok(design_reply(&report, figures))
        })
        .await
    }

    async fn design_stream(
        &self,
        request: Request<pb::DesignStreamRequest>,
    ) -> Result<Response<Self::DesignStreamStream>, Status> {
        use pb::design_stream_response::Event;
        let call = self.shared.begin("DesignStream", &request);
        let design = pb::DesignRequest::from(request.get_ref().clone());
        if let Err(s) = check_plant_orders(design.plant.as_ref(), &design.plants) {
            return reject(&call, s);
        }
        let problem = match convert::design_job(&design) {
            Ok(job) => {
                let sections = job.report_sections();
                validate_on_worker(&call, move || {
                    let p = job.to_problem()?;
                    p.validate()?;
                    Ok((p, sections))
                })
                .await
            }
            Err(e) => Err(status(e)),
        };
        let (problem, sections) = match problem {
            Ok(p) => p,
            Err(s) => return reject(&call, s),
        };
        let plots = design.plots;
        Ok(stream_of(call, move |call, tx| async move {
            let (report, figures) = call
                .run(move |control| {
                    let control =
                        control.with_progress(progress_sender(tx, |p| pb::DesignStreamResponse {
                            event: Some(Event::Progress(p)),
                        }));
                    let mut report = design_with(&problem, &control)?;
                    add_report_sections(&problem, &sections, &mut report);
                    let figures = plots.then(|| figures::design(&problem, &report));
                    Ok((report, figures))
                })
                .await?;
            Ok(pb::DesignStreamResponse {
                event: Some(Event::Report(design_reply(&report, figures))),
            })
        }))
    }

    async fn sweep(
        &self,
        request: Request<pb::SweepRequest>,
    ) -> Result<Response<Self::SweepStream>, Status> {
        let call = self.shared.begin("Sweep", &request);
        let r = request.get_ref();
        let checked = check_count(
            "values",
            r.values.len() as u64,
            MAX_SWEEP_VALUES as u64,
            "values",
        )
        .and_then(|_| check_order(r.base.as_ref().and_then(|b| b.plant.as_ref()), "base.plant"));
        if let Err(s) = checked {
            return reject(&call, s);
        }
        let job = match convert::sweep_job(r) {
            Ok(job) => validate_on_worker(&call, move || job.to_domain().map(|_| job)).await,
            Err(e) => Err(status(e)),
        };
        let job = match job {
            Ok(j) => j,
            Err(s) => return reject(&call, s),
        };
        // The trade-off figure plots M_s against Ω₁: only for Ω₁ sweeps.
        let plots = r.plots && job.sweep.variable == crate::job::SweepVariableSpec::Omega1;
        Ok(stream_of(call, move |call, tx| async move {
            let last = call
                .run(move |control| {
                    let mut last = None;
                    let points = run_sweep_job(&job, &control, |p| {
                        // Every point but the last now; the last is the
                        // stream's final event.
                        if let Some(prev) = last.replace(convert::sweep_point(p)) {
                            let _ = tx.send(Ok(prev));
                        }
                    })?;
                    if let (true, Some(l)) = (plots, last.as_mut()) {
                        l.figures = figures::sweep(&points).map_or_else(
                            |e| {
                                tracing::warn!(error = %e, "trade-off figure not drawn");
                                Vec::new()
                            },
                            |f| figures::to_pb(&f),
                        );
                    }
                    Ok(last)
                })
                .await?;
            last.ok_or_else(|| status(crate::Error::invalid("values", "no values to sweep")))
        }))
    }

    async fn envelope(
        &self,
        request: Request<pb::EnvelopeRequest>,
    ) -> Result<Response<Self::EnvelopeStream>, Status> {
        use pb::envelope_response::Event;
        let call = self.shared.begin("Envelope", &request);
        let r = request.get_ref();
        // Each case's order is checked with the case (a bad case is a
        // result with `error` set; the other cases go on).
        if let Err(s) = check_count(
            "cases",
            r.cases.len() as u64,
            MAX_ENVELOPE_CASES as u64,
            "cases",
        ) {
            return reject(&call, s);
        }
        let workers = self.shared.config.workers.clamp(1, MAX_ENVELOPE_WORKERS);
        let plots = r.plots;
        let job = match convert::envelope_job(r, workers) {
            Ok(j) => j,
            Err(e) => return reject(&call, status(e)),
        };
        // Building up to 10⁴ models (their poles) is CPU work: on a worker,
        // once, before the stream starts (job-level errors fail the call).
        let gains_over = (!r.gains_over.is_empty()).then(|| r.gains_over.clone());
        let prepared = match validate_on_worker(&call, move || job.prepare()).await {
            Ok(d) => d,
            Err(s) => return reject(&call, s),
        };
        if let Err(e) = prepared.check_gains_variable(gains_over.as_deref()) {
            return reject(&call, status(e));
        }
        Ok(stream_of(call, move |call, tx| async move {
            let progress = progress_sender(tx.clone(), |p| pb::EnvelopeResponse {
                event: Some(Event::Progress(p)),
            });
            // As many threads as there are free workers, `workers` at most.
            let (prepared, outcome, independent) = call
                .run_wide(workers, move |control, threads| {
                    let control = control.with_progress(progress);
                    let outcome = crate::job::run_prepared(&prepared, threads, &control, |c| {
                        let e = Event::Case(convert::case_result(c));
                        let _ = tx.send(Ok(pb::EnvelopeResponse { event: Some(e) }));
                    })?;
                    let independent = independent_for_figure(&prepared, plots, threads, &control)?;
                    Ok((prepared, outcome, independent))
                })
                .await?;
            let mut summary = convert::envelope_summary(&outcome);
            if plots {
                let own = match independent {
                    Some(Err(e)) => {
                        summary.warnings.push(format!(
                            "gains figure not drawn: the independent designs failed: {e}"
                        ));
                        None
                    }
                    other => other.and_then(Result::ok),
                };
                let figures =
                    figures::envelope(&prepared, &outcome, own.as_ref(), gains_over.as_deref());
                summary.figures = figures::or_warning(figures, &mut summary.warnings);
            }
            Ok(pb::EnvelopeResponse {
                event: Some(Event::Summary(summary)),
            })
        }))
    }

    async fn bench_optimizers(
        &self,
        request: Request<pb::BenchOptimizersRequest>,
    ) -> Result<Response<Self::BenchOptimizersStream>, Status> {
        use pb::bench_optimizers_response::Event;
        let call = self.shared.begin("BenchOptimizers", &request);
        let r = request.get_ref();
        let job = convert::bench_job(r);
        if let Err(e) = job.suite_name() {
            return reject(&call, status(e));
        }
        let plots = r.plots;
        Ok(stream_of(call, move |call, tx| async move {
            // One design at a time on one worker: the wall times compare.
            let outcome = call
                .run(move |control| {
                    run_bench(&job, &control, |run| {
                        let e = Event::Run(convert::bench_run(run));
                        let _ = tx.send(Ok(pb::BenchOptimizersResponse { event: Some(e) }));
                    })
                })
                .await?;
            let mut summary = convert::bench_summary(&outcome);
            if plots {
                let figure = crate::plot::profile_figure(&outcome.profile).map(|f| vec![f]);
                summary.figures = figures::or_warning(figure, &mut summary.warnings);
            }
            Ok(pb::BenchOptimizersResponse {
                event: Some(Event::Summary(summary)),
            })
        }))
    }
}

/// The per-case optima the `gains` figure of a scheduled envelope sets its
/// law beside: each case designed on its own (streamed to nobody; only
/// when the figures are asked for, as they cost a design per case). None
/// for an unscheduled envelope or without `plots`; an error other than an
/// interrupt is kept for the figure's warning rather than failing the call.
fn independent_for_figure(
    prepared: &crate::job::PreparedEnvelope,
    plots: bool,
    threads: usize,
    control: &crate::design::RunControl,
) -> Result<Option<crate::Result<crate::design::EnvelopeOutcome>>, crate::Error> {
    if !plots || !prepared.draws_gains() {
        return Ok(None);
    }
    match crate::job::run_independent(prepared, threads, control, |_| {}) {
        Err(e) if e.is_interrupt() => Err(e),
        r => Ok(Some(r)),
    }
}

/// Serves `service` on an already bound listener until `shutdown`
/// resolves; then stops accepting, lets in-flight calls finish for the
/// configured drain time, cancels what is left and returns. Health reports
/// SERVING for the whole server and for `waterbed.v1.WaterbedService`; reflection
/// (v1 and v1alpha) serves our descriptor set and the health one.
pub async fn serve_service<F>(
    listener: TcpListener,
    service: WaterbedService,
    shutdown: F,
) -> Result<(), Box<dyn std::error::Error + Send + Sync>>
where
    F: std::future::Future<Output = ()> + Send,
{
    let (health_reporter, health_service) = tonic_health::server::health_reporter();
    health_reporter
        .set_serving::<WaterbedServiceServer<WaterbedService>>()
        .await;
    // Both reflection versions: grpcurl ≤ 1.8 and Python's
    // grpcio-reflection ask v1alpha, newer clients v1.
    let descriptors = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    let reflection = descriptors().build_v1()?;
    let reflection_v1alpha = descriptors().build_v1alpha()?;
    let shared = service.shared.clone();
    let waterbed = WaterbedServiceServer::new(service)
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES);
    let (signalled_tx, signalled_rx) = tokio::sync::oneshot::channel::<()>();
    let incoming = tonic::transport::server::TcpIncoming::from(listener).with_nodelay(Some(true));
    let server = tonic::transport::Server::builder()
        .add_service(health_service)
        .add_service(reflection)
        .add_service(reflection_v1alpha)
        .add_service(DocumentedCodes(waterbed))
        // TCP_NODELAY: small replies must not wait for Nagle's algorithm and
        // the peer's delayed ACK (~40 ms per call otherwise).
        .serve_with_incoming_shutdown(incoming, async move {
            shutdown.await;
            let _ = signalled_tx.send(());
        });
    tokio::pin!(server);
    tokio::select! {
        // The signal first: the drain below is then always logged.
        biased;
        _ = signalled_rx => {}
        r = &mut server => return Ok(r?),
    }
    let drain = shared.config.drain;
    tracing::info!(
        drain_s = drain.as_secs_f64(),
        "shutting down: draining in-flight calls"
    );
    match tokio::time::timeout(drain, &mut server).await {
        Ok(r) => r?,
        Err(_) => {
            let n = shared.cancel_all();
            tracing::warn!(
                calls = n,
                "drain time over: cancelling the calls still running"
            );
            // Cancelled work stops within one SOCP solve; give the
            // cancelled calls a moment to send their status.
            if tokio::time::timeout(std::time::Duration::from_secs(2), &mut server)
                .await
                .is_err()
            {
                tracing::warn!("calls still open after cancellation; exiting anyway");
            }
        }
    }
    Ok(())
}

/// [`serve_service`] with the default configuration.
pub async fn serve_with_shutdown<F>(
    listener: TcpListener,
    shutdown: F,
) -> Result<(), Box<dyn std::error::Error + Send + Sync>>
where
    F: std::future::Future<Output = ()> + Send,
{
    serve_service(listener, WaterbedService::default(), shutdown).await
}

/// Resolves at SIGINT (Ctrl-C) or SIGTERM.
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tracing::debug!("waiting for SIGINT or SIGTERM");
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(e) => {
                tracing::warn!(error = %e, "cannot listen for SIGTERM; only SIGINT stops the server");
                let _ = tokio::signal::ctrl_c().await;
            }
        }
        tracing::info!("shutdown signal received");
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// Binds `addr` and serves until SIGINT or SIGTERM, then drains.
pub async fn serve(
    addr: SocketAddr,
    config: ServerConfig,
) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let listener = TcpListener::bind(addr).await?;
    tracing::info!(
        addr = %listener.local_addr()?,
        workers = config.workers,
        "serving waterbed.v1.WaterbedService"
    );
    serve_service(listener, WaterbedService::new(config), shutdown_signal()).await
}

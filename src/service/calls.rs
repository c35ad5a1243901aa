//! What every call shares: its id and deadline, the worker pool it runs
//! on, the cancellation that follows the client, the status codes, the
//! logs and the counters.
//!
//! - **Workers**: CPU-bound work — validation that builds models included —
//!   runs on tokio's blocking pool, at most `workers` permits at once (a
//!   semaphore; further calls queue, and a queued call whose deadline passes
//!   gets DEADLINE_EXCEEDED). An envelope's threads each hold a permit.
//! - **Interruption**: each job installs the call's
//!   [`Watch`] (flag and deadline) on its
//!   thread (and an envelope on each of its pool's threads), so root
//!   finding, quadratures and sweeps that poll
//!   [`interrupt::requested`] stop,
//!   and a result finished past the interrupt becomes CANCELLED or
//!   DEADLINE_EXCEEDED.
//! - **Cancellation**: each call owns a flag; a [`CancelOnDrop`] guard held
//!   by the handler (unary calls) or by the response stream (streams) sets it
//!   when tonic drops either — i.e. when the client goes away — and the
//!   domain code stops at its next check ([`crate::design::RunControl`]).
//! - **Deadline**: tonic's own timeout answers CANCELLED, so the client's
//!   `grpc-timeout` becomes a deadline of our own at
//!   [`DEADLINE_FRACTION`] of it, checked between SOCP solves, answered with
//!   DEADLINE_EXCEEDED before tonic's fires.
//! - **Logs**: one tracing span per call with the request id (the client's
//!   `x-request-id`, else a counter), method, duration and status code.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tonic::{Code, Status};

use crate::design::RunControl;
use crate::numerics::interrupt::{self, Watch};
use crate::Error;

/// The share of the client's timeout our own deadline uses, so that the
/// answer (DEADLINE_EXCEEDED) leaves before tonic's timer (CANCELLED).
pub const DEADLINE_FRACTION: f64 = 0.9;

/// Longest wait, past the deadline, for the work to stop and give its own
/// answer.
pub const DEADLINE_GRACE: Duration = Duration::from_millis(100);

/// Server settings.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Jobs computed at once (default: the machine's cores).
    pub workers: usize,
    /// After SIGINT/SIGTERM: how long in-flight calls may finish before
    /// they are cancelled.
    pub drain: Duration,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            workers: crate::job::default_workers(),
            drain: Duration::from_secs(10),
        }
    }
}

/// Counters of the server's work (shared by all calls; for tests, logs and
/// load runs).
#[derive(Debug, Default)]
pub struct Metrics {
    /// Jobs currently computing on a worker.
    pub active: AtomicUsize,
    /// Calls received.
    pub calls: AtomicU64,
    /// Jobs that stopped because the client went away.
    pub cancelled: AtomicU64,
    /// Jobs that stopped at their deadline.
    pub deadline_exceeded: AtomicU64,
    /// Cancellation/deadline checks made by running jobs (grows while work
    /// goes on, stops growing when it stops).
    pub checks: Arc<AtomicU64>,
}

/// State shared by all calls of one server.
#[derive(Debug)]
pub struct Shared {
    /// The server's settings.
    pub config: ServerConfig,
    /// The server's counters.
    pub metrics: Arc<Metrics>,
    permits: Arc<Semaphore>,
    next_id: AtomicU64,
    /// Cancellation flags of the calls in flight (to cancel them all when
    /// the drain time is over).
    in_flight: Mutex<HashMap<u64, Arc<AtomicBool>>>,
}

impl Shared {
    /// State for a server with `config` (at least one worker).
    pub fn new(config: ServerConfig) -> Self {
        let workers = config.workers.max(1);
        Shared {
            config,
            metrics: Arc::new(Metrics::default()),
            permits: Arc::new(Semaphore::new(workers)),
            next_id: AtomicU64::new(1),
            in_flight: Mutex::new(HashMap::new()),
        }
    }

    /// Cancels every call in flight (end of the drain time).
    pub fn cancel_all(&self) -> usize {
        let map = match self.in_flight.lock() {
            Ok(m) => m,
            Err(p) => p.into_inner(),
        };
        for f in map.values() {
            f.store(true, Ordering::Relaxed);
        }
        map.len()
    }

    /// Starts a call: id, deadline from `grpc-timeout`, cancellation flag.
    pub fn begin<T>(self: &Arc<Self>, method: &'static str, req: &tonic::Request<T>) -> Call {
        let key = self.next_id.fetch_add(1, Ordering::Relaxed);
        let id = req
            .metadata()
            .get("x-request-id")
            .and_then(|v| v.to_str().ok())
            .filter(|s| !s.is_empty() && s.len() <= 128)
            .map_or_else(|| format!("wb-{key}"), str::to_string);
        let timeout = req
            .metadata()
            .get("grpc-timeout")
            .and_then(|v| v.to_str().ok())
            .and_then(parse_grpc_timeout);
        let started = Instant::now();
        let deadline = timeout.map(|t| started + t.mul_f64(DEADLINE_FRACTION));
        let cancel = Arc::new(AtomicBool::new(false));
        if let Ok(mut m) = self.in_flight.lock() {
            m.insert(key, cancel.clone());
        }
        self.metrics.calls.fetch_add(1, Ordering::Relaxed);
        let span = tracing::info_span!("rpc", id = %id, method);
        span.in_scope(|| {
            tracing::info!(
                timeout_ms = timeout.map(|t| t.as_secs_f64() * 1e3),
                "call started"
            )
        });
        Call {
            shared: self.clone(),
            key,
            id,
            method,
            started,
            deadline,
            cancel,
            span,
        }
    }
}

/// One call in flight.
#[derive(Debug)]
pub struct Call {
    shared: Arc<Shared>,
    key: u64,
    /// Request id: the client's `x-request-id` (≤ 128 bytes), else `wb-N`.
    pub id: String,
    /// The RPC's name.
    pub method: &'static str,
    /// When the call began.
    pub started: Instant,
    /// Our deadline: [`DEADLINE_FRACTION`] of the client's `grpc-timeout`, if it sent one.
    pub deadline: Option<Instant>,
    /// Set to cancel the call's work.
    pub cancel: Arc<AtomicBool>,
    /// The tracing span of the call.
    pub span: tracing::Span,
}

impl Call {
    /// The guard that cancels this call's work when dropped.
    pub fn guard(&self) -> CancelOnDrop {
        CancelOnDrop(Some(self.cancel.clone()))
    }

    /// The domain's view of this call: its flag and deadline.
    pub fn control(&self) -> RunControl {
        RunControl::new()
            .with_cancel(self.cancel.clone())
            .with_deadline(self.deadline)
            .with_check_counter(self.shared.metrics.checks.clone())
    }

    /// Logs the end of the call with its status code.
    pub fn finish(&self, code: Code) {
        let _e = self.span.enter();
        let ms = self.started.elapsed().as_secs_f64() * 1e3;
        if code == Code::Ok {
            tracing::info!(elapsed_ms = ms, code = ?code, "call finished");
        } else {
            tracing::warn!(elapsed_ms = ms, code = ?code, "call failed");
        }
    }

    /// The thread-local watch of this call's work (its flag and deadline),
    /// installed on every thread that computes for it.
    pub fn watch(&self) -> Watch {
        Watch {
            cancel: Some(self.cancel.clone()),
            deadline: self.deadline,
        }
    }

    /// Waits for one worker permit, within the deadline.
    async fn permit(&self) -> Result<OwnedSemaphorePermit, Status> {
        let permits = self.shared.permits.clone();
        match self.deadline {
            Some(d) => tokio::time::timeout_at(d.into(), permits.acquire_owned())
                .await
                .map_err(|_| {
                    Status::deadline_exceeded("the deadline passed while waiting for a worker")
                })?,
            None => permits.acquire_owned().await,
        }
        .map_err(|_| Status::unavailable("the server is shutting down"))
    }

    /// Runs `f` on a worker (waiting for one, within the deadline). `f`
    /// gets the call's [`RunControl`]; domain errors become statuses. The
    /// call's [`Watch`] is installed on the worker thread, so long numerical
    /// loops stop at the cancel or the deadline; a result computed after
    /// either is replaced by CANCELLED or DEADLINE_EXCEEDED (it may be
    /// partial).
    pub async fn run<T, F>(&self, f: F) -> Result<T, Status>
    where
        T: Send + 'static,
        F: FnOnce(RunControl) -> Result<T, Error> + Send + 'static,
    {
        self.run_wide(1, move |c, _| f(c)).await
    }

    /// [`run`](Self::run) for work that spreads over threads: it waits for
    /// one permit, then takes up to `most - 1` more that are free at once
    /// (never waiting for them), and `f` gets the number held — the
    /// threads it may use — so that the server's computing threads never
    /// exceed its worker limit.
    pub async fn run_wide<T, F>(&self, most: usize, f: F) -> Result<T, Status>
    where
        T: Send + 'static,
        F: FnOnce(RunControl, usize) -> Result<T, Error> + Send + 'static,
    {
        let mut permit = self.permit().await?;
        while permit.num_permits() < most.max(1) {
            match self.shared.permits.clone().try_acquire_owned() {
                Ok(p) => permit.merge(p),
                Err(_) => break,
            }
        }
        let metrics = self.shared.metrics.clone();
        let control = self.control();
        let watch = self.watch();
        let span = self.span.clone();
        let job = tokio::task::spawn_blocking(move || {
            let threads = permit.num_permits();
            let _permit = permit;
            let _e = span.enter();
            let _active = Active::new(&metrics);
            let _watch = interrupt::watch(watch);
            let out = f(control, threads).and_then(|v| interrupt::check().map(|()| v));
            match &out {
                Err(Error::Cancelled { .. }) => {
                    metrics.cancelled.fetch_add(1, Ordering::Relaxed);
                    tracing::info!("work stopped: the client went away");
                }
                Err(Error::DeadlineExceeded { .. }) => {
                    metrics.deadline_exceeded.fetch_add(1, Ordering::Relaxed);
                }
                _ => {}
            }
            out
        });
        let joined = match self.deadline {
            Some(d) => {
                tokio::pin!(job);
                match tokio::time::timeout_at(d.into(), &mut job).await {
                    Ok(j) => j,
                    // Work that polls stops within a moment: its own answer
                    // then says so. The answer leaves after at most half of
                    // the time left before tonic's own timer (the remaining
                    // tenth of the client's timeout), even if the work has
                    // not seen the deadline yet (it keeps its permit until
                    // it stops).
                    Err(_) => {
                        let left = d.saturating_duration_since(self.started);
                        let grace =
                            left.mul_f64((1.0 - DEADLINE_FRACTION) / DEADLINE_FRACTION / 2.0);
                        tokio::time::timeout(grace.min(DEADLINE_GRACE), &mut job)
                            .await
                            .map_err(|_| {
                                Status::deadline_exceeded(
                                    "the deadline passed before the work finished",
                                )
                            })?
                    }
                }
            }
            None => job.await,
        };
        joined
            .map_err(|e| Status::internal(format!("worker failed: {e}")))?
            .map_err(status)
    }
}

impl Drop for Call {
    fn drop(&mut self) {
        if let Ok(mut m) = self.shared.in_flight.lock() {
            m.remove(&self.key);
        }
    }
}

/// Counts a job as active while alive (also when the job panics).
struct Active<'a>(&'a Metrics);

impl<'a> Active<'a> {
    fn new(m: &'a Metrics) -> Self {
        m.active.fetch_add(1, Ordering::SeqCst);
        Active(m)
    }
}

impl Drop for Active<'_> {
    fn drop(&mut self) {
        self.0.active.fetch_sub(1, Ordering::SeqCst);
    }
}

/// Sets the flag when dropped: held by whatever tonic drops when the client
/// goes away (the handler's future, the response stream).
#[derive(Debug)]
pub struct CancelOnDrop(Option<Arc<AtomicBool>>);

impl CancelOnDrop {
    /// Drops the guard without cancelling (the work goes on elsewhere,
    /// e.g. in a stream that holds its own guard).
    pub fn disarm(mut self) {
        self.0 = None;
    }
}

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        if let Some(flag) = &self.0 {
            flag.store(true, Ordering::Relaxed);
        }
    }
}

/// Error domain of the `google.rpc.ErrorInfo` details.
pub const ERROR_DOMAIN: &str = "waterbed.v1";

/// Domain error → status, keeping the field path in the message:
/// `InvalidInput` → INVALID_ARGUMENT, `Precondition` → FAILED_PRECONDITION,
/// `Cancelled` → CANCELLED, `DeadlineExceeded` → DEADLINE_EXCEEDED,
/// `Numerical` → INTERNAL (never expected on valid input). The standard
/// `google.rpc` details ride along: `ErrorInfo` (reason `INVALID_INPUT`,
/// `PRECONDITION`, `CANCELLED`, `DEADLINE_EXCEEDED` or `NUMERICAL`, domain
/// [`ERROR_DOMAIN`], the field path as metadata `field`) and, for the two
/// input kinds, `BadRequest.FieldViolation` or `PreconditionFailure` naming
/// the field path.
pub fn status(e: Error) -> Status {
    use tonic_types::{ErrorDetails, StatusExt};
    let message = e.to_string();
    let info = |reason: &str, field: Option<&str>| {
        let metadata: HashMap<String, String> = field
            .map(|f| [("field".to_string(), f.to_string())].into_iter().collect())
            .unwrap_or_default();
        (reason.to_string(), metadata)
    };
    let (code, mut details, (reason, metadata)) = match &e {
        Error::InvalidInput { field, reason } => (
            Code::InvalidArgument,
            ErrorDetails::with_bad_request_violation(field.clone(), reason.clone()),
            info("INVALID_INPUT", Some(field)),
        ),
        Error::Precondition { field, reason } => (
            Code::FailedPrecondition,
            ErrorDetails::with_precondition_failure_violation(
                "FIELD",
                field.clone(),
                reason.clone(),
            ),
            info("PRECONDITION", Some(field)),
        ),
        Error::Cancelled { .. } => (
            Code::Cancelled,
            ErrorDetails::new(),
            info("CANCELLED", None),
        ),
        Error::DeadlineExceeded { .. } => (
            Code::DeadlineExceeded,
            ErrorDetails::new(),
            info("DEADLINE_EXCEEDED", None),
        ),
        Error::Numerical { .. } => (Code::Internal, ErrorDetails::new(), info("NUMERICAL", None)),
    };
    details.set_error_info(reason, ERROR_DOMAIN, metadata);
    Status::with_error_details(code, message, details)
}

/// RESOURCE_EXHAUSTED for a request over a documented limit, `field:
/// description` as the message, with `ErrorInfo` (reason
/// `RESOURCE_LIMIT`, the field as metadata) and a `QuotaFailure` naming the
/// field.
pub fn limit_status(field: &str, description: &str) -> Status {
    use tonic_types::{ErrorDetails, StatusExt};
    let mut details = ErrorDetails::with_quota_failure_violation(field, description);
    let metadata: HashMap<String, String> = [("field".to_string(), field.to_string())].into();
    details.set_error_info("RESOURCE_LIMIT", ERROR_DOMAIN, metadata);
    Status::with_error_details(
        Code::ResourceExhausted,
        format!("{field}: {description}"),
        details,
    )
}

/// The `grpc-timeout` header: an ASCII integer of at most 8 digits and a
/// unit (H, M, S, m, u, n), per the gRPC HTTP/2 protocol.
pub fn parse_grpc_timeout(v: &str) -> Option<Duration> {
    if v.len() < 2 || v.len() > 9 {
        return None;
    }
    let (digits, unit) = v.split_at(v.len() - 1);
    let n: u64 = digits.parse().ok()?;
    Some(match unit {
        "H" => Duration::from_secs(n.checked_mul(3600)?),
        "M" => Duration::from_secs(n.checked_mul(60)?),
        "S" => Duration::from_secs(n),
        "m" => Duration::from_millis(n),
        "u" => Duration::from_micros(n),
        "n" => Duration::from_nanos(n),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grpc_timeout_header() {
        assert_eq!(parse_grpc_timeout("50m"), Some(Duration::from_millis(50)));
        assert_eq!(parse_grpc_timeout("2S"), Some(Duration::from_secs(2)));
        assert_eq!(parse_grpc_timeout("1H"), Some(Duration::from_secs(3600)));
        assert_eq!(parse_grpc_timeout("100u"), Some(Duration::from_micros(100)));
        assert_eq!(parse_grpc_timeout("7n"), Some(Duration::from_nanos(7)));
        assert_eq!(parse_grpc_timeout("5x"), None);
        assert_eq!(parse_grpc_timeout("m"), None);
        assert_eq!(parse_grpc_timeout("123456789S"), None);
        assert_eq!(parse_grpc_timeout("-5S"), None);
    }

    #[test]
    fn every_error_kind_has_its_code() {
        let cases = [
            (
                Error::invalid("loop.blocks[2].tf.den", "x"),
                Code::InvalidArgument,
            ),
            (Error::precondition("design", "x"), Code::FailedPrecondition),
            (Error::Cancelled { reason: "x".into() }, Code::Cancelled),
            (
                Error::DeadlineExceeded { reason: "x".into() },
                Code::DeadlineExceeded,
            ),
            (Error::numerical("x", "y"), Code::Internal),
        ];
        for (e, code) in cases {
            let s = status(e.clone());
            assert_eq!(s.code(), code);
            assert_eq!(s.message(), e.to_string());
        }
    }
}

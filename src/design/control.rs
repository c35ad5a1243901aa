//! Cooperative control of a running design: cancellation, a deadline and a
//! progress hook.
//!
//! A design runs for milliseconds to seconds; a caller that goes away (a
//! dropped gRPC stream) or whose deadline passes must stop it promptly. The
//! design checks [`RunControl::check`] between SOCP solves, between the
//! stability checks of the start sweep and at every outer iteration (an
//! argmin observer returns the error, which stops the executor), so the
//! work stops within one SOCP solve (≈ 0.1–1 ms) of the request. Progress is
//! reported once per outer iteration through [`RunControl::on_progress`].
//!
//! Plain types only (no tonic): the service sets the flag from a drop guard
//! and the deadline from the request's `grpc-timeout`.

use std::fmt;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::numerics::interrupt;

/// One outer iteration of the design search (argmin iteration of
/// Nelder–Mead or the particle swarm).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Progress {
    /// `nelder_mead`, `particle_swarm`, `polish` or `inner_only`.
    pub phase: &'static str,
    /// Outer run (Nelder–Mead start, or 0 swarm / 1 polish).
    pub run: usize,
    /// Iteration within the run (argmin's counter, 0-based).
    pub iteration: u64,
    /// Lead zero and pole of the best design so far, rad/s (empty for `pi`
    /// and `pid`).
    pub theta: Vec<f64>,
    /// Grid M_s bound of the best design so far (None before a stable one).
    pub ms: Option<f64>,
    /// k_i of the best design so far, 1/s.
    pub ki: Option<f64>,
    /// Outer cost evaluations so far.
    pub evaluations: u64,
    /// Since the start of the design, ms.
    pub elapsed_ms: f64,
}

type ProgressHook = Arc<dyn Fn(&Progress) + Send + Sync>;

/// Cancellation flag, deadline and progress hook of one design run.
/// Cloning shares the flag and the hook. The default never stops and
/// reports nothing.
#[derive(Clone, Default)]
pub struct RunControl {
    cancel: Option<Arc<AtomicBool>>,
    deadline: Option<Instant>,
    progress: Option<ProgressHook>,
    /// Checks made: lets a caller observe that the work goes on (or not).
    checks: Arc<AtomicU64>,
}

impl fmt::Debug for RunControl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("RunControl")
            .field("cancelled", &self.is_cancelled())
            .field("deadline", &self.deadline)
            .field("progress", &self.progress.is_some())
            .field("checks", &self.checks())
            .finish()
    }
}

impl RunControl {
    /// A control that never stops.
    pub fn new() -> Self {
        Self::default()
    }

    /// Stops when `flag` becomes true.
    pub fn with_cancel(mut self, flag: Arc<AtomicBool>) -> Self {
        self.cancel = Some(flag);
        self
    }

    /// Stops with [`Error::DeadlineExceeded`] once `deadline` has passed.
    pub fn with_deadline(mut self, deadline: Option<Instant>) -> Self {
        self.deadline = deadline;
        self
    }

    /// Calls `hook` once per outer iteration (from the design's thread).
    pub fn with_progress(mut self, hook: impl Fn(&Progress) + Send + Sync + 'static) -> Self {
        self.progress = Some(Arc::new(hook));
        self
    }

    /// The same flag, deadline and counter without the progress hook: for
    /// work whose outer iterations nobody follows (the independent cases
    /// of an envelope, which report per case instead).
    pub fn without_progress(&self) -> Self {
        Self {
            progress: None,
            ..self.clone()
        }
    }

    /// Counts the checks in `counter` (e.g. a server-wide counter, to see
    /// that work goes on or has stopped).
    pub fn with_check_counter(mut self, counter: Arc<AtomicU64>) -> Self {
        self.checks = counter;
        self
    }

    /// Whether the cancellation flag is set.
    pub fn is_cancelled(&self) -> bool {
        self.cancel
            .as_ref()
            .is_some_and(|c| c.load(Ordering::Relaxed))
    }

    /// Number of [`check`](Self::check) calls so far (shared by clones).
    pub fn checks(&self) -> u64 {
        self.checks.load(Ordering::Relaxed)
    }

    /// Ok while the run may go on; [`Error::Cancelled`] once the flag is
    /// set, [`Error::DeadlineExceeded`] once the deadline has passed —
    /// this control's or those of the thread's installed
    /// [`interrupt`] watch.
    pub fn check(&self) -> Result<()> {
        self.checks.fetch_add(1, Ordering::Relaxed);
        if self.is_cancelled() {
            return Err(Error::Cancelled {
                reason: "the caller cancelled the design".into(),
            });
        }
        if let Some(d) = self.deadline {
            if Instant::now() >= d {
                return Err(Error::DeadlineExceeded {
                    reason: "the deadline passed before the design finished".into(),
                });
            }
        }
        interrupt::check()
    }

    /// Reports one outer iteration to the hook, if any.
    pub fn report(&self, p: &Progress) {
        if let Some(h) = &self.progress {
            h(p);
        }
    }

    /// Whether a progress hook is installed.
    pub fn on_progress(&self) -> bool {
        self.progress.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn flag_and_deadline_stop_the_run() {
        let flag = Arc::new(AtomicBool::new(false));
        let c = RunControl::new().with_cancel(flag.clone());
        assert!(c.check().is_ok());
        flag.store(true, Ordering::Relaxed);
        assert!(matches!(c.check(), Err(Error::Cancelled { .. })));
        assert_eq!(c.checks(), 2);
        let past = Instant::now() - Duration::from_millis(1);
        let d = RunControl::new().with_deadline(Some(past));
        assert!(matches!(d.check(), Err(Error::DeadlineExceeded { .. })));
        let far = Instant::now() + Duration::from_secs(3600);
        assert!(RunControl::new().with_deadline(Some(far)).check().is_ok());
    }

    #[test]
    fn progress_hook_is_called() {
        let seen = Arc::new(AtomicU64::new(0));
        let s = seen.clone();
        let c = RunControl::new().with_progress(move |p| {
            s.fetch_add(p.iteration + 1, Ordering::Relaxed);
        });
        assert!(c.on_progress());
        c.report(&Progress {
            phase: "nelder_mead",
            run: 0,
            iteration: 4,
            theta: vec![],
            ms: Some(1.5),
            ki: None,
            evaluations: 1,
            elapsed_ms: 0.0,
        });
        assert_eq!(seen.load(Ordering::Relaxed), 5);
        // Without the hook: nothing reported, the flag still shared.
        let flag = Arc::new(AtomicBool::new(false));
        let quiet = c.with_cancel(flag.clone()).without_progress();
        assert!(!quiet.on_progress());
        flag.store(true, Ordering::Relaxed);
        assert!(quiet.check().is_err());
    }
}

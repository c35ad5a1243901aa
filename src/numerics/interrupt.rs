//! Cooperative interruption of long numerical work on the current thread.
//!
//! A request that is cancelled, or whose deadline passes, must free its
//! worker promptly even while it is deep inside root finding, a quadrature or
//! a grid sweep. Threading a control handle through every kernel would touch
//! every signature, so the worker installs a [`Watch`] for the duration of
//! the job ([`watch`] returns a guard that restores the previous one), and
//! long loops ask [`requested`] at a coarse granularity (once per sweep,
//! panel or iteration batch — the check costs a thread-local read, an atomic
//! load and a clock read, ~25 ns). A loop that sees `true` stops early and
//! returns whatever it has; the orchestrating function then calls [`check`],
//! which turns the interruption into [`Error::Cancelled`] or
//! [`Error::DeadlineExceeded`], so a partial result is never reported.
//!
//! Without an installed watch nothing is ever requested: library users who
//! do not care pay one thread-local read per check.

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use crate::error::{Error, Result};

/// What ends the current job early: a cancellation flag and/or a deadline.
#[derive(Debug, Clone, Default)]
pub struct Watch {
    /// Set by whoever owns the job (e.g. when the client goes away).
    pub cancel: Option<Arc<AtomicBool>>,
    /// The instant after which the job must stop.
    pub deadline: Option<Instant>,
}

impl Watch {
    fn cancelled(&self) -> bool {
        self.cancel
            .as_ref()
            .is_some_and(|c| c.load(Ordering::Relaxed))
    }

    fn expired(&self) -> bool {
        self.deadline.is_some_and(|d| Instant::now() >= d)
    }
}

thread_local! {
    static CURRENT: RefCell<Option<Watch>> = const { RefCell::new(None) };
}

/// Restores the previously installed watch when dropped.
#[derive(Debug)]
#[must_use = "the watch is removed when the guard is dropped"]
pub struct WatchGuard {
    previous: Option<Watch>,
}

impl Drop for WatchGuard {
    fn drop(&mut self) {
        let previous = self.previous.take();
        CURRENT.with(|c| *c.borrow_mut() = previous);
    }
}

/// Installs `w` on this thread until the returned guard is dropped.
pub fn watch(w: Watch) -> WatchGuard {
    let previous = CURRENT.with(|c| c.borrow_mut().replace(w));
    WatchGuard { previous }
}

/// The watch installed on this thread, if any (to carry it to helper
/// threads, e.g. a rayon pool's).
pub fn current() -> Option<Watch> {
    CURRENT.with(|c| c.borrow().clone())
}

/// Whether the job on this thread has been cancelled or has run out of time.
#[inline]
pub fn requested() -> bool {
    CURRENT.with(|c| {
        c.borrow()
            .as_ref()
            .is_some_and(|w| w.cancelled() || w.expired())
    })
}

/// `Ok` while the job may go on; otherwise the interruption as an error.
pub fn check() -> Result<()> {
    CURRENT.with(|c| match c.borrow().as_ref() {
        Some(w) if w.cancelled() => Err(Error::Cancelled {
            reason: "the caller cancelled the work".into(),
        }),
        Some(w) if w.expired() => Err(Error::DeadlineExceeded {
            reason: "the deadline passed before the work finished".into(),
        }),
        _ => Ok(()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn nothing_is_requested_without_a_watch() {
        assert!(!requested());
        assert!(check().is_ok());
    }

    #[test]
    fn flag_and_deadline_interrupt_and_the_guard_restores() {
        let flag = Arc::new(AtomicBool::new(false));
        {
            let _g = watch(Watch {
                cancel: Some(flag.clone()),
                deadline: None,
            });
            assert!(!requested());
            flag.store(true, Ordering::Relaxed);
            assert!(requested());
            assert!(matches!(check(), Err(Error::Cancelled { .. })));
            {
                let _inner = watch(Watch {
                    cancel: None,
                    deadline: Some(Instant::now() - Duration::from_millis(1)),
                });
                assert!(matches!(check(), Err(Error::DeadlineExceeded { .. })));
            }
            assert!(matches!(check(), Err(Error::Cancelled { .. })));
        }
        assert!(!requested());
    }
}

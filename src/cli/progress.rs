//! Progress of long CLI work (`envelope`, `sweep`) on stderr: items done,
//! rate and ETA, drawn only when stderr is a terminal and `--quiet` is not
//! given, so that stdout stays the JSON report and logs stay clean. A
//! scheduled envelope's cases come only once its law is designed: until
//! then the bar's message follows the law's design, one outer iteration at
//! a time.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// The bar's layout: elapsed time, bar, items done of all, rate, ETA.
const TEMPLATE: &str = "{elapsed_precise} [{bar:32}] {pos}/{len} {msg} ({per_sec}, ETA {eta})";

/// A progress bar over `len` items named `unit` (e.g. "cases").
pub(crate) struct Progress {
    bar: ProgressBar,
}

impl Progress {
    /// On stderr when it is a terminal and `quiet` is false; hidden
    /// otherwise (every call is then a no-op).
    pub(crate) fn on_stderr(len: usize, unit: &str, quiet: bool) -> Self {
        let target = if quiet || !std::io::stderr().is_terminal() {
            ProgressDrawTarget::hidden()
        } else {
            ProgressDrawTarget::stderr()
        };
        Self::to_target(len, unit, target)
    }

    /// On any draw target (tests draw into memory).
    pub(crate) fn to_target(len: usize, unit: &str, target: ProgressDrawTarget) -> Self {
        let bar = ProgressBar::with_draw_target(Some(len as u64), target);
        // The template is a constant: a parse error is a programming error
        // caught by the unit test below, and falls back to the default bar.
        if let Ok(style) = ProgressStyle::with_template(TEMPLATE) {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_message(unit.to_string());
        Progress { bar }
    }

    /// One more item done (callable from any worker thread).
    pub(crate) fn tick(&self) {
        self.bar.inc(1);
    }

    /// A design progress hook that shows each outer iteration in the bar's
    /// message, after `unit` (callable from any thread; the bar is shared).
    pub(crate) fn design_hook(
        &self,
        unit: &str,
    ) -> impl Fn(&crate::design::Progress) + Send + Sync + 'static {
        let bar = self.bar.clone();
        let unit = unit.to_string();
        move |p| bar.set_message(format!("{unit}; {}", design_message(p)))
    }

    /// Removes the bar from the terminal.
    pub(crate) fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// One outer iteration in a few words: phase, run, iteration, best M_s
/// so far and the evaluations.
fn design_message(p: &crate::design::Progress) -> String {
    let ms = p.ms.map_or_else(|| "-".to_string(), |m| format!("{m:.5}"));
    format!(
        "law design: {} run {} it {}, best M_s {ms}, {} evals",
        p.phase, p.run, p.iteration, p.evaluations
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use indicatif::InMemoryTerm;

    #[test]
    fn template_parses() {
        assert!(ProgressStyle::with_template(TEMPLATE).is_ok());
    }

    #[test]
    fn draws_items_done_of_all() {
        let term = InMemoryTerm::new(4, 120);
        let p = Progress::to_target(
            3,
            "cases",
            ProgressDrawTarget::term_like_with_hz(Box::new(term.clone()), 200),
        );
        p.tick();
        p.tick();
        p.bar.tick();
        let shown = term.contents();
        assert!(shown.contains("2/3 cases"), "{shown:?}");
        assert!(shown.contains("ETA"), "{shown:?}");
    }

    #[test]
    fn shows_the_law_design_iterations() {
        let term = InMemoryTerm::new(4, 160);
        let p = Progress::to_target(
            3,
            "cases",
            ProgressDrawTarget::term_like_with_hz(Box::new(term.clone()), 200),
        );
        let hook = p.design_hook("cases");
        let mut iteration = crate::design::Progress {
            phase: "nelder_mead",
            run: 1,
            iteration: 7,
            theta: vec![2.0, 9.0],
            ms: Some(1.647_283),
            ki: Some(3.0),
            evaluations: 42,
            elapsed_ms: 12.0,
        };
        hook(&iteration);
        p.bar.tick();
        let shown = term.contents();
        assert!(
            shown.contains(
                "0/3 cases; law design: nelder_mead run 1 it 7, best M_s 1.64728, 42 evals"
            ),
            "{shown:?}"
        );
        // Before a stable design there is no M_s to show.
        iteration.ms = None;
        assert!(
            design_message(&iteration).contains("best M_s -"),
            "{}",
            design_message(&iteration)
        );
    }

    #[test]
    fn quiet_is_hidden() {
        let p = Progress::on_stderr(5, "designs", true);
        assert!(p.bar.is_hidden());
        p.tick();
        assert_eq!(p.bar.position(), 1);
        p.finish();
    }
}

//! The one adapter to argmin's Nelder–Mead simplex that the prototype fits
//! (limits) and the outer design search (design) share: a run from a given
//! simplex, its spread tolerance and iteration cap, optionally observed,
//! returning plain numbers (best point, cost, iterations, how it stopped)
//! and errors as [`Error::numerical`].

use argmin::core::observers::{Observe, ObserverMode};
use argmin::core::{CostFunction, Executor, IterState, State, TerminationReason, KV};
use argmin::solver::neldermead::NelderMead;

use crate::{Error, Result};

/// The state argmin's Nelder–Mead iterates on (what an observer sees).
pub(crate) type SimplexState = IterState<Vec<f64>, (), (), (), (), f64>;

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Stop {
    /// The spread of the simplex's costs fell below the tolerance.
    Converged,
    /// The iteration cap was reached first.
    IterationLimit,
    /// Any other reason argmin gives, in its words.
    Other(String),
}

/// The result of one run.
#[derive(Debug, Clone)]
pub(crate) struct SimplexRun {
    /// The best vertex.
    pub x: Vec<f64>,
    /// Its cost.
    pub cost: f64,
    /// Iterations done.
    pub iterations: u64,
    /// How the run ended.
    pub stop: Stop,
}

/// An observer that watches nothing (for runs without progress).
pub(crate) struct Unobserved;

impl Observe<SimplexState> for Unobserved {
    fn observe_iter(
        &mut self,
        _state: &SimplexState,
        _kv: &KV,
    ) -> std::result::Result<(), argmin::core::Error> {
        Ok(())
    }
}

/// The axis-aligned simplex around `x0`: `x0` and `x0 + step·eᵢ`.
pub(crate) fn axis_simplex(x0: &[f64], step: f64) -> Vec<Vec<f64>> {
    let mut simplex = vec![x0.to_vec()];
    for i in 0..x0.len() {
        let mut v = x0.to_vec();
        v[i] += step;
        simplex.push(v);
    }
    simplex
}

/// One Nelder–Mead run of `cost` from `simplex`, stopping when the standard
/// deviation of the vertex costs is below `sd_tol` or after `max_iters`
/// iterations; `observer` sees every iteration (an error it returns stops
/// the run, and comes back as a numerical error).
pub(crate) fn nelder_mead<C, O>(
    cost: C,
    simplex: Vec<Vec<f64>>,
    sd_tol: f64,
    max_iters: u64,
    observer: O,
) -> Result<SimplexRun>
where
    C: CostFunction<Param = Vec<f64>, Output = f64>,
    O: Observe<SimplexState> + 'static,
{
    let numerical = |e: argmin::core::Error| Error::numerical("Nelder–Mead", e.to_string());
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(sd_tol)
        .map_err(numerical)?;
    let res = Executor::new(cost, solver)
        .configure(|s| s.max_iters(max_iters))
        .add_observer(observer, ObserverMode::Always)
        .run()
        .map_err(numerical)?;
    let state = res.state();
    let x = state
        .get_best_param()
        .cloned()
        .ok_or_else(|| Error::numerical("Nelder–Mead", "no parameter vector was returned"))?;
    let stop = match state.get_termination_reason() {
        Some(TerminationReason::SolverConverged) => Stop::Converged,
        Some(TerminationReason::MaxItersReached) => Stop::IterationLimit,
        Some(r) => Stop::Other(format!("{r:?}")),
        None => Stop::Other("no reason given".into()),
    };
    Ok(SimplexRun {
        x,
        cost: state.get_best_cost(),
        iterations: state.get_iter(),
        stop,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Rosenbrock;

    impl CostFunction for Rosenbrock {
        type Param = Vec<f64>;
        type Output = f64;
        fn cost(&self, p: &Vec<f64>) -> std::result::Result<f64, argmin::core::Error> {
            Ok((1.0 - p[0]).powi(2) + 100.0 * (p[1] - p[0] * p[0]).powi(2))
        }
    }

    #[test]
    fn finds_the_rosenbrock_minimum_and_says_how_it_stopped() {
        let run = nelder_mead(
            Rosenbrock,
            axis_simplex(&[-1.2, 1.0], 0.5),
            1e-14,
            2000,
            Unobserved,
        )
        .expect("runs");
        assert_eq!(run.stop, Stop::Converged);
        assert!(
            (run.x[0] - 1.0).abs() < 1e-3 && (run.x[1] - 1.0).abs() < 1e-3,
            "{:?}",
            run.x
        );
        let short = nelder_mead(
            Rosenbrock,
            axis_simplex(&[-1.2, 1.0], 0.5),
            1e-14,
            5,
            Unobserved,
        )
        .expect("runs");
        assert_eq!((short.stop, short.iterations), (Stop::IterationLimit, 5));
    }
}

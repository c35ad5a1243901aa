//! The design's inner problem at a fixed lead, for independent references
//! and optimizer benchmarks: the grid M_s bound of any gains, the exact
//! closed-loop stability check, the loop itself, and the convex-concave
//! polish with the final continuous verification — the machinery
//! [`super::design`] runs at each θ, so a brute-force search or another
//! outer method is compared with it on equal terms (tests/design.rs and
//! benches/design.rs do). The working grid and its internals stay private.

use super::ccp::{self, Workspace};
use super::problem::{DesignProblem, Objective};
use crate::error::Result;
use crate::lti::OpenLoop;

pub use super::ccp::{GridEval, InnerStep, Verified};

/// The inner problem of `problem` on the design's own frequency grid.
pub struct GridEvaluator<'a> {
    ws: Workspace<'a>,
}

impl<'a> GridEvaluator<'a> {
    /// The evaluator on the default grid of `problem` (the grid
    /// [`super::design`] starts from), at the structure's first lead (none for
    /// `pi` and `pid`).
    pub fn new(problem: &'a DesignProblem) -> Self {
        GridEvaluator {
            ws: Workspace::new(problem),
        }
    }

    /// Fixes the lead: `theta` = [zero, pole] in rad/s (empty for `pi` and
    /// `pid`).
    pub fn set_lead(&mut self, theta: &[f64]) {
        self.ws.set_theta(theta);
    }

    /// The grid values of gains `x` = [k_p, k_i(, k_d)]: the M_s bound with
    /// Stein's line (Eq. 11a), the cap excess and M_t.
    pub fn eval(&self, x: &[f64]) -> GridEval {
        self.ws.eval(x)
    }

    /// The exact closed-loop stability of gains `x` (certified poles, or
    /// the argument principle with a delay).
    pub fn is_stable(&mut self, x: &[f64]) -> bool {
        self.ws.is_stable(x)
    }

    /// The encirclement count on the grid alone (the cheap pre-check the
    /// design uses before the exact one).
    pub fn grid_says_stable(&self, x: &[f64]) -> bool {
        self.ws.grid_says_stable(x)
    }

    /// The open loop C·P of gains `x` at the current lead.
    pub fn open_loop(&self, x: &[f64]) -> Result<OpenLoop> {
        self.ws.open_loop(x)
    }

    /// The convex-concave polish of stable gains `x0` (`signs`: the gains'
    /// fixed signs) to relative progress `tol` in at most `max_iter` steps,
    /// then the continuous verification rounds, as the design ends.
    pub fn verify(
        &mut self,
        x0: &[f64],
        signs: &[f64],
        objective: Objective,
        tol: f64,
        max_iter: usize,
    ) -> Result<Verified> {
        ccp::verify(&mut self.ws, x0, signs, objective, tol, max_iter)
    }
}

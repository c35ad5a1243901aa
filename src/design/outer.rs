//! The outer search over the nonlinear controller parameters θ = (z, p).
//!
//! Two methods share the cost, the cache and the warm starts below:
//! Nelder–Mead (default; `multistart` runs, the first from the centre of
//! the box, the others from seed-dependent points stratified over ln z) and
//! argmin's particle swarm (seeded from `design.optimizer.seed`, a global
//! search over the box), whose best θ a short Nelder–Mead polishes.
//!
//! argmin's Nelder–Mead runs in the log coordinates y = (ln z, ln(p/z)) on
//! the box [ln z_min, ln z_max] × (0, ln r_max] (outside it the cost is a
//! penalty growing with the distance, so the simplex contracts back). Each
//! cost evaluation runs the inner convex-concave procedure at that θ,
//! warm-started from the nearest θ evaluated so far (if that controller is
//! still stable there), else from the start sweep. Everything is
//! deterministic: the same problem gives the same evaluations in the same
//! order.

use std::cell::{Cell, RefCell};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use argmin::core::observers::{Observe, ObserverMode};
use argmin::core::{CostFunction, Executor, State, KV};
use argmin::solver::particleswarm::ParticleSwarm;
use rand_xoshiro::rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::Serialize;

use super::ccp::{ki_objective, run_ccp, run_ccp_proving_if, CcpStart, InnerStep, Workspace};
use super::control::{Progress, RunControl};
use super::problem::{Objective, OptimizerOptions, OuterMethod, PSO_PARTICLES};
use super::start::{find_start, Start};
use crate::error::{Error, Result};
use crate::numerics::nelder_mead::{self, Stop};

/// Cost outside the box or where no stable design exists at θ.
pub const PENALTY: f64 = 1e6;
/// Inner tolerance during the outer search (relative progress of M_s).
pub const SEARCH_INNER_TOL: f64 = 1e-4;
/// Warm starts tried before falling back to the sweep.
const WARM_TRIES: usize = 3;
/// Nelder–Mead iterations of the polish after the particle swarm.
pub const POLISH_ITERS: u64 = 25;
/// Initial simplex steps of the polish, as a fraction of the box.
const POLISH_STEP: f64 = 0.04;
/// Draws of a later multistart point before its run starts anyway.
const START_DRAWS: usize = 4;

/// One outer cost evaluation, for the convergence trace.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OuterEval {
    /// Lead zero and pole, rad/s (empty for `pi` and `pid`).
    pub theta: Vec<f64>,
    /// Grid M_s bound reached (null where no stable design was found).
    pub ms: Option<f64>,
    /// k_i reached, 1/s.
    pub ki: Option<f64>,
    /// CCP iterations at this θ.
    pub inner_iterations: usize,
    /// SOCP subproblems solved at this θ.
    pub socp_solves: u64,
    /// Since the start of the design, µs.
    pub elapsed_us: u64,
    /// Whether the inner run was warm-started from an earlier θ.
    pub warm_start: bool,
    /// Per inner iteration: M_s bound and r.
    pub inner: Vec<InnerStep>,
    /// Whether the exact check proved this θ's design stable. It runs only
    /// where the design improves on the best so far; elsewhere the grid's
    /// encirclement count screened it (such a θ only steers the search).
    pub proven: bool,
    /// Outer run: the Nelder–Mead start (0-based) or, for the particle
    /// swarm, 0 for the swarm and 1 for the polish.
    pub run: usize,
    /// `nelder_mead`, `particle_swarm`, `polish`, or `inner_only` for the
    /// structures without θ (`pi`, `pid`).
    pub phase: &'static str,
}

/// The best inner result at one θ.
#[derive(Debug, Clone)]
pub struct Evaluated {
    pub y: Vec<f64>,
    pub theta: Vec<f64>,
    pub x: Vec<f64>,
    pub signs: Vec<f64>,
    pub j: f64,
    pub cost: f64,
    /// The outer run that first evaluated it.
    pub run: usize,
    /// Whether the exact check proved the design stable (it runs where the
    /// cost improves on the best so far: only those can become the result).
    pub proven: bool,
}

/// The min-M_s CCP's result at one θ: the start it ran from, the gains,
/// their grid M_s bound and whether the exact check proved them stable.
struct MinMsFound {
    start: Start,
    x: Vec<f64>,
    j: f64,
    proven: bool,
}

/// What the inner optimum at one θ depends on besides θ.
#[derive(Clone, Copy)]
struct InnerSettings {
    objective: Objective,
    /// M_s bound of `max_ki` (∞ when none).
    ms_max: f64,
    /// CCP iterations at most.
    max_inner: usize,
}

/// State shared by the cost evaluations.
pub struct Search<'a> {
    pub ws: RefCell<Workspace<'a>>,
    pub cache: RefCell<Vec<Evaluated>>,
    pub trace: RefCell<Vec<OuterEval>>,
    /// The first hard error (not an infeasible θ) met during the search.
    pub error: RefCell<Option<Error>>,
    /// The infeasibility error of the first θ without a stable start.
    pub infeasible: RefCell<Option<Error>>,
    /// The smallest M_s bound reached at a θ that had a stable start but
    /// missed `ms_max` (then `ms_max`, not the cap, is what binds), and
    /// whether Stein's line (not the peak of |S|) set that bound.
    pub ms_short: Cell<Option<(f64, bool)>>,
    pub t0: Instant,
    pub inner_tol: f64,
    /// The current outer run and phase (for the trace).
    pub phase: Cell<(usize, &'static str)>,
    /// Best design so far and the interrupt, shared with the progress
    /// observer (argmin wants observers `'static`).
    pub shared: Arc<Mutex<SharedBest>>,
    /// Gains to try as a start where no cached design serves (a
    /// neighbouring envelope case's controller: continuation).
    pub hint: Option<Vec<f64>>,
}

/// What the progress observer needs from the search.
#[derive(Debug, Clone, Default)]
pub struct SharedBest {
    pub theta: Vec<f64>,
    pub ms: Option<f64>,
    pub ki: Option<f64>,
    pub cost: Option<f64>,
    pub evaluations: u64,
    /// Set when the observer stopped the run (cancelled, deadline).
    pub interrupt: Option<Error>,
}

/// argmin observer: one [`Progress`] per outer iteration, and the
/// cancellation / deadline check that stops the executor.
struct ProgressObserver {
    control: RunControl,
    shared: Arc<Mutex<SharedBest>>,
    t0: Instant,
    phase: &'static str,
    run: usize,
}

impl<I: State> Observe<I> for ProgressObserver {
    fn observe_iter(
        &mut self,
        state: &I,
        _kv: &KV,
    ) -> std::result::Result<(), argmin::core::Error> {
        let mut shared = self
            .shared
            .lock()
            .map_err(|_| argmin::core::Error::msg("progress state poisoned"))?;
        if let Err(e) = self.control.check() {
            let msg = e.to_string();
            shared.interrupt = Some(e);
            return Err(argmin::core::Error::msg(msg));
        }
        if self.control.on_progress() {
            let p = Progress {
                phase: self.phase,
                run: self.run,
                iteration: state.get_iter(),
                theta: shared.theta.clone(),
                ms: shared.ms,
                ki: shared.ki,
                evaluations: shared.evaluations,
                elapsed_ms: self.t0.elapsed().as_secs_f64() * 1e3,
            };
            drop(shared);
            self.control.report(&p);
        }
        Ok(())
    }
}

impl<'a> Search<'a> {
    pub fn new(ws: Workspace<'a>, t0: Instant, inner_tol: f64) -> Self {
        Search {
            ws: RefCell::new(ws),
            cache: RefCell::new(Vec::new()),
            trace: RefCell::new(Vec::new()),
            error: RefCell::new(None),
            infeasible: RefCell::new(None),
            ms_short: Cell::new(None),
            t0,
            inner_tol,
            phase: Cell::new((0, "nelder_mead")),
            shared: Arc::new(Mutex::new(SharedBest::default())),
            hint: None,
        }
    }

    /// The search with `gains` as the start tried where no cached design
    /// serves (before the sweep); ignored when they do not fit the problem.
    pub fn with_hint(mut self, gains: Option<Vec<f64>>) -> Self {
        self.hint = gains;
        self
    }

    /// The observer of one argmin run in the current phase.
    fn observer(&self) -> ProgressObserver {
        let (run, phase) = self.phase.get();
        ProgressObserver {
            control: self.ws.borrow().control.clone(),
            shared: self.shared.clone(),
            t0: self.t0,
            phase,
            run,
        }
    }

    /// The error that stopped an argmin run: an interrupt or a hard error
    /// recorded by the cost function or the observer, if any.
    fn stop_error(&self) -> Option<Error> {
        let from_cost = self.error.borrow_mut().take();
        let from_observer = self.shared.lock().ok().and_then(|mut s| s.interrupt.take());
        from_cost.or(from_observer)
    }

    /// A start at θ: the nearest cached designs first, then the sweep. With
    /// `exact`, a cached design must pass the core's exact stability check;
    /// otherwise the grid's count suffices and the start is marked unproven
    /// (the CCP's end proof then covers it, see
    /// [`run_ccp_proving_if`]).
    fn start(&self, y: &[f64], exact: bool) -> Result<(Start, bool)> {
        let mut ws = self.ws.borrow_mut();
        let mut near: Vec<(f64, Vec<f64>, Vec<f64>)> = self
            .cache
            .borrow()
            .iter()
            .filter(|e| e.cost < PENALTY)
            .map(|e| {
                let d: f64 = e.y.iter().zip(y).map(|(a, b)| (a - b).powi(2)).sum();
                (d, e.x.clone(), e.signs.clone())
            })
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, x, signs) in near.into_iter().take(WARM_TRIES) {
            if let Some(start) = warm_start(&mut ws, x, signs, exact) {
                return Ok((start, true));
            }
        }
        let hint = self.hint.as_ref().filter(|h| h.len() == ws.nv);
        if let Some(x) = hint {
            let signs = x
                .iter()
                .map(|v| if *v == 0.0 { 0.0 } else { v.signum() })
                .collect();
            if let Some(start) = warm_start(&mut ws, x.clone(), signs, exact) {
                return Ok((start, true));
            }
        }
        Ok((find_start(&mut ws)?, false))
    }

    /// Inner optimum at y (log coordinates; empty for structures without θ),
    /// from the cache when y was evaluated before; each new evaluation is
    /// recorded in the trace and cached, an infeasible θ with cost
    /// [`PENALTY`].
    pub fn evaluate(&self, y: &[f64]) -> Result<Evaluated> {
        if let Some(e) = self.cache.borrow().iter().find(|e| e.y == y) {
            return Ok(e.clone());
        }
        let (structure, settings) = {
            let ws = self.ws.borrow();
            let p = ws.problem;
            let settings = InnerSettings {
                objective: p.spec.objective,
                ms_max: p.spec.ms_max.unwrap_or(f64::INFINITY),
                max_inner: p.options.max_inner,
            };
            (p.structure, settings)
        };
        let theta = structure.theta_from_log(y);
        let solves0 = self.ws.borrow().counters.socp_solves;
        self.ws.borrow_mut().set_theta(&theta);
        let mut record = OuterEval {
            theta: theta.clone(),
            ms: None,
            ki: None,
            inner_iterations: 0,
            socp_solves: 0,
            elapsed_us: 0,
            warm_start: false,
            proven: false,
            inner: Vec::new(),
            run: self.phase.get().0,
            phase: self.phase.get().1,
        };
        let result = self.inner_optimum(y, &theta, settings, &mut record);
        record.inner_iterations = record.inner.len();
        record.socp_solves = self.ws.borrow().counters.socp_solves - solves0;
        record.elapsed_us = self.t0.elapsed().as_micros() as u64;
        self.trace.borrow_mut().push(record);
        let ev = match result? {
            Some(e) => e,
            None => Evaluated {
                y: y.to_vec(),
                theta,
                x: Vec::new(),
                signs: Vec::new(),
                j: f64::INFINITY,
                cost: PENALTY,
                run: self.phase.get().0,
                proven: false,
            },
        };
        self.share(&ev);
        self.cache.borrow_mut().push(ev.clone());
        Ok(ev)
    }

    /// The inner optimum at θ (`y` its log coordinates): the CCP for min-M_s
    /// first (for max_ki only until M_s ≤ ms_max is met), then for max_ki
    /// the CCP on k_i. `None` where θ has no stable start or misses ms_max.
    /// The inner steps and the result go into `record`.
    fn inner_optimum(
        &self,
        y: &[f64],
        theta: &[f64],
        settings: InnerSettings,
        record: &mut OuterEval,
    ) -> Result<Option<Evaluated>> {
        let InnerSettings {
            objective,
            ms_max,
            max_inner,
        } = settings;
        // Only the min-M_s CCP can prove a screened warm start (max_ki may
        // skip it).
        let Some((start, warm)) = self.start_or_none(y, objective != Objective::MinMs)? else {
            return Ok(None);
        };
        record.warm_start = warm;
        // A min-M_s design no better than the best so far cannot become the
        // result (its cost is at least its grid bound): its end goes
        // unproven. max_ki's start must be proven.
        let lazy = objective == Objective::MinMs;
        let found = if objective == Objective::MinMs || start.ms > ms_max {
            match self.min_ms_from(y, start, max_inner, record, lazy)? {
                Some(found) => found,
                None => return Ok(None),
            }
        } else {
            MinMsFound {
                x: start.x.clone(),
                j: start.ms,
                proven: start.proven,
                start,
            }
        };
        let MinMsFound {
            start,
            mut x,
            mut j,
            mut proven,
        } = found;
        let mut ws = self.ws.borrow_mut();
        let ccp = |ws: &mut Workspace, x: &[f64], objective, record: &mut OuterEval| {
            let out = run_ccp(ws, x, &start.signs, objective, self.inner_tol, max_inner)?;
            record.inner.extend(out.steps.iter().copied());
            Ok::<_, Error>((out.x, out.eval.j))
        };
        let cost = match objective {
            Objective::MinMs => j,
            Objective::MaxKi => {
                if j > ms_max {
                    self.note_ms_short(&mut ws, &x, j);
                    return Ok(None);
                }
                (x, j) = ccp(&mut ws, &x, Objective::MaxKi, record)?;
                proven = true;
                -ki_objective(&x, &start.signs)
            }
        };
        // An M_t bound not (yet) met at this θ makes it worse than any
        // θ where it is met.
        let cost = match ws.problem.spec.mt_max {
            Some(m) if ws.eval(&x).mt > m * (1.0 + 1e-6) => {
                cost.abs() + 100.0 * (ws.eval(&x).mt - m)
            }
            _ => cost,
        };
        record.ms = Some(j);
        record.ki = Some(x[1]);
        record.proven = proven;
        Ok(Some(Evaluated {
            y: y.to_vec(),
            theta: theta.to_vec(),
            x,
            signs: start.signs,
            j,
            cost,
            run: self.phase.get().0,
            proven,
        }))
    }

    /// [`Self::start`], `None` (recorded as the design's refusal) where θ
    /// has no stable start.
    fn start_or_none(&self, y: &[f64], exact: bool) -> Result<Option<(Start, bool)>> {
        match self.start(y, exact) {
            Ok(s) => Ok(Some(s)),
            Err(e @ Error::Precondition { .. }) => {
                if self.infeasible.borrow().is_none() {
                    *self.infeasible.borrow_mut() = Some(e);
                }
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }

    /// The min-M_s CCP from `start` at θ (`y`): the start (replaced by a
    /// proven one when the exact check refutes a screened warm start), the
    /// optimum's gains, grid M_s bound and whether its stability is proven
    /// (with `lazy`, the end is proven only where it beats the best proven
    /// cost so far); `None` when θ has no stable start.
    fn min_ms_from(
        &self,
        y: &[f64],
        start: Start,
        max_inner: usize,
        record: &mut OuterEval,
        lazy: bool,
    ) -> Result<Option<MinMsFound>> {
        let limits = (self.inner_tol, max_inner);
        let objective = Objective::MinMs;
        let incumbent = if lazy {
            self.best_cost()
        } else {
            f64::INFINITY
        };
        let ccp_start = CcpStart {
            x0: &start.x,
            signs: &start.signs,
            proven: start.proven,
        };
        let out = run_ccp_proving_if(
            &mut self.ws.borrow_mut(),
            ccp_start,
            objective,
            limits,
            |out| {
                !matches!(
                    out.eval.j.partial_cmp(&incumbent),
                    Some(std::cmp::Ordering::Greater | std::cmp::Ordering::Equal)
                )
            },
        )?;
        let (start, out, proven) = match out {
            Some((out, proven)) => (start, out, proven),
            None => {
                let Some((proven, _)) = self.start_or_none(y, true)? else {
                    return Ok(None);
                };
                let (tol, max_inner) = limits;
                let out = run_ccp(
                    &mut self.ws.borrow_mut(),
                    &proven.x,
                    &proven.signs,
                    objective,
                    tol,
                    max_inner,
                )?;
                (proven, out, true)
            }
        };
        record.inner.extend(out.steps.iter().copied());
        Ok(Some(MinMsFound {
            start,
            x: out.x,
            j: out.eval.j,
            proven,
        }))
    }

    /// Keeps the smallest M_s bound `j` reached at a θ that missed ms_max
    /// (gains `x`), and whether Stein's line rather than the peak of |S| set
    /// it.
    fn note_ms_short(&self, ws: &mut Workspace, x: &[f64], j: f64) {
        if self.ms_short.get().is_none_or(|(b, _)| j < b) {
            let peak = ws
                .loop_on_grid(x)
                .iter()
                .map(|l| 1.0 / (l + 1.0).norm())
                .fold(0.0, f64::max);
            self.ms_short.set(Some((j, j > peak * (1.0 + 1e-6))));
        }
    }

    /// Counts the evaluation for the progress observer and keeps it as the
    /// best design so far when it is.
    fn share(&self, ev: &Evaluated) {
        if let Ok(mut sh) = self.shared.lock() {
            sh.evaluations += 1;
            if ev.cost < PENALTY && sh.cost.is_none_or(|c| ev.cost < c) {
                sh.cost = Some(ev.cost);
                sh.theta = ev.theta.clone();
                sh.ms = Some(ev.j);
                sh.ki = ev.x.get(1).copied();
            }
        }
    }

    /// The cost of [`Self::best`] (∞ without one).
    fn best_cost(&self) -> f64 {
        self.cache
            .borrow()
            .iter()
            .filter(|e| e.cost < PENALTY && e.proven)
            .fold(f64::INFINITY, |b, e| b.min(e.cost))
    }

    /// The best proven evaluation so far (lowest cost), if any was
    /// feasible.
    pub fn best(&self) -> Option<Evaluated> {
        self.cache
            .borrow()
            .iter()
            .filter(|e| e.cost < PENALTY && e.proven)
            .min_by(|a, b| a.cost.total_cmp(&b.cost))
            .cloned()
    }
}

impl CostFunction for &Search<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, y: &Vec<f64>) -> std::result::Result<f64, argmin::core::Error> {
        let bx = search_box(&self.ws.borrow().problem.structure.log_box());
        let mut dist = 0.0;
        for (v, (lo, hi)) in y.iter().zip(&bx) {
            let lo = *lo;
            if *v < lo {
                dist += (lo - v).powi(2);
            } else if *v > *hi {
                dist += (v - hi).powi(2);
            }
        }
        if dist > 0.0 {
            return Ok(PENALTY * (1.0 + dist));
        }
        match self.evaluate(y) {
            Ok(e) => Ok(e.cost),
            Err(e) => {
                // Cancelled or out of time: stop argmin now (the error is
                // picked up from `self.error`); any other error ends the
                // search after it, with the θ penalised meanwhile.
                let stop = e.is_interrupt().then(|| e.to_string());
                if self.error.borrow().is_none() {
                    *self.error.borrow_mut() = Some(e);
                }
                match stop {
                    Some(msg) => Err(argmin::core::Error::msg(msg)),
                    None => Ok(PENALTY),
                }
            }
        }
    }
}

/// The box the search runs in: the structure's log box with the ratio's
/// lower end lifted off 0 (p/z must stay strictly above 1).
pub fn search_box(bx: &[(f64, f64)]) -> Vec<(f64, f64)> {
    bx.iter()
        .map(|&(lo, hi)| if lo == 0.0 { (1e-3 * hi, hi) } else { (lo, hi) })
        .collect()
}

/// Outcome of the outer search.
#[derive(Debug, Clone)]
pub struct OuterOutcome {
    pub best: Evaluated,
    /// Iterations summed over the runs (Nelder–Mead and swarm).
    pub iterations: u64,
    /// Outer runs made (Nelder–Mead starts; swarm + polish).
    pub runs: u64,
    pub converged: bool,
    pub reason: String,
}

/// The outer search the options ask for.
pub fn outer_search(search: &Search, options: &OptimizerOptions) -> Result<OuterOutcome> {
    match options.outer {
        OuterMethod::NelderMead => nelder_mead(
            search,
            options.max_iters,
            options.tol,
            options.multistart,
            options.seed,
        ),
        OuterMethod::ParticleSwarm => {
            particle_swarm(search, options.max_iters, options.tol, options.seed)
        }
    }
}

/// A simplex at y0 with steps `frac` of the box (at least 0.05), turned
/// inward at the upper edges.
fn simplex_at(bx: &[(f64, f64)], y0: &[f64], frac: f64) -> Vec<Vec<f64>> {
    let mut simplex = vec![y0.to_vec()];
    for (i, (lo, hi)) in bx.iter().enumerate() {
        let mut v = y0.to_vec();
        let step = (frac * (hi - lo)).max(0.05);
        v[i] += step;
        if v[i] > *hi {
            v[i] = y0[i] - step;
        }
        simplex.push(v);
    }
    simplex
}

/// Gains `x` (signs `signs`) known to work nearby as a start at the
/// workspace's θ: pulled under the cap, within the gain bounds, finite grid
/// M_s, and stable — by the exact check with `exact`, else by the grid's
/// count (the start is then unproven).
fn warm_start(ws: &mut Workspace, x: Vec<f64>, signs: Vec<f64>, exact: bool) -> Option<Start> {
    let e = ws.eval(&x);
    let x: Vec<f64> = if e.cap_excess > 0.0 {
        x.iter()
            .map(|v| v / (1.0 + e.cap_excess) * (1.0 - 1e-9))
            .collect()
    } else {
        x
    };
    let e = ws.eval(&x);
    let fits =
        e.j.is_finite() && e.cap_excess <= 1e-9 && ws.problem.spec.gain_bounds.contains(&x, 0.0);
    let stable = fits
        && if exact {
            ws.is_stable(&x)
        } else {
            ws.grid_says_stable(&x)
        };
    stable.then_some(Start {
        x,
        signs,
        ms: e.j,
        proven: exact,
    })
}

/// One argmin Nelder–Mead run from `simplex` (relative tolerance on the
/// cost `scale`): iterations, converged, reason. A run stopped by the
/// observer or the cost (cancelled, out of time, a hard error) returns
/// that error, not argmin's wrapping of it.
fn nm_run(
    search: &Search,
    simplex: Vec<Vec<f64>>,
    max_iters: u64,
    tol: f64,
    scale: f64,
) -> Result<(u64, bool, String)> {
    let run = nelder_mead::nelder_mead(search, simplex, tol * scale, max_iters, search.observer());
    if let Some(e) = search.stop_error() {
        return Err(e);
    }
    let run = run?;
    let (converged, reason) = match run.stop {
        Stop::Converged => (
            true,
            format!(
                "Nelder–Mead converged: spread of the simplex costs below {tol:.1e} (relative)"
            ),
        ),
        Stop::IterationLimit => (
            false,
            format!("Nelder–Mead stopped at the iteration limit {max_iters}"),
        ),
        Stop::Other(why) => (false, format!("Nelder–Mead stopped: {why}")),
    };
    Ok((run.iterations, converged, reason))
}

/// Evaluates the simplex's vertices (cached, so Nelder–Mead reuses them)
/// and returns the best feasible one.
fn best_of(search: &Search, points: &[Vec<f64>]) -> Result<Option<Evaluated>> {
    let mut first: Option<Evaluated> = None;
    for v in points {
        let e = search.evaluate(v)?;
        if e.cost < PENALTY && first.as_ref().is_none_or(|f| e.cost < f.cost) {
            first = Some(e);
        }
    }
    Ok(first)
}

fn best_or_infeasible(search: &Search) -> Result<Evaluated> {
    match search.best() {
        Some(b) => Ok(b),
        None => Err(search.infeasibility()),
    }
}

impl Search<'_> {
    /// Why no θ gave a design: `design.ms_max` when some θ had a stable
    /// start but missed it, else the first θ's reason (cap, gain bounds).
    pub fn infeasibility(&self) -> Error {
        if let Some((j, stein)) = self.ms_short.get() {
            let ws = self.ws.borrow();
            let p = ws.problem;
            let floor = crate::limits::plant_floor(&p.plant)
                .map(|f| format!("{:.4}", f.ms_floor))
                .unwrap_or_else(|e| format!("unknown: {e}"));
            let what = if stein {
                format!(
                    "Stein's performance line |S(jω)| ≤ M·ω/Ω₁ below Ω₁ = {} rad/s (Eq. 11a) binds: \
                     the smallest M reached under the other limits is {j:.4}, above the peak of |S|; \
                     a smaller Ω₁ relaxes it",
                    p.spec.omega_1
                )
            } else {
                format!("the smallest M_s reached under the other limits is {j:.4}")
            };
            return Error::precondition(
                "design.ms_max",
                format!(
                    "no stabilizing {} controller found meets M_s ≤ {}: {what} (the plant's \
                     rigorous floor is M_s ≥ {floor})",
                    p.structure.name(),
                    p.spec.ms_max.unwrap_or(f64::INFINITY),
                ),
            );
        }
        self.infeasible.borrow_mut().take().unwrap_or_else(|| {
            Error::precondition(
                "design",
                "no θ in the lead bounds admits a stabilizing controller meeting the limits",
            )
        })
    }
}

/// A uniform number in [0, 1) from the generator.
fn unit(rng: &mut Xoshiro256PlusPlus) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// Nelder–Mead over y: the first start at the centre of the box (ln z at
/// the geometric mean of the bounds, p/z = √r_max), initial steps a quarter
/// of the box; starts 2..n at seed-dependent points, ln z stratified into
/// n − 1 equal bands (one point per band), ln(p/z) uniform. The best
/// evaluation over all runs is kept.
pub fn nelder_mead(
    search: &Search,
    max_iters: u64,
    tol: f64,
    multistart: usize,
    seed: u64,
) -> Result<OuterOutcome> {
    let bx = search.ws.borrow().problem.structure.log_box();
    let y0: Vec<f64> = bx.iter().map(|(lo, hi)| 0.5 * (lo + hi)).collect();
    let mut starts = Starts {
        sbx: search_box(&bx),
        bx,
        rng: Xoshiro256PlusPlus::seed_from_u64(seed),
        n_extra: multistart.saturating_sub(1),
    };
    let mut iterations = 0;
    let mut runs = 0;
    let mut summaries: Vec<(usize, bool, String)> = Vec::new();
    for run in 0..multistart.max(1) {
        search.phase.set((run, "nelder_mead"));
        let (simplex, first) = starts.simplex(search, run, &y0)?;
        // Relative tolerance on the cost (M_s or k_i); without a stable
        // design on the simplex the run may still walk back into the
        // feasible region.
        let scale = first.map_or(1.0, |f| f.cost.abs().max(1e-12));
        let (it, c, r) = nm_run(search, simplex, max_iters, tol, scale)?;
        iterations += it;
        runs += 1;
        summaries.push((run, c, r));
    }
    let best = best_or_infeasible(search)?;
    // The run the best θ belongs to (first evaluated there).
    let own = summaries
        .iter()
        .find(|s| s.0 == best.run)
        .or(summaries.first())
        .cloned()
        .unwrap_or((0, false, "no run".into()));
    let reason = if multistart > 1 {
        format!(
            "{} Nelder–Mead starts (seed {seed}); best from start {}: {}",
            multistart, own.0, own.2
        )
    } else {
        own.2.clone()
    };
    Ok(OuterOutcome {
        best,
        iterations,
        runs,
        converged: own.1,
        reason,
    })
}

/// Where the Nelder–Mead runs start: the box (`bx`, log coordinates), the
/// search box inside it and the generator of the later starts.
struct Starts {
    bx: Vec<(f64, f64)>,
    sbx: Vec<(f64, f64)>,
    rng: Xoshiro256PlusPlus,
    /// Starts after the first.
    n_extra: usize,
}

impl Starts {
    /// The initial simplex of run `run` and its best feasible vertex: at
    /// `y0` for the first run (or, with no stable design there, at the best
    /// point of [`Starts::coarse_scan`]); for later runs at a point in the
    /// run's ln z band, redrawn (a few times) while its simplex holds no
    /// stable design.
    fn simplex(
        &mut self,
        search: &Search,
        run: usize,
        y0: &[f64],
    ) -> Result<(Vec<Vec<f64>>, Option<Evaluated>)> {
        let (bx, sbx) = (&self.bx, &self.sbx);
        let mut simplex = simplex_at(bx, y0, 0.25);
        let mut first = None;
        for attempt in 0..START_DRAWS {
            if run > 0 {
                let u = ((run - 1) as f64 + unit(&mut self.rng)) / self.n_extra as f64;
                let v = unit(&mut self.rng);
                let start = vec![
                    sbx[0].0 + u * (sbx[0].1 - sbx[0].0),
                    sbx[1].0 + v * (sbx[1].1 - sbx[1].0),
                ];
                simplex = simplex_at(bx, &start, 0.25);
            }
            first = best_of(search, &simplex)?;
            if first.is_some() || run == 0 || attempt + 1 == START_DRAWS {
                break;
            }
        }
        if first.is_none() && run == 0 {
            let best = self.coarse_scan(search)?;
            if let Some(b) = &best {
                simplex = simplex_at(&self.bx, &b.y, 0.25);
            }
            first = best;
        }
        Ok((simplex, first))
    }

    /// The best feasible point of a coarse grid over the box, small lead
    /// ratios included (p/z → 1 tends to plain PI): the fallback when the
    /// initial simplex has no stable start anywhere (e.g. a strong
    /// second-order lead lifts the high-frequency gain past the cap).
    fn coarse_scan(&self, search: &Search) -> Result<Option<Evaluated>> {
        let bx = &self.bx;
        let mut grid = Vec::new();
        for &fz in &[0.5, 0.1, 0.9, 0.3, 0.7] {
            for &fr in &[0.05, 0.25, 0.5, 1.0] {
                grid.push(vec![
                    bx[0].0 + fz * (bx[0].1 - bx[0].0),
                    bx[1].0 + fr * (bx[1].1 - bx[1].0),
                ]);
            }
        }
        best_of(search, &grid)
    }
}

/// argmin's particle swarm over the search box ([`PSO_PARTICLES`]
/// particles, `max_iters` iterations, the generator seeded from `seed`),
/// then a Nelder–Mead polish from the best θ (steps 4 % of the box,
/// [`POLISH_ITERS`] iterations).
pub fn particle_swarm(
    search: &Search,
    max_iters: u64,
    tol: f64,
    seed: u64,
) -> Result<OuterOutcome> {
    let bx = search.ws.borrow().problem.structure.log_box();
    let sbx = search_box(&bx);
    let lo: Vec<f64> = sbx.iter().map(|b| b.0).collect();
    let hi: Vec<f64> = sbx.iter().map(|b| b.1).collect();
    let numerical = |e: argmin::core::Error| Error::numerical("particle swarm", e.to_string());
    search.phase.set((0, "particle_swarm"));
    let solver: ParticleSwarm<Vec<f64>, f64, _> = ParticleSwarm::new((lo, hi), PSO_PARTICLES)
        .with_rng_generator(Xoshiro256PlusPlus::seed_from_u64(seed));
    let res = Executor::new(search, solver)
        .configure(|s| s.max_iters(max_iters))
        .add_observer(search.observer(), ObserverMode::Always)
        .run();
    if let Some(e) = search.stop_error() {
        return Err(e);
    }
    let res = res.map_err(numerical)?;
    let swarm_iters = res.state().get_iter();
    let swarm_best = best_or_infeasible(search)?;
    search.phase.set((1, "polish"));
    let simplex = simplex_at(&bx, &swarm_best.y, POLISH_STEP);
    best_of(search, &simplex)?;
    let scale = swarm_best.cost.abs().max(1e-12);
    let (it, converged, r) = nm_run(search, simplex, POLISH_ITERS, tol, scale)?;
    let best = best_or_infeasible(search)?;
    let reason = format!(
        "particle swarm ({PSO_PARTICLES} particles, {swarm_iters} iterations, seed {seed}) best cost {:.6}, polished by Nelder–Mead to {:.6}: {r}",
        swarm_best.cost, best.cost
    );
    Ok(OuterOutcome {
        best,
        iterations: swarm_iters + it,
        runs: 2,
        converged,
        reason,
    })
}

//! The convex-concave procedure (CCP) for fixed θ, the frequency workspace
//! it runs on, and the final verification against the continuous peak.
//!
//! At iterate x_j the non-convex constraint |1 + L_k(x)| ≥ c_k r is replaced
//! by its convex minorant Re(ū_k(1 + L_k(x))) ≥ c_k r (u_k the direction of
//! 1 + L_k(x_j)); the subproblem (`super::socp`) is solved, the step is
//! checked for closed-loop stability (the grid keeps |1 + L| > 0 only at the
//! grid points; an encirclement can still change between them or through
//! ω → 0, ∞) and halved toward the last stable iterate until it is stable.
//! Each accepted step lowers the grid M_s bound monotonically.
//!
//! Active set: each subproblem only holds the frequencies near the binding
//! sensitivity points (margin within 25 % of the minimum, plus local minima)
//! and the local maxima of |L| above the cap; a solution that violates a
//! constraint on the full grid gets the violators added and is re-solved.

use num_complex::Complex64;

use super::control::RunControl;
use super::problem::{DesignProblem, Objective, VERIFY_TOL};
use super::socp::{CapRow, SensRow, Socp, SocpObjective, SocpSolution};
use super::structure::Structure;
use crate::analysis::{analyze, closed_loop_stability, AnalysisOptions, AnalysisReport};
use crate::error::{Error, Result};
use crate::lti::{characteristic_range, OpenLoop};
use crate::numerics::brent_maximize;

/// Points per decade of the working grid.
pub const GRID_PER_DECADE: usize = 50;

/// Most points of the default design grid (bounded work for any plant).
const MAX_DESIGN_GRID: usize = 20_000;
/// Backtracking halvings before a step is abandoned.
const MAX_HALVINGS: usize = 10;
/// Re-solves with added violators per CCP step.
const MAX_RESOLVES: usize = 8;
/// Most near-active sensitivity rows per plant that enter a multi-plant
/// subproblem beside the local minima (an even sample beyond that).
const MAX_NEAR_ROWS: usize = 48;
/// Verification rounds (add worst frequencies, re-solve).
const MAX_VERIFY_ROUNDS: usize = 20;

/// Work counters (reported as totals).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// SOCP subproblems solved.
    pub socp_solves: u64,
    /// Plant frequency-response evaluations P(jω).
    pub response_evaluations: u64,
    /// Exact (core) stability checks.
    pub stability_checks: u64,
    /// Candidates rejected by the grid's encirclement count (start candidates
    /// also by the real-axis parity test).
    pub grid_rejections: u64,
    /// CCP iterations summed over the runs.
    pub inner_iterations: u64,
    /// Time in the subproblem solves, µs.
    pub socp_us: u64,
    /// Time in the exact stability checks, µs.
    pub stability_us: u64,
    /// Rows (sensitivity + cones) summed over the subproblems.
    pub socp_rows: u64,
    /// Exact checks that could not decide stability (the core refused).
    pub undecided_checks: u64,
}

/// Undecided exact stability checks after which every further candidate is
/// rejected unchecked: a plant whose loops the core cannot decide would
/// otherwise cost a full (budget-bounded) Nyquist sweep per candidate, for
/// thousands of candidates. The final verification then reports the core's
/// refusal.
pub const MAX_UNDECIDED_CHECKS: u64 = 8;

/// The plants sampled on the working grid plus the current θ's basis.
///
/// A multi-model design (several plants) keeps one segment of grid points
/// per plant, concatenated: plant i's points are `segments()[i]`, each with
/// increasing ω. Every row of a subproblem is a row of one plant, and the
/// subproblem does not care which; local extrema and Nyquist counts are
/// taken within a segment.
#[derive(Debug, Clone)]
pub struct Workspace<'a> {
    /// The design problem being solved.
    pub problem: &'a DesignProblem,
    /// rad/s, increasing within each plant's segment.
    pub w: Vec<f64>,
    /// The plant (index into [`DesignProblem::plants`]) of each point.
    pub plant_of: Vec<usize>,
    /// P_i(jω_k) of the point's plant i.
    pub p: Vec<Complex64>,
    /// Weight c_k = max(1, Ω₁/ω_k).
    pub c: Vec<f64>,
    /// 1/c_k², for [`Self::eval`]'s division-free maximum.
    inv_c2: Vec<f64>,
    /// ω_k ≥ ω_c.
    pub above_cap: Vec<bool>,
    /// The indices k of the points with ω_k ≥ ω_c, ascending.
    cap_rows: Vec<usize>,
    /// B_vk = b_g(jω_k; θ)·P(jω_k)·φ_j, variable v = j·n + g, stored point
    /// by point with stride [`nv`](Self::nv) (φ = 1 without a schedule).
    pub b: Vec<Complex64>,
    /// Decision variables: the gains, or a schedule's coefficients.
    pub nv: usize,
    /// With a schedule: b_g(jω_k; θ)·P(jω_k) per point and gain (stride
    /// [`n_gains`](Self::n_gains)), so a grid evaluation forms each case's
    /// gains once and then costs what a plain controller's does. Empty
    /// without a schedule (the rows `b` are these already).
    gain_rows: Vec<Complex64>,
    /// Each plant's index range (kept by [`Self::insert`]).
    segment_ranges: Vec<std::ops::Range<usize>>,
    /// Gains of the structure (k_p, k_i[, k_d]).
    pub n_gains: usize,
    /// Each plant's schedule basis values φ (`[1.0]` without a schedule).
    pub phi: Vec<Vec<f64>>,
    /// The distinct φ of `phi` (where the gains' signs and bounds are
    /// imposed).
    pub law: Vec<Vec<f64>>,
    /// Structural-mode points of every plant.
    pub modes: Vec<ModePoint>,
    /// The lead parameters θ (zero, pole; rad/s) the basis is built for.
    pub theta: Vec<f64>,
    /// Work done so far.
    pub counters: Counters,
    /// Cancellation, deadline and progress of the run.
    pub control: RunControl,
}

/// The default grid (rad/s, unsorted): from two decades below the slowest
/// of Ω₁, ω_c and the plants' unstable poles to two decades above the cap
/// or the plants' fastest corner (within six decades of Ω₁ and ω_c), with
/// ω_c and Ω₁ themselves and lightly damped plant modes.
fn default_grid(problem: &DesignProblem) -> Vec<f64> {
    let cap = problem.limits.bandwidth_cap;
    let o1 = problem.spec.omega_1;
    let mut lo = cap.min(o1);
    let mut hi: f64 = 0.0;
    for plant in problem.plants() {
        for p in crate::analysis::unstable_poles(plant) {
            lo = lo.min(p.norm());
        }
        hi = hi.max(characteristic_range(plant).1);
    }
    // Within [10⁻⁶·min(Ω₁, ω_c), 10⁶·ω_c]: plant features further out (a
    // pole at 1e201 rad/s, an unstable pole at 1e-125) would put
    // thousands of rows into every SOCP for frequencies where a PI/lead
    // controller's |L| is set by the plant alone.
    let w_lo = (lo / 100.0).max(cap.min(o1) * 1e-6);
    let w_hi = (cap * 100.0).max(hi * 3.0).min(cap * 1e6);
    // (`max(2)`: a problem that skipped validation still gets a grid.)
    // Logarithms, not their ratio (w_hi/w_lo may overflow); at most
    // MAX_DESIGN_GRID points whatever the plant's range.
    let decades = w_hi.log10() - w_lo.log10();
    let wanted = (decades * GRID_PER_DECADE as f64).ceil();
    let n = (wanted.min(MAX_DESIGN_GRID as f64) as usize + 1).max(2);
    let (a, b) = (w_lo.ln(), w_hi.ln());
    let mut w: Vec<f64> = (0..n)
        .map(|i| (a + (b - a) * i as f64 / (n - 1) as f64).exp())
        .collect();
    w.push(cap);
    w.push(o1);
    // A w-plane plant (a sampled loop) is biproper: ω' → ∞ is the Nyquist
    // frequency, where L tends to a nonzero limit. The band up to 10⁶·2/T
    // (ω within 2e-6 rad of π/T) and a point beyond it stand for it.
    if let Some(dt) = problem.limits.w_plane_sample_time {
        let top = 2.0 / dt * 1e6;
        if top > w_hi {
            let m = ((top / w_hi).log10() * 30.0).ceil().max(1.0) as usize;
            let step = (top / w_hi).ln() / m as f64;
            w.extend((1..=m).map(|i| w_hi * (step * i as f64).exp()));
        }
        w.push(top * 1e2);
    }
    // |S|·Ω₁/ω tends to a constant as ω → 0 (integral action), with a
    // relative O(ω²) error: two far points catch a supremum at ω → 0.
    w.push(w_lo * 1e-2);
    w.push(w_lo * 1e-4);
    for plant in problem.plants() {
        for p in plant.poles().iter().chain(plant.zeros()) {
            if p.im > 0.0 && p.re.abs() < 0.2 * p.norm() && p.im > w_lo && p.im < w_hi {
                w.push(p.im);
            }
        }
    }
    w
}

/// A structural-mode bound on one plant's loop.
#[derive(Debug, Clone)]
pub struct ModePoint {
    /// The plant (index into [`DesignProblem::plants`]).
    pub plant: usize,
    /// rad/s.
    pub w: f64,
    /// P(jω).
    pub p: Complex64,
    /// Largest |L(jω)|.
    pub bound: f64,
    /// Basis at ω (stride-[`Workspace::nv`] row).
    pub b: Vec<Complex64>,
}

/// Running maxima of a grid evaluation, in squares: min |1 + L|²/c², the
/// point of largest |L|²/|1 + L|² (as its pair), max |L|² above the cap.
#[derive(Debug, Clone, Copy)]
struct GridMaxima {
    d2_min: f64,
    mt_l2: f64,
    mt_d2: f64,
    cap2: f64,
}

impl Default for GridMaxima {
    fn default() -> Self {
        GridMaxima {
            d2_min: f64::INFINITY,
            mt_l2: 0.0,
            mt_d2: 1.0,
            cap2: f64::NEG_INFINITY,
        }
    }
}

/// The grid values of one iterate.
#[derive(Debug, Clone, Copy)]
pub struct GridEval {
    /// max_k |S_k|·c_k: the M_s bound including Stein's rising line.
    pub j: f64,
    /// Largest |L|/bound − 1 over the cap region and the modes (≤ 0: met).
    pub cap_excess: f64,
    /// max_k |T_k|.
    pub mt: f64,
}

impl<'a> Workspace<'a> {
    /// The workspace on the default grid ([`default_grid`]) of every plant,
    /// with each plant's schedule basis values and structural-mode points.
    pub fn new(problem: &'a DesignProblem) -> Self {
        let w = default_grid(problem);
        let n_gains = problem.structure.n_gains();
        let phi: Vec<Vec<f64>> = match &problem.schedule {
            Some(s) => s.points.iter().map(|p| s.basis_at(p)).collect(),
            None => vec![vec![1.0]; problem.plant_count()],
        };
        let mut law: Vec<Vec<f64>> = Vec::new();
        for f in &phi {
            if !law.contains(f) {
                law.push(f.clone());
            }
        }
        let nv = n_gains * phi.first().map_or(1, Vec::len);
        let mut ws = Workspace {
            problem,
            w: Vec::new(),
            plant_of: Vec::new(),
            p: Vec::new(),
            c: Vec::new(),
            inv_c2: Vec::new(),
            above_cap: Vec::new(),
            cap_rows: Vec::new(),
            b: Vec::new(),
            gain_rows: Vec::new(),
            segment_ranges: Vec::new(),
            nv,
            n_gains,
            phi,
            law,
            modes: Vec::new(),
            theta: Vec::new(),
            counters: Counters::default(),
            control: RunControl::default(),
        };
        ws.insert(&w);
        for (i, plant) in problem.plants().enumerate() {
            for m in &problem.limits.structural_modes {
                let pw = plant.response(m.freq);
                ws.counters.response_evaluations += 1;
                ws.modes.push(ModePoint {
                    plant: i,
                    w: m.freq,
                    p: pw,
                    bound: 10f64.powf(m.max_gain_db / 20.0),
                    b: Vec::new(),
                });
            }
        }
        let theta = ws.theta.clone();
        ws.set_theta(&theta);
        ws
    }

    fn structure(&self) -> &Structure {
        &self.problem.structure
    }

    /// Adds frequencies (rad/s; duplicates within 1e-12 relative ignored)
    /// to every plant's segment.
    pub fn insert(&mut self, new: &[f64]) {
        self.insert_with(|_| new.to_vec());
    }

    /// Adds each (plant, frequency) to that plant's segment only: a
    /// verification round's worst frequencies belong to the loop they came
    /// from (over a 1 303-case envelope, adding every case's to every case
    /// would multiply the grid by the number of cases).
    pub fn insert_per_plant(&mut self, new: &[(usize, f64)]) {
        self.insert_with(|plant| {
            new.iter()
                .filter(|(p, _)| *p == plant)
                .map(|(_, w)| *w)
                .collect()
        });
    }

    /// Rebuilds the grid with `new(plant)` added to each plant's segment.
    fn insert_with(&mut self, new: impl Fn(usize) -> Vec<f64>) {
        let segments = std::mem::take(&mut self.segment_ranges);
        let old_w = std::mem::take(&mut self.w);
        let old_p = std::mem::take(&mut self.p);
        self.plant_of.clear();
        self.c.clear();
        self.inv_c2.clear();
        self.above_cap.clear();
        self.cap_rows.clear();
        for plant in 0..self.problem.plant_count() {
            let range = segments.get(plant).cloned().unwrap_or(0..0);
            let mut all: Vec<(f64, Option<Complex64>)> = old_w[range.clone()]
                .iter()
                .zip(&old_p[range])
                .map(|(&w, &p)| (w, Some(p)))
                .collect();
            all.extend(
                new(plant)
                    .into_iter()
                    .filter(|w| w.is_finite() && *w > 0.0)
                    .map(|w| (w, None)),
            );
            let start = self.w.len();
            self.push_segment(plant, merge_frequencies(all));
            self.segment_ranges.push(start..self.w.len());
        }
        let theta = self.theta.clone();
        self.set_theta(&theta);
    }

    /// Appends plant `plant`'s sorted points (a response evaluated where
    /// missing) with their weights and cap flags.
    fn push_segment(&mut self, plant: usize, points: Vec<(f64, Option<Complex64>)>) {
        let cap = self.problem.limits.bandwidth_cap;
        let o1 = self.problem.spec.omega_1;
        for (w, p) in points {
            let p = match p {
                Some(p) => p,
                None => {
                    self.counters.response_evaluations += 1;
                    self.problem.plant_at(plant).response(w)
                }
            };
            // At a plant pole on the imaginary axis |P| = ∞ and S = 0: no
            // constraint binds there, and the point would put NaN in the
            // SOCP rows and the grid's Nyquist count.
            if !(p.re.is_finite() && p.im.is_finite()) {
                continue;
            }
            self.w.push(w);
            self.plant_of.push(plant);
            self.p.push(p);
            let c = if w < o1 { o1 / w } else { 1.0 };
            self.c.push(c);
            self.inv_c2.push(1.0 / (c * c));
            self.above_cap.push(w >= cap);
            if w >= cap {
                self.cap_rows.push(self.w.len() - 1);
            }
        }
    }

    /// The index range of each plant's points (one range per plant, in
    /// plant order; empty where a plant has none).
    pub fn segments(&self) -> Vec<std::ops::Range<usize>> {
        self.segment_ranges.clone()
    }

    /// L(jω_k) for the points `range` of plant `plant` (with a schedule,
    /// from that case's gains and [`Self::gain_rows`]).
    fn segment_loop<'s>(
        &'s self,
        plant: usize,
        range: std::ops::Range<usize>,
        x: &[f64],
    ) -> impl Iterator<Item = Complex64> + 's {
        let (rows, n, v) = if self.gain_rows.is_empty() {
            (&self.b, self.nv, x.to_vec())
        } else {
            (&self.gain_rows, self.n_gains, self.gains_of(plant, x))
        };
        rows[range.start * n..range.end * n]
            .chunks_exact(n)
            .map(move |b| Self::l(b, &v))
    }

    /// Plant `plant`'s lead θ (rad/s): its fixed lead when the problem
    /// gives one per plant, the searched θ otherwise.
    pub fn theta_of(&self, plant: usize) -> &[f64] {
        match &self.problem.leads {
            Some(leads) => leads.get(plant).map_or(&self.theta, |t| t.as_slice()),
            None => &self.theta,
        }
    }

    /// Recomputes the basis for θ (rad/s).
    pub fn set_theta(&mut self, theta: &[f64]) {
        self.theta = theta.to_vec();
        let mut b = std::mem::take(&mut self.b);
        b.clear();
        for k in 0..self.w.len() {
            self.push_basis(&mut b, self.plant_of[k], self.w[k], self.p[k]);
        }
        self.b = b;
        self.gain_rows.clear();
        if self.nv != self.n_gains {
            let mut tmp = [Complex64::new(0.0, 0.0); 3];
            for k in 0..self.w.len() {
                let theta = self.theta_of(self.plant_of[k]);
                self.structure().basis(self.w[k], theta, &mut tmp);
                let p = self.p[k];
                self.gain_rows
                    .extend(tmp[..self.n_gains].iter().map(|t| t * p));
            }
        }
        let mut modes = std::mem::take(&mut self.modes);
        for m in &mut modes {
            m.b.clear();
            self.push_basis(&mut m.b, m.plant, m.w, m.p);
        }
        self.modes = modes;
    }

    /// Appends the basis row of plant `plant` at ω (response `p`): for each
    /// schedule term j and gain g, b_g(jω; θ)·P·φ_j.
    fn push_basis(&self, out: &mut Vec<Complex64>, plant: usize, w: f64, p: Complex64) {
        let mut tmp = [Complex64::new(0.0, 0.0); 3];
        self.structure().basis(w, self.theta_of(plant), &mut tmp);
        for &f in &self.phi[plant] {
            for t in &tmp[..self.n_gains] {
                out.push(t * p * f);
            }
        }
    }

    /// Grid point k's basis row.
    #[inline]
    pub fn row(&self, k: usize) -> &[Complex64] {
        &self.b[k * self.nv..(k + 1) * self.nv]
    }

    /// Plant `plant`'s gains (k_p, k_i[, k_d]) for the variables `z`.
    pub fn gains_of(&self, plant: usize, z: &[f64]) -> Vec<f64> {
        if self.problem.schedule.is_none() {
            return z.to_vec();
        }
        super::schedule::GainSchedule::gains(&self.phi[plant], z, self.n_gains)
    }

    /// The variables of the same gains `x` at every plant (`x` itself
    /// without a schedule).
    pub fn embed(&self, x: &[f64]) -> Vec<f64> {
        match &self.problem.schedule {
            None => x.to_vec(),
            Some(s) => s
                .constant()
                .iter()
                .flat_map(|c| x.iter().map(move |g| c * g))
                .collect(),
        }
    }

    /// Whether every plant's gains lie within the gain bounds (relative
    /// slack `tol`).
    pub fn gains_within_bounds(&self, z: &[f64], tol: f64) -> bool {
        let gb = &self.problem.spec.gain_bounds;
        (0..self.problem.plant_count()).all(|i| gb.contains(&self.gains_of(i, z), tol))
    }

    #[inline]
    fn l(b: &[Complex64], x: &[f64]) -> Complex64 {
        let mut v = Complex64::new(0.0, 0.0);
        for (bi, xi) in b.iter().zip(x) {
            v += bi * xi;
        }
        v
    }

    /// L(jω_k) for every grid point.
    pub fn loop_on_grid(&self, x: &[f64]) -> Vec<Complex64> {
        let mut out = Vec::with_capacity(self.w.len());
        for (plant, range) in self.segment_ranges.iter().enumerate() {
            out.extend(self.segment_loop(plant, range.clone(), x));
        }
        out
    }

    /// The grid values of x, from squared magnitudes and without a division
    /// per point (min |1 + L|²/c², and the largest |L|²/|1 + L|² kept as a
    /// pair compared crosswise); a point whose squares overflow sends the
    /// whole grid through [`Self::eval_scaled`].
    pub fn eval(&self, x: &[f64]) -> GridEval {
        let mut acc = GridMaxima::default();
        let finite = if self.gain_rows.is_empty() {
            self.accumulate(&self.b, 0..self.w.len(), x, &mut acc)
        } else {
            self.segments()
                .into_iter()
                .enumerate()
                .all(|(plant, range)| {
                    let gains = self.gains_of(plant, x);
                    self.accumulate(&self.gain_rows, range, &gains, &mut acc)
                })
        };
        if !finite {
            return self.eval_scaled(x);
        }
        self.grid_eval(acc, x)
    }

    /// Adds the points `range` to the running maxima, with L(jω_k) =
    /// Σ_v rows[k·n + v]·x_v (n = x.len(); two and three variables get
    /// unrolled kernels); false when a square overflows.
    fn accumulate(
        &self,
        rows: &[Complex64],
        range: std::ops::Range<usize>,
        x: &[f64],
        acc: &mut GridMaxima,
    ) -> bool {
        let n = x.len();
        let rows = &rows[range.start * n..range.end * n];
        match *x {
            [x0, x1] => self.accumulate_with(rows, range, |b| b[0] * x0 + b[1] * x1, n, acc),
            [x0, x1, x2] => {
                self.accumulate_with(rows, range, |b| b[0] * x0 + b[1] * x1 + b[2] * x2, n, acc)
            }
            _ => self.accumulate_with(rows, range, |b| Self::l(b, x), n, acc),
        }
    }

    #[inline(always)]
    fn accumulate_with(
        &self,
        rows: &[Complex64],
        range: std::ops::Range<usize>,
        loop_at: impl Fn(&[Complex64]) -> Complex64,
        n: usize,
        acc: &mut GridMaxima,
    ) -> bool {
        let points = rows
            .chunks_exact(n)
            .zip(&self.inv_c2[range.clone()])
            .zip(&self.above_cap[range]);
        for ((row, &inv_c2), &above_cap) in points {
            let l = loop_at(row);
            let l2 = l.norm_sqr();
            let d2 = (l + 1.0).norm_sqr();
            if !(l2.is_finite() && d2.is_finite()) {
                return false;
            }
            acc.d2_min = acc.d2_min.min(d2 * inv_c2);
            if l2 * acc.mt_d2 > acc.mt_l2 * d2 {
                (acc.mt_l2, acc.mt_d2) = (l2, d2);
            }
            if above_cap {
                acc.cap2 = acc.cap2.max(l2);
            }
        }
        true
    }

    /// The [`GridEval`] of the maxima, with the structural-mode points.
    fn grid_eval(&self, acc: GridMaxima, x: &[f64]) -> GridEval {
        let GridMaxima {
            d2_min,
            mt_l2,
            mt_d2,
            cap2,
        } = acc;
        let j2 = 1.0 / d2_min;
        let mt2 = if mt_l2 == 0.0 { 0.0 } else { mt_l2 / mt_d2 };
        let mut cap_excess = if cap2 == f64::NEG_INFINITY {
            cap2
        } else {
            cap2.sqrt() - 1.0
        };
        for m in &self.modes {
            cap_excess = cap_excess.max(Self::l(&m.b, x).norm() / m.bound - 1.0);
        }
        let mut j = j2.sqrt();
        if !j.is_finite() {
            j = f64::INFINITY;
        }
        GridEval {
            j,
            cap_excess,
            mt: mt2.sqrt(),
        }
    }

    /// max |L|/bound − 1 over the above-cap points and structural-mode
    /// points only ([`GridEval::cap_excess`] without the rest of the grid).
    pub fn cap_excess(&self, x: &[f64]) -> f64 {
        // Squared magnitudes, one root at the end; `hypot` only on overflow.
        // Runs for every start candidate: unrolled for two and three gains.
        let cap2 = match (self.nv, x) {
            (2, &[a, b]) => self.max_cap_norm_sqr(&[a, b]),
            (3, &[a, b, c]) => self.max_cap_norm_sqr(&[a, b, c]),
            _ => self
                .cap_rows
                .iter()
                .map(|&k| Self::l(self.row(k), x).norm_sqr())
                .fold(f64::NEG_INFINITY, f64::max),
        };
        let cap = if cap2 == f64::NEG_INFINITY {
            cap2
        } else if cap2.is_finite() {
            cap2.sqrt()
        } else {
            self.b
                .chunks_exact(self.nv)
                .zip(&self.above_cap)
                .filter(|(_, &above)| above)
                .map(|(row, _)| Self::l(row, x).norm())
                .fold(f64::NEG_INFINITY, f64::max)
        };
        let mut excess = cap - 1.0;
        for m in &self.modes {
            excess = excess.max(Self::l(&m.b, x).norm() / m.bound - 1.0);
        }
        excess
    }

    /// max |L|² over the above-cap points for the `N` variables `x`
    /// (summed as [`Self::l`] sums them).
    fn max_cap_norm_sqr<const N: usize>(&self, x: &[f64; N]) -> f64 {
        let mut cap2 = f64::NEG_INFINITY;
        for &k in &self.cap_rows {
            cap2 = cap2.max(loop_of(&self.b[k * N..k * N + N], x).norm_sqr());
        }
        cap2
    }

    /// [`Self::eval`] with overflow-safe magnitudes (`hypot`).
    fn eval_scaled(&self, x: &[f64]) -> GridEval {
        let mut j: f64 = 0.0;
        let mut cap_excess = f64::NEG_INFINITY;
        let mut mt: f64 = 0.0;
        for k in 0..self.w.len() {
            let l = Self::l(self.row(k), x);
            let d = (l + 1.0).norm();
            j = j.max(self.c[k] / d);
            mt = mt.max(l.norm() / d);
            if self.above_cap[k] {
                cap_excess = cap_excess.max(l.norm() - 1.0);
            }
        }
        for m in &self.modes {
            cap_excess = cap_excess.max(Self::l(&m.b, x).norm() / m.bound - 1.0);
        }
        if !j.is_finite() {
            j = f64::INFINITY;
        }
        GridEval { j, cap_excess, mt }
    }

    /// The controller-plus-plant loop for x at the current θ (the first
    /// plant's).
    pub fn open_loop(&self, x: &[f64]) -> Result<OpenLoop> {
        self.open_loop_of(0, x)
    }

    /// The loop of the controller x (at the current θ) with plant `plant`.
    pub fn open_loop_of(&self, plant: usize, x: &[f64]) -> Result<OpenLoop> {
        let gains = self.gains_of(plant, x);
        let mut blocks = vec![self.structure().to_block(&gains, self.theta_of(plant))?];
        blocks.extend(self.problem.plant_at(plant).blocks().iter().cloned());
        OpenLoop::new(blocks)
    }

    /// Closed-loop stability of x (the core's check, delays included). A
    /// loop that cannot even be built (overflowing gains) counts as unstable.
    pub fn is_stable(&mut self, x: &[f64]) -> bool {
        if x.iter().any(|v| !v.is_finite()) {
            return false;
        }
        // The grid's encirclement count rejects most unstable candidates at
        // no cost; only loops it finds stable get the core's exact check (a
        // wrong grid count can only reject, never accept).
        if !self.grid_says_stable(x) {
            self.counters.grid_rejections += 1;
            return false;
        }
        (0..self.problem.plant_count()).all(|plant| self.is_stable_with(plant, x))
    }

    /// The core's exact check with every plant (no grid screen: for gains
    /// the screen already passed).
    pub(crate) fn is_stable_exactly(&mut self, x: &[f64]) -> bool {
        (0..self.problem.plant_count()).all(|plant| self.is_stable_with(plant, x))
    }

    /// The core's exact check of the loop with plant `plant`.
    fn is_stable_with(&mut self, plant: usize, x: &[f64]) -> bool {
        if self.counters.undecided_checks >= MAX_UNDECIDED_CHECKS {
            return false;
        }
        self.counters.stability_checks += 1;
        let t_s = std::time::Instant::now();
        let r = match self
            .open_loop_of(plant, x)
            .and_then(|l| closed_loop_stability(&l))
        {
            Ok(s) => s.stable,
            Err(_) => {
                self.counters.undecided_checks += 1;
                false
            }
        };
        self.counters.stability_us += t_s.elapsed().as_micros() as u64;
        r
    }

    /// Nyquist count on the grid: with P open-loop RHP poles and m poles at
    /// the origin (indented to the right, each turning 1 + L by −π), the
    /// closed loop has Z = P + m/2 − Δ/π RHP poles, Δ the phase change of
    /// 1 + L(jω) from the grid's first to its last frequency (≈ 0⁺ to ∞ on
    /// this grid). Unwrapping assumes steps below π; the verdict is a
    /// filter only.
    ///
    /// A plant pole on the imaginary axis at jω₀ (ω₀ > 0, within the
    /// [`AXIS_TOL`](crate::analysis::stability::AXIS_TOL) of the core's check, which
    /// leaves it out of P) is passed on the contour's indentation to its
    /// right, which turns 1 + L by −π; the step across it is |1 + L| ≈ ∞ on
    /// both sides with opposite directions, so its phase is taken on the
    /// branch nearest −π per such pole.
    pub fn grid_says_stable(&self, x: &[f64]) -> bool {
        self.segments()
            .into_iter()
            .enumerate()
            .all(|(plant, range)| self.segment_says_stable(plant, range, x))
    }

    /// [`grid_says_stable`](Self::grid_says_stable) for one plant's points.
    fn segment_says_stable(&self, plant: usize, range: std::ops::Range<usize>, x: &[f64]) -> bool {
        let plant_loop = self.problem.plant_at(plant);
        let axis: Vec<f64> = plant_loop
            .poles()
            .iter()
            .filter(|p| {
                p.im > 0.0 && p.re.abs() <= crate::analysis::stability::AXIS_TOL * p.norm().max(1.0)
            })
            .map(|p| p.im)
            .collect();
        let delta = if axis.is_empty() {
            self.phase_change(plant, range, x)
        } else {
            self.phase_change_past_axis_poles(range, x, &axis)
        };
        let origin = |v: &[Complex64]| v.iter().filter(|p| p.norm() <= 1e-12).count() as f64;
        let integrator = if self.gains_of(plant, x).get(1).is_some_and(|ki| *ki != 0.0) {
            1.0
        } else {
            0.0
        };
        let m = integrator + origin(plant_loop.poles()) - origin(plant_loop.zeros());
        let p_rhp = crate::analysis::unstable_poles(plant_loop).len() as f64;
        let z = p_rhp + 0.5 * m - delta / std::f64::consts::PI;
        z.abs() < 0.25
    }

    /// The phase change of 1 + L along the grid points `range` (steps below
    /// π): arg at the last point minus arg at the first, plus 2π per signed
    /// crossing of the negative real axis by the segments between points —
    /// the sum of the steps' principal arguments with two `atan2` in all.
    fn phase_change(&self, plant: usize, range: std::ops::Range<usize>, x: &[f64]) -> f64 {
        let (rows, n, v) = if self.gain_rows.is_empty() {
            (&self.b, self.nv, std::borrow::Cow::Borrowed(x))
        } else {
            let gains = self.gains_of(plant, x);
            (
                &self.gain_rows,
                self.n_gains,
                std::borrow::Cow::Owned(gains),
            )
        };
        let rows = &rows[range.start * n..range.end * n];
        // The count runs for every start candidate: unrolled for the usual
        // two and three gains (the same sums, in the same order, as `l`).
        match (n, &v[..]) {
            (2, &[a, b]) => phase_change_of_rows(rows, &[a, b]),
            (3, &[a, b, c]) => phase_change_of_rows(rows, &[a, b, c]),
            _ => phase_change_of(rows.chunks_exact(n).map(|b| Self::l(b, &v))),
        }
    }

    /// [`Self::phase_change`] with plant poles on the imaginary axis at
    /// `axis` (rad/s): the step across each is taken on the branch nearest
    /// −π.
    fn phase_change_past_axis_poles(
        &self,
        range: std::ops::Range<usize>,
        x: &[f64],
        axis: &[f64],
    ) -> f64 {
        use std::f64::consts::{PI, TAU};
        let mut delta = 0.0;
        let mut prev: Option<(f64, Complex64)> = None;
        for k in range {
            let (b, w) = (self.row(k), self.w[k]);
            let v = Self::l(b, x) + 1.0;
            if !(v.re.is_finite() && v.im.is_finite()) {
                continue;
            }
            if let Some((pw, p)) = prev {
                let step = (v / p).arg();
                let crossed = axis.iter().filter(|&&w0| pw < w0 && w0 <= w).count();
                delta += if crossed == 0 {
                    step
                } else {
                    let target = -PI * crossed as f64;
                    step - TAU * ((step - target) / TAU).round()
                };
            }
            prev = Some((w, v));
        }
        delta
    }

    /// |S(jω)|·c(ω) and |L(jω)| at an arbitrary frequency (exact plant).
    fn exact(&mut self, plant: usize, x: &[f64], w: f64) -> (f64, Complex64) {
        self.counters.response_evaluations += 1;
        let p = self.problem.plant_at(plant).response(w);
        let mut b = Vec::with_capacity(self.nv);
        self.push_basis(&mut b, plant, w, p);
        let l = Self::l(&b, x);
        let o1 = self.problem.spec.omega_1;
        let c = if w < o1 { o1 / w } else { 1.0 };
        (c / (l + 1.0).norm(), l)
    }

    /// Continuous maxima between grid points (Brent in ln ω around every
    /// grid local maximum within 10 % of the top): the worst weighted
    /// sensitivity and the worst cap excess (value, frequency), and every
    /// refined maximum frequency worth adding to the grid (the optimum
    /// usually equalises several peaks, so all of them are added at once).
    pub fn refine(&mut self, x: &[f64]) -> Refined {
        let ls = self.loop_on_grid(x);
        let sj: Vec<f64> = (0..self.w.len())
            .map(|k| self.c[k] / (ls[k] + 1.0).norm())
            .collect();
        let top = sj.iter().cloned().fold(0.0, f64::max);
        let mut out = Refined {
            s: (top, f64::NAN, 0),
            cap: (f64::NEG_INFINITY, f64::NAN, 0),
            add: Vec::new(),
        };
        for (plant, range) in self.segments().into_iter().enumerate() {
            self.refine_sensitivity(plant, range.clone(), x, (&sj, top), &mut out);
            self.refine_cap(plant, range, x, &ls, &mut out);
        }
        out
    }

    /// The sensitivity part of [`refine`](Self::refine) on one plant's
    /// points `range` (`sj` = |S|·c on the grid, `top` its maximum).
    fn refine_sensitivity(
        &mut self,
        plant: usize,
        range: std::ops::Range<usize>,
        x: &[f64],
        (sj, top): (&[f64], f64),
        out: &mut Refined,
    ) {
        let (first, last) = (range.start, range.end.saturating_sub(1));
        for k in range {
            let left = if k > first {
                sj[k - 1]
            } else {
                f64::NEG_INFINITY
            };
            let right = if k < last {
                sj[k + 1]
            } else {
                f64::NEG_INFINITY
            };
            if !(sj[k] >= left && sj[k] >= right && sj[k] >= 0.9 * top) {
                continue;
            }
            if sj[k] >= out.s.0 {
                out.s = (sj[k], self.w[k], plant);
            }
            let a = self.w[k.saturating_sub(1).max(first)].ln();
            let b = self.w[(k + 1).min(last)].ln();
            if b > a {
                let (wl, v) = brent_maximize(|y| self.exact(plant, x, y.exp()).0, a, b, 1e-10);
                if v > out.s.0 {
                    out.s = (v, wl.exp(), plant);
                }
                if v > top * (1.0 - 1e-3) && v > sj[k] * (1.0 + 1e-9) {
                    out.add.push((plant, wl.exp()));
                }
            }
        }
    }

    /// The cap part of [`refine`](Self::refine) on one plant's points
    /// `range` (`ls` = L on the grid).
    fn refine_cap(
        &mut self,
        plant: usize,
        range: std::ops::Range<usize>,
        x: &[f64],
        ls: &[Complex64],
        out: &mut Refined,
    ) {
        let cap: Vec<usize> = range.filter(|&k| self.above_cap[k]).collect();
        for (idx, &k) in cap.iter().enumerate() {
            let (m2, left, right) = with_neighbours(ls, &cap, idx);
            if !(m2 >= left && m2 >= right && m2 >= 0.25) {
                continue;
            }
            let m = m2.sqrt();
            if m - 1.0 > out.cap.0 {
                out.cap = (m - 1.0, self.w[k], plant);
            }
            let a = self.w[cap[idx.saturating_sub(1)]].ln();
            let b = self.w[cap[(idx + 1).min(cap.len() - 1)]].ln();
            if b > a {
                let (wl, v) =
                    brent_maximize(|y| self.exact(plant, x, y.exp()).1.norm(), a, b, 1e-10);
                if v - 1.0 > out.cap.0 {
                    out.cap = (v - 1.0, wl.exp(), plant);
                }
                if v > 1.0 - 1e-3 && v > m * (1.0 + 1e-9) {
                    out.add.push((plant, wl.exp()));
                }
            }
        }
    }
}

/// Frequencies sorted, with duplicates within 1e-12 relative merged (the
/// known response kept).
fn merge_frequencies(mut all: Vec<(f64, Option<Complex64>)>) -> Vec<(f64, Option<Complex64>)> {
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    all.dedup_by(|b, a| {
        if (b.0 - a.0).abs() <= 1e-12 * a.0 {
            if a.1.is_none() {
                a.1 = b.1;
            }
            true
        } else {
            false
        }
    });
    all
}

/// Continuous maxima found by [`Workspace::refine`].
#[derive(Debug, Clone)]
pub struct Refined {
    /// Worst |S|·c, its frequency (rad/s) and plant.
    pub s: (f64, f64, usize),
    /// Worst |L| − 1 above the cap, its frequency and plant.
    pub cap: (f64, f64, usize),
    /// Refined maxima to add to the grid: (plant, frequency).
    pub add: Vec<(usize, f64)>,
}

/// Per-iteration record of the CCP.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct InnerStep {
    /// Grid M_s bound after the step.
    pub ms: f64,
    /// The subproblem's r (lower bound on min |1 + L|/c).
    pub r: f64,
    /// k_i after the step (1/s).
    pub ki: f64,
    /// Backtracking halvings needed for stability.
    pub halvings: u32,
}

/// Result of one CCP run.
#[derive(Debug, Clone)]
pub struct CcpOutcome {
    /// The gains reached (k_p, k_i[, k_d]).
    pub x: Vec<f64>,
    /// Their values on the grid.
    pub eval: GridEval,
    /// Per iteration: M_s bound and backtracking.
    pub steps: Vec<InnerStep>,
    /// Why the run stopped, in words.
    pub reason: String,
}

pub(crate) fn ki_objective(x: &[f64], signs: &[f64]) -> f64 {
    let s = if signs[1] != 0.0 {
        signs[1]
    } else {
        x[1].signum()
    };
    s * x[1]
}

/// The fixed data of one CCP run.
struct CcpRun<'s> {
    signs: &'s [f64],
    objective: Objective,
    tol: f64,
    n: usize,
    ms_max: f64,
    bounds: Vec<(f64, f64)>,
    /// A schedule's roughness rows D: the run minimises ‖D z‖₂ with the
    /// grid M_s bound held at `ms_max` (objective `MaxKi`'s constrained
    /// form, another objective), see [`smooth_verified`].
    smooth: Option<&'s [Vec<f64>]>,
    /// Whether every step gets the core's exact stability check, or the
    /// grid's count only (the run's last iterate is then checked exactly,
    /// and the run repeated with exact steps when it fails).
    exact_steps: bool,
}

impl<'a> CcpRun<'a> {
    /// A run with grid-screened steps, its bounds and M_s cap from `ws`'s problem.
    fn new(ws: &Workspace, signs: &'a [f64], objective: Objective, tol: f64) -> Self {
        let prob = ws.problem;
        CcpRun {
            signs,
            objective,
            tol,
            n: ws.nv,
            ms_max: prob.spec.ms_max.unwrap_or(f64::INFINITY),
            bounds: prob.spec.gain_bounds.intervals(ws.n_gains),
            smooth: None,
            exact_steps: false,
        }
    }
}

/// ‖D z‖₂ of roughness rows `d`.
pub(crate) fn roughness(d: &[Vec<f64>], z: &[f64]) -> f64 {
    d.iter()
        .map(|row| row.iter().zip(z).map(|(a, b)| a * b).sum::<f64>().powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The CCP's state between steps (argmin's shape: [`CcpState::init`], then
/// [`next_iter`] until it says the run is done).
struct CcpState {
    /// The current iterate (gains) and its grid evaluation.
    x: Vec<f64>,
    ev: GridEval,
    steps: Vec<InnerStep>,
    /// Frequencies added to the active sets by earlier re-solves.
    sticky_s: Vec<usize>,
    sticky_c: Vec<usize>,
    /// M_t continuation: while the iterate violates M_t ≤ mt_max, each step
    /// asks for this fraction of its M_t (the current iterate always meets
    /// its own M_t, so the subproblem stays feasible for factors near 1).
    mt_factor: f64,
}

impl CcpState {
    fn init(ws: &mut Workspace, x0: &[f64]) -> Self {
        CcpState {
            x: x0.to_vec(),
            ev: ws.eval(x0),
            steps: Vec::new(),
            sticky_s: Vec::new(),
            sticky_c: Vec::new(),
            mt_factor: 0.95,
        }
    }
}

/// What a step decided.
enum Next {
    /// Take another step.
    Continue,
    /// The run is over, and why (converged or not, in words).
    Done { reason: String },
}

/// The M_t bound a step asks for, and whether the iterate still violates
/// mt_max (the continuation phase).
fn mt_target(ws: &Workspace, st: &CcpState) -> (Option<f64>, bool) {
    let spec = &ws.problem.spec;
    let phase1 = spec.mt_max.is_some_and(|m| st.ev.mt > m * (1.0 + 1e-9));
    let target = spec.mt_max.map(|m| {
        if phase1 {
            m.max(st.ev.mt * st.mt_factor)
        } else {
            m
        }
    });
    (target, phase1)
}

/// The initial active sets: frequencies where |1 + L|/c is near the
/// reference r or a local minimum, and above-cap frequencies where |L| is
/// near 1 or a local maximum (the first always). Returns (sensitivity rows,
/// all above-cap indices, active cap rows).
fn active_sets(
    ws: &Workspace,
    ls: &[Complex64],
    run: &CcpRun,
    ev: &GridEval,
) -> (Vec<usize>, Vec<usize>, Vec<usize>) {
    let nk = ws.w.len();
    // Squared margins |1 + L|²/c² (the tests below compare squares).
    let margin: Vec<f64> = (0..nk)
        .map(|k| (ls[k] + 1.0).norm_sqr() / (ws.c[k] * ws.c[k]))
        .collect();
    let r_ref = match run.objective {
        Objective::MinMs => 1.0 / ev.j,
        Objective::MaxKi => 1.0 / run.ms_max,
    };
    let r2 = r_ref * r_ref;
    // Neighbours only within a plant's segment.
    let same = |a: usize, b: usize| ws.plant_of[a] == ws.plant_of[b];
    let local_minimum = |k: usize| {
        let left = if k > 0 && same(k - 1, k) {
            margin[k - 1]
        } else {
            f64::INFINITY
        };
        let right = if k + 1 < nk && same(k + 1, k) {
            margin[k + 1]
        } else {
            f64::INFINITY
        };
        margin[k] <= left && margin[k] <= right && margin[k] <= 9.0 * r2
    };
    let mut sens_idx: Vec<usize> = Vec::new();
    let many_plants = ws.problem.plant_count() > 1;
    for range in ws.segments() {
        let near: Vec<usize> = range
            .clone()
            .filter(|&k| margin[k] <= 1.21 * r2 && !local_minimum(k))
            .collect();
        // Over many plants, a flat stretch (Stein's line over a decade of
        // an integrating loop) gives each case hundreds of nearly parallel
        // rows: keep an even sample of it; a violated point off the sample
        // is added by the re-solves. A single loop keeps them all (few
        // enough, and its CCP path stays the one of every earlier release).
        let stride = if many_plants {
            near.len().div_ceil(MAX_NEAR_ROWS).max(1)
        } else {
            1
        };
        sens_idx.extend(near.iter().step_by(stride));
        sens_idx.extend(range.filter(|&k| local_minimum(k)));
    }
    sens_idx.sort_unstable();
    let mut cap_idx_all: Vec<usize> = Vec::new();
    let mut cap_idx: Vec<usize> = Vec::new();
    for range in ws.segments() {
        let seg: Vec<usize> = range.filter(|&k| ws.above_cap[k]).collect();
        for (i, &k) in seg.iter().enumerate() {
            let (m, left, right) = with_neighbours(ls, &seg, i);
            if i == 0 || m >= 0.9025 || (m >= left && m >= right && m >= 0.04) {
                cap_idx.push(k);
            }
        }
        cap_idx_all.extend(seg);
    }
    (sens_idx, cap_idx_all, cap_idx)
}

/// The subproblem on the active sets: its rows linearized at the iterate
/// (`ls` = L on the grid there), then one SOCP solve.
fn solve_subproblem(
    ws: &mut Workspace,
    run: &CcpRun,
    ls: &[Complex64],
    active: (&[usize], &[usize]),
    mt_target: Option<f64>,
    ev_mt: f64,
) -> Result<Option<SocpSolution>> {
    // Between SOCP solves: the point where a cancelled or out-of-time
    // design stops.
    ws.control.check()?;
    let (solved, rows, micros) = build_and_solve(ws, run, ls, active, mt_target, ev_mt)?;
    ws.counters.socp_solves += 1;
    ws.counters.socp_us += micros;
    ws.counters.socp_rows += rows as u64;
    Ok(solved)
}

/// The subproblem's rows (borrowing the workspace's basis rows) and its
/// solve: the solution, the number of sensitivity and cap rows, and the
/// time in the solve (µs).
fn build_and_solve(
    ws: &Workspace,
    run: &CcpRun,
    ls: &[Complex64],
    (sens_idx, cap_idx): (&[usize], &[usize]),
    mt_target: Option<f64>,
    ev_mt: f64,
) -> Result<(Option<SocpSolution>, usize, u64)> {
    let u = |k: usize| {
        let v = ls[k] + 1.0;
        v / v.norm()
    };
    let sens: Vec<SensRow> = sens_idx
        .iter()
        .map(|&k| SensRow {
            b: ws.row(k),
            c: ws.c[k],
            u: u(k),
        })
        .collect();
    let mut caps: Vec<CapRow> = cap_idx
        .iter()
        .map(|&k| CapRow {
            b: ws.row(k),
            bound: 1.0,
        })
        .collect();
    caps.extend(ws.modes.iter().map(|m| CapRow {
        b: &m.b,
        bound: m.bound,
    }));
    let mt_rows: Vec<SensRow> = match mt_target {
        Some(mt) => (0..ws.w.len())
            .filter(|&k| ls[k].norm() / (ls[k] + 1.0).norm() >= 0.6 * mt.min(ev_mt.max(1.0)))
            .map(|k| SensRow {
                b: ws.row(k),
                c: 1.0,
                u: u(k),
            })
            .collect(),
        None => Vec::new(),
    };
    let socp = Socp {
        n: run.n,
        law: &ws.law,
        sens: &sens,
        caps: &caps,
        mt: mt_target.map(|m| (m, mt_rows.as_slice())),
        signs: run.signs,
        bounds: &run.bounds,
        objective: match (run.objective, run.smooth) {
            (Objective::MaxKi, Some(rows)) => SocpObjective::MinNorm {
                r_min: 1.0 / run.ms_max,
                rows,
            },
            (Objective::MinMs, _) => SocpObjective::MaxR,
            (Objective::MaxKi, None) => SocpObjective::MaxKi {
                r_min: 1.0 / run.ms_max,
                sign: if run.signs[1] != 0.0 {
                    run.signs[1]
                } else {
                    1.0
                },
            },
        },
    };
    let t_s = std::time::Instant::now();
    let solved = socp.solve()?;
    let micros = t_s.elapsed().as_micros() as u64;
    Ok((solved, sens.len() + caps.len(), micros))
}

/// Solves the subproblem, growing the active sets where the solution
/// violates a constraint off them (the worst frequency each time, kept for
/// later steps), at most [`MAX_RESOLVES`] times.
fn solve_on_active_sets(
    ws: &mut Workspace,
    run: &CcpRun,
    st: &mut CcpState,
    ls: &[Complex64],
    mt_target: Option<f64>,
) -> Result<Option<(SocpSolution, GridEval)>> {
    let (mut sens_idx, cap_idx_all, mut cap_idx) = active_sets(ws, ls, run, &st.ev);
    let mut resolves = 0;
    loop {
        sens_idx.extend(st.sticky_s.iter().copied());
        sens_idx.sort_unstable();
        sens_idx.dedup();
        cap_idx.extend(st.sticky_c.iter().copied());
        cap_idx.sort_unstable();
        cap_idx.dedup();
        let Some(sol) = solve_subproblem(ws, run, ls, (&sens_idx, &cap_idx), mt_target, st.ev.mt)?
        else {
            return Ok(None);
        };
        let e = ws.eval(&sol.x);
        let bound = match run.objective {
            Objective::MinMs => 1.0 / sol.r.max(1e-300),
            Objective::MaxKi => run.ms_max,
        };
        let before = (st.sticky_c.len(), st.sticky_s.len());
        if e.cap_excess > 1e-9 || e.j > bound * (1.0 + 1e-9) {
            let ln = ws.loop_on_grid(&sol.x);
            for range in ws.segments() {
                if e.cap_excess > 1e-9 {
                    let worst = cap_idx_all
                        .iter()
                        .copied()
                        .filter(|k| range.contains(k))
                        .max_by(|&a, &b| ln[a].norm_sqr().total_cmp(&ln[b].norm_sqr()));
                    if let Some(k) = worst {
                        if ln[k].norm() > 1.0 + 1e-9 && !cap_idx.contains(&k) {
                            st.sticky_c.push(k);
                        }
                    }
                }
                if e.j > bound * (1.0 + 1e-9) {
                    let weighted = |k: usize| ws.c[k] * ws.c[k] / (ln[k] + 1.0).norm_sqr();
                    let worst = range
                        .clone()
                        .max_by(|&a, &b| weighted(a).total_cmp(&weighted(b)));
                    if let Some(k) = worst {
                        if weighted(k).sqrt() > bound * (1.0 + 1e-9) && !sens_idx.contains(&k) {
                            st.sticky_s.push(k);
                        }
                    }
                }
            }
        }
        let added = (st.sticky_c.len(), st.sticky_s.len()) != before;
        resolves += 1;
        if !added || resolves >= MAX_RESOLVES {
            return Ok(Some((sol, e)));
        }
    }
}

/// The step toward the subproblem's solution, halved back toward the
/// current iterate until it is stable, improving and within the cap (at
/// most [`MAX_HALVINGS`] times): the new iterate, its evaluation and the
/// halvings, or `None` when no such step exists.
fn backtrack(
    ws: &mut Workspace,
    run: &CcpRun,
    st: &CcpState,
    (sol, e_new): (&SocpSolution, GridEval),
    (mt_target, mt_phase1): (Option<f64>, bool),
) -> Option<(Vec<f64>, GridEval, u32)> {
    let (ev, ms_max, objective) = (&st.ev, run.ms_max, run.objective);
    let mut t = 1.0;
    let mut halvings = 0u32;
    let mut cand = sol.x.clone();
    let mut ce = e_new;
    loop {
        let better = match objective {
            _ if mt_phase1 => {
                ce.mt < ev.mt && (objective == Objective::MinMs || ce.j <= ms_max * (1.0 + 1e-9))
            }
            Objective::MinMs => ce.j <= ev.j * (1.0 + 1e-12),
            Objective::MaxKi => ce.j <= ms_max * (1.0 + 1e-9),
        } && mt_target.is_none_or(|m| ce.mt <= m.max(ev.mt) * (1.0 + 1e-9));
        let stable = if run.exact_steps {
            ws.is_stable(&cand)
        } else {
            ws.grid_says_stable(&cand)
        };
        if better && ce.cap_excess <= 1e-9 && stable {
            return Some((cand, ce, halvings));
        }
        if halvings as usize >= MAX_HALVINGS {
            return None;
        }
        halvings += 1;
        t *= 0.5;
        cand =
            st.x.iter()
                .zip(&sol.x)
                .map(|(a, b)| a + t * (b - a))
                .collect();
        ce = ws.eval(&cand);
    }
}

/// One CCP step: linearize at the iterate, solve the subproblem on the
/// active sets, take the stable improving step, and decide whether the run
/// has converged (relative progress below `tol`, outside the M_t phase).
fn next_iter(ws: &mut Workspace, run: &CcpRun, st: &mut CcpState) -> Result<Next> {
    ws.counters.inner_iterations += 1;
    let (mt_target, mt_phase1) = mt_target(ws, st);
    let ls = ws.loop_on_grid(&st.x);
    let Some((sol, e_new)) = solve_on_active_sets(ws, run, st, &ls, mt_target)? else {
        if mt_phase1 && st.mt_factor < 0.99 {
            st.mt_factor = 0.995;
            return Ok(Next::Continue);
        }
        return Ok(Next::Done {
            reason:
                "the convex subproblem had no solution (numerical); stopped at the last iterate"
                    .into(),
        });
    };
    let Some((xn, en, halvings)) = backtrack(ws, run, st, (&sol, e_new), (mt_target, mt_phase1))
    else {
        return Ok(Next::Done {
            reason: "no stable improving step (stability boundary or grid limit); stopped at the last stable iterate".into(),
        });
    };
    let progress = match (run.objective, run.smooth) {
        (Objective::MaxKi, Some(d)) => {
            let (a, b) = (roughness(d, &st.x), roughness(d, &xn));
            (a - b) / a.max(1e-300)
        }
        (Objective::MinMs, _) => (st.ev.j - en.j) / st.ev.j,
        (Objective::MaxKi, None) => {
            let (a, b) = (ki_objective(&st.x, run.signs), ki_objective(&xn, run.signs));
            (b - a) / a.abs().max(1e-300)
        }
    };
    st.x = xn;
    st.ev = en;
    st.steps.push(InnerStep {
        ms: st.ev.j,
        r: sol.r,
        ki: st.x[1],
        halvings,
    });
    if progress.abs() <= run.tol && !mt_phase1 {
        return Ok(Next::Done {
            reason: format!("relative progress {progress:.2e} below {:.1e}", run.tol),
        });
    }
    Ok(Next::Continue)
}

/// Runs the CCP from a stable x0 that meets the constraints on the grid.
/// `signs` are the gains' fixed signs. For `max_ki`, x0 must already have
/// grid M_s ≤ ms_max. At most `max_iter` steps.
pub fn run_ccp(
    ws: &mut Workspace,
    x0: &[f64],
    signs: &[f64],
    objective: Objective,
    tol: f64,
    max_iter: usize,
) -> Result<CcpOutcome> {
    // The grid's count almost never disagrees with the exact check, which
    // costs ~100× more: steps are screened on the grid, the end proven.
    let start = CcpStart {
        x0,
        signs,
        proven: true,
    };
    run_ccp_proving_if(ws, start, objective, (tol, max_iter), |_| true)?
        .map(|(out, _)| out)
        .ok_or_else(|| Error::numerical("design", "a proven CCP start was refuted"))
}

/// Where a CCP run starts: the gains, their signs and whether the exact
/// check proved x0 stable (otherwise only the grid's count screened it).
#[derive(Debug, Clone, Copy)]
pub struct CcpStart<'a> {
    pub x0: &'a [f64],
    pub signs: &'a [f64],
    pub proven: bool,
}

/// A CCP run (tolerance and iteration limit `limits`) whose end is proven
/// by the exact check only where `worth_proving` says the end matters —
/// the outer search asks for it only where the end improves on the best
/// design so far, since the others only steer the search. When the proof
/// fails the run repeats with an exact check at every step (from x0, once
/// x0 itself is proven; `Ok(None)` when a screened x0 is not stable). The
/// outcome and whether its end is proven. A screened x0 costs no exact
/// check of its own: it is proven only when the end is not.
pub fn run_ccp_proving_if(
    ws: &mut Workspace,
    start: CcpStart,
    objective: Objective,
    (tol, max_iter): (f64, usize),
    worth_proving: impl Fn(&CcpOutcome) -> bool,
) -> Result<Option<(CcpOutcome, bool)>> {
    let CcpStart { x0, signs, proven } = start;
    let mut run = CcpRun::new(ws, signs, objective, tol);
    let out = ccp_steps(ws, &run, x0, max_iter)?;
    if !worth_proving(&out) {
        return Ok(Some((out, false)));
    }
    if out.x == x0 && proven {
        return Ok(Some((out, true)));
    }
    if out.x != x0 && ws.is_stable(&out.x) {
        return Ok(Some((out, true)));
    }
    if !proven && !ws.is_stable(x0) {
        return Ok(None);
    }
    if out.x == x0 {
        return Ok(Some((out, true)));
    }
    run.exact_steps = true;
    ccp_steps(ws, &run, x0, max_iter).map(|out| Some((out, true)))
}

/// The steps of one CCP run from x0 (at most `max_iter`).
fn ccp_steps(ws: &mut Workspace, run: &CcpRun, x0: &[f64], max_iter: usize) -> Result<CcpOutcome> {
    let mut st = CcpState::init(ws, x0);
    let mut reason = format!("inner iteration limit {max_iter} reached");
    for _ in 0..max_iter {
        if let Next::Done { reason: r } = next_iter(ws, run, &mut st)? {
            reason = r;
            break;
        }
    }
    Ok(CcpOutcome {
        x: st.x,
        eval: st.ev,
        steps: st.steps,
        reason,
    })
}

/// A verified design at fixed θ.
#[derive(Debug, Clone)]
pub struct Verified {
    /// The verified gains (k_p, k_i[, k_d]).
    pub x: Vec<f64>,
    /// Grid M_s bound (max |S|·c on the working grid).
    pub j_grid: f64,
    /// Continuous max |S|·c (the core's M_s and Brent-refined peaks).
    pub j_true: f64,
    /// Continuous cap excess max |L|/bound − 1 (≤ 1e-6 when verified).
    pub cap_excess: f64,
    /// The core's analysis of the designed loop (of a multi-model design:
    /// the loop with the largest M_s).
    pub analysis: AnalysisReport,
    /// The core's analysis of the loop with each plant, in plant order.
    pub analyses: Vec<AnalysisReport>,
    /// Whether the continuous checks agree with the grid within VERIFY_TOL.
    pub verified: bool,
    /// Verification rounds run (each a CCP run on a refined grid).
    pub rounds: usize,
    /// The CCP steps of all rounds.
    pub steps: Vec<InnerStep>,
    /// Why the last CCP run stopped, in words.
    pub ccp_reason: String,
}

impl Verified {
    /// Gains `x` with their analyses and round check, the verdict, the
    /// rounds run, the CCP steps and why the last run stopped.
    fn checked(
        x: Vec<f64>,
        (analyses, check): (Vec<AnalysisReport>, &RoundCheck),
        verified: bool,
        rounds: usize,
        steps: Vec<InnerStep>,
        ccp_reason: String,
    ) -> Self {
        Verified {
            x,
            j_grid: check.j_grid,
            j_true: check.j_true,
            cap_excess: check.cap_excess,
            analysis: worst_loop(&analyses).clone(),
            analyses,
            verified,
            rounds,
            steps,
            ccp_reason,
        }
    }
}

/// CCP to convergence, then the continuous check: the core's `analyze`
/// M_s and Brent-refined maxima of |S|·c and |L| are compared with the grid
/// values; the worst frequencies are added and the CCP re-run until they
/// agree within [`VERIFY_TOL`] and the cap holds within it.
pub fn verify(
    ws: &mut Workspace,
    x0: &[f64],
    signs: &[f64],
    objective: Objective,
    tol: f64,
    max_iter: usize,
) -> Result<Verified> {
    let mut x = x0.to_vec();
    // For max_ki: the last gains known to meet ms_max (x0 meets it on the
    // grid), to return to when added frequencies show x does not.
    let mut anchor = x0.to_vec();
    let mut steps = Vec::new();
    for round in 1..=MAX_VERIFY_ROUNDS {
        let out = run_ccp(ws, &x, signs, objective, tol, max_iter)?;
        steps.extend(out.steps.iter().copied());
        x = out.x;
        let analyses = analyze_designed(ws, &x)?;
        let limit = (objective == Objective::MaxKi)
            .then(|| ws.problem.spec.ms_max.unwrap_or(f64::INFINITY));
        let check = RoundCheck::new(ws, &x, limit, &analyses)?;
        if check.ok_s {
            anchor.clone_from(&x);
        }
        let ok = check.ok_s && check.ok_c && check.ok_t;
        if !ok && round == MAX_VERIFY_ROUNDS && objective == Objective::MaxKi {
            if let Some((x, (analyses, check))) =
                feasible_toward(ws, &x, &anchor, signs, tol, max_iter)?
            {
                let reason = format!(
                    "{}; the last gains verified continuously on the segment toward a verified design",
                    out.reason
                );
                return Ok(Verified::checked(
                    x,
                    (analyses, &check),
                    true,
                    round,
                    steps,
                    reason,
                ));
            }
        }
        if ok || round == MAX_VERIFY_ROUNDS {
            return Ok(Verified::checked(
                x,
                (analyses, &check),
                ok,
                round,
                steps,
                out.reason,
            ));
        }
        ws.insert_per_plant(&check.worst_frequencies(&analyses));
        pull_onto_cap(ws, &mut x);
        if objective == Objective::MaxKi {
            restore_ms_bound(ws, &mut x, &anchor, signs, tol, max_iter)?;
        }
    }
    Err(Error::numerical(
        "design verification",
        "no verification round ran",
    ))
}

/// The loop with the largest M_s of the per-plant analyses (the first on
/// ties; `analyses` holds one per plant, so it is never empty).
pub fn worst_loop(analyses: &[AnalysisReport]) -> &AnalysisReport {
    let mut worst = &analyses[0];
    for a in &analyses[1..] {
        if a.ms > worst.ms {
            worst = a;
        }
    }
    worst
}

/// The core's analysis of the designed loop with gains `x` and each plant,
/// refused when it finds a closed loop unstable.
fn analyze_designed(ws: &mut Workspace, x: &[f64]) -> Result<Vec<AnalysisReport>> {
    (0..ws.problem.plant_count())
        .map(|plant| analyze_with(ws, plant, x))
        .collect()
}

/// [`analyze_designed`] for one plant.
fn analyze_with(ws: &mut Workspace, plant: usize, x: &[f64]) -> Result<AnalysisReport> {
    let l = ws.open_loop_of(plant, x)?;
    let analysis = analyze(&l, &AnalysisOptions::default())?;
    if !analysis.closed_loop_stable {
        // Every step's exact check (without a grid) said stable; the
        // report's check (with the analysis grid) says not. Both are the
        // core's, so they disagree only where f64 cannot evaluate the
        // loop reliably (coefficients near 1e300): a property of the
        // plant's scaling, refused as such rather than as a failure.
        return Err(Error::precondition(
            ws.problem.plant_field(plant),
            format!(
                "the designed loop's closed-loop stability is not decided consistently in f64 \
                 (the step checks say stable, the final analysis says unstable{}); rescale the model",
                analysis
                    .warnings
                    .first()
                    .map(|w| format!(": {w}"))
                    .unwrap_or_default()
            ),
        ));
    }
    Ok(analysis)
}

/// One verification round's comparison of the continuous maxima with the
/// grid's.
struct RoundCheck {
    refined: Refined,
    /// Grid M_s bound.
    j_grid: f64,
    /// Continuous max |S|·c.
    j_true: f64,
    /// Continuous cap excess max |L|/bound − 1.
    cap_excess: f64,
    /// M_s (or, for max_ki, ms_max) holds continuously within VERIFY_TOL.
    ok_s: bool,
    /// The cap holds within VERIFY_TOL.
    ok_c: bool,
    /// mt_max (if any) holds within VERIFY_TOL.
    ok_t: bool,
}

impl RoundCheck {
    /// The checks of gains `x` against their analysis, the M_s bound held
    /// at `ms_limit` (max_ki, smoothing) or else at its grid value; gains
    /// outside the bounds are an error (every step stays within them:
    /// linear rows, projected solutions, convex backtracking, a start
    /// inside them).
    fn new(
        ws: &mut Workspace,
        x: &[f64],
        ms_limit: Option<f64>,
        analyses: &[AnalysisReport],
    ) -> Result<Self> {
        let refined = ws.refine(x);
        let (s_ref, c_ref) = (refined.s.0, refined.cap.0);
        let ev = ws.eval(x);
        let ms = analyses.iter().fold(0.0, |m: f64, a| m.max(a.ms));
        let j_true = s_ref.max(ms).max(ev.j);
        let cap_excess = c_ref.max(ev.cap_excess);
        let ok_s = j_true <= ms_limit.unwrap_or(ev.j) * (1.0 + VERIFY_TOL);
        let ok_c = cap_excess <= VERIFY_TOL;
        let ok_t = ws
            .problem
            .spec
            .mt_max
            .is_none_or(|m| analyses.iter().all(|a| a.mt <= m * (1.0 + VERIFY_TOL)));
        if !ws.gains_within_bounds(x, 1e-12) {
            return Err(Error::numerical(
                "design verification",
                format!(
                    "the designed gains {x:?} leave design.controller.gain_bounds ({})",
                    ws.problem.spec.gain_bounds.describe()
                ),
            ));
        }
        Ok(RoundCheck {
            refined,
            j_grid: ev.j,
            j_true,
            cap_excess,
            ok_s,
            ok_c,
            ok_t,
        })
    }

    /// The frequencies (rad/s) to add to the grid for the next round: the
    /// refined maxima and the worst point of each failed check, each with a
    /// small cluster around it that keeps it on the grid while the next
    /// solve moves it slightly.
    fn worst_frequencies(&self, analyses: &[AnalysisReport]) -> Vec<(usize, f64)> {
        let (s_w, s_plant) = (self.refined.s.1, self.refined.s.2);
        let (c_w, c_plant) = (self.refined.cap.1, self.refined.cap.2);
        let mut add: Vec<(usize, f64)> = self.refined.add.clone();
        let each = |f: fn(&AnalysisReport) -> Option<f64>| {
            analyses
                .iter()
                .enumerate()
                .filter_map(move |(i, a)| f(a).map(|w| (i, w)))
        };
        if !self.ok_s {
            add.extend(each(|a| a.ms_freq));
            if s_w.is_finite() {
                add.push((s_plant, s_w));
            }
        }
        if !self.ok_c && c_w.is_finite() {
            add.push((c_plant, c_w));
        }
        if !self.ok_t {
            add.extend(each(|a| a.mt_freq));
        }
        add.iter()
            .flat_map(|&(plant, f)| {
                [1.0, 1e-4, -1e-4, 4e-4, -4e-4, 1.5e-3, -1.5e-3, 6e-3, -6e-3].map(|d| {
                    if d == 1.0 {
                        (plant, f)
                    } else {
                        (plant, f * (1.0 + d))
                    }
                })
            })
            .collect()
    }
}

/// The added cap point may be violated by the current `x`: pulls the gains
/// back onto the cap (a scaling keeps the signs; stability is re-checked by
/// the next CCP's steps only, so it is checked here).
fn pull_onto_cap(ws: &mut Workspace, x: &mut Vec<f64>) {
    let e = ws.eval(x);
    if e.cap_excess > 0.0 {
        let scaled: Vec<f64> = x.iter().map(|v| v / (1.0 + e.cap_excess)).collect();
        if ws.gains_within_bounds(&scaled, 0.0) && ws.is_stable(&scaled) {
            *x = scaled;
        }
    }
}

/// The max_ki gains the verification rounds did not confirm: the point of
/// the segment from `x` toward verified gains that still passes every
/// continuous check (M_s ≤ ms_max, the cap, M_t), found by bisection with
/// the full checks, with its analysis. The verified end is the anchor when
/// it passes, else the min-M_s design from `x` (M_s below ms_max with room
/// to spare), else the min-M_s design from a fresh stable start; `None`
/// when none passes.
fn feasible_toward(
    ws: &mut Workspace,
    x: &[f64],
    anchor: &[f64],
    signs: &[f64],
    tol: f64,
    max_iter: usize,
) -> Result<Option<(Vec<f64>, Passed)>> {
    let ms_max = ws.problem.spec.ms_max.unwrap_or(f64::INFINITY);
    let passes = |ws: &mut Workspace, g: &[f64]| passes_checks(ws, g, ms_max);
    let mut end = anchor.to_vec();
    let mut best = passes(ws, &end)?;
    if best.is_none() {
        end = run_ccp(ws, x, signs, Objective::MinMs, tol, max_iter)?.x;
        best = passes(ws, &end)?;
    }
    if best.is_none() {
        // x may sit where the min-M_s CCP finds no step: start afresh.
        if let Ok(start) = super::start::find_start(ws) {
            end = run_ccp(ws, &start.x, &start.signs, Objective::MinMs, tol, max_iter)?.x;
            best = passes(ws, &end)?;
        }
    }
    let Some(best) = best else {
        return Ok(None);
    };
    let (g, passed) = bisect_toward(x, &end, best, |g| passes(ws, g))?;
    Ok(Some((g, passed)))
}

/// Gains that pass every continuous check: each plant's analysis and the
/// round's comparison.
type Passed = (Vec<AnalysisReport>, RoundCheck);

/// Whether gains `g` are within their bounds, stable with every plant and
/// meet M_s ≤ `ms_limit`, the cap and M_t continuously (what they passed).
fn passes_checks(ws: &mut Workspace, g: &[f64], ms_limit: f64) -> Result<Option<Passed>> {
    if !ws.gains_within_bounds(g, 0.0) || !ws.is_stable(g) {
        return Ok(None);
    }
    let mut analyses = Vec::with_capacity(ws.problem.plant_count());
    for plant in 0..ws.problem.plant_count() {
        let analysis = analyze(&ws.open_loop_of(plant, g)?, &AnalysisOptions::default())?;
        if !analysis.closed_loop_stable {
            return Ok(None);
        }
        analyses.push(analysis);
    }
    let check = RoundCheck::new(ws, g, Some(ms_limit), &analyses)?;
    Ok((check.ok_s && check.ok_c && check.ok_t).then_some((analyses, check)))
}

/// The smoothest gains near a verified design `v` (a schedule's table):
/// the CCP minimising ‖D z‖₂ (`rows`) with the grid M_s bound held at
/// `ms_cap` (≥ v's continuous bound), from v's gains with v's `signs`,
/// verified continuously as [`verify`] does (frequencies added and the
/// run repeated, at most its rounds). When no round passes, the gains
/// nearest the smoothest on the segment back to v that pass (bisection);
/// `None` when v's own gains are the answer.
pub(crate) fn smooth_verified(
    ws: &mut Workspace,
    v: &Verified,
    signs: &[f64],
    (rows, ms_cap): (&[Vec<f64>], f64),
    tol: f64,
    max_iter: usize,
) -> Result<Option<Verified>> {
    let mut run = CcpRun::new(ws, signs, Objective::MaxKi, tol);
    run.ms_max = ms_cap;
    run.smooth = Some(rows);
    let mut x = v.x.clone();
    let mut steps = Vec::new();
    let mut last = v.x.clone();
    for round in 1..=MAX_VERIFY_ROUNDS {
        run.exact_steps = false;
        let mut out = ccp_steps(ws, &run, &x, max_iter)?;
        if out.x != x && !ws.is_stable(&out.x) {
            run.exact_steps = true;
            out = ccp_steps(ws, &run, &x, max_iter)?;
        }
        steps.extend(out.steps.iter().copied());
        last.clone_from(&out.x);
        if let Some((analyses, check)) = passes_checks(ws, &out.x, ms_cap)? {
            let reason = format!("{}; smoothed: {}", v.ccp_reason, out.reason);
            let rounds = v.rounds + round;
            return Ok(Some(Verified::checked(
                out.x,
                (analyses, &check),
                true,
                rounds,
                steps,
                reason,
            )));
        }
        let analyses = analyze_designed(ws, &out.x);
        match analyses {
            Ok(a) => {
                let check = RoundCheck::new(ws, &out.x, Some(ms_cap), &a)?;
                ws.insert_per_plant(&check.worst_frequencies(&a));
            }
            Err(_) => break,
        }
        // v meets ms_cap continuously, so on every grid: the next round
        // starts from it.
        x.clone_from(&v.x);
    }
    smoothed_toward(ws, v, &last, ms_cap, steps)
}

/// The gains nearest `last` on the segment back to `v` that pass every
/// continuous check at `ms_cap` (bisection), `None` when only v's do.
fn smoothed_toward(
    ws: &mut Workspace,
    v: &Verified,
    last: &[f64],
    ms_cap: f64,
    steps: Vec<InnerStep>,
) -> Result<Option<Verified>> {
    let Some(at_v) = passes_checks(ws, &v.x, ms_cap)? else {
        return Ok(None);
    };
    let (g, (analyses, check)) = bisect_toward(last, &v.x, at_v, |g| passes_checks(ws, g, ms_cap))?;
    if g == v.x {
        return Ok(None);
    }
    let reason = format!(
        "{}; smoothed to the last gains that pass on the segment back to the design",
        v.ccp_reason
    );
    let rounds = v.rounds + MAX_VERIFY_ROUNDS;
    Ok(Some(Verified::checked(
        g,
        (analyses, &check),
        true,
        rounds,
        steps,
        reason,
    )))
}

/// The point of the segment from `x` (t = 0, taken to fail) to `end`
/// (t = 1, passing with `at_end`) nearest `x` at which `passes` holds, to
/// t = 2⁻³⁰ by bisection, with what `passes` returned there.
fn bisect_toward<T>(
    x: &[f64],
    end: &[f64],
    at_end: T,
    mut passes: impl FnMut(&[f64]) -> Result<Option<T>>,
) -> Result<(Vec<f64>, T)> {
    let point = |t: f64| -> Vec<f64> { x.iter().zip(end).map(|(a, b)| a + t * (b - a)).collect() };
    let (mut lo, mut hi, mut best) = (0.0, 1.0, at_end);
    for _ in 0..RESTORE_BISECTIONS {
        let mid = 0.5 * (lo + hi);
        match passes(&point(mid))? {
            Some(found) => {
                hi = mid;
                best = found;
            }
            None => lo = mid,
        }
    }
    Ok((point(hi), best))
}

/// Bisection steps of [`bisect_toward`]: t to 2⁻³⁰.
const RESTORE_BISECTIONS: usize = 30;

/// The max_ki CCP starts from gains that meet ms_max on the grid; after
/// frequencies are added, `x` may not. Moves `x` the least distance toward
/// `anchor` (gains that met ms_max continuously, or the start) that meets
/// ms_max and the cap on the enlarged grid and is stable; when the anchor
/// does not either, lowers the grid M_s by the min-M_s CCP from `x`, as the
/// outer search does for a start above ms_max.
fn restore_ms_bound(
    ws: &mut Workspace,
    x: &mut Vec<f64>,
    anchor: &[f64],
    signs: &[f64],
    tol: f64,
    max_iter: usize,
) -> Result<()> {
    let ms_max = ws.problem.spec.ms_max.unwrap_or(f64::INFINITY);
    let meets = |ws: &Workspace, g: &[f64]| {
        let e = ws.eval(g);
        e.j <= ms_max && e.cap_excess <= 1e-9 && ws.gains_within_bounds(g, 0.0)
    };
    if meets(ws, x) {
        return Ok(());
    }
    if meets(ws, anchor) {
        let (nearest, ()) = bisect_toward(x, anchor, (), |g| Ok(meets(ws, g).then_some(())))?;
        for g in [nearest, anchor.to_vec()] {
            if ws.is_stable(&g) {
                *x = g;
                return Ok(());
            }
        }
    }
    let out = run_ccp(ws, x, signs, Objective::MinMs, tol, max_iter)?;
    *x = out.x;
    Ok(())
}

/// |L|² at `idx[i]` and at its neighbours in the index list `idx` (−∞ past
/// either end): the local-maximum test of the cap rows.
fn with_neighbours(ls: &[Complex64], idx: &[usize], i: usize) -> (f64, f64, f64) {
    let at = |j: usize| ls[idx[j]].norm_sqr();
    let left = if i > 0 { at(i - 1) } else { f64::NEG_INFINITY };
    let right = if i + 1 < idx.len() {
        at(i + 1)
    } else {
        f64::NEG_INFINITY
    };
    (at(i), left, right)
}

/// L = Σ bᵢ·xᵢ for `N` variables, summed as [`Workspace::l`] sums it (so
/// to the same bits), with the loop unrolled.
#[inline(always)]
fn loop_of<const N: usize>(b: &[Complex64], x: &[f64; N]) -> Complex64 {
    let mut v = Complex64::new(0.0, 0.0);
    for i in 0..N {
        v += b[i] * x[i];
    }
    v
}

/// Im L = Σ Im(bᵢ)·xᵢ, to the bits of [`loop_of`]'s imaginary part.
#[inline(always)]
fn im_loop_of<const N: usize>(b: &[Complex64], x: &[f64; N]) -> f64 {
    let mut v = 0.0;
    for i in 0..N {
        v += b[i].im * x[i];
    }
    v
}

/// [`phase_change_of`] over grid rows of `N` basis values each, with the
/// gains `x`.
fn phase_change_of_rows<const N: usize>(rows: &[Complex64], x: &[f64; N]) -> f64 {
    finite_phase_change_of_rows(rows, x)
        .unwrap_or_else(|| phase_change_of(rows.chunks_exact(N).map(|b| loop_of(b, x))))
}

/// [`phase_change_of_rows`] when the samples it reads are finite (`None`
/// otherwise): a crossing of the negative real axis needs Im L to change
/// sign, so Re L is formed only there and at the ends. The same tests on
/// the same bits: a sample with a non-finite real part between two of one
/// sign changes no crossing, as when [`phase_change_of`] skips it.
fn finite_phase_change_of_rows<const N: usize>(rows: &[Complex64], x: &[f64; N]) -> Option<f64> {
    let mut samples = rows.chunks_exact(N);
    let first_row = samples.next()?;
    let finite = |v: Complex64| (v.re.is_finite() && v.im.is_finite()).then_some(v);
    let first = finite(loop_of(first_row, x) + 1.0)?;
    let (mut prev_row, mut prev_im) = (first_row, first.im);
    let mut crossings = 0i64;
    for b in samples {
        let im = im_loop_of(b, x);
        if !im.is_finite() {
            return None;
        }
        let (up_p, up_v) = (prev_im >= 0.0, im >= 0.0);
        if up_p != up_v {
            let p = finite(loop_of(prev_row, x) + 1.0)?;
            let v = finite(loop_of(b, x) + 1.0)?;
            let cross = p.re * v.im - v.re * p.im;
            if cross / (v.im - p.im) < 0.0 {
                crossings += if up_p { 1 } else { -1 };
            }
        }
        (prev_row, prev_im) = (b, im);
    }
    let last = finite(loop_of(prev_row, x) + 1.0)?;
    Some(last.arg() - first.arg() + std::f64::consts::TAU * crossings as f64)
}

/// The phase change of 1 + L along the samples `l` of L (steps below π):
/// arg at the last point minus arg at the first, plus 2π per signed
/// crossing of the negative real axis by the segments between points;
/// non-finite samples are skipped.
fn phase_change_of(l: impl Iterator<Item = Complex64>) -> f64 {
    let mut crossings = 0i64;
    let mut first: Option<Complex64> = None;
    let mut prev: Option<Complex64> = None;
    for l in l {
        let v = l + 1.0;
        if !(v.re.is_finite() && v.im.is_finite()) {
            continue;
        }
        if let Some(p) = prev {
            let (up_p, up_v) = (p.im >= 0.0, v.im >= 0.0);
            // The segment meets the real axis at re = cross/(v.im − p.im).
            let cross = p.re * v.im - v.re * p.im;
            if up_p != up_v && cross / (v.im - p.im) < 0.0 {
                crossings += if up_p { 1 } else { -1 };
            }
        } else {
            first = Some(v);
        }
        prev = Some(v);
    }
    match (first, prev) {
        (Some(a), Some(b)) => b.arg() - a.arg() + std::f64::consts::TAU * crossings as f64,
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_xoshiro::rand_core::{RngCore, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn unit(rng: &mut Xoshiro256PlusPlus) -> f64 {
        (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    /// The count that forms Re L only where Im L changes sign gives the
    /// general count's bits on random loops circling −1, and defers to it
    /// when a sample is not finite.
    #[test]
    fn sign_change_count_equals_the_general_count() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        for case in 0..400 {
            let n = 2 + case % 300;
            let mut rows: Vec<Complex64> = (0..3 * n)
                .map(|_| Complex64::new(3.0 * unit(&mut rng), 3.0 * unit(&mut rng)))
                .collect();
            if case % 5 == 0 {
                let k = (rng.next_u64() as usize) % rows.len();
                rows[k] = if case % 10 == 0 {
                    Complex64::new(f64::INFINITY, 0.5)
                } else {
                    Complex64::new(0.5, f64::NAN)
                };
            }
            let x = [unit(&mut rng), unit(&mut rng), unit(&mut rng)];
            let general = phase_change_of(rows.chunks_exact(3).map(|b| loop_of(b, &x)));
            let fast = phase_change_of_rows(&rows, &x);
            assert_eq!(fast.to_bits(), general.to_bits(), "case {case}");
            if case % 5 != 0 {
                assert!(
                    finite_phase_change_of_rows(&rows, &x).is_some(),
                    "case {case}"
                );
            }
        }
    }
}

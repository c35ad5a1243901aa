//! Prototype fits of a sensitivity magnitude (Grauer §III.E): estimate the
//! performance and available bandwidths of a finished loop by least squares
//! on its Bode magnitude.
//!
//! - Ideal prototype, Eq. 11: |Ŝ| = M_s ω/Ω₁ (ω ≤ Ω₁), M_s (Ω₁ < ω ≤ Ω_a),
//!   1 (ω > Ω_a), with its peak fixed to the loop's M_s as in the paper;
//!   fits (Ω₁, Ω_a).
//! - Realizable prototype, Eq. 16, magnitude only: the all-pass factor
//!   (s − p_u)/(s + p_u) has |·| = 1 on the axis and is dropped, leaving
//!   |Ŝ(jω)|² = ω²/(ω² + Ω₁²) · (Ω_a⁴ + ω⁴)/(Ω₂⁴ + ω⁴)
//!   (|(jω)² + √2 Ω jω + Ω²|² = Ω⁴ + ω⁴); fits (Ω₁, Ω₂, Ω_a).
//!
//! Cost (Eqs. 14–15): J = ½ Σ_k (20 log₁₀|S(jω_k)| − 20 log₁₀|Ŝ(jω_k)|)², in
//! dB², on N log-spaced frequencies (default 1000 on [0.1, 100] rad/s, the
//! paper's choice). Minimised by argmin's Nelder–Mead simplex, as in the
//! paper, over log-parameters so every bandwidth stays positive.
//!
//! Identifiability. J is continuous in Ω₁ but piecewise constant in the
//! ideal prototype's Ω_a: moving the step between two samples changes
//! nothing. A simplex can therefore stall on a wrong step, so after each
//! Nelder–Mead run the Ω_a step is placed exactly (an O(N) scan over all
//! sample intervals, using prefix sums) and the simplex restarted if that
//! helped. The reported Ω_a is the geometric centre of the interval of
//! equal cost, which is returned too: Ω_a is only known to within one
//! sample spacing (0.7 % on the default grid). Nelder–Mead being local,
//! both fits also start from a coarse global scan (48 values of Ω₁ for the
//! ideal fit; a 12³ grid on ~100 samples for the realizable one, whose
//! valley Ω₂ ≈ Ω_a traps a simplex) and keep the best. The paper's experience is
//! reproduced in the warnings: Ω₁ > Ω₂ (its X-59 realizable fit), Ω₁ ≥ Ω_a,
//! estimates outside the sampled band, and iteration limits.

use argmin::core::CostFunction;

use crate::numerics::nelder_mead as simplex;
use serde::{Deserialize, Serialize};

use super::checks::{ms_above_one, positive};
use crate::analysis::{peak_sensitivity, GridResponse};
use crate::error::{Error, Result};
use crate::lti::{FrequencyGrid, OpenLoop, MAX_GRID_POINTS};
use crate::numerics::brent_maximize;

/// Lower end of the paper's fit band, rad/s (1000 points on [0.1, 100] rad/s).
pub const DEFAULT_FIT_W_MIN: f64 = 0.1;
/// Upper end of the paper's fit band, rad/s.
pub const DEFAULT_FIT_W_MAX: f64 = 100.0;
/// Number of log-spaced samples of the paper's fit band.
pub const DEFAULT_FIT_POINTS: usize = 1000;
/// Iteration cap of one Nelder–Mead run.
pub const DEFAULT_MAX_ITERS: u64 = 2000;
/// Fewest samples accepted (more than the three realizable parameters).
pub const MIN_SAMPLES: usize = 4;

/// dB per neper: 20 log₁₀ x = DB · ln x.
const DB: f64 = 20.0 / std::f64::consts::LN_10;
/// Cost returned outside the parameter box (10³ beyond the sampled band),
/// so the simplex never wanders to overflowing bandwidths.
const PENALTY: f64 = 1e300;
/// Simplex restarts after the first run (the realizable fit) or Ω_a-scan
/// rounds (the ideal fit).
const MAX_ROUNDS: usize = 8;

/// Frequencies and solver limits of a fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitOptions {
    /// Lowest frequency, rad/s.
    pub w_min: f64,
    /// Highest frequency, rad/s.
    pub w_max: f64,
    /// Number of log-spaced frequencies.
    pub points: usize,
    /// Iteration cap of each Nelder–Mead run.
    pub max_iters: u64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            w_min: DEFAULT_FIT_W_MIN,
            w_max: DEFAULT_FIT_W_MAX,
            points: DEFAULT_FIT_POINTS,
            max_iters: DEFAULT_MAX_ITERS,
        }
    }
}

impl FitOptions {
    /// The validated log-spaced frequencies (errors name `frequencies.*`).
    pub fn frequencies(&self) -> Result<Vec<f64>> {
        positive("frequencies.w_min", self.w_min, "the lowest frequency")?;
        if !(self.w_max.is_finite() && self.w_max > self.w_min) {
            return Err(Error::invalid(
                "frequencies.w_max",
                format!(
                    "is {}; must be finite and above w_min = {}",
                    self.w_max, self.w_min
                ),
            ));
        }
        if !(MIN_SAMPLES..=MAX_GRID_POINTS).contains(&self.points) {
            return Err(Error::invalid(
                "frequencies.points",
                format!(
                    "is {}; must be between {MIN_SAMPLES} and {MAX_GRID_POINTS}",
                    self.points
                ),
            ));
        }
        let g = FrequencyGrid::log(self.w_min, self.w_max, self.points)
            .map_err(|e| e.within("frequencies"))?;
        Ok(g.as_slice().to_vec())
    }

    fn check_iters(&self) -> Result<()> {
        if self.max_iters == 0 {
            return Err(Error::invalid("max_iters", "is 0; must be at least 1"));
        }
        Ok(())
    }
}

/// Sensitivity magnitudes on strictly increasing positive frequencies, kept
/// in dB (computed once; every cost evaluation reuses them).
#[derive(Debug, Clone, PartialEq)]
pub struct SensitivitySamples {
    w: Vec<f64>,
    db: Vec<f64>,
}

impl SensitivitySamples {
    /// From (ω rad/s, |S|) pairs; errors name `samples[i].w` / `samples[i].mag`.
    pub fn from_pairs(pairs: &[(f64, f64)]) -> Result<Self> {
        if pairs.len() < MIN_SAMPLES || pairs.len() > MAX_GRID_POINTS {
            return Err(Error::invalid(
                "samples",
                format!(
                    "has {} points; a fit needs between {MIN_SAMPLES} and {MAX_GRID_POINTS}",
                    pairs.len()
                ),
            ));
        }
        let mut w = Vec::with_capacity(pairs.len());
        let mut db = Vec::with_capacity(pairs.len());
        for (i, &(wi, mi)) in pairs.iter().enumerate() {
            positive(&format!("samples[{i}].w"), wi, "a frequency")?;
            if i > 0 && wi <= pairs[i - 1].0 {
                return Err(Error::invalid(
                    format!("samples[{i}].w"),
                    "frequencies must be strictly increasing",
                ));
            }
            positive(&format!("samples[{i}].mag"), mi, "|S| (absolute, not dB)")?;
            w.push(wi);
            db.push(DB * mi.ln());
        }
        Ok(SensitivitySamples { w, db })
    }

    /// |S| from a function of ω (rad/s) sampled on the options' grid.
    pub fn from_fn<F: FnMut(f64) -> f64>(mut mag: F, opts: &FitOptions) -> Result<Self> {
        let pairs: Vec<(f64, f64)> = opts
            .frequencies()?
            .into_iter()
            .map(|w| (w, mag(w)))
            .collect();
        Self::from_pairs(&pairs)
    }

    /// |S(jω)| = 1/|1 + L(jω)|, exact (delays included), on the options' grid.
    pub fn from_loop(l: &OpenLoop, opts: &FitOptions) -> Result<Self> {
        l.require_proper("loop")?;
        let w = opts.frequencies()?;
        let response = l.response_on(&w);
        let mut pairs = Vec::with_capacity(w.len());
        for (&wk, lk) in w.iter().zip(response) {
            let mag = 1.0 / (1.0 + lk).norm();
            if !mag.is_finite() {
                return Err(Error::precondition(
                    "loop",
                    format!(
                        "|S(jω)| is infinite at ω = {wk} rad/s: a closed-loop pole on the axis"
                    ),
                ));
            }
            pairs.push((wk, mag));
        }
        Self::from_pairs(&pairs)
    }

    /// Frequencies, rad/s.
    pub fn frequencies(&self) -> &[f64] {
        &self.w
    }
    /// 20 log₁₀|S|, dB.
    pub fn magnitudes_db(&self) -> &[f64] {
        &self.db
    }
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.w.len()
    }
    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.w.is_empty()
    }
    /// (ω, |S|) of the largest sample.
    pub fn peak(&self) -> (f64, f64) {
        let k = (0..self.db.len())
            .max_by(|&a, &b| self.db[a].total_cmp(&self.db[b]))
            .unwrap_or(0);
        (self.w[k], (self.db[k] / DB).exp())
    }
}

/// Eq. 11: Stein's ideal |Ŝ(jω)|, rad/s in, absolute magnitude out.
pub fn ideal_prototype(w: f64, omega_1: f64, omega_a: f64, ms: f64) -> f64 {
    if w > omega_a {
        1.0
    } else if w <= omega_1 {
        ms * w / omega_1
    } else {
        ms
    }
}

/// |Eq. 16| without its all-pass factor: the realizable |Ŝ(jω)|.
pub fn realizable_prototype(w: f64, omega_1: f64, omega_2: f64, omega_a: f64) -> f64 {
    let (w2, w4) = (w * w, w.powi(4));
    (w2 / (w2 + omega_1 * omega_1) * (omega_a.powi(4) + w4) / (omega_2.powi(4) + w4)).sqrt()
}

/// An Ω_a range of equal cost, rad/s; `high` is null when unbounded.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OmegaRange {
    /// Lowest Ω_a of the range, rad/s.
    pub low: f64,
    /// Highest Ω_a of the range, rad/s; `None` when unbounded.
    pub high: Option<f64>,
}

/// Result of the ideal-prototype fit (Eq. 11).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdealFit {
    /// Ω̂₁, rad/s.
    pub omega_1: f64,
    /// Ω̂_a, rad/s: centre of `omega_a_range`.
    pub omega_a: f64,
    /// All Ω_a giving the same J (the samples cannot tell them apart).
    pub omega_a_range: OmegaRange,
    /// The peak the prototype is held at.
    pub ms: f64,
    /// J of Eq. 14, dB².
    pub cost: f64,
    /// √(2J/N), dB.
    pub rms_db: f64,
    /// Nelder–Mead iterations, all runs.
    pub iterations: u64,
    /// False if a run stopped at its iteration cap.
    pub converged: bool,
    /// Ill-posed fits, estimates outside the sampled band, iteration caps.
    pub warnings: Vec<String>,
}

/// Result of the realizable-prototype fit (Eq. 16).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RealizableFit {
    /// Ω̂₁ of Eq. 16, rad/s.
    pub omega_1: f64,
    /// Ω̂₂ of Eq. 16 (the roll-off after the peak), rad/s.
    pub omega_2: f64,
    /// Ω̂_a of Eq. 16, rad/s.
    pub omega_a: f64,
    /// Peak of the fitted prototype (not constrained to the loop's M_s).
    pub peak: f64,
    /// Its frequency, rad/s.
    pub peak_freq: f64,
    /// J, dB².
    pub cost: f64,
    /// √(2J/N), dB.
    pub rms_db: f64,
    /// Nelder–Mead iterations, all runs.
    pub iterations: u64,
    /// False if a run stopped at its iteration cap.
    pub converged: bool,
    /// Ill-posed fits (Ω₁ > Ω₂, Ω₁ ≥ Ω_a), estimates outside the sampled band, iteration caps.
    pub warnings: Vec<String>,
}

// ---------------------------------------------------------------- ideal

/// Ideal-prototype cost with prefix sums, so J(Ω₁, Ω_a) costs two binary
/// searches: on the rising segment the residual is e_k − c with
/// e_k = d_k − 20 log₁₀ ω_k and c = 20 log₁₀(M_s/Ω₁); on the plateau d_k − M_s,dB;
/// beyond Ω_a it is d_k.
struct IdealCost {
    w: Vec<f64>,
    ms_db: f64,
    e1: Vec<f64>,
    e2: Vec<f64>,
    d1: Vec<f64>,
    d2: Vec<f64>,
    /// `plateau_best[i]`: the step position i2 ≥ i minimising J for any Ω₁
    /// with i samples on or below it (see [`IdealCost::best_step`]).
    plateau_best: Vec<usize>,
    ln_box: (f64, f64),
}

fn prefix(values: impl Iterator<Item = f64>, n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut s1 = Vec::with_capacity(n + 1);
    let mut s2 = Vec::with_capacity(n + 1);
    let (mut a, mut b) = (0.0, 0.0);
    s1.push(0.0);
    s2.push(0.0);
    for v in values {
        a += v;
        b += v * v;
        s1.push(a);
        s2.push(b);
    }
    (s1, s2)
}

/// Σ_{k∈[a,b)} (v_k − c)² from prefix sums of v and v².
fn segment(s1: &[f64], s2: &[f64], a: usize, b: usize, c: f64) -> f64 {
    if b <= a {
        return 0.0;
    }
    let v = (s2[b] - s2[a]) - 2.0 * c * (s1[b] - s1[a]) + c * c * (b - a) as f64;
    v.max(0.0)
}

/// For each i, the i2 ≥ i minimising the plateau-and-tail cost of a step
/// after i2 samples: with i1 ≤ i2 samples on the rising segment, J(i2) − J(i1)
/// = Σ_{k∈[i1,i2)} (M²_dB − 2 M_dB d_k) = G(i2) − G(i1), G(i) = i·M²_dB − 2 M_dB·D₁(i)
/// (D₁ the prefix sums of d), so the best i2 is the suffix minimum of G,
/// the first on ties.
fn plateau_best(d1: &[f64], ms_db: f64) -> Vec<usize> {
    let g = |i: usize| i as f64 * ms_db * ms_db - 2.0 * ms_db * d1[i];
    let mut best = vec![0; d1.len()];
    let mut arg = d1.len() - 1;
    for i in (0..d1.len()).rev() {
        if g(i) <= g(arg) {
            arg = i;
        }
        best[i] = arg;
    }
    best
}

fn param_box(w: &[f64]) -> (f64, f64) {
    (w[0].ln() - 1e3f64.ln(), w[w.len() - 1].ln() + 1e3f64.ln())
}

impl IdealCost {
    fn new(s: &SensitivitySamples, ms: f64) -> Self {
        let n = s.w.len();
        let (e1, e2) = prefix(s.w.iter().zip(&s.db).map(|(w, d)| d - DB * w.ln()), n);
        let (d1, d2) = prefix(s.db.iter().copied(), n);
        let ms_db = DB * ms.ln();
        let plateau_best = plateau_best(&d1, ms_db);
        IdealCost {
            w: s.w.clone(),
            ms_db,
            e1,
            e2,
            d1,
            d2,
            plateau_best,
            ln_box: param_box(&s.w),
        }
    }

    /// Number of samples with ω_k ≤ x.
    fn count_le(&self, x: f64) -> usize {
        self.w.partition_point(|&w| w <= x)
    }

    /// J with i1 samples on or below Ω₁ and i2 on or below Ω_a.
    fn j_counts(&self, omega_1: f64, i1: usize, i2: usize) -> f64 {
        let n = self.w.len();
        let c = self.ms_db - DB * omega_1.ln();
        let low = segment(&self.e1, &self.e2, 0, i1.min(i2), c);
        let mid = segment(&self.d1, &self.d2, i1, i2, self.ms_db);
        let high = (self.d2[n] - self.d2[i2]).max(0.0);
        0.5 * (low + mid + high)
    }

    fn j(&self, omega_1: f64, omega_a: f64) -> f64 {
        self.j_counts(omega_1, self.count_le(omega_1), self.count_le(omega_a))
    }

    /// The best step position for a given Ω₁: (samples ≤ Ω_a, J), the first
    /// on ties. A step at or past Ω₁ (i2 ≥ i1) changes J only through the
    /// plateau term, whose best position is tabulated. A step before Ω₁
    /// costs at least its tail ½Σ_{k≥i2} d_k², which grows as i2 falls, so
    /// those are scanned downwards until the tail alone exceeds the best.
    fn best_step(&self, omega_1: f64) -> (usize, f64) {
        let n = self.w.len();
        let i1 = self.count_le(omega_1);
        let past = self.plateau_best[i1];
        let mut best = (past, self.j_counts(omega_1, i1, past));
        for i2 in (0..i1).rev() {
            if 0.5 * (self.d2[n] - self.d2[i2]).max(0.0) > best.1 {
                break;
            }
            let j = self.j_counts(omega_1, i1, i2);
            if j <= best.1 {
                best = (i2, j);
            }
        }
        best
    }

    /// Ω_a range for a step after `i2` samples, and its geometric centre
    /// (half a log-step outside the data at either end).
    fn step_range(&self, i2: usize) -> (OmegaRange, f64) {
        let n = self.w.len();
        let w = &self.w;
        if i2 == 0 {
            let centre = w[0] * (w[0] / w[1]).sqrt();
            (
                OmegaRange {
                    low: 0.0,
                    high: Some(w[0]),
                },
                centre,
            )
        } else if i2 == n {
            let centre = w[n - 1] * (w[n - 1] / w[n - 2]).sqrt();
            (
                OmegaRange {
                    low: w[n - 1],
                    high: None,
                },
                centre,
            )
        } else {
            (
                OmegaRange {
                    low: w[i2 - 1],
                    high: Some(w[i2]),
                },
                (w[i2 - 1] * w[i2]).sqrt(),
            )
        }
    }
}

/// Lets argmin borrow a cost (its executor takes the problem by value).
struct Borrowed<'a, C>(&'a C);

impl CostFunction for Borrowed<'_, IdealCost> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> std::result::Result<f64, argmin::core::Error> {
        let c = self.0;
        if p.iter().any(|x| !(c.ln_box.0..=c.ln_box.1).contains(x)) {
            return Ok(PENALTY);
        }
        Ok(c.j(p[0].exp(), p[1].exp()))
    }
}

impl CostFunction for Borrowed<'_, RealizableCost> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> std::result::Result<f64, argmin::core::Error> {
        let c = self.0;
        if p.iter().any(|x| !(c.ln_box.0..=c.ln_box.1).contains(x)) {
            return Ok(PENALTY);
        }
        Ok(c.j(p[0].exp(), p[1].exp(), p[2].exp()))
    }
}

struct NmOutcome {
    x: Vec<f64>,
    cost: f64,
    iterations: u64,
    hit_limit: bool,
}

/// One Nelder–Mead run from `x0` with an axis-aligned simplex of `step`
/// (in ln of the bandwidths, so 0.2 ≈ ±22 %).
fn nelder_mead<C>(cost: C, x0: &[f64], step: f64, max_iters: u64, sd_tol: f64) -> Result<NmOutcome>
where
    C: CostFunction<Param = Vec<f64>, Output = f64>,
{
    let run = simplex::nelder_mead(
        cost,
        simplex::axis_simplex(x0, step),
        sd_tol,
        max_iters,
        simplex::Unobserved,
    )?;
    Ok(NmOutcome {
        x: run.x,
        cost: run.cost,
        iterations: run.iterations,
        hit_limit: run.stop == simplex::Stop::IterationLimit,
    })
}

/// Simplex convergence threshold (spread of vertex costs, dB²): relative to
/// the cost of the flat prototype |Ŝ| = 1, well above prefix-sum rounding.
fn sd_tolerance(s: &SensitivitySamples) -> f64 {
    let flat: f64 = 0.5 * s.db.iter().map(|d| d * d).sum::<f64>();
    1e-12 * flat.max(1.0)
}

/// Ω₁ from the rising part of the data: the least-squares level of the
/// Eq. 11 line M_s ω/Ω₁ through the samples below the peak with |S| < M_s/2.
fn initial_omega_1(s: &SensitivitySamples, ms: f64, w_peak: f64) -> f64 {
    let ms_db = DB * ms.ln();
    let logs: Vec<f64> =
        s.w.iter()
            .zip(&s.db)
            .filter(|(w, d)| **w < w_peak && **d < ms_db - DB * 2f64.ln())
            .map(|(w, d)| w.ln() + (ms_db - d) / DB)
            .collect();
    if logs.is_empty() {
        return 0.5 * w_peak;
    }
    (logs.iter().sum::<f64>() / logs.len() as f64).exp()
}

/// Ω_a from the falling part: the first frequency above the peak where the
/// dB magnitude has dropped to half the peak's (for Eq. 11 data: the step).
fn initial_omega_a(s: &SensitivitySamples, w_peak: f64) -> f64 {
    let peak_db = s.db.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    s.w.iter()
        .zip(&s.db)
        .find(|(w, d)| **w > w_peak && **d <= 0.5 * peak_db)
        .map(|(w, _)| *w)
        .unwrap_or(s.w[s.w.len() - 1])
}

fn exact_cost(s: &SensitivitySamples, model_db: impl Fn(f64) -> f64) -> f64 {
    0.5 * s
        .w
        .iter()
        .zip(&s.db)
        .map(|(&w, &d)| (d - model_db(w)).powi(2))
        .sum::<f64>()
}

fn band_warnings(s: &SensitivitySamples, name: &str, value: f64, warnings: &mut Vec<String>) {
    let (lo, hi) = (s.w[0], s.w[s.w.len() - 1]);
    if value < lo || value > hi {
        warnings.push(format!(
            "{name} = {value:.4} rad/s lies outside the sampled band [{lo}, {hi}] rad/s: \
             the data barely constrain it"
        ));
    }
}

/// Fits Eq. 11 with its peak fixed to `ms` (> 1), estimating (Ω₁, Ω_a).
pub fn fit_ideal(samples: &SensitivitySamples, ms: f64, opts: &FitOptions) -> Result<IdealFit> {
    ms_above_one("ms", ms)?;
    opts.check_iters()?;
    let cost = IdealCost::new(samples, ms);
    let (omega_1, omega_a, runs) = refine_ideal(samples, &cost, ms, opts)?;
    let i2 = cost.count_le(omega_a);
    let (range, omega_a) = cost.step_range(i2);

    let j = exact_cost(samples, |w| {
        DB * ideal_prototype(w, omega_1, omega_a, ms).ln()
    });
    let warnings = ideal_warnings(samples, ms, omega_1, omega_a, runs.hit_limit, opts);
    Ok(IdealFit {
        omega_1,
        omega_a,
        omega_a_range: range,
        ms,
        cost: j,
        rms_db: (2.0 * j / samples.len() as f64).sqrt(),
        iterations: runs.iterations,
        converged: !runs.hit_limit,
        warnings,
    })
}

/// What a fit's Nelder–Mead runs did: the iterations, and whether any run
/// stopped at its iteration cap.
#[derive(Default)]
struct Runs {
    iterations: u64,
    hit_limit: bool,
}

impl Runs {
    /// Counts one run.
    fn add(&mut self, run: &NmOutcome) {
        self.iterations += run.iterations;
        self.hit_limit |= run.hit_limit;
    }
}

/// (Ω₁, Ω_a) in rad/s minimising Eq. 11's cost, and the runs that found
/// them: Nelder–Mead rounds from [`ideal_start`], each followed by the exact
/// best step for its Ω₁, until a round no longer improves.
fn refine_ideal(
    samples: &SensitivitySamples,
    cost: &IdealCost,
    ms: f64,
    opts: &FitOptions,
) -> Result<(f64, f64, Runs)> {
    let sd_tol = sd_tolerance(samples);
    let (mut omega_1, mut omega_a, mut best) = ideal_start(samples, cost, ms);
    let mut runs = Runs::default();
    for _ in 0..MAX_ROUNDS {
        let run = nelder_mead(
            Borrowed(cost),
            &[omega_1.ln(), omega_a.ln()],
            0.2,
            opts.max_iters,
            sd_tol,
        )?;
        runs.add(&run);
        let o1 = run.x[0].exp();
        // Place the step exactly for this Ω₁ (never worse than the simplex's).
        let (i2, j) = cost.best_step(o1);
        let improved = j < best - sd_tol;
        if j <= best {
            omega_1 = o1;
            omega_a = cost.step_range(i2).1;
            best = j;
        }
        if !improved {
            break;
        }
    }
    Ok((omega_1, omega_a, runs))
}

/// The start (Ω₁, Ω_a) in rad/s of the ideal fit, and its cost: the better
/// of Ω₁ from the rising data and a coarse scan of Ω₁ over the band
/// (Nelder–Mead is local), each with its exact best step (which supersedes
/// "where |S| returns to 1" as the Ω_a start).
fn ideal_start(samples: &SensitivitySamples, cost: &IdealCost, ms: f64) -> (f64, f64, f64) {
    let (w_peak, _) = samples.peak();
    let data_start = initial_omega_1(samples, ms, w_peak);
    let (lo, hi) = (samples.w[0].ln(), samples.w[samples.len() - 1].ln());
    let (omega_1, (i2, best)) = (0..48)
        .map(|k| (lo + (hi - lo) * k as f64 / 47.0).exp())
        .chain(std::iter::once(data_start))
        .map(|o1| (o1, cost.best_step(o1)))
        .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1))
        .unwrap_or((data_start, cost.best_step(data_start)));
    (omega_1, cost.step_range(i2).1, best)
}

/// The warnings of an ideal fit (Ω₁, Ω_a in rad/s): a peak `ms` under the
/// data, an empty plateau, corners outside the band, an iteration cap hit.
fn ideal_warnings(
    samples: &SensitivitySamples,
    ms: f64,
    omega_1: f64,
    omega_a: f64,
    hit_limit: bool,
    opts: &FitOptions,
) -> Vec<String> {
    let mut warnings = Vec::new();
    let (_, data_peak) = samples.peak();
    if ms < data_peak * (1.0 - 1e-9) {
        warnings.push(format!(
            "M_s = {ms} is below the largest sampled |S| = {data_peak}: the prototype's peak \
             is held under the data"
        ));
    }
    if omega_1 >= omega_a {
        warnings.push(format!(
            "ill-posed fit: Ω₁ = {omega_1:.4} ≥ Ω_a = {omega_a:.4} rad/s, so the Eq. 11 \
             plateau is empty"
        ));
    }
    band_warnings(samples, "Ω₁", omega_1, &mut warnings);
    band_warnings(samples, "Ω_a", omega_a, &mut warnings);
    if hit_limit {
        warnings.push(cap_warning(opts));
    }
    warnings
}

/// The warning that Nelder–Mead stopped at `opts.max_iters`.
fn cap_warning(opts: &FitOptions) -> String {
    format!(
        "Nelder–Mead reached its iteration cap ({}) before converging",
        opts.max_iters
    )
}

/// Fits only Ω_a of Eq. 11, with Ω₁ (rad/s) and the peak `ms` held: an
/// exact scan over the step positions (no iterations needed).
pub fn fit_ideal_fixed_omega_1(
    samples: &SensitivitySamples,
    ms: f64,
    omega_1: f64,
) -> Result<IdealFit> {
    ms_above_one("ms", ms)?;
    positive("omega_1", omega_1, "the performance bandwidth Ω₁")?;
    let cost = IdealCost::new(samples, ms);
    let (i2, _) = cost.best_step(omega_1);
    let (range, omega_a) = cost.step_range(i2);
    let j = exact_cost(samples, |w| {
        DB * ideal_prototype(w, omega_1, omega_a, ms).ln()
    });
    let mut warnings = Vec::new();
    if omega_1 >= omega_a {
        warnings.push(format!(
            "ill-posed fit: the best Ω_a = {omega_a:.4} rad/s is not above the given Ω₁ = \
             {omega_1:.4} rad/s"
        ));
    }
    band_warnings(samples, "Ω_a", omega_a, &mut warnings);
    Ok(IdealFit {
        omega_1,
        omega_a,
        omega_a_range: range,
        ms,
        cost: j,
        rms_db: (2.0 * j / samples.len() as f64).sqrt(),
        iterations: 0,
        converged: true,
        warnings,
    })
}

// ----------------------------------------------------------- realizable

/// Realizable-prototype cost with ω² and ω⁴ precomputed: one logarithm per
/// sample and evaluation.
struct RealizableCost {
    w2: Vec<f64>,
    w4: Vec<f64>,
    db: Vec<f64>,
    ln_box: (f64, f64),
}

impl RealizableCost {
    /// Every `stride`-th sample (1: all of them).
    fn new(s: &SensitivitySamples, stride: usize) -> Self {
        let keep = |k: &usize| k.is_multiple_of(stride);
        let idx: Vec<usize> = (0..s.w.len()).filter(keep).collect();
        RealizableCost {
            w2: idx.iter().map(|&k| s.w[k] * s.w[k]).collect(),
            w4: idx.iter().map(|&k| s.w[k].powi(4)).collect(),
            db: idx.iter().map(|&k| s.db[k]).collect(),
            ln_box: param_box(&s.w),
        }
    }

    fn j(&self, o1: f64, o2: f64, oa: f64) -> f64 {
        let (o1s, o24, oa4) = (o1 * o1, o2.powi(4), oa.powi(4));
        let half_db = 0.5 * DB;
        let mut sum = 0.0;
        for k in 0..self.db.len() {
            let (w2, w4) = (self.w2[k], self.w4[k]);
            let model = half_db * (w2 * (oa4 + w4) / ((w2 + o1s) * (o24 + w4))).ln();
            sum += (self.db[k] - model).powi(2);
        }
        0.5 * sum
    }
}

/// Coarse global search: the best points of a 12³ log grid over the sampled
/// band (±½ decade), on about 100 of the samples. Nelder–Mead is local and
/// Eq. 16 has valleys (e.g. Ω₂ ≈ Ω_a, where the roll-off factor vanishes)
/// in which it can stall; starting also from these points avoids them.
fn coarse_starts(s: &SensitivitySamples, keep: usize) -> Vec<[f64; 3]> {
    const M: usize = 12;
    let sub = RealizableCost::new(s, (s.w.len() / 100).max(1));
    let half_decade = 0.5 * std::f64::consts::LN_10;
    let lo = s.w[0].ln() - half_decade;
    let hi = s.w[s.w.len() - 1].ln() + half_decade;
    let vals: Vec<f64> = (0..M)
        .map(|k| lo + (hi - lo) * k as f64 / (M - 1) as f64)
        .collect();
    let mut all = Vec::with_capacity(M * M * M);
    for &x1 in &vals {
        for &x2 in &vals {
            for &xa in &vals {
                all.push((sub.j(x1.exp(), x2.exp(), xa.exp()), [x1, x2, xa]));
            }
        }
    }
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    all.into_iter().take(keep).map(|(_, x)| x).collect()
}

/// Peak of the realizable prototype: a log grid spanning the corners, then
/// Brent's maximiser around the best grid point.
fn realizable_peak(o1: f64, o2: f64, oa: f64) -> (f64, f64) {
    let lo = (o1.min(o2).min(oa) / 100.0).ln();
    let hi = (o1.max(o2).max(oa) * 100.0).ln();
    let n = 400;
    let f = |x: f64| realizable_prototype(x.exp(), o1, o2, oa);
    let xs: Vec<f64> = (0..n)
        .map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64)
        .collect();
    let k = (0..n)
        .max_by(|&a, &b| f(xs[a]).total_cmp(&f(xs[b])))
        .unwrap_or(0);
    let (x, v) = brent_maximize(f, xs[k.saturating_sub(1)], xs[(k + 1).min(n - 1)], 1e-10);
    (x.exp(), v)
}

/// Fits Eq. 16's magnitude, estimating (Ω₁, Ω₂, Ω_a). Its peak is free (the
/// paper: the realizable prototype is not easily held to the loop's M_s).
pub fn fit_realizable(samples: &SensitivitySamples, opts: &FitOptions) -> Result<RealizableFit> {
    opts.check_iters()?;
    let cost = RealizableCost::new(samples, 1);
    let sd_tol = sd_tolerance(samples);
    let starts = realizable_starts(samples);
    let mut runs = Runs::default();
    let mut best_x = starts[0].to_vec();
    let mut best_j = f64::INFINITY;
    for start in starts {
        let (x, best) = descend_realizable(&cost, &start, sd_tol, opts, &mut runs)?;
        if best < best_j {
            best_j = best;
            best_x = x;
        }
    }
    let (o1, o2, oa) = (best_x[0].exp(), best_x[1].exp(), best_x[2].exp());
    let j = exact_cost(samples, |w| DB * realizable_prototype(w, o1, o2, oa).ln());
    let (peak_freq, fitted_peak) = realizable_peak(o1, o2, oa);
    let warnings = realizable_warnings(samples, (o1, o2, oa), runs.hit_limit, opts);
    Ok(RealizableFit {
        omega_1: o1,
        omega_2: o2,
        omega_a: oa,
        peak: fitted_peak,
        peak_freq,
        cost: j,
        rms_db: (2.0 * j / samples.len() as f64).sqrt(),
        iterations: runs.iterations,
        converged: !runs.hit_limit,
        warnings,
    })
}

/// The starts (ln Ω₁, ln Ω₂, ln Ω_a), Ω in rad/s, of the realizable fit: the
/// data-driven one first, then the best point of [`coarse_starts`].
fn realizable_starts(samples: &SensitivitySamples) -> Vec<[f64; 3]> {
    let (w_peak, peak) = samples.peak();
    // Data-driven start: Ω₁ from the rising part, Ω_a from the fall, and
    // Ω₂ from the peak of Eq. 16, ≈ (Ω_a/Ω₂)² when Ω₁ ≪ Ω₂ < Ω_a.
    let omega_1 = initial_omega_1(samples, peak.max(1.0), w_peak);
    let omega_a = initial_omega_a(samples, w_peak);
    let omega_2 = omega_a / peak.max(1.0).sqrt();
    let mut starts = vec![[omega_1.ln(), omega_2.ln(), omega_a.ln()]];
    starts.extend(coarse_starts(samples, 1));
    starts
}

/// The best (ln Ω₁, ln Ω₂, ln Ω_a) found from `start` and its cost (dB²):
/// Nelder–Mead rounds until one no longer improves, each counted in `runs`.
fn descend_realizable(
    cost: &RealizableCost,
    start: &[f64; 3],
    sd_tol: f64,
    opts: &FitOptions,
    runs: &mut Runs,
) -> Result<(Vec<f64>, f64)> {
    let mut x = start.to_vec();
    let mut best = cost.j(x[0].exp(), x[1].exp(), x[2].exp());
    // Restarts with a fresh simplex: Nelder–Mead can collapse in a
    // narrow valley (Ω₂ and Ω_a are correlated, as the paper notes).
    for round in 0..MAX_ROUNDS {
        let step = if round == 0 { 0.2 } else { 0.05 };
        // Converge relative to the cost reached (an absolute floor for exact data).
        let tol = sd_tol.max(1e-10 * best);
        let run = nelder_mead(Borrowed(cost), &x, step, opts.max_iters, tol)?;
        runs.add(&run);
        let improved = run.cost < best - sd_tol.max(1e-12 * best);
        if run.cost <= best {
            x = run.x;
            best = run.cost;
        }
        if !improved && round > 0 {
            break;
        }
    }
    Ok((x, best))
}

/// The warnings of a realizable fit (Ω₁, Ω₂, Ω_a in rad/s): corners out of
/// the intended order or outside the band, an iteration cap hit.
fn realizable_warnings(
    samples: &SensitivitySamples,
    (o1, o2, oa): (f64, f64, f64),
    hit_limit: bool,
    opts: &FitOptions,
) -> Vec<String> {
    let mut warnings = Vec::new();
    if o1 > o2 {
        warnings.push(format!(
            "ill-posed fit: Ω₁ = {o1:.4} > Ω₂ = {o2:.4} rad/s, not the intended prototype \
             shape (the paper saw this on the X-59)"
        ));
    }
    if o1 >= oa {
        warnings.push(format!("ill-posed fit: Ω₁ = {o1:.4} ≥ Ω_a = {oa:.4} rad/s"));
    }
    if o2 >= oa {
        warnings.push(format!(
            "Ω₂ = {o2:.4} ≥ Ω_a = {oa:.4} rad/s: the prototype's roll-off factor has no \
             amplification (|Ŝ| ≤ 1)"
        ));
    }
    band_warnings(samples, "Ω₁", o1, &mut warnings);
    band_warnings(samples, "Ω₂", o2, &mut warnings);
    band_warnings(samples, "Ω_a", oa, &mut warnings);
    if hit_limit {
        warnings.push(cap_warning(opts));
    }
    warnings
}

// ------------------------------------------------------------ from a loop

/// M_s of a loop: the analysis' peak search on its automatic grid.
pub(crate) fn loop_ms(l: &OpenLoop) -> Result<f64> {
    l.require_proper("loop")?;
    let grid = FrequencyGrid::auto(l, crate::analysis::report::DEFAULT_POINTS_PER_DECADE);
    let g = GridResponse::new(l, &grid);
    let ms = peak_sensitivity(l, &g, &[]).ms.value;
    if !ms.is_finite() {
        return Err(Error::precondition(
            "loop",
            "M_s is not finite (a closed-loop pole on the axis?)",
        ));
    }
    Ok(ms)
}

/// Ideal fit of a loop's exact |S|; `ms` defaults to the loop's own peak.
pub fn fit_ideal_loop(l: &OpenLoop, ms: Option<f64>, opts: &FitOptions) -> Result<IdealFit> {
    let samples = SensitivitySamples::from_loop(l, opts)?;
    let ms = match ms {
        Some(m) => m,
        None => loop_ms(l)?,
    };
    fit_ideal(&samples, ms, opts)
}

/// Realizable fit of a loop's exact |S|.
pub fn fit_realizable_loop(l: &OpenLoop, opts: &FitOptions) -> Result<RealizableFit> {
    let samples = SensitivitySamples::from_loop(l, opts)?;
    fit_realizable(&samples, opts)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tabulated plateau step gives the same best step as scanning every
    /// position, on |S| data with several local optima and for Ω₁ across
    /// (and beyond) the band.
    #[test]
    fn best_step_equals_the_full_scan() {
        let pairs: Vec<(f64, f64)> = (0..300)
            .map(|k| {
                let w = 10f64.powf(-1.0 + 3.0 * k as f64 / 299.0);
                let ripple = 1.0 + 0.4 * (3.0 * w.ln()).sin() * (-w / 50.0).exp();
                (
                    w,
                    ripple * w / (1.0 + w) * (1.0 + 0.6 / (1.0 + (w - 8.0).powi(2))),
                )
            })
            .collect();
        let samples = SensitivitySamples::from_pairs(&pairs).expect("valid samples");
        for ms in [1.05, 1.4, 2.0, 6.0] {
            let cost = IdealCost::new(&samples, ms);
            for k in 0..=60 {
                let omega_1 = 10f64.powf(-1.5 + 4.0 * k as f64 / 60.0);
                let i1 = cost.count_le(omega_1);
                let (i_scan, j_scan) = (0..=cost.w.len())
                    .map(|i2| (i2, cost.j_counts(omega_1, i1, i2)))
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .expect("positions");
                let (i2, j) = cost.best_step(omega_1);
                assert!(
                    (j - j_scan).abs() <= 1e-9 * j_scan.max(1.0),
                    "ms {ms} Ω₁ {omega_1}: tabulated {i2} J {j}, scan {i_scan} J {j_scan}"
                );
            }
        }
    }
}

//! The design problem as plain data: plant, hardware limits, specification
//! and optimizer options, with their documented defaults and validation.

use serde::{Deserialize, Serialize};

use super::schedule::GainSchedule;
use super::structure::{Structure, StructureKind};
use crate::error::{Error, Result};
use crate::limits::HardwareLimits;
use crate::lti::OpenLoop;

/// Default number of outer (Nelder–Mead) iterations.
pub const DEFAULT_MAX_ITERS: u64 = 60;
/// Default outer tolerance: the simplex stops when the spread of its M_s
/// values falls below this (relative, in M_s).
pub const DEFAULT_TOL: f64 = 1e-5;
/// Default number of convex-concave iterations per θ.
pub const DEFAULT_MAX_INNER: usize = 60;
/// Default number of Nelder–Mead starts (`design.optimizer.multistart`).
pub const DEFAULT_MULTISTART: usize = 1;
/// Default swarm iterations of `particle_swarm` (`max_iters` when unset).
pub const DEFAULT_PSO_ITERS: u64 = 12;
/// Most outer iterations per start (`design.optimizer.max_iters`): 10⁴
/// Nelder–Mead iterations take minutes on the X-29-class plant.
pub const MAX_OUTER_ITERS: u64 = 10_000;
/// Most Nelder–Mead starts (`design.optimizer.multistart`); with
/// [`MAX_OUTER_ITERS`] this bounds the work (and the trace's memory) of
/// one design.
pub const MAX_MULTISTART: usize = 100;
/// Largest lead ratio p/z (`design.controller.lead_ratio_max`): a lead of
/// ratio r adds at most asin((r − 1)/(r + 1)) of phase, 88.9° at 10⁴, and
/// wider ratios only spread the loop's poles over more decades than the
/// root finding resolves.
pub const MAX_LEAD_RATIO: f64 = 1e4;
/// The lead zero's box (`design.controller.lead_zero`) must lie within
/// [ω_c/LEAD_ZERO_SPAN_BELOW, ω_c·LEAD_ZERO_SPAN_ABOVE]: a zero decades
/// away from the cap does nothing near the crossover.
pub const LEAD_ZERO_SPAN_BELOW: f64 = 1e6;
/// Upper factor of the lead zero's box: at most ω_c·LEAD_ZERO_SPAN_ABOVE
/// (see [`LEAD_ZERO_SPAN_BELOW`]).
pub const LEAD_ZERO_SPAN_ABOVE: f64 = 1e3;
/// Particles of the swarm.
pub const PSO_PARTICLES: usize = 10;
/// Relative tolerance of the final verification (reported M_s against the
/// continuous peak; constraint violations).
pub const VERIFY_TOL: f64 = 1e-6;

/// A bound on |L| at a structural-mode frequency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StructuralModeBound {
    /// rad/s.
    pub freq: f64,
    /// Largest allowed |L(jω)| there, dB.
    pub max_gain_db: f64,
}

/// The loop-shaping limits.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DesignLimits {
    /// ω_c, rad/s: |L(jω)| ≤ 1 for all ω ≥ ω_c.
    pub bandwidth_cap: f64,
    /// Extra bounds on |L| at listed frequencies.
    pub structural_modes: Vec<StructuralModeBound>,
    /// Hardware limits for the distance-to-limit report (Ω_a).
    pub hardware: HardwareLimits,
    /// The plant is the w-plane model of a loop sampled every T seconds
    /// (`crate::job::digital`): biproper, since ω' = ∞ is the Nyquist
    /// frequency, where |L| ≤ 1 is then enforced like any frequency above
    /// the cap. `None`: a continuous plant, strictly proper.
    pub w_plane_sample_time: Option<f64>,
}

/// What to optimise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// Minimise M_s (default).
    #[default]
    #[serde(alias = "OBJECTIVE_MIN_MS")]
    MinMs,
    /// Maximise |k_i| subject to M_s ≤ ms_max (MIGO, Hast et al. 2013).
    #[serde(alias = "OBJECTIVE_MAX_KI")]
    MaxKi,
}

/// Optional bounds [lo, hi] on the gains (`design.controller.gain_bounds`),
/// enforced as linear rows in every subproblem and checked by the final
/// verification.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainBounds {
    /// [lo, hi] on the proportional gain k_p.
    #[serde(default)]
    pub kp: Option<[f64; 2]>,
    /// [lo, hi] on the integral gain k_i, 1/s times the unit of k_p.
    #[serde(default)]
    pub ki: Option<[f64; 2]>,
    /// [lo, hi] on the derivative gain k_d, s times the unit of k_p
    /// (`pid` only).
    #[serde(default)]
    pub kd: Option<[f64; 2]>,
}

impl GainBounds {
    /// Whether any bound is set.
    pub fn any(&self) -> bool {
        self.kp.is_some() || self.ki.is_some() || self.kd.is_some()
    }

    /// (lo, hi) per gain (±∞ where unbounded), `n` gains.
    pub fn intervals(&self, n: usize) -> Vec<(f64, f64)> {
        [self.kp, self.ki, self.kd]
            .iter()
            .take(n)
            .map(|b| b.map_or((f64::NEG_INFINITY, f64::INFINITY), |[lo, hi]| (lo, hi)))
            .collect()
    }

    /// Whether x lies within the bounds (relative slack `tol`).
    pub fn contains(&self, x: &[f64], tol: f64) -> bool {
        self.intervals(x.len())
            .iter()
            .zip(x)
            .all(|(&(lo, hi), &v)| {
                let s = tol * v.abs();
                v >= lo - s && v <= hi + s
            })
    }

    /// "kp ∈ [lo, hi], ki ∈ [lo, hi]" for messages.
    pub fn describe(&self) -> String {
        let parts: Vec<String> = [("kp", self.kp), ("ki", self.ki), ("kd", self.kd)]
            .iter()
            .filter_map(|(n, b)| b.map(|[lo, hi]| format!("{n} ∈ [{lo}, {hi}]")))
            .collect();
        parts.join(", ")
    }
}

/// The outer search over θ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OuterMethod {
    /// argmin's Nelder–Mead (default), `multistart` starts.
    #[default]
    #[serde(alias = "OUTER_METHOD_NELDER_MEAD")]
    NelderMead,
    /// argmin's particle swarm (seeded), polished by a short Nelder–Mead.
    #[serde(alias = "OUTER_METHOD_PARTICLE_SWARM")]
    ParticleSwarm,
}

/// The specification.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesignSpec {
    /// Minimise M_s or maximise k_i.
    pub objective: Objective,
    /// Ω₁, rad/s: |S(jω)| ≤ M_s·ω/Ω₁ on (0, Ω₁] (Eq. 11a).
    pub omega_1: f64,
    /// Required for `max_ki`: M_s ≤ ms_max.
    pub ms_max: Option<f64>,
    /// Optional |T| ≤ mt_max.
    pub mt_max: Option<f64>,
    /// Optional gain bounds.
    pub gain_bounds: GainBounds,
}

/// Optimizer settings. `seed` drives the particle swarm and the extra
/// multistart points; the same seed gives the same design.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimizerOptions {
    /// The outer search over θ.
    pub outer: OuterMethod,
    /// Nelder–Mead iterations per start, or swarm iterations.
    pub max_iters: u64,
    /// Outer tolerance: relative spread of M_s at which the simplex stops.
    pub tol: f64,
    /// Seed of the particle swarm and of the extra multistart points.
    pub seed: u64,
    /// Nelder–Mead starts (≥ 1; `nelder_mead` only).
    pub multistart: usize,
    /// Convex-concave iterations per θ.
    pub max_inner: usize,
}

impl Default for OptimizerOptions {
    fn default() -> Self {
        OptimizerOptions {
            outer: OuterMethod::NelderMead,
            max_iters: DEFAULT_MAX_ITERS,
            tol: DEFAULT_TOL,
            seed: 0,
            multistart: DEFAULT_MULTISTART,
            max_inner: DEFAULT_MAX_INNER,
        }
    }
}

/// One design problem: build it with [`DesignProblem::new`], change any
/// field, solve it with [`crate::design::design`].
///
/// A PI + lead design of the demo's X-29-class plant (short-period airframe
/// with p_u ≈ 3.1 rad/s, the Eq. 13 actuator, a gyro lag, a 25 ms delay)
/// with |L| ≤ 1 above 6.5 rad/s and Ω₁ = 2 rad/s:
///
/// ```
/// use waterbed::design::{design, DesignProblem, StructureKind};
/// use waterbed::job::{demo_plant, DEMO_BANDWIDTH_CAP, DEMO_OMEGA_1};
///
/// let problem = |kind| -> waterbed::Result<DesignProblem> {
///     Ok(DesignProblem::new(demo_plant()?, kind, DEMO_BANDWIDTH_CAP, DEMO_OMEGA_1))
/// };
/// let lead = design(&problem(StructureKind::PiLead)?)?;
/// assert!(lead.analysis.closed_loop_stable && lead.constraints.verified);
/// assert!(lead.constraints.max_gain_above_cap <= 1.0 + 1e-6);
/// let c = &lead.controller;
/// assert!(matches!((c.lead_zero, c.lead_pole), (Some(z), Some(p)) if p > z));
/// // Under the same cap, the lead's phase buys a smaller M_s than PI alone.
/// let pi = design(&problem(StructureKind::Pi)?)?;
/// assert!(lead.ms < pi.ms);
/// # Ok::<(), waterbed::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct DesignProblem {
    /// Everything in the loop except the controller (the first plant of a
    /// multi-model design).
    pub plant: OpenLoop,
    /// The further plants of a multi-model design (empty: one plant): one
    /// controller for `plant` and every one of these, minimising the worst
    /// M_s (or, for `max_ki`, maximising k_i with every M_s ≤ ms_max), every
    /// closed loop proven stable and every limit met for every plant.
    pub other_plants: Vec<OpenLoop>,
    /// A gain schedule over the plants (`None`: one controller for all):
    /// the gains are its basis functions' combination at each plant's
    /// scheduling point, the lead is shared (or fixed per plant: `leads`).
    pub schedule: Option<GainSchedule>,
    /// Each plant's own lead θ = (zero, pole), rad/s, fixed (`None`: one
    /// lead for all plants, searched): a scheduled law whose lead is fixed
    /// per region. With it the outer search over θ is skipped.
    pub leads: Option<Vec<Vec<f64>>>,
    /// The controller structure and its parameter box.
    pub structure: Structure,
    /// Bandwidth cap, structural-mode bounds and hardware limits.
    pub limits: DesignLimits,
    /// Objective, Ω₁ and the optional M_s, M_t and gain bounds.
    pub spec: DesignSpec,
    /// Outer and inner optimizer settings.
    pub options: OptimizerOptions,
}

/// Default upper bound on the lead ratio p/z.
pub const DEFAULT_LEAD_RATIO_MAX: f64 = 20.0;

impl Structure {
    /// The structure `kind` with its default parameters for the bandwidth
    /// cap ω_c (rad/s): lead zero in [ω_c/100, ω_c] rad/s with p/z ≤
    /// [`DEFAULT_LEAD_RATIO_MAX`]; derivative filter T_f = 0.1/ω_c s.
    pub fn with_defaults(kind: StructureKind, bandwidth_cap: f64) -> Structure {
        let lead = |order| Structure::PiLead {
            order,
            z_min: bandwidth_cap / 100.0,
            z_max: bandwidth_cap,
            r_max: DEFAULT_LEAD_RATIO_MAX,
        };
        match kind {
            StructureKind::Pi => Structure::Pi,
            StructureKind::PiLead => lead(1),
            StructureKind::PiLead2 => lead(2),
            StructureKind::Pid => Structure::Pid {
                tf: 0.1 / bandwidth_cap,
            },
        }
    }
}

impl DesignProblem {
    /// The problem with every default: a `kind` controller for `plant`
    /// minimising M_s with |L| ≤ 1 above `bandwidth_cap` ω_c (rad/s) and
    /// the Eq. 11a envelope up to `omega_1` Ω₁ (rad/s); the structure's
    /// parameters from [`Structure::with_defaults`], no gain bounds, no
    /// structural modes or hardware limits, [`OptimizerOptions::default`].
    /// Change any field before [`crate::design::design`]; it validates.
    ///
    /// ```
    /// use waterbed::design::{design, DesignProblem, StructureKind};
    /// use waterbed::lti::{Block, OpenLoop, TransferFunction};
    ///
    /// // 20/((s − 2)(s + 20)): p_u = 2 rad/s, relative degree 2, so Bode's
    /// // integral is 2π > 0 and the stabilised loop has M_s > 1.
    /// let tf = TransferFunction::new(&[20.0], &[1.0, 18.0, -40.0])?;
    /// let plant = OpenLoop::new(vec![Block::Tf(tf)])?;
    /// let problem = DesignProblem::new(plant, StructureKind::Pi, 20.0, 1.0);
    /// let report = design(&problem)?;
    /// assert!(report.analysis.closed_loop_stable && report.analysis.ms > 1.0);
    ///
    /// // The same plant with the largest integral gain under M_s ≤ 2.
    /// let migo = DesignProblem::new(problem.plant.clone(), StructureKind::Pi, 20.0, 1.0)
    ///     .maximize_ki(2.0);
    /// let r = design(&migo)?;
    /// assert!(r.analysis.ms <= 2.0 * (1.0 + 1e-6));
    /// # Ok::<(), waterbed::Error>(())
    /// ```
    pub fn new(plant: OpenLoop, kind: StructureKind, bandwidth_cap: f64, omega_1: f64) -> Self {
        DesignProblem {
            plant,
            other_plants: Vec::new(),
            schedule: None,
            leads: None,
            structure: Structure::with_defaults(kind, bandwidth_cap),
            limits: DesignLimits {
                bandwidth_cap,
                structural_modes: Vec::new(),
                hardware: crate::limits::HardwareLimits::default(),
                w_plane_sample_time: None,
            },
            spec: DesignSpec {
                objective: Objective::MinMs,
                omega_1,
                ms_max: None,
                mt_max: None,
                gain_bounds: GainBounds::default(),
            },
            options: OptimizerOptions::default(),
        }
    }

    /// The problem over several plants (a multi-model design): one
    /// controller for all of them; `plants` must not be empty.
    pub fn with_other_plants(mut self, plants: Vec<OpenLoop>) -> Self {
        self.other_plants = plants;
        self
    }

    /// Schedules the gains over the plants by `schedule` (one scheduling
    /// point per plant, in plant order).
    pub fn with_schedule(mut self, schedule: GainSchedule) -> Self {
        self.schedule = Some(schedule);
        self
    }

    /// Every plant of the problem: `plant`, then `other_plants`.
    pub fn plants(&self) -> impl Iterator<Item = &OpenLoop> {
        std::iter::once(&self.plant).chain(&self.other_plants)
    }

    /// Plant `i` of [`plants`](Self::plants) (0 is `plant`).
    pub fn plant_at(&self, i: usize) -> &OpenLoop {
        if i == 0 {
            &self.plant
        } else {
            &self.other_plants[i - 1]
        }
    }

    /// The number of plants (1 for a single-plant design).
    pub fn plant_count(&self) -> usize {
        1 + self.other_plants.len()
    }

    /// The JSON path of plant `i`: `plant` for a single-plant design,
    /// `plants[i]` for a multi-model one.
    pub fn plant_field(&self, i: usize) -> String {
        if self.other_plants.is_empty() {
            "plant".to_string()
        } else {
            format!("plants[{i}]")
        }
    }

    /// Maximise |k_i| (MIGO) under M_s ≤ `ms_max` instead of minimising M_s.
    pub fn maximize_ki(mut self, ms_max: f64) -> Self {
        self.spec.objective = Objective::MaxKi;
        self.spec.ms_max = Some(ms_max);
        self
    }

    /// Adds the bound M_t ≤ `mt_max` (absolute).
    pub fn with_mt_max(mut self, mt_max: f64) -> Self {
        self.spec.mt_max = Some(mt_max);
        self
    }

    /// The hardware limits (actuator, structural mode, sample rate) that
    /// give Ω_a for the distance-to-limit report (Eq. 12c).
    pub fn with_hardware(mut self, hardware: HardwareLimits) -> Self {
        self.limits.hardware = hardware;
        self
    }

    /// Adds the bound |L(jω)| ≤ `max_gain_db` dB at a structural mode of
    /// `freq` rad/s.
    pub fn with_structural_mode(mut self, freq: f64, max_gain_db: f64) -> Self {
        self.limits
            .structural_modes
            .push(StructuralModeBound { freq, max_gain_db });
        self
    }

    /// The controller's structure and its parameters (lead box, lead ratio,
    /// derivative filter) in place of [`Structure::with_defaults`].
    pub fn with_structure(mut self, structure: Structure) -> Self {
        self.structure = structure;
        self
    }

    /// Bounds on the gains, enforced in every subproblem.
    pub fn with_gain_bounds(mut self, bounds: GainBounds) -> Self {
        self.spec.gain_bounds = bounds;
        self
    }

    /// The outer search's options in place of [`OptimizerOptions::default`].
    pub fn with_optimizer(mut self, options: OptimizerOptions) -> Self {
        self.options = options;
        self
    }
}

/// One plant's checks (field paths relative to the plant): proper,
/// strictly proper, no unstable pole–zero cancellation.
fn validate_plant(plant: &OpenLoop, biproper_allowed: bool) -> Result<()> {
    plant.require_proper("")?;
    if let Some(c) = plant.cancellations().iter().find(|c| c.unstable) {
        let zero_at = if c.zero_block == c.pole_block {
            "a zero of the same block".to_string()
        } else {
            format!("a zero of blocks[{}]", c.zero_block)
        };
        return Err(Error::precondition(
                format!("blocks[{}]", c.pole_block),
                format!(
                    "its pole at {} (Re ≥ 0) is cancelled by {zero_at} at {}: the mode is hidden from \
                     L(s) but stays in the closed loop, so no controller can stabilize it; remove the \
                     cancellation or model the mode where it is controllable",
                    fmt_complex(c.pole),
                    fmt_complex(c.zero),
                ),
            ));
    }
    if plant.relative_degree() < 1 && !biproper_allowed {
        return Err(Error::precondition(
                "",
                "the plant must be strictly proper: the PI, lead and filtered-PID controllers are biproper, and only a strictly proper plant gives |L(j∞)| = 0 so that |L| ≤ 1 can hold above the cap",
            ));
    }
    Ok(())
}

/// A number for messages: plain, or in exponent form when it is very
/// large or small (1e300 rather than 301 digits).
fn num(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// `a ± bj` rad/s for messages.
fn fmt_complex(z: num_complex::Complex64) -> String {
    if z.im == 0.0 {
        format!("{} rad/s", num(z.re))
    } else {
        let sign = if z.im < 0.0 { '−' } else { '+' };
        format!("{} {sign} {}j rad/s", num(z.re), num(z.im.abs()))
    }
}

fn positive(field: &str, v: f64, what: &str) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(Error::invalid(
            field,
            format!("is {v}; {what} must be positive and finite"),
        ))
    }
}

/// Frequencies a design accepts for Ω₁, the bandwidth cap and structural
/// modes, rad/s: six decades either side of 1 rad/s hold every flight-control
/// loop; beyond, the design grid and the plant's dynamics no longer meet in
/// f64 (rescale the time unit instead).
pub const DESIGN_FREQUENCY_RANGE: (f64, f64) = (1e-6, 1e6);

/// `v` positive and within [`DESIGN_FREQUENCY_RANGE`].
fn design_frequency(field: &str, v: f64, what: &str) -> Result<f64> {
    let v = positive(field, v, what)?;
    let (lo, hi) = DESIGN_FREQUENCY_RANGE;
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(Error::invalid(
            field,
            format!(
                "is {v:e} rad/s; {what} must lie in [{lo:e}, {hi:e}] rad/s (rescale the model's time unit for other ranges)"
            ),
        ))
    }
}

impl DesignProblem {
    /// Validates the problem; errors carry the JSON field paths
    /// (`limits.bandwidth_cap`, `design.controller.lead_zero`, …).
    pub fn validate(&self) -> Result<()> {
        self.validate_settings()?;
        for (i, plant) in self.plants().enumerate() {
            let field = self.plant_field(i);
            validate_plant(plant, self.limits.w_plane_sample_time.is_some())
                .map_err(|e| e.within(&field))?;
        }
        self.validate_schedule()?;
        self.validate_leads()
    }

    /// Whether the outer search looks for θ: the structure has a lead and
    /// no plant's lead is fixed.
    pub fn searches_lead(&self) -> bool {
        self.structure.n_theta() != 0 && self.leads.is_none()
    }

    /// Fixed leads: one (zero, pole) per plant, finite and positive, and
    /// only for a structure with a lead.
    fn validate_leads(&self) -> Result<()> {
        let Some(leads) = &self.leads else {
            return Ok(());
        };
        let n = self.structure.n_theta();
        if n == 0 {
            return Err(Error::invalid(
                "leads",
                format!("the {} structure has no lead", self.structure.name()),
            ));
        }
        if leads.len() != self.plant_count() {
            return Err(Error::invalid(
                "leads",
                format!(
                    "has {} leads for {} plants",
                    leads.len(),
                    self.plant_count()
                ),
            ));
        }
        for (i, t) in leads.iter().enumerate() {
            if t.len() != n || t.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(Error::invalid(
                    format!("leads[{i}]"),
                    format!("is {t:?}; give a finite, positive zero and pole (rad/s)"),
                ));
            }
        }
        Ok(())
    }

    /// A schedule needs one finite point per plant, each with a value per
    /// variable, and the min-M_s objective.
    fn validate_schedule(&self) -> Result<()> {
        let Some(s) = &self.schedule else {
            return Ok(());
        };
        if self.spec.objective != Objective::MinMs {
            return Err(Error::invalid(
                "design.objective",
                "a gain schedule minimises the worst M_s over its cases; max_ki is not available for scheduled laws",
            ));
        }
        if s.points.len() != self.plant_count() {
            return Err(Error::invalid(
                "schedule",
                format!(
                    "has {} scheduling points for {} plants",
                    s.points.len(),
                    self.plant_count()
                ),
            ));
        }
        for (i, p) in s.points.iter().enumerate() {
            if p.len() != s.variables.len() || p.iter().any(|v| !v.is_finite()) {
                return Err(Error::invalid(
                    format!("{}.schedule", self.plant_field(i)),
                    format!(
                        "is {p:?}; give a finite value for each of {:?}",
                        s.variables
                    ),
                ));
            }
        }
        Ok(())
    }

    /// [`validate`](Self::validate) without the plant: the limits, the
    /// specification, the structure and the optimizer settings (an
    /// envelope checks them once and each case's plant with the case).
    pub fn validate_settings(&self) -> Result<()> {
        self.validate_frequencies_and_structure()?;
        self.validate_peak_bounds()?;
        self.validate_search_budget()?;
        self.validate_gain_bounds()?;
        positive(
            "design.optimizer.tol",
            self.options.tol,
            "the outer tolerance",
        )?;
        Ok(())
    }

    /// Checks the bandwidth cap ω_c and Ω₁ (rad/s, Ω₁ < ω_c), the controller
    /// structure with its lead box, and the structural modes (rad/s, dB).
    fn validate_frequencies_and_structure(&self) -> Result<()> {
        let cap = design_frequency(
            "limits.bandwidth_cap",
            self.limits.bandwidth_cap,
            "the bandwidth cap ω_c (rad/s)",
        )?;
        let o1 = design_frequency(
            "design.omega_1",
            self.spec.omega_1,
            "the performance bandwidth Ω₁ (rad/s)",
        )?;
        self.structure.validate("design.controller")?;
        self.validate_lead_box(cap)?;
        if o1 >= cap {
            return Err(Error::precondition(
                "design.omega_1",
                format!(
                    "Ω₁ = {o1} rad/s is not below the bandwidth cap ω_c = {cap} rad/s: |S| ≤ M_s·ω/Ω₁ \
                     needs |L| well above 1 up to Ω₁, but |L| ≤ 1 is required above ω_c"
                ),
            ));
        }
        for (i, m) in self.limits.structural_modes.iter().enumerate() {
            design_frequency(
                &format!("limits.structural_modes[{i}].freq"),
                m.freq,
                "a structural-mode frequency (rad/s)",
            )?;
            if !m.max_gain_db.is_finite() {
                return Err(Error::invalid(
                    format!("limits.structural_modes[{i}].max_gain_db"),
                    "must be a finite gain in dB",
                ));
            }
        }
        Ok(())
    }

    /// Checks the peak bounds M_t,max ≥ 1 and M_s,max > 1, and that
    /// the max_ki objective has its M_s,max.
    fn validate_peak_bounds(&self) -> Result<()> {
        if let Some(v) = self.spec.mt_max {
            positive("design.mt_max", v, "M_t,max")?;
            if v < 1.0 {
                return Err(Error::invalid(
                    "design.mt_max",
                    format!("is {v}; integral action makes T(0) = 1, so M_t ≥ 1 for every admissible controller"),
                ));
            }
        }
        if let Some(v) = self.spec.ms_max {
            positive("design.ms_max", v, "M_s,max")?;
            if v <= 1.0 {
                return Err(Error::invalid(
                    "design.ms_max",
                    format!("is {v}; a strictly proper loop has |S(j∞)| = 1, so M_s ≥ 1 and ms_max must exceed 1"),
                ));
            }
        }
        if self.spec.objective == Objective::MaxKi && self.spec.ms_max.is_none() {
            return Err(Error::invalid(
                "design.ms_max",
                "is required by the max_ki objective (maximise k_i subject to M_s ≤ ms_max)",
            ));
        }
        Ok(())
    }

    /// Checks the outer search's budget: iterations per start, the number of
    /// starts, and that several starts go with Nelder–Mead only.
    fn validate_search_budget(&self) -> Result<()> {
        let iters = self.options.max_iters;
        if !(1..=MAX_OUTER_ITERS).contains(&iters) {
            return Err(Error::invalid(
                "design.optimizer.max_iters",
                format!("is {iters}; must be at least 1 and at most {MAX_OUTER_ITERS} (outer iterations per start)"),
            ));
        }
        let starts = self.options.multistart;
        if !(1..=MAX_MULTISTART).contains(&starts) {
            return Err(Error::invalid(
                "design.optimizer.multistart",
                format!("is {starts}; must be at least 1 and at most {MAX_MULTISTART} (the number of Nelder–Mead starts)"),
            ));
        }
        if self.options.multistart > 1 && self.options.outer != OuterMethod::NelderMead {
            return Err(Error::invalid(
                "design.optimizer.multistart",
                format!(
                    "is {}; multistart only applies to the nelder_mead outer search (the particle swarm is already global)",
                    self.options.multistart
                ),
            ));
        }
        Ok(())
    }
}

impl DesignProblem {
    /// The lead box: z within [ω_c/10⁶, 10³·ω_c] and p/z ≤ 10⁴
    /// ([`MAX_LEAD_RATIO`]), so the lead's corners stay within the
    /// frequencies the loop is analysed at.
    fn validate_lead_box(&self, cap: f64) -> Result<()> {
        let Structure::PiLead {
            z_min,
            z_max,
            r_max,
            ..
        } = self.structure
        else {
            return Ok(());
        };
        let (lo, hi) = (cap / LEAD_ZERO_SPAN_BELOW, cap * LEAD_ZERO_SPAN_ABOVE);
        if z_min < lo || z_max > hi {
            return Err(Error::invalid(
                "design.controller.lead_zero",
                format!(
                    "is [{}, {}] rad/s; the lead zero must lie within [{}, {}] rad/s \
                     (ω_c/10⁶ to 10³·ω_c with the bandwidth cap ω_c = {} rad/s)",
                    num(z_min),
                    num(z_max),
                    num(lo),
                    num(hi),
                    num(cap)
                ),
            ));
        }
        if r_max > MAX_LEAD_RATIO {
            return Err(Error::invalid(
                "design.controller.lead_ratio_max",
                format!(
                    "is {}; the limit is {MAX_LEAD_RATIO} (a lead of ratio 10⁴ already adds 88.9° of phase)",
                    num(r_max)
                ),
            ));
        }
        Ok(())
    }

    /// `design.controller.gain_bounds`: finite, lo ≤ hi, k_d only for
    /// `pid`, and each interval must allow a nonzero gain of some sign (the
    /// convex-concave procedure fixes every gain's sign to that of the
    /// stabilising start; k_i ≡ 0 would remove the integral action Stein's
    /// line requires).
    fn validate_gain_bounds(&self) -> Result<()> {
        let b = &self.spec.gain_bounds;
        let pid = matches!(self.structure, Structure::Pid { .. });
        for (name, v) in [("kp", b.kp), ("ki", b.ki), ("kd", b.kd)] {
            let Some([lo, hi]) = v else { continue };
            let field = format!("design.controller.gain_bounds.{name}");
            if name == "kd" && !pid {
                return Err(Error::invalid(
                    field,
                    "only applies to the pid structure (the others have no derivative gain)",
                ));
            }
            if !(lo.is_finite() && hi.is_finite()) {
                return Err(Error::invalid(
                    field,
                    format!("is [{lo}, {hi}]; the bounds must be finite numbers"),
                ));
            }
            if lo > hi {
                return Err(Error::invalid(
                    field,
                    format!("is [{lo}, {hi}]: the lower bound exceeds the upper one, the range is empty"),
                ));
            }
            if name == "ki" && lo == 0.0 && hi == 0.0 {
                return Err(Error::invalid(
                    field,
                    "is [0, 0]: k_i = 0 removes the integral action that Stein's line |S| ≤ M_s·ω/Ω₁ requires",
                ));
            }
        }
        Ok(())
    }
}

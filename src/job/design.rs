//! The design job (`waterbed design FILE.json`, the `Design` RPCs) and its
//! runner.
//!
//! Input (unknown fields are rejected):
//! `{"plant": {"blocks": [...]},
//!   "limits": {"bandwidth_cap": ω_c, "actuator_bandwidth"?, "structural_mode"?,
//!              "sample_rate_hz"?, "available_bandwidth"?,
//!              "structural_modes"?: [{"freq": .., "max_gain_db": ..}]},
//!   "design": {"controller": {"structure": "pi" | "pi_lead" | "pi_lead2" | "pid",
//!                             "lead_zero"?: [z_min, z_max], "lead_ratio_max"?: r, "tf"?: T_f,
//!                             "gain_bounds"?: {"kp"?: [lo, hi], "ki"?: [lo, hi], "kd"?: [lo, hi]}},
//!              "objective"?: "min_ms" | "max_ki", "omega_1": Ω₁, "ms_max"?, "mt_max"?,
//!              "optimizer"?: {"outer"?: "nelder_mead" | "particle_swarm", "max_iters"?,
//!                             "tol"?, "seed"?, "multistart"?}}}`
//!
//! Defaults: `lead_zero` [ω_c/100, ω_c] rad/s, `lead_ratio_max` 20, `tf`
//! 0.1/ω_c s, `gain_bounds` none (each of `kp`, `ki`, `kd` optional),
//! `objective` `min_ms`, `outer` `nelder_mead`, `max_iters` 60 Nelder–Mead
//! iterations per start (`nelder_mead`) or 12 swarm iterations
//! (`particle_swarm`), `tol` 1e-5 (relative spread of the simplex costs),
//! `seed` 0, `multistart` 1.
//!
//! - `outer: "particle_swarm"`: argmin's particle swarm (10 particles) over
//!   θ = (ln z, ln(p/z)) in the lead box, its generator seeded from `seed`,
//!   then a short Nelder–Mead polish (25 iterations at most) from the best
//!   θ. Same seed, same design.
//! - `multistart: n` (`nelder_mead` only; n ≥ 1): n Nelder–Mead runs, the
//!   first from the centre of the box as with n = 1, the others from
//!   seed-dependent points (ln z stratified into n − 1 bands); the best
//!   design over all runs is kept, so it is never worse than one start. The
//!   trace's `run` and `phase` say which run each evaluation belongs to.
//! - `gain_bounds`: finite `[lo, hi]` with lo ≤ hi (`kd` for `pid` only,
//!   `ki` not `[0, 0]`), in the units of the report's gains; enforced in
//!   every convex subproblem (the gains' signs are fixed by the stabilising
//!   start, so only signs the bounds allow are tried) and re-checked by the
//!   final verification. Bounds that leave no stabilising controller give a
//!   `design.controller.gain_bounds` error.
//!
//! - `requirements`: as in analyze jobs (gain margin ±6 dB, phase margin
//!   45° by default); checked on the designed loop and, multi-model, on
//!   each plant's loop.
//! - `time_response`: `{"t_final": s, "dt"?: s}` adds the step responses
//!   of the designed loop (and, multi-model, of each plant's loop); see
//!   [`crate::analysis::time_response`].
//!
//! For `pi` and `pid` (θ empty) `outer`, `multistart` and `seed` have no
//! effect. The hardware fields only feed the distance-to-limit report
//! (Ω_a); the cap is `bandwidth_cap`.

use serde::{Deserialize, Serialize};

use crate::analysis::requirements::{check_requirements, LoopMargins, Requirements};
use crate::analysis::time_response::TimeResponseSpec;
/// `design.optimizer.outer`: the outer search over θ.
pub use crate::design::OuterMethod;
use crate::design::{
    design, DesignLimits, DesignProblem, DesignReport, DesignSpec, GainBounds, Objective,
    OptimizerOptions, StructuralModeBound, Structure, StructureKind, DEFAULT_MAX_ITERS,
    DEFAULT_MULTISTART, DEFAULT_PSO_ITERS, DEFAULT_TOL,
};
use crate::limits::HardwareLimits;
use crate::lti::LoopSpec;
use crate::Error;

use super::digital::{DigitalPlan, Implementation};

/// `limits` of the design job: rad/s, sample rate in Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignLimitsSpec {
    /// ω_c: |L| ≤ 1 for all ω ≥ ω_c.
    pub bandwidth_cap: f64,
    /// Actuator bandwidth, rad/s (for the limit report's Ω_a).
    #[serde(default)]
    pub actuator_bandwidth: Option<f64>,
    /// Frequency of the first structural mode, rad/s (for Ω_a).
    #[serde(default)]
    pub structural_mode: Option<f64>,
    /// Control-law sample rate, Hz (for Ω_a).
    #[serde(default)]
    pub sample_rate_hz: Option<f64>,
    /// An Ω_a known by other means, rad/s.
    #[serde(default)]
    pub available_bandwidth: Option<f64>,
    /// Bounds on |L| at structural-mode frequencies.
    #[serde(default)]
    pub structural_modes: Vec<StructuralModeBound>,
}

/// `design.controller`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// `pi`, `pi_lead`, `pi_lead2` or `pid`.
    pub structure: StructureKind,
    /// [z_min, z_max], rad/s (leads only).
    #[serde(default)]
    pub lead_zero: Option<[f64; 2]>,
    /// Upper bound on p/z (leads only).
    #[serde(default)]
    pub lead_ratio_max: Option<f64>,
    /// Derivative filter T_f, s (`pid` only).
    #[serde(default)]
    pub tf: Option<f64>,
    /// Optional [lo, hi] per gain.
    #[serde(default)]
    pub gain_bounds: Option<GainBounds>,
}

/// `design.optimizer`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizerSpec {
    /// `nelder_mead` (default) or `particle_swarm`.
    #[serde(default)]
    pub outer: OuterMethod,
    /// Outer iterations per start (default 60 Nelder–Mead, 12 swarm).
    #[serde(default)]
    pub max_iters: Option<u64>,
    /// Outer tolerance, relative spread of the simplex costs (default 1e-5).
    #[serde(default)]
    pub tol: Option<f64>,
    /// Seed of the swarm and the extra starts (default 0).
    #[serde(default)]
    pub seed: Option<u64>,
    /// Nelder–Mead starts (default 1).
    #[serde(default)]
    pub multistart: Option<usize>,
}

/// `design`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignSection {
    /// The controller structure and its parameter bounds.
    pub controller: ControllerSpec,
    /// `min_ms` (default) or `max_ki`.
    #[serde(default)]
    pub objective: Objective,
    /// Ω₁, rad/s.
    pub omega_1: f64,
    /// Bound M_s ≤ ms_max (absolute); required for `max_ki`.
    #[serde(default)]
    pub ms_max: Option<f64>,
    /// Optional bound M_t ≤ mt_max (absolute).
    #[serde(default)]
    pub mt_max: Option<f64>,
    /// Outer-search settings.
    #[serde(default)]
    pub optimizer: OptimizerSpec,
}

/// Most plants of a multi-model design job (`plants`): each adds its grid
/// to every subproblem and its exact stability check to every step.
pub const MAX_DESIGN_PLANTS: usize = 64;

/// The design job file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignJob {
    /// Everything in the loop except the controller (or `plants`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<LoopSpec>,
    /// A multi-model design's plants, in place of `plant`: one controller
    /// for all of them (at most [`MAX_DESIGN_PLANTS`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub plants: Vec<LoopSpec>,
    /// Bandwidth cap and hardware limits.
    pub limits: DesignLimitsSpec,
    /// Controller, objective, Ω₁ and optimizer.
    pub design: DesignSection,
    /// Step responses of the designed loop(s) to simulate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_response: Option<TimeResponseSpec>,
    /// Clearance requirements checked on the designed loop(s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub requirements: Option<Requirements>,
    /// Design for the sampled-data loop at this sample rate (see
    /// [`super::digital`]); one `plant` only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub implementation: Option<Implementation>,
}

/// The sections of a design job computed on the designed loops once the
/// design is done.
#[derive(Debug, Clone, Default)]
pub struct ReportSections {
    /// `time_response`.
    pub time_response: Option<TimeResponseSpec>,
    /// `requirements`.
    pub requirements: Option<Requirements>,
    /// The sampled plant of a digital design, to recheck the law on the
    /// unit circle.
    pub digital: Option<DigitalPlan>,
}

impl DesignJob {
    /// The validated problem; errors name the JSON field.
    pub fn to_problem(&self) -> Result<DesignProblem, Error> {
        if let Some(t) = &self.time_response {
            super::response::check_time_response(t, None)?;
        }
        if let Some(r) = &self.requirements {
            r.validate()?;
        }
        if let Some(plan) = self.digital_plan()? {
            if let Some(t) = &self.time_response {
                crate::analysis::discrete_response::discrete_steps(t, plan.dt())?;
            }
            let limits = plan.warp_limits(&self.limits)?;
            let design = plan.warp_design(&self.design)?;
            let mut plants = plan.w_plane_plants()?.into_iter();
            let first = plants
                .next()
                .ok_or_else(|| Error::invalid("plants", "is empty; give at least one plant"))?;
            let mut problem =
                design_problem(first, &limits, &design)?.with_other_plants(plants.collect());
            problem.limits.w_plane_sample_time = Some(plan.dt());
            return Ok(problem);
        }
        let mut plants = self.open_loops()?.into_iter();
        let first = plants
            .next()
            .ok_or_else(|| Error::invalid("plants", "is empty; give at least one plant"))?;
        Ok(design_problem(first, &self.limits, &self.design)?.with_other_plants(plants.collect()))
    }

    /// The sections added to the report after the design.
    pub fn report_sections(&self) -> ReportSections {
        ReportSections {
            time_response: self.time_response,
            requirements: self.requirements,
            digital: self.digital_plan().ok().flatten(),
        }
    }

    /// The digital design's plan (`implementation`) of its plant or
    /// plants; a `time_response` is then simulated at the sample time.
    fn digital_plan(&self) -> Result<Option<DigitalPlan>, Error> {
        let Some(imp) = &self.implementation else {
            return Ok(None);
        };
        imp.plan(&self.plant_specs()?).map(Some)
    }

    /// The plant (`plant`) or the plants (`plants`), exactly one of the two.
    fn open_loops(&self) -> Result<Vec<crate::lti::OpenLoop>, Error> {
        self.plant_specs()?
            .into_iter()
            .map(|(p, field)| p.to_open_loop(&field))
            .collect()
    }

    /// The plant (`plant`) or the plants (`plants`), exactly one of the two,
    /// each with its field path.
    fn plant_specs(&self) -> Result<Vec<(&LoopSpec, String)>, Error> {
        match (&self.plant, self.plants.is_empty()) {
            (Some(p), true) => Ok(vec![(p, "plant".to_string())]),
            (None, false) => {
                if self.plants.len() > MAX_DESIGN_PLANTS {
                    return Err(Error::invalid(
                        "plants",
                        format!(
                            "holds {} plants; the limit is {MAX_DESIGN_PLANTS}",
                            self.plants.len()
                        ),
                    ));
                }
                Ok(self
                    .plants
                    .iter()
                    .enumerate()
                    .map(|(i, p)| (p, format!("plants[{i}]")))
                    .collect())
            }
            (Some(_), false) => Err(Error::invalid(
                "plants",
                "is given beside plant; give one plant (plant) or several (plants), not both",
            )),
            (None, true) => Err(Error::invalid(
                "plant",
                "is missing; give the plant (plant) or the plants of a multi-model design (plants)",
            )),
        }
    }
}

/// The problem of designing `plant`'s controller under `limits` and
/// `design` (the sections of a design job; envelopes and sweeps share them).
pub fn design_problem(
    plant: crate::lti::OpenLoop,
    limits: &DesignLimitsSpec,
    design: &DesignSection,
) -> Result<DesignProblem, Error> {
    let cap = limits.bandwidth_cap;
    let c = &design.controller;
    let lead = matches!(c.structure, StructureKind::PiLead | StructureKind::PiLead2);
    if !lead {
        if c.lead_zero.is_some() {
            return Err(Error::invalid(
                "design.controller.lead_zero",
                "only applies to the pi_lead and pi_lead2 structures",
            ));
        }
        if c.lead_ratio_max.is_some() {
            return Err(Error::invalid(
                "design.controller.lead_ratio_max",
                "only applies to the pi_lead and pi_lead2 structures",
            ));
        }
    }
    if c.structure != StructureKind::Pid && c.tf.is_some() {
        return Err(Error::invalid(
            "design.controller.tf",
            "only applies to the pid structure",
        ));
    }
    let structure = job_structure(c, cap);
    let o = &design.optimizer;
    Ok(DesignProblem {
        plant,
        other_plants: Vec::new(),
        schedule: None,
        leads: None,
        structure,
        limits: DesignLimits {
            bandwidth_cap: cap,
            structural_modes: limits.structural_modes.clone(),
            hardware: HardwareLimits {
                actuator_bandwidth: limits.actuator_bandwidth,
                structural_mode: limits.structural_mode,
                sample_rate_hz: limits.sample_rate_hz,
                available_bandwidth: limits.available_bandwidth,
                sample_divisor: None,
            },
            w_plane_sample_time: None,
        },
        spec: DesignSpec {
            objective: design.objective,
            omega_1: design.omega_1,
            ms_max: design.ms_max,
            mt_max: design.mt_max,
            gain_bounds: c.gain_bounds.unwrap_or_default(),
        },
        options: OptimizerOptions {
            outer: o.outer,
            max_iters: o.max_iters.unwrap_or(match o.outer {
                OuterMethod::NelderMead => DEFAULT_MAX_ITERS,
                OuterMethod::ParticleSwarm => DEFAULT_PSO_ITERS,
            }),
            tol: o.tol.unwrap_or(DEFAULT_TOL),
            seed: o.seed.unwrap_or(0),
            multistart: o.multistart.unwrap_or(DEFAULT_MULTISTART),
            ..OptimizerOptions::default()
        },
    })
}

/// The structure of `c`: the domain's defaults for the cap ω_c (rad/s),
/// then what the job sets.
fn job_structure(c: &ControllerSpec, cap: f64) -> Structure {
    let mut structure = Structure::with_defaults(c.structure, cap);
    match &mut structure {
        Structure::PiLead {
            z_min,
            z_max,
            r_max,
            ..
        } => {
            if let Some([lo, hi]) = c.lead_zero {
                (*z_min, *z_max) = (lo, hi);
            }
            *r_max = c.lead_ratio_max.unwrap_or(*r_max);
        }
        Structure::Pid { tf } => *tf = c.tf.unwrap_or(*tf),
        Structure::Pi => {}
    }
    structure
}

/// Validates the job and designs the controller.
pub fn run_design(job: &DesignJob) -> crate::Result<DesignReport> {
    let problem = job.to_problem()?;
    let mut report = design(&problem)?;
    add_report_sections(&problem, &job.report_sections(), &mut report);
    Ok(report)
}

/// Adds the job's `requirements` and `time_response` sections to `report`
/// and, for a digital design, rechecks the law on the unit circle first
/// (the requirements are then the digital loop's).
pub fn add_report_sections(problem: &DesignProblem, s: &ReportSections, report: &mut DesignReport) {
    if let Some(plan) = &s.digital {
        let omega_1 = plan.unwarp(problem.spec.omega_1);
        if let Err(e) = plan.finish(report, &problem.limits.hardware, omega_1) {
            report
                .warnings
                .push(format!("digital law not rechecked on the unit circle: {e}"));
        }
    }
    if let Some(req) = &s.requirements {
        add_requirements(req, report);
    }
    match (&s.time_response, &s.digital) {
        (Some(spec), Some(plan)) => plan.add_time_response(spec, report),
        (Some(spec), None) => add_time_responses(problem, spec, report),
        (None, _) => {}
    }
}

/// The requirements checked on the loop `analysis` describes and, for a
/// multi-model design, on each plant's loop.
fn add_requirements(req: &Requirements, report: &mut DesignReport) {
    report.requirements = check_requirements(req, &LoopMargins::of_analysis(&report.analysis));
    for p in &mut report.plants {
        p.requirements = check_requirements(req, &LoopMargins::of_analysis(&p.analysis));
    }
}

/// Adds the step responses of `report`'s loops: each plant's of a
/// multi-model design, and at the top level that of the loop `analysis`
/// describes (the only plant, or the one with the largest M_s). A loop
/// that cannot be simulated gets a warning instead.
fn add_time_responses(problem: &DesignProblem, spec: &TimeResponseSpec, report: &mut DesignReport) {
    let respond = |plant: &crate::lti::OpenLoop,
                   controller: &crate::design::ControllerReport,
                   stable: bool,
                   warnings: &mut Vec<String>| {
        match controller.to_block() {
            Ok(c) => super::response::respond_or_warn(
                Some(std::slice::from_ref(&c)),
                plant.blocks(),
                spec,
                stable,
                warnings,
            ),
            Err(e) => {
                warnings.push(format!("time_response not computed: {e}"));
                None
            }
        }
    };
    if report.plants.is_empty() {
        let stable = report.analysis.closed_loop_stable;
        report.time_response = respond(
            &problem.plant,
            &report.controller,
            stable,
            &mut report.warnings,
        );
        return;
    }
    let plants = std::iter::once(&problem.plant).chain(&problem.other_plants);
    let mut warnings = Vec::new();
    for (p, plant) in report.plants.iter_mut().zip(plants) {
        let controller = p.controller.as_ref().unwrap_or(&report.controller);
        let mut notes = Vec::new();
        p.time_response = respond(plant, controller, p.analysis.closed_loop_stable, &mut notes);
        warnings.extend(
            notes
                .into_iter()
                .map(|n| format!("plants[{}]: {n}", p.index)),
        );
    }
    report.warnings.extend(warnings);
    let worst = report
        .plants
        .iter()
        .enumerate()
        .fold(None::<(usize, f64)>, |best, (i, p)| match best {
            Some((_, ms)) if ms >= p.ms => best,
            _ => Some((i, p.ms)),
        });
    report.time_response = worst.and_then(|(i, _)| report.plants[i].time_response.clone());
}

//! The serialisable design report (field names are a contract of
//! `waterbed design`).

use serde::Serialize;

use super::outer::OuterEval;
use super::structure::StructureKind;
use crate::analysis::requirements::RequirementResult;
use crate::analysis::time_response::TimeResponse;
use crate::analysis::AnalysisReport;
use crate::limits::LimitReport;
use crate::lti::{Block, OpenLoop, Poly, TransferFunction};
use crate::{Error, Result};

/// The designed controller.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ControllerReport {
    /// The controller structure.
    pub structure: StructureKind,
    /// Proportional gain.
    pub kp: f64,
    /// Integral gain, 1/s.
    pub ki: f64,
    /// Derivative gain, s (`pid` only).
    pub kd: Option<f64>,
    /// Lead zero z, rad/s (leads only).
    pub lead_zero: Option<f64>,
    /// Lead pole p, rad/s (leads only).
    pub lead_pole: Option<f64>,
    /// Derivative filter T_f, s (`pid` only).
    pub tf: Option<f64>,
}

/// How the limits are met by the final loop (continuous checks).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConstraintReport {
    /// ω_c, rad/s.
    pub bandwidth_cap: f64,
    /// max |L(jω)| for ω ≥ ω_c (≤ 1 + 1e-6 when verified).
    pub max_gain_above_cap: f64,
    /// Ω₁, rad/s.
    pub omega_1: f64,
    /// max over ω of |S(jω)|·max(1, Ω₁/ω): the M_s the Stein-line
    /// constraint |S| ≤ M_s ω/Ω₁ (Eq. 11a) holds with; equals `ms` unless
    /// only the low-frequency line binds.
    pub ms_bound: f64,
    /// M_t of the final loop.
    pub mt: f64,
    /// The bound on M_t, if one was given.
    pub mt_max: Option<f64>,
    /// All constraints verified on the continuous frequency axis within 1e-6.
    pub verified: bool,
}

/// Work done.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Totals {
    /// SOCP subproblems solved (dense interior point, Clarabel as fallback).
    pub socp_solves: u64,
    /// Plant frequency-response evaluations.
    pub response_evaluations: u64,
    /// Exact (core) closed-loop stability checks.
    pub stability_checks: u64,
    /// Candidates rejected by the free grid encirclement count (start
    /// candidates also by the real-axis parity test) before an exact check.
    pub grid_rejections: u64,
    /// Rows (sensitivity rows + cones) summed over all subproblems.
    pub socp_rows: u64,
    /// Convex-concave iterations, all θ.
    pub inner_iterations: u64,
    /// Outer cost evaluations (inner CCP runs during the search).
    pub outer_evaluations: u64,
    /// Outer iterations (Nelder–Mead, summed over the starts; swarm
    /// iterations plus the polish for `particle_swarm`).
    pub outer_iterations: u64,
    /// Outer runs: Nelder–Mead starts, or 2 (swarm, polish).
    pub outer_runs: u64,
    /// Verification rounds (continuous check, add frequencies, re-solve).
    pub verification_rounds: u64,
}

/// The result of `waterbed design`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DesignReport {
    /// The designed controller's gains and parameters (of a scheduled
    /// design: the law at the first plant; see `plants`).
    pub controller: ControllerReport,
    /// The decision variables: the gains, or for a gain schedule the
    /// table's coefficients z_{j·n + g} (term j, gain g of n).
    pub coefficients: Vec<f64>,
    /// M_s of the final loop (the core analysis' continuous peak).
    pub ms: f64,
    /// Its frequency, rad/s.
    pub ms_freq: Option<f64>,
    /// How the final loop meets the limits.
    pub constraints: ConstraintReport,
    /// Full analysis of the final loop.
    pub analysis: AnalysisReport,
    /// Distance to the Bode-integral limit (null when it cannot be made; see
    /// warnings).
    pub limit: Option<LimitReport>,
    /// One entry per outer evaluation.
    pub trace: Vec<OuterEval>,
    /// Whether the outer search converged and the continuous verification passed.
    pub converged: bool,
    /// Why the outer search stopped, then the verification's or inner solver's outcome.
    pub reason: String,
    /// Work done.
    pub totals: Totals,
    /// Wall time, ms.
    pub elapsed_ms: f64,
    /// Of which in the subproblem solves, ms.
    pub socp_ms: f64,
    /// Of which in the exact stability checks, ms.
    pub stability_ms: f64,
    /// Notes on the result (only Stein's line binds, no limit section, the analysis' warnings).
    pub warnings: Vec<String>,
    /// A multi-model design's result with each plant, in the job's order
    /// (empty for a single plant, whose loop `analysis` and `limit`
    /// describe). `ms`, `analysis` and `limit` above are then those of the
    /// loop with the largest M_s.
    pub plants: Vec<PlantResult>,
    /// The plants (0-based) whose M_s is within [`BINDING_TOL`] of the
    /// worst (for `max_ki`: of `ms_max`): those that set the design.
    pub binding_plants: Vec<usize>,
    /// Step responses of the loop `analysis` describes (when the job asked
    /// for `time_response`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_response: Option<TimeResponse>,
    /// The job's clearance requirements checked on the loop `analysis`
    /// describes (empty without `requirements`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub requirements: Vec<RequirementResult>,
    /// What smoothing the scheduled table did (`schedule.smoothness`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub smoothing: Option<super::smoothing::SmoothingReport>,
    /// The digital law of a design for the sampled-data loop (the job's
    /// `implementation`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub implementation: Option<ImplementationReport>,
}

/// The digital law of a sampled-data design and what it achieves on the
/// unit circle (see `crate::job::digital`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImplementationReport {
    /// Sample rate, Hz.
    pub sample_rate_hz: f64,
    /// Sample time T, s.
    pub sample_time: f64,
    /// How the controller is discretized: `tustin`.
    pub discretization: String,
    /// Samples of computation delay in the loop.
    pub computation_delay_samples: usize,
    /// The law C_d(z): numerator, descending powers of z.
    pub controller_num: Vec<f64>,
    /// Its denominator, descending powers of z.
    pub controller_den: Vec<f64>,
    /// M_s the w-plane design reached.
    pub w_plane_ms: f64,
    /// M_s of the digital loop, rechecked on the unit circle (equal to the
    /// w-plane value up to the two peak searches' tolerances).
    pub ms: f64,
}

/// Relative distance to the worst M_s (or to `ms_max`) within which a plant
/// of a multi-model design is reported as binding.
pub const BINDING_TOL: f64 = 1e-3;

/// The designed controller with one plant of a multi-model design.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlantResult {
    /// The plant's 0-based index in the job's `plants`.
    pub index: usize,
    /// A scheduled design's law evaluated at this plant's scheduling point
    /// (absent when one controller serves every plant).
    pub controller: Option<ControllerReport>,
    /// M_s of this plant's loop (the core analysis' continuous peak).
    pub ms: f64,
    /// Its frequency, rad/s.
    pub ms_freq: Option<f64>,
    /// M_t of this plant's loop.
    pub mt: f64,
    /// Whether this plant's M_s is within [`BINDING_TOL`] of the worst
    /// (or of `ms_max`).
    pub binding: bool,
    /// The core's analysis of this plant's loop (margins, stability,
    /// Bode integral).
    pub analysis: AnalysisReport,
    /// This loop's distance to the Bode-integral limit (absent when it
    /// cannot be made; see warnings).
    pub limit: Option<LimitReport>,
    /// This loop's step responses (when the job asked for `time_response`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_response: Option<TimeResponse>,
    /// The job's requirements checked on this loop.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub requirements: Vec<RequirementResult>,
}

impl ControllerReport {
    /// C(s) rebuilt from the reported numbers as a transfer-function block
    /// (descending coefficients): `pi` (k_p s + k_i)/s; `pi_lead` and
    /// `pi_lead2` that times [(s/z + 1)/(s/p + 1)]^order; `pid`
    /// ((k_p T_f + k_d) s² + (k_p + k_i T_f) s + k_i)/((T_f s + 1) s).
    /// Errors name the field a structure needs and the report lacks.
    pub fn to_block(&self) -> Result<Block> {
        let need = |v: Option<f64>, field: &str| {
            v.ok_or_else(|| {
                Error::invalid(format!("controller.{field}"), "missing for this structure")
            })
        };
        let pi_num = Poly::new(&[self.kp, self.ki]);
        let integrator = Poly::new(&[1.0, 0.0]);
        let (num, den) = match self.structure {
            StructureKind::Pi => (pi_num, integrator),
            StructureKind::PiLead | StructureKind::PiLead2 => {
                let z = need(self.lead_zero, "lead_zero")?;
                let p = need(self.lead_pole, "lead_pole")?;
                let order = if self.structure == StructureKind::PiLead {
                    1
                } else {
                    2
                };
                let (mut num, mut den) = (pi_num, integrator);
                for _ in 0..order {
                    num = num.mul(&Poly::new(&[1.0 / z, 1.0]));
                    den = den.mul(&Poly::new(&[1.0 / p, 1.0]));
                }
                (num, den)
            }
            StructureKind::Pid => {
                let (kd, tf) = (need(self.kd, "kd")?, need(self.tf, "tf")?);
                (
                    Poly::new(&[self.kp * tf + kd, self.kp + self.ki * tf, self.ki]),
                    Poly::new(&[tf, 1.0, 0.0]),
                )
            }
        };
        Ok(Block::Tf(TransferFunction::new(
            num.coeffs(),
            den.coeffs(),
        )?))
    }
}

impl DesignReport {
    /// The designed open loop L = C·P, rebuilt from the reported controller
    /// in series with `plant` (the job's plant): what a user analyses,
    /// simulates or flies.
    pub fn open_loop(&self, plant: &OpenLoop) -> Result<OpenLoop> {
        let mut blocks = vec![self.controller.to_block()?];
        blocks.extend(plant.blocks().iter().cloned());
        OpenLoop::new(blocks)
    }
}

#[cfg(test)]
mod tests {
    use crate::analysis::{analyze, AnalysisOptions};
    use crate::design::{design, DesignProblem, StructureKind};
    use crate::lti::{Block, OpenLoop, TransferFunction};

    /// Each structure's rebuilt loop has the reported M_s: the report
    /// alone (with the plant) reproduces the design.
    #[test]
    fn the_report_rebuilds_its_loop() {
        // 20/((s − 2)(s + 20)) behind a 50 rad/s sensor lag.
        let plant = OpenLoop::new(vec![
            Block::Tf(TransferFunction::new(&[20.0], &[1.0, 18.0, -40.0]).expect("tf")),
            Block::Tf(TransferFunction::new(&[1.0], &[0.02, 1.0]).expect("tf")),
        ])
        .expect("plant");
        for kind in [
            StructureKind::Pi,
            StructureKind::PiLead,
            StructureKind::PiLead2,
            StructureKind::Pid,
        ] {
            let r = design(&DesignProblem::new(plant.clone(), kind, 20.0, 1.0)).expect("designs");
            let l = r.open_loop(&plant).expect("rebuilds");
            let a = analyze(&l, &AnalysisOptions::default()).expect("analyses");
            assert!(a.closed_loop_stable, "{kind:?}");
            assert!(
                (a.ms - r.ms).abs() <= 1e-6 * r.ms,
                "{kind:?}: {} vs {}",
                a.ms,
                r.ms
            );
        }
        let mut r = design(&DesignProblem::new(
            plant.clone(),
            StructureKind::PiLead,
            6.5,
            1.0,
        ))
        .expect("designs");
        r.controller.lead_pole = None;
        let e = r.open_loop(&plant).expect_err("incomplete report");
        assert!(e.to_string().contains("controller.lead_pole"), "{e}");
    }
}

//! `waterbed envelope FILE.json` and `waterbed sweep FILE.json`: many flight
//! conditions at once, and the trade-off curve of one plant.
//!
//! Envelope input (unknown fields are rejected):
//! `{"cases": [{"name"?: "..", "plant": {"blocks": [...]}, "controller"?: {"blocks": [...]}}, ...],
//!   "limits"?: {...as in the design job...}, "design"?: {...as in the design job...},
//!   "workers"?: n}`
//! A case with a `controller` is analysed with it; the others are designed
//! with `limits` and `design` (then both are required). Output: one result
//! per case in index order and the point-cloud fit of (p_u, M_s) over the
//! stable cases (Grauer's Figs. 7 and 10).
//!
//! Sweep input: a design job plus `"sweep": {"variable": "omega_1" |
//! "bandwidth_cap", "values": [..]}`. Output: one design per value beside
//! Stein's estimate and the floor (Fig. 4(b) with real designs).

use serde::{Deserialize, Serialize};

use super::design::{design_problem, DesignLimitsSpec, DesignSection};
use crate::design::sweep::validate_values;
use crate::design::{
    run_envelope, sweep, DesignProblem, EnvelopeCase, EnvelopeOutcome, RunControl, SweepPoint,
    SweepVariable, MAX_ENVELOPE_CASES,
};
use crate::lti::{LoopSpec, OpenLoop};
use crate::Error;

/// One flight condition of the envelope job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseSpec {
    #[serde(default)]
    pub name: Option<String>,
    pub plant: LoopSpec,
    #[serde(default)]
    pub controller: Option<LoopSpec>,
}

/// The envelope job file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvelopeJob {
    pub cases: Vec<CaseSpec>,
    #[serde(default)]
    pub limits: Option<DesignLimitsSpec>,
    #[serde(default)]
    pub design: Option<DesignSection>,
    /// Worker threads (default: the machine's cores).
    #[serde(default)]
    pub workers: Option<usize>,
}

/// The machine's cores (at least 1).
pub fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

impl EnvelopeJob {
    /// The validated cases and the design template (from the first case's
    /// plant; each case replaces it). Errors name `cases[i]...`.
    pub fn to_domain(
        &self,
    ) -> Result<(Vec<EnvelopeCase>, Option<crate::design::DesignProblem>), Error> {
        if self.cases.is_empty() {
            return Err(Error::invalid(
                "cases",
                "give at least one flight condition",
            ));
        }
        if self.cases.len() > MAX_ENVELOPE_CASES {
            return Err(Error::invalid(
                "cases",
                format!(
                    "{} cases; the limit is {MAX_ENVELOPE_CASES}",
                    self.cases.len()
                ),
            ));
        }
        let mut cases = Vec::with_capacity(self.cases.len());
        for (i, c) in self.cases.iter().enumerate() {
            let plant = c.plant.to_open_loop(&format!("cases[{i}].plant"))?;
            let controller = match &c.controller {
                Some(k) => Some(k.to_open_loop(&format!("cases[{i}].controller"))?),
                None => None,
            };
            cases.push(EnvelopeCase {
                name: c.name.clone().unwrap_or_else(|| format!("case[{i}]")),
                plant,
                controller,
            });
        }
        let template = match (&self.limits, &self.design) {
            (Some(l), Some(d)) => Some(design_problem(cases[0].plant.clone(), l, d)?),
            (None, Some(_)) => {
                return Err(Error::invalid(
                    "limits",
                    "is required with `design` (the bandwidth cap at least)",
                ))
            }
            (Some(_), None) => {
                return Err(Error::invalid("design", "is required with `limits`"));
            }
            (None, None) => None,
        };
        if template.is_none() {
            if let Some(i) = cases.iter().position(|c| c.controller.is_none()) {
                return Err(Error::invalid(
                    format!("cases[{i}].controller"),
                    "is absent and no `design` section was given: give a controller to analyse or `limits` and `design` to design one",
                ));
            }
        }
        if self.workers == Some(0) {
            return Err(Error::invalid("workers", "must be at least 1"));
        }
        Ok((cases, template))
    }
}

/// Runs the envelope job (all cores unless `workers` says otherwise).
pub fn run_envelope_job(job: &EnvelopeJob, control: &RunControl) -> Result<EnvelopeOutcome, Error> {
    let (cases, template) = job.to_domain()?;
    let workers = job.workers.unwrap_or_else(default_workers);
    run_envelope(&cases, template.as_ref(), workers, control, |_| {})
}

/// `sweep` of the sweep job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSection {
    #[serde(default = "default_variable")]
    pub variable: SweepVariableSpec,
    pub values: Vec<f64>,
}

/// The swept quantity in JSON.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SweepVariableSpec {
    Omega1,
    BandwidthCap,
}

fn default_variable() -> SweepVariableSpec {
    SweepVariableSpec::Omega1
}

impl From<SweepVariableSpec> for SweepVariable {
    fn from(v: SweepVariableSpec) -> Self {
        match v {
            SweepVariableSpec::Omega1 => SweepVariable::Omega1,
            SweepVariableSpec::BandwidthCap => SweepVariable::BandwidthCap,
        }
    }
}

/// The sweep job file: a design job and the values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepJob {
    pub plant: LoopSpec,
    pub limits: DesignLimitsSpec,
    pub design: DesignSection,
    pub sweep: SweepSection,
}

impl SweepJob {
    /// The validated base problem, variable and values (errors name
    /// `sweep.values[i]`, `design.…`, `limits.…`).
    pub fn to_domain(&self) -> Result<(DesignProblem, SweepVariable, Vec<f64>), Error> {
        let plant: OpenLoop = self.plant.to_open_loop("plant")?;
        let base = design_problem(plant, &self.limits, &self.design)?;
        let variable: SweepVariable = self.sweep.variable.into();
        validate_values(variable, &self.sweep.values).map_err(|e| e.within("sweep"))?;
        base.validate()?;
        Ok((base, variable, self.sweep.values.clone()))
    }
}

/// Runs the sweep job, calling `on_point` as each design finishes.
pub fn run_sweep_job(
    job: &SweepJob,
    control: &RunControl,
    on_point: impl FnMut(&SweepPoint),
) -> Result<Vec<SweepPoint>, Error> {
    let (base, variable, values) = job.to_domain()?;
    sweep(&base, variable, &values, control, on_point)
}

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
use crate::analysis::requirements::{check_requirements, clears, Requirements};
use crate::analysis::time_response::TimeResponseSpec;
use crate::design::schedule::{check_variables, GainSchedule, LeadRegions};
use crate::design::scheduled::run_scheduled_envelope;
use crate::design::sweep::validate_values;
use crate::design::{
    run_envelope, sweep, CaseInput, CaseResult, DesignProblem, EnvelopeCase, EnvelopeOutcome,
    InvalidCase, RunControl, SweepPoint, SweepVariable, MAX_ENVELOPE_CASES, MAX_ENVELOPE_WORKERS,
};
use crate::lti::{LoopSpec, OpenLoop};
use crate::Error;

/// `schedule` of a scheduled envelope job: the gain law's basis. Either
/// `polynomial_degree` (with `variables`) or `breakpoints` (one list per
/// variable; `variables` gives their order, else the names' order).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleSpec {
    /// The scheduling variables (e.g. `["qbar", "mach"]`).
    #[serde(default)]
    pub variables: Vec<String>,
    /// Total degree of a polynomial law.
    #[serde(default)]
    pub polynomial_degree: Option<usize>,
    /// Breakpoints of a piecewise-linear table, per variable.
    #[serde(default)]
    pub breakpoints: Option<std::collections::BTreeMap<String, Vec<f64>>>,
    /// The lead fixed per region instead of shared: interior boundaries
    /// per scheduling variable (e.g. `{"mach": [1.0]}`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lead_regions: Option<std::collections::BTreeMap<String, Vec<f64>>>,
    /// Smooth a table (breakpoints): the smoothest table whose worst M_s
    /// is within `ms_tolerance` of the optimum's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smoothness: Option<SmoothnessSpec>,
}

/// `schedule.smoothness`: how much worst M_s a smoother table may cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SmoothnessSpec {
    /// Relative rise ε of the worst M_s bound allowed, in [0, 0.5]
    /// (default 0.01: 1 %).
    #[serde(default = "default_smoothness_tolerance")]
    pub ms_tolerance: f64,
}

/// Default of [`SmoothnessSpec::ms_tolerance`]: 1 %.
pub const DEFAULT_SMOOTHNESS_TOLERANCE: f64 = 0.01;

fn default_smoothness_tolerance() -> f64 {
    DEFAULT_SMOOTHNESS_TOLERANCE
}

/// One flight condition of the envelope job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseSpec {
    /// Free text; `case[i]` when absent.
    #[serde(default)]
    pub name: Option<String>,
    /// Everything in the loop except the controller.
    pub plant: LoopSpec,
    /// The case's own controller: the case is analysed with it instead of designed.
    #[serde(default)]
    pub controller: Option<LoopSpec>,
    /// The case's scheduling variables (a scheduled job needs every
    /// variable of its `schedule`), e.g. `{"qbar": 310.0, "mach": 0.9}`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<std::collections::BTreeMap<String, f64>>,
    /// Why the case could not be read (a block of unknown type, a field of
    /// the wrong type), naming the field: the case reports this error and
    /// costs no other case. Set by the readers of JSON and of requests;
    /// never part of the JSON itself.
    #[serde(skip)]
    pub unreadable: Option<Unreadable>,
}

/// A case that did not read: the error naming its field, and whether the
/// case was to be designed (it gave no `controller`).
#[derive(Debug, Clone, PartialEq)]
pub struct Unreadable {
    /// The error, naming `cases[i]…`.
    pub error: Error,
    /// The case gave no controller of its own.
    pub designed: bool,
}

impl CaseSpec {
    /// Case `i` of an envelope job from its JSON: the case, or, when it
    /// does not read, a case carrying the error (its name and `schedule`
    /// kept where they read, so that the case is still named and placed).
    pub fn from_json(i: usize, v: serde_json::Value) -> CaseSpec {
        match serde_json::from_value::<CaseSpec>(v.clone()) {
            Ok(case) => case,
            Err(e) => CaseSpec {
                name: v.get("name").and_then(|n| n.as_str()).map(str::to_string),
                plant: LoopSpec { blocks: Vec::new() },
                controller: None,
                schedule: v
                    .get("schedule")
                    .and_then(|s| serde_json::from_value(s.clone()).ok()),
                unreadable: Some(Unreadable {
                    error: unreadable_field(i, &v, &e),
                    designed: v.is_object() && v.get("controller").is_none(),
                }),
            },
        }
    }

    /// Whether the case read and is to be designed (it has no controller
    /// of its own). A case that did not read reports its own error.
    fn designed(&self) -> bool {
        self.unreadable.is_none() && self.controller.is_none()
    }
}

/// The error of case `i` that did not read (`e` the reader's message),
/// naming the innermost field it can: `cases[i].plant.blocks[j]`,
/// `cases[i].controller`, `cases[i].schedule`, else `cases[i]`.
fn unreadable_field(i: usize, v: &serde_json::Value, e: &serde_json::Error) -> Error {
    for key in ["plant", "controller"] {
        let Some(l) = v.get(key) else { continue };
        let blocks = l.get("blocks").and_then(|b| b.as_array());
        for (j, b) in blocks.into_iter().flatten().enumerate() {
            if b.as_object().is_some_and(|o| o.is_empty()) {
                return Error::invalid(
                    format!("cases[{i}].{key}.blocks[{j}]"),
                    "no block kind set (one of tf, zpk, ss, delay, short_period)",
                );
            }
            if let Err(e) = serde_json::from_value::<crate::lti::BlockSpec>(b.clone()) {
                return Error::invalid(format!("cases[{i}].{key}.blocks[{j}]"), e.to_string());
            }
        }
        if let Err(e) = serde_json::from_value::<LoopSpec>(l.clone()) {
            return Error::invalid(format!("cases[{i}].{key}"), e.to_string());
        }
    }
    if let Some(s) = v.get("schedule") {
        if let Err(e) = serde_json::from_value::<std::collections::BTreeMap<String, f64>>(s.clone())
        {
            return Error::invalid(format!("cases[{i}].schedule"), e.to_string());
        }
    }
    Error::invalid(format!("cases[{i}]"), e.to_string())
}

/// `cases` of an envelope job, each read on its own
/// ([`CaseSpec::from_json`]): a case that does not read costs that case
/// only. Anything but a list is an error of the job.
fn read_cases<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<CaseSpec>, D::Error> {
    let raw = Vec::<serde_json::Value>::deserialize(d)?;
    Ok(raw
        .into_iter()
        .enumerate()
        .map(|(i, v)| CaseSpec::from_json(i, v))
        .collect())
}

/// The envelope job file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvelopeJob {
    /// The flight conditions (1 to 10 000); a case that does not read is
    /// a result with its error, not a failure of the job.
    #[serde(deserialize_with = "read_cases")]
    pub cases: Vec<CaseSpec>,
    /// Bandwidth cap and hardware limits of the designed cases.
    #[serde(default)]
    pub limits: Option<DesignLimitsSpec>,
    /// Design settings of the cases without a controller.
    #[serde(default)]
    pub design: Option<DesignSection>,
    /// Worker threads (default: the machine's cores).
    #[serde(default)]
    pub workers: Option<usize>,
    /// Design one gain law over all cases instead of one controller per
    /// case (then every case is designed and carries its `schedule` values).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<ScheduleSpec>,
    /// Design one controller for all cases (robust mode): the multi-model
    /// design over the cases' plants, reported as a law of degree 0 over
    /// no scheduling variable (the cases need no `schedule` values).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub robust: bool,
    /// Clearance requirements checked on every case's loop (gain margin
    /// ±6 dB and phase margin 45° by default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub requirements: Option<Requirements>,
    /// Each case's closed-loop step responses (`{t_final, dt?,
    /// max_error?}`), with the case's own or designed controller.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_response: Option<TimeResponseSpec>,
}

/// Most samples (cases × samples per response) the time responses of one
/// envelope may hold: each sample keeps six numbers, so about 100 MB.
pub const MAX_ENVELOPE_TIME_SAMPLES: usize = 2_000_000;

/// The machine's cores (at least 1).
pub fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

impl EnvelopeJob {
    /// The cases (each with its models, or the error that names its bad
    /// field, `cases[i].plant…`: an invalid case is a result with `error`
    /// set, not a failure of the job) and the design template (on the
    /// first valid case's plant; each case replaces it). Errors name the
    /// job-level fields.
    pub fn to_domain(
        &self,
    ) -> Result<(Vec<CaseInput>, Option<crate::design::DesignProblem>), Error> {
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
        if let Some(w) = self.workers {
            if !(1..=MAX_ENVELOPE_WORKERS).contains(&w) {
                return Err(Error::invalid(
                    "workers",
                    format!("is {w}; give 1 to {MAX_ENVELOPE_WORKERS} threads"),
                ));
            }
        }
        if self.design.is_none() {
            if let Some(i) = self.cases.iter().position(CaseSpec::designed) {
                return Err(Error::invalid(
                    format!("cases[{i}].controller"),
                    "is absent and no `design` section was given: give a controller to analyse or `limits` and `design` to design one",
                ));
            }
        }
        let cases: Vec<CaseInput> = self
            .cases
            .iter()
            .enumerate()
            .map(|(i, c)| c.to_domain(i))
            .collect();
        let template = match (&self.limits, &self.design) {
            (Some(l), Some(d)) => match cases.iter().find_map(|c| c.as_ref().ok()) {
                Some(first) => Some(design_problem(first.plant.clone(), l, d)?),
                // Every case is invalid: each reports its own error.
                None => None,
            },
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
        Ok((cases, template))
    }
}

impl CaseSpec {
    /// The case's models; errors name `cases[i].plant…` or
    /// `cases[i].controller…`.
    fn to_domain(&self, i: usize) -> CaseInput {
        let name = self.name.clone().unwrap_or_else(|| format!("case[{i}]"));
        if let Some(u) = &self.unreadable {
            return Err(InvalidCase {
                name,
                designed: u.designed,
                error: u.error.clone(),
            });
        }
        let built = self
            .plant
            .to_open_loop(&format!("cases[{i}].plant"))
            .and_then(|plant| {
                let controller = match &self.controller {
                    Some(k) => Some(k.to_open_loop(&format!("cases[{i}].controller"))?),
                    None => None,
                };
                Ok((plant, controller))
            });
        match built {
            Ok((plant, controller)) => Ok(EnvelopeCase {
                name,
                plant,
                controller,
            }),
            Err(error) => Err(InvalidCase {
                name,
                designed: self.controller.is_none(),
                error,
            }),
        }
    }
}

/// Runs the envelope job (all cores unless `workers` says otherwise).
///
/// ```
/// use waterbed::design::RunControl;
/// use waterbed::job::{run_envelope_job, synthetic_envelope};
///
/// // Three synthetic X-59-sized conditions, p_u from 1 to 3 rad/s, each designed.
/// let out = run_envelope_job(&synthetic_envelope(3, 1.0, 3.0)?, &RunControl::new())?;
/// assert_eq!(out.cases.len(), 3);
/// assert!(out.cases.iter().all(|c| c.closed_loop_stable == Some(true)));
/// # Ok::<(), waterbed::Error>(())
/// ```
pub fn run_envelope_job(job: &EnvelopeJob, control: &RunControl) -> Result<EnvelopeOutcome, Error> {
    run_envelope_job_with(job, control, |_| {})
}

/// [`run_envelope_job`], calling `on_case` as each case finishes (from the
/// worker that ran it, in any order): for progress and streaming. See
/// [`run_prepared`] for what `control`'s progress hook reports.
pub fn run_envelope_job_with(
    job: &EnvelopeJob,
    control: &RunControl,
    on_case: impl Fn(&CaseResult) + Sync,
) -> Result<EnvelopeOutcome, Error> {
    let prepared = job.prepare()?;
    run_prepared(&prepared, job.worker_count(), control, on_case)
}

impl EnvelopeJob {
    /// The job's `workers`, else the machine's cores (at most
    /// [`MAX_ENVELOPE_WORKERS`]).
    pub fn worker_count(&self) -> usize {
        self.workers
            .unwrap_or_else(|| default_workers().min(MAX_ENVELOPE_WORKERS))
    }
}

/// A validated envelope job, ready to run: the cases, the design template
/// and, for a scheduled job, the law and each case's scheduling point.
#[derive(Debug, Clone)]
pub struct PreparedEnvelope {
    /// The cases (each with its models, or the error naming its field).
    pub cases: Vec<CaseInput>,
    /// The design template of the designed cases.
    pub template: Option<DesignProblem>,
    /// The gain law and the cases' scheduling points (scheduled jobs).
    pub law: Option<(GainSchedule, Vec<Vec<f64>>)>,
    /// The clearance requirements checked on every case.
    pub requirements: Option<Requirements>,
    /// The step responses simulated for every case's loop.
    pub time_response: Option<TimeResponseSpec>,
}

impl PreparedEnvelope {
    /// Whether the job has a `gains` figure: a law over at least one
    /// scheduling variable (a robust job's one controller has none).
    pub fn draws_gains(&self) -> bool {
        self.law
            .as_ref()
            .is_some_and(|(l, _)| !l.variables.is_empty())
    }

    /// Checks `variable` for the `gains` figure (the variable its gains are
    /// drawn over; None: the law's first): a scheduling variable of the
    /// job's law. Errors name `gains_over`.
    pub fn check_gains_variable(&self, variable: Option<&str>) -> Result<(), Error> {
        let Some(v) = variable else {
            return Ok(());
        };
        match &self.law {
            Some((law, _)) if law.variables.iter().any(|n| n == v) => Ok(()),
            Some((law, _)) => Err(Error::invalid(
                "gains_over",
                format!(
                    "{v:?} is not a scheduling variable of the job ({})",
                    law.variables.join(", ")
                ),
            )),
            None => Err(Error::invalid(
                "gains_over",
                format!("is {v:?}, but the job has no `schedule`, so no gains figure"),
            )),
        }
    }
}

impl EnvelopeJob {
    /// Validates the job and builds its models (CPU work: the front ends
    /// run it once, before any case). Errors name the job-level fields.
    pub fn prepare(&self) -> Result<PreparedEnvelope, Error> {
        let (cases, template) = self.to_domain()?;
        let law =
            match (&self.schedule, self.robust) {
                (Some(_), true) => return Err(Error::invalid(
                    "robust",
                    "give either `robust` (one controller for all cases) or a `schedule`, not both",
                )),
                (Some(spec), false) => Some(self.schedule_law(spec)?),
                (None, true) => Some(self.robust_law()?),
                (None, false) => None,
            };
        if let (Some(_), Some(t)) = (&law, &template) {
            t.validate_settings()?;
        }
        if let Some(r) = &self.requirements {
            r.validate()?;
        }
        if let Some(t) = &self.time_response {
            check_envelope_time_response(t, self.cases.len())?;
        }
        Ok(PreparedEnvelope {
            cases,
            template,
            law,
            requirements: self.requirements,
            time_response: self.time_response,
        })
    }
}

/// An envelope's `time_response`: a valid grid, no `controller_blocks`
/// (each case's controller is its own or the designed one), and at most
/// [`MAX_ENVELOPE_TIME_SAMPLES`] samples over all `cases`. Errors name
/// `time_response.<field>`.
fn check_envelope_time_response(t: &TimeResponseSpec, cases: usize) -> Result<(), Error> {
    let (_, steps) = t.grid()?;
    if t.controller_blocks.is_some() {
        return Err(Error::invalid(
            "time_response.controller_blocks",
            "an envelope case's controller is its own `controller` or the designed one; remove controller_blocks",
        ));
    }
    let total = cases.saturating_mul(steps + 1);
    if total > MAX_ENVELOPE_TIME_SAMPLES {
        return Err(Error::invalid(
            "time_response.dt",
            format!(
                "{cases} cases × {} samples = {total} samples; an envelope's responses hold at most {MAX_ENVELOPE_TIME_SAMPLES} (raise dt or shorten t_final)",
                steps + 1
            ),
        ));
    }
    Ok(())
}

/// The job's per-case sections added to case `c`: its requirements and its
/// step responses (or a warning saying why there are none).
fn add_case_sections(p: &PreparedEnvelope, c: &mut CaseResult) {
    if let Some(req) = &p.requirements {
        c.requirements = c
            .margins()
            .map(|m| check_requirements(req, &m))
            .unwrap_or_default();
    }
    let (Some(spec), Some(Ok(case))) = (&p.time_response, p.cases.get(c.index)) else {
        return;
    };
    // No loop (invalid models, no stabilizing controller): nothing to simulate.
    if c.closed_loop_stable.is_none() {
        return;
    }
    let controller: Vec<crate::lti::Block> = match (&c.controller, &case.controller) {
        (Some(designed), _) => match designed.to_block() {
            Ok(b) => vec![b],
            Err(e) => {
                c.warnings.push(format!("time_response not computed: {e}"));
                return;
            }
        },
        (None, Some(own)) => own.blocks().to_vec(),
        (None, None) => return,
    };
    let stable = c.closed_loop_stable == Some(true);
    c.time_response = super::response::respond_or_warn(
        Some(&controller),
        case.plant.blocks(),
        spec,
        stable,
        &mut c.warnings,
    );
}

/// Runs a prepared envelope on `workers` threads (a scheduled one designs
/// its one law), calling `on_case` as each case's result is known.
/// `control`'s progress hook reports the outer iterations of a scheduled
/// law's design (before any case); independent cases report per case only.
pub fn run_prepared(
    p: &PreparedEnvelope,
    workers: usize,
    control: &RunControl,
    on_case: impl Fn(&CaseResult) + Sync,
) -> Result<EnvelopeOutcome, Error> {
    if p.requirements.is_none() && p.time_response.is_none() {
        return run_law_or_cases(p, workers, control, on_case);
    }
    // Each case's sections before anyone sees it (computed once: a step
    // response is the case's dearest part), then the cases that fail
    // clearance.
    let finished = std::sync::Mutex::new(std::collections::HashMap::new());
    let finish = |c: &CaseResult| {
        let mut c = c.clone();
        add_case_sections(p, &mut c);
        c
    };
    let mut out = run_law_or_cases(p, workers, control, |c| {
        let done = finish(c);
        on_case(&done);
        if let Ok(mut m) = finished.lock() {
            m.insert(done.index, done);
        }
    })?;
    let mut finished = finished.into_inner().unwrap_or_default();
    for c in &mut out.cases {
        *c = finished.remove(&c.index).unwrap_or_else(|| finish(c));
    }
    if p.requirements.is_some() {
        out.clearance_failed = out
            .cases
            .iter()
            .filter(|c| c.requirements.is_empty() || !clears(&c.requirements))
            .map(|c| c.index)
            .collect();
    }
    Ok(out)
}

/// [`run_prepared`] without the requirements.
fn run_law_or_cases(
    p: &PreparedEnvelope,
    workers: usize,
    control: &RunControl,
    on_case: impl Fn(&CaseResult) + Sync,
) -> Result<EnvelopeOutcome, Error> {
    match &p.law {
        Some((schedule, points)) => {
            let template = p.template.as_ref().ok_or_else(|| {
                Error::invalid(
                    "cases",
                    "no case has valid models: a scheduled law needs at least one",
                )
            })?;
            run_scheduled_envelope(
                &p.cases,
                points,
                template,
                schedule.clone(),
                control,
                on_case,
            )
        }
        None => run_envelope(&p.cases, p.template.as_ref(), workers, control, on_case),
    }
}

/// Each case of a prepared envelope designed on its own with the same
/// template, exactly as the job without its `schedule` would run: the
/// per-case optima a scheduled law is compared with (the `gains` figure).
/// `workers` threads; `on_case` sees each result as it finishes. Errors as
/// [`run_envelope`]'s (no designed case, interrupts).
pub fn run_independent(
    p: &PreparedEnvelope,
    workers: usize,
    control: &RunControl,
    on_case: impl Fn(&CaseResult) + Sync,
) -> Result<EnvelopeOutcome, Error> {
    run_envelope(&p.cases, p.template.as_ref(), workers, control, on_case)
}

impl EnvelopeJob {
    /// The gain law of a scheduled job and each case's scheduling point (in
    /// the law's variable order). Errors name `schedule…` and
    /// `cases[i].schedule…` (a value missing, a case with its own
    /// controller); the law's own fields are checked first, so that a bad
    /// variable name is reported as itself, not as a value every case lacks.
    pub fn schedule_law(
        &self,
        spec: &ScheduleSpec,
    ) -> Result<(GainSchedule, Vec<Vec<f64>>), Error> {
        if self.design.is_none() {
            return Err(Error::invalid("design", "is required with `schedule`"));
        }
        let variables: Vec<String> = match (&spec.breakpoints, spec.variables.is_empty()) {
            (Some(b), true) => b.keys().cloned().collect(),
            _ => spec.variables.clone(),
        };
        check_variables(&variables)?;
        let law = match (spec.polynomial_degree, &spec.breakpoints) {
            (Some(d), None) => GainSchedule::polynomial(variables.clone(), d, Vec::new())?,
            (None, Some(b)) => {
                let lists = breakpoint_lists(&variables, b)?;
                GainSchedule::piecewise_linear(variables.clone(), lists, Vec::new())?
            }
            _ => {
                return Err(Error::invalid(
                    "schedule",
                    "give either polynomial_degree (with variables) or breakpoints",
                ))
            }
        };
        let law = match &spec.lead_regions {
            Some(b) => {
                let regions = LeadRegions::new(&variables, b)?;
                self.check_structure_has_lead()?;
                law.with_lead_regions(regions)
            }
            None => law,
        };
        let law = match &spec.smoothness {
            Some(sm) => law.with_smoothness(sm.ms_tolerance)?,
            None => law,
        };
        let points = self.schedule_points(&variables)?;
        let read: Vec<Vec<f64>> = points
            .iter()
            .zip(&self.cases)
            .filter(|(_, c)| c.unreadable.is_none())
            .map(|(p, _)| p.clone())
            .collect();
        Ok((law.with_points(read), points))
    }

    /// A law with its lead fixed per region needs a structure with a lead
    /// (`design` is present: checked before).
    fn check_structure_has_lead(&self) -> Result<(), Error> {
        use crate::design::StructureKind;
        match self.design.as_ref().map(|d| d.controller.structure) {
            Some(StructureKind::PiLead | StructureKind::PiLead2) | None => Ok(()),
            Some(_) => Err(Error::invalid(
                "schedule.lead_regions",
                "design.controller.structure has no lead to fix per region (pi and pid have none); use pi_lead or pi_lead2",
            )),
        }
    }

    /// The law of robust mode: one constant controller for every case
    /// ([`GainSchedule::one_controller`]). Errors name `design` and the cases
    /// with their own controller.
    fn robust_law(&self) -> Result<(GainSchedule, Vec<Vec<f64>>), Error> {
        if self.design.is_none() {
            return Err(Error::invalid("design", "is required with `robust`"));
        }
        let points = self.schedule_points(&[])?;
        let readable = self.cases.iter().filter(|c| c.unreadable.is_none()).count();
        Ok((GainSchedule::one_controller(readable), points))
    }

    /// Each case's values of `variables` (none for a robust job, whose
    /// cases need no `schedule`); errors name the case. A case
    /// that did not read is reported with its own error and not designed:
    /// its point is whatever of it read (zero elsewhere), and unused.
    fn schedule_points(&self, variables: &[String]) -> Result<Vec<Vec<f64>>, Error> {
        self.cases
            .iter()
            .enumerate()
            .map(|(i, c)| {
                if c.unreadable.is_some() {
                    let values = c.schedule.clone().unwrap_or_default();
                    return Ok(variables
                        .iter()
                        .map(|v| values.get(v).copied().filter(|x| x.is_finite()).unwrap_or(0.0))
                        .collect());
                }
                if c.controller.is_some() {
                    return Err(Error::invalid(
                        format!("cases[{i}].controller"),
                        "a scheduled or robust envelope designs one law for every case; remove the case's own controller",
                    ));
                }
                if variables.is_empty() {
                    return Ok(Vec::new());
                }
                let values = c.schedule.as_ref().ok_or_else(|| {
                    Error::invalid(
                        format!("cases[{i}].schedule"),
                        format!("is missing; a scheduled job needs the case's {variables:?}"),
                    )
                })?;
                variables
                    .iter()
                    .map(|v| match values.get(v) {
                        Some(x) if x.is_finite() => Ok(*x),
                        Some(x) => Err(Error::invalid(
                            format!("cases[{i}].schedule.{v}"),
                            format!("is {x}; must be finite"),
                        )),
                        None => Err(Error::invalid(
                            format!("cases[{i}].schedule.{v}"),
                            "is missing",
                        )),
                    })
                    .collect()
            })
            .collect()
    }
}

/// The breakpoints of each of `variables`, in their order; errors name
/// `schedule.breakpoints…` (a variable without breakpoints, or
/// breakpoints of a variable the law does not have).
fn breakpoint_lists(
    variables: &[String],
    b: &std::collections::BTreeMap<String, Vec<f64>>,
) -> Result<Vec<Vec<f64>>, Error> {
    let lists = variables
        .iter()
        .map(|v| {
            b.get(v).cloned().ok_or_else(|| {
                Error::invalid(
                    format!("schedule.breakpoints.{v}"),
                    "is missing: give breakpoints for every variable",
                )
            })
        })
        .collect::<Result<Vec<_>, Error>>()?;
    if b.len() != variables.len() {
        return Err(Error::invalid(
            "schedule.breakpoints",
            format!(
                "names {} variables; schedule.variables names {}",
                b.len(),
                variables.len()
            ),
        ));
    }
    Ok(lists)
}

/// `sweep` of the sweep job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSection {
    /// What is swept (default `omega_1`).
    #[serde(default = "default_variable")]
    pub variable: SweepVariableSpec,
    /// The values, rad/s (1 to 1000, positive and finite).
    pub values: Vec<f64>,
}

/// The swept quantity in JSON: `omega_1` (as the design job spells Ω₁;
/// `omega1` is accepted too) or `bandwidth_cap`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SweepVariableSpec {
    /// Ω₁, rad/s.
    #[serde(rename = "omega_1", alias = "omega1", alias = "SWEEP_VARIABLE_OMEGA_1")]
    Omega1,
    /// The bandwidth cap ω_c, rad/s.
    #[serde(alias = "SWEEP_VARIABLE_BANDWIDTH_CAP")]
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
    /// Everything in the loop except the controller.
    pub plant: LoopSpec,
    /// Bandwidth cap and hardware limits.
    pub limits: DesignLimitsSpec,
    /// Controller, objective, Ω₁ and optimizer (the swept field is replaced).
    pub design: DesignSection,
    /// The variable and its values.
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

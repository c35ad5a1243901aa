//! Proto ↔ domain conversion at the edge of the service. Requests become the
//! CLI's job types (so both front ends share one validation path); reports
//! become proto messages. Missing required messages and unset `oneof`s are
//! `InvalidInput` errors naming the proto field path.

use serde::Serialize;

use super::pb;
use crate::analysis::requirements::{RequirementResult, Requirements};
use crate::analysis::time_response::{DisturbanceResponse, TimeResponse, TimeResponseSpec};
use crate::analysis::{
    AnalysisReport, BodeIntegral, GainMargin, GuaranteedMargins, MarginSide, PhaseMargin,
    StabilityMethod,
};
use crate::design::{
    CaseMode, CaseResult, ConstraintReport, ControllerReport, DesignReport, EnvelopeOutcome,
    GainBounds, Objective, OuterMethod, Progress, StructuralModeBound, StructureKind, SweepPoint,
    Totals,
};
use crate::error::{Error, Result};
use crate::job::digital::{ControllerDiscretization, Implementation};
use crate::job::{
    AnalyzeJob, AnalyzeLimits, AnalyzeOutput, BenchJob, BenchOutcome, BenchRun, CaseSpec,
    DesignJob, DesignLimitsSpec, DesignSection, EnvelopeJob, FitCloudJob, FitPrototypeJob,
    FitPrototypeOutput, GridSpec, PerformanceProfile, ProblemScore, ScheduleSpec, SteinJob,
    SteinOutput, SweepJob, SweepSection, SweepVariableSpec, Unreadable,
};
use crate::limits::{
    CloudFit, CloudLine, CloudPoint, IdealFit, LimitReport, RealizableFit, SensitivityFloor,
    SteinTerms,
};
use crate::lti::{BlockSpec, C2dMethod, C2dSpec, LoopSpec, OutputSpec, ShortPeriodSpec};

fn missing(field: &str) -> Error {
    Error::invalid(field, "missing")
}

/// An enum field holding a number the proto does not define.
fn unknown_value(field: &str, v: i32) -> Error {
    Error::invalid(field, format!("unknown value {v}"))
}

/// The JSON name of a serde unit enum (`"nyquist"`, `"hardware"`, ...).
fn json_name<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// A count as the proto's uint32 (so protobuf's JSON mapping writes it as a
/// number, not a string), saturating: every count here is far below 2³².
fn count<T: TryInto<u32>>(n: T) -> u32 {
    n.try_into().unwrap_or(u32::MAX)
}

fn complex(z: &[f64; 2]) -> pb::Complex {
    pb::Complex { re: z[0], im: z[1] }
}

fn rows(m: &[pb::Row]) -> Vec<Vec<f64>> {
    m.iter().map(|r| r.values.clone()).collect()
}

// ---------------------------------------------------------------- requests

/// One proto block as a [`BlockSpec`]; `path` is its field path. Errors:
/// `path` when no kind is set, `path.short_period.output` for an unknown
/// output.
pub fn block_spec(b: &pb::Block, path: &str) -> Result<BlockSpec> {
    use pb::block::Kind;
    Ok(match &b.kind {
        None => {
            return Err(Error::invalid(
                path,
                "no block kind set (one of tf, zpk, ss, delay, short_period, dtf, dss, c2d)",
            ))
        }
        Some(Kind::Tf(tf)) => BlockSpec::Tf {
            num: tf.num.clone(),
            den: tf.den.clone(),
        },
        Some(Kind::Zpk(z)) => BlockSpec::Zpk {
            zeros: z.zeros.iter().map(|c| [c.re, c.im]).collect(),
            poles: z.poles.iter().map(|c| [c.re, c.im]).collect(),
            gain: z.gain,
        },
        Some(Kind::Ss(ss)) => BlockSpec::Ss {
            a: rows(&ss.a),
            b: rows(&ss.b),
            c: rows(&ss.c),
            d: rows(&ss.d),
        },
        Some(Kind::Delay(t)) => BlockSpec::Delay(*t),
        Some(Kind::Dtf(tf)) => BlockSpec::Dtf {
            num: tf.num.clone(),
            den: tf.den.clone(),
            dt: tf.dt,
        },
        Some(Kind::Dss(ss)) => BlockSpec::Dss {
            a: rows(&ss.a),
            b: rows(&ss.b),
            c: rows(&ss.c),
            d: rows(&ss.d),
            dt: ss.dt,
        },
        Some(Kind::C2d(c)) => BlockSpec::C2d(C2dSpec {
            dt: c.dt,
            method: match pb::C2dMethod::try_from(c.method) {
                Ok(pb::C2dMethod::Unspecified | pb::C2dMethod::Zoh) => C2dMethod::Zoh,
                Ok(pb::C2dMethod::Tustin) => C2dMethod::Tustin,
                Err(_) => {
                    return Err(Error::invalid(
                        format!("{path}.c2d.method"),
                        format!("unknown value {}", c.method),
                    ))
                }
            },
            prewarp: c.prewarp,
            blocks: c
                .blocks
                .iter()
                .enumerate()
                .map(|(i, b)| block_spec(b, &format!("{path}.c2d.blocks[{i}]")))
                .collect::<Result<Vec<_>>>()?,
        }),
        Some(Kind::ShortPeriod(sp)) => BlockSpec::ShortPeriod(ShortPeriodSpec {
            z_alpha: sp.z_alpha,
            z_q: sp.z_q,
            m_alpha: sp.m_alpha,
            m_q: sp.m_q,
            z_delta: sp.z_delta,
            m_delta: sp.m_delta,
            output: match pb::PitchOutput::try_from(sp.output) {
                Ok(pb::PitchOutput::Unspecified | pb::PitchOutput::Q) => OutputSpec::Q,
                Ok(pb::PitchOutput::Alpha) => OutputSpec::Alpha,
                Err(_) => {
                    return Err(Error::invalid(
                        format!("{path}.short_period.output"),
                        format!("unknown value {}", sp.output),
                    ))
                }
            },
        }),
    })
}

/// `loop` (or `plant`): `path` is its field name in the request.
pub fn loop_spec(l: Option<&pb::Loop>, path: &str) -> Result<LoopSpec> {
    let l = l.ok_or_else(|| missing(path))?;
    let blocks = l
        .blocks
        .iter()
        .enumerate()
        .map(|(i, b)| block_spec(b, &format!("{path}.blocks[{i}]")))
        .collect::<Result<Vec<_>>>()?;
    Ok(LoopSpec { blocks })
}

fn grid_spec(g: &pb::Grid) -> GridSpec {
    GridSpec {
        w_min: g.w_min,
        w_max: g.w_max,
        points: usize::try_from(g.points).unwrap_or(usize::MAX),
    }
}

/// The analyze job of an `Analyze` request. Errors name `loop…` fields.
pub fn analyze_job(r: &pb::AnalyzeRequest) -> Result<AnalyzeJob> {
    Ok(AnalyzeJob {
        loop_spec: loop_spec(r.r#loop.as_ref(), "loop")?,
        grid: r.grid.as_ref().map(grid_spec),
        limits: r.limits.as_ref().map(|l| AnalyzeLimits {
            actuator_bandwidth: l.actuator_bandwidth,
            structural_mode: l.structural_mode,
            sample_rate_hz: l.sample_rate_hz,
            available_bandwidth: l.available_bandwidth,
            sample_divisor: l.sample_divisor,
            omega_1: l.omega_1,
        }),
        disk_skews: (!r.disk_skews.is_empty()).then(|| r.disk_skews.clone()),
        requirements: r.requirements.as_ref().map(requirements_spec),
        time_response: r.time_response.as_ref().map(time_response_spec),
    })
}

/// A `time_response` message as the job's section.
fn time_response_spec(t: &pb::TimeResponseSpec) -> TimeResponseSpec {
    TimeResponseSpec {
        t_final: t.t_final,
        dt: t.dt,
        controller_blocks: t
            .controller_blocks
            .map(|k| usize::try_from(k).unwrap_or(usize::MAX)),
        max_error: t.max_error,
    }
}

/// The step responses as a message.
fn time_response(t: &TimeResponse) -> pb::TimeResponse {
    let r = &t.reference;
    let disturbance = |d: &DisturbanceResponse| pb::DisturbanceResponse {
        y: d.y.clone(),
        final_value: d.final_value,
        peak: d.peak,
        peak_time: d.peak_time,
        settling_time: d.settling_time,
        iae: d.iae,
    };
    pb::TimeResponse {
        t: t.t.clone(),
        dt: t.dt,
        delay: t.delay,
        substeps: count(t.substeps),
        error_estimate: t.error_estimate,
        reference: Some(pb::ReferenceResponse {
            y: r.y.clone(),
            final_value: r.final_value,
            rise_time: r.rise_time,
            overshoot_pct: r.overshoot_pct,
            settling_time: r.settling_time,
            peak: r.peak,
            peak_time: r.peak_time,
            iae: r.iae,
        }),
        output_disturbance: Some(disturbance(&t.output_disturbance)),
        input_disturbance: t.input_disturbance.as_ref().map(disturbance),
        actuator: t.actuator.as_ref().map(|a| pb::ActuatorDemand {
            u: a.u.clone(),
            peak: a.peak,
            peak_time: a.peak_time,
            peak_rate: a.peak_rate,
        }),
    }
}

/// The Stein job of a `Limit` request.
pub fn stein_job(r: &pb::LimitRequest) -> SteinJob {
    SteinJob {
        p_u: r.p_u,
        omega_1: r.omega_1,
        omega_a: r.omega_a,
        ms: r.ms,
    }
}

/// The cloud-fit job of a `FitCloud` request.
pub fn fit_cloud_job(r: &pb::FitCloudRequest) -> FitCloudJob {
    FitCloudJob {
        points: r
            .points
            .iter()
            .map(|p| CloudPoint {
                p_u: p.p_u,
                ms: p.ms,
            })
            .collect(),
    }
}

/// The prototype-fit job of a `FitPrototype` request. Errors name `loop…` fields.
pub fn fit_prototype_job(r: &pb::FitPrototypeRequest) -> Result<FitPrototypeJob> {
    Ok(FitPrototypeJob {
        loop_spec: loop_spec(r.r#loop.as_ref(), "loop")?,
        omega_1: r.omega_1,
        frequencies: r.frequencies.as_ref().map(grid_spec),
    })
}

fn range(r: &Option<pb::Range>) -> Option<[f64; 2]> {
    r.as_ref().map(|r| [r.lo, r.hi])
}

/// The design job of a `Design` request. Errors name `plant…`, `limits…`
/// and `design…` fields.
pub fn design_job(r: &pb::DesignRequest) -> Result<DesignJob> {
    let plant = match &r.plant {
        Some(p) => Some(loop_spec(Some(p), "plant")?),
        // One of `plant` and `plants`: the job names the one missing.
        None if r.plants.is_empty() => Some(loop_spec(None, "plant")?),
        None => None,
    };
    let plants = r
        .plants
        .iter()
        .enumerate()
        .map(|(i, p)| loop_spec(Some(p), &format!("plants[{i}]")))
        .collect::<Result<Vec<_>>>()?;
    let (limits, design) = design_sections(r.limits.as_ref(), r.design.as_ref())?;
    Ok(DesignJob {
        plant,
        plants,
        limits,
        design,
        time_response: r.time_response.as_ref().map(time_response_spec),
        requirements: r.requirements.as_ref().map(requirements_spec),
        implementation: r
            .implementation
            .as_ref()
            .map(implementation_spec)
            .transpose()?,
    })
}

/// The `implementation` section of a design request.
fn implementation_spec(i: &pb::Implementation) -> Result<Implementation> {
    Ok(Implementation {
        sample_rate_hz: i.sample_rate_hz,
        discretization: match pb::ControllerDiscretization::try_from(i.discretization) {
            Ok(_) => ControllerDiscretization::Tustin,
            Err(_) => {
                return Err(Error::invalid(
                    "implementation.discretization",
                    format!("unknown value {}", i.discretization),
                ))
            }
        },
        computation_delay_samples: i.computation_delay_samples as usize,
    })
}

/// The `limits` and `design` sections of a design, sweep or envelope
/// request.
pub fn design_sections(
    lim: Option<&pb::DesignLimits>,
    d: Option<&pb::DesignSection>,
) -> Result<(DesignLimitsSpec, DesignSection)> {
    use crate::job::{ControllerSpec, OptimizerSpec};
    let lim = lim.ok_or_else(|| missing("limits"))?;
    let d = d.ok_or_else(|| missing("design"))?;
    let c = d
        .controller
        .as_ref()
        .ok_or_else(|| missing("design.controller"))?;
    let structure =
        match pb::Structure::try_from(c.structure) {
            Ok(pb::Structure::Pi) => StructureKind::Pi,
            Ok(pb::Structure::PiLead) => StructureKind::PiLead,
            Ok(pb::Structure::PiLead2) => StructureKind::PiLead2,
            Ok(pb::Structure::Pid) => StructureKind::Pid,
            _ => return Err(Error::invalid(
                "design.controller.structure",
                "must be one of STRUCTURE_PI, STRUCTURE_PI_LEAD, STRUCTURE_PI_LEAD2, STRUCTURE_PID",
            )),
        };
    let objective = match pb::Objective::try_from(d.objective) {
        Ok(pb::Objective::Unspecified | pb::Objective::MinMs) => Objective::MinMs,
        Ok(pb::Objective::MaxKi) => Objective::MaxKi,
        Err(_) => return Err(unknown_value("design.objective", d.objective)),
    };
    let opt = d.optimizer.unwrap_or_default();
    let outer = match pb::OuterMethod::try_from(opt.outer) {
        Ok(pb::OuterMethod::Unspecified | pb::OuterMethod::NelderMead) => OuterMethod::NelderMead,
        Ok(pb::OuterMethod::ParticleSwarm) => OuterMethod::ParticleSwarm,
        Err(_) => return Err(unknown_value("design.optimizer.outer", opt.outer)),
    };
    Ok((
        DesignLimitsSpec {
            bandwidth_cap: lim.bandwidth_cap,
            actuator_bandwidth: lim.actuator_bandwidth,
            structural_mode: lim.structural_mode,
            sample_rate_hz: lim.sample_rate_hz,
            available_bandwidth: lim.available_bandwidth,
            structural_modes: lim
                .structural_modes
                .iter()
                .map(|m| StructuralModeBound {
                    freq: m.freq,
                    max_gain_db: m.max_gain_db,
                })
                .collect(),
        },
        DesignSection {
            controller: ControllerSpec {
                structure,
                lead_zero: range(&c.lead_zero),
                lead_ratio_max: c.lead_ratio_max,
                tf: c.tf,
                gain_bounds: c.gain_bounds.as_ref().map(|g| GainBounds {
                    kp: range(&g.kp),
                    ki: range(&g.ki),
                    kd: range(&g.kd),
                }),
            },
            objective,
            omega_1: d.omega_1,
            ms_max: d.ms_max,
            mt_max: d.mt_max,
            optimizer: OptimizerSpec {
                outer,
                max_iters: opt.max_iters.map(u64::from),
                tol: opt.tol,
                seed: opt.seed,
                multistart: opt
                    .multistart
                    .map(|n| usize::try_from(n).unwrap_or(usize::MAX)),
            },
        },
    ))
}

/// Case `i` of an envelope request. A case whose models do not convert
/// (a block without a type, a missing plant) carries the error naming its
/// field and costs that case only.
fn envelope_case(i: usize, c: &pb::EnvelopeCase) -> CaseSpec {
    let models = loop_spec(c.plant.as_ref(), &format!("cases[{i}].plant")).and_then(|plant| {
        let controller = match &c.controller {
            Some(k) => Some(loop_spec(Some(k), &format!("cases[{i}].controller"))?),
            None => None,
        };
        Ok((plant, controller))
    });
    let schedule =
        (!c.schedule.is_empty()).then(|| c.schedule.iter().map(|(k, v)| (k.clone(), *v)).collect());
    let name = (!c.name.is_empty()).then(|| c.name.clone());
    match models {
        Ok((plant, controller)) => CaseSpec {
            name,
            plant,
            controller,
            schedule,
            unreadable: None,
        },
        Err(error) => CaseSpec {
            name,
            plant: LoopSpec { blocks: Vec::new() },
            controller: None,
            schedule,
            unreadable: Some(Unreadable {
                error,
                designed: c.controller.is_none(),
            }),
        },
    }
}

/// An envelope request as the CLI's envelope job.
pub fn envelope_job(r: &pb::EnvelopeRequest, workers: usize) -> Result<EnvelopeJob> {
    let cases = r
        .cases
        .iter()
        .enumerate()
        .map(|(i, c)| envelope_case(i, c))
        .collect();
    let (limits, design) = match (&r.limits, &r.design) {
        (None, None) => (None, None),
        (l, d) => {
            let (l, d) = design_sections(l.as_ref(), d.as_ref())?;
            (Some(l), Some(d))
        }
    };
    Ok(EnvelopeJob {
        cases,
        limits,
        design,
        workers: Some(workers),
        schedule: r.schedule.as_ref().map(schedule_spec),
        robust: r.robust,
        requirements: r.requirements.as_ref().map(requirements_spec),
        time_response: r.time_response.as_ref().map(time_response_spec),
    })
}

/// A requirements message as the job's section (absent fields: defaults).
fn requirements_spec(r: &pb::Requirements) -> Requirements {
    let d = Requirements::default();
    Requirements {
        gain_margin_db: r.gain_margin_db.unwrap_or(d.gain_margin_db),
        phase_margin_deg: r.phase_margin_deg.unwrap_or(d.phase_margin_deg),
        ms_max: r.ms_max,
    }
}

/// The requirements checked, as messages.
fn requirement_results(rs: &[RequirementResult]) -> Vec<pb::RequirementResult> {
    rs.iter()
        .map(|r| pb::RequirementResult {
            name: r.name.to_string(),
            pass: r.pass,
            value: r.value,
            limit: r.limit,
        })
        .collect()
}

/// A schedule message as the job's `schedule`.
fn schedule_spec(s: &pb::ScheduleSpec) -> ScheduleSpec {
    ScheduleSpec {
        variables: s.variables.clone(),
        polynomial_degree: s
            .polynomial_degree
            .map(|d| usize::try_from(d).unwrap_or(usize::MAX)),
        breakpoints: (!s.breakpoints.is_empty()).then(|| {
            s.breakpoints
                .iter()
                .map(|(k, b)| (k.clone(), b.values.clone()))
                .collect()
        }),
        lead_regions: (!s.lead_regions.is_empty()).then(|| {
            s.lead_regions
                .iter()
                .map(|(k, b)| (k.clone(), b.values.clone()))
                .collect()
        }),
        smoothness: s.smoothness.as_ref().map(|m| crate::job::SmoothnessSpec {
            ms_tolerance: m
                .ms_tolerance
                .unwrap_or(crate::job::DEFAULT_SMOOTHNESS_TOLERANCE),
        }),
    }
}

/// A bench request as the CLI's bench job (an empty `suite` is the
/// default suite; the name is validated by the job).
pub fn bench_job(r: &pb::BenchOptimizersRequest) -> BenchJob {
    BenchJob {
        suite: (!r.suite.is_empty()).then(|| r.suite.clone()),
    }
}

/// A sweep request as the CLI's sweep job; field paths under `base.`.
pub fn sweep_job(r: &pb::SweepRequest) -> Result<SweepJob> {
    let base = r.base.as_ref().ok_or_else(|| missing("base"))?;
    let job = design_job(base).map_err(|e| e.within("base"))?;
    let variable = match pb::SweepVariable::try_from(r.variable) {
        Ok(pb::SweepVariable::Unspecified | pb::SweepVariable::Omega1) => SweepVariableSpec::Omega1,
        Ok(pb::SweepVariable::BandwidthCap) => SweepVariableSpec::BandwidthCap,
        Err(_) => return Err(unknown_value("variable", r.variable)),
    };
    if !job.plants.is_empty() {
        return Err(Error::invalid(
            "base.plants",
            "a sweep designs one plant; give base.plant",
        ));
    }
    let plant = job.plant.ok_or_else(|| missing("base.plant"))?;
    Ok(SweepJob {
        plant,
        limits: job.limits,
        design: job.design,
        sweep: SweepSection {
            variable,
            values: r.values.clone(),
        },
    })
}

// ----------------------------------------------------------------- reports

/// One disk margin as its message.
pub fn disk_margin(d: &crate::analysis::DiskMargin) -> pb::DiskMargin {
    pb::DiskMargin {
        skew: d.skew,
        alpha: d.alpha,
        freq: d.freq,
        gain_margin_db: d.gain_margin_db.to_vec(),
        phase_margin_deg: d.phase_margin_deg,
    }
}

fn guaranteed(g: &GuaranteedMargins) -> pb::GuaranteedMargins {
    pb::GuaranteedMargins {
        gain_margin_upper_db: g.gain_margin_upper_db,
        gain_margin_lower_db: g.gain_margin_lower_db,
        phase_margin_deg: g.phase_margin_deg,
    }
}

fn gain_margin(m: &GainMargin) -> pb::GainMargin {
    pb::GainMargin {
        factor: m.factor,
        db: m.db,
        freq: m.freq,
        side: match m.side {
            MarginSide::Lower => pb::MarginSide::Lower,
            MarginSide::Upper => pb::MarginSide::Upper,
        } as i32,
        critical: m.critical,
    }
}

fn phase_margin(m: &PhaseMargin) -> pb::PhaseMargin {
    pb::PhaseMargin {
        deg: m.deg,
        freq: m.freq,
        delay_margin: m.delay_margin,
        critical: m.critical,
        critical_delay: m.critical_delay,
        delay_margin_samples: m.delay_margin_samples,
    }
}

fn bode(b: &BodeIntegral) -> pb::BodeIntegral {
    pb::BodeIntegral {
        numeric: b.numeric,
        theory: b.theory,
        relative_error: b.relative_error,
        positive_area: b.positive_area,
        negative_area: b.negative_area,
        formula: b.formula.clone(),
        applies: b.applies,
        tail_start: b.tail_start,
        error_estimate: b.error_estimate,
        evaluations: count(b.evaluations),
    }
}

/// The `Analyze` response of an analysis and its optional limit section.
pub fn analysis_report(a: &AnalysisReport, limit: Option<&LimitReport>) -> pb::AnalyzeResponse {
    pb::AnalyzeResponse {
        open_loop_unstable_poles: a.open_loop_unstable_poles.iter().map(complex).collect(),
        sum_unstable_real: a.sum_unstable_real,
        closed_loop_stable: a.closed_loop_stable,
        stability_method: match a.stability_method {
            StabilityMethod::ClosedLoopPoles => pb::StabilityMethod::ClosedLoopPoles,
            StabilityMethod::Nyquist => pb::StabilityMethod::Nyquist,
        } as i32,
        closed_loop_poles: a.closed_loop_poles.iter().map(complex).collect(),
        gain_margins: a.gain_margins.iter().map(gain_margin).collect(),
        phase_margins: a.phase_margins.iter().map(phase_margin).collect(),
        ms: a.ms,
        ms_freq: a.ms_freq,
        mt: a.mt,
        mt_freq: a.mt_freq,
        stability_margin: a.stability_margin,
        guaranteed: Some(guaranteed(&a.guaranteed)),
        disk_margins: a.disk_margins.iter().map(disk_margin).collect(),
        requirements: Vec::new(),
        time_response: None,
        bode_integral: a.bode_integral.as_ref().map(bode),
        relative_degree: i32::try_from(a.relative_degree).unwrap_or(i32::MAX),
        delay: a.delay,
        grid: Some(pb::Grid {
            w_min: a.grid.w_min,
            w_max: a.grid.w_max,
            points: count(a.grid.points),
        }),
        warnings: a.warnings.clone(),
        limit: limit.map(limit_report),
        figures: Vec::new(),
        sample_time: a.sample_time,
    }
}

/// The `Analyze` response of an analyze job's output.
pub fn analyze_output(o: &AnalyzeOutput) -> pb::AnalyzeResponse {
    pb::AnalyzeResponse {
        requirements: requirement_results(&o.requirements),
        time_response: o.time_response.as_ref().map(time_response),
        ..analysis_report(&o.analysis, o.limit.as_ref())
    }
}

fn stein_terms(t: &SteinTerms) -> pb::SteinTerms {
    pb::SteinTerms {
        low: t.low,
        mid: t.mid,
        high: t.high,
        total: t.total,
    }
}

/// The proto form of an ideal-prototype fit (Eq. 11).
pub fn ideal_fit(f: &IdealFit) -> pb::IdealFit {
    pb::IdealFit {
        omega_1: f.omega_1,
        omega_a: f.omega_a,
        omega_a_range: Some(pb::OmegaRange {
            low: f.omega_a_range.low,
            high: f.omega_a_range.high,
        }),
        ms: f.ms,
        cost: f.cost,
        rms_db: f.rms_db,
        iterations: count(f.iterations),
        converged: f.converged,
        warnings: f.warnings.clone(),
    }
}

/// The proto form of a realizable-prototype fit (Eq. 16).
pub fn realizable_fit(f: &RealizableFit) -> pb::RealizableFit {
    pb::RealizableFit {
        omega_1: f.omega_1,
        omega_2: f.omega_2,
        omega_a: f.omega_a,
        peak: f.peak,
        peak_freq: f.peak_freq,
        cost: f.cost,
        rms_db: f.rms_db,
        iterations: count(f.iterations),
        converged: f.converged,
        warnings: f.warnings.clone(),
    }
}

/// The proto form of the rigorous M_s and M_t floors.
pub fn floor(f: &SensitivityFloor) -> pb::SensitivityFloor {
    pb::SensitivityFloor {
        ms_floor: f.ms_floor,
        ms_theorem: f.ms_theorem.clone(),
        mt_floor: f.mt_floor,
        mt_theorem: f.mt_theorem.clone(),
        basis: json_name(&f.basis),
        rhp_zeros: f.rhp_zeros.iter().map(complex).collect(),
        rhp_poles: f.rhp_poles.iter().map(complex).collect(),
        delay: f.delay,
        bounds: f
            .bounds
            .iter()
            .map(|b| pb::FloorBound {
                function: json_name(&b.function),
                value: b.value,
                at: b.at.as_ref().map(complex),
                theorem: b.theorem.clone(),
            })
            .collect(),
    }
}

/// The proto form of the distance-to-limit report.
pub fn limit_report(r: &LimitReport) -> pb::DistanceReport {
    let d = &r.decomposition;
    pb::DistanceReport {
        sum_unstable_real: r.sum_unstable_real,
        omega_1: r.omega_1,
        omega_1_source: json_name(&r.omega_1_source),
        omega_a: Some(pb::OmegaA {
            hardware: r.omega_a.hardware.as_ref().map(|h| pb::HardwareBandwidth {
                value: h.value,
                source: json_name(&h.source),
                candidates: h
                    .candidates
                    .iter()
                    .map(|c| pb::BandwidthCandidate {
                        source: json_name(&c.source),
                        value: c.value,
                    })
                    .collect(),
            }),
            effective: r.omega_a.effective,
            fitted: r.omega_a.fitted.as_ref().map(ideal_fit),
            used_for_stein: r
                .omega_a
                .used_for_stein
                .as_ref()
                .map(json_name)
                .unwrap_or_default(),
            value_for_stein: r.omega_a.value_for_stein,
            nyquist: r.omega_a.nyquist,
        }),
        stein_ms: r.stein_ms,
        achieved_ms: r.achieved_ms,
        ratio: r.ratio,
        log_ratio: r.log_ratio,
        floor: r.floor.as_ref().map(floor),
        decomposition: Some(pb::Decomposition {
            omega_1: d.omega_1,
            omega_a: d.omega_a,
            achieved_low: d.achieved_low,
            achieved_mid: d.achieved_mid,
            achieved_high: d.achieved_high,
            achieved_total: d.achieved_total,
            theory_total: d.theory_total,
            stein: d.stein.as_ref().map(stein_terms),
            ms_floor_above_omega_1: d.ms_floor_above_omega_1,
        }),
        warnings: r.warnings.clone(),
        sample_time: r.sample_time,
    }
}

/// The `Limit` response of Stein's estimate.
pub fn stein_report(s: &SteinOutput) -> pb::LimitResponse {
    pb::LimitResponse {
        p_u: s.p_u,
        omega_1: s.omega_1,
        omega_a: s.omega_a,
        stein_ms: s.stein_ms,
        solved_for: json_name(&s.solved_for),
        terms: Some(stein_terms(&s.terms)),
        guaranteed: Some(guaranteed(&s.guaranteed)),
        floor: None,
    }
}

fn cloud_line(l: &CloudLine) -> pb::CloudLine {
    pb::CloudLine {
        omega_1: l.omega_1,
        omega_a: l.omega_a,
        a: l.a,
        b: l.b,
        residuals: Some(pb::LineResiduals {
            max_gap: l.residuals.max_gap,
            rms_gap: l.residuals.rms_gap,
            on_line: count(l.residuals.on_line),
        }),
    }
}

/// The `FitCloud` response of a cloud fit.
pub fn cloud_fit(f: &CloudFit) -> pb::FitCloudResponse {
    pb::FitCloudResponse {
        points: count(f.points),
        mean: Some(cloud_line(&f.mean)),
        lower: Some(cloud_line(&f.lower)),
        upper: Some(cloud_line(&f.upper)),
        warnings: f.warnings.clone(),
        figures: Vec::new(),
    }
}

/// The `FitPrototype` response of both prototype fits.
pub fn prototype_fit(o: &FitPrototypeOutput) -> pb::FitPrototypeResponse {
    pb::FitPrototypeResponse {
        ms: o.ms,
        ms_freq: o.ms_freq,
        ideal: Some(ideal_fit(&o.ideal)),
        realizable: Some(realizable_fit(&o.realizable)),
    }
}

fn structure(s: StructureKind) -> pb::Structure {
    match s {
        StructureKind::Pi => pb::Structure::Pi,
        StructureKind::PiLead => pb::Structure::PiLead,
        StructureKind::PiLead2 => pb::Structure::PiLead2,
        StructureKind::Pid => pb::Structure::Pid,
    }
}

fn controller(c: &ControllerReport) -> pb::ControllerReport {
    pb::ControllerReport {
        structure: structure(c.structure) as i32,
        kp: c.kp,
        ki: c.ki,
        kd: c.kd,
        lead_zero: c.lead_zero,
        lead_pole: c.lead_pole,
        tf: c.tf,
    }
}

fn constraints(c: &ConstraintReport) -> pb::ConstraintReport {
    pb::ConstraintReport {
        bandwidth_cap: c.bandwidth_cap,
        max_gain_above_cap: c.max_gain_above_cap,
        omega_1: c.omega_1,
        ms_bound: c.ms_bound,
        mt: c.mt,
        mt_max: c.mt_max,
        verified: c.verified,
    }
}

fn totals(t: &Totals) -> pb::DesignTotals {
    pb::DesignTotals {
        socp_solves: count(t.socp_solves),
        response_evaluations: count(t.response_evaluations),
        stability_checks: count(t.stability_checks),
        grid_rejections: count(t.grid_rejections),
        socp_rows: count(t.socp_rows),
        inner_iterations: count(t.inner_iterations),
        outer_evaluations: count(t.outer_evaluations),
        outer_iterations: count(t.outer_iterations),
        outer_runs: count(t.outer_runs),
        verification_rounds: count(t.verification_rounds),
    }
}

/// One live progress event of a design (`index`: its position in the
/// stream).
pub fn design_progress(p: &Progress, index: u64) -> pb::DesignProgress {
    pb::DesignProgress {
        index: count(index),
        theta: p.theta.clone(),
        ms: p.ms,
        ki: p.ki,
        elapsed_ms: p.elapsed_ms,
        run: count(p.run),
        phase: p.phase.to_string(),
        iteration: count(p.iteration),
        evaluations: count(p.evaluations),
    }
}

/// The streamed `Sweep` response of one design of the sweep.
pub fn sweep_point(p: &SweepPoint) -> pb::SweepResponse {
    pb::SweepResponse {
        index: count(p.index),
        value: p.value,
        omega_1: p.omega_1,
        bandwidth_cap: p.bandwidth_cap,
        ms: p.ms,
        stein_ms: p.stein_ms,
        floor: p.floor,
        report: p.report.as_ref().map(design_report),
        error: p.error.clone().unwrap_or_default(),
        figures: Vec::new(),
    }
}

/// The proto form of one envelope case's result.
pub fn case_result(c: &CaseResult) -> pb::CaseResult {
    pb::CaseResult {
        index: count(c.index),
        name: c.name.clone(),
        mode: match c.mode {
            CaseMode::Analyzed => pb::CaseMode::Analyzed,
            CaseMode::Designed => pb::CaseMode::Designed,
        } as i32,
        p_u: c.p_u,
        ms: c.ms,
        mt: c.mt,
        closed_loop_stable: c.closed_loop_stable,
        gain_margin_upper_db: c.gain_margin_upper_db,
        gain_margin_lower_db: c.gain_margin_lower_db,
        phase_margin_deg: c.phase_margin_deg,
        controller: c.controller.as_ref().map(controller),
        error: c.error.clone().unwrap_or_default(),
        elapsed_ms: c.elapsed_ms,
        stein_ms: c.stein_ms,
        disk_margins: c.disk_margins.iter().map(disk_margin).collect(),
        time_response: c.time_response.as_ref().map(time_response),
        warnings: c.warnings.clone(),
        requirements: requirement_results(&c.requirements),
    }
}

/// The law of a scheduled envelope.
fn schedule_outcome(o: &crate::design::scheduled::ScheduleOutcome) -> pb::ScheduleOutcome {
    use crate::design::lead_regions::LeadOrigin;
    use crate::design::schedule::ScheduleBasis;
    let (polynomial_degree, breakpoints) = match &o.basis {
        ScheduleBasis::Polynomial { degree } => (Some(count(*degree)), Vec::new()),
        ScheduleBasis::PiecewiseLinear { breakpoints } => (
            None,
            breakpoints
                .iter()
                .map(|b| pb::Breakpoints { values: b.clone() })
                .collect(),
        ),
    };
    pb::ScheduleOutcome {
        variables: o.variables.clone(),
        polynomial_degree,
        breakpoints,
        centre: o.centre.clone(),
        half_range: o.half_range.clone(),
        table: o
            .table
            .iter()
            .map(|e| pb::ScheduleEntry {
                term: e.term.iter().map(|&t| count(t)).collect(),
                at: e.at.clone(),
                gains: e.gains.clone(),
            })
            .collect(),
        lead_zero: o.lead_zero,
        lead_pole: o.lead_pole,
        worst_ms: o.worst_ms,
        ms_bound: o.ms_bound,
        binding_cases: o.binding_cases.iter().map(|&i| count(i)).collect(),
        converged: o.converged,
        reason: o.reason.clone(),
        elapsed_ms: o.elapsed_ms,
        totals: Some(totals(&o.totals)),
        socp_ms: o.socp_ms,
        stability_ms: o.stability_ms,
        shared_lead_ms: o.shared_lead_ms,
        smoothing: o.smoothing.as_ref().map(|m| pb::Smoothing {
            ms_tolerance: m.ms_tolerance,
            ms_bound_before: m.ms_bound_before,
            ms_bound: m.ms_bound,
            roughness_before: m.roughness_before,
            roughness: m.roughness,
            gain_scale: m.gain_scale.clone(),
            note: m.note.clone(),
        }),
        lead_regions: o
            .lead_regions
            .iter()
            .map(|r| pb::LeadRegion {
                cell: r.cell.iter().map(|&c| count(c)).collect(),
                description: r.description.clone(),
                cases: r.cases.iter().map(|&c| count(c)).collect(),
                lead_zero: r.lead_zero,
                lead_pole: r.lead_pole,
                region_ms: r.region_ms,
                worst_ms: r.worst_ms,
                lead_origin: match r.lead_origin {
                    LeadOrigin::Region => pb::LeadOrigin::Region,
                    LeadOrigin::Shared => pb::LeadOrigin::Shared,
                } as i32,
                note: r.note.clone().unwrap_or_default(),
            })
            .collect(),
    }
}

/// The `Envelope` stream's closing summary: case counts, the cloud fit and
/// warnings.
pub fn envelope_summary(o: &EnvelopeOutcome) -> pb::EnvelopeSummary {
    pb::EnvelopeSummary {
        cases: count(o.cases.len()),
        failed: count(o.cases.iter().filter(|c| c.error.is_some()).count()),
        fit: o.fit.as_ref().map(cloud_fit),
        warnings: o.warnings.clone(),
        elapsed_ms: o.elapsed_ms,
        figures: Vec::new(),
        schedule: o.schedule.as_ref().map(schedule_outcome),
        clearance_failed: o.clearance_failed.iter().map(|&i| count(i)).collect(),
    }
}

/// The streamed `BenchOptimizers` event of one finished run.
pub fn bench_run(r: &BenchRun) -> pb::BenchRun {
    pb::BenchRun {
        problem_index: count(r.problem_index),
        problem: r.problem.clone(),
        suite: r.suite.clone(),
        method: r.method.clone(),
        ms_bound: r.ms_bound,
        ms: r.ms,
        evaluations: count(r.evaluations),
        socp_solves: count(r.socp_solves),
        time_ms: r.time_ms,
        best_so_far: r
            .best_so_far
            .iter()
            .map(|b| pb::BenchBestSoFar {
                evaluation: count(b.evaluation),
                ms: b.ms,
                elapsed_ms: b.elapsed_ms,
            })
            .collect(),
    }
}

fn bench_problem(p: &ProblemScore) -> pb::BenchProblem {
    pb::BenchProblem {
        index: count(p.index),
        name: p.name.clone(),
        suite: p.suite.clone(),
        best_known: p.best_known,
        best_ms: p.best_ms,
        best_method: p.best_method.clone(),
        target: p.target,
        methods: p
            .methods
            .iter()
            .map(|m| pb::BenchMethodScore {
                method: m.method.clone(),
                ms_bound: m.ms_bound,
                ms: m.ms,
                gap: m.gap,
                evaluations: count(m.evaluations),
                socp_solves: count(m.socp_solves),
                time_ms: m.time_ms,
                within_target: m.within_target,
                time_to_target_ms: m.time_to_target_ms,
                evaluations_to_target: m.evaluations_to_target.map(count),
                ratio: m.ratio,
            })
            .collect(),
    }
}

fn performance_profile(p: &PerformanceProfile) -> pb::PerformanceProfile {
    pb::PerformanceProfile {
        tau: p.tau.clone(),
        curves: p
            .curves
            .iter()
            .map(|c| pb::ProfileCurve {
                method: c.method.clone(),
                rho: c.rho.clone(),
                solved: c.solved,
                wins: c.wins,
            })
            .collect(),
        max_ratio: p.max_ratio,
        problems: count(p.problems),
    }
}

/// The `BenchOptimizers` stream's closing summary: per problem the best
/// known and every method's score, and the performance profile.
pub fn bench_summary(o: &BenchOutcome) -> pb::BenchSummary {
    pb::BenchSummary {
        suite: o.suite.clone(),
        tolerance: o.tolerance,
        default_method: o.default_method.clone(),
        default_within_target: o.default_within_target,
        summary: o.summary.clone(),
        problems: o.problems.iter().map(bench_problem).collect(),
        profile: Some(performance_profile(&o.profile)),
        elapsed_ms: o.elapsed_ms,
        figures: Vec::new(),
        warnings: Vec::new(),
    }
}

/// The `Design` response of a design report.
pub fn design_report(r: &DesignReport) -> pb::DesignResponse {
    pb::DesignResponse {
        controller: Some(controller(&r.controller)),
        ms: r.ms,
        ms_freq: r.ms_freq,
        constraints: Some(constraints(&r.constraints)),
        analysis: Some(analysis_report(&r.analysis, None)),
        limit: r.limit.as_ref().map(limit_report),
        converged: r.converged,
        reason: r.reason.clone(),
        totals: Some(totals(&r.totals)),
        elapsed_ms: r.elapsed_ms,
        warnings: r.warnings.clone(),
        figures: Vec::new(),
        socp_ms: r.socp_ms,
        stability_ms: r.stability_ms,
        plants: r.plants.iter().map(plant_result).collect(),
        binding_plants: r.binding_plants.iter().map(|&i| count(i)).collect(),
        time_response: r.time_response.as_ref().map(time_response),
        requirements: requirement_results(&r.requirements),
        implementation: r.implementation.as_ref().map(|i| pb::ImplementationReport {
            sample_rate_hz: i.sample_rate_hz,
            sample_time: i.sample_time,
            discretization: i.discretization.clone(),
            computation_delay_samples: count(i.computation_delay_samples),
            controller_num: i.controller_num.clone(),
            controller_den: i.controller_den.clone(),
            w_plane_ms: i.w_plane_ms,
            ms: i.ms,
        }),
    }
}

/// One plant's result of a multi-model design.
fn plant_result(p: &crate::design::PlantResult) -> pb::PlantResult {
    pb::PlantResult {
        index: count(p.index),
        ms: p.ms,
        ms_freq: p.ms_freq,
        mt: p.mt,
        binding: p.binding,
        analysis: Some(analysis_report(&p.analysis, None)),
        limit: p.limit.as_ref().map(limit_report),
        time_response: p.time_response.as_ref().map(time_response),
        requirements: requirement_results(&p.requirements),
    }
}

// ------------------------------------------- domain → proto requests (clients)

/// A loop as a proto message (for clients such as the demo and the tests).
pub fn loop_message(l: &LoopSpec) -> pb::Loop {
    pb::Loop {
        blocks: l.blocks.iter().map(block_message).collect(),
    }
}

/// One block as a proto message.
fn block_message(b: &BlockSpec) -> pb::Block {
    use pb::block::Kind;
    let rows = |m: &[Vec<f64>]| -> Vec<pb::Row> {
        m.iter().map(|r| pb::Row { values: r.clone() }).collect()
    };
    let kind = match b {
        BlockSpec::Tf { num, den } => Kind::Tf(pb::Tf {
            num: num.clone(),
            den: den.clone(),
        }),
        BlockSpec::Zpk { zeros, poles, gain } => Kind::Zpk(pb::Zpk {
            zeros: zeros.iter().map(complex).collect(),
            poles: poles.iter().map(complex).collect(),
            gain: *gain,
        }),
        BlockSpec::Ss { a, b, c, d } => Kind::Ss(pb::Ss {
            a: rows(a),
            b: rows(b),
            c: rows(c),
            d: rows(d),
        }),
        BlockSpec::Delay(t) => Kind::Delay(*t),
        BlockSpec::ShortPeriod(sp) => Kind::ShortPeriod(pb::ShortPeriod {
            z_alpha: sp.z_alpha,
            z_q: sp.z_q,
            m_alpha: sp.m_alpha,
            m_q: sp.m_q,
            z_delta: sp.z_delta,
            m_delta: sp.m_delta,
            output: match sp.output {
                OutputSpec::Q => pb::PitchOutput::Q,
                OutputSpec::Alpha => pb::PitchOutput::Alpha,
            } as i32,
        }),
        BlockSpec::Dtf { num, den, dt } => Kind::Dtf(pb::Dtf {
            num: num.clone(),
            den: den.clone(),
            dt: *dt,
        }),
        BlockSpec::Dss { a, b, c, d, dt } => Kind::Dss(pb::Dss {
            a: rows(a),
            b: rows(b),
            c: rows(c),
            d: rows(d),
            dt: *dt,
        }),
        BlockSpec::C2d(c) => Kind::C2d(pb::C2d {
            dt: c.dt,
            method: match c.method {
                C2dMethod::Zoh => pb::C2dMethod::Zoh,
                C2dMethod::Tustin => pb::C2dMethod::Tustin,
            } as i32,
            prewarp: c.prewarp,
            blocks: c.blocks.iter().map(block_message).collect(),
        }),
    };
    pb::Block { kind: Some(kind) }
}

/// DesignStream's request carries Design's fields (the same JSON body); the
/// destructuring makes a field added to one message and not the other a
/// compile error.
impl From<pb::DesignRequest> for pb::DesignStreamRequest {
    fn from(r: pb::DesignRequest) -> Self {
        let pb::DesignRequest {
            plant,
            limits,
            design,
            plots,
            plants,
            time_response,
            requirements,
            implementation,
        } = r;
        pb::DesignStreamRequest {
            plant,
            limits,
            design,
            plots,
            plants,
            time_response,
            requirements,
            implementation,
        }
    }
}

impl From<pb::DesignStreamRequest> for pb::DesignRequest {
    fn from(r: pb::DesignStreamRequest) -> Self {
        let pb::DesignStreamRequest {
            plant,
            limits,
            design,
            plots,
            plants,
            time_response,
            requirements,
            implementation,
        } = r;
        pb::DesignRequest {
            plant,
            limits,
            design,
            plots,
            plants,
            time_response,
            requirements,
            implementation,
        }
    }
}

/// A design job as a proto request (inverse of [`design_job`]).
pub fn design_request(j: &DesignJob) -> pb::DesignRequest {
    let (limits, design) = design_sections_message(&j.limits, &j.design);
    pb::DesignRequest {
        plant: j.plant.as_ref().map(loop_message),
        limits: Some(limits),
        design: Some(design),
        plots: false,
        plants: j.plants.iter().map(loop_message).collect(),
        time_response: j.time_response.as_ref().map(time_response_message),
        requirements: j.requirements.map(|r| pb::Requirements {
            gain_margin_db: Some(r.gain_margin_db),
            phase_margin_deg: Some(r.phase_margin_deg),
            ms_max: r.ms_max,
        }),
        implementation: j.implementation.map(|i| pb::Implementation {
            sample_rate_hz: i.sample_rate_hz,
            discretization: pb::ControllerDiscretization::Tustin as i32,
            computation_delay_samples: count(i.computation_delay_samples),
        }),
    }
}

/// A `time_response` section as a message (the inverse of the request conversion).
pub fn time_response_message(t: &TimeResponseSpec) -> pb::TimeResponseSpec {
    pb::TimeResponseSpec {
        t_final: t.t_final,
        dt: t.dt,
        controller_blocks: t.controller_blocks.map(count),
        max_error: t.max_error,
    }
}

/// An envelope job as a proto request (inverse of [`envelope_job`]).
pub fn envelope_request(j: &EnvelopeJob) -> pb::EnvelopeRequest {
    let (limits, design) = match (&j.limits, &j.design) {
        (Some(l), Some(d)) => {
            let (l, d) = design_sections_message(l, d);
            (Some(l), Some(d))
        }
        _ => (None, None),
    };
    pb::EnvelopeRequest {
        cases: j
            .cases
            .iter()
            .map(|c| pb::EnvelopeCase {
                name: c.name.clone().unwrap_or_default(),
                plant: Some(loop_message(&c.plant)),
                controller: c.controller.as_ref().map(loop_message),
                schedule: c
                    .schedule
                    .iter()
                    .flatten()
                    .map(|(k, v)| (k.clone(), *v))
                    .collect(),
            })
            .collect(),
        limits,
        design,
        plots: false,
        gains_over: String::new(),
        robust: j.robust,
        requirements: j.requirements.map(|r| pb::Requirements {
            gain_margin_db: Some(r.gain_margin_db),
            phase_margin_deg: Some(r.phase_margin_deg),
            ms_max: r.ms_max,
        }),
        time_response: j.time_response.as_ref().map(time_response_message),
        schedule: j.schedule.as_ref().map(|s| pb::ScheduleSpec {
            variables: s.variables.clone(),
            polynomial_degree: s.polynomial_degree.map(count),
            breakpoints: s
                .breakpoints
                .iter()
                .flatten()
                .map(|(k, v)| (k.clone(), pb::Breakpoints { values: v.clone() }))
                .collect(),
            lead_regions: s
                .lead_regions
                .iter()
                .flatten()
                .map(|(k, v)| (k.clone(), pb::Breakpoints { values: v.clone() }))
                .collect(),
            smoothness: s.smoothness.as_ref().map(|m| pb::SmoothnessSpec {
                ms_tolerance: Some(m.ms_tolerance),
            }),
        }),
    }
}

/// The `limits` and `design` sections as proto messages.
pub fn design_sections_message(
    limits: &DesignLimitsSpec,
    design: &DesignSection,
) -> (pb::DesignLimits, pb::DesignSection) {
    let r = |v: Option<[f64; 2]>| v.map(|[lo, hi]| pb::Range { lo, hi });
    let c = &design.controller;
    let o = &design.optimizer;
    (
        pb::DesignLimits {
            bandwidth_cap: limits.bandwidth_cap,
            actuator_bandwidth: limits.actuator_bandwidth,
            structural_mode: limits.structural_mode,
            sample_rate_hz: limits.sample_rate_hz,
            available_bandwidth: limits.available_bandwidth,
            structural_modes: limits
                .structural_modes
                .iter()
                .map(|m| pb::StructuralModeBound {
                    freq: m.freq,
                    max_gain_db: m.max_gain_db,
                })
                .collect(),
        },
        pb::DesignSection {
            controller: Some(pb::ControllerSpec {
                structure: structure(c.structure) as i32,
                lead_zero: r(c.lead_zero),
                lead_ratio_max: c.lead_ratio_max,
                tf: c.tf,
                gain_bounds: c.gain_bounds.map(|g| pb::GainBounds {
                    kp: r(g.kp),
                    ki: r(g.ki),
                    kd: r(g.kd),
                }),
            }),
            objective: match design.objective {
                Objective::MinMs => pb::Objective::MinMs,
                Objective::MaxKi => pb::Objective::MaxKi,
            } as i32,
            omega_1: design.omega_1,
            ms_max: design.ms_max,
            mt_max: design.mt_max,
            optimizer: Some(pb::OptimizerSpec {
                outer: match o.outer {
                    OuterMethod::NelderMead => pb::OuterMethod::NelderMead,
                    OuterMethod::ParticleSwarm => pb::OuterMethod::ParticleSwarm,
                } as i32,
                max_iters: o.max_iters.map(count),
                tol: o.tol,
                seed: o.seed,
                multistart: o.multistart.map(count),
            }),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn design_job_round_trips_through_proto() {
        let job = crate::job::demo_design_job().unwrap();
        assert_eq!(design_job(&design_request(&job)).unwrap(), job);
    }

    #[test]
    fn unset_block_names_its_path() {
        let l = pb::Loop {
            blocks: vec![pb::Block { kind: None }],
        };
        let e = loop_spec(Some(&l), "loop").unwrap_err();
        assert!(e.to_string().starts_with("loop.blocks[0]:"), "{e}");
        assert!(loop_spec(None, "plant")
            .unwrap_err()
            .to_string()
            .starts_with("plant: missing"));
    }
}

//! The analyze job (`waterbed analyze`, the `Analyze` RPC):
//! `{"loop": {"blocks": [...]}, "grid"?: {...}, "limits"?: {...}}`.

use serde::{Deserialize, Serialize};

use crate::analysis::discrete_response::{discrete_steps, discrete_time_response};
use crate::analysis::requirements::{
    check_requirements, LoopMargins, RequirementResult, Requirements,
};
use crate::analysis::time_response::{TimeResponse, TimeResponseSpec};
use crate::analysis::{analyze, analyze_discrete, AnalysisOptions, AnalysisReport};
use crate::limits::{
    discrete_limit_report, hardware_bandwidth, limit_report, HardwareLimits, LimitReport,
};
use crate::lti::{FrequencyGrid, LoopSpec};

/// Optional explicit grid: `points` log-spaced frequencies on [w_min, w_max] rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// Lowest frequency, rad/s (> 0).
    pub w_min: f64,
    /// Highest frequency, rad/s (> `w_min`).
    pub w_max: f64,
    /// Number of frequencies.
    pub points: usize,
}

/// Optional hardware limits and performance bandwidth: with them the report
/// gains the `limit` section (distance to the Bode-integral limit).
/// Bandwidths in rad/s, the sample rate in Hz. (The hardware fields repeat
/// `HardwareLimits`: serde cannot combine `flatten` with
/// `deny_unknown_fields`, and unknown fields must be errors.)
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalyzeLimits {
    /// Actuator bandwidth, rad/s.
    #[serde(default)]
    pub actuator_bandwidth: Option<f64>,
    /// Frequency of the first structural mode, rad/s.
    #[serde(default)]
    pub structural_mode: Option<f64>,
    /// Control-law sample rate, Hz.
    #[serde(default)]
    pub sample_rate_hz: Option<f64>,
    /// An Ω_a known by other means, rad/s.
    #[serde(default)]
    pub available_bandwidth: Option<f64>,
    /// Sampling rule Ω_a = 2π f_s / divisor (default 10).
    #[serde(default)]
    pub sample_divisor: Option<f64>,
    /// Performance bandwidth Ω₁; estimated from the loop when absent.
    #[serde(default)]
    pub omega_1: Option<f64>,
}

impl AnalyzeLimits {
    /// The hardware fields as [`HardwareLimits`].
    pub fn hardware(&self) -> HardwareLimits {
        HardwareLimits {
            actuator_bandwidth: self.actuator_bandwidth,
            structural_mode: self.structural_mode,
            sample_rate_hz: self.sample_rate_hz,
            available_bandwidth: self.available_bandwidth,
            sample_divisor: self.sample_divisor,
        }
    }
}

/// The analyze job file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalyzeJob {
    /// The open loop L(s) (JSON `loop`).
    #[serde(rename = "loop")]
    pub loop_spec: LoopSpec,
    /// An explicit grid; the automatic grid when absent.
    #[serde(default)]
    pub grid: Option<GridSpec>,
    /// Hardware limits and Ω₁ for the `limit` section.
    #[serde(default)]
    pub limits: Option<AnalyzeLimits>,
    /// Skews σ of the disk margins (default `[0]`, the balanced disk; at
    /// most 16, finite).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disk_skews: Option<Vec<f64>>,
    /// Clearance requirements to check (gain margin ±6 dB and phase margin
    /// 45° by default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub requirements: Option<Requirements>,
    /// Closed-loop step responses to simulate (`controller_blocks` says how
    /// many of the loop's first blocks are the controller).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_response: Option<TimeResponseSpec>,
}

/// The analysis report, plus the `limit` section when limits were given.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnalyzeOutput {
    /// The analysis of the loop (its fields at the top level of the JSON).
    #[serde(flatten)]
    pub analysis: AnalysisReport,
    /// Distance to the Bode-integral limit (when `limits` was given and it could be computed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limit: Option<LimitReport>,
    /// The requirements checked (when `requirements` was given).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub requirements: Vec<RequirementResult>,
    /// The step responses (when `time_response` was given and the closed
    /// loop is stable; otherwise a warning says why not).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_response: Option<TimeResponse>,
}

/// Validates the job and analyses its loop (on the unit circle when its
/// blocks are in z).
pub fn run_analyze(job: &AnalyzeJob) -> crate::Result<AnalyzeOutput> {
    if job.loop_spec.is_discrete() {
        return run_discrete_analyze(job);
    }
    let l = job.loop_spec.to_open_loop("loop")?;
    if let Some(t) = &job.time_response {
        super::response::check_time_response(t, Some(l.blocks().len()))?;
    }
    let mut analysis = analyze(&l, &job_options(job)?)?;
    let limit = job.limits.as_ref().and_then(|lim| {
        let r = limit_report(&l, &analysis, None, &lim.hardware(), lim.omega_1);
        limit_or_warn(r, &mut analysis.warnings)
    });
    let requirements = job
        .requirements
        .map(|r| check_requirements(&r, &LoopMargins::of_analysis(&analysis)))
        .unwrap_or_default();
    let time_response = job.time_response.as_ref().and_then(|spec| {
        let blocks = l.blocks();
        let (controller, plant) = match spec.controller_blocks {
            Some(k) => (Some(&blocks[..k]), &blocks[k..]),
            None => (None, blocks),
        };
        super::response::respond_or_warn(
            controller,
            plant,
            spec,
            analysis.closed_loop_stable,
            &mut analysis.warnings,
        )
    });
    Ok(AnalyzeOutput {
        analysis,
        limit,
        requirements,
        time_response,
    })
}

/// The limit section, or `None` with the reason in `warnings`: a loop the
/// limit analysis cannot describe (e.g. an unstable closed loop) still
/// gets its analysis.
fn limit_or_warn(r: crate::Result<LimitReport>, warnings: &mut Vec<String>) -> Option<LimitReport> {
    r.map_err(|e| warnings.push(format!("limit section not computed: {e}")))
        .ok()
}

/// The analysis options of the job (its grid and skews), with its skews,
/// requirements and limits checked: the validation both kinds of loop
/// share. Invalid limits are the user's to fix, so they are refused before
/// any work.
fn job_options(job: &AnalyzeJob) -> crate::Result<AnalysisOptions> {
    let grid = match job.grid {
        Some(g) => Some(FrequencyGrid::log(g.w_min, g.w_max, g.points)?),
        None => None,
    };
    if let Some(s) = &job.disk_skews {
        crate::analysis::disk::check_skews(s, "disk_skews")?;
    }
    if let Some(r) = &job.requirements {
        r.validate()?;
    }
    if let Some(lim) = &job.limits {
        check_limits(lim)?;
    }
    Ok(AnalysisOptions {
        grid,
        points_per_decade: None,
        disk_skews: job.disk_skews.clone(),
    })
}

/// The limits' hardware fields and Ω₁, checked.
fn check_limits(lim: &AnalyzeLimits) -> crate::Result<()> {
    hardware_bandwidth(&lim.hardware()).map_err(|e| e.within("limits"))?;
    if let Some(w) = lim.omega_1 {
        if !(w.is_finite() && w > 0.0) {
            return Err(crate::Error::invalid(
                "limits.omega_1",
                format!(
                    "is {w}; the performance bandwidth Ω₁ must be a positive frequency in rad/s"
                ),
            ));
        }
    }
    Ok(())
}

/// The analyze job of a loop in z: the unit-circle analysis, the
/// requirements, the `limit` section in discrete form and the step
/// responses at the sample instants.
fn run_discrete_analyze(job: &AnalyzeJob) -> crate::Result<AnalyzeOutput> {
    let l = job.loop_spec.to_discrete_loop("loop")?;
    let opts = job_options(job)?;
    if let Some(w) = job.limits.as_ref().and_then(|lim| lim.omega_1) {
        if w >= l.nyquist_frequency() {
            return Err(crate::Error::invalid(
                "limits.omega_1",
                format!(
                    "is {w} rad/s; a discrete loop's Ω₁ must lie below its Nyquist frequency \
                     π/T = {} rad/s",
                    l.nyquist_frequency()
                ),
            ));
        }
    }
    if let Some(t) = &job.time_response {
        super::response::check_time_response(t, Some(l.blocks().len()))?;
        discrete_steps(t, l.dt())?;
    }
    let mut analysis = analyze_discrete(&l, &opts)?;
    let limit = job.limits.as_ref().and_then(|lim| {
        let r = discrete_limit_report(&l, &analysis, None, &lim.hardware(), lim.omega_1);
        limit_or_warn(r, &mut analysis.warnings)
    });
    let requirements = job
        .requirements
        .map(|r| check_requirements(&r, &LoopMargins::of_analysis(&analysis)))
        .unwrap_or_default();
    Ok(AnalyzeOutput {
        time_response: job.time_response.as_ref().and_then(|spec| {
            let blocks = l.blocks();
            let (controller, plant) = match spec.controller_blocks {
                Some(k) => (Some(&blocks[..k]), &blocks[k..]),
                None => (None, blocks),
            };
            super::response::respond_with_or_warn(
                analysis.closed_loop_stable,
                &mut analysis.warnings,
                || discrete_time_response(controller, plant, l.dt(), spec),
            )
        }),
        analysis,
        limit,
        requirements,
    })
}

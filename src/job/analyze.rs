//! The analyze job (`waterbed analyze`, the `Analyze` RPC):
//! `{"loop": {"blocks": [...]}, "grid"?: {...}, "limits"?: {...}}`.

use serde::{Deserialize, Serialize};

use crate::analysis::{analyze, AnalysisOptions, AnalysisReport};
use crate::limits::{hardware_bandwidth, limit_report, HardwareLimits, LimitReport};
use crate::lti::{FrequencyGrid, LoopSpec};

/// Optional explicit grid: `points` log-spaced frequencies on [w_min, w_max] rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    pub w_min: f64,
    pub w_max: f64,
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
    #[serde(default)]
    pub actuator_bandwidth: Option<f64>,
    #[serde(default)]
    pub structural_mode: Option<f64>,
    #[serde(default)]
    pub sample_rate_hz: Option<f64>,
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
    #[serde(rename = "loop")]
    pub loop_spec: LoopSpec,
    #[serde(default)]
    pub grid: Option<GridSpec>,
    #[serde(default)]
    pub limits: Option<AnalyzeLimits>,
}

/// The analysis report, plus the `limit` section when limits were given.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnalyzeOutput {
    #[serde(flatten)]
    pub analysis: AnalysisReport,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limit: Option<LimitReport>,
}

/// Validates the job and analyses its loop.
pub fn run_analyze(job: &AnalyzeJob) -> crate::Result<AnalyzeOutput> {
    let l = job.loop_spec.to_open_loop("loop")?;
    let grid = match job.grid {
        Some(g) => Some(FrequencyGrid::log(g.w_min, g.w_max, g.points)?),
        None => None,
    };
    let opts = AnalysisOptions {
        grid,
        points_per_decade: None,
    };
    // Invalid limits are the user's to fix: reject them before any work.
    if let Some(lim) = &job.limits {
        hardware_bandwidth(&lim.hardware()).map_err(|e| e.within("limits"))?;
        if let Some(w) = lim.omega_1 {
            if !(w.is_finite() && w > 0.0) {
                return Err(crate::Error::invalid(
                    "limits.omega_1",
                    format!("is {w}; the performance bandwidth Ω₁ must be a positive frequency in rad/s"),
                ));
            }
        }
    }
    let mut analysis = analyze(&l, &opts)?;
    let limit = match &job.limits {
        None => None,
        Some(lim) => match limit_report(&l, &analysis, None, &lim.hardware(), lim.omega_1) {
            Ok(r) => Some(r),
            // A loop the limit analysis cannot describe (e.g. an unstable
            // closed loop) still gets its analysis, with the reason.
            Err(e) => {
                analysis
                    .warnings
                    .push(format!("limit section not computed: {e}"));
                None
            }
        },
    };
    Ok(AnalyzeOutput { analysis, limit })
}

//! SVG figures of analyses, limits and designs (issue 6), pure Rust
//! (plotters' SVG backend; no fonts or system libraries).
//!
//! One file per figure kind, each with a `*_data` function (compute what is
//! drawn, serialisable), a `render_*` function (draw saved data) and a
//! `*_figure` convenience doing both:
//! - [`sensitivity`]: |S(jω)| in dB with the Eq. 11 and Eq. 16 prototypes,
//!   M_s, Ω₁ and Ω_a (Grauer Figs. 6, 9);
//! - [`nyquist`]: L(jω) with the unit circle, −1, the s_m disk and the
//!   margin points (Fig. 3);
//! - [`nichols`]: |L| in dB against arg L with the M_s contour, the Eq. 7
//!   contours, the ±6 dB / ±45° exclusion region, the disk margin's
//!   excluded region and the margin points;
//! - [`cloud`]: M_s against p_u with Stein's curves and the fitted lines
//!   (Figs. 4(b), 7, 10);
//! - [`schedule`]: a scheduled envelope's gains (k_p, k_i[, k_d]) against a
//!   scheduling variable: the law at each case beside each case's own
//!   optimum (the independent design of that case alone);
//! - [`convergence`]: M_s of a design against outer evaluation, inner
//!   iteration and wall time;
//! - [`step`]: closed-loop step responses (y and the actuator demand u)
//!   of several loops side by side;
//! - [`tradeoff`]: achieved M_s against Ω₁ beside Stein's estimate and the floor;
//! - [`profile`]: the Dolan–Moré performance profile of the optimizer
//!   benchmark (ρ_s(τ) per outer method, log τ).
//!
//! The sensitivity, Nyquist and Nichols figures draw any [`LoopResponse`]:
//! a continuous loop on s = jω, or a discrete loop on z = e^{jωT} up to
//! its Nyquist frequency π/T (without the prototype fits).
//!
//! Every figure is 800 × 500 px, axes labelled with units, one legend below
//! the plot, styles distinct in greyscale (see [`common`]). [`FigureData`]
//! gathers the data of several figures; the CLI saves it beside the SVGs so
//! `waterbed plot` can re-render a run without recomputing it.

pub mod cloud;
pub mod common;
pub mod convergence;
pub mod nichols;
pub mod nyquist;
pub mod profile;
pub mod response;
pub mod schedule;
pub mod sensitivity;
pub mod step;
pub mod tradeoff;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use cloud::{
    cloud_data, cloud_figure, render_cloud, CloudData, CloudLineData, SteinCurve, MAX_STEIN_CURVES,
    STEIN_FIG4B,
};
pub use common::{Figure, Mark, PanelInfo, SeriesInfo, SeriesKind, HEIGHT, WIDTH};
pub use convergence::{
    convergence_data, convergence_figures, design_trace, render_convergence, ConvergenceData,
    DesignTrace, InnerPoint, TracePoint,
};
pub use nichols::{
    nichols_data, nichols_figure, render_nichols, NicholsData, NicholsDisk, NicholsPlotOptions,
    NicholsPoint,
};
pub use nyquist::{
    nyquist_data, nyquist_figure, render_nyquist, GainMarginPoint, NyquistData, NyquistPlotOptions,
    PhaseMarginPoint,
};
pub use profile::{profile_figure, PROFILE_FIGURE};
pub use response::LoopResponse;
pub use schedule::{
    render_schedule_gains, schedule_gains_data, schedule_gains_figure, GainCase, GainCurvePoint,
    ScheduleGainsData, GAINS_FIGURE,
};
pub use sensitivity::{
    render_sensitivity, sensitivity_data, sensitivity_figure, IdealCurve, RealizableCurve,
    SensitivityData, SensitivityPlotOptions,
};
pub use tradeoff::{tradeoff_figure, TradeoffPoint};

use crate::analysis::AnalysisReport;
use crate::design::{DesignProblem, DesignReport, EnvelopeOutcome};
use crate::error::{Error, Result};
use crate::job::PreparedEnvelope;
use crate::limits::CloudPoint;
use crate::lti::OpenLoop;

/// Value of [`FigureData::format`].
pub const FIGURE_DATA_FORMAT: &str = "waterbed-figures/1";

/// The data of several figures, as saved by `--plot` (`<command>.figures.json`)
/// and read back by `waterbed plot`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FigureData {
    /// Always [`FIGURE_DATA_FORMAT`].
    pub format: String,
    /// The sensitivity figure's data.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensitivity: Option<SensitivityData>,
    /// The Nyquist figure's data.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nyquist: Option<NyquistData>,
    /// The Nichols chart's data.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nichols: Option<NicholsData>,
    /// The (p_u, M_s) cloud figure's data.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cloud: Option<CloudData>,
    /// The scheduled gains figure's data (`gains`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gains: Option<ScheduleGainsData>,
    /// The convergence figures' data.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub convergence: Option<ConvergenceData>,
    /// The trade-off figure's points.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tradeoff: Option<Vec<TradeoffPoint>>,
}

impl Default for FigureData {
    fn default() -> Self {
        FigureData {
            format: FIGURE_DATA_FORMAT.into(),
            sensitivity: None,
            nyquist: None,
            nichols: None,
            cloud: None,
            gains: None,
            convergence: None,
            tradeoff: None,
        }
    }
}

impl FigureData {
    /// Renders every figure the data holds, in the order sensitivity,
    /// nyquist, nichols, cloud, gains, convergence (two), tradeoff. Errors name the
    /// section.
    pub fn render(&self) -> Result<Vec<Figure>> {
        if self.format != FIGURE_DATA_FORMAT {
            return Err(Error::invalid(
                "format",
                format!(
                    "is {:?}; this version reads {FIGURE_DATA_FORMAT:?}",
                    self.format
                ),
            ));
        }
        let mut out = Vec::new();
        if let Some(d) = &self.sensitivity {
            out.push(render_sensitivity(d).map_err(|e| e.within("sensitivity"))?);
        }
        if let Some(d) = &self.nyquist {
            out.push(render_nyquist(d).map_err(|e| e.within("nyquist"))?);
        }
        if let Some(d) = &self.nichols {
            out.push(render_nichols(d).map_err(|e| e.within("nichols"))?);
        }
        if let Some(d) = &self.cloud {
            out.push(render_cloud(d).map_err(|e| e.within("cloud"))?);
        }
        if let Some(d) = &self.gains {
            out.push(render_schedule_gains(d).map_err(|e| e.within("gains"))?);
        }
        if let Some(d) = &self.convergence {
            out.extend(render_convergence(d).map_err(|e| e.within("convergence"))?);
        }
        if let Some(d) = &self.tradeoff {
            out.push(tradeoff_figure(d)?);
        }
        if out.is_empty() {
            return Err(Error::invalid(
                "format",
                "the figure data holds no figure (sensitivity, nyquist, nichols, cloud, gains, convergence, tradeoff)",
            ));
        }
        Ok(out)
    }
}

/// Sensitivity, Nyquist and Nichols data of an analysed loop; Ω₁ and Ω_a (rad/s)
/// for the vertical lines default to the fitted ideal prototype's.
pub fn analysis_figure_data(
    l: &dyn LoopResponse,
    report: &AnalysisReport,
    omega_1: Option<f64>,
    omega_a: Option<f64>,
) -> Result<FigureData> {
    // A discrete loop's figures say they are on the unit circle.
    let on_circle = |title: &str| l.top_frequency().map(|_| title.to_string());
    let opts = SensitivityPlotOptions {
        omega_1,
        omega_a,
        title: on_circle("Sensitivity magnitude |S(e^jωT)| up to π/T (cf. Grauer Figs. 6, 9)"),
        ..SensitivityPlotOptions::default()
    };
    let nyquist = NyquistPlotOptions {
        title: on_circle("Nyquist plot of L(e^jωT), ω up to π/T, window around the unit circle"),
        ..NyquistPlotOptions::default()
    };
    let nichols = NicholsPlotOptions {
        title: on_circle("Nichols chart of L(e^jωT), ω up to π/T"),
        ..NicholsPlotOptions::default()
    };
    Ok(FigureData {
        sensitivity: Some(sensitivity_data(l, report, &opts)?),
        nyquist: Some(nyquist_data(l, report, &nyquist)?),
        nichols: Some(nichols_data(l, report, &nichols)?),
        ..FigureData::default()
    })
}

/// `sensitivity`, `nyquist` and `nichols` figures of an analysed loop (see
/// [`analysis_figure_data`]).
pub fn analysis_figures(
    l: &dyn LoopResponse,
    report: &AnalysisReport,
    omega_1: Option<f64>,
    omega_a: Option<f64>,
) -> Result<Vec<Figure>> {
    analysis_figure_data(l, report, omega_1, omega_a)?.render()
}

/// The designed open loop: the report's controller on the problem's plant.
pub fn design_open_loop(problem: &DesignProblem, report: &DesignReport) -> Result<OpenLoop> {
    let c = &report.controller;
    let mut x = vec![c.kp, c.ki];
    x.extend(c.kd);
    let theta: Vec<f64> = c.lead_zero.into_iter().chain(c.lead_pole).collect();
    let mut blocks = vec![problem
        .structure
        .to_block(&x, &theta)
        .map_err(|e| e.within("controller"))?];
    blocks.extend(problem.plant.blocks().iter().cloned());
    OpenLoop::new(blocks)
}

/// Sensitivity, Nyquist, Nichols and convergence data of a design (Ω₁ the design's,
/// Ω_a the one behind Stein's estimate in its limit report).
///
/// A digital design's figures are its loop on the unit circle (the law in z
/// on the sampled plant, by [`response::WarpedLoop`]) with the unwarped Ω₁
/// of its discrete limit report.
pub fn design_figure_data(problem: &DesignProblem, report: &DesignReport) -> Result<FigureData> {
    let l = design_open_loop(problem, report)?;
    let omega_a = report
        .limit
        .as_ref()
        .and_then(|r| r.omega_a.value_for_stein);
    let mut data = match problem.limits.w_plane_sample_time {
        Some(dt) => analysis_figure_data(
            &response::WarpedLoop { w_plane: &l, dt },
            &report.analysis,
            report.limit.as_ref().map(|r| r.omega_1),
            omega_a,
        )?,
        None => analysis_figure_data(
            &l,
            &report.analysis,
            Some(report.constraints.omega_1),
            omega_a,
        )?,
    };
    if let Some(s) = &mut data.sensitivity {
        s.title = "Designed loop: sensitivity magnitude (cf. Grauer Figs. 6, 9)".into();
    }
    data.convergence = Some(convergence_data(&[("", report)])?);
    Ok(data)
}

/// All figures of a design: `sensitivity`, `nyquist`, `nichols`, `convergence`,
/// `convergence_time`.
pub fn design_figures(problem: &DesignProblem, report: &DesignReport) -> Result<Vec<Figure>> {
    design_figure_data(problem, report)?.render()
}

/// The (p_u, M_s) points of an envelope's stable cases.
pub fn envelope_cloud_points(o: &EnvelopeOutcome) -> Vec<CloudPoint> {
    crate::design::envelope::stable_cloud_points(&o.cases)
}

/// The figures' data of an envelope run of `prepared`: the cloud of its
/// stable cases with its fit and Stein's Fig. 4(b) curves, and, given the
/// independent designs of a scheduled envelope's cases, the `gains`
/// figure over `variable` (default: the law's first; see
/// [`schedule_gains_data`]).
pub fn envelope_figure_data(
    prepared: &PreparedEnvelope,
    outcome: &EnvelopeOutcome,
    independent: Option<&EnvelopeOutcome>,
    variable: Option<&str>,
) -> Result<FigureData> {
    let points = envelope_cloud_points(outcome);
    let gains = independent
        .filter(|_| prepared.draws_gains())
        .map(|own| schedule_gains_data(prepared, outcome, own, variable))
        .transpose()?;
    Ok(FigureData {
        cloud: Some(cloud_data(&points, outcome.fit.as_ref(), &STEIN_FIG4B)?),
        gains,
        ..FigureData::default()
    })
}

fn io_error(path: &Path, e: std::io::Error) -> Error {
    Error::invalid(path.display().to_string(), format!("cannot write: {e}"))
}

/// Writes `<dir>/<name>.svg` for each figure (creating `dir`); returns the paths.
pub fn write_figures(dir: &Path, figures: &[Figure]) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
    let mut paths = Vec::with_capacity(figures.len());
    for f in figures {
        if f.name.is_empty()
            || !f
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(Error::invalid(
                "figure.name",
                format!("{:?} is not a plain file stem", f.name),
            ));
        }
        let p = dir.join(format!("{}.svg", f.name));
        std::fs::write(&p, &f.svg).map_err(|e| io_error(&p, e))?;
        paths.push(p);
    }
    Ok(paths)
}

/// Writes the figure data as `<dir>/<stem>.figures.json`; returns the path.
pub fn write_figure_data(dir: &Path, stem: &str, data: &FigureData) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
    let p = dir.join(format!("{stem}.figures.json"));
    let text =
        serde_json::to_string(data).map_err(|e| Error::numerical("figure data", e.to_string()))?;
    std::fs::write(&p, text).map_err(|e| io_error(&p, e))?;
    Ok(p)
}

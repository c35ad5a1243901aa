//! The `plots` flag of the requests: the figures of [`crate::plot`] made
//! beside the computation and returned as SVG documents (`Figure.svg`,
//! UTF-8 bytes). A figure that cannot be drawn adds a warning to the reply
//! instead of failing the call: the numbers are the product.

use super::pb;
use crate::design::{DesignProblem, DesignReport, EnvelopeOutcome, SweepPoint};
use crate::error::Result;
use crate::job::{AnalyzeJob, AnalyzeOutput, PreparedEnvelope};
use crate::limits::{CloudFit, CloudPoint};
use crate::plot::{
    analysis_figures, cloud_figure, design_figures, envelope_figure_data, tradeoff_figure, Figure,
    TradeoffPoint, STEIN_FIG4B,
};

/// Figures as proto messages.
pub fn to_pb(figures: &[Figure]) -> Vec<pb::Figure> {
    figures
        .iter()
        .map(|f| pb::Figure {
            name: f.name.clone(),
            svg: f.svg.clone().into_bytes(),
        })
        .collect()
}

/// Figures, or the warning that says why there are none.
pub fn or_warning(figures: Result<Vec<Figure>>, warnings: &mut Vec<String>) -> Vec<pb::Figure> {
    match figures {
        Ok(f) => to_pb(&f),
        Err(e) => {
            warnings.push(format!("figures not drawn: {e}"));
            Vec::new()
        }
    }
}

/// `sensitivity`, `nyquist` and `nichols` of an analysed loop (Ω₁ and Ω_a from its
/// limit section when there is one; on the unit circle for a discrete loop).
pub fn analyze(job: &AnalyzeJob, out: &AnalyzeOutput) -> Result<Vec<Figure>> {
    let (o1, oa) = match &out.limit {
        Some(r) => (Some(r.omega_1), r.omega_a.value_for_stein),
        None => (None, None),
    };
    if job.loop_spec.is_discrete() {
        let l = job.loop_spec.to_discrete_loop("loop")?;
        return analysis_figures(&l, &out.analysis, o1, oa);
    }
    let l = job.loop_spec.to_open_loop("loop")?;
    analysis_figures(&l, &out.analysis, o1, oa)
}

/// `sensitivity`, `nyquist`, `nichols`, `convergence`, `convergence_time` of a design.
pub fn design(problem: &DesignProblem, report: &DesignReport) -> Result<Vec<Figure>> {
    design_figures(problem, report)
}

/// `cloud`: the points, the fitted lines and Stein's Fig. 4(b) curves.
pub fn cloud(points: &[CloudPoint], fit: &CloudFit) -> Result<Vec<Figure>> {
    Ok(vec![cloud_figure(points, Some(fit), &STEIN_FIG4B)?])
}

/// `cloud` of an envelope's stable cases and, given the independent
/// designs of a scheduled envelope's cases, `gains` (the law's gains over
/// `gains_over`, by default its first scheduling variable, beside each
/// case's own optimum).
pub fn envelope(
    prepared: &PreparedEnvelope,
    o: &EnvelopeOutcome,
    independent: Option<&EnvelopeOutcome>,
    gains_over: Option<&str>,
) -> Result<Vec<Figure>> {
    envelope_figure_data(prepared, o, independent, gains_over)?.render()
}

/// `tradeoff` of a sweep over Ω₁.
pub fn sweep(points: &[SweepPoint]) -> Result<Vec<Figure>> {
    let t: Vec<TradeoffPoint> = points
        .iter()
        .map(|p| TradeoffPoint {
            omega_1: p.omega_1,
            ms: p.ms,
            stein: p.stein_ms,
            floor: p.floor,
        })
        .collect();
    Ok(vec![tradeoff_figure(&t)?])
}

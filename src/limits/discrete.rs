//! The distance to the limit of a discrete loop (sample time T, Nyquist
//! frequency ω_N = π/T), the unit-circle form of [`super::report`].
//!
//! On the unit circle Bode's integral has a finite band (Sung & Hara 1988):
//! ∫₀^{ω_N} ln|S(e^{jωT})| dω = (π/T)(Σ ln|λ_u| − ln|1 + L(∞)|) = π p̄_u,
//! with p̄_u = (Σ ln|λ_u| − ln|1 + L(∞)|)/T in rad/s. For a strictly proper
//! loop whose unstable poles are sampled ones, λ = e^{pT}, p̄_u is Σ Re p_u
//! itself. What changes against the continuous report:
//! - Stein's shape (Eq. 11) on [0, ω_N] — M_s·ω/Ω₁ up to Ω₁, M_s up to Ω_a,
//!   1 up to ω_N — gives Eq. 12b, so Eq. 12c holds unchanged with p̄_u and
//!   Ω_a ≤ ω_N: the Nyquist frequency is the largest available bandwidth a
//!   sampled loop has. Ω_a is the hardware limit when one is given below ω_N,
//!   else ω_N (`used_for_stein: nyquist`); no prototype is fitted.
//! - The band being finite, the achieved low band fixes a floor: with
//!   A₁ = ∫₀^Ω₁ ln|S| dω, ln M_s ≥ (π p̄_u − A₁)/(ω_N − Ω₁) for every loop
//!   with that A₁, since the rest of the integral cannot lie above ln M_s
//!   (`decomposition.ms_floor_above_omega_1`).
//! - The floors are those of [`super::discrete_floors`]: of the sampled
//!   plant when given, else of the loop.
//! - The decomposition's last band is [Ω_a, ω_N], Ω₁ is estimated by the
//!   continuous definition on the circle, and `sum_unstable_real` is the
//!   analysis' Σ ln|λ_u|/T.

use super::bandwidth::{effective_bandwidth, hardware_bandwidth, HardwareLimits};
use super::checks::positive;
use super::discrete_floors::{discrete_loop_floor, discrete_plant_floor};
use super::report::{
    checked_floor, decompose_bands, estimate_omega_1_from, log_ratio, stein_or_warn, Bands,
    LimitReport, Omega1Source, OmegaA, OmegaASource, NO_PLANT,
};
use crate::analysis::discrete::ln_sensitivity_far;
use crate::analysis::AnalysisReport;
use crate::error::{Error, Result};
use crate::lti::DiscreteLoop;

/// The report for the discrete loop `l` with its unit-circle analysis;
/// the sampled `plant` (for the floor), hardware limits (for Ω_a) and Ω₁
/// (rad/s, below π/T) are optional. Errors as [`super::limit_report`] does,
/// and for an Ω₁ at or above the Nyquist frequency.
pub fn discrete_limit_report(
    l: &DiscreteLoop,
    analysis: &AnalysisReport,
    plant: Option<&DiscreteLoop>,
    hw: &HardwareLimits,
    omega_1: Option<f64>,
) -> Result<LimitReport> {
    if !analysis.closed_loop_stable {
        return Err(Error::precondition(
            "analysis.closed_loop_stable",
            "the closed loop is unstable: the discrete Bode integral and Stein's estimate \
             assume a stabilising controller",
        ));
    }
    let ms = positive("analysis.ms", analysis.ms, "M_s")?;
    let nyquist = l.nyquist_frequency();
    let p_bar = analysis.sum_unstable_real - (1.0 + l.at_infinity()).abs().ln() / l.dt();
    let mut warnings = Vec::new();
    let (omega_1, omega_1_source) = resolve_omega_1(l, analysis, ms, omega_1, &mut warnings)?;
    let omega_a = bandwidths(hw, p_bar, omega_1, ms, nyquist, &mut warnings)?;
    let stein = stein_or_warn(p_bar, omega_1, omega_a.value_for_stein, &mut warnings);
    let floor = match plant {
        Some(p) => discrete_plant_floor(p),
        None => {
            warnings.push(NO_PLANT.into());
            discrete_loop_floor(l)
        }
    };
    let floor = checked_floor(floor, ms, &mut warnings);
    let ln_s = |w: f64| ln_sensitivity_far(l.response(w));
    let bands = Bands {
        omega_1,
        omega_a: omega_a.value_for_stein,
        stein,
        total: analysis.bode_integral.as_ref().map(|b| b.numeric * nyquist),
        theory_total: std::f64::consts::PI * p_bar,
        top: "π/T",
    };
    let mut decomposition = decompose_bands(&ln_s, analysis, &bands, &mut warnings);
    decomposition.ms_floor_above_omega_1 = decomposition
        .achieved_low
        .map(|a1| ((bands.theory_total - a1) / (nyquist - omega_1)).exp())
        .filter(|v| v.is_finite());
    if let Some(f) = decomposition.ms_floor_above_omega_1 {
        if ms < f * (1.0 - 1e-6) {
            warnings.push(format!(
                "achieved M_s = {ms} is below the floor {f} its own low band implies: the \
                 band integral is inaccurate (badly scaled model?)"
            ));
        }
    }
    Ok(LimitReport {
        sum_unstable_real: analysis.sum_unstable_real,
        omega_1,
        omega_1_source,
        omega_a,
        stein_ms: stein,
        achieved_ms: ms,
        ratio: stein.map(|s| ms / s),
        log_ratio: stein.and_then(|s| log_ratio(ms, s)),
        floor,
        decomposition,
        warnings,
        sample_time: Some(l.dt()),
    })
}

/// Ω₁ (rad/s): `given` when there is one (below π/T), else estimated from
/// the loop's M_s and its frequency.
fn resolve_omega_1(
    l: &DiscreteLoop,
    analysis: &AnalysisReport,
    ms: f64,
    given: Option<f64>,
    warnings: &mut Vec<String>,
) -> Result<(f64, Omega1Source)> {
    let nyquist = l.nyquist_frequency();
    if let Some(v) = given {
        let v = positive("omega_1", v, "the performance bandwidth Ω₁")?;
        if v >= nyquist {
            return Err(Error::invalid(
                "omega_1",
                format!(
                    "is {v} rad/s; a discrete loop's Ω₁ must lie below its Nyquist frequency \
                     π/T = {nyquist} rad/s"
                ),
            ));
        }
        return Ok((v, Omega1Source::Given));
    }
    let w_peak = analysis
        .ms_freq
        .filter(|w| *w > 0.0 && w.is_finite())
        .ok_or_else(|| {
            Error::precondition(
                "analysis.ms_freq",
                "M_s is attained at ω = 0, so Ω₁ cannot be estimated; pass omega_1",
            )
        })?;
    let (v, w) = estimate_omega_1_from(&|w| (1.0 + l.response(w)).norm(), ms, w_peak)?;
    warnings.extend(w);
    Ok((v.min(nyquist), Omega1Source::Estimated))
}

/// Ω_a of a loop with p̄_u = `p_bar`, Ω₁ and M_s = `ms` (rad/s): the
/// hardware limit below the Nyquist frequency when given, else the
/// Nyquist frequency; and the effective one.
fn bandwidths(
    hw: &HardwareLimits,
    p_bar: f64,
    omega_1: f64,
    ms: f64,
    nyquist: f64,
    warnings: &mut Vec<String>,
) -> Result<OmegaA> {
    let hardware = hardware_bandwidth(hw).map_err(|e| e.within("hardware"))?;
    let effective = match effective_bandwidth(p_bar, omega_1, ms) {
        Ok(v) => Some(v),
        Err(e) => {
            warnings.push(format!("effective Ω_a not computed: {e}"));
            None
        }
    };
    let (used, value) = match &hardware {
        Some(h) if h.value < nyquist => (OmegaASource::Hardware, h.value),
        Some(h) => {
            warnings.push(format!(
                "the hardware Ω_a = {} rad/s is not below the Nyquist frequency {nyquist} rad/s: \
                 Stein's M_s uses the Nyquist frequency",
                h.value
            ));
            (OmegaASource::Nyquist, nyquist)
        }
        None => (OmegaASource::Nyquist, nyquist),
    };
    Ok(OmegaA {
        hardware,
        effective,
        fitted: None,
        used_for_stein: Some(used),
        value_for_stein: Some(value),
        nyquist: Some(nyquist),
    })
}

//! The distance-to-limit report of one loop: how its achieved peak compares
//! with Stein's estimate (Eq. 12c), which available bandwidth that estimate
//! rests on, the rigorous floor of the plant, and where the loop puts the
//! "dirt" of Bode's integral (Eq. 8) against Stein's idealised split
//! (Eq. 12b).
//!
//! Definitions used:
//! - Ω₁ (given, or estimated): the largest frequency at which Stein's
//!   rising line M_s·ω/Ω₁ still upper-bounds |S| on (0, Ω₁]. Since |S| ≤ M_s,
//!   this is Ω₁ = M_s · min over 0 < ω ≤ ω_peak of ω/|S(jω)| (ω_peak: where
//!   M_s is attained): at that Ω₁ the line touches |S| at the minimiser and
//!   any larger Ω₁ dips below it there. Computed on a log grid of four
//!   decades below ω_peak (50 points per decade) and polished by Brent's
//!   method. Without integral action |S(0)| > 0 and the minimum sits at the
//!   bottom of the grid: the estimate is then grid-dependent and flagged.
//! - Ω_a: `hardware` (smallest hardware limit), `effective` ((πΣp_u + Ω₁)/
//!   ln M_s, the loop's own), `fitted` (the ideal prototype fit, Eq. 11,
//!   peak held at M_s). Stein's M_s uses the hardware value when given,
//!   else the fitted one (`used_for_stein` says which).
//! - ratio = achieved M_s / Stein's M_s; log_ratio = ln achieved / ln Stein
//!   (the ratio of the log-peaks, the quantity Eq. 12c is linear in).
//! - decomposition: ∫ ln|S| dω on [0, Ω₁] and [Ω₁, Ω_a] by adaptive
//!   Gauss–Kronrod (a plain panel on [0, Ω₁/1000] for the integrable ln ω
//!   singularity of an integrator, then ln ω substitution split at decades,
//!   the peak and the crossovers), and [Ω_a, ∞) as the analysis' total
//!   minus those two; beside Eq. 12b's terms at Stein's M_s.

use serde::Serialize;

use super::bandwidth::{
    effective_bandwidth, hardware_bandwidth, HardwareBandwidth, HardwareLimits,
};
use super::checks::positive;
use super::floors::{loop_floor, plant_floor, SensitivityFloor};
use super::prototype::{
    fit_ideal_loop, FitOptions, IdealFit, DEFAULT_FIT_W_MAX, DEFAULT_FIT_W_MIN,
};
use super::stein::{stein_ms, stein_terms, SteinTerms};
use crate::analysis::AnalysisReport;
use crate::error::{Error, Result};
use crate::lti::OpenLoop;
use crate::numerics::{
    brent_maximize, gauss_kronrod_adaptive, QuadratureResult, MAX_ADAPTIVE_EVALS,
};

/// Where Ω₁ came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Omega1Source {
    /// Passed in by the caller.
    Given,
    /// Estimated from the loop (see the module docs).
    Estimated,
}

/// Which Ω_a went into Stein's M_s.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OmegaASource {
    /// The smallest hardware limit.
    Hardware,
    /// The ideal-prototype fit (Eq. 11).
    Fitted,
    /// A discrete loop's Nyquist frequency π/T (no hardware limit below it).
    Nyquist,
}

/// The available bandwidths, rad/s.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OmegaA {
    /// Smallest hardware limit and its source; null when none is given.
    pub hardware: Option<HardwareBandwidth>,
    /// (π Σp_u + Ω₁)/ln M_s; null when M_s ≤ 1.
    pub effective: Option<f64>,
    /// Ideal-prototype fit (Eq. 11); null when it cannot be made.
    pub fitted: Option<IdealFit>,
    /// `hardware` or `fitted`.
    pub used_for_stein: Option<OmegaASource>,
    /// The Ω_a in Stein's M_s.
    pub value_for_stein: Option<f64>,
    /// A discrete loop's Nyquist frequency π/T, rad/s: the largest Ω_a
    /// its finite band allows (absent for a continuous loop).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nyquist: Option<f64>,
}

/// Achieved ∫ ln|S| dω by band beside Stein's Eq. 12b terms (rad/s).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Decomposition {
    /// Ω₁, rad/s: the upper edge of the low band.
    pub omega_1: f64,
    /// The Ω_a used for the band edges (Stein's); null when none.
    pub omega_a: Option<f64>,
    /// ∫₀^Ω₁ ln|S| dω (None when it is not a finite number in f64).
    pub achieved_low: Option<f64>,
    /// ∫_Ω₁^Ω_a ln|S| dω.
    pub achieved_mid: Option<f64>,
    /// ∫_Ω_a^∞ ln|S| dω = total − low − mid.
    pub achieved_high: Option<f64>,
    /// The analysis' numerical Bode integral (null when not computed).
    pub achieved_total: Option<f64>,
    /// π Σ Re p_u (Eq. 8).
    pub theory_total: f64,
    /// Eq. 12b at Stein's M_s (they sum to π Σp_u).
    pub stein: Option<SteinTerms>,
    /// A discrete loop only: the least M_s any loop with this loop's
    /// ∫₀^Ω₁ ln|S| dω can have, exp((π p̄_u − achieved_low)/(π/T − Ω₁)) —
    /// a theorem, since the band of the discrete integral is finite.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ms_floor_above_omega_1: Option<f64>,
}

/// The distance-to-limit report; field names are a contract (CLI JSON).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LimitReport {
    /// Σ Re p_u of the loop, rad/s.
    pub sum_unstable_real: f64,
    /// Ω₁, rad/s.
    pub omega_1: f64,
    /// Whether Ω₁ was given or estimated.
    pub omega_1_source: Omega1Source,
    /// The available bandwidths Ω_a and which one Stein's M_s uses.
    pub omega_a: OmegaA,
    /// Eq. 12c with Σp_u, Ω₁ and `omega_a.value_for_stein`.
    pub stein_ms: Option<f64>,
    /// The loop's M_s.
    pub achieved_ms: f64,
    /// achieved_ms / stein_ms.
    pub ratio: Option<f64>,
    /// ln achieved_ms / ln stein_ms (absent when Stein's M_s is 1: no
    /// log-peak to compare with).
    pub log_ratio: Option<f64>,
    /// Rigorous floor on M_s (and M_t) of the plant, or of the loop when no
    /// plant is given (see `floor.basis`).
    pub floor: Option<SensitivityFloor>,
    /// ∫ ln|S| dω by band beside Stein's Eq. 12b.
    pub decomposition: Decomposition,
    /// What could not be computed or looks inconsistent, in words.
    pub warnings: Vec<String>,
    /// A discrete loop's sample time T, s (absent for a continuous loop).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sample_time: Option<f64>,
}

/// ω ↦ ln|S| of a loop (ω rad/s): ln|S(jω)| or ln|S(e^{jωT})|.
pub(super) type LnS<'a> = &'a dyn Fn(f64) -> f64;

/// Ω₁ by the definition in the module docs; returns (Ω₁, warnings).
pub fn estimate_omega_1(l: &OpenLoop, ms: f64, w_peak: f64) -> Result<(f64, Vec<String>)> {
    estimate_omega_1_from(&|w| (1.0 + l.response(w)).norm(), ms, w_peak)
}

/// [`estimate_omega_1`] for any loop given by `return_difference`, ω ↦
/// |1 + L| (ω rad/s).
pub(super) fn estimate_omega_1_from(
    return_difference: &dyn Fn(f64) -> f64,
    ms: f64,
    w_peak: f64,
) -> Result<(f64, Vec<String>)> {
    positive("ms", ms, "M_s")?;
    positive("ms_freq", w_peak, "the frequency of M_s")?;
    const DECADES: f64 = 4.0;
    const PER_DECADE: usize = 50;
    let n = (DECADES as usize) * PER_DECADE + 1;
    let lo = w_peak.ln() - DECADES * std::f64::consts::LN_10;
    let hi = w_peak.ln();
    let g = |x: f64| {
        let w = x.exp();
        ms * w * return_difference(w)
    };
    let xs: Vec<f64> = (0..n)
        .map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64)
        .collect();
    let vals: Vec<f64> = xs.iter().map(|&x| g(x)).collect();
    let k = (0..n)
        .filter(|&k| vals[k].is_finite())
        .min_by(|&a, &b| vals[a].total_cmp(&vals[b]))
        .ok_or_else(|| Error::precondition("loop", "|S(jω)| is not finite below the peak"))?;
    let mut warnings = Vec::new();
    let omega_1 = if k == 0 {
        warnings.push(format!(
            "Ω₁ estimate hit the bottom of its search band ({:.4e} rad/s): |S| does not fall \
             like ω at low frequency (no integral action?), so the line M_s·ω/Ω₁ cannot bound \
             it and Ω₁ is grid-dependent; pass omega_1 explicitly",
            xs[0].exp()
        ));
        vals[0]
    } else {
        let (_, v) = brent_maximize(|x| -g(x), xs[k - 1], xs[(k + 1).min(n - 1)], 1e-12);
        (-v).min(vals[k])
    };
    Ok((omega_1, warnings))
}

/// ∫ₐᵇ ln|S| dω in u = ln ω, split at decades and at `splits` (rad/s):
/// (value, whether a piece hit the quadrature's evaluation cap).
fn integrate_log(ln_s: LnS, a: f64, b: f64, splits: &[f64], scale: f64) -> (f64, bool) {
    let mut edges = vec![a, b];
    let mut w = a;
    // Decades over at most the whole f64 range (a start at 0 has none).
    for _ in 0..700 {
        if !(w > 0.0 && w * 10.0 < b) {
            break;
        }
        w *= 10.0;
        edges.push(w);
    }
    edges.extend(splits.iter().copied().filter(|&s| s > a && s < b));
    edges.sort_by(f64::total_cmp);
    edges.dedup();
    edges
        .windows(2)
        .map(|e| {
            gauss_kronrod_adaptive(
                |u: f64| {
                    let w = u.exp();
                    ln_s(w) * w
                },
                e[0].ln(),
                e[1].ln(),
                1e-12 * scale,
                1e-10,
                40,
            )
        })
        .fold((0.0, false), |(v, capped), q: QuadratureResult| {
            (v + q.value, capped || q.evaluations >= MAX_ADAPTIVE_EVALS)
        })
}

/// ∫₀^Ω₁ ln|S| dω: a plain panel at the bottom (log singularity allowed at
/// ω = 0), then the log substitution.
fn integrate_low(ln_s: LnS, omega_1: f64, splits: &[f64], scale: f64) -> (f64, bool) {
    let eps = omega_1 * 1e-3;
    let bottom = gauss_kronrod_adaptive(ln_s, 0.0, eps, 1e-14 * scale, 1e-10, 60);
    let (rest, capped) = integrate_log(ln_s, eps, omega_1, splits, scale);
    (
        bottom.value + rest,
        capped || bottom.evaluations >= MAX_ADAPTIVE_EVALS,
    )
}

/// The fit band: the paper's [0.1, 100] rad/s at ~333 points per decade,
/// widened to reach two decades below and one above the peak.
fn fit_options(w_peak: f64) -> FitOptions {
    let w_min = DEFAULT_FIT_W_MIN.min(w_peak / 100.0);
    let w_max = DEFAULT_FIT_W_MAX.max(w_peak * 10.0);
    let points = ((w_max / w_min).log10() * 333.0).ceil() as usize + 1;
    FitOptions {
        w_min,
        w_max,
        points,
        ..FitOptions::default()
    }
}

/// ln `ms` / ln `stein` when Stein's M_s exceeds 1 and the quotient is a
/// number: at M_s = 1 there is no log-peak to compare with.
pub(super) fn log_ratio(ms: f64, stein: f64) -> Option<f64> {
    let v = ms.ln() / stein.ln();
    (stein > 1.0 && v.is_finite()).then_some(v)
}

/// The report for loop `l` with its analysis; `plant` (for the floor),
/// hardware limits (for Ω_a) and Ω₁ (rad/s) are optional. Errors when the
/// closed loop is unstable, when M_s is not attained at a finite non-zero
/// frequency (and Ω₁ must be estimated), and for invalid `omega_1` or
/// `hardware.*` values.
pub fn limit_report(
    l: &OpenLoop,
    analysis: &AnalysisReport,
    plant: Option<&OpenLoop>,
    hw: &HardwareLimits,
    omega_1: Option<f64>,
) -> Result<LimitReport> {
    let mut warnings = Vec::new();
    let st = stein_part(l, analysis, hw, omega_1, &mut warnings)?;
    let ms = st.ms;
    let stein = st.stein;
    let ratio = stein.map(|s| ms / s);
    let log_ratio = stein.and_then(|s| log_ratio(ms, s));
    let floor = floor_of(l, plant, ms, &mut warnings);
    let decomposition = decompose(
        l,
        analysis,
        st.omega_1,
        st.omega_a.value_for_stein,
        stein,
        &mut warnings,
    );
    Ok(LimitReport {
        sum_unstable_real: st.p_u,
        omega_1: st.omega_1,
        omega_1_source: st.omega_1_source,
        omega_a: st.omega_a,
        stein_ms: stein,
        achieved_ms: ms,
        ratio,
        log_ratio,
        floor,
        decomposition,
        warnings,
        sample_time: None,
    })
}

/// Stein's estimate of M_s (Eq. 12c) for loop `l` alone — the part of
/// [`limit_report`] an envelope's cases report — with the same errors;
/// `None` when Ω_a is not known or the estimate cannot be formed.
pub fn stein_estimate(
    l: &OpenLoop,
    analysis: &AnalysisReport,
    hw: &HardwareLimits,
    omega_1: Option<f64>,
) -> Result<Option<f64>> {
    Ok(stein_part(l, analysis, hw, omega_1, &mut Vec::new())?.stein)
}

/// The inputs of Stein's estimate and the estimate.
struct SteinPart {
    ms: f64,
    p_u: f64,
    omega_1: f64,
    omega_1_source: Omega1Source,
    omega_a: OmegaA,
    stein: Option<f64>,
}

fn stein_part(
    l: &OpenLoop,
    analysis: &AnalysisReport,
    hw: &HardwareLimits,
    omega_1: Option<f64>,
    warnings: &mut Vec<String>,
) -> Result<SteinPart> {
    if !analysis.closed_loop_stable {
        return Err(Error::precondition(
            "analysis.closed_loop_stable",
            "the closed loop is unstable: Bode's integral (Eq. 8) and Stein's estimate assume a \
             stabilising controller",
        ));
    }
    let ms = positive("analysis.ms", analysis.ms, "M_s")?;
    let p_u = analysis.sum_unstable_real;
    let w_peak = analysis.ms_freq.filter(|w| *w > 0.0 && w.is_finite());
    let (omega_1, omega_1_source) = resolve_omega_1(l, ms, w_peak, omega_1, warnings)?;
    let omega_a = available_bandwidths(l, hw, p_u, omega_1, ms, w_peak, warnings)?;
    let stein = stein_or_warn(p_u, omega_1, omega_a.value_for_stein, warnings);
    Ok(SteinPart {
        ms,
        p_u,
        omega_1,
        omega_1_source,
        omega_a,
        stein,
    })
}

/// Stein's M_s (Eq. 12c) at Ω_a = `omega_a` when there is one, or `None`
/// with the reason in `warnings`.
pub(super) fn stein_or_warn(
    p_u: f64,
    omega_1: f64,
    omega_a: Option<f64>,
    warnings: &mut Vec<String>,
) -> Option<f64> {
    let oa = omega_a?;
    stein_ms(p_u, omega_1, oa)
        .map_err(|e| warnings.push(format!("Stein's M_s not computed: {e}")))
        .ok()
}

/// Ω₁ (rad/s): `given` when there is one, else estimated from the loop's
/// M_s `ms` and its frequency `w_peak` (an error without one).
fn resolve_omega_1(
    l: &OpenLoop,
    ms: f64,
    w_peak: Option<f64>,
    given: Option<f64>,
    warnings: &mut Vec<String>,
) -> Result<(f64, Omega1Source)> {
    if let Some(v) = given {
        return Ok((
            positive("omega_1", v, "the performance bandwidth Ω₁")?,
            Omega1Source::Given,
        ));
    }
    let wp = w_peak.ok_or_else(|| {
        Error::precondition(
            "analysis.ms_freq",
            "M_s is not attained at a finite, non-zero frequency, so Ω₁ cannot be \
             estimated; pass omega_1",
        )
    })?;
    let (v, w) = estimate_omega_1(l, ms, wp)?;
    warnings.extend(w);
    Ok((v, Omega1Source::Estimated))
}

/// The available bandwidths (rad/s) of the loop with Σ Re p_u = `p_u`,
/// Ω₁ = `omega_1` and M_s = `ms` attained at `w_peak`, and which of them
/// Stein's M_s uses: the hardware limit when given, else the fitted one.
fn available_bandwidths(
    l: &OpenLoop,
    hw: &HardwareLimits,
    p_u: f64,
    omega_1: f64,
    ms: f64,
    w_peak: Option<f64>,
    warnings: &mut Vec<String>,
) -> Result<OmegaA> {
    let hardware = hardware_bandwidth(hw).map_err(|e| e.within("hardware"))?;
    let effective = match effective_bandwidth(p_u, omega_1, ms) {
        Ok(v) => {
            if v < omega_1 {
                warnings.push(format!(
                    "effective Ω_a = {v:.4} rad/s is below Ω₁ = {omega_1:.4} rad/s: the loop \
                     does not have the Eq. 11 shape"
                ));
            }
            Some(v)
        }
        Err(e) => {
            warnings.push(format!("effective Ω_a not computed: {e}"));
            None
        }
    };
    let fitted = match fit_ideal_loop(l, Some(ms), &fit_options(w_peak.unwrap_or(1.0))) {
        Ok(f) => Some(f),
        Err(e) => {
            warnings.push(format!("ideal prototype not fitted: {e}"));
            None
        }
    };
    let (used_for_stein, value_for_stein) = match (&hardware, &fitted) {
        (Some(h), _) => (Some(OmegaASource::Hardware), Some(h.value)),
        (None, Some(f)) => (Some(OmegaASource::Fitted), Some(f.omega_a)),
        (None, None) => {
            warnings.push(
                "no Ω_a available (no hardware limits, no fit): Stein's M_s not computed".into(),
            );
            (None, None)
        }
    };
    Ok(OmegaA {
        hardware,
        effective,
        fitted,
        used_for_stein,
        value_for_stein,
        nyquist: None,
    })
}

/// The rigorous floor of the plant, or of the loop itself without one; a
/// warning when the achieved `ms` lies below it (inconsistent inputs).
fn floor_of(
    l: &OpenLoop,
    plant: Option<&OpenLoop>,
    ms: f64,
    warnings: &mut Vec<String>,
) -> Option<SensitivityFloor> {
    let floor = match plant {
        Some(p) => plant_floor(p),
        None => {
            warnings.push(NO_PLANT.into());
            loop_floor(l)
        }
    };
    checked_floor(floor, ms, warnings)
}

/// The warning of a floor computed from the loop itself.
pub(super) const NO_PLANT: &str =
    "no plant given: the floor uses the loop's own poles and zeros and holds for this loop only";

/// The floor when it could be computed, with a warning when the achieved
/// `ms` lies below it or it could not be.
pub(super) fn checked_floor(
    floor: Result<SensitivityFloor>,
    ms: f64,
    warnings: &mut Vec<String>,
) -> Option<SensitivityFloor> {
    match floor {
        Ok(f) => {
            if ms < f.ms_floor * (1.0 - 1e-6) {
                warnings.push(format!(
                    "achieved M_s = {ms} is below the rigorous floor {}: the loop, plant or \
                     analysis are inconsistent",
                    f.ms_floor
                ));
            }
            Some(f)
        }
        Err(e) => {
            warnings.push(format!("floor not computed: {e}"));
            None
        }
    }
}

/// The achieved ∫ ln|S| dω on [0, Ω₁], [Ω₁, Ω_a] and [Ω_a, ∞) (rad/s; Ω_a
/// = `omega_a`, Stein's) beside Eq. 12b's terms at Stein's M_s `stein`.
/// A band integral of ln|S| (rad/s) when it is a finite number; otherwise
/// `None`, with a warning naming the band: a loop whose |S| under- or
/// overflows f64 on the band (a badly scaled model) has no such number.
fn finite_band(v: f64, band: &str, warnings: &mut Vec<String>) -> Option<f64> {
    if v.is_finite() {
        Some(v)
    } else {
        warnings.push(format!(
            "∫ ln|S| dω over {band} is not a finite number in f64 ({v}; |S| under- or overflows on the band: rescale the model): not reported"
        ));
        None
    }
}

fn decompose(
    l: &OpenLoop,
    analysis: &AnalysisReport,
    omega_1: f64,
    omega_a: Option<f64>,
    stein: Option<f64>,
    warnings: &mut Vec<String>,
) -> Decomposition {
    let ln_s = |w: f64| crate::analysis::ln_sensitivity(l, w);
    let bands = Bands {
        omega_1,
        omega_a,
        stein,
        total: analysis.bode_integral.as_ref().map(|b| b.numeric),
        theory_total: std::f64::consts::PI * analysis.sum_unstable_real,
        top: "∞",
    };
    decompose_bands(&ln_s, analysis, &bands, warnings)
}

/// What a decomposition splits: the band edges Ω₁ and Ω_a (rad/s), Stein's
/// M_s, the loop's achieved ∫ ln|S| dω over its whole band (`total`, None
/// when not computed) and its theoretical value, and the band's top (`∞`
/// or `π/T`) for the warnings.
pub(super) struct Bands {
    pub omega_1: f64,
    pub omega_a: Option<f64>,
    pub stein: Option<f64>,
    pub total: Option<f64>,
    pub theory_total: f64,
    pub top: &'static str,
}

/// The achieved ∫ ln|S| dω on [0, Ω₁], [Ω₁, Ω_a] and [Ω_a, top] (the last
/// as the total minus the other two) of the loop whose ln|S| is `ln_s`,
/// split also at the analysis' peak and crossovers.
pub(super) fn decompose_bands(
    ln_s: LnS,
    analysis: &AnalysisReport,
    b: &Bands,
    warnings: &mut Vec<String>,
) -> Decomposition {
    let omega_1 = b.omega_1;
    let w_peak = analysis.ms_freq.filter(|w| *w > 0.0 && w.is_finite());
    let mut splits: Vec<f64> = w_peak.into_iter().collect();
    splits.extend(analysis.phase_margins.iter().map(|m| m.freq));
    let scale = b.theory_total.abs().max(1.0);
    let (low, capped_low) = integrate_low(ln_s, omega_1, &splits, scale);
    let achieved_low = finite_band(low, "[0, Ω₁]", warnings);
    let band_a = b.omega_a.filter(|&oa| oa > omega_1);
    if b.omega_a.is_some() && band_a.is_none() {
        warnings.push("Ω_a ≤ Ω₁: the [Ω₁, Ω_a] band is empty, decomposition not split".into());
    }
    let mid = band_a.map(|oa| integrate_log(ln_s, omega_1, oa, &splits, scale));
    let achieved_mid = mid.and_then(|m| finite_band(m.0, "[Ω₁, Ω_a]", warnings));
    if capped_low || mid.is_some_and(|m| m.1) {
        warnings.push(format!(
            "the band integrals of ln|S| did not settle within {MAX_ADAPTIVE_EVALS} evaluations \
             per piece (rounding noise of a badly scaled model?): the decomposition is approximate"
        ));
    }
    let achieved_high = match (b.total, achieved_mid) {
        (Some(t), Some(m)) => achieved_low.map(|low| t - low - m),
        _ => None,
    };
    if b.total.is_none() {
        warnings.push(format!(
            "the analysis has no Bode integral (biproper loop?): the [Ω_a, {}) band is unknown",
            b.top
        ));
    }
    let stein_split = match (b.stein, band_a) {
        (Some(s), Some(oa)) => stein_terms(omega_1, oa, s).ok(),
        _ => None,
    };
    Decomposition {
        omega_1,
        omega_a: band_a,
        achieved_low,
        achieved_mid,
        achieved_high,
        achieved_total: b.total,
        theory_total: b.theory_total,
        stein: stein_split,
        ms_floor_above_omega_1: None,
    }
}

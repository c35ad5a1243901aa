//! Every gain and phase crossover of L(jω) and the margins they give.
//!
//! Crossings are bracketed on the frequency grid and polished by Brent's
//! method in ln ω to 1e-12 relative (well within the 1e-10 promised). A
//! phase crossover at ω = 0 is included when L(0) is finite and negative.

use serde::Serialize;

use super::{modulus, GridResponse};
use crate::lti::OpenLoop;
use crate::numerics::brent_root_from;

/// Relative tolerance in ω to which crossover frequencies are polished.
pub const CROSSOVER_RTOL: f64 = 1e-12;

/// Which way a gain change destabilises: `lower` (factor < 1, reducing the
/// gain by this factor reaches −1) or `upper` (increasing it does).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MarginSide {
    Lower,
    Upper,
}

/// Gain margin at a phase crossover (Im L = 0, Re L < 0).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GainMargin {
    /// 1/|L(jω_pc)|: the factor on the loop gain that puts L on −1.
    pub factor: f64,
    /// 20·log₁₀(factor), dB (negative on the lower side).
    pub db: f64,
    /// Phase-crossover frequency ω_pc, rad/s.
    pub freq: f64,
    pub side: MarginSide,
    /// The nearest margin on its side (the one that bounds the stable gain range).
    pub critical: bool,
}

/// Phase margin at a gain crossover (|L| = 1).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhaseMargin {
    /// 180° + ∠L(jω_gc), wrapped into (−180°, 180°], degrees.
    pub deg: f64,
    /// Gain-crossover frequency ω_gc, rad/s.
    pub freq: f64,
    /// Extra delay that brings this crossover onto −1: the phase margin taken
    /// in [0°, 360°) divided by ω_gc, seconds.
    pub delay_margin: f64,
    /// Smallest |phase margin| of the loop.
    pub critical: bool,
    /// Smallest delay margin of the loop.
    pub critical_delay: bool,
}

/// All crossovers of a loop.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Margins {
    pub gain_margins: Vec<GainMargin>,
    pub phase_margins: Vec<PhaseMargin>,
}

/// Finds all phase crossovers (sign changes of Im L / |L| with Re L < 0) and
/// all gain crossovers (sign changes of ln|L|) on the grid, polishes each.
pub fn crossovers(l: &OpenLoop, g: &GridResponse) -> Margins {
    let mut gms = Vec::new();
    let mut pms = Vec::new();

    // ω = 0: a loop that starts on the negative real axis.
    let l0 = l.response(0.0);
    if l0.re.is_finite() && l0.im.abs() <= 1e-12 * l0.norm() && l0.re < 0.0 {
        gms.push(gain_margin(l0, 0.0));
    }

    let sin_phase = |w: f64| {
        let v = l.response(w);
        v.im / modulus(v)
    };
    let log_mag = |w: f64| 0.5 * l.response(w).norm_sqr().ln();
    for k in 0..g.w.len().saturating_sub(1) {
        let (a, b) = (g.l[k], g.l[k + 1]);
        let (wa, wb) = (g.w[k], g.w[k + 1]);
        // Phase crossover bracket: Im L changes sign with Re L < 0 at an end.
        if a.im.signum() != b.im.signum() && (a.re < 0.0 || b.re < 0.0) {
            let (fa, fb) = (a.im / modulus(a), b.im / modulus(b));
            if let Some(w) = polish(&sin_phase, wa, wb, fa, fb) {
                let v = l.response(w);
                if v.re < 0.0 && (v.im / v.norm()).abs() < 1e-6 {
                    gms.push(gain_margin(v, w));
                }
            }
        }
        // Gain crossover bracket: |L| − 1 changes sign.
        let (ma, mb) = (a.norm_sqr() - 1.0, b.norm_sqr() - 1.0);
        if ma.is_finite() && mb.is_finite() && ma.signum() != mb.signum() {
            let (fa, fb) = (0.5 * a.norm_sqr().ln(), 0.5 * b.norm_sqr().ln());
            if let Some(w) = polish(&log_mag, wa, wb, fa, fb) {
                let v = l.response(w);
                if (v.norm() - 1.0).abs() < 1e-6 {
                    pms.push(phase_margin(v, w));
                }
            }
        }
    }
    mark_critical(&mut gms, &mut pms);
    Margins {
        gain_margins: gms,
        phase_margins: pms,
    }
}

/// Root of `f` in [wa, wb] to CROSSOVER_RTOL·wa (relative in ω); `fa`, `fb`
/// are f(wa), f(wb) (from the grid's samples: no re-evaluation). Solved in
/// ω itself: a grid interval spans a few per cent, where ω and ln ω are
/// equally good variables, and no exponential is needed per step.
fn polish<F: Fn(f64) -> f64>(f: &F, wa: f64, wb: f64, fa: f64, fb: f64) -> Option<f64> {
    brent_root_from(f, wa, wb, fa, fb, CROSSOVER_RTOL * wa)
}

fn gain_margin(v: num_complex::Complex64, w: f64) -> GainMargin {
    let factor = 1.0 / v.norm();
    GainMargin {
        factor,
        db: 20.0 * factor.log10(),
        freq: w,
        side: if factor < 1.0 {
            MarginSide::Lower
        } else {
            MarginSide::Upper
        },
        critical: false,
    }
}

fn phase_margin(v: num_complex::Complex64, w: f64) -> PhaseMargin {
    let mut deg = 180.0 + v.arg().to_degrees();
    if deg > 180.0 {
        deg -= 360.0;
    }
    let positive = if deg < 0.0 { deg + 360.0 } else { deg };
    PhaseMargin {
        deg,
        freq: w,
        delay_margin: positive.to_radians() / w,
        critical: false,
        critical_delay: false,
    }
}

fn mark_critical(gms: &mut [GainMargin], pms: &mut [PhaseMargin]) {
    let lower = gms
        .iter()
        .enumerate()
        .filter(|(_, m)| m.side == MarginSide::Lower)
        .max_by(|a, b| a.1.factor.total_cmp(&b.1.factor))
        .map(|(i, _)| i);
    let upper = gms
        .iter()
        .enumerate()
        .filter(|(_, m)| m.side == MarginSide::Upper)
        .min_by(|a, b| a.1.factor.total_cmp(&b.1.factor))
        .map(|(i, _)| i);
    for i in [lower, upper].into_iter().flatten() {
        gms[i].critical = true;
    }
    if let Some(i) = (0..pms.len()).min_by(|&a, &b| pms[a].deg.abs().total_cmp(&pms[b].deg.abs())) {
        pms[i].critical = true;
    }
    if let Some(i) =
        (0..pms.len()).min_by(|&a, &b| pms[a].delay_margin.total_cmp(&pms[b].delay_margin))
    {
        pms[i].critical_delay = true;
    }
}

//! Every gain and phase crossover of L(jω) and the margins they give.
//!
//! Crossings are bracketed on the frequency grid and polished by Brent's
//! method in ω to 1e-12 relative (well within the 1e-10 promised). A
//! phase crossover at ω = 0 is included when L(0) is finite and negative.
//! Where the grid does not resolve a delay's phase, phase crossovers are
//! counted and reported in `warnings` instead (see [`crossovers`]).

use serde::Serialize;

use super::{modulus, GridResponse};
use num_complex::Complex64;

use crate::lti::OpenLoop;
use crate::numerics::{brent_root_from, interrupt};

/// Relative tolerance in ω to which crossover frequencies are polished.
pub const CROSSOVER_RTOL: f64 = 1e-12;

/// Which way a gain change destabilises: `lower` (factor < 1, reducing the
/// gain by this factor reaches −1) or `upper` (increasing it does).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MarginSide {
    /// Reducing the loop gain by the factor (< 1) reaches −1.
    Lower,
    /// Increasing the loop gain by the factor (> 1) reaches −1.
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
    /// Whether lowering or raising the gain by `factor` reaches −1.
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
    /// in [0°, 360°) divided by ω_gc, seconds (at most f64::MAX, for a
    /// crossover below ~1e-308 rad/s).
    pub delay_margin: f64,
    /// The delay margin in samples, `delay_margin`/T (discrete loops only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub delay_margin_samples: Option<f64>,
    /// Smallest |phase margin| of the loop.
    pub critical: bool,
    /// Smallest delay margin of the loop.
    pub critical_delay: bool,
}

/// All crossovers of a loop.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Margins {
    /// One gain margin per phase crossover, in increasing frequency.
    pub gain_margins: Vec<GainMargin>,
    /// One phase margin per gain crossover, in increasing frequency.
    pub phase_margins: Vec<PhaseMargin>,
    /// What the search could not do: stretches where the grid does not
    /// resolve the delay (their phase crossovers are counted, not
    /// enumerated) and phase margins whose delay phase ω·τ is beyond double
    /// precision.
    pub warnings: Vec<String>,
}

/// A grid interval is taken to resolve the delay when the delay's phase
/// moves by at most this across it (rad): the automatic grid's steps are at
/// most π/4, and a phase that moves less than π with the rational part's few
/// degrees crosses the negative real axis at most once.
const RESOLVED_DELAY_STEP: f64 = std::f64::consts::FRAC_PI_2;

/// Relative uncertainty of a computed frequency (a few ulp): the delay's
/// phase at ω is known to ±ω·τ times this.
const FREQ_UNCERTAINTY: f64 = 1e-15;

/// Largest uncertainty of the delay's phase at a gain crossover (rad) for
/// which its phase margin is reported without a warning (0.006°).
const PHASE_UNCERTAINTY_MAX: f64 = 1e-4;

/// Grid intervals between interruption polls.
const POLL_INTERVALS: usize = 4096;

/// Largest number of unresolved stretches described one by one in the
/// warnings (the rest are summed in one more).
const MAX_STRETCH_WARNINGS: usize = 8;

/// A run of grid intervals where the delay's phase is not resolved.
struct Stretch {
    from: f64,
    to: f64,
    /// Phase crossovers in the run (estimated from the unwrapped phase).
    crossings: f64,
    /// Range of |L| at the grid points of the run.
    mag_min: f64,
    mag_max: f64,
}

/// Finds all phase crossovers (sign changes of Im L / |L| with Re L < 0) and
/// all gain crossovers (sign changes of ln|L|) on the grid, polishes each.
///
/// With a delay, phase crossovers are searched only in grid intervals
/// across which the delay's phase moves at most π/2 (elsewhere they are
/// counted, from the unwrapped phase, and reported in `warnings` with the
/// range of gain margins they would give); gain crossovers everywhere (|L|
/// does not depend on the delay). Crossings are polished to
/// [`CROSSOVER_RTOL`] relative and, with a delay, to 1e-10/τ absolute (the
/// delay's phase to 1e-10 rad where double precision allows).
pub fn crossovers(l: &OpenLoop, g: &GridResponse) -> Margins {
    let tau = l.delay();
    let mut found = Found::new();
    // ω = 0: a loop that starts on the negative real axis.
    let l0 = l.response(0.0);
    if l0.re.is_finite() && l0.im.abs() <= 1e-12 * l0.norm() && l0.re < 0.0 {
        found.add_gain_margin(l0, 0.0);
    }
    let not_finite = not_finite_points(g);
    for k in 0..g.w.len().saturating_sub(1) {
        if k % POLL_INTERVALS == POLL_INTERVALS - 1 && interrupt::requested() {
            break;
        }
        found.scan_interval(l, g, k);
    }
    let below = gain_crossover_below_grid(l, g, &|w| log_mag(l, w), &|wa| xtol(tau, wa));
    if let Some(w) = below {
        found.pms.insert(0, phase_margin(l.response(w), w));
    }
    mark_critical(&mut found.gms, &mut found.pms);
    let warnings = crossover_warnings(&found, not_finite, tau);
    Margins {
        gain_margins: found.gms,
        phase_margins: found.pms,
        warnings,
    }
}

/// sin arg L(jω) = Im L / |L| at `w` rad/s: zero at a phase crossover.
fn sin_phase(l: &OpenLoop, w: f64) -> f64 {
    let v = l.response(w);
    v.im / modulus(v)
}

/// ln|L(jω)| at `w` rad/s: zero at a gain crossover.
fn log_mag(l: &OpenLoop, w: f64) -> f64 {
    0.5 * l.response(w).norm_sqr().ln()
}

/// Tolerance (rad/s) of a crossover bracketed from `wa`: [`CROSSOVER_RTOL`]
/// relative and, with a delay τ (s), 1e-10/τ absolute.
fn xtol(tau: f64, wa: f64) -> f64 {
    if tau > 0.0 {
        (CROSSOVER_RTOL * wa).min(1e-10 / tau)
    } else {
        CROSSOVER_RTOL * wa
    }
}

/// Grid points where L(jω) is not finite: (count, lowest, highest ω).
fn not_finite_points(g: &GridResponse) -> (usize, f64, f64) {
    let mut not_finite = (0usize, f64::INFINITY, 0.0f64);
    for (&w, v) in g.w.iter().zip(&g.l) {
        if !(v.re.is_finite() && v.im.is_finite()) {
            not_finite = (not_finite.0 + 1, not_finite.1.min(w), not_finite.2.max(w));
        }
    }
    not_finite
}

/// The crossovers found so far and what the search could not list.
struct Found {
    gms: Vec<GainMargin>,
    pms: Vec<PhaseMargin>,
    /// Phase crossovers where |L| under- or overflows f64 (gain margins
    /// beyond ±6000 dB, whose factor is not representable): (count, lowest ω).
    beyond_range: (usize, f64),
    stretches: Vec<Stretch>,
}

impl Found {
    fn new() -> Self {
        Found {
            gms: Vec::new(),
            pms: Vec::new(),
            beyond_range: (0, f64::INFINITY),
            stretches: Vec::new(),
        }
    }

    /// The gain margin of a phase crossover at `w` rad/s with L = `v`, or
    /// its count when the factor is not representable.
    fn add_gain_margin(&mut self, v: Complex64, w: f64) {
        let m = gain_margin(v, w);
        if m.representable() {
            self.gms.push(m);
        } else {
            self.beyond_range = (self.beyond_range.0 + 1, self.beyond_range.1.min(w));
        }
    }

    /// The crossovers bracketed by grid interval `k`: phase crossovers
    /// where the interval resolves the delay (else the interval joins a
    /// stretch), gain crossovers everywhere.
    fn scan_interval(&mut self, l: &OpenLoop, g: &GridResponse, k: usize) {
        let tau = l.delay();
        let (a, b) = (g.l[k], g.l[k + 1]);
        let (wa, wb) = (g.w[k], g.w[k + 1]);
        let resolved = tau == 0.0 || tau * (wb - wa) <= RESOLVED_DELAY_STEP;
        if !resolved {
            add_to_stretch(&mut self.stretches, wa, wb, a, b, tau);
        } else if a.im.signum() != b.im.signum() && (a.re < 0.0 || b.re < 0.0) {
            // Phase crossover bracket: Im L changes sign with Re L < 0 at an end.
            let (fa, fb) = (a.im / modulus(a), b.im / modulus(b));
            let root = brent_root_from(|w| sin_phase(l, w), wa, wb, fa, fb, xtol(tau, wa));
            if let Some(w) = root {
                let v = l.response(w);
                if v.re < 0.0 && (v.im / v.norm()).abs() < 1e-6 {
                    self.add_gain_margin(v, w);
                }
            }
        }
        // Gain crossover bracket: |L| − 1 changes sign.
        let (ma, mb) = (a.norm_sqr() - 1.0, b.norm_sqr() - 1.0);
        if ma.is_finite() && mb.is_finite() && ma.signum() != mb.signum() {
            let (fa, fb) = (0.5 * a.norm_sqr().ln(), 0.5 * b.norm_sqr().ln());
            let root = brent_root_from(|w| log_mag(l, w), wa, wb, fa, fb, xtol(tau, wa));
            if let Some(w) = root {
                let v = l.response(w);
                if (v.norm() - 1.0).abs() < 1e-6 {
                    self.pms.push(phase_margin(v, w));
                }
            }
        }
    }
}

/// What the search could not do: the unresolved stretches, grid points
/// where L is not finite (`not_finite`: count, lowest and highest ω),
/// unrepresentable gain margins, and phase margins whose delay phase ω·τ
/// (τ = `tau`, s) is beyond double precision.
fn crossover_warnings(found: &Found, not_finite: (usize, f64, f64), tau: f64) -> Vec<String> {
    let mut warnings = stretch_warnings(&found.stretches, &found.gms);
    if not_finite.0 > 0 {
        warnings.push(format!(
            "L(jω) is not finite at {} grid points between {:.6e} and {:.6e} rad/s: crossovers \
             next to them are not searched",
            not_finite.0, not_finite.1, not_finite.2
        ));
    }
    let beyond_range = found.beyond_range;
    if beyond_range.0 > 0 {
        warnings.push(format!(
            "{} phase crossovers from {:.6e} rad/s up, where |L| is outside the f64 range \
             (gain margins beyond ±6000 dB), are not listed",
            beyond_range.0, beyond_range.1
        ));
    }
    if tau > 0.0 {
        for m in &found.pms {
            let spread = m.freq * tau * FREQ_UNCERTAINTY;
            if spread > PHASE_UNCERTAINTY_MAX {
                warnings.push(format!(
                    "phase margin at {:.6e} rad/s: the delay's phase there, ω·τ = {:.3e} rad, \
                     is known only to ±{:.1e} rad in double precision; its phase and delay \
                     margins are not meaningful",
                    m.freq,
                    m.freq * tau,
                    spread
                ));
            }
        }
    }
    warnings
}

/// A gain crossover between ω = 0 and the grid's first point: |L(0)| finite
/// and on the other side of 1 than |L| at the grid's start (e.g. a loop with
/// |L(0)| = 1 − 2e-8 that rises through 1 at 9e-5 rad/s, below a grid that
/// starts at 0.01). The bracket is found by stepping down from the grid's
/// start a decade at a time (at most 300 decades), then refined like every
/// other crossover.
fn gain_crossover_below_grid(
    l: &OpenLoop,
    g: &GridResponse,
    log_mag: &impl Fn(f64) -> f64,
    xtol: &impl Fn(f64) -> f64,
) -> Option<f64> {
    let (&w0, &v0) = (g.w.first()?, g.l.first()?);
    let l0 = l.response(0.0);
    let (m0, m_first) = (l0.norm_sqr() - 1.0, v0.norm_sqr() - 1.0);
    // |L(0)| = 1 to rounding is a crossover at ω = 0 itself, not below the grid.
    if w0 <= 0.0
        || !m0.is_finite()
        || !m_first.is_finite()
        || m0.abs() <= 64.0 * f64::EPSILON
        || m0.signum() == m_first.signum()
    {
        return None;
    }
    let mut hi = w0;
    let mut f_hi = log_mag(hi);
    for _ in 0..300 {
        let lo = hi / 10.0;
        let f_lo = log_mag(lo);
        if f_lo.signum() != f_hi.signum() {
            let w = brent_root_from(log_mag, lo, hi, f_lo, f_hi, xtol(lo))?;
            let v = l.response(w);
            return ((v.norm() - 1.0).abs() < 1e-6).then_some(w);
        }
        if lo < f64::MIN_POSITIVE * 1e10 {
            break;
        }
        hi = lo;
        f_hi = f_lo;
    }
    None
}

/// Adds the unresolved interval [wa, wb] (L = a, b at its ends) to the last
/// stretch when it continues it, else starts a new one. The crossings are
/// counted from the phase φ = ∠R − ω·τ (R the rational part, whose phase
/// moves little across a grid interval): one per 2π that φ passes.
fn add_to_stretch(
    stretches: &mut Vec<Stretch>,
    wa: f64,
    wb: f64,
    a: Complex64,
    b: Complex64,
    tau: f64,
) {
    let rational = |v: Complex64, w: f64| {
        let (sin, cos) = crate::numerics::trig::sin_cos(w * tau);
        v * Complex64::new(cos, sin)
    };
    let (ra, rb) = (rational(a, wa), rational(b, wb));
    let turn = (rb / ra).arg();
    let drop = tau * (wb - wa) - if turn.is_finite() { turn } else { 0.0 };
    // Phase below the level −π at the start, in [0, 2π).
    let above = (a.arg() + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI);
    let two_pi = 2.0 * std::f64::consts::PI;
    let crossings = if drop >= above {
        ((drop - above) / two_pi).floor() + 1.0
    } else {
        0.0
    };
    let (ma, mb) = (a.norm(), b.norm());
    match stretches.last_mut() {
        Some(s) if s.to == wa => {
            s.to = wb;
            s.crossings += crossings;
            s.mag_min = s.mag_min.min(mb);
            s.mag_max = s.mag_max.max(mb);
        }
        _ => stretches.push(Stretch {
            from: wa,
            to: wb,
            crossings,
            mag_min: ma.min(mb),
            mag_max: ma.max(mb),
        }),
    }
}

/// The warnings for the unresolved stretches: how many phase crossovers each
/// holds, the gain margins they would give, and whether any could be nearer
/// to 0 dB than the critical margins reported (judged by |L| at the grid
/// points of the stretch).
fn stretch_warnings(stretches: &[Stretch], gms: &[GainMargin]) -> Vec<String> {
    let critical = |side: MarginSide| {
        gms.iter()
            .find(|m| m.critical && m.side == side)
            .map(|m| m.factor)
    };
    let (lower, upper) = (critical(MarginSide::Lower), critical(MarginSide::Upper));
    let db = |mag: f64| -20.0 * mag.log10();
    let mut out = Vec::new();
    let mut rest = (0.0, 0usize);
    for s in stretches.iter().filter(|s| s.crossings > 0.0) {
        if out.len() >= MAX_STRETCH_WARNINGS {
            rest.0 += s.crossings;
            rest.1 += 1;
            continue;
        }
        // Upper side: |L| < 1, nearest = largest |L|; lower: |L| > 1,
        // nearest = smallest |L|.
        // |L| equal to 1e-12 is a margin equal to 1e-10 dB: not nearer.
        let nearer_upper =
            s.mag_min < 1.0 && upper.is_none_or(|f| s.mag_max.min(1.0) > (1.0 + 1e-12) / f);
        let nearer_lower =
            s.mag_max > 1.0 && lower.is_none_or(|f| s.mag_min.max(1.0) < (1.0 - 1e-12) / f);
        let verdict = if nearer_upper || nearer_lower {
            "some of them may be nearer to 0 dB than the critical margins reported"
        } else {
            "none nearer to 0 dB than the critical margins reported"
        };
        out.push(format!(
            "the delay turns about {:.3e} times between {:.6e} and {:.6e} rad/s, where the \
             grid does not resolve its phase: those ~{:.3e} phase crossovers (gain margins \
             from {:.4} dB to {:.4} dB; {verdict}) are not enumerated",
            s.crossings,
            s.from,
            s.to,
            s.crossings,
            db(s.mag_max),
            db(s.mag_min),
        ));
    }
    if rest.1 > 0 {
        out.push(format!(
            "and about {:.3e} more phase crossovers in {} more stretches where the grid does not \
             resolve the delay are not enumerated",
            rest.0, rest.1
        ));
    }
    out
}

impl GainMargin {
    /// Factor and dB both finite numbers (|L| neither under- nor overflowed).
    pub(crate) fn representable(&self) -> bool {
        self.factor.is_finite() && self.factor > 0.0 && self.db.is_finite()
    }
}

pub(crate) fn gain_margin(v: Complex64, w: f64) -> GainMargin {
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

pub(crate) fn phase_margin(v: Complex64, w: f64) -> PhaseMargin {
    let mut deg = 180.0 + v.arg().to_degrees();
    if deg > 180.0 {
        deg -= 360.0;
    }
    let positive = if deg < 0.0 { deg + 360.0 } else { deg };
    PhaseMargin {
        deg,
        freq: w,
        // A crossover below ~1e-308 rad/s: the delay margin exceeds f64 and
        // is reported as its largest value.
        delay_margin: (positive.to_radians() / w).min(f64::MAX),
        delay_margin_samples: None,
        critical: false,
        critical_delay: false,
    }
}

pub(crate) fn mark_critical(gms: &mut [GainMargin], pms: &mut [PhaseMargin]) {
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

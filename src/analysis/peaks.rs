//! Peak sensitivity M_s = max|S(jω)|, peak complementary sensitivity
//! M_t = max|T(jω)|, and the margins M_s guarantees (the paper's Eq. 7).

use num_complex::Complex64;
use serde::Serialize;

use super::{modulus, GridResponse};
use crate::lti::OpenLoop;
use crate::numerics::brent_maximize;

/// Relative tolerance in ω of the peak refinement; the peak value is then exact to
/// far better than 1e-9 relative for any peak the grid resolves.
pub const PEAK_XTOL: f64 = 1e-9;

/// A supremum over frequency and where it is attained.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Peak {
    /// The supremum, absolute (not dB).
    pub value: f64,
    /// rad/s; `None` when the supremum is approached only as ω → ∞.
    pub freq: Option<f64>,
}

/// M_s and M_t.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peaks {
    /// M_s = sup|S(jω)|.
    pub ms: Peak,
    /// M_t = sup|T(jω)|.
    pub mt: Peak,
}

/// Peak of |S| (and |T|): grid search over the local maxima, each refined by
/// Brent's maximiser in ln ω, plus candidates near lightly damped
/// `resonances` (rad/s; e.g. closed-loop pole frequencies) that a grid could
/// straddle, plus the limits ω → 0 and ω → ∞.
pub fn peak_sensitivity(l: &OpenLoop, g: &GridResponse, resonances: &[f64]) -> Peaks {
    // |S| = 1/|1 + L| and |T| = 1/|1 + 1/L|: both peaks are the reciprocal
    // distance of a curve 1 + v (v = L or 1/L) to the origin. The squared
    // distances |1 + L|² and |1 + 1/L|² = |1 + L|²/|L|², computed once:
    // the grid search needs no square root per point.
    // 1/L = conj(L)/|L|² and |1 + 1/L|² = |1 + L|²/|L|²: one division per
    // point; each array in its own (vectorisable) pass.
    let s_d2: Vec<f64> = g.l.iter().map(|v| (1.0 + v).norm_sqr()).collect();
    let r: Vec<f64> = g.l.iter().map(|v| 1.0 / v.norm_sqr()).collect();
    let inv: Vec<Complex64> = g.l.iter().zip(&r).map(|(v, &r)| v.conj() * r).collect();
    // Where |L|² overflows, |1 + L|²·(1/|L|²) is ∞·0: use |1 + 1/L|² itself.
    let t_d2: Vec<f64> = s_d2
        .iter()
        .zip(&r)
        .zip(&inv)
        .map(|((f2, r), u)| {
            let d2 = f2 * r;
            if d2.is_nan() {
                (1.0 + u).norm_sqr()
            } else {
                d2
            }
        })
        .collect();
    let s_top = grid_top(&s_d2);
    let t_top = grid_top(&t_d2);
    let s_bounds = interval_bounds(&g.l, &s_d2, s_top.0);
    let t_bounds = interval_bounds(&inv, &t_d2, t_top.0);
    let s_mag = |v: Complex64| 1.0 / modulus(1.0 + v);
    let t_mag = |v: Complex64| {
        let t2 = v.norm_sqr() / (1.0 + v).norm_sqr();
        if t2.is_finite() {
            t2.sqrt()
        } else {
            modulus(v) / modulus(1.0 + v)
        }
    };
    // With more integrators than differentiators |L(0)| = ∞: S(0) = 0, T(0) = 1.
    let l_inf = limit_at_infinity(l);
    Peaks {
        ms: peak_of(
            l,
            g,
            resonances,
            s_mag,
            (s_top, &s_bounds),
            (0.0, s_mag(l_inf)),
        ),
        mt: peak_of(
            l,
            g,
            resonances,
            t_mag,
            (t_top, &t_bounds),
            (1.0, t_mag(l_inf)),
        ),
    }
}

/// sup |S(jω) + c| over ω with c = (σ − 1)/2 (the disk margin's
/// sensitivity at skew σ; σ = 1 gives |S|, σ = −1 gives |T|), by the same
/// grid search, interval bounds and Brent refinement as M_s: S + c =
/// 1/(1 + v) with v = ((1 − c)L − c)/((1 + c) + cL), a Möbius image of the
/// sampled curve L, so the bound on 1/|1 + v| between samples applies.
pub fn peak_disk_sensitivity(
    l: &OpenLoop,
    g: &GridResponse,
    resonances: &[f64],
    skew: f64,
) -> Peak {
    let c = 0.5 * (skew - 1.0);
    let v: Vec<Complex64> =
        g.l.iter()
            .map(|&x| ((1.0 - c) * x - c) / ((1.0 + c) + c * x))
            .collect();
    let d2: Vec<f64> = v.iter().map(|x| (1.0 + x).norm_sqr()).collect();
    let top = grid_top(&d2);
    let bounds = interval_bounds(&v, &d2, top.0);
    let mag = |x: Complex64| {
        let m = modulus((1.0 + c) + c * x) / modulus(1.0 + x);
        if m.is_nan() {
            // |L| = ∞ (an integrator at ω = 0): S + c = c.
            c.abs()
        } else {
            m
        }
    };
    // As ω → ∞ a biproper loop behind a delay winds on |L| = |k|, where
    // |S + c|² is a ratio of linear functions of cos φ: its supremum is at
    // L = ±|k|.
    let at_infinity = if l.relative_degree() == 0 && l.delay() > 0.0 {
        let k = (l.num().leading() / l.den().leading()).abs();
        mag(Complex64::new(k, 0.0)).max(mag(Complex64::new(-k, 0.0)))
    } else {
        mag(limit_at_infinity(l))
    };
    peak_of(
        l,
        g,
        resonances,
        mag,
        (top, &bounds),
        (c.abs(), at_infinity),
    )
}

/// (max over the grid of 1/√d2, its index): the first smallest squared
/// distance (NaN and ∞ never win; (0, 0) when nothing is finite).
fn grid_top(d2: &[f64]) -> (f64, usize) {
    let mut best = f64::INFINITY;
    let mut k_best = 0;
    for (k, &d) in d2.iter().enumerate() {
        if d < best {
            best = d;
            k_best = k;
        }
    }
    (1.0 / best.sqrt(), k_best)
}

/// Most grid intervals refined per peak (a safeguard; a typical loop needs 1–4).
const MAX_REFINED_INTERVALS: usize = 256;

/// Upper bounds of 1/|1 + v| on each interval of the sampled curve v.
///
/// Between samples 1 + v stays near its chord: an arc that turns by θ
/// bulges by tan(θ/4)/2 of the chord. θ is estimated from the turn between
/// this chord and its neighbours (the bulge ×1.5 for safety, plus a floor), so smooth
/// stretches get tight bounds and stretches where a delay turns L by up to
/// 45° per step (the auto grid's limit) get wide ones; then
/// |1 + v| ≥ (distance of the chord to 0) − bulge on the interval.
///
/// Returns (bound, interval index) for the intervals whose bound exceeds
/// `top` (the best grid value), in increasing index: only those can hide a
/// higher peak. `d2` holds |1 + v|².
fn interval_bounds(v: &[Complex64], d2: &[f64], top: f64) -> Vec<(f64, usize)> {
    let n = v.len();
    let chord = |k: usize| v[k + 1] - v[k];
    // tan(θ/4) of the turn θ between chords k and k + 1, from the product
    // p = b·ā (|p| cos θ = Re p, |p| sin θ = Im p) without trigonometry.
    let quarter_tan = |k: usize| -> f64 {
        let p = chord(k + 1) * chord(k).conj();
        let m = modulus(p);
        if !(m > 0.0 && m.is_finite()) {
            return 0.0;
        }
        let denom = m + p.re;
        if denom <= 1e-12 * m {
            return 1.0; // θ = π
        }
        let half = p.im.abs() / denom; // tan(θ/2)
        half / (1.0 + (1.0 + half * half).sqrt())
    };
    let c = 1.0 / top;
    let n_chords = n.saturating_sub(1);
    // Screen: an arc that turns less than 180° stays within 1.5 chord
    // lengths of its ends, so an interval with min|1 + v| − 1.5·len ≥ 1/top
    // cannot beat the grid. First without square roots — (c + 1.5·len)² is
    // at most 2c² + 4.5·len² and at most 1.15c² + 17.25·len² (from
    // 3c·len ≤ 1.5(0.1c² + 10·len²)), the latter tight for the short chords
    // near a peak, so either squared test is sufficient — then exactly on the
    // few intervals left.
    let (c2, n_pts) = (c * c, n_chords + 1);
    let mut survivors: Vec<usize> = Vec::new();
    for (k, ((a, b), (da, db))) in v[..n_chords]
        .iter()
        .zip(&v[1..n_pts])
        .zip(d2[..n_chords].iter().zip(&d2[1..n_pts]))
        .enumerate()
    {
        let (dx, dy) = (b.re - a.re, b.im - a.im);
        let len2 = dx * dx + dy * dy;
        let near = da.min(*db);
        let far = (2.0 * c2 + 4.5 * len2).min(1.15 * c2 + 17.25 * len2);
        if near < far || near.is_nan() || far.is_nan() {
            survivors.push(k);
        }
    }
    let mut out = Vec::new();
    for k in survivors {
        let len = chord(k).norm_sqr().sqrt();
        if d2[k].min(d2[k + 1]).sqrt() - 1.5 * len >= c {
            continue;
        }
        let (fa, fb) = (1.0 + v[k], 1.0 + v[k + 1]);
        // The bulge below is at most (1.5·tan(π/4)/2 + 1e-3)·len: an interval
        // that cannot beat the grid even with it needs no turn estimates.
        let chord_distance = chord_distance_sqr(fa, fb).sqrt();
        if chord_distance - 0.751 * len >= c {
            continue;
        }
        let before = if k > 0 { quarter_tan(k - 1) } else { 0.0 };
        let after = if k + 1 < n_chords {
            quarter_tan(k)
        } else {
            0.0
        };
        let bulge = (1.5 * before.max(after) / 2.0 + 1e-3) * len;
        let low = chord_distance - bulge;
        let b = 1.0 / low.max(1e-300);
        let b = if b.is_finite() { b } else { f64::MAX };
        if b > top {
            out.push((b, k));
        }
    }
    out
}

/// Squared distance from the origin to the segment [a, b].
fn chord_distance_sqr(a: Complex64, b: Complex64) -> f64 {
    let d = b - a;
    let len2 = d.norm_sqr();
    if len2 == 0.0 {
        return a.norm_sqr();
    }
    let t = (-(a.re * d.re + a.im * d.im) / len2).clamp(0.0, 1.0);
    (a + d * t).norm_sqr()
}

/// Supremum of `mag(L(jω))` given its largest grid value and index
/// `grid_top` and the grid intervals whose upper bound of it exceeds that
/// value, with those bounds (from [`interval_bounds`]).
/// `at_infinite_gain` is its value where |L| = ∞ (ω → 0 with an
/// integrator) and `at_infinity` its supremum as ω → ∞ (∞ for an improper
/// closed loop).
fn peak_of<M: Fn(Complex64) -> f64>(
    l: &OpenLoop,
    g: &GridResponse,
    resonances: &[f64],
    mag: M,
    (grid_top, bounds): ((f64, usize), &[(f64, usize)]),
    (at_infinite_gain, at_infinity): (f64, f64),
) -> Peak {
    // Searched in ω itself (brackets span a few grid intervals, a few per
    // cent, where ω and ln ω are equally good variables; no exponential per
    // step), to PEAK_XTOL relative.
    let f = |w: f64| mag(l.response(w));
    let mut best = Peak {
        value: 0.0,
        freq: None,
    };
    let consider = |best: &mut Peak, value: f64, freq: Option<f64>| {
        if value.is_finite() && value > best.value {
            *best = Peak { value, freq };
        }
    };
    // Limits: ω → 0 (finite L(0) only) and ω → ∞.
    let l0 = l.response(0.0);
    if l0.re.is_finite() && l0.im.is_finite() {
        consider(&mut best, mag(l0), Some(0.0));
    } else {
        consider(&mut best, at_infinite_gain, Some(0.0));
    }
    // 1 + L(∞) = 0 (an improper closed loop): |S| and |T| grow without
    // bound as ω → ∞, whatever the grid shows.
    if at_infinity == f64::INFINITY {
        return Peak {
            value: f64::INFINITY,
            freq: None,
        };
    }
    consider(&mut best, at_infinity, None);
    let (top, k_top) = grid_top;
    consider(&mut best, top, Some(g.w[k_top]));
    // Branch and bound: the intervals whose bound exceeds the best grid
    // value are refined by Brent's maximiser, most promising first, until no
    // remaining bound can beat the best value found.
    // A candidate's neighbouring intervals that are candidates too join its
    // bracket: a peak near a grid point is then found by one search instead
    // of two, the first of which would crawl to its bracket's end.
    let mut cands = bounds.to_vec();
    cands.sort_by(|a, b| b.0.total_cmp(&a.0));
    let is_cand = |k: usize| bounds.binary_search_by_key(&k, |c| c.1).is_ok();
    let mut covered: Vec<usize> = Vec::new();
    for (b, k) in cands.into_iter().take(MAX_REFINED_INTERVALS) {
        if b <= best.value {
            break;
        }
        if covered.contains(&k) {
            continue;
        }
        let first = if k > 0 && is_cand(k - 1) { k - 1 } else { k };
        let last = if is_cand(k + 1) { k + 1 } else { k };
        covered.extend(first..=last);
        let (wa, wb) = (g.w[first], g.w[last + 1]);
        let (w, v) = brent_maximize(f, wa, wb, PEAK_XTOL * wa);
        consider(&mut best, v, Some(w));
    }
    for &wr in resonances.iter().filter(|w| w.is_finite() && **w > 0.0) {
        let (w, v) = brent_maximize(f, wr * 0.98, wr * 1.02, PEAK_XTOL * wr);
        consider(&mut best, v, Some(w));
    }
    best
}

/// The value of L on the imaginary axis as ω → ∞, exactly: 0 for a strictly
/// proper loop, the ratio k of leading coefficients for a biproper one; with
/// a delay (L winds on the circle |L| = |k|) the point −|k| of that circle,
/// where both |S| and |T| take their supremum.
fn limit_at_infinity(l: &OpenLoop) -> Complex64 {
    if l.relative_degree() > 0 {
        return Complex64::new(0.0, 0.0);
    }
    let k = l.num().leading() / l.den().leading();
    if l.delay() > 0.0 {
        Complex64::new(-k.abs(), 0.0)
    } else {
        Complex64::new(k, 0.0)
    }
}

/// Margins guaranteed by a peak sensitivity M_s (the paper's Eq. 7).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GuaranteedMargins {
    /// Eq. 7a: upper gain margin ≥ M_s/(M_s − 1), dB. `None` (unbounded) for M_s ≤ 1.
    pub gain_margin_upper_db: Option<f64>,
    /// Eq. 7b: lower gain margin ≤ M_s/(M_s + 1), dB (negative).
    pub gain_margin_lower_db: f64,
    /// Eq. 7c: phase margin ≥ 2·asin(1/(2M_s)), degrees (180° for M_s ≤ 1/2).
    pub phase_margin_deg: f64,
}

/// Eq. 7 bounds from M_s. M_s = ∞ (a closed-loop pole on the imaginary
/// axis) guarantees nothing: 0 dB both ways and 0°.
pub fn guaranteed_margins(ms: f64) -> GuaranteedMargins {
    if ms.is_infinite() {
        return GuaranteedMargins {
            gain_margin_upper_db: Some(0.0),
            gain_margin_lower_db: 0.0,
            phase_margin_deg: 0.0,
        };
    }
    let upper = if ms > 1.0 {
        Some(20.0 * (ms / (ms - 1.0)).log10())
    } else {
        None
    };
    GuaranteedMargins {
        gain_margin_upper_db: upper,
        gain_margin_lower_db: 20.0 * (ms / (ms + 1.0)).log10(),
        phase_margin_deg: (2.0 * (1.0 / (2.0 * ms)).min(1.0).asin()).to_degrees(),
    }
}

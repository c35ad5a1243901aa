//! Frequency grids (rad/s).
//!
//! The automatic grid ([`FrequencyGrid::auto`]) is a log-spaced grid over
//! the loop's characteristic range, plus a ladder of points around every
//! lightly damped pole or zero pair (spacing proportional to its decay rate
//! σ = |Re p|, so no resonance is narrower than the grid), plus, with a
//! delay, points that resolve the delay's phase (at most π/4 rad apart)
//! where it matters — everywhere when that fits in [`MAX_AUTO_POINTS`], in
//! windows around the critical frequencies otherwise (see
//! [`FrequencyGrid::auto`]).

use super::open_loop::OpenLoop;
use crate::error::{Error, Result};
use crate::numerics::{brent_root_from, interrupt};

/// Largest number of grid points accepted from a user.
pub const MAX_GRID_POINTS: usize = 100_000;

/// Largest number of points of an automatic grid: its log-spaced part is
/// capped at [`MAX_GRID_POINTS`], the resonance ladders add at most
/// ~60 points per pole or zero pair, and the delay's fill takes what is left.
pub const MAX_AUTO_POINTS: usize = 200_000;

/// Points the delay's fill may take when it cannot resolve the delay
/// everywhere and resolves it in windows: the windows around the critical
/// frequencies hold the margins that matter, the crossings between them
/// are counted in `warnings` either way, and a larger fill only lists more
/// of the ~6 dB gain margins a fast delay repeats (0.5/(s+1)·e^{−s·1e8}:
/// ~25 000 with 200 000 points, at twice the time).
pub const MAX_WINDOWED_FILL: usize = 80_000;

/// |L| below which the automatic grid with a delay ends (gain margins beyond
/// 100 dB are not searched), and below which the delay's corner 1/τ is not
/// a characteristic frequency of the loop.
pub const NEGLIGIBLE_GAIN: f64 = 1e-5;

/// Largest delay phase ω·τ (rad) up to which the automatic grid resolves the
/// delay: one ulp of ω (2.2e-16·ω) moves the phase by at most 2.2e-7 rad
/// there, so a phase crossover is still located to well within the 1e-6
/// accepted by the crossover search. Beyond it the crossings are not
/// computable in double precision at all.
pub const MAX_RESOLVED_DELAY_PHASE: f64 = 1e9;

/// Largest number of windows in which the delay is resolved when it cannot
/// be resolved everywhere.
const MAX_DELAY_WINDOWS: usize = 32;

/// Strictly increasing positive frequencies in rad/s.
#[derive(Debug, Clone, PartialEq)]
pub struct FrequencyGrid {
    w: Vec<f64>,
}

impl FrequencyGrid {
    /// `points` log-spaced frequencies from `w_min` to `w_max` inclusive.
    pub fn log(w_min: f64, w_max: f64, points: usize) -> Result<Self> {
        if !(w_min.is_finite() && w_min > 0.0) {
            return Err(Error::invalid(
                "grid.w_min",
                format!("is {w_min}; must be a positive finite frequency"),
            ));
        }
        if !(w_max.is_finite() && w_max > w_min) {
            return Err(Error::invalid(
                "grid.w_max",
                format!("is {w_max}; must be finite and greater than w_min = {w_min}"),
            ));
        }
        if !(2..=MAX_GRID_POINTS).contains(&points) {
            return Err(Error::invalid(
                "grid.points",
                format!("is {points}; must be between 2 and {MAX_GRID_POINTS}"),
            ));
        }
        let (a, b) = (w_min.ln(), w_max.ln());
        let step = (b - a) / (points - 1) as f64;
        let mut w: Vec<f64> = (0..points).map(|k| (a + step * k as f64).exp()).collect();
        // The ends exactly as given (exp(ln(f64::MAX)) rounds to ∞), and
        // every point within them.
        for x in w.iter_mut() {
            *x = x.clamp(w_min, w_max);
        }
        w[0] = w_min;
        w[points - 1] = w_max;
        w.dedup();
        if w.len() < 2 {
            return Err(Error::invalid(
                "grid.w_max",
                format!("is {w_max}: too close to w_min = {w_min} for distinct points"),
            ));
        }
        Ok(FrequencyGrid { w })
    }

    /// User-given frequencies: positive, finite, strictly increasing.
    pub fn custom(w: Vec<f64>) -> Result<Self> {
        if w.len() < 2 || w.len() > MAX_GRID_POINTS {
            return Err(Error::invalid(
                "grid.w",
                format!(
                    "has {} points; must have between 2 and {MAX_GRID_POINTS}",
                    w.len()
                ),
            ));
        }
        for (i, &x) in w.iter().enumerate() {
            if !(x.is_finite() && x > 0.0) {
                return Err(Error::invalid(
                    format!("grid.w[{i}]"),
                    format!("is {x}; must be positive and finite"),
                ));
            }
            if i > 0 && x <= w[i - 1] {
                return Err(Error::invalid(
                    format!("grid.w[{i}]"),
                    "frequencies must be strictly increasing",
                ));
            }
        }
        Ok(FrequencyGrid { w })
    }

    /// Automatic grid for the searches (margins, peaks, the Bode integral).
    ///
    /// - Range: two decades below the slowest characteristic frequency of
    ///   the loop ([`characteristic_range`]) and two above the fastest; with a
    ///   delay the top is cut where |L| has fallen below [`NEGLIGIBLE_GAIN`]
    ///   (gain margins beyond 100 dB), at least one decade above the fastest
    ///   frequency. `per_decade` log-spaced points per decade (at least 50
    ///   points, at most [`MAX_GRID_POINTS`]).
    /// - Resonances: around every pole or zero pair p whose decay rate
    ///   σ = |Re p| is below the log spacing at ω₀ = Im p, the points
    ///   ω₀ and ω₀ ± k·σ for k = 1/4, 1/2, 1, 2, 4, … up to the log spacing
    ///   (σ floored at 1e-9·|p|): between neighbours the resonance's phase
    ///   moves less than 20° and |L| by less than a factor ~2, so no band
    ///   where |L| > 1 and no phase crossover falls between two points, for
    ///   damping ratios down to 1e-6 and below.
    /// - Delay τ: points are added so that no step exceeds π/(4τ) rad/s (the
    ///   delay's phase then moves less than 45° between points and no
    ///   crossover is skipped), up to ω·τ = `MAX_RESOLVED_DELAY_PHASE`. When
    ///   that needs more than [`MAX_AUTO_POINTS`] in all, the delay is
    ///   resolved only in windows of equal size: from the lowest frequency
    ///   where it needs points upwards, and around every gain crossover and
    ///   every local extremum of |L| on the log grid (at most 32 windows;
    ///   between them |L| is monotone, so the phase crossovers nearest to
    ///   0 dB on each side — the critical gain margins — lie in a window).
    ///   The crossover search reports the crossings it could not enumerate in
    ///   the stretches between windows (`crate::analysis::crossovers`).
    pub fn auto(l: &OpenLoop, per_decade: usize) -> Self {
        let (lo, hi) = characteristic_range(l);
        // Far inside f64's range, so that the log grid and its ratios are
        // well defined whatever the corners.
        let w_min = (lo / 100.0).max(1e-300);
        let tau = l.delay();
        let mut w_max = (hi * 100.0).min(1e300).max(w_min * 10.0);
        if tau > 0.0 {
            w_max = delay_grid_top(l, hi, w_min, w_max, tau);
        }
        // Difference of logarithms: w_max/w_min itself may overflow (up to 1e600).
        let decades = w_max.log10() - w_min.log10();
        let wanted = (decades * per_decade as f64)
            .ceil()
            .min(MAX_GRID_POINTS as f64);
        let points = (wanted as usize + 1).clamp(50, MAX_GRID_POINTS);
        // The range is valid by construction (0 < w_min < w_max).
        let (a, b) = (w_min.ln(), w_max.ln());
        let step = (b - a) / (points - 1) as f64;
        let log = log_spaced(a, step, points);
        let ladders = resonance_ladders(l, step, w_min, w_max);
        let base = if ladders.is_empty() {
            log
        } else {
            merge_points(&log, &ladders)
        };
        if tau == 0.0 {
            return FrequencyGrid { w: base };
        }
        FrequencyGrid {
            w: delay_fill(l, base, tau),
        }
    }

    /// The frequencies, rad/s, strictly increasing.
    pub fn as_slice(&self) -> &[f64] {
        &self.w
    }
    /// Number of frequencies.
    pub fn len(&self) -> usize {
        self.w.len()
    }
    /// Whether the grid has no frequency (never true for a constructed grid).
    pub fn is_empty(&self) -> bool {
        self.w.is_empty()
    }
    /// Lowest frequency, rad/s.
    pub fn first(&self) -> f64 {
        self.w[0]
    }
    /// Highest frequency, rad/s.
    pub fn last(&self) -> f64 {
        self.w[self.w.len() - 1]
    }
}

/// Top of the automatic grid of a loop with delay τ: the first of 10, 20,
/// 50, 100, 200, … × `hi` where |L| ≤ [`NEGLIGIBLE_GAIN`] (phase crossovers
/// beyond have gain margins above 100 dB), but not beyond where the delay's
/// fill (8 points per turn of ωτ) would take half of [`MAX_AUTO_POINTS`]
/// nor beyond 1e300; `w_max` (100·`hi`) when |L| is already negligible
/// there or the budget allows no more.
fn delay_grid_top(l: &OpenLoop, hi: f64, w_min: f64, w_max: f64, tau: f64) -> f64 {
    let fill_limit = (MAX_AUTO_POINTS / 2) as f64 * std::f64::consts::FRAC_PI_4 / tau;
    let factors = [10.0, 20.0, 50.0]
        .into_iter()
        .chain(std::iter::successors(Some(100.0f64), |f| Some(f * 2.0)));
    let mut top = w_max;
    for f in factors {
        let w = hi * f;
        if w > 1e300 {
            break;
        }
        if w > w_min && l.response(w).norm() <= NEGLIGIBLE_GAIN {
            return w.max(w_min * 10.0);
        }
        if w >= w_max {
            if w > fill_limit {
                break;
            }
            top = w;
        }
    }
    top
}

/// exp(a + k·step) for k = 0..points: exactly computed exponentials at every
/// eighth point and at the last, the points between as that value times
/// exp(j·step), j < 8 (within ~2 ulp of the exponential, so the ratio of
/// neighbours stays constant to ~1e-15) at about a quarter of the cost.
fn log_spaced(a: f64, step: f64, points: usize) -> Vec<f64> {
    const BLOCK: usize = 8;
    let mut ratio = [1.0; BLOCK];
    for (j, r) in ratio.iter_mut().enumerate().skip(1) {
        *r = (step * j as f64).exp();
    }
    let mut w = Vec::with_capacity(points);
    let mut k = 0;
    while k < points {
        let base = (a + step * k as f64).exp();
        for r in ratio.iter().take(points - k) {
            w.push(base * r);
        }
        k += BLOCK;
    }
    if points > 1 {
        w[points - 1] = (a + step * (points - 1) as f64).exp();
    }
    w
}

/// Most rungs of one resonance ladder (k = 1/4 … 2⁶²; σ ≥ 1e-9·|p| needs ~32).
const MAX_LADDER_RUNGS: usize = 64;

/// The resonance points of [`FrequencyGrid::auto`] (sorted, inside
/// (w_min, w_max)): ω₀ and ω₀ ± k·σ, k = 1/4, 1/2, 1, … while k·σ is below
/// the log spacing ω₀·step, for every pole or zero with Im p > 0 whose
/// σ = |Re p| is below that spacing. At most 2·⌈log₂(4·step·10⁹)⌉ + 1 ≈ 60
/// points per pair (σ is floored at 1e-9·|p|).
fn resonance_ladders(l: &OpenLoop, step: f64, w_min: f64, w_max: f64) -> Vec<f64> {
    let mut out = Vec::new();
    for p in l.poles().iter().chain(l.zeros()) {
        let w0 = p.im;
        if !(w0 > w_min && w0 < w_max && p.re.is_finite()) {
            continue;
        }
        let reach = w0 * step;
        if p.re.abs() >= reach {
            continue;
        }
        // On the axis L is infinite (pole) or zero (zero) at ω₀ itself.
        if p.re != 0.0 {
            out.push(w0);
        }
        // σ also floored at the smallest normal number: 1e-9·|p| underflows
        // to 0 for |p| below ~5e-315, and the ladder must still end.
        let sigma = p.re.abs().max(1e-9 * p.norm()).max(f64::MIN_POSITIVE);
        let mut k = 0.25;
        for _ in 0..MAX_LADDER_RUNGS {
            if k * sigma > reach {
                break;
            }
            out.push(w0 - k * sigma);
            out.push(w0 + k * sigma);
            k *= 2.0;
        }
    }
    out.retain(|&w| w > w_min && w < w_max);
    out.sort_by(f64::total_cmp);
    out
}

/// The union of two sorted point sets, strictly increasing; a point of
/// `extra` within 1e-12 (relative) of a point already taken is dropped, so
/// the log grid's points all stay.
fn merge_points(log: &[f64], extra: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(log.len() + extra.len());
    let (mut i, mut j) = (0, 0);
    let near = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs());
    while i < log.len() || j < extra.len() {
        let take_log = j >= extra.len() || (i < log.len() && log[i] <= extra[j]);
        if take_log {
            // An extra point just below this log point was taken: replace it.
            if out.last().is_some_and(|&x| near(x, log[i])) {
                out.pop();
            }
            out.push(log[i]);
            i += 1;
        } else {
            let x = extra[j];
            j += 1;
            if out.last().is_none_or(|&y| !near(x, y) && x > y)
                && (i >= log.len() || !near(x, log[i]))
            {
                out.push(x);
            }
        }
    }
    out
}

/// Points needed between a and b for steps of at most `max_step` below
/// `w_top` (as f64: it can exceed any integer type).
fn fill_need(a: f64, b: f64, max_step: f64, w_top: f64) -> f64 {
    if b - a <= max_step || a >= w_top {
        return 0.0;
    }
    (((b.min(w_top) - a) / max_step).ceil() - 1.0).max(0.0)
}

/// The delay's fill of [`FrequencyGrid::auto`] on the (log + resonance)
/// grid `base`: steps of at most π/(4τ) up to ω·τ = [`MAX_RESOLVED_DELAY_PHASE`],
/// everywhere when the grid stays within [`MAX_AUTO_POINTS`], else in
/// windows ([`delay_windows`]).
fn delay_fill(l: &OpenLoop, base: Vec<f64>, tau: f64) -> Vec<f64> {
    let max_step = std::f64::consts::FRAC_PI_4 / tau;
    let w_top = MAX_RESOLVED_DELAY_PHASE / tau;
    let budget = MAX_AUTO_POINTS.saturating_sub(base.len());
    let need: f64 = base
        .windows(2)
        .map(|p| fill_need(p[0], p[1], max_step, w_top))
        .sum();
    if need == 0.0 {
        return base;
    }
    let (windows, budget) = if need <= budget as f64 {
        (vec![(base[0], w_top)], budget)
    } else {
        let budget = budget.min(MAX_WINDOWED_FILL);
        (delay_windows(l, &base, max_step, w_top, budget), budget)
    };
    let mut w = Vec::with_capacity(base.len() + budget.min(need as usize));
    let mut win = 0;
    let mut added = 0usize;
    for (k, pair) in base.windows(2).enumerate() {
        let (a, b) = (pair[0], pair[1]);
        w.push(a);
        // A coarse poll: the fill of one interval is at most `budget` points.
        if k % 1024 == 0 && interrupt::requested() {
            w.extend_from_slice(&base[k + 1..]);
            return w;
        }
        if b - a <= max_step || a >= w_top {
            continue;
        }
        while win < windows.len() && windows[win].1 <= a {
            win += 1;
        }
        for &(c, d) in windows[win..].iter().take_while(|x| x.0 < b) {
            let (x0, x1) = (c.max(a), d.min(b).min(w_top));
            // Points x0 + j·max_step strictly inside (a, b), at least 1e-12
            // (relative) from b.
            let mut j = if x0 > a { 0.0 } else { 1.0 };
            loop {
                let x = x0 + j * max_step;
                if x >= x1 || x >= b * (1.0 - 1e-12) || added >= budget {
                    break;
                }
                w.push(x);
                added += 1;
                j += 1.0;
            }
        }
    }
    w.push(base[base.len() - 1]);
    w
}

/// The vertex of the parabola through (ln ωᵢ, ln|L|ᵢ), i = 0, 1, 2 (an
/// interior extremum at the middle point), clamped to [ω₀, ω₂].
fn extremum(w: &[f64], mag: &[f64]) -> f64 {
    let x: Vec<f64> = w.iter().map(|v| v.ln()).collect();
    let y: Vec<f64> = mag.iter().map(|v| v.ln()).collect();
    let (d01, d12) = ((y[1] - y[0]) / (x[1] - x[0]), (y[2] - y[1]) / (x[2] - x[1]));
    let curvature = (d12 - d01) / (x[2] - x[0]);
    if !(curvature.is_finite() && curvature != 0.0) {
        return w[1];
    }
    // p(x) = y1 + s·(x − x1) + c·(x − x0)(x − x1)-form vertex.
    let vertex = 0.5 * (x[0] + x[1]) - d01 / (2.0 * curvature);
    vertex.clamp(x[0], x[2]).exp()
}

/// Windows (sorted, disjoint ω-intervals) in which [`delay_fill`] resolves
/// the delay when it cannot everywhere: one from the lowest frequency of
/// `base` where the delay needs points, one around each gain crossover of
/// |L| on `base` and each local extremum of |L| (those nearest to 0 dB first,
/// [`MAX_DELAY_WINDOWS`] in all), each `budget / windows` points wide.
fn delay_windows(
    l: &OpenLoop,
    base: &[f64],
    max_step: f64,
    w_top: f64,
    budget: usize,
) -> Vec<(f64, f64)> {
    let mag: Vec<f64> = l.response_on(base).iter().map(|v| v.norm()).collect();
    let start = base
        .windows(2)
        .position(|p| fill_need(p[0], p[1], max_step, w_top) > 0.0)
        .unwrap_or(0);
    // (distance from 0 dB, frequency) of the centred windows.
    let mut anchors: Vec<(f64, f64)> = Vec::new();
    for k in start..base.len().saturating_sub(1) {
        if base[k] >= w_top {
            break;
        }
        let (ma, mb) = (mag[k] - 1.0, mag[k + 1] - 1.0);
        if ma.is_finite() && mb.is_finite() && (ma < 0.0) != (mb < 0.0) {
            // The crossover itself (a window can be narrower than a log step).
            let ln_mag = |w: f64| l.response(w).norm().ln();
            let (fa, fb) = (mag[k].ln(), mag[k + 1].ln());
            let w = brent_root_from(ln_mag, base[k], base[k + 1], fa, fb, 1e-9 * base[k])
                .unwrap_or(base[k]);
            anchors.push((0.0, w));
        }
        if k > start {
            // Changes within 1e-10 (relative) are rounding, not an extremum.
            let tol = 1e-10 * mag[k];
            let (d0, d1) = (mag[k] - mag[k - 1], mag[k + 1] - mag[k]);
            if (d0 > tol && d1 < -tol) || (d0 < -tol && d1 > tol) {
                anchors.push((
                    mag[k].ln().abs(),
                    extremum(&base[k - 1..=k + 1], &mag[k - 1..=k + 1]),
                ));
            }
        }
    }
    anchors.sort_by(|a, b| a.0.total_cmp(&b.0));
    anchors.truncate(MAX_DELAY_WINDOWS - 1);
    let per_window = (budget / (anchors.len() + 1)) as f64;
    let half = 0.5 * per_window * max_step;
    let mut windows: Vec<(f64, f64)> = anchors.iter().map(|&(_, w)| (w - half, w + half)).collect();
    windows.push((base[start], base[start] + 2.0 * half));
    windows.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut merged: Vec<(f64, f64)> = Vec::with_capacity(windows.len());
    for (c, d) in windows {
        match merged.last_mut() {
            Some(last) if c <= last.1 => last.1 = last.1.max(d),
            _ => merged.push((c, d)),
        }
    }
    merged
}

/// (slowest, fastest) characteristic frequency of a loop, rad/s: the
/// non-zero pole and zero moduli, the frequencies where the low- and
/// high-frequency asymptotes of |L| cross 1, and 1/τ for a delay when the
/// delay matters where |L| is not negligible: 1/τ at most the fastest of the
/// others (the delay turns inside the loop's own range), or
/// |L(j/τ)| ≥ [`NEGLIGIBLE_GAIN`] (a tiny delay whose phase only moves where
/// |L| < 1e-5 changes no margin within 100 dB and is not a corner).
/// Computed once when the loop is built.
pub fn characteristic_range(l: &OpenLoop) -> (f64, f64) {
    l.characteristic_range()
}

/// [`characteristic_range`] from scratch (for [`OpenLoop::new`]).
pub(crate) fn compute_characteristic_range(l: &OpenLoop) -> (f64, f64) {
    let mut corners: Vec<f64> = l
        .poles()
        .iter()
        .chain(l.zeros())
        .map(|z| z.norm())
        .filter(|&m| m > 1e-12 && m.is_finite())
        .collect();
    // High-frequency asymptote |a_r| / ω^r = 1.
    let r = l.relative_degree();
    if r > 0 {
        let a = l.expansion_at_infinity(r as usize + 1);
        let ar = a[r as usize].abs();
        if ar > 0.0 {
            corners.push(ar.powf(1.0 / r as f64));
        }
    }
    // Low-frequency asymptote: L ≈ c·s^{−m} for m integrators.
    let m = l.poles().iter().filter(|p| p.norm() <= 1e-12).count() as i32
        - l.zeros().iter().filter(|z| z.norm() <= 1e-12).count() as i32;
    if m > 0 {
        let n = l.num().coeffs();
        let d = l.den().coeffs();
        let dn = d.iter().rev().find(|&&c| c != 0.0).copied().unwrap_or(1.0);
        let nn = n.iter().rev().find(|&&c| c != 0.0).copied().unwrap_or(1.0);
        let c = (nn / dn).abs();
        if c > 0.0 && c.is_finite() {
            corners.push(c.powf(1.0 / m as f64));
        }
    }
    corners.retain(|c| c.is_finite() && *c > 0.0);
    let (mut lo, mut hi) = if corners.is_empty() {
        (1.0, 1.0)
    } else {
        (
            corners.iter().cloned().fold(f64::INFINITY, f64::min),
            corners.iter().cloned().fold(0.0, f64::max),
        )
    };
    let tau = l.delay();
    if tau > 0.0 {
        let corner = 1.0 / tau;
        if corner.is_finite() && (corner <= hi || l.response(corner).norm() >= NEGLIGIBLE_GAIN) {
            lo = lo.min(corner);
            hi = hi.max(corner);
        }
    }
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_grids_are_rejected() {
        assert!(FrequencyGrid::log(0.0, 1.0, 10).is_err());
        assert!(FrequencyGrid::log(1.0, 1.0, 10).is_err());
        assert!(FrequencyGrid::log(1.0, 10.0, 1).is_err());
        assert!(FrequencyGrid::custom(vec![1.0, 0.5]).is_err());
        let g = FrequencyGrid::log(0.1, 10.0, 3).unwrap();
        assert!((g.as_slice()[1] - 1.0).abs() < 1e-15);
    }
}

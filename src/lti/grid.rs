//! Frequency grids (rad/s).

use super::open_loop::OpenLoop;
use crate::error::{Error, Result};

/// Largest number of grid points accepted from a user.
pub const MAX_GRID_POINTS: usize = 100_000;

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
        let w = (0..points).map(|k| (a + step * k as f64).exp()).collect();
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

    /// Automatic range: two decades below the slowest characteristic
    /// frequency of the loop (non-zero pole and zero moduli, 1/τ for a delay,
    /// and the frequencies where the low- and high-frequency asymptotes of |L|
    /// cross 1) and two above the fastest, `per_decade` log-spaced points per
    /// decade. With a delay the top is cut where |L| has fallen below 10⁻⁵
    /// (gain margins beyond 100 dB), at least one decade above the fastest
    /// frequency, and points are added so that no step exceeds π/(4τ) rad/s:
    /// the delay's phase then moves less than 45° between points and no
    /// crossover is skipped.
    pub fn auto(l: &OpenLoop, per_decade: usize) -> Self {
        let (lo, hi) = characteristic_range(l);
        let w_min = lo / 100.0;
        let tau = l.delay();
        let mut w_max = hi * 100.0;
        if tau > 0.0 {
            for f in [10.0, 20.0, 50.0] {
                if l.response(hi * f).norm() <= 1e-5 {
                    w_max = hi * f;
                    break;
                }
            }
        }
        let decades = (w_max / w_min).log10();
        let points = ((decades * per_decade as f64).ceil() as usize + 1).clamp(50, MAX_GRID_POINTS);
        // The range is valid by construction (0 < lo ≤ hi).
        let (a, b) = (w_min.ln(), w_max.ln());
        let step = (b - a) / (points - 1) as f64;
        let log = log_spaced(a, step, points);
        if tau == 0.0 {
            return FrequencyGrid { w: log };
        }
        let max_step = std::f64::consts::FRAC_PI_4 / tau;
        let mut w = Vec::with_capacity(points);
        for pair in log.windows(2) {
            w.push(pair[0]);
            let gap = pair[1] - pair[0];
            if gap > max_step {
                let extra = (gap / max_step).ceil() as usize;
                for k in 1..extra {
                    w.push(pair[0] + gap * k as f64 / extra as f64);
                }
            }
            if w.len() >= MAX_GRID_POINTS - 1 {
                break;
            }
        }
        w.push(log[log.len() - 1]);
        FrequencyGrid { w }
    }

    pub fn as_slice(&self) -> &[f64] {
        &self.w
    }
    pub fn len(&self) -> usize {
        self.w.len()
    }
    pub fn is_empty(&self) -> bool {
        self.w.is_empty()
    }
    pub fn first(&self) -> f64 {
        self.w[0]
    }
    pub fn last(&self) -> f64 {
        self.w[self.w.len() - 1]
    }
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

/// (slowest, fastest) characteristic frequency of a loop, rad/s: the
/// non-zero pole and zero moduli, 1/τ for a delay, and the frequencies where
/// the low- and high-frequency asymptotes of |L| cross 1. Computed once when
/// the loop is built.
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
    if l.delay() > 0.0 {
        corners.push(1.0 / l.delay());
    }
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
    if corners.is_empty() {
        return (1.0, 1.0);
    }
    let lo = corners.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = corners.iter().cloned().fold(0.0, f64::max);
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

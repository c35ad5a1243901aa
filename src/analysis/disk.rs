//! Disk margins (Seiler, Packard & Gahinet, "An introduction to disk
//! margins", IEEE Control Systems Magazine 40(5), 2020; MATLAB's
//! `diskmargin`, python-control's `disk_margins`): the largest disk of
//! simultaneous gain and phase perturbations f of the loop, L → f·L, that
//! the closed loop tolerates.
//!
//! At skew σ the perturbations are f = (1 + (1 − σ)δ/2)/(1 − (1 + σ)δ/2)
//! with |δ| < α, and the loop stays stable for every such f iff α <
//! α_max = 1/‖S + (σ − 1)/2‖∞. σ = 0 is the balanced disk (gain up and
//! down by the same factor), σ = 1 the disk M_s alone guarantees (Eq. 7:
//! α_max = 1/M_s), σ = −1 the one M_t guarantees (α_max = 1/M_t).
//!
//! The disk meets the real axis at γ_min = (2 − α(1 − σ))/(2 + α(1 + σ))
//! and γ_max = (2 + α(1 − σ))/(2 − α(1 + σ)): the gain margins it
//! guarantees. Its phase margin is the angle where the unit circle leaves
//! it, φ_m = arccos((1 + γ_min γ_max)/(γ_min + γ_max)).

use serde::Serialize;

use super::peaks::peak_disk_sensitivity;
use super::{GridResponse, Peak};
use crate::error::{Error, Result};
use crate::lti::OpenLoop;

/// The skews of a report when none are asked for: the balanced disk.
pub const DEFAULT_DISK_SKEWS: [f64; 1] = [0.0];
/// Most skews one analysis reports.
pub const MAX_DISK_SKEWS: usize = 16;

/// The disk margin at one skew.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DiskMargin {
    /// The skew σ (0: balanced).
    pub skew: f64,
    /// α_max = 1/‖S + (σ − 1)/2‖∞ (0 for an unstable closed loop; ∞ where
    /// S + (σ − 1)/2 ≡ 0, e.g. L = 1 at σ = 0: `"Infinity"` in the JSON).
    pub alpha: f64,
    /// Where ‖S + (σ − 1)/2‖∞ is attained, rad/s (`None`: approached only
    /// as ω → ∞, or an unstable loop).
    pub freq: Option<f64>,
    /// [lower, upper] gain margin the disk guarantees, dB: 20·log10 of
    /// γ_min and γ_max, −∞ / +∞ where the disk reaches gain 0 or ∞
    /// (`"-Infinity"` / `"Infinity"` in the reports' JSON).
    pub gain_margin_db: [f64; 2],
    /// Phase margin the disk guarantees, degrees (180 when the disk holds
    /// the whole unit circle).
    pub phase_margin_deg: f64,
}

/// Checks the skews asked for: at most [`MAX_DISK_SKEWS`], each finite.
/// Errors name `field[i]`.
pub fn check_skews(skews: &[f64], field: &str) -> Result<()> {
    if skews.len() > MAX_DISK_SKEWS {
        return Err(Error::invalid(
            field,
            format!("has {} skews; the limit is {MAX_DISK_SKEWS}", skews.len()),
        ));
    }
    for (i, s) in skews.iter().enumerate() {
        if !s.is_finite() {
            return Err(Error::invalid(
                format!("{field}[{i}]"),
                format!("is {s}; a skew is a finite number (0: balanced)"),
            ));
        }
    }
    Ok(())
}

/// The disk margin of L at each skew of `skews`, from its grid response
/// (the peak refined as M_s is, to the same precision; `resonances` as
/// there). An unstable closed loop tolerates no disk: α = 0, margins 0.
pub fn disk_margins(
    l: &OpenLoop,
    g: &GridResponse,
    resonances: &[f64],
    skews: &[f64],
    stable: bool,
) -> Vec<DiskMargin> {
    skews
        .iter()
        .map(|&skew| {
            disk_of_peak(skew, stable, || {
                peak_disk_sensitivity(l, g, resonances, skew)
            })
        })
        .collect()
}

/// The disk at `skew` whose size is 1/sup|S + (σ − 1)/2|, the supremum
/// from `peak` (called only for a `stable` loop: an unstable closed loop
/// tolerates no disk, α = 0).
pub(crate) fn disk_of_peak(skew: f64, stable: bool, peak: impl FnOnce() -> Peak) -> DiskMargin {
    if !stable {
        return disk_of(skew, 0.0, None);
    }
    let peak = peak();
    let alpha = if peak.value > 0.0 {
        1.0 / peak.value
    } else {
        f64::INFINITY
    };
    disk_of(skew, alpha, peak.freq)
}

/// The margins of the disk of size `alpha` at skew `skew`.
pub fn disk_of(skew: f64, alpha: f64, freq: Option<f64>) -> DiskMargin {
    let (gain_margin_db, phase_margin_deg) = disk_gain_phase(alpha, skew);
    DiskMargin {
        skew,
        alpha,
        freq,
        gain_margin_db,
        phase_margin_deg,
    }
}

/// Gain margins [lower, upper] (dB) and phase margin (degrees) of the
/// disk of size α at skew σ.
pub fn disk_gain_phase(alpha: f64, skew: f64) -> ([f64; 2], f64) {
    if alpha.is_nan() || alpha <= 0.0 {
        return ([0.0, 0.0], 0.0);
    }
    let gamma_min = (2.0 - alpha * (1.0 - skew)) / (2.0 + alpha * (1.0 + skew));
    let den = 2.0 - alpha * (1.0 + skew);
    let lower = if gamma_min > 0.0 {
        20.0 * gamma_min.log10()
    } else {
        f64::NEG_INFINITY
    };
    // den ≤ 0: the disk holds f = ∞, so every gain increase.
    if den <= 0.0 || !alpha.is_finite() {
        // The boundary is then a line (den = 0, where φ_m = arccos γ_min)
        // or a circle around the origin's side of the axis.
        let phase = if den == 0.0 && gamma_min.abs() < 1.0 {
            gamma_min.acos().to_degrees()
        } else {
            180.0
        };
        return ([lower, f64::INFINITY], phase);
    }
    let gamma_max = (2.0 + alpha * (1.0 - skew)) / den;
    let cos_phi = (1.0 + gamma_min * gamma_max) / (gamma_min + gamma_max);
    let phase = if cos_phi.abs() < 1.0 {
        cos_phi.acos().to_degrees()
    } else {
        // The unit circle never leaves the disk.
        180.0
    };
    ([lower, 20.0 * gamma_max.log10()], phase)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::guaranteed_margins;

    /// σ = 1 is the disk M_s guarantees: the margins of Eq. 7.
    #[test]
    fn skew_one_is_eq7() {
        for ms in [1.2, 1.5, 2.0, 3.7] {
            let ([lo, hi], pm) = disk_gain_phase(1.0 / ms, 1.0);
            let g = guaranteed_margins(ms);
            assert!((lo - g.gain_margin_lower_db).abs() < 1e-12, "{lo}");
            assert!(
                (hi - g.gain_margin_upper_db.expect("finite")).abs() < 1e-12,
                "{hi}"
            );
            assert!((pm - g.phase_margin_deg).abs() < 1e-10, "{pm}");
        }
    }

    /// The balanced disk: gain margins symmetric in dB, and α = 2 · tan(φ/2)
    /// (Seiler et al., Eq. 13: γ = (2 + α)/(2 − α), φ = 2·atan(α/2)).
    #[test]
    fn balanced_disk_is_symmetric() {
        for alpha in [0.1, 0.5, 0.9, 1.5] {
            let ([lo, hi], pm) = disk_gain_phase(alpha, 0.0);
            assert!((lo + hi).abs() < 1e-12, "{lo} {hi}");
            let gamma: f64 = (2.0 + alpha) / (2.0 - alpha);
            assert!((hi - 20.0 * gamma.log10()).abs() < 1e-12);
            assert!(
                (pm - (2.0 * (alpha / 2.0).atan()).to_degrees()).abs() < 1e-10,
                "{pm}"
            );
        }
        // α = 2: the disk is the half-plane Re f > 0.
        let ([lo, hi], pm) = disk_gain_phase(2.0, 0.0);
        assert_eq!((lo, hi), (f64::NEG_INFINITY, f64::INFINITY));
        assert!((pm - 90.0).abs() < 1e-12);
        // No disk for an unstable loop.
        assert_eq!(disk_gain_phase(0.0, 0.0), ([0.0, 0.0], 0.0));
    }

    #[test]
    fn skews_are_checked() {
        check_skews(&[0.0, -0.5, 1.0], "disk_skews").expect("valid");
        let e = check_skews(&[0.0, f64::NAN], "disk_skews").expect_err("NaN");
        assert_eq!(e.field(), Some("disk_skews[1]"));
        let e = check_skews(&[0.0; 17], "disk_skews").expect_err("too many");
        assert_eq!(e.field(), Some("disk_skews"));
    }
}

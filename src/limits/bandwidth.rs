//! The available bandwidth Ω_a (rad/s): from hardware limits, and the
//! effective value a finished loop actually uses.
//!
//! Hardware (Grauer §III.D): Stein took the lowest of several hardware
//! limits — structural modes, flight-computer sampling, actuators — as Ω_a.
//! The paper shows the X-29's 40 rad/s came from neither the structure
//! (first modes near 70 rad/s) nor sampling, but from the 20.2 rad/s
//! actuator pole together with lead compensation; at conceptual design the
//! actuator pole itself would have been the (conservative) choice (§III.E).
//!
//! Sampling rule: a digital loop cannot shape |S| close to its Nyquist
//! frequency. The paper's X-29 example runs each axis at 40 Hz, a Nyquist
//! frequency of 20 Hz ≈ 126 rad/s, "sufficient for control based on standard
//! rules of thumb" (its Refs. 30, 31: Lewis; Franklin, Powell & Workman).
//! Those texts ask for a sample rate several to tens of times the closed-loop
//! bandwidth. We default to Ω_a,sample = 2π f_s / 10 — a tenth of the
//! sample rate in rad/s, i.e. a fifth of the Nyquist frequency: 25 rad/s at
//! 40 Hz, 50 rad/s at 80 Hz (Stein's "30 or 40 rad/s" at 80 Hz lies between
//! this and the Nyquist frequency). `sample_divisor` changes the 10; it must
//! be ≥ 2 (2 is the Nyquist frequency itself).
//!
//! Effective Ω_a (§III.D, "effective available bandwidth"): Eq. 12c solved
//! for Ω_a with the loop's own M_s, Σp_u and Ω₁: (π Σp_u + Ω₁)/ln M_s.

use serde::{Deserialize, Serialize};

use super::checks::{finite_result, ms_above_one, non_negative, positive};
use crate::error::{Error, Result};

/// Default divisor of the sampling rule: Ω_a,sample = 2π f_s / 10.
pub const DEFAULT_SAMPLE_DIVISOR: f64 = 10.0;

/// What the hardware allows; every field optional. Frequencies in rad/s,
/// the sample rate in Hz.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HardwareLimits {
    /// Actuator bandwidth, e.g. the first-order ram pole (20.2 rad/s on the
    /// X-29 stabilator, Eq. 13), rad/s.
    #[serde(default)]
    pub actuator_bandwidth: Option<f64>,
    /// Frequency of the first structural mode, rad/s.
    #[serde(default)]
    pub structural_mode: Option<f64>,
    /// Control-law sample rate per axis, Hz.
    #[serde(default)]
    pub sample_rate_hz: Option<f64>,
    /// An Ω_a known by other means, rad/s (one more candidate).
    #[serde(default)]
    pub available_bandwidth: Option<f64>,
    /// Divisor of the sampling rule Ω_a,sample = 2π f_s / divisor; default 10.
    #[serde(default)]
    pub sample_divisor: Option<f64>,
}

/// Where a bandwidth limit comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BandwidthSource {
    /// [`HardwareLimits::actuator_bandwidth`].
    Actuator,
    /// [`HardwareLimits::structural_mode`].
    StructuralMode,
    /// [`HardwareLimits::sample_rate_hz`] by the sampling rule 2π f_s / divisor.
    Sampling,
    /// [`HardwareLimits::available_bandwidth`].
    Given,
}

/// One hardware limit, rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BandwidthCandidate {
    /// Which limit.
    pub source: BandwidthSource,
    /// Its bandwidth, rad/s.
    pub value: f64,
}

/// The binding (smallest) hardware limit and all candidates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HardwareBandwidth {
    /// Ω_a = the smallest candidate, rad/s.
    pub value: f64,
    /// The candidate that binds.
    pub source: BandwidthSource,
    /// Every limit given, in the order actuator, structural mode, given, sampling.
    pub candidates: Vec<BandwidthCandidate>,
}

/// Ω_a from hardware: the smallest of the given limits (the sample rate
/// converted by the sampling rule). `None` when no limit is given. Errors
/// name the field (`actuator_bandwidth`, …) for non-positive or non-finite
/// values and for a divisor below 2.
pub fn hardware_bandwidth(hw: &HardwareLimits) -> Result<Option<HardwareBandwidth>> {
    let divisor = match hw.sample_divisor {
        None => DEFAULT_SAMPLE_DIVISOR,
        Some(d) => {
            if !d.is_finite() || d < 2.0 {
                return Err(Error::invalid(
                    "sample_divisor",
                    format!(
                        "is {d}; must be finite and ≥ 2 (2π f_s / 2 is already the Nyquist \
                         frequency)"
                    ),
                ));
            }
            d
        }
    };
    let mut candidates = Vec::new();
    let fields = [
        (
            hw.actuator_bandwidth,
            "actuator_bandwidth",
            BandwidthSource::Actuator,
            "an actuator bandwidth",
        ),
        (
            hw.structural_mode,
            "structural_mode",
            BandwidthSource::StructuralMode,
            "a structural-mode frequency",
        ),
        (
            hw.available_bandwidth,
            "available_bandwidth",
            BandwidthSource::Given,
            "an available bandwidth",
        ),
    ];
    for (value, field, source, what) in fields {
        if let Some(v) = value {
            candidates.push(BandwidthCandidate {
                source,
                value: positive(field, v, what)?,
            });
        }
    }
    if let Some(fs) = hw.sample_rate_hz {
        let fs = positive("sample_rate_hz", fs, "a sample rate")?;
        candidates.push(BandwidthCandidate {
            source: BandwidthSource::Sampling,
            value: 2.0 * std::f64::consts::PI * fs / divisor,
        });
    }
    let best = candidates
        .iter()
        .copied()
        .min_by(|a, b| a.value.total_cmp(&b.value));
    Ok(best.map(|b| HardwareBandwidth {
        value: b.value,
        source: b.source,
        candidates,
    }))
}

/// The loop's effective available bandwidth, rad/s: Eq. 12c solved for Ω_a
/// with its own peak, (π Σp_u + Ω₁)/ln M_s. Errors if M_s ≤ 1.
///
/// Unlike [`super::stein_omega_a`] (a design question) this is a diagnostic
/// and is returned even when it falls below Ω₁; the report warns then.
pub fn effective_bandwidth(p_u: f64, omega_1: f64, ms: f64) -> Result<f64> {
    non_negative("p_u", p_u, "the sum of unstable pole real parts")?;
    positive("omega_1", omega_1, "the performance bandwidth Ω₁")?;
    ms_above_one("ms", ms)?;
    let omega_a = (std::f64::consts::PI * p_u + omega_1) / ms.ln();
    finite_result("ms", omega_a, "the effective Ω_a")
}

//! Stein's back-of-the-envelope estimate (Grauer, Eqs. 11–12) and the
//! peak-sensitivity levels at which Eq. 7 guarantees classical margins.
//!
//! Stein idealises |S(jω)| as the straight lines of Eq. 11: M_s·ω/Ω₁ up to
//! the performance bandwidth Ω₁, the plateau M_s up to the available
//! bandwidth Ω_a, and 1 beyond. Putting that shape into Bode's integral
//! (Eq. 8) gives Eq. 12b,
//!
//! Ω₁(ln M_s − 1) + (Ω_a − Ω₁) ln M_s + 0 = π Σ p_u,
//!
//! hence Eq. 12c, M_s = exp((π Σ p_u + Ω₁)/Ω_a). The paper writes π p_u for
//! the single short-period pole of Eq. 10; with several unstable poles the
//! right-hand side of Eq. 8 is π Σ Re p_u, which is what `p_u` means here.
//!
//! Units: p_u, Ω₁, Ω_a in rad/s; M_s dimensionless (absolute, not dB).
//! Eq. 11 needs Ω₁ ≤ Ω_a (the plateau [Ω₁, Ω_a] cannot have negative width);
//! Ω₁ = Ω_a is accepted as the degenerate zero-width plateau.

use serde::Serialize;

use super::checks::{finite_result, ms_above_one, non_negative, positive};
use crate::error::{Error, Result};

use std::f64::consts::PI;

fn check_order(omega_1: f64, omega_a: f64) -> Result<()> {
    if omega_1 > omega_a {
        return Err(Error::precondition(
            "omega_1",
            format!(
                "Ω₁ = {omega_1} rad/s exceeds Ω_a = {omega_a} rad/s; Eq. 11 needs \
                 Ω₁ ≤ Ω_a (the M_s plateau spans [Ω₁, Ω_a])"
            ),
        ));
    }
    Ok(())
}

/// Eq. 12c: M_s = exp((π Σp_u + Ω₁)/Ω_a).
///
/// `p_u` = Σ Re p_u ≥ 0 (rad/s), `omega_1` = Ω₁ > 0 and `omega_a` = Ω_a > 0
/// (rad/s) with Ω₁ ≤ Ω_a. Stein's X-29 point, p_u = 6, Ω₁ = 3, Ω_a = 40,
/// gives 1.7267.
///
/// ```
/// let ms = waterbed::limits::stein_ms(6.0, 3.0, 40.0)?;
/// assert!((ms - 1.7267).abs() < 5e-5);
/// # Ok::<(), waterbed::Error>(())
/// ```
pub fn stein_ms(p_u: f64, omega_1: f64, omega_a: f64) -> Result<f64> {
    non_negative("p_u", p_u, "the sum of unstable pole real parts")?;
    positive("omega_1", omega_1, "the performance bandwidth Ω₁")?;
    positive("omega_a", omega_a, "the available bandwidth Ω_a")?;
    check_order(omega_1, omega_a)?;
    finite_result(
        "omega_a",
        ((PI * p_u + omega_1) / omega_a).exp(),
        "M_s = exp((πΣp_u + Ω₁)/Ω_a)",
    )
}

/// Eq. 12c solved for Ω_a: the available bandwidth (rad/s) needed to hold
/// the peak at `ms`, Ω_a = (π Σp_u + Ω₁)/ln M_s.
///
/// Errors if M_s ≤ 1, and if the answer falls below Ω₁ (then no Eq. 11 shape
/// reaches that M_s: the peak asked for is above exp(1 + πΣp_u/Ω₁), which any
/// Ω_a ≥ Ω₁ already beats).
pub fn stein_omega_a(p_u: f64, omega_1: f64, ms: f64) -> Result<f64> {
    non_negative("p_u", p_u, "the sum of unstable pole real parts")?;
    positive("omega_1", omega_1, "the performance bandwidth Ω₁")?;
    ms_above_one("ms", ms)?;
    let omega_a = finite_result("ms", (PI * p_u + omega_1) / ms.ln(), "Ω_a")?;
    if omega_a < omega_1 {
        return Err(Error::precondition(
            "ms",
            format!(
                "M_s = {ms} would need Ω_a = {omega_a} rad/s < Ω₁ = {omega_1} rad/s, which \
                 Eq. 11 forbids; every Ω_a ≥ Ω₁ gives M_s ≤ exp(1 + πΣp_u/Ω₁) = {}",
                (1.0 + PI * p_u / omega_1).exp()
            ),
        ));
    }
    Ok(omega_a)
}

/// Eq. 12c solved for Ω₁: the largest performance bandwidth (rad/s) that
/// keeps the peak at or below `ms`, Ω₁ = Ω_a ln M_s − π Σp_u.
///
/// Errors if M_s ≤ 1; if the answer would be negative (the instability alone
/// already forces M_s ≥ exp(πΣp_u/Ω_a)); and if it would exceed Ω_a (the
/// target is then met by every Ω₁ ≤ Ω_a, so Eq. 12c does not limit Ω₁).
pub fn stein_omega_1(p_u: f64, omega_a: f64, ms: f64) -> Result<f64> {
    non_negative("p_u", p_u, "the sum of unstable pole real parts")?;
    positive("omega_a", omega_a, "the available bandwidth Ω_a")?;
    ms_above_one("ms", ms)?;
    let omega_1 = finite_result("ms", omega_a * ms.ln() - PI * p_u, "Ω₁")?;
    if omega_1 <= 0.0 {
        return Err(Error::precondition(
            "ms",
            format!(
                "M_s = {ms} is unattainable: the answer Ω₁ = {omega_1} rad/s is not positive, \
                 because Σp_u = {p_u} rad/s alone forces M_s ≥ exp(πΣp_u/Ω_a) = {} at Ω_a = \
                 {omega_a} rad/s",
                (PI * p_u / omega_a).exp()
            ),
        ));
    }
    if omega_1 > omega_a {
        return Err(Error::precondition(
            "ms",
            format!(
                "M_s = {ms} is above exp(1 + πΣp_u/Ω_a) = {}: every Ω₁ ≤ Ω_a = {omega_a} rad/s \
                 meets it, so Eq. 12c does not bound Ω₁ (the answer {omega_1} rad/s would \
                 exceed Ω_a)",
                (1.0 + PI * p_u / omega_a).exp()
            ),
        ));
    }
    Ok(omega_1)
}

/// Eq. 12c solved for Σp_u: the largest total instability (rad/s) that
/// (Ω₁, Ω_a) tolerate at peak `ms`, Σp_u = (Ω_a ln M_s − Ω₁)/π.
///
/// Errors if M_s ≤ 1, if Ω₁ > Ω_a, and if the answer would be negative (even
/// an open-loop stable plant needs M_s ≥ exp(Ω₁/Ω_a) with this shape).
pub fn stein_max_sum_pu(omega_1: f64, omega_a: f64, ms: f64) -> Result<f64> {
    positive("omega_1", omega_1, "the performance bandwidth Ω₁")?;
    positive("omega_a", omega_a, "the available bandwidth Ω_a")?;
    check_order(omega_1, omega_a)?;
    ms_above_one("ms", ms)?;
    let p_u = finite_result("ms", (omega_a * ms.ln() - omega_1) / PI, "Σp_u")?;
    if p_u < 0.0 {
        return Err(Error::precondition(
            "ms",
            format!(
                "M_s = {ms} is unattainable even without instability: the answer Σp_u = {p_u} \
                 rad/s is negative, since Eq. 12c with p_u = 0 gives M_s = exp(Ω₁/Ω_a) = {}",
                (omega_1 / omega_a).exp()
            ),
        ));
    }
    Ok(p_u)
}

/// The largest M_s for which Eq. 7 still guarantees a gain margin of `db`.
///
/// Positive `db` (upper side, Eq. 7a: k_m ≥ M_s/(M_s − 1)): M_s = k/(k − 1)
/// with k = 10^(dB/20); 6 dB gives 2.0048. Negative `db` (lower side,
/// Eq. 7b: k_m ≤ M_s/(M_s + 1)): M_s = k/(1 − k); −6 dB gives 1.0048.
pub fn ms_for_gain_margin_db(db: f64) -> Result<f64> {
    if !db.is_finite() {
        return Err(Error::invalid(
            "gain_margin_db",
            format!("is {db}; must be finite"),
        ));
    }
    if db == 0.0 {
        return Err(Error::invalid(
            "gain_margin_db",
            "is 0 dB; a margin must be non-zero (no M_s guarantees a zero margin)",
        ));
    }
    let k = 10f64.powf(db / 20.0);
    let ms = if db > 0.0 {
        k / (k - 1.0)
    } else {
        k / (1.0 - k)
    };
    finite_result(
        "gain_margin_db",
        ms,
        "the M_s level (the margin is too close to 0 dB)",
    )
}

/// The largest M_s for which Eq. 7c still guarantees a phase margin of
/// `deg` degrees: M_s = 1/(2 sin(φ/2)); 45° gives 1.3066. φ in (0°, 180°].
pub fn ms_for_phase_margin_deg(deg: f64) -> Result<f64> {
    if !deg.is_finite() || deg <= 0.0 || deg > 180.0 {
        return Err(Error::invalid(
            "phase_margin_deg",
            format!("is {deg}; must be in (0, 180] degrees"),
        ));
    }
    let ms = 1.0 / (2.0 * (deg.to_radians() / 2.0).sin());
    finite_result(
        "phase_margin_deg",
        ms,
        "the M_s level (the margin is too close to 0°)",
    )
}

/// Stein's idealised split of the Bode integral (Eq. 12b), rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SteinTerms {
    /// ∫₀^Ω₁ ln(M_s ω/Ω₁) dω = Ω₁(ln M_s − 1).
    pub low: f64,
    /// ∫_Ω₁^Ω_a ln M_s dω = (Ω_a − Ω₁) ln M_s.
    pub mid: f64,
    /// ∫_Ω_a^∞ ln 1 dω = 0.
    pub high: f64,
    /// low + mid + high (= π Σp_u when M_s is Stein's Eq. 12c value).
    pub total: f64,
}

/// Eq. 12b's three terms for (Ω₁, Ω_a, M_s); rad/s, M_s > 0.
pub fn stein_terms(omega_1: f64, omega_a: f64, ms: f64) -> Result<SteinTerms> {
    positive("omega_1", omega_1, "the performance bandwidth Ω₁")?;
    positive("omega_a", omega_a, "the available bandwidth Ω_a")?;
    check_order(omega_1, omega_a)?;
    positive("ms", ms, "M_s")?;
    let ln_ms = ms.ln();
    let low = omega_1 * (ln_ms - 1.0);
    let mid = (omega_a - omega_1) * ln_ms;
    Ok(SteinTerms {
        low,
        mid,
        high: 0.0,
        total: low + mid,
    })
}

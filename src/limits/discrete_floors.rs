//! Rigorous floors on M_s and M_t of a discrete loop (sample time T), the
//! unit-circle forms of [`super::floors`]: they hold for EVERY causal LTI
//! controller that stabilises the sampled plant.
//!
//! With ζ = 1/z the exterior |z| > 1 (with z = ∞) becomes the open unit
//! disk, and S and T of an internally stable loop are analytic and bounded
//! there, with the same peaks on the circle. The plant's poles λᵢ and zeros
//! z_j outside the circle become aᵢ = 1/λᵢ and b_j = 1/z_j inside the disk;
//! the disk's Blaschke factors (ζ − a)/(1 − āζ) have modulus 1 on the
//! circle. The maximum modulus principle then gives, as for the RHP:
//!
//! 1. At each zero z_j outside the circle, S(z_j) = 1 and S vanishes at every
//!    λᵢ: M_s ≥ Πᵢ |1 − λ̄ᵢ z_j| / |z_j − λᵢ|.
//! 2. At z = ∞, a zero of a strictly proper plant, S(∞) = 1:
//!    M_s ≥ Πᵢ |λᵢ| (the discrete Bode integral gives the same: the mean
//!    of ln|S| over the circle is Σ ln|λᵢ|).
//! 3. At each unstable pole λᵢ, T(λᵢ) = 1, and T vanishes at every z_j and
//!    to order r at z = ∞ (r: the plant's relative degree in z, its delay
//!    samples included; a causal controller cannot lower it):
//!    M_t ≥ |λᵢ|^r Πⱼ |1 − z̄ⱼ λᵢ| / |λᵢ − z_j|. For a sampled plant, λ = e^{pT}
//!    and r = θ/T + 1 make |λ|^r = e^{Re p (θ + T)}: the continuous delay
//!    bound e^{Re p θ} with one more sample.
//! 4. S + T = 1 on the circle: the cross bounds M_s ≥ M_t floor − 1 and
//!    M_t ≥ M_s floor − 1.
//!
//! Poles and zeros on the circle (|z| within [`UNSTABLE_POLE_TOL`] of 1)
//! are not outside it and enter no bound. An exterior zero on an unstable
//! pole is an unstable cancellation and an error.
//!
//! Example: P = 1/(z − 1.5) has M_s ≥ 1.5 and M_t ≥ 1.5; the gain
//! C = (1.5² − 1)/1.5 attains M_s = 1.5 (S = 1.5(z − 1.5)/(1.5z − 1) is
//! all-pass) and C = 1.5 attains M_t = 1.5 (T = 1.5/z).

use num_complex::Complex64;

use super::floors::{
    add_cross_bounds, assemble, bound, check_floor_inputs, refuse_unstable_cancellation,
    BoundedFunction, FloorBasis, FloorBound, SensitivityFloor,
};
use crate::analysis::discrete::UNSTABLE_POLE_TOL;
use crate::error::{Error, Result};
use crate::lti::DiscreteLoop;

const S_ZERO: &str = "S(z) = 1 at a zero outside the unit circle, S vanishes at every unstable \
                      pole: M_s >= prod |1 - conj(lambda_i) z| / |z - lambda_i| (maximum modulus \
                      on |z| > 1)";
const S_INFINITY: &str = "S(inf) = 1 for a strictly proper plant: M_s >= prod |lambda_i| \
                          (maximum modulus on |z| > 1; the discrete Bode integral's mean)";
const T_POLE: &str = "T(lambda) = 1 at an unstable pole, T vanishes to order r (relative degree, \
                      delay samples included) at z = inf and at every zero outside the circle: \
                      M_t >= |lambda|^r prod |1 - conj(z_j) lambda| / |lambda - z_j|";

fn outside(v: &Complex64) -> bool {
    v.norm() > 1.0 + UNSTABLE_POLE_TOL
}

/// Floors from raw lists: all the plant's `poles` and `zeros` in z (those
/// outside the unit circle are picked), its relative degree in z (delay
/// samples included; ≥ 1 is strictly proper), and its `delay_samples` and
/// sample time `dt` (s), which give the reported delay in seconds. Errors
/// for non-finite values, an unstable cancellation, and floors beyond f64.
pub fn discrete_sensitivity_floor(
    poles: &[Complex64],
    zeros: &[Complex64],
    relative_degree: i64,
    delay_samples: usize,
    dt: f64,
) -> Result<SensitivityFloor> {
    let delay = delay_samples as f64 * dt;
    check_floor_inputs(poles, zeros, delay)?;
    let up: Vec<Complex64> = poles.iter().copied().filter(outside).collect();
    let uz: Vec<Complex64> = zeros.iter().copied().filter(outside).collect();
    refuse_unstable_cancellation(&up, &uz, "exterior (|z| > 1)")?;
    let mut bounds = direct_bounds(&up, &uz, relative_degree);
    add_cross_bounds(&mut bounds);
    for b in &mut bounds {
        b.theorem = b.theorem.replace("on the axis", "on the unit circle");
    }
    if let Some(b) = bounds.iter().find(|b| !b.value.is_finite()) {
        return Err(Error::precondition(
            "plant",
            format!(
                "the floor from '{}' overflows f64 (poles far outside the unit circle): rescale \
                 the model or lower the sample time",
                b.theorem
            ),
        ));
    }
    Ok(assemble(bounds, &uz, &up, delay))
}

/// The bounds 1–3 of the module docs at the unstable poles `up` and the
/// exterior zeros `uz`, for relative degree `r`.
fn direct_bounds(up: &[Complex64], uz: &[Complex64], r: i64) -> Vec<FloorBound> {
    let mut bounds = Vec::new();
    for z in uz {
        let value: f64 = up
            .iter()
            .map(|p| (1.0 - p.conj() * z).norm() / (z - p).norm())
            .product();
        bounds.push(bound(BoundedFunction::Sensitivity, value, Some(z), S_ZERO));
    }
    if r >= 1 {
        let value = up.iter().map(|p| p.norm()).product();
        bounds.push(bound(BoundedFunction::Sensitivity, value, None, S_INFINITY));
    }
    let order = r.max(0) as i32;
    for p in up {
        let value: f64 = p.norm().powi(order)
            * uz.iter()
                .map(|z| (1.0 - z.conj() * p).norm() / (p - z).norm())
                .product::<f64>();
        bounds.push(bound(
            BoundedFunction::Complementary,
            value,
            Some(p),
            T_POLE,
        ));
    }
    bounds
}

/// Floors of a sampled plant (basis `plant`).
pub fn discrete_plant_floor(plant: &DiscreteLoop) -> Result<SensitivityFloor> {
    discrete_sensitivity_floor(
        plant.poles(),
        plant.zeros(),
        plant.relative_degree(),
        plant.delay_samples(),
        plant.dt(),
    )
}

/// The same bounds from a discrete loop's own poles and zeros (basis
/// `loop`): they hold for this L's S and T only.
pub fn discrete_loop_floor(l: &DiscreteLoop) -> Result<SensitivityFloor> {
    let mut f = discrete_plant_floor(l).map_err(|e| match e {
        Error::Precondition { reason, .. } => Error::precondition("loop", reason),
        other => other,
    })?;
    f.basis = FloorBasis::Loop;
    Ok(f)
}

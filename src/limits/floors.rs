//! Rigorous floors on M_s = ‖S‖∞ and M_t = ‖T‖∞ that hold for EVERY proper
//! LTI controller K stabilising the plant G (internal stability), from the
//! plant's right-half-plane (RHP) zeros z_j, RHP poles p_i and delay θ.
//! Unlike Stein's estimate these are theorems, not idealisations.
//!
//! Source: Skogestad & Postlethwaite, *Multivariable Feedback Control:
//! Analysis and Design*, 2nd ed., Wiley, 2005, Chapter 5 ("Limitations on
//! performance in SISO systems"): the interpolation constraints of §5.2
//! (T(p) = 1, S(p) = 0 at RHP poles; S(z) = 1, T(z) = 0 at RHP zeros) and the
//! minimum-peak bounds of §5.3 ("Fundamental limitations: bounds on peaks";
//! Theorems 5.3 and 5.4, the weighted sensitivity and weighted complementary
//! sensitivity peaks, with w = 1, and the combined RHP pole/zero and delay
//! forms that follow them). The theorem numbers are quoted from memory and
//! could not be checked against the book when this was written, so each
//! bound is proved below; the proofs need only the maximum modulus principle
//! for functions analytic and bounded in the open RHP (H∞).
//!
//! Let B_p(s) = Π_i (s − p_i)/(s + p̄_i) and B_z(s) = Π_j (s − z_j)/(s + z̄_j)
//! (Blaschke products: |B(jω)| = 1, zeros exactly at the p_i resp. z_j).
//!
//! 1. S-floor from each RHP zero z (S&P Theorem 5.3 with w_P = 1, and its
//!    combined pole/zero form): M_s ≥ Π_i |z + p̄_i| / |z − p_i|.
//!    Proof: S = 1/(1 + GK) is in H∞ (internal stability) and vanishes at
//!    every p_i (G is infinite there, and no cancellation is allowed), so
//!    S/B_p ∈ H∞ with the same norm on the axis; S(z) = 1 since G(z) = 0
//!    (K has no pole at z, again by internal stability). Hence
//!    ‖S‖∞ = ‖S/B_p‖∞ ≥ |S(z)/B_p(z)| = Π_i |z + p̄_i|/|z − p_i|.
//!    A delay does not change this bound. For one real pair: |z + p|/|z − p|.
//! 2. T-floor from each RHP pole p (S&P Theorem 5.4 with w_T = 1, combined
//!    with RHP zeros and a delay θ): M_t ≥ e^{Re(p)·θ} Π_j |p + z̄_j| / |p − z_j|.
//!    Proof: with G = G₀ e^{−θs}, T₀ = T e^{θs} = G₀ K S is in H∞ (S cancels
//!    the RHP poles of G₀; G₀K is proper) and |T₀(jω)| = |T(jω)|. T₀ vanishes
//!    at every z_j, so T₀/B_z ∈ H∞, and T(p) = 1 gives
//!    ‖T‖∞ ≥ |T₀(p)/B_z(p)| = |e^{pθ}| Π_j |p + z̄_j|/|p − z_j|.
//!    The delay bound is on T (M_t), as in S&P.
//! 3. Cross bounds: on the axis S + T = 1, so |S| ≥ |T| − 1 and
//!    |T| ≥ |S| − 1 at every ω: M_s ≥ M_t,floor − 1 (this is how a delay
//!    bounds M_s) and M_t ≥ M_s,floor − 1.
//! 4. If G is strictly proper (and K proper), S(j∞) = 1, so M_s ≥ 1.
//!
//! The reported floors are the largest of the bounds that apply to each
//! function. Repeated poles or zeros count with their multiplicity. A RHP
//! zero equal to a RHP pole is an unstable cancellation: no controller
//! stabilises such a plant, and that is an error. The floors are properties
//! of the PLANT: computed from a loop L = GK they hold for that loop only
//! (the controller's RHP poles and zeros enter too), and the basis says so.
//!
//! Example: G = (s − 26)/(s − 6) has M_s ≥ 32/20 = 1.6 and M_t ≥ 1.6; the
//! constant gain K = −3/8 attains M_s = 1.6 (then S = 1.6 (s − 6)/(s + 6) is
//! all-pass, |S(jω)| ≡ 1.6).

use num_complex::Complex64;
use serde::Serialize;

use crate::analysis::stability::AXIS_TOL;
use crate::error::{Error, Result};
use crate::lti::OpenLoop;

/// Which closed-loop function a bound is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundedFunction {
    /// S = 1/(1 + L): the bound is on M_s.
    Sensitivity,
    /// T = L/(1 + L): the bound is on M_t.
    Complementary,
}

/// Whose poles and zeros the floor was computed from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FloorBasis {
    /// The plant: valid for every stabilising controller.
    Plant,
    /// The open loop L: valid for this loop only.
    Loop,
}

/// One bound and the theorem behind it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FloorBound {
    /// Whether the bound is on M_s or M_t.
    pub function: BoundedFunction,
    /// The lower bound on ‖S‖∞ or ‖T‖∞.
    pub value: f64,
    /// The RHP zero or pole it is evaluated at, [re, im] (null for the
    /// strict-properness and cross bounds).
    pub at: Option<[f64; 2]>,
    /// The theorem behind the bound, with its reference.
    pub theorem: String,
}

/// The floors on M_s and M_t and every bound considered.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensitivityFloor {
    /// Largest valid lower bound on M_s.
    pub ms_floor: f64,
    /// The theorem giving it.
    pub ms_theorem: String,
    /// Largest valid lower bound on M_t.
    pub mt_floor: f64,
    /// The theorem giving it.
    pub mt_theorem: String,
    /// Whose poles and zeros the floors come from.
    pub basis: FloorBasis,
    /// RHP zeros used, [re, im].
    pub rhp_zeros: Vec<[f64; 2]>,
    /// RHP poles used, [re, im].
    pub rhp_poles: Vec<[f64; 2]>,
    /// Delay θ, s.
    pub delay: f64,
    /// Every bound considered, direct and cross.
    pub bounds: Vec<FloorBound>,
}

const S_ZERO: &str =
    "S(z) = 1 at a RHP zero, S/B_p in H-infinity: M_s >= prod |z + conj(p_i)|/|z - p_i| \
                      (Skogestad & Postlethwaite 2005, Sec. 5.3, Thm 5.3 with w_P = 1)";
const T_POLE: &str = "T(p) = 1 at a RHP pole, T e^(theta s)/B_z in H-infinity: M_t >= e^(Re(p) theta) \
                      prod |p + conj(z_j)|/|p - z_j| (Skogestad & Postlethwaite 2005, Sec. 5.3, Thm 5.4 \
                      with w_T = 1, delay form)";
const S_FROM_T: &str = "S + T = 1 on the axis: M_s >= M_t floor - 1";
const T_FROM_S: &str = "S + T = 1 on the axis: M_t >= M_s floor - 1";
const S_PROPER: &str = "strictly proper plant and proper controller: |S(j inf)| = 1, so M_s >= 1";

fn is_rhp(v: &Complex64) -> bool {
    v.re > AXIS_TOL * v.norm().max(1.0)
}

pub(super) fn pair(v: &Complex64) -> [f64; 2] {
    [v.re, v.im]
}

/// Floors from raw lists: the plant's `poles` and `zeros` (all of them; the
/// RHP ones are picked with the analysis' axis tolerance), its delay θ ≥ 0
/// (s) and whether it is strictly proper. Errors for non-finite values, a
/// negative delay, and an unstable pole-zero cancellation.
pub fn sensitivity_floor(
    poles: &[Complex64],
    zeros: &[Complex64],
    delay: f64,
    strictly_proper: bool,
) -> Result<SensitivityFloor> {
    check_floor_inputs(poles, zeros, delay)?;
    let rp: Vec<Complex64> = poles.iter().copied().filter(is_rhp).collect();
    let rz: Vec<Complex64> = zeros.iter().copied().filter(is_rhp).collect();
    refuse_unstable_cancellation(&rp, &rz, "RHP")?;
    let mut bounds = direct_bounds(&rp, &rz, delay, strictly_proper);
    add_cross_bounds(&mut bounds);
    Ok(assemble(bounds, &rz, &rp, delay))
}

/// The floor from every bound considered (`bounds`, direct and cross): the
/// largest per function, with the zeros and poles `rz`, `rp` and delay (s)
/// they came from; basis `plant` (the caller relabels a loop's).
pub(super) fn assemble(
    bounds: Vec<FloorBound>,
    rz: &[Complex64],
    rp: &[Complex64],
    delay: f64,
) -> SensitivityFloor {
    let pick = |f: BoundedFunction| {
        bounds
            .iter()
            .filter(|x| x.function == f)
            .max_by(|x, y| x.value.total_cmp(&y.value))
            .map(|x| (x.value, x.theorem.clone()))
            .unwrap_or((
                0.0,
                "no bound applies (no RHP zero or pole, biproper): M >= 0 only".into(),
            ))
    };
    let (ms_floor, ms_theorem) = pick(BoundedFunction::Sensitivity);
    let (mt_floor, mt_theorem) = pick(BoundedFunction::Complementary);
    SensitivityFloor {
        ms_floor,
        ms_theorem,
        mt_floor,
        mt_theorem,
        basis: FloorBasis::Plant,
        rhp_zeros: rz.iter().map(pair).collect(),
        rhp_poles: rp.iter().map(pair).collect(),
        delay,
        bounds,
    }
}

/// Refuses non-finite poles or zeros and a delay (s) that is not finite
/// and ≥ 0.
pub(super) fn check_floor_inputs(
    poles: &[Complex64],
    zeros: &[Complex64],
    delay: f64,
) -> Result<()> {
    for (name, list) in [("poles", poles), ("zeros", zeros)] {
        for (i, v) in list.iter().enumerate() {
            if !v.re.is_finite() || !v.im.is_finite() {
                return Err(Error::invalid(
                    format!("{name}[{i}]"),
                    format!("is {v}; must be finite"),
                ));
            }
        }
    }
    if !delay.is_finite() || delay < 0.0 {
        return Err(Error::invalid(
            "delay",
            format!("is {delay} s; must be finite and ≥ 0"),
        ));
    }
    Ok(())
}

/// Refuses an unstable zero on an unstable pole (`rz`, `rp`, in the
/// `region` named, RHP or |z| > 1; to 1e-9 relative): an unstable
/// cancellation no LTI controller can stabilise.
pub(super) fn refuse_unstable_cancellation(
    rp: &[Complex64],
    rz: &[Complex64],
    region: &str,
) -> Result<()> {
    for p in rp {
        for z in rz {
            if (p - z).norm() <= 1e-9 * p.norm().max(1.0) {
                return Err(Error::precondition(
                    "plant",
                    format!(
                        "{region} zero [{}, {}] coincides with {region} pole [{}, {}]: an \
                         unstable cancellation, which no LTI controller can stabilise (the floors \
                         are infinite)",
                        z.re, z.im, p.re, p.im
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The bounds at each RHP zero (on M_s) and each RHP pole (on M_t, with the
/// delay θ in s), and M_s ≥ 1 for a strictly proper plant.
fn direct_bounds(
    rp: &[Complex64],
    rz: &[Complex64],
    delay: f64,
    strictly_proper: bool,
) -> Vec<FloorBound> {
    let mut bounds = Vec::new();
    for z in rz {
        let value: f64 = rp
            .iter()
            .map(|p| (z + p.conj()).norm() / (z - p).norm())
            .product();
        bounds.push(bound(BoundedFunction::Sensitivity, value, Some(z), S_ZERO));
    }
    for p in rp {
        let value: f64 = (p.re * delay).exp()
            * rz.iter()
                .map(|z| (p + z.conj()).norm() / (p - z).norm())
                .product::<f64>();
        bounds.push(bound(
            BoundedFunction::Complementary,
            value,
            Some(p),
            T_POLE,
        ));
    }
    if strictly_proper {
        bounds.push(bound(BoundedFunction::Sensitivity, 1.0, None, S_PROPER));
    }
    bounds
}

/// A bound on `function` evaluated at the zero or pole `at` (None: at no
/// point, e.g. at infinity).
pub(super) fn bound(
    function: BoundedFunction,
    value: f64,
    at: Option<&Complex64>,
    theorem: &str,
) -> FloorBound {
    FloorBound {
        function,
        value,
        at: at.map(pair),
        theorem: theorem.into(),
    }
}

/// Adds the cross bounds from S + T = 1 on the axis to the direct ones
/// (kept only when informative, > 0).
pub(super) fn add_cross_bounds(bounds: &mut Vec<FloorBound>) {
    let best = |f: BoundedFunction, b: &[FloorBound]| {
        b.iter()
            .filter(|x| x.function == f)
            .max_by(|x, y| x.value.total_cmp(&y.value))
            .map(|x| x.value)
    };
    let direct = bounds.clone();
    if let Some(mt) = best(BoundedFunction::Complementary, &direct) {
        if mt - 1.0 > 0.0 {
            bounds.push(FloorBound {
                function: BoundedFunction::Sensitivity,
                value: mt - 1.0,
                at: None,
                theorem: S_FROM_T.into(),
            });
        }
    }
    if let Some(ms) = best(BoundedFunction::Sensitivity, &direct) {
        if ms - 1.0 > 0.0 {
            bounds.push(FloorBound {
                function: BoundedFunction::Complementary,
                value: ms - 1.0,
                at: None,
                theorem: T_FROM_S.into(),
            });
        }
    }
}

/// Floors of a plant given as an open loop of its blocks (poles, zeros and
/// delay taken from it). Errors for an improper plant.
pub fn plant_floor(plant: &OpenLoop) -> Result<SensitivityFloor> {
    plant.require_proper("plant")?;
    sensitivity_floor(
        plant.poles(),
        plant.zeros(),
        plant.delay(),
        plant.relative_degree() >= 1,
    )
}

/// The same bounds from a loop's own poles and zeros (basis `loop`): they
/// hold for this L's S and T, not for every controller of its plant.
pub fn loop_floor(l: &OpenLoop) -> Result<SensitivityFloor> {
    l.require_proper("loop")?;
    let mut f = sensitivity_floor(l.poles(), l.zeros(), l.delay(), l.relative_degree() >= 1)
        .map_err(|e| match e {
            Error::Precondition { reason, .. } => Error::precondition("loop", reason),
            other => other,
        })?;
    f.basis = FloorBasis::Loop;
    Ok(f)
}

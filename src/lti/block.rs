//! The blocks a loop is made of. Each validates its own data on construction
//! and reports errors with a field path relative to the block (`tf.den`, …).

use num_complex::Complex64;

use super::poly::Poly;
use super::state_space::StateSpace;
use crate::error::{Error, Result};

/// Largest model order accepted (sum over a loop, and per block).
pub const MAX_ORDER: usize = 200;

pub(crate) fn check_finite(field: &str, values: &[f64]) -> Result<()> {
    for (i, v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(Error::invalid(
                format!("{field}[{i}]"),
                format!("coefficient is {v}; all values must be finite"),
            ));
        }
    }
    Ok(())
}

/// Transfer function num(s)/den(s), descending coefficients.
#[derive(Debug, Clone)]
pub struct TransferFunction {
    num: Poly,
    den: Poly,
    poles: Vec<Complex64>,
    zeros: Vec<Complex64>,
    /// Whether the sections built from `poles` and `zeros` reproduce
    /// num/den (see [`verify_sections`]); otherwise the loop evaluates this
    /// block from its coefficients.
    factorable: bool,
}

impl TransferFunction {
    /// Validates (finite, not empty, not all zero, order ≤ 200) and trims
    /// leading zeros. Improper transfer functions are accepted here; the
    /// analyses that need a proper loop reject them.
    pub fn new(num: &[f64], den: &[f64]) -> Result<Self> {
        for (name, c) in [("num", num), ("den", den)] {
            if c.is_empty() {
                return Err(Error::invalid(format!("tf.{name}"), "is empty"));
            }
            check_finite(&format!("tf.{name}"), c)?;
        }
        let num_p = Poly::new(num);
        let den_p = Poly::new(den);
        if num_p.is_zero() {
            return Err(Error::invalid("tf.num", "all coefficients are zero"));
        }
        if den_p.is_zero() {
            return Err(Error::invalid("tf.den", "all coefficients are zero"));
        }
        for (name, p) in [("num", &num_p), ("den", &den_p)] {
            if p.degree() > MAX_ORDER {
                return Err(Error::invalid(
                    format!("tf.{name}"),
                    format!("degree {} exceeds the limit of {MAX_ORDER}", p.degree()),
                ));
            }
        }
        let gain = num_p.leading() / den_p.leading();
        if !gain.is_finite() || gain == 0.0 {
            return Err(Error::invalid(
                "tf.den",
                format!(
                    "the gain num/den of the leading coefficients ({:e}/{:e}) is out of the f64 range; rescale the model",
                    num_p.leading(),
                    den_p.leading()
                ),
            ));
        }
        let poles = den_p.root_model().map_err(|e| e.within("tf.den"))?;
        let zeros = num_p.root_model().map_err(|e| e.within("tf.num"))?;
        let native = |s: Complex64| ratio_with_bound(&num_p, &den_p, s);
        let factorable = verify_sections(
            gain,
            &zeros.roots,
            &poles.roots,
            zeros.verified && poles.verified,
            native,
        );
        Ok(TransferFunction {
            num: num_p,
            den: den_p,
            poles: poles.roots,
            zeros: zeros.roots,
            factorable,
        })
    }

    /// Whether the loop may evaluate this block from its poles and zeros.
    pub fn factorable(&self) -> bool {
        self.factorable
    }

    /// Numerator, descending coefficients (leading zeros trimmed).
    pub fn num(&self) -> &Poly {
        &self.num
    }
    /// Denominator, descending coefficients (leading zeros trimmed).
    pub fn den(&self) -> &Poly {
        &self.den
    }

    /// num(s)/den(s); for |s| > 1 the reversed polynomials in 1/s are used
    /// so high orders at high frequency neither overflow nor lose digits.
    pub fn eval(&self, s: Complex64) -> Complex64 {
        ratio(&self.num, &self.den, s)
    }
}

/// num(s)/den(s) evaluated stably for any |s|.
pub(crate) fn ratio(num: &Poly, den: &Poly, s: Complex64) -> Complex64 {
    use super::factored::complex_div;
    if s.norm() <= 1.0 {
        complex_div(num.eval(s), den.eval(s))
    } else {
        let z = complex_div(Complex64::new(1.0, 0.0), s);
        let excess = den.degree() as i32 - num.degree() as i32;
        complex_div(num.eval_reversed(z), den.eval_reversed(z)) * z.powi(excess)
    }
}

/// Value of p at s with a bound on its rounding error: (p(s), bound), by
/// Horner in s for |s| ≤ 1 and on the reversed coefficients in z = 1/s
/// otherwise (then the value is z^deg·p(s)). The bound is the a priori
/// complex Horner bound 2·γ_{2n+1}·Σ|cₖ||s|^{n−k} (Higham, *Accuracy and
/// Stability of Numerical Algorithms*, 2nd ed., §5.1 and §3.6).
fn horner_with_bound(p: &Poly, s: Complex64, reversed: bool) -> (Complex64, f64) {
    let mut acc = Complex64::new(0.0, 0.0);
    let mut mu = 0.0f64;
    let r = s.norm();
    let step = |acc: &mut Complex64, mu: &mut f64, c: f64| {
        *acc = *acc * s + c;
        *mu = *mu * r + c.abs();
    };
    if reversed {
        for &c in p.coeffs().iter().rev() {
            step(&mut acc, &mut mu, c);
        }
    } else {
        for &c in p.coeffs() {
            step(&mut acc, &mut mu, c);
        }
    }
    let n = p.degree() as f64;
    let u = f64::EPSILON / 2.0;
    let gamma = (2.0 * n + 1.0) * u / (1.0 - (2.0 * n + 1.0) * u);
    (acc, 2.0 * gamma * mu)
}

/// [`ratio`] with a bound on its relative rounding error (∞ where either
/// polynomial is not evaluated to a meaningful relative accuracy).
pub(crate) fn ratio_with_bound(num: &Poly, den: &Poly, s: Complex64) -> (Complex64, f64) {
    use super::factored::complex_div;
    let (value, rel) = if s.norm() <= 1.0 {
        let (n, bn) = horner_with_bound(num, s, false);
        let (d, bd) = horner_with_bound(den, s, false);
        (complex_div(n, d), bn / n.norm() + bd / d.norm())
    } else {
        let z = 1.0 / s;
        let excess = den.degree() as i32 - num.degree() as i32;
        let (n, bn) = horner_with_bound(num, z, true);
        let (d, bd) = horner_with_bound(den, z, true);
        (
            complex_div(n, d) * z.powi(excess),
            bn / n.norm() + bd / d.norm(),
        )
    };
    let rel = if rel.is_finite() { rel } else { f64::INFINITY };
    (value, rel)
}

/// Largest relative rounding bound at which a native evaluation serves as
/// the reference for [`verify_sections`].
const PROBE_ACCURACY: f64 = 1e-12;
/// Largest relative difference between the sections and the reference
/// accepted at a probe frequency.
const SECTION_TOL: f64 = 1e-10;

/// Probe frequencies (rad/s) for [`verify_sections`]: the moduli of the
/// roots and half and twice them, and a logarithmic sweep from a tenth of
/// the smallest to ten times the largest (at most ~130 points).
fn probe_frequencies(zeros: &[Complex64], poles: &[Complex64]) -> Vec<f64> {
    let mut mods: Vec<f64> = zeros
        .iter()
        .chain(poles)
        .map(|r| r.norm())
        .filter(|m| *m > 0.0 && m.is_finite())
        .collect();
    mods.sort_by(f64::total_cmp);
    mods.dedup_by(|a, b| (*a - *b).abs() <= 1e-3 * *b);
    let mut w = Vec::new();
    let stride = mods.len().div_ceil(30).max(1);
    for m in mods.iter().step_by(stride) {
        w.extend([0.5 * m, *m, 2.0 * m]);
    }
    let (lo, hi) = match (mods.first(), mods.last()) {
        (Some(&a), Some(&b)) => (0.1 * a, 10.0 * b),
        _ => (0.1, 10.0),
    };
    let k = 40;
    let ratio = (hi / lo).max(1.0).ln();
    for i in 0..=k {
        w.push(lo * (ratio * i as f64 / k as f64).exp());
    }
    w.retain(|x| x.is_finite() && *x > 0.0);
    w
}

/// Whether k·Π(s − zᵢ)/Π(s − pᵢ), evaluated by the loop's sections
/// ([`super::Factored`]), equals the block's native evaluation `native`
/// (value, relative error bound) within [`SECTION_TOL`] at every probe
/// frequency where the native value is accurate to [`PROBE_ACCURACY`].
/// With no accurate probe the roots are trusted only if `roots_verified`
/// (their backward error passed, [`crate::numerics::polyroots`]).
pub(crate) fn verify_sections<F: Fn(Complex64) -> (Complex64, f64)>(
    gain: f64,
    zeros: &[Complex64],
    poles: &[Complex64],
    roots_verified: bool,
    native: F,
) -> bool {
    let f = super::Factored::new(gain, zeros, poles);
    let mut checked = 0usize;
    for w in probe_frequencies(zeros, poles) {
        let s = Complex64::new(0.0, w);
        let (want, bound) = native(s);
        if bound > PROBE_ACCURACY || !want.re.is_finite() || !want.im.is_finite() {
            continue;
        }
        let got = f.at(s);
        if want.norm() == 0.0 {
            continue;
        }
        checked += 1;
        // A NaN difference fails too.
        let within = (got - want).norm() <= (SECTION_TOL + bound) * want.norm();
        if !within {
            return false;
        }
    }
    checked > 0 || roots_verified
}

/// Zero-pole-gain model k·Π(s − zᵢ)/Π(s − pᵢ).
#[derive(Debug, Clone)]
pub struct Zpk {
    zeros: Vec<Complex64>,
    poles: Vec<Complex64>,
    gain: f64,
    num: Poly,
    den: Poly,
}

impl Zpk {
    /// `zeros` and `poles` as `[re, im]` pairs; complex values must come with
    /// their conjugates (a real system), matched to 1e-9 relative.
    pub fn new(zeros: &[[f64; 2]], poles: &[[f64; 2]], gain: f64) -> Result<Self> {
        if !gain.is_finite() {
            return Err(Error::invalid(
                "zpk.gain",
                format!("is {gain}; must be finite"),
            ));
        }
        if gain == 0.0 {
            return Err(Error::invalid(
                "zpk.gain",
                "is zero: the block would open the loop",
            ));
        }
        let zeros = Self::roots("zpk.zeros", zeros)?;
        let poles = Self::roots("zpk.poles", poles)?;
        let num = Poly::from_roots(&zeros).scale(gain);
        let den = Poly::from_roots(&poles);
        Ok(Zpk {
            zeros,
            poles,
            gain,
            num,
            den,
        })
    }

    fn roots(field: &str, pairs: &[[f64; 2]]) -> Result<Vec<Complex64>> {
        if pairs.len() > MAX_ORDER {
            return Err(Error::invalid(
                field,
                format!("{} roots exceed the limit of {MAX_ORDER}", pairs.len()),
            ));
        }
        let roots: Vec<Complex64> = pairs.iter().map(|p| Complex64::new(p[0], p[1])).collect();
        for (i, r) in roots.iter().enumerate() {
            if !r.re.is_finite() || !r.im.is_finite() {
                return Err(Error::invalid(format!("{field}[{i}]"), "must be finite"));
            }
        }
        let mut used = vec![false; roots.len()];
        for i in 0..roots.len() {
            if roots[i].im == 0.0 || used[i] {
                continue;
            }
            let tol = 1e-9 * roots[i].norm();
            let partner = (0..roots.len())
                .find(|&j| j != i && !used[j] && (roots[j] - roots[i].conj()).norm() <= tol);
            match partner {
                Some(j) => {
                    used[i] = true;
                    used[j] = true;
                }
                None => {
                    return Err(Error::invalid(
                        format!("{field}[{i}]"),
                        format!(
                            "complex value [{}, {}] has no conjugate [{}, {}] in the list",
                            roots[i].re, roots[i].im, roots[i].re, -roots[i].im
                        ),
                    ))
                }
            }
        }
        Ok(roots)
    }

    /// The gain k.
    pub fn gain(&self) -> f64 {
        self.gain
    }

    /// k·Π(s − zᵢ)/Π(s − pᵢ), factors interleaved to avoid overflow.
    pub fn eval(&self, s: Complex64) -> Complex64 {
        let mut v = Complex64::new(self.gain, 0.0);
        let n = self.zeros.len().max(self.poles.len());
        for i in 0..n {
            if let Some(z) = self.zeros.get(i) {
                v *= s - z;
            }
            if let Some(p) = self.poles.get(i) {
                v = super::factored::complex_div(v, s - p);
            }
        }
        v
    }
}

/// Pure time delay e^{−sτ}, τ ≥ 0 in seconds.
#[derive(Debug, Clone, Copy)]
pub struct Delay {
    /// Delay τ, s (finite, ≥ 0).
    pub tau: f64,
}

impl Delay {
    /// A delay of `tau` seconds. Errors: `delay` when `tau` is negative or not finite.
    pub fn new(tau: f64) -> Result<Self> {
        if !tau.is_finite() {
            return Err(Error::invalid("delay", format!("is {tau}; must be finite")));
        }
        if tau < 0.0 {
            return Err(Error::invalid(
                "delay",
                format!("is {tau} s; a delay cannot be negative (non-causal)"),
            ));
        }
        Ok(Delay { tau })
    }
}

/// Output of the short-period model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PitchOutput {
    /// Pitch rate q (rad/s per rad of surface).
    Q,
    /// Angle of attack α (rad per rad).
    Alpha,
}

/// Short-period approximation of the paper's Eq. 9: states (α, q), input δ.
///
/// ẋ = [[Z_α, 1 + Z_q], [M_α, M_q]]·x + [Z_δ, M_δ]ᵀ·δ. Derivatives are
/// dimensional (1/s, 1/s², …); a positive real eigenvalue is the static
/// instability p_u of Eq. 10.
#[derive(Debug, Clone, Copy)]
pub struct ShortPeriod {
    /// Z_α, 1/s: α term of α̇.
    pub z_alpha: f64,
    /// Z_q, dimensionless: q term of α̇ (the matrix entry is 1 + Z_q).
    pub z_q: f64,
    /// M_α, 1/s²: pitch stiffness (M_α > 0 destabilises).
    pub m_alpha: f64,
    /// M_q, 1/s: pitch damping.
    pub m_q: f64,
    /// Z_δ, 1/s: surface term of α̇.
    pub z_delta: f64,
    /// M_δ, 1/s²: control power of the surface.
    pub m_delta: f64,
    /// Output measured: q or α.
    pub output: PitchOutput,
}

impl ShortPeriod {
    /// The state-space block of Eq. 9.
    pub fn to_state_space(&self) -> Result<StateSpace> {
        let fields = [
            ("z_alpha", self.z_alpha),
            ("z_q", self.z_q),
            ("m_alpha", self.m_alpha),
            ("m_q", self.m_q),
            ("z_delta", self.z_delta),
            ("m_delta", self.m_delta),
        ];
        for (name, v) in fields {
            if !v.is_finite() {
                return Err(Error::invalid(
                    format!("short_period.{name}"),
                    format!("is {v}; must be finite"),
                ));
            }
        }
        if self.z_delta == 0.0 && self.m_delta == 0.0 {
            return Err(Error::invalid(
                "short_period.m_delta",
                "z_delta and m_delta are both zero: the surface has no effect",
            ));
        }
        let a = vec![
            vec![self.z_alpha, 1.0 + self.z_q],
            vec![self.m_alpha, self.m_q],
        ];
        let b = vec![vec![self.z_delta], vec![self.m_delta]];
        let c = match self.output {
            PitchOutput::Q => vec![vec![0.0, 1.0]],
            PitchOutput::Alpha => vec![vec![1.0, 0.0]],
        };
        StateSpace::new(&a, &b, &c, &[vec![0.0]]).map_err(|e| match e {
            Error::InvalidInput { reason, .. } => Error::invalid("short_period", reason),
            other => other,
        })
    }
}

/// One element of a loop in series.
#[derive(Debug, Clone)]
pub enum Block {
    /// Transfer function num(s)/den(s).
    Tf(TransferFunction),
    /// Zero-pole-gain model.
    Zpk(Zpk),
    /// SISO state space.
    Ss(StateSpace),
    /// Pure time delay e^{−sτ}.
    Delay(Delay),
}

impl Block {
    /// Frequency response at complex `s` (use `lti::jw(ω)` for s = jω).
    pub fn eval(&self, s: Complex64) -> Complex64 {
        match self {
            Block::Tf(tf) => tf.eval(s),
            Block::Zpk(z) => z.eval(s),
            Block::Ss(ss) => ss.eval(s),
            Block::Delay(d) => (-s * d.tau).exp(),
        }
    }

    /// Poles of the block, rad/s (none for a delay).
    pub fn poles(&self) -> &[Complex64] {
        match self {
            Block::Tf(tf) => &tf.poles,
            Block::Zpk(z) => &z.poles,
            Block::Ss(ss) => ss.poles(),
            Block::Delay(_) => &[],
        }
    }

    /// Zeros of the block, rad/s (none for a delay).
    pub fn zeros(&self) -> &[Complex64] {
        match self {
            Block::Tf(tf) => &tf.zeros,
            Block::Zpk(z) => &z.zeros,
            Block::Ss(ss) => ss.zeros(),
            Block::Delay(_) => &[],
        }
    }

    /// Whether the loop may evaluate this block from its poles and zeros
    /// (always for zpk; for tf and ss when the sections were verified
    /// against the native evaluation). Delays are never factored.
    pub fn factorable(&self) -> bool {
        match self {
            Block::Tf(tf) => tf.factorable,
            Block::Zpk(_) => true,
            Block::Ss(ss) => ss.factorable(),
            Block::Delay(_) => false,
        }
    }

    /// Rational part as (numerator, denominator), descending coefficients;
    /// a delay contributes (1, 1).
    pub fn rational(&self) -> (Poly, Poly) {
        match self {
            Block::Tf(tf) => (tf.num.clone(), tf.den.clone()),
            Block::Zpk(z) => (z.num.clone(), z.den.clone()),
            Block::Ss(ss) => (ss.num().clone(), ss.den().clone()),
            Block::Delay(_) => (Poly::constant(1.0), Poly::constant(1.0)),
        }
    }

    /// Delay in seconds (0 for rational blocks).
    pub fn delay(&self) -> f64 {
        match self {
            Block::Delay(d) => d.tau,
            _ => 0.0,
        }
    }

    /// Notes on how the block's poles were computed (ss only), for the
    /// analysis report's warnings.
    pub fn notes(&self) -> &[String] {
        match self {
            Block::Ss(ss) => ss.notes(),
            _ => &[],
        }
    }

    /// Short name used in messages: `tf`, `zpk`, `ss`, `delay`.
    pub fn kind(&self) -> &'static str {
        match self {
            Block::Tf(_) => "tf",
            Block::Zpk(_) => "zpk",
            Block::Ss(_) => "ss",
            Block::Delay(_) => "delay",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tf_high_frequency_evaluation_is_stable() {
        let tf = TransferFunction::new(
            &[1.0],
            Poly::from_roots(&[Complex64::new(-1.0, 0.0); 40]).coeffs(),
        )
        .unwrap();
        let v = tf.eval(Complex64::new(0.0, 1e3));
        let want = Complex64::new(1.0, 0.0) / Complex64::new(1.0, 1e3).powi(40);
        assert!(((v - want) / want).norm() < 1e-10);
    }

    #[test]
    fn missing_conjugate_is_an_error() {
        let err = Zpk::new(&[], &[[-1.0, 2.0]], 1.0).unwrap_err();
        assert!(err.to_string().starts_with("zpk.poles[0]:"), "{err}");
    }

    #[test]
    fn negative_delay_is_an_error() {
        assert!(Delay::new(-0.1).is_err());
    }
}

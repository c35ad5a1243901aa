//! Closed-loop poles of a rational loop under negative feedback, with
//! certified inclusion disks.
//!
//! The poles are the roots of f(s) = D(s)·(1 + L(s)) = D(s) + k·Z(s), where
//! D = Π(s − pᵢ) and Z = Π(s − zⱼ) are monic products over the open-loop
//! poles and zeros and k is the loop's gain. f is never expanded into
//! coefficients (at order 50–200 those do not determine the roots): it is
//! evaluated as a product of linear factors, with a running power-of-two
//! exponent so that neither D nor L over- or underflows, and its logarithmic
//! derivative is f'/f = (σ_p + L·σ_z)/(1 + L) with σ_p = Σ 1/(s − pᵢ) and
//! σ_z = Σ 1/(s − zⱼ).
//!
//! The roots are found by the Aberth–Ehrlich simultaneous iteration from
//! starting points on circles given by the Newton polygon of the
//! characteristic coefficients (only their magnitudes are used, which are
//! reliable even where the coefficients are not), at most [`MAX_SWEEPS`]
//! sweeps. Each root zᵢ then gets an inclusion radius
//! rᵢ = n·|f(zᵢ)| / (|lead f|·Π_{j≠i}|zᵢ − zⱼ|) with |f(zᵢ)| replaced by an
//! upper bound that includes the rounding of its evaluation: the disks
//! contain all n roots and each connected component of k disks exactly k
//! (Braess–Hadeler; Carstensen, "Inclusion of the roots of a polynomial based
//! on Gerschgorin's theorem", Numer. Math. 59, 1991). The certificate is
//! relative to the loop's poles, zeros and gain as stored (their own error is
//! that of the blocks' root finding).

use num_complex::Complex64;

use crate::lti::OpenLoop;
use crate::numerics::interrupt;
use crate::{Error, Result};

/// Most Aberth–Ehrlich sweeps (each updates every unconverged root once).
/// Typical loops converge in 5–15 sweeps, order-200 lag chains in ~40.
pub const MAX_SWEEPS: usize = 300;

/// Unit roundoff of f64.
const EPS: f64 = f64::EPSILON * 0.5;

/// Closed-loop poles with their inclusion disks.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoopPoles {
    /// The poles, conjugate pairs exact, real poles with zero imaginary part.
    pub poles: Vec<Complex64>,
    /// Inclusion radius of each pole, rad/s (∞ where no bound could be
    /// given, e.g. two iterates that coincide).
    pub radii: Vec<f64>,
    /// Component index of each pole: disks that overlap (transitively) share
    /// an index; a component of k disks holds exactly k poles.
    pub component: Vec<usize>,
    /// Sweeps taken.
    pub sweeps: usize,
    /// Every iterate's correction fell to rounding level within the cap.
    pub converged: bool,
}

/// What the inclusion disks certify about the closed right half plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Certificate {
    /// Poles certified in the open left half plane.
    pub stable: usize,
    /// Poles certified in the open right half plane.
    pub unstable: usize,
    /// Poles whose component meets the imaginary axis: not decided here.
    pub uncertain: usize,
}

impl ClosedLoopPoles {
    /// Classifies each component of disks: left of the axis, right of it,
    /// or meeting it.
    pub fn certificate(&self) -> Certificate {
        let mut c = Certificate {
            stable: 0,
            unstable: 0,
            uncertain: 0,
        };
        let n_comp = self.component.iter().copied().max().map_or(0, |m| m + 1);
        for k in 0..n_comp {
            let (mut lo, mut hi, mut count) = (f64::INFINITY, f64::NEG_INFINITY, 0);
            for i in 0..self.poles.len() {
                if self.component[i] == k {
                    lo = lo.min(self.poles[i].re - self.radii[i]);
                    hi = hi.max(self.poles[i].re + self.radii[i]);
                    count += 1;
                }
            }
            if hi < 0.0 {
                c.stable += count;
            } else if lo > 0.0 {
                c.unstable += count;
            } else {
                c.uncertain += count;
            }
        }
        c
    }
}

/// 1/z without overflow or underflow of |z|² (num-complex divides by
/// |z|², which leaves the range for |z| beyond 1e154 or below 1e-154).
#[inline]
fn recip(z: Complex64) -> Complex64 {
    let m = z.re.abs().max(z.im.abs());
    if m == 0.0 || !m.is_finite() {
        return Complex64::new(1.0, 0.0) / z;
    }
    let w = z / m;
    w.conj() / (w.norm_sqr() * m)
}

/// ⌊log₂ m⌋ of a positive finite m, read from the bits when m is normal
/// (the hot path of [`Scaled`], called for every factor of a badly scaled
/// loop): exact, where `log2().floor()` may round up just below a power of
/// two (either value keeps the scaled product in range).
#[inline]
fn binary_exponent(m: f64) -> i32 {
    if m >= f64::MIN_POSITIVE {
        ((m.to_bits() >> 52) & 0x7ff) as i32 - 1023
    } else {
        m.log2().floor() as i32
    }
}

/// A complex number times 2^exp: products of hundreds of factors without
/// overflow or underflow.
#[derive(Debug, Clone, Copy)]
struct Scaled {
    v: Complex64,
    exp: i32,
}

impl Scaled {
    fn new(v: Complex64) -> Self {
        let mut s = Scaled { v, exp: 0 };
        s.renormalise();
        s
    }

    #[inline]
    fn mul(&mut self, z: Complex64) {
        self.v *= z;
        let m = self.v.norm_sqr();
        if !(1e-200..=1e200).contains(&m) {
            self.renormalise();
        }
    }

    #[inline]
    fn div(&mut self, z: Complex64) {
        self.v *= recip(z);
        let m = self.v.norm_sqr();
        if !(1e-200..=1e200).contains(&m) {
            self.renormalise();
        }
    }

    fn renormalise(&mut self) {
        let m = self.v.re.abs().max(self.v.im.abs());
        if m == 0.0 || !m.is_finite() {
            return;
        }
        let e = binary_exponent(m);
        // 2^−e exactly: from the bits when it is a normal number.
        let scale = if (-1023..=1022).contains(&e) {
            f64::from_bits(((1023 - e) as u64) << 52)
        } else {
            2f64.powi(-e)
        };
        self.v *= scale;
        self.exp += e;
    }

    /// ln|value|.
    fn ln_abs(&self) -> f64 {
        self.v.norm().ln() + self.exp as f64 * std::f64::consts::LN_2
    }

    /// The value as a plain f64 complex (∞ or 0 when out of range).
    fn value(&self) -> Complex64 {
        // Two steps so that an exponent beyond ±1023 saturates smoothly.
        let half = self.exp / 2;
        self.v * 2f64.powi(half) * 2f64.powi(self.exp - half)
    }
}

/// The loop's rational part as roots and gain.
struct Characteristic<'a> {
    poles: &'a [Complex64],
    zeros: &'a [Complex64],
    gain: f64,
    /// Leading coefficient of f (1 for a strictly proper loop, 1 + k for a
    /// biproper one).
    lead: f64,
}

/// Values of the characteristic function at one point.
struct Evaluation {
    /// f'/f.
    log_derivative: Complex64,
    /// ln|D(s)|.
    ln_d: f64,
    /// ln|L(s)|.
    ln_l: f64,
    /// |1 + L(s)| as computed.
    one_plus_l: f64,
}

impl Characteristic<'_> {
    /// ln|k·Z(s)| at an open-loop pole s that is no zero, where
    /// f = D + k·Z = k·Z exactly; `None` elsewhere.
    fn ln_gain_times_zeros_at_pole(&self, s: Complex64) -> Option<f64> {
        if !self.poles.contains(&s) || self.zeros.contains(&s) {
            return None;
        }
        let mut v = Scaled::new(Complex64::new(self.gain, 0.0));
        for &z in self.zeros {
            v.mul(s - z);
        }
        let ln = v.ln_abs();
        ln.is_finite().then_some(ln)
    }

    /// f'/f and the magnitudes at s; `None` when s hits a pole or zero
    /// exactly (the caller nudges s).
    fn at(&self, s: Complex64) -> Option<Evaluation> {
        let mut sig_p = Complex64::new(0.0, 0.0);
        let mut sig_z = Complex64::new(0.0, 0.0);
        let mut d = Scaled::new(Complex64::new(1.0, 0.0));
        let mut n = Scaled::new(Complex64::new(self.gain, 0.0));
        for &p in self.poles {
            let f = s - p;
            if f.re == 0.0 && f.im == 0.0 {
                return None;
            }
            sig_p += recip(f);
            d.mul(f);
        }
        for &z in self.zeros {
            let f = s - z;
            if f.re == 0.0 && f.im == 0.0 {
                return None;
            }
            sig_z += recip(f);
            n.mul(f);
        }
        let ln_d = d.ln_abs();
        let mut ratio = n;
        ratio.div(d.v);
        ratio.exp -= d.exp;
        let ln_l = ratio.ln_abs();
        let (log_derivative, one_plus_l) = if ln_l <= 0.0 {
            let l = ratio.value();
            ((sig_p + l * sig_z) / (1.0 + l), (1.0 + l).norm())
        } else {
            // |L| > 1: divide through by L (1/L may underflow to 0, harmlessly).
            let mut inv = Scaled::new(Complex64::new(1.0, 0.0));
            inv.div(ratio.v);
            inv.exp -= ratio.exp;
            let li = inv.value();
            let w = (sig_p * li + sig_z) / (li + 1.0);
            (w, (1.0 + li).norm() * ln_l.exp())
        };
        Some(Evaluation {
            log_derivative,
            ln_d,
            ln_l,
            one_plus_l,
        })
    }
}

/// L(s) of the loop's rational part as a product of linear factors over
/// its poles and zeros with a running exponent: finite wherever the value
/// is, however large |s| or the roots (the factored form's quadratic
/// sections overflow beyond |s| ≈ 1e154). Slower than
/// [`OpenLoop::eval`]; for the points where that overflows.
pub(crate) fn rational_value(l: &OpenLoop, s: Complex64) -> Complex64 {
    let mut v = Scaled::new(Complex64::new(l.num().leading() / l.den().leading(), 0.0));
    for &z in l.zeros() {
        v.mul(s - z);
    }
    for &p in l.poles() {
        v.div(s - p);
    }
    v.value()
}

/// Closed-loop poles of a loop without delay (the roots of den + num), each
/// with a certified inclusion disk. Errors (precondition) for a loop with a
/// delay, whose closed loop has infinitely many poles.
pub fn closed_loop_poles(l: &OpenLoop) -> Result<ClosedLoopPoles> {
    if l.delay() > 0.0 {
        return Err(Error::precondition(
            "loop",
            "a loop with a delay has infinitely many closed-loop poles",
        ));
    }
    let poles = l.poles();
    let zeros = l.zeros();
    let n = poles.len();
    let gain = l.num().leading() / l.den().leading();
    if !gain.is_finite() || poles.iter().chain(zeros).any(|p| !p.is_finite()) {
        return Err(Error::numerical(
            "closed-loop poles",
            "an open-loop pole, zero or the gain is not a finite number",
        ));
    }
    let lead = if zeros.len() == n { 1.0 + gain } else { 1.0 };
    if n == 0 {
        return Ok(ClosedLoopPoles {
            poles: Vec::new(),
            radii: Vec::new(),
            component: Vec::new(),
            sweeps: 0,
            converged: true,
        });
    }
    let ch = Characteristic {
        poles,
        zeros,
        gain,
        lead,
    };
    let char_poly = l.den().add(l.num());
    let (mut z, settled) = perturbed_poles(&ch)
        .unwrap_or_else(|| (initial_guesses(char_poly.coeffs(), n), vec![false; n]));
    let (sweeps, converged) = aberth(&ch, &mut z, settled);
    make_conjugate(&mut z);
    if z.iter().any(|p| !p.is_finite()) {
        // A root at the edge of f64 (|s| ≈ 1.8e308) that the iteration
        // cannot hold: no pole list rather than a pole that is not a number.
        return Err(Error::numerical(
            "closed-loop poles",
            "a closed-loop pole lies beyond the f64 range (|s| > 1.8e308); rescale the time unit",
        ));
    }
    let radii = inclusion_radii(&ch, &z);
    let component = components(&z, &radii);
    Ok(ClosedLoopPoles {
        poles: z,
        radii,
        component,
        sweeps,
        converged,
    })
}

/// Bounds on a closed-loop pole's error, rad/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoleError {
    /// On the distance to the true pole.
    pub abs: f64,
    /// On the error of the real part alone (≤ `abs`): a polished pole's
    /// real part can be known far better than its position when its
    /// imaginary part is not a binary64 number (−1 ± j·√1e50).
    pub re: f64,
}

impl PoleError {
    /// Both bounds equal to an inclusion radius.
    pub fn radius(r: f64) -> Self {
        PoleError { abs: r, re: r }
    }
}

/// Closed-loop poles after polishing, each with its error bounds.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PolishedPoles {
    /// The poles, rad/s, in the order of [`ClosedLoopPoles::poles`].
    pub poles: Vec<Complex64>,
    /// Error bounds of each pole.
    pub errors: Vec<PoleError>,
}

/// The poles, those whose inclusion disk meets the imaginary axis polished
/// by Newton's method on the characteristic polynomial `desc` (den + num,
/// descending) evaluated in double-double arithmetic: where D + k·Z in
/// binary64 cannot place a lightly damped pole's real part (1e50/(s+1)²:
/// ±7e10 around −1 ± 1e25 j), the coefficients as given can (Vieta: the
/// pair's real part is −1). A polished pole replaces the original only if
/// Newton converges inside its disk; the stability verdict is not changed
/// by this (the argument principle decided it).
pub(crate) fn polished_on_coefficients(cl: &ClosedLoopPoles, desc: &[f64]) -> PolishedPoles {
    let mut out = PolishedPoles {
        poles: cl.poles.clone(),
        errors: cl.radii.iter().map(|&r| PoleError::radius(r)).collect(),
    };
    if desc.iter().any(|c| !c.is_finite())
        || desc.len() != cl.poles.len() + 1
        || cl.poles.len() > MAX_POLISHED_ORDER
    {
        return out;
    }
    for (i, (p, r)) in cl.poles.iter().zip(&cl.radii).enumerate() {
        if p.re.abs() > *r || p.im < 0.0 {
            continue;
        }
        if let Some((z, e)) = newton_dd(desc, *p, *r) {
            out.poles[i] = z;
            out.errors[i] = e;
            // Its conjugate partner, for a pole off the real axis.
            if p.im > 0.0 {
                if let Some(j) = (0..out.poles.len()).find(|&j| cl.poles[j] == p.conj() && j != i) {
                    out.poles[j] = z.conj();
                    out.errors[j] = e;
                }
            }
        }
    }
    out
}

/// Highest closed-loop order whose poles are polished on the characteristic
/// coefficients: beyond it the coefficients no longer determine the roots
/// (see the module's note) and each polish costs 20 double-double Horner
/// passes per pole.
pub(crate) const MAX_POLISHED_ORDER: usize = 48;

/// Unit roundoff of double-double arithmetic (2⁻¹⁰⁶), with a factor 2 for
/// the complex products.
const DD_EPS: f64 = 2.0 * 1.232_595_164_407_831e-32;

/// Newton's method from `z0` on the polynomial `desc` (Horner in
/// double-double), at most 20 steps; the root if the steps converge to
/// rounding within `radius` of `z0`, with its error bounds.
fn newton_dd(desc: &[f64], z0: Complex64, radius: f64) -> Option<(Complex64, PoleError)> {
    let mut z = z0;
    for _ in 0..20 {
        let (f, df, _) = horner_dd(desc, z);
        if !(f.size().is_finite() && df.size().is_finite()) || df.size() == 0.0 {
            return None;
        }
        let step = f.div(df).to_c64();
        if !(step.re.is_finite() && step.im.is_finite()) {
            return None;
        }
        z -= step;
        // Componentwise: the real part of a pole at 1e150 j is what is
        // wanted, and |step| ≤ ε|z| would accept it 1e134 off.
        let settled = |d: f64, x: f64| d.abs() <= 4.0 * f64::EPSILON * x.abs();
        if settled(step.re, z.re) && settled(step.im, z.im) {
            let z = if z0.im == 0.0 {
                Complex64::new(z.re, 0.0)
            } else {
                z
            };
            if (z - z0).norm() > radius {
                return None;
            }
            return Some((z, newton_error(desc, z, radius)));
        }
    }
    None
}

/// Error bounds of an approximate simple root z of `desc` from one more
/// Newton step δ = f(z)/f′(z) in double-double: the residual's rounding
/// ρ = 4n·u_dd·Σ|aᵢ||z|ⁱ/|f′(z)| (in root units) and the quadratic term
/// κ = (|δ| + ρ)²·|f″(z)|/|f′(z)| (Newton–Kantorovich), doubled for the
/// higher terms: |error| ≤ 2(|δ| + ρ + κ) and |error of Re| ≤ 2(|Re δ| + ρ + κ).
/// Valid while the quadratic model holds, (|δ| + ρ)·|f″|/|f′| ≤ 0.1; the
/// inclusion `radius` otherwise.
fn newton_error(desc: &[f64], z: Complex64, radius: f64) -> PoleError {
    let (f, df, d2f) = horner_dd(desc, z);
    let delta = f.div(df).to_c64();
    let size: f64 = desc.iter().fold(0.0, |acc, c| acc * z.norm() + c.abs());
    let n = desc.len() as f64;
    let (d1, d2) = (df.size(), d2f.size());
    let rho = 4.0 * n * DD_EPS * size / d1;
    let h = (delta.norm() + rho) * d2 / d1;
    let kappa = (delta.norm() + rho) * h;
    let abs = 2.0 * (delta.norm() + rho + kappa);
    let re = 2.0 * (delta.re.abs() + rho + kappa);
    if !(h <= 0.1 && abs.is_finite() && abs <= radius) {
        return PoleError::radius(radius);
    }
    PoleError { abs, re }
}

/// (p(z), p′(z), p″(z)) of the descending coefficients `desc`, by Horner's
/// rule in double-double.
fn horner_dd(
    desc: &[f64],
    z: Complex64,
) -> (
    crate::numerics::dd::Cdd,
    crate::numerics::dd::Cdd,
    crate::numerics::dd::Cdd,
) {
    use crate::numerics::dd::Cdd;
    let zc = Cdd::from_c64(z);
    let zero = Cdd::from_c64(Complex64::new(0.0, 0.0));
    let (mut f, mut df, mut half_d2f) = (zero, zero, zero);
    for &c in desc {
        half_d2f = half_d2f.mul(zc).add(df);
        df = df.mul(zc).add(f);
        f = f.mul(zc).add(Cdd::from_c64(Complex64::new(c, 0.0)));
    }
    (f, df, half_d2f.scale(1))
}

/// Damping |Re q|/Im q below which a resonance is narrower than the peak
/// search resolves in ω (its tolerance is [`super::peaks::PEAK_XTOL`]): its
/// height is then taken from [`resonance_peak`].
pub(crate) const NARROW_RESONANCE: f64 = 1e-6;

/// Largest relative error bound with which [`resonance_peak`] gives a value.
pub(crate) const RESONANCE_RTOL: f64 = 1e-3;

/// The height of the resonance of one closed-loop pole.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ResonancePeak {
    /// |S(j·Im q)|.
    pub ms: f64,
    /// |T(j·Im q)|.
    pub mt: f64,
    /// Im q, rad/s.
    pub freq: f64,
    /// Bound on the relative error of both values, from the poles' error
    /// bounds: (error of Re q)/|Re q| + Σ_{i≠k} errorᵢ/|j·Im q − qᵢ| plus
    /// 4n ulps of rounding.
    pub rel_error: f64,
}

/// |S| and |T| at s = j·Im q for the closed-loop pole `cl[k]` of `l` (a
/// stable pole, Im q > 0), from the factored forms
/// S = Π(s − pᵢ)/(c·Π(s − qᵢ)) and T = g·Π(s − zⱼ)/(c·Π(s − qᵢ)) (pᵢ, zⱼ
/// the open-loop poles and zeros, qᵢ the closed-loop poles `cl` with error
/// bounds `errors`, g the loop gain, c = 1 + g for a biproper loop and 1
/// otherwise). Each distance |j·Im q − x| is taken as
/// hypot(Re x, Im x − Im q), so q's own factor is exactly |Re q| although
/// j·Im q is not a binary64 number: this is the height of a resonance too
/// narrow for any sampling in ω (for damping ζ the supremum is within ζ²
/// relative of it). Summed in logarithms, so nothing overflows at order 200.
/// `None` when the counts do not match (an improper closed loop) or the
/// poles' bounds allow more than [`RESONANCE_RTOL`] relative error.
pub(crate) fn resonance_peak(
    l: &OpenLoop,
    cl: &[Complex64],
    errors: &[PoleError],
    k: usize,
) -> Option<ResonancePeak> {
    let (poles, zeros) = (l.poles(), l.zeros());
    let q = *cl.get(k)?;
    if poles.len() != cl.len() || errors.len() != cl.len() || zeros.len() > poles.len() {
        return None;
    }
    if !(q.re < 0.0 && q.im > 0.0) {
        return None;
    }
    let dist = |x: &Complex64| x.re.hypot(x.im - q.im);
    let rounding = 4.0 * (poles.len() + cl.len() + 1) as f64 * f64::EPSILON;
    // q's own factor is |Re q| (the supremum over ω sits at the true Im q);
    // the others move with every coordinate of their pole.
    let rel_error = cl
        .iter()
        .zip(errors)
        .enumerate()
        .map(|(i, (x, e))| if i == k { e.re } else { e.abs } / dist(x))
        .sum::<f64>()
        + rounding;
    if rel_error.is_nan() || rel_error > RESONANCE_RTOL {
        return None;
    }
    let gain = l.num().leading() / l.den().leading();
    let lead = if zeros.len() == poles.len() {
        1.0 + gain
    } else {
        1.0
    };
    let ln_cl: f64 = cl.iter().map(|x| dist(x).ln()).sum::<f64>() + lead.abs().ln();
    let ln_s = poles.iter().map(|x| dist(x).ln()).sum::<f64>() - ln_cl;
    let ln_t = zeros.iter().map(|x| dist(x).ln()).sum::<f64>() + gain.abs().ln() - ln_cl;
    let (ms, mt) = (ln_s.exp(), ln_t.exp());
    (ms.is_finite() && mt.is_finite()).then_some(ResonancePeak {
        ms,
        mt,
        freq: q.im,
        rel_error,
    })
}

/// The closed-loop poles whose resonance is narrower than the peak search
/// resolves (damping below [`NARROW_RESONANCE`]), with their heights where
/// the poles are known well enough ([`resonance_peak`]; `None` otherwise).
pub(crate) fn narrow_resonances(
    l: &OpenLoop,
    cl: &[Complex64],
    errors: &[PoleError],
) -> Vec<(usize, Option<ResonancePeak>)> {
    (0..cl.len())
        .filter(|&k| cl[k].im > 0.0 && cl[k].re < 0.0 && -cl[k].re < NARROW_RESONANCE * cl[k].im)
        .map(|k| (k, resonance_peak(l, cl, errors, k)))
        .collect()
}

/// Starting points for a loop that is small at its own poles: each closed-loop
/// pole near the open-loop pole pᵢ it moved from, at pᵢ − rᵢ (rᵢ the residue
/// of L at pᵢ: 1 + rᵢ/(s − pᵢ) = 0 to first order), when every |rᵢ| is below
/// a tenth of pᵢ's distance to the other poles and zeros. Aberth's iteration
/// then converges in a few sweeps where the Newton-polygon circles take
/// ~150 for 198 clustered real poles. With each start, whether it is final:
/// a shift |rᵢ| ≤ 4ε|pᵢ| is below Aberth's own stopping test, and the
/// closed-loop pole is pᵢ − rᵢ to rounding. `None` (use the circles) for
/// repeated poles, a biproper loop or a residue too large.
fn perturbed_poles(ch: &Characteristic) -> Option<(Vec<Complex64>, Vec<bool>)> {
    let (poles, zeros) = (ch.poles, ch.zeros);
    if zeros.len() >= poles.len() || poles.is_empty() {
        return None;
    }
    let (mut out, mut settled) = (Vec::with_capacity(poles.len()), Vec::new());
    for (i, &p) in poles.iter().enumerate() {
        let mut r = Scaled::new(Complex64::new(ch.gain, 0.0));
        let mut nearest = f64::INFINITY;
        for &z in zeros {
            r.mul(p - z);
            nearest = nearest.min((p - z).norm());
        }
        for (j, &q) in poles.iter().enumerate() {
            if j != i {
                r.div(p - q);
                nearest = nearest.min((p - q).norm());
            }
        }
        let r = r.value();
        if !(r.re.is_finite() && r.im.is_finite() && r.norm() < 0.1 * nearest) {
            return None;
        }
        out.push(p - r);
        settled.push(r.norm() <= 4.0 * EPS * p.norm());
    }
    Some((out, settled))
}

/// Starting points: for each edge of the upper convex hull of
/// (k, ln|aₖ|) (aₖ the coefficient of sᵏ), as many points as the edge spans
/// on the circle of the edge's radius, at angles offset so that no two
/// circles align and none lies on the real axis (Bini 1996).
fn initial_guesses(desc: &[f64], n: usize) -> Vec<Complex64> {
    let deg = desc.len().saturating_sub(1);
    // Ascending, log magnitudes; zero coefficients skipped.
    let pts: Vec<(usize, f64)> = (0..=deg)
        .filter_map(|k| {
            let a = desc[deg - k].abs();
            (a > 0.0 && a.is_finite()).then(|| (k, a.ln()))
        })
        .collect();
    let mut hull: Vec<(usize, f64)> = Vec::with_capacity(pts.len());
    for &p in &pts {
        while hull.len() >= 2 {
            let (a, b) = (hull[hull.len() - 2], hull[hull.len() - 1]);
            // Drop b if it lies on or below the chord a → p.
            let cross = (b.0 - a.0) as f64 * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0) as f64;
            if cross >= 0.0 {
                hull.pop();
            } else {
                break;
            }
        }
        hull.push(p);
    }
    let mut out = Vec::with_capacity(n);
    let offset = 0.7;
    let first_r = if hull.len() >= 2 {
        ((hull[0].1 - hull[1].1) / (hull[1].0 - hull[0].0) as f64).exp()
    } else {
        1.0
    };
    // Roots at the origin (lowest coefficients zero): near it.
    if let Some(&(k0, _)) = hull.first() {
        for t in 0..k0 {
            let th = std::f64::consts::TAU * t as f64 / k0 as f64 + offset;
            out.push(Complex64::from_polar(1e-3 * first_r, th));
        }
    }
    for w in hull.windows(2) {
        let (i, j) = (w[0].0, w[1].0);
        let m = j - i;
        let r = ((w[0].1 - w[1].1) / m as f64).exp();
        let r = if r.is_finite() && r > 0.0 { r } else { 1.0 };
        for t in 0..m {
            let th = std::f64::consts::TAU * (t as f64 / m as f64 + i as f64 / n as f64) + offset;
            out.push(Complex64::from_polar(r, th));
        }
    }
    // The characteristic degree is n unless 1 + L(∞) = 0 (then fewer
    // coefficients exist): pad far out.
    let far = out.iter().map(|z| z.norm()).fold(first_r, f64::max);
    while out.len() < n {
        let th = std::f64::consts::TAU * out.len() as f64 / n as f64 + offset;
        out.push(Complex64::from_polar(2.0 * far, th));
    }
    out.truncate(n);
    out
}

/// Aberth–Ehrlich iteration in place (Gauss–Seidel order); returns (sweeps,
/// converged). A root is done when its correction is below 4 ulp of it, or
/// when it stops shrinking at the level of the evaluation noise (1e-12
/// relative: clusters of nearly repeated poles). `done` marks the roots that
/// start final.
fn aberth(ch: &Characteristic, z: &mut [Complex64], mut done: Vec<bool>) -> (usize, bool) {
    let n = z.len();
    let mut last = vec![f64::INFINITY; n];
    for sweep in 1..=MAX_SWEEPS {
        if interrupt::requested() {
            return (sweep, false);
        }
        let mut all = true;
        for i in 0..n {
            if done[i] {
                continue;
            }
            let zi = z[i];
            let Some(e) = ch.at(zi) else {
                // On a pole or zero exactly: step off it.
                z[i] = zi * (1.0 + 1e-8) + Complex64::new(0.0, 1e-300);
                all = false;
                continue;
            };
            let g = e.log_derivative;
            let mut a = Complex64::new(0.0, 0.0);
            for (j, &zj) in z.iter().enumerate() {
                if j != i {
                    let d = zi - zj;
                    if d.re != 0.0 || d.im != 0.0 {
                        a += recip(d);
                    }
                }
            }
            let denom = g - a;
            // Componentwise tests: |·|² under- and overflows for roots
            // beyond 1e±154.
            if !(denom.re.is_finite() && denom.im.is_finite())
                || (denom.re == 0.0 && denom.im == 0.0)
            {
                // f(zᵢ) = 0 to working precision (g = ∞) or a degenerate step.
                done[i] = !(g.re.is_finite() && g.im.is_finite()) || e.one_plus_l == 0.0;
                all &= done[i];
                continue;
            }
            let corr = recip(denom);
            let next = zi - corr;
            if !(next.re.is_finite() && next.im.is_finite()) {
                all = false;
                continue;
            }
            z[i] = next;
            let c = corr.norm();
            let size = next.norm();
            if c <= 4.0 * EPS * size || (c <= 1e-12 * size && c >= 0.5 * last[i]) || c == 0.0 {
                done[i] = true;
            } else {
                all = false;
            }
            last[i] = c;
        }
        if all {
            return (sweep, true);
        }
    }
    (MAX_SWEEPS, false)
}

/// Conjugate-exact output: each root in the upper half plane is paired with
/// the nearest unpaired one in the lower; the pair is replaced by its
/// symmetric average; unpaired roots are real (their imaginary part is
/// rounding noise) and get Im = 0.
fn make_conjugate(z: &mut [Complex64]) {
    let n = z.len();
    let mut paired = vec![false; n];
    let mut order: Vec<usize> = (0..n).filter(|&i| z[i].im > 0.0).collect();
    order.sort_by(|&a, &b| z[b].im.total_cmp(&z[a].im));
    for i in order {
        let target = z[i].conj();
        let best = (0..n)
            .filter(|&j| !paired[j] && j != i && z[j].im < 0.0)
            .min_by(|&a, &b| (z[a] - target).norm().total_cmp(&(z[b] - target).norm()));
        if let Some(j) = best {
            // Pair only genuine mirror images (else the two are real roots
            // perturbed off the axis, handled below).
            if (z[j] - target).norm() < z[i].im {
                let avg = 0.5 * (z[i] + z[j].conj());
                z[i] = avg;
                z[j] = avg.conj();
                paired[i] = true;
                paired[j] = true;
            }
        }
    }
    for (zi, p) in z.iter_mut().zip(&paired) {
        if !p {
            zi.im = 0.0;
        }
    }
}

/// Inclusion radius of each root (see the module doc): n·|f(zᵢ)|ᵇᵒᵘⁿᵈ /
/// (|lead|·Π_{j≠i}|zᵢ − zⱼ|). The bound on |f| = |D|·|1 + L| adds to the
/// computed |1 + L| the rounding of L (16(n + m + 2) ulp relative: one
/// rounding per factor and per product, doubled) and one ulp.
fn inclusion_radii(ch: &Characteristic, z: &[Complex64]) -> Vec<f64> {
    let n = z.len();
    let eta = 16.0 * EPS * (ch.poles.len() + ch.zeros.len() + 2) as f64;
    z.iter()
        .enumerate()
        .map(|(i, &zi)| {
            let mut sep = Scaled::new(Complex64::new(1.0, 0.0));
            for (j, &zj) in z.iter().enumerate() {
                if j != i {
                    let d = zi - zj;
                    if d.re == 0.0 && d.im == 0.0 {
                        return f64::INFINITY;
                    }
                    sep.mul(d);
                }
            }
            let ln_f = match ch.at(zi) {
                Some(e) => e.ln_d + (e.one_plus_l + eta * e.ln_l.exp() + EPS).ln(),
                None => match ch.ln_gain_times_zeros_at_pole(zi) {
                    // On an open-loop pole D = 0 exactly: f = k·Z there.
                    Some(ln) => ln + eta.ln_1p(),
                    None => return f64::INFINITY,
                },
            };
            let ln_r = (n as f64).ln() + ln_f - ch.lead.abs().ln() - sep.ln_abs();
            let r = ln_r.exp();
            if r.is_nan() {
                f64::INFINITY
            } else {
                r
            }
        })
        .collect()
}

/// Connected components of the overlap graph of the disks (union–find,
/// O(n²)); returns a component index per disk, numbered from 0.
fn components(z: &[Complex64], r: &[f64]) -> Vec<usize> {
    crate::numerics::components::components(z.len(), |i, j| {
        (z[i] - z[j]).norm() <= r[i] + r[j] || !(r[i] + r[j]).is_finite()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lti::{Block, TransferFunction};

    fn tf(num: &[f64], den: &[f64]) -> OpenLoop {
        OpenLoop::new(vec![Block::Tf(TransferFunction::new(num, den).unwrap())]).unwrap()
    }

    #[test]
    fn second_order_closed_form() {
        // 2/(s² + 2s + 2) → s² + 2s + 4: −1 ± j√3.
        let cl = closed_loop_poles(&tf(&[2.0], &[1.0, 2.0, 2.0])).unwrap();
        assert!(cl.converged);
        let mut p = cl.poles.clone();
        p.sort_by(|a, b| a.im.total_cmp(&b.im));
        assert!((p[0] - Complex64::new(-1.0, -3f64.sqrt())).norm() < 1e-15);
        assert_eq!(p[0], p[1].conj());
        let c = cl.certificate();
        assert_eq!((c.stable, c.unstable, c.uncertain), (2, 0, 0));
        for (pi, ri) in p.iter().zip(&cl.radii) {
            assert!(
                *ri < 1e-13
                    && *ri >= (pi - Complex64::new(-1.0, pi.im.signum() * 3f64.sqrt())).norm()
            );
        }
    }

    #[test]
    fn unstable_and_biproper() {
        // (s + 3)/(s − 1)·(−0.5): 1 + L = 0 ↔ (s − 1) − 0.5(s + 3) = 0.5s − 2.5 → s = 5.
        let cl = closed_loop_poles(&tf(&[-0.5, -1.5], &[1.0, -1.0])).unwrap();
        assert!((cl.poles[0] - 5.0).norm() < 1e-14);
        assert_eq!(cl.certificate().unstable, 1);
    }

    #[test]
    fn resonance_height_from_the_factored_form() {
        // K/(s+1)², K = 1e6: closed-loop poles −1 ± 1000j. At s = 1000j:
        // |1 + s|² = 1 + K, |s − q₊| = 1, |s − q₋| = hypot(1, 2000), so
        // |S| = (1 + K)/hypot(1, 2000) and |T| = K/hypot(1, 2000).
        let k = 1e6;
        let l = tf(&[k], &[1.0, 2.0, 1.0]);
        let cl = closed_loop_poles(&l).unwrap();
        let errors: Vec<PoleError> = cl.radii.iter().map(|&r| PoleError::radius(r)).collect();
        let up = (0..2).find(|&i| cl.poles[i].im > 0.0).unwrap();
        let rp = resonance_peak(&l, &cl.poles, &errors, up).unwrap();
        let h = 1f64.hypot(2000.0);
        assert!((rp.ms - (1.0 + k) / h).abs() <= 1e-13 * rp.ms, "{rp:?}");
        assert!((rp.mt - k / h).abs() <= 1e-13 * rp.mt, "{rp:?}");
        assert!(rp.rel_error < 1e-10 && rp.freq == cl.poles[up].im, "{rp:?}");
        // The lower pole of the pair, or poles known too roughly, give none.
        assert!(resonance_peak(&l, &cl.poles, &errors, 1 - up).is_none());
        let rough = vec![PoleError::radius(0.01); 2];
        assert!(resonance_peak(&l, &cl.poles, &rough, up).is_none());
    }

    #[test]
    fn polished_real_part_bound_holds() {
        // s² + 2s + (1 + 1e50): roots −1 ± j√(1e50 + 1), whose imaginary
        // part is no binary64 number; the real part's bound is far tighter
        // than the position's, and both hold.
        let desc = [1.0, 2.0, 1e50];
        let z0 = Complex64::new(-3.0, 1e25);
        let (z, e) = newton_dd(&desc, z0, 1e12).unwrap();
        assert!((z.re + 1.0).abs() <= e.re, "{z} {e:?}");
        assert!(e.re < 1e-4 && e.re <= e.abs, "{e:?}");
        assert!((z.im - 1e25).abs() <= e.abs, "{z} {e:?}");
    }
}

//! Discrete-time blocks and loops: transfer functions and state space in z
//! (`dtf`, `dss`), continuous blocks sampled by [`c2d`] — the exact
//! zero-order hold (with the modified z-transform for a delay that is not a
//! whole number of samples) or Tustin's bilinear map (optionally prewarped)
//! — and loops of such blocks in series, all with one sample time T.
//!
//! A discrete block is stored as a rational block whose coefficients are in
//! z (the algebra of evaluation, series connection and realization is the
//! same as in s) plus a whole number of samples of delay z^{−k}. On the unit
//! circle z = e^{jωT}, 0 ≤ ω ≤ π/T (the Nyquist frequency); z = −1 is used
//! exactly at ω = π/T so that L(−1) is real.

use nalgebra::{DMatrix, DVector};
use num_complex::Complex64;

use super::block::{Block, MAX_ORDER};
use super::realization::{realize_series, Realization};
use super::{StateSpace, TransferFunction};
use crate::error::{Error, Result};
use crate::numerics::expm::expm;

/// Most samples of delay in one loop (the closed loop's state grows by one
/// per sample).
pub const MAX_DELAY_SAMPLES: usize = 200;

/// Relative distance |T₁ − T₂|/T₁ within which two blocks' sample times are
/// the same.
pub const SAMPLE_TIME_TOL: f64 = 1e-9;

/// A delay τ whose τ/T lies within this of an integer is that many samples.
const WHOLE_SAMPLE_TOL: f64 = 1e-9;

/// How `c2d` maps s to z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Discretization {
    /// Zero-order hold on the input, exact sampling of the output
    /// (step invariant); a delay becomes z^{−k} times, for its fractional
    /// part, the modified z-transform.
    Zoh,
    /// s = c·(z − 1)/(z + 1) with c = 2/T, or c = ω_p/tan(ω_p T/2) when
    /// prewarped at ω_p rad/s (the response at ω_p is then exact). Delays
    /// must be whole samples.
    Tustin {
        /// ω_p, rad/s, 0 < ω_p < π/T.
        prewarp: Option<f64>,
    },
}

/// One block in z: a rational part (coefficients in z) and `delay_samples`
/// samples of pure delay.
#[derive(Debug, Clone)]
pub struct DiscreteBlock {
    rational: Block,
    delay_samples: usize,
    dt: f64,
}

/// Sample times accepted, s: from a picosecond to ~30 000 years (π/T and
/// ωT stay well inside f64).
pub const SAMPLE_TIME_RANGE: (f64, f64) = (1e-12, 1e12);

fn check_dt(dt: f64, field: &str) -> Result<()> {
    let (lo, hi) = SAMPLE_TIME_RANGE;
    if !(dt.is_finite() && (lo..=hi).contains(&dt)) {
        return Err(Error::invalid(
            field,
            format!("is {dt}; the sample time must be between {lo:e} and {hi:e} seconds"),
        ));
    }
    Ok(())
}

/// `e` with the leading `from` of its field replaced by `to` (the blocks in
/// z reuse the validation of their continuous twins).
fn renamed(e: Error, from: &str, to: &str) -> Error {
    e.map_field(|field| match field.strip_prefix(from) {
        Some(rest) => format!("{to}{rest}"),
        None => field,
    })
}

impl DiscreteBlock {
    /// num(z)/den(z), descending coefficients, sample time `dt` seconds.
    /// A non-causal block (deg num > deg den) is refused.
    pub fn tf(num: &[f64], den: &[f64], dt: f64) -> Result<Self> {
        check_dt(dt, "dtf.dt")?;
        let tf = TransferFunction::new(num, den).map_err(|e| renamed(e, "tf.", "dtf."))?;
        let block = Block::Tf(tf);
        let (n, d) = block.rational();
        if n.degree() > d.degree() {
            return Err(Error::invalid(
                "dtf.num",
                format!(
                    "numerator degree {} exceeds denominator degree {}: the block is not causal",
                    n.degree(),
                    d.degree()
                ),
            ));
        }
        Ok(DiscreteBlock {
            rational: block,
            delay_samples: 0,
            dt,
        })
    }

    /// `x[k+1] = A x[k] + B u[k]`, `y[k] = C x[k] + D u[k]`, sample time `dt` s.
    pub fn ss(
        a: &[Vec<f64>],
        b: &[Vec<f64>],
        c: &[Vec<f64>],
        d: &[Vec<f64>],
        dt: f64,
    ) -> Result<Self> {
        check_dt(dt, "dss.dt")?;
        let ss = StateSpace::new(a, b, c, d).map_err(|e| renamed(e, "ss.", "dss."))?;
        Ok(DiscreteBlock {
            rational: Block::Ss(ss),
            delay_samples: 0,
            dt,
        })
    }

    /// `k` samples of delay, z^{−k}.
    pub fn delay(k: usize, dt: f64) -> Result<Self> {
        check_dt(dt, "dt")?;
        if k > MAX_DELAY_SAMPLES {
            return Err(Error::invalid(
                "samples",
                format!("{k} samples of delay exceed the limit of {MAX_DELAY_SAMPLES}"),
            ));
        }
        Ok(DiscreteBlock {
            rational: unit_gain()?,
            delay_samples: k,
            dt,
        })
    }

    /// Sample time, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Samples of pure delay.
    pub fn delay_samples(&self) -> usize {
        self.delay_samples
    }

    /// The rational part, coefficients in z.
    pub fn rational(&self) -> &Block {
        &self.rational
    }

    /// Poles of the rational part, in z.
    pub fn poles(&self) -> &[Complex64] {
        self.rational.poles()
    }

    /// Zeros of the rational part, in z.
    pub fn zeros(&self) -> &[Complex64] {
        self.rational.zeros()
    }

    /// The block at complex z (delay included).
    pub fn eval(&self, z: Complex64) -> Complex64 {
        let v = self.rational.eval(z);
        if self.delay_samples == 0 {
            v
        } else {
            v / z.powi(self.delay_samples as i32)
        }
    }

    /// lim_{z→∞} of the block: its direct feedthrough (0 with a delay).
    pub fn at_infinity(&self) -> f64 {
        if self.delay_samples > 0 {
            return 0.0;
        }
        at_infinity(&self.rational)
    }
}

fn at_infinity(b: &Block) -> f64 {
    let (n, d) = b.rational();
    match b {
        Block::Ss(_) | Block::Tf(_) | Block::Zpk(_) if n.degree() == d.degree() => {
            n.leading() / d.leading()
        }
        _ => 0.0,
    }
}

fn unit_gain() -> Result<Block> {
    Ok(Block::Tf(TransferFunction::new(&[1.0], &[1.0])?))
}

/// The continuous `blocks` in series (delays included), sampled every `dt`
/// seconds by `method`. Errors name `dt`, `method`, `prewarp` or `blocks`.
pub fn c2d(blocks: &[Block], dt: f64, method: Discretization) -> Result<DiscreteBlock> {
    check_dt(dt, "dt")?;
    let order: usize = blocks.iter().map(|b| b.rational().1.degree()).sum();
    if order > MAX_ORDER {
        return Err(Error::invalid(
            "blocks",
            format!("total order {order} exceeds the limit of {MAX_ORDER}"),
        ));
    }
    let r = realize_series(blocks)?;
    let tau: f64 = blocks.iter().map(|b| b.delay()).sum();
    let q = tau / dt;
    if !q.is_finite() || q > MAX_DELAY_SAMPLES as f64 {
        return Err(Error::invalid(
            "blocks",
            format!(
                "the delay of {tau} s is {q} samples of {dt} s, beyond the limit of {MAX_DELAY_SAMPLES}"
            ),
        ));
    }
    let whole = q.round();
    let is_whole = (q - whole).abs() <= WHOLE_SAMPLE_TOL * q.max(1.0);
    let (sampled, delay_samples) = match method {
        Discretization::Zoh if is_whole => (zoh(&r, dt)?, whole as usize),
        Discretization::Zoh => {
            let samples = q.ceil();
            let m = samples - q;
            (zoh_fractional(&r, dt, m)?, samples as usize - 1)
        }
        Discretization::Tustin { prewarp } => {
            if !is_whole {
                return Err(Error::precondition(
                    "method",
                    format!(
                        "tustin cannot represent a delay of {tau} s ({q} samples, not a whole number); \
                         use \"zoh\", which samples a fractional delay exactly (modified z-transform)"
                    ),
                ));
            }
            (tustin(&r, dt, prewarp)?, whole as usize)
        }
    };
    Ok(DiscreteBlock {
        rational: realization_block(&sampled)?,
        delay_samples,
        dt,
    })
}

/// (e^{Ah}, ∫₀ʰ e^{Aσ} dσ B): the exponential of [[A, B], [0, 0]]·h.
fn hold_matrices(r: &Realization, h: f64) -> Result<(DMatrix<f64>, DVector<f64>)> {
    let n = r.order();
    let mut m = DMatrix::zeros(n + 1, n + 1);
    m.view_mut((0, 0), (n, n)).copy_from(&(&r.a * h));
    m.view_mut((0, n), (n, 1)).copy_from(&(&r.b * h));
    let e = expm(&m)
        .filter(|e| e.iter().all(|x| x.is_finite()))
        .ok_or_else(|| {
            Error::invalid(
                "dt",
                "e^{A·T} of the blocks' realization overflows f64: a pole grows by more than \
                 e^700 in one sample; sample faster",
            )
        })?;
    let phi = e.view((0, 0), (n, n)).into_owned();
    let gamma = e.view((0, n), (n, 1)).column(0).into_owned();
    Ok((phi, gamma))
}

/// Exact zero-order-hold sampling: `x[k+1] = Φx[k] + Γu[k]`.
fn zoh(r: &Realization, dt: f64) -> Result<Realization> {
    let (phi, gamma) = hold_matrices(r, dt)?;
    Ok(Realization {
        a: phi,
        b: gamma,
        c: r.c.clone(),
        d: r.d,
    })
}

/// Zero-order hold of a loop delayed by τ = (ℓ − m)T, 0 < m < 1, without
/// its z^{−(ℓ−1)} (Franklin, Powell & Workman, "Digital Control of Dynamic
/// Systems", §4.3.4, the modified z-transform in state space):
/// `x[k+1] = Φx[k] + Γ₁v[k] + Γ₂v[k−1]`, `y[k] = Cx[k] + D v[k−1]`, with
/// Γ₁ = ∫₀^{mT} e^{Aσ}dσ B and Γ₂ = e^{AmT} ∫₀^{(1−m)T} e^{Aσ}dσ B; the
/// previous input `v[k−1]` is one more state.
fn zoh_fractional(r: &Realization, dt: f64, m: f64) -> Result<Realization> {
    let n = r.order();
    let (phi, _) = hold_matrices(r, dt)?;
    let (phi_m, gamma_1) = hold_matrices(r, m * dt)?;
    let (_, gamma_rest) = hold_matrices(r, (1.0 - m) * dt)?;
    let gamma_2 = &phi_m * gamma_rest;
    let mut a = DMatrix::zeros(n + 1, n + 1);
    a.view_mut((0, 0), (n, n)).copy_from(&phi);
    a.view_mut((0, n), (n, 1)).copy_from(&gamma_2);
    let mut b = DVector::zeros(n + 1);
    b.rows_mut(0, n).copy_from(&gamma_1);
    b[n] = 1.0;
    let mut c = DVector::zeros(n + 1);
    c.rows_mut(0, n).copy_from(&r.c);
    c[n] = r.d;
    Ok(Realization { a, b, c, d: 0.0 })
}

/// Tustin's map in state space (the bilinear transform with α = ½, as
/// scipy's `cont2discrete`), h = 2/c: A_d = (I − Ah/2)⁻¹(I + Ah/2),
/// B_d = (I − Ah/2)⁻¹Bh, C_d = C(I − Ah/2)⁻¹, D_d = D + C B_d/2.
fn tustin(r: &Realization, dt: f64, prewarp: Option<f64>) -> Result<Realization> {
    let h = match prewarp {
        None => dt,
        Some(wp) => {
            let nyquist = std::f64::consts::PI / dt;
            if !(wp.is_finite() && wp > 0.0 && wp < nyquist) {
                return Err(Error::invalid(
                    "prewarp",
                    format!(
                        "is {wp}; the prewarping frequency must lie in (0, π/T) = (0, {nyquist}) rad/s"
                    ),
                ));
            }
            2.0 * (wp * dt / 2.0).tan() / wp
        }
    };
    let n = r.order();
    if n == 0 {
        return Ok(r.clone());
    }
    let id = DMatrix::<f64>::identity(n, n);
    let ima = &id - &r.a * (h / 2.0);
    let lu = ima.clone().lu();
    let singular = || {
        Error::precondition(
            "method",
            "the blocks have a pole at s = 2/T (or its prewarped value), where Tustin's map is singular",
        )
    };
    let ad = lu.solve(&(&id + &r.a * (h / 2.0))).ok_or_else(singular)?;
    let bd = lu.solve(&(&r.b * h)).ok_or_else(singular)?;
    let cd = ima.transpose().lu().solve(&r.c).ok_or_else(singular)?;
    let dd = r.d + r.c.dot(&bd) / 2.0;
    Ok(Realization {
        a: ad,
        b: bd,
        c: cd,
        d: dd,
    })
}

/// The inverse of Tustin's map (no prewarping): the continuous realization
/// G(s) = H(z) at z = (1 + sT/2)/(1 − sT/2) — the w-plane model of a
/// discrete one, rational in s, stable exactly when H is (the unit disk
/// maps onto the left half plane) and equal to H on the unit circle at
/// ω' = (2/T)·tan(ωT/2). With M = A_d + I: A = (2/T)(A_d − I)M⁻¹,
/// B = (2/T)M⁻¹B_d, C = 2C_dM⁻¹, D = D_d − C_dM⁻¹B_d. Refused (naming
/// `dt`) with a pole at z = −1, which maps to s = ∞.
pub fn d2c_tustin(r: &Realization, dt: f64) -> Result<Realization> {
    check_dt(dt, "dt")?;
    let n = r.order();
    if n == 0 {
        return Ok(r.clone());
    }
    let id = DMatrix::<f64>::identity(n, n);
    let m = &r.a + &id;
    let lu = m.clone().lu();
    let singular = || {
        Error::precondition(
            "dt",
            "the sampled model has a pole at z = −1, which the w-plane maps to infinity",
        )
    };
    let m_inv = lu.try_inverse().ok_or_else(singular)?;
    let a = (&r.a - &id) * &m_inv * (2.0 / dt);
    let m_inv_b = &m_inv * &r.b;
    let b = &m_inv_b * (2.0 / dt);
    let c = (r.c.transpose() * &m_inv).transpose() * 2.0;
    let d = r.d - r.c.dot(&m_inv_b);
    let out = Realization { a, b, c, d };
    if out.iter_entries().any(|x| !x.is_finite()) {
        return Err(singular());
    }
    Ok(out)
}

/// A realization as a state-space block (a static gain as a transfer
/// function).
pub fn realization_block(r: &Realization) -> Result<Block> {
    let n = r.order();
    if r.iter_entries().any(|x| !x.is_finite()) {
        return Err(Error::invalid(
            "dt",
            "the sampled model has entries beyond f64; rescale the blocks or the sample time",
        ));
    }
    if n == 0 {
        if r.d == 0.0 {
            return Err(Error::invalid(
                "blocks",
                "the blocks' product is identically zero",
            ));
        }
        return Ok(Block::Tf(TransferFunction::new(&[r.d], &[1.0])?));
    }
    let rows = |m: &DMatrix<f64>| -> Vec<Vec<f64>> {
        (0..m.nrows())
            .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
            .collect()
    };
    let a = rows(&r.a);
    let b: Vec<Vec<f64>> = r.b.iter().map(|&x| vec![x]).collect();
    let c = vec![r.c.iter().copied().collect::<Vec<f64>>()];
    let d = vec![vec![r.d]];
    StateSpace::new(&a, &b, &c, &d)
        .map(Block::Ss)
        .map_err(|e| match e {
            Error::InvalidInput { reason, .. } | Error::Precondition { reason, .. } => {
                Error::invalid("blocks", format!("the sampled model: {reason}"))
            }
            Error::Numerical { reason, .. } => Error::invalid(
                "blocks",
                format!("the sampled model is beyond f64 ({reason}); rescale the blocks or the sample time"),
            ),
            other => other,
        })
}

impl Realization {
    fn iter_entries(&self) -> impl Iterator<Item = f64> + '_ {
        self.a
            .iter()
            .chain(self.b.iter())
            .chain(self.c.iter())
            .copied()
            .chain(std::iter::once(self.d))
    }
}

/// L(z): discrete blocks in series, one sample time, analysed under
/// negative feedback on the unit circle.
#[derive(Debug, Clone)]
pub struct DiscreteLoop {
    blocks: Vec<DiscreteBlock>,
    dt: f64,
    delay_samples: usize,
    poles: Vec<Complex64>,
    zeros: Vec<Complex64>,
    relative_degree: i64,
    at_infinity: f64,
}

impl DiscreteLoop {
    /// Series connection; errors name `blocks[i]` and the field (a sample
    /// time that differs from the first block's, a total order or delay
    /// beyond the limits).
    pub fn new(blocks: Vec<DiscreteBlock>) -> Result<Self> {
        let Some(first) = blocks.first() else {
            return Err(Error::invalid("blocks", "a loop needs at least one block"));
        };
        let dt = first.dt;
        let mut poles = Vec::new();
        let mut zeros = Vec::new();
        let (mut delay_samples, mut order, mut relative_degree) = (0usize, 0usize, 0i64);
        let mut at_inf = 1.0;
        for (i, b) in blocks.iter().enumerate() {
            if (b.dt - dt).abs() > SAMPLE_TIME_TOL * dt {
                return Err(Error::invalid(
                    format!("blocks[{i}]"),
                    format!(
                        "sample time {} s differs from the first block's {dt} s; a loop has one sample time",
                        b.dt
                    ),
                ));
            }
            poles.extend_from_slice(b.poles());
            zeros.extend_from_slice(b.zeros());
            delay_samples += b.delay_samples;
            let (n, d) = b.rational.rational();
            order += d.degree();
            relative_degree += d.degree() as i64 - n.degree() as i64 + b.delay_samples as i64;
            at_inf *= b.at_infinity();
        }
        if order > MAX_ORDER {
            return Err(Error::invalid(
                "blocks",
                format!("total order {order} exceeds the limit of {MAX_ORDER}"),
            ));
        }
        if delay_samples > MAX_DELAY_SAMPLES {
            return Err(Error::invalid(
                "blocks",
                format!(
                    "{delay_samples} samples of delay in all exceed the limit of {MAX_DELAY_SAMPLES}"
                ),
            ));
        }
        if !at_inf.is_finite() {
            return Err(Error::invalid(
                "blocks",
                "the loop's direct feedthrough overflows f64; rescale the model",
            ));
        }
        Ok(DiscreteLoop {
            blocks,
            dt,
            delay_samples,
            poles,
            zeros,
            relative_degree,
            at_infinity: at_inf,
        })
    }

    /// Sample time T, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The Nyquist frequency π/T, rad/s.
    pub fn nyquist_frequency(&self) -> f64 {
        std::f64::consts::PI / self.dt
    }

    /// The blocks, in series order.
    pub fn blocks(&self) -> &[DiscreteBlock] {
        &self.blocks
    }

    /// Samples of delay in all.
    pub fn delay_samples(&self) -> usize {
        self.delay_samples
    }

    /// Open-loop poles in z (the blocks' own; the delay's poles at z = 0
    /// are not listed).
    pub fn poles(&self) -> &[Complex64] {
        &self.poles
    }

    /// Open-loop zeros in z.
    pub fn zeros(&self) -> &[Complex64] {
        &self.zeros
    }

    /// Excess of poles over zeros in z, delay samples included (≥ 1: L is
    /// strictly proper, a sample passes before the output sees the input).
    pub fn relative_degree(&self) -> i64 {
        self.relative_degree
    }

    /// L(∞), the loop's direct feedthrough (0 when strictly proper).
    pub fn at_infinity(&self) -> f64 {
        self.at_infinity
    }

    /// L at complex z.
    pub fn eval(&self, z: Complex64) -> Complex64 {
        self.blocks.iter().map(|b| b.eval(z)).product()
    }

    /// The point of the unit circle at ω rad/s: e^{jωT}, and exactly −1 at
    /// the Nyquist frequency and 1 at ω = 0.
    pub fn unit_point(&self, w: f64) -> Complex64 {
        let theta = w * self.dt;
        if w == self.nyquist_frequency() {
            Complex64::new(-1.0, 0.0)
        } else if theta == 0.0 {
            Complex64::new(1.0, 0.0)
        } else {
            let (s, c) = crate::numerics::trig::sin_cos(theta);
            Complex64::new(c, s)
        }
    }

    /// L(e^{jωT}), ω in rad/s.
    pub fn response(&self, w: f64) -> Complex64 {
        self.eval(self.unit_point(w))
    }

    /// The realization of the whole loop (delay samples as a shift
    /// register), for the closed-loop poles.
    pub fn realization(&self) -> Result<Realization> {
        let rational: Vec<Block> = self.blocks.iter().map(|b| b.rational.clone()).collect();
        let r = realize_series(&rational)?;
        Ok(r.then(&shift_register(self.delay_samples)))
    }
}

/// z^{−k} as k states: x₁⁺ = u, x_{i+1}⁺ = xᵢ, y = x_k.
fn shift_register(k: usize) -> Realization {
    if k == 0 {
        return Realization::gain(1.0);
    }
    let mut a = DMatrix::zeros(k, k);
    for i in 1..k {
        a[(i, i - 1)] = 1.0;
    }
    let mut b = DVector::zeros(k);
    b[0] = 1.0;
    let mut c = DVector::zeros(k);
    c[k - 1] = 1.0;
    Realization { a, b, c, d: 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lag(a: f64) -> Block {
        Block::Tf(TransferFunction::new(&[a], &[1.0, a]).unwrap())
    }

    #[test]
    fn zoh_of_a_lag_is_its_closed_form() {
        // a/(s + a) → (1 − e^{−aT})/(z − e^{−aT}).
        let (a, dt) = (3.0, 0.1);
        let d = c2d(&[lag(a)], dt, Discretization::Zoh).unwrap();
        let p = (-a * dt).exp();
        for z in [Complex64::new(0.3, 0.8), Complex64::new(-1.0, 0.0)] {
            let want = (1.0 - p) / (z - p);
            assert!((d.eval(z) - want).norm() < 1e-13 * want.norm(), "{z}");
        }
    }

    #[test]
    fn fractional_delay_is_the_modified_z_transform() {
        // a/(s + a)·e^{−sτ}, τ = (ℓ − m)T:
        // z^{−ℓ}((1 − e^{−amT})z + e^{−amT} − e^{−aT})/(z − e^{−aT}).
        let (a, dt, tau) = (2.0, 0.05, 0.13);
        let blocks = [lag(a), Block::Delay(super::super::Delay::new(tau).unwrap())];
        let d = c2d(&blocks, dt, Discretization::Zoh).unwrap();
        let l = 3.0;
        let m = l - tau / dt;
        let (p, pm) = ((-a * dt).exp(), (-a * m * dt).exp());
        assert_eq!(d.delay_samples(), 2);
        for z in [Complex64::new(0.6, 0.7), Complex64::new(0.9, -0.1)] {
            let want = ((1.0 - pm) * z + pm - p) / (z - p) / z.powi(l as i32);
            assert!((d.eval(z) - want).norm() < 1e-13 * want.norm(), "{z}");
        }
    }

    #[test]
    fn tustin_prewarped_is_exact_at_its_frequency() {
        let (dt, wp) = (0.025, 30.0);
        let g = Block::Tf(TransferFunction::new(&[1.0, 2.0], &[1.0, 0.7, 25.0]).unwrap());
        let d = c2d(
            std::slice::from_ref(&g),
            dt,
            Discretization::Tustin { prewarp: Some(wp) },
        )
        .unwrap();
        let z = Complex64::new(0.0, wp * dt).exp();
        let want = g.eval(Complex64::new(0.0, wp));
        assert!((d.eval(z) - want).norm() < 1e-12 * want.norm());
    }

    #[test]
    fn inverse_tustin_undoes_tustin() {
        let dt = 0.025;
        let g = Block::Tf(TransferFunction::new(&[1.0, 2.0], &[1.0, 0.7, 25.0]).unwrap());
        let r = realize_series(std::slice::from_ref(&g)).unwrap();
        let back = d2c_tustin(&tustin(&r, dt, None).unwrap(), dt).unwrap();
        for w in [0.1, 3.0, 40.0] {
            let s = Complex64::new(0.0, w);
            let (a, b) = (back.eval(s), g.eval(s));
            assert!((a - b).norm() < 1e-12 * b.norm(), "{a} vs {b}");
        }
    }

    #[test]
    fn mixed_sample_times_are_refused_naming_the_block() {
        let a = DiscreteBlock::tf(&[1.0], &[1.0, -0.5], 0.1).unwrap();
        let b = DiscreteBlock::tf(&[1.0], &[1.0, -0.5], 0.2).unwrap();
        let e = DiscreteLoop::new(vec![a, b]).unwrap_err();
        assert!(e.to_string().starts_with("blocks[1]:"), "{e}");
    }
}

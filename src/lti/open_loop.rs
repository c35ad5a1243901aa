//! An open loop L(s): blocks in series (controller, actuator, airframe,
//! sensors, delays), analysed under negative feedback elsewhere.

use num_complex::Complex64;

use super::block::{Block, MAX_ORDER};
use super::factored::Factored;
use super::poly::Poly;
use crate::error::{Error, Result};

/// Relative distance |p − z| / max(1, |p|) below which a pole of one block
/// and a zero of another are reported as cancelling.
pub const CANCELLATION_TOL: f64 = 1e-6;

/// A pole of one block (nearly) cancelled by a zero of another.
#[derive(Debug, Clone, PartialEq)]
pub struct Cancellation {
    /// Index in the loop of the block with the pole.
    pub pole_block: usize,
    /// Index in the loop of the block with the zero.
    pub zero_block: usize,
    /// The pole, rad/s.
    pub pole: Complex64,
    /// The zero, rad/s.
    pub zero: Complex64,
    /// Re(pole) ≥ 0: the mode stays in the closed loop, unseen by L.
    pub unstable: bool,
}

/// L(s) = Π blocks, with its combined rational part num(s)/den(s) (used for
/// closed-loop poles), poles (the union of the blocks'), zeros and delay.
#[derive(Debug, Clone)]
pub struct OpenLoop {
    blocks: Vec<Block>,
    num: Poly,
    den: Poly,
    poles: Vec<Complex64>,
    zeros: Vec<Complex64>,
    delay: f64,
    cancellations: Vec<Cancellation>,
    /// The factorable blocks' sections (see [`Block::factorable`]).
    factored: Factored,
    /// Blocks evaluated natively (tf/ss whose computed roots do not
    /// reproduce them), multiplied into the factored value in this order.
    native: Vec<usize>,
    /// (slowest, fastest) characteristic frequency, rad/s.
    corners: (f64, f64),
}

impl OpenLoop {
    /// Series connection; errors name `blocks[i]` and the field.
    pub fn new(blocks: Vec<Block>) -> Result<Self> {
        if blocks.is_empty() {
            return Err(Error::invalid("blocks", "a loop needs at least one block"));
        }
        let mut num = Poly::constant(1.0);
        let mut den = Poly::constant(1.0);
        let mut poles = Vec::new();
        let mut zeros = Vec::new();
        let mut delay = 0.0;
        for b in &blocks {
            let (n, d) = b.rational();
            num = num.mul(&n);
            den = den.mul(&d);
            poles.extend_from_slice(b.poles());
            zeros.extend_from_slice(b.zeros());
            delay += b.delay();
        }
        if !delay.is_finite() {
            return Err(Error::invalid(
                "blocks",
                "the blocks' delays sum beyond the f64 range (1.8e308 s); give one delay within it",
            ));
        }
        if den.degree() > MAX_ORDER {
            return Err(Error::invalid(
                "blocks",
                format!(
                    "total order {} exceeds the limit of {MAX_ORDER}",
                    den.degree()
                ),
            ));
        }
        if num
            .coeffs()
            .iter()
            .chain(den.coeffs())
            .any(|c| !c.is_finite())
        {
            return Err(Error::invalid(
                "blocks",
                "the product of the blocks' polynomials overflows f64; rescale the model (e.g. frequencies in other units)",
            ));
        }
        let gain = num.leading() / den.leading();
        if !gain.is_finite() || gain == 0.0 {
            return Err(Error::invalid(
                "blocks",
                "the loop's gain (the ratio of the leading coefficients of the blocks' product) is out of the f64 range; rescale the model",
            ));
        }
        let cancellations = find_cancellations(&blocks);
        let (factored, native) = factor_blocks(&blocks);
        let mut l = OpenLoop {
            blocks,
            num,
            den,
            poles,
            zeros,
            delay,
            cancellations,
            factored,
            native,
            corners: (1.0, 1.0),
        };
        l.corners = super::grid::compute_characteristic_range(&l);
        Ok(l)
    }

    /// (slowest, fastest) characteristic frequency, rad/s (see
    /// [`super::characteristic_range`]).
    pub fn characteristic_range(&self) -> (f64, f64) {
        self.corners
    }

    /// The blocks, in series order.
    pub fn blocks(&self) -> &[Block] {
        &self.blocks
    }

    /// L(s) at complex s: the factored rational part times e^{−sτ}.
    pub fn eval(&self, s: Complex64) -> Complex64 {
        let mut v = self.factored.at(s);
        for &i in &self.native {
            v *= self.blocks[i].eval(s);
        }
        if self.delay > 0.0 {
            v * (-s * self.delay).exp()
        } else {
            v
        }
    }

    /// L(s) as the product of the blocks' own responses (each in its native
    /// form: Horner on the coefficients, Hessenberg solve, …). The reference
    /// for [`OpenLoop::eval`]; slower.
    pub fn eval_blocks(&self, s: Complex64) -> Complex64 {
        let mut v = Complex64::new(1.0, 0.0);
        for b in &self.blocks {
            v *= b.eval(s);
        }
        v
    }

    /// L(jω), ω in rad/s (exact delay e^{−jωτ}).
    #[inline]
    pub fn response(&self, w: f64) -> Complex64 {
        let mut v = self.factored.at_jw(w);
        if !self.native.is_empty() {
            v = self.times_native(v, w);
        }
        if self.delay > 0.0 {
            let (sin, cos) = crate::numerics::trig::sin_cos(w * self.delay);
            v * Complex64::new(cos, -sin)
        } else {
            v
        }
    }

    /// L(jω) on every frequency of `w`.
    pub fn response_on(&self, w: &[f64]) -> Vec<Complex64> {
        let mut out = vec![Complex64::new(0.0, 0.0); w.len()];
        self.response_into(w, &mut out);
        out
    }

    /// L(jω) on every frequency of `w`, written to `out` (same length; extra
    /// entries of a longer `out` are left alone). Identical values to
    /// [`OpenLoop::response`], computed several frequencies at a time.
    pub fn response_into(&self, w: &[f64], out: &mut [Complex64]) {
        let n = w.len().min(out.len());
        let (w, out) = (&w[..n], &mut out[..n]);
        self.factored.at_jw_into(w, out);
        if !self.native.is_empty() {
            for (v, &wk) in out.iter_mut().zip(w) {
                *v = self.times_native(*v, wk);
            }
        }
        if self.delay > 0.0 {
            // The delay's rotation in blocks: phases, then their sines and
            // cosines in one vectorisable pass, then the products.
            const BLOCK: usize = 16;
            let (mut x, mut sin, mut cos) = ([0.0; BLOCK], [0.0; BLOCK], [0.0; BLOCK]);
            for (wb, ob) in w.chunks(BLOCK).zip(out.chunks_mut(BLOCK)) {
                let m = wb.len();
                for (xk, &wk) in x.iter_mut().zip(wb) {
                    *xk = wk * self.delay;
                }
                crate::numerics::trig::sin_cos_into(&x[..m], &mut sin[..m], &mut cos[..m]);
                for ((v, &s), &c) in ob.iter_mut().zip(&sin).zip(&cos) {
                    *v *= Complex64::new(c, -s);
                }
            }
        }
    }

    /// `v` times the natively evaluated blocks at jω (the same operations
    /// in the scalar and the batched response, so the same bits).
    #[cold]
    #[inline(never)]
    fn times_native(&self, v: Complex64, w: f64) -> Complex64 {
        let s = super::jw(w);
        let mut v = v;
        for &i in &self.native {
            v *= self.blocks[i].eval(s);
        }
        v
    }

    /// Indices of the blocks evaluated from their own definition rather than
    /// from computed roots (their roots did not reproduce them to 1e-10).
    pub fn natively_evaluated(&self) -> &[usize] {
        &self.native
    }

    /// Combined numerator of the rational part (all block gains included).
    pub fn num(&self) -> &Poly {
        &self.num
    }
    /// Combined denominator of the rational part.
    pub fn den(&self) -> &Poly {
        &self.den
    }
    /// All open-loop poles (union of the blocks' poles).
    pub fn poles(&self) -> &[Complex64] {
        &self.poles
    }
    /// All open-loop zeros (union of the blocks' zeros).
    pub fn zeros(&self) -> &[Complex64] {
        &self.zeros
    }
    /// Total delay τ in seconds.
    pub fn delay(&self) -> f64 {
        self.delay
    }
    /// Poles of one block within [`CANCELLATION_TOL`] of a zero of another.
    pub fn cancellations(&self) -> &[Cancellation] {
        &self.cancellations
    }

    /// deg den − deg num (negative for an improper loop).
    pub fn relative_degree(&self) -> i64 {
        self.den.degree() as i64 - self.num.degree() as i64
    }

    /// Error unless the loop is proper (relative degree ≥ 0); `field` names
    /// the loop in the message.
    pub fn require_proper(&self, field: &str) -> Result<()> {
        if self.relative_degree() < 0 {
            return Err(Error::precondition(
                field,
                format!(
                    "the loop is improper (numerator degree {} > denominator degree {}); \
                     frequency-domain analysis needs a proper loop",
                    self.num.degree(),
                    self.den.degree()
                ),
            ));
        }
        Ok(())
    }

    /// Coefficients aₖ of the expansion of the rational part at infinity,
    /// num/den = Σ_{k ≥ 0} aₖ s^{−k}, for k = 0..terms (a₀ … a_{r−1} are zero
    /// for relative degree r). Proper loops only.
    pub fn expansion_at_infinity(&self, terms: usize) -> Vec<f64> {
        // Long division of num by den in powers of 1/s.
        let n = self.num.coeffs();
        let d = self.den.coeffs();
        let r = self.relative_degree().max(0) as usize;
        // num/den = s^{-r} · (Σ nᵢ s^{-i}) / (Σ dᵢ s^{-i}) with leading terms aligned.
        let mut out = vec![0.0; terms];
        let mut q: Vec<f64> = Vec::with_capacity(terms);
        for k in 0..terms {
            let nk = n.get(k).copied().unwrap_or(0.0);
            let mut acc = nk;
            for (i, qi) in q.iter().enumerate() {
                if let Some(dj) = d.get(k - i) {
                    acc -= qi * dj;
                }
            }
            q.push(acc / d[0]);
        }
        for (i, qi) in q.into_iter().enumerate() {
            if i + r < terms {
                out[i + r] = qi;
            }
        }
        out
    }
}

/// Sections of the factorable blocks (gain: the ratio of their leading
/// coefficients) and the indices of the others (delays excluded: the loop
/// applies the total delay itself).
fn factor_blocks(blocks: &[Block]) -> (Factored, Vec<usize>) {
    let (mut num_lead, mut den_lead) = (1.0f64, 1.0f64);
    let mut zeros = Vec::new();
    let mut poles = Vec::new();
    let mut native = Vec::new();
    for (i, b) in blocks.iter().enumerate() {
        if matches!(b, Block::Delay(_)) {
            continue;
        }
        if !b.factorable() {
            native.push(i);
            continue;
        }
        let (n, d) = b.rational();
        num_lead *= n.leading();
        den_lead *= d.leading();
        zeros.extend_from_slice(b.zeros());
        poles.extend_from_slice(b.poles());
    }
    (Factored::new(num_lead / den_lead, &zeros, &poles), native)
}

fn find_cancellations(blocks: &[Block]) -> Vec<Cancellation> {
    let mut out = Vec::new();
    // Each zero cancels at most one pole (a double pole and a single zero at
    // the same point are one cancellation, not two).
    let mut used: Vec<Vec<bool>> = blocks
        .iter()
        .map(|b| vec![false; b.zeros().len()])
        .collect();
    for (ib, b) in blocks.iter().enumerate() {
        for &p in b.poles() {
            'search: for (jb, c) in blocks.iter().enumerate() {
                for (k, &z) in c.zeros().iter().enumerate() {
                    if !used[jb][k] && (p - z).norm() <= CANCELLATION_TOL * p.norm().max(1.0) {
                        used[jb][k] = true;
                        out.push(Cancellation {
                            pole_block: ib,
                            zero_block: jb,
                            pole: p,
                            zero: z,
                            unstable: p.re >= 0.0,
                        });
                        break 'search;
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lti::{Delay, TransferFunction};

    #[test]
    fn series_product_and_expansion() {
        let b1 = Block::Tf(TransferFunction::new(&[2.0, 1.0], &[1.0, 3.0, 2.0]).unwrap());
        let b2 = Block::Delay(Delay::new(0.1).unwrap());
        let l = OpenLoop::new(vec![b1, b2]).unwrap();
        assert_eq!(l.relative_degree(), 1);
        let a = l.expansion_at_infinity(4);
        // (2s + 1)/(s² + 3s + 2) = 2/s − 5/s² + 11/s³ …
        assert_eq!(a[0], 0.0);
        assert!((a[1] - 2.0).abs() < 1e-15);
        assert!((a[2] + 5.0).abs() < 1e-15);
        assert!((a[3] - 11.0).abs() < 1e-14);
    }

    #[test]
    fn unstable_cancellation_is_detected() {
        let plant = Block::Tf(TransferFunction::new(&[1.0], &[1.0, -2.0]).unwrap());
        let ctrl = Block::Tf(TransferFunction::new(&[1.0, -2.0], &[1.0, 5.0]).unwrap());
        let l = OpenLoop::new(vec![ctrl, plant]).unwrap();
        assert_eq!(l.cancellations().len(), 1);
        assert!(l.cancellations()[0].unstable);
    }
}

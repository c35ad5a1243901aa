//! Fixed-step simulation of the feedback loop e = r − y, u_c = C e,
//! u(t) = u_c(t − τ), y = P(u + d_i) + d_o, with the delay exact.
//!
//! The rational part (controller and plant states) is discretized exactly
//! by the matrix exponential of an augmented matrix (Van Loan): the step
//! inputs are held (ZOH, exact for steps) and the delayed signal u is taken
//! linear over each piece (first-order hold, exact for piecewise-linear u).
//! The delay τ = (m + f)·dt is applied exactly: its integer part m indexes
//! the stored samples of u_c, its fractional part f splits each step at
//! k·dt + f·dt, where the delayed signal has its knot; for τ < dt the one
//! unknown sample enters linearly and is solved for. No Padé approximant.
//!
//! Error: a loop without delay is sampled exactly (to rounding). With a
//! delay, u_c is interpolated linearly between samples, so the response is
//! second-order accurate: the error shrinks as dt² (tested), and is zero
//! whenever u_c is piecewise linear. A step of u_c at t = 0 is exact (u_c is
//! 0 before); a plant with feedthrough (biproper) also steps u_c at t = τ,
//! which the interpolation smears over one step (first-order there).

use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};
use crate::lti::Realization;
use crate::numerics::interrupt;

/// Steps between two looks at the job's cancellation and deadline (a few
/// milliseconds of work at order 200).
const STEPS_PER_CHECK: usize = 1024;

/// `Err` (cancelled or past the deadline) when step `k` is a checkpoint and
/// the job on this thread has been interrupted: the run stops there and
/// reports no partial trace.
#[inline]
pub(crate) fn checkpoint(k: usize) -> Result<()> {
    if k.is_multiple_of(STEPS_PER_CHECK) && interrupt::requested() {
        interrupt::check()?;
    }
    Ok(())
}

/// y_k = c_y·x_k + d_y and u_k = c_u·x_k + d_u for k = 0..=steps of
/// x_{k+1} = Φ x_k + γ from rest: the exact samples of a rational loop
/// (continuous after its ZOH, or discrete), stopping at the job's
/// interruption.
pub(crate) fn affine_run(
    phi: &DMatrix<f64>,
    gamma: &DVector<f64>,
    (c_y, d_y): (&DVector<f64>, f64),
    (c_u, d_u): (&DVector<f64>, f64),
    steps: usize,
) -> Result<Trace> {
    let n = phi.nrows();
    let mut x = DVector::zeros(n);
    let mut next = DVector::zeros(n);
    let mut trace = Trace {
        y: Vec::with_capacity(steps + 1),
        u: Vec::with_capacity(steps + 1),
    };
    for k in 0..=steps {
        checkpoint(k)?;
        trace.y.push(c_y.dot(&x) + d_y);
        trace.u.push(c_u.dot(&x) + d_u);
        if k < steps {
            next.copy_from(gamma);
            next.gemv(1.0, phi, &x, 1.0);
            std::mem::swap(&mut x, &mut next);
        }
    }
    Ok(trace)
}

/// Which unit step drives the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepInput {
    /// r: y = T r, u = e^{−sτ}C S r.
    Reference,
    /// d_o added to the output: y = S d_o.
    OutputDisturbance,
    /// d_i added at the plant input, after the delay: y = P_r S d_i.
    InputDisturbance,
}

impl StepInput {
    fn index(self) -> usize {
        match self {
            StepInput::Reference => 0,
            StepInput::OutputDisturbance => 1,
            StepInput::InputDisturbance => 2,
        }
    }
}

/// The loop as a linear fractional transformation around its delay: state
/// x = (x_C, x_P), step inputs (r, d_o, d_i), the delayed input w = u and
/// the two outputs v = u_c (into the delay) and y.
#[derive(Debug, Clone)]
pub struct LoopModel {
    a: DMatrix<f64>,
    b_ext: DMatrix<f64>,
    b_w: DVector<f64>,
    c_v: DVector<f64>,
    d_v_ext: [f64; 3],
    d_v_w: f64,
    c_y: DVector<f64>,
    d_y_ext: [f64; 3],
    d_y_w: f64,
    delay: f64,
}

/// Samples of one simulation at t = k·dt (right limits), k = 0..=steps.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// Output y.
    pub y: Vec<f64>,
    /// The delayed controller output u (what the actuator receives).
    pub u: Vec<f64>,
}

impl LoopModel {
    /// The loop of `controller` and `plant` (rational parts) with the total
    /// loop delay `delay` (s, ≥ 0) between them.
    pub fn new(controller: &Realization, plant: &Realization, delay: f64) -> Self {
        let (nc, np) = (controller.order(), plant.order());
        let n = nc + np;
        let (bc, cc, dc) = (&controller.b, &controller.c, controller.d);
        let (bp, cp, dp) = (&plant.b, &plant.c, plant.d);
        // y_p = C_p x_p + D_p(w + d_i); e = r − d_o − y_p.
        let mut a = DMatrix::zeros(n, n);
        a.view_mut((0, 0), (nc, nc)).copy_from(&controller.a);
        a.view_mut((0, nc), (nc, np))
            .copy_from(&(-(bc * cp.transpose())));
        a.view_mut((nc, nc), (np, np)).copy_from(&plant.a);
        let mut b_ext = DMatrix::zeros(n, 3);
        b_ext.view_mut((0, 0), (nc, 1)).copy_from(bc);
        b_ext.view_mut((0, 1), (nc, 1)).copy_from(&(-bc));
        b_ext.view_mut((0, 2), (nc, 1)).copy_from(&(-(bc * dp)));
        b_ext.view_mut((nc, 2), (np, 1)).copy_from(bp);
        let mut b_w = DVector::zeros(n);
        b_w.rows_mut(0, nc).copy_from(&(-(bc * dp)));
        b_w.rows_mut(nc, np).copy_from(bp);
        let mut c_v = DVector::zeros(n);
        c_v.rows_mut(0, nc).copy_from(cc);
        c_v.rows_mut(nc, np).copy_from(&(-(cp * dc)));
        let mut c_y = DVector::zeros(n);
        c_y.rows_mut(nc, np).copy_from(cp);
        LoopModel {
            a,
            b_ext,
            b_w,
            c_v,
            d_v_ext: [dc, -dc, -dc * dp],
            d_v_w: -dc * dp,
            c_y,
            d_y_ext: [0.0, 1.0, dp],
            d_y_w: dp,
            delay,
        }
    }

    /// Number of states (controller and plant).
    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    /// The loop delay τ, s.
    pub fn delay(&self) -> f64 {
        self.delay
    }

    /// The delay-free closed loop driven by `input`: (A, b, c_y, d_y, c_u,
    /// d_u) with u = w = v solved from the algebraic loop. Errors when
    /// 1 + C(∞)P(∞) = 0 (an ill-posed loop).
    fn closed(&self, input: StepInput) -> Result<ClosedLoop> {
        let i = input.index();
        let den = 1.0 - self.d_v_w;
        if den.abs() <= 1e-12 {
            return Err(Error::invalid(
                "time_response",
                "1 + L(∞) = 0: the loop is ill-posed (its output is not defined by its input)",
            ));
        }
        let c_u = &self.c_v / den;
        let d_u = self.d_v_ext[i] / den;
        Ok(ClosedLoop {
            a: &self.a + &self.b_w * c_u.transpose(),
            b: self.b_ext.column(i) + &self.b_w * d_u,
            c_y: &self.c_y + &c_u * self.d_y_w,
            d_y: self.d_y_ext[i] + self.d_y_w * d_u,
            c_u,
            d_u,
        })
    }

    /// The steady state of y under `input` (the closed loop's DC gain, the
    /// delay having no effect on it): −c A⁻¹ b + d. `None` when A is
    /// singular (a closed-loop pole at 0).
    pub fn final_value(&self, input: StepInput) -> Result<Option<f64>> {
        let cl = self.closed(input)?;
        if cl.a.nrows() == 0 {
            return Ok(Some(cl.d_y));
        }
        Ok(cl
            .a
            .lu()
            .solve(&cl.b)
            .map(|x| cl.d_y - cl.c_y.dot(&x))
            .filter(|v| v.is_finite()))
    }

    /// Simulates `steps` steps of `dt` s from rest under the unit step
    /// `input` applied at t = 0.
    pub fn simulate(&self, input: StepInput, dt: f64, steps: usize) -> Result<Trace> {
        self.simulate_every(input, dt, steps, 1)
    }

    /// [`Self::simulate`] keeping every `stride`-th sample of y and u
    /// (k = 0, stride, 2·stride, …): a fine internal step costs no more
    /// memory for them than the samples reported.
    pub fn simulate_every(
        &self,
        input: StepInput,
        dt: f64,
        steps: usize,
        stride: usize,
    ) -> Result<Trace> {
        let stride = stride.max(1);
        let split = DelaySplit::new(self.delay, dt, steps);
        let trace = match split {
            None => {
                let t = self.simulate_rational(input, dt, steps)?;
                Trace {
                    y: t.y.into_iter().step_by(stride).collect(),
                    u: t.u.into_iter().step_by(stride).collect(),
                }
            }
            Some(split) => self.simulate_delayed(input, dt, steps, split, stride)?,
        };
        if trace.y.iter().chain(&trace.u).any(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "time_response",
                "the response leaves the f64 range within t_final: the loop has unstable \
                 internal modes (e.g. a cancelled unstable pole) or t_final is too long",
            ));
        }
        Ok(trace)
    }

    fn simulate_rational(&self, input: StepInput, dt: f64, steps: usize) -> Result<Trace> {
        let cl = self.closed(input)?;
        let (phi, gamma) = zoh(&cl.a, &cl.b, dt)?;
        affine_run(&phi, &gamma, (&cl.c_y, cl.d_y), (&cl.c_u, cl.d_u), steps)
    }

    fn simulate_delayed(
        &self,
        input: StepInput,
        dt: f64,
        steps: usize,
        split: DelaySplit,
        stride: usize,
    ) -> Result<Trace> {
        let i = input.index();
        let b_ext = self.b_ext.column(i).into_owned();
        let pieces = split.piece_lengths(dt);
        let holds: Vec<Hold> = pieces
            .iter()
            .map(|&s| Hold::new(&self.a, &b_ext, &self.b_w, s))
            .collect::<Result<_>>()?;
        let mut sim = DelayedRun {
            model: self,
            ext: i,
            split,
            u_c: Vec::with_capacity(steps + 1),
            stride,
            trace: Trace {
                y: Vec::with_capacity(steps / stride + 1),
                u: Vec::with_capacity(steps / stride + 1),
            },
        };
        let implicit = match (split.m, holds.last()) {
            (0, Some(last)) => Some(ImplicitStep::new(self, i, last, split.f)?),
            _ => None,
        };
        let n = self.a.nrows();
        let mut x = DVector::zeros(n);
        let mut tmp = DVector::zeros(n);
        sim.record(&x, 0.0);
        for k in 0..steps as i64 {
            checkpoint(k as usize)?;
            let mut pieces = sim.delayed_pieces(k).into_iter();
            for hold in &holds[..holds.len() - 1] {
                let (w0, w1) = pieces.next().unwrap_or((0.0, 0.0));
                hold.advance(&mut x, &mut tmp, w0, w1);
            }
            let last = &holds[holds.len() - 1];
            let w_next = match &implicit {
                // τ < dt: the piece ends on the unknown sample u_c[k+1].
                Some(step) => step.advance(&mut x, &mut tmp, last, &sim.u_c, k as usize),
                None => {
                    let (w0, w1) = pieces.next().unwrap_or((0.0, 0.0));
                    last.advance(&mut x, &mut tmp, w0, w1);
                    sim.delayed_at(k + 1)
                }
            };
            sim.record(&x, w_next);
        }
        Ok(sim.trace)
    }
}

/// The delay-free closed loop for one input.
struct ClosedLoop {
    a: DMatrix<f64>,
    b: DVector<f64>,
    c_y: DVector<f64>,
    d_y: f64,
    c_u: DVector<f64>,
    d_u: f64,
}

/// τ = (m + f)·dt, with m capped past the end of the run (the delayed
/// signal is then 0 throughout).
#[derive(Debug, Clone, Copy)]
struct DelaySplit {
    m: i64,
    f: f64,
}

impl DelaySplit {
    /// `None` for no delay, or one below 1e-9·dt (a subnormal delay over
    /// a long step divides to 0). A fractional part within 1e-9 of an
    /// integer is snapped to it (a change of the delay below 1e-9·dt).
    fn new(delay: f64, dt: f64, steps: usize) -> Option<Self> {
        let ratio = delay / dt;
        if ratio.is_nan() || ratio <= 1e-9 {
            return None;
        }
        let cap = steps as f64 + 2.0;
        if ratio >= cap {
            return Some(DelaySplit {
                m: cap as i64,
                f: 0.0,
            });
        }
        let nearest = ratio.round();
        let (m, f) = if (ratio - nearest).abs() <= 1e-9 * ratio.max(1.0) && nearest >= 1.0 {
            (nearest, 0.0)
        } else {
            (ratio.floor(), ratio - ratio.floor())
        };
        Some(DelaySplit { m: m as i64, f })
    }

    /// The lengths of the pieces of one step: [f·dt, (1 − f)·dt], or [dt].
    fn piece_lengths(&self, dt: f64) -> Vec<f64> {
        if self.f > 0.0 {
            vec![self.f * dt, (1.0 - self.f) * dt]
        } else {
            vec![dt]
        }
    }
}

/// Exact propagation over one piece of length s with the step input held
/// and w linear from w₀ to w₁: x ← Φx + g + F₁w₀ + F₂(w₁ − w₀).
struct Hold {
    phi: DMatrix<f64>,
    g: DVector<f64>,
    f1: DVector<f64>,
    f2: DVector<f64>,
}

impl Hold {
    /// From exp of [[sA, s·b, s·b_w, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0; 4]]
    /// on (x, step, w, w₁ − w₀).
    fn new(a: &DMatrix<f64>, b: &DVector<f64>, b_w: &DVector<f64>, s: f64) -> Result<Self> {
        let n = a.nrows();
        let mut m = DMatrix::zeros(n + 3, n + 3);
        m.view_mut((0, 0), (n, n)).copy_from(&(a * s));
        m.view_mut((0, n), (n, 1)).copy_from(&(b * s));
        m.view_mut((0, n + 1), (n, 1)).copy_from(&(b_w * s));
        m[(n + 1, n + 2)] = 1.0;
        let e = exponential(&m)?;
        Ok(Hold {
            phi: e.view((0, 0), (n, n)).into_owned(),
            g: e.view((0, n), (n, 1)).column(0).into_owned(),
            f1: e.view((0, n + 1), (n, 1)).column(0).into_owned(),
            f2: e.view((0, n + 2), (n, 1)).column(0).into_owned(),
        })
    }

    fn advance(&self, x: &mut DVector<f64>, tmp: &mut DVector<f64>, w0: f64, w1: f64) {
        tmp.copy_from(&self.g);
        tmp.axpy(w0, &self.f1, 1.0);
        tmp.axpy(w1 - w0, &self.f2, 1.0);
        tmp.gemv(1.0, &self.phi, x, 1.0);
        std::mem::swap(x, tmp);
    }
}

/// The last piece when τ < dt: it ends on w = f·u_c[k] + (1 − f)·u_c[k+1],
/// and u_c[k+1] depends linearly on the state it ends in.
struct ImplicitStep {
    f: f64,
    c_v: DVector<f64>,
    d_v_ext: f64,
    d_v_w: f64,
    denominator: f64,
}

impl ImplicitStep {
    fn new(model: &LoopModel, ext: usize, last: &Hold, f: f64) -> Result<Self> {
        let denominator = 1.0 - (1.0 - f) * (model.c_v.dot(&last.f2) + model.d_v_w);
        if denominator.abs() <= 1e-12 {
            return Err(Error::invalid(
                "time_response.dt",
                "the delay is shorter than dt and the sampled loop is ill-posed at this dt; \
                 choose another dt",
            ));
        }
        Ok(ImplicitStep {
            f,
            c_v: model.c_v.clone(),
            d_v_ext: model.d_v_ext[ext],
            d_v_w: model.d_v_w,
            denominator,
        })
    }

    /// Advances x over the last piece (from u_c[k] to the unknown u_c[k+1])
    /// and returns w at (k + 1)·dt.
    fn advance(
        &self,
        x: &mut DVector<f64>,
        tmp: &mut DVector<f64>,
        last: &Hold,
        u_c: &[f64],
        k: usize,
    ) -> f64 {
        let uk = u_c[k];
        // x⁺ = a + (1 − f)F₂ u_c[k+1], with a the end state for u_c[k+1] = 0.
        last.advance(x, tmp, uk, self.f * uk);
        let g = 1.0 - self.f;
        let rhs = self.c_v.dot(x) + self.d_v_ext + self.d_v_w * self.f * uk;
        let next = rhs / self.denominator;
        x.axpy(g * next, &last.f2, 1.0);
        self.f * uk + g * next
    }
}

/// The running state of a delayed simulation: the samples of u_c so far.
struct DelayedRun<'a> {
    model: &'a LoopModel,
    ext: usize,
    split: DelaySplit,
    u_c: Vec<f64>,
    /// y and u are kept at every `stride`-th sample.
    stride: usize,
    trace: Trace,
}

impl DelayedRun<'_> {
    /// u_c at j·dt (right limit); 0 before the step.
    fn right(&self, j: i64) -> f64 {
        usize::try_from(j).map_or(0.0, |j| self.u_c[j])
    }

    /// u_c just before j·dt: 0 up to and including t = 0.
    fn left(&self, j: i64) -> f64 {
        if j <= 0 {
            0.0
        } else {
            self.u_c[j as usize]
        }
    }

    /// u_c at (j + θ)·dt, θ ∈ (0, 1), linear between samples.
    fn between(&self, j: i64, theta: f64) -> f64 {
        match usize::try_from(j) {
            Err(_) => 0.0,
            Ok(j) => self.u_c[j] + theta * (self.u_c[j + 1] - self.u_c[j]),
        }
    }

    /// The delayed signal w = u_c(t − τ) on the pieces of step k, as
    /// (start, end) per piece; the last piece is omitted when it needs the
    /// sample not yet computed (τ < dt).
    fn delayed_pieces(&self, k: i64) -> Vec<(f64, f64)> {
        let DelaySplit { m, f } = self.split;
        let j = k - m;
        if f == 0.0 {
            return vec![(self.right(j), self.left(j + 1))];
        }
        let mut out = vec![(self.between(j - 1, 1.0 - f), self.left(j))];
        if m >= 1 {
            out.push((self.right(j), self.between(j, 1.0 - f)));
        }
        out
    }

    /// w at k·dt (right limit).
    fn delayed_at(&self, k: i64) -> f64 {
        let DelaySplit { m, f } = self.split;
        if f == 0.0 {
            self.right(k - m)
        } else {
            self.between(k - m - 1, 1.0 - f)
        }
    }

    /// Records y, u and u_c at the state `x` with the delayed input `w`.
    fn record(&mut self, x: &DVector<f64>, w: f64) {
        let m = self.model;
        let k = self.u_c.len();
        self.u_c
            .push(m.c_v.dot(x) + m.d_v_ext[self.ext] + m.d_v_w * w);
        if k.is_multiple_of(self.stride) {
            self.trace
                .y
                .push(m.c_y.dot(x) + m.d_y_ext[self.ext] + m.d_y_w * w);
            self.trace.u.push(w);
        }
    }
}

/// Φ = e^{A·dt} and Γ = ∫₀^dt e^{Aσ}dσ·b (exact ZOH).
fn zoh(a: &DMatrix<f64>, b: &DVector<f64>, dt: f64) -> Result<(DMatrix<f64>, DVector<f64>)> {
    let n = a.nrows();
    let mut m = DMatrix::zeros(n + 1, n + 1);
    m.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
    m.view_mut((0, n), (n, 1)).copy_from(&(b * dt));
    let e = exponential(&m)?;
    Ok((
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, 1)).column(0).into_owned(),
    ))
}

/// e^M by [`crate::numerics::expm::expm`], or the error saying why not.
fn exponential(m: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    crate::numerics::expm::expm(m).ok_or_else(|| {
        Error::invalid(
            "time_response",
            "the closed loop's matrix exponential over one step is not finite: its \
             coefficients times dt leave the f64 range (rescale the model or raise dt)",
        )
    })
}

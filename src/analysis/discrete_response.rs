//! Step responses of a discrete loop, at its sample instants t_k = kT:
//! the difference equations of the closed loop, exact (no integration
//! error: a ZOH-sampled plant gives the continuous plant's output at the
//! instants exactly).
//!
//! With the controller C = (A_c, B_c, C_c, D_c) and the plant
//! P = (A_p, B_p, C_p, D_p) in z (delay samples as shift registers), the
//! loop e = r − y, u = C e, y = P(u + d_i) + d_o is, per sample,
//!
//! y_k = g·(C_p x_p + D_p C_c x_c + D_p D_c r + D_p d_i + d_o), g = 1/(1 + D_p D_c),
//! u_k = C_c x_c + D_c (r − y_k),
//! x_c⁺ = A_c x_c + B_c (r − y_k),  x_p⁺ = A_p x_p + B_p (u_k + d_i),
//!
//! a closed-loop x⁺ = A x + b, y = H x + j. The steady states are
//! x = (I − A)⁻¹ b, exact for a stable loop. The actuator sequence is u
//! delayed by the plant's delay samples, as the actuator receives it.

use nalgebra::{DMatrix, DVector};

use super::simulate::{affine_run, StepInput, Trace};
use super::time_response::{
    actuator_metrics, disturbance_metrics, reference_metrics, TimeResponse, TimeResponseSpec,
    MAX_WORK,
};
use crate::error::{Error, Result};
use crate::lti::{DiscreteBlock, DiscreteLoop, Realization};

/// The unit step's channels (r, d_i, d_o).
fn channels(input: StepInput) -> (f64, f64, f64) {
    match input {
        StepInput::Reference => (1.0, 0.0, 0.0),
        StepInput::InputDisturbance => (0.0, 1.0, 0.0),
        StepInput::OutputDisturbance => (0.0, 0.0, 1.0),
    }
}

/// The closed loop of one step input: x⁺ = A x + b, y = H x + j and the
/// controller output u = C_c x_c + D_c (r − y).
struct SteppedLoop<'a> {
    a: &'a DMatrix<f64>,
    h: &'a DVector<f64>,
    b: DVector<f64>,
    j: f64,
    cu: &'a DVector<f64>,
    du: f64,
    r: f64,
}

/// The closed-loop matrices shared by the three inputs.
struct ClosedLoop {
    c: Realization,
    p: Realization,
    g: f64,
    a: DMatrix<f64>,
    h: DVector<f64>,
    /// C_c on the controller's states, zeros on the plant's.
    cu: DVector<f64>,
}

impl ClosedLoop {
    fn new(c: Realization, p: Realization) -> Result<Self> {
        let return_difference = 1.0 + p.d * c.d;
        if return_difference == 0.0 || !return_difference.is_finite() {
            return Err(Error::invalid(
                "time_response",
                "1 + D_p·D_c = 0: the loop's direct feedthrough makes it ill-posed",
            ));
        }
        let g = 1.0 / return_difference;
        let (nc, np) = (c.a.nrows(), p.a.nrows());
        let n = nc + np;
        let mut h = DVector::zeros(n);
        h.rows_mut(0, nc).copy_from(&(&c.c * (g * p.d)));
        h.rows_mut(nc, np).copy_from(&(&p.c * g));
        // [[A_c, 0], [B_p C_c, A_p]] − [[B_c], [B_p D_c]]·H.
        let mut a = DMatrix::zeros(n, n);
        a.view_mut((0, 0), (nc, nc)).copy_from(&c.a);
        a.view_mut((nc, 0), (np, nc))
            .copy_from(&(&p.b * c.c.transpose()));
        a.view_mut((nc, nc), (np, np)).copy_from(&p.a);
        let k = Self::error_gain(&c, &p, nc, np);
        a -= &k * h.transpose();
        let mut cu = DVector::zeros(n);
        cu.rows_mut(0, nc).copy_from(&c.c);
        Ok(ClosedLoop { c, p, g, a, h, cu })
    }

    /// [[B_c], [B_p D_c]]: how e enters the states.
    fn error_gain(c: &Realization, p: &Realization, nc: usize, np: usize) -> DVector<f64> {
        let mut k = DVector::zeros(nc + np);
        k.rows_mut(0, nc).copy_from(&c.b);
        k.rows_mut(nc, np).copy_from(&(&p.b * c.d));
        k
    }

    fn stepped(&self, input: StepInput) -> SteppedLoop<'_> {
        let (r, di, d_o) = channels(input);
        let (nc, np) = (self.c.a.nrows(), self.p.a.nrows());
        let j = self.g * (self.p.d * self.c.d * r + self.p.d * di + d_o);
        let mut b = Self::error_gain(&self.c, &self.p, nc, np) * (r - j);
        let mut load = b.rows_mut(nc, np);
        load += &self.p.b * di;
        SteppedLoop {
            a: &self.a,
            h: &self.h,
            b,
            j,
            cu: &self.cu,
            du: self.c.d,
            r,
        }
    }
}

impl SteppedLoop<'_> {
    /// y_k and u_k for k = 0..=steps from rest; u = C_c x_c + D_c (r − y)
    /// is affine in x too.
    fn run(&self, steps: usize) -> Result<Trace> {
        let c_u = self.cu - self.h * self.du;
        let d_u = self.du * (self.r - self.j);
        affine_run(self.a, &self.b, (self.h, self.j), (&c_u, d_u), steps)
    }

    /// y in steady state, from x = (I − A)⁻¹ b.
    fn steady_state(&self) -> Result<f64> {
        let n = self.a.nrows();
        if n == 0 {
            // A static loop (nalgebra's LU does not take 0 × 0).
            return Ok(self.j);
        }
        let x = (DMatrix::identity(n, n) - self.a)
            .lu()
            .solve(&self.b)
            .ok_or_else(|| {
                Error::invalid(
                    "time_response",
                    "the closed loop has a pole at z = 1: no steady state",
                )
            })?;
        Ok(self.h.dot(&x) + self.j)
    }
}

/// The samples after t = 0 of `spec` at the sample time `dt` s; errors
/// name `time_response.<field>`, among them a `dt` other than the sample
/// time.
pub fn discrete_steps(spec: &TimeResponseSpec, dt: f64) -> Result<usize> {
    if let Some(given) = spec.dt {
        if (given - dt).abs() > 1e-9 * dt {
            return Err(Error::invalid(
                "time_response.dt",
                format!(
                    "is {given} s; a discrete loop is simulated at its sample time T = {dt} s \
                     (omit dt)"
                ),
            ));
        }
    }
    if spec.t_final.is_finite() && spec.t_final < dt {
        return Err(Error::invalid(
            "time_response.t_final",
            format!(
                "is {} s; it must reach at least one sample time T = {dt} s",
                spec.t_final
            ),
        ));
    }
    let (_, steps) = TimeResponseSpec {
        dt: Some(dt),
        ..*spec
    }
    .grid()?;
    Ok(steps)
}

/// The realization of `blocks` in series (none: the unit gain).
fn realize(blocks: &[DiscreteBlock]) -> Result<(Realization, usize)> {
    if blocks.is_empty() {
        return Ok((Realization::gain(1.0), 0));
    }
    let l = DiscreteLoop::new(blocks.to_vec())?;
    Ok((l.realization()?, l.delay_samples()))
}

/// The step responses of the discrete loop `controller`·`plant` (`None`:
/// the controller is unknown and only y's responses to r and d_o are
/// given), at the loop's sample time `dt` s. `spec.dt`, when given, must
/// be that sample time. The caller checks closed-loop stability first.
pub fn discrete_time_response(
    controller: Option<&[DiscreteBlock]>,
    plant: &[DiscreteBlock],
    dt: f64,
    spec: &TimeResponseSpec,
) -> Result<TimeResponse> {
    let steps = discrete_steps(spec, dt)?;
    let (c, c_delay) = realize(controller.unwrap_or(&[])).map_err(|e| e.within("controller"))?;
    let (p, p_delay) = realize(plant).map_err(|e| e.within("plant"))?;
    let n = (c.a.nrows() + p.a.nrows()) as f64;
    if 3.0 * steps as f64 * (n * n + 4.0 * n) > MAX_WORK {
        return Err(Error::invalid(
            "time_response.t_final",
            format!(
                "{steps} samples of a closed loop of order {n} would take minutes; shorten t_final"
            ),
        ));
    }
    let cl = ClosedLoop::new(c, p)?;
    let t: Vec<f64> = (0..=steps).map(|k| k as f64 * dt).collect();
    let respond = |input: StepInput| -> Result<(Trace, f64)> {
        let s = cl.stepped(input);
        Ok((s.run(steps)?, s.steady_state()?))
    };
    let (reference, y_ref) = respond(StepInput::Reference)?;
    let (output, y_out) = respond(StepInput::OutputDisturbance)?;
    let input = match controller {
        Some(_) => Some(respond(StepInput::InputDisturbance)?),
        None => None,
    };
    let delay = (c_delay + p_delay) as f64 * dt;
    let actuator = controller.map(|_| {
        let mut u = vec![0.0; p_delay.min(reference.u.len())];
        u.extend_from_slice(&reference.u[..reference.u.len() - u.len()]);
        // The interval that ends on the first sample of u carries the step
        // from rest; the rates after it are the law's.
        let step_from_rest = if p_delay == 0 {
            0.0
        } else {
            (p_delay as f64 - 0.5) * dt
        };
        actuator_metrics(&t, Trace { y: Vec::new(), u }, step_from_rest)
    });
    let response = TimeResponse {
        reference: reference_metrics(&t, reference.y, y_ref),
        output_disturbance: disturbance_metrics(&t, output.y, y_out),
        input_disturbance: input.map(|(trace, y)| disturbance_metrics(&t, trace.y, y)),
        actuator,
        t,
        dt,
        delay,
        substeps: 1,
        error_estimate: 0.0,
    };
    response.check_finite()?;
    Ok(response)
}

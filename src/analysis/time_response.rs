//! Closed-loop step responses with their metrics: a reference step (y = T r,
//! with the actuator demand u = C S r), an output disturbance (y = S d_o)
//! and an input (load) disturbance (y = P S d_i), simulated by
//! [`crate::analysis::simulate`] with the loop's delay exact.
//!
//! Where the delay sits: the loop's delays (the sum of its delay blocks)
//! are taken as one transport delay between the controller's output and
//! the actuator, where a computation delay sits: the actuator receives
//! u(t) = u_c(t − τ), and the load disturbance enters at the plant's input
//! after it. y under r or d_o does not depend on this choice.
//!
//! Metrics, as MATLAB's `stepinfo` defines them but with crossings
//! interpolated between samples: rise time from 10 % to 90 % of the way
//! from y(0) to the final value; overshoot beyond the final value in % of
//! that way; settling time when |y − y_final| last leaves 2 % of the way
//! (2 % of the peak deviation for disturbances, whose way is 0); IAE the
//! trapezoidal ∫|r − y| dt (∫|y| dt for disturbances). The final value is
//! the closed loop's exact DC gain, not the last sample. A time not reached
//! within `t_final` (never rising, never settling) is ∞.

use serde::{Deserialize, Serialize};

use super::simulate::{LoopModel, StepInput, Trace};
use crate::error::{Error, Result};
use crate::lti::{realize_series, Block};

/// Most samples per signal (t_final/dt + 1).
pub const MAX_TIME_SAMPLES: usize = 200_001;

/// Samples over t_final when `dt` is not given.
pub const DEFAULT_TIME_STEPS: usize = 2_000;

/// `time_response` of a job: simulate to `t_final` s on a fixed step `dt`
/// s (default t_final/2000).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeResponseSpec {
    /// End of the simulation, s (> 0).
    pub t_final: f64,
    /// Fixed step, s (0 < dt ≤ t_final; at most 200 000 steps).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// Analyze jobs: how many of the loop's first blocks are the
    /// controller (the rest is the plant). Without it the input
    /// disturbance and actuator responses, which need the split, are not
    /// computed. Design jobs know their controller and refuse it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller_blocks: Option<usize>,
    /// Delayed loops: the estimated error of y the internal step is refined
    /// to (default 1e-6, for unit steps; > 0), as far as the work budget
    /// allows — `error_estimate` in the report says what was reached.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_error: Option<f64>,
}

/// Default `max_error`.
pub const DEFAULT_MAX_ERROR: f64 = 1e-6;

impl TimeResponseSpec {
    /// The step and the number of steps; errors name
    /// `time_response.<field>`.
    pub fn grid(&self) -> Result<(f64, usize)> {
        let t = self.t_final;
        if !(t.is_finite() && t > 0.0) {
            return Err(Error::invalid(
                "time_response.t_final",
                format!("is {t}; the simulation needs a positive, finite end time in seconds"),
            ));
        }
        let dt = self.dt.unwrap_or(t / DEFAULT_TIME_STEPS as f64);
        if !(dt.is_finite() && dt > 0.0 && dt <= t) {
            return Err(Error::invalid(
                "time_response.dt",
                format!("is {dt}; the step must be positive and at most t_final ({t} s)"),
            ));
        }
        if let Some(e) = self.max_error {
            if !(e.is_finite() && e > 0.0) {
                return Err(Error::invalid(
                    "time_response.max_error",
                    format!("is {e}; the error target must be positive and finite"),
                ));
            }
        }
        let steps = (t / dt * (1.0 + 1e-12)).floor();
        if steps + 1.0 > MAX_TIME_SAMPLES as f64 {
            return Err(Error::invalid(
                "time_response.dt",
                format!(
                    "t_final/dt = {steps:.3e} steps; at most {} are simulated (raise dt)",
                    MAX_TIME_SAMPLES - 1
                ),
            ));
        }
        Ok((dt, steps as usize))
    }
}

/// The response to a unit reference step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceResponse {
    /// y(t) at the report's `t`.
    pub y: Vec<f64>,
    /// Steady state T(0).
    pub final_value: f64,
    /// 10 % → 90 % rise time, s (∞ if not reached).
    pub rise_time: f64,
    /// Overshoot, % of the way from y(0) to the final value.
    pub overshoot_pct: f64,
    /// 2 % settling time, s (∞ if not settled by t_final).
    pub settling_time: f64,
    /// max|y|.
    pub peak: f64,
    /// Time of the peak, s.
    pub peak_time: f64,
    /// ∫₀^t_final |1 − y| dt, s.
    pub iae: f64,
}

/// The response of y to a unit disturbance step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DisturbanceResponse {
    /// y(t) at the report's `t`.
    pub y: Vec<f64>,
    /// Steady state (S(0) or P(0)S(0)).
    pub final_value: f64,
    /// max|y|.
    pub peak: f64,
    /// Time of the peak, s.
    pub peak_time: f64,
    /// When |y − final| last leaves 2 % of its peak deviation, s (∞ if not
    /// settled by t_final).
    pub settling_time: f64,
    /// ∫₀^t_final |y| dt.
    pub iae: f64,
}

/// The actuator demand under the reference step, in the actuator's units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActuatorDemand {
    /// u(t) at the report's `t`: the controller's output after the delay.
    pub u: Vec<f64>,
    /// max|u|: what position limits are checked against.
    pub peak: f64,
    /// Time of the peak, s.
    pub peak_time: f64,
    /// max|Δu/dt| between samples after t = τ (the initial step of a
    /// proportional path is not a rate), units/s.
    pub peak_rate: f64,
}

/// `time_response` of a report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimeResponse {
    /// Sample times k·dt, s.
    pub t: Vec<f64>,
    /// The step used, s.
    pub dt: f64,
    /// The loop delay applied exactly, s.
    pub delay: f64,
    /// Internal steps per `dt` (1 without delay, where the samples are
    /// exact; with one, 4 or more until `max_error` is met within the work
    /// budget).
    pub substeps: usize,
    /// Estimated largest error of the reported y samples (all responses):
    /// |y_h − y_2h|/3 against a run at twice the internal step (the
    /// interpolation of u_c is second order; tested to within a factor 3 of
    /// the true error); 0 without delay.
    pub error_estimate: f64,
    /// Reference step: y = T r.
    pub reference: ReferenceResponse,
    /// Output disturbance step: y = S d_o.
    pub output_disturbance: DisturbanceResponse,
    /// Input (load) disturbance step: y = P S d_i (when the controller is
    /// known).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_disturbance: Option<DisturbanceResponse>,
    /// Actuator demand under the reference step: u = e^{−sτ} C S r (when
    /// the controller is known).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actuator: Option<ActuatorDemand>,
}

/// The step responses of the loop `controller`·`plant` (`None`: the
/// controller is unknown, the whole loop is taken as the plant and only
/// the responses of y to r and d_o, which depend on L alone, are given).
/// The caller checks closed-loop stability first: an unstable loop's
/// response is refused once it leaves the f64 range.
pub fn time_response(
    controller: Option<&[Block]>,
    plant: &[Block],
    spec: &TimeResponseSpec,
) -> Result<TimeResponse> {
    let (dt, steps) = spec.grid()?;
    let c_blocks = controller.unwrap_or(&[]);
    let delay: f64 = c_blocks.iter().chain(plant).map(Block::delay).sum();
    let c = realize_series(c_blocks).map_err(|e| e.within("controller"))?;
    let p = realize_series(plant).map_err(|e| e.within("plant"))?;
    let model = LoopModel::new(&c, &p, delay);
    let target = spec.max_error.unwrap_or(DEFAULT_MAX_ERROR);
    let sampler = Sampler::new(&model, dt, steps, target)?;
    let t: Vec<f64> = (0..=steps).map(|k| k as f64 * dt).collect();
    // The inputs are independent runs: side by side on the rayon pool, each
    // under this thread's watch (cancellation and deadline).
    let watch = crate::numerics::interrupt::current();
    let run = |input| {
        let _guard = watch.clone().map(crate::numerics::interrupt::watch);
        sampler.run(&model, input)
    };
    let ((reference, output), input) = rayon::join(
        || {
            rayon::join(
                || run(StepInput::Reference),
                || run(StepInput::OutputDisturbance),
            )
        },
        || controller.map(|_| run(StepInput::InputDisturbance)),
    );
    let (reference, output, input) = (reference?, output?, input.transpose()?);
    let runs = [Some(&reference), Some(&output), input.as_ref()];
    let error_estimate = runs.iter().flatten().map(|r| r.1).fold(0.0, f64::max);
    let substeps = runs.iter().flatten().map(|r| r.2).max().unwrap_or(1);
    let (reference, output, input) = (reference.0, output.0, input.map(|r| r.0));
    let final_of = |input| -> Result<f64> {
        model.final_value(input)?.ok_or_else(|| {
            Error::invalid(
                "time_response",
                "the closed loop has a pole at s = 0: no steady state",
            )
        })
    };
    let response = TimeResponse {
        reference: reference_metrics(&t, reference.y.clone(), final_of(StepInput::Reference)?),
        output_disturbance: disturbance_metrics(
            &t,
            output.y,
            final_of(StepInput::OutputDisturbance)?,
        ),
        input_disturbance: match input {
            Some(trace) => Some(disturbance_metrics(
                &t,
                trace.y,
                final_of(StepInput::InputDisturbance)?,
            )),
            None => None,
        },
        actuator: controller.map(|_| actuator_metrics(&t, reference, delay)),
        t,
        dt,
        delay,
        substeps,
        error_estimate,
    };
    response.check_finite()?;
    Ok(response)
}

impl TimeResponse {
    /// Every sample and metric finite, but for the rise and settling
    /// times, which are ∞ when not reached. Samples within f64 can still
    /// give an IAE, a rate or a DC gain beyond it (a plant gain of 1e300):
    /// such a response is refused rather than reported with an ∞ where a
    /// number belongs.
    pub(crate) fn check_finite(&self) -> Result<()> {
        let r = &self.reference;
        let disturbances = std::iter::once(&self.output_disturbance).chain(&self.input_disturbance);
        let mut numbers = vec![r.final_value, r.overshoot_pct, r.peak, r.peak_time, r.iae];
        numbers.push(self.error_estimate);
        for d in disturbances.clone() {
            numbers.extend([d.final_value, d.peak, d.peak_time, d.iae]);
        }
        if let Some(a) = &self.actuator {
            numbers.extend([a.peak, a.peak_time, a.peak_rate]);
        }
        let samples =
            r.y.iter()
                .chain(disturbances.flat_map(|d| d.y.iter()))
                .chain(self.actuator.iter().flat_map(|a| a.u.iter()));
        let timings = [r.rise_time, r.settling_time].into_iter().chain(
            std::iter::once(&self.output_disturbance)
                .chain(&self.input_disturbance)
                .map(|d| d.settling_time),
        );
        if numbers.iter().chain(samples).all(|x| x.is_finite())
            && timings.into_iter().all(|x| !x.is_nan())
        {
            Ok(())
        } else {
            Err(Error::invalid(
                "time_response",
                "the response or its metrics (IAE, peak rate, steady state) leave the f64 \
                 range: rescale the model",
            ))
        }
    }
}

/// Multiply-adds one response may spend refining a delayed loop (about
/// 0.3 s here).
const REFINE_BUDGET: f64 = 3e8;

/// Most internal samples of one run (memory: its u_c history, one f64 per
/// sample; y and u are kept at the reported samples only).
const MAX_INTERNAL_SAMPLES: usize = 1_000_000;

/// Most internal steps per `dt`.
const MAX_SUBSTEPS: usize = 1024;

/// Multiply-adds of one response's first runs beyond which a job is
/// refused (a few seconds here).
pub(crate) const MAX_WORK: f64 = 2e9;

/// How the reported samples are computed. A loop without delay is exact
/// at any step: one run at `dt`. A delayed loop's error falls as the
/// internal step squared: runs at dt/r from r = 4 (and r/2 beside it),
/// then at the powers of two that rate predicts, until the Richardson
/// estimate |y_r − y_{r/2}|/3 meets the target, or the work budget, the
/// memory cap or [`MAX_SUBSTEPS`] stops the refinement.
struct Sampler {
    dt: f64,
    steps: usize,
    per_step: f64,
    target: f64,
}

impl Sampler {
    fn new(model: &LoopModel, dt: f64, steps: usize, target: f64) -> Result<Self> {
        let n = model.order() as f64;
        let per_step = 2.0 * (n * n + 2.0 * n + 1.0);
        // A run at dt and its comparison at 2·dt, for each of three inputs.
        if 1.5 * steps as f64 * per_step > MAX_WORK {
            return Err(Error::invalid(
                "time_response.dt",
                format!(
                    "{steps} steps of a closed loop of order {} would take minutes; raise dt or \
                     shorten t_final",
                    model.order()
                ),
            ));
        }
        Ok(Sampler {
            dt,
            steps,
            per_step,
            target,
        })
    }

    /// Whether a run at r internal steps per `dt` fits the budget with
    /// `spent` multiply-adds already used.
    fn affordable(&self, r: usize, spent: f64) -> bool {
        let samples = self.steps.saturating_mul(r);
        r <= MAX_SUBSTEPS
            && samples <= MAX_INTERNAL_SAMPLES
            && spent + samples as f64 * self.per_step <= REFINE_BUDGET
    }

    /// The internal steps per `dt` to try after `r` left the error `err`:
    /// the power of two the second-order rate says meets the target (at
    /// least 2r), lowered to what the budget allows with its comparison
    /// run at half of it; `None` when not even 2r is affordable.
    fn next_substeps(&self, r: usize, err: f64, spent: f64) -> Option<usize> {
        let cost = |r: usize| (self.steps * r) as f64 * self.per_step;
        let want = r as f64 * (err / self.target).sqrt();
        let mut next = if want < MAX_SUBSTEPS as f64 {
            (want.ceil() as usize).next_power_of_two().max(2 * r)
        } else {
            MAX_SUBSTEPS.max(2 * r)
        };
        while next > 2 * r && !self.affordable(next, spent + cost(next / 2)) {
            next /= 2;
        }
        let extra = if next > 2 * r { cost(next / 2) } else { 0.0 };
        self.affordable(next, spent + extra).then_some(next)
    }

    /// The samples at k·dt, the estimated error of y (0 without delay) and
    /// the internal steps per `dt` used.
    fn run(&self, model: &LoopModel, input: StepInput) -> Result<(Trace, f64, usize)> {
        if model.delay() == 0.0 {
            return Ok((model.simulate(input, self.dt, self.steps)?, 0.0, 1));
        }
        let at = |r: usize| model.simulate_every(input, self.dt / r as f64, self.steps * r, r);
        let cost = |r: usize| (self.steps * r) as f64 * self.per_step;
        // The first pair: (4, 2), (2, 1), or (1, a run at 2·dt).
        let mut r = [4, 2, 1]
            .into_iter()
            .find(|&r| self.affordable(r, cost(r / 2)))
            .unwrap_or(1);
        let mut spent = cost(r) + cost(r / 2);
        let mut fine = at(r)?;
        let mut err = if r >= 2 {
            richardson(&fine.y, &at(r / 2)?.y, 1)
        } else {
            richardson(
                &fine.y,
                &model.simulate(input, 2.0 * self.dt, self.steps / 2)?.y,
                2,
            )
        };
        while err > self.target {
            let Some(next) = self.next_substeps(r, err, spent) else {
                break;
            };
            // The estimate compares with next/2 steps: the current run
            // when next = 2r.
            let half = if next == 2 * r {
                fine
            } else {
                spent += cost(next / 2);
                at(next / 2)?
            };
            spent += cost(next);
            fine = at(next)?;
            err = richardson(&fine.y, &half.y, 1);
            r = next;
        }
        Ok((fine, err, r))
    }
}

/// max |fine[k·stride] − coarse[k]|/3: the error of `fine` when the
/// method is second order and `coarse` ran at twice its step.
fn richardson(fine: &[f64], coarse: &[f64], stride: usize) -> f64 {
    coarse
        .iter()
        .enumerate()
        .map(|(k, y)| (fine[k * stride] - y).abs() / 3.0)
        .fold(0.0, f64::max)
}

/// Metrics of the reference response `y` with steady state `y_final`.
pub fn reference_metrics(t: &[f64], y: Vec<f64>, y_final: f64) -> ReferenceResponse {
    let y0 = y[0];
    let way = y_final - y0;
    let (peak, peak_time) = peak_of(t, &y);
    let (rise_time, overshoot_pct, settling_time) = if way == 0.0 {
        (f64::INFINITY, 0.0, settling(t, &y, y_final, 0.0))
    } else {
        let sign = way.signum();
        let rise = first_crossing(t, &y, y0 + 0.9 * way, sign)
            .zip(first_crossing(t, &y, y0 + 0.1 * way, sign))
            .map_or(f64::INFINITY, |(hi, lo)| hi - lo);
        let beyond = y
            .iter()
            .map(|v| sign * (v - y_final))
            .fold(0.0_f64, f64::max);
        (
            rise,
            100.0 * beyond / way.abs(),
            settling(t, &y, y_final, 0.02 * way.abs()),
        )
    };
    let error: Vec<f64> = y.iter().map(|v| 1.0 - v).collect();
    ReferenceResponse {
        iae: abs_integral(t, &error),
        y,
        final_value: y_final,
        rise_time,
        overshoot_pct,
        settling_time,
        peak,
        peak_time,
    }
}

/// Metrics of a disturbance response `y` with steady state `y_final`.
pub fn disturbance_metrics(t: &[f64], y: Vec<f64>, y_final: f64) -> DisturbanceResponse {
    let (peak, peak_time) = peak_of(t, &y);
    let deviation = y.iter().map(|v| (v - y_final).abs()).fold(0.0, f64::max);
    DisturbanceResponse {
        settling_time: settling(t, &y, y_final, 0.02 * deviation),
        iae: abs_integral(t, &y),
        y,
        final_value: y_final,
        peak,
        peak_time,
    }
}

pub(crate) fn actuator_metrics(t: &[f64], trace: Trace, delay: f64) -> ActuatorDemand {
    let u = trace.u;
    let (peak, peak_time) = peak_of(t, &u);
    let peak_rate = t
        .windows(2)
        .zip(u.windows(2))
        // The interval holding t = τ carries the initial step.
        .filter(|(tt, _)| tt[0] > delay || (delay == 0.0 && tt[0] >= 0.0))
        .map(|(tt, uu)| ((uu[1] - uu[0]) / (tt[1] - tt[0])).abs())
        .fold(0.0, f64::max);
    ActuatorDemand {
        u,
        peak,
        peak_time,
        peak_rate,
    }
}

/// (max|y|, its time); the first sample on ties.
fn peak_of(t: &[f64], y: &[f64]) -> (f64, f64) {
    let mut best = (0.0, 0.0);
    for (ti, yi) in t.iter().zip(y) {
        if yi.abs() > best.0 {
            best = (yi.abs(), *ti);
        }
    }
    best
}

/// First time y reaches `level` going in direction `sign`, interpolated
/// linearly between samples.
fn first_crossing(t: &[f64], y: &[f64], level: f64, sign: f64) -> Option<f64> {
    if sign * (y[0] - level) >= 0.0 {
        return Some(t[0]);
    }
    (1..y.len()).find_map(|k| {
        (sign * (y[k] - level) >= 0.0).then(|| {
            let frac = (level - y[k - 1]) / (y[k] - y[k - 1]);
            t[k - 1] + frac * (t[k] - t[k - 1])
        })
    })
}

/// When |y − y_final| last leaves `band` (interpolated); 0 if it never
/// exceeds it, ∞ if it still does at the last sample.
fn settling(t: &[f64], y: &[f64], y_final: f64, band: f64) -> f64 {
    let outside = |k: usize| (y[k] - y_final).abs() > band;
    let Some(last) = (0..y.len()).rev().find(|&k| outside(k)) else {
        return 0.0;
    };
    if last + 1 == y.len() {
        return f64::INFINITY;
    }
    // Between samples `last` (outside) and `last + 1` (inside): where the
    // deviation meets the band.
    let (d0, d1) = ((y[last] - y_final).abs(), (y[last + 1] - y_final).abs());
    let frac = if d0 > d1 {
        (d0 - band) / (d0 - d1)
    } else {
        1.0
    };
    t[last] + frac.clamp(0.0, 1.0) * (t[last + 1] - t[last])
}

/// ∫|e| dt by the trapezoidal rule, with sign changes located linearly
/// (exact for piecewise-linear e).
fn abs_integral(t: &[f64], e: &[f64]) -> f64 {
    t.windows(2)
        .zip(e.windows(2))
        .map(|(tt, ee)| {
            let h = tt[1] - tt[0];
            let (a, b) = (ee[0], ee[1]);
            if a * b >= 0.0 {
                0.5 * h * (a.abs() + b.abs())
            } else {
                0.5 * h * (a * a + b * b) / (a.abs() + b.abs())
            }
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_of_a_ramp_to_one() {
        // y = min(t, 1) on t ∈ [0, 2]: rise 0.8 s, no overshoot, settles
        // when y reaches 0.98.
        let t: Vec<f64> = (0..=200).map(|k| k as f64 * 0.01).collect();
        let y: Vec<f64> = t.iter().map(|&x| x.min(1.0)).collect();
        let r = reference_metrics(&t, y, 1.0);
        assert!((r.rise_time - 0.8).abs() < 1e-12, "{}", r.rise_time);
        assert_eq!(r.overshoot_pct, 0.0);
        assert!(
            (r.settling_time - 0.98).abs() < 1e-12,
            "{}",
            r.settling_time
        );
        assert!((r.iae - 0.5).abs() < 1e-12, "{}", r.iae);
        assert_eq!((r.peak, r.peak_time), (1.0, 1.0));
    }

    #[test]
    fn unsettled_and_unreached_are_infinite() {
        let t: Vec<f64> = (0..=10).map(f64::from).collect();
        let y: Vec<f64> = t.iter().map(|x| 0.05 * x).collect();
        let r = reference_metrics(&t, y, 1.0);
        assert_eq!(r.rise_time, f64::INFINITY);
        assert_eq!(r.settling_time, f64::INFINITY);
    }

    #[test]
    fn abs_integral_locates_sign_changes() {
        // e = 1 − 2t on [0, 1]: ∫|e| = 1/2.
        let t = [0.0, 1.0];
        assert!((abs_integral(&t, &[1.0, -1.0]) - 0.5).abs() < 1e-15);
    }

    #[test]
    fn spec_errors_name_their_field() {
        let bad = |t_final, dt| {
            TimeResponseSpec {
                t_final,
                dt,
                controller_blocks: None,
                max_error: None,
            }
            .grid()
            .expect_err("invalid")
            .to_string()
        };
        assert!(bad(f64::NAN, None).contains("time_response.t_final"));
        assert!(bad(-1.0, None).contains("time_response.t_final"));
        assert!(bad(1.0, Some(0.0)).contains("time_response.dt"));
        assert!(bad(1.0, Some(2.0)).contains("time_response.dt"));
        assert!(bad(1e6, Some(1e-6)).contains("time_response.dt"));
        let ok = TimeResponseSpec {
            t_final: 1.0,
            dt: Some(0.1),
            controller_blocks: None,
            max_error: None,
        };
        assert_eq!(ok.grid().expect("valid"), (0.1, 10));
    }
}

//! Built-in models and jobs: the demo's X-29-class pitch loop and its design
//! job, and a synthetic X-59-sized envelope. The demo, the benchmarks, the
//! tests and the service's load generator share them.
//!
//! The loop: short-period airframe (Eq. 9) with Z_α = −1.2 1/s, M_α = 18 1/s²,
//! M_q = −1 1/s, Z_δ = −0.15 1/s, M_δ = 25 1/s² (unstable pole p_u ≈ 3.1 rad/s,
//! close to X-29 Model 4's 3.05 in Table 2); the stabilator actuator of Eq. 13;
//! a 50 rad/s rate-gyro lag; a 25 ms transport delay; and a hand-tuned PI +
//! second-order lead controller (k_p = 0.18, k_i = 1.9 1/s, lead zero 12 rad/s,
//! pole 60 rad/s) — the kind of design the optimizer is meant to improve.

use super::{DesignJob, EnvelopeJob};
use crate::limits::HardwareLimits;
use crate::lti::{
    BlockSpec, C2dMethod, C2dSpec, LoopSpec, OpenLoop, OutputSpec, Poly, ShortPeriodSpec,
};
use crate::{Error, Result};

/// Controller gains of the demo loop: (k_p, k_i 1/s, lead zero rad/s, lead pole rad/s).
pub const DEMO_CONTROLLER: (f64, f64, f64, f64) = (0.18, 1.9, 12.0, 60.0);

/// The X-29-class airframe of the demo (Eq. 9 derivatives).
pub fn demo_airframe() -> ShortPeriodSpec {
    ShortPeriodSpec {
        z_alpha: -1.2,
        z_q: 0.0,
        m_alpha: 18.0,
        m_q: -1.0,
        z_delta: -0.15,
        m_delta: 25.0,
        output: OutputSpec::Q,
    }
}

/// The stabilator actuator of the paper's Eq. 13 as a transfer function.
pub fn eq13_actuator() -> BlockSpec {
    let gain = 0.885 * 20.2 * 71.4_f64.powi(2) * 144.9;
    let den = Poly::new(&[1.0, 20.2])
        .mul(&Poly::new(&[1.0, 2.0 * 0.736 * 71.4, 71.4 * 71.4]))
        .mul(&Poly::new(&[1.0, 144.9]));
    BlockSpec::Tf {
        num: vec![gain],
        den: den.coeffs().to_vec(),
    }
}

/// PI + second-order lead: (k_p + k_i/s)·[(s/z + 1)/(s/p + 1)]².
pub fn pi_lead2(kp: f64, ki: f64, z: f64, p: f64) -> BlockSpec {
    let lead_num = Poly::new(&[1.0 / z, 1.0]);
    let lead_den = Poly::new(&[1.0 / p, 1.0]);
    let num = Poly::new(&[kp, ki]).mul(&lead_num).mul(&lead_num);
    let den = Poly::new(&[1.0, 0.0]).mul(&lead_den).mul(&lead_den);
    BlockSpec::Tf {
        num: num.coeffs().to_vec(),
        den: den.coeffs().to_vec(),
    }
}

/// The demo's open loop: controller, actuator, airframe, gyro lag, delay.
pub fn demo_loop_spec() -> LoopSpec {
    let (kp, ki, z, p) = DEMO_CONTROLLER;
    LoopSpec {
        blocks: vec![
            pi_lead2(kp, ki, z, p),
            eq13_actuator(),
            BlockSpec::ShortPeriod(demo_airframe()),
            BlockSpec::Tf {
                num: vec![1.0],
                den: vec![1.0 / 50.0, 1.0],
            },
            BlockSpec::Delay(0.025),
        ],
    }
}

/// The demo loop as a validated model.
pub fn demo_loop() -> Result<OpenLoop> {
    demo_loop_spec().to_open_loop("demo")
}

/// Hardware limits of the demo aircraft: the Eq. 13 ram pole (20.2 rad/s), a
/// first structural mode at 70 rad/s (the X-29's notch filters start at
/// 68 rad/s, §III.D) and a 40 Hz per-axis control-law rate.
pub fn demo_hardware() -> HardwareLimits {
    HardwareLimits {
        actuator_bandwidth: Some(20.2),
        structural_mode: Some(70.0),
        sample_rate_hz: Some(40.0),
        available_bandwidth: None,
        sample_divisor: None,
    }
}

/// The demo loop as the flight computer runs it, at `sample_rate_hz`:
/// `controller` mapped by Tustin, the plant (actuator, airframe, gyro and
/// the 25 ms delay) sampled behind a zero-order hold — at 40 Hz the delay
/// is one sample of computation.
pub fn demo_digital_loop_spec(controller: BlockSpec, sample_rate_hz: f64) -> LoopSpec {
    let dt = 1.0 / sample_rate_hz;
    let mut plant = demo_loop_spec().blocks;
    plant.remove(0);
    LoopSpec {
        blocks: vec![
            BlockSpec::C2d(C2dSpec {
                dt,
                method: C2dMethod::Tustin,
                prewarp: None,
                blocks: vec![controller],
            }),
            BlockSpec::C2d(C2dSpec {
                dt,
                method: C2dMethod::Zoh,
                prewarp: None,
                blocks: plant,
            }),
        ],
    }
}

/// The demo's plant: the loop without its controller (for the floors).
pub fn demo_plant() -> Result<OpenLoop> {
    let mut spec = demo_loop_spec();
    spec.blocks.remove(0);
    spec.to_open_loop("demo.plant")
}

/// Bandwidth cap of the demo design: the hand-tuned loop's gain crossover
/// (6.44 rad/s), rounded up — the optimizer may not buy robustness with bandwidth.
pub const DEMO_BANDWIDTH_CAP: f64 = 6.5;
/// Performance bandwidth Ω₁ of the demo design, rad/s.
pub const DEMO_OMEGA_1: f64 = 2.0;

/// The design job of the demo: the demo plant, a `pi_lead2` controller with
/// the lead zero in [0.5, 30] rad/s and p/z ≤ 20, cap and Ω₁ as above.
pub fn demo_design_job() -> Result<DesignJob> {
    let mut plant = demo_loop_spec();
    plant.blocks.remove(0);
    let hw = demo_hardware();
    let job = serde_json::json!({
        "plant": plant,
        "limits": {
            "bandwidth_cap": DEMO_BANDWIDTH_CAP,
            "actuator_bandwidth": hw.actuator_bandwidth,
            "structural_mode": hw.structural_mode,
            "sample_rate_hz": hw.sample_rate_hz,
        },
        "design": {
            "controller": {"structure": "pi_lead2", "lead_zero": [0.5, 30.0], "lead_ratio_max": 20.0},
            "omega_1": DEMO_OMEGA_1,
        },
    });
    built_in("design job", job)
}

/// Conditions in the demo's envelope.
pub const DEMO_ENVELOPE_CASES: usize = 10;

/// Bandwidth cap of the synthetic envelope designs, rad/s.
pub const ENVELOPE_BANDWIDTH_CAP: f64 = 10.0;
/// Ω₁ of the synthetic envelope designs, rad/s.
pub const ENVELOPE_OMEGA_1: f64 = 1.0;

/// `n` synthetic X-59-sized flight conditions with the unstable pole p_u
/// spread evenly over [p_min, p_max] rad/s (p_u = 0: a statically stable
/// condition): short-period derivatives (Eq. 9) varied deterministically
/// across the envelope (Z_α ∈ [−1.4, −0.6] 1/s, M_q ∈ [−1.6, −0.6] 1/s,
/// M_δ ∈ [8, 30] 1/s², Z_δ = −0.1 1/s) with M_α solved so that p_u is the
/// unstable root, the Eq. 13 actuator, the 50 rad/s gyro lag and a 25 ms
/// delay; each designed as PI + pitch-rate lead (`pi_lead`) under a
/// [`ENVELOPE_BANDWIDTH_CAP`] cap with Ω₁ = [`ENVELOPE_OMEGA_1`].
pub fn synthetic_envelope(n: usize, p_min: f64, p_max: f64) -> Result<EnvelopeJob> {
    synthetic_cases(n, p_min, p_max, None)
}

/// [`synthetic_envelope`] designed as one gain law (`schedule`, e.g.
/// `{"variables": ["qbar", "mach"], "polynomial_degree": 1}`): each case
/// carries synthetic scheduling variables that explain its dynamics as
/// real ones do — control power grows with dynamic pressure, qbar =
/// 12.5·M_δ psf (100 to 375), and the instability with Mach, mach = 0.3 +
/// 0.15·p_u.
pub fn synthetic_scheduled_envelope(
    n: usize,
    p_min: f64,
    p_max: f64,
    schedule: super::envelope::ScheduleSpec,
) -> Result<EnvelopeJob> {
    synthetic_cases(n, p_min, p_max, Some(schedule))
}

/// The cases of [`synthetic_envelope`], with scheduling variables and the
/// law when `schedule` is given.
fn synthetic_cases(
    n: usize,
    p_min: f64,
    p_max: f64,
    schedule: Option<super::envelope::ScheduleSpec>,
) -> Result<EnvelopeJob> {
    if n == 0 || !(p_min.is_finite() && p_max.is_finite() && 0.0 <= p_min && p_min <= p_max) {
        return Err(Error::invalid(
            "synthetic envelope",
            format!("need n ≥ 1 and 0 ≤ p_min ≤ p_max (got {n}, {p_min}, {p_max})"),
        ));
    }
    // Low-discrepancy fractions (golden-ratio sequence): deterministic,
    // evenly spread variations.
    let frac = |i: usize, k: f64| ((i as f64 + 1.0) * k).fract();
    let cases: Vec<serde_json::Value> = (0..n)
        .map(|i| {
            let p = if n == 1 {
                p_min
            } else {
                p_min + (p_max - p_min) * i as f64 / (n - 1) as f64
            };
            let z_alpha = -1.4 + 0.8 * frac(i, 0.618_033_988_75);
            let m_q = -1.6 + 1.0 * frac(i, 0.754_877_666_25);
            let m_delta = 8.0 + 22.0 * frac(i, 0.569_840_290_99);
            let m_alpha = if p < 1e-3 {
                z_alpha * m_q - 1.0
            } else {
                p * p - (z_alpha + m_q) * p + z_alpha * m_q
            };
            let plant = LoopSpec {
                blocks: vec![
                    eq13_actuator(),
                    BlockSpec::ShortPeriod(ShortPeriodSpec {
                        z_alpha,
                        z_q: 0.0,
                        m_alpha,
                        m_q,
                        z_delta: -0.1,
                        m_delta,
                        output: OutputSpec::Q,
                    }),
                    BlockSpec::Tf {
                        num: vec![1.0],
                        den: vec![1.0 / 50.0, 1.0],
                    },
                    BlockSpec::Delay(0.025),
                ],
            };
            let mut case =
                serde_json::json!({"name": format!("fc{i:04} p_u={p:.3}"), "plant": plant});
            if schedule.is_some() {
                case["schedule"] =
                    serde_json::json!({"qbar": 12.5 * m_delta, "mach": 0.3 + 0.15 * p});
            }
            case
        })
        .collect();
    let mut job = serde_json::json!({
        "cases": cases,
        "limits": {"bandwidth_cap": ENVELOPE_BANDWIDTH_CAP, "actuator_bandwidth": 20.2},
        "design": {
            "controller": {"structure": "pi_lead", "lead_zero": [0.5, 30.0], "lead_ratio_max": 20.0},
            "omega_1": ENVELOPE_OMEGA_1,
        },
    });
    if let Some(s) = schedule {
        job["schedule"] = serde_json::to_value(s)
            .map_err(|e| Error::numerical("built-in scheduled envelope", e.to_string()))?;
    }
    built_in("envelope job", job)
}

/// A built-in job from its JSON (an error here is ours: a numerical
/// failure, not the user's input).
fn built_in<T: serde::de::DeserializeOwned>(what: &str, job: serde_json::Value) -> Result<T> {
    serde_json::from_value(job)
        .map_err(|e| Error::numerical(format!("built-in {what}"), e.to_string()))
}

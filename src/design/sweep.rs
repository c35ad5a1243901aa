//! The trade-off curve: one optimized design per value of Ω₁ or of the
//! bandwidth cap, each beside Stein's estimate (Eq. 12c) and the plant's
//! rigorous floor — Grauer's Fig. 4(b) with real designs in place of the
//! straight lines.

use serde::Serialize;

use super::control::RunControl;
use super::design_with;
use super::problem::DesignProblem;
use super::report::DesignReport;
use crate::error::{Error, Result};
use crate::limits::plant_floor;

/// Largest number of values one sweep may ask for.
pub const MAX_SWEEP_VALUES: usize = 1000;

/// What a sweep varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SweepVariable {
    /// Ω₁, rad/s (the performance bandwidth of Stein's line).
    Omega1,
    /// ω_c, rad/s (|L| ≤ 1 above it).
    BandwidthCap,
}

impl SweepVariable {
    /// The JSON field the sweep varies: `omega_1` or `bandwidth_cap`.
    pub fn field(self) -> &'static str {
        match self {
            SweepVariable::Omega1 => "omega_1",
            SweepVariable::BandwidthCap => "bandwidth_cap",
        }
    }
}

/// One design of the sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepPoint {
    /// Position in the requested values.
    pub index: usize,
    /// The swept value, rad/s.
    pub value: f64,
    /// Ω₁ of this design, rad/s.
    pub omega_1: f64,
    /// ω_c of this design, rad/s.
    pub bandwidth_cap: f64,
    /// Achieved M_s (None when no controller met the limits).
    pub ms: Option<f64>,
    /// Stein's Eq. 12c with the design's Ω₁ and Ω_a (the hardware's
    /// available bandwidth when given, else the fitted one).
    pub stein_ms: Option<f64>,
    /// The plant's rigorous floor on M_s.
    pub floor: Option<f64>,
    /// The full design report.
    pub report: Option<DesignReport>,
    /// Why no design was found (a precondition: infeasible limits).
    pub error: Option<String>,
}

/// 1 to [`MAX_SWEEP_VALUES`] positive finite values (errors name
/// `values[i]`).
pub(crate) fn validate_values(variable: SweepVariable, values: &[f64]) -> Result<()> {
    if values.is_empty() {
        return Err(Error::invalid("values", "give at least one value to sweep"));
    }
    if values.len() > MAX_SWEEP_VALUES {
        return Err(Error::invalid(
            "values",
            format!(
                "{} values requested; the limit is {MAX_SWEEP_VALUES}",
                values.len()
            ),
        ));
    }
    for (i, v) in values.iter().enumerate() {
        if !(v.is_finite() && *v > 0.0) {
            return Err(Error::invalid(
                format!("values[{i}]"),
                format!(
                    "is {v}; {} must be positive and finite (rad/s)",
                    variable.field()
                ),
            ));
        }
    }
    Ok(())
}

/// Designs `base` once per value (in order), calling `on_point` as each
/// finishes. An infeasible value gives a point with `error` set and the
/// sweep goes on; invalid input and interrupts stop it.
pub fn sweep(
    base: &DesignProblem,
    variable: SweepVariable,
    values: &[f64],
    control: &RunControl,
    mut on_point: impl FnMut(&SweepPoint),
) -> Result<Vec<SweepPoint>> {
    validate_values(variable, values)?;
    base.validate()?;
    let floor = plant_floor(&base.plant).ok().map(|f| f.ms_floor);
    let mut points = Vec::with_capacity(values.len());
    for (index, &value) in values.iter().enumerate() {
        control.check()?;
        let mut p = base.clone();
        match variable {
            SweepVariable::Omega1 => p.spec.omega_1 = value,
            SweepVariable::BandwidthCap => p.limits.bandwidth_cap = value,
        }
        let point = match design_with(&p, control) {
            Ok(r) => SweepPoint {
                index,
                value,
                omega_1: p.spec.omega_1,
                bandwidth_cap: p.limits.bandwidth_cap,
                ms: Some(r.ms),
                stein_ms: r.limit.as_ref().and_then(|l| l.stein_ms),
                floor,
                report: Some(r),
                error: None,
            },
            Err(e @ Error::Precondition { .. }) => SweepPoint {
                index,
                value,
                omega_1: p.spec.omega_1,
                bandwidth_cap: p.limits.bandwidth_cap,
                ms: None,
                stein_ms: None,
                floor,
                report: None,
                error: Some(e.to_string()),
            },
            Err(e) => return Err(e),
        };
        on_point(&point);
        points.push(point);
    }
    Ok(points)
}

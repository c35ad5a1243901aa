//! waterbed — robust flight-control loops for statically unstable aircraft,
//! and the distance of each design to the limit Bode's sensitivity integral
//! imposes.
//!
//! Modules, in dependency order (each depends only on those before it):
//! - [`numerics`]: root finding, 1-D maximisation, quadrature, special functions;
//! - [`lti`]: models, polynomials, exact frequency response;
//! - [`analysis`]: margins, peaks, closed-loop stability, Bode integral;
//! - [`limits`]: Stein's estimate, prototype and point-cloud fits, M_s floors, the distance-to-limit report;
//! - [`design`]: PI/lead/PID design minimising M_s under a bandwidth cap (SOCPs by a dense interior-point method or Clarabel, argmin outer search);
//! - [`job`]: the job contract both front ends share — job types,
//!   validation, defaults, runners;
//! - [`plot`]: SVG figures of analyses, limits and designs (plotters, pure
//!   Rust; feature `plot`);
//! - [`service`]: the gRPC service `waterbed.v1.WaterbedService` (tonic; feature
//!   `service`);
//! - [`cli`]: the `waterbed` command line (JSON in, JSON or tables out;
//!   feature `cli`).
//!
//! Conventions: negative feedback, S = 1/(1 + L), T = L/(1 + L); polynomial
//! coefficients in descending powers; frequencies in rad/s, phases in degrees,
//! delays in seconds. Equation numbers refer to Grauer, "Bounds on Robustness
//! Limitations for Unstable Aircraft Using the Bode Sensitivity Integral" (NASA).

#![warn(missing_docs)]

pub mod analysis;
#[cfg(feature = "cli")]
pub mod cli;
pub mod design;
pub mod error;
pub mod job;
pub mod limits;
pub mod lti;
pub mod numerics;
#[cfg(feature = "plot")]
pub mod plot;
#[cfg(feature = "service")]
pub mod service;

pub use error::{Error, Result};

/// The README's Rust example, compiled and run by `cargo test --doc`.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

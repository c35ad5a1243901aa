//! Linear time-invariant SISO models: polynomials, blocks (transfer function,
//! zero-pole-gain, state space, pure delay, the short-period airframe), an
//! open loop made of blocks in series, and frequency grids.
//!
//! Frequencies are in rad/s and delays in seconds throughout. Frequency
//! responses are exact: a delay is e^{−jωτ}, never a Padé approximant.

mod block;
mod discrete;
mod factored;
mod grid;
mod open_loop;
mod poly;
mod realization;
mod spec;
mod state_space;

pub use block::{Block, Delay, PitchOutput, ShortPeriod, TransferFunction, Zpk, MAX_ORDER};
pub use discrete::{
    c2d, d2c_tustin, realization_block, DiscreteBlock, DiscreteLoop, Discretization,
    MAX_DELAY_SAMPLES, SAMPLE_TIME_RANGE, SAMPLE_TIME_TOL,
};
pub(crate) use factored::Factored;
pub use grid::{
    characteristic_range, FrequencyGrid, MAX_AUTO_POINTS, MAX_GRID_POINTS, NEGLIGIBLE_GAIN,
};
pub use open_loop::{Cancellation, OpenLoop, CANCELLATION_TOL};
pub use poly::{pade_delay, Poly};
pub use realization::{realize_series, Realization};
pub use spec::{BlockSpec, C2dMethod, C2dSpec, LoopSpec, OutputSpec, ShortPeriodSpec};
pub use state_space::StateSpace;

use num_complex::Complex64;

/// The point s = jω on the imaginary axis.
#[inline]
pub fn jw(w: f64) -> Complex64 {
    Complex64::new(0.0, w)
}

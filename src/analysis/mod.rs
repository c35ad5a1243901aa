//! Loop analysis under negative feedback: S = 1/(1 + L), T = L/(1 + L).
//!
//! One file per topic, after ControlSystems.jl: [`stability`] (unstable
//! open-loop poles, closed-loop stability), [`margins`] (all gain and phase
//! crossovers and their margins), [`peaks`] (M_s, M_t and the guaranteed
//! bounds of Eq. 7), [`bode_integral`](mod@bode_integral) (Eq. 8 computed and checked), and
//! [`sensitivity`](mod@sensitivity) (S and T, Eqs. 2–4) and [`report`] (the assembled report,
//! serialisable).

pub mod bode_integral;
pub mod closed_loop;
pub mod discrete;
pub mod discrete_response;
pub mod disk;
pub mod margins;
pub mod peaks;
pub mod report;
pub mod requirements;
pub mod sensitivity;
pub mod simulate;
pub mod stability;
pub mod time_response;

pub use bode_integral::{bode_integral, BodeIntegral};
pub use discrete::analyze_discrete;
pub use disk::{disk_margins, DiskMargin, DEFAULT_DISK_SKEWS, MAX_DISK_SKEWS};
pub use margins::{crossovers, GainMargin, MarginSide, Margins, PhaseMargin};
pub use peaks::{
    guaranteed_margins, peak_disk_sensitivity, peak_sensitivity, GuaranteedMargins, Peak, Peaks,
};
pub use report::{analyze, AnalysisOptions, AnalysisReport, GridInfo};
pub use sensitivity::{
    complementary_sensitivity, ln_sensitivity, ln_sensitivity_into, ln_sensitivity_of, sensitivity,
};
pub use stability::{
    argument_principle_stability, closed_loop_stability, closed_loop_stability_on, unstable_poles,
    Stability, StabilityMethod,
};

use num_complex::Complex64;

use crate::lti::{FrequencyGrid, OpenLoop};

/// |z| as √(re² + im²): several times faster than `Complex::norm` (glibc's
/// `hypot`), which the hot loops call hundreds of times per analysis; falls
/// back to `norm` when the square overflows or underflows.
#[inline]
pub(crate) fn modulus(z: Complex64) -> f64 {
    let m2 = z.norm_sqr();
    if m2.is_finite() && m2 > 1e-300 {
        m2.sqrt()
    } else {
        z.norm()
    }
}

/// An open loop sampled on a frequency grid: the shared input of the grid
/// searches (crossover brackets, peak candidates, sign changes of ln|S|).
#[derive(Debug, Clone)]
pub struct GridResponse {
    /// Frequencies, rad/s, strictly increasing.
    pub w: Vec<f64>,
    /// L(jω) at each frequency.
    pub l: Vec<Complex64>,
}

impl GridResponse {
    /// `l` sampled on `grid`.
    pub fn new(l: &OpenLoop, grid: &FrequencyGrid) -> Self {
        let w = grid.as_slice().to_vec();
        let resp = l.response_on(&w);
        GridResponse { w, l: resp }
    }
}

//! What the frequency-domain figures sample: L(jω) of a continuous loop or
//! L(e^{jωT}) of a discrete one, ω in rad/s — one set of figures for both.

use num_complex::Complex64;

use crate::lti::{DiscreteLoop, OpenLoop};

/// A loop the sensitivity, Nyquist and Nichols figures can draw.
pub trait LoopResponse {
    /// L at ω rad/s: L(jω), or L(e^{jωT}) for a discrete loop.
    fn at(&self, w: f64) -> Complex64;

    /// L at each of `w` (rad/s).
    fn on(&self, w: &[f64]) -> Vec<Complex64> {
        w.iter().map(|&x| self.at(x)).collect()
    }

    /// A discrete loop's Nyquist frequency π/T (rad/s), where its figures
    /// end; `None` for a continuous loop.
    fn top_frequency(&self) -> Option<f64> {
        None
    }

    /// The continuous loop, for the prototype fits (Eqs. 11, 16), which a
    /// discrete loop does not get.
    fn continuous(&self) -> Option<&OpenLoop> {
        None
    }
}

impl LoopResponse for OpenLoop {
    fn at(&self, w: f64) -> Complex64 {
        self.response(w)
    }

    fn on(&self, w: &[f64]) -> Vec<Complex64> {
        self.response_on(w)
    }

    fn continuous(&self) -> Option<&OpenLoop> {
        Some(self)
    }
}

impl LoopResponse for DiscreteLoop {
    fn at(&self, w: f64) -> Complex64 {
        self.response(w)
    }

    fn top_frequency(&self) -> Option<f64> {
        Some(self.nyquist_frequency())
    }
}

/// `w` cut at the loop's top frequency (π/T, which is kept as the last
/// point); unchanged for a continuous loop.
pub(super) fn below_top(l: &dyn LoopResponse, mut w: Vec<f64>) -> Vec<f64> {
    if let Some(top) = l.top_frequency() {
        w.retain(|&x| x < top);
        w.push(top);
    }
    w
}

/// A digital design's loop on the unit circle, from its w-plane loop
/// L̃(s) = C(s)·P̃(s): the Tustin law gives exactly
/// L(e^{jωT}) = L̃(jω'), ω' = (2/T)·tan(ωT/2).
pub struct WarpedLoop<'a> {
    /// The w-plane loop.
    pub w_plane: &'a OpenLoop,
    /// Sample time T, s.
    pub dt: f64,
}

impl LoopResponse for WarpedLoop<'_> {
    fn at(&self, w: f64) -> Complex64 {
        self.w_plane
            .response(2.0 / self.dt * (w * self.dt / 2.0).tan())
    }

    fn top_frequency(&self) -> Option<f64> {
        Some(std::f64::consts::PI / self.dt)
    }
}

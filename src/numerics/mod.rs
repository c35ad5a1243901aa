//! Small, allocation-free numerical kernels used on hot paths: bracketed root
//! finding, 1-D maximisation, adaptive quadrature and the sine/cosine integrals.
//!
//! They are written here rather than taken from argmin because they run
//! thousands of times per analysis (argmin's executor and state are built for
//! outer optimisation loops, where its overhead does not matter).

pub(crate) mod balance;
mod clusters;
mod complex;
pub(crate) mod components;
pub(crate) mod conic;
pub(crate) mod dd;
mod dense_conic;
pub(crate) mod eigen;
pub(crate) mod expm;
pub mod interrupt;
pub(crate) mod log;
pub(crate) mod nelder_mead;
pub(crate) mod polyroots;
mod quadrature;
mod roots;
mod special;
pub(crate) mod trig;

pub(crate) use clusters::{refine_clusters_near_axis, MAX_REFINED_ORDER};
pub(crate) use complex::complex_div;
pub use quadrature::{
    gauss_kronrod_adaptive, gauss_kronrod_bounded, QuadratureResult, MAX_ADAPTIVE_EVALS,
};
pub(crate) use quadrature::{
    gregory, gregory_with_last_terms, kronrod15_batch, kronrod15_nodes, romberg,
};
pub(crate) use roots::brent_root_from;
pub use roots::{brent_maximize, brent_root};
pub(crate) use special::expint_imag;
pub use special::{cos_integral, sin_integral};

//! How close a loop sits to the limit Bode's sensitivity integral imposes
//! (Grauer, NASA; equation and table numbers refer to that paper).
//!
//! Bode's integral (Eq. 8) fixes the total ∫₀^∞ ln|S(jω)| dω at π Σ Re p_u,
//! so sensitivity removed at low frequency must reappear elsewhere. Stein
//! idealised |S| as straight lines (Eq. 11): rising as M_s·ω/Ω₁ up to the
//! performance bandwidth Ω₁, flat at the peak M_s up to the available
//! bandwidth Ω_a beyond which the loop cannot be shaped, then 1. The
//! integral then gives the peak directly, M_s = exp((π Σp_u + Ω₁)/Ω_a)
//! (Eq. 12c) — [`stein`]; Eq. 7 turns M_s into guaranteed gain and phase
//! margins. Ω_a comes from hardware limits or from the finished loop
//! ([`bandwidth`]), from least-squares fits of the ideal or realizable
//! prototype to a loop's |S| (Eqs. 11, 14–16; [`prototype`]), or, across a
//! flight envelope, from the mean trend and the bounding lines of the
//! (p_u, M_s) point cloud (Figs. 7, 10, Table 4; [`cloud`]). Stein's estimate
//! is an idealisation; [`floors`] adds rigorous lower bounds on M_s and M_t
//! from the plant's RHP zeros, RHP poles and delay that no controller can
//! beat. [`report`] puts it together for one loop: achieved vs Stein's M_s,
//! the Ω_a behind it, the plant's floor, and where the loop spends the
//! integral compared with Eq. 12b. [`discrete`] and [`discrete_floors`] give
//! the same on the unit circle for a discrete loop.
//!
//! Units throughout: rad/s for frequencies and pole real parts, Hz only for
//! sample rates, M_s absolute (not dB) unless a name says `db`, degrees for
//! phases, seconds for delays.

mod checks;

pub mod bandwidth;
pub mod cloud;
pub mod discrete;
pub mod discrete_floors;
pub mod floors;
pub mod prototype;
pub mod report;
pub mod stein;

pub use bandwidth::{
    effective_bandwidth, hardware_bandwidth, BandwidthCandidate, BandwidthSource,
    HardwareBandwidth, HardwareLimits, DEFAULT_SAMPLE_DIVISOR,
};
pub use cloud::{
    fit_cloud, CloudFit, CloudLine, CloudPoint, LineResiduals, MAX_CLOUD_MS, MAX_CLOUD_POINTS,
    MAX_CLOUD_P_U, ON_LINE_TOL,
};
pub use discrete::discrete_limit_report;
pub use discrete_floors::{discrete_loop_floor, discrete_plant_floor, discrete_sensitivity_floor};
pub use floors::{
    loop_floor, plant_floor, sensitivity_floor, BoundedFunction, FloorBasis, FloorBound,
    SensitivityFloor,
};
pub use prototype::{
    fit_ideal, fit_ideal_fixed_omega_1, fit_ideal_loop, fit_realizable, fit_realizable_loop,
    ideal_prototype, realizable_prototype, FitOptions, IdealFit, OmegaRange, RealizableFit,
    SensitivitySamples,
};
pub use report::{
    estimate_omega_1, limit_report, stein_estimate, Decomposition, LimitReport, Omega1Source,
    OmegaA, OmegaASource,
};
pub use stein::{
    ms_for_gain_margin_db, ms_for_phase_margin_deg, stein_max_sum_pu, stein_ms, stein_omega_1,
    stein_omega_a, stein_terms, SteinTerms,
};

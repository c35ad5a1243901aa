//! A stabilising start for the convex-concave procedure.
//!
//! Sweep: for crossover candidates ω_x log-spaced over [ω_c/100, ω_c], every
//! sign pattern of the gains and a few integral (and derivative) corner
//! ratios, the gain direction is scaled so |L(jω_x)| = 1 and then pulled
//! down until |L| ≤ 1 holds on the grid above the cap. The candidates are
//! ranked by their grid M_s bound and checked for closed-loop stability
//! (the core's check) in that order; the first stable one is the start and
//! fixes the signs of the gains for the CCP.

use super::ccp::Workspace;
use crate::analysis::unstable_poles;
use crate::error::{Error, Result};
use crate::limits::plant_floor;
use crate::lti::OpenLoop;

/// Crossover candidates of the sweep.
const N_CROSSOVER: usize = 16;
/// Integral corner ω_i/ω_x (k_i = k_p·ω_i).
const KI_RATIOS: [f64; 5] = [0.02, 0.06, 0.15, 0.4, 1.0];
/// Derivative corner k_d = k_p·g/ω_x (PID only).
const KD_RATIOS: [f64; 3] = [0.0, 0.3, 1.0];
/// Most exact stability checks spent on one sweep (grid rejections are free).
const MAX_CHECKS: u64 = 200;

/// A stable start: gains and their signs.
#[derive(Debug, Clone)]
pub(crate) struct Start {
    pub x: Vec<f64>,
    pub signs: Vec<f64>,
    /// Grid M_s bound of the start.
    pub ms: f64,
}

fn signs_of(x: &[f64]) -> Vec<f64> {
    x.iter()
        .map(|v| {
            if *v > 0.0 {
                1.0
            } else if *v < 0.0 {
                -1.0
            } else {
                0.0
            }
        })
        .collect()
}

/// The candidates of the sweep, ranked by grid M_s bound (best first):
/// for each plant of the problem, directions scaled to that plant's
/// crossover (a multi-model start must be stable with every plant; the
/// ranking and the checks are over all of them).
fn candidates(ws: &Workspace) -> Vec<(f64, Vec<f64>)> {
    let mut out = Vec::new();
    for plant in ws.problem.plants() {
        crossover_candidates(ws, plant, &mut out);
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// The sweep's candidates scaled to |L(jω_x)| = 1 with `plant`, pulled
/// under the cap on the whole grid, appended to `out` with their grid M_s.
fn crossover_candidates(ws: &Workspace, plant: &OpenLoop, out: &mut Vec<(f64, Vec<f64>)>) {
    let prob = ws.problem;
    let cap = prob.limits.bandwidth_cap;
    let n = prob.structure.n_gains();
    let bounds = prob.spec.gain_bounds.intervals(n);
    let gb = prob.spec.gain_bounds;
    let mut basis = [num_complex::Complex64::new(0.0, 0.0); 3];
    for i in 0..N_CROSSOVER {
        let wx = cap * 0.01f64.powf(1.0 - i as f64 / (N_CROSSOVER - 1) as f64);
        ws.problem.structure.basis(wx, &ws.theta, &mut basis);
        let p = plant.response(wx);
        for sp in [1.0, -1.0] {
            for si in [1.0, -1.0] {
                for &fi in &KI_RATIOS {
                    let kd_list: &[f64] = if n == 3 { &KD_RATIOS } else { &[0.0] };
                    for &g in kd_list {
                        let mut dir = vec![sp, si * fi * wx];
                        if n == 3 {
                            dir.push(sp * g / wx);
                        }
                        let l: num_complex::Complex64 =
                            dir.iter().zip(&basis).map(|(d, b)| b * p * d).sum();
                        let m = l.norm();
                        if !(m.is_finite() && m > 0.0) {
                            continue;
                        }
                        let mut x: Vec<f64> = dir
                            .iter()
                            .zip(&bounds)
                            .map(|(d, &(lo, hi))| (d / m).clamp(lo, hi))
                            .collect();
                        // A schedule starts from the constant law.
                        let e = ws.eval(&ws.embed(&x));
                        if e.cap_excess > 0.0 {
                            let s = 1.0 / (1.0 + e.cap_excess) * (1.0 - 1e-9);
                            x.iter_mut().for_each(|v| *v *= s);
                        }
                        let z = ws.embed(&x);
                        let e = ws.eval(&z);
                        if e.j.is_finite() && e.cap_excess <= 1e-9 && gb.contains(&x, 0.0) {
                            out.push((e.j, z));
                        }
                    }
                }
            }
        }
    }
}

/// Finds a stable start at the workspace's θ, or explains why none exists.
/// With `max_ki`, a start must also meet M_s ≤ ms_max (otherwise the
/// min-M_s CCP is run first by the caller).
pub(crate) fn find_start(ws: &mut Workspace) -> Result<Start> {
    let cands = candidates(ws);
    let checks0 = ws.counters.stability_checks;
    for (j, x) in cands {
        if ws.counters.stability_checks - checks0 >= MAX_CHECKS {
            break;
        }
        ws.control.check()?;
        if ws.is_stable(&x) {
            return Ok(Start {
                // The constant law's first n coefficients are its gains.
                signs: signs_of(&x[..ws.n_gains]),
                x,
                ms: j,
            });
        }
    }
    Err(no_start_error(ws))
}

/// The infeasibility error: which structure, which cap, the unstable poles
/// and the plant's rigorous floor.
pub(crate) fn no_start_error(ws: &Workspace) -> Error {
    let prob = ws.problem;
    if ws.counters.undecided_checks >= super::ccp::MAX_UNDECIDED_CHECKS {
        return Error::precondition(
            "plant",
            format!(
                "the core analysis could not decide the closed-loop stability of {} candidate \
                 loops with this plant (its response spans more than the stability sweep \
                 resolves); rescale the model",
                ws.counters.undecided_checks
            ),
        );
    }
    let cap = prob.limits.bandwidth_cap;
    // A multi-model design is as hard as its plant with the fastest
    // unstable pole: that plant's pole and floor explain the refusal.
    let fastest = |plant: &OpenLoop| {
        unstable_poles(plant)
            .iter()
            .map(|p| p.norm())
            .fold(0.0, f64::max)
    };
    let hardest = (0..prob.plant_count())
        .max_by(|&a, &b| fastest(prob.plant_at(a)).total_cmp(&fastest(prob.plant_at(b))))
        .unwrap_or(0);
    let plant = prob.plant_at(hardest);
    let which = if prob.plant_count() > 1 {
        format!(" of {}", prob.plant_field(hardest))
    } else {
        String::new()
    };
    let mut poles = unstable_poles(plant);
    poles.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
    let pole_text = match poles.first() {
        Some(p) => format!(
            "the unstable pole{which} at {:.3} rad/s needs a crossover near or above it (Skogestad & \
             Postlethwaite's rule of thumb ω_c > 2p ≈ {:.3} rad/s)",
            p.norm(),
            2.0 * p.norm()
        ),
        None => "the plant has no unstable pole, so the obstacle is the plant's phase lag (delay, \
                 RHP zeros) at the frequencies below the cap"
            .to_string(),
    };
    let floor = match plant_floor(plant) {
        Ok(f) => format!(
            "; the plant{which}'s rigorous floor is M_s ≥ {:.4} ({}), M_t ≥ {:.4}",
            f.ms_floor, f.ms_theorem, f.mt_floor
        ),
        Err(e) => format!("; the plant floor could not be computed: {e}"),
    };
    let modes = if prob.limits.structural_modes.is_empty() {
        String::new()
    } else {
        let list: Vec<String> = prob
            .limits
            .structural_modes
            .iter()
            .map(|m| format!("{} dB at {} rad/s", m.max_gain_db, m.freq))
            .collect();
        format!(
            " and meets the structural-mode bounds ({})",
            list.join(", ")
        )
    };
    let gb = prob.spec.gain_bounds;
    if gb.any() {
        return Error::precondition(
            "design.controller.gain_bounds",
            format!(
                "no stabilizing {} controller with gains within the bounds ({}) keeps |L| ≤ 1 above {cap} rad/s{modes}: the bounds may exclude every stabilising controller; {pole_text}{floor}",
                prob.structure.name(),
                gb.describe()
            ),
        );
    }
    Error::precondition(
        "limits.bandwidth_cap",
        format!(
            "no stabilizing {} controller keeps |L| ≤ 1 above {cap} rad/s{modes}: {pole_text}{floor}",
            prob.structure.name()
        ),
    )
}

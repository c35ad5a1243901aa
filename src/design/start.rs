//! A stabilising start for the convex-concave procedure.
//!
//! Sweep: for crossover candidates ω_x log-spaced over [ω_c/100, ω_c], every
//! sign pattern of the gains and a few integral (and derivative) corner
//! ratios, the gain direction is scaled so |L(jω_x)| = 1 and then pulled
//! down until |L| ≤ 1 holds on the grid above the cap. The candidates the
//! grid's winding count finds stable are ranked by their grid M_s bound and
//! checked for closed-loop stability (the core's check) in that order; the
//! first stable one is the start and fixes the signs of the gains for the
//! CCP.

use super::ccp::Workspace;
use super::parity::RealAxisParity;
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
    /// Whether the core's exact check found it stable (otherwise only the
    /// grid's count did).
    pub proven: bool,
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

/// The candidates of the sweep, in sweep order: directions scaled to the
/// crossover of each of the [`scaling_plants`] (a multi-model start must be
/// stable with every plant; the ranking and the checks are over all of
/// them), pulled under the cap, within the gain bounds.
fn candidates(ws: &Workspace) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    for i in scaling_plants(ws) {
        crossover_candidates(ws, i, &mut out);
    }
    scheduled_candidates(ws, &mut out);
    out
}

/// The candidates the grid's count finds stable, ranked by grid M_s bound
/// (best first; sweep order on ties), those with a finite bound under the
/// cap. Screening before ranking spares the bound of the many candidates
/// the count rejects; the ranking of the rest is that of all candidates.
/// The real-axis parity test ([`RealAxisParity`]) first drops, at the cost
/// of a sign, the integral gains of the sign that cannot stabilise.
fn ranked_candidates(ws: &mut Workspace) -> Result<Vec<(f64, Vec<f64>)>> {
    let mut ranked = Vec::new();
    let parity = RealAxisParity::of(ws);
    for z in candidates(ws) {
        ws.control.check()?;
        if z.iter().any(|v| !v.is_finite()) || !parity.allows(ws, &z) || !ws.grid_says_stable(&z) {
            ws.counters.grid_rejections += 1;
            continue;
        }
        let e = ws.eval(&z);
        if e.j.is_finite() && e.cap_excess <= 1e-9 {
            ranked.push((e.j, z));
        }
    }
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(ranked)
}

/// A gain schedule's own candidates: for each crossover, sign pattern and
/// integral corner, every case's gains scaled to its own crossover
/// (|L_i(jω_x)| = 1), the table fitted to them by least squares, pulled
/// under the cap; kept when the law keeps the signs at every case. A law
/// spanning slow and fast cases rarely has a constant stable start.
fn scheduled_candidates(ws: &Workspace, out: &mut Vec<Vec<f64>>) {
    let Some(fit) = LawFit::new(ws) else {
        return;
    };
    let prob = ws.problem;
    let cap = prob.limits.bandwidth_cap;
    let n = ws.n_gains;
    let mut basis = [num_complex::Complex64::new(0.0, 0.0); 3];
    for i in 0..N_CROSSOVER {
        let wx = cap * 0.01f64.powf(1.0 - i as f64 / (N_CROSSOVER - 1) as f64);
        // Each plant's basis times its response (its own lead when the
        // leads are fixed per plant).
        let rows: Vec<[num_complex::Complex64; 3]> = prob
            .plants()
            .enumerate()
            .map(|(i, plant)| {
                prob.structure.basis(wx, ws.theta_of(i), &mut basis);
                let p = plant.response(wx);
                basis.map(|b| b * p)
            })
            .collect();
        for dir in directions(n, wx) {
            let targets: Option<Vec<Vec<f64>>> = rows
                .iter()
                .map(|bp| {
                    let l: num_complex::Complex64 = dir.iter().zip(bp).map(|(d, b)| b * d).sum();
                    let m = l.norm();
                    (m.is_finite() && m > 0.0).then(|| dir.iter().map(|d| d / m).collect())
                })
                .collect();
            let Some(mut z) = targets.and_then(|t| fit.solve(&t)) else {
                continue;
            };
            let excess = ws.cap_excess(&z);
            if excess > 0.0 {
                let s = 1.0 / (1.0 + excess) * (1.0 - 1e-9);
                z.iter_mut().for_each(|v| *v *= s);
            }
            let keeps_signs = (0..prob.plant_count()).all(|p| {
                ws.gains_of(p, &z)
                    .iter()
                    .zip(&dir)
                    .all(|(g, d)| *d == 0.0 || g * d > 0.0)
            });
            if keeps_signs && ws.gains_within_bounds(&z, 0.0) {
                out.push(z);
            }
        }
    }
}

/// The sweep's gain directions at crossover ω_x: both signs of k_p and k_i,
/// every integral corner (and derivative corner for `pid`).
fn directions(n: usize, wx: f64) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    for sp in [1.0, -1.0] {
        for si in [1.0, -1.0] {
            for &fi in &KI_RATIOS {
                let kd_list: &[f64] = if n == 3 { &KD_RATIOS } else { &[0.0] };
                for &g in kd_list {
                    let mut dir = vec![sp, si * fi * wx];
                    if n == 3 {
                        dir.push(sp * g / wx);
                    }
                    out.push(dir);
                }
            }
        }
    }
    out
}

/// Least squares of a schedule's table to per-case gains: min Σ_i ‖x(σ_i)
/// − t_i‖², the normal equations (Σ φ_i φ_iᵀ) c_g = Σ φ_i t_ig per gain g,
/// factored once.
struct LawFit<'w> {
    ws: &'w Workspace<'w>,
    chol: nalgebra::linalg::Cholesky<f64, nalgebra::Dyn>,
}

impl<'w> LawFit<'w> {
    /// The fit of `ws`'s schedule (`None` without one, or for a
    /// one-term law: a constant law's candidates are the plain sweep's, so
    /// degree 0 is the multi-model design exactly).
    fn new(ws: &'w Workspace<'w>) -> Option<Self> {
        ws.problem.schedule.as_ref()?;
        let nb = ws.phi.first()?.len();
        if nb < 2 {
            return None;
        }
        let mut a = nalgebra::DMatrix::<f64>::zeros(nb, nb);
        for phi in &ws.phi {
            let f = nalgebra::DVector::from_column_slice(phi);
            a += &f * f.transpose();
        }
        // A relative ridge keeps an undetermined term at zero instead of
        // failing the factorisation.
        let ridge = 1e-10 * a.trace().max(1e-300);
        for k in 0..nb {
            a[(k, k)] += ridge;
        }
        Some(LawFit {
            ws,
            chol: a.cholesky()?,
        })
    }

    /// The coefficients z (z_{j·n + g}) fitting per-case gains `targets`.
    fn solve(&self, targets: &[Vec<f64>]) -> Option<Vec<f64>> {
        let n = self.ws.n_gains;
        let nb = self.ws.phi.first()?.len();
        let mut z = vec![0.0; nb * n];
        for g in 0..n {
            let mut b = nalgebra::DVector::<f64>::zeros(nb);
            for (phi, t) in self.ws.phi.iter().zip(targets) {
                for (j, f) in phi.iter().enumerate() {
                    b[j] += f * t[g];
                }
            }
            let c = self.chol.solve(&b);
            for j in 0..nb {
                z[j * n + g] = c[j];
            }
        }
        z.iter().all(|v| v.is_finite()).then_some(z)
    }
}

/// Most plants whose crossovers scale the start candidates: each costs a
/// grid evaluation over every plant per candidate.
const MAX_SCALING_PLANTS: usize = 4;

/// The plants the candidates are scaled for: all of a small model set;
/// of a large one the first, the last and those with the slowest and the
/// fastest unstable pole (the extremes of the envelope a common gain must
/// bridge).
fn scaling_plants(ws: &Workspace) -> Vec<usize> {
    let n = ws.problem.plant_count();
    if n <= MAX_SCALING_PLANTS {
        return (0..n).collect();
    }
    let pole = |i: usize| {
        unstable_poles(ws.problem.plant_at(i))
            .iter()
            .map(|p| p.norm())
            .fold(0.0, f64::max)
    };
    let poles: Vec<f64> = (0..n).map(pole).collect();
    let slowest = (0..n)
        .min_by(|&a, &b| poles[a].total_cmp(&poles[b]))
        .unwrap_or(0);
    let fastest = (0..n)
        .max_by(|&a, &b| poles[a].total_cmp(&poles[b]))
        .unwrap_or(0);
    let mut out = vec![0, n - 1, slowest, fastest];
    out.sort_unstable();
    out.dedup();
    out
}

/// The sweep's candidates scaled to |L(jω_x)| = 1 with plant `index`,
/// pulled under the cap on the whole grid, appended to `out` with their
/// grid M_s.
fn crossover_candidates(ws: &Workspace, index: usize, out: &mut Vec<Vec<f64>>) {
    let plant = ws.problem.plant_at(index);
    let prob = ws.problem;
    let cap = prob.limits.bandwidth_cap;
    let n = prob.structure.n_gains();
    let bounds = prob.spec.gain_bounds.intervals(n);
    let gb = prob.spec.gain_bounds;
    let mut basis = [num_complex::Complex64::new(0.0, 0.0); 3];
    for i in 0..N_CROSSOVER {
        let wx = cap * 0.01f64.powf(1.0 - i as f64 / (N_CROSSOVER - 1) as f64);
        ws.problem
            .structure
            .basis(wx, ws.theta_of(index), &mut basis);
        let p = plant.response(wx);
        for dir in directions(n, wx) {
            let l: num_complex::Complex64 = dir.iter().zip(&basis).map(|(d, b)| b * p * d).sum();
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
            let excess = ws.cap_excess(&ws.embed(&x));
            if excess > 0.0 {
                let s = 1.0 / (1.0 + excess) * (1.0 - 1e-9);
                x.iter_mut().for_each(|v| *v *= s);
            }
            if gb.contains(&x, 0.0) {
                out.push(ws.embed(&x));
            }
        }
    }
}

/// Finds a stable start at the workspace's θ, or explains why none exists.
/// With `max_ki`, a start must also meet M_s ≤ ms_max (otherwise the
/// min-M_s CCP is run first by the caller).
pub(crate) fn find_start(ws: &mut Workspace) -> Result<Start> {
    let cands = ranked_candidates(ws)?;
    let checks0 = ws.counters.stability_checks;
    for (j, x) in cands {
        if ws.counters.stability_checks - checks0 >= MAX_CHECKS {
            break;
        }
        ws.control.check()?;
        if ws.is_stable_exactly(&x) {
            return Ok(Start {
                // Every case's gains have the signs of the first's (a
                // scheduled candidate is kept only then).
                signs: signs_of(&ws.gains_of(0, &x)),
                x,
                ms: j,
                proven: true,
            });
        }
    }
    Err(no_start_error(ws))
}

/// A multi-model design is as hard as its plant with the fastest unstable
/// pole: that plant's pole and floor explain a refusal. The plant and, for
/// several, " of plants[i]" for the messages.
fn hardest_plant<'p>(ws: &Workspace<'p>) -> (&'p OpenLoop, String) {
    let prob = ws.problem;
    let fastest = |plant: &OpenLoop| {
        unstable_poles(plant)
            .iter()
            .map(|p| p.norm())
            .fold(0.0, f64::max)
    };
    let hardest = (0..prob.plant_count())
        .max_by(|&a, &b| fastest(prob.plant_at(a)).total_cmp(&fastest(prob.plant_at(b))))
        .unwrap_or(0);
    let which = if prob.plant_count() > 1 {
        format!(" of {}", prob.plant_field(hardest))
    } else {
        String::new()
    };
    (prob.plant_at(hardest), which)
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
    let (plant, which) = hardest_plant(ws);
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

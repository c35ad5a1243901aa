//! `waterbed::design`: the X-29-class PI + second-order lead design
//! (target < 50 ms), beside a baseline — plain Nelder–Mead over all four
//! parameters (ln z, ln p/z, k_p, k_i) on the grid M_s with penalty
//! constraints (cap violation, instability) — whose iterations, time and
//! final M_s are printed once so the convergence can be compared.

use std::cell::RefCell;
use std::hint::black_box;
use std::time::Instant;

use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;
use criterion::{criterion_group, criterion_main, Criterion};
use waterbed::analysis::{analyze, AnalysisOptions};
use waterbed::design::evaluator::GridEvaluator;
use waterbed::design::{
    design, DesignLimits, DesignProblem, DesignSpec, GainBounds, Objective, OptimizerOptions,
    Structure,
};
use waterbed::job::{demo_airframe, eq13_actuator, DEMO_CONTROLLER};
use waterbed::limits::HardwareLimits;
use waterbed::lti::{BlockSpec, LoopSpec};

const CAP: f64 = 5.0;
const OMEGA_1: f64 = 1.0;

/// X-29-class plant: Eq. 13 actuator, Eq. 9 airframe, 50 rad/s gyro lag, 25 ms delay.
fn problem() -> DesignProblem {
    let plant = LoopSpec {
        blocks: vec![
            eq13_actuator(),
            BlockSpec::ShortPeriod(demo_airframe()),
            BlockSpec::Tf {
                num: vec![1.0],
                den: vec![0.02, 1.0],
            },
            BlockSpec::Delay(0.025),
        ],
    }
    .to_open_loop("plant")
    .expect("valid plant");
    DesignProblem {
        plant,
        other_plants: Vec::new(),
        schedule: None,
        leads: None,
        structure: Structure::PiLead {
            order: 2,
            z_min: 0.5,
            z_max: 30.0,
            r_max: 20.0,
        },
        limits: DesignLimits {
            bandwidth_cap: CAP,
            structural_modes: Vec::new(),
            hardware: HardwareLimits {
                actuator_bandwidth: Some(20.2),
                structural_mode: Some(70.0),
                sample_rate_hz: Some(40.0),
                ..HardwareLimits::default()
            },
            w_plane_sample_time: None,
        },
        spec: DesignSpec {
            objective: Objective::MinMs,
            omega_1: OMEGA_1,
            ms_max: None,
            mt_max: None,
            gain_bounds: GainBounds::default(),
        },
        options: OptimizerOptions::default(),
    }
}

/// Penalised grid cost of all four parameters on the design's own grid.
struct Baseline<'a> {
    ws: RefCell<GridEvaluator<'a>>,
    evals: RefCell<u64>,
}

impl CostFunction for &Baseline<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, y: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        *self.evals.borrow_mut() += 1;
        let (lz, lr) = (y[0], y[1]);
        if !(0.5f64.ln()..=30f64.ln()).contains(&lz) || !(1e-3..=20f64.ln()).contains(&lr) {
            return Ok(1e6);
        }
        let z = lz.exp();
        let mut ws = self.ws.borrow_mut();
        ws.set_lead(&[z, z * lr.exp()]);
        let x = [y[2], y[3]];
        let e = ws.eval(&x);
        if !ws.is_stable(&x) {
            return Ok(1e6);
        }
        Ok(e.j + 1e3 * e.cap_excess.max(0.0))
    }
}

/// Runs the baseline from the hand-tuned demo controller (scaled onto the
/// cap); returns (iterations, cost evaluations, seconds, grid M_s, analysed M_s).
fn baseline(p: &DesignProblem) -> (u64, u64, f64, f64, f64) {
    let t = Instant::now();
    let (kp, ki, z, pole) = DEMO_CONTROLLER;
    let mut ws = GridEvaluator::new(p);
    ws.set_lead(&[z, pole]);
    let e = ws.eval(&[kp, ki]);
    let s = 1.0 / (1.0 + e.cap_excess.max(0.0)) * (1.0 - 1e-9);
    let y0 = vec![z.ln(), (pole / z).ln(), kp * s, ki * s];
    let mut simplex = vec![y0.clone()];
    for i in 0..4 {
        let mut v = y0.clone();
        v[i] += if i < 2 { 0.3 } else { 0.2 * y0[i] };
        simplex.push(v);
    }
    let b = Baseline {
        ws: RefCell::new(ws),
        evals: RefCell::new(0),
    };
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(1e-9)
        .expect("simplex");
    let res = Executor::new(&b, solver)
        .configure(|s| s.max_iters(5000))
        .run()
        .expect("baseline runs");
    let secs = t.elapsed().as_secs_f64();
    let st = res.state();
    let y = st.get_best_param().cloned().unwrap_or(y0);
    let mut ws = b.ws.borrow_mut();
    let zz = y[0].exp();
    ws.set_lead(&[zz, zz * y[1].exp()]);
    let l = ws.open_loop(&[y[2], y[3]]).expect("loop");
    let ms = analyze(&l, &AnalysisOptions::default())
        .map(|a| a.ms)
        .unwrap_or(f64::NAN);
    let evals = *b.evals.borrow();
    (st.get_iter(), evals, secs, st.get_best_cost(), ms)
}

fn bench_design(c: &mut Criterion) {
    let p = problem();
    let r = design(&p).expect("design succeeds");
    println!(
        "design (CCP + Nelder–Mead over θ): M_s {:.6} at {:?} rad/s, {:?}, {:.2} ms (single run; {:.2} ms in Clarabel, {:.2} ms in stability checks), totals {:?}",
        r.ms, r.ms_freq, r.controller, r.elapsed_ms, r.socp_ms, r.stability_ms, r.totals
    );
    println!(
        "  search done at {:.2} ms, then verification, analysis and limit report",
        r.trace.last().map_or(0.0, |t| t.elapsed_us as f64 * 1e-3)
    );
    let (it, ev, secs, grid_ms, ms) = baseline(&p);
    println!(
        "baseline (plain Nelder–Mead on 4 parameters, penalties): {it} iterations, {ev} cost evaluations, {:.1} ms, grid cost {grid_ms:.6}, analysed M_s {ms:.6}",
        secs * 1e3
    );
    c.bench_function("design_x29_pi_lead2", |b| {
        b.iter(|| design(black_box(&p)).expect("design succeeds"))
    });
    c.bench_function("baseline_nelder_mead_x29_pi_lead2", |b| {
        b.iter(|| baseline(black_box(&p)))
    });
}

criterion_group!(benches, bench_design);
criterion_main!(benches);

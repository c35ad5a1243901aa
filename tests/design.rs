//! Design optimizer (issue 4): the examples of the issue, every design
//! independently re-verified, brute-force references, infeasible specs.
//!
//! The dense brute-force references are ignored by default because they scan a
//! 30 × 12 θ grid × a 4 × 40 × 40 gain grid, each θ polished by the CCP —
//! about two minutes per case in release, far too slow for `cargo test`.
//! Run them with `cargo test --release --test design -- --ignored`. A coarse
//! θ grid (8 × 4) runs by default.

mod common;

use common::{brute_force, controller_block, lead_grid};
use num_complex::Complex64;
use serde_json::json;
use waterbed::analysis::{analyze, closed_loop_stability, AnalysisOptions};
use waterbed::design::evaluator::GridEvaluator;
use waterbed::design::{DesignReport, StructureKind};
use waterbed::job::{demo_airframe, eq13_actuator};
use waterbed::job::{run_design, DesignJob};
use waterbed::lti::{BlockSpec, LoopSpec, OpenLoop, Poly, ShortPeriodSpec};

fn x29_plant() -> LoopSpec {
    plant_with(demo_airframe())
}

/// Airframe (Eq. 9), Eq. 13 actuator, 50 rad/s gyro lag, 25 ms delay.
fn plant_with(airframe: ShortPeriodSpec) -> LoopSpec {
    LoopSpec {
        blocks: vec![
            eq13_actuator(),
            BlockSpec::ShortPeriod(airframe),
            BlockSpec::Tf {
                num: vec![1.0],
                den: vec![0.02, 1.0],
            },
            BlockSpec::Delay(0.025),
        ],
    }
}

/// CCV-fighter class: M_α = 43.55 1/s² puts the unstable pole at 5.5 rad/s.
fn ccv_plant() -> LoopSpec {
    plant_with(ShortPeriodSpec {
        m_alpha: 43.55,
        ..demo_airframe()
    })
}

/// Skogestad & Postlethwaite, Example 2.5: 4/((s − 1)(0.02 s + 1)²).
fn sp25_plant() -> LoopSpec {
    let den = Poly::new(&[1.0, -1.0])
        .mul(&Poly::new(&[0.02, 1.0]))
        .mul(&Poly::new(&[0.02, 1.0]));
    LoopSpec {
        blocks: vec![BlockSpec::Tf {
            num: vec![4.0],
            den: den.coeffs().to_vec(),
        }],
    }
}

/// A stable delayed process: e^{−0.5 s}/(s + 1)².
fn delayed_process() -> LoopSpec {
    LoopSpec {
        blocks: vec![
            BlockSpec::Tf {
                num: vec![1.0],
                den: vec![1.0, 2.0, 1.0],
            },
            BlockSpec::Delay(0.5),
        ],
    }
}

fn job(plant: &LoopSpec, limits: serde_json::Value, design: serde_json::Value) -> DesignJob {
    let v = json!({"plant": plant, "limits": limits, "design": design});
    serde_json::from_value(v).expect("valid job")
}

fn x29_job(structure: &str, cap: f64) -> DesignJob {
    job(
        &x29_plant(),
        json!({"bandwidth_cap": cap, "actuator_bandwidth": 20.2, "structural_mode": 70.0, "sample_rate_hz": 40.0}),
        json!({"controller": {"structure": structure, "lead_zero": [0.5, 30.0], "lead_ratio_max": 20.0},
               "omega_1": 1.0}),
    )
}

fn run(j: &DesignJob) -> DesignReport {
    run_design(j)
        .map_err(|e| e.to_string())
        .expect("design succeeds")
}

/// Independent re-verification of a min-M_s (or max-k_i) design.
fn check(r: &DesignReport, plant: &LoopSpec, cap: f64, omega_1: f64, ms_max: Option<f64>) {
    assert!(r.constraints.verified, "{}", r.reason);
    let mut blocks = vec![controller_block(r)];
    blocks.extend(plant.blocks.iter().cloned());
    let l = LoopSpec { blocks }.to_open_loop("check").unwrap();
    let st = closed_loop_stability(&l).unwrap();
    assert!(st.stable, "closed loop unstable: {st:?}");
    let a = analyze(&l, &AnalysisOptions::default()).unwrap();
    assert!(
        (a.ms - r.ms).abs() <= 1e-6 * a.ms,
        "reported M_s {} vs analyze {}",
        r.ms,
        a.ms
    );
    // The Stein-line bound equals the peak (both constraints bind).
    let bound = r.constraints.ms_bound;
    match ms_max {
        None => assert!(
            bound <= r.ms * (1.0 + 1e-6),
            "bound {bound} vs M_s {}",
            r.ms
        ),
        Some(m) => assert!(bound <= m * (1.0 + 1e-6), "bound {bound} vs ms_max {m}"),
    }
    let n = 40_000;
    let (lo, hi) = (1e-3f64, 1e4f64);
    for i in 0..n {
        let w = lo * (hi / lo).powf(i as f64 / (n - 1) as f64);
        let lw: Complex64 = l.response(w);
        let s = 1.0 / (lw + 1.0).norm();
        if w >= cap {
            assert!(
                lw.norm() <= 1.0 + 1e-6,
                "|L({w})| = {} above the cap",
                lw.norm()
            );
        }
        if w <= omega_1 {
            assert!(
                s <= bound * w / omega_1 * (1.0 + 1e-6),
                "|S({w})| = {s} above the Stein line"
            );
        }
        assert!(s <= bound * (1.0 + 1e-6));
    }
    assert!(r.elapsed_ms.is_finite() && r.ms.is_finite());
    let text = serde_json::to_string(r).unwrap();
    assert!(!text.contains("NaN") && !text.contains("null,\"ms\""));
}

#[test]
fn x29_pi_lead2() {
    let j = x29_job("pi_lead2", 5.0);
    let r = run(&j);
    check(&r, &x29_plant(), 5.0, 1.0, None);
    assert!(r.converged, "{}", r.reason);
    assert_eq!(r.controller.structure, StructureKind::PiLead2);
    // The cap binds: |L(jω_c)| = 1.
    assert!((r.constraints.max_gain_above_cap - 1.0).abs() < 1e-6);
    assert!(r.limit.is_some());
    assert!(!r.trace.is_empty() && r.totals.socp_solves > 0);
    // Better than the hand-tuned demo controller (M_s ≈ 1.76).
    assert!(r.ms < 1.76, "{}", r.ms);
    eprintln!(
        "x29 pi_lead2: M_s {:.6} at {:?}, {:?}, {:?}, {:.1} ms",
        r.ms, r.ms_freq, r.controller, r.totals, r.elapsed_ms
    );
}

#[test]
fn x29_pi_lead_and_pi_and_pid() {
    let mut results = Vec::new();
    for s in ["pi_lead", "pi", "pid"] {
        let mut j = x29_job(s, 5.0);
        if s != "pi_lead" {
            j.design.controller.lead_zero = None;
            j.design.controller.lead_ratio_max = None;
        }
        let r = run(&j);
        check(&r, &x29_plant(), 5.0, 1.0, None);
        results.push(r.ms);
    }
    // A lead can only help: pi_lead is no worse than pi.
    assert!(results[0] <= results[1] * (1.0 + 1e-6), "{results:?}");
}

#[test]
fn ccv_fighter_pi_lead2() {
    let plant = ccv_plant();
    let j = job(
        &plant,
        json!({"bandwidth_cap": 12.0, "actuator_bandwidth": 20.2}),
        json!({"controller": {"structure": "pi_lead2", "lead_zero": [1.0, 40.0]}, "omega_1": 1.5}),
    );
    let r = run(&j);
    check(&r, &plant, 12.0, 1.5, None);
    let pu = r.analysis.sum_unstable_real;
    assert!((pu - 5.5).abs() < 0.01, "{pu}");
}

#[test]
fn skogestad_example_2_5_pi() {
    let plant = sp25_plant();
    let j = job(
        &plant,
        json!({"bandwidth_cap": 20.0}),
        json!({"controller": {"structure": "pi"}, "omega_1": 1.0}),
    );
    let r = run(&j);
    check(&r, &plant, 20.0, 1.0, None);
    let reference = brute_force(&j, &[vec![]], 60);
    eprintln!("S&P 2.5 pi: design {} reference {}", r.ms, reference);
    assert!(
        r.ms <= reference * 1.005,
        "design {} vs brute force {reference}",
        r.ms
    );
}

/// `max_ki` on an unstable plant, 20/((s − 2)(s + 20)), at M_s bounds where
/// the continuous peak first lands between the grid points: the design must
/// still meet its bound (verified, M_s ≤ ms_max to the verification
/// tolerance) at every bound, never return a loop above it.
#[test]
fn max_ki_meets_its_ms_bound_on_an_unstable_plant() {
    let plant: LoopSpec = serde_json::from_value(
        json!({"blocks": [{"tf": {"num": [20.0], "den": [1.0, 18.0, -40.0]}}]}),
    )
    .expect("plant");
    let mut last_ki = 0.0;
    for ms_max in [1.4, 1.6, 2.0, 2.5] {
        let j = job(
            &plant,
            json!({"bandwidth_cap": 20.0}),
            json!({"controller": {"structure": "pi"}, "objective": "max_ki", "ms_max": ms_max, "omega_1": 1.0}),
        );
        let r = run(&j);
        check(&r, &plant, 20.0, 1.0, Some(ms_max));
        assert!(
            r.ms <= ms_max * (1.0 + 1e-6),
            "ms_max {ms_max}: M_s {}",
            r.ms
        );
        // A looser bound allows at least as much integral gain.
        assert!(
            r.controller.ki >= last_ki * (1.0 - 1e-6),
            "ms_max {ms_max}: k_i {}",
            r.controller.ki
        );
        last_ki = r.controller.ki;
    }
}

/// `max_ki` where the search's best gains already break ms_max on the
/// verification grid and the min-M_s polish from them makes no step (found
/// by the design fuzzer): the design restarts from a stable start and still
/// returns gains that meet the bound, verified.
#[test]
fn max_ki_recovers_when_the_search_result_breaks_the_bound() {
    let plant: LoopSpec = serde_json::from_value(json!({"blocks": [
        {"tf": {"num": [20.2], "den": [1.0, 20.2]}},
        {"short_period": {"z_alpha": -1.2, "m_alpha": 18.0, "m_q": -1.0, "z_delta": -0.15, "m_delta": 25.0}}]}))
    .expect("plant");
    let ms_max = 2.0446684091434446;
    let j = job(
        &plant,
        json!({"bandwidth_cap": 7.310772991808204}),
        json!({"controller": {"structure": "pi"}, "omega_1": 3.8746265020507296,
               "optimizer": {"max_iters": 1, "multistart": 1}, "mt_max": 1e7,
               "objective": "max_ki", "ms_max": ms_max}),
    );
    let r = run(&j);
    check(
        &r,
        &plant,
        7.310772991808204,
        3.8746265020507296,
        Some(ms_max),
    );
    assert!(r.ms <= ms_max * (1.0 + 1e-6), "M_s {}", r.ms);
}

#[test]
fn delayed_process_max_ki() {
    let plant = delayed_process();
    let j = job(
        &plant,
        json!({"bandwidth_cap": 3.0}),
        json!({"controller": {"structure": "pi"}, "objective": "max_ki", "ms_max": 1.4, "omega_1": 0.05}),
    );
    let r = run(&j);
    check(&r, &plant, 3.0, 0.05, Some(1.4));
    assert!(r.ms <= 1.4 * (1.0 + 1e-6));
    // Brute force over the gain grid: the largest k_i with M_s ≤ 1.4 (grid).
    let prob = j.to_problem().unwrap();
    let ws = GridEvaluator::new(&prob);
    let mut best_ki = 0.0f64;
    for a in 0..=400 {
        let kp = 0.01 + a as f64 * (1.5 / 400.0);
        for b in 0..=400 {
            let ki = 0.005 + b as f64 * (1.0 / 400.0);
            let e = ws.eval(&[kp, ki]);
            if e.j <= 1.4 && e.cap_excess <= 0.0 && ki > best_ki {
                best_ki = ki;
            }
        }
    }
    eprintln!(
        "max_ki: design k_i {} (k_p {}), grid reference {best_ki}",
        r.controller.ki, r.controller.kp
    );
    assert!(
        r.controller.ki >= best_ki * 0.995,
        "{} vs {best_ki}",
        r.controller.ki
    );
}

/// Brute force for the lead structures: a log z × log p/z θ grid, gains
/// from the dense grid, each polished by the CCP (`common::brute_force`).
fn brute_force_lead(j: &DesignJob, nz: usize, nr: usize, n: usize) -> f64 {
    brute_force(j, &lead_grid(j, nz, nr), n)
}

#[test]
fn x29_pi_lead2_near_brute_force_coarse() {
    // A coarse θ grid (fast enough for the default test run): the design
    // must be no worse than the best grid point polished by the CCP.
    let j = x29_job("pi_lead2", 5.0);
    let r = run(&j);
    let reference = brute_force_lead(&j, 8, 4, 30);
    eprintln!("x29 pi_lead2: design {} coarse reference {reference}", r.ms);
    assert!(
        r.ms <= reference * 1.005,
        "design {} vs reference {reference}",
        r.ms
    );
}

#[test]
#[ignore = "dense θ × gain brute force, ~2 min per case in release: cargo test --release --test design -- --ignored"]
fn brute_force_references_dense() {
    let cases: Vec<(DesignJob, LoopSpec)> = vec![
        (x29_job("pi_lead2", 5.0), x29_plant()),
        (x29_job("pi_lead", 5.0), x29_plant()),
        (
            job(
                &ccv_plant(),
                json!({"bandwidth_cap": 12.0}),
                json!({"controller": {"structure": "pi_lead2", "lead_zero": [1.0, 40.0]}, "omega_1": 1.5}),
            ),
            ccv_plant(),
        ),
    ];
    for (j, _) in &cases {
        let r = run(j);
        let reference = brute_force_lead(j, 30, 12, 40);
        eprintln!(
            "{:?}: design {} dense reference {reference}",
            j.design.controller.structure, r.ms
        );
        assert!(
            r.ms <= reference * 1.005,
            "design {} vs reference {reference}",
            r.ms
        );
    }
}

#[test]
fn deterministic() {
    let j = x29_job("pi_lead2", 5.0);
    let a = run(&j);
    let b = run(&j);
    assert_eq!(a.controller, b.controller);
    assert_eq!(a.ms, b.ms);
    assert_eq!(a.totals, b.totals);
}

#[test]
fn mt_bound_is_met() {
    // With the cap at 12 rad/s the unconstrained optimum has M_t ≈ 2.24.
    let mut j = x29_job("pi_lead2", 12.0);
    j.design.mt_max = Some(2.15);
    let r = run(&j);
    check(&r, &x29_plant(), 12.0, 1.0, None);
    assert!(r.analysis.mt <= 2.15 * (1.0 + 1e-6), "{}", r.analysis.mt);
}

fn err(j: &DesignJob) -> String {
    match run_design(j) {
        Ok(r) => panic!("expected an error, got M_s {}", r.ms),
        Err(e) => e.to_string(),
    }
}

#[test]
fn cap_below_what_the_unstable_pole_needs() {
    let j = job(
        &ccv_plant(),
        json!({"bandwidth_cap": 2.0}),
        json!({"controller": {"structure": "pi_lead", "lead_zero": [0.5, 30.0]}, "omega_1": 0.5}),
    );
    let m = err(&j);
    assert!(
        m.contains("no stabilizing pi_lead controller keeps |L| ≤ 1 above 2 rad/s"),
        "{m}"
    );
    assert!(m.contains("unstable pole at 5.5"), "{m}");
    assert!(m.contains("rigorous floor"), "{m}");
}

#[test]
fn omega_1_beyond_the_cap() {
    let j = job(
        &x29_plant(),
        json!({"bandwidth_cap": 5.0}),
        json!({"controller": {"structure": "pi"}, "omega_1": 6.0}),
    );
    let m = err(&j);
    assert!(
        m.starts_with("design.omega_1:") && m.contains("not below the bandwidth cap"),
        "{m}"
    );
}

#[test]
fn empty_lead_bounds() {
    let j = job(
        &x29_plant(),
        json!({"bandwidth_cap": 5.0}),
        json!({"controller": {"structure": "pi_lead", "lead_zero": [10.0, 2.0]}, "omega_1": 1.0}),
    );
    let m = err(&j);
    assert!(
        m.starts_with("design.controller.lead_zero:") && m.contains("empty"),
        "{m}"
    );
    let j = job(
        &x29_plant(),
        json!({"bandwidth_cap": 5.0}),
        json!({"controller": {"structure": "pi_lead", "lead_ratio_max": 1.0}, "omega_1": 1.0}),
    );
    let m = err(&j);
    assert!(m.starts_with("design.controller.lead_ratio_max:"), "{m}");
}

#[test]
fn bad_inputs_name_the_field() {
    let bad = [
        (
            json!({"bandwidth_cap": -1.0}),
            json!({"controller": {"structure": "pi"}, "omega_1": 1.0}),
            "limits.bandwidth_cap",
        ),
        (
            json!({"bandwidth_cap": 5.0}),
            json!({"controller": {"structure": "pi"}, "omega_1": 0.0}),
            "design.omega_1",
        ),
        (
            json!({"bandwidth_cap": 5.0}),
            json!({"controller": {"structure": "pi", "lead_zero": [1.0, 2.0]}, "omega_1": 1.0}),
            "design.controller.lead_zero",
        ),
        (
            json!({"bandwidth_cap": 5.0}),
            json!({"controller": {"structure": "pi"}, "objective": "max_ki", "omega_1": 1.0}),
            "design.ms_max",
        ),
        (
            json!({"bandwidth_cap": 5.0}),
            json!({"controller": {"structure": "pid", "tf": -1.0}, "omega_1": 1.0}),
            "design.controller.tf",
        ),
    ];
    for (limits, design, field) in bad {
        let m = err(&job(&x29_plant(), limits, design));
        assert!(m.starts_with(field), "{field}: {m}");
    }
    // Unknown fields are rejected by the parser.
    let v = json!({"plant": x29_plant(), "limits": {"bandwidth_cap": 5.0},
                   "design": {"controller": {"structure": "pi"}, "omega_1": 1.0, "speed": 3}});
    let e = serde_json::from_value::<DesignJob>(v)
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown field `speed`"), "{e}");
    let v = json!({"plant": x29_plant(), "limits": {"bandwidth_cap": 5.0},
                   "design": {"controller": {"structure": "pi"}, "omega_1": 1.0, "optimizer": {"outer": "simulated_annealing"}}});
    assert!(serde_json::from_value::<DesignJob>(v).is_err());
}

#[test]
fn the_example_open_loop_type_is_used() {
    // OpenLoop from the report's controller is the same loop the design analysed.
    let mut j = x29_job("pi", 5.0);
    j.design.controller.lead_zero = None;
    j.design.controller.lead_ratio_max = None;
    let r = run(&j);
    let mut blocks = vec![controller_block(&r)];
    blocks.extend(x29_plant().blocks);
    let l: OpenLoop = LoopSpec { blocks }.to_open_loop("x").unwrap();
    assert!((l.response(r.ms_freq.unwrap()) + 1.0).norm() > 0.0);
}

#[test]
fn structural_mode_bound_is_met() {
    let free = run(&x29_job("pi_lead2", 5.0));
    let mut blocks = vec![controller_block(&free)];
    blocks.extend(x29_plant().blocks);
    let lf = LoopSpec { blocks }.to_open_loop("x").unwrap();
    assert!(lf.response(30.0).norm() > 10f64.powf(-10.0 / 20.0));
    // |L(j30)| ≤ −10 dB at a listed mode (the free design has −7.3 dB).
    let j = job(
        &x29_plant(),
        json!({"bandwidth_cap": 5.0, "structural_modes": [{"freq": 30.0, "max_gain_db": -10.0}]}),
        json!({"controller": {"structure": "pi_lead2", "lead_zero": [0.5, 30.0]}, "omega_1": 1.0}),
    );
    let r = run(&j);
    check(&r, &x29_plant(), 5.0, 1.0, None);
    let mut blocks = vec![controller_block(&r)];
    blocks.extend(x29_plant().blocks);
    let l = LoopSpec { blocks }.to_open_loop("x").unwrap();
    let bound = 10f64.powf(-10.0 / 20.0);
    assert!(
        l.response(30.0).norm() <= bound * (1.0 + 1e-6),
        "{}",
        l.response(30.0).norm()
    );
    // The unconstrained design violates it, so the bound costs some M_s.
    assert!(r.ms >= free.ms * (1.0 - 1e-6));
}

#[test]
fn grid_encirclement_filter_never_rejects_a_stable_loop() {
    // The free grid count only pre-filters the exact check: on a spread of
    // gains (both signs, 5 decades) and leads it must not call a loop
    // unstable that the core finds stable.
    let j = x29_job("pi_lead2", 5.0);
    let prob = j.to_problem().unwrap();
    let mut ws = GridEvaluator::new(&prob);
    let (mut stable, mut checked) = (0, 0);
    for theta in [[2.0, 20.0], [13.0, 260.0], [30.0, 90.0]] {
        ws.set_lead(&theta);
        for a in 0..12 {
            let kp = 10f64.powf(-3.0 + 5.0 * a as f64 / 11.0);
            for b in 0..8 {
                let ki = kp * 10f64.powf(-2.0 + 3.0 * b as f64 / 7.0);
                for (sp, si) in [(1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
                    let x = [sp * kp, si * ki];
                    let l = ws.open_loop(&x).unwrap();
                    let exact = closed_loop_stability(&l).unwrap().stable;
                    checked += 1;
                    if exact {
                        stable += 1;
                        assert!(ws.grid_says_stable(&x), "θ {theta:?}, x {x:?}");
                    }
                }
            }
        }
    }
    assert!(stable >= 5 && stable < checked, "{stable} of {checked}");
}

/// Robustness sweep: 4 plants × 5 caps × 3 Ω₁ × 4 structures; every design
/// that succeeds is re-verified independently, every failure must be a clear
/// error (no panic). ~15 s in release.
#[test]
#[ignore = "240 designs: cargo test --release --test design -- --ignored"]
fn robustness_sweep() {
    for (name, plant) in [
        ("x29", x29_plant()),
        ("ccv", ccv_plant()),
        ("sp", sp25_plant()),
        ("dp", delayed_process()),
    ] {
        for cap in [2.0, 4.0, 8.0, 16.0, 40.0] {
            for o1 in [0.1, 0.5, 1.5] {
                for st in ["pi", "pi_lead", "pi_lead2", "pid"] {
                    let c = if st.starts_with("pi_lead") {
                        json!({"structure": st, "lead_zero": [0.5, 30.0]})
                    } else {
                        json!({"structure": st})
                    };
                    let j = job(
                        &plant,
                        json!({"bandwidth_cap": cap}),
                        json!({"controller": c, "omega_1": o1}),
                    );
                    let t = std::time::Instant::now();
                    match run_design(&j) {
                        Ok(r) => {
                            println!("{name} cap {cap} o1 {o1} {st}: ms {:.5} bound {:.5} verified {} conv {} {:.0}ms", r.ms, r.constraints.ms_bound, r.constraints.verified, r.converged, t.elapsed().as_secs_f64()*1e3);
                            if o1 < cap {
                                check(&r, &plant, cap, o1, Some(r.constraints.ms_bound));
                            }
                        }
                        Err(e) => println!(
                            "{name} cap {cap} o1 {o1} {st}: ERR {}",
                            &e.to_string()[..e.to_string().len().min(90)]
                        ),
                    }
                }
            }
        }
    }
}

// ---- Outer-search options and gain bounds (issue 4) ----

fn with_optimizer(mut j: DesignJob, v: serde_json::Value) -> DesignJob {
    j.design.optimizer = serde_json::from_value(v).expect("valid optimizer");
    j
}

fn timed(j: &DesignJob) -> (DesignReport, f64) {
    let t = std::time::Instant::now();
    let r = run(j);
    (r, t.elapsed().as_secs_f64() * 1e3)
}

#[test]
fn particle_swarm_matches_nelder_mead_on_x29() {
    let nm_job = x29_job("pi_lead2", 5.0);
    let (nm, nm_ms) = timed(&nm_job);
    check(&nm, &x29_plant(), 5.0, 1.0, None);
    for seed in [0u64, 1, 2] {
        let pso_job = with_optimizer(
            x29_job("pi_lead2", 5.0),
            json!({"outer": "particle_swarm", "seed": seed}),
        );
        let (pso, pso_ms) = timed(&pso_job);
        check(&pso, &x29_plant(), 5.0, 1.0, None);
        eprintln!(
            "x29 pi_lead2: Nelder–Mead M_s {:.6} ({} evaluations, {nm_ms:.1} ms); particle swarm (seed {seed}) M_s {:.6} ({} evaluations, {pso_ms:.1} ms); θ NM ({:.4}, {:.4}), PSO ({:.4}, {:.4}); {}",
            nm.ms,
            nm.totals.outer_evaluations,
            pso.ms,
            pso.totals.outer_evaluations,
            nm.controller.lead_zero.unwrap(),
            nm.controller.lead_pole.unwrap(),
            pso.controller.lead_zero.unwrap(),
            pso.controller.lead_pole.unwrap(),
            pso.reason
        );
        assert!(
            pso.ms <= nm.ms * 1.005,
            "particle swarm (seed {seed}) {} vs Nelder–Mead {}",
            pso.ms,
            nm.ms
        );
        // Both phases are in the trace, the swarm first.
        assert_eq!(pso.trace[0].phase, "particle_swarm");
        assert!(pso.trace.iter().any(|e| e.phase == "polish" && e.run == 1));
        assert_eq!(pso.totals.outer_runs, 2);
        // Every particle stays in the lead box.
        for e in &pso.trace {
            let (z, p) = (e.theta[0], e.theta[1]);
            assert!(
                (0.5 * (1.0 - 1e-12)..=30.0 * (1.0 + 1e-12)).contains(&z),
                "{z}"
            );
            assert!(p > z && p <= 20.0 * z * (1.0 + 1e-12), "{z} {p}");
        }
    }
}

#[test]
fn particle_swarm_is_seeded() {
    let j = |seed: u64| {
        with_optimizer(
            x29_job("pi_lead2", 5.0),
            json!({"outer": "particle_swarm", "seed": seed, "max_iters": 6}),
        )
    };
    let a = run(&j(7));
    let b = run(&j(7));
    assert_eq!(a.controller, b.controller);
    assert_eq!(a.ms, b.ms);
    assert_eq!(a.totals, b.totals);
    let thetas = |r: &DesignReport| r.trace.iter().map(|e| e.theta.clone()).collect::<Vec<_>>();
    assert_eq!(thetas(&a), thetas(&b));
    check(&a, &x29_plant(), 5.0, 1.0, None);
    // Another seed: another swarm, still a valid design.
    let c = run(&j(8));
    check(&c, &x29_plant(), 5.0, 1.0, None);
    assert_ne!(thetas(&a), thetas(&c));
    eprintln!(
        "seeded swarm: seed 7 M_s {:.6}, seed 8 M_s {:.6}",
        a.ms, c.ms
    );
}

#[test]
fn multistart_never_worse_than_one_start() {
    for (plant, limits, design, cap, o1) in [
        (
            x29_plant(),
            json!({"bandwidth_cap": 5.0}),
            json!({"controller": {"structure": "pi_lead2", "lead_zero": [0.5, 30.0]}, "omega_1": 1.0}),
            5.0,
            1.0,
        ),
        (
            ccv_plant(),
            json!({"bandwidth_cap": 12.0}),
            json!({"controller": {"structure": "pi_lead", "lead_zero": [1.0, 40.0]}, "omega_1": 1.5}),
            12.0,
            1.5,
        ),
    ] {
        let single = run(&job(&plant, limits.clone(), design.clone()));
        check(&single, &plant, cap, o1, None);
        let multi_job = with_optimizer(
            job(&plant, limits, design),
            json!({"multistart": 3, "seed": 5}),
        );
        let multi = run(&multi_job);
        check(&multi, &plant, cap, o1, None);
        eprintln!(
            "multistart: single M_s {:.7} ({} evaluations), 3 starts {:.7} ({} evaluations)",
            single.ms, single.totals.outer_evaluations, multi.ms, multi.totals.outer_evaluations
        );
        assert!(
            multi.ms <= single.ms * (1.0 + 1e-6),
            "multistart {} vs single {}",
            multi.ms,
            single.ms
        );
        assert_eq!(multi.totals.outer_runs, 3);
        for run in 0..3 {
            assert!(
                multi
                    .trace
                    .iter()
                    .any(|e| e.run == run && e.phase == "nelder_mead"),
                "run {run} missing from the trace"
            );
        }
        // The first start is the single-start run.
        let n0 = single.trace.len();
        assert_eq!(
            multi.trace[..n0]
                .iter()
                .map(|e| &e.theta)
                .collect::<Vec<_>>(),
            single.trace.iter().map(|e| &e.theta).collect::<Vec<_>>()
        );
        // Deterministic for a seed.
        assert_eq!(run(&multi_job).controller, multi.controller);
    }
}

#[test]
fn gain_bounds_are_respected() {
    let free = run(&x29_job("pi_lead2", 5.0));
    let (kp, ki) = (free.controller.kp, free.controller.ki);
    // Bound |k_p| to 70 % of the free optimum's, keeping its sign.
    let lim = 0.7 * kp.abs();
    let kp_bounds = if kp > 0.0 { [0.0, lim] } else { [-lim, 0.0] };
    let ki_bounds = if ki > 0.0 {
        [0.0, 10.0 * ki]
    } else {
        [10.0 * ki, 0.0]
    };
    let mut j = x29_job("pi_lead2", 5.0);
    j.design.controller.gain_bounds =
        Some(serde_json::from_value(json!({"kp": kp_bounds, "ki": ki_bounds})).unwrap());
    let r = run(&j);
    check(&r, &x29_plant(), 5.0, 1.0, None);
    let c = &r.controller;
    eprintln!(
        "gain bounds: free k_p {kp:.5} k_i {ki:.5} M_s {:.6}; bounded k_p {:.5} k_i {:.5} M_s {:.6}",
        free.ms, c.kp, c.ki, r.ms
    );
    assert!(c.kp >= kp_bounds[0] && c.kp <= kp_bounds[1], "{}", c.kp);
    assert!(c.ki >= ki_bounds[0] && c.ki <= ki_bounds[1], "{}", c.ki);
    // The free optimum is outside the bounds, so the bound costs M_s.
    assert!(r.ms >= free.ms * (1.0 - 1e-6));
    // PID with a bounded derivative gain.
    let mut j = x29_job("pid", 5.0);
    j.design.controller.lead_zero = None;
    j.design.controller.lead_ratio_max = None;
    let free = run(&j);
    let kd = free.controller.kd.unwrap();
    let kd_bounds = if kd > 0.0 {
        [0.0, 0.5 * kd]
    } else {
        [0.5 * kd, 0.0]
    };
    j.design.controller.gain_bounds =
        Some(serde_json::from_value(json!({"kd": kd_bounds})).unwrap());
    let r = run(&j);
    check(&r, &x29_plant(), 5.0, 1.0, None);
    let kd_r = r.controller.kd.unwrap();
    assert!(
        kd_r >= kd_bounds[0] && kd_r <= kd_bounds[1],
        "{kd_r} {kd_bounds:?}"
    );
}

#[test]
fn gain_bounds_that_exclude_every_stabilising_controller() {
    // The unstable airframe needs |L| ≈ 1 near crossover: a proportional
    // gain below 1e-4 cannot stabilise it.
    let mut j = x29_job("pi_lead2", 5.0);
    j.design.controller.gain_bounds =
        Some(serde_json::from_value(json!({"kp": [-1e-4, 1e-4], "ki": [-1e-4, 1e-4]})).unwrap());
    let m = err(&j);
    assert!(m.starts_with("design.controller.gain_bounds:"), "{m}");
    assert!(
        m.contains("no stabilizing pi_lead2 controller with gains within the bounds"),
        "{m}"
    );
    assert!(m.contains("kp ∈ [-0.0001, 0.0001]"), "{m}");
}

#[test]
fn bad_optimizer_and_gain_bound_values_name_the_field() {
    let pi = || {
        let mut j = x29_job("pi", 5.0);
        j.design.controller.lead_zero = None;
        j.design.controller.lead_ratio_max = None;
        j
    };
    let bounds = |v: serde_json::Value| -> Option<waterbed::design::GainBounds> {
        Some(serde_json::from_value(v).unwrap())
    };
    let mut cases: Vec<(DesignJob, &str, &str)> = Vec::new();
    let mut j = pi();
    j.design.controller.gain_bounds = bounds(json!({"kp": [2.0, 1.0]}));
    cases.push((j, "design.controller.gain_bounds.kp", "exceeds"));
    let mut j = pi();
    j.design.controller.gain_bounds = Some(waterbed::design::GainBounds {
        ki: Some([f64::NEG_INFINITY, 1.0]),
        ..Default::default()
    });
    cases.push((j, "design.controller.gain_bounds.ki", "finite"));
    let mut j = pi();
    j.design.controller.gain_bounds = bounds(json!({"ki": [0.0, 0.0]}));
    cases.push((j, "design.controller.gain_bounds.ki", "integral action"));
    let mut j = pi();
    j.design.controller.gain_bounds = bounds(json!({"kd": [0.0, 1.0]}));
    cases.push((j, "design.controller.gain_bounds.kd", "pid"));
    cases.push((
        with_optimizer(x29_job("pi_lead2", 5.0), json!({"multistart": 0})),
        "design.optimizer.multistart",
        "at least 1",
    ));
    cases.push((
        with_optimizer(
            x29_job("pi_lead2", 5.0),
            json!({"outer": "particle_swarm", "multistart": 2}),
        ),
        "design.optimizer.multistart",
        "nelder_mead",
    ));
    cases.push((
        with_optimizer(
            x29_job("pi_lead2", 5.0),
            json!({"outer": "particle_swarm", "max_iters": 0}),
        ),
        "design.optimizer.max_iters",
        "at least 1",
    ));
    for (j, field, what) in cases {
        let m = err(&j);
        assert!(m.starts_with(&format!("{field}:")), "{field}: {m}");
        assert!(m.contains(what), "{field}: {m}");
    }
    // Unknown fields inside the new objects are rejected by the parser.
    for design in [
        json!({"controller": {"structure": "pi", "gain_bounds": {"kx": [0.0, 1.0]}}, "omega_1": 1.0}),
        json!({"controller": {"structure": "pi"}, "omega_1": 1.0, "optimizer": {"multistart": 2, "restarts": 3}}),
        json!({"controller": {"structure": "pi"}, "omega_1": 1.0, "optimizer": {"outer": "swarm"}}),
        json!({"controller": {"structure": "pi", "gain_bounds": {"kp": [0.0, 1.0, 2.0]}}, "omega_1": 1.0}),
    ] {
        let v = json!({"plant": x29_plant(), "limits": {"bandwidth_cap": 5.0}, "design": design});
        assert!(serde_json::from_value::<DesignJob>(v).is_err(), "{design}");
    }
    let v = json!({"plant": x29_plant(), "limits": {"bandwidth_cap": 5.0},
                   "design": {"controller": {"structure": "pi", "gain_bounds": {"kx": [0.0, 1.0]}}, "omega_1": 1.0}});
    let e = serde_json::from_value::<DesignJob>(v)
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown field `kx`"), "{e}");
}

// ---- Issue 13: the default outer search against the best known ----
//
// The suite: the demo's design job (`job::demo_design_job`, `pi_lead2`, cap
// 6.5 rad/s) at Ω₁ ∈ {4, 4.5, 5, 5.5, 5.75, 6, 6.25} (6.5 is the cap itself,
// which the design refuses), and five cases of the 1303-case synthetic
// envelope (`job::synthetic_envelope(1303, 0, 3.5)`, the one `waterbed load
// --envelope 1303` times, `pi_lead`, cap 10, Ω₁ = 1): the five where the
// default was furthest from 10 Nelder–Mead starts in a scan of every 7th
// case. The best known values in tests/golden/outer_best_known.json come
// from `generate_outer_best_known` below (ignored; run it with
// `cargo test --release --test design -- --ignored generate_outer_best_known`).
//
// What is compared is the objective, `constraints.ms_bound`: the M the
// design minimises with |S| ≤ M and Stein's line |S| ≤ M·ω/Ω₁ (Eq. 11a).
// Where Stein's line binds (the demo at Ω₁ ≳ 5) the peak |S| (`ms`) sits
// below M and is not what the search minimises: near-optimal θ along the
// r = p/z = 20 edge give the same M within 0.01 % but peaks 0.2 % apart.

/// Envelope cases of the suite (indices into the 1303-case envelope).
const SUITE_ENVELOPE_CASES: [usize; 5] = [0, 672, 861, 1232, 1295];
/// Ω₁ values of the demo job in the suite, rad/s.
const SUITE_DEMO_OMEGA_1: [f64; 7] = [4.0, 4.5, 5.0, 5.5, 5.75, 6.0, 6.25];

/// The suite's problems, named, with the default optimizer.
fn outer_suite() -> Vec<(String, DesignJob)> {
    let mut out = Vec::new();
    for o1 in SUITE_DEMO_OMEGA_1 {
        let mut j = waterbed::job::demo_design_job().expect("demo job");
        j.design.omega_1 = o1;
        out.push((format!("demo Ω₁={o1}"), j));
    }
    let env = waterbed::job::synthetic_envelope(1303, 0.0, 3.5).expect("envelope");
    for i in SUITE_ENVELOPE_CASES {
        let case = &env.cases[i];
        let j = DesignJob {
            plant: Some(case.plant.clone()),
            plants: Vec::new(),
            limits: env.limits.clone().expect("envelope limits"),
            design: env.design.expect("envelope design"),
            time_response: None,
            requirements: None,
            implementation: None,
        };
        out.push((case.name.clone().unwrap_or_default(), j));
    }
    out
}

fn best_known_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/outer_best_known.json")
}

#[test]
#[ignore = "about 40 s in release: regenerates tests/golden/outer_best_known.json"]
fn generate_outer_best_known() {
    let mut methods = vec![("multistart 10".to_string(), json!({"multistart": 10}))];
    for seed in 0..6u64 {
        methods.push((
            format!("particle_swarm seed {seed}"),
            json!({"outer": "particle_swarm", "seed": seed}),
        ));
    }
    let mut problems = Vec::new();
    for (name, j) in outer_suite() {
        let default = run(&j);
        let mut best = ("default".to_string(), default.clone());
        for (m, opt) in &methods {
            let r = run(&with_optimizer(j.clone(), opt.clone()));
            if r.constraints.ms_bound < best.1.constraints.ms_bound {
                best = (m.clone(), r);
            }
        }
        eprintln!(
            "{name}: best M {:.6} ({}), default {:.6}",
            best.1.constraints.ms_bound, best.0, default.constraints.ms_bound
        );
        problems.push(json!({
            "name": name,
            "best_ms_bound": best.1.constraints.ms_bound,
            "best_ms": best.1.ms,
            "best_method": best.0,
        }));
    }
    let doc = json!({
        "generated_by": "cargo test --release --test design -- --ignored generate_outer_best_known",
        "compared": "constraints.ms_bound (the minimised M); best over the default, Nelder–Mead with multistart 10 (seed 0) and particle_swarm seeds 0–5",
        "problems": problems,
    });
    let text = serde_json::to_string_pretty(&doc).expect("json");
    std::fs::write(best_known_path(), text + "\n").expect("write the golden file");
}

#[test]
fn default_outer_within_0p1_percent_of_best_known() {
    let text = std::fs::read_to_string(best_known_path()).expect("golden file");
    let golden: serde_json::Value = serde_json::from_str(&text).expect("golden json");
    let problems = golden["problems"].as_array().expect("problems");
    let suite = outer_suite();
    assert_eq!(problems.len(), suite.len(), "regenerate the golden file");
    let mut worst: (f64, String) = (0.0, String::new());
    for ((name, j), g) in suite.iter().zip(problems) {
        assert_eq!(g["name"].as_str(), Some(name.as_str()));
        let best = g["best_ms_bound"].as_f64().expect("best_ms_bound");
        let r = run(j);
        let gap = r.constraints.ms_bound / best - 1.0;
        eprintln!(
            "{name}: default M {:.6} (peak |S| {:.6}), best known {best:.6}: {:+.4} %",
            r.constraints.ms_bound,
            r.ms,
            100.0 * gap
        );
        if gap > worst.0 {
            worst = (gap, name.clone());
        }
        assert!(
            gap <= 1e-3,
            "{name}: default M {} is {:.3} % above the best known {best}",
            r.constraints.ms_bound,
            100.0 * gap
        );
    }
    eprintln!("worst gap {:.4} % ({})", 100.0 * worst.0, worst.1);
}

// ---- Envelope continuation ----

/// Envelope cases are designed in fixed blocks, each from the previous
/// case's gains (`design::CONTINUATION_BLOCK`). The results must not depend
/// on the number of workers, and each case must match its design from a
/// cold start (the sweep) within 1e-4 relative in M_s, the tolerance the
/// speed work is held to; the reported M_s is the re-analysed loop's.
#[test]
fn envelope_continuation_matches_cold_designs_for_any_worker_count() {
    let env = waterbed::job::synthetic_envelope(1303, 0.0, 3.5).expect("envelope");
    let mut job = env.clone();
    // Three blocks and a part block, across a stretch where p_u varies.
    job.cases = env.cases[600..627].to_vec();
    let outcome = |workers: usize| {
        let mut j = job.clone();
        j.workers = Some(workers);
        waterbed::job::run_envelope_job(&j, &waterbed::design::RunControl::new())
            .expect("envelope runs")
    };
    let (one, two) = (outcome(1), outcome(2));
    assert_eq!(one.cases.len(), job.cases.len());
    for (a, b) in one.cases.iter().zip(&two.cases) {
        assert_eq!(a.ms, b.ms, "case {}: M_s depends on the workers", a.index);
        assert_eq!(a.controller, b.controller, "case {}", a.index);
    }
    for (c, case) in one.cases.iter().zip(&job.cases) {
        let cold = run(&DesignJob {
            plant: Some(case.plant.clone()),
            plants: Vec::new(),
            limits: job.limits.clone().expect("limits"),
            design: job.design.expect("design"),
            time_response: None,
            requirements: None,
            implementation: None,
        });
        let ms = c.ms.expect("designed");
        assert!(
            (ms - cold.ms).abs() <= 1e-4 * cold.ms,
            "case {}: continued M_s {ms} vs cold {}",
            c.index,
            cold.ms
        );
        let k = c.controller.as_ref().expect("controller");
        let (z, p) = (k.lead_zero.expect("lead"), k.lead_pole.expect("lead"));
        // C = (k_p + k_i/s)·(s/z + 1)/(s/p + 1).
        let mut blocks = vec![BlockSpec::Zpk {
            zeros: vec![[-k.ki / k.kp, 0.0], [-z, 0.0]],
            poles: vec![[0.0, 0.0], [-p, 0.0]],
            gain: k.kp * p / z,
        }];
        blocks.extend(case.plant.blocks.iter().cloned());
        let l = LoopSpec { blocks }.to_open_loop("loop").expect("loop");
        let a = analyze(&l, &AnalysisOptions::default()).expect("analysis");
        assert!(
            (a.ms - ms).abs() <= 1e-9 * ms,
            "case {}: {} vs {ms}",
            c.index,
            a.ms
        );
        assert!(closed_loop_stability(&l).expect("check").stable);
    }
}

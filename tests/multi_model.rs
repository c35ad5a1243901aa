//! Multi-model design (issue 13, part 1): one controller for several
//! plants, minimising the worst M_s (or maximising k_i with every M_s ≤
//! ms_max). Every reported number is recomputed here from the reported
//! controller and each plant alone — the core's stability check and
//! analysis, and a dense frequency scan for the cap and Stein's line — and
//! the design is compared with a brute-force reference over the gains (and
//! a θ grid for the lead) on three multi-plant problems.

mod common;

use common::{brute_force, controller_block, lead_grid};
use num_complex::Complex64;
use serde_json::json;
use waterbed::analysis::{analyze, closed_loop_stability, AnalysisOptions};
use waterbed::design::{DesignReport, BINDING_TOL};
use waterbed::job::bench::airframe_plant;
use waterbed::job::{run_design, DesignJob};
use waterbed::lti::{BlockSpec, LoopSpec, Poly};

/// k/((s − a)(0.02 s + 1)²): Skogestad & Postlethwaite's Example 2.5 with
/// the unstable pole a and the gain k varied.
fn sp25(k: f64, a: f64) -> LoopSpec {
    let den = Poly::new(&[1.0, -a])
        .mul(&Poly::new(&[0.02, 1.0]))
        .mul(&Poly::new(&[0.02, 1.0]));
    LoopSpec {
        blocks: vec![BlockSpec::Tf {
            num: vec![k],
            den: den.coeffs().to_vec(),
        }],
    }
}

/// e^{−τ s}/(s + 1)²: a stable delayed process.
fn delayed(tau: f64) -> LoopSpec {
    LoopSpec {
        blocks: vec![
            BlockSpec::Tf {
                num: vec![1.0],
                den: vec![1.0, 2.0, 1.0],
            },
            BlockSpec::Delay(tau),
        ],
    }
}

fn multi_job(
    plants: &[LoopSpec],
    limits: serde_json::Value,
    design: serde_json::Value,
) -> DesignJob {
    serde_json::from_value(json!({"plants": plants, "limits": limits, "design": design}))
        .expect("valid job")
}

fn single_job(plant: &LoopSpec, limits: serde_json::Value, design: serde_json::Value) -> DesignJob {
    serde_json::from_value(json!({"plant": plant, "limits": limits, "design": design}))
        .expect("valid job")
}

fn run(j: &DesignJob) -> DesignReport {
    run_design(j)
        .map_err(|e| e.to_string())
        .expect("design succeeds")
}

/// Every number of a multi-model report recomputed from its controller and
/// each plant alone: stability, M_s and M_t per plant, the worst M_s, the
/// binding plants, the cap and Stein's line on a dense scan. Returns the
/// recomputed per-plant M_s.
fn recheck(r: &DesignReport, plants: &[LoopSpec], cap: f64, omega_1: f64) -> Vec<f64> {
    assert!(r.constraints.verified, "{}", r.reason);
    assert_eq!(r.plants.len(), plants.len());
    let mut ms = Vec::new();
    for (i, plant) in plants.iter().enumerate() {
        let mut blocks = vec![controller_block(r)];
        blocks.extend(plant.blocks.iter().cloned());
        let l = LoopSpec { blocks }.to_open_loop("check").expect("loop");
        let st = closed_loop_stability(&l).expect("decided");
        assert!(st.stable, "plant {i}: closed loop unstable");
        let a = analyze(&l, &AnalysisOptions::default()).expect("analysis");
        let p = &r.plants[i];
        assert_eq!(p.index, i);
        assert!(
            (a.ms - p.ms).abs() <= 1e-6 * a.ms,
            "plant {i}: {} vs {}",
            a.ms,
            p.ms
        );
        assert!((a.mt - p.mt).abs() <= 1e-6 * a.mt, "plant {i} M_t");
        scan(&l, cap, omega_1, r.constraints.ms_bound, i);
        ms.push(a.ms);
    }
    let worst = ms.iter().cloned().fold(0.0, f64::max);
    assert!(
        (worst - r.ms).abs() <= 1e-6 * worst,
        "worst {worst} vs {}",
        r.ms
    );
    let binding: Vec<usize> = (0..ms.len())
        .filter(|&i| ms[i] >= worst * (1.0 - BINDING_TOL))
        .collect();
    assert_eq!(r.binding_plants, binding);
    for (i, p) in r.plants.iter().enumerate() {
        assert_eq!(p.binding, binding.contains(&i));
        let limit = p.limit.as_ref().expect("limit per plant");
        assert!((limit.achieved_ms - p.ms).abs() <= 1e-9 * p.ms);
    }
    ms
}

/// |L| ≤ 1 above the cap and |S| ≤ bound·min(1, ω/Ω₁) on a dense scan.
fn scan(l: &waterbed::lti::OpenLoop, cap: f64, omega_1: f64, bound: f64, i: usize) {
    let n = 20_000;
    let (lo, hi) = (1e-3f64, 1e4f64);
    for k in 0..n {
        let w = lo * (hi / lo).powf(k as f64 / (n - 1) as f64);
        let lw: Complex64 = l.response(w);
        let s = 1.0 / (lw + 1.0).norm();
        if w >= cap {
            assert!(lw.norm() <= 1.0 + 1e-6, "plant {i}: |L({w})| above the cap");
        }
        let line = if w < omega_1 { w / omega_1 } else { 1.0 };
        assert!(
            s <= bound * line * (1.0 + 1e-6),
            "plant {i}: |S({w})| = {s} above the bound"
        );
    }
}

/// Checks a min-M_s multi-model design against its plants one by one, the
/// single-plant optima (the worst case can never beat any of them) and the
/// brute-force reference (within 0.5 %).
fn check_against_references(j: &DesignJob, plants: &[LoopSpec], thetas: &[Vec<f64>]) {
    let r = run(j);
    let cap = j.limits.bandwidth_cap;
    recheck(&r, plants, cap, j.design.omega_1);
    // The minimised quantity is the Stein-weighted bound max |S|·max(1, Ω₁/ω)
    // over the plants: it can never beat any plant's own optimum of it.
    for (i, plant) in plants.iter().enumerate() {
        let mut single = j.clone();
        single.plants = Vec::new();
        single.plant = Some(plant.clone());
        let s = run(&single);
        assert!(
            r.constraints.ms_bound >= s.constraints.ms_bound * (1.0 - 1e-6),
            "plant {i}: the worst case {} beats the plant's own optimum {}",
            r.constraints.ms_bound,
            s.constraints.ms_bound
        );
    }
    let reference = brute_force(j, thetas, 40);
    eprintln!("multi-model: design {} reference {reference}", r.ms);
    assert!(
        r.constraints.ms_bound <= reference * 1.005,
        "design {} vs brute force {reference}",
        r.constraints.ms_bound
    );
}

#[test]
fn three_unstable_first_order_plants_pi() {
    let plants = [sp25(4.0, 0.8), sp25(3.0, 1.0), sp25(5.0, 1.3)];
    let j = multi_job(
        &plants,
        json!({"bandwidth_cap": 20.0}),
        json!({"controller": {"structure": "pi"}, "omega_1": 1.0}),
    );
    check_against_references(&j, &plants, &[vec![]]);
}

#[test]
fn delayed_processes_pi() {
    let plants = [delayed(0.3), delayed(0.5), delayed(0.7)];
    let j = multi_job(
        &plants,
        json!({"bandwidth_cap": 3.0}),
        json!({"controller": {"structure": "pi"}, "omega_1": 0.2}),
    );
    check_against_references(&j, &plants, &[vec![]]);
}

#[test]
fn airframe_over_three_flight_conditions_pi_lead() {
    let plants = [
        airframe_plant(12.0),
        airframe_plant(18.0),
        airframe_plant(26.0),
    ];
    let j = multi_job(
        &plants,
        json!({"bandwidth_cap": 8.0, "actuator_bandwidth": 20.2}),
        json!({"controller": {"structure": "pi_lead", "lead_zero": [0.5, 8.0], "lead_ratio_max": 10.0},
               "omega_1": 1.0}),
    );
    let thetas = lead_grid(&j, 8, 4);
    check_against_references(&j, &plants, &thetas);
}

#[test]
fn one_plant_in_plants_is_the_single_design() {
    let limits = json!({"bandwidth_cap": 8.0, "actuator_bandwidth": 20.2});
    let design =
        json!({"controller": {"structure": "pi_lead", "lead_zero": [0.5, 8.0]}, "omega_1": 1.0});
    let plant = airframe_plant(18.0);
    let single = run(&single_job(&plant, limits.clone(), design.clone()));
    let multi = run(&multi_job(&[plant], limits, design));
    assert_eq!(single.controller, multi.controller);
    assert_eq!(single.ms.to_bits(), multi.ms.to_bits());
    assert_eq!(single.constraints, multi.constraints);
    assert_eq!(single.totals, multi.totals);
    assert!(multi.plants.is_empty() && multi.binding_plants.is_empty());
}

#[test]
fn the_same_plant_twice_is_the_single_design() {
    // Two copies of one plant: the worst case is that plant's, so the
    // optimum is the single design's (to the solver's tolerance).
    let limits = json!({"bandwidth_cap": 20.0});
    let design = json!({"controller": {"structure": "pi"}, "omega_1": 1.0});
    let plant = sp25(4.0, 1.0);
    let single = run(&single_job(&plant, limits.clone(), design.clone()));
    let twice = run(&multi_job(&[plant.clone(), plant.clone()], limits, design));
    recheck(&twice, &[plant.clone(), plant], 20.0, 1.0);
    assert!(
        (twice.ms - single.ms).abs() <= 1e-5 * single.ms,
        "{} vs {}",
        twice.ms,
        single.ms
    );
    assert_eq!(twice.binding_plants, vec![0, 1]);
}

#[test]
fn max_ki_keeps_every_plant_under_ms_max() {
    let plants = [sp25(4.0, 0.8), sp25(3.0, 1.0), sp25(5.0, 1.3)];
    let limits = json!({"bandwidth_cap": 20.0});
    let design = json!({"controller": {"structure": "pi"}, "omega_1": 1.0,
                        "objective": "max_ki", "ms_max": 2.0});
    let r = run(&multi_job(&plants, limits.clone(), design.clone()));
    let ms = recheck_max_ki(&r, &plants);
    assert!(ms.iter().all(|&m| m <= 2.0 * (1.0 + 1e-6)), "{ms:?}");
    // No plant's own largest k_i is exceeded.
    for plant in &plants {
        let s = run(&single_job(plant, limits.clone(), design.clone()));
        assert!(
            r.controller.ki.abs() <= s.controller.ki.abs() * (1.0 + 1e-6),
            "{} vs {}",
            r.controller.ki,
            s.controller.ki
        );
    }
    assert!(!r.binding_plants.is_empty());
}

/// The max_ki report's per-plant M_s, recomputed (stability and M_s).
fn recheck_max_ki(r: &DesignReport, plants: &[LoopSpec]) -> Vec<f64> {
    assert!(r.constraints.verified, "{}", r.reason);
    plants
        .iter()
        .enumerate()
        .map(|(i, plant)| {
            let mut blocks = vec![controller_block(r)];
            blocks.extend(plant.blocks.iter().cloned());
            let l = LoopSpec { blocks }.to_open_loop("check").expect("loop");
            assert!(closed_loop_stability(&l).expect("decided").stable);
            let a = analyze(&l, &AnalysisOptions::default()).expect("analysis");
            assert!((a.ms - r.plants[i].ms).abs() <= 1e-6 * a.ms);
            a.ms
        })
        .collect()
}

fn err(v: serde_json::Value) -> waterbed::Error {
    let j: DesignJob = serde_json::from_value(v).expect("parses");
    run_design(&j).expect_err("refused")
}

#[test]
fn bad_plant_lists_name_the_field() {
    let limits = json!({"bandwidth_cap": 20.0});
    let design = json!({"controller": {"structure": "pi"}, "omega_1": 1.0});
    let p = sp25(4.0, 1.0);
    let e = err(json!({"plant": p, "plants": [p], "limits": limits, "design": design}));
    assert_eq!(e.field(), Some("plants"), "{e}");
    let e = err(json!({"limits": limits, "design": design}));
    assert_eq!(e.field(), Some("plant"), "{e}");
    let improper = json!({"blocks": [{"tf": {"num": [1.0, 0.0, 0.0], "den": [1.0, 1.0]}}]});
    let e = err(json!({"plants": [p, improper], "limits": limits, "design": design}));
    assert_eq!(e.field(), Some("plants[1]"), "{e}");
    let bad_den = json!({"blocks": [{"tf": {"num": [1.0], "den": [0.0]}}]});
    let e = err(json!({"plants": [p, p, bad_den], "limits": limits, "design": design}));
    assert!(
        e.field()
            .is_some_and(|f| f.starts_with("plants[2].blocks[0]")),
        "{e}"
    );
    // An unstable pole cancelled by a zero: named in its plant.
    let cancelled = json!({"blocks": [{"zpk": {"zeros": [[1.0, 0.0]], "poles": [[1.0, 0.0], [-5.0, 0.0], [-6.0, 0.0]], "gain": 1.0}}]});
    let e = err(json!({"plants": [p, cancelled], "limits": limits, "design": design}));
    assert_eq!(e.field(), Some("plants[1].blocks[0]"), "{e}");
    let many: Vec<_> = (0..=waterbed::job::MAX_DESIGN_PLANTS)
        .map(|_| p.clone())
        .collect();
    let e = err(json!({"plants": many, "limits": limits, "design": design}));
    assert_eq!(e.field(), Some("plants"), "{e}");
}

#[test]
fn a_plant_no_controller_stabilises_with_the_others_is_refused() {
    // A pole at 30 rad/s needs a crossover beyond the 20 rad/s cap.
    let plants = [sp25(4.0, 1.0), sp25(40.0, 30.0)];
    let e = run_design(&multi_job(
        &plants,
        json!({"bandwidth_cap": 20.0}),
        json!({"controller": {"structure": "pi"}, "omega_1": 1.0}),
    ))
    .expect_err("refused");
    assert_eq!(e.field(), Some("limits.bandwidth_cap"), "{e}");
    assert!(e.to_string().contains("plants[1]"), "{e}");
}

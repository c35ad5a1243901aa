//! Gain-scheduled envelopes (issue 13, part 2): one law over every flight
//! condition. Every reported number is recomputed here from the reported
//! table alone — the law evaluated at each case by an independent
//! implementation of the basis (monomials of the normalised variables, or
//! multilinear interpolation of the table), the loop rebuilt and analysed
//! by the core — and the law is compared with the multi-model design it
//! must reduce to (degree 0).

mod common;

use common::law_at;
use serde_json::{json, Value};
use waterbed::analysis::{analyze, closed_loop_stability, AnalysisOptions};
use waterbed::design::lead_regions::LeadOrigin;
use waterbed::design::{EnvelopeOutcome, RunControl};
use waterbed::job::{
    pi_lead2, run_design, run_envelope_job, synthetic_envelope, synthetic_scheduled_envelope,
    DesignJob, EnvelopeJob,
};
use waterbed::lti::{BlockSpec, LoopSpec};

/// `n` synthetic X-59-sized conditions with p_u in [p_min, p_max] and the
/// dynamic pressure qbar rising with p_u (100 … 100 + 400 psf), designed
/// with PI + lead under the synthetic envelope's limits.
fn scheduled_job(n: usize, p_min: f64, p_max: f64, schedule: Value) -> Value {
    let base = synthetic_envelope(n, p_min, p_max).expect("synthetic envelope");
    let mut job = serde_json::to_value(&base).expect("json");
    let cases = job["cases"].as_array_mut().expect("cases");
    for (i, c) in cases.iter_mut().enumerate() {
        let qbar = 100.0 + 400.0 * i as f64 / (n.max(2) - 1) as f64;
        c["schedule"] = json!({"qbar": qbar, "mach": 0.6 + 0.001 * i as f64});
    }
    job["schedule"] = schedule;
    job
}

fn run(job: &Value) -> EnvelopeOutcome {
    let j: EnvelopeJob = serde_json::from_value(job.clone()).expect("valid job");
    run_envelope_job(&j, &RunControl::new())
        .map_err(|e| e.to_string())
        .expect("scheduled envelope")
}

/// [`recheck_cases`], and the cloud of the law is fitted.
fn recheck(job: &Value, out: &EnvelopeOutcome) {
    recheck_cases(job, out);
    assert!(
        out.fit.is_some(),
        "the cloud of the law: {:?}",
        out.warnings
    );
}

/// Every case recomputed from the table: the law's gains equal the case's
/// reported controller, the loop is stable, its M_s is the reported one;
/// the worst M_s and the binding cases follow.
fn recheck_cases(job: &Value, out: &EnvelopeOutcome) {
    let s = out.schedule.as_ref().expect("schedule section");
    // Each case's lead: the shared one, or its region's (every case in
    // exactly one region, the region recomputed from its boundaries).
    let lead_of = |i: usize| -> (f64, f64) {
        if s.lead_regions.is_empty() {
            return (s.lead_zero.expect("lead"), s.lead_pole.expect("lead"));
        }
        assert_eq!((s.lead_zero, s.lead_pole), (None, None));
        let holding: Vec<_> = s
            .lead_regions
            .iter()
            .filter(|r| r.cases.contains(&i))
            .collect();
        assert_eq!(holding.len(), 1, "case {i} in one region");
        (holding[0].lead_zero, holding[0].lead_pole)
    };
    let mut worst: f64 = 0.0;
    for (i, c) in out.cases.iter().enumerate() {
        let (z, p) = lead_of(i);
        let values = &job["cases"][i]["schedule"];
        let sigma: Vec<f64> = s
            .variables
            .iter()
            .map(|v| values[v].as_f64().expect("value"))
            .collect();
        let g = law_at(s, &sigma);
        let k = c.controller.as_ref().expect("controller");
        assert!(
            (k.kp - g[0]).abs() <= 1e-9 * g[0].abs().max(1e-12),
            "case {i}: kp {} vs {}",
            k.kp,
            g[0]
        );
        assert!(
            (k.ki - g[1]).abs() <= 1e-9 * g[1].abs().max(1e-12),
            "case {i}: ki {} vs {}",
            k.ki,
            g[1]
        );
        assert_eq!((k.lead_zero, k.lead_pole), (Some(z), Some(p)));
        let plant: LoopSpec =
            serde_json::from_value(job["cases"][i]["plant"].clone()).expect("plant");
        let controller = BlockSpec::Zpk {
            zeros: vec![[-g[1] / g[0], 0.0], [-z, 0.0]],
            poles: vec![[0.0, 0.0], [-p, 0.0]],
            gain: g[0] * p / z,
        };
        let mut blocks = vec![controller];
        blocks.extend(plant.blocks);
        let l = LoopSpec { blocks }.to_open_loop("check").expect("loop");
        assert!(
            closed_loop_stability(&l).expect("decided").stable,
            "case {i}"
        );
        let a = analyze(&l, &AnalysisOptions::default()).expect("analysis");
        let ms = c.ms.expect("ms");
        assert!((a.ms - ms).abs() <= 1e-6 * ms, "case {i}: {} vs {ms}", a.ms);
        assert!(c.stein_ms.is_some_and(|m| m.is_finite()), "case {i}");
        worst = worst.max(ms);
    }
    assert!(
        (worst - s.worst_ms).abs() <= 1e-12 * worst,
        "{worst} vs {}",
        s.worst_ms
    );
    let binding: Vec<usize> = (0..out.cases.len())
        .filter(|&i| out.cases[i].ms.expect("ms") >= worst * (1.0 - 1e-3))
        .collect();
    assert_eq!(s.binding_cases, binding);
}

/// Five cases under a law of degree 0 in qbar: one controller for all.
fn degree_zero_job() -> Value {
    scheduled_job(
        5,
        1.0,
        3.0,
        json!({"variables": ["qbar"], "polynomial_degree": 0}),
    )
}

#[test]
fn degree_zero_is_the_multi_model_design() {
    let job = degree_zero_job();
    let out = run(&job);
    recheck(&job, &out);
    // The same cases as the plants of one multi-model design job.
    let plants: Vec<Value> = job["cases"]
        .as_array()
        .expect("cases")
        .iter()
        .map(|c| c["plant"].clone())
        .collect();
    let design: DesignJob = serde_json::from_value(json!({
        "plants": plants, "limits": job["limits"], "design": job["design"]}))
    .expect("design job");
    let r = run_design(&design).expect("multi-model design");
    let s = out.schedule.as_ref().expect("schedule");
    assert_eq!(s.table.len(), 1);
    assert_eq!(s.table[0].gains, vec![r.controller.kp, r.controller.ki]);
    assert_eq!(
        (s.lead_zero, s.lead_pole),
        (r.controller.lead_zero, r.controller.lead_pole)
    );
    assert_eq!(s.worst_ms.to_bits(), r.ms.to_bits());
    for (c, p) in out.cases.iter().zip(&r.plants) {
        assert_eq!(c.ms, Some(p.ms));
    }
}

/// Robust mode (`"robust": true`): one controller for all cases, with no
/// scheduling values at all, is the degree-0 law bit for bit (and so the
/// multi-model design, by the test above), every case recomputed from it.
#[test]
fn robust_mode_is_the_degree_zero_law() {
    let law = degree_zero_job();
    let mut job = law.clone();
    let o = job.as_object_mut().expect("job");
    o.remove("schedule");
    o.insert("robust".into(), json!(true));
    for c in job["cases"].as_array_mut().expect("cases") {
        c.as_object_mut().expect("case").remove("schedule");
    }
    let (robust, by_law) = (run(&job), run(&law));
    recheck(&job, &robust);
    let (r, l) = (
        robust.schedule.as_ref().expect("one law"),
        by_law.schedule.as_ref().expect("law"),
    );
    assert!(r.variables.is_empty(), "{:?}", r.variables);
    assert_eq!(r.table.len(), 1);
    assert_eq!(r.table[0].gains, l.table[0].gains);
    assert_eq!((r.lead_zero, r.lead_pole), (l.lead_zero, l.lead_pole));
    assert_eq!(r.worst_ms.to_bits(), l.worst_ms.to_bits());
    assert_eq!(r.binding_cases, l.binding_cases);
    for (a, b) in robust.cases.iter().zip(&by_law.cases) {
        assert_eq!(a.ms, b.ms);
    }
    // Not both ways of saying what the law is.
    let mut both = law.clone();
    both["robust"] = json!(true);
    assert_eq!(err(&both).field(), Some("robust"));
}

#[test]
fn a_linear_law_in_qbar_is_no_worse_than_one_controller() {
    let constant = run(&scheduled_job(
        6,
        0.5,
        3.0,
        json!({"variables": ["qbar"], "polynomial_degree": 0}),
    ));
    let job = scheduled_job(
        6,
        0.5,
        3.0,
        json!({"variables": ["qbar"], "polynomial_degree": 1}),
    );
    let out = run(&job);
    recheck(&job, &out);
    let (w0, w1) = (
        constant.schedule.as_ref().expect("law").ms_bound,
        out.schedule.as_ref().expect("law").ms_bound,
    );
    eprintln!("worst bound: one controller {w0}, linear in qbar {w1}");
    assert!(w1 <= w0 * (1.0 + 1e-6), "{w1} vs {w0}");
}

#[test]
fn a_piecewise_linear_table_in_qbar() {
    let job = scheduled_job(
        6,
        0.5,
        3.0,
        json!({"breakpoints": {"qbar": [100.0, 300.0, 500.0]}}),
    );
    let out = run(&job);
    recheck(&job, &out);
    let s = out.schedule.as_ref().expect("law");
    assert_eq!(s.variables, vec!["qbar".to_string()]);
    assert_eq!(s.table.len(), 3);
    assert_eq!(s.table[1].at, vec![300.0]);
}

/// ‖D z‖₂ of a one-variable table recomputed from its entries: per gain
/// g, the change of slope at each interior breakpoint times the span,
/// divided by `scale[g]`.
fn table_roughness(s: &waterbed::design::scheduled::ScheduleOutcome, scale: &[f64]) -> f64 {
    let b: Vec<f64> = s.table.iter().map(|e| e.at[0]).collect();
    let span = b[b.len() - 1] - b[0];
    let mut sum = 0.0;
    for (g, scale_g) in scale.iter().enumerate() {
        let z: Vec<f64> = s.table.iter().map(|e| e.gains[g]).collect();
        for i in 1..b.len() - 1 {
            let kink =
                (z[i + 1] - z[i]) / (b[i + 1] - b[i]) - (z[i] - z[i - 1]) / (b[i] - b[i - 1]);
            sum += (span * kink / scale_g).powi(2);
        }
    }
    sum.sqrt()
}

/// `schedule.smoothness`: the smoothest table within ε of the optimal
/// worst M_s. Recomputed from the tables alone: the optimal one's
/// roughness is `roughness_before`, the smoothed one's is `roughness` and
/// lower, every case's M_s (rechecked by the core) stays within the bound,
/// and ε = 0 costs no M_s at all.
#[test]
fn smoothing_a_table_lowers_its_roughness_within_the_tolerance() {
    let table = json!({"breakpoints": {"qbar": [100.0, 200.0, 300.0, 400.0, 500.0]}});
    let plain = scheduled_job(16, 0.5, 5.0, table.clone());
    let optimal = run(&plain);
    recheck_cases(&plain, &optimal);
    let opt = optimal.schedule.as_ref().expect("law");
    assert!(opt.smoothing.is_none());
    for eps in [0.02, 0.0] {
        let mut law = table.clone();
        law["smoothness"] = json!({"ms_tolerance": eps});
        let job = scheduled_job(16, 0.5, 5.0, law);
        let out = run(&job);
        recheck_cases(&job, &out);
        let s = out.schedule.as_ref().expect("law");
        let sm = s.smoothing.as_ref().expect("smoothing section");
        assert_eq!(sm.ms_tolerance, eps);
        let scale: Vec<f64> = (0..2)
            .map(|g| {
                opt.table
                    .iter()
                    .fold(0.0, |m: f64, e| m.max(e.gains[g].abs()))
            })
            .collect();
        assert_eq!(sm.gain_scale, scale, "scales of the optimal table");
        let before = table_roughness(opt, &scale);
        assert!(
            (sm.roughness_before - before).abs() <= 1e-9 * before.max(1e-12),
            "{} vs {before}",
            sm.roughness_before
        );
        let after = table_roughness(s, &scale);
        assert!((sm.roughness - after).abs() <= 1e-9 * before.max(1e-12));
        assert!(after <= before, "ε = {eps}: {after} vs {before}");
        assert!(
            (sm.ms_bound_before - opt.ms_bound).abs() <= 1e-12 * opt.ms_bound,
            "{} vs {}",
            sm.ms_bound_before,
            opt.ms_bound
        );
        assert!(s.ms_bound <= opt.ms_bound * (1.0 + eps) * (1.0 + 1e-6));
        assert!(s.worst_ms <= s.ms_bound * (1.0 + 1e-9));
        if eps > 0.0 {
            assert!(
                after < 0.5 * before,
                "ε = {eps}: {after} vs {before}: {}",
                sm.note
            );
        }
        println!(
            "ε = {eps}: roughness {before:.4} → {after:.4}, worst M_s {:.5} → {:.5}",
            opt.worst_ms, s.worst_ms
        );
    }
}

/// A table in qbar whose lead is fixed below and above qbar = 300: every
/// case recomputed with its region's lead; each region's own law equal to
/// the law designed as a separate job (its cases only, the breakpoints
/// that carry them); each region flying that law's lead or the shared
/// law's; the worst M_s no worse than the shared law's, which is one
/// assignment of leads to the regions.
#[test]
fn a_lead_fixed_per_region() {
    let breakpoints = [100.0, 300.0, 500.0];
    let table = |b: &[f64]| json!({"breakpoints": {"qbar": b}});
    let shared = run(&scheduled_job(12, 0.5, 4.0, table(&breakpoints)));
    let shared = shared.schedule.as_ref().expect("shared law");
    let mut law = table(&breakpoints);
    law["lead_regions"] = json!({"qbar": [400.0]});
    let job = scheduled_job(12, 0.5, 4.0, law);
    let out = run(&job);
    recheck(&job, &out);
    let s = out.schedule.as_ref().expect("law");
    // Here the shared lead is a compromise: the law flying the lower
    // region's own lead is strictly better.
    assert!(
        s.worst_ms < shared.worst_ms,
        "{} vs {}",
        s.worst_ms,
        shared.worst_ms
    );
    assert_eq!(s.shared_lead_ms, Some(shared.worst_ms));
    assert!(s
        .lead_regions
        .iter()
        .any(|r| r.lead_origin == LeadOrigin::Region));
    // qbar = 100 + 400·i/11: cases 0–8 lie below 400, cases 9–11 above.
    let regions = &s.lead_regions;
    assert_eq!(regions.len(), 2);
    assert_eq!(regions[0].cases, (0..9).collect::<Vec<_>>());
    assert_eq!(regions[1].cases, vec![9, 10, 11]);
    assert_eq!(regions[0].description, "qbar < 400");
    assert_eq!(regions[1].description, "qbar ≥ 400");
    let qbar = |i: usize| job["cases"][i]["schedule"]["qbar"].as_f64().expect("qbar");
    for r in regions {
        // The breakpoints whose hat is nonzero at one of the region's cases.
        let carried: Vec<f64> = (0..breakpoints.len())
            .filter(|&n| {
                let left = if n > 0 {
                    breakpoints[n - 1]
                } else {
                    f64::NEG_INFINITY
                };
                let right = breakpoints.get(n + 1).copied().unwrap_or(f64::INFINITY);
                r.cases.iter().any(|&i| qbar(i) > left && qbar(i) < right)
            })
            .map(|n| breakpoints[n])
            .collect();
        let worst = r
            .cases
            .iter()
            .map(|&i| out.cases[i].ms.expect("ms"))
            .fold(0.0, f64::max);
        assert_eq!(r.worst_ms, worst);
        let mut alone = job.clone();
        alone["cases"] = json!(r
            .cases
            .iter()
            .map(|&i| job["cases"][i].clone())
            .collect::<Vec<_>>());
        alone["schedule"] = table(&carried);
        let own = run(&alone);
        let own = own.schedule.as_ref().expect("region's own law");
        assert_eq!(r.region_ms, Some(own.worst_ms));
        let flown = (Some(r.lead_zero), Some(r.lead_pole));
        match r.lead_origin {
            LeadOrigin::Region => assert_eq!(flown, (own.lead_zero, own.lead_pole)),
            LeadOrigin::Shared => assert_eq!(flown, (shared.lead_zero, shared.lead_pole)),
        }
        eprintln!(
            "{}: flies the {:?} lead ({:.4}, {:.4}); own law {:.6}, under the envelope's law {:.6} (shared law {:.6})",
            r.description, r.lead_origin, r.lead_zero, r.lead_pole, own.worst_ms, r.worst_ms, shared.worst_ms
        );
    }
}

/// With every case in one region, the region's own law is the shared law
/// (bit for bit), so is its lead, and the worst M_s agrees within the
/// design's tolerance.
#[test]
fn one_lead_region_is_the_shared_lead() {
    let mut law = json!({"breakpoints": {"qbar": [100.0, 300.0, 500.0]}});
    let shared = run(&scheduled_job(6, 0.5, 3.0, law.clone()));
    law["lead_regions"] = json!({"qbar": [1000.0]});
    let job = scheduled_job(6, 0.5, 3.0, law);
    let out = run(&job);
    recheck(&job, &out);
    let (a, b) = (
        shared.schedule.as_ref().expect("law"),
        out.schedule.as_ref().expect("law"),
    );
    let r = &b.lead_regions[0];
    assert_eq!(b.lead_regions.len(), 1);
    assert_eq!(
        (Some(r.lead_zero), Some(r.lead_pole)),
        (a.lead_zero, a.lead_pole)
    );
    assert_eq!(r.region_ms, Some(a.worst_ms));
    assert!(b.worst_ms <= a.worst_ms, "{} vs {}", b.worst_ms, a.worst_ms);
    assert!(
        (b.worst_ms - a.worst_ms).abs() <= 1e-6 * a.worst_ms,
        "{} vs {}",
        b.worst_ms,
        a.worst_ms
    );
}

fn err(job: &Value) -> waterbed::Error {
    let j: EnvelopeJob = serde_json::from_value(job.clone()).expect("parses");
    run_envelope_job(&j, &RunControl::new()).expect_err("refused")
}

#[test]
fn bad_schedules_name_the_field() {
    let ok = json!({"variables": ["qbar"], "polynomial_degree": 1});
    let mut job = scheduled_job(3, 1.0, 2.0, ok.clone());
    job["cases"][1]["schedule"] = json!({"mach": 0.8});
    assert_eq!(err(&job).field(), Some("cases[1].schedule.qbar"));
    let mut job = scheduled_job(3, 1.0, 2.0, ok.clone());
    job["cases"][2]
        .as_object_mut()
        .expect("case")
        .remove("schedule");
    assert_eq!(err(&job).field(), Some("cases[2].schedule"));
    let mut job = scheduled_job(3, 1.0, 2.0, ok.clone());
    job["cases"][0]["controller"] = json!({"blocks": [pi_lead2(1.0, 1.0, 1.0, 2.0)]});
    assert_eq!(err(&job).field(), Some("cases[0].controller"));
    let job = scheduled_job(
        3,
        1.0,
        2.0,
        json!({"variables": ["qbar"], "polynomial_degree": 1, "breakpoints": {"qbar": [1.0, 2.0]}}),
    );
    assert_eq!(err(&job).field(), Some("schedule"));
    let job = scheduled_job(3, 1.0, 2.0, json!({"breakpoints": {"qbar": [2.0, 1.0]}}));
    assert_eq!(err(&job).field(), Some("schedule.breakpoints.qbar"));
    let job = scheduled_job(
        3,
        1.0,
        2.0,
        json!({"variables": ["qbar"], "polynomial_degree": 9}),
    );
    assert_eq!(err(&job).field(), Some("schedule.polynomial_degree"));
    // Smoothing: a table's, with at least three breakpoints somewhere, at
    // a tolerance in [0, 0.5]; an unknown field is a parse error.
    let three = json!({"qbar": [100.0, 300.0, 500.0]});
    for (law, field) in [
        (
            json!({"variables": ["qbar"], "polynomial_degree": 1, "smoothness": {}}),
            "schedule.smoothness",
        ),
        (
            json!({"breakpoints": {"qbar": [100.0, 500.0]}, "smoothness": {}}),
            "schedule.smoothness",
        ),
        (
            json!({"breakpoints": three, "smoothness": {"ms_tolerance": 0.6}}),
            "schedule.smoothness.ms_tolerance",
        ),
        (
            json!({"breakpoints": three, "smoothness": {"ms_tolerance": -0.01}}),
            "schedule.smoothness.ms_tolerance",
        ),
    ] {
        let job = scheduled_job(6, 1.0, 2.0, law.clone());
        assert_eq!(err(&job).field(), Some(field), "{law}");
    }
    let job = scheduled_job(
        6,
        1.0,
        2.0,
        json!({"breakpoints": three, "smoothness": {"weight": 1.0}}),
    );
    assert!(serde_json::from_value::<EnvelopeJob>(job).is_err());
    // The law's own fields come before the cases' values: a bad name is
    // itself the error, not a value that every case lacks.
    for (law, field) in [
        (
            json!({"variables": [""], "polynomial_degree": 1}),
            "schedule.variables[0]",
        ),
        (
            json!({"variables": ["qbar", "qbar"], "breakpoints": {"qbar": [1.0, 2.0]}}),
            "schedule.variables[1]",
        ),
        (
            json!({"variables": ["alpha"], "polynomial_degree": 9}),
            "schedule.polynomial_degree",
        ),
        (
            json!({"breakpoints": {"alpha": [1.0]}}),
            "schedule.breakpoints.alpha",
        ),
        (
            json!({"variables": ["qbar"], "polynomial_degree": 1, "lead_regions": {"alpha": [1.0]}}),
            "schedule.lead_regions.alpha",
        ),
        (
            json!({"variables": ["qbar"], "polynomial_degree": 1, "lead_regions": {"qbar": []}}),
            "schedule.lead_regions.qbar",
        ),
        (
            json!({"variables": ["qbar"], "polynomial_degree": 1, "lead_regions": {}}),
            "schedule.lead_regions",
        ),
    ] {
        let job = scheduled_job(3, 1.0, 2.0, law.clone());
        assert_eq!(err(&job).field(), Some(field), "{law}");
    }
    // A law the cases do not determine: a breakpoint beyond every case's
    // qbar (100, 300, 500), and a quadratic in qbar through two values.
    let job = scheduled_job(
        3,
        1.0,
        2.0,
        json!({"breakpoints": {"qbar": [100.0, 500.0, 900.0]}}),
    );
    let e = err(&job);
    assert_eq!(e.field(), Some("schedule.breakpoints.qbar"));
    assert!(
        e.to_string().contains("breakpoint 900 carries no case"),
        "{e}"
    );
    let mut job = scheduled_job(
        3,
        1.0,
        2.0,
        json!({"variables": ["qbar"], "polynomial_degree": 2}),
    );
    job["cases"][2]["schedule"]["qbar"] = json!(100.0);
    assert_eq!(err(&job).field(), Some("schedule.polynomial_degree"));
    // A variable spanning a denormal range (found by the proto fuzzer: the
    // rank check's decomposition panicked on the overflowing basis).
    let mut job = scheduled_job(
        3,
        1.0,
        2.0,
        json!({"variables": ["mach"], "polynomial_degree": 3}),
    );
    for (i, v) in [0.0, 5e-324, 0.0].iter().enumerate() {
        job["cases"][i]["schedule"]["mach"] = json!(v);
    }
    assert_eq!(err(&job).field(), Some("schedule"));
    let mut job = scheduled_job(
        3,
        1.0,
        2.0,
        json!({"variables": ["qbar"], "polynomial_degree": 1, "lead_regions": {"qbar": [200.0]}}),
    );
    job["design"]["controller"] = json!({"structure": "pi"});
    assert_eq!(err(&job).field(), Some("schedule.lead_regions"));
    let mut job = scheduled_job(3, 1.0, 2.0, ok);
    job["design"]["objective"] = json!("max_ki");
    job["design"]["ms_max"] = json!(2.0);
    assert_eq!(err(&job).field(), Some("design.objective"));
}

#[test]
fn an_invalid_case_costs_that_case_only() {
    let mut job = scheduled_job(
        4,
        1.0,
        2.0,
        json!({"variables": ["qbar"], "polynomial_degree": 1}),
    );
    job["cases"][2]["plant"] = json!({"blocks": [{"tf": {"num": [1.0], "den": [0.0]}}]});
    let out = run(&job);
    let bad = &out.cases[2];
    assert!(
        bad.error
            .as_deref()
            .is_some_and(|e| e.starts_with("cases[2].plant")),
        "{bad:?}"
    );
    assert!(bad.controller.is_none() && bad.ms.is_none());
    for i in [0, 1, 3] {
        assert!(
            out.cases[i].error.is_none() && out.cases[i].ms.is_some(),
            "case {i}"
        );
    }
    assert!(!out
        .schedule
        .as_ref()
        .expect("law")
        .binding_cases
        .contains(&2));
}

/// The whole 1 303-case synthetic envelope as one law linear in qbar: the
/// issue's scale. About 40 s in release (much longer unoptimised), so ignored by default:
/// The synthetic envelope of 1 303 cases (or `WATERBED_SCHEDULED_CASES`)
/// under `law`, run: its size, the job, the outcome and the wall time, s.
fn run_synthetic_law(law: Value) -> (usize, Value, EnvelopeOutcome, f64) {
    let n = std::env::var("WATERBED_SCHEDULED_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1303);
    let law = serde_json::from_value(law).expect("schedule");
    let job = serde_json::to_value(synthetic_scheduled_envelope(n, 0.0, 3.5, law).expect("job"))
        .expect("json");
    let t0 = std::time::Instant::now();
    let out = run(&job);
    (n, job, out, t0.elapsed().as_secs_f64())
}

/// `cargo test --release --test scheduled -- --ignored --nocapture`
/// (`WATERBED_SCHEDULED_CASES=n` for a smaller envelope).
#[test]
#[ignore = "1 303 cases in one scheduled design: cargo test --release --test scheduled -- --ignored"]
fn scheduled_envelope_1303() {
    let (n, job, out, secs) =
        run_synthetic_law(json!({"variables": ["qbar", "mach"], "polynomial_degree": 1}));
    let s = out.schedule.as_ref().expect("law");
    eprintln!(
        "{n} cases: {secs:.1} s (subproblems {:.1} s, stability {:.1} s), {:?}, worst M_s {:.5}, bound {:.5}, binding {:?}, {}",
        s.socp_ms * 1e-3,
        s.stability_ms * 1e-3,
        s.totals,
        s.worst_ms,
        s.ms_bound,
        s.binding_cases,
        s.reason
    );
    recheck(&job, &out);
}

/// The 1 303-case envelope's linear law in (qbar, Mach) with its lead
/// fixed below and above Mach 0.55 (p_u ≈ 1.67 rad/s): time, worst M_s
/// beside the shared lead's, every case recomputed.
/// `cargo test --release --test scheduled -- --ignored lead_per_region --nocapture`
#[test]
#[ignore = "1 303 cases, two lead regions: cargo test --release --test scheduled -- --ignored"]
fn scheduled_envelope_1303_lead_per_region() {
    let (n, job, out, secs) = run_synthetic_law(json!({
        "variables": ["qbar", "mach"], "polynomial_degree": 1, "lead_regions": {"mach": [0.55]}
    }));
    let s = out.schedule.as_ref().expect("law");
    eprintln!(
        "{n} cases: {secs:.1} s, worst M_s {:.5} (shared lead {:.5}), binding {:?}",
        s.worst_ms,
        s.shared_lead_ms.expect("shared"),
        s.binding_cases
    );
    for r in &s.lead_regions {
        eprintln!(
            "  {} ({} cases): {:?} lead ({:.4}, {:.4}), own law {:?}, under the law {:.5}",
            r.description,
            r.cases.len(),
            r.lead_origin,
            r.lead_zero,
            r.lead_pole,
            r.region_ms,
            r.worst_ms
        );
    }
    assert!(s.worst_ms <= s.shared_lead_ms.expect("shared"));
    recheck(&job, &out);
}

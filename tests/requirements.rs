//! Clearance requirements (issue 14, part 2): every verdict recomputed from
//! the report's own margins, Eq. 7 and the balanced disk; per case in an
//! envelope, with the cases that fail clearance; bad limits named.

use serde_json::{json, Value};
use waterbed::analysis::guaranteed_margins;
use waterbed::analysis::requirements::RequirementResult;
use waterbed::design::RunControl;
use waterbed::job::{run_analyze, run_envelope_job, synthetic_envelope, AnalyzeJob, EnvelopeJob};

fn by<'a>(r: &'a [RequirementResult], name: &str) -> &'a RequirementResult {
    r.iter()
        .find(|x| x.name == name)
        .unwrap_or_else(|| panic!("no {name} in {r:?}"))
}

fn analyze_job(requirements: Value) -> AnalyzeJob {
    let mut j: Value =
        serde_json::from_str(include_str!("../docs/examples/analyze.json")).expect("example");
    j["requirements"] = requirements;
    serde_json::from_value(j).expect("job")
}

/// The README's loop against ±6 dB and 45°: its own margins clear it; M_s
/// alone (Eq. 7) does not certify it, nor does the balanced disk's phase.
#[test]
fn the_readme_loop_clears_and_each_verdict_is_its_margin() {
    let out = run_analyze(&analyze_job(json!({}))).expect("analysis");
    let a = &out.analysis;
    let r = &out.requirements;
    assert_verdicts_of(a, r, "README loop");
    let g = guaranteed_margins(a.ms);
    assert_eq!(by(r, "eq7_phase_margin_deg").value, g.phase_margin_deg);
    let d = &a.disk_margins[0];
    assert_eq!(by(r, "disk_phase_margin_deg").value, d.phase_margin_deg);
    // −8.27 / +9.15 dB and 49.9° clear ±6 dB, 45°; M_s = 1.597 guarantees
    // only −4.22 / +8.55 dB and 36.5°; the disk ±6.47 dB but 39.2°.
    assert!(by(r, "closed_loop_stable").pass);
    assert!(by(r, "gain_margin_upper_db").pass && by(r, "gain_margin_lower_db").pass);
    assert!(by(r, "phase_margin_deg").pass);
    assert!(!by(r, "eq7_gain_margin_db").pass && !by(r, "eq7_phase_margin_deg").pass);
    assert!(by(r, "disk_gain_margin_db").pass && !by(r, "disk_phase_margin_deg").pass);
    // A 50° requirement and an M_s bound of 1.5 fail on those margins.
    let out = run_analyze(&analyze_job(
        json!({"phase_margin_deg": 50.0, "ms_max": 1.5}),
    ))
    .expect("analysis");
    assert!(!by(&out.requirements, "phase_margin_deg").pass);
    let ms = by(&out.requirements, "ms");
    assert!(!ms.pass && ms.value == out.analysis.ms && ms.limit == 1.5);
    // Without `requirements` none are checked.
    let mut j = analyze_job(json!({}));
    j.requirements = None;
    assert!(run_analyze(&j).expect("analysis").requirements.is_empty());
}

#[test]
fn bad_requirements_name_the_field() {
    for (req, field) in [
        (
            json!({"gain_margin_db": 0.0}),
            "requirements.gain_margin_db",
        ),
        (
            json!({"phase_margin_deg": 190.0}),
            "requirements.phase_margin_deg",
        ),
        (json!({"ms_max": 0.9}), "requirements.ms_max"),
    ] {
        let e = run_analyze(&analyze_job(req.clone())).expect_err("invalid");
        assert_eq!(e.field(), Some(field), "{req}");
    }
    let mut j: Value =
        serde_json::to_value(synthetic_envelope(2, 1.0, 2.0).expect("job")).expect("json");
    j["requirements"] = json!({"phase_margin_deg": -1.0});
    let job: EnvelopeJob = serde_json::from_value(j).expect("parses");
    let e = run_envelope_job(&job, &RunControl::new()).expect_err("invalid");
    assert_eq!(e.field(), Some("requirements.phase_margin_deg"));
}

/// Every case of an envelope carries its verdicts, recomputed here from the
/// case's own margins; `clearance_failed` lists exactly the cases with a
/// failed clearance requirement (a case with no loop included).
#[test]
fn an_envelope_answers_which_conditions_fail_clearance() {
    let mut j: Value =
        serde_json::to_value(synthetic_envelope(6, 0.5, 4.0).expect("job")).expect("json");
    j["requirements"] = json!({"gain_margin_db": 6.0, "phase_margin_deg": 40.0});
    // A case whose models are invalid has no loop: it fails clearance.
    j["cases"][2]["plant"] = json!({"blocks": [{"tf": {"num": [1.0], "den": [0.0]}}]});
    let job: EnvelopeJob = serde_json::from_value(j).expect("job");
    let out = run_envelope_job(&job, &RunControl::new()).expect("envelope");
    let mut failing = Vec::new();
    for c in &out.cases {
        if c.ms.is_none() {
            assert!(c.requirements.is_empty());
            failing.push(c.index);
            continue;
        }
        let r = &c.requirements;
        let up = c.gain_margin_upper_db.unwrap_or(f64::INFINITY);
        let low = c.gain_margin_lower_db.unwrap_or(f64::NEG_INFINITY);
        let pm = c.phase_margin_deg.map_or(f64::INFINITY, f64::abs);
        let stable = c.closed_loop_stable == Some(true);
        assert_eq!(by(r, "gain_margin_upper_db").pass, stable && up >= 6.0);
        assert_eq!(by(r, "gain_margin_lower_db").pass, stable && low <= -6.0);
        assert_eq!(by(r, "phase_margin_deg").pass, stable && pm >= 40.0);
        if !(stable && up >= 6.0 && low <= -6.0 && pm >= 40.0) {
            failing.push(c.index);
        }
    }
    assert_eq!(out.clearance_failed, failing);
    assert!(out.clearance_failed.contains(&2));
    eprintln!("cases failing clearance: {:?}", out.clearance_failed);
}

/// The verdicts of `r` recomputed from the analysis `a` they were checked
/// on: the nearest gain margin on each side, the smallest |PM|, Eq. 7 and
/// the balanced disk, and each pass against its limit.
fn assert_verdicts_of(a: &waterbed::analysis::AnalysisReport, r: &[RequirementResult], what: &str) {
    let upper = a
        .gain_margins
        .iter()
        .filter(|g| g.factor > 1.0)
        .map(|g| g.db)
        .fold(f64::INFINITY, f64::min);
    let lower = a
        .gain_margins
        .iter()
        .filter(|g| g.factor < 1.0)
        .map(|g| g.db)
        .fold(f64::NEG_INFINITY, f64::max);
    let pm = a
        .phase_margins
        .iter()
        .map(|p| p.deg.abs())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(
        by(r, "closed_loop_stable").pass,
        a.closed_loop_stable,
        "{what}"
    );
    assert_eq!(by(r, "gain_margin_upper_db").value, upper, "{what}");
    assert_eq!(by(r, "gain_margin_lower_db").value, lower, "{what}");
    assert_eq!(by(r, "phase_margin_deg").value, pm, "{what}");
    let g = guaranteed_margins(a.ms);
    assert_eq!(
        by(r, "eq7_phase_margin_deg").value,
        g.phase_margin_deg,
        "{what}"
    );
    assert_eq!(
        by(r, "disk_phase_margin_deg").value,
        a.disk_margins[0].phase_margin_deg,
        "{what}"
    );
    for x in r {
        let met = match x.name {
            "closed_loop_stable" => x.pass,
            "gain_margin_lower_db" | "ms" => x.value <= x.limit,
            _ => x.value >= x.limit,
        };
        assert_eq!(x.pass, met, "{what}: {x:?}");
    }
}

/// A design job checks its requirements on the designed loop and, for a
/// multi-model design, on each plant's loop; a bad limit is named before
/// any design work.
#[test]
fn design_jobs_check_requirements_on_the_designed_loops() {
    use waterbed::job::{run_design, DesignJob};
    let design =
        |file: &str, req: Value| -> Result<waterbed::design::DesignReport, waterbed::Error> {
            let mut j: Value = serde_json::from_str(file).expect("example");
            j["requirements"] = req;
            // The examples are in protobuf's JSON mapping, which the CLI reads.
            let job: DesignJob = waterbed::cli::parse_job(&j.to_string(), "-").expect("job");
            run_design(&job)
        };
    let single = design(include_str!("../docs/examples/design.json"), json!({})).expect("design");
    assert_verdicts_of(&single.analysis, &single.requirements, "README design");
    // M_s 1.2156 guarantees −5.2/+15.2 dB and 48.6° by Eq. 7.
    assert!(by(&single.requirements, "eq7_phase_margin_deg").pass);
    let multi = design(
        include_str!("../docs/examples/design_multi.json"),
        json!({"gain_margin_db": 4.0, "ms_max": 1.5}),
    )
    .expect("design");
    assert!(!multi.plants.is_empty());
    assert_verdicts_of(
        &multi.analysis,
        &multi.requirements,
        "multi-model, worst loop",
    );
    for p in &multi.plants {
        assert_verdicts_of(
            &p.analysis,
            &p.requirements,
            &format!("plants[{}]", p.index),
        );
        assert_eq!(by(&p.requirements, "ms").value, p.ms);
    }
    let e = design(
        include_str!("../docs/examples/design.json"),
        json!({"ms_max": 0.5}),
    )
    .expect_err("invalid");
    assert_eq!(e.field(), Some("requirements.ms_max"));
}

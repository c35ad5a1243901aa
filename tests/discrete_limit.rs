//! The distance to the limit in discrete form (src/limits/discrete.rs and
//! discrete_floors.rs): the unit-circle floors against hand-computed closed
//! forms, an all-pass loop that attains them and whose bands have closed
//! forms, Stein's estimate with Ω_a ≤ π/T, the digital design's `limit`
//! against the continuous short-period pole, and the floors as theorems on
//! random loops (no stabilised loop ever beats them).

mod common;

use proptest::prelude::*;
use waterbed::job::{run_analyze, run_design, run_floor, run_limit_report};
use waterbed::job::{AnalyzeJob, FloorJob, LimitReportJob};
use waterbed::limits::{FloorBasis, LimitReport, OmegaASource};
use waterbed::lti::{DiscreteBlock, DiscreteLoop};

const DT: f64 = 0.1;
const LN_15: f64 = 0.405_465_108_108_164_4; // ln 1.5

fn floor_of(plant: &str) -> waterbed::limits::SensitivityFloor {
    let job: FloorJob = serde_json::from_str(&format!(r#"{{"plant": {{"blocks": [{plant}]}}}}"#))
        .expect("floor job parses");
    run_floor(&job).expect("floor")
}

/// L = g/(z − 1.5) at T = 0.1 s with plant 1/(z − 1.5), its report.
fn first_order_report(g: f64, extra: &str) -> LimitReport {
    let plant = r#"{"dtf": {"num": [1], "den": [1, -1.5], "dt": 0.1}}"#;
    let text = format!(
        r#"{{"loop": {{"blocks": [{{"dtf": {{"num": [{g}], "den": [1], "dt": 0.1}}}}, {plant}]}},
            "plant": {{"blocks": [{plant}]}}, "omega_1": 2 {extra}}}"#
    );
    let job: LimitReportJob = serde_json::from_str(&text).expect("report job parses");
    run_limit_report(&job).expect("discrete limit report")
}

/// P = 1/(z − 1.5): M_s ≥ |λ| = 1.5 (S(∞) = 1) and M_t ≥ |λ|¹ = 1.5. The
/// gain C = (1.5² − 1)/1.5 makes S = 1.5(z − 1.5)/(1.5z − 1) all-pass:
/// |S| ≡ 1.5 attains the floor, and every band of ∫ ln|S| dω is its width
/// times ln 1.5, so the band floor equals M_s too.
#[test]
fn an_all_pass_sensitivity_attains_the_unit_circle_floor() {
    let g = (1.5f64 * 1.5 - 1.0) / 1.5;
    let r = first_order_report(g, r#", "hardware": {"available_bandwidth": 10}"#);
    let nyquist = std::f64::consts::PI / DT;
    assert_eq!(r.sample_time, Some(DT));
    let floor = r.floor.as_ref().expect("floor");
    assert_eq!(floor.basis, FloorBasis::Plant);
    common::assert_rel("M_s floor", floor.ms_floor, 1.5, 1e-14);
    common::assert_rel("M_t floor", floor.mt_floor, 1.5, 1e-14);
    common::assert_rel("achieved M_s", r.achieved_ms, 1.5, 1e-9);
    common::assert_rel("p̄_u", r.sum_unstable_real, LN_15 / DT, 1e-14);
    assert_eq!(r.omega_a.used_for_stein, Some(OmegaASource::Hardware));
    assert_eq!(r.omega_a.value_for_stein, Some(10.0));
    assert_eq!(r.omega_a.nyquist, Some(nyquist));
    let stein = ((std::f64::consts::PI * LN_15 / DT + 2.0) / 10.0).exp();
    common::assert_rel("Stein's M_s", r.stein_ms.unwrap(), stein, 1e-14);
    let d = &r.decomposition;
    common::assert_rel("∫ low", d.achieved_low.unwrap(), 2.0 * LN_15, 1e-8);
    common::assert_rel("∫ mid", d.achieved_mid.unwrap(), 8.0 * LN_15, 1e-8);
    let high = (nyquist - 10.0) * LN_15;
    common::assert_rel("∫ high", d.achieved_high.unwrap(), high, 1e-8);
    common::assert_rel("π p̄_u", d.theory_total, nyquist * LN_15, 1e-14);
    let band = d.ms_floor_above_omega_1.expect("band floor");
    common::assert_rel("band floor", band, 1.5, 1e-8);
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
}

/// C = 1.5 makes T = 1.5/z: |T| ≡ 1.5 attains the M_t floor. Without a
/// hardware limit Stein's Ω_a is the Nyquist frequency, and Eq. 12c is
/// then |λ|·e^{Ω₁T/π}.
#[test]
fn the_nyquist_frequency_is_the_largest_available_bandwidth() {
    let r = first_order_report(1.5, "");
    let floor = r.floor.as_ref().unwrap();
    let json = serde_json::to_value(&r).unwrap();
    assert_eq!(json["omega_a"]["used_for_stein"], "nyquist");
    assert_eq!(r.omega_a.value_for_stein, Some(std::f64::consts::PI / DT));
    let stein = 1.5 * (2.0 * DT / std::f64::consts::PI).exp();
    common::assert_rel("Stein's M_s at π/T", r.stein_ms.unwrap(), stein, 1e-13);
    // M_s = 1 + 1.5 (at z = 1); the ratio and floors follow.
    common::assert_rel("achieved M_s", r.achieved_ms, 2.5, 1e-9);
    common::assert_rel("ratio", r.ratio.unwrap(), 2.5 / stein, 1e-9);
    assert!(r.achieved_ms >= floor.ms_floor);
    let job: AnalyzeJob = serde_json::from_str(
        r#"{"loop": {"blocks": [{"dtf": {"num": [1.5], "den": [1, -1.5], "dt": 0.1}}]},
            "limits": {"omega_1": 2}}"#,
    )
    .unwrap();
    let out = run_analyze(&job).unwrap();
    common::assert_rel("M_t = floor", out.analysis.mt, floor.mt_floor, 1e-9);
    let limit = out.limit.expect("analyze's limit section in discrete form");
    assert_eq!(limit.floor.unwrap().basis, FloorBasis::Loop);
    assert_eq!(limit.stein_ms, r.stein_ms);
}

/// P = (z − 2)/((z − 1.5)(z − 0.5)), by hand: at the zero 2,
/// |1 − 1.5·2|/|2 − 1.5| = 4; at ∞, 1.5; at the pole, M_t ≥
/// 1.5¹·|1 − 2·1.5|/|1.5 − 2| = 6, so M_s ≥ 6 − 1 = 5 and M_t ≥ 6. Two
/// more samples of delay raise the order at ∞ to 3: M_t ≥ 1.5³·4 = 13.5.
#[test]
fn exterior_zeros_and_delay_samples_raise_the_floors_as_closed_forms_say() {
    let p = r#"{"dtf": {"num": [1, -2], "den": [1, -2, 0.75], "dt": 0.1}}"#;
    let f = floor_of(p);
    let values: Vec<f64> = f.bounds.iter().map(|b| b.value).collect();
    for want in [4.0, 1.5, 6.0, 5.0] {
        assert!(
            values.iter().any(|v| (v - want).abs() < 1e-12 * want),
            "{want} in {values:?}"
        );
    }
    common::assert_rel("M_s floor", f.ms_floor, 5.0, 1e-13);
    common::assert_rel("M_t floor", f.mt_floor, 6.0, 1e-13);
    assert_eq!(f.rhp_zeros, vec![[2.0, 0.0]]);
    let delayed = floor_of(&format!(
        r#"{p}, {{"dtf": {{"num": [1], "den": [1, 0, 0], "dt": 0.1}}}}"#
    ));
    common::assert_rel("delayed M_t floor", delayed.mt_floor, 13.5, 1e-13);
    common::assert_rel("delayed M_s floor", delayed.ms_floor, 12.5, 1e-13);
    // A stable minimum-phase plant: only S(∞) = 1.
    let stable = floor_of(r#"{"dtf": {"num": [1, -0.5], "den": [1, -0.2, 0.1], "dt": 0.1}}"#);
    assert_eq!(stable.ms_floor, 1.0);
    // An exterior zero on an unstable pole is refused.
    let job: FloorJob = serde_json::from_str(
        r#"{"plant": {"blocks": [{"dtf": {"num": [1, -1.5], "den": [1, -1.7, 0.3], "dt": 0.1}}]}}"#,
    )
    .unwrap();
    let e = run_floor(&job).unwrap_err().to_string();
    assert!(e.starts_with("plant:") && e.contains("cancellation"), "{e}");
}

/// The digital design's `limit` is the digital loop's, in discrete form:
/// its p̄_u is the continuous short-period pole (λ = e^{pT} exactly), the
/// floors are the sampled plant's, and M_t's floor carries the ZOH sample
/// and the computation sample, e^{p·2T} at least.
#[test]
fn the_digital_design_reports_its_distance_to_the_limit_in_discrete_form() {
    let job: waterbed::job::DesignJob =
        waterbed::cli::parse_job(include_str!("../docs/examples/design_digital.json"), "-")
            .unwrap();
    let r = run_design(&job).unwrap();
    let limit = r.limit.as_ref().expect("limit section");
    let imp = r.implementation.as_ref().unwrap();
    assert_eq!(limit.sample_time, Some(0.025));
    // Short period [[Z_α, 1], [M_α, M_q]] = [[−1.2, 1], [18, −1]].
    let p_u = (-2.2 + (2.2f64 * 2.2 + 4.0 * 16.8).sqrt()) / 2.0;
    common::assert_rel(
        "p̄_u vs short-period pole",
        limit.sum_unstable_real,
        p_u,
        1e-9,
    );
    assert_eq!(limit.achieved_ms, imp.ms);
    assert_eq!(limit.omega_1, 2.0);
    assert_eq!(limit.omega_a.value_for_stein, Some(20.2));
    let floor = limit.floor.as_ref().unwrap();
    assert_eq!(floor.basis, FloorBasis::Plant);
    assert!(floor.mt_floor >= (p_u * 2.0 * 0.025).exp(), "{floor:?}");
    assert!(limit.achieved_ms >= floor.ms_floor && r.analysis.mt >= floor.mt_floor);
    let band = limit.decomposition.ms_floor_above_omega_1.unwrap();
    assert!(band > 1.0 && band <= limit.achieved_ms, "{band}");
    common::assert_rel(
        "decomposition total vs (π/T)·theory",
        limit.decomposition.achieved_total.unwrap(),
        limit.decomposition.theory_total,
        1e-9,
    );
}

#[test]
fn an_omega_1_beyond_the_nyquist_frequency_is_refused_naming_the_field() {
    let job: AnalyzeJob = serde_json::from_str(
        r#"{"loop": {"blocks": [{"dtf": {"num": [1.5], "den": [1, -1.5], "dt": 0.1}}]},
            "limits": {"omega_1": 40}}"#,
    )
    .unwrap();
    let e = run_analyze(&job).unwrap_err().to_string();
    assert!(e.starts_with("limits.omega_1:"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, max_global_rejects: 100_000, ..ProptestConfig::default() })]

    /// The floors are theorems: on every random stabilised loop
    /// C·P (C = g(z − c)/(z − d)), M_s and M_t reach at least the plant's
    /// floors, and M_s at least the floor its own low band implies.
    #[test]
    fn no_stabilised_random_loop_beats_the_floors(
        (num, den, delay, _k) in common::random_discrete_tf(),
        g in prop_oneof![-5.0f64..-0.05, 0.05f64..5.0],
        c in -0.95f64..0.95,
        d in -0.95f64..0.95,
    ) {
        prop_assume!(num.len() <= den.len());
        let dt = 0.01;
        let mut plant = vec![DiscreteBlock::tf(&num, &den, dt).unwrap()];
        if delay > 0 {
            plant.push(DiscreteBlock::delay(delay, dt).unwrap());
        }
        let mut blocks = vec![DiscreteBlock::tf(&[g, -g * c], &[1.0, -d], dt).unwrap()];
        blocks.extend(plant.iter().cloned());
        let l = DiscreteLoop::new(blocks).unwrap();
        let a = waterbed::analysis::analyze_discrete(&l, &Default::default()).unwrap();
        let radius = a.closed_loop_poles.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max);
        prop_assume!(a.closed_loop_stable && radius < 0.999);
        let p = DiscreteLoop::new(plant).unwrap();
        let r = waterbed::limits::discrete_limit_report(
            &l, &a, Some(&p), &Default::default(), Some(0.1 * l.nyquist_frequency()),
        ).unwrap();
        let f = r.floor.unwrap();
        prop_assert!(a.ms >= f.ms_floor * (1.0 - 1e-9), "M_s {} < floor {:?}", a.ms, f);
        prop_assert!(a.mt >= f.mt_floor * (1.0 - 1e-9), "M_t {} < floor {:?}", a.mt, f);
        let band = r.decomposition.ms_floor_above_omega_1.unwrap();
        prop_assert!(a.ms >= band * (1.0 - 1e-6), "M_s {} < band floor {}", a.ms, band);
    }
}

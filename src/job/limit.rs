//! Job types and runners for [`crate::limits`] (`waterbed limit …`, the
//! `Limit`, `FitCloud`, `FitPrototype` RPCs): serialisable jobs in,
//! serialisable reports out.
//!
//! Errors name the job's field path (`p_u`, `points[3].ms`,
//! `loop.blocks[1].tf.den`, `frequencies.w_min`, `hardware.sample_rate_hz`);
//! the CLI renames Stein's fields to its flags.

use serde::{Deserialize, Serialize};

use super::GridSpec;
use crate::analysis::{
    analyze, analyze_discrete, guaranteed_margins, AnalysisOptions, GuaranteedMargins,
};
use crate::error::Error;
use crate::limits::{
    discrete_limit_report, discrete_plant_floor, fit_cloud, fit_ideal, fit_ideal_fixed_omega_1,
    fit_realizable, limit_report, plant_floor, stein_max_sum_pu, stein_ms, stein_omega_1,
    stein_omega_a, stein_terms, CloudFit, CloudPoint, FitOptions, HardwareLimits, IdealFit,
    LimitReport, RealizableFit, SensitivityFloor, SensitivitySamples, SteinTerms,
};
use crate::lti::{FrequencyGrid, LoopSpec};

// ------------------------------------------------------------------ stein

/// `waterbed limit stein`: any three of p_u, Ω₁, Ω_a (rad/s) and M_s.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SteinJob {
    /// Σ Re p_u, rad/s (`--pu`).
    #[serde(default, alias = "pu")]
    pub p_u: Option<f64>,
    /// Ω₁, rad/s (`--omega1`).
    #[serde(default, alias = "omega1")]
    pub omega_1: Option<f64>,
    /// Ω_a, rad/s (`--omega-a`).
    #[serde(default)]
    pub omega_a: Option<f64>,
    /// Target M_s (`--ms`).
    #[serde(default)]
    pub ms: Option<f64>,
}

/// Which quantity `run_stein` solved for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum SolvedFor {
    /// M_s from p_u, Ω₁ and Ω_a (Eq. 12c).
    #[serde(rename = "stein_ms")]
    SteinMs,
    /// Σ Re p_u: the largest instability (Ω₁, Ω_a) tolerate at M_s (Eq. 12c).
    #[serde(rename = "p_u")]
    PU,
    /// Ω₁: the largest performance bandwidth that keeps M_s (Eq. 12c).
    #[serde(rename = "omega_1")]
    Omega1,
    /// Ω_a: the available bandwidth that holds the peak at M_s (Eq. 12c).
    #[serde(rename = "omega_a")]
    OmegaA,
}

/// Stein's estimate with all four quantities filled in.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SteinOutput {
    /// Σ Re p_u, rad/s.
    pub p_u: f64,
    /// Ω₁, rad/s.
    pub omega_1: f64,
    /// Ω_a, rad/s.
    pub omega_a: f64,
    /// Eq. 12c.
    pub stein_ms: f64,
    /// Which of the four was computed.
    pub solved_for: SolvedFor,
    /// Eq. 12b at `stein_ms` (sums to π p_u).
    pub terms: SteinTerms,
    /// Margins Eq. 7 guarantees at `stein_ms`.
    pub guaranteed: GuaranteedMargins,
}

/// Without `ms`: Eq. 12c from p_u, Ω₁, Ω_a. With `ms`: exactly two of the
/// other three, and the third is solved for.
pub fn run_stein(job: &SteinJob) -> crate::Result<SteinOutput> {
    let given = [job.p_u, job.omega_1, job.omega_a];
    let missing: Vec<&str> = ["p_u", "omega_1", "omega_a"]
        .iter()
        .zip(given)
        .filter(|(_, v)| v.is_none())
        .map(|(name, _)| *name)
        .collect();
    let (p_u, omega_1, omega_a, solved_for) = match (job.ms, job.p_u, job.omega_1, job.omega_a) {
        (None, Some(p), Some(o1), Some(oa)) => (p, o1, oa, SolvedFor::SteinMs),
        (None, ..) => {
            return Err(Error::invalid(
                missing.join(", "),
                "missing; Stein's estimate needs Σ Re p_u, Ω₁ and Ω_a (or M_s and two of them)",
            ))
        }
        (Some(ms), None, Some(o1), Some(oa)) => {
            (stein_max_sum_pu(o1, oa, ms)?, o1, oa, SolvedFor::PU)
        }
        (Some(ms), Some(p), None, Some(oa)) => {
            (p, stein_omega_1(p, oa, ms)?, oa, SolvedFor::Omega1)
        }
        (Some(ms), Some(p), Some(o1), None) => {
            (p, o1, stein_omega_a(p, o1, ms)?, SolvedFor::OmegaA)
        }
        (Some(_), ..) => {
            return Err(Error::invalid(
                "ms",
                format!(
                "given with {} of Σ Re p_u, Ω₁, Ω_a; give exactly two and the third is solved for",
                3 - missing.len()
            ),
            ))
        }
    };
    let ms = stein_ms(p_u, omega_1, omega_a)?;
    Ok(SteinOutput {
        p_u,
        omega_1,
        omega_a,
        stein_ms: ms,
        solved_for,
        terms: stein_terms(omega_1, omega_a, ms)?,
        guaranteed: guaranteed_margins(ms),
    })
}

// ------------------------------------------------------------------ cloud

/// `waterbed limit fit-cloud`: `{"points": [{"p_u": .., "ms": ..}, ...]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitCloudJob {
    /// The (p_u, M_s) points, one per linear model.
    pub points: Vec<CloudPoint>,
}

/// Mean, lower and upper lines (`mean`, `lower`, `upper`, each with
/// `omega_1`, `omega_a`, `a`, `b`, `residuals`).
pub fn run_fit_cloud(job: &FitCloudJob) -> crate::Result<CloudFit> {
    fit_cloud(&job.points)
}

// -------------------------------------------------------------- prototype

/// `waterbed limit fit-prototype`: `{"loop": {...}, "omega_1"?: rad/s,
/// "frequencies"?: {"w_min", "w_max", "points"}}`. With `omega_1`, the ideal
/// fit holds Ω₁ and fits Ω_a only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitPrototypeJob {
    /// The loop L(s) whose |S| is fitted (JSON `loop`).
    #[serde(rename = "loop")]
    pub loop_spec: LoopSpec,
    /// Ω₁ to hold fixed in the ideal fit, rad/s.
    #[serde(default)]
    pub omega_1: Option<f64>,
    /// Fit frequencies; the paper's 1000 points on [0.1, 100] rad/s by default.
    #[serde(default)]
    pub frequencies: Option<GridSpec>,
}

/// Both prototype fits of a loop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitPrototypeOutput {
    /// The loop's M_s (the ideal prototype's peak).
    pub ms: f64,
    /// Frequency of M_s, rad/s.
    pub ms_freq: Option<f64>,
    /// Eq. 11 fit.
    pub ideal: IdealFit,
    /// Eq. 16 fit (magnitude only).
    pub realizable: RealizableFit,
}

/// The ideal (Eq. 11) and realizable (Eq. 16) fits of the job's loop.
pub fn run_fit_prototype(job: &FitPrototypeJob) -> crate::Result<FitPrototypeOutput> {
    let l = job.loop_spec.to_open_loop("loop")?;
    let mut opts = FitOptions::default();
    if let Some(g) = job.frequencies {
        opts.w_min = g.w_min;
        opts.w_max = g.w_max;
        opts.points = g.points;
    }
    let samples = SensitivitySamples::from_loop(&l, &opts)?;
    // M_s from the full analysis grid (not only the fit band).
    let analysis = analyze(&l, &AnalysisOptions::default())?;
    let ideal = match job.omega_1 {
        Some(o1) => fit_ideal_fixed_omega_1(&samples, analysis.ms, o1)?,
        None => fit_ideal(&samples, analysis.ms, &opts)?,
    };
    Ok(FitPrototypeOutput {
        ms: analysis.ms,
        ms_freq: analysis.ms_freq,
        ideal,
        realizable: fit_realizable(&samples, &opts)?,
    })
}

// ------------------------------------------------------------------ floor

/// `waterbed limit floor`: `{"plant": {"blocks": [...]}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorJob {
    /// The plant whose floor is computed.
    pub plant: LoopSpec,
}

/// `ms_floor`, `mt_floor`, the theorem behind each and every bound.
/// A plant in z gets the unit-circle floors.
pub fn run_floor(job: &FloorJob) -> crate::Result<SensitivityFloor> {
    if job.plant.is_discrete() {
        return discrete_plant_floor(&job.plant.to_discrete_loop("plant")?);
    }
    plant_floor(&job.plant.to_open_loop("plant")?)
}

// ----------------------------------------------------------------- report

/// `waterbed limit report`: `{"loop": {...}, "plant"?: {...}, "hardware"?:
/// {"actuator_bandwidth", "structural_mode", "sample_rate_hz",
/// "available_bandwidth", "sample_divisor"}, "omega_1"?: rad/s, "grid"?: {...}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitReportJob {
    /// The loop L(s) (JSON `loop`).
    #[serde(rename = "loop")]
    pub loop_spec: LoopSpec,
    /// The plant alone, for the floor; the loop's own poles and zeros when absent.
    #[serde(default)]
    pub plant: Option<LoopSpec>,
    /// Hardware limits for Ω_a.
    #[serde(default)]
    pub hardware: Option<HardwareLimits>,
    /// Ω₁, rad/s; estimated from the loop when absent.
    #[serde(default)]
    pub omega_1: Option<f64>,
    /// Analysis grid, as for `waterbed analyze`.
    #[serde(default)]
    pub grid: Option<GridSpec>,
}

/// The distance-to-limit report of the job's loop (in discrete form for a
/// loop in z, whose plant must then be in z too).
pub fn run_limit_report(job: &LimitReportJob) -> crate::Result<LimitReport> {
    if job.loop_spec.is_discrete() {
        return run_discrete_limit_report(job);
    }
    let l = job.loop_spec.to_open_loop("loop")?;
    let plant = match &job.plant {
        Some(p) => Some(p.to_open_loop("plant")?),
        None => None,
    };
    let analysis = analyze(&l, &report_options(job)?)?;
    let hw = job.hardware.unwrap_or_default();
    limit_report(&l, &analysis, plant.as_ref(), &hw, job.omega_1)
}

fn run_discrete_limit_report(job: &LimitReportJob) -> crate::Result<LimitReport> {
    let l = job.loop_spec.to_discrete_loop("loop")?;
    let plant = match &job.plant {
        Some(p) => Some(p.to_discrete_loop("plant")?),
        None => None,
    };
    let analysis = analyze_discrete(&l, &report_options(job)?)?;
    let hw = job.hardware.unwrap_or_default();
    discrete_limit_report(&l, &analysis, plant.as_ref(), &hw, job.omega_1)
}

/// The analysis options of a report job: its grid, if any.
fn report_options(job: &LimitReportJob) -> crate::Result<AnalysisOptions> {
    let grid = match job.grid {
        Some(g) => Some(FrequencyGrid::log(g.w_min, g.w_max, g.points)?),
        None => None,
    };
    Ok(AnalysisOptions {
        grid,
        points_per_decade: None,
        disk_skews: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stein_forward_and_inverses() {
        let fwd = run_stein(&SteinJob {
            p_u: Some(6.0),
            omega_1: Some(3.0),
            omega_a: Some(40.0),
            ms: None,
        })
        .unwrap();
        assert_eq!((fwd.stein_ms * 1e4).round() / 1e4, 1.7267);
        assert_eq!(fwd.solved_for, SolvedFor::SteinMs);
        let inv = run_stein(&SteinJob {
            p_u: Some(6.0),
            omega_1: Some(3.0),
            omega_a: None,
            ms: Some(fwd.stein_ms),
        })
        .unwrap();
        assert!((inv.omega_a - 40.0).abs() < 1e-12);
        assert_eq!(inv.solved_for, SolvedFor::OmegaA);
        let json: SteinJob =
            serde_json::from_str(r#"{"pu": 6, "omega1": 3, "ms": 1.7267}"#).unwrap();
        // 1.7267 is rounded to 4 decimals: Ω_a within 40·(5e-5/ln 1.7267) ≈ 0.004.
        assert!((run_stein(&json).unwrap().omega_a - 40.0).abs() < 5e-3);
    }

    #[test]
    fn stein_errors_name_the_fields() {
        let e = run_stein(&SteinJob {
            p_u: Some(6.0),
            omega_1: Some(3.0),
            omega_a: None,
            ms: None,
        })
        .unwrap_err();
        assert!(e.to_string().starts_with("omega_a:"), "{e}");
        let e = run_stein(&SteinJob {
            p_u: Some(6.0),
            omega_1: Some(3.0),
            omega_a: None,
            ms: Some(0.9),
        })
        .unwrap_err();
        assert!(e.to_string().starts_with("ms:"), "{e}");
        assert!(matches!(e, Error::InvalidInput { .. }), "{e:?}");
        let e = run_stein(&SteinJob {
            p_u: Some(6.0),
            omega_1: Some(3.0),
            omega_a: Some(40.0),
            ms: Some(1.7),
        })
        .unwrap_err();
        assert!(e.to_string().contains("exactly two"), "{e}");
        assert!(serde_json::from_str::<SteinJob>(r#"{"p_u": 1, "bogus": 2}"#).is_err());
    }

    #[test]
    fn cloud_job_round_trip() {
        let job: FitCloudJob = serde_json::from_str(
            r#"{"points": [{"p_u": 1.51, "ms": 1.3}, {"p_u": 2.86, "ms": 1.8}, {"p_u": 5.12, "ms": 2.7}]}"#,
        )
        .unwrap();
        let out = serde_json::to_value(run_fit_cloud(&job).unwrap()).unwrap();
        for key in ["mean", "lower", "upper"] {
            assert!(out[key]["omega_a"].is_number(), "{key}");
        }
        let bad: FitCloudJob =
            serde_json::from_str(r#"{"points": [{"p_u": 1, "ms": 1.3}, {"p_u": 2, "ms": -1}]}"#)
                .unwrap();
        assert!(run_fit_cloud(&bad)
            .unwrap_err()
            .to_string()
            .starts_with("points[1].ms"));
    }

    #[test]
    fn prototype_floor_and_report_jobs() {
        let lp = r#"{"blocks": [{"tf": {"num": [0.4, 1.6], "den": [1, 0]}},
                                {"tf": {"num": [20.2], "den": [1, 20.2]}},
                                {"tf": {"num": [25, 27.3], "den": [1, 2.2, -16.8]}}]}"#;
        let job: FitPrototypeJob = serde_json::from_str(&format!(r#"{{"loop": {lp}}}"#)).unwrap();
        let out = run_fit_prototype(&job).unwrap();
        assert!(out.ideal.omega_a > out.ideal.omega_1);
        let job: FloorJob = serde_json::from_str(
            r#"{"plant": {"blocks": [{"tf": {"num": [1, -26], "den": [1, -6]}}]}}"#,
        )
        .unwrap();
        assert!((run_floor(&job).unwrap().ms_floor - 1.6).abs() < 1e-12);
        let job: LimitReportJob = serde_json::from_str(&format!(
            r#"{{"loop": {lp}, "hardware": {{"actuator_bandwidth": 20.2, "sample_rate_hz": 40}}}}"#
        ))
        .unwrap();
        let r = serde_json::to_value(run_limit_report(&job).unwrap()).unwrap();
        assert_eq!(r["omega_a"]["used_for_stein"], "hardware");
        let bad: LimitReportJob = serde_json::from_str(&format!(
            r#"{{"loop": {lp}, "hardware": {{"sample_rate_hz": 0}}}}"#
        ))
        .unwrap();
        assert!(run_limit_report(&bad)
            .unwrap_err()
            .to_string()
            .starts_with("hardware.sample_rate_hz"));
    }
}

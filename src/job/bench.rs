//! `waterbed bench-optimizers` and the `BenchOptimizers` RPC: every outer
//! search method on a named suite of design problems, scored against the
//! best known M of each problem, with a Dolan–Moré performance profile
//! (issue 13, part 4).
//!
//! Input (unknown fields are rejected): `{"suite"?: NAME}` with NAME one of
//! [`SUITES`] (default `all`):
//! - `demo_omega1`: the demo's design job ([`super::demo_design_job`],
//!   `pi_lead2`, cap 6.5 rad/s) at Ω₁ ∈ [`DEMO_OMEGA_1_VALUES`] rad/s;
//! - `envelope`: the cases [`ENVELOPE_CASES`] of the 1303-case synthetic
//!   X-59-like envelope (`synthetic_envelope(1303, 0, 3.5)`, the one
//!   `waterbed load --envelope 1303` times; `pi_lead`, cap 10, Ω₁ = 1);
//! - `multi_model`: multi-plant designs (`plants`, one controller for all)
//!   of the X-29-class airframe ([`airframe_plant`]) under an 8 rad/s cap
//!   with the lead zero in [0.5, 8] rad/s and p/z ≤ 10: M_α ∈ {12, 18, 26}
//!   `pi_lead` at Ω₁ = 1, M_α ∈ {14, 20, 26, 32} `pi_lead` at Ω₁ = 1.5,
//!   M_α ∈ {10, 14, 18, 22, 26} `pi_lead2` at Ω₁ = 1;
//! - `smoke`: two quick problems (one demo Ω₁, one envelope case);
//! - `all`: `demo_omega1`, `envelope` and `multi_model`.
//!
//! Methods ([`bench_methods`]): `nelder_mead` (the default options),
//! `multistart` (Nelder–Mead with `multistart: 5`), `particle_swarm`
//! (seed 0). Problems run one after the other, methods one after the other
//! (never in parallel, so that wall times are comparable).
//!
//! Scoring. The objective is M = `constraints.ms_bound`, what the design
//! minimises (|S| ≤ M and Stein's line |S| ≤ M·ω/Ω₁); the peak `ms` is
//! reported beside it. A problem's best known is the smallest M over the
//! methods run; its target is best·(1 + [`TARGET_TOLERANCE`]). A method
//! whose final (verified) M is above the target has failed it (time to
//! target ∞, ratio absent). Otherwise its time to target is the
//! `elapsed_us` of the first outer evaluation of the design's trace whose
//! grid M bound is ≤ the target (the trace's M is the search's grid bound,
//! not the verified value), and its evaluations to target that
//! evaluation's 1-based index; when no trace entry reaches the target but
//! the final verified M does (the final polish got there), the full design
//! time and all its evaluations. Each run reports its trace's running
//! minimum ([`BenchRun::best_so_far`]) so that these numbers can be
//! recomputed from the output.
//!
//! Performance profile: r_{p,s} = t_{p,s} / min_s t_{p,s} with t the time
//! to target (∞ on failure), and ρ_s(τ) = |{p : r_{p,s} ≤ τ}| / |P| on a τ
//! grid holding 1, every finite ratio and [`PROFILE_GRID_POINTS`]
//! log-spaced points up to the largest finite ratio. ρ_s(1) is the share
//! of wins (ties count for each), ρ_s(∞) the share solved.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::design::{DesignJob, OptimizerSpec};
use super::examples::{demo_airframe, demo_design_job, eq13_actuator, synthetic_envelope};
use crate::design::{design_with, DesignReport, OuterMethod, RunControl};
use crate::lti::{BlockSpec, LoopSpec, ShortPeriodSpec};
use crate::{Error, Result};

/// Relative distance to the best known M within which a method has reached
/// the target (0.1 %).
pub const TARGET_TOLERANCE: f64 = 1e-3;

/// The suite names `suite` accepts.
pub const SUITES: [&str; 5] = ["all", "demo_omega1", "envelope", "multi_model", "smoke"];

/// The suite run when `suite` is absent.
pub const DEFAULT_SUITE: &str = "all";

/// The method that the bar is about: the default outer search.
pub const DEFAULT_METHOD: &str = "nelder_mead";

/// Log-spaced τ points of the profile grid (beside 1 and the ratios).
pub const PROFILE_GRID_POINTS: usize = 32;

/// Ω₁ values of the `demo_omega1` suite, rad/s (the cap is 6.5).
pub const DEMO_OMEGA_1_VALUES: [f64; 7] = [4.0, 4.5, 5.0, 5.5, 5.75, 6.0, 6.25];

/// Cases of the synthetic envelope in the `envelope` suite (indices into
/// the [`ENVELOPE_SIZE`]-case envelope): the five where the default was
/// furthest from 10 Nelder–Mead starts in a scan of every 7th case
/// (tests/golden/outer_best_known.json).
pub const ENVELOPE_CASES: [usize; 5] = [0, 672, 861, 1232, 1295];

/// Conditions of the synthetic envelope the `envelope` suite draws from.
pub const ENVELOPE_SIZE: usize = 1303;

/// Nelder–Mead starts of the `multistart` method.
pub const BENCH_MULTISTART: usize = 5;

/// The bench job: which suite to run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchJob {
    /// One of [`SUITES`]; [`DEFAULT_SUITE`] when absent.
    #[serde(default)]
    pub suite: Option<String>,
}

impl BenchJob {
    /// The suite's name, validated (error on field `suite` listing the
    /// valid names).
    pub fn suite_name(&self) -> Result<&str> {
        let name = self.suite.as_deref().unwrap_or(DEFAULT_SUITE);
        if SUITES.contains(&name) {
            Ok(name)
        } else {
            Err(Error::invalid(
                "suite",
                format!("unknown suite `{name}`; valid: {}", SUITES.join(", ")),
            ))
        }
    }
}

/// One design problem of a suite.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchProblem {
    /// Its name, e.g. `demo Ω₁=5.5`.
    pub name: String,
    /// The suite it belongs to (`demo_omega1`, `envelope`, `multi_model`).
    pub suite: &'static str,
    /// The design job (its optimizer section is replaced by each method's).
    pub job: DesignJob,
}

/// One outer search method of the bench.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchMethod {
    /// `nelder_mead`, `multistart` or `particle_swarm`.
    pub name: &'static str,
    /// The design job's `optimizer` section it runs with.
    pub optimizer: OptimizerSpec,
}

/// The methods, in the order they run and are reported.
pub fn bench_methods() -> Vec<BenchMethod> {
    vec![
        BenchMethod {
            name: DEFAULT_METHOD,
            optimizer: OptimizerSpec::default(),
        },
        BenchMethod {
            name: "multistart",
            optimizer: OptimizerSpec {
                multistart: Some(BENCH_MULTISTART),
                ..OptimizerSpec::default()
            },
        },
        BenchMethod {
            name: "particle_swarm",
            optimizer: OptimizerSpec {
                outer: OuterMethod::ParticleSwarm,
                seed: Some(0),
                ..OptimizerSpec::default()
            },
        },
    ]
}

fn demo_problems(omega_1: &[f64]) -> Result<Vec<BenchProblem>> {
    omega_1
        .iter()
        .map(|&o1| {
            let mut job = demo_design_job()?;
            job.design.omega_1 = o1;
            Ok(BenchProblem {
                name: format!("demo Ω₁={o1}"),
                suite: "demo_omega1",
                job,
            })
        })
        .collect()
}

fn envelope_problems(indices: &[usize]) -> Result<Vec<BenchProblem>> {
    let env = synthetic_envelope(ENVELOPE_SIZE, 0.0, 3.5)?;
    let (Some(limits), Some(design)) = (env.limits.clone(), env.design) else {
        return Err(Error::numerical(
            "built-in envelope",
            "has no limits or design section",
        ));
    };
    indices
        .iter()
        .map(|&i| {
            let case = env
                .cases
                .get(i)
                .ok_or_else(|| Error::numerical("built-in envelope", format!("has no case {i}")))?;
            Ok(BenchProblem {
                name: case.name.clone().unwrap_or_else(|| format!("case[{i}]")),
                suite: "envelope",
                job: DesignJob {
                    plant: Some(case.plant.clone()),
                    plants: Vec::new(),
                    limits: limits.clone(),
                    design,
                    time_response: None,
                    requirements: None,
                    implementation: None,
                },
            })
        })
        .collect()
}

/// The X-29-class loop (Eq. 13 actuator, short period with M_α in 1/s²,
/// 50 rad/s gyro lag, 25 ms delay): the unstable pole moves with M_α.
pub fn airframe_plant(m_alpha: f64) -> LoopSpec {
    LoopSpec {
        blocks: vec![
            eq13_actuator(),
            BlockSpec::ShortPeriod(ShortPeriodSpec {
                m_alpha,
                ..demo_airframe()
            }),
            BlockSpec::Tf {
                num: vec![1.0],
                den: vec![0.02, 1.0],
            },
            BlockSpec::Delay(0.025),
        ],
    }
}

/// One multi-model problem: the airframe at every M_α of `m_alpha`, one
/// `structure` controller with the lead zero in [0.5, 8] rad/s and p/z ≤ 10
/// under an 8 rad/s cap, at Ω₁ = `omega_1` rad/s.
fn multi_model_problem(m_alpha: &[f64], structure: &str, omega_1: f64) -> Result<BenchProblem> {
    let plants: Vec<LoopSpec> = m_alpha.iter().map(|&m| airframe_plant(m)).collect();
    let job = serde_json::json!({
        "plants": plants,
        "limits": {"bandwidth_cap": 8.0, "actuator_bandwidth": 20.2},
        "design": {
            "controller": {"structure": structure, "lead_zero": [0.5, 8.0], "lead_ratio_max": 10.0},
            "omega_1": omega_1,
        },
    });
    let job: DesignJob = serde_json::from_value(job)
        .map_err(|e| Error::numerical("built-in multi-model job", e.to_string()))?;
    let list = m_alpha
        .iter()
        .map(|m| format!("{m}"))
        .collect::<Vec<_>>()
        .join(",");
    Ok(BenchProblem {
        name: format!("airframe M_α∈{{{list}}} {structure} Ω₁={omega_1}"),
        suite: "multi_model",
        job,
    })
}

fn multi_model_problems() -> Result<Vec<BenchProblem>> {
    Ok(vec![
        multi_model_problem(&[12.0, 18.0, 26.0], "pi_lead", 1.0)?,
        multi_model_problem(&[14.0, 20.0, 26.0, 32.0], "pi_lead", 1.5)?,
        multi_model_problem(&[10.0, 14.0, 18.0, 22.0, 26.0], "pi_lead2", 1.0)?,
    ])
}

/// The problems of the suite `name` (one of [`SUITES`]; error on field
/// `suite` otherwise).
pub fn bench_suite(name: &str) -> Result<Vec<BenchProblem>> {
    match name {
        "demo_omega1" => demo_problems(&DEMO_OMEGA_1_VALUES),
        "envelope" => envelope_problems(&ENVELOPE_CASES),
        "multi_model" => multi_model_problems(),
        "smoke" => {
            let mut p = demo_problems(&[5.5])?;
            p.extend(envelope_problems(&[672])?);
            Ok(p)
        }
        "all" => {
            let mut p = demo_problems(&DEMO_OMEGA_1_VALUES)?;
            p.extend(envelope_problems(&ENVELOPE_CASES)?);
            p.extend(multi_model_problems()?);
            Ok(p)
        }
        other => BenchJob {
            suite: Some(other.to_string()),
        }
        .suite_name()
        .map(|_| Vec::new()),
    }
}

/// A point of a run's running minimum: where the trace's M improved.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BestSoFar {
    /// 1-based index of the outer evaluation.
    pub evaluation: u64,
    /// The best grid M bound so far (the trace's `ms`).
    pub ms: f64,
    /// Since the start of the design, ms.
    pub elapsed_ms: f64,
}

/// One problem × method: the design's outcome and cost.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchRun {
    /// 0-based index of the problem in the suite.
    pub problem_index: usize,
    /// The problem's name.
    pub problem: String,
    /// The suite the problem belongs to.
    pub suite: String,
    /// The method's name.
    pub method: String,
    /// The minimised M, `constraints.ms_bound` (absolute).
    pub ms_bound: f64,
    /// The verified peak |S| (absolute).
    pub ms: f64,
    /// Outer evaluations (`totals.outer_evaluations`).
    pub evaluations: u64,
    /// SOCP subproblems solved (`totals.socp_solves`).
    pub socp_solves: u64,
    /// Wall time of the design, ms.
    pub time_ms: f64,
    /// The trace's running minimum: one point per improvement.
    pub best_so_far: Vec<BestSoFar>,
}

impl BenchRun {
    fn new(index: usize, p: &BenchProblem, method: &str, r: &DesignReport) -> Self {
        let mut best_so_far: Vec<BestSoFar> = Vec::new();
        for (k, e) in r.trace.iter().enumerate() {
            let Some(ms) = e.ms.filter(|m| m.is_finite()) else {
                continue;
            };
            if best_so_far.last().is_none_or(|b| ms < b.ms) {
                best_so_far.push(BestSoFar {
                    evaluation: k as u64 + 1,
                    ms,
                    elapsed_ms: e.elapsed_us as f64 * 1e-3,
                });
            }
        }
        BenchRun {
            problem_index: index,
            problem: p.name.clone(),
            suite: p.suite.to_string(),
            method: method.to_string(),
            ms_bound: r.constraints.ms_bound,
            ms: r.ms,
            evaluations: r.totals.outer_evaluations,
            socp_solves: r.totals.socp_solves,
            time_ms: r.elapsed_ms,
            best_so_far,
        }
    }

    /// Time (ms) and evaluations to reach M ≤ `target`, as the module
    /// documentation defines them; `None` when the final M is above it.
    pub fn to_target(&self, target: f64) -> Option<(f64, u64)> {
        if self.ms_bound.is_nan() || self.ms_bound > target {
            return None;
        }
        Some(
            self.best_so_far
                .iter()
                .find(|b| b.ms <= target)
                .map_or((self.time_ms, self.evaluations), |b| {
                    (b.elapsed_ms, b.evaluation)
                }),
        )
    }
}

/// One method's score on one problem.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodScore {
    /// The method's name.
    pub method: String,
    /// Its minimised M (absolute).
    pub ms_bound: f64,
    /// Its verified peak |S| (absolute).
    pub ms: f64,
    /// ms_bound / best known − 1 (≥ 0).
    pub gap: f64,
    /// Outer evaluations of the whole design.
    pub evaluations: u64,
    /// SOCP subproblems solved by the whole design.
    pub socp_solves: u64,
    /// Wall time of the whole design, ms.
    pub time_ms: f64,
    /// Whether the final M is within [`TARGET_TOLERANCE`] of the best known.
    pub within_target: bool,
    /// Time to the target, ms (absent when not reached).
    pub time_to_target_ms: Option<f64>,
    /// Outer evaluations to the target (absent when not reached).
    pub evaluations_to_target: Option<u64>,
    /// r = time to target / the fastest method's (absent when not reached).
    pub ratio: Option<f64>,
}

/// One problem's scores.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProblemScore {
    /// 0-based index in the suite.
    pub index: usize,
    /// The problem's name.
    pub name: String,
    /// Its suite.
    pub suite: String,
    /// The best known M: the smallest ms_bound over the methods (absolute).
    pub best_known: f64,
    /// The peak |S| of the design that reached it.
    pub best_ms: f64,
    /// The method that reached it (the first listed on a tie).
    pub best_method: String,
    /// best_known·(1 + [`TARGET_TOLERANCE`]).
    pub target: f64,
    /// One score per method, in [`bench_methods`] order.
    pub methods: Vec<MethodScore>,
}

/// One method's curve of the performance profile.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProfileCurve {
    /// The method's name.
    pub method: String,
    /// ρ_s(τ) at each τ of [`PerformanceProfile::tau`], in [0, 1].
    pub rho: Vec<f64>,
    /// Share of problems whose target it reached (ρ_s(∞)).
    pub solved: f64,
    /// Share of problems it reached first (ρ_s(1); ties count for each).
    pub wins: f64,
}

/// The Dolan–Moré performance profile over time to target.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PerformanceProfile {
    /// The τ grid, increasing from 1 (dimensionless ratios).
    pub tau: Vec<f64>,
    /// One curve per method.
    pub curves: Vec<ProfileCurve>,
    /// The largest finite ratio r_{p,s} (1 when every target was reached
    /// first by every method that reached it).
    pub max_ratio: f64,
    /// Problems in the profile.
    pub problems: usize,
}

/// Everything the bench measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchOutcome {
    /// The suite run.
    pub suite: String,
    /// [`TARGET_TOLERANCE`].
    pub tolerance: f64,
    /// The default method's name ([`DEFAULT_METHOD`]).
    pub default_method: String,
    /// Whether the default method is within the tolerance of the best known
    /// on every problem.
    pub default_within_target: bool,
    /// The headline in words: the default's worst gap and each method's wins.
    pub summary: String,
    /// Every run, in the order they ran.
    pub runs: Vec<BenchRun>,
    /// Per problem: best known and each method's score.
    pub problems: Vec<ProblemScore>,
    /// The performance profile over time to target.
    pub profile: PerformanceProfile,
    /// Wall time of the whole bench, ms.
    pub elapsed_ms: f64,
}

/// Designs `problem` with `method` under `control`. Interruptions pass
/// through; any other failure of a built-in problem is ours (numerical),
/// named by problem and method.
fn run_one(
    index: usize,
    problem: &BenchProblem,
    method: &BenchMethod,
    control: &RunControl,
) -> Result<BenchRun> {
    let mut job = problem.job.clone();
    job.design.optimizer = method.optimizer;
    let report = job
        .to_problem()
        .and_then(|p| design_with(&p, control))
        .map_err(|e| {
            if e.is_interrupt() {
                e
            } else {
                Error::numerical(
                    format!("bench problem `{}`, method {}", problem.name, method.name),
                    e.to_string(),
                )
            }
        })?;
    Ok(BenchRun::new(index, problem, method.name, &report))
}

/// Runs the suite: every problem with every method, one after the other,
/// calling `on_run` as each finishes; then scores them. Stops with
/// [`Error::Cancelled`] or [`Error::DeadlineExceeded`] from `control`.
/// Errors: an unknown `suite`.
pub fn run_bench(
    job: &BenchJob,
    control: &RunControl,
    mut on_run: impl FnMut(&BenchRun),
) -> Result<BenchOutcome> {
    let t0 = Instant::now();
    let suite = job.suite_name()?;
    let problems = bench_suite(suite)?;
    let methods = bench_methods();
    let mut runs = Vec::with_capacity(problems.len() * methods.len());
    for (i, p) in problems.iter().enumerate() {
        for m in &methods {
            control.check()?;
            let run = run_one(i, p, m, control)?;
            on_run(&run);
            runs.push(run);
        }
    }
    let mut out = score(suite, runs);
    out.elapsed_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(out)
}

/// One problem's runs scored against their best.
fn score_problem(runs: &[&BenchRun]) -> Option<ProblemScore> {
    let best = runs
        .iter()
        .copied()
        .reduce(|a, b| if b.ms_bound < a.ms_bound { b } else { a })?;
    let target = best.ms_bound * (1.0 + TARGET_TOLERANCE);
    let reached: Vec<Option<(f64, u64)>> = runs.iter().map(|r| r.to_target(target)).collect();
    let fastest = reached
        .iter()
        .flatten()
        .map(|&(t, _)| t)
        .fold(f64::INFINITY, f64::min);
    let methods = runs
        .iter()
        .zip(&reached)
        .map(|(r, hit)| MethodScore {
            method: r.method.clone(),
            ms_bound: r.ms_bound,
            ms: r.ms,
            gap: r.ms_bound / best.ms_bound - 1.0,
            evaluations: r.evaluations,
            socp_solves: r.socp_solves,
            time_ms: r.time_ms,
            within_target: hit.is_some(),
            time_to_target_ms: hit.map(|(t, _)| t),
            evaluations_to_target: hit.map(|(_, e)| e),
            ratio: hit.map(|(t, _)| time_ratio(t, fastest)),
        })
        .collect();
    Some(ProblemScore {
        index: best.problem_index,
        name: best.problem.clone(),
        suite: best.suite.clone(),
        best_known: best.ms_bound,
        best_ms: best.ms,
        best_method: best.method.clone(),
        target,
        methods,
    })
}

/// Shortest time that counts in a ratio, ms: a time to target below it
/// (a first evaluation within a microsecond) is taken as this.
pub const MIN_RATIO_TIME_MS: f64 = 1e-3;

/// t / fastest, both floored at [`MIN_RATIO_TIME_MS`]; exactly 1 for the
/// fastest.
pub fn time_ratio(t: f64, fastest: f64) -> f64 {
    t.max(MIN_RATIO_TIME_MS) / fastest.max(MIN_RATIO_TIME_MS)
}

/// Scores the runs (grouped by problem, in order) and builds the profile
/// and the summary line.
pub fn score(suite: &str, runs: Vec<BenchRun>) -> BenchOutcome {
    let mut indices: Vec<usize> = runs.iter().map(|r| r.problem_index).collect();
    indices.dedup();
    let problems: Vec<ProblemScore> = indices
        .iter()
        .filter_map(|&i| {
            let mine: Vec<&BenchRun> = runs.iter().filter(|r| r.problem_index == i).collect();
            score_problem(&mine)
        })
        .collect();
    let methods: Vec<String> = bench_methods().iter().map(|m| m.name.to_string()).collect();
    let profile = performance_profile(&methods, &problems);
    let default_within_target = problems.iter().all(|p| {
        p.methods
            .iter()
            .any(|m| m.method == DEFAULT_METHOD && m.within_target)
    });
    let summary = summary_line(&problems, &profile, default_within_target);
    BenchOutcome {
        suite: suite.to_string(),
        tolerance: TARGET_TOLERANCE,
        default_method: DEFAULT_METHOD.to_string(),
        default_within_target,
        summary,
        runs,
        problems,
        profile,
        elapsed_ms: 0.0,
    }
}

/// The τ grid: 1, every finite ratio and [`PROFILE_GRID_POINTS`]
/// log-spaced points from 1 to the largest, increasing, without repeats.
fn tau_grid(ratios: &[f64]) -> (Vec<f64>, f64) {
    let max = ratios.iter().copied().fold(1.0, f64::max);
    let mut tau = vec![1.0];
    tau.extend(
        ratios
            .iter()
            .copied()
            .filter(|r| r.is_finite() && *r >= 1.0),
    );
    if max > 1.0 {
        let n = PROFILE_GRID_POINTS.max(2);
        let step = max.ln() / (n - 1) as f64;
        tau.extend((0..n).map(|k| (step * k as f64).exp()));
        tau.push(max);
    }
    tau.sort_by(f64::total_cmp);
    tau.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * b.abs());
    (tau, max)
}

/// ρ_s(τ) of every method over the problems' ratios.
pub fn performance_profile(methods: &[String], problems: &[ProblemScore]) -> PerformanceProfile {
    let ratio_of = |p: &ProblemScore, m: &str| {
        p.methods
            .iter()
            .find(|s| s.method == m)
            .and_then(|s| s.ratio)
    };
    let all: Vec<f64> = problems
        .iter()
        .flat_map(|p| p.methods.iter().filter_map(|s| s.ratio))
        .collect();
    let (tau, max_ratio) = tau_grid(&all);
    let n = problems.len().max(1) as f64;
    let curves = methods
        .iter()
        .map(|m| {
            let r: Vec<f64> = problems.iter().filter_map(|p| ratio_of(p, m)).collect();
            let share = |t: f64| r.iter().filter(|&&x| x <= t).count() as f64 / n;
            ProfileCurve {
                method: m.clone(),
                rho: tau.iter().map(|&t| share(t)).collect(),
                solved: r.len() as f64 / n,
                wins: share(1.0),
            }
        })
        .collect();
    PerformanceProfile {
        tau,
        curves,
        max_ratio,
        problems: problems.len(),
    }
}

fn summary_line(
    problems: &[ProblemScore],
    profile: &PerformanceProfile,
    default_within: bool,
) -> String {
    let worst = problems
        .iter()
        .filter_map(|p| {
            p.methods
                .iter()
                .find(|m| m.method == DEFAULT_METHOD)
                .map(|m| (m.gap, p.name.as_str()))
        })
        .fold((0.0, ""), |a, b| if b.0 > a.0 { b } else { a });
    let within = problems
        .iter()
        .filter(|p| {
            p.methods
                .iter()
                .any(|m| m.method == DEFAULT_METHOD && m.within_target)
        })
        .count();
    let n = problems.len();
    let wins = profile
        .curves
        .iter()
        .map(|c| {
            format!(
                "{} wins {:.0} % and solves {:.0} %",
                c.method,
                100.0 * c.wins,
                100.0 * c.solved
            )
        })
        .collect::<Vec<_>>()
        .join("; ");
    let verdict = if default_within { "yes" } else { "no" };
    format!(
        "default {DEFAULT_METHOD} within {} % of the best known on every problem: {verdict} ({within} of {n}; worst gap {:.4} % on {}); {wins}",
        100.0 * TARGET_TOLERANCE,
        100.0 * worst.0,
        if worst.1.is_empty() { "none" } else { worst.1 },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(problem: usize, method: &str, ms_bound: f64, trace: &[(f64, f64)]) -> BenchRun {
        BenchRun {
            problem_index: problem,
            problem: format!("p{problem}"),
            suite: "test".into(),
            method: method.into(),
            ms_bound,
            ms: ms_bound,
            evaluations: trace.len() as u64 + 2,
            socp_solves: 10,
            time_ms: 100.0,
            best_so_far: trace
                .iter()
                .enumerate()
                .map(|(k, &(ms, t))| BestSoFar {
                    evaluation: k as u64 + 1,
                    ms,
                    elapsed_ms: t,
                })
                .collect(),
        }
    }

    #[test]
    fn target_crossing_and_profile() {
        let runs = vec![
            run(0, "nelder_mead", 1.500, &[(1.6, 1.0), (1.5004, 4.0)]),
            run(0, "multistart", 1.5001, &[(1.6, 2.0), (1.5001, 8.0)]),
            run(0, "particle_swarm", 1.6, &[(1.6, 1.0)]),
            run(1, "nelder_mead", 2.0, &[(2.1, 1.0)]),
            run(1, "multistart", 2.0, &[(2.0, 50.0)]),
            run(1, "particle_swarm", 2.0, &[(2.0, 25.0)]),
        ];
        let out = score("test", runs);
        let p0 = &out.problems[0];
        assert_eq!(p0.best_known, 1.5);
        assert_eq!(p0.methods[0].time_to_target_ms, Some(4.0));
        assert_eq!(p0.methods[0].evaluations_to_target, Some(2));
        assert_eq!(p0.methods[1].ratio, Some(2.0));
        assert!(!p0.methods[2].within_target && p0.methods[2].ratio.is_none());
        // Only the final value reaches it: the full design time.
        let p1 = &out.problems[1];
        assert_eq!(p1.methods[0].time_to_target_ms, Some(100.0));
        assert_eq!(p1.methods[2].ratio, Some(1.0));
        let c = &out.profile.curves;
        assert_eq!((c[0].wins, c[2].wins), (0.5, 0.5));
        assert_eq!(c[2].solved, 0.5);
        assert!(c
            .iter()
            .all(|c| c.rho.windows(2).all(|w| w[0] <= w[1]) && c.rho[0] == c.wins));
        assert!(out.default_within_target);
        assert_eq!(out.profile.tau[0], 1.0);
    }

    #[test]
    fn unknown_suite_names_the_field() {
        let e = BenchJob {
            suite: Some("bogus".into()),
        }
        .suite_name()
        .unwrap_err();
        assert_eq!(e.field(), Some("suite"));
        assert!(e.to_string().contains("multi_model"), "{e}");
        assert!(bench_suite("bogus").is_err());
        assert_eq!(bench_suite("smoke").map(|p| p.len()).ok(), Some(2));
    }
}

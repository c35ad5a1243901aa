//! The job contract that both front ends share: the JSON job types of every
//! command and RPC, their validation (errors name the field path, e.g.
//! `cases[3].plant.blocks[1].tf.den`), their defaults, their conversion to
//! domain problems, and runners that return [`crate::Result`]. The CLI
//! (`waterbed analyze FILE.json`, …) and the gRPC service (after converting
//! its messages at the edge) call these runners; neither depends on the
//! other.
//!
//! One file per job: [`analyze`], [`design`], [`envelope`] (envelope and
//! sweep), [`bench`](mod@bench) (the outer methods on a suite of problems, with a
//! performance profile), [`limit`] (Stein, cloud and prototype fits, floors, the
//! distance-to-limit report); [`examples`] holds the built-in models and
//! jobs (the demo's X-29-class loop, a synthetic X-59-sized envelope).

pub mod analyze;
pub mod bench;
pub mod design;
pub mod digital;
pub mod envelope;
pub mod examples;
pub mod limit;
mod response;

pub use analyze::{run_analyze, AnalyzeJob, AnalyzeLimits, AnalyzeOutput, GridSpec};
pub use bench::{
    bench_methods, bench_suite, run_bench, BenchJob, BenchMethod, BenchOutcome, BenchProblem,
    BenchRun, PerformanceProfile, ProblemScore, ProfileCurve, SUITES, TARGET_TOLERANCE,
};
pub use design::{
    add_report_sections, design_problem, run_design, ControllerSpec, DesignJob, DesignLimitsSpec,
    DesignSection, OptimizerSpec, MAX_DESIGN_PLANTS,
};
pub use envelope::{
    default_workers, run_envelope_job, run_envelope_job_with, run_independent, run_prepared,
    run_sweep_job, CaseSpec, EnvelopeJob, PreparedEnvelope, ScheduleSpec, SmoothnessSpec, SweepJob,
    SweepSection, SweepVariableSpec, Unreadable, DEFAULT_SMOOTHNESS_TOLERANCE,
};
pub use examples::{
    demo_airframe, demo_design_job, demo_hardware, demo_loop, demo_loop_spec, demo_plant,
    eq13_actuator, pi_lead2, synthetic_envelope, synthetic_scheduled_envelope, DEMO_BANDWIDTH_CAP,
    DEMO_CONTROLLER, DEMO_OMEGA_1,
};
pub use limit::{
    run_fit_cloud, run_fit_prototype, run_floor, run_limit_report, run_stein, FitCloudJob,
    FitPrototypeJob, FitPrototypeOutput, FloorJob, LimitReportJob, SolvedFor, SteinJob,
    SteinOutput,
};

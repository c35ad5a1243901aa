//! The `waterbed` command line: JSON jobs in, JSON reports (or readable
//! tables) out. Input errors exit with code 2 and a message naming the field.

mod demo;
mod dialect;
mod plot;
mod progress;
mod render;
pub mod reply;
mod serve;

use std::io::Read;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::job::{
    bench_methods, bench_suite, run_analyze, run_bench, run_design, run_envelope_job_with,
    run_fit_cloud, run_fit_prototype, run_floor, run_limit_report, run_stein, run_sweep_job,
    AnalyzeJob, BenchJob, DesignJob, EnvelopeJob, FitCloudJob, SteinJob, SweepJob,
};
pub use dialect::{parse_job, RequestJob};
pub(crate) use plot::{
    plot_analyze, plot_bench, plot_design, plot_envelope, plot_fit_cloud, run_plot, stein_curves,
};
use progress::Progress;

/// Robust flight-control loops for statically unstable aircraft, and their
/// distance to the Bode-integral limit.
#[derive(Debug, Parser)]
#[command(name = "waterbed", version, about)]
pub(crate) struct Cli {
    /// The command to run.
    #[command(subcommand)]
    pub(crate) command: Command,
}

/// The `waterbed` commands.
#[derive(Debug, Subcommand)]
pub(crate) enum Command {
    /// Analyse an open loop from a JSON file (`-` reads stdin); prints a JSON report.
    Analyze {
        /// Path of the job file, or `-` for standard input.
        file: String,
        /// Indent the JSON output.
        #[arg(long)]
        pretty: bool,
        /// Also write SVG figures (and their data as JSON) into DIR; their
        /// paths go to stderr.
        #[arg(long, value_name = "DIR")]
        plot: Option<std::path::PathBuf>,
    },
    /// Design the PI / lead / PID controller with the smallest M_s under the
    /// limits (JSON job file, `-` reads stdin); prints a JSON report.
    Design {
        /// Path of the job file, or `-` for standard input.
        file: String,
        /// Indent the JSON output.
        #[arg(long)]
        pretty: bool,
        /// Also write SVG figures (and their data as JSON) into DIR; their
        /// paths go to stderr.
        #[arg(long, value_name = "DIR")]
        plot: Option<std::path::PathBuf>,
    },
    /// Distance to the Bode-integral limit: Stein's estimate, fits, floors, report.
    Limit {
        /// The `limit` subcommand to run.
        #[command(subcommand)]
        command: LimitCommand,
    },
    /// Many flight conditions (JSON job, `-` reads stdin): each designed or
    /// analysed, in parallel, then the (p_u, M_s) cloud fit; prints JSON.
    Envelope {
        /// Path of the job file, or `-` for standard input.
        file: String,
        /// Indent the JSON output.
        #[arg(long)]
        pretty: bool,
        /// No progress bar on stderr (it is drawn only when stderr is a
        /// terminal).
        #[arg(long, short)]
        quiet: bool,
        /// Also write SVG figures (and their data as JSON) into DIR: the
        /// (p_u, M_s) cloud, and for a scheduled job the law's gains
        /// beside each case's own optimum (each case is then also designed
        /// on its own); their paths go to stderr.
        #[arg(long, value_name = "DIR")]
        plot: Option<std::path::PathBuf>,
        /// The scheduling variable the gains figure is drawn against
        /// (default: the schedule's first).
        #[arg(long, value_name = "VARIABLE", requires = "plot")]
        gains_over: Option<String>,
    },
    /// The trade-off curve: one design per Ω₁ (or bandwidth cap) value
    /// beside Stein's estimate and the floor (JSON job); prints JSON.
    Sweep {
        /// Path of the job file, or `-` for standard input.
        file: String,
        /// Indent the JSON output.
        #[arg(long)]
        pretty: bool,
        /// No progress bar on stderr (it is drawn only when stderr is a
        /// terminal).
        #[arg(long, short)]
        quiet: bool,
    },
    /// Every outer search method (Nelder–Mead, multistart 5, particle swarm)
    /// on a suite of design problems: per problem the best known M and each
    /// method's gap, cost and time to within 0.1 %, and the Dolan–Moré
    /// performance profile; prints JSON.
    BenchOptimizers {
        /// The suite: all (default), demo_omega1, envelope, multi_model or
        /// smoke.
        #[arg(long)]
        suite: Option<String>,
        /// Indent the JSON output.
        #[arg(long)]
        pretty: bool,
        /// Also write `performance_profile.svg` into DIR (its path goes to
        /// stderr).
        #[arg(long, value_name = "DIR")]
        plot: Option<std::path::PathBuf>,
        /// No progress bar on stderr (it is drawn only when stderr is a
        /// terminal).
        #[arg(long, short)]
        quiet: bool,
    },
    /// Serve the gRPC API `waterbed.v1.WaterbedService` (with health and reflection)
    /// until SIGINT or SIGTERM, then drain. Logs go to stderr
    /// (`WATERBED_LOG=debug` for more).
    Serve {
        /// Address to listen on.
        #[arg(long, default_value = "127.0.0.1:50051")]
        addr: std::net::SocketAddr,
        /// Jobs computed at once (default: the machine's cores).
        #[arg(long)]
        workers: Option<usize>,
        /// Seconds in-flight calls may take to finish after a shutdown
        /// signal before they are cancelled.
        #[arg(long, default_value_t = 10.0)]
        drain_secs: f64,
    },
    /// Load test against a running server (or an in-process one): requests/s
    /// and p50/p99 latency of Analyze and Design with 1, 8 and 64 clients.
    Load {
        /// Server address; without it an in-process server is started on
        /// an ephemeral loopback port.
        #[arg(long)]
        addr: Option<String>,
        /// Seconds per (method, clients) cell.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// Comma-separated concurrent client counts.
        #[arg(long, default_value = "1,8,64")]
        clients: String,
        /// Also time an Envelope of this many synthetic X-59-sized
        /// conditions (0: skip).
        #[arg(long, default_value_t = 0)]
        envelope: usize,
    },
    /// Re-render SVG figures from a saved JSON file: figure data written by
    /// `--plot`, a design report, a fit-cloud job or output, an analyze or
    /// design job (computed first), or {"tradeoff": [...]}.
    Plot {
        /// The JSON file (`-` reads stdin).
        file: String,
        /// Directory for the SVG files.
        #[arg(long, value_name = "DIR")]
        out: std::path::PathBuf,
        /// Only these figures (comma-separated names, e.g. convergence,nyquist).
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// Stein curve OMEGA_1:OMEGA_A (rad/s) for cloud figures; repeatable.
        #[arg(long, value_name = "OMEGA_1:OMEGA_A")]
        stein: Vec<String>,
    },
    /// Analyse the built-in X-29-class loop and print a readable summary.
    Demo {
        /// Print the replies as JSON instead of the tables.
        #[arg(long)]
        json: bool,
        /// Directory for the figures of the run (default:
        /// `waterbed-demo` in the system's temporary directory).
        #[arg(long, value_name = "DIR")]
        figures: Option<std::path::PathBuf>,
    },
}

/// `waterbed limit …` subcommands.
#[derive(Debug, Subcommand)]
pub(crate) enum LimitCommand {
    /// Stein's Eq. 12c from --pu, --omega1, --omega-a; with --ms and two of
    /// those three, solves for the third.
    Stein {
        /// Σ Re p_u, rad/s.
        #[arg(long, allow_negative_numbers = true)]
        pu: Option<f64>,
        /// Performance bandwidth Ω₁, rad/s.
        #[arg(long, allow_negative_numbers = true)]
        omega1: Option<f64>,
        /// Available bandwidth Ω_a, rad/s.
        #[arg(long = "omega-a", allow_negative_numbers = true)]
        omega_a: Option<f64>,
        /// Target peak sensitivity M_s (absolute).
        #[arg(long, allow_negative_numbers = true)]
        ms: Option<f64>,
        /// Indent the JSON output.
        #[arg(long)]
        pretty: bool,
    },
    /// Mean trend and bounding lines of {"points": [{"p_u": .., "ms": ..}, ...]} (Figs. 7, 10).
    FitCloud {
        /// Path of the job file, or `-` for standard input.
        file: String,
        /// Indent the JSON output.
        #[arg(long)]
        pretty: bool,
        /// Also write the cloud figure (and its data) into DIR.
        #[arg(long, value_name = "DIR")]
        plot: Option<std::path::PathBuf>,
        /// Stein curve OMEGA_1:OMEGA_A (rad/s) in the figure; repeatable
        /// (default: Fig. 4(b)'s Ω_a = 40 with Ω₁ = 0.3, 1, 3, 10).
        #[arg(long, value_name = "OMEGA_1:OMEGA_A")]
        stein: Vec<String>,
    },
    /// Ideal (Eq. 11) and realizable (Eq. 16) prototype fits of {"loop": ...}.
    FitPrototype {
        /// Path of the job file, or `-` for standard input.
        file: String,
        /// Indent the JSON output.
        #[arg(long)]
        pretty: bool,
    },
    /// Rigorous M_s and M_t floors of {"plant": {"blocks": [...]}}.
    Floor {
        /// Path of the job file, or `-` for standard input.
        file: String,
        /// Indent the JSON output.
        #[arg(long)]
        pretty: bool,
    },
    /// Distance-to-limit report of {"loop", "plant"?, "hardware"?, "omega_1"?, "grid"?}.
    Report {
        /// Path of the job file, or `-` for standard input.
        file: String,
        /// Indent the JSON output.
        #[arg(long)]
        pretty: bool,
    },
}

/// A CLI failure: exit code 2 for bad input, 1 for anything else.
#[derive(Debug)]
pub struct CliError {
    /// Process exit code: 2 for bad input, 1 otherwise.
    pub code: u8,
    /// What went wrong, for stderr.
    pub message: String,
}

impl CliError {
    /// A bad-input error (exit code 2).
    pub fn input(message: impl Into<String>) -> Self {
        CliError {
            code: 2,
            message: message.into(),
        }
    }
}

impl From<crate::Error> for CliError {
    fn from(e: crate::Error) -> Self {
        let code = match e {
            crate::Error::Numerical { .. }
            | crate::Error::Cancelled { .. }
            | crate::Error::DeadlineExceeded { .. } => 1,
            _ => 2,
        };
        CliError {
            code,
            message: e.to_string(),
        }
    }
}

/// Reads a job file (or stdin for `-`).
pub(crate) fn read_input(path: &str) -> Result<String, CliError> {
    if path == "-" {
        let mut s = String::new();
        std::io::stdin()
            .read_to_string(&mut s)
            .map_err(|e| CliError::input(format!("stdin: {e}")))?;
        Ok(s)
    } else {
        std::fs::read_to_string(path).map_err(|e| CliError::input(format!("{path}: {e}")))
    }
}

/// Parses JSON into a job type, reporting serde's position and reason.
pub(crate) fn parse_json<T: serde::de::DeserializeOwned>(
    text: &str,
    what: &str,
) -> Result<T, CliError> {
    serde_json::from_str(text).map_err(|e| CliError::input(format!("{what}: invalid job: {e}")))
}

pub(crate) fn to_json<T: serde::Serialize>(value: &T, pretty: bool) -> Result<String, CliError> {
    let r = if pretty {
        serde_json::to_string_pretty(value)
    } else {
        serde_json::to_string(value)
    };
    r.map_err(|e| CliError {
        code: 1,
        message: format!("cannot serialise the report: {e}"),
    })
}

/// Runs one command; the binary maps the result to an exit code.
pub(crate) fn run(cli: Cli) -> Result<String, CliError> {
    match cli.command {
        Command::Analyze { file, pretty, plot } => {
            let text = read_input(&file)?;
            let job: AnalyzeJob = parse_job(&text, &file)?;
            let report = run_analyze(&job)?;
            if let Some(dir) = &plot {
                plot_analyze(&job, &report, dir)?;
            }
            to_json(&reply::analyze(&report)?, pretty)
        }
        Command::Design { file, pretty, plot } => {
            let job: DesignJob = parse_job(&read_input(&file)?, &file)?;
            let report = run_design(&job)?;
            if let Some(dir) = &plot {
                plot_design(&job, &report, dir)?;
            }
            to_json(&reply::design(&report)?, pretty)
        }
        Command::Plot {
            file,
            out,
            only,
            stein,
        } => run_plot(&file, &out, &only, &stein),
        Command::Limit { command } => run_limit(command),
        Command::Envelope {
            file,
            pretty,
            quiet,
            plot,
            gains_over,
        } => run_envelope(&file, pretty, quiet, plot.as_deref(), gains_over.as_deref()),
        Command::Sweep {
            file,
            pretty,
            quiet,
        } => {
            let job: SweepJob = parse_job(&read_input(&file)?, &file)?;
            let progress = Progress::on_stderr(job.sweep.values.len(), "designs", quiet);
            let out = run_sweep_job(&job, &crate::design::RunControl::new(), |_| progress.tick());
            progress.finish();
            to_json(&reply::sweep(&out?)?, pretty)
        }
        Command::BenchOptimizers {
            suite,
            pretty,
            plot,
            quiet,
        } => run_bench_optimizers(BenchJob { suite }, pretty, plot.as_deref(), quiet),
        Command::Serve {
            addr,
            workers,
            drain_secs,
        } => serve::run_serve(addr, workers, drain_secs),
        Command::Load {
            addr,
            seconds,
            clients,
            envelope,
        } => serve::run_load(addr.as_deref(), seconds, &clients, envelope),
        Command::Demo { json, figures } => demo::run_demo(json, figures),
    }
}

/// `waterbed envelope FILE`: the JSON report, with the figures (and the
/// independent designs a scheduled job's gains figure needs) only when
/// `--plot DIR` is given.
fn run_envelope(
    file: &str,
    pretty: bool,
    quiet: bool,
    plot: Option<&std::path::Path>,
    gains_over: Option<&str>,
) -> Result<String, CliError> {
    let job: EnvelopeJob = parse_job(&read_input(file)?, file)?;
    if let Some(dir) = plot {
        let out = plot_envelope(&job, dir, gains_over, quiet)?;
        return to_json(&reply::envelope(&out)?, pretty);
    }
    let progress = Progress::on_stderr(job.cases.len(), "cases", quiet);
    // Only a scheduled law's design reports outer iterations.
    let control = crate::design::RunControl::new().with_progress(progress.design_hook("cases"));
    let out = run_envelope_job_with(&job, &control, |_| progress.tick());
    progress.finish();
    to_json(&reply::envelope(&out?)?, pretty)
}

/// `waterbed bench-optimizers`: the runs and the summary, the profile
/// figure with `--plot`.
fn run_bench_optimizers(
    job: BenchJob,
    pretty: bool,
    plot: Option<&std::path::Path>,
    quiet: bool,
) -> Result<String, CliError> {
    let runs = bench_suite(job.suite_name()?)?.len() * bench_methods().len();
    let progress = Progress::on_stderr(runs, "designs", quiet);
    let out = run_bench(&job, &crate::design::RunControl::new(), |_| progress.tick());
    progress.finish();
    let out = out?;
    if let Some(dir) = plot {
        plot_bench(&out, dir)?;
    }
    to_json(&reply::bench(&out)?, pretty)
}

fn run_limit(command: LimitCommand) -> Result<String, CliError> {
    fn job<T: serde::de::DeserializeOwned>(file: &str) -> Result<T, CliError> {
        parse_json(&read_input(file)?, file)
    }
    match command {
        LimitCommand::Stein {
            pu,
            omega1,
            omega_a,
            ms,
            pretty,
        } => {
            let job = SteinJob {
                p_u: pu,
                omega_1: omega1,
                omega_a,
                ms,
            };
            to_json(
                &reply::stein(&run_stein(&job).map_err(stein_flags)?)?,
                pretty,
            )
        }
        LimitCommand::FitCloud {
            file,
            pretty,
            plot,
            stein,
        } => {
            let job: FitCloudJob = parse_job(&read_input(&file)?, &file)?;
            let fit = run_fit_cloud(&job)?;
            if let Some(dir) = &plot {
                plot_fit_cloud(&job, &fit, &stein_curves(&stein)?, dir)?;
            }
            to_json(&reply::fit_cloud(&fit)?, pretty)
        }
        LimitCommand::FitPrototype { file, pretty } => {
            let job: crate::job::FitPrototypeJob = parse_job(&read_input(&file)?, &file)?;
            to_json(&reply::fit_prototype(&run_fit_prototype(&job)?)?, pretty)
        }
        LimitCommand::Floor { file, pretty } => {
            to_json(&reply::floor(&run_floor(&job(&file)?)?)?, pretty)
        }
        LimitCommand::Report { file, pretty } => to_json(
            &reply::limit_report(&run_limit_report(&job(&file)?)?)?,
            pretty,
        ),
    }
}

/// Stein's job fields renamed to the flags that set them, so the message
/// names what the user typed (`omega_a` → `--omega-a`; a list such as
/// `p_u, omega_1` part by part).
fn stein_flags(e: crate::Error) -> crate::Error {
    let flag = |field: &str| {
        match field {
            "p_u" => "--pu",
            "omega_1" => "--omega1",
            "omega_a" => "--omega-a",
            "ms" => "--ms",
            other => other,
        }
        .to_string()
    };
    let rename = |field: String| field.split(", ").map(flag).collect::<Vec<_>>().join(", ");
    match e {
        crate::Error::InvalidInput { field, reason } => {
            crate::Error::invalid(rename(field), reason)
        }
        crate::Error::Precondition { field, reason } => {
            crate::Error::precondition(rename(field), reason)
        }
        other => other,
    }
}

/// Entry point used by `main`.
pub fn main_with_args<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match run(cli) {
        Ok(out) => {
            use std::io::Write;
            // A reader that went away (`| head`) is not our failure.
            if !out.is_empty() {
                let mut stdout = std::io::stdout().lock();
                if let Err(e) = writeln!(stdout, "{out}").and_then(|()| stdout.flush()) {
                    if e.kind() != std::io::ErrorKind::BrokenPipe {
                        eprintln!("error: cannot write the output: {e}");
                        return ExitCode::from(1);
                    }
                }
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {}", e.message);
            ExitCode::from(e.code)
        }
    }
}

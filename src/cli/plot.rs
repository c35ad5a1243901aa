//! `--plot DIR` of `analyze`, `design`, `envelope` and `limit fit-cloud`, and
//! `waterbed plot FILE.json --out DIR`: SVG figures ([`crate::plot`]).
//!
//! `--plot DIR` writes the figures of the run as `DIR/<name>.svg` and their
//! data as `DIR/<command>.figures.json`, and prints the paths to stderr
//! (stdout keeps the JSON report). `waterbed plot` reads, by its keys:
//! - figure data saved by `--plot` (`"format": "waterbed-figures/1"`):
//!   re-rendered without recomputing;
//! - a design report (`"trace"`): the convergence figures;
//! - `{"runs": [{"label": .., "report": <design report>}, ...]}`: the
//!   convergence of several designs (e.g. one per optimizer), one line each;
//! - a fit-cloud job (`{"points": [...]}`): fitted, then the cloud figure;
//!   a fit-cloud output (`"mean"`, `"lower"`, `"upper"`): its lines only;
//! - an analyze job (`"loop"`) or a design job (`"plant"`, `"design"`):
//!   computed, then plotted;
//! - `{"tradeoff": [{"omega_1", "ms"?, "stein"?, "floor"?}, ...]}`, or the
//!   output of `waterbed sweep` over Ω₁ (a JSON array of points): the
//!   trade-off curve.

use std::path::Path;

use serde::Deserialize;

use super::progress::Progress;
use super::{parse_json, read_input, CliError};
use crate::design::{DesignReport, EnvelopeOutcome, RunControl};
use crate::job::{
    run_independent, run_prepared, AnalyzeJob, AnalyzeOutput, DesignJob, EnvelopeJob, FitCloudJob,
};
use crate::limits::{fit_cloud, CloudFit};
use crate::plot::{
    analysis_figure_data, cloud_data, design_figure_data, envelope_figure_data, render_cloud,
    render_convergence, tradeoff_figure, write_figure_data, write_figures, CloudData,
    CloudLineData, ConvergenceData, DesignTrace, Figure, FigureData, SteinCurve, TracePoint,
    TradeoffPoint, STEIN_FIG4B,
};

/// Parses `--stein OMEGA_1:OMEGA_A` values (rad/s); none gives Stein's
/// Fig. 4(b) curves.
pub(crate) fn stein_curves(specs: &[String]) -> Result<Vec<SteinCurve>, CliError> {
    if specs.is_empty() {
        return Ok(STEIN_FIG4B.to_vec());
    }
    specs
        .iter()
        .map(|s| {
            let bad = || {
                CliError::input(format!(
                    "--stein: {s:?} is not OMEGA_1:OMEGA_A (two positive numbers in rad/s, e.g. 3:40)"
                ))
            };
            let (a, b) = s.split_once(':').ok_or_else(bad)?;
            let o1: f64 = a.trim().parse().map_err(|_| bad())?;
            let oa: f64 = b.trim().parse().map_err(|_| bad())?;
            if !(o1.is_finite() && o1 >= 0.0 && oa.is_finite() && oa > 0.0) {
                return Err(bad());
            }
            Ok(SteinCurve {
                omega_1: o1,
                omega_a: oa,
            })
        })
        .collect()
}

fn keep(figures: Vec<Figure>, only: &[String]) -> Result<Vec<Figure>, CliError> {
    if only.is_empty() {
        return Ok(figures);
    }
    for name in only {
        if !figures.iter().any(|f| &f.name == name) {
            let have: Vec<&str> = figures.iter().map(|f| f.name.as_str()).collect();
            return Err(CliError::input(format!(
                "--only: no figure {name:?} in this input (it has: {})",
                have.join(", ")
            )));
        }
    }
    Ok(figures
        .into_iter()
        .filter(|f| only.contains(&f.name))
        .collect())
}

fn write(
    dir: &Path,
    figures: &[Figure],
    data: Option<(&str, &FigureData)>,
) -> Result<(), CliError> {
    for p in write_figures(dir, figures)? {
        eprintln!("wrote {}", p.display());
    }
    if let Some((stem, data)) = data {
        let p = write_figure_data(dir, stem, data)?;
        eprintln!("wrote {}", p.display());
    }
    for f in figures {
        for w in &f.warnings {
            eprintln!("warning: {}: {w}", f.name);
        }
    }
    Ok(())
}

fn analyze_data(job: &AnalyzeJob, out: &AnalyzeOutput) -> Result<FigureData, CliError> {
    let (o1, oa) = match &out.limit {
        Some(r) => (Some(r.omega_1), r.omega_a.value_for_stein),
        None => (None, None),
    };
    if job.loop_spec.is_discrete() {
        let l = job.loop_spec.to_discrete_loop("loop")?;
        return Ok(analysis_figure_data(&l, &out.analysis, o1, oa)?);
    }
    let l = job.loop_spec.to_open_loop("loop")?;
    Ok(analysis_figure_data(&l, &out.analysis, o1, oa)?)
}

/// `waterbed analyze --plot DIR`: `sensitivity`, `nyquist` and `nichols` (Ω₁ and Ω_a
/// from the limit section when the job has limits), on the unit circle for
/// a discrete loop.
pub(crate) fn plot_analyze(
    job: &AnalyzeJob,
    out: &AnalyzeOutput,
    dir: &Path,
) -> Result<(), CliError> {
    let data = analyze_data(job, out)?;
    write(dir, &data.render()?, Some(("analyze", &data)))
}

/// `waterbed design --plot DIR`: `sensitivity`, `nyquist`, `nichols` of the designed
/// loop, `convergence` and `convergence_time`.
pub(crate) fn plot_design(
    job: &DesignJob,
    report: &DesignReport,
    dir: &Path,
) -> Result<(), CliError> {
    let problem = job.to_problem()?;
    let data = design_figure_data(&problem, report)?;
    write(dir, &data.render()?, Some(("design", &data)))
}

/// `waterbed envelope FILE --plot DIR [--gains-over VARIABLE]`: runs the
/// job (progress on stderr unless `quiet`) and writes `cloud` and, for a
/// scheduled job, `gains` over `variable` (default: the law's first), for
/// which every case is also designed on its own; returns the job's
/// outcome. An unknown `variable` is refused before anything runs.
pub(crate) fn plot_envelope(
    job: &EnvelopeJob,
    dir: &Path,
    variable: Option<&str>,
    quiet: bool,
) -> Result<EnvelopeOutcome, CliError> {
    let prepared = job.prepare()?;
    prepared
        .check_gains_variable(variable)
        .map_err(|e| CliError::input(format!("--gains-over: {e}")))?;
    let workers = job.worker_count();
    let progress = Progress::on_stderr(job.cases.len(), "cases", quiet);
    // Only a scheduled law's design reports outer iterations.
    let control = RunControl::new().with_progress(progress.design_hook("cases"));
    let out = run_prepared(&prepared, workers, &control, |_| progress.tick());
    progress.finish();
    let out = out?;
    let independent = if prepared.draws_gains() {
        let progress = Progress::on_stderr(job.cases.len(), "cases on their own", quiet);
        let own = run_independent(&prepared, workers, &control, |_| progress.tick());
        progress.finish();
        Some(own?)
    } else {
        None
    };
    let data = envelope_figure_data(&prepared, &out, independent.as_ref(), variable)?;
    write(dir, &data.render()?, Some(("envelope", &data)))?;
    Ok(out)
}

/// `waterbed bench-optimizers --plot DIR`: `performance_profile`.
pub(crate) fn plot_bench(out: &crate::job::BenchOutcome, dir: &Path) -> Result<(), CliError> {
    let figure = crate::plot::profile_figure(&out.profile)?;
    write(dir, &[figure], None)
}

/// `waterbed limit fit-cloud --plot DIR`: `cloud`.
pub(crate) fn plot_fit_cloud(
    job: &FitCloudJob,
    fit: &CloudFit,
    stein: &[SteinCurve],
    dir: &Path,
) -> Result<(), CliError> {
    let data = FigureData {
        cloud: Some(cloud_data(&job.points, Some(fit), stein)?),
        ..FigureData::default()
    };
    write(dir, &data.render()?, Some(("fit-cloud", &data)))
}

/// A saved design report: only what the convergence figures need.
#[derive(Deserialize)]
struct SavedReport {
    trace: Vec<TracePoint>,
    #[serde(default)]
    ms: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SavedRun {
    label: String,
    report: SavedReport,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SavedRuns {
    runs: Vec<SavedRun>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TradeoffFile {
    tradeoff: Vec<TradeoffPoint>,
}

/// The fields of a `waterbed sweep` point that the trade-off figure uses.
#[derive(Deserialize)]
struct SavedSweepPoint {
    omega_1: f64,
    bandwidth_cap: f64,
    #[serde(default)]
    ms: Option<f64>,
    #[serde(default)]
    stein_ms: Option<f64>,
    #[serde(default)]
    floor: Option<f64>,
}

/// The trade-off points of a sweep over Ω₁ (one bandwidth cap); a sweep of
/// the cap has no Ω₁ axis and is refused.
fn sweep_tradeoff(text: &str, file: &str) -> Result<Vec<TradeoffPoint>, CliError> {
    let points: Vec<SavedSweepPoint> = parse_json(text, file)?;
    let cap = points.first().map(|p| p.bandwidth_cap);
    if points.iter().any(|p| Some(p.bandwidth_cap) != cap) {
        return Err(CliError::input(format!(
            "{file}: a sweep of bandwidth_cap has no Ω₁ trade-off figure (sweep omega_1)"
        )));
    }
    Ok(points
        .into_iter()
        .map(|p| TradeoffPoint {
            omega_1: p.omega_1,
            ms: p.ms,
            stein: p.stein_ms,
            floor: p.floor,
        })
        .collect())
}

#[derive(Deserialize)]
struct SavedLine {
    a: f64,
    b: f64,
    #[serde(default)]
    omega_1: Option<f64>,
    omega_a: f64,
}

#[derive(Deserialize)]
struct SavedCloudFit {
    mean: SavedLine,
    lower: SavedLine,
    upper: SavedLine,
}

fn convergence(title: &str, designs: Vec<DesignTrace>) -> Result<Vec<Figure>, CliError> {
    Ok(render_convergence(&ConvergenceData {
        title: title.into(),
        designs,
    })?)
}

/// `waterbed plot FILE --out DIR [--only NAMES] [--stein O1:OA ...]`.
pub(crate) fn run_plot(
    file: &str,
    out: &Path,
    only: &[String],
    stein: &[String],
) -> Result<String, CliError> {
    let text = read_input(file)?;
    let value: serde_json::Value = parse_json(&text, file)?;
    if value.is_array() {
        let figures = keep(vec![tradeoff_figure(&sweep_tradeoff(&text, file)?)?], only)?;
        write(out, &figures, None)?;
        return Ok(String::new());
    }
    let Some(obj) = value.as_object() else {
        return Err(CliError::input(format!(
            "{file}: expected a JSON object (figure data, design report, job or tradeoff file)"
        )));
    };
    let (figures, data) = if let Some(figures) = saved_figures(obj, &text, file, stein)? {
        (figures, None)
    } else if let Some(computed) = computed_figures(obj, &text, file, stein)? {
        computed
    } else {
        return Err(not_plottable(file));
    };
    let figures = keep(figures, only)?;
    let data = data
        .as_ref()
        .filter(|_| only.is_empty())
        .map(|(s, d)| (*s, d));
    write(out, &figures, data)?;
    Ok(String::new())
}

/// The error for an object `waterbed plot` has no figures for.
fn not_plottable(file: &str) -> CliError {
    CliError::input(format!(
        concat!(
            "{}: not figure data (\"format\"), a design report (\"trace\"), {{\"runs\": [...]}}, ",
            "a fit-cloud job or output, an analyze job (\"loop\"), a design job (\"plant\", \"design\") ",
            "or {{\"tradeoff\": [...]}}"
        ),
        file
    ))
}

/// The figures of an object that already holds their data (figure data, a
/// trade-off file, design reports, a fit-cloud output); `None` for any other
/// object.
fn saved_figures(
    obj: &serde_json::Map<String, serde_json::Value>,
    text: &str,
    file: &str,
    stein: &[String],
) -> Result<Option<Vec<Figure>>, CliError> {
    let has = |k: &str| obj.contains_key(k);
    let figures = if has("format") {
        let d: FigureData = parse_json(text, file)?;
        d.render()?
    } else if has("tradeoff") {
        let t: TradeoffFile = parse_json(text, file)?;
        vec![tradeoff_figure(&t.tradeoff)?]
    } else if has("runs") {
        let r: SavedRuns = parse_json(text, file)?;
        convergence(
            "Design convergence",
            r.runs
                .into_iter()
                .map(|r| DesignTrace {
                    label: r.label,
                    trace: r.report.trace,
                    final_ms: r.report.ms,
                })
                .collect(),
        )?
    } else if has("trace") {
        let r: SavedReport = parse_json(text, file)?;
        convergence(
            "Design convergence",
            vec![DesignTrace {
                label: String::new(),
                trace: r.trace,
                final_ms: r.ms,
            }],
        )?
    } else if has("mean") && has("lower") && has("upper") {
        vec![fitted_lines_figure(parse_json(text, file)?, stein)?]
    } else {
        return Ok(None);
    };
    Ok(Some(figures))
}

/// The cloud figure of a fit-cloud output: its three lines (Eq. 12c, rad/s)
/// and the Stein curves, without points.
fn fitted_lines_figure(f: SavedCloudFit, stein: &[String]) -> Result<Figure, CliError> {
    let line = |name: &str, l: SavedLine| CloudLineData {
        name: name.into(),
        a: l.a,
        b: l.b,
        omega_1: l.omega_1,
        omega_a: l.omega_a,
    };
    let d = CloudData {
        title: "Fitted Eq. 12c lines (cf. Grauer Figs. 7, 10)".into(),
        points: Vec::new(),
        lines: vec![
            line("mean", f.mean),
            line("lower", f.lower),
            line("upper", f.upper),
        ],
        stein: stein_curves(stein)?,
    };
    Ok(render_cloud(&d)?)
}

/// Figures computed from a job, with their data and the stem of its file.
type Computed = (Vec<Figure>, Option<(&'static str, FigureData)>);

/// The figures of a job (fit-cloud, analyze or design), computed first, with
/// the figure data and the stem of its file; `None` for any other object.
fn computed_figures(
    obj: &serde_json::Map<String, serde_json::Value>,
    text: &str,
    file: &str,
    stein: &[String],
) -> Result<Option<Computed>, CliError> {
    let has = |k: &str| obj.contains_key(k);
    let (stem, d) = if has("points") {
        let job: FitCloudJob = parse_json(text, file)?;
        let fit = fit_cloud(&job.points)?;
        let d = FigureData {
            cloud: Some(cloud_data(&job.points, Some(&fit), &stein_curves(stein)?)?),
            ..FigureData::default()
        };
        ("fit-cloud", d)
    } else if has("loop") {
        let job: AnalyzeJob = parse_json(text, file)?;
        let report = super::run_analyze(&job)?;
        ("analyze", analyze_data(&job, &report)?)
    } else if has("plant") && has("design") {
        let job: DesignJob = parse_json(text, file)?;
        let report = super::run_design(&job)?;
        ("design", design_figure_data(&job.to_problem()?, &report)?)
    } else {
        return Ok(None);
    };
    let figs = d.render()?;
    Ok(Some((figs, Some((stem, d)))))
}

//! `waterbed demo`: the whole product on built-in X-29-class data. It starts
//! the gRPC server in-process on an ephemeral loopback port and acts as its
//! client: Analyze (the hand-tuned loop and its distance to the limit),
//! DesignStream (live progress, then the optimized controller) and a small
//! Envelope of built-in flight conditions (p_u ≈ 0.5 … 5 rad/s) with its
//! point-cloud fit; it prints a readable summary (or, with `--json`, the
//! replies as JSON) and exits 0. The models are [`crate::job::examples`].

use std::io::Write as _;

use serde_json::Value;
use tonic::transport::Channel;

use super::render::{
    render_case, render_case_header, render_design, render_envelope_summary, render_limit,
    render_progress, render_table,
};
use super::serve::{connect, runtime, start_in_process};
use super::{to_json, CliError};
use crate::job::examples::{
    demo_design_job, demo_digital_loop_spec, demo_hardware, demo_loop_spec, pi_lead2,
    synthetic_envelope, synthetic_scheduled_envelope, DEMO_BANDWIDTH_CAP, DEMO_CONTROLLER,
    DEMO_ENVELOPE_CASES, DEMO_OMEGA_1, ENVELOPE_BANDWIDTH_CAP,
};
use crate::plot::step::{step_figure, StepCurve};
use crate::service::json::reply_to_json;
use crate::service::pb::waterbed_service_client::WaterbedServiceClient;
use crate::service::{convert, pb, ServerConfig};

fn rpc(method: &'static str) -> impl Fn(tonic::Status) -> CliError {
    move |s| CliError {
        code: 1,
        message: format!("{method}: {} ({:?})", s.message(), s.code()),
    }
}

/// The demo's replies, for `--json`, each in protobuf's JSON mapping
/// ([`reply_to_json`]); their figures are left out (`figures` lists the SVG
/// files written instead).
#[derive(serde::Serialize)]
struct DemoOutput {
    analysis: Value,
    design_progress: Vec<Value>,
    design: Value,
    envelope_cases: Vec<Value>,
    envelope: Option<Value>,
    /// The same conditions under one gain law (linear in q̄ and Mach).
    scheduled_cases: Vec<Value>,
    /// Its summary, with the law's table.
    scheduled: Option<Value>,
    /// The hand-tuned and the designed controller run at 40 Hz (Tustin
    /// controller, zero-order-hold plant, the delay as one sample).
    digital: Vec<Value>,
    /// The SVG files written.
    figures: Vec<String>,
}

/// `msg` (message `name`) as JSON, a failure being the CLI's own.
fn reply<M: prost::Message>(name: &str, msg: &M) -> Result<Value, CliError> {
    reply_to_json(name, msg).map_err(|e| CliError {
        code: 1,
        message: format!("cannot write the {name} as JSON: {e}"),
    })
}

/// Prints a line now (the demo shows progress live), unless `quiet`.
fn say(quiet: bool, text: &str) {
    if !quiet {
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{text}");
        let _ = out.flush();
    }
}

/// Writes the figures of one reply as `<dir>/<prefix>_<name>.svg`.
fn save(
    dir: &std::path::Path,
    prefix: &str,
    figures: &[pb::Figure],
    saved: &mut Vec<String>,
) -> Result<(), CliError> {
    std::fs::create_dir_all(dir).map_err(|e| CliError {
        code: 1,
        message: format!("{}: cannot create the figure folder: {e}", dir.display()),
    })?;
    for f in figures {
        let path = dir.join(format!("{prefix}_{}.svg", f.name));
        std::fs::write(&path, &f.svg).map_err(|e| CliError {
            code: 1,
            message: format!("{}: cannot write: {e}", path.display()),
        })?;
        saved.push(path.display().to_string());
    }
    Ok(())
}

pub(super) fn run_demo(
    json: bool,
    figures: Option<std::path::PathBuf>,
) -> Result<String, CliError> {
    let dir = figures.unwrap_or_else(|| std::env::temp_dir().join("waterbed-demo"));
    let mut saved = Vec::new();
    runtime()?.block_on(async {
        let (addr, _stop) = start_in_process(ServerConfig::default()).await?;
        let mut client = WaterbedServiceClient::new(connect(&addr.to_string()).await?);
        say(json, &format!(
            "waterbed demo — in-process gRPC server on {addr}; X-29-class pitch loop (PI + 2nd-order lead, Eq. 13 actuator, 25 ms delay)"
        ));
        say(json, &"=".repeat(100));
        let analysis = analyze_hand_tuned(&mut client, json, &dir, &mut saved).await?;
        let (progress, design) =
            design_live(&mut client, json, &dir, &mut saved, analysis.ms).await?;
        compare_steps(&analysis, &design, json, &dir, &mut saved)?;
        let digital = digital_live(&mut client, json, &analysis, &design).await?;
        let (cases, summary) = envelope_live(&mut client, json, &dir, &mut saved).await?;
        let (law_cases, law) = scheduled_live(&mut client, json, &dir, &mut saved, &cases).await?;
        say(json, &format!("\nFigures of this run ({}): {}", dir.display(), saved.join(", ")));
        if json {
            return to_json(
                &DemoOutput {
                    analysis: reply("AnalyzeResponse", &analysis)?,
                    design_progress: progress
                        .iter()
                        .map(|p| reply("DesignProgress", p))
                        .collect::<Result<_, _>>()?,
                    design: reply("DesignResponse", &design)?,
                    envelope_cases: cases
                        .iter()
                        .map(|c| reply("CaseResult", c))
                        .collect::<Result<_, _>>()?,
                    envelope: summary
                        .as_ref()
                        .map(|s| reply("EnvelopeSummary", s))
                        .transpose()?,
                    scheduled_cases: law_cases
                        .iter()
                        .map(|c| reply("CaseResult", c))
                        .collect::<Result<_, _>>()?,
                    scheduled: law
                        .as_ref()
                        .map(|s| reply("EnvelopeSummary", s))
                        .transpose()?,
                    digital: digital
                        .iter()
                        .map(|d| reply("AnalyzeResponse", d))
                        .collect::<Result<_, _>>()?,
                    figures: saved,
                },
                true,
            );
        }
        Ok(String::new())
    })
}

/// The Analyze reply of the hand-tuned loop with its limit section, printed
/// (unless `quiet`) and its figures saved as `hand_tuned_*.svg`.
async fn analyze_hand_tuned(
    client: &mut WaterbedServiceClient<Channel>,
    quiet: bool,
    dir: &std::path::Path,
    saved: &mut Vec<String>,
) -> Result<pb::AnalyzeResponse, CliError> {
    let hw = demo_hardware();
    let mut analysis = client
        .analyze(pb::AnalyzeRequest {
            r#loop: Some(convert::loop_message(&demo_loop_spec())),
            grid: None,
            limits: Some(pb::AnalyzeLimits {
                actuator_bandwidth: hw.actuator_bandwidth,
                structural_mode: hw.structural_mode,
                sample_rate_hz: hw.sample_rate_hz,
                ..Default::default()
            }),
            plots: true,
            disk_skews: Vec::new(),
            requirements: None,
            time_response: Some(demo_step()),
        })
        .await
        .map_err(rpc("Analyze"))?
        .into_inner();
    save(
        dir,
        "hand_tuned",
        &std::mem::take(&mut analysis.figures),
        saved,
    )?;
    say(
        quiet,
        &format!(
            "Analyze (hand-tuned controller)\n{}",
            render_table(&analysis)
        ),
    );
    if let Some(l) = &analysis.limit {
        say(quiet, &render_limit(l));
    }
    Ok(analysis)
}

/// The hand-tuned and the designed controller run digitally at the demo's
/// 40 Hz (see [`demo_digital_loop_spec`]), analysed on the unit circle:
/// what sampling and one sample of computation cost in M_s against the
/// continuous loops, printed (unless `quiet`).
async fn digital_live(
    client: &mut WaterbedServiceClient<Channel>,
    quiet: bool,
    hand: &pb::AnalyzeResponse,
    design: &pb::DesignResponse,
) -> Result<Vec<pb::AnalyzeResponse>, CliError> {
    let rate = demo_hardware().sample_rate_hz.unwrap_or(40.0);
    let (kp, ki, z, p) = DEMO_CONTROLLER;
    let designed = design.controller.as_ref().ok_or_else(|| CliError {
        code: 1,
        message: "the design report has no controller".into(),
    })?;
    let designed = pi_lead2(
        designed.kp,
        designed.ki,
        designed.lead_zero.unwrap_or(1.0),
        designed.lead_pole.unwrap_or(1.0),
    );
    say(quiet, &format!(
        "\nAt {rate} Hz (Tustin controller, zero-order-hold plant, the 25 ms delay as one sample), on the unit circle:"
    ));
    let mut out = Vec::new();
    for (label, controller, continuous) in [
        ("hand-tuned", pi_lead2(kp, ki, z, p), hand.ms),
        ("optimal design", designed, design.ms),
    ] {
        let r = client
            .analyze(pb::AnalyzeRequest {
                r#loop: Some(convert::loop_message(&demo_digital_loop_spec(
                    controller, rate,
                ))),
                ..Default::default()
            })
            .await
            .map_err(rpc("Analyze"))?
            .into_inner();
        let bode = r
            .bode_integral
            .as_ref()
            .map(|b| {
                format!(
                    "discrete Bode integral {:.6} vs Σ ln|λᵤ| {:.6}",
                    b.numeric, b.theory
                )
            })
            .unwrap_or_default();
        say(quiet, &format!(
            "  {label:<15} M_s {:.4} (continuous {continuous:.4}, {:+.1} %), closed loop {}, {bode}",
            r.ms,
            100.0 * (r.ms / continuous - 1.0),
            if r.closed_loop_stable { "stable" } else { "UNSTABLE" },
        ));
        out.push(r);
    }
    // The gains designed for the sampled-data loop itself: the plant
    // sampled behind a hold, its 25 ms delay replaced by the one sample.
    let mut job = demo_design_job()?;
    if let Some(p) = job.plant.as_mut() {
        p.blocks
            .retain(|b| !matches!(b, crate::lti::BlockSpec::Delay(_)));
    }
    job.implementation = Some(crate::job::digital::Implementation {
        sample_rate_hz: rate,
        discretization: Default::default(),
        computation_delay_samples: 1,
    });
    let digital = client
        .design(convert::design_request(&job))
        .await
        .map_err(rpc("Design"))?
        .into_inner();
    let stable = digital
        .analysis
        .as_ref()
        .is_some_and(|a| a.closed_loop_stable);
    say(quiet, &format!(
        "  {:<15} M_s {:.4} (continuous design {:.4}, {:+.1} %), closed loop {}: the gains designed for the {rate} Hz loop (Design with implementation)",
        "digital design",
        digital.ms,
        design.ms,
        100.0 * (digital.ms / design.ms - 1.0),
        if stable { "stable" } else { "UNSTABLE" },
    ));
    if let Some(a) = digital.analysis.clone() {
        out.push(a);
    }
    Ok(out)
}

/// The demo's step responses: 5 s at the default step; the hand-tuned
/// loop's first block is its controller.
fn demo_step() -> pb::TimeResponseSpec {
    pb::TimeResponseSpec {
        t_final: 5.0,
        dt: None,
        controller_blocks: Some(1),
        max_error: None,
    }
}

/// The step responses of the optimal design beside the hand-tuned loop's:
/// printed (unless `quiet`) and drawn as `step_responses.svg`.
fn compare_steps(
    hand: &pb::AnalyzeResponse,
    design: &pb::DesignResponse,
    quiet: bool,
    dir: &std::path::Path,
    saved: &mut Vec<String>,
) -> Result<(), CliError> {
    let curves: Vec<StepCurve> = [
        ("hand-tuned", hand.time_response.as_ref()),
        ("optimal design", design.time_response.as_ref()),
    ]
    .into_iter()
    .filter_map(|(label, t)| t.map(|t| step_curve(label, t)))
    .collect();
    for (label, t) in [
        ("hand-tuned", hand.time_response.as_ref()),
        ("optimal", design.time_response.as_ref()),
    ] {
        if let Some(line) = t.map(|t| render_step(label, t)) {
            say(quiet, &line);
        }
    }
    if curves.is_empty() {
        return Ok(());
    }
    let figure = step_figure(&curves).map_err(|e| CliError {
        code: 1,
        message: format!("step-response figure: {e}"),
    })?;
    save(
        dir,
        "compare",
        &crate::service::figures::to_pb(&[figure]),
        saved,
    )
}

/// A reply's reference response and actuator demand as figure data.
fn step_curve(label: &str, t: &pb::TimeResponse) -> StepCurve {
    let reference = t.reference.clone().unwrap_or_default();
    StepCurve {
        label: label.to_string(),
        t: t.t.clone(),
        y: reference.y,
        u: t.actuator.as_ref().map(|a| a.u.clone()).unwrap_or_default(),
        final_value: reference.final_value,
    }
}

/// One line of step-response metrics.
fn render_step(label: &str, t: &pb::TimeResponse) -> String {
    let r = t.reference.clone().unwrap_or_default();
    let load = t.input_disturbance.clone().unwrap_or_default();
    let (u_peak, u_rate) = t
        .actuator
        .as_ref()
        .map_or((f64::NAN, f64::NAN), |a| (a.peak, a.peak_rate));
    format!(
        "  step ({label}): rise {:.3} s, overshoot {:.1} %, settling {:.2} s, IAE {:.3} s; \
         load step peak {:.3} settling {:.2} s; actuator peak {:.3}, rate {:.1}/s \
         (error ≤ {:.1e})",
        r.rise_time,
        r.overshoot_pct,
        r.settling_time,
        r.iae,
        load.peak,
        load.settling_time,
        u_peak,
        u_rate,
        t.error_estimate
    )
}

/// The progress events and the report of the demo's DesignStream, the
/// improving iterations printed live (unless `quiet`) and the report beside
/// the hand-tuned `hand_ms`; its figures are saved as `design_*.svg`.
async fn design_live(
    client: &mut WaterbedServiceClient<Channel>,
    quiet: bool,
    dir: &std::path::Path,
    saved: &mut Vec<String>,
    hand_ms: f64,
) -> Result<(Vec<pb::DesignProgress>, pb::DesignResponse), CliError> {
    say(quiet, &format!(
        "DesignStream: PI + 2nd-order lead, cap {DEMO_BANDWIDTH_CAP} rad/s, Ω₁ = {DEMO_OMEGA_1} rad/s (live; iterations that improve the best design)"
    ));
    let mut request = convert::design_request(&demo_design_job()?);
    request.plots = true;
    request.time_response = Some(pb::TimeResponseSpec {
        controller_blocks: None,
        ..demo_step()
    });
    let mut stream = client
        .design_stream(pb::DesignStreamRequest::from(request))
        .await
        .map_err(rpc("DesignStream"))?
        .into_inner();
    let (mut progress, mut design) = (Vec::new(), None::<pb::DesignResponse>);
    let mut shown_ms = None;
    while let Some(ev) = stream.message().await.map_err(rpc("DesignStream"))? {
        match ev.event {
            Some(pb::design_stream_response::Event::Progress(p)) => {
                // Only the iterations that improve the best design.
                if p.ms != shown_ms {
                    say(quiet, &render_progress(&p));
                    shown_ms = p.ms;
                }
                progress.push(p);
            }
            Some(pb::design_stream_response::Event::Report(r)) => design = Some(r),
            None => {}
        }
    }
    let mut design = design.ok_or_else(|| CliError {
        code: 1,
        message: "DesignStream ended without a report".into(),
    })?;
    say(
        quiet,
        &format!("  … {} progress events in all", progress.len()),
    );
    save(dir, "design", &std::mem::take(&mut design.figures), saved)?;
    say(quiet, &render_design(&design, hand_ms));
    Ok((progress, design))
}

/// The case results and the summary of a small built-in envelope, each case
/// printed as it finishes (unless `quiet`); the cloud figure is saved as
/// `envelope_cloud.svg`.
async fn envelope_live(
    client: &mut WaterbedServiceClient<Channel>,
    quiet: bool,
    dir: &std::path::Path,
    saved: &mut Vec<String>,
) -> Result<(Vec<pb::CaseResult>, Option<pb::EnvelopeSummary>), CliError> {
    say(quiet, &format!(
        "\nEnvelope: {DEMO_ENVELOPE_CASES} built-in flight conditions, p_u 0.5–5 rad/s, each designed (pi_lead, cap {ENVELOPE_BANDWIDTH_CAP} rad/s), in parallel"
    ));
    say(quiet, &render_case_header());
    let job = synthetic_envelope(DEMO_ENVELOPE_CASES, 0.5, 5.0)?;
    let mut request = convert::envelope_request(&job);
    request.plots = true;
    let (cases, mut summary) =
        envelope_events(client, request, |c| say(quiet, &render_case(c))).await?;
    if let Some(s) = &mut summary {
        say(quiet, &render_envelope_summary(s));
        save(dir, "envelope", &std::mem::take(&mut s.figures), saved)?;
    }
    Ok((cases, summary))
}

/// The demo envelope's conditions under one gain law, linear in the
/// synthetic q̄ and Mach (`synthetic_scheduled_envelope`): the law's table,
/// each case's M_s under the law beside its own optimum (`own`, the
/// independent designs) and Stein's estimate, the law's cloud figure
/// (`scheduled_cloud.svg`) and its gains over q̄ beside each case's own
/// optimum (`scheduled_gains.svg`; the server designs each of the ten
/// cases on its own for it, a fraction of a second).
async fn scheduled_live(
    client: &mut WaterbedServiceClient<Channel>,
    quiet: bool,
    dir: &std::path::Path,
    saved: &mut Vec<String>,
    own: &[pb::CaseResult],
) -> Result<(Vec<pb::CaseResult>, Option<pb::EnvelopeSummary>), CliError> {
    say(quiet, &format!(
        "\nScheduled: the same {DEMO_ENVELOPE_CASES} conditions under ONE gain law, k_p and k_i linear in q̄ and Mach, lead shared"
    ));
    let law = crate::job::ScheduleSpec {
        variables: vec!["qbar".into(), "mach".into()],
        polynomial_degree: Some(1),
        breakpoints: None,
        lead_regions: None,
        smoothness: None,
    };
    let job = synthetic_scheduled_envelope(DEMO_ENVELOPE_CASES, 0.5, 5.0, law)?;
    let mut request = convert::envelope_request(&job);
    request.plots = true;
    let (cases, mut summary) = envelope_events(client, request, |_| {}).await?;
    say(quiet, &render_scheduled(&cases, own, summary.as_ref()));
    if let Some(s) = &mut summary {
        save(dir, "scheduled", &std::mem::take(&mut s.figures), saved)?;
    }
    Ok((cases, summary))
}

/// The law's table and the per-case comparison, as text.
fn render_scheduled(
    cases: &[pb::CaseResult],
    own: &[pb::CaseResult],
    summary: Option<&pb::EnvelopeSummary>,
) -> String {
    let mut out = String::new();
    let Some(law) = summary.and_then(|s| s.schedule.as_ref()) else {
        return "  (no law: see the case errors)".into();
    };
    let names = ["1", "q̂", "M̂"];
    out.push_str(&format!(
        "  law (σ̂ = (σ − centre)/half-range; centre {:?}, half-range {:?}), lead z = {:.3}, p = {:.3} rad/s:\n",
        law.centre,
        law.half_range,
        law.lead_zero.unwrap_or(f64::NAN),
        law.lead_pole.unwrap_or(f64::NAN)
    ));
    for e in &law.table {
        let term = e
            .term
            .iter()
            .zip(&names[1..])
            .filter(|(k, _)| **k > 0)
            .map(|(_, n)| n.to_string())
            .collect::<Vec<_>>()
            .join("·");
        let term = if term.is_empty() {
            names[0].to_string()
        } else {
            term
        };
        out.push_str(&format!(
            "    {term:>4}: k_p {:>9.5}  k_i {:>9.5}\n",
            e.gains[0], e.gains[1]
        ));
    }
    out.push_str("    case                    p_u   own M_s   law M_s   Stein M_s\n");
    for c in cases {
        let mine = own.iter().find(|o| o.index == c.index).and_then(|o| o.ms);
        let f = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.4}"));
        out.push_str(&format!(
            "    {:<22} {:>5}   {:>7}   {:>7}   {:>9}\n",
            c.name,
            f(c.p_u),
            f(mine),
            f(c.ms),
            f(c.stein_ms)
        ));
    }
    out.push_str(&format!(
        "  worst M_s under the law {:.4} (binding cases {:?}); designed in {:.0} ms",
        law.worst_ms, law.binding_cases, law.elapsed_ms
    ));
    out
}

/// The Envelope stream of `request`: every case (`on_case` sees each as it
/// arrives) and the summary.
async fn envelope_events(
    client: &mut WaterbedServiceClient<Channel>,
    request: pb::EnvelopeRequest,
    mut on_case: impl FnMut(&pb::CaseResult),
) -> Result<(Vec<pb::CaseResult>, Option<pb::EnvelopeSummary>), CliError> {
    let mut stream = client
        .envelope(request)
        .await
        .map_err(rpc("Envelope"))?
        .into_inner();
    let (mut cases, mut summary) = (Vec::new(), None);
    while let Some(ev) = stream.message().await.map_err(rpc("Envelope"))? {
        match ev.event {
            Some(pb::envelope_response::Event::Case(c)) => {
                on_case(&c);
                cases.push(c);
            }
            Some(pb::envelope_response::Event::Summary(s)) => summary = Some(s),
            // The scheduled law's design progress: the demo's law designs in
            // about a second, and its DesignStream already shows progress.
            Some(pb::envelope_response::Event::Progress(_)) | None => {}
        }
    }
    Ok((cases, summary))
}

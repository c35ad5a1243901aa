//! `waterbed demo`: the whole product on built-in X-29-class data. It starts
//! the gRPC server in-process on an ephemeral loopback port and acts as its
//! client: Analyze (the hand-tuned loop and its distance to the limit),
//! DesignStream (live progress, then the optimized controller) and a small
//! Envelope of built-in flight conditions (p_u ≈ 0.5 … 5 rad/s) with its
//! point-cloud fit; it prints a readable summary (or, with `--json`, the
//! replies as JSON) and exits 0.
//!
//! The loop: short-period airframe (Eq. 9) with Z_α = −1.2 1/s, M_α = 18 1/s²,
//! M_q = −1 1/s, Z_δ = −0.15 1/s, M_δ = 25 1/s² (unstable pole p_u ≈ 3.1 rad/s,
//! close to X-29 Model 4's 3.05 in Table 2); the stabilator actuator of Eq. 13;
//! a 50 rad/s rate-gyro lag; a 25 ms transport delay; and a hand-tuned PI +
//! second-order lead controller (k_p = 0.18, k_i = 1.9 1/s, lead zero 12 rad/s,
//! pole 60 rad/s) — the kind of design the optimizer is meant to improve.

use std::io::Write as _;

use super::render::{
    render_case, render_case_header, render_design, render_envelope_summary, render_limit,
    render_progress, render_table,
};
use super::serve::{connect, runtime, start_in_process};
use super::{to_json, CliError, DesignJob};
use crate::limits::HardwareLimits;
use crate::lti::{BlockSpec, LoopSpec, OpenLoop, OutputSpec, Poly, ShortPeriodSpec};
use crate::service::pb::waterbed_client::WaterbedClient;
use crate::service::{convert, pb, ServerConfig};

/// Controller gains of the demo loop: (k_p, k_i 1/s, lead zero rad/s, lead pole rad/s).
pub const DEMO_CONTROLLER: (f64, f64, f64, f64) = (0.18, 1.9, 12.0, 60.0);

/// The X-29-class airframe of the demo (Eq. 9 derivatives).
pub fn demo_airframe() -> ShortPeriodSpec {
    ShortPeriodSpec {
        z_alpha: -1.2,
        z_q: 0.0,
        m_alpha: 18.0,
        m_q: -1.0,
        z_delta: -0.15,
        m_delta: 25.0,
        output: OutputSpec::Q,
    }
}

/// The stabilator actuator of the paper's Eq. 13 as a transfer function.
pub fn eq13_actuator() -> BlockSpec {
    let gain = 0.885 * 20.2 * 71.4_f64.powi(2) * 144.9;
    let den = Poly::new(&[1.0, 20.2])
        .mul(&Poly::new(&[1.0, 2.0 * 0.736 * 71.4, 71.4 * 71.4]))
        .mul(&Poly::new(&[1.0, 144.9]));
    BlockSpec::Tf {
        num: vec![gain],
        den: den.coeffs().to_vec(),
    }
}

/// PI + second-order lead: (k_p + k_i/s)·[(s/z + 1)/(s/p + 1)]².
pub fn pi_lead2(kp: f64, ki: f64, z: f64, p: f64) -> BlockSpec {
    let lead_num = Poly::new(&[1.0 / z, 1.0]);
    let lead_den = Poly::new(&[1.0 / p, 1.0]);
    let num = Poly::new(&[kp, ki]).mul(&lead_num).mul(&lead_num);
    let den = Poly::new(&[1.0, 0.0]).mul(&lead_den).mul(&lead_den);
    BlockSpec::Tf {
        num: num.coeffs().to_vec(),
        den: den.coeffs().to_vec(),
    }
}

/// The demo's open loop: controller, actuator, airframe, gyro lag, delay.
pub fn demo_loop_spec() -> LoopSpec {
    let (kp, ki, z, p) = DEMO_CONTROLLER;
    LoopSpec {
        blocks: vec![
            pi_lead2(kp, ki, z, p),
            eq13_actuator(),
            BlockSpec::ShortPeriod(demo_airframe()),
            BlockSpec::Tf {
                num: vec![1.0],
                den: vec![1.0 / 50.0, 1.0],
            },
            BlockSpec::Delay(0.025),
        ],
    }
}

/// The demo loop as a validated model.
pub fn demo_loop() -> Result<OpenLoop, CliError> {
    Ok(demo_loop_spec().to_open_loop("demo")?)
}

/// Hardware limits of the demo aircraft: the Eq. 13 ram pole (20.2 rad/s), a
/// first structural mode at 70 rad/s (the X-29's notch filters start at
/// 68 rad/s, §III.D) and a 40 Hz per-axis control-law rate.
pub fn demo_hardware() -> HardwareLimits {
    HardwareLimits {
        actuator_bandwidth: Some(20.2),
        structural_mode: Some(70.0),
        sample_rate_hz: Some(40.0),
        available_bandwidth: None,
        sample_divisor: None,
    }
}

/// The demo's plant: the loop without its controller (for the floors).
pub fn demo_plant() -> Result<OpenLoop, CliError> {
    let mut spec = demo_loop_spec();
    spec.blocks.remove(0);
    Ok(spec.to_open_loop("demo.plant")?)
}

/// Bandwidth cap of the demo design: the hand-tuned loop's gain crossover
/// (6.44 rad/s), rounded up — the optimizer may not buy robustness with bandwidth.
pub const DEMO_BANDWIDTH_CAP: f64 = 6.5;
/// Performance bandwidth Ω₁ of the demo design, rad/s.
pub const DEMO_OMEGA_1: f64 = 2.0;

/// The design job of the demo: the demo plant, a `pi_lead2` controller with
/// the lead zero in [0.5, 30] rad/s and p/z ≤ 20, cap and Ω₁ as above.
pub fn demo_design_job() -> Result<DesignJob, CliError> {
    let mut plant = demo_loop_spec();
    plant.blocks.remove(0);
    let hw = demo_hardware();
    let job = serde_json::json!({
        "plant": plant,
        "limits": {
            "bandwidth_cap": DEMO_BANDWIDTH_CAP,
            "actuator_bandwidth": hw.actuator_bandwidth,
            "structural_mode": hw.structural_mode,
            "sample_rate_hz": hw.sample_rate_hz,
        },
        "design": {
            "controller": {"structure": "pi_lead2", "lead_zero": [0.5, 30.0], "lead_ratio_max": 20.0},
            "omega_1": DEMO_OMEGA_1,
        },
    });
    built_in("design job", job)
}

/// Conditions in the demo's envelope.
pub const DEMO_ENVELOPE_CASES: usize = 10;

fn rpc(method: &'static str) -> impl Fn(tonic::Status) -> CliError {
    move |s| CliError {
        code: 1,
        message: format!("{method}: {} ({:?})", s.message(), s.code()),
    }
}

/// The demo's replies, for `--json`.
#[derive(serde::Serialize)]
struct DemoOutput {
    analysis: pb::AnalysisReport,
    design_progress: Vec<pb::DesignProgress>,
    design: Option<pb::DesignReport>,
    envelope_cases: Vec<pb::CaseResult>,
    envelope: Option<pb::EnvelopeSummary>,
    /// The SVG files written.
    figures: Vec<String>,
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
        let mut client = WaterbedClient::new(connect(&addr.to_string()).await?);
        let hw = demo_hardware();
        say(json, &format!(
            "waterbed demo — in-process gRPC server on {addr}; X-29-class pitch loop (PI + 2nd-order lead, Eq. 13 actuator, 25 ms delay)"
        ));
        say(json, &"=".repeat(100));

        // 1. Analyze the hand-tuned loop, with the limit section.
        let analysis = client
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
            })
            .await
            .map_err(rpc("Analyze"))?
            .into_inner();
        save(&dir, "hand_tuned", &analysis.figures, &mut saved)?;
        say(json, &format!("Analyze (hand-tuned controller)\n{}", render_table(&analysis)));
        if let Some(l) = &analysis.limit {
            say(json, &render_limit(l));
        }

        // 2. DesignStream: live progress, then the report.
        say(json, &format!(
            "DesignStream: PI + 2nd-order lead, cap {DEMO_BANDWIDTH_CAP} rad/s, Ω₁ = {DEMO_OMEGA_1} rad/s (live; iterations that improve the best design)"
        ));
        let mut request = convert::design_request(&demo_design_job()?);
        request.plots = true;
        let mut stream = client
            .design_stream(request)
            .await
            .map_err(rpc("DesignStream"))?
            .into_inner();
        let (mut progress, mut design) = (Vec::new(), None::<pb::DesignReport>);
        let mut shown_ms = None;
        while let Some(ev) = stream.message().await.map_err(rpc("DesignStream"))? {
            match ev.event {
                Some(pb::design_event::Event::Progress(p)) => {
                    // Only the iterations that improve the best design.
                    if p.ms != shown_ms {
                        say(json, &render_progress(&p));
                        shown_ms = p.ms;
                    }
                    progress.push(p);
                }
                Some(pb::design_event::Event::Report(r)) => design = Some(r),
                None => {}
            }
        }
        let design = design.ok_or_else(|| CliError {
            code: 1,
            message: "DesignStream ended without a report".into(),
        })?;
        say(json, &format!("  … {} progress events in all", progress.len()));
        save(&dir, "design", &design.figures, &mut saved)?;
        say(json, &render_design(&design, analysis.ms));

        // 3. A small envelope, each condition designed, results as they finish.
        say(json, &format!(
            "\nEnvelope: {DEMO_ENVELOPE_CASES} built-in flight conditions, p_u 0.5–5 rad/s, each designed (pi_lead, cap {ENVELOPE_BANDWIDTH_CAP} rad/s), in parallel"
        ));
        say(json, &render_case_header());
        let job = synthetic_envelope(DEMO_ENVELOPE_CASES, 0.5, 5.0)?;
        let mut request = convert::envelope_request(&job);
        request.plots = true;
        let mut stream = client
            .envelope(request)
            .await
            .map_err(rpc("Envelope"))?
            .into_inner();
        let (mut cases, mut summary) = (Vec::new(), None);
        while let Some(ev) = stream.message().await.map_err(rpc("Envelope"))? {
            match ev.event {
                Some(pb::envelope_event::Event::Case(c)) => {
                    say(json, &render_case(&c));
                    cases.push(c);
                }
                Some(pb::envelope_event::Event::Summary(s)) => summary = Some(s),
                None => {}
            }
        }
        if let Some(s) = &summary {
            say(json, &render_envelope_summary(s));
            save(&dir, "envelope", &s.figures, &mut saved)?;
        }
        say(json, &format!("\nFigures of this run ({}): {}", dir.display(), saved.join(", ")));
        if json {
            return to_json(
                &DemoOutput {
                    analysis,
                    design_progress: progress,
                    design: Some(design),
                    envelope_cases: cases,
                    envelope: summary,
                    figures: saved,
                },
                true,
            );
        }
        Ok(String::new())
    })
}

/// Bandwidth cap of the synthetic envelope designs, rad/s.
pub const ENVELOPE_BANDWIDTH_CAP: f64 = 10.0;
/// Ω₁ of the synthetic envelope designs, rad/s.
pub const ENVELOPE_OMEGA_1: f64 = 1.0;

/// `n` synthetic X-59-sized flight conditions with the unstable pole p_u
/// spread evenly over [p_min, p_max] rad/s (p_u = 0: a statically stable
/// condition): short-period derivatives (Eq. 9) varied deterministically
/// across the envelope (Z_α ∈ [−1.4, −0.6] 1/s, M_q ∈ [−1.6, −0.6] 1/s,
/// M_δ ∈ [8, 30] 1/s², Z_δ = −0.1 1/s) with M_α solved so that p_u is the
/// unstable root, the Eq. 13 actuator, the 50 rad/s gyro lag and a 25 ms
/// delay; each designed as PI + pitch-rate lead (`pi_lead`) under a
/// [`ENVELOPE_BANDWIDTH_CAP`] cap with Ω₁ = [`ENVELOPE_OMEGA_1`].
pub fn synthetic_envelope(
    n: usize,
    p_min: f64,
    p_max: f64,
) -> Result<super::EnvelopeJob, CliError> {
    if n == 0 || !(p_min.is_finite() && p_max.is_finite() && 0.0 <= p_min && p_min <= p_max) {
        return Err(CliError::input(format!(
            "synthetic envelope: need n ≥ 1 and 0 ≤ p_min ≤ p_max (got {n}, {p_min}, {p_max})"
        )));
    }
    // Low-discrepancy fractions (golden-ratio sequence): deterministic,
    // evenly spread variations.
    let frac = |i: usize, k: f64| ((i as f64 + 1.0) * k).fract();
    let cases: Vec<serde_json::Value> = (0..n)
        .map(|i| {
            let p = if n == 1 {
                p_min
            } else {
                p_min + (p_max - p_min) * i as f64 / (n - 1) as f64
            };
            let z_alpha = -1.4 + 0.8 * frac(i, 0.618_033_988_75);
            let m_q = -1.6 + 1.0 * frac(i, 0.754_877_666_25);
            let m_delta = 8.0 + 22.0 * frac(i, 0.569_840_290_99);
            let m_alpha = if p < 1e-3 {
                z_alpha * m_q - 1.0
            } else {
                p * p - (z_alpha + m_q) * p + z_alpha * m_q
            };
            let plant = LoopSpec {
                blocks: vec![
                    eq13_actuator(),
                    BlockSpec::ShortPeriod(ShortPeriodSpec {
                        z_alpha,
                        z_q: 0.0,
                        m_alpha,
                        m_q,
                        z_delta: -0.1,
                        m_delta,
                        output: OutputSpec::Q,
                    }),
                    BlockSpec::Tf {
                        num: vec![1.0],
                        den: vec![1.0 / 50.0, 1.0],
                    },
                    BlockSpec::Delay(0.025),
                ],
            };
            serde_json::json!({"name": format!("fc{i:04} p_u={p:.3}"), "plant": plant})
        })
        .collect();
    let job = serde_json::json!({
        "cases": cases,
        "limits": {"bandwidth_cap": ENVELOPE_BANDWIDTH_CAP, "actuator_bandwidth": 20.2},
        "design": {
            "controller": {"structure": "pi_lead", "lead_zero": [0.5, 30.0], "lead_ratio_max": 20.0},
            "omega_1": ENVELOPE_OMEGA_1,
        },
    });
    built_in("envelope job", job)
}

/// A built-in job from its JSON (an error here is ours, exit code 1).
fn built_in<T: serde::de::DeserializeOwned>(
    what: &str,
    job: serde_json::Value,
) -> Result<T, CliError> {
    serde_json::from_value(job).map_err(|e| CliError {
        code: 1,
        message: format!("built-in {what}: {e}"),
    })
}

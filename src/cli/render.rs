//! Readable tables of the service's replies (the demo is a gRPC client, so
//! it prints what came over the wire).

use std::fmt::Write as _;

use crate::service::pb;

fn opt(v: Option<f64>) -> String {
    v.map_or("n/a".to_string(), |v| format!("{v:.4}"))
}

fn freq(f: Option<f64>) -> String {
    f.map_or("∞".to_string(), |w| format!("{w:.4} rad/s"))
}

/// A readable summary of an analysis report.
pub(crate) fn render_table(r: &pb::AnalyzeResponse) -> String {
    let mut out = String::new();
    write_poles_and_stability(&mut out, r);
    let _ = writeln!(out);
    write_gain_margins(&mut out, &r.gain_margins);
    write_phase_margins(&mut out, &r.phase_margins);
    let _ = writeln!(out);
    write_peaks(&mut out, r);
    if let Some(b) = &r.bode_integral {
        write_bode_integral(&mut out, b);
    }
    for w in &r.warnings {
        let _ = writeln!(out, "warning: {w}");
    }
    out
}

/// Appends the unstable open-loop poles (rad/s) and the closed-loop verdict.
fn write_poles_and_stability(out: &mut String, r: &pb::AnalyzeResponse) {
    let poles: Vec<String> = r
        .open_loop_unstable_poles
        .iter()
        .map(|p| format!("{:+.4}{:+.4}j", p.re, p.im))
        .collect();
    let _ = writeln!(
        out,
        "unstable open-loop poles     {}   (Σ Re p_u = {:.4} rad/s)",
        poles.join(", "),
        r.sum_unstable_real
    );
    let method = if r.stability_method == pb::StabilityMethod::Nyquist as i32 {
        "Nyquist winding, exact delay"
    } else {
        "closed-loop poles"
    };
    let _ = writeln!(
        out,
        "closed loop                  {} (by {method})",
        if r.closed_loop_stable {
            "STABLE"
        } else {
            "UNSTABLE"
        }
    );
}

/// Appends the gain-margin table (factor, dB, ω_pc in rad/s); margins beyond
/// ±40 dB that are not critical are only counted, as they are the
/// delay-induced crossovers.
fn write_gain_margins(out: &mut String, margins: &[pb::GainMargin]) {
    let _ = writeln!(
        out,
        "gain margins ({} phase crossovers; critical ones marked *):",
        margins.len()
    );
    let _ = writeln!(
        out,
        "  {:>3} {:>12} {:>10} {:>14}  side",
        "", "factor", "dB", "ω_pc rad/s"
    );
    let shown = |m: &pb::GainMargin| m.critical || m.db.abs() < 40.0;
    for m in margins.iter().filter(|m| shown(m)) {
        let _ = writeln!(
            out,
            "  {:>3} {:>12.4} {:>+10.2} {:>14.4}  {}",
            if m.critical { "*" } else { "" },
            m.factor,
            m.db,
            m.freq,
            if m.side == pb::MarginSide::Lower as i32 {
                "lower"
            } else {
                "upper"
            }
        );
    }
    let hidden = margins.iter().filter(|m| !shown(m)).count();
    if hidden > 0 {
        let _ = writeln!(
            out,
            "      … and {hidden} more beyond ±40 dB (delay-induced crossovers; see --json)"
        );
    }
}

/// Appends the phase-margin table (degrees, ω_gc in rad/s, delay margin in s).
fn write_phase_margins(out: &mut String, margins: &[pb::PhaseMargin]) {
    let _ = writeln!(out, "phase margins:");
    let _ = writeln!(
        out,
        "  {:>3} {:>12} {:>14} {:>16}",
        "", "deg", "ω_gc rad/s", "delay margin s"
    );
    for m in margins {
        let _ = writeln!(
            out,
            "  {:>3} {:>12.2} {:>14.4} {:>16.4}",
            if m.critical { "*" } else { "" },
            m.deg,
            m.freq,
            m.delay_margin
        );
    }
}

/// Appends the peaks M_s and M_t with their frequencies (rad/s) and the
/// margins M_s guarantees (Eq. 7).
fn write_peaks(out: &mut String, r: &pb::AnalyzeResponse) {
    let _ = writeln!(
        out,
        "peak sensitivity M_s          {:.4} at {}   (s_m = 1/M_s = {:.4})",
        r.ms,
        freq(r.ms_freq),
        r.stability_margin
    );
    let _ = writeln!(
        out,
        "peak compl. sensitivity M_t   {:.4} at {}",
        r.mt,
        freq(r.mt_freq)
    );
    if let Some(g) = &r.guaranteed {
        let _ = writeln!(
            out,
            "guaranteed by M_s (Eq. 7)     upper GM ≥ {} dB, lower GM ≤ {:+.2} dB, PM ≥ {:.2}°",
            g.gain_margin_upper_db
                .map_or("∞".to_string(), |v| format!("{v:+.2}")),
            g.gain_margin_lower_db,
            g.phase_margin_deg
        );
    }
}

/// Appends the Bode sensitivity integral (Eq. 8, rad/s), numeric beside theory.
fn write_bode_integral(out: &mut String, b: &pb::BodeIntegral) {
    let _ = writeln!(out);
    let _ = writeln!(out, "Bode sensitivity integral (Eq. 8): ∫₀^∞ ln|S(jω)| dω");
    let _ = writeln!(out, "  numeric   {:.10}", b.numeric);
    let _ = writeln!(out, "  theory    {:.10}   {}", b.theory, b.formula);
    let _ = writeln!(out, "  rel. err  {:.2e}", b.relative_error);
    let _ = writeln!(
        out,
        "  areas     +{:.4} (amplification) / {:.4} (reduction)",
        b.positive_area, b.negative_area
    );
}

/// A readable summary of the distance-to-limit report.
pub(crate) fn render_limit(r: &pb::DistanceReport) -> String {
    let mut out = String::new();
    let _ = writeln!(out);
    let _ = writeln!(out, "Distance to the Bode-integral limit (Stein's Eq. 12c)");
    let _ = writeln!(
        out,
        "  Σ Re p_u                    {:.4} rad/s",
        r.sum_unstable_real
    );
    let _ = writeln!(
        out,
        "  Ω₁ performance bandwidth    {:.4} rad/s ({})",
        r.omega_1,
        if r.omega_1_source == "given" {
            "given"
        } else {
            "estimated from |S|"
        }
    );
    if let Some(a) = &r.omega_a {
        write_omega_a(&mut out, a, r.stein_ms);
    }
    let _ = writeln!(
        out,
        "  achieved M_s                {:.4}   ratio {}, log ratio {}",
        r.achieved_ms,
        opt(r.ratio),
        opt(r.log_ratio)
    );
    if let Some(f) = &r.floor {
        let _ = writeln!(
            out,
            "  rigorous floor (any LTI controller)  M_s ≥ {:.4}, M_t ≥ {:.4}",
            f.ms_floor, f.mt_floor
        );
    }
    if let Some(d) = &r.decomposition {
        write_band_decomposition(&mut out, d);
    }
    for w in &r.warnings {
        let _ = writeln!(out, "  note: {w}");
    }
    out
}

/// Appends the Ω_a values (hardware, effective, fitted by Eq. 11; rad/s) and
/// Stein's M_s (Eq. 12c) at the Ω_a it used.
fn write_omega_a(out: &mut String, a: &pb::OmegaA, stein_ms: Option<f64>) {
    if let Some(h) = &a.hardware {
        let _ = writeln!(
            out,
            "  Ω_a hardware                {:.4} rad/s (binding: {})",
            h.value, h.source
        );
    }
    let _ = writeln!(
        out,
        "  Ω_a effective               {} rad/s (puts this loop on Stein's curve)",
        opt(a.effective)
    );
    let _ = writeln!(
        out,
        "  Ω_a fitted (Eq. 11)         {} rad/s",
        opt(a.fitted.as_ref().map(|f| f.omega_a))
    );
    let _ = writeln!(
        out,
        "  Stein's M_s                 {}   (with Ω_a = {} rad/s)",
        opt(stein_ms),
        opt(a.value_for_stein)
    );
}

/// Appends ∫ ln|S| dω (rad/s) over [0, Ω₁], [Ω₁, Ω_a] and [Ω_a, ∞), achieved
/// beside Stein's Eq. 12b.
fn write_band_decomposition(out: &mut String, d: &pb::Decomposition) {
    let _ = writeln!(out, "  ∫ ln|S| by band (achieved vs Stein's Eq. 12b):");
    let stein = d.stein.as_ref();
    let _ = writeln!(
        out,
        "    [0, Ω₁]     {:>9}   vs {}",
        opt(d.achieved_low),
        opt(stein.map(|s| s.low))
    );
    let _ = writeln!(
        out,
        "    [Ω₁, Ω_a]   {:>9}   vs {}",
        opt(d.achieved_mid),
        opt(stein.map(|s| s.mid))
    );
    let _ = writeln!(
        out,
        "    [Ω_a, ∞)    {:>9}   vs {}",
        opt(d.achieved_high),
        opt(stein.map(|s| s.high))
    );
}

/// One live progress line of a design stream.
pub(crate) fn render_progress(p: &pb::DesignProgress) -> String {
    let theta = if p.theta.is_empty() {
        "-".to_string()
    } else {
        p.theta
            .iter()
            .map(|t| format!("{t:.3}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!(
        "  {:>4} {:<14} run {:<2} it {:<3} θ = ({theta}) rad/s  best M_s {}  [{} evals, {:.1} ms]",
        p.index,
        p.phase,
        p.run,
        p.iteration,
        opt(p.ms),
        p.evaluations,
        p.elapsed_ms
    )
}

/// A readable summary of a design report, beside the hand-tuned M_s.
pub(crate) fn render_design(d: &pb::DesignResponse, hand_ms: f64) -> String {
    let mut out = String::new();
    let _ = writeln!(out);
    if let (Some(c), Some(k)) = (&d.constraints, &d.controller) {
        let _ = writeln!(
            out,
            "Optimized design (|L| ≤ 1 above {} rad/s, Stein's line below Ω₁ = {} rad/s)",
            c.bandwidth_cap, c.omega_1
        );
        let _ = writeln!(
            out,
            "  k_p = {:.5}, k_i = {:.5} 1/s, lead zero {} rad/s, lead pole {} rad/s",
            k.kp,
            k.ki,
            opt(k.lead_zero),
            opt(k.lead_pole)
        );
    }
    if let Some(a) = &d.analysis {
        let _ = writeln!(
            out,
            "  M_s = {:.4} (hand-tuned {:.4}), closed loop {}",
            d.ms,
            hand_ms,
            if a.closed_loop_stable {
                "stable"
            } else {
                "UNSTABLE"
            }
        );
        for m in a.gain_margins.iter().filter(|m| m.critical) {
            let _ = writeln!(out, "  gain margin {:+.2} dB at {:.3} rad/s", m.db, m.freq);
        }
        for p in a.phase_margins.iter().filter(|p| p.critical) {
            let _ = writeln!(out, "  phase margin {:.2}° at {:.3} rad/s", p.deg, p.freq);
        }
    }
    if let Some(l) = &d.limit {
        let _ = writeln!(
            out,
            "  Stein's M_s {} (ratio {}), floor {}",
            opt(l.stein_ms),
            opt(l.ratio),
            opt(l.floor.as_ref().map(|f| f.ms_floor))
        );
    }
    if let Some(t) = &d.totals {
        let _ = writeln!(
            out,
            "  convergence: {} outer evaluations, {} SOCP solves, {} stability checks, {:.1} ms — {}",
            t.outer_evaluations, t.socp_solves, t.stability_checks, d.elapsed_ms, d.reason
        );
    }
    out
}

/// The header of the envelope table.
pub(crate) fn render_case_header() -> String {
    format!(
        "  {:>3} {:<22} {:>7} {:>8} {:>9} {:>9} {:>8} {:>8}",
        "#", "condition", "p_u", "M_s", "GM↑ dB", "GM↓ dB", "PM °", "ms"
    )
}

/// One envelope result as it arrives.
pub(crate) fn render_case(c: &pb::CaseResult) -> String {
    let o = |v: Option<f64>, w: usize| v.map_or(format!("{:>w$}", "-"), |v| format!("{v:>w$.2}"));
    let mut line = format!(
        "  {:>3} {:<22} {:>7} {:>8} {} {} {} {:>8.1}",
        c.index,
        c.name,
        c.p_u.map_or("-".into(), |p| format!("{p:.3}")),
        c.ms.map_or("-".into(), |m| format!("{m:.4}")),
        o(c.gain_margin_upper_db, 9),
        o(c.gain_margin_lower_db, 9),
        o(c.phase_margin_deg, 8),
        c.elapsed_ms
    );
    if !c.error.is_empty() {
        let _ = write!(line, "  ({})", c.error);
    }
    line
}

/// The envelope's cloud fit.
pub(crate) fn render_envelope_summary(s: &pb::EnvelopeSummary) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "  {} cases ({} without a stable loop) in {:.0} ms",
        s.cases, s.failed, s.elapsed_ms
    );
    if let Some(f) = &s.fit {
        let _ = writeln!(
            out,
            "  point-cloud fit of ln M_s = a·p_u + b (Figs. 7 and 10; Ω_a = π/a, Ω₁ = πb/a):"
        );
        for (name, l) in [("mean", &f.mean), ("lower", &f.lower), ("upper", &f.upper)] {
            if let Some(l) = l {
                let _ = writeln!(
                    out,
                    "    {name:<5}  a = {:.4} s/rad, b = {:+.4}   Ω_a = {:.2} rad/s, Ω₁ = {} rad/s",
                    l.a,
                    l.b,
                    l.omega_a,
                    opt(l.omega_1)
                );
            }
        }
    }
    for w in &s.warnings {
        let _ = writeln!(out, "  note: {w}");
    }
    out
}

//! Convergence of a design ([`crate::design::DesignReport::trace`]): the
//! peak sensitivity M_s reached at each outer evaluation and the best so
//! far, against the evaluation number and against wall time, and the inner
//! convex-concave iterations (grid M_s bound per SOCP step, numbered
//! cumulatively over the design, one polyline per outer evaluation). One line per outer run
//! (Nelder–Mead start, particle swarm, polish) and per design when several
//! designs (optimizers) are compared.
//!
//! Two figures: `convergence` (left: outer, right: inner) and
//! `convergence_time` (best M_s so far against wall time, ms).

use serde::{Deserialize, Serialize};

use super::common::{
    finite_range, num, pad, render, Axis, Figure, Mark, Panel, Series, Shape, Style, Styles,
};
use crate::design::DesignReport;
use crate::error::{Error, Result};

/// One inner (CCP) step: the grid M_s bound after it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InnerPoint {
    /// Grid M_s bound after the step.
    pub ms: f64,
}

/// One outer evaluation, as in the design report's `trace` (extra fields
/// of a saved report are ignored).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TracePoint {
    /// Grid M_s reached; null where no stable design was found.
    #[serde(default)]
    pub ms: Option<f64>,
    /// Since the start of the design, µs.
    pub elapsed_us: u64,
    /// `nelder_mead`, `particle_swarm`, `polish` or `inner_only`.
    pub phase: String,
    /// Outer run (0-based).
    pub run: usize,
    /// The inner (CCP) steps of this evaluation.
    #[serde(default)]
    pub inner: Vec<InnerPoint>,
}

/// The trace of one design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignTrace {
    /// Shown in front of the run names when several designs are compared
    /// (may be empty for a single design).
    pub label: String,
    /// The outer evaluations, in order.
    pub trace: Vec<TracePoint>,
    /// Final (verified, continuous) M_s of the design, if known.
    #[serde(default)]
    pub final_ms: Option<f64>,
}

/// What the convergence figures draw (saved beside the SVGs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConvergenceData {
    /// Figure title.
    pub title: String,
    /// The designs compared.
    pub designs: Vec<DesignTrace>,
}

/// The trace of a design report.
pub fn design_trace(label: &str, report: &DesignReport) -> DesignTrace {
    DesignTrace {
        label: label.to_string(),
        trace: report
            .trace
            .iter()
            .map(|e| TracePoint {
                ms: e.ms,
                elapsed_us: e.elapsed_us,
                phase: e.phase.to_string(),
                run: e.run,
                inner: e.inner.iter().map(|s| InnerPoint { ms: s.ms }).collect(),
            })
            .collect(),
        final_ms: Some(report.ms),
    }
}

/// Collects the traces of labelled designs (e.g. one per optimizer).
pub fn convergence_data(designs: &[(&str, &DesignReport)]) -> Result<ConvergenceData> {
    let d = ConvergenceData {
        title: "Design convergence".into(),
        designs: designs.iter().map(|(l, r)| design_trace(l, r)).collect(),
    };
    check(&d)?;
    Ok(d)
}

fn check(d: &ConvergenceData) -> Result<()> {
    if d.designs.is_empty() {
        return Err(Error::invalid("designs", "is empty: no design to plot"));
    }
    for (i, t) in d.designs.iter().enumerate() {
        if t.trace.is_empty() {
            return Err(Error::invalid(
                format!("designs[{i}].trace"),
                "is empty: the design recorded no outer evaluation",
            ));
        }
    }
    Ok(())
}

fn run_name(phase: &str, run: usize, starts: usize) -> String {
    match phase {
        "nelder_mead" if starts > 1 => format!("Nelder–Mead start {}", run + 1),
        "nelder_mead" => "Nelder–Mead".into(),
        "particle_swarm" => "particle swarm".into(),
        "polish" => "Nelder–Mead polish".into(),
        "inner_only" => "inner only (no outer parameters)".into(),
        other => format!("{other} run {}", run + 1),
    }
}

/// One outer run of one design: (name, [(evaluation number 1-based,
/// elapsed ms, M_s or None, inner M_s)]).
/// The third element maps an evaluation number to the CCP steps of its
/// design before it (the x of the inner panel).
type Run<'a> = (
    String,
    Vec<(usize, f64, Option<f64>, &'a [InnerPoint])>,
    std::collections::HashMap<usize, usize>,
);

fn runs(d: &ConvergenceData) -> Vec<Run<'_>> {
    let several = d.designs.len() > 1;
    let mut out: Vec<Run<'_>> = Vec::new();
    for t in &d.designs {
        let starts = t
            .trace
            .iter()
            .filter(|e| e.phase == "nelder_mead")
            .map(|e| e.run)
            .max()
            .map_or(0, |m| m + 1);
        let mut offsets = std::collections::HashMap::new();
        let mut acc = 0usize;
        for (k, e) in t.trace.iter().enumerate() {
            offsets.insert(k + 1, acc);
            acc += e.inner.len();
        }
        let mut keys: Vec<(usize, &str)> = Vec::new();
        for e in &t.trace {
            if !keys.contains(&(e.run, e.phase.as_str())) {
                keys.push((e.run, e.phase.as_str()));
            }
        }
        for (run, phase) in keys {
            let name = run_name(phase, run, starts);
            let name = if several || !t.label.is_empty() {
                format!("{}: {name}", t.label)
            } else {
                name
            };
            let evals = t
                .trace
                .iter()
                .enumerate()
                .filter(|(_, e)| e.run == run && e.phase == phase)
                .map(|(k, e)| {
                    (
                        k + 1,
                        e.elapsed_us as f64 / 1000.0,
                        e.ms.filter(|v| v.is_finite()),
                        e.inner.as_slice(),
                    )
                })
                .collect();
            out.push((name, evals, offsets.clone()));
        }
    }
    out
}

/// Running minimum of the finite M_s along a run: (x, best so far).
fn best_so_far(pts: impl Iterator<Item = (f64, Option<f64>)>) -> Vec<(f64, f64)> {
    let mut best = f64::INFINITY;
    let mut out = Vec::new();
    for (x, m) in pts {
        if let Some(m) = m {
            best = best.min(m);
        }
        if best.is_finite() {
            out.push((x, best));
        }
    }
    out
}

/// Draws the two convergence figures from saved data.
pub fn render_convergence(d: &ConvergenceData) -> Result<Vec<Figure>> {
    check(d)?;
    let runs = runs(d);
    let all_ms = runs
        .iter()
        .flat_map(|(_, e, _)| e.iter().filter_map(|p| p.2))
        .collect::<Vec<f64>>();
    let Some([lo, hi]) = finite_range(all_ms.iter().copied()) else {
        return Err(Error::precondition(
            "trace",
            "no outer evaluation reached a stable design: nothing to plot",
        ));
    };
    // The first evaluations can be far above the optimum: show up to
    // twice the best M_s (the rest is clipped).
    let y_outer = pad([lo, hi.min(lo * 2.0).max(lo * 1.02)], 0.05);
    let fig = iteration_figure(d, &runs, y_outer)?;
    let time = time_figure(d, &runs, y_outer)?;
    Ok(vec![fig, time])
}

/// One outer run's inner CCP steps at their cumulative step number in the
/// design.
struct InnerSteps {
    /// One polyline per evaluation (NaN gaps between them).
    line: Vec<(f64, f64)>,
    /// Every step.
    dots: Vec<(f64, f64)>,
    /// The highest step number (at least 1).
    len: usize,
}

/// The inner CCP steps of one outer run (its evaluations, with each
/// evaluation's first step number in the design in the run's offsets).
fn inner_steps(run: &Run<'_>) -> InnerSteps {
    let (_, evals, inner_offset) = run;
    let mut pts: Vec<(f64, f64)> = Vec::new();
    let mut dots_in: Vec<(f64, f64)> = Vec::new();
    let mut inner_len = 1usize;
    for e in evals {
        let base = inner_offset.get(&e.0).copied().unwrap_or(0);
        for (k, step) in e.3.iter().enumerate() {
            let x = (base + k + 1) as f64;
            pts.push((x, step.ms));
            dots_in.push((x, step.ms));
            inner_len = inner_len.max(base + k + 1);
        }
        pts.push((f64::NAN, f64::NAN));
    }
    InnerSteps {
        line: pts,
        dots: dots_in,
        len: inner_len,
    }
}

/// Small filled circles at `points`, kept out of the legend.
fn dots(points: Vec<(f64, f64)>, style: Style, size: u32) -> Series {
    Series {
        label: None,
        points,
        style,
        shape: Shape::Markers {
            mark: Mark::Circle,
            size,
            filled: true,
        },
    }
}

/// `convergence`: M_s against the outer evaluation number (each evaluation
/// and the best so far per run, M_s within `y_outer`) beside the inner CCP
/// steps at their cumulative step number.
fn iteration_figure(d: &ConvergenceData, runs: &[Run<'_>], y_outer: [f64; 2]) -> Result<Figure> {
    let n_evals = d.designs.iter().map(|t| t.trace.len()).max().unwrap_or(1);
    let mut st = Styles::default();
    let mut outer = Vec::new();
    let mut inner = Vec::new();
    let mut inner_ms = Vec::new();
    let mut inner_len = 1usize;
    for run in runs {
        let (name, evals, _) = run;
        let line = st.data();
        let rgb = (line.colour.0, line.colour.1, line.colour.2);
        let outer_dots = st.fixed(rgb, None, 1);
        let points = evals
            .iter()
            .filter_map(|p| p.2.map(|m| (p.0 as f64, m)))
            .collect();
        outer.push(dots(points, outer_dots, 2));
        outer.push(Series::line(
            format!("{name}: best so far"),
            best_so_far(evals.iter().map(|p| (p.0 as f64, p.2))),
            line.clone(),
        ));
        let steps = inner_steps(run);
        inner_ms.extend(steps.dots.iter().map(|p| p.1));
        inner_len = inner_len.max(steps.len);
        let inner_line = st.fixed(rgb, line.dash.as_deref(), 1);
        let inner_dots = st.fixed(rgb, None, 1);
        inner.push(Series::line(
            format!("{name}: inner CCP steps"),
            steps.line,
            inner_line,
        ));
        inner.push(dots(steps.dots, inner_dots, 1));
    }
    // As for the outer panel: up to twice the lowest bound (cold starts
    // far above it are clipped).
    let y_inner = finite_range(inner_ms.iter().copied().filter(|v| *v > 0.0))
        .map(|[a, b]| [a, b.min(2.0 * a).max(a * 1.02)])
        .unwrap_or(y_outer);
    let mut panels = vec![Panel {
        caption: Some("outer search (dots: each evaluation)".into()),
        x: Axis::linear("outer evaluation", [0.0, (n_evals as f64 + 1.0).max(2.0)]),
        y: Axis::linear("M_s (grid bound)", y_outer),
        series: outer,
        notes: Vec::new(),
        equal_aspect: false,
    }];
    panels.push(Panel {
        caption: Some("inner convex-concave steps (one line per evaluation)".into()),
        x: Axis::linear(
            "inner CCP step (SOCP solve), cumulative",
            [0.0, inner_len as f64 + 1.0],
        ),
        y: Axis::linear("M_s bound", pad(y_inner, 0.05)),
        series: inner,
        notes: Vec::new(),
        equal_aspect: false,
    });
    render(
        "convergence",
        &format!("{}: M_s against iteration", d.title),
        panels,
        1,
        2,
        Vec::new(),
    )
}

/// `convergence_time`: M_s against wall time (ms; each evaluation and the
/// best so far per run, M_s within `y_outer`) with each design's final
/// verified M_s.
fn time_figure(d: &ConvergenceData, runs: &[Run<'_>], y_outer: [f64; 2]) -> Result<Figure> {
    let t_max = runs
        .iter()
        .flat_map(|(_, e, _)| e.iter().map(|p| p.1))
        .fold(0.0f64, f64::max);
    let mut st = Styles::default();
    let mut series = Vec::new();
    for (name, evals, _) in runs {
        let line = st.data();
        let dot_style = st.fixed((line.colour.0, line.colour.1, line.colour.2), None, 1);
        let points = evals.iter().filter_map(|p| p.2.map(|m| (p.1, m))).collect();
        series.push(dots(points, dot_style, 2));
        series.push(Series::line(
            format!("{name}: best so far"),
            best_so_far(evals.iter().map(|p| (p.1, p.2))),
            line,
        ));
    }
    for t in &d.designs {
        if let Some(m) = t.final_ms.filter(|m| m.is_finite()) {
            let label = if t.label.is_empty() {
                format!("final verified M_s = {}", num(m))
            } else {
                format!("{}: final verified M_s = {}", t.label, num(m))
            };
            series.push(Series::line(
                label,
                vec![(0.0, m), (t_max.max(1e-3) * 1.05, m)],
                st.reference(0x80, Some("1 3")),
            ));
        }
    }
    render(
        "convergence_time",
        &format!("{}: M_s against wall time (dots: each evaluation)", d.title),
        vec![Panel {
            caption: None,
            x: Axis::linear(
                "wall time since the start of the design, ms",
                [0.0, t_max.max(1e-3) * 1.05],
            ),
            y: Axis::linear("M_s (grid bound)", y_outer),
            series,
            notes: Vec::new(),
            equal_aspect: false,
        }],
        1,
        1,
        Vec::new(),
    )
}

/// Convergence figures of labelled designs (one line per outer run of
/// each): `convergence` (against iteration) and `convergence_time`.
pub fn convergence_figures(designs: &[(&str, &DesignReport)]) -> Result<Vec<Figure>> {
    render_convergence(&convergence_data(designs)?)
}

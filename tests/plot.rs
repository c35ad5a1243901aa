//! SVG figures (issue 6): every figure is well-formed XML, carries the
//! series its metadata promises (counted in the SVG by their unique
//! colours), keeps the drawn data inside the axis window, and never
//! contains NaN; the CLI's `--plot` and `waterbed plot` write them.

mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{law_at, report, tf_loop};
use num_complex::Complex64;
use waterbed::analysis::{analyze, AnalysisOptions};
use waterbed::design::{EnvelopeOutcome, RunControl};
use waterbed::job::{
    demo_design_job, demo_loop, run_design, run_envelope_job, run_independent, run_prepared,
    synthetic_scheduled_envelope, EnvelopeJob, ScheduleSpec,
};
use waterbed::limits::{fit_cloud, CloudPoint};
use waterbed::plot::nichols::{disk_region, folded_phase_deg, ms_contour};
use waterbed::plot::{
    analysis_figures, cloud_figure, convergence_figures, design_figures, nichols_data,
    render_nichols, render_schedule_gains, schedule_gains_data, tradeoff_figure, write_figures,
    Figure, FigureData, Mark, NicholsData, NicholsPlotOptions, ScheduleGainsData, SeriesKind,
    TradeoffPoint, STEIN_FIG4B,
};

/// Per colour: polylines and their points, circles, polygons, rects.
#[derive(Default, Debug)]
struct Counts {
    polylines: usize,
    polyline_points: usize,
    circles: usize,
    polygons: usize,
}

fn parse_counts(svg: &str) -> HashMap<String, Counts> {
    let doc = roxmltree::Document::parse(svg).expect("SVG is well-formed XML");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    let mut m: HashMap<String, Counts> = HashMap::new();
    for n in doc.descendants().filter(|n| n.is_element()) {
        match n.tag_name().name() {
            "polyline" => {
                let c = m
                    .entry(n.attribute("stroke").unwrap_or("").to_string())
                    .or_default();
                c.polylines += 1;
                c.polyline_points += n
                    .attribute("points")
                    .unwrap_or("")
                    .split_whitespace()
                    .count();
            }
            "circle" => {
                let fill = n.attribute("fill").unwrap_or("none");
                let key = if fill == "none" {
                    n.attribute("stroke").unwrap_or("")
                } else {
                    fill
                };
                m.entry(key.to_string()).or_default().circles += 1;
            }
            "polygon" => {
                m.entry(n.attribute("fill").unwrap_or("").to_string())
                    .or_default()
                    .polygons += 1;
            }
            _ => {}
        }
    }
    m
}

fn texts(svg: &str) -> Vec<String> {
    let doc = roxmltree::Document::parse(svg).expect("well-formed");
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| n.text().unwrap_or("").trim().to_string())
        .collect()
}

/// The checks every figure must pass.
fn check_figure(f: &Figure) {
    assert!(!f.svg.contains("NaN"), "{}: NaN in the SVG", f.name);
    assert!(
        !f.svg.to_lowercase().contains("inf\""),
        "{}: inf in the SVG",
        f.name
    );
    let doc = roxmltree::Document::parse(&f.svg).expect("well-formed");
    let root = doc.root_element();
    assert_eq!(root.attribute("width"), Some("800"));
    assert_eq!(root.attribute("height"), Some("500"));
    let counts = parse_counts(&f.svg);
    let labels = texts(&f.svg);
    assert!(
        labels.iter().any(|t| t == &f.title),
        "{}: title drawn",
        f.name
    );
    let mut colours = Vec::new();
    for p in &f.panels {
        assert!(
            labels.contains(&p.x_label),
            "{}: x label {}",
            f.name,
            p.x_label
        );
        assert!(
            labels.contains(&p.y_label),
            "{}: y label {}",
            f.name,
            p.y_label
        );
        assert!(p.x_range[0] < p.x_range[1] && p.y_range[0] < p.y_range[1]);
        for s in &p.series {
            assert!(
                !colours.contains(&s.colour),
                "{}: colour {} reused",
                f.name,
                s.colour
            );
            colours.push(s.colour.clone());
            if let Some([x0, x1, y0, y1]) = s.bounds {
                let tol = |r: [f64; 2]| 1e-9 * (r[1] - r[0]).abs().max(1e-300) + 1e-12;
                let (tx, ty) = (tol(p.x_range), tol(p.y_range));
                assert!(
                    x0 >= p.x_range[0] * (1.0 - 1e-12) - tx
                        && x1 <= p.x_range[1] * (1.0 + 1e-12) + tx
                        && y0 >= p.y_range[0] - ty.max(1e-9 * p.y_range[0].abs())
                        && y1 <= p.y_range[1] + ty.max(1e-9 * p.y_range[1].abs()),
                    "{}: series {:?} bounds {:?} outside window {:?} × {:?}",
                    f.name,
                    s.label,
                    s.bounds,
                    p.x_range,
                    p.y_range
                );
            }
            let c = counts.get(&s.colour);
            let legend = usize::from(s.in_legend);
            match s.kind {
                SeriesKind::Line if s.points == 0 => {
                    // Entirely outside the window: nothing drawn, no legend.
                    assert!(!s.in_legend && c.is_none_or(|c| c.polylines == 0));
                }
                SeriesKind::Line => {
                    let c = c.unwrap_or_else(|| panic!("{}: no element of {:?}", f.name, s.label));
                    assert_eq!(
                        c.polylines,
                        s.segments + legend,
                        "{}: polylines of {:?}",
                        f.name,
                        s.label
                    );
                    assert_eq!(
                        c.polyline_points,
                        s.points + 2 * legend,
                        "{}: points of {:?}",
                        f.name,
                        s.label
                    );
                    if let (Some(d), true) = (&s.dash, s.points > 0) {
                        let want = format!("stroke=\"{}\" stroke-dasharray=\"{d}\"", s.colour);
                        assert!(f.svg.contains(&want), "{}: dash of {:?}", f.name, s.label);
                    }
                }
                SeriesKind::Markers if s.mark == Some(Mark::Circle) && s.points > 0 => {
                    let c = c.expect("markers drawn");
                    assert_eq!(c.circles, s.points + legend, "{}: {:?}", f.name, s.label);
                }
                SeriesKind::Markers if s.points > 0 && s.mark != Some(Mark::Square) => {
                    let c = c.expect("markers drawn");
                    assert_eq!(c.polygons, s.points + legend, "{}: {:?}", f.name, s.label);
                }
                _ => {}
            }
            if s.in_legend {
                assert!(
                    labels.contains(&s.label),
                    "{}: legend {:?}",
                    f.name,
                    s.label
                );
            }
        }
    }
}

fn series<'a>(f: &'a Figure, prefix: &str) -> &'a waterbed::plot::SeriesInfo {
    f.series()
        .find(|s| s.label.starts_with(prefix))
        .unwrap_or_else(|| panic!("{}: no series {prefix:?}", f.name))
}

fn x29_points() -> Vec<CloudPoint> {
    [
        (1.51, 1.3),
        (1.52, 1.3),
        (2.86, 1.8),
        (3.05, 1.7),
        (5.12, 2.7),
        (5.18, 2.0),
    ]
    .iter()
    .map(|&(p_u, ms)| CloudPoint { p_u, ms })
    .collect()
}

#[test]
fn analysis_figures_carry_sensitivity_prototypes_and_nyquist() {
    let l = demo_loop().expect("demo loop");
    let r = analyze(&l, &AnalysisOptions::default()).expect("analysis");
    let figs = analysis_figures(&l, &r, Some(2.0), Some(20.2)).expect("figures");
    let names: Vec<&str> = figs.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["sensitivity", "nyquist", "nichols"]);
    for f in &figs {
        check_figure(f);
    }
    let s = &figs[0];
    let p = &s.panels[0];
    assert!(p.x_log && !p.y_log);
    assert!(p.x_range[0] <= 0.1 && p.x_range[1] >= 100.0);
    assert_eq!(series(s, "|S(jω)|").points, 600);
    assert!(series(s, "ideal prototype, Eq. 11").points >= 4);
    assert!(series(s, "realizable prototype, Eq. 16").points > 100);
    assert!(series(s, "|T(jω)|").points > 100);
    assert_eq!(series(s, "Ω₁ = 2 rad/s").points, 2);
    assert_eq!(series(s, "Ωa = 20.2 rad/s").points, 2);
    let m = series(s, "M_s = ");
    assert_eq!(m.points, 1);
    let [_, _, y, _] = m.bounds.expect("M_s marked");
    assert!((y - 20.0 * r.ms.log10()).abs() < 1e-9);

    let n = &figs[1];
    let p = &n.panels[0];
    // Equal scales: the window contains the unit circle and the s_m disk.
    assert!(p.x_range[0] <= -2.0 && p.x_range[1] >= 1.0);
    assert!(p.y_range[0] <= -1.0 && p.y_range[1] >= 1.0);
    let curve = series(n, "L(jω), ω > 0");
    assert!(curve.points > 100 && curve.segments >= 1);
    assert_eq!(series(n, "unit circle").points, 361);
    assert_eq!(series(n, "critical point").points, 1);
    let gm = r
        .gain_margins
        .iter()
        .filter(|g| 1.0 / g.factor < 1.0)
        .count();
    assert!(series(n, "gain-margin points").points >= gm.min(1));
    assert_eq!(
        series(n, "phase-margin points").points,
        r.phase_margins.len()
    );
    assert!(series(n, "disk |1 + L|").points >= 3);
}

/// A discrete loop's figures are drawn on the unit circle up to π/T: the
/// |S| curve ends at the Nyquist frequency on |S(−1)| and peaks at M_s, the
/// Nyquist curve ends on the real axis at L(−1), the Nichols curve at
/// −180°, and no continuous prototype is fitted.
#[test]
fn discrete_loop_figures_end_at_the_nyquist_frequency() {
    let job: waterbed::job::AnalyzeJob =
        serde_json::from_str(include_str!("../docs/examples/analyze_digital.json")).unwrap();
    let out = waterbed::job::run_analyze(&job).unwrap();
    let l = job.loop_spec.to_discrete_loop("loop").unwrap();
    let data = waterbed::plot::analysis_figure_data(&l, &out.analysis, None, None).unwrap();
    let top = std::f64::consts::PI / 0.025;
    let at_top = l.eval(Complex64::new(-1.0, 0.0));
    let s = data.sensitivity.as_ref().unwrap();
    assert_eq!(s.w_range[1], top);
    let last = s.s_db.last().unwrap();
    let want = -20.0 * (1.0 + at_top).norm().log10();
    assert!((last[0] - top).abs() < 1e-5 * top && (last[1] - want).abs() < 1e-5);
    let peak = s.s_db.iter().map(|p| p[1]).fold(f64::MIN, f64::max);
    let ms_db = 20.0 * out.analysis.ms.log10();
    assert!(
        peak <= ms_db + 1e-5 && peak > ms_db - 0.01,
        "{peak} vs {ms_db}"
    );
    assert!(s.ideal.is_none() && s.realizable.is_none());
    let n = data.nyquist.as_ref().unwrap().l.last().unwrap();
    assert!(
        (n[1] - at_top.re).abs() < 1e-6 && n[2] == 0.0,
        "{n:?} vs {at_top}"
    );
    let c = data.nichols.as_ref().unwrap().l.last().unwrap();
    assert!((c[1] + 180.0).abs() < 1e-9, "{c:?}");
    let figs = data.render().unwrap();
    let names: Vec<&str> = figs.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["sensitivity", "nyquist", "nichols"]);
    for f in &figs {
        check_figure(f);
    }
}

/// A digital design's figures are its loop on the unit circle: each Nyquist
/// sample equals the loop rebuilt from the reported law in z and the
/// sampled plant, and the |S| curve peaks at the digital M_s.
#[test]
fn digital_design_figures_are_the_sampled_loop() {
    use waterbed::lti::{c2d, DiscreteBlock, DiscreteLoop, Discretization};
    let job: waterbed::job::DesignJob =
        waterbed::cli::parse_job(include_str!("../docs/examples/design_digital.json"), "-")
            .unwrap();
    let r = waterbed::job::run_design(&job).unwrap();
    let data = waterbed::plot::design_figure_data(&job.to_problem().unwrap(), &r).unwrap();
    let imp = r.implementation.as_ref().unwrap();
    let law = DiscreteBlock::tf(&imp.controller_num, &imp.controller_den, 0.025).unwrap();
    let plant = job.plant.as_ref().unwrap().to_open_loop("plant").unwrap();
    let sampled = c2d(plant.blocks(), 0.025, Discretization::Zoh).unwrap();
    let l = DiscreteLoop::new(vec![law, sampled, DiscreteBlock::delay(1, 0.025).unwrap()]).unwrap();
    let n = &data.nyquist.as_ref().unwrap().l;
    for p in n.iter().step_by(97) {
        let want = l.response(p[0]);
        // The samples are saved to 7 significant digits (frequency too).
        let got = Complex64::new(p[1], p[2]);
        assert!(
            (got - want).norm() < 1e-5 * want.norm().max(1.0),
            "ω = {}: {got} vs {want}",
            p[0]
        );
    }
    let s = data.sensitivity.as_ref().unwrap();
    let peak = s.s_db.iter().map(|p| p[1]).fold(f64::MIN, f64::max);
    assert!((peak - 20.0 * imp.ms.log10()).abs() < 1e-5, "{peak}");
    assert_eq!(s.omega_1, Some(2.0));
}

#[test]
fn cloud_figure_has_points_fits_stein_curves_and_eq7_lines() {
    let pts = x29_points();
    let fit = fit_cloud(&pts).expect("fit");
    let f = cloud_figure(&pts, Some(&fit), &STEIN_FIG4B).expect("figure");
    check_figure(&f);
    assert_eq!(series(&f, "linear models").points, 6);
    for name in ["mean fit", "lower fit", "upper fit"] {
        assert!(series(&f, name).points > 10, "{name}");
    }
    let stein = f
        .series()
        .filter(|s| s.label.starts_with("Stein, Eq. 12c"))
        .count();
    assert_eq!(stein, 4);
    let six_db = series(&f, "M_s = 2.005");
    let [_, _, y, _] = six_db.bounds.expect("drawn");
    assert!((y - 2.0048).abs() < 1e-3);
    let pm = series(&f, "M_s = 1.307");
    let [_, _, y, _] = pm.bounds.expect("drawn");
    assert!((y - 1.3066).abs() < 1e-3);
    // Every point lies inside the window.
    let p = &f.panels[0];
    for q in &pts {
        assert!(q.p_u >= p.x_range[0] && q.p_u <= p.x_range[1]);
        assert!(q.ms >= p.y_range[0] && q.ms <= p.y_range[1]);
    }
}

#[test]
fn bad_inputs_are_errors_naming_the_field_not_panics() {
    let e = cloud_figure(
        &[CloudPoint {
            p_u: f64::NAN,
            ms: 1.2,
        }],
        None,
        &[],
    )
    .unwrap_err();
    assert!(e.to_string().contains("points[0].p_u"), "{e}");
    let e = cloud_figure(&[], None, &[]).unwrap_err();
    assert!(e.to_string().contains("points"), "{e}");
    let e = tradeoff_figure(&[TradeoffPoint {
        omega_1: -1.0,
        ms: Some(1.5),
        stein: None,
        floor: None,
    }])
    .unwrap_err();
    assert!(e.to_string().contains("tradeoff[0].omega_1"), "{e}");
    assert!(tradeoff_figure(&[]).is_err());
    let e = convergence_figures(&[]).unwrap_err();
    assert!(e.to_string().contains("designs"), "{e}");
}

#[test]
fn tradeoff_skips_missing_values_and_never_writes_nan() {
    let pts = [
        TradeoffPoint {
            omega_1: 1.0,
            ms: Some(1.4),
            stein: Some(1.3),
            floor: Some(1.1),
        },
        TradeoffPoint {
            omega_1: 2.0,
            ms: Some(f64::NAN),
            stein: Some(1.45),
            floor: Some(1.1),
        },
        TradeoffPoint {
            omega_1: 3.0,
            ms: Some(1.9),
            stein: None,
            floor: Some(1.1),
        },
    ];
    let f = tradeoff_figure(&pts).expect("figure");
    check_figure(&f);
    assert_eq!(series(&f, "achieved M_s (designs), points").points, 2);
    assert_eq!(series(&f, "Stein's estimate, Eq. 12c, points").points, 2);
    assert_eq!(series(&f, "rigorous floor of the plant, points").points, 3);
    assert_eq!(f.warnings.len(), 1);
}

#[test]
fn design_figures_include_convergence_against_iteration_and_time() {
    let job = demo_design_job().expect("job");
    let report = run_design(&job).map_err(|e| e.to_string()).expect("design");
    let problem = job.to_problem().expect("problem");
    let figs = design_figures(&problem, &report).expect("figures");
    let names: Vec<&str> = figs.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "sensitivity",
            "nyquist",
            "nichols",
            "convergence",
            "convergence_time"
        ]
    );
    for f in &figs {
        check_figure(f);
    }
    let c = &figs[3];
    assert_eq!(c.panels.len(), 2);
    let stable = report.trace.iter().filter(|e| e.ms.is_some()).count();
    let dots = &c.panels[0].series[0];
    assert_eq!(dots.kind, SeriesKind::Markers);
    // Every stable evaluation is a dot unless it is above the clipped window.
    assert!(dots.points >= 1 && dots.points <= stable);
    let best = series(c, "Nelder–Mead: best so far");
    let [_, _, lo, _] = best.bounds.expect("drawn");
    let min_ms = report
        .trace
        .iter()
        .filter_map(|e| e.ms)
        .fold(f64::INFINITY, f64::min);
    assert!((lo - min_ms).abs() < 1e-12);
    let inner_steps: usize = report.trace.iter().map(|e| e.inner.len()).sum();
    let inner_dots = &c.panels[1].series[1];
    // Every CCP step is a dot, except cold-start bounds above twice the
    // lowest one (clipped).
    let low = report
        .trace
        .iter()
        .flat_map(|e| e.inner.iter().map(|s| s.ms))
        .fold(f64::INFINITY, f64::min);
    let shown = report
        .trace
        .iter()
        .flat_map(|e| e.inner.iter())
        .filter(|s| s.ms <= 2.0 * low)
        .count();
    assert!(inner_dots.points >= shown && inner_dots.points <= inner_steps);
    let t = &figs[3];
    assert!(t.panels[0].x_range[1] >= report.trace.last().expect("trace").elapsed_us as f64 / 1e3);

    // Two labelled designs: one best-so-far line each.
    let figs = convergence_figures(&[("first", &report), ("second", &report)]).expect("figs");
    let lines = figs[0]
        .series()
        .filter(|s| s.label.ends_with("best so far"))
        .count();
    assert_eq!(lines, 2);
}

#[test]
fn figure_data_round_trips_through_json() {
    let l = demo_loop().expect("demo loop");
    let r = analyze(&l, &AnalysisOptions::default()).expect("analysis");
    let data = waterbed::plot::analysis_figure_data(&l, &r, None, None).expect("data");
    let text = serde_json::to_string(&data).expect("serialise");
    assert!(!text.contains("NaN") && !text.contains("null,null"));
    let back: FigureData = serde_json::from_str(&text).expect("parse");
    let a = data.render().expect("render");
    let b = back.render().expect("render again");
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.name, y.name);
        assert_eq!(x.svg, y.svg, "{} re-rendered from saved data", x.name);
        assert_eq!(x.panels.len(), y.panels.len());
        for (p, q) in x.panels.iter().zip(&y.panels) {
            let np: Vec<usize> = p.series.iter().map(|s| s.points).collect();
            let nq: Vec<usize> = q.series.iter().map(|s| s.points).collect();
            assert_eq!(np, nq, "{}", x.name);
        }
    }
    let dir = tmp("write");
    let paths = write_figures(&dir, &a).expect("write");
    assert_eq!(paths.len(), 3);
    for p in paths {
        assert!(p.exists());
    }
}

// ------------------------------------------------------------------ CLI

fn waterbed(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_waterbed"))
        .args(args)
        .output()
        .expect("binary runs")
}

/// The run succeeded (else its stderr is the message).
fn assert_ok(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `waterbed plot FILE --out DIR` succeeds.
fn plot_ok(file: &std::path::Path, out: &std::path::Path) {
    let run = waterbed(&[
        "plot",
        file.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_ok(&run);
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("waterbed-plot-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("tmp dir");
    d
}

fn svg_ok(path: &Path) {
    let s = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    roxmltree::Document::parse(&s).expect("well-formed SVG");
    assert!(!s.contains("NaN"));
}

const CLOUD: &str = r#"{"points": [{"p_u": 1.51, "ms": 1.3}, {"p_u": 2.86, "ms": 1.8},
                                   {"p_u": 5.12, "ms": 2.7}, {"p_u": 5.18, "ms": 2.0}]}"#;

#[test]
fn cli_plot_flags_write_svgs_and_keep_stdout_json() {
    let dir = tmp("flags");
    let job = dir.join("analyze.json");
    std::fs::write(
        &job,
        r#"{"loop": {"blocks": [{"tf": {"num": [4.0, 8.0], "den": [1.0, -1.0, 0.0]}},
                               {"tf": {"num": [20.0], "den": [1.0, 20.0]}}]}}"#,
    )
    .expect("write job");
    let plain = waterbed(&["analyze", job.to_str().expect("utf-8")]);
    let out_dir = dir.join("a");
    let with = waterbed(&[
        "analyze",
        job.to_str().expect("utf-8"),
        "--plot",
        out_dir.to_str().expect("utf-8"),
    ]);
    assert_ok(&with);
    assert_eq!(plain.stdout, with.stdout, "stdout JSON unchanged by --plot");
    let err = String::from_utf8_lossy(&with.stderr);
    for f in [
        "sensitivity.svg",
        "nyquist.svg",
        "nichols.svg",
        "analyze.figures.json",
    ] {
        assert!(err.contains(f), "stderr names {f}: {err}");
        assert!(out_dir.join(f).exists());
    }
    svg_ok(&out_dir.join("sensitivity.svg"));
    svg_ok(&out_dir.join("nyquist.svg"));
    svg_ok(&out_dir.join("nichols.svg"));

    // Re-render the saved data without recomputing, only one figure.
    let re = dir.join("re");
    let out = waterbed(&[
        "plot",
        out_dir
            .join("analyze.figures.json")
            .to_str()
            .expect("utf-8"),
        "--out",
        re.to_str().expect("utf-8"),
        "--only",
        "nyquist",
    ]);
    assert_ok(&out);
    assert!(out.stdout.is_empty());
    assert!(re.join("nyquist.svg").exists() && !re.join("sensitivity.svg").exists());
    assert_eq!(
        std::fs::read_to_string(re.join("nyquist.svg")).expect("read"),
        std::fs::read_to_string(out_dir.join("nyquist.svg")).expect("read"),
        "re-rendered figure identical"
    );

    // fit-cloud --plot with chosen Stein curves.
    let cloud = dir.join("cloud.json");
    std::fs::write(&cloud, CLOUD).expect("write");
    let c_dir = dir.join("c");
    let out = waterbed(&[
        "limit",
        "fit-cloud",
        cloud.to_str().expect("utf-8"),
        "--plot",
        c_dir.to_str().expect("utf-8"),
        "--stein",
        "3:40",
    ]);
    assert_ok(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert!(v.get("mean").is_some());
    svg_ok(&c_dir.join("cloud.svg"));
    let svg = std::fs::read_to_string(c_dir.join("cloud.svg")).expect("read");
    assert!(svg.contains("Ω₁ = 3, Ωa = 40 rad/s"));
}

#[test]
fn cli_plot_subcommand_reads_jobs_reports_and_tradeoff_files() {
    let dir = tmp("sub");
    // A fit-cloud job: fitted, then plotted.
    let cloud = dir.join("cloud.json");
    std::fs::write(&cloud, CLOUD).expect("write");
    plot_ok(&cloud, &dir.join("c"));
    svg_ok(&dir.join("c/cloud.svg"));
    // A fit-cloud output: its lines.
    let fit = waterbed(&["limit", "fit-cloud", cloud.to_str().expect("utf-8")]);
    let fit_file = dir.join("fit.json");
    std::fs::write(&fit_file, &fit.stdout).expect("write");
    plot_ok(&fit_file, &dir.join("f"));
    svg_ok(&dir.join("f/cloud.svg"));
    // A trade-off file.
    let t = dir.join("t.json");
    std::fs::write(
        &t,
        r#"{"tradeoff": [{"omega_1": 1, "ms": 1.4, "stein": 1.3, "floor": 1.1},
                         {"omega_1": 2, "ms": null, "stein": 1.5, "floor": 1.1},
                         {"omega_1": 3, "ms": 1.8, "stein": 1.7, "floor": 1.1}]}"#,
    )
    .expect("write");
    plot_ok(&t, &dir.join("t"));
    svg_ok(&dir.join("t/tradeoff.svg"));
    // A design report (as `waterbed design` prints it): convergence.
    let job = demo_design_job().expect("job");
    let report = run_design(&job).map_err(|e| e.to_string()).expect("design");
    let rep = dir.join("report.json");
    std::fs::write(&rep, serde_json::to_string(&report).expect("json")).expect("write");
    plot_ok(&rep, &dir.join("d"));
    svg_ok(&dir.join("d/convergence.svg"));
    svg_ok(&dir.join("d/convergence_time.svg"));
}

#[test]
fn cli_plot_bad_input_exits_2_with_a_message() {
    let dir = tmp("bad");
    let f = dir.join("x.json");
    std::fs::write(&f, r#"{"something": 1}"#).expect("write");
    let out_dir = dir.join("o");
    let out = waterbed(&[
        "plot",
        f.to_str().expect("utf-8"),
        "--out",
        out_dir.to_str().expect("utf-8"),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not figure data"));

    std::fs::write(&f, r#"{"tradeoff": [{"omega_1": -2, "ms": 1.5}]}"#).expect("write");
    let out = waterbed(&[
        "plot",
        f.to_str().expect("utf-8"),
        "--out",
        out_dir.to_str().expect("utf-8"),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("tradeoff[0].omega_1"));

    let cloud = dir.join("cloud.json");
    std::fs::write(&cloud, CLOUD).expect("write");
    let out = waterbed(&[
        "limit",
        "fit-cloud",
        cloud.to_str().expect("utf-8"),
        "--plot",
        out_dir.to_str().expect("utf-8"),
        "--stein",
        "oops",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--stein"));

    let out = waterbed(&[
        "plot",
        cloud.to_str().expect("utf-8"),
        "--out",
        out_dir.to_str().expect("utf-8"),
        "--only",
        "nyquist",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--only"));
}

// ------------------------------------------------------ scheduled gains

/// The demo's kind of scheduled envelope, small: `n` synthetic conditions
/// with qbar and Mach, under `law`.
fn scheduled(n: usize, law: ScheduleSpec) -> EnvelopeJob {
    synthetic_scheduled_envelope(n, 0.5, 5.0, law).expect("scheduled job")
}

fn linear_law() -> ScheduleSpec {
    ScheduleSpec {
        variables: vec!["qbar".into(), "mach".into()],
        polynomial_degree: Some(1),
        breakpoints: None,
        lead_regions: None,
        smoothness: None,
    }
}

/// The law's run, the independent run and the figure data over `variable`.
fn gains_of_job(job: &EnvelopeJob, variable: Option<&str>) -> (EnvelopeOutcome, ScheduleGainsData) {
    let prepared = job.prepare().expect("prepared");
    let control = RunControl::new();
    let law = run_prepared(&prepared, 2, &control, |_| {}).expect("law");
    let own = run_independent(&prepared, 2, &control, |_| {}).expect("independent");
    let data = schedule_gains_data(&prepared, &law, &own, variable).expect("gains data");
    (law, data)
}

/// The case's value of `variable`, from the job file.
fn sigma_of(job: &EnvelopeJob, i: usize, variables: &[String]) -> Vec<f64> {
    let values = job.cases[i].schedule.as_ref().expect("schedule values");
    variables.iter().map(|v| values[v]).collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1e-12)
}

/// The figure data holds, per case, the table evaluated there (by this
/// file's own implementation of the basis) and exactly the controller that
/// the same job without `schedule` designs for that case.
#[test]
fn gains_data_is_the_table_at_each_case_beside_the_independent_designs() {
    let job = scheduled(6, linear_law());
    let (law, data) = gains_of_job(&job, None);
    let s = law.schedule.as_ref().expect("a law");
    assert_eq!(data.variable, "qbar");
    assert_eq!(data.n_gains, 2);
    assert!(data.curve.is_empty() && data.breakpoints.is_empty());
    let mut alone = job.clone();
    alone.schedule = None;
    for c in &mut alone.cases {
        c.schedule = None;
    }
    let own = run_envelope_job(&alone, &RunControl::new()).expect("independent envelope");
    assert_eq!(data.cases.len(), 6);
    let mut differs = 0;
    for (i, c) in data.cases.iter().enumerate() {
        let sigma = sigma_of(&job, i, &s.variables);
        assert_eq!(c.x, sigma[0], "case {i}: x is its qbar");
        let want = law_at(s, &sigma);
        let got = c.law.as_ref().expect("law at a valid case");
        assert!(
            got.iter().zip(&want).all(|(a, b)| close(*a, *b)),
            "case {i}: {got:?} vs the table's {want:?}"
        );
        let k = own.cases[i].controller.as_ref().expect("own design");
        let opt = c.optimum.as_ref().expect("optimum");
        assert_eq!(opt, &vec![k.kp, k.ki], "case {i}: the independent design");
        // A law linear in qbar and Mach is not every case's optimum.
        if (opt[0] - got[0]).abs() > 1e-3 * opt[0].abs() {
            differs += 1;
        }
    }
    assert!(differs > 0, "the law differs from some case's optimum");
}

/// The SVG: one panel per gain with its axis labels, the two series in the
/// legend with one marker per case, the table's breakpoints and the
/// one-variable law's curve; the saved data re-renders identically through
/// `waterbed plot`.
#[test]
fn gains_figure_draws_law_optima_curve_and_breakpoints_and_re_renders() {
    let bp = std::collections::BTreeMap::from([("qbar".to_string(), vec![100.0, 240.0, 380.0])]);
    let law = ScheduleSpec {
        variables: vec![],
        polynomial_degree: None,
        breakpoints: Some(bp),
        lead_regions: None,
        smoothness: None,
    };
    let job = scheduled(5, law);
    let (out, data) = gains_of_job(&job, Some("qbar"));
    let s = out.schedule.as_ref().expect("a law");
    assert_eq!(data.breakpoints, vec![100.0, 240.0, 380.0]);
    assert!(!data.curve.is_empty());
    for p in &data.curve {
        let want = law_at(s, &[p.x]);
        assert!(close(p.gains[0], want[0]) && close(p.gains[1], want[1]));
    }
    let fig = render_schedule_gains(&data).expect("figure");
    check_figure(&fig);
    assert_eq!(fig.name, "gains");
    assert_eq!(fig.panels.len(), 2);
    let labels = texts(&fig.svg);
    for t in [
        "k_p",
        "k_i",
        "proportional gain k_p (loop units)",
        "integral gain k_i, 1/s",
    ] {
        assert!(labels.iter().any(|l| l == t), "{t:?} drawn");
    }
    assert!(fig.panels[0].x_label.starts_with("qbar"));
    let law_pts = series(&fig, "the law at each case");
    assert_eq!((law_pts.kind, law_pts.points), (SeriesKind::Markers, 5));
    assert!(law_pts.in_legend);
    let own = series(&fig, "each case's own optimum");
    assert_eq!(
        own.points,
        data.cases.iter().filter(|c| c.optimum.is_some()).count()
    );
    assert_eq!(series(&fig, "table breakpoints").segments, 3);
    assert!(series(&fig, "the law along qbar").points > 100);
    // The second panel's series share the first panel's legend entries.
    assert!(fig.panels[1].series.iter().all(|s| !s.in_legend));

    let dir = tmp("gains");
    let saved = FigureData {
        gains: Some(data),
        ..FigureData::default()
    };
    let file = dir.join("gains.figures.json");
    std::fs::write(&file, serde_json::to_string(&saved).expect("json")).expect("write");
    plot_ok(&file, &dir.join("re"));
    assert_eq!(
        std::fs::read_to_string(dir.join("re/gains.svg")).expect("re-rendered"),
        fig.svg
    );
}

#[test]
fn gains_data_refuses_an_unscheduled_run_and_an_unknown_variable() {
    let job = scheduled(3, linear_law());
    let prepared = job.prepare().expect("prepared");
    let control = RunControl::new();
    let own = run_independent(&prepared, 2, &control, |_| {}).expect("independent");
    let e = schedule_gains_data(&prepared, &own, &own, None).expect_err("no law");
    assert!(e.to_string().contains("schedule"), "{e}");
    let law = run_prepared(&prepared, 2, &control, |_| {}).expect("law");
    let e = schedule_gains_data(&prepared, &law, &own, Some("alpha")).expect_err("unknown");
    assert!(e.to_string().contains("\"alpha\""), "{e}");
    let mut bad = schedule_gains_data(&prepared, &law, &own, None).expect("data");
    bad.cases[1].law = Some(vec![1.0]);
    let e = render_schedule_gains(&bad).expect_err("one gain");
    assert!(e.to_string().contains("cases[1].law"), "{e}");
}

/// `waterbed envelope --plot` on a scheduled job writes the cloud and the
/// gains figure (over the chosen variable) with their data, keeps the JSON
/// report on stdout, and refuses an unknown `--gains-over` before running.
#[test]
fn cli_envelope_plot_writes_cloud_and_gains_of_a_scheduled_job() {
    let dir = tmp("envelope");
    let job = dir.join("scheduled.json");
    std::fs::write(
        &job,
        serde_json::to_string(&scheduled(4, linear_law())).expect("json"),
    )
    .expect("write");
    let out_dir = dir.join("figs");
    let run = waterbed(&[
        "envelope",
        job.to_str().expect("utf-8"),
        "--plot",
        out_dir.to_str().expect("utf-8"),
        "--gains-over",
        "mach",
    ]);
    assert_ok(&run);
    let report: serde_json::Value = serde_json::from_slice(&run.stdout).expect("JSON report");
    assert!(
        report["summary"]["schedule"]["table"].is_array(),
        "{report}"
    );
    assert_eq!(report["cases"].as_array().map(Vec::len), Some(4));
    let err = String::from_utf8_lossy(&run.stderr);
    for f in ["cloud.svg", "gains.svg", "envelope.figures.json"] {
        assert!(err.contains(f), "stderr names {f}: {err}");
    }
    svg_ok(&out_dir.join("cloud.svg"));
    let svg = std::fs::read_to_string(out_dir.join("gains.svg")).expect("gains.svg");
    assert!(svg.contains("mach (scheduling variable"), "x axis is mach");
    let re = dir.join("re");
    plot_ok(&out_dir.join("envelope.figures.json"), &re);
    assert_eq!(
        std::fs::read_to_string(re.join("gains.svg")).expect("re-rendered"),
        svg
    );

    let bad = waterbed(&[
        "envelope",
        job.to_str().expect("utf-8"),
        "--plot",
        out_dir.to_str().expect("utf-8"),
        "--gains-over",
        "alpha",
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--gains-over"));
}

// ------------------------------------------------------------- Nichols

/// L from a chart point [phase °, dB].
fn from_chart(p: f64, db: f64) -> Complex64 {
    Complex64::from_polar(10f64.powf(db / 20.0), p.to_radians())
}

/// δ with −1/F(δ) = L for the disk factor F = (1 + (1−σ)δ/2)/(1 − (1+σ)δ/2).
fn disk_delta(l: Complex64, skew: f64) -> Complex64 {
    let f = -1.0 / l;
    (f - 1.0) / (0.5 * (1.0 - skew) + 0.5 * (1.0 + skew) * f)
}

/// Every sample of the chart is L(jω) itself (to the 7 digits saved),
/// with the phase folded into (−360°, 0°].
fn assert_samples_are_the_loop(d: &NicholsData, l: &waterbed::lti::OpenLoop) {
    assert!(d.l.len() > 1000);
    for &[w, p, g] in &d.l {
        assert!(p > -360.0 && p <= 0.0, "phase {p} folded");
        let want = l.response(w);
        let got = from_chart(p, g);
        assert!(
            (got - want).norm() <= 1e-5 * want.norm(),
            "ω = {w}: chart {got} vs L {want}"
        );
    }
}

#[test]
fn nichols_chart_of_the_demo_loop_shows_its_contours_and_margins() {
    let l = demo_loop().expect("demo loop");
    let r = analyze(&l, &AnalysisOptions::default()).expect("analysis");
    let d = nichols_data(&l, &r, &NicholsPlotOptions::default()).expect("data");
    assert_samples_are_the_loop(&d, &l);
    // The curve never enters the M_s contour and touches it at ms_freq.
    for &[_, p, g] in &d.l {
        let dist = (1.0 + from_chart(p, g)).norm();
        assert!(
            dist >= (1.0 - 1e-5) / r.ms,
            "inside the M_s contour: {dist}"
        );
    }
    let [p, g] = d.nearest.expect("M_s point");
    assert_rel_close((1.0 + from_chart(p, g)).norm(), 1.0 / r.ms, 1e-9);
    for q in ms_contour(r.ms) {
        assert_rel_close((1.0 + from_chart(q[0], q[1])).norm(), 1.0 / r.ms, 1e-12);
    }
    // Gain-margin points sit at −180° with gain −k_m dB; phase-margin
    // points at 0 dB with phase −180° + φ_m (mod 360°).
    assert_eq!(d.gain_margins.len(), r.gain_margins.len());
    for (q, m) in d.gain_margins.iter().zip(&r.gain_margins) {
        assert!(
            (q.phase_deg + 180.0).abs() < 1e-6,
            "GM phase {}",
            q.phase_deg
        );
        assert!(
            (q.gain_db + m.db).abs() < 1e-8,
            "GM {} vs {}",
            q.gain_db,
            m.db
        );
    }
    assert_eq!(d.phase_margins.len(), r.phase_margins.len());
    for (q, m) in d.phase_margins.iter().zip(&r.phase_margins) {
        assert!(q.gain_db.abs() < 1e-8, "PM gain {}", q.gain_db);
        let off = (q.phase_deg - (-180.0 + m.deg)).rem_euclid(360.0);
        assert!(
            off.min(360.0 - off) < 1e-6,
            "PM {} vs {}",
            q.phase_deg,
            m.deg
        );
    }
    // The balanced disk margin's boundary is |δ| = α, and L at the disk
    // margin's frequency lies on it.
    let disk = d.disk.expect("balanced disk margin");
    assert_eq!(disk.skew, 0.0);
    for q in disk_region(disk.alpha, 0.0) {
        assert_rel_close(
            disk_delta(from_chart(q[0], q[1]), 0.0).norm(),
            disk.alpha,
            1e-12,
        );
    }
    let wd = disk.freq.expect("disk margin frequency");
    assert_rel_close(disk_delta(l.response(wd), 0.0).norm(), disk.alpha, 1e-9);

    let f = render_nichols(&d).expect("figure");
    check_figure(&f);
    let p = &f.panels[0];
    assert_eq!(p.x_range, [-360.0, 0.0]);
    assert!(p.y_range[0] <= -24.0 && p.y_range[1] >= 24.0);
    // The exclusion diamond's vertices are the ±6 dB / ±45° requirements.
    let ex = series(&f, "±6 dB / ±45° exclusion region");
    assert_eq!(ex.points, 5);
    assert_eq!(ex.bounds, Some([-225.0, -135.0, -6.0, 6.0]));
    // Eq. 7a: on the M_s = 2.0048 contour the nearest point below −1 is at
    // −6 dB (k_m ≥ 1/(1 − s_m) = 6 dB); above it, 20·log10(1 + s_m).
    let gm6 = series(&f, "M_s = 2.005 contour");
    let [_, _, lo, hi] = gm6.bounds.expect("drawn");
    assert!((lo + 6.0).abs() < 1e-3 && (hi - 20.0 * (1.0 + 1.0 / 2.0048f64).log10()).abs() < 1e-3);
    series(&f, "M_s = 1.307 contour");
    let curve = series(&f, "L(jω), ω > 0");
    // Broken at the fold; the delay's high-frequency turns leave the window.
    assert!(curve.points > 500 && curve.segments >= 2, "{curve:?}");
    assert_eq!(series(&f, "critical point").points, 1);
    assert_eq!(series(&f, "L at the M_s frequency").points, 1);
    assert!(series(&f, "gain-margin points").points >= 2);
    assert_eq!(
        series(&f, "phase-margin points").points,
        r.phase_margins.len()
    );
}

fn assert_rel_close(got: f64, want: f64, tol: f64) {
    assert!(
        (got - want).abs() <= tol * want.abs(),
        "{got} vs {want} (tolerance {tol})"
    );
}

/// Eq. 7c: the M_s = 1.3066 contour meets 0 dB at −180° ± 45°.
#[test]
fn nichols_eq7_phase_contour_crosses_0_db_at_45_degrees() {
    let c = ms_contour(1.0 / (2.0 * (22.5f64).to_radians().sin()));
    let mut crossings = Vec::new();
    for w in c.windows(2) {
        let ([p0, g0], [p1, g1]) = (w[0], w[1]);
        if g0 == 0.0 || (g0 < 0.0) != (g1 < 0.0) {
            crossings.push(p0 + (p1 - p0) * g0 / (g0 - g1));
        }
    }
    crossings.sort_by(f64::total_cmp);
    assert_eq!(crossings.len(), 2, "{crossings:?}");
    assert!((crossings[0] + 225.0).abs() < 0.05 && (crossings[1] + 135.0).abs() < 0.05);
}

/// k·e^{−sτ}/(s(s + 1)): phase −90° − atan ω − ωτ (folded), gain
/// 20·log10(k/(ω√(1 + ω²))); the chart is broken at every fold and
/// nowhere else.
#[test]
fn nichols_samples_match_the_closed_form_of_a_delayed_loop() {
    let (k, tau) = (0.8, 0.3);
    let l = tf_loop(&[(&[k], &[1.0, 1.0, 0.0])], tau);
    let r = report(&l);
    let d = nichols_data(&l, &r, &NicholsPlotOptions::default()).expect("data");
    assert_samples_are_the_loop(&d, &l);
    let mut folds = 0;
    for (i, &[w, p, g]) in d.l.iter().enumerate() {
        let phase = -90.0 - w.atan().to_degrees() - (w * tau).to_degrees();
        let folded = folded_phase_deg(Complex64::from_polar(1.0, phase.to_radians()));
        let off = (p - folded).abs();
        assert!(off.min(360.0 - off) < 1e-4, "ω = {w}: {p} vs {folded}");
        let gain = 20.0 * (k / (w * (1.0 + w * w).sqrt())).log10();
        assert!(
            (g - gain).abs() < 1e-5 * gain.abs().max(1.0),
            "ω = {w}: {g} vs {gain}"
        );
        if i > 0 && (p - d.l[i - 1][1]).abs() > 180.0 {
            folds += 1;
        }
    }
    let w_max = d.l.last().expect("samples")[0];
    let turns = ((90.0 + w_max.atan().to_degrees() + (w_max * tau).to_degrees()) / 360.0).floor();
    assert_eq!(folds as f64, turns, "one break per 360° of phase lag");
}

#[test]
fn nichols_refuses_bad_saved_data_naming_the_field() {
    let l = demo_loop().expect("demo loop");
    let r = analyze(&l, &AnalysisOptions::default()).expect("analysis");
    let d = nichols_data(&l, &r, &NicholsPlotOptions::default()).expect("data");
    let mut bad = d.clone();
    bad.window[1] = f64::NAN;
    let e = render_nichols(&bad).expect_err("NaN window");
    assert!(e.to_string().contains("nichols.window"), "{e}");
    let mut bad = d.clone();
    bad.ms = 0.5;
    let e = render_nichols(&bad).expect_err("M_s below 1");
    assert!(e.to_string().contains("nichols.ms"), "{e}");
    let bad_window = NicholsPlotOptions {
        window: Some([0.0, -360.0, -20.0, 20.0]),
        ..NicholsPlotOptions::default()
    };
    let e = nichols_data(&l, &r, &bad_window).expect_err("empty window");
    assert!(e.to_string().contains("window"), "{e}");
    let few = NicholsPlotOptions {
        points: Some(3),
        ..NicholsPlotOptions::default()
    };
    assert!(nichols_data(&l, &r, &few).is_err());
}

/// A phase just below 0° folds to −359.99999…°, which the saved 7 digits
/// would round to −360°, outside (−360°, 0°]: it is saved as 0°. Found by
/// the random-loop property test: −1e-4/(s − 4.11) with a 2 ms delay.
#[test]
fn nichols_saved_phases_stay_in_the_fold() {
    let l = tf_loop(&[(&[-1e-4], &[1.0, -4.109615556731132])], 0.002);
    let r = report(&l);
    let d = nichols_data(&l, &r, &NicholsPlotOptions::default()).expect("data");
    assert!(
        d.l.iter().any(|p| p[1] == 0.0),
        "a sample rounds onto the fold"
    );
    assert!(d.l.iter().all(|p| p[1] > -360.0 && p[1] <= 0.0));
}

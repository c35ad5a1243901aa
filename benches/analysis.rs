//! Frequency response and full analysis of the 10th-order X-29-class loop
//! with a 25 ms delay (the demo loop: PI + 2nd-order lead, Eq. 13 actuator,
//! short-period airframe, gyro lag — the same loop as
//! benches/data/loop10_delay.json, which benches/python_control_bench.py times
//! in python-control).

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use waterbed::analysis::time_response::{time_response, TimeResponseSpec};
use waterbed::analysis::{
    analyze, analyze_discrete, bode_integral, closed_loop_stability, closed_loop_stability_on,
    crossovers, disk_margins, peak_sensitivity, AnalysisOptions, GridResponse,
};
use waterbed::lti::{Block, FrequencyGrid};

fn bench(c: &mut Criterion) {
    let l = waterbed::job::demo_loop().expect("built-in loop");
    assert_eq!(l.den().degree(), 10);
    let grid = FrequencyGrid::log(0.01, 1000.0, 1000).expect("valid grid");
    let w = grid.as_slice().to_vec();

    c.bench_function("freqresp_10th_order_delay_1000pts", |b| {
        b.iter(|| black_box(l.response_on(black_box(&w))))
    });
    c.bench_function("nyquist_stability_10th_order_delay", |b| {
        b.iter(|| black_box(closed_loop_stability(black_box(&l))))
    });
    // The work python-control's stability_margins + a 10⁴-point M_s grid does
    // (benches/python_control_bench.py): all margins and M_s (and M_t).
    c.bench_function("margins_and_peaks_10th_order_delay", |b| {
        b.iter(|| {
            let grid = FrequencyGrid::auto(black_box(&l), 60);
            let g = GridResponse::new(&l, &grid);
            let m = crossovers(&l, &g);
            let p = peak_sensitivity(&l, &g, &[]);
            black_box((m, p))
        })
    });
    // The parts of the full analysis, on the automatic grid.
    let auto = FrequencyGrid::auto(&l, 60);
    let g = GridResponse::new(&l, &auto);
    c.bench_function("part_nyquist_stability_on_grid", |b| {
        b.iter(|| black_box(closed_loop_stability_on(&l, black_box(&g))))
    });
    c.bench_function("part_crossovers", |b| {
        b.iter(|| black_box(crossovers(&l, black_box(&g))))
    });
    c.bench_function("part_peaks", |b| {
        b.iter(|| black_box(peak_sensitivity(&l, black_box(&g), &[])))
    });
    // The balanced disk margin (α = 1/‖S − 1/2‖∞, its gain and phase
    // margins), refined as M_s is; python-control's disk_margins samples a
    // given grid only (benches/python_control_bench.py times it on 10⁴
    // points).
    c.bench_function("part_disk_margin_balanced", |b| {
        b.iter(|| black_box(disk_margins(&l, black_box(&g), &[], &[0.0], true)))
    });
    let pu = 3.143_819_034_784_589;
    c.bench_function("part_bode_integral", |b| {
        b.iter(|| black_box(bode_integral(&l, black_box(&g), pu, true, &[])))
    });
    let opts = AnalysisOptions::default();
    c.bench_function("full_analysis_10th_order_delay", |b| {
        b.iter(|| black_box(analyze(black_box(&l), &opts)))
    });
    // 10 s of the closed loop's responses to a reference and an output
    // disturbance step at the default step (5 ms, 2001 samples): with the
    // delay exact (refined to the default 1e-6 error target), and of the
    // same loop without its delay (exact ZOH at dt). python-control's
    // step_response of the Padé loop is timed by
    // benches/python_control_bench.py.
    let step = TimeResponseSpec {
        t_final: 10.0,
        dt: None,
        controller_blocks: None,
        max_error: None,
    };
    let delayed = time_response(None, l.blocks(), &step).expect("stable loop");
    assert!(delayed.error_estimate <= 1e-6);
    c.bench_function("step_response_10s_10th_order_delay", |b| {
        b.iter(|| black_box(time_response(None, black_box(l.blocks()), &step)))
    });
    let rational: Vec<Block> = l
        .blocks()
        .iter()
        .filter(|b| !matches!(b, Block::Delay(_)))
        .cloned()
        .collect();
    c.bench_function("step_response_10s_10th_order_rational", |b| {
        b.iter(|| black_box(time_response(None, black_box(&rational), &step)))
    });
    bench_discrete(c);
}

/// The demo loop at 40 Hz (docs/examples/analyze_digital.json: Tustin
/// controller, zero-order-hold plant with the 25 ms delay as one sample):
/// sampling it, and its whole unit-circle analysis.
fn bench_discrete(c: &mut Criterion) {
    use waterbed::analysis::discrete_response::discrete_time_response;
    let job: waterbed::job::AnalyzeJob =
        serde_json::from_str(include_str!("../docs/examples/analyze_digital.json"))
            .expect("docs example parses");
    let spec = job.loop_spec.clone();
    let l = spec.to_discrete_loop("loop").expect("discrete loop");
    let r = analyze_discrete(&l, &AnalysisOptions::default()).expect("analysis");
    assert!(r.closed_loop_stable);
    assert!(r.bode_integral.expect("integral").relative_error < 1e-9);
    c.bench_function("c2d_demo_loop_40hz", |b| {
        b.iter(|| black_box(black_box(&spec).to_discrete_loop("loop")))
    });
    c.bench_function("full_discrete_analysis_demo_40hz", |b| {
        b.iter(|| black_box(analyze_discrete(black_box(&l), &AnalysisOptions::default())))
    });
    // The four step responses over 10 s (400 samples), controller = the
    // first block.
    let (controller, plant) = l.blocks().split_at(1);
    let tr = TimeResponseSpec {
        t_final: 10.0,
        dt: None,
        controller_blocks: None,
        max_error: None,
    };
    c.bench_function("discrete_step_response_10s_demo_40hz", |b| {
        b.iter(|| {
            black_box(discrete_time_response(
                Some(black_box(controller)),
                plant,
                l.dt(),
                &tr,
            ))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);

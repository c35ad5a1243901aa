//! The hardest valid loops within the documented limits (order 200, clustered
//! roots, extreme scaling, delays from 1e-200 to 1e300 s, a resonance with
//! ζ = 1e-6, a marginal loop): the full analysis of each, timed by criterion,
//! and its peak heap measured by a counting allocator (printed before the
//! timings). Target: every case under 100 ms and 100 MB.
//!
//! `cargo bench --bench hardest`

use std::alloc::{GlobalAlloc, Layout, System};
use std::hint::black_box;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use waterbed::analysis::{analyze, AnalysisOptions};
use waterbed::lti::{LoopSpec, OpenLoop};

/// The system allocator, counting the bytes in use and their peak.
struct Counting;

static IN_USE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded unchanged to the system allocator.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = IN_USE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was allocated by `alloc` above with this layout.
        unsafe { System.dealloc(ptr, layout) };
        IN_USE.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Descending coefficients of (s + 1)^m, binomials rounded to f64.
fn binomial_poly(m: usize) -> Vec<f64> {
    let mut c = vec![1.0f64];
    for _ in 0..m {
        let mut next = vec![0.0; c.len() + 1];
        for (i, &ci) in c.iter().enumerate() {
            next[i] += ci;
            next[i + 1] += ci;
        }
        c = next;
    }
    c
}

fn tf(num: &[f64], den: &[f64]) -> serde_json::Value {
    serde_json::json!({"tf": {"num": num, "den": den}})
}

/// (name, loop) for every hard case.
fn cases() -> Vec<(&'static str, serde_json::Value)> {
    let mut out = Vec::new();
    out.push((
        "tf_(s+1)^200",
        serde_json::json!([tf(&[1.0], &binomial_poly(200))]),
    ));
    // K/(s+1)^20 with the upper gain margin exactly 2.
    let k = 0.5 / (std::f64::consts::PI / 20.0).cos().powi(20);
    out.push((
        "tf_k/(s+1)^20",
        serde_json::json!([tf(&[k], &binomial_poly(20))]),
    ));
    // 200 first-order lags −1 … −10.95 in one zpk, L(0) = 0.5.
    let poles: Vec<[f64; 2]> = (0..200).map(|i| [-(1.0 + 0.05 * i as f64), 0.0]).collect();
    let gain = 0.5 * poles.iter().map(|p| -p[0]).product::<f64>();
    out.push((
        "zpk_200_lags",
        serde_json::json!([{"zpk": {"poles": poles, "gain": gain}}]),
    ));
    // The same chain as 200 separate blocks.
    let k1 = 0.5f64.powf(1.0 / 200.0);
    let chain: Vec<_> = poles
        .iter()
        .map(|p| tf(&[k1 * -p[0]], &[1.0, -p[0]]))
        .collect();
    out.push(("tf_chain_200", serde_json::Value::Array(chain)));
    // 198 real poles −1 … −10.85.
    let p198: Vec<[f64; 2]> = (0..198).map(|i| [-(1.0 + 0.05 * i as f64), 0.0]).collect();
    out.push((
        "zpk_198_poles",
        serde_json::json!([{"zpk": {"poles": p198, "gain": 1.0}}]),
    ));
    out.push(("ss_200_badly_scaled", ss_badly_scaled(200)));
    for (name, tau) in [
        ("delay_1e-200", 1e-200),
        ("delay_1e3", 1e3),
        ("delay_1e8", 1e8),
        ("delay_1e300", 1e300),
    ] {
        out.push((
            name,
            serde_json::json!([tf(&[0.5], &[1.0, 1.0]), {"delay": tau}]),
        ));
    }
    out.push((
        "scaling_1e300",
        serde_json::json!([tf(&[1e300], &[1.0, 1e300, 1e300])]),
    ));
    out.push((
        "scaling_1e-320_lead",
        serde_json::json!([tf(&[1.0], &[1e-320, 1.0, 1.0])]),
    ));
    // A mode with ζ = 1e-6 at 16 rad/s behind an integrator and a delay.
    let (z, w0) = (1e-6, 16.0);
    out.push((
        "resonance_zeta_1e-6",
        serde_json::json!([
            tf(&[0.5], &[1.0, 0.0]),
            tf(&[w0 * w0], &[1.0, 2.0 * z * w0, w0 * w0]),
            {"delay": 0.02}
        ]),
    ));
    // ControlSystems.jl issue 941: ζ ≈ 9.4e-4 at 16 rad/s with a 1 s delay
    // and relative degree 1 (the grid runs to |L| = 1e-5, ~8 000 crossovers).
    out.push((
        "csj_issue941",
        serde_json::json!([
            tf(&[30.0, 0.6], &[1.0]),
            tf(&[0.04, 0.0001, 1.1], &[1.0, 0.03, 254.9]),
            tf(&[0.25], &[1.0, 1.0, 0.25]),
            {"delay": 1.0}
        ]),
    ));
    out.push((
        "marginal_6/(s(s+1)(s+2))",
        serde_json::json!([tf(&[6.0], &[1.0, 3.0, 2.0, 0.0])]),
    ));
    out
}

/// A stable 200-state chain D·A₀·D⁻¹ whose entries span 1e-8 … 1e8.
fn ss_badly_scaled(n: usize) -> serde_json::Value {
    let scale = |i: usize| 10f64.powf(-8.0 + 16.0 * i as f64 / (n - 1) as f64);
    let mut a = vec![vec![0.0; n]; n];
    for i in 0..n {
        a[i][i] = -(1.0 + i as f64 / n as f64);
        if i + 1 < n {
            a[i + 1][i] = scale(i + 1) / scale(i);
        }
    }
    let b: Vec<Vec<f64>> = (0..n)
        .map(|i| vec![if i == 0 { scale(0) } else { 0.0 }])
        .collect();
    let mut c = vec![0.0; n];
    c[n - 1] = 0.5 / scale(n - 1);
    serde_json::json!([{"ss": {"a": a, "b": b, "c": [c]}}])
}

/// The loop, or the error of a model that is refused (printed, not timed).
fn build(blocks: &serde_json::Value) -> Result<OpenLoop, waterbed::Error> {
    let spec: LoopSpec = serde_json::from_value(serde_json::json!({ "blocks": blocks }))
        .expect("the bench's loops are well formed");
    spec.to_open_loop("loop")
}

fn bench(c: &mut Criterion) {
    let opts = AnalysisOptions::default();
    let cases = cases();
    println!("peak heap and one-shot time of the full analysis (model built once):");
    for (name, blocks) in &cases {
        let l = match build(blocks) {
            Ok(l) => l,
            Err(e) => {
                println!("  {name:28} refused: {e}");
                continue;
            }
        };
        let base = IN_USE.load(Ordering::Relaxed);
        PEAK.store(base, Ordering::Relaxed);
        let t = Instant::now();
        let r = analyze(&l, &opts);
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let peak = (PEAK.load(Ordering::Relaxed) - base) as f64 / 1048576.0;
        let verdict = match &r {
            Ok(r) => format!("stable {} ms {:?}", r.closed_loop_stable, r.ms),
            Err(e) => format!("error: {e}"),
        };
        println!("  {name:28} {ms:9.2} ms  {peak:8.2} MiB  {verdict}");
    }
    let mut group = c.benchmark_group("hardest");
    group.sample_size(10);
    for (name, blocks) in &cases {
        let Ok(l) = build(blocks) else { continue };
        group.bench_function(format!("build_{name}"), |b| {
            b.iter(|| black_box(build(blocks)))
        });
        group.bench_function(format!("analyze_{name}"), |b| {
            b.iter(|| black_box(analyze(black_box(&l), &opts)))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

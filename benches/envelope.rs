//! `waterbed::job` envelopes at the X-59 study's scale (issue 13's
//! targets): the 1 303-case synthetic envelope designed case by case
//! (`pi_lead` each, in parallel over the machine's cores; target < 10 s)
//! and as one gain law linear in q̄ and Mach (target < 60 s). Each sample
//! is a whole envelope, so criterion's minimum of 10 samples makes this a
//! long bench: `WATERBED_BENCH_CASES=n` runs a smaller envelope.
//!
//! `cargo bench --bench envelope` (both), or
//! `cargo bench --bench envelope -- independent` (one).

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use waterbed::design::RunControl;
use waterbed::job::{
    run_envelope_job, synthetic_envelope, synthetic_scheduled_envelope, ScheduleSpec,
};

fn cases() -> usize {
    std::env::var("WATERBED_BENCH_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1303)
}

fn bench_envelopes(c: &mut Criterion) {
    let n = cases();
    let independent = synthetic_envelope(n, 0.0, 3.5).expect("envelope");
    let law: ScheduleSpec =
        serde_json::from_str(r#"{"variables": ["qbar", "mach"], "polynomial_degree": 1}"#)
            .expect("schedule");
    let scheduled = synthetic_scheduled_envelope(n, 0.0, 3.5, law).expect("envelope");
    let mut group = c.benchmark_group("envelope");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(30));
    group.bench_function(format!("independent_{n}"), |b| {
        b.iter(|| run_envelope_job(black_box(&independent), &RunControl::new()).expect("runs"))
    });
    group.bench_function(format!("scheduled_{n}"), |b| {
        b.iter(|| run_envelope_job(black_box(&scheduled), &RunControl::new()).expect("runs"))
    });
    group.finish();
}

criterion_group!(benches, bench_envelopes);
criterion_main!(benches);

//! The gRPC service end to end: an in-process server on an ephemeral
//! loopback port, called with tonic clients; every result must equal the
//! library's for the same input.

use std::net::SocketAddr;

use tokio::net::TcpListener;
use tonic::transport::Channel;
use tonic::Code;

use waterbed::job::{
    demo_design_job, demo_loop_spec, run_fit_cloud, run_fit_prototype, run_stein, AnalyzeJob,
    AnalyzeLimits, FitCloudJob, FitPrototypeJob, SteinJob,
};
use waterbed::limits::CloudPoint;
use waterbed::service::pb::waterbed_service_client::WaterbedServiceClient;
use waterbed::service::{convert, pb, serve_with_shutdown};

/// The Design reply for `job`, checked equal to the job runner's report
/// (the service's conversion of it; wall times differ run to run).
async fn design_equal_to_runner(
    client: &mut WaterbedServiceClient<Channel>,
    job: &waterbed::job::DesignJob,
) -> pb::DesignResponse {
    let got = client
        .design(convert::design_request(job))
        .await
        .unwrap()
        .into_inner();
    let mut want = convert::design_report(&waterbed::job::run_design(job).unwrap());
    (want.elapsed_ms, want.socp_ms, want.stability_ms) =
        (got.elapsed_ms, got.socp_ms, got.stability_ms);
    assert_eq!(got, want);
    got
}

/// Starts the server; it stops when the returned sender is dropped.
async fn start() -> (SocketAddr, tokio::sync::oneshot::Sender<()>) {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        serve_with_shutdown(listener, async {
            let _ = rx.await;
        })
        .await
        .unwrap();
    });
    (addr, tx)
}

async fn channel(addr: SocketAddr) -> Channel {
    Channel::from_shared(format!("http://{addr}"))
        .unwrap()
        .connect()
        .await
        .unwrap()
}

/// The status has `code` and its message starts with the field path `field`.
/// The code, the field path leading the message, and the same path in the
/// `google.rpc` details: `ErrorInfo` (domain `waterbed.v1`, metadata
/// `field`) and `BadRequest.FieldViolation` or `PreconditionFailure`.
fn assert_status(e: &tonic::Status, code: Code, field: &str) {
    use tonic_types::StatusExt;
    assert_eq!(e.code(), code, "{e:?}");
    assert!(e.message().starts_with(field), "{}", e.message());
    let path = e.message().split(": ").next().unwrap_or_default();
    let details = e.get_error_details();
    let info = details.error_info().expect("ErrorInfo details");
    assert_eq!(info.domain, "waterbed.v1", "{info:?}");
    assert_eq!(
        info.metadata.get("field").map(String::as_str),
        Some(path),
        "{info:?}"
    );
    match code {
        Code::InvalidArgument => {
            assert_eq!(info.reason, "INVALID_INPUT");
            let v = &details
                .bad_request()
                .expect("BadRequest details")
                .field_violations;
            assert_eq!(v.len(), 1);
            assert_eq!(v[0].field, path);
        }
        Code::FailedPrecondition => {
            assert_eq!(info.reason, "PRECONDITION");
            let v = &details
                .precondition_failure()
                .expect("PreconditionFailure details")
                .violations;
            assert_eq!((v.len(), v[0].subject.as_str()), (1, path));
        }
        Code::ResourceExhausted => {
            assert_eq!(info.reason, "RESOURCE_LIMIT");
            let v = &details
                .quota_failure()
                .expect("QuotaFailure details")
                .violations;
            assert_eq!((v.len(), v[0].subject.as_str()), (1, path));
        }
        _ => {}
    }
}

fn demo_limits() -> AnalyzeLimits {
    AnalyzeLimits {
        actuator_bandwidth: Some(20.2),
        structural_mode: Some(70.0),
        sample_rate_hz: Some(40.0),
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_rpc_matches_the_library() {
    let (addr, _stop) = start().await;
    let mut client = WaterbedServiceClient::new(channel(addr).await);

    // Analyze, with the limit section.
    let job = AnalyzeJob {
        loop_spec: demo_loop_spec(),
        grid: None,
        limits: Some(demo_limits()),
        disk_skews: None,
        requirements: None,
        time_response: None,
    };
    let lim = demo_limits();
    let request = pb::AnalyzeRequest {
        r#loop: Some(convert::loop_message(&job.loop_spec)),
        grid: None,
        limits: Some(pb::AnalyzeLimits {
            actuator_bandwidth: lim.actuator_bandwidth,
            structural_mode: lim.structural_mode,
            sample_rate_hz: lim.sample_rate_hz,
            ..Default::default()
        }),
        plots: false,
        disk_skews: Vec::new(),
        requirements: None,
        time_response: None,
    };
    let got = client.analyze(request).await.unwrap().into_inner();
    let want = waterbed::job::run_analyze(&job).unwrap();
    assert_eq!(got, convert::analyze_output(&want));
    assert!(got.limit.as_ref().unwrap().stein_ms.unwrap() > 1.0);
    assert_eq!(
        got.stability_method,
        pb::StabilityMethod::Nyquist as i32,
        "the demo loop has a delay"
    );

    // Disk margins at the skews asked for, as the job runner gives them; a
    // skew that is not finite is INVALID_ARGUMENT naming it.
    let mut skewed = job.clone();
    skewed.disk_skews = Some(vec![0.0, 0.5, -1.0]);
    let request = pb::AnalyzeRequest {
        r#loop: Some(convert::loop_message(&job.loop_spec)),
        disk_skews: vec![0.0, 0.5, -1.0],
        ..Default::default()
    };
    let got = client.analyze(request.clone()).await.unwrap().into_inner();
    skewed.limits = None;
    skewed.requirements = None;
    let want = waterbed::job::run_analyze(&skewed).unwrap();
    assert_eq!(
        got.disk_margins,
        convert::analyze_output(&want).disk_margins
    );
    assert_eq!(got.disk_margins.len(), 3);
    let mut bad = request.clone();
    bad.disk_skews = vec![0.0, f64::NAN];
    let e = client.analyze(bad).await.unwrap_err();
    assert_status(&e, Code::InvalidArgument, "disk_skews[1]");

    // Requirements (absent fields at their defaults) as the job runner
    // checks them; a bad limit is INVALID_ARGUMENT naming it.
    let mut checked = request.clone();
    checked.requirements = Some(pb::Requirements {
        phase_margin_deg: Some(50.0),
        ..Default::default()
    });
    let got = client.analyze(checked.clone()).await.unwrap().into_inner();
    skewed.requirements = Some(waterbed::analysis::requirements::Requirements {
        phase_margin_deg: 50.0,
        ..Default::default()
    });
    let want = waterbed::job::run_analyze(&skewed).unwrap();
    assert_eq!(
        got.requirements,
        convert::analyze_output(&want).requirements
    );
    assert!(got
        .requirements
        .iter()
        .any(|r| r.name == "phase_margin_deg" && r.limit == 50.0));
    checked.requirements = Some(pb::Requirements {
        gain_margin_db: Some(-3.0),
        ..Default::default()
    });
    let e = client.analyze(checked).await.unwrap_err();
    assert_status(&e, Code::InvalidArgument, "requirements.gain_margin_db");

    // Limit: Stein's estimate and an inverse.
    let got = client
        .limit(pb::LimitRequest {
            p_u: Some(6.0),
            omega_1: Some(3.0),
            omega_a: Some(40.0),
            ms: None,
            plant: None,
        })
        .await
        .unwrap()
        .into_inner();
    let want = run_stein(&SteinJob {
        p_u: Some(6.0),
        omega_1: Some(3.0),
        omega_a: Some(40.0),
        ms: None,
    })
    .unwrap();
    assert_eq!(got, convert::stein_report(&want));
    assert_eq!((got.stein_ms * 1e4).round() / 1e4, 1.7267);
    let inv = client
        .limit(pb::LimitRequest {
            p_u: Some(6.0),
            omega_1: Some(3.0),
            omega_a: None,
            ms: Some(got.stein_ms),
            plant: None,
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(inv.solved_for, "omega_a");
    assert!((inv.omega_a - 40.0).abs() < 1e-9);
    assert!(inv.floor.is_none());

    // Limit with a plant: p_u from the plant, and its rigorous floors.
    let plant = waterbed::job::demo_plant().unwrap();
    let mut plant_spec = demo_loop_spec();
    plant_spec.blocks.remove(0);
    let got = client
        .limit(pb::LimitRequest {
            omega_1: Some(2.0),
            omega_a: Some(20.2),
            plant: Some(convert::loop_message(&plant_spec)),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let p_u: f64 = waterbed::analysis::unstable_poles(&plant)
        .iter()
        .map(|p| p.re)
        .sum();
    assert_eq!(got.p_u, p_u);
    let want = run_stein(&SteinJob {
        p_u: Some(p_u),
        omega_1: Some(2.0),
        omega_a: Some(20.2),
        ms: None,
    })
    .unwrap();
    assert_eq!(got.stein_ms, want.stein_ms);
    let floor = waterbed::limits::plant_floor(&plant).unwrap();
    assert_eq!(got.floor, Some(convert::floor(&floor)));

    // FitCloud.
    let points = [(1.51, 1.3), (2.86, 1.8), (5.12, 2.7), (3.5, 2.0)];
    let got = client
        .fit_cloud(pb::FitCloudRequest {
            points: points
                .iter()
                .map(|&(p_u, ms)| pb::CloudPoint { p_u, ms })
                .collect(),
            plots: false,
        })
        .await
        .unwrap()
        .into_inner();
    let want = run_fit_cloud(&FitCloudJob {
        points: points
            .iter()
            .map(|&(p_u, ms)| CloudPoint { p_u, ms })
            .collect(),
    })
    .unwrap();
    assert_eq!(got, convert::cloud_fit(&want));

    // FitPrototype.
    let job = FitPrototypeJob {
        loop_spec: demo_loop_spec(),
        omega_1: None,
        frequencies: None,
    };
    let got = client
        .fit_prototype(pb::FitPrototypeRequest {
            r#loop: Some(convert::loop_message(&job.loop_spec)),
            omega_1: None,
            frequencies: None,
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        got,
        convert::prototype_fit(&run_fit_prototype(&job).unwrap())
    );

    // Design (deterministic; only the timings differ).
    let job = demo_design_job().unwrap();
    let got = design_equal_to_runner(&mut client, &job).await;
    assert!(got.analysis.as_ref().unwrap().closed_loop_stable);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn status_codes_name_the_field() {
    let (addr, _stop) = start().await;
    let mut client = WaterbedServiceClient::new(channel(addr).await);
    let mut lp = convert::loop_message(&demo_loop_spec());

    // A zero denominator in block 2: INVALID_ARGUMENT with the field path.
    lp.blocks[2].kind = Some(pb::block::Kind::Tf(pb::Tf {
        num: vec![1.0],
        den: vec![0.0, 0.0],
    }));
    let e = client
        .analyze(pb::AnalyzeRequest {
            r#loop: Some(lp.clone()),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_status(&e, Code::InvalidArgument, "loop.blocks[2].tf.den");

    // A block with no kind, and a missing loop.
    lp.blocks[1].kind = None;
    let e = client
        .analyze(pb::AnalyzeRequest {
            r#loop: Some(lp),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_status(&e, Code::InvalidArgument, "loop.blocks[1]:");
    let e = client
        .analyze(pb::AnalyzeRequest::default())
        .await
        .unwrap_err();
    assert_status(&e, Code::InvalidArgument, "loop: missing");

    // Stein with too few inputs names the proto field, not the CLI flag.
    let e = client
        .limit(pb::LimitRequest {
            p_u: Some(6.0),
            omega_1: Some(3.0),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_status(&e, Code::InvalidArgument, "omega_a");

    // A grid over the limit: RESOURCE_EXHAUSTED.
    let e = client
        .analyze(pb::AnalyzeRequest {
            r#loop: Some(convert::loop_message(&demo_loop_spec())),
            grid: Some(pb::Grid {
                w_min: 0.1,
                w_max: 10.0,
                points: 1_000_000,
            }),
            limits: None,
            plots: false,
            disk_skews: Vec::new(),
            requirements: None,
            time_response: None,
        })
        .await
        .unwrap_err();
    assert_status(&e, Code::ResourceExhausted, "grid.points");

    // Ω₁ beyond the bandwidth cap: no controller can meet it.
    let mut job = demo_design_job().unwrap();
    job.design.omega_1 = 10.0;
    let e = client
        .design(convert::design_request(&job))
        .await
        .unwrap_err();
    assert_status(&e, Code::FailedPrecondition, "design.omega_1");

    // No structure chosen.
    let mut request = convert::design_request(&demo_design_job().unwrap());
    request
        .design
        .as_mut()
        .unwrap()
        .controller
        .as_mut()
        .unwrap()
        .structure = 0;
    let e = client.design(request).await.unwrap_err();
    assert_status(&e, Code::InvalidArgument, "design.controller.structure");

    // A block over the order limit: RESOURCE_EXHAUSTED naming the block.
    let mut lp = convert::loop_message(&demo_loop_spec());
    let mut den = vec![0.0; 302];
    den[0] = 1.0;
    den[301] = 1.0;
    lp.blocks[3].kind = Some(pb::block::Kind::Tf(pb::Tf {
        num: vec![1.0],
        den,
    }));
    let e = client
        .analyze(pb::AnalyzeRequest {
            r#loop: Some(lp),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_status(&e, Code::ResourceExhausted, "loop.blocks[3].tf.den");

    // An envelope over 10⁴ cases, a sweep over 1000 values.
    let e = client
        .envelope(pb::EnvelopeRequest {
            cases: vec![pb::EnvelopeCase::default(); 10_001],
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_status(&e, Code::ResourceExhausted, "cases: 10001");
    let e = client
        .sweep(pb::SweepRequest {
            base: Some(convert::design_request(&demo_design_job().unwrap())),
            values: vec![1.0; 1001],
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");

    // Envelope and sweep field paths. A case without a plant costs that
    // case only: its result carries the error.
    let mut stream = client
        .envelope(pb::EnvelopeRequest {
            cases: vec![pb::EnvelopeCase {
                name: "no plant".into(),
                plant: None,
                controller: Some(convert::loop_message(&waterbed::lti::LoopSpec {
                    blocks: vec![waterbed::job::pi_lead2(0.15, 1.3, 11.0, 230.0)],
                })),
                ..Default::default()
            }],
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let mut errors = Vec::new();
    while let Some(ev) = stream.message().await.unwrap() {
        if let Some(pb::envelope_response::Event::Case(r)) = ev.event {
            errors.push(r.error);
        }
    }
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].starts_with("cases[0].plant: missing"),
        "{errors:?}"
    );
    let e = client
        .sweep(pb::SweepRequest {
            base: Some(convert::design_request(&demo_design_job().unwrap())),
            values: vec![1.0, -2.0],
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_status(&e, Code::InvalidArgument, "sweep.values[1]");

    // Specs no controller can meet: the reason and the plant's floors.
    let mut job = demo_design_job().unwrap();
    job.design.controller.gain_bounds = Some(waterbed::design::GainBounds {
        kp: Some([1e-6, 2e-6]),
        ki: Some([1e-6, 2e-6]),
        kd: None,
    });
    let e = client
        .design(convert::design_request(&job))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition, "{e:?}");
    assert!(e.message().contains("floor"), "{}", e.message());

    // The request id comes back.
    let mut request = tonic::Request::new(pb::LimitRequest {
        p_u: Some(1.0),
        omega_1: Some(1.0),
        omega_a: Some(10.0),
        ..Default::default()
    });
    request
        .metadata_mut()
        .insert("x-request-id", "test-42".parse().unwrap());
    let r = client.limit(request).await.unwrap();
    assert_eq!(r.metadata().get("x-request-id").unwrap(), "test-42");
}

/// The services a reflection client of version `$v` (`v1`, `v1alpha`: the
/// two generated modules have the same shape) lists over `$ch`.
macro_rules! list_services {
    ($v:ident, $ch:expr) => {{
        use tonic_reflection::pb::$v::server_reflection_client::ServerReflectionClient;
        use tonic_reflection::pb::$v::server_reflection_request::MessageRequest;
        use tonic_reflection::pb::$v::server_reflection_response::MessageResponse;
        use tonic_reflection::pb::$v::ServerReflectionRequest;
        let request = ServerReflectionRequest {
            host: String::new(),
            message_request: Some(MessageRequest::ListServices(String::new())),
        };
        let mut stream = ServerReflectionClient::new($ch)
            .server_reflection_info(tokio_stream::iter([request]))
            .await
            .unwrap()
            .into_inner();
        let response = stream.message().await.unwrap().unwrap();
        let Some(MessageResponse::ListServicesResponse(list)) = response.message_response else {
            panic!("unexpected reflection response {response:?}");
        };
        list.service
            .into_iter()
            .map(|s| s.name)
            .collect::<Vec<String>>()
    }};
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_and_reflection() {
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::health_client::HealthClient;
    use tonic_health::pb::HealthCheckRequest;

    let (addr, _stop) = start().await;
    let ch = channel(addr).await;

    let mut health = HealthClient::new(ch.clone());
    for service in ["", "waterbed.v1.WaterbedService"] {
        let r = health
            .check(HealthCheckRequest {
                service: service.to_string(),
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(r.status, ServingStatus::Serving as i32, "{service:?}");
    }

    // v1, and v1alpha (which grpcurl ≤ 1.8 and Python's grpcio-reflection ask).
    let v1 = list_services!(v1, ch);
    let v1alpha = list_services!(v1alpha, channel(addr).await);
    for names in [v1, v1alpha] {
        assert!(
            names.iter().any(|n| n == "waterbed.v1.WaterbedService"),
            "{names:?}"
        );
        assert!(
            names.iter().any(|n| n == "grpc.health.v1.Health"),
            "{names:?}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn design_stream_sends_progress_then_the_report() {
    use pb::design_stream_response::Event;
    let (addr, _stop) = start().await;
    let mut client = WaterbedServiceClient::new(channel(addr).await);
    let job = demo_design_job().unwrap();
    let mut stream = client
        .design_stream(pb::DesignStreamRequest::from(convert::design_request(&job)))
        .await
        .unwrap()
        .into_inner();
    let mut events = Vec::new();
    while let Some(e) = stream.message().await.unwrap() {
        events.push(e.event.unwrap());
    }
    let want = waterbed::job::run_design(&job).unwrap();
    let (last, progress) = events.split_last().unwrap();
    let Event::Report(report) = last else {
        panic!("the last event must be the report");
    };
    let mut expected = convert::design_report(&want);
    (expected.elapsed_ms, expected.socp_ms, expected.stability_ms) =
        (report.elapsed_ms, report.socp_ms, report.stability_ms);
    assert_eq!(report, &expected, "the streamed report is the library's");
    // One progress event per outer (argmin) iteration, in order.
    assert_eq!(progress.len() as u64, want.totals.outer_iterations);
    let mut best = f64::INFINITY;
    let mut elapsed = 0.0;
    for (i, e) in progress.iter().enumerate() {
        let Event::Progress(p) = e else {
            panic!("event {i} is not progress");
        };
        assert_eq!(p.index, i as u32);
        assert!(p.elapsed_ms >= elapsed, "elapsed goes back at {i}");
        elapsed = p.elapsed_ms;
        let ms = p.ms.expect("the demo design is stable from the first θ");
        assert!(ms <= best, "best M_s grows at event {i}: {ms} > {best}");
        best = ms;
        // The reported θ is one the search evaluated, with that M_s.
        assert!(
            want.trace
                .iter()
                .any(|t| t.theta == p.theta && t.ms == Some(ms)),
            "event {i}: θ {:?} with M_s {ms} not in the trace",
            p.theta
        );
        assert_eq!(p.phase, "nelder_mead");
    }
    // The final verification polishes the grid optimum of the search.
    assert!(
        (report.ms - best).abs() <= 1e-3 * best,
        "{} vs {best}",
        report.ms
    );
    // Bad input fails the call before any event.
    let mut job = demo_design_job().unwrap();
    job.design.omega_1 = 10.0;
    let e = client
        .design_stream(pb::DesignStreamRequest::from(convert::design_request(&job)))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sweep_streams_one_design_per_value_in_order() {
    let (addr, _stop) = start().await;
    let mut client = WaterbedServiceClient::new(channel(addr).await);
    let job = demo_design_job().unwrap();
    // 9 rad/s is beyond the 6.5 rad/s cap: that point fails, the sweep goes on.
    let values = vec![0.5, 1.0, 2.0, 9.0];
    let mut stream = client
        .sweep(pb::SweepRequest {
            base: Some(convert::design_request(&job)),
            variable: pb::SweepVariable::Omega1 as i32,
            values: values.clone(),
            plots: false,
        })
        .await
        .unwrap()
        .into_inner();
    let mut points = Vec::new();
    while let Some(p) = stream.message().await.unwrap() {
        points.push(p);
    }
    let sweep_job = waterbed::job::SweepJob {
        plant: job.plant.clone().expect("one plant"),
        limits: job.limits.clone(),
        design: job.design,
        sweep: waterbed::job::SweepSection {
            variable: waterbed::job::SweepVariableSpec::Omega1,
            values: values.clone(),
        },
    };
    let want =
        waterbed::job::run_sweep_job(&sweep_job, &waterbed::design::RunControl::new(), |_| {})
            .unwrap();
    assert_eq!(points.len(), values.len());
    for (i, (got, want)) in points.iter().zip(&want).enumerate() {
        assert_eq!(got.index, i as u32, "in order");
        assert_eq!(got.value, values[i]);
        assert_eq!(got.omega_1, values[i]);
        assert_eq!(got.ms, want.ms);
        assert_eq!(got.stein_ms, want.stein_ms);
        assert_eq!(got.floor, want.floor);
        assert!(got.floor.unwrap() >= 1.0);
    }
    // Feasible points: achieved M_s rises with Ω₁ and stays at or above the
    // floor; Stein's estimate rises too (Eq. 12c).
    for w in points[..3].windows(2) {
        assert!(w[1].ms.unwrap() >= w[0].ms.unwrap() * (1.0 - 1e-6));
        assert!(w[1].stein_ms.unwrap() > w[0].stein_ms.unwrap());
    }
    let last = &points[3];
    assert!(last.ms.is_none() && last.report.is_none());
    assert!(last.error.contains("omega_1"), "{}", last.error);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn envelope_streams_each_case_then_the_cloud_fit() {
    use pb::envelope_response::Event;
    let (addr, _stop) = start().await;
    let mut client = WaterbedServiceClient::new(channel(addr).await);
    let mut job = waterbed::job::synthetic_envelope(6, 0.5, 4.0).unwrap();
    // One case brings its own controller: analysed, not designed.
    let mut plant = demo_loop_spec();
    let controller = plant.blocks.remove(0);
    job.cases.push(waterbed::job::CaseSpec {
        name: Some("hand-tuned demo".into()),
        plant,
        controller: Some(waterbed::lti::LoopSpec {
            blocks: vec![controller],
        }),
        schedule: None,
        unreadable: None,
    });
    let mut stream = client
        .envelope(convert::envelope_request(&job))
        .await
        .unwrap()
        .into_inner();
    let mut events = Vec::new();
    while let Some(e) = stream.message().await.unwrap() {
        events.push(e.event.unwrap());
    }
    let (last, cases) = events.split_last().unwrap();
    let Event::Summary(summary) = last else {
        panic!("the last event must be the summary");
    };
    let want = waterbed::job::run_envelope_job(&job, &waterbed::design::RunControl::new()).unwrap();
    assert_eq!(cases.len(), job.cases.len());
    let mut seen = vec![false; cases.len()];
    for e in cases {
        let Event::Case(c) = e else {
            panic!("only cases before the summary")
        };
        let i = c.index as usize;
        assert!(!seen[i], "case {i} twice");
        seen[i] = true;
        let w = &want.cases[i];
        assert_eq!(c.name, w.name);
        assert_eq!(c.p_u, w.p_u);
        assert_eq!(c.ms, w.ms, "case {i}");
        assert_eq!(c.closed_loop_stable, Some(true), "case {i}: {}", c.error);
    }
    let hand = cases
        .iter()
        .find_map(|e| match e {
            Event::Case(c) if c.name == "hand-tuned demo" => Some(c.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!(hand.mode, pb::CaseMode::Analyzed as i32);
    let direct =
        waterbed::analysis::analyze(&waterbed::job::demo_loop().unwrap(), &Default::default())
            .unwrap();
    let ms = hand.ms.unwrap();
    assert!(
        (ms - direct.ms).abs() <= 1e-12 * direct.ms,
        "{ms} vs {}",
        direct.ms
    );
    // The fit is the library's fit of the streamed points.
    let points: Vec<CloudPoint> = want
        .cases
        .iter()
        .map(|c| CloudPoint {
            p_u: c.p_u.unwrap(),
            ms: c.ms.unwrap(),
        })
        .collect();
    let fit = waterbed::limits::fit_cloud(&points).unwrap();
    assert_eq!(summary.fit, Some(convert::cloud_fit(&fit)));
    assert_eq!((summary.cases, summary.failed), (7, 0));
    // The upper line bounds every point, the lower one sits below all.
    let f = summary.fit.as_ref().unwrap();
    let (lo, hi) = (f.lower.as_ref().unwrap(), f.upper.as_ref().unwrap());
    for p in &points {
        let y = p.ms.ln();
        assert!(y <= hi.a * p.p_u + hi.b + 1e-9);
        assert!(y >= lo.a * p.p_u + lo.b - 1e-9);
    }
}

/// Every figure is a well-formed SVG document without NaN.
fn check_figures(figures: &[pb::Figure], names: &[&str]) {
    let got: Vec<&str> = figures.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(got, names);
    for f in figures {
        let text = std::str::from_utf8(&f.svg).unwrap();
        let doc = roxmltree::Document::parse(text).unwrap();
        assert_eq!(doc.root_element().tag_name().name(), "svg", "{}", f.name);
        assert!(!text.contains("NaN"), "{}", f.name);
        // Drawn series: at least one polyline/path per figure.
        let drawn = doc
            .descendants()
            .filter(|n| matches!(n.tag_name().name(), "polyline" | "path"))
            .count();
        assert!(drawn > 0, "{}: nothing drawn", f.name);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plots_flag_returns_the_figures() {
    use pb::envelope_response::Event;
    let (addr, _stop) = start().await;
    let mut client = WaterbedServiceClient::new(channel(addr).await);
    let report = client
        .analyze(pb::AnalyzeRequest {
            r#loop: Some(convert::loop_message(&demo_loop_spec())),
            plots: true,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    check_figures(&report.figures, &["sensitivity", "nyquist", "nichols"]);
    // Without the flag: no figures, same numbers.
    let plain = client
        .analyze(pb::AnalyzeRequest {
            r#loop: Some(convert::loop_message(&demo_loop_spec())),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert!(plain.figures.is_empty());
    assert_eq!(plain.ms, report.ms);

    let mut request = convert::design_request(&demo_design_job().unwrap());
    request.plots = true;
    let d = client.design(request).await.unwrap().into_inner();
    check_figures(
        &d.figures,
        &[
            "sensitivity",
            "nyquist",
            "nichols",
            "convergence",
            "convergence_time",
        ],
    );

    let fit = client
        .fit_cloud(pb::FitCloudRequest {
            points: [(1.51, 1.3), (2.86, 1.8), (5.12, 2.7), (3.5, 2.0)]
                .iter()
                .map(|&(p_u, ms)| pb::CloudPoint { p_u, ms })
                .collect(),
            plots: true,
        })
        .await
        .unwrap()
        .into_inner();
    check_figures(&fit.figures, &["cloud"]);

    let mut request =
        convert::envelope_request(&waterbed::job::synthetic_envelope(3, 1.0, 3.0).unwrap());
    request.plots = true;
    let mut stream = client.envelope(request).await.unwrap().into_inner();
    let mut summary = None;
    while let Some(e) = stream.message().await.unwrap() {
        if let Some(Event::Summary(s)) = e.event {
            summary = Some(s);
        }
    }
    check_figures(&summary.unwrap().figures, &["cloud"]);

    // A scheduled envelope adds the gains figure; the independent designs
    // behind it are not streamed as cases.
    let law = waterbed::job::ScheduleSpec {
        variables: vec!["qbar".into(), "mach".into()],
        polynomial_degree: Some(1),
        breakpoints: None,
        lead_regions: None,
        smoothness: None,
    };
    let job = waterbed::job::synthetic_scheduled_envelope(3, 1.0, 3.0, law).unwrap();
    let mut request = convert::envelope_request(&job);
    request.plots = true;
    let mut stream = client.envelope(request).await.unwrap().into_inner();
    let (mut cases, mut summary) = (0, None);
    while let Some(e) = stream.message().await.unwrap() {
        match e.event {
            Some(Event::Summary(s)) => summary = Some(s),
            Some(Event::Case(_)) => cases += 1,
            Some(Event::Progress(_)) | None => {}
        }
    }
    assert_eq!(cases, 3);
    let summary = summary.unwrap();
    assert!(summary.schedule.is_some());
    check_figures(&summary.figures, &["cloud", "gains"]);
    let svg = String::from_utf8(summary.figures[1].svg.clone()).unwrap();
    assert!(svg.contains("the law at each case (from its table)"));
    // `gains_over` picks the variable the gains are drawn over: the figure
    // is the job layer's own over that variable; an unknown name fails
    // the call naming the field.
    let mut request = convert::envelope_request(&job);
    request.plots = true;
    request.gains_over = "mach".into();
    let mut stream = client.envelope(request.clone()).await.unwrap().into_inner();
    let mut over_mach = None;
    while let Some(e) = stream.message().await.unwrap() {
        if let Some(Event::Summary(s)) = e.event {
            over_mach = Some(s);
        }
    }
    let over_mach = over_mach.unwrap();
    check_figures(&over_mach.figures, &["cloud", "gains"]);
    let prepared = job.prepare().unwrap();
    let control = waterbed::design::RunControl::new();
    let law = waterbed::job::run_prepared(&prepared, 2, &control, |_| {}).unwrap();
    let own = waterbed::job::run_independent(&prepared, 2, &control, |_| {}).unwrap();
    let want = waterbed::plot::envelope_figure_data(&prepared, &law, Some(&own), Some("mach"))
        .unwrap()
        .render()
        .unwrap();
    assert_eq!(over_mach.figures[1].svg, want[1].svg.as_bytes());
    assert_ne!(over_mach.figures[1].svg, summary.figures[1].svg);
    request.gains_over = "altitude".into();
    let e = client.envelope(request).await.unwrap_err();
    assert_status(&e, Code::InvalidArgument, "gains_over");

    // Robust mode: one controller for all cases, over no scheduling
    // variable, so the cloud only; the law is the job layer's.
    let mut robust = job.clone();
    robust.schedule = None;
    robust.robust = true;
    let mut request = convert::envelope_request(&robust);
    request.plots = true;
    assert!(request.robust);
    let mut stream = client.envelope(request).await.unwrap().into_inner();
    let mut summary = None;
    while let Some(e) = stream.message().await.unwrap() {
        if let Some(Event::Summary(s)) = e.event {
            summary = Some(s);
        }
    }
    let summary = summary.unwrap();
    check_figures(&summary.figures, &["cloud"]);
    let law = summary.schedule.expect("the one controller as a law");
    let want = waterbed::job::run_envelope_job(&robust, &control).unwrap();
    let want = want.schedule.unwrap();
    assert!(law.variables.is_empty());
    assert_eq!(law.worst_ms, want.worst_ms);
    assert_eq!(law.table.len(), 1);
    assert_eq!(law.table[0].gains, want.table[0].gains);

    let mut stream = client
        .sweep(pb::SweepRequest {
            base: Some(convert::design_request(&demo_design_job().unwrap())),
            values: vec![1.0, 2.0],
            plots: true,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let mut points = Vec::new();
    while let Some(p) = stream.message().await.unwrap() {
        points.push(p);
    }
    assert!(
        points[0].figures.is_empty(),
        "the figure comes with the last point"
    );
    check_figures(&points[1].figures, &["tradeoff"]);
}

/// A multi-model design (`plants`) over gRPC: the reply equals the
/// library's report (wall times aside), lists every plant and names the
/// binding ones; a bad plant in the list is INVALID_ARGUMENT naming it, as
/// is `plant` beside `plants`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn multi_model_design_over_grpc() {
    let (addr, _stop) = start().await;
    let mut client = WaterbedServiceClient::new(channel(addr).await);
    let tf = |k: f64, a: f64| waterbed::lti::BlockSpec::Tf {
        num: vec![k],
        den: vec![1.0, -a],
    };
    let lag = waterbed::lti::BlockSpec::Tf {
        num: vec![1.0],
        den: vec![0.02, 1.0],
    };
    let plant = |k: f64, a: f64| waterbed::lti::LoopSpec {
        blocks: vec![tf(k, a), lag.clone()],
    };
    let mut job = demo_design_job().unwrap();
    job.plant = None;
    job.plants = vec![plant(4.0, 0.8), plant(3.0, 1.0), plant(5.0, 1.3)];
    job.limits.bandwidth_cap = 20.0;
    job.design.controller = serde_json::from_value(serde_json::json!({"structure": "pi"})).unwrap();
    job.design.omega_1 = 1.0;
    let got = design_equal_to_runner(&mut client, &job).await;
    assert_eq!(got.plants.len(), 3);
    let worst = got.plants.iter().map(|p| p.ms).fold(0.0, f64::max);
    assert_eq!(worst, got.ms);
    assert!(!got.binding_plants.is_empty());
    for &i in &got.binding_plants {
        assert!(got.plants[i as usize].binding);
    }

    let mut request = convert::design_request(&job);
    request.plants[1].blocks.clear();
    let e = client.design(request).await.unwrap_err();
    assert_status(&e, Code::InvalidArgument, "plants[1]");
    let mut request = convert::design_request(&job);
    request.plant = Some(request.plants[0].clone());
    let e = client.design(request).await.unwrap_err();
    assert_status(&e, Code::InvalidArgument, "plants");
}

/// The progress events of a scheduled envelope's stream: indices 0, 1, …;
/// within a run the iteration counter rises; evaluations and elapsed time
/// never go back; the best M_s so far never grows once known.
fn check_law_progress(progress: &[pb::DesignProgress]) {
    for (i, p) in progress.iter().enumerate() {
        assert_eq!(p.index, i as u32, "event {i}");
        assert_eq!(p.phase, "nelder_mead", "event {i}");
        assert_eq!(p.theta.len(), 2, "pi_lead: lead zero and pole");
        let Some(prev) = i.checked_sub(1).map(|j| &progress[j]) else {
            continue;
        };
        if p.run == prev.run {
            assert!(
                p.iteration > prev.iteration,
                "event {i}: {p:?} after {prev:?}"
            );
        } else {
            assert!(p.run > prev.run, "event {i}: run goes back");
        }
        assert!(p.evaluations >= prev.evaluations, "event {i}");
        assert!(p.elapsed_ms >= prev.elapsed_ms, "event {i}");
        if let (Some(ms), Some(before)) = (p.ms, prev.ms) {
            assert!(ms <= before, "event {i}: best M_s grows {before} → {ms}");
        }
    }
}

/// The five-case synthetic envelope under `law` (the job's `schedule`).
fn five_case_law(law: serde_json::Value) -> waterbed::job::EnvelopeJob {
    let law: waterbed::job::ScheduleSpec = serde_json::from_value(law).unwrap();
    waterbed::job::synthetic_scheduled_envelope(5, 0.5, 2.5, law).unwrap()
}

/// A reply's law equals the job runner's (wall times aside).
fn assert_law_is_the_runners(got: &pb::ScheduleOutcome, want: &waterbed::design::EnvelopeOutcome) {
    let mut want = convert::envelope_summary(want).schedule.unwrap();
    (want.elapsed_ms, want.socp_ms, want.stability_ms) =
        (got.elapsed_ms, got.socp_ms, got.stability_ms);
    assert_eq!(*got, want);
}

/// A scheduled envelope over gRPC: live progress of the law's design
/// first, then every case with the law's controller, then the summary
/// with the law, equal to the job runner's (wall times aside).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scheduled_envelope_over_grpc() {
    let (addr, _stop) = start().await;
    let mut client = WaterbedServiceClient::new(channel(addr).await);
    let job = five_case_law(serde_json::json!({"breakpoints": {"qbar": [100.0, 250.0, 400.0]}}));
    let mut stream = client
        .envelope(convert::envelope_request(&job))
        .await
        .unwrap()
        .into_inner();
    let (mut progress, mut cases, mut summary) = (Vec::new(), Vec::new(), None);
    while let Some(ev) = stream.message().await.unwrap() {
        assert!(summary.is_none(), "an event after the summary");
        match ev.event.unwrap() {
            pb::envelope_response::Event::Progress(p) => {
                assert!(cases.is_empty(), "progress after a case: {p:?}");
                progress.push(p);
            }
            pb::envelope_response::Event::Case(c) => cases.push(c),
            pb::envelope_response::Event::Summary(s) => summary = Some(s),
        }
    }
    let want = waterbed::job::run_envelope_job(&job, &waterbed::design::RunControl::new()).unwrap();
    assert!(!progress.is_empty(), "no progress before the first case");
    check_law_progress(&progress);
    // One event per outer iteration of the law's design; the last one's
    // best is the search's grid bound, which the final verification
    // polishes into the law's bound.
    let law = want.schedule.as_ref().unwrap();
    assert_eq!(progress.len() as u64, law.totals.outer_iterations);
    let best = progress.last().and_then(|p| p.ms).unwrap();
    assert!(
        (best - law.ms_bound).abs() <= 1e-3 * law.ms_bound,
        "{best} vs {}",
        law.ms_bound
    );
    assert_eq!(cases.len(), 5);
    for (got, want) in cases.iter().zip(&want.cases) {
        let mut want = convert::case_result(want);
        want.elapsed_ms = got.elapsed_ms;
        assert_eq!(*got, want);
        assert!(got.controller.is_some() && got.stein_ms.is_some());
    }
    let got = summary.unwrap().schedule.unwrap();
    assert_law_is_the_runners(&got, &want);
    assert_eq!(got.table.len(), 3);
    assert_eq!(got.breakpoints[0].values, vec![100.0, 250.0, 400.0]);

    // A case without its scheduling values: INVALID_ARGUMENT naming it.
    let mut request = convert::envelope_request(&job);
    request.cases[3].schedule.clear();
    let e = client.envelope(request).await.unwrap_err();
    assert_status(&e, Code::InvalidArgument, "cases[3].schedule");

    // The lead fixed per region: the summary's law, regions included,
    // equals the job runner's; a boundary on an unknown variable is
    // INVALID_ARGUMENT naming it.
    let job = five_case_law(serde_json::json!({
        "breakpoints": {"qbar": [100.0, 250.0, 400.0]},
        "lead_regions": {"qbar": [250.0]}
    }));
    let mut stream = client
        .envelope(convert::envelope_request(&job))
        .await
        .unwrap()
        .into_inner();
    let (mut summary, mut progress) = (None, Vec::new());
    while let Some(ev) = stream.message().await.unwrap() {
        match ev.event.unwrap() {
            pb::envelope_response::Event::Summary(s) => summary = Some(s),
            pb::envelope_response::Event::Progress(p) => progress.push(p),
            pb::envelope_response::Event::Case(_) => {}
        }
    }
    // The progress is the shared-lead law's search alone, in order.
    assert!(!progress.is_empty());
    check_law_progress(&progress);
    let want = waterbed::job::run_envelope_job(&job, &waterbed::design::RunControl::new()).unwrap();
    let got = summary.unwrap().schedule.unwrap();
    assert_law_is_the_runners(&got, &want);
    assert_eq!(got.lead_regions.len(), 2);
    assert_eq!((got.lead_zero, got.lead_pole), (None, None));
    // Every case in exactly one region.
    let mut cases: Vec<u32> = got
        .lead_regions
        .iter()
        .flat_map(|r| r.cases.clone())
        .collect();
    cases.sort_unstable();
    assert_eq!(cases, vec![0, 1, 2, 3, 4]);
    let mut request = convert::envelope_request(&job);
    let spec = request.schedule.as_mut().unwrap();
    spec.lead_regions
        .insert("alpha".into(), pb::Breakpoints { values: vec![1.0] });
    let e = client.envelope(request).await.unwrap_err();
    assert_status(&e, Code::InvalidArgument, "schedule.lead_regions.alpha");

    // A smoothed table: the summary's smoothing section is the runner's; a
    // tolerance out of range is INVALID_ARGUMENT naming it.
    let job = five_case_law(serde_json::json!({
        "breakpoints": {"qbar": [100.0, 250.0, 400.0]},
        "smoothness": {"ms_tolerance": 0.02}
    }));
    let request = convert::envelope_request(&job);
    assert_eq!(
        request.schedule.as_ref().unwrap().smoothness,
        Some(pb::SmoothnessSpec {
            ms_tolerance: Some(0.02)
        })
    );
    let mut stream = client.envelope(request).await.unwrap().into_inner();
    let mut summary = None;
    while let Some(ev) = stream.message().await.unwrap() {
        if let pb::envelope_response::Event::Summary(s) = ev.event.unwrap() {
            summary = Some(s);
        }
    }
    let want = waterbed::job::run_envelope_job(&job, &waterbed::design::RunControl::new()).unwrap();
    let got = summary.unwrap().schedule.unwrap();
    assert_law_is_the_runners(&got, &want);
    let sm = got.smoothing.as_ref().unwrap();
    assert_eq!(sm.ms_tolerance, 0.02);
    assert!(
        sm.roughness <= sm.roughness_before
            && sm.ms_bound <= sm.ms_bound_before * 1.02 * (1.0 + 1e-6)
    );
    let mut request = convert::envelope_request(&job);
    request.schedule.as_mut().unwrap().smoothness = Some(pb::SmoothnessSpec {
        ms_tolerance: Some(f64::NAN),
    });
    let e = client.envelope(request).await.unwrap_err();
    assert_status(
        &e,
        Code::InvalidArgument,
        "schedule.smoothness.ms_tolerance",
    );
}

/// `time_response` over gRPC: Analyze (with the controller split), Design
/// and DesignStream reply with the job runners' responses; a split past the
/// loop is INVALID_ARGUMENT naming it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn time_responses_over_grpc_are_the_runners() {
    use waterbed::analysis::time_response::TimeResponseSpec;
    let (addr, _stop) = start().await;
    let mut client = WaterbedServiceClient::new(channel(addr).await);
    let mut job: AnalyzeJob =
        serde_json::from_str(include_str!("../docs/examples/analyze.json")).unwrap();
    let spec = TimeResponseSpec {
        t_final: 2.0,
        dt: Some(2e-3),
        controller_blocks: Some(2),
        max_error: None,
    };
    job.time_response = Some(spec);
    let request = |job: &AnalyzeJob| pb::AnalyzeRequest {
        r#loop: Some(convert::loop_message(&job.loop_spec)),
        time_response: job
            .time_response
            .as_ref()
            .map(convert::time_response_message),
        ..Default::default()
    };
    let got = client.analyze(request(&job)).await.unwrap().into_inner();
    let want = waterbed::job::run_analyze(&AnalyzeJob {
        limits: None,
        ..job.clone()
    })
    .unwrap();
    assert_eq!(got, convert::analyze_output(&want));
    let t = got.time_response.as_ref().expect("a response");
    assert_eq!(t.t.len(), 1001);
    assert!(t.actuator.is_some() && t.input_disturbance.is_some());
    job.time_response = Some(TimeResponseSpec {
        controller_blocks: Some(7),
        ..spec
    });
    let e = client.analyze(request(&job)).await.unwrap_err();
    assert_status(&e, Code::InvalidArgument, "time_response.controller_blocks");

    let mut design = demo_design_job().unwrap();
    design.time_response = Some(TimeResponseSpec {
        controller_blocks: None,
        ..spec
    });
    design.requirements = Some(serde_json::from_value(serde_json::json!({})).unwrap());
    let got = design_equal_to_runner(&mut client, &design).await;
    // The requirements come back beside the response, as the runner checks them.
    assert!(got
        .requirements
        .iter()
        .any(|r| r.name == "phase_margin_deg"));
    let reference = got
        .time_response
        .and_then(|t| t.reference)
        .expect("a response");
    // The PI's integrator: no steady-state error.
    assert!((reference.final_value - 1.0).abs() < 1e-9);
    let mut stream = client
        .design_stream(pb::DesignStreamRequest::from(convert::design_request(
            &design,
        )))
        .await
        .unwrap()
        .into_inner();
    let mut last = None;
    while let Some(e) = stream.message().await.unwrap() {
        last = e.event;
    }
    let Some(pb::design_stream_response::Event::Report(r)) = last else {
        panic!("the stream ends with the report");
    };
    assert_eq!(r.time_response.and_then(|t| t.reference), Some(reference));

    // Envelope: every streamed case carries the runner's responses; a split
    // is INVALID_ARGUMENT naming it.
    let mut job = waterbed::job::synthetic_envelope(2, 0.5, 2.0).unwrap();
    job.time_response = Some(waterbed::analysis::time_response::TimeResponseSpec {
        t_final: 2.0,
        dt: Some(0.01),
        controller_blocks: None,
        max_error: None,
    });
    let mut stream = client
        .envelope(convert::envelope_request(&job))
        .await
        .unwrap()
        .into_inner();
    let mut cases = Vec::new();
    while let Some(ev) = stream.message().await.unwrap() {
        if let Some(pb::envelope_response::Event::Case(c)) = ev.event {
            cases.push(c);
        }
    }
    let want = waterbed::job::run_envelope_job(&job, &waterbed::design::RunControl::new()).unwrap();
    assert_eq!(cases.len(), 2);
    for got in &cases {
        let mut want = convert::case_result(&want.cases[got.index as usize]);
        want.elapsed_ms = got.elapsed_ms;
        assert_eq!(*got, want);
        assert!(got.time_response.is_some());
    }
    let mut request = convert::envelope_request(&job);
    request.time_response.as_mut().unwrap().controller_blocks = Some(1);
    let e = client.envelope(request).await.unwrap_err();
    assert_status(&e, Code::InvalidArgument, "time_response.controller_blocks");
}

/// A discrete loop over gRPC: the runner's report (poles in z, the
/// discrete Bode integral, `sample_time`), its figures on the unit circle,
/// and bad discrete blocks INVALID_ARGUMENT / FAILED_PRECONDITION naming
/// the field.
#[tokio::test]
async fn discrete_loops_over_grpc_are_the_runners() {
    let (addr, _stop) = start().await;
    let mut client = WaterbedServiceClient::new(channel(addr).await);
    let job: AnalyzeJob =
        serde_json::from_str(include_str!("../docs/examples/analyze_digital.json")).unwrap();
    let request = pb::AnalyzeRequest {
        r#loop: Some(convert::loop_message(&job.loop_spec)),
        ..Default::default()
    };
    let got = client.analyze(request.clone()).await.unwrap().into_inner();
    let want = waterbed::job::run_analyze(&job).unwrap();
    assert_eq!(got, convert::analyze_output(&want));
    assert_eq!(got.sample_time, Some(0.025));
    let b = got.bode_integral.as_ref().expect("discrete Bode integral");
    assert!(b.formula.contains("discrete") && b.relative_error < 1e-9);
    assert!(got.phase_margins[0].delay_margin_samples.is_some());

    // With limits, the distance to the limit in discrete form.
    let mut limited = job.clone();
    limited.limits = Some(AnalyzeLimits {
        actuator_bandwidth: Some(20.2),
        omega_1: Some(2.0),
        ..Default::default()
    });
    let got = client
        .analyze(pb::AnalyzeRequest {
            limits: Some(pb::AnalyzeLimits {
                actuator_bandwidth: Some(20.2),
                omega_1: Some(2.0),
                ..Default::default()
            }),
            ..request.clone()
        })
        .await
        .unwrap()
        .into_inner();
    let want = waterbed::job::run_analyze(&limited).unwrap();
    assert_eq!(got, convert::analyze_output(&want));
    let limit = got.limit.as_ref().expect("discrete limit section");
    assert_eq!(limit.sample_time, Some(0.025));
    let omega_a = limit.omega_a.as_ref().unwrap();
    assert_eq!(omega_a.nyquist, Some(std::f64::consts::PI / 0.025));
    assert_eq!(omega_a.used_for_stein, "hardware");
    assert!(limit
        .decomposition
        .as_ref()
        .unwrap()
        .ms_floor_above_omega_1
        .is_some());

    let plotted = client
        .analyze(pb::AnalyzeRequest {
            plots: true,
            ..request.clone()
        })
        .await
        .unwrap()
        .into_inner();
    let names: Vec<&str> = plotted.figures.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["sensitivity", "nyquist", "nichols"]);

    let mut lp = request.r#loop.clone().unwrap();
    let Some(pb::block::Kind::C2d(c)) = lp.blocks[0].kind.as_mut() else {
        panic!("the example's first block is a c2d");
    };
    c.method = 7;
    let e = client
        .analyze(pb::AnalyzeRequest {
            r#loop: Some(lp.clone()),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_status(&e, Code::InvalidArgument, "loop.blocks[0].c2d.method");
    let Some(pb::block::Kind::C2d(c)) = lp.blocks[0].kind.as_mut() else {
        unreachable!()
    };
    c.method = pb::C2dMethod::Tustin as i32;
    c.blocks.push(pb::Block {
        kind: Some(pb::block::Kind::Delay(0.01)),
    });
    let e = client
        .analyze(pb::AnalyzeRequest {
            r#loop: Some(lp.clone()),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_status(&e, Code::FailedPrecondition, "loop.blocks[0].c2d.method");
    lp.blocks[1].kind = Some(pb::block::Kind::Tf(pb::Tf {
        num: vec![1.0],
        den: vec![1.0, 1.0],
    }));
    let e = client
        .analyze(pb::AnalyzeRequest {
            r#loop: Some(lp),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_status(&e, Code::FailedPrecondition, "loop.blocks");
}

/// A digital design (`implementation`) over gRPC is the runner's, with the
/// law in z; a bad sample rate is INVALID_ARGUMENT naming it.
#[tokio::test]
async fn digital_design_over_grpc_is_the_runners() {
    let (addr, _stop) = start().await;
    let mut client = WaterbedServiceClient::new(channel(addr).await);
    let job: waterbed::job::DesignJob =
        waterbed::cli::parse_job(include_str!("../docs/examples/design_digital.json"), "-")
            .unwrap();
    let got = design_equal_to_runner(&mut client, &job).await;
    let imp = got.implementation.as_ref().expect("implementation section");
    assert_eq!(imp.sample_time, 0.025);
    assert_eq!(imp.computation_delay_samples, 1);
    assert!((imp.ms / imp.w_plane_ms - 1.0).abs() < 1e-9);
    assert_eq!(got.analysis.as_ref().unwrap().sample_time, Some(0.025));
    let limit = got.limit.as_ref().expect("limit in discrete form");
    assert_eq!(limit.sample_time, Some(0.025));
    assert_eq!(limit.floor.as_ref().unwrap().basis, "plant");
    // One digital law for two airframes, with step responses per plant.
    let mut multi = job.clone();
    let plant = multi.plant.take().unwrap();
    let mut other = plant.clone();
    if let waterbed::lti::BlockSpec::ShortPeriod(sp) = &mut other.blocks[1] {
        sp.m_alpha = 24.0;
    } else {
        panic!("the example's second block is the short period");
    }
    multi.plants = vec![plant, other];
    multi.time_response = Some(waterbed::analysis::time_response::TimeResponseSpec {
        t_final: 2.0,
        dt: None,
        controller_blocks: None,
        max_error: None,
    });
    let got = design_equal_to_runner(&mut client, &multi).await;
    assert_eq!(got.plants.len(), 2);
    assert!(got.plants.iter().all(|p| p.time_response.is_some()
        && p.limit
            .as_ref()
            .is_some_and(|l| l.sample_time == Some(0.025))));
    let mut bad = convert::design_request(&job);
    bad.implementation.as_mut().unwrap().sample_rate_hz = f64::NAN;
    let e = client.design(bad).await.unwrap_err();
    assert_status(&e, Code::InvalidArgument, "implementation.sample_rate_hz");
}

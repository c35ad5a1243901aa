//! The CLI's reports are the service's replies: each command's result is
//! turned into its reply message by the service's own conversion
//! ([`crate::service::convert`]) and written in protobuf's JSON mapping
//! ([`reply_to_json`]), so a report reads the same whichever door it came
//! from — the proto's field names, enums by name (`"STRUCTURE_PI_LEAD"`),
//! complex numbers as `{"re", "im"}`, counts as numbers, `"Infinity"` for an
//! unbounded peak, unset optional fields left out, never a `null`.
//!
//! Two commands print what a stream sends: `sweep` the array of its
//! `SweepResponse`s; `envelope` `{"cases": [CaseResult, ...], "summary":
//! EnvelopeSummary}` (cases in index order); `bench-optimizers`
//! `{"runs": [BenchRun, ...], "summary": BenchSummary}`. A design report adds one field
//! the reply does not carry, `trace` (one entry per outer evaluation, for
//! the convergence figures).

use serde_json::Value;

use super::CliError;
use crate::design::{DesignReport, EnvelopeOutcome, SweepPoint};
use crate::job::{AnalyzeOutput, BenchOutcome, FitPrototypeOutput, SteinOutput};
use crate::limits::{CloudFit, LimitReport, SensitivityFloor};
use crate::service::convert;
use crate::service::json::reply_to_json;

/// `msg`, the message `name`, as JSON; a failure is the CLI's own (exit 1).
fn reply<M: prost::Message>(name: &str, msg: &M) -> Result<Value, CliError> {
    reply_to_json(name, msg).map_err(|e| CliError {
        code: 1,
        message: format!("cannot write the {name} as JSON: {e}"),
    })
}

/// `waterbed analyze`: the `AnalyzeResponse`.
pub fn analyze(out: &AnalyzeOutput) -> Result<Value, CliError> {
    reply("AnalyzeResponse", &convert::analyze_output(out))
}

/// `waterbed design`: the `DesignResponse` with the `trace`.
pub fn design(report: &DesignReport) -> Result<Value, CliError> {
    let mut v = reply("DesignResponse", &convert::design_report(report))?;
    let mut trace = serde_json::to_value(&report.trace).map_err(|e| CliError {
        code: 1,
        message: format!("cannot write the design trace as JSON: {e}"),
    })?;
    drop_nulls(&mut trace);
    if let Value::Object(fields) = &mut v {
        fields.insert("trace".into(), trace);
    }
    Ok(v)
}

/// Leaves out unset optional fields (serde writes them as `null`), as the
/// mapping does.
fn drop_nulls(v: &mut Value) {
    match v {
        Value::Object(fields) => {
            fields.retain(|_, x| !x.is_null());
            fields.values_mut().for_each(drop_nulls);
        }
        Value::Array(items) => items.iter_mut().for_each(drop_nulls),
        _ => {}
    }
}

/// `waterbed sweep`: the `SweepResponse` of every point, in order.
pub fn sweep(points: &[SweepPoint]) -> Result<Value, CliError> {
    points
        .iter()
        .map(|p| reply("SweepResponse", &convert::sweep_point(p)))
        .collect::<Result<Vec<_>, _>>()
        .map(Value::Array)
}

/// `waterbed envelope`: every `CaseResult` in index order, then the
/// `EnvelopeSummary`.
pub fn envelope(out: &EnvelopeOutcome) -> Result<Value, CliError> {
    let cases = out
        .cases
        .iter()
        .map(|c| reply("CaseResult", &convert::case_result(c)))
        .collect::<Result<Vec<_>, _>>()?;
    let summary = reply("EnvelopeSummary", &convert::envelope_summary(out))?;
    Ok(serde_json::json!({"cases": cases, "summary": summary}))
}

/// `waterbed bench-optimizers`: every `BenchRun` in the order they ran,
/// then the `BenchSummary`.
pub fn bench(out: &BenchOutcome) -> Result<Value, CliError> {
    let runs = out
        .runs
        .iter()
        .map(|r| reply("BenchRun", &convert::bench_run(r)))
        .collect::<Result<Vec<_>, _>>()?;
    let summary = reply("BenchSummary", &convert::bench_summary(out))?;
    Ok(serde_json::json!({"runs": runs, "summary": summary}))
}

/// `waterbed limit stein`: the `LimitResponse`.
pub fn stein(out: &SteinOutput) -> Result<Value, CliError> {
    reply("LimitResponse", &convert::stein_report(out))
}

/// `waterbed limit fit-cloud`: the `FitCloudResponse`.
pub fn fit_cloud(fit: &CloudFit) -> Result<Value, CliError> {
    reply("FitCloudResponse", &convert::cloud_fit(fit))
}

/// `waterbed limit fit-prototype`: the `FitPrototypeResponse`.
pub fn fit_prototype(out: &FitPrototypeOutput) -> Result<Value, CliError> {
    reply("FitPrototypeResponse", &convert::prototype_fit(out))
}

/// `waterbed limit floor`: the `SensitivityFloor` message.
pub fn floor(f: &SensitivityFloor) -> Result<Value, CliError> {
    reply("SensitivityFloor", &convert::floor(f))
}

/// `waterbed limit report`: the `DistanceReport` message.
pub fn limit_report(r: &LimitReport) -> Result<Value, CliError> {
    reply("DistanceReport", &convert::limit_report(r))
}

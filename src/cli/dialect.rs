//! The JSON a job file may be written in: the CLI's own (snake_case names,
//! `"pi_lead"`, poles as `[re, im]`), or protobuf's JSON mapping of the
//! same request — exactly what grpcurl (`-d @`) and Python's
//! `json_format.ParseDict` send to the service, read through the proto's
//! descriptor set ([`crate::service::json::request_from_json`]) and turned
//! into the job by the service's own conversion. A file written in the
//! mapping therefore moves unchanged between a pipeline's CLI step and its
//! gRPC step, and the CLI's own spellings stay accepted.

use serde::de::DeserializeOwned;

use super::CliError;
use crate::job::{
    default_workers, AnalyzeJob, DesignJob, EnvelopeJob, FitCloudJob, FitPrototypeJob, SweepJob,
};
use crate::service::json::request_from_json;
use crate::service::{convert, pb};

/// A job type with its request message in `waterbed.v1`.
pub trait RequestJob: DeserializeOwned + Sized {
    /// The request message's name (`AnalyzeRequest`, …).
    const MESSAGE: &'static str;
    /// The generated request type.
    type Request: prost::Message + Default;
    /// The job the service would run for this request.
    fn from_request(r: &Self::Request) -> crate::Result<Self>;
    /// Whether every part of the job read (an envelope keeps the cases
    /// that do not read as results with their errors; such a job is tried
    /// in the other dialect before it is taken).
    fn fully_read(&self) -> bool {
        true
    }
}

macro_rules! request_job {
    ($job:ty, $msg:ident, |$r:ident| $convert:expr) => {
        impl RequestJob for $job {
            const MESSAGE: &'static str = stringify!($msg);
            type Request = pb::$msg;
            fn from_request($r: &pb::$msg) -> crate::Result<Self> {
                $convert
            }
        }
    };
}

request_job!(AnalyzeJob, AnalyzeRequest, |r| convert::analyze_job(r));
request_job!(DesignJob, DesignRequest, |r| convert::design_job(r));
request_job!(SweepJob, SweepRequest, |r| convert::sweep_job(r));
request_job!(FitCloudJob, FitCloudRequest, |r| Ok(
    convert::fit_cloud_job(r)
));
request_job!(FitPrototypeJob, FitPrototypeRequest, |r| {
    convert::fit_prototype_job(r)
});
impl RequestJob for EnvelopeJob {
    const MESSAGE: &'static str = "EnvelopeRequest";
    type Request = pb::EnvelopeRequest;
    fn from_request(r: &pb::EnvelopeRequest) -> crate::Result<Self> {
        let mut job = convert::envelope_job(r, default_workers())?;
        // The request carries no worker count: the machine's cores, as a
        // CLI job without `workers`.
        job.workers = None;
        Ok(job)
    }
    fn fully_read(&self) -> bool {
        self.cases.iter().all(|c| c.unreadable.is_none())
    }
}

/// The job in `text` (from `what`), in either dialect. When neither reads
/// it, the error gives both reasons, the CLI's first.
pub fn parse_job<J: RequestJob>(text: &str, what: &str) -> Result<J, CliError> {
    let own = match serde_json::from_str::<J>(text) {
        Ok(job) if job.fully_read() => return Ok(job),
        Ok(partly) => Ok(partly),
        Err(e) => Err(e),
    };
    let (request, own) = match (request_from_json::<J::Request>(J::MESSAGE, text), own) {
        (Ok(request), own) => (request, own),
        // Read in the CLI's own JSON, some cases with their errors.
        (Err(_), Ok(partly)) => return Ok(partly),
        (Err(mapped), Err(own)) => {
            return Err(CliError::input(format!(
            "{what}: invalid job: {own} (nor is it a request in protobuf's JSON mapping: {mapped})"
        )))
        }
    };
    match (J::from_request(&request), own) {
        (Ok(job), Ok(partly)) if !job.fully_read() => Ok(partly),
        (Ok(job), _) => Ok(job),
        (Err(_), Ok(partly)) => Ok(partly),
        (Err(e), Err(_)) => Err(e.into()),
    }
}

//! The status codes of requests that never reach a handler.
//!
//! tonic decodes the request before our handler runs and answers its own
//! failures: a message over the size limit gets OUT_OF_RANGE and a frame
//! that is not a valid protobuf message (or ends early) gets INTERNAL. The
//! contract (docs/service.md) says RESOURCE_EXHAUSTED for the first and
//! INVALID_ARGUMENT for the second — INTERNAL is kept for numerical
//! failures on valid input. [`DocumentedCodes`] wraps the generated server
//! and rewrites exactly those answers. They are trailers-only responses
//! (the `grpc-status` is in the headers, the body empty), so rewriting the
//! headers is enough; a status sent by a handler is never touched, because
//! tonic's messages are matched by their fixed prefixes.
//!
//! A message with the compressed flag but no `grpc-encoding` keeps INTERNAL,
//! as the gRPC compression spec requires.

use std::convert::Infallible;
use std::future::Future;
use std::pin::Pin;
use std::task::{Context, Poll};

use tonic::body::Body;
use tonic::codegen::{http, Service};
use tonic::server::NamedService;
use tonic::{Code, Status};

/// tonic's message for a request over `max_decoding_message_size`.
const TOO_LARGE: &str = "Error, decoded message length too large";
/// Messages of request frames tonic could not decode: prost's decode error,
/// a body that ends inside a frame, an unknown compression flag, a unary
/// call without its message.
const UNDECODABLE: [&str; 4] = [
    "failed to decode Protobuf message",
    "Unexpected EOF decoding stream",
    "protocol error: received message with invalid compression flag",
    "Missing request message",
];

/// The documented code for a status tonic produced itself, if it differs.
pub fn documented(status: &Status) -> Option<Code> {
    let m = status.message();
    match status.code() {
        Code::OutOfRange if m.starts_with(TOO_LARGE) => Some(Code::ResourceExhausted),
        Code::Internal if UNDECODABLE.iter().any(|p| m.starts_with(p)) => {
            Some(Code::InvalidArgument)
        }
        _ => None,
    }
}

/// Rewrites a trailers-only response's status to the documented code.
fn rewrite(headers: &mut http::HeaderMap) {
    let Some(status) = Status::from_header_map(headers) else {
        return;
    };
    if let Some(code) = documented(&status) {
        let fixed = Status::new(code, status.message().to_string());
        // Only the two status headers change; on the (never expected)
        // failure to encode them the original answer stands.
        let mut h = http::HeaderMap::new();
        if fixed.add_header(&mut h).is_ok() {
            for (k, v) in h.iter() {
                headers.insert(k.clone(), v.clone());
            }
        }
    }
}

/// The generated server with tonic's own decoding failures answered with
/// the documented codes.
#[derive(Debug, Clone)]
pub struct DocumentedCodes<S>(pub S);

impl<S: NamedService> NamedService for DocumentedCodes<S> {
    const NAME: &'static str = S::NAME;
}

impl<S, B> Service<http::Request<B>> for DocumentedCodes<S>
where
    S: Service<http::Request<B>, Response = http::Response<Body>, Error = Infallible>,
    S::Future: Send + 'static,
{
    type Response = http::Response<Body>;
    type Error = Infallible;
    type Future = Pin<Box<dyn Future<Output = Result<Self::Response, Infallible>> + Send>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.0.poll_ready(cx)
    }

    fn call(&mut self, req: http::Request<B>) -> Self::Future {
        let fut = self.0.call(req);
        Box::pin(async move {
            let mut response = fut.await?;
            rewrite(response.headers_mut());
            Ok(response)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_tonics_own_answers_are_rewritten() {
        let big = Status::out_of_range(format!(
            "{TOO_LARGE}: found 16777278 bytes, the limit is: 16777216 bytes"
        ));
        assert_eq!(documented(&big), Some(Code::ResourceExhausted));
        let bad = Status::internal("failed to decode Protobuf message: invalid wire type");
        assert_eq!(documented(&bad), Some(Code::InvalidArgument));
        let eof = Status::internal("Unexpected EOF decoding stream.");
        assert_eq!(documented(&eof), Some(Code::InvalidArgument));
        // Ours: a numerical failure stays INTERNAL, a range stays OUT_OF_RANGE.
        let ours = Status::internal("numerical failure in cloud fit: x");
        assert_eq!(documented(&ours), None);
        assert_eq!(documented(&Status::out_of_range("omega: 5")), None);
        let flag = Status::internal(
            "protocol error: received message with compressed-flag but no grpc-encoding was specified",
        );
        assert_eq!(documented(&flag), None);
    }

    #[test]
    fn headers_are_rewritten() {
        let mut h = http::HeaderMap::new();
        Status::out_of_range(format!(
            "{TOO_LARGE}: found 20 bytes, the limit is: 10 bytes"
        ))
        .add_header(&mut h)
        .unwrap();
        rewrite(&mut h);
        let s = Status::from_header_map(&h).unwrap();
        assert_eq!(s.code(), Code::ResourceExhausted);
        assert!(s.message().starts_with(TOO_LARGE));
    }
}

//! The optional `time_response` section of analyze and design jobs: its
//! validation (before any work) and the responses, which never cost the
//! job its other results.

use crate::analysis::time_response::{time_response, TimeResponse, TimeResponseSpec};
use crate::lti::Block;
use crate::{Error, Result};

/// Validates `spec` for a loop of `loop_blocks` blocks (`None`: a design
/// job, whose controller is known, so `controller_blocks` is refused).
/// Errors name `time_response.<field>`.
pub(crate) fn check_time_response(
    spec: &TimeResponseSpec,
    loop_blocks: Option<usize>,
) -> Result<()> {
    spec.grid()?;
    match (spec.controller_blocks, loop_blocks) {
        (Some(_), None) => Err(Error::invalid(
            "time_response.controller_blocks",
            "a design job knows its controller; remove controller_blocks",
        )),
        (Some(k), Some(n)) if k > n => Err(Error::invalid(
            "time_response.controller_blocks",
            format!("is {k}; the loop has {n} blocks"),
        )),
        _ => Ok(()),
    }
}

/// The step responses of `controller`·`plant`, or `None` with the reason
/// in `warnings` (an unstable closed loop, a loop the simulation refuses):
/// the report keeps everything else.
pub(crate) fn respond_or_warn(
    controller: Option<&[Block]>,
    plant: &[Block],
    spec: &TimeResponseSpec,
    closed_loop_stable: bool,
    warnings: &mut Vec<String>,
) -> Option<TimeResponse> {
    respond_with_or_warn(closed_loop_stable, warnings, || {
        time_response(controller, plant, spec)
    })
}

/// The responses `respond` computes, or `None` with the reason in
/// `warnings` (an unstable closed loop, a loop the simulation refuses).
pub(crate) fn respond_with_or_warn(
    closed_loop_stable: bool,
    warnings: &mut Vec<String>,
    respond: impl FnOnce() -> Result<TimeResponse>,
) -> Option<TimeResponse> {
    if !closed_loop_stable {
        warnings.push(
            "time_response not computed: the closed loop is unstable, its step responses diverge"
                .to_string(),
        );
        return None;
    }
    match respond() {
        Ok(r) => Some(r),
        Err(e) => {
            warnings.push(format!("time_response not computed: {e}"));
            None
        }
    }
}

//! Protobuf's JSON mapping of the proto types, for the doors that speak
//! JSON:
//!
//! - [`request_from_json`] reads a request exactly as grpcurl (`-d @`) and
//!   Python's `json_format.ParseDict` send it (proto or lowerCamelCase field
//!   names, enums by name or number, 64-bit integers as numbers or strings,
//!   unknown fields refused), through prost-reflect over the served
//!   descriptor set: the proto is the one schema, so the CLI and the
//!   service cannot drift;
//! - [`reply_to_json`] writes a reply as those tools print it
//!   (`waterbed demo --json`, and the shape the CLI's reports keep).

use std::sync::OnceLock;

use prost::Message;
use prost_reflect::{DescriptorPool, DynamicMessage, SerializeOptions};

use super::pb;

/// The descriptor pool of `waterbed.v1`, decoded once.
fn pool() -> Result<&'static DescriptorPool, String> {
    static POOL: OnceLock<Result<DescriptorPool, String>> = OnceLock::new();
    POOL.get_or_init(|| {
        DescriptorPool::decode(pb::FILE_DESCRIPTOR_SET).map_err(|e| format!("descriptor set: {e}"))
    })
    .as_ref()
    .map_err(Clone::clone)
}

/// `text` in protobuf's JSON mapping as the message `waterbed.v1.{name}`
/// (e.g. `AnalyzeRequest`); the error says where the JSON does not fit.
pub fn request_from_json<M: Message + Default>(name: &str, text: &str) -> Result<M, String> {
    let full = format!("waterbed.v1.{name}");
    let desc = pool()?
        .get_message_by_name(&full)
        .ok_or_else(|| format!("no message {full}"))?;
    let mut de = serde_json::Deserializer::from_str(text);
    let msg = DynamicMessage::deserialize(desc, &mut de).map_err(|e| format!("{full}: {e}"))?;
    de.end().map_err(|e| format!("{full}: {e}"))?;
    M::decode(msg.encode_to_vec().as_slice()).map_err(|e| format!("{full}: {e}"))
}

/// `msg`, the message `waterbed.v1.{name}` (e.g. `AnalyzeResponse`), in
/// protobuf's JSON mapping as grpcurl (`-emit-defaults`) and Python's
/// `json_format.MessageToDict` (`always_print_fields_with_no_presence`)
/// write it: the proto's field names (the proto sets every `json_name` to
/// them), enums by name, doubles that are not finite as `"Infinity"`,
/// `"-Infinity"` or `"NaN"`, fields at their default value included and
/// unset optional fields left out. The CLI's reports are held to this
/// shape by `tests/dialect.rs`.
pub fn reply_to_json<M: Message>(name: &str, msg: &M) -> Result<serde_json::Value, String> {
    let full = format!("waterbed.v1.{name}");
    let desc = pool()?
        .get_message_by_name(&full)
        .ok_or_else(|| format!("no message {full}"))?;
    let dynamic = DynamicMessage::decode(desc, msg.encode_to_vec().as_slice())
        .map_err(|e| format!("{full}: {e}"))?;
    let options = SerializeOptions::new().skip_default_fields(false);
    dynamic
        .serialize_with_options(serde_json::value::Serializer, &options)
        .map_err(|e| format!("{full}: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_read_as_grpcurl_sends_them() {
        let text = r#"{"loop": {"blocks": [{"zpk": {"poles": [{"re": -1, "im": 0}], "gain": 2}}]},
                      "grid": {"w_min": 0.01, "w_max": 100, "points": "50"}, "plots": false}"#;
        let r: pb::AnalyzeRequest = request_from_json("AnalyzeRequest", text).expect("valid");
        assert_eq!(
            r.grid.as_ref().map(|g| (g.w_min, g.w_max, g.points)),
            Some((0.01, 100.0, 50))
        );
        let d: pb::DesignRequest = request_from_json(
            "DesignRequest",
            r#"{"design": {"controller": {"structure": "STRUCTURE_PI_LEAD2"}}}"#,
        )
        .expect("valid");
        assert_eq!(
            d.design.and_then(|s| s.controller).map(|c| c.structure),
            Some(pb::Structure::PiLead2 as i32)
        );
        for bad in [
            r#"{"loop": {}, "bogus": 1}"#,
            r#"{"grid": {"points": -1}}"#,
            "[1, 2]",
            "{} x",
        ] {
            let e = request_from_json::<pb::AnalyzeRequest>("AnalyzeRequest", bad);
            assert!(e.is_err(), "{bad} accepted");
        }
    }

    #[test]
    fn replies_write_names_infinity_and_defaults() {
        let r = pb::AnalyzeResponse {
            stability_method: pb::StabilityMethod::Nyquist as i32,
            gain_margins: vec![pb::GainMargin {
                side: pb::MarginSide::Upper as i32,
                ..Default::default()
            }],
            ms: f64::INFINITY,
            relative_degree: 2,
            ..Default::default()
        };
        let v = reply_to_json("AnalyzeResponse", &r).expect("serializes");
        assert_eq!(v["stability_method"], "STABILITY_METHOD_NYQUIST");
        assert_eq!(v["gain_margins"][0]["side"], "MARGIN_SIDE_UPPER");
        assert_eq!(v["ms"], "Infinity");
        assert_eq!(v["relative_degree"], 2);
        assert_eq!(v["sum_unstable_real"], 0.0);
        assert!(v.get("ms_freq").is_none(), "unset optional left out: {v}");
        let c = pb::ControllerReport {
            structure: 99,
            ..Default::default()
        };
        assert_eq!(
            reply_to_json("ControllerReport", &c).expect("serializes")["structure"],
            99
        );
    }
}

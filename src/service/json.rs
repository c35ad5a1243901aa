//! Protobuf's JSON mapping of the proto types, for the doors that speak
//! JSON:
//!
//! - [`request_from_json`] reads a request exactly as grpcurl (`-d @`) and
//!   Python's `json_format.ParseDict` send it (proto or lowerCamelCase field
//!   names, enums by name or number, 64-bit integers as numbers or strings,
//!   unknown fields refused), through prost-reflect over the served
//!   descriptor set: the proto is the one schema, so the CLI and the
//!   service cannot drift;
//! - replies (`waterbed demo --json`): an enum field, stored by prost as
//!   i32, is written as its value's name. build.rs attaches [`enum_name`]
//!   to every enum field; an enum without an [`EnumName`] impl here fails
//!   to compile.

use std::sync::OnceLock;

use prost::Message;
use prost_reflect::{DescriptorPool, DynamicMessage};
use serde::Serializer;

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

/// A proto enum's value names.
pub trait EnumName {
    /// The name of value `v` (`None` for a number the enum does not define).
    fn name_of(v: i32) -> Option<&'static str>;
}

macro_rules! enum_names {
    ($($e:ident),* $(,)?) => {$(
        impl EnumName for pb::$e {
            fn name_of(v: i32) -> Option<&'static str> {
                pb::$e::try_from(v).ok().map(|e| e.as_str_name())
            }
        }
    )*};
}

enum_names!(
    PitchOutput,
    StabilityMethod,
    MarginSide,
    Structure,
    Objective,
    OuterMethod,
    SweepVariable,
    CaseMode,
);

/// Serializes an enum field by name; a number outside the enum (which the
/// protobuf JSON mapping also writes as a number) stays a number.
pub fn enum_name<E: EnumName, S: Serializer>(v: &i32, s: S) -> Result<S::Ok, S::Error> {
    match E::name_of(*v) {
        Some(name) => s.serialize_str(name),
        None => s.serialize_i32(*v),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_read_as_grpcurl_sends_them() {
        let text = r#"{"loop": {"blocks": [{"zpk": {"poles": [{"re": -1, "im": 0}], "gain": 2}}]},
                      "grid": {"wMin": 0.01, "w_max": 100, "points": "50"}, "plots": false}"#;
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
    fn enum_fields_serialize_by_name() {
        let r = pb::AnalyzeResponse {
            stability_method: pb::StabilityMethod::Nyquist as i32,
            gain_margins: vec![pb::GainMargin {
                side: pb::MarginSide::Upper as i32,
                ..Default::default()
            }],
            ..Default::default()
        };
        let v = serde_json::to_value(&r).expect("serializes");
        assert_eq!(v["stability_method"], "STABILITY_METHOD_NYQUIST");
        assert_eq!(v["gain_margins"][0]["side"], "MARGIN_SIDE_UPPER");
        let c = pb::ControllerReport {
            structure: 99,
            ..Default::default()
        };
        assert_eq!(
            serde_json::to_value(c).expect("serializes")["structure"],
            99
        );
    }
}

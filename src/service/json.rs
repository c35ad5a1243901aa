//! JSON of the generated proto types (`waterbed demo --json`): an enum field,
//! stored by prost as i32, is written as its value's name, as in the
//! protobuf JSON mapping. build.rs attaches [`enum_name`] to every enum
//! field; an enum without an [`EnumName`] impl here fails to compile.

use serde::Serializer;

use super::pb;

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

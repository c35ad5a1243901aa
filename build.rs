//! With the `service` feature, compiles `proto/waterbed/v1/waterbed.proto`
//! without `protoc`: protox parses it into a descriptor set, which
//! tonic-prost-build turns into Rust (messages, client and server) and which
//! is also written to `$OUT_DIR/waterbed_descriptor.bin` for server
//! reflection. The library alone needs nothing from here.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=build.rs");
    #[cfg(feature = "service")]
    compile_proto()?;
    Ok(())
}

#[cfg(feature = "service")]
fn compile_proto() -> Result<(), Box<dyn std::error::Error>> {
    use protox::prost::Message;
    let proto = "proto/waterbed/v1/waterbed.proto";
    println!("cargo:rerun-if-changed={proto}");
    let fds = protox::compile([proto], ["proto"])?;
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("waterbed_descriptor.bin"), fds.encode_to_vec())?;
    let mut config = tonic_prost_build::configure()
        // JSON output of service replies (`waterbed demo --json`); the SVG
        // bytes are left out of it.
        .type_attribute(".waterbed.v1", "#[derive(serde::Serialize)]")
        .field_attribute(".waterbed.v1.Figure.svg", "#[serde(skip)]");
    // prost stores an enum field as i32; its JSON is the value's name, as
    // in the protobuf JSON mapping (`"STABILITY_METHOD_NYQUIST"`, not 2).
    for (field, rust_enum) in enum_fields(&fds) {
        config = config.field_attribute(
            field,
            format!(
                "#[serde(serialize_with = \"crate::service::json::enum_name::<crate::service::pb::{rust_enum}, _>\")]"
            ),
        );
    }
    config
        .build_client(true)
        .build_server(true)
        .compile_fds(fds)?;
    Ok(())
}

/// Every enum-typed field of the package as (".waterbed.v1.Message.field",
/// Rust enum name), top-level messages only (the proto nests none).
#[cfg(feature = "service")]
fn enum_fields(
    fds: &protox::prost_reflect::prost_types::FileDescriptorSet,
) -> Vec<(String, String)> {
    use protox::prost_reflect::prost_types::field_descriptor_proto::Type;
    let mut out = Vec::new();
    for file in &fds.file {
        let package = file.package();
        for message in &file.message_type {
            for field in &message.field {
                if field.r#type() == Type::Enum {
                    let rust_enum = field.type_name().rsplit('.').next().unwrap_or_default();
                    out.push((
                        format!(".{package}.{}.{}", message.name(), field.name()),
                        rust_enum.to_string(),
                    ));
                }
            }
        }
    }
    out
}

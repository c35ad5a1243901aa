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
    tonic_prost_build::configure()
        .build_client(true)
        .build_server(true)
        .compile_fds(fds)?;
    Ok(())
}

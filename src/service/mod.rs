//! The gRPC service `waterbed.v1.WaterbedService` (issue 5): generated types in
//! [`pb`], proto ↔ domain conversion at the edge in [`convert`] (the domain
//! code never sees prost types), the tonic server in [`server`].

pub mod calls;
pub mod codes;
pub mod convert;
pub mod figures;
pub mod json;
pub mod server;

/// Code generated from `proto/waterbed/v1/waterbed.proto` by build.rs.
pub mod pb {
    #![allow(clippy::all, clippy::pedantic, missing_docs)]
    tonic::include_proto!("waterbed.v1");

    /// The encoded descriptor set of our proto, for server reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] =
        include_bytes!(concat!(env!("OUT_DIR"), "/waterbed_descriptor.bin"));
}

pub use calls::{Metrics, ServerConfig};
pub use server::{
    serve, serve_service, serve_with_shutdown, shutdown_signal, WaterbedService, MAX_GRID_POINTS,
};

//! Everything that crosses a Praxis process boundary, defined once.
//!
//! - [`grpc`]: the `praxis.v1.Control` service (tonic + prost), generated from
//!   `praxis/v1/control.proto`.
//! - [`frame`]: the rollout-segment frames actors publish over iceoryx2, and their
//!   validating decoder.
//! - [`actor_state`]: an actor's resumable state at an epoch boundary (rides on its marker).
//! - [`weights`]: the weight frames the learner broadcasts, and the blob container.
//! - [`checkpoint`]: a checkpoint's `state.json` and the `latest` pointer.
//! - [`config`]: the resolved run configuration every process of a run reads, with its
//!   validation.
//! - [`registry`]: the tasks, variants, datasets, algorithms and skill objectives as types.
//! - [`services`]: iceoryx2 service names and the per-run iceoryx2 configuration.
//! - [`metrics`]: the `metrics.csv` of a run, its writer and its one reader.
//! - [`report`]: the line protocol between the coordinator and its learner process.
//! - [`ids`]: run-id validation and the 64-bit run tag carried in every frame.
//! - [`signals`]: SIGTERM/SIGINT as a request to stop, for the learner and actor processes.

pub mod actor_state;
pub mod checkpoint;
pub mod config;
pub mod footprint;
pub mod frame;
pub mod fuzzing;
pub mod ids;
pub mod le;
pub mod metrics;
pub mod registry;
pub mod report;
pub mod services;
pub mod signals;
pub mod skills;
pub mod weights;

/// Generated gRPC types and service stubs of `praxis.v1`.
pub mod grpc {
    #![allow(clippy::all, missing_docs)]
    tonic::include_proto!("praxis.v1");

    /// The encoded file-descriptor set of every Praxis proto, for the reflection service.
    pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("praxis_descriptor");
}

/// TensorBoard's event records (the scalar-summary subset), for `events.out.tfevents.*`.
pub mod tensorboard {
    #![allow(clippy::all, missing_docs)]
    include!(concat!(env!("OUT_DIR"), "/tensorboard.rs"));
}

/// Version of the shared-memory frame layouts; bumped on any incompatible change.
pub const WIRE_VERSION: u16 = 3;

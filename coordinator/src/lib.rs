//! The Praxis coordinator: the tonic server that validates run specs, launches and
//! watches the learner and actor processes of each run, streams their metrics to
//! clients, and cleans up after them. It never touches tensors.

pub mod cleanup;
pub mod host_slot;
pub mod hosts;
pub mod process;
pub mod relay;
pub mod runs;
pub mod server;
pub mod service;
pub mod spec;
pub mod store;
pub mod supervisor;

pub use server::serve;
pub use service::{Coordinator, Limits};

//! The algorithm settings sections of the run config (`[ppo]`, `[dsr]`, `[hippo]`, …).
//! Each is declared once, as a `@section` message of `control.proto` — its fields, their
//! docs, defaults and ranges — and generated from there by `proto/build.rs` (the struct,
//! its `Default`, the mapping to and from its gRPC message, its range checks). Defaults
//! that depend on the run (the task, another field) are its algorithm's, in `setup`.

use super::{Checker, FieldError, RunConfig, SkillObjective};

include!(concat!(env!("OUT_DIR"), "/sections.rs"));

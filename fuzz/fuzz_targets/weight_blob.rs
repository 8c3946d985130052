//! A weight blob (the actors' policy of a version, a checkpoint's policy.blob, a skills
//! file's body): parsing checks every length before it reads, and every section lookup of
//! a parsed blob answers bytes or an error.
//! The body is `praxis_proto::fuzzing::weight_blob`, which an ordinary test replays over
//! `fuzz/regressions/weight_blob/`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| praxis_proto::fuzzing::weight_blob(data));

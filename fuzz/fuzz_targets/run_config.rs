//! A run directory's config.toml (read by the learner, the actors, the coordinator's
//! rediscovery, evaluation and rendering): every text is a config or an error, validation
//! never panics, and a valid config round-trips through TOML.
//! The body is `praxis_proto::fuzzing::run_config`, which an ordinary test replays over
//! `fuzz/regressions/run_config/`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| praxis_proto::fuzzing::run_config(data));

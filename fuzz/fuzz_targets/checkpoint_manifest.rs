//! A checkpoint folder's manifest.json and state.json, as a resume reads them: any bytes
//! in either file give a verdict, never a panic, and never a read outside the folder.
//! The body is `praxis_proto::fuzzing::checkpoint_manifest`, which an ordinary test replays over
//! `fuzz/regressions/checkpoint_manifest/`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| praxis_proto::fuzzing::checkpoint_manifest(data));

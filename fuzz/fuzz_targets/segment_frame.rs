//! A rollout frame as the learner receives it: any header (magic, wire version and run tag
//! right, so the fuzzer reaches the checks behind them) and any payload. `decode` must
//! answer every input with a frame or an error, and a segment it accepts must encode back
//! to the same segment.
//! The body is `praxis_proto::fuzzing::segment_frame`, which an ordinary test replays over
//! `fuzz/regressions/segment_frame/`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| praxis_proto::fuzzing::segment_frame(data));

//! A skills file of `praxis pretrain`: its checksum is made right, so the fuzzer reaches
//! the blob and the meta JSON behind it; every input is a file or an error.
//! The body is `praxis_proto::fuzzing::skills_file`, which an ordinary test replays over
//! `fuzz/regressions/skills_file/`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| praxis_proto::fuzzing::skills_file(data));

//! The policy an actor, `praxis evaluate` or `praxis render` builds from a weight blob
//! (flat or skill-based, burnpack records inside): any blob gives a policy or an error.
//! The body is `praxis_policy::fuzzing::policy_blob`, which an ordinary test replays over
//! `fuzz/regressions/policy_blob/`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| praxis_policy::fuzzing::policy_blob(data));

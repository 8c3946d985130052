//! `praxis_proto::actor_state::ActorState::decode`: an actor state read from a checkpoint
//! (a file anyone with the run store can edit). No input panics; an accepted state
//! re-encodes to the same bytes.
//! The body is `praxis_proto::fuzzing::actor_state`, which an ordinary test replays over
//! `fuzz/regressions/actor_state/`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| praxis_proto::fuzzing::actor_state(data));

//! `praxis_proto::actor_state::ActorState::decode`: an actor state read from a checkpoint
//! (a file anyone with the run store can edit). No input panics; an accepted state
//! re-encodes to the same bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use praxis_proto::actor_state::{ActorState, Shape};

fuzz_target!(|data: &[u8]| {
    let Some((&pick, bytes)) = data.split_first() else { return };
    let shape = Shape {
        envs: usize::from(pick % 4),
        obs_dim: usize::from(pick >> 2 & 7),
        act_dim: 1 + usize::from(pick >> 5 & 3),
        max_episode_steps: 16,
    };
    if let Ok(state) = ActorState::decode(bytes, shape) {
        assert_eq!(state.encode(), bytes, "an accepted state re-encodes to its bytes");
    }
});

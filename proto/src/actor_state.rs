//! An actor's resumable state at an epoch boundary: what a resumed run needs to continue
//! exactly where the checkpointed one was, not from fresh episodes.
//!
//! The actor sends it with its end-of-epoch marker (after the marker's 16 bytes); the
//! learner stores it unread in the epoch's checkpoint as `actor-<id>.state`; an actor
//! started with `--resume` decodes it and rebuilds its envs. An env's physical state is not
//! serialised: the actor records the env's random state just before the episode's reset
//! and every action the env was given since, and a resume replays them on a fresh env of
//! the same seed — rapier is deterministic for one binary and one call sequence, so the
//! replayed env is the same bit for bit (checked against the recorded observation).
//!
//! ```text
//! magic "PXAS" | version u16 | reserved u16 | noise_state u64 | envs u32 | obs_dim u32 | act_dim u32
//! per env: reset_state u64 | episode_id u64 | segment_index u32 | steps u32
//!          | obs [obs_dim] f32 | actions [steps, act_dim] f32
//! ```
//!
//! Little-endian throughout. [`ActorState::decode`] validates every length and value
//! against what the run expects and names what is wrong.

use thiserror::Error;

/// `b"PXAS"` read as a little-endian u32.
pub const MAGIC: u32 = u32::from_le_bytes(*b"PXAS");
/// Version of the layout above.
pub const VERSION: u16 = 1;
const HEADER_BYTES: usize = 4 + 2 + 2 + 8 + 4 + 4 + 4;
const ENV_HEADER_BYTES: usize = 8 + 8 + 4 + 4;

/// The name of actor `actor_id`'s state in a checkpoint folder.
pub fn file_name(actor_id: u32) -> String {
    format!("actor-{actor_id}.state")
}

/// One env's episode in progress.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvState {
    /// The env's random state just before the episode's reset.
    pub reset_state: u64,
    pub episode_id: u64,
    /// The index the episode's next segment gets.
    pub segment_index: u32,
    /// The observation after the last action (what a replay must arrive at).
    pub obs: Vec<f32>,
    /// Every action the env was given since the reset, `[steps, act_dim]`.
    pub actions: Vec<f32>,
}

/// An actor's state at an epoch boundary.
#[derive(Debug, Clone, PartialEq)]
pub struct ActorState {
    /// The action-noise stream's state.
    pub noise_state: u64,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub envs: Vec<EnvState>,
}

/// What a run's actor state must be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shape {
    pub envs: usize,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// An episode has at most this many steps (its time limit).
    pub max_episode_steps: usize,
}

impl Shape {
    /// The longest encoding of a state of this shape.
    pub const fn max_bytes(&self) -> usize {
        HEADER_BYTES + self.envs * (ENV_HEADER_BYTES + 4 * (self.obs_dim + self.max_episode_steps * self.act_dim))
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum StateError {
    #[error("actor state is {got} bytes, too short for {what}")]
    Truncated { got: usize, what: String },
    #[error("actor state has {extra} bytes after its last env")]
    Trailing { extra: usize },
    #[error("actor state magic {0:#010x} is not PXAS")]
    Magic(u32),
    #[error("actor state version {got}, expected {VERSION}")]
    Version { got: u16 },
    #[error("actor state reserved field = {0}, must be 0")]
    Reserved(u16),
    #[error("actor state field {field} = {got}, the run has {expected}")]
    Shape { field: &'static str, got: usize, expected: usize },
    #[error("actor state env {env}: steps = {steps} exceeds the episode limit {max}")]
    Steps { env: usize, steps: usize, max: usize },
    #[error("actor state env {env}: {array}[{index}] is not finite")]
    NonFinite { env: usize, array: &'static str, index: usize },
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize, what: impl FnOnce() -> String) -> Result<&[u8], StateError> {
        if self.bytes.len() - self.at < n {
            return Err(StateError::Truncated { got: self.bytes.len(), what: what() });
        }
        let out = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(out)
    }
    fn u16(&mut self, what: &str) -> Result<u16, StateError> {
        Ok(u16::from_le_bytes(self.take(2, || what.to_string())?.try_into().expect("2 bytes")))
    }
    fn u32(&mut self, what: &str) -> Result<u32, StateError> {
        Ok(u32::from_le_bytes(self.take(4, || what.to_string())?.try_into().expect("4 bytes")))
    }
    fn u64(&mut self, what: &str) -> Result<u64, StateError> {
        Ok(u64::from_le_bytes(self.take(8, || what.to_string())?.try_into().expect("8 bytes")))
    }
    fn f32s(&mut self, n: usize, env: usize, array: &'static str) -> Result<Vec<f32>, StateError> {
        let bytes = self.take(4 * n, || format!("env {env}'s {array}"))?;
        let mut out = Vec::with_capacity(n);
        for (index, chunk) in bytes.chunks_exact(4).enumerate() {
            let value = f32::from_le_bytes(chunk.try_into().expect("4 bytes"));
            if !value.is_finite() {
                return Err(StateError::NonFinite { env, array, index });
            }
            out.push(value);
        }
        Ok(out)
    }
}

impl ActorState {
    /// The encoding described in the module docs.
    pub fn encode(&self) -> Vec<u8> {
        let floats: usize = self.envs.iter().map(|e| e.obs.len() + e.actions.len()).sum();
        let mut out = Vec::with_capacity(HEADER_BYTES + self.envs.len() * ENV_HEADER_BYTES + 4 * floats);
        out.extend_from_slice(&MAGIC.to_le_bytes());
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes());
        out.extend_from_slice(&self.noise_state.to_le_bytes());
        for n in [self.envs.len(), self.obs_dim, self.act_dim] {
            out.extend_from_slice(&(n as u32).to_le_bytes());
        }
        for env in &self.envs {
            out.extend_from_slice(&env.reset_state.to_le_bytes());
            out.extend_from_slice(&env.episode_id.to_le_bytes());
            out.extend_from_slice(&env.segment_index.to_le_bytes());
            out.extend_from_slice(&((env.actions.len() / self.act_dim.max(1)) as u32).to_le_bytes());
            for v in env.obs.iter().chain(&env.actions) {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        out
    }

    /// Decodes and validates a state against the run's `shape`.
    pub fn decode(bytes: &[u8], shape: Shape) -> Result<Self, StateError> {
        let mut r = Reader { bytes, at: 0 };
        let magic = r.u32("the magic")?;
        if magic != MAGIC {
            return Err(StateError::Magic(magic));
        }
        let version = r.u16("the version")?;
        if version != VERSION {
            return Err(StateError::Version { got: version });
        }
        let reserved = r.u16("the header")?;
        if reserved != 0 {
            return Err(StateError::Reserved(reserved));
        }
        let noise_state = r.u64("the header")?;
        let fields = [("envs", shape.envs), ("obs_dim", shape.obs_dim), ("act_dim", shape.act_dim)];
        for (field, expected) in fields {
            let got = r.u32("the header")? as usize;
            if got != expected {
                return Err(StateError::Shape { field, got, expected });
            }
        }
        let mut envs = Vec::with_capacity(shape.envs);
        for env in 0..shape.envs {
            let what = || format!("env {env}'s header");
            let reset_state = r.u64(&what())?;
            let episode_id = r.u64(&what())?;
            let segment_index = r.u32(&what())?;
            let steps = r.u32(&what())? as usize;
            if steps > shape.max_episode_steps {
                return Err(StateError::Steps { env, steps, max: shape.max_episode_steps });
            }
            let obs = r.f32s(shape.obs_dim, env, "obs")?;
            let actions = r.f32s(steps * shape.act_dim, env, "actions")?;
            envs.push(EnvState { reset_state, episode_id, segment_index, obs, actions });
        }
        if r.at != bytes.len() {
            return Err(StateError::Trailing { extra: bytes.len() - r.at });
        }
        Ok(Self { noise_state, obs_dim: shape.obs_dim, act_dim: shape.act_dim, envs })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHAPE: Shape = Shape { envs: 2, obs_dim: 3, act_dim: 2, max_episode_steps: 4 };

    fn state() -> ActorState {
        ActorState {
            noise_state: 0xdead_beef_0123,
            obs_dim: 3,
            act_dim: 2,
            envs: vec![
                EnvState { reset_state: 7, episode_id: 3, segment_index: 1, obs: vec![0.5, -1.0, 2.0], actions: vec![0.1, 0.2, -0.3, 0.4] },
                EnvState { reset_state: 9, episode_id: 1 << 40, segment_index: 0, obs: vec![0.0, 0.0, 1.0], actions: vec![] },
            ],
        }
    }

    #[test]
    fn a_state_round_trips_and_fits_its_bound() {
        let bytes = state().encode();
        assert_eq!(ActorState::decode(&bytes, SHAPE), Ok(state()));
        // The bound holds for the longest episodes.
        let mut full = state();
        for env in &mut full.envs {
            env.actions = vec![0.25; SHAPE.max_episode_steps * SHAPE.act_dim];
        }
        assert_eq!(full.encode().len(), SHAPE.max_bytes());
        assert_eq!(ActorState::decode(&full.encode(), SHAPE), Ok(full));
    }

    #[test]
    fn each_malformed_state_is_refused_for_its_own_reason() {
        let good = state().encode();
        let with = |at: usize, bytes: &[u8]| {
            let mut b = good.clone();
            b[at..at + bytes.len()].copy_from_slice(bytes);
            b
        };
        // Byte offsets: header 28, env 0 header 28..52, obs 52..64, actions 64..80.
        let nan = f32::NAN.to_le_bytes();
        let cases: Vec<(Vec<u8>, StateError)> = vec![
            (good[..10].to_vec(), StateError::Truncated { got: 10, what: "the header".into() }),
            (good[..70].to_vec(), StateError::Truncated { got: 70, what: "env 0's actions".into() }),
            ([good.clone(), vec![0]].concat(), StateError::Trailing { extra: 1 }),
            (with(0, b"PXSG"), StateError::Magic(u32::from_le_bytes(*b"PXSG"))),
            (with(4, &9u16.to_le_bytes()), StateError::Version { got: 9 }),
            // Found by the fuzz target (a state that decoded but re-encoded otherwise).
            (with(6, &0x8e31u16.to_le_bytes()), StateError::Reserved(0x8e31)),
            (with(16, &3u32.to_le_bytes()), StateError::Shape { field: "envs", got: 3, expected: 2 }),
            (with(24, &5u32.to_le_bytes()), StateError::Shape { field: "act_dim", got: 5, expected: 2 }),
            (with(48, &5u32.to_le_bytes()), StateError::Steps { env: 0, steps: 5, max: 4 }),
            (with(56, &nan), StateError::NonFinite { env: 0, array: "obs", index: 1 }),
            (with(76, &nan), StateError::NonFinite { env: 0, array: "actions", index: 3 }),
        ];
        for (bytes, expected) in cases {
            assert_eq!(ActorState::decode(&bytes, SHAPE), Err(expected));
        }
    }
}

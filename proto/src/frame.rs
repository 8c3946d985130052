//! Rollout-segment frames: what an actor publishes on `praxis/<run>/rollouts`.
//!
//! One iceoryx2 sample is one frame: a [`SegmentHeader`] user header and a `[u8]`
//! payload. Two kinds of frame share the service:
//!
//! - a **segment**: up to `segment_steps` consecutive steps of one env under one policy
//!   version. Its payload is little-endian `f32` arrays laid out by [`SegmentLayout`].
//! - an **end-of-epoch marker** (`flags & END_OF_EPOCH`): the actor has produced its
//!   quota for `policy_version`. Its payload is [`MarkerPayload`], then the actor's
//!   resumable state ([`crate::actor_state`], opaque here, at most
//!   [`Expect::max_state_bytes`]; empty when the actor sends none).
//!
//! [`decode`] validates everything (magic, wire version, run tag, dimensions, lengths,
//! finiteness) before it reads a value, and returns an error, never a panic.

use iceoryx2::prelude::ZeroCopySend;
use thiserror::Error;

use crate::WIRE_VERSION;

/// `b"PXSG"` read as a little-endian u32.
pub const SEGMENT_MAGIC: u32 = u32::from_le_bytes(*b"PXSG");

/// The segment's last step ended its episode by the task's success/failure condition.
pub const TERMINATED: u16 = 1 << 0;
/// The segment's last step hit the episode time limit (bootstrap the value).
pub const TRUNCATED: u16 = 1 << 1;
/// The frame is an end-of-epoch marker, not a segment.
pub const END_OF_EPOCH: u16 = 1 << 2;
/// The segment was cut because the actor reached its epoch quota; the episode goes on
/// under the next weights, so for this epoch it is a truncation.
pub const EPOCH_CUT: u16 = 1 << 3;
/// The episode the segment ends was a success (terminated with the success condition).
pub const SUCCESS: u16 = 1 << 4;
const KNOWN_FLAGS: u16 = TERMINATED | TRUNCATED | END_OF_EPOCH | EPOCH_CUT | SUCCESS;

/// Header of every rollout frame; the iceoryx2 user header.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
pub struct SegmentHeader {
    pub magic: u32,
    pub wire_version: u16,
    pub flags: u16,
    /// [`crate::ids::run_tag`] of the run.
    pub run_tag: u64,
    /// Version of the weights that produced every step of the segment.
    pub policy_version: u64,
    /// Episode counter of this env, from 0.
    pub episode_id: u64,
    pub actor_id: u32,
    pub env_id: u32,
    /// Position of the segment in its episode, from 0.
    pub segment_index: u32,
    /// Steps in the segment (0 for a marker).
    pub steps: u32,
    pub obs_dim: u16,
    pub act_dim: u16,
    /// Per-step auxiliary floats (the skill-based algorithms' z, a_dec, α, …; 0 for `ppo`).
    pub aux_dim: u16,
    pub reserved: u16,
}

const _: () = assert!(std::mem::size_of::<SegmentHeader>() == 56);

/// Bytes of [`SegmentHeader::to_le_bytes`].
pub const HEADER_BYTES: usize = 56;

impl SegmentHeader {
    /// The header as it crosses a network (a host relay): every field little-endian, in
    /// declaration order, [`HEADER_BYTES`] long.
    pub fn to_le_bytes(&self) -> [u8; HEADER_BYTES] {
        crate::le::Writer::default()
            .put(&self.magic.to_le_bytes())
            .put(&self.wire_version.to_le_bytes())
            .put(&self.flags.to_le_bytes())
            .put(&self.run_tag.to_le_bytes())
            .put(&self.policy_version.to_le_bytes())
            .put(&self.episode_id.to_le_bytes())
            .put(&self.actor_id.to_le_bytes())
            .put(&self.env_id.to_le_bytes())
            .put(&self.segment_index.to_le_bytes())
            .put(&self.steps.to_le_bytes())
            .put(&self.obs_dim.to_le_bytes())
            .put(&self.act_dim.to_le_bytes())
            .put(&self.aux_dim.to_le_bytes())
            .put(&self.reserved.to_le_bytes())
            .finish()
    }

    /// The inverse of [`Self::to_le_bytes`]; any other length is refused. The fields are
    /// not checked here: the learner's [`decode`] validates every frame it receives.
    pub fn from_le_bytes(bytes: &[u8]) -> Result<Self, String> {
        let mut r = crate::le::Reader::<HEADER_BYTES>::new(bytes, "segment header")?;
        Ok(Self {
            magic: r.u32(),
            wire_version: r.u16(),
            flags: r.u16(),
            run_tag: r.u64(),
            policy_version: r.u64(),
            episode_id: r.u64(),
            actor_id: r.u32(),
            env_id: r.u32(),
            segment_index: r.u32(),
            steps: r.u32(),
            obs_dim: r.u16(),
            act_dim: r.u16(),
            aux_dim: r.u16(),
            reserved: r.u16(),
        })
    }

    /// A header with magic and wire version set and everything else zero.
    pub fn new(run_tag: u64) -> Self {
        Self {
            magic: SEGMENT_MAGIC,
            wire_version: WIRE_VERSION,
            flags: 0,
            run_tag,
            policy_version: 0,
            episode_id: 0,
            actor_id: 0,
            env_id: 0,
            segment_index: 0,
            steps: 0,
            obs_dim: 0,
            act_dim: 0,
            aux_dim: 0,
            reserved: 0,
        }
    }
}

/// Where each array of a segment's payload lies, for given dimensions.
///
/// ```text
/// obs      [steps, obs_dim]   observations s_t (raw, not normalised)
/// actions  [steps, act_dim]   sampled actions before the env clips them
/// log_prob [steps]            log π(a_t | s_t) under the segment's policy version
/// reward   [steps]            r_t
/// aux      [steps, aux_dim]   algorithm-defined per-step data (see `praxis_learner::hier::Aux`)
/// next_obs [obs_dim]          the observation after the last step (for bootstrapping)
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SegmentLayout {
    pub obs_dim: usize,
    pub act_dim: usize,
    pub aux_dim: usize,
}

impl SegmentLayout {
    /// `f32` values per step.
    pub const fn floats_per_step(&self) -> usize {
        self.obs_dim + self.act_dim + 2 + self.aux_dim
    }

    /// Payload length in bytes of a segment of `steps` steps.
    pub const fn payload_bytes(&self, steps: usize) -> usize {
        (steps * self.floats_per_step() + self.obs_dim) * 4
    }
}

/// Payload of an end-of-epoch marker: what the actor produced for this version.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MarkerPayload {
    /// Environment steps in all segments the actor published for the version.
    pub env_steps: u64,
    /// Segments the actor published for the version.
    pub segments: u64,
}

/// Bytes of an encoded [`MarkerPayload`].
pub const MARKER_BYTES: usize = 16;

impl MarkerPayload {
    pub fn encode(&self) -> [u8; MARKER_BYTES] {
        let mut out = [0u8; MARKER_BYTES];
        out[..8].copy_from_slice(&self.env_steps.to_le_bytes());
        out[8..].copy_from_slice(&self.segments.to_le_bytes());
        out
    }
}

/// A decoded, validated segment, owning its arrays.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    pub policy_version: u64,
    pub actor_id: u32,
    pub env_id: u32,
    pub episode_id: u64,
    pub segment_index: u32,
    pub flags: u16,
    /// `[steps, obs_dim]`
    pub obs: Vec<f32>,
    /// `[steps, act_dim]`
    pub actions: Vec<f32>,
    /// `[steps]`
    pub log_probs: Vec<f32>,
    /// `[steps]`
    pub rewards: Vec<f32>,
    /// `[steps, aux_dim]`
    pub aux: Vec<f32>,
    /// `[obs_dim]`
    pub next_obs: Vec<f32>,
}

impl Segment {
    pub fn steps(&self) -> usize {
        self.rewards.len()
    }
    pub fn terminated(&self) -> bool {
        self.flags & TERMINATED != 0
    }
    /// Time-limit truncation or epoch cut: the value of `next_obs` is bootstrapped.
    pub fn bootstraps(&self) -> bool {
        !self.terminated()
    }
    /// The episode ended with this segment (terminated or hit the time limit).
    pub fn ends_episode(&self) -> bool {
        self.flags & (TERMINATED | TRUNCATED) != 0
    }
}

/// A decoded frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Frame {
    Segment(Segment),
    EndOfEpoch { actor_id: u32, incarnation: u64, policy_version: u64, marker: MarkerPayload, state: Vec<u8> },
}

/// What the receiver expects of every frame of the run.
#[derive(Debug, Clone, Copy)]
pub struct Expect {
    pub run_tag: u64,
    pub layout: SegmentLayout,
    pub max_steps: usize,
    /// Actor ids must be below this.
    pub max_actors: u32,
    /// The longest actor state a marker may carry ([`crate::actor_state::Shape::max_bytes`]).
    pub max_state_bytes: usize,
    /// What a segment's values may be.
    pub bounds: Bounds,
}

/// What a segment's values may be, past finiteness: a frame outside them is malformed,
/// dropped and counted like one that does not decode. Training data from an actor, own or
/// a host's, stays within what the task and the policies can produce.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Every reward lies in `[lo, hi]`: the task's reward range.
    pub reward: (f32, f32),
    /// Every observation entry's magnitude is at most this.
    pub obs_abs: f32,
    /// Every log-probability lies in `[lo, hi]`.
    pub log_prob: (f32, f32),
    /// Every auxiliary float's magnitude is at most this.
    pub aux_abs: f32,
    /// Env ids are below this (the actor's envs).
    pub envs: u32,
}

/// Observations past this are no env's: the workspaces are a few metres wide and bodies
/// are bounded in speed, so only garbage (or an attack) comes near it.
pub const OBS_LIMIT: f32 = 1e6;
/// The per-dimension range of a log-density the policies can give their own samples:
/// every Gaussian here has log σ within ±36 and a sample lies within 140 σ of its mean
/// (log N ≥ −36 − ½ln2π − ½·140² > −1e4); a tanh-squashed one adds at most ln(1/1e-6)
/// per dimension (< 14), and a categorical choice is in (−∞, 0] with probabilities
/// floored far above e^−1e4.
pub const LOG_PROB_PER_DIM: (f32, f32) = (-1e4, 50.0);

impl Bounds {
    /// Finite values only: for tools and tests that make up frames of no task.
    pub const FINITE: Self =
        Self { reward: (f32::MIN, f32::MAX), obs_abs: f32::MAX, log_prob: (f32::MIN, f32::MAX), aux_abs: f32::MAX, envs: u32::MAX };

    /// The first value of `segment` outside the bounds.
    fn check(&self, segment: &Segment) -> Result<(), FrameError> {
        let out = |array: &'static str, index: usize, value: f32, lo: f32, hi: f32| FrameError::OutOfBounds { array, index, value, lo, hi };
        if segment.env_id >= self.envs {
            return Err(FrameError::EnvId { env_id: segment.env_id, envs: self.envs });
        }
        let within = |array: &'static str, values: &[f32], lo: f32, hi: f32| match values.iter().position(|v| !(lo..=hi).contains(v)) {
            Some(index) => Err(out(array, index, values[index], lo, hi)),
            None => Ok(()),
        };
        within("reward", &segment.rewards, self.reward.0, self.reward.1)?;
        within("log_prob", &segment.log_probs, self.log_prob.0, self.log_prob.1)?;
        within("obs", &segment.obs, -self.obs_abs, self.obs_abs)?;
        within("next_obs", &segment.next_obs, -self.obs_abs, self.obs_abs)?;
        within("aux", &segment.aux, -self.aux_abs, self.aux_abs)
    }
}

/// Why a frame was rejected as malformed.
#[derive(Debug, Error, PartialEq)]
pub enum FrameError {
    #[error("bad magic {0:#010x}")]
    BadMagic(u32),
    #[error("wire version {got}, expected {WIRE_VERSION}")]
    WireVersion { got: u16 },
    #[error("run tag {got:#018x} is not this run's {expected:#018x}")]
    RunTag { got: u64, expected: u64 },
    #[error("unknown flags {0:#06x}")]
    UnknownFlags(u16),
    #[error("actor_id {actor_id} is not below {max_actors}")]
    ActorId { actor_id: u32, max_actors: u32 },
    #[error("dimensions obs {obs_dim} act {act_dim} aux {aux_dim}, expected obs {expected_obs} act {expected_act} aux {expected_aux}")]
    Dimensions { obs_dim: u16, act_dim: u16, aux_dim: u16, expected_obs: usize, expected_act: usize, expected_aux: usize },
    #[error("steps {steps} not in 1..={max_steps}")]
    Steps { steps: u32, max_steps: usize },
    #[error("payload is {got} bytes, expected {expected}")]
    PayloadLength { got: usize, expected: usize },
    #[error("non-finite value in {array} at index {index}")]
    NonFinite { array: &'static str, index: usize },
    #[error("marker carries steps {0}, must be 0")]
    MarkerSteps(u32),
    #[error("marker carries {got} bytes of actor state, at most {max}")]
    MarkerState { got: usize, max: usize },
    #[error("conflicting flags {0:#06x}")]
    ConflictingFlags(u16),
    #[error("{array} at index {index} is {value}, outside [{lo}, {hi}]")]
    OutOfBounds { array: &'static str, index: usize, value: f32, lo: f32, hi: f32 },
    #[error("env id {env_id}, the actor has {envs} envs")]
    EnvId { env_id: u32, envs: u32 },
}

/// Reads `n` little-endian f32 values starting at byte `offset`, failing on any
/// non-finite value. The caller has checked the length.
fn read_f32s(payload: &[u8], offset: usize, n: usize, array: &'static str) -> Result<Vec<f32>, FrameError> {
    let bytes = &payload[offset..offset + 4 * n];
    let mut out = Vec::with_capacity(n);
    for (index, chunk) in bytes.chunks_exact(4).enumerate() {
        let value = f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
        if !value.is_finite() {
            return Err(FrameError::NonFinite { array, index });
        }
        out.push(value);
    }
    Ok(out)
}

/// Layout of the per-step auxiliary floats of a skill-based segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Aux {
    pub latent: usize,
    pub act: usize,
}

impl Aux {
    pub const fn dim(&self) -> usize {
        self.latent + self.act + 3
    }
    /// `z` at `[0, latent)`.
    pub fn z<'a>(&self, row: &'a [f32]) -> &'a [f32] {
        &row[..self.latent]
    }
    /// `a_dec` at `[latent, latent + act)`.
    pub fn a_dec<'a>(&self, row: &'a [f32]) -> &'a [f32] {
        &row[self.latent..self.latent + self.act]
    }
    pub fn alpha(&self, row: &[f32]) -> f32 {
        row[self.latent + self.act]
    }
    pub fn log_prob_high(&self, row: &[f32]) -> f32 {
        row[self.latent + self.act + 1]
    }
    pub fn rnd_error(&self, row: &[f32]) -> f32 {
        row[self.latent + self.act + 2]
    }
    /// Writes one step's row.
    pub fn write(&self, out: &mut Vec<f32>, z: &[f32], a_dec: &[f32], alpha: f32, log_prob_high: f32, rnd_error: f32) {
        out.extend_from_slice(z);
        out.extend_from_slice(a_dec);
        out.extend_from_slice(&[alpha, log_prob_high, rnd_error]);
    }
}

/// HiPPO's per-step auxiliary floats: the commitment's latent z (one-hot of the discrete
/// latent, or the continuous z), log π_h(z | s_0, p) of the manager's decision and the
/// period p. A segment is one commitment, so all three are constant over its steps, and
/// step i of it ran with time remaining (p − i) / p_max.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HippoAux {
    pub latent: usize,
}

impl HippoAux {
    pub const fn dim(&self) -> usize {
        self.latent + 2
    }
    /// `z` at `[0, latent)`.
    pub fn z<'a>(&self, row: &'a [f32]) -> &'a [f32] {
        &row[..self.latent]
    }
    pub fn log_prob_high(&self, row: &[f32]) -> f32 {
        row[self.latent]
    }
    pub fn period(&self, row: &[f32]) -> f32 {
        row[self.latent + 1]
    }
    /// Writes one step's row.
    pub fn write(&self, out: &mut Vec<f32>, z: &[f32], log_prob_high: f32, period: u32) {
        out.extend_from_slice(z);
        out.extend_from_slice(&[log_prob_high, period as f32]);
    }
}

/// Validates and decodes one frame.
pub fn decode(header: &SegmentHeader, payload: &[u8], expect: &Expect) -> Result<Frame, FrameError> {
    if header.magic != SEGMENT_MAGIC {
        return Err(FrameError::BadMagic(header.magic));
    }
    if header.wire_version != WIRE_VERSION {
        return Err(FrameError::WireVersion { got: header.wire_version });
    }
    if header.run_tag != expect.run_tag {
        return Err(FrameError::RunTag { got: header.run_tag, expected: expect.run_tag });
    }
    if header.flags & !KNOWN_FLAGS != 0 {
        return Err(FrameError::UnknownFlags(header.flags & !KNOWN_FLAGS));
    }
    if header.actor_id >= expect.max_actors {
        return Err(FrameError::ActorId { actor_id: header.actor_id, max_actors: expect.max_actors });
    }
    if header.flags & END_OF_EPOCH != 0 {
        if header.flags != END_OF_EPOCH {
            return Err(FrameError::ConflictingFlags(header.flags));
        }
        if header.steps != 0 {
            return Err(FrameError::MarkerSteps(header.steps));
        }
        if payload.len() < MARKER_BYTES {
            return Err(FrameError::PayloadLength { got: payload.len(), expected: MARKER_BYTES });
        }
        if payload.len() - MARKER_BYTES > expect.max_state_bytes {
            return Err(FrameError::MarkerState { got: payload.len() - MARKER_BYTES, max: expect.max_state_bytes });
        }
        let mut env_steps = [0u8; 8];
        let mut segments = [0u8; 8];
        env_steps.copy_from_slice(&payload[..8]);
        segments.copy_from_slice(&payload[8..MARKER_BYTES]);
        return Ok(Frame::EndOfEpoch {
            actor_id: header.actor_id,
            incarnation: crate::ids::episode::incarnation(header.episode_id),
            policy_version: header.policy_version,
            marker: MarkerPayload { env_steps: u64::from_le_bytes(env_steps), segments: u64::from_le_bytes(segments) },
            state: payload[MARKER_BYTES..].to_vec(),
        });
    }
    let layout = expect.layout;
    if usize::from(header.obs_dim) != layout.obs_dim
        || usize::from(header.act_dim) != layout.act_dim
        || usize::from(header.aux_dim) != layout.aux_dim
    {
        return Err(FrameError::Dimensions {
            obs_dim: header.obs_dim,
            act_dim: header.act_dim,
            aux_dim: header.aux_dim,
            expected_obs: layout.obs_dim,
            expected_act: layout.act_dim,
            expected_aux: layout.aux_dim,
        });
    }
    let steps = header.steps as usize;
    if steps == 0 || steps > expect.max_steps {
        return Err(FrameError::Steps { steps: header.steps, max_steps: expect.max_steps });
    }
    let ends = header.flags & (TERMINATED | TRUNCATED | EPOCH_CUT);
    if ends.count_ones() > 1 || (header.flags & SUCCESS != 0 && header.flags & TERMINATED == 0) {
        return Err(FrameError::ConflictingFlags(header.flags));
    }
    let expected = layout.payload_bytes(steps);
    if payload.len() != expected {
        return Err(FrameError::PayloadLength { got: payload.len(), expected });
    }
    let mut offset = 0;
    let mut take = |n: usize, array: &'static str| {
        let values = read_f32s(payload, offset, n, array);
        offset += 4 * n;
        values
    };
    let obs = take(steps * layout.obs_dim, "obs")?;
    let actions = take(steps * layout.act_dim, "actions")?;
    let log_probs = take(steps, "log_prob")?;
    let rewards = take(steps, "reward")?;
    let aux = take(steps * layout.aux_dim, "aux")?;
    let next_obs = take(layout.obs_dim, "next_obs")?;
    let segment = Segment {
        policy_version: header.policy_version,
        actor_id: header.actor_id,
        env_id: header.env_id,
        episode_id: header.episode_id,
        segment_index: header.segment_index,
        flags: header.flags,
        obs,
        actions,
        log_probs,
        rewards,
        aux,
        next_obs,
    };
    expect.bounds.check(&segment)?;
    Ok(Frame::Segment(segment))
}

/// Encodes a segment's payload into `out` (cleared first); returns its header.
///
/// # Panics
/// If the arrays do not have the lengths of `layout` — a bug in the caller, never input.
pub fn encode_segment(segment: &Segment, run_tag: u64, layout: SegmentLayout, out: &mut Vec<u8>) -> SegmentHeader {
    let steps = segment.steps();
    assert_eq!(segment.obs.len(), steps * layout.obs_dim, "obs should be [steps, obs_dim]");
    assert_eq!(segment.actions.len(), steps * layout.act_dim, "actions should be [steps, act_dim]");
    assert_eq!(segment.log_probs.len(), steps, "log_probs should be [steps]");
    assert_eq!(segment.aux.len(), steps * layout.aux_dim, "aux should be [steps, aux_dim]");
    assert_eq!(segment.next_obs.len(), layout.obs_dim, "next_obs should be [obs_dim]");
    out.clear();
    out.reserve(layout.payload_bytes(steps));
    for array in [&segment.obs, &segment.actions, &segment.log_probs, &segment.rewards, &segment.aux, &segment.next_obs] {
        for value in array.iter() {
            out.extend_from_slice(&value.to_le_bytes());
        }
    }
    let mut header = SegmentHeader::new(run_tag);
    header.flags = segment.flags;
    header.policy_version = segment.policy_version;
    header.episode_id = segment.episode_id;
    header.actor_id = segment.actor_id;
    header.env_id = segment.env_id;
    header.segment_index = segment.segment_index;
    header.steps = steps as u32;
    header.obs_dim = layout.obs_dim as u16;
    header.act_dim = layout.act_dim as u16;
    header.aux_dim = layout.aux_dim as u16;
    header
}

/// The header of actor `actor_id`'s end-of-epoch marker for `policy_version`; its payload
/// is `marker.encode()` and then the actor's state, if any. Its episode id is the first of
/// `incarnation` (`ids::episode::id(incarnation, 0)`), so the marker tells which process
/// sent it as its segments do.
pub fn marker_header(run_tag: u64, actor_id: u32, incarnation: u32, policy_version: u64) -> SegmentHeader {
    let mut header = SegmentHeader::new(run_tag);
    header.flags = END_OF_EPOCH;
    header.actor_id = actor_id;
    header.episode_id = crate::ids::episode::id(incarnation, 0);
    header.policy_version = policy_version;
    header
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAYOUT: SegmentLayout = SegmentLayout { obs_dim: 3, act_dim: 2, aux_dim: 1 };
    const EXPECT: Expect = Expect { run_tag: 42, layout: LAYOUT, max_steps: 8, max_actors: 4, max_state_bytes: 8, bounds: Bounds::FINITE };

    #[test]
    fn the_relay_bytes_of_a_header_round_trip_field_by_field() {
        // Every field a distinct value, so a swapped or shifted field cannot round-trip.
        let header = SegmentHeader {
            magic: 0x0102_0304,
            wire_version: 0x0506,
            flags: 0x0708,
            run_tag: 0x1112_1314_1516_1718,
            policy_version: 0x2122_2324_2526_2728,
            episode_id: 0x3132_3334_3536_3738,
            actor_id: 0x4142_4344,
            env_id: 0x5152_5354,
            segment_index: 0x6162_6364,
            steps: 0x7172_7374,
            obs_dim: 0x8182,
            act_dim: 0x9192,
            aux_dim: 0xa1a2,
            reserved: 0xb1b2,
        };
        let bytes = header.to_le_bytes();
        assert_eq!(&bytes[..4], &0x0102_0304u32.to_le_bytes());
        assert_eq!(&bytes[54..], &0xb1b2u16.to_le_bytes());
        assert_eq!(SegmentHeader::from_le_bytes(&bytes), Ok(header));
        assert!(SegmentHeader::from_le_bytes(&bytes[..55]).unwrap_err().contains("55 bytes, expected 56"));
    }

    fn segment(steps: usize) -> Segment {
        Segment {
            policy_version: 7,
            actor_id: 1,
            env_id: 5,
            episode_id: 9,
            segment_index: 2,
            flags: TERMINATED | SUCCESS,
            obs: (0..steps * 3).map(|i| i as f32 * 0.5).collect(),
            actions: (0..steps * 2).map(|i| -(i as f32)).collect(),
            log_probs: vec![-1.25; steps],
            rewards: (0..steps).map(|i| if i + 1 == steps { 1.0 } else { 0.0 }).collect(),
            aux: (0..steps).map(|i| i as f32 * 0.25).collect(),
            next_obs: vec![0.1, 0.2, 0.3],
        }
    }

    #[test]
    fn layout_sizes_are_as_documented() {
        assert_eq!(LAYOUT.floats_per_step(), 3 + 2 + 2 + 1);
        assert_eq!(LAYOUT.payload_bytes(4), (4 * 8 + 3) * 4);
    }

    #[test]
    fn segment_round_trips() {
        let original = segment(4);
        let mut bytes = Vec::new();
        let header = encode_segment(&original, 42, LAYOUT, &mut bytes);
        assert_eq!(bytes.len(), LAYOUT.payload_bytes(4));
        assert_eq!(decode(&header, &bytes, &EXPECT), Ok(Frame::Segment(original)));
    }

    #[test]
    fn marker_round_trips() {
        let marker = MarkerPayload { env_steps: 1234, segments: 77 };
        let header = marker_header(42, 3, 2, 11);
        assert_eq!(
            decode(&header, &marker.encode(), &EXPECT),
            Ok(Frame::EndOfEpoch { actor_id: 3, incarnation: 2, policy_version: 11, marker, state: vec![] })
        );
        // The actor's state rides after the marker's 16 bytes, unread by the frame layer.
        let with_state = [marker.encode().as_slice(), b"PXAS-abc"].concat();
        assert_eq!(
            decode(&header, &with_state, &EXPECT),
            Ok(Frame::EndOfEpoch { actor_id: 3, incarnation: 2, policy_version: 11, marker, state: b"PXAS-abc".to_vec() })
        );
    }

    #[test]
    fn every_malformed_input_is_an_error() {
        let mut bytes = Vec::new();
        let good = encode_segment(&segment(4), 42, LAYOUT, &mut bytes);
        type Kind = fn(&FrameError) -> bool;
        let cases: Vec<(SegmentHeader, Vec<u8>, &str, Kind)> = vec![
            (SegmentHeader { magic: 0xdead_beef, ..good }, bytes.clone(), "magic", |e| matches!(e, FrameError::BadMagic(0xdead_beef))),
            (SegmentHeader { wire_version: 99, ..good }, bytes.clone(), "wire version", |e| {
                matches!(e, FrameError::WireVersion { got: 99 })
            }),
            (SegmentHeader { run_tag: 43, ..good }, bytes.clone(), "run tag", |e| {
                matches!(e, FrameError::RunTag { got: 43, expected: 42 })
            }),
            (SegmentHeader { flags: 1 << 12, ..good }, bytes.clone(), "unknown flags", |e| matches!(e, FrameError::UnknownFlags(_))),
            (SegmentHeader { flags: TERMINATED | TRUNCATED, ..good }, bytes.clone(), "two endings", |e| {
                matches!(e, FrameError::ConflictingFlags(_))
            }),
            (SegmentHeader { flags: SUCCESS, ..good }, bytes.clone(), "success without termination", |e| {
                matches!(e, FrameError::ConflictingFlags(_))
            }),
            (SegmentHeader { actor_id: 4, ..good }, bytes.clone(), "actor id", |e| matches!(e, FrameError::ActorId { actor_id: 4, .. })),
            (SegmentHeader { obs_dim: 4, ..good }, bytes.clone(), "obs dim", |e| matches!(e, FrameError::Dimensions { obs_dim: 4, .. })),
            (SegmentHeader { act_dim: 1, ..good }, bytes.clone(), "act dim", |e| matches!(e, FrameError::Dimensions { act_dim: 1, .. })),
            (SegmentHeader { aux_dim: 0, ..good }, bytes.clone(), "aux dim", |e| matches!(e, FrameError::Dimensions { aux_dim: 0, .. })),
            (SegmentHeader { steps: 0, ..good }, bytes.clone(), "zero steps", |e| matches!(e, FrameError::Steps { steps: 0, .. })),
            (SegmentHeader { steps: 9, ..good }, bytes.clone(), "too many steps", |e| matches!(e, FrameError::Steps { steps: 9, .. })),
            (SegmentHeader { steps: 3, ..good }, bytes.clone(), "steps disagree with payload", |e| {
                matches!(e, FrameError::PayloadLength { .. })
            }),
            (good, bytes[..bytes.len() - 1].to_vec(), "truncated payload", |e| matches!(e, FrameError::PayloadLength { .. })),
            (good, [bytes.clone(), vec![0; 4]].concat(), "long payload", |e| matches!(e, FrameError::PayloadLength { .. })),
            (good, vec![], "empty payload", |e| matches!(e, FrameError::PayloadLength { got: 0, .. })),
            (SegmentHeader { flags: END_OF_EPOCH, steps: 0, ..good }, vec![0; 3], "short marker", |e| {
                matches!(e, FrameError::PayloadLength { got: 3, .. })
            }),
            (SegmentHeader { flags: END_OF_EPOCH, steps: 0, ..good }, vec![0; 25], "marker with too much state", |e| {
                matches!(e, FrameError::MarkerState { got: 9, max: 8 })
            }),
            (SegmentHeader { flags: END_OF_EPOCH, steps: 2, ..good }, vec![0; 16], "marker with steps", |e| {
                matches!(e, FrameError::MarkerSteps(2))
            }),
            (SegmentHeader { flags: END_OF_EPOCH | TERMINATED, steps: 0, ..good }, vec![0; 16], "marker flags", |e| {
                matches!(e, FrameError::ConflictingFlags(_))
            }),
        ];
        for (header, payload, what, kind) in cases {
            match decode(&header, &payload, &EXPECT) {
                Err(error) => assert!(kind(&error), "{what} should be rejected for its own reason, not: {error}"),
                Ok(frame) => panic!("{what} should be rejected: {frame:?}"),
            }
        }
        for (index, value) in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY].into_iter().enumerate() {
            let mut poisoned = bytes.clone();
            let at = 4 * (index * 10 + 1);
            poisoned[at..at + 4].copy_from_slice(&value.to_le_bytes());
            assert!(matches!(decode(&good, &poisoned, &EXPECT), Err(FrameError::NonFinite { .. })));
        }
    }

    /// A segment whose values no task or policy produces is refused naming the array,
    /// the index and the bound: a reward of 3e38, an absurd log-probability, a made-up env.
    #[test]
    fn values_outside_the_runs_bounds_are_refused_naming_them() {
        let bounds = Bounds { reward: (0.0, 1.0), obs_abs: OBS_LIMIT, log_prob: (-3e4, 150.0), aux_abs: OBS_LIMIT, envs: 8 };
        let expect = Expect { bounds, ..EXPECT };
        let good = segment(4);
        let decoded = |segment: &Segment| {
            let mut bytes = Vec::new();
            let header = encode_segment(segment, 42, LAYOUT, &mut bytes);
            decode(&header, &bytes, &expect)
        };
        assert_eq!(decoded(&good), Ok(Frame::Segment(good.clone())));
        let mut reward = good.clone();
        reward.rewards[2] = 3e38;
        let refused = decoded(&reward).unwrap_err();
        assert_eq!(refused, FrameError::OutOfBounds { array: "reward", index: 2, value: 3e38, lo: 0.0, hi: 1.0 });
        assert_eq!(refused.to_string(), "reward at index 2 is 300000000000000000000000000000000000000, outside [0, 1]");
        let mut log_prob = good.clone();
        log_prob.log_probs[0] = -3e38;
        assert!(matches!(decoded(&log_prob), Err(FrameError::OutOfBounds { array: "log_prob", index: 0, .. })));
        let mut obs = good.clone();
        obs.next_obs[1] = 2e6;
        assert!(matches!(decoded(&obs), Err(FrameError::OutOfBounds { array: "next_obs", index: 1, .. })));
        let env = Segment { env_id: 8, ..good.clone() };
        assert_eq!(decoded(&env), Err(FrameError::EnvId { env_id: 8, envs: 8 }));
    }

    #[test]
    fn decoder_never_panics_on_arbitrary_bytes() {
        // A deterministic pseudo-random sweep over header fields and payload bytes.
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..20_000 {
            let r = next();
            let mut header = SegmentHeader::new(42);
            header.flags = (r & 0x3f) as u16;
            header.steps = ((r >> 8) % 12) as u32;
            header.obs_dim = ((r >> 16) % 5) as u16;
            header.act_dim = ((r >> 20) % 4) as u16;
            header.actor_id = ((r >> 24) % 6) as u32;
            if r >> 60 == 0 {
                header.magic = r as u32;
            }
            let len = ((r >> 32) % 200) as usize;
            let payload: Vec<u8> = (0..len).map(|_| next() as u8).collect();
            let _ = decode(&header, &payload, &EXPECT);
        }
    }
}

//! The bodies of the fuzz targets in `fuzz/`: each takes the fuzzer's bytes and panics
//! only on a bug (a decoder that panics, or an accepted input that does not round-trip).
//! Public so that an ordinary test replays every case in `fuzz/regressions/<target>/`
//! without libFuzzer, and the fuzz crate holds no logic of its own.

use crate::WIRE_VERSION;
use crate::actor_state::{ActorState, Shape};
use crate::checkpoint;
use crate::config::RunConfig;
use crate::frame::{self, Expect, Frame, SEGMENT_MAGIC, SegmentHeader, SegmentLayout};
use crate::skills::SkillsFile;
use crate::weights::{Blob, encode_blob, f32s_from_bytes};

/// A fuzz target's body: the fuzzer's bytes in, a panic only on a bug.
pub type Target = fn(&[u8]);

/// The targets of this module, by the name of their folder in `fuzz/regressions/`.
pub const TARGETS: [(&str, Target); 6] = [
    ("segment_frame", segment_frame),
    ("weight_blob", weight_blob),
    ("skills_file", skills_file),
    ("run_config", run_config),
    ("checkpoint_manifest", checkpoint_manifest),
    ("actor_state", actor_state),
];

/// An actor state read from a checkpoint (a file anyone with the run store can edit): no
/// input panics; an accepted state re-encodes to the same bytes. The first byte picks the
/// shape the state is checked against.
pub fn actor_state(data: &[u8]) {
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
}

/// A checkpoint folder's manifest.json and state.json, as a resume reads them, from
/// `[len(manifest)][manifest][state]`: any bytes in either file give a verdict, never a
/// panic, and never a read outside the folder.
pub fn checkpoint_manifest(data: &[u8]) {
    let split = data.first().map_or(0, |&b| b as usize).min(data.len().saturating_sub(1));
    let (manifest, state) = data.get(1..).unwrap_or_default().split_at(split.min(data.len().saturating_sub(1)));
    let dir = std::env::temp_dir().join(format!("praxis-fuzz-manifest-{}-{:?}", std::process::id(), std::thread::current().id()));
    let _ = std::fs::create_dir_all(&dir);
    std::fs::write(dir.join(checkpoint::MANIFEST_FILE), manifest).unwrap();
    std::fs::write(dir.join("state.json"), state).unwrap();
    let _ = checkpoint::verify(&dir);
    let _ = checkpoint::read_state(&dir);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run directory's config.toml: every text is a config or an error, validation never
/// panics, and a valid config round-trips through TOML.
pub fn run_config(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(config) = RunConfig::from_toml(text) else { return };
    if config.validate().is_ok() {
        let _ = config.patience(1.0);
        let _ = config.quota_env_steps();
        assert_eq!(RunConfig::from_toml(&config.to_toml()).as_ref(), Ok(&config), "a valid config round-trips");
    }
}

/// A rollout frame as the learner receives it: the first 40 bytes fill the header (magic,
/// wire version and run tag right, so the checks behind them are reached), the rest is the
/// payload. `decode` answers every input with a frame or an error, and a segment it
/// accepts encodes back to the same segment.
pub fn segment_frame(data: &[u8]) {
    const TAG: u64 = 0x5eed;
    if data.len() < 40 {
        return;
    }
    let (head, payload) = data.split_at(40);
    let u16_at = |i: usize| u16::from_le_bytes([head[i], head[i + 1]]);
    let u32_at = |i: usize| u32::from_le_bytes([head[i], head[i + 1], head[i + 2], head[i + 3]]);
    let u64_at = |i: usize| u64::from_le_bytes(head[i..i + 8].try_into().expect("8 bytes"));
    let header = SegmentHeader {
        magic: SEGMENT_MAGIC,
        wire_version: WIRE_VERSION,
        flags: u16_at(0),
        run_tag: TAG,
        policy_version: u64_at(2),
        episode_id: u64_at(10),
        actor_id: u32_at(18) % 8,
        env_id: u32_at(22),
        segment_index: u32_at(26),
        steps: u32_at(30) % 64,
        obs_dim: u16_at(34) % 8,
        act_dim: u16_at(36) % 4,
        aux_dim: u16_at(38) % 4,
        reserved: 0,
    };
    let layout = SegmentLayout { obs_dim: 3, act_dim: 2, aux_dim: (head[38] % 3) as usize };
    let expect = Expect { run_tag: TAG, layout, max_steps: 16, max_actors: 4, max_state_bytes: 64, bounds: frame::Bounds::FINITE };
    if let Ok(Frame::Segment(segment)) = frame::decode(&header, payload, &expect) {
        let mut out = Vec::new();
        let again = frame::encode_segment(&segment, TAG, layout, &mut out);
        assert_eq!(frame::decode(&again, &out, &expect), Ok(Frame::Segment(segment)), "an accepted segment round-trips");
    }
}

/// A skills file of `praxis pretrain`, its checksum made right so the blob and the meta
/// JSON behind it are reached: every input is a file or an error.
pub fn skills_file(data: &[u8]) {
    let mut bytes = crc32fast::hash(data).to_le_bytes().to_vec();
    bytes.extend_from_slice(data);
    if let Ok(file) = SkillsFile::parse(bytes) {
        for name in ["meta", "decoder", "prior", "obs_norm", "bc_policy"] {
            let _ = file.section(name);
        }
    }
}

/// A weight blob (the actors' policy of a version, a checkpoint's policy.blob, a skills
/// file's body): parsing checks every length before it reads, every section lookup
/// answers bytes or an error, and what a blob held re-encodes to a blob that holds the same.
pub fn weight_blob(data: &[u8]) {
    let Ok(blob) = Blob::parse(data) else { return };
    let mut found = Vec::new();
    for name in ["policy", "obs_norm", "hier", "high", "decoder", "residual", "rnd_target", "rnd_predictor", "meta", "", "a"] {
        if let Ok(bytes) = blob.section(name) {
            let _ = f32s_from_bytes(bytes);
            found.push((name, bytes));
        }
    }
    let again = encode_blob(&found);
    let reparsed = Blob::parse(&again).expect("an encoded blob parses");
    for (name, bytes) in &found {
        assert_eq!(reparsed.section(name).ok(), Some(*bytes), "section {name:?}");
    }
}

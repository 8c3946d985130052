//! Run ids and the run tag.
//!
//! A run id is what users see (`reach-20261214-0301-3fa2`); the run tag is its 64-bit
//! FNV-1a hash, carried in every shared-memory frame so a frame from another run is
//! recognised as malformed without comparing strings.

use thiserror::Error;

/// Longest run id accepted; keeps iceoryx2 file and service names well inside their limits.
pub const MAX_RUN_ID_LEN: usize = 40;

#[derive(Debug, Error, PartialEq, Eq)]
pub enum RunIdError {
    #[error("run_id {0:?} is empty")]
    Empty(String),
    #[error("run_id {value:?} is {len} characters long, at most {MAX_RUN_ID_LEN} are allowed")]
    TooLong { value: String, len: usize },
    #[error("run_id {value:?} contains {bad:?}: only a-z, 0-9 and '-' are allowed")]
    BadCharacter { value: String, bad: char },
}

/// Checks that `run_id` is 1–40 characters of `[a-z0-9-]`.
pub fn validate_run_id(run_id: &str) -> Result<(), RunIdError> {
    if run_id.is_empty() {
        return Err(RunIdError::Empty(run_id.to_string()));
    }
    let len = run_id.chars().count();
    if len > MAX_RUN_ID_LEN {
        return Err(RunIdError::TooLong { value: run_id.to_string(), len });
    }
    if let Some(bad) = run_id.chars().find(|c| !(c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '-')) {
        return Err(RunIdError::BadCharacter { value: run_id.to_string(), bad });
    }
    Ok(())
}

/// 64-bit FNV-1a hash of the run id: the tag every frame of the run carries.
pub fn run_tag(run_id: &str) -> u64 {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for byte in run_id.bytes() {
        hash ^= u64::from(byte);
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
    hash
}

/// Episode ids: a counter in the low 40 bits, the actor process's incarnation (its
/// restarts by the coordinator) above, so no id of an earlier incarnation recurs. The one
/// definition of that split, for the actors that mint ids and the learner that reads them.
pub mod episode {
    /// Bits of the counter.
    pub const INCARNATION_SHIFT: u32 = 40;
    /// Mask of the counter.
    pub const COUNTER: u64 = (1 << INCARNATION_SHIFT) - 1;

    /// The first id of `incarnation`, with counter `counter` (masked to its bits).
    pub const fn id(incarnation: u32, counter: u64) -> u64 {
        (incarnation as u64) << INCARNATION_SHIFT | (counter & COUNTER)
    }

    /// The incarnation that minted `id`.
    pub const fn incarnation(id: u64) -> u64 {
        id >> INCARNATION_SHIFT
    }

    /// The counter part of `id`.
    pub const fn counter(id: u64) -> u64 {
        id & COUNTER
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn episode_ids_split_into_incarnation_and_counter() {
        let id = episode::id(3, 17);
        assert_eq!((episode::incarnation(id), episode::counter(id)), (3, 17));
        assert_eq!(id, 3 << 40 | 17);
        assert_eq!(episode::id(0, episode::COUNTER + 5), 4, "the counter is masked to its bits");
    }

    #[test]
    fn run_ids_are_validated() {
        assert!(validate_run_id("reach-1").is_ok());
        assert!(matches!(validate_run_id(""), Err(RunIdError::Empty(_))));
        assert!(matches!(validate_run_id("Reach"), Err(RunIdError::BadCharacter { bad: 'R', .. })));
        assert!(matches!(validate_run_id("a/b"), Err(RunIdError::BadCharacter { bad: '/', .. })));
        assert!(matches!(validate_run_id(&"a".repeat(41)), Err(RunIdError::TooLong { len: 41, .. })));
    }

    #[test]
    fn run_tag_is_fnv1a() {
        // Reference values of 64-bit FNV-1a.
        assert_eq!(run_tag(""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(run_tag("a"), 0xaf63_dc4c_8601_ec8c);
        assert_ne!(run_tag("run-a"), run_tag("run-b"));
    }
}

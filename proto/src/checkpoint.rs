//! A checkpoint folder's files that other processes read: `state.json` (the learner's
//! state besides its networks) and the `checkpoints/latest` pointer, with the names of the
//! files in it. The learner writes checkpoints (`praxis_learner::checkpoint`); the
//! coordinator, evaluation and rendering read them through here.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The file of a checkpoint holding the actors' weight blob of its version.
pub const POLICY_FILE: &str = "policy.blob";

/// The epoch loop's state (`state.json`); the algorithm's own state is in its records.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct State {
    pub epoch: u32,
    pub policy_version: u64,
    pub total_env_steps: u64,
    /// The learner's minibatch stream.
    pub rng_state: u64,
}

/// The folder `checkpoints/latest` points at, if any.
pub fn latest(run_dir: &Path) -> std::io::Result<PathBuf> {
    let pointer = run_dir.join("checkpoints").join("latest");
    let name = std::fs::read_to_string(&pointer)?;
    let name = name.trim();
    if !name.starts_with("epoch-") || name.contains('/') {
        return Err(other(format!("{}: {name:?} is not a checkpoint name", pointer.display())));
    }
    Ok(run_dir.join("checkpoints").join(name))
}

/// Reads a checkpoint's `state.json`.
pub fn read_state(checkpoint_dir: &Path) -> std::io::Result<State> {
    serde_json::from_slice(&std::fs::read(checkpoint_dir.join("state.json"))?).map_err(other)
}

fn other(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

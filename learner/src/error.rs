//! The learner's errors at its boundaries, each naming what it is about (the field, the
//! file or section, the value): building an algorithm for a run and restoring its
//! checkpoint ([`AlgoError`]), reading what a skills file holds ([`SkillsError`]),
//! pretraining skills and clones ([`PretrainError`]), and the shared-memory transport
//! ([`TransportError`]).

use std::path::PathBuf;

use thiserror::Error;

use crate::nets::NetError;

/// What a skills file does not hold as the learner needs it.
#[derive(Debug, Error)]
pub enum SkillsError {
    /// The file cannot be read, or its meta does not fit the run.
    #[error("{0}")]
    File(String),
    /// A section is missing, or does not load into the network it is for.
    #[error("{section}: {reason}")]
    Section { section: String, reason: String },
}

/// Why an algorithm cannot be built for a run, or a checkpoint restored into it.
#[derive(Debug, Error)]
pub enum AlgoError {
    /// The run's configuration does not fit the algorithm.
    #[error("{0}")]
    Config(String),
    #[error("skills: {0}")]
    Skills(#[from] SkillsError),
    /// A checkpoint file cannot be read or does not fit the run.
    #[error("{}: {reason}", path.display())]
    Checkpoint { path: PathBuf, reason: String },
    #[error(transparent)]
    Net(#[from] NetError),
}

impl AlgoError {
    /// A checkpoint error of `path`.
    pub fn checkpoint(path: impl Into<PathBuf>, reason: impl std::fmt::Display) -> Self {
        Self::Checkpoint { path: path.into(), reason: reason.to_string() }
    }
}

/// Why pretraining cannot go on.
#[derive(Debug, Error)]
pub enum PretrainError {
    /// A setting is out of its range.
    #[error("{0}")]
    Settings(String),
    /// The demonstrations do not fit: their shapes, task ids, episode ends or values.
    #[error("{0}")]
    Demos(String),
    /// DAgger's expert failed, or what it returned does not fit the task.
    #[error("{0}")]
    Expert(String),
    #[error(transparent)]
    Net(#[from] NetError),
}

/// The shared-memory services of a run: opening them, publishing, receiving.
#[derive(Debug, Error)]
#[error("{0}")]
pub struct TransportError(pub String);

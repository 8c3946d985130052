//! The Praxis learner: the math of PPO and GAE, trajectory rebuilding, the skill-based
//! trainers, the epoch loop, checkpoints and metrics.
//!
//! The network definitions, the policy the actors run, observation normalisation and the
//! RNG are `praxis_policy`'s (re-exported here as [`nets`], [`norm`], [`rng`]); the math in
//! [`math`] is pure and tested against plain references.

pub mod checkpoint;
pub mod hier;
pub mod math;
pub mod ppo;
pub mod run;
pub mod skills;
pub mod tensorboard;
pub mod trajectory;

pub use praxis_policy::{nets, norm, rng};
pub use praxis_proto::{metrics, signals};

//! The Praxis learner: the epoch loop ([`run`]) over the run's iceoryx2 services
//! ([`transport`]), the algorithms behind one trait ([`algo`]), the math of PPO and GAE,
//! trajectory rebuilding, skill extraction ([`skills`]), checkpoints and TensorBoard.
//!
//! The network definitions, the policy the actors run, observation normalisation and the
//! RNG are `praxis_policy`'s (re-exported here as [`nets`], [`norm`], [`rng`]); the math in
//! [`math`] is pure and tested against plain references.

pub mod algo;
pub mod checkpoint;
pub mod error;
pub mod math;
pub mod parallel;
pub mod ppo;
pub mod replay;
pub mod run;
pub mod skills;
pub mod tensorboard;
pub mod trajectory;
pub mod transport;

pub use praxis_policy::{nets, norm, rng};
pub use praxis_proto::{metrics, signals};

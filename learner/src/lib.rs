//! The Praxis learner: networks, the math of PPO and GAE, trajectory rebuilding, the
//! epoch loop, checkpoints and metrics.
//!
//! The networks in [`nets`] are also what the actors run for inference (on a plain CPU
//! device); the math in [`math`] is pure and tested against plain references.

pub mod checkpoint;
pub mod hier;
pub mod math;
pub mod metrics;
pub mod nets;
pub mod norm;
pub mod ppo;
pub mod rng;
pub mod run;
pub mod signals;
pub mod skills;
pub mod tensorboard;
pub mod trajectory;

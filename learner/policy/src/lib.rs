//! What a Praxis actor runs, apart from how it is trained: the network definitions and
//! their inference on a plain CPU device ([`nets`]), the frozen hierarchical policy of a
//! weight version ([`hier`]), observation normalisation ([`norm`]), the portable random
//! streams ([`rng`]), the densities and weights the actors compute ([`math`]), and a
//! checkpoint's policy built from the weight blob it holds ([`checkpoint`]).
//!
//! Both the actor and the learner depend on this crate; it depends on neither, and on no
//! optimizer or autodiff code of its own (burn's autodiff device is the learner's choice).

pub mod checkpoint;
pub mod hier;
pub mod math;
pub mod nets;
pub mod norm;
pub mod rng;

//! What a Praxis actor runs, apart from how it is trained: the network definitions and
//! their inference on a plain CPU device ([`nets`]), the acting seam every frozen policy
//! implements ([`acting`]), the frozen hierarchical policy of a weight version ([`hier`],
//! HiPPO's in [`hippo`]), observation normalisation ([`norm`]), the portable random
//! streams ([`rng`]), the densities and weights the actors compute ([`math`]), and a
//! checkpoint's policy built from the weight blob it holds ([`checkpoint`]).
//!
//! Both the actor and the learner depend on this crate; it depends on neither, and on no
//! optimizer or autodiff code of its own (burn's autodiff device is the learner's choice).

pub mod acting;
pub mod checkpoint;
pub mod expert;
pub mod frozen;
pub mod fuzzing;
pub mod hier;
pub mod hippo;
pub mod math;
pub mod nets;
pub mod norm;
pub mod rng;

/// Flushes subnormal floats to zero on the calling thread and on every thread it starts
/// afterwards (threads inherit the floating-point environment): the FTZ and DAZ bits of
/// x86's MXCSR, as TensorFlow's CPU kernels do by default and `torch.set_flush_denormal`
/// does on request. Subnormals (|x| < 1.2e-38) carry nothing a policy learns from, but
/// every operation on them takes a slow microcode path: on `praxis bench learner`'s
/// synthetic epoch (residual σ = 0.05) they cost the low-level PPO update a quarter of its
/// time; in real runs they are rarer. The learner and the actor processes call it first
/// thing, so both compute with the same rounding. A no-op on other architectures.
pub fn flush_denormals() {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: writing MXCSR's FTZ (bit 15) and DAZ (bit 6) changes only how this thread
    // rounds subnormal results and inputs; no memory is touched. (The intrinsics are
    // deprecated because compile-time constant folding assumes the default environment:
    // a folded subnormal may differ from a computed one, which is deterministic per build.)
    #[allow(deprecated)]
    unsafe {
        use std::arch::x86_64::{_mm_getcsr, _mm_setcsr};
        _mm_setcsr(_mm_getcsr() | 0x8040);
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    #[test]
    fn subnormals_flush_to_zero_on_this_thread_and_the_threads_it_starts() {
        let tiny = std::hint::black_box(1e-30f32);
        assert!((tiny * 1e-10).is_subnormal(), "subnormals exist before");
        super::flush_denormals();
        assert_eq!(std::hint::black_box(tiny) * std::hint::black_box(1e-10f32), 0.0);
        let from_child = std::thread::spawn(move || std::hint::black_box(tiny) * std::hint::black_box(1e-10f32)).join().unwrap();
        assert_eq!(from_child, 0.0, "a thread started afterwards flushes too");
    }
}

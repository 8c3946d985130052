//! SIGTERM/SIGINT as a flag the plain loops of the actor and learner poll.
//!
//! iceoryx2's own signal handling is disabled in every node (it only reports through
//! `Node::wait`, which these loops do not call); this handler only stores to an atomic,
//! which is async-signal-safe.

use std::sync::atomic::{AtomicBool, Ordering};

static TERMINATE: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_signal: libc::c_int) {
    TERMINATE.store(true, Ordering::SeqCst);
}

/// Installs the handler for SIGTERM and SIGINT.
pub fn install() {
    let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
    // SAFETY: the handler only performs an atomic store, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGTERM, handler);
        libc::signal(libc::SIGINT, handler);
    }
}

/// Whether a termination was requested.
pub fn terminate_requested() -> bool {
    TERMINATE.load(Ordering::SeqCst)
}

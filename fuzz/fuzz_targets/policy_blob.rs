//! The policy an actor, `praxis evaluate` or `praxis render` builds from a weight blob
//! (flat or skill-based, burnpack records inside): any blob gives a policy or an error.
#![no_main]

use libfuzzer_sys::fuzz_target;
use praxis_policy::checkpoint::Policy;
use praxis_proto::weights::Blob;

fuzz_target!(|data: &[u8]| {
    let Ok(blob) = Blob::parse(data) else { return };
    let _ = Policy::from_blob(&blob, 25, 4, 64);
});

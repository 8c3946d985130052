//! A weight blob (the actors' policy of a version, a checkpoint's policy.blob, a skills
//! file's body): parsing checks every length before it reads, and every section lookup of
//! a parsed blob answers bytes or an error.
#![no_main]

use libfuzzer_sys::fuzz_target;
use praxis_proto::weights::{Blob, encode_blob, f32s_from_bytes};

fuzz_target!(|data: &[u8]| {
    let Ok(blob) = Blob::parse(data) else { return };
    let mut found = Vec::new();
    for name in ["policy", "obs_norm", "hier", "high", "decoder", "residual", "rnd_target", "rnd_predictor", "meta", "", "a"] {
        if let Ok(bytes) = blob.section(name) {
            let _ = f32s_from_bytes(bytes);
            found.push((name, bytes));
        }
    }
    // What it held re-encodes to a blob that holds the same.
    let again = encode_blob(&found);
    let reparsed = Blob::parse(&again).expect("an encoded blob parses");
    for (name, bytes) in &found {
        assert_eq!(reparsed.section(name).ok(), Some(*bytes), "section {name:?}");
    }
});

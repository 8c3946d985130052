//! A checkpoint folder's manifest.json and state.json, as a resume reads them: any bytes
//! in either file give a verdict, never a panic, and never a read outside the folder.
#![no_main]

use libfuzzer_sys::fuzz_target;
use praxis_proto::checkpoint;

fuzz_target!(|data: &[u8]| {
    let split = data.first().map_or(0, |&b| b as usize).min(data.len().saturating_sub(1));
    let (manifest, state) = data.get(1..).unwrap_or_default().split_at(split.min(data.len().saturating_sub(1)));
    let dir = std::env::temp_dir().join(format!("praxis-fuzz-manifest-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    std::fs::write(dir.join(checkpoint::MANIFEST_FILE), manifest).unwrap();
    std::fs::write(dir.join("state.json"), state).unwrap();
    let _ = checkpoint::verify(&dir);
    let _ = checkpoint::read_state(&dir);
});

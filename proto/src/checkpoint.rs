//! A checkpoint folder's files that other processes read: `state.json` (the learner's
//! state besides its networks) and the `checkpoints/latest` pointer, with the names of the
//! files in it. The learner writes checkpoints (`praxis_learner::checkpoint`); the
//! coordinator, evaluation and rendering read them through here.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The file of a checkpoint holding the actors' weight blob of its version.
pub const POLICY_FILE: &str = "policy.blob";

/// The file of a checkpoint listing every other file with its size and CRC-32, written
/// last into the folder before it is renamed into place.
pub const MANIFEST_FILE: &str = "manifest.json";

/// Size and CRC-32 of one checkpoint file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileSum {
    pub bytes: u64,
    pub crc32: u32,
}

/// `manifest.json`: every file of the checkpoint but itself.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub files: BTreeMap<String, FileSum>,
}

impl Manifest {
    /// The sums of `files` (name, bytes).
    pub fn of<'a>(files: impl IntoIterator<Item = (&'a str, &'a [u8])>) -> Self {
        Self {
            files: files
                .into_iter()
                .map(|(name, bytes)| (name.to_string(), FileSum { bytes: bytes.len() as u64, crc32: crc32fast::hash(bytes) }))
                .collect(),
        }
    }
}

/// Writes `bytes` to a new file at `path` and syncs them to disk before returning, so a
/// rename that commits the file after this never names bytes a power cut loses.
pub fn write_synced(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let mut file = std::fs::File::create(path)?;
    file.write_all(bytes)?;
    file.sync_all()
}

/// Syncs folder `dir`'s entries (a file created or renamed in it) to disk.
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

/// Checks a checkpoint folder against its manifest: every listed file present with its
/// size and CRC-32, and `state.json` among them. A folder without a manifest (written
/// before checksums) passes unverified.
pub fn verify(checkpoint_dir: &Path) -> Result<(), String> {
    let path = checkpoint_dir.join(MANIFEST_FILE);
    let manifest: Manifest = match std::fs::read(&path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(format!("{MANIFEST_FILE}: {e}")),
        Ok(bytes) => serde_json::from_slice(&bytes).map_err(|e| format!("{MANIFEST_FILE}: {e}"))?,
    };
    if !manifest.files.contains_key("state.json") {
        return Err(format!("{MANIFEST_FILE} does not list state.json"));
    }
    for (name, want) in &manifest.files {
        if name.contains('/') || name == MANIFEST_FILE {
            return Err(format!("{MANIFEST_FILE}: {name:?} is not a file of the checkpoint"));
        }
        let bytes = std::fs::read(checkpoint_dir.join(name)).map_err(|e| format!("{name}: {e}"))?;
        if bytes.len() as u64 != want.bytes {
            return Err(format!("{name}: {} bytes, the manifest says {} (truncated?)", bytes.len(), want.bytes));
        }
        let crc32 = crc32fast::hash(&bytes);
        if crc32 != want.crc32 {
            return Err(format!("{name}: CRC-32 {crc32:08x}, the manifest says {:08x} (corrupt)", want.crc32));
        }
    }
    Ok(())
}

/// The newest checkpoint a resume can start from: `checkpoints/latest` if it verifies,
/// else the newest `epoch-*` folder that does. Returns it and one note per newer folder
/// passed over ("epoch-000005: model.bpk: … (corrupt)"); an error when none verifies.
pub fn resumable(run_dir: &Path) -> std::io::Result<(PathBuf, Vec<String>)> {
    let root = run_dir.join("checkpoints");
    let mut candidates: Vec<PathBuf> = std::fs::read_dir(&root)?
        .filter_map(Result::ok)
        .map(|entry| entry.path())
        .filter(|path| {
            path.is_dir()
                && path.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                    n.strip_prefix("epoch-").is_some_and(|digits| !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()))
                })
        })
        .collect();
    candidates.sort();
    candidates.reverse();
    let mut notes = Vec::new();
    if let Ok(pointed) = latest(run_dir) {
        // The pointer first: a newer folder it does not name was never committed.
        candidates.retain(|c| c <= &pointed);
        if !candidates.contains(&pointed) {
            notes.push(format!("checkpoints/latest names {}, which is missing", pointed.display()));
        }
    }
    for candidate in candidates {
        let name = candidate.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        match verify(&candidate).and_then(|()| read_state(&candidate).map(|_| ()).map_err(|e| format!("state.json: {e}"))) {
            Ok(()) => return Ok((candidate, notes)),
            Err(reason) => notes.push(format!("{name}: {reason}")),
        }
    }
    Err(other(format!(
        "{}: no checkpoint verifies ({})",
        root.display(),
        if notes.is_empty() { "none written".into() } else { notes.join("; ") }
    )))
}

/// The epoch loop's state (`state.json`); the algorithm's own state is in its records.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct State {
    pub epoch: u32,
    pub policy_version: u64,
    pub total_env_steps: u64,
    /// The learner's minibatch stream.
    pub rng_state: u64,
}

/// The folder `checkpoints/latest` points at, if any.
pub fn latest(run_dir: &Path) -> std::io::Result<PathBuf> {
    let pointer = run_dir.join("checkpoints").join("latest");
    let name = std::fs::read_to_string(&pointer)?;
    let name = name.trim();
    if !name.starts_with("epoch-") || name.contains('/') {
        return Err(other(format!("{}: {name:?} is not a checkpoint name", pointer.display())));
    }
    Ok(run_dir.join("checkpoints").join(name))
}

/// Reads a checkpoint's `state.json`.
pub fn read_state(checkpoint_dir: &Path) -> std::io::Result<State> {
    serde_json::from_slice(&std::fs::read(checkpoint_dir.join("state.json"))?).map_err(other)
}

fn other(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run folder with checkpoints of epochs 1..=n, each with a manifest.
    fn run_with_checkpoints(tag: &str, n: u32) -> PathBuf {
        let run = std::env::temp_dir().join(format!("praxis-ckpt-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&run);
        for epoch in 1..=n {
            let dir = run.join("checkpoints").join(format!("epoch-{epoch:06}"));
            std::fs::create_dir_all(&dir).unwrap();
            let state = serde_json::to_vec(&State { epoch, policy_version: u64::from(epoch), total_env_steps: 10, rng_state: 7 }).unwrap();
            let model = vec![epoch as u8; 100];
            std::fs::write(dir.join("state.json"), &state).unwrap();
            std::fs::write(dir.join("model.bpk"), &model).unwrap();
            let manifest = Manifest::of([("state.json", state.as_slice()), ("model.bpk", model.as_slice())]);
            std::fs::write(dir.join(MANIFEST_FILE), serde_json::to_vec(&manifest).unwrap()).unwrap();
        }
        std::fs::write(run.join("checkpoints/latest"), format!("epoch-{n:06}\n")).unwrap();
        run
    }

    #[test]
    fn a_corrupt_or_truncated_newest_checkpoint_is_passed_over_for_the_previous_good_one() {
        let run = run_with_checkpoints("fallback", 3);
        let (dir, notes) = resumable(&run).unwrap();
        assert!(dir.ends_with("epoch-000003") && notes.is_empty(), "{dir:?} {notes:?}");

        // One flipped byte in the newest.
        let model = run.join("checkpoints/epoch-000003/model.bpk");
        let mut bytes = std::fs::read(&model).unwrap();
        bytes[10] ^= 0x40;
        std::fs::write(&model, &bytes).unwrap();
        assert!(verify(&run.join("checkpoints/epoch-000003")).unwrap_err().contains("model.bpk: CRC-32"));
        let (dir, notes) = resumable(&run).unwrap();
        assert!(dir.ends_with("epoch-000002"), "{dir:?}");
        assert_eq!(notes.len(), 1);
        assert!(notes[0].starts_with("epoch-000003: model.bpk: CRC-32") && notes[0].ends_with("(corrupt)"), "{notes:?}");

        // And a truncated one before it: the resume goes back to epoch 1.
        std::fs::write(run.join("checkpoints/epoch-000002/model.bpk"), [2u8; 40]).unwrap();
        let (dir, notes) = resumable(&run).unwrap();
        assert!(dir.ends_with("epoch-000001"), "{dir:?}");
        assert!(notes[1].contains("epoch-000002: model.bpk: 40 bytes, the manifest says 100 (truncated?)"), "{notes:?}");

        // A missing file, and then nothing left that verifies.
        std::fs::remove_file(run.join("checkpoints/epoch-000001/state.json")).unwrap();
        let error = resumable(&run).unwrap_err().to_string();
        assert!(error.contains("no checkpoint verifies") && error.contains("epoch-000001: state.json"), "{error}");
        std::fs::remove_dir_all(&run).unwrap();
    }

    #[test]
    fn a_folder_newer_than_the_pointer_was_never_committed_and_a_missing_manifest_passes_unverified() {
        let run = run_with_checkpoints("pointer", 2);
        // A folder the pointer does not name yet (renamed into place, then the process died).
        std::fs::create_dir_all(run.join("checkpoints/epoch-000003")).unwrap();
        std::fs::create_dir_all(run.join("checkpoints/epoch-000002.tmp")).unwrap();
        let (dir, notes) = resumable(&run).unwrap();
        assert!(dir.ends_with("epoch-000002") && notes.is_empty(), "{dir:?} {notes:?}");
        // Written before checksums: no manifest, accepted as it is.
        std::fs::remove_file(run.join("checkpoints/epoch-000002").join(MANIFEST_FILE)).unwrap();
        assert_eq!(verify(&run.join("checkpoints/epoch-000002")), Ok(()));
        // A manifest that lists a path outside the folder is refused.
        let bad = Manifest { files: [("../x".to_string(), FileSum { bytes: 0, crc32: 0 })].into() };
        std::fs::write(run.join("checkpoints/epoch-000001").join(MANIFEST_FILE), serde_json::to_vec(&bad).unwrap()).unwrap();
        assert!(verify(&run.join("checkpoints/epoch-000001")).is_err());
        std::fs::remove_dir_all(&run).unwrap();
    }
}

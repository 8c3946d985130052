//! Checkpoints: `<run_dir>/checkpoints/epoch-NNNNNN/` with the algorithm's records (its
//! networks and optimizers in burnpack, its own state as JSON: `praxis_learner::algo`),
//! the epoch loop's state (epoch, policy version, step count, RNG state) in `state.json`,
//! and the weight blob its actors run next in `policy.blob` (read by `praxis_policy::checkpoint` for evaluation and rendering). A
//! checkpoint is written to a temporary folder and renamed into place, so a crash never
//! leaves a half-written one.

use std::path::{Path, PathBuf};

use burn::optim::ModuleOptimizer;

pub use praxis_policy::checkpoint::{POLICY_FILE, State, latest, read_state};
pub use praxis_proto::checkpoint::{MANIFEST_FILE, Manifest, resumable, verify};
use praxis_proto::checkpoint::{sync_dir, write_synced};

fn other(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// Folder of epoch `epoch`'s checkpoint.
pub fn dir(run_dir: &Path, epoch: u32) -> PathBuf {
    run_dir.join("checkpoints").join(format!("epoch-{epoch:06}"))
}

/// A checkpoint file that does not change between checkpoints once written (a block of a
/// replay buffer): held in memory once, written by the first checkpoint that has it and
/// hard-linked by the next ones from the one before, so it costs its bytes on disk once
/// however many checkpoints hold it.
#[derive(Debug, Clone, PartialEq)]
pub struct SharedFile {
    pub name: String,
    /// Its contents, written as little-endian f32.
    pub rows: std::sync::Arc<[f32]>,
    /// CRC-32 of those bytes.
    pub crc32: u32,
}

impl SharedFile {
    fn sum(&self) -> praxis_proto::checkpoint::FileSum {
        praxis_proto::checkpoint::FileSum { bytes: self.rows.len() as u64 * 4, crc32: self.crc32 }
    }
}

/// Puts `file` into `tmp_dir`: a hard link to the previous checkpoint's copy where that
/// one's manifest lists the same size and CRC-32 and the file has that size, else the
/// bytes written and synced.
fn put_shared(tmp_dir: &Path, previous: Option<(&Path, &Manifest)>, file: &SharedFile) -> std::io::Result<()> {
    let target = tmp_dir.join(&file.name);
    if let Some((dir, manifest)) = previous
        && manifest.files.get(&file.name) == Some(&file.sum())
        && std::fs::metadata(dir.join(&file.name)).is_ok_and(|m| m.len() == file.sum().bytes)
        && std::fs::hard_link(dir.join(&file.name), &target).is_ok()
    {
        return Ok(());
    }
    write_synced(&target, &praxis_proto::weights::f32s_to_bytes(&file.rows))
}

/// Writes the records of the run's algorithm (named files: networks, optimizers, its
/// state), the learner's `state.json` and the actors' weight blob as the checkpoint of
/// `state.epoch`, then points `checkpoints/latest` at it.
pub fn write(run_dir: &Path, records: &[(String, Vec<u8>)], state: &State, policy_blob: &[u8]) -> std::io::Result<PathBuf> {
    write_with_shared(run_dir, records, &[], None, state, policy_blob)
}

/// [`write()`] with files shared between checkpoints ([`SharedFile`]), linked from
/// `previous` (the checkpoint this learner wrote or resumed from last) where it has them.
pub fn write_with_shared(
    run_dir: &Path,
    records: &[(String, Vec<u8>)],
    shared: &[SharedFile],
    previous: Option<&Path>,
    state: &State,
    policy_blob: &[u8],
) -> std::io::Result<PathBuf> {
    let final_dir = dir(run_dir, state.epoch);
    let tmp_dir = final_dir.with_extension("tmp");
    if tmp_dir.exists() {
        std::fs::remove_dir_all(&tmp_dir)?;
    }
    std::fs::create_dir_all(&tmp_dir)?;
    let names = records.iter().map(|(name, _)| name).chain(shared.iter().map(|f| &f.name));
    for (i, name) in names.enumerate() {
        let taken = records.iter().map(|(n, _)| n).chain(shared.iter().map(|f| &f.name)).take(i).any(|n| n == name);
        if name.is_empty() || name.contains('/') || name == "state.json" || name == POLICY_FILE || name == MANIFEST_FILE || taken {
            return Err(other(format!("record name {name:?} is not a file of its own")));
        }
    }
    for (name, bytes) in records {
        write_synced(&tmp_dir.join(name), bytes)?;
    }
    let previous_manifest = previous
        .filter(|_| !shared.is_empty())
        .and_then(|dir| std::fs::read(dir.join(MANIFEST_FILE)).ok())
        .and_then(|bytes| serde_json::from_slice::<Manifest>(&bytes).ok());
    for file in shared {
        put_shared(&tmp_dir, previous.zip(previous_manifest.as_ref()), file)?;
    }
    let state_json = serde_json::to_vec_pretty(state).map_err(other)?;
    write_synced(&tmp_dir.join("state.json"), &state_json)?;
    write_synced(&tmp_dir.join(POLICY_FILE), policy_blob)?;
    // Last: the sums of everything above, checked by a resume (`resumable`).
    let files = records
        .iter()
        .map(|(name, bytes)| (name.as_str(), bytes.as_slice()))
        .chain([("state.json", state_json.as_slice()), (POLICY_FILE, policy_blob)]);
    let mut manifest = Manifest::of(files);
    manifest.files.extend(shared.iter().map(|f| (f.name.clone(), f.sum())));
    write_synced(&tmp_dir.join(MANIFEST_FILE), &serde_json::to_vec_pretty(&manifest).map_err(other)?)?;
    // Every byte and the folder's entries on disk before the rename commits them.
    sync_dir(&tmp_dir)?;
    if final_dir.exists() {
        std::fs::remove_dir_all(&final_dir)?;
    }
    let checkpoints = run_dir.join("checkpoints");
    std::fs::rename(&tmp_dir, &final_dir)?;
    sync_dir(&checkpoints)?;
    fault_point(state.epoch);
    // The pointer by rename too: a full disk or a crash leaves the old one whole.
    let latest = checkpoints.join("latest");
    let latest_tmp = latest.with_extension("tmp");
    write_synced(&latest_tmp, format!("epoch-{:06}\n", state.epoch).as_bytes())?;
    std::fs::rename(&latest_tmp, &latest)?;
    sync_dir(&checkpoints)?;
    Ok(final_dir)
}

/// A checkpoint written on a thread of its own, [`write()`] then [`prune()`], while the next
/// epoch collects: the learner's state is taken in memory first, so what is written is
/// the epoch boundary's, and [`Pending::wait`] is called before the next one is started,
/// so one is whole and verified on disk before the next begins.
pub struct Pending {
    thread: std::thread::JoinHandle<std::io::Result<f64>>,
}

/// What one checkpoint holds, taken in memory at the epoch's boundary.
pub struct Contents {
    /// The algorithm's records and the learner's own (episodes, actor states).
    pub records: Vec<(String, Vec<u8>)>,
    /// Files shared with the previous checkpoint ([`SharedFile`]).
    pub shared: Vec<SharedFile>,
    pub state: State,
    pub policy_blob: Vec<u8>,
}

impl Pending {
    /// Starts writing `contents` as [`write_with_shared`] does, linking shared files from
    /// `previous`, then prunes to the newest `keep`, then calls `written` (not after a
    /// failure).
    pub fn start(
        run_dir: &Path,
        contents: Contents,
        previous: Option<PathBuf>,
        keep: u32,
        written: impl FnOnce() + Send + 'static,
    ) -> std::io::Result<Self> {
        let run_dir = run_dir.to_path_buf();
        let thread = std::thread::Builder::new().name("learner-checkpoint".into()).spawn(move || {
            let started = std::time::Instant::now();
            let Contents { records, shared, state, policy_blob } = contents;
            write_with_shared(&run_dir, &records, &shared, previous.as_deref(), &state, &policy_blob)?;
            // Only after the new one is whole: older checkpoints beyond the run's keep.
            prune(&run_dir, keep)?;
            let seconds = started.elapsed().as_secs_f64();
            written();
            Ok(seconds)
        })?;
        Ok(Self { thread })
    }

    /// Waits until the checkpoint is on disk; the seconds its writing took.
    pub fn wait(self) -> std::io::Result<f64> {
        self.thread.join().unwrap_or_else(|_| Err(other("the checkpoint's writing thread panicked")))
    }
}

/// The durability test's fault: with `PRAXIS_FAULT_KILL_AFTER_CHECKPOINT_RENAME=N` the
/// learner SIGKILLs itself right after epoch N's checkpoint is renamed into place, before
/// `latest` names it — the moment a crash is most likely to find a half-committed state.
fn fault_point(epoch: u32) {
    let wanted = std::env::var("PRAXIS_FAULT_KILL_AFTER_CHECKPOINT_RENAME").ok().and_then(|v| v.parse::<u32>().ok());
    if wanted == Some(epoch) {
        // SAFETY: kill(2) of this process; it does not return.
        unsafe { libc::kill(libc::getpid(), libc::SIGKILL) };
    }
}

/// Deletes the `epoch-*` checkpoints of `run_dir` older than the newest `keep` (0: none),
/// never the one `latest` points to; named snapshots and unfinished `.tmp` folders are
/// not touched. Returns the folders deleted.
pub fn prune(run_dir: &Path, keep: u32) -> std::io::Result<Vec<PathBuf>> {
    if keep == 0 {
        return Ok(Vec::new());
    }
    let root = run_dir.join("checkpoints");
    let pointed = std::fs::read_to_string(root.join("latest")).unwrap_or_default().trim().to_string();
    let mut epochs: Vec<(u32, PathBuf)> = std::fs::read_dir(&root)?
        .filter_map(Result::ok)
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let digits = name.strip_prefix("epoch-")?;
            (digits.len() == 6 && digits.bytes().all(|b| b.is_ascii_digit()) && e.path().is_dir())
                .then(|| (digits.parse().ok(), e.path()))
                .and_then(|(n, p)| Some((n?, p)))
        })
        .collect();
    epochs.sort();
    let excess = epochs.len().saturating_sub(keep as usize);
    let mut removed = Vec::new();
    for (_, path) in epochs.into_iter().take(excess) {
        if path.file_name().is_some_and(|n| n.to_str() == Some(pointed.as_str())) {
            continue;
        }
        std::fs::remove_dir_all(&path)?;
        removed.push(path);
    }
    Ok(removed)
}

/// Loads the optimizer state a checkpoint holds as `<name>.bpk` into `optimizer` (one of
/// the same kind, freshly initialised).
pub fn read_optimizer(checkpoint_dir: &Path, name: &str, optimizer: ModuleOptimizer) -> Result<ModuleOptimizer, crate::error::AlgoError> {
    use crate::error::AlgoError;
    let path = checkpoint_dir.join(format!("{name}.bpk"));
    let bytes = std::fs::read(&path).map_err(|e| AlgoError::checkpoint(&path, e))?;
    optimizer.from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes)).map_err(|e| AlgoError::checkpoint(&path, format!("{e:?}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nets::{self, ActorCritic};
    use burn::optim::AdamConfig;
    use burn::tensor::Device;

    #[test]
    fn a_checkpoint_reads_back_what_was_written() {
        let run_dir = std::env::temp_dir().join(format!("praxis-ckpt-{}", std::process::id()));
        let device = Device::flex().autodiff();
        let _seeded = praxis_policy::nets::seed(&device, 9);
        let model = ActorCritic::new(3, 2, 8, &device);
        // An optimizer that has taken a step: Adam's moments and step count are non-trivial.
        let grads_of = |model: &ActorCritic| {
            let obs = nets::tensor2(vec![1.0, -2.0, 0.5, 3.0, 0.0, 1.0], 2, 3, &device);
            burn::optim::GradientsParams::from_grads(model.value(obs).square().sum().backward(), model)
        };
        let mut optimizer = AdamConfig::new().init();
        let grads = grads_of(&model);
        let model = optimizer.step(1e-2, model, grads);
        let state = State { epoch: 2, policy_version: 2, total_env_steps: 100, rng_state: 77 };
        let records = vec![
            ("model.bpk".to_string(), nets::to_bytes(&model).unwrap()),
            ("optimizer.bpk".to_string(), crate::algo::optimizer_bytes(&optimizer).unwrap()),
        ];
        let written = write(&run_dir, &records, &state, b"blob").unwrap();
        assert_eq!(written, dir(&run_dir, 2));
        assert_eq!(read_state(&written).unwrap(), state);
        let loaded = nets::load_bytes(ActorCritic::new(3, 2, 8, &device), &std::fs::read(written.join("model.bpk")).unwrap()).unwrap();
        assert_eq!(std::fs::read(written.join(POLICY_FILE)).unwrap(), b"blob");
        assert_eq!(nets::to_bytes(&loaded).unwrap(), nets::to_bytes(&model).unwrap());
        // The optimizer reads back as written: its next step is the saved one's, bit for bit,
        // and not a fresh optimizer's (whose first step would differ: no moments yet).
        let mut loaded_optimizer = read_optimizer(&written, "optimizer", AdamConfig::new().init()).unwrap();
        let next = |optimizer: &mut ModuleOptimizer| {
            let grads = grads_of(&loaded);
            nets::to_bytes(&optimizer.step(1e-2, loaded.clone(), grads)).unwrap()
        };
        let after_saved = next(&mut optimizer);
        assert!(after_saved == next(&mut loaded_optimizer), "the restored optimizer steps like the saved one");
        assert!(after_saved != next(&mut AdamConfig::new().init()), "a fresh optimizer steps differently");
        assert_eq!(std::fs::read_to_string(run_dir.join("checkpoints/latest")).unwrap(), "epoch-000002\n");
        let clash = vec![("state.json".to_string(), b"{}".to_vec())];
        assert!(write(&run_dir, &clash, &State { epoch: 3, ..state }, b"blob").is_err(), "a record may not replace state.json");
        std::fs::remove_dir_all(&run_dir).unwrap();
    }

    /// A shared file is written once and linked after: pruning the checkpoint that wrote it
    /// leaves the later ones whole, and each verifies.
    #[test]
    fn shared_files_are_written_once_and_linked_by_the_next_checkpoints() {
        use std::os::unix::fs::MetadataExt;
        let run_dir = std::env::temp_dir().join(format!("praxis-shared-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&run_dir);
        let block = |name: &str, first: f32| {
            let rows: Vec<f32> = (0..64).map(|i| first + i as f32).collect();
            let crc32 = crc32fast::hash(&praxis_proto::weights::f32s_to_bytes(&rows));
            SharedFile { name: name.into(), rows: rows.into(), crc32 }
        };
        let (a, b) = (block("replay-000001.f32", 0.0), block("replay-000002.f32", 100.0));
        let state = |epoch| State { epoch, policy_version: u64::from(epoch), total_env_steps: 0, rng_state: 0 };
        let first = write_with_shared(&run_dir, &[], std::slice::from_ref(&a), None, &state(1), b"blob").unwrap();
        let second = write_with_shared(&run_dir, &[], &[a.clone(), b.clone()], Some(&first), &state(2), b"blob").unwrap();
        let inode = |dir: &Path, name: &str| std::fs::metadata(dir.join(name)).unwrap().ino();
        assert_eq!(inode(&first, &a.name), inode(&second, &a.name), "linked, not copied");
        assert_eq!(std::fs::metadata(second.join(&a.name)).unwrap().nlink(), 2);
        verify(&second).unwrap();
        prune(&run_dir, 1).unwrap();
        assert!(!first.exists());
        verify(&second).unwrap();
        assert_eq!(std::fs::read(second.join(&a.name)).unwrap(), praxis_proto::weights::f32s_to_bytes(&a.rows));
        // A corrupted shared file fails the manifest like any other.
        std::fs::write(second.join(&b.name), vec![0u8; 256]).unwrap();
        assert!(verify(&second).unwrap_err().contains("replay-000002.f32"), "a corrupt block is found");
        let twice = write_with_shared(&run_dir, &[("replay-000001.f32".into(), vec![])], &[a], None, &state(3), b"blob");
        assert!(twice.is_err(), "a record and a shared file may not share a name");
        std::fs::remove_dir_all(&run_dir).unwrap();
    }

    #[test]
    fn pruning_keeps_the_newest_checkpoints_the_pointed_one_and_snapshots() {
        let run_dir = std::env::temp_dir().join(format!("praxis-prune-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&run_dir);
        for epoch in 1..=7 {
            let state = State { epoch, policy_version: u64::from(epoch), total_env_steps: 0, rng_state: 0 };
            write(&run_dir, &[], &state, b"blob").unwrap();
        }
        let root = run_dir.join("checkpoints");
        std::fs::create_dir_all(root.join("snapshot-epoch-000001")).unwrap();
        std::fs::create_dir_all(root.join("epoch-000009.tmp")).unwrap();
        // The pointer names an older one (a resume passed over corrupt newer ones).
        std::fs::write(root.join("latest"), "epoch-000002\n").unwrap();
        let removed = prune(&run_dir, 3).unwrap();
        let names = |paths: Vec<PathBuf>| {
            let mut names: Vec<String> = paths.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
            names.sort();
            names
        };
        assert_eq!(names(removed), ["epoch-000001", "epoch-000003", "epoch-000004"]);
        let left = names(std::fs::read_dir(&root).unwrap().map(|e| e.unwrap().path()).collect());
        assert_eq!(
            left,
            ["epoch-000002", "epoch-000005", "epoch-000006", "epoch-000007", "epoch-000009.tmp", "latest", "snapshot-epoch-000001"]
        );
        assert!(prune(&run_dir, 0).unwrap().is_empty(), "0 keeps every checkpoint");
        std::fs::remove_dir_all(&run_dir).unwrap();
    }
}

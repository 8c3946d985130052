//! iceoryx2 service names and the per-run iceoryx2 configuration.
//!
//! Every file iceoryx2 creates for a run (shared-memory segments in /dev/shm, node and
//! service files under [`iceoryx2_root`]) starts with [`file_prefix`] of the run, so runs
//! never collide and "no leftovers of the run" is a check over file names.

use std::path::{Path, PathBuf};

use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, Node, NodeBuilder, NodeName, SemanticString, ServiceName, SignalHandlingMode, ipc};
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

use crate::config::RunConfig;
use crate::frame::SegmentHeader;
use crate::weights::WeightsHeader;

/// Segments from actors to the learner. `instance` is the random suffix the coordinator
/// draws for every launch of a run (so its service names cannot be guessed from the id).
pub fn rollouts_service(run_id: &str, instance: &str) -> String {
    format!("praxis/{run_id}/{instance}/rollouts")
}

/// Weights from the learner to the actors (history depth 1).
pub fn weights_service(run_id: &str, instance: &str) -> String {
    format!("praxis/{run_id}/{instance}/weights")
}

/// Name of the learner's iceoryx2 node; actors watch it to notice a vanished learner.
pub const LEARNER_NODE: &str = "praxis-learner";

/// Name of actor `actor_id`'s iceoryx2 node.
pub fn actor_node(actor_id: u32) -> String {
    format!("praxis-actor-{actor_id}")
}

/// Prefix of every iceoryx2 file of one launch of a run: its id and the launch's instance
/// (fresh at every start and resume), so two coordinators on one machine that run a run of
/// the same id never share, or sweep, each other's files. A run id has no `_`, so the
/// prefix of one (run, instance) is never the start of another's.
pub fn file_prefix(run_id: &str, instance: &str) -> String {
    format!("px_{run_id}_{instance}_")
}

/// The iceoryx2 configuration every process of the run uses: the defaults with the run's
/// file prefix and this user's own root folder ([`ensure_iceoryx2_root`]). Fails for a
/// root that is not this user's alone, or a run id that is not a valid file-name part
/// (which [`crate::ids::validate_run_id`] already excludes).
pub fn iceoryx2_config(run_id: &str, instance: &str) -> Result<Config, String> {
    let mut config = Config::default();
    let prefix = file_prefix(run_id, instance);
    config.global.prefix = FileName::try_from(prefix.as_str()).map_err(|e| format!("iceoryx2 prefix {prefix:?}: {e:?}"))?;
    let root = ensure_iceoryx2_root()?;
    let bytes = root.as_os_str().as_encoded_bytes();
    let path = iceoryx2::prelude::Path::new(bytes).map_err(|e| format!("iceoryx2 root {}: {e:?}", root.display()))?;
    config.global.set_root_path(&path);
    Ok(config)
}

/// Names the iceoryx2 root folder instead of the default [`iceoryx2_root`]. Every process
/// of a run must see the same value (children inherit it).
pub const ICEORYX2_ROOT_ENV: &str = "PRAXIS_ICEORYX2_ROOT";

/// Where iceoryx2 keeps node and service files: `PRAXIS_ICEORYX2_ROOT` if set, else
/// `/tmp/praxis-iceoryx2-<uid>`, one folder per user (iceoryx2's own `/tmp/iceoryx2` is
/// shared, so whoever creates it first decides who may use it).
pub fn iceoryx2_root() -> PathBuf {
    match std::env::var_os(ICEORYX2_ROOT_ENV) {
        Some(root) if !root.is_empty() => PathBuf::from(root),
        // SAFETY: geteuid has no preconditions and cannot fail.
        _ => PathBuf::from(format!("/tmp/praxis-iceoryx2-{}", unsafe { libc::geteuid() })),
    }
}

/// [`iceoryx2_root`], created (mode 0700) if missing, and checked to be this user's alone.
pub fn ensure_iceoryx2_root() -> Result<PathBuf, String> {
    use std::os::unix::fs::DirBuilderExt;
    let root = iceoryx2_root();
    if !root.is_absolute() {
        return Err(format!("{ICEORYX2_ROOT_ENV} = {}: must be an absolute path", root.display()));
    }
    match std::fs::DirBuilder::new().mode(0o700).create(&root) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(format!("creating the iceoryx2 root {}: {e}", root.display())),
    }
    // SAFETY: geteuid has no preconditions and cannot fail.
    check_private_folder(&root, unsafe { libc::geteuid() })
        .map_err(|why| format!("the iceoryx2 root {}: {why} (set {ICEORYX2_ROOT_ENV} to a folder of your own)", root.display()))?;
    Ok(root)
}

/// Why `path` is not a folder that only user `uid` can change: a symbolic link, not a
/// folder, another user's, or writable by group or others.
pub fn check_private_folder(path: &Path, uid: u32) -> Result<(), String> {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let meta = std::fs::symlink_metadata(path).map_err(|e| format!("cannot be read: {e}"))?;
    if meta.file_type().is_symlink() {
        return Err("is a symbolic link".to_string());
    }
    if !meta.is_dir() {
        return Err("is not a folder".to_string());
    }
    if meta.uid() != uid {
        return Err(format!("belongs to uid {}, not to uid {uid}", meta.uid()));
    }
    let mode = meta.permissions().mode() & 0o7777;
    if mode & 0o022 != 0 {
        return Err(format!("has mode {mode:o}: group or others may write to it"));
    }
    Ok(())
}

/// Creates an iceoryx2 node of the run's instance, named `name` if given. iceoryx2's
/// signal handling is off: every Praxis process handles SIGTERM itself.
pub fn create_node(run_id: &str, instance: &str, name: Option<&str>) -> Result<Node<ipc::Service>, String> {
    let config = iceoryx2_config(run_id, instance)?;
    let mut builder = NodeBuilder::new().config(&config).signal_handling_mode(SignalHandlingMode::Disabled);
    if let Some(name) = name {
        builder = builder.name(&NodeName::new(name).map_err(|e| format!("node name {name:?}: {e:?}"))?);
    }
    let node = builder.create::<ipc::Service>().map_err(|e| format!("create node: {e:?}"))?;
    restrict_to_owner(run_id, instance);
    Ok(node)
}

/// Where POSIX shared memory lives on Linux.
pub const SHM_ROOT: &str = "/dev/shm";

/// Every file under `roots` (recursively) whose name starts with the run's prefix, sorted.
pub fn run_files(run_id: &str, instance: &str, roots: &[&Path]) -> Vec<PathBuf> {
    files_with_prefix(&file_prefix(run_id, instance), roots)
}

/// Every launch's files of run `run_id` in the default locations, whatever its instance
/// (`px_{run_id}_` starts each launch's names, and no other run's: a run id has no `_`).
pub fn all_run_files(run_id: &str) -> Vec<PathBuf> {
    files_with_prefix(&format!("px_{run_id}_"), &[Path::new(SHM_ROOT), &iceoryx2_root()])
}

/// Every file under `roots` (recursively) whose name starts with `prefix`, sorted.
fn files_with_prefix(prefix: &str, roots: &[&Path]) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack: Vec<PathBuf> = roots.iter().map(|r| r.to_path_buf()).collect();
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for entry in entries.flatten() {
            let path = entry.path();
            if entry.file_type().is_ok_and(|t| t.is_dir()) {
                stack.push(path);
            } else if entry.file_name().to_string_lossy().starts_with(prefix) {
                found.push(path);
            }
        }
    }
    found.sort();
    found
}

/// The run's files in the default iceoryx2 and shared-memory locations.
pub fn default_run_files(run_id: &str, instance: &str) -> Vec<PathBuf> {
    run_files(run_id, instance, &[Path::new(SHM_ROOT), &iceoryx2_root()])
}

/// Takes group and other access away from every shared-memory file of the run.
/// iceoryx2 creates its node-management segment readable and writable by everyone (for
/// monitoring across users) whatever the umask; a run's files are its owner's alone.
/// Returns how many files it changed.
pub fn restrict_to_owner(run_id: &str, instance: &str) -> usize {
    use std::os::unix::fs::PermissionsExt;
    let mut changed = 0;
    for path in default_run_files(run_id, instance) {
        let Ok(meta) = std::fs::metadata(&path) else { continue };
        let mode = meta.permissions().mode();
        if mode & 0o077 != 0 && std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode & 0o700)).is_ok() {
            changed += 1;
        }
    }
    changed
}

/// Limits of the rollout service, derived from the run. iceoryx2's defaults (2 publishers,
/// 20 nodes, subscriber buffer 2) would refuse a fleet or stall it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RolloutLimits {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
    pub subscriber_buffer: usize,
}

/// Publishers beyond the actors: restarted actors whose old port is not yet cleaned up,
/// and diagnostic tools (the wire tests inject frames through one).
pub const SPARE_PUBLISHERS: usize = 4;

impl RolloutLimits {
    /// Limits for `actors` actors publishing `segments_per_actor` segments an epoch each.
    /// The subscriber buffer holds a whole epoch of every actor, so actors never wait on
    /// the learner within an epoch (capped at 8192; above that, back-pressure applies).
    pub fn for_run(actors: usize, segments_per_actor: usize) -> Self {
        let max_publishers = actors + SPARE_PUBLISHERS;
        Self {
            max_publishers,
            max_subscribers: 2,
            max_nodes: max_publishers + 4,
            subscriber_buffer: (segments_per_actor + 8).clamp(64, 8192),
        }
    }
}

/// A run's rollout service: segments and markers from the actors to the learner.
pub type Rollouts = PortFactory<ipc::Service, [u8], SegmentHeader>;
/// A run's weights service: versions from the learner to the actors.
pub type Weights = PortFactory<ipc::Service, [u8], WeightsHeader>;

/// Creates a run's two services on the learner's `node`, as the learner does: rollouts
/// sized so every actor's worst-case epoch fits in the subscriber's buffer, and weights
/// with a history of 1, so a late or restarted actor receives the current version at once.
/// Returns the services and the limits they were made with.
pub fn create_run_services(node: &Node<ipc::Service>, config: &RunConfig) -> Result<(Rollouts, Weights, RolloutLimits), String> {
    let name = |name: String| ServiceName::new(&name).map_err(|e| format!("service name {name:?}: {e:?}"));
    // Frames one actor can send in an epoch, at worst: a segment per env step (every step
    // ends an episode), the epoch cuts and the marker, with the whole epoch's quota (a run
    // scaled down to one actor). A buffer this deep means a dead learner can never hold an
    // actor's send in back-pressure mid-epoch.
    let segments_per_actor = config.steps_per_epoch as usize + 2 * config.envs_per_actor as usize + 1;
    let limits = RolloutLimits::for_run(config.fleet_limit() as usize, segments_per_actor);
    let rollouts = node
        .service_builder(&name(rollouts_service(&config.run_id, &config.instance))?)
        .publish_subscribe::<[u8]>()
        .user_header::<SegmentHeader>()
        .max_publishers(limits.max_publishers)
        .max_subscribers(limits.max_subscribers)
        .max_nodes(limits.max_nodes)
        .subscriber_max_buffer_size(limits.subscriber_buffer)
        .subscriber_max_borrowed_samples(4)
        .history_size(0)
        .enable_safe_overflow(false)
        .create()
        .map_err(|e| format!("create rollout service: {e:?}"))?;
    let weights = node
        .service_builder(&name(weights_service(&config.run_id, &config.instance))?)
        .publish_subscribe::<[u8]>()
        .user_header::<WeightsHeader>()
        .max_publishers(1)
        .max_subscribers(limits.max_publishers)
        .max_nodes(limits.max_nodes)
        .history_size(1)
        .subscriber_max_buffer_size(2)
        .enable_safe_overflow(true)
        .create()
        .map_err(|e| format!("create weights service: {e:?}"))?;
    Ok((rollouts, weights, limits))
}

/// Why [`open_run_services`] returned without the services.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OpenError {
    /// They did not appear within the timeout (or a name is invalid): what iceoryx2 said.
    Missing(String),
    /// `stop()` became true while waiting.
    Stopped,
}

/// Opens a run's two services on `node`, as a process that did not create them does (an
/// actor, a host's relay): the learner creates them, and such a process can start a moment
/// before it. Retries every 20 ms until both open, `timeout` passes or `stop()` is true.
pub fn open_run_services(
    node: &Node<ipc::Service>,
    run_id: &str,
    instance: &str,
    timeout: std::time::Duration,
    stop: impl Fn() -> bool,
) -> Result<(Rollouts, Weights), OpenError> {
    let name = |name: String| ServiceName::new(&name).map_err(|e| OpenError::Missing(format!("service name {name:?}: {e:?}")));
    let (rollout_name, weights_name) = (name(rollouts_service(run_id, instance))?, name(weights_service(run_id, instance))?);
    let started = std::time::Instant::now();
    loop {
        let rollouts = node.service_builder(&rollout_name).publish_subscribe::<[u8]>().user_header::<SegmentHeader>().open();
        let weights = node.service_builder(&weights_name).publish_subscribe::<[u8]>().user_header::<WeightsHeader>().open();
        match (rollouts, weights) {
            (Ok(r), Ok(w)) => return Ok((r, w)),
            (r, w) => {
                if started.elapsed() > timeout {
                    return Err(OpenError::Missing(format!("services of run {run_id} did not appear: {:?} {:?}", r.err(), w.err())));
                }
                if stop() {
                    return Err(OpenError::Stopped);
                }
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_carry_the_run_id() {
        assert_eq!(rollouts_service("r1", "0a1b"), "praxis/r1/0a1b/rollouts");
        assert_eq!(weights_service("r1", "0a1b"), "praxis/r1/0a1b/weights");
        let config = iceoryx2_config("reach-20261214-abcd", "0a1b").unwrap();
        assert_eq!(config.global.prefix.to_string(), "px_reach-20261214-abcd_0a1b_");
        assert_eq!(config.global.root_path().to_string(), iceoryx2_root().display().to_string());
    }

    #[test]
    fn a_root_that_is_not_the_users_alone_is_refused_naming_why() {
        use std::os::unix::fs::PermissionsExt;
        let base = std::env::temp_dir().join(format!("praxis-root-check-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        std::fs::create_dir_all(&base).unwrap();
        std::fs::set_permissions(&base, std::fs::Permissions::from_mode(0o700)).unwrap();
        // SAFETY: geteuid has no preconditions.
        let uid = unsafe { libc::geteuid() };
        assert_eq!(check_private_folder(&base, uid), Ok(()));
        let other = check_private_folder(&base, uid + 1).unwrap_err();
        assert!(other.contains(&format!("belongs to uid {uid}")), "{other}");
        let link = base.with_extension("link");
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink(&base, &link).unwrap();
        assert_eq!(check_private_folder(&link, uid), Err("is a symbolic link".to_string()));
        std::fs::set_permissions(&base, std::fs::Permissions::from_mode(0o777)).unwrap();
        let open = check_private_folder(&base, uid).unwrap_err();
        assert!(open.contains("mode 777"), "{open}");
        let file = base.join("file");
        std::fs::write(&file, b"").unwrap();
        assert_eq!(check_private_folder(&file, uid), Err("is not a folder".to_string()));
        std::fs::remove_file(&link).unwrap();
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn limits_grow_with_the_fleet() {
        let limits = RolloutLimits::for_run(16, 300);
        assert_eq!(limits.max_publishers, 20);
        assert!(limits.max_nodes > limits.max_publishers);
        assert_eq!(limits.subscriber_buffer, 308);
        assert_eq!(RolloutLimits::for_run(1, 1).subscriber_buffer, 64);
    }
}

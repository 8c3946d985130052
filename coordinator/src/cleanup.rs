//! Removing the iceoryx2 resources of a run whose processes are gone.
//!
//! A SIGKILLed process leaves its shared-memory segments in /dev/shm and its node and
//! service files under the iceoryx2 root until another node's dead-node cleanup runs.
//! Every file of a launch of a run carries its prefix (`services::file_prefix`: the run id
//! and the launch's instance), so after the
//! dead-node cleanup a sweep over the prefix catches anything the cleanup could not.
//! These calls block: run them off the async worker threads.

use std::path::{Path, PathBuf};
use std::time::Duration;

use iceoryx2::prelude::*;
use praxis_proto::services;
use tracing::{debug, warn};

pub use praxis_proto::services::{SHM_ROOT, iceoryx2_root, run_files};

/// How long a run's supervision waits for one blocking cleanup (iceoryx2's dead-node
/// cleanup, a sweep, a relay thread's end) before it goes on without it.
pub const CLEANUP_WAIT: Duration = Duration::from_secs(30);

/// Runs the blocking `work` on a thread of its own and waits at most `limit` for it; None,
/// logged with `what`, when it takes longer (the thread finishes, or not, on its own). Not
/// tokio's blocking pool: a runtime's shutdown waits for every task of that pool without
/// end, so one cleanup stuck in shared memory would hang whatever shuts the runtime down.
pub async fn bounded<T: Send + 'static>(what: &str, limit: Duration, work: impl FnOnce() -> T + Send + 'static) -> Option<T> {
    let (sender, receiver) = tokio::sync::oneshot::channel();
    let spawned = std::thread::Builder::new().name("praxis-cleanup".into()).spawn(move || {
        let _ = sender.send(work());
    });
    if let Err(error) = spawned {
        warn!(what, %error, "could not start a thread for it; skipped");
        return None;
    }
    match tokio::time::timeout(limit, receiver).await {
        Ok(Ok(value)) => Some(value),
        Ok(Err(_)) => {
            warn!(what, "its thread ended without an answer (a panic); skipped");
            None
        }
        Err(_) => {
            warn!(what, ?limit, "took longer than its limit; going on without it");
            None
        }
    }
}

/// Runs the dead-node cleanup of the run's iceoryx2 instance; returns the nodes removed
/// and how many of its nodes are alive (a process of another coordinator that runs a run
/// of the same id on this machine, say).
pub fn remove_dead_nodes(run_id: &str, instance: &str) -> (usize, usize) {
    let Ok(config) = services::iceoryx2_config(run_id, instance) else { return (0, 0) };
    let mut dead = Vec::new();
    let mut alive = 0;
    let _ = Node::<ipc::Service>::list(&config, |state| {
        match state {
            NodeState::Dead(view) => dead.push(view),
            NodeState::Alive(_) => alive += 1,
            _ => {}
        }
        CallbackProgression::Continue
    });
    let mut removed = 0;
    for view in dead {
        match view.blocking_remove_stale_resources(std::time::Duration::from_secs(1)) {
            Ok(()) => removed += 1,
            Err(e) => warn!(run_id, error = ?e, "dead-node cleanup failed"),
        }
    }
    (removed, alive)
}

/// The run's files in the default iceoryx2 and shared-memory locations.
pub fn leftover_files(run_id: &str, instance: &str) -> Vec<PathBuf> {
    services::default_run_files(run_id, instance)
}

/// Cleans what a launch of a run left that nobody uses (before a start or resume, when a
/// coordinator finds the run): dead-node cleanup, then a sweep of the launch's remaining
/// files — only when none of its nodes is alive, so files a live process of another
/// coordinator holds are never swept. Returns the files swept.
pub fn remove_run_resources(run_id: &str, instance: &str) -> Vec<PathBuf> {
    let (nodes, alive) = remove_dead_nodes(run_id, instance);
    if alive > 0 {
        warn!(run_id, instance, alive, "nodes of this launch are alive (another coordinator's?): its files are left in place");
        return Vec::new();
    }
    sweep(run_id, instance, nodes)
}

/// Cleans everything of a launch that has ended — its learner, actors and relay are gone,
/// so whatever still carries its prefix is left over: dead-node cleanup, then the sweep.
pub fn remove_ended_run_resources(run_id: &str, instance: &str) -> Vec<PathBuf> {
    let (nodes, _) = remove_dead_nodes(run_id, instance);
    sweep(run_id, instance, nodes)
}

/// Removes the launch's remaining files (and dead nodes' emptied folders).
fn sweep(run_id: &str, instance: &str, nodes: usize) -> Vec<PathBuf> {
    let swept = leftover_files(run_id, instance);
    let nodes_dir = iceoryx2_root().join("nodes");
    for path in &swept {
        if let Err(e) = std::fs::remove_file(path) {
            warn!(run_id, path = %path.display(), error = %e, "could not remove a leftover file");
        }
        // A dead node's folder (named by node id) goes once empty; remove_dir refuses otherwise.
        if let Some(parent) = path.parent().filter(|p| p.parent() == Some(nodes_dir.as_path())) {
            let _ = std::fs::remove_dir(parent);
        }
    }
    debug!(run_id, nodes, swept = swept.len(), "run resources cleaned");
    swept
}

/// Live (not zombie) processes whose command line names `path`: a run's learner and actors
/// get `--run-dir`, so these are the processes of the run in that folder. Reads /proc; an
/// empty list where it cannot.
pub fn processes_naming(path: &Path) -> Vec<u32> {
    let needle = path.as_os_str().as_encoded_bytes();
    let Ok(entries) = std::fs::read_dir("/proc") else { return Vec::new() };
    entries
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            let alive = std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| !s.contains(") Z "));
            alive && std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| c.windows(needle.len()).any(|w| w == needle))
        })
        .collect()
}

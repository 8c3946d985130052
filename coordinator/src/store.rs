//! The runs root's size for the store cap ([`crate::Limits::max_store_bytes`]), measured
//! on the blocking pool for at most [`STORE_WALK_LIMIT`], one walk at a time: calls that
//! arrive while a walk runs take its result, so many calls at once cost one or two walks
//! and none holds an async worker.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The longest one walk of the runs root takes: past it, the bytes counted so far stand
/// (a lower bound, which still refuses whatever it shows past the cap).
pub const STORE_WALK_LIMIT: Duration = Duration::from_secs(2);

/// The runs root's size, as last measured.
pub struct StoreMeter {
    root: PathBuf,
    /// When the last walk ended, and what it counted.
    measured: tokio::sync::Mutex<Option<(Instant, u64)>>,
}

impl StoreMeter {
    pub fn new(root: PathBuf) -> Self {
        Self { root, measured: tokio::sync::Mutex::new(None) }
    }

    /// Bytes of the files under the root, by a walk that ended after this call began: the
    /// one under way when it came, or its own.
    pub async fn bytes(&self) -> u64 {
        let called = Instant::now();
        let mut measured = self.measured.lock().await;
        if let Some((ended, bytes)) = *measured
            && ended >= called
        {
            return bytes;
        }
        let root = self.root.clone();
        let bytes = tokio::task::spawn_blocking(move || tree_bytes(&root, Instant::now() + STORE_WALK_LIMIT)).await.unwrap_or(0);
        *measured = Some((Instant::now(), bytes));
        bytes
    }
}

/// Bytes of the files under `path` (0 when it does not exist; unreadable entries skipped),
/// counted until `deadline`.
pub fn tree_bytes(path: &Path, deadline: Instant) -> u64 {
    let mut total = 0;
    let mut stack = vec![path.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for entry in entries.flatten() {
            match entry.file_type() {
                Ok(t) if t.is_dir() => stack.push(entry.path()),
                Ok(t) if t.is_file() => total += entry.metadata().map_or(0, |m| m.len()),
                _ => {}
            }
            if Instant::now() > deadline {
                return total;
            }
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn every_call_sees_a_walk_that_ended_after_it_began_and_concurrent_calls_share_one() {
        let root = std::env::temp_dir().join(format!("praxis-store-meter-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(root.join("run-a/checkpoints")).unwrap();
        std::fs::write(root.join("run-a/metrics.csv"), [0u8; 100]).unwrap();
        std::fs::write(root.join("run-a/checkpoints/model.bpk"), [0u8; 28]).unwrap();
        let meter = std::sync::Arc::new(StoreMeter::new(root.clone()));
        assert_eq!(meter.bytes().await, 128);
        // One call after another: each sees what was written before it.
        std::fs::write(root.join("run-a/events.log"), [0u8; 72]).unwrap();
        assert_eq!(meter.bytes().await, 200);
        let calls: Vec<_> = (0..64)
            .map(|_| {
                tokio::spawn({
                    let meter = meter.clone();
                    async move { meter.bytes().await }
                })
            })
            .collect();
        for call in calls {
            assert_eq!(call.await.unwrap(), 200);
        }
        // A deadline already past stops the walk early, with what it counted.
        assert!(tree_bytes(&root, Instant::now() - Duration::from_secs(1)) <= 200);
        assert_eq!(tree_bytes(&root.join("missing"), Instant::now() + STORE_WALK_LIMIT), 0);
        std::fs::remove_dir_all(&root).unwrap();
    }
}

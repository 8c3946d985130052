//! The coordinator's table of runs, by id.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use crate::supervisor::RunHandle;

/// Why [`Runs::reserve`] refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refused {
    /// The id is a run's, or a start's in progress.
    Taken,
    /// This many runs are running or starting: the limit.
    Full(usize),
}

/// Every run of this coordinator, by id; `None` marks an id reserved by a start in progress.
#[derive(Default)]
pub struct Runs {
    runs: Mutex<BTreeMap<String, Option<Arc<RunHandle>>>>,
}

impl Runs {
    pub fn get(&self, run_id: &str) -> Option<Arc<RunHandle>> {
        self.runs.lock().expect("runs lock").get(run_id).cloned().flatten()
    }

    pub fn all(&self) -> Vec<Arc<RunHandle>> {
        self.runs.lock().expect("runs lock").values().flatten().cloned().collect()
    }

    /// Reserves `run_id` for a start if the id is free and fewer than `max_active` runs are
    /// running or starting: one step under the table's lock, so starts at once can neither
    /// take one id twice nor pass the limit together.
    pub fn reserve(&self, run_id: &str, max_active: usize) -> Result<(), Refused> {
        let mut runs = self.runs.lock().expect("runs lock");
        if runs.contains_key(run_id) {
            return Err(Refused::Taken);
        }
        let active = runs.values().filter(|run| run.as_ref().is_none_or(|run| !run.is_finished())).count();
        if active >= max_active {
            return Err(Refused::Full(active));
        }
        runs.insert(run_id.to_string(), None);
        Ok(())
    }

    /// Fills a reservation with the launched run, and forgets the oldest finished runs
    /// past `keep_finished` (their folders stay; GetRun and ResumeRun find them there).
    pub fn fill(&self, handle: Arc<RunHandle>, keep_finished: usize) {
        let mut runs = self.runs.lock().expect("runs lock");
        runs.insert(handle.config.run_id.clone(), Some(handle));
        let mut finished: Vec<(std::time::Instant, String)> =
            runs.values().flatten().filter(|run| run.is_finished()).map(|run| (run.started_at, run.config.run_id.clone())).collect();
        if finished.len() > keep_finished {
            finished.sort();
            for (_, run_id) in finished.iter().take(finished.len() - keep_finished) {
                runs.remove(run_id);
            }
        }
    }

    /// The table's handle of `handle`'s run if it has one, else `handle`, kept from now on
    /// (a run found in its folder: every later call shares its handle, and so its
    /// snapshot lock and its status read once), with finished runs past `keep_finished`
    /// forgotten as [`Runs::fill`] does. A start in progress keeps its reservation.
    pub fn adopt(&self, handle: Arc<RunHandle>, keep_finished: usize) -> Arc<RunHandle> {
        {
            let runs = self.runs.lock().expect("runs lock");
            match runs.get(&handle.config.run_id) {
                Some(Some(existing)) => return existing.clone(),
                Some(None) => return handle,
                None => {}
            }
        }
        self.fill(handle.clone(), keep_finished);
        handle
    }

    /// Forgets a finished run (before it is resumed under the same id).
    pub fn remove(&self, run_id: &str) {
        self.runs.lock().expect("runs lock").remove(run_id);
    }

    /// Drops a reservation whose launch failed.
    pub fn release(&self, run_id: &str) {
        let mut runs = self.runs.lock().expect("runs lock");
        if matches!(runs.get(run_id), Some(None)) {
            runs.remove(run_id);
        }
    }
}
